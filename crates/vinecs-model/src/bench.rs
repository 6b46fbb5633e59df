//! The SkinNet-sized training-step benchmark behind `vinecs bench train-step`: SkinNet on
//! `N × poses` points, LBS, projection into every view, a rendering-loss gather over the
//! sampled pixels, the Laplacian loss, backward, and Adam with gradient values clipped to
//! `[-1, 1]`, timed per phase on synthetic data.

use crate::losses::{NeighbourTable, laplacian_loss_deviation, rendering_loss};
use crate::nets::{MlpConfig, SeededRng, SkinNet, positional_encoding_width};
use crate::ops::{CameraTensors, PixelSamples, blended_linear, float_tensor, lbs, project};
use burn::grad_clipping::GradientClippingConfig;
use burn::optim::{AdamConfig, GradientsParams};
use burn::tensor::Device;
use glam::DVec3;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::sync::Arc;
use std::time::Instant;
use vinecs_capture::Camera;

/// What the benchmark runs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainStepConfig {
    /// Canonical points (mesh vertices) `N`.
    pub n_points: usize,
    /// Poses per batch (the paper: 4).
    pub poses: usize,
    /// Network input width (`PE(x̄)` with L = 6 is 39; the rest are pose features).
    pub inputs: usize,
    /// Hidden widths of SkinNet.
    pub hidden: Vec<usize>,
    /// Joints `J`.
    pub joints: usize,
    /// Camera views.
    pub views: usize,
    /// Sampled pixels per view.
    pub pixel_samples: usize,
    /// Include the (deviation) Laplacian loss.
    pub laplacian: bool,
    /// Use the fused ops (linear + softplus, interpolation + L1).
    pub fused: bool,
    /// Untimed warm-up iterations.
    pub warmup: usize,
    /// Timed iterations (the median is reported).
    pub iterations: usize,
    /// Seed of the synthetic data and the network.
    pub seed: u64,
}

impl TrainStepConfig {
    /// The workload for `n_points`: 4 poses, 79 inputs, 256-256-128-256-256,
    /// 24 joints, 8 views × 20000 pixels, Laplacian on, fused ops, 3 + 20 iterations.
    pub fn standard(n_points: usize) -> Self {
        TrainStepConfig {
            n_points,
            poses: 4,
            inputs: 79,
            hidden: vec![256, 256, 128, 256, 256],
            joints: 24,
            views: 8,
            pixel_samples: 20000,
            laplacian: true,
            fused: true,
            warmup: 3,
            iterations: 20,
            seed: 0,
        }
    }
}

/// Timing results, serializable for the CLI.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TrainStepStats {
    /// The configuration that ran.
    pub config: TrainStepConfig,
    /// Median wall time of one iteration, milliseconds.
    pub median_ms: f64,
    /// Fastest iteration, milliseconds.
    pub min_ms: f64,
    /// Slowest iteration, milliseconds.
    pub max_ms: f64,
    /// Median milliseconds per phase (`network`, `lbs_projection`, `render_loss`,
    /// `laplacian`, `backward`, `optimizer`).
    pub phases_ms: BTreeMap<String, f64>,
    /// Matmul GFLOP of one iteration (forward + backward) at the plain widths.
    pub matmul_gflop: f64,
    /// Matmul GFLOP the step actually runs: [`matmul_gflop`](Self::matmul_gflop) with the
    /// fused path's savings (the encoding's products once for all poses, no `dX` for it).
    pub executed_gflop: f64,
    /// Rayon threads used.
    pub threads: usize,
    /// Loss of the first and last timed iteration (sanity: finite, usually decreasing).
    pub loss_first: f32,
    /// Loss of the last timed iteration.
    pub loss_last: f32,
}

