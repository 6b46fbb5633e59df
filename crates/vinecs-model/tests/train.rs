//! Training on the `tiny` synthetic capture: losses fall, the learned field beats the
//! initial weights on the test frames, resume is bit-exact, the stop flag checkpoints.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::sync::atomic::AtomicBool;
use vinecs_model::data::{FramePose, TrainData};
use vinecs_model::ops::float_tensor;
use vinecs_model::params::parse_safetensors;
use vinecs_model::train::{Networks, RunDir, Stage, read_checkpoint, read_losses};
use vinecs_model::{LearnedField, TrainConfig, TrainOptions, TrainOutcome, train};
use vinecs_rig::{
    BoneHeatOptions, BoneHeatVariant, RigMeta, RigOutput, VertexSets, bone_heat_detailed,
    bones_from_skeleton, default_skinning_joints, geodesic_distances, read_labels_txt,
};

/// A scratch folder for one test (`vinecs_testkit::scratch`), removed when it passes.
fn tmp(name: &str) -> vinecs_testkit::Scratch {
    vinecs_testkit::scratch(&format!("model-train-{name}"))
}

/// The tiny capture (Skeletool skeleton and motion), generated once per test process.
fn capture() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| generate_tiny("tiny", false))
}

/// The same capture with its skeleton and motion in one centimetre/degree BVH file.
fn bvh_capture() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| generate_tiny("tiny-bvh", true))
}

fn generate_tiny(name: &str, bvh: bool) -> PathBuf {
    let out = tmp("capture").keep().join(name);
    let (mut options, spec) = vinecs_synth::preset(vinecs_synth::Preset::Tiny, None);
    options.bvh = bvh;
    let character = vinecs_synth::load_character(&spec).unwrap();
    vinecs_synth::generate(&character, &options, &out, &|_, _| {}).unwrap();
    out
}

/// Rigs the capture's GT template into `run` (what `vinecs rig` does, labels from gt/).
fn rig(run: &Path) -> PathBuf {
    rig_capture(capture(), run)
}

fn rig_capture(cap: &Path, run: &Path) -> PathBuf {
    let manifest = vinecs_capture::Manifest::read(cap).unwrap();
    let template = cap.join("gt/template.ply");
    let mesh = vinecs_geometry::read_ply(&template).unwrap();
    let (skeleton, motion) =
        vinecs_skeleton::read_skeleton_and_motion(&manifest.skeleton, &manifest.motion).unwrap();
    let pose = motion.frame(manifest.canonical_frame).to_vec();
    let skinning = default_skinning_joints(&skeleton);
    let bones = bones_from_skeleton(&skeleton, &pose, &skinning).unwrap();
    let nj = skeleton.joints.len();
    let options = BoneHeatOptions::for_variant(BoneHeatVariant::Pinocchio);
    let heat = bone_heat_detailed(&mesh, &bones, nj, &options).unwrap();
    let labels = read_labels_txt(&cap.join("gt/labels.txt")).unwrap();
    let sets = VertexSets::new(&heat.weights, nj, 0.95, Some(&labels)).unwrap();
    let geodesics = geodesic_distances(&mesh, &sets.parts).unwrap();
    RigOutput {
        meta: RigMeta {
            format: "vinecs-rig".into(),
            version: 1,
            template: template.display().to_string(),
            skeleton: manifest.skeleton.display().to_string(),
            vertex_count: mesh.vertex_count(),
            joint_names: skeleton.joints.iter().map(|j| j.name.clone()).collect(),
            skinning_joints: skinning,
            canonical_pose: pose,
            options,
            label_source: "gt".into(),
            timings: BTreeMap::new(),
            counts: BTreeMap::new(),
            template_scale: None,
            weights_source: None,
        },
        weights: heat.weights,
        labels: Some(labels),
        sets,
        geodesics,
    }
    .write(run)
    .unwrap();
    template
}

fn load(run: &Path, config: &TrainConfig) -> TrainData {
    let template = rig(run);
    TrainData::load(capture(), run, &template, config).unwrap()
}

/// [`small_config`] with the iterations of stages 0–4.
fn small_config_with(iterations: [usize; 5]) -> TrainConfig {
    let mut c = small_config();
    let [fit, silhouette, albedo, shadow, refine] = iterations;
    c.iterations = vinecs_model::config::StageIterations {
        fit,
        silhouette,
        albedo,
        shadow,
        refine,
    };
    c
}

fn small_config() -> TrainConfig {
    let mut c = TrainConfig::cpu();
    c.network.hidden = vec![64, 64, 32, 64, 64];
    c.views_per_frame = 3;
    c.pixels_per_view = 400;
    c.contour_pixels_per_view = 150;
    c.checkpoint_every = 0;
    c
}

fn mean(v: &[f32]) -> f32 {
    v.iter().sum::<f32>() / v.len().max(1) as f32
}

/// The logged values of loss term `name` in `stage`, step by step.
fn stage_term(run: &Path, stage: &str, name: &str) -> Vec<f32> {
    read_losses(run)
        .unwrap()
        .iter()
        .filter(|l| l.stage == stage)
        .filter_map(|l| l.terms.get(name).copied())
        .collect()
}

/// Mean of the first (`first`) or last fifth of `v`.
fn window(v: &[f32], first: bool) -> f32 {
    let k = (v.len() / 5).max(1);
    if first {
        mean(&v[..k])
    } else {
        mean(&v[v.len() - k..])
    }
}

/// The template posed by `field` at frame `f`'s pose.
fn posed_by(field: &LearnedField, data: &TrainData, f: &FramePose) -> Vec<[f32; 3]> {
    field
        .pose(
            &data.template.positions,
            &data.skeleton,
            &f.pose,
            &data.canonical_pose,
        )
        .unwrap()
}

/// The run's field, loaded from its folder, and the template it poses for the first test frame.
fn pose_first_test_frame(run: &Path, data: &TrainData) -> (LearnedField, Vec<[f32; 3]>) {
    let field = LearnedField::load(run).unwrap();
    let f = &data.test[0];
    let posed = posed_by(&field, data, f);
    (field, posed)
}

/// The test error of the field reloaded from `run`: the mean over the test frames with
/// ground truth of the mean distance from the template it poses to the truth, what
/// training reports as `learned_m` from its in-memory networks.
fn reloaded_test_error(run: &Path, data: &TrainData) -> f64 {
    let field = LearnedField::load(run).unwrap();
    let (mut sum, mut frames) = (0.0, 0);
    for f in &data.test {
        let Some(path) = data.manifest.truth_file(f.frame) else {
            continue;
        };
        let gt = vinecs_geometry::read_ply(&path).unwrap();
        assert_eq!(
            field.features(&data.skeleton, &f.pose).unwrap(),
            f.features,
            "frame {}: the field's pose input",
            f.frame
        );
        let posed = posed_by(&field, &data, f);
        sum += vinecs_model::train::mean_distance_to(&posed, &gt);
        frames += 1;
    }
    assert!(frames > 0, "no test frame has ground truth");
    sum / frames as f64
}

