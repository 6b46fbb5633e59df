//! Decimation to a vertex count with meshoptimizer's quadric edge collapse,
//! keeping colours, UVs (seams included) and normals, and checking that a
//! closed manifold stays one.

use crate::topology::MeshTopology;
use crate::{Mesh, TexCoords};
use std::collections::HashMap;

/// Why a mesh could not be decimated as asked.
#[derive(Debug, thiserror::Error)]
pub enum DecimateError {
    /// The input mesh is inconsistent (see `Mesh::validate`).
    #[error("cannot decimate an invalid mesh: {0}")]
    InvalidMesh(String),
    /// The collapses stopped too far from the requested vertex count.
    #[error("decimation to {target} vertices reached only {reached}")]
    TargetUnreachable {
        /// The requested vertex count.
        target: usize,
        /// The count of the attempt nearest to it.
        reached: usize,
    },
    /// Every attempt near the target broke the closed manifold.
    #[error("decimating the closed manifold to {target} vertices gives {problems}")]
    BrokeManifold {
        /// The requested vertex count.
        target: usize,
        /// What the last attempt in tolerance broke, as `describe_problems` says.
        problems: String,
    },
}

/// Accepted relative deviation from the requested vertex count.
const TOLERANCE: f64 = 0.02;
const ATTEMPTS: usize = 48;
/// Relative triangle-target offsets tried around a target that pinched.
const OFFSETS: [f64; 11] = [
    0.0, 0.003, -0.003, 0.006, -0.006, 0.009, -0.009, 0.012, -0.012, 0.015, -0.015,
];

/// Decimates `mesh` to `target_vertices` (within ±2%). The result keeps a
/// subset of the original vertices (meshoptimizer collapses onto existing
/// vertices) with their colours and UVs; normals, if present, are recomputed.
/// A closed manifold input gives a closed manifold output, or an error. A mesh
/// already at or below the target is returned unchanged.
pub fn decimate(mesh: &Mesh, target_vertices: usize) -> Result<Mesh, DecimateError> {
    mesh.validate().map_err(DecimateError::InvalidMesh)?;
    if mesh.vertex_count() <= target_vertices || mesh.triangles.is_empty() {
        return Ok(mesh.clone());
    }
    let must_stay_closed = MeshTopology::of(mesh).is_closed_manifold();
    let wedges = Wedges::of(mesh);
    let lo = (target_vertices as f64 * (1.0 - TOLERANCE)).ceil() as usize;
    let hi = (target_vertices as f64 * (1.0 + TOLERANCE)).floor() as usize;

    // Vertices scale with triangles on a surface (V ≈ F / 2 when closed), so the
    // index target is corrected proportionally from what each attempt reaches.
    let ratio = target_vertices as f64 / mesh.vertex_count() as f64;
    let mut target_triangles = (mesh.triangles.len() as f64 * ratio).max(1.0);
    let mut closest: Option<usize> = None;
    let mut manifold_problem: Option<String> = None;
    let mut tried = Vec::new();
    // Once a count in tolerance broke the manifold, later attempts walk around
    // that triangle target (and switch collapse ordering), since a slightly
    // different end of the collapse sequence usually avoids the pinch.
    let mut pinched_at: Option<f64> = None;
    let mut retries = 0usize;
    for _ in 0..ATTEMPTS {
        let options = if retries >= OFFSETS.len() {
            meshopt::SimplifyOptions::RegularizeLight
        } else {
            meshopt::SimplifyOptions::None
        };
        let index_target = 3 * (target_triangles.round() as usize).max(1);
        if !tried.contains(&(index_target, options)) {
            tried.push((index_target, options));
            let indices = meshopt::simplify_decoder(
                &wedges.indices,
                &wedges.positions,
                index_target,
                f32::MAX,
                options,
                None,
            );
            let blocked = indices.len() > index_target;
            let indices = wedges.without_fins(indices);
            let result = wedges.rebuild(mesh, &indices);
            let reached = result.vertex_count();
            if closest
                .is_none_or(|c| reached.abs_diff(target_vertices) < c.abs_diff(target_vertices))
            {
                closest = Some(reached);
            }
            if (lo..=hi).contains(&reached) {
                if !must_stay_closed {
                    return Ok(result);
                }
                let topology = MeshTopology::of(&result);
                if topology.is_closed_manifold() {
                    return Ok(result);
                }
                manifold_problem = Some(topology.describe_problems());
                pinched_at.get_or_insert(target_triangles);
            } else if pinched_at.is_none() {
                if reached > hi && blocked {
                    // meshoptimizer stopped early (collapses blocked); asking
                    // for fewer triangles will not help.
                    break;
                }
                target_triangles *= target_vertices as f64 / reached.max(1) as f64;
                continue;
            }
        }
        let Some(base) = pinched_at else {
            // A repeated target teaches nothing (meshoptimizer is deterministic).
            target_triangles *= 1.003;
            continue;
        };
        retries += 1;
        if retries >= 2 * OFFSETS.len() {
            break;
        }
        target_triangles = base * (1.0 + OFFSETS[retries % OFFSETS.len()]);
    }
    match manifold_problem {
        Some(problems) => Err(DecimateError::BrokeManifold {
            target: target_vertices,
            problems,
        }),
        None => Err(DecimateError::TargetUnreachable {
            target: target_vertices,
            reached: closest.unwrap_or(mesh.vertex_count()),
        }),
    }
}

