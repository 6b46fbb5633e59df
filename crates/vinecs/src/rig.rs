//! `vinecs rig`: initial bone-heat weights, parsing labels, regularizer sets and
//! geodesics for a template, written to `<run>/rig/` (docs/rig.md).

use crate::progress;
use anyhow::{Context, Result, bail};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vinecs_capture::Manifest;
use vinecs_capture::calibration::read_cameras;
use vinecs_capture::image::{read_labels, read_mask, read_rgb};
use vinecs_geometry::{Mesh, read_obj, read_ply};
use vinecs_rig::{
    BoneHeatOptions, BoneHeatVariant, LabelVoteOptions, RigMeta, RigOutput, VertexSets,
    bone_heat_detailed, bones_from_skeleton, default_skinning_joints, geodesic_distances,
    read_labels_txt, skin_label_image, vote_labels,
};
use vinecs_skeleton::Skeleton;
use vinecs_skeleton::skeletool::read_character;

/// Bone-heat formulation on the command line.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum Variant {
    /// Baran & Popović 2007.
    Pinocchio,
    /// Blender's automatic weights.
    Blender,
}

#[derive(clap::Args)]
pub struct Args {
    /// Capture folder or its capture.toml (skeleton, canonical pose, cameras, label images).
    #[arg(required_unless_present = "character")]
    capture: Option<PathBuf>,
    /// Rig a Skeletool `.character` directly (its mesh, mm → m; its skin's joints as skinning joints).
    #[arg(long, conflicts_with = "capture")]
    character: Option<PathBuf>,
    /// Run folder; the rig goes to `<run>/rig/`.
    #[arg(long)]
    run: PathBuf,
    /// Template mesh (PLY or OBJ, metres); default `<run>/template/mesh.ply`, then the capture's true template (`truth_template`, else `gt/template.ply`).
    #[arg(long)]
    template: Option<PathBuf>,
    /// Bone-heat variant.
    #[arg(long, value_enum, default_value_t = Variant::Pinocchio)]
    variant: Variant,
    /// Rigid-set threshold u: vertices whose largest initial weight exceeds it.
    #[arg(long, default_value_t = 0.95)]
    rigid_threshold: f32,
    /// Skinning joints by name, comma-separated (default: joints with a child at a non-zero offset).
    #[arg(long, value_delimiter = ',')]
    skinning_joints: Option<Vec<String>>,
    /// Per-vertex labels file (one LIP class id per line) instead of voting from images.
    #[arg(long)]
    labels: Option<PathBuf>,
}

fn read_mesh(path: &Path) -> Result<Mesh> {
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    Ok(match ext.as_str() {
        "obj" => read_obj(path)?,
        "ply" => read_ply(path)?,
        _ => bail!("{}: expected a .ply or .obj mesh", path.display()),
    })
}

struct Source {
    mesh: Mesh,
    template: PathBuf,
    skeleton: Skeleton,
    skeleton_path: PathBuf,
    pose: Vec<f64>,
    skinning: Vec<usize>,
    manifest: Option<Manifest>,
}

fn from_character(path: &Path, template: Option<&Path>) -> Result<Source> {
    let ch = read_character(path)?;
    let (mesh, template) = match template {
        Some(t) => (read_mesh(t)?, t.to_path_buf()),
        None => {
            let mut m = read_mesh(&ch.mesh_path)?;
            for p in &mut m.positions {
                *p = p.map(|c| c * 0.001);
            }
            (m, ch.mesh_path.clone())
        }
    };
    let mut skinning = ch.skin.bone_joints.clone();
    skinning.sort_unstable();
    skinning.dedup();
    Ok(Source {
        mesh,
        template,
        skeleton: ch.skeleton,
        skeleton_path: path.to_path_buf(),
        pose: ch.rest_pose,
        skinning,
        manifest: None,
    })
}

fn from_capture(path: &Path, run: &Path, template: Option<&Path>) -> Result<Source> {
    let manifest = Manifest::read(path)?;
    let candidates = [
        template.map(Path::to_path_buf),
        Some(run.join("template/mesh.ply")),
        Some(manifest.truth_template_path()),
    ];
    let Some(template) = candidates.iter().flatten().find(|p| p.exists()).cloned() else {
        bail!(
            "no template mesh: pass --template <mesh.ply>, or build {} (vinecs template), or use a capture that ships {}",
            run.join("template/mesh.ply").display(),
            manifest.truth_template_path().display()
        );
    };
    let mesh = read_mesh(&template)?;
    let (skeleton, motion) =
        vinecs_skeleton::read_skeleton_and_motion(&manifest.skeleton, &manifest.motion)?;
    let pose = motion
        .get(manifest.canonical_frame)
        .with_context(|| {
            format!(
                "{}: the canonical frame {} is beyond the motion's {} frames",
                manifest.motion.display(),
                manifest.canonical_frame,
                motion.len()
            )
        })?
        .to_vec();
    let skinning = default_skinning_joints(&skeleton);
    Ok(Source {
        mesh,
        template,
        skeleton_path: manifest.skeleton.clone(),
        skeleton,
        pose,
        skinning,
        manifest: Some(manifest),
    })
}

