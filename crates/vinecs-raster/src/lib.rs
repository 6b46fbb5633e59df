//! CPU rasterizer for vinecs: per-pixel triangle ids, perspective-correct barycentrics
//! and depth; coverage masks; boundary vertices for the silhouette loss; shaded
//! rendering, label images and overlays for synthetic captures and reports.
//!
//! Cameras follow DESIGN.md §3 (OpenCV pinhole, pixel centres at integer + 0.5).

mod boundary;
mod raster;
mod shade;

pub use boundary::{
    BOUNDARY_DEPTH_TOLERANCE, boundary_vertices, boundary_vertices_with_tolerance, outline_vertices,
};
pub use raster::{
    DEFAULT_NEAR, Fragment, NO_TRIANGLE, RasterOptions, Rasterization, coverage, rasterize,
    rasterize_into, rasterize_with,
};
pub use shade::{
    Albedo, Background, DirectionalLight, Render, Shading, overlay, render, render_labels,
};
