//! Import round trips, video, foreground extraction, undistortion and `check`, on a
//! small synthetic capture: capsules around the bones of a 4-bone skeleton, rendered
//! analytically (ray–sphere-chain distance) into a ring of cameras.

use glam::DVec3;
use std::path::{Path, PathBuf};
use vinecs_capture::calibration::{read_cameras, write_cameras_json};
use vinecs_capture::image::{
    Mask, RgbImage, has_partial_coverage, read_coverage, read_mask, read_rgb, write_mask, write_rgb,
};
use vinecs_capture::manifest::{MANIFEST_NAME, PathPattern};
use vinecs_capture::{Camera, Distortion, FrameRange, Manifest};
use vinecs_import::check::{CheckOptions, check_capture};
use vinecs_import::foreground::{
    BackgroundOptions, ChromaOptions, chroma_key, subtract_background,
};
use vinecs_import::npy::{NpyContent, read_npy, read_npz};
use vinecs_import::undistort::distort_rgb;
use vinecs_import::video::{Codec, ffmpeg_available};
use vinecs_import::{self as import, EdgeBackground, ImportOptions, write_capture};
use vinecs_skeleton::{Dof, Joint, JointKind, Motion, Skeleton, skeletool};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vinecs-import-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn ffmpeg_or_skip(test: &str) -> bool {
    if ffmpeg_available() {
        return true;
    }
    vinecs_testkit::skip(format!("{test}: ffmpeg is not installed"));
    false
}

fn skeleton() -> Skeleton {
    let j = |name: &str, kind, parent, offset: [f64; 3], axis: [f64; 3]| Joint {
        name: name.into(),
        kind,
        parent,
        offset: DVec3::from(offset),
        axis: DVec3::from(axis),
        scale: 1.0,
    };
    use JointKind::*;
    let joints = vec![
        j("tx", Prismatic, None, [0.0; 3], [1.0, 0.0, 0.0]),
        j("spine", Revolute, Some(0), [0.0, 0.7, 0.0], [0.0, 1.0, 0.0]),
        j("head", Revolute, Some(1), [0.0, 0.6, 0.0], [0.0, 0.0, 1.0]),
        j("arm", Revolute, Some(1), [0.0, 0.4, 0.0], [0.0, 0.0, 1.0]),
        j("hand", Revolute, Some(3), [0.4, 0.0, 0.0], [0.0, 0.0, 1.0]),
        j("leg", Revolute, Some(1), [0.15, -0.6, 0.0], [0.0, 0.0, 1.0]),
    ];
    let d = |name: &str, t: usize| Dof {
        name: name.into(),
        limits: None,
        targets: vec![(t, 1.0)],
    };
    let dofs = vec![d("tx", 0), d("yaw", 1), d("arm", 3)];
    Skeleton::new(joints, dofs, vec![], vec![]).unwrap()
}

fn motion(frames: usize, shift: i64) -> Motion {
    let mut m = Motion::new(3);
    for f in 0..frames {
        let t = f as f64 + shift as f64;
        let tau = std::f64::consts::TAU;
        m.push(
            f as i64,
            &[
                0.3 * (tau * t / 24.0).sin(),
                0.4 * (tau * t / 30.0).sin(),
                0.9 * (tau * t / 12.0).sin(),
            ],
        );
    }
    m
}

fn ring(n: usize, w: u32, h: u32) -> Vec<Camera> {
    (0..n)
        .map(|i| {
            let a = i as f64 * std::f64::consts::TAU / n as f64;
            Camera::look_at(
                &format!("c{i}"),
                w,
                h,
                50f64.to_radians(),
                DVec3::new(2.6 * a.sin(), 1.1, 2.6 * a.cos()),
                DVec3::new(0.0, 0.9, 0.0),
                DVec3::Y,
            )
        })
        .collect()
}

const RADIUS: f64 = 0.09;

/// Sample points of the capsule chain of a pose, with a bone id.
fn body(s: &Skeleton, pose: &[f64]) -> Vec<(DVec3, usize)> {
    let j = s.joint_positions(pose).unwrap();
    let mut pts = Vec::new();
    for (i, joint) in s.joints.iter().enumerate() {
        if let Some(p) = joint.parent
            && j[p].distance(j[i]) > 1e-6
        {
            for k in 0..=24 {
                pts.push((j[p].lerp(j[i], k as f64 / 24.0), i));
            }
        }
    }
    pts
}

fn background(x: u32, y: u32, kind: u8) -> [f32; 3] {
    match kind {
        0 => {
            let c = ((x / 8 + y / 8) % 2) as f32;
            let s = ((x as f32 * 0.11).sin() * 0.5 + 0.5) * 0.3;
            [
                0.15 + 0.15 * c + 0.3 * s,
                0.3 + 0.15 * c + 0.2 * s,
                0.55 + 0.25 * (1.0 - c),
            ]
        }
        _ => [0.1, 0.75, 0.15],
    }
}

