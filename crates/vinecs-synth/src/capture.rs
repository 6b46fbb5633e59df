//! The synthetic capture generator: motions, ground-truth deformation, camera rig,
//! rendering, noise, and the capture folder on disk (manifest format plus `gt/`).

use crate::SynthCharacter;
use crate::deform::{CorrectiveOptions, Deformation, Deformer, Difference, difference};
use crate::motion::{MotionOptions, jitter_motion, random_motion, read_motion_for};
use crate::noise::{NoiseOptions, Rng, add_image_noise, mask_noise};
use crate::render::{
    Albedo, BackgroundKind, Lighting, ShadowMap, render_view, textured_background,
};
use crate::rig_cameras::RigOptions;
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};
use vinecs_capture::image::{Image, RgbImage, write_coverage, write_labels, write_mask, write_rgb};
use vinecs_capture::{Camera, Manifest};
use vinecs_geometry::io::write_atomic;
use vinecs_geometry::normals::vertex_normals;
use vinecs_geometry::{FileError, Mesh, PlyFormat, write_ply};
use vinecs_raster::coverage;
use vinecs_skeleton::Motion;
use vinecs_skeleton::skeletool::{Skin, bone_joint, write_motion, write_skeleton, write_skin};

/// Errors of the generator.
#[derive(Debug, thiserror::Error)]
pub enum SynthError {
    #[error(transparent)]
    File(#[from] FileError),
    #[error("{path}: {source}")]
    Io {
        path: PathBuf,
        #[source]
        source: std::io::Error,
    },
    #[error("{0}")]
    Invalid(String),
}

fn io_err(path: &Path) -> impl FnOnce(std::io::Error) -> SynthError + '_ {
    move |source| SynthError::Io {
        path: path.to_path_buf(),
        source,
    }
}

/// Where a motion comes from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum MotionSpec {
    /// A procedural smooth random walk of `frames` frames.
    Random {
        frames: usize,
        options: MotionOptions,
    },
    /// Frames `start..end` of a `.motion` / `.bvh` file on the character's skeleton, every
    /// `stride`-th one (1: all).
    File {
        path: PathBuf,
        start: usize,
        end: usize,
        #[serde(default = "one")]
        stride: usize,
    },
    /// A BVH clip retargeted onto the character's skeleton
    /// ([`vinecs_skeleton::retarget`]): `frames` frames spread evenly over the fraction
    /// `from..to` of the clip, the root recentred on the first of them and its horizontal
    /// travel bounded by `max_travel` metres (keeps the auto-framed rig close).
    Clip {
        path: PathBuf,
        from: f64,
        to: f64,
        frames: usize,
        max_travel: Option<f64>,
    },
}

fn one() -> usize {
    1
}

impl MotionSpec {
    /// Number of frames this spec yields.
    pub fn frames(&self) -> usize {
        match self {
            MotionSpec::Random { frames, .. } => *frames,
            MotionSpec::File {
                start, end, stride, ..
            } => end.saturating_sub(*start).div_ceil((*stride).max(1)),
            MotionSpec::Clip { frames, .. } => *frames,
        }
    }

    /// Changes the number of frames (a file range keeps its start; a random motion is
    /// generated at least that long, and its first frames stay the same).
    pub fn set_frames(&mut self, n: usize) {
        match self {
            MotionSpec::Random { frames, options } => {
                *frames = n;
                options.frames = options.frames.max(n);
            }
            MotionSpec::File {
                start, end, stride, ..
            } => *end = *start + n * (*stride).max(1),
            MotionSpec::Clip { frames, .. } => *frames = n,
        }
    }

    /// The clip frames a [`MotionSpec::Clip`] takes for a clip of `clip_frames` frames
    /// (the training part leaves frame 0 to the canonical pose); empty for other specs.
    pub fn clip_frames(&self, clip_frames: usize, train: bool) -> Vec<usize> {
        match self {
            MotionSpec::Clip {
                from, to, frames, ..
            } => {
                let n = if train {
                    frames.saturating_sub(1)
                } else {
                    *frames
                };
                vinecs_skeleton::retarget::clip_part(clip_frames, *from, *to, n)
            }
            _ => Vec::new(),
        }
    }
}

