//! The CPU side of a training step: the capture and rig loaded once, per-frame pose
//! features and skinning transforms, a memory-bounded lazy cache of ground-truth views
//! (distance maps of the mask contours, contour pixels, eroded masks, colours), and the
//! adapters from `vinecs_raster` rasterizations to the model's [`PixelSamples`] and
//! [`SilhouetteTargets`].

use crate::config::SilhouetteTarget;
use crate::losses::{SilhouetteTargets, match_contour_pixels};
use crate::nets::SeededRng;
use crate::ops::PixelSamples;
use std::collections::{HashMap, VecDeque};
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};
use vinecs_capture::image::{
    Coverage, CoverageEdge, contour, distance_transform, erode, has_partial_coverage,
    read_coverage, read_rgb, signed_edge_distance, true_pixels,
};
use vinecs_capture::{Camera, Manifest};
use vinecs_geometry::Mesh;
use vinecs_raster::{NO_TRIANGLE, Rasterization, boundary_vertices, outline_vertices, rasterize};
use vinecs_rig::RigOutput;
use vinecs_skeleton::{Motion, PoseInput, Skeleton, SkinWeights};

/// Errors of loading training data.
#[derive(Debug, thiserror::Error)]
pub enum DataError {
    /// A file could not be read or parsed.
    #[error("{0}")]
    File(String),
    /// The inputs do not fit together.
    #[error("{0}")]
    Invalid(String),
}

fn file_err(e: impl std::fmt::Display) -> DataError {
    DataError::File(e.to_string())
}

/// One training (or test) frame's pose inputs.
#[derive(Clone, Debug)]
pub struct FramePose {
    /// Frame index in the capture.
    pub frame: usize,
    /// The skeleton pose (DOF values).
    pub pose: Vec<f64>,
    /// The standardized pose input ([`TrainData::pose_input`]), f32.
    pub features: Vec<f32>,
    /// The same features encoded but not standardized (the paper's θ, ShadowNet's input
    /// under `shadow_pose = "raw"`), f32.
    pub raw_features: Vec<f32>,
    /// Skinning transforms of the network's joints, `[J_s, 3, 4]` rows.
    pub transforms: Vec<f32>,
    /// The ground truth at the template's vertices, `[N, 3]` rows (loaded for the oracle
    /// term only, `weights.oracle`; else empty).
    pub truth: Vec<f32>,
}

/// A ground-truth view `(camera, frame)` prepared for the losses.
#[derive(Debug)]
pub struct GtView {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Distance (pixels) from each pixel to the GT silhouette's edge as the
    /// [`SilhouetteTarget`] places it, row-major; signed (negative outside) for `mask_edge`
    /// and `outline`.
    pub distance: Vec<f32>,
    /// Targets of the GT contour pixels: their centres, or points on the mask's edge.
    pub contour: Vec<[f32; 2]>,
    /// The GT mask eroded by the configured radius.
    pub inside: Vec<bool>,
    /// The rule the silhouette targets were made for (it also picks the boundary vertices).
    pub target: SilhouetteTarget,
    /// Captured colours (8-bit, as stored).
    pub rgb: Vec<[u8; 3]>,
}

impl GtView {
    fn bytes(&self) -> usize {
        self.distance.len() * 4 + self.contour.len() * 8 + self.inside.len() + self.rgb.len() * 3
    }

    /// Builds a view from a mask and an image; `inset` (pixels) moves the `mask_edge` and
    /// `outline` targets inside the edge (`pixel_centres` ignores it).
    pub fn new(
        mask: &vinecs_capture::image::Mask,
        rgb: &vinecs_capture::image::RgbImage,
        erode_radius: f32,
        target: SilhouetteTarget,
        inset: f32,
    ) -> Self {
        let c = contour(mask);
        let (distance, contour_px) = match target {
            SilhouetteTarget::PixelCentres => {
                let centres = true_pixels(&c)
                    .into_iter()
                    .map(|(x, y)| [x as f32 + 0.5, y as f32 + 0.5])
                    .collect();
                (distance_transform(&c).pixels, centres)
            }
            SilhouetteTarget::MaskEdge | SilhouetteTarget::Outline => {
                let distance = inside_edge_distance(mask)
                    .into_iter()
                    .map(|d| d - inset)
                    .collect();
                (distance, edge_targets(mask, &c, 0.5 - inset))
            }
        };
        Self::assemble(mask, rgb, erode_radius, target, distance, contour_px)
    }

