//! `vinecs import <kind> <source> --out <capture>`: a studio layout to a vinecs capture.

use anyhow::{Result, bail};
use std::path::PathBuf;
use vinecs_capture::FrameRange;
use vinecs_import::foreground::{BackgroundOptions, ChromaOptions, ForegroundMethod};
use vinecs_import::{self as import, ImportOptions, write_capture_with_progress};

#[derive(clap::Args)]
pub struct Args {
    /// The layout: dynacap, zju, easymocap, neus or folder (see docs/import.md).
    kind: String,
    /// The source folder.
    source: PathBuf,
    /// The capture folder to write.
    #[arg(long)]
    out: PathBuf,
    /// Source frames to import, half-open, e.g. 0..200 (default: all).
    #[arg(long)]
    frames: Option<String>,
    /// Keep every N-th frame.
    #[arg(long, default_value_t = 1)]
    stride: usize,
    /// The last N imported frames become the test range.
    #[arg(long, default_value_t = 0)]
    test_frames: usize,
    /// Make masks: `background` (needs --backgrounds) or `chroma`.
    #[arg(long)]
    foreground: Option<String>,
    /// Recompute masks even when the source has some.
    #[arg(long)]
    force_foreground: bool,
    /// Folder of clean background plates named <camera>.png.
    #[arg(long)]
    backgrounds: Option<PathBuf>,
    /// Skeleton (.skeleton or .bvh) when the layout has none or to override it.
    #[arg(long)]
    skeleton: Option<PathBuf>,
    /// Motion (.motion or .bvh) when the layout has none or to override it.
    #[arg(long)]
    motion: Option<PathBuf>,
    /// Size of one unit of the source's camera translations in metres (NeuS: the
    /// world_mat unit; e.g. 0.001 for OpenCV JSON or EasyMocap files in millimetres).
    #[arg(long, default_value_t = 1.0)]
    units_to_metres: f64,
    /// Import only these cameras, comma-separated (e.g. cam00,cam02), in this order.
    #[arg(long, value_delimiter = ',')]
    cameras: Option<Vec<String>>,
}

pub fn run(args: Args) -> Result<()> {
    if !(args.units_to_metres.is_finite() && args.units_to_metres > 0.0) {
        bail!(
            "--units-to-metres must be a positive number, found {}",
            args.units_to_metres
        );
    }
    let mut source = match args.kind.as_str() {
        "dynacap" | "skeletool" => import::dynacap(&args.source)?,
        "zju" | "zju-mocap" => import::zju(&args.source)?,
        "easymocap" => import::easymocap(&args.source)?,
        "neus" | "idr" => import::neus(&args.source, args.units_to_metres)?,
        "folder" => import::folder(&args.source)?,
        k => bail!("unknown layout `{k}` (use dynacap, zju, easymocap, neus or folder)"),
    };
    if !matches!(args.kind.as_str(), "neus" | "idr") && args.units_to_metres != 1.0 {
        source.scale_translations(args.units_to_metres);
    }
    let frames = args
        .frames
        .as_deref()
        .map(|f| f.parse::<FrameRange>())
        .transpose()
        .map_err(anyhow::Error::msg)?;
    let foreground = match args.foreground.as_deref() {
        None => None,
        Some("background") => Some(ForegroundMethod::Background(BackgroundOptions::default())),
        Some("chroma") => Some(ForegroundMethod::Chroma(ChromaOptions::default())),
        Some(o) => bail!("unknown --foreground `{o}` (use background or chroma)"),
    };
    let options = ImportOptions {
        frames,
        stride: args.stride,
        test_frames: args.test_frames,
        foreground,
        force_foreground: args.force_foreground,
        backgrounds: args.backgrounds,
        skeleton: args.skeleton,
        motion: args.motion,
        units_to_metres: args.units_to_metres,
        cameras: args.cameras,
    };
    let started = std::time::Instant::now();
    let bar = crate::progress::bar(source.cameras.len() as u64, "cameras");
    let r = write_capture_with_progress(&source, &args.out, &options, &|done, _| {
        bar.set_position(done as u64)
    })?;
    bar.finish_and_clear();
    for w in &r.warnings {
        eprintln!("warning: {w}");
    }
    println!(
        "wrote {}: {} cameras, {} frames; {} files referenced, {} written; undistorted: {}; {} ground-truth meshes; {:.1} s",
        r.manifest.display(),
        r.cameras,
        r.frames,
        r.referenced,
        r.written,
        if r.undistorted.is_empty() {
            "none".to_string()
        } else {
            r.undistorted.join(", ")
        },
        r.truth,
        started.elapsed().as_secs_f64()
    );
    for o in &r.overlays {
        println!("foreground overlay: {}", o.display());
    }
    Ok(())
}
