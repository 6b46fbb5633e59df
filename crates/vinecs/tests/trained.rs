//! What a trained run hands to other tools, checked in those tools: the glb in Blender
//! (what Blender shows equals `vinecs pose --run`), the exported network in an independent
//! evaluator (plain Rust here, NumPy through `tools/field_forward.py`), and the report's
//! 3D view in headless Chromium.

mod common;
use common::{scratch, vinecs_ok};

use std::path::{Path, PathBuf};
use std::process::Command;
use std::sync::OnceLock;
use vinecs_testkit::optional_tool;

/// A tiny capture and a short training of it, made once for the tests of this file.
struct Trained {
    capture: PathBuf,
    run: PathBuf,
}

fn trained() -> &'static Trained {
    static TRAINED: OnceLock<Trained> = OnceLock::new();
    TRAINED.get_or_init(|| {
        let dir = scratch("trained-fixture").keep();
        let capture = dir.join("tiny");
        vinecs_ok(&["synth", "--preset", "tiny", "--out", s(&capture)]);
        let config = dir.join("short.toml");
        std::fs::write(
            &config,
            "views_per_frame = 3\npixels_per_view = 300\n[network]\nhidden = [32, 32, 16, 32, 32]\n[iterations]\nfit = 200\nsilhouette = 10\nalbedo = 8\nshadow = 5\nrefine = 6\n",
        )
        .unwrap();
        let run = dir.join("run");
        vinecs_ok(&[
            "train",
            s(&capture),
            "--run",
            s(&run),
            "--config",
            s(&config),
        ]);
        Trained { capture, run }
    })
}

fn s(p: &Path) -> &str {
    p.to_str().expect("a UTF-8 path")
}

fn motion_frames(capture: &Path) -> usize {
    std::fs::read_to_string(capture.join("motion.motion"))
        .unwrap()
        .lines()
        .filter(|l| l.trim_start().starts_with(|c: char| c.is_ascii_digit()))
        .count()
}

/// Per-frame vertex positions Blender evaluates for `glb` (tools/blender_pose_check.py).
fn blender_frames(blender: &str, glb: &Path, frames: &[usize], out: &Path) -> Vec<Vec<[f32; 3]>> {
    let script = vinecs_testkit::workspace_root().join("tools/blender_pose_check.py");
    let list: Vec<String> = frames.iter().map(|f| f.to_string()).collect();
    let o = Command::new(blender)
        .args([
            "-b",
            "--factory-startup",
            "--python-exit-code",
            "1",
            "--python",
        ])
        .arg(&script)
        .arg("--")
        .arg(glb)
        .arg(out)
        .arg(list.join(","))
        .output()
        .expect("blender runs");
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    assert!(
        o.status.success() && out.is_file(),
        "blender failed:\n{text}"
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out).unwrap()).unwrap();
    frames
        .iter()
        .map(|f| {
            v["frames"][f.to_string()]
                .as_array()
                .unwrap_or_else(|| panic!("frame {f} missing:\n{text}"))
                .iter()
                .map(|p| {
                    let c: Vec<f32> = p
                        .as_array()
                        .unwrap()
                        .iter()
                        .map(|x| x.as_f64().unwrap() as f32)
                        .collect();
                    [c[0], c[1], c[2]]
                })
                .collect()
        })
        .collect()
}

fn max_distance(a: &[[f32; 3]], b: &[[f32; 3]]) -> f32 {
    assert_eq!(a.len(), b.len(), "vertex counts differ");
    a.iter()
        .zip(b)
        .map(|(p, q)| {
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2) + (p[2] - q[2]).powi(2)).sqrt()
        })
        .fold(0.0, f32::max)
}

