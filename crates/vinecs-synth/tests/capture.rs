//! The synthetic capture generator on the `tiny` preset: the capture validates and reads
//! back, masks are the GT mesh's projection, the GT deformation differs from LBS by
//! measurable amounts, and a seed decides everything.

use glam::DVec3;
use std::path::{Path, PathBuf};
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras_json;
use vinecs_capture::image::{read_coverage, read_mask};
use vinecs_geometry::Mesh;
use vinecs_raster::{coverage, rasterize};
use vinecs_skeleton::skeletool::{read_motion, read_skeleton, read_skin};
use vinecs_skeleton::{Dof, Joint, JointKind, Skeleton, SkinWeights};
use vinecs_synth::MotionSpec;
use vinecs_synth::deform::{CorrectiveOptions, Deformation, Deformer, difference};
use vinecs_synth::{
    CharacterSpec, Preset, Skirt, SynthCharacter, SynthOptions, contact_sheet, generate,
    load_character, preset,
};

// ------------------------------------------------------------------ a test figure

struct Builder {
    joints: Vec<Joint>,
    dofs: Vec<Dof>,
}

impl Builder {
    fn joint(
        &mut self,
        name: &str,
        kind: JointKind,
        parent: Option<usize>,
        offset: [f64; 3],
        axis: DVec3,
        dof: Option<(f64, f64)>,
    ) -> usize {
        self.joints.push(Joint {
            name: name.into(),
            kind,
            parent,
            offset: DVec3::from(offset),
            axis,
            scale: 1.0,
        });
        let j = self.joints.len() - 1;
        if let Some(lim) = dof {
            self.dofs.push(Dof {
                name: name.into(),
                limits: (lim.0 < lim.1).then_some(lim),
                targets: vec![(j, 1.0)],
            });
        }
        j
    }
    /// A three-DOF ball joint (x, y, z chain); returns the last joint.
    fn ball(&mut self, name: &str, parent: usize, offset: [f64; 3], lim: [(f64, f64); 3]) -> usize {
        let a = self.joint(
            &format!("{name}rx"),
            JointKind::Revolute,
            Some(parent),
            offset,
            DVec3::X,
            Some(lim[0]),
        );
        let b = self.joint(
            &format!("{name}ry"),
            JointKind::Revolute,
            Some(a),
            [0.0; 3],
            DVec3::Y,
            Some(lim[1]),
        );
        self.joint(
            &format!("{name}rz"),
            JointKind::Revolute,
            Some(b),
            [0.0; 3],
            DVec3::Z,
            Some(lim[2]),
        )
    }
}

/// A tube of `rings` rings of `k` vertices from `a` to `b`, closed by two poles.
/// `weight(t)` gives the (joint, weight) list at parameter t along the tube.
#[allow(clippy::too_many_arguments)]
fn tube(
    mesh: &mut Mesh,
    colors: &mut Vec<[f32; 3]>,
    weights: &mut Vec<Vec<(u32, f32)>>,
    labels: &mut Vec<u8>,
    a: DVec3,
    b: DVec3,
    radius: (f64, f64),
    rings: usize,
    k: usize,
    color: [f32; 3],
    label: u8,
    weight: &dyn Fn(f64) -> Vec<(u32, f32)>,
) -> std::ops::Range<usize> {
    let axis = (b - a).normalize();
    let helper = if axis.y.abs() > 0.9 {
        DVec3::X
    } else {
        DVec3::Y
    };
    let u = axis.cross(helper).normalize();
    let v = axis.cross(u);
    let start = mesh.positions.len();
    let mut push = |p: DVec3, t: f64, mesh: &mut Mesh| {
        mesh.positions.push(p.as_vec3().to_array());
        colors.push(color);
        weights.push(weight(t));
        labels.push(label);
    };
    let len = (b - a).length();
    let cap = 0.6 * radius.0.min(radius.1);
    push(a - axis * cap, 0.0, mesh);
    for r in 0..rings {
        let t = r as f64 / (rings - 1) as f64;
        let rad = radius.0 + (radius.1 - radius.0) * t;
        for i in 0..k {
            let ang = std::f64::consts::TAU * i as f64 / k as f64;
            let p = a + axis * (t * len) + (u * ang.cos() + v * ang.sin()) * rad;
            push(p, t, mesh);
        }
    }
    push(b + axis * cap, 1.0, mesh);
    let ring = |r: usize, i: usize| (start + 1 + r * k + i % k) as u32;
    let (s, e) = (start as u32, (mesh.positions.len() - 1) as u32);
    for i in 0..k {
        mesh.triangles.push([s, ring(0, i + 1), ring(0, i)]);
        for r in 0..rings - 1 {
            mesh.triangles
                .push([ring(r, i), ring(r, i + 1), ring(r + 1, i + 1)]);
            mesh.triangles
                .push([ring(r, i), ring(r + 1, i + 1), ring(r + 1, i)]);
        }
        mesh.triangles
            .push([e, ring(rings - 1, i), ring(rings - 1, i + 1)]);
    }
    start..mesh.positions.len()
}

