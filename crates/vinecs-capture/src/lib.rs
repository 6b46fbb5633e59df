//! Multi-view captures for vinecs, the part every stage needs: pinhole cameras, the
//! camera files they are read from, images (PNG / JPEG, masks, label maps) and the
//! capture manifest that ties cameras, skeleton, motion and frames together. Turning a
//! studio's layout into a capture, and checking one, is `vinecs-import`.

pub mod calibration;
mod camera;
mod capture;
pub mod filestorage;
pub mod image;
pub mod manifest;
pub mod opencv;

pub use camera::{
    Camera, Distortion, OPENCV_PIXEL_SHIFT, check_camera_name, rodrigues_from_rotation,
    rotation_from_rodrigues,
};
pub use capture::Capture;
pub use manifest::{FrameRange, Manifest};
