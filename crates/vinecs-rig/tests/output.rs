//! Regularizer sets, geodesics and the run-folder round trip.

mod common;

use glam::DVec3;
use std::collections::BTreeMap;
use vinecs_rig::{
    BoneHeatOptions, BoneSegment, RigMeta, RigOutput, VertexSets, bone_heat, geodesic_distances,
};

#[test]
fn sets_geodesics_and_run_folder_round_trip() {
    let mut mesh = common::sphere(3);
    for p in &mut mesh.positions {
        *p = [0.2 * p[0], 0.6 * p[1], 0.2 * p[2]];
    }
    let bones = [
        BoneSegment {
            joint: 0,
            a: DVec3::new(0.0, -0.5, 0.0),
            b: DVec3::ZERO,
        },
        BoneSegment {
            joint: 2,
            a: DVec3::ZERO,
            b: DVec3::new(0.0, 0.5, 0.0),
        },
    ];
    let weights = bone_heat(&mesh, &bones, 3, &BoneHeatOptions::default()).unwrap();
    let n = mesh.vertex_count();
    let labels: Vec<u8> = mesh
        .positions
        .iter()
        .map(|p| if p[1] > 0.3 { 13 } else { 5 })
        .collect();
    let sets = VertexSets::new(&weights, 3, 0.95, Some(&labels)).unwrap();
    assert_eq!(sets.parts.len(), 3);
    assert!(sets.parts[1].is_empty());
    assert_eq!(sets.parts[0].len() + sets.parts[2].len(), n);
    for (j, part) in sets.parts.iter().enumerate() {
        assert!(
            part.iter()
                .all(|&v| sets.dominant[v as usize] == Some(j as u32))
        );
    }
    // Rigid vertices: exactly those with a weight above u.
    for v in 0..n {
        let rigid = weights.influences(v).1.iter().any(|&w| w > 0.95);
        assert_eq!(rigid, sets.rigid.binary_search(&(v as u32)).is_ok());
    }
    assert!(
        !sets.rigid.is_empty() && sets.rigid.len() < n,
        "{} rigid of {n}",
        sets.rigid.len()
    );
    let skin_count = labels.iter().filter(|&&l| l == 13).count();
    assert_eq!(sets.skin.len(), skin_count);
    assert!(sets.rigid_skin().iter().all(|v| labels[*v as usize] == 13));

    let g = geodesic_distances(&mesh, &sets.parts).unwrap();
    assert_eq!((g.vertex_count, g.joint_count), (n, 3));
    assert!(g.distances.iter().all(|&d| (0.0..=1.0).contains(&d)));
    // Diameter of the ellipsoid along edges: at least the pole-to-pole path (1.33 m).
    assert!(
        g.max_distance > 1.3 && g.max_distance < 1.5,
        "{}",
        g.max_distance
    );
    for v in 0..n {
        assert_eq!(
            g.get(v, 1),
            1.0,
            "a joint without a part is as far as can be"
        );
        let j = sets.dominant[v].unwrap() as usize;
        assert_eq!(g.get(v, j), 0.0);
        let other = 2 - j;
        assert!(g.get(v, other) > 0.0);
    }
    // The bottom pole is far from the top part.
    let bottom = (0..n)
        .min_by(|&a, &b| mesh.positions[a][1].total_cmp(&mesh.positions[b][1]))
        .unwrap();
    assert!(g.get(bottom, 2) > 0.3);

    let out = RigOutput {
        meta: RigMeta {
            format: "vinecs-rig".into(),
            version: 1,
            template: "mesh.ply".into(),
            skeleton: "skeleton.skeleton".into(),
            vertex_count: n,
            joint_names: vec!["a".into(), "b".into(), "c".into()],
            skinning_joints: vec![0, 2],
            canonical_pose: vec![0.0, 0.5],
            options: BoneHeatOptions::default(),
            label_source: "test".into(),
            timings: BTreeMap::from([("bone_heat".to_string(), 0.01)]),
            counts: BTreeMap::from([("bones".to_string(), 2)]),
            template_scale: None,
            weights_source: None,
        },
        weights,
        labels: Some(labels),
        sets,
        geodesics: g,
    };
    let run = vinecs_testkit::scratch("rig-output");
    out.write(&run).unwrap();
    let back = RigOutput::read(&run).unwrap();
    assert_eq!(back, out);
    // Without labels the labels file goes away.
    let mut unlabelled = out.clone();
    unlabelled.labels = None;
    unlabelled.write(&run).unwrap();
    assert_eq!(RigOutput::read(&run).unwrap().labels, None);
    // A truncated geodesics file is a clear error.
    let path = run.join("rig/geodesics.bin");
    let bytes = std::fs::read(&path).unwrap();
    std::fs::write(&path, &bytes[..bytes.len() - 4]).unwrap();
    let err = RigOutput::read(&run).unwrap_err().to_string();
    assert!(err.contains("geodesics.bin"), "{err}");
}
