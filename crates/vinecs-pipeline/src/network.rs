//! Exporting a trained field for other runtimes: the networks as safetensors, their
//! architecture as JSON, the template they were trained on, the pose features of a motion
//! (so a runtime needs no skeleton code) and reference outputs to check an evaluator
//! against. The format is documented in `docs/network-format.md`.

use crate::Rigged;
use anyhow::{Context, Result, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vinecs_export::sample_frames;
use vinecs_geometry::{Mesh, PlyFormat, write_ply};
use vinecs_model::LearnedField;
use vinecs_model::params::{HostTensor, TensorMap, safetensors_bytes};
use vinecs_run::RunDir;
use vinecs_skeleton::Motion;

/// Frames whose full weights `reference.safetensors` holds.
pub const REFERENCE_FRAMES: usize = 3;

/// What [`export_network`] wrote.
#[derive(Clone, Debug)]
pub struct NetworkExport {
    /// The files, in the order written.
    pub files: Vec<PathBuf>,
    /// Motion frames whose pose features were written.
    pub feature_frames: usize,
    /// Motion frames with reference weights.
    pub reference_frames: Vec<usize>,
}

/// Writes a trained run's field into `dir`: `model.json`, `networks.safetensors`,
/// `template.ply` (the canonical template, metres) and, with a motion,
/// `reference.safetensors` (`points`, `pose_features` of every frame, and the
/// field's `weights` at a few frames with their `reference_frames`).
pub fn export_network(
    run: &Path,
    rigged: &Rigged,
    motion: Option<&Motion>,
    dir: &Path,
) -> Result<NetworkExport> {
    let files = RunDir::new(run);
    if !files.networks().is_file() {
        bail!(
            "{}: no trained networks (run vinecs train first)",
            files.networks().display()
        );
    }
    let mut written = Vec::new();
    for from in [files.model_info(), files.networks()] {
        let bytes =
            std::fs::read(&from).with_context(|| format!("{}: cannot read", from.display()))?;
        let to = dir.join(from.file_name().expect("a file name"));
        vinecs_geometry::io::write_bytes_atomic(&to, &bytes)?;
        written.push(to);
    }
    let template = dir.join("template.ply");
    let mesh = Mesh::new(rigged.mesh.positions.clone(), rigged.mesh.triangles.clone());
    write_ply(&template, &mesh, PlyFormat::BinaryLittleEndian)?;
    written.push(template);
    let Some(motion) = motion.filter(|m| !m.is_empty()) else {
        return Ok(NetworkExport {
            files: written,
            feature_frames: 0,
            reference_frames: Vec::new(),
        });
    };
    let field = LearnedField::load(run)?;
    let mut features = Vec::new();
    for f in 0..motion.len() {
        features.push(
            field
                .features(&rigged.skeleton, motion.frame(f))
                .with_context(|| format!("pose features of motion frame {f}"))?,
        );
    }
    let pose_dim = features[0].len();
    let frames = sample_frames(motion.len(), REFERENCE_FRAMES);
    let points = &rigged.mesh.positions;
    let mut weights = Vec::new();
    for &f in &frames {
        weights.extend(field.weights(points, &features[f])?);
    }
    let joints = field.joints.len();
    let tensor = |shape: Vec<usize>, data: Vec<f32>| HostTensor { shape, data };
    let mut map = TensorMap::new();
    map.insert(
        "points".into(),
        tensor(
            vec![points.len(), 3],
            points.iter().flat_map(|p| *p).collect(),
        ),
    );
    map.insert(
        "pose_features".into(),
        tensor(vec![motion.len(), pose_dim], features.concat()),
    );
    map.insert(
        "reference_frames".into(),
        tensor(
            vec![frames.len()],
            frames.iter().map(|&f| f as f32).collect(),
        ),
    );
    map.insert(
        "weights".into(),
        tensor(vec![frames.len(), points.len(), joints], weights),
    );
    let meta = BTreeMap::from([("format".to_string(), "vinecs-field-reference".to_string())]);
    let bytes = safetensors_bytes(&map, &meta).map_err(anyhow::Error::msg)?;
    let reference = dir.join("reference.safetensors");
    vinecs_geometry::io::write_bytes_atomic(&reference, &bytes)?;
    written.push(reference);
    Ok(NetworkExport {
        files: written,
        feature_frames: motion.len(),
        reference_frames: frames,
    })
}
