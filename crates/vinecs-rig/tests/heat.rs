//! Bone heat against independent computations: a dense solve of the same
//! system written from scratch, visibility on a concave mesh, bad input.

mod common;

use glam::DVec3;
use vinecs_geometry::Mesh;
use vinecs_rig::{BoneHeatOptions, BoneSegment, RigError, bone_heat, heat_system};

fn p64(m: &Mesh, i: usize) -> DVec3 {
    DVec3::from(m.positions[i].map(f64::from))
}

/// Gaussian elimination with partial pivoting on a dense row-major system.
fn dense_solve(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Vec<f64> {
    let n = b.len();
    for k in 0..n {
        let piv = (k..n)
            .max_by(|&i, &j| a[i][k].abs().total_cmp(&a[j][k].abs()))
            .unwrap();
        a.swap(k, piv);
        b.swap(k, piv);
        for i in k + 1..n {
            let f = a[i][k] / a[k][k];
            if f != 0.0 {
                for j in k..n {
                    a[i][j] -= f * a[k][j];
                }
                b[i] -= f * b[k];
            }
        }
    }
    let mut x = vec![0.0; n];
    for k in (0..n).rev() {
        let s: f64 = (k + 1..n).map(|j| a[k][j] * x[j]).sum();
        x[k] = (b[k] - s) / a[k][k];
    }
    x
}

fn seg_distance(p: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared()).clamp(0.0, 1.0);
    (p - (a + t * ab)).length()
}

#[test]
fn heat_system_matches_a_dense_solve_written_from_the_paper() {
    // A sphere of radius 0.3 m (convex: every bone is visible) with two bones
    // along the y axis, moving with joints 0 and 2 of a 3-joint skeleton.
    let mut mesh = common::sphere(2);
    for p in &mut mesh.positions {
        *p = p.map(|c| 0.3 * c);
    }
    let bones = [
        BoneSegment {
            joint: 0,
            a: DVec3::new(0.0, -0.2, 0.01),
            b: DVec3::new(0.0, 0.0, 0.0),
        },
        BoneSegment {
            joint: 2,
            a: DVec3::new(0.0, 0.0, 0.0),
            b: DVec3::new(0.02, 0.2, 0.0),
        },
    ];
    let n = mesh.vertex_count();
    // Independent system: L (half-cotangent weights) + diag(A_i H_i).
    let mut a = vec![vec![0.0; n]; n];
    let mut area = vec![0.0; n];
    for t in &mesh.triangles {
        let q = t.map(|i| p64(&mesh, i as usize));
        let tri_area = 0.5 * (q[1] - q[0]).cross(q[2] - q[0]).length();
        for k in 0..3 {
            area[t[k] as usize] += tri_area;
            let (e1, e2) = (q[(k + 1) % 3] - q[k], q[(k + 2) % 3] - q[k]);
            let cot = e1.dot(e2) / e1.cross(e2).length();
            let (i, j) = (t[(k + 1) % 3] as usize, t[(k + 2) % 3] as usize);
            a[i][j] -= 0.5 * cot;
            a[j][i] -= 0.5 * cot;
            a[i][i] += 0.5 * cot;
            a[j][j] += 0.5 * cot;
        }
    }
    let mut rhs = vec![vec![0.0; n]; 2];
    for i in 0..n {
        let p = p64(&mesh, i);
        let d: Vec<f64> = bones.iter().map(|b| seg_distance(p, b.a, b.b)).collect();
        let dmin = d[0].min(d[1]);
        let tie = 1.0 + BoneHeatOptions::default().tie_tolerance;
        let tied: Vec<usize> = (0..2).filter(|&k| d[k] <= dmin * tie).collect();
        let h = tied.len() as f64 / (dmin * dmin);
        a[i][i] += area[i] * h;
        for &k in &tied {
            rhs[k][i] += area[i] * h / tied.len() as f64;
        }
    }
    let expected: Vec<Vec<f64>> = rhs
        .iter()
        .map(|r| dense_solve(a.clone(), r.clone()))
        .collect();

    let options = BoneHeatOptions::default();
    let system = heat_system(&mesh, &bones, 3, &options).unwrap();
    assert_eq!(system.columns, vec![0, 2]);
    let x = system.solve().unwrap();
    for c in 0..2 {
        for i in 0..n {
            let (got, want) = (x[c * n + i], expected[c][i]);
            assert!(
                (got - want).abs() < 1e-9,
                "column {c} vertex {i}: {got} vs {want}"
            );
        }
    }
    // Partition of unity before any clipping: every vertex is heated, p sums to 1.
    for i in 0..n {
        assert!((x[i] + x[n + i] - 1.0).abs() < 1e-9);
    }
    // The final weights are the clipped, thresholded, renormalized solution.
    let w = bone_heat(&mesh, &bones, 3, &options).unwrap();
    for i in 0..n {
        let clip = |v: f64| {
            let v = v.clamp(0.0, 1.0);
            if v < 1e-3 { 0.0 } else { v }
        };
        let (w0, w2) = (clip(expected[0][i]), clip(expected[1][i]));
        let (js, ws) = w.influences(i);
        let get = |j: u32| {
            js.iter()
                .zip(ws)
                .find(|e| *e.0 == j)
                .map_or(0.0, |e| *e.1 as f64)
        };
        assert!((get(0) - w0 / (w0 + w2)).abs() < 1e-5);
        assert!((get(2) - w2 / (w0 + w2)).abs() < 1e-5);
        assert_eq!(get(1), 0.0);
    }
    // A vertex at the bottom is mostly joint 0, one at the top mostly joint 2.
    let bottom = (0..n)
        .min_by(|&i, &j| mesh.positions[i][1].total_cmp(&mesh.positions[j][1]))
        .unwrap();
    let top = (0..n)
        .max_by(|&i, &j| mesh.positions[i][1].total_cmp(&mesh.positions[j][1]))
        .unwrap();
    assert!(x[bottom] > 0.9 && x[n + top] > 0.9);
}