/// Renders the body: colour image over a background kind, and its ground-truth mask.
fn render(cam: &Camera, pts: &[(DVec3, usize)], bg: u8) -> (RgbImage, Mask) {
    let centre = cam.centre();
    let mut img = RgbImage::new(cam.width, cam.height, [0.0; 3]);
    let mut mask = Mask::new(cam.width, cam.height, false);
    for y in 0..cam.height {
        for x in 0..cam.width {
            let d = cam.ray_direction(x as f64 + 0.5, y as f64 + 0.5);
            let mut best: Option<(f64, usize)> = None;
            for &(p, bone) in pts {
                let v = p - centre;
                let t = v.dot(d);
                let r2 = v.length_squared() - t * t;
                if r2 < RADIUS * RADIUS {
                    let depth = t - (RADIUS * RADIUS - r2).sqrt();
                    if best.is_none_or(|b| depth < b.0) {
                        best = Some((depth, bone));
                    }
                }
            }
            let c = match best {
                Some((depth, bone)) => {
                    mask.set(x, y, true);
                    let shade = (1.2 - 0.15 * depth) as f32;
                    let base = [
                        [0.9, 0.3, 0.25],
                        [0.85, 0.55, 0.2],
                        [0.8, 0.2, 0.6],
                        [0.95, 0.7, 0.5],
                        [0.95, 0.85, 0.3],
                        [0.9, 0.4, 0.4],
                    ][bone % 6];
                    base.map(|v| (v * shade).clamp(0.0, 1.0))
                }
                None => background(x, y, bg),
            };
            img.set(x, y, c);
        }
    }
    (img, mask)
}

/// Writes a synthetic capture; returns its manifest.
fn synth_capture(
    dir: &Path,
    cams: &[Camera],
    frames: usize,
    motion_shift: i64,
    bg: u8,
) -> Manifest {
    let s = skeleton();
    let truth = motion(frames, 0);
    skeletool::write_skeleton(&dir.join("body.skeleton"), &s).unwrap();
    skeletool::write_motion(&dir.join("body.motion"), &motion(frames, motion_shift)).unwrap();
    write_cameras_json(&dir.join("cameras.json"), cams).unwrap();
    let m = Manifest {
        path: dir.join(MANIFEST_NAME),
        root: dir.to_path_buf(),
        name: "synth".into(),
        cameras: dir.join("cameras.json"),
        skeleton: dir.join("body.skeleton"),
        motion: dir.join("body.motion"),
        images: PathPattern::parse("images/{camera}/{frame:04}.png").unwrap(),
        masks: PathPattern::parse("masks/{camera}/{frame:04}.png").unwrap(),
        labels: None,
        truth: None,
        truth_template: None,
        canonical_frame: 0,
        train: FrameRange {
            start: 0,
            end: frames,
        },
        test: None,
    };
    use rayon::prelude::*;
    (0..frames).into_par_iter().for_each(|f| {
        let pts = body(&s, truth.frame(f));
        for c in cams {
            let (img, mask) = render(c, &pts, bg);
            write_rgb(&m.frame_path(&m.images, &c.name, f), &img).unwrap();
            write_mask(&m.frame_path(&m.masks, &c.name, f), &mask).unwrap();
        }
    });
    m.write().unwrap();
    m
}

fn max_rel_camera_error(a: &[Camera], b: &[Camera]) -> f64 {
    assert_eq!(a.len(), b.len());
    let mut worst = 0.0f64;
    for (x, y) in a.iter().zip(b) {
        assert_eq!((x.width, x.height), (y.width, y.height));
        let rel = |p: f64, q: f64, scale: f64| (p - q).abs() / scale;
        for (p, q) in [(x.fx, y.fx), (x.fy, y.fy), (x.cx, y.cx), (x.cy, y.cy)] {
            worst = worst.max(rel(p, q, x.fx));
        }
        for (p, q) in x
            .rotation
            .to_cols_array()
            .iter()
            .zip(y.rotation.to_cols_array())
        {
            worst = worst.max(rel(*p, q, 1.0));
        }
        worst = worst.max((x.translation - y.translation).length() / x.translation.length());
    }
    worst
}

fn psnr(a: &RgbImage, b: &RgbImage) -> f64 {
    let mse: f64 = a
        .pixels
        .iter()
        .zip(&b.pixels)
        .flat_map(|(p, q)| (0..3).map(move |k| ((p[k] - q[k]) as f64).powi(2)))
        .sum::<f64>()
        / (a.pixels.len() * 3) as f64;
    10.0 * (1.0 / mse.max(1e-12)).log10()
}

