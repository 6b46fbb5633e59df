//! The canonical template from one capture frame (DESIGN.md §4.1): a visual hull of
//! the frame's masks that tolerates a few wrong views, photo-consistent carving of
//! the concavities silhouettes cannot show, an isosurface, cleanup (largest
//! component, Taubin smoothing), decimation to the configured vertex count, and
//! vertex colours from the views that see each vertex.

mod carve;
mod colour;
mod hull;
pub mod photo;
mod posed;
mod stage;

pub use colour::{ColourReport, vertex_colours};
pub use hull::{HullField, silhouette_field};
pub use posed::PosedCarving;
pub use stage::{TemplateRecord, TemplateStageError, build_template, load_masks, load_views};

use std::time::Instant;
use vinecs_capture::Camera;
use vinecs_capture::image::{Coverage, Mask, RgbImage};
use vinecs_geometry::Mesh;
use vinecs_geometry::isosurface::{
    ScalarGrid, largest_component, marching_tetrahedra, taubin_smooth,
};
use vinecs_geometry::{MeshTopology, decimate::decimate};

/// One calibrated view of the canonical frame.
#[derive(Clone, Debug)]
pub struct View {
    pub camera: Camera,
    /// Foreground mask, the camera's size.
    pub mask: Mask,
    /// The mask's coverage (alpha matte) when it has partly covered pixels: the hull then
    /// places the silhouette's edges within pixels. `mask` is this coverage above ½.
    pub coverage: Option<Coverage>,
    /// The captured image (sRGB in [0, 1]), when there is one: needed for carving and colours.
    pub image: Option<RgbImage>,
}

/// Settings of the reconstruction; the defaults are the CPU configuration.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TemplateOptions {
    /// Grid cells along the longest side of the subject's bounding box.
    pub resolution: usize,
    /// Views allowed to disagree with the others (missing or wrong masks): the most,
    /// with `adaptive_tolerance`, else always.
    pub tolerated_misses: usize,
    /// Start the hull from every view and tolerate one more miss at a time, up to
    /// `tolerated_misses`, only while it leaves more than one view's mask uncovered (a
    /// mask that cut the subject). Records written before it read as off.
    #[serde(default)]
    pub adaptive_tolerance: bool,
    /// Vertex count after decimation.
    pub target_vertices: usize,
    /// Taubin smoothing iterations on the isosurface.
    pub smoothing_iterations: usize,
    /// Whether to carve photo-inconsistent voxels.
    pub photo_consistency: bool,
    /// Largest colour standard deviation (sRGB units) of a surface voxel seen by several views.
    pub carve_threshold: f32,
    /// Carving passes (each re-meshes and re-tests the new surface).
    pub carve_passes: usize,
    /// Photo-consistent normal search after meshing ([`photo::normal_search`]): how far
    /// inward each vertex looks, metres (0: off).
    pub normal_search_range: f32,
    /// Depths tested along that range.
    pub normal_search_steps: usize,
    /// A vertex moves only where its best depth's colour spread is below this fraction
    /// of the surface's.
    pub normal_search_gain: f32,
}

impl Default for TemplateOptions {
    fn default() -> Self {
        TemplateOptions {
            resolution: 256,
            tolerated_misses: 1,
            adaptive_tolerance: true,
            target_vertices: 2500,
            smoothing_iterations: 10,
            photo_consistency: true,
            carve_threshold: 0.1,
            carve_passes: 4,
            normal_search_range: 0.0,
            normal_search_steps: 13,
            normal_search_gain: 0.7,
        }
    }
}

/// What a reconstruction measured on its way.
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[serde(default)]
pub struct TemplateReport {
    pub views: usize,
    /// Views whose mask has grey (partly covered) edges, placed within pixels.
    #[serde(default)]
    pub subpixel_views: usize,
    /// Grid points along x, y, z.
    pub grid: [usize; 3],
    /// Grid spacing, metres.
    pub voxel_size: f32,
    /// Subject bounds found by the coarse pass, metres.
    pub bounds_min: [f32; 3],
    pub bounds_max: [f32; 3],
    /// Views the hull was allowed to miss (see [`TemplateOptions::adaptive_tolerance`]).
    pub misses_tolerated: usize,
    /// Per view, the fraction of its mask the hull covers, before carving.
    pub mask_coverage: Vec<f32>,
    /// Grid points carved by photo-consistency, over all passes.
    pub carved_points: usize,
    /// Vertices of the isosurface before decimation.
    pub isosurface_vertices: usize,
    /// The photo-consistent normal search (zeros when off).
    pub normal_search: photo::NormalSearchReport,
    pub colours: ColourReport,
    /// Wall time of each step, seconds.
    pub seconds_hull: f64,
    pub seconds_carve: f64,
    pub seconds_mesh: f64,
    pub seconds_colour: f64,
}

