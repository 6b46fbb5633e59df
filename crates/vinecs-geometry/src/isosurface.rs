//! Isosurfaces of scalar grids by marching tetrahedra, plus the clean-up steps an
//! extracted surface usually needs: keeping the largest connected component and
//! Taubin (λ|μ) smoothing.
//!
//! Convention: a grid value below the iso level is *inside* (signed distances,
//! negative inside). The extracted triangles are counter-clockwise seen from
//! outside, so the mesh's signed volume is positive.

use crate::Mesh;
use crate::topology::{triangle_components, vertex_neighbors};
use rayon::prelude::*;

/// Samples of a scalar field on a regular grid of points.
///
/// Point `(i, j, k)` sits at `origin + spacing * (i, j, k)` and its value is
/// `values[i + dims[0] * (j + dims[1] * k)]`.
#[derive(Clone, Debug, PartialEq)]
pub struct ScalarGrid {
    /// Position of grid point `(0, 0, 0)`, metres.
    pub origin: [f32; 3],
    /// Distance between neighbouring grid points, metres.
    pub spacing: f32,
    /// Number of grid points along x, y and z.
    pub dims: [usize; 3],
    /// One value per grid point, x fastest.
    pub values: Vec<f32>,
}

impl ScalarGrid {
    /// Samples `f` at every grid point (in parallel over z slices).
    pub fn from_fn(
        origin: [f32; 3],
        spacing: f32,
        dims: [usize; 3],
        f: impl Fn([f32; 3]) -> f32 + Sync,
    ) -> Self {
        let [nx, ny, nz] = dims;
        let mut values = vec![0.0f32; nx * ny * nz];
        if nx * ny > 0 {
            values
                .par_chunks_mut(nx * ny)
                .enumerate()
                .for_each(|(k, slice)| {
                    for j in 0..ny {
                        for i in 0..nx {
                            slice[i + nx * j] = f([
                                origin[0] + spacing * i as f32,
                                origin[1] + spacing * j as f32,
                                origin[2] + spacing * k as f32,
                            ]);
                        }
                    }
                });
        }
        ScalarGrid {
            origin,
            spacing,
            dims,
            values,
        }
    }

    /// Index of grid point `(i, j, k)` in `values`.
    pub fn index(&self, i: usize, j: usize, k: usize) -> usize {
        i + self.dims[0] * (j + self.dims[1] * k)
    }

    /// Position of grid point `(i, j, k)`.
    pub fn point(&self, i: usize, j: usize, k: usize) -> [f32; 3] {
        [
            self.origin[0] + self.spacing * i as f32,
            self.origin[1] + self.spacing * j as f32,
            self.origin[2] + self.spacing * k as f32,
        ]
    }
}

/// The six tetrahedra of the Kuhn (Freudenthal) decomposition of a cube around
/// its main diagonal 0–7. Corner `c` has offset `(c & 1, (c >> 1) & 1, (c >> 2) & 1)`.
/// Used identically in every cube, it splits each shared cube face along the
/// same diagonal on both sides, so the tetrahedra form a conforming mesh.
const KUHN_TETS: [[usize; 4]; 6] = [
    [0, 1, 3, 7],
    [0, 1, 5, 7],
    [0, 2, 3, 7],
    [0, 2, 6, 7],
    [0, 4, 5, 7],
    [0, 4, 6, 7],
];

/// Relative distance from a grid point inside which an edge crossing is pushed
/// away, so no two output vertices coincide at a grid point.
const CROSSING_MARGIN: f32 = 1e-3;