/// A U of voxels (5 cm): two arms joined at the bottom, a 10 cm gap between them.
/// Bone A runs near the outer side of the left arm, bone B just inside the right
/// arm's inner face, so the left arm's inner face is nearer to B, through the gap.
fn u_shape() -> (Mesh, [BoneSegment; 2]) {
    let mut cells = Vec::new();
    for x in 0..18 {
        for y in 0..30 {
            for z in 0..4 {
                let arm = x < 8 || x >= 10;
                if arm || y < 6 {
                    cells.push([x, y, z]);
                }
            }
        }
    }
    let mesh = common::voxel_surface(&cells, 0.05);
    let s = 0.05f64;
    let bones = [
        BoneSegment {
            joint: 0,
            a: DVec3::new(2.0 * s, 8.0 * s, 2.0 * s),
            b: DVec3::new(2.0 * s, 28.0 * s, 2.0 * s),
        },
        BoneSegment {
            joint: 1,
            a: DVec3::new(10.8 * s, 8.0 * s, 2.0 * s),
            b: DVec3::new(10.8 * s, 28.0 * s, 2.0 * s),
        },
    ];
    (mesh, bones)
}

/// The vertex in the middle of the U's left arm's inner face (x = 8 voxels).
fn inner_face_vertex(mesh: &Mesh) -> usize {
    let target = [0.4f32, 0.9, 0.1];
    (0..mesh.vertex_count())
        .find(|&i| {
            mesh.positions[i]
                .iter()
                .zip(&target)
                .all(|(a, b)| (a - b).abs() < 1e-5)
        })
        .unwrap()
}

fn weight(w: &vinecs_skeleton::SkinWeights, v: usize, j: u32) -> f32 {
    let (js, ws) = w.influences(v);
    js.iter().zip(ws).find(|e| *e.0 == j).map_or(0.0, |e| *e.1)
}

