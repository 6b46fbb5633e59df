//! The paper's comparison (`vinecs bench quality`) on one capture, on one seed or
//! several: initial bone-heat weights, static learned weights, ours (pose-dependent), the
//! ablations of Table 3, and ours from the ground-truth template; Chamfer / M2S / S2M per
//! row with the time each took, as JSON and Markdown, and over seeds their mean.

use crate::{
    EvalRequest, LearnedPoser, Reporter, TrainRequest, evaluate, pose_learned, rig_stage,
    train_stage,
};
use anyhow::{Context, Result};
use serde_json::{Value, json};
use std::path::Path;
use std::time::Instant;
use vinecs_capture::calibration::read_cameras;
use vinecs_capture::{Capture, Manifest};
use vinecs_eval::{IouViews, Method, PosedSource, QualityTable, RunEvalOptions, SeedTables};
use vinecs_run::{RunDir, metrics_json, read_losses};
use vinecs_template::{TemplateOptions, build_template};

pub use vinecs_eval::QualityRow;

/// The paper's Table 3 order, worst first, checked in `quality.md` and `quality.json`.
const TABLE3_ORDER: [&str; 5] = ["initial", "static", "no_rendering", "albedo_only", "ours"];

/// The rows issue 16's targets compare every other row with.
const TARGET_REFERENCES: [&str; 2] = ["initial", "static"];

/// The rows of the table: each name and the `vinecs train --ablation` words it needs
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
        // With `no_rendering`, separates the pose input from the rendering loss.
        (
            "static_no_rendering".into(),
            Some(vec!["static".into(), "no_rendering".into()]),
        ),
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

