//! `vinecs synth`: generate a synthetic multi-view capture with exact ground truth.

use crate::progress;
use anyhow::{Context, Result};
use std::path::PathBuf;
use std::time::Instant;
use vinecs_synth::{CharacterSpec, Deformation, Preset, load_character, preset};

#[derive(clap::Args)]
pub struct Args {
    /// Preset: tiny (tests, seconds), default (the demo), skirt (loose clothing), ddc (the real ddc character from the shared data), default-cmu, skirt-cmu, default-walk, skirt-walk, default-sword, skirt-sword (a shared BVH clip retargeted; train on its first 70 %, test on the rest).
    #[arg(long, default_value = "default")]
    preset: Preset,
    /// Output capture folder (replaced when it holds an earlier synthetic capture).
    #[arg(long)]
    out: PathBuf,
    /// Seed: the same seed gives the same capture, byte for byte.
    #[arg(long)]
    seed: Option<u64>,
    /// The shared data folder (ddc preset; default $VINECS_TEST_DATA or ../shared/data).
    #[arg(long)]
    data: Option<PathBuf>,
    /// A Skeletool `.character` to use instead of the preset's character.
    #[arg(long)]
    character: Option<PathBuf>,
    /// Number of cameras.
    #[arg(long)]
    views: Option<usize>,
    /// Write the skeleton and motion as one BVH file (centimetres, degrees) instead of
    /// Skeletool files, as a mocap pipeline would.
    #[arg(long)]
    bvh: bool,
    /// Image width in pixels.
    #[arg(long)]
    width: Option<u32>,
    /// Image height in pixels.
    #[arg(long)]
    height: Option<u32>,
    /// Horizontal field of view in degrees.
    #[arg(long)]
    fov: Option<f64>,
    /// Camera layout: ring or dome.
    #[arg(long)]
    layout: Option<String>,
    /// Number of training frames (frame 0 is the canonical pose).
    #[arg(long)]
    train_frames: Option<usize>,
    /// Number of test frames.
    #[arg(long)]
    test_frames: Option<usize>,
    /// Ground-truth deformation: lbs, dqs, correctives (LBS + pose-dependent correctives and skirt blending), correctives-dqs.
    #[arg(long)]
    deformation: Option<Deformation>,
    /// Motion amplitude in [0, 1] (random motions).
    #[arg(long)]
    amplitude: Option<f64>,
    /// Gaussian image noise sigma ([0,1] intensities).
    #[arg(long)]
    image_noise: Option<f32>,
    /// Mask boundary noise: random erosion/dilation radius up to this many pixels per view and frame.
    #[arg(long)]
    mask_noise: Option<f32>,
    /// Samples per pixel side behind each mask pixel's grey level (default 4: anti-aliased
    /// masks, as a matting step gives); 1 writes binary masks, as before.
    #[arg(long)]
    mask_coverage: Option<u32>,
    /// Pose jitter sigma (radians) added to the written motion's non-root DOFs.
    #[arg(long)]
    pose_noise: Option<f64>,
    /// Textured background instead of a plain colour.
    #[arg(long)]
    textured_background: bool,
    /// Turn cast shadows off.
    #[arg(long)]
    no_shadows: bool,
    /// Also write a contact sheet PNG: every view of one frame, then camera 0's mask and label image.
    #[arg(long)]
    contact_sheet: Option<PathBuf>,
    /// The frame of the contact sheet (default: the first test frame).
    #[arg(long)]
    contact_sheet_frame: Option<usize>,
}

impl Args {
    /// A preset's capture into `out`, every other setting the preset's.
    pub fn preset(name: &str, out: &std::path::Path) -> Result<Self> {
        Ok(Args {
            preset: name.parse().map_err(anyhow::Error::msg)?,
            out: out.to_path_buf(),
            seed: None,
            data: None,
            character: None,
            views: None,
            bvh: false,
            width: None,
            height: None,
            fov: None,
            layout: None,
            train_frames: None,
            test_frames: None,
            deformation: None,
            amplitude: None,
            image_noise: None,
            mask_noise: None,
            mask_coverage: None,
            pose_noise: None,
            textured_background: false,
            no_shadows: false,
            contact_sheet: None,
            contact_sheet_frame: None,
        })
    }
}

/// A colour per LIP label id, for looking at label images.
fn label_colour(l: u8) -> [f32; 3] {
    if l == 0 {
        return [0.0; 3];
    }
    let h = (l as u32).wrapping_mul(2654435761);
    [
        0.25 + 0.75 * ((h >> 8) & 255) as f32 / 255.0,
        0.25 + 0.75 * ((h >> 16) & 255) as f32 / 255.0,
        0.25 + 0.75 * ((h >> 24) & 255) as f32 / 255.0,
    ]
}

