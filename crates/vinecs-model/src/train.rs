//! Training (DESIGN §4.6, §4.12; the paper's "Training Strategy"): stage 0 fits SkinNet to
//! the bone-heat weights, stage 1 trains SkinNet with silhouette + Laplacian + skinning +
//! part regularizers, stage 2 AlbedoNet and stage 3 ShadowNet with the rendering loss, stage
//! 4 refines SkinNet with all losses. Host Adam (lr 1e-3, gradient values clipped to ±1),
//! batches of frames, view subsampling, per-step losses in `<run>/train/losses.jsonl`,
//! atomic checkpoints and bit-exact resume.
//!
//! Determinism: every random choice of a step comes from a generator seeded by
//! `(seed, stage, step)`; the CPU side (rasterization, sampling) is assembled in image
//! order; Adam runs sequentially on the host. Resuming from a checkpoint therefore repeats
//! exactly what an unbroken run does (see `tests/train.rs`).

use crate::config::{LaplacianForm, LossReduction, LossWeights, ShadowPose, TrainConfig};
use crate::data::{
    FramePose, GtView, ImageTargets, TrainData, assemble, image_targets, vertex_normals,
};
use crate::description::{ModelDescription, NetworkDescription, NetworkDescriptions};
use crate::losses::{
    NeighbourTable, SilhouetteTargets, geodesic_penalty, laplacian_loss_absolute,
    laplacian_loss_deviation, oracle_loss, part_regularizer, pose_response_penalty,
    silhouette_loss_scaled, skinning_regularizer,
};
use crate::nets::{AlbedoNet, DisplacementNet, Mlp, SeededRng, ShadowNet, SkinNet};
use crate::ops::{
    CameraTensors, PixelSamples, blended_linear, float_tensor, index_tensor, lbs, lbs_batched,
    project,
};
use crate::params::{
    DriftGuard, HostAdam, ParamAverage, TensorMap, TrainerState, Watch, export_mlp, import_mlp,
    mlp_grads, mlp_values, parse_safetensors, safetensors_bytes, set_mlp_values,
};
use burn::optim::GradientsParams;
use burn::tensor::{Device, Tensor};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Instant;
use vinecs_geometry::io::write_bytes_atomic;
pub use vinecs_run::{Drift, LossRecord, Rollback, RunDir};
use vinecs_skeleton::PoseLocality;

/// Training errors.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// Data loading failed.
    #[error(transparent)]
    Data(#[from] crate::data::DataError),
    /// File I/O in the run folder.
    #[error("{path}: {message}")]
    Io {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
    /// A file of the run folder could not be read or written.
    #[error(transparent)]
    File(#[from] vinecs_geometry::FileError),
    /// Invalid configuration or checkpoint.
    #[error("{0}")]
    Invalid(String),
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Io {
        path: path.to_path_buf(),
        message: e.to_string(),
    }
}

/// The training stages in order.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Stage {
    /// 0: SkinNet regression onto the initial weights.
    Fit,
    /// 1: SkinNet, silhouette + regularizers.
    Silhouette,
    /// 2: AlbedoNet, rendering loss.
    Albedo,
    /// 3: ShadowNet, rendering loss.
    Shadow,
    /// 4: SkinNet, all losses.
    Refine,
}

impl Stage {
    /// All stages in order.
    pub const ALL: [Stage; 5] = [
        Stage::Fit,
        Stage::Silhouette,
        Stage::Albedo,
        Stage::Shadow,
        Stage::Refine,
    ];

    /// The stage's index (0–4).
    pub fn index(self) -> usize {
        Stage::ALL.iter().position(|&s| s == self).expect("listed")
    }

    /// The stage's name (`fit`, `silhouette`, `albedo`, `shadow`, `refine`).
    pub fn name(self) -> &'static str {
        match self {
            Stage::Fit => "fit",
            Stage::Silhouette => "silhouette",
            Stage::Albedo => "albedo",
            Stage::Shadow => "shadow",
            Stage::Refine => "refine",
        }
    }

    fn trains_geometry(self) -> bool {
        matches!(self, Stage::Fit | Stage::Silhouette | Stage::Refine)
    }
}

/// The stages a config runs and their iteration counts (ablations skip stages).
pub fn schedule(config: &TrainConfig) -> Vec<(Stage, usize)> {
    let it = &config.iterations;
    let ab = &config.ablation;
    let appearance = !ab.no_rendering && !ab.static_appearance;
    Stage::ALL
        .into_iter()
        .filter_map(|s| {
            let n = match s {
                Stage::Fit => it.fit,
                Stage::Silhouette => it.silhouette,
                Stage::Albedo if appearance => it.albedo,
                Stage::Shadow if appearance && !ab.albedo_only => it.shadow,
                Stage::Refine => it.refine,
                _ => 0,
            };
            (n > 0).then_some((s, n))
        })
        .collect()
}

/// All networks of a run.
#[derive(Clone, Debug)]
pub struct Networks {
    /// SkinNet (unused by the displacement ablation).
    pub skin: SkinNet,
    /// AlbedoNet.
    pub albedo: AlbedoNet,
    /// ShadowNet.
    pub shadow: ShadowNet,
    /// The displacement network (the `displacement` ablation only).
    pub displacement: Option<DisplacementNet>,
}

impl Networks {
    /// Fresh networks for `pose_dim` features and `joints` outputs, seeded by `seed`.
    pub fn new(config: &TrainConfig, pose_dim: usize, joints: usize, device: &Device) -> Self {
        let net = &config.network;
        let skin_pose = if config.ablation.static_weights {
            0
        } else {
            pose_dim
        };
        let s = config.seed.wrapping_mul(0x100);
        let skin = if config.pose_warmup > 0 {
            SkinNet::new(net, 0, joints, s ^ 1, device).with_zero_pose_input(skin_pose, device)
        } else {
            SkinNet::new(net, skin_pose, joints, s ^ 1, device)
        };
        Networks {
            skin,
            albedo: AlbedoNet::new(net, s ^ 2, device),
            shadow: ShadowNet::new(net, pose_dim, s ^ 3, device),
            displacement: config.ablation.displacement.then(|| {
                let p = if config.displacement_pose {
                    pose_dim
                } else {
                    0
                };
                DisplacementNet::with_outputs(net, p, config.displacement_inward, s ^ 4, device)
            }),
        }
    }

    /// All parameters by name (`skin.…`, `albedo.…`, `shadow.…`, `displacement.…`).
    pub fn export(&self) -> TensorMap {
        let mut m = TensorMap::new();
        export_mlp(&self.skin.mlp, "skin", &mut m);
        export_mlp(&self.albedo.mlp, "albedo", &mut m);
        export_mlp(&self.shadow.mlp, "shadow", &mut m);
        if let Some(d) = &self.displacement {
            export_mlp(&d.mlp, "displacement", &mut m);
        }
        m
    }

