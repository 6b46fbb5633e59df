//! The training configuration (`<run>/train/config.toml`): stages, loss weights, sampling,
//! ablation switches; presets `cpu` (default), `medium` and `paper`.

use crate::nets::MlpConfig;
use serde::{Deserialize, Serialize};
pub use vinecs_skeleton::PoseEncoding;

/// Iterations per training stage (0 skips a stage).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct StageIterations {
    /// Stage 0 (added): regress SkinNet onto the initial bone-heat weights.
    pub fit: usize,
    /// Stage 1: SkinNet with silhouette + Laplacian + skinning + part regularizers.
    pub silhouette: usize,
    /// Stage 2: AlbedoNet with the rendering loss (SkinNet frozen).
    pub albedo: usize,
    /// Stage 3: ShadowNet with the rendering loss (SkinNet, AlbedoNet frozen).
    pub shadow: usize,
    /// Stage 4: SkinNet with all losses.
    pub refine: usize,
}

impl Default for StageIterations {
    fn default() -> Self {
        TrainConfig::cpu().iterations
    }
}

/// Loss weights (all losses are means, see `losses`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LossWeights {
    /// Silhouette loss (pixels²).
    pub silhouette: f32,
    /// Rendering loss (L1 over RGB in [0, 1]).
    pub rendering: f32,
    /// Laplacian loss (metres²).
    pub laplacian: f32,
    /// Skinning (geodesic) regularizer.
    pub skinning: f32,
    /// Part regularizer (rigid skin vertices stay at their initial weights).
    pub part: f32,
    /// Stage 0 weight regression (squared weight error).
    pub fit: f32,
    /// Pose-response penalty (not in the paper; 0 = off): the squared change of each
    /// vertex's weights between the frame's pose and the mean training pose, in the
    /// geometry stages 1 and 4.
    pub pose_response: f32,
    /// Oracle term (a diagnostic, not the paper's method; 0 = off): the mean squared
    /// distance (cm²) of the posed template's vertices to the capture's ground truth in
    /// each training frame, carried onto the template by closest point on the true
    /// template. Needs a per-frame truth (`truth` in the manifest), in stages 1 and 4.
    pub oracle: f32,
}

impl Default for LossWeights {
    fn default() -> Self {
        LossWeights {
            silhouette: 1.0,
            rendering: 20.0,
            laplacian: 1.0e3,
            skinning: 2.0,
            part: 10.0,
            fit: 1.0,
            pose_response: 0.0,
            oracle: 0.0,
        }
    }
}

/// Which Laplacian loss form.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LaplacianForm {
    /// `‖δ_i(v) − A_i δ_i(v̄)‖²` (zero for rigid motion; the default).
    Deviation,
    /// The paper's `‖δ_i(v)‖²`.
    Absolute,
}

/// How pose features are standardized with the training frames' statistics.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseStandardization {
    /// Not at all (features as encoded).
    None,
    /// Each feature centred on its mean and divided by one common scale (the root of
    /// the summed variances: the centred pose vector has unit RMS length over the
    /// training frames), so relative sizes stay and the pose input does not outweigh
    /// the positional encoding.
    Common,
    /// Each feature centred and divided by its own deviation.
    PerFeature,
}

/// Local pose conditioning of SkinNet (not in the paper; off by default): each point sees
/// only the pose features of the joints within `hops` articulated steps of its bone
/// (`vinecs_skeleton::PoseLocality`), a remedy for spurious correlations between a point's
/// weights and far-away joints.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LocalPose {
    /// On or off.
    pub enabled: bool,
    /// Kinematic-tree steps between a point's bone and the joints it sees.
    pub hops: usize,
    /// Width of the soft nearest-bone assignment, metres.
    pub falloff: f32,
}

impl Default for LocalPose {
    fn default() -> Self {
        LocalPose {
            enabled: false,
            hops: 2,
            falloff: 0.05,
        }
    }
}

/// How the learning rate changes within a stage (not in the paper, which keeps it
/// constant).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LrDecay {
    /// The rate throughout (the paper).
    #[default]
    Constant,
    /// Half a cosine from the rate at a stage's first step down to zero after its last.
    Cosine,
}