/// Copies a folder tree.
pub(crate) fn copy_dir(from: &Path, to: &Path) -> Result<()> {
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

/// Evaluates `run` on the capture's test frames without IoU into `out`: posed from
/// `posed` files, or with the initial weights.
fn evaluate_into(
    run: &Path,
    capture: &Path,
    posed: Option<&Path>,
    out: &Path,
    reporter: &dyn Reporter,
) -> Result<()> {
    let request = EvalRequest {
        posed: Some(match posed {
            Some(p) => PosedSource::Files(p.to_path_buf()),
            None => PosedSource::Method(Method::InitialWeights),
        }),
        options: RunEvalOptions {
            iou_views: IouViews::None,
            out_dir: Some(out.to_path_buf()),
            ..RunEvalOptions::default()
        },
    };
    evaluate(run, Some(capture), &request, reporter)?;
    Ok(())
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

/// Trains and evaluates every row (or those named in `only`) on `capture` into `out`, each
/// trained row with `training`'s preset, config and seed plus the row's ablation; returns
/// the table and where each row's metrics are, as JSON.
pub fn quality(
    capture: &Path,
    out: &Path,
    only: &[String],
    training: &TrainRequest,
    reporter: &dyn Reporter,
) -> Result<Value> {
    Ok(quality_in(capture, &out.join("base"), out, only, training, reporter)?.1)
}

/// [`quality`] on each of `seeds` into `out/seed<S>/` (the template and rig made once, in
/// `out/base`), then the mean of every row over the seeds, its spread, each row against
/// the initial and static rows, and the expected order on the mean and on each seed, in
/// `out/quality.json` and `out/quality.md`. Rows already trained are evaluated again, not
/// retrained, so a stopped call resumes.
pub fn quality_seeds(
    capture: &Path,
    out: &Path,
    only: &[String],
    training: &TrainRequest,
    seeds: &[u64],
    reporter: &dyn Reporter,
) -> Result<Value> {
    anyhow::ensure!(!seeds.is_empty(), "--seeds: give at least one seed");
    for (i, s) in seeds.iter().enumerate() {
        anyhow::ensure!(!seeds[..i].contains(s), "--seeds: seed {s} is given twice");
    }
    let mut tables = Vec::new();
    let mut per_seed = Vec::new();
    for &seed in seeds {
        reporter.say(&format!("seed {seed}"));
        let request = TrainRequest {
            seed: Some(seed),
            ..training.clone()
        };
        let dir = out.join(format!("seed{seed}"));
        let (table, v) = quality_in(capture, &out.join("base"), &dir, only, &request, reporter)?;
        tables.push(table);
        per_seed.push(v);
    }
    let table = SeedTables {
        seeds: seeds.to_vec(),
        tables,
        compare_to: TARGET_REFERENCES.iter().map(|n| n.to_string()).collect(),
    };
    table.write(&out.join("quality"))?;
    Ok(json!({
        "suite": "quality",
        "capture": per_seed[0]["capture"],
        "test_frames": per_seed[0]["test_frames"],
        "preset": training.preset,
        "config": training.config.as_ref().map(|c| c.display().to_string()),
        "seeds": seeds,
        "table": table.to_json(),
        "markdown": table.to_markdown(),
        "per_seed": per_seed,
    }))
}

/// [`quality`] with the shared template and rig in `base` instead of `out/base`; returns
/// the table with the JSON.
fn quality_in(
    capture: &Path,
    base: &Path,
    out: &Path,
    only: &[String],
    training: &TrainRequest,
    reporter: &dyn Reporter,
) -> Result<(QualityTable, Value)> {
    let manifest = Manifest::read(capture)?;
    let test = manifest
        .test
        .with_context(|| format!("{}: no test frames", manifest.path.display()))?;
    let views = read_cameras(&manifest.cameras)?.len();
    // A misspelt row fails before the template is built.
    let selected = selected_rows(views, only)?;
    let frames = test.to_string();
    let opened = Capture::open(capture)?;

    // The reconstructed template and its rig, shared by every row but one.
    let base = RunDir::new(base);
    let t = Instant::now();
    if !base.template_mesh().is_file() {
        build_template(
            capture,
            &base,
            None,
            &TemplateOptions::default(),
            &|d, n| reporter.progress("views", d, n),
        )?;
        reporter.finish("views");
    }
    if !base.rig_info().is_file() {
        rig_stage(capture, &base, None, reporter)?;
    }
    let base_seconds = t.elapsed().as_secs_f64();

    // Rows of earlier invocations stay in the table; a row run again replaces its old one.
    let mut table = std::fs::read(out.join("quality.json"))
        .ok()
        .and_then(|b| serde_json::from_slice::<Value>(&b).ok())
        .and_then(|v| serde_json::from_value::<Vec<QualityRow>>(v["rows"].clone()).ok())
        .map(|rows| QualityTable {
            rows,
            ..Default::default()
        })
        .unwrap_or_default();
    table.expected_order = TABLE3_ORDER.iter().map(|n| n.to_string()).collect();
    let mut details = Vec::new();
    for (name, ablation) in selected {
        let t = Instant::now();
        // A row trained by an earlier invocation: the logged seconds of its steps.
        let mut earlier_training = 0.0;
        let row_dir = RunDir::new(out.join(name.replace('=', "_")));
        let dir = row_dir.root();
        let metrics = match &ablation {
            None => {
                let eval_dir = row_dir.eval_dir();
                evaluate_into(base.root(), capture, None, &eval_dir, reporter)?;
                metrics_json(&eval_dir)
            }
            Some(ablation) => {
                if name == "ours_gt_template" {
                    let gt = manifest.truth_template_path();
                    if !row_dir.rig_info().is_file() {
                        rig_stage(capture, &row_dir, Some(&gt), reporter)?;
                    }
                } else if !row_dir.rig_dir().is_dir() {
                    copy_dir(&base.template_dir(), &row_dir.template_dir())?;
                    copy_dir(&base.rig_dir(), &row_dir.rig_dir())?;
                }
                if row_dir.networks().is_file() {
                    earlier_training = logged_training_seconds(dir)?;
                } else {
                    // A resumed row continues with its checkpoint's config (ablations included).
                    let resume = row_dir.checkpoint_dir().is_dir();
                    let mut ablations = training.ablations.clone();
                    ablations.extend(ablation.iter().cloned());
                    let request = TrainRequest {
                        ablations: if resume { Vec::new() } else { ablations },
                        resume,
                        ..training.clone()
                    };
                    train_stage(capture, &row_dir, &request, None, reporter)?;
                }
                let posed = row_dir.posed_test();
                let poser = LearnedPoser::for_capture(dir, &opened)?;
                pose_learned(&poser, test, &posed, reporter)?;
                let eval_dir = row_dir.eval_dir();
                evaluate_into(dir, capture, Some(&posed), &eval_dir, reporter)?;
                metrics_json(&eval_dir)
            }
        };
        let (chamfer_cm, m2s_cm, s2m_cm) = mean_metrics(&metrics)?;
        let seconds = t.elapsed().as_secs_f64()
            + earlier_training
            + if name == "initial" { base_seconds } else { 0.0 };
        reporter.say(&format!(
            "{name:>20}: Chamfer {chamfer_cm:.3} cm (M2S {m2s_cm:.3}, S2M {s2m_cm:.3}), {seconds:.0} s"
        ));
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
    let v = json!({
        "suite": "quality",
        "capture": manifest.path.display().to_string(),
        "test_frames": frames,
        "preset": training.preset,
        "config": training.config.as_ref().map(|c| c.display().to_string()),
        "seed": training.seed,
        "table": table.to_json(),
        "markdown": table.to_markdown(),
        "rows": details,
    });
    Ok((table, v))
}

/// The training seconds logged in `run`'s `train/losses.jsonl` (the sum of its steps).
fn logged_training_seconds(run: &Path) -> Result<f64> {
    let log = RunDir::new(run).losses();
    let steps = read_losses(&log)
        .with_context(|| format!("{}: reading the logged training time", log.display()))?;
    Ok(steps.iter().map(|s| s.seconds).sum())
}

#[cfg(test)]
mod tests {
    use super::{RunDir, logged_training_seconds, selected_rows};

    #[test]
    fn earlier_training_time_is_the_sum_of_logged_steps() {
        let run = std::env::temp_dir().join(format!("vinecs-quality-time-{}", std::process::id()));
        let train = RunDir::new(&run).train_dir();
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
        let log = RunDir::new(&run).losses();
        std::fs::write(&log, lines.join("\n") + "\n").unwrap();
        assert_eq!(logged_training_seconds(&run).unwrap(), 2.25);
        std::fs::write(&log, "{not json\n").unwrap();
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
        assert_eq!(names(&[]).unwrap().len(), 10);
        let both = selected_rows(12, &["static_no_rendering".into()]).unwrap();
        assert_eq!(
            both[0].1,
            Some(vec!["static".to_string(), "no_rendering".to_string()])
        );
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
