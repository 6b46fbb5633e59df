//! Visibility rasterizer: exact coverage, watertightness, barycentrics, depth, clipping,
//! and agreement with a ray-cast reference.

mod common;

use common::{Rng, at_pixel, icosphere, pinhole, uv_sphere};
use glam::{DMat3, DVec3};
use proptest::prelude::*;
use vinecs_capture::Camera;
use vinecs_geometry::TriangleBvh;
use vinecs_raster::{
    NO_TRIANGLE, RasterOptions, Rasterization, boundary_vertices, coverage, outline_vertices,
    rasterize, rasterize_with,
};

/// Two triangles covering the pixel-coordinate rectangle `[u0, u1] × [v0, v1]` at depth 2.
fn square(
    camera: &Camera,
    u0: f64,
    v0: f64,
    u1: f64,
    v1: f64,
    flip: bool,
) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let p = vec![
        at_pixel(camera, u0, v0, 2.0),
        at_pixel(camera, u1, v0, 2.0),
        at_pixel(camera, u1, v1, 2.0),
        at_pixel(camera, u0, v1, 2.0),
    ];
    let t = if flip {
        vec![[0, 2, 1], [0, 3, 2]]
    } else {
        vec![[0, 1, 2], [0, 2, 3]]
    };
    (p, t)
}

/// Pixel centres `c + 0.5` with `lo <= c + 0.5 < hi`: the top-left rule's count.
fn centres(lo: f64, hi: f64) -> usize {
    (0..1000)
        .filter(|&c| lo <= c as f64 + 0.5 && (c as f64 + 0.5) < hi)
        .count()
}

/// Per-pixel number of triangles covering each pixel, each rasterized on its own.
fn coverage_counts(
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    opts: &RasterOptions,
) -> Vec<u32> {
    let mut counts = vec![0u32; (camera.width * camera.height) as usize];
    for t in triangles {
        let r = rasterize_with(camera, positions, std::slice::from_ref(t), opts);
        for (c, &id) in counts.iter_mut().zip(&r.triangle) {
            *c += (id != NO_TRIANGLE) as u32;
        }
    }
    counts
}

#[test]
fn square_on_pixel_boundaries_covers_its_area_exactly() {
    let cam = pinhole(64, 48, 50.0);
    for flip in [false, true] {
        let (p, t) = square(&cam, 10.0, 20.0, 50.0, 45.0, flip);
        let r = rasterize(&cam, &p, &t);
        assert_eq!(r.covered_count(), 40 * 25);
        assert_eq!(r.coverage().count(), 40 * 25);
        // Exactly the pixels of the rectangle.
        for y in 0..48 {
            for x in 0..64 {
                let inside = (10..50).contains(&x) && (20..45).contains(&y);
                assert_eq!(r.at(x, y).is_some(), inside, "pixel {x},{y}");
            }
        }
    }
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    /// Corners on the 1/256 grid (so centres may lie exactly on edges: the fill rule
    /// decides) and anywhere (off the grid): the count of pixel centres inside.
    #[test]
    fn subpixel_square_covers_the_centres_inside(
        a in 0u32..(40 * 256), b in 0u32..(30 * 256), w in 1u32..(20 * 256), h in 1u32..(15 * 256),
        flip: bool,
    ) {
        let cam = pinhole(64, 48, 80.0);
        let (u0, v0) = (a as f64 / 256.0, b as f64 / 256.0);
        let (u1, v1) = (u0 + w as f64 / 256.0, v0 + h as f64 / 256.0);
        let (p, t) = square(&cam, u0, v0, u1, v1, flip);
        let r = rasterize(&cam, &p, &t);
        prop_assert_eq!(r.covered_count(), centres(u0, u1) * centres(v0, v1));
    }

    #[test]
    fn off_grid_square_covers_the_centres_inside(
        u0 in 0.0f64..40.0, v0 in 0.0f64..30.0, w in 0.01f64..20.0, h in 0.01f64..15.0,
    ) {
        let (u1, v1) = (u0 + w, v0 + h);
        // Centres within snapping distance of an edge are decided by the snapped edge.
        let near = |x: f64| ((x - 0.5) - (x - 0.5).round()).abs() < 1.0 / 256.0;
        prop_assume!(![u0, v0, u1, v1].iter().any(|&x| near(x)));
        let cam = pinhole(64, 48, 80.0);
        let (p, t) = square(&cam, u0, v0, u1, v1, false);
        let r = rasterize(&cam, &p, &t);
        prop_assert_eq!(r.covered_count(), centres(u0, u1) * centres(v0, v1));
    }
}

