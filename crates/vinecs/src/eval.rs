//! `vinecs eval`: Chamfer / M2S / S2M (cm) and silhouette IoU of a run's posed
//! results on a capture's test frames, into `<run>/eval/` (docs/evaluation.md).

use crate::progress::CliReporter;
use anyhow::Result;
use std::path::PathBuf;
use vinecs_eval::{
    ErrorMapOptions, EvalSettings, IouViews, Method, PosedSource, RunEvalOptions, Split,
};
use vinecs_pipeline::{EvalRequest, evaluate};
use vinecs_run::metrics_json;

#[derive(clap::Args)]
pub struct Args {
    /// Run folder (holds template/, rig/, …); results go to <run>/eval/.
    run: PathBuf,
    /// Capture folder or its capture.toml (default: the capture recorded in <run>/template/template.json).
    #[arg(long)]
    capture: Option<PathBuf>,
    /// Points sampled on each mesh, each direction.
    #[arg(long, default_value_t = vinecs_eval::DEFAULT_SAMPLES)]
    samples: usize,
    /// Sampling seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Ground-truth meshes: a folder of PLY/OBJ, one per test frame, frame number in the file name (default: the capture's own ground truth: the manifest's `truth` pattern, else gt/test/).
    #[arg(long)]
    gt: Option<PathBuf>,
    /// Posed results to evaluate: a folder of PLY/OBJ, one per test frame, frame number in the file name (default: pose with --method).
    #[arg(long, conflicts_with = "method")]
    posed: Option<PathBuf>,
    /// How the run poses its template when --posed is not given: learned (the trained skinning field, the default for trained runs) or initial-weights (LBS with the rig's bone-heat weights, the default before training).
    #[arg(long)]
    method: Option<Method>,
    /// Cameras for silhouette IoU, comma-separated (default: all).
    #[arg(long, value_delimiter = ',')]
    views: Option<Vec<String>>,
    /// Skip silhouette IoU.
    #[arg(long, conflicts_with = "views")]
    no_iou: bool,
    /// Render per-vertex M2S error maps to <run>/eval/error_<frame>_<camera>.png.
    #[arg(long)]
    error_maps: bool,
    /// Test frames with error maps (spread evenly).
    #[arg(long, default_value_t = 3)]
    error_map_frames: usize,
    /// Cameras per error-map frame (k views: cameras i·n/k of the capture's n).
    #[arg(long, default_value_t = 2)]
    error_map_views: usize,
    /// Top of the error-map colour scale in cm (default: the 95th percentile, rounded up).
    #[arg(long)]
    error_max_cm: Option<f32>,
    /// Frames posed and held in memory at once.
    #[arg(long, default_value_t = 8)]
    chunk: usize,
    /// Output folder for metrics.json, metrics.md and error maps (default: <run>/eval/).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Frames to evaluate: test (held out, the default) or train (the frames the run was fitted to; needs their ground truth), to tell fitting from generalizing.
    #[arg(long, default_value = "test")]
    frames: Split,
}

pub fn run(args: Args) -> Result<()> {
    let options = RunEvalOptions {
        settings: EvalSettings {
            samples: args.samples.max(1),
            seed: args.seed,
        },
        gt: args.gt.clone(),
        iou_views: match (&args.views, args.no_iou) {
            (_, true) => IouViews::None,
            (Some(v), _) => IouViews::Named(v.clone()),
            (None, false) => IouViews::All,
        },
        error_maps: args.error_maps.then(|| ErrorMapOptions {
            frames: args.error_map_frames,
            views: args.error_map_views,
            max_cm: args.error_max_cm,
            ..ErrorMapOptions::default()
        }),
        chunk: args.chunk.max(1),
        out_dir: args.out.clone(),
        part_labels: None,
        split: args.frames,
    };
    let request = EvalRequest {
        posed: match (&args.posed, args.method) {
            (Some(dir), _) => Some(PosedSource::Files(dir.clone())),
            (None, Some(m)) => Some(PosedSource::Method(m)),
            (None, None) => None,
        },
        options,
    };
    let (report, out_dir) = evaluate(
        &args.run,
        args.capture.as_deref(),
        &request,
        &CliReporter::default(),
    )?;
    let m = &report.mean;
    println!(
        "{} on {} {} frames ({} samples, seed {}): Chamfer {:.3} cm, M2S {:.3} cm, S2M {:.3} cm{}",
        report.method,
        report.frames.len(),
        report.split.name(),
        report.settings.samples,
        report.settings.seed,
        m.chamfer_cm,
        m.m2s_cm,
        m.s2m_cm,
        report
            .mean_iou
            .map(|i| format!(", silhouette IoU {i:.4}"))
            .unwrap_or_default()
    );
    if let Some(c) = report.mean_correspondence_cm {
        println!("same-vertex distance to the truth (one topology): {c:.3} cm");
    }
    if !report.parts.is_empty() {
        let parts: Vec<String> = report
            .parts
            .iter()
            .map(|p| match p.correspondence_cm {
                Some(c) => format!("{} {:.3}/{c:.3}", p.name, p.vertex_m2s_cm),
                None => format!("{} {:.3}", p.name, p.vertex_m2s_cm),
            })
            .collect();
        println!(
            "by part (vertex M2S{} cm): {}",
            if report.mean_correspondence_cm.is_some() {
                " / same-vertex"
            } else {
                ""
            },
            parts.join(", ")
        );
    }
    if !report.skipped_frames.is_empty() {
        println!(
            "left out {} {} frames without ground truth",
            report.skipped_frames.len(),
            report.split.name()
        );
    }
    println!(
        "wrote {} and metrics.md{} in {:.2} s",
        metrics_json(&out_dir).display(),
        if report.error_maps.is_empty() {
            String::new()
        } else {
            format!(", {} error maps", report.error_maps.len())
        },
        report.seconds.get("total").copied().unwrap_or(0.0)
    );
    Ok(())
}