/// The field's weights on the template for the first test frame, checked equal (to 1e-6)
/// to SkinNet's restored from the run's final checkpoint with `config` (its local pose
/// conditioning included).
fn assert_reloads_as_checkpoint(
    run: &Path,
    data: &TrainData,
    config: &TrainConfig,
    field: &LearnedField,
) -> Vec<f32> {
    let device = vinecs_model::default_device();
    let (info, tensors) = read_checkpoint(&RunDir::new(run).checkpoint()).unwrap();
    assert_eq!(info.config, *config);
    let f = &data.test[0];
    let mut nets = Networks::new(config, f.features.len(), data.joints(), &device);
    nets.import(&tensors, &device).unwrap();
    nets.skin.locality = vinecs_model::train::pose_locality(data, config)
        .unwrap()
        .map(std::sync::Arc::new);
    let points = &data.template.positions;
    let p = float_tensor(
        points.iter().flatten().copied().collect(),
        [points.len(), 3],
        &device,
    );
    let feats = float_tensor(f.features.clone(), [1, f.features.len()], &device);
    let want = vinecs_model::params::host(&nets.skin.forward(p, feats));
    let got = field.weights(points, &f.features).unwrap();
    assert_eq!(got.len(), want.len());
    let worst = got
        .iter()
        .zip(&want)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(
        worst <= 1e-6,
        "reloaded weights differ from the checkpoint's by {worst}"
    );
    got
}

/// The field's weights on the template for the first test frame equal (to 1e-6) SkinNet's
/// restored from the run's final checkpoint (the networks as training left them).
fn assert_same_as_checkpoint(
    run: &Path,
    data: &TrainData,
    config: &TrainConfig,
    field: &LearnedField,
) {
    let got = assert_reloads_as_checkpoint(run, data, config, field);
    let from_initial = got
        .iter()
        .zip(&data.initial)
        .map(|(a, b)| (a - b).abs())
        .fold(0f32, f32::max);
    assert!(
        from_initial > 0.05,
        "the learned weights are the initial ones ({from_initial})"
    );
}

/// The template posed for `f` with the rig's initial weights (LBS over the skinning joints).
fn pose_with_initial_weights(data: &TrainData, f: &FramePose) -> Vec<[f32; 3]> {
    let st = data
        .skeleton
        .skinning_transforms(&f.pose, &data.canonical_pose)
        .unwrap();
    let j = data.skin_joints.len();
    data.template
        .positions
        .iter()
        .zip(data.initial.chunks(j))
        .map(|(p, row)| {
            let x = glam::DVec3::from(p.map(f64::from));
            let mut acc = glam::DVec3::ZERO;
            for (k, &w) in row.iter().enumerate() {
                acc += w as f64 * st[data.skin_joints[k]].transform_point3(x);
            }
            acc.as_vec3().to_array()
        })
        .collect()
}

#[test]
fn training_reduces_losses_and_beats_initial_weights() {
    let run = tmp("full");
    // The refine stage is where SkinNet gains most on this capture. At 150 refine steps
    // the test-frame error moved between 3.4 and 4.1 mm with rounding alone (three
    // numerically equivalent GEMM summation orders); at 300 it stays within 3.45–3.70 mm
    // over seeds 0–4, well inside the 0.95 × 4.21 mm asserted below.
    let mut config = small_config_with([300, 250, 120, 80, 300]);
    if let Ok(extra) = std::env::var("VINECS_TRAIN_TEST_TOML") {
        config = config.merged_with_toml(&extra).unwrap();
    }
    let data = load(&run, &config);
    let t = std::time::Instant::now();
    let out = train(&data, &config, TrainOptions::new(&run)).unwrap();
    eprintln!("trained in {:.1} s", t.elapsed().as_secs_f64());
    let term = |stage: &str, name: &str| stage_term(&run, stage, name);
    let sil = term("silhouette", "silhouette");
    let rend = term("albedo", "rendering");
    eprintln!(
        "silhouette {:.3} -> {:.3}; rendering (albedo) {:.4} -> {:.4}; fit {:.5} -> {:.5}",
        window(&sil, true),
        window(&sil, false),
        window(&rend, true),
        window(&rend, false),
        window(&term("fit", "fit"), true),
        window(&term("fit", "fit"), false),
    );
    let shadow = term("shadow", "rendering");
    let refine = term("refine", "rendering");
    eprintln!(
        "rendering (shadow) {:.4} -> {:.4}; rendering (refine) {:.4} -> {:.4}; silhouette (refine) {:.3}",
        window(&shadow, true),
        window(&shadow, false),
        window(&refine, true),
        window(&refine, false),
        window(&term("refine", "silhouette"), false)
    );
    for name in ["laplacian", "skinning", "part"] {
        let v = term("silhouette", name);
        eprintln!(
            "stage 1 {name}: {:.6} -> {:.6}",
            window(&v, true),
            window(&v, false)
        );
    }
    let TrainOutcome::Finished { test: Some(test) } = out else {
        panic!("no test error: {out:?}");
    };
    eprintln!(
        "test frames {}: initial {:.3} mm, learned {:.3} mm",
        test.frames,
        test.initial_m * 1e3,
        test.learned_m * 1e3
    );
    assert!(window(&sil, false) < 0.97 * window(&sil, true));
    assert!(window(&rend, false) < 0.7 * window(&rend, true));
    assert!(test.learned_m < test.initial_m * 0.95, "{test:?}");

    // The field, loaded from the run folder, is the trained one: it reproduces the test
    // error training measured with its in-memory networks (to 1 µm), its weights equal
    // those of the networks in the final checkpoint, and it is not the initial weights.
    let reloaded = reloaded_test_error(&run, &data);
    eprintln!(
        "reloaded field: {:.6} mm (in memory {:.6} mm)",
        reloaded * 1e3,
        test.learned_m * 1e3
    );
    assert!(
        (reloaded - test.learned_m).abs() < 1e-6,
        "reloaded {reloaded} m vs trained {} m",
        test.learned_m
    );
    assert!(
        test.initial_m - reloaded > 0.05 * test.initial_m,
        "reloaded {reloaded} m vs initial {} m",
        test.initial_m
    );
    let (field, posed) = pose_first_test_frame(&run, &data);
    let f = &data.test[0];
    assert_eq!(field.joints, data.skin_joints);
    assert_same_as_checkpoint(&run, &data, &config, &field);
    let initial = pose_with_initial_weights(&data, f);
    let moved = posed
        .iter()
        .zip(&initial)
        .map(|(a, b)| (0..3).map(|k| (a[k] - b[k]).powi(2)).sum::<f32>().sqrt() as f64)
        .sum::<f64>()
        / posed.len() as f64;
    eprintln!(
        "learned vs initial posing, test frame {}: {:.3} mm mean",
        f.frame,
        moved * 1e3
    );
    assert!(
        moved > 2e-4,
        "the learned field poses like the initial weights ({moved} m)"
    );
    let w = field
        .weights(&data.template.positions[..5], &f.features)
        .unwrap();
    for row in w.chunks(field.joints.len()) {
        assert!((row.iter().sum::<f32>() - 1.0).abs() < 1e-4);
    }
    for name in [
        "config.toml",
        "losses.jsonl",
        "networks.safetensors",
        "model.json",
    ] {
        assert!(run.join("train").join(name).is_file(), "{name}");
    }
}