#[test]
fn coverage_is_the_fraction_of_each_pixel_inside() {
    // A rectangle with edges inside pixels: each pixel's coverage by 8×8 samples is
    // its overlap with the rectangle to within 1/8 along each cut edge.
    let cam = pinhole(24, 16, 20.0);
    let (u0, v0, u1, v1) = (3.3, 2.75, 17.6, 11.1);
    let (p, t) = square(&cam, u0, v0, u1, v1, false);
    let c = coverage(&cam, &p, &t, 8);
    let overlap = |a: f64, b: f64, lo: f64, hi: f64| (b.min(hi) - a.max(lo)).max(0.0);
    for y in 0..16 {
        for x in 0..24 {
            let (xf, yf) = (x as f64, y as f64);
            let truth = overlap(xf, xf + 1.0, u0, u1) * overlap(yf, yf + 1.0, v0, v1);
            let got = c.get(x, y) as f64;
            assert!((got - truth).abs() <= 0.126, "({x},{y}): {got} vs {truth}");
        }
    }
    // Along each edge a pixel's count is off by at most half a sample row (1/16).
    let area: f64 = c.pixels.iter().map(|&a| a as f64).sum();
    let perimeter = 2.0 * (u1 - u0 + v1 - v0);
    assert!(
        (area - (u1 - u0) * (v1 - v0)).abs() < perimeter / 16.0,
        "{area}"
    );
    let one = coverage(&cam, &p, &t, 1);
    let mask = rasterize(&cam, &p, &t).coverage();
    assert_eq!(one.map(|a| a > 0.5), mask);
}

#[test]
fn random_fan_tiling_a_square_covers_every_centre_once() {
    let cam = pinhole(96, 96, 100.0);
    let mut rng = Rng(0x9e3779b97f4a7c15);
    for _ in 0..10 {
        let (lo, hi) = (rng.range(5.0, 20.0), rng.range(70.0, 90.0));
        // Boundary points: the corners plus random points along each side, in order.
        let mut boundary: Vec<(f64, f64)> = Vec::new();
        let corners = [(lo, lo), (hi, lo), (hi, hi), (lo, hi)];
        for s in 0..4 {
            let (a, b) = (corners[s], corners[(s + 1) % 4]);
            boundary.push(a);
            let mut ts: Vec<f64> = (0..rng.range(1.0, 6.0) as usize)
                .map(|_| rng.unit())
                .collect();
            ts.sort_by(f64::total_cmp);
            boundary.extend(
                ts.iter()
                    .map(|&t| (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t)),
            );
        }
        let centre = (rng.range(lo + 5.0, hi - 5.0), rng.range(lo + 5.0, hi - 5.0));
        let mut positions = vec![at_pixel(&cam, centre.0, centre.1, rng.range(1.0, 3.0))];
        positions.extend(
            boundary
                .iter()
                .map(|&(u, v)| at_pixel(&cam, u, v, rng.range(1.0, 3.0))),
        );
        let n = boundary.len() as u32;
        let triangles: Vec<[u32; 3]> = (0..n)
            .map(|i| {
                if i % 2 == 0 {
                    [0, 1 + i, 1 + (i + 1) % n]
                } else {
                    [0, 1 + (i + 1) % n, 1 + i]
                }
            })
            .collect();
        let counts = coverage_counts(&cam, &positions, &triangles, &RasterOptions::default());
        let margin = 0.01;
        for y in 0..96 {
            for x in 0..96 {
                let (cx, cy) = (x as f64 + 0.5, y as f64 + 0.5);
                let c = counts[y * 96 + x];
                assert!(c <= 1, "pixel {x},{y} covered {c} times");
                let inside =
                    cx > lo + margin && cx < hi - margin && cy > lo + margin && cy < hi - margin;
                let outside =
                    cx < lo - margin || cx > hi + margin || cy < lo - margin || cy > hi + margin;
                if inside {
                    assert_eq!(c, 1, "crack at pixel {x},{y}");
                }
                if outside {
                    assert_eq!(c, 0, "pixel {x},{y} outside covered");
                }
            }
        }
    }
}