    /// Restores parameters written by [`Networks::export`].
    pub fn import(&mut self, map: &TensorMap, device: &Device) -> Result<(), String> {
        import_mlp(&mut self.skin.mlp, "skin", map, device)?;
        import_mlp(&mut self.albedo.mlp, "albedo", map, device)?;
        import_mlp(&mut self.shadow.mlp, "shadow", map, device)?;
        if let Some(d) = &mut self.displacement {
            import_mlp(&mut d.mlp, "displacement", map, device)?;
        }
        Ok(())
    }

    /// A copy whose parameters track no gradients (frozen networks must not build autodiff
    /// graphs that no backward pass consumes: burn keeps those alive, ~40 MB a step).
    pub fn frozen(&self) -> Self {
        use burn::module::Module;
        Networks {
            skin: self.skin.clone().no_grad(),
            albedo: self.albedo.clone().no_grad(),
            shadow: self.shadow.clone().no_grad(),
            displacement: self.displacement.clone().map(|d| d.no_grad()),
        }
    }

    fn trained_mlp(&mut self, stage: Stage) -> &mut Mlp {
        match stage {
            Stage::Albedo => &mut self.albedo.mlp,
            Stage::Shadow => &mut self.shadow.mlp,
            _ => match &mut self.displacement {
                Some(d) => &mut d.mlp,
                None => &mut self.skin.mlp,
            },
        }
    }
}

/// What the progress callback sees.
#[derive(Clone, Debug)]
pub enum Progress<'a> {
    /// A stage begins (`start` > 0 when resuming inside it).
    StageStart {
        /// The stage.
        stage: Stage,
        /// Its iterations.
        total: usize,
        /// First step that will run.
        start: usize,
    },
    /// A step finished.
    Step(&'a LossRecord),
    /// A stage ended.
    StageEnd(Stage),
}

/// How a call to [`train`] runs.
pub struct TrainOptions<'a> {
    /// The run folder (`<run>/train/` is written).
    pub run: PathBuf,
    /// Continue from `<run>/train/checkpoints/last.safetensors` when it exists.
    pub resume: bool,
    /// Set (e.g. by a SIGINT handler) to checkpoint and stop after the current step.
    pub stop: Option<&'a AtomicBool>,
    /// Checkpoint and stop after this many steps of this call (tests; like Ctrl-C).
    pub stop_after: Option<usize>,
    /// Called at stage starts, after every step and at stage ends.
    pub progress: Option<&'a mut dyn FnMut(&Progress)>,
    /// Tensor device (default: [`crate::default_device`]).
    pub device: Option<Device>,
}

impl<'a> TrainOptions<'a> {
    /// Options for `run` with no callback, no resume, no stop flag.
    pub fn new(run: &Path) -> Self {
        TrainOptions {
            run: run.to_path_buf(),
            resume: false,
            stop: None,
            stop_after: None,
            progress: None,
            device: None,
        }
    }
}

/// Test-frame error of the posed template against the ground-truth meshes.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct TestError {
    /// Test frames measured.
    pub frames: usize,
    /// Mean vertex-to-GT-surface distance with the initial (bone-heat) weights, metres.
    pub initial_m: f64,
    /// The same with the learned field, metres.
    pub learned_m: f64,
}

/// How a [`train`] call ended.
#[derive(Clone, Debug, PartialEq)]
pub enum TrainOutcome {
    /// All stages done; final networks and `model.json` written.
    Finished {
        /// Test-frame error when the capture has test frames with ground truth.
        test: Option<TestError>,
    },
    /// Stopped (flag or `stop_after`) after a checkpoint at `(stage, step)`.
    Interrupted {
        /// The stage it was in.
        stage: Stage,
        /// The next step to run in that stage.
        step: usize,
    },
}

/// A fresh Adam with the config's rate, clips and β₂.
fn adam_for(config: &TrainConfig) -> HostAdam {
    HostAdam {
        beta2: config.adam_beta2,
        update_clip: config.update_clip,
        grad_norm_clip: config.grad_norm_clip,
        ..HostAdam::new(config.learning_rate, config.gradient_clip)
    }
}

/// The drift guard of a stage. Stage 0 has none: it regresses SkinNet onto the initial
/// weights, a loss near 10⁻³ whose 100-step means move by 25 % with the sampled poses
/// (`skirt-cmu`), and no image term that could drift.
fn guard_for(config: &TrainConfig, stage: Stage) -> DriftGuard {
    DriftGuard::new(if stage == Stage::Fit {
        0.0
    } else {
        config.drift_guard
    })
}

fn ema_for(config: &TrainConfig) -> ParamAverage {
    ParamAverage::new(config.ema_decay)
}

/// Whether a step holds SkinNet's pose input at zero under `pose_warmup`
/// (stage 0, and the first `warmup` steps of stage 1).
fn pose_held(stage: Stage, step: usize, warmup: usize) -> bool {
    warmup > 0 && (stage == Stage::Fit || (stage == Stage::Silhouette && step < warmup))
}

/// A step's seed from `(seed, stage, step)`.
pub fn step_seed(seed: u64, stage: Stage, step: usize) -> u64 {
    let mut r = SeededRng::new(seed ^ ((stage.index() as u64 + 1) << 56) ^ (step as u64) << 8);
    r.next_u64()
}

struct Context<'d> {
    data: &'d TrainData,
    config: &'d TrainConfig,
    device: Device,
    points: Tensor<2>,
    initial: Tensor<2>,
    colours: Tensor<2>,
    cams: CameraTensors,
    used_views: usize,
    table: NeighbourTable,
    rest_delta: Tensor<2>,
    penalty: Tensor<2>,
    rigid_skin: Vec<u32>,
    /// Mean pose features of the training frames, `[1, P]` (the pose-response penalty).
    mean_features: Tensor<2>,
    /// Unit vertex normals of the template `[N, 3]` (inward displacement).
    normals: Tensor<2>,
    /// SkinNet's pose mask of the template's vertices (local pose conditioning), computed once.
    skin_mask: Option<Tensor<2>>,
}

