//! Camera files: the native `cameras.json`, Skeletool `.calibration`, and the
//! dispatcher [`read_cameras`] that also reads OpenCV-style JSON and EasyMocap YAML
//! ([`crate::opencv`]).
//!
//! Native format (metres, OpenCV conventions, documented in docs/formats.md):
//! ```json
//! { "format": "vinecs-cameras", "version": 1,
//!   "cameras": [ { "name": "c00", "width": 320, "height": 240,
//!                  "fx": 300.0, "fy": 300.0, "cx": 160.0, "cy": 120.0,
//!                  "rotation": [[1,0,0],[0,1,0],[0,0,1]], "translation": [0,0,3],
//!                  "distortion": [0,0,0,0,0] } ] }
//! ```
//! `rotation` is row-major world → camera; `distortion` (OpenCV k1 k2 p1 p2 k3) is optional.

use crate::{Camera, Distortion};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};
use std::path::Path;
use vinecs_geometry::FileError;
use vinecs_geometry::io::{read_text, write_atomic};

const JSON_FORMAT: &str = "vinecs-cameras";
const SKELETOOL_HEADER: &str = "Skeletool Camera Calibration File V1.0";
const MM_PER_M: f64 = 1000.0;

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraFile {
    format: String,
    version: u32,
    cameras: Vec<CameraRecord>,
}

#[derive(Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
struct CameraRecord {
    name: String,
    width: u32,
    height: u32,
    fx: f64,
    fy: f64,
    cx: f64,
    cy: f64,
    rotation: [[f64; 3]; 3],
    translation: [f64; 3],
    #[serde(default, skip_serializing_if = "is_zero_distortion")]
    distortion: [f64; 5],
}

fn is_zero_distortion(d: &[f64; 5]) -> bool {
    *d == [0.0; 5]
}

/// Reads cameras from any supported camera file, chosen by extension and content:
/// `.json` (vinecs' native format when it says `"format": "vinecs-cameras"`, else
/// OpenCV-style JSON, [`crate::opencv`]), `.calibration` (Skeletool) or `.yml` /
/// `.yaml` (EasyMocap `intri.yml` + `extri.yml`, either may be named). Files without
/// image sizes are refused; see [`read_cameras_with`].
pub fn read_cameras(path: &Path) -> Result<Vec<Camera>, FileError> {
    read_cameras_with(path, &crate::opencv::sizes_required(path))
}

/// [`read_cameras`] for files that may lack image sizes (OpenCV JSON without
/// `width`/`height`, EasyMocap without `H_`/`W_`): `size_of(camera name)` supplies them.
pub fn read_cameras_with(
    path: &Path,
    size_of: crate::opencv::SizeOf,
) -> Result<Vec<Camera>, FileError> {
    let ext = path
        .extension()
        .and_then(|e| e.to_str())
        .map(str::to_ascii_lowercase);
    match ext.as_deref() {
        Some("json") => {
            let text = read_text(path)?;
            if crate::opencv::is_opencv_json(&text) {
                crate::opencv::parse_opencv_json(&text, path, size_of)
            } else {
                parse_cameras_json(&text, path)
            }
        }
        Some("calibration") => parse_skeletool_calibration(&read_text(path)?, path),
        Some("yml" | "yaml") => {
            let (intri, extri) = crate::opencv::easymocap_pair(path);
            crate::opencv::read_easymocap(&intri, &extri, size_of)
        }
        _ => Err(FileError::invalid(
            path,
            "unknown camera file type: expected .json (vinecs or OpenCV-style), .calibration (Skeletool) or .yml (EasyMocap intri/extri)",
        )),
    }
}

/// Reads a native `cameras.json`.
pub fn read_cameras_json(path: &Path) -> Result<Vec<Camera>, FileError> {
    parse_cameras_json(&read_text(path)?, path)
}

