//! `vinecs train` end to end on the tiny synthetic capture: synth → train (rig made on the
//! fly) → pose --run on another mesh; an ablation run; bench train-step JSON.

use std::path::{Path, PathBuf};
use std::process::Command;
use vinecs_testkit::scratch;

fn bin() -> Command {
    let mut c = Command::new(env!("CARGO_BIN_EXE_vinecs"));
    c.arg("--quiet");
    c
}

fn ok(c: &mut Command) -> String {
    let out = c.output().expect("run vinecs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "{c:?} failed:\n{text}");
    text
}

/// Runs `c`, which must fail; returns its stderr.
fn fails(c: &mut Command) -> String {
    let out = c.output().expect("run vinecs");
    assert!(!out.status.success(), "{c:?} should have failed");
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn short_config(dir: &Path) -> PathBuf {
    let p = dir.join("short.toml");
    std::fs::write(
        &p,
        "views_per_frame = 3\npixels_per_view = 300\n[network]\nhidden = [32, 32, 16, 32, 32]\n[iterations]\nfit = 20\nsilhouette = 10\nalbedo = 8\nshadow = 5\nrefine = 6\n",
    )
    .unwrap();
    p
}

#[test]
fn train_then_pose_with_the_learned_field() {
    let dir = scratch("cli-train-e2e");
    let cap = dir.join("tiny");
    ok(bin().args(["synth", "--preset", "tiny", "--out"]).arg(&cap));
    let run = dir.join("run");
    let cfg = short_config(&dir);
    let text = ok(bin()
        .arg("train")
        .arg(&cap)
        .arg("--run")
        .arg(&run)
        .arg("--config")
        .arg(&cfg));
    assert!(text.contains("test frames"), "{text}");
    for f in [
        "rig/rig.json",
        "train/config.toml",
        "train/losses.jsonl",
        "train/model.json",
        "train/networks.safetensors",
        "train/checkpoints/last.safetensors",
    ] {
        assert!(run.join(f).is_file(), "{f}");
    }
    let lines = std::fs::read_to_string(run.join("train/losses.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 20 + 10 + 8 + 5 + 6);
    let first: serde_json::Value = serde_json::from_str(lines.lines().nth(25).unwrap()).unwrap();
    assert_eq!(first["stage"], "silhouette");
    assert!(first["terms"]["silhouette"].is_number() && first["seconds"].is_number());
    // The report plots every term of every stage of this real log.
    ok(bin().arg("report").arg(&run).arg("--capture").arg(&cap));
    let html = std::fs::read_to_string(run.join("report.html")).unwrap();
    let mut stages: Vec<(String, std::collections::BTreeSet<String>)> = Vec::new();
    for line in lines.lines() {
        let rec: serde_json::Value = serde_json::from_str(line).unwrap();
        let stage = rec["stage"].as_str().unwrap().to_string();
        if stages.last().is_none_or(|(s, _)| *s != stage) {
            stages.push((stage, Default::default()));
        }
        let terms = &mut stages.last_mut().unwrap().1;
        terms.extend(rec["terms"].as_object().unwrap().keys().cloned());
        terms.insert("total".into());
    }
    assert_eq!(stages.len(), 5, "{stages:?}");
    for (stage, terms) in &stages {
        let start = html
            .find(&format!("<div data-stage=\"{stage}\">"))
            .unwrap_or_else(|| panic!("no loss plot for stage {stage}"));
        let plot = &html[start..start + html[start..].find("</svg>").unwrap()];
        for term in terms {
            assert!(
                plot.contains(&format!("data-series=\"{term}\"")),
                "stage {stage}: term {term} missing from the plot"
            );
        }
    }
    // The glb of a trained run carries the learned field's deformation by default (16
    // morph targets); --static-only keeps the bone-heat rig alone.
    let morph_counts = |glb: &Path| -> Vec<usize> {
        let g = gltf::Gltf::open(glb).expect("gltf crate reads it");
        g.document
            .meshes()
            .flat_map(|m| {
                m.primitives()
                    .map(|p| p.morph_targets().count())
                    .collect::<Vec<_>>()
            })
            .collect()
    };
    let learned_glb = dir.join("learned.glb");
    let text = ok(bin()
        .args(["export", "--run"])
        .arg(&run)
        .arg("--capture")
        .arg(&cap)
        .arg("--glb")
        .arg(&learned_glb));
    // 16 targets, or one per frame of a shorter motion (tiny's has 12).
    let frames = std::fs::read_to_string(cap.join("motion.motion"))
        .unwrap()
        .lines()
        .filter(|l| l.trim_start().starts_with(|c: char| c.is_ascii_digit()))
        .count();
    let want = frames.min(16);
    assert!(want > 1, "motion frames: {frames}");
    assert!(text.contains(&format!("{want} morph targets")), "{text}");
    let counts = morph_counts(&learned_glb);
    assert!(
        !counts.is_empty() && counts.iter().all(|&c| c == want),
        "{counts:?}"
    );
    let static_glb = dir.join("static.glb");
    ok(bin()
        .args(["export", "--static-only", "--run"])
        .arg(&run)
        .arg("--capture")
        .arg(&cap)
        .arg("--glb")
        .arg(&static_glb));
    assert!(morph_counts(&static_glb).iter().all(|&c| c == 0));
    assert!(
        std::fs::metadata(&static_glb).unwrap().len()
            < std::fs::metadata(&learned_glb).unwrap().len()
    );
    // Resuming a finished run is a no-op that succeeds.
    ok(bin()
        .arg("train")
        .arg(&cap)
        .arg("--run")
        .arg(&run)
        .arg("--resume"));
    // Pose another mesh (a GT test mesh stands in for another resolution) and the template.
    let out = dir.join("posed");
    let text = ok(bin()
        .args(["pose", "--run"])
        .arg(&run)
        .arg("--motion")
        .arg(cap.join("motion.motion"))
        .args(["--frames", "8..10", "--mesh"])
        .arg(cap.join("gt/template.ply"))
        .arg("--out")
        .arg(&out));
    assert!(text.contains("wrote 2 posed meshes"), "{text}");
    assert!(out.join("frame_000008.ply").is_file());
    // `eval` on a trained run uses the learned field by default: the same figures as
    // evaluating `pose --run`'s meshes of the test frames.
    let toml = std::fs::read_to_string(cap.join("capture.toml")).unwrap();
    let test_range = toml
        .lines()
        .find_map(|l| l.trim().strip_prefix("test = "))
        .unwrap()
        .trim_matches('"')
        .to_string();
    let test_posed = dir.join("posed-test");
    ok(bin()
        .args(["pose", "--run"])
        .arg(&run)
        .arg("--motion")
        .arg(cap.join("motion.motion"))
        .args(["--frames", &test_range, "--out"])
        .arg(&test_posed));
    let chamfer = |extra: &[&str], out: &str| -> f64 {
        let text = ok(bin()
            .arg("eval")
            .arg(&run)
            .arg("--capture")
            .arg(&cap)
            .args(["--no-iou", "--samples", "4000", "--out"])
            .arg(dir.join(out))
            .args(extra));
        let m: serde_json::Value = serde_json::from_str(
            &std::fs::read_to_string(dir.join(out).join("metrics.json")).unwrap(),
        )
        .unwrap();
        assert!(text.contains(m["method"].as_str().unwrap()), "{text}");
        m["mean"]["chamfer_cm"].as_f64().unwrap()
    };
    let learned = chamfer(&[], "eval-learned");
    let from_files = chamfer(&["--posed", test_posed.to_str().unwrap()], "eval-files");
    let initial = chamfer(&["--method", "initial-weights"], "eval-initial");
    assert!(
        (learned - from_files).abs() < 1e-9,
        "{learned} vs {from_files}"
    );
    assert!(
        (learned - initial).abs() > 1e-6,
        "the learned field posed like the initial weights"
    );
    // An ablation: static weights without rendering, 2 views.
    let run2 = dir.join("run-static");
    ok(bin()
        .arg("train")
        .arg(&cap)
        .arg("--run")
        .arg(&run2)
        .arg("--config")
        .arg(&cfg)
        .args(["--ablation", "static,no_rendering,views=2"]));
    let cfg2 = std::fs::read_to_string(run2.join("train/config.toml")).unwrap();
    assert!(
        cfg2.contains("static = true") && cfg2.contains("views = 2"),
        "{cfg2}"
    );
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run2.join("train/model.json")).unwrap())
            .unwrap();
    assert_eq!(model["networks"]["skin"]["inputs"], 39);
    let lines = std::fs::read_to_string(run2.join("train/losses.jsonl")).unwrap();
    assert_eq!(lines.lines().count(), 20 + 10 + 6);
    assert!(!lines.contains("rendering"));
}

#[test]
fn bench_train_step_writes_json() {
    let dir = scratch("cli-train-bench");
    let out = dir.join("ts.json");
    ok(bin()
        .args(["bench", "train-step", "--n", "200", "--views", "3"])
        .args(["--pixels", "700", "--iterations", "4", "--out"])
        .arg(&out));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let runs = v["runs"].as_array().expect("a runs array");
    assert!(!runs.is_empty(), "{v:#}");
    for r in runs {
        assert_eq!(r["config"]["n_points"], 200, "{r:#}");
        assert_eq!(r["config"]["views"], 3, "{r:#}");
        assert_eq!(r["config"]["pixel_samples"], 700, "{r:#}");
        assert_eq!(r["config"]["iterations"], 4, "{r:#}");
        let ms = |k: &str| {
            let x = r[k]
                .as_f64()
                .unwrap_or_else(|| panic!("{k} is not a number: {r:#}"));
            assert!(x.is_finite() && x > 0.0, "{k} = {x}");
            x
        };
        let (min, median, max) = (ms("min_ms"), ms("median_ms"), ms("max_ms"));
        assert!(min <= median && median <= max, "{min} {median} {max}");
        let phases = r["phases_ms"].as_object().expect("phases_ms");
        let names: Vec<&str> = phases.keys().map(String::as_str).collect();
        let mut want = [
            "network",
            "lbs_projection",
            "render_loss",
            "laplacian",
            "backward",
            "optimizer",
        ];
        want.sort();
        assert_eq!(names, want, "{r:#}");
        for (k, p) in phases {
            let p = p.as_f64().unwrap();
            // A phase's median is part of an iteration: no longer than the slowest one.
            assert!(
                p.is_finite() && p >= 0.0 && p <= max,
                "{k} = {p} (max {max})"
            );
        }
        assert!(r["threads"].as_u64().unwrap() >= 1);
        // SkinNet's GEMMs at N = 200, 4 poses, 79 inputs, 256-256-(128 after the skip
        // concatenation)-256-256, 24 joints: forward + two backward GEMMs, 2 flops a MAC.
        let macs = 79 * 256 + 256 * 256 + (256 + 79) * 128 + 128 * 256 + 256 * 256 + 256 * 24;
        let gflop = (macs * 200 * 4) as f64 * 6.0 / 1e9;
        let got = r["matmul_gflop"].as_f64().unwrap();
        assert!((got - gflop).abs() < 1e-12, "{got} vs {gflop}");
        for k in ["loss_first", "loss_last"] {
            let l = r[k].as_f64().unwrap();
            assert!(l.is_finite() && l > 0.0, "{k} = {l}");
        }
        // The floor: the executed matmul FLOPs at the measured GEMM rate.
        let peak = v["gemm_peak"]["gflops"]
            .as_f64()
            .expect("gemm_peak on the CPU");
        let floor = ms("floor_ms");
        let executed = ms("executed_gflop");
        assert!(executed < got, "{executed} vs {got}");
        assert!(
            (floor - executed / peak * 1e3).abs() < 1e-9 * floor,
            "{r:#}"
        );
        let ratio = r["ratio_to_floor"].as_f64().unwrap();
        assert!((ratio - median / floor).abs() < 1e-9 * ratio, "{r:#}");
    }
    assert_eq!(
        v["gemm_peak"]["shape"],
        serde_json::json!([40000, 256, 256])
    );
    assert_eq!(v["gemm_kernel"], v["gemm_peak"]["kernel"]);
}

#[test]
fn bench_gemm_writes_the_rate_of_each_shape() {
    let dir = scratch("cli-gemm-bench");
    let out = dir.join("gemm.json");
    ok(bin()
        .args(["bench", "gemm", "--iterations", "1", "--out"])
        .arg(&out));
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let shapes: Vec<_> = v["runs"]
        .as_array()
        .expect("a runs array")
        .iter()
        .map(|r| {
            let g = r["gflops"].as_f64().unwrap();
            let ms = r["median_ms"].as_f64().unwrap();
            let [m, k, n] = [0, 1, 2].map(|i| r["shape"][i].as_f64().unwrap());
            assert!((g - 2.0 * m * k * n / (ms * 1e6)).abs() < 1e-9 * g, "{r:#}");
            assert!(["avx512f", "fma", "scalar"].contains(&r["kernel"].as_str().unwrap()));
            r["shape"].clone()
        })
        .collect();
    assert_eq!(
        shapes,
        [
            serde_json::json!([40000, 256, 256]),
            serde_json::json!([4096, 4096, 4096])
        ]
    );
    assert!(v["machine"].as_str().unwrap().contains("cores"), "{v:#}");
}

#[test]
fn bench_train_step_refuses_an_empty_workload() {
    let out = bin()
        .args(["bench", "train-step", "--n", "200", "--pixels", "0"])
        .output()
        .expect("run vinecs");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{err}");
    assert!(
        err.contains("--pixels") && err.contains("at least 1"),
        "{err}"
    );
}

/// The tiny capture, a `runs` folder whose `base` holds a coarse template (it keeps the
/// tests short; the bench reuses a base it finds), and the short training config.
fn quality_scene(dir: &Path) -> (PathBuf, PathBuf, PathBuf) {
    let cap = dir.join("tiny");
    ok(bin().args(["synth", "--preset", "tiny", "--out"]).arg(&cap));
    let runs = dir.join("runs");
    ok(bin()
        .arg("template")
        .arg(&cap)
        .arg("--run")
        .arg(runs.join("base"))
        .args(["--resolution", "64", "--vertices", "600"]));
    (cap, runs, short_config(dir))
}

/// `bench quality --preset --config --seed` trains every row with them, the row's own
/// ablation on top, and records them in the JSON.
#[test]
fn bench_quality_trains_rows_with_the_given_preset_config_and_seed() {
    let dir = scratch("cli-train-quality");
    let (cap, runs, cfg) = quality_scene(&dir);
    let json = dir.join("quality.json");
    let text = ok(bin()
        .args([
            "bench",
            "quality",
            "--rows",
            "initial,static",
            "--preset",
            "medium",
        ])
        .args(["--seed", "3", "--capture"])
        .arg(&cap)
        .arg("--runs")
        .arg(&runs)
        .arg("--config")
        .arg(&cfg)
        .arg("--out")
        .arg(&json));
    assert!(text.contains("static"), "{text}");
    let config = std::fs::read_to_string(runs.join("static/train/config.toml")).unwrap();
    let lines: Vec<&str> = config.lines().map(str::trim).collect();
    for want in [
        "preset = \"medium\"",
        "seed = 3",
        "static = true",
        "silhouette = 10",
        // medium's own supervision where the override file is silent.
        "contour_pixels_per_view = 800",
        "silhouette_target = \"mask_edge\"",
        "silhouette_inset = 0.25",
    ] {
        assert!(lines.contains(&want), "{want} not in\n{config}");
    }
    let v: serde_json::Value = serde_json::from_slice(&std::fs::read(&json).unwrap()).unwrap();
    assert_eq!(v["preset"], "medium");
    assert_eq!(v["seed"], 3);
    let names: Vec<&str> = v["table"]["rows"]
        .as_array()
        .unwrap()
        .iter()
        .map(|r| r["name"].as_str().unwrap())
        .collect();
    assert_eq!(names, ["initial", "static"], "{v}");
    // Table 3's order is checked between the two rows present: one link.
    let chamfer = |i: usize| v["table"]["rows"][i]["chamfer_cm"].as_f64().unwrap();
    let order = v["table"]["order"].as_array().unwrap();
    assert_eq!(order.len(), 1, "{v}");
    assert_eq!(
        (order[0]["above"].as_str(), order[0]["below"].as_str()),
        (Some("initial"), Some("static"))
    );
    assert_eq!(order[0]["holds"], chamfer(1) < chamfer(0));
    let md = std::fs::read_to_string(runs.join("quality.md")).unwrap();
    assert!(md.contains("Expected order by Chamfer, worst first: initial > static > no_rendering > albedo_only > ours."), "{md}");
}

/// `bench quality --seeds`: one base for every seed, each seed's rows in their own folder
/// and config, and a top-level table whose mean is the seeds' average; a second call
/// retrains nothing.
#[test]
fn bench_quality_over_seeds_shares_the_base_and_reports_the_mean() {
    let dir = scratch("cli-train-quality-seeds");
    let (cap, runs, cfg) = quality_scene(&dir);
    let json = dir.join("quality.json");
    let call = || {
        ok(bin()
            .args([
                "bench",
                "quality",
                "--rows",
                "initial,static,static_no_rendering",
            ])
            .args(["--seeds", "3,4", "--capture"])
            .arg(&cap)
            .arg("--runs")
            .arg(&runs)
            .arg("--config")
            .arg(&cfg)
            .arg("--out")
            .arg(&json))
    };
    call();
    let read = |p: &Path| -> serde_json::Value {
        serde_json::from_slice(&std::fs::read(p).unwrap()).unwrap()
    };
    let mut per_seed = Vec::new();
    for seed in [3, 4] {
        let row_dir = runs.join(format!("seed{seed}"));
        let config = std::fs::read_to_string(row_dir.join("static/train/config.toml")).unwrap();
        assert!(
            config.lines().any(|l| l.trim() == format!("seed = {seed}")),
            "{config}"
        );
        assert!(!row_dir.join("base").exists(), "the base is shared");
        let both =
            std::fs::read_to_string(row_dir.join("static_no_rendering/train/config.toml")).unwrap();
        for want in ["static = true", "no_rendering = true"] {
            assert!(
                both.lines().any(|l| l.trim() == want),
                "{want} not in\n{both}"
            );
        }
        per_seed.push(read(&row_dir.join("quality.json")));
    }
    let chamfer = |t: &serde_json::Value, i: usize| t["rows"][i]["chamfer_cm"].as_f64().unwrap();
    // The initial weights are not trained: the same on every seed.
    assert_eq!(chamfer(&per_seed[0], 0), chamfer(&per_seed[1], 0));
    let v = read(&json);
    assert_eq!(v["seeds"], serde_json::json!([3, 4]));
    let table = &v["table"];
    assert_eq!(table["format"], "vinecs-quality-seeds");
    let mean = (chamfer(&per_seed[0], 1) + chamfer(&per_seed[1], 1)) / 2.0;
    assert!((chamfer(&table["mean"], 1) - mean).abs() < 1e-12, "{table}");
    assert_eq!(
        table["rows"][1]["chamfer_cm"],
        serde_json::json!([chamfer(&per_seed[0], 1), chamfer(&per_seed[1], 1)])
    );
    let vs = table["rows"][1]["vs"]["initial"].as_f64().unwrap();
    assert!((vs - 100.0 * (mean / chamfer(&per_seed[0], 0) - 1.0)).abs() < 1e-9);
    let md = std::fs::read_to_string(runs.join("quality.md")).unwrap();
    assert!(
        md.contains("| Method | seed 3 | seed 4 | mean Chamfer"),
        "{md}"
    );
    assert!(
        md.contains("- On the mean: ") && md.contains("- Seed 4: "),
        "{md}"
    );
    // Called again, the trained rows are evaluated, not retrained.
    let networks = runs.join("seed3/static/train/networks.safetensors");
    let before = std::fs::metadata(&networks).unwrap().modified().unwrap();
    call();
    assert_eq!(
        std::fs::metadata(&networks).unwrap().modified().unwrap(),
        before
    );
    // The same figures (the times are the new evaluation's).
    assert_eq!(read(&json)["table"]["rows"], table["rows"]);
    // Two spellings of one seed, or both flags, are refused.
    let e = fails(
        bin()
            .args(["bench", "quality", "--seeds", "3,3", "--capture"])
            .arg(&cap)
            .arg("--runs")
            .arg(&runs),
    );
    assert!(e.contains("seed 3 is given twice"), "{e}");
    let e = fails(
        bin()
            .args([
                "bench",
                "quality",
                "--seeds",
                "3",
                "--seed",
                "3",
                "--capture",
            ])
            .arg(&cap),
    );
    assert!(e.contains("--seed"), "{e}");
    // A misspelt row fails before any template is built.
    let fresh = dir.join("fresh");
    let e = fails(
        bin()
            .args([
                "bench",
                "quality",
                "--rows",
                "initial,oursx",
                "--seeds",
                "3",
                "--capture",
            ])
            .arg(&cap)
            .arg("--runs")
            .arg(&fresh),
    );
    assert!(e.contains("unknown row `oursx`"), "{e}");
    assert!(
        !fresh.join("base").exists(),
        "no template for a refused call"
    );
}

/// `vinecs refine` on a 4-view visual hull of the tiny capture that tolerates one view
/// outright (`--always-tolerate`: phantom volumes between the views): the fit carves inward (the template's distance to the true surface, M2S,
/// falls), no vertex ends outside the hull by more than the recorded margin (a margin
/// out of range is refused first), the mesh
/// stays closed and manifold, the hull is kept, the run is rigged again,
/// and a second call leaves the refined template alone.
#[test]
fn refine_carves_the_hull_with_every_training_frame() {
    let dir = scratch("cli-train-refine");
    let cap = dir.join("tiny");
    ok(bin().args(["synth", "--preset", "tiny", "--out"]).arg(&cap));
    let run = dir.join("run");
    ok(bin()
        .arg("template")
        .arg(&cap)
        .arg("--run")
        .arg(&run)
        .args([
            "--resolution",
            "64",
            "--vertices",
            "600",
            "--always-tolerate",
        ]));
    // A margin outside [0, 2] pixels is refused before anything is written.
    let refused = fails(
        bin()
            .arg("refine")
            .arg(&cap)
            .arg("--run")
            .arg(&run)
            .args(["--margin", "3"]),
    );
    assert!(refused.contains("margin is 3 pixels"), "{refused}");
    assert!(!run.join("rig").exists(), "a refused call rigged the run");
    // The tiny capture's masks have grey edges (no margin by default); the margin is
    // asked for here so that the inflation is exercised.
    let text = ok(bin().arg("refine").arg(&cap).arg("--run").arg(&run).args([
        "--iterations",
        "150",
        "--fit",
        "30",
        "--margin",
        "0.15",
    ]));
    assert!(text.contains("template refined"), "{text}");
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("template/refine.json")).unwrap()).unwrap();
    eprintln!("{report}");
    assert_eq!(report["closed_manifold"], true);
    let m2s = |k: usize| report["m2s_s2m_cm"][k][0].as_f64().unwrap();
    assert!(m2s(1) < 0.9 * m2s(0), "M2S {} → {}", m2s(0), m2s(1));
    let (before, after) = (
        report["chamfer_cm_before"].as_f64().unwrap(),
        report["chamfer_cm_after"].as_f64().unwrap(),
    );
    assert!(after < before, "Chamfer {before} → {after}");
    // The hull is kept, same topology; the refined vertices moved, none outward by more
    // than the margin the hull was inflated by (a fraction of a pixel, in metres).
    let hull = vinecs_geometry::read_mesh(&run.join("template/hull.ply")).unwrap();
    let refined = vinecs_geometry::read_mesh(&run.join("template/mesh.ply")).unwrap();
    assert_eq!(hull.triangles, refined.triangles);
    let margin = report["margin"][1].as_f64().unwrap() as f32;
    assert_eq!(report["margin"][0].as_f64().unwrap() as f32, 0.15);
    assert_eq!(report["mask_coverage"], true);
    assert!((0.0005..0.01).contains(&margin), "margin {margin} m");
    let normals = vinecs_geometry::normals::vertex_normals(&hull);
    let mut moved = 0;
    for ((a, b), n) in hull.positions.iter().zip(&refined.positions).zip(&normals) {
        let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
        let along = d[0] * n[0] + d[1] * n[1] + d[2] * n[2];
        assert!(along <= margin + 1e-5, "a vertex moved outward by {along}");
        moved += usize::from(along < -1e-3);
    }
    assert!(moved > hull.vertex_count() / 4, "{moved} vertices moved");
    let rig = std::fs::metadata(run.join("rig/rig.json"))
        .unwrap()
        .modified()
        .unwrap();
    let mesh = std::fs::metadata(run.join("template/mesh.ply"))
        .unwrap()
        .modified()
        .unwrap();
    assert!(rig >= mesh, "the refined template was not rigged again");
    let again = ok(bin().arg("refine").arg(&cap).arg("--run").arg(&run));
    assert!(again.contains("already refined"), "{again}");
}

