//! `vinecs carve`: carve a run's template with the masks of every training frame (its
//! inside points posed with the initial weights), mesh it again and rig it again
//! (docs/template.md).

use anyhow::Result;
use std::path::PathBuf;
use vinecs_pipeline::{CarveRequest, carve_template};
use vinecs_run::RunDir;

#[derive(clap::Args)]
pub struct Args {
    /// Capture folder or its capture.toml.
    capture: PathBuf,
    /// Run folder holding `template/` from `vinecs template` (and `rig/`, made when missing).
    #[arg(long)]
    run: PathBuf,
    /// Views, over all frames, in which a point may land outside the masks and be kept.
    #[arg(long, default_value_t = CarveRequest::default().tolerated)]
    tolerate: usize,
    /// Pixels a posed point must lie outside a silhouette to count there, in [0, 10].
    #[arg(long, default_value_t = CarveRequest::default().inset_px)]
    inset: f32,
    /// Use every N-th training frame.
    #[arg(long, default_value_t = CarveRequest::default().frame_stride)]
    stride: usize,
    /// Count a point outside wherever its skinned position is, without also asking
    /// its rigid motion with each of its main bones to be (trusts the initial weights;
    /// carves more, and wrongly where they fail at strongly bent joints).
    #[arg(long)]
    skinned_only: bool,
    /// The least weight, in (0, 1], of a bone whose rigid motion is asked too.
    #[arg(long, default_value_t = CarveRequest::default().bone_weight)]
    bone_weight: f32,
}

pub fn run(args: Args) -> Result<()> {
    let request = CarveRequest {
        tolerated: args.tolerate,
        inset_px: args.inset,
        frame_stride: args.stride,
        each_bone: !args.skinned_only,
        bone_weight: args.bone_weight,
    };
    let reporter = crate::progress::CliReporter::default();
    match carve_template(&args.capture, &RunDir::new(&args.run), &request, &reporter)? {
        Some(r) => println!(
            "template carved: {} of {} inside points over {} frames, {} vertices, {:.1} s{}",
            r.carved_points,
            r.inside_points,
            r.frames,
            r.vertices,
            r.seconds,
            match r.chamfer_cm {
                Some([b, a]) => format!("; Chamfer to the true template {b:.3} → {a:.3} cm"),
                None => String::new(),
            }
        ),
        None => println!("template already carved (template/carve.json)"),
    }
    Ok(())
}
