//! The OpenCV pinhole camera of DESIGN.md §3: x right, y down, z forward,
//! world → camera `x_c = R X + t`, `u = fx x/z + cx`, pixel centres at integer + 0.5.

use glam::{DMat3, DVec2, DVec3};

/// What OpenCV-convention principal points gain in vinecs' convention: OpenCV puts
/// pixel centres at integers, vinecs at integer + 0.5 (DESIGN.md §3).
pub const OPENCV_PIXEL_SHIFT: f64 = 0.5;

/// The rotation matrix of a Rodrigues (axis × angle) vector, as OpenCV's `Rodrigues`.
pub fn rotation_from_rodrigues(r: DVec3) -> DMat3 {
    let angle = r.length();
    if angle < 1e-12 {
        // First order: I + [r]x.
        return DMat3::from_cols(
            DVec3::new(1.0, r.z, -r.y),
            DVec3::new(-r.z, 1.0, r.x),
            DVec3::new(r.y, -r.x, 1.0),
        );
    }
    DMat3::from_axis_angle(r / angle, angle)
}

/// The Rodrigues vector of a rotation matrix (angle in [0, π]), inverse of
/// [`rotation_from_rodrigues`].
pub fn rodrigues_from_rotation(m: DMat3) -> DVec3 {
    let q = glam::DQuat::from_mat3(&m).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    let s = q.xyz().length();
    if s < 1e-300 {
        return DVec3::ZERO;
    }
    let angle = 2.0 * s.atan2(q.w);
    q.xyz() / s * angle
}

/// OpenCV lens distortion coefficients (k1, k2, p1, p2, k3); removed from images at
/// load time, so everything downstream of import is pinhole.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Distortion {
    pub k1: f64,
    pub k2: f64,
    pub p1: f64,
    pub p2: f64,
    pub k3: f64,
}

impl Distortion {
    /// True when every coefficient is zero.
    pub fn is_zero(&self) -> bool {
        self.to_array() == [0.0; 5]
    }

    /// Coefficients in OpenCV order `[k1, k2, p1, p2, k3]`.
    pub fn to_array(&self) -> [f64; 5] {
        [self.k1, self.k2, self.p1, self.p2, self.k3]
    }

    /// From OpenCV order `[k1, k2, p1, p2, k3]`.
    pub fn from_array(d: [f64; 5]) -> Self {
        Distortion {
            k1: d[0],
            k2: d[1],
            p1: d[2],
            p2: d[3],
            k3: d[4],
        }
    }

    /// Applies the distortion to normalized image coordinates `(x/z, y/z)`.
    pub fn distort(&self, p: DVec2) -> DVec2 {
        let r2 = p.length_squared();
        let radial = 1.0 + r2 * (self.k1 + r2 * (self.k2 + r2 * self.k3));
        let (x, y) = (p.x, p.y);
        DVec2::new(
            x * radial + 2.0 * self.p1 * x * y + self.p2 * (r2 + 2.0 * x * x),
            y * radial + self.p1 * (r2 + 2.0 * y * y) + 2.0 * self.p2 * x * y,
        )
    }

    /// Inverts [`Distortion::distort`] by Newton's method with a finite-difference
    /// Jacobian (studio lenses are mild, so a few steps suffice).
    pub fn undistort(&self, distorted: DVec2) -> DVec2 {
        let mut p = distorted;
        for _ in 0..30 {
            let err = self.distort(p) - distorted;
            if err.length_squared() < 1e-28 {
                break;
            }
            let h = 1e-7;
            let jx = (self.distort(p + DVec2::new(h, 0.0)) - self.distort(p)) / h;
            let jy = (self.distort(p + DVec2::new(0.0, h)) - self.distort(p)) / h;
            let det = jx.x * jy.y - jy.x * jx.y;
            if det.abs() < 1e-12 {
                break;
            }
            p -= DVec2::new(jy.y * err.x - jy.x * err.y, -jx.y * err.x + jx.x * err.y) / det;
        }
        p
    }
}

/// Checks a camera name for use in file patterns (`{camera}`): not empty, not `.` or
/// `..`, no path separator (`/`, `\`), no control character. A name like `../x` would
/// otherwise expand to paths outside the capture.
pub fn check_camera_name(name: &str) -> Result<(), String> {
    if name.is_empty() {
        return Err("camera name is empty".into());
    }
    if name == "." || name == ".." {
        return Err(format!("camera name `{name}` is not a usable folder name"));
    }
    if let Some(c) = name
        .chars()
        .find(|&c| c == '/' || c == '\\' || c.is_control())
    {
        return Err(format!(
            "camera name {name:?} contains {c:?}: names become folder names and may not hold path separators or control characters"
        ));
    }
    Ok(())
}