/// A world→camera pose looking at the origin from distance `d` along a random direction.
fn random_view(rng: &mut Rng, w: u32, h: u32, d: f64) -> Camera {
    let dir = DVec3::new(
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
        rng.range(-1.0, 1.0),
    )
    .normalize();
    Camera::look_at(
        "random",
        w,
        h,
        0.8,
        dir * d,
        DVec3::new(0.01, 0.02, 0.0),
        DVec3::Y,
    )
}

#[test]
fn closed_icosphere_has_no_cracks_and_no_double_coverage() {
    let (p, t) = icosphere(3);
    let mut rng = Rng(42);
    for _ in 0..3 {
        let cam = random_view(&mut rng, 96, 80, 3.0);
        let full = rasterize(&cam, &p, &t);
        assert!(full.covered_count() > 1000);
        // Both windings: every covered pixel is covered by exactly one front and one back face.
        let both = coverage_counts(&cam, &p, &t, &RasterOptions::default());
        let culled = coverage_counts(
            &cam,
            &p,
            &t,
            &RasterOptions {
                cull_back_faces: true,
                ..Default::default()
            },
        );
        for i in 0..both.len() {
            let covered = full.triangle[i] != NO_TRIANGLE;
            assert_eq!(both[i], if covered { 2 } else { 0 }, "pixel {i}");
            assert_eq!(culled[i], covered as u32, "pixel {i}");
        }
    }
}

#[test]
fn barycentrics_interpolate_position_and_depth_exactly() {
    let cam = pinhole(80, 60, 70.0);
    // A steeply tilted triangle, corners at very different depths.
    let p = vec![
        at_pixel(&cam, 5.3, 4.1, 0.5),
        at_pixel(&cam, 75.2, 20.7, 4.0),
        at_pixel(&cam, 30.9, 57.6, 1.5),
    ];
    let r = rasterize(&cam, &p, &[[0, 1, 2]]);
    assert!(r.covered_count() > 1000);
    let mut max_px = 0.0f64;
    for y in 0..60 {
        for x in 0..80 {
            let Some(f) = r.at(x, y) else { continue };
            assert_eq!(f.triangle, 0);
            let b = f.barycentric.map(|v| v as f64);
            assert!((b.iter().sum::<f64>() - 1.0).abs() < 1e-6 && b.iter().all(|&v| v >= 0.0));
            let q: DVec3 = (0..3)
                .map(|k| DVec3::from(p[k].map(|c| c as f64)) * b[k])
                .sum();
            let proj = cam.project(q);
            max_px = max_px
                .max((proj.x - (x as f64 + 0.5)).abs())
                .max((proj.y - (y as f64 + 0.5)).abs());
            assert!(
                (proj.z - f.depth as f64).abs() < 1e-5 * proj.z,
                "depth {} vs {}",
                f.depth,
                proj.z
            );
        }
    }
    assert!(
        max_px < 1e-3,
        "interpolated point is {max_px} px off its pixel centre"
    );
    // Near each corner the weights approach that corner's unit vector.
    let corner = r.at(6, 5).unwrap();
    assert!(corner.barycentric[0] > 0.95, "{:?}", corner.barycentric);
}