/// Compares the imported capture with the original: cameras and frames.
fn compare(orig: &Manifest, imported: &Path, frames: &[usize]) -> (f64, f64, f64) {
    let back = Manifest::read(imported).unwrap();
    let ca = read_cameras(&orig.cameras).unwrap();
    let cb = read_cameras(&back.cameras).unwrap();
    let names: Vec<String> = cb.iter().map(|c| c.name.clone()).collect();
    // Cameras may be renamed by the layout (NeuS: 000, 001 …): compare in order.
    let err = max_rel_camera_error(&ca, &cb);
    let (mut min_psnr, mut min_iou) = (f64::INFINITY, 1.0f64);
    for (c, name) in ca.iter().zip(&names) {
        for (k, &f) in frames.iter().enumerate() {
            let a = read_rgb(&orig.frame_path(&orig.images, &c.name, f)).unwrap();
            let b = read_rgb(&back.frame_path(&back.images, name, k)).unwrap();
            min_psnr = min_psnr.min(psnr(&a, &b));
            let ma = read_mask(&orig.frame_path(&orig.masks, &c.name, f)).unwrap();
            let mb = read_mask(&back.frame_path(&back.masks, name, k)).unwrap();
            min_iou = min_iou.min(ma.iou(&mb));
        }
    }
    (err, min_psnr, min_iou)
}

