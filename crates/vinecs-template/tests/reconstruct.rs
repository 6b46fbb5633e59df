//! Reconstructions of known shapes seen by known cameras, measured against the truth.

use glam::{DVec3, Vec3};
use vinecs_capture::Camera;
use vinecs_capture::image::Image;
use vinecs_geometry::isosurface::{ScalarGrid, marching_tetrahedra};
use vinecs_geometry::{Mesh, MeshTopology, TriangleBvh};
use vinecs_raster::{Albedo, Background, Shading, coverage, rasterize, render};
use vinecs_template::{TemplateOptions, View, reconstruct};

const CENTRE: [f64; 3] = [0.0, 1.0, 0.0];

/// A dome: a ring at the subject's height, a ring above looking down, two low views.
fn dome() -> Vec<Camera> {
    dome_with(
        &[(2.5, 1.0, 8, 0.0), (1.8, 2.6, 4, 0.4), (2.2, 0.2, 2, 1.0)],
        320,
        240,
    )
}

/// Rings of `(radius, height, count, phase)` looking at the centre.
fn dome_with(rings: &[(f64, f64, usize, f64)], width: u32, height: u32) -> Vec<Camera> {
    let target = DVec3::from_array(CENTRE);
    let mut cams = Vec::new();
    for &(radius, y, n, phase) in rings {
        for i in 0..n {
            let a = phase + i as f64 / n as f64 * std::f64::consts::TAU;
            let centre = DVec3::new(radius * a.sin(), y, radius * a.cos());
            cams.push(Camera::look_at(
                &format!("c{:02}", cams.len()),
                width,
                height,
                0.8,
                centre,
                target,
                DVec3::Y,
            ));
        }
    }
    cams
}

fn sdf_mesh(f: impl Fn(Vec3) -> f32 + Sync, half: f32, spacing: f32) -> Mesh {
    let n = (2.0 * half / spacing).ceil() as usize + 1;
    let c = Vec3::from_array(CENTRE.map(|v| v as f32));
    let origin = (c - Vec3::splat(half)).to_array();
    let grid = ScalarGrid::from_fn(origin, spacing, [n, n, n], |p| f(Vec3::from_array(p) - c));
    let mut mesh = marching_tetrahedra(&grid, 0.0);
    mesh.recompute_normals();
    mesh
}

fn views_of(mesh: &Mesh, colours: Option<&[[f32; 3]]>) -> Vec<View> {
    views_from(dome(), mesh, colours)
}

fn views_from(cameras: Vec<Camera>, mesh: &Mesh, colours: Option<&[[f32; 3]]>) -> Vec<View> {
    let flat = Shading {
        ambient: [1.0; 3],
        lights: vec![],
        shadows: false,
        shadow_map_size: 0,
    };
    cameras
        .into_iter()
        .map(|camera| {
            let mask = rasterize(&camera, &mesh.positions, &mesh.triangles).coverage();
            let image = colours.map(|c| {
                let normals = mesh.normals.clone().unwrap();
                render(
                    &camera,
                    &mesh.positions,
                    &mesh.triangles,
                    &normals,
                    Albedo::Vertex(c),
                    &flat,
                    &Background::Color([0.0, 0.6, 0.0]),
                )
                .color
            });
            View {
                camera,
                mask,
                coverage: None,
                image,
            }
        })
        .collect()
}

fn percentile(mut v: Vec<f32>, p: f64) -> f32 {
    v.sort_by(f32::total_cmp);
    v[((v.len() - 1) as f64 * p).round() as usize]
}

fn hull_only(resolution: usize, misses: usize) -> TemplateOptions {
    TemplateOptions {
        resolution,
        tolerated_misses: misses,
        target_vertices: usize::MAX,
        smoothing_iterations: 0,
        photo_consistency: false,
        ..TemplateOptions::default()
    }
}

