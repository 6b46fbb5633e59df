//! Host-side access to network parameters: export / import by name, gradients in the same
//! order, a deterministic host Adam (values clipped to `[-clip, clip]`), and f32
//! safetensors files (read and written with the `safetensors` crate).
//!
//! Training keeps Adam on the host so that its state is plain `Vec<f32>`s: checkpoints are
//! exact and resuming is bit-for-bit the same as not stopping.

use crate::nets::{Mlp, WeightNormLinear};
use burn::module::Param;
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor, TensorData};
use std::collections::BTreeMap;
pub use vinecs_run::StepStats;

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

/// Decay of [`HostAdam::grad_norm_mean`]: the norms of about the last 100 steps.
pub const GRAD_NORM_DECAY: f64 = 0.99;

/// Steps of a stage whose gradient `grad_norm_clip` leaves alone while the running mean
/// settles (a stage's first gradients differ from its first step's by up to 17 times).
pub const GRAD_NORM_SETTLE: u64 = 10;

/// A gradient value with non-finite values zeroed and clipped to `[-clip, clip]` (`clip` ≤ 0:
/// unclipped).
fn clip_value(g: f32, clip: f32) -> f32 {
    let g = if g.is_finite() { g } else { 0.0 };
    if clip > 0.0 { g.clamp(-clip, clip) } else { g }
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
    /// Bound on the RMS of one parameter vector's step, in units of the rate (≤ 0: none);
    /// a vector whose step exceeds it is scaled down to it (Adafactor's update clipping).
    pub update_clip: f32,
    /// Bound on a step's gradient L2 norm (after value clipping) as a multiple of the
    /// running mean of the norms before it (≤ 0: none; from step [`GRAD_NORM_SETTLE`] + 1
    /// on); a larger gradient is scaled down to it before it enters the moments.
    pub grad_norm_clip: f32,
    /// Exponential moving average (decay [`GRAD_NORM_DECAY`]) of the gradient norms
    /// admitted so far, not bias-corrected (0 before the first step).
    pub grad_norm_mean: f32,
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
            update_clip: 0.0,
            grad_norm_clip: 0.0,
            grad_norm_mean: 0.0,
            t: 0,
            m: Vec::new(),
            v: Vec::new(),
        }
    }

    /// The L2 norm of `grads` after the value clip, as [`HostAdam::step`] measures it.
    pub fn clipped_norm(&self, grads: &[Vec<f32>]) -> f64 {
        grads
            .iter()
            .flatten()
            .map(|&g| (clip_value(g, self.clip) as f64).powi(2))
            .sum::<f64>()
            .sqrt()
    }

    /// The bias-corrected running mean of the gradient norms of the steps taken so far
    /// (`None` before [`GRAD_NORM_SETTLE`] of them, while it settles).
    pub fn running_norm(&self) -> Option<f64> {
        self.norm_mean_over(self.t)
    }

    fn norm_mean_over(&self, folded: u64) -> Option<f64> {
        (folded >= GRAD_NORM_SETTLE)
            .then(|| self.grad_norm_mean as f64 / (1.0 - GRAD_NORM_DECAY.powi(folded as i32)))
    }

    /// One update of `params` with `grads` (same layout), and how large it was.
    pub fn step(&mut self, params: &mut [Vec<f32>], grads: &[Vec<f32>]) -> StepStats {
        if self.m.len() != params.len() {
            self.m = params.iter().map(|p| vec![0.0; p.len()]).collect();
            self.v = self.m.clone();
        }
        self.t += 1;
        let b1t = 1.0 - (self.beta1 as f64).powi(self.t as i32);
        let b2t = 1.0 - (self.beta2 as f64).powi(self.t as i32);
        let step = (self.lr as f64 / b1t) as f32;
        let b2c = (1.0 / b2t.sqrt()) as f32;
        let clipped_value = |gk: f32| clip_value(gk, self.clip);
        let grad_norm = self.clipped_norm(grads);
        let mut grad_scale = 1.0f32;
        if self.grad_norm_clip > 0.0 {
            // The steps before this one.
            if let Some(mean) = self.norm_mean_over(self.t - 1) {
                let limit = self.grad_norm_clip as f64 * mean;
                if grad_norm > limit {
                    grad_scale = (limit / grad_norm) as f32;
                }
            }
        }
        self.grad_norm_mean = (GRAD_NORM_DECAY * self.grad_norm_mean as f64
            + (1.0 - GRAD_NORM_DECAY) * grad_norm * grad_scale as f64)
            as f32;
        let (mut update_sq, mut update_max) = (0.0f64, 0.0f32);
        let (mut count, mut clipped) = (0usize, 0u32);
        for (((p, g), m), v) in params
            .iter_mut()
            .zip(grads)
            .zip(&mut self.m)
            .zip(&mut self.v)
        {
            // The moments first, then the step: `update_clip` needs the vector's RMS.
            let mut vector_sq = 0.0f64;
            for k in 0..p.len() {
                // Exact when unscaled: x · 1 = x.
                let gk = clipped_value(g[k]) * grad_scale;
                m[k] = self.beta1 * m[k] + (1.0 - self.beta1) * gk;
                v[k] = self.beta2 * v[k] + (1.0 - self.beta2) * gk * gk;
                let u = m[k] / (v[k].sqrt() * b2c + self.epsilon) / b1t as f32;
                vector_sq += (u as f64).powi(2);
            }
            let rms = (vector_sq / p.len().max(1) as f64).sqrt() as f32;
            let scale = if self.update_clip > 0.0 && rms > self.update_clip {
                clipped += 1;
                self.update_clip / rms
            } else {
                1.0
            };
            for k in 0..p.len() {
                let dp = step * scale * m[k] / (v[k].sqrt() * b2c + self.epsilon);
                p[k] -= dp;
                update_max = update_max.max((dp / self.lr).abs());
            }
            update_sq += vector_sq * (scale as f64).powi(2);
            count += p.len();
        }
        StepStats {
            grad_norm: grad_norm as f32,
            grad_scale,
            update_max,
            update_rms: (update_sq / count.max(1) as f64).sqrt() as f32,
            clipped,
        }
    }

    /// The state as named tensors (`{prefix}.m.{k}`, `{prefix}.v.{k}`, `{prefix}.t`).
    pub fn export(&self, prefix: &str, out: &mut TensorMap) {
        let pairs = self.m.len().min(self.v.len());
        export_vectors(&format!("{prefix}.m"), &self.m[..pairs], out);
        export_vectors(&format!("{prefix}.v"), &self.v[..pairs], out);
        out.insert(format!("{prefix}.t"), step_count_tensor(self.t));
        out.insert(
            format!("{prefix}.grad_norm_mean"),
            HostTensor {
                shape: vec![1],
                data: vec![self.grad_norm_mean],
            },
        );
    }

    /// Restores the state written by [`HostAdam::export`].
    pub fn import(&mut self, prefix: &str, map: &TensorMap) -> Result<(), String> {
        self.t = read_step_count(map, prefix)?;
        self.m = import_vectors(map, &format!("{prefix}.m"));
        self.v = import_vectors(map, &format!("{prefix}.v"));
        // Checkpoints written before the key have none.
        self.grad_norm_mean = map
            .get(&format!("{prefix}.grad_norm_mean"))
            .and_then(|t| t.data.first().copied())
            .unwrap_or(0.0);
        let pairs = self.m.len().min(self.v.len());
        self.m.truncate(pairs);
        self.v.truncate(pairs);
        Ok(())
    }
}

