//! `vinecs report`: one self-contained HTML page about a run (config, loss curves,
//! metrics, overlays on the capture, error maps, weight heat maps, template views).
//! Sections whose stage has not run say "not available yet".

use anyhow::Result;
use std::path::PathBuf;
use std::time::Instant;
use vinecs_pipeline::{ReportRequest, write_run_report};

#[derive(clap::Args)]
pub struct Args {
    /// The run folder.
    run: PathBuf,
    /// The capture the run was made from (folder or capture.toml): overlays, skeleton, motion.
    #[arg(long)]
    capture: Option<PathBuf>,
    /// A motion for the heat maps' posed views (default: the capture's).
    #[arg(long)]
    motion: Option<PathBuf>,
    /// Output HTML file (default `<run>/report.html`).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Cameras to overlay.
    #[arg(long, default_value_t = 3)]
    cameras: usize,
    /// Image width in the page, pixels.
    #[arg(long, default_value_t = 360)]
    image_width: u32,
    /// Another run to list in the metrics table, as NAME=RUN (its eval/metrics.json), e.g.
    /// `--compare static=out/static-run`; repeatable.
    #[arg(long, value_parser = parse_compare)]
    compare: Vec<(String, PathBuf)>,
    /// Leave out the interactive 3D view (saves the inlined glb, about 1 MB).
    #[arg(long)]
    no_viewer: bool,
}

fn parse_compare(s: &str) -> Result<(String, PathBuf), String> {
    match s.split_once('=') {
        Some((name, run)) if !name.is_empty() && !run.is_empty() => {
            Ok((name.to_string(), PathBuf::from(run)))
        }
        _ => Err(format!(
            "`{s}`: expected NAME=RUN, e.g. static=out/static-run"
        )),
    }
}

pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    let request = ReportRequest {
        out: args.out,
        motion: args.motion,
        cameras: args.cameras,
        image_width: args.image_width,
        compare: args.compare,
        no_viewer: args.no_viewer,
    };
    let (out, bytes) = write_run_report(&args.run, args.capture.as_deref(), &request)?;
    println!(
        "wrote {} ({:.1} MB) in {:.2} s",
        out.display(),
        bytes as f64 / 1e6,
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}