#[test]
fn sphere_reconstructs_within_a_voxel() {
    let r = 0.3f32;
    let truth = sdf_mesh(|p| p.length() - r, 0.4, 0.005);
    let views = views_of(&truth, None);
    let t = reconstruct(&views, &hull_only(96, 0)).unwrap();
    assert!(MeshTopology::of(&t.mesh).is_closed_manifold());
    let c = Vec3::from_array(CENTRE.map(|v| v as f32));
    let err: Vec<f32> = t
        .mesh
        .positions
        .iter()
        .map(|p| ((Vec3::from_array(*p) - c).length() - r).abs())
        .collect();
    let voxel = t.report.voxel_size;
    let (p95, max) = (percentile(err.clone(), 0.95), percentile(err, 1.0));
    eprintln!("sphere: voxel {voxel:.4} m, p95 {p95:.4} m, max {max:.4} m");
    assert!(
        p95 < voxel && max < 2.0 * voxel,
        "p95 {p95} max {max} voxel {voxel}"
    );
    assert!(t.report.colours.fallback, "no images: grey fallback");
}

#[test]
fn partial_coverage_puts_the_hull_within_a_pixel() {
    // Coarse views (64×48: a pixel is about 1.6 cm at the sphere), so binary masks place
    // each edge only to half a pixel and the hull comes out thin; their coverage by 8×8
    // samples a pixel (an alpha matte) places it within the pixel.
    let r = 0.3f32;
    let truth = sdf_mesh(|p| p.length() - r, 0.4, 0.005);
    let cameras = dome_with(&[(2.5, 1.0, 8, 0.0), (1.8, 2.6, 4, 0.4)], 64, 48);
    let c = Vec3::from_array(CENTRE.map(|v| v as f32));
    let errors = |soft: bool| {
        let views: Vec<View> = cameras
            .iter()
            .map(|camera| {
                let coverage = coverage(camera, &truth.positions, &truth.triangles, 8);
                View {
                    camera: camera.clone(),
                    mask: coverage.map(|a| a > 0.5),
                    coverage: soft.then_some(coverage),
                    image: None,
                }
            })
            .collect();
        let t = reconstruct(&views, &hull_only(96, 0)).unwrap();
        assert!(MeshTopology::of(&t.mesh).is_closed_manifold());
        assert_eq!(t.report.subpixel_views, if soft { views.len() } else { 0 });
        let e: Vec<f32> = t
            .mesh
            .positions
            .iter()
            .map(|p| (Vec3::from_array(*p) - c).length() - r)
            .collect();
        let mean = |f: &dyn Fn(f32) -> f32| e.iter().map(|&x| f(x)).sum::<f32>() / e.len() as f32;
        (mean(&|x| x), mean(&|x| x.abs()))
    };
    let (hard_signed, hard_abs) = errors(false);
    let (soft_signed, soft_abs) = errors(true);
    eprintln!(
        "sphere at 64x48: binary masks signed {hard_signed:.4} |{hard_abs:.4}| m, \
         coverage signed {soft_signed:.4} |{soft_abs:.4}| m"
    );
    assert!(hard_signed < -0.003, "binary hull too thin: {hard_signed}");
    assert!(soft_abs < 0.5 * hard_abs, "{soft_abs} vs {hard_abs}");
    assert!(soft_signed.abs() < 0.002, "{soft_signed}");
}

#[test]
fn box_reconstructs_within_a_voxel_and_output_is_manifold() {
    // A visual hull equals a box only where some camera sees each face edge-on, and
    // perspective widens it by about size × depth / distance: distant cameras (near
    // orthographic) in rings level with the faces, aligned with the box, see its truth.
    let half = Vec3::new(0.2, 0.3, 0.15);
    let angle = 0.35f32;
    let rot = glam::Mat3::from_rotation_y(angle);
    let sdf = move |p: Vec3| {
        let q = (rot.transpose() * p).abs() - half;
        q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
    };
    let truth = sdf_mesh(sdf, 0.45, 0.004);
    let target = DVec3::from_array(CENTRE);
    let mut cameras = Vec::new();
    for (k, y) in [1.3, 0.7, 1.0, 1.15, 0.85].into_iter().enumerate() {
        for i in 0..8 {
            let a = angle as f64 + (i as f64 + 0.5 * (k % 2) as f64) * std::f64::consts::FRAC_PI_4;
            let centre = DVec3::new(20.0 * a.sin(), y, 20.0 * a.cos());
            cameras.push(Camera::look_at(
                &format!("c{k}{i}"),
                320,
                320,
                0.05,
                centre,
                target,
                DVec3::Y,
            ));
        }
    }
    let views = views_from(cameras, &truth, None);
    let options = TemplateOptions {
        target_vertices: 3000,
        smoothing_iterations: 0,
        ..hull_only(96, 0)
    };
    let t = reconstruct(&views, &options).unwrap();
    assert!(MeshTopology::of(&t.mesh).is_closed_manifold());
    assert!(t.mesh.vertex_count() <= 3060);
    let err: Vec<f32> = t
        .mesh
        .positions
        .iter()
        .map(|p| sdf(Vec3::from_array(*p) - Vec3::new(0.0, 1.0, 0.0)).abs())
        .collect();
    let voxel = t.report.voxel_size;
    let (p95, max) = (percentile(err.clone(), 0.95), percentile(err, 1.0));
    eprintln!("box: voxel {voxel:.4} m, p95 {p95:.4} m, max {max:.4} m");
    assert!(
        p95 < voxel && max < 2.0 * voxel,
        "p95 {p95} max {max} voxel {voxel}"
    );
}