/// An exponential moving average of a network's parameters (Polyak averaging), the
/// network a stage hands on when `ema_decay` > 0: with a constant learning rate the last
/// iterate wanders around the optimum, and which way it is off at the last step is chance.
#[derive(Clone, Debug, PartialEq)]
pub struct ParamAverage {
    /// The decay d of `mean ← d·mean + (1 − d)·values`, capped early in a stage at
    /// (1 + t) / (10 + t) so that the first values are not held for long.
    pub decay: f32,
    /// Updates taken.
    pub t: u64,
    /// The average, one vector per parameter ([`mlp_values`] order; empty before the first update).
    pub mean: Vec<Vec<f32>>,
}

impl ParamAverage {
    /// An empty average with decay `decay`.
    pub fn new(decay: f32) -> Self {
        ParamAverage {
            decay,
            t: 0,
            mean: Vec::new(),
        }
    }

    /// Folds in the values after one optimizer step (the first call copies them).
    pub fn update(&mut self, values: &[Vec<f32>]) {
        self.t += 1;
        if self.mean.len() != values.len() {
            self.mean = values.to_vec();
            return;
        }
        let d = self.decay.min((1 + self.t) as f32 / (10 + self.t) as f32);
        for (m, v) in self.mean.iter_mut().zip(values) {
            for (a, &b) in m.iter_mut().zip(v) {
                *a = d * *a + (1.0 - d) * b;
            }
        }
    }

