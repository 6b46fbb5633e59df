//! DOF skeletons for vinecs: forward kinematics, skinning, pose features and
//! the Skeletool and BVH file formats.
//!
//! Conventions (DESIGN.md §3): metres inside (Skeletool files are millimetres and are
//! converted on read and write), world y up, f64 for kinematics. A skeleton is a tree
//! of joints, each with a rest offset in its parent's frame and a one-parameter local
//! motion (revolute or prismatic); DOFs drive joints with weights; a pose is the vector
//! of DOF values.

#![warn(missing_docs)]

pub mod bvh;
pub mod error;
mod features;
mod files;
mod locality;
mod model;
mod motion;
pub mod retarget;
pub mod skeletool;
mod skin;
mod text;

pub use error::{PoseError, SkeletonError, SkinError};
pub use features::{MIN_FEATURE_SCALE, PoseEncoding, PoseInput};
pub use files::{
    SkeletonFormat, format_of, read_motion_file, read_skeleton_and_motion, read_skeleton_file,
};
pub use locality::PoseLocality;
pub use model::{Dof, Joint, JointKind, Marker, Skeleton};
pub use motion::Motion;
pub use skin::{SkinWeights, dual_quaternion_skinning, linear_blend_skinning, pose_frames};
pub use vinecs_geometry::FileError;
