//! The files between vinecs stages. A run folder is written by several stages and read
//! by the others; [`RunDir`] is the one place that knows where each file lives, and
//! [`LossRecord`] is the one schema of the training log (`train/losses.jsonl`), shared
//! by the trainer that writes it and the report that plots it. The stage outputs' own
//! schemas live with the stage that writes them: `template.json` in `vinecs-template`,
//! `rig.json` in `vinecs-rig`, `model.json` in `vinecs-model`, `metrics.json` in
//! `vinecs-eval`.

use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vinecs_geometry::FileError;

/// A run folder: template, rig, training, posed meshes, evaluation and report.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    /// The run folder at `root` (nothing is created).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        RunDir { root: root.into() }
    }
    /// The folder itself.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// `template/`: the reconstructed canonical template.
    pub fn template_dir(&self) -> PathBuf {
        self.root.join("template")
    }
    /// `template/mesh.ply`.
    pub fn template_mesh(&self) -> PathBuf {
        self.template_dir().join("mesh.ply")
    }
    /// `template/template.json`: how the template was made.
    pub fn template_info(&self) -> PathBuf {
        self.template_dir().join("template.json")
    }

    /// `rig/`: initial weights, labels, regularizer sets, geodesics.
    pub fn rig_dir(&self) -> PathBuf {
        self.root.join("rig")
    }
    /// `rig/rig.json`, written last by the rig stage (its presence means the rig is whole).
    pub fn rig_info(&self) -> PathBuf {
        self.rig_dir().join("rig.json")
    }
    /// `rig/weights.json`: the initial (bone-heat) weights.
    pub fn rig_weights(&self) -> PathBuf {
        self.rig_dir().join("weights.json")
    }
    /// `rig/labels.txt`: one parsing label per vertex.
    pub fn rig_labels(&self) -> PathBuf {
        self.rig_dir().join("labels.txt")
    }
    /// `rig/sets.json`: the regularizers' vertex sets.
    pub fn rig_sets(&self) -> PathBuf {
        self.rig_dir().join("sets.json")
    }
    /// `rig/geodesics.bin`: vertex-to-vertex geodesic distances.
    pub fn rig_geodesics(&self) -> PathBuf {
        self.rig_dir().join("geodesics.bin")
    }

    /// `train/`: the training stage's files.
    pub fn train_dir(&self) -> PathBuf {
        self.root.join("train")
    }
    /// `train/config.toml`: the resolved training configuration.
    pub fn train_config(&self) -> PathBuf {
        self.train_dir().join("config.toml")
    }
    /// `train/losses.jsonl`: one [`LossRecord`] per step.
    pub fn losses(&self) -> PathBuf {
        self.train_dir().join("losses.jsonl")
    }
    /// `train/checkpoints/`.
    pub fn checkpoint_dir(&self) -> PathBuf {
        self.train_dir().join("checkpoints")
    }
    /// `train/checkpoints/last.safetensors`: what `--resume` continues from.
    pub fn checkpoint(&self) -> PathBuf {
        self.checkpoint_dir().join("last.safetensors")
    }
    /// `train/networks.safetensors`: the final parameters (its presence means training finished).
    pub fn networks(&self) -> PathBuf {
        self.train_dir().join("networks.safetensors")
    }
    /// `train/model.json`: the architecture other runtimes need to evaluate the field.
    pub fn model_info(&self) -> PathBuf {
        self.train_dir().join("model.json")
    }
    /// `train/eval.json`: the trainer's own test-frame error.
    pub fn train_eval(&self) -> PathBuf {
        self.train_dir().join("eval.json")
    }

    /// `posed/test/`: the test motion posed with the learned field.
    pub fn posed_test(&self) -> PathBuf {
        self.root.join("posed").join("test")
    }

    /// `eval/`: the learned result's evaluation.
    pub fn eval_dir(&self) -> PathBuf {
        self.root.join("eval")
    }
    /// `eval/initial/`: the initial weights' evaluation.
    pub fn eval_initial_dir(&self) -> PathBuf {
        self.eval_dir().join("initial")
    }

    /// `report.html`.
    pub fn report(&self) -> PathBuf {
        self.root.join("report.html")
    }
}

/// `frame_000042.ply`: the name of a posed frame in a posed-mesh folder.
pub fn posed_frame_name(frame: usize) -> String {
    format!("frame_{frame:06}.ply")
}

/// `metrics.json` inside an evaluation folder.
pub fn metrics_json(eval_dir: &Path) -> PathBuf {
    eval_dir.join("metrics.json")
}

/// `metrics.md` inside an evaluation folder.
pub fn metrics_md(eval_dir: &Path) -> PathBuf {
    eval_dir.join("metrics.md")
}

/// One training step in `train/losses.jsonl`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LossRecord {
    /// Stage name (`fit`, `skin`, `albedo`, `shadow`, `refine`).
    pub stage: String,
    /// Step within the stage, from 0.
    pub step: usize,
    /// The loss terms by name, unweighted (`silhouette`, `rendering`, `laplacian`, …).
    pub terms: BTreeMap<String, f32>,
    /// The weighted sum the optimizer saw.
    pub total: f32,
    /// Wall seconds of the step.
    pub seconds: f64,
    /// Of those, the host work between the forward read-back and the losses: view
    /// choice, rasterization, boundary and pixel sampling (absent in older logs and in
    /// steps without it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub host_seconds: Option<f64>,
    /// The optimizer step's size (absent in older logs).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub update: Option<StepStats>,
    /// Set on the step after which `drift_guard` sent the trainer back to its best window.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub rollback: Option<Rollback>,
    /// Set on the step whose window drifted after `drift_guard` had used its rollbacks: the
    /// stage went on unguarded from there.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub guard_stood_down: Option<Drift>,
    /// Each weighted term's own gradient norm (before any clip), on a step whose gradient
    /// `term_gradients` found an outlier: which term an outlier comes from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub term_grad_norms: Option<BTreeMap<String, f32>>,
}

