//! The coordinate MLPs of the paper's supplement: positional encoding, softplus (β = 100),
//! weight-normalized linear layers, the 5-layer MLP with a skip to the third layer, and the
//! networks built on it (SkinNet, AlbedoNet, ShadowNet, and the displacement ablation).

use crate::fused;
use burn::module::{Module, Param};
use burn::tensor::activation::{relu, softmax};
use burn::tensor::{Device, Tensor, TensorData};
use serde::{Deserialize, Serialize};
use std::sync::Arc;
use vinecs_skeleton::PoseLocality;

/// Softplus with sharpness `beta`: `log(1 + exp(beta x)) / beta`, evaluated as
/// `max(x, 0) + log1p(exp(-beta |x|)) / beta`, which never overflows.
pub fn softplus_beta<const D: usize>(x: Tensor<D>, beta: f32) -> Tensor<D> {
    let tail = x
        .clone()
        .abs()
        .mul_scalar(-beta)
        .exp()
        .log1p()
        .div_scalar(beta);
    relu(x) + tail
}

/// NeRF positional encoding of points `[M, 3]`: `[x, sin(2^0 π x), cos(2^0 π x), …,
/// sin(2^(L-1) π x), cos(2^(L-1) π x)]`, shape `[M, 3 + 6 L]`.
pub fn positional_encoding(points: Tensor<2>, frequencies: usize) -> Tensor<2> {
    let mut parts = vec![points.clone()];
    for k in 0..frequencies {
        let scaled = points
            .clone()
            .mul_scalar(std::f32::consts::PI * (1u64 << k) as f32);
        parts.push(scaled.clone().sin());
        parts.push(scaled.cos());
    }
    Tensor::cat(parts, 1)
}

/// Width of [`positional_encoding`]'s output for `frequencies` octaves.
pub fn positional_encoding_width(frequencies: usize) -> usize {
    3 + 6 * frequencies
}

/// A small deterministic generator (SplitMix64) for parameter initialization, so a seed
/// gives the same network on every backend.
#[derive(Clone, Debug)]
pub struct SeededRng(u64);