/// How each loss term reduces over its elements.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum LossReduction {
    /// Means (the default): the balance of the terms does not change with the vertex,
    /// view or pixel counts.
    #[default]
    Mean,
    /// Sums, as the paper writes them, divided by the element counts of the `cpu`
    /// preset on a 2,500-vertex template (4 frames × 2,500 vertices; 16 images of 1,500
    /// rendering pixels, 400 contour pixels, 250 boundary vertices), so both reductions
    /// agree there and the weights keep their meaning; elsewhere each term grows with its
    /// count, as the paper's sums do.
    Sum,
}

/// Where the silhouette loss puts the ground-truth silhouette's edge.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SilhouetteTarget {
    /// The centres of the mask's contour pixels (its foreground pixels next to background),
    /// as the paper's distance transform does: half a pixel inside the mask's edge.
    #[default]
    PixelCentres,
    /// The mask's edge, between its foreground and background pixel centres: the distance
    /// map is signed (half a pixel at the first pixel on either side) and each contour
    /// pixel's target moves half a pixel toward its background neighbours.
    MaskEdge,
    /// `mask_edge`'s targets, pulling only the boundary vertices on the model's outline
    /// (`vinecs_raster::outline_vertices`) instead of the band within a pixel of it.
    Outline,
}

/// Which pose input ShadowNet takes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ShadowPose {
    /// SkinNet's standardized input θ̃ (times `pose_scale`).
    #[default]
    Normalized,
    /// The encoded pose features without standardization (the paper's θ).
    Raw,
}

/// The ablations of the paper's Table 3.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Ablations {
    /// `static`: SkinNet without pose input (one set of weights for all poses).
    #[serde(rename = "static")]
    pub static_weights: bool,
    /// `no_rendering`: no rendering loss (stages 2–3 skipped, none in stage 4).
    pub no_rendering: bool,
    /// `albedo_only`: no ShadowNet (stage 3 skipped; colours are the albedo).
    pub albedo_only: bool,
    /// `static_appearance`: the template's vertex colours instead of AlbedoNet/ShadowNet.
    pub static_appearance: bool,
    /// `displacement`: a per-vertex displacement network on top of the initial weights
    /// instead of learned skinning weights.
    pub displacement: bool,
}

impl Ablations {
    /// Sets one switch by its name (`static`, `no_rendering`, `albedo_only`,
    /// `static_appearance`, `displacement`).
    pub fn set(&mut self, name: &str) -> Result<(), String> {
        match name.trim().replace('-', "_").as_str() {
            "static" => self.static_weights = true,
            "no_rendering" => self.no_rendering = true,
            "albedo_only" => self.albedo_only = true,
            "static_appearance" => self.static_appearance = true,
            "displacement" => self.displacement = true,
            "none" | "" => {}
            other => {
                return Err(format!(
                    "unknown ablation `{other}` (static, no_rendering, albedo_only, static_appearance, displacement, or views=K)"
                ));
            }
        }
        Ok(())
    }

    /// Names of the switches that are on.
    pub fn names(&self) -> Vec<&'static str> {
        let mut v = Vec::new();
        for (on, n) in [
            (self.static_weights, "static"),
            (self.no_rendering, "no_rendering"),
            (self.albedo_only, "albedo_only"),
            (self.static_appearance, "static_appearance"),
            (self.displacement, "displacement"),
        ] {
            if on {
                v.push(n);
            }
        }
        v
    }
}

