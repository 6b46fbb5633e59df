//! Multi-view captures for vinecs: pinhole cameras, calibration files and the
//! capture manifest that ties cameras, skeleton, motion and frames together.

pub mod calibration;
mod camera;
pub mod check;
pub mod filestorage;
pub mod foreground;
pub mod image;
pub mod import;
pub mod manifest;
pub mod npy;
pub mod opencv;
pub mod undistort;
pub mod video;

pub use camera::{
    Camera, Distortion, OPENCV_PIXEL_SHIFT, check_camera_name, rodrigues_from_rotation,
    rotation_from_rodrigues,
};
pub use manifest::{FrameRange, Manifest};
