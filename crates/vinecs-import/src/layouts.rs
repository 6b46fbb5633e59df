//! The dataset layouts' readers: a source folder → a [`Source`] (the exporters, for round
//! trips, are in `export`, feature `test-support`).

use crate::npy::{NdArray, NpyContent, PyValue, read_npy, read_npz};
use crate::{Frames, MaskEncoding, Source, SourceCamera, Splits, image_size};
use glam::{DMat3, DVec3};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vinecs_capture::calibration::{read_cameras, read_cameras_with};
use vinecs_capture::{Camera, Distortion, FrameRange, OPENCV_PIXEL_SHIFT};
use vinecs_geometry::FileError;
use vinecs_geometry::io::read_text;

fn sorted_files(dir: &Path, exts: &[&str]) -> Vec<PathBuf> {
    let mut v: Vec<PathBuf> = std::fs::read_dir(dir)
        .into_iter()
        .flatten()
        .flatten()
        .map(|e| e.path())
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .is_some_and(|e| exts.iter().any(|x| e.eq_ignore_ascii_case(x)))
        })
        .collect();
    v.sort();
    v
}

const IMAGE_EXTS: &[&str] = &["png", "jpg", "jpeg", "bmp", "tif", "tiff"];
const VIDEO_EXTS: &[&str] = &["avi", "mp4", "mkv", "mov"];

/// `root/name` when it exists, else the first file of `root` with extension `ext`.
fn preferred_file(root: &Path, name: &str, ext: &str) -> Option<PathBuf> {
    let preferred = root.join(name);
    if preferred.is_file() {
        return Some(preferred);
    }
    sorted_files(root, &[ext]).into_iter().next()
}

fn find_skeleton_motion(root: &Path) -> (Option<PathBuf>, Option<PathBuf>) {
    let skel = sorted_files(root, &["skeleton"]).into_iter().next();
    let motion = sorted_files(root, &["motion"]).into_iter().next();
    let bvh = sorted_files(root, &["bvh"]).into_iter().next();
    match (skel, motion, bvh) {
        (Some(s), m, b) => (Some(s), m.or(b)),
        (None, m, Some(b)) => (Some(b.clone()), m.or(Some(b))),
        (None, m, None) => (None, m),
    }
}

/// Frames of one camera stored as `<dir>/<stem>.<video ext>` or `<dir>/<stem>/` images.
fn video_or_folder(dir: &Path, stem: &str) -> Option<Frames> {
    for ext in VIDEO_EXTS {
        let p = dir.join(format!("{stem}.{ext}"));
        if p.is_file() {
            return Some(Frames::Video(p));
        }
    }
    let folder = dir.join(stem);
    let files = sorted_files(&folder, IMAGE_EXTS);
    (!files.is_empty()).then_some(Frames::Files(files))
}

/// The DynaCap / Skeletool layout: a `.calibration` (`cameras.calibration` preferred),
/// `img/c_<camera>.avi` (or `.mp4`, or a folder `img/c_<camera>/` of images),
/// optional foreground videos `fg/c_<camera>.avi`, a `.skeleton` and a `.motion`.
pub fn dynacap(root: &Path) -> Result<Source, FileError> {
    let calib = preferred_file(root, "cameras.calibration", "calibration")
        .ok_or_else(|| FileError::invalid(root, "no .calibration file (DynaCap layout)"))?;
    let cams = read_cameras(&calib)?;
    let mut cameras = Vec::new();
    for camera in cams {
        let stem = format!("c_{}", camera.name);
        let images = video_or_folder(&root.join("img"), &stem).ok_or_else(|| {
            FileError::invalid(
                &root.join("img").join(format!("{stem}.avi")),
                format!(
                    "camera {}: missing video (or image folder img/{stem}/)",
                    camera.name
                ),
            )
        })?;
        let masks = video_or_folder(&root.join("fg"), &stem);
        cameras.push(SourceCamera {
            camera,
            images,
            masks,
        });
    }
    Ok(Source::new(
        "dynacap",
        root,
        cameras,
        MaskEncoding::Half,
        find_skeleton_motion(root),
    ))
}

fn array_at(v: &PyValue, key: &str, i: usize, path: &Path) -> Result<NdArray, FileError> {
    let list = v
        .get(key)
        .ok_or_else(|| FileError::invalid(path, format!("annots['cams'] has no '{key}'")))?;
    let items = list.items().ok_or_else(|| {
        FileError::invalid(
            path,
            format!(
                "annots['cams']['{key}'] is a {}, expected a list",
                list.type_name()
            ),
        )
    })?;
    items.get(i).and_then(|x| x.to_array()).ok_or_else(|| {
        FileError::invalid(
            path,
            format!("annots['cams']['{key}'][{i}] is not a numeric array"),
        )
    })
}

