//! `vinecs run`: the pipeline on a capture: template, rig, training, posing of the
//! test motion with the learned field, evaluation of the initial and learned weights
//! against the capture's ground truth, and the HTML report. Each stage is skipped when
//! its output exists, so an interrupted run resumes (training from its checkpoint).

use crate::progress::CliReporter;
use anyhow::Result;
use std::path::{Path, PathBuf};
use vinecs_run::RunDir;

#[derive(clap::Args)]
pub struct Args {
    /// Capture folder or its capture.toml.
    capture: PathBuf,
    /// Run folder.
    #[arg(long)]
    run: PathBuf,
    /// Start from the capture's ground-truth template (`truth_template`, else `gt/template.ply`) instead of reconstructing one.
    #[arg(long)]
    gt_template: bool,
    #[command(flatten)]
    options: StageOptions,
}

/// What `run` passes on to its stages.
#[derive(clap::Args, Default)]
pub struct StageOptions {
    /// Training: a TOML file whose keys override the preset (as `vinecs train --config`).
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Template: grid cells along the subject's longest side (as `vinecs template --resolution`).
    #[arg(long)]
    pub template_resolution: Option<usize>,
    /// Template: vertices after decimation (as `vinecs template --vertices`).
    #[arg(long)]
    pub template_vertices: Option<usize>,
    /// Carve the template with every training frame's masks before training (as `vinecs carve`, its defaults).
    #[arg(long)]
    pub carve_template: bool,
    /// Refine the template with every training frame's silhouettes before training (as `vinecs refine`).
    #[arg(long)]
    pub refine_template: bool,
    /// Training backend (as `vinecs train --device`): cpu, wgpu or cuda.
    #[arg(long, default_value = "cpu")]
    pub device: vinecs_model::DeviceChoice,
}

impl StageOptions {
    /// The pipeline's options, starting from the true template when `gt_template`.
    pub fn to_pipeline(&self, gt_template: bool) -> vinecs_pipeline::StageOptions {
        vinecs_pipeline::StageOptions {
            gt_template,
            config: self.config.clone(),
            template_resolution: self.template_resolution,
            template_vertices: self.template_vertices,
            carve_template: self
                .carve_template
                .then(vinecs_pipeline::CarveRequest::default),
            refine_template: self
                .refine_template
                .then(vinecs_pipeline::RefineRequest::default),
            device: self.device,
        }
    }
}

pub fn run(args: Args) -> Result<()> {
    vinecs_pipeline::run_stages(
        &args.capture,
        &args.run,
        &args.options.to_pipeline(args.gt_template),
        &CliReporter::default(),
    )?;
    summary(&args.capture, &args.run)
}

/// Prints the test frames' Chamfer of the initial and the learned weights.
pub fn summary(capture: &Path, run: &Path) -> Result<()> {
    let manifest = vinecs_capture::Manifest::read(capture)?;
    println!();
    println!(
        "test frames {}: Chamfer against the ground truth (cm)",
        manifest.test.map(|t| t.to_string()).unwrap_or_default()
    );
    for (name, chamfer, path) in vinecs_pipeline::test_summary(run).rows {
        match chamfer {
            Some(v) => println!("  {name:<28} {v:.3}"),
            None => println!("  {name:<28} (see {})", path.display()),
        }
    }
    println!("report: {}", RunDir::new(run).report().display());
    Ok(())
}
