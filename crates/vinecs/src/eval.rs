//! `vinecs eval`: Chamfer / M2S / S2M (cm) and silhouette IoU of a run's posed
//! results on a capture's test frames, into `<run>/eval/` (docs/evaluation.md).

use crate::progress;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use vinecs_capture::Manifest;
use vinecs_eval::{
    ErrorMapOptions, EvalSettings, FilePoser, IouViews, LbsPoser, Method, PosedSource, Poser,
    RunEvalOptions, evaluate_run,
};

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
}

/// The run's trained field posing its template on the capture's motion. The field runs
/// one frame at a time behind a lock (its tensors are not shared between threads).
struct LearnedPoser {
    field: std::sync::Mutex<vinecs_model::LearnedField>,
    template: vinecs_geometry::Mesh,
    skeleton: vinecs_skeleton::Skeleton,
    motion: vinecs_skeleton::Motion,
}

impl LearnedPoser {
    fn new(run: &Path, manifest: &Manifest) -> Result<Self> {
        let field = vinecs_model::LearnedField::load(run)?;
        let rig = vinecs_rig::RigOutput::read(run)?;
        let template = crate::rigged::read_mesh(Path::new(&rig.meta.template))?;
        let (skeleton, motion) =
            vinecs_skeleton::read_skeleton_and_motion(&manifest.skeleton, &manifest.motion)?;
        Ok(LearnedPoser {
            field: std::sync::Mutex::new(field),
            template,
            skeleton,
            motion,
        })
    }
}

impl Poser for LearnedPoser {
    fn method(&self) -> String {
        Method::Learned.name().into()
    }

    fn pose(&self, frames: &[usize]) -> Result<Vec<vinecs_geometry::Mesh>, vinecs_eval::EvalError> {
        let field = self.field.lock().unwrap_or_else(|e| e.into_inner());
        frames
            .iter()
            .map(|&f| {
                if f >= self.motion.len() {
                    return Err(vinecs_eval::EvalError::Input(format!(
                        "frame {f} is past the motion's {} frames",
                        self.motion.len()
                    )));
                }
                let positions = field
                    .pose(
                        &self.template.positions,
                        &self.skeleton,
                        self.motion.frame(f),
                        &field.canonical_pose,
                    )
                    .map_err(|e| vinecs_eval::EvalError::Input(e.to_string()))?;
                let mut mesh = self.template.clone();
                mesh.positions = positions;
                Ok(mesh)
            })
            .collect()
    }
}

/// The capture a run was built from, as `vinecs template` records it.
fn recorded_capture(run: &Path) -> Option<PathBuf> {
    let text = std::fs::read_to_string(run.join("template").join("template.json")).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v.get("capture")?.as_str().map(PathBuf::from)
}

pub fn run(args: Args) -> Result<()> {
    let capture = match args.capture.clone().or_else(|| recorded_capture(&args.run)) {
        Some(c) => c,
        None => bail!(
            "no capture: pass --capture <dir> ({} does not record one)",
            args.run.join("template/template.json").display()
        ),
    };
    let manifest = Manifest::read(&capture)?;
    let out_dir = args.out.clone().unwrap_or_else(|| args.run.join("eval"));
    let source = match &args.posed {
        Some(dir) => PosedSource::Files(dir.clone()),
        None => PosedSource::Method(args.method.unwrap_or_else(|| {
            if args
                .run
                .join("train")
                .join("networks.safetensors")
                .is_file()
            {
                Method::Learned
            } else {
                Method::InitialWeights
            }
        })),
    };
    let poser: Box<dyn Poser> = match &source {
        PosedSource::Files(dir) => Box::new(
            FilePoser::new(dir).with_context(|| format!("posed meshes in {}", dir.display()))?,
        ),
        PosedSource::Method(Method::InitialWeights) => Box::new(
            LbsPoser::initial_weights(&args.run, &manifest)
                .context("posing with the initial weights (run vinecs rig first)")?,
        ),
        PosedSource::Method(Method::Learned) => Box::new(
            LearnedPoser::new(&args.run, &manifest)
                .context("posing with the learned field (run vinecs train first)")?,
        ),
    };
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
        out_dir: Some(out_dir.clone()),
    };
    let frames = manifest.test.map_or(0, |t| t.len());
    let bar = progress::bar(frames as u64, "eval");
    let posed_dir = match &source {
        PosedSource::Files(d) => Some(d.as_path()),
        PosedSource::Method(_) => None,
    };
    let report = evaluate_run(
        &args.run,
        &manifest,
        poser.as_ref(),
        posed_dir,
        &options,
        &|done, _| bar.set_position(done as u64),
    )?;
    bar.finish_and_clear();
    report.write_to(&out_dir)?;
    let m = &report.mean;
    println!(
        "{} on {} test frames ({} samples, seed {}): Chamfer {:.3} cm, M2S {:.3} cm, S2M {:.3} cm{}",
        report.method,
        report.frames.len(),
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
    if !report.skipped_frames.is_empty() {
        println!(
            "left out {} test frames without ground truth",
            report.skipped_frames.len()
        );
    }
    println!(
        "wrote {} and metrics.md{} in {:.2} s",
        out_dir.join("metrics.json").display(),
        if report.error_maps.is_empty() {
            String::new()
        } else {
            format!(", {} error maps", report.error_maps.len())
        },
        report.seconds.get("total").copied().unwrap_or(0.0)
    );
    Ok(())
}