/// A calibrated pinhole camera.
#[derive(Clone, Debug, PartialEq)]
pub struct Camera {
    /// Name used in file patterns (`{camera}`) and reports.
    pub name: String,
    /// Image width in pixels.
    pub width: u32,
    /// Image height in pixels.
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// World → camera rotation `R`.
    pub rotation: DMat3,
    /// World → camera translation `t`, metres.
    pub translation: DVec3,
    /// Lens distortion of the original images (zero after undistortion at import).
    pub distortion: Distortion,
}

impl Camera {
    /// A camera at `centre` looking at `target` with world `up` (y up in vinecs),
    /// with a horizontal field of view of `fov_x` radians and centred principal point.
    pub fn look_at(
        name: &str,
        width: u32,
        height: u32,
        fov_x: f64,
        centre: DVec3,
        target: DVec3,
        up: DVec3,
    ) -> Self {
        let forward = (target - centre).normalize();
        let right = forward.cross(up).normalize();
        let down = forward.cross(right);
        // Rows of R are the camera axes in world coordinates.
        let rotation = DMat3::from_cols(right, down, forward).transpose();
        let fx = 0.5 * width as f64 / (0.5 * fov_x).tan();
        Camera {
            name: name.to_string(),
            width,
            height,
            fx,
            fy: fx,
            cx: 0.5 * width as f64,
            cy: 0.5 * height as f64,
            rotation,
            translation: -(rotation * centre),
            distortion: Distortion::default(),
        }
    }

    /// A camera from OpenCV calibration values: `k` is the row-major intrinsic matrix
    /// `[[fx, s, cx], [0, fy, cy], [0, 0, 1]]` **in OpenCV's pixel convention** (pixel
    /// (0, 0) is the centre of the top-left pixel), `rotation` and `translation` map world
    /// to camera (`x_c = R X + t`). vinecs puts pixel centres at integer + 0.5 (DESIGN.md
    /// §3), so the principal point moves by +0.5 px: `cx = K[0][2] + 0.5`,
    /// `cy = K[1][2] + 0.5`. [`Camera::opencv_intrinsics`] undoes it. Skew, a last row
    /// other than `[0, 0, 1]` and invalid cameras are refused (see [`Camera::validate`]).
    pub fn from_opencv(
        name: &str,
        width: u32,
        height: u32,
        k: [[f64; 3]; 3],
        rotation: DMat3,
        translation: DVec3,
        distortion: Distortion,
    ) -> Result<Self, String> {
        let fx = k[0][0];
        if k[0][1].abs() > 1e-6 * fx.abs().max(1.0) {
            return Err(format!(
                "K has skew {} (K[0][1]), which vinecs cameras do not model",
                k[0][1]
            ));
        }
        if k[1][0] != 0.0 || k[2][0] != 0.0 || k[2][1] != 0.0 || (k[2][2] - 1.0).abs() > 1e-9 {
            return Err(format!(
                "K must be [[fx, 0, cx], [0, fy, cy], [0, 0, 1]], found rows {:?} {:?} {:?}",
                k[0], k[1], k[2]
            ));
        }
        let cam = Camera {
            name: name.to_string(),
            width,
            height,
            fx,
            fy: k[1][1],
            cx: k[0][2] + OPENCV_PIXEL_SHIFT,
            cy: k[1][2] + OPENCV_PIXEL_SHIFT,
            rotation,
            translation,
            distortion,
        };
        cam.validate()?;
        Ok(cam)
    }

    /// The row-major intrinsic matrix in OpenCV's pixel convention (principal point
    /// 0.5 px smaller than vinecs' `cx`, `cy`): the inverse of [`Camera::from_opencv`].
    pub fn opencv_intrinsics(&self) -> [[f64; 3]; 3] {
        [
            [self.fx, 0.0, self.cx - OPENCV_PIXEL_SHIFT],
            [0.0, self.fy, self.cy - OPENCV_PIXEL_SHIFT],
            [0.0, 0.0, 1.0],
        ]
    }

    /// The 3×3 intrinsic matrix `K`.
    pub fn intrinsic_matrix(&self) -> DMat3 {
        DMat3::from_cols(
            DVec3::new(self.fx, 0.0, 0.0),
            DVec3::new(0.0, self.fy, 0.0),
            DVec3::new(self.cx, self.cy, 1.0),
        )
    }

