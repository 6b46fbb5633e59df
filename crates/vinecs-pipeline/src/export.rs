//! Exporting a character: the motion slice it carries, and the glb with morph targets
//! baked from the learned field (trained runs) or from dual quaternions.

use crate::Rigged;
use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use std::path::Path;
use vinecs_capture::FrameRange;
use vinecs_export::{
    CharacterRef, GlbOptions, GlbSummary, MorphBake, MorphInterpolation, sample_frames,
};
use vinecs_model::LearnedField;
use vinecs_run::RunDir;
use vinecs_skeleton::{Motion, dual_quaternion_skinning};

/// Frames `range` of `motion` as a motion of their own (frame ids and frame time kept).
pub fn slice_motion(motion: &Motion, range: FrameRange, path: &Path) -> Result<Motion> {
    if range.end > motion.len() {
        bail!(
            "{}: frames {range} requested but the motion has {} frames",
            path.display(),
            motion.len()
        );
    }
    let mut sub = Motion::new(motion.dof_count);
    for f in range.frames() {
        sub.push(
            motion.frame_ids.get(f).copied().unwrap_or(f as i64),
            motion.frame(f),
        );
    }
    sub.frame_time = motion.frame_time;
    Ok(sub)
}

/// Morph targets a trained run's glb carries by default: evenly spaced frames of its
/// motion posed by the learned field (16 keep a 2,500-vertex character near 1 MB).
pub const DEFAULT_LEARNED_MORPHS: usize = 16;

/// Where the pose-dependent positions baked into morph targets come from.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum MorphSource {
    /// The run's learned pose-dependent skinning field.
    Learned,
    /// Dual-quaternion skinning with the static weights.
    Dqs,
}

/// How a glb is exported.
#[derive(Clone, Debug, Default)]
pub struct GlbExport {
    /// Morph targets to bake (evenly spaced frames of the motion); 0: none (the static
    /// rig only). `None`: [`DEFAULT_LEARNED_MORPHS`] when the run has a trained field and
    /// there is a motion, so the file carries the learned deformation; else none.
    pub morph_frames: Option<usize>,
    /// Their source (`None`: learned when `run` is trained, else dual quaternions).
    pub morph_source: Option<MorphSource>,
    /// Hold each morph target until the next sampled frame instead of blending.
    pub morph_step: bool,
    /// Seconds per animation frame (default: the motion's, else 1/25 s).
    pub frame_time: Option<f64>,
    /// Leave the texture out.
    pub no_texture: bool,
}

/// Writes the character as a glb with `motion` as its animation and the morph targets
/// asked for; `run` is the trained run whose field bakes them.
pub fn export_glb(
    path: &Path,
    rigged: &Rigged,
    run: Option<&Path>,
    motion: Option<&Motion>,
    options: &GlbExport,
) -> Result<GlbSummary> {
    let (bytes, summary) = glb_bytes(rigged, run, motion, options)?;
    vinecs_geometry::io::write_bytes_atomic(path, &bytes)?;
    Ok(summary)
}

/// The glb [`export_glb`] writes, in memory (the report inlines it).
pub fn glb_bytes(
    rigged: &Rigged,
    run: Option<&Path>,
    motion: Option<&Motion>,
    options: &GlbExport,
) -> Result<(Vec<u8>, GlbSummary)> {
    let trained = run.filter(|r| RunDir::new(r).networks().is_file());
    let count = options.morph_frames.unwrap_or(match (trained, motion) {
        (Some(_), Some(_)) => DEFAULT_LEARNED_MORPHS,
        _ => 0,
    });
    let frames = match (motion, count) {
        (_, 0) => Vec::new(),
        (Some(m), n) => sample_frames(m.len(), n),
        (None, _) => bail!("morph targets need a motion (--motion, or --capture)"),
    };
    let source = options.morph_source.unwrap_or(if trained.is_some() {
        MorphSource::Learned
    } else {
        MorphSource::Dqs
    });
    let positions: Vec<Vec<[f32; 3]>> = match (motion, source) {
        (None, _) => Vec::new(),
        (Some(_), _) if frames.is_empty() => Vec::new(),
        (Some(m), MorphSource::Learned) => {
            let run = trained.with_context(|| {
                "morph targets from the learned field need a trained run (vinecs train)".to_string()
            })?;
            let field = LearnedField::load(run)?;
            frames
                .iter()
                .map(|&f| {
                    Ok(field.pose(
                        &rigged.mesh.positions,
                        &rigged.skeleton,
                        m.frame(f),
                        &rigged.canonical_pose,
                    )?)
                })
                .collect::<Result<_>>()?
        }
        (Some(m), MorphSource::Dqs) => {
            let root = rigged
                .skeleton
                .joints
                .iter()
                .position(|j| j.parent.is_none())
                .unwrap_or(0) as u32;
            let (limited, _, _) = vinecs_export::limit_influences(
                &rigged.weights,
                vinecs_export::MAX_INFLUENCES,
                root,
            );
            frames
                .par_iter()
                .map(|&f| {
                    let s = rigged
                        .skeleton
                        .skinning_transforms(m.frame(f), &rigged.canonical_pose)?;
                    let mut out = vec![[0.0f32; 3]; rigged.mesh.vertex_count()];
                    dual_quaternion_skinning(&rigged.mesh.positions, &limited, &s, &mut out)?;
                    anyhow::Ok(out)
                })
                .collect::<Result<_>>()?
        }
    };
    let ch = CharacterRef {
        mesh: &rigged.mesh,
        skeleton: &rigged.skeleton,
        weights: &rigged.weights,
        canonical_pose: &rigged.canonical_pose,
    };
    let opts = GlbOptions {
        name: rigged.name.clone(),
        motion,
        frame_time: options.frame_time,
        morphs: (!frames.is_empty()).then(|| MorphBake {
            frames: frames.clone(),
            positions: &positions,
            interpolation: if options.morph_step {
                MorphInterpolation::Step
            } else {
                MorphInterpolation::Linear
            },
        }),
        no_texture: options.no_texture,
    };
    Ok(vinecs_export::build_glb(&ch, &opts)?)
}
