//! Skinning and model tests on small synthetic skeletons (no data files needed).

use glam::{DAffine3, DQuat, DVec3};
use vinecs_skeleton::*;

fn joint(name: &str, kind: JointKind, parent: Option<usize>, offset: DVec3, axis: DVec3) -> Joint {
    Joint {
        name: name.into(),
        kind,
        parent,
        offset,
        axis,
        scale: 1.0,
    }
}

/// A two-joint arm along x: joint 0 at the origin, joint 1 (twist about x) at x = 1.
fn arm() -> Skeleton {
    Skeleton::new(
        vec![
            joint("root", JointKind::Revolute, None, DVec3::ZERO, DVec3::Z),
            joint("twist", JointKind::Revolute, Some(0), DVec3::X, DVec3::X),
        ],
        vec![
            Dof {
                name: "bend".into(),
                limits: None,
                targets: vec![(0, 1.0)],
            },
            Dof {
                name: "twist".into(),
                limits: None,
                targets: vec![(1, 1.0)],
            },
        ],
        vec![],
        vec![],
    )
    .unwrap()
}

/// A cylinder of radius `r` along x from 0 to 2; weights blend from joint 0 to joint 1
/// linearly over x in [0.5, 1.5].
fn cylinder(r: f32) -> (Vec<[f32; 3]>, SkinWeights) {
    let mut pts = Vec::new();
    let mut lists = Vec::new();
    for i in 0..=40 {
        let x = i as f32 * 0.05;
        for k in 0..16 {
            let a = k as f32 / 16.0 * std::f32::consts::TAU;
            pts.push([x, r * a.cos(), r * a.sin()]);
            let w1 = ((x - 0.5) / 1.0).clamp(0.0, 1.0);
            let mut l = Vec::new();
            if w1 < 1.0 {
                l.push((0, 1.0 - w1));
            }
            if w1 > 0.0 {
                l.push((1, w1));
            }
            lists.push(l);
        }
    }
    (pts, SkinWeights::from_lists(&lists))
}

#[test]
fn skinning_transforms_at_canonical_are_identity() {
    let s = arm();
    let canon = [0.3, -1.1];
    for t in s.skinning_transforms(&canon, &canon).unwrap() {
        assert!(t.abs_diff_eq(DAffine3::IDENTITY, 1e-12));
    }
}

#[test]
fn rigid_single_bone_lbs_is_the_rigid_transform() {
    let (pts, _) = cylinder(0.1);
    let lists: Vec<Vec<(u32, f32)>> = pts.iter().map(|_| vec![(1, 1.0)]).collect();
    let w = SkinWeights::from_lists(&lists);
    let s = arm();
    let st = s.skinning_transforms(&[0.4, 0.9], &[0.0, 0.0]).unwrap();
    let mut lbs = vec![[0.0; 3]; pts.len()];
    let mut dqs = vec![[0.0; 3]; pts.len()];
    linear_blend_skinning(&pts, &w, &st, &mut lbs).unwrap();
    dual_quaternion_skinning(&pts, &w, &st, &mut dqs).unwrap();
    for ((p, a), b) in pts.iter().zip(&lbs).zip(&dqs) {
        let want = st[1].transform_point3(DVec3::from(p.map(f64::from)));
        for k in 0..3 {
            assert!((a[k] as f64 - want[k]).abs() < 1e-6);
            assert!((b[k] as f64 - want[k]).abs() < 1e-6);
        }
    }
}

#[test]
fn dqs_equals_lbs_with_one_bone_per_vertex() {
    let (pts, _) = cylinder(0.1);
    let lists: Vec<Vec<(u32, f32)>> = pts
        .iter()
        .map(|p| vec![(if p[0] < 1.0 { 0 } else { 1 }, 1.0)])
        .collect();
    let w = SkinWeights::from_lists(&lists);
    let st = vec![
        DAffine3::from_rotation_translation(DQuat::from_rotation_y(0.7), DVec3::new(0.1, 0.2, 0.3)),
        DAffine3::from_rotation_translation(
            DQuat::from_axis_angle(DVec3::new(1.0, 2.0, 3.0).normalize(), 2.5),
            DVec3::new(-1.0, 0.0, 0.5),
        ),
    ];
    let mut lbs = vec![[0.0; 3]; pts.len()];
    let mut dqs = vec![[0.0; 3]; pts.len()];
    linear_blend_skinning(&pts, &w, &st, &mut lbs).unwrap();
    dual_quaternion_skinning(&pts, &w, &st, &mut dqs).unwrap();
    for (a, b) in lbs.iter().zip(&dqs) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-5);
        }
    }
}

