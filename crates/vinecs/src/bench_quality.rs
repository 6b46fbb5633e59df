//! `vinecs bench quality`: the paper's comparison on one capture and seed: initial
//! bone-heat weights, static learned weights, ours (pose-dependent), the ablations of
//! Table 3, and ours from the ground-truth template; Chamfer / M2S / S2M per row with
//! the time each took, as JSON and Markdown.

use anyhow::{Context, Result};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras;
use vinecs_eval::{QualityRow, QualityTable};

/// A row of the table: its name and the `vinecs train --ablation` words it needs
/// (`None` for the initial weights, which are not trained).
fn rows(views: usize) -> Vec<(String, Option<Vec<String>>)> {
    let ablation = |a: &str| {
        Some(if a.is_empty() {
            vec![]
        } else {
            vec![a.to_string()]
        })
    };
    vec![
        ("initial".into(), None),
        ("static".into(), ablation("static")),
        ("ours".into(), ablation("")),
        ("no_rendering".into(), ablation("no_rendering")),
        ("albedo_only".into(), ablation("albedo_only")),
        ("static_appearance".into(), ablation("static_appearance")),
        ("displacement".into(), ablation("displacement")),
        (
            format!("views={}", (views / 2).max(1)),
            ablation(&format!("views={}", (views / 2).max(1))),
        ),
        ("ours_gt_template".into(), ablation("")),
    ]
}

/// The rows named in `only` (all of [`rows`] when empty), in the table's order; `views=K`
/// may name any K from 1 to the capture's camera count.
fn selected_rows(views: usize, only: &[String]) -> Result<Vec<(String, Option<Vec<String>>)>> {
    let standard = rows(views);
    if only.is_empty() {
        return Ok(standard);
    }
    let mut out = Vec::new();
    for name in only {
        let name = name.trim();
        if let Some(k) = name.strip_prefix("views=") {
            let k: usize = k
                .parse()
                .ok()
                .filter(|k| (1..=views).contains(k))
                .with_context(|| {
                    format!("row `{name}`: K must be a camera count from 1 to {views}")
                })?;
            out.push((format!("views={k}"), Some(vec![format!("views={k}")])));
        } else if let Some(row) = standard.iter().find(|(n, _)| n == name) {
            out.push(row.clone());
        } else {
            let names: Vec<&str> = standard
                .iter()
                .map(|(n, _)| n.as_str())
                .filter(|n| !n.starts_with("views="))
                .collect();
            anyhow::bail!("unknown row `{name}` ({}, or views=K)", names.join(", "));
        }
    }
    Ok(out)
}

fn copy_dir(from: &Path, to: &Path) -> Result<()> {
    std::fs::create_dir_all(to).with_context(|| format!("{}: cannot create", to.display()))?;
    for entry in
        std::fs::read_dir(from).with_context(|| format!("{}: cannot list", from.display()))?
    {
        let entry = entry?;
        let target = to.join(entry.file_name());
        if entry.file_type()?.is_dir() {
            copy_dir(&entry.path(), &target)?;
        } else {
            std::fs::copy(entry.path(), &target)
                .with_context(|| format!("{}: cannot copy", entry.path().display()))?;
        }
    }
    Ok(())
}

fn run(words: &[&str]) -> Result<()> {
    crate::run_words(words).with_context(|| format!("vinecs {}", words.join(" ")))
}

fn mean_metrics(metrics: &Path) -> Result<(f64, f64, f64)> {
    let v: Value = serde_json::from_slice(
        &std::fs::read(metrics).with_context(|| format!("{}: missing", metrics.display()))?,
    )?;
    let get = |k: &str| {
        v.pointer(&format!("/mean/{k}"))
            .and_then(Value::as_f64)
            .with_context(|| format!("{}: no mean {k}", metrics.display()))
    };
    Ok((get("chamfer_cm")?, get("m2s_cm")?, get("s2m_cm")?))
}

