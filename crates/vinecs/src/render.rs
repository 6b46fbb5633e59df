//! `vinecs render`: a shaded picture of a mesh from one capture camera, optionally
//! blended over a captured image.

use crate::rigged::read_mesh;
use anyhow::{Context, Result, bail};
use std::path::{Path, PathBuf};
use vinecs_capture::Camera;
use vinecs_capture::calibration;
use vinecs_capture::image::{RgbImage, read_rgb, resize_rgb, write_rgb};
use vinecs_geometry::Mesh;
use vinecs_geometry::normals::vertex_normals;
use vinecs_raster::{Albedo, Background, Shading, overlay, render};

#[derive(clap::Args)]
pub struct Args {
    /// The mesh: OBJ (with its texture, if its material names one) or PLY.
    #[arg(long)]
    mesh: PathBuf,
    /// Scale from the mesh file's units to metres (0.001 for millimetres).
    #[arg(long, default_value_t = 1.0)]
    mesh_scale: f32,
    /// Cameras: native `cameras.json` or Skeletool `.calibration`.
    #[arg(long)]
    cameras: PathBuf,
    /// The camera to render from: its name, or its index in the file (default: the first).
    #[arg(long)]
    camera: Option<String>,
    /// A captured image to blend the render over (resized to the render size if needed).
    #[arg(long)]
    overlay: Option<PathBuf>,
    /// Opacity of the mesh over `--overlay`.
    #[arg(long, default_value_t = 0.6)]
    alpha: f32,
    /// Output PNG.
    #[arg(long, default_value = "render.png")]
    out: PathBuf,
    /// Output width (default: the camera's; with only one of width/height the other
    /// keeps the camera's aspect ratio).
    #[arg(long)]
    width: Option<u32>,
    /// Output height.
    #[arg(long)]
    height: Option<u32>,
    /// Cast shadows from the lights.
    #[arg(long)]
    shadows: bool,
    /// Colour each vertex by its distance to this mesh (an error map with a colour bar
    /// in cm) instead of the mesh's own colours.
    #[arg(long)]
    error_to: Option<PathBuf>,
    /// Top of the error map's colour scale, cm.
    #[arg(long, default_value_t = 2.0)]
    error_max: f32,
}

/// Mid grey for meshes with neither colours nor a texture.
const NEUTRAL_GREY: [f32; 3] = [0.7; 3];

pub fn run(args: Args) -> Result<()> {
    if !(0.0..=1.0).contains(&args.alpha) {
        bail!("--alpha {} must lie in [0, 1]", args.alpha);
    }
    let mut mesh = read_mesh(&args.mesh)?;
    if mesh.triangles.is_empty() {
        bail!("{}: the mesh has no triangles", args.mesh.display());
    }
    mesh.validate()
        .map_err(|m| anyhow::anyhow!("{}: {m}", args.mesh.display()))?;
    if args.mesh_scale != 1.0 {
        let s = args.mesh_scale;
        mesh.positions
            .iter_mut()
            .for_each(|p| *p = p.map(|c| c * s));
    }
    let cameras = calibration::read_cameras(&args.cameras)?;
    let camera = pick_camera(&cameras, args.camera.as_deref(), &args.cameras)?;
    let camera = output_camera(&camera, args.width, args.height)?;

    if let Some(truth_path) = &args.error_to {
        let truth = read_mesh(truth_path)?;
        let bvh = vinecs_geometry::TriangleBvh::new(&truth.positions, &truth.triangles);
        let errors = vinecs_eval::vertex_errors_cm(&mesh, &bvh);
        let style = vinecs_eval::ErrorMapStyle {
            max_cm: args.error_max,
            ..vinecs_eval::ErrorMapStyle::default()
        };
        let picture = vinecs_eval::render_error_map(&camera, &mesh, &errors, &style);
        write_rgb(&args.out, &picture)?;
        return Ok(());
    }
    let normals = match &mesh.normals {
        Some(n) if n.len() == mesh.positions.len() => n.clone(),
        _ => vertex_normals(&mesh),
    };
    let texture = load_texture(&mesh)?;
    let albedo = match (&mesh.colors, &texture, &mesh.uvs) {
        (Some(c), _, _) => Albedo::Vertex(c),
        (None, Some(image), Some(uvs)) => Albedo::Texture { image, uvs },
        _ => Albedo::Constant(NEUTRAL_GREY),
    };
    let mut shading = Shading::studio(&camera);
    shading.shadows = args.shadows;

    let captured = match &args.overlay {
        Some(path) => {
            let img = read_rgb(path)?;
            Some(
                if img.width != camera.width || img.height != camera.height {
                    resize_rgb(&img, camera.width, camera.height)
                } else {
                    img
                },
            )
        }
        None => None,
    };
    let background = Background::Color([0.0; 3]);
    let rendered = render(
        &camera,
        &mesh.positions,
        &mesh.triangles,
        &normals,
        albedo,
        &shading,
        &background,
    );
    let picture = match &captured {
        Some(base) => overlay(
            base,
            &rendered.color,
            &rendered.raster.coverage(),
            args.alpha,
        ),
        None => rendered.color,
    };
    write_rgb(&args.out, &picture)?;
    tracing::info!(
        camera = %camera.name,
        covered = rendered.raster.covered_count(),
        out = %args.out.display(),
        "rendered"
    );
    Ok(())
}

/// The camera named `which` (or at that index), default the first.
fn pick_camera(cameras: &[Camera], which: Option<&str>, path: &Path) -> Result<Camera> {
    let Some(first) = cameras.first() else {
        bail!("{}: the file has no cameras", path.display());
    };
    let Some(which) = which else {
        return Ok(first.clone());
    };
    if let Some(c) = cameras.iter().find(|c| c.name == which) {
        return Ok(c.clone());
    }
    if let Ok(i) = which.parse::<usize>() {
        return cameras.get(i).cloned().with_context(|| {
            format!(
                "{}: camera index {i} out of range ({} cameras)",
                path.display(),
                cameras.len()
            )
        });
    }
    let names: Vec<&str> = cameras.iter().map(|c| c.name.as_str()).collect();
    bail!(
        "{}: no camera named `{which}` (cameras: {})",
        path.display(),
        names.join(", ")
    )
}

/// The camera resized to the requested output size.
fn output_camera(camera: &Camera, width: Option<u32>, height: Option<u32>) -> Result<Camera> {
    let aspect = camera.height as f64 / camera.width as f64;
    let (w, h) = match (width, height) {
        (None, None) => return Ok(camera.clone()),
        (Some(w), Some(h)) => (w, h),
        (Some(w), None) => (w, ((w as f64 * aspect).round() as u32).max(1)),
        (None, Some(h)) => (((h as f64 / aspect).round() as u32).max(1), h),
    };
    if w == 0 || h == 0 || w > 16384 || h > 16384 {
        bail!("output size {w}x{h} must be between 1 and 16384 pixels a side");
    }
    Ok(camera.resized(w, h))
}

/// The mesh's texture image when it has one and UVs to use it.
fn load_texture(mesh: &Mesh) -> Result<Option<RgbImage>> {
    match (&mesh.texture, &mesh.uvs) {
        (Some(path), Some(uvs)) if uvs.triangles.len() == mesh.triangles.len() => {
            let img = read_rgb(path)
                .with_context(|| format!("reading the mesh texture {}", path.display()))?;
            Ok(Some(img))
        }
        _ => Ok(None),
    }
}