    /// The state as named tensors (`{prefix}.mean.{k}`, `{prefix}.t`).
    pub fn export(&self, prefix: &str, out: &mut TensorMap) {
        export_vectors(&format!("{prefix}.mean"), &self.mean, out);
        out.insert(format!("{prefix}.t"), step_count_tensor(self.t));
    }

    /// Restores the state written by [`ParamAverage::export`].
    pub fn import(&mut self, prefix: &str, map: &TensorMap) -> Result<(), String> {
        self.t = read_step_count(map, prefix)?;
        self.mean = import_vectors(map, &format!("{prefix}.mean"));
        Ok(())
    }
}

/// Steps per window of [`DriftGuard`]: long enough that sampling noise moves a window's
/// mean loss by a few per cent at most (up to 1.6 % in the logs of docs/benchmarks.md).
pub const DRIFT_WINDOW: usize = 100;

/// Rollbacks one stage may take before its [`DriftGuard`] stands down, so that a stage whose
/// loss has a lasting reason to rise is not held at one state.
pub const DRIFT_ROLLBACKS: u32 = 4;

/// What a trained network and its optimizer were at a point of a stage.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainerState {
    /// The network's parameters ([`mlp_values`] order).
    pub values: Vec<Vec<f32>>,
    /// The optimizer.
    pub adam: HostAdam,
    /// The parameter average.
    pub ema: ParamAverage,
}

/// What [`DriftGuard::observe`] says of a step.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Watch {
    /// Nothing to do.
    Continue,
    /// A window ended with the stage's lowest mean loss so far: keep this state.
    Best,
    /// A window's mean loss exceeded the best by more than the tolerance: go back to the
    /// kept state.
    Drifted {
        /// The window's mean loss.
        mean: f64,
        /// The best window's mean loss.
        best: f64,
        /// The step after the best window (where the kept state stands).
        best_step: usize,
    },
    /// A window drifted after the stage's [`DRIFT_ROLLBACKS`] were used: said once, and the
    /// stage goes on unguarded.
    StoodDown {
        /// The window's mean loss.
        mean: f64,
        /// The best window's mean loss.
        best: f64,
    },
}

/// Rolls a stage back to its best window when its loss drifts (`drift_guard`, not in the
/// paper): the mean loss of each window of [`DRIFT_WINDOW`] steps is compared with the
/// lowest so far; one more than `1 + tolerance` times it sends the trainer back to the
/// state at the end of that best window, after which the stage goes on with its later
/// steps' samples. It removes both a spike and a slow drift, where clips see only spikes.
#[derive(Clone, Debug, PartialEq)]
pub struct DriftGuard {
    /// The relative rise of a window's mean that counts as a drift (≤ 0: off).
    pub tolerance: f32,
    /// Sum of the current window's losses.
    pub sum: f64,
    /// Steps in the current window.
    pub count: usize,
    /// The lowest window mean of the stage (∞ before the first window).
    pub best: f64,
    /// The step after the best window.
    pub best_step: usize,
    /// Rollbacks taken in this stage; one more than [`DRIFT_ROLLBACKS`] once it has stood
    /// down.
    pub rollbacks: u32,
    /// The state at the end of the best window.
    pub best_state: Option<TrainerState>,
}

impl DriftGuard {
    /// A guard for a new stage.
    pub fn new(tolerance: f32) -> Self {
        DriftGuard {
            tolerance,
            sum: 0.0,
            count: 0,
            best: f64::INFINITY,
            best_step: 0,
            rollbacks: 0,
            best_state: None,
        }
    }

