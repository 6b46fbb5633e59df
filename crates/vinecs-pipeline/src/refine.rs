//! Multi-frame template refinement (`vinecs refine`): the canonical-frame template posed
//! with its initial weights into the training frames, and one pose-independent
//! displacement field `x̄ → x̄ + d(x̄)` fitted to the silhouettes of all of them (with the
//! Laplacian regularizer), so that concavities the canonical frame's visual hull cannot
//! see open up where other poses show them. The run's template is replaced by the
//! displaced one (the hull stays as `template/hull.ply`) and rigged again.

use crate::{Reporter, rig_stage};
use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::time::Instant;
use vinecs_geometry::{MeshTopology, PlyFormat, read_mesh, write_ply};
use vinecs_model::data::TrainData;
use vinecs_model::train::{Progress, schedule};
use vinecs_model::{TrainConfig, TrainOptions, TrainOutcome, train};
use vinecs_run::RunDir;

/// How [`refine_template`] fits the displacement field.
#[derive(Clone, Debug)]
pub struct RefineRequest {
    /// Silhouette steps (each one batch of `batch_frames` training frames).
    pub iterations: usize,
    /// Steps that first pull the field's random initial offsets to zero.
    pub fit: usize,
    /// Views per frame and step.
    pub views_per_frame: usize,
    /// A TOML file whose keys override the refinement's training config.
    pub config: Option<PathBuf>,
    /// How far (in pixels at the subject, the cameras' mean) the hull is inflated along
    /// its normals before the inward fit: binary masks place each silhouette's edge only
    /// to within half a pixel, so the hull of several is too thin where they all see it
    /// and an inward-only fit could not mend that. `None`: [`DEFAULT_MARGIN_PX`] for
    /// binary masks, 0 for masks with coverage (grey edges), whose hull is not too thin.
    pub margin_px: Option<f32>,
}

impl Default for RefineRequest {
    fn default() -> Self {
        RefineRequest {
            iterations: 800,
            fit: 150,
            views_per_frame: 6,
            config: None,
            margin_px: None,
        }
    }
}

/// Where the fit's silhouette targets sit, pixels inside the mask's edge (`silhouette_inset`
/// with `mask_edge` targets; `docs/template.md`, "Multi-frame refinement").
pub const REFINE_SILHOUETTE_INSET: f32 = 0.3;

/// [`RefineRequest::margin_px`]'s default for binary masks (`docs/template.md`,
/// "Multi-frame refinement").
pub const DEFAULT_MARGIN_PX: f32 = 0.15;

/// True when some mask of the capture's canonical frame has partly covered pixels.
pub fn masks_have_coverage(manifest: &vinecs_capture::Manifest) -> Result<bool> {
    let cameras = vinecs_capture::calibration::read_cameras(&manifest.cameras)?;
    for camera in &cameras {
        let path = manifest.frame_path(&manifest.masks, &camera.name, manifest.canonical_frame);
        if vinecs_capture::image::has_partial_coverage(&vinecs_capture::image::read_coverage(
            &path,
        )?) {
            return Ok(true);
        }
    }
    Ok(false)
}

/// The mean size (metres) of one pixel at `point` over `cameras`: distance over focal
/// length.
pub fn pixel_footprint(cameras: &[vinecs_capture::Camera], point: [f64; 3]) -> f64 {
    let sizes: Vec<f64> = cameras
        .iter()
        .map(|c| {
            let o = c.centre();
            let d = [o.x - point[0], o.y - point[1], o.z - point[2]];
            (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt() / c.fx
        })
        .filter(|s| s.is_finite())
        .collect();
    sizes.iter().sum::<f64>() / sizes.len().max(1) as f64
}

/// `mesh` with every vertex moved `distance` metres along its area-weighted normal.
pub fn inflated(mesh: &vinecs_geometry::Mesh, distance: f32) -> vinecs_geometry::Mesh {
    let normals = vinecs_geometry::normals::vertex_normals(mesh);
    let mut out = mesh.clone();
    for (p, n) in out.positions.iter_mut().zip(&normals) {
        for k in 0..3 {
            p[k] += distance * n[k];
        }
    }
    out.normals = None;
    out
}

/// What a refinement did (`template/refine.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct RefineReport {
    /// Vertices of the template.
    pub vertices: usize,
    /// Mean and largest offset applied, metres.
    pub mean_offset_m: f64,
    /// Largest offset applied, metres.
    pub max_offset_m: f64,
    /// Whether the refined template is still closed and manifold (the topology is the
    /// hull's; only positions move).
    pub closed_manifold: bool,
    /// Chamfer (cm) of the hull and of the refined template against the capture's true
    /// template, when the capture has one.
    pub chamfer_cm_before: Option<f64>,
    /// See `chamfer_cm_before`.
    pub chamfer_cm_after: Option<f64>,
    /// M2S and S2M (cm) of the hull and of the refined template, when the capture has a
    /// true template: `[[m2s, s2m] before, [m2s, s2m] after]`.
    pub m2s_s2m_cm: Option<[[f64; 2]; 2]>,
    /// How far the hull was inflated before the fit: pixels, and metres.
    #[serde(default)]
    pub margin: [f64; 2],
    /// Whether the canonical frame's masks have partly covered pixels (then the default
    /// margin is 0).
    #[serde(default)]
    pub mask_coverage: bool,
    /// Seconds of the fit.
    pub seconds: f64,
}

