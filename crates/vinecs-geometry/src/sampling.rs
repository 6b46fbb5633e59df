//! Uniform random points on a mesh surface, reproducible from a seed.

use crate::Mesh;
use glam::Vec3;

/// SplitMix64 (Steele et al. 2014): tiny, fast and good enough for sampling;
/// kept here so results do not depend on an external crate's stream.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator whose stream is fixed by `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The current state: `SplitMix64::new(g.state())` continues `g`'s stream, and a
    /// caller may mix ids into it to derive independent streams.
    pub fn state(&self) -> u64 {
        self.0
    }

    /// The next 64 random bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` with 53 random bits.
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[0, 1)` with 24 random bits.
    pub fn next_f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 * (1.0 / (1u32 << 24) as f32)
    }
}

/// A point on the surface: its triangle, barycentric coordinates and position.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SurfaceSample {
    /// Index of the triangle the point lies on.
    pub triangle: u32,
    /// Weights of the triangle's three corners (they sum to 1).
    pub barycentric: [f32; 3],
    /// The point itself.
    pub point: [f32; 3],
}

/// `n` points distributed uniformly by area over the surface; the same seed
/// gives the same samples. Empty when the mesh has no area.
pub fn sample_surface(mesh: &Mesh, n: usize, seed: u64) -> Vec<SurfaceSample> {
    let areas = crate::normals::triangle_areas(&mesh.positions, &mesh.triangles);
    let mut cumulative = Vec::with_capacity(areas.len());
    let mut total = 0.0f64;
    for &a in &areas {
        total += a as f64;
        cumulative.push(total);
    }
    if total.is_nan() || total <= 0.0 {
        return Vec::new();
    }
    let mut rng = SplitMix64::new(seed);
    (0..n)
        .map(|_| {
            let target = rng.next_f64() * total;
            let mut t = cumulative.partition_point(|&c| c <= target);
            // Rounding can land past the end, or on a zero-area triangle's boundary.
            t = t.min(areas.len() - 1);
            while areas[t] == 0.0 && t > 0 {
                t -= 1;
            }
            let tri = mesh.triangles[t];
            // The square-root warp makes (u, v) uniform over the triangle.
            let r1 = rng.next_f32().sqrt();
            let r2 = rng.next_f32();
            let barycentric = [1.0 - r1, r1 * (1.0 - r2), r1 * r2];
            let p = tri.map(|i| Vec3::from(mesh.positions[i as usize]));
            let point = p[0] * barycentric[0] + p[1] * barycentric[1] + p[2] * barycentric[2];
            SurfaceSample {
                triangle: t as u32,
                barycentric,
                point: point.into(),
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn samples_follow_area_and_repeat_for_a_seed() {
        // Triangle 0 has area 1, triangle 1 area 3.
        let mesh = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [2.0, 0.0, 0.0],
                [0.0, 1.0, 0.0],
                [0.0, 0.0, 1.0],
                [3.0, 0.0, 1.0],
                [0.0, 2.0, 1.0],
            ],
            vec![[0, 1, 2], [3, 4, 5]],
        );
        let samples = sample_surface(&mesh, 20_000, 7);
        let on_first = samples.iter().filter(|s| s.triangle == 0).count() as f64;
        let fraction = on_first / samples.len() as f64;
        assert!((fraction - 0.25).abs() < 0.015, "{fraction}");
        for s in &samples {
            assert!((s.barycentric.iter().sum::<f32>() - 1.0).abs() < 1e-6);
            assert!(s.barycentric.iter().all(|&b| (0.0..=1.0).contains(&b)));
            let z = if s.triangle == 0 { 0.0 } else { 1.0 };
            assert!((s.point[2] - z).abs() < 1e-6);
        }
        assert_eq!(samples, sample_surface(&mesh, 20_000, 7));
        assert_ne!(samples, sample_surface(&mesh, 20_000, 8));
        assert!(sample_surface(&Mesh::default(), 10, 1).is_empty());
    }
}
