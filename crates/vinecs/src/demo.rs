//! `vinecs demo`: the main job on built-in data, needing no files: a synthetic capture
//! of the procedural character (the `default` preset), then template, rig, training,
//! posing of the test motion with the learned field, evaluation against the ground
//! truth (initial weights versus learned), glTF export and the HTML report. Every stage
//! writes into `--out` and is skipped when its output is already there, so an
//! interrupted demo resumes where it stopped (training from its last checkpoint).
//!
//! `--arm` runs the small foundation demo instead: a capped cylinder posed through a
//! bend-and-twist by LBS and DQS, showing the volume LBS loses (the candy-wrapper
//! artifact the pose-dependent field exists to remove).

use crate::pose::frame_path;
use crate::progress::{self, CliReporter};
use anyhow::Result;
use glam::DVec3;
use serde_json::json;
use std::path::PathBuf;
use vinecs_geometry::Mesh;
use vinecs_geometry::io::write_bytes_atomic;
use vinecs_pipeline::{Rigged, write_posed};
use vinecs_skeleton::{Dof, Joint, JointKind, Motion, Skeleton, SkinWeights};

#[derive(clap::Args)]
pub struct Args {
    /// Output folder.
    #[arg(long, default_value = "out/demo")]
    out: PathBuf,
    /// Synthetic capture preset (tiny, default, skirt, ddc).
    #[arg(long, default_value = "default")]
    preset: String,
    /// Start from the capture's ground-truth template instead of reconstructing one.
    #[arg(long)]
    gt_template: bool,
    /// Run the foundation demo (LBS vs DQS on a twisted arm) instead of the pipeline.
    #[arg(long)]
    arm: bool,
    /// Frames of the arm's bend-and-twist motion.
    #[arg(long, default_value_t = 48)]
    frames: usize,
}

const ARM_LENGTH: f32 = 0.6;
const RADIUS: f32 = 0.05;
const RINGS: usize = 48;
const SEGMENTS: usize = 32;

/// A capped cylinder along +x from 0 to `ARM_LENGTH`, closed and manifold.
fn arm_mesh() -> Mesh {
    let mut positions = Vec::new();
    for r in 0..=RINGS {
        let x = ARM_LENGTH * r as f32 / RINGS as f32;
        for s in 0..SEGMENTS {
            let a = std::f32::consts::TAU * s as f32 / SEGMENTS as f32;
            positions.push([x, RADIUS * a.cos(), RADIUS * a.sin()]);
        }
    }
    let ring = |r: usize, s: usize| (r * SEGMENTS + s % SEGMENTS) as u32;
    let mut triangles = Vec::new();
    for r in 0..RINGS {
        for s in 0..SEGMENTS {
            triangles.push([ring(r, s), ring(r + 1, s + 1), ring(r + 1, s)]);
            triangles.push([ring(r, s), ring(r, s + 1), ring(r + 1, s + 1)]);
        }
    }
    let (start, end) = (positions.len() as u32, positions.len() as u32 + 1);
    positions.push([0.0, 0.0, 0.0]);
    positions.push([ARM_LENGTH, 0.0, 0.0]);
    for s in 0..SEGMENTS {
        triangles.push([start, ring(0, s + 1), ring(0, s)]);
        triangles.push([end, ring(RINGS, s), ring(RINGS, s + 1)]);
    }
    let colors = positions
        .iter()
        .map(|p| [0.8 - p[0], 0.4, 0.3 + p[0]])
        .collect();
    Mesh {
        positions,
        triangles,
        colors: Some(colors),
        ..Default::default()
    }
}

