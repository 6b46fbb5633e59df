//! The procedural character and the file character.

use std::path::PathBuf;
use std::sync::OnceLock;
use vinecs_geometry::{MeshTopology, TriangleBvh};
use vinecs_skeleton::skeletool::bone_joint;
use vinecs_synth::SynthCharacter;
use vinecs_synth::character::{
    CharacterOptions, Variant, character_from_files, joint_positions, procedural_character,
};

fn default_character() -> &'static SynthCharacter {
    static C: OnceLock<SynthCharacter> = OnceLock::new();
    C.get_or_init(|| timed(Variant::Default))
}

fn skirt_character() -> &'static SynthCharacter {
    static C: OnceLock<SynthCharacter> = OnceLock::new();
    C.get_or_init(|| timed(Variant::Skirt))
}

fn timed(variant: Variant) -> SynthCharacter {
    let t = std::time::Instant::now();
    let c = procedural_character(&CharacterOptions {
        variant,
        ..Default::default()
    });
    eprintln!(
        "{variant:?} character: {} vertices in {:.2} s",
        c.mesh.vertex_count(),
        t.elapsed().as_secs_f64()
    );
    c
}

fn check_mesh(c: &SynthCharacter, target: usize) {
    let topo = MeshTopology::of(&c.mesh);
    assert!(topo.is_closed_manifold(), "{}", topo.describe_problems());
    assert_eq!(topo.components, 1);
    let n = c.mesh.vertex_count();
    assert!(
        (n as f64 - target as f64).abs() <= 0.02 * target as f64,
        "{n} vertices for a target of {target}"
    );
    let (lo, hi) = c.mesh.bounds().unwrap();
    let height = hi[1] - lo[1];
    assert!((1.6..=1.85).contains(&height), "height {height}");
    assert!(lo[1].abs() < 0.005, "feet at y = {}", lo[1]);
    assert_eq!(c.mesh.colors.as_ref().map(|x| x.len()), Some(n));
    assert_eq!(c.mesh.normals.as_ref().map(|x| x.len()), Some(n));
    assert!(
        c.mesh
            .colors
            .as_ref()
            .unwrap()
            .iter()
            .all(|c| c.iter().all(|v| (0.0..=1.0).contains(v)))
    );
    assert_eq!(c.labels.len(), n);
    assert_eq!(c.canonical_pose, c.skeleton.zero_pose());
    // Outward orientation: positive signed volume.
    assert!(vinecs_geometry::isosurface::signed_volume(&c.mesh) > 0.03);
}

fn check_weights(c: &SynthCharacter) {
    let w = &c.weights;
    assert_eq!(w.vertex_count(), c.mesh.vertex_count());
    let n_joints = c.skeleton.joints.len() as u32;
    for v in 0..w.vertex_count() {
        let (joints, weights) = w.influences(v);
        assert!(!joints.is_empty() && joints.len() <= 8, "vertex {v}");
        assert!(joints.iter().all(|&j| j < n_joints));
        assert!(weights.iter().all(|&x| x >= 0.0));
        let sum: f32 = weights.iter().sum();
        assert!((sum - 1.0).abs() <= 1e-5, "vertex {v} sums to {sum}");
    }
}

fn joint(c: &SynthCharacter, bone: &str) -> usize {
    bone_joint(&c.skeleton, bone).unwrap_or_else(|| panic!("no bone {bone}"))
}

fn weight_of(c: &SynthCharacter, v: usize, j: usize) -> f32 {
    let (joints, weights) = c.weights.influences(v);
    joints
        .iter()
        .zip(weights)
        .find(|(x, _)| **x as usize == j)
        .map_or(0.0, |(_, w)| *w)
}

/// Vertices within `radius` of the segment between two joints, in the middle
/// third of it.
fn mid_segment_vertices(c: &SynthCharacter, from: &str, to: &str, radius: f32) -> Vec<usize> {
    let p = joint_positions(c);
    let a = p[joint(c, from)].as_vec3();
    let b = p[joint(c, to)].as_vec3();
    let ab = b - a;
    (0..c.mesh.vertex_count())
        .filter(|&v| {
            let q = glam::Vec3::from_array(c.mesh.positions[v]);
            let t = (q - a).dot(ab) / ab.length_squared();
            let r = (q - (a + t * ab)).length();
            (1.0 / 3.0..=2.0 / 3.0).contains(&t) && r < radius
        })
        .collect()
}

