//! `vinecs train`: the four training stages (plus the stage-0 weight fit) on a capture,
//! into `<run>/train/` (docs/training.md).

use crate::progress;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use vinecs_capture::Manifest;
use vinecs_model::data::TrainData;
use vinecs_model::train::{Progress, RunFiles, read_checkpoint};
use vinecs_model::{TrainConfig, TrainOptions, TrainOutcome, train};

#[derive(clap::Args)]
pub struct Args {
    /// Capture folder or its capture.toml.
    capture: PathBuf,
    /// Run folder: template from `<run>/template/mesh.ply` (else the capture's true template (`truth_template`, else `gt/template.ply`)), rig from `<run>/rig/` (made when missing); writes `<run>/train/`.
    #[arg(long)]
    run: PathBuf,
    /// Training preset: cpu (narrow networks, minutes) or paper (exact widths and iterations).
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
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_sigint(_: i32) {
    if STOP.swap(true, Ordering::SeqCst) {
        // A second Ctrl-C quits at once.
        // SAFETY: `_exit` is async-signal-safe (POSIX; unlike `exit` it runs no atexit
        // handlers and flushes nothing), so it may be called from a signal handler.
        unsafe { _exit(130) }
    }
}

// Hand-written because no signal crate (e.g. `ctrlc`) is in the dependency tree.
// SAFETY: these match the C library's declarations on every target we build for
// (glibc, musl, macOS, the MSVC CRT): `signal(int, void (*)(int))` returns the previous
// handler, a pointer, as `usize` (pointer-sized; it is ignored: on failure Ctrl-C keeps
// its default action), and `extern "C" fn(i32)` has the ABI of `void (*)(int)`.
// `on_sigint` is async-signal-safe: it only does a lock-free atomic swap on a static
// and may call `_exit`; it allocates nothing, takes no locks and touches no other state.
unsafe extern "C" {
    fn signal(signum: i32, handler: extern "C" fn(i32)) -> usize;
    fn _exit(code: i32) -> !;
}

/// SIGINT's number: 2 in POSIX (XSI) and in the MSVC CRT alike.
const SIGINT: i32 = 2;

/// The template a run trains on: `<run>/template/mesh.ply`, else the capture's true template (`truth_template`, else `gt/template.ply`).
pub fn template_path(manifest: &Manifest, run: &Path) -> Result<PathBuf> {
    let candidates = [
        run.join("template/mesh.ply"),
        manifest.truth_template_path(),
    ];
    candidates
        .iter()
        .find(|p| p.exists())
        .cloned()
        .with_context(|| {
            format!(
                "no template mesh: build {} (vinecs template) or use a capture that ships {}",
                candidates[0].display(),
                candidates[1].display()
            )
        })
}

fn ensure_rig(capture: &Path, run: &Path) -> Result<()> {
    if vinecs_rig::RigOutput::dir(run).join("rig.json").is_file() {
        return Ok(());
    }
    println!("no rig in {}: running `vinecs rig` first", run.display());
    use clap::{Args as _, FromArgMatches};
    let cmd = crate::rig::Args::augment_args(clap::Command::new("rig"));
    let m = cmd.try_get_matches_from([
        std::ffi::OsString::from("rig"),
        capture.as_os_str().to_owned(),
        "--run".into(),
        run.as_os_str().to_owned(),
    ])?;
    crate::rig::run(crate::rig::Args::from_arg_matches(&m)?)
}

fn build_config(args: &Args) -> Result<TrainConfig> {
    let files = RunFiles::new(&args.run);
    if args.resume && files.checkpoint().is_file() {
        let (info, _) = read_checkpoint(&files.checkpoint())?;
        if args.config.is_some() || args.seed.is_some() || !args.ablation.is_empty() {
            eprintln!(
                "warning: --resume continues with the checkpoint's config; --config/--seed/--ablation are ignored"
            );
        }
        return Ok(info.config);
    }
    let mut config = TrainConfig::preset(&args.preset).map_err(anyhow::Error::msg)?;
    if let Some(path) = &args.config {
        let text = std::fs::read_to_string(path).with_context(|| path.display().to_string())?;
        config = config
            .merged_with_toml(&text)
            .map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
    }
    if let Some(s) = args.seed {
        config.seed = s;
    }
    for a in &args.ablation {
        config.apply_ablation(a).map_err(anyhow::Error::msg)?;
    }
    Ok(config)
}

pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    let config = build_config(&args)?;
    let manifest = Manifest::read(&args.capture)?;
    ensure_rig(&args.capture, &args.run)?;
    let template = template_path(&manifest, &args.run)?;
    let data = TrainData::load(&args.capture, &args.run, &template, &config)?;
    let sched = vinecs_model::train::schedule(&config);
    println!(
        "training on {} ({} train frames, {} cameras{}), template {} ({} vertices), {} network joints; preset {}, ablations [{}]; stages {}",
        manifest.path.display(),
        data.train.len(),
        data.cameras.len(),
        if config.views > 0 {
            format!(", {} used", config.views)
        } else {
            String::new()
        },
        template.display(),
        data.template.vertex_count(),
        data.joints(),
        config.preset,
        config.ablation.names().join(", "),
        sched
            .iter()
            .map(|(s, n)| format!("{} {n}", s.name()))
            .collect::<Vec<_>>()
            .join(", ")
    );
    // SAFETY: see the `extern` block above; installing a handler has no other
    // preconditions, and the handler only sets `STOP`, which training polls.
    unsafe {
        signal(SIGINT, on_sigint);
    }
    let mut bar = progress::bar(0, "");
    let mut cb = |p: &Progress| match p {
        Progress::StageStart {
            stage,
            total,
            start,
        } => {
            bar = progress::bar(*total as u64, stage.name());
            bar.set_position(*start as u64);
        }
        Progress::Step(l) => {
            bar.inc(1);
            if l.step % 10 == 0 {
                bar.set_message(format!("{} {:.4}", l.stage, l.total));
            }
        }
        Progress::StageEnd(_) => bar.finish_and_clear(),
    };
    let mut options = TrainOptions::new(&args.run);
    options.resume = args.resume;
    options.stop = Some(&STOP);
    options.progress = Some(&mut cb);
    let outcome = train(&data, &config, options)?;
    let files = RunFiles::new(&args.run);
    match outcome {
        TrainOutcome::Interrupted { stage, step } => {
            println!(
                "interrupted: checkpoint at stage {} step {step} in {}; continue with --resume",
                stage.name(),
                files.checkpoint().display()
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
                files.dir.display(),
                t0.elapsed().as_secs_f64()
            );
        }
    }
    if !files.model().is_file() {
        bail!("training ended without {}", files.model().display());
    }
    Ok(())
}
