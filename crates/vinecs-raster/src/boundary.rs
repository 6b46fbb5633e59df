//! Boundary vertices for the silhouette loss (DESIGN.md §4.8).

use crate::raster::{DEFAULT_NEAR, NO_TRIANGLE, Rasterization};
use glam::DVec3;
use rayon::prelude::*;
use vinecs_capture::Camera;

/// Default occlusion tolerance of [`boundary_vertices`], relative to the vertex depth:
/// a vertex counts as visible when the front surface at its pixel is at most 1 % nearer.
pub const BOUNDARY_DEPTH_TOLERANCE: f32 = 0.01;

/// Vertices on the silhouette of a rasterized mesh, in increasing index order.
///
/// The exact rule, for vertex `i` projected to `(u, v, z)`:
/// 1. it is in front of the near plane ([`DEFAULT_NEAR`]) and inside the image
///    (`0 <= u < width`, `0 <= v < height`); its pixel is `(floor u, floor v)`;
/// 2. it is visible: its pixel is uncovered, or the covering triangle has `i` as a
///    corner, or the front depth `d` there satisfies `d >= z * (1 - tolerance)` with
///    [`BOUNDARY_DEPTH_TOLERANCE`];
/// 3. some pixel of the 3×3 neighbourhood of its pixel (itself included) is uncovered.
///    Neighbours outside the image do not count: the image border is not a silhouette.
///
/// `raster` must come from `camera` and the same `positions` and `triangles`.
pub fn boundary_vertices(
    raster: &Rasterization,
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
) -> Vec<u32> {
    boundary_vertices_with_tolerance(
        raster,
        camera,
        positions,
        triangles,
        BOUNDARY_DEPTH_TOLERANCE,
    )
}

/// [`boundary_vertices`] with an explicit relative depth tolerance.
pub fn boundary_vertices_with_tolerance(
    raster: &Rasterization,
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    tolerance: f32,
) -> Vec<u32> {
    let (w, h) = (raster.width as i64, raster.height as i64);
    let covered = |x: i64, y: i64| raster.triangle[(y * w + x) as usize] != NO_TRIANGLE;
    positions
        .par_iter()
        .enumerate()
        .with_min_len(1024)
        .filter_map(|(i, p)| {
            let q = camera.project(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            // Written so NaN projections are rejected too.
            let in_front_and_right = q.z >= DEFAULT_NEAR && q.x >= 0.0 && q.y >= 0.0;
            if !in_front_and_right {
                return None;
            }
            let (x, y) = (q.x.floor() as i64, q.y.floor() as i64);
            if x >= w || y >= h {
                return None;
            }
            let j = (y * w + x) as usize;
            let front = raster.triangle[j];
            let visible = front == NO_TRIANGLE
                || triangles
                    .get(front as usize)
                    .is_some_and(|t| t.contains(&(i as u32)))
                || raster.depth[j] as f64 >= q.z * (1.0 - tolerance as f64);
            if !visible {
                return None;
            }
            let uncovered_near = (y - 1..=y + 1)
                .flat_map(|ny| (x - 1..=x + 1).map(move |nx| (nx, ny)))
                .any(|(nx, ny)| nx >= 0 && ny >= 0 && nx < w && ny < h && !covered(nx, ny));
            uncovered_near.then_some(i as u32)
        })
        .collect()
}

/// The [`boundary_vertices`] that lie on the mesh's outline in `camera`: those with both a
/// front- and a back-facing incident triangle (by the sign of the projected triangle's
/// area; degenerate and behind-the-camera triangles count as neither). The plain rule
/// keeps a band of vertices up to about a pixel inside the outline; pulling that whole
/// band onto the mask's edge pushes the outline past it.
pub fn outline_vertices(
    raster: &Rasterization,
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
) -> Vec<u32> {
    let projected: Vec<DVec3> = positions
        .iter()
        .map(|p| camera.project(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64)))
        .collect();
    // Bit 0: a front-facing incident triangle, bit 1: a back-facing one.
    let mut facing = vec![0u8; positions.len()];
    for t in triangles {
        let [a, b, c] = t.map(|i| projected.get(i as usize).copied());
        let (Some(a), Some(b), Some(c)) = (a, b, c) else {
            continue;
        };
        if a.z < DEFAULT_NEAR || b.z < DEFAULT_NEAR || c.z < DEFAULT_NEAR {
            continue;
        }
        let area = (b.x - a.x) * (c.y - a.y) - (b.y - a.y) * (c.x - a.x);
        let bit = if area > 0.0 {
            1
        } else if area < 0.0 {
            2
        } else {
            continue;
        };
        for &i in t {
            facing[i as usize] |= bit;
        }
    }
    boundary_vertices(raster, camera, positions, triangles)
        .into_iter()
        .filter(|&i| facing[i as usize] == 3)
        .collect()
}