/// A capsule-limbed figure (~700 vertices), facing +z, optionally with a skirt.
fn figure(with_skirt: bool) -> SynthCharacter {
    let mut s = Builder {
        joints: Vec::new(),
        dofs: Vec::new(),
    };
    let pr = JointKind::Prismatic;
    let rv = JointKind::Revolute;
    let tx = s.joint(
        "RootTx",
        pr,
        None,
        [0.0, 0.95, 0.0],
        DVec3::X,
        Some((0.0, 0.0)),
    );
    let ty = s.joint("RootTy", pr, Some(tx), [0.0; 3], DVec3::Y, Some((0.0, 0.0)));
    let tz = s.joint("RootTz", pr, Some(ty), [0.0; 3], DVec3::Z, Some((0.0, 0.0)));
    let root = s.joint(
        "Root_ry",
        rv,
        Some(tz),
        [0.0; 3],
        DVec3::Y,
        Some((0.0, 0.0)),
    );
    let sx = s.joint(
        "Spine_rx",
        rv,
        Some(root),
        [0.0, 0.15, 0.0],
        DVec3::X,
        Some((-0.3, 0.6)),
    );
    let spine = s.joint(
        "Spine_ry",
        rv,
        Some(sx),
        [0.0; 3],
        DVec3::Y,
        Some((-0.6, 0.6)),
    );
    let head = s.joint("Head", rv, Some(spine), [0.0, 0.55, 0.0], DVec3::Y, None);
    let arm = |s: &mut Builder, side: f64, n: &str| {
        let sh = s.ball(
            &format!("{n}Shoulder_"),
            spine,
            [0.2 * side, 0.27, 0.0],
            [(-1.4, 1.4), (-1.2, 1.2), (-1.3, 1.3)],
        );
        let el = s.joint(
            &format!("{n}Elbow"),
            rv,
            Some(sh),
            [0.28 * side, 0.0, 0.0],
            DVec3::Y * -side,
            Some((0.0, 2.4)),
        );
        let wr = s.joint(
            &format!("{n}Wrist"),
            rv,
            Some(el),
            [0.26 * side, 0.0, 0.0],
            DVec3::Z,
            None,
        );
        (sh, el, wr)
    };
    let (ls, le, lw) = arm(&mut s, 1.0, "L");
    let (rs, re, rw) = arm(&mut s, -1.0, "R");
    let leg = |s: &mut Builder, side: f64, n: &str| {
        let hp = s.ball(
            &format!("{n}Hip_"),
            root,
            [0.1 * side, -0.06, 0.0],
            [(-1.6, 0.6), (-0.5, 0.5), (-0.6, 0.6)],
        );
        let kn = s.joint(
            &format!("{n}Knee"),
            rv,
            Some(hp),
            [0.0, -0.42, 0.0],
            DVec3::X,
            Some((0.0, 2.4)),
        );
        let an = s.joint(
            &format!("{n}Ankle"),
            rv,
            Some(kn),
            [0.0, -0.41, 0.0],
            DVec3::X,
            None,
        );
        (hp, kn, an)
    };
    let (lh, lk, la) = leg(&mut s, 1.0, "L");
    let (rh, rk, ra) = leg(&mut s, -1.0, "R");
    let skeleton = Skeleton::new(s.joints, s.dofs, Vec::new(), Vec::new()).unwrap();
    let canonical = skeleton.zero_pose();
    let pos = skeleton.joint_positions(&canonical).unwrap();
    let mut mesh = Mesh::new(Vec::new(), Vec::new());
    let (mut colors, mut weights, mut labels) = (Vec::new(), Vec::new(), Vec::new());
    let j = |x: usize| x as u32;
    // Weight along a bone: `own`, blending into `prev` near the start and `next` near the end.
    let seg = |prev: usize, own: usize, next: Option<usize>| {
        move |t: f64| -> Vec<(u32, f32)> {
            let a = (0.5 * (1.0 - t / 0.25)).max(0.0) as f32;
            let c = next.map_or(0.0, |_| (0.5 * (t - 0.75) / 0.25).max(0.0) as f32);
            let mut w = vec![(j(own), 1.0 - a - c)];
            if a > 0.0 {
                w.push((j(prev), a));
            }
            if let Some(n) = next
                && c > 0.0
            {
                w.push((j(n), c));
            }
            w
        }
    };
    let skin = [0.85f32, 0.66, 0.55];
    let shirt = [0.2f32, 0.45, 0.75];
    let pants = [0.35f32, 0.3, 0.25];
    let torso_w = move |t: f64| {
        let w = (t * t * (3.0 - 2.0 * t)) as f32;
        vec![(j(root), 1.0 - w), (j(spine), w)]
    };
    let p = |k: usize| pos[k];
    tube(
        &mut mesh,
        &mut colors,
        &mut weights,
        &mut labels,
        p(root) - DVec3::Y * 0.08,
        p(spine) + DVec3::Y * 0.3,
        (0.15, 0.17),
        6,
        14,
        shirt,
        5,
        &torso_w,
    );
    tube(
        &mut mesh,
        &mut colors,
        &mut weights,
        &mut labels,
        p(head) - DVec3::Y * 0.08,
        p(head) + DVec3::Y * 0.16,
        (0.08, 0.09),
        4,
        12,
        skin,
        13,
        &|_| vec![(j(spine), 1.0)],
    );
    for (sh, el, wr, lab) in [(ls, le, lw, 14u8), (rs, re, rw, 15u8)] {
        tube(
            &mut mesh,
            &mut colors,
            &mut weights,
            &mut labels,
            p(sh),
            p(el),
            (0.055, 0.045),
            6,
            10,
            shirt,
            5,
            &seg(spine, sh, Some(el)),
        );
        tube(
            &mut mesh,
            &mut colors,
            &mut weights,
            &mut labels,
            p(el),
            p(wr) + (p(wr) - p(el)).normalize() * 0.08,
            (0.045, 0.035),
            6,
            10,
            skin,
            lab,
            &seg(sh, el, None),
        );
    }
    for (hp, kn, an, lab) in [(lh, lk, la, 18u8), (rh, rk, ra, 19u8)] {
        tube(
            &mut mesh,
            &mut colors,
            &mut weights,
            &mut labels,
            p(hp),
            p(kn),
            (0.075, 0.055),
            6,
            10,
            pants,
            9,
            &seg(root, hp, Some(kn)),
        );
        tube(
            &mut mesh,
            &mut colors,
            &mut weights,
            &mut labels,
            p(kn),
            p(an),
            (0.055, 0.04),
            6,
            10,
            pants,
            9,
            &seg(hp, kn, None),
        );
        tube(
            &mut mesh,
            &mut colors,
            &mut weights,
            &mut labels,
            p(an),
            p(an) + DVec3::new(0.0, -0.02, 0.14),
            (0.04, 0.035),
            3,
            8,
            [0.1, 0.1, 0.1],
            lab,
            &|_| vec![(j(kn), 1.0)],
        );
    }
    let mut skirt = None;
    if with_skirt {
        let r = tube(
            &mut mesh,
            &mut colors,
            &mut weights,
            &mut labels,
            p(root) + DVec3::Y * 0.02,
            p(root) - DVec3::Y * 0.45,
            (0.17, 0.32),
            6,
            18,
            [0.7, 0.2, 0.3],
            12,
            &|_| vec![(j(root), 1.0)],
        );
        let mut membership = vec![0.0f32; mesh.positions.len()];
        for v in r {
            membership[v] = 1.0;
        }
        skirt = Some(Skirt {
            membership,
            hip_joint: root,
            leg_joints: [lh, rh],
        });
    }
    mesh.colors = Some(colors);
    SynthCharacter {
        mesh,
        texture: None,
        skeleton,
        weights: SkinWeights::from_lists(&weights),
        canonical_pose: canonical,
        labels,
        skirt,
    }
}