/// Extracts the `iso` level set of `grid` by marching tetrahedra.
///
/// Values below `iso` are inside. Values exactly equal to `iso` are treated as
/// slightly outside (so no vertex sits on a grid point), and every crossing is
/// kept at least 0.1 % of an edge from its grid points. There is one vertex per
/// crossed edge of the tetrahedral decomposition, shared by all triangles using it.
///
/// The result is a closed 2-manifold (one or more components), consistently
/// oriented outward (counter-clockwise seen from outside), whenever every
/// boundary value of the grid is outside (`> iso`); otherwise the surface is
/// open where it meets the grid boundary. Empty for grids with fewer than two
/// points along some axis or without a crossing.
pub fn marching_tetrahedra(grid: &ScalarGrid, iso: f32) -> Mesh {
    let [nx, ny, nz] = grid.dims;
    if nx < 2 || ny < 2 || nz < 2 || grid.values.len() != nx * ny * nz {
        return Mesh::default();
    }
    if (nx * ny * nz) as u64 > u32::MAX as u64 {
        return Mesh::default();
    }
    let inside = |v: f32| v < iso;
    let corner_offset = |c: usize| (c & 1, (c >> 1) & 1, (c >> 2) & 1);

    // Per z layer of cubes, the triangles as keys of crossed edges (a < b point indices).
    let layers: Vec<Vec<[u64; 3]>> = (0..nz - 1)
        .into_par_iter()
        .map(|k| {
            let mut out = Vec::new();
            for j in 0..ny - 1 {
                for i in 0..nx - 1 {
                    let mut idx = [0usize; 8];
                    let mut ins = [false; 8];
                    let mut count = 0;
                    for c in 0..8 {
                        let (dx, dy, dz) = corner_offset(c);
                        idx[c] = grid.index(i + dx, j + dy, k + dz);
                        ins[c] = inside(grid.values[idx[c]]);
                        count += ins[c] as usize;
                    }
                    if count == 0 || count == 8 {
                        continue;
                    }
                    for tet in &KUHN_TETS {
                        emit_tet(tet, &idx, &ins, &corner_offset, &mut out);
                    }
                }
            }
            out
        })
        .collect();

    let mut keys: Vec<u64> = layers
        .iter()
        .flat_map(|l| l.iter().flat_map(|t| t.iter().copied()))
        .collect();
    keys.par_sort_unstable();
    keys.dedup();

    let positions: Vec<[f32; 3]> = keys
        .par_iter()
        .map(|&key| {
            let a = (key >> 32) as usize;
            let b = (key & 0xffff_ffff) as usize;
            let pa = point_of(grid, a);
            let pb = point_of(grid, b);
            let va = grid.values[a];
            let vb = grid.values[b];
            let t = if vb != va {
                (iso - va) / (vb - va)
            } else {
                0.5
            };
            let t = t.clamp(CROSSING_MARGIN, 1.0 - CROSSING_MARGIN);
            [
                pa[0] + t * (pb[0] - pa[0]),
                pa[1] + t * (pb[1] - pa[1]),
                pa[2] + t * (pb[2] - pa[2]),
            ]
        })
        .collect();
    let triangles: Vec<[u32; 3]> = layers
        .par_iter()
        .flat_map_iter(|l| {
            l.iter()
                .map(|t| t.map(|key| keys.binary_search(&key).expect("edge key is listed") as u32))
        })
        .collect();
    Mesh::new(positions, triangles)
}

fn point_of(grid: &ScalarGrid, index: usize) -> [f32; 3] {
    let nx = grid.dims[0];
    let ny = grid.dims[1];
    grid.point(index % nx, (index / nx) % ny, index / (nx * ny))
}

/// Key of the grid edge between point indices `a` and `b` (order-free): the
/// smaller index in the high 32 bits.
fn edge_key(a: usize, b: usize) -> u64 {
    let (lo, hi) = if a < b { (a, b) } else { (b, a) };
    ((lo as u64) << 32) | hi as u64
}

/// Integer corner position times two (so edge midpoints stay integral).
fn doubled(c: usize, corner_offset: &impl Fn(usize) -> (usize, usize, usize)) -> [i64; 3] {
    let (x, y, z) = corner_offset(c);
    [2 * x as i64, 2 * y as i64, 2 * z as i64]
}