#[test]
fn one_corrupt_mask_is_tolerated() {
    let r = 0.3f32;
    let truth = sdf_mesh(|p| p.length() - r, 0.4, 0.006);
    let mut views = views_of(&truth, None);
    // Camera 3's mask loses its left half.
    let m = &mut views[3].mask;
    *m = Image::from_fn(m.width, m.height, |x, y| x > m.width / 2 && m.get(x, y));
    let c = Vec3::from_array(CENTRE.map(|v| v as f32));
    let errors = |misses: usize| {
        let t = reconstruct(&views, &hull_only(64, misses)).unwrap();
        assert_eq!(t.report.misses_tolerated, misses, "the cut must be seen");
        let voxel = t.report.voxel_size;
        let err: Vec<f32> = t
            .mesh
            .positions
            .iter()
            .map(|p| ((Vec3::from_array(*p) - c).length() - r).abs() / voxel)
            .collect();
        (percentile(err.clone(), 0.95), percentile(err, 1.0))
    };
    // Up to one miss allowed: the masks cut the strict hull, so one is tolerated.
    let ((_, strict), (p95, tolerant)) = (errors(0), errors(1));
    eprintln!(
        "corrupt view: max error {strict:.1} voxels strict; tolerant p95 {p95:.2}, max {tolerant:.1} voxels"
    );
    assert!(
        strict > 5.0,
        "the corrupt view should cut the strict hull ({strict} voxels)"
    );
    assert!(
        p95 < 1.0 && tolerant < 4.0,
        "tolerating one view should undo it (p95 {p95}, max {tolerant} voxels)"
    );
}

#[test]
fn agreeing_masks_are_all_kept_and_one_extra_blob_is_left_to_its_view() {
    let r = 0.3f32;
    let truth = sdf_mesh(|p| p.length() - r, 0.4, 0.006);
    let c = Vec3::from_array(CENTRE.map(|v| v as f32));
    let hull = |views: &[View], adaptive: bool| {
        let options = TemplateOptions {
            adaptive_tolerance: adaptive,
            ..hull_only(64, 1)
        };
        let t = reconstruct(views, &options).unwrap();
        let voxel = t.report.voxel_size;
        let mean_out: f32 = t
            .mesh
            .positions
            .iter()
            .map(|p| ((Vec3::from_array(*p) - c).length() - r) / voxel)
            .sum::<f32>()
            / t.mesh.vertex_count() as f32;
        (t.report, mean_out)
    };
    let mut views = views_of(&truth, None);
    let (strict, strict_out) = hull(&views, true);
    let (always, always_out) = hull(&views, false);
    eprintln!(
        "agreeing masks: mean outward error {strict_out:.2} voxels adaptive, {always_out:.2} tolerating one; coverage {:?}",
        strict.mask_coverage
    );
    assert_eq!((strict.misses_tolerated, always.misses_tolerated), (0, 1));
    assert!(strict.mask_coverage.iter().all(|&f| f > 0.99));
    assert!(
        strict_out < always_out,
        "every view bounds the hull more tightly than all but one"
    );
    // A spurious blob in camera 2's mask cannot enter a hull the other views bound, so
    // only that view is left uncovered, and every view is still used.
    let m = &mut views[2].mask;
    let (cx, cy) = (m.width as i64 / 6, m.height as i64 / 6);
    *m = Image::from_fn(m.width, m.height, |x, y| {
        m.get(x, y) || ((x as i64 - cx).pow(2) + (y as i64 - cy).pow(2) < 100)
    });
    let (blob, blob_out) = hull(&views, true);
    let cut: Vec<usize> = (0..views.len())
        .filter(|&v| blob.mask_coverage[v] < 0.99)
        .collect();
    assert_eq!(cut, vec![2], "coverage {:?}", blob.mask_coverage);
    assert_eq!(blob.misses_tolerated, 0);
    assert!(
        (blob_out - strict_out).abs() < 0.05,
        "{blob_out} vs {strict_out}"
    );
}