/// Asserts that two runs' final networks are the same to the bit.
fn assert_same_networks(a: &Path, b: &Path) {
    let networks = |run: &Path| params(&RunDir::new(run.to_path_buf()).networks());
    assert_eq!(networks(a), networks(b));
}

fn params(path: &Path) -> BTreeMap<String, Vec<u32>> {
    let (t, _) = parse_safetensors(&std::fs::read(path).unwrap()).unwrap();
    t.into_iter()
        .filter(|(k, _)| !k.starts_with("adam"))
        .map(|(k, v)| (k, v.data.iter().map(|x| x.to_bits()).collect()))
        .collect()
}

/// What a BVH-driven capture gets: the same character and motion written as one
/// centimetre/degree BVH trains as well as the Skeletool version. (Raw degrees once
/// reached SkinNet from such files and wrecked the mesh.)
#[test]
fn a_bvh_capture_trains_like_the_skeletool_one() {
    let run = tmp("bvh");
    let mut config = small_config_with([300, 250, 120, 80, 300]);
    if let Ok(extra) = std::env::var("VINECS_TRAIN_TEST_TOML") {
        config = config.merged_with_toml(&extra).unwrap();
    }
    let cap = bvh_capture();
    let template = rig_capture(cap, &run);
    let data = TrainData::load(cap, &run, &template, &config).unwrap();
    assert!(
        data.manifest
            .skeleton
            .extension()
            .is_some_and(|e| e == "bvh")
    );
    // Every standardized pose input of a training frame is of order one.
    let worst = data
        .train
        .iter()
        .flat_map(|f| f.features.iter())
        .fold(0f32, |a, v| a.max(v.abs()));
    assert!(worst < 10.0, "pose input up to {worst}");
    let out = train(&data, &config, TrainOptions::new(&run)).unwrap();
    let TrainOutcome::Finished { test: Some(test) } = out else {
        panic!("no test error: {out:?}");
    };
    eprintln!(
        "BVH capture, test frames {}: initial {:.3} mm, learned {:.3} mm",
        test.frames,
        test.initial_m * 1e3,
        test.learned_m * 1e3
    );
    assert!(test.learned_m < test.initial_m * 0.95, "{test:?}");
}

/// `pose_scale` multiplies the standardized pose input (the centred pose vector then has
/// that RMS length over the training frames); zero, negative or NaN is refused.
#[test]
fn pose_scale_sets_the_rms_length_of_the_pose_input() {
    let run = tmp("pose-scale");
    let template = rig(&run);
    let rms = |data: &TrainData| {
        let n = data.train.len() as f64;
        let dim = data.train[0].features.len();
        let mut sum = 0.0;
        for k in 0..dim {
            let mean = data.train.iter().map(|f| f.features[k] as f64).sum::<f64>() / n;
            sum += data
                .train
                .iter()
                .map(|f| (f.features[k] as f64 - mean).powi(2))
                .sum::<f64>()
                / n;
        }
        sum.sqrt()
    };
    let mut config = small_config();
    let default = TrainData::load(capture(), &run, &template, &config).unwrap();
    assert!((rms(&default) - 0.1).abs() < 1e-4, "{}", rms(&default));
    config.pose_scale = 1.0;
    let unit = TrainData::load(capture(), &run, &template, &config).unwrap();
    assert!((rms(&unit) - 1.0).abs() < 1e-3, "{}", rms(&unit));
    config.pose_scale = 0.25;
    let quarter = TrainData::load(capture(), &run, &template, &config).unwrap();
    assert!((rms(&quarter) - 0.25).abs() < 1e-3, "{}", rms(&quarter));
    for (a, b) in unit.test.iter().zip(&quarter.test) {
        for (x, y) in a.features.iter().zip(&b.features) {
            assert!((0.25 * x - y).abs() < 1e-5, "{x} {y}");
        }
    }
    // ShadowNet's raw input (`shadow_pose = "raw"`) is the encoded pose, whatever the scale.
    for (a, b) in unit.test.iter().zip(&quarter.test) {
        assert_eq!(a.raw_features, b.raw_features);
        let want = unit
            .skeleton
            .pose_features(&a.pose, config.pose_encoding)
            .unwrap();
        assert_eq!(a.raw_features.len(), want.len());
        for (x, y) in a.raw_features.iter().zip(&want) {
            assert!((*x as f64 - y).abs() < 1e-6, "{x} {y}");
        }
    }
    for bad in [0.0, -1.0, f32::NAN] {
        config.pose_scale = bad;
        let err = TrainData::load(capture(), &run, &template, &config)
            .err()
            .unwrap();
        assert!(err.to_string().contains("pose_scale"), "{err}");
    }
}

#[test]
fn resume_is_bit_exact_and_stop_flag_checkpoints() {
    let mut config = small_config_with([6, 8, 5, 5, 6]);
    config.checkpoint_every = 3;
    // Unbroken run.
    let a = tmp("unbroken");
    let data = load(&a, &config);
    let out = train(&data, &config, TrainOptions::new(&a)).unwrap();
    assert!(matches!(out, TrainOutcome::Finished { .. }));
    // Broken run: stop after 11 steps (inside stage 1), then after 10 more (into stage 3),
    // then to the end.
    let b = tmp("broken");
    let data_b = load(&b, &config);
    let mut o = TrainOptions::new(&b);
    o.stop_after = Some(11);
    let out = train(&data_b, &config, o).unwrap();
    assert_eq!(
        out,
        TrainOutcome::Interrupted {
            stage: Stage::Silhouette,
            step: 5
        }
    );
    let mut o = TrainOptions::new(&b);
    o.resume = true;
    o.stop_after = Some(10);
    let out = train(&data_b, &config, o).unwrap();
    assert_eq!(
        out,
        TrainOutcome::Interrupted {
            stage: Stage::Shadow,
            step: 2
        }
    );
    // The stop flag (what the CLI's SIGINT handler sets) checkpoints at once.
    let stop = AtomicBool::new(true);
    let mut o = TrainOptions::new(&b);
    o.resume = true;
    o.stop = Some(&stop);
    let out = train(&data_b, &config, o).unwrap();
    assert_eq!(
        out,
        TrainOutcome::Interrupted {
            stage: Stage::Shadow,
            step: 2
        }
    );
    let mut o = TrainOptions::new(&b);
    o.resume = true;
    let out = train(&data_b, &config, o).unwrap();
    assert!(matches!(out, TrainOutcome::Finished { .. }));
    assert_same_networks(&a, &b);
    // Same log (apart from timings), optimizer step sizes included.
    let la = read_losses(&a).unwrap();
    let lb = read_losses(&b).unwrap();
    assert_eq!(la.len(), lb.len());
    for (x, y) in la.iter().zip(&lb) {
        assert!(
            x.update
                .is_some_and(|u| u.grad_norm > 0.0 && u.update_max > 0.0)
        );
        assert_eq!(
            (&x.stage, x.step, &x.terms, x.total, x.update),
            (&y.stage, y.step, &y.terms, y.total, y.update)
        );
    }
}

