//! Export: glTF 2.0 rigged characters (skeleton, skin, animation, pose-dependent
//! corrections baked as morph targets) and self-contained HTML reports. See
//! docs/export.md.

pub mod base64;
pub mod glb;
pub mod gltf;
pub mod report;
pub mod svg;

pub use gltf::{
    CharacterRef, GlbOptions, GlbSummary, MAX_INFLUENCES, MorphBake, MorphInterpolation, SplitMesh,
    build_glb, limit_influences, morph_deltas, sample_frames, split_uv_seams, write_glb,
};

/// Errors of the export functions.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// The input does not fit together (sizes, joints, frames).
    #[error("{0}")]
    Invalid(String),
    #[error(transparent)]
    File(#[from] vinecs_geometry::FileError),
    #[error(transparent)]
    Pose(#[from] vinecs_skeleton::PoseError),
    #[error(transparent)]
    Skin(#[from] vinecs_skeleton::SkinError),
}
