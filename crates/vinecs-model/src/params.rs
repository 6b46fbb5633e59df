//! Host-side access to network parameters: export / import by name, gradients in the same
//! order, a deterministic host Adam (values clipped to `[-clip, clip]`), and a minimal
//! safetensors reader and writer (f32 tensors, sorted names).
//!
//! Training keeps Adam on the host so that its state is plain `Vec<f32>`s: checkpoints are
//! exact and resuming is bit-for-bit the same as not stopping.

use crate::nets::{Mlp, WeightNormLinear};
use burn::module::Param;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

/// One named f32 tensor on the host.
#[derive(Clone, Debug, PartialEq)]
pub struct HostTensor {
    /// Shape.
    pub shape: Vec<usize>,
    /// Row-major values.
    pub data: Vec<f32>,
}

/// Named host tensors, sorted by name.
pub type TensorMap = BTreeMap<String, HostTensor>;

/// A trainable parameter holding `value` under an existing id (works on plain and
/// autodiff devices, like `Param::from_tensor`).
fn param_with_id<const D: usize>(id: burn::module::ParamId, value: Tensor<D>) -> Param<Tensor<D>> {
    let mut p = Param::from_tensor(value);
    p.id = id;
    p
}

/// Host values of a tensor.
pub fn host<const D: usize>(t: &Tensor<D>) -> Vec<f32> {
    t.to_data().try_to_vec::<f32>().expect("f32 tensor")
}

fn layers(mlp: &Mlp) -> Vec<(String, &WeightNormLinear)> {
    let mut out: Vec<(String, &WeightNormLinear)> = mlp
        .hidden
        .iter()
        .enumerate()
        .map(|(i, l)| (format!("hidden.{i}"), l))
        .collect();
    out.push(("output".into(), &mlp.output));
    out
}

fn layers_mut(mlp: &mut Mlp) -> Vec<(String, &mut WeightNormLinear)> {
    let mut out: Vec<(String, &mut WeightNormLinear)> = mlp
        .hidden
        .iter_mut()
        .enumerate()
        .map(|(i, l)| (format!("hidden.{i}"), l))
        .collect();
    out.push(("output".into(), &mut mlp.output));
    out
}

/// The MLP's parameters as `prefix.hidden.{i}.{v,g,b}` / `prefix.output.{v,g,b}`.
pub fn export_mlp(mlp: &Mlp, prefix: &str, out: &mut TensorMap) {
    for (name, l) in layers(mlp) {
        let v = l.v.val();
        out.insert(
            format!("{prefix}.{name}.v"),
            HostTensor {
                shape: v.dims().to_vec(),
                data: host(&v),
            },
        );
        for (k, t) in [("g", l.g.val()), ("b", l.b.val())] {
            out.insert(
                format!("{prefix}.{name}.{k}"),
                HostTensor {
                    shape: t.dims().to_vec(),
                    data: host(&t),
                },
            );
        }
    }
}

/// Parameter count of an MLP.
pub fn mlp_parameter_count(mlp: &Mlp) -> usize {
    layers(mlp)
        .iter()
        .map(|(_, l)| l.d_in() * l.d_out() + 2 * l.d_out())
        .sum()
}

/// Replaces the MLP's parameters from `map` (same names as [`export_mlp`]); parameter ids
/// are kept. Errors name the missing or mis-shaped tensor.
pub fn import_mlp(
    mlp: &mut Mlp,
    prefix: &str,
    map: &TensorMap,
    device: &Device,
) -> Result<(), String> {
    for (name, l) in layers_mut(mlp) {
        let get = |k: &str, shape: Vec<usize>| -> Result<Vec<f32>, String> {
            let key = format!("{prefix}.{name}.{k}");
            let t = map
                .get(&key)
                .ok_or_else(|| format!("missing tensor `{key}`"))?;
            if t.shape != shape {
                return Err(format!(
                    "tensor `{key}` has shape {:?}, the network needs {:?}",
                    t.shape, shape
                ));
            }
            Ok(t.data.clone())
        };
        let (o, i) = (l.d_out(), l.d_in());
        let v = get("v", vec![o, i])?;
        let g = get("g", vec![o])?;
        let b = get("b", vec![o])?;
        l.v = param_with_id(
            l.v.id,
            Tensor::from_data(TensorData::new(v, [o, i]), device),
        );
        l.g = param_with_id(l.g.id, Tensor::from_data(TensorData::new(g, [o]), device));
        l.b = param_with_id(l.b.id, Tensor::from_data(TensorData::new(b, [o]), device));
    }
    Ok(())
}