fn checker(p: Vec3) -> [f32; 3] {
    let s = (p / 0.035).floor();
    if (s.x + s.y + s.z) as i64 % 2 == 0 {
        [0.9, 0.85, 0.2]
    } else {
        [0.1, 0.2, 0.7]
    }
}

/// A checkered 50 × 40 × 50 cm box with a box-shaped hollow of half extents `hollow`
/// centred on its top face, and its views from a dome that looks into the hollow.
fn checkered_box_with_hollow(hollow: Vec3) -> (Mesh, Vec<View>) {
    let box_sdf = |p: Vec3, half: Vec3| {
        let q = p.abs() - half;
        q.max(Vec3::ZERO).length() + q.max_element().min(0.0)
    };
    let sdf = |p: Vec3| {
        box_sdf(p, Vec3::new(0.25, 0.2, 0.25)).max(-box_sdf(p - Vec3::new(0.0, 0.2, 0.0), hollow))
    };
    let truth = sdf_mesh(sdf, 0.35, 0.004);
    let colours: Vec<[f32; 3]> = truth
        .positions
        .iter()
        .map(|p| checker(Vec3::from_array(*p)))
        .collect();
    let rings = [(2.0, 1.0, 8, 0.0), (1.2, 2.6, 6, 0.3), (0.6, 2.8, 3, 0.9)];
    let views = views_from(dome_with(&rings, 480, 360), &truth, Some(&colours));
    (truth, views)
}

#[test]
fn photo_consistency_recovers_a_concavity_silhouettes_cannot_see() {
    // A box with a deep well in its top face: no silhouette shows the well.
    let (truth, views) = checkered_box_with_hollow(Vec3::new(0.14, 0.14, 0.14));
    let bvh = TriangleBvh::new(&truth.positions, &truth.triangles);
    // Mean distance to the truth of the vertices over the well, and of the others.
    let errors = |carve: bool| {
        let options = TemplateOptions {
            photo_consistency: carve,
            carve_passes: 16,
            ..hull_only(64, 0)
        };
        let t = reconstruct(&views, &options).unwrap();
        assert!(MeshTopology::of(&t.mesh).is_closed_manifold());
        let d = bvh.distances(&t.mesh.positions);
        let (mut well, mut rest) = (Vec::new(), Vec::new());
        for (p, e) in t.mesh.positions.iter().zip(d) {
            let over_well = p[0].abs() < 0.12 && p[2].abs() < 0.12 && p[1] > 1.05;
            if over_well {
                well.push(e)
            } else {
                rest.push(e)
            }
        }
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
        (mean(&well), mean(&rest), t.report.carved_points)
    };
    let (well_hull, rest_hull, _) = errors(false);
    let (well_carved, rest_carved, carved) = errors(true);
    eprintln!(
        "well: error over the well {well_hull:.4} m hull, {well_carved:.4} m carved; elsewhere {rest_hull:.4} → {rest_carved:.4} m; {carved} points carved"
    );
    assert!(
        well_carved < 0.8 * well_hull,
        "carving should recover part of the well: {well_hull} → {well_carved}"
    );
    assert!(
        rest_carved < 1.1 * rest_hull,
        "carving must not eat the true surface: {rest_hull} → {rest_carved}"
    );
}

