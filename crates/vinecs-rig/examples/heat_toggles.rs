//! Which of the Blender variant's terms matter: bone heat with the Pinocchio preset
//! and each Blender term switched on alone, and the Blender preset with each term
//! switched back alone, measured on both development characters (docs/rig.md,
//! "The Blender terms one at a time"):
//!
//! - `anny_cmu0101`: LBS Chamfer (cm, M2S + S2M) on the 40 test frames against the
//!   DQS ground truth, as `examples/anny_heat.rs` measures it;
//! - ddc: mean distance (mm) over all 1000 frames of `poseAngles.motion` between
//!   LBS with the weights and LBS with the artist weights, as `tests/ddc.rs`.
//!
//! `cargo run --release -p vinecs-rig --example heat_toggles -- /work/shared/data`
//! (the folder holding `anny_cmu0101/` and `ddc/`; default `VINECS_TEST_DATA`).

#[path = "../tests/common/anny.rs"]
mod anny;
#[path = "../tests/common/ddc.rs"]
mod ddc;

use anny::{Anny, lbs_chamfer_cm};
use std::path::PathBuf;
use vinecs_rig::{BoneHeatOptions, bone_heat_detailed};

/// The terms in which the presets differ: name, and a setter to a given preset's value.
type Term = (&'static str, fn(&mut BoneHeatOptions, &BoneHeatOptions));

const TERMS: [Term; 5] = [
    ("s_i = 4 V_i (voronoi_area)", |o, p| {
        o.voronoi_area = p.voronoi_area
    }),
    ("tie tolerance 1e-4", |o, p| {
        o.tie_tolerance = p.tie_tolerance
    }),
    ("(cos θ + 1.001)/2 distance (facing_distance)", |o, p| {
        o.facing_distance = p.facing_distance
    }),
    ("front-facing hits only (front_facing_occluders)", |o, p| {
        o.front_facing_occluders = p.front_facing_occluders
    }),
    ("0.025/0.05 drop and ramp (weight_ramp)", |o, p| {
        o.weight_ramp = p.weight_ramp
    }),
];

fn main() {
    let data = std::env::args()
        .skip(1)
        .find(|a| !a.starts_with("--"))
        .or_else(|| std::env::var("VINECS_TEST_DATA").ok())
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from("/work/shared/data"));
    let a = Anny::load(&data.join("anny_cmu0101"));
    let truths: Vec<_> = a.test_frames.iter().map(|&f| a.truth(f)).collect();
    let d = ddc::load(&data.join("ddc"));
    let poses = ddc::ArtistPoses::new(&d, &data.join("ddc"));

    // Pinocchio's own constants: the `pinocchio()` preset with Pinocchio's tie
    // tolerance 1e-5 (the preset takes Blender's 1e-4 since this comparison).
    let pinocchio = BoneHeatOptions {
        tie_tolerance: 1e-5,
        ..BoneHeatOptions::pinocchio()
    };
    let blender = BoneHeatOptions::blender();
    let mut rows: Vec<(String, BoneHeatOptions)> =
        vec![("Pinocchio (tie tolerance 1e-5)".into(), pinocchio.clone())];
    for (name, set) in TERMS {
        let mut o = pinocchio.clone();
        set(&mut o, &blender);
        rows.push((format!("Pinocchio + {name}"), o));
    }
    rows.push((
        "default: `BoneHeatOptions::pinocchio()` (tie tolerance 1e-4)".into(),
        BoneHeatOptions::pinocchio(),
    ));
    rows.push(("Blender preset".into(), blender.clone()));
    for (name, set) in TERMS {
        let mut o = blender.clone();
        set(&mut o, &pinocchio);
        rows.push((format!("Blender − {name}"), o));
    }
    if std::env::args().any(|a| a == "--more") {
        let p = BoneHeatOptions::pinocchio;
        rows.push((
            "Pinocchio + voronoi_area + weight_ramp".into(),
            BoneHeatOptions {
                voronoi_area: true,
                weight_ramp: true,
                ..p()
            },
        ));
        for c in [4.0 / 3.0, 2.0, 0.5] {
            rows.push((
                format!("Pinocchio, heat_weight c = {c:.3}"),
                BoneHeatOptions {
                    heat_weight: c,
                    ..p()
                },
            ));
        }
        rows.push((
            "Pinocchio + voronoi_area, c = 3/4".into(),
            BoneHeatOptions {
                voronoi_area: true,
                heat_weight: 0.75,
                ..p()
            },
        ));
        for m in [0.005, 0.01, 0.025, 0.05] {
            rows.push((
                format!("Pinocchio, min_weight {m}"),
                BoneHeatOptions {
                    min_weight: m,
                    ..p()
                },
            ));
        }
    }

    let blender_own = lbs_chamfer_cm(
        &a,
        &a.read_named_weights("baseline/heat_weights.json"),
        &a.test_frames,
        &truths,
    );
    println!(
        "anny: Blender's own bone heat {:.3} cm; ddc: {} frames\n",
        blender_own.0,
        poses.motion.len()
    );
    println!(
        "| options | anny Chamfer (cm) | M2S | S2M | anny unseen | ddc mean (mm) |\n| --- | --- | --- | --- | --- | --- |"
    );
    for (label, o) in rows {
        let ha = bone_heat_detailed(&a.mesh, &a.bones, a.skeleton.joints.len(), &o)
            .expect("bone heat on anny");
        let (c, m, s) = lbs_chamfer_cm(&a, &ha.weights, &a.test_frames, &truths);
        let hd = bone_heat_detailed(&d.mesh, &d.bones, d.character.skeleton.joints.len(), &o)
            .expect("bone heat on ddc");
        let mm = poses.mean_mm(&d, &hd.weights);
        println!(
            "| {label} | {c:.3} | {m:.3} | {s:.3} | {} | {mm:.3} |",
            ha.stats.unheated_vertices
        );
    }
}