/// Everything training needs besides the data.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Preset name this config started from (informational).
    pub preset: String,
    /// Seed of the network initialization and of every step's sampling.
    pub seed: u64,
    /// Shape of all networks.
    pub network: MlpConfig,
    /// Iterations per stage.
    pub iterations: StageIterations,
    /// Frames per batch (the paper: 4).
    pub batch_frames: usize,
    /// Views used in total (the `views = K` ablation; 0 = all). The first K cameras.
    pub views: usize,
    /// Views sampled per frame and step (0 = all used views).
    pub views_per_frame: usize,
    /// Rendering-loss pixels sampled per image (covered ∩ eroded GT mask).
    pub pixels_per_view: usize,
    /// Ground-truth contour pixels sampled per image for the silhouette loss's term 2.
    pub contour_pixels_per_view: usize,
    /// Erosion radius of the GT mask for the rendering loss, pixels.
    pub erode_radius: f32,
    /// Rendering samples on triangles whose smallest height in the image is below this
    /// (pixels) are dropped (0 = keep all, the paper): a pixel's barycentric derivative
    /// grows as one over that height, and one sliver's gradient can outweigh the step's
    /// other samples together (docs/benchmarks.md, "Rendering samples on slivers").
    #[serde(default)]
    pub min_sample_height: f32,
    /// Contour pixel → boundary vertex match radius, pixels.
    pub contour_match_radius: f32,
    /// Where the silhouette loss's targets sit: contour `pixel_centres` (the paper), the
    /// `mask_edge`, or the mask's edge for the model's `outline` vertices only.
    #[serde(default)]
    pub silhouette_target: SilhouetteTarget,
    /// How far (pixels, in [0, 0.5]) inside the mask's edge the `mask_edge` and `outline`
    /// targets sit: 0 on the edge, 0.5 at the contour pixels' centres as `pixel_centres`.
    #[serde(default)]
    pub silhouette_inset: f32,
    /// Adam learning rate (the paper: 1e-3).
    pub learning_rate: f32,
    /// Gradient value clip (the paper: 1).
    pub gradient_clip: f32,
    /// Loss weights.
    pub weights: LossWeights,
    /// Laplacian form.
    pub laplacian: LaplacianForm,
    /// Geodesic exponent r of the skinning regularizer (the paper: 3).
    pub skinning_exponent: f32,
    /// Checkpoint every this many steps (0: only at stage ends and on interrupt).
    pub checkpoint_every: usize,
    /// Memory bound of the ground-truth cache (per-view distance maps, contours, images), MiB.
    pub cache_mib: usize,
    /// Ablation switches.
    pub ablation: Ablations,
    /// How poses become network inputs (`rotation6d`, `angles`; `dofs` only for old runs).
    pub pose_encoding: PoseEncoding,
    /// How pose features are standardized with the training frames' statistics.
    pub standardize_pose: PoseStandardization,
    /// What a standardized pose input is multiplied by (`common`: the RMS length of the
    /// centred pose vector over the training frames). Small values let SkinNet learn the
    /// weights all poses share before it learns their pose dependence (docs/benchmarks.md:
    /// 0.1 against 1 on `anny_cmu0101`). Configs written before this key read as 1.
    #[serde(default = "legacy_pose_scale")]
    pub pose_scale: f32,
    /// Local pose conditioning of SkinNet (`[local_pose] enabled = true`).
    pub local_pose: LocalPose,
    /// Pose warm-up (not in the paper; 0 = off): SkinNet starts as the static SkinNet of
    /// the same seed with zero weights on its pose input, which is held at zero (the mean
    /// pose, standardized) through stage 0 and the first this many steps of stage 1.
    /// Until then the field is the static run's; after it the pose dependence grows from
    /// that static solution.
    pub pose_warmup: usize,
    /// The learning rate's course within each stage (`constant`, the paper; `cosine`).
    pub lr_decay: LrDecay,
    /// Steps at the start of each stage over which the rate ramps up linearly from
    /// rate / `lr_warmup` (0 = none): Adam restarts per stage, and its first
    /// bias-corrected steps move every parameter of an already trained network by
    /// about the full rate.
    pub lr_warmup: usize,
    /// Decay of an exponential moving average of the trained network's parameters within
    /// each stage (0 = off, the paper; e.g. 0.99): the stage hands on the average instead
    /// of its last iterate, whose offset from the optimum at a constant rate is chance.
    pub ema_decay: f32,
    /// Adam's β₂ (the paper: 0.999). A smaller value bounds the step a parameter takes when
    /// its gradient grows after a long quiet spell, about (1 − β₁)/√(1 − β₂) times the rate.
    #[serde(default = "paper_beta2")]
    pub adam_beta2: f32,
    /// Bound on the RMS of a parameter vector's Adam step, in units of the rate (0 = off,
    /// the paper; e.g. 1): a vector whose step is larger is scaled down to it
    /// (Adafactor's update clipping), so that no step moves a layer far at once.
    #[serde(default)]
    pub update_clip: f32,
    /// Bound on a step's gradient norm as a multiple of the running mean norm of the
    /// stage's steps before it (0 = off, the paper; e.g. 4). A gradient that is tens of
    /// times the usual norm at an ordinary loss starts `anny_cmu0101`'s loss spikes
    /// (docs/benchmarks.md); scaled down, it no longer fills Adam's moments.
    #[serde(default)]
    pub grad_norm_clip: f32,
    /// Rollback on drift (0 = off, the paper; e.g. 0.1): when a 100-step window's mean loss
    /// exceeds the stage's best window by this fraction, the trainer goes back to the state
    /// at the end of that best window and the stage goes on with its later samples
    /// (`params::DriftGuard`). It removes `anny_cmu0101`'s slow stage-1 drift, which no
    /// clip sees.
    #[serde(default)]
    pub drift_guard: f32,
    /// Diagnostic (0 = off): on a step whose gradient norm exceeds this multiple of the
    /// stage's running mean norm, the step is recomputed once per loss term and each term's
    /// gradient norm is logged (`term_grad_norms` in `train/losses.jsonl`). Training is
    /// unchanged.
    #[serde(default)]
    pub term_gradients: f32,
    /// ShadowNet's pose input (`normalized` θ̃ or `raw` θ).
    pub shadow_pose: ShadowPose,
    /// Loss terms as means or (count-calibrated) sums.
    pub loss_reduction: LossReduction,
    /// Whether the displacement network sees the pose (`false`: one offset field for all
    /// frames, the multi-frame template refinement of `vinecs refine`).
    pub displacement_pose: bool,
    /// Whether the displacement network moves points only inward along the template's
    /// normals (`vinecs refine`: carving the visual hull).
    pub displacement_inward: bool,
    /// Put the capture's canonical frame into every batch (`vinecs refine`: its
    /// silhouettes need no skinning, so they keep the template from absorbing the
    /// initial weights' errors in the other frames).
    pub anchor_canonical: bool,
}

