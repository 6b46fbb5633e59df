//! Camera files in OpenCV's conventions, as studios and research code write them
//! (documented in docs/formats.md):
//!
//! * **OpenCV-style JSON**: a list of cameras, `{"cameras": [...]}`, or an object keyed
//!   by camera name, each with `K` (3×3), `R` (3×3, or a Rodrigues 3-vector; also
//!   `rvec`), `t` (3 or 3×1; also `T`, `tvec`), optional `dist` / `distortion` / `D`
//!   (`k1 k2 p1 p2 [k3]`), `width` and `height` (or `size` / `resolution` `[w, h]`) and
//!   `name`. Other keys are ignored.
//! * **EasyMocap `intri.yml` + `extri.yml`** (OpenCV FileStorage YAML, ZJU-MoCap and
//!   many multi-view datasets): `names`, `K_<name>`, `dist_<name>` (or `D_<name>`),
//!   optional `H_<name>` / `W_<name>` image size; `Rot_<name>` (3×3) or `R_<name>`
//!   (Rodrigues 3×1, or 3×3), `T_<name>`.
//!
//! Both use OpenCV's pixel convention, where pixel (0, 0) is the *centre* of the
//! top-left pixel; vinecs puts pixel centres at integer + 0.5, so readers add
//! [`OPENCV_PIXEL_SHIFT`](crate::camera::OPENCV_PIXEL_SHIFT) to the principal point and
//! writers take it off ([`Camera::from_opencv`], [`Camera::opencv_intrinsics`]).
//! Translations are read as metres; importers scale them when told otherwise.

use crate::calibration::validate_cameras;
#[cfg(any(test, feature = "test-support"))]
use crate::camera::rodrigues_from_rotation;
use crate::camera::rotation_from_rodrigues;
use crate::filestorage::{self, Node, Storage};
use crate::{Camera, Distortion};
use glam::{DMat3, DVec3};
use serde_json::{Map, Value};
use std::path::{Path, PathBuf};
use vinecs_geometry::FileError;
use vinecs_geometry::io::read_text;
#[cfg(any(test, feature = "test-support"))]
use {serde_json::json, vinecs_geometry::io::write_atomic};

/// Supplies an image size for a camera whose file has none (importers read it from
/// the camera's first image).
pub type SizeOf<'a> = &'a dyn Fn(&str) -> Result<(u32, u32), FileError>;

/// A `SizeOf` that refuses: the file itself must give sizes.
pub fn sizes_required(path: &Path) -> impl Fn(&str) -> Result<(u32, u32), FileError> + '_ {
    move |name: &str| {
        Err(FileError::invalid(
            path,
            format!(
                "camera {name}: no image size (`width`/`height`, or `H_{name}`/`W_{name}`); add it, or import the folder (vinecs import reads it from the images)"
            ),
        ))
    }
}

/// True when a JSON text is an OpenCV-style camera file rather than vinecs' native one
/// (which says `"format": "vinecs-cameras"`).
pub fn is_opencv_json(text: &str) -> bool {
    match serde_json::from_str::<Value>(text) {
        Ok(Value::Object(m)) => m.get("format").is_none_or(|f| f != "vinecs-cameras"),
        Ok(Value::Array(_)) => true,
        _ => false,
    }
}

fn numbers(v: &Value) -> Option<Vec<f64>> {
    match v {
        Value::Number(n) => n.as_f64().map(|x| vec![x]),
        Value::Array(items) => {
            let mut out = Vec::new();
            for item in items {
                out.extend(numbers(item)?);
            }
            Some(out)
        }
        _ => None,
    }
}

fn first_key<'a>(obj: &'a Map<String, Value>, keys: &[&str]) -> Option<(&'a str, &'a Value)> {
    keys.iter()
        .find_map(|k| obj.get_key_value(*k))
        .map(|(k, v)| (k.as_str(), v))
}