fn arm_skeleton() -> Result<Skeleton> {
    let joint = |name: &str, parent: Option<usize>, offset: DVec3, axis: DVec3| Joint {
        name: name.into(),
        kind: JointKind::Revolute,
        parent,
        offset,
        axis,
        scale: 1.0,
    };
    let half = DVec3::new(ARM_LENGTH as f64 / 2.0, 0.0, 0.0);
    let joints = vec![
        joint("shoulder", None, DVec3::ZERO, DVec3::Z),
        joint("elbow_bend", Some(0), half, DVec3::Z),
        joint("elbow_twist", Some(1), DVec3::ZERO, DVec3::X),
        joint("wrist", Some(2), half, DVec3::X),
    ];
    let dof = |name: &str, joint: usize| Dof {
        name: name.into(),
        limits: None,
        targets: vec![(joint, 1.0)],
    };
    let dofs = vec![
        dof("shoulder_bend", 0),
        dof("elbow_bend", 1),
        dof("elbow_twist", 2),
    ];
    Ok(Skeleton::new(joints, dofs, Vec::new(), Vec::new())?)
}

/// Upper arm (joint 0) blends into the forearm (joint 2) across the elbow.
fn arm_weights(mesh: &Mesh) -> SkinWeights {
    let lists: Vec<Vec<(u32, f32)>> = mesh
        .positions
        .iter()
        .map(|p| {
            let t = ((p[0] - 0.4 * ARM_LENGTH) / (0.2 * ARM_LENGTH)).clamp(0.0, 1.0);
            let w = t * t * (3.0 - 2.0 * t);
            [(0u32, 1.0 - w), (2u32, w)]
                .into_iter()
                .filter(|&(_, w)| w > 0.0)
                .collect()
        })
        .collect();
    SkinWeights::from_lists(&lists)
}