/// One short run per appearance/geometry ablation: each runs its own stages, keeps its
/// supervision, and leaves a field that poses the template.
#[test]
fn ablations_albedo_only_static_appearance_displacement() {
    let base = small_config_with([40, 60, 40, 20, 30]);
    let stages_of = |run: &Path| -> Vec<String> {
        let mut s: Vec<String> = Vec::new();
        for l in read_losses(run).unwrap() {
            if s.last() != Some(&l.stage) {
                s.push(l.stage.clone());
            }
        }
        s
    };
    let term = stage_term;
    let falls = |v: &[f32], factor: f32| window(v, false) < factor * window(v, true);
    for ablation in ["albedo_only", "static_appearance", "displacement"] {
        let mut config = base.clone();
        config.ablation.set(ablation).unwrap();
        let run = tmp(ablation);
        let data = load(&run, &config);
        let out = train(&data, &config, TrainOptions::new(&run)).unwrap();
        let TrainOutcome::Finished { test: Some(test) } = out else {
            panic!("{ablation}: {out:?}");
        };
        assert!(
            test.learned_m.is_finite() && test.learned_m > 0.0,
            "{ablation}: {test:?}"
        );
        let stages = stages_of(&run);
        let sil = term(&run, "silhouette", "silhouette");
        assert!(falls(&sil, 0.97), "{ablation}: silhouette did not fall");
        let refine_rendering = term(&run, "refine", "rendering");
        assert_eq!(
            refine_rendering.len(),
            30,
            "{ablation}: rendering loss in stage 4"
        );
        // The field reloaded from the folder is the one training evaluated.
        let reloaded = reloaded_test_error(&run, &data);
        assert!(
            (reloaded - test.learned_m).abs() < 1e-6,
            "{ablation}: reloaded {reloaded} m vs trained {} m",
            test.learned_m
        );
        let (field, posed) = pose_first_test_frame(&run, &data);
        assert!(posed.iter().flatten().all(|x| x.is_finite()));
        let (tensors, _) =
            parse_safetensors(&std::fs::read(RunDir::new(run.to_path_buf()).networks()).unwrap())
                .unwrap();
        let has = |prefix: &str| tensors.keys().any(|k| k.starts_with(prefix));
        match ablation {
            "albedo_only" => {
                // No ShadowNet stage: the albedo alone explains the images.
                assert_eq!(stages, ["fit", "silhouette", "albedo", "refine"]);
                assert!(falls(&term(&run, "albedo", "rendering"), 0.8));
            }
            "static_appearance" => {
                // The template's vertex colours stand in for the appearance field.
                assert_eq!(stages, ["fit", "silhouette", "refine"]);
            }
            "displacement" => {
                assert_eq!(stages, ["fit", "silhouette", "albedo", "shadow", "refine"]);
                assert!(has("displacement.") && field.skin.is_none());
                assert!(field.displacement.is_some());
                // No weights to regularize; the offsets move the surface off plain LBS
                // with the initial weights, so the test error differs from theirs.
                assert!(term(&run, "silhouette", "skinning").is_empty());
                assert!(
                    (test.learned_m - test.initial_m).abs() > 1e-6,
                    "displacement left the initial LBS unchanged: {test:?}"
                );
            }
            _ => unreachable!(),
        }
    }
}

/// Local pose conditioning: the run's `model.json` carries the mask, the reloaded field
/// gives the weights training left, and a point's weights do not move when a joint it
/// does not see moves, while they do for a joint it sees.
#[test]
fn local_pose_conditioning_trains_reloads_and_ignores_far_joints() {
    let run = tmp("local-pose");
    let mut config = small_config_with([40, 60, 0, 0, 40]);
    config.local_pose.enabled = true;
    config.local_pose.hops = 1;
    let data = load(&run, &config);
    train(&data, &config, TrainOptions::new(&run)).unwrap();
    let field = LearnedField::load(&run).unwrap();
    let locality = field
        .model
        .pose_locality
        .clone()
        .expect("model.json has the mask");
    assert_eq!(
        Some(&locality),
        vinecs_model::train::pose_locality(&data, &config)
            .unwrap()
            .as_ref()
    );
    let got = assert_reloads_as_checkpoint(&run, &data, &config, &field);
    let f = &data.test[0];
    let points = &data.template.positions;
    // Far joints change nothing; near ones change something.
    let mask = locality.mask(points);
    let dim = locality.dim();
    let j = data.joints();
    let (mut unseen, mut seen) = (0usize, 0usize);
    for k in 0..dim {
        let mut moved = f.features.clone();
        moved[k] += 1.0;
        let w = field.weights(points, &moved).unwrap();
        for v in 0..points.len() {
            let change = (0..j)
                .map(|c| (w[v * j + c] - got[v * j + c]).abs())
                .fold(0f32, f32::max);
            if mask[v * dim + k] == 0.0 {
                assert!(
                    change <= 1e-6,
                    "vertex {v} moved by feature {k} it does not see: {change}"
                );
                unseen += 1;
            } else if mask[v * dim + k] == 1.0 && change > 1e-5 {
                seen += 1;
            }
        }
    }
    eprintln!("{unseen} (vertex, feature) pairs unseen, {seen} seen and responding");
    assert!(
        unseen > points.len() && seen > points.len(),
        "{unseen} {seen}"
    );
}

/// The summed reduction multiplies each vertex term by its element count over the `cpu`
/// preset's on a 2,500-vertex template (4 × 2,500 rows): on the first step (same batch,
/// same networks) the summed Laplacian and skinning terms are the means times `4N / 10⁴`.
#[test]
fn summed_losses_scale_the_means_by_their_counts() {
    let mean_run = tmp("reduction-mean");
    let sum_run = tmp("reduction-sum");
    let config = small_config_with([0, 1, 0, 0, 0]);
    let mut summed = config.clone();
    summed.loss_reduction = vinecs_model::config::LossReduction::Sum;
    let data = load(&mean_run, &config);
    train(&data, &config, TrainOptions::new(&mean_run)).unwrap();
    let data_sum = load(&sum_run, &summed);
    train(&data_sum, &summed, TrainOptions::new(&sum_run)).unwrap();
    let ratio = (config.batch_frames * data.template.vertex_count()) as f32 / 1e4;
    for term in ["laplacian", "skinning", "part"] {
        let (m, s) = (
            stage_term(&mean_run, "silhouette", term)[0],
            stage_term(&sum_run, "silhouette", term)[0],
        );
        assert!(m > 0.0, "{term}: {m}");
        assert!(
            (s / m - ratio).abs() < 1e-4 * ratio,
            "{term}: summed {s} / mean {m} = {} (want {ratio})",
            s / m
        );
    }
}

