//! `vinecs train`: the four training stages (plus the stage-0 weight fit) on a capture,
//! into `<run>/train/` (docs/training.md).

use crate::progress::CliReporter;
use anyhow::Result;
use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use vinecs_model::TrainOutcome;
use vinecs_pipeline::{TrainRequest, train_stage};
use vinecs_run::RunDir;

#[derive(clap::Args)]
pub struct Args {
    /// Capture folder or its capture.toml.
    capture: PathBuf,
    /// Run folder: template from `<run>/template/mesh.ply` (else the capture's true template (`truth_template`, else `gt/template.ply`)), rig from `<run>/rig/` (made when missing); writes `<run>/train/`.
    #[arg(long)]
    run: PathBuf,
    /// Training preset: cpu (narrow networks, minutes), medium (cpu networks, 4× the steps, more pixels: about 30 min on 2 cores) or paper (exact widths and iterations).
    #[arg(long, default_value = "cpu")]
    preset: String,
    /// A TOML file whose keys override the preset (see docs/training.md).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Continue from `<run>/train/checkpoints/last.safetensors` with the run's config.
    #[arg(long)]
    resume: bool,
    /// Seed of initialization and sampling.
    #[arg(long)]
    seed: Option<u64>,
    /// Ablations (Table 3), comma-separated or repeated: static, no_rendering, albedo_only, static_appearance, displacement, views=K.
    #[arg(long, value_delimiter = ',')]
    ablation: Vec<String>,
    /// Backend: cpu (fused CPU kernels), wgpu (a GPU through Vulkan/Metal/DX12, or Mesa's lavapipe on the CPU; feature `wgpu`, on by default) or cuda (feature `cuda`).
    #[arg(long, default_value = "cpu")]
    device: vinecs_model::DeviceChoice,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: i32) {
    if STOP.swap(true, Ordering::SeqCst) {
        // A second Ctrl-C quits at once.
        unsafe { _exit(130) }
    }
}

unsafe extern "C" {
    fn signal(signum: i32, handler: extern "C" fn(i32)) -> usize;
    fn _exit(code: i32) -> !;
}

const SIGINT: i32 = 2;

/// The first Ctrl-C sets [`STOP`] (the trainer checkpoints and stops); a second quits.
fn ctrlc_stop() {
    // SAFETY: `signal` is the C library's; the handler only touches an atomic and calls
    // the async-signal-safe `_exit`.
    unsafe {
        signal(SIGINT, on_sigint);
    }
}

pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    let run = RunDir::new(&args.run);
    let request = TrainRequest {
        preset: args.preset,
        config: args.config,
        resume: args.resume,
        seed: args.seed,
        ablations: args.ablation,
        device: args.device,
    };
    ctrlc_stop();
    let outcome = train_stage(
        &args.capture,
        &run,
        &request,
        Some(&STOP),
        &CliReporter::default(),
    )?;
    match outcome {
        TrainOutcome::Interrupted { stage, step } => {
            println!(
                "interrupted: checkpoint at stage {} step {step} in {}; continue with --resume",
                stage.name(),
                run.checkpoint().display()
            );
            std::process::exit(130);
        }
        TrainOutcome::Finished { test } => {
            if let Some(t) = test {
                println!(
                    "test frames {}: mean vertex-to-GT distance {:.2} mm with the initial weights, {:.2} mm learned",
                    t.frames,
                    t.initial_m * 1e3,
                    t.learned_m * 1e3
                );
            }
            println!(
                "wrote {} in {:.1} s",
                run.train_dir().display(),
                t0.elapsed().as_secs_f64()
            );
        }
    }
    Ok(())
}