/// The ZJU-MoCap layout: `annots.npy` (a pickled dict: `cams` with lists `K` (3×3),
/// `D` (5), `R` (3×3), `T` (3, millimetres) per camera, and `ims`, one
/// `{'ims': [path per camera]}` per frame, relative to the folder), masks at
/// `mask/<image path>.png` (or `mask_cihp/`), 0/1 valued. A `.skeleton`/`.motion` or
/// `.bvh` in the folder is used if present.
pub fn zju(root: &Path) -> Result<Source, FileError> {
    let path = root.join("annots.npy");
    if !path.is_file() && find_easymocap(root).is_some() {
        let mut s = easymocap(root)?;
        s.kind = "zju".into();
        return Ok(s);
    }
    let content = read_npy(&path)?;
    let NpyContent::Object(obj) = content else {
        return Err(FileError::invalid(
            &path,
            "annots.npy holds a numeric array, expected a pickled dict",
        ));
    };
    let annots = match &obj {
        PyValue::ObjectArray(_, items) if items.len() == 1 => &items[0],
        other => other,
    };
    let cams = annots.get("cams").ok_or_else(|| {
        FileError::invalid(
            &path,
            format!(
                "expected a dict with 'cams', found a {}",
                annots.type_name()
            ),
        )
    })?;
    let count = cams
        .get("K")
        .and_then(|k| k.items())
        .map(|k| k.len())
        .ok_or_else(|| FileError::invalid(&path, "annots['cams']['K'] is missing or not a list"))?;
    let ims: Vec<Vec<String>> = match annots.get("ims").and_then(|v| v.items()) {
        Some(frames) => frames
            .iter()
            .enumerate()
            .map(|(f, fr)| {
                fr.get("ims")
                    .and_then(|l| l.items())
                    .map(|l| {
                        l.iter()
                            .filter_map(|s| match s {
                                PyValue::Str(s) => Some(s.clone()),
                                _ => None,
                            })
                            .collect::<Vec<_>>()
                    })
                    .filter(|l| l.len() == count)
                    .ok_or_else(|| {
                        FileError::invalid(
                            &path,
                            format!("annots['ims'][{f}]['ims'] is not a list of {count} paths"),
                        )
                    })
            })
            .collect::<Result<_, _>>()?,
        None => {
            return Err(FileError::invalid(
                &path,
                "annots has no 'ims' list of frames",
            ));
        }
    };
    if ims.is_empty() {
        return Err(FileError::invalid(&path, "annots['ims'] is empty"));
    }
    let mut cameras = Vec::new();
    for i in 0..count {
        let k = array_at(cams, "K", i, &path)?;
        let r = array_at(cams, "R", i, &path)?;
        let t = array_at(cams, "T", i, &path)?;
        let d = array_at(cams, "D", i, &path).ok();
        if k.len() != 9 || r.len() != 9 || t.len() != 3 {
            return Err(FileError::invalid(
                &path,
                format!(
                    "camera {i}: K, R must be 3×3 and T 3 values (found {}, {}, {})",
                    k.len(),
                    r.len(),
                    t.len()
                ),
            ));
        }
        let mut dist = [0.0; 5];
        if let Some(d) = d {
            for (slot, v) in dist.iter_mut().zip(&d.data) {
                *slot = *v;
            }
        }
        let first = root.join(&ims[0][i]);
        let name = Path::new(&ims[0][i])
            .parent()
            .and_then(|p| p.file_name())
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_else(|| format!("{i:02}"));
        let (width, height) = image_size(&first)?;
        let rm = &r.data;
        let kd = &k.data;
        let camera = Camera::from_opencv(
            &name,
            width,
            height,
            [
                [kd[0], kd[1], kd[2]],
                [kd[3], kd[4], kd[5]],
                [kd[6], kd[7], kd[8]],
            ],
            DMat3::from_cols_array(&[
                rm[0], rm[3], rm[6], rm[1], rm[4], rm[7], rm[2], rm[5], rm[8],
            ]),
            DVec3::new(t.data[0], t.data[1], t.data[2]) * 1e-3,
            Distortion::from_array(dist),
        )
        .map_err(|m| FileError::invalid(&path, format!("camera {i} ({name}): {m}")))?;
        let images = Frames::Files(ims.iter().map(|f| root.join(&f[i])).collect());
        let mask_for = |dir: &str| -> Vec<PathBuf> {
            ims.iter()
                .map(|f| root.join(dir).join(Path::new(&f[i]).with_extension("png")))
                .collect()
        };
        let masks = ["mask", "mask_cihp"]
            .iter()
            .map(|d| mask_for(d))
            .find(|m| m[0].is_file())
            .map(Frames::Files);
        cameras.push(SourceCamera {
            camera,
            images,
            masks,
        });
    }
    Ok(Source::new(
        "zju",
        root,
        cameras,
        MaskEncoding::NonZero,
        find_skeleton_motion(root),
    ))
}