/// A closed-ish latitude–longitude sphere with about `n` vertices: positions and triangles.
fn sphere(n: usize) -> (Vec<[f32; 3]>, Vec<[u32; 3]>) {
    let cols = ((n as f64 * 2.0).sqrt().round() as usize).max(4);
    let rows = (n / cols).max(3);
    let mut pts = Vec::with_capacity(rows * cols);
    for r in 0..rows {
        let th = std::f32::consts::PI * (r as f32 + 0.5) / rows as f32;
        for c in 0..cols {
            let ph = 2.0 * std::f32::consts::PI * c as f32 / cols as f32;
            pts.push([
                0.3 * th.sin() * ph.cos(),
                0.9 * th.cos(),
                0.3 * th.sin() * ph.sin(),
            ]);
        }
    }
    let mut tris = Vec::new();
    for r in 0..rows - 1 {
        for c in 0..cols {
            let a = (r * cols + c) as u32;
            let b = (r * cols + (c + 1) % cols) as u32;
            let d = ((r + 1) * cols + c) as u32;
            let e = ((r + 1) * cols + (c + 1) % cols) as u32;
            tris.push([a, d, b]);
            tris.push([b, d, e]);
        }
    }
    (pts, tris)
}

fn random_transforms(poses: usize, joints: usize, rng: &mut SeededRng) -> Vec<f32> {
    let mut out = Vec::with_capacity(poses * joints * 12);
    for _ in 0..poses * joints {
        let axis = DVec3::new(
            rng.uniform(-1.0, 1.0) as f64,
            rng.uniform(-1.0, 1.0) as f64,
            rng.uniform(-1.0, 1.0) as f64,
        )
        .normalize_or(DVec3::Y);
        let m = glam::DMat3::from_axis_angle(axis, rng.uniform(-0.4, 0.4) as f64);
        let t = [
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.05, 0.05),
            rng.uniform(-0.05, 0.05),
        ];
        for r in 0..3 {
            out.extend_from_slice(&[
                m.x_axis[r] as f32,
                m.y_axis[r] as f32,
                m.z_axis[r] as f32,
                t[r],
            ]);
        }
    }
    out
}

fn matmul_gflop(cfg: &TrainStepConfig) -> f64 {
    let mut macs = 0usize;
    let mut prev = cfg.inputs;
    for (i, &w) in cfg.hidden.iter().enumerate() {
        let inp = if i == 2 { prev + cfg.inputs } else { prev };
        macs += inp * w;
        prev = w;
    }
    macs += prev * cfg.joints;
    // forward + two backward GEMMs, 2 flops per MAC.
    (macs * cfg.n_points * cfg.poses) as f64 * 2.0 * 3.0 / 1e9
}

/// The matmul GFLOP of one step as the fused path runs it (`Mlp::forward_conditioned`): the
/// first and skip layers' `PE · W_PEᵀ` and its `dW` once for all poses, the pose columns as a
/// per-pose bias, and per pose every other product's forward, `dW` and `dX`. The unfused
/// graph runs [`matmul_gflop`]'s plain widths.
fn executed_gflop(cfg: &TrainStepConfig, frequencies: usize) -> f64 {
    if !cfg.fused {
        return matmul_gflop(cfg);
    }
    let pe = positional_encoding_width(frequencies).min(cfg.inputs);
    let (mut shared, mut per_pose) = (0usize, 0usize);
    let mut prev = 0;
    for (i, &w) in cfg.hidden.iter().enumerate() {
        if i == 0 || i == 2 {
            shared += pe * w;
        }
        per_pose += prev * w;
        prev = w;
    }
    per_pose += prev * cfg.joints;
    // Shared: forward and dW; per pose: forward, dW and dX; 2 flops per multiply-add.
    ((2 * shared + 3 * per_pose * cfg.poses) * cfg.n_points) as f64 * 2.0 / 1e9
}

/// One GEMM's throughput: `[m, k] · [k, n]` in f32 with every rayon thread, as the
/// training step's largest products run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct GemmStats {
    /// Rows, inner and output widths `[m, k, n]`.
    pub shape: [usize; 3],
    /// Micro-kernels dispatched ([`crate::fused::gemm_simd_level`]).
    pub kernel: String,
    /// Rayon threads used.
    pub threads: usize,
    /// Median wall time of one product, milliseconds.
    pub median_ms: f64,
    /// `2 m k n` over the median time.
    pub gflops: f64,
}

