//! The visual hull as a signed field: every view says how far (in metres, at the
//! point's depth) a point's projection lies outside its mask, negative inside; the
//! hull is where all but `k` views say inside. The zero level set is the k-tolerant
//! intersection of the silhouette cones, and the field is continuous, so the
//! isosurface has no voxel staircase.

use crate::{TemplateError, View};
use glam::{DMat3, DVec3};
use rayon::prelude::*;
use vinecs_capture::Camera;
use vinecs_capture::image::{
    Image, coverage_signed_distance, sample_bilinear, signed_edge_distance,
};
use vinecs_geometry::isosurface::ScalarGrid;

/// Coarse grid points along the longest side when locating the subject.
const COARSE: usize = 48;
/// Grid points of padding beyond the subject, so the grid boundary is outside.
const PAD: usize = 3;

/// A view's signed distance to its silhouette's edge at each pixel centre, in pixels
/// (positive outside): from the mask's coverage when it has partly covered pixels, so
/// that the edge lies within pixels ([`coverage_signed_distance`]), else from the binary
/// mask.
pub(crate) struct EdgeField(Image<[f32; 1]>);

impl EdgeField {
    /// The view's field.
    pub(crate) fn of(view: &View) -> Self {
        let d = match &view.coverage {
            Some(c) => coverage_signed_distance(c),
            None => signed_edge_distance(&view.mask),
        };
        // An empty mask (or a full one) has no boundary: say "far outside" (inside).
        EdgeField(d.map(|d| [if d.is_finite() { d } else { 1e4f32.copysign(d) }]))
    }

    /// Bilinear sample at image coordinates `(u, v)` (pixel centres at integer + ½).
    pub(crate) fn at(&self, u: f32, v: f32) -> f32 {
        sample_bilinear(&self.0, u, v)[0]
    }
}

/// The signed field on its grid, and the subject bounds it was fitted to.
#[derive(Clone, Debug)]
pub struct HullField {
    pub grid: ScalarGrid,
    pub bounds: ([f32; 3], [f32; 3]),
}

/// Field value at a world point: the (k+1)-th largest per-view signed distance.
pub(crate) fn field_at(
    views: &[View],
    fields: &[EdgeField],
    k: usize,
    p: DVec3,
    scratch: &mut Vec<f32>,
) -> f32 {
    scratch.clear();
    scratch.extend(
        views
            .iter()
            .zip(fields)
            .map(|(view, field)| view_distance(&view.camera, field, p, 0.0)),
    );
    scratch.sort_unstable_by(|a, b| b.total_cmp(a));
    scratch[k.min(scratch.len() - 1)]
}

/// How far (metres at the point's depth) `p` projects outside the view's silhouette,
/// negative inside, after `inset_px` pixels are taken off the distance (a tolerance).
pub(crate) fn view_distance(cam: &Camera, field: &EdgeField, p: DVec3, inset_px: f32) -> f32 {
    let q = cam.project(p);
    if q.z <= 1e-6 {
        // Behind the camera: outside its frustum, hence outside its silhouette cone.
        return 1e3;
    }
    let (w, h) = (cam.width as f64, cam.height as f64);
    let (u, v) = (q.x, q.y);
    let pixels = if u < 0.0 || v < 0.0 || u > w || v > h {
        // Outside the image: at least as far outside as the distance to the border.
        let du = (-u).max(u - w).max(0.0);
        let dv = (-v).max(v - h).max(0.0);
        (du * du + dv * dv).sqrt() as f32
            + field
                .at(u.clamp(0.0, w) as f32, v.clamp(0.0, h) as f32)
                .max(0.5)
    } else {
        field.at(u as f32, v as f32)
    };
    (pixels - inset_px) * (q.z / cam.fx) as f32
}

