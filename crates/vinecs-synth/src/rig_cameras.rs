//! Camera rigs around the subject: a ring or a dome of pinhole cameras looking at the
//! body centre, placed far enough that the whole character stays in view in every frame.

use glam::DVec3;
use serde::{Deserialize, Serialize};
use vinecs_capture::Camera;

/// The layout of the cameras.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RigLayout {
    /// One ring at one height.
    Ring,
    /// Three rings (low, middle, high) sharing the cameras.
    Dome,
}

/// A camera rig.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigOptions {
    pub layout: RigLayout,
    /// Number of cameras.
    pub views: usize,
    pub width: u32,
    pub height: u32,
    /// Horizontal field of view, degrees.
    pub fov_x_degrees: f64,
    /// Distance from the body centre; `None` = the smallest that frames every frame of the motion.
    pub radius: Option<f64>,
    /// Camera height above the body centre, metres (ring layout).
    pub elevation: f64,
    /// Fraction of the image kept free at each border when framing automatically.
    pub margin: f64,
}

impl Default for RigOptions {
    fn default() -> Self {
        RigOptions {
            layout: RigLayout::Ring,
            views: 12,
            width: 320,
            height: 240,
            fov_x_degrees: 50.0,
            radius: None,
            elevation: 0.3,
            margin: 0.06,
        }
    }
}

/// Axis-aligned bounds of a point set, `(min, max)`.
pub fn bounds(points: impl IntoIterator<Item = [f32; 3]>) -> Option<(DVec3, DVec3)> {
    let mut it = points.into_iter();
    let first = DVec3::from(it.next()?.map(f64::from));
    Some(it.fold((first, first), |(lo, hi), p| {
        let p = DVec3::from(p.map(f64::from));
        (lo.min(p), hi.max(p))
    }))
}

fn directions(options: &RigOptions) -> Vec<(f64, f64)> {
    // (azimuth, height offset as a fraction of the radius)
    let n = options.views.max(1);
    (0..n)
        .map(|i| {
            let az = std::f64::consts::TAU * i as f64 / n as f64;
            match options.layout {
                RigLayout::Ring => (az, f64::NAN),
                RigLayout::Dome => {
                    let ring = i % 3;
                    let elev = [-0.15, 0.25, 0.7][ring];
                    (az + 0.5 * ring as f64, elev)
                }
            }
        })
        .collect()
}

fn place(options: &RigOptions, target: DVec3, radius: f64) -> Vec<Camera> {
    let fov_x = options.fov_x_degrees.to_radians();
    directions(options)
        .into_iter()
        .enumerate()
        .map(|(i, (az, elev))| {
            let horizontal = DVec3::new(az.sin(), 0.0, az.cos());
            let centre = if elev.is_nan() {
                target + horizontal * radius + DVec3::Y * options.elevation
            } else {
                let e: f64 = elev;
                let (s, c) = e.atan().sin_cos();
                target + (horizontal * c + DVec3::Y * s) * radius
            };
            Camera::look_at(
                &format!("cam{i:02}"),
                options.width,
                options.height,
                fov_x,
                centre,
                target,
                DVec3::Y,
            )
        })
        .collect()
}

fn fits(cameras: &[Camera], corners: &[DVec3], margin: f64) -> bool {
    cameras.iter().all(|cam| {
        corners.iter().all(|&p| {
            let q = cam.project(p);
            let (w, h) = (cam.width as f64, cam.height as f64);
            q.z > 0.05
                && q.x >= margin * w
                && q.x <= (1.0 - margin) * w
                && q.y >= margin * h
                && q.y <= (1.0 - margin) * h
        })
    })
}

/// The cameras of a rig around the box `(lo, hi)` that holds the subject over the whole
/// motion: they look at the box centre, and unless `options.radius` is set, stand at the
/// smallest distance (bisection) at which all eight corners of the box project inside
/// every image with the margin, which keeps every vertex of every frame in view.
pub fn rig_cameras(options: &RigOptions, lo: DVec3, hi: DVec3) -> Vec<Camera> {
    let target = 0.5 * (lo + hi);
    if let Some(r) = options.radius {
        return place(options, target, r);
    }
    let corners: Vec<DVec3> = (0..8)
        .map(|k| {
            DVec3::new(
                if k & 1 == 0 { lo.x } else { hi.x },
                if k & 2 == 0 { lo.y } else { hi.y },
                if k & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    let extent = (hi - lo).length().max(1e-3);
    let (mut near, mut far) = (0.1 * extent, 0.5 * extent);
    while !fits(&place(options, target, far), &corners, options.margin) && far < 1e3 {
        near = far;
        far *= 2.0;
    }
    for _ in 0..40 {
        let mid = 0.5 * (near + far);
        if fits(&place(options, target, mid), &corners, options.margin) {
            far = mid;
        } else {
            near = mid;
        }
    }
    place(options, target, far)
}

/// Like [`rig_cameras`], but framing the points themselves instead of their box
/// corners: tighter (the subject fills more of the image), and still keeps every
/// given point inside every image with the margin. Pass the vertices of every frame
/// (or a dense subsample; the margin absorbs what a subsample misses).
pub fn rig_cameras_for_points(options: &RigOptions, points: &[DVec3]) -> Vec<Camera> {
    let Some((lo, hi)) = bounds(points.iter().map(|p| p.as_vec3().to_array())) else {
        return place(options, DVec3::ZERO, options.radius.unwrap_or(3.0));
    };
    let target = 0.5 * (lo + hi);
    if let Some(r) = options.radius {
        return place(options, target, r);
    }
    let extent = (hi - lo).length().max(1e-3);
    let (mut near, mut far) = (0.05 * extent, 0.5 * extent);
    while !fits(&place(options, target, far), points, options.margin) && far < 1e3 {
        near = far;
        far *= 2.0;
    }
    for _ in 0..30 {
        let mid = 0.5 * (near + far);
        if fits(&place(options, target, mid), points, options.margin) {
            far = mid;
        } else {
            near = mid;
        }
    }
    place(options, target, far)
}
