//! Retargeting: a clip onto its own skeleton, clips onto each other, bad input.

use glam::{DMat3, DVec3};
use std::path::Path;
use vinecs_skeleton::bvh::parse_bvh;
use vinecs_skeleton::retarget::*;
use vinecs_skeleton::{Motion, Skeleton};

/// A small CMU-named clip (cm, ZXY channels) with hand-picked rotations.
const CLIP: &str = "HIERARCHY
ROOT Hips
{
  OFFSET 0 0 0
  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation
  JOINT Spine
  {
    OFFSET 0 10 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT Head
    {
      OFFSET 0 40 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      End Site
      {
        OFFSET 0 20 0
      }
    }
  }
  JOINT LeftUpLeg
  {
    OFFSET 10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT LeftLeg
    {
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT LeftFoot
      {
        OFFSET 0 -45 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 -5 15
        }
      }
    }
  }
  JOINT RightUpLeg
  {
    OFFSET -10 -5 0
    CHANNELS 3 Zrotation Xrotation Yrotation
    JOINT RightLeg
    {
      OFFSET 0 -45 0
      CHANNELS 3 Zrotation Xrotation Yrotation
      JOINT RightFoot
      {
        OFFSET 0 -45 0
        CHANNELS 3 Zrotation Xrotation Yrotation
        End Site
        {
          OFFSET 0 -5 15
        }
      }
    }
  }
}
MOTION
Frames: 3
Frame Time: 0.0333333
0 95 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0 0
5 93 2 10 -20 30 5 15 -25 -10 20 40 35 -60 5 0 70 0 0 -5 0 -20 15 0 0 30 0 0 10 0
10 90 4 170 80 -120 -30 45 60 25 -35 -40 -90 10 20 3 95 -5 -40 20 10 -50 -30 5 0 110 0 0 0 0
";

fn clip() -> (Skeleton, Motion, vinecs_skeleton::bvh::BvhFile) {
    let bvh = parse_bvh(CLIP, Path::new("clip.bvh")).unwrap();
    let (s, m) = bvh.to_skeleton(0.01).unwrap();
    (s, m, bvh)
}

fn rotation_angle(a: DMat3, b: DMat3) -> f64 {
    let r = a * b.transpose();
    ((r.x_axis.x + r.y_axis.y + r.z_axis.z - 1.0) / 2.0)
        .clamp(-1.0, 1.0)
        .acos()
}

#[test]
fn a_clip_onto_its_own_skeleton_reproduces_every_global_rotation() {
    let (s, m, bvh) = clip();
    let options = RetargetOptions {
        respect_limits: false,
        ..Default::default()
    };
    let r = retarget_bvh(&bvh, Path::new("clip.bvh"), &s, &s.zero_pose(), &options).unwrap();
    assert_eq!(r.motion.len(), 3);
    assert_eq!(r.root_scale, 1.0);
    assert!(r.unmapped_target.is_empty(), "{:?}", r.unmapped_target);
    assert_eq!(r.mapped.len(), 9, "{:?}", r.mapped);
    let mut worst: f64 = 0.0;
    let mut worst_pos: f64 = 0.0;
    // The BVH joints and end sites (a chain's inner joints may take another Euler branch).
    let named: Vec<usize> = (0..s.joints.len())
        .filter(|&j| {
            let n = &s.joints[j].name;
            bvh.joint_index(n).is_some() || n.ends_with("_End")
        })
        .collect();
    assert_eq!(named.len(), 9 + 3);
    for f in 0..3 {
        let a = s.global_transforms(m.frame(f)).unwrap();
        let b = s.global_transforms(r.motion.frame(f)).unwrap();
        for &j in &named {
            worst = worst.max(rotation_angle(a[j].matrix3, b[j].matrix3));
            worst_pos = worst_pos.max((a[j].translation - b[j].translation).length());
        }
    }
    assert!(worst < 1e-7, "worst rotation error {worst} rad");
    assert!(worst_pos < 1e-8, "worst position error {worst_pos} m");
    // Known values: frame 1 keeps the file's Euler angles (no wrap below 90°).
    let knee = s.dof_index("LeftLeg_Xrotation").unwrap();
    assert!((r.motion.frame(1)[knee] - 70.0).abs() < 1e-6);
    // The head of frame 2 in world space, composed by hand: hips ZXY then spine then head.
    let rzxy = |z: f64, x: f64, y: f64| {
        DMat3::from_rotation_z(z.to_radians())
            * DMat3::from_rotation_x(x.to_radians())
            * DMat3::from_rotation_y(y.to_radians())
    };
    let head = rzxy(170.0, 80.0, -120.0) * rzxy(-30.0, 45.0, 60.0) * rzxy(25.0, -35.0, -40.0);
    let got = s.global_transforms(r.motion.frame(2)).unwrap()[s.joint_index("Head").unwrap()];
    assert!(rotation_angle(head, got.matrix3) < 1e-7);
    assert!(
        (got.translation.y - 0.9).abs() > 0.01,
        "the head moved with the hips"
    );
}