    /// Folds in the loss of step `step` of the stage (a non-finite loss counts as a drift
    /// of its window).
    pub fn observe(&mut self, step: usize, loss: f32) -> Watch {
        if self.tolerance <= 0.0 {
            return Watch::Continue;
        }
        self.sum += if loss.is_finite() {
            loss as f64
        } else {
            f64::INFINITY
        };
        self.count += 1;
        if self.count < DRIFT_WINDOW {
            return Watch::Continue;
        }
        let mean = self.sum / self.count as f64;
        self.sum = 0.0;
        self.count = 0;
        if mean < self.best {
            self.best = mean;
            self.best_step = step + 1;
            return Watch::Best;
        }
        let stood_down = self.rollbacks > DRIFT_ROLLBACKS;
        if mean <= self.best * (1.0 + self.tolerance as f64)
            || self.best_state.is_none()
            || stood_down
        {
            return Watch::Continue;
        }
        self.rollbacks += 1;
        if self.rollbacks <= DRIFT_ROLLBACKS {
            Watch::Drifted {
                mean,
                best: self.best,
                best_step: self.best_step,
            }
        } else {
            Watch::StoodDown {
                mean,
                best: self.best,
            }
        }
    }

    /// The scalars as one line of text (checkpoint metadata; f64 written exactly).
    pub fn scalars(&self) -> String {
        format!(
            "{} {} {} {} {}",
            self.sum, self.count, self.best, self.best_step, self.rollbacks
        )
    }

    /// The state as named tensors under `{prefix}` (empty while no window has ended).
    pub fn export(&self, prefix: &str, out: &mut TensorMap) {
        if let Some(s) = &self.best_state {
            export_vectors(&format!("{prefix}.values"), &s.values, out);
            s.adam.export(&format!("{prefix}.adam"), out);
            s.ema.export(&format!("{prefix}.ema"), out);
        }
    }

    /// Restores the state written by [`DriftGuard::scalars`] and [`DriftGuard::export`];
    /// `adam` and `ema` are the stage's fresh optimizer and average (their settings).
    pub fn import(
        &mut self,
        scalars: &str,
        prefix: &str,
        map: &TensorMap,
        adam: &HostAdam,
        ema: &ParamAverage,
    ) -> Result<(), String> {
        let f: Vec<&str> = scalars.split_whitespace().collect();
        let bad = || format!("drift guard state `{scalars}` is not five numbers");
        if f.len() != 5 {
            return Err(bad());
        }
        self.sum = f[0].parse().map_err(|_| bad())?;
        self.count = f[1].parse().map_err(|_| bad())?;
        self.best = f[2].parse().map_err(|_| bad())?;
        self.best_step = f[3].parse().map_err(|_| bad())?;
        self.rollbacks = f[4].parse().map_err(|_| bad())?;
        let values = import_vectors(map, &format!("{prefix}.values"));
        self.best_state = if values.is_empty() {
            None
        } else {
            let mut a = adam.clone();
            a.import(&format!("{prefix}.adam"), map)?;
            let mut e = ema.clone();
            if e.decay > 0.0 {
                e.import(&format!("{prefix}.ema"), map)?;
            }
            Some(TrainerState {
                values,
                adam: a,
                ema: e,
            })
        };
        Ok(())
    }
}

/// Vectors as tensors `{key}.000`, `{key}.001`, … (optimizer state, one per parameter).
fn export_vectors(key: &str, vectors: &[Vec<f32>], out: &mut TensorMap) {
    for (k, v) in vectors.iter().enumerate() {
        out.insert(
            format!("{key}.{k:03}"),
            HostTensor {
                shape: vec![v.len()],
                data: v.clone(),
            },
        );
    }
}

/// The vectors written by [`export_vectors`], up to the first missing index.
fn import_vectors(map: &TensorMap, key: &str) -> Vec<Vec<f32>> {
    (0..)
        .map_while(|k| map.get(&format!("{key}.{k:03}")))
        .map(|t| t.data.clone())
        .collect()
}

/// A step count as four exact f32 halves of 16 bits each (f32 holds integers to 2²⁴).
fn step_count_tensor(t: u64) -> HostTensor {
    HostTensor {
        shape: vec![4],
        data: (0..4).map(|i| ((t >> (16 * i)) & 0xffff) as f32).collect(),
    }
}