fn sub(a: [i64; 3], b: [i64; 3]) -> [i64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

fn det(a: [i64; 3], b: [i64; 3], c: [i64; 3]) -> i64 {
    a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
        + a[2] * (b[0] * c[1] - b[1] * c[0])
}

/// Emits the triangles of one tetrahedron (corners given as cube corner numbers).
/// Orientation is decided exactly on the integer cube corners: the section of a
/// linear field never flips while its crossings slide along their edges.
fn emit_tet(
    tet: &[usize; 4],
    idx: &[usize; 8],
    ins: &[bool; 8],
    corner_offset: &impl Fn(usize) -> (usize, usize, usize),
    out: &mut Vec<[u64; 3]>,
) {
    let n_inside = tet.iter().filter(|&&c| ins[c]).count();
    if n_inside == 0 || n_inside == 4 {
        return;
    }
    let key = |a: usize, b: usize| edge_key(idx[a], idx[b]);
    let pos = |c: usize| doubled(c, corner_offset);
    if n_inside == 1 || n_inside == 3 {
        // The lone corner `a` (inside for 1, outside for 3) against b, c, d.
        let lone_is_inside = n_inside == 1;
        let a = *tet.iter().find(|&&c| ins[c] == lone_is_inside).unwrap();
        let others: Vec<usize> = tet.iter().copied().filter(|&c| c != a).collect();
        let (b, c, d) = (others[0], others[1], others[2]);
        let pa = pos(a);
        // det > 0: triangle (ab, ac, ad) faces away from a.
        let away = det(sub(pos(b), pa), sub(pos(c), pa), sub(pos(d), pa)) > 0;
        // Outward = away from inside corners: away from a when a is inside.
        let keep = away == lone_is_inside;
        let (kb, kc, kd) = (key(a, b), key(a, c), key(a, d));
        out.push(if keep { [kb, kc, kd] } else { [kb, kd, kc] });
    } else {
        let inn: Vec<usize> = tet.iter().copied().filter(|&c| ins[c]).collect();
        let outs: Vec<usize> = tet.iter().copied().filter(|&c| !ins[c]).collect();
        let (a, b, c, d) = (inn[0], inn[1], outs[0], outs[1]);
        // Quad cycle ac, ad, bd, bc; orientation from its midpoint version.
        let mid = |u: usize, v: usize| {
            let (pu, pv) = (pos(u), pos(v));
            [pu[0] + pv[0], pu[1] + pv[1], pu[2] + pv[2]]
        };
        let (m0, m1, m2) = (mid(a, c), mid(a, d), mid(b, d));
        let n = cross(sub(m1, m0), sub(m2, m0));
        let (pa, pb, pc, pd) = (pos(a), pos(b), pos(c), pos(d));
        let dir = [
            pc[0] + pd[0] - pa[0] - pb[0],
            pc[1] + pd[1] - pa[1] - pb[1],
            pc[2] + pd[2] - pa[2] - pb[2],
        ];
        let outward = n[0] * dir[0] + n[1] * dir[1] + n[2] * dir[2] > 0;
        let q = [key(a, c), key(a, d), key(b, d), key(b, c)];
        let q = if outward { q } else { [q[0], q[3], q[2], q[1]] };
        out.push([q[0], q[1], q[2]]);
        out.push([q[0], q[2], q[3]]);
    }
}

fn cross(a: [i64; 3], b: [i64; 3]) -> [i64; 3] {
    [
        a[1] * b[2] - a[2] * b[1],
        a[2] * b[0] - a[0] * b[2],
        a[0] * b[1] - a[1] * b[0],
    ]
}

/// The connected component with the most triangles (vertices unused by it are
/// dropped and indices remapped; colours, normals follow their vertices, UVs are
/// dropped). Triangles sharing only a vertex count as connected. An empty mesh
/// gives an empty mesh.
pub fn largest_component(mesh: &Mesh) -> Mesh {
    let (count, labels) = triangle_components(mesh.positions.len(), &mesh.triangles);
    if count == 0 {
        return Mesh::default();
    }
    let mut sizes = vec![0usize; count];
    for &l in &labels {
        if (l as usize) < count {
            sizes[l as usize] += 1;
        }
    }
    let best = (0..count)
        .max_by_key(|&c| (sizes[c], usize::MAX - c))
        .unwrap() as u32;
    let kept: Vec<[u32; 3]> = mesh
        .triangles
        .iter()
        .zip(&labels)
        .filter(|(_, l)| **l == best)
        .map(|(t, _)| *t)
        .collect();
    let mut remap = vec![u32::MAX; mesh.positions.len()];
    let mut order = Vec::new();
    for t in &kept {
        for &v in t {
            if remap[v as usize] == u32::MAX {
                remap[v as usize] = 0;
            }
        }
    }
    for (v, r) in remap.iter_mut().enumerate() {
        if *r == 0 {
            *r = order.len() as u32;
            order.push(v);
        }
    }
    let pick = |a: &Vec<[f32; 3]>| order.iter().map(|&v| a[v]).collect::<Vec<_>>();
    Mesh {
        positions: pick(&mesh.positions),
        triangles: kept.iter().map(|t| t.map(|v| remap[v as usize])).collect(),
        colors: mesh.colors.as_ref().map(pick),
        normals: mesh.normals.as_ref().map(pick),
        uvs: None,
        texture: mesh.texture.clone(),
    }
}

/// Taubin λ|μ smoothing with the uniform (umbrella) Laplacian: each iteration
/// moves every vertex by `lambda` times the offset to the mean of its one-ring,
/// then by `mu` (negative, |mu| slightly above `lambda`, e.g. 0.5 / -0.53) times
/// the new offset, which smooths without the shrinkage of plain Laplacian
/// smoothing. Connectivity is unchanged; normals, if present, are recomputed.
pub fn taubin_smooth(mesh: &mut Mesh, iterations: usize, lambda: f32, mu: f32) {
    let neighbors = vertex_neighbors(mesh.positions.len(), &mesh.triangles);
    let step = |positions: &mut Vec<[f32; 3]>, factor: f32| {
        let next: Vec<[f32; 3]> = positions
            .par_iter()
            .enumerate()
            .map(|(v, p)| {
                let ring = &neighbors[v];
                if ring.is_empty() {
                    return *p;
                }
                let mut mean = [0.0f32; 3];
                for &u in ring {
                    let q = positions[u as usize];
                    for k in 0..3 {
                        mean[k] += q[k];
                    }
                }
                let inv = 1.0 / ring.len() as f32;
                let mut r = *p;
                for k in 0..3 {
                    r[k] += factor * (mean[k] * inv - p[k]);
                }
                r
            })
            .collect();
        *positions = next;
    };
    for _ in 0..iterations {
        step(&mut mesh.positions, lambda);
        step(&mut mesh.positions, mu);
    }
    if mesh.normals.is_some() {
        mesh.recompute_normals();
    }
}

/// Signed volume enclosed by the triangles (positive for a closed, outward
/// oriented surface), cubic metres.
pub fn signed_volume(mesh: &Mesh) -> f64 {
    mesh.triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|v| {
                let p = mesh.positions[v as usize];
                [p[0] as f64, p[1] as f64, p[2] as f64]
            });
            (a[0] * (b[1] * c[2] - b[2] * c[1]) - a[1] * (b[0] * c[2] - b[2] * c[0])
                + a[2] * (b[0] * c[1] - b[1] * c[0]))
                / 6.0
        })
        .sum()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MeshTopology;

    fn sphere_grid(r: f32, h: f32) -> ScalarGrid {
        let n = ((2.0 * r + 6.0 * h) / h).ceil() as usize;
        let o = -(n as f32 - 1.0) * h / 2.0 + 0.123 * h;
        ScalarGrid::from_fn([o; 3], h, [n; 3], |p| {
            (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r
        })
    }

    #[test]
    fn sphere_is_closed_accurate_and_outward() {
        let (r, h) = (0.3f32, 0.02f32);
        let mesh = marching_tetrahedra(&sphere_grid(r, h), 0.0);
        let topo = MeshTopology::of(&mesh);
        assert!(topo.is_closed_manifold(), "{}", topo.describe_problems());
        assert_eq!(topo.components, 1);
        assert_eq!(topo.unreferenced_vertices, 0);
        for p in &mesh.positions {
            let d = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r;
            assert!(d.abs() < 0.5 * h, "vertex {p:?} is {d} from the sphere");
        }
        let v = signed_volume(&mesh);
        let exact = 4.0 / 3.0 * std::f64::consts::PI * (r as f64).powi(3);
        assert!(v > 0.0, "inward oriented: volume {v}");
        assert!((v - exact).abs() / exact < 0.02, "volume {v} vs {exact}");
        let chi = mesh.positions.len() as i64 - (3 * mesh.triangles.len() / 2) as i64
            + mesh.triangles.len() as i64;
        assert_eq!(chi, 2);
    }

    #[test]
    fn torus_has_genus_one() {
        let (big, small, h) = (0.3f32, 0.1f32, 0.015f32);
        let n = 64;
        let o = -(n as f32 - 1.0) * h / 2.0;
        let grid = ScalarGrid::from_fn([o; 3], h, [n, n, n], |p| {
            let q = (p[0] * p[0] + p[2] * p[2]).sqrt() - big;
            (q * q + p[1] * p[1]).sqrt() - small
        });
        let mesh = marching_tetrahedra(&grid, 0.0);
        let topo = MeshTopology::of(&mesh);
        assert!(topo.is_closed_manifold(), "{}", topo.describe_problems());
        assert_eq!(topo.components, 1);
        let (v, f) = (mesh.positions.len() as i64, mesh.triangles.len() as i64);
        assert_eq!(v - 3 * f / 2 + f, 0, "Euler characteristic");
        assert!(signed_volume(&mesh) > 0.0);
    }

    #[test]
    fn exact_iso_values_and_two_blobs() {
        // Two spheres on a coarse grid whose values hit the iso level exactly.
        let h = 0.05f32;
        let grid = ScalarGrid::from_fn([-0.6, -0.3, -0.3], h, [25, 13, 13], |p| {
            let d1 = ((p[0] + 0.3).powi(2) + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.2;
            let d2 = ((p[0] - 0.3).powi(2) + p[1] * p[1] + p[2] * p[2]).sqrt() - 0.1;
            (d1.min(d2) / h).round() * h
        });
        let mesh = marching_tetrahedra(&grid, 0.0);
        let topo = MeshTopology::of(&mesh);
        assert!(topo.is_closed_manifold(), "{}", topo.describe_problems());
        assert_eq!(topo.components, 2);
        let big = largest_component(&mesh);
        let t = MeshTopology::of(&big);
        assert!(t.is_closed_manifold() && t.components == 1);
        assert_eq!(t.unreferenced_vertices, 0);
        assert!(big.positions.iter().all(|p| p[0] < 0.0));
    }

    #[test]
    fn taubin_keeps_volume_and_smooths() {
        let (r, h) = (0.3f32, 0.03f32);
        let mut mesh = marching_tetrahedra(&sphere_grid(r, h), 0.0);
        // Deterministic radial noise of ±3 mm.
        for (i, p) in mesh.positions.iter_mut().enumerate() {
            let s = 1.0 + 0.01 * (((i * 7919) % 13) as f32 / 6.0 - 1.0);
            *p = p.map(|x| x * s);
        }
        let before = signed_volume(&mesh);
        let rms = |m: &Mesh| {
            let d: Vec<f32> = m
                .positions
                .iter()
                .map(|p| (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt() - r)
                .collect();
            (d.iter().map(|x| x * x).sum::<f32>() / d.len() as f32).sqrt()
        };
        let r0 = rms(&mesh);
        taubin_smooth(&mut mesh, 10, 0.5, -0.53);
        let after = signed_volume(&mesh);
        assert!(
            (after - before).abs() / before < 0.03,
            "{before} -> {after}"
        );
        assert!(rms(&mesh) < 0.5 * r0, "{} -> {}", r0, rms(&mesh));
        assert!(MeshTopology::of(&mesh).is_closed_manifold());
    }
}
