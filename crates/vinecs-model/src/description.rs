//! `<run>/train/model.json`: the architecture other runtimes need to evaluate the field,
//! one typed schema for the trainer that writes it ([`crate::train::model_description`])
//! and [`crate::LearnedField::load`] that reads it.
//!
//! Fields added after the first runs are `#[serde(default)]`, so model files of older run
//! folders still load: a missing `pose_input` means the raw DOF values
//! ([`ModelDescription::pose_input`]).

use crate::config::Ablations;
use serde::{Deserialize, Serialize};
use std::path::Path;
use vinecs_geometry::FileError;
use vinecs_skeleton::{PoseEncoding, PoseInput, PoseLocality};

/// One network of the field (`networks.skin`, `.albedo`, `.shadow`, `.displacement`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetworkDescription {
    /// Input width of the first layer.
    pub inputs: usize,
    /// What the inputs are, in order.
    #[serde(default)]
    pub input_layout: String,
    /// Hidden widths.
    #[serde(default)]
    pub hidden: Vec<usize>,
    /// The hidden layer (0-based) whose input the network input is concatenated to.
    #[serde(default)]
    pub skip_layer: Option<usize>,
    /// What `skip_layer` means.
    #[serde(default)]
    pub skip_note: String,
    /// Output width.
    #[serde(default)]
    pub outputs: usize,
    /// What the outputs are.
    #[serde(default)]
    pub output: String,
    /// Parameter count.
    #[serde(default)]
    pub parameters: usize,
}

/// The networks of a field, in the order `model.json` lists them.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetworkDescriptions {
    /// SkinNet (also written for the displacement ablation, which does not use it).
    pub skin: NetworkDescription,
    /// AlbedoNet.
    pub albedo: NetworkDescription,
    /// ShadowNet.
    pub shadow: NetworkDescription,
    /// The displacement network (the `displacement` ablation only).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub displacement: Option<NetworkDescription>,
}

/// `model.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ModelDescription {
    /// `vinecs-field`.
    pub format: String,
    /// Schema version (1).
    pub version: u32,
    /// The parameters' file next to `model.json` (`networks.safetensors`).
    pub parameters_file: String,
    /// How tensors are named and what a layer computes.
    #[serde(default)]
    pub tensor_names: String,
    /// The activation's formula.
    #[serde(default)]
    pub activation: String,
    /// Softplus sharpness β.
    pub beta: f32,
    /// Positional-encoding frequencies L.
    pub pe_frequencies: usize,
    /// Hidden widths (all networks).
    pub hidden: Vec<usize>,
    /// The skip layer (all networks).
    pub skip_layer: Option<usize>,
    /// How pose features are computed.
    #[serde(default)]
    pub pose_features: String,
    /// The pose encoding and its training statistics (absent in runs trained before pose
    /// inputs were standardized: see [`ModelDescription::pose_input`]).
    #[serde(default)]
    pub pose_input: Option<PoseInput>,
    /// Pose-feature count.
    pub pose_dim: usize,
    /// Skeleton joint index of each SkinNet output.
    pub skinning_joints: Vec<usize>,
    /// Names of [`ModelDescription::skinning_joints`].
    #[serde(default)]
    pub joint_names: Vec<String>,
    /// Joint count of the skeleton.
    pub skeleton_joint_count: usize,
    /// The canonical pose of the template (DOF values).
    pub canonical_pose: Vec<f64>,
    /// The template mesh the field was trained on.
    #[serde(default)]
    pub template: String,
    /// Its vertex count.
    #[serde(default)]
    pub template_vertices: usize,
    /// Local pose conditioning of SkinNet (absent: every point sees all pose features).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub pose_locality: Option<PoseLocality>,
    /// The ablations it was trained with.
    #[serde(default)]
    pub ablation: Ablations,
    /// The networks.
    pub networks: NetworkDescriptions,
}

impl ModelDescription {
    /// The pose input the networks take: the stored one, or for runs that stored none the
    /// raw DOF values (`Dofs`, mean 0, scale 1).
    pub fn pose_input(&self) -> PoseInput {
        self.pose_input.clone().unwrap_or_else(|| PoseInput {
            encoding: PoseEncoding::Dofs,
            mean: vec![0.0; self.pose_dim],
            scale: vec![1.0; self.pose_dim],
        })
    }

    /// Reads `model.json`; errors name the file.
    pub fn read(path: &Path) -> Result<Self, FileError> {
        let text = vinecs_geometry::io::read_text(path)?;
        serde_json::from_str(&text)
            .map_err(|e| FileError::parse(path, e.line(), "model description", e.to_string()))
    }

    /// Writes `model.json` (pretty-printed, atomically).
    pub fn write(&self, path: &Path) -> Result<(), FileError> {
        let text = serde_json::to_string_pretty(self).expect("a ModelDescription serializes");
        vinecs_geometry::io::write_bytes_atomic(path, text.as_bytes())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A `model.json` written by the trainer before `ModelDescription` existed (the
    /// `displacement` ablation, so all four networks).
    const WRITTEN_BEFORE: &str = include_str!("../tests/fixtures/model_displacement.json");
    /// The older layout: no `pose_input` (runs trained on raw DOF values).
    const NO_POSE_INPUT: &str = include_str!("../tests/fixtures/model_no_pose_input.json");

    #[test]
    fn the_writer_reproduces_an_earlier_model_json_and_round_trips() {
        let m: ModelDescription = serde_json::from_str(WRITTEN_BEFORE).unwrap();
        assert!(m.networks.displacement.is_some());
        assert!(m.ablation.displacement);
        assert_eq!(m.pose_input().mean.len(), m.pose_dim);
        let text = serde_json::to_string_pretty(&m).unwrap();
        // Same keys in the same order, same values: byte for byte.
        assert_eq!(text, WRITTEN_BEFORE.trim_end());
        let dir = std::env::temp_dir().join(format!("vinecs-model-desc-{}", std::process::id()));
        let path = dir.join("model.json");
        m.write(&path).unwrap();
        assert_eq!(ModelDescription::read(&path).unwrap(), m);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_model_json_without_pose_input_reads_as_raw_dofs() {
        let m: ModelDescription = serde_json::from_str(NO_POSE_INPUT).unwrap();
        assert!(m.pose_input.is_none());
        assert!(m.networks.displacement.is_none());
        let p = m.pose_input();
        assert_eq!(p.encoding, PoseEncoding::Dofs);
        assert_eq!(p.mean, vec![0.0; m.pose_dim]);
        assert_eq!(p.scale, vec![1.0; m.pose_dim]);
    }

    #[test]
    fn a_bad_model_json_names_the_file() {
        let dir = std::env::temp_dir().join(format!("vinecs-model-bad-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("model.json");
        std::fs::write(&path, "{\"format\": \"vinecs-field\"}").unwrap();
        let e = ModelDescription::read(&path).unwrap_err().to_string();
        assert!(e.contains("model.json"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
