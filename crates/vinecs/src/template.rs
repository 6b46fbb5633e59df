//! `vinecs template`: the canonical template mesh from one frame of a capture,
//! written to `<run>/template/` (docs/template.md).

use crate::progress;
use anyhow::Result;
use std::path::PathBuf;
use vinecs_capture::Manifest;
use vinecs_run::RunDir;
use vinecs_template::{TemplateOptions, View, build_template};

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
    /// Views allowed to disagree with the others (missing or wrong masks): at most this
    /// many, and only when the masks cut the hull (docs/template.md).
    #[arg(long, default_value_t = 1)]
    tolerate: usize,
    /// Tolerate `--tolerate` views outright, even where every mask agrees (the hull is
    /// then fatter: each point needs only all but that many views).
    #[arg(long)]
    always_tolerate: bool,
    /// Skip photo-consistent carving.
    #[arg(long)]
    no_carve: bool,
    /// Photo-consistent normal search after meshing: how far inward each vertex looks for
    /// a depth its views agree on better, metres (0: off; docs/template.md).
    #[arg(long, default_value_t = 0.0)]
    normal_search: f32,
}

/// Loads the views of `frame` (all cameras, masks and images) with a progress bar.
pub fn load_views(manifest: &Manifest, frame: usize) -> Result<Vec<View>> {
    let bar = progress::bar(0, "views");
    let views = vinecs_template::load_views(manifest, frame, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
    Ok(views)
}

pub fn run(args: Args) -> Result<()> {
    let options = TemplateOptions {
        resolution: args.resolution,
        tolerated_misses: args.tolerate,
        adaptive_tolerance: !args.always_tolerate,
        target_vertices: args.vertices,
        photo_consistency: !args.no_carve,
        normal_search_range: args.normal_search,
        ..TemplateOptions::default()
    };
    let run = RunDir::new(&args.run);
    let bar = progress::bar(0, "views");
    let t = build_template(&args.capture, &run, args.frame, &options, &|done, total| {
        bar.set_length(total as u64);
        bar.set_position(done as u64);
    })?;
    bar.finish_and_clear();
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
    let least = r.mask_coverage.iter().copied().fold(1.0f32, f32::min);
    println!(
        "hull: {} of {} views may miss; the least covered mask is {:.1} % covered; {}",
        r.misses_tolerated,
        r.views,
        100.0 * least,
        match r.subpixel_views {
            0 => "binary masks (edges to half a pixel)".to_string(),
            n if n == r.views => "every mask has grey edges (placed within pixels)".to_string(),
            n => format!("{n} masks have grey edges (placed within pixels), the others are binary"),
        }
    );
    println!(
        "time: hull {:.1} s, carving {:.1} s, mesh {:.1} s, colours {:.1} s",
        r.seconds_hull, r.seconds_carve, r.seconds_mesh, r.seconds_colour
    );
    if r.normal_search.accepted > 0 {
        println!(
            "normal search: {} vertices found a more consistent depth; mean move {:.2} mm, max {:.1} mm",
            r.normal_search.accepted,
            r.normal_search.mean_move * 1e3,
            r.normal_search.max_move * 1e3
        );
    }
    // Synthetic and imported captures with a true template: how close the template is.
    let truth = Manifest::read(&args.capture)?.truth_template_path();
    if truth.is_file() {
        let m = vinecs_eval::chamfer(&t.mesh, &vinecs_geometry::read_mesh(&truth)?, 100_000, 7)?;
        println!(
            "against the true template {}: Chamfer {:.3} cm (M2S {:.3}, S2M {:.3})",
            truth.display(),
            m.chamfer_cm,
            m.m2s_cm,
            m.s2m_cm
        );
    }
    println!("wrote {}", run.template_mesh().display());
    Ok(())
}