/// Blender's headless glTF import of a trained run's glb, played frame by frame, shows
/// what `vinecs pose --run` computes, to float precision at the frames baked as morph
/// targets (every frame by default on this short motion).
#[test]
fn blender_shows_what_pose_run_computes() {
    let Some(blender) = optional_tool(&["blender"], "VINECS_REQUIRE_BLENDER") else {
        return;
    };
    let t = trained();
    let dir = scratch("trained-blender");
    let frames = motion_frames(&t.capture);
    let all: Vec<usize> = (0..frames).collect();
    let posed = dir.join("posed");
    vinecs_ok(&[
        "pose",
        "--run",
        s(&t.run),
        "--motion",
        s(&t.capture.join("motion.motion")),
        "--out",
        s(&posed),
    ]);
    let ours: Vec<Vec<[f32; 3]>> = all
        .iter()
        .map(|f| {
            vinecs_geometry::read_ply(&posed.join(format!("frame_{f:06}.ply")))
                .unwrap()
                .positions
        })
        .collect();
    let export = |name: &str, extra: &[&str]| -> PathBuf {
        let glb = dir.join(name);
        let mut args = vec!["export", "--run", s(&t.run), "--capture", s(&t.capture)];
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--glb", s(&glb)]);
        vinecs_ok(&args);
        glb
    };
    // The default export: one morph target per frame of this 12-frame motion.
    let every = export("every.glb", &[]);
    let seen = blender_frames(&blender, &every, &all, &dir.join("every.json"));
    let worst = all
        .iter()
        .map(|&f| max_distance(&seen[f], &ours[f]))
        .fold(0.0, f32::max);
    eprintln!("blender vs pose --run, every frame a morph target: max {worst:.2e} m");
    assert!(worst < 1e-5, "{worst} m");
    // Four morph targets: exact where sampled, blended between.
    let four = export("four.glb", &["--morph-frames", "4"]);
    let sampled = vinecs_export::sample_frames(frames, 4);
    let seen = blender_frames(&blender, &four, &all, &dir.join("four.json"));
    let rigid = export("static.glb", &["--static-only"]);
    let seen_static = blender_frames(&blender, &rigid, &all, &dir.join("static.json"));
    let (mut at_samples, mut between, mut between_static) = (0.0f32, 0.0f32, 0.0f32);
    for &f in &all {
        let d = max_distance(&seen[f], &ours[f]);
        if sampled.contains(&f) {
            at_samples = at_samples.max(d);
        } else {
            between = between.max(d);
            between_static = between_static.max(max_distance(&seen_static[f], &ours[f]));
        }
    }
    eprintln!(
        "4 morph targets at frames {sampled:?}: max {at_samples:.2e} m there, {between:.4} m \
         between them (static rig alone: {between_static:.4} m)"
    );
    assert!(at_samples < 1e-5, "{at_samples} m");
    // Between samples the targets' weights blend linearly: a fidelity figure only (this
    // random-walk motion jumps between frames), reported in docs/benchmarks.md.
    assert!(between.is_finite() && between_static.is_finite());
}

/// Tensors of a safetensors file (F32), read by hand as docs/network-format.md describes.
fn read_safetensors(path: &Path) -> std::collections::BTreeMap<String, (Vec<usize>, Vec<f64>)> {
    let bytes = std::fs::read(path).unwrap();
    let n = u64::from_le_bytes(bytes[..8].try_into().unwrap()) as usize;
    let header: serde_json::Value = serde_json::from_slice(&bytes[8..8 + n]).unwrap();
    let body = &bytes[8 + n..];
    let mut out = std::collections::BTreeMap::new();
    for (name, t) in header.as_object().unwrap() {
        if name == "__metadata__" {
            continue;
        }
        assert_eq!(t["dtype"], "F32", "{name}");
        let shape: Vec<usize> = t["shape"]
            .as_array()
            .unwrap()
            .iter()
            .map(|v| v.as_u64().unwrap() as usize)
            .collect();
        let (a, b) = (
            t["data_offsets"][0].as_u64().unwrap() as usize,
            t["data_offsets"][1].as_u64().unwrap() as usize,
        );
        let data = body[a..b]
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()) as f64)
            .collect();
        out.insert(name.clone(), (shape, data));
    }
    out
}

