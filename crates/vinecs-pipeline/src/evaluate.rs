//! Evaluating a run: which weights pose its template (the learned field of a trained
//! run, else the initial weights, or meshes from files), on which capture, into which folder.

use crate::{LearnedPoser, Reporter};
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use vinecs_capture::{Capture, Manifest};
use vinecs_eval::{
    EvalReport, FilePoser, LbsPoser, Method, PosedSource, Poser, RunEvalOptions, evaluate_run,
};
use vinecs_run::RunDir;
use vinecs_template::TemplateRecord;

/// What an evaluation measures and where it writes.
#[derive(Clone, Debug, Default)]
pub struct EvalRequest {
    /// The posed results: files, or a method (`None`: learned when the run is trained,
    /// else the initial weights).
    pub posed: Option<PosedSource>,
    /// Sampling, ground truth, IoU views, error maps; `out_dir` `None` is `<run>/eval/`.
    pub options: RunEvalOptions,
}

/// The capture a run was built from, as its template stage recorded it.
pub fn recorded_capture(run: &RunDir) -> Option<PathBuf> {
    TemplateRecord::read(run).ok().map(|r| r.capture)
}

/// Evaluates a run on a capture's test frames (default capture: the one its template
/// was built from) and writes `metrics.json` and `metrics.md` into the output folder;
/// returns the report and that folder.
pub fn evaluate(
    run: &Path,
    capture: Option<&Path>,
    request: &EvalRequest,
    reporter: &dyn Reporter,
) -> Result<(EvalReport, PathBuf)> {
    let dir = RunDir::new(run);
    let capture = match capture
        .map(Path::to_path_buf)
        .or_else(|| recorded_capture(&dir))
    {
        Some(c) => c,
        None => bail!(
            "no capture: pass --capture <dir> ({} does not record one)",
            dir.template_info().display()
        ),
    };
    let manifest = Manifest::read(&capture)?;
    let out_dir = request
        .options
        .out_dir
        .clone()
        .unwrap_or_else(|| dir.eval_dir());
    let source = request.posed.clone().unwrap_or_else(|| {
        PosedSource::Method(if dir.networks().is_file() {
            Method::Learned
        } else {
            Method::InitialWeights
        })
    });
    let poser: Box<dyn Poser> = match &source {
        PosedSource::Files(d) => {
            Box::new(FilePoser::new(d).with_context(|| format!("posed meshes in {}", d.display()))?)
        }
        PosedSource::Method(Method::InitialWeights) => Box::new(
            LbsPoser::initial_weights(run, &manifest)
                .context("posing with the initial weights (run vinecs rig first)")?,
        ),
        PosedSource::Method(Method::Learned) => Box::new(
            LearnedPoser::for_capture(run, &Capture::open(&capture)?)
                .context("posing with the learned field (run vinecs train first)")?,
        ),
    };
    let mut options = request.options.clone();
    options.out_dir = Some(out_dir.clone());
    // The rig's labels belong to its template, which both methods pose.
    if options.part_labels.is_none()
        && matches!(source, PosedSource::Method(_))
        && dir.rig_labels().is_file()
    {
        options.part_labels = Some(vinecs_rig::read_labels_txt(&dir.rig_labels())?);
    }
    let posed_dir = match &source {
        PosedSource::Files(d) => Some(d.as_path()),
        PosedSource::Method(_) => None,
    };
    let report = evaluate_run(
        run,
        &manifest,
        poser.as_ref(),
        posed_dir,
        &options,
        &|done, total| reporter.progress("eval", done, total),
    )?;
    reporter.finish("eval");
    report.write_to(&out_dir)?;
    Ok((report, out_dir))
}
