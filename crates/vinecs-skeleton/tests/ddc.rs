//! The ddc character (Skeletool files): reading, FK, skinning, pose features, round trips.

mod common;

use common::*;
use glam::DVec3;
use vinecs_skeleton::skeletool::*;
use vinecs_skeleton::*;

#[test]
fn skeleton_counts_and_conversions() {
    let Some(d) = ddc() else { return };
    let s = read_skeleton(&d.join("ddc.skeleton")).unwrap();
    assert_eq!(s.joints.len(), 173);
    assert_eq!(s.dofs.len(), 107);
    assert_eq!(s.markers.len(), 97);
    let root = &s.joints[0];
    assert_eq!(root.name, "Root_tx");
    assert_eq!(root.parent, None);
    assert!((root.offset - DVec3::new(0.0, 0.4, 0.069)).length() < 1e-12);
    // Root translation: weight 1000 mm per unit -> 1 m per unit.
    let tx = s.dof_index("translate_x").unwrap();
    assert_eq!(s.dofs[tx].targets, vec![(0, 1.0)]);
    let ry = s.dof_index("rotate_y").unwrap();
    assert_eq!(s.dofs[ry].targets[0].1, 3.0);
    let lean = s.dof_index("spine_lean").unwrap();
    assert_eq!(s.dofs[lean].limits, Some((-0.55, 0.55)));
    assert!(
        s.dofs[s.dof_index("spine_stretch").unwrap()]
            .targets
            .is_empty()
    );
    let la = s.joint_index("LeftArm_ry").unwrap();
    assert_eq!(bone_joint(&s, "LeftArm"), Some(la));
    assert_eq!(bone_joint(&s, "GlobalScale"), s.joint_index("GlobalScale"));
    assert_eq!(s.children(0), vec![1]);
    for (i, j) in s.joints.iter().enumerate() {
        assert!(j.parent.is_none_or(|p| p < i));
    }
}

#[test]
fn skeletool_round_trips_are_exact() {
    let Some(d) = ddc() else { return };
    let dir = scratch("roundtrip");
    let s = read_skeleton(&d.join("ddc.skeleton")).unwrap();
    write_skeleton(&dir.join("a.skeleton"), &s).unwrap();
    let s2 = read_skeleton(&dir.join("a.skeleton")).unwrap();
    assert_eq!(s, s2);
    let m = read_motion(&d.join("poseAngles.motion")).unwrap();
    write_motion(&dir.join("a.motion"), &m).unwrap();
    assert_eq!(m, read_motion(&dir.join("a.motion")).unwrap());
    let skin = read_skin(&d.join("ddc.skin"), &s).unwrap();
    write_skin(&dir.join("a.skin"), &skin).unwrap();
    assert_eq!(skin, read_skin(&dir.join("a.skin"), &s).unwrap());
    let ch = read_character(&d.join("ddc.character")).unwrap();
    write_character(&dir.join("copy.character"), &ch).unwrap();
    let ch2 = read_character(&dir.join("copy.character")).unwrap();
    assert_eq!(ch.skeleton, ch2.skeleton);
    assert_eq!(ch.skin, ch2.skin);
    assert_eq!(ch.rest_pose, ch2.rest_pose);
    assert_eq!(
        std::fs::canonicalize(&ch.mesh_path).unwrap(),
        std::fs::canonicalize(&ch2.mesh_path).unwrap()
    );
}

#[test]
fn motion_reads_exactly() {
    let Some(d) = ddc() else { return };
    let t = std::time::Instant::now();
    let m = read_motion(&d.join("poseAngles.motion")).unwrap();
    let el = t.elapsed();
    eprintln!("read poseAngles.motion: {:.1} ms", el.as_secs_f64() * 1e3);
    assert_eq!(m.len(), 1000);
    assert_eq!(m.dof_count, 107);
    assert_eq!(m.frame_ids[0], 0);
    assert_eq!(m.frame(0)[0], 2.16378);
    let rest = read_motion(&d.join("ddc.motion")).unwrap();
    assert_eq!(rest.len(), 1);
    assert_eq!(rest.frame(0)[0], 0.440301);
}

