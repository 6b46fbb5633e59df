//! Bone heat on a BVH skeleton: the ground-truth template of the shared capture
//! `anny_cmu0101` (9000 vertices, 31-bone CMU skeleton read from `motion.bvh`),
//! against Blender's bone heat on the same template (`baseline/heat_weights.json`).
//! docs/rig.md ("BVH skeletons") has the full 40-frame table from
//! `examples/anny_heat.rs`; this test uses 5 of the test frames to stay fast.

mod common;

use common::anny::{Anny, lbs_chamfer_cm};
use vinecs_rig::{BoneHeatOptions, bone_heat_detailed};

/// Five of the 40 test frames, evenly spread (the first, every 10th, the last).
const FRAMES: [usize; 5] = [121, 131, 141, 151, 160];

/// The capture's own per-frame figure for Blender's weights (trimesh sampling,
/// libigl distances), `baseline.json` `per_frame.blender_bone_heat_lbs`.
fn readme_chamfer(a: &Anny, frame: usize) -> f64 {
    let v: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(a.dir.join("baseline.json")).expect("baseline.json"),
    )
    .expect("baseline.json is JSON");
    v["per_frame"]["blender_bone_heat_lbs"]
        .as_array()
        .expect("per-frame figures")
        .iter()
        .find(|e| e["frame"].as_u64() == Some(frame as u64))
        .and_then(|e| e["Chamfer_cm"].as_f64())
        .expect("the frame's Chamfer")
}

#[test]
fn bvh_bone_heat_sees_its_bones_and_is_at_least_as_good_as_blender() {
    let Some(dir) = common::data_dir("anny_cmu0101") else {
        return;
    };
    let a = Anny::load(&dir);
    let nv = a.mesh.vertex_count();
    let nj = a.skeleton.joints.len();
    assert_eq!((nv, a.bones.len()), (9000, 35));
    assert!(a.bones.iter().all(|b| (b.b - b.a).length() > 0.01));
    let truths: Vec<_> = FRAMES.iter().map(|&f| a.truth(f)).collect();

    let pinocchio = bone_heat_detailed(&a.mesh, &a.bones, nj, &BoneHeatOptions::pinocchio())
        .expect("bone heat");
    let blender =
        bone_heat_detailed(&a.mesh, &a.bones, nj, &BoneHeatOptions::blender()).expect("bone heat");
    let strict = bone_heat_detailed(
        &a.mesh,
        &a.bones,
        nj,
        &BoneHeatOptions::pinocchio().strict_visibility(),
    )
    .expect("bone heat");
    // The default with Blender's weight ramp, the term that closes the gap here
    // (docs/rig.md, "The Blender terms one at a time").
    let ramp = bone_heat_detailed(
        &a.mesh,
        &a.bones,
        nj,
        &BoneHeatOptions {
            weight_ramp: true,
            ..BoneHeatOptions::default()
        },
    )
    .expect("bone heat");
    let chamfer = |w: &vinecs_skeleton::SkinWeights| lbs_chamfer_cm(&a, w, &FRAMES, &truths).0;
    let ours_p = chamfer(&pinocchio.weights);
    let ours_ramp = chamfer(&ramp.weights);
    let ours_b = chamfer(&blender.weights);
    let ours_strict = chamfer(&strict.weights);
    let theirs = chamfer(&a.read_named_weights("baseline/heat_weights.json"));
    let truth = chamfer(&a.read_named_weights("gt/weights.json"));
    let readme = FRAMES.iter().map(|&f| readme_chamfer(&a, f)).sum::<f64>() / FRAMES.len() as f64;
    eprintln!(
        "anny_cmu0101, frames {FRAMES:?}, LBS Chamfer (cm): vinecs Pinocchio {ours_p:.3} \
         (strict visibility {ours_strict:.3}, with the weight ramp {ours_ramp:.3}), vinecs \
         Blender {ours_b:.3}, Blender's weights \
         {theirs:.3} (README's metric {readme:.3}), true weights {truth:.3}; unseen vertices: \
         Pinocchio {} (strict {}), Blender {}; nearest bone hidden {}",
        pinocchio.stats.unheated_vertices,
        strict.stats.unheated_vertices,
        blender.stats.unheated_vertices,
        pinocchio.stats.hidden_nearest_vertices,
    );

    // The metric and the name mapping: Blender's weights score as the capture's
    // own (independent) metric says, and the true weights reach the LBS floor.
    assert!((theirs - readme).abs() < 0.01, "{theirs} vs {readme}");
    assert!(truth < 0.4, "true weights {truth}");

    // Unseen vertices: 2680 (29.8 %) with the strict rule, 183 (2.0 %) now.
    assert!(strict.stats.unheated_vertices > nv / 4);
    for h in [&pinocchio, &blender] {
        assert!(
            h.stats.unheated_vertices < nv * 3 / 100,
            "{} unseen",
            h.stats.unheated_vertices
        );
        assert_eq!(h.stats.fallback_vertices, 0);
    }

    // vinecs' Blender variant is at least as good as Blender's own bone heat
    // (0.713 vs 0.771 over all 40 frames; here 0.688 vs 0.744).
    assert!(ours_b <= theirs + 0.005, "{ours_b} vs Blender's {theirs}");
    // The default (Pinocchio preset) improves on the strict rule but stays behind
    // Blender's own here: 0.812 vs 0.771 over the 40 frames, 0.771 vs 0.744 on
    // these 5. Blender's weight ramp alone closes the gap (0.750 over 40 frames)
    // but costs ddc 0.25 mm (3.37 vs 3.11 mm), as does every term that helps here
    // (docs/rig.md), so it is not the default. These bounds keep the gap from
    // growing and the finding true.
    assert!(ours_p <= ours_strict, "{ours_p} vs strict {ours_strict}");
    assert!(
        ours_p <= theirs + 0.035,
        "default {ours_p} vs Blender's {theirs}"
    );
    assert!(
        ours_ramp <= theirs,
        "default with the weight ramp {ours_ramp} vs Blender's {theirs}"
    );
}
