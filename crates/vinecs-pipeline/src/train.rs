//! The training stage on a capture: its configuration, the template and rig it uses
//! (the rig made on the fly when missing), and the trainer's progress as reporter calls.

use crate::Reporter;
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::atomic::AtomicBool;
use vinecs_capture::Manifest;
use vinecs_model::data::TrainData;
use vinecs_model::train::{Progress, read_checkpoint};
use vinecs_model::{DeviceChoice, TrainConfig, TrainOptions, TrainOutcome, train};
use vinecs_rig::{RigSource, RigStageOptions};
use vinecs_run::RunDir;

/// What a training asks for; `Default` is the `cpu` preset as is.
#[derive(Clone, Debug)]
pub struct TrainRequest {
    /// Preset name (`cpu`, `paper`, …).
    pub preset: String,
    /// A TOML file whose keys override the preset.
    pub config: Option<PathBuf>,
    /// Continue from the run's checkpoint with the checkpoint's config.
    pub resume: bool,
    /// Seed of initialization and sampling (default: the preset's).
    pub seed: Option<u64>,
    /// Ablations (Table 3): `static`, `no_rendering`, `views=K`, …
    pub ablations: Vec<String>,
    /// The backend the networks train on.
    pub device: DeviceChoice,
}

impl Default for TrainRequest {
    fn default() -> Self {
        TrainRequest {
            preset: "cpu".into(),
            config: None,
            resume: false,
            seed: None,
            ablations: Vec::new(),
            device: DeviceChoice::Cpu,
        }
    }
}