/// Decomposes a 3×4 projection `P = λ K [R | t]` (rows) into `K` (upper triangular,
/// positive diagonal, `K₂₂ = 1`), a rotation `R` (det +1) and `t` by RQ decomposition.
pub fn decompose_projection(p: [[f64; 4]; 3]) -> Result<(DMat3, DMat3, DVec3), String> {
    let mut rows: Vec<DVec3> = (0..3)
        .map(|i| DVec3::new(p[i][0], p[i][1], p[i][2]))
        .collect();
    let mut last = DVec3::new(p[0][3], p[1][3], p[2][3]);
    let det = rows[0].dot(rows[1].cross(rows[2]));
    if !det.is_finite() || det.abs() < 1e-300 {
        return Err("projection matrix is singular".into());
    }
    if det < 0.0 {
        rows.iter_mut().for_each(|r| *r = -*r);
        last = -last;
    }
    let k22 = rows[2].length();
    let r3 = rows[2] / k22;
    let k12 = rows[1].dot(r3);
    let r2u = rows[1] - k12 * r3;
    let k11 = r2u.length();
    let r2 = r2u / k11;
    let k02 = rows[0].dot(r3);
    let k01 = rows[0].dot(r2);
    let r1u = rows[0] - k01 * r2 - k02 * r3;
    let k00 = r1u.length();
    let r1 = r1u / k00;
    let k = DMat3::from_cols(
        DVec3::new(k00, 0.0, 0.0),
        DVec3::new(k01, k11, 0.0),
        DVec3::new(k02, k12, k22),
    ) * (1.0 / k22);
    let r = DMat3::from_cols(r1, r2, r3).transpose();
    // last = λ K t  with λ = k22 (K normalized above).
    let t = k.inverse() * (last / k22);
    Ok((k, r, t))
}

fn mat4(a: &NdArray) -> Option<[[f64; 4]; 4]> {
    if a.len() != 16 {
        return None;
    }
    Some(std::array::from_fn(|i| {
        std::array::from_fn(|j| a.data[i * 4 + j])
    }))
}

