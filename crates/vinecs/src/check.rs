//! `vinecs check <capture>`: validates a capture before training.

use anyhow::{Result, bail};
use std::path::PathBuf;
use vinecs_import::check::{CheckOptions, Severity, check_capture};

#[derive(clap::Args)]
pub struct Args {
    /// The capture folder or capture.toml.
    capture: PathBuf,
    /// Folder for pictures of flagged cameras (default: <capture>/check).
    #[arg(long)]
    pictures: Option<PathBuf>,
    /// Largest motion/image frame offset scanned.
    #[arg(long, default_value_t = 6)]
    max_shift: usize,
    /// Largest accepted per-camera misalignment in pixels.
    #[arg(long, default_value_t = 2.5)]
    pixel_tolerance: f64,
}

pub fn run(args: Args) -> Result<()> {
    let root = if args.capture.is_dir() {
        args.capture.clone()
    } else {
        args.capture.parent().map(PathBuf::from).unwrap_or_default()
    };
    let options = CheckOptions {
        pictures: Some(args.pictures.unwrap_or_else(|| root.join("check"))),
        max_shift: args.max_shift,
        pixel_tolerance: args.pixel_tolerance,
        ..Default::default()
    };
    let report = check_capture(&args.capture, &options)?;
    for a in &report.alignments {
        println!(
            "camera {}: best alignment shift ({:+.0}, {:+.0}) px, {:.0}% of skeleton points inside the masks",
            a.camera,
            a.best_shift[0],
            a.best_shift[1],
            100.0 * a.inside
        );
    }
    for f in &report.findings {
        let tag = match f.severity {
            Severity::Error => "error",
            Severity::Warning => "warning",
        };
        match &f.picture {
            Some(p) => println!("{tag}: {} (picture: {})", f.message, p.display()),
            None => println!("{tag}: {}", f.message),
        }
    }
    if !report.ok() {
        bail!("the capture has problems (see above)");
    }
    println!("ok: {}", args.capture.display());
    Ok(())
}
