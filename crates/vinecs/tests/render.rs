//! End-to-end test of `vinecs render`: a sphere PLY seen by a look-at camera.

mod common;
use common::{scratch, vinecs};

use glam::DVec3;
use vinecs_capture::Camera;
use vinecs_capture::calibration::write_cameras_json;
use vinecs_capture::image::read_rgb;
use vinecs_geometry::{Mesh, PlyFormat, write_ply};

/// A latitude/longitude sphere, counter-clockwise outward.
fn sphere(r: f32, lat: u32, lon: u32) -> Mesh {
    let mut p = vec![[0.0, r, 0.0]];
    for i in 1..lat {
        let th = std::f32::consts::PI * i as f32 / lat as f32;
        for j in 0..lon {
            let ph = 2.0 * std::f32::consts::PI * j as f32 / lon as f32;
            p.push([
                r * th.sin() * ph.cos(),
                r * th.cos(),
                r * th.sin() * ph.sin(),
            ]);
        }
    }
    p.push([0.0, -r, 0.0]);
    let s = p.len() as u32 - 1;
    let ring = |i: u32, j: u32| 1 + (i - 1) * lon + j % lon;
    let mut t = Vec::new();
    for j in 0..lon {
        t.push([0, ring(1, j + 1), ring(1, j)]);
        t.push([s, ring(lat - 1, j), ring(lat - 1, j + 1)]);
    }
    for i in 1..lat - 1 {
        for j in 0..lon {
            t.push([ring(i, j), ring(i, j + 1), ring(i + 1, j)]);
            t.push([ring(i, j + 1), ring(i + 1, j + 1), ring(i + 1, j)]);
        }
    }
    Mesh::new(p, t)
}

#[test]
fn render_sphere_foreground_matches_its_projected_area() {
    let dir = scratch("sphere");
    let (r, z) = (0.5f64, 5.0f64);
    let mesh_path = dir.join("sphere.ply");
    write_ply(
        &mesh_path,
        &sphere(r as f32, 64, 128),
        PlyFormat::BinaryLittleEndian,
    )
    .unwrap();
    let cameras = vec![
        Camera::look_at(
            "side",
            64,
            64,
            0.5,
            DVec3::new(5.0, 0.0, 0.0),
            DVec3::ZERO,
            DVec3::Y,
        ),
        Camera::look_at(
            "front",
            320,
            240,
            0.5,
            DVec3::new(0.0, 0.0, z),
            DVec3::ZERO,
            DVec3::Y,
        ),
    ];
    let cams_path = dir.join("cameras.json");
    write_cameras_json(&cams_path, &cameras).unwrap();
    let out = dir.join("front.png");
    let o = vinecs(&[
        "render",
        "--mesh",
        mesh_path.to_str().unwrap(),
        "--cameras",
        cams_path.to_str().unwrap(),
        "--camera",
        "front",
        "--out",
        out.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = read_rgb(&out).unwrap();
    assert_eq!((img.width, img.height), (320, 240));
    // The background is black; the grey, lit sphere never is.
    let fg = img
        .pixels
        .iter()
        .filter(|p| p.iter().any(|&c| c > 0.0))
        .count() as f64;
    let f = cameras[1].fx;
    let expected = std::f64::consts::PI * r * r * f * f / (z * z);
    assert!(
        (fg / expected - 1.0).abs() < 0.03,
        "foreground {fg} px, expected {expected:.0}"
    );

    // By index, resized, and over a captured image.
    let small = dir.join("small.png");
    let o = vinecs(&[
        "render",
        "--mesh",
        mesh_path.to_str().unwrap(),
        "--cameras",
        cams_path.to_str().unwrap(),
        "--camera",
        "1",
        "--width",
        "160",
        "--overlay",
        out.to_str().unwrap(),
        "--out",
        small.to_str().unwrap(),
    ]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let img = read_rgb(&small).unwrap();
    assert_eq!((img.width, img.height), (160, 120));

    // Errors name what is wrong.
    let o = vinecs(&[
        "render",
        "--mesh",
        mesh_path.to_str().unwrap(),
        "--cameras",
        cams_path.to_str().unwrap(),
        "--camera",
        "nope",
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("nope") && err.contains("front"),
        "{err}"
    );
    let missing = dir.join("missing.ply");
    let o = vinecs(&[
        "render",
        "--mesh",
        missing.to_str().unwrap(),
        "--cameras",
        cams_path.to_str().unwrap(),
    ]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("missing.ply"), "{err}");
}

/// `render --error-to`: a sphere against itself is all the ramp's bottom colour; against
/// a smaller sphere (1 cm in) its vertices sit at half the scale's 2 cm top.
#[test]
fn render_error_to_colours_by_distance_to_the_truth() {
    let dir = scratch("sphere-error");
    let (mesh_path, truth_path) = (dir.join("sphere.ply"), dir.join("inner.ply"));
    write_ply(
        &mesh_path,
        &sphere(0.5, 32, 64),
        PlyFormat::BinaryLittleEndian,
    )
    .unwrap();
    write_ply(
        &truth_path,
        &sphere(0.49, 32, 64),
        PlyFormat::BinaryLittleEndian,
    )
    .unwrap();
    let camera = Camera::look_at(
        "front",
        160,
        120,
        0.5,
        DVec3::new(0.0, 0.0, 5.0),
        DVec3::ZERO,
        DVec3::Y,
    );
    let cams_path = dir.join("cameras.json");
    write_cameras_json(&cams_path, &[camera]).unwrap();
    let render_against = |truth: &std::path::Path, out: &str| {
        let out = dir.join(out);
        let o = vinecs(&[
            "render",
            "--mesh",
            mesh_path.to_str().unwrap(),
            "--cameras",
            cams_path.to_str().unwrap(),
            "--error-to",
            truth.to_str().unwrap(),
            "--error-max",
            "2",
            "--out",
            out.to_str().unwrap(),
        ]);
        assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
        read_rgb(&out).unwrap()
    };
    // The centre pixel faces the camera: lit colour ∝ the ramp's colour.
    let centre = |img: &vinecs_capture::image::RgbImage| {
        let (x, y) = (img.width / 2 - img.width / 8, img.height / 2);
        img.pixels[(y * img.width + x) as usize]
    };
    let same = render_against(&mesh_path, "same.png");
    let inner = render_against(&truth_path, "inner.png");
    assert!(same.height >= 480, "legible legend: {}", same.height);
    let ramp = vinecs_eval::error_colors(&[0.0, 1.0], 2.0);
    let hue = |c: [f32; 3]| {
        let s = c.iter().sum::<f32>().max(1e-6);
        [c[0] / s, c[1] / s, c[2] / s]
    };
    let close = |a: [f32; 3], b: [f32; 3]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 0.05);
    let (c0, c1) = (centre(&same), centre(&inner));
    assert!(close(hue(c0), hue(ramp[0])), "{c0:?} vs {:?}", ramp[0]);
    assert!(close(hue(c1), hue(ramp[1])), "{c1:?} vs {:?}", ramp[1]);
}
