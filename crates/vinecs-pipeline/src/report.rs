//! The run's HTML report: what of the run exists (rig, training, evaluations), the
//! capture's images for overlays, and the learned field for pose-dependent weight maps.

use crate::{GlbExport, glb_bytes, load_run};
use anyhow::{Context, Result};
use std::path::{Path, PathBuf};
use std::sync::Mutex;
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras;
use vinecs_export::CharacterRef;
use vinecs_export::report::{CaptureView, ReportInput, write_report};
use vinecs_run::RunDir;
use vinecs_skeleton::read_motion_file;

/// How the report looks and where it goes.
#[derive(Clone, Debug)]
pub struct ReportRequest {
    /// The HTML file (default `<run>/report.html`).
    pub out: Option<PathBuf>,
    /// A motion for the heat maps' posed views (default: the capture's).
    pub motion: Option<PathBuf>,
    /// Cameras to overlay.
    pub cameras: usize,
    /// Image width in the page, pixels.
    pub image_width: u32,
    /// Other runs to list in the metrics table: (name, run folder), e.g. the static-weights
    /// ablation; their `eval/metrics.json` is read.
    pub compare: Vec<(String, PathBuf)>,
    /// Leave out the interactive 3D view (and its inlined glb).
    pub no_viewer: bool,
}

impl Default for ReportRequest {
    fn default() -> Self {
        ReportRequest {
            out: None,
            motion: None,
            cameras: 3,
            image_width: 360,
            compare: Vec::new(),
            no_viewer: false,
        }
    }
}

/// Writes the report of `run` (with overlays when `capture` is given); returns the file
/// and its size in bytes.
pub fn write_run_report(
    run: &Path,
    capture: Option<&Path>,
    request: &ReportRequest,
) -> Result<(PathBuf, usize)> {
    let dir = RunDir::new(run);
    let out = request.out.clone().unwrap_or_else(|| dir.report());
    let mut notes = Vec::new();
    let loaded = match load_run(run, capture) {
        Ok((rigged, manifest)) => Some((rigged, manifest)),
        Err(e) => {
            notes.push(("rig".to_string(), format!("not available yet ({e:#})")));
            None
        }
    };
    let manifest = match &loaded {
        Some((_, m)) => m.clone(),
        None => capture.map(Manifest::read).transpose()?,
    };
    let rigged = loaded.as_ref().map(|(r, _)| r);
    let cameras = match &manifest {
        Some(m) => read_cameras(&m.cameras)?,
        None => Vec::new(),
    };
    let capture_motion = match (&manifest, rigged) {
        (Some(m), Some(r)) => Some(read_motion_file(&m.motion, &r.skeleton)?),
        _ => None,
    };
    let extra_motion = match (&request.motion, rigged) {
        (Some(p), Some(r)) => Some(read_motion_file(p, &r.skeleton)?),
        _ => None,
    };
    let texture = rigged
        .and_then(|r| r.mesh.texture.as_ref())
        .and_then(|p| vinecs_capture::image::read_rgb(p).ok());
    let image_fn = |c: usize, f: usize| -> PathBuf {
        let m = manifest.as_ref().expect("capture present");
        m.frame_path(&m.images, &cameras[c].name, f)
    };
    let mask_fn = |c: usize, f: usize| -> PathBuf {
        let m = manifest.as_ref().expect("capture present");
        m.frame_path(&m.masks, &cameras[c].name, f)
    };
    let mut input = ReportInput::new(
        &format!(
            "vinecs report: {}",
            rigged.map(|r| r.name.as_str()).unwrap_or("run")
        ),
        run,
    );
    input.image_width = request.image_width;
    input.max_cameras = request.cameras;
    input.texture = texture.as_ref();
    input.motion = extra_motion.as_ref();
    if let Some(r) = rigged {
        input.character = Some(CharacterRef {
            mesh: &r.mesh,
            skeleton: &r.skeleton,
            weights: &r.weights,
            canonical_pose: &r.canonical_pose,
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
            mask: Some(&mask_fn),
            frames,
        });
    } else {
        notes.push((
            "capture".into(),
            "none given (--capture): no overlays".into(),
        ));
    }
    // The learned field's weights for the pose-dependent heat maps, when trained.
    let field = match dir.networks().is_file() {
        true => Some(Mutex::new(vinecs_model::LearnedField::load(run)?)),
        false => None,
    };
    let field_weights = |pose: &[f64]| -> Option<vinecs_skeleton::SkinWeights> {
        let (f, r) = (field.as_ref()?, rigged?);
        let f = f.lock().ok()?;
        let features = f.features(&r.skeleton, pose).ok()?;
        f.skin_weights(&r.mesh.positions, &features).ok()
    };
    let field_pose = |pose: &[f64]| -> Option<Vec<[f32; 3]>> {
        let (f, r) = (field.as_ref()?, rigged?);
        let f = f.lock().ok()?;
        f.pose(&r.mesh.positions, &r.skeleton, pose, &r.canonical_pose)
            .ok()
    };
    if field.is_some() && rigged.is_some() {
        input.weight_field = Some(&field_weights);
        input.learned_pose = Some(&field_pose);
    }
    // The 3D view plays the glb `vinecs export` would write for this run and motion.
    let glb = match (rigged, extra_motion.as_ref().or(capture_motion.as_ref())) {
        (Some(r), Some(m)) if !request.no_viewer => {
            match glb_bytes(r, Some(run), Some(m), &GlbExport::default()) {
                Ok((bytes, _)) => Some(bytes),
                Err(e) => {
                    notes.push(("3D view".into(), format!("no glb: {e:#}")));
                    None
                }
            }
        }
        _ => None,
    };
    input.glb = glb.as_deref();
    input.compare = request
        .compare
        .iter()
        .map(|(name, run)| (name.clone(), RunDir::new(run).eval_dir()))
        .collect();
    input.notes = notes;
    let bytes = write_report(&out, &input).with_context(|| format!("writing {}", out.display()))?;
    Ok((out, bytes))
}