/// The wgpu backend (a GPU, or Mesa's lavapipe on the CPU in CI) trains like the CPU
/// backend. Both continue one CPU checkpoint taken after the weight fit (checkpoints do not
/// depend on the device; lavapipe needs about a second per step, and the fit alone takes
/// hundreds of steps to reach the initial weights): the same stages and log, losses that
/// agree step by step within [`WGPU_LOSS_TOLERANCE`] and on each stage's mean within
/// [`WGPU_STAGE_TOLERANCE`], a field that beats the initial
/// weights, and a resume on wgpu that reproduces the unbroken wgpu run to rounding (wgpu
/// runs are not bit-identical from run to run). Without
/// an adapter the test is skipped with `SKIPPED:`, and fails when `VINECS_REQUIRE_WGPU=1`
/// (`.ci/run` sets it once lavapipe is installed).
///
/// On the tiny capture's grey-edged masks the two fields ended 13 % apart on the test
/// frames (3.62 mm on the CPU, 4.07 on lavapipe) until rendering samples on slivers were
/// dropped (`min_sample_height`): one such sample's gradient amplified the devices'
/// rounding. With the bound they end at 3.54 and 3.55 mm (`docs/gpu.md`).
#[cfg(feature = "wgpu")]
#[test]
fn wgpu_trains_like_the_cpu_from_the_same_checkpoint() {
    let wgpu = match vinecs_model::DeviceChoice::Wgpu.open() {
        Ok(d) => d,
        Err(e) if std::env::var("VINECS_REQUIRE_WGPU").is_ok_and(|v| v == "1") => {
            panic!("{e}, but VINECS_REQUIRE_WGPU=1 says a Vulkan driver was installed")
        }
        Err(e) => {
            eprintln!("SKIPPED: {e} (VINECS_REQUIRE_WGPU=1 makes this a failure)");
            return;
        }
    };
    eprintln!("wgpu device: {}", vinecs_model::device::describe(&wgpu));
    let config = small_config_with(WGPU_STEPS);
    // The weight fit on the CPU, stopped at the start of the silhouette stage.
    let fitted = tmp("device-fit");
    let data = load(&fitted, &config);
    let mut o = TrainOptions::new(&fitted);
    o.stop_after = Some(WGPU_STEPS[0]);
    let out = train(&data, &config, o).unwrap();
    assert_eq!(
        out,
        TrainOutcome::Interrupted {
            stage: Stage::Silhouette,
            step: 0
        }
    );
    let continued = |name: &str, device: Option<vinecs_model::Device>, stops: &[usize]| {
        let run = tmp(name);
        let data = load(&run, &config);
        vinecs_testkit::copy_dir(&fitted.join("train"), &run.join("train"));
        let t = std::time::Instant::now();
        let mut out = None;
        for stop in stops.iter().map(|&k| Some(k)).chain([None]) {
            let mut o = TrainOptions::new(&run);
            o.device = device.clone();
            o.resume = true;
            o.stop_after = stop;
            out = Some(train(&data, &config, o).unwrap());
        }
        eprintln!("{name}: {:.1} s", t.elapsed().as_secs_f64());
        let Some(TrainOutcome::Finished { test: Some(test) }) = out else {
            panic!("{name}: no test error: {out:?}");
        };
        (run, data, test)
    };
    let (cpu_run, cpu_data, cpu_test) = continued("device-cpu", None, &[]);
    let (gpu_run, gpu_data, gpu_test) = continued("device-wgpu", Some(wgpu.clone()), &[]);
    let (lc, lg) = (
        read_losses(&cpu_run).unwrap(),
        read_losses(&gpu_run).unwrap(),
    );
    assert_eq!(lc.len(), lg.len());
    let mut worst = (0f32, String::new());
    let mut stage_means = std::collections::BTreeMap::<String, (f32, usize)>::new();
    for (c, g) in lc.iter().zip(&lg) {
        assert_eq!((&c.stage, c.step), (&g.stage, g.step));
        assert_eq!(
            c.terms.keys().collect::<Vec<_>>(),
            g.terms.keys().collect::<Vec<_>>()
        );
        for (name, &a) in &c.terms {
            let b = g.terms[name];
            assert!(b.is_finite(), "{} step {} {name}: {b}", g.stage, g.step);
            let rel = relative_difference(a, b);
            if rel > worst.0 {
                worst = (
                    rel,
                    format!("{} step {} {name}: cpu {a}, wgpu {b}", c.stage, c.step),
                );
            }
        }
        let rel = relative_difference(c.total, g.total);
        assert!(
            rel < WGPU_LOSS_TOLERANCE,
            "{} step {}: total {} on cpu, {} on wgpu ({:.2} %)",
            c.stage,
            c.step,
            c.total,
            g.total,
            rel * 100.0
        );
        let stage = stage_means.entry(c.stage.clone()).or_insert((0.0, 0));
        *stage = (stage.0 + rel, stage.1 + 1);
    }
    for (stage, (sum, steps)) in &stage_means {
        let mean = sum / *steps as f32;
        assert!(
            mean < WGPU_STAGE_TOLERANCE,
            "{stage}: mean relative difference of the total {:.3} % over {steps} steps",
            mean * 100.0
        );
    }
    eprintln!(
        "largest relative term difference {:.3} %: {}",
        worst.0 * 100.0,
        worst.1
    );
    eprintln!(
        "test frames {}: initial {:.3} mm; learned {:.3} mm on cpu, {:.3} mm on wgpu",
        gpu_test.frames,
        gpu_test.initial_m * 1e3,
        cpu_test.learned_m * 1e3,
        gpu_test.learned_m * 1e3
    );
    assert!(gpu_test.learned_m < gpu_test.initial_m, "{gpu_test:?}");
    // The field reloaded from the wgpu run poses like the CPU one.
    let ec = reloaded_test_error(&cpu_run, &cpu_data);
    let eg = reloaded_test_error(&gpu_run, &gpu_data);
    assert!(
        (ec - eg).abs() < 0.05 * ec,
        "test error cpu {ec}, wgpu {eg}"
    );
    assert!((eg - gpu_test.learned_m).abs() < 1e-6, "{eg} {gpu_test:?}");

    // Resume on wgpu: stopped twice (inside the silhouette stage, then inside refine).
    // Two wgpu runs of the same steps in one process are not bit-identical (measured on
    // lavapipe: the last bit of a term from the first step on in one run, 6e-4 relative
    // by the refine stage), so the resumed run is compared within WGPU_RERUN_TOLERANCE
    // and by its field's test error.
    let (broken, broken_data, broken_test) = continued("device-wgpu-resume", Some(wgpu), &[7, 33]);
    let lb = read_losses(&broken).unwrap();
    assert_eq!(lg.len(), lb.len());
    for (x, y) in lg.iter().zip(&lb) {
        assert_eq!((&x.stage, x.step), (&y.stage, y.step));
        let rel = relative_difference(x.total, y.total);
        assert!(
            rel < WGPU_RERUN_TOLERANCE,
            "{} step {}: unbroken {}, resumed {}",
            x.stage,
            x.step,
            x.total,
            y.total
        );
    }
    let er = reloaded_test_error(&broken, &broken_data);
    assert!(
        (er - eg).abs() < 0.02 * eg,
        "test error unbroken {eg}, resumed {er}"
    );
    assert!(
        broken_test.learned_m < broken_test.initial_m,
        "{broken_test:?}"
    );
}