/// Row-major 3×3 from 9 values.
fn mat3_rows(v: &[f64]) -> [[f64; 3]; 3] {
    [[v[0], v[1], v[2]], [v[3], v[4], v[5]], [v[6], v[7], v[8]]]
}

fn rotation_of_rows(r: [[f64; 3]; 3]) -> DMat3 {
    DMat3::from_cols_array_2d(&r).transpose()
}

/// OpenCV distortion coefficients from 4, 5 or more values (k4… must be zero, vinecs
/// models k1 k2 p1 p2 k3).
fn distortion_from(values: &[f64]) -> Result<Distortion, String> {
    if values.is_empty() {
        return Ok(Distortion::default());
    }
    if values.len() < 4 {
        return Err(format!(
            "distortion has {} values; expected k1 k2 p1 p2 [k3]",
            values.len()
        ));
    }
    if values.len() > 5 && values[5..].iter().any(|v| *v != 0.0) {
        return Err(format!(
            "distortion has {} values with non-zero k4…: only k1 k2 p1 p2 k3 are supported",
            values.len()
        ));
    }
    let mut d = [0.0; 5];
    for (slot, v) in d.iter_mut().zip(values) {
        *slot = *v;
    }
    Ok(Distortion::from_array(d))
}

fn as_size(v: &Value) -> Option<u32> {
    let x = v.as_f64()?;
    (x >= 1.0 && x <= u32::MAX as f64 && x.fract() == 0.0).then_some(x as u32)
}

/// Reads an OpenCV-style camera JSON.
pub fn read_opencv_json(path: &Path, size_of: SizeOf) -> Result<Vec<Camera>, FileError> {
    parse_opencv_json(&read_text(path)?, path, size_of)
}

