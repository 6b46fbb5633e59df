//! Evaluating a run folder on a capture's test frames (docs/evaluation.md): posed
//! results from a [`Poser`] (the run's method, or a folder of meshes) against the
//! capture's ground truth (`gt/test/`, or user-supplied scans), written to
//! `<run>/eval/`.

use crate::EvalError;
use crate::error_map::{ErrorMapStyle, nice_max, render_error_map};
use crate::metrics::{EvalSettings, M_TO_CM, Surface, SurfaceMetrics, chamfer_surfaces};
use crate::silhouette::silhouette_iou;
use crate::table::QualityRow;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras;
use vinecs_capture::image::{read_mask, write_rgb};
use vinecs_geometry::Mesh;
use vinecs_geometry::io::write_bytes_atomic;
use vinecs_rig::{RigMeta, RigOutput};
use vinecs_run::{RunDir, metrics_json, metrics_md};
use vinecs_skeleton::{Motion, Skeleton, SkinWeights, pose_frames};

/// The frame number a file name carries: the last run of ASCII digits in its stem
/// (`frame_0012.ply` → 12, `scan-3_000041.obj` → 41); `None` without digits.
pub fn frame_number(path: &Path) -> Option<usize> {
    let stem = path.file_stem()?.to_str()?;
    let bytes = stem.as_bytes();
    let end = bytes.iter().rposition(u8::is_ascii_digit)? + 1;
    let start = bytes[..end]
        .iter()
        .rposition(|b| !b.is_ascii_digit())
        .map_or(0, |i| i + 1);
    stem[start..end].parse().ok()
}

/// The PLY and OBJ files of `dir` by the frame number in their names. A frame
/// named by two files is an error (naming both); files without digits are ignored.
pub fn meshes_by_frame(dir: &Path) -> Result<BTreeMap<usize, PathBuf>, EvalError> {
    let entries = std::fs::read_dir(dir).map_err(|e| vinecs_geometry::FileError::io(dir, e))?;
    let mut out: BTreeMap<usize, PathBuf> = BTreeMap::new();
    let mut paths: Vec<PathBuf> = entries
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            p.is_file()
                && p.extension()
                    .and_then(|e| e.to_str())
                    .is_some_and(|e| e.eq_ignore_ascii_case("ply") || e.eq_ignore_ascii_case("obj"))
        })
        .collect();
    paths.sort();
    for p in paths {
        let Some(f) = frame_number(&p) else { continue };
        if let Some(prev) = out.insert(f, p.clone()) {
            return Err(EvalError::Input(format!(
                "{} and {} both name frame {f}",
                prev.display(),
                p.display()
            )));
        }
    }
    Ok(out)
}

/// Reads a PLY or OBJ mesh (by extension).
pub fn read_mesh(path: &Path) -> Result<Mesh, EvalError> {
    Ok(vinecs_geometry::read_mesh(path)?)
}

/// Produces the posed result of capture frames. The run's methods implement it
/// (initial weights here; the learned skinning field in `vinecs-pipeline`), and so
/// does a folder of meshes.
pub trait Poser: Sync {
    /// The name written to `metrics.json` (`initial-weights`, `files`, `learned`, …).
    fn method(&self) -> String;
    /// The posed meshes of `frames` (capture frame numbers = motion rows), in order.
    fn pose(&self, frames: &[usize]) -> Result<Vec<Mesh>, EvalError>;
}

/// Posed results read from a folder: one PLY or OBJ per frame, frame number in the name.
pub struct FilePoser {
    dir: PathBuf,
    files: BTreeMap<usize, PathBuf>,
}

impl FilePoser {
    /// Indexes the meshes of `dir` by frame number.
    pub fn new(dir: &Path) -> Result<Self, EvalError> {
        Ok(FilePoser {
            dir: dir.to_path_buf(),
            files: meshes_by_frame(dir)?,
        })
    }
}

impl Poser for FilePoser {
    fn method(&self) -> String {
        "files".into()
    }

    fn pose(&self, frames: &[usize]) -> Result<Vec<Mesh>, EvalError> {
        // The first missing frame, found in order, so the error does not depend on threads.
        let paths = frames
            .iter()
            .map(|f| {
                self.files.get(f).ok_or_else(|| {
                    EvalError::Input(format!(
                        "{} holds no posed mesh for test frame {f} (file names carry the frame number, e.g. frame_{f:04}.ply)",
                        self.dir.display()
                    ))
                })
            })
            .collect::<Result<Vec<_>, _>>()?;
        paths.par_iter().map(|p| read_mesh(p)).collect()
    }
}

