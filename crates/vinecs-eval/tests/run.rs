//! Evaluating a synthetic capture (the tiny preset) end to end in the library: the
//! ground truth against itself, static-weight LBS against the ground truth, error
//! maps, reports, tables, and the pieces (frame numbers, IoU, colour ramp, font).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras;
use vinecs_capture::image::{RgbImage, read_rgb};
use vinecs_eval::colormap::{draw_text, luminance, text_width, viridis};
use vinecs_eval::*;
use vinecs_geometry::shapes::{self, icosphere};
use vinecs_skeleton::skeletool::{read_motion, read_skeleton, read_skin};
use vinecs_testkit::scratch;

/// One tiny synthetic capture shared by the tests of this file.
fn capture() -> &'static Path {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let dir = scratch("eval-capture").keep();
        let (options, spec) = vinecs_synth::preset(vinecs_synth::Preset::Tiny, None);
        let character = vinecs_synth::load_character(&spec).unwrap();
        vinecs_synth::generate(&character, &options, &dir, &|_, _| {}).unwrap();
        dir
    })
}

fn quick() -> RunEvalOptions {
    RunEvalOptions {
        settings: EvalSettings {
            samples: 20_000,
            seed: 3,
        },
        ..RunEvalOptions::default()
    }
}

#[test]
fn the_ground_truth_against_itself_scores_zero_with_full_silhouettes() {
    let manifest = Manifest::read(capture()).unwrap();
    let run = scratch("self");
    let gt = capture().join("gt/test");
    let poser = FilePoser::new(&gt).unwrap();
    let report = evaluate_run(&run, &manifest, &poser, Some(&gt), &quick(), &|_, _| {}).unwrap();
    let test = manifest.test.unwrap();
    assert_eq!(report.frames.len(), test.len());
    assert_eq!(report.method, "files");
    for f in &report.frames {
        assert!(f.metrics.chamfer_cm < 1e-3, "{f:?}");
        assert!(f.vertex_m2s_cm < 1e-4);
        // Masks are the GT rendered (no mask noise in the tiny preset): IoU ≈ 1.
        assert!(f.iou.unwrap() > 0.97, "{f:?}");
        assert_eq!(
            f.iou_views.len(),
            read_cameras(&manifest.cameras).unwrap().len()
        );
    }
    report.write(&run).unwrap();
    let json: serde_json::Value =
        serde_json::from_slice(&std::fs::read(run.join("eval/metrics.json")).unwrap()).unwrap();
    assert_eq!(json["format"], "vinecs-eval");
    assert_eq!(json["settings"]["samples"], 20_000);
    assert!(json["frames"][0]["chamfer_cm"].as_f64().unwrap() < 1e-3);
    let md = std::fs::read_to_string(run.join("eval/metrics.md")).unwrap();
    assert!(md.contains("| **mean** |"), "{md}");
}

#[test]
fn the_train_split_evaluates_the_training_frames_and_says_so() {
    let manifest = Manifest::read(capture()).unwrap();
    let test = manifest.test.unwrap();
    let gt = capture().join("gt/test");
    let poser = FilePoser::new(&gt).unwrap();
    let run = scratch("split");
    let train = RunEvalOptions {
        iou_views: IouViews::None,
        split: Split::Train,
        ..quick()
    };
    // The synthetic capture has ground truth for its test frames only.
    let err = evaluate_run(&run, &manifest, &poser, None, &train, &|_, _| {}).unwrap_err();
    assert!(err.to_string().contains("for any train frame"), "{err}");
    // With the test range declared as training frames, the train split scores exactly
    // what the test split scores on the original manifest, and its report says which.
    let mut swapped = manifest.clone();
    swapped.train = test;
    swapped.test = None;
    let as_train = evaluate_run(&run, &swapped, &poser, None, &train, &|_, _| {}).unwrap();
    let as_test = RunEvalOptions {
        split: Split::Test,
        ..train.clone()
    };
    let reference = evaluate_run(&run, &manifest, &poser, None, &as_test, &|_, _| {}).unwrap();
    assert_eq!(as_train.split, Split::Train);
    assert_eq!(reference.split, Split::Test);
    assert_eq!(as_train.frames.len(), test.len());
    assert_eq!(as_train.mean.chamfer_cm, reference.mean.chamfer_cm);
    assert!(as_train.to_markdown().contains("; train frames;"));
    // Without a test range, the test split is refused with the manifest named.
    let err = evaluate_run(&run, &swapped, &poser, None, &as_test, &|_, _| {}).unwrap_err();
    assert!(err.to_string().contains("has no test frames"), "{err}");
    // Reports written before the split existed read as the test split.
    let mut json: serde_json::Value = serde_json::to_value(&reference).unwrap();
    json.as_object_mut().unwrap().remove("split");
    let old: EvalReport = serde_json::from_value(json).unwrap();
    assert_eq!(old.split, Split::Test);
}