/// Parses the text of a native `cameras.json`; `path` names it in errors.
pub fn parse_cameras_json(text: &str, path: &Path) -> Result<Vec<Camera>, FileError> {
    let file: CameraFile = serde_json::from_str(text)
        .map_err(|e| FileError::parse(path, e.line(), "cameras", e.to_string()))?;
    if file.format != JSON_FORMAT {
        return Err(FileError::parse(
            path,
            1,
            "format",
            format!("expected \"{JSON_FORMAT}\", found \"{}\"", file.format),
        ));
    }
    if file.version != 1 {
        return Err(FileError::parse(
            path,
            1,
            "version",
            format!("unsupported version {}", file.version),
        ));
    }
    let cameras: Vec<Camera> = file
        .cameras
        .into_iter()
        .map(|r| Camera {
            name: r.name,
            width: r.width,
            height: r.height,
            fx: r.fx,
            fy: r.fy,
            cx: r.cx,
            cy: r.cy,
            rotation: DMat3::from_cols_array_2d(&r.rotation).transpose(),
            translation: DVec3::from_array(r.translation),
            distortion: Distortion::from_array(r.distortion),
        })
        .collect();
    validate_cameras(&cameras, path)?;
    Ok(cameras)
}

/// Checks each camera and that names are unique and the list is not empty.
pub fn validate_cameras(cameras: &[Camera], path: &Path) -> Result<(), FileError> {
    if cameras.is_empty() {
        return Err(FileError::invalid(path, "no cameras"));
    }
    let mut names = std::collections::HashSet::new();
    for cam in cameras {
        cam.validate()
            .map_err(|m| FileError::invalid(path, format!("camera {}: {m}", cam.name)))?;
        if !names.insert(cam.name.as_str()) {
            return Err(FileError::invalid(
                path,
                format!("camera name {} appears twice", cam.name),
            ));
        }
    }
    Ok(())
}