/// SkinNet's weights for one point, from the documented formula alone (f64).
fn skin_weights(
    model: &serde_json::Value,
    nets: &std::collections::BTreeMap<String, (Vec<usize>, Vec<f64>)>,
    point: &[f64],
    pose: &[f64],
) -> Vec<f64> {
    let beta = model["beta"].as_f64().unwrap();
    let mut input: Vec<f64> = point.to_vec();
    for k in 0..model["pe_frequencies"].as_u64().unwrap() {
        let f = std::f64::consts::PI * (1u64 << k) as f64;
        input.extend(point.iter().map(|x| (f * x).sin()));
        input.extend(point.iter().map(|x| (f * x).cos()));
    }
    if model["networks"]["skin"]["inputs"].as_u64().unwrap() as usize != input.len() {
        input.extend_from_slice(pose);
    }
    let layer = |name: &str, x: &[f64]| -> Vec<f64> {
        let (shape, v) = &nets[&format!("{name}.v")];
        let g = &nets[&format!("{name}.g")].1;
        let b = &nets[&format!("{name}.b")].1;
        assert_eq!(shape[1], x.len(), "{name}");
        (0..shape[0])
            .map(|o| {
                let row = &v[o * shape[1]..(o + 1) * shape[1]];
                let norm = row.iter().map(|r| r * r).sum::<f64>().sqrt();
                g[o] / norm * row.iter().zip(x).map(|(r, x)| r * x).sum::<f64>() + b[o]
            })
            .collect()
    };
    let skip = model["skip_layer"].as_u64().map(|s| s as usize);
    let mut h = input.clone();
    for i in 0..model["hidden"].as_array().unwrap().len() {
        if skip == Some(i) && i > 0 {
            h.extend_from_slice(&input);
        }
        h = layer(&format!("skin.hidden.{i}"), &h)
            .into_iter()
            .map(|y| ((beta * y).max(0.0) + (-(beta * y).abs()).exp().ln_1p()) / beta)
            .collect();
    }
    let logits = layer("skin.output", &h);
    let top = logits.iter().cloned().fold(f64::MIN, f64::max);
    let e: Vec<f64> = logits.iter().map(|l| (l - top).exp()).collect();
    let sum: f64 = e.iter().sum();
    e.into_iter().map(|x| x / sum).collect()
}

/// `export --network` writes a field another runtime can evaluate from the files and
/// docs/network-format.md alone: an evaluator written here from that page, and NumPy's
/// `tools/field_forward.py`, reproduce the weights vinecs poses with.
#[test]
fn the_exported_network_reproduces_the_learned_weights() {
    let t = trained();
    let out = scratch("trained-network").join("field");
    let text = vinecs_ok(&[
        "export",
        "--run",
        s(&t.run),
        "--capture",
        s(&t.capture),
        "--network",
        s(&out),
    ]);
    assert!(text.contains("reference weights"), "{text}");
    let model: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("model.json")).unwrap()).unwrap();
    let nets = read_safetensors(&out.join(model["parameters_file"].as_str().unwrap()));
    let reference = read_safetensors(&out.join("reference.safetensors"));
    let (pshape, points) = &reference["points"];
    let (fshape, features) = &reference["pose_features"];
    let (wshape, weights) = &reference["weights"];
    let frames = &reference["reference_frames"].1;
    let template = vinecs_geometry::read_ply(&out.join("template.ply")).unwrap();
    assert_eq!(pshape, &vec![template.positions.len(), 3]);
    assert_eq!(fshape[0], motion_frames(&t.capture));
    assert_eq!(fshape[1], model["pose_dim"].as_u64().unwrap() as usize);
    let joints = model["skinning_joints"].as_array().unwrap().len();
    assert_eq!(wshape, &vec![frames.len(), pshape[0], joints]);
    let mut worst = 0.0f64;
    for (k, &frame) in frames.iter().enumerate() {
        let pose = &features[frame as usize * fshape[1]..(frame as usize + 1) * fshape[1]];
        for i in 0..pshape[0] {
            let w = skin_weights(&model, &nets, &points[i * 3..i * 3 + 3], pose);
            let want = &weights[(k * pshape[0] + i) * joints..(k * pshape[0] + i + 1) * joints];
            for (a, b) in w.iter().zip(want) {
                let d = (a - b).abs();
                assert!(d.is_finite(), "point {i}: weight {a} vs {b}");
                worst = worst.max(d);
            }
        }
    }
    eprintln!("independent evaluator vs vinecs: max |weight difference| {worst:.2e}");
    assert!(worst < 1e-4, "{worst}");
    // The weights differ between reference frames: the field is pose-dependent.
    let frame_size = pshape[0] * joints;
    let spread = (0..frame_size)
        .map(|i| (weights[i] - weights[frame_size + i]).abs())
        .fold(0.0f64, f64::max);
    assert!(spread > 1e-4, "{spread}");
    // NumPy, where the system Python has it (Debian's python3-numpy, as for Blender).
    let python = ["/usr/bin/python3", "python3"].into_iter().find(|p| {
        Command::new(p)
            .args(["-c", "import numpy"])
            .output()
            .is_ok_and(|o| o.status.success())
    });
    match python {
        None => eprintln!("SKIPPED: NumPy check (no python3 with numpy)"),
        Some(p) => {
            let script = vinecs_testkit::workspace_root().join("tools/field_forward.py");
            let o = Command::new(p).arg(&script).arg(&out).output().unwrap();
            let text = String::from_utf8_lossy(&o.stdout);
            eprintln!("{text}");
            assert!(
                o.status.success(),
                "{text}{}",
                String::from_utf8_lossy(&o.stderr)
            );
        }
    }
}

