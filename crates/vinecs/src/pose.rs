//! `vinecs pose`: pose a character with a motion, one PLY per frame.

use crate::progress::{self, CliReporter};
use crate::rigged::{CharacterArgs, read_motion};
use anyhow::{Result, bail};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use vinecs_capture::FrameRange;
use vinecs_pipeline::{LearnedPoser, pose_learned, write_posed};
use vinecs_skeleton::Motion;

/// Skinning method for posing with static weights.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Skinning {
    /// Linear blend skinning.
    Lbs,
    /// Dual-quaternion skinning.
    Dqs,
}

#[derive(clap::Args)]
pub struct Inner {
    #[command(flatten)]
    character: CharacterArgs,
    /// Pose with a trained run's learned skinning field (`<run>/train/`) instead of static
    /// weights: the skeleton and canonical pose come from `<run>/rig/`, the mesh from
    /// `--mesh` (any resolution of the character, canonical pose) or the run's template.
    #[arg(long, conflicts_with_all = ["character", "skeleton", "skin"])]
    run: Option<PathBuf>,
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

/// The arguments: [`Inner`], with `--mesh` freed from needing `--skeleton`/`--skin` so
/// that `--run` can take another mesh (character mode still checks them when loading).
pub struct Args(Inner);

impl clap::FromArgMatches for Args {
    fn from_arg_matches(m: &clap::ArgMatches) -> Result<Self, clap::Error> {
        Inner::from_arg_matches(m).map(Args)
    }
    fn update_from_arg_matches(&mut self, m: &clap::ArgMatches) -> Result<(), clap::Error> {
        self.0.update_from_arg_matches(m)
    }
}

impl clap::Args for Args {
    fn augment_args(cmd: clap::Command) -> clap::Command {
        Inner::augment_args(cmd).mut_arg("mesh", |a| {
            a.requires(clap::builder::Resettable::<clap::Id>::Reset)
        })
    }
    fn augment_args_for_update(cmd: clap::Command) -> clap::Command {
        Inner::augment_args_for_update(cmd).mut_arg("mesh", |a| {
            a.requires(clap::builder::Resettable::<clap::Id>::Reset)
        })
    }
}

/// Frames posed per batch: bounds memory to a few MB per batch for any motion length.
const BATCH: usize = 64;

/// `pose --run`: the learned field of a trained run, for any motion and mesh of the character.
fn run_learned(args: &Inner, run: &Path) -> Result<()> {
    let rig = vinecs_rig::RigOutput::read(run)?;
    let skeleton = crate::rigged::read_skeleton(Path::new(&rig.meta.skeleton))?;
    let mut mesh = match &args.character.mesh {
        Some(path) => crate::rigged::read_mesh(path)?,
        None => rig.meta.read_template(run)?,
    };
    if args.character.mesh_scale != 1.0 {
        for p in &mut mesh.positions {
            *p = p.map(|c| c * args.character.mesh_scale);
        }
    }
    let motion = read_motion(&args.motion, &skeleton)?;
    let frames = frame_range(args, &motion)?;
    let nv = mesh.vertex_count();
    let poser = LearnedPoser::new(run, mesh, skeleton, motion)?;
    pose_learned(&poser, frames, &args.out, &CliReporter::default())?;
    println!(
        "wrote {} posed meshes ({nv} vertices, learned field of {}) to {}",
        frames.len(),
        run.display(),
        args.out.display()
    );
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    let args = args.0;
    if let Some(run) = &args.run {
        return run_learned(&args, run);
    }
    let rigged = args.character.load()?;
    let motion = read_motion(&args.motion, &rigged.skeleton)?;
    let frames = frame_range(&args, &motion)?;
    let bar = progress::bar(frames.len() as u64, "posing");
    for start in frames.frames().step_by(BATCH) {
        let end = (start + BATCH).min(frames.end);
        let posed = rigged.pose_range(&motion, start..end, args.skinning == Skinning::Dqs)?;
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

/// `--frames` (default: the whole motion), checked against the motion's length.
fn frame_range(args: &Inner, motion: &Motion) -> Result<FrameRange> {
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
    Ok(frames)
}

/// The output file of frame `f`.
pub fn frame_path(dir: &Path, f: usize) -> PathBuf {
    dir.join(vinecs_run::posed_frame_name(f))
}
