//! `vinecs check`: validates a capture before hours of training.
//!
//! * every referenced file exists and image/mask frame counts agree across cameras;
//! * every used frame's image has its camera's size (header only), and every mask has
//!   it and is not empty (all background) on frames other than the canonical one;
//! * in the canonical frame every camera's mask is non-empty, has the camera's size,
//!   does not run off the image, and the skeleton projects in front of and inside
//!   the image;
//! * the skeleton projects inside the masks: per camera, the 2D shift of the projected
//!   skeleton (joints and bone midpoints) that puts it deepest inside the masks over a
//!   sample of frames; a camera whose best shift is large (calibration off) is named,
//!   with a picture;
//! * timing: the frame offset between motion and images that puts the skeleton deepest
//!   inside the masks, scanned over ±`max_shift` frames.
//!
//! "Deep inside" is the mask's inner distance transform (pixels to the nearest
//! background pixel) at the projected points, which peaks on the silhouette's medial
//! axis, where bones lie.

use crate::foreground::overlay;
use glam::DVec3;
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use vinecs_capture::calibration::read_cameras;
use vinecs_capture::image::{
    Image, RgbImage, distance_transform, image_size, read_mask, read_rgb, write_rgb,
};
use vinecs_capture::{Camera, Manifest};
use vinecs_geometry::FileError;
use vinecs_skeleton::{Motion, Skeleton};

/// Settings of [`check_capture`].
#[derive(Clone, Debug)]
pub struct CheckOptions {
    /// Frames sampled for the skeleton-in-mask tests.
    pub sample_frames: usize,
    /// Largest motion/image frame offset scanned.
    pub max_shift: usize,
    /// Largest per-camera 2D misalignment (pixels) accepted.
    pub pixel_tolerance: f64,
    /// Search radius (pixels) of the per-camera alignment.
    pub search_radius: i32,
    /// Folder for pictures of flagged cameras (none written when `None`).
    pub pictures: Option<PathBuf>,
}

impl Default for CheckOptions {
    fn default() -> Self {
        CheckOptions {
            sample_frames: 8,
            max_shift: 6,
            pixel_tolerance: 2.5,
            search_radius: 15,
            pictures: None,
        }
    }
}

/// How serious a finding is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Severity {
    Error,
    Warning,
}

/// One problem found.
#[derive(Clone, Debug, PartialEq)]
pub struct Finding {
    pub severity: Severity,
    pub camera: Option<String>,
    pub message: String,
    pub picture: Option<PathBuf>,
}

/// Per-camera alignment of the skeleton with the masks.
#[derive(Clone, Debug, PartialEq)]
pub struct CameraAlignment {
    pub camera: String,
    /// The 2D shift (pixels) that puts the projected skeleton deepest inside the masks.
    pub best_shift: [f64; 2],
    /// Fraction of projected skeleton points inside the masks (no shift).
    pub inside: f64,
}

/// What [`check_capture`] found.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct CheckReport {
    pub findings: Vec<Finding>,
    pub alignments: Vec<CameraAlignment>,
    /// Mean inner depth (pixels) for each scanned motion offset `s` (motion frame
    /// `f + s` against image frame `f`).
    pub timing_scores: Vec<(i64, f64)>,
    /// The best offset, when it is not 0.
    pub timing_offset: Option<i64>,
}

impl CheckReport {
    /// True when no error was found.
    pub fn ok(&self) -> bool {
        self.findings.iter().all(|f| f.severity != Severity::Error)
    }
}