#[test]
fn vertex_colours_come_from_the_views() {
    let r = 0.3f32;
    let truth = sdf_mesh(|p| p.length() - r, 0.4, 0.005);
    let paint = |p: Vec3| {
        let d = (p - Vec3::new(0.0, 1.0, 0.0)).normalize();
        [0.5 + 0.4 * d.y, 0.5 + 0.4 * d.x, 0.5 - 0.4 * d.z]
    };
    let colours: Vec<[f32; 3]> = truth
        .positions
        .iter()
        .map(|p| paint(Vec3::from_array(*p)))
        .collect();
    let views = views_of(&truth, Some(&colours));
    let options = TemplateOptions {
        target_vertices: 2000,
        ..hull_only(80, 0)
    };
    let t = reconstruct(&views, &options).unwrap();
    assert!(!t.report.colours.fallback);
    let got = t.mesh.colors.as_ref().unwrap();
    let err: f32 = got
        .iter()
        .zip(&t.mesh.positions)
        .map(|(c, p)| {
            let want = paint(Vec3::from_array(*p));
            (0..3).map(|k| (c[k] - want[k]).abs()).sum::<f32>() / 3.0
        })
        .sum::<f32>()
        / got.len() as f32;
    eprintln!(
        "colour error {err:.4}, {} seen, {} filled",
        t.report.colours.seen_vertices, t.report.colours.filled_vertices
    );
    assert!(err < 0.03, "mean colour error {err}");
}

#[test]
fn bad_views_are_refused_clearly() {
    let truth = sdf_mesh(|p| p.length() - 0.3, 0.4, 0.01);
    let mut views = views_of(&truth, None);
    views[0].mask = Image::new(10, 10, false);
    let msg = reconstruct(&views, &hull_only(32, 0))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("camera c00") && msg.contains("10x10"), "{msg}");
    let mut views = views_of(&truth, None);
    for v in views.iter_mut().take(2) {
        v.mask = Image::new(v.camera.width, v.camera.height, false);
    }
    let msg = reconstruct(&views, &hull_only(32, 1))
        .unwrap_err()
        .to_string();
    assert!(msg.contains("2 of 14 masks are empty (c00, c01)"), "{msg}");
}

#[test]
fn normal_search_sinks_the_hull_into_a_textured_hollow() {
    // A box with a 3 cm deep hollow in its top face (no silhouette shows it), checkered.
    let (truth, views) = checkered_box_with_hollow(Vec3::new(0.13, 0.03, 0.13));
    let bvh = TriangleBvh::new(&truth.positions, &truth.triangles);
    let errors = |range: f32| {
        let options = TemplateOptions {
            normal_search_range: range,
            ..hull_only(64, 0)
        };
        let t = reconstruct(&views, &options).unwrap();
        assert!(MeshTopology::of(&t.mesh).is_closed_manifold());
        let d = bvh.distances(&t.mesh.positions);
        let (mut hollow, mut rest) = (Vec::new(), Vec::new());
        for (p, e) in t.mesh.positions.iter().zip(d) {
            let over = p[0].abs() < 0.1 && p[2].abs() < 0.1 && p[1] > 1.15;
            if over { hollow.push(e) } else { rest.push(e) }
        }
        let mean = |v: &[f32]| v.iter().sum::<f32>() / v.len().max(1) as f32;
        (mean(&hollow), mean(&rest), t.report.normal_search)
    };
    let (hollow_hull, rest_hull, off) = errors(0.0);
    assert_eq!(off.accepted, 0);
    let (hollow_searched, rest_searched, report) = errors(0.05);
    eprintln!(
        "hollow {hollow_hull:.4} → {hollow_searched:.4} m, elsewhere {rest_hull:.4} → {rest_searched:.4} m; {report:?}"
    );
    assert!(
        report.accepted > 0 && report.max_move <= 0.05 + 1e-6,
        "{report:?}"
    );
    assert!(
        hollow_searched < 0.85 * hollow_hull,
        "the search should sink into the hollow: {hollow_hull} → {hollow_searched}"
    );
    assert!(
        rest_searched < 1.1 * rest_hull + 5e-4,
        "the search must not eat the true surface: {rest_hull} → {rest_searched}"
    );
}

