//! Uniform and cotangent Laplacians as sparse `f64` matrices, and per-vertex areas.
//!
//! Sign convention: **L = D - W**, symmetric positive semi-definite. Off-diagonal
//! `L_ij = -w_ij` for each edge, diagonal `L_ii = sum_j w_ij`, so every row sums
//! to zero and `(L x)_i = sum_j w_ij (x_i - x_j)`. Uniform weights are `w_ij = 1`;
//! cotangent weights are `w_ij = (cot α_ij + cot β_ij) / 2` with α, β the angles
//! opposite edge ij (a boundary edge has only one term). This is the unnormalised
//! (integrated) operator; divide rows by a vertex area for the pointwise one.

use faer::sparse::{SparseColMat, Triplet};
use glam::DVec3;

/// The uniform (graph) Laplacian: degree on the diagonal, -1 per edge.
/// Triangles with out-of-range indices are ignored.
pub fn uniform_laplacian(vertex_count: usize, triangles: &[[u32; 3]]) -> SparseColMat<usize, f64> {
    let rings = crate::topology::vertex_neighbors(vertex_count, triangles);
    let mut entries = Vec::new();
    for (i, ring) in rings.iter().enumerate() {
        entries.push(Triplet::new(i, i, ring.len() as f64));
        entries.extend(ring.iter().map(|&j| Triplet::new(i, j as usize, -1.0)));
    }
    assemble(vertex_count, &entries)
}

/// The cotangent Laplacian. A degenerate (zero-area) triangle adds nothing, so
/// the matrix never holds NaN or infinity; obtuse angles give negative weights,
/// as the cotangent formula does.
pub fn cotangent_laplacian(
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
) -> SparseColMat<usize, f64> {
    let n = positions.len();
    let mut entries = Vec::with_capacity(triangles.len() * 12);
    for t in triangles {
        let Some(cots) = corner_cotangents(positions, t) else {
            continue;
        };
        for k in 0..3 {
            // The corner k is opposite the edge (k+1, k+2).
            let (i, j) = (t[(k + 1) % 3] as usize, t[(k + 2) % 3] as usize);
            let w = 0.5 * cots[k];
            entries.extend([
                Triplet::new(i, j, -w),
                Triplet::new(j, i, -w),
                Triplet::new(i, i, w),
                Triplet::new(j, j, w),
            ]);
        }
    }
    assemble(n, &entries)
}

