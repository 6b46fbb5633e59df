//! Point-to-surface metrics (DESIGN.md §4.13): M2S, S2M, Chamfer = M2S + S2M, in
//! centimetres, from a fixed number of area-uniform samples per mesh.
//!
//! M2S samples the posed **result** and measures each sample's distance to the
//! **ground-truth** surface (closest point on any triangle, not the nearest vertex);
//! S2M samples the ground truth and measures to the result. Sampling is seeded, so
//! the same meshes, sample count and seed give the same numbers.

use crate::EvalError;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vinecs_geometry::{Mesh, TriangleBvh, sample_surface};

/// Metres to centimetres.
pub const M_TO_CM: f64 = 100.0;

/// Default number of samples per mesh and direction.
pub const DEFAULT_SAMPLES: usize = 100_000;

/// Added to the seed for the ground-truth samples, so result and truth never
/// share a random stream (a mesh against itself would otherwise sample the very
/// same points on both sides).
pub const TRUTH_SEED_OFFSET: u64 = 0x5DEE_CE66_D1CE_5EED;

/// How surfaces are sampled.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct EvalSettings {
    /// Points sampled area-uniformly on each mesh (each direction).
    pub samples: usize,
    /// Seed of the sampling; the truth side uses a seed derived from it.
    pub seed: u64,
}

impl Default for EvalSettings {
    /// 100K samples, seed 0.
    fn default() -> Self {
        EvalSettings {
            samples: DEFAULT_SAMPLES,
            seed: 0,
        }
    }
}

/// The metrics of one result against one ground truth, in centimetres.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct SurfaceMetrics {
    /// Mean distance of points on the result to the truth surface.
    pub m2s_cm: f64,
    /// Mean distance of points on the truth to the result surface.
    pub s2m_cm: f64,
    /// `m2s_cm + s2m_cm`.
    pub chamfer_cm: f64,
    /// Largest sampled distance either way (a sampled, symmetric Hausdorff distance).
    pub hausdorff_cm: f64,
}

impl SurfaceMetrics {
    /// The field-wise mean of `items`; `None` when empty.
    pub fn mean(items: &[SurfaceMetrics]) -> Option<SurfaceMetrics> {
        if items.is_empty() {
            return None;
        }
        let n = items.len() as f64;
        let avg = |f: fn(&SurfaceMetrics) -> f64| items.iter().map(f).sum::<f64>() / n;
        let m2s_cm = avg(|m| m.m2s_cm);
        let s2m_cm = avg(|m| m.s2m_cm);
        Some(SurfaceMetrics {
            m2s_cm,
            s2m_cm,
            chamfer_cm: m2s_cm + s2m_cm,
            hausdorff_cm: avg(|m| m.hausdorff_cm),
        })
    }
}

/// A mesh ready to be measured against: the mesh and its BVH, built once.
pub struct Surface<'a> {
    mesh: &'a Mesh,
    bvh: TriangleBvh,
}

impl<'a> Surface<'a> {
    /// Builds the BVH of `mesh`.
    pub fn new(mesh: &'a Mesh) -> Self {
        Surface {
            mesh,
            bvh: TriangleBvh::new(&mesh.positions, &mesh.triangles),
        }
    }

    /// The mesh.
    pub fn mesh(&self) -> &Mesh {
        self.mesh
    }

    /// Its BVH.
    pub fn bvh(&self) -> &TriangleBvh {
        &self.bvh
    }

    /// `n` area-uniform points on the surface (seeded; empty without area).
    pub fn sample(&self, n: usize, seed: u64) -> Vec<[f32; 3]> {
        sample_surface(self.mesh, n, seed)
            .into_iter()
            .map(|s| s.point)
            .collect()
    }
}

/// A 63-bit Morton code of `p` in the box `lo + [0, 1] / inv`.
fn morton(p: [f32; 3], lo: [f32; 3], inv: [f32; 3]) -> u64 {
    let mut code = 0u64;
    let q = [0, 1, 2].map(|k| (((p[k] - lo[k]) * inv[k]).clamp(0.0, 1.0) * 2_097_151.0) as u64);
    for bit in 0..21 {
        for (k, &qk) in q.iter().enumerate() {
            code |= ((qk >> bit) & 1) << (3 * bit + k);
        }
    }
    code
}

/// `points` reordered along a Morton curve, so consecutive closest-point queries walk
/// the same BVH nodes (about 1.7× faster queries than random order on 100K samples).
fn spatially_sorted(points: &[[f32; 3]]) -> Vec<[f32; 3]> {
    let mut lo = [f32::INFINITY; 3];
    let mut hi = [f32::NEG_INFINITY; 3];
    for p in points {
        for k in 0..3 {
            lo[k] = lo[k].min(p[k]);
            hi[k] = hi[k].max(p[k]);
        }
    }
    let inv = [0, 1, 2].map(|k| {
        let e = hi[k] - lo[k];
        if e > 0.0 && e.is_finite() {
            1.0 / e
        } else {
            0.0
        }
    });
    let mut keyed: Vec<(u64, [f32; 3])> = points
        .par_iter()
        .with_min_len(4096)
        .map(|&p| (morton(p, lo, inv), p))
        .collect();
    keyed.par_sort_unstable_by(|a, b| {
        a.0.cmp(&b.0)
            .then(a.1.map(f32::to_bits).cmp(&b.1.map(f32::to_bits)))
    });
    keyed.into_iter().map(|(_, p)| p).collect()
}

