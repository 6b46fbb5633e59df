//! Midpoint subdivision: every triangle split into four at its edge midpoints. The
//! surface stays exactly the same (new vertices lie on the old edges), so a finer mesh of
//! one shape can be posed and compared with the coarse one.

use crate::Mesh;
use crate::topology::EdgeGraph;

/// Splits every triangle of `mesh` into four at its edge midpoints: `V + E` vertices
/// (the originals first, in order, then one per edge in [`EdgeGraph`] order) and `4 F`
/// triangles with the same orientation. Vertex colours are averaged onto the midpoints;
/// normals and texture coordinates are dropped (recompute them for the finer mesh).
pub fn subdivide_midpoint(mesh: &Mesh) -> Mesh {
    let edges = EdgeGraph::new(&mesh.triangles);
    let n = mesh.positions.len() as u32;
    let mid = |a: [f32; 3], b: [f32; 3]| {
        [
            0.5 * (a[0] + b[0]),
            0.5 * (a[1] + b[1]),
            0.5 * (a[2] + b[2]),
        ]
    };
    let mut positions = mesh.positions.clone();
    positions.extend(
        edges
            .edges
            .iter()
            .map(|&[a, b]| mid(mesh.positions[a as usize], mesh.positions[b as usize])),
    );
    let colors = mesh.colors.as_ref().map(|c| {
        let mut out = c.clone();
        out.extend(
            edges
                .edges
                .iter()
                .map(|&[a, b]| mid(c[a as usize], c[b as usize])),
        );
        out
    });
    let edge_vertex = |a: u32, b: u32| -> u32 {
        n + edges
            .find(a, b)
            .expect("every triangle edge is in the edge graph") as u32
    };
    let mut triangles = Vec::with_capacity(4 * mesh.triangles.len());
    for &[a, b, c] in &mesh.triangles {
        if a == b || b == c || a == c {
            // A degenerate triangle has a missing edge: keep it as it is.
            triangles.push([a, b, c]);
            continue;
        }
        let (ab, bc, ca) = (edge_vertex(a, b), edge_vertex(b, c), edge_vertex(c, a));
        triangles.extend_from_slice(&[[a, ab, ca], [ab, b, bc], [ca, bc, c], [ab, bc, ca]]);
    }
    Mesh {
        positions,
        triangles,
        colors,
        ..Default::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::MeshTopology;
    use crate::shapes::icosphere;

    fn area(m: &Mesh) -> f64 {
        m.triangles
            .iter()
            .map(|t| {
                let p = t.map(|i| glam::DVec3::from(m.positions[i as usize].map(f64::from)));
                0.5 * (p[1] - p[0]).cross(p[2] - p[0]).length()
            })
            .sum()
    }

    #[test]
    fn subdividing_keeps_the_surface_and_gives_v_plus_e_vertices_and_4f_triangles() {
        let coarse = icosphere(1);
        let fine = subdivide_midpoint(&coarse);
        let e = EdgeGraph::new(&coarse.triangles).len();
        assert_eq!(e, 120);
        assert_eq!(fine.vertex_count(), coarse.vertex_count() + e);
        assert_eq!(fine.triangle_count(), 4 * coarse.triangle_count());
        assert_eq!(
            &fine.positions[..coarse.vertex_count()],
            &coarse.positions[..]
        );
        // Same surface: the area is kept, and still closed and manifold (Euler 2).
        assert!((area(&fine) - area(&coarse)).abs() < 1e-5 * area(&coarse));
        let topo = MeshTopology::of(&fine);
        assert!(topo.is_closed_manifold(), "{topo:?}");
        assert_eq!(
            fine.vertex_count() as i64 - EdgeGraph::new(&fine.triangles).len() as i64
                + fine.triangle_count() as i64,
            2
        );
        // Orientation kept: outward normals on the sphere.
        for t in &fine.triangles {
            let p = t.map(|i| glam::Vec3::from(fine.positions[i as usize]));
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            assert!(n.dot(p[0] + p[1] + p[2]) > 0.0);
        }
    }

    #[test]
    fn midpoints_average_the_colours_of_their_edge() {
        let mut m = Mesh::new(
            vec![[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]],
            vec![[0, 1, 2]],
        );
        m.colors = Some(vec![[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]);
        let f = subdivide_midpoint(&m);
        assert_eq!(f.vertex_count(), 6);
        let colors = f.colors.unwrap();
        // Edges in sorted order: (0,1), (0,2), (1,2).
        assert_eq!(f.positions[3], [0.5, 0.0, 0.0]);
        assert_eq!(colors[3], [0.5, 0.5, 0.0]);
        assert_eq!(colors[5], [0.0, 0.5, 0.5]);
    }
}
