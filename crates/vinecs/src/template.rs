//! `vinecs template`: the canonical template mesh from one frame of a capture,
//! written to `<run>/template/` (docs/template.md).

use crate::progress;
use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use serde_json::json;
use std::path::{Path, PathBuf};
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras;
use vinecs_capture::image::{read_mask, read_rgb};
use vinecs_geometry::io::write_bytes_atomic;
use vinecs_geometry::{PlyFormat, write_ply};
use vinecs_template::{Template, TemplateOptions, View, reconstruct};

#[derive(clap::Args)]
pub struct Args {
    /// Capture folder or its capture.toml.
    capture: PathBuf,
    /// Run folder; the template goes to `<run>/template/mesh.ply`.
    #[arg(long)]
    run: PathBuf,
    /// Frame to reconstruct (default: the capture's canonical frame).
    #[arg(long)]
    frame: Option<usize>,
    /// Grid cells along the subject's longest side.
    #[arg(long, default_value_t = 256)]
    resolution: usize,
    /// Vertices after decimation.
    #[arg(long, default_value_t = 2500)]
    vertices: usize,
    /// Views allowed to disagree with the others (missing or wrong masks).
    #[arg(long, default_value_t = 1)]
    tolerate: usize,
    /// Skip photo-consistent carving.
    #[arg(long)]
    no_carve: bool,
}

/// The template file of a run.
pub fn template_path(run: &Path) -> PathBuf {
    run.join("template").join("mesh.ply")
}

/// Loads the views of `frame` (all cameras, masks and images) from a capture.
pub fn load_views(manifest: &Manifest, frame: usize) -> Result<Vec<View>> {
    let cameras = read_cameras(&manifest.cameras)?;
    let bar = progress::bar(cameras.len() as u64, "views");
    let views = cameras
        .into_par_iter()
        .map(|camera| {
            let mask = read_mask(&manifest.frame_path(&manifest.masks, &camera.name, frame))?;
            let image_path = manifest.frame_path(&manifest.images, &camera.name, frame);
            let image = read_rgb(&image_path)?;
            if (image.width, image.height) != (camera.width, camera.height) {
                bail!(
                    "{}: image is {}x{} but camera {} is {}x{}",
                    image_path.display(),
                    image.width,
                    image.height,
                    camera.name,
                    camera.width,
                    camera.height
                );
            }
            bar.inc(1);
            Ok(View {
                camera,
                mask,
                image: Some(image),
            })
        })
        .collect::<Result<Vec<_>>>()?;
    bar.finish_and_clear();
    Ok(views)
}

/// Reconstructs and writes the template of a capture into a run folder.
pub fn build(
    capture: &Path,
    run: &Path,
    frame: Option<usize>,
    options: &TemplateOptions,
) -> Result<Template> {
    let manifest = Manifest::read(capture)?;
    let frame = frame.unwrap_or(manifest.canonical_frame);
    let views = load_views(&manifest, frame)?;
    let template = reconstruct(&views, options)
        .with_context(|| format!("template of {} frame {frame}", manifest.path.display()))?;
    write_ply(
        &template_path(run),
        &template.mesh,
        PlyFormat::BinaryLittleEndian,
    )?;
    let meta = json!({
        "capture": manifest.path.display().to_string(),
        "frame": frame,
        "options": options,
        "report": template.report,
        "vertices": template.mesh.vertex_count(),
        "triangles": template.mesh.triangle_count(),
    });
    write_bytes_atomic(
        &run.join("template").join("template.json"),
        serde_json::to_string_pretty(&meta)?.as_bytes(),
    )?;
    Ok(template)
}

pub fn run(args: Args) -> Result<()> {
    let options = TemplateOptions {
        resolution: args.resolution,
        tolerated_misses: args.tolerate,
        target_vertices: args.vertices,
        photo_consistency: !args.no_carve,
        ..TemplateOptions::default()
    };
    let t = build(&args.capture, &args.run, args.frame, &options)?;
    let r = &t.report;
    println!(
        "template: {} vertices from {} views ({}x{}x{} grid, {:.1} mm voxels, {} points carved){}",
        t.mesh.vertex_count(),
        r.views,
        r.grid[0],
        r.grid[1],
        r.grid[2],
        r.voxel_size * 1000.0,
        r.carved_points,
        if r.colours.fallback {
            ", colours unreliable: grey"
        } else {
            ""
        }
    );
    println!(
        "time: hull {:.1} s, carving {:.1} s, mesh {:.1} s, colours {:.1} s",
        r.seconds_hull, r.seconds_carve, r.seconds_mesh, r.seconds_colour
    );
    println!("wrote {}", template_path(&args.run).display());
    Ok(())
}