fn paper_beta2() -> f32 {
    0.999
}

fn legacy_pose_scale() -> f32 {
    1.0
}

/// `drift_guard` of the `medium` and `paper` presets: in every logged run it fires only on
/// a visible drift or spike, so a healthy run trains bit for bit as without it
/// (docs/benchmarks.md, "rollback on drift"). `cpu` keeps the paper's optimizer.
pub const MEDIUM_DRIFT_GUARD: f32 = 0.1;

/// `min_sample_height` of every preset, pixels. Normal triangles of a 2,500-vertex
/// template are 1–3 pixels high at 320×240; one sample's gradient is then bounded by about
/// 20 times a normal sample's, against the √S ≈ 150 times of a step's S ≈ 24,000 samples.
pub const MIN_SAMPLE_HEIGHT: f32 = 0.05;

/// `silhouette_inset` of the `medium` and `paper` presets (with `mask_edge` targets): a
/// quarter pixel balances the models' too-thin and too-fat pixels and lowered every row of
/// `anny_cmu0101` and `default-cmu` on both seeds; `skirt-cmu`'s means rose 3–8 %
/// (docs/benchmarks.md, issue 16, fourteenth part). `cpu` keeps the paper's pixel centres.
pub const MEDIUM_SILHOUETTE_INSET: f32 = 0.25;

impl Default for TrainConfig {
    fn default() -> Self {
        TrainConfig::cpu()
    }
}

impl TrainConfig {
    /// The CPU preset: narrower networks (128-128-64-128-128), short stages sized so that the
    /// `default` synthetic capture trains all stages in a few minutes on 2 cores.
    pub fn cpu() -> Self {
        TrainConfig {
            preset: "cpu".into(),
            seed: 0,
            network: MlpConfig::cpu(),
            iterations: StageIterations {
                fit: 300,
                silhouette: 600,
                albedo: 250,
                shadow: 150,
                refine: 250,
            },
            batch_frames: 4,
            views: 0,
            views_per_frame: 4,
            pixels_per_view: 1500,
            contour_pixels_per_view: 400,
            erode_radius: 2.0,
            min_sample_height: MIN_SAMPLE_HEIGHT,
            contour_match_radius: 8.0,
            silhouette_target: SilhouetteTarget::PixelCentres,
            silhouette_inset: 0.0,
            learning_rate: 1e-3,
            gradient_clip: 1.0,
            weights: LossWeights::default(),
            laplacian: LaplacianForm::Deviation,
            skinning_exponent: 3.0,
            checkpoint_every: 200,
            cache_mib: 1024,
            ablation: Ablations::default(),
            pose_encoding: PoseEncoding::Rotation6d,
            standardize_pose: PoseStandardization::Common,
            pose_scale: 0.1,
            local_pose: LocalPose::default(),
            pose_warmup: 0,
            lr_decay: LrDecay::Constant,
            lr_warmup: 0,
            ema_decay: 0.0,
            adam_beta2: 0.999,
            update_clip: 0.0,
            grad_norm_clip: 0.0,
            drift_guard: 0.0,
            term_gradients: 0.0,
            shadow_pose: ShadowPose::Normalized,
            loss_reduction: LossReduction::Mean,
            displacement_pose: true,
            displacement_inward: false,
            anchor_canonical: false,
        }
    }