impl<'d> Context<'d> {
    fn new(data: &'d TrainData, config: &'d TrainConfig, skin: &SkinNet, device: Device) -> Self {
        let mesh = &data.template;
        let n = mesh.vertex_count();
        let j = data.joints();
        let points = float_tensor(
            mesh.positions.iter().flat_map(|p| *p).collect(),
            [n, 3],
            &device,
        );
        let initial = float_tensor(data.initial.clone(), [n, j], &device);
        let colours: Vec<f32> = match &mesh.colors {
            Some(c) => c.iter().flat_map(|c| [c[0], c[1], c[2]]).collect(),
            None => vec![0.5; n * 3],
        };
        let colours = float_tensor(colours, [n, 3], &device);
        let used_views = if config.views == 0 {
            data.cameras.len()
        } else {
            config.views.min(data.cameras.len())
        };
        let cams = CameraTensors::from_cameras(&data.cameras[..used_views], &device);
        let table = NeighbourTable::from_triangles(n, &mesh.triangles);
        let rest_delta = float_tensor(table.delta_host(&mesh.positions), [n, 3], &device);
        let geo = &data.rig.geodesics;
        let picked: Vec<f32> = (0..n)
            .flat_map(|v| data.skin_joints.iter().map(move |&jj| geo.get(v, jj)))
            .collect();
        let penalty = float_tensor(
            geodesic_penalty(&picked, config.skinning_exponent, Some(1.0)),
            [n, j],
            &device,
        );
        let rigid_skin = data.rig.sets.rigid_skin();
        let p = data.train.first().map_or(0, |f| f.features.len());
        let mut mean = vec![0.0f32; p];
        for f in &data.train {
            for (m, v) in mean.iter_mut().zip(&f.features) {
                *m += v / data.train.len() as f32;
            }
        }
        let mean_features = float_tensor(mean, [1, p], &device);
        let skin_mask = skin.pose_mask(&points);
        let normals = float_tensor(
            crate::data::vertex_normals(&mesh.positions, &mesh.triangles)
                .into_iter()
                .flatten()
                .collect(),
            [n, 3],
            &device,
        );
        Context {
            data,
            config,
            device,
            points,
            initial,
            colours,
            cams,
            used_views,
            table,
            rest_delta,
            penalty,
            rigid_skin,
            mean_features,
            normals,
            skin_mask,
        }
    }

    /// The loss of one step: the trained network from `live`, every other from `frozen`.
    fn step(
        &self,
        live: &Networks,
        frozen: &Networks,
        stage: Stage,
        step: usize,
    ) -> Result<LossTerms, TrainError> {
        let nets = &step_networks(live, frozen, stage);
        let cfg = self.config;
        let mut rng = SeededRng::new(step_seed(cfg.seed, stage, step));
        let mut batch = self.sample_batch(&mut rng);
        if nets.displacement.is_none() && pose_held(stage, step, cfg.pose_warmup) {
            // Exact zeros, not the (standardized, so nearly zero) mean pose: Adam turns even
            // a 1e-9 gradient on the pose columns into a full-size step.
            batch.features = batch.features.zeros_like();
        }
        let geo = self.geometry_forward(nets, &batch, stage.trains_geometry());
        let mut terms = LossTerms::default();
        if stage == Stage::Fit {
            let inward = nets.displacement.as_ref().is_some_and(|d| d.inward);
            terms.fit = Some(self.fit_loss(&geo, batch.frames.len(), inward));
            return Ok(terms);
        }
        let rendering = matches!(stage, Stage::Albedo | Stage::Shadow)
            || (stage == Stage::Refine && cfg.uses_rendering());
        let views = self.prepare_views(&batch, &geo, rendering, &mut rng)?;
        terms.host_seconds = Some(views.host_seconds);
        if stage.trains_geometry() {
            self.geometry_losses(nets, &batch, &geo, &views, &mut terms);
        }
        if rendering && !views.samples.is_empty() {
            let scale = self.reduction_scales(&batch, &views).rendering;
            terms.rendering = Some(
                self.appearance_loss(nets, stage, &batch, &views)
                    .mul_scalar(scale),
            );
        }
        Ok(terms)
    }

