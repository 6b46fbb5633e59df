//! The whole run on a capture: template, rig, training, posing of the test motion with
//! the learned field, evaluation of the initial and learned weights, the report. Each
//! stage is skipped when its output exists, so an interrupted run resumes (training from
//! its checkpoint).

use crate::{
    EvalRequest, LearnedPoser, ReportRequest, Reporter, TrainRequest, evaluate, pose_learned,
    rig_stage, train_stage, write_run_report,
};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::time::Instant;
use vinecs_capture::{Capture, Manifest};
use vinecs_eval::{ErrorMapOptions, Method, PosedSource, RunEvalOptions};
use vinecs_model::TrainOutcome;
use vinecs_run::{RunDir, metrics_json, posed_frame_name};
use vinecs_template::{TemplateOptions, build_template};

/// What [`run_stages`] passes on to its stages.
#[derive(Clone, Debug, Default)]
pub struct StageOptions {
    /// Start from the capture's true template instead of reconstructing one.
    pub gt_template: bool,
    /// Training: a TOML file whose keys override the preset.
    pub config: Option<PathBuf>,
    /// Template: grid cells along the subject's longest side.
    pub template_resolution: Option<usize>,
    /// Template: vertices after decimation.
    pub template_vertices: Option<usize>,
    /// Carve the reconstructed template with every training frame's masks
    /// ([`crate::carve_template`]) before any refinement and the training.
    pub carve_template: Option<crate::CarveRequest>,
    /// Refine the reconstructed template with every training frame's silhouettes
    /// ([`crate::refine_template`]) before the training.
    pub refine_template: Option<crate::RefineRequest>,
    /// Training: the backend the networks train on.
    pub device: vinecs_model::DeviceChoice,
}

/// Runs one stage unless `done`, telling the reporter which and how long it took.
fn stage(
    reporter: &dyn Reporter,
    title: &str,
    done: bool,
    work: impl FnOnce() -> Result<()>,
) -> Result<()> {
    if done {
        reporter.say(&format!("== {title}: already done, skipped"));
        return Ok(());
    }
    reporter.say(&format!("== {title}"));
    let t = Instant::now();
    work().with_context(|| format!("stage `{title}`"))?;
    reporter.say(&format!("   ({:.1} s)", t.elapsed().as_secs_f64()));
    Ok(())
}

