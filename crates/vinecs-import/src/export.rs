//! Exporters, a vinecs capture → a studio layout, so the tests can round-trip every
//! reader (feature `test-support`): DynaCap, ZJU-MoCap, NeuS and a plain folder.

use crate::npy::{NdArray, PyValue, write_npy_object, write_npz};
use crate::video::{Codec, encode_video};
use glam::DVec3;
use std::path::Path;
use vinecs_capture::Manifest;
use vinecs_capture::calibration::{read_cameras, write_cameras_json, write_skeletool_calibration};
use vinecs_capture::image::{read_mask, write_labels};
use vinecs_geometry::FileError;

fn copy(src: &Path, dst: &Path) -> Result<(), FileError> {
    if let Some(d) = dst.parent() {
        std::fs::create_dir_all(d).map_err(|e| FileError::io(d, e))?;
    }
    std::fs::copy(src, dst)
        .map(|_| ())
        .map_err(|e| FileError::io(dst, e))
}

fn copy_skeleton_motion(m: &Manifest, dst: &Path) -> Result<(), FileError> {
    for p in [&m.skeleton, &m.motion] {
        let name = p
            .file_name()
            .ok_or_else(|| FileError::invalid(p, "no file name"))?;
        copy(p, &dst.join(name))?;
    }
    Ok(())
}

fn capture_frames(m: &Manifest) -> Vec<usize> {
    (0..m.used_frames().last().map_or(0, |l| l + 1)).collect()
}

/// Exports a capture to the DynaCap layout with videos encoded by ffmpeg.
pub fn export_dynacap(m: &Manifest, dst: &Path, codec: Codec) -> Result<(), FileError> {
    let cams = read_cameras(&m.cameras)?;
    write_skeletool_calibration(&dst.join("cameras.calibration"), &cams)?;
    copy_skeleton_motion(m, dst)?;
    let ext = if matches!(codec, Codec::Lossless) {
        "avi"
    } else {
        "mp4"
    };
    for cam in &cams {
        for (pat, dir) in [(&m.images, "img"), (&m.masks, "fg")] {
            let tmp = dst.join(format!(".frames-{}-{dir}", cam.name));
            for f in capture_frames(m) {
                copy(
                    &m.frame_path(pat, &cam.name, f),
                    &tmp.join(format!("{f:06}.png")),
                )?;
            }
            let out = dst.join(dir).join(format!("c_{}.{ext}", cam.name));
            let r = encode_video(&tmp, &out, codec);
            let _ = std::fs::remove_dir_all(&tmp);
            r?;
        }
    }
    Ok(())
}

fn arr(shape: Vec<usize>, data: Vec<f64>) -> PyValue {
    PyValue::Array(NdArray::new(shape, data))
}

/// Exports a capture to the ZJU-MoCap layout (annots.npy written by our own pickle
/// writer; `<camera>/<frame:06>.png` images; 0/1 masks in `mask/`).
pub fn export_zju(m: &Manifest, dst: &Path) -> Result<(), FileError> {
    let cams = read_cameras(&m.cameras)?;
    copy_skeleton_motion(m, dst)?;
    let mut ks = Vec::new();
    let (mut ds, mut rs, mut ts) = (Vec::new(), Vec::new(), Vec::new());
    for c in &cams {
        ks.push(arr(
            vec![3, 3],
            c.opencv_intrinsics().iter().flatten().copied().collect(),
        ));
        ds.push(arr(vec![5, 1], c.distortion.to_array().to_vec()));
        let r = c.rotation.transpose().to_cols_array(); // row-major of R
        rs.push(arr(vec![3, 3], r.to_vec()));
        ts.push(arr(
            vec![3, 1],
            (c.translation * 1000.0).to_array().to_vec(),
        ));
    }
    let mut frames = Vec::new();
    for f in capture_frames(m) {
        let mut paths = Vec::new();
        for c in &cams {
            let rel = format!("{}/{f:06}.png", c.name);
            copy(&m.frame_path(&m.images, &c.name, f), &dst.join(&rel))?;
            let mask = read_mask(&m.frame_path(&m.masks, &c.name, f))?;
            write_labels(&dst.join("mask").join(&rel), &mask.map(|v| v as u8))?;
            paths.push(PyValue::Str(rel));
        }
        frames.push(PyValue::Dict(vec![(
            PyValue::Str("ims".into()),
            PyValue::List(paths),
        )]));
    }
    let s = |x: &str| PyValue::Str(x.into());
    let annots = PyValue::Dict(vec![
        (
            s("cams"),
            PyValue::Dict(vec![
                (s("K"), PyValue::List(ks)),
                (s("D"), PyValue::List(ds)),
                (s("R"), PyValue::List(rs)),
                (s("T"), PyValue::List(ts)),
            ]),
        ),
        (s("ims"), PyValue::List(frames)),
    ]);
    write_npy_object(&dst.join("annots.npy"), &annots)
}

/// Exports one frame of a capture to the NeuS layout: image `i` / mask `i` of camera
/// `i`, `world_mat_i = K [R | t]` and `scale_mat_i` mapping the unit sphere around
/// `centre` with `radius` to the world.
pub fn export_neus(
    m: &Manifest,
    dst: &Path,
    frame: usize,
    centre: DVec3,
    radius: f64,
) -> Result<(), FileError> {
    let cams = read_cameras(&m.cameras)?;
    copy_skeleton_motion(m, dst)?;
    let mut arrays = Vec::new();
    for (i, c) in cams.iter().enumerate() {
        copy(
            &m.frame_path(&m.images, &c.name, frame),
            &dst.join(format!("image/{i:03}.png")),
        )?;
        copy(
            &m.frame_path(&m.masks, &c.name, frame),
            &dst.join(format!("mask/{i:03}.png")),
        )?;
        let k = c.opencv_intrinsics();
        let r = c.rotation;
        let mut w = vec![0.0; 16];
        for row in 0..3 {
            for col in 0..4 {
                let rt = |a: usize| {
                    if col < 3 {
                        r.col(col)[a]
                    } else {
                        c.translation[a]
                    }
                };
                w[row * 4 + col] = (0..3).map(|a| k[row][a] * rt(a)).sum();
            }
        }
        w[15] = 1.0;
        arrays.push((format!("world_mat_{i}"), NdArray::new(vec![4, 4], w)));
        let s = vec![
            radius, 0.0, 0.0, centre.x, 0.0, radius, 0.0, centre.y, 0.0, 0.0, radius, centre.z,
            0.0, 0.0, 0.0, 1.0,
        ];
        arrays.push((format!("scale_mat_{i}"), NdArray::new(vec![4, 4], s)));
    }
    write_npz(&dst.join("cameras_sphere.npz"), &arrays)
}

/// Exports a capture as a plain folder: cameras.json, `images/<camera>/`, `masks/<camera>/`,
/// skeleton and motion files.
pub fn export_folder(m: &Manifest, dst: &Path) -> Result<(), FileError> {
    let cams = read_cameras(&m.cameras)?;
    write_cameras_json(&dst.join("cameras.json"), &cams)?;
    copy_skeleton_motion(m, dst)?;
    for c in &cams {
        for f in capture_frames(m) {
            for (pat, dir) in [(&m.images, "images"), (&m.masks, "masks")] {
                copy(
                    &m.frame_path(pat, &c.name, f),
                    &dst.join(dir).join(&c.name).join(format!("{f:05}.png")),
                )?;
            }
        }
    }
    Ok(())
}