/// The mesh split where UVs differ (one wedge per vertex and UV pair), so that
/// meshoptimizer sees the seams as attribute discontinuities and keeps them.
struct Wedges {
    positions: Vec<[f32; 3]>,
    indices: Vec<u32>,
    vertex: Vec<u32>,
    uv: Vec<u32>,
}

impl Wedges {
    fn of(mesh: &Mesh) -> Self {
        let mut wedges = Wedges {
            positions: Vec::new(),
            indices: Vec::with_capacity(3 * mesh.triangles.len()),
            vertex: Vec::new(),
            uv: Vec::new(),
        };
        match &mesh.uvs {
            None => {
                wedges.positions = mesh.positions.clone();
                wedges.vertex = (0..mesh.vertex_count() as u32).collect();
                wedges.indices = mesh.triangles.iter().flatten().copied().collect();
            }
            Some(uv) => {
                let mut ids: HashMap<(u32, u32), u32> = HashMap::new();
                for (tri, uv_tri) in mesh.triangles.iter().zip(&uv.triangles) {
                    for k in 0..3 {
                        let key = (tri[k], uv_tri[k]);
                        let id = *ids.entry(key).or_insert_with(|| {
                            wedges.positions.push(mesh.positions[tri[k] as usize]);
                            wedges.vertex.push(tri[k]);
                            wedges.uv.push(uv_tri[k]);
                            wedges.vertex.len() as u32 - 1
                        });
                        wedges.indices.push(id);
                    }
                }
            }
        }
        wedges
    }

    /// Removes pairs of triangles on the same three vertices. At high reduction
    /// meshoptimizer sometimes folds a flap onto itself, leaving such a pair (a
    /// zero-volume fin whose edges carry three or four triangles); without it
    /// the surface around is usually a manifold again.
    fn without_fins(&self, indices: Vec<u32>) -> Vec<u32> {
        let key = |c: &[u32]| {
            let mut k = [0, 1, 2].map(|i| self.vertex[c[i] as usize]);
            k.sort_unstable();
            k
        };
        let mut order: Vec<usize> = (0..indices.len() / 3).collect();
        order.sort_unstable_by_key(|&t| key(&indices[3 * t..3 * t + 3]));
        let mut drop = vec![false; order.len()];
        let mut start = 0;
        while start < order.len() {
            let k = key(&indices[3 * order[start]..3 * order[start] + 3]);
            let mut end = start + 1;
            while end < order.len() && key(&indices[3 * order[end]..3 * order[end] + 3]) == k {
                end += 1;
            }
            // An even group cancels out; an odd one keeps a single triangle.
            let group = &order[start..end];
            let dropped = if group.len().is_multiple_of(2) {
                group
            } else {
                &group[1..]
            };
            for &t in dropped {
                drop[t] = true;
            }
            start = end;
        }
        if !drop.contains(&true) {
            return indices;
        }
        indices
            .chunks_exact(3)
            .zip(&drop)
            .filter(|(_, d)| !**d)
            .flat_map(|(c, _)| c.iter().copied())
            .collect()
    }