/// Mean and maximum distance (metres) of `points` to `to`. Queries run in
/// parallel in Morton order; the sum is taken sequentially in f64 in that order, so
/// the result does not depend on the thread count.
pub(crate) fn one_sided(points: &[[f32; 3]], to: &TriangleBvh) -> (f64, f64) {
    let sorted = spatially_sorted(points);
    let d = to.distances(&sorted);
    let (sum, max) = d.iter().fold((0.0f64, 0.0f64), |(s, m), &d| {
        (s + d as f64, m.max(d as f64))
    });
    (sum / points.len().max(1) as f64, max)
}

/// M2S, S2M and Chamfer of prepared surfaces. Errors when either has no area
/// (nothing to sample) or no usable triangle (nothing to measure against).
pub fn chamfer_surfaces(
    result: &Surface,
    truth: &Surface,
    settings: &EvalSettings,
) -> Result<SurfaceMetrics, EvalError> {
    let n = settings.samples.max(1);
    let (on_result, on_truth) = rayon::join(
        || result.sample(n, settings.seed),
        || truth.sample(n, settings.seed.wrapping_add(TRUTH_SEED_OFFSET)),
    );
    for (points, bvh, what) in [
        (&on_result, &result.bvh, "the posed result"),
        (&on_truth, &truth.bvh, "the ground truth"),
    ] {
        if points.is_empty() || bvh.is_empty() {
            return Err(EvalError::EmptySurface { what: what.into() });
        }
    }
    let ((m2s, m2s_max), (s2m, s2m_max)) = rayon::join(
        || one_sided(&on_result, &truth.bvh),
        || one_sided(&on_truth, &result.bvh),
    );
    Ok(SurfaceMetrics {
        m2s_cm: m2s * M_TO_CM,
        s2m_cm: s2m * M_TO_CM,
        chamfer_cm: (m2s + s2m) * M_TO_CM,
        hausdorff_cm: m2s_max.max(s2m_max) * M_TO_CM,
    })
}

/// M2S (result → truth), S2M (truth → result) and their sum, in centimetres, from
/// `samples` seeded area-uniform points on each mesh.
pub fn chamfer(
    result: &Mesh,
    truth: &Mesh,
    samples: usize,
    seed: u64,
) -> Result<SurfaceMetrics, EvalError> {
    let (r, t) = rayon::join(|| Surface::new(result), || Surface::new(truth));
    chamfer_surfaces(&r, &t, &EvalSettings { samples, seed })
}

/// Per-vertex error for error maps: the distance (cm) of each vertex of `result`
/// to the truth surface (infinite when the truth has no usable triangle).
pub fn vertex_errors_cm(result: &Mesh, truth: &TriangleBvh) -> Vec<f32> {
    truth
        .distances(&result.positions)
        .into_iter()
        .map(|d| d * M_TO_CM as f32)
        .collect()
}

/// The metrics of a sequence: one entry per frame, and their mean.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SequenceMetrics {
    /// Per frame, in the order given.
    pub frames: Vec<SurfaceMetrics>,
    /// Field-wise mean over frames (the paper's tables report this).
    pub mean: SurfaceMetrics,
}

/// Evaluates `posed[i]` against `truth[i]` for every frame, frames in parallel (and
/// queries in parallel inside each frame). Every frame uses the same settings.
pub fn evaluate_sequence(
    posed: &[Mesh],
    truth: &[Mesh],
    settings: &EvalSettings,
) -> Result<SequenceMetrics, EvalError> {
    if posed.len() != truth.len() {
        return Err(EvalError::Input(format!(
            "{} posed meshes but {} ground-truth meshes",
            posed.len(),
            truth.len()
        )));
    }
    if posed.is_empty() {
        return Err(EvalError::Input("no frames to evaluate".into()));
    }
    let frames = posed
        .par_iter()
        .zip(truth.par_iter())
        .enumerate()
        .map(|(i, (p, t))| {
            let (r, g) = rayon::join(|| Surface::new(p), || Surface::new(t));
            chamfer_surfaces(&r, &g, settings).map_err(|e| match e {
                EvalError::EmptySurface { what } => EvalError::EmptySurface {
                    what: format!("{what} of sequence frame {i}"),
                },
                other => other,
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mean = SurfaceMetrics::mean(&frames).expect("non-empty");
    Ok(SequenceMetrics { frames, mean })
}
