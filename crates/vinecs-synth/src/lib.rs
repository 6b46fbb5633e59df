//! Synthetic multi-view captures with exact ground truth: a built-in procedural
//! character (or any rigged character from files), ground-truth deformation that static
//! LBS cannot reproduce, camera rigs, motions, noise, and the capture folder on disk.

pub mod capture;
pub mod character;
pub mod deform;
pub mod motion;
pub mod noise;
pub mod presets;
pub mod render;
pub mod rig_cameras;

pub use capture::{MotionSpec, SynthError, SynthOptions, SynthReport, generate};
pub use deform::{Deformation, Deformer, Difference};
pub use presets::{CharacterSpec, Preset, load_character, preset};
pub use render::contact_sheet;

use vinecs_capture::image::RgbImage;
use vinecs_geometry::Mesh;
use vinecs_skeleton::{Skeleton, SkinWeights};

/// Loose clothing around the hips whose vertices follow both legs with a
/// pose-dependent blend (the `skirt` variant).
#[derive(Clone, Debug, PartialEq)]
pub struct Skirt {
    /// Per-vertex skirt membership in [0, 1] (0 for the body).
    pub membership: Vec<f32>,
    /// The joint the skirt hangs from (pelvis / hips).
    pub hip_joint: usize,
    /// The left and right thigh joints the skirt follows.
    pub leg_joints: [usize; 2],
}

/// A rigged character with everything a synthetic capture needs as ground truth.
#[derive(Clone, Debug)]
pub struct SynthCharacter {
    /// Template mesh in the canonical pose, metres; vertex colours (sRGB in [0,1]) and/or UVs.
    pub mesh: Mesh,
    /// The texture the mesh's UVs refer to, when it has one.
    pub texture: Option<RgbImage>,
    pub skeleton: Skeleton,
    /// Ground-truth skinning weights (joint indices of `skeleton`).
    pub weights: SkinWeights,
    /// The pose the template is in.
    pub canonical_pose: Vec<f64>,
    /// Ground-truth per-vertex parsing labels, LIP class ids (e.g. 13 face, 14/15 arms, 5 upper clothes, 9 pants, 12 skirt).
    pub labels: Vec<u8>,
    /// Present for characters with loose clothing.
    pub skirt: Option<Skirt>,
}