#[test]
fn tilted_plane_depth_is_analytic() {
    let cam = pinhole(64, 64, 60.0);
    // Camera-space plane z = z0 + s x, spanning the whole view.
    let (z0, s) = (2.0f64, 0.6f64);
    let corner = |u: f64, v: f64| {
        let rx = (u - cam.cx) / cam.fx;
        let z = z0 / (1.0 - s * rx);
        at_pixel(&cam, u, v, z)
    };
    let p = vec![
        corner(-10.0, -10.0),
        corner(74.0, -10.0),
        corner(74.0, 74.0),
        corner(-10.0, 74.0),
    ];
    let r = rasterize(&cam, &p, &[[0, 1, 2], [0, 2, 3]]);
    assert_eq!(r.covered_count(), 64 * 64);
    for y in 0..64 {
        for x in 0..64 {
            let rx = (x as f64 + 0.5 - cam.cx) / cam.fx;
            let z = z0 / (1.0 - s * rx);
            let d = r.at(x, y).unwrap().depth as f64;
            assert!((d - z).abs() < 2e-6 * z, "pixel {x},{y}: {d} vs {z}");
        }
    }
}

/// A closed, non-convex mesh: a radially jittered icosphere plus a second sphere
/// passing through it.
fn random_closed_mesh(rng: &mut Rng) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let (mut p, mut t) = icosphere(3);
    for q in &mut p {
        let s = rng.range(0.85, 1.15) as f32;
        *q = q.map(|c| c * s);
    }
    let (p2, t2) = uv_sphere(12, 24, 0.5, [0.6, 0.3, 0.4]);
    let off = p.len() as u32;
    p.extend(p2);
    t.extend(t2.iter().map(|tri| tri.map(|i| i + off)));
    (p, t)
}

fn min3(b: [f32; 3]) -> f32 {
    b[0].min(b[1]).min(b[2])
}

fn check_against_ray_cast(
    raster: &Rasterization,
    cam: &Camera,
    p: &[[f32; 3]],
    t: &[[u32; 3]],
) -> usize {
    let bvh = TriangleBvh::new(p, t);
    let origin = cam.centre();
    let forward = cam.rotation.row(2);
    let eps = 2e-3;
    let mut edge_cases = 0;
    for y in 0..cam.height {
        for x in 0..cam.width {
            let dir = cam.ray_direction(x as f64 + 0.5, y as f64 + 0.5);
            let hit = bvh.ray_cast(
                origin.as_vec3().to_array(),
                dir.as_vec3().to_array(),
                1e3,
                |_| true,
            );
            let frag = raster.at(x, y);
            match (frag, hit) {
                (None, None) => {}
                (Some(f), None) => {
                    assert!(
                        min3(f.barycentric) < eps,
                        "pixel {x},{y}: raster covers, ray misses, {:?}",
                        f
                    );
                    edge_cases += 1;
                }
                (None, Some(h)) => {
                    assert!(
                        min3(h.barycentric) < eps,
                        "pixel {x},{y}: ray hits {:?}, raster misses",
                        h
                    );
                    edge_cases += 1;
                }
                (Some(f), Some(h)) => {
                    let z = h.t as f64 * dir.dot(forward);
                    if f.triangle == h.triangle {
                        assert!(
                            (f.depth as f64 - z).abs() < 1e-4 * z,
                            "pixel {x},{y}: depth {} vs {z}",
                            f.depth
                        );
                        for k in 0..3 {
                            assert!((f.barycentric[k] - h.barycentric[k]).abs() < 1e-3);
                        }
                    } else {
                        let tie = (f.depth as f64 - z).abs() < 1e-4 * z;
                        assert!(
                            tie || min3(f.barycentric) < eps || min3(h.barycentric) < eps,
                            "pixel {x},{y}: raster {:?} vs ray {:?} at {z}",
                            f,
                            h
                        );
                        edge_cases += 1;
                    }
                }
            }
        }
    }
    edge_cases
}