/// Times `iterations` products of shape `[m, k] · [k, n]` after one warm-up (the median is
/// reported): the machine's matmul peak that a step's floor is measured against.
pub fn gemm_benchmark([m, k, n]: [usize; 3], iterations: usize) -> GemmStats {
    let mut rng = SeededRng::new(1);
    let lhs: Vec<f32> = (0..m * k).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let rhs: Vec<f32> = (0..k * n).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let mut dst = vec![0f32; m * n];
    let threads = rayon::current_num_threads();
    let mut times = Vec::new();
    for it in 0..=iterations.max(1) {
        let start = Instant::now();
        // SAFETY: the three buffers hold exactly `m·k`, `k·n` and `m·n` elements, row-major.
        unsafe {
            gemm::gemm(
                m,
                n,
                k,
                dst.as_mut_ptr(),
                1,
                n as isize,
                false,
                lhs.as_ptr(),
                1,
                k as isize,
                rhs.as_ptr(),
                1,
                n as isize,
                0.0,
                1.0,
                false,
                false,
                false,
                gemm::Parallelism::Rayon(threads),
            )
        }
        if it > 0 {
            times.push(start.elapsed().as_secs_f64() * 1e3);
        }
    }
    let median_ms = median(times);
    GemmStats {
        shape: [m, k, n],
        kernel: crate::fused::gemm_simd_level().to_string(),
        threads,
        median_ms,
        gflops: 2.0 * (m * k * n) as f64 / (median_ms * 1e6),
    }
}

fn median(mut v: Vec<f64>) -> f64 {
    v.sort_by(|a, b| a.total_cmp(b));
    if v.is_empty() {
        return 0.0;
    }
    v[v.len() / 2]
}

