//! Importing the capture layouts studios have into a vinecs capture (a manifest plus
//! cameras.json, referencing the original files where possible). See docs/import.md.
//!
//! Each layout reader ([`dynacap`], [`zju`], [`easymocap`], [`neus`], [`folder`]) turns
//! a source folder into a [`Source`]: cameras, per-camera frames (a video or a list of
//! files), optional masks, a skeleton and a motion, and, where the source has them,
//! frame roles ([`Splits`], from `frames.json`) and ground-truth meshes.
//! [`write_capture`] then checks frame counts, selects the frame range and stride,
//! decodes videos, undistorts, extracts foreground masks when there are none, maps the
//! frame roles, links the ground truth, and writes the capture.
//!
//! Everything here runs only at `vinecs import` / `vinecs check` time; the stages after
//! import need only the capture itself ([`vinecs_capture`]). Exporters to the layouts
//! (round trips) and the NumPy / video writers they use are behind the `test-support`
//! feature.

pub mod check;
#[cfg(any(test, feature = "test-support"))]
pub mod export;
pub mod foreground;
pub mod layouts;
pub mod npy;
pub mod undistort;
pub mod video;

#[cfg(any(test, feature = "test-support"))]
pub use export::{export_dynacap, export_folder, export_neus, export_zju};
pub use layouts::{dynacap, easymocap, folder, neus, read_splits, zju};

use crate::foreground::{ForegroundMethod, extract, overlay};
use crate::undistort::{undistort_mask, undistort_rgb, undistorted_camera};
use crate::video::{convert_image_to_png, decode_video, probe_video};
use rayon::prelude::*;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vinecs_capture::calibration::write_cameras_json;
use vinecs_capture::image::{
    Image, ImageFormat, Mask, read_labels, read_mask, read_rgb, write_coverage, write_mask,
    write_rgb,
};
use vinecs_capture::manifest::{MANIFEST_NAME, PathPattern};
use vinecs_capture::{Camera, FrameRange, Manifest};
use vinecs_geometry::FileError;
use vinecs_skeleton::{Motion, bvh, skeletool};

/// The frames of one camera in a source layout.
#[derive(Clone, Debug, PartialEq)]
pub enum Frames {
    /// A video file, decoded with ffmpeg.
    Video(PathBuf),
    /// One image file per frame, in frame order.
    Files(Vec<PathBuf>),
}

impl Frames {
    fn describe(&self) -> PathBuf {
        match self {
            Frames::Video(p) => p.clone(),
            Frames::Files(f) => f
                .first()
                .and_then(|p| p.parent())
                .map(Path::to_path_buf)
                .unwrap_or_default(),
        }
    }
}

/// How mask files encode the foreground.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MaskEncoding {
    /// Grey or alpha above 127 (vinecs, DynaCap).
    Half,
    /// Any non-zero value of a single-channel image (ZJU-MoCap's 0/1 masks).
    NonZero,
}

/// One camera of a source layout.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceCamera {
    pub camera: Camera,
    pub images: Frames,
    pub masks: Option<Frames>,
}

/// A capture as found in a source layout.
#[derive(Clone, Debug, PartialEq)]
pub struct Source {
    /// The layout name (`dynacap`, `zju`, `easymocap`, `neus`, `folder`).
    pub kind: String,
    /// The source folder.
    pub root: PathBuf,
    pub cameras: Vec<SourceCamera>,
    pub mask_encoding: MaskEncoding,
    /// Skeleton file (`.skeleton` or `.bvh`), if the layout has one.
    pub skeleton: Option<PathBuf>,
    /// Motion file (`.motion` or `.bvh`), if the layout has one.
    pub motion: Option<PathBuf>,
    /// Canonical, train and test frames given by the source (`frames.json`), in source
    /// frame numbers.
    pub splits: Option<Splits>,
    /// Ground-truth meshes by source frame number (`gt/<frame>.ply`).
    pub truth: BTreeMap<usize, PathBuf>,
    /// The ground-truth canonical (template) mesh, if the source has one.
    pub truth_template: Option<PathBuf>,
}