/// A reconstructed template: closed manifold mesh with vertex colours, and its report.
#[derive(Clone, Debug)]
pub struct Template {
    pub mesh: Mesh,
    pub report: TemplateReport,
}

/// Why a template could not be built.
#[derive(Debug, thiserror::Error)]
pub enum TemplateError {
    #[error("no views")]
    NoViews,
    #[error("camera {camera}: mask is {mask_w}x{mask_h} but the camera is {cam_w}x{cam_h}")]
    MaskSize {
        camera: String,
        mask_w: u32,
        mask_h: u32,
        cam_w: u32,
        cam_h: u32,
    },
    #[error("{empty} of {views} masks are empty ({cameras}), more than the {tolerated} tolerated")]
    EmptyMasks {
        empty: usize,
        views: usize,
        cameras: String,
        tolerated: usize,
    },
    #[error(
        "the masks do not agree on any volume: the visual hull is empty (check the calibration)"
    )]
    EmptyHull,
    #[error("the reconstructed surface is not a closed manifold: {0}")]
    NotManifold(String),
    #[error("decimation failed: {0}")]
    Decimation(String),
}

/// Reconstructs the template from the views of one frame.
pub fn reconstruct(views: &[View], options: &TemplateOptions) -> Result<Template, TemplateError> {
    let (field, report) = carved_hull(views, options)?;
    surface_from(&field, views, options, report)
}

/// The first half of [`reconstruct`]: the tolerant hull's field of one frame's views,
/// photo-consistently carved, and the report so far.
pub fn carved_hull(
    views: &[View],
    options: &TemplateOptions,
) -> Result<(HullField, TemplateReport), TemplateError> {
    check_views(views, options)?;
    let mut report = TemplateReport {
        views: views.len(),
        subpixel_views: views.iter().filter(|v| v.coverage.is_some()).count(),
        ..Default::default()
    };

    let t = Instant::now();
    let (mut field, misses, coverage) = tolerant_hull(views, options)?;
    (report.misses_tolerated, report.mask_coverage) = (misses, coverage);
    report.grid = field.grid.dims;
    report.voxel_size = field.grid.spacing;
    report.bounds_min = field.bounds.0;
    report.bounds_max = field.bounds.1;
    report.seconds_hull = t.elapsed().as_secs_f64();

    let t = Instant::now();
    if options.photo_consistency && views.iter().filter(|v| v.image.is_some()).count() >= 2 {
        report.carved_points = carve::carve(&mut field, views, options);
    }
    report.seconds_carve = t.elapsed().as_secs_f64();
    Ok((field, report))
}

/// The second half of [`reconstruct`]: the field's isosurface, cleaned and decimated,
/// and its vertex colours from `views`.
pub fn surface_from(
    field: &HullField,
    views: &[View],
    options: &TemplateOptions,
    mut report: TemplateReport,
) -> Result<Template, TemplateError> {
    let t = Instant::now();
    let (mut mesh, isosurface_vertices) = surface_of(&field.grid, options)?;
    report.isosurface_vertices = isosurface_vertices;
    mesh.recompute_normals();
    if options.normal_search_range > 0.0 {
        report.normal_search = photo::normal_search(&mut mesh, views, options);
    }
    report.seconds_mesh = t.elapsed().as_secs_f64();

    let t = Instant::now();
    let (colors, colour_report) = vertex_colours(&mesh, views);
    mesh.colors = Some(colors);
    report.colours = colour_report;
    report.seconds_colour = t.elapsed().as_secs_f64();
    Ok(Template { mesh, report })
}

/// Coverage below which a view's mask counts as cut by the hull. An agreeing view is
/// covered to within the grid's sampling of thin parts: 0.995 or more on `default`,
/// `default-cmu`, `ddc` and `anny_cmu0101` (docs/template.md). A lost hand is about 1 %
/// of a body's mask; noisier masks than these fall back to the tolerated hull.
const CUT_COVERAGE: f32 = 0.99;

