//! The vinecs stages chained as library calls. Each stage crate does one step on typed
//! inputs (`vinecs_template::build_template`, `vinecs_rig::rig`, `vinecs_model::train`,
//! `vinecs_eval::evaluate_run`, `vinecs_export::write_report`); this crate joins them
//! the way a run needs: which template and rig a training uses, posing with the learned
//! field, which weights an evaluation poses with, what a report shows, the whole run
//! ([`run_stages`]) and the paper's comparison table ([`quality`]). The command line
//! parses arguments into these calls and prints what they return.
//!
//! Errors are `anyhow` chains: a stage failing deep in a library says which stage and
//! which file, and the command line prints the chain.

mod carve;
mod character;
mod evaluate;
mod export;
mod learned;
mod multires;
mod network;
mod quality;
mod refine;
mod report;
mod stages;
mod train;

pub use carve::{CarveReport, CarveRequest, carve_template};
pub use character::{Rigged, load_run};
pub use evaluate::{EvalRequest, evaluate, recorded_capture};
pub use export::{
    DEFAULT_LEARNED_MORPHS, GlbExport, MorphSource, export_glb, glb_bytes, slice_motion,
};
pub use learned::{LearnedPoser, pose_learned, write_posed};
pub use multires::{MultiresRow, multires, subdivide_weights};
pub use network::{NetworkExport, REFERENCE_FRAMES, export_network};
pub use quality::{quality, quality_seeds};
pub use refine::{RefineReport, RefineRequest, refine_config, refine_template};
pub use report::{ReportRequest, write_run_report};
pub use stages::{StageOptions, TestSummary, run_stages, test_summary};
pub use train::{
    TrainRequest, build_config, ensure_rig, rig_stage, train_stage, training_template,
};

/// Where the stages tell the user what they do. The command line shows progress bars
/// and prints lines; tests and other callers may ignore it ([`Silent`]).
pub trait Reporter: Sync {
    /// A line for the user.
    fn say(&self, line: &str);
    /// `done` of `total` units of the named task.
    fn progress(&self, task: &str, done: usize, total: usize);
    /// The named task ended (its bar goes).
    fn finish(&self, task: &str);
}

/// A [`Reporter`] that shows nothing.
pub struct Silent;

impl Reporter for Silent {
    fn say(&self, _: &str) {}
    fn progress(&self, _: &str, _: usize, _: usize) {}
    fn finish(&self, _: &str) {}
}