/// The training config of the refinement: the `cpu` preset's networks and losses, the
/// displacement network without pose input and moving only inward along the normals (a
/// free offset field absorbs the initial weights' skinning errors instead: on
/// `default-cmu` it moved the T-posed arms 10 cm down toward the clip's poses and the
/// template's Chamfer rose from 1.07 to 1.21 cm), stage 0 and stage 1 only.
pub fn refine_config(request: &RefineRequest) -> Result<TrainConfig> {
    let mut c = TrainConfig::cpu();
    c.preset = "refine".into();
    c.ablation.displacement = true;
    c.displacement_pose = false;
    c.displacement_inward = true;
    c.anchor_canonical = true;
    c.iterations.fit = request.fit;
    c.iterations.silhouette = request.iterations;
    c.iterations.albedo = 0;
    c.iterations.shadow = 0;
    c.iterations.refine = 0;
    c.views_per_frame = request.views_per_frame;
    c.checkpoint_every = 0;
    c.silhouette_target = vinecs_model::config::SilhouetteTarget::MaskEdge;
    c.silhouette_inset = REFINE_SILHOUETTE_INSET;
    if let Some(path) = &request.config {
        let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
        c = c
            .merged_with_toml(&text)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    Ok(c)
}

/// The distance (metres) between each pair of corresponding points.
fn distances(a: &[[f32; 3]], b: &[[f32; 3]]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(a, b)| {
            let d = [b[0] - a[0], b[1] - a[1], b[2] - a[2]];
            ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2]) as f64).sqrt()
        })
        .collect()
}

fn hull_centre(mesh: &vinecs_geometry::Mesh) -> [f64; 3] {
    let mut c = [0.0f64; 3];
    for p in &mesh.positions {
        for k in 0..3 {
            c[k] += p[k] as f64;
        }
    }
    c.map(|x| x / mesh.positions.len().max(1) as f64)
}