/// Poses a template with static weights by linear blend skinning, with skinning
/// transforms relative to the canonical pose: the "initial weights" method (the
/// paper's Pinocchio row) when the weights are the rig's bone heat.
pub struct LbsPoser {
    template: Mesh,
    weights: SkinWeights,
    skeleton: Skeleton,
    motion: Motion,
    canonical_pose: Vec<f64>,
    method: String,
}

impl LbsPoser {
    /// Checks that the weights fit the template and skeleton and that the canonical
    /// pose has one value per DOF.
    pub fn new(
        template: Mesh,
        weights: SkinWeights,
        skeleton: Skeleton,
        motion: Motion,
        canonical_pose: Vec<f64>,
        method: impl Into<String>,
    ) -> Result<Self, EvalError> {
        if weights.vertex_count() != template.vertex_count() {
            return Err(EvalError::Input(format!(
                "the weights cover {} vertices but the template has {}",
                weights.vertex_count(),
                template.vertex_count()
            )));
        }
        if let Some(j) = weights.max_joint()
            && j as usize >= skeleton.joints.len()
        {
            return Err(EvalError::Input(format!(
                "the weights use joint {j} but the skeleton has {} joints",
                skeleton.joints.len()
            )));
        }
        if canonical_pose.len() != skeleton.dofs.len() || motion.dof_count != skeleton.dofs.len() {
            return Err(EvalError::Input(format!(
                "the skeleton has {} DOFs but the canonical pose has {} and the motion {}",
                skeleton.dofs.len(),
                canonical_pose.len(),
                motion.dof_count
            )));
        }
        Ok(LbsPoser {
            template,
            weights,
            skeleton,
            motion,
            canonical_pose,
            method: method.into(),
        })
    }

    /// The template a run's methods pose: `<run>/template/mesh.ply`, else the template
    /// its rig was made for (`vinecs rig --template`), else the capture's true template
    /// (`truth_template`, else `gt/template.ply`); `None` when none exists.
    pub fn template_path(run: &Path, manifest: &Manifest, rig: &RigMeta) -> Option<PathBuf> {
        let own = RunDir::new(run).template_mesh();
        if own.is_file() {
            return Some(own);
        }
        rig.template_file(run).or_else(|| {
            let truth = manifest.truth_template_path();
            truth.is_file().then_some(truth)
        })
    }

    /// The "initial weights" method of a run: its template posed with the rig's
    /// bone-heat weights (`<run>/rig/`) and the capture's skeleton and motion, relative
    /// to the canonical pose the rig recorded (the capture's canonical frame).
    pub fn initial_weights(run: &Path, manifest: &Manifest) -> Result<Self, EvalError> {
        let rig = RigOutput::read(run)?;
        let Some(template_path) = Self::template_path(run, manifest, &rig.meta) else {
            return Err(EvalError::Input(format!(
                "no template to pose: none of {}, {} (the rig's) or {} exists",
                RunDir::new(run).template_mesh().display(),
                rig.meta.template,
                manifest.truth_template_path().display()
            )));
        };
        let template = if rig.meta.template_file(run).as_ref() == Some(&template_path) {
            rig.meta.read_template(run)?
        } else {
            read_mesh(&template_path)?
        };
        if template.vertex_count() != rig.meta.vertex_count {
            return Err(EvalError::Input(format!(
                "{} has {} vertices but the rig in {} was made for {} ({}); re-run vinecs rig",
                template_path.display(),
                template.vertex_count(),
                RigOutput::dir(run).display(),
                rig.meta.vertex_count,
                rig.meta.template
            )));
        }
        let (skeleton, motion) =
            vinecs_skeleton::read_skeleton_and_motion(&manifest.skeleton, &manifest.motion)?;
        let canonical = rig
            .meta
            .canonical_pose_or_frame(&skeleton, &motion, manifest.canonical_frame)
            .ok_or_else(|| {
                EvalError::Input(format!(
                    "{} has no canonical frame {}",
                    manifest.motion.display(),
                    manifest.canonical_frame
                ))
            })?;
        Self::new(
            template,
            rig.weights,
            skeleton,
            motion,
            canonical,
            Method::InitialWeights.name(),
        )
    }
}