/// Least-squares intersection of the rays through each mask's centroid, and a radius
/// that covers every mask's extent at that distance.
fn subject_sphere(views: &[View]) -> Result<(DVec3, f64), TemplateError> {
    let mut a = DMat3::ZERO;
    let mut b = DVec3::ZERO;
    let mut rays = Vec::new();
    for v in views {
        let (mut n, mut su, mut sv) = (0f64, 0f64, 0f64);
        let (mut lo, mut hi) = ([f64::MAX; 2], [f64::MIN; 2]);
        for y in 0..v.mask.height {
            for x in 0..v.mask.width {
                if v.mask.get(x, y) {
                    let (u, w) = (x as f64 + 0.5, y as f64 + 0.5);
                    n += 1.0;
                    su += u;
                    sv += w;
                    lo = [lo[0].min(u), lo[1].min(w)];
                    hi = [hi[0].max(u), hi[1].max(w)];
                }
            }
        }
        if n == 0.0 {
            continue;
        }
        let o = v.camera.centre();
        let d = v.camera.ray_direction(su / n, sv / n);
        let proj = DMat3::IDENTITY - DMat3::from_cols(d * d.x, d * d.y, d * d.z);
        a += proj;
        b += proj * o;
        let half_diag = ((hi[0] - lo[0]).powi(2) + (hi[1] - lo[1]).powi(2)).sqrt() / 2.0 + 2.0;
        rays.push((o, half_diag / v.camera.fx));
    }
    if rays.len() < 2 || a.determinant().abs() < 1e-12 {
        return Err(TemplateError::EmptyHull);
    }
    let centre = a.inverse() * b;
    let radius = rays
        .iter()
        .map(|(o, angle)| (centre - *o).length() * angle)
        .fold(0.0, f64::max)
        * 1.3;
    Ok((centre, radius))
}

fn grid_over(lo: DVec3, hi: DVec3, cells_longest: usize) -> (f32, [f32; 3], [usize; 3]) {
    let extent = hi - lo;
    let spacing = extent.max_element() / cells_longest as f64;
    let dims = [0, 1, 2].map(|k| (extent[k] / spacing).ceil() as usize + 1 + 2 * PAD);
    let origin = [0, 1, 2].map(|k| (lo[k] - PAD as f64 * spacing) as f32);
    (spacing as f32, origin, dims)
}

fn sample(
    views: &[View],
    fields: &[EdgeField],
    k: usize,
    spacing: f32,
    origin: [f32; 3],
    dims: [usize; 3],
) -> ScalarGrid {
    let [nx, ny, nz] = dims;
    let mut values = vec![0f32; nx * ny * nz];
    values
        .par_chunks_mut(nx * ny)
        .enumerate()
        .for_each_init(Vec::new, |scratch, (kz, slice)| {
            for j in 0..ny {
                for i in 0..nx {
                    let p = DVec3::new(
                        (origin[0] + spacing * i as f32) as f64,
                        (origin[1] + spacing * j as f32) as f64,
                        (origin[2] + spacing * kz as f32) as f64,
                    );
                    slice[i + nx * j] = field_at(views, fields, k, p, scratch);
                }
            }
        });
    ScalarGrid {
        origin,
        spacing,
        dims,
        values,
    }
}

/// Occupied bounds (points with a negative value) of a grid, if any.
fn occupied_bounds(grid: &ScalarGrid) -> Option<(DVec3, DVec3)> {
    let mut lo = DVec3::splat(f64::MAX);
    let mut hi = DVec3::splat(f64::MIN);
    for p in inside_points(grid) {
        lo = lo.min(p);
        hi = hi.max(p);
    }
    (lo.x <= hi.x).then_some((lo, hi))
}

/// The positions of the grid points inside the hull (a value below zero).
fn inside_points(grid: &ScalarGrid) -> impl Iterator<Item = DVec3> + '_ {
    let [nx, ny, _] = grid.dims;
    grid.values
        .iter()
        .enumerate()
        .filter(|(_, v)| **v < 0.0)
        .map(move |(idx, _)| {
            let (i, j, k) = (idx % nx, (idx / nx) % ny, idx / (nx * ny));
            DVec3::from_array(grid.point(i, j, k).map(f64::from))
        })
}

