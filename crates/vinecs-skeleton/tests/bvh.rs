//! BVH clips: counts, round trips, FK against hand-composed transforms, units.

mod common;

use common::*;
use glam::DVec3;
use vinecs_skeleton::PoseEncoding;
use vinecs_skeleton::bvh::*;

const CLIPS: [(&str, usize, usize, usize); 3] = [
    ("cmu_01_01.bvh", 31, 7, 2752),
    ("mocapbank_walk.bvh", 19, 5, 455),
    ("sword_attack.bvh", 29, 7, 598),
];

#[test]
fn counts_match_the_readme() {
    let Some(d) = motion_dir() else { return };
    for (f, joints, ends, frames) in CLIPS {
        let b = read_bvh(&d.join(f)).unwrap();
        assert_eq!(b.joints.len(), joints, "{f}");
        assert_eq!(b.end_site_count(), ends, "{f}");
        assert_eq!(b.frame_count, frames, "{f}");
        assert_eq!(b.values.len(), frames * b.channel_count());
        let (s, m) = b.to_skeleton(0.01).unwrap();
        assert_eq!(m.len(), frames);
        assert_eq!(s.dofs.len(), b.channel_count());
        assert_eq!(
            s.joints.len(),
            b.joints
                .iter()
                .map(|j| j.channels.len().max(1))
                .sum::<usize>()
                + ends
        );
        // The BVH root's 6 channel joints form the root chain.
        assert_eq!(s.root_chain().len(), 6, "{f}");
        assert_eq!(s.root_dofs().len(), 6);
        assert_eq!(
            s.pose_feature_count(PoseEncoding::Angles),
            s.dofs.len() - 6 + 3
        );
        // One 6D rotation per BVH joint with rotation channels, the root excepted.
        let rotating = b
            .joints
            .iter()
            .skip(1)
            .filter(|j| j.channels.iter().any(|c| c.is_rotation()))
            .count();
        assert_eq!(
            s.pose_feature_count(PoseEncoding::Rotation6d),
            6 * rotating + 3,
            "{f}"
        );
    }
}

#[test]
fn round_trip_is_identical() {
    let Some(d) = motion_dir() else { return };
    let dir = scratch("bvh");
    for (f, ..) in CLIPS {
        let b = read_bvh(&d.join(f)).unwrap();
        let out = dir.join(f);
        write_bvh(&out, &b).unwrap();
        let b2 = read_bvh(&out).unwrap();
        assert_eq!(b, b2, "{f}");
    }
}

#[test]
fn units_are_inferred_from_height() {
    let Some(d) = motion_dir() else { return };
    let u: Vec<f64> = CLIPS
        .iter()
        .map(|(f, ..)| read_bvh(&d.join(f)).unwrap().infer_units_to_metres())
        .collect();
    eprintln!("inferred units: {u:?}");
    assert_eq!(u[0], 0.056444);
    assert_eq!(u[1], 0.01);
    assert_eq!(u[2], 0.01);
}

fn rot(ch: BvhChannel, deg: f64) -> M3 {
    rodrigues(ch.axis().to_array(), deg.to_radians())
}

