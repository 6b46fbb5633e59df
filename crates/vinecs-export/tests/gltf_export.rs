//! glTF export: import back with the `gltf` crate, evaluate skinning (and morph
//! targets) on the CPU from the imported nodes / animation / skin, compare with
//! vinecs' own posing; run the Khronos validator when it is installed.

use glam::{DAffine3, DMat4, DQuat, DVec3};
use std::path::{Path, PathBuf};
use vinecs_export::{
    CharacterRef, GlbOptions, MorphBake, MorphInterpolation, build_glb, limit_influences,
    sample_frames, split_uv_seams,
};
use vinecs_geometry::{Mesh, TexCoords};
use vinecs_skeleton::{
    Dof, Joint, JointKind, Motion, Skeleton, SkinWeights, dual_quaternion_skinning,
    linear_blend_skinning,
};
use vinecs_testkit::skip;

/// The shared data folder holding `ddc/`; `None` after a visible skip (a failure under CI).
fn test_data() -> Option<PathBuf> {
    vinecs_testkit::shared_data("ddc/ddc.character")?;
    Some(vinecs_testkit::shared_data_root())
}

/// A small synthetic character: a tube on a 6-joint chain (prismatic root, zero-offset
/// chains, a DOF driving two joints), with colours and seamed UVs.
fn synthetic() -> (Mesh, Skeleton, SkinWeights, Vec<f64>, Motion) {
    let j = |name: &str, kind, parent, offset: [f64; 3], axis: [f64; 3]| Joint {
        name: name.into(),
        kind,
        parent,
        offset: DVec3::from(offset),
        axis: DVec3::from(axis),
        scale: 1.0,
    };
    use JointKind::*;
    let joints = vec![
        j("root_tx", Prismatic, None, [0.1, 0.0, 0.0], [1.0, 0.0, 0.0]),
        j("root_ty", Prismatic, Some(0), [0.0; 3], [0.0, 1.0, 0.0]),
        j("root_ry", Revolute, Some(1), [0.0; 3], [0.0, 1.0, 0.0]),
        j(
            "spine_rz",
            Revolute,
            Some(2),
            [0.0, 0.4, 0.0],
            [0.0, 0.0, 1.0],
        ),
        j("spine_rx", Revolute, Some(3), [0.0; 3], [1.0, 0.0, 0.2]),
        j(
            "neck_rz",
            Revolute,
            Some(4),
            [0.0, 0.4, 0.05],
            [0.0, 0.0, 1.0],
        ),
    ];
    let dof = |name: &str, targets: Vec<(usize, f64)>| Dof {
        name: name.into(),
        limits: None,
        targets,
    };
    let dofs = vec![
        dof("tx", vec![(0, 1.0)]),
        dof("ty", vec![(1, 1.0)]),
        dof("ry", vec![(2, 3.0)]),
        dof("bend", vec![(3, 1.0), (5, 0.5)]),
        dof("twist", vec![(4, 1.0)]),
    ];
    let sk = Skeleton::new(joints, dofs, vec![], vec![]).unwrap();
    // Tube: rings along y from 0 to 1.2 around x = 0.1.
    let (rings, seg) = (13, 12);
    let mut positions = Vec::new();
    let mut colors = Vec::new();
    for r in 0..rings {
        let y = 1.2 * r as f32 / (rings - 1) as f32;
        for s in 0..seg {
            let a = std::f32::consts::TAU * s as f32 / seg as f32;
            positions.push([0.1 + 0.1 * a.cos(), y, 0.1 * a.sin()]);
            colors.push([r as f32 / rings as f32, 0.5, s as f32 / seg as f32]);
        }
    }
    let mut triangles = Vec::new();
    let mut uvt = Vec::new();
    let uv_index = |r: usize, s: usize| (r * (seg + 1) + s) as u32;
    let mut coords = Vec::new();
    for r in 0..rings {
        for s in 0..=seg {
            coords.push([s as f32 / seg as f32, r as f32 / (rings - 1) as f32]);
        }
    }
    for r in 0..rings - 1 {
        for s in 0..seg {
            let v = |r: usize, s: usize| (r * seg + s % seg) as u32;
            triangles.push([v(r, s), v(r, s + 1), v(r + 1, s + 1)]);
            uvt.push([uv_index(r, s), uv_index(r, s + 1), uv_index(r + 1, s + 1)]);
            triangles.push([v(r, s), v(r + 1, s + 1), v(r + 1, s)]);
            uvt.push([uv_index(r, s), uv_index(r + 1, s + 1), uv_index(r + 1, s)]);
        }
    }
    let mut mesh = Mesh::new(positions, triangles);
    mesh.colors = Some(colors);
    mesh.uvs = Some(TexCoords {
        coords,
        triangles: uvt,
    });
    // Smooth weights over root_ry, spine_rx, neck_rz by height, plus a little of all.
    let lists: Vec<Vec<(u32, f32)>> = mesh
        .positions
        .iter()
        .map(|p| {
            let y = p[1];
            let a = (1.0 - (y / 0.4)).clamp(0.0, 1.0);
            let c = ((y - 0.6) / 0.4).clamp(0.0, 1.0);
            let b = (1.0 - a - c).max(0.0);
            vec![
                (2, a + 0.05),
                (4, b + 0.05),
                (5, c + 0.05),
                (3, 0.02),
                (0, 0.01),
            ]
        })
        .collect();
    let mut w = SkinWeights::from_lists(&lists);
    w.normalize();
    let canonical = vec![0.0, 0.0, 0.05, 0.1, 0.0];
    let mut motion = Motion::new(5);
    for f in 0..20 {
        let t = f as f64 / 19.0;
        motion.push(
            f,
            &[
                0.3 * t,
                0.1 * (t * 6.0).sin(),
                0.3 * (t * 3.0).sin(),
                1.2 * (t * 4.0).sin(),
                0.8 * t,
            ],
        );
    }
    motion.frame_time = Some(1.0 / 30.0);
    (mesh, sk, w, canonical, motion)
}