impl SeededRng {
    /// A generator started from `seed`.
    pub fn new(seed: u64) -> Self {
        SeededRng(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// The next raw 64-bit value.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform value in `[lo, hi)`.
    pub fn uniform(&mut self, lo: f32, hi: f32) -> f32 {
        let u = (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32;
        lo + (hi - lo) * u
    }
}

/// A linear layer with weight normalization: `W = g · v / ‖v‖` per output unit (row), then
/// `y = x Wᵀ + b`.
#[derive(Module, Debug)]
pub struct WeightNormLinear {
    /// Direction parameters `v`, `[out, in]`.
    pub v: Param<Tensor<2>>,
    /// Per-output gains `g`, `[out]`.
    pub g: Param<Tensor<1>>,
    /// Bias `b`, `[out]`.
    pub b: Param<Tensor<1>>,
}

impl WeightNormLinear {
    /// A layer with uniform `v` in `±1/sqrt(in)`, `g = ‖v‖` (so `W = v` at start) and zero bias.
    pub fn new(d_in: usize, d_out: usize, rng: &mut SeededRng, device: &Device) -> Self {
        let bound = 1.0 / (d_in as f32).sqrt();
        let v: Vec<f32> = (0..d_in * d_out)
            .map(|_| rng.uniform(-bound, bound))
            .collect();
        let g: Vec<f32> = v
            .chunks(d_in)
            .map(|row| row.iter().map(|x| x * x).sum::<f32>().sqrt())
            .collect();
        WeightNormLinear {
            v: Param::from_tensor(Tensor::from_data(TensorData::new(v, [d_out, d_in]), device)),
            g: Param::from_tensor(Tensor::from_data(TensorData::new(g, [d_out]), device)),
            b: Param::from_tensor(Tensor::zeros([d_out], device)),
        }
    }

    /// Appends `extra` input columns with zero weight (the layer's outputs do not change;
    /// gains and biases are kept).
    pub fn append_zero_inputs(&mut self, extra: usize, device: &Device) {
        let (o, i) = (self.d_out(), self.d_in());
        let old = crate::params::host(&self.v.val());
        let mut v = Vec::with_capacity(o * (i + extra));
        for row in old.chunks(i) {
            v.extend_from_slice(row);
            v.extend(std::iter::repeat_n(0.0, extra));
        }
        self.v = Param::from_tensor(Tensor::from_data(
            TensorData::new(v, [o, i + extra]),
            device,
        ));
    }

    /// Input width.
    pub fn d_in(&self) -> usize {
        self.v.shape().dims::<2>()[1]
    }

    /// Output width.
    pub fn d_out(&self) -> usize {
        self.v.shape().dims::<2>()[0]
    }

    /// The effective weight `W = g · v / ‖v‖_row`, `[out, in]`.
    pub fn weight(&self) -> Tensor<2> {
        let v = self.v.val();
        let norm = v.clone().square().sum_dim(1).sqrt();
        v * (self.g.val().unsqueeze_dim::<2>(1) / norm)
    }

    /// `x Wᵀ + b` for `x` of shape `[M, in]`.
    pub fn forward(&self, x: Tensor<2>) -> Tensor<2> {
        x.matmul(self.weight().transpose()) + self.b.val().unsqueeze_dim::<2>(0)
    }

    /// `softplus_β(x Wᵀ + b)`, through the fused op when `fused` (which is the plain graph on
    /// devices other than Flex).
    pub fn forward_softplus(&self, x: Tensor<2>, beta: f32, fused: bool) -> Tensor<2> {
        if fused {
            fused::linear_softplus(x, self.weight(), self.b.val(), beta)
        } else {
            softplus_beta(self.forward(x), beta)
        }
    }
}

/// Shape of the coordinate MLP shared by all networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MlpConfig {
    /// Hidden layer widths; the paper's are `[256, 256, 128, 256, 256]`.
    pub hidden: Vec<usize>,
    /// Index of the hidden layer whose input is re-concatenated with the network input
    /// (the paper's "third layer" is index 2); `None` for no skip.
    pub skip_layer: Option<usize>,
    /// Softplus sharpness β (the paper: 100).
    pub beta: f32,
    /// Positional-encoding octaves `L`.
    pub frequencies: usize,
    /// Use the fused linear + softplus op with hand-written backward on Flex devices.
    pub fused: bool,
}

impl MlpConfig {
    /// The supplement's exact network: 256-256-128-256-256, skip to layer 3, β = 100, L = 6.
    pub fn paper() -> Self {
        MlpConfig {
            hidden: vec![256, 256, 128, 256, 256],
            skip_layer: Some(2),
            beta: 100.0,
            frequencies: 6,
            fused: true,
        }
    }

    /// A narrower CPU preset with the same structure: 128-128-64-128-128.
    pub fn cpu() -> Self {
        MlpConfig {
            hidden: vec![128, 128, 64, 128, 128],
            ..Self::paper()
        }
    }
}

/// The coordinate MLP: hidden weight-normalized layers with softplus_β, the input
/// re-concatenated before `skip_layer`, and a linear output layer.
#[derive(Module, Debug)]
pub struct Mlp {
    /// Hidden layers in order.
    pub hidden: Vec<WeightNormLinear>,
    /// Linear output layer.
    pub output: WeightNormLinear,
    /// Skip-layer index.
    #[module(skip)]
    pub skip_layer: Option<usize>,
    /// Softplus β.
    #[module(skip)]
    pub beta: f32,
    /// Whether hidden layers use the fused op.
    #[module(skip)]
    pub fused: bool,
}

impl Mlp {
    /// An MLP from `d_in` inputs to `d_out` outputs shaped by `config`.
    pub fn new(
        config: &MlpConfig,
        d_in: usize,
        d_out: usize,
        rng: &mut SeededRng,
        device: &Device,
    ) -> Self {
        let mut hidden = Vec::new();
        let mut prev = d_in;
        for (i, &w) in config.hidden.iter().enumerate() {
            let width_in = if config.skip_layer == Some(i) && i > 0 {
                prev + d_in
            } else {
                prev
            };
            hidden.push(WeightNormLinear::new(width_in, w, rng, device));
            prev = w;
        }
        Mlp {
            hidden,
            output: WeightNormLinear::new(prev, d_out, rng, device),
            skip_layer: config.skip_layer,
            beta: config.beta,
            fused: config.fused,
        }
    }

    /// Evaluates the network on rows `[M, d_in]`, giving `[M, d_out]`.
    pub fn forward(&self, input: Tensor<2>) -> Tensor<2> {
        let mut h = input.clone();
        for (i, layer) in self.hidden.iter().enumerate() {
            if self.skip_layer == Some(i) && i > 0 {
                h = Tensor::cat(vec![h, input.clone()], 1);
            }
            h = layer.forward_softplus(h, self.beta, self.fused);
        }
        self.output.forward(h)
    }

    /// `softplus_β(x Wᵀ + b)` for an explicit weight and bias, fused where possible.
    fn softplus_layer(&self, x: Tensor<2>, w: Tensor<2>, b: Tensor<1>) -> Tensor<2> {
        if self.fused {
            fused::linear_softplus(x, w, b, self.beta)
        } else {
            softplus_beta(x.matmul(w.transpose()) + b.unsqueeze_dim::<2>(0), self.beta)
        }
    }

    /// The same rows as [`Mlp::forward`] on [`pose_conditioned_input`]`(encoded, condition)`,
    /// `[B·N, d_out]` pose-major, without building that `[B·N, E + P]` input. In the first
    /// layer and the skip layer, whose inputs hold `PE` and the condition, `PE · W_PEᵀ` is
    /// the same for every pose and is computed once, and `θ̃_b · W_Pᵀ + b` is a per-pose
    /// bias; only the skip layer's hidden input is multiplied per pose. With a `mask`
    /// `[N, P]` each point's condition is `θ̃_b ⊙ mask_n` (local pose conditioning): the
    /// pose term becomes `mask · (W_P ⊙ θ̃_b)ᵀ`, one `[N, out]` product per pose.
    pub fn forward_conditioned(
        &self,
        encoded: Tensor<2>,
        condition: Tensor<2>,
        mask: Option<Tensor<2>>,
    ) -> Tensor<2> {
        let [_, e] = encoded.dims();
        let [poses, p] = condition.dims();
        // For a layer whose input is `[prefix | PE | condition]`: the prefix's weight columns
        // (none in the first layer), the shared rows `PE · W_PEᵀ` [N, out], the per-pose
        // bias [B, out] and the condition's weight columns [out, P].
        let split = |layer: &WeightNormLinear, prefix: usize| {
            let w = layer.weight();
            let [out, d_in] = w.dims();
            let w_prefix = (prefix > 0).then(|| w.clone().slice([0..out, 0..prefix]));
            let w_pe = w.clone().slice([0..out, prefix..prefix + e]);
            let w_cond = w.slice([0..out, prefix + e..d_in]);
            let shared = encoded.clone().matmul(w_pe.transpose());
            let b = layer.b.val().unsqueeze_dim::<2>(0);
            let bias = match mask {
                None => condition.clone().matmul(w_cond.clone().transpose()) + b,
                Some(_) => b.expand([poses, out]),
            };
            (w_prefix, shared, bias, w_cond)
        };
        let skip = self.skip_layer.filter(|&s| s > 0 && s < self.hidden.len());
        type Split = (Option<Tensor<2>>, Tensor<2>, Tensor<2>, Tensor<2>);
        let splits: Vec<Option<Split>> = self
            .hidden
            .iter()
            .enumerate()
            .map(|(i, layer)| match i {
                0 => Some(split(layer, 0)),
                i if Some(i) == skip => Some(split(layer, self.hidden[i - 1].d_out())),
                _ => None,
            })
            .collect();
        // Layers without the condition: their whole weight, computed once for all poses.
        let weights: Vec<Option<Tensor<2>>> = self
            .hidden
            .iter()
            .zip(&splits)
            .map(|(l, split)| split.is_none().then(|| l.weight()))
            .collect();
        let mut rows = Vec::with_capacity(poses);
        for pose in 0..poses {
            let bias_of = |bias: &Tensor<2>| {
                let [_, out] = bias.dims();
                bias.clone().slice([pose..pose + 1, 0..out]).reshape([out])
            };
            let shift_of = |shared: &Tensor<2>, w_cond: &Tensor<2>| match &mask {
                None => shared.clone(),
                Some(m) => {
                    let theta = condition.clone().slice([pose..pose + 1, 0..p]);
                    shared.clone() + m.clone().matmul((w_cond.clone() * theta).transpose())
                }
            };
            let mut h = encoded.clone();
            for (i, layer) in self.hidden.iter().enumerate() {
                h = match &splits[i] {
                    Some((w_prefix, shared, bias, w_cond)) => {
                        let linear = w_prefix.clone().map(|w| (h, w));
                        self.shift_layer(linear, shift_of(shared, w_cond), bias_of(bias))
                    }
                    None => {
                        let w = weights[i].clone().expect("weight of an unsplit layer");
                        self.softplus_layer(h, w, layer.b.val())
                    }
                };
            }
            rows.push(self.output.forward(h));
        }
        Tensor::cat(rows, 0)
    }

    /// `softplus_β(x Wᵀ + r + b)` with the linear part optional, fused where possible.
    fn shift_layer(
        &self,
        linear: Option<(Tensor<2>, Tensor<2>)>,
        r: Tensor<2>,
        b: Tensor<1>,
    ) -> Tensor<2> {
        if self.fused {
            fused::shift_softplus(linear, r, b, self.beta)
        } else {
            shift_softplus_graph(linear, r, b, self.beta)
        }
    }
}

/// `softplus_β(x Wᵀ + r + b)` (linear part optional) as a plain tensor graph.
pub(crate) fn shift_softplus_graph(
    linear: Option<(Tensor<2>, Tensor<2>)>,
    r: Tensor<2>,
    b: Tensor<1>,
    beta: f32,
) -> Tensor<2> {
    let z = match linear {
        Some((x, w)) => x.matmul(w.transpose()) + r,
        None => r,
    };
    softplus_beta(z + b.unsqueeze_dim::<2>(0), beta)
}

/// Rows `[B·N, E + P]` of `PE(points)` (shared across the batch) joined with each pose's features.
pub fn pose_conditioned_input(encoded: Tensor<2>, pose_features: Tensor<2>) -> Tensor<2> {
    let [n, e] = encoded.dims();
    let [b, p] = pose_features.dims();
    let enc = encoded.unsqueeze_dim::<3>(0).expand([b, n, e]);
    let pose = pose_features.unsqueeze_dim::<3>(1).expand([b, n, p]);
    Tensor::cat(vec![enc, pose], 2).reshape([b * n, e + p])
}

/// SkinNet: `PE(x̄) ⊕ θ̃ → J` logits → softmax over joints (pose-dependent skinning weights).
#[derive(Module, Debug)]
pub struct SkinNet {
    /// The MLP.
    pub mlp: Mlp,
    /// Positional-encoding octaves.
    #[module(skip)]
    pub frequencies: usize,
    /// Pose-feature count (0 for the `static` ablation).
    #[module(skip)]
    pub pose_dim: usize,
    /// Joint count `J`.
    #[module(skip)]
    pub joints: usize,
    /// Local pose conditioning: each point sees its mask of the pose features (`None`:
    /// every point sees all of them, the paper's form).
    #[module(skip)]
    pub locality: Option<Arc<PoseLocality>>,
}

impl SkinNet {
    /// A SkinNet for `pose_dim` pose features and `joints` joints; `pose_dim = 0` is the
    /// `static` ablation (no pose input).
    pub fn new(
        config: &MlpConfig,
        pose_dim: usize,
        joints: usize,
        seed: u64,
        device: &Device,
    ) -> Self {
        let mut rng = SeededRng::new(seed);
        let d_in = positional_encoding_width(config.frequencies) + pose_dim;
        SkinNet {
            mlp: Mlp::new(config, d_in, joints, &mut rng, device),
            frequencies: config.frequencies,
            pose_dim,
            joints,
            locality: None,
        }
    }

    /// This static SkinNet given a `pose_dim`-feature pose input with zero weights (columns
    /// appended in the first layer and the skip layer): it gives this network's weights for
    /// every pose until those columns learn (`pose_warmup`; the static run of the same seed
    /// is its paired baseline).
    pub fn with_zero_pose_input(mut self, pose_dim: usize, device: &Device) -> Self {
        debug_assert_eq!(self.pose_dim, 0, "already pose-conditioned");
        if pose_dim == 0 {
            return self;
        }
        self.pose_dim = pose_dim;
        let skip = self
            .mlp
            .skip_layer
            .filter(|&s| s > 0 && s < self.mlp.hidden.len());
        for (i, layer) in self.mlp.hidden.iter_mut().enumerate() {
            if i == 0 || Some(i) == skip {
                layer.append_zero_inputs(pose_dim, device);
            }
        }
        self
    }

    /// The pose-feature mask `[N, P]` of canonical points `[N, 3]` under local pose
    /// conditioning (`None` without it).
    pub fn pose_mask(&self, points: &Tensor<2>) -> Option<Tensor<2>> {
        let locality = self.locality.as_ref()?;
        let host = crate::params::host(points);
        let rows: Vec<[f32; 3]> = host.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        let mask = locality.mask(&rows);
        Some(crate::ops::float_tensor(
            mask,
            [rows.len(), locality.dim()],
            &points.device(),
        ))
    }

    /// Joint logits `[B, N, J]` for canonical points `[N, 3]` and pose features `[B, P]`.
    pub fn logits(&self, points: Tensor<2>, pose_features: Tensor<2>) -> Tensor<3> {
        let mask = self.pose_mask(&points);
        self.logits_with_mask(points, pose_features, mask)
    }

    /// [`SkinNet::logits`] with the points' [`SkinNet::pose_mask`] given (computed once by
    /// a caller that queries the same points every step).
    pub fn logits_with_mask(
        &self,
        points: Tensor<2>,
        pose_features: Tensor<2>,
        mask: Option<Tensor<2>>,
    ) -> Tensor<3> {
        let [n, _] = points.dims();
        let [b, _] = pose_features.dims();
        let enc = positional_encoding(points, self.frequencies);
        if self.pose_dim == 0 {
            let out = self.mlp.forward(enc).reshape([1, n, self.joints]);
            return out.expand([b, n, self.joints]);
        }
        self.mlp
            .forward_conditioned(enc, pose_features, mask)
            .reshape([b, n, self.joints])
    }

    /// Skinning weights `[B, N, J]` (softmax over joints: each row sums to 1).
    pub fn forward(&self, points: Tensor<2>, pose_features: Tensor<2>) -> Tensor<3> {
        softmax(self.logits(points, pose_features), 2)
    }

    /// [`SkinNet::forward`] with the points' pose mask given.
    pub fn forward_with_mask(
        &self,
        points: Tensor<2>,
        pose_features: Tensor<2>,
        mask: Option<Tensor<2>>,
    ) -> Tensor<3> {
        softmax(self.logits_with_mask(points, pose_features, mask), 2)
    }
}

/// AlbedoNet: `PE(x̄) → RGB`, pose- and view-independent.
#[derive(Module, Debug)]
pub struct AlbedoNet {
    /// The MLP.
    pub mlp: Mlp,
    /// Positional-encoding octaves.
    #[module(skip)]
    pub frequencies: usize,
}

impl AlbedoNet {
    /// A new AlbedoNet.
    pub fn new(config: &MlpConfig, seed: u64, device: &Device) -> Self {
        let mut rng = SeededRng::new(seed);
        AlbedoNet {
            mlp: Mlp::new(
                config,
                positional_encoding_width(config.frequencies),
                3,
                &mut rng,
                device,
            ),
            frequencies: config.frequencies,
        }
    }

    /// Albedo `[N, 3]` of canonical points `[N, 3]` (unclipped, as in training).
    pub fn forward(&self, points: Tensor<2>) -> Tensor<2> {
        self.mlp
            .forward(positional_encoding(points, self.frequencies))
    }
}

/// ShadowNet: `PE(x̄) ⊕ θ̃ ⊕ n ⊕ d → s`; the colour multiplier is `exp(s)`.
#[derive(Module, Debug)]
pub struct ShadowNet {
    /// The MLP.
    pub mlp: Mlp,
    /// Positional-encoding octaves.
    #[module(skip)]
    pub frequencies: usize,
    /// Pose-feature count.
    #[module(skip)]
    pub pose_dim: usize,
}

impl ShadowNet {
    /// A new ShadowNet for `pose_dim` pose features.
    pub fn new(config: &MlpConfig, pose_dim: usize, seed: u64, device: &Device) -> Self {
        let mut rng = SeededRng::new(seed);
        let d_in = positional_encoding_width(config.frequencies) + pose_dim + 6;
        ShadowNet {
            mlp: Mlp::new(config, d_in, 1, &mut rng, device),
            frequencies: config.frequencies,
            pose_dim,
        }
    }

    /// The multiplier `exp(s)`, `[I, N]`, for canonical points `[N, 3]`, per-image pose
    /// features `[I, P]`, posed normals `[I, N, 3]` and unit view directions `[I, N, 3]`.
    pub fn forward(
        &self,
        points: Tensor<2>,
        pose_features: Tensor<2>,
        normals: Tensor<3>,
        view_dirs: Tensor<3>,
    ) -> Tensor<2> {
        let [n, _] = points.dims();
        let [i, _] = pose_features.dims();
        let enc = positional_encoding(points, self.frequencies);
        let rows = pose_conditioned_input(enc, pose_features);
        let rows = Tensor::cat(
            vec![
                rows,
                normals.reshape([i * n, 3]),
                view_dirs.reshape([i * n, 3]),
            ],
            1,
        );
        self.mlp.forward(rows).exp().reshape([i, n])
    }
}

/// The ablation "per-vertex displacement network instead of skinning weights":
/// `PE(x̄) ⊕ θ̃ → 3D offset`, added to the canonical points before LBS with the initial weights.
#[derive(Module, Debug)]
pub struct DisplacementNet {
    /// The MLP.
    pub mlp: Mlp,
    /// Positional-encoding octaves.
    #[module(skip)]
    pub frequencies: usize,
    /// Pose-feature count (0: one offset field for all poses, a template correction).
    #[module(skip)]
    pub pose_dim: usize,
    /// Offsets only inward along the template's normals, `−softplus(g·s(x̄))/100 n̄` (one
    /// output, depth in metres): a visual hull bounds the surface from outside, so
    /// refining it carves.
    #[module(skip)]
    pub inward: bool,
    /// The gain `g` of an inward field's depth: 1 (the depth's unit is a centimetre of
    /// `s`, so one Adam step moves it by a fraction of a millimetre); fields written
    /// before it was recorded used 100 ([`INWARD_LEGACY_GAIN`]).
    #[module(skip)]
    pub inward_gain: f32,
}

/// What an inward field's `model.json` output line says (new fields; older ones lack it).
pub const INWARD_OUTPUT: &str = "inward depth d = softplus(s)/100 m; offset −d n̄ along the template's unit normals, added to x̄ before LBS with the initial weights";

/// The depth (m) an inward field starts at, and the one stage 0 fits it to: 0.5 mm, where
/// its softplus passes about 5 % of the gradient.
pub const INWARD_START_DEPTH: f32 = 5e-4;

/// The gain of inward fields written before [`INWARD_OUTPUT`]: `softplus_100(s)`, whose
/// steep start let the first optimizer steps saturate it.
pub const INWARD_LEGACY_GAIN: f32 = 100.0;

impl DisplacementNet {
    /// A new displacement network for `pose_dim` pose features (0: pose-independent).
    pub fn new(config: &MlpConfig, pose_dim: usize, seed: u64, device: &Device) -> Self {
        Self::with_outputs(config, pose_dim, false, seed, device)
    }

    /// As [`DisplacementNet::new`]; `inward`: one output, offsets along the inward normals.
    pub fn with_outputs(
        config: &MlpConfig,
        pose_dim: usize,
        inward: bool,
        seed: u64,
        device: &Device,
    ) -> Self {
        let mut rng = SeededRng::new(seed);
        let d_in = positional_encoding_width(config.frequencies) + pose_dim;
        let outputs = if inward { 1 } else { 3 };
        let mut mlp = Mlp::new(config, d_in, outputs, &mut rng, device);
        if inward {
            // Every vertex starts at the same small depth, where the softplus still
            // passes gradient: a fit to zero would push it into the flat end.
            let start = ((100.0 * INWARD_START_DEPTH).exp() - 1.0).ln();
            mlp.output.g = Param::from_tensor(Tensor::zeros([1], device));
            mlp.output.b =
                Param::from_tensor(Tensor::from_data(TensorData::new(vec![start], [1]), device));
        }
        DisplacementNet {
            mlp,
            frequencies: config.frequencies,
            pose_dim,
            inward,
            inward_gain: 1.0,
        }
    }

    /// Offsets `[B, N, 3]`: the network's, or for an `inward` network its distance
    /// along the inward unit `normals` `[N, 3]` (unused otherwise).
    pub fn offsets(
        &self,
        points: Tensor<2>,
        pose_features: Tensor<2>,
        normals: &Tensor<2>,
    ) -> Tensor<3> {
        let raw = self.forward(points, pose_features);
        if !self.inward {
            return raw;
        }
        let [b, n, _] = raw.dims();
        let depth = softplus_beta(raw.mul_scalar(self.inward_gain), 1.0).div_scalar(100.0);
        (depth * normals.clone().unsqueeze_dim::<3>(0))
            .neg()
            .reshape([b, n, 3])
    }

    /// The network's outputs `[B, N, 3]` (`[B, N, 1]` when `inward`) for canonical points
    /// `[N, 3]` and pose features `[B, P]` (ignored by a pose-independent network).
    pub fn forward(&self, points: Tensor<2>, pose_features: Tensor<2>) -> Tensor<3> {
        let [n, _] = points.dims();
        let [b, _] = pose_features.dims();
        let k = if self.inward { 1 } else { 3 };
        let enc = positional_encoding(points, self.frequencies);
        if self.pose_dim == 0 {
            return self.mlp.forward(enc).reshape([1, n, k]).expand([b, n, k]);
        }
        self.mlp
            .forward_conditioned(enc, pose_features, None)
            .reshape([b, n, k])
    }

    /// Displaced canonical points `x̄ + offset`, `[B, N, 3]`, ready for
    /// [`crate::ops::lbs_batched`] (`normals` as in [`DisplacementNet::offsets`]).
    pub fn displaced(
        &self,
        points: Tensor<2>,
        pose_features: Tensor<2>,
        normals: &Tensor<2>,
    ) -> Tensor<3> {
        let off = self.offsets(points.clone(), pose_features, normals);
        points.unsqueeze_dim::<3>(0) + off
    }
}