/// Hand-composed FK from the root to a foot for the first frames, compared with the
/// crate's FK of the converted skeleton.
#[test]
fn fk_matches_hand_composition() {
    let Some(d) = motion_dir() else { return };
    for (f, end) in [
        ("cmu_01_01.bvh", "LeftToeBase"),
        ("mocapbank_walk.bvh", "RightAnkle"),
        ("sword_attack.bvh", "LeftFoot"),
    ] {
        let b = read_bvh(&d.join(f)).unwrap();
        let Some(ej) = b.joint_index(end) else {
            let names: Vec<_> = b.joints.iter().map(|j| j.name.clone()).collect();
            panic!("{f}: no {end} in {names:?}");
        };
        let units = b.infer_units_to_metres();
        let (s, m) = b.to_skeleton(units).unwrap();
        for frame in [0usize, b.frame_count / 2] {
            let vals = b.frame(frame).unwrap();
            let mut chain = vec![ej];
            while let Some(p) = b.joints[*chain.last().unwrap()].parent {
                chain.push(p);
            }
            chain.reverse();
            let mut base = 0;
            let mut bases = vec![0; b.joints.len()];
            for (i, j) in b.joints.iter().enumerate() {
                bases[i] = base;
                base += j.channels.len();
            }
            let (mut r, mut t) = (I3, [0.0; 3]);
            for &j in &chain {
                let bj = &b.joints[j];
                let chans: Vec<(BvhChannel, f64)> = bj
                    .channels
                    .iter()
                    .enumerate()
                    .map(|(k, &c)| (c, vals[bases[j] + k]))
                    .collect();
                let has_pos = chans.iter().any(|(c, _)| !c.is_rotation());
                // Translation: absolute position channels, else the offset.
                let local_t = if has_pos {
                    let mut p = [0.0; 3];
                    for &(c, v) in &chans {
                        if !c.is_rotation() {
                            let a = c.axis().to_array();
                            for k in 0..3 {
                                p[k] += a[k] * v * units;
                            }
                        }
                    }
                    p
                } else {
                    (bj.offset * units).to_array()
                };
                let rt = apply(&r, local_t);
                t = [t[0] + rt[0], t[1] + rt[1], t[2] + rt[2]];
                for &(c, v) in &chans {
                    if c.is_rotation() {
                        r = mul(&r, &rot(c, v));
                    }
                }
            }
            let g = s.global_transforms(m.frame(frame)).unwrap();
            let gj = g[s.joint_index(end).unwrap()];
            let err = (gj.translation - DVec3::from(t)).length();
            assert!(err < 1e-9, "{f} frame {frame}: {err}");
            let gm = gj.matrix3.to_cols_array_2d();
            for i in 0..3 {
                for c in 0..3 {
                    assert!((gm[c][i] - r[i][c]).abs() < 1e-9);
                }
            }
            // The end site hangs off the joint by its offset.
            if let Some(e) = b.joints[ej].end_sites.first() {
                let ge = g[s.joint_index(&format!("{end}_End")).unwrap()];
                let want = gj.transform_point3(*e * units);
                assert!((ge.translation - want).length() < 1e-12);
            }
        }
    }
}

#[test]
fn rest_pose_skeleton_is_human_sized() {
    let Some(d) = motion_dir() else { return };
    for (f, ..) in CLIPS {
        let b = read_bvh(&d.join(f)).unwrap();
        let (s, m) = b.to_skeleton(b.infer_units_to_metres()).unwrap();
        let p = s.joint_positions(m.frame(0)).unwrap();
        let (mut lo, mut hi) = (DVec3::splat(f64::MAX), DVec3::splat(f64::MIN));
        // Prismatic chain joints sit at partial root translations: leave them out.
        for (q, j) in p.iter().zip(&s.joints) {
            if j.kind == vinecs_skeleton::JointKind::Prismatic {
                continue;
            }
            lo = lo.min(*q);
            hi = hi.max(*q);
        }
        let size = (hi - lo).max_element();
        eprintln!("{f}: posed extent {size:.2} m");
        assert!(size > 1.0 && size < 2.5, "{f}: {size}");
    }
}