/// The clip with the arms-down rest of another skeleton: a Skeletool-style target with
/// single-axis joints (hinge knees), other names, other proportions.
fn hinge_target() -> Skeleton {
    use vinecs_skeleton::{Dof, Joint, JointKind};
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
                    name: name.to_lowercase(),
                    limits: None,
                    targets: vec![(j, 1.0)],
                });
            }
            j
        };
    use JointKind::{Prismatic as P, Revolute as R};
    let (x, y, z) = (DVec3::X, DVec3::Y, DVec3::Z);
    let mut p = add("root_tx", P, None, DVec3::new(0.0, 1.1, 0.0), x, true);
    p = add("root_ty", P, Some(p), DVec3::ZERO, y, true);
    p = add("root_tz", P, Some(p), DVec3::ZERO, z, true);
    p = add("root_ry", R, Some(p), DVec3::ZERO, y, true);
    p = add("root_rx", R, Some(p), DVec3::ZERO, x, true);
    p = add("root_rz", R, Some(p), DVec3::ZERO, z, true);
    let pelvis = add("pelvis", R, Some(p), DVec3::ZERO, x, false);
    let mut q = add(
        "spine_x",
        R,
        Some(pelvis),
        DVec3::new(0.0, 0.12, 0.0),
        x,
        true,
    );
    q = add("spine_z", R, Some(q), DVec3::ZERO, z, true);
    q = add("spine_y", R, Some(q), DVec3::ZERO, y, true);
    let mut h = add("head_x", R, Some(q), DVec3::new(0.0, 0.5, 0.0), x, true);
    h = add("head_z", R, Some(h), DVec3::ZERO, z, true);
    h = add("head_y", R, Some(h), DVec3::ZERO, y, true);
    add("head_end", R, Some(h), DVec3::new(0.0, 0.25, 0.0), x, false);
    for (side, sg) in [("l", 1.0), ("r", -1.0)] {
        let mut a = add(
            &format!("thigh_{side}_x"),
            R,
            Some(pelvis),
            DVec3::new(sg * 0.1, -0.06, 0.0),
            x,
            true,
        );
        a = add(&format!("thigh_{side}_z"), R, Some(a), DVec3::ZERO, z, true);
        a = add(&format!("thigh_{side}_y"), R, Some(a), DVec3::ZERO, y, true);
        let k = add(
            &format!("calf_{side}_x"),
            R,
            Some(a),
            DVec3::new(0.0, -0.5, 0.0),
            x,
            true,
        );
        let mut f = add(
            &format!("foot_{side}_x"),
            R,
            Some(k),
            DVec3::new(0.0, -0.5, 0.0),
            x,
            true,
        );
        f = add(&format!("foot_{side}_z"), R, Some(f), DVec3::ZERO, z, true);
        add(
            &format!("foot_{side}_end"),
            R,
            Some(f),
            DVec3::new(0.0, -0.06, 0.17),
            x,
            false,
        );
    }
    Skeleton::new(joints, dofs, Vec::new(), Vec::new()).unwrap()
}