// ------------------------------------------------------------------ helpers

fn tiny() -> SynthOptions {
    preset(Preset::Tiny, None).0
}

/// The tiny preset's procedural character (~800 vertices), or its skirt variant.
fn tiny_character(skirt: bool) -> SynthCharacter {
    let spec = match preset(Preset::Tiny, None).1 {
        CharacterSpec::Procedural {
            target_vertices, ..
        } => CharacterSpec::Procedural {
            skirt,
            target_vertices,
        },
        other => other,
    };
    load_character(&spec).unwrap()
}

/// An empty scratch folder (`vinecs_testkit::scratch`; `generate` replaces empty folders).
fn tmp(name: &str) -> vinecs_testkit::Scratch {
    vinecs_testkit::scratch(&format!("synth-{name}"))
}

fn files(dir: &Path) -> Vec<PathBuf> {
    let mut out = Vec::new();
    let mut stack = vec![dir.to_path_buf()];
    while let Some(d) = stack.pop() {
        for e in std::fs::read_dir(&d).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                stack.push(p);
            } else {
                out.push(p.strip_prefix(dir).unwrap().to_path_buf());
            }
        }
    }
    out.sort();
    out
}

// ------------------------------------------------------------------ tests

#[test]
fn tiny_capture_validates_reads_back_and_masks_are_the_gt_projection() {
    let ch = tiny_character(false);
    let out = tmp("tiny");
    let report = generate(&ch, &tiny(), &out, &|_, _| {}).unwrap();
    assert_eq!(
        (report.views, report.train_frames, report.test_frames),
        (4, 8, 4)
    );

    let m = Manifest::read(&out).unwrap();
    let cameras = read_cameras_json(&m.cameras).unwrap();
    let names: Vec<String> = cameras.iter().map(|c| c.name.clone()).collect();
    let motion = read_motion(&m.motion).unwrap();
    assert_eq!(motion.len(), 12);
    m.validate_files(&names, motion.len()).unwrap();
    assert_eq!(m.train.len(), 8);
    assert_eq!(m.test.unwrap().frames(), 8..12);
    let sk = read_skeleton(&m.skeleton).unwrap();
    assert_eq!(sk.joints.len(), ch.skeleton.joints.len());
    assert_eq!(sk.dofs.len(), ch.skeleton.dofs.len());
    for (a, b) in motion.frame(0).iter().zip(&ch.canonical_pose) {
        assert!((a - b).abs() < 1e-5, "frame 0 is the canonical pose");
    }
    // GT weights sum to one and round-trip through the .skin file.
    assert!(ch.weights.max_sum_error() < 1e-5);
    let skin = read_skin(&out.join("gt/weights.skin"), &sk).unwrap();
    assert!(skin.weights.max_sum_error() < 1e-4);
    let (a, b) = (
        skin.weights.to_dense(sk.joints.len()).unwrap(),
        ch.weights.to_dense(sk.joints.len()).unwrap(),
    );
    assert!(a.iter().zip(&b).all(|(x, y)| (x - y).abs() < 1e-5));
    let labels = std::fs::read_to_string(out.join("gt/labels.txt")).unwrap();
    assert_eq!(labels.lines().count(), ch.mesh.vertex_count());
    let template = vinecs_geometry::read_ply(&out.join("gt/template.ply")).unwrap();
    assert_eq!(template.vertex_count(), ch.mesh.vertex_count());
    assert!(template.colors.is_some());

    // The written mask of every view of a test frame is the GT mesh's coverage by 4×4
    // samples a pixel (to the 8-bit level), and its pixels above one half are the
    // centre-sampled projection but on the edge.
    let mut worst = 1.0f64;
    for f in m.test.unwrap().frames() {
        let gt = vinecs_geometry::read_ply(&out.join(format!("gt/test/frame_{f:04}.ply"))).unwrap();
        for cam in &cameras {
            let r = rasterize(cam, &gt.positions, &gt.triangles);
            let path = m.frame_path(&m.masks, &cam.name, f);
            let written = read_coverage(&path).unwrap();
            let truth = coverage(cam, &gt.positions, &gt.triangles, 4);
            for (a, b) in written.pixels.iter().zip(&truth.pixels) {
                assert!(
                    (a - b).abs() <= 0.5 / 255.0 + 1e-6,
                    "{}: {a} vs {b}",
                    cam.name
                );
            }
            let iou = r.coverage().iou(&read_mask(&path).unwrap());
            worst = worst.min(iou);
            // Framing: nothing touches the image border.
            let cov = r.coverage();
            for x in 0..cov.width {
                assert!(
                    !cov.get(x, 0) && !cov.get(x, cov.height - 1),
                    "{} frame {f} touches the border",
                    cam.name
                );
            }
        }
    }
    // The tiny capture's body is small in its images (a tenth of its pixels lie on the
    // edge), so the half-covered threshold and the pixel centres disagree on some.
    println!("worst IoU of mask and centre-sampled projection over the test frames: {worst:.5}");
    assert!(worst > 0.95, "mask IoU {worst}");
    println!("{}", serde_json::to_string(&report.modes_vs_lbs).unwrap());

    // Re-running into the folder replaces it cleanly.
    generate(&ch, &tiny(), &out, &|_, _| {}).unwrap();
    assert!(!vinecs_synth::capture::partial_path(&out).exists());
    // A folder that is not a capture is refused.
    let other = tmp("not-a-capture");
    std::fs::create_dir_all(&other).unwrap();
    std::fs::write(other.join("precious.txt"), "x").unwrap();
    assert!(generate(&ch, &tiny(), &other, &|_, _| {}).is_err());
    assert!(other.join("precious.txt").exists());
}