    /// Camera centre in world coordinates, `-Rᵀ t`.
    pub fn centre(&self) -> DVec3 {
        -(self.rotation.transpose() * self.translation)
    }

    /// World point to camera coordinates.
    pub fn world_to_camera(&self, x: DVec3) -> DVec3 {
        self.rotation * x + self.translation
    }

    /// Camera coordinates to world.
    pub fn camera_to_world(&self, xc: DVec3) -> DVec3 {
        self.rotation.transpose() * (xc - self.translation)
    }

    /// Projects a world point to `(u, v, z)`: pixel coordinates and camera depth.
    /// Points at or behind the camera (`z <= 0`) give a non-positive `z`; callers test it.
    pub fn project(&self, x: DVec3) -> DVec3 {
        let c = self.world_to_camera(x);
        DVec3::new(
            self.fx * c.x / c.z + self.cx,
            self.fy * c.y / c.z + self.cy,
            c.z,
        )
    }

    /// The world point at camera depth `z` seen at pixel coordinates `(u, v)`.
    pub fn unproject(&self, u: f64, v: f64, z: f64) -> DVec3 {
        let xc = DVec3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z);
        self.camera_to_world(xc)
    }

    /// The unit world direction of the ray through pixel coordinates `(u, v)`.
    pub fn ray_direction(&self, u: f64, v: f64) -> DVec3 {
        (self.unproject(u, v, 1.0) - self.centre()).normalize()
    }

    /// True when the pixel coordinates lie inside the image.
    pub fn contains_pixel(&self, u: f64, v: f64) -> bool {
        u >= 0.0 && v >= 0.0 && u < self.width as f64 && v < self.height as f64
    }

    /// The same camera for images resized to `width × height`. With pixel centres
    /// at integer + 0.5 a resize scales continuous pixel coordinates exactly.
    pub fn resized(&self, width: u32, height: u32) -> Self {
        let sx = width as f64 / self.width as f64;
        let sy = height as f64 / self.height as f64;
        Camera {
            width,
            height,
            fx: self.fx * sx,
            fy: self.fy * sy,
            cx: self.cx * sx,
            cy: self.cy * sy,
            ..self.clone()
        }
    }

    /// Checks what every consumer relies on: a usable name ([`check_camera_name`]),
    /// positive size and focal lengths, finite values and a proper rotation
    /// (orthonormal, determinant +1).
    pub fn validate(&self) -> Result<(), String> {
        check_camera_name(&self.name)?;
        if self.width == 0 || self.height == 0 {
            return Err(format!(
                "image size {}x{} is empty",
                self.width, self.height
            ));
        }
        let scalars = [self.fx, self.fy, self.cx, self.cy];
        let finite = scalars.iter().all(|v| v.is_finite())
            && self.translation.is_finite()
            && self.rotation.is_finite()
            && self.distortion.to_array().iter().all(|v| v.is_finite());
        if !finite {
            return Err("a calibration value is not finite".into());
        }
        if self.fx <= 0.0 || self.fy <= 0.0 {
            return Err(format!(
                "focal lengths must be positive (fx {}, fy {})",
                self.fx, self.fy
            ));
        }
        let r = self.rotation;
        let off = (r * r.transpose() - DMat3::IDENTITY)
            .to_cols_array()
            .iter()
            .fold(0.0f64, |m, v| m.max(v.abs()));
        if off > 1e-4 {
            return Err(format!(
                "rotation is not orthonormal (|R Rᵀ - I| = {off:.2e})"
            ));
        }
        if r.determinant() < 0.0 {
            return Err("rotation has determinant -1 (a reflection)".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn test_camera() -> Camera {
        Camera::look_at(
            "c0",
            640,
            480,
            1.0,
            DVec3::new(2.0, 1.5, 3.0),
            DVec3::new(0.0, 1.0, 0.0),
            DVec3::Y,
        )
    }

    #[test]
    fn look_at_sees_target_at_principal_point_with_y_down() {
        let cam = test_camera();
        cam.validate().unwrap();
        let p = cam.project(DVec3::new(0.0, 1.0, 0.0));
        assert!((p.x - 320.0).abs() < 1e-9 && (p.y - 240.0).abs() < 1e-9);
        assert!((p.z - DVec3::new(2.0, 0.5, 3.0).length()).abs() < 1e-9);
        // A point above the target appears higher in the image: smaller v.
        assert!(cam.project(DVec3::new(0.0, 1.2, 0.0)).y < 240.0);
        assert!((cam.centre() - DVec3::new(2.0, 1.5, 3.0)).length() < 1e-12);
    }

    #[test]
    fn unproject_inverts_project() {
        let cam = test_camera();
        for x in [DVec3::new(0.1, 0.9, -0.2), DVec3::new(-0.4, 1.7, 0.3)] {
            let p = cam.project(x);
            assert!((cam.unproject(p.x, p.y, p.z) - x).length() < 1e-12);
            let dir = cam.ray_direction(p.x, p.y);
            assert!(dir.cross((x - cam.centre()).normalize()).length() < 1e-12);
        }
    }

    #[test]
    fn resize_scales_pixel_coordinates() {
        let cam = test_camera();
        let half = cam.resized(320, 240);
        let x = DVec3::new(0.3, 1.2, 0.1);
        let (p, q) = (cam.project(x), half.project(x));
        assert!((p.x * 0.5 - q.x).abs() < 1e-9 && (p.y * 0.5 - q.y).abs() < 1e-9);
    }

    #[test]
    fn distortion_inverts() {
        let d = Distortion {
            k1: -0.2,
            k2: 0.05,
            p1: 0.001,
            p2: -0.002,
            k3: 0.01,
        };
        let p = DVec2::new(0.3, -0.2);
        assert!((d.undistort(d.distort(p)) - p).length() < 1e-12);
    }

    #[test]
    fn rodrigues_round_trips() {
        for r in [
            DVec3::new(0.3, -0.2, 0.9),
            DVec3::new(0.0, std::f64::consts::PI - 1e-9, 0.0),
            DVec3::new(1e-14, 0.0, -2e-14),
            DVec3::ZERO,
        ] {
            let m = rotation_from_rodrigues(r);
            assert!(
                (m * m.transpose() - DMat3::IDENTITY)
                    .abs()
                    .to_cols_array()
                    .iter()
                    .all(|v| *v < 1e-12)
            );
            let back = rodrigues_from_rotation(m);
            assert!(
                (rotation_from_rodrigues(back) - m)
                    .abs()
                    .to_cols_array()
                    .iter()
                    .all(|v| *v < 1e-9),
                "{r} -> {back}"
            );
        }
        // 90° about z maps x to y.
        let m = rotation_from_rodrigues(DVec3::new(0.0, 0.0, std::f64::consts::FRAC_PI_2));
        assert!((m * DVec3::X - DVec3::Y).length() < 1e-12);
    }

    #[test]
    fn opencv_principal_point_gains_half_a_pixel() {
        let k = [[300.0, 0.0, 159.5], [0.0, 310.0, 119.5], [0.0, 0.0, 1.0]];
        let cam = Camera::from_opencv(
            "c",
            320,
            240,
            k,
            DMat3::IDENTITY,
            DVec3::new(0.0, 0.0, 2.0),
            Distortion::default(),
        )
        .unwrap();
        assert_eq!((cam.cx, cam.cy), (160.0, 120.0));
        assert_eq!(cam.opencv_intrinsics(), k);
        // The optical axis hits the middle of the 320×240 image in vinecs' convention.
        let p = cam.project(DVec3::ZERO);
        assert_eq!((p.x, p.y), (160.0, 120.0));
        let mut skewed = k;
        skewed[0][1] = 2.0;
        let err = Camera::from_opencv(
            "c",
            320,
            240,
            skewed,
            DMat3::IDENTITY,
            DVec3::Z,
            Distortion::default(),
        )
        .unwrap_err();
        assert!(err.contains("skew"), "{err}");
    }

    #[test]
    fn camera_names_are_folder_names() {
        for good in ["cam00", "Camera_B1", "1", "cam 2", "a..b"] {
            check_camera_name(good).unwrap();
        }
        for bad in ["", ".", "..", "../x", "a/b", "a\\b", "a\nb", "c\0"] {
            assert!(check_camera_name(bad).is_err(), "{bad:?}");
            let mut cam = test_camera();
            cam.name = bad.into();
            assert!(cam.validate().is_err(), "{bad:?}");
        }
    }

    #[test]
    fn validate_rejects_bad_rotation() {
        let mut cam = test_camera();
        cam.rotation = DMat3::from_diagonal(DVec3::new(1.0, 1.0, -1.0));
        assert!(cam.validate().unwrap_err().contains("determinant"));
        cam.rotation = DMat3::from_diagonal(DVec3::new(1.0, 2.0, 1.0));
        assert!(cam.validate().unwrap_err().contains("orthonormal"));
    }
}