#[test]
fn a_clip_onto_a_hinge_skeleton_keeps_the_bone_directions() {
    let (s, m, bvh) = clip();
    let t = hinge_target();
    let r = retarget_bvh(
        &bvh,
        Path::new("clip.bvh"),
        &t,
        &t.zero_pose(),
        &Default::default(),
    )
    .unwrap();
    let names: Vec<(&str, &str)> = r
        .mapped
        .iter()
        .map(|p| (p.source.as_str(), p.target.as_str()))
        .collect();
    for pair in [
        ("Hips", "pelvis"),
        ("LeftUpLeg", "thigh_l"),
        ("RightLeg", "calf_r"),
        ("LeftFoot", "foot_l"),
        ("Head", "head"),
    ] {
        assert!(names.contains(&pair), "{pair:?} not in {names:?}");
    }
    // Leg lengths 0.9 m (source) and 1.0 m (target).
    assert!((r.root_scale - 1.0 / 0.9).abs() < 1e-9, "{}", r.root_scale);
    let errors = bone_direction_errors(&s, &m, &t, &r).unwrap();
    assert!(r.bones.len() >= 8, "{:?}", r.bones);
    // Frames 0 and 1: the knees bend about x only, which the hinge holds exactly.
    let per_frame = r.bones.len();
    let first_two = &errors[..2 * per_frame];
    let worst = first_two.iter().cloned().fold(0.0, f64::max);
    eprintln!("hinge target, frames 0-1: worst bone direction error {worst:.4}°");
    assert!(worst < 1e-4, "{first_two:?}");
    // Frame 2 twists the knees (a hinge cannot): the shin may be off, the rest not.
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    eprintln!("hinge target, all frames: mean bone direction error {mean:.3}°");
    assert!(mean < 5.0, "{errors:?}");
    // The root follows the clip's path scaled by the leg ratio.
    let g = t.global_transforms(r.motion.frame(2)).unwrap();
    let pelvis = g[t.joint_index("pelvis").unwrap()].translation;
    assert!(
        (pelvis - DVec3::new(0.1, 0.9, 0.04) / 0.9).length() < 1e-6,
        "{pelvis}"
    );
}

#[test]
fn a_name_map_pairs_joints_the_aliases_do_not() {
    let (_, _, bvh) = clip();
    let t = hinge_target();
    let map = NameMap::parse(
        "# clip = target\n[map]\nSpine = \"head\"\n",
        Path::new("names.toml"),
    )
    .unwrap();
    let options = RetargetOptions {
        names: Some(map),
        ..Default::default()
    };
    let r = retarget_bvh(&bvh, Path::new("clip.bvh"), &t, &t.zero_pose(), &options).unwrap();
    let head = r.mapped.iter().find(|p| p.target == "head").unwrap();
    assert_eq!((head.source.as_str(), head.how.as_str()), ("Spine", "map"));
    // The map took the clip's Spine, so the alias pass cannot pair it with the target's spine.
    assert!(
        !r.mapped
            .iter()
            .any(|p| p.source == "Spine" && p.target == "spine")
    );
}

#[test]
fn bad_input_gives_errors_naming_the_file_and_joint() {
    let (s, m, bvh) = clip();
    let t = hinge_target();
    // An unknown joint in the map.
    let map = NameMap::parse("LeftKnee = calf_l\n", Path::new("names.toml")).unwrap();
    let options = RetargetOptions {
        names: Some(map),
        ..Default::default()
    };
    let e = retarget_bvh(&bvh, Path::new("clip.bvh"), &t, &t.zero_pose(), &options)
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("names.toml")
            && e.contains("line 1")
            && e.contains("`LeftKnee`")
            && e.contains("source"),
        "{e}"
    );
    // A NaN in a frame.
    let mut bad = m.clone();
    let d = s.dof_index("LeftLeg_Xrotation").unwrap();
    bad.values[m.dof_count + d] = f64::NAN;
    let e = retarget(
        &s,
        &bad,
        &s.zero_pose(),
        Path::new("clip.bvh"),
        &t,
        &t.zero_pose(),
        &Default::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("clip.bvh")
            && e.contains("frame 1")
            && e.contains("LeftLeg")
            && e.contains("NaN"),
        "{e}"
    );
    // NaN in the file itself: the BVH reader names the line.
    let text = CLIP.replace("5 93 2 10", "5 93 2 nan");
    let e = parse_bvh(&text, Path::new("clip.bvh"))
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("clip.bvh") && e.contains("not a finite number"),
        "{e}"
    );
    // No joint in common.
    let renamed = CLIP
        .replace("Hips", "A")
        .replace("Spine", "B")
        .replace("Head", "C")
        .replace("LeftUpLeg", "D")
        .replace("LeftLeg", "E")
        .replace("LeftFoot", "F")
        .replace("RightUpLeg", "G")
        .replace("RightLeg", "H")
        .replace("RightFoot", "I");
    let odd = parse_bvh(&renamed, Path::new("odd.bvh")).unwrap();
    let e = retarget_bvh(
        &odd,
        Path::new("odd.bvh"),
        &t,
        &t.zero_pose(),
        &Default::default(),
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("odd.bvh") && e.contains("no joint maps") && e.contains("thigh_l"),
        "{e}"
    );
    // A frame outside the clip, and a bad map line.
    let options = RetargetOptions {
        frames: Some(vec![0, 7]),
        ..Default::default()
    };
    let e = retarget_bvh(&bvh, Path::new("clip.bvh"), &t, &t.zero_pose(), &options)
        .unwrap_err()
        .to_string();
    assert!(e.contains("frame 7"), "{e}");
    let e = NameMap::parse("Hips pelvis\n", Path::new("names.toml"))
        .unwrap_err()
        .to_string();
    assert!(e.contains("names.toml") && e.contains('1'), "{e}");
}