/// For each vertex, the summed area of its incident triangles (Pinocchio's
/// normalisation uses its reciprocal).
pub fn incident_areas(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<f64> {
    let mut areas = vec![0.0; positions.len()];
    for t in triangles {
        if let Some([a, b, c]) = corners(positions, t) {
            let area = 0.5 * (b - a).cross(c - a).length();
            for &i in t {
                areas[i as usize] += area;
            }
        }
    }
    areas
}

/// Barycentric lumped mass: a third of each incident triangle's area.
pub fn barycentric_areas(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<f64> {
    incident_areas(positions, triangles)
        .into_iter()
        .map(|a| a / 3.0)
        .collect()
}

/// Mixed Voronoi area (Meyer et al. 2003): the Voronoi region inside
/// non-obtuse triangles, and area/2 (obtuse corner) or area/4 (other corners)
/// in obtuse ones, so the areas always tile the surface.
pub fn voronoi_areas(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<f64> {
    let mut areas = vec![0.0; positions.len()];
    for t in triangles {
        let Some(p) = corners(positions, t) else {
            continue;
        };
        let area = 0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length();
        if area <= 0.0 {
            continue;
        }
        let obtuse = (0..3).find(|&k| (p[(k + 1) % 3] - p[k]).dot(p[(k + 2) % 3] - p[k]) < 0.0);
        match (obtuse, corner_cotangents(positions, t)) {
            (None, Some(cot)) => {
                for k in 0..3 {
                    let (a, b) = ((k + 1) % 3, (k + 2) % 3);
                    // Vertex k's share: the two edges at k, each weighted by the
                    // cotangent of the angle opposite it.
                    let share = ((p[a] - p[k]).length_squared() * cot[b]
                        + (p[b] - p[k]).length_squared() * cot[a])
                        / 8.0;
                    areas[t[k] as usize] += share;
                }
            }
            (obtuse, _) => {
                for k in 0..3 {
                    let share = if Some(k) == obtuse { 0.5 } else { 0.25 };
                    areas[t[k] as usize] += share * area;
                }
            }
        }
    }
    areas
}

fn corners(positions: &[[f32; 3]], t: &[u32; 3]) -> Option<[DVec3; 3]> {
    let get = |i: u32| {
        positions
            .get(i as usize)
            .map(|p| DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64))
    };
    Some([get(t[0])?, get(t[1])?, get(t[2])?])
}

/// Cotangent of each corner's angle; `None` for degenerate or invalid triangles.
fn corner_cotangents(positions: &[[f32; 3]], t: &[u32; 3]) -> Option<[f64; 3]> {
    let p = corners(positions, t)?;
    let doubled_area = (p[1] - p[0]).cross(p[2] - p[0]).length();
    let scale = (p[1] - p[0])
        .length_squared()
        .max((p[2] - p[0]).length_squared());
    // Relative threshold: a sliver's cotangent would be huge and meaningless.
    if doubled_area.is_nan() || doubled_area <= 1e-12 * scale {
        return None;
    }
    Some(std::array::from_fn(|k| {
        let u = p[(k + 1) % 3] - p[k];
        let v = p[(k + 2) % 3] - p[k];
        u.dot(v) / doubled_area
    }))
}

fn assemble(n: usize, entries: &[Triplet<usize, usize, f64>]) -> SparseColMat<usize, f64> {
    // Duplicate entries are summed by faer; indices are in range by construction.
    SparseColMat::try_new_from_triplets(n, n, entries).expect("Laplacian triplets are in range")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::shapes::{grid, icosphere};

    #[allow(clippy::needless_range_loop)]
    fn dense(m: &SparseColMat<usize, f64>) -> Vec<Vec<f64>> {
        let n = m.nrows();
        let mut d = vec![vec![0.0; n]; n];
        for j in 0..n {
            let rows = m.row_idx_of_col_raw(j);
            let vals = m.val_of_col(j);
            for (&i, &v) in rows.iter().zip(vals) {
                d[i][j] += v;
            }
        }
        d
    }

    #[test]
    fn cotangent_grid_gives_the_five_point_stencil() {
        let n = 5;
        let mesh = grid(n);
        let l = dense(&cotangent_laplacian(&mesh.positions, &mesh.triangles));
        let c = (2 * n + 2) as usize; // vertex (2, 2)
        let at = |i: i32, j: i32| l[c][((2 + j) * n as i32 + 2 + i) as usize];
        assert!((at(0, 0) - 4.0).abs() < 1e-12);
        for (i, j) in [(1, 0), (-1, 0), (0, 1), (0, -1)] {
            assert!(
                (at(i, j) + 1.0).abs() < 1e-12,
                "axis neighbour {i},{j}: {}",
                at(i, j)
            );
        }
        for (i, j) in [(1, 1), (-1, -1), (1, -1), (-1, 1)] {
            assert!(at(i, j).abs() < 1e-12, "diagonal {i},{j}: {}", at(i, j));
        }
        // Positive semi-definite convention: symmetric, rows sum to zero.
        for i in 0..l.len() {
            assert!(l[i].iter().sum::<f64>().abs() < 1e-12);
            for (j, row) in l.iter().enumerate() {
                assert_eq!(l[i][j], row[i]);
            }
        }
    }

    #[test]
    fn cotangent_laplacian_annihilates_linear_functions_on_a_flat_mesh() {
        let mut mesh = grid(7);
        // Jitter interior vertices so the triangles are irregular but still flat.
        let mut rng = crate::sampling::SplitMix64::new(3);
        for j in 1..6 {
            for i in 1..6 {
                let p = &mut mesh.positions[j * 7 + i];
                p[0] += 0.3 * (rng.next_f32() - 0.5);
                p[1] += 0.3 * (rng.next_f32() - 0.5);
            }
        }
        let l = dense(&cotangent_laplacian(&mesh.positions, &mesh.triangles));
        let f: Vec<f64> = mesh
            .positions
            .iter()
            .map(|p| 2.0 * p[0] as f64 - 3.0 * p[1] as f64 + 1.0)
            .collect();
        for j in 1..6 {
            for i in 1..6 {
                let v = j * 7 + i;
                let lf: f64 = (0..f.len()).map(|k| l[v][k] * f[k]).sum();
                assert!(lf.abs() < 1e-5, "vertex {v}: {lf}");
            }
        }
    }

    #[test]
    fn uniform_laplacian_rows_sum_to_zero() {
        let mesh = icosphere(1);
        let l = dense(&uniform_laplacian(mesh.vertex_count(), &mesh.triangles));
        for (i, row) in l.iter().enumerate() {
            assert_eq!(row.iter().sum::<f64>(), 0.0);
            assert!(row[i] == 5.0 || row[i] == 6.0);
        }
    }

    #[test]
    fn degenerate_triangles_add_nothing_and_areas_tile_the_surface() {
        let mut mesh = icosphere(2);
        mesh.positions.push(mesh.positions[0]);
        let last = mesh.positions.len() as u32 - 1;
        mesh.triangles.push([0, last, 1]);
        mesh.triangles.push([0, 0, 1]);
        let l = cotangent_laplacian(&mesh.positions, &mesh.triangles);
        assert!(l.val().iter().all(|v| v.is_finite()));
        let total = mesh.surface_area();
        for areas in [
            barycentric_areas(&mesh.positions, &mesh.triangles),
            voronoi_areas(&mesh.positions, &mesh.triangles),
        ] {
            let sum: f64 = areas.iter().sum();
            assert!((sum - total).abs() < 1e-4 * total, "{sum} vs {total}");
        }
        let incident = incident_areas(&mesh.positions, &mesh.triangles);
        assert!((incident.iter().sum::<f64>() - 3.0 * total).abs() < 1e-3 * total);
    }
}
