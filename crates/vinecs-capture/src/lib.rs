//! Multi-view captures for vinecs: pinhole cameras, calibration files and the
//! capture manifest that ties cameras, skeleton, motion and frames together.

pub mod calibration;
mod camera;
pub mod image;
pub mod manifest;

pub use camera::{Camera, Distortion};
pub use manifest::{FrameRange, Manifest};