/// The silhouette field with the fewest tolerated misses whose hull leaves at most one
/// view's mask cut (one view's extra foreground cannot enter the hull, so it is left
/// to that view alone), or `tolerated_misses` without `adaptive_tolerance`; with the
/// misses it tolerates and each view's coverage.
fn tolerant_hull(
    views: &[View],
    options: &TemplateOptions,
) -> Result<(HullField, usize, Vec<f32>), TemplateError> {
    // The field never tolerates more than all but two views.
    let most = options.tolerated_misses.min(views.len().saturating_sub(2));
    let empty = views.iter().filter(|v| v.mask.count() == 0).count();
    let mut misses = if options.adaptive_tolerance {
        empty.min(most)
    } else {
        most
    };
    loop {
        let field = match silhouette_field(views, options.resolution, misses) {
            Err(TemplateError::EmptyHull) if misses < most => {
                misses += 1;
                continue;
            }
            other => other?,
        };
        let coverage = hull::mask_coverage(views, &field.grid);
        let cut = coverage.iter().filter(|c| **c < CUT_COVERAGE).count();
        if misses >= most || cut <= 1 {
            return Ok((field, misses, coverage));
        }
        misses += 1;
    }
}

/// Every `stride`-th grid point: a coarser grid of the same field.
fn subsample(grid: &ScalarGrid, stride: usize) -> ScalarGrid {
    let dims = grid.dims.map(|d| (d - 1) / stride + 1);
    let mut values = Vec::with_capacity(dims[0] * dims[1] * dims[2]);
    for k in 0..dims[2] {
        for j in 0..dims[1] {
            for i in 0..dims[0] {
                values.push(grid.values[grid.index(i * stride, j * stride, k * stride)]);
            }
        }
    }
    let mut coarse = ScalarGrid {
        origin: grid.origin,
        spacing: grid.spacing * stride as f32,
        dims,
        values,
    };
    hull::force_outside_boundary(&mut coarse);
    coarse
}

/// The isosurface, cleaned and decimated to the target. When decimation cannot keep a
/// thin visual-hull feature manifold (few views leave wedges and spikes), the surface is
/// extracted again from a coarser sampling of the same field, which needs fewer collapses.
/// Returns the mesh and the vertex count of the full-resolution isosurface.
fn surface_of(
    grid: &ScalarGrid,
    options: &TemplateOptions,
) -> Result<(Mesh, usize), TemplateError> {
    let mut full_count = 0;
    let mut last_error = None;
    for stride in 1..=4 {
        let coarse;
        let g = if stride == 1 {
            grid
        } else {
            coarse = subsample(grid, stride);
            &coarse
        };
        let mut mesh = largest_component(&marching_tetrahedra(g, 0.0));
        if mesh.triangles.is_empty() {
            return Err(TemplateError::EmptyHull);
        }
        if stride == 1 {
            full_count = mesh.vertex_count();
        }
        taubin_smooth(&mut mesh, options.smoothing_iterations, 0.5, -0.53);
        if mesh.vertex_count() > options.target_vertices {
            match decimate_near(&mesh, options.target_vertices) {
                Ok(m) => mesh = m,
                Err(e) => {
                    last_error = Some(e);
                    continue;
                }
            }
        }
        let topology = MeshTopology::of(&mesh);
        if !topology.is_closed_manifold() {
            last_error = Some(TemplateError::NotManifold(topology.describe_problems()));
            continue;
        }
        return Ok((mesh, full_count));
    }
    Err(last_error.unwrap_or(TemplateError::EmptyHull))
}

/// Decimates to `target` vertices, or to the nearest count within 5% whose result
/// stays manifold: meshopt's collapses occasionally pinch a vertex at one exact target.
fn decimate_near(mesh: &Mesh, target: usize) -> Result<Mesh, TemplateError> {
    let mut first_error = None;
    for percent in [0i64, 1, -1, 2, -2, 3, -3, 5, -5] {
        let t = (target as i64 + target as i64 * percent / 100).max(4) as usize;
        match decimate(mesh, t) {
            Ok(m) => return Ok(m),
            Err(e) => {
                first_error.get_or_insert(e.to_string());
            }
        }
    }
    Err(TemplateError::Decimation(first_error.unwrap_or_default()))
}

fn check_views(views: &[View], options: &TemplateOptions) -> Result<(), TemplateError> {
    if views.is_empty() {
        return Err(TemplateError::NoViews);
    }
    for v in views {
        if v.mask.width != v.camera.width || v.mask.height != v.camera.height {
            return Err(TemplateError::MaskSize {
                camera: v.camera.name.clone(),
                mask_w: v.mask.width,
                mask_h: v.mask.height,
                cam_w: v.camera.width,
                cam_h: v.camera.height,
            });
        }
    }
    let empty: Vec<&str> = views
        .iter()
        .filter(|v| v.mask.count() == 0)
        .map(|v| v.camera.name.as_str())
        .collect();
    if empty.len() > options.tolerated_misses || empty.len() == views.len() {
        return Err(TemplateError::EmptyMasks {
            empty: empty.len(),
            views: views.len(),
            cameras: empty.join(", "),
            tolerated: options.tolerated_misses,
        });
    }
    Ok(())
}