#[test]
fn static_weights_lbs_is_close_to_the_ground_truth_and_error_maps_are_drawn() {
    let manifest = Manifest::read(capture()).unwrap();
    let skeleton = read_skeleton(&manifest.skeleton).unwrap();
    let motion = read_motion(&manifest.motion).unwrap();
    let skin = read_skin(&capture().join("gt/weights.skin"), &skeleton).unwrap();
    let template = read_mesh(&capture().join("gt/template.ply")).unwrap();
    let canonical = motion.frame(manifest.canonical_frame).to_vec();
    let poser = LbsPoser::new(
        template,
        skin.weights,
        skeleton,
        motion,
        canonical,
        "gt-weights",
    )
    .unwrap();
    let run = scratch("lbs");
    let options = RunEvalOptions {
        error_maps: Some(ErrorMapOptions {
            frames: 2,
            views: 2,
            ..ErrorMapOptions::default()
        }),
        ..quick()
    };
    let report = evaluate_run(&run, &manifest, &poser, None, &options, &|_, _| {}).unwrap();
    assert_eq!(report.method, "gt-weights");
    // GT = LBS + correctives (mean 1.1 mm from LBS): a few millimetres at most.
    assert!(
        report.mean.chamfer_cm > 0.0 && report.mean.chamfer_cm < 1.0,
        "{:?}",
        report.mean
    );
    assert!(report.mean_iou.unwrap() > 0.9);
    assert_eq!(report.error_maps.len(), 4);
    let cam = &read_cameras(&manifest.cameras).unwrap()[0];
    for rel in &report.error_maps {
        let image = read_rgb(&run.join("eval").join(rel)).unwrap();
        // Rendered at an integer multiple of the camera reaching 480 px, plus a legend panel.
        assert!(image.height >= 480 && image.height.is_multiple_of(cam.height));
        assert!(image.width > image.height * cam.width / cam.height);
        let ramp = (0..image.pixels.len())
            .filter(|&i| image.pixels[i] != [1.0; 3] && image.pixels[i] != [0.0; 3])
            .count();
        assert!(ramp > 1000, "{rel}: the mesh and the bar are drawn");
    }
    let max = report.error_map_max_cm.unwrap();
    assert!([1.0, 2.0, 2.5, 5.0].iter().any(|m| {
        let p = 10f32.powf(max.log10().floor());
        (max / p - m).abs() < 1e-4
    }));
    let mut table = QualityTable::new();
    table.push(report.quality_row("GT weights"));
    assert!(table.to_markdown().contains("| GT weights |"));
}

#[test]
fn missing_test_frames_and_wrong_sizes_are_reported_not_panicked() {
    let manifest = Manifest::read(capture()).unwrap();
    let test = manifest.test.unwrap();
    let run = scratch("missing");
    // Only one ground-truth frame: the others are skipped and listed.
    let gt = run.join("scans");
    std::fs::create_dir_all(&gt).unwrap();
    std::fs::copy(
        capture().join(format!("gt/test/frame_{:04}.ply", test.start)),
        gt.join(format!("scan_{}.ply", test.start)),
    )
    .unwrap();
    let options = RunEvalOptions {
        gt: Some(gt.clone()),
        iou_views: IouViews::None,
        ..quick()
    };
    let poser = FilePoser::new(&capture().join("gt/test")).unwrap();
    let report = evaluate_run(&run, &manifest, &poser, None, &options, &|_, _| {}).unwrap();
    assert_eq!(report.frames.len(), 1);
    assert_eq!(report.skipped_frames.len(), test.len() - 1);
    assert!(report.mean_iou.is_none());
    // Posed folder lacking a frame: an error naming the folder and frame.
    let empty = FilePoser::new(&gt).unwrap();
    let full = RunEvalOptions {
        iou_views: IouViews::None,
        ..quick()
    };
    let err = evaluate_run(&run, &manifest, &empty, None, &full, &|_, _| {}).unwrap_err();
    assert!(
        err.to_string()
            .contains(&format!("frame {}", test.start + 1)),
        "{err}"
    );
    // Unknown camera.
    let named = RunEvalOptions {
        iou_views: IouViews::Named(vec!["nope".into()]),
        ..quick()
    };
    assert!(evaluate_run(&run, &manifest, &poser, None, &named, &|_, _| {}).is_err());
    // Weights that do not fit the template.
    let skeleton = read_skeleton(&manifest.skeleton).unwrap();
    let motion = read_motion(&manifest.motion).unwrap();
    let canonical = motion.frame(0).to_vec();
    let weights = vinecs_skeleton::SkinWeights::from_lists(&[vec![(0, 1.0)]]);
    assert!(LbsPoser::new(icosphere(1), weights, skeleton, motion, canonical, "x").is_err());
    // Initial weights without a rig.
    assert!(LbsPoser::initial_weights(&run, &manifest).is_err());
}