/// A window whose mean loss rose past `drift_guard`'s tolerance.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Drift {
    /// The drifting window's mean loss.
    pub window_mean: f64,
    /// The best window's mean loss.
    pub best_mean: f64,
}

/// A rollback of `drift_guard`: the window that drifted and the state it went back to.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Rollback {
    /// The drifting window's mean loss.
    pub window_mean: f64,
    /// The best window's mean loss.
    pub best_mean: f64,
    /// The step of the stage whose state the trainer went back to.
    pub to_step: usize,
}

/// How large one optimizer step was: what tells a loss spike that starts with one large
/// step from a slow turn.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StepStats {
    /// L2 norm of the gradient over all trained parameters, after value clipping.
    pub grad_norm: f32,
    /// What `grad_norm_clip` scaled this gradient by (1: untouched).
    #[serde(default = "one", skip_serializing_if = "is_one")]
    pub grad_scale: f32,
    /// Largest |parameter change|, in units of the learning rate.
    pub update_max: f32,
    /// RMS of the parameter changes over all trained parameters, in units of the rate.
    pub update_rms: f32,
    /// How many parameter vectors had their update scaled down by `update_clip`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub clipped: u32,
}

fn one() -> f32 {
    1.0
}

fn is_one(x: &f32) -> bool {
    *x == 1.0
}

fn is_zero(n: &u32) -> bool {
    *n == 0
}

/// Reads a training log. Every line must be a [`LossRecord`]; a half-written last line
/// (a trainer killed mid-write) is dropped, any other bad line is an error naming the
/// file and line.
pub fn read_losses(path: &Path) -> Result<Vec<LossRecord>, FileError> {
    let text = vinecs_geometry::io::read_text(path)?;
    let lines: Vec<&str> = text.lines().collect();
    let complete = text.ends_with('\n');
    let mut out = Vec::with_capacity(lines.len());
    for (i, line) in lines.iter().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str::<LossRecord>(line) {
            Ok(r) => out.push(r),
            Err(_) if i + 1 == lines.len() && !complete => {}
            Err(e) => {
                return Err(FileError::parse(
                    path,
                    i + 1,
                    "training log line",
                    e.to_string(),
                ));
            }
        }
    }
    Ok(out)
}

/// One line of `losses.jsonl` (no newline).
pub fn loss_line(record: &LossRecord) -> String {
    serde_json::to_string(record).expect("a LossRecord serializes")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("vinecs-run-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    fn record(stage: &str, step: usize) -> LossRecord {
        LossRecord {
            host_seconds: None,
            update: None,
            rollback: None,
            guard_stood_down: None,
            term_grad_norms: None,
            stage: stage.into(),
            step,
            terms: [
                ("silhouette".to_string(), 0.5),
                ("laplacian".to_string(), 0.25),
            ]
            .into(),
            total: 0.75,
            seconds: 0.1,
        }
    }

    #[test]
    fn losses_round_trip_and_a_torn_last_line_is_dropped() {
        let d = scratch("losses");
        let path = d.join("losses.jsonl");
        let lines = [loss_line(&record("skin", 0)), loss_line(&record("skin", 1))];
        std::fs::write(
            &path,
            format!("{}\n{}\n{{\"stage\":\"sk", lines[0], lines[1]),
        )
        .unwrap();
        let got = read_losses(&path).unwrap();
        assert_eq!(got, vec![record("skin", 0), record("skin", 1)]);
    }

    #[test]
    fn a_bad_line_in_the_middle_names_file_and_line() {
        let d = scratch("bad");
        let path = d.join("losses.jsonl");
        std::fs::write(
            &path,
            format!(
                "{}\n{{\"step\":3}}\n{}\n",
                loss_line(&record("fit", 0)),
                loss_line(&record("fit", 1))
            ),
        )
        .unwrap();
        let e = read_losses(&path).unwrap_err().to_string();
        assert!(e.contains("losses.jsonl") && e.contains('2'), "{e}");
    }

    #[test]
    fn the_trainers_line_format_reads() {
        let d = scratch("format");
        let path = d.join("losses.jsonl");
        std::fs::write(&path, "{\"stage\":\"fit\",\"step\":0,\"terms\":{\"fit\":0.673668},\"total\":0.673668,\"seconds\":0.127388896}\n").unwrap();
        let got = read_losses(&path).unwrap();
        assert_eq!(got[0].terms["fit"], 0.673668);
        assert_eq!(got[0].stage, "fit");
    }

    #[test]
    fn run_paths_are_inside_the_run() {
        let r = RunDir::new("/x/run");
        for p in [
            r.template_mesh(),
            r.rig_info(),
            r.losses(),
            r.checkpoint(),
            r.networks(),
            r.model_info(),
            r.posed_test(),
            r.eval_initial_dir(),
            r.report(),
        ] {
            assert!(p.starts_with("/x/run"), "{}", p.display());
        }
        assert_eq!(
            r.checkpoint(),
            Path::new("/x/run/train/checkpoints/last.safetensors")
        );
        assert_eq!(posed_frame_name(42), "frame_000042.ply");
    }
}