/// Reads a capture's skeleton and motion (Skeletool or BVH) with the one reader.
pub fn load_skeleton_motion(m: &Manifest) -> Result<(Skeleton, Motion), FileError> {
    vinecs_skeleton::read_skeleton_and_motion(&m.skeleton, &m.motion)
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum ProblemKind {
    Image,
    Mask,
    Empty,
    Unreadable,
}

struct FrameProblem {
    kind: ProblemKind,
    detail: String,
}

/// The problems of one camera's image and mask at frame `f`.
fn scan_frame(m: &Manifest, cam: &Camera, f: usize) -> Vec<FrameProblem> {
    let mut out = Vec::new();
    let ip = m.frame_path(&m.images, &cam.name, f);
    match image_size(&ip) {
        Ok((w, h)) if (w, h) != (cam.width, cam.height) => out.push(FrameProblem {
            kind: ProblemKind::Image,
            detail: format!("{} is {w}x{h}", ip.display()),
        }),
        Ok(_) => {}
        Err(e) => out.push(FrameProblem {
            kind: ProblemKind::Unreadable,
            detail: e.to_string(),
        }),
    }
    let mp = m.frame_path(&m.masks, &cam.name, f);
    match read_mask(&mp) {
        Ok(mask) if (mask.width, mask.height) != (cam.width, cam.height) => {
            if f != m.canonical_frame {
                out.push(FrameProblem {
                    kind: ProblemKind::Mask,
                    detail: format!("{} is {}x{}", mp.display(), mask.width, mask.height),
                });
            }
        }
        Ok(mask) if f != m.canonical_frame && mask.pixels.iter().all(|&p| !p) => {
            out.push(FrameProblem {
                kind: ProblemKind::Empty,
                detail: mp.display().to_string(),
            })
        }
        Ok(_) => {}
        Err(e) => out.push(FrameProblem {
            kind: ProblemKind::Unreadable,
            detail: e.to_string(),
        }),
    }
    out
}

/// Joint positions plus bone midpoints of a pose.
fn skeleton_points(s: &Skeleton, pose: &[f64], path: &Path) -> Result<Vec<DVec3>, FileError> {
    let j = s
        .joint_positions(pose)
        .map_err(|e| FileError::invalid(path, e.to_string()))?;
    let mut pts = j.clone();
    for (i, joint) in s.joints.iter().enumerate() {
        if let Some(p) = joint.parent
            && j[p].distance(j[i]) > 1e-6
        {
            pts.push(0.5 * (j[p] + j[i]));
        }
    }
    Ok(pts)
}

fn depth_at(dt: &Image<f32>, u: f64, v: f64) -> f64 {
    if u < 0.0 || v < 0.0 || u >= dt.width as f64 || v >= dt.height as f64 {
        return 0.0;
    }
    dt.get(u as u32, v as u32) as f64
}

fn count_frames(m: &Manifest, pattern: &vinecs_capture::manifest::PathPattern, cam: &str) -> usize {
    let mut n = 0;
    while m.frame_path(pattern, cam, n).is_file() {
        n += 1;
        if !pattern.has_frame() {
            break;
        }
    }
    n
}

fn draw_points(img: &mut RgbImage, pts: &[(f64, f64)], colour: [f32; 3]) {
    for &(u, v) in pts {
        for dy in -1..=1i64 {
            for dx in -1..=1i64 {
                let (x, y) = (u as i64 + dx, v as i64 + dy);
                if x >= 0 && y >= 0 && x < img.width as i64 && y < img.height as i64 {
                    img.set(x as u32, y as u32, colour);
                }
            }
        }
    }
}

/// Checks a capture (folder or capture.toml): see the module docs.
pub fn check_capture(path: &Path, options: &CheckOptions) -> Result<CheckReport, FileError> {
    let m = Manifest::read(path)?;
    let cameras = read_cameras(&m.cameras)?;
    let (skeleton, motion) = load_skeleton_motion(&m)?;
    let mut report = CheckReport::default();
    let names: Vec<String> = cameras.iter().map(|c| c.name.clone()).collect();
    let err = |camera: Option<&str>, message: String| Finding {
        severity: Severity::Error,
        camera: camera.map(str::to_string),
        message,
        picture: None,
    };
    if motion.dof_count != skeleton.dofs.len() {
        report.findings.push(err(
            None,
            format!(
                "{}: the motion has {} values per frame, the skeleton {} DOFs",
                m.motion.display(),
                motion.dof_count,
                skeleton.dofs.len()
            ),
        ));
        return Ok(report);
    }
    if let Err(e) = m.validate_files(&names, motion.len()) {
        report.findings.push(err(None, e.to_string()));
        return Ok(report);
    }
    // Frame counts agree.
    let counts: Vec<(usize, usize)> = names
        .iter()
        .map(|c| {
            (
                count_frames(&m, &m.images, c),
                count_frames(&m, &m.masks, c),
            )
        })
        .collect();
    let mut all: Vec<usize> = counts.iter().map(|c| c.0).collect();
    all.sort_unstable();
    let typical = all[all.len() / 2];
    for (name, &(ni, nm)) in names.iter().zip(&counts) {
        if ni != typical || nm != ni {
            report.findings.push(err(
                Some(name),
                format!("camera {name}: {ni} image frames and {nm} mask frames, the other cameras {typical}"),
            ));
        }
    }
    // Canonical frame.
    let canonical = motion.frame(m.canonical_frame).to_vec();
    let canon_pts = skeleton_points(&skeleton, &canonical, &m.motion)?;
    let mut usable = vec![true; cameras.len()];
    for (ci, cam) in cameras.iter().enumerate() {
        let mp = m.frame_path(&m.masks, &cam.name, m.canonical_frame);
        let mask = read_mask(&mp)?;
        if mask.width != cam.width || mask.height != cam.height {
            report.findings.push(err(
                Some(&cam.name),
                format!(
                    "camera {}: mask {} is {}x{}, the camera {}x{}",
                    cam.name,
                    mp.display(),
                    mask.width,
                    mask.height,
                    cam.width,
                    cam.height
                ),
            ));
            usable[ci] = false;
            continue;
        }
        if mask.count() == 0 {
            report.findings.push(err(
                Some(&cam.name),
                format!(
                    "camera {}: the canonical-frame mask {} is empty",
                    cam.name,
                    mp.display()
                ),
            ));
            usable[ci] = false;
            continue;
        }
        let (w, h) = (mask.width, mask.height);
        let border = (0..w).any(|x| mask.get(x, 0) || mask.get(x, h - 1))
            || (0..h).any(|y| mask.get(0, y) || mask.get(w - 1, y));
        if border {
            report.findings.push(Finding {
                severity: Severity::Warning,
                camera: Some(cam.name.clone()),
                message: format!("camera {}: the canonical-frame mask touches the image border (subject cut off?)", cam.name),
                picture: None,
            });
        }
        let seen = canon_pts
            .iter()
            .map(|&p| cam.project(p))
            .filter(|q| q.z > 0.0 && cam.contains_pixel(q.x, q.y))
            .count();
        if seen == 0 {
            report.findings.push(err(
                Some(&cam.name),
                format!(
                    "camera {}: no skeleton point projects into the image in the canonical frame",
                    cam.name
                ),
            ));
            usable[ci] = false;
        }
    }
    // Every used frame: image sizes (headers only) and masks (size; non-empty on the
    // frames other than the canonical one, which is checked above).
    let used = m.used_frames();
    let scans: Vec<Vec<FrameProblem>> = cameras
        .par_iter()
        .map(|cam| {
            used.par_iter()
                .flat_map_iter(|&f| scan_frame(&m, cam, f))
                .collect()
        })
        .collect();
    for (ci, (cam, problems)) in cameras.iter().zip(&scans).enumerate() {
        if problems.iter().any(|p| p.kind != ProblemKind::Image) {
            usable[ci] = false;
        }
        for kind in [
            ProblemKind::Image,
            ProblemKind::Mask,
            ProblemKind::Empty,
            ProblemKind::Unreadable,
        ] {
            let of_kind: Vec<&FrameProblem> = problems.iter().filter(|p| p.kind == kind).collect();
            if of_kind.is_empty() {
                continue;
            }
            let shown: Vec<String> = of_kind.iter().take(3).map(|p| p.detail.clone()).collect();
            let more = if of_kind.len() > shown.len() {
                ", …"
            } else {
                ""
            };
            let what = match kind {
                ProblemKind::Image => format!(
                    "{} of {} images are not {}x{} (the camera's size)",
                    of_kind.len(),
                    used.len(),
                    cam.width,
                    cam.height
                ),
                ProblemKind::Mask => format!(
                    "{} of {} masks are not {}x{} (the camera's size)",
                    of_kind.len(),
                    used.len(),
                    cam.width,
                    cam.height
                ),
                ProblemKind::Empty => format!(
                    "{} of {} masks are empty (all background) on frames other than the canonical one",
                    of_kind.len(),
                    used.len()
                ),
                ProblemKind::Unreadable => {
                    format!("{} image or mask files are unreadable", of_kind.len())
                }
            };
            report.findings.push(err(
                Some(&cam.name),
                format!("camera {}: {what}: {}{more}", cam.name, shown.join("; ")),
            ));
        }
    }
    // Sampled frames: masks' inner distance transforms.
    let used = m.used_frames();
    let k = options.sample_frames.max(1).min(used.len());
    let sample: Vec<usize> = (0..k).map(|i| used[i * used.len() / k]).collect();
    let mut depth: Vec<Vec<Image<f32>>> = Vec::new();
    for (ci, cam) in cameras.iter().enumerate() {
        let mut v = Vec::new();
        if usable[ci] {
            for &f in &sample {
                let mask = read_mask(&m.frame_path(&m.masks, &cam.name, f))?;
                v.push(distance_transform(&mask.map(|x| !x)));
            }
        }
        depth.push(v);
    }
    let poses: Vec<Vec<DVec3>> = (0..motion.len())
        .map(|f| skeleton_points(&skeleton, motion.frame(f), &m.motion))
        .collect::<Result<_, _>>()?;
    // Per-camera alignment.
    let r = options.search_radius;
    let mut offsets = Vec::new();
    for (ci, cam) in cameras.iter().enumerate() {
        if !usable[ci] {
            continue;
        }
        let proj: Vec<Vec<(f64, f64)>> = sample
            .iter()
            .map(|&f| {
                poses[f]
                    .iter()
                    .map(|&p| cam.project(p))
                    .filter(|q| q.z > 0.0)
                    .map(|q| (q.x, q.y))
                    .collect()
            })
            .collect();
        let score = |dx: f64, dy: f64| -> f64 {
            let (mut s, mut n) = (0.0, 0usize);
            for (pts, dt) in proj.iter().zip(&depth[ci]) {
                for &(u, v) in pts {
                    s += depth_at(dt, u + dx, v + dy);
                    n += 1;
                }
            }
            s / n.max(1) as f64
        };
        let mut best = (f64::NEG_INFINITY, 0.0, 0.0);
        for dy in -r..=r {
            for dx in -r..=r {
                let s = score(dx as f64, dy as f64);
                if s > best.0 + 1e-9
                    || (s > best.0 - 1e-9
                        && ((dx * dx + dy * dy) as f64) < best.1 * best.1 + best.2 * best.2)
                {
                    best = (s, dx as f64, dy as f64);
                }
            }
        }
        let (mut inside, mut total) = (0usize, 0usize);
        for (pts, dt) in proj.iter().zip(&depth[ci]) {
            for &(u, v) in pts {
                inside += (depth_at(dt, u, v) > 0.0) as usize;
                total += 1;
            }
        }
        let a = CameraAlignment {
            camera: cam.name.clone(),
            best_shift: [best.1, best.2],
            inside: inside as f64 / total.max(1) as f64,
        };
        offsets.push((ci, (best.1 * best.1 + best.2 * best.2).sqrt(), proj));
        report.alignments.push(a);
    }
    let mut mags: Vec<f64> = offsets.iter().map(|o| o.1).collect();
    mags.sort_by(f64::total_cmp);
    let median = mags.get(mags.len() / 2).copied().unwrap_or(0.0);
    let limit = options.pixel_tolerance.max(3.0 * median);
    for (ai, (ci, mag, proj)) in offsets.iter().enumerate() {
        let cam: &Camera = &cameras[*ci];
        let a = &report.alignments[ai];
        if *mag > limit || a.inside < 0.5 {
            let picture = match &options.pictures {
                Some(dir) => {
                    let f = sample[0];
                    let img = read_rgb(&m.frame_path(&m.images, &cam.name, f))?;
                    let mask = read_mask(&m.frame_path(&m.masks, &cam.name, f))?;
                    let mut pic = overlay(&img, &mask);
                    draw_points(&mut pic, &proj[0], [0.0, 1.0, 1.0]);
                    let p = dir.join(format!("camera-{}.png", cam.name));
                    write_rgb(&p, &pic)?;
                    Some(p)
                }
                None => None,
            };
            report.findings.push(Finding {
                severity: Severity::Error,
                camera: Some(cam.name.clone()),
                message: format!(
                    "camera {}: the skeleton projects {:.1} px off the masks (best alignment shift ({:+.0}, {:+.0}) px, {:.0}% of skeleton points inside the masks): calibration or timing of this camera looks off",
                    cam.name, mag, a.best_shift[0], a.best_shift[1], 100.0 * a.inside
                ),
                picture,
            });
        }
    }
    // Timing offset.
    let ms = options.max_shift as i64;
    for s in -ms..=ms {
        let (mut sum, mut n) = (0.0, 0usize);
        for (ci, cam) in cameras.iter().enumerate() {
            if !usable[ci] {
                continue;
            }
            for (si, &f) in sample.iter().enumerate() {
                let g = f as i64 + s;
                if g < 0 || g as usize >= poses.len() {
                    continue;
                }
                for &p in &poses[g as usize] {
                    let q = cam.project(p);
                    if q.z > 0.0 {
                        sum += depth_at(&depth[ci][si], q.x, q.y);
                        n += 1;
                    }
                }
            }
        }
        if n > 0 {
            report.timing_scores.push((s, sum / n as f64));
        }
    }
    let zero = report
        .timing_scores
        .iter()
        .find(|(s, _)| *s == 0)
        .map_or(0.0, |x| x.1);
    if let Some(&(s, best)) = report
        .timing_scores
        .iter()
        .max_by(|a, b| a.1.total_cmp(&b.1).then(b.0.abs().cmp(&a.0.abs())))
        && s != 0
        && best > 1.05 * zero + 1e-6
    {
        report.timing_offset = Some(s);
        report.findings.push(Finding {
            severity: Severity::Error,
            camera: None,
            message: format!(
                "timing: the skeleton fits the masks best with motion frame f{s:+} against image frame f (depth {best:.2} px vs {zero:.2} px at offset 0): the motion looks shifted by {} frame(s)",
                s.abs()
            ),
            picture: None,
        });
    }
    Ok(report)
}