impl Source {
    /// A source with cameras and files, no splits and no ground truth.
    pub fn new(
        kind: &str,
        root: &Path,
        cameras: Vec<SourceCamera>,
        mask_encoding: MaskEncoding,
        (skeleton, motion): (Option<PathBuf>, Option<PathBuf>),
    ) -> Self {
        Source {
            kind: kind.into(),
            root: root.to_path_buf(),
            cameras,
            mask_encoding,
            skeleton,
            motion,
            splits: None,
            truth: BTreeMap::new(),
            truth_template: None,
        }
    }
}

impl Source {
    /// Multiplies every camera translation by `units_to_metres` (for sources whose
    /// calibration is not in metres).
    pub fn scale_translations(&mut self, units_to_metres: f64) {
        for c in &mut self.cameras {
            c.camera.translation *= units_to_metres;
        }
    }

    /// The source restricted to the named cameras, in that order; an unknown name is an
    /// error listing the cameras there are.
    pub fn select_cameras(&self, names: &[String]) -> Result<Source, FileError> {
        let mut out = self.clone();
        out.cameras = names
            .iter()
            .map(|n| {
                self.cameras
                    .iter()
                    .find(|c| &c.camera.name == n)
                    .cloned()
                    .ok_or_else(|| {
                        FileError::invalid(
                            &self.root,
                            format!(
                                "no camera {n} in the source (cameras: {})",
                                self.cameras
                                    .iter()
                                    .map(|c| c.camera.name.as_str())
                                    .collect::<Vec<_>>()
                                    .join(", ")
                            ),
                        )
                    })
            })
            .collect::<Result<_, _>>()?;
        Ok(out)
    }
}

/// The frame roles a source defines (its `frames.json`), in source frame numbers.
#[derive(Clone, Debug, PartialEq)]
pub struct Splits {
    /// The file they come from, for messages.
    pub file: PathBuf,
    pub canonical: usize,
    pub train: FrameRange,
    pub test: Option<FrameRange>,
}

/// Import settings.
#[derive(Clone, Debug)]
pub struct ImportOptions {
    /// Source frames to import (half-open; all when `None`).
    pub frames: Option<FrameRange>,
    /// Keep every `stride`-th frame of the range.
    pub stride: usize,
    /// The last `test_frames` imported frames become the test range.
    pub test_frames: usize,
    /// Makes masks when the source has none (or always, when `force_foreground`).
    pub foreground: Option<ForegroundMethod>,
    /// Recompute masks even when the source has some.
    pub force_foreground: bool,
    /// Folder of clean background plates `<camera>.png` (background subtraction).
    pub backgrounds: Option<PathBuf>,
    /// Skeleton to use instead of (or when the layout has none) the layout's.
    pub skeleton: Option<PathBuf>,
    /// Motion to use instead of the layout's.
    pub motion: Option<PathBuf>,
    /// Size in metres of one unit of the source's camera translations: NeuS's reader
    /// takes it for the `world_mat` unit, [`Source::scale_translations`] applies it to
    /// other layouts (OpenCV JSON and EasyMocap files are read as metres). Not applied by
    /// [`write_capture`] itself.
    pub units_to_metres: f64,
    /// Import only these cameras (by name, in this order); all when `None`.
    pub cameras: Option<Vec<String>>,
    /// Give the masks anti-aliased edges read from the images ([`foreground::soft_edges`])
    /// against this background, mixed in this space.
    pub soft_edges: Option<(EdgeBackground, foreground::MixSpace)>,
}

/// The background behind the subject, for [`foreground::soft_edges`].
#[derive(Clone, Debug, PartialEq)]
pub enum EdgeBackground {
    /// The clean plates of [`ImportOptions::backgrounds`].
    Plates,
    /// One colour behind every camera (a backdrop, a render's), sRGB in [0, 1].
    Colour([f32; 3]),
}

impl Default for ImportOptions {
    fn default() -> Self {
        ImportOptions {
            frames: None,
            stride: 1,
            test_frames: 0,
            foreground: None,
            force_foreground: false,
            backgrounds: None,
            skeleton: None,
            motion: None,
            units_to_metres: 1.0,
            cameras: None,
            soft_edges: None,
        }
    }
}