#[test]
fn correctives_and_skirt_differ_from_lbs_measurably() {
    let opts = tiny();
    for (name, ch) in [
        ("figure", figure(false)),
        ("figure+skirt", figure(true)),
        ("tiny", tiny_character(false)),
        ("tiny skirt", tiny_character(true)),
    ] {
        let motions = vinecs_synth::capture::build_motions(&ch, &opts).unwrap();
        let frames = motions.train_frames..motions.truth.len();
        let d = vinecs_synth::capture::mode_differences(
            &ch,
            &CorrectiveOptions::default(),
            &motions.truth,
            frames.clone(),
        );
        println!("{name} ({} vertices): {d:?}", ch.mesh.vertex_count());
        let deformer = Deformer::new(&ch, Deformation::Correctives, CorrectiveOptions::default());
        let limbs: Vec<_> = deformer
            .limbs()
            .iter()
            .map(|l| ch.skeleton.joints[l.joint].name.clone())
            .collect();
        println!("{name}: limbs {limbs:?}");

        assert_eq!(d["lbs"].max_mm, 0.0);
        assert!(d["dqs"].mean_mm > 0.1, "DQS differs from LBS");
        let floor = if name.contains("skirt") { 2.0 } else { 0.8 };
        assert!(
            d["correctives"].mean_mm > floor,
            "{name}: correctives vs LBS {:?}",
            d["correctives"]
        );
        assert!(d["correctives"].max_mm > 10.0);
        assert_eq!(limbs.len(), 4, "two elbows, two knees");
        if let Some(skirt) = &ch.skirt {
            // On the skirt alone, the pose-dependent weights move the hem by centimetres.
            let keep: Vec<usize> = (0..ch.mesh.vertex_count())
                .filter(|&v| skirt.membership[v] > 0.5)
                .collect();
            let pick = |m: Vec<[f32; 3]>| keep.iter().map(|&v| m[v]).collect::<Vec<_>>();
            let gt: Vec<_> = frames
                .clone()
                .map(|f| pick(deformer.pose(motions.truth.frame(f))))
                .collect();
            let lbs: Vec<_> = frames
                .clone()
                .map(|f| pick(deformer.lbs(motions.truth.frame(f))))
                .collect();
            let ds = difference(&gt, &lbs);
            println!(
                "{name}: skirt vertices ({}), correctives vs LBS: {ds:?}",
                keep.len()
            );
            assert!(ds.mean_mm > 10.0 && ds.max_mm > 40.0, "{ds:?}");
        }
    }
}

