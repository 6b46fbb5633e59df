//! Export of the learned networks: the safetensors checkpoints, copied, plus a JSON
//! description of each architecture that lets another runtime rebuild and evaluate
//! them (schema in docs/export.md). The model crate fills [`NetworkDescription`].

use crate::ExportError;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

/// The `format` field of `network.json`.
pub const NETWORK_FORMAT: &str = "vinecs-network";
/// The schema version written.
pub const NETWORK_VERSION: u32 = 1;

/// All exported networks of a run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetworkDescription {
    /// Always [`NETWORK_FORMAT`].
    pub format: String,
    /// Schema version ([`NETWORK_VERSION`]).
    pub version: u32,
    /// Pose feature layout shared by the networks (DESIGN.md §3).
    pub pose_features: PoseFeatures,
    pub networks: Vec<NetworkSpec>,
}

/// The pose features θ̃ a network reads.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseFeatures {
    /// Number of values.
    pub size: usize,
    /// Names of the values in order (non-root DOF names, then `up_x`, `up_y`, `up_z`).
    pub names: Vec<String>,
    /// How they are computed, in words (e.g. "non-root DOF values (radians) ⊕ world up in root frame").
    pub definition: String,
}

/// One MLP (SkinNet, AlbedoNet, ShadowNet).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct NetworkSpec {
    /// `SkinNet`, `AlbedoNet`, `ShadowNet`.
    pub name: String,
    /// File name of the weights (safetensors) next to `network.json`.
    pub checkpoint: String,
    /// Input blocks, concatenated in this order.
    pub inputs: Vec<InputBlock>,
    /// Widths of the hidden layers, e.g. `[256, 256, 128, 256, 256]`.
    pub hidden: Vec<usize>,
    /// Hidden layers (0-based) whose input is the previous activation concatenated with
    /// the network input again (the paper: `[3]`, the input re-enters the fourth layer).
    pub skip_inputs: Vec<usize>,
    /// Activation after each hidden layer.
    pub activation: Activation,
    /// Whether linear layers are weight-normalized (`W = g · V / ||V||` per output row).
    pub weight_norm: bool,
    /// Output layer size and final activation.
    pub output: Output,
    /// Tensor names → shape and dtype, as found in the checkpoint (filled on export).
    #[serde(default)]
    pub tensors: BTreeMap<String, TensorInfo>,
    /// How tensor names map to layers (e.g. `layers.{i}.weight_v`, `layers.{i}.weight_g`).
    #[serde(default)]
    pub tensor_naming: String,
}

/// One block of the network input.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum InputBlock {
    /// NeRF-style positional encoding of `dims` values:
    /// `[x] ⊕ [sin(2^k π x), cos(2^k π x)] for k in 0..frequencies` (per value, sin then
    /// cos, frequency-major), `x` itself first when `include_input`.
    PositionalEncoding {
        /// `x_bar` (canonical position), `normal`, `view_dir`...
        name: String,
        dims: usize,
        frequencies: usize,
        include_input: bool,
        /// Multiplier of the argument: `scale · 2^k · x` (π for the form above).
        scale: f64,
        /// Output size: `dims · (include_input + 2 · frequencies)`.
        size: usize,
    },
    /// Values fed as they are (pose features, normals, view directions).
    Raw { name: String, size: usize },
}

impl InputBlock {
    /// Number of input values this block contributes.
    pub fn size(&self) -> usize {
        match self {
            InputBlock::PositionalEncoding { size, .. } | InputBlock::Raw { size, .. } => *size,
        }
    }
}

/// Hidden activation.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Activation {
    /// `softplus_β(x) = log(1 + exp(β x)) / β`.
    Softplus {
        beta: f64,
    },
    Relu,
}

/// Output layer.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Output {
    pub size: usize,
    /// `softmax` (SkinNet: weights over the skinned joints), `sigmoid` (albedo),
    /// `exp` (shadow multiplier), `none`.
    pub activation: String,
    /// What the outputs mean (e.g. the skinned joint names for SkinNet).
    #[serde(default)]
    pub labels: Vec<String>,
}

/// A tensor of a checkpoint.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TensorInfo {
    pub dtype: String,
    pub shape: Vec<usize>,
}