/// What an import did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct ImportReport {
    pub manifest: PathBuf,
    pub cameras: usize,
    pub frames: usize,
    /// Image and mask files referenced (symbolic links to the originals).
    pub referenced: usize,
    /// Files written (decoded, converted, undistorted or extracted).
    pub written: usize,
    /// Cameras whose images were undistorted.
    pub undistorted: Vec<String>,
    /// Dropped frames per video: (file, frame index after the gap, frames missing).
    pub dropped: Vec<(PathBuf, usize, usize)>,
    /// Debug overlays of foreground extraction, one per camera.
    pub overlays: Vec<PathBuf>,
    /// Ground-truth meshes referenced (`gt/`), template included.
    pub truth: usize,
    pub warnings: Vec<String>,
}

/// The image size of a PNG or JPEG (header only) or, through ffprobe, of any other image.
pub fn image_size(path: &Path) -> Result<(u32, u32), FileError> {
    if !path.is_file() {
        return Err(FileError::invalid(path, "image file does not exist"));
    }
    if ImageFormat::sniff(path)?.is_some() {
        return vinecs_capture::image::image_size(path);
    }
    let info = probe_video(path)?;
    Ok((info.width, info.height))
}

fn is_png(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png"))
}

fn is_jpeg(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("jpg") || e.eq_ignore_ascii_case("jpeg"))
}

/// `path` relative to `base` when it lies inside `base`; otherwise `path` made absolute,
/// so a manifest that references files outside its folder (an imported capture's BVH,
/// like its frames' absolute symlinks) still finds them after the folder is moved.
pub fn relative_to(path: &Path, base: &Path) -> PathBuf {
    let (Ok(p), Ok(b)) = (std::path::absolute(path), std::path::absolute(base)) else {
        return path.to_path_buf();
    };
    match p.strip_prefix(&b) {
        Ok(inside) => inside.to_path_buf(),
        Err(_) => p,
    }
}

fn frame_count(frames: &Frames) -> Result<(usize, Vec<(usize, usize)>), FileError> {
    match frames {
        Frames::Video(p) => {
            let info = probe_video(p)?;
            Ok((info.frames, info.dropped))
        }
        Frames::Files(f) => Ok((f.len(), Vec::new())),
    }
}

/// A PNG or JPEG read in-process; any other still format converted by ffmpeg.
fn read_any_rgb(path: &Path, scratch: &Path) -> Result<vinecs_capture::image::RgbImage, FileError> {
    if ImageFormat::sniff(path)?.is_some() {
        read_rgb(path)
    } else {
        convert_image_to_png(path, scratch)?;
        let img = read_rgb(scratch);
        let _ = std::fs::remove_file(scratch);
        img
    }
}

/// The clean background plate `<backgrounds>/<camera>.png` of `cam`, undistorted, for
/// `what` (named in the error when the folder or the plate is missing or the wrong size).
fn background_plate(
    options: &ImportOptions,
    root: &Path,
    cam: &Camera,
    what: &str,
) -> Result<vinecs_capture::image::RgbImage, FileError> {
    let dir = options.backgrounds.as_ref().ok_or_else(|| {
        FileError::invalid(
            root,
            format!("{what} needs --backgrounds <folder of <camera>.png plates>"),
        )
    })?;
    let p = dir.join(format!("{}.png", cam.name));
    if !p.is_file() {
        return Err(FileError::invalid(
            &p,
            format!("camera {}: background plate does not exist", cam.name),
        ));
    }
    let plate = undistort_rgb(&read_rgb(&p)?, cam);
    if (plate.width, plate.height) != (cam.width, cam.height) {
        return Err(FileError::invalid(
            &p,
            format!(
                "camera {}: plate is {}x{}, the camera {}x{}",
                cam.name, plate.width, plate.height, cam.width, cam.height
            ),
        ));
    }
    Ok(plate)
}

fn read_any_mask(path: &Path, enc: MaskEncoding, scratch: &Path) -> Result<Mask, FileError> {
    let converted = ImageFormat::sniff(path)?.is_none();
    let png_path = if converted {
        convert_image_to_png(path, scratch)?;
        scratch.to_path_buf()
    } else {
        path.to_path_buf()
    };
    let m = match enc {
        MaskEncoding::Half => read_mask(&png_path),
        MaskEncoding::NonZero => match read_labels(&png_path) {
            Ok(l) => Ok(l.map(|v| v > 0)),
            Err(_) => read_mask(&png_path),
        },
    };
    if converted {
        let _ = std::fs::remove_file(scratch);
    }
    m
}

