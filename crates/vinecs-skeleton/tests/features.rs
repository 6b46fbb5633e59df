//! Pose features do not depend on how a file parameterizes a joint: units, Euler
//! wrap-around, equivalent Euler triples; and the standardized input is what it says.

mod common;

use common::*;
use std::path::Path;
use vinecs_skeleton::bvh::parse_bvh;
use vinecs_skeleton::{PoseEncoding, PoseInput, read_skeleton_and_motion};

/// A two-joint BVH: a root with 6 channels, an upper arm with ZYX rotations, an end site.
const ARM: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation
  JOINT Arm
  {
    OFFSET 10 0 0
    CHANNELS 3 Zrotation Yrotation Xrotation
    End Site
    {
      OFFSET 0 -20 0
    }
  }
}
MOTION
Frames: 1
Frame Time: 0.033333
0 90 0 0 0 0 30 -20 10
";

fn arm() -> (vinecs_skeleton::Skeleton, Vec<f64>) {
    let b = parse_bvh(ARM, Path::new("arm.bvh")).unwrap();
    let (s, m) = b.to_skeleton(0.01).unwrap();
    (s, m.frame(0).to_vec())
}

#[test]
fn angles_are_radians_whatever_the_file_unit() {
    let (s, pose) = arm();
    let f = s.pose_features(&pose, PoseEncoding::Angles).unwrap();
    assert_eq!(f.len(), 3 + 3);
    let want = [
        30f64.to_radians(),
        (-20f64).to_radians(),
        10f64.to_radians(),
    ];
    for (a, b) in f.iter().zip(want) {
        assert!((a - b).abs() < 1e-12, "{a} vs {b}");
    }
    // The legacy encoding keeps the file's degrees.
    let raw = s.pose_features(&pose, PoseEncoding::Dofs).unwrap();
    assert_eq!(&raw[..3], &[30.0, -20.0, 10.0]);
}

#[test]
fn wrap_around_changes_nothing() {
    let (s, pose) = arm();
    let mut wrapped = pose.clone();
    wrapped[6] += 360.0;
    wrapped[8] -= 720.0;
    for enc in [PoseEncoding::Angles, PoseEncoding::Rotation6d] {
        let a = s.pose_features(&pose, enc).unwrap();
        let b = s.pose_features(&wrapped, enc).unwrap();
        for (x, y) in a.iter().zip(&b) {
            assert!((x - y).abs() < 1e-9, "{enc:?}: {x} vs {y}");
        }
    }
}

#[test]
fn equivalent_euler_triples_give_one_rotation6d() {
    // Rz(a) Ry(b) Rx(c) = Rz(a + 180) Ry(180 − b) Rx(c + 180): one rotation, two triples,
    // as a BVH exporter may write on either side of a gimbal flip.
    let (s, pose) = arm();
    let mut other = pose.clone();
    other[6] = pose[6] + 180.0;
    other[7] = 180.0 - pose[7];
    other[8] = pose[8] + 180.0;
    let g0 = s.global_transforms(&pose).unwrap();
    let g1 = s.global_transforms(&other).unwrap();
    let last = g0.len() - 1;
    assert!((g0[last].translation - g1[last].translation).length() < 1e-9);
    let a = s.pose_features(&pose, PoseEncoding::Rotation6d).unwrap();
    let b = s.pose_features(&other, PoseEncoding::Rotation6d).unwrap();
    assert_eq!(a.len(), 6 + 3);
    for (x, y) in a.iter().zip(&b) {
        assert!((x - y).abs() < 1e-9, "{x} vs {y}");
    }
    // The angle encoding sees two far-apart poses there: why 6D is the default.
    let a = s.pose_features(&pose, PoseEncoding::Angles).unwrap();
    let b = s.pose_features(&other, PoseEncoding::Angles).unwrap();
    let d: f64 = a.iter().zip(&b).map(|(x, y)| (x - y).abs()).sum();
    assert!(d > 1.0, "{d}");
}