/// `|a − b| / |a|`, with `|a|` floored at 1e-6 (loss terms near zero).
#[cfg(feature = "wgpu")]
fn relative_difference(a: f32, b: f32) -> f32 {
    (a - b).abs() / a.abs().max(1e-6)
}

/// Stage iterations of the wgpu comparison (fit, silhouette, albedo, shadow, refine): the
/// fit runs on the CPU only.
#[cfg(feature = "wgpu")]
const WGPU_STEPS: [usize; 5] = [300, 30, 4, 3, 20];

/// Largest relative difference of a step's total loss between two wgpu runs of the same
/// steps; measured on lavapipe: at most 6e-4.
#[cfg(feature = "wgpu")]
const WGPU_RERUN_TOLERANCE: f32 = 0.01;

/// Largest relative difference of a step's total loss between the backends. The silhouette
/// stage amplifies rounding (its boundary vertices and contour matches are discrete, and
/// Adam takes full-rate steps on near-zero gradients whose sign rounding decides).
/// Measured on lavapipe against the CPU's AVX2 GEMM kernels: at most 1e-6 through the
/// albedo stage, 7e-5 in ShadowNet's, 8e-4 in refine; against its AVX-512 kernels (a
/// different summation order from the first step): 3e-4 by silhouette step 4, 1.78 % at
/// step 12, 0.19 % on the stage's mean, 0.13 % at most elsewhere.
#[cfg(feature = "wgpu")]
const WGPU_LOSS_TOLERANCE: f32 = 0.05;

/// Largest mean over a stage of the steps' relative differences between the backends
/// (measured: 0.19 % in the silhouette stage with the CPU's AVX-512 kernels).
#[cfg(feature = "wgpu")]
const WGPU_STAGE_TOLERANCE: f32 = 0.01;

/// SkinNet's largest weight change between the first two test frames' poses, with the
/// networks of the checkpoint at `path`.
fn checkpoint_pose_response(path: &Path, data: &TrainData, config: &TrainConfig) -> f32 {
    let device = vinecs_model::default_device();
    let (_, tensors) = read_checkpoint(path).unwrap();
    let p = data.test[0].features.len();
    let mut nets = Networks::new(config, p, data.joints(), &device);
    nets.import(&tensors, &device).unwrap();
    let points = &data.template.positions;
    let pts = float_tensor(
        points.iter().flatten().copied().collect(),
        [points.len(), 3],
        &device,
    );
    let weights = |f: &FramePose| {
        let feats = float_tensor(f.features.clone(), [1, p], &device);
        vinecs_model::params::host(&nets.skin.forward(pts.clone(), feats))
    };
    let (a, b) = (weights(&data.test[0]), weights(&data.test[1]));
    a.iter()
        .zip(&b)
        .map(|(x, y)| (x - y).abs())
        .fold(0f32, f32::max)
}

/// The largest |value| among the pose-input columns (the last `p`) of a `[out, in]` tensor.
fn pose_columns_max(tensors: &vinecs_model::params::TensorMap, key: &str, p: usize) -> f32 {
    let t = &tensors[key];
    let d_in = t.shape[1];
    t.data
        .chunks(d_in)
        .flat_map(|row| row[d_in - p..].iter())
        .fold(0f32, |m, x| m.max(x.abs()))
}

/// `pose_warmup`: through stage 0 and the warm-up steps of stage 1 the field is exactly
/// static (its pose-input weights stay zero, two poses give the same weights) and trains
/// as the static ablation of the same seed does (same losses); after it, the pose input
/// is trained and the same two poses differ. The run is interrupted at the end of the
/// warm-up and resumed, as a user would.
#[test]
fn pose_warmup_keeps_the_field_static_then_learns_the_pose() {
    let run = tmp("pose-warmup");
    let mut config = small_config_with([10, 24, 0, 0, 20]);
    config.pose_warmup = 16;
    let data = load(&run, &config);
    let p = data.test[0].features.len();
    let mut o = TrainOptions::new(&run);
    o.stop_after = Some(10 + 16);
    let out = train(&data, &config, o).unwrap();
    assert_eq!(
        out,
        TrainOutcome::Interrupted {
            stage: Stage::Silhouette,
            step: 16
        }
    );
    let ckpt = RunDir::new(run.to_path_buf()).checkpoint();
    let (_, warm) = read_checkpoint(&ckpt).unwrap();
    // The skip layer (index 2) reads the input again.
    for key in ["skin.hidden.0.v", "skin.hidden.2.v"] {
        assert_eq!(pose_columns_max(&warm, key, p), 0.0, "{key}");
    }
    assert_eq!(checkpoint_pose_response(&ckpt, &data, &config), 0.0);
    let fit = stage_term(&run, "fit", "fit");
    assert!(fit.last() < fit.first(), "stage 0 learns: {fit:?}");
    let sil = stage_term(&run, "silhouette", "silhouette");
    assert_eq!(sil.len(), 16);
    let paired = tmp("pose-warmup-static");
    let mut static_config = config.clone();
    static_config.ablation.static_weights = true;
    let static_data = load(&paired, &static_config);
    let mut o = TrainOptions::new(&paired);
    o.stop_after = Some(10 + 16);
    train(&static_data, &static_config, o).unwrap();
    for (stage, term) in [
        ("fit", "fit"),
        ("silhouette", "silhouette"),
        ("silhouette", "laplacian"),
    ] {
        let (a, b) = (
            stage_term(&run, stage, term),
            stage_term(&paired, stage, term),
        );
        assert_eq!(a.len(), b.len(), "{stage} {term}");
        for (k, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!(
                (x - y).abs() <= 1e-4 * y.abs().max(1e-6),
                "{stage} step {k}: {term} {x} with the warm-up, {y} static"
            );
        }
    }
    let mut o = TrainOptions::new(&run);
    o.resume = true;
    let out = train(&data, &config, o).unwrap();
    assert!(matches!(out, TrainOutcome::Finished { .. }));
    let (_, done) = read_checkpoint(&ckpt).unwrap();
    assert!(pose_columns_max(&done, "skin.hidden.0.v", p) > 1e-4);
    let moved = checkpoint_pose_response(&ckpt, &data, &config);
    assert!(moved > 1e-5, "the trained field ignores the pose: {moved}");
    let field = LearnedField::load(&run).unwrap();
    assert_reloads_as_checkpoint(&run, &data, &config, &field);
}