#[test]
fn dqs_does_not_candy_wrap_at_180_degrees() {
    let r = 0.1f32;
    let (pts, w) = cylinder(r);
    let s = arm();
    let st = s
        .skinning_transforms(&[0.0, std::f64::consts::PI], &[0.0, 0.0])
        .unwrap();
    let mut lbs = vec![[0.0; 3]; pts.len()];
    let mut dqs = vec![[0.0; 3]; pts.len()];
    linear_blend_skinning(&pts, &w, &st, &mut lbs).unwrap();
    dual_quaternion_skinning(&pts, &w, &st, &mut dqs).unwrap();
    let radius = |q: &[f32; 3]| (q[1] * q[1] + q[2] * q[2]).sqrt();
    let (mut min_lbs, mut min_dqs, mut max_dqs) = (f32::MAX, f32::MAX, 0.0f32);
    for (a, b) in lbs.iter().zip(&dqs) {
        min_lbs = min_lbs.min(radius(a));
        min_dqs = min_dqs.min(radius(b));
        max_dqs = max_dqs.max(radius(b));
    }
    assert!(min_lbs < 0.01 * r, "LBS collapses at the middle: {min_lbs}");
    assert!(
        (min_dqs - r).abs() < 1e-5 && (max_dqs - r).abs() < 1e-5,
        "DQS keeps the radius: {min_dqs}..{max_dqs}"
    );
}

#[test]
fn weights_dense_round_trip_and_normalize() {
    let dense = [0.5, 0.0, 0.25, 0.0, 0.0, 2.0];
    let mut w = SkinWeights::from_dense(&dense, 3).unwrap();
    assert_eq!(w.vertex_count(), 2);
    assert_eq!(w.to_dense(3).unwrap(), dense);
    assert!((w.max_sum_error() - 1.0).abs() < 1e-12);
    w.normalize();
    assert!(w.max_sum_error() < 1e-6);
    assert!(w.to_dense(2).is_err());
    assert!(SkinWeights::from_dense(&dense, 4).is_err());
    assert!(SkinWeights::from_csr(vec![0, 2], vec![0], vec![1.0]).is_err());
    assert!(SkinWeights::from_csr(vec![0, 1], vec![0], vec![1.0]).is_ok());
    // Mismatched inputs are errors, not panics.
    let mut out = vec![[0.0; 3]; 1];
    assert!(linear_blend_skinning(&[[0.0; 3]; 2], &w, &[DAffine3::IDENTITY; 3], &mut out).is_err());
    let mut out = vec![[0.0; 3]; 2];
    assert!(matches!(
        dual_quaternion_skinning(&[[0.0; 3]; 2], &w, &[DAffine3::IDENTITY; 1], &mut out),
        Err(SkinError::JointOutOfRange { .. })
    ));
}

#[test]
fn new_reorders_children_first_and_rejects_cycles() {
    let j = |n: &str, p: Option<usize>| joint(n, JointKind::Revolute, p, DVec3::X, DVec3::Y);
    // Given order: child (parent 2), root, middle (parent 1).
    let s = Skeleton::new(
        vec![j("c", Some(2)), j("a", None), j("b", Some(1))],
        vec![Dof {
            name: "d".into(),
            limits: None,
            targets: vec![(0, 1.0)],
        }],
        vec![],
        vec![],
    )
    .unwrap();
    let names: Vec<&str> = s.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["a", "b", "c"]);
    assert_eq!(s.joints[2].parent, Some(1));
    assert_eq!(s.dofs[0].targets, vec![(2, 1.0)]);
    let e = Skeleton::new(
        vec![j("a", Some(1)), j("b", Some(0)), j("r", None)],
        vec![],
        vec![],
        vec![],
    );
    assert!(matches!(e, Err(SkeletonError::Cycle { .. })));
    let e = Skeleton::new(vec![j("a", Some(7))], vec![], vec![], vec![]);
    assert!(matches!(
        e,
        Err(SkeletonError::UnknownParent { parent: 7, .. })
    ));
    let e = Skeleton::new(vec![j("a", None), j("a", Some(0))], vec![], vec![], vec![]);
    assert!(matches!(e, Err(SkeletonError::DuplicateJoint { .. })));
    // A skeleton broken after construction gives errors, not panics.
    let mut bad = s.clone();
    bad.joints[0].parent = Some(2);
    assert!(bad.global_transforms(&[0.0]).is_err());
    let mut bad = s.clone();
    bad.dofs[0].targets[0].0 = 99;
    assert!(bad.global_transforms(&[0.0]).is_err());
    let e = s.global_transforms(&[f64::INFINITY]).unwrap_err();
    assert!(e.to_string().contains("`d`"), "{e}");
}

#[test]
fn prismatic_and_scaled_offsets() {
    let s = Skeleton::new(
        vec![
            joint(
                "slide",
                JointKind::Prismatic,
                None,
                DVec3::new(0.0, 1.0, 0.0),
                DVec3::new(2.0, 0.0, 0.0),
            ),
            Joint {
                scale: 2.0,
                ..joint(
                    "tip",
                    JointKind::Revolute,
                    Some(0),
                    DVec3::new(0.0, 0.5, 0.0),
                    DVec3::Z,
                )
            },
        ],
        vec![Dof {
            name: "x".into(),
            limits: None,
            targets: vec![(0, 0.5)],
        }],
        vec![],
        vec![],
    )
    .unwrap();
    let p = s.joint_positions(&[3.0]).unwrap();
    assert!((p[0] - DVec3::new(1.5, 1.0, 0.0)).length() < 1e-12);
    assert!((p[1] - DVec3::new(1.5, 2.0, 0.0)).length() < 1e-12);
}
