//! The shared development capture `anny_cmu0101` (Blender renders of a body driven by
//! a CMU clip, OpenCV-convention cameras, ground truth per frame): its cameras put the
//! ground truth inside the masks, and it imports with no hand-written file.

mod common;

use std::path::Path;
use std::time::Instant;
use vinecs_capture::calibration::read_cameras;
use vinecs_capture::image::{Coverage, Image, Mask, read_mask, read_rgb};
use vinecs_capture::{Camera, FrameRange, Manifest};
use vinecs_geometry::glam::DVec3;
use vinecs_geometry::{Mesh, read_ply};
use vinecs_import::check::{CheckOptions, check_capture};
use vinecs_import::foreground::{MixSpace, soft_edges};
use vinecs_import::{self as import, ImportOptions, write_capture};
use vinecs_skeleton::bvh::read_bvh;

/// Coverage of the projected triangles at pixel centres `(x + 0.5, y + 0.5)`, with the
/// projection shifted by `(dx, dy)` pixels.
fn coverage(cam: &Camera, mesh: &Mesh, dx: f64, dy: f64) -> Mask {
    let uv: Vec<(f64, f64)> = mesh
        .positions
        .iter()
        .map(|p| {
            let q = cam.project(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            (q.x + dx, q.y + dy)
        })
        .collect();
    let mut mask = Mask::new(cam.width, cam.height, false);
    for t in &mesh.triangles {
        let [a, b, c] = t.map(|i| uv[i as usize]);
        let area = (b.0 - a.0) * (c.1 - a.1) - (b.1 - a.1) * (c.0 - a.0);
        if area.abs() < 1e-12 {
            continue;
        }
        let lo_x = a.0.min(b.0).min(c.0).floor().max(0.0) as u32;
        let hi_x = (a.0.max(b.0).max(c.0).ceil().max(0.0) as u32).min(cam.width);
        let lo_y = a.1.min(b.1).min(c.1).floor().max(0.0) as u32;
        let hi_y = (a.1.max(b.1).max(c.1).ceil().max(0.0) as u32).min(cam.height);
        for y in lo_y..hi_y {
            for x in lo_x..hi_x {
                let (px, py) = (x as f64 + 0.5, y as f64 + 0.5);
                let edge = |p: (f64, f64), q: (f64, f64)| {
                    ((q.0 - p.0) * (py - p.1) - (q.1 - p.1) * (px - p.0)) * area.signum()
                };
                if edge(a, b) >= 0.0 && edge(b, c) >= 0.0 && edge(c, a) >= 0.0 {
                    mask.set(x, y, true);
                }
            }
        }
    }
    mask
}

#[test]
fn anny_cameras_put_the_ground_truth_inside_the_masks() {
    let Some(root) = common::shared_data("anny_cmu0101") else {
        return;
    };
    let cams = read_cameras(&root.join("cameras.json")).unwrap();
    assert_eq!(cams.len(), 8);
    // K says cx = 159.5 with pixel (0, 0) at the top-left pixel's centre: 160 for vinecs.
    assert!(
        cams.iter()
            .all(|c| c.cx == 160.0 && c.cy == 120.0 && (c.width, c.height) == (320, 240))
    );
    let mesh = read_ply(&root.join("gt/000001.ply")).unwrap();
    let (mut inside, mut total) = (0usize, 0usize);
    let mut iou = [[0.0f64; 3]; 3];
    for cam in &cams {
        let mask = read_mask(&root.join(format!("masks/{}/000001.png", cam.name))).unwrap();
        for p in &mesh.positions {
            let q = cam.project(DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            total += 1;
            if q.z > 0.0 && cam.contains_pixel(q.x, q.y) && mask.get(q.x as u32, q.y as u32) {
                inside += 1;
            }
        }
        for (i, dy) in [-0.5, 0.0, 0.5].into_iter().enumerate() {
            for (j, dx) in [-0.5, 0.0, 0.5].into_iter().enumerate() {
                iou[i][j] += coverage(cam, &mesh, dx, dy).iou(&mask) / cams.len() as f64;
            }
        }
    }
    let fraction = inside as f64 / total as f64;
    eprintln!(
        "anny frame 1: {:.2} % of GT vertices inside the masks; mean IoU by half-pixel shift (rows dy, cols dx): {iou:?}",
        100.0 * fraction
    );
    assert!(fraction >= 0.90, "only {:.2} % inside", 100.0 * fraction);
    // Zero shift fits best: the +0.5 px principal-point conversion is right.
    let best = (0..9)
        .max_by(|&a, &b| iou[a / 3][a % 3].total_cmp(&iou[b / 3][b % 3]))
        .unwrap();
    assert_eq!(best, 4, "{iou:?}");
    assert!(iou[1][1] > 0.93, "{iou:?}");
}

/// Each pixel's coverage by `mesh`, from `s × s` sample points a pixel (the camera made
/// `s` times finer, [`coverage`] at its pixel centres).
fn supersampled(cam: &Camera, mesh: &Mesh, s: u32) -> Coverage {
    let fine = coverage(&cam.resized(cam.width * s, cam.height * s), mesh, 0.0, 0.0);
    Image::from_fn(cam.width, cam.height, |x, y| {
        let n: u32 = (0..s * s)
            .map(|k| fine.get(x * s + k % s, y * s + k / s) as u32)
            .sum();
        n as f32 / (s * s) as f32
    })
}

/// The renders are anti-aliased over black and the masks binary (alpha ≥ ½): the edges
/// that `soft_edges` reads from the images (mixed on the sRGB values, as this capture was
/// composited) are nearer the true template's coverage (8×8 samples a pixel, canonical
/// frame) than the binary masks are, on every camera, and by 15 % over all of them
/// (measured: 0.119 against 0.149 mean absolute error over the edge pixels).
#[test]
fn anny_soft_edges_are_nearer_the_true_coverage_than_the_masks() {
    let Some(root) = common::shared_data("anny_cmu0101") else {
        return;
    };
    let cams = read_cameras(&root.join("cameras.json")).unwrap();
    let mesh = read_ply(&root.join("gt/000000.ply")).unwrap();
    let (mut all_soft, mut all_binary) = (0.0, 0.0);
    for cam in &cams {
        let mask = read_mask(&root.join(format!("masks/{}/000000.png", cam.name))).unwrap();
        let image = read_rgb(&root.join(format!("images/{}/000000.png", cam.name))).unwrap();
        let black = Image::new(cam.width, cam.height, [0.0; 3]);
        let soft = soft_edges(&mask, &image, &black, MixSpace::Srgb);
        let truth = supersampled(cam, &mesh, 8);
        let (mut e_soft, mut e_binary, mut n) = (0.0f64, 0.0f64, 0usize);
        for ((&t, &m), &a) in truth.pixels.iter().zip(&mask.pixels).zip(&soft.pixels) {
            if a > 0.0 && a < 1.0 || t > 0.0 && t < 1.0 {
                e_soft += (a - t).abs() as f64;
                e_binary += (m as u8 as f32 - t).abs() as f64;
                n += 1;
            }
        }
        let (e_soft, e_binary) = (e_soft / n as f64, e_binary / n as f64);
        eprintln!(
            "{}: mean |coverage error| soft {e_soft:.3}, binary {e_binary:.3} over {n} edge pixels",
            cam.name
        );
        assert!(e_soft < e_binary, "{}: {e_soft} vs {e_binary}", cam.name);
        all_soft += e_soft / cams.len() as f64;
        all_binary += e_binary / cams.len() as f64;
    }
    eprintln!("mean over the cameras: soft {all_soft:.3}, binary {all_binary:.3}");
    assert!(all_soft < 0.85 * all_binary, "{all_soft} vs {all_binary}");
}

fn check_subset_link(capture: &Path, imported: &str, source: &Path) {
    let link = std::fs::canonicalize(capture.join(imported)).unwrap();
    assert_eq!(link, std::fs::canonicalize(source).unwrap(), "{imported}");
}

#[test]
fn anny_imports_with_no_hand_written_files() {
    let Some(root) = common::shared_data("anny_cmu0101") else {
        return;
    };
    let out = common::temp_dir("anny-import");
    let started = Instant::now();
    let source = import::folder(&root).unwrap();
    assert!(
        source.splits.is_some() && source.truth.len() == 161 && source.truth_template.is_some()
    );
    let report = write_capture(&source, &out, &ImportOptions::default()).unwrap();
    eprintln!(
        "anny import: {:.2} s, {report:?}",
        started.elapsed().as_secs_f64()
    );
    assert_eq!((report.cameras, report.frames, report.written), (8, 161, 0));
    assert_eq!(report.referenced, 2 * 8 * 161);
    let m = Manifest::read(&out).unwrap();
    assert_eq!(read_cameras(&m.cameras).unwrap().len(), 8);
    assert_eq!(m.canonical_frame, 0);
    assert_eq!(m.train, FrameRange { start: 1, end: 121 });
    assert_eq!(
        m.test,
        Some(FrameRange {
            start: 121,
            end: 161
        })
    );
    assert_eq!((m.train.len(), m.test.unwrap().len()), (120, 40));
    assert!(m.truth_path(121).unwrap().is_file());
    check_subset_link(&out, "gt/000121.ply", &root.join("gt/000121.ply"));
    assert!(m.truth_template.as_ref().unwrap().is_file());
    let bvh = read_bvh(&m.motion).unwrap();
    let (skeleton, motion) = bvh.to_skeleton(bvh.infer_units_to_metres()).unwrap();
    assert_eq!(motion.len(), 161);
    assert_eq!(motion.dof_count, skeleton.dofs.len());
    assert_eq!(m.skeleton, m.motion);
    // The BVH outside the capture is named by its absolute path: moving the capture
    // folder (its frames are absolute symlinks) keeps every reference valid.
    let text = std::fs::read_to_string(out.join("capture.toml")).unwrap();
    let motion_line = text.lines().find(|l| l.starts_with("motion")).unwrap();
    assert!(
        motion_line.contains(
            &*std::path::absolute(root.join("motion.bvh"))
                .unwrap()
                .to_string_lossy()
        ),
        "{motion_line}"
    );
    let moved = out.with_extension("moved");
    let _ = std::fs::remove_dir_all(&moved);
    std::fs::rename(&out, &moved).unwrap();
    let m = Manifest::read(&moved).unwrap();
    assert!(m.motion.is_file() && m.truth_path(121).unwrap().is_file());
    std::fs::rename(&moved, &out).unwrap();
    let started = Instant::now();
    let checked = check_capture(&out, &CheckOptions::default()).unwrap();
    eprintln!(
        "anny check: {:.2} s, {:?}",
        started.elapsed().as_secs_f64(),
        checked.findings
    );
    assert!(checked.ok(), "{:?}", checked.findings);

    // A subset: three views, every 10th frame. Roles follow frames.json.
    let sub = common::temp_dir("anny-subset");
    let options = ImportOptions {
        cameras: Some(vec!["cam05".into(), "cam00".into(), "cam03".into()]),
        frames: Some(FrameRange { start: 0, end: 161 }),
        stride: 10,
        ..Default::default()
    };
    let report = write_capture(&source, &sub, &options).unwrap();
    assert_eq!((report.cameras, report.frames), (3, 17));
    let m = Manifest::read(&sub).unwrap();
    let names: Vec<String> = read_cameras(&m.cameras)
        .unwrap()
        .into_iter()
        .map(|c| c.name)
        .collect();
    assert_eq!(names, ["cam05", "cam00", "cam03"]);
    // Source frames 0, 10, …, 160: canonical 0, train 10..=120, test 130..=160.
    assert_eq!(m.canonical_frame, 0);
    assert_eq!(m.train, FrameRange { start: 1, end: 13 });
    assert_eq!(m.test, Some(FrameRange { start: 13, end: 17 }));
    check_subset_link(&sub, "gt/000013.ply", &root.join("gt/000130.ply"));
    check_subset_link(
        &sub,
        "images/cam03/000016.png",
        &root.join("images/cam03/000160.png"),
    );
    let bvh = read_bvh(&m.motion).unwrap();
    let full = read_bvh(&root.join("motion.bvh")).unwrap();
    assert_eq!(bvh.frame_count, 17);
    assert_eq!(bvh.frame(13), full.frame(130));
    assert!(check_capture(&sub, &CheckOptions::default()).unwrap().ok());
    // A selection that leaves out the canonical frame is refused, naming frames.json.
    let bad = ImportOptions {
        frames: Some(FrameRange { start: 1, end: 161 }),
        ..Default::default()
    };
    let err = write_capture(&source, &common::temp_dir("anny-bad"), &bad)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("frames.json") && err.contains("canonical frame 0"),
        "{err}"
    );
    for d in [out, sub, common::temp_dir("anny-bad")] {
        std::fs::remove_dir_all(d).unwrap();
    }
}
