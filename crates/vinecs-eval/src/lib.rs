//! Evaluation for vinecs (DESIGN.md §4.13, docs/evaluation.md): M2S / S2M / Chamfer
//! point-to-surface metrics in centimetres, per-vertex errors, silhouette IoU,
//! quality tables like the paper's, error-map images, and the evaluation of a run
//! folder on a capture's test frames.
//!
//! - [`chamfer`], [`chamfer_surfaces`], [`evaluate_sequence`]: the metrics.
//! - [`Poser`], [`LbsPoser`], [`FilePoser`], [`evaluate_run`]: a run on a capture.
//! - [`QualityTable`], [`SeedTables`]: JSON and Markdown tables of methods, on one seed
//!   or several.
//! - [`render_error_map`]: per-vertex error on the posed mesh with a legend.

#![warn(missing_docs)]

pub mod bench;
pub mod colormap;
mod error;
pub mod error_map;
pub mod metrics;
pub mod run;
pub mod silhouette;
pub mod table;

pub use bench::{bench_one_frame, bench_one_frame_with};
pub use error::EvalError;
pub use error_map::{ErrorMapStyle, error_colors, nice_max, render_error_map};
pub use metrics::{
    DEFAULT_SAMPLES, EvalSettings, SequenceMetrics, Surface, SurfaceMetrics, chamfer,
    chamfer_surfaces, evaluate_sequence, vertex_errors_cm,
};
pub use run::{
    ErrorMapOptions, EvalReport, FilePoser, FrameReport, IouViews, LbsPoser, Method, PartReport,
    PosedSource, Poser, RunEvalOptions, Split, evaluate_run, frame_number, meshes_by_frame,
    read_mesh,
};
pub use silhouette::{coverage, silhouette_iou};
pub use table::{OrderLink, QualityRow, QualityTable, SeedTables};