/// Reads `{prefix}.t` written by [`step_count_tensor`].
fn read_step_count(map: &TensorMap, prefix: &str) -> Result<u64, String> {
    let t = map
        .get(&format!("{prefix}.t"))
        .ok_or_else(|| format!("missing `{prefix}.t`"))?;
    Ok(t.data
        .iter()
        .enumerate()
        .map(|(i, &h)| (h as u64) << (16 * i))
        .sum())
}

/// A [`HostTensor`] as a safetensors F32 view (little-endian bytes).
struct F32View<'a>(&'a HostTensor);

impl safetensors::View for F32View<'_> {
    fn dtype(&self) -> safetensors::Dtype {
        safetensors::Dtype::F32
    }
    fn shape(&self) -> &[usize] {
        &self.0.shape
    }
    fn data(&self) -> std::borrow::Cow<'_, [u8]> {
        self.0.data.iter().flat_map(|v| v.to_le_bytes()).collect()
    }
    fn data_len(&self) -> usize {
        self.0.data.len() * 4
    }
}

/// Serializes f32 tensors in the safetensors format (the `safetensors` crate; no
/// `__metadata__` entry when `metadata` is empty). Errors when a tensor's values do not
/// fill its shape.
pub fn safetensors_bytes(
    tensors: &TensorMap,
    metadata: &BTreeMap<String, String>,
) -> Result<Vec<u8>, String> {
    for (name, t) in tensors {
        if t.data.len() != t.shape.iter().product::<usize>() {
            return Err(format!(
                "tensor `{name}`: {} values for shape {:?}",
                t.data.len(),
                t.shape
            ));
        }
    }
    let info = (!metadata.is_empty()).then(|| {
        metadata
            .iter()
            .map(|(k, v)| (k.clone(), v.clone()))
            .collect()
    });
    safetensors::serialize(tensors.iter().map(|(n, t)| (n.as_str(), F32View(t))), info)
        .map_err(|e| format!("safetensors: {e}"))
}

