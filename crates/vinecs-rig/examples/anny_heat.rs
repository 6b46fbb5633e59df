//! Bone heat on the BVH skeleton of the shared capture `anny_cmu0101`, against
//! Blender's bone heat and the true weights (docs/rig.md, "BVH skeletons").
//!
//! `cargo run --release -p vinecs-rig --example anny_heat -- /work/shared/data/anny_cmu0101`
//!
//! Our weights are computed on `gt/template.ply` with the BVH skeleton at rest
//! (frame 0), bones as the rig stage builds them; every set of weights poses the
//! 40 test frames with LBS and is compared with the DQS ground truth by one
//! Chamfer metric (M2S + S2M, cm, 20,000 area-uniform samples per mesh and side,
//! exact point-to-triangle distances through vinecs-geometry's BVH).
//!
//! Rows: vinecs' bone heat (both variants) with the default visibility, the same
//! with the strict visibility of Pinocchio's paper and Blender's code (what
//! vinecs did before), our Blender variant on Blender's own 31 bones with strict
//! visibility (a fidelity check: it should reproduce Blender's file), Blender's
//! `baseline/heat_weights.json`, and the true `gt/weights.json` (the LBS-vs-DQS
//! floor, 0.344 cm in the capture's README).

#[path = "../tests/common/anny.rs"]
mod anny;

use anny::{Anny, lbs_chamfer_cm};
use std::path::PathBuf;
use std::time::Instant;
use vinecs_rig::{BoneHeatOptions, BoneHeatVariant, BoneSegment, bone_heat_detailed};

struct Row {
    label: String,
    unseen: Option<(usize, usize)>,
    seconds: Option<f64>,
    chamfer: (f64, f64, f64),
}

fn main() {
    let dir = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/work/shared/data/anny_cmu0101"));
    let a = Anny::load(&dir);
    let nj = a.skeleton.joints.len();
    println!(
        "template {} vertices, {} triangles; skeleton {} joints, {} skinning joints, {} bone segments ({} of zero length)",
        a.mesh.vertex_count(),
        a.mesh.triangle_count(),
        nj,
        a.skinning.len(),
        a.bones.len(),
        a.bones
            .iter()
            .filter(|b| (b.b - b.a).length() <= 1e-9)
            .count()
    );
    let truths: Vec<_> = a.test_frames.iter().map(|&f| a.truth(f)).collect();
    let blender_bones = a.blender_bones();

    let mut rows = Vec::new();
    let heat_row = |label: String, bones: &[BoneSegment], options: BoneHeatOptions| {
        // Median of 3 for the time.
        let mut times = Vec::new();
        let mut heat = None;
        for _ in 0..3 {
            let t = Instant::now();
            heat = Some(bone_heat_detailed(&a.mesh, bones, nj, &options).expect("bone heat"));
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let heat = heat.unwrap();
        Row {
            label,
            unseen: Some((
                heat.stats.unheated_vertices,
                heat.stats.hidden_nearest_vertices,
            )),
            seconds: Some(times[1]),
            chamfer: lbs_chamfer_cm(&a, &heat.weights, &a.test_frames, &truths),
        }
    };
    for variant in [BoneHeatVariant::Pinocchio, BoneHeatVariant::Blender] {
        let options = BoneHeatOptions::for_variant(variant);
        rows.push(heat_row(
            format!("vinecs {variant:?}"),
            &a.bones,
            options.clone(),
        ));
        rows.push(heat_row(
            format!("vinecs {variant:?}, strict visibility (before)"),
            &a.bones,
            options.strict_visibility(),
        ));
    }
    rows.push(heat_row(
        "vinecs Blender, strict visibility, Blender's 31 bones".into(),
        &blender_bones,
        BoneHeatOptions::blender().strict_visibility(),
    ));
    for (label, file) in [
        (
            "Blender bone heat (baseline/heat_weights.json)",
            "baseline/heat_weights.json",
        ),
        ("true weights (gt/weights.json)", "gt/weights.json"),
    ] {
        let w = a.read_named_weights(file);
        rows.push(Row {
            label: label.into(),
            unseen: None,
            seconds: None,
            chamfer: lbs_chamfer_cm(&a, &w, &a.test_frames, &truths),
        });
    }
    println!(
        "\nLBS on the {} test frames against the DQS ground truth, cm ({} samples per mesh and side)\n",
        a.test_frames.len(),
        anny::SAMPLES
    );
    println!(
        "| weights | unseen vertices (H = 0) | nearest bone hidden | time (s) | Chamfer | M2S | S2M |\n| --- | --- | --- | --- | --- | --- | --- |"
    );
    let dash = || "–".to_string();
    for r in rows {
        let (c, m, s) = r.chamfer;
        let n = a.mesh.vertex_count() as f64;
        println!(
            "| {} | {} | {} | {} | {c:.3} | {m:.3} | {s:.3} |",
            r.label,
            r.unseen.map_or_else(dash, |u| format!(
                "{} ({:.1} %)",
                u.0,
                100.0 * u.0 as f64 / n
            )),
            r.unseen.map_or_else(dash, |u| u.1.to_string()),
            r.seconds.map_or_else(dash, |t| format!("{t:.2}")),
        );
    }
}