/// The configuration a request trains with: the checkpoint's when resuming from one,
/// else the preset with the file's keys, the seed and the ablations applied. The flag
/// says that request settings were ignored because a checkpoint's config won.
pub fn build_config(run: &RunDir, request: &TrainRequest) -> Result<(TrainConfig, bool)> {
    if request.resume && run.checkpoint().is_file() {
        let (info, _) = read_checkpoint(&run.checkpoint())?;
        let ignored =
            request.config.is_some() || request.seed.is_some() || !request.ablations.is_empty();
        return Ok((info.config, ignored));
    }
    let mut config = TrainConfig::preset(&request.preset).map_err(anyhow::Error::msg)?;
    if let Some(path) = &request.config {
        let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
        config = config
            .merged_with_toml(&text)
            .and_then(|c| c.validate().map(|()| c))
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    if let Some(s) = request.seed {
        config.seed = s;
    }
    for a in &request.ablations {
        config.apply_ablation(a).map_err(anyhow::Error::msg)?;
    }
    Ok((config, false))
}

/// The template a run trains on: `template/mesh.ply`, else the template its rig was
/// made for (`vinecs rig --template`, in metres), else the capture's true template.
pub fn training_template(manifest: &Manifest, run: &RunDir) -> Result<PathBuf> {
    let rigged = vinecs_rig::RigOutput::read_meta(run.root())
        .ok()
        .filter(|m| m.template_scale.unwrap_or(1.0) == 1.0)
        .and_then(|m| m.template_file(run.root()));
    let candidates = [run.template_mesh(), manifest.truth_template_path()];
    if candidates[0].exists() {
        return Ok(candidates[0].clone());
    }
    if let Some(path) = rigged {
        return Ok(path);
    }
    candidates
        .iter()
        .find(|p| p.exists())
        .cloned()
        .with_context(|| {
            format!(
                "no template mesh: build {} (vinecs template) or use a capture that ships {}",
                candidates[0].display(),
                candidates[1].display()
            )
        })
}

/// Rigs the run with the default options on `template` (default: the run's, else the
/// capture's true template) and writes `rig/`.
pub fn rig_stage(
    capture: &Path,
    run: &RunDir,
    template: Option<&Path>,
    reporter: &dyn Reporter,
) -> Result<vinecs_rig::RigReport> {
    let source = RigSource::from_capture(capture, run, template)?;
    let (out, report) = vinecs_rig::rig(&source, &RigStageOptions::default(), &|d, t| {
        reporter.progress("label views", d, t)
    })
    .with_context(|| format!("rigging {}", source.template.display()))?;
    reporter.finish("label views");
    reporter.say(&format!(
        "   rig: {} bones on {} vertices; {} vertices see no bone",
        report.bones,
        source.mesh.vertex_count(),
        report.heat.unheated_vertices
    ));
    out.write(run.root())?;
    Ok(report)
}

/// Rigs the run with the default options when it has no rig yet; true when it did.
pub fn ensure_rig(capture: &Path, run: &RunDir, reporter: &dyn Reporter) -> Result<bool> {
    if run.rig_info().is_file() {
        return Ok(false);
    }
    reporter.say(&format!(
        "no rig in {}: rigging with the default options first",
        run.root().display()
    ));
    rig_stage(capture, run, None, reporter)?;
    Ok(true)
}

/// Trains the run: rig when missing, the template, the data, every stage with its
/// checkpoints. `stop` (e.g. set by Ctrl-C) checkpoints and returns `Interrupted`.
pub fn train_stage(
    capture: &Path,
    run: &RunDir,
    request: &TrainRequest,
    stop: Option<&AtomicBool>,
    reporter: &dyn Reporter,
) -> Result<TrainOutcome> {
    let (config, ignored) = build_config(run, request)?;
    if ignored {
        reporter.say(
            "warning: --resume continues with the checkpoint's config; --config/--seed/--ablation are ignored",
        );
    }
    let device = request.device.open()?;
    let manifest = Manifest::read(capture)?;
    ensure_rig(capture, run, reporter)?;
    let template = training_template(&manifest, run)?;
    let data = TrainData::load(capture, run.root(), &template, &config)?;
    let sched = vinecs_model::train::schedule(&config);
    reporter.say(&format!(
        "training on {} ({} train frames, {} cameras{}), template {} ({} vertices), {} network joints; preset {}, ablations [{}]; stages {}; device {}",
        manifest.path.display(),
        data.train.len(),
        data.cameras.len(),
        if config.views > 0 {
            format!(", {} used", config.views)
        } else {
            String::new()
        },
        template.display(),
        data.template.vertex_count(),
        data.joints(),
        config.preset,
        config.ablation.names().join(", "),
        sched
            .iter()
            .map(|(s, n)| format!("{} {n}", s.name()))
            .collect::<Vec<_>>()
            .join(", "),
        vinecs_model::device::describe(&device)
    ));
    let mut total = 0;
    let mut cb = |p: &Progress| match p {
        Progress::StageStart {
            stage,
            total: t,
            start,
        } => {
            total = *t;
            reporter.progress(stage.name(), *start, total);
        }
        Progress::Step(l) => {
            let drift = |mean: f64, best: f64, then: String| {
                format!(
                    "drift_guard: {} steps {}..{} averaged {mean:.4}, {:.0} % above the best window; {then}",
                    l.stage,
                    l.step + 1 - vinecs_model::params::DRIFT_WINDOW,
                    l.step + 1,
                    100.0 * (mean / best - 1.0),
                )
            };
            if let Some(r) = &l.rollback {
                reporter.say(&drift(
                    r.window_mean,
                    r.best_mean,
                    format!("back to step {}", r.to_step),
                ));
            }
            if let Some(d) = &l.guard_stood_down {
                reporter.say(&drift(
                    d.window_mean,
                    d.best_mean,
                    format!(
                        "its {} rollbacks are used, so the stage goes on unguarded",
                        vinecs_model::params::DRIFT_ROLLBACKS
                    ),
                ));
            }
            reporter.progress(&l.stage, l.step + 1, total)
        }
        Progress::StageEnd(stage) => reporter.finish(stage.name()),
    };
    let mut options = TrainOptions::new(run.root());
    options.resume = request.resume;
    options.stop = stop;
    options.progress = Some(&mut cb);
    options.device = Some(device);
    let outcome = train(&data, &config, options)?;
    if matches!(outcome, TrainOutcome::Finished { .. }) && !run.model_info().is_file() {
        anyhow::bail!("training ended without {}", run.model_info().display());
    }
    Ok(outcome)
}