impl Poser for LbsPoser {
    fn method(&self) -> String {
        self.method.clone()
    }

    fn pose(&self, frames: &[usize]) -> Result<Vec<Mesh>, EvalError> {
        let mut sub = Motion::new(self.motion.dof_count);
        sub.frame_time = self.motion.frame_time;
        for &f in frames {
            let pose = self.motion.get(f).ok_or_else(|| {
                EvalError::Input(format!(
                    "frame {f} is past the motion's {} frames",
                    self.motion.len()
                ))
            })?;
            sub.push(f as i64, pose);
        }
        let nv = self.template.vertex_count();
        let mut out = vec![[0.0f32; 3]; nv * frames.len()];
        pose_frames(
            &self.skeleton,
            &sub,
            &self.canonical_pose,
            &self.template.positions,
            &self.weights,
            &mut out,
        )?;
        Ok(out
            .chunks(nv.max(1))
            .take(frames.len())
            .map(|p| Mesh::new(p.to_vec(), self.template.triangles.clone()))
            .collect())
    }
}

/// The methods a run can be evaluated with (the CLI's `--method`). The learned field's
/// poser lives with the model (the CLI makes it); this crate only names it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Method {
    /// The template posed by LBS with the rig's bone-heat weights.
    InitialWeights,
    /// The template posed by the run's trained (pose-dependent) skinning field.
    Learned,
}

impl Method {
    /// Every method.
    pub const ALL: [Method; 2] = [Method::InitialWeights, Method::Learned];

    /// The command-line and file name.
    pub fn name(self) -> &'static str {
        match self {
            Method::InitialWeights => "initial-weights",
            Method::Learned => "learned",
        }
    }
}

/// The element of `all` whose `name` is `s`, else an error listing the names.
fn by_name<T: Copy>(
    all: &[T],
    name: fn(T) -> &'static str,
    what: &str,
    s: &str,
) -> Result<T, String> {
    all.iter().copied().find(|&m| name(m) == s).ok_or_else(|| {
        let names: Vec<&str> = all.iter().map(|&m| name(m)).collect();
        format!("unknown {what} `{s}` ({})", names.join(", "))
    })
}

impl std::str::FromStr for Method {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        by_name(&Method::ALL, Method::name, "method", s)
    }
}

/// Which of the capture's frame ranges is evaluated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Split {
    /// The held-out test frames (`[frames] test`): the figure every table reports.
    #[default]
    Test,
    /// The training frames (`[frames] train`), for the gap between fitting and
    /// generalizing; needs ground truth for those frames (real captures often have it,
    /// the synthetic generator writes it for test frames only).
    Train,
}

impl Split {
    /// Every split.
    pub const ALL: [Split; 2] = [Split::Test, Split::Train];

    /// The command-line and report name.
    pub fn name(self) -> &'static str {
        match self {
            Split::Test => "test",
            Split::Train => "train",
        }
    }
}

impl std::str::FromStr for Split {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        by_name(&Split::ALL, Split::name, "frame split", s)
    }
}

/// Where the posed results come from.
#[derive(Clone, Debug, PartialEq)]
pub enum PosedSource {
    /// A folder of meshes, one per test frame.
    Files(PathBuf),
    /// One of the run's methods.
    Method(Method),
}

/// Which views silhouette IoU is measured on.
#[derive(Clone, Debug, PartialEq)]
pub enum IouViews {
    /// Every camera of the capture.
    All,
    /// None: no IoU.
    None,
    /// The cameras of these names.
    Named(Vec<String>),
}

/// Which error maps to render.
#[derive(Clone, Debug, PartialEq)]
pub struct ErrorMapOptions {
    /// How many test frames (spread evenly, first and last included).
    pub frames: usize,
    /// How many cameras: `k` views are cameras `i · n / k` of the capture's `n`
    /// (on a ring rig, two views face each other).
    pub views: usize,
    /// Top of the colour scale, cm; `None`: the 95th percentile of the rendered
    /// frames' vertex errors rounded up to 1, 2, 2.5 or 5 × 10^k.
    pub max_cm: Option<f32>,
    /// Look of the images (its `max_cm` is replaced by the scale above).
    pub style: ErrorMapStyle,
}