    /// The view of `mask` and `rgb` with its silhouette `distance` map and `contour` targets.
    fn assemble(
        mask: &vinecs_capture::image::Mask,
        rgb: &vinecs_capture::image::RgbImage,
        erode_radius: f32,
        target: SilhouetteTarget,
        distance: Vec<f32>,
        contour: Vec<[f32; 2]>,
    ) -> Self {
        let inside = erode(mask, erode_radius).pixels;
        let rgb = rgb
            .pixels
            .iter()
            .map(|p| p.map(|c| (c.clamp(0.0, 1.0) * 255.0).round() as u8))
            .collect();
        GtView {
            width: mask.width,
            height: mask.height,
            distance,
            contour,
            inside,
            target,
            rgb,
        }
    }

    /// [`GtView::new`] from a mask's coverage (alpha matte): where it has partly covered
    /// pixels, the `mask_edge` and `outline` distances and targets follow its one-half
    /// iso-line within pixels ([`CoverageEdge::signed_distance`]); each
    /// contour pixel's target is the nearest point of that line, `inset` back toward
    /// it. Binary coverage, and `pixel_centres`, give [`GtView::new`] of the mask above
    /// one half.
    pub fn from_coverage(
        coverage: &Coverage,
        rgb: &vinecs_capture::image::RgbImage,
        erode_radius: f32,
        target: SilhouetteTarget,
        inset: f32,
    ) -> Self {
        let mask = coverage.map(|c| c > 0.5);
        if target == SilhouetteTarget::PixelCentres || !has_partial_coverage(coverage) {
            return GtView::new(&mask, rgb, erode_radius, target, inset);
        }
        let cap = (mask.width + mask.height) as f32;
        let edge = CoverageEdge::of(coverage);
        let distance = edge
            .signed_distance(coverage)
            .pixels
            .into_iter()
            .map(|d| (-d).clamp(-cap, cap) - inset)
            .collect();
        let c = contour(&mask);
        let binary_targets = edge_targets(&mask, &c, 0.5 - inset);
        let targets = true_pixels(&c)
            .into_iter()
            .zip(binary_targets)
            .map(|((x, y), fallback)| {
                let p = [x as f32 + 0.5, y as f32 + 0.5];
                match edge.nearest(p, 2.0) {
                    // The edge point nearest the (inside) centre, moved `inset` back
                    // toward it.
                    Some((q, d)) if d > 1e-3 => {
                        let k = (d - inset) / d;
                        [p[0] + k * (q[0] - p[0]), p[1] + k * (q[1] - p[1])]
                    }
                    // The edge through the centre gives no direction: the binary rule.
                    _ => fallback,
                }
            })
            .collect();
        Self::assemble(&mask, rgb, erode_radius, target, distance, targets)
    }
}

/// [`signed_edge_distance`] positive inside, capped at the image's width plus height where
/// the mask has no edge (an empty or full mask). Bilinear samples of it vanish on the edge.
fn inside_edge_distance(mask: &vinecs_capture::image::Mask) -> Vec<f32> {
    let cap = (mask.width + mask.height) as f32;
    signed_edge_distance(mask)
        .pixels
        .into_iter()
        .map(|d| (-d).clamp(-cap, cap))
        .collect()
}

/// Each contour pixel's centre moved `step` pixels toward each of its background
/// 4-neighbours: half a pixel puts it on the mask's edge (a corner pixel's target on its
/// outer corner). Neighbours outside the image do not count.
fn edge_targets(
    mask: &vinecs_capture::image::Mask,
    contour: &vinecs_capture::image::Mask,
    step: f32,
) -> Vec<[f32; 2]> {
    let (w, h) = (mask.width as i64, mask.height as i64);
    let background =
        |x: i64, y: i64| x >= 0 && y >= 0 && x < w && y < h && !mask.get(x as u32, y as u32);
    true_pixels(contour)
        .into_iter()
        .map(|(x, y)| {
            let (xi, yi) = (x as i64, y as i64);
            let mut p = [x as f32 + 0.5, y as f32 + 0.5];
            for (dx, dy) in [(-1i64, 0i64), (1, 0), (0, -1), (0, 1)] {
                if background(xi + dx, yi + dy) {
                    p[0] += step * dx as f32;
                    p[1] += step * dy as f32;
                }
            }
            p
        })
        .collect()
}