/// The NeuS / IDR layout: `cameras_sphere.npz` with `world_mat_<i>` (the 4×4 projection
/// `K [R | t]` of the original world) and `scale_mat_<i>` (normalized unit sphere →
/// world), `image/*.png` (image `i` is camera `i`, one frame) and `mask/*.png`.
/// Cameras are decomposed from `P = world_mat · scale_mat` (NeuS's cameras, in the unit
/// sphere) and brought back to the world with the scale matrix (`X = s X̂ + c`:
/// `R = R̂`, `t = s t̂ − R̂ c`), then to metres with `units_to_metres`.
pub fn neus(root: &Path, units_to_metres: f64) -> Result<Source, FileError> {
    let path = root.join("cameras_sphere.npz");
    let arrays = read_npz(&path)?;
    let get = |name: &str| arrays.iter().find(|(n, _)| n == name).map(|(_, a)| a);
    let images = sorted_files(&root.join("image"), IMAGE_EXTS);
    if images.is_empty() {
        return Err(FileError::invalid(
            &root.join("image"),
            "no images (NeuS layout: image/000.png …)",
        ));
    }
    let masks = sorted_files(&root.join("mask"), IMAGE_EXTS);
    let mut cameras = Vec::new();
    for (i, img) in images.iter().enumerate() {
        let bad = |m: String| FileError::invalid(&path, format!("camera {i}: {m}"));
        let w = get(&format!("world_mat_{i}"))
            .and_then(mat4)
            .ok_or_else(|| bad(format!("world_mat_{i} is missing or not 4×4")))?;
        let s = match get(&format!("scale_mat_{i}")) {
            Some(a) => mat4(a).ok_or_else(|| bad(format!("scale_mat_{i} is not 4×4")))?,
            None => std::array::from_fn(|r| std::array::from_fn(|c| (r == c) as u8 as f64)),
        };
        let scale = s[0][0];
        let similar = scale > 0.0
            && (s[1][1] - scale).abs() <= 1e-9 * scale
            && (s[2][2] - scale).abs() <= 1e-9 * scale
            && [
                s[0][1], s[0][2], s[1][0], s[1][2], s[2][0], s[2][1], s[3][0], s[3][1], s[3][2],
            ]
            .iter()
            .all(|v| v.abs() <= 1e-9 * scale)
            && (s[3][3] - 1.0).abs() < 1e-9;
        if !similar {
            return Err(bad(format!(
                "scale_mat_{i} is not a uniform scale plus translation"
            )));
        }
        let centre = DVec3::new(s[0][3], s[1][3], s[2][3]);
        let p: [[f64; 4]; 3] = std::array::from_fn(|r| {
            std::array::from_fn(|c| (0..4).map(|k| w[r][k] * s[k][c]).sum())
        });
        let (k, r_s, t_s) = decompose_projection(p).map_err(bad)?;
        if k.y_axis.x.abs() > 1e-3 * k.x_axis.x {
            return Err(bad(format!(
                "intrinsics have skew {:.3e}, which vinecs cameras do not model",
                k.y_axis.x
            )));
        }
        let t = (scale * t_s - r_s * centre) * units_to_metres;
        let (width, height) = image_size(img)?;
        let camera = Camera {
            name: format!("{i:03}"),
            width,
            height,
            fx: k.x_axis.x,
            fy: k.y_axis.y,
            cx: k.z_axis.x + OPENCV_PIXEL_SHIFT,
            cy: k.z_axis.y + OPENCV_PIXEL_SHIFT,
            rotation: r_s,
            translation: t,
            distortion: Distortion::default(),
        };
        camera.validate().map_err(bad)?;
        cameras.push(SourceCamera {
            camera,
            images: Frames::Files(vec![img.clone()]),
            masks: masks.get(i).map(|m| Frames::Files(vec![m.clone()])),
        });
    }
    Ok(Source::new(
        "neus",
        root,
        cameras,
        MaskEncoding::Half,
        find_skeleton_motion(root),
    ))
}

/// `intri.yml` (or `.yaml`) with its `extri` sibling in `root` or `root/calibration`.
fn find_easymocap(root: &Path) -> Option<PathBuf> {
    [root.to_path_buf(), root.join("calibration")]
        .iter()
        .flat_map(|d| ["intri.yml", "intri.yaml"].map(|n| d.join(n)))
        .find(|p| p.is_file() && vinecs_capture::opencv::easymocap_pair(p).1.is_file())
}

/// The first folder of `dirs` holding image files, and its files in name order.
fn image_folder(dirs: &[PathBuf]) -> Option<Vec<PathBuf>> {
    dirs.iter()
        .map(|d| sorted_files(d, IMAGE_EXTS))
        .find(|f| !f.is_empty())
}

/// The size of a camera's first image in `images/<camera>/` (or `<camera>/`), for
/// camera files without sizes.
fn first_image_size(root: &Path, name: &str) -> Result<(u32, u32), FileError> {
    vinecs_capture::check_camera_name(name).map_err(|m| FileError::invalid(root, m))?;
    let dirs = [root.join("images").join(name), root.join(name)];
    let files = image_folder(&dirs)
        .ok_or_else(|| FileError::invalid(&dirs[0], format!("camera {name}: no image files")))?;
    image_size(&files[0])
}

/// Cameras with their image and mask folders: `images/<camera>/` or `<camera>/`, masks
/// in the first of `mask_dirs` that has `<camera>/` images.
fn cameras_with_frames(
    root: &Path,
    cams: Vec<Camera>,
    mask_dirs: &[&str],
) -> Result<Vec<SourceCamera>, FileError> {
    cams.into_iter()
        .map(|camera| {
            let dirs = [
                root.join("images").join(&camera.name),
                root.join(&camera.name),
            ];
            let files = image_folder(&dirs).ok_or_else(|| {
                FileError::invalid(&dirs[0], format!("camera {}: no image files", camera.name))
            })?;
            let masks = mask_dirs
                .iter()
                .map(|d| sorted_files(&root.join(d).join(&camera.name), IMAGE_EXTS))
                .find(|m| !m.is_empty());
            Ok(SourceCamera {
                camera,
                images: Frames::Files(files),
                masks: masks.map(Frames::Files),
            })
        })
        .collect()
}