    /// The gradient norms of the terms `names` over the trained network's parameters,
    /// each alone and before any clip (non-finite values count as 0, as Adam takes them),
    /// for step `step`: recomputed once per term, since Burn keeps no graph for a second
    /// backward pass.
    fn term_grad_norms<'n>(
        &self,
        nets: &mut Networks,
        frozen: &Networks,
        stage: Stage,
        step: usize,
        names: impl Iterator<Item = &'n String>,
    ) -> Result<BTreeMap<String, f32>, TrainError> {
        let w = &self.config.weights;
        let mut out = BTreeMap::new();
        for name in names {
            let terms = self.step(nets, frozen, stage, step)?;
            let Some((_, term, weight)) = terms.weighted(w).into_iter().find(|t| t.0 == name)
            else {
                continue;
            };
            let grads = term.clone().mul_scalar(weight).backward();
            let mlp = nets.trained_mlp(stage);
            let gp = GradientsParams::from_grads(grads, &*mlp);
            let sq: f64 = mlp_grads(mlp, &gp)
                .iter()
                .flatten()
                .filter(|g| g.is_finite())
                .map(|&g| (g as f64).powi(2))
                .sum();
            out.insert(name.clone(), sq.sqrt() as f32);
        }
        Ok(out)
    }

    /// The batch: `batch_frames` distinct training frames drawn from `rng`.
    fn sample_batch(&self, rng: &mut SeededRng) -> Batch<'d> {
        let data = self.data;
        let b = self.config.batch_frames.max(1).min(data.train.len());
        let mut order: Vec<usize> = (0..data.train.len()).collect();
        for k in 0..b {
            let r = k + (rng.next_u64() % (order.len() - k) as u64) as usize;
            order.swap(k, r);
        }
        let mut frames: Vec<&'d FramePose> = order[..b].iter().map(|&i| &data.train[i]).collect();
        if let Some(anchor) = &data.anchor {
            frames[0] = anchor;
        }
        let p = frames[0].features.len();
        let features = float_tensor(
            frames.iter().flat_map(|f| f.features.clone()).collect(),
            [b, p],
            &self.device,
        );
        let transforms = float_tensor(
            frames.iter().flat_map(|f| f.transforms.clone()).collect(),
            [b, data.joints(), 3, 4],
            &self.device,
        );
        Batch {
            frames,
            features,
            transforms,
        }
    }

    /// Skinning weights and posed vertices of the batch (SkinNet, or the displacement
    /// network over the initial weights), detached unless the stage `trains` geometry.
    fn geometry_forward(&self, nets: &Networks, batch: &Batch, trains: bool) -> Geometry {
        let b = batch.frames.len();
        let (n, j) = (self.data.template.vertex_count(), self.data.joints());
        let (feats, transforms) = (batch.features.clone(), batch.transforms.clone());
        let (weights, posed, offsets) = match &nets.displacement {
            Some(d) => {
                let off = d.offsets(self.points.clone(), feats, &self.normals);
                let pts = self.points.clone().unsqueeze_dim::<3>(0) + off.clone();
                let wts = self.initial.clone().unsqueeze_dim::<3>(0).expand([b, n, j]);
                let posed = lbs_batched(pts, wts.clone(), transforms);
                (wts, posed, Some(off))
            }
            None => {
                let wts =
                    nets.skin
                        .forward_with_mask(self.points.clone(), feats, self.skin_mask.clone());
                let posed = lbs(self.points.clone(), wts.clone(), transforms);
                (wts, posed, None)
            }
        };
        if trains {
            Geometry {
                weights,
                posed,
                offsets,
            }
        } else {
            Geometry {
                weights: weights.detach(),
                posed: posed.detach(),
                offsets,
            }
        }
    }

    /// Stage 0: the squared offsets (displacement) or weight error against the initial
    /// weights, per vertex and frame. An inward field is fitted to its starting depth
    /// [`crate::nets::INWARD_START_DEPTH`], not 0: its depth is a softplus, and fitting it
    /// to 0 drives the softplus into the flat end where no gradient revives it.
    fn fit_loss(&self, geo: &Geometry, b: usize, inward: bool) -> Tensor<1> {
        let n = self.data.template.vertex_count();
        let d = match &geo.offsets {
            Some(off) if inward => {
                off.clone()
                    + self
                        .normals
                        .clone()
                        .unsqueeze_dim::<3>(0)
                        .mul_scalar(crate::nets::INWARD_START_DEPTH)
            }
            Some(off) => off.clone(),
            None => geo.weights.clone() - self.initial.clone().unsqueeze_dim::<3>(0),
        };
        d.square().sum().div_scalar((b * n) as f32).reshape([1])
    }

    /// The CPU side: choose each frame's views, rasterize them and sample boundary and
    /// interior pixels (in parallel, assembled in image order), and project the posed
    /// vertices into the chosen views.
    fn prepare_views(
        &self,
        batch: &Batch,
        geo: &Geometry,
        rendering: bool,
        rng: &mut SeededRng,
    ) -> Result<Views, TrainError> {
        let (cfg, data, dev) = (self.config, self.data, &self.device);
        let b = batch.frames.len();
        let n = data.template.vertex_count();
        let host_posed: Vec<f32> = crate::params::host(&geo.posed.clone().detach());
        let host_start = Instant::now();
        let vu = self.used_views;
        let k = if cfg.views_per_frame == 0 {
            vu
        } else {
            cfg.views_per_frame.min(vu)
        };
        let mut images: Vec<(usize, usize)> = Vec::with_capacity(b * k);
        for bi in 0..b {
            let mut views: Vec<usize> = (0..vu).collect();
            for kk in 0..k {
                let r = kk + (rng.next_u64() % (views.len() - kk) as u64) as usize;
                views.swap(kk, r);
            }
            let mut chosen = views[..k].to_vec();
            chosen.sort_unstable();
            images.extend(chosen.into_iter().map(|v| (bi, v)));
        }
        let image_seeds: Vec<u64> = images.iter().map(|_| rng.next_u64()).collect();
        let positions: Vec<Vec<[f32; 3]>> = (0..b)
            .map(|bi| {
                host_posed[bi * n * 3..(bi + 1) * n * 3]
                    .chunks_exact(3)
                    .map(|c| [c[0], c[1], c[2]])
                    .collect()
            })
            .collect();
        let prepared: Vec<(ImageTargets, Arc<GtView>)> = images
            .par_iter()
            .zip(&image_seeds)
            .map(|(&(bi, v), &seed)| {
                let gt = data.gt_view(v, batch.frames[bi].frame)?;
                let mut r = SeededRng::new(seed);
                let t = image_targets(
                    &data.cameras[v],
                    &positions[bi],
                    &data.template.triangles,
                    &gt,
                    cfg.contour_pixels_per_view,
                    cfg.contour_match_radius,
                    cfg.pixels_per_view,
                    cfg.min_sample_height,
                    rendering,
                    &mut r,
                );
                Ok((t, gt))
            })
            .collect::<Result<_, crate::data::DataError>>()?;
        let (targets, gts): (Vec<_>, Vec<_>) = prepared.into_iter().unzip();
        let (silhouette, samples, colours) = assemble(&targets, &gts);
        let host_seconds = host_start.elapsed().as_secs_f64();
        let (uv_all, _) = project(geo.posed.clone(), &self.cams);
        let rows: Vec<i64> = images.iter().map(|&(bi, v)| (bi * vu + v) as i64).collect();
        let uv = uv_all
            .reshape([b * vu, n, 2])
            .select(0, index_tensor(rows, dev));
        Ok(Views {
            images,
            positions,
            silhouette,
            samples,
            colours,
            uv,
            host_seconds,
        })
    }

    /// Stages 1 and 4: silhouette, Laplacian, and (SkinNet) pose-response, skinning and part.
    fn geometry_losses(
        &self,
        nets: &Networks,
        batch: &Batch,
        geo: &Geometry,
        views: &Views,
        terms: &mut LossTerms,
    ) {
        let cfg = self.config;
        let scale = self.reduction_scales(batch, views);
        terms.silhouette = Some(silhouette_loss_scaled(
            views.uv.clone(),
            &views.silhouette,
            [scale.boundary, scale.contour],
        ));
        terms.laplacian = Some(match cfg.laplacian {
            LaplacianForm::Deviation => {
                let blended = blended_linear(geo.weights.clone(), batch.transforms.clone());
                laplacian_loss_deviation(
                    geo.posed.clone(),
                    self.rest_delta.clone(),
                    blended,
                    &self.table,
                )
            }
            LaplacianForm::Absolute => laplacian_loss_absolute(geo.posed.clone(), &self.table),
        });
        if cfg.weights.oracle > 0.0 {
            let [b, n, _] = geo.posed.dims();
            let truth = float_tensor(
                batch
                    .frames
                    .iter()
                    .flat_map(|f| f.truth.iter().copied())
                    .collect(),
                [b, n, 3],
                &self.device,
            );
            terms.oracle = Some(oracle_loss(geo.posed.clone(), truth).mul_scalar(scale.vertices));
        }
        if nets.displacement.is_some() {
            return;
        }
        if nets.skin.pose_dim > 0 && cfg.weights.pose_response > 0.0 {
            // How far each frame's weights move from those at the mean training pose.
            let at_mean = nets.skin.forward_with_mask(
                self.points.clone(),
                self.mean_features.clone(),
                self.skin_mask.clone(),
            );
            terms.pose_response = Some(pose_response_penalty(geo.weights.clone(), at_mean));
        }
        terms.skinning = Some(skinning_regularizer(
            geo.weights.clone(),
            self.penalty.clone(),
        ));
        terms.part = Some(part_regularizer(
            geo.weights.clone(),
            self.initial.clone(),
            &self.rigid_skin,
        ));
        if scale.vertices != 1.0 {
            for t in [
                &mut terms.laplacian,
                &mut terms.pose_response,
                &mut terms.skinning,
                &mut terms.part,
            ] {
                *t = t.take().map(|t| t.mul_scalar(scale.vertices));
            }
        }
    }

    /// What each term's mean is multiplied by under [`LossReduction::Sum`] (all 1 for means).
    fn reduction_scales(&self, batch: &Batch, views: &Views) -> ReductionScales {
        if self.config.loss_reduction == LossReduction::Mean {
            return ReductionScales {
                vertices: 1.0,
                boundary: 1.0,
                contour: 1.0,
                rendering: 1.0,
            };
        }
        let rows = (batch.frames.len() * self.data.template.vertex_count()) as f32;
        ReductionScales {
            vertices: rows / (4.0 * 2500.0),
            boundary: views.silhouette.boundary.len() as f32 / (16.0 * 250.0),
            contour: views.silhouette.contour_matches.len() as f32 / (16.0 * 400.0),
            rendering: views.samples.len() as f32 / (16.0 * 1500.0),
        }
    }

    /// The rendering loss: per-vertex colours (template colours, AlbedoNet, or AlbedoNet ·
    /// ShadowNet) interpolated at the sampled pixels against the captured colours.
    fn appearance_loss(
        &self,
        nets: &Networks,
        stage: Stage,
        batch: &Batch,
        views: &Views,
    ) -> Tensor<1> {
        let (data, dev) = (self.data, &self.device);
        let ab = &self.config.ablation;
        let n = data.template.vertex_count();
        let i_count = views.images.len();
        let vertex_colours: Tensor<3> = if ab.static_appearance {
            self.colours
                .clone()
                .unsqueeze_dim::<3>(0)
                .expand([i_count, n, 3])
        } else {
            let mut albedo = nets.albedo.forward(self.points.clone());
            if stage != Stage::Albedo {
                albedo = albedo.detach();
            }
            let albedo = albedo.unsqueeze_dim::<3>(0);
            if stage == Stage::Albedo || ab.albedo_only {
                albedo.expand([i_count, n, 3])
            } else {
                // ShadowNet inputs: per-image pose features, posed normals, view directions.
                let p = batch.frames[0].features.len();
                let normals: Vec<Vec<[f32; 3]>> = views
                    .positions
                    .par_iter()
                    .map(|p| vertex_normals(p, &data.template.triangles))
                    .collect();
                let mut nrm = Vec::with_capacity(i_count * n * 3);
                let mut dirs = Vec::with_capacity(i_count * n * 3);
                let mut pf = Vec::with_capacity(i_count * p);
                for &(bi, v) in &views.images {
                    let c = data.cameras[v].centre();
                    let c = [c.x as f32, c.y as f32, c.z as f32];
                    for (q, nn) in views.positions[bi].iter().zip(&normals[bi]) {
                        nrm.extend_from_slice(nn);
                        let d = [c[0] - q[0], c[1] - q[1], c[2] - q[2]];
                        let l = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt().max(1e-9);
                        dirs.extend_from_slice(&[d[0] / l, d[1] / l, d[2] / l]);
                    }
                    let frame = batch.frames[bi];
                    pf.extend_from_slice(match self.config.shadow_pose {
                        ShadowPose::Normalized => &frame.features,
                        ShadowPose::Raw => &frame.raw_features,
                    });
                }
                let mut s = nets.shadow.forward(
                    self.points.clone(),
                    float_tensor(pf, [i_count, p], dev),
                    float_tensor(nrm, [i_count, n, 3], dev),
                    float_tensor(dirs, [i_count, n, 3], dev),
                );
                if stage != Stage::Shadow {
                    s = s.detach();
                }
                albedo * s.unsqueeze_dim::<3>(2)
            }
        };
        crate::fused::interpolate_l1(
            vertex_colours,
            views.uv.clone(),
            &views.samples,
            &views.colours,
        )
    }
}

