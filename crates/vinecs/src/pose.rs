//! `vinecs pose`: pose a character with a motion, one PLY per frame.

use crate::progress;
use crate::rigged::{CharacterArgs, Rigged, read_motion};
use anyhow::{Result, bail};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use vinecs_capture::FrameRange;
use vinecs_geometry::{Mesh, PlyFormat, write_ply};
use vinecs_skeleton::{Motion, dual_quaternion_skinning, pose_frames};

/// Skinning method for posing with static weights.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skinning {
    /// Linear blend skinning.
    Lbs,
    /// Dual-quaternion skinning.
    Dqs,
}

#[derive(clap::Args)]
pub struct Args {
    #[command(flatten)]
    character: CharacterArgs,
    /// Motion: Skeletool `.motion` or `.bvh`, recorded on the character's skeleton.
    #[arg(long)]
    motion: PathBuf,
    /// Frames to pose, half-open `A..B` (default: all).
    #[arg(long)]
    frames: Option<FrameRange>,
    #[arg(long, value_enum, default_value_t = Skinning::Lbs)]
    skinning: Skinning,
    /// Output folder; frame f goes to `frame_{f:06}.ply`.
    #[arg(long)]
    out: PathBuf,
}

/// Frames posed per batch: bounds memory to a few MB per batch for any motion length.
const BATCH: usize = 64;

pub fn run(args: Args) -> Result<()> {
    let rigged = args.character.load()?;
    let motion = read_motion(&args.motion, &rigged.skeleton)?;
    let frames = args.frames.unwrap_or(FrameRange {
        start: 0,
        end: motion.len(),
    });
    if frames.end > motion.len() {
        bail!(
            "{}: frames {frames} requested but the motion has {} frames",
            args.motion.display(),
            motion.len()
        );
    }
    let bar = progress::bar(frames.len() as u64, "posing");
    for start in frames.frames().step_by(BATCH) {
        let end = (start + BATCH).min(frames.end);
        let posed = pose_range(&rigged, &motion, start..end, args.skinning)?;
        posed
            .par_chunks(rigged.mesh.vertex_count())
            .enumerate()
            .try_for_each(|(i, positions)| {
                let path = frame_path(&args.out, start + i);
                write_posed(&path, &rigged.mesh, positions)?;
                bar.inc(1);
                anyhow::Ok(())
            })?;
    }
    bar.finish_and_clear();
    println!(
        "wrote {} posed meshes to {}",
        frames.len(),
        args.out.display()
    );
    Ok(())
}

/// The output file of frame `f`.
pub fn frame_path(dir: &Path, f: usize) -> PathBuf {
    dir.join(format!("frame_{f:06}.ply"))
}

/// Posed positions of `frames`, frame-major.
pub fn pose_range(
    rigged: &Rigged,
    motion: &Motion,
    frames: std::ops::Range<usize>,
    skinning: Skinning,
) -> Result<Vec<[f32; 3]>> {
    let nv = rigged.mesh.vertex_count();
    let mut sub = Motion::new(motion.dof_count);
    for f in frames.clone() {
        sub.push(f as i64, motion.frame(f));
    }
    let mut out = vec![[0.0f32; 3]; nv * sub.len()];
    match skinning {
        Skinning::Lbs => pose_frames(
            &rigged.skeleton,
            &sub,
            &rigged.canonical_pose,
            &rigged.mesh.positions,
            &rigged.weights,
            &mut out,
        )?,
        Skinning::Dqs => out
            .par_chunks_mut(nv)
            .zip(frames)
            .try_for_each(|(chunk, f)| {
                let transforms = rigged
                    .skeleton
                    .skinning_transforms(motion.frame(f), &rigged.canonical_pose)?;
                dual_quaternion_skinning(
                    &rigged.mesh.positions,
                    &rigged.weights,
                    &transforms,
                    chunk,
                )?;
                anyhow::Ok(())
            })?,
    }
    Ok(out)
}

/// Writes `template` with its positions replaced (normals recomputed if it had them).
pub fn write_posed(path: &Path, template: &Mesh, positions: &[[f32; 3]]) -> Result<()> {
    let mut mesh = Mesh {
        positions: positions.to_vec(),
        triangles: template.triangles.clone(),
        colors: template.colors.clone(),
        ..Default::default()
    };
    if template.normals.is_some() {
        mesh.recompute_normals();
    }
    write_ply(path, &mesh, PlyFormat::BinaryLittleEndian)?;
    Ok(())
}
