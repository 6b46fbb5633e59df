//! Removing OpenCV lens distortion (k1 k2 p1 p2 k3) from images, once, at import:
//! the output image is what the same camera without distortion (same `K`) would see,
//! so everything downstream is pinhole (DESIGN.md §3).

use glam::DVec2;
use vinecs_capture::Camera;
use vinecs_capture::image::{Mask, RgbImage, sample_bilinear};

/// Where the pixel centre `(x, y)` of the undistorted image lies in the distorted one.
fn source_pixel(camera: &Camera, x: u32, y: u32) -> (f64, f64) {
    let p = DVec2::new(
        (x as f64 + 0.5 - camera.cx) / camera.fx,
        (y as f64 + 0.5 - camera.cy) / camera.fy,
    );
    let d = camera.distortion.distort(p);
    (d.x * camera.fx + camera.cx, d.y * camera.fy + camera.cy)
}

/// Undistorts a colour image (bilinear resampling; outside the source: nearest border).
pub fn undistort_rgb(image: &RgbImage, camera: &Camera) -> RgbImage {
    if camera.distortion.is_zero() {
        return image.clone();
    }
    RgbImage::from_fn(image.width, image.height, |x, y| {
        let (u, v) = source_pixel(camera, x, y);
        sample_bilinear(image, u as f32, v as f32)
    })
}

/// Undistorts a mask (nearest neighbour; outside the source is background).
pub fn undistort_mask(mask: &Mask, camera: &Camera) -> Mask {
    if camera.distortion.is_zero() {
        return mask.clone();
    }
    Mask::from_fn(mask.width, mask.height, |x, y| {
        let (u, v) = source_pixel(camera, x, y);
        let (ix, iy) = (u.floor(), v.floor());
        if ix < 0.0 || iy < 0.0 || ix >= mask.width as f64 || iy >= mask.height as f64 {
            false
        } else {
            mask.get(ix as u32, iy as u32)
        }
    })
}

/// The inverse operation: renders what a camera with `camera.distortion` records from a
/// pinhole image (for tests and synthetic captures).
pub fn distort_rgb(image: &RgbImage, camera: &Camera) -> RgbImage {
    RgbImage::from_fn(image.width, image.height, |x, y| {
        let d = DVec2::new(
            (x as f64 + 0.5 - camera.cx) / camera.fx,
            (y as f64 + 0.5 - camera.cy) / camera.fy,
        );
        let p = camera.distortion.undistort(d);
        sample_bilinear(
            image,
            (p.x * camera.fx + camera.cx) as f32,
            (p.y * camera.fy + camera.cy) as f32,
        )
    })
}

/// The camera after undistortion: the same with zero distortion.
pub fn undistorted_camera(camera: &Camera) -> Camera {
    Camera {
        distortion: Default::default(),
        ..camera.clone()
    }
}