#[test]
fn default_character_is_a_closed_rigged_person() {
    let c = default_character();
    check_mesh(c, 2500);
    check_weights(c);
    assert!(c.skirt.is_none());
    assert!(c.texture.is_none());
    // About 20 skinning bones, each a chain's last joint.
    for bone in vinecs_synth::character::SKINNING_BONES {
        joint(c, bone);
    }
    assert_eq!(c.skeleton.dofs.len(), 6 + 42);
    for d in &c.skeleton.dofs[6..] {
        let (lo, hi) = d.limits.expect("limits");
        assert!(lo < hi && lo >= -2.5 && hi <= 2.6, "{}", d.name);
    }
    let knee = c.skeleton.dof_index("left_knee_flex").unwrap();
    assert_eq!(c.skeleton.dofs[knee].limits, Some((0.0, 2.4)));
}

#[test]
fn mid_limb_vertices_follow_their_limb() {
    let c = default_character();
    for (from, to, radius) in [
        ("LeftForeArm", "LeftHand", 0.06),
        ("RightForeArm", "RightHand", 0.06),
        ("LeftArm", "LeftForeArm", 0.08),
        ("LeftLeg", "LeftFoot", 0.09),
        ("RightUpLeg", "RightLeg", 0.09),
    ] {
        let verts = mid_segment_vertices(c, from, to, radius);
        assert!(verts.len() >= 4, "{from}: {} vertices", verts.len());
        eprintln!("{from}: {} mid-segment vertices", verts.len());
        let j = joint(c, from);
        for v in verts {
            let w = weight_of(c, v, j);
            assert!(w > 0.9, "{from} vertex {v} has weight {w}");
        }
    }
    // Blends near the elbow: some vertex there is shared between upper and lower arm.
    let p = joint_positions(c);
    let elbow = p[joint(c, "LeftForeArm")].as_vec3();
    let (ua, fa) = (joint(c, "LeftArm"), joint(c, "LeftForeArm"));
    let shared = (0..c.mesh.vertex_count()).any(|v| {
        let q = glam::Vec3::from_array(c.mesh.positions[v]);
        let (a, b) = (weight_of(c, v, ua), weight_of(c, v, fa));
        (q - elbow).length() < 0.06 && a > 0.2 && b > 0.2
    });
    assert!(shared, "no blended vertex at the elbow");
}

#[test]
fn joints_lie_inside_the_body_and_end_effectors_near_its_surface() {
    for c in [default_character(), skirt_character()] {
        let bvh = TriangleBvh::new(&c.mesh.positions, &c.mesh.triangles);
        let p = joint_positions(c);
        // End effectors mark the head top, fingertips and toe tips: on the surface.
        for (j, joint) in c
            .skeleton
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| !j.name.ends_with("EE"))
        {
            let q = p[j].as_vec3().to_array();
            assert!(
                bvh.signed_distance(q) < -0.003,
                "{} at {q:?} is outside the body ({})",
                joint.name,
                bvh.signed_distance(q)
            );
        }
        for (j, joint) in c
            .skeleton
            .joints
            .iter()
            .enumerate()
            .filter(|(_, j)| j.name.ends_with("EE"))
        {
            let d = bvh.signed_distance(p[j].as_vec3().to_array());
            assert!(d.abs() < 0.04, "{} is {d} m from the surface", joint.name);
        }
    }
}