#[test]
fn matches_a_ray_cast_reference_on_a_random_closed_mesh() {
    let mut rng = Rng(7);
    for _ in 0..3 {
        let (p, t) = random_closed_mesh(&mut rng);
        let cam = random_view(&mut rng, 120, 90, 3.5);
        let r = rasterize(&cam, &p, &t);
        assert!(r.covered_count() > 2000);
        let edge_cases = check_against_ray_cast(&r, &cam, &p, &t);
        assert!(
            edge_cases < r.covered_count() / 50,
            "{edge_cases} edge cases"
        );
    }
}

#[test]
fn triangle_crossing_the_camera_plane_is_clipped_not_dropped() {
    let cam = pinhole(64, 64, 50.0);
    // One corner behind the camera, two in front: the visible part reaches the border.
    let p = vec![[-0.5f32, -0.4, 2.0], [0.6, -0.3, 1.5], [0.1, 0.5, -1.0]];
    let r = rasterize(&cam, &p, &[[0, 1, 2]]);
    assert!(r.covered_count() > 500, "{}", r.covered_count());
    let edge_cases = check_against_ray_cast(&r, &cam, &p, &[[0, 1, 2]]);
    assert!(edge_cases < 20, "{edge_cases}");
    // A corner between the eye and the near plane (about 110 px of area on screen).
    let p = vec![[0.0f32, 0.0, 0.0005], [1.0, -0.2, 3.0], [-0.8, 0.7, 2.0]];
    let r = rasterize(&cam, &p, &[[0, 1, 2]]);
    assert!(r.covered_count() > 80, "{}", r.covered_count());
    check_against_ray_cast(&r, &cam, &p, &[[0, 1, 2]]);
    // Entirely behind: nothing.
    let p = vec![[0.0f32, 0.0, -1.0], [1.0, 0.0, -2.0], [0.0, 1.0, -1.5]];
    assert_eq!(rasterize(&cam, &p, &[[0, 1, 2]]).covered_count(), 0);
}

#[test]
fn clipped_mesh_around_the_camera_is_crack_free() {
    // The camera sits inside a sphere: every triangle near the view edges is clipped
    // by the guard band or the near plane, and the image must still be covered fully.
    let (p, t) = icosphere(2);
    let mut rng = Rng(3);
    for _ in 0..3 {
        let dir = DVec3::new(
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
            rng.range(-1.0, 1.0),
        )
        .normalize();
        let cam = Camera::look_at(
            "in",
            64,
            48,
            2.5,
            DVec3::new(0.1, -0.05, 0.02),
            dir,
            DVec3::Y,
        );
        let counts = coverage_counts(&cam, &p, &t, &RasterOptions::default());
        assert!(
            counts.iter().all(|&c| c == 1),
            "{:?}",
            counts.iter().filter(|&&c| c != 1).count()
        );
    }
}

#[test]
fn back_face_culling_is_optional() {
    let cam = pinhole(32, 32, 30.0);
    // Counter-clockwise seen from the camera (normal towards it) in y-up world terms:
    // with y down on screen, its outward normal is −z.
    let p = vec![
        at_pixel(&cam, 4.0, 4.0, 2.0),
        at_pixel(&cam, 4.0, 28.0, 2.0),
        at_pixel(&cam, 28.0, 4.0, 2.0),
    ];
    let n = (DVec3::from(p[1].map(f64::from)) - DVec3::from(p[0].map(f64::from)))
        .cross(DVec3::from(p[2].map(f64::from)) - DVec3::from(p[0].map(f64::from)));
    let front = if n.z < 0.0 { [0, 1, 2] } else { [0, 2, 1] };
    let back = [front[0], front[2], front[1]];
    let cull = RasterOptions {
        cull_back_faces: true,
        ..Default::default()
    };
    assert!(rasterize_with(&cam, &p, &[front], &cull).covered_count() > 200);
    assert_eq!(rasterize_with(&cam, &p, &[back], &cull).covered_count(), 0);
    assert_eq!(
        rasterize(&cam, &p, &[back]).covered_count(),
        rasterize(&cam, &p, &[front]).covered_count()
    );
}