    /// The paper's schedule and exact networks: 50000 / 5000 / 5000 / 20000 iterations
    /// (plus 1000 of stage 0), 256-256-128-256-256.
    pub fn paper() -> Self {
        TrainConfig {
            preset: "paper".into(),
            network: MlpConfig::paper(),
            iterations: StageIterations {
                fit: 1000,
                silhouette: 50000,
                albedo: 5000,
                shadow: 5000,
                refine: 20000,
            },
            views_per_frame: 8,
            pixels_per_view: 20000,
            contour_pixels_per_view: 2000,
            checkpoint_every: 1000,
            cache_mib: 4096,
            drift_guard: MEDIUM_DRIFT_GUARD,
            silhouette_target: SilhouetteTarget::MaskEdge,
            silhouette_inset: MEDIUM_SILHOUETTE_INSET,
            ..TrainConfig::cpu()
        }
    }

    /// Between `cpu` and `paper`, sized for about half an hour on 2 cores on the `default`
    /// capture: the `cpu` networks, four times its iterations, and more supervision per
    /// step (6 views per frame, 3,000 rendering and 800 contour pixels per view).
    pub fn medium() -> Self {
        TrainConfig {
            preset: "medium".into(),
            iterations: StageIterations {
                fit: 1000,
                silhouette: 2400,
                albedo: 1000,
                shadow: 600,
                refine: 1000,
            },
            views_per_frame: 6,
            pixels_per_view: 3000,
            contour_pixels_per_view: 800,
            checkpoint_every: 500,
            drift_guard: MEDIUM_DRIFT_GUARD,
            silhouette_target: SilhouetteTarget::MaskEdge,
            silhouette_inset: MEDIUM_SILHOUETTE_INSET,
            ..TrainConfig::cpu()
        }
    }

    /// The learning rate of step `step` (from 0) of a stage of `total` steps.
    pub fn learning_rate_at(&self, step: usize, total: usize) -> f32 {
        let ramp = if step < self.lr_warmup {
            (step + 1) as f64 / self.lr_warmup as f64
        } else {
            1.0
        };
        let decay = match self.lr_decay {
            LrDecay::Constant => 1.0,
            LrDecay::Cosine => {
                let x = step as f64 / total.max(1) as f64;
                0.5 * (1.0 + (std::f64::consts::PI * x).cos())
            }
        };
        (self.learning_rate as f64 * ramp * decay) as f32
    }

    /// A preset by name.
    pub fn preset(name: &str) -> Result<Self, String> {
        match name {
            "cpu" => Ok(Self::cpu()),
            "medium" => Ok(Self::medium()),
            "paper" => Ok(Self::paper()),
            other => Err(format!(
                "unknown training preset `{other}` (cpu, medium, paper)"
            )),
        }
    }

