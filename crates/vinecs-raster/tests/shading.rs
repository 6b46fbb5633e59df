//! Boundary vertices, shading, shadows, labels and overlays.

mod common;

use common::{cuboid, pinhole, radial_normals, uv_sphere};
use glam::DVec3;
use vinecs_capture::Camera;
use vinecs_capture::image::{Mask, RgbImage, linear_to_srgb, srgb_to_linear};
use vinecs_geometry::TexCoords;
use vinecs_raster::{
    Albedo, Background, DirectionalLight, Shading, boundary_vertices, overlay, rasterize, render,
    render_labels,
};

#[test]
fn boundary_vertices_of_a_sphere_are_its_rim() {
    let centre = [0.1f32, -0.05, 0.0];
    let (p, t) = uv_sphere(60, 120, 0.5, centre);
    let cam = Camera::look_at(
        "b",
        400,
        300,
        0.9,
        DVec3::new(0.6, 0.8, 2.6),
        DVec3::from(centre.map(f64::from)),
        DVec3::Y,
    );
    let raster = rasterize(&cam, &p, &t);
    let rim = boundary_vertices(&raster, &cam, &p, &t);
    assert!(rim.len() > 60, "{} boundary vertices", rim.len());
    let eye = cam.centre();
    let c = DVec3::from(centre.map(f64::from));
    let mut sectors = [false; 16];
    let pc = cam.project(c);
    for &i in &rim {
        let q = DVec3::from(p[i as usize].map(f64::from));
        let n = (q - c).normalize();
        let v = (eye - q).normalize();
        // Nearly tangent view rays (the sphere is ~75 px in radius: within ~2 px of the
        // silhouette |n·v| < 0.25), and never a vertex of the far side: at most about two
        // tessellation steps (3° each) behind the geometric rim, where the vertices of the
        // polygonal silhouette lie (their pixel may be uncovered by a hair).
        assert!(n.dot(v).abs() < 0.3, "vertex {i}: n·v = {}", n.dot(v));
        assert!(
            n.dot(v) > -0.12,
            "vertex {i} on the far side: n·v = {}",
            n.dot(v)
        );
        let pq = cam.project(q);
        let a = (pq.y - pc.y).atan2(pq.x - pc.x);
        sectors[(((a + std::f64::consts::PI) / (2.0 * std::f64::consts::PI) * 16.0) as usize)
            .min(15)] = true;
    }
    assert!(
        sectors.iter().all(|&s| s),
        "the rim is found all around: {sectors:?}"
    );
}

#[test]
fn occluded_vertices_are_not_boundary() {
    // A small sphere hidden right behind a big one: none of its vertices count.
    let (mut p, mut t) = uv_sphere(30, 60, 0.5, [0.0, 0.0, 0.0]);
    let (p2, t2) = uv_sphere(10, 20, 0.2, [0.0, 0.0, -1.0]);
    let off = p.len() as u32;
    p.extend(p2);
    t.extend(t2.iter().map(|x| x.map(|i| i + off)));
    let cam = Camera::look_at(
        "o",
        120,
        120,
        0.8,
        DVec3::new(0.0, 0.0, 3.0),
        DVec3::ZERO,
        DVec3::Y,
    );
    let raster = rasterize(&cam, &p, &t);
    let rim = boundary_vertices(&raster, &cam, &p, &t);
    assert!(!rim.is_empty());
    assert!(
        rim.iter().all(|&i| i < off),
        "a hidden vertex is on the boundary"
    );
}

fn lit_plane(
    albedo: [f32; 3],
    ambient: f32,
    light: [f32; 3],
    n: DVec3,
) -> (Camera, Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let _ = (albedo, ambient, light);
    let cam = pinhole(48, 48, 40.0);
    // A plane through (0, 0, 2) with normal n (towards the camera), covering the view.
    let (u, v) = (n.any_orthonormal_pair().0, n.any_orthonormal_pair().1);
    let o = DVec3::new(0.0, 0.0, 2.0);
    let corner = |a: f64, b: f64| (o + u * a + v * b).as_vec3().to_array();
    let p = vec![
        corner(-5.0, -5.0),
        corner(5.0, -5.0),
        corner(5.0, 5.0),
        corner(-5.0, 5.0),
    ];
    (cam, p, vec![[0, 1, 2], [0, 2, 3]])
}

