//! Carving the template with every training frame (`vinecs carve`): the canonical
//! frame's hull field, its inside points posed into each training frame with the
//! initial weights and tested against that frame's masks
//! ([`vinecs_template::PosedCarving`]), then meshed again and rigged again. Unlike
//! `vinecs refine`, which moves the hull's vertices, it changes the volume, so it can
//! open what the canonical frame's views never see apart (the web between the thighs).

use crate::{Reporter, rig_stage};
use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::Path;
use std::time::Instant;
use vinecs_capture::Manifest;
use vinecs_geometry::bvh::TriangleBvh;
use vinecs_geometry::glam::{DAffine3, DVec3};
use vinecs_geometry::isosurface::signed_volume;
use vinecs_geometry::{Mesh, MeshTopology, PlyFormat, read_mesh, write_ply};
use vinecs_rig::RigOutput;
use vinecs_run::RunDir;
use vinecs_skeleton::SkinWeights;
use vinecs_template::{
    PosedCarving, TemplateRecord, carved_hull, load_masks, load_views, surface_from,
};

/// How [`carve_template`] tests the posed points.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CarveRequest {
    /// Views (over all frames) in which a point may land outside the masks and still be
    /// kept: the skinning errors of the initial weights.
    pub tolerated: usize,
    /// Pixels taken off every distance before it is counted: a point is carved only
    /// where its posed position lies this far outside the silhouette.
    pub inset_px: f32,
    /// Every `frame_stride`-th training frame is used.
    pub frame_stride: usize,
    /// Count a point outside a view only where its skinned position and its rigid
    /// motion with each of its bones (up to [`MAX_BONES`] weighing at least
    /// `bone_weight`) all are: the initial weights blend bones where the true surface
    /// may follow one of them.
    pub each_bone: bool,
    /// The least weight of a bone whose rigid motion [`Self::each_bone`] tests.
    #[serde(default = "default_bone_weight")]
    pub bone_weight: f32,
}

fn default_bone_weight() -> f32 {
    0.1
}

/// Bones whose rigid motion [`CarveRequest::each_bone`] tests, at most.
pub const MAX_BONES: usize = 3;

/// A point's skinned position, then (for `out` longer than one) its rigid motion with
/// each of its heaviest bones, padded with the skinned position.
fn motion_candidates(
    point: [f32; 3],
    weights: &SkinWeights,
    index: usize,
    transforms: &[DAffine3],
    min_weight: f32,
    out: &mut [[f32; 3]],
) {
    let p = DVec3::from(point.map(f64::from));
    let (js, ws) = weights.influences(index);
    let skinned: DVec3 = js
        .iter()
        .zip(ws)
        .map(|(&j, &w)| w as f64 * transforms[j as usize].transform_point3(p))
        .sum();
    let skinned = skinned.as_vec3().to_array();
    out.fill(skinned);
    let mut bones: Vec<(u32, f32)> = js.iter().copied().zip(ws.iter().copied()).collect();
    bones.sort_by(|a, b| b.1.total_cmp(&a.1));
    // The heaviest bone always: where weights spread over many bones (a spine, the
    // shoulder girdle) no single one may reach `min_weight`.
    let heavy = bones
        .iter()
        .enumerate()
        .filter(|(k, (_, w))| *k == 0 || *w >= min_weight)
        .map(|(_, b)| b);
    for (slot, (j, _)) in out.iter_mut().skip(1).zip(heavy) {
        *slot = transforms[*j as usize]
            .transform_point3(p)
            .as_vec3()
            .to_array();
    }
}

impl Default for CarveRequest {
    fn default() -> Self {
        CarveRequest {
            tolerated: 8,
            inset_px: 0.0,
            frame_stride: 1,
            each_bone: true,
            bone_weight: default_bone_weight(),
        }
    }
}

/// What a carving did (`template/carve.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct CarveReport {
    /// The request it ran with.
    pub request: CarveRequest,
    /// Training frames used.
    pub frames: usize,
    /// Views tested per point, over all frames.
    pub observations: usize,
    /// Grid points inside the canonical hull, and how many of them were carved.
    pub inside_points: usize,
    /// See `inside_points`.
    pub carved_points: usize,
    /// The enclosed volume before and after, litres.
    pub volume_litres: [f64; 2],
    /// Vertices of the carved template.
    pub vertices: usize,
    /// Chamfer (cm) against the capture's true template before and after, when it has one.
    pub chamfer_cm: Option<[f64; 2]>,
    /// M2S and S2M (cm) before and after, when the capture has a true template.
    pub m2s_s2m_cm: Option<[[f64; 2]; 2]>,
    /// Seconds of the whole stage, rigging excluded.
    pub seconds: f64,
}