/// Parses an OpenCV-style camera JSON text (see the module docs); `path` names it in errors.
pub fn parse_opencv_json(
    text: &str,
    path: &Path,
    size_of: SizeOf,
) -> Result<Vec<Camera>, FileError> {
    let root: Value = serde_json::from_str(text)
        .map_err(|e| FileError::parse(path, e.line(), "cameras", e.to_string()))?;
    let invalid = |m: String| FileError::invalid(path, m);
    // (name from the list or map key, camera object)
    let mut records: Vec<Record> = Vec::new();
    match &root {
        Value::Array(items) => records = camera_list(items, path)?,
        Value::Object(m) => match m.get("cameras") {
            Some(Value::Array(items)) => records = camera_list(items, path)?,
            Some(Value::Object(cams)) => records = camera_map(cams, path)?,
            Some(other) => {
                return Err(invalid(format!(
                    "`cameras` is a {}, expected a list or an object keyed by camera name",
                    json_kind(other)
                )));
            }
            None => {
                // An object keyed by camera name: every value with a `K` is a camera.
                for (k, v) in m {
                    if let Some(o) = v.as_object().filter(|o| o.contains_key("K")) {
                        records.push((Some(k.clone()), o));
                    }
                }
                if records.is_empty() {
                    return Err(invalid(
                        "no cameras: expected a list of cameras, `cameras`, or an object keyed by camera name with `K`, `R`, `t` each".into(),
                    ));
                }
            }
        },
        other => {
            return Err(invalid(format!(
                "the file holds a JSON {}, expected a list or object of cameras",
                json_kind(other)
            )));
        }
    }
    let mut cameras = Vec::new();
    for (i, (key, obj)) in records.into_iter().enumerate() {
        let name = match (obj.get("name"), key) {
            (Some(Value::String(s)), _) => s.clone(),
            (Some(Value::Number(n)), _) => n.to_string(),
            (Some(other), _) => {
                return Err(invalid(format!(
                    "camera {i}: `name` is a {}, expected a string",
                    json_kind(other)
                )));
            }
            (None, Some(k)) => k,
            (None, None) => format!("{i:02}"),
        };
        let bad = |field: &str, m: String| invalid(format!("camera {name}: `{field}`: {m}"));
        let need = |keys: &[&str], what: &str| -> Result<(String, Vec<f64>), FileError> {
            let (k, v) = first_key(obj, keys).ok_or_else(|| {
                invalid(format!(
                    "camera {name}: no `{}` ({what})",
                    keys.join("` / `")
                ))
            })?;
            let nums = numbers(v).ok_or_else(|| bad(k, "expected numbers".into()))?;
            Ok((k.to_string(), nums))
        };
        let (kk, k) = need(
            &["K", "intrinsics", "camera_matrix"],
            "3×3 intrinsic matrix",
        )?;
        if k.len() != 9 {
            return Err(bad(&kk, format!("expected 3×3 values, found {}", k.len())));
        }
        let (rk, r) = need(&["R", "rvec", "rotation"], "3×3 world → camera rotation")?;
        let rotation = match r.len() {
            9 => rotation_of_rows(mat3_rows(&r)),
            3 => rotation_from_rodrigues(DVec3::new(r[0], r[1], r[2])),
            n => {
                return Err(bad(
                    &rk,
                    format!("expected 3×3 values or a Rodrigues 3-vector, found {n}"),
                ));
            }
        };
        let (tk, t) = need(
            &["t", "T", "tvec", "translation"],
            "world → camera translation",
        )?;
        if t.len() != 3 {
            return Err(bad(&tk, format!("expected 3 values, found {}", t.len())));
        }
        let distortion = match first_key(obj, &["dist", "distortion", "D", "dist_coeffs"]) {
            Some((_, Value::Null)) => Distortion::default(),
            Some((dk, v)) => {
                let d = numbers(v).ok_or_else(|| bad(dk, "expected numbers".into()))?;
                distortion_from(&d).map_err(|m| bad(dk, m))?
            }
            None => Distortion::default(),
        };
        let size = match (obj.get("width"), obj.get("height")) {
            (Some(w), Some(h)) => Some((
                as_size(w).ok_or_else(|| bad("width", format!("{w} is not a positive integer")))?,
                as_size(h)
                    .ok_or_else(|| bad("height", format!("{h} is not a positive integer")))?,
            )),
            (None, None) => match first_key(obj, &["size", "resolution", "image_size"]) {
                Some((sk, v)) => {
                    let s = v
                        .as_array()
                        .filter(|a| a.len() == 2)
                        .ok_or_else(|| bad(sk, "expected [width, height]".into()))?;
                    Some((
                        as_size(&s[0])
                            .ok_or_else(|| bad(sk, "width is not a positive integer".into()))?,
                        as_size(&s[1])
                            .ok_or_else(|| bad(sk, "height is not a positive integer".into()))?,
                    ))
                }
                None => None,
            },
            _ => {
                return Err(invalid(format!(
                    "camera {name}: `width` and `height` go together"
                )));
            }
        };
        let (width, height) = match size {
            Some(s) => s,
            None => size_of(&name)?,
        };
        let cam = Camera::from_opencv(
            &name,
            width,
            height,
            mat3_rows(&k),
            rotation,
            DVec3::new(t[0], t[1], t[2]),
            distortion,
        )
        .map_err(|m| invalid(format!("camera {name}: {m}")))?;
        cameras.push(cam);
    }
    validate_cameras(&cameras, path)?;
    Ok(cameras)
}

type Record<'a> = (Option<String>, &'a Map<String, Value>);

fn camera_list<'a>(items: &'a [Value], path: &Path) -> Result<Vec<Record<'a>>, FileError> {
    items
        .iter()
        .enumerate()
        .map(|(i, v)| {
            v.as_object()
                .map(|o| (None, o))
                .ok_or_else(|| FileError::invalid(path, format!("camera {i} is not a JSON object")))
        })
        .collect()
}