fn link_or_copy(src: &Path, dst: &Path) -> Result<(), FileError> {
    if let Some(d) = dst.parent() {
        std::fs::create_dir_all(d).map_err(|e| FileError::io(d, e))?;
    }
    let _ = std::fs::remove_file(dst);
    let abs = std::fs::canonicalize(src).map_err(|e| FileError::io(src, e))?;
    #[cfg(unix)]
    {
        std::os::unix::fs::symlink(&abs, dst).map_err(|e| FileError::io(dst, e))
    }
    #[cfg(not(unix))]
    {
        std::fs::copy(&abs, dst)
            .map(|_| ())
            .map_err(|e| FileError::io(dst, e))
    }
}

/// Selected source frame indices.
fn selection(range: FrameRange, stride: usize) -> Vec<usize> {
    range.frames().step_by(stride.max(1)).collect()
}

fn load_motion_rows(path: &Path) -> Result<usize, FileError> {
    if is_bvh(path) {
        Ok(bvh::read_bvh(path)?.frame_count)
    } else {
        Ok(skeletool::read_motion(path)?.len())
    }
}

fn is_bvh(path: &Path) -> bool {
    path.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("bvh"))
}

/// Writes the motion rows `frames` of `src` to `dst` (same format).
fn write_motion_subset(src: &Path, dst: &Path, frames: &[usize]) -> Result<(), FileError> {
    if is_bvh(src) {
        let mut file = bvh::read_bvh(src)?;
        let n = file.channel_count();
        let values = frames
            .iter()
            .flat_map(|&f| file.values[f * n..(f + 1) * n].to_vec())
            .collect();
        file.values = values;
        file.frame_count = frames.len();
        bvh::write_bvh(dst, &file)
    } else {
        let m = skeletool::read_motion(src)?;
        let mut out = Motion::new(m.dof_count);
        out.frame_time = m.frame_time;
        for (k, &f) in frames.iter().enumerate() {
            out.push(k as i64, m.frame(f));
        }
        skeletool::write_motion(dst, &out)
    }
}

fn mesh_ext(p: &Path) -> String {
    p.extension()
        .map(|e| e.to_string_lossy().to_ascii_lowercase())
        .unwrap_or_else(|| "ply".into())
}

/// Canonical, train and test frames of an import, in imported frame numbers.
struct Roles {
    canonical: usize,
    train: FrameRange,
    test: Option<FrameRange>,
}

/// The imported frames' roles: from the source's splits (mapped through the selection
/// `frames` of source frame numbers), else frame 0 canonical and the last
/// `--test-frames` frames as test.
fn frame_roles(
    source: &Source,
    frames: &[usize],
    options: &ImportOptions,
    available: usize,
) -> Result<Roles, FileError> {
    let n = frames.len();
    let Some(sp) = &source.splits else {
        let test_frames = options.test_frames.min(n.saturating_sub(1));
        return Ok(Roles {
            canonical: 0,
            train: FrameRange {
                start: 0,
                end: n - test_frames,
            },
            test: (test_frames > 0).then_some(FrameRange {
                start: n - test_frames,
                end: n,
            }),
        });
    };
    let bad = |m: String| FileError::invalid(&sp.file, m);
    if options.test_frames > 0 {
        return Err(bad(
            "this file defines the test frames; drop --test-frames (or edit the ranges in capture.toml after import)".into(),
        ));
    }
    let last = [Some(sp.train), sp.test]
        .into_iter()
        .flatten()
        .map(|r| r.end - 1)
        .chain([sp.canonical])
        .max()
        .unwrap_or(0);
    if last >= available {
        return Err(bad(format!(
            "frame {last} is named but the cameras have {available} frames"
        )));
    }
    let canonical = frames
        .iter()
        .position(|&f| f == sp.canonical)
        .ok_or_else(|| {
            bad(format!(
                "the canonical frame {} is not among the imported frames (--frames / --stride)",
                sp.canonical
            ))
        })?;
    let mapped = |r: FrameRange| -> Option<FrameRange> {
        let ks: Vec<usize> = (0..n)
            .filter(|&k| r.frames().contains(&frames[k]))
            .collect();
        Some(FrameRange {
            start: *ks.first()?,
            end: ks.last()? + 1,
        })
    };
    let train = mapped(sp.train).ok_or_else(|| {
        bad(format!(
            "none of the train frames {} is among the imported frames",
            sp.train
        ))
    })?;
    let test = sp.test.and_then(mapped);
    Ok(Roles {
        canonical,
        train,
        test,
    })
}