fn write_contact_sheet(out: &std::path::Path, sheet: &std::path::Path, frame: usize) -> Result<()> {
    use vinecs_capture::image::{read_labels, read_mask, read_rgb, write_rgb};
    let m = vinecs_capture::Manifest::read(out)?;
    let cams = vinecs_capture::calibration::read_cameras(&m.cameras)?;
    let mut tiles = Vec::new();
    for c in &cams {
        tiles.push(read_rgb(&m.frame_path(&m.images, &c.name, frame))?);
    }
    let c0 = &cams[0].name;
    tiles.push(
        read_mask(&m.frame_path(&m.masks, c0, frame))?.map(|b| if b { [1.0; 3] } else { [0.0; 3] }),
    );
    if let Some(lp) = &m.labels {
        let p = m.frame_path(lp, c0, frame);
        if p.exists() {
            tiles.push(read_labels(&p)?.map(label_colour));
        }
    }
    let columns = (tiles.len() as f64).sqrt().ceil() as usize;
    write_rgb(sheet, &vinecs_synth::contact_sheet(&tiles, columns.max(1)))?;
    Ok(())
}

pub fn run(args: Args) -> Result<()> {
    let (mut options, mut spec) = preset(args.preset, args.data.as_deref());
    if let Some(c) = args.character {
        spec = CharacterSpec::File(c);
    }
    if let Some(s) = args.seed {
        options.seed = s;
    }
    options.bvh |= args.bvh;
    let rig = &mut options.rig;
    if let Some(v) = args.views {
        anyhow::ensure!(v > 0, "--views must be at least 1");
        rig.views = v;
    }
    if let Some(w) = args.width {
        rig.width = w;
    }
    if let Some(h) = args.height {
        rig.height = h;
    }
    if let Some(f) = args.fov {
        anyhow::ensure!(f > 1.0 && f < 170.0, "--fov must be in (1, 170) degrees");
        rig.fov_x_degrees = f;
    }
    if let Some(l) = args.layout {
        rig.layout = match l.as_str() {
            "ring" => vinecs_synth::rig_cameras::RigLayout::Ring,
            "dome" => vinecs_synth::rig_cameras::RigLayout::Dome,
            _ => anyhow::bail!("unknown --layout `{l}` (ring, dome)"),
        };
    }
    anyhow::ensure!(
        rig.width >= 8 && rig.height >= 8,
        "images must be at least 8×8 pixels"
    );
    if let Some(n) = args.train_frames {
        anyhow::ensure!(n >= 1, "--train-frames must be at least 1");
        options.train.set_frames(n);
    }
    if let Some(n) = args.test_frames {
        options.test.set_frames(n);
    }
    if let Some(d) = args.deformation {
        options.deformation = d;
    }
    if let Some(a) = args.amplitude {
        for m in [&mut options.train, &mut options.test] {
            if let vinecs_synth::MotionSpec::Random { options, .. } = m {
                options.amplitude = a;
            }
        }
    }
    if let Some(n) = args.mask_coverage {
        anyhow::ensure!((1..=16).contains(&n), "--mask-coverage must be in 1..=16");
        options.mask_coverage = n;
    }
    if let Some(s) = args.image_noise {
        options.noise.image_sigma = s;
    }
    if let Some(r) = args.mask_noise {
        options.noise.mask_radius = r;
    }
    if let Some(p) = args.pose_noise {
        options.noise.pose_sigma = p;
    }
    if args.textured_background {
        options.background = vinecs_synth::render::BackgroundKind::Textured;
    }
    if args.no_shadows {
        options.lighting.shadows = false;
    }

    let start = Instant::now();
    let character = load_character(&spec).context("loading the character")?;
    let bar = progress::bar(1, "synth");
    let report = vinecs_synth::generate(&character, &options, &args.out, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })
    .with_context(|| format!("generating {}", args.out.display()))?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    println!(
        "{}: preset {}, {} views of {}×{}, {} train + {} test frames, {} vertices, deformation {}, {:.1} s",
        args.out.display(),
        options.preset,
        report.views,
        options.rig.width,
        options.rig.height,
        report.train_frames,
        report.test_frames,
        report.vertices,
        options.deformation.name(),
        secs
    );
    println!(
        "GT vs plain LBS over the test frames: mean {:.2} mm, p95 {:.2} mm, max {:.2} mm",
        report.lbs_vs_gt.mean_mm, report.lbs_vs_gt.p95_mm, report.lbs_vs_gt.max_mm
    );
    for (mode, d) in &report.modes_vs_lbs {
        println!(
            "  {mode:>16} vs LBS: mean {:.2} mm, max {:.2} mm",
            d.mean_mm, d.max_mm
        );
    }
    if let Some(sheet) = &args.contact_sheet {
        let last = report.train_frames + report.test_frames - 1;
        let frame = args
            .contact_sheet_frame
            .unwrap_or(report.train_frames.min(last));
        write_contact_sheet(&args.out, sheet, frame).context("writing the contact sheet")?;
        println!("contact sheet of frame {frame}: {}", sheet.display());
    }
    Ok(())
}