/// Luminance mean and variance of the `rect` (x, y, w, h) of a PNG screenshot.
fn region_stats(png: &Path, rect: [u32; 4]) -> (f64, f64, Vec<f32>) {
    let im = vinecs_capture::image::read_rgb(png).unwrap();
    let [x0, y0, w, h] = rect;
    assert!(
        x0 + w <= im.width && y0 + h <= im.height,
        "{rect:?} outside {}x{}",
        im.width,
        im.height
    );
    let mut lum = Vec::new();
    for y in y0..y0 + h {
        for x in x0..x0 + w {
            let c = im.pixels[(y * im.width + x) as usize];
            lum.push((c[0] + c[1] + c[2]) / 3.0);
        }
    }
    let n = lum.len() as f64;
    let mean = lum.iter().map(|&l| l as f64).sum::<f64>() / n;
    let var = lum.iter().map(|&l| (l as f64 - mean).powi(2)).sum::<f64>() / n;
    (mean, var, lum)
}

/// The report of a trained run, in headless Chromium: no console errors, the 3D view
/// draws the inlined glb (its canvas is not blank in a screenshot), and its learned mode
/// (morph targets on) draws a different body than the static rig at the same frame.
#[test]
fn the_report_3d_view_plays_the_learned_character_in_chromium() {
    let t = trained();
    let dir = scratch("trained-report");
    // Evaluations in a copy of the run (the fixture stays as trained): the initial weights
    // and the learned field with error maps on one colour scale, and a second "run" for
    // the metrics table's comparison rows.
    let run = dir.join("run");
    vinecs_testkit::copy_dir(&t.run, &run);
    let eval = |extra: &[&str], out: &Path| {
        let mut args = vec!["eval", s(&run), "--capture", s(&t.capture), "--no-iou"];
        args.extend_from_slice(&["--samples", "3000", "--error-maps", "--error-max-cm", "2"]);
        args.extend_from_slice(extra);
        args.extend_from_slice(&["--out", s(out)]);
        vinecs_ok(&args);
    };
    eval(&["--method", "initial-weights"], &run.join("eval/initial"));
    eval(&[], &run.join("eval"));
    let page = dir.join("report.html");
    let compare = format!("again={}", s(&run));
    vinecs_ok(&[
        "report",
        s(&run),
        "--capture",
        s(&t.capture),
        "--compare",
        &compare,
        "--out",
        s(&page),
    ]);
    let html = std::fs::read_to_string(&page).unwrap();
    let metrics =
        &html[html.find("id=\"metrics\"").unwrap()..html.find("id=\"overlays\"").unwrap()];
    // The page opens on the result: initial → learned, and links to every section.
    let head = &html[..html.find("<h2").unwrap()];
    assert!(
        head.contains("<tr><th>result</th>") && head.contains(" cm → "),
        "{head:.1500}"
    );
    for id in [
        "metrics",
        "interactive-3d-view",
        "overlays",
        "error-maps",
        "loss-curves",
    ] {
        assert!(
            head.contains(&format!("href=\"#{id}\"")),
            "no link to #{id}"
        );
    }
    let rows: Vec<&str> = [
        "initial bone-heat weights",
        "again",
        "learned skinning field",
    ]
    .into_iter()
    .filter(|r| metrics.contains(&format!("<tr><td>{r}</td>")))
    .collect();
    assert_eq!(rows.len(), 3, "metrics rows: {rows:?}");
    assert!(
        metrics.contains("learned skinning field against again: +0.0 %"),
        "{metrics:.2000}"
    );
    let maps = &html
        [html.find("id=\"error-maps\"").unwrap()..html.find("id=\"skinning-weights\"").unwrap()];
    assert!(maps.contains("one colour scale: 0 → 2 cm"), "{maps:.600}");
    let initial_maps = maps.matches("<figcaption>initial · error_").count();
    assert!(
        initial_maps > 0 && initial_maps == maps.matches("<figcaption>learned · error_").count()
    );
    for id in [
        "interactive-3d-view",
        "viewer-canvas",
        "viewer-glb",
        "viewer-play",
        "viewer-learned",
    ] {
        assert!(html.contains(&format!("id=\"{id}\"")), "no #{id}");
    }
    assert!(html.contains("silhouette IoU"), "no learned overlays");
    let Some(chrome) = common::chromium() else {
        return;
    };
    let canvas_attr = |dom: &str, name: &str| -> String {
        let c = &dom[dom
            .find("<canvas id=\"viewer-canvas\"")
            .expect("canvas in the DOM")..];
        let c = &c[..c.find('>').unwrap()];
        let key = format!("{name}=\"");
        let v = &c[c.find(&key).unwrap_or_else(|| panic!("no {name} in {c}")) + key.len()..];
        v[..v.find('"').unwrap()].to_string()
    };
    // vinecs's positions at frame 5: the learned field, and static LBS with the rig's
    // weights.
    let posed = dir.join("posed");
    let motion = t.capture.join("motion.motion");
    let t = &Trained {
        capture: t.capture.clone(),
        run: run.clone(),
    };
    vinecs_ok(&[
        "pose",
        "--run",
        s(&t.run),
        "--motion",
        s(&motion),
        "--frames",
        "5..6",
        "--out",
        s(&posed.join("learned")),
    ]);
    vinecs_ok(&[
        "export",
        "--run",
        s(&t.run),
        "--capture",
        s(&t.capture),
        "--frames",
        "5..6",
        "--skinning",
        "lbs",
        "--sequence",
        s(&posed.join("static")),
    ]);
    let expected: Vec<Vec<[f32; 3]>> = ["learned", "static"]
        .iter()
        .map(|m| {
            let dir = posed.join(m);
            let file = std::fs::read_dir(&dir)
                .unwrap()
                .next()
                .unwrap()
                .unwrap()
                .path();
            vinecs_geometry::read_ply(&file).unwrap().positions
        })
        .collect();
    let mut crops = Vec::new();
    for (k, mode) in ["learned", "static"].iter().enumerate() {
        let fragment = format!("#frame=5&mode={mode}&probe=64");
        let (dom, stderr) = common::chromium_page(
            &chrome,
            &page,
            &fragment,
            &dir.join(format!("profile-dom-{k}")),
            // The screenshot's width: the canvas's page position depends on it.
            &[
                "--virtual-time-budget=5000",
                "--window-size=1280,2000",
                "--dump-dom",
            ],
        );
        common::assert_no_console_errors(&stderr, mode);
        assert_eq!(canvas_attr(&dom, "data-status"), "drawn", "{mode}");
        let errors = &dom[dom.find("<pre id=\"viewer-errors\">").unwrap()..];
        assert!(
            errors.starts_with("<pre id=\"viewer-errors\"></pre>"),
            "{errors:.300}"
        );
        assert!(
            dom.contains(&format!("frame 6 / {}", motion_frames(&t.capture))),
            "{mode}"
        );
        // What the page's player computed for frame 5 equals vinecs's own posing: the
        // learned field with the morph targets on, the static rig's LBS without.
        let probe: Vec<[f32; 3]> = canvas_attr(&dom, "data-probe")
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect::<Vec<f32>>()
            .chunks_exact(3)
            .map(|c| [c[0], c[1], c[2]])
            .collect();
        let worst = max_distance(&probe, &expected[k][..probe.len()]);
        eprintln!(
            "3D view, {mode}: player vs vinecs at frame 5, max {worst:.2e} m over {} vertices",
            probe.len()
        );
        // Static: the glb keeps each vertex's 8 largest weights where the sequence uses
        // all (measured 2.8e-4 m); learned: the morph targets absorb that (7.8e-7 m).
        let tolerance = if *mode == "learned" { 1e-5 } else { 1e-3 };
        assert!(probe.len() == 64 && worst < tolerance, "{mode}: {worst} m");
        let rect: Vec<u32> = canvas_attr(&dom, "data-rect")
            .split(',')
            .map(|v| v.parse().unwrap())
            .collect();
        // Inside the canvas's border, in a window tall enough to hold it.
        let inner = [rect[0] + 2, rect[1] + 2, rect[2] - 4, rect[3] - 4];
        let shot = dir.join(format!("{mode}.png"));
        let (_, stderr) = common::chromium_page(
            &chrome,
            &page,
            &fragment,
            &dir.join(format!("profile-shot-{k}")),
            &[
                "--virtual-time-budget=5000",
                &format!("--window-size=1280,{}", rect[1] + rect[3] + 40),
                &format!("--screenshot={}", shot.display()),
            ],
        );
        common::assert_no_console_errors(&stderr, mode);
        let (mean, var, lum) = region_stats(&shot, inner);
        eprintln!("3D view, {mode}: canvas luminance mean {mean:.3}, variance {var:.4}");
        assert!(
            var > 1e-3,
            "{mode}: the 3D canvas is blank (variance {var})"
        );
        crops.push(lum);
    }
    let changed = crops[0]
        .iter()
        .zip(&crops[1])
        .filter(|(a, b)| (*a - *b).abs() > 0.02)
        .count();
    eprintln!("learned vs static: {changed} canvas pixels differ");
    assert!(
        changed >= 10,
        "learned and static modes draw the same picture ({changed} pixels)"
    );
    if std::env::var_os("VINECS_KEEP_REPORT").is_some() {
        dir.keep();
    }
}