#[test]
fn lambert_plane_matches_the_analytic_intensity() {
    let n = DVec3::new(0.2, -0.3, -1.0).normalize();
    let albedo = [0.8f32, 0.5, 0.3];
    let ambient = 0.15f32;
    let (cam, p, t) = lit_plane(albedo, ambient, [0.0; 3], n);
    let dir = DVec3::new(0.5, -0.6, -0.8).normalize();
    let light = DirectionalLight {
        direction: dir.as_vec3().to_array(),
        color: [0.9, 0.8, 0.7],
    };
    let shading = Shading {
        ambient: [ambient; 3],
        lights: vec![light],
        shadows: false,
        shadow_map_size: 64,
    };
    let normals = vec![n.as_vec3().to_array(); 4];
    for albedo_kind in 0..2 {
        let colors = vec![albedo; 4];
        let a = if albedo_kind == 0 {
            Albedo::Constant(albedo)
        } else {
            Albedo::Vertex(&colors)
        };
        let out = render(
            &cam,
            &p,
            &t,
            &normals,
            a,
            &shading,
            &Background::Color([0.0; 3]),
        );
        assert_eq!(out.raster.covered_count(), 48 * 48);
        let cos = n.dot(dir) as f32;
        assert!(cos > 0.3);
        let expected: [f32; 3] = std::array::from_fn(|j| {
            linear_to_srgb(srgb_to_linear(albedo[j]) * (ambient + light.color[j] * cos))
        });
        for px in &out.color.pixels {
            for j in 0..3 {
                assert!((px[j] - expected[j]).abs() < 1e-4, "{px:?} vs {expected:?}");
            }
        }
    }
    // Flat normals (empty slice) give the same picture for a plane; a plane seen from
    // behind is lit as its front (two-sided).
    let flat = render(
        &cam,
        &p,
        &t,
        &[],
        Albedo::Constant(albedo),
        &shading,
        &Background::Color([0.0; 3]),
    );
    let flipped: Vec<[u32; 3]> = t.iter().map(|x| [x[0], x[2], x[1]]).collect();
    let back = render(
        &cam,
        &p,
        &flipped,
        &[],
        Albedo::Constant(albedo),
        &shading,
        &Background::Color([0.0; 3]),
    );
    assert_eq!(flat.color, back.color);
}

#[test]
fn texture_lookup_flips_v_like_obj() {
    let cam = pinhole(32, 32, 30.0);
    let n = DVec3::new(0.0, 0.0, -1.0);
    let (_, _, _) = lit_plane([1.0; 3], 1.0, [0.0; 3], n);
    let s = 2.0 / 30.0 * 16.0;
    // A quad exactly filling the view at depth 2, corner order top-left, top-right,
    // bottom-right, bottom-left on screen.
    let p = vec![
        [-s as f32, -s as f32, 2.0],
        [s as f32, -s as f32, 2.0],
        [s as f32, s as f32, 2.0],
        [-s as f32, s as f32, 2.0],
    ];
    let t = vec![[0, 1, 2], [0, 2, 3]];
    // Texture: top half red, bottom half blue.
    let tex = RgbImage::from_fn(8, 8, |_, y| {
        if y < 4 {
            [1.0, 0.0, 0.0]
        } else {
            [0.0, 0.0, 1.0]
        }
    });
    // The screen top maps to v = 1 (top of the image in OBJ convention).
    let uvs = TexCoords {
        coords: vec![[0.0, 1.0], [1.0, 1.0], [1.0, 0.0], [0.0, 0.0]],
        triangles: t.clone(),
    };
    let shading = Shading {
        ambient: [1.0; 3],
        lights: vec![],
        shadows: false,
        shadow_map_size: 16,
    };
    let out = render(
        &cam,
        &p,
        &t,
        &[],
        Albedo::Texture {
            image: &tex,
            uvs: &uvs,
        },
        &shading,
        &Background::Color([0.0; 3]),
    );
    let top = out.color.get(16, 3);
    let bottom = out.color.get(16, 28);
    assert!(top[0] > 0.99 && top[2] < 0.01, "{top:?}");
    assert!(bottom[2] > 0.99 && bottom[0] < 0.01, "{bottom:?}");
}

