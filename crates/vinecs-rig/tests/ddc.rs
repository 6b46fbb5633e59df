//! Bone heat on the real ddc character against its artist weights.

mod common;

use common::ddc::{ArtistPoses, Ddc, load};
use std::time::Instant;
use vinecs_rig::BoneHeatVariant;
use vinecs_rig::{BoneHeatOptions, bone_heat_detailed};
use vinecs_skeleton::SkinWeights;

fn heat(d: &Ddc, variant: BoneHeatVariant) -> SkinWeights {
    bone_heat_detailed(
        &d.mesh,
        &d.bones,
        d.character.skeleton.joints.len(),
        &BoneHeatOptions::for_variant(variant),
    )
    .unwrap()
    .weights
}

fn name(d: &Ddc, j: usize) -> &str {
    &d.character.skeleton.joints[j].name
}

/// Body region of a joint name.
fn region(name: &str) -> &'static str {
    let base = name.split('_').next().unwrap_or(name);
    let base = base.trim_start_matches("Left").trim_start_matches("Right");
    if base.starts_with("Hand") {
        "hands"
    } else if base.starts_with("Neck") || base.starts_with("Head") {
        "head"
    } else if base.starts_with("Shoulder") || base.starts_with("Arm") || base.starts_with("ForeArm")
    {
        "arms"
    } else if base.starts_with("UpLeg") || base.starts_with("Leg") || base.starts_with("LowLeg") {
        "legs"
    } else if base.starts_with("Foot") || base.starts_with("Toe") {
        "feet"
    } else {
        "torso"
    }
}

fn weight_of(w: &SkinWeights, v: usize, j: usize) -> f32 {
    let (js, ws) = w.influences(v);
    js.iter()
        .zip(ws)
        .find(|(k, _)| **k as usize == j)
        .map_or(0.0, |(_, w)| *w)
}

const ARTIST_MIN: f32 = 0.9;
const MARGIN: f64 = 0.04;

#[test]
fn ddc_bone_heat_is_a_partition_of_unity_and_rigid_mid_limb() {
    let Some(dir) = common::data_dir("ddc") else {
        return;
    };
    let d = load(&dir);
    for variant in [BoneHeatVariant::Pinocchio, BoneHeatVariant::Blender] {
        let w = heat(&d, variant);
        assert_eq!(w.vertex_count(), d.mesh.vertex_count());
        assert!(
            w.max_sum_error() <= 1e-5,
            "{variant:?}: sum error {}",
            w.max_sum_error()
        );
        assert!(w.weights().iter().all(|&x| x > 0.0 && x <= 1.0 + 1e-6));
        assert!(
            w.joints()
                .iter()
                .all(|j| d.skinning.contains(&(*j as usize)))
        );
        // Mid-limb vertices: the artist gives more than ARTIST_MIN to an
        // upper-arm, forearm, thigh or shin joint (ddc's production weights are
        // smooth: no limb vertex reaches 0.99, the largest are about 0.98), and
        // every segment of any other joint is at least MARGIN further away than
        // the limb's own segment.
        let limbs: Vec<usize> = d
            .skinning
            .iter()
            .copied()
            .filter(|&j| {
                let n = name(&d, j);
                ["Arm_", "ForeArm_", "UpLeg_", "Leg_"].iter().any(|s| {
                    n.starts_with(&format!("Left{s}")) || n.starts_with(&format!("Right{s}"))
                })
            })
            .collect();
        assert_eq!(
            limbs.len(),
            8,
            "{:?}",
            limbs.iter().map(|&j| name(&d, j)).collect::<Vec<_>>()
        );
        let artist = &d.character.skin.weights;
        // (all, > 0.95, > 0.9) over the mid-limb vertices, and the same over
        // those whose closest bone point lies in the middle half of the segment.
        let (mut all, mut middle, mut deep) = ([0usize; 3], [0usize; 3], [0usize; 3]);
        for v in 0..d.mesh.vertex_count() {
            let p = glam::DVec3::from(d.mesh.positions[v].map(f64::from));
            for &j in &limbs {
                if weight_of(artist, v, j) <= ARTIST_MIN {
                    continue;
                }
                let own_bone = d
                    .bones
                    .iter()
                    .filter(|b| b.joint == j)
                    .min_by(|a, b| a.distance(p).total_cmp(&b.distance(p)))
                    .unwrap();
                let own = own_bone.distance(p);
                let other = d
                    .bones
                    .iter()
                    .filter(|b| b.joint != j)
                    .map(|b| b.distance(p))
                    .fold(f64::INFINITY, f64::min);
                if other - own < MARGIN {
                    continue;
                }
                let ab = own_bone.b - own_bone.a;
                let t = (p - own_bone.a).dot(ab) / ab.length_squared();
                let x = weight_of(&w, v, j);
                let counts = [1, (x > 0.95) as usize, (x > 0.9) as usize];
                // Deep inside the limb: along the middle of its bone and at most a
                // third as far from it as from any other bone.
                let is_deep = (0.2..=0.8).contains(&t) && own < other / 3.0;
                for k in 0..3 {
                    all[k] += counts[k];
                    if (0.25..=0.75).contains(&t) {
                        middle[k] += counts[k];
                    }
                    if is_deep {
                        deep[k] += counts[k];
                    }
                }
            }
        }
        eprintln!(
            "{variant:?}: mid-limb vertices {}: > 0.95 on {}, > 0.9 on {}; middle half of the bone {}: > 0.95 on {}, > 0.9 on {}; deep {}: > 0.95 on {}",
            all[0], all[1], all[2], middle[0], middle[1], middle[2], deep[0], deep[1]
        );
        assert!(
            all[0] > 500 && middle[0] > 200,
            "too few mid-limb vertices: {all:?} {middle:?}"
        );
        // Bone heat is at least as rigid as the artist (> 0.9) on 98 % of them;
        // > 0.95 holds on about 89 % only: inner upper arms and inner thighs,
        // 5-9 cm from their bone, take 3-8 % of heat diffusing from the torso or
        // the other leg (measured, reported, not hidden).
        assert!(
            all[2] as f64 >= 0.98 * all[0] as f64,
            "{variant:?}: {all:?}"
        );
        assert!(
            all[1] as f64 >= 0.85 * all[0] as f64,
            "{variant:?}: {all:?}"
        );
        assert!(
            middle[2] as f64 >= 0.98 * middle[0] as f64,
            "{variant:?}: {middle:?}"
        );
        // Every vertex deep inside a limb is rigidly bound to it.
        assert!(deep[0] > 100, "too few deep limb vertices: {deep:?}");
        assert_eq!(
            deep[1], deep[0],
            "{variant:?}: deep limb vertices above 0.95: {deep:?}"
        );
    }
}