#[test]
fn labels_split_skin_and_clothes() {
    let c = default_character();
    let p = joint_positions(c);
    let head = p[joint(c, "Head")].as_vec3();
    let count = |l: u8| c.labels.iter().filter(|&&x| x == l).count();
    for l in [13, 2, 14, 15, 5, 9, 18, 19] {
        assert!(count(l) >= 10, "label {l}: {} vertices", count(l));
    }
    assert_eq!(count(12), 0);
    let mut face = 0;
    let mut torso = 0;
    for (v, q) in c.mesh.positions.iter().enumerate() {
        let q = glam::Vec3::from_array(*q);
        // The face: front of the head.
        if (q - (head + glam::Vec3::new(0.0, 0.06, 0.0))).length() < 0.13
            && q.z > 0.07
            && q.y < head.y + 0.09
            && q.y > head.y - 0.01
        {
            assert_eq!(c.labels[v], 13, "face vertex {v} at {q:?}");
            face += 1;
        }
        // The front of the chest.
        if q.x.abs() < 0.1 && (1.1..1.3).contains(&q.y) && q.z > 0.0 {
            assert_eq!(c.labels[v], 5, "torso vertex {v} at {q:?}");
            torso += 1;
        }
    }
    assert!(face >= 5 && torso >= 20, "face {face}, torso {torso}");
    // Left forearm vertices carry the left-arm class, the thighs pants.
    for v in mid_segment_vertices(c, "LeftForeArm", "LeftHand", 0.06) {
        assert_eq!(c.labels[v], 14);
    }
    for v in mid_segment_vertices(c, "LeftUpLeg", "LeftLeg", 0.12) {
        assert_eq!(c.labels[v], 9);
    }
    // Colours differ between regions and vary inside them.
    let colors = c.mesh.colors.as_ref().unwrap();
    let spread = |l: u8| {
        let vals: Vec<f32> = (0..colors.len())
            .filter(|&v| c.labels[v] == l)
            .map(|v| colors[v].iter().sum::<f32>())
            .collect();
        let mean = vals.iter().sum::<f32>() / vals.len() as f32;
        (vals.iter().map(|x| (x - mean).powi(2)).sum::<f32>() / vals.len() as f32).sqrt()
    };
    for l in [13, 5, 9, 14] {
        assert!(spread(l) > 0.01, "label {l} has flat colour");
    }
}

#[test]
fn skirt_character_has_a_skirt() {
    let c = skirt_character();
    check_mesh(c, 2500);
    check_weights(c);
    let skirt = c.skirt.as_ref().expect("skirt");
    assert_eq!(skirt.membership.len(), c.mesh.vertex_count());
    assert!(skirt.membership.iter().all(|m| (0.0..=1.0).contains(m)));
    assert_eq!(skirt.hip_joint, joint(c, "Hips"));
    assert_eq!(
        skirt.leg_joints,
        [joint(c, "LeftUpLeg"), joint(c, "RightUpLeg")]
    );
    let p = joint_positions(c);
    let (hip, knee) = (
        p[joint(c, "LeftUpLeg")].as_vec3(),
        p[joint(c, "LeftLeg")].as_vec3(),
    );
    let mid_thigh = 0.5 * (hip.y + knee.y);
    // The ring around the thighs at mid-thigh height (±12 cm: the decimated
    // cone has long triangles) is skirt, all the way round.
    let ring: Vec<usize> = (0..c.mesh.vertex_count())
        .filter(|&v| (c.mesh.positions[v][1] - mid_thigh).abs() < 0.12)
        .collect();
    assert!(ring.len() >= 12, "{} ring vertices", ring.len());
    let mut angles = Vec::new();
    for &v in &ring {
        assert!(
            skirt.membership[v] > 0.5,
            "vertex {v}: membership {}",
            skirt.membership[v]
        );
        assert_eq!(c.labels[v], 12);
        let q = c.mesh.positions[v];
        angles.push(q[0].atan2(q[2]));
    }
    angles.sort_by(f32::total_cmp);
    let mut gap = angles[0] + std::f32::consts::TAU - angles[angles.len() - 1];
    for w in angles.windows(2) {
        gap = gap.max(w[1] - w[0]);
    }
    assert!(gap < 1.2, "ring gap {gap}");
    // Skirt weights follow hips and both thighs; body vertices have no membership.
    let (h, l, r) = (skirt.hip_joint, skirt.leg_joints[0], skirt.leg_joints[1]);
    for &v in &ring {
        let s = weight_of(c, v, h) + weight_of(c, v, l) + weight_of(c, v, r);
        assert!(s > 0.9, "skirt vertex {v} follows hips and thighs with {s}");
    }
    let head = p[joint(c, "Head")].as_vec3();
    for v in 0..c.mesh.vertex_count() {
        let y = c.mesh.positions[v][1];
        if !(0.4..=1.2).contains(&y) {
            assert!(skirt.membership[v] < 1e-3, "vertex {v} at y {y}");
        }
    }
    assert!(head.y > 1.4);
    // Bare legs below the skirt.
    assert!(c.labels.contains(&16) && c.labels.contains(&17));
}

