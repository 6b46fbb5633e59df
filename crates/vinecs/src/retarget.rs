//! `vinecs retarget`: map a BVH clip onto another skeleton and write a Skeletool `.motion`.

use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use vinecs_capture::FrameRange;
use vinecs_skeleton::retarget::{NameMap, RetargetOptions, retarget_bvh, sample_frames};
use vinecs_skeleton::{Skeleton, read_skeleton_file};

#[derive(clap::Args)]
pub struct Args {
    /// The clip to retarget (BVH, degrees; its units are inferred from its size).
    clip: PathBuf,
    /// Target: a `.skeleton` or `.bvh` file (rest = zero pose), a capture folder (rest =
    /// its canonical frame), or `procedural` (the synthetic character's skeleton).
    #[arg(long)]
    skeleton: PathBuf,
    /// Output Skeletool `.motion` for the target skeleton (written atomically).
    #[arg(long)]
    out: PathBuf,
    /// Name map: `ClipJoint = "TargetJoint"` lines, applied before the built-in aliases.
    #[arg(long)]
    map: Option<PathBuf>,
    /// Clip frames, half-open `A..B` (default: all).
    #[arg(long)]
    frames: Option<FrameRange>,
    /// Resample to this many frames per second (default: the clip's rate).
    #[arg(long)]
    fps: Option<f64>,
    /// Put the first frame's root over the target's rest root position.
    #[arg(long)]
    recentre: bool,
    /// Ignore the target's DOF limits.
    #[arg(long)]
    no_limits: bool,
}

/// The target skeleton and its rest pose.
fn target(path: &Path) -> Result<(Skeleton, Vec<f64>)> {
    if path.as_os_str() == "procedural" {
        let s = vinecs_synth::character::procedural_skeleton();
        let rest = s.zero_pose();
        return Ok((s, rest));
    }
    if path.is_dir() {
        let m = vinecs_capture::Manifest::read(path)?;
        let (s, motion) = vinecs_skeleton::read_skeleton_and_motion(&m.skeleton, &m.motion)?;
        let rest = motion
            .get(m.canonical_frame)
            .with_context(|| {
                format!(
                    "{}: the canonical frame {} is not in the motion",
                    path.display(),
                    m.canonical_frame
                )
            })?
            .to_vec();
        return Ok((s, rest));
    }
    let s = read_skeleton_file(path)?;
    let rest = s.zero_pose();
    Ok((s, rest))
}

pub fn run(args: Args) -> Result<()> {
    if let Some(fps) = args.fps
        && !(fps.is_finite() && fps > 0.0)
    {
        bail!("--fps must be a positive number");
    }
    let (skeleton, rest) = target(&args.skeleton)
        .with_context(|| format!("reading the target {}", args.skeleton.display()))?;
    let bvh = vinecs_skeleton::bvh::read_bvh(&args.clip)?;
    let range = args.frames.map(|r| r.frames());
    if let Some(r) = &range
        && (r.end > bvh.frame_count || r.is_empty())
    {
        bail!(
            "{}: --frames {}..{} is not inside the clip's {} frames",
            args.clip.display(),
            r.start,
            r.end,
            bvh.frame_count
        );
    }
    let options = RetargetOptions {
        names: args.map.as_deref().map(NameMap::read).transpose()?,
        frames: Some(sample_frames(
            bvh.frame_count,
            bvh.frame_time,
            range,
            args.fps,
        )),
        recentre: args.recentre,
        max_horizontal_travel: None,
        respect_limits: !args.no_limits,
    };
    let r = retarget_bvh(&bvh, &args.clip, &skeleton, &rest, &options)?;
    vinecs_skeleton::skeletool::write_motion(&args.out, &r.motion)?;
    println!(
        "{}: {} frames of {} onto {} joints ({} DOFs), root scale {:.3}",
        args.out.display(),
        r.motion.len(),
        args.clip.display(),
        skeleton.joints.len(),
        skeleton.dofs.len(),
        r.root_scale
    );
    println!("mapped ({}):", r.mapped.len());
    for m in &r.mapped {
        println!("  {} -> {} ({})", m.source, m.target, m.how);
    }
    println!(
        "unmapped target joints, kept at rest ({}): {}",
        r.unmapped_target.len(),
        r.unmapped_target.join(", ")
    );
    println!(
        "unmapped clip joints, ignored ({}): {}",
        r.unmapped_source.len(),
        r.unmapped_source.join(", ")
    );
    Ok(())
}