struct CacheInner {
    map: HashMap<(usize, usize), Arc<GtView>>,
    order: VecDeque<(usize, usize)>,
    bytes: usize,
}

/// Lazy, memory-bounded cache of [`GtView`]s (least recently inserted evicted first).
pub struct GtCache {
    inner: Mutex<CacheInner>,
    budget: usize,
}

impl GtCache {
    /// A cache holding at most `budget_bytes`.
    pub fn new(budget_bytes: usize) -> Self {
        GtCache {
            inner: Mutex::new(CacheInner {
                map: HashMap::new(),
                order: VecDeque::new(),
                bytes: 0,
            }),
            budget: budget_bytes,
        }
    }

    /// The view `(camera, frame)`, computing it with `make` when absent.
    pub fn get(
        &self,
        key: (usize, usize),
        make: impl FnOnce() -> Result<GtView, DataError>,
    ) -> Result<Arc<GtView>, DataError> {
        if let Some(v) = self.inner.lock().expect("cache lock").map.get(&key) {
            return Ok(v.clone());
        }
        let view = Arc::new(make()?);
        let mut inner = self.inner.lock().expect("cache lock");
        if !inner.map.contains_key(&key) {
            inner.bytes += view.bytes();
            inner.map.insert(key, view.clone());
            inner.order.push_back(key);
            while inner.bytes > self.budget && inner.order.len() > 1 {
                let old = inner.order.pop_front().expect("non-empty");
                if let Some(v) = inner.map.remove(&old) {
                    inner.bytes -= v.bytes();
                }
            }
        }
        Ok(view)
    }

    /// Bytes held.
    pub fn bytes(&self) -> usize {
        self.inner.lock().expect("cache lock").bytes
    }
}

/// Everything training reads from the capture and the run folder.
pub struct TrainData {
    /// The capture manifest.
    pub manifest: Manifest,
    /// All cameras.
    pub cameras: Vec<Camera>,
    /// The skeleton.
    pub skeleton: Skeleton,
    /// The capture's motion.
    pub motion: Motion,
    /// The canonical pose (the template's pose).
    pub canonical_pose: Vec<f64>,
    /// The networks' pose input: encoding and training-frame statistics.
    pub pose_input: PoseInput,
    /// The template mesh (canonical pose, metres).
    pub template: Mesh,
    /// Where the template came from.
    pub template_path: PathBuf,
    /// The rig (initial weights, sets, geodesics).
    pub rig: RigOutput,
    /// The network's output joints (skeleton indices): the rig's skinning joints plus any
    /// joint the initial weights use, sorted.
    pub skin_joints: Vec<usize>,
    /// Initial weights over `skin_joints`, `[N · J_s]`.
    pub initial: Vec<f32>,
    /// Training frames.
    pub train: Vec<FramePose>,
    /// Test frames (may be empty).
    pub test: Vec<FramePose>,
    /// The canonical frame, placed in every batch (`anchor_canonical`): the frame whose
    /// pose needs no skinning, so the silhouettes there pin the template's shape.
    pub anchor: Option<FramePose>,
    /// Ground-truth view cache.
    pub cache: GtCache,
    /// Erosion radius used for the cached inside masks.
    pub erode_radius: f32,
    /// Where the cached views' silhouette targets sit.
    pub silhouette_target: SilhouetteTarget,
    /// Their inset inside the mask's edge, pixels (`mask_edge` and `outline`).
    pub silhouette_inset: f32,
}

/// Carries a capture's per-frame ground truth onto another mesh of the same surface (the
/// oracle term): each template vertex is tied to its closest point on the true template,
/// and follows that point's triangle in every truth frame.
struct TruthCarrier {
    /// Per template vertex: the true template's triangle corners and their weights.
    ties: Vec<([u32; 3], [f32; 3])>,
    /// Vertices of the true template (each frame's truth must have as many).
    vertices: usize,
}