/// Host gradients of the MLP's parameters in [`export_mlp`] order (`v, g, b` per layer;
/// zeros where the loss does not reach a parameter).
pub fn mlp_grads(mlp: &Mlp, grads: &GradientsParams) -> Vec<Vec<f32>> {
    let mut out = Vec::new();
    for (_, l) in layers(mlp) {
        let (o, i) = (l.d_out(), l.d_in());
        out.push(
            grads
                .get::<2>(l.v.id)
                .map(|t| host(&t))
                .unwrap_or_else(|| vec![0.0; o * i]),
        );
        for id in [l.g.id, l.b.id] {
            out.push(
                grads
                    .get::<1>(id)
                    .map(|t| host(&t))
                    .unwrap_or_else(|| vec![0.0; o]),
            );
        }
    }
    out
}

/// Host values of the MLP's parameters in [`mlp_grads`] order.
pub fn mlp_values(mlp: &Mlp) -> Vec<Vec<f32>> {
    let mut out = Vec::new();
    for (_, l) in layers(mlp) {
        out.push(host(&l.v.val()));
        out.push(host(&l.g.val()));
        out.push(host(&l.b.val()));
    }
    out
}

/// Writes values (in [`mlp_values`] order) back into the MLP, keeping parameter ids.
pub fn set_mlp_values(mlp: &mut Mlp, values: &[Vec<f32>], device: &Device) {
    let mut it = values.iter();
    for (_, l) in layers_mut(mlp) {
        let (o, i) = (l.d_out(), l.d_in());
        let v = it.next().expect("v").clone();
        let g = it.next().expect("g").clone();
        let b = it.next().expect("b").clone();
        l.v = param_with_id(
            l.v.id,
            Tensor::from_data(TensorData::new(v, [o, i]), device),
        );
        l.g = param_with_id(l.g.id, Tensor::from_data(TensorData::new(g, [o]), device));
        l.b = param_with_id(l.b.id, Tensor::from_data(TensorData::new(b, [o]), device));
    }
}

/// Adam on host vectors, with gradient values clipped to `[-clip, clip]` first
/// (the paper: Adam, lr 1e-3, clip 1). Sequential, so exactly reproducible.
#[derive(Clone, Debug, PartialEq)]
pub struct HostAdam {
    /// Learning rate.
    pub lr: f32,
    /// β₁.
    pub beta1: f32,
    /// β₂.
    pub beta2: f32,
    /// ε.
    pub epsilon: f32,
    /// Gradient value clip (≤ 0: none).
    pub clip: f32,
    /// Steps taken.
    pub t: u64,
    /// First moments, one vector per parameter.
    pub m: Vec<Vec<f32>>,
    /// Second moments.
    pub v: Vec<Vec<f32>>,
}

impl HostAdam {
    /// A fresh optimizer.
    pub fn new(lr: f32, clip: f32) -> Self {
        HostAdam {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            epsilon: 1e-8,
            clip,
            t: 0,
            m: Vec::new(),
            v: Vec::new(),
        }
    }

    /// One update of `params` with `grads` (same layout).
    pub fn step(&mut self, params: &mut [Vec<f32>], grads: &[Vec<f32>]) {
        if self.m.len() != params.len() {
            self.m = params.iter().map(|p| vec![0.0; p.len()]).collect();
            self.v = self.m.clone();
        }
        self.t += 1;
        let b1t = 1.0 - (self.beta1 as f64).powi(self.t as i32);
        let b2t = 1.0 - (self.beta2 as f64).powi(self.t as i32);
        let step = (self.lr as f64 / b1t) as f32;
        let b2c = (1.0 / b2t.sqrt()) as f32;
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            for k in 0..p.len() {
                let mut gk = g[k];
                if !gk.is_finite() {
                    gk = 0.0;
                }
                if self.clip > 0.0 {
                    gk = gk.clamp(-self.clip, self.clip);
                }
                m[k] = self.beta1 * m[k] + (1.0 - self.beta1) * gk;
                v[k] = self.beta2 * v[k] + (1.0 - self.beta2) * gk * gk;
                p[k] -= step * m[k] / (v[k].sqrt() * b2c + self.epsilon);
            }
        }
    }

    /// The state as named tensors (`{prefix}.m.{k}`, `{prefix}.v.{k}`, `{prefix}.t`).
    pub fn export(&self, prefix: &str, out: &mut TensorMap) {
        for (k, (m, v)) in self.m.iter().zip(&self.v).enumerate() {
            out.insert(
                format!("{prefix}.m.{k:03}"),
                HostTensor {
                    shape: vec![m.len()],
                    data: m.clone(),
                },
            );
            out.insert(
                format!("{prefix}.v.{k:03}"),
                HostTensor {
                    shape: vec![v.len()],
                    data: v.clone(),
                },
            );
        }
        // t as two exact f32 halves (16 bits each).
        out.insert(
            format!("{prefix}.t"),
            HostTensor {
                shape: vec![4],
                data: (0..4)
                    .map(|i| ((self.t >> (16 * i)) & 0xffff) as f32)
                    .collect(),
            },
        );
    }

    /// Restores the state written by [`HostAdam::export`].
    pub fn import(&mut self, prefix: &str, map: &TensorMap) -> Result<(), String> {
        let t = map
            .get(&format!("{prefix}.t"))
            .ok_or_else(|| format!("missing `{prefix}.t`"))?;
        self.t = t
            .data
            .iter()
            .enumerate()
            .map(|(i, &h)| (h as u64) << (16 * i))
            .sum();
        self.m.clear();
        self.v.clear();
        for k in 0.. {
            let (Some(m), Some(v)) = (
                map.get(&format!("{prefix}.m.{k:03}")),
                map.get(&format!("{prefix}.v.{k:03}")),
            ) else {
                break;
            };
            self.m.push(m.data.clone());
            self.v.push(v.data.clone());
        }
        Ok(())
    }
}