#[test]
fn frames_are_sampled_by_fps_and_by_clip_part() {
    assert_eq!(
        sample_frames(10, 1.0 / 120.0, Some(2..9), Some(40.0)),
        vec![2, 5, 8]
    );
    assert_eq!(sample_frames(5, 0.1, None, None), vec![0, 1, 2, 3, 4]);
    let train = clip_part(1000, 0.0, 0.7, 200);
    let test = clip_part(1000, 0.7, 1.0, 50);
    assert_eq!((train.len(), test.len()), (200, 50));
    assert!(train.last() < test.first());
    assert_eq!((train[0], test[0], *test.last().unwrap()), (0, 700, 994));
}

/// The shared clips onto each other's skeletons (real names, real rests).
#[test]
fn the_shared_clips_retarget_onto_each_other() {
    let cmu = vinecs_testkit::require_data!("motion/cmu_01_01.bvh");
    let sword = vinecs_testkit::require_data!("motion/sword_attack.bvh");
    let t_bvh = vinecs_skeleton::bvh::read_bvh(&sword).unwrap();
    let (t, _) = t_bvh.to_skeleton(t_bvh.infer_units_to_metres()).unwrap();
    let src = vinecs_skeleton::bvh::read_bvh(&cmu).unwrap();
    let (s, m) = src.to_skeleton(src.infer_units_to_metres()).unwrap();
    let options = RetargetOptions {
        frames: Some(sample_frames(
            src.frame_count,
            src.frame_time,
            None,
            Some(10.0),
        )),
        ..Default::default()
    };
    let r = retarget_bvh(&src, &cmu, &t, &t.zero_pose(), &options).unwrap();
    let errors = bone_direction_errors(&s, &m, &t, &r).unwrap();
    let mean = errors.iter().sum::<f64>() / errors.len() as f64;
    let nb = r.bones.len();
    for (b, pair) in r.bones.iter().enumerate() {
        let e: Vec<f64> = errors.iter().skip(b).step_by(nb).cloned().collect();
        eprintln!(
            "  {} -> {}: mean {:.4}°, max {:.4}°",
            s.joints[pair.source].name,
            s.joints[pair.source_end].name,
            e.iter().sum::<f64>() / e.len() as f64,
            e.iter().cloned().fold(0.0, f64::max)
        );
    }
    eprintln!(
        "cmu onto the sword skeleton: {} frames, {} bones, mean direction error {mean:.3}°, mapped {}",
        r.motion.len(),
        r.bones.len(),
        r.mapped.len()
    );
    // Both are full 3-DOF ball joints: directions are reproduced exactly (CMU's neck
    // bone, bent by the unpaired `Neck1`, is not among the bones).
    let worst = errors.iter().cloned().fold(0.0, f64::max);
    assert!(worst < 1e-3, "{worst}");
    assert_eq!(nb, 15);
    assert!(r.mapped.len() >= 17, "{:?}", r.mapped);
}