impl Default for ErrorMapOptions {
    /// Three frames, two views, automatic scale.
    fn default() -> Self {
        ErrorMapOptions {
            frames: 3,
            views: 2,
            max_cm: None,
            style: ErrorMapStyle::default(),
        }
    }
}

/// Options of [`evaluate_run`].
#[derive(Clone, Debug, PartialEq)]
pub struct RunEvalOptions {
    /// Sampling.
    pub settings: EvalSettings,
    /// Ground-truth folder (PLY/OBJ per test frame); `None`: the capture's own ground
    /// truth (`Manifest::truth_file`: the manifest's `truth` pattern, else `gt/test/`).
    pub gt: Option<PathBuf>,
    /// Views for silhouette IoU.
    pub iou_views: IouViews,
    /// Error maps to render into `<run>/eval/`, if any.
    pub error_maps: Option<ErrorMapOptions>,
    /// Frames posed and held in memory at once.
    pub chunk: usize,
    /// Where error maps go (and where [`EvalReport::write_to`] is meant to write);
    /// `None`: `<run>/eval/`.
    pub out_dir: Option<PathBuf>,
    /// Per-vertex part labels of the posed meshes (LIP class ids, the rig's
    /// `labels.txt`), for the per-part breakdown; `None`: no breakdown.
    pub part_labels: Option<Vec<u8>>,
    /// The frames evaluated: the test frames, or the training frames.
    pub split: Split,
}

impl Default for RunEvalOptions {
    fn default() -> Self {
        RunEvalOptions {
            settings: EvalSettings::default(),
            gt: None,
            iou_views: IouViews::All,
            error_maps: None,
            chunk: 8,
            out_dir: None,
            part_labels: None,
            split: Split::Test,
        }
    }
}

/// One evaluated frame.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct FrameReport {
    /// Capture frame number.
    pub frame: usize,
    /// Chamfer, M2S, S2M, Hausdorff (cm).
    #[serde(flatten)]
    pub metrics: SurfaceMetrics,
    /// Mean distance of the result's vertices to the truth surface, cm.
    pub vertex_m2s_cm: f64,
    /// Mean distance of each result vertex to the same vertex of the truth, cm, when
    /// both meshes share one topology (same vertex count and triangles).
    #[serde(default)]
    pub correspondence_cm: Option<f64>,
    /// Mean silhouette IoU over the views that had a mask.
    pub iou: Option<f64>,
    /// Silhouette IoU per camera.
    pub iou_views: BTreeMap<String, f64>,
    /// The ground-truth mesh file.
    pub truth: String,
}

/// The errors of the vertices of one part (a LIP label of the rig), over all frames.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PartReport {
    /// LIP class id.
    pub label: u8,
    /// Its LIP name (`skirt`, `left-arm`, …).
    pub name: String,
    /// Vertices with this label.
    pub vertices: usize,
    /// Mean distance of those vertices to the truth surface, cm.
    pub vertex_m2s_cm: f64,
    /// Mean distance of those vertices to the same vertices of the truth, cm (same
    /// topology only): what slides along the surface shows here, not in M2S.
    pub correspondence_cm: Option<f64>,
}

/// Everything `vinecs eval` measured; `metrics.json` holds it as is.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct EvalReport {
    /// `"vinecs-eval"`.
    pub format: String,
    /// 1.
    pub version: u32,
    /// The posing method (`initial-weights`, `files`, …).
    pub method: String,
    /// The posed-mesh folder when the method is `files`.
    pub posed: Option<String>,
    /// The run folder.
    pub run: String,
    /// The capture manifest.
    pub capture: String,
    /// The ground-truth folder.
    pub truth: String,
    /// Sampling settings.
    pub settings: EvalSettings,
    /// Units of every distance.
    pub units: String,
    /// The frames evaluated (reports written before the choice existed read as `test`).
    #[serde(default)]
    pub split: Split,
    /// Per evaluated frame, in frame order.
    pub frames: Vec<FrameReport>,
    /// Mean over frames.
    pub mean: SurfaceMetrics,
    /// Mean over frames of the vertex M2S.
    pub mean_vertex_m2s_cm: f64,
    /// Mean over frames of the correspondence error, when every frame had one.
    #[serde(default)]
    pub mean_correspondence_cm: Option<f64>,
    /// Per part label of the posed vertices (when labels were given), over all frames.
    #[serde(default)]
    pub parts: Vec<PartReport>,
    /// Mean over frames of the silhouette IoU (frames with views only).
    pub mean_iou: Option<f64>,
    /// Test frames without a ground-truth mesh, left out.
    pub skipped_frames: Vec<usize>,
    /// Error map images written (file names in the evaluation folder).
    pub error_maps: Vec<String>,
    /// Top of the error maps' colour scale, cm.
    pub error_map_max_cm: Option<f32>,
    /// Wall time: posing, metrics, total (s).
    pub seconds: BTreeMap<String, f64>,
}

