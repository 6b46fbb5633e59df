//! A character ready to pose: a template mesh (metres), its skeleton, static weights and
//! the pose the mesh is in, loaded from a run's rig or built by the caller.

use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use vinecs_capture::Manifest;
use vinecs_geometry::Mesh;
use vinecs_run::RunDir;
use vinecs_skeleton::{Motion, Skeleton, SkinWeights, dual_quaternion_skinning, pose_frames};

/// A character ready to pose: template mesh (metres) in its canonical pose.
pub struct Rigged {
    /// The template mesh.
    pub mesh: Mesh,
    /// Its skeleton.
    pub skeleton: Skeleton,
    /// Static skinning weights over the skeleton's joints.
    pub weights: SkinWeights,
    /// The pose the template mesh is in.
    pub canonical_pose: Vec<f64>,
    /// A name for exports and reports (the capture's, else the run folder's).
    pub name: String,
}

impl Rigged {
    /// Checks that mesh, weights and skeleton agree.
    pub fn new(
        mesh: Mesh,
        skeleton: Skeleton,
        weights: SkinWeights,
        canonical_pose: Vec<f64>,
    ) -> Result<Self> {
        if weights.vertex_count() != mesh.vertex_count() {
            bail!(
                "the weights cover {} vertices but the mesh has {}",
                weights.vertex_count(),
                mesh.vertex_count()
            );
        }
        if let Some(j) = weights
            .max_joint()
            .filter(|&j| j as usize >= skeleton.joints.len())
        {
            bail!(
                "the weights name joint {j} but the skeleton has {} joints",
                skeleton.joints.len()
            );
        }
        mesh.validate().map_err(anyhow::Error::msg)?;
        Ok(Rigged {
            mesh,
            skeleton,
            weights,
            canonical_pose,
            name: "character".into(),
        })
    }

    /// Posed positions of `frames` of `motion` with the static weights, frame-major:
    /// linear blend skinning, or dual quaternions when `dqs`.
    pub fn pose_range(
        &self,
        motion: &Motion,
        frames: std::ops::Range<usize>,
        dqs: bool,
    ) -> Result<Vec<[f32; 3]>> {
        let nv = self.mesh.vertex_count();
        if frames.end > motion.len() {
            bail!(
                "frames {}..{} requested but the motion has {} frames",
                frames.start,
                frames.end,
                motion.len()
            );
        }
        let mut out = vec![[0.0f32; 3]; nv * frames.len()];
        if !dqs {
            let mut sub = Motion::new(motion.dof_count);
            for f in frames {
                sub.push(f as i64, motion.frame(f));
            }
            pose_frames(
                &self.skeleton,
                &sub,
                &self.canonical_pose,
                &self.mesh.positions,
                &self.weights,
                &mut out,
            )?;
            return Ok(out);
        }
        out.par_chunks_mut(nv)
            .zip(frames)
            .try_for_each(|(chunk, f)| {
                let transforms = self
                    .skeleton
                    .skinning_transforms(motion.frame(f), &self.canonical_pose)?;
                dual_quaternion_skinning(&self.mesh.positions, &self.weights, &transforms, chunk)?;
                anyhow::Ok(())
            })?;
        Ok(out)
    }
}

/// Loads the character of a run: the rig's initial weights and canonical pose on
/// `template/mesh.ply` (else the template the rig names, in metres); the skeleton comes
/// from the capture when given, else from the file the rig names. Also returns the
/// capture's manifest when given.
pub fn load_run(run: &Path, capture: Option<&Path>) -> Result<(Rigged, Option<Manifest>)> {
    let dir = RunDir::new(run);
    let rig = vinecs_rig::RigOutput::read(run).with_context(|| {
        format!(
            "{}: reading the rig (run `vinecs rig` first)",
            run.display()
        )
    })?;
    let manifest = capture.map(Manifest::read).transpose()?;
    let mut mesh = if dir.template_mesh().exists() {
        vinecs_geometry::read_mesh(&dir.template_mesh())?
    } else {
        rig.meta
            .read_template(run)
            .with_context(|| format!("the rig's template {}", rig.meta.template))?
    };
    if mesh.texture.as_ref().is_some_and(|t| !t.exists()) {
        mesh.texture = None;
    }
    let skeleton_path = match &manifest {
        Some(m) => m.skeleton.clone(),
        None => resolve(run, &rig.meta.skeleton),
    };
    let skeleton = vinecs_skeleton::read_skeleton_file(&skeleton_path)?;
    let mut rigged = Rigged::new(mesh, skeleton, rig.weights, rig.meta.canonical_pose)
        .with_context(|| format!("run {}", run.display()))?;
    rigged.name = manifest
        .as_ref()
        .map(|m| m.name.clone())
        .unwrap_or_else(|| file_stem(run));
    Ok((rigged, manifest))
}

/// A path recorded in a run's files: as is when it exists or is absolute, else inside the run.
fn resolve(run: &Path, recorded: &str) -> PathBuf {
    let p = PathBuf::from(recorded);
    if p.exists() || p.is_absolute() {
        p
    } else {
        run.join(p)
    }
}

/// The last component of `p` without extension, `character` when there is none.
pub(crate) fn file_stem(p: &Path) -> String {
    p.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("character")
        .to_string()
}