/// What [`export_network`] wrote.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct NetworkExport {
    pub description: PathBuf,
    pub checkpoints: Vec<PathBuf>,
}

/// Reads the tensor table of a safetensors file (its JSON header).
pub fn safetensors_tensors(path: &Path) -> Result<BTreeMap<String, TensorInfo>, ExportError> {
    use std::io::Read;
    let bad = |m: &str| {
        ExportError::File(vinecs_geometry::FileError::invalid(
            path,
            format!("not a safetensors file: {m}"),
        ))
    };
    let mut f = std::fs::File::open(path).map_err(|e| ExportError::io(path, e))?;
    let mut len = [0u8; 8];
    f.read_exact(&mut len)
        .map_err(|_| bad("shorter than 8 bytes"))?;
    let n = u64::from_le_bytes(len);
    let file_len = f.metadata().map_err(|e| ExportError::io(path, e))?.len();
    if n > 100_000_000 || n + 8 > file_len {
        return Err(bad("header length beyond the file"));
    }
    let mut header = vec![0u8; n as usize];
    f.read_exact(&mut header)
        .map_err(|e| ExportError::io(path, e))?;
    let v: serde_json::Value =
        serde_json::from_slice(&header).map_err(|_| bad("header is not JSON"))?;
    let mut out = BTreeMap::new();
    for (name, t) in v
        .as_object()
        .ok_or_else(|| bad("header is not an object"))?
    {
        if name == "__metadata__" {
            continue;
        }
        let dtype = t["dtype"].as_str().unwrap_or("").to_string();
        let shape = t["shape"]
            .as_array()
            .map(|a| {
                a.iter()
                    .filter_map(|d| d.as_u64())
                    .map(|d| d as usize)
                    .collect()
            })
            .unwrap_or_default();
        out.insert(name.clone(), TensorInfo { dtype, shape });
    }
    Ok(out)
}

/// Copies each network's checkpoint (`sources[i]` for `description.networks[i]`) to
/// `out_dir/<checkpoint>`, fills the tensor tables from the files, and writes
/// `out_dir/network.json`.
pub fn export_network(
    description: &NetworkDescription,
    sources: &[PathBuf],
    out_dir: &Path,
) -> Result<NetworkExport, ExportError> {
    if sources.len() != description.networks.len() {
        return Err(ExportError::Invalid(format!(
            "{} checkpoints for {} networks",
            sources.len(),
            description.networks.len()
        )));
    }
    std::fs::create_dir_all(out_dir).map_err(|e| ExportError::io(out_dir, e))?;
    let mut desc = description.clone();
    desc.format = NETWORK_FORMAT.into();
    desc.version = NETWORK_VERSION;
    let mut checkpoints = Vec::new();
    for (net, src) in desc.networks.iter_mut().zip(sources) {
        let file = Path::new(&net.checkpoint);
        if file.file_name() != Some(file.as_os_str()) {
            return Err(ExportError::Invalid(format!(
                "{}: checkpoint `{}` must be a bare file name",
                net.name, net.checkpoint
            )));
        }
        net.tensors = safetensors_tensors(src)?;
        let dst = out_dir.join(file);
        let bytes = std::fs::read(src).map_err(|e| ExportError::io(src, e))?;
        vinecs_geometry::io::write_atomic(&dst, |w| w.write_all(&bytes))?;
        checkpoints.push(dst);
    }
    let path = out_dir.join("network.json");
    let json = serde_json::to_vec_pretty(&desc).map_err(|e| ExportError::Json {
        path: path.clone(),
        source: e,
    })?;
    vinecs_geometry::io::write_atomic(&path, |w| w.write_all(&json))?;
    Ok(NetworkExport {
        description: path,
        checkpoints,
    })
}

/// Builds a positional-encoding input block with its size computed.
pub fn positional_encoding(
    name: &str,
    dims: usize,
    frequencies: usize,
    include_input: bool,
) -> InputBlock {
    InputBlock::PositionalEncoding {
        name: name.into(),
        dims,
        frequencies,
        include_input,
        scale: std::f64::consts::PI,
        size: dims * (include_input as usize + 2 * frequencies),
    }
}