#[test]
fn the_seed_decides_and_repeats() {
    let small = |seed| {
        procedural_character(&CharacterOptions {
            target_vertices: 800,
            voxel_size: 0.01,
            seed,
            ..Default::default()
        })
    };
    let a = small(3);
    let b = small(3);
    let c = small(4);
    assert_eq!(a.mesh, b.mesh);
    assert_eq!(a.weights, b.weights);
    assert_eq!(a.labels, b.labels);
    assert_eq!(a.mesh.positions, c.mesh.positions);
    assert_ne!(a.mesh.colors, c.mesh.colors);
    let topo = MeshTopology::of(&a.mesh);
    assert!(topo.is_closed_manifold() && topo.components == 1);
    assert!((a.mesh.vertex_count() as f64 - 800.0).abs() <= 16.0);
}

fn data_dir() -> Option<PathBuf> {
    vinecs_testkit::shared_data("ddc/ddc.character")
}

#[test]
fn ddc_character_loads_from_files() {
    let Some(path) = data_dir() else { return };
    let c = character_from_files(&path).unwrap();
    assert_eq!(c.mesh.vertex_count(), 5514);
    assert_eq!(c.labels.len(), 5514);
    assert_eq!(c.weights.vertex_count(), 5514);
    for v in 0..5514 {
        let s: f32 = c.weights.influences(v).1.iter().sum();
        assert!((s - 1.0).abs() < 1e-3, "vertex {v}: {s}");
    }
    let mut classes: Vec<u8> = c.labels.clone();
    classes.sort_unstable();
    classes.dedup();
    assert_eq!(classes, vec![5, 13]);
    assert_eq!(c.labels.iter().filter(|&&l| l == 5).count(), 4186);
    let (lo, hi) = c.mesh.bounds().unwrap();
    let height = hi[1] - lo[1];
    assert!((1.4..2.1).contains(&height), "metres: height {height}");
    assert!(c.texture.is_some());
    assert_eq!(c.canonical_pose.len(), c.skeleton.dofs.len());
    assert!(c.skirt.is_none());
}