    /// Checks the ranges of the numeric keys that the TOML types cannot bound; the
    /// message names the key, its range and the value given.
    pub fn validate(&self) -> Result<(), String> {
        let checks: [(bool, &str, &str, f32); 13] = [
            (
                self.learning_rate.is_finite() && self.learning_rate > 0.0,
                "learning_rate",
                "must be finite and > 0",
                self.learning_rate,
            ),
            (
                self.gradient_clip.is_finite() && self.gradient_clip > 0.0,
                "gradient_clip",
                "must be finite and > 0",
                self.gradient_clip,
            ),
            (
                self.pose_scale.is_finite() && self.pose_scale > 0.0,
                "pose_scale",
                "must be finite and > 0",
                self.pose_scale,
            ),
            (
                self.adam_beta2 > 0.0 && self.adam_beta2 < 1.0,
                "adam_beta2",
                "must be in (0, 1)",
                self.adam_beta2,
            ),
            (
                self.update_clip >= 0.0 && self.update_clip.is_finite(),
                "update_clip",
                "must be finite and ≥ 0 (0 = off)",
                self.update_clip,
            ),
            // A bound at or below the running mean would shrink every step, and the mean
            // with it.
            (
                self.grad_norm_clip == 0.0
                    || self.grad_norm_clip > 1.0 && self.grad_norm_clip.is_finite(),
                "grad_norm_clip",
                "must be 0 (off) or a finite multiple > 1 of the running gradient norm",
                self.grad_norm_clip,
            ),
            (
                self.term_gradients == 0.0
                    || self.term_gradients > 1.0 && self.term_gradients.is_finite(),
                "term_gradients",
                "must be 0 (off) or a finite multiple > 1 of the running gradient norm",
                self.term_gradients,
            ),
            (
                self.drift_guard >= 0.0 && self.drift_guard.is_finite(),
                "drift_guard",
                "must be finite and ≥ 0 (0 = off)",
                self.drift_guard,
            ),
            (
                (0.0..1.0).contains(&self.ema_decay),
                "ema_decay",
                "must be in [0, 1) (0 = off)",
                self.ema_decay,
            ),
            (
                self.min_sample_height >= 0.0 && self.min_sample_height.is_finite(),
                "min_sample_height",
                "must be finite and ≥ 0 pixels (0 = keep every sample)",
                self.min_sample_height,
            ),
            (
                (0.0..=0.5).contains(&self.silhouette_inset),
                "silhouette_inset",
                "must be in [0, 0.5] pixels",
                self.silhouette_inset,
            ),
            // `pixel_centres` has its own, fixed half-pixel inset.
            (
                self.silhouette_inset == 0.0
                    || self.silhouette_target != SilhouetteTarget::PixelCentres,
                "silhouette_inset",
                "must be 0 with silhouette_target = \"pixel_centres\", whose targets sit half a pixel inside already",
                self.silhouette_inset,
            ),
            (
                self.weights.oracle >= 0.0 && self.weights.oracle.is_finite(),
                "weights.oracle",
                "must be finite and ≥ 0 (0 = off)",
                self.weights.oracle,
            ),
        ];
        match checks.iter().find(|c| !c.0) {
            Some((_, key, range, value)) => Err(format!("{key} {range}, got {value}")),
            None => Ok(()),
        }
    }

    /// Parses TOML; missing keys take the `cpu` defaults.
    pub fn from_toml(text: &str) -> Result<Self, String> {
        toml::from_str(text).map_err(|e| e.to_string())
    }

    /// Overlays a TOML file's keys onto `self` (keys absent from `text` keep their values).
    pub fn merged_with_toml(&self, text: &str) -> Result<Self, String> {
        let mut base = toml::Value::try_from(self).map_err(|e| e.to_string())?;
        let over: toml::Value = toml::from_str(text).map_err(|e| e.to_string())?;
        merge(&mut base, over);
        base.try_into().map_err(|e: toml::de::Error| e.to_string())
    }

    /// The config as TOML.
    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("serializable config")
    }

    /// Applies one `--ablation` argument (`views=K` or a switch name).
    pub fn apply_ablation(&mut self, arg: &str) -> Result<(), String> {
        if let Some(k) = arg.trim().strip_prefix("views=") {
            self.views = k
                .trim()
                .parse()
                .map_err(|_| format!("views=K: `{k}` is not a count"))?;
            return Ok(());
        }
        self.ablation.set(arg)
    }

    /// Whether any loss uses the rendering term.
    pub fn uses_rendering(&self) -> bool {
        !self.ablation.no_rendering
    }
}

fn merge(base: &mut toml::Value, over: toml::Value) {
    match (base, over) {
        (toml::Value::Table(b), toml::Value::Table(o)) => {
            for (k, v) in o {
                match b.get_mut(&k) {
                    Some(slot) => merge(slot, v),
                    None => {
                        b.insert(k, v);
                    }
                }
            }
        }
        (slot, v) => *slot = v,
    }
}