/// Everything that decides a capture, besides the character.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SynthOptions {
    /// The preset the options started from (recorded in `gt/synth.json`).
    pub preset: String,
    /// Capture name in the manifest.
    pub name: String,
    pub seed: u64,
    pub rig: RigOptions,
    /// Training motion. Frame 0 of the capture is always the canonical pose: a random
    /// motion eases in from it, a file motion gets it prepended.
    pub train: MotionSpec,
    pub test: MotionSpec,
    pub deformation: Deformation,
    pub correctives: CorrectiveOptions,
    pub noise: NoiseOptions,
    pub lighting: Lighting,
    pub background: BackgroundKind,
    /// Write label images for every frame (else only for the canonical frame).
    pub labels_all_frames: bool,
    /// Write the skeleton and motion as one BVH file (`motion.bvh`, centimetres and
    /// degrees, as mocap exports are) instead of Skeletool `.skeleton` + `.motion`.
    #[serde(default)]
    pub bvh: bool,
    /// Samples per pixel side behind each mask pixel's coverage (an anti-aliased mask, as
    /// a matting step gives): 4 writes grey levels from 4×4 samples, 1 binary masks.
    /// Masks with boundary noise stay binary. Records written before it read as 1.
    #[serde(default = "binary_masks")]
    pub mask_coverage: u32,
}

fn binary_masks() -> u32 {
    1
}

/// What a generated capture measured, also written to `gt/synth.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct SynthReport {
    pub options: SynthOptions,
    pub views: usize,
    pub train_frames: usize,
    pub test_frames: usize,
    pub vertices: usize,
    pub triangles: usize,
    /// Limbs the correctives act on: (proximal, joint, child) joint names.
    pub limbs: Vec<[String; 3]>,
    pub has_skirt: bool,
    /// The capture's GT deformation vs plain LBS with the GT weights, over the test frames.
    pub lbs_vs_gt: Difference,
    /// Every deformation mode vs plain LBS, over the test frames.
    pub modes_vs_lbs: BTreeMap<String, Difference>,
    /// The mask noise radius per camera (rows) and frame (columns), pixels; empty without noise.
    pub mask_radii: Vec<Vec<f32>>,
}

/// The two motions of a capture: `truth` drives the images and GT meshes; `written`
/// (with pose jitter) goes into `motion.motion`.
pub struct Motions {
    pub truth: Motion,
    pub written: Motion,
    pub train_frames: usize,
}

fn derived_seed(seed: u64, what: u64) -> u64 {
    Rng::stream(seed, &[what]).next_u64()
}