/// Samples the k-tolerant silhouette field of `views` on a grid with `resolution`
/// cells along the subject's longest side, located by a coarse pass first.
pub fn silhouette_field(
    views: &[View],
    resolution: usize,
    tolerated_misses: usize,
) -> Result<HullField, TemplateError> {
    let fields: Vec<EdgeField> = views.par_iter().map(EdgeField::of).collect();
    let k = tolerated_misses.min(views.len().saturating_sub(2));
    let (centre, mut radius) = subject_sphere(views)?;
    let (lo, hi) = loop {
        let lo = centre - DVec3::splat(radius);
        let hi = centre + DVec3::splat(radius);
        let (spacing, origin, dims) = grid_over(lo, hi, COARSE);
        let coarse = sample(views, &fields, k, spacing, origin, dims);
        let Some((olo, ohi)) = occupied_bounds(&coarse) else {
            return Err(TemplateError::EmptyHull);
        };
        let margin = 2.0 * spacing as f64;
        let touches = (olo - lo).min_element() < margin || (hi - ohi).min_element() < margin;
        if !touches || radius > 1e3 {
            break (olo - DVec3::splat(margin), ohi + DVec3::splat(margin));
        }
        radius *= 1.6;
    };
    let (spacing, origin, dims) = grid_over(lo, hi, resolution.max(8));
    let mut grid = sample(views, &fields, k, spacing, origin, dims);
    force_outside_boundary(&mut grid);
    Ok(HullField {
        bounds: (lo.as_vec3().to_array(), hi.as_vec3().to_array()),
        grid,
    })
}

/// Per view, the fraction of its mask's pixels that the grid's inside points (value below
/// zero) cover when projected, each marking the pixels its cell's projection overlaps;
/// 1 for an empty mask. A visual hull of agreeing masks projects onto each of them, so
/// a view left partly uncovered means that another view's mask cut the hull.
pub(crate) fn mask_coverage(views: &[View], grid: &ScalarGrid) -> Vec<f32> {
    let inside: Vec<DVec3> = inside_points(grid).collect();
    views
        .par_iter()
        .map(|view| {
            let cam = &view.camera;
            let (w, h) = (cam.width as i64, cam.height as i64);
            let mut covered = vec![false; (w * h) as usize];
            for p in &inside {
                let q = cam.project(*p);
                if q.z <= 1e-6 {
                    continue;
                }
                let r = 0.5 * grid.spacing as f64 * cam.fx / q.z;
                let span = |c: f64, n: i64| {
                    (
                        (c - r).floor().max(0.0) as i64,
                        ((c + r).floor() as i64).min(n - 1),
                    )
                };
                let ((x0, x1), (y0, y1)) = (span(q.x, w), span(q.y, h));
                for y in y0..=y1 {
                    for x in x0..=x1 {
                        covered[(y * w + x) as usize] = true;
                    }
                }
            }
            let mask = &view.mask;
            let total = mask.count();
            if total == 0 {
                return 1.0;
            }
            let hit = (0..mask.height)
                .flat_map(|y| (0..mask.width).map(move |x| (x, y)))
                .filter(|&(x, y)| mask.get(x, y) && covered[(y as i64 * w + x as i64) as usize])
                .count();
            hit as f32 / total as f32
        })
        .collect()
}

/// Keeps the grid's outer layer outside so the isosurface is closed.
pub(crate) fn force_outside_boundary(grid: &mut ScalarGrid) {
    let [nx, ny, nz] = grid.dims;
    let h = grid.spacing;
    for kz in 0..nz {
        for j in 0..ny {
            for i in 0..nx {
                if i == 0 || j == 0 || kz == 0 || i + 1 == nx || j + 1 == ny || kz + 1 == nz {
                    let idx = grid.index(i, j, kz);
                    grid.values[idx] = grid.values[idx].max(h);
                }
            }
        }
    }
}