/// `ema_decay`: a stage hands on the moving average of its iterates. The iterates are
/// read from the checkpoint after every step of stage 1 of a run stepped one call at a
/// time (resume after each step), which ends with the same networks as an unbroken run,
/// bit for bit; the average computed from them by hand is what a run whose stage 1 ends
/// there hands on (steps are seeded by stage and step, so the two runs' iterates agree).
#[test]
fn ema_decay_hands_on_the_average_of_the_iterates_and_resumes_exactly() {
    let mut config = small_config_with([6, 9, 0, 0, 4]);
    config.ema_decay = 0.5;
    let unbroken = tmp("ema-unbroken");
    let data = load(&unbroken, &config);
    train(&data, &config, TrainOptions::new(&unbroken)).unwrap();

    let skin = |t: &vinecs_model::params::TensorMap| -> BTreeMap<String, Vec<f32>> {
        t.iter()
            .filter(|(k, _)| k.starts_with("skin."))
            .map(|(k, v)| (k.clone(), v.data.clone()))
            .collect()
    };
    let run = tmp("ema-stepwise");
    rig(&run);
    let ckpt = RunDir::new(run.to_path_buf()).checkpoint();
    let mut o = TrainOptions::new(&run);
    o.stop_after = Some(6);
    train(&data, &config, o).unwrap();
    let mut average: BTreeMap<String, Vec<f32>> = BTreeMap::new();
    let mut first_iterate = BTreeMap::new();
    for t in 1..=8u64 {
        let mut o = TrainOptions::new(&run);
        o.resume = true;
        o.stop_after = Some(1);
        train(&data, &config, o).unwrap();
        let (info, tensors) = read_checkpoint(&ckpt).unwrap();
        assert_eq!((info.stage, info.step), (Stage::Silhouette, t as usize));
        assert_eq!(tensors["ema.t"].data[0], t as f32);
        let live = skin(&tensors);
        if t == 1 {
            first_iterate = live.clone();
            average = live;
            continue;
        }
        let d = 0.5f32.min((1 + t) as f32 / (10 + t) as f32);
        for (k, v) in &live {
            for (a, &b) in average.get_mut(k).unwrap().iter_mut().zip(v) {
                *a = d * *a + (1.0 - d) * b;
            }
        }
    }
    assert_ne!(first_iterate, average, "the iterates moved");
    let mut o = TrainOptions::new(&run);
    o.resume = true;
    train(&data, &config, o).unwrap();
    assert_same_networks(&unbroken, &run);

    let short = tmp("ema-short");
    let mut short_config = small_config_with([6, 8, 0, 0, 4]);
    short_config.ema_decay = 0.5;
    let mut o = TrainOptions::new(&short);
    o.stop_after = Some(6 + 8);
    train(&load(&short, &short_config), &short_config, o).unwrap();
    let (info, tensors) = read_checkpoint(&RunDir::new(short.to_path_buf()).checkpoint()).unwrap();
    assert_eq!((info.stage, info.step), (Stage::Refine, 0));
    let handed = skin(&tensors);
    assert_eq!(
        handed.keys().collect::<Vec<_>>(),
        average.keys().collect::<Vec<_>>()
    );
    for (k, v) in &handed {
        for (&x, &y) in v.iter().zip(&average[k]) {
            assert!(
                (x - y).abs() <= 1e-6 * y.abs().max(1.0),
                "{k}: {x} handed on, {y} by hand"
            );
        }
    }
    let mut bad = config.clone();
    bad.ema_decay = 1.0;
    let err = train(&data, &bad, TrainOptions::new(&tmp("ema-bad"))).unwrap_err();
    assert!(err.to_string().contains("ema_decay"), "{err}");
}

/// `drift_guard`: each rollback names a window whose mean exceeds the stage's best window
/// by more than the tolerance, goes back to the end of that best window, and a run broken
/// after a rollback resumes to the same networks and log.
#[test]
fn drift_guard_rolls_back_to_the_best_window_and_resumes_exactly() {
    use vinecs_model::params::DRIFT_WINDOW;
    let fit = 2 * DRIFT_WINDOW;
    let mut config = small_config_with([fit, 4 * DRIFT_WINDOW, 0, 0, 0]);
    // At the paper's rate (and at 100 times it) this capture's stage 1 descends window by
    // window; at a rate of 1 its windows rise and fall.
    config.learning_rate = 1.0;
    config.drift_guard = 0.01;
    config.checkpoint_every = 50;
    let unbroken = tmp("guard-unbroken");
    let data = load(&unbroken, &config);
    train(&data, &config, TrainOptions::new(&unbroken)).unwrap();
    let log = read_losses(&unbroken).unwrap();
    let stage1: Vec<&vinecs_model::train::LossRecord> =
        log.iter().filter(|r| r.stage == "silhouette").collect();
    let window_mean = |end: usize| -> f64 {
        stage1[end - DRIFT_WINDOW..end]
            .iter()
            .map(|r| r.total as f64)
            .sum::<f64>()
            / DRIFT_WINDOW as f64
    };
    let mut rollbacks = 0;
    let mut stood_down = false;
    let mut best = f64::INFINITY;
    for r in &stage1 {
        let end = r.step + 1;
        if end % DRIFT_WINDOW != 0 {
            assert!(
                r.rollback.is_none() && r.guard_stood_down.is_none(),
                "step {}: mid-window guard event",
                r.step
            );
            continue;
        }
        let m = window_mean(end);
        if let Some(d) = r.guard_stood_down {
            // Said once, on the first drift after the last rollback.
            assert_eq!(
                rollbacks,
                vinecs_model::params::DRIFT_ROLLBACKS,
                "step {}",
                r.step
            );
            assert_eq!((d.window_mean, d.best_mean), (m, best), "step {}", r.step);
            assert!(r.rollback.is_none());
            stood_down = true;
        }
        match r.rollback {
            Some(b) => {
                rollbacks += 1;
                assert_eq!(b.window_mean, m, "step {}", r.step);
                assert_eq!(b.best_mean, best, "step {}", r.step);
                assert_eq!(window_mean(b.to_step), best, "step {}", r.step);
                assert!(m > best * (1.0 + config.drift_guard as f64));
            }
            None => assert!(
                m <= best * (1.0 + config.drift_guard as f64) || best.is_infinite() || stood_down,
                "step {}: a drift of {m} over {best} not rolled back",
                r.step
            ),
        }
        best = best.min(m);
    }
    let means: Vec<f64> = (1..=4).map(|k| window_mean(k * DRIFT_WINDOW)).collect();
    assert!(
        (1..=vinecs_model::params::DRIFT_ROLLBACKS).contains(&rollbacks),
        "{rollbacks} rollbacks; window means {means:?}"
    );
    // Stage 0 is never guarded, though at this rate its second window rises by more than
    // the tolerance.
    let fit_means: Vec<f64> = [0, DRIFT_WINDOW]
        .iter()
        .map(|&a| {
            log[a..a + DRIFT_WINDOW]
                .iter()
                .map(|r| r.total as f64)
                .sum::<f64>()
        })
        .collect();
    assert!(
        fit_means[1] > fit_means[0] * (1.0 + config.drift_guard as f64),
        "{fit_means:?}"
    );
    assert!(
        log.iter()
            .all(|r| r.stage == "silhouette" || r.rollback.is_none())
    );

    // Broken after the first rollback, inside a window, then resumed.
    let first = stage1.iter().find(|r| r.rollback.is_some()).unwrap().step;
    let broken = tmp("guard-broken");
    rig(&broken);
    let mut o = TrainOptions::new(&broken);
    o.stop_after = Some(fit + first + 1 + DRIFT_WINDOW / 2);
    train(&data, &config, o).unwrap();
    let mut o = TrainOptions::new(&broken);
    o.resume = true;
    train(&data, &config, o).unwrap();
    assert_same_networks(&unbroken, &broken);
    let again = read_losses(&broken).unwrap();
    assert_eq!(log.len(), again.len());
    for (x, y) in log.iter().zip(&again) {
        assert_eq!(
            (&x.stage, x.step, x.total, x.rollback),
            (&y.stage, y.step, y.total, y.rollback)
        );
    }
}

