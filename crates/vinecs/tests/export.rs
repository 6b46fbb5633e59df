//! End to end through the `vinecs` binary: a tiny synthetic capture, rigged, exported
//! as .glb (validated when the Khronos validator is installed), a posed OBJ sequence,
//! and the HTML report rendered by headless Chromium without console errors.
//!
//! The binary is the one cargo builds for this test (`CARGO_BIN_EXE_vinecs`); the
//! validator and Chromium are optional outside CI (a visible skip) and required under it.

mod common;

use std::path::Path;
use std::process::Command;
use vinecs_testkit::{scratch, skip};

/// Runs `vinecs args --quiet` in `cwd`, asserts it succeeds, and returns its output.
fn run(args: &[&str], cwd: &Path) -> String {
    let out = Command::new(env!("CARGO_BIN_EXE_vinecs"))
        .args(args)
        .arg("--quiet")
        .current_dir(cwd)
        .output()
        .expect("vinecs runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "vinecs {args:?} failed:\n{text}");
    eprint!("vinecs {}: {text}", args.join(" "));
    text
}

fn validate(glb: &Path) {
    let Some(dir) = std::env::var_os("VINECS_GLTF_VALIDATOR") else {
        return skip("VINECS_GLTF_VALIDATOR not set");
    };
    let script =
        Path::new(env!("CARGO_MANIFEST_DIR")).join("../vinecs-export/tests/validate_gltf.js");
    let out = match Command::new("node")
        .arg(script)
        .arg(glb)
        .env("VINECS_GLTF_VALIDATOR", dir)
        .output()
    {
        Ok(o) => o,
        Err(e) => return skip(&format!("node: {e}")),
    };
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "validator output: {e}: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    eprintln!(
        "validator on {}: {} errors, {} warnings",
        glb.display(),
        report["issues"]["numErrors"],
        report["issues"]["numWarnings"]
    );
    assert_eq!(report["issues"]["numErrors"], 0, "{:#}", report["issues"]);
}

#[test]
fn synth_rig_export_report() {
    let tmp = scratch("export-cli");
    run(&["synth", "--preset", "tiny", "--out", "cap"], &tmp);
    run(&["rig", "cap", "--run", "run"], &tmp);
    let text = run(
        &[
            "export",
            "--run",
            "run",
            "--capture",
            "cap",
            "--glb",
            "out.glb",
            "--morph-frames",
            "4",
        ],
        &tmp,
    );
    assert!(text.contains("4 morph targets"), "{text}");
    validate(&tmp.join("out.glb"));
    let g = gltf::Gltf::open(tmp.join("out.glb")).expect("gltf crate reads it");
    assert_eq!(g.document.animations().count(), 1);
    assert_eq!(g.document.skins().count(), 1);
    let targets: Vec<usize> = g
        .document
        .meshes()
        .flat_map(|m| {
            m.primitives()
                .map(|p| p.morph_targets().count())
                .collect::<Vec<_>>()
        })
        .collect();
    assert!(
        !targets.is_empty() && targets.iter().all(|&t| t == 4),
        "morph targets per primitive: {targets:?}"
    );
    // Posed sequence, OBJ, a frame range.
    run(
        &[
            "export",
            "run",
            "--capture",
            "cap",
            "--frames",
            "2..5",
            "--sequence",
            "seq",
            "--format",
            "obj",
        ],
        &tmp,
    );
    let frames: Vec<_> = (0..3)
        .map(|f| vinecs_geometry::read_obj(&tmp.join(format!("seq/frame_{f:06}.obj"))).unwrap())
        .collect();
    assert!(
        !tmp.join("seq/frame_000003.obj").exists(),
        "2..5 is three frames"
    );
    for m in &frames {
        assert!(m.vertex_count() > 0);
        assert_eq!(m.vertex_count(), frames[0].vertex_count());
        assert_eq!(m.triangles, frames[0].triangles, "one topology, posed");
        assert!(m.positions.iter().flatten().all(|x| x.is_finite()));
    }
    assert_ne!(
        frames[0].positions, frames[2].positions,
        "frames 2 and 4 differ"
    );
    // A partial training log and metrics, as later stages will write them.
    std::fs::create_dir_all(tmp.join("run/train")).unwrap();
    let mut log = String::new();
    for (stage, n) in [("stage1", 30), ("stage2", 20)] {
        for s in 0..n {
            let l = 1.0 / (1.0 + s as f64);
            log.push_str(&format!(
                "{{\"stage\":\"{stage}\",\"step\":{s},\"terms\":{{\"silhouette\":{},\"rendering\":{}}},\"total\":{l},\"seconds\":0.1}}\n",
                l * 0.5,
                l * 0.2 + 0.01
            ));
        }
    }
    log.push_str("{\"stage\":\"stage2\",\"st"); // a line being written
    std::fs::write(tmp.join("run/train/losses.jsonl"), log).unwrap();
    std::fs::write(
        tmp.join("run/train/config.json"),
        r#"{"preset":"tiny","lr":0.001,"widths":[64,64,32,64,64]}"#,
    )
    .unwrap();
    run(&["report", "run", "--capture", "cap"], &tmp);
    let html = std::fs::read_to_string(tmp.join("run/report.html")).unwrap();
    for stage in ["stage1", "stage2"] {
        assert!(
            html.contains(&format!("data-stage=\"{stage}\"")),
            "{stage} plotted"
        );
    }
    for term in ["silhouette", "rendering", "total"] {
        assert!(
            html.contains(&format!("data-series=\"{term}\"")),
            "{term} plotted"
        );
    }
    assert!(
        html.contains("Metrics (eval/metrics.json, eval/initial/metrics.json) not available yet")
    );
    assert!(html.contains("data:image/png;base64,"));
    // The only scripts are the 3D view's: the glb it plays and its player, both inline.
    assert_eq!(
        html.matches("<script").count(),
        2,
        "scripts besides the 3D view's"
    );
    assert!(html.contains("<script id=\"viewer-glb\" type=\"application/octet-stream\">"));
    for external in ["src=\"http", "href=\"http", "<script src", "import("] {
        assert!(!html.contains(external), "external resource: {external}");
    }
    let Some(chrome) = common::chromium() else {
        return;
    };
    let shot = tmp.join("report.png");
    let (_, stderr) = common::chromium_page(
        &chrome,
        &tmp.join("run/report.html"),
        "",
        &tmp.join("chromium"),
        &[
            &format!("--screenshot={}", shot.display()),
            "--window-size=1280,2000",
        ],
    );
    common::assert_no_console_errors(&stderr, "report.html");
    let png = std::fs::read(&shot).expect("screenshot written");
    assert!(png.starts_with(b"\x89PNG") && png.len() > 10_000);
    if std::env::var_os("VINECS_KEEP_REPORT").is_some() {
        tmp.keep();
    }
}