#[test]
fn skin_glued_index_quirk_matters() {
    let Some(d) = ddc() else { return };
    let s = read_skeleton(&d.join("ddc.skeleton")).unwrap();
    let skin = read_skin(&d.join("ddc.skin"), &s).unwrap();
    assert_eq!(skin.weights.vertex_count(), 5514);
    assert_eq!(skin.bone_names.len(), 69);
    let err = skin.weights.max_sum_error();
    assert!(err < 1e-5, "max sum error {err}");
    // Vertex 1000's first weight reads `0.7768331000` in the file.
    let text = std::fs::read_to_string(d.join("ddc.skin")).unwrap();
    let line = text.lines().find(|l| l.starts_with("1000 ")).unwrap();
    let first = line.split_ascii_whitespace().nth(2).unwrap();
    assert!(first.ends_with("1000"));
    assert_eq!(
        skin.weights.influences(1000).1[0],
        first[..first.len() - 4].parse::<f32>().unwrap()
    );
    // The naive positional parse does not sum to 1 within 1e-5.
    let mut worst = 0.0f64;
    for l in text.lines().skip(4) {
        let t: Vec<&str> = l.split_ascii_whitespace().collect();
        let sum: f64 = t[1..].chunks(2).map(|p| p[1].parse::<f64>().unwrap()).sum();
        worst = worst.max((sum - 1.0).abs());
    }
    assert!(worst > 1e-4, "positional parse worst {worst}");
}

type Loaded = (Skeleton, Skin, Vec<f64>, Vec<[f32; 3]>);

fn load() -> Option<Loaded> {
    let d = ddc()?;
    let ch = read_character(&d.join("ddc.character")).unwrap();
    let verts = obj_positions(&ch.mesh_path, 0.001);
    Some((ch.skeleton, ch.skin, ch.rest_pose, verts))
}

#[test]
fn rest_pose_is_identity_and_joints_lie_in_the_mesh() {
    let Some((s, skin, rest, verts)) = load() else {
        return;
    };
    assert_eq!(verts.len(), 5514);
    let st = s.skinning_transforms(&rest, &rest).unwrap();
    for t in &st {
        assert!(t.abs_diff_eq(glam::DAffine3::IDENTITY, 1e-12));
    }
    let mut out = vec![[0.0f32; 3]; verts.len()];
    linear_blend_skinning(&verts, &skin.weights, &st, &mut out).unwrap();
    for (a, b) in verts.iter().zip(&out) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-5);
        }
    }
    dual_quaternion_skinning(&verts, &skin.weights, &st, &mut out).unwrap();
    for (a, b) in verts.iter().zip(&out) {
        for k in 0..3 {
            assert!((a[k] - b[k]).abs() < 1e-5);
        }
    }
    // FK of the rest pose: skinning joints lie inside the mesh's bounding box, and
    // each bone's joint is close to the vertices it influences most.
    let mut lo = DVec3::splat(f64::MAX);
    let mut hi = DVec3::splat(f64::MIN);
    for v in &verts {
        let p = DVec3::from(v.map(f64::from));
        lo = lo.min(p);
        hi = hi.max(p);
    }
    let pos = s.joint_positions(&rest).unwrap();
    let margin = 0.02;
    for &j in &skin.bone_joints {
        let p = pos[j];
        assert!(
            p.cmpge(lo - margin).all() && p.cmple(hi + margin).all(),
            "joint {} at {p} outside {lo}..{hi}",
            s.joints[j].name
        );
    }
    // Head above hips above feet; hands apart left/right.
    let y = |n: &str| pos[s.joint_index(n).unwrap()].y;
    assert!(y("Head_rx") > y("Spine_rx") && y("Spine_rx") > y("LeftFoot_rz"));
    let hx = |n: &str| pos[s.joint_index(n).unwrap()].x;
    assert!((hx("LeftHand_ry") - hx("RightHand_ry")).abs() > 0.5);
    // Mean distance from each vertex to its dominant bone's joint is body-sized.
    let mut mean = 0.0;
    for (v, vp) in verts.iter().enumerate() {
        let (js, ws) = skin.weights.influences(v);
        let k = (0..ws.len())
            .max_by(|a, b| ws[*a].total_cmp(&ws[*b]))
            .unwrap();
        mean += (pos[js[k] as usize] - DVec3::from(vp.map(f64::from))).length();
    }
    mean /= verts.len() as f64;
    assert!(mean < 0.2, "mean vertex-to-dominant-joint distance {mean}");
    // Every skinning joint has mesh vertices close by (it is inside the body).
    for &j in &skin.bone_joints {
        let near = verts
            .iter()
            .map(|v| (DVec3::from(v.map(f64::from)) - pos[j]).length())
            .fold(f64::MAX, f64::min);
        assert!(
            near < 0.12,
            "joint {} is {near} m from the mesh",
            s.joints[j].name
        );
    }
}