/// The networks of a step: the one `stage` trains from `live`, every other one from
/// `frozen` (no graph).
fn step_networks(live: &Networks, frozen: &Networks, stage: Stage) -> Networks {
    let from = |trained: bool| if trained { live } else { frozen };
    let geometry = stage.trains_geometry();
    Networks {
        skin: from(geometry).skin.clone(),
        albedo: from(stage == Stage::Albedo).albedo.clone(),
        shadow: from(stage == Stage::Shadow).shadow.clone(),
        displacement: from(geometry).displacement.clone(),
    }
}

/// A step's frames and their network inputs.
struct Batch<'d> {
    /// The distinct training frames.
    frames: Vec<&'d FramePose>,
    /// Pose features `[B, P]`.
    features: Tensor<2>,
    /// Skinning transforms `[B, J, 3, 4]`.
    transforms: Tensor<4>,
}

/// Per-term multipliers of the summed reduction.
struct ReductionScales {
    vertices: f32,
    boundary: f32,
    contour: f32,
    rendering: f32,
}

/// The batch's skinning weights `[B, N, J]`, posed vertices `[B, N, 3]` and (displacement
/// ablation) offsets `[B, N, 3]`.
struct Geometry {
    weights: Tensor<3>,
    posed: Tensor<3>,
    offsets: Option<Tensor<3>>,
}

/// The chosen views of a step, prepared for the silhouette and rendering losses.
struct Views {
    /// `(frame in batch, camera)` per image, frames in order, cameras ascending.
    images: Vec<(usize, usize)>,
    /// Host posed vertices per batch frame.
    positions: Vec<Vec<[f32; 3]>>,
    /// Silhouette targets of the images.
    silhouette: SilhouetteTargets,
    /// Sampled interior pixels (rendering loss).
    samples: PixelSamples,
    /// Their captured colours.
    colours: Vec<[f32; 3]>,
    /// Projected vertices of each image `[I, N, 2]`.
    uv: Tensor<3>,
    /// Wall seconds of the host work (after the posed vertices were read back).
    host_seconds: f64,
}

/// The loss terms of one step (unweighted; `None` where the stage has no such term), in
/// the order they are summed.
#[derive(Default)]
pub(crate) struct LossTerms {
    fit: Option<Tensor<1>>,
    silhouette: Option<Tensor<1>>,
    laplacian: Option<Tensor<1>>,
    pose_response: Option<Tensor<1>>,
    oracle: Option<Tensor<1>>,
    skinning: Option<Tensor<1>>,
    part: Option<Tensor<1>>,
    rendering: Option<Tensor<1>>,
    /// Wall seconds of the step's host work ([`Views::host_seconds`]); not a loss.
    host_seconds: Option<f64>,
}

impl LossTerms {
    /// The present terms with their log names and weights, in summation order.
    fn weighted(&self, w: &LossWeights) -> Vec<(&'static str, &Tensor<1>, f32)> {
        [
            ("fit", &self.fit, w.fit),
            ("silhouette", &self.silhouette, w.silhouette),
            ("laplacian", &self.laplacian, w.laplacian),
            ("pose_response", &self.pose_response, w.pose_response),
            ("oracle", &self.oracle, w.oracle),
            ("skinning", &self.skinning, w.skinning),
            ("part", &self.part, w.part),
            ("rendering", &self.rendering, w.rendering),
        ]
        .into_iter()
        .filter_map(|(name, t, weight)| t.as_ref().map(|t| (name, t, weight)))
        .collect()
    }

    /// The weighted sum the optimizer sees, `[1]`.
    fn total(&self, w: &LossWeights, device: &Device) -> Tensor<1> {
        let mut total: Tensor<1> = Tensor::zeros([1], device);
        for (_, t, weight) in self.weighted(w) {
            total = total + t.clone().mul_scalar(weight);
        }
        total
    }