/// A skeleton in the procedural character's style: a translating, rotating root chain at
/// the hips, a fixed joint, a three-axis spine and a two-axis arm with a negative axis,
/// and a fixed end joint.
fn dof_skeleton() -> (vinecs_skeleton::Skeleton, vinecs_skeleton::Motion) {
    use vinecs_skeleton::{Dof, Joint, JointKind, Motion, Skeleton};
    let mut joints = Vec::new();
    let mut dofs = Vec::new();
    let mut add =
        |name: &str, kind, parent: Option<usize>, offset: DVec3, axis: DVec3, dof: bool| {
            joints.push(Joint {
                name: name.into(),
                kind,
                parent,
                offset,
                axis,
                scale: 1.0,
            });
            let j = joints.len() - 1;
            if dof {
                dofs.push(Dof {
                    name: format!("{name}_dof"),
                    limits: None,
                    targets: vec![(j, 1.0)],
                });
            }
            j
        };
    use JointKind::{Prismatic as P, Revolute as R};
    let mut p = None;
    for (k, (name, kind, axis)) in [
        ("Root_tx", P, DVec3::X),
        ("Root_ty", P, DVec3::Y),
        ("Root_tz", P, DVec3::Z),
        ("Root_ry", R, DVec3::Y),
        ("Root_rz", R, DVec3::Z),
        ("Root_rx", R, DVec3::X),
    ]
    .into_iter()
    .enumerate()
    {
        let off = if k == 0 {
            DVec3::new(0.0, 0.9, 0.0)
        } else {
            DVec3::ZERO
        };
        p = Some(add(name, kind, p, off, axis, true));
    }
    let hips = add("Hips", R, p, DVec3::ZERO, DVec3::X, false);
    let s1 = add(
        "Spine_flex",
        R,
        Some(hips),
        DVec3::new(0.0, 0.2, 0.0),
        DVec3::X,
        true,
    );
    let s2 = add("Spine_side", R, Some(s1), DVec3::ZERO, DVec3::Z, true);
    let s3 = add("Spine_twist", R, Some(s2), DVec3::ZERO, DVec3::Y, true);
    // A twist about the arm's own diagonal direction, as the procedural character has.
    let a1 = add(
        "Arm_a",
        R,
        Some(s3),
        DVec3::new(0.3, 0.2, 0.0),
        DVec3::new(0.7, -0.7, 0.0),
        true,
    );
    let a2 = add("Arm_b", R, Some(a1), DVec3::ZERO, DVec3::Y, true);
    add(
        "Arm_End",
        R,
        Some(a2),
        DVec3::new(0.3, 0.0, 0.0),
        DVec3::X,
        false,
    );
    add(
        "Leg",
        R,
        Some(hips),
        DVec3::new(0.1, -0.4, 0.0),
        DVec3::X,
        true,
    );
    let skeleton = Skeleton::new(joints, dofs, vec![], vec![]).unwrap();
    let mut motion = Motion::new(skeleton.dofs.len());
    for f in 0..5 {
        let t = f as f64;
        let pose: Vec<f64> = (0..skeleton.dofs.len())
            .map(|d| 0.3 * (t * 0.7 + d as f64).sin() + if d < 3 { 0.5 * t } else { 0.0 })
            .collect();
        motion.push(f, &pose);
    }
    (skeleton, motion)
}

#[test]
fn dof_skeletons_write_as_bvh_and_read_back_with_the_same_motion() {
    let (s, m) = dof_skeleton();
    let b = BvhFile::from_skeleton(&s, &m, 100.0).unwrap();
    // One BVH joint per chain: Hips (root chain + fixed hips), Spine_twist, Arm_b, Leg.
    let names: Vec<&str> = b.joints.iter().map(|j| j.name.as_str()).collect();
    assert_eq!(names, ["Hips", "Spine_twist", "Arm_b", "Leg"]);
    assert_eq!(b.joints[2].end_sites, vec![DVec3::new(30.0, 0.0, 0.0)]);
    assert_eq!(b.joints[0].channels.len(), 6);
    assert_eq!(b.joints[2].channels.len(), 3);
    let dir = scratch("bvh_from_skeleton");
    let path = dir.join("dof.bvh");
    write_bvh(&path, &b).unwrap();
    let back = read_bvh(&path).unwrap();
    let (s2, m2) = back.to_skeleton(0.01).unwrap();
    assert_eq!(m2.len(), m.len());
    for f in 0..m.len() {
        let g1 = s.global_transforms(m.frame(f)).unwrap();
        let g2 = s2.global_transforms(m2.frame(f)).unwrap();
        for name in ["Hips", "Spine_twist", "Arm_b", "Leg", "Arm_End"] {
            let i1 = s.joints.iter().position(|j| j.name == name).unwrap();
            let n2 = if name == "Arm_End" { "Arm_b_End" } else { name };
            let i2 = s2.joints.iter().position(|j| j.name == n2).unwrap();
            assert!(
                (g1[i1].translation - g2[i2].translation).length() < 1e-9,
                "frame {f} {name}"
            );
            assert!(
                g1[i1].matrix3.abs_diff_eq(g2[i2].matrix3, 1e-9),
                "frame {f} {name}"
            );
        }
    }
}

#[test]
fn skeletons_bvh_cannot_hold_are_refused_by_name() {
    let (mut s, m) = dof_skeleton();
    let j = s.joints.iter().position(|j| j.name == "Arm_a").unwrap();
    s.joints[j].kind = vinecs_skeleton::JointKind::Prismatic;
    let e = BvhFile::from_skeleton(&s, &m, 100.0).unwrap_err();
    assert!(e.contains("Arm_a") && e.contains("translates"), "{e}");
}