#[test]
fn zju_neus_and_folder_round_trips() {
    let dir = tmp("rt");
    let src = dir.join("capture");
    std::fs::create_dir_all(&src).unwrap();
    let cams = ring(4, 64, 48);
    let m = synth_capture(&src, &cams, 4, 0, 0);

    import::export_zju(&m, &dir.join("zju")).unwrap();
    let source = import::zju(&dir.join("zju")).unwrap();
    let rep = write_capture(&source, &dir.join("zju-in"), &ImportOptions::default()).unwrap();
    let (err, p, iou) = compare(&m, &dir.join("zju-in"), &[0, 1, 2, 3]);
    eprintln!(
        "zju: camera rel error {err:.2e}, min PSNR {p:.1} dB, min mask IoU {iou}, {} referenced, {} written",
        rep.referenced, rep.written
    );
    assert!(err < 1e-6 && p > 90.0 && iou == 1.0);

    import::export_neus(&m, &dir.join("neus"), 0, DVec3::new(0.0, 0.9, 0.0), 1.3).unwrap();
    let source = import::neus(&dir.join("neus"), 1.0).unwrap();
    write_capture(&source, &dir.join("neus-in"), &ImportOptions::default()).unwrap();
    let (err, p, iou) = compare(&m, &dir.join("neus-in"), &[0]);
    eprintln!("neus: camera rel error {err:.2e}, min PSNR {p:.1} dB, min mask IoU {iou}");
    assert!(err < 1e-6 && p > 90.0 && iou == 1.0);

    import::export_folder(&m, &dir.join("folder")).unwrap();
    let source = import::folder(&dir.join("folder")).unwrap();
    let opts = ImportOptions {
        frames: Some(FrameRange { start: 1, end: 4 }),
        stride: 2,
        ..Default::default()
    };
    let rep = write_capture(&source, &dir.join("folder-in"), &opts).unwrap();
    assert_eq!(rep.frames, 2);
    assert_eq!(
        rep.referenced,
        2 * 2 * 4,
        "PNG frames are referenced, not copied"
    );
    let (err, p, iou) = compare(&m, &dir.join("folder-in"), &[1, 3]);
    eprintln!(
        "folder (frames 1..4 stride 2): camera rel error {err:.2e}, min PSNR {p:.1}, IoU {iou}"
    );
    assert!(err < 1e-6 && p > 90.0 && iou == 1.0);
    let back = Manifest::read(&dir.join("folder-in")).unwrap();
    let mo = skeletool::read_motion(&back.motion).unwrap();
    assert_eq!(
        mo.frame(1),
        motion(4, 0).frame(3),
        "motion resampled with the frames"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// `--soft-edges`: each imported mask is rewritten with coverage read from its image over
/// the backdrop's colour, its binary part the source mask's; the source is untouched;
/// plates without `--backgrounds` are refused with the option named.
#[test]
fn soft_edges_rewrite_the_masks_and_keep_their_sides() {
    let dir = tmp("soft-edges");
    let cams = ring(2, 64, 48);
    // A plain green backdrop; the body's shading varies, so its edge pixels mix.
    let m = synth_capture(&dir.join("src"), &cams, 2, 0, 1);
    import::export_folder(&m, &dir.join("folder")).unwrap();
    let source = import::folder(&dir.join("folder")).unwrap();
    let green = [0.1, 0.75, 0.15];
    let opts = ImportOptions {
        soft_edges: Some((
            EdgeBackground::Colour(green),
            import::foreground::MixSpace::Linear,
        )),
        ..Default::default()
    };
    let rep = write_capture(&source, &dir.join("in"), &opts).unwrap();
    assert_eq!((rep.frames, rep.referenced, rep.written), (2, 2 * 2, 2 * 2));
    let back = Manifest::read(&dir.join("in")).unwrap();
    for c in &cams {
        for f in 0..2 {
            let original = read_mask(&m.frame_path(&m.masks, &c.name, f)).unwrap();
            let soft = read_coverage(&back.frame_path(&back.masks, &c.name, f)).unwrap();
            assert_eq!(soft.map(|a| a > 0.5), original, "{} frame {f}", c.name);
            let linked = std::fs::symlink_metadata(back.frame_path(&back.masks, &c.name, f))
                .unwrap()
                .file_type()
                .is_symlink();
            assert!(!linked, "the mask is written, not a link to the source's");
        }
    }
    let any_grey = cams.iter().any(|c| {
        has_partial_coverage(&read_coverage(&back.frame_path(&back.masks, &c.name, 0)).unwrap())
    });
    assert!(any_grey, "no edge pixel got a grey level");
    let plates = ImportOptions {
        soft_edges: Some((EdgeBackground::Plates, import::foreground::MixSpace::Linear)),
        ..Default::default()
    };
    let err = write_capture(&source, &dir.join("in-plates"), &plates).unwrap_err();
    assert!(
        err.to_string()
            .contains("soft edges from plates needs --backgrounds"),
        "{err}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn real_numpy_fixtures_are_read() {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let NpyContent::Object(v) = read_npy(&data.join("zju_annots.npy")).unwrap() else {
        panic!("not an object array")
    };
    let annots = match &v {
        vinecs_import::npy::PyValue::ObjectArray(_, items) => &items[0],
        other => other,
    };
    let k = annots
        .get("cams")
        .unwrap()
        .get("K")
        .unwrap()
        .items()
        .unwrap()[1]
        .to_array()
        .unwrap();
    assert_eq!(k.shape, vec![3, 3]);
    assert_eq!(k.data[0], 450.0);
    let t = annots
        .get("cams")
        .unwrap()
        .get("T")
        .unwrap()
        .items()
        .unwrap()[1]
        .to_array()
        .unwrap();
    assert_eq!(t.data, vec![0.0, 5.0, 2500.0], "float32 array");
    let ims = annots.get("ims").unwrap().items().unwrap();
    assert_eq!(ims.len(), 2);
    // np.savez_compressed: deflated entries.
    let arrays = read_npz(&data.join("compressed.npz")).unwrap();
    let w = &arrays.iter().find(|(n, _)| n == "world_mat_0").unwrap().1;
    assert_eq!(w.data, (0..16).map(|i| i as f64).collect::<Vec<_>>());
    let x = &arrays.iter().find(|(n, _)| n == "x").unwrap().1;
    assert_eq!(x.data, vec![1.0, 2.0, 3.0]);
}

#[test]
fn dynacap_videos_round_trip_and_bad_input() {
    if !ffmpeg_or_skip("dynacap_videos_round_trip_and_bad_input") {
        return;
    }
    let dir = tmp("video");
    let src = dir.join("capture");
    std::fs::create_dir_all(&src).unwrap();
    let cams = ring(3, 64, 48);
    let m = synth_capture(&src, &cams, 6, 0, 0);
    import::export_dynacap(&m, &dir.join("dyn"), Codec::Lossless).unwrap();
    let source = import::dynacap(&dir.join("dyn")).unwrap();
    let rep = write_capture(&source, &dir.join("dyn-in"), &ImportOptions::default()).unwrap();
    let (err, p, iou) = compare(&m, &dir.join("dyn-in"), &[0, 1, 2, 3, 4, 5]);
    eprintln!(
        "dynacap lossless (FFV1): camera rel error {err:.2e}, min PSNR {p:.1} dB, mask IoU {iou}, dropped {:?}",
        rep.dropped
    );
    assert!(err < 1e-6 && p > 90.0 && iou == 1.0 && rep.dropped.is_empty());

    import::export_dynacap(&m, &dir.join("dyn-lossy"), Codec::Lossy { crf: 12 }).unwrap();
    let source = import::dynacap(&dir.join("dyn-lossy")).unwrap();
    let opts = ImportOptions {
        frames: Some(FrameRange { start: 1, end: 6 }),
        stride: 2,
        ..Default::default()
    };
    write_capture(&source, &dir.join("lossy-in"), &opts).unwrap();
    let (err, p, iou) = compare(&m, &dir.join("lossy-in"), &[1, 3, 5]);
    eprintln!(
        "dynacap lossy (H.264 crf 12, frames 1..6 stride 2): camera rel error {err:.2e}, min PSNR {p:.1} dB, min mask IoU {iou:.4}"
    );
    assert!(err < 1e-6 && p > 25.0 && iou > 0.9, "{p}");

    // Missing video for a camera.
    let bad = dir.join("dyn");
    std::fs::rename(bad.join("img/c_c1.avi"), dir.join("moved.avi")).unwrap();
    let e = import::dynacap(&bad).unwrap_err().to_string();
    eprintln!("missing video: {e}");
    assert!(e.contains("c_c1.avi") && e.contains("missing video"), "{e}");
    // Mismatched frame counts: camera c1 with 5 frames.
    let tmpf = dir.join("frames5");
    for f in 0..5 {
        std::fs::create_dir_all(&tmpf).unwrap();
        std::fs::copy(
            m.frame_path(&m.images, "c1", f),
            tmpf.join(format!("{f:06}.png")),
        )
        .unwrap();
    }
    vinecs_import::video::encode_video(&tmpf, &bad.join("img/c_c1.avi"), Codec::Lossless).unwrap();
    let source = import::dynacap(&bad).unwrap();
    let e = write_capture(&source, &dir.join("x"), &ImportOptions::default())
        .unwrap_err()
        .to_string();
    eprintln!("mismatched: {e}");
    assert!(
        e.contains("c_c1.avi") && e.contains("5 image frames"),
        "{e}"
    );
    // Corrupt frames: garble the middle of a video.
    std::fs::rename(dir.join("moved.avi"), bad.join("img/c_c1.avi")).unwrap();
    let p = bad.join("img/c_c2.avi");
    let mut bytes = std::fs::read(&p).unwrap();
    let n = bytes.len();
    for b in &mut bytes[n / 3..n - 200] {
        *b = b.wrapping_mul(31).wrapping_add(7);
    }
    std::fs::write(&p, bytes).unwrap();
    let e = import::dynacap(&bad)
        .and_then(|s| write_capture(&s, &dir.join("y"), &ImportOptions::default()))
        .unwrap_err()
        .to_string();
    eprintln!("corrupt: {e}");
    assert!(e.contains("c_c2.avi"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn unreadable_npy_and_npz_name_the_file() {
    let dir = tmp("badnpy");
    std::fs::write(dir.join("annots.npy"), b"\x93NUMPY\x01\x00garbage").unwrap();
    let e = import::zju(&dir).unwrap_err().to_string();
    assert!(e.contains("annots.npy"), "{e}");
    let mut b = vinecs_import::npy::npy_object_bytes(&vinecs_import::npy::PyValue::Int(3));
    b.truncate(b.len() - 5);
    std::fs::write(dir.join("annots.npy"), b).unwrap();
    let e = import::zju(&dir).unwrap_err().to_string();
    eprintln!("truncated pickle: {e}");
    assert!(e.contains("annots.npy") && e.contains("truncated"), "{e}");
    std::fs::write(dir.join("cameras_sphere.npz"), b"PK not really").unwrap();
    let e = import::neus(&dir, 1.0).unwrap_err().to_string();
    assert!(e.contains("cameras_sphere.npz"), "{e}");
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn background_subtraction_and_chroma_key() {
    let cam = &ring(1, 160, 120)[0];
    let s = skeleton();
    let pts = body(&s, motion(1, 0).frame(0));
    let (img, truth) = render(cam, &pts, 0);
    let plate = RgbImage::from_fn(cam.width, cam.height, |x, y| background(x, y, 0));
    // Noise and a cast shadow on the floor region beside the subject.
    let mut seed = 7u64;
    let mut noisy = img.clone();
    for (i, p) in noisy.pixels.iter_mut().enumerate() {
        let (x, y) = ((i % 160) as u32, (i / 160) as u32);
        if !truth.get(x, y) && (90..115).contains(&y) && (40..120).contains(&x) {
            *p = p.map(|v| v * 0.6);
        }
        for v in p.iter_mut() {
            seed = seed
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            *v = (*v + ((seed >> 40) as f32 / 16777216.0 - 0.5) * 0.04).clamp(0.0, 1.0);
        }
    }
    let m = subtract_background(&noisy, &plate, &BackgroundOptions::default()).unwrap();
    let iou = m.iou(&truth);
    let no_shadow = subtract_background(
        &noisy,
        &plate,
        &BackgroundOptions {
            shadows: false,
            ..Default::default()
        },
    )
    .unwrap()
    .iou(&truth);
    eprintln!("background subtraction IoU {iou:.4} (without shadow suppression {no_shadow:.4})");
    assert!(iou > 0.97, "{iou}");
    let (green, truth) = render(cam, &pts, 1);
    let iou = chroma_key(&green, &ChromaOptions::default()).iou(&truth);
    eprintln!("chroma key IoU {iou:.4}");
    assert!(iou > 0.97, "{iou}");
}

#[test]
fn foreground_at_import_and_undistortion() {
    let dir = tmp("fgund");
    let src = dir.join("capture");
    std::fs::create_dir_all(&src).unwrap();
    let mut cams = ring(2, 96, 72);
    let m = synth_capture(&src, &cams, 2, 0, 1);
    // A folder source whose cameras have lens distortion and no masks.
    let folder = dir.join("folder");
    cams[1].distortion = Distortion {
        k1: -0.15,
        k2: 0.02,
        p1: 0.001,
        p2: -0.001,
        k3: 0.0,
    };
    write_cameras_json(&folder.join("cameras.json"), &cams).unwrap();
    std::fs::copy(&m.skeleton, folder.join("body.skeleton")).unwrap();
    std::fs::copy(&m.motion, folder.join("body.motion")).unwrap();
    for c in &cams {
        for f in 0..2 {
            let img = read_rgb(&m.frame_path(&m.images, &c.name, f)).unwrap();
            write_rgb(
                &folder.join(format!("images/{}/{f:03}.png", c.name)),
                &distort_rgb(&img, c),
            )
            .unwrap();
        }
    }
    let source = import::folder(&folder).unwrap();
    let e = write_capture(&source, &dir.join("none"), &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert!(e.contains("no foreground masks"), "{e}");
    let opts = ImportOptions {
        foreground: Some(vinecs_import::foreground::ForegroundMethod::Chroma(
            Default::default(),
        )),
        ..Default::default()
    };
    let rep = write_capture(&source, &dir.join("in"), &opts).unwrap();
    assert_eq!(rep.undistorted, vec!["c1".to_string()]);
    assert_eq!(rep.overlays.len(), 2);
    let back = Manifest::read(&dir.join("in")).unwrap();
    let bc = read_cameras(&back.cameras).unwrap();
    assert!(bc[1].distortion.is_zero());
    let a = read_rgb(&m.frame_path(&m.images, "c1", 0)).unwrap();
    let b = read_rgb(&back.frame_path(&back.images, "c1", 0)).unwrap();
    let crop = |i: &RgbImage| RgbImage::from_fn(76, 52, |x, y| i.get(x + 10, y + 10));
    let p = psnr(&crop(&a), &crop(&b));
    let ma = read_mask(&m.frame_path(&m.masks, "c1", 0)).unwrap();
    let mb = read_mask(&back.frame_path(&back.masks, "c1", 0)).unwrap();
    eprintln!(
        "undistorted image vs pinhole render: PSNR {p:.1} dB; chroma mask IoU {:.4}",
        ma.iou(&mb)
    );
    assert!(p > 22.0 && ma.iou(&mb) > 0.9);
    let _ = std::fs::remove_dir_all(&dir);
}

#[test]
fn check_flags_perturbed_camera_and_shifted_motion() {
    let dir = tmp("check");
    let cams = ring(6, 200, 200);
    let good = dir.join("good");
    std::fs::create_dir_all(&good).unwrap();
    let m = synth_capture(&good, &cams, 24, 0, 0);
    let opts = CheckOptions {
        pictures: Some(dir.join("pics")),
        ..Default::default()
    };
    let r = check_capture(&good, &opts).unwrap();
    eprintln!(
        "good capture: {:?}\n alignments {:?}",
        r.findings, r.alignments
    );
    assert!(r.ok(), "{:?}", r.findings);

    // Camera c2 moved by 5 cm.
    let mut bad = cams.clone();
    bad[2].translation.x += 0.05; // the camera centre moves 5 cm along its x axis
    write_cameras_json(&m.cameras, &bad).unwrap();
    let r = check_capture(&good, &opts).unwrap();
    eprintln!("perturbed c2: {:?}", r.findings);
    let named: Vec<_> = r
        .findings
        .iter()
        .filter(|f| f.severity == vinecs_import::check::Severity::Error)
        .filter_map(|f| f.camera.clone())
        .collect();
    assert_eq!(named, vec!["c2".to_string()], "{:?}", r.findings);
    assert!(
        r.findings
            .iter()
            .any(|f| f.picture.as_ref().is_some_and(|p| p.is_file()))
    );
    write_cameras_json(&m.cameras, &cams).unwrap();

    // Motion shifted by 3 frames.
    skeletool::write_motion(&m.motion, &motion(24, 3)).unwrap();
    let r = check_capture(&good, &opts).unwrap();
    eprintln!(
        "shifted motion: {:?}\n scores {:?}",
        r.findings, r.timing_scores
    );
    assert_eq!(r.timing_offset, Some(-3), "{:?}", r.findings);
    let _ = std::fs::remove_dir_all(&dir);
}

fn write_jpeg(path: &Path, img: &RgbImage) {
    let raw: Vec<u8> = img
        .pixels
        .iter()
        .flat_map(|p| p.map(|v| (v.clamp(0.0, 1.0) * 255.0).round() as u8))
        .collect();
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    let mut f = std::fs::File::create(path).unwrap();
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut f, 95)
        .encode(&raw, img.width, img.height, image::ExtendedColorType::Rgb8)
        .unwrap();
}

/// A one-triangle PLY whose first vertex encodes `tag`, to tell files apart.
fn write_tagged_ply(path: &Path, tag: f32) {
    let mesh = vinecs_geometry::Mesh {
        positions: vec![[tag, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]],
        triangles: vec![[0, 1, 2]],
        ..Default::default()
    };
    std::fs::create_dir_all(path.parent().unwrap()).unwrap();
    vinecs_geometry::write_ply(path, &mesh, vinecs_geometry::PlyFormat::Ascii).unwrap();
}

/// A studio folder as a user brings it: OpenCV-style `cameras.json` keyed by camera
/// name without image sizes, JPEG frames, PNG masks, `frames.json`, `gt/<frame>.ply`.
#[test]
fn studio_folder_with_opencv_json_jpeg_frames_and_splits() {
    let dir = tmp("studio");
    let src = dir.join("capture");
    std::fs::create_dir_all(&src).unwrap();
    let cams = ring(3, 64, 48);
    let frames = 6;
    let m = synth_capture(&src, &cams, frames, 0, 0);
    let studio = dir.join("studio");
    let mut json = serde_json::Map::new();
    for c in &cams {
        json.insert(
            c.name.clone(),
            serde_json::json!({
                "K": c.opencv_intrinsics(),
                "R": c.rotation.transpose().to_cols_array_2d(),
                "t": [[c.translation.x], [c.translation.y], [c.translation.z]],
                "azimuth_deg": 12.0,
            }),
        );
    }
    std::fs::create_dir_all(&studio).unwrap();
    std::fs::write(
        studio.join("cameras.json"),
        serde_json::to_string(&json).unwrap(),
    )
    .unwrap();
    for c in &cams {
        for f in 0..frames {
            let img = read_rgb(&m.frame_path(&m.images, &c.name, f)).unwrap();
            write_jpeg(&studio.join(format!("images/{}/{f:06}.jpg", c.name)), &img);
            let mask = read_mask(&m.frame_path(&m.masks, &c.name, f)).unwrap();
            write_mask(&studio.join(format!("masks/{}/{f:06}.png", c.name)), &mask).unwrap();
        }
    }
    for f in ["body.skeleton", "body.motion"] {
        std::fs::copy(src.join(f), studio.join(f)).unwrap();
    }
    for f in 0..frames {
        write_tagged_ply(&studio.join(format!("gt/{f:06}.ply")), f as f32);
    }
    write_tagged_ply(&studio.join("gt/template.ply"), -1.0);
    let splits = r#"{"canonical_frame": 0, "train_frames": [1, 2, 3], "test_frames": [4, 5]}"#;
    std::fs::write(studio.join("frames.json"), splits).unwrap();

    let source = import::folder(&studio).unwrap();
    assert_eq!(
        source.cameras[0].camera.width, 64,
        "size from the first image"
    );
    let out = dir.join("imported");
    let rep = write_capture(&source, &out, &ImportOptions::default()).unwrap();
    assert_eq!((rep.referenced, rep.written, rep.truth), (3 * 6 * 2, 0, 7));
    let back = Manifest::read(&out).unwrap();
    assert_eq!(
        back.images.as_str(),
        "images/{camera}/{frame:06}.jpg",
        "JPEG frames are referenced"
    );
    assert_eq!(back.canonical_frame, 0);
    assert_eq!(back.train, FrameRange { start: 1, end: 4 });
    assert_eq!(back.test, Some(FrameRange { start: 4, end: 6 }));
    let gt = vinecs_geometry::read_ply(&back.truth_path(5).unwrap()).unwrap();
    assert_eq!(gt.positions[0][0], 5.0);
    let template = vinecs_geometry::read_ply(back.truth_template.as_ref().unwrap()).unwrap();
    assert_eq!(template.positions[0][0], -1.0);
    let (err, p, iou) = compare(&m, &out, &(0..frames).collect::<Vec<_>>());
    eprintln!("studio folder: camera rel error {err:.2e}, min PSNR {p:.1} dB (JPEG), IoU {iou}");
    assert!(err < 1e-9 && p > 30.0 && iou == 1.0);

    // frames.json defines the test frames: --test-frames conflicts with it.
    let opts = ImportOptions {
        test_frames: 2,
        ..Default::default()
    };
    let msg = write_capture(&source, &dir.join("x"), &opts)
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("frames.json") && msg.contains("--test-frames"),
        "{msg}"
    );
    // Splits that are not contiguous runs, or name frames the cameras lack, are refused.
    for (text, expected) in [
        (
            r#"{"train_frames": [1, 2, 4], "test_frames": [5]}"#,
            "2 is followed by 4",
        ),
        (
            r#"{"train_frames": [1, 2], "test_frames": [2, 3]}"#,
            "overlap",
        ),
        (
            r#"{"train_frames": [1, 2], "test_frames": [3, 9]}"#,
            "not a contiguous",
        ),
        (r#"{"train_frames": "1..3"}"#, "not a list"),
    ] {
        std::fs::write(studio.join("frames.json"), text).unwrap();
        let msg = import::folder(&studio).unwrap_err().to_string();
        assert!(
            msg.contains("frames.json") && msg.contains(expected),
            "{text}: {msg}"
        );
    }
    std::fs::write(
        studio.join("frames.json"),
        r#"{"train_frames": [1, 2, 3, 4, 5, 6, 7]}"#,
    )
    .unwrap();
    let source = import::folder(&studio).unwrap();
    let msg = write_capture(&source, &dir.join("x"), &ImportOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("frames.json") && msg.contains("frame 7 is named"),
        "{msg}"
    );
    // Per-frame splits, as a `frames` list.
    std::fs::write(
        studio.join("frames.json"),
        r#"{"frames": [{"frame": 0, "split": "canonical"}, {"frame": 1, "split": "train"}, {"frame": 2, "split": "train"}, {"frame": 3, "split": "test"}]}"#,
    )
    .unwrap();
    let sp = import::read_splits(&studio.join("frames.json")).unwrap();
    assert_eq!(
        (sp.canonical, sp.train, sp.test),
        (
            0,
            FrameRange { start: 1, end: 3 },
            Some(FrameRange { start: 3, end: 4 })
        )
    );
    // A camera name that would leave the folder is refused when the cameras are read.
    json.insert("../evil".into(), json["c0"].clone());
    std::fs::write(
        studio.join("cameras.json"),
        serde_json::to_string(&json).unwrap(),
    )
    .unwrap();
    let msg = import::folder(&studio).unwrap_err().to_string();
    assert!(
        msg.contains("../evil") && msg.contains("path separators"),
        "{msg}"
    );
    let _ = std::fs::remove_dir_all(&dir);
}

/// EasyMocap / ZJU-MoCap folders: intri.yml + extri.yml, JPEG images, 0/1 masks.
#[test]
fn easymocap_layout_round_trip() {
    let dir = tmp("easymocap");
    let src = dir.join("capture");
    std::fs::create_dir_all(&src).unwrap();
    let mut cams = ring(3, 64, 48);
    for c in &mut cams {
        c.cx += 0.37;
        c.fy *= 1.002;
    }
    let frames = 3;
    let m = synth_capture(&src, &cams, frames, 0, 0);
    let em = dir.join("em");
    std::fs::create_dir_all(&em).unwrap();
    vinecs_capture::opencv::write_easymocap(&em.join("intri.yml"), &em.join("extri.yml"), &cams)
        .unwrap();
    for c in &cams {
        for f in 0..frames {
            let img = read_rgb(&m.frame_path(&m.images, &c.name, f)).unwrap();
            write_jpeg(&em.join(format!("images/{}/{f:06}.jpg", c.name)), &img);
            let mask = read_mask(&m.frame_path(&m.masks, &c.name, f)).unwrap();
            vinecs_capture::image::write_labels(
                &em.join(format!("mask/{}/{f:06}.png", c.name)),
                &mask.map(|v| v as u8),
            )
            .unwrap();
        }
    }
    std::fs::copy(src.join("body.skeleton"), em.join("body.skeleton")).unwrap();
    std::fs::copy(src.join("body.motion"), em.join("body.motion")).unwrap();
    // The dispatcher reads the pair from either file.
    let direct = read_cameras(&em.join("extri.yml")).unwrap();
    assert!(max_rel_camera_error(&cams, &direct) < 1e-12);
    for source in [import::easymocap(&em).unwrap(), import::zju(&em).unwrap()] {
        let out = dir.join(format!("in-{}", source.kind));
        let rep = write_capture(&source, &out, &ImportOptions::default()).unwrap();
        assert_eq!(
            (rep.referenced, rep.written),
            (3 * 3, 3 * 3),
            "JPEG referenced, 0/1 masks rewritten"
        );
        let (err, p, iou) = compare(&m, &out, &[0, 1, 2]);
        eprintln!(
            "{}: camera rel error {err:.2e}, min PSNR {p:.1} dB, IoU {iou}",
            source.kind
        );
        assert!(err < 1e-12 && p > 30.0 && iou == 1.0);
    }
    let _ = std::fs::remove_dir_all(&dir);
}

/// `vinecs check` rejects an image of the wrong size and an all-background mask on a
/// frame other than the canonical one, naming the file.
#[test]
fn check_rejects_wrong_size_images_and_empty_masks() {
    let dir = tmp("check-sizes");
    let cams = ring(6, 200, 200);
    let m = synth_capture(&dir, &cams, 12, 0, 0);
    assert!(check_capture(&dir, &CheckOptions::default()).unwrap().ok());
    let image = m.frame_path(&m.images, "c1", 5);
    let keep = std::fs::read(&image).unwrap();
    write_rgb(&image, &RgbImage::new(100, 100, [0.5; 3])).unwrap();
    let mask = m.frame_path(&m.masks, "c4", 3);
    write_mask(&mask, &Mask::new(200, 200, false)).unwrap();
    let r = check_capture(&dir, &CheckOptions::default()).unwrap();
    eprintln!("{:?}", r.findings);
    assert!(!r.ok());
    let error_of = |cam: &str| {
        r.findings
            .iter()
            .filter(|f| f.severity == vinecs_import::check::Severity::Error)
            .find(|f| f.camera.as_deref() == Some(cam))
            .map(|f| f.message.clone())
            .unwrap_or_default()
    };
    let c1 = error_of("c1");
    assert!(
        c1.contains("images/c1/0005.png is 100x100") && c1.contains("not 200x200"),
        "{c1}"
    );
    let c4 = error_of("c4");
    assert!(
        c4.contains("masks/c4/0003.png") && c4.contains("empty"),
        "{c4}"
    );
    std::fs::write(&image, keep).unwrap();
    // Only c4's empty mask is left.
    let r = check_capture(&dir, &CheckOptions::default()).unwrap();
    let cams_named: Vec<_> = r.findings.iter().filter_map(|f| f.camera.clone()).collect();
    assert_eq!(cams_named, ["c4"], "{:?}", r.findings);
    let _ = std::fs::remove_dir_all(&dir);
}