impl TruthCarrier {
    fn new(manifest: &Manifest, template: &Mesh) -> Result<Self, DataError> {
        let path = manifest.truth_template_path();
        let truth = read_mesh(&path).map_err(|e| {
            DataError::File(format!(
                "{e} (the oracle term, weights.oracle, needs the capture's true template)"
            ))
        })?;
        let bvh = vinecs_geometry::TriangleBvh::new(&truth.positions, &truth.triangles);
        let mut ties = Vec::with_capacity(template.vertex_count());
        for (v, c) in bvh
            .closest_points(&template.positions)
            .into_iter()
            .enumerate()
        {
            let c = c.ok_or_else(|| {
                DataError::Invalid(format!(
                    "{}: no closest point for template vertex {v} (an empty or non-finite mesh)",
                    path.display()
                ))
            })?;
            ties.push((truth.triangles[c.triangle as usize], c.barycentric));
        }
        Ok(TruthCarrier {
            ties,
            vertices: truth.vertex_count(),
        })
    }

    /// The truth of capture frame `frame` at the template's vertices, `[N, 3]` rows.
    fn frame(&self, manifest: &Manifest, frame: usize) -> Result<Vec<f32>, DataError> {
        let path = manifest.truth_file(frame).ok_or_else(|| {
            DataError::Invalid(format!(
                "{}: the oracle term (weights.oracle) needs the ground truth of every training \
                 frame, and frame {frame} has none",
                manifest.path.display()
            ))
        })?;
        let mesh = read_mesh(&path)?;
        if mesh.vertex_count() != self.vertices {
            return Err(DataError::Invalid(format!(
                "{}: {} vertices, but the true template has {}",
                path.display(),
                mesh.vertex_count(),
                self.vertices
            )));
        }
        let mut out = Vec::with_capacity(self.ties.len() * 3);
        for (corners, w) in &self.ties {
            for k in 0..3 {
                out.push(
                    (0..3)
                        .map(|c| w[c] * mesh.positions[corners[c] as usize][k])
                        .sum::<f32>(),
                );
            }
        }
        Ok(out)
    }
}

/// Skinning transforms of `joints` as `[J_s, 3, 4]` rows.
pub fn joint_rows(
    skeleton: &Skeleton,
    pose: &[f64],
    canonical: &[f64],
    joints: &[usize],
) -> Result<Vec<f32>, DataError> {
    let all = skeleton
        .skinning_transforms(pose, canonical)
        .map_err(|e| DataError::Invalid(e.to_string()))?;
    let picked: Vec<_> = joints.iter().map(|&j| all[j]).collect();
    Ok(crate::ops::transforms_to_rows(&picked))
}

/// The standardized pose input of `pose` as f32.
pub fn features(
    input: &PoseInput,
    skeleton: &Skeleton,
    pose: &[f64],
) -> Result<Vec<f32>, DataError> {
    Ok(input
        .features(skeleton, pose)
        .map_err(|e| DataError::Invalid(e.to_string()))?
        .iter()
        .map(|&v| v as f32)
        .collect())
}

/// The network joints of a rig: skinning joints ∪ joints with initial weight, sorted.
pub fn network_joints(rig: &RigOutput) -> Vec<usize> {
    let mut j: Vec<usize> = rig.meta.skinning_joints.clone();
    for v in 0..rig.weights.vertex_count() {
        let (js, ws) = rig.weights.influences(v);
        for (&k, &w) in js.iter().zip(ws) {
            if w > 0.0 {
                j.push(k as usize);
            }
        }
    }
    j.sort_unstable();
    j.dedup();
    j
}

/// Dense initial weights `[N · J_s]` over `joints`.
pub fn dense_over(weights: &SkinWeights, joints: &[usize]) -> Vec<f32> {
    let col: HashMap<usize, usize> = joints.iter().enumerate().map(|(c, &j)| (j, c)).collect();
    let n = weights.vertex_count();
    let mut out = vec![0.0f32; n * joints.len()];
    for v in 0..n {
        let (js, ws) = weights.influences(v);
        for (&k, &w) in js.iter().zip(ws) {
            if let Some(&c) = col.get(&(k as usize)) {
                out[v * joints.len() + c] += w;
            }
        }
    }
    out
}