#[test]
fn same_seed_same_files_other_seed_other_motion() {
    let ch = tiny_character(true);
    let mut opts = tiny();
    opts.noise.image_sigma = 0.02;
    opts.noise.mask_radius = 1.5;
    opts.noise.pose_sigma = 0.02;
    let (a, b, c) = (tmp("seed-a"), tmp("seed-b"), tmp("seed-c"));
    generate(&ch, &opts, &a, &|_, _| {}).unwrap();
    generate(&ch, &opts, &b, &|_, _| {}).unwrap();
    let fa = files(&a);
    assert_eq!(fa, files(&b));
    for f in &fa {
        assert!(
            std::fs::read(a.join(f)).unwrap() == std::fs::read(b.join(f)).unwrap(),
            "{} differs",
            f.display()
        );
    }
    opts.seed = 2;
    generate(&ch, &opts, &c, &|_, _| {}).unwrap();
    let (ma, mc) = (
        read_motion(&a.join("motion.motion")).unwrap(),
        read_motion(&c.join("motion.motion")).unwrap(),
    );
    assert_eq!(ma.frame(0), mc.frame(0), "both start at the canonical pose");
    let diff: f64 = ma
        .values
        .iter()
        .zip(&mc.values)
        .map(|(x, y)| (x - y).abs())
        .sum();
    assert!(diff > 1.0, "another seed, another motion");
}