/// Template (unless `gt_template`), rig, train, pose the test frames, evaluate the
/// initial and the learned weights, report.
pub fn run_stages(
    capture: &Path,
    run: &Path,
    options: &StageOptions,
    reporter: &dyn Reporter,
) -> Result<()> {
    let dir = RunDir::new(run);
    let manifest = Manifest::read(capture)?;
    if !options.gt_template {
        stage(reporter, "template", dir.template_mesh().is_file(), || {
            let mut o = TemplateOptions::default();
            if let Some(n) = options.template_resolution {
                o.resolution = n;
            }
            if let Some(n) = options.template_vertices {
                o.target_vertices = n;
            }
            let t = build_template(capture, &dir, None, &o, &|d, n| {
                reporter.progress("views", d, n)
            })?;
            reporter.finish("views");
            reporter.say(&format!(
                "   template: {} vertices from {} views",
                t.mesh.vertex_count(),
                t.report.views
            ));
            Ok(())
        })?;
    }
    stage(reporter, "rig", dir.rig_info().is_file(), || {
        let truth = manifest.truth_template_path();
        let template = options.gt_template.then_some(truth.as_path());
        rig_stage(capture, &dir, template, reporter).map(|_| ())
    })?;
    if let Some(request) = options
        .carve_template
        .as_ref()
        .filter(|_| !options.gt_template)
    {
        let done = dir.template_dir().join("carve.json").is_file();
        stage(reporter, "carve the template", done, || {
            crate::carve_template(capture, &dir, request, reporter).map(|_| ())
        })?;
    }
    if let Some(request) = options
        .refine_template
        .as_ref()
        .filter(|_| !options.gt_template)
    {
        let done = dir.template_dir().join("refine.json").is_file();
        stage(reporter, "refine the template", done, || {
            crate::refine_template(capture, &dir, request, reporter).map(|_| ())
        })?;
    }
    stage(reporter, "train", dir.networks().is_file(), || {
        // A resumed training continues with its checkpoint's config.
        let resume = dir.checkpoint_dir().is_dir();
        let request = TrainRequest {
            resume,
            config: options.config.clone().filter(|_| !resume),
            device: options.device,
            ..TrainRequest::default()
        };
        match train_stage(capture, &dir, &request, None, reporter)? {
            TrainOutcome::Finished { .. } => Ok(()),
            TrainOutcome::Interrupted { stage, step } => {
                bail!("training stopped at stage {} step {step}", stage.name())
            }
        }
    })?;
    let test = manifest
        .test
        .ok_or_else(|| anyhow::anyhow!("{}: no test frames", manifest.path.display()))?;
    let posed = dir.posed_test();
    stage(
        reporter,
        "pose the test motion",
        posed.join(posed_frame_name(test.end - 1)).is_file(),
        || {
            let poser = LearnedPoser::for_capture(run, &Capture::open(capture)?)?;
            pose_learned(&poser, test, &posed, reporter)
        },
    )?;
    stage(
        reporter,
        "evaluate the initial weights",
        metrics_json(&dir.eval_initial_dir()).is_file(),
        || {
            let request = EvalRequest {
                posed: Some(PosedSource::Method(Method::InitialWeights)),
                options: RunEvalOptions {
                    out_dir: Some(dir.eval_initial_dir()),
                    error_maps: Some(ErrorMapOptions::default()),
                    ..RunEvalOptions::default()
                },
            };
            evaluate(run, Some(capture), &request, reporter).map(|_| ())
        },
    )?;
    stage(
        reporter,
        "evaluate the learned field",
        metrics_json(&dir.eval_dir()).is_file(),
        || {
            // The initial weights' colour scale, so the report's maps compare side by side.
            let initial_scale = std::fs::read_to_string(metrics_json(&dir.eval_initial_dir()))
                .ok()
                .and_then(|t| serde_json::from_str::<vinecs_eval::EvalReport>(&t).ok())
                .and_then(|r| r.error_map_max_cm);
            // The files are this run's template posed, so the rig's labels fit them.
            let labels = dir.rig_labels();
            let part_labels = if labels.is_file() {
                Some(vinecs_rig::read_labels_txt(&labels)?)
            } else {
                None
            };
            let request = EvalRequest {
                posed: Some(PosedSource::Files(posed.clone())),
                options: RunEvalOptions {
                    error_maps: Some(ErrorMapOptions {
                        max_cm: initial_scale,
                        ..ErrorMapOptions::default()
                    }),
                    part_labels,
                    ..RunEvalOptions::default()
                },
            };
            evaluate(run, Some(capture), &request, reporter).map(|_| ())
        },
    )?;
    stage(reporter, "report", false, || {
        write_run_report(run, Some(capture), &ReportRequest::default()).map(|_| ())
    })
}

/// The test frames' mean Chamfer (cm) of the initial and the learned weights, where evaluated.
#[derive(Clone, Debug, PartialEq)]
pub struct TestSummary {
    /// The evaluated methods: name, Chamfer (cm) when its `metrics.json` reads, the file.
    pub rows: Vec<(&'static str, Option<f64>, PathBuf)>,
}

/// Reads the run's two evaluations.
pub fn test_summary(run: &Path) -> TestSummary {
    let dir = RunDir::new(run);
    let chamfer = |path: &Path| -> Option<f64> {
        let text = std::fs::read_to_string(path).ok()?;
        let r: vinecs_eval::EvalReport = serde_json::from_str(&text).ok()?;
        Some(r.mean.chamfer_cm)
    };
    let rows = [
        (
            "initial bone-heat weights",
            metrics_json(&dir.eval_initial_dir()),
        ),
        ("learned skinning field", metrics_json(&dir.eval_dir())),
    ]
    .into_iter()
    .map(|(name, path)| (name, chamfer(&path), path))
    .collect();
    TestSummary { rows }
}