#[test]
fn depth_ties_go_to_the_lower_index_and_threads_do_not_matter() {
    let cam = pinhole(48, 48, 40.0);
    let p = vec![
        at_pixel(&cam, 2.0, 2.0, 2.0),
        at_pixel(&cam, 46.0, 3.0, 2.5),
        at_pixel(&cam, 20.0, 45.0, 1.8),
    ];
    let r = rasterize(&cam, &p, &[[0, 1, 2], [2, 0, 1], [0, 2, 1]]);
    assert!(r.covered_count() > 500);
    assert!(r.triangle.iter().all(|&t| t == 0 || t == NO_TRIANGLE));
    let (mp, mt) = random_closed_mesh(&mut Rng(11));
    let view = Camera::look_at(
        "v",
        100,
        80,
        0.9,
        DVec3::new(0.0, 1.0, 3.0),
        DVec3::ZERO,
        DVec3::Y,
    );
    let one = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    let three = rayon::ThreadPoolBuilder::new()
        .num_threads(3)
        .build()
        .unwrap();
    let a = one.install(|| rasterize(&view, &mp, &mt));
    let b = three.install(|| rasterize(&view, &mp, &mt));
    assert_eq!(a, b);
}

#[test]
fn empty_and_degenerate_input() {
    let cam = pinhole(16, 16, 10.0);
    assert_eq!(rasterize(&cam, &[], &[]).covered_count(), 0);
    let p = vec![[0.0f32, 0.0, 1.0], [0.1, 0.0, 1.0], [0.2, 0.0, 1.0]];
    assert_eq!(rasterize(&cam, &p, &[[0, 1, 2]]).covered_count(), 0);
    let r = rasterize(&cam, &p, &[[0, 1, 2]]);
    assert!(r.at(100, 0).is_none());
    let _ = DMat3::IDENTITY;
}

/// Times a 10K-triangle sphere into a 512×512 view. Run with
/// `RAYON_NUM_THREADS=1 cargo test -p vinecs-raster --release -- --ignored --nocapture`.
#[test]
#[ignore]
fn timing_10k_triangles_512() {
    let (p, t) = uv_sphere(51, 100, 0.5, [0.0; 3]);
    let cam = Camera::look_at(
        "t",
        512,
        512,
        0.7,
        DVec3::new(0.3, 0.4, 1.6),
        DVec3::ZERO,
        DVec3::Y,
    );
    let r = rasterize(&cam, &p, &t);
    let mut best = f64::INFINITY;
    for _ in 0..50 {
        let start = std::time::Instant::now();
        let r = rasterize(&cam, &p, &t);
        best = best.min(start.elapsed().as_secs_f64());
        std::hint::black_box(r);
    }
    println!(
        "rasterize: {} triangles, 512x512, {} px covered, {} threads: best {:.3} ms",
        t.len(),
        r.covered_count(),
        rayon::current_num_threads(),
        best * 1e3
    );
}

#[test]
#[ignore]
fn timing_breakdown() {
    let (p, t) = uv_sphere(51, 100, 0.5, [0.0; 3]);
    let cam = Camera::look_at(
        "t",
        512,
        512,
        0.7,
        DVec3::new(0.3, 0.4, 1.6),
        DVec3::ZERO,
        DVec3::Y,
    );
    let time = |f: &dyn Fn() -> Rasterization| {
        let mut best = f64::INFINITY;
        for _ in 0..50 {
            let s = std::time::Instant::now();
            std::hint::black_box(f());
            best = best.min(s.elapsed().as_secs_f64());
        }
        best * 1e3
    };
    let far: Vec<[f32; 3]> = p.iter().map(|q| [q[0] + 100.0, q[1], q[2]]).collect();
    let tiny: Vec<[f32; 3]> = p.iter().map(|q| q.map(|c| c * 0.01)).collect();
    println!("empty {:.3} ms", time(&|| rasterize(&cam, &p, &[])));
    println!("offscreen {:.3} ms", time(&|| rasterize(&cam, &far, &t)));
    println!("tiny {:.3} ms", time(&|| rasterize(&cam, &tiny, &t)));
    println!("full {:.3} ms", time(&|| rasterize(&cam, &p, &t)));
    let cull = RasterOptions {
        cull_back_faces: true,
        ..Default::default()
    };
    println!(
        "culled {:.3} ms",
        time(&|| rasterize_with(&cam, &p, &t, &cull))
    );
}