/// Per-vertex labels from the capture: its label images when the manifest names
/// them, else the skin-colour rule on its images and masks.
fn capture_labels(manifest: &Manifest, mesh: &Mesh) -> Result<(Vec<u8>, String)> {
    let cameras = read_cameras(&manifest.cameras)?;
    let f = manifest.canonical_frame;
    let bar = progress::bar(cameras.len() as u64, "label views");
    let mut views = Vec::with_capacity(cameras.len());
    let source = if manifest.labels.is_some() {
        "label images"
    } else {
        "skin colour"
    };
    for cam in cameras {
        let image = match &manifest.labels {
            Some(pattern) => read_labels(&manifest.frame_path(pattern, &cam.name, f))?,
            None => {
                let rgb = read_rgb(&manifest.frame_path(&manifest.images, &cam.name, f))?;
                let mask = read_mask(&manifest.frame_path(&manifest.masks, &cam.name, f))?;
                skin_label_image(&rgb, Some(&mask))?
            }
        };
        views.push((cam, image));
        bar.inc(1);
    }
    bar.finish_and_clear();
    Ok((
        vote_labels(mesh, &views, &LabelVoteOptions::default())?,
        source.into(),
    ))
}

pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    let mut src = match (&args.character, &args.capture) {
        (Some(c), _) => from_character(c, args.template.as_deref())?,
        (None, Some(c)) => from_capture(c, &args.run, args.template.as_deref())?,
        (None, None) => bail!("give a capture or --character"),
    };
    if let Some(names) = &args.skinning_joints {
        src.skinning = names
            .iter()
            .map(|n| {
                src.skeleton
                    .joint_index(n.trim())
                    .with_context(|| format!("--skinning-joints: no joint named `{n}`"))
            })
            .collect::<Result<_>>()?;
    }
    let nj = src.skeleton.joints.len();
    println!(
        "template {} ({} vertices, {} triangles), skeleton {} ({} joints, {} skinning)",
        src.template.display(),
        src.mesh.vertex_count(),
        src.mesh.triangle_count(),
        src.skeleton_path.display(),
        nj,
        src.skinning.len()
    );
    let bones = bones_from_skeleton(&src.skeleton, &src.pose, &src.skinning)?;
    let variant = match args.variant {
        Variant::Pinocchio => BoneHeatVariant::Pinocchio,
        Variant::Blender => BoneHeatVariant::Blender,
    };
    let options = BoneHeatOptions::for_variant(variant);
    let t = Instant::now();
    let heat = bone_heat_detailed(&src.mesh, &bones, nj, &options)
        .with_context(|| format!("bone heat on {}", src.template.display()))?;
    let heat_seconds = t.elapsed().as_secs_f64();
    println!(
        "bone heat ({variant:?}): {} bones, {:.3} s; {} vertices see no bone (weights by diffusion only), {} more see a farther bone than their nearest, {} fell back to their nearest bone",
        bones.len(),
        heat_seconds,
        heat.stats.unheated_vertices,
        heat.stats
            .hidden_nearest_vertices
            .saturating_sub(heat.stats.unheated_vertices),
        heat.stats.fallback_vertices
    );
    let t = Instant::now();
    let (labels, label_source) = if let Some(path) = &args.labels {
        (Some(read_labels_txt(path)?), path.display().to_string())
    } else if let Some(m) = &src.manifest {
        let (l, s) = capture_labels(m, &src.mesh)?;
        (Some(l), s)
    } else {
        (None, "none".to_string())
    };
    let label_seconds = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let sets = VertexSets::new(&heat.weights, nj, args.rigid_threshold, labels.as_deref())?;
    let geodesics = geodesic_distances(&src.mesh, &sets.parts)?;
    let geodesic_seconds = t.elapsed().as_secs_f64();
    let parts = sets.parts.iter().filter(|p| !p.is_empty()).count();
    println!(
        "labels from {label_source}; sets: {} parts A_j, rigid R {} (u = {}), skin G {}, R ∩ G {}; geodesic diameter {:.3} m",
        parts,
        sets.rigid.len(),
        args.rigid_threshold,
        sets.skin.len(),
        sets.rigid_skin().len(),
        geodesics.max_distance
    );
    let out = RigOutput {
        meta: RigMeta {
            format: "vinecs-rig".into(),
            version: 1,
            // Absolute, so the run can be read from any working directory.
            template: absolute(&src.template).display().to_string(),
            skeleton: absolute(&src.skeleton_path).display().to_string(),
            vertex_count: src.mesh.vertex_count(),
            joint_names: src.skeleton.joints.iter().map(|j| j.name.clone()).collect(),
            skinning_joints: src.skinning.clone(),
            canonical_pose: src.pose.clone(),
            options,
            label_source,
            timings: BTreeMap::from([
                ("bone_heat".to_string(), heat_seconds),
                ("labels".to_string(), label_seconds),
                ("sets_and_geodesics".to_string(), geodesic_seconds),
                ("total".to_string(), t0.elapsed().as_secs_f64()),
            ]),
            counts: BTreeMap::from([
                ("bones".to_string(), bones.len()),
                (
                    "unheated_vertices".to_string(),
                    heat.stats.unheated_vertices,
                ),
                (
                    "fallback_vertices".to_string(),
                    heat.stats.fallback_vertices,
                ),
            ]),
        },
        weights: heat.weights,
        labels,
        sets,
        geodesics,
    };
    out.write(&args.run)?;
    println!(
        "wrote {} in {:.2} s",
        RigOutput::dir(&args.run).display(),
        t0.elapsed().as_secs_f64()
    );
    Ok(())
}

/// `path` made absolute (canonical when it exists).
fn absolute(path: &Path) -> PathBuf {
    std::fs::canonicalize(path)
        .unwrap_or_else(|_| std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf()))
}