struct Imported {
    positions: Vec<[f32; 3]>,
    joints: Vec<Vec<[u16; 4]>>,
    weights: Vec<Vec<[f32; 4]>>,
    targets: Vec<Vec<[f32; 3]>>,
    parent: Vec<Option<usize>>,
    /// Node rest TRS.
    rest: Vec<(DVec3, DQuat)>,
    skin_joints: Vec<usize>,
    ibm: Vec<DMat4>,
    /// (node, path, times, values flattened)
    channels: Vec<(usize, String, Vec<f32>, Vec<f32>)>,
}

fn import(bytes: &[u8]) -> Imported {
    let g = gltf::Gltf::from_slice(bytes).expect("gltf crate parses the GLB");
    let blob = g.blob.clone().expect("BIN chunk");
    let get = |_: gltf::Buffer| Some(&blob[..]);
    let doc = &g.document;
    let n = doc.nodes().count();
    let mut parent = vec![None; n];
    let mut rest = vec![(DVec3::ZERO, DQuat::IDENTITY); n];
    for node in doc.nodes() {
        for c in node.children() {
            parent[c.index()] = Some(node.index());
        }
        let (t, r, s) = node.transform().decomposed();
        assert_eq!(s, [1.0; 3]);
        rest[node.index()] = (
            DVec3::from(t.map(f64::from)),
            DQuat::from_xyzw(r[0] as f64, r[1] as f64, r[2] as f64, r[3] as f64),
        );
    }
    let mesh_node = doc.nodes().find(|n| n.skin().is_some()).unwrap();
    assert!(
        parent[mesh_node.index()].is_none(),
        "skinned mesh node is a root"
    );
    let skin = mesh_node.skin().unwrap();
    let skin_joints: Vec<usize> = skin.joints().map(|j| j.index()).collect();
    let ibm: Vec<DMat4> = skin
        .reader(get)
        .read_inverse_bind_matrices()
        .unwrap()
        .map(|m| DMat4::from_cols_array_2d(&m.map(|c| c.map(f64::from))))
        .collect();
    let prim = mesh_node.mesh().unwrap().primitives().next().unwrap();
    let r = prim.reader(get);
    let positions: Vec<[f32; 3]> = r.read_positions().unwrap().collect();
    let mut joints = Vec::new();
    let mut weights = Vec::new();
    for set in 0..2 {
        if let Some(j) = r.read_joints(set) {
            joints.push(j.into_u16().collect());
            weights.push(r.read_weights(set).unwrap().into_f32().collect());
        }
    }
    let targets: Vec<Vec<[f32; 3]>> = r
        .read_morph_targets()
        .map(|(p, _, _)| p.unwrap().collect())
        .collect();
    let mut channels = Vec::new();
    for anim in doc.animations() {
        for ch in anim.channels() {
            let rd = ch.reader(get);
            let times: Vec<f32> = rd.read_inputs().unwrap().collect();
            use gltf::animation::util::ReadOutputs;
            let (path, values): (&str, Vec<f32>) = match rd.read_outputs().unwrap() {
                ReadOutputs::Translations(t) => ("translation", t.flatten().collect()),
                ReadOutputs::Rotations(q) => ("rotation", q.into_f32().flatten().collect()),
                ReadOutputs::MorphTargetWeights(w) => ("weights", w.into_f32().collect()),
                ReadOutputs::Scales(s) => ("scale", s.flatten().collect()),
            };
            channels.push((ch.target().node().index(), path.to_string(), times, values));
        }
    }
    Imported {
        positions,
        joints,
        weights,
        targets,
        parent,
        rest,
        skin_joints,
        ibm,
        channels,
    }
}