#[cfg(test)]
mod tests {
    use super::{
        LrDecay, MEDIUM_DRIFT_GUARD, MEDIUM_SILHOUETTE_INSET, MIN_SAMPLE_HEIGHT, SilhouetteTarget,
        TrainConfig,
    };

    #[test]
    fn learning_rate_ramps_up_then_follows_half_a_cosine() {
        let constant = TrainConfig::cpu();
        assert_eq!(constant.learning_rate_at(0, 100), 1e-3);
        assert_eq!(constant.learning_rate_at(99, 100), 1e-3);
        let c = TrainConfig {
            lr_decay: LrDecay::Cosine,
            lr_warmup: 4,
            ..TrainConfig::cpu()
        };
        let close = |a: f32, b: f64| assert!((a as f64 - b).abs() < 1e-9, "{a} vs {b}");
        // Ramp: (k + 1) / 4 of the rate, times the cosine factor of step k.
        close(c.learning_rate_at(0, 100), 1e-3 * 0.25);
        close(
            c.learning_rate_at(3, 100),
            1e-3 * 0.5 * (1.0 + (std::f64::consts::PI * 0.03).cos()),
        );
        // Half-way: half the rate; the last step is near zero, never negative.
        close(c.learning_rate_at(50, 100), 0.5e-3);
        let last = c.learning_rate_at(99, 100);
        assert!(last > 0.0 && last < 1e-6, "{last}");
        // Old configs (no keys) read as the paper's constant rate.
        let old = TrainConfig::from_toml("seed = 3").unwrap();
        assert_eq!((old.lr_decay, old.lr_warmup), (LrDecay::Constant, 0));
        assert_eq!(old.ema_decay, 0.0, "no parameter average unless asked");
        assert_eq!(old.adam_beta2, 0.999, "the paper's β₂");
        assert_eq!(old.update_clip, 0.0, "no update clipping unless asked");
        assert_eq!(old.drift_guard, 0.0, "no rollback unless asked");
        assert_eq!(old.grad_norm_clip, 0.0, "no norm clipping unless asked");
        assert_eq!(
            old.min_sample_height, 0.0,
            "runs saved before the key kept slivers"
        );
        assert_eq!(c.min_sample_height, MIN_SAMPLE_HEIGHT);
    }

    #[test]
    fn a_config_written_before_pose_scale_reads_with_scale_one() {
        let current = TrainConfig::cpu();
        assert_eq!(current.pose_scale, 0.1);
        let old: String = current
            .to_toml()
            .lines()
            .filter(|l| !l.starts_with("pose_scale"))
            .map(|l| format!("{l}\n"))
            .collect();
        assert!(!old.contains("pose_scale"));
        assert_eq!(TrainConfig::from_toml(&old).unwrap().pose_scale, 1.0);
        let round = TrainConfig::from_toml(&current.to_toml()).unwrap();
        assert_eq!(round, current);
        // A user's override file keeps the preset's value for keys it does not name.
        let merged = current.merged_with_toml("seed = 3\n").unwrap();
        assert_eq!(merged.pose_scale, 0.1);
        // Runs saved before `silhouette_target` existed read as the paper's pixel centres.
        assert!(old.contains("silhouette_target = \"pixel_centres\""));
        let before: String = old
            .lines()
            .filter(|l| !l.starts_with("silhouette_target"))
            .map(|l| format!("{l}\n"))
            .collect();
        let read = TrainConfig::from_toml(&before).unwrap();
        assert_eq!(read.silhouette_target, SilhouetteTarget::PixelCentres);
        let edge = current
            .merged_with_toml("silhouette_target = \"mask_edge\"\n")
            .unwrap();
        assert_eq!(edge.silhouette_target, SilhouetteTarget::MaskEdge);
        let rim = current
            .merged_with_toml("silhouette_target = \"outline\"\n")
            .unwrap();
        assert_eq!(rim.silhouette_target, SilhouetteTarget::Outline);
        let e = current
            .merged_with_toml("silhouette_target = \"edges\"\n")
            .unwrap_err();
        assert!(e.contains("mask_edge"), "{e}");
    }