/// Builds the train + test motion of a capture.
pub fn build_motions(
    character: &SynthCharacter,
    options: &SynthOptions,
) -> Result<Motions, SynthError> {
    let sk = &character.skeleton;
    let canon = &character.canonical_pose;
    let make = |spec: &MotionSpec, which: u64, train: bool| -> Result<Motion, SynthError> {
        Ok(match spec {
            MotionSpec::Random {
                frames,
                options: mo,
            } => {
                let mut mo = mo.clone();
                if !train {
                    mo.ease_in = 0;
                } else if mo.ease_in == 0 {
                    mo.ease_in = 1;
                }
                random_motion(sk, canon, &mo, derived_seed(options.seed, which)).truncated(*frames)
            }
            MotionSpec::File {
                path,
                start,
                end,
                stride,
            } => {
                let m = read_motion_for(sk, path, Some(*start..*end))?;
                if !train && *stride <= 1 {
                    return Ok(m);
                }
                let mut out = Motion::new(m.dof_count);
                if train {
                    out.push(0, canon);
                }
                for f in (0..m.len()).step_by((*stride).max(1)) {
                    out.push(0, m.frame(f));
                }
                out
            }
            MotionSpec::Clip {
                path, max_travel, ..
            } => {
                let bvh = vinecs_skeleton::bvh::read_bvh(path).map_err(|e| {
                    SynthError::Invalid(format!(
                        "the motion clip {} is not readable ({e}); the real-motion presets read it from the shared data folder (--data, $VINECS_TEST_DATA or ../shared/data)",
                        path.display()
                    ))
                })?;
                let options = vinecs_skeleton::retarget::RetargetOptions {
                    frames: Some(spec.clip_frames(bvh.frame_count, train)),
                    recentre: true,
                    max_horizontal_travel: *max_travel,
                    ..Default::default()
                };
                let r = vinecs_skeleton::retarget::retarget_bvh(&bvh, path, sk, canon, &options)
                    .map_err(|e| SynthError::Invalid(e.to_string()))?;
                let mut out = Motion::new(sk.dofs.len());
                if train {
                    out.push(0, canon);
                }
                for f in 0..r.motion.len() {
                    out.push(0, r.motion.frame(f));
                }
                out
            }
        })
    };
    let train = make(&options.train, 1, true)?;
    let test = make(&options.test, 2, false)?;
    if train.is_empty() {
        return Err(SynthError::Invalid(
            "the training motion has no frames".into(),
        ));
    }
    let mut truth = Motion::new(sk.dofs.len());
    truth.frame_time = Some(1.0 / 25.0);
    for m in [&train, &test] {
        for f in 0..m.len() {
            truth.push(truth.len() as i64, m.frame(f));
        }
    }
    let written = jitter_motion(
        sk,
        &truth,
        options.noise.pose_sigma,
        Some(0),
        derived_seed(options.seed, 3),
    );
    Ok(Motions {
        truth,
        written,
        train_frames: train.len(),
    })
}

trait Truncate {
    fn truncated(self, n: usize) -> Self;
}

impl Truncate for Motion {
    fn truncated(mut self, n: usize) -> Self {
        let n = n.min(self.len());
        self.values.truncate(n * self.dof_count);
        self.frame_ids.truncate(n);
        self
    }
}

/// Names of bones for a Skeletool skin: for every joint the weights use, the name that
/// [`bone_joint`] maps back onto it.
fn skin_bones(character: &SynthCharacter) -> Result<Skin, SynthError> {
    let sk = &character.skeleton;
    let mut used: Vec<u32> = character.weights.joints().to_vec();
    used.sort_unstable();
    used.dedup();
    let mut bone_names = Vec::new();
    let mut bone_joints = Vec::new();
    for j in used {
        let j = j as usize;
        let name = &sk.joints[j].name;
        let bone = name.split('_').next().unwrap_or(name).to_string();
        if bone_joint(sk, &bone) != Some(j) {
            return Err(SynthError::Invalid(format!(
                "joint `{name}` carries skinning weight but no Skeletool bone name maps onto it (bone `{bone}` maps to another joint)"
            )));
        }
        bone_names.push(bone);
        bone_joints.push(j);
    }
    Ok(Skin {
        bone_names,
        bone_joints,
        weights: character.weights.clone(),
    })
}

/// Cameras that keep every vertex of every frame in view: framed on the vertices of all
/// frames (strided to at most ~100k points; the rig's margin absorbs the stride).
pub fn frame_cameras(options: &RigOptions, posed: &[Vec<[f32; 3]>]) -> Vec<Camera> {
    let total: usize = posed.iter().map(Vec::len).sum();
    let stride = total.div_ceil(100_000).max(1);
    let points: Vec<glam::DVec3> = posed
        .iter()
        .flatten()
        .step_by(stride)
        .map(|p| glam::DVec3::from(p.map(f64::from)))
        .collect();
    crate::rig_cameras::rig_cameras_for_points(options, &points)
}

/// Ground-truth meshes for every frame of a motion.
pub fn pose_all(deformer: &Deformer, motion: &Motion) -> Vec<Vec<[f32; 3]>> {
    (0..motion.len())
        .into_par_iter()
        .map(|f| deformer.pose(motion.frame(f)))
        .collect()
}

