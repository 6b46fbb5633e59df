//! `vinecs refine`: refine a run's template with the silhouettes of every training frame
//! (one pose-independent displacement field, the template posed with its initial
//! weights), then rig it again (docs/template.md).

use anyhow::Result;
use std::path::PathBuf;
use vinecs_pipeline::{RefineRequest, refine_template};
use vinecs_run::RunDir;

#[derive(clap::Args)]
pub struct Args {
    /// Capture folder or its capture.toml.
    capture: PathBuf,
    /// Run folder holding `template/` (and `rig/`, made when missing).
    #[arg(long)]
    run: PathBuf,
    /// Silhouette steps of the fit.
    #[arg(long, default_value_t = RefineRequest::default().iterations)]
    iterations: usize,
    /// Steps that first pull the field's initial offsets to zero.
    #[arg(long, default_value_t = RefineRequest::default().fit)]
    fit: usize,
    /// Views per frame and step.
    #[arg(long, default_value_t = RefineRequest::default().views_per_frame)]
    views_per_frame: usize,
    /// A TOML file whose keys override the fit's training config (docs/training.md).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Pixels (at the subject) the hull is inflated along its normals before the inward
    /// fit, in [0, 2]: binary masks leave a hull too thin where every view sees it.
    /// Default: 0.15 with binary masks, 0 with masks that have grey (partly covered) edges.
    #[arg(long)]
    margin: Option<f32>,
}

pub fn run(args: Args) -> Result<()> {
    let request = RefineRequest {
        iterations: args.iterations,
        fit: args.fit,
        views_per_frame: args.views_per_frame,
        config: args.config,
        margin_px: args.margin,
    };
    let reporter = crate::progress::CliReporter::default();
    match refine_template(&args.capture, &RunDir::new(&args.run), &request, &reporter)? {
        Some(r) => println!(
            "template refined: {} vertices, mean offset {:.2} mm, max {:.1} mm, {}closed manifold, {:.1} s{}",
            r.vertices,
            r.mean_offset_m * 1e3,
            r.max_offset_m * 1e3,
            if r.closed_manifold { "" } else { "not " },
            r.seconds,
            match (r.chamfer_cm_before, r.chamfer_cm_after) {
                (Some(b), Some(a)) => format!("; Chamfer to the true template {b:.3} → {a:.3} cm"),
                _ => String::new(),
            }
        ),
        None => println!("template already refined (template/refine.json)"),
    }
    Ok(())
}
