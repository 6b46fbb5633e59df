//! Local pose conditioning: which pose features a canonical point may respond to. A point
//! sees the features of the joints within a few kinematic-tree steps of the bone it lies
//! on, so a field fed this mask cannot learn that a hand's weights depend on a knee
//! (the spurious pose correlations of a globally conditioned field, SCANimate's remedy).

use crate::error::PoseError;
use crate::features::PoseEncoding;
use crate::features::feature_joints;
use crate::model::Skeleton;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::VecDeque;

/// Bone segments shorter than this are joints of one articulated chain, not bones, metres.
const MIN_BONE: f64 = 1e-6;

/// The per-point mask of the pose features, `m_f(x̄) ∈ [0, 1]`: with `d_s` the distance
/// from `x̄` to bone segment `s` in the canonical pose and `a_s = exp(−((d_s − min d) / falloff)²)`
/// its soft nearest-bone assignment, `m_f = max a_s` over the segments whose joint is within
/// `hops` articulated steps of feature `f`'s joint (1 for the up vector). Continuous in `x̄`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseLocality {
    /// Kinematic-tree steps (between articulated joints) within which a bone sees a joint.
    pub hops: usize,
    /// Width of the soft nearest-bone assignment, metres.
    pub falloff: f64,
    /// Bone segments in the canonical pose (start, end; template space, metres).
    pub segments: Vec<[[f64; 3]; 2]>,
    /// Per pose feature, the segments that see it (`None`: every point does).
    pub visible: Vec<Option<Vec<u32>>>,
}

impl PoseLocality {
    /// The locality of `skeleton`'s pose features under `encoding`, bones taken in
    /// `canonical_pose` (the template's pose). Fails on a pose that does not fit.
    pub fn new(
        skeleton: &Skeleton,
        canonical_pose: &[f64],
        encoding: PoseEncoding,
        hops: usize,
        falloff: f64,
    ) -> Result<Self, PoseError> {
        let g = skeleton.global_transforms(canonical_pose)?;
        let at = |j: usize| g[j].translation;
        let n = skeleton.joints.len();
        // Bones: joint → each child it is apart from; a leaf is a point bone of its own.
        let mut segments = Vec::new();
        let mut owner = Vec::new();
        for j in 0..n {
            let children = skeleton.children(j);
            for &c in &children {
                if at(c).distance(at(j)) > MIN_BONE {
                    segments.push([at(j).to_array(), at(c).to_array()]);
                    owner.push(j);
                }
            }
            if children.is_empty() {
                segments.push([at(j).to_array(), at(j).to_array()]);
                owner.push(j);
            }
        }
        let steps = tree_steps(skeleton);
        let visible = feature_joints(skeleton, encoding)
            .into_iter()
            .map(|joint| {
                joint.map(|f| {
                    (0..segments.len() as u32)
                        .filter(|&s| steps[owner[s as usize] * n + f] <= hops)
                        .collect()
                })
            })
            .collect();
        Ok(PoseLocality {
            hops,
            falloff,
            segments,
            visible,
        })
    }

    /// Number of pose features.
    pub fn dim(&self) -> usize {
        self.visible.len()
    }

    /// The mask of every point, row-major `[points · dim]`.
    pub fn mask(&self, points: &[[f32; 3]]) -> Vec<f32> {
        let p = self.dim();
        let mut out = vec![0f32; points.len() * p];
        let mut near = vec![0f64; self.segments.len()];
        for (x, row) in points.iter().zip(out.chunks_exact_mut(p)) {
            let x = DVec3::new(x[0] as f64, x[1] as f64, x[2] as f64);
            for (d, s) in near.iter_mut().zip(&self.segments) {
                *d = segment_distance(x, DVec3::from(s[0]), DVec3::from(s[1]));
            }
            let closest = near.iter().copied().fold(f64::INFINITY, f64::min);
            let width = self.falloff.max(1e-9);
            for d in near.iter_mut() {
                *d = (-((*d - closest) / width).powi(2)).exp();
            }
            for (m, vis) in row.iter_mut().zip(&self.visible) {
                *m = match vis {
                    None => 1.0,
                    Some(list) => list.iter().map(|&s| near[s as usize]).fold(0.0, f64::max) as f32,
                };
            }
        }
        out
    }
}

fn segment_distance(x: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let len2 = ab.length_squared();
    let t = if len2 > 0.0 {
        ((x - a).dot(ab) / len2).clamp(0.0, 1.0)
    } else {
        0.0
    };
    x.distance(a + t * ab)
}

/// Steps between every pair of joints in the tree, `[n · n]`, counting only edges with a
/// rest offset (the zero-offset joints of one multi-axis joint are one joint).
fn tree_steps(skeleton: &Skeleton) -> Vec<usize> {
    let n = skeleton.joints.len();
    let mut edges: Vec<Vec<(usize, usize)>> = vec![Vec::new(); n];
    for (j, joint) in skeleton.joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            let cost = usize::from(joint.offset.length() > MIN_BONE);
            edges[j].push((p, cost));
            edges[p].push((j, cost));
        }
    }
    let mut out = vec![usize::MAX; n * n];
    for start in 0..n {
        let dist = &mut out[start * n..(start + 1) * n];
        let mut queue = VecDeque::from([start]);
        dist[start] = 0;
        // 0-1 breadth-first search: zero-cost edges go to the front.
        while let Some(u) = queue.pop_front() {
            for &(v, c) in &edges[u] {
                if dist[u] + c < dist[v] {
                    dist[v] = dist[u] + c;
                    if c == 0 {
                        queue.push_front(v);
                    } else {
                        queue.push_back(v);
                    }
                }
            }
        }
    }
    out
}