impl EvalReport {
    /// The row of a quality table for this evaluation.
    pub fn quality_row(&self, name: impl Into<String>) -> QualityRow {
        QualityRow::from_metrics(name, &self.mean, None)
    }

    /// A Markdown page: the settings, then one row per frame and the mean.
    pub fn to_markdown(&self) -> String {
        let iou = self.frames.iter().any(|f| f.iou.is_some());
        let mut s = format!(
            "# Evaluation: {}\n\nMethod `{}`{}; {} frames; ground truth `{}`; {} samples per mesh, seed {}; distances in cm (lower is better){}.\n\n",
            self.run,
            self.method,
            self.posed
                .as_ref()
                .map(|p| format!(" (`{p}`)"))
                .unwrap_or_default(),
            self.split.name(),
            self.truth,
            self.settings.samples,
            self.settings.seed,
            if iou {
                ", silhouette IoU (higher is better)"
            } else {
                ""
            }
        );
        s += "| Frame | Chamfer ↓ | M2S ↓ | S2M ↓ | Hausdorff ↓ | Vertex M2S ↓ |";
        s += if iou { " IoU ↑ |\n" } else { "\n" };
        s += "| ---: | ---: | ---: | ---: | ---: | ---: |";
        s += if iou { " ---: |\n" } else { "\n" };
        let row = |label: String, m: &SurfaceMetrics, v: f64, i: Option<f64>| {
            let mut r = format!(
                "| {label} | {:.3} | {:.3} | {:.3} | {:.3} | {:.3} |",
                m.chamfer_cm, m.m2s_cm, m.s2m_cm, m.hausdorff_cm, v
            );
            if iou {
                r += &i.map_or(" – |".into(), |i| format!(" {i:.4} |"));
            }
            r + "\n"
        };
        for f in &self.frames {
            s += &row(f.frame.to_string(), &f.metrics, f.vertex_m2s_cm, f.iou);
        }
        s += &row(
            "**mean**".into(),
            &self.mean,
            self.mean_vertex_m2s_cm,
            self.mean_iou,
        );
        if let Some(c) = self.mean_correspondence_cm {
            s += &format!(
                "\nMean distance of each vertex to the same vertex of the truth (same topology): {c:.3} cm.\n"
            );
        }
        if !self.parts.is_empty() {
            s += "\n| Part | Vertices | Vertex M2S ↓ | Same-vertex distance ↓ |\n| --- | ---: | ---: | ---: |\n";
            for p in &self.parts {
                s += &format!(
                    "| {} ({}) | {} | {:.3} | {} |\n",
                    p.name,
                    p.label,
                    p.vertices,
                    p.vertex_m2s_cm,
                    p.correspondence_cm
                        .map_or("–".into(), |c| format!("{c:.3}"))
                );
            }
        }
        if !self.skipped_frames.is_empty() {
            s += &format!(
                "\n{} frames without ground truth (left out): {:?}\n",
                self.split.name(),
                self.skipped_frames
            );
        }
        if !self.error_maps.is_empty() {
            s += &format!(
                "\nError maps (vertex M2S, 0–{} cm):\n\n",
                self.error_map_max_cm.unwrap_or(0.0)
            );
            for m in &self.error_maps {
                s += &format!("![{m}]({m})\n");
            }
        }
        s
    }

    /// Writes `<run>/eval/metrics.json` and `<run>/eval/metrics.md` atomically.
    pub fn write(&self, run: &Path) -> Result<(), EvalError> {
        self.write_to(&RunDir::new(run).eval_dir())
    }

