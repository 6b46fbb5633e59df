//! Multi-resolution posing, one of the paper's claims: the skinning field is a function of
//! canonical position, so a field trained on the 2,500-vertex template poses a finer mesh
//! of the same surface without retraining. Static weights need a transfer to the new
//! vertices (here: each midpoint takes the mean of its edge's two weight sets).

use crate::{LearnedPoser, Reporter};
use anyhow::{Context, Result};
use serde::Serialize;
use std::path::Path;
use std::time::Instant;
use vinecs_capture::{Capture, Manifest};
use vinecs_eval::{IouViews, LbsPoser, Poser, RunEvalOptions, evaluate_run};
use vinecs_geometry::topology::EdgeGraph;
use vinecs_geometry::{Mesh, subdivide_midpoint};
use vinecs_skeleton::SkinWeights;

/// One mesh resolution, posed over the capture's test frames by one method.
#[derive(Clone, Debug, Serialize)]
pub struct MultiresRow {
    /// Midpoint subdivisions of the run's template (0: the template itself).
    pub level: u32,
    /// Vertices and triangles of the posed mesh.
    pub vertices: usize,
    pub triangles: usize,
    /// `learned` (the run's field queried at every vertex) or `initial-weights` (the rig's
    /// bone-heat weights, averaged onto the midpoints).
    pub method: String,
    /// Test-frame means against the ground truth, cm.
    pub chamfer_cm: f64,
    pub m2s_cm: f64,
    pub s2m_cm: f64,
    /// Seconds to pose and evaluate every test frame.
    pub seconds: f64,
}

/// Weights of [`subdivide_midpoint`]'s mesh: the originals, then for each edge (in
/// [`EdgeGraph`] order) the mean of its two vertices' weights.
pub fn subdivide_weights(weights: &SkinWeights, triangles: &[[u32; 3]]) -> SkinWeights {
    let lists = |v: usize| -> Vec<(u32, f32)> {
        let (j, w) = weights.influences(v);
        j.iter().copied().zip(w.iter().copied()).collect()
    };
    let mut out: Vec<Vec<(u32, f32)>> = (0..weights.vertex_count()).map(lists).collect();
    for &[a, b] in &EdgeGraph::new(triangles).edges {
        let mut merged: Vec<(u32, f32)> = Vec::new();
        for (j, w) in lists(a as usize).into_iter().chain(lists(b as usize)) {
            match merged.iter_mut().find(|(k, _)| *k == j) {
                Some(e) => e.1 += 0.5 * w,
                None => merged.push((j, 0.5 * w)),
            }
        }
        out.push(merged);
    }
    SkinWeights::from_lists(&out)
}

/// Poses the run's template subdivided `levels` times with the learned field and with
/// the transferred initial weights, and evaluates each on the capture's test frames.
pub fn multires(
    run: &Path,
    capture: &Path,
    levels: &[u32],
    samples: usize,
    reporter: &dyn Reporter,
) -> Result<Vec<MultiresRow>> {
    let manifest = Manifest::read(capture)?;
    let opened = Capture::open(capture)?;
    let rig = vinecs_rig::RigOutput::read(run)?;
    let template = rig.meta.read_template(run)?;
    let mut options = RunEvalOptions {
        iou_views: IouViews::None,
        ..RunEvalOptions::default()
    };
    options.settings.samples = samples;
    let frames = manifest.test.map_or(0, |t| t.len());
    let mut rows = Vec::new();
    let (mut mesh, mut weights) = (template, rig.weights.clone());
    for level in 0..=levels.iter().copied().max().unwrap_or(0) {
        if level > 0 {
            weights = subdivide_weights(&weights, &mesh.triangles);
            mesh = subdivide_midpoint(&mesh);
        }
        if !levels.contains(&level) {
            continue;
        }
        let posers: [(&str, Box<dyn Poser>); 2] = [
            (
                "learned",
                Box::new(LearnedPoser::new(
                    run,
                    mesh.clone(),
                    opened.skeleton.clone(),
                    opened.motion.clone(),
                )?),
            ),
            (
                "initial-weights",
                Box::new(LbsPoser::new(
                    Mesh::new(mesh.positions.clone(), mesh.triangles.clone()),
                    weights.clone(),
                    opened.skeleton.clone(),
                    opened.motion.clone(),
                    rig.meta.canonical_pose.clone(),
                    "initial-weights",
                )?),
            ),
        ];
        for (method, poser) in posers {
            let task = format!("level {level} {method}");
            let t = Instant::now();
            let report = evaluate_run(run, &manifest, poser.as_ref(), None, &options, &|d, _| {
                reporter.progress(&task, d, frames)
            })
            .with_context(|| format!("evaluating {task}"))?;
            reporter.finish(&task);
            rows.push(MultiresRow {
                level,
                vertices: mesh.vertex_count(),
                triangles: mesh.triangle_count(),
                method: method.into(),
                chamfer_cm: report.mean.chamfer_cm,
                m2s_cm: report.mean.m2s_cm,
                s2m_cm: report.mean.s2m_cm,
                seconds: t.elapsed().as_secs_f64(),
            });
        }
    }
    Ok(rows)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn midpoint_weights_are_the_mean_of_their_edge_and_sum_to_one() {
        let triangles = [[0u32, 1, 2]];
        let w =
            SkinWeights::from_lists(&[vec![(0, 1.0)], vec![(0, 0.5), (1, 0.5)], vec![(2, 1.0)]]);
        let f = subdivide_weights(&w, &triangles);
        assert_eq!(f.vertex_count(), 6);
        // Edge (0, 1): joint 0 at (1 + 0.5) / 2, joint 1 at 0.25.
        let (j, v) = f.influences(3);
        let get = |joint: u32| j.iter().position(|&k| k == joint).map_or(0.0, |i| v[i]);
        assert!((get(0) - 0.75).abs() < 1e-6 && (get(1) - 0.25).abs() < 1e-6);
        for k in 0..6 {
            let s: f32 = f.influences(k).1.iter().sum();
            assert!((s - 1.0).abs() < 1e-6, "vertex {k}: {s}");
        }
    }
}