/// The ground truth with the vertices of one label moved by `shift` (m), and, when
/// `reorder`, its first two triangles swapped (the same surface, another topology).
struct ShiftedTruth {
    files: FilePoser,
    labels: Vec<u8>,
    moved: u8,
    shift: [f32; 3],
    reorder: bool,
}

impl Poser for ShiftedTruth {
    fn method(&self) -> String {
        "shifted".into()
    }

    fn pose(&self, frames: &[usize]) -> Result<Vec<vinecs_geometry::Mesh>, EvalError> {
        let mut meshes = self.files.pose(frames)?;
        for m in &mut meshes {
            for (p, &l) in m.positions.iter_mut().zip(&self.labels) {
                if l == self.moved {
                    for k in 0..3 {
                        p[k] += self.shift[k];
                    }
                }
            }
            if self.reorder {
                m.triangles.swap(0, 1);
            }
        }
        Ok(meshes)
    }
}

#[test]
fn parts_report_each_labels_vertex_error_and_the_same_vertex_distance() {
    let manifest = Manifest::read(capture()).unwrap();
    let labels = vinecs_rig::read_labels_txt(&capture().join("gt/labels.txt")).unwrap();
    let moved = labels[0];
    let count = labels.iter().filter(|&&l| l == moved).count();
    let run = scratch("parts");
    let options = RunEvalOptions {
        iou_views: IouViews::None,
        part_labels: Some(labels.clone()),
        ..quick()
    };
    let mut poser = ShiftedTruth {
        files: FilePoser::new(&capture().join("gt/test")).unwrap(),
        labels: labels.clone(),
        moved,
        shift: [0.006, 0.0, 0.008], // 1 cm
        reorder: false,
    };
    let report = evaluate_run(&run, &manifest, &poser, None, &options, &|_, _| {}).unwrap();
    assert_eq!(
        report.parts.iter().map(|p| p.vertices).sum::<usize>(),
        labels.len()
    );
    for p in &report.parts {
        let c = p.correspondence_cm.unwrap();
        if p.label == moved {
            assert_eq!(p.vertices, count);
            assert!((c - 1.0).abs() < 1e-4, "{p:?}");
            // Moved off the surface by at most the shift, and not along it entirely.
            assert!(
                p.vertex_m2s_cm > 0.05 && p.vertex_m2s_cm <= 1.0 + 1e-4,
                "{p:?}"
            );
        } else {
            assert!(c < 1e-6 && p.vertex_m2s_cm < 1e-4, "{p:?}");
        }
    }
    let expected = count as f64 / labels.len() as f64;
    assert!((report.mean_correspondence_cm.unwrap() - expected).abs() < 1e-4);
    let md = report.to_markdown();
    assert!(md.contains("| Part | Vertices |"), "{md}");
    // Another topology: no same-vertex distance, the surface metrics remain.
    poser.reorder = true;
    let report = evaluate_run(&run, &manifest, &poser, None, &options, &|_, _| {}).unwrap();
    assert!(report.mean_correspondence_cm.is_none());
    assert!(report.parts.iter().all(|p| p.correspondence_cm.is_none()));
    // Labels for another vertex count are refused.
    let wrong = RunEvalOptions {
        part_labels: Some(labels[1..].to_vec()),
        ..options
    };
    let err = evaluate_run(&run, &manifest, &poser, None, &wrong, &|_, _| {}).unwrap_err();
    assert!(err.to_string().contains("part labels"), "{err}");
}