/// The camera file of a folder: `cameras.json` (vinecs or OpenCV-style), EasyMocap
/// `intri.yml` + `extri.yml`, `cameras.calibration` (or the only `.calibration`), or the
/// only other `.json` that is not `frames.json`.
fn find_camera_file(root: &Path) -> Option<PathBuf> {
    let named = root.join("cameras.json");
    if named.is_file() {
        return Some(named);
    }
    if let Some(p) = find_easymocap(root) {
        return Some(p);
    }
    if let Some(p) = preferred_file(root, "cameras.calibration", "calibration") {
        return Some(p);
    }
    let jsons: Vec<PathBuf> = sorted_files(root, &["json"])
        .into_iter()
        .filter(|p| p.file_name().is_some_and(|n| n != "frames.json"))
        .collect();
    match jsons.as_slice() {
        [one] => Some(one.clone()),
        _ => None,
    }
}

fn frame_list(
    v: &serde_json::Value,
    key: &str,
    path: &Path,
) -> Result<Option<Vec<usize>>, FileError> {
    let Some(list) = v.get(key) else {
        return Ok(None);
    };
    let items = list.as_array().ok_or_else(|| {
        FileError::invalid(path, format!("`{key}` is not a list of frame numbers"))
    })?;
    items
        .iter()
        .map(|x| {
            x.as_u64()
                .map(|f| f as usize)
                .filter(|&f| f < vinecs_capture::manifest::MAX_FRAMES)
                .ok_or_else(|| {
                    FileError::invalid(path, format!("`{key}`: {x} is not a frame number"))
                })
        })
        .collect::<Result<Vec<_>, _>>()
        .map(Some)
}

/// A run of consecutive frames as a half-open range; anything else is an error naming
/// the first gap.
fn contiguous(frames: &[usize], key: &str, path: &Path) -> Result<FrameRange, FileError> {
    let (&first, &last) = match (frames.first(), frames.last()) {
        (Some(a), Some(b)) => (a, b),
        _ => return Err(FileError::invalid(path, format!("`{key}` is empty"))),
    };
    if let Some(w) = frames.windows(2).find(|w| w[1] != w[0] + 1) {
        return Err(FileError::invalid(
            path,
            format!(
                "`{key}` is not a contiguous run of frames ({} is followed by {}): vinecs frame ranges are half-open start..end; renumber the frames, or import and write the ranges in capture.toml",
                w[0], w[1]
            ),
        ));
    }
    Ok(FrameRange {
        start: first,
        end: last + 1,
    })
}

/// Reads a `frames.json`: `canonical_frame`, `train_frames` and optional `test_frames`
/// (lists of frame numbers, each a contiguous run), or, without those lists, a `frames`
/// list of `{"frame": f, "split": "canonical" | "train" | "test"}`.
pub fn read_splits(path: &Path) -> Result<Splits, FileError> {
    let text = read_text(path)?;
    let v: serde_json::Value = serde_json::from_str(&text)
        .map_err(|e| FileError::parse(path, e.line(), "frames", e.to_string()))?;
    let mut canonical = match v.get("canonical_frame") {
        None | Some(serde_json::Value::Null) => None,
        Some(c) => Some(
            c.as_u64()
                .map(|c| c as usize)
                .filter(|&c| c < vinecs_capture::manifest::MAX_FRAMES)
                .ok_or_else(|| {
                    FileError::invalid(
                        path,
                        format!("`canonical_frame`: {c} is not a frame number"),
                    )
                })?,
        ),
    };
    let mut train = frame_list(&v, "train_frames", path)?;
    let mut test = frame_list(&v, "test_frames", path)?;
    if train.is_none() {
        let frames = v.get("frames").and_then(|f| f.as_array()).ok_or_else(|| {
            FileError::invalid(
                path,
                "no `train_frames` list and no `frames` list with a `split` per frame",
            )
        })?;
        let (mut tr, mut te) = (Vec::new(), Vec::new());
        for (i, fr) in frames.iter().enumerate() {
            let f = fr
                .get("frame")
                .and_then(|f| f.as_u64())
                .map_or(i, |f| f as usize);
            match fr.get("split").and_then(|s| s.as_str()) {
                Some("train") => tr.push(f),
                Some("test") => te.push(f),
                Some("canonical") if canonical.is_none() => canonical = Some(f),
                Some("canonical") => {}
                Some(other) => {
                    return Err(FileError::invalid(
                        path,
                        format!("frame {f}: unknown split `{other}` (canonical, train or test)"),
                    ));
                }
                None => {}
            }
        }
        train = Some(tr);
        test = (!te.is_empty()).then_some(te);
    }
    let train = contiguous(train.as_deref().unwrap_or_default(), "train_frames", path)?;
    let test = test
        .filter(|t| !t.is_empty())
        .map(|t| contiguous(&t, "test_frames", path))
        .transpose()?;
    if let Some(t) = test
        && t.start < train.end
        && train.start < t.end
    {
        return Err(FileError::invalid(
            path,
            format!("test frames {t} overlap train frames {train}"),
        ));
    }
    Ok(Splits {
        file: path.to_path_buf(),
        canonical: canonical.unwrap_or(0),
        train,
        test,
    })
}

