//! Shared helpers of the integration tests: test-data lookup and small meshes.
#![allow(dead_code)]

pub mod anny;
pub mod ddc;

use vinecs_geometry::Mesh;

#[allow(unused_imports)]
pub use vinecs_testkit::shared_data as data_dir;

/// Midpoint (1-to-4) subdivision, new vertices shared between neighbouring triangles.
pub fn subdivide(mesh: &Mesh) -> Mesh {
    let mut positions = mesh.positions.clone();
    let mut mid = std::collections::HashMap::new();
    let mut midpoint = |a: u32, b: u32, positions: &mut Vec<[f32; 3]>| -> u32 {
        let key = (a.min(b), a.max(b));
        *mid.entry(key).or_insert_with(|| {
            let (p, q) = (positions[a as usize], positions[b as usize]);
            positions.push([
                0.5 * (p[0] + q[0]),
                0.5 * (p[1] + q[1]),
                0.5 * (p[2] + q[2]),
            ]);
            (positions.len() - 1) as u32
        })
    };
    let mut triangles = Vec::with_capacity(4 * mesh.triangles.len());
    for &[a, b, c] in &mesh.triangles {
        let ab = midpoint(a, b, &mut positions);
        let bc = midpoint(b, c, &mut positions);
        let ca = midpoint(c, a, &mut positions);
        triangles.extend([[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    Mesh::new(positions, triangles)
}

/// An octahedron with vertices on the unit axes, outward triangles.
pub fn octahedron() -> Mesh {
    let p = vec![
        [1.0, 0.0, 0.0],
        [-1.0, 0.0, 0.0],
        [0.0, 1.0, 0.0],
        [0.0, -1.0, 0.0],
        [0.0, 0.0, 1.0],
        [0.0, 0.0, -1.0],
    ];
    let t = vec![
        [0, 2, 4],
        [2, 1, 4],
        [1, 3, 4],
        [3, 0, 4],
        [2, 0, 5],
        [1, 2, 5],
        [3, 1, 5],
        [0, 3, 5],
    ];
    Mesh::new(p, t)
}

/// A unit sphere: a subdivided octahedron projected onto the sphere.
pub fn sphere(levels: u32) -> Mesh {
    let mut m = octahedron();
    for _ in 0..levels {
        m = subdivide(&m);
    }
    for p in &mut m.positions {
        let l = (p[0] * p[0] + p[1] * p[1] + p[2] * p[2]).sqrt();
        *p = [p[0] / l, p[1] / l, p[2] / l];
    }
    m
}

/// The closed surface of a set of unit voxels (scaled by `size`): outward quads
/// split into triangles, corners shared.
pub fn voxel_surface(cells: &[[i32; 3]], size: f32) -> Mesh {
    use std::collections::{HashMap, HashSet};
    let set: HashSet<[i32; 3]> = cells.iter().copied().collect();
    let mut index: HashMap<[i32; 3], u32> = HashMap::new();
    let mut positions = Vec::new();
    let mut corner = |c: [i32; 3], positions: &mut Vec<[f32; 3]>| -> u32 {
        *index.entry(c).or_insert_with(|| {
            positions.push([c[0] as f32 * size, c[1] as f32 * size, c[2] as f32 * size]);
            (positions.len() - 1) as u32
        })
    };
    let mut triangles = Vec::new();
    for &c in cells {
        for axis in 0..3 {
            for side in [-1i32, 1] {
                let mut nb = c;
                nb[axis] += side;
                if set.contains(&nb) {
                    continue;
                }
                let (u, v) = ((axis + 1) % 3, (axis + 2) % 3);
                let mut base = c;
                if side > 0 {
                    base[axis] += 1;
                }
                let mut q = [base; 4];
                q[1][u] += 1;
                q[2][u] += 1;
                q[2][v] += 1;
                q[3][v] += 1;
                let ids: Vec<u32> = q.iter().map(|&k| corner(k, &mut positions)).collect();
                // (u, v, axis) is right-handed, so u×v points along +axis.
                if side > 0 {
                    triangles.push([ids[0], ids[1], ids[2]]);
                    triangles.push([ids[0], ids[2], ids[3]]);
                } else {
                    triangles.push([ids[0], ids[2], ids[1]]);
                    triangles.push([ids[0], ids[3], ids[2]]);
                }
            }
        }
    }
    Mesh::new(positions, triangles)
}