/// The carving's input, kept beside the carved template (and restored when a carving
/// was interrupted before its record was written).
fn single_frame_path(run: &RunDir) -> std::path::PathBuf {
    run.template_dir().join("single_frame.ply")
}

/// Weights for points inside or near `mesh`: those of the nearest surface point,
/// interpolated over its triangle's corners.
fn nearest_surface_weights(mesh: &Mesh, weights: &SkinWeights, points: &[[f32; 3]]) -> SkinWeights {
    let bvh = TriangleBvh::new(&mesh.positions, &mesh.triangles);
    let hits = bvh.closest_points(points);
    let lists: Vec<Vec<(u32, f32)>> = hits
        .iter()
        .map(|hit| {
            let mut list: Vec<(u32, f32)> = Vec::new();
            let Some(hit) = hit else { return list };
            let tri = mesh.triangles[hit.triangle as usize];
            for (corner, b) in tri.iter().zip(hit.barycentric) {
                let (js, ws) = weights.influences(*corner as usize);
                for (&j, &w) in js.iter().zip(ws) {
                    match list.iter_mut().find(|(k, _)| *k == j) {
                        Some((_, acc)) => *acc += b * w,
                        None => list.push((j, b * w)),
                    }
                }
            }
            list
        })
        .collect();
    let mut out = SkinWeights::from_lists(&lists);
    out.normalize();
    out
}