struct Stats {
    mean: f64,
    p95: f64,
    max: f64,
    count: usize,
}

fn stats(mut v: Vec<f32>) -> Stats {
    v.sort_unstable_by(f32::total_cmp);
    let n = v.len();
    Stats {
        mean: v.iter().map(|&x| x as f64).sum::<f64>() / n.max(1) as f64,
        p95: v
            .get(((n as f64 * 0.95) as usize).min(n.saturating_sub(1)))
            .copied()
            .unwrap_or(0.0) as f64,
        max: v.last().copied().unwrap_or(0.0) as f64,
        count: n,
    }
}

/// Prints the Markdown comparison table: LBS over all 1000 frames of
/// poseAngles.motion, bone heat vs artist weights, distances in mm; plus timings.
/// `cargo test -p vinecs-rig --release --test ddc -- --ignored --nocapture`
#[test]
#[ignore]
fn ddc_compare_with_artist_weights_report() {
    let Some(dir) = common::data_dir("ddc") else {
        return;
    };
    let d = load(&dir);
    let poses = ArtistPoses::new(&d, &dir);
    let motion = &poses.motion;
    let nv = d.mesh.vertex_count();
    let sk = &d.character.skeleton;
    let artist = &d.character.skin.weights;
    let dominant = vinecs_rig::dominant_joints(artist);
    let regions = ["head", "torso", "arms", "hands", "legs", "feet"];
    let region_of: Vec<&str> = dominant
        .iter()
        .map(|j| region(name(&d, j.unwrap() as usize)))
        .collect();
    for variant in [BoneHeatVariant::Pinocchio, BoneHeatVariant::Blender] {
        let mut times = Vec::new();
        let mut w = None;
        for _ in 0..5 {
            let t = Instant::now();
            w = Some(heat(&d, variant));
            times.push(t.elapsed().as_secs_f64());
        }
        times.sort_by(f64::total_cmp);
        let w = w.unwrap();
        let dist = poses.distances_mm(&d, &w);
        println!(
            "\n### {variant:?} bone heat vs artist weights, ddc, {} frames (LBS), mm; weighting median {:.3} s of 5\n",
            motion.len(),
            times[2]
        );
        println!("| region | vertices | mean | p95 | max |\n| --- | --- | --- | --- | --- |");
        let s = stats(dist.clone());
        println!(
            "| all | {} | {:.2} | {:.2} | {:.1} |",
            nv, s.mean, s.p95, s.max
        );
        for r in regions {
            let sel: Vec<f32> = dist
                .iter()
                .enumerate()
                .filter(|(k, _)| region_of[k % nv] == r)
                .map(|(_, &x)| x)
                .collect();
            let s = stats(sel);
            println!(
                "| {r} | {} | {:.2} | {:.2} | {:.1} |",
                s.count / motion.len(),
                s.mean,
                s.p95,
                s.max
            );
        }
    }
    // Timing on subdivided (denser) versions of the template.
    let mut mesh = d.mesh.clone();
    for _ in 0..2 {
        mesh = common::subdivide(&mesh);
        let t = Instant::now();
        let h = bone_heat_detailed(
            &mesh,
            &d.bones,
            sk.joints.len(),
            &BoneHeatOptions::default(),
        )
        .unwrap();
        println!(
            "\nbone heat on {} vertices: {:.3} s (visibility {:.3}, assemble+factor {:.3}, solve {:.3}); unheated {}, fallback {}",
            mesh.vertex_count(),
            t.elapsed().as_secs_f64(),
            h.stats.visibility_seconds,
            h.stats.factor_seconds,
            h.stats.solve_seconds,
            h.stats.unheated_vertices,
            h.stats.fallback_vertices
        );
    }
}