/// Enclosed volume of a closed mesh (divergence theorem).
fn volume(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> f64 {
    triangles
        .iter()
        .map(|t| {
            let [a, b, c] = t.map(|i| glam::Vec3::from_array(positions[i as usize]).as_dvec3());
            a.dot(b.cross(c)) / 6.0
        })
        .sum()
}

pub fn run(args: Args) -> Result<()> {
    if args.arm {
        return run_arm(args);
    }
    run_pipeline(&args)
}

fn run_pipeline(args: &Args) -> Result<()> {
    let capture = args.out.join("capture");
    let run = args.out.join("run");
    if vinecs_capture::Manifest::read(&capture).is_ok() {
        println!("== synthetic capture: already done, skipped");
    } else {
        println!("== synthetic capture: preset {}", args.preset);
        crate::synth::run(crate::synth::Args::preset(&args.preset, &capture)?)?;
    }
    let reporter = CliReporter::default();
    // The carving takes the demo's template from 0.51 to 0.28 cm and its learned
    // field from 0.75 to 0.63 (docs/benchmarks.md, "Carving with every frame").
    let options = vinecs_pipeline::StageOptions {
        gt_template: args.gt_template,
        carve_template: Some(vinecs_pipeline::CarveRequest::default()),
        ..Default::default()
    };
    vinecs_pipeline::run_stages(&capture, &run, &options, &reporter)?;
    let glb = args.out.join("character.glb");
    if glb.is_file() {
        println!("== export: already done, skipped");
    } else {
        println!("== export");
        let (rigged, _) = vinecs_pipeline::load_run(&run, Some(&capture))?;
        let manifest = vinecs_capture::Manifest::read(&capture)?;
        let motion = vinecs_skeleton::read_motion_file(&manifest.motion, &rigged.skeleton)?;
        let summary = vinecs_pipeline::export_glb(
            &glb,
            &rigged,
            Some(&run),
            Some(&motion),
            &vinecs_pipeline::GlbExport::default(),
        )?;
        println!(
            "   {}: {} vertices, {} joints, {} frames, {} morph targets from the learned field, {:.1} MB",
            glb.display(),
            summary.vertices,
            summary.joints,
            summary.animation_frames,
            summary.morph_targets,
            summary.bytes as f64 / 1e6
        );
    }
    crate::run::summary(&capture, &run)?;
    println!("character: {}", glb.display());
    Ok(())
}

fn run_arm(args: Args) -> Result<()> {
    let mesh = arm_mesh();
    let weights = arm_weights(&mesh);
    let skeleton = arm_skeleton()?;
    let rigged = Rigged::new(mesh, skeleton.clone(), weights, skeleton.zero_pose())?;
    let n = args.frames.max(2);
    let mut motion = Motion::new(3);
    for f in 0..n {
        let s = f as f64 / (n - 1) as f64;
        motion.push(
            f as i64,
            &[0.3 * s, 100f64.to_radians() * s, 160f64.to_radians() * s],
        );
    }
    let rest_volume = volume(&rigged.mesh.positions, &rigged.mesh.triangles);
    let nv = rigged.mesh.vertex_count();
    let mut report = Vec::new();
    let bar = progress::bar(2 * n as u64, "demo");
    for (name, dqs) in [("lbs", false), ("dqs", true)] {
        let posed = rigged.pose_range(&motion, 0..n, dqs)?;
        let mut volumes = Vec::with_capacity(n);
        for (f, positions) in posed.chunks(nv).enumerate() {
            write_posed(
                &frame_path(&args.out.join(name), f),
                &rigged.mesh,
                positions,
            )?;
            volumes.push(volume(positions, &rigged.mesh.triangles) / rest_volume);
            bar.inc(1);
        }
        report.push((name, volumes));
    }
    bar.finish_and_clear();
    let summary = json!({
        "character": "built-in twisted arm (capped cylinder, 2 bones)",
        "frames": n,
        "final_pose_deg": { "elbow_bend": 100, "elbow_twist": 160 },
        "volume_ratio": report.iter().map(|(k, v)| (k.to_string(), json!(v))).collect::<serde_json::Map<_, _>>(),
    });
    write_bytes_atomic(
        &args.out.join("summary.json"),
        serde_json::to_string_pretty(&summary)?.as_bytes(),
    )?;
    println!("vinecs demo: foundation stage (pose a built-in character with LBS and DQS)");
    println!("{:>6} {:>14} {:>14}", "frame", "LBS volume", "DQS volume");
    for f in (0..n).step_by((n / 6).max(1)).chain([n - 1]) {
        println!(
            "{f:>6} {:>13.1}% {:>13.1}%",
            100.0 * report[0].1[f],
            100.0 * report[1].1[f]
        );
    }
    println!(
        "wrote {n} frames each to {0}/lbs and {0}/dqs, and {0}/summary.json",
        args.out.display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;
    use vinecs_geometry::MeshTopology;

    #[test]
    fn arm_is_closed_and_weights_partition_unity() {
        let mesh = arm_mesh();
        assert!(MeshTopology::of(&mesh).is_closed_manifold());
        let v = volume(&mesh.positions, &mesh.triangles);
        let cylinder = std::f64::consts::PI * (RADIUS as f64).powi(2) * ARM_LENGTH as f64;
        // An inscribed 32-gon keeps sin(2π/32)·32/(2π) of the disc's area.
        let polygon = cylinder * (std::f64::consts::TAU / SEGMENTS as f64).sin() * SEGMENTS as f64
            / std::f64::consts::TAU;
        assert!((v - polygon).abs() < 1e-6 * polygon, "{v} vs {polygon}");
        assert!(arm_weights(&mesh).max_sum_error() < 1e-6);
    }

    #[test]
    fn lbs_collapses_under_twist_and_dqs_does_not() {
        let mesh = arm_mesh();
        let skeleton = arm_skeleton().unwrap();
        let rigged = Rigged::new(
            mesh.clone(),
            skeleton.clone(),
            arm_weights(&mesh),
            skeleton.zero_pose(),
        )
        .unwrap();
        let mut motion = Motion::new(3);
        motion.push(0, &[0.0, 0.0, 170f64.to_radians()]);
        let rest = volume(&mesh.positions, &mesh.triangles);
        let lbs = volume(
            &rigged.pose_range(&motion, 0..1, false).unwrap(),
            &mesh.triangles,
        ) / rest;
        let dqs = volume(
            &rigged.pose_range(&motion, 0..1, true).unwrap(),
            &mesh.triangles,
        ) / rest;
        assert!(lbs < 0.9, "LBS keeps {lbs}");
        assert!((dqs - 1.0).abs() < 0.03, "DQS keeps {dqs}");
    }
}