/// The key index of `time` in `times` (exact key times are sampled).
fn key(times: &[f32], time: f32) -> Option<usize> {
    times.iter().position(|&t| (t - time).abs() < 1e-6)
}

/// glTF skinning at an animation key time, on the CPU: node TRS from the channels,
/// world matrices down the hierarchy, joint matrices `G · IBM`, morphs, blend.
fn evaluate(im: &Imported, time: f32, with_morphs: bool) -> (Vec<[f32; 3]>, Vec<DAffine3>) {
    let mut local = im.rest.clone();
    let mut morph_w = vec![0.0f32; im.targets.len()];
    for (node, path, times, values) in &im.channels {
        let Some(k) = key(times, time) else { continue };
        match path.as_str() {
            "translation" => {
                local[*node].0 = DVec3::new(
                    values[3 * k] as f64,
                    values[3 * k + 1] as f64,
                    values[3 * k + 2] as f64,
                )
            }
            "rotation" => {
                let q = &values[4 * k..4 * k + 4];
                local[*node].1 =
                    DQuat::from_xyzw(q[0] as f64, q[1] as f64, q[2] as f64, q[3] as f64)
            }
            "weights" => {
                let n = morph_w.len();
                morph_w.copy_from_slice(&values[n * k..n * k + n]);
            }
            _ => panic!("unexpected channel {path}"),
        }
    }
    let mut global = vec![DAffine3::IDENTITY; local.len()];
    // Parents precede children in vinecs' export; resolve in order anyway.
    let mut done = vec![false; local.len()];
    while done.iter().any(|d| !d) {
        for i in 0..local.len() {
            if done[i] {
                continue;
            }
            let l = DAffine3::from_rotation_translation(local[i].1, local[i].0);
            match im.parent[i] {
                None => {
                    global[i] = l;
                    done[i] = true;
                }
                Some(p) if done[p] => {
                    global[i] = global[p] * l;
                    done[i] = true;
                }
                _ => {}
            }
        }
    }
    let jm: Vec<DMat4> = im
        .skin_joints
        .iter()
        .zip(&im.ibm)
        .map(|(&n, ibm)| DMat4::from(global[n]) * *ibm)
        .collect();
    let out = (0..im.positions.len())
        .map(|v| {
            let mut p = DVec3::from(im.positions[v].map(f64::from));
            if with_morphs {
                for (t, &w) in im.targets.iter().zip(&morph_w) {
                    p += DVec3::from(t[v].map(f64::from)) * w as f64;
                }
            }
            let mut acc = DVec3::ZERO;
            for (js, ws) in im.joints.iter().zip(&im.weights) {
                for k in 0..4 {
                    acc += jm[js[v][k] as usize].transform_point3(p) * ws[v][k] as f64;
                }
            }
            acc.as_vec3().to_array()
        })
        .collect();
    (out, global)
}

fn max_dist(a: &[[f32; 3]], b: &[[f32; 3]]) -> f64 {
    a.iter()
        .zip(b)
        .map(|(p, q)| (DVec3::from(p.map(f64::from)) - DVec3::from(q.map(f64::from))).length())
        .fold(0.0, f64::max)
}

