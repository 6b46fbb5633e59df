//! `vinecs report`: one self-contained HTML page about a run (config, loss curves,
//! metrics, overlays on the capture, error maps, weight heat maps, template views).
//! Sections whose stage has not run say "not available yet".

use crate::export::load_run;
use crate::rigged::read_motion;
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Instant;
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras;
use vinecs_export::CharacterRef;
use vinecs_export::report::{CaptureView, ReportInput, write_report};

#[derive(clap::Args)]
pub struct Args {
    /// The run folder.
    run: PathBuf,
    /// The capture the run was made from (folder or capture.toml): overlays, skeleton, motion.
    #[arg(long)]
    capture: Option<PathBuf>,
    /// A motion for the heat maps' posed views (default: the capture's).
    #[arg(long)]
    motion: Option<PathBuf>,
    /// Output HTML file (default `<run>/report.html`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Cameras to overlay.
    #[arg(long, default_value_t = 3)]
    cameras: usize,
    /// Image width in the page, pixels.
    #[arg(long, default_value_t = 360)]
    image_width: u32,
}

pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| args.run.join("report.html"));
    let mut notes = Vec::new();
    let loaded = match load_run(&args.run, args.capture.as_deref()) {
        Ok(l) => Some(l),
        Err(e) => {
            notes.push(("rig".to_string(), format!("not available yet ({e:#})")));
            None
        }
    };
    let manifest = match &loaded {
        Some(l) => l.manifest.clone(),
        None => args.capture.as_deref().map(Manifest::read).transpose()?,
    };
    let cameras = match &manifest {
        Some(m) => read_cameras(&m.cameras)?,
        None => Vec::new(),
    };
    let capture_motion = match (&manifest, &loaded) {
        (Some(m), Some(l)) => Some(read_motion(&m.motion, &l.rigged.skeleton)?),
        _ => None,
    };
    let extra_motion = match (&args.motion, &loaded) {
        (Some(p), Some(l)) => Some(read_motion(p, &l.rigged.skeleton)?),
        _ => None,
    };
    let texture = loaded
        .as_ref()
        .and_then(|l| l.rigged.mesh.texture.as_ref())
        .and_then(|p| vinecs_capture::image::read_rgb(p).ok());
    let image_fn = |c: usize, f: usize| -> PathBuf {
        let m = manifest.as_ref().expect("capture present");
        m.frame_path(&m.images, &cameras[c].name, f)
    };
    let mut input = ReportInput::new(
        &format!(
            "vinecs report: {}",
            loaded.as_ref().map(|l| l.name.as_str()).unwrap_or("run")
        ),
        &args.run,
    );
    input.image_width = args.image_width;
    input.max_cameras = args.cameras;
    input.texture = texture.as_ref();
    input.motion = extra_motion.as_ref();
    if let Some(l) = &loaded {
        input.character = Some(CharacterRef {
            mesh: &l.rigged.mesh,
            skeleton: &l.rigged.skeleton,
            weights: &l.rigged.weights,
            canonical_pose: &l.rigged.canonical_pose,
        });
    }
    if let (Some(m), Some(motion)) = (&manifest, &capture_motion) {
        let mut frames = vec![m.canonical_frame, m.train.start + m.train.len() / 2];
        if let Some(t) = &m.test {
            frames.push(t.start + t.len() / 2);
        }
        frames.retain(|&f| f < motion.len());
        frames.dedup();
        notes.push(("capture".into(), m.path.display().to_string()));
        input.capture = Some(CaptureView {
            cameras: &cameras,
            motion,
            image: &image_fn,
            frames,
        });
    } else {
        notes.push((
            "capture".into(),
            "none given (--capture): no overlays".into(),
        ));
    }
    // The learned field's weights for the pose-dependent heat maps, when trained.
    let field = match args.run.join("train/networks.safetensors").is_file() {
        true => Some(std::sync::Mutex::new(vinecs_model::LearnedField::load(
            &args.run,
        )?)),
        false => None,
    };
    let field_weights = |pose: &[f64]| -> Option<vinecs_skeleton::SkinWeights> {
        let (f, l) = (field.as_ref()?, loaded.as_ref()?);
        let f = f.lock().ok()?;
        let features = f.features(&l.rigged.skeleton, pose).ok()?;
        f.skin_weights(&l.rigged.mesh.positions, &features).ok()
    };
    if field.is_some() && loaded.is_some() {
        input.weight_field = Some(&field_weights);
    }
    input.notes = notes;
    let bytes = write_report(&out, &input).with_context(|| format!("writing {}", out.display()))?;
    println!(
        "wrote {} ({:.1} MB) in {:.2} s",
        out.display(),
        bytes as f64 / 1e6,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
