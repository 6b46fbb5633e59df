//! The error type of the rigging crate.

use vinecs_geometry::FileError;

/// Everything that can go wrong while rigging; bad input is an error, never a panic.
#[derive(Debug, thiserror::Error)]
pub enum RigError {
    /// Bone heat needs a closed, connected 2-manifold; `problems` says what is wrong.
    #[error(
        "the mesh is not a closed connected manifold ({problems}); bone heat needs a watertight mesh of one piece: close holes, remove non-manifold edges and keep the largest component"
    )]
    NotClosedManifold {
        /// A human sentence listing the problems (holes, non-manifold edges, components).
        problems: String,
    },
    /// A vertex position is NaN or infinite.
    #[error("vertex {vertex} has a non-finite position {position:?}")]
    NonFinitePosition {
        /// The vertex index.
        vertex: usize,
        /// Its position.
        position: [f32; 3],
    },
    /// The mesh is structurally invalid (indices out of range, attribute lengths, no triangles).
    #[error("invalid mesh: {0}")]
    InvalidMesh(String),
    /// The bones or skinning joints are unusable (empty, out of range, non-finite).
    #[error("invalid bones: {0}")]
    InvalidBones(String),
    /// No vertex sees any bone, so the heat system has no source.
    #[error(
        "no vertex sees its nearest bone: is the skeleton inside the mesh and in the same units (metres)?"
    )]
    NoHeat,
    /// The sparse Cholesky factorization failed (the system is not positive definite).
    #[error("sparse Cholesky factorization of the heat system failed: {0}")]
    Factorization(String),
    /// Some other input does not fit (sizes, label images, camera mismatch).
    #[error("{0}")]
    Input(String),
    /// Posing the skeleton failed (wrong pose length).
    #[error("skeleton pose: {0}")]
    Pose(#[from] vinecs_skeleton::PoseError),
    /// Reading or writing a file failed.
    #[error(transparent)]
    File(#[from] FileError),
}