fn read_mesh(path: &Path) -> Result<Mesh, DataError> {
    vinecs_geometry::read_mesh(path).map_err(file_err)
}

impl TrainData {
    /// Loads the capture (`capture` dir or manifest), the rig from `<run>/rig/`, and the
    /// template `template` (which must be the rig's mesh).
    pub fn load(
        capture: &Path,
        run: &Path,
        template: &Path,
        config: &crate::config::TrainConfig,
    ) -> Result<Self, DataError> {
        let (cache_mib, erode_radius) = (config.cache_mib, config.erode_radius);
        let manifest = Manifest::read(capture).map_err(file_err)?;
        let cameras =
            vinecs_capture::calibration::read_cameras(&manifest.cameras).map_err(file_err)?;
        let (skeleton, motion) =
            vinecs_skeleton::read_skeleton_and_motion(&manifest.skeleton, &manifest.motion)
                .map_err(file_err)?;
        let rig = RigOutput::read(run).map_err(file_err)?;
        let mesh = read_mesh(template)?;
        if mesh.vertex_count() != rig.weights.vertex_count() {
            return Err(DataError::Invalid(format!(
                "{}: {} vertices but the rig in {} has {}; re-run `vinecs rig` for this template",
                template.display(),
                mesh.vertex_count(),
                RigOutput::dir(run).display(),
                rig.weights.vertex_count()
            )));
        }
        let canonical_pose = rig.meta.canonical_pose.clone();
        let skin_joints = network_joints(&rig);
        let initial = dense_over(&rig.weights, &skin_joints);
        let pose_of = |f: usize| -> Result<&[f64], DataError> {
            motion.get(f).ok_or_else(|| {
                DataError::Invalid(format!(
                    "{}: frame {f} is beyond the motion's {} frames",
                    manifest.motion.display(),
                    motion.len()
                ))
            })
        };
        let train_poses = manifest
            .train
            .frames()
            .map(pose_of)
            .collect::<Result<Vec<_>, _>>()?;
        use crate::config::PoseStandardization as S;
        // The pose scale divides the features below; the config's own check bounds it.
        config.validate().map_err(DataError::Invalid)?;
        let mut pose_input = match config.standardize_pose {
            S::None => PoseInput::plain(&skeleton, config.pose_encoding),
            s => PoseInput::fit(
                &skeleton,
                config.pose_encoding,
                train_poses,
                s == S::PerFeature,
            )
            .map_err(|e| DataError::Invalid(format!("{}: {e}", manifest.motion.display())))?,
        };
        for s in &mut pose_input.scale {
            *s /= config.pose_scale as f64;
        }
        let plain = PoseInput::plain(&skeleton, config.pose_encoding);
        let oracle = if config.weights.oracle > 0.0 {
            Some(TruthCarrier::new(&manifest, &mesh)?)
        } else {
            None
        };
        // Only the frames batches draw (training frames, the anchor) need the truth.
        let frame_pose = |f: usize, trains: bool| -> Result<FramePose, DataError> {
            let pose = pose_of(f)?.to_vec();
            Ok(FramePose {
                frame: f,
                features: features(&pose_input, &skeleton, &pose)?,
                raw_features: features(&plain, &skeleton, &pose)?,
                transforms: joint_rows(&skeleton, &pose, &canonical_pose, &skin_joints)?,
                truth: match &oracle {
                    Some(o) if trains => o.frame(&manifest, f)?,
                    _ => Vec::new(),
                },
                pose,
            })
        };
        let train = manifest
            .train
            .frames()
            .map(|f| frame_pose(f, true))
            .collect::<Result<Vec<_>, _>>()?;
        if train.is_empty() {
            return Err(DataError::Invalid(format!(
                "{}: no training frames",
                manifest.path.display()
            )));
        }
        let test = match &manifest.test {
            Some(r) => r
                .frames()
                .map(|f| frame_pose(f, false))
                .collect::<Result<Vec<_>, _>>()?,
            None => Vec::new(),
        };
        let anchor = if config.anchor_canonical {
            Some(frame_pose(manifest.canonical_frame, true)?)
        } else {
            None
        };
        Ok(TrainData {
            manifest,
            cameras,
            skeleton,
            motion,
            canonical_pose,
            pose_input,
            template: mesh,
            template_path: template.to_path_buf(),
            rig,
            skin_joints,
            initial,
            train,
            test,
            anchor,
            cache: GtCache::new(cache_mib << 20),
            erode_radius,
            silhouette_target: config.silhouette_target,
            silhouette_inset: config.silhouette_inset,
        })
    }