    /// `(total, terms by name)` on the host, read back in one transfer: the total and the
    /// terms are concatenated (detached) into one tensor first.
    fn values(&self, total: &Tensor<1>, w: &LossWeights) -> (f32, BTreeMap<String, f32>) {
        let weighted = self.weighted(w);
        let parts: Vec<Tensor<1>> = std::iter::once(total)
            .chain(weighted.iter().map(|(_, t, _)| *t))
            .map(|t| t.clone().detach())
            .collect();
        let host = crate::params::host(&Tensor::cat(parts, 0));
        let terms = weighted
            .iter()
            .zip(&host[1..])
            .map(|((name, _, _), &v)| (name.to_string(), v))
            .collect();
        (host[0], terms)
    }
}

#[allow(clippy::too_many_arguments)]
fn checkpoint_bytes(
    nets: &Networks,
    adam: &HostAdam,
    ema: &ParamAverage,
    guard: &DriftGuard,
    stage: Stage,
    step: usize,
    config: &TrainConfig,
    log_lines: usize,
) -> Result<Vec<u8>, String> {
    let mut m = nets.export();
    adam.export("adam", &mut m);
    if ema.decay > 0.0 {
        ema.export("ema", &mut m);
    }
    let mut meta = BTreeMap::from([
        ("format".to_string(), "vinecs-train-checkpoint".to_string()),
        ("stage".to_string(), stage.name().to_string()),
        ("step".to_string(), step.to_string()),
        ("seed".to_string(), config.seed.to_string()),
        ("log_lines".to_string(), log_lines.to_string()),
        (
            "rng".to_string(),
            "per-step: SplitMix64 seeded by (seed, stage, step)".to_string(),
        ),
        ("config".to_string(), config.to_toml()),
    ]);
    if guard.tolerance > 0.0 {
        guard.export("guard", &mut m);
        meta.insert("guard".to_string(), guard.scalars());
    }
    safetensors_bytes(&m, &meta)
}

/// A checkpoint's position and the loss-log length it corresponds to.
#[derive(Clone, Debug, PartialEq)]
pub struct CheckpointInfo {
    /// Stage.
    pub stage: Stage,
    /// Next step in that stage.
    pub step: usize,
    /// Lines of `losses.jsonl` written up to it.
    pub log_lines: usize,
    /// The config it was trained with.
    pub config: TrainConfig,
    /// `drift_guard`'s scalars ([`DriftGuard::scalars`]; absent when it is off).
    pub guard: Option<String>,
}

/// Reads a checkpoint: (info, tensors).
pub fn read_checkpoint(path: &Path) -> Result<(CheckpointInfo, TensorMap), TrainError> {
    let bytes = std::fs::read(path).map_err(|e| io_err(path, e))?;
    let (tensors, meta) = parse_safetensors(&bytes).map_err(|e| io_err(path, e))?;
    let get = |k: &str| {
        meta.get(k)
            .cloned()
            .ok_or_else(|| io_err(path, format!("metadata lacks `{k}`")))
    };
    let stage_name = get("stage")?;
    let stage = Stage::ALL
        .into_iter()
        .find(|s| s.name() == stage_name)
        .ok_or_else(|| io_err(path, format!("unknown stage `{stage_name}`")))?;
    let num = |k: &str| -> Result<usize, TrainError> {
        get(k)?
            .parse()
            .map_err(|_| io_err(path, format!("`{k}` is not a number")))
    };
    let config = TrainConfig::from_toml(&get("config")?).map_err(|e| io_err(path, e))?;
    Ok((
        CheckpointInfo {
            stage,
            step: num("step")?,
            log_lines: num("log_lines")?,
            config,
            guard: meta.get("guard").cloned(),
        },
        tensors,
    ))
}

/// The architecture description other runtimes need to evaluate the field (`model.json`).
pub fn model_description(
    data: &TrainData,
    config: &TrainConfig,
    nets: &Networks,
) -> ModelDescription {
    let net = &config.network;
    let mlp = |m: &Mlp, inputs: String, output: &str| NetworkDescription {
        inputs: m.hidden[0].d_in(),
        input_layout: inputs,
        hidden: net.hidden.clone(),
        skip_layer: net.skip_layer,
        skip_note:
            "the network input is concatenated to the input of hidden layer `skip_layer` (0-based)"
                .into(),
        outputs: m.output.d_out(),
        output: output.into(),
        parameters: crate::params::mlp_parameter_count(m),
    };
    let pe = format!(
        "PE(x̄): [x, y, z, sin(2^0 π x̄), cos(2^0 π x̄), …, sin(2^{} π x̄), cos(2^{} π x̄)] ({} values; each sin/cos block is the 3 coordinates)",
        net.frequencies - 1,
        net.frequencies - 1,
        crate::nets::positional_encoding_width(net.frequencies)
    );
    let networks = NetworkDescriptions {
        skin: mlp(
            &nets.skin.mlp,
            if nets.skin.pose_dim == 0 {
                pe.clone()
            } else {
                match &nets.skin.locality {
                    None => format!("{pe} ⊕ pose_features ({})", nets.skin.pose_dim),
                    Some(_) => format!(
                        "{pe} ⊕ pose_features ({}) ⊙ pose_locality.mask(x̄)",
                        nets.skin.pose_dim
                    ),
                }
            },
            "logits over skinning_joints → softmax",
        ),
        albedo: mlp(
            &nets.albedo.mlp,
            pe.clone(),
            "RGB (clip to [0,1] for display)",
        ),
        shadow: mlp(
            &nets.shadow.mlp,
            format!(
                "{pe} ⊕ pose_features ({}) ⊕ posed normal (3) ⊕ unit view direction (3)",
                nets.shadow.pose_dim
            ),
            "s; colour = albedo · exp(s)",
        ),
        displacement: nets.displacement.as_ref().map(|d| {
            mlp(
                &d.mlp,
                if d.pose_dim == 0 {
                    pe.clone()
                } else {
                    format!("{pe} ⊕ pose_features")
                },
                if d.inward {
                    crate::nets::INWARD_OUTPUT
                } else {
                    "offset added to x̄ before LBS with the initial weights"
                },
            )
        }),
    };
    ModelDescription {
        format: "vinecs-field".into(),
        version: 1,
        parameters_file: "networks.safetensors".into(),
        tensor_names: "{net}.hidden.{i}.{v,g,b}, {net}.output.{v,g,b}; layer W = g · v / ‖v‖ (per output row), y = x Wᵀ + b".into(),
        activation: "softplus_beta(x) = log(1 + exp(beta x)) / beta".into(),
        beta: net.beta,
        pe_frequencies: net.frequencies,
        hidden: net.hidden.clone(),
        skip_layer: net.skip_layer,
        pose_features: "PoseInput: Skeleton::pose_features(pose, pose_input.encoding) (rotation6d: per articulated non-root joint the first two columns of its local rotation minus the identity's; angles: every non-root DOF's angle in radians wrapped to (−π, π] or translation in metres), then the world up vector in the root frame (3); standardized as (f − pose_input.mean) / pose_input.scale".into(),
        pose_input: Some(data.pose_input.clone()),
        pose_dim: data.train.first().map_or(0, |f| f.features.len()),
        skinning_joints: data.skin_joints.clone(),
        joint_names: data
            .skin_joints
            .iter()
            .map(|&j| data.skeleton.joints[j].name.clone())
            .collect(),
        skeleton_joint_count: data.skeleton.joints.len(),
        canonical_pose: data.canonical_pose.clone(),
        template: data.template_path.display().to_string(),
        template_vertices: data.template.vertex_count(),
        pose_locality: nets.skin.locality.as_deref().cloned(),
        ablation: config.ablation.clone(),
        networks,
    }
}