#[test]
fn a_box_above_a_plane_casts_a_shadow_where_expected() {
    // Ground y = 0 (normal +y), a box 0.5..1.0 above it, light along (1, 1, 0): the box's
    // shadow falls on x ∈ [-1.25, -0.25], z ∈ [-0.25, 0.25].
    let mut p = vec![
        [-2.0f32, 0.0, -2.0],
        [2.0, 0.0, -2.0],
        [2.0, 0.0, 2.0],
        [-2.0, 0.0, 2.0],
    ];
    let mut t: Vec<[u32; 3]> = vec![[0, 2, 1], [0, 3, 2]];
    let (bp, bt) = cuboid([-0.25, 0.5, -0.25], [0.25, 1.0, 0.25]);
    p.extend(bp);
    t.extend(bt.iter().map(|x| x.map(|i| i + 4)));
    let cam = Camera::look_at(
        "s",
        200,
        150,
        1.2,
        DVec3::new(0.5, 3.5, 3.0),
        DVec3::new(-0.5, 0.0, 0.0),
        DVec3::Y,
    );
    let shading = Shading {
        ambient: [0.2; 3],
        lights: vec![DirectionalLight {
            direction: [1.0, 1.0, 0.0],
            color: [0.8; 3],
        }],
        shadows: true,
        shadow_map_size: 512,
    };
    let grey = [0.6f32; 3];
    let out = render(
        &cam,
        &p,
        &t,
        &[],
        Albedo::Constant(grey),
        &shading,
        &Background::Color([0.0; 3]),
    );
    let lit = linear_to_srgb(srgb_to_linear(0.6) * (0.2 + 0.8 * std::f32::consts::FRAC_1_SQRT_2));
    let dark = linear_to_srgb(srgb_to_linear(0.6) * 0.2);
    let (mut n_shadow, mut n_lit) = (0, 0);
    for y in 0..150 {
        for x in 0..200 {
            let Some(f) = out.raster.at(x, y) else {
                continue;
            };
            if f.triangle >= 2 {
                continue;
            }
            let tri = t[f.triangle as usize];
            let q: [f32; 3] = std::array::from_fn(|k| {
                (0..3)
                    .map(|c| f.barycentric[c] * p[tri[c] as usize][k])
                    .sum()
            });
            let (qx, qz) = (q[0], q[2]);
            let margin = 0.05;
            let inside = qx > -1.25 + margin && qx < -0.25 - margin && qz.abs() < 0.25 - margin;
            let outside = qx < -1.25 - margin || qx > -0.25 + margin || qz.abs() > 0.25 + margin;
            let v = out.color.get(x, y)[0];
            if inside {
                assert!(
                    (v - dark).abs() < 1e-3,
                    "pixel {x},{y} at {q:?} should be in shadow: {v} vs {dark}"
                );
                n_shadow += 1;
            } else if outside {
                assert!(
                    (v - lit).abs() < 1e-3,
                    "pixel {x},{y} at {q:?} should be lit: {v} vs {lit}"
                );
                n_lit += 1;
            }
        }
    }
    assert!(
        n_shadow > 200 && n_lit > 2000,
        "{n_shadow} shadowed, {n_lit} lit ground pixels"
    );
    // Without shadows the same pixels are all lit.
    let no_shadow = render(
        &cam,
        &p,
        &t,
        &[],
        Albedo::Constant(grey),
        &Shading {
            shadows: false,
            ..shading.clone()
        },
        &Background::Color([0.0; 3]),
    );
    let ground_dark = (0..150u32)
        .flat_map(|y| (0..200u32).map(move |x| (x, y)))
        .filter(|&(x, y)| no_shadow.raster.at(x, y).is_some_and(|f| f.triangle < 2))
        .filter(|&(x, y)| (no_shadow.color.get(x, y)[0] - dark).abs() < 1e-3)
        .count();
    assert_eq!(ground_dark, 0);
}

#[test]
fn sphere_background_and_normals() {
    let (p, t) = uv_sphere(20, 40, 0.5, [0.0; 3]);
    let n = radial_normals(&p, [0.0; 3]);
    let cam = Camera::look_at(
        "r",
        64,
        64,
        0.8,
        DVec3::new(0.0, 0.0, 3.0),
        DVec3::ZERO,
        DVec3::Y,
    );
    let bg = RgbImage::from_fn(32, 32, |x, _| [x as f32 / 31.0, 0.0, 0.0]);
    let out = render(
        &cam,
        &p,
        &t,
        &n,
        Albedo::Constant([0.5; 3]),
        &Shading::studio(&cam),
        &Background::Image(&bg),
    );
    assert_eq!(out.color.get(0, 0), out.color.get(0, 63));
    assert!(out.color.get(63, 0)[0] > 0.9 && out.color.get(0, 0)[0] < 0.1);
    let centre = out.color.get(32, 32);
    assert!(centre[0] > 0.2 && centre[0] == centre[1], "{centre:?}");
}

#[test]
fn labels_take_the_nearest_corner() {
    let cam = pinhole(40, 40, 30.0);
    let s = 2.0 / 30.0 * 20.0;
    let p = vec![
        [-s as f32, -s as f32, 2.0],
        [s as f32, -s as f32, 2.0],
        [s as f32, s as f32, 2.0],
        [-s as f32, s as f32, 2.0],
    ];
    let t = vec![[0, 1, 2], [0, 2, 3]];
    let img = render_labels(&cam, &p, &t, &[1, 2, 3, 4], 255);
    assert_eq!(
        (
            img.get(1, 1),
            img.get(38, 1),
            img.get(38, 38),
            img.get(1, 38)
        ),
        (1, 2, 3, 4)
    );
    let half = render_labels(&cam, &p[..3], &t[..1], &[7, 7, 7], 9);
    assert_eq!(half.get(1, 38), 9);
}

#[test]
fn overlay_blends_inside_the_mask() {
    let base = RgbImage::new(4, 2, [0.0; 3]);
    let over = RgbImage::new(4, 2, [1.0; 3]);
    let mask = Mask::from_fn(4, 2, |x, _| x < 2);
    let out = overlay(&base, &over, &mask, 0.25);
    assert_eq!(out.get(0, 1), [0.25; 3]);
    assert_eq!(out.get(3, 0), [0.0; 3]);
}
