//! Shared helpers for the data-driven tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// The shared test data folder holding `ddc/` and `motion/`; `None` after a visible skip
/// (`vinecs_testkit::shared_data`, a failure under CI) when it is missing.
pub fn data_dir() -> Option<PathBuf> {
    vinecs_testkit::shared_data("ddc/ddc.skeleton")?;
    Some(vinecs_testkit::shared_data_root())
}

/// The ddc folder, or `None` when the data is missing.
pub fn ddc() -> Option<PathBuf> {
    data_dir().map(|d| d.join("ddc"))
}

/// The motion clips folder, or `None` when the data is missing.
pub fn motion_dir() -> Option<PathBuf> {
    data_dir().map(|d| d.join("motion"))
}

/// Vertex positions of an OBJ (`v x y z ...` lines), scaled by `scale`.
pub fn obj_positions(path: &std::path::Path, scale: f32) -> Vec<[f32; 3]> {
    let text = std::fs::read_to_string(path).unwrap();
    text.lines()
        .filter_map(|l| l.strip_prefix("v "))
        .map(|l| {
            let mut t = l
                .split_ascii_whitespace()
                .map(|x| x.parse::<f32>().unwrap());
            [
                t.next().unwrap() * scale,
                t.next().unwrap() * scale,
                t.next().unwrap() * scale,
            ]
        })
        .collect()
}

#[allow(unused_imports)]
pub use vinecs_testkit::scratch;

/// 3×3 row-major matrix.
pub type M3 = [[f64; 3]; 3];

/// Rodrigues' formula: rotation by `angle` about unit `axis`.
pub fn rodrigues(axis: [f64; 3], angle: f64) -> M3 {
    let n = (axis[0] * axis[0] + axis[1] * axis[1] + axis[2] * axis[2]).sqrt();
    let [x, y, z] = [axis[0] / n, axis[1] / n, axis[2] / n];
    let (s, c) = angle.sin_cos();
    let k = 1.0 - c;
    [
        [c + x * x * k, x * y * k - z * s, x * z * k + y * s],
        [y * x * k + z * s, c + y * y * k, y * z * k - x * s],
        [z * x * k - y * s, z * y * k + x * s, c + z * z * k],
    ]
}

/// Matrix product.
pub fn mul(a: &M3, b: &M3) -> M3 {
    let mut r = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            r[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    r
}

/// Matrix × vector.
pub fn apply(a: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| a[i][0] * v[0] + a[i][1] * v[1] + a[i][2] * v[2])
}

/// Identity.
pub const I3: M3 = [[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]];