    #[test]
    fn presets_resolve_by_name_and_medium_sits_between_cpu_and_paper() {
        let (cpu, medium, paper) = (
            TrainConfig::preset("cpu").unwrap(),
            TrainConfig::preset("medium").unwrap(),
            TrainConfig::preset("paper").unwrap(),
        );
        assert_eq!(medium.preset, "medium");
        let steps = |c: &TrainConfig| {
            let i = &c.iterations;
            i.fit + i.silhouette + i.albedo + i.shadow + i.refine
        };
        assert!(steps(&cpu) < steps(&medium) && steps(&medium) < steps(&paper));
        for (a, b, c) in [
            (
                cpu.views_per_frame,
                medium.views_per_frame,
                paper.views_per_frame,
            ),
            (
                cpu.pixels_per_view,
                medium.pixels_per_view,
                paper.pixels_per_view,
            ),
            (
                cpu.contour_pixels_per_view,
                medium.contour_pixels_per_view,
                paper.contour_pixels_per_view,
            ),
        ] {
            assert!(a < b && b < c, "{a} {b} {c}");
        }
        assert_eq!(medium.network, cpu.network);
        // The demo and CI keep the paper's optimizer; the longer presets guard against drift.
        assert_eq!(
            (cpu.drift_guard, medium.drift_guard, paper.drift_guard),
            (0.0, MEDIUM_DRIFT_GUARD, MEDIUM_DRIFT_GUARD)
        );
        // … and their silhouette targets a quarter pixel inside the mask's edge.
        assert_eq!(cpu.silhouette_target, SilhouetteTarget::PixelCentres);
        for c in [&medium, &paper] {
            assert_eq!(
                (c.silhouette_target, c.silhouette_inset),
                (SilhouetteTarget::MaskEdge, MEDIUM_SILHOUETTE_INSET)
            );
        }
        let e = TrainConfig::preset("huge").unwrap_err();
        assert!(e.contains("cpu, medium, paper"), "{e}");
    }

    #[test]
    fn validate_accepts_the_presets_and_names_each_out_of_range_key() {
        for name in ["cpu", "medium", "paper"] {
            TrainConfig::preset(name).unwrap().validate().unwrap();
        }
        let bad = [
            (
                "learning_rate = 0.0",
                "learning_rate must be finite and > 0, got 0",
            ),
            (
                "learning_rate = nan",
                "learning_rate must be finite and > 0, got NaN",
            ),
            (
                "gradient_clip = -1.0",
                "gradient_clip must be finite and > 0, got -1",
            ),
            (
                "pose_scale = inf",
                "pose_scale must be finite and > 0, got inf",
            ),
            ("adam_beta2 = 1.0", "adam_beta2 must be in (0, 1), got 1"),
            (
                "update_clip = -0.5",
                "update_clip must be finite and ≥ 0 (0 = off), got -0.5",
            ),
            ("grad_norm_clip = 1.0", "grad_norm_clip must be 0 (off)"),
            (
                "drift_guard = -0.1",
                "drift_guard must be finite and ≥ 0 (0 = off), got -0.1",
            ),
            (
                "ema_decay = 1.0",
                "ema_decay must be in [0, 1) (0 = off), got 1",
            ),
            (
                "silhouette_target = \"mask_edge\"\nsilhouette_inset = 0.6",
                "silhouette_inset must be in [0, 0.5] pixels, got 0.6",
            ),
            (
                "silhouette_inset = 0.25",
                "silhouette_inset must be 0 with silhouette_target = \"pixel_centres\", whose targets sit half a pixel inside already, got 0.25",
            ),
        ];
        for (line, message) in bad {
            let c = TrainConfig::cpu().merged_with_toml(line).unwrap();
            let e = c.validate().unwrap_err();
            assert!(e.starts_with(message), "{line}: {e}");
        }
        // The edges that are allowed.
        for line in [
            "grad_norm_clip = 0.0",
            "grad_norm_clip = 1.5",
            "ema_decay = 0.0",
            "update_clip = 0.0",
            "drift_guard = 0.0",
            "drift_guard = 0.1",
            "silhouette_target = \"outline\"\nsilhouette_inset = 0.5",
            "silhouette_target = \"mask_edge\"\nsilhouette_inset = 0.0",
        ] {
            let c = TrainConfig::cpu().merged_with_toml(line).unwrap();
            c.validate().unwrap();
        }
    }
}