/// Trains and evaluates every row (or those named in `only`) on `capture` into `out`.
pub fn quality(capture: &Path, out: &Path, only: &[String]) -> Result<Value> {
    let manifest = Manifest::read(capture)?;
    let test = manifest
        .test
        .with_context(|| format!("{}: no test frames", manifest.path.display()))?;
    let views = read_cameras(&manifest.cameras)?.len();
    let c = capture.to_string_lossy().into_owned();
    let motion = manifest.motion.to_string_lossy().into_owned();
    let frames = test.to_string();

    // The reconstructed template and its rig, shared by every row but one.
    let base = out.join("base");
    let b = base.to_string_lossy().into_owned();
    let t = Instant::now();
    if !base.join("template/mesh.ply").is_file() {
        run(&["template", &c, "--run", &b])?;
    }
    if !base.join("rig/rig.json").is_file() {
        run(&["rig", &c, "--run", &b])?;
    }
    let base_seconds = t.elapsed().as_secs_f64();

    // Rows of earlier invocations stay in the table; a row run again replaces its old one.
    let mut table = std::fs::read(out.join("quality.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
        .and_then(|v| serde_json::from_value::<Vec<QualityRow>>(v["rows"].clone()).ok())
        .map(|rows| QualityTable { rows })
        .unwrap_or_default();
    let mut details = Vec::new();
    for (name, ablation) in selected_rows(views, only)? {
        let t = Instant::now();
        // A row trained by an earlier invocation: the logged seconds of its steps.
        let mut earlier_training = 0.0;
        let dir = out.join(name.replace('=', "_"));
        let d = dir.to_string_lossy().into_owned();
        let metrics = match &ablation {
            None => {
                let eval_dir = dir.join("eval");
                run(&[
                    "eval",
                    &b,
                    "--capture",
                    &c,
                    "--method",
                    "initial-weights",
                    "--no-iou",
                    "--out",
                    &eval_dir.to_string_lossy(),
                ])?;
                eval_dir.join("metrics.json")
            }
            Some(ablation) => {
                if name == "ours_gt_template" {
                    let gt = manifest.truth_template_path();
                    if !dir.join("rig/rig.json").is_file() {
                        run(&["rig", &c, "--run", &d, "--template", &gt.to_string_lossy()])?;
                    }
                } else if !dir.join("rig").is_dir() {
                    copy_dir(&base.join("template"), &dir.join("template"))?;
                    copy_dir(&base.join("rig"), &dir.join("rig"))?;
                }
                if dir.join("train/networks.safetensors").is_file() {
                    earlier_training = logged_training_seconds(&dir)?;
                } else {
                    let mut words = vec!["train", c.as_str(), "--run", d.as_str()];
                    let joined = ablation.join(",");
                    if !ablation.is_empty() {
                        words.extend(["--ablation", joined.as_str()]);
                    }
                    if dir.join("train/checkpoints").is_dir() {
                        words.push("--resume");
                    }
                    run(&words)?;
                }
                let posed = dir.join("posed");
                let p = posed.to_string_lossy().into_owned();
                run(&[
                    "pose", "--run", &d, "--motion", &motion, "--frames", &frames, "--out", &p,
                ])?;
                let eval_dir = dir.join("eval");
                run(&[
                    "eval",
                    &d,
                    "--capture",
                    &c,
                    "--posed",
                    &p,
                    "--no-iou",
                    "--out",
                    &eval_dir.to_string_lossy(),
                ])?;
                eval_dir.join("metrics.json")
            }
        };
        let (chamfer_cm, m2s_cm, s2m_cm) = mean_metrics(&metrics)?;
        let seconds = t.elapsed().as_secs_f64()
            + earlier_training
            + if name == "initial" { base_seconds } else { 0.0 };
        println!(
            "{name:>20}: Chamfer {chamfer_cm:.3} cm (M2S {m2s_cm:.3}, S2M {s2m_cm:.3}), {seconds:.0} s"
        );
        table.rows.retain(|r| r.name != name);
        table.push(QualityRow {
            name: name.clone(),
            chamfer_cm,
            m2s_cm,
            s2m_cm,
            seconds: Some(seconds),
        });
        details.push(
            json!({ "row": name, "ablation": ablation, "metrics": metrics.display().to_string() }),
        );
    }
    table.write(&out.join("quality"))?;
    Ok(json!({
        "suite": "quality",
        "capture": manifest.path.display().to_string(),
        "test_frames": frames,
        "machine": crate::bench::machine_description(),
        "table": table.to_json(),
        "markdown": table.to_markdown(),
        "rows": details,
    }))
}

/// The training seconds logged in `run`'s `train/losses.jsonl` (the sum of its steps).
fn logged_training_seconds(run: &Path) -> Result<f64> {
    let steps = vinecs_model::train::read_losses(run).with_context(|| {
        format!(
            "{}: reading the logged training time",
            run.join("train").display()
        )
    })?;
    Ok(steps.iter().map(|s| s.seconds).sum())
}

#[cfg(test)]
mod tests {
    use super::{logged_training_seconds, selected_rows};

    #[test]
    fn earlier_training_time_is_the_sum_of_logged_steps() {
        let run = std::env::temp_dir().join(format!("vinecs-quality-time-{}", std::process::id()));
        let train = run.join("train");
        std::fs::create_dir_all(&train).unwrap();
        let line = |stage: &str, step: usize, s: f64| {
            format!(
                r#"{{"stage":"{stage}","step":{step},"terms":{{"fit":0.5}},"total":0.5,"seconds":{s}}}"#
            )
        };
        let lines = [
            line("fit", 0, 0.25),
            line("fit", 1, 0.5),
            line("refine", 0, 1.5),
        ];
        std::fs::write(train.join("losses.jsonl"), lines.join("\n") + "\n").unwrap();
        assert_eq!(logged_training_seconds(&run).unwrap(), 2.25);
        std::fs::write(train.join("losses.jsonl"), "{not json\n").unwrap();
        let e = format!("{:#}", logged_training_seconds(&run).unwrap_err());
        assert!(e.contains("losses.jsonl"), "{e}");
        let _ = std::fs::remove_dir_all(&run);
    }

    fn names(only: &[&str]) -> Result<Vec<String>, String> {
        let only: Vec<String> = only.iter().map(|s| s.to_string()).collect();
        selected_rows(12, &only)
            .map(|r| r.into_iter().map(|(n, _)| n).collect())
            .map_err(|e| e.to_string())
    }

    #[test]
    fn rows_by_name_any_view_count_and_unknown_names_rejected() {
        assert_eq!(names(&[]).unwrap().len(), 9);
        assert!(names(&[]).unwrap().contains(&"views=6".to_string()));
        let picked = selected_rows(12, &["ours".into(), "views=4".into()]).unwrap();
        assert_eq!(picked[0], ("ours".to_string(), Some(vec![])));
        assert_eq!(
            picked[1],
            ("views=4".to_string(), Some(vec!["views=4".to_string()]))
        );
        for bad in ["views=0", "views=13", "views=x"] {
            assert!(names(&[bad]).unwrap_err().contains("camera count"), "{bad}");
        }
        let e = names(&["oursx"]).unwrap_err();
        assert!(
            e.contains("unknown row `oursx`") && e.contains("no_rendering"),
            "{e}"
        );
    }
}