/// Per-vertex skinning weights `[B, N, J]` of the posed field for `frames` (host).
fn field_positions(
    ctx: &Context,
    nets: &Networks,
    frame: &FramePose,
    learned: bool,
) -> Vec<[f32; 3]> {
    let dev = &ctx.device;
    let n = ctx.data.template.vertex_count();
    let j = ctx.data.joints();
    let feats = float_tensor(frame.features.clone(), [1, frame.features.len()], dev);
    let tr = float_tensor(frame.transforms.clone(), [1, j, 3, 4], dev);
    let posed = if !learned {
        lbs(
            ctx.points.clone(),
            ctx.initial.clone().unsqueeze_dim::<3>(0),
            tr,
        )
    } else if let Some(d) = &nets.displacement {
        let pts = d.displaced(ctx.points.clone(), feats, &ctx.normals);
        lbs_batched(pts, ctx.initial.clone().unsqueeze_dim::<3>(0), tr)
    } else {
        let w = nets
            .skin
            .forward_with_mask(ctx.points.clone(), feats, ctx.skin_mask.clone());
        lbs(ctx.points.clone(), w, tr)
    };
    let h = crate::params::host(&posed.detach());
    let _ = n;
    h.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect()
}

/// Mean vertex-to-surface distance of `points` to `mesh`.
pub fn mean_distance_to(points: &[[f32; 3]], mesh: &vinecs_geometry::Mesh) -> f64 {
    let bvh = vinecs_geometry::TriangleBvh::new(&mesh.positions, &mesh.triangles);
    let d = bvh.distances(points);
    d.iter().map(|&v| v as f64).sum::<f64>() / d.len().max(1) as f64
}

/// Test-frame error of the template posed with the initial and the learned weights against
/// the capture's ground truth (`Manifest::truth_file`; frames without one are skipped).
pub fn test_error(
    data: &TrainData,
    config: &TrainConfig,
    nets: &Networks,
    device: &Device,
) -> Option<TestError> {
    let ctx = Context::new(data, config, &nets.skin, device.clone());
    let (mut a, mut l, mut k) = (0.0, 0.0, 0usize);
    for f in &data.test {
        let Some(path) = data.manifest.truth_file(f.frame) else {
            continue;
        };
        let Ok(gt) = vinecs_geometry::read_mesh(&path) else {
            continue;
        };
        a += mean_distance_to(&field_positions(&ctx, nets, f, false), &gt);
        l += mean_distance_to(&field_positions(&ctx, nets, f, true), &gt);
        k += 1;
    }
    (k > 0).then(|| TestError {
        frames: k,
        initial_m: a / k as f64,
        learned_m: l / k as f64,
    })
}

/// The local pose conditioning of SkinNet for `data` (`None` when `config` has it off or
/// SkinNet takes no pose).
pub fn pose_locality(
    data: &TrainData,
    config: &TrainConfig,
) -> Result<Option<PoseLocality>, TrainError> {
    let local = &config.local_pose;
    if !local.enabled || config.ablation.static_weights || config.ablation.displacement {
        return Ok(None);
    }
    let locality = PoseLocality::new(
        &data.skeleton,
        &data.canonical_pose,
        data.pose_input.encoding,
        local.hops,
        local.falloff as f64,
    )
    .map_err(|e| TrainError::Invalid(format!("local pose conditioning: {e}")))?;
    if locality.dim() != pose_dim(data)? {
        return Err(TrainError::Invalid(format!(
            "local pose conditioning: {} masked features for {} pose features",
            locality.dim(),
            pose_dim(data)?
        )));
    }
    Ok(Some(locality))
}