    /// Writes `metrics.json` and `metrics.md` into `dir` atomically.
    pub fn write_to(&self, dir: &Path) -> Result<(), EvalError> {
        let json = serde_json::to_string_pretty(self)
            .map_err(|e| EvalError::Input(format!("metrics.json: {e}")))?;
        write_bytes_atomic(&metrics_json(dir), json.as_bytes())?;
        write_bytes_atomic(&metrics_md(dir), self.to_markdown().as_bytes())?;
        Ok(())
    }
}

/// `count` indices spread evenly over `0..len`, first and last included.
fn spread(len: usize, count: usize) -> Vec<usize> {
    if len == 0 || count == 0 {
        return Vec::new();
    }
    if count == 1 {
        return vec![0];
    }
    let mut v: Vec<usize> = (0..count.min(len))
        .map(|i| ((i * (len - 1)) as f64 / (count.min(len) - 1).max(1) as f64).round() as usize)
        .collect();
    v.dedup();
    v
}

/// A camera name made safe for a file name.
fn file_safe(name: &str) -> String {
    name.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}

/// Per-vertex distance (m) from `result` to the same vertex of `truth`, when both share
/// one topology (same vertex count and triangles); `None` otherwise.
fn correspondence_distances(result: &Mesh, truth: &Mesh) -> Option<Vec<f32>> {
    (result.positions.len() == truth.positions.len() && result.triangles == truth.triangles).then(
        || {
            result
                .positions
                .iter()
                .zip(&truth.positions)
                .map(|(a, b)| {
                    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
                    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                })
                .collect()
        },
    )
}

/// Sums of one part's vertex errors (metres) over the frames seen so far.
#[derive(Clone, Copy, Debug, Default)]
struct PartSums {
    vertices: usize,
    m2s: f64,
    /// `None` once a frame had no same-vertex distance (another topology).
    corr: Option<f64>,
}

/// One frame's per-label sums of the vertex M2S and, when it exists, the same-vertex
/// distance.
fn part_sums_of(labels: &[u8], m2s: &[f32], corr: Option<&[f32]>) -> BTreeMap<u8, PartSums> {
    let mut sums: BTreeMap<u8, PartSums> = BTreeMap::new();
    for (v, &label) in labels.iter().enumerate() {
        let e = sums.entry(label).or_insert(PartSums {
            corr: corr.map(|_| 0.0),
            ..PartSums::default()
        });
        e.vertices += 1;
        e.m2s += m2s[v] as f64;
        if let (Some(c), Some(total)) = (corr, e.corr.as_mut()) {
            *total += c[v] as f64;
        }
    }
    sums
}

