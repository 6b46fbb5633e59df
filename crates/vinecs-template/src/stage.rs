//! The template stage as one call: a capture frame in, `run/template/` out (the mesh
//! and `template.json`, the record of how it was made).

use crate::{Template, TemplateError, TemplateOptions, TemplateReport, View, reconstruct};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras;
use vinecs_capture::image::{has_partial_coverage, read_coverage, read_rgb};
use vinecs_geometry::io::{read_text, write_bytes_atomic};
use vinecs_geometry::{FileError, PlyFormat, write_ply};
use vinecs_run::RunDir;

/// `template/template.json`: what the template stage was given and what it measured.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TemplateRecord {
    /// The capture manifest the template was reconstructed from.
    pub capture: PathBuf,
    /// The capture frame.
    pub frame: usize,
    /// The reconstruction settings (keys missing in older records read as the defaults).
    pub options: TemplateOptions,
    /// The reconstruction's measurements.
    pub report: TemplateReport,
    /// Vertices of the mesh.
    pub vertices: usize,
    /// Triangles of the mesh.
    pub triangles: usize,
}

impl TemplateRecord {
    /// Reads a run's `template/template.json`.
    pub fn read(run: &RunDir) -> Result<Self, FileError> {
        let path = run.template_info();
        let text = read_text(&path)?;
        serde_json::from_str(&text)
            .map_err(|e| FileError::parse(&path, e.line(), "template record", e.to_string()))
    }
}

/// Why the template stage failed.
#[derive(Debug, thiserror::Error)]
pub enum TemplateStageError {
    /// A capture file could not be read.
    #[error(transparent)]
    File(#[from] FileError),
    /// An image does not match its camera.
    #[error("{}: image is {got_w}x{got_h} but camera {camera} is {want_w}x{want_h}", path.display())]
    ImageSize {
        /// The image.
        path: PathBuf,
        /// Its camera.
        camera: String,
        /// Image width.
        got_w: u32,
        /// Image height.
        got_h: u32,
        /// Camera width.
        want_w: u32,
        /// Camera height.
        want_h: u32,
    },
    /// The reconstruction failed.
    #[error("template of {} frame {frame}: {source}", capture.display())]
    Reconstruct {
        /// The capture manifest.
        capture: PathBuf,
        /// The frame.
        frame: usize,
        /// Why.
        source: TemplateError,
    },
}

/// Loads every view of `frame` (camera, mask, image), reporting `(done, views)`.
pub fn load_views(
    manifest: &Manifest,
    frame: usize,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Vec<View>, TemplateStageError> {
    let cameras = read_cameras(&manifest.cameras)?;
    let total = cameras.len();
    let done = AtomicUsize::new(0);
    cameras
        .into_par_iter()
        .map(|camera| {
            let coverage =
                read_coverage(&manifest.frame_path(&manifest.masks, &camera.name, frame))?;
            let mask = coverage.map(|c| c > 0.5);
            let coverage = has_partial_coverage(&coverage).then_some(coverage);
            let path = manifest.frame_path(&manifest.images, &camera.name, frame);
            let image = read_rgb(&path)?;
            check_size(path, &camera, image.width, image.height)?;
            progress(done.fetch_add(1, Ordering::Relaxed) + 1, total);
            Ok(View {
                camera,
                mask,
                coverage,
                image: Some(image),
            })
        })
        .collect()
}

/// An image of `width × height` at `path` for `camera`: refused unless the camera's size.
fn check_size(
    path: PathBuf,
    camera: &vinecs_capture::Camera,
    width: u32,
    height: u32,
) -> Result<(), TemplateStageError> {
    if (width, height) == (camera.width, camera.height) {
        return Ok(());
    }
    Err(TemplateStageError::ImageSize {
        path,
        camera: camera.name.clone(),
        got_w: width,
        got_h: height,
        want_w: camera.width,
        want_h: camera.height,
    })
}

/// Loads every camera's mask of `frame` (no images): the views the posed carving tests.
pub fn load_masks(
    manifest: &Manifest,
    cameras: &[vinecs_capture::Camera],
    frame: usize,
) -> Result<Vec<View>, TemplateStageError> {
    cameras
        .par_iter()
        .map(|camera| {
            let path = manifest.frame_path(&manifest.masks, &camera.name, frame);
            let coverage = read_coverage(&path)?;
            check_size(path, camera, coverage.width, coverage.height)?;
            let mask = coverage.map(|c| c > 0.5);
            let coverage = has_partial_coverage(&coverage).then_some(coverage);
            Ok(View {
                camera: camera.clone(),
                mask,
                coverage,
                image: None,
            })
        })
        .collect()
}

/// Reconstructs the template of `frame` (default: the canonical frame) of a capture and
/// writes `template/mesh.ply` and `template/template.json` into the run.
pub fn build_template(
    capture: &Path,
    run: &RunDir,
    frame: Option<usize>,
    options: &TemplateOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<Template, TemplateStageError> {
    let manifest = Manifest::read(capture)?;
    let frame = frame.unwrap_or(manifest.canonical_frame);
    let views = load_views(&manifest, frame, progress)?;
    let template =
        reconstruct(&views, options).map_err(|source| TemplateStageError::Reconstruct {
            capture: manifest.path.clone(),
            frame,
            source,
        })?;
    write_ply(
        &run.template_mesh(),
        &template.mesh,
        PlyFormat::BinaryLittleEndian,
    )?;
    let record = TemplateRecord {
        capture: manifest.path.clone(),
        frame,
        options: options.clone(),
        report: template.report.clone(),
        vertices: template.mesh.vertex_count(),
        triangles: template.mesh.triangle_count(),
    };
    let json = serde_json::to_string_pretty(&record).expect("a template record serializes");
    write_bytes_atomic(&run.template_info(), json.as_bytes())?;
    Ok(template)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_template_record_of_the_demo_reads_and_round_trips() {
        // The shape `vinecs template` wrote before the record was typed.
        let text = r#"{"capture": "/x/capture.toml", "frame": 0,
            "options": {"resolution": 256, "tolerated_misses": 1, "target_vertices": 2500,
                        "smoothing_iterations": 10, "photo_consistency": true,
                        "carve_threshold": 0.1, "carve_passes": 4},
            "report": {"views": 12, "grid": [222, 263, 65], "voxel_size": 0.0074,
                       "carved_points": 57, "colours": {"seen_vertices": 2215}},
            "vertices": 2500, "triangles": 4996}"#;
        let r: TemplateRecord = serde_json::from_str(text).unwrap();
        // Made before the adaptive tolerance: it tolerated its one miss outright.
        let then = TemplateOptions {
            adaptive_tolerance: false,
            ..TemplateOptions::default()
        };
        assert_eq!(r.options, then);
        assert_eq!(
            (r.report.views, r.report.grid, r.report.carved_points),
            (12, [222, 263, 65], 57)
        );
        assert_eq!(r.report.colours.seen_vertices, 2215);
        let back: TemplateRecord =
            serde_json::from_str(&serde_json::to_string(&r).unwrap()).unwrap();
        assert_eq!(back, r);
    }
}
