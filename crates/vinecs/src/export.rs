//! `vinecs export`: a rigged character as glTF 2.0 (.glb: mesh, skeleton, skin,
//! animation, pose-dependent corrections as morph targets) and posed mesh sequences
//! (PLY or OBJ per frame), from a run folder or a character's files.

use crate::pose::Skinning;
use crate::progress;
use crate::rigged::{CharacterArgs, extension, read_motion};
use anyhow::{Context, Result, bail};
use rayon::prelude::*;
use std::path::{Path, PathBuf};
use std::time::Instant;
use vinecs_capture::{FrameRange, Manifest};
use vinecs_geometry::Mesh;
use vinecs_pipeline::{GlbExport, Rigged, export_glb, slice_motion, write_posed};
use vinecs_run::RunDir;
use vinecs_skeleton::Motion;

/// Mesh file format of a posed sequence.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum SequenceFormat {
    Ply,
    Obj,
}

/// Where the pose-dependent positions baked into morph targets come from.
#[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
pub enum MorphSource {
    /// The run's learned pose-dependent skinning field (`<run>/train/`).
    Learned,
    /// Dual-quaternion skinning with the static weights (bakes DQS's look for LBS-only
    /// engines; the default when the run has no trained field).
    Dqs,
}

#[derive(clap::Args)]
pub struct Args {
    /// A run folder or a Skeletool `.character` file.
    input: Option<PathBuf>,
    /// Run folder: `template/mesh.ply` and `rig/` (bone-heat weights, canonical pose).
    #[arg(long, conflicts_with_all = ["character", "mesh"])]
    run: Option<PathBuf>,
    /// Capture (folder or capture.toml): its skeleton and, without --motion, its motion.
    #[arg(long)]
    capture: Option<PathBuf>,
    #[command(flatten)]
    character: CharacterArgs,
    /// Motion: Skeletool `.motion` or `.bvh` on the character's skeleton.
    #[arg(long)]
    motion: Option<PathBuf>,
    /// Frames of the motion to export, half-open `A..B` (default: all).
    #[arg(long)]
    frames: Option<FrameRange>,
    /// Write a glTF 2.0 binary.
    #[arg(long)]
    glb: Option<PathBuf>,
    /// Bake this many evenly spaced frames as pose-dependent morph targets (default: 16
    /// from the learned field for a trained run with a motion, else none).
    #[arg(long, conflicts_with = "static_only")]
    morph_frames: Option<usize>,
    /// Only the static rig (skeleton, bone-heat skin, animation): no morph targets.
    #[arg(long)]
    static_only: bool,
    /// Source of the pose-dependent positions for morph targets (default: learned when
    /// the run has a trained field, else dqs).
    #[arg(long, value_enum)]
    morph_source: Option<MorphSource>,
    /// Hold each morph target until the next sampled frame instead of blending.
    #[arg(long)]
    morph_step: bool,
    /// Write the run's trained field into this folder for other runtimes: networks
    /// (safetensors), architecture (model.json), template, and the motion's pose features
    /// with reference weights (docs/network-format.md).
    #[arg(long)]
    network: Option<PathBuf>,
    /// Seconds per frame of the animation (default: the motion's, else 1/25 s).
    #[arg(long)]
    frame_time: Option<f64>,
    /// Leave the texture out of the glb.
    #[arg(long)]
    no_texture: bool,
    /// Write one posed mesh per frame into this folder.
    #[arg(long)]
    sequence: Option<PathBuf>,
    /// Format of the sequence meshes.
    #[arg(long, value_enum, default_value_t = SequenceFormat::Ply)]
    format: SequenceFormat,
    /// Skinning for the sequence.
    #[arg(long, value_enum, default_value_t = Skinning::Lbs)]
    skinning: Skinning,
}

/// A character loaded from a run or from files, with the motion named for it.
pub struct Loaded {
    pub rigged: Rigged,
    /// The run folder, when exporting a run.
    pub run: Option<PathBuf>,
    pub manifest: Option<Manifest>,
}

fn dir_name(p: &Path) -> String {
    p.file_stem()
        .and_then(|s| s.to_str())
        .unwrap_or("character")
        .to_string()
}

fn load(args: &Args) -> Result<Loaded> {
    let run = args.run.clone().or_else(|| {
        args.input
            .clone()
            .filter(|p| p.is_dir() && RunDir::new(p).rig_dir().exists())
    });
    if let Some(run) = run {
        let (rigged, manifest) = vinecs_pipeline::load_run(&run, args.capture.as_deref())?;
        return Ok(Loaded {
            rigged,
            run: Some(run),
            manifest,
        });
    }
    let mut ch = args.character.clone();
    if let Some(input) = &args.input {
        if extension(input) == "character" && ch.character.is_none() {
            ch.character = Some(input.clone());
        } else if ch.character.is_none() {
            bail!(
                "{}: neither a run folder (with rig/) nor a .character file",
                input.display()
            );
        }
    }
    let mut rigged = ch.load()?;
    let manifest = args.capture.as_deref().map(Manifest::read).transpose()?;
    rigged.name = ch
        .character
        .as_deref()
        .or(ch.mesh.as_deref())
        .map(dir_name)
        .unwrap_or_else(|| "character".into());
    Ok(Loaded {
        rigged,
        run: None,
        manifest,
    })
}