/// Carves `run`'s template (rigging it first when it has no rig) with the capture's
/// training frames, replaces it and rigs the carved one. The template must be the one
/// `vinecs template` made (its record names the options and frame), and not yet refined
/// (the refinement moves the vertices this re-meshes). A run already carved
/// (`template/carve.json` exists) is left as it is; the input stays as
/// `template/single_frame.ply`.
pub fn carve_template(
    capture: &Path,
    run: &RunDir,
    request: &CarveRequest,
    reporter: &dyn Reporter,
) -> Result<Option<CarveReport>> {
    if !(request.inset_px.is_finite() && (0.0..=10.0).contains(&request.inset_px)) {
        bail!(
            "the carving's inset is {} pixels: it must be in [0, 10]",
            request.inset_px
        );
    }
    if !(request.bone_weight.is_finite() && request.bone_weight > 0.0 && request.bone_weight <= 1.0)
    {
        bail!(
            "the carving's bone weight is {}: it must be in (0, 1]",
            request.bone_weight
        );
    }
    if request.frame_stride == 0 {
        bail!("the carving's frame stride must be at least 1");
    }
    let record_path = run.template_dir().join("carve.json");
    if record_path.is_file() {
        reporter.say(&format!(
            "   {} exists: the template is already carved",
            record_path.display()
        ));
        return Ok(None);
    }
    if run.template_dir().join("refine.json").is_file() {
        bail!(
            "{} is refined: carve before refining (the carving re-meshes the hull, the refinement moves its vertices)",
            run.template_mesh().display()
        );
    }
    let record = TemplateRecord::read(run)
        .context("the carving re-makes the hull with the options `vinecs template` recorded")?;
    let backup = single_frame_path(run);
    if backup.is_file() {
        // An interrupted carving: put its input back, with its own rig.
        let mesh = read_mesh(&backup)?;
        write_ply(&run.template_mesh(), &mesh, PlyFormat::BinaryLittleEndian)?;
        rig_stage(capture, run, None, reporter)?;
    } else {
        crate::ensure_rig(capture, run, reporter)?;
    }
    let t = Instant::now();
    let manifest = Manifest::read(capture)?;
    let cameras = vinecs_capture::calibration::read_cameras(&manifest.cameras)?;
    let before = read_mesh(&run.template_mesh())
        .with_context(|| format!("{}: the template to carve", run.template_mesh().display()))?;
    let rig = RigOutput::read(run.root())?;
    if rig.weights.vertex_count() != before.vertex_count() {
        bail!(
            "the rig in {} has {} vertices but {} has {}: re-run vinecs rig",
            run.rig_dir().display(),
            rig.weights.vertex_count(),
            run.template_mesh().display(),
            before.vertex_count()
        );
    }
    let views = load_views(&manifest, record.frame, &|d, n| {
        reporter.progress("load views", d, n)
    })?;
    reporter.finish("load views");
    let (mut field, report) = carved_hull(&views, &record.options)
        .with_context(|| format!("the hull of {} frame {}", capture.display(), record.frame))?;
    let mut carving = PosedCarving::new(&field, request.tolerated, request.inset_px);
    let points = carving.points(&field);
    let point_weights = nearest_surface_weights(&before, &rig.weights, &points);

    let (skeleton, motion) =
        vinecs_skeleton::read_skeleton_and_motion(&manifest.skeleton, &manifest.motion)?;
    let canonical = rig
        .meta
        .canonical_pose_or_frame(&skeleton, &motion, manifest.canonical_frame)
        .with_context(|| format!("{} has no canonical frame", manifest.motion.display()))?;
    let per_point = if request.each_bone { 1 + MAX_BONES } else { 1 };
    let frames: Vec<usize> = manifest
        .train
        .frames()
        .step_by(request.frame_stride)
        .collect();
    let mut candidates = vec![[0.0f32; 3]; points.len() * per_point];
    for (done, &frame) in frames.iter().enumerate() {
        let pose = motion
            .get(frame)
            .with_context(|| format!("{} has no frame {frame}", manifest.motion.display()))?;
        let transforms = skeleton
            .skinning_transforms(pose, &canonical)
            .with_context(|| format!("{} frame {frame}", manifest.motion.display()))?;
        candidates
            .par_chunks_mut(per_point)
            .enumerate()
            .for_each(|(i, out)| {
                motion_candidates(
                    points[i],
                    &point_weights,
                    i,
                    &transforms,
                    request.bone_weight,
                    out,
                )
            });
        let masks = load_masks(&manifest, &cameras, frame)?;
        carving.add_frame(&masks, &candidates, per_point);
        reporter.progress("carve with every frame", done + 1, frames.len());
    }
    reporter.finish("carve with every frame");
    let inside_points = points.len();
    let carved_points = carving.apply(&mut field);
    let carved = surface_from(&field, &views, &record.options, report)
        .with_context(|| format!("meshing the carved hull of {}", run.root().display()))?;
    let mesh = carved.mesh;
    if !MeshTopology::of(&mesh).is_closed_manifold() {
        bail!("the carved template is not a closed manifold");
    }
    let truth = manifest.truth_template_path();
    let metrics = if truth.is_file() {
        let truth = read_mesh(&truth)?;
        let c = |m| vinecs_eval::chamfer(m, &truth, 100_000, 7);
        Some((c(&before)?, c(&mesh)?))
    } else {
        None
    };
    let out = CarveReport {
        request: request.clone(),
        frames: frames.len(),
        observations: carving.observations(),
        inside_points,
        carved_points,
        volume_litres: [signed_volume(&before) * 1e3, signed_volume(&mesh) * 1e3],
        vertices: mesh.vertex_count(),
        chamfer_cm: metrics.as_ref().map(|(b, a)| [b.chamfer_cm, a.chamfer_cm]),
        m2s_s2m_cm: metrics
            .as_ref()
            .map(|(b, a)| [[b.m2s_cm, b.s2m_cm], [a.m2s_cm, a.s2m_cm]]),
        seconds: t.elapsed().as_secs_f64(),
    };
    // The input first, so an interruption leaves it to restore.
    write_ply(&backup, &before, PlyFormat::BinaryLittleEndian)?;
    write_ply(&run.template_mesh(), &mesh, PlyFormat::BinaryLittleEndian)?;
    reporter.say(&format!(
        "   carved {} of {} inside points over {} frames; volume {:.2} → {:.2} l{}",
        out.carved_points,
        out.inside_points,
        out.frames,
        out.volume_litres[0],
        out.volume_litres[1],
        match out.chamfer_cm {
            Some([b, a]) => format!("; Chamfer to the true template {b:.3} → {a:.3} cm"),
            None => String::new(),
        }
    ));
    rig_stage(capture, run, None, reporter)?;
    let json = serde_json::to_string_pretty(&out)?;
    vinecs_geometry::io::write_bytes_atomic(&record_path, json.as_bytes())?;
    Ok(Some(out))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Above a triangle's centroid the weights are the corners' thirds; beyond a corner,
    /// that corner's own.
    #[test]
    fn nearest_surface_weights_interpolate_the_closest_triangle() {
        let mesh = Mesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        );
        let weights =
            SkinWeights::from_lists(&[vec![(0, 1.0)], vec![(1, 1.0)], vec![(1, 0.5), (2, 0.5)]]);
        let out = nearest_surface_weights(
            &mesh,
            &weights,
            &[[1.0 / 3.0, 1.0 / 3.0, 0.2], [-0.5, -0.5, -0.1]],
        );
        let dense = out.to_dense(3).unwrap();
        let want = [1.0 / 3.0, 0.5, 1.0 / 6.0, 1.0, 0.0, 0.0];
        for (got, want) in dense.iter().zip(want) {
            assert!((got - want).abs() < 1e-5, "{dense:?}");
        }
    }
}