/// Exports with a motion and DQS-baked morphs, imports back, checks nodes, LBS and
/// morphs; returns the GLB bytes.
fn round_trip(
    mesh: &Mesh,
    sk: &Skeleton,
    weights: &SkinWeights,
    canonical: &[f64],
    motion: &Motion,
    morph_count: usize,
    label: &str,
) -> Vec<u8> {
    let ch = CharacterRef {
        mesh,
        skeleton: sk,
        weights,
        canonical_pose: canonical,
    };
    let root = sk.joints.iter().position(|j| j.parent.is_none()).unwrap() as u32;
    let (limited, _, _) = limit_influences(weights, 8, root);
    let frames = sample_frames(motion.len(), morph_count);
    // "Pose-dependent" positions: DQS with the exported weights.
    let dqs: Vec<Vec<[f32; 3]>> = frames
        .iter()
        .map(|&f| {
            let s = sk.skinning_transforms(motion.frame(f), canonical).unwrap();
            let mut out = vec![[0.0; 3]; mesh.vertex_count()];
            dual_quaternion_skinning(&mesh.positions, &limited, &s, &mut out).unwrap();
            out
        })
        .collect();
    let t0 = std::time::Instant::now();
    let (bytes, summary) = build_glb(
        &ch,
        &GlbOptions {
            name: label.into(),
            motion: Some(motion),
            morphs: Some(MorphBake {
                frames: frames.clone(),
                positions: &dqs,
                interpolation: MorphInterpolation::Linear,
            }),
            ..Default::default()
        },
    )
    .unwrap();
    eprintln!(
        "{label}: {} bytes in {:.3} s: {}",
        bytes.len(),
        t0.elapsed().as_secs_f64(),
        serde_json::to_string(&summary).unwrap()
    );
    let im = import(&bytes);
    let split = split_uv_seams(mesh);
    assert_eq!(im.positions.len(), split.source.len());
    assert_eq!(im.targets.len(), frames.len());
    let dt = motion.frame_time.unwrap_or(1.0 / 25.0);
    // A frame between sampled ones for LBS + node checks, a sampled one for morphs.
    for &f in &[motion.len() / 3, motion.len() - 1] {
        let time = (f as f64 * dt) as f32;
        let (got, global) = evaluate(&im, time, false);
        let g = sk.global_transforms(motion.frame(f)).unwrap();
        let node_err = g
            .iter()
            .zip(&global)
            .map(|(a, b)| {
                (a.translation - b.translation).length().max(
                    (a.matrix3 - b.matrix3)
                        .to_cols_array()
                        .iter()
                        .fold(0.0f64, |m, v| m.max(v.abs())),
                )
            })
            .fold(0.0, f64::max);
        let s = sk.skinning_transforms(motion.frame(f), canonical).unwrap();
        let mut lbs = vec![[0.0; 3]; mesh.vertex_count()];
        linear_blend_skinning(&mesh.positions, &limited, &s, &mut lbs).unwrap();
        let expect: Vec<[f32; 3]> = split.source.iter().map(|&v| lbs[v as usize]).collect();
        let err = max_dist(&got, &expect);
        eprintln!(
            "{label}: frame {f}: node transforms max error {node_err:.2e}, LBS positions max error {err:.2e} m"
        );
        assert!(node_err < 1e-5, "node transforms differ by {node_err}");
        assert!(err < 1e-4, "skinned positions differ by {err} m");
    }
    for (i, &f) in frames.iter().enumerate() {
        let time = (f as f64 * dt) as f32;
        let (got, _) = evaluate(&im, time, true);
        let expect: Vec<[f32; 3]> = split.source.iter().map(|&v| dqs[i][v as usize]).collect();
        let err = max_dist(&got, &expect);
        let (plain, _) = evaluate(&im, time, false);
        let lbs_vs_dqs = max_dist(&plain, &expect);
        if i == frames.len() / 2 {
            eprintln!(
                "{label}: sampled frame {f}: morph+LBS vs DQS max error {err:.2e} m (plain LBS vs DQS {lbs_vs_dqs:.2e} m)"
            );
        }
        assert!(err < 1e-4, "frame {f}: morph targets miss DQS by {err} m");
    }
    bytes
}