#[test]
fn motion_stays_in_limits_and_bends_strongly() {
    let ch = figure(false);
    let opts = preset(Preset::Default, None).0;
    let m = vinecs_synth::capture::build_motions(&ch, &opts)
        .unwrap()
        .truth;
    let el = ch.skeleton.dof_index("LElbow").unwrap();
    let kn = ch.skeleton.dof_index("RKnee").unwrap();
    let mut max_el: f64 = 0.0;
    let mut max_kn: f64 = 0.0;
    for f in 0..m.len() {
        for (d, dof) in ch.skeleton.dofs.iter().enumerate() {
            if let Some((lo, hi)) = dof.limits {
                let v = m.frame(f)[d];
                assert!(
                    v >= lo - 1e-9 && v <= hi + 1e-9,
                    "{} = {v} outside [{lo}, {hi}]",
                    dof.name
                );
            }
        }
        max_el = max_el.max(m.frame(f)[el]);
        max_kn = max_kn.max(m.frame(f)[kn]);
    }
    assert!(
        max_el > 1.7 && max_kn > 1.7,
        "elbow {max_el}, knee {max_kn}: well past 90°"
    );
    // The root turns and walks.
    let yaw = ch.skeleton.dof_index("Root_ry").unwrap();
    let tx = ch.skeleton.dof_index("RootTx").unwrap();
    let span = |d: usize| {
        let v: Vec<f64> = (0..m.len()).map(|f| m.frame(f)[d]).collect();
        v.iter().cloned().fold(f64::MIN, f64::max) - v.iter().cloned().fold(f64::MAX, f64::min)
    };
    assert!(
        span(yaw) > 1.0 && span(tx) > 0.2,
        "yaw {} tx {}",
        span(yaw),
        span(tx)
    );
}

#[test]
fn contact_sheet_tiles_images() {
    let imgs: Vec<_> = (0..5)
        .map(|k| vinecs_capture::image::Image::new(10, 8, [k as f32 / 5.0; 3]))
        .collect();
    let s = contact_sheet(&imgs, 3);
    assert_eq!((s.width, s.height), (3 * 10 + 4 * 2, 2 * 8 + 3 * 2));
    assert_eq!(s.get(2 + 10 + 2, 2), [0.2; 3]);
}

#[test]
fn more_train_frames_extend_the_motion_and_keep_its_start() {
    let ch = tiny_character(false);
    let opts = tiny();
    let short = vinecs_synth::capture::build_motions(&ch, &opts).unwrap();
    let n = short.train_frames;
    let mut longer_opts = opts.clone();
    longer_opts.train.set_frames(n * 5 + 3);
    let long = vinecs_synth::capture::build_motions(&ch, &longer_opts).unwrap();
    assert_eq!(long.train_frames, n * 5 + 3);
    assert_eq!(long.truth.len(), short.truth.len() + n * 4 + 3);
    for f in 0..n {
        assert_eq!(long.truth.frame(f), short.truth.frame(f), "train frame {f}");
    }
    // The test motion (after the train frames) is unchanged.
    for k in 0..short.truth.len() - n {
        assert_eq!(
            long.truth.frame(long.train_frames + k),
            short.truth.frame(n + k)
        );
    }
}

