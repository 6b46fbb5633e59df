//! The shared development capture `anny_cmu0101` (a body driven by a CMU clip as BVH,
//! rendered by Blender from 8 cameras, dual-quaternion ground truth): `vinecs import`,
//! then `vinecs run` on a subset: a coarse template from its 8 views, a short training
//! on 4 of them (the low ring, cam00–cam03) with 30 train frames; the learned field must
//! beat the initial bone-heat weights on 10 test frames.

mod common;
use common::{scratch, vinecs_ok as ok};

use std::path::Path;

fn mean_chamfer(metrics: &Path) -> f64 {
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(metrics).unwrap()).unwrap();
    v["mean"]["chamfer_cm"].as_f64().unwrap()
}

#[test]
fn vinecs_run_on_part_of_anny_beats_its_initial_weights() {
    let Some(source) = common::shared_data("anny_cmu0101") else {
        return;
    };
    let dir = scratch("anny");
    let cap = dir.join("cap");
    let s = |p: &Path| p.to_string_lossy().into_owned();
    ok(&["import", "folder", &s(&source), "--out", &s(&cap)]);
    // The first quarter of the train frames (about 3 s of the walk) and ten test frames.
    let manifest = cap.join("capture.toml");
    let text = std::fs::read_to_string(&manifest).unwrap();
    assert!(text.contains("train = \"1..121\""), "{text}");
    let text = text
        .replace("train = \"1..121\"", "train = \"1..31\"")
        .replace("test = \"121..161\"", "test = \"121..131\"");
    std::fs::write(&manifest, text).unwrap();

    // The template needs all 8 views: a 4-view visual hull keeps phantom volumes
    // (initial weights then measured 21 cm). 128 cells: 15 s instead of 256's minutes.
    let config = dir.join("short.toml");
    std::fs::write(
        &config,
        "views = 4\nviews_per_frame = 3\npixels_per_view = 600\ncontour_pixels_per_view = 200\n\
         checkpoint_every = 0\n[network]\nhidden = [64, 64, 32, 64, 64]\n\
         [iterations]\nfit = 200\nsilhouette = 200\nalbedo = 60\nshadow = 40\nrefine = 200\n",
    )
    .unwrap();
    let run = dir.join("run");
    let t = std::time::Instant::now();
    let text = ok(&[
        "run",
        &s(&cap),
        "--run",
        &s(&run),
        "--config",
        &s(&config),
        "--template-resolution",
        "128",
        "--template-vertices",
        "2000",
    ]);
    eprintln!("vinecs run in {:.0} s", t.elapsed().as_secs_f64());
    assert!(text.contains("from 8 views"), "{text}");
    assert!(text.contains("test frames 121..131"), "{text}");
    assert!(run.join("report.html").is_file());
    let trained = std::fs::read_to_string(run.join("train/config.toml")).unwrap();
    assert!(trained.contains("silhouette = 200"), "{trained}");
    let (initial, learned) = (
        mean_chamfer(&run.join("eval/initial/metrics.json")),
        mean_chamfer(&run.join("eval/metrics.json")),
    );
    eprintln!("anny subset, 10 test frames: initial {initial:.3} cm, learned {learned:.3} cm");
    // Both evaluations break the error down by the rig's parts (the report's table).
    let parts = |metrics: &Path| -> Vec<String> {
        let v: serde_json::Value =
            serde_json::from_slice(&std::fs::read(metrics).unwrap()).unwrap();
        v["parts"]
            .as_array()
            .map(|a| a.iter().map(|p| p["name"].to_string()).collect())
            .unwrap_or_default()
    };
    let initial_parts = parts(&run.join("eval/initial/metrics.json"));
    assert!(initial_parts.len() >= 2, "{initial_parts:?}");
    assert_eq!(parts(&run.join("eval/metrics.json")), initial_parts);
    assert!(
        learned < 0.95 * initial,
        "initial {initial} cm, learned {learned} cm"
    );
}

/// `vinecs carve` on a coarse hull of `anny_cmu0101` (128 cells, 2,000 vertices) with
/// every fourth training frame: closer to the true template than the hull (the web
/// between the thighs and the chest's bulge open in the walk's other poses), smaller,
/// rigged again, the hull kept; a second call does nothing, a bad inset or bone weight
/// and a refined template are refused.
#[test]
fn vinecs_carve_on_anny_brings_the_hull_nearer_the_true_template() {
    let Some(source) = common::shared_data("anny_cmu0101") else {
        return;
    };
    let dir = scratch("anny-carve");
    let cap = dir.join("cap");
    let s = |p: &Path| p.to_string_lossy().into_owned();
    ok(&["import", "folder", &s(&source), "--out", &s(&cap)]);
    let run = dir.join("run");
    ok(&[
        "template",
        &s(&cap),
        "--run",
        &s(&run),
        "--resolution",
        "128",
        "--vertices",
        "2000",
    ]);
    let carve = |run: &Path, extra: &[&str]| {
        let mut args = vec!["carve".to_string(), s(&cap), "--run".into(), s(run)];
        args.extend(extra.iter().map(|a| a.to_string()));
        let args: Vec<&str> = args.iter().map(String::as_str).collect();
        common::vinecs(&args)
    };
    let refused = carve(&run, &["--inset", "20"]);
    assert!(!refused.status.success());
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("inset is 20 pixels"),
        "{refused:?}"
    );
    let refused = carve(&run, &["--bone-weight", "0"]);
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("bone weight is 0"),
        "{refused:?}"
    );
    assert!(!run.join("rig").exists(), "a refused call rigged the run");
    // A refined template is refused: the carving re-meshes the hull.
    let refined = dir.join("refined");
    std::fs::create_dir_all(refined.join("template")).unwrap();
    for f in ["mesh.ply", "template.json"] {
        std::fs::copy(
            run.join("template").join(f),
            refined.join("template").join(f),
        )
        .unwrap();
    }
    std::fs::write(refined.join("template/refine.json"), "{}").unwrap();
    let refused = carve(&refined, &[]);
    assert!(
        String::from_utf8_lossy(&refused.stderr).contains("carve before refining"),
        "{refused:?}"
    );

    let out = carve(&run, &["--stride", "4"]);
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(text.contains("template carved"), "{text}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("template/carve.json")).unwrap()).unwrap();
    eprintln!("{report}");
    assert_eq!(report["frames"], 30);
    assert_eq!(report["observations"], 240);
    let chamfer = |k: usize| report["chamfer_cm"][k].as_f64().unwrap();
    let volume = |k: usize| report["volume_litres"][k].as_f64().unwrap();
    assert!(
        chamfer(1) < 0.93 * chamfer(0),
        "Chamfer {} → {}",
        chamfer(0),
        chamfer(1)
    );
    assert!(
        volume(1) < volume(0),
        "volume {} → {}",
        volume(0),
        volume(1)
    );
    let hull = vinecs_geometry::read_mesh(&run.join("template/single_frame.ply")).unwrap();
    let carved = vinecs_geometry::read_mesh(&run.join("template/mesh.ply")).unwrap();
    assert!(vinecs_geometry::MeshTopology::of(&carved).is_closed_manifold());
    assert_ne!(hull.positions, carved.positions);
    let rig: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("rig/rig.json")).unwrap()).unwrap();
    assert_eq!(
        rig["vertex_count"].as_u64().unwrap() as usize,
        carved.vertex_count(),
        "the carved template was not rigged again"
    );
    let again = carve(&run, &[]);
    assert!(
        String::from_utf8_lossy(&again.stdout).contains("already carved"),
        "{again:?}"
    );
}