fn load_motion(args: &Args, loaded: &Loaded) -> Result<Option<Motion>> {
    let path = match (&args.motion, &loaded.manifest) {
        (Some(p), _) => p.clone(),
        (None, Some(m)) => m.motion.clone(),
        (None, None) => return Ok(None),
    };
    let motion = read_motion(&path, &loaded.rigged.skeleton)?;
    match args.frames {
        Some(range) => Ok(Some(slice_motion(&motion, range, &path)?)),
        None => Ok(Some(motion)),
    }
}

pub fn run(args: Args) -> Result<()> {
    let t0 = Instant::now();
    if args.glb.is_none() && args.sequence.is_none() && args.network.is_none() {
        bail!("nothing to export: give --glb out.glb, --sequence <dir> and/or --network <dir>");
    }
    let loaded = load(&args)?;
    let motion = load_motion(&args, &loaded)?;
    if let Some(dir) = &args.network {
        let run = loaded
            .run
            .as_deref()
            .context("--network needs a trained run (--run <dir>)")?;
        let e = vinecs_pipeline::export_network(run, &loaded.rigged, motion.as_ref(), dir)?;
        let names: Vec<String> = e
            .files
            .iter()
            .filter_map(|p| Some(p.file_name()?.to_string_lossy().into_owned()))
            .collect();
        println!(
            "wrote {}: {} ({} frames of pose features, reference weights at frames {:?}; format: docs/network-format.md)",
            dir.display(),
            names.join(", "),
            e.feature_frames,
            e.reference_frames
        );
        if args.glb.is_none() && args.sequence.is_none() {
            return Ok(());
        }
    }
    let rigged = &loaded.rigged;
    let t_load = t0.elapsed().as_secs_f64();
    if let Some(path) = &args.glb {
        let t = Instant::now();
        let options = GlbExport {
            morph_frames: if args.static_only {
                Some(0)
            } else {
                args.morph_frames
            },
            morph_source: args.morph_source.map(|m| match m {
                MorphSource::Learned => vinecs_pipeline::MorphSource::Learned,
                MorphSource::Dqs => vinecs_pipeline::MorphSource::Dqs,
            }),
            morph_step: args.morph_step,
            frame_time: args.frame_time,
            no_texture: args.no_texture,
        };
        let summary = export_glb(
            path,
            rigged,
            loaded.run.as_deref(),
            motion.as_ref(),
            &options,
        )?;
        println!(
            "wrote {}: {} vertices ({} after UV seams), {} triangles, {} joints ({} skinned), {} frames, {} morph targets, texture {}, {:.1} MB, {:.2} s (load {:.2} s)",
            path.display(),
            summary.vertices,
            summary.exported_vertices,
            summary.triangles,
            summary.joints,
            summary.skinned_joints,
            summary.animation_frames,
            summary.morph_targets,
            if summary.texture.is_some() {
                "embedded"
            } else {
                "none"
            },
            summary.bytes as f64 / 1e6,
            t.elapsed().as_secs_f64(),
            t_load
        );
        if summary.truncated_vertices > 0 || summary.unweighted_vertices > 0 {
            eprintln!(
                "note: {} vertices kept their 8 largest influences; {} unweighted vertices bound to the root",
                summary.truncated_vertices, summary.unweighted_vertices
            );
        }
    }
    if let Some(dir) = &args.sequence {
        let Some(m) = &motion else {
            bail!("--sequence needs a motion (--motion, or --capture)");
        };
        let t = Instant::now();
        write_sequence(rigged, m, dir, args.format, args.skinning)?;
        println!(
            "wrote {} posed meshes to {} in {:.2} s",
            m.len(),
            dir.display(),
            t.elapsed().as_secs_f64()
        );
    }
    Ok(())
}

/// The file of frame `f` in a sequence.
pub fn sequence_path(dir: &Path, f: usize, format: SequenceFormat) -> PathBuf {
    let ext = match format {
        SequenceFormat::Ply => "ply",
        SequenceFormat::Obj => "obj",
    };
    dir.join(format!("frame_{f:06}.{ext}"))
}

/// Poses every frame of `motion` and writes one mesh per frame.
pub fn write_sequence(
    rigged: &Rigged,
    motion: &Motion,
    dir: &Path,
    format: SequenceFormat,
    skinning: Skinning,
) -> Result<()> {
    const BATCH: usize = 64;
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let bar = progress::bar(motion.len() as u64, "posing");
    let nv = rigged.mesh.vertex_count();
    for start in (0..motion.len()).step_by(BATCH) {
        let end = (start + BATCH).min(motion.len());
        let posed = rigged.pose_range(motion, start..end, skinning == Skinning::Dqs)?;
        posed
            .par_chunks(nv)
            .enumerate()
            .try_for_each(|(i, positions)| {
                let path = sequence_path(dir, start + i, format);
                match format {
                    SequenceFormat::Ply => write_posed(&path, &rigged.mesh, positions)?,
                    SequenceFormat::Obj => write_obj_posed(&path, &rigged.mesh, positions)?,
                }
                bar.inc(1);
                anyhow::Ok(())
            })?;
    }
    bar.finish_and_clear();
    Ok(())
}

fn write_obj_posed(path: &Path, template: &Mesh, positions: &[[f32; 3]]) -> Result<()> {
    let mut mesh = Mesh {
        positions: positions.to_vec(),
        triangles: template.triangles.clone(),
        colors: template.colors.clone(),
        uvs: template.uvs.clone(),
        ..Default::default()
    };
    mesh.recompute_normals();
    vinecs_geometry::write_obj(path, &mesh)?;
    Ok(())
}