    /// The decimated mesh from meshoptimizer's wedge indices: kept vertices and
    /// UVs compacted in their original order, attributes carried over.
    fn rebuild(&self, mesh: &Mesh, indices: &[u32]) -> Mesh {
        let mut vertex_map = vec![u32::MAX; mesh.vertex_count()];
        for &w in indices {
            vertex_map[self.vertex[w as usize] as usize] = 0;
        }
        let mut kept = Vec::new();
        for (v, slot) in vertex_map.iter_mut().enumerate() {
            if *slot == 0 {
                *slot = kept.len() as u32;
                kept.push(v);
            }
        }
        let triangles: Vec<[u32; 3]> = indices
            .chunks_exact(3)
            .map(|c| [0, 1, 2].map(|k| vertex_map[self.vertex[c[k] as usize] as usize]))
            .collect();
        let mut out = Mesh::new(kept.iter().map(|&v| mesh.positions[v]).collect(), triangles);
        out.colors = mesh
            .colors
            .as_ref()
            .map(|c| kept.iter().map(|&v| c[v]).collect());
        if let Some(uv) = &mesh.uvs {
            let mut uv_map = vec![u32::MAX; uv.coords.len()];
            for &w in indices {
                uv_map[self.uv[w as usize] as usize] = 0;
            }
            let mut coords = Vec::new();
            for (i, slot) in uv_map.iter_mut().enumerate() {
                if *slot == 0 {
                    *slot = coords.len() as u32;
                    coords.push(uv.coords[i]);
                }
            }
            let triangles = indices
                .chunks_exact(3)
                .map(|c| [0, 1, 2].map(|k| uv_map[self.uv[c[k] as usize] as usize]))
                .collect();
            out.uvs = Some(TexCoords { coords, triangles });
        }
        out.texture = mesh.texture.clone();
        if mesh.normals.is_some() {
            out.recompute_normals();
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::icosphere;

    #[test]
    fn subdivided_sphere_decimates_to_the_target_and_stays_closed() {
        let mut sphere = icosphere(5); // 10242 vertices
        sphere.colors = Some(
            sphere
                .positions
                .iter()
                .map(|p| p.map(|c| 0.5 + 0.5 * c))
                .collect(),
        );
        sphere.recompute_normals();
        let start = std::time::Instant::now();
        let out = decimate(&sphere, 2500).unwrap();
        eprintln!(
            "sphere 10242 -> {} vertices in {:?}",
            out.vertex_count(),
            start.elapsed()
        );
        assert!(
            out.vertex_count().abs_diff(2500) <= 50,
            "{}",
            out.vertex_count()
        );
        let topology = out.topology();
        assert!(
            topology.is_closed_manifold(),
            "{}",
            topology.describe_problems()
        );
        assert_eq!(topology.components, 1);
        out.validate().unwrap();
        // Colours still belong to their positions.
        for (p, c) in out.positions.iter().zip(out.colors.as_ref().unwrap()) {
            assert_eq!(*c, p.map(|x| 0.5 + 0.5 * x));
        }
        assert!(out.normals.is_some());
        // Already small enough: unchanged.
        assert_eq!(decimate(&out, 5000).unwrap(), out);
    }
}