#[test]
fn rotation6d_is_zero_at_rest_and_matches_the_local_rotation() {
    let (s, pose) = arm();
    let rest = vec![0.0; pose.len()];
    let f = s.pose_features(&rest, PoseEncoding::Rotation6d).unwrap();
    assert!(f[..6].iter().all(|v| v.abs() < 1e-12), "{f:?}");
    // Hand-computed: R = Rz(30°) Ry(−20°) Rx(10°); features = first two columns − I's.
    let (a, b, c) = (
        30f64.to_radians(),
        (-20f64).to_radians(),
        10f64.to_radians(),
    );
    let r = glam::DMat3::from_rotation_z(a)
        * glam::DMat3::from_rotation_y(b)
        * glam::DMat3::from_rotation_x(c);
    let f = s.pose_features(&pose, PoseEncoding::Rotation6d).unwrap();
    let want = [
        r.x_axis.x - 1.0,
        r.x_axis.y,
        r.x_axis.z,
        r.y_axis.x,
        r.y_axis.y - 1.0,
        r.y_axis.z,
    ];
    for (x, y) in f.iter().zip(want) {
        assert!((x - y).abs() < 1e-12, "{x} vs {y}");
    }
}

#[test]
fn standardized_input_has_zero_mean_and_unit_scale() {
    let Some(d) = motion_dir() else { return };
    let path = d.join("cmu_01_01.bvh");
    let (s, m) = read_skeleton_and_motion(&path, &path).unwrap();
    let poses: Vec<&[f64]> = (0..m.len()).step_by(10).map(|f| m.frame(f)).collect();
    for enc in [PoseEncoding::Angles, PoseEncoding::Rotation6d] {
        let input = PoseInput::fit(&s, enc, poses.iter().copied(), true).unwrap();
        assert_eq!(input.dim(), s.pose_feature_count(enc));
        let rows: Vec<Vec<f64>> = poses
            .iter()
            .map(|p| input.features(&s, p).unwrap())
            .collect();
        let n = rows.len() as f64;
        for k in 0..input.dim() {
            let mean = rows.iter().map(|r| r[k]).sum::<f64>() / n;
            let sd = (rows.iter().map(|r| (r[k] - mean).powi(2)).sum::<f64>() / n).sqrt();
            assert!(mean.abs() < 1e-9, "{enc:?} feature {k}: mean {mean}");
            // Unit scale, or below it where the floor kept a still feature small.
            assert!(sd < 1.0 + 1e-9, "{enc:?} feature {k}: sd {sd}");
            if input.scale[k] > vinecs_skeleton::MIN_FEATURE_SCALE {
                assert!((sd - 1.0).abs() < 1e-9, "{enc:?} feature {k}: sd {sd}");
            }
        }
        // A motion's features stay in a sane range: the bug this guards against fed
        // degrees (hundreds) to the network.
        let worst = rows.iter().flatten().fold(0f64, |a, v| a.max(v.abs()));
        assert!(worst < 60.0, "{enc:?}: {worst}");
        // The common scale: a centred pose vector of unit RMS length, relative sizes kept.
        let common = PoseInput::fit(&s, enc, poses.iter().copied(), false).unwrap();
        assert!(common.scale.windows(2).all(|w| w[0] == w[1]));
        assert_eq!(common.mean, input.mean);
        let rows: Vec<Vec<f64>> = poses
            .iter()
            .map(|p| common.features(&s, p).unwrap())
            .collect();
        let mean_square_length = rows.iter().flatten().map(|v| v * v).sum::<f64>() / n;
        assert!(
            (mean_square_length - 1.0).abs() < 1e-9,
            "{enc:?}: {mean_square_length}"
        );
    }
}

#[test]
fn one_reader_for_skeletool_and_bvh() {
    let Some(d) = data_dir() else { return };
    let bvh = d.join("motion/mocapbank_walk.bvh");
    let (s, m) = read_skeleton_and_motion(&bvh, &bvh).unwrap();
    assert_eq!(m.dof_count, s.dofs.len());
    assert!(m.len() > 10);
    let ddc = d.join("ddc");
    let (s, m) =
        read_skeleton_and_motion(&ddc.join("ddc.skeleton"), &ddc.join("ddc.motion")).unwrap();
    assert_eq!(m.dof_count, s.dofs.len());
    // A motion of another skeleton is refused with both counts named.
    let e = vinecs_skeleton::read_motion_file(&bvh, &s)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("mocapbank_walk.bvh") && e.contains("DOFs"),
        "{e}"
    );
}