/// Refines `run`'s template (rigging it first when it has no rig), replaces it and rigs
/// the refined one. A run already refined (`template/refine.json` exists) is left as it
/// is; an interrupted one resumes from the fit's checkpoint.
pub fn refine_template(
    capture: &Path,
    run: &RunDir,
    request: &RefineRequest,
    reporter: &dyn Reporter,
) -> Result<Option<RefineReport>> {
    if let Some(m) = request.margin_px
        && !(m.is_finite() && (0.0..=2.0).contains(&m))
    {
        anyhow::bail!("the refinement's margin is {m} pixels: it must be in [0, 2]");
    }
    let hull_path = run.template_dir().join("hull.ply");
    let record = run.template_dir().join("refine.json");
    if record.is_file() {
        reporter.say(&format!(
            "   {} exists: the template is already refined",
            record.display()
        ));
        return Ok(None);
    }
    let template_path = run.template_mesh();
    // After an interruption between the writes below, the hull is the saved one.
    let source = if hull_path.is_file() {
        &hull_path
    } else {
        &template_path
    };
    let hull = read_mesh(source)
        .with_context(|| format!("{}: the template to refine", source.display()))?;
    crate::ensure_rig(capture, run, reporter)?;
    let t = Instant::now();
    // The fit trains in its own run folder, on a copy of the template and rig.
    let work = RunDir::new(run.root().join("refine"));
    let config = refine_config(request)?;
    let manifest = vinecs_capture::Manifest::read(capture)?;
    let cameras = vinecs_capture::calibration::read_cameras(&manifest.cameras)?;
    let centre = hull_centre(&hull);
    let mask_coverage = masks_have_coverage(&manifest)?;
    let margin_px = request.margin_px.unwrap_or(if mask_coverage {
        0.0
    } else {
        DEFAULT_MARGIN_PX
    });
    let margin_m = margin_px as f64 * pixel_footprint(&cameras, centre);
    if !work.rig_info().is_file() {
        crate::quality::copy_dir(&run.template_dir(), &work.template_dir())?;
        // The fit starts from the inflated hull; the hull's rig serves it (the same
        // vertices, a fraction of a pixel away).
        let start = inflated(&hull, margin_m as f32);
        write_ply(&work.template_mesh(), &start, PlyFormat::BinaryLittleEndian)?;
        crate::quality::copy_dir(&run.rig_dir(), &work.rig_dir())?;
    }
    let start = read_mesh(&work.template_mesh())
        .with_context(|| format!("{}: the inflated hull", work.template_mesh().display()))?;
    let data = TrainData::load(capture, work.root(), &work.template_mesh(), &config)?;
    let total_steps: usize = schedule(&config).iter().map(|(_, n)| n).sum();
    let mut done = 0usize;
    let mut cb = |p: &Progress| {
        if let Progress::Step(_) = p {
            done += 1;
            reporter.progress("refine template", done, total_steps);
        }
    };
    let mut options = TrainOptions::new(work.root());
    options.resume = true;
    options.progress = Some(&mut cb);
    let outcome = train(&data, &config, options)?;
    reporter.finish("refine template");
    if !matches!(outcome, TrainOutcome::Finished { .. }) {
        anyhow::bail!("the refinement's fit stopped before its end");
    }
    let field = vinecs_model::LearnedField::load(work.root())?;
    let canonical = data.canonical_pose.clone();
    let features = vec![0.0f32; field.pose_dim];
    let refined_positions = field
        .pose_with_features(
            &start.positions,
            &data.skeleton,
            &canonical,
            &canonical,
            &features,
        )
        .map_err(|e| anyhow::anyhow!("{}: {e}", work.root().display()))?;
    let offsets = distances(&hull.positions, &refined_positions);
    let fit_motion = distances(&start.positions, &refined_positions)
        .iter()
        .sum::<f64>()
        / refined_positions.len().max(1) as f64;
    if fit_motion < 1e-4 {
        // An inward field whose silhouettes pull outward everywhere sinks its depth into
        // the softplus' flat end and stays there.
        reporter.say(&format!(
            "   warning: the fit moved the surface by {:.3} mm on average: the silhouettes \
             pull outward nearly everywhere (a larger --margin lets it move)",
            fit_motion * 1e3
        ));
    }
    let mut refined = hull.clone();
    refined.positions = refined_positions;
    let truth = data.manifest.truth_template_path();
    let metrics = if truth.is_file() {
        let truth = read_mesh(&truth)?;
        let c = |m| vinecs_eval::chamfer(m, &truth, 100_000, 7);
        Some((c(&hull)?, c(&refined)?))
    } else {
        None
    };
    let (before, after) = match &metrics {
        Some((b, a)) => (Some(b.chamfer_cm), Some(a.chamfer_cm)),
        None => (None, None),
    };
    let report = RefineReport {
        vertices: hull.vertex_count(),
        mean_offset_m: offsets.iter().sum::<f64>() / offsets.len().max(1) as f64,
        max_offset_m: offsets.iter().copied().fold(0.0, f64::max),
        closed_manifold: MeshTopology::of(&refined).is_closed_manifold(),
        chamfer_cm_before: before,
        chamfer_cm_after: after,
        m2s_s2m_cm: metrics
            .as_ref()
            .map(|(b, a)| [[b.m2s_cm, b.s2m_cm], [a.m2s_cm, a.s2m_cm]]),
        margin: [margin_px as f64, margin_m],
        mask_coverage,
        seconds: t.elapsed().as_secs_f64(),
    };
    // The hull first, so an interruption leaves either the old template or both.
    write_ply(&hull_path, &hull, PlyFormat::BinaryLittleEndian)?;
    write_ply(&template_path, &refined, PlyFormat::BinaryLittleEndian)?;
    reporter.say(&format!(
        "   refined: mean offset {:.2} mm, max {:.1} mm{}",
        report.mean_offset_m * 1e3,
        report.max_offset_m * 1e3,
        match (before, after) {
            (Some(b), Some(a)) => format!("; Chamfer to the true template {b:.3} → {a:.3} cm"),
            _ => String::new(),
        }
    ));
    // The rig of the hull does not fit the refined surface's labels and geodesics.
    rig_stage(capture, run, None, reporter)?;
    let json = serde_json::to_string_pretty(&report)?;
    vinecs_geometry::io::write_bytes_atomic(&record, json.as_bytes())?;
    Ok(Some(report))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A unit icosphere inflated by 0.1 has every vertex at radius 1.1, and two cameras
    /// 4 m away at fx 400 and 2 m away at fx 200 see a centimetre per pixel.
    #[test]
    fn inflation_moves_along_normals_and_the_footprint_is_distance_over_focal_length() {
        let sphere = vinecs_geometry::shapes::icosphere(3);
        let out = inflated(&sphere, 0.1);
        for p in &out.positions {
            let r = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
            assert!((r - 1.1).abs() < 1e-3, "radius {r}");
        }
        let json = r#"{"format": "vinecs-cameras", "version": 1, "cameras": [
          {"name": "a", "width": 320, "height": 240, "fx": 400, "fy": 400, "cx": 160, "cy": 120,
           "rotation": [[1,0,0],[0,1,0],[0,0,1]], "translation": [0, 0, 4]},
          {"name": "b", "width": 320, "height": 240, "fx": 200, "fy": 200, "cx": 160, "cy": 120,
           "rotation": [[1,0,0],[0,1,0],[0,0,1]], "translation": [0, 0, 2]}
        ]}"#;
        let cameras =
            vinecs_capture::calibration::parse_cameras_json(json, Path::new("c.json")).unwrap();
        let f = pixel_footprint(&cameras, [0.0, 0.0, 0.0]);
        assert!((f - 0.01).abs() < 1e-12, "footprint {f}");
    }
}