    /// The ground-truth view of camera `camera` at capture frame `frame`.
    pub fn gt_view(&self, camera: usize, frame: usize) -> Result<Arc<GtView>, DataError> {
        self.cache.get((camera, frame), || {
            let name = &self.cameras[camera].name;
            let m = &self.manifest;
            let coverage = read_coverage(&m.frame_path(&m.masks, name, frame)).map_err(file_err)?;
            let rgb = read_rgb(&m.frame_path(&m.images, name, frame)).map_err(file_err)?;
            if coverage.width != rgb.width || coverage.height != rgb.height {
                return Err(DataError::Invalid(format!(
                    "camera {name} frame {frame}: mask and image sizes differ"
                )));
            }
            Ok(GtView::from_coverage(
                &coverage,
                &rgb,
                self.erode_radius,
                self.silhouette_target,
                self.silhouette_inset,
            ))
        })
    }

    /// Network joint count `J_s`.
    pub fn joints(&self) -> usize {
        self.skin_joints.len()
    }
}

/// What one rasterized image contributes to a step's losses.
#[derive(Clone, Debug, Default)]
pub struct ImageTargets {
    /// Boundary vertices of the model in this image.
    pub boundary: Vec<u32>,
    /// `(vertex, contour pixel)` matches.
    pub matches: Vec<(u32, [f32; 2])>,
    /// Rendering samples: `(pixel centre, front triangle vertex ids)`.
    pub samples: Vec<([f32; 2], [u32; 3])>,
    /// Captured colours of the samples.
    pub colours: Vec<[f32; 3]>,
}

/// Covered pixels of `raster` inside `inside` (row-major mask of the same size), as
/// `(pixel centre, triangle vertex ids)`: the adapter from a rasterization to rendering
/// samples. At most `max` samples, chosen with `rng` when there are more.
pub fn covered_samples(
    raster: &Rasterization,
    triangles: &[[u32; 3]],
    inside: Option<&[bool]>,
    max: usize,
    rng: &mut SeededRng,
) -> Vec<(usize, [f32; 2], [u32; 3])> {
    let w = raster.width as usize;
    let mut all: Vec<(usize, [f32; 2], [u32; 3])> = raster
        .triangle
        .iter()
        .enumerate()
        .filter(|(i, t)| **t != NO_TRIANGLE && inside.is_none_or(|m| m[*i]))
        .map(|(i, &t)| {
            (
                i,
                [(i % w) as f32 + 0.5, (i / w) as f32 + 0.5],
                triangles[t as usize],
            )
        })
        .collect();
    if all.len() > max {
        // Partial Fisher–Yates: the first `max` entries are a uniform sample.
        for k in 0..max {
            let r = k + (rng.next_u64() % (all.len() - k) as u64) as usize;
            all.swap(k, r);
        }
        all.truncate(max);
        all.sort_unstable_by_key(|s| s.0);
    }
    all
}

/// The smallest height of a triangle given by its projected corners (pixels): twice its
/// area over its longest edge; 0 for a degenerate one.
pub fn smallest_height(corners: [[f32; 2]; 3]) -> f32 {
    let [a, b, c] = corners;
    let edge = |p: [f32; 2], q: [f32; 2]| (p[0] - q[0]).hypot(p[1] - q[1]);
    let longest = edge(a, b).max(edge(b, c)).max(edge(c, a));
    let doubled_area = ((b[0] - a[0]) * (c[1] - a[1]) - (b[1] - a[1]) * (c[0] - a[0])).abs();
    if longest > 0.0 {
        doubled_area / longest
    } else {
        0.0
    }
}

