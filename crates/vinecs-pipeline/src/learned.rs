//! Posing with a run's learned skinning field.

use crate::Reporter;
use anyhow::{Context, Result};
use std::path::Path;
use std::sync::Mutex;
use vinecs_capture::{Capture, FrameRange};
use vinecs_eval::{EvalError, Method, Poser};
use vinecs_geometry::{Mesh, PlyFormat, write_ply};
use vinecs_model::LearnedField;
use vinecs_run::posed_frame_name;
use vinecs_skeleton::{Motion, Skeleton};

/// A run's learned field posing a mesh of the character on a motion. The field runs one
/// frame at a time behind a lock (its tensors are not shared between threads).
pub struct LearnedPoser {
    field: Mutex<LearnedField>,
    mesh: Mesh,
    skeleton: Skeleton,
    motion: Motion,
}

impl LearnedPoser {
    /// The run's field on its rig's template, driven by the capture's skeleton and motion.
    pub fn for_capture(run: &Path, capture: &Capture) -> Result<Self> {
        let rig = vinecs_rig::RigOutput::read(run)?;
        let mesh = rig.meta.read_template(run)?;
        Self::new(run, mesh, capture.skeleton.clone(), capture.motion.clone())
    }

    /// The run's field on `mesh` (any resolution of the character, in its canonical pose).
    pub fn new(run: &Path, mesh: Mesh, skeleton: Skeleton, motion: Motion) -> Result<Self> {
        let field = LearnedField::load(run)
            .with_context(|| format!("{}: loading the learned field", run.display()))?;
        Ok(LearnedPoser {
            field: Mutex::new(field),
            mesh,
            skeleton,
            motion,
        })
    }

    /// The mesh it poses.
    pub fn mesh(&self) -> &Mesh {
        &self.mesh
    }

    /// The posed positions of one frame of the motion.
    pub fn pose_frame(&self, frame: usize) -> Result<Vec<[f32; 3]>, EvalError> {
        if frame >= self.motion.len() {
            return Err(EvalError::Input(format!(
                "frame {frame} is past the motion's {} frames",
                self.motion.len()
            )));
        }
        let field = self.field.lock().unwrap_or_else(|e| e.into_inner());
        field
            .pose(
                &self.mesh.positions,
                &self.skeleton,
                self.motion.frame(frame),
                &field.canonical_pose,
            )
            .map_err(|e| EvalError::Input(e.to_string()))
    }
}

impl Poser for LearnedPoser {
    fn method(&self) -> String {
        Method::Learned.name().into()
    }

    fn pose(&self, frames: &[usize]) -> Result<Vec<Mesh>, EvalError> {
        frames
            .iter()
            .map(|&f| {
                let mut mesh = self.mesh.clone();
                mesh.positions = self.pose_frame(f)?;
                Ok(mesh)
            })
            .collect()
    }
}

/// Poses `frames` with the learned field and writes `frame_XXXXXX.ply` files into `out`.
pub fn pose_learned(
    poser: &LearnedPoser,
    frames: FrameRange,
    out: &Path,
    reporter: &dyn Reporter,
) -> Result<()> {
    for (i, f) in frames.frames().enumerate() {
        let posed = poser.pose_frame(f)?;
        write_posed(&out.join(posed_frame_name(f)), poser.mesh(), &posed)?;
        reporter.progress("posing", i + 1, frames.len());
    }
    reporter.finish("posing");
    Ok(())
}

/// Writes `template` with its positions replaced (normals recomputed if it had them).
pub fn write_posed(path: &Path, template: &Mesh, positions: &[[f32; 3]]) -> Result<()> {
    let mut mesh = Mesh {
        positions: positions.to_vec(),
        triangles: template.triangles.clone(),
        colors: template.colors.clone(),
        ..Default::default()
    };
    if template.normals.is_some() {
        mesh.recompute_normals();
    }
    write_ply(path, &mesh, PlyFormat::BinaryLittleEndian)?;
    Ok(())
}