#[test]
fn a_bone_hidden_behind_the_mesh_gives_no_heat() {
    let (mesh, bones) = u_shape();
    let topo = vinecs_geometry::MeshTopology::of(&mesh);
    assert!(
        topo.is_closed_manifold() && topo.components == 1,
        "{}",
        topo.describe_problems()
    );
    let n = mesh.vertex_count();
    let v = inner_face_vertex(&mesh);
    let p = p64(&mesh, v);
    assert!(
        bones[1].distance(p) < bones[0].distance(p),
        "B must be the nearer bone"
    );

    // Default: the hidden nearest bone B gives no heat; the vertex is heated by
    // the nearest bone it sees, A, at A's distance.
    let options = BoneHeatOptions::default();
    assert!(options.nearest_visible && options.outside_tolerance > 0.0);
    let system = heat_system(&mesh, &bones, 2, &options).unwrap();
    assert_eq!(
        system.sources[v],
        vec![0],
        "heated by the visible bone only"
    );
    let d_a = bones[0].distance(p);
    assert!((system.heat[v] - 1.0 / (d_a * d_a)).abs() < 1e-9 * system.heat[v]);
    assert_eq!(system.rhs[n + v], 0.0);
    let w = bone_heat(&mesh, &bones, 2, &options).unwrap();
    assert!(weight(&w, v, 0) > 0.9, "weight of the visible bone");
    // Every vertex of the U sees one of the two bones, but for the middle row of
    // the gap's floor (x = 9 voxels, y = 6): both bones end above the floor, and
    // the paths to them cross the gap.
    let system = heat_system(&mesh, &bones, 2, &options).unwrap();
    for (i, s) in system.sources.iter().enumerate() {
        let q = mesh.positions[i];
        let floor_middle = (q[0] - 0.45).abs() < 1e-5 && (q[1] - 0.3).abs() < 1e-5;
        assert_eq!(s.is_empty(), floor_middle, "vertex {i} at {q:?}");
    }
    let h = vinecs_rig::bone_heat_detailed(&mesh, &bones, 2, &options).unwrap();
    assert_eq!(h.stats.unheated_vertices, 5);
    assert!(h.stats.hidden_nearest_vertices > h.stats.unheated_vertices);

    // Strict (Pinocchio's paper, Blender's code): a hidden nearest bone leaves the
    // vertex without heat; it takes its weights from diffusion, still from A.
    let strict = BoneHeatOptions::default().strict_visibility();
    let system = heat_system(&mesh, &bones, 2, &strict).unwrap();
    assert!(
        system.sources[v].is_empty(),
        "the hidden bone must not be a heat source"
    );
    assert_eq!(system.heat[v], 0.0);
    assert_eq!(system.rhs[n + v], 0.0);
    let w = bone_heat(&mesh, &bones, 2, &strict).unwrap();
    assert!(weight(&w, v, 0) > 0.9, "weight of the visible bone");

    // Control: without the visibility test the hidden bone takes the vertex.
    let blind = BoneHeatOptions {
        visibility: false,
        ..BoneHeatOptions::default()
    };
    let system = heat_system(&mesh, &bones, 2, &blind).unwrap();
    assert_eq!(system.sources[v], vec![1]);
    let w = bone_heat(&mesh, &bones, 2, &blind).unwrap();
    assert!(weight(&w, v, 1) > 0.5, "without visibility B gets it");

    // The Blender variant sees the same occlusion (front-facing hits only), with
    // either rule.
    for options in [
        BoneHeatOptions::blender(),
        BoneHeatOptions::blender().strict_visibility(),
    ] {
        let system = heat_system(&mesh, &bones, 2, &options).unwrap();
        assert!(!system.sources[v].contains(&1));
    }
}

#[test]
fn a_path_leaving_the_volume_by_less_than_the_tolerance_still_sees_the_bone() {
    // The path from the inner-face vertex to B crosses the 10 cm gap, so it gets
    // 5 cm outside the surface at most (mid-gap). The U is 1.5 m tall, so a
    // tolerance of 4 % (6 cm) bridges the gap and 2 % (3 cm) does not.
    let (mesh, bones) = u_shape();
    let v = inner_face_vertex(&mesh);
    for (tolerance, sees_b) in [(0.04, true), (0.02, false), (0.0, false)] {
        let options = BoneHeatOptions {
            outside_tolerance: tolerance,
            ..BoneHeatOptions::default()
        };
        let system = heat_system(&mesh, &bones, 2, &options).unwrap();
        let expected = if sees_b { vec![1] } else { vec![0] };
        assert_eq!(system.sources[v], expected, "tolerance {tolerance}");
    }
    // A negative or non-finite tolerance is an input error.
    for bad in [-0.01, f64::NAN, f64::INFINITY] {
        let options = BoneHeatOptions {
            outside_tolerance: bad,
            ..BoneHeatOptions::default()
        };
        assert!(matches!(
            heat_system(&mesh, &bones, 2, &options),
            Err(RigError::Input(_))
        ));
    }
}