/// Builds one image's targets: rasterize the posed mesh in `camera`, boundary vertices,
/// contour matches (up to `contour_max` GT contour pixels, sampled with `rng`) and rendering
/// samples (up to `pixel_max` covered pixels inside the eroded GT mask, less those on
/// triangles under `min_height` pixels high, [`smallest_height`]).
#[allow(clippy::too_many_arguments)]
pub fn image_targets(
    camera: &Camera,
    positions: &[[f32; 3]],
    triangles: &[[u32; 3]],
    gt: &GtView,
    contour_max: usize,
    match_radius: f32,
    pixel_max: usize,
    min_height: f32,
    rendering: bool,
    rng: &mut SeededRng,
) -> ImageTargets {
    let raster = rasterize(camera, positions, triangles);
    let boundary = match gt.target {
        SilhouetteTarget::Outline => outline_vertices(&raster, camera, positions, triangles),
        _ => boundary_vertices(&raster, camera, positions, triangles),
    };
    let uv: Vec<[f32; 2]> = positions
        .iter()
        .map(|p| {
            let q = camera.project(glam::DVec3::new(p[0] as f64, p[1] as f64, p[2] as f64));
            [q.x as f32, q.y as f32]
        })
        .collect();
    let mut contour_px: Vec<[f32; 2]> = gt.contour.clone();
    if contour_px.len() > contour_max {
        for k in 0..contour_max {
            let r = k + (rng.next_u64() % (contour_px.len() - k) as u64) as usize;
            contour_px.swap(k, r);
        }
        contour_px.truncate(contour_max);
    }
    let mut m = Vec::new();
    match_contour_pixels(0, &uv, &boundary, &contour_px, match_radius, &mut m);
    let mut out = ImageTargets {
        boundary,
        matches: m.into_iter().map(|(_, v, p)| (v, p)).collect(),
        ..Default::default()
    };
    if rendering {
        for (i, c, t) in covered_samples(&raster, triangles, Some(&gt.inside), pixel_max, rng) {
            // Dropped after the draw, so an image without slivers samples as without the bound.
            if min_height > 0.0 && smallest_height(t.map(|k| uv[k as usize])) < min_height {
                continue;
            }
            out.samples.push((c, t));
            out.colours.push(gt.rgb[i].map(|v| v as f32 / 255.0));
        }
    }
    out
}

/// Joins per-image targets (image index = position in `images`) into the model's inputs:
/// silhouette targets (with each image's distance map) and rendering samples + colours.
pub fn assemble(
    images: &[ImageTargets],
    gts: &[Arc<GtView>],
) -> (SilhouetteTargets, PixelSamples, Vec<[f32; 3]>) {
    let mut sil = SilhouetteTargets {
        width: gts.first().map_or(0, |g| g.width as usize),
        height: gts.first().map_or(0, |g| g.height as usize),
        ..Default::default()
    };
    let mut samples = PixelSamples::default();
    let mut colours = Vec::new();
    for (i, (t, g)) in images.iter().zip(gts).enumerate() {
        sil.distance.push(g.distance.clone());
        sil.boundary
            .extend(t.boundary.iter().map(|&v| (i as u32, v)));
        sil.contour_matches
            .extend(t.matches.iter().map(|&(v, p)| (i as u32, v, p)));
        for &(c, tri) in &t.samples {
            samples.image.push(i as u32);
            samples.centre.push(c);
            samples.triangle.push(tri);
        }
        colours.extend_from_slice(&t.colours);
    }
    (sil, samples, colours)
}

/// Area-weighted vertex normals of `positions` over `triangles`.
pub fn vertex_normals(positions: &[[f32; 3]], triangles: &[[u32; 3]]) -> Vec<[f32; 3]> {
    let mut n = vec![glam::Vec3::ZERO; positions.len()];
    for t in triangles {
        let p = t.map(|i| glam::Vec3::from(positions[i as usize]));
        let f = (p[1] - p[0]).cross(p[2] - p[0]);
        for &i in t {
            n[i as usize] += f;
        }
    }
    n.iter()
        .map(|v| v.try_normalize().unwrap_or(glam::Vec3::Y).to_array())
        .collect()
}