/// The oracle term (`weights.oracle`): a capture whose training frames have no ground
/// truth is refused by frame; on the true template the carried truth is each frame's
/// ground-truth mesh itself; the logged term is the mean squared vertex distance in cm²
/// of what the networks pose; and training on it alone lowers it.
#[test]
fn oracle_term_carries_the_truth_and_trains_on_it() {
    let run = tmp("oracle");
    let template = rig(&run);
    let mut config = small_config_with([0, 1, 0, 0, 0]);
    config.weights.oracle = 1.0;
    config.weights.silhouette = 0.0;
    let refused = TrainData::load(capture(), &run, &template, &config)
        .err()
        .expect("the tiny capture's training frames have no truth")
        .to_string();
    assert!(refused.contains("frame 0 has none"), "{refused}");
    // The same capture trained on its test frames, which have ground truth.
    let text = std::fs::read_to_string(capture().join("capture.toml")).unwrap();
    assert!(
        text.contains("train = \"0..8\"\ntest = \"8..12\""),
        "{text}"
    );
    let manifest = capture().join("capture-oracle.toml");
    let oracle_text = text.replace("train = \"0..8\"\ntest = \"8..12\"", "train = \"8..12\"");
    std::fs::write(&manifest, oracle_text).unwrap();
    let data = TrainData::load(&manifest, &run, &template, &config).unwrap();
    let truths: Vec<_> = data
        .train
        .iter()
        .map(|f| vinecs_geometry::read_ply(&data.manifest.truth_file(f.frame).unwrap()).unwrap())
        .collect();
    for (f, gt) in data.train.iter().zip(&truths) {
        let worst = f
            .truth
            .chunks(3)
            .zip(&gt.positions)
            .flat_map(|(a, b)| (0..3).map(move |k| (a[k] - b[k]).abs()))
            .fold(0.0f32, f32::max);
        assert!(
            worst < 1e-6,
            "frame {}: carried truth off by {worst} m",
            f.frame
        );
    }
    // One step at a negligible rate: the logged term is what the saved field poses.
    config.learning_rate = 1e-12;
    train(&data, &config, TrainOptions::new(&run)).unwrap();
    let logged = stage_term(&run, "silhouette", "oracle");
    assert_eq!(logged.len(), 1);
    let field = LearnedField::load(&run).unwrap();
    let (mut sum, mut count) = (0.0f64, 0usize);
    for (f, gt) in data.train.iter().zip(&truths) {
        let posed = posed_by(&field, &data, f);
        for (p, t) in posed.iter().zip(&gt.positions) {
            sum += (0..3)
                .map(|k| ((p[k] - t[k]) as f64 * 100.0).powi(2))
                .sum::<f64>();
            count += 1;
        }
    }
    let expected = sum / count as f64;
    assert!(
        (logged[0] as f64 - expected).abs() < 1e-3 * expected,
        "logged oracle {} cm², posed field {expected} cm²",
        logged[0]
    );
    // Trained on it alone, from the fitted initial weights, the term falls.
    let trained = tmp("oracle-trained");
    rig(&trained);
    let mut config = small_config_with([100, 80, 0, 0, 0]);
    config.weights.oracle = 1.0;
    config.weights.silhouette = 0.0;
    let data = TrainData::load(&manifest, &trained, &template, &config).unwrap();
    train(&data, &config, TrainOptions::new(&trained)).unwrap();
    let o = stage_term(&trained, "silhouette", "oracle");
    eprintln!(
        "oracle {:.4} -> {:.4} cm²",
        window(&o, true),
        window(&o, false)
    );
    assert!(
        window(&o, false) < 0.7 * window(&o, true),
        "oracle {} -> {}",
        window(&o, true),
        window(&o, false)
    );
}

/// `term_gradients`: a step whose gradient norm exceeds the multiple of the running norm
/// logs each term's own gradient norm, those norms bound the step's, and training is the
/// same to the bit as without the diagnostic.
#[test]
fn term_gradients_name_each_terms_norm_on_outlier_steps_and_change_nothing() {
    let plain_config = small_config_with([4, 16, 2, 2, 16]);
    let plain = tmp("terms-plain");
    let data = load(&plain, &plain_config);
    train(&data, &plain_config, TrainOptions::new(&plain)).unwrap();
    let mut config = plain_config.clone();
    config.term_gradients = 1.05;
    let run = tmp("terms-on");
    rig(&run);
    train(&data, &config, TrainOptions::new(&run)).unwrap();
    assert_same_networks(&plain, &run);

    let (a, b) = (read_losses(&plain).unwrap(), read_losses(&run).unwrap());
    assert_eq!(a.len(), b.len());
    let mut fired = BTreeMap::<String, usize>::new();
    let mut ema = 0.0f32;
    for (x, y) in a.iter().zip(&b) {
        assert_eq!((&x.stage, x.step, &x.terms), (&y.stage, y.step, &y.terms));
        assert!(x.term_grad_norms.is_none());
        let norm = y.update.unwrap().grad_norm as f64;
        if y.step == 0 {
            ema = 0.0;
        }
        // The running mean of the stage's earlier norms, as `HostAdam` keeps it.
        let mean = ema as f64 / (1.0 - 0.99f64.powi(y.step as i32));
        let expected = y.step >= 10 && norm > 1.05 * mean;
        ema = (0.99 * ema as f64 + (1.0 - 0.99) * norm) as f32;
        if (norm / (1.05 * mean) - 1.0).abs() < 1e-4 {
            continue;
        }
        assert_eq!(
            y.term_grad_norms.is_some(),
            expected,
            "{} step {}: norm {norm}, running {mean}",
            y.stage,
            y.step
        );
        if let Some(t) = &y.term_grad_norms {
            *fired.entry(y.stage.clone()).or_default() += 1;
            let names: Vec<&String> = y.terms.keys().collect();
            assert_eq!(t.keys().collect::<Vec<_>>(), names);
            assert!(t.values().all(|v| v.is_finite() && *v >= 0.0), "{t:?}");
            // The clipped norm of the sum is at most the sum of the terms' raw norms.
            let sum: f64 = t.values().map(|&v| v as f64).sum();
            assert!(norm <= sum * (1.0 + 1e-4), "{norm} > Σ {sum} ({t:?})");
        }
    }
    assert!(fired.get("silhouette").is_some_and(|&n| n > 0), "{fired:?}");
    assert!(fired.get("refine").is_some_and(|&n| n > 0), "{fired:?}");
    let mut bad = config.clone();
    bad.term_gradients = 0.5;
    let err = train(&data, &bad, TrainOptions::new(&tmp("terms-bad"))).unwrap_err();
    assert!(err.to_string().contains("term_gradients"), "{err}");
}