#[test]
fn frame_numbers_come_from_the_last_digits_of_the_name() {
    assert_eq!(frame_number(Path::new("gt/frame_0012.ply")), Some(12));
    assert_eq!(frame_number(Path::new("scan-3_000041.obj")), Some(41));
    assert_eq!(frame_number(Path::new("7.ply")), Some(7));
    assert_eq!(frame_number(Path::new("mesh.ply")), None);
    let dir = scratch("names");
    for n in ["a_1.ply", "a_2.OBJ", "notes.txt", "b.ply"] {
        std::fs::write(dir.join(n), b"").unwrap();
    }
    let m = meshes_by_frame(&dir).unwrap();
    assert_eq!(m.keys().copied().collect::<Vec<_>>(), vec![1, 2]);
    std::fs::write(dir.join("c_0002.ply"), b"").unwrap();
    assert!(
        meshes_by_frame(&dir)
            .unwrap_err()
            .to_string()
            .contains("both name frame 2")
    );
}

#[test]
fn silhouette_iou_is_one_for_the_mesh_itself_and_drops_when_it_moves() {
    use glam::DVec3;
    let sphere = shapes::displaced(&icosphere(3), |p| p * 0.5);
    let cam = vinecs_capture::Camera::look_at(
        "c",
        64,
        48,
        1.0,
        DVec3::new(0.0, 0.0, 3.0),
        DVec3::ZERO,
        DVec3::Y,
    );
    let mask = coverage(&cam, &sphere);
    assert!(mask.count() > 100);
    assert_eq!(silhouette_iou(&cam, &sphere, &mask).unwrap(), 1.0);
    let moved = shapes::displaced(&sphere, |p| p + glam::Vec3::new(0.2, 0.0, 0.0));
    let iou = silhouette_iou(&cam, &moved, &mask).unwrap();
    assert!(iou > 0.3 && iou < 0.9, "{iou}");
    // A mask at half resolution is compared against a render at its size.
    let half = coverage(&cam.resized(32, 24), &sphere);
    assert!(silhouette_iou(&cam, &sphere, &half).unwrap() == 1.0);
}

#[test]
fn the_error_ramp_brightens_monotonically_and_clamps() {
    let mut last = -1.0;
    for i in 0..=1000 {
        let l = luminance(viridis(i as f32 / 1000.0));
        assert!(l > last, "luminance falls at {i}");
        last = l;
    }
    assert_eq!(viridis(-1.0), viridis(0.0));
    assert_eq!(viridis(7.0), viridis(1.0));
    assert_eq!(viridis(f32::NAN), viridis(1.0));
    let c = error_colors(&[0.0, 1.0, 2.0, 5.0, f32::INFINITY], 2.0);
    assert!(luminance(c[0]) < luminance(c[1]) && luminance(c[1]) < luminance(c[2]));
    assert_eq!(c[2], c[3]);
    assert_eq!(c[3], c[4]);
    assert_eq!(nice_max(0.37), 0.5);
    assert_eq!(nice_max(2.2), 2.5);
    assert_eq!(nice_max(3.0), 5.0);
    assert_eq!(nice_max(7.0), 10.0);
    assert_eq!(nice_max(2.0), 2.0);
    assert_eq!(nice_max(0.0), 1.0);
}

#[test]
fn the_digit_font_draws_distinct_glyphs_at_any_scale() {
    let draw = |s: &str, scale: u32| {
        let mut img = RgbImage::new(80, 20, [1.0; 3]);
        draw_text(&mut img, 1, 1, s, scale, [0.0; 3]);
        img
    };
    let glyphs: Vec<RgbImage> = "0123456789.cm-"
        .chars()
        .map(|c| draw(&c.to_string(), 2))
        .collect();
    for i in 0..glyphs.len() {
        assert!(glyphs[i].pixels.contains(&[0.0; 3]));
        for j in 0..i {
            assert_ne!(glyphs[i], glyphs[j], "glyphs {i} and {j} look alike");
        }
    }
    let one = draw("8", 1)
        .pixels
        .iter()
        .filter(|p| **p == [0.0; 3])
        .count();
    let two = draw("8", 2)
        .pixels
        .iter()
        .filter(|p| **p == [0.0; 3])
        .count();
    assert_eq!(two, 4 * one);
    assert_eq!(text_width("1.25", 2), (4 * 6 - 1) * 2);
    // Clipped at the border, unknown characters blank.
    let mut img = RgbImage::new(4, 4, [1.0; 3]);
    draw_text(&mut img, -3, -3, "8?8", 3, [0.0; 3]);
}

