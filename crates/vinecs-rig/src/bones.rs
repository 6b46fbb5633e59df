//! Bone segments for bone heat, taken from a (DOF) skeleton at its canonical pose.
//!
//! A DOF skeleton spells one anatomical joint as a chain of zero-offset
//! single-axis joints (ddc: `LeftArm_tx → LeftArm_rz → LeftArm_rx → LeftArm_ry →
//! LeftArmScale → LeftForeArm_rx …`). A *skinning joint* `s` owns one segment per
//! child anatomical joint: from `s`'s position to the position of each joint
//! reached by walking down from `s` through zero-offset joints until the first
//! joint with a non-zero offset. The walk stops early at another skinning joint
//! (which then owns that chain), so no two skinning joints share a segment.
//! Joints with several children (the hand with five fingers and its end
//! effector, the pelvis) get several segments; end effectors without a child
//! get **none** (as in Pinocchio, where leaf joints carry no bone): their
//! vertices receive weight from the bone that ends at them.

use crate::RigError;
use glam::DVec3;
use vinecs_skeleton::Skeleton;

/// Offsets shorter than this (metres) count as zero: the joint sits on its parent.
const ZERO_OFFSET: f64 = 1e-9;

/// A line segment from `a` to `b` (world, canonical pose, metres) that moves with `joint`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BoneSegment {
    /// The skinning joint whose transform moves this segment (its weights go to this joint).
    pub joint: usize,
    /// Start: the joint's position.
    pub a: DVec3,
    /// End: the position of the child anatomical joint.
    pub b: DVec3,
}

impl BoneSegment {
    /// The point of the segment nearest to `p`.
    pub fn closest_point(&self, p: DVec3) -> DVec3 {
        let ab = self.b - self.a;
        let len2 = ab.length_squared();
        if len2 <= 0.0 {
            return self.a;
        }
        let t = ((p - self.a).dot(ab) / len2).clamp(0.0, 1.0);
        self.a + t * ab
    }

    /// Euclidean distance from `p` to the segment.
    pub fn distance(&self, p: DVec3) -> f64 {
        (p - self.closest_point(p)).length()
    }
}

fn child_lists(skeleton: &Skeleton) -> Vec<Vec<usize>> {
    let mut children = vec![Vec::new(); skeleton.joints.len()];
    for (j, joint) in skeleton.joints.iter().enumerate() {
        if let Some(p) = joint.parent.filter(|&p| p < skeleton.joints.len()) {
            children[p].push(j);
        }
    }
    children
}

fn has_offset(skeleton: &Skeleton, j: usize) -> bool {
    let joint = &skeleton.joints[j];
    (joint.offset * joint.scale).length() > ZERO_OFFSET
}

/// The default skinning joints: every joint with a direct child at a non-zero
/// offset, i.e. the last joint of each anatomical chain (ddc: `LeftArmScale`,
/// which carries all of the shoulder's rotations and its scale).
pub fn default_skinning_joints(skeleton: &Skeleton) -> Vec<usize> {
    let children = child_lists(skeleton);
    (0..skeleton.joints.len())
        .filter(|&j| children[j].iter().any(|&c| has_offset(skeleton, c)))
        .collect()
}

/// The bone segments of `skinning_joints` at `canonical_pose` (see the module
/// documentation for the rule). Errors on an out-of-range or repeated joint or
/// a pose of the wrong length.
pub fn bones_from_skeleton(
    skeleton: &Skeleton,
    canonical_pose: &[f64],
    skinning_joints: &[usize],
) -> Result<Vec<BoneSegment>, RigError> {
    let n = skeleton.joints.len();
    let mut is_skinning = vec![false; n];
    for &s in skinning_joints {
        if s >= n {
            return Err(RigError::InvalidBones(format!(
                "skinning joint {s} is out of range (the skeleton has {n} joints)"
            )));
        }
        if is_skinning[s] {
            let name = &skeleton.joints[s].name;
            return Err(RigError::InvalidBones(format!(
                "skinning joint {s} ({name}) is listed twice"
            )));
        }
        is_skinning[s] = true;
    }
    let positions = skeleton.joint_positions(canonical_pose)?;
    let children = child_lists(skeleton);
    let mut bones = Vec::new();
    for &s in skinning_joints {
        // Depth-first through zero-offset descendants.
        let mut stack: Vec<usize> = children[s].iter().rev().copied().collect();
        while let Some(c) = stack.pop() {
            if has_offset(skeleton, c) {
                bones.push(BoneSegment {
                    joint: s,
                    a: positions[s],
                    b: positions[c],
                });
            } else if !is_skinning[c] {
                stack.extend(children[c].iter().rev());
            }
        }
    }
    Ok(bones)
}
