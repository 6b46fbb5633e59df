//! The error every evaluation function returns.

use vinecs_geometry::FileError;

/// What went wrong while evaluating.
#[derive(Debug, thiserror::Error)]
pub enum EvalError {
    /// A file could not be read or written (names the file).
    #[error(transparent)]
    File(#[from] FileError),
    /// The rig folder could not be read.
    #[error("rig: {0}")]
    Rig(#[from] vinecs_rig::RigError),
    /// Posing failed (sizes of weights, transforms or motion disagree).
    #[error("posing: {0}")]
    Skin(#[from] vinecs_skeleton::SkinError),
    /// Forward kinematics failed.
    #[error("posing: {0}")]
    Pose(#[from] vinecs_skeleton::PoseError),
    /// A mesh has no surface to sample or measure against.
    #[error("{what} has no surface (no triangle of non-zero area with finite corners)")]
    EmptySurface {
        /// Which mesh, e.g. `posed result of frame 12`.
        what: String,
    },
    /// The inputs do not fit together (counts, frames, sizes).
    #[error("{0}")]
    Input(String),
}