/// Runs the benchmark on `device` (use [`crate::default_device`] for the CPU flex backend).
pub fn train_step_benchmark(config: &TrainStepConfig, device: &Device) -> TrainStepStats {
    let cfg = config.clone();
    let mut rng = SeededRng::new(cfg.seed);
    let (pts, tris) = sphere(cfg.n_points);
    let n = pts.len();
    let b = cfg.poses;
    let frequencies = 6;
    let pose_dim = cfg
        .inputs
        .saturating_sub(positional_encoding_width(frequencies));
    let mlp = MlpConfig {
        hidden: cfg.hidden.clone(),
        fused: cfg.fused,
        ..MlpConfig::paper()
    };
    let mut net = SkinNet::new(&mlp, pose_dim, cfg.joints, cfg.seed, device);
    let points = float_tensor(pts.iter().flat_map(|p| *p).collect(), [n, 3], device);
    let pose: Vec<f32> = (0..b * pose_dim).map(|_| rng.uniform(-1.0, 1.0)).collect();
    let pose = float_tensor(pose, [b, pose_dim], device);
    let transforms = float_tensor(
        random_transforms(b, cfg.joints, &mut rng),
        [b, cfg.joints, 3, 4],
        device,
    );
    let cameras: Vec<Camera> = (0..cfg.views)
        .map(|v| {
            let a = 2.0 * std::f64::consts::PI * v as f64 / cfg.views as f64;
            Camera::look_at(
                &format!("c{v}"),
                512,
                512,
                0.8,
                DVec3::new(3.0 * a.cos(), 0.2, 3.0 * a.sin()),
                DVec3::ZERO,
                DVec3::Y,
            )
        })
        .collect();
    let cams = CameraTensors::from_cameras(&cameras, device);
    let images = b * cfg.views;

    // Pixel samples: random points inside random triangles at the starting pose.
    let uv0: Vec<f32> = {
        let w = net.forward(points.clone(), pose.clone()).detach();
        let posed = lbs(points.clone(), w, transforms.clone());
        let (uv, _) = project(posed, &cams);
        uv.into_data().try_to_vec::<f32>().expect("f32")
    };
    let mut samples = PixelSamples::default();
    let mut targets = Vec::new();
    for v in 0..cfg.views {
        for _ in 0..cfg.pixel_samples {
            let pb = (rng.next_u64() % b as u64) as u32;
            let image = pb * cfg.views as u32 + v as u32;
            let t = tris[(rng.next_u64() % tris.len() as u64) as usize];
            let (mut l1, mut l2) = (rng.uniform(0.0, 1.0), rng.uniform(0.0, 1.0));
            if l1 + l2 > 1.0 {
                (l1, l2) = (1.0 - l1, 1.0 - l2);
            }
            let l = [1.0 - l1 - l2, l1, l2];
            let mut c = [0.0f32; 2];
            for k in 0..3 {
                let r = (image as usize * n + t[k] as usize) * 2;
                c[0] += l[k] * uv0[r];
                c[1] += l[k] * uv0[r + 1];
            }
            samples.image.push(image);
            samples.centre.push([c[0] + 0.3, c[1] - 0.2]);
            samples.triangle.push(t);
            targets.push([
                rng.uniform(0.0, 1.0),
                rng.uniform(0.0, 1.0),
                rng.uniform(0.0, 1.0),
            ]);
        }
    }
    let colour_host: Vec<f32> = (0..images * n * 3).map(|_| rng.uniform(0.0, 1.0)).collect();
    let colours = float_tensor(colour_host, [images, n, 3], device);
    let plan = Arc::new(crate::fused::GatherPlan::new(&samples, n, &targets));
    let table = NeighbourTable::from_triangles(n, &tris);
    let rest_delta = float_tensor(table.delta_host(&pts), [n, 3], device);

    let mut optim = AdamConfig::new()
        .with_grad_clipping(Some(GradientClippingConfig::Value(1.0)))
        .init();
    let use_fused = cfg.fused && crate::fused::supports(device);
    let mut totals = Vec::new();
    let mut phases: BTreeMap<String, Vec<f64>> = BTreeMap::new();
    let mut losses = Vec::new();
    for it in 0..cfg.warmup + cfg.iterations {
        let mut mark = Instant::now();
        let start = mark;
        let mut lap = |name: &str, phases: &mut BTreeMap<String, Vec<f64>>| {
            let now = Instant::now();
            if it >= cfg.warmup {
                phases
                    .entry(name.to_string())
                    .or_default()
                    .push((now - mark).as_secs_f64() * 1e3);
            }
            mark = now;
        };
        let weights = net.forward(points.clone(), pose.clone());
        lap("network", &mut phases);
        let posed = lbs(points.clone(), weights.clone(), transforms.clone());
        let (uv, _) = project(posed.clone(), &cams);
        let uv = uv.reshape([images, n, 2]);
        lap("lbs_projection", &mut phases);
        let mut loss = if use_fused {
            crate::fused::interpolate_l1_planned(colours.clone(), uv, plan.clone())
        } else {
            rendering_loss(colours.clone(), uv, &samples, &targets)
        };
        lap("render_loss", &mut phases);
        if cfg.laplacian {
            let blended = blended_linear(weights, transforms.clone());
            loss = loss + laplacian_loss_deviation(posed, rest_delta.clone(), blended, &table);
        }
        lap("laplacian", &mut phases);
        let value: f32 = loss.clone().into_scalar();
        let grads = loss.backward();
        lap("backward", &mut phases);
        let grads = GradientsParams::from_grads(grads, &net);
        net = optim.step(1e-3, net, grads);
        // Make sure the update is computed inside this iteration.
        let _ = net.mlp.output.b.val().into_data();
        lap("optimizer", &mut phases);
        if it >= cfg.warmup {
            totals.push((Instant::now() - start).as_secs_f64() * 1e3);
            losses.push(value);
        }
    }
    TrainStepStats {
        median_ms: median(totals.clone()),
        min_ms: totals.iter().copied().fold(f64::INFINITY, f64::min),
        max_ms: totals.iter().copied().fold(0.0, f64::max),
        phases_ms: phases.into_iter().map(|(k, v)| (k, median(v))).collect(),
        matmul_gflop: matmul_gflop(&cfg),
        executed_gflop: executed_gflop(&cfg, frequencies),
        threads: rayon::current_num_threads(),
        loss_first: losses.first().copied().unwrap_or(f32::NAN),
        loss_last: losses.last().copied().unwrap_or(f32::NAN),
        config: cfg,
    }
}

/// The two figures: [`train_step_benchmark`] at N = 2500 and N = 10000 on the CPU
/// flex backend.
pub fn train_step_benchmark_standard(fused: bool) -> Vec<TrainStepStats> {
    let device = crate::default_device();
    [2500, 10000]
        .into_iter()
        .map(|n| {
            let cfg = TrainStepConfig {
                fused,
                ..TrainStepConfig::standard(n)
            };
            train_step_benchmark(&cfg, &device)
        })
        .collect()
}