#[test]
fn file_motions_take_every_stride_th_frame() {
    let ch = tiny_character(false);
    let opts = tiny();
    let source = vinecs_synth::capture::build_motions(&ch, &opts)
        .unwrap()
        .truth;
    let dir = tmp("stride");
    let path = dir.join("source.motion");
    vinecs_skeleton::skeletool::write_motion(&path, &source).unwrap();
    let mut o = opts.clone();
    o.train = MotionSpec::File {
        path: path.clone(),
        start: 1,
        end: 11,
        stride: 4,
    };
    o.test = MotionSpec::File {
        path,
        start: 2,
        end: 9,
        stride: 3,
    };
    assert_eq!((o.train.frames(), o.test.frames()), (3, 3));
    let m = vinecs_synth::capture::build_motions(&ch, &o).unwrap();
    // Training: the canonical pose, then source frames 1, 5, 9; test: 2, 5, 8.
    assert_eq!(m.train_frames, 4);
    assert_eq!(m.truth.len(), 7);
    let close = |a: &[f64], b: &[f64]| a.iter().zip(b).all(|(x, y)| (x - y).abs() < 1e-5);
    for (row, src) in [(1, 1), (2, 5), (3, 9), (4, 2), (5, 5), (6, 8)] {
        assert!(close(m.truth.frame(row), source.frame(src)), "row {row}");
    }
}

// ------------------------------------------------------------------ real motion

/// The three shared clips retargeted onto the procedural skeleton (A-pose rest, single-
/// axis DOFs with anatomical limits): finite poses whose mapped bones point where the
/// clip's bones point.
#[test]
fn shared_clips_retarget_onto_the_procedural_skeleton() {
    use vinecs_skeleton::retarget::{
        RetargetOptions, bone_direction_errors, retarget_bvh, sample_frames,
    };
    let dir = vinecs_testkit::require_data!("motion/cmu_01_01.bvh");
    let dir = dir.parent().unwrap().to_path_buf();
    let target = vinecs_synth::character::procedural_skeleton();
    let rest = target.zero_pose();
    // Mean bound per clip (degrees) over 10 fps samples of the whole clip, within the
    // target's DOF limits (measured 4.7, 6.1, 13.0: the sword arm rises past the
    // shoulder limits) and without them (measured 4.2, 4.5, 3.5: what 1- and 2-DOF
    // joints cannot hold; every 3-DOF joint's bone is exact).
    for (file, limits, bound) in [
        ("cmu_01_01.bvh", true, 6.0),
        ("mocapbank_walk.bvh", true, 7.5),
        ("sword_attack.bvh", true, 15.0),
        ("cmu_01_01.bvh", false, 5.0),
        ("mocapbank_walk.bvh", false, 5.0),
        ("sword_attack.bvh", false, 5.0),
    ] {
        let path = dir.join(file);
        let bvh = vinecs_skeleton::bvh::read_bvh(&path).unwrap();
        let (source, motion) = bvh.to_skeleton(bvh.infer_units_to_metres()).unwrap();
        let options = RetargetOptions {
            frames: Some(sample_frames(
                bvh.frame_count,
                bvh.frame_time,
                None,
                Some(10.0),
            )),
            respect_limits: limits,
            ..Default::default()
        };
        let r = retarget_bvh(&bvh, &path, &target, &rest, &options).unwrap();
        assert!(r.motion.is_consistent(), "{file}");
        let errors = bone_direction_errors(&source, &motion, &target, &r).unwrap();
        let mean = errors.iter().sum::<f64>() / errors.len() as f64;
        let mut sorted = errors.clone();
        sorted.sort_by(f64::total_cmp);
        let p95 = sorted[(0.95 * (sorted.len() - 1) as f64) as usize];
        eprintln!(
            "{file} (limits {limits}): {} frames, {} mapped, {} bones, root scale {:.3}, direction error mean {mean:.2}°, p95 {p95:.2}°; unmapped target {:?}",
            r.motion.len(),
            r.mapped.len(),
            r.bones.len(),
            r.root_scale,
            r.unmapped_target
        );
        let nb = r.bones.len();
        for (b, pair) in r.bones.iter().enumerate() {
            let e: Vec<f64> = errors.iter().skip(b).step_by(nb).cloned().collect();
            eprintln!(
                "    {} -> {}: mean {:.2}°",
                target.joints[pair.target].name,
                target.joints[pair.target_end].name,
                e.iter().sum::<f64>() / e.len() as f64
            );
        }
        assert!(r.bones.len() >= 10, "{file}: {:?}", r.mapped);
        assert!(mean < bound, "{file} (limits {limits}): mean {mean}°");
        // Ball joints (3 DOFs) hold their bone exactly once limits are off.
        if !limits {
            for (b, pair) in r.bones.iter().enumerate() {
                let name = &target.joints[pair.target].name;
                if name.starts_with("LeftUpLeg") || name.starts_with("Spine") {
                    let worst = errors
                        .iter()
                        .skip(b)
                        .step_by(nb)
                        .cloned()
                        .fold(0.0, f64::max);
                    assert!(worst < 0.01, "{file}: {name}: {worst}°");
                }
            }
        }
        // Every limb moves: the poses are not stuck at rest.
        let moved = (0..r.motion.len())
            .filter(|&f| {
                r.motion
                    .frame(f)
                    .iter()
                    .zip(&rest)
                    .any(|(a, b)| (a - b).abs() > 0.05)
            })
            .count();
        assert!(moved > r.motion.len() / 2, "{file}");
    }
}

