//! A capture opened as a whole: its manifest, cameras, skeleton and motion, each read by
//! the one reader for its format (Skeletool or BVH for skeletons and motions).

use crate::calibration::read_cameras;
use crate::{Camera, Manifest};
use std::path::{Path, PathBuf};
use vinecs_geometry::FileError;
use vinecs_skeleton::{Motion, Skeleton, read_skeleton_and_motion};

/// A capture's manifest with its cameras, skeleton and motion read.
#[derive(Clone, Debug)]
pub struct Capture {
    /// The manifest (`capture.toml`).
    pub manifest: Manifest,
    /// Every camera, in the calibration file's order.
    pub cameras: Vec<Camera>,
    /// The skeleton the motion drives.
    pub skeleton: Skeleton,
    /// The motion, one pose per capture frame, checked against the skeleton.
    pub motion: Motion,
}

impl Capture {
    /// Opens a capture folder or its `capture.toml`.
    pub fn open(path: &Path) -> Result<Self, FileError> {
        let manifest = Manifest::read(path)?;
        let cameras = read_cameras(&manifest.cameras)?;
        let (skeleton, motion) = read_skeleton_and_motion(&manifest.skeleton, &manifest.motion)?;
        Ok(Capture {
            manifest,
            cameras,
            skeleton,
            motion,
        })
    }

    /// The pose of `frame`, an error naming the motion file when it is past the end.
    pub fn pose(&self, frame: usize) -> Result<&[f64], FileError> {
        self.motion.get(frame).ok_or_else(|| {
            FileError::invalid(
                &self.manifest.motion,
                format!(
                    "frame {frame} is beyond the motion's {} frames",
                    self.motion.len()
                ),
            )
        })
    }

    /// The pose the capture's canonical frame is in (the template's pose).
    pub fn canonical_pose(&self) -> Result<&[f64], FileError> {
        self.pose(self.manifest.canonical_frame)
    }

    /// The image of camera `camera` (an index into [`Capture::cameras`]) at `frame`.
    pub fn image_path(&self, camera: usize, frame: usize) -> PathBuf {
        let m = &self.manifest;
        m.frame_path(&m.images, &self.cameras[camera].name, frame)
    }

    /// The mask of camera `camera` at `frame`.
    pub fn mask_path(&self, camera: usize, frame: usize) -> PathBuf {
        let m = &self.manifest;
        m.frame_path(&m.masks, &self.cameras[camera].name, frame)
    }
}
