//! Photo-consistent carving: a point of the hull's surface layer that several views
//! see with clearly different colours is not on the subject, so it is removed and
//! the layer below is tested in the next pass (space carving, Kutulakos & Seitz).

use crate::hull::HullField;
use crate::{TemplateOptions, View};
use glam::Vec3;
use rayon::prelude::*;
use vinecs_capture::image::{Mask, erode, sample_bilinear};
use vinecs_geometry::isosurface::{largest_component, marching_tetrahedra};
use vinecs_raster::{Rasterization, rasterize};

/// Smallest cosine between the surface normal and the direction to a camera for the
/// camera to count as seeing a point (grazing views smear colours).
const MIN_COSINE: f32 = 0.25;
/// Offsets along the normal, in voxels, at which a surface-layer point is tested.
const SUBVOXEL_OFFSETS: [f32; 5] = [-0.5, -0.125, 0.25, 0.625, 1.0];
/// Pixels a sample must lie inside its mask, so background colours do not leak in.
const MASK_MARGIN: f32 = 1.5;

/// Mean colour of the 3×3 pixel patch around `(u, v)`: a point a voxel off the true
/// surface projects a pixel or two apart in different views, and the patch keeps such
/// points consistent on textured surfaces.
fn patch_mean(image: &vinecs_capture::image::RgbImage, u: f32, v: f32) -> [f32; 3] {
    let mut acc = [0f32; 3];
    for dy in [-1.0f32, 0.0, 1.0] {
        for dx in [-1.0f32, 0.0, 1.0] {
            let c = sample_bilinear(image, u + dx, v + dy);
            (0..3).for_each(|k| acc[k] += c[k] / 9.0);
        }
    }
    acc
}

/// Colour consistency of one point over the views that see it, if at least two do.
pub(crate) fn colour_spread(samples: &[([f32; 3], f32)]) -> Option<f32> {
    if samples.len() < 2 {
        return None;
    }
    let wsum: f32 = samples.iter().map(|s| s.1).sum();
    let mean: [f32; 3] =
        std::array::from_fn(|k| samples.iter().map(|(c, w)| c[k] * w).sum::<f32>() / wsum);
    let var: f32 = samples
        .iter()
        .map(|(c, w)| w * (0..3).map(|k| (c[k] - mean[k]).powi(2)).sum::<f32>() / 3.0)
        .sum::<f32>()
        / wsum;
    Some(var.sqrt())
}

/// What one view knows about visibility: its depth map of the current surface and its
/// eroded mask.
pub(crate) struct ViewVisibility {
    pub raster: Rasterization,
    pub inner_mask: Mask,
}

/// Depth maps and eroded masks of every view for `positions`/`triangles`.
pub(crate) fn visibility(
    views: &[View],
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
) -> Vec<ViewVisibility> {
    views
        .par_iter()
        .map(|v| ViewVisibility {
            raster: rasterize(&v.camera, positions, triangles),
            inner_mask: erode(&v.mask, MASK_MARGIN),
        })
        .collect()
}

/// Colour samples `(colour, cosine)` of world point `p` with outward normal `n` from
/// the views that see it: in front of the depth map within `tolerance`, inside the
/// eroded mask, facing the camera.
pub(crate) fn colour_samples(
    views: &[View],
    vis: &[ViewVisibility],
    p: Vec3,
    n: Vec3,
    tolerance: f32,
) -> Vec<([f32; 3], f32)> {
    let mut out = Vec::new();
    for (view, vv) in views.iter().zip(vis) {
        let Some(image) = &view.image else { continue };
        let cam = &view.camera;
        let to_cam = (cam.centre().as_vec3() - p).normalize_or_zero();
        let cos = n.dot(to_cam);
        if cos < MIN_COSINE {
            continue;
        }
        let q = cam.project(p.as_dvec3());
        if q.z <= 0.0 || !cam.contains_pixel(q.x, q.y) {
            continue;
        }
        let (x, y) = (q.x as u32, q.y as u32);
        if !vv.inner_mask.get(x, y) {
            continue;
        }
        let Some(frag) = vv.raster.at(x, y) else {
            continue;
        };
        if q.z as f32 > frag.depth + tolerance {
            continue;
        }
        out.push((patch_mean(image, q.x as f32, q.y as f32), cos));
    }
    out
}

/// Carves photo-inconsistent points of the field's surface layer; returns how many.
pub(crate) fn carve(field: &mut HullField, views: &[View], options: &TemplateOptions) -> usize {
    let h = field.grid.spacing;
    let [nx, ny, nz] = field.grid.dims;
    let mut total = 0;
    for _ in 0..options.carve_passes {
        let mesh = largest_component(&marching_tetrahedra(&field.grid, 0.0));
        if mesh.triangles.is_empty() {
            break;
        }
        let vis = visibility(views, &mesh.positions, &mesh.triangles);
        let grid = &field.grid;
        let value = |i: usize, j: usize, k: usize| grid.values[grid.index(i, j, k)];
        let carved: Vec<usize> = (1..nz - 1)
            .into_par_iter()
            .flat_map_iter(|k| {
                let vis = &vis;
                (1..ny - 1)
                    .flat_map(move |j| (1..nx - 1).map(move |i| (i, j, k)))
                    .filter_map(move |(i, j, k)| {
                        let v = value(i, j, k);
                        let on_surface = v < 0.0
                            && [
                                value(i + 1, j, k),
                                value(i - 1, j, k),
                                value(i, j + 1, k),
                                value(i, j - 1, k),
                                value(i, j, k + 1),
                                value(i, j, k - 1),
                            ]
                            .iter()
                            .any(|&n| n >= 0.0);
                        if !on_surface {
                            return None;
                        }
                        let grad = Vec3::new(
                            value(i + 1, j, k) - value(i - 1, j, k),
                            value(i, j + 1, k) - value(i, j - 1, k),
                            value(i, j, k + 1) - value(i, j, k - 1),
                        );
                        let n = grad.normalize_or_zero();
                        let p = Vec3::from_array(grid.point(i, j, k));
                        // The surface may cross anywhere between this point and its outside
                        // neighbour: carve only if no depth in that cell is photo-consistent.
                        let mut tested = false;
                        for t in SUBVOXEL_OFFSETS {
                            let samples = colour_samples(views, vis, p + n * (t * h), n, 1.5 * h);
                            if let Some(spread) = colour_spread(&samples) {
                                tested = true;
                                if spread <= options.carve_threshold {
                                    return None;
                                }
                            }
                        }
                        tested.then(|| grid.index(i, j, k))
                    })
            })
            .collect();
        if carved.is_empty() {
            break;
        }
        for idx in &carved {
            field.grid.values[*idx] = 0.5 * h;
        }
        total += carved.len();
    }
    total
}