/// Process CPU time (user + system) in seconds, from /proc: unlike wall time it does
/// not count waiting for a core on a shared machine.
fn cpu_seconds() -> f64 {
    let stat = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let fields: Vec<&str> = stat
        .rsplit(')')
        .next()
        .unwrap_or("")
        .split_whitespace()
        .collect();
    let ticks = |i: usize| {
        fields
            .get(i)
            .and_then(|v| v.parse::<f64>().ok())
            .unwrap_or(0.0)
    };
    (ticks(11) + ticks(12)) / 100.0
}

/// Mean CPU time per call over many calls, with one worker thread: the one-core cost.
#[test]
#[ignore]
fn timing_cpu_one_core() {
    let (p, t) = uv_sphere(51, 100, 0.5, [0.0; 3]);
    let cam = Camera::look_at(
        "t",
        512,
        512,
        0.7,
        DVec3::new(0.3, 0.4, 1.6),
        DVec3::ZERO,
        DVec3::Y,
    );
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(1)
        .build()
        .unwrap();
    pool.install(|| {
        let n = 400;
        let c0 = cpu_seconds();
        let w0 = std::time::Instant::now();
        for _ in 0..n {
            std::hint::black_box(rasterize(&cam, &p, &t));
        }
        let cpu = (cpu_seconds() - c0) / n as f64;
        let wall = w0.elapsed().as_secs_f64() / n as f64;
        println!(
            "one core, rasterize: cpu {:.3} ms/call, wall {:.3} ms/call",
            cpu * 1e3,
            wall * 1e3
        );
        let mut reused = rasterize(&cam, &p, &t);
        let c0 = cpu_seconds();
        let w0 = std::time::Instant::now();
        for _ in 0..n {
            vinecs_raster::rasterize_into(&mut reused, &cam, &p, &t, &RasterOptions::default());
        }
        let cpu = (cpu_seconds() - c0) / n as f64;
        let wall = w0.elapsed().as_secs_f64() / n as f64;
        println!(
            "one core, rasterize_into: cpu {:.3} ms/call, wall {:.3} ms/call",
            cpu * 1e3,
            wall * 1e3
        );
    });
}

#[test]
fn outline_vertices_are_the_band_vertices_on_the_rim() {
    let (positions, triangles) = uv_sphere(48, 96, 1.0, [0.0, 0.0, 0.0]);
    let eye = DVec3::new(0.0, 0.0, -6.0);
    let camera = Camera::look_at("c", 120, 120, 0.5, eye, DVec3::ZERO, DVec3::Y);
    let raster = rasterize(&camera, &positions, &triangles);
    let band = boundary_vertices(&raster, &camera, &positions, &triangles);
    let outline = outline_vertices(&raster, &camera, &positions, &triangles);
    assert!(!outline.is_empty() && outline.len() < band.len());
    assert!(outline.iter().all(|i| band.contains(i)));
    // The view ray is tangent at the rim: an outline vertex's normal (its position) is
    // within about one mesh step (3.75°) of perpendicular to it; the band reaches a pixel
    // and more inside (the sphere is about 40 px across).
    let to_camera = |i: u32| {
        let n = DVec3::from_array(positions[i as usize].map(|c| c as f64));
        n.dot((eye - n).normalize()).abs()
    };
    let step = 1.5 * (std::f64::consts::TAU / 96.0).sin();
    assert!(outline.iter().all(|&i| to_camera(i) <= step), "{outline:?}");
    assert!(band.iter().any(|&i| to_camera(i) > step));
}