/// A real-motion preset builds (small rig, few frames), its train frames come from the
/// first 70 % of the clip and its test frames from the rest, and the written motion is
/// the clip retargeted at exactly those frames.
#[test]
fn a_real_motion_preset_trains_and_tests_on_different_parts_of_the_clip() {
    use vinecs_skeleton::retarget::{RetargetOptions, retarget_bvh};
    let clip = vinecs_testkit::require_data!("motion/cmu_01_01.bvh");
    let data = clip.parent().unwrap().parent().unwrap().to_path_buf();
    let (mut options, _) = preset(Preset::DefaultCmu, Some(&data));
    options.train.set_frames(6);
    options.test.set_frames(4);
    options.rig.views = 2;
    options.rig.width = 48;
    options.rig.height = 36;
    options.lighting.shadow_map_size = 128;
    let spec = CharacterSpec::Procedural {
        skirt: false,
        target_vertices: 800,
    };
    let character = load_character(&spec).unwrap();
    let out = tmp("default-cmu");
    let report = generate(&character, &options, &out, &|_, _| {}).unwrap();
    assert_eq!((report.train_frames, report.test_frames), (6, 4));
    let bvh = vinecs_skeleton::bvh::read_bvh(&clip).unwrap();
    let train = options.train.clip_frames(bvh.frame_count, true);
    let test = options.test.clip_frames(bvh.frame_count, false);
    assert_eq!((train.len(), test.len()), (5, 4));
    let split = (0.7 * bvh.frame_count as f64) as usize;
    assert!(
        *train.last().unwrap() < split && test[0] >= split,
        "{train:?} {test:?}"
    );
    let written = read_motion(&out.join("motion.motion")).unwrap();
    assert_eq!(written.len(), 10);
    assert_eq!(written.frame(0), &character.canonical_pose[..]);
    // Rows 1..6 are the clip's train frames, rows 6..10 its test frames, retargeted.
    for (rows, frames) in [(1..6, train), (6..10, test)] {
        let r = retarget_bvh(
            &bvh,
            &clip,
            &character.skeleton,
            &character.canonical_pose,
            &RetargetOptions {
                frames: Some(frames),
                recentre: true,
                max_horizontal_travel: Some(vinecs_synth::presets::CLIP_MAX_TRAVEL),
                ..Default::default()
            },
        )
        .unwrap();
        for (k, row) in rows.enumerate() {
            for (a, b) in written.frame(row).iter().zip(r.motion.frame(k)) {
                // motion.motion keeps 6 significant digits or so.
                assert!(
                    (a - b).abs() < 1e-4 * (1.0 + b.abs()),
                    "row {row}: {a} vs {b}"
                );
            }
        }
    }
    // Without the shared data the preset says which file is missing.
    let (mut missing, _) = preset(Preset::SkirtWalk, Some(Path::new("/nonexistent-data")));
    missing.train.set_frames(3);
    let e = generate(&character, &missing, &tmp("skirt-walk-missing"), &|_, _| {})
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("/nonexistent-data/motion/mocapbank_walk.bvh"),
        "{e}"
    );
    assert_eq!("skirt-sword".parse::<Preset>().unwrap(), Preset::SkirtSword);
}
