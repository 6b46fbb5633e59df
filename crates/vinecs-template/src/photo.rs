//! Photo-consistent normal search: each vertex of the meshed template looks inward along
//! its normal for the depth where the views that see it agree best on its colour (a
//! robust spread: the most deviant view dropped), and moves there when that depth is
//! clearly more consistent than the surface; the moves are then smoothed over the mesh.
//! It recovers concavities on textured surfaces that silhouettes cannot show (a visual
//! hull only moves inward), and leaves untextured ones where they are.

use crate::TemplateOptions;
use crate::View;
use crate::carve::{colour_samples, colour_spread, visibility};
use glam::Vec3;
use rayon::prelude::*;
use vinecs_geometry::Mesh;
use vinecs_geometry::topology::vertex_neighbors;

/// Fewest views that must see a depth for its spread to count.
const MIN_VIEWS: usize = 3;
/// A surface whose views already agree this well (sRGB std) has nothing to gain.
const CONSISTENT: f32 = 0.02;
/// Smoothing passes over the accepted moves (one-ring averages).
const SMOOTHING: usize = 3;

/// Spread of the samples after dropping the one farthest from their mean (a highlight,
/// an occluder the depth test missed), when enough views see the point.
fn robust_spread(mut samples: Vec<([f32; 3], f32)>) -> Option<f32> {
    if samples.len() < MIN_VIEWS {
        return None;
    }
    if samples.len() > MIN_VIEWS {
        let n = samples.len() as f32;
        let mean: [f32; 3] =
            std::array::from_fn(|k| samples.iter().map(|(c, _)| c[k]).sum::<f32>() / n);
        let dist = |c: &[f32; 3]| (0..3).map(|k| (c[k] - mean[k]).powi(2)).sum::<f32>();
        let worst = (0..samples.len())
            .max_by(|&a, &b| dist(&samples[a].0).total_cmp(&dist(&samples[b].0)))
            .expect("non-empty");
        samples.swap_remove(worst);
    }
    colour_spread(&samples)
}

/// What the search did.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct NormalSearchReport {
    /// Vertices whose best depth was accepted (before smoothing).
    pub accepted: usize,
    /// Mean and largest inward move after smoothing, metres.
    pub mean_move: f32,
    /// See `mean_move`.
    pub max_move: f32,
}

/// Moves `mesh`'s vertices inward along their normals to their most photo-consistent
/// depth within `options.normal_search_range` (see the module notes).
pub fn normal_search(
    mesh: &mut Mesh,
    views: &[View],
    options: &TemplateOptions,
) -> NormalSearchReport {
    let range = options.normal_search_range.max(0.0);
    let steps = options.normal_search_steps.max(2);
    if range == 0.0 || views.iter().filter(|v| v.image.is_some()).count() < MIN_VIEWS {
        return NormalSearchReport::default();
    }
    let vis = visibility(views, &mesh.positions, &mesh.triangles);
    let normals = vinecs_geometry::normals::vertex_normals(mesh);
    let best: Vec<Option<f32>> = mesh
        .positions
        .par_iter()
        .zip(&normals)
        .map(|(p, n)| {
            let (p, n) = (Vec3::from_array(*p), Vec3::from_array(*n));
            let spread_at = |t: f32| {
                // A point |t| behind the surface passes the depth test by |t|.
                let tolerance = -t + 0.003;
                robust_spread(colour_samples(views, &vis, p + n * t, n, tolerance))
            };
            let surface = spread_at(0.0)?;
            if surface <= CONSISTENT {
                return None;
            }
            let (mut best_t, mut best_s) = (0.0f32, surface);
            for i in 1..steps {
                let t = -range * i as f32 / (steps - 1) as f32;
                if let Some(s) = spread_at(t)
                    && s < best_s
                {
                    (best_t, best_s) = (t, s);
                }
            }
            (best_s < options.normal_search_gain * surface).then_some(best_t)
        })
        .collect();
    let accepted = best.iter().filter(|b| b.is_some()).count();
    let mut moves: Vec<f32> = best.iter().map(|b| b.unwrap_or(0.0)).collect();
    let rings = vertex_neighbors(mesh.positions.len(), &mesh.triangles);
    for _ in 0..SMOOTHING {
        moves = (0..moves.len())
            .map(|v| {
                let ring = &rings[v];
                let sum: f32 = ring.iter().map(|&u| moves[u as usize]).sum();
                (moves[v] + sum) / (1 + ring.len()) as f32
            })
            .collect();
    }
    for ((p, n), t) in mesh.positions.iter_mut().zip(&normals).zip(&moves) {
        (0..3).for_each(|k| p[k] += n[k] * t);
    }
    mesh.recompute_normals();
    NormalSearchReport {
        accepted,
        mean_move: moves.iter().map(|t| -t).sum::<f32>() / moves.len().max(1) as f32,
        max_move: moves.iter().map(|t| -t).fold(0.0, f32::max),
    }
}