/// An inward displacement field trained on a rig made with `rig --template` (the run has no
/// `template/mesh.ply`) takes its normals from the rig's template when it poses.
#[test]
fn an_inward_field_poses_the_rigs_template_when_the_run_has_none() {
    let dir = scratch("cli-train-inward");
    let cap = dir.join("tiny");
    ok(bin().args(["synth", "--preset", "tiny", "--out"]).arg(&cap));
    let template = dir.join("elsewhere.ply");
    std::fs::copy(cap.join("gt/template.ply"), &template).unwrap();
    let run = dir.join("run");
    ok(bin()
        .arg("rig")
        .arg(&cap)
        .arg("--run")
        .arg(&run)
        .arg("--template")
        .arg(&template));
    let config = dir.join("inward.toml");
    std::fs::write(
        &config,
        "displacement_inward = true\nviews_per_frame = 3\npixels_per_view = 300\n[network]\nhidden = [32, 32, 16, 32, 32]\n[iterations]\nfit = 10\nsilhouette = 10\nalbedo = 4\nshadow = 4\nrefine = 4\n",
    )
    .unwrap();
    ok(bin()
        .arg("train")
        .arg(&cap)
        .arg("--run")
        .arg(&run)
        .arg("--config")
        .arg(&config)
        .args(["--ablation", "displacement", "--quiet"]));
    assert!(!run.join("template/mesh.ply").exists());
    let text = ok(bin()
        .arg("eval")
        .arg(&run)
        .arg("--capture")
        .arg(&cap)
        .args(["--no-iou", "--samples", "20000", "--quiet"]));
    assert!(text.contains("learned on"), "{text}");
    let m: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("eval/metrics.json")).unwrap()).unwrap();
    let chamfer = m["mean"]["chamfer_cm"].as_f64().unwrap();
    // Inward offsets of a few steps on the true template: near its own posed error.
    assert!(chamfer.is_finite() && chamfer < 3.0, "{chamfer}");
    // The report lists the evaluation by body part, one row per part of the rig.
    let parts = m["parts"].as_array().unwrap();
    assert!(!parts.is_empty());
    ok(bin().arg("report").arg(&run).arg("--capture").arg(&cap));
    let html = std::fs::read_to_string(run.join("report.html")).unwrap();
    let table = &html[html.find("By body part").expect("a part table")..];
    let table = &table[..table.find("</table>").unwrap()];
    for p in parts {
        let name = p["name"].as_str().unwrap();
        assert!(
            table.contains(&format!("<tr><td>{name}</td>")),
            "{name}: {table}"
        );
    }
}