/// Imports `source` into the capture folder `out`: see the module docs.
pub fn write_capture(
    source: &Source,
    out: &Path,
    options: &ImportOptions,
) -> Result<ImportReport, FileError> {
    write_capture_with_progress(source, out, options, &|_, _| {})
}

/// [`write_capture`], calling `progress(cameras done, cameras)` as each camera's frames
/// are written (for a progress bar).
pub fn write_capture_with_progress(
    source: &Source,
    out: &Path,
    options: &ImportOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<ImportReport, FileError> {
    let mut report = ImportReport::default();
    let cameras_done = std::sync::atomic::AtomicUsize::new(0);
    let selected;
    let source = match &options.cameras {
        Some(names) => {
            selected = source.select_cameras(names)?;
            &selected
        }
        None => source,
    };
    if source.cameras.is_empty() {
        return Err(FileError::invalid(
            &source.root,
            "the source has no cameras",
        ));
    }
    let skeleton = options
        .skeleton
        .clone()
        .or_else(|| source.skeleton.clone())
        .ok_or_else(|| {
            FileError::invalid(
                &source.root,
                format!(
                    "the {} layout has no skeleton here: pass --skeleton (a .skeleton or .bvh)",
                    source.kind
                ),
            )
        })?;
    let motion = options
        .motion
        .clone()
        .or_else(|| source.motion.clone())
        .or_else(|| is_bvh(&skeleton).then(|| skeleton.clone()))
        .ok_or_else(|| {
            FileError::invalid(
                &source.root,
                format!(
                    "the {} layout has no motion here: pass --motion (a .motion or .bvh)",
                    source.kind
                ),
            )
        })?;
    for p in [&skeleton, &motion] {
        if !p.is_file() {
            return Err(FileError::invalid(p, "file does not exist"));
        }
    }
    // Every camera has its frames, and they agree in number.
    let mut counts = Vec::new();
    for sc in &source.cameras {
        if let Frames::Video(p) = &sc.images
            && !p.is_file()
        {
            return Err(FileError::invalid(
                p,
                format!("camera {}: video file does not exist", sc.camera.name),
            ));
        }
        let (n, dropped) = frame_count(&sc.images)?;
        if n == 0 {
            return Err(FileError::invalid(
                &sc.images.describe(),
                format!("camera {}: no frames", sc.camera.name),
            ));
        }
        for (at, missing) in dropped {
            report.dropped.push((sc.images.describe(), at, missing));
            report.warnings.push(format!(
                "{}: {missing} frame(s) dropped before frame {at} (timestamp gap)",
                sc.images.describe().display()
            ));
        }
        if let Some(m) = &sc.masks {
            if let Frames::Video(p) = m
                && !p.is_file()
            {
                return Err(FileError::invalid(
                    p,
                    format!("camera {}: mask video does not exist", sc.camera.name),
                ));
            }
            let (nm, _) = frame_count(m)?;
            if nm != n {
                return Err(FileError::invalid(
                    &m.describe(),
                    format!(
                        "camera {}: {nm} mask frames but {n} image frames in {}",
                        sc.camera.name,
                        sc.images.describe().display()
                    ),
                ));
            }
        }
        counts.push(n);
    }
    let mut sorted = counts.clone();
    sorted.sort_unstable();
    let typical = sorted[sorted.len() / 2];
    if let Some(i) = counts.iter().position(|&n| n != typical) {
        let sc = &source.cameras[i];
        return Err(FileError::invalid(
            &sc.images.describe(),
            format!(
                "camera {} has {} frames, the other cameras {typical} (mismatched frame counts: {})",
                sc.camera.name,
                counts[i],
                source
                    .cameras
                    .iter()
                    .zip(&counts)
                    .map(|(c, n)| format!("{} {n}", c.camera.name))
                    .collect::<Vec<_>>()
                    .join(", ")
            ),
        ));
    }
    let range = options.frames.unwrap_or(FrameRange {
        start: 0,
        end: typical,
    });
    if range.end > typical {
        return Err(FileError::invalid(
            &source.cameras[0].images.describe(),
            format!("frames {range} requested but the cameras have {typical} frames"),
        ));
    }
    let motion_rows = load_motion_rows(&motion)?;
    let frames = selection(range, options.stride);
    if let Some(&last) = frames.last()
        && last >= motion_rows
    {
        return Err(FileError::invalid(
            &motion,
            format!("the motion has {motion_rows} frames but frame {last} is imported"),
        ));
    }
    let n = frames.len();
    if n == 0 {
        return Err(FileError::invalid(
            &source.root,
            format!(
                "no frames selected ({range} with stride {})",
                options.stride
            ),
        ));
    }
    let roles = frame_roles(source, &frames, options, typical)?;
    // JPEG frames are referenced as they are when every camera has them and none needs
    // undistortion; otherwise frames are referenced (PNG) or written as PNG.
    let jpeg_frames = source.cameras.iter().all(|sc| {
        sc.camera.distortion.is_zero()
            && matches!(&sc.images, Frames::Files(f) if f.iter().all(|p| is_jpeg(p)))
    });
    let frame_ext = if jpeg_frames { "jpg" } else { "png" };
    if !source.truth.is_empty() || source.truth_template.is_some() {
        let exts: std::collections::BTreeSet<String> = source
            .truth
            .values()
            .chain(&source.truth_template)
            .map(|p| mesh_ext(p))
            .collect();
        if exts.len() > 1 {
            return Err(FileError::invalid(
                &source.root,
                format!(
                    "ground-truth meshes mix file types ({}): use one",
                    exts.into_iter().collect::<Vec<_>>().join(", ")
                ),
            ));
        }
    }
    std::fs::create_dir_all(out).map_err(|e| FileError::io(out, e))?;
    let identity = frames.iter().enumerate().all(|(k, &f)| k == f);
    let motion_out = if identity {
        motion.clone()
    } else {
        let ext = motion
            .extension()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        let p = out.join(format!("motion.{ext}"));
        write_motion_subset(&motion, &p, &frames)?;
        p
    };
    let skeleton_out = if is_bvh(&skeleton) && skeleton == motion {
        // A BVH holds both: the (possibly resampled) motion file is the skeleton too.
        motion_out.clone()
    } else {
        skeleton.clone()
    };

    let images = PathPattern::parse(&format!("images/{{camera}}/{{frame:06}}.{frame_ext}"))
        .expect("a valid pattern");
    let masks = PathPattern::parse("masks/{camera}/{frame:06}.png").unwrap();
    let need_masks = options.force_foreground || source.cameras.iter().any(|c| c.masks.is_none());
    if need_masks && options.foreground.is_none() {
        let cams: Vec<&str> = source
            .cameras
            .iter()
            .filter(|c| c.masks.is_none())
            .map(|c| c.camera.name.as_str())
            .collect();
        return Err(FileError::invalid(
            &source.root,
            format!(
                "no foreground masks for camera(s) {}: pass --foreground background (with --backgrounds) or --foreground chroma",
                cams.join(", ")
            ),
        ));
    }
    struct CamResult {
        referenced: usize,
        written: usize,
        overlay: Option<PathBuf>,
        undistorted: bool,
    }
    let results: Vec<Result<CamResult, FileError>> = source
        .cameras
        .par_iter()
        .map(|sc| -> Result<CamResult, FileError> {
            let cam = &sc.camera;
            let distorted = !cam.distortion.is_zero();
            let mut r = CamResult {
                referenced: 0,
                written: 0,
                overlay: None,
                undistorted: distorted,
            };
            let img_dir = out.join("images").join(&cam.name);
            let mask_dir = out.join("masks").join(&cam.name);
            let scratch = out.join(format!(".scratch-{}.png", cam.name));
            let sub = FrameRange {
                start: range.start,
                end: range.end,
            };
            let check_image_size = |(w, h): (u32, u32), what: &Path| -> Result<(), FileError> {
                if (w, h) != (cam.width, cam.height) {
                    return Err(FileError::invalid(
                        what,
                        format!(
                            "camera {}: image is {w}x{h}, the camera {}x{}",
                            cam.name, cam.width, cam.height
                        ),
                    ));
                }
                Ok(())
            };
            // Images.
            match &sc.images {
                Frames::Video(p) => {
                    let got = decode_video(p, &img_dir, Some(sub), options.stride)?;
                    if got != n {
                        return Err(FileError::invalid(
                            p,
                            format!("decoded {got} frames, expected {n}"),
                        ));
                    }
                    r.written += n;
                    check_image_size(image_size(&img_dir.join("000000.png"))?, p)?;
                    if distorted {
                        for k in 0..n {
                            let f = img_dir.join(format!("{k:06}.png"));
                            write_rgb(&f, &undistort_rgb(&read_rgb(&f)?, cam))?;
                        }
                    }
                }
                Frames::Files(files) => {
                    for (k, &f) in frames.iter().enumerate() {
                        let src = &files[f];
                        let dst = img_dir.join(format!("{k:06}.{frame_ext}"));
                        let reference = !distorted && (jpeg_frames || is_png(src));
                        if reference {
                            let size = image_size(src)?;
                            check_image_size(size, src)?;
                            link_or_copy(src, &dst)?;
                            r.referenced += 1;
                        } else {
                            let img = read_any_rgb(src, &scratch)?;
                            check_image_size((img.width, img.height), src)?;
                            write_rgb(&dst, &undistort_rgb(&img, cam))?;
                            r.written += 1;
                        }
                    }
                }
            }
            // Masks.
            let referenced_before_masks = r.referenced;
            let check_size = |m: &Mask, what: &Path| -> Result<(), FileError> {
                if m.width != cam.width || m.height != cam.height {
                    return Err(FileError::invalid(
                        what,
                        format!(
                            "camera {}: mask is {}x{}, the camera {}x{}",
                            cam.name, m.width, m.height, cam.width, cam.height
                        ),
                    ));
                }
                Ok(())
            };
            match (&sc.masks, options.force_foreground) {
                (Some(Frames::Video(p)), false) => {
                    let tmp = out.join(format!(".fg-{}", cam.name));
                    let got = decode_video(p, &tmp, Some(sub), options.stride)?;
                    if got != n {
                        return Err(FileError::invalid(
                            p,
                            format!("decoded {got} mask frames, expected {n}"),
                        ));
                    }
                    for k in 0..n {
                        let f = tmp.join(format!("{k:06}.png"));
                        let m = read_mask(&f)?;
                        check_size(&m, p)?;
                        write_mask(
                            &mask_dir.join(format!("{k:06}.png")),
                            &undistort_mask(&m, cam),
                        )?;
                    }
                    let _ = std::fs::remove_dir_all(&tmp);
                    r.written += n;
                }
                (Some(Frames::Files(files)), false) => {
                    for (k, &f) in frames.iter().enumerate() {
                        let src = &files[f];
                        let dst = mask_dir.join(format!("{k:06}.png"));
                        if is_png(src) && !distorted && source.mask_encoding == MaskEncoding::Half {
                            if !src.is_file() {
                                return Err(FileError::invalid(src, "mask file does not exist"));
                            }
                            link_or_copy(src, &dst)?;
                            r.referenced += 1;
                        } else {
                            let m = read_any_mask(src, source.mask_encoding, &scratch)?;
                            check_size(&m, src)?;
                            write_mask(&dst, &undistort_mask(&m, cam))?;
                            r.written += 1;
                        }
                    }
                }
                _ => {
                    let method = options.foreground.as_ref().expect("checked above");
                    let plate = match method {
                        ForegroundMethod::Background(_) => Some(background_plate(
                            options,
                            &source.root,
                            cam,
                            "background subtraction",
                        )?),
                        ForegroundMethod::Chroma(_) => None,
                    };
                    for k in 0..n {
                        let ip = img_dir.join(format!("{k:06}.{frame_ext}"));
                        let img = read_rgb(&ip)?;
                        let m = extract(&img, plate.as_ref(), method)
                            .map_err(|msg| FileError::invalid(&ip, msg))?;
                        write_mask(&mask_dir.join(format!("{k:06}.png")), &m)?;
                        if k == 0 {
                            let o = out.join("foreground").join(format!("{}.png", cam.name));
                            write_rgb(&o, &overlay(&img, &m))?;
                            r.overlay = Some(o);
                        }
                    }
                    r.written += n;
                }
            }
            if let Some((background, space)) = &options.soft_edges {
                let plate = match background {
                    EdgeBackground::Colour(c) => Image::new(cam.width, cam.height, *c),
                    EdgeBackground::Plates => {
                        background_plate(options, &source.root, cam, "soft edges from plates")?
                    }
                };
                for k in 0..n {
                    let mp = mask_dir.join(format!("{k:06}.png"));
                    let img = read_rgb(&img_dir.join(format!("{k:06}.{frame_ext}")))?;
                    let soft = foreground::soft_edges(&read_mask(&mp)?, &img, &plate, *space);
                    // Written over the mask (a link to the source's is replaced, not followed).
                    write_coverage(&mp, &soft)?;
                }
                // The masks are written now, not referenced.
                r.referenced = referenced_before_masks;
                r.written += n;
            }
            Ok(r)
        })
        .inspect(|_| {
            let done = cameras_done.fetch_add(1, std::sync::atomic::Ordering::Relaxed) + 1;
            progress(done, source.cameras.len());
        })
        .collect();
    for (sc, r) in source.cameras.iter().zip(results) {
        let r = r?;
        report.referenced += r.referenced;
        report.written += r.written;
        report.overlays.extend(r.overlay);
        if r.undistorted {
            report.undistorted.push(sc.camera.name.clone());
        }
    }
    let cameras: Vec<Camera> = source
        .cameras
        .iter()
        .map(|c| undistorted_camera(&c.camera))
        .collect();
    let mut distances: Vec<f64> = cameras.iter().map(|c| c.centre().length()).collect();
    distances.sort_by(f64::total_cmp);
    let median = distances[distances.len() / 2];
    if median > 100.0 {
        report.warnings.push(format!(
            "the cameras are a median {median:.0} m from the world origin: are the translations in millimetres? (pass --units-to-metres 0.001)"
        ));
    }
    let cameras_path = out.join("cameras.json");
    write_cameras_json(&cameras_path, &cameras)?;
    // Ground truth: gt/<imported frame>.<ext> and gt/template.<ext>, linked to the source's.
    let mut truth = None;
    let mut truth_template = None;
    for (k, &f) in frames.iter().enumerate() {
        if let Some(src) = source.truth.get(&f) {
            let ext = mesh_ext(src);
            link_or_copy(src, &out.join("gt").join(format!("{k:06}.{ext}")))?;
            report.truth += 1;
            truth = Some(
                PathPattern::parse(&format!("gt/{{frame:06}}.{ext}")).expect("a valid pattern"),
            );
        }
    }
    if let Some(src) = &source.truth_template {
        let dst = out.join("gt").join(format!("template.{}", mesh_ext(src)));
        link_or_copy(src, &dst)?;
        report.truth += 1;
        truth_template = Some(dst);
    }
    let manifest_path = out.join(MANIFEST_NAME);
    let manifest = Manifest {
        path: manifest_path.clone(),
        root: out.to_path_buf(),
        name: out
            .file_name()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| source.kind.clone()),
        cameras: cameras_path,
        skeleton: out.join(relative_to(&skeleton_out, out)),
        motion: out.join(relative_to(&motion_out, out)),
        images,
        masks,
        labels: None,
        truth,
        truth_template,
        canonical_frame: roles.canonical,
        train: roles.train,
        test: roles.test,
    };
    manifest.write()?;
    report.manifest = manifest_path;
    report.cameras = cameras.len();
    report.frames = n;
    Ok(report)
}