/// The expected order is checked between the rows present, each against the next one
/// (a missing row is skipped), and a reversed link is named with its values.
#[test]
fn quality_tables_check_the_expected_order_link_by_link() {
    let row = |name: &str, chamfer_cm: f64| QualityRow {
        name: name.into(),
        chamfer_cm,
        m2s_cm: chamfer_cm / 2.0,
        s2m_cm: chamfer_cm / 2.0,
        seconds: None,
    };
    // default-cmu's seed-0 Table 3 at `medium` (docs/benchmarks.md, ninth part).
    let mut t = QualityTable::new();
    for (n, c) in [
        ("initial", 1.226),
        ("static", 0.823),
        ("ours", 0.739),
        ("no_rendering", 0.855),
        ("displacement", 0.9),
    ] {
        t.push(row(n, c));
    }
    assert!(t.order_links().is_empty(), "no order set, no links");
    assert!(!t.to_markdown().contains("Expected order"));
    t.expected_order = ["initial", "static", "no_rendering", "albedo_only", "ours"]
        .map(String::from)
        .to_vec();
    let links = t.order_links();
    let pairs: Vec<(&str, &str, bool)> = links
        .iter()
        .map(|l| (l.above.as_str(), l.below.as_str(), l.holds))
        .collect();
    assert_eq!(
        pairs,
        [
            ("initial", "static", true),
            ("static", "no_rendering", false),
            ("no_rendering", "ours", true),
        ]
    );
    assert_eq!(
        (links[1].above_chamfer_cm, links[1].below_chamfer_cm),
        (0.823, 0.855)
    );
    let md = t.to_markdown();
    assert!(
        md.contains("initial > static > no_rendering > albedo_only > ours. 2 of 3 links hold; reversed: static 0.823 ≤ no_rendering 0.855."),
        "{md}"
    );
    let json = t.to_json();
    let back: Vec<OrderLink> = serde_json::from_value(json["order"].clone()).unwrap();
    assert_eq!(back, links);
    // A tie is no improvement; with it mended every link holds.
    t.rows[3].chamfer_cm = 0.823;
    assert!(!t.order_links()[1].holds);
    t.rows[3].chamfer_cm = 0.8;
    assert!(t.order_links().iter().all(|l| l.holds));
    assert!(t.to_markdown().contains("Every link holds (3 of 3)."));
}