fn limb_names(character: &SynthCharacter, deformer: &Deformer) -> Vec<[String; 3]> {
    let n = |j: usize| character.skeleton.joints[j].name.clone();
    deformer
        .limbs()
        .iter()
        .map(|l| [n(l.proximal), n(l.joint), n(l.child)])
        .collect()
}

/// Each mode vs plain LBS over the given frames of `motion`.
pub fn mode_differences(
    character: &SynthCharacter,
    correctives: &CorrectiveOptions,
    motion: &Motion,
    frames: std::ops::Range<usize>,
) -> BTreeMap<String, Difference> {
    let lbs_deformer = Deformer::new(character, Deformation::Lbs, correctives.clone());
    let lbs: Vec<Vec<[f32; 3]>> = frames
        .clone()
        .map(|f| lbs_deformer.lbs(motion.frame(f)))
        .collect();
    Deformation::ALL
        .into_iter()
        .map(|mode| {
            let d = Deformer::new(character, mode, correctives.clone());
            let gt: Vec<Vec<[f32; 3]>> = frames
                .clone()
                .into_par_iter()
                .map(|f| d.pose(motion.frame(f)))
                .collect();
            (mode.name().to_string(), difference(&gt, &lbs))
        })
        .collect()
}

fn manifest_text(name: &str, train: usize, total: usize, bvh: bool) -> String {
    let quote = |s: &str| serde_json::to_string(s).unwrap_or_else(|_| "\"synthetic\"".into());
    let (skeleton, motion) = if bvh {
        ("motion.bvh", "motion.bvh")
    } else {
        ("skeleton.skeleton", "motion.motion")
    };
    let mut t = format!(
        "format = \"vinecs-capture\"\nversion = 1\nname = {}\ncameras = \"cameras.json\"\nskeleton = \"{skeleton}\"\nmotion = \"{motion}\"\nimages = \"images/{{camera}}/{{frame:04}}.png\"\nmasks = \"masks/{{camera}}/{{frame:04}}.png\"\nlabels = \"labels/{{camera}}/{{frame:04}}.png\"\ncanonical_frame = 0\n\n[frames]\ntrain = \"0..{train}\"\n",
        quote(name)
    );
    if total > train {
        t += &format!("test = \"{train}..{total}\"\n");
    }
    t
}

/// Progress callback: `(done, total)` render jobs (one per camera and frame).
pub type Progress<'a> = &'a (dyn Fn(usize, usize) + Sync);