/// Evaluates a run's posed results on every test frame of the capture that has a
/// ground-truth mesh, `chunk` frames at a time (posing, reading and measuring in
/// parallel), reporting `(done, total)` frames to `progress`. Renders error maps into
/// `options.out_dir` (default `<run>/eval/`) when asked; the report itself is written
/// by [`EvalReport::write`] or [`EvalReport::write_to`].
pub fn evaluate_run(
    run: &Path,
    manifest: &Manifest,
    poser: &dyn Poser,
    posed_dir: Option<&Path>,
    options: &RunEvalOptions,
    progress: &(dyn Fn(usize, usize) + Sync),
) -> Result<EvalReport, EvalError> {
    let start = Instant::now();
    let split = options.split.name();
    let range = match options.split {
        Split::Test => manifest.test.ok_or_else(|| {
            EvalError::Input(format!(
                "{} has no test frames ([frames] test = \"a..b\")",
                manifest.path.display()
            ))
        })?,
        Split::Train => manifest.train,
    };
    // A folder given by the user, else the capture's own ground truth (the manifest's
    // `truth` pattern, or the synthetic layout's gt/test/).
    let (truth_dir, truth_files) = match &options.gt {
        Some(dir) => (dir.clone(), meshes_by_frame(dir)?),
        None => (
            manifest
                .truth_path(range.start)
                .and_then(|p| p.parent().map(Path::to_path_buf))
                .unwrap_or_else(|| manifest.root.join("gt").join("test")),
            range
                .frames()
                .filter_map(|f| manifest.truth_file(f).map(|p| (f, p)))
                .collect(),
        ),
    };
    let (frames, skipped): (Vec<usize>, Vec<usize>) =
        range.frames().partition(|f| truth_files.contains_key(f));
    if frames.is_empty() {
        return Err(EvalError::Input(format!(
            "{} holds no ground-truth mesh for any {split} frame {range} (file names carry the frame number)",
            truth_dir.display()
        )));
    }
    let cameras = match &options.iou_views {
        IouViews::None => Vec::new(),
        views => {
            let all = read_cameras(&manifest.cameras)?;
            match views {
                IouViews::Named(names) => names
                    .iter()
                    .map(|n| {
                        all.iter().find(|c| &c.name == n).cloned().ok_or_else(|| {
                            EvalError::Input(format!(
                                "no camera named {n} in {}",
                                manifest.cameras.display()
                            ))
                        })
                    })
                    .collect::<Result<Vec<_>, _>>()?,
                _ => all,
            }
        }
    };
    let map_cameras = match &options.error_maps {
        Some(o) => {
            let all = if cameras.is_empty() {
                read_cameras(&manifest.cameras)?
            } else {
                cameras.clone()
            };
            // Cameras i·n/k: on a ring, two views are opposite each other.
            let k = o.views.min(all.len());
            (0..k).map(|i| all[i * all.len() / k].clone()).collect()
        }
        None => Vec::new(),
    };
    let map_frames: Vec<usize> = options
        .error_maps
        .as_ref()
        .map(|o| {
            spread(frames.len(), o.frames)
                .into_iter()
                .map(|i| frames[i])
                .collect()
        })
        .unwrap_or_default();

    let labels = options.part_labels.as_deref();
    let mut part_sums: BTreeMap<u8, PartSums> = BTreeMap::new();
    let mut reports = Vec::with_capacity(frames.len());
    let mut kept: Vec<(usize, Mesh, Vec<f32>)> = Vec::new();
    let (mut posing_s, mut metrics_s) = (0.0, 0.0);
    for chunk in frames.chunks(options.chunk.max(1)) {
        let t = Instant::now();
        let posed = poser.pose(chunk)?;
        if posed.len() != chunk.len() {
            return Err(EvalError::Input(format!(
                "the {} method returned {} meshes for {} frames",
                poser.method(),
                posed.len(),
                chunk.len()
            )));
        }
        posing_s += t.elapsed().as_secs_f64();
        if let (Some(labels), Some(mesh)) = (labels, posed.first())
            && labels.len() != mesh.positions.len()
        {
            return Err(EvalError::Input(format!(
                "{} part labels for posed meshes of {} vertices",
                labels.len(),
                mesh.positions.len()
            )));
        }
        let t = Instant::now();
        let results = chunk
            .par_iter()
            .zip(posed.into_par_iter())
            .map(|(&f, mesh)| {
                let truth_path = &truth_files[&f];
                let truth = read_mesh(truth_path)?;
                let (r, g) = rayon::join(|| Surface::new(&mesh), || Surface::new(&truth));
                let metrics = chamfer_surfaces(&r, &g, &options.settings).map_err(|e| match e {
                    EvalError::EmptySurface { what } => EvalError::EmptySurface {
                        what: format!("{what} of frame {f}"),
                    },
                    e => e,
                })?;
                let verts = g.bvh().distances(&mesh.positions);
                let vertex_m2s_cm = verts.iter().map(|&d| d as f64).sum::<f64>()
                    / verts.len().max(1) as f64
                    * M_TO_CM;
                let corr = correspondence_distances(&mesh, &truth);
                let mut iou_views = BTreeMap::new();
                for cam in &cameras {
                    let path = manifest.frame_path(&manifest.masks, &cam.name, f);
                    if !path.is_file() {
                        continue;
                    }
                    let mask = read_mask(&path)?;
                    iou_views.insert(cam.name.clone(), silhouette_iou(cam, &mesh, &mask)?);
                }
                let iou = (!iou_views.is_empty())
                    .then(|| iou_views.values().sum::<f64>() / iou_views.len() as f64);
                let parts = labels.map(|l| part_sums_of(l, &verts, corr.as_deref()));
                let correspondence_cm = corr.as_ref().map(|c| {
                    c.iter().map(|&d| d as f64).sum::<f64>() / c.len().max(1) as f64 * M_TO_CM
                });
                let keep = map_frames.contains(&f).then(|| {
                    let errors: Vec<f32> = verts.iter().map(|&d| d * M_TO_CM as f32).collect();
                    (f, mesh.clone(), errors)
                });
                Ok((
                    FrameReport {
                        frame: f,
                        metrics,
                        vertex_m2s_cm,
                        correspondence_cm,
                        iou,
                        iou_views,
                        truth: truth_path.display().to_string(),
                    },
                    keep,
                    parts,
                ))
            })
            .collect::<Result<Vec<_>, EvalError>>()?;
        metrics_s += t.elapsed().as_secs_f64();
        for (report, keep, parts) in results {
            reports.push(report);
            kept.extend(keep);
            for (label, frame) in parts.into_iter().flatten() {
                part_sums
                    .entry(label)
                    .and_modify(|total| {
                        total.m2s += frame.m2s;
                        total.corr = total.corr.zip(frame.corr).map(|(a, b)| a + b);
                    })
                    .or_insert(frame);
            }
        }
        progress(reports.len(), frames.len());
    }

    let out_dir = options
        .out_dir
        .clone()
        .unwrap_or_else(|| RunDir::new(run).eval_dir());
    let mut error_maps = Vec::new();
    let mut error_map_max_cm = None;
    if let Some(o) = &options.error_maps {
        let max = o.max_cm.unwrap_or_else(|| {
            let mut all: Vec<f32> = kept
                .iter()
                .flat_map(|k| k.2.iter().copied())
                .filter(|e| e.is_finite())
                .collect();
            all.sort_by(f32::total_cmp);
            let p95 = all
                .get((all.len() as f64 * 0.95) as usize)
                .copied()
                .unwrap_or(1.0);
            nice_max(p95)
        });
        error_map_max_cm = Some(max);
        let style = ErrorMapStyle {
            max_cm: max,
            ..o.style.clone()
        };
        let jobs: Vec<(usize, usize)> = (0..kept.len())
            .flat_map(|k| (0..map_cameras.len()).map(move |c| (k, c)))
            .collect();
        error_maps = jobs
            .par_iter()
            .map(|&(k, c)| {
                let (f, mesh, errors) = &kept[k];
                let cam: &vinecs_capture::Camera = &map_cameras[c];
                let image = render_error_map(cam, mesh, errors, &style);
                let name = format!("error_{f:04}_{}.png", file_safe(&cam.name));
                write_rgb(&out_dir.join(&name), &image)?;
                Ok(name)
            })
            .collect::<Result<Vec<_>, EvalError>>()?;
    }

    let metrics: Vec<SurfaceMetrics> = reports.iter().map(|r| r.metrics).collect();
    let mean = SurfaceMetrics::mean(&metrics).expect("at least one frame");
    let mean_vertex_m2s_cm =
        reports.iter().map(|r| r.vertex_m2s_cm).sum::<f64>() / reports.len() as f64;
    let mean_correspondence_cm = reports
        .iter()
        .map(|r| r.correspondence_cm)
        .sum::<Option<f64>>()
        .map(|s| s / reports.len() as f64);
    let parts = part_sums
        .into_iter()
        .map(|(label, sums)| {
            let mean = |sum: f64| sum / (reports.len() * sums.vertices).max(1) as f64 * M_TO_CM;
            PartReport {
                label,
                name: vinecs_rig::labels::LIP_CLASSES
                    .get(label as usize)
                    .map_or_else(|| format!("class {label}"), |n| (*n).to_string()),
                vertices: sums.vertices,
                vertex_m2s_cm: mean(sums.m2s),
                correspondence_cm: sums.corr.map(mean),
            }
        })
        .collect();
    let ious: Vec<f64> = reports.iter().filter_map(|r| r.iou).collect();
    let mean_iou = (!ious.is_empty()).then(|| ious.iter().sum::<f64>() / ious.len() as f64);
    let mut seconds = BTreeMap::new();
    seconds.insert("posing".into(), posing_s);
    seconds.insert("metrics".into(), metrics_s);
    seconds.insert("total".into(), start.elapsed().as_secs_f64());
    Ok(EvalReport {
        format: "vinecs-eval".into(),
        version: 1,
        method: poser.method(),
        posed: posed_dir.map(|p| p.display().to_string()),
        run: run.display().to_string(),
        capture: manifest.path.display().to_string(),
        truth: truth_dir.display().to_string(),
        settings: options.settings,
        units: "cm".into(),
        split: options.split,
        frames: reports,
        mean,
        mean_vertex_m2s_cm,
        mean_correspondence_cm,
        parts,
        mean_iou,
        skipped_frames: skipped,
        error_maps,
        error_map_max_cm,
        seconds,
    })
}
