//! Local pose conditioning on a real mocap skeleton (CMU 01_01): a point sees the pose
//! features of the joints near its bone, none of the far ones, and the up vector always.

mod common;

use common::*;
use glam::DVec3;
use vinecs_skeleton::{PoseEncoding, PoseLocality, Skeleton, read_skeleton_and_motion};

fn cmu() -> Option<Skeleton> {
    let path = motion_dir()?.join("cmu_01_01.bvh");
    Some(read_skeleton_and_motion(&path, &path).unwrap().0)
}

fn joint(s: &Skeleton, name: &str) -> usize {
    s.joints.iter().position(|j| j.name == name).unwrap()
}

/// The mask of `point` for the rotation feature block of joint `name`.
fn seen(s: &Skeleton, loc: &PoseLocality, point: DVec3, name: &str) -> Vec<f32> {
    let mask = loc.mask(&[point.as_vec3().to_array()]);
    let j = joint(s, name);
    let owners = s.pose_feature_joints(PoseEncoding::Rotation6d);
    mask.iter()
        .zip(&owners)
        .filter(|(_, o)| **o == Some(j))
        .map(|(m, _)| *m)
        .collect()
}

#[test]
fn a_forearm_point_sees_its_arm_and_not_the_legs() {
    let Some(s) = cmu() else { return };
    let rest = vec![0.0; s.dofs.len()];
    let loc = PoseLocality::new(&s, &rest, PoseEncoding::Rotation6d, 1, 0.03).unwrap();
    assert_eq!(loc.dim(), s.pose_feature_count(PoseEncoding::Rotation6d));
    let g = s.global_transforms(&rest).unwrap();
    let at = |n: &str| g[joint(&s, n)].translation;
    // Two centimetres off the middle of the left forearm.
    let forearm = 0.5 * (at("LeftForeArm") + at("LeftHand")) + DVec3::new(0.0, 0.02, 0.0);
    for near in ["LeftForeArm", "LeftArm", "LeftHand"] {
        let m = seen(&s, &loc, forearm, near);
        assert!(
            !m.is_empty() && m.iter().all(|&v| v == 1.0),
            "{near}: {m:?}"
        );
    }
    for far in ["RightUpLeg", "LeftLeg", "RightForeArm", "Head"] {
        let m = seen(&s, &loc, forearm, far);
        assert!(!m.is_empty() && m.iter().all(|&v| v < 1e-6), "{far}: {m:?}");
    }
    // The up vector (the last 3 features) is global.
    let mask = loc.mask(&[forearm.as_vec3().to_array()]);
    assert_eq!(&mask[mask.len() - 3..], &[1.0, 1.0, 1.0]);
}

#[test]
fn the_mask_is_continuous_between_bones() {
    let Some(s) = cmu() else { return };
    let rest = vec![0.0; s.dofs.len()];
    let loc = PoseLocality::new(&s, &rest, PoseEncoding::Rotation6d, 1, 0.03).unwrap();
    let g = s.global_transforms(&rest).unwrap();
    let at = |n: &str| g[joint(&s, n)].translation;
    // From the left shin to the right shin across the gap between the legs: the left
    // knee's features fade out and the right knee's fade in, in small steps.
    let (a, b) = (
        0.5 * (at("LeftLeg") + at("LeftFoot")),
        0.5 * (at("RightLeg") + at("RightFoot")),
    );
    let mut prev: Option<Vec<f32>> = None;
    for k in 0..=200 {
        let x = a.lerp(b, k as f64 / 200.0);
        let m = loc.mask(&[x.as_vec3().to_array()]);
        assert!(m.iter().all(|v| (0.0..=1.0).contains(v)));
        if let Some(p) = &prev {
            let jump = m
                .iter()
                .zip(p)
                .map(|(u, v)| (u - v).abs())
                .fold(0f32, f32::max);
            assert!(jump < 0.2, "step {k}: the mask jumps by {jump}");
        }
        prev = Some(m);
    }
    let left = seen(&s, &loc, a, "LeftLeg");
    let right = seen(&s, &loc, a, "RightLeg");
    assert!(left.iter().all(|&v| v == 1.0) && right.iter().all(|&v| v < 1e-6));
}