/// Generates a capture of `character` into `out`.
///
/// Everything is written into `<out>.partial` first, then `out` (when it exists and
/// holds a previous capture, or is empty) is removed and the partial folder renamed
/// onto it, so `out` is either the old or the complete new capture. A non-empty `out`
/// that is not a capture is refused. Deterministic in `options.seed`.
pub fn generate(
    character: &SynthCharacter,
    options: &SynthOptions,
    out: &Path,
    progress: Progress,
) -> Result<SynthReport, SynthError> {
    character
        .mesh
        .validate()
        .map_err(|m| SynthError::Invalid(format!("character mesh: {m}")))?;
    if character.weights.vertex_count() != character.mesh.vertex_count() {
        return Err(SynthError::Invalid(format!(
            "{} weight rows for {} vertices",
            character.weights.vertex_count(),
            character.mesh.vertex_count()
        )));
    }
    if character.canonical_pose.len() != character.skeleton.dofs.len() {
        return Err(SynthError::Invalid(
            "canonical pose length differs from the DOF count".into(),
        ));
    }
    if out.exists() && !is_replaceable(out) {
        return Err(SynthError::Invalid(format!(
            "{} exists and is not a capture written by vinecs synth; refusing to replace it",
            out.display()
        )));
    }
    let motions = build_motions(character, options)?;
    let total = motions.truth.len();
    let train_frames = motions.train_frames;
    let deformer = Deformer::new(character, options.deformation, options.correctives.clone());
    let posed = pose_all(&deformer, &motions.truth);
    let cameras = frame_cameras(&options.rig, &posed);

    // Ground-truth vs LBS figures on the test frames (train frames when there is no test).
    let eval = if total > train_frames {
        train_frames..total
    } else {
        0..total
    };
    let lbs: Vec<Vec<[f32; 3]>> = eval
        .clone()
        .map(|f| deformer.lbs(motions.truth.frame(f)))
        .collect();
    let lbs_vs_gt = difference(&posed[eval.clone()], &lbs);
    let modes_vs_lbs = mode_differences(character, &options.correctives, &motions.truth, eval);

    let partial = partial_path(out);
    if partial.exists() {
        std::fs::remove_dir_all(&partial).map_err(io_err(&partial))?;
    }
    std::fs::create_dir_all(&partial).map_err(io_err(&partial))?;

    // Static files.
    let manifest_path = partial.join("capture.toml");
    let manifest = Manifest::parse(
        &manifest_text(&options.name, train_frames, total, options.bvh),
        &manifest_path,
    )?;
    vinecs_capture::calibration::write_cameras_json(&partial.join("cameras.json"), &cameras)?;
    if options.bvh {
        let bvh = vinecs_skeleton::bvh::BvhFile::from_skeleton(
            &character.skeleton,
            &motions.written,
            100.0,
        )
        .map_err(|e| SynthError::Invalid(format!("the character's skeleton as BVH: {e}")))?;
        vinecs_skeleton::bvh::write_bvh(&partial.join("motion.bvh"), &bvh)?;
    } else {
        write_skeleton(&partial.join("skeleton.skeleton"), &character.skeleton)?;
        write_motion(&partial.join("motion.motion"), &motions.written)?;
    }
    let gt = partial.join("gt");
    let mut template = character.mesh.clone();
    template.normals = None;
    template.texture = character
        .texture
        .as_ref()
        .map(|_| PathBuf::from("texture.png"));
    write_ply(
        &gt.join("template.ply"),
        &template,
        PlyFormat::BinaryLittleEndian,
    )?;
    if let Some(tex) = &character.texture {
        write_rgb(&gt.join("texture.png"), tex)?;
    }
    write_skin(&gt.join("weights.skin"), &skin_bones(character)?)?;
    let labels_text: String = character.labels.iter().map(|l| format!("{l}\n")).collect();
    write_atomic(&gt.join("labels.txt"), |w| {
        w.write_all(labels_text.as_bytes())
    })?;
    (train_frames..total)
        .into_par_iter()
        .try_for_each(|f| -> Result<(), SynthError> {
            let mut m = Mesh::new(posed[f].clone(), character.mesh.triangles.clone());
            m.colors = character.mesh.colors.clone();
            write_ply(
                &gt.join("test").join(format!("frame_{f:04}.ply")),
                &m,
                PlyFormat::BinaryLittleEndian,
            )?;
            Ok(())
        })?;

    // Images, masks, labels.
    let backgrounds: Vec<RgbImage> = cameras
        .iter()
        .enumerate()
        .map(|(c, cam)| match &options.background {
            BackgroundKind::Color(rgb) => Image::new(cam.width, cam.height, *rgb),
            BackgroundKind::Textured => textured_background(
                cam.width,
                cam.height,
                derived_seed(options.seed, 100 + c as u64),
            ),
        })
        .collect();
    let albedo = match (
        &character.texture,
        &character.mesh.uvs,
        &character.mesh.colors,
    ) {
        (Some(image), Some(uvs), _) => Albedo::Texture { image, uvs },
        (_, _, Some(colors)) => Albedo::Vertex(colors),
        _ => Albedo::Constant([0.7, 0.7, 0.7]),
    };
    let jobs = cameras.len() * total;
    let done = AtomicUsize::new(0);
    let radii: Vec<Vec<f32>> = (0..total)
        .into_par_iter()
        .map(|f| -> Result<Vec<f32>, SynthError> {
            let positions = &posed[f];
            let mut mesh = Mesh::new(positions.clone(), character.mesh.triangles.clone());
            let normals = vertex_normals(&mesh);
            mesh.normals = None;
            let shadows: Vec<Option<ShadowMap>> = options
                .lighting
                .lights
                .iter()
                .map(|l| {
                    options.lighting.shadows.then(|| {
                        ShadowMap::new(
                            l,
                            positions,
                            &character.mesh.triangles,
                            options.lighting.shadow_map_size,
                        )
                    })
                })
                .collect();
            cameras
                .par_iter()
                .enumerate()
                .map(|(c, cam)| -> Result<f32, SynthError> {
                    let view = render_view(
                        cam,
                        positions,
                        &character.mesh.triangles,
                        &normals,
                        albedo,
                        &character.labels,
                        &options.lighting,
                        &shadows,
                        &backgrounds[c],
                    );
                    let mut rng = Rng::stream(options.seed, &[7, c as u64, f as u64]);
                    let mut color = view.color;
                    add_image_noise(&mut color, options.noise.image_sigma, &mut rng);
                    let (mask, r) =
                        mask_noise(&view.raster.coverage(), options.noise.mask_radius, &mut rng);
                    write_rgb(&manifest.frame_path(&manifest.images, &cam.name, f), &color)?;
                    let mask_path = manifest.frame_path(&manifest.masks, &cam.name, f);
                    if options.mask_coverage > 1 && options.noise.mask_radius <= 0.0 {
                        let c = coverage(
                            cam,
                            positions,
                            &character.mesh.triangles,
                            options.mask_coverage,
                        );
                        write_coverage(&mask_path, &c)?;
                    } else {
                        write_mask(&mask_path, &mask)?;
                    }
                    if (options.labels_all_frames || f == 0)
                        && let Some(lp) = &manifest.labels
                    {
                        write_labels(&manifest.frame_path(lp, &cam.name, f), &view.labels)?;
                    }
                    let d = done.fetch_add(1, Ordering::Relaxed) + 1;
                    progress(d, jobs);
                    Ok(r)
                })
                .collect()
        })
        .collect::<Result<_, _>>()?;
    let mask_radii: Vec<Vec<f32>> = if options.noise.mask_radius > 0.0 {
        (0..cameras.len())
            .map(|c| radii.iter().map(|r| r[c]).collect())
            .collect()
    } else {
        Vec::new()
    };

    let report = SynthReport {
        options: options.clone(),
        views: cameras.len(),
        train_frames,
        test_frames: total - train_frames,
        vertices: character.mesh.vertex_count(),
        triangles: character.mesh.triangle_count(),
        limbs: limb_names(character, &deformer),
        has_skirt: character.skirt.is_some(),
        lbs_vs_gt,
        modes_vs_lbs,
        mask_radii,
    };
    let json =
        serde_json::to_string_pretty(&report).map_err(|e| SynthError::Invalid(e.to_string()))?;
    write_atomic(&gt.join("synth.json"), |w| w.write_all(json.as_bytes()))?;
    manifest.write()?;

    // Swap the finished capture in.
    if out.exists() {
        std::fs::remove_dir_all(out).map_err(io_err(out))?;
    }
    std::fs::rename(&partial, out).map_err(io_err(out))?;
    Ok(report)
}

/// `<out>.partial`, next to `out`.
pub fn partial_path(out: &Path) -> PathBuf {
    let name = out
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "capture".into());
    out.with_file_name(format!("{name}.partial"))
}

/// An existing path may be replaced when it is an empty folder or a previous capture
/// written by this generator (it has `gt/synth.json`).
fn is_replaceable(out: &Path) -> bool {
    if !out.is_dir() {
        return false;
    }
    out.join("gt").join("synth.json").is_file()
        || std::fs::read_dir(out)
            .map(|mut d| d.next().is_none())
            .unwrap_or(false)
}