/// Runs the Khronos validator on `bytes` when available.
fn validate(bytes: &[u8], label: &str) {
    let Some(dir) = std::env::var_os("VINECS_GLTF_VALIDATOR") else {
        return skip("validator: VINECS_GLTF_VALIDATOR is not set (npm install gltf-validator)");
    };
    let dir = PathBuf::from(dir);
    let tmp = vinecs_testkit::scratch(&format!("export-{label}"));
    let glb = tmp.join("model.glb");
    std::fs::write(&glb, bytes).unwrap();
    let script = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/validate_gltf.js");
    let out = std::process::Command::new("node")
        .arg(&script)
        .arg(&glb)
        .env("VINECS_GLTF_VALIDATOR", &dir)
        .output();
    let out = match out {
        Ok(o) => o,
        Err(e) => return skip(format!("validator: node not runnable: {e}")),
    };
    if out.status.code() == Some(2) {
        return skip(format!(
            "validator: {}",
            String::from_utf8_lossy(&out.stderr)
        ));
    }
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap_or_else(|e| {
        panic!(
            "validator output: {e}: {}",
            String::from_utf8_lossy(&out.stderr)
        )
    });
    let issues = &report["issues"];
    eprintln!(
        "{label}: glTF validator {}: {} errors, {} warnings, {} infos, {} hints",
        report["validatorVersion"],
        issues["numErrors"],
        issues["numWarnings"],
        issues["numInfos"],
        issues["numHints"]
    );
    for m in issues["messages"].as_array().into_iter().flatten().take(20) {
        eprintln!("  {} {} {}", m["severity"], m["code"], m["pointer"]);
    }
    assert_eq!(issues["numErrors"], 0, "validator errors: {issues:#}");
}

#[test]
fn synthetic_round_trip_and_validator() {
    let (mesh, sk, w, canonical, motion) = synthetic();
    let bytes = round_trip(&mesh, &sk, &w, &canonical, &motion, 5, "synthetic");
    validate(&bytes, "synthetic");
    // Without UV seams (no uvs): one exported vertex per vertex, COLOR_0 present.
    let mut plain = mesh.clone();
    plain.uvs = None;
    let ch = CharacterRef {
        mesh: &plain,
        skeleton: &sk,
        weights: &w,
        canonical_pose: &canonical,
    };
    let (bytes, s) = build_glb(&ch, &GlbOptions::default()).unwrap();
    assert_eq!(s.exported_vertices, plain.vertex_count());
    assert!(s.attributes.contains(&"COLOR_0".to_string()));
    assert!(s.attributes.contains(&"JOINTS_1".to_string()));
    validate(&bytes, "synthetic-static");
}

#[test]
fn ddc_round_trip_and_validator() {
    let Some(data) = test_data() else { return };
    let ddc = data.join("ddc");
    let ch = vinecs_skeleton::skeletool::read_character(&ddc.join("ddc.character")).unwrap();
    let mut mesh = vinecs_geometry::read_obj(&ch.mesh_path).unwrap();
    for p in &mut mesh.positions {
        *p = p.map(|c| c * 0.001);
    }
    let full = vinecs_skeleton::skeletool::read_motion(&ddc.join("poseAngles.motion")).unwrap();
    let mut motion = Motion::new(full.dof_count);
    for f in 0..60 {
        motion.push(f as i64, full.frame(f * 5));
    }
    let bytes = round_trip(
        &mesh,
        &ch.skeleton,
        &ch.skin.weights,
        &ch.rest_pose,
        &motion,
        6,
        "ddc",
    );
    let g = gltf::Gltf::from_slice(&bytes).unwrap();
    assert_eq!(g.document.nodes().count(), ch.skeleton.joints.len() + 1);
    assert_eq!(g.document.images().count(), 1, "ddc texture embedded");
    validate(&bytes, "ddc");
}

#[test]
fn influences_are_limited_and_normalized() {
    let lists: Vec<Vec<(u32, f32)>> = vec![
        (0..12).map(|j| (j, 1.0 + j as f32)).collect(),
        vec![(3, 0.3), (3, 0.2), (1, 0.25)],
        vec![],
    ];
    let w = SkinWeights::from_lists(&lists);
    let (l, truncated, empty) = limit_influences(&w, 8, 7);
    assert_eq!((truncated, empty), (1, 1));
    let (j0, w0) = l.influences(0);
    assert_eq!(j0.len(), 8);
    assert_eq!(j0[0], 11);
    assert!(!j0.contains(&0));
    for v in 0..3 {
        let s: f32 = l.influences(v).1.iter().sum();
        assert!((s - 1.0).abs() <= 1e-6, "vertex {v} sums to {s}");
    }
    assert!(w0.windows(2).all(|p| p[0] >= p[1]));
    assert_eq!(l.influences(1).0, &[3, 1]);
    assert_eq!(l.influences(2), (&[7u32][..], &[1.0f32][..]));
}