/// Tables over seeds: the mean of the rows every seed has, the spread, the comparison with
/// reference rows, and the order on the mean and on each seed (anny_cmu0101's Table 3 at
/// `medium`, docs/benchmarks.md, eleventh part).
#[test]
fn seed_tables_average_the_rows_every_seed_has_and_check_the_order_on_each() {
    let table = |rows: &[(&str, f64)]| QualityTable {
        rows: rows
            .iter()
            .map(|&(n, c)| QualityRow {
                name: n.into(),
                chamfer_cm: c,
                m2s_cm: c * 0.4,
                s2m_cm: c * 0.6,
                seconds: Some(10.0 * c),
            })
            .collect(),
        expected_order: ["initial", "static", "no_rendering", "albedo_only", "ours"]
            .map(String::from)
            .to_vec(),
    };
    let seeds = SeedTables {
        seeds: vec![0, 1],
        tables: vec![
            table(&[
                ("initial", 1.951),
                ("static", 1.065),
                ("no_rendering", 1.163),
                ("albedo_only", 1.099),
                ("ours", 1.098),
                ("displacement", 1.5),
            ]),
            table(&[
                ("initial", 1.951),
                ("static", 1.081),
                ("no_rendering", 1.218),
                ("albedo_only", 1.072),
                ("ours", 1.023),
            ]),
        ],
        compare_to: vec!["initial".into(), "static".into()],
    };
    let mean = seeds.mean();
    let names: Vec<&str> = mean.rows.iter().map(|r| r.name.as_str()).collect();
    assert_eq!(
        names,
        ["initial", "static", "no_rendering", "albedo_only", "ours"],
        "a row one seed lacks has no mean"
    );
    let ours = &mean.rows[4];
    assert!((ours.chamfer_cm - 1.0605).abs() < 1e-12, "{ours:?}");
    assert!((ours.m2s_cm - 0.4242).abs() < 1e-12 && (ours.s2m_cm - 0.6363).abs() < 1e-12);
    assert!((ours.seconds.unwrap() - 10.605).abs() < 1e-9);
    let links: Vec<bool> = mean.order_links().iter().map(|l| l.holds).collect();
    assert_eq!(links, [true, false, true, true]);

    let json = seeds.to_json();
    assert_eq!(json["format"], "vinecs-quality-seeds");
    assert_eq!(json["seeds"], serde_json::json!([0, 1]));
    let row = |name: &str| {
        json["rows"]
            .as_array()
            .unwrap()
            .iter()
            .find(|r| r["name"] == name)
            .unwrap()
            .clone()
    };
    let ours = row("ours");
    assert_eq!(ours["chamfer_cm"], serde_json::json!([1.098, 1.023]));
    assert!((ours["spread_cm"].as_f64().unwrap() - 0.075).abs() < 1e-12);
    let vs_static = ours["vs"]["static"].as_f64().unwrap();
    assert!(
        (vs_static - 100.0 * (1.0605 / 1.073 - 1.0)).abs() < 1e-9,
        "{ours}"
    );
    assert!(
        row("static")["vs"].get("static").is_none(),
        "no row against itself"
    );
    let displacement = row("displacement");
    assert_eq!(displacement["chamfer_cm"], serde_json::json!([1.5, null]));
    assert!(displacement.get("spread_cm").is_none() && displacement.get("vs").is_none());
    assert_eq!(json["mean"]["rows"].as_array().unwrap().len(), 5);
    assert_eq!(json["per_seed"].as_array().unwrap().len(), 2);

    let md = seeds.to_markdown();
    assert!(
        md.starts_with("| Method | seed 0 | seed 1 | mean Chamfer ↓ | M2S ↓ | S2M ↓ | spread | vs initial | vs static |\n| --- | ---: | ---: | ---: | ---: | ---: | ---: | ---: | ---: |\n"),
        "{md}"
    );
    assert!(
        md.contains("| ours | 1.098 | 1.023 | **1.060** | **0.424** | **0.636** | 0.075 | -45.6 % | -1.2 % |"),
        "{md}"
    );
    assert!(
        md.contains("| displacement | 1.500 | – | – | – | – | – | | |"),
        "{md}"
    );
    assert!(
        md.contains(
            "- On the mean: 3 of 4 links hold; reversed: static 1.073 ≤ no_rendering 1.191."
        ),
        "{md}"
    );
    assert!(
        md.contains("- Seed 0: 3 of 4 links hold; reversed: static 1.065 ≤ no_rendering 1.163."),
        "{md}"
    );
    assert!(
        md.contains("- Seed 1: 3 of 4 links hold; reversed: static 1.081 ≤ no_rendering 1.218."),
        "{md}"
    );
}

#[test]
fn quality_tables_bold_the_best_and_round_trip_through_json() {
    let mut t = QualityTable::new();
    t.push(QualityRow {
        name: "Initial weights".into(),
        chamfer_cm: 3.7606,
        m2s_cm: 2.162,
        s2m_cm: 1.5985,
        seconds: None,
    });
    t.push(QualityRow {
        name: "Ours".into(),
        chamfer_cm: 3.034,
        m2s_cm: 1.746,
        s2m_cm: 1.288,
        seconds: Some(1234.5),
    });
    let md = t.to_markdown();
    assert!(
        md.starts_with("| Method | Chamfer ↓ | M2S ↓ | S2M ↓ | Time (s) |"),
        "{md}"
    );
    assert!(
        md.contains("| Initial weights | 3.761 | 2.162 | 1.599 | – |"),
        "{md}"
    );
    assert!(
        md.contains("| Ours | **3.034** | **1.746** | **1.288** | 1234.50 |"),
        "{md}"
    );
    let json = t.to_json();
    assert_eq!(json["units"], "cm");
    let back: Vec<QualityRow> = serde_json::from_value(json["rows"].clone()).unwrap();
    assert_eq!(back, t.rows);
    let dir = scratch("table");
    t.write(&dir.join("quality")).unwrap();
    assert!(dir.join("quality.json").is_file() && dir.join("quality.md").is_file());
}
