//! The real DynaCap character ddc (`ddc.character`: mesh in millimetres, skeleton,
//! rest pose, artist skin) and the measure bone heat is compared by on it: LBS over
//! every frame of `poseAngles.motion` with the given weights against LBS with the
//! artist weights, per-vertex distance in mm. Shared by `tests/ddc.rs` and
//! `examples/heat_toggles.rs` (included there with `#[path]`).
#![allow(dead_code)]

use std::path::Path;
use vinecs_geometry::{Mesh, read_obj};
use vinecs_rig::{BoneSegment, bones_from_skeleton};
use vinecs_skeleton::skeletool::{Character, read_character, read_motion};
use vinecs_skeleton::{Motion, SkinWeights, pose_frames};

/// The character, its mesh in metres, the artist skin's joints and their bones.
pub struct Ddc {
    pub character: Character,
    pub mesh: Mesh,
    pub skinning: Vec<usize>,
    pub bones: Vec<BoneSegment>,
}

/// Reads `ddc.character` from `dir` (mesh millimetres → metres); the skinning
/// joints are the artist skin's, the bones are built at the rest pose.
pub fn load(dir: &Path) -> Ddc {
    let character = read_character(&dir.join("ddc.character")).unwrap();
    let mut mesh = read_obj(&character.mesh_path).unwrap();
    for p in &mut mesh.positions {
        *p = p.map(|c| c * 0.001);
    }
    let mut skinning = character.skin.bone_joints.clone();
    skinning.sort_unstable();
    skinning.dedup();
    let bones = bones_from_skeleton(&character.skeleton, &character.rest_pose, &skinning).unwrap();
    Ddc {
        character,
        mesh,
        skinning,
        bones,
    }
}

/// `poseAngles.motion` and the template posed to all its frames with the artist
/// weights (frame-major, `frames × vertices` positions).
pub struct ArtistPoses {
    pub motion: Motion,
    pub reference: Vec<[f32; 3]>,
}

impl ArtistPoses {
    pub fn new(d: &Ddc, dir: &Path) -> ArtistPoses {
        let motion = read_motion(&dir.join("poseAngles.motion")).unwrap();
        let reference = pose(d, &motion, &d.character.skin.weights);
        ArtistPoses { motion, reference }
    }

    /// Distance (mm) of every vertex in every frame between posing with `weights`
    /// and posing with the artist weights, frame-major like `reference`.
    pub fn distances_mm(&self, d: &Ddc, weights: &SkinWeights) -> Vec<f32> {
        pose(d, &self.motion, weights)
            .iter()
            .zip(&self.reference)
            .map(|(a, b)| {
                1000.0
                    * ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .collect()
    }

    /// Mean of [`ArtistPoses::distances_mm`], summed in f64.
    pub fn mean_mm(&self, d: &Ddc, weights: &SkinWeights) -> f64 {
        let v = self.distances_mm(d, weights);
        v.iter().map(|&x| x as f64).sum::<f64>() / v.len().max(1) as f64
    }
}

fn pose(d: &Ddc, motion: &Motion, weights: &SkinWeights) -> Vec<[f32; 3]> {
    let mut out = vec![[0.0f32; 3]; d.mesh.vertex_count() * motion.len()];
    pose_frames(
        &d.character.skeleton,
        motion,
        &d.character.rest_pose,
        &d.mesh.positions,
        weights,
        &mut out,
    )
    .unwrap();
    out
}