/// Writes a native `cameras.json` atomically.
pub fn write_cameras_json(path: &Path, cameras: &[Camera]) -> Result<(), FileError> {
    let file = CameraFile {
        format: JSON_FORMAT.into(),
        version: 1,
        cameras: cameras
            .iter()
            .map(|c| CameraRecord {
                name: c.name.clone(),
                width: c.width,
                height: c.height,
                fx: c.fx,
                fy: c.fy,
                cx: c.cx,
                cy: c.cy,
                rotation: c.rotation.transpose().to_cols_array_2d(),
                translation: c.translation.to_array(),
                distortion: c.distortion.to_array(),
            })
            .collect(),
    };
    let text = serde_json::to_string_pretty(&file).expect("camera records always serialize");
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

#[derive(Default)]
struct PartialCamera {
    name: String,
    line: usize,
    size: Option<(u32, u32)>,
    intrinsic: Option<[f64; 16]>,
    extrinsic: Option<[f64; 16]>,
    radial: f64,
}

fn parse_numbers<const N: usize>(
    tokens: &[&str],
    path: &Path,
    line: usize,
    field: &str,
) -> Result<[f64; N], FileError> {
    if tokens.len() != N {
        return Err(FileError::parse(
            path,
            line,
            field,
            format!("expected {N} numbers, found {}", tokens.len()),
        ));
    }
    let mut out = [0.0; N];
    for (o, t) in out.iter_mut().zip(tokens) {
        *o = t
            .parse::<f64>()
            .ok()
            .filter(|v| v.is_finite())
            .ok_or_else(|| {
                FileError::parse(path, line, field, format!("`{t}` is not a finite number"))
            })?;
    }
    Ok(out)
}

/// Parses a Skeletool `.calibration`: per camera `name`, `sensor`, `size`, `animated`,
/// `intrinsic` (4×4 row-major), `extrinsic` (4×4 world → camera, millimetres) and
/// `radial` (one coefficient, read as OpenCV k1). Animated cameras are rejected.
/// The principal point is taken as given, with vinecs' pixel-centre convention.
pub fn parse_skeletool_calibration(text: &str, path: &Path) -> Result<Vec<Camera>, FileError> {
    let mut lines = text
        .lines()
        .enumerate()
        .map(|(i, l)| (i + 1, l.trim_end_matches('\r')));
    match lines.next() {
        Some((_, l)) if l.trim() == SKELETOOL_HEADER => {}
        _ => {
            return Err(FileError::parse(
                path,
                1,
                "header",
                format!("expected `{SKELETOOL_HEADER}`"),
            ));
        }
    }
    let mut partial: Vec<PartialCamera> = Vec::new();
    for (line, text) in lines {
        let tokens: Vec<&str> = text.split_whitespace().collect();
        let Some((&key, values)) = tokens.split_first() else {
            continue;
        };
        if key == "name" {
            let name = values
                .first()
                .ok_or_else(|| FileError::parse(path, line, "name", "missing camera name"))?;
            partial.push(PartialCamera {
                name: name.to_string(),
                line,
                ..Default::default()
            });
            continue;
        }
        let cam = partial.last_mut().ok_or_else(|| {
            FileError::parse(path, line, key, "camera entry before the first `name` line")
        })?;
        match key {
            "sensor" => {
                parse_numbers::<2>(values, path, line, "sensor")?;
            }
            "size" => {
                let [w, h] = parse_numbers::<2>(values, path, line, "size")?;
                if w < 1.0 || h < 1.0 || w.fract() != 0.0 || h.fract() != 0.0 || w > 1e6 || h > 1e6
                {
                    return Err(FileError::parse(
                        path,
                        line,
                        "size",
                        "expected two positive integers",
                    ));
                }
                cam.size = Some((w as u32, h as u32));
            }
            "animated" => match values {
                ["0"] => {}
                ["1"] => {
                    return Err(FileError::parse(
                        path,
                        line,
                        "animated",
                        format!(
                            "camera {} is animated (per-frame calibration), which vinecs does not support yet",
                            cam.name
                        ),
                    ));
                }
                _ => return Err(FileError::parse(path, line, "animated", "expected 0 or 1")),
            },
            "intrinsic" => {
                cam.intrinsic = Some(parse_numbers::<16>(values, path, line, "intrinsic")?)
            }
            "extrinsic" => {
                cam.extrinsic = Some(parse_numbers::<16>(values, path, line, "extrinsic")?)
            }
            "radial" => cam.radial = parse_numbers::<1>(values, path, line, "radial")?[0],
            "frame" => {
                return Err(FileError::parse(
                    path,
                    line,
                    "frame",
                    "per-frame calibration is not supported yet",
                ));
            }
            other => {
                return Err(FileError::parse(
                    path,
                    line,
                    other,
                    "unknown calibration field",
                ));
            }
        }
    }
    let cameras = partial
        .into_iter()
        .map(|p| {
            let missing = |field: &str| {
                FileError::parse(
                    path,
                    p.line,
                    field,
                    format!("camera {} has no `{field}` line", p.name),
                )
            };
            let (width, height) = p.size.ok_or_else(|| missing("size"))?;
            let k = p.intrinsic.ok_or_else(|| missing("intrinsic"))?;
            let e = p.extrinsic.ok_or_else(|| missing("extrinsic"))?;
            let rotation =
                DMat3::from_cols_array(&[e[0], e[4], e[8], e[1], e[5], e[9], e[2], e[6], e[10]]);
            Ok(Camera {
                name: p.name,
                width,
                height,
                fx: k[0],
                fy: k[5],
                cx: k[2],
                cy: k[6],
                rotation,
                translation: DVec3::new(e[3], e[7], e[11]) / MM_PER_M,
                distortion: Distortion {
                    k1: p.radial,
                    ..Default::default()
                },
            })
        })
        .collect::<Result<Vec<_>, FileError>>()?;
    validate_cameras(&cameras, path)?;
    Ok(cameras)
}

#[cfg(any(test, feature = "test-support"))]
/// Writes a Skeletool `.calibration` atomically (static cameras; only k1 of the
/// distortion can be represented, so other coefficients must be zero).
pub fn write_skeletool_calibration(path: &Path, cameras: &[Camera]) -> Result<(), FileError> {
    if let Some(c) = cameras.iter().find(|c| {
        let d = c.distortion;
        d.k2 != 0.0 || d.p1 != 0.0 || d.p2 != 0.0 || d.k3 != 0.0
    }) {
        return Err(FileError::invalid(
            path,
            format!(
                "camera {}: Skeletool calibration holds only k1 distortion",
                c.name
            ),
        ));
    }
    write_atomic(path, |w| {
        writeln!(w, "{SKELETOOL_HEADER}")?;
        for c in cameras {
            let r = c.rotation.transpose().to_cols_array();
            let t = c.translation * MM_PER_M;
            let k = [
                c.fx, 0.0, c.cx, 0.0, 0.0, c.fy, c.cy, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0,
            ];
            let e = [
                r[0], r[1], r[2], t.x, r[3], r[4], r[5], t.y, r[6], r[7], r[8], t.z, 0.0, 0.0, 0.0,
                1.0,
            ];
            let join = |v: &[f64]| {
                v.iter()
                    .map(|x| format!("{x}"))
                    .collect::<Vec<_>>()
                    .join(" ")
            };
            writeln!(w, "name          {}", c.name)?;
            writeln!(w, "  sensor      10 10")?;
            writeln!(w, "  size        {} {}", c.width, c.height)?;
            writeln!(w, "  animated    0")?;
            writeln!(w, "  intrinsic   {}", join(&k))?;
            writeln!(w, "  extrinsic   {}", join(&e))?;
            writeln!(w, "  radial      {}", c.distortion.k1)?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn ring(n: usize) -> Vec<Camera> {
        (0..n)
            .map(|i| {
                let a = i as f64 / n as f64 * std::f64::consts::TAU;
                let centre = DVec3::new(3.0 * a.sin(), 1.3 + 0.1 * i as f64, 3.0 * a.cos());
                let mut c = Camera::look_at(
                    &format!("c{i:02}"),
                    320,
                    240,
                    0.9,
                    centre,
                    DVec3::new(0.0, 1.0, 0.0),
                    DVec3::Y,
                );
                c.cx += 0.25 * i as f64;
                c
            })
            .collect()
    }

    fn temp(name: &str) -> std::path::PathBuf {
        std::env::temp_dir().join(format!("vinecs-calib-{}-{name}", std::process::id()))
    }

    #[test]
    fn json_round_trip_is_exact() {
        let mut cams = ring(5);
        cams[2].distortion = Distortion {
            k1: -0.1,
            k2: 0.01,
            p1: 1e-4,
            p2: -2e-4,
            k3: 0.0,
        };
        let path = temp("cams.json");
        write_cameras_json(&path, &cams).unwrap();
        let back = read_cameras(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        assert_eq!(back, cams);
    }

    #[test]
    fn skeletool_round_trip_and_units() {
        let cams = ring(4);
        let path = temp("cams.calibration");
        write_skeletool_calibration(&path, &cams).unwrap();
        let text = std::fs::read_to_string(&path).unwrap();
        let back = read_cameras(&path).unwrap();
        std::fs::remove_file(&path).unwrap();
        for (a, b) in cams.iter().zip(&back) {
            assert_eq!(a.name, b.name);
            assert!((a.translation - b.translation).length() < 1e-12);
            assert!((a.centre() - b.centre()).length() < 1e-9);
            let x = DVec3::new(0.2, 1.1, -0.3);
            assert!((a.project(x) - b.project(x)).length() < 1e-9);
        }
        // Translations are written in millimetres.
        let t = cams[0].translation.z * 1000.0;
        assert!(text.contains(&format!("{t}")));
    }

    #[test]
    fn skeletool_example_parses() {
        let text = "Skeletool Camera Calibration File V1.0\r\nname        0\r\n  sensor      14.1864 10.3776\r\n  size        1285 940\r\n  animated    0\r\n  intrinsic   766.3206 0 635.1871 0 0 765.7619 448.8466 0 0 0 1 0 0 0 0 1 \r\n  extrinsic   -0.453446 -0.3859819 -0.8033708 703.8229 0.6526945 -0.7576083 -0.004404724 150.761 -0.6069403 -0.5263531 0.5954627 4868.044 0 0 0 1 \r\n  radial      0\r\n";
        let cams = parse_skeletool_calibration(text, Path::new("c.calibration")).unwrap();
        assert_eq!(cams.len(), 1);
        let c = &cams[0];
        assert_eq!((c.width, c.height), (1285, 940));
        assert!((c.fx - 766.3206).abs() < 1e-12 && (c.cy - 448.8466).abs() < 1e-12);
        assert!((c.translation.z - 4.868044).abs() < 1e-12);
        // The camera looks at the studio centre from about 4.9 m away.
        assert!(
            (c.centre().length() - 4.93).abs() < 0.05,
            "{}",
            c.centre().length()
        );
    }

    #[test]
    fn bad_calibrations_name_line_and_field() {
        let path = Path::new("bad.calibration");
        let good = "Skeletool Camera Calibration File V1.0\nname 0\n  sensor 1 1\n  size 10 10\n  animated 0\n  intrinsic 5 0 5 0 0 5 5 0 0 0 1 0 0 0 0 1\n  extrinsic 1 0 0 0 0 1 0 0 0 0 1 1000 0 0 0 1\n  radial 0\n";
        parse_skeletool_calibration(good, path).unwrap();
        let cases = [
            (
                good.replace("animated 0", "animated 1"),
                "bad.calibration:5: animated",
            ),
            (
                good.replace("size 10 10", "size 10"),
                "bad.calibration:4: size",
            ),
            (
                good.replace(" 5 5 0 0", " 5 x 0 0"),
                "bad.calibration:6: intrinsic",
            ),
            (
                good.replace("  intrinsic 5 0 5 0 0 5 5 0 0 0 1 0 0 0 0 1\n", ""),
                "bad.calibration:2: intrinsic",
            ),
            (
                good.replace("extrinsic 1 0 0", "extrinsic 2 0 0"),
                "rotation is not orthonormal",
            ),
            (
                good.replace("Skeletool", "Skelet"),
                "bad.calibration:1: header",
            ),
        ];
        for (text, expected) in cases {
            let msg = parse_skeletool_calibration(&text, path)
                .unwrap_err()
                .to_string();
            assert!(
                msg.contains(expected),
                "`{msg}` should contain `{expected}`"
            );
        }
    }

    #[test]
    fn bad_json_names_line() {
        let path = Path::new("cams.json");
        let text = "{\n \"format\": \"vinecs-cameras\",\n \"version\": 1,\n \"cameras\": [ { \"name\": \"a\" } ]\n}";
        let msg = parse_cameras_json(text, path).unwrap_err().to_string();
        assert!(
            msg.starts_with("cams.json:4:") && msg.contains("missing field"),
            "{msg}"
        );
        let text = "{\"format\": \"vinecs-cameras\", \"version\": 1, \"cameras\": []}";
        assert!(
            parse_cameras_json(text, path)
                .unwrap_err()
                .to_string()
                .contains("no cameras")
        );
    }

    proptest::proptest! {
        #![proptest_config(proptest::prelude::ProptestConfig::with_cases(256))]
        #[test]
        fn readers_never_panic(bytes in proptest::collection::vec(proptest::prelude::any::<u8>(), 0..400), cut in 0usize..600) {
            let text = String::from_utf8_lossy(&bytes);
            let _ = parse_cameras_json(&text, Path::new("f.json"));
            let _ = parse_skeletool_calibration(&format!("{SKELETOOL_HEADER}\n{text}"), Path::new("f.calibration"));
            let good = "Skeletool Camera Calibration File V1.0\nname 0\n  size 10 10\n  animated 0\n  intrinsic 5 0 5 0 0 5 5 0 0 0 1 0 0 0 0 1\n  extrinsic 1 0 0 0 0 1 0 0 0 0 1 1000 0 0 0 1\n  radial 0\n";
            let cut = cut.min(good.len());
            let _ = parse_skeletool_calibration(&good[..cut], Path::new("f.calibration"));
        }
    }
}
