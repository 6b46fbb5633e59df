//! The vertex sets of the skinning and part regularizers (paper §3.4) and the
//! normalized geodesic distances to each joint's part.
//!
//! - `A_j`: vertices whose largest initial weight is for joint `j` (ties go to
//!   the lower joint index).
//! - `R`: vertices whose largest initial weight exceeds `u` (0.95 by default).
//! - `G`: vertices whose parsing label is skin ([`crate::labels::material`]).
//! - Geodesics: for each joint with a non-empty `A_j`, the edge-graph Dijkstra
//!   distance (Euclidean edge lengths) from `A_j` to every vertex, divided by
//!   `d_geomax`, the mesh's geodesic diameter, so values lie in [0, 1]. The
//!   diameter (all pairs would cost N Dijkstras) is estimated by farthest-point
//!   sweeps from the six bounding-box extreme vertices plus one sweep from the
//!   farthest vertex they found (a lower bound, tight when the farthest pair
//!   includes an extreme vertex: head top, feet, finger tips), raised to the
//!   largest distance of any A_j field, so no value exceeds 1. Joints with an empty `A_j` and vertices no
//!   path reaches get 1 (as far as anything can be).

use crate::RigError;
use crate::labels::{Material, material};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vinecs_geometry::Mesh;
use vinecs_geometry::geodesic::edge_distances;
use vinecs_skeleton::SkinWeights;

/// For each vertex, the joint with its largest weight (`None` without influences).
pub fn dominant_joints(weights: &SkinWeights) -> Vec<Option<u32>> {
    (0..weights.vertex_count())
        .map(|v| {
            let (js, ws) = weights.influences(v);
            let mut best: Option<(u32, f32)> = None;
            for (&j, &w) in js.iter().zip(ws) {
                match best {
                    Some((bj, bw)) if w < bw || (w == bw && j > bj) => {}
                    _ => best = Some((j, w)),
                }
            }
            best.map(|b| b.0)
        })
        .collect()
}

/// The regularizer vertex sets of one template.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct VertexSets {
    /// The threshold `u` of the rigid set.
    pub rigid_threshold: f32,
    /// Per vertex, its dominant joint (`None` for a vertex without weights).
    pub dominant: Vec<Option<u32>>,
    /// `A_j` for every skeleton joint `j` (index = joint), sorted vertex indices.
    pub parts: Vec<Vec<u32>>,
    /// `R`: vertices whose largest initial weight exceeds `rigid_threshold`.
    pub rigid: Vec<u32>,
    /// `G`: vertices labelled skin (empty without labels).
    pub skin: Vec<u32>,
}

impl VertexSets {
    /// Builds `A_j`, `R` (threshold `rigid_threshold`) and, from per-vertex LIP
    /// labels when given, `G`.
    pub fn new(
        weights: &SkinWeights,
        n_joints: usize,
        rigid_threshold: f32,
        labels: Option<&[u8]>,
    ) -> Result<Self, RigError> {
        let n = weights.vertex_count();
        if !(0.0..=1.0).contains(&rigid_threshold) {
            return Err(RigError::Input(format!(
                "the rigid threshold must lie in [0, 1], got {rigid_threshold}"
            )));
        }
        if let Some(l) = labels
            && l.len() != n
        {
            return Err(RigError::Input(format!(
                "{} labels for {n} vertices",
                l.len()
            )));
        }
        if let Some(j) = weights.max_joint()
            && j as usize >= n_joints
        {
            return Err(RigError::Input(format!(
                "the weights use joint {j} but there are {n_joints} joints"
            )));
        }
        let dominant = dominant_joints(weights);
        let mut parts = vec![Vec::new(); n_joints];
        for (v, d) in dominant.iter().enumerate() {
            if let Some(j) = d {
                parts[*j as usize].push(v as u32);
            }
        }
        let rigid = (0..n)
            .filter(|&v| weights.influences(v).1.iter().any(|&w| w > rigid_threshold))
            .map(|v| v as u32)
            .collect();
        let skin = labels
            .map(|l| {
                (0..n)
                    .filter(|&v| material(l[v]) == Some(Material::Skin))
                    .map(|v| v as u32)
                    .collect()
            })
            .unwrap_or_default();
        Ok(VertexSets {
            rigid_threshold,
            dominant,
            parts,
            rigid,
            skin,
        })
    }