fn camera_map<'a>(m: &'a Map<String, Value>, path: &Path) -> Result<Vec<Record<'a>>, FileError> {
    m.iter()
        .map(|(k, v)| {
            v.as_object()
                .map(|o| (Some(k.clone()), o))
                .ok_or_else(|| FileError::invalid(path, format!("camera {k} is not a JSON object")))
        })
        .collect()
}

fn json_kind(v: &Value) -> &'static str {
    match v {
        Value::Null => "null",
        Value::Bool(_) => "boolean",
        Value::Number(_) => "number",
        Value::String(_) => "string",
        Value::Array(_) => "list",
        Value::Object(_) => "object",
    }
}

#[cfg(any(test, feature = "test-support"))]
/// Writes cameras as an OpenCV-style JSON (`{"cameras": [...]}`, OpenCV pixel
/// convention, row-major `K` and `R`, `t` in metres), atomically.
pub fn write_opencv_json(path: &Path, cameras: &[Camera]) -> Result<(), FileError> {
    let list: Vec<Value> = cameras
        .iter()
        .map(|c| {
            let r = c.rotation.transpose().to_cols_array_2d();
            json!({
                "name": c.name,
                "width": c.width,
                "height": c.height,
                "K": c.opencv_intrinsics(),
                "R": r,
                "t": c.translation.to_array(),
                "dist": c.distortion.to_array(),
            })
        })
        .collect();
    let doc = json!({
        "convention": "OpenCV pinhole: x_cam = R X + t, pixel (0,0) is the centre of the top-left pixel, metres",
        "cameras": list,
    });
    let text = serde_json::to_string_pretty(&doc).expect("camera values always serialize");
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

// ---------------------------------------------------------------------------------
// EasyMocap intri.yml / extri.yml

/// The `(intri, extri)` pair for an EasyMocap file: the sibling with `intri` ↔ `extri`
/// swapped in the file name; a file whose name holds neither is read as both (one file
/// with intrinsics and extrinsics).
pub fn easymocap_pair(path: &Path) -> (PathBuf, PathBuf) {
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let sibling = |from: &str, to: &str| path.with_file_name(name.replacen(from, to, 1));
    if name.contains("intri") {
        (path.to_path_buf(), sibling("intri", "extri"))
    } else if name.contains("extri") {
        (sibling("extri", "intri"), path.to_path_buf())
    } else {
        (path.to_path_buf(), path.to_path_buf())
    }
}

fn read_storage(path: &Path) -> Result<Storage, FileError> {
    filestorage::parse(&read_text(path)?, path)
}

fn camera_names(s: &Storage, path: &Path) -> Result<Vec<String>, FileError> {
    match s.get("names") {
        Some(e) => match &e.value {
            Node::Seq(items) => items
                .iter()
                .map(|n| match n {
                    Node::Scalar(s) => Ok(s.clone()),
                    other => Err(FileError::parse(
                        path,
                        e.line,
                        "names",
                        format!("a {} in the list of names", other.kind()),
                    )),
                })
                .collect(),
            other => Err(FileError::parse(
                path,
                e.line,
                "names",
                format!("is a {}, expected a list", other.kind()),
            )),
        },
        // No `names`: the cameras are the `K_<name>` entries, in file order.
        None => Ok(s
            .entries
            .iter()
            .filter_map(|e| e.key.strip_prefix("K_").map(str::to_string))
            .collect()),
    }
}

/// A matrix entry: key, line and values.
type MatrixEntry<'a> = (&'a str, usize, &'a [f64]);

fn matrix<'a>(
    s: &'a Storage,
    path: &Path,
    keys: &[String],
) -> Result<Option<MatrixEntry<'a>>, FileError> {
    for key in keys {
        if let Some(e) = s.get(key) {
            return match &e.value {
                Node::Matrix { data, .. } => Ok(Some((e.key.as_str(), e.line, data))),
                Node::Seq(items) => Err(FileError::parse(
                    path,
                    e.line,
                    key,
                    format!(
                        "a plain list of {} items, expected an !!opencv-matrix",
                        items.len()
                    ),
                )),
                other => Err(FileError::parse(
                    path,
                    e.line,
                    key,
                    format!("is a {}, expected an !!opencv-matrix", other.kind()),
                )),
            };
        }
    }
    Ok(None)
}