/// Parses a safetensors file of F32 tensors (the `safetensors` crate): (tensors, metadata).
pub fn parse_safetensors(bytes: &[u8]) -> Result<(TensorMap, BTreeMap<String, String>), String> {
    let (_, header) =
        safetensors::SafeTensors::read_metadata(bytes).map_err(|e| format!("header: {e}"))?;
    let metadata: BTreeMap<String, String> = header
        .metadata()
        .as_ref()
        .map(|m| m.iter().map(|(k, v)| (k.clone(), v.clone())).collect())
        .unwrap_or_default();
    let file = safetensors::SafeTensors::deserialize(bytes).map_err(|e| format!("{e}"))?;
    let mut tensors = TensorMap::new();
    for (name, view) in file.iter() {
        if view.dtype() != safetensors::Dtype::F32 {
            return Err(format!(
                "tensor `{name}`: only F32 is supported, not {:?}",
                view.dtype()
            ));
        }
        let data = view
            .data()
            .chunks_exact(4)
            .map(|c| f32::from_le_bytes(c.try_into().expect("4 bytes")))
            .collect();
        tensors.insert(
            name.to_string(),
            HostTensor {
                shape: view.shape().to_vec(),
                data,
            },
        );
    }
    Ok((tensors, metadata))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The hand-written writer of earlier versions (checkpoints and `networks.safetensors`
    /// on disk were written by it): a `__metadata__` entry first, tensors in name order,
    /// the header padded with spaces to 8 bytes.
    fn legacy_safetensors_bytes(
        tensors: &TensorMap,
        metadata: &BTreeMap<String, String>,
    ) -> Vec<u8> {
        let mut header = serde_json::Map::new();
        if !metadata.is_empty() {
            header.insert(
                "__metadata__".into(),
                serde_json::to_value(metadata).unwrap(),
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
        let mut text = serde_json::to_string(&header).unwrap();
        while text.len() % 8 != 0 {
            text.push(' ');
        }
        let mut out = (text.len() as u64).to_le_bytes().to_vec();
        out.extend_from_slice(text.as_bytes());
        for t in tensors.values() {
            for v in &t.data {
                out.extend_from_slice(&v.to_le_bytes());
            }
        }
        out
    }

    fn sample() -> (TensorMap, BTreeMap<String, String>) {
        let mut m = TensorMap::new();
        m.insert(
            "skin.hidden.0.v".into(),
            HostTensor {
                shape: vec![2, 3],
                data: vec![1.0, -2.5, 3.25, f32::MIN_POSITIVE, 0.0, -0.0],
            },
        );
        m.insert(
            "adam.t".into(),
            HostTensor {
                shape: vec![4],
                data: vec![7.0, 0.0, 0.0, 0.0],
            },
        );
        m.insert(
            "empty".into(),
            HostTensor {
                shape: vec![0, 5],
                data: vec![],
            },
        );
        let meta = BTreeMap::from([
            ("format".to_string(), "vinecs-train-checkpoint".to_string()),
            ("stage".to_string(), "refine".to_string()),
            ("config".to_string(), "seed = 3\n[network]\n".to_string()),
        ]);
        (m, meta)
    }

    #[test]
    fn files_of_the_earlier_writer_still_parse() {
        let (m, meta) = sample();
        let (got, got_meta) = parse_safetensors(&legacy_safetensors_bytes(&m, &meta)).unwrap();
        assert_eq!(got, m);
        assert_eq!(got_meta, meta);
        let (got, got_meta) =
            parse_safetensors(&legacy_safetensors_bytes(&m, &BTreeMap::new())).unwrap();
        assert_eq!(got, m);
        assert!(got_meta.is_empty());
    }

    #[test]
    fn round_trip_and_errors() {
        let (m, meta) = sample();
        let bytes = safetensors_bytes(&m, &meta).unwrap();
        assert_eq!(parse_safetensors(&bytes).unwrap(), (m.clone(), meta));
        assert!(parse_safetensors(&bytes[..bytes.len() - 1]).is_err());
        assert!(parse_safetensors(&bytes[..5]).is_err());
        let mut bad = m;
        bad.get_mut("adam.t").unwrap().data.pop();
        let e = safetensors_bytes(&bad, &BTreeMap::new()).unwrap_err();
        assert!(e.contains("adam.t"), "{e}");
    }

    /// The average's known values: the first update copies, the next ones use the capped
    /// decay (1 + t) / (10 + t) until it reaches `decay`; a constant input stays put; the
    /// state survives export and import.
    #[test]
    fn parameter_average_follows_the_capped_decay() {
        let mut a = ParamAverage::new(0.5);
        a.update(&[vec![4.0, -2.0]]);
        assert_eq!(a.mean, vec![vec![4.0, -2.0]]);
        // t = 2: d = min(0.5, 3 / 12) = 0.25.
        a.update(&[vec![0.0, 2.0]]);
        assert_eq!(a.mean, vec![vec![1.0, 1.0]]);
        // t = 3: d = min(0.5, 4 / 13); t = 10 on: d = 0.5 (11 / 20 > 0.5).
        a.update(&[vec![1.0, 1.0]]);
        assert_eq!(a.mean, vec![vec![1.0, 1.0]]);
        for _ in 3..9 {
            a.update(&[vec![1.0, 1.0]]);
        }
        a.update(&[vec![3.0, 1.0]]);
        assert_eq!(a.t, 10);
        assert!((a.mean[0][0] - 2.0).abs() < 1e-6, "{:?}", a.mean);
        let mut m = TensorMap::new();
        a.export("ema", &mut m);
        let mut b = ParamAverage::new(0.5);
        b.import("ema", &m).unwrap();
        assert_eq!(b, a);
        assert!(ParamAverage::new(0.5).import("x", &m).is_err());
    }

    /// Adam's step after a long run of tiny gradients, when a gradient of 1 arrives: about
    /// (1 − β₁)/√(1 − β₂) times the rate (3.2 at β₂ = 0.999, 0.45 at β₂ = 0.95).
    #[test]
    fn adam_step_after_a_quiet_spell_is_bounded_by_beta2() {
        let jump = |beta2: f32| {
            let mut adam = HostAdam {
                beta2,
                ..HostAdam::new(1e-3, 0.0)
            };
            let mut p = vec![vec![0.0f32]];
            for _ in 0..5000 {
                adam.step(&mut p, &[vec![1e-6]]);
            }
            let before = p[0][0];
            adam.step(&mut p, &[vec![1.0]]);
            (before - p[0][0]) / 1e-3
        };
        let (slow, fast) = (jump(0.999), jump(0.95));
        let bound = |b2: f32| 0.1 / (1.0 - b2).sqrt();
        assert!((slow - bound(0.999)).abs() < 0.02 * bound(0.999), "{slow}");
        assert!((fast - bound(0.95)).abs() < 0.02 * bound(0.95), "{fast}");
    }

    #[test]
    fn update_clip_bounds_a_vectors_step_rms_and_leaves_the_others() {
        // Vector 0 is quiet, then gets a gradient of 1 everywhere (a step of about
        // 3.16 rates per element); vector 1 keeps its steady gradient (about 1 rate).
        let run = |update_clip: f32| {
            let mut adam = HostAdam {
                update_clip,
                ..HostAdam::new(1e-3, 0.0)
            };
            let mut p = vec![vec![0.0f32; 4], vec![0.0f32; 2]];
            for _ in 0..5000 {
                adam.step(&mut p, &[vec![1e-6; 4], vec![1e-6; 2]]);
            }
            let before = p.clone();
            let stats = adam.step(&mut p, &[vec![1.0; 4], vec![1e-6; 2]]);
            let moved: Vec<Vec<f32>> = before
                .iter()
                .zip(&p)
                .map(|(b, a)| b.iter().zip(a).map(|(b, a)| (b - a) / 1e-3).collect())
                .collect();
            (moved, stats)
        };
        let (free, free_stats) = run(0.0);
        let (bounded, bounded_stats) = run(1.0);
        let jump = 0.1 / (1.0f32 - 0.999).sqrt();
        for k in 0..4 {
            assert!((free[0][k] - jump).abs() < 0.02 * jump, "{}", free[0][k]);
            assert!((bounded[0][k] - 1.0).abs() < 1e-4, "{}", bounded[0][k]);
        }
        assert_eq!(
            free[1], bounded[1],
            "a vector within the bound is not touched"
        );
        assert!(free[1][0] > 0.9 && free[1][0] < 1.0, "{}", free[1][0]);
        // The step's statistics: the clipped gradient's norm, the largest step and RMS.
        assert!((free_stats.grad_norm - 2.0).abs() < 1e-4);
        assert!((free_stats.update_max - free[0][0]).abs() < 1e-3);
        assert_eq!((free_stats.clipped, bounded_stats.clipped), (0, 1));
        assert!((bounded_stats.update_max - 1.0).abs() < 1e-3);
        let rms = ((4.0 + 2.0 * free[1][0].powi(2)) / 6.0).sqrt();
        assert!(
            (bounded_stats.update_rms - rms).abs() < 1e-3,
            "{}",
            bounded_stats.update_rms
        );
    }

    #[test]
    fn grad_norm_clip_scales_an_outlier_gradient_to_a_multiple_of_the_running_norm() {
        let adam_with = |grad_norm_clip: f32| HostAdam {
            grad_norm_clip,
            ..HostAdam::new(1e-3, 0.0)
        };
        // Norm 1 for 50 steps (the first 10 would pass even if large), then norm 40.
        let steady = [vec![0.6f32, 0.0], vec![0.8]];
        let outlier = [vec![24.0f32, 0.0], vec![32.0]];
        let mut a = adam_with(5.0);
        let mut p = vec![vec![0.0f32; 2], vec![0.0]];
        let first = a.step(&mut p, &[vec![30.0, 0.0], vec![40.0]]);
        assert_eq!(first.grad_scale, 1.0, "the first steps are not clipped");
        for _ in 0..50 {
            let s = a.step(&mut p, &steady);
            assert_eq!(s.grad_scale, 1.0);
        }
        // The running mean (bias-corrected) after 51 norms: 50 at 1 and one at 50.
        let d = GRAD_NORM_DECAY;
        let raw = (1.0 - d) * 50.0 * d.powi(50) + (1.0 - d.powi(50));
        let mean = raw / (1.0 - d.powi(51));
        assert!((a.grad_norm_mean as f64 - raw).abs() < 1e-5 * raw);
        let mut b = a.clone();
        let stats = a.step(&mut p.clone(), &outlier);
        assert!(
            (stats.grad_norm - 40.0).abs() < 1e-4,
            "the log keeps the raw norm"
        );
        let expected = (5.0 * mean / 40.0) as f32;
        assert!(
            (stats.grad_scale - expected).abs() < 1e-5,
            "{}",
            stats.grad_scale
        );
        // The moments saw the scaled gradient, as a step with it would have.
        let scaled: Vec<Vec<f32>> = outlier
            .iter()
            .map(|v| v.iter().map(|g| g * stats.grad_scale).collect())
            .collect();
        b.grad_norm_clip = 0.0;
        b.step(&mut p.clone(), &scaled);
        assert_eq!((&a.m, &a.v), (&b.m, &b.v));
        // An ordinary gradient after it passes, and the mean survives a checkpoint.
        assert_eq!(a.step(&mut p, &steady).grad_scale, 1.0);
        let mut map = TensorMap::new();
        a.export("adam", &mut map);
        let mut back = HostAdam::new(1e-3, 0.0);
        back.import("adam", &map).unwrap();
        assert_eq!(back.grad_norm_mean, a.grad_norm_mean);
        assert_eq!((back.t, &back.m), (a.t, &a.m));
    }

    #[test]
    fn drift_guard_keeps_the_best_window_and_names_a_drift_past_the_tolerance() {
        let feed = |g: &mut DriftGuard, first: usize, loss: f32| -> Vec<Watch> {
            (first..first + DRIFT_WINDOW)
                .map(|s| g.observe(s, loss))
                .filter(|w| *w != Watch::Continue)
                .collect()
        };
        let mut off = DriftGuard::new(0.0);
        assert!(feed(&mut off, 0, 1.0).is_empty() && feed(&mut off, 100, 9.0).is_empty());

        let mut g = DriftGuard::new(0.1);
        assert_eq!(feed(&mut g, 0, 1.0), [Watch::Best]);
        // No state kept yet: a drift cannot be rolled back.
        assert!(feed(&mut g, 100, 2.0).is_empty());
        g.best_state = Some(TrainerState {
            values: vec![vec![1.0, 2.0]],
            adam: HostAdam::new(1e-3, 1.0),
            ema: ParamAverage::new(0.0),
        });
        assert_eq!(feed(&mut g, 200, 0.5), [Watch::Best]);
        assert_eq!(g.best_step, 300);
        // Just under 10 % above the best is tolerated, a hair over it is a drift.
        assert!(feed(&mut g, 300, 0.549).is_empty());
        let drift = Watch::Drifted {
            mean: 0.5501f32 as f64,
            best: 0.5,
            best_step: 300,
        };
        for _ in 0..DRIFT_ROLLBACKS {
            assert_eq!(feed(&mut g, 400, 0.5501), [drift]);
        }
        // The guard stands down, says so once, and then lets every drift pass.
        assert_eq!(
            feed(&mut g, 400, 0.6),
            [Watch::StoodDown {
                mean: 0.6f32 as f64,
                best: 0.5
            }]
        );
        assert!(feed(&mut g, 500, 0.7).is_empty() && feed(&mut g, 600, 0.7).is_empty());
        assert_eq!(g.rollbacks, DRIFT_ROLLBACKS + 1);
        // A non-finite loss makes its window a drift.
        let mut h = DriftGuard::new(0.1);
        feed(&mut h, 0, 1.0);
        h.best_state = g.best_state.clone();
        let mut w: Vec<Watch> = (100..199).map(|s| h.observe(s, 1.0)).collect();
        w.push(h.observe(199, f32::NAN));
        assert!(matches!(w[99], Watch::Drifted { mean, .. } if mean.is_infinite()));

        // Scalars and kept state round-trip through a checkpoint's pieces.
        g.sum = 0.1 + 0.2;
        g.count = 7;
        let mut map = TensorMap::new();
        g.export("guard", &mut map);
        let mut back = DriftGuard::new(0.1);
        back.import(
            &g.scalars(),
            "guard",
            &map,
            &HostAdam::new(1e-3, 1.0),
            &ParamAverage::new(0.0),
        )
        .unwrap();
        assert_eq!(back, g);
        assert!(
            back.import(
                "1 2 x",
                "guard",
                &map,
                &HostAdam::new(1e-3, 1.0),
                &ParamAverage::new(0.0)
            )
            .is_err()
        );
    }
}