/// Ground-truth meshes in `root/gt`: files named by a frame number (`000121.ply`,
/// `12.obj`), and `template.ply` / `template.obj`.
fn find_truth(root: &Path) -> (BTreeMap<usize, PathBuf>, Option<PathBuf>) {
    let dir = root.join("gt");
    let mut truth = BTreeMap::new();
    for p in sorted_files(&dir, &["ply", "obj"]) {
        let stem = p
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        if !stem.is_empty()
            && stem.bytes().all(|b| b.is_ascii_digit())
            && let Ok(f) = stem.parse::<usize>()
        {
            truth.entry(f).or_insert(p);
        }
    }
    let template = ["template.ply", "template.obj"]
        .iter()
        .map(|n| dir.join(n))
        .find(|p| p.is_file());
    (truth, template)
}

/// Any folder: a camera file (the first of `cameras.json`, native or
/// OpenCV-style, `intri.yml` + `extri.yml`, a `.calibration`), `images/<camera>/` (or
/// `<camera>/`) image files in name order, optional `masks/<camera>/` (or
/// `mask/<camera>/`), a skeleton + motion (`.bvh`, or `.skeleton` + `.motion`), and
/// optionally `frames.json` (canonical / train / test frames, [`read_splits`]) and
/// ground truth `gt/<frame>.ply` + `gt/template.ply`. Camera files without image sizes
/// take them from each camera's first image.
pub fn folder(root: &Path) -> Result<Source, FileError> {
    let file = find_camera_file(root).ok_or_else(|| {
        FileError::invalid(
            root,
            "no camera file (cameras.json, intri.yml + extri.yml, or a .calibration)",
        )
    })?;
    let cams = read_cameras_with(&file, &|name| first_image_size(root, name))?;
    let cameras = cameras_with_frames(root, cams, &["masks", "mask"])?;
    let mut source = Source::new(
        "folder",
        root,
        cameras,
        MaskEncoding::Half,
        find_skeleton_motion(root),
    );
    let splits = root.join("frames.json");
    if splits.is_file() {
        source.splits = Some(read_splits(&splits)?);
    }
    (source.truth, source.truth_template) = find_truth(root);
    Ok(source)
}

/// The EasyMocap layout (also ZJU-MoCap folders without `annots.npy`): `intri.yml` +
/// `extri.yml` (in the folder or `calibration/`), `images/<camera>/` (or `<camera>/`),
/// masks in `mask/<camera>/`, `masks/<camera>/` or `mask_cihp/<camera>/` (any non-zero
/// value is foreground), translations in metres.
pub fn easymocap(root: &Path) -> Result<Source, FileError> {
    let intri = find_easymocap(root).ok_or_else(|| {
        FileError::invalid(
            root,
            "no intri.yml + extri.yml (EasyMocap layout; also looked in calibration/)",
        )
    })?;
    let (intri, extri) = vinecs_capture::opencv::easymocap_pair(&intri);
    let cams = vinecs_capture::opencv::read_easymocap(&intri, &extri, &|name| {
        first_image_size(root, name)
    })?;
    let cameras = cameras_with_frames(root, cams, &["mask", "masks", "mask_cihp"])?;
    let mut source = Source::new(
        "easymocap",
        root,
        cameras,
        MaskEncoding::NonZero,
        find_skeleton_motion(root),
    );
    (source.truth, source.truth_template) = find_truth(root);
    Ok(source)
}