fn int_entry(s: &Storage, path: &Path, key: &str) -> Result<Option<u32>, FileError> {
    match s.get(key) {
        None => Ok(None),
        Some(e) => match &e.value {
            Node::Scalar(v) => v
                .parse::<u32>()
                .ok()
                .filter(|&n| n > 0)
                .map(Some)
                .ok_or_else(|| {
                    FileError::parse(
                        path,
                        e.line,
                        key,
                        format!("`{v}` is not a positive integer"),
                    )
                }),
            other => Err(FileError::parse(
                path,
                e.line,
                key,
                format!("is a {}, expected an integer", other.kind()),
            )),
        },
    }
}

/// Reads EasyMocap cameras from `intri` and `extri` (which may be the same file).
pub fn read_easymocap(
    intri: &Path,
    extri: &Path,
    size_of: SizeOf,
) -> Result<Vec<Camera>, FileError> {
    for p in [intri, extri] {
        if !p.is_file() {
            return Err(FileError::invalid(
                p,
                "file does not exist (EasyMocap cameras are an intri.yml and an extri.yml side by side)",
            ));
        }
    }
    let si = read_storage(intri)?;
    let se = if extri == intri {
        si.clone()
    } else {
        read_storage(extri)?
    };
    let names = camera_names(&si, intri)?;
    if names.is_empty() {
        return Err(FileError::invalid(
            intri,
            "no cameras (no `names` list, no `K_<name>`)",
        ));
    }
    if se.get("names").is_some() {
        let extri_names = camera_names(&se, extri)?;
        if let Some(n) = names.iter().find(|n| !extri_names.contains(n)) {
            return Err(FileError::invalid(
                extri,
                format!(
                    "camera {n} of {} is not in this file's `names`",
                    intri.display()
                ),
            ));
        }
    }
    let mut cameras = Vec::new();
    for name in &names {
        let k_key = format!("K_{name}");
        let (_, k_line, k) = matrix(&si, intri, std::slice::from_ref(&k_key))?
            .ok_or_else(|| FileError::invalid(intri, format!("camera {name}: no `{k_key}`")))?;
        if k.len() != 9 {
            return Err(FileError::parse(
                intri,
                k_line,
                &k_key,
                format!("expected a 3×3 matrix, found {} values", k.len()),
            ));
        }
        let distortion = match matrix(&si, intri, &[format!("dist_{name}"), format!("D_{name}")])? {
            Some((key, line, d)) => {
                distortion_from(d).map_err(|m| FileError::parse(intri, line, key, m))?
            }
            None => Distortion::default(),
        };
        let rotation = match matrix(&se, extri, &[format!("Rot_{name}")])? {
            Some((key, line, r)) => {
                if r.len() != 9 {
                    return Err(FileError::parse(
                        extri,
                        line,
                        key,
                        format!("expected a 3×3 matrix, found {} values", r.len()),
                    ));
                }
                rotation_of_rows(mat3_rows(r))
            }
            None => match matrix(&se, extri, &[format!("R_{name}")])? {
                Some((_, _, r)) if r.len() == 3 => {
                    rotation_from_rodrigues(DVec3::new(r[0], r[1], r[2]))
                }
                Some((_, _, r)) if r.len() == 9 => rotation_of_rows(mat3_rows(r)),
                Some((key, line, r)) => {
                    return Err(FileError::parse(
                        extri,
                        line,
                        key,
                        format!(
                            "expected a Rodrigues 3×1 or a 3×3 matrix, found {} values",
                            r.len()
                        ),
                    ));
                }
                None => {
                    return Err(FileError::invalid(
                        extri,
                        format!("camera {name}: no `Rot_{name}` or `R_{name}`"),
                    ));
                }
            },
        };
        let t_key = format!("T_{name}");
        let (_, t_line, t) = matrix(&se, extri, std::slice::from_ref(&t_key))?
            .ok_or_else(|| FileError::invalid(extri, format!("camera {name}: no `{t_key}`")))?;
        if t.len() != 3 {
            return Err(FileError::parse(
                extri,
                t_line,
                &t_key,
                format!("expected 3 values, found {}", t.len()),
            ));
        }
        let w = int_entry(&si, intri, &format!("W_{name}"))?;
        let h = int_entry(&si, intri, &format!("H_{name}"))?;
        let (width, height) = match (w, h) {
            (Some(w), Some(h)) => (w, h),
            _ => size_of(name)?,
        };
        let cam = Camera::from_opencv(
            name,
            width,
            height,
            mat3_rows(k),
            rotation,
            DVec3::new(t[0], t[1], t[2]),
            distortion,
        )
        .map_err(|m| FileError::parse(intri, k_line, &k_key, format!("camera {name}: {m}")))?;
        cameras.push(cam);
    }
    validate_cameras(&cameras, intri)?;
    Ok(cameras)
}