/// Writes both characters as coloured PLY files and front/side renders to /tmp.
#[test]
#[ignore]
fn write_character_previews() {
    use vinecs_capture::image::{RgbImage, write_rgb};
    for (name, c) in [
        ("default", default_character()),
        ("skirt", skirt_character()),
    ] {
        vinecs_geometry::write_ply(
            &PathBuf::from(format!("/tmp/vinecs_character_{name}.ply")),
            &c.mesh,
            vinecs_geometry::PlyFormat::BinaryLittleEndian,
        )
        .unwrap();
        let (w, h) = (1500u32, 640u32);
        let mut img = RgbImage::new(w, h, [1.0, 1.0, 1.0]);
        let mut depth = vec![f32::INFINITY; (w * h) as usize];
        let colors = c.mesh.colors.as_ref().unwrap();
        let views: [(f32, f32, bool); 3] =
            [(0.0, 0.0, false), (500.0, 0.0, false), (1000.0, 0.0, true)];
        let px_per_m = 340.0;
        for (view, (x0, _, labels)) in views.iter().enumerate() {
            // View 0 and 2 from the front (+z), view 1 from the left side (+x).
            let project = |p: [f32; 3]| -> [f32; 3] {
                let (u, d) = if view == 1 {
                    (-p[2], -p[0])
                } else {
                    (p[0], -p[2])
                };
                [x0 + 250.0 + u * px_per_m, 620.0 - p[1] * px_per_m, d]
            };
            let light = glam::Vec3::new(0.4, 0.6, 0.7).normalize();
            for t in &c.mesh.triangles {
                let q = t.map(|v| project(c.mesh.positions[v as usize]));
                let (a, b, cc) = (q[0], q[1], q[2]);
                let area = (b[0] - a[0]) * (cc[1] - a[1]) - (cc[0] - a[0]) * (b[1] - a[1]);
                if area.abs() < 1e-9 {
                    continue;
                }
                let pa = glam::Vec3::from_array(c.mesh.positions[t[0] as usize]);
                let pb = glam::Vec3::from_array(c.mesh.positions[t[1] as usize]);
                let pc = glam::Vec3::from_array(c.mesh.positions[t[2] as usize]);
                let n = (pb - pa).cross(pc - pa).normalize_or_zero();
                let shade = 0.35 + 0.65 * n.dot(light).abs();
                let minx = a[0].min(b[0]).min(cc[0]).floor().max(0.0) as u32;
                let maxx = a[0].max(b[0]).max(cc[0]).ceil().min(w as f32 - 1.0) as u32;
                let miny = a[1].min(b[1]).min(cc[1]).floor().max(0.0) as u32;
                let maxy = a[1].max(b[1]).max(cc[1]).ceil().min(h as f32 - 1.0) as u32;
                for y in miny..=maxy {
                    for x in minx..=maxx {
                        let (px, py) = (x as f32 + 0.5, y as f32 + 0.5);
                        let w0 = ((b[0] - px) * (cc[1] - py) - (cc[0] - px) * (b[1] - py)) / area;
                        let w1 = ((cc[0] - px) * (a[1] - py) - (a[0] - px) * (cc[1] - py)) / area;
                        let w2 = 1.0 - w0 - w1;
                        if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                            continue;
                        }
                        let z = w0 * a[2] + w1 * b[2] + w2 * cc[2];
                        let i = (y * w + x) as usize;
                        if z < depth[i] {
                            depth[i] = z;
                            let col = if *labels {
                                let l = c.labels[t[0] as usize];
                                let hsh = (l as u32).wrapping_mul(2654435761);
                                [
                                    (hsh & 255) as f32 / 255.0,
                                    ((hsh >> 8) & 255) as f32 / 255.0,
                                    ((hsh >> 16) & 255) as f32 / 255.0,
                                ]
                            } else {
                                let cs = t.map(|v| colors[v as usize]);
                                [0, 1, 2].map(|k| w0 * cs[0][k] + w1 * cs[1][k] + w2 * cs[2][k])
                            };
                            img.pixels[i] = col.map(|v| v * shade);
                        }
                    }
                }
            }
        }
        write_rgb(
            &PathBuf::from(format!("/tmp/vinecs_character_{name}.png")),
            &img,
        )
        .unwrap();
    }
}

#[test]
fn skeletool_files_round_trip_onto_the_same_joints() {
    use vinecs_skeleton::skeletool::{read_skeleton, read_skin, write_skeleton, write_skin};
    let c = default_character();
    let dir = vinecs_testkit::scratch("synth-character-skin");
    let skin = vinecs_synth::character::skeletool_skin(c);
    assert!(skin.bone_names.len() >= 15, "{:?}", skin.bone_names);
    write_skeleton(&dir.join("c.skeleton"), &c.skeleton).unwrap();
    write_skin(&dir.join("c.skin"), &skin).unwrap();
    let skeleton = read_skeleton(&dir.join("c.skeleton")).unwrap();
    let back = read_skin(&dir.join("c.skin"), &skeleton).unwrap();
    assert_eq!(back.bone_joints, skin.bone_joints);
    assert_eq!(back.weights.vertex_count(), c.mesh.vertex_count());
    for v in (0..c.mesh.vertex_count()).step_by(97) {
        let (ja, wa) = c.weights.influences(v);
        let (jb, wb) = back.weights.influences(v);
        assert_eq!(ja, jb, "vertex {v}");
        for (a, b) in wa.iter().zip(wb) {
            assert!((a - b).abs() < 1e-4);
        }
    }
}

#[test]
fn extreme_options_still_give_a_closed_character() {
    let c = procedural_character(&CharacterOptions {
        variant: Variant::Skirt,
        target_vertices: 10,
        voxel_size: 1.0,
        seed: 0,
    });
    let topo = MeshTopology::of(&c.mesh);
    assert!(topo.is_closed_manifold(), "{}", topo.describe_problems());
    assert_eq!(topo.components, 1);
    assert!(
        (196..=204).contains(&c.mesh.vertex_count()),
        "{}",
        c.mesh.vertex_count()
    );
    check_weights(&c);
}