/// Hand-composed FK of the chain root → LeftHand_ry for frame `k` of poseAngles.
#[test]
fn fk_matches_hand_composition() {
    let Some(d) = ddc() else { return };
    let s = read_skeleton(&d.join("ddc.skeleton")).unwrap();
    let m = read_motion(&d.join("poseAngles.motion")).unwrap();
    for k in [0usize, 137, 999] {
        let pose = m.frame(k);
        let g = s.global_transforms(pose).unwrap();
        for end in ["LeftHand_ry", "RightFoot_rz", "Head_rx"] {
            let mut chain = vec![s.joint_index(end).unwrap()];
            while let Some(p) = s.joints[*chain.last().unwrap()].parent {
                chain.push(p);
            }
            chain.reverse();
            let (mut r, mut t) = (I3, [0.0; 3]);
            for &j in &chain {
                let jt = &s.joints[j];
                let param: f64 = s
                    .dofs
                    .iter()
                    .zip(pose)
                    .flat_map(|(dof, &v)| dof.targets.iter().map(move |&(jj, w)| (jj, w * v)))
                    .filter(|&(jj, _)| jj == j)
                    .map(|(_, x)| x)
                    .sum();
                let o = (jt.offset * jt.scale).to_array();
                let ro = apply(&r, o);
                t = [t[0] + ro[0], t[1] + ro[1], t[2] + ro[2]];
                let a = jt.axis.to_array();
                match jt.kind {
                    JointKind::Revolute => r = mul(&r, &rodrigues(a, param)),
                    JointKind::Prismatic => {
                        let n = (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
                        let ra = apply(&r, a.map(|x| x / n * param));
                        t = [t[0] + ra[0], t[1] + ra[1], t[2] + ra[2]];
                    }
                }
            }
            let gj = g[*chain.last().unwrap()];
            assert!(
                (gj.translation - DVec3::from(t)).length() < 1e-9,
                "{end} frame {k}"
            );
            let gm = gj.matrix3.to_cols_array_2d();
            for i in 0..3 {
                for c in 0..3 {
                    assert!((gm[c][i] - r[i][c]).abs() < 1e-9);
                }
            }
        }
    }
}

#[test]
fn batch_fk_equals_per_frame() {
    let Some(d) = ddc() else { return };
    let s = read_skeleton(&d.join("ddc.skeleton")).unwrap();
    let m = read_motion(&d.join("poseAngles.motion")).unwrap();
    let all = s.global_transforms_batch(&m).unwrap();
    assert_eq!(all.len(), 1000 * 173);
    for f in [0, 500, 999] {
        let g = s.global_transforms(m.frame(f)).unwrap();
        assert_eq!(&all[f * 173..(f + 1) * 173], &g[..]);
    }
    let mut bad = m.clone();
    bad.values[3 * 107 + 5] = f64::NAN;
    let e = s.global_transforms_batch(&bad).unwrap_err();
    let msg = e.to_string();
    assert!(msg.contains("frame 3") && msg.contains("rotate_x"), "{msg}");
    let e = s.global_transforms(&[0.0; 3]).unwrap_err();
    assert!(matches!(
        e,
        PoseError::WrongLength {
            expected: 107,
            got: 3
        }
    ));
}

/// `pose_frames` (batched FK + LBS of every frame) against a reference written here:
/// per frame, `Σ_j w_j S_j(θ) x̄` with the skinning transforms of that frame, on a spread of
/// frames including the first and last; and the frames are really posed (they differ).
/// Its speed is `bench_pose_all_frames`'s business.
#[test]
fn pose_frames_matches_a_reference_lbs_on_every_sampled_frame() {
    let Some((s, skin, rest, verts)) = load() else {
        return;
    };
    let d = ddc().unwrap();
    let m = read_motion(&d.join("poseAngles.motion")).unwrap();
    assert_eq!(m.len(), 1000);
    let nv = verts.len();
    let mut out = vec![[f32::NAN; 3]; m.len() * nv];
    pose_frames(&s, &m, &rest, &verts, &skin.weights, &mut out).unwrap();
    assert!(
        out.iter().flatten().all(|x| x.is_finite()),
        "every slot written"
    );
    let frames: Vec<usize> = (0..m.len()).step_by(37).chain([m.len() - 1]).collect();
    for &f in &frames {
        let st = s.skinning_transforms(m.frame(f), &rest).unwrap();
        let mut worst = 0f64;
        for v in 0..nv {
            let x = DVec3::from(verts[v].map(f64::from));
            let (js, ws) = skin.weights.influences(v);
            let want: DVec3 = js
                .iter()
                .zip(ws)
                .map(|(&j, &w)| w as f64 * st[j as usize].transform_point3(x))
                .sum();
            let got = DVec3::from(out[f * nv + v].map(f64::from));
            worst = worst.max((got - want).length());
        }
        assert!(worst < 2e-5, "frame {f}: worst deviation {worst} m");
    }
    // The motion moves the body: frame 999 is not frame 0, and not the rest shape.
    let moved = |f: usize| {
        (0..nv)
            .map(|v| {
                let (a, b) = (out[f * nv + v], verts[v]);
                ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
            })
            .fold(0f32, f32::max)
    };
    assert!(
        moved(999) > 0.05,
        "frame 999 moved at most {} m",
        moved(999)
    );
    assert_ne!(out[..nv], out[999 * nv..], "frames 0 and 999 are the same");
}

/// Benchmark (run with `--ignored --nocapture`): FK + LBS of all 1000 frames.
#[test]
#[ignore]
fn bench_pose_all_frames() {
    let Some((s, skin, rest, verts)) = load() else {
        return;
    };
    let d = ddc().unwrap();
    let t = std::time::Instant::now();
    let m = read_motion(&d.join("poseAngles.motion")).unwrap();
    eprintln!(
        "read poseAngles.motion: {:.1} ms",
        t.elapsed().as_secs_f64() * 1e3
    );
    let mut out = vec![[0.0f32; 3]; m.len() * verts.len()];
    let mut best = f64::MAX;
    for _ in 0..5 {
        let t = std::time::Instant::now();
        pose_frames(&s, &m, &rest, &verts, &skin.weights, &mut out).unwrap();
        best = best.min(t.elapsed().as_secs_f64());
    }
    eprintln!(
        "FK + LBS, {} frames x {} vertices: best {:.1} ms ({} threads)",
        m.len(),
        verts.len(),
        best * 1e3,
        rayon::current_num_threads()
    );
    let t = std::time::Instant::now();
    let fk = s.global_transforms_batch(&m).unwrap();
    eprintln!(
        "batch FK alone: {:.1} ms ({} transforms)",
        t.elapsed().as_secs_f64() * 1e3,
        fk.len()
    );
}

#[test]
fn pose_features_drop_root_translation_and_yaw() {
    let Some(d) = ddc() else { return };
    let s = read_skeleton(&d.join("ddc.skeleton")).unwrap();
    let m = read_motion(&d.join("poseAngles.motion")).unwrap();
    let chain: Vec<&str> = s
        .root_chain()
        .iter()
        .map(|&j| s.joints[j].name.as_str())
        .collect();
    assert_eq!(
        chain,
        [
            "Root_tx",
            "Root_ty",
            "Root_tz",
            "Root_ry",
            "Root_rz",
            "Root_rx",
            "GlobalScale"
        ]
    );
    let rd: Vec<&str> = s
        .root_dofs()
        .iter()
        .map(|&i| s.dofs[i].name.as_str())
        .collect();
    assert_eq!(
        rd,
        [
            "translate_x",
            "translate_y",
            "translate_z",
            "rotate_y",
            "rotate_z",
            "rotate_x",
            "global_scale"
        ]
    );
    assert_eq!(s.pose_feature_count(PoseEncoding::Dofs), 107 - 7 + 3);
    // A DOF that drives no joint moves nothing, so the unit-free encodings drop it.
    let idle = s.dofs.iter().filter(|d| d.targets.is_empty()).count();
    assert_eq!(idle, 1);
    assert_eq!(
        s.pose_feature_count(PoseEncoding::Angles),
        107 - 7 - idle + 3
    );
    let pose = m.frame(250).to_vec();
    for enc in [
        PoseEncoding::Dofs,
        PoseEncoding::Angles,
        PoseEncoding::Rotation6d,
    ] {
        let f = s.pose_features(&pose, enc).unwrap();
        assert_eq!(f.len(), s.pose_feature_count(enc));
        let up = DVec3::new(f[f.len() - 3], f[f.len() - 2], f[f.len() - 1]);
        assert!((up.length() - 1.0).abs() < 1e-12);
        let mut moved = pose.clone();
        moved[0] += 1.3;
        moved[1] -= 0.2;
        moved[2] += 4.0;
        moved[s.dof_index("rotate_y").unwrap()] += 0.7; // yaw: weight 3 -> 2.1 rad
        let g0 = s.global_transforms(&pose).unwrap();
        let g1 = s.global_transforms(&moved).unwrap();
        // The move really is a world rotation about y plus a translation.
        let delta = g1[50] * g0[50].inverse();
        assert!((delta.matrix3 * DVec3::Y - DVec3::Y).length() < 1e-9);
        assert!(delta.matrix3.x_axis.x < 0.0);
        let f1 = s.pose_features(&moved, enc).unwrap();
        for (a, b) in f.iter().zip(&f1) {
            assert!((a - b).abs() < 1e-9, "{enc:?}");
        }
        // Pitch changes the up vector.
        let mut pitched = pose.clone();
        pitched[s.dof_index("rotate_x").unwrap()] += 0.2;
        let f2 = s.pose_features(&pitched, enc).unwrap();
        assert!(
            (f2[f.len() - 2] - f[f.len() - 2]).abs() + (f2[f.len() - 1] - f[f.len() - 1]).abs()
                > 1e-3
        );
    }
}
