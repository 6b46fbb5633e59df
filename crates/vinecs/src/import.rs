//! `vinecs import <kind> <source> --out <capture>`: a studio layout to a vinecs capture.

use anyhow::{Result, bail};
use std::path::PathBuf;
use vinecs_capture::FrameRange;
use vinecs_import::foreground::{BackgroundOptions, ChromaOptions, ForegroundMethod, MixSpace};
use vinecs_import::{self as import, EdgeBackground, ImportOptions, write_capture_with_progress};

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
    /// Give the masks anti-aliased (partly covered) edges read from the images, against
    /// `plates` (the --backgrounds folder) or one background colour `R,G,B` (sRGB in
    /// [0, 1], e.g. 0,0,0 for renders over black); docs/import.md.
    #[arg(long)]
    soft_edges: Option<String>,
    /// Where the images mix subject and background at the edges, for --soft-edges:
    /// `linear` (a camera; the default) or `srgb` (an 8-bit render composited afterwards).
    #[arg(long, default_value = "linear")]
    mix_in: String,
}

/// `plates` or `R,G,B` in [0, 1].
fn parse_edge_background(text: &str) -> Result<EdgeBackground> {
    if text == "plates" {
        return Ok(EdgeBackground::Plates);
    }
    let parts: Vec<f32> = text
        .split(',')
        .map(|p| p.trim().parse::<f32>())
        .collect::<Result<_, _>>()
        .map_err(|_| anyhow::anyhow!("--soft-edges `{text}`: use `plates` or R,G,B in [0, 1]"))?;
    match parts[..] {
        [r, g, b] if [r, g, b].iter().all(|c| (0.0..=1.0).contains(c)) => {
            Ok(EdgeBackground::Colour([r, g, b]))
        }
        _ => bail!("--soft-edges `{text}`: use `plates` or three numbers R,G,B in [0, 1]"),
    }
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
    let mix_space = match args.mix_in.as_str() {
        "linear" => MixSpace::Linear,
        "srgb" => MixSpace::Srgb,
        o => bail!("unknown --mix-in `{o}` (use linear or srgb)"),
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
        soft_edges: args
            .soft_edges
            .as_deref()
            .map(|t| Ok::<_, anyhow::Error>((parse_edge_background(t)?, mix_space)))
            .transpose()?,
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