#[test]
fn a_bone_outside_the_mesh_is_not_seen_through_the_air() {
    // A sphere of radius 0.3 m with a bone inside it and a second bone floating
    // 10 cm outside it, above the top. The top vertices are nearer to the
    // outside bone and have a clear line of sight to it (the path never crosses
    // the surface), so the strict ray test calls it visible; the volumetric test
    // does not, because the bone is far outside the volume.
    let mut mesh = common::sphere(3);
    for p in &mut mesh.positions {
        *p = p.map(|c| 0.3 * c);
    }
    let bones = [
        BoneSegment {
            joint: 0,
            a: DVec3::new(0.0, -0.1, 0.0),
            b: DVec3::new(0.0, 0.1, 0.0),
        },
        BoneSegment {
            joint: 1,
            a: DVec3::new(-0.05, 0.4, 0.0),
            b: DVec3::new(0.05, 0.4, 0.0),
        },
    ];
    let top = (0..mesh.vertex_count())
        .max_by(|&i, &j| mesh.positions[i][1].total_cmp(&mesh.positions[j][1]))
        .unwrap();
    let strict = heat_system(
        &mesh,
        &bones,
        2,
        &BoneHeatOptions::default().strict_visibility(),
    )
    .unwrap();
    assert_eq!(strict.sources[top], vec![1], "the strict ray test sees it");
    let system = heat_system(&mesh, &bones, 2, &BoneHeatOptions::default()).unwrap();
    assert_eq!(system.sources[top], vec![0]);
    assert!(system.sources.iter().all(|s| s == &vec![0]));
}

#[test]
fn an_inside_out_mesh_gives_the_same_pinocchio_weights() {
    // Visibility uses signed distances; a mesh wound inside-out (all triangles
    // flipped) must not turn inside into outside.
    let (mesh, bones) = u_shape();
    let mut flipped = mesh.clone();
    for t in &mut flipped.triangles {
        t.swap(1, 2);
    }
    let options = BoneHeatOptions::default();
    let a = heat_system(&mesh, &bones, 2, &options).unwrap();
    let b = heat_system(&flipped, &bones, 2, &options).unwrap();
    assert_eq!(a.sources, b.sources);
    assert_eq!(a.heat, b.heat);
}

fn two_bones() -> [BoneSegment; 2] {
    [
        BoneSegment {
            joint: 0,
            a: DVec3::new(0.0, -0.5, 0.0),
            b: DVec3::ZERO,
        },
        BoneSegment {
            joint: 1,
            a: DVec3::ZERO,
            b: DVec3::new(0.0, 0.5, 0.0),
        },
    ]
}

fn expect_topology_error(mesh: &Mesh, needle: &str) {
    match bone_heat(mesh, &two_bones(), 2, &BoneHeatOptions::default()) {
        Err(e @ RigError::NotClosedManifold { .. }) => {
            let msg = e.to_string();
            assert!(msg.contains(needle), "{msg}");
        }
        other => panic!("expected a topology error, got {other:?}"),
    }
}

#[test]
fn open_non_manifold_and_split_meshes_are_refused_with_the_reason() {
    let sphere = common::sphere(2);
    let mut open = sphere.clone();
    open.triangles.pop();
    expect_topology_error(&open, "hole");

    let mut fin = sphere.clone();
    let [a, b, _] = fin.triangles[0];
    fin.positions.push([2.0, 2.0, 2.0]);
    fin.triangles.push([a, b, (fin.positions.len() - 1) as u32]);
    expect_topology_error(&fin, "non-manifold edge");

    let mut two = sphere.clone();
    let off = two.positions.len() as u32;
    two.positions
        .extend(sphere.positions.iter().map(|p| [p[0] + 3.0, p[1], p[2]]));
    two.triangles
        .extend(sphere.triangles.iter().map(|t| t.map(|i| i + off)));
    expect_topology_error(&two, "2 components");
}

#[test]
fn nan_positions_and_bad_bones_are_errors() {
    let mut m = common::sphere(2);
    m.positions[5][1] = f32::NAN;
    assert!(matches!(
        bone_heat(&m, &two_bones(), 2, &BoneHeatOptions::default()),
        Err(RigError::NonFinitePosition { vertex: 5, .. })
    ));
    let m = common::sphere(2);
    assert!(matches!(
        bone_heat(&m, &two_bones(), 1, &BoneHeatOptions::default()),
        Err(RigError::InvalidBones(_))
    ));
    assert!(matches!(
        bone_heat(&m, &[], 2, &BoneHeatOptions::default()),
        Err(RigError::InvalidBones(_))
    ));
    let mut nan_bone = two_bones();
    nan_bone[0].a.x = f64::NAN;
    assert!(matches!(
        bone_heat(&m, &nan_bone, 2, &BoneHeatOptions::default()),
        Err(RigError::InvalidBones(_))
    ));
    let mut bad = m.clone();
    bad.triangles[0][0] = 10_000;
    assert!(bone_heat(&bad, &two_bones(), 2, &BoneHeatOptions::default()).is_err());
}