/// Trains (or resumes) on `data` with `config`, writing `<run>/train/`.
pub fn train(
    data: &TrainData,
    config: &TrainConfig,
    mut options: TrainOptions,
) -> Result<TrainOutcome, TrainError> {
    config.validate().map_err(TrainError::Invalid)?;
    let device = options.device.clone().unwrap_or_else(crate::default_device);
    let files = RunDir::new(&options.run);
    let ckpt_dir = files.checkpoint_dir();
    std::fs::create_dir_all(&ckpt_dir).map_err(|e| io_err(&ckpt_dir, e))?;
    let pose_dim = pose_dim(data)?;
    let mut nets = Networks::new(config, pose_dim, data.joints(), &device);
    nets.skin.locality = pose_locality(data, config)?.map(Arc::new);
    let sched = schedule(config);

    // Resume position.
    let mut start = (0usize, 0usize); // (index into sched, step)
    let mut adam = adam_for(config);
    let mut ema = ema_for(config);
    let mut guard = DriftGuard::new(config.drift_guard);
    let mut log_lines = 0usize;
    let ckpt = files.checkpoint();
    if options.resume && ckpt.exists() {
        let (info, tensors) = read_checkpoint(&ckpt)?;
        if info.config != *config {
            return Err(TrainError::Invalid(format!(
                "{}: the checkpoint was trained with a different config; resume with the same config (see {})",
                ckpt.display(),
                files.train_config().display()
            )));
        }
        nets.import(&tensors, &device)
            .map_err(|e| io_err(&ckpt, e))?;
        adam.import("adam", &tensors)
            .map_err(|e| io_err(&ckpt, e))?;
        if config.ema_decay > 0.0 {
            ema.import("ema", &tensors).map_err(|e| io_err(&ckpt, e))?;
        }
        guard = guard_for(config, info.stage);
        if let Some(scalars) = &info.guard {
            guard
                .import(
                    scalars,
                    "guard",
                    &tensors,
                    &adam_for(config),
                    &ema_for(config),
                )
                .map_err(|e| io_err(&ckpt, e))?;
        }
        let si = sched
            .iter()
            .position(|(s, _)| *s == info.stage)
            .ok_or_else(|| io_err(&ckpt, "stage not in this schedule"))?;
        start = (si, info.step);
        log_lines = info.log_lines;
        // Drop log lines written after the checkpoint.
        let text = std::fs::read_to_string(files.losses()).unwrap_or_default();
        let kept: String = text
            .lines()
            .take(log_lines)
            .map(|l| format!("{l}\n"))
            .collect();
        write_bytes_atomic(&files.losses(), kept.as_bytes())?;
    } else {
        write_bytes_atomic(&files.losses(), b"")?;
    }
    write_bytes_atomic(&files.train_config(), config.to_toml().as_bytes())?;
    let mut log = std::fs::OpenOptions::new()
        .append(true)
        .open(files.losses())
        .map_err(|e| io_err(&files.losses(), e))?;

    let ctx = Context::new(data, config, &nets.skin, device.clone());
    let mut steps_this_call = 0usize;
    let save = |nets: &Networks,
                adam: &HostAdam,
                ema: &ParamAverage,
                guard: &DriftGuard,
                stage: Stage,
                step: usize,
                lines: usize| {
        let bytes = checkpoint_bytes(nets, adam, ema, guard, stage, step, config, lines)
            .map_err(|e| io_err(&ckpt, e))?;
        write_bytes_atomic(&ckpt, &bytes).map_err(TrainError::from)
    };
    for (si, &(stage, total)) in sched.iter().enumerate().skip(start.0) {
        let first = if si == start.0 { start.1 } else { 0 };
        if first == 0 {
            adam = adam_for(config);
            ema = ema_for(config);
            guard = guard_for(config, stage);
        }
        // Networks this stage does not train stay fixed through it.
        let frozen = nets.frozen();
        if let Some(cb) = options.progress.as_mut() {
            cb(&Progress::StageStart {
                stage,
                total,
                start: first,
            });
        }
        for step in first..total {
            let stopping = options.stop.is_some_and(|f| f.load(Ordering::SeqCst))
                || options.stop_after.is_some_and(|k| steps_this_call >= k);
            if stopping {
                save(&nets, &adam, &ema, &guard, stage, step, log_lines)?;
                return Ok(TrainOutcome::Interrupted { stage, step });
            }
            let t0 = Instant::now();
            let terms = ctx.step(&nets, &frozen, stage, step)?;
            let host_seconds = terms.host_seconds;
            let loss = terms.total(&config.weights, &device);
            // The step's one read-back of loss values.
            let (total_value, terms) = terms.values(&loss, &config.weights);
            let grads = loss.backward();
            let g = {
                let mlp = nets.trained_mlp(stage);
                let gp = GradientsParams::from_grads(grads, &*mlp);
                mlp_grads(mlp, &gp)
            };
            let term_grad_norms = match adam.running_norm() {
                Some(mean)
                    if config.term_gradients > 0.0
                        && adam.clipped_norm(&g) > config.term_gradients as f64 * mean =>
                {
                    Some(ctx.term_grad_norms(&mut nets, &frozen, stage, step, terms.keys())?)
                }
                _ => None,
            };
            let mlp = nets.trained_mlp(stage);
            let mut values = mlp_values(mlp);
            adam.lr = config.learning_rate_at(step, total);
            let update = adam.step(&mut values, &g);
            set_mlp_values(mlp, &values, &device);
            if ema.decay > 0.0 {
                ema.update(&values);
            }
            let mut rollback = None;
            let mut guard_stood_down = None;
            match guard.observe(step, total_value) {
                Watch::Continue => {}
                Watch::Best => {
                    guard.best_state = Some(TrainerState {
                        values,
                        adam: adam.clone(),
                        ema: ema.clone(),
                    })
                }
                Watch::Drifted {
                    mean,
                    best,
                    best_step,
                } => {
                    // `observe` names a drift only once a state is kept.
                    if let Some(kept) = guard.best_state.clone() {
                        set_mlp_values(mlp, &kept.values, &device);
                        adam = kept.adam;
                        ema = kept.ema;
                        rollback = Some(Rollback {
                            window_mean: mean,
                            best_mean: best,
                            to_step: best_step,
                        });
                    }
                }
                Watch::StoodDown { mean, best } => {
                    guard_stood_down = Some(Drift {
                        window_mean: mean,
                        best_mean: best,
                    })
                }
            }
            let rec = LossRecord {
                stage: stage.name().into(),
                step,
                terms,
                total: total_value,
                seconds: t0.elapsed().as_secs_f64(),
                host_seconds,
                update: Some(update),
                rollback,
                guard_stood_down,
                term_grad_norms,
            };
            let mut line = vinecs_run::loss_line(&rec);
            line.push('\n');
            log.write_all(line.as_bytes())
                .map_err(|e| io_err(&files.losses(), e))?;
            log_lines += 1;
            steps_this_call += 1;
            if let Some(cb) = options.progress.as_mut() {
                cb(&Progress::Step(&rec));
            }
            if config.checkpoint_every > 0
                && (step + 1) % config.checkpoint_every == 0
                && step + 1 < total
            {
                log.flush().map_err(|e| io_err(&files.losses(), e))?;
                save(&nets, &adam, &ema, &guard, stage, step + 1, log_lines)?;
            }
        }
        if ema.decay > 0.0 && !ema.mean.is_empty() {
            set_mlp_values(nets.trained_mlp(stage), &ema.mean, &device);
        }
        // Stage boundary checkpoint: the next stage at step 0.
        log.flush().map_err(|e| io_err(&files.losses(), e))?;
        match sched.get(si + 1) {
            Some(&(next, _)) => save(&nets, &adam, &ema, &guard, next, 0, log_lines)?,
            None => save(&nets, &adam, &ema, &guard, stage, total, log_lines)?,
        }
        if let Some(cb) = options.progress.as_mut() {
            cb(&Progress::StageEnd(stage));
        }
    }
    // Final networks and architecture.
    let meta = BTreeMap::from([
        ("format".to_string(), "vinecs-field".to_string()),
        ("config".to_string(), config.to_toml()),
    ]);
    let bytes =
        safetensors_bytes(&nets.export(), &meta).map_err(|e| io_err(&files.networks(), e))?;
    write_bytes_atomic(&files.networks(), &bytes)?;
    model_description(data, config, &nets).write(&files.model_info())?;
    let test = test_error(data, config, &nets.frozen(), &device);
    if let Some(t) = &test {
        write_bytes_atomic(
            &files.train_eval(),
            serde_json::to_string_pretty(t).expect("json").as_bytes(),
        )?;
    }
    Ok(TrainOutcome::Finished { test })
}

/// Reads `<run>/train/losses.jsonl` ([`vinecs_run::read_losses`]: a torn last line is
/// dropped, any other bad line is an error naming the file and line).
pub fn read_losses(run: &Path) -> Result<Vec<LossRecord>, TrainError> {
    Ok(vinecs_run::read_losses(&RunDir::new(run).losses())?)
}

/// The pose-feature count of the training frames (an error when there are none).
fn pose_dim(data: &TrainData) -> Result<usize, TrainError> {
    data.train
        .first()
        .map(|f| f.features.len())
        .ok_or_else(|| TrainError::Invalid("the capture has no training frames".into()))
}
