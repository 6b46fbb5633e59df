//! The `vinecs` command line: every pipeline stage is a subcommand.

mod bench;
mod bench_template;
mod carve;
mod check;
mod demo;
mod eval;
mod export;
mod import;
mod inspect;
mod pose;
mod progress;
mod refine;
mod render;
mod report;
mod retarget;
mod rig;
mod rigged;
mod run;
mod synth;
mod template;
mod train;

use clap::{Parser, Subcommand};

#[derive(Parser)]
#[command(
    name = "vinecs",
    version,
    about = "Multi-view video to an animation-ready character with pose-dependent skinning"
)]
struct Cli {
    /// Silence progress bars.
    #[arg(long, global = true)]
    quiet: bool,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the pipeline on the built-in default data.
    Demo(demo::Args),
    /// Print a summary of any supported file (mesh, skeleton, motion, skin, character, BVH, cameras, capture).
    Inspect(inspect::Args),
    /// Pose a character with a motion and write one PLY per frame.
    Pose(pose::Args),
    /// Render a mesh from a capture camera to PNG, optionally over a captured image.
    Render(render::Args),
    /// Run a benchmark and write its figures as JSON.
    Bench(bench::Args),
    /// Import a studio capture layout (dynacap, zju, neus, folder) as a vinecs capture.
    Import(import::Args),
    /// Validate a capture: cameras, masks, skeleton-in-mask alignment, timing, frame counts.
    Check(check::Args),
    /// Generate a synthetic multi-view capture with exact ground truth (cameras, motion, images, masks, labels, GT meshes).
    Synth(synth::Args),
    /// Rig a template: bone-heat weights, parsing labels, regularizer sets and geodesics into <run>/rig/.
    Rig(rig::Args),
    /// Evaluate a run's posed results on the capture's test frames: Chamfer, M2S, S2M (cm), silhouette IoU, error maps, into <run>/eval/.
    Eval(eval::Args),
    /// Reconstruct the canonical template mesh of a capture frame into <run>/template/.
    Template(template::Args),
    /// Train the skinning field (stage 0 fit, SkinNet, AlbedoNet, ShadowNet, refinement) into <run>/train/; checkpoints, --resume, ablations.
    Train(train::Args),
    /// Export a rigged character: glTF 2.0 (.glb with skeleton, skin, animation, pose-dependent morph targets) and posed PLY/OBJ sequences.
    Export(export::Args),
    /// The pipeline on a capture: template, rig, train, pose the test motion, evaluate, report (resumable).
    Run(run::Args),
    /// Refine a run's template with the silhouettes of all training frames, then rig it again.
    Refine(refine::Args),
    /// Carve a run's template with the masks of all training frames (posed with the initial weights), then rig it again.
    Carve(carve::Args),
    /// Retarget a BVH clip onto another skeleton (by joint names and rest-pose alignment) and write a Skeletool .motion.
    Retarget(retarget::Args),
    /// Write a self-contained HTML report of a run (config, losses, metrics, overlays, weights, template).
    Report(report::Args),
}

fn main() {
    let cli = Cli::parse();
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("VINECS_LOG")
                .unwrap_or_else(|_| "warn".into()),
        )
        .with_writer(std::io::stderr)
        .init();
    progress::set_quiet(cli.quiet);
    if !vinecs_model::keep_freed_memory() {
        tracing::debug!("allocator settings not applied (not glibc, or refused)");
    }
    if let Err(err) = run_command(cli.command) {
        eprintln!("error: {err:#}");
        std::process::exit(1);
    }
}

fn run_command(command: Command) -> anyhow::Result<()> {
    match command {
        Command::Demo(args) => demo::run(args),
        Command::Inspect(args) => inspect::run(args),
        Command::Pose(args) => pose::run(args),
        Command::Render(args) => render::run(args),
        Command::Bench(args) => bench::run(args),
        Command::Import(args) => import::run(args),
        Command::Check(args) => check::run(args),
        Command::Synth(args) => synth::run(args),
        Command::Rig(args) => rig::run(args),
        Command::Eval(args) => eval::run(args),
        Command::Template(args) => template::run(args),
        Command::Train(args) => train::run(args),
        Command::Export(args) => export::run(args),
        Command::Report(args) => report::run(args),
        Command::Retarget(args) => retarget::run(args),
        Command::Refine(args) => refine::run(args),
        Command::Carve(args) => carve::run(args),
        Command::Run(args) => run::run(args),
    }
}