/// `bench multires` poses the run's template and its midpoint subdivisions with the
/// learned field: level 0 gives what `vinecs eval` gives for the run, and each level has
/// V + E vertices and 4× the triangles.
#[test]
fn multires_poses_subdivided_templates_with_the_learned_field() {
    let t = trained();
    let dir = scratch("trained-multires");
    let out = dir.join("multires.json");
    vinecs_ok(&[
        "bench",
        "multires",
        "--run",
        s(&t.run),
        "--capture",
        s(&t.capture),
        "--levels",
        "0,1",
        "--samples",
        "3000",
        "--out",
        s(&out),
    ]);
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&out).unwrap()).unwrap();
    let rows = v["rows"].as_array().unwrap();
    assert_eq!(rows.len(), 4, "{rows:?}");
    let row = |level: u64, method: &str| {
        rows.iter()
            .find(|r| r["level"] == level && r["method"] == method)
            .unwrap_or_else(|| panic!("no row {level} {method}"))
    };
    let (v0, t0) = (
        row(0, "learned")["vertices"].as_u64().unwrap(),
        row(0, "learned")["triangles"].as_u64().unwrap(),
    );
    assert_eq!(row(1, "learned")["triangles"].as_u64().unwrap(), 4 * t0);
    // A closed triangle mesh has E = 3F/2 edges.
    assert_eq!(
        row(1, "learned")["vertices"].as_u64().unwrap(),
        v0 + 3 * t0 / 2
    );
    for r in rows {
        let c = r["chamfer_cm"].as_f64().unwrap();
        assert!(c.is_finite() && c > 0.0, "{r}");
    }
    let eval_out = dir.join("eval");
    vinecs_ok(&[
        "eval",
        s(&t.run),
        "--capture",
        s(&t.capture),
        "--no-iou",
        "--samples",
        "3000",
        "--out",
        s(&eval_out),
    ]);
    let m: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(eval_out.join("metrics.json")).unwrap())
            .unwrap();
    let (a, b) = (
        row(0, "learned")["chamfer_cm"].as_f64().unwrap(),
        m["mean"]["chamfer_cm"].as_f64().unwrap(),
    );
    assert!((a - b).abs() < 1e-9, "multires level 0 {a} vs eval {b}");
}
