//! Triangle areas, face normals and area-weighted vertex normals.

use crate::Mesh;
use glam::Vec3;

fn corners(positions: &[[f32; 3]], t: &[u32; 3]) -> Option<[Vec3; 3]> {
    let get = |i: u32| positions.get(i as usize).map(|&p| Vec3::from(p));
    Some([get(t[0])?, get(t[1])?, get(t[2])?])
}

/// Twice the area times the unit normal: the cross product of two edges.
/// Zero for triangles that refer to missing vertices.
fn doubled_area_normal(positions: &[[f32; 3]], t: &[u32; 3]) -> Vec3 {
    match corners(positions, t) {
        Some([a, b, c]) => (b - a).cross(c - a),
        None => Vec3::ZERO,
    }
}

/// Area of each triangle.
pub fn triangle_areas(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<f32> {
    triangles
        .iter()
        .map(|t| 0.5 * doubled_area_normal(positions, t).length())
        .collect()
}

/// Unit normal of each triangle (counter-clockwise = front); zero for a
/// degenerate triangle, whose plane is undefined.
pub fn face_normals(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<[f32; 3]> {
    triangles
        .iter()
        .map(|t| doubled_area_normal(positions, t).normalize_or_zero().into())
        .collect()
}

/// Area-weighted unit vertex normals; zero for a vertex without any incident area.
pub fn vertex_normals(mesh: &Mesh) -> Vec<[f32; 3]> {
    let mut sums = vec![Vec3::ZERO; mesh.positions.len()];
    for t in &mesh.triangles {
        // The unnormalised cross product already weighs each face by its area.
        let n = doubled_area_normal(&mesh.positions, t);
        for &i in t {
            if let Some(s) = sums.get_mut(i as usize) {
                *s += n;
            }
        }
    }
    sums.into_iter()
        .map(|s| s.normalize_or_zero().into())
        .collect()
}

impl Mesh {
    /// Replaces the normals with area-weighted vertex normals.
    pub fn recompute_normals(&mut self) {
        self.normals = Some(vertex_normals(self));
    }

    /// Total surface area.
    pub fn surface_area(&self) -> f64 {
        triangle_areas(&self.positions, &self.triangles)
            .iter()
            .map(|&a| a as f64)
            .sum()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn areas_and_normals_of_a_right_triangle() {
        let mesh = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [2.0, 0.0, 0.0],
                [0.0, 3.0, 0.0],
                [5.0, 5.0, 5.0],
            ],
            vec![[0, 1, 2], [0, 0, 1]],
        );
        assert_eq!(
            triangle_areas(&mesh.positions, &mesh.triangles),
            vec![3.0, 0.0]
        );
        let f = face_normals(&mesh.positions, &mesh.triangles);
        assert_eq!(f, vec![[0.0, 0.0, 1.0], [0.0, 0.0, 0.0]]);
        let v = vertex_normals(&mesh);
        assert_eq!(v[0], [0.0, 0.0, 1.0]);
        assert_eq!(v[3], [0.0, 0.0, 0.0]);
    }

    #[test]
    fn vertex_normal_weighs_faces_by_area() {
        // A big face in the xy plane and a small one in the xz plane share vertex 0.
        let mesh = Mesh::new(
            vec![
                [0.0, 0.0, 0.0],
                [10.0, 0.0, 0.0],
                [0.0, 10.0, 0.0],
                [0.0, 0.0, 1.0],
                [1.0, 0.0, 0.0],
            ],
            vec![[0, 1, 2], [0, 3, 4]],
        );
        let n = Vec3::from(vertex_normals(&mesh)[0]);
        let expected = Vec3::new(0.0, 1.0, 100.0).normalize();
        assert!((n - expected).length() < 1e-6, "{n}");
    }
}
