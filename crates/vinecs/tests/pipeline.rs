//! The pipeline's stages run one after another on a synthetic capture, each checked
//! against the capture's ground truth.

mod common;
use common::{scratch, vinecs};

use std::path::Path;
use std::process::Output;
use vinecs_geometry::{MeshTopology, TriangleBvh, read_ply};

fn ok(o: Output) -> String {
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn read_ints(path: &Path) -> Vec<u8> {
    std::fs::read_to_string(path)
        .unwrap()
        .split_whitespace()
        .map(|t| t.parse().unwrap())
        .collect()
}

/// LIP classes the part regularizer treats as skin (docs/rig.md).
fn is_skin(label: u8) -> bool {
    matches!(label, 1..=4 | 8 | 13..=19)
}

#[test]
fn template_and_rig_on_a_synthetic_capture() {
    let dir = scratch("tiny");
    let capture = dir.join("capture");
    let run = dir.join("run");
    let (c, r) = (capture.to_str().unwrap(), run.to_str().unwrap());
    ok(vinecs(&[
        "synth", "--preset", "tiny", "--out", c, "--views", "8", "--width", "160", "--height",
        "120",
    ]));

    // Template from the canonical frame's views: closed, manifold, on the true surface.
    ok(vinecs(&[
        "template",
        c,
        "--run",
        r,
        "--resolution",
        "96",
        "--vertices",
        "1500",
    ]));
    let template = read_ply(&run.join("template/mesh.ply")).unwrap();
    assert!(MeshTopology::of(&template).is_closed_manifold());
    let truth = read_ply(&capture.join("gt/template.ply")).unwrap();
    let bvh = TriangleBvh::new(&truth.positions, &truth.triangles);
    let d = bvh.distances(&template.positions);
    let mean = d.iter().sum::<f32>() / d.len() as f32;
    assert!(
        mean < 0.02,
        "template vertices lie {mean} m from the true surface on average"
    );

    // Rig the ground-truth template: labels voted from the label images agree with the truth.
    let gt_template = capture.join("gt/template.ply");
    ok(vinecs(&[
        "rig",
        c,
        "--run",
        r,
        "--template",
        gt_template.to_str().unwrap(),
    ]));
    let labels = read_ints(&run.join("rig/labels.txt"));
    let truth_labels = read_ints(&capture.join("gt/labels.txt"));
    assert_eq!(labels.len(), truth_labels.len());
    let same = labels
        .iter()
        .zip(&truth_labels)
        .filter(|(a, b)| is_skin(**a) == is_skin(**b))
        .count();
    let agreement = same as f64 / labels.len() as f64;
    assert!(
        agreement > 0.95,
        "skin/clothes labels agree on {:.1}% of vertices",
        100.0 * agreement
    );
}