proptest::proptest! {
    #![proptest_config(proptest::prelude::ProptestConfig::with_cases(16))]
    /// Any two bones inside a sphere give normalized, non-negative weights.
    #[test]
    fn weights_are_a_partition_of_unity(
        ax in -0.5f64..0.5, ay in -0.5f64..0.5, bx in -0.5f64..0.5, by in -0.5f64..0.5, cz in -0.5f64..0.5,
    ) {
        let m = common::sphere(2);
        let bones = [
            BoneSegment { joint: 0, a: DVec3::new(ax, ay, 0.0), b: DVec3::new(0.0, 0.0, cz) },
            BoneSegment { joint: 1, a: DVec3::new(0.0, 0.0, cz), b: DVec3::new(bx, by, 0.1) },
        ];
        for options in [BoneHeatOptions::pinocchio(), BoneHeatOptions::blender()] {
            let w = bone_heat(&m, &bones, 2, &options).unwrap();
            proptest::prop_assert!(w.max_sum_error() < 1e-5);
            proptest::prop_assert!(w.weights().iter().all(|&x| x > 0.0 && x <= 1.0 + 1e-6));
        }
    }
}

#[test]
fn options_from_older_rig_json_follow_their_variant_term_by_term() {
    // rig.json written before the per-term fields existed: the terms are the
    // variant's own, which is how those weights were made.
    for (variant, preset) in [
        ("pinocchio", BoneHeatOptions::pinocchio()),
        ("blender", BoneHeatOptions::blender()),
    ] {
        let old = format!(
            r#"{{"variant":"{variant}","heat_weight":1.0,"tie_tolerance":{},"min_distance":0.0001,"min_weight":0.001,"visibility":true,"end_tolerance":0.001}}"#,
            preset.tie_tolerance
        );
        let read: BoneHeatOptions = serde_json::from_str(&old).unwrap();
        assert_eq!(read, preset.clone().strict_visibility(), "{variant}");
        // Round trip of the current form, every field written.
        let json = serde_json::to_string(&preset).unwrap();
        // The per-term fields are written with their values (a file missing them would
        // read back as the variant's terms, which these presets also are).
        let v: serde_json::Value = serde_json::from_str(&json).unwrap();
        for (key, value) in [
            ("voronoi_area", preset.voronoi_area),
            ("facing_distance", preset.facing_distance),
            ("front_facing_occluders", preset.front_facing_occluders),
            ("weight_ramp", preset.weight_ramp),
            ("nearest_visible", preset.nearest_visible),
        ] {
            assert_eq!(v[key].as_bool(), Some(value), "{variant} {key}: {json}");
        }
        assert_eq!(
            serde_json::from_str::<BoneHeatOptions>(&json).unwrap(),
            preset
        );
    }
    // A term set against its variant is kept.
    let mixed = BoneHeatOptions {
        weight_ramp: true,
        ..BoneHeatOptions::pinocchio()
    };
    let json = serde_json::to_string(&mixed).unwrap();
    assert_eq!(
        serde_json::from_str::<BoneHeatOptions>(&json).unwrap(),
        mixed
    );
}

#[test]
fn the_variant_is_a_label_and_the_terms_decide() {
    // The Pinocchio preset with every Blender term and Blender's tie tolerance set
    // gives exactly the Blender preset's weights; each term alone changes them.
    let (mesh, bones) = u_shape();
    let blender = bone_heat(&mesh, &bones, 2, &BoneHeatOptions::blender()).unwrap();
    let all_terms = BoneHeatOptions {
        tie_tolerance: BoneHeatOptions::blender().tie_tolerance,
        voronoi_area: true,
        facing_distance: true,
        front_facing_occluders: true,
        weight_ramp: true,
        ..BoneHeatOptions::pinocchio()
    };
    assert_eq!(bone_heat(&mesh, &bones, 2, &all_terms).unwrap(), blender);
    let pinocchio = bone_heat(&mesh, &bones, 2, &BoneHeatOptions::pinocchio()).unwrap();
    assert_ne!(pinocchio, blender);
    for term in [
        BoneHeatOptions {
            voronoi_area: true,
            ..BoneHeatOptions::pinocchio()
        },
        BoneHeatOptions {
            facing_distance: true,
            ..BoneHeatOptions::pinocchio()
        },
        BoneHeatOptions {
            weight_ramp: true,
            ..BoneHeatOptions::pinocchio()
        },
    ] {
        assert_ne!(
            bone_heat(&mesh, &bones, 2, &term).unwrap(),
            pinocchio,
            "{term:?}"
        );
    }
}