/// Serializes f32 tensors in the safetensors format (8-byte little-endian header length,
/// JSON header with `dtype`, `shape`, `data_offsets`, `__metadata__`, then the data).
pub fn safetensors_bytes(tensors: &TensorMap, metadata: &BTreeMap<String, String>) -> Vec<u8> {
    let mut header = serde_json::Map::new();
    if !metadata.is_empty() {
        header.insert(
            "__metadata__".into(),
            serde_json::to_value(metadata).expect("string map"),
        );
    }
    let mut offset = 0usize;
    for (name, t) in tensors {
        let len = t.data.len() * 4;
        header.insert(
            name.clone(),
            serde_json::json!({"dtype": "F32", "shape": t.shape, "data_offsets": [offset, offset + len]}),
        );
        offset += len;
    }
    let mut text = serde_json::to_string(&header).expect("json");
    while text.len() % 8 != 0 {
        text.push(' ');
    }
    let mut out = Vec::with_capacity(8 + text.len() + offset);
    out.extend_from_slice(&(text.len() as u64).to_le_bytes());
    out.extend_from_slice(text.as_bytes());
    for t in tensors.values() {
        for v in &t.data {
            out.extend_from_slice(&v.to_le_bytes());
        }
    }
    out
}

/// Parses a safetensors file of F32 tensors: (tensors, metadata).
pub fn parse_safetensors(bytes: &[u8]) -> Result<(TensorMap, BTreeMap<String, String>), String> {
    if bytes.len() < 8 {
        return Err("shorter than the 8-byte header length".into());
    }
    let n = u64::from_le_bytes(bytes[..8].try_into().expect("8 bytes")) as usize;
    let text = bytes
        .get(8..8 + n)
        .ok_or("header runs past the end of the file")?;
    let header: serde_json::Map<String, serde_json::Value> =
        serde_json::from_slice(text).map_err(|e| format!("header: {e}"))?;
    let data = &bytes[8 + n..];
    let mut tensors = TensorMap::new();
    let mut metadata = BTreeMap::new();
    for (name, v) in header {
        if name == "__metadata__" {
            metadata = serde_json::from_value(v).map_err(|e| format!("__metadata__: {e}"))?;
            continue;
        }
        if v["dtype"] != "F32" {
            return Err(format!("tensor `{name}`: only F32 is supported"));
        }
        let shape: Vec<usize> =
            serde_json::from_value(v["shape"].clone()).map_err(|e| format!("`{name}`: {e}"))?;
        let off: [usize; 2] = serde_json::from_value(v["data_offsets"].clone())
            .map_err(|e| format!("`{name}`: {e}"))?;
        let raw = data
            .get(off[0]..off[1])
            .ok_or_else(|| format!("tensor `{name}`: data offsets past the end"))?;
        if raw.len() != shape.iter().product::<usize>() * 4 {
            return Err(format!("tensor `{name}`: size does not match its shape"));
        }
        let values = raw
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        tensors.insert(
            name,
            HostTensor {
                shape,
                data: values,
            },
        );
    }
    Ok((tensors, metadata))
}

/// Writes `bytes` to `path` through a temporary name and a rename.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> std::io::Result<()> {
    if let Some(dir) = path.parent() {
        std::fs::create_dir_all(dir)?;
    }
    let tmp = path.with_extension(format!(
        "{}.tmp",
        path.extension().and_then(|e| e.to_str()).unwrap_or("")
    ));
    {
        let mut f = std::fs::File::create(&tmp)?;
        f.write_all(bytes)?;
        f.sync_all()?;
    }
    std::fs::rename(&tmp, path)
}