/// The grid value nearest to a world point.
fn value_near(field: &vinecs_template::HullField, p: Vec3) -> f32 {
    let g = &field.grid;
    let ijk = [0, 1, 2].map(|k| ((p[k] - g.origin[k]) / g.spacing).round() as usize);
    g.values[g.index(ijk[0], ijk[1], ijk[2])]
}

/// Two balls one behind the other, seen only from in front and behind within 0.35 rad:
/// no view sees the gap between them, so the hull fills it. In a second frame the back
/// ball stands 0.5 m aside, and the points are posed by a blend across the gap, as
/// skinning with weights interpolated between two bones would: that frame's views see
/// the gap, and the posed carving opens it without touching either ball, but not when
/// its tolerance covers every view, and not when its inset exceeds the gap's distance.
#[test]
fn posed_carving_opens_a_gap_the_canonical_views_cannot_see() {
    let (r, z, shift) = (0.15f32, 0.2f32, 0.5f32);
    let balls = |dx: f32| {
        sdf_mesh(
            move |p| {
                let a = (p - Vec3::new(0.0, 0.0, -z)).length() - r;
                let b = (p - Vec3::new(dx, 0.0, z)).length() - r;
                a.min(b)
            },
            0.75,
            0.01,
        )
    };
    let cameras = dome_with(
        &[
            (2.5, 1.0, 2, 0.0),
            (2.5, 1.0, 2, 0.35),
            (2.5, 1.0, 2, -0.35),
        ],
        320,
        240,
    );
    let canonical = views_from(cameras.clone(), &balls(0.0), None);
    let moved = views_from(cameras, &balls(shift), None);
    let c = Vec3::from_array(CENTRE.map(|v| v as f32));
    let pose = |p: &[f32; 3]| {
        let w = ((p[2] - c.z + 0.05) / 0.1).clamp(0.0, 1.0);
        [p[0] + shift * w, p[1], p[2]]
    };
    let carve = |tolerated: usize, inset: f32| {
        let mut field = vinecs_template::silhouette_field(&canonical, 96, 0).unwrap();
        let mut carving = vinecs_template::PosedCarving::new(&field, tolerated, inset);
        let posed: Vec<[f32; 3]> = carving.points(&field).iter().map(pose).collect();
        carving.add_frame(&moved, &posed, 1);
        assert_eq!(carving.observations(), moved.len());
        let before = field.clone();
        let carved = carving.apply(&mut field);
        (before, field, carved)
    };
    let (hull, carved_field, carved) = carve(0, 1.0);
    let gap = c;
    assert!(value_near(&hull, gap) < 0.0, "the hull fills the gap");
    assert!(
        value_near(&carved_field, gap) > 0.0,
        "the carving opened the gap"
    );
    // Every grid point well inside a ball is kept, and every point the carving changed
    // lies between the balls or outside them.
    let voxel = hull.grid.spacing;
    let [nx, ny, _] = hull.grid.dims;
    let (mut kept, mut opened) = (0, 0);
    for (idx, (&a, &b)) in hull
        .grid
        .values
        .iter()
        .zip(&carved_field.grid.values)
        .enumerate()
    {
        let p = Vec3::from_array(hull.grid.point(idx % nx, (idx / nx) % ny, idx / (nx * ny))) - c;
        let in_ball = (p - Vec3::new(0.0, 0.0, -z))
            .length()
            .min((p - Vec3::new(0.0, 0.0, z)).length());
        if in_ball < r - 2.0 * voxel {
            assert!(b < 0.0, "a point inside a ball was carved at {p}");
            kept += 1;
        }
        if a < 0.0 && b >= 0.0 {
            assert!(in_ball > r - 2.0 * voxel, "carved inside a ball at {p}");
            opened += usize::from(p.z.abs() < 0.04 && p.x.abs() < 0.05 && p.y.abs() < 0.05);
        }
    }
    eprintln!(
        "posed carving: {carved} points carved, {opened} of them in the gap's core, {kept} ball points kept"
    );
    assert!(kept > 1000 && opened > 20, "kept {kept}, opened {opened}");
    // Tolerating all of the frame's views, or an inset beyond the gap's 15 pixels, carves nothing.
    assert_eq!(carve(moved.len(), 1.0).2, 0);
    assert_eq!(carve(0, 50.0).2, 0);
}
