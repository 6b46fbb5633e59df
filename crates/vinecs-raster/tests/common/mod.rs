//! Shared test fixtures: cameras, closed meshes, a seeded generator.
#![allow(dead_code)]

use glam::{DMat3, DVec3};
use vinecs_capture::{Camera, Distortion};

/// A camera at the world origin whose axes are the world axes (x right, y down,
/// z forward), so world and camera coordinates coincide.
pub fn pinhole(width: u32, height: u32, f: f64) -> Camera {
    Camera {
        name: "test".into(),
        width,
        height,
        fx: f,
        fy: f,
        cx: width as f64 / 2.0,
        cy: height as f64 / 2.0,
        rotation: DMat3::IDENTITY,
        translation: DVec3::ZERO,
        distortion: Distortion::default(),
    }
}

/// The world point of `camera` seen at pixel coordinates `(u, v)` at depth `z`.
pub fn at_pixel(camera: &Camera, u: f64, v: f64, z: f64) -> [f32; 3] {
    let p = camera.unproject(u, v, z);
    [p.x as f32, p.y as f32, p.z as f32]
}

/// A small deterministic generator (xorshift64*).
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }
}

/// Turns every triangle so its normal points away from `centre` (for star-shaped meshes).
fn orient_outward(positions: &[[f32; 3]], triangles: &mut [[u32; 3]], centre: DVec3) {
    for t in triangles.iter_mut() {
        let p = t.map(|i| {
            let p = positions[i as usize];
            DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)
        });
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        if n.dot((p[0] + p[1] + p[2]) / 3.0 - centre) < 0.0 {
            t.swap(1, 2);
        }
    }
}

/// A unit icosphere (counter-clockwise outward) with `levels` subdivisions.
pub fn icosphere(levels: u32) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mesh = vinecs_geometry::shapes::icosphere(levels);
    (mesh.positions, mesh.triangles)
}

/// A latitude/longitude sphere of radius `r` at `centre`: 2·lon·(lat−1) triangles.
pub fn uv_sphere(lat: u32, lon: u32, r: f32, centre: [f32; 3]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let mut positions = vec![[centre[0], centre[1] + r, centre[2]]];
    for i in 1..lat {
        let theta = std::f32::consts::PI * i as f32 / lat as f32;
        for j in 0..lon {
            let phi = 2.0 * std::f32::consts::PI * j as f32 / lon as f32;
            positions.push([
                centre[0] + r * theta.sin() * phi.cos(),
                centre[1] + r * theta.cos(),
                centre[2] + r * theta.sin() * phi.sin(),
            ]);
        }
    }
    positions.push([centre[0], centre[1] - r, centre[2]]);
    let south = positions.len() as u32 - 1;
    let ring = |i: u32, j: u32| 1 + (i - 1) * lon + j % lon;
    let mut tris = Vec::new();
    for j in 0..lon {
        tris.push([0, ring(1, j), ring(1, j + 1)]);
        tris.push([south, ring(lat - 1, j + 1), ring(lat - 1, j)]);
    }
    for i in 1..lat - 1 {
        for j in 0..lon {
            let (a, b, c, d) = (
                ring(i, j),
                ring(i, j + 1),
                ring(i + 1, j),
                ring(i + 1, j + 1),
            );
            tris.push([a, c, b]);
            tris.push([b, c, d]);
        }
    }
    let c = DVec3::new(centre[0] as f64, centre[1] as f64, centre[2] as f64);
    orient_outward(&positions, &mut tris, c);
    (positions, tris)
}

/// An axis-aligned box, 12 counter-clockwise outward triangles.
pub fn cuboid(min: [f32; 3], max: [f32; 3]) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let positions: Vec<[f32; 3]> = (0..8)
        .map(|i| {
            [
                if i & 1 == 0 { min[0] } else { max[0] },
                if i & 2 == 0 { min[1] } else { max[1] },
                if i & 4 == 0 { min[2] } else { max[2] },
            ]
        })
        .collect();
    let mut tris = vec![
        [0, 1, 3],
        [0, 3, 2],
        [4, 6, 7],
        [4, 7, 5],
        [0, 4, 5],
        [0, 5, 1],
        [2, 3, 7],
        [2, 7, 6],
        [0, 2, 6],
        [0, 6, 4],
        [1, 5, 7],
        [1, 7, 3],
    ];
    let c = DVec3::new(
        (min[0] + max[0]) as f64 / 2.0,
        (min[1] + max[1]) as f64 / 2.0,
        (min[2] + max[2]) as f64 / 2.0,
    );
    orient_outward(&positions, &mut tris, c);
    (positions, tris)
}

/// Vertex normals of a star-shaped mesh about `centre`: the radial directions.
pub fn radial_normals(positions: &[[f32; 3]], centre: [f32; 3]) -> Vec<[f32; 3]> {
    positions
        .iter()
        .map(|p| {
            let d = glam::Vec3::from(*p) - glam::Vec3::from(centre);
            d.normalize().to_array()
        })
        .collect()
}