#[cfg(any(test, feature = "test-support"))]
/// Writes EasyMocap `intri` (names, `K_`, `dist_` 1×5, `H_`, `W_`) and `extri` (names,
/// `R_` Rodrigues 3×1, `Rot_` 3×3, `T_` 3×1, metres) atomically, OpenCV pixel convention.
pub fn write_easymocap(intri: &Path, extri: &Path, cameras: &[Camera]) -> Result<(), FileError> {
    let names = Node::Seq(
        cameras
            .iter()
            .map(|c| Node::Scalar(c.name.clone()))
            .collect(),
    );
    let mat = |rows: usize, cols: usize, data: Vec<f64>| Node::Matrix { rows, cols, data };
    let mut ie = vec![("names".to_string(), names.clone())];
    let mut ee = vec![("names".to_string(), names)];
    for c in cameras {
        let n = &c.name;
        let k = c.opencv_intrinsics();
        ie.push((
            format!("K_{n}"),
            mat(3, 3, k.iter().flatten().copied().collect()),
        ));
        ie.push((
            format!("dist_{n}"),
            mat(1, 5, c.distortion.to_array().to_vec()),
        ));
        ie.push((format!("H_{n}"), Node::Scalar(c.height.to_string())));
        ie.push((format!("W_{n}"), Node::Scalar(c.width.to_string())));
        let rows = c.rotation.transpose().to_cols_array();
        ee.push((
            format!("R_{n}"),
            mat(
                3,
                1,
                rodrigues_from_rotation(c.rotation).to_array().to_vec(),
            ),
        ));
        ee.push((format!("Rot_{n}"), mat(3, 3, rows.to_vec())));
        ee.push((
            format!("T_{n}"),
            mat(3, 1, c.translation.to_array().to_vec()),
        ));
    }
    filestorage::write(intri, &ie)?;
    filestorage::write(extri, &ee)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(n: usize) -> Vec<Camera> {
        (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                let mut c = Camera::look_at(
                    &format!("{}", i + 1),
                    640 + 2 * i as u32,
                    480,
                    0.8,
                    DVec3::new(3.0 * a.sin(), 1.2 + 0.2 * i as f64, 3.0 * a.cos()),
                    DVec3::new(0.1, 1.0, 0.0),
                    DVec3::Y,
                );
                c.fy = c.fx * 1.01;
                c.cx += 0.3 * i as f64;
                c.distortion.k1 = -0.05 * i as f64;
                c.distortion.p2 = 1e-4;
                c
            })
            .collect()
    }

    fn temp(name: &str) -> PathBuf {
        std::env::temp_dir().join(format!("vinecs-opencv-{}-{name}", std::process::id()))
    }

    fn close(a: &Camera, b: &Camera) {
        assert_eq!((&a.name, a.width, a.height), (&b.name, b.width, b.height));
        for (x, y) in [(a.fx, b.fx), (a.fy, b.fy), (a.cx, b.cx), (a.cy, b.cy)] {
            assert!((x - y).abs() < 1e-9, "{x} vs {y}");
        }
        assert!(
            (a.rotation - b.rotation)
                .abs()
                .to_cols_array()
                .iter()
                .all(|v| *v < 1e-12)
        );
        assert!((a.translation - b.translation).length() < 1e-12);
        assert_eq!(a.distortion, b.distortion);
    }

    #[test]
    fn opencv_json_round_trip() {
        let cams = ring(4);
        let path = temp("cams.json");
        write_opencv_json(&path, &cams).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        assert!(is_opencv_json(&text));
        let back = read_opencv_json(&path, &sizes_required(&path)).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(back.len(), 4);
        cams.iter().zip(&back).for_each(|(a, b)| close(a, b));
    }

    #[test]
    fn easymocap_round_trip_and_pairing() {
        let cams = ring(3);
        let (intri, extri) = (temp("intri.yml"), temp("extri.yml"));
        write_easymocap(&intri, &extri, &cams).unwrap();
        assert_eq!(easymocap_pair(&extri), (intri.clone(), extri.clone()));
        let back = read_easymocap(&intri, &extri, &sizes_required(&intri)).unwrap();
        cams.iter().zip(&back).for_each(|(a, b)| close(a, b));
        // Without Rot_ the Rodrigues R_ gives the same rotation.
        let text = std::fs::read_to_string(&extri).unwrap();
        let no_rot: String = {
            let mut out = String::new();
            let mut skip = false;
            for l in text.lines() {
                if l.starts_with("Rot_") {
                    skip = true;
                    continue;
                }
                if skip && l.starts_with(' ') {
                    continue;
                }
                skip = false;
                out += l;
                out += "\n";
            }
            out
        };
        assert!(!no_rot.contains("Rot_"));
        std::fs::write(&extri, no_rot).unwrap();
        let back = read_easymocap(&intri, &extri, &sizes_required(&intri)).unwrap();
        cams.iter().zip(&back).for_each(|(a, b)| close(a, b));
        std::fs::remove_file(&intri).unwrap();
        std::fs::remove_file(&extri).unwrap();
    }

    /// An EasyMocap file as OpenCV writes it, with a camera whose projection is worked
    /// out by hand.
    #[test]
    fn easymocap_hand_computed_projection() {
        let intri = "%YAML:1.0\n---\nnames:\n   - \"01\"\nK_01: !!opencv-matrix\n   rows: 3\n   cols: 3\n   dt: d\n   data: [ 1000., 0., 511.5, 0., 1000., 383.5, 0., 0., 1. ]\ndist_01: !!opencv-matrix\n   rows: 5\n   cols: 1\n   dt: d\n   data: [ 0., 0., 0., 0., 0. ]\n";
        // R = rotation of 90° about y (Rodrigues (0, π/2, 0)): x_c = ( z, y, -x ) + T.
        let extri = "%YAML:1.0\n---\nnames:\n   - \"01\"\nR_01: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 0., 1.5707963267948966, 0. ]\nT_01: !!opencv-matrix\n   rows: 3\n   cols: 1\n   dt: d\n   data: [ 0.1, -0.2, 4. ]\n";
        let dir = temp("hand");
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("intri.yml"), intri).unwrap();
        std::fs::write(dir.join("extri.yml"), extri).unwrap();
        let ip = dir.join("intri.yml");
        let size = |_: &str| Ok((1024u32, 768u32));
        let cams = read_easymocap(&ip, &dir.join("extri.yml"), &size).unwrap();
        let c = &cams[0];
        assert_eq!((c.name.as_str(), c.width, c.height), ("01", 1024, 768));
        // X = (1, 0.5, 0.2): x_c = (0.2 + 0.1, 0.5 - 0.2, -1 + 4) = (0.3, 0.3, 3).
        // OpenCV pixel: u = 1000·0.1 + 511.5 = 611.5, v = 1000·0.1 + 383.5 = 483.5,
        // which is vinecs' (612, 484): pixel centres move from integers to +0.5.
        let p = c.project(DVec3::new(1.0, 0.5, 0.2));
        assert!(
            (p.x - 612.0).abs() < 1e-9 && (p.y - 484.0).abs() < 1e-9 && (p.z - 3.0).abs() < 1e-12,
            "{p}"
        );
        // Sizes are required when the file has none and no one supplies them.
        let err = read_easymocap(&ip, &dir.join("extri.yml"), &sizes_required(&ip))
            .unwrap_err()
            .to_string();
        assert!(err.contains("no image size"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn opencv_json_layouts_and_hand_projection() {
        let path = Path::new("c.json");
        let size = sizes_required(path);
        // The same camera as a list, under `cameras`, and keyed by name.
        let cam = r#"{"K": [[500, 0, 319.5], [0, 500, 239.5], [0, 0, 1]], "R": [[1,0,0],[0,1,0],[0,0,1]], "t": [[0], [0], [2]], "width": 640, "height": 480, "dist": [0, 0, 0, 0]}"#;
        let texts = [
            format!("[{}]", cam.replacen('{', "{\"name\": \"a\", ", 1)),
            format!("{{\"cameras\": {{\"a\": {cam}}}, \"note\": 1}}"),
            format!("{{\"a\": {cam}, \"world_up\": [0, 1, 0]}}"),
        ];
        for text in &texts {
            let cams = parse_opencv_json(text, path, &size).unwrap();
            assert_eq!(cams.len(), 1);
            let c = &cams[0];
            assert_eq!(c.name, "a");
            // X = (0.2, -0.1, 0.5): z = 2.5, OpenCV u = 500·0.08 + 319.5 = 359.5,
            // v = 500·(-0.04) + 239.5 = 219.5; vinecs adds 0.5.
            let p = c.project(DVec3::new(0.2, -0.1, 0.5));
            assert!(
                (p.x - 360.0).abs() < 1e-9 && (p.y - 220.0).abs() < 1e-9,
                "{p}"
            );
        }
        let bad = [
            (cam.replace("[0, 0, 1]]", "[0, 0, 2]]"), "[0, 0, 1]"),
            (
                cam.replace("\"t\": [[0], [0], [2]]", "\"t\": [0, 2]"),
                "`t`: expected 3 values",
            ),
            (cam.replace("\"width\": 640, ", ""), "go together"),
            (
                cam.replace("[0,1,0],[0,0,1]", "[0,1,0],[0,0,-1]"),
                "determinant",
            ),
            (cam.replace("0, 0, 0, 0]", "0, 0, 0, 0, 0, 0.1]"), "k4"),
        ];
        for (c, expected) in bad {
            let text = format!("[{}]", c.replacen('{', "{\"name\": \"a\", ", 1));
            let msg = parse_opencv_json(&text, path, &size)
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains(expected) && msg.contains("c.json"),
                "`{msg}` should contain `{expected}`"
            );
        }
        let traversal = format!("[{}]", cam.replacen('{', "{\"name\": \"../up\", ", 1));
        let msg = parse_opencv_json(&traversal, path, &size)
            .unwrap_err()
            .to_string();
        assert!(msg.contains("path separators"), "{msg}");
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
        #[test]
        fn readers_never_panic(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..300)) {
            let text = String::from_utf8_lossy(&bytes);
            let size = |_: &str| Ok((10u32, 10u32));
            let _ = parse_opencv_json(&text, Path::new("f.json"), &size);
            let _ = is_opencv_json(&text);
        }
    }
}