    /// `R ∩ G`: the vertices the part regularizer ties to their initial weights.
    pub fn rigid_skin(&self) -> Vec<u32> {
        let mut out = Vec::new();
        let (mut a, mut b) = (0, 0);
        while a < self.rigid.len() && b < self.skin.len() {
            match self.rigid[a].cmp(&self.skin[b]) {
                std::cmp::Ordering::Less => a += 1,
                std::cmp::Ordering::Greater => b += 1,
                std::cmp::Ordering::Equal => {
                    out.push(self.rigid[a]);
                    a += 1;
                    b += 1;
                }
            }
        }
        out
    }
}

/// Normalized geodesic distances of every vertex to every joint's part `A_j`.
#[derive(Clone, Debug, PartialEq)]
pub struct Geodesics {
    /// Vertex count `N`.
    pub vertex_count: usize,
    /// Joint count `J`.
    pub joint_count: usize,
    /// The normalizer `d_geomax`, metres.
    pub max_distance: f32,
    /// `N × J`, vertex-major: vertex `v`, joint `j` at `v * J + j`; in [0, 1].
    pub distances: Vec<f32>,
}

impl Geodesics {
    /// The normalized distance of vertex `v` to `A_j`.
    pub fn get(&self, v: usize, j: usize) -> f32 {
        self.distances[v * self.joint_count + j]
    }
}

/// The farthest finite entry of a distance field: (index, distance).
fn farthest(d: &[f32]) -> (usize, f32) {
    d.iter()
        .enumerate()
        .filter(|(_, x)| x.is_finite())
        .fold(
            (0, 0.0),
            |acc, (i, &x)| if x > acc.1 { (i, x) } else { acc },
        )
}

/// Computes [`Geodesics`] from the parts `A_j` (see the module docs).
pub fn geodesic_distances(mesh: &Mesh, parts: &[Vec<u32>]) -> Result<Geodesics, RigError> {
    let n = mesh.vertex_count();
    let nj = parts.len();
    if n == 0 {
        return Err(RigError::InvalidMesh("the mesh has no vertices".into()));
    }
    if let Some(bad) = parts.iter().flatten().find(|&&v| v as usize >= n) {
        return Err(RigError::Input(format!(
            "part vertex {bad} is out of range ({n} vertices)"
        )));
    }
    let (p, t) = (&mesh.positions, &mesh.triangles);
    let fields: Vec<Option<Vec<f32>>> = parts
        .par_iter()
        .map(|a| (!a.is_empty()).then(|| edge_distances(p, t, a)))
        .collect();
    // Diameter: farthest-point sweeps from the six bounding-box extreme
    // vertices, then one more from the farthest vertex any of them found.
    let mut starts: Vec<u32> = (0..3)
        .flat_map(|k| {
            let key = |v: &usize| p[*v][k];
            let lo = (0..n).min_by(|a, b| key(a).total_cmp(&key(b)));
            let hi = (0..n).max_by(|a, b| key(a).total_cmp(&key(b)));
            [lo, hi]
        })
        .flatten()
        .map(|v| v as u32)
        .collect();
    starts.dedup();
    let sweeps: Vec<(usize, f32)> = starts
        .par_iter()
        .map(|&s| farthest(&edge_distances(p, t, &[s])))
        .collect();
    let (far, mut diameter) = sweeps
        .iter()
        .copied()
        .fold((0, 0.0f32), |acc, x| if x.1 > acc.1 { x } else { acc });
    diameter = diameter.max(farthest(&edge_distances(p, t, &[far as u32])).1);
    for f in fields.iter().flatten() {
        diameter = diameter.max(farthest(f).1);
    }
    let scale = if diameter > 0.0 { 1.0 / diameter } else { 0.0 };
    let mut distances = vec![1.0f32; n * nj];
    for (j, f) in fields.iter().enumerate() {
        if let Some(f) = f {
            for v in 0..n {
                let d = f[v];
                distances[v * nj + j] = if d.is_finite() {
                    (d * scale).min(1.0)
                } else {
                    1.0
                };
            }
        }
    }
    Ok(Geodesics {
        vertex_count: n,
        joint_count: nj,
        max_distance: diameter,
        distances,
    })
}
