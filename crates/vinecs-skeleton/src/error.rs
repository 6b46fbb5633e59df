//! Typed errors of the skeleton crate (file errors use [`vinecs_geometry::FileError`]).

/// A skeleton whose structure is inconsistent.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SkeletonError {
    /// A joint names a parent index that does not exist.
    #[error("joint `{joint}` has parent index {parent}, but there are only {count} joints")]
    UnknownParent {
        /// The joint at fault.
        joint: String,
        /// The parent index it names.
        parent: usize,
        /// Number of joints.
        count: usize,
    },
    /// Following parents from this joint never reaches a root.
    #[error("joint `{joint}` is part of a parent cycle")]
    Cycle {
        /// A joint on the cycle.
        joint: String,
    },
    /// Two joints share a name.
    #[error("two joints are named `{name}`")]
    DuplicateJoint {
        /// The shared name.
        name: String,
    },
    /// A joint's axis is zero or not finite.
    #[error("joint `{joint}` has a zero or non-finite axis")]
    BadAxis {
        /// The joint at fault.
        joint: String,
    },
    /// A joint's offset or scale is not finite.
    #[error("joint `{joint}` has a non-finite offset or scale")]
    NonFiniteJoint {
        /// The joint at fault.
        joint: String,
    },
    /// A joint's parent does not precede it (the ordering invariant is broken).
    #[error("joint {joint} does not come after its parent")]
    Unordered {
        /// Index of the joint at fault.
        joint: usize,
    },
    /// A DOF drives a joint index that does not exist, or has a non-finite weight.
    #[error(
        "dof `{dof}` drives joint index {joint} with weight {weight}: no such joint or bad weight"
    )]
    BadTarget {
        /// The DOF at fault.
        dof: String,
        /// The joint index it names.
        joint: usize,
        /// Its weight.
        weight: f64,
    },
    /// A marker is attached to a joint index that does not exist.
    #[error("marker `{marker}` is attached to joint index {joint}, which does not exist")]
    BadMarker {
        /// The marker at fault.
        marker: String,
        /// The joint index it names.
        joint: usize,
    },
}

/// A pose (DOF vector) that cannot be applied to a skeleton.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PoseError {
    /// The pose has the wrong number of values.
    #[error("pose has {got} values, the skeleton has {expected} dofs")]
    WrongLength {
        /// Number of DOFs of the skeleton.
        expected: usize,
        /// Number of values given.
        got: usize,
    },
    /// A DOF value is NaN or infinite.
    #[error("dof {index} `{dof}` has the non-finite value {value}")]
    NonFinite {
        /// Name of the DOF.
        dof: String,
        /// Index of the DOF in the pose vector.
        index: usize,
        /// The offending value.
        value: f64,
    },
    /// The error happened in one frame of a motion.
    #[error("frame {frame}: {source}")]
    InFrame {
        /// Index of the frame in the motion.
        frame: usize,
        /// What went wrong in it.
        #[source]
        source: Box<PoseError>,
    },
    /// The skeleton itself is inconsistent.
    #[error(transparent)]
    Skeleton(#[from] SkeletonError),
}

/// Inputs to a skinning function that do not fit together.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SkinError {
    /// Two inputs disagree on a size.
    #[error("{what}: expected {expected}, got {got}")]
    SizeMismatch {
        /// Which size.
        what: &'static str,
        /// The size implied by the other inputs.
        expected: usize,
        /// The size given.
        got: usize,
    },
    /// A weight names a joint index that has no transform.
    #[error("vertex {vertex} is weighted to joint {joint}, but only {count} transforms are given")]
    JointOutOfRange {
        /// The vertex at fault.
        vertex: usize,
        /// The joint index it names.
        joint: usize,
        /// Number of transforms or joints.
        count: usize,
    },
    /// A weight is negative, NaN or infinite.
    #[error("vertex {vertex} has the invalid weight {weight}")]
    BadWeight {
        /// The vertex at fault.
        vertex: usize,
        /// The offending weight.
        weight: f32,
    },
    /// Posing failed.
    #[error(transparent)]
    Pose(#[from] PoseError),
}
