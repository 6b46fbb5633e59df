//! `vinecs inspect`: a summary of any supported file, as text or JSON.

use crate::rigged::{MM_TO_M, extension, read_mesh};
use anyhow::{Context, Result, bail};
use serde_json::{Value, json};
use std::path::{Path, PathBuf};
use vinecs_capture::{Camera, Manifest, calibration};
use vinecs_geometry::{Mesh, MeshTopology};
use vinecs_skeleton::{Motion, Skeleton, SkinWeights, bvh, skeletool};

#[derive(clap::Args)]
pub struct Args {
    /// The file: .obj .ply .skeleton .motion .skin .character .bvh .json (cameras)
    /// .calibration, or a capture folder / capture.toml.
    file: PathBuf,
    /// Print JSON instead of text.
    #[arg(long)]
    json: bool,
    /// Skeleton for a `.skin` file (default: the only .skeleton beside it).
    #[arg(long)]
    skeleton: Option<PathBuf>,
}

pub fn run(args: Args) -> Result<()> {
    let summary = summarize(&args.file, args.skeleton.as_deref())?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print_text(&summary, 0);
    }
    Ok(())
}

/// The summary of one file as a JSON value (what `--json` prints).
pub fn summarize(path: &Path, skeleton: Option<&Path>) -> Result<Value> {
    if path.is_dir() || extension(path) == "toml" {
        return capture_summary(path);
    }
    let body = match extension(path).as_str() {
        "obj" | "ply" => mesh_summary(&read_mesh(path)?),
        "skeleton" => skeleton_summary(&skeletool::read_skeleton(path)?),
        "motion" => motion_summary(&skeletool::read_motion(path)?, None),
        "skin" => {
            let skel_path = match skeleton {
                Some(p) => p.to_path_buf(),
                None => sibling_skeleton(path)?,
            };
            let skeleton = skeletool::read_skeleton(&skel_path)?;
            let skin = skeletool::read_skin(path, &skeleton)?;
            json!({ "bones": skin.bone_names.len(), "weights": weights_summary(&skin.weights) })
        }
        "character" => {
            let ch = skeletool::read_character(path)?;
            let mut mesh = read_mesh(&ch.mesh_path)?;
            mesh.positions
                .iter_mut()
                .for_each(|p| *p = p.map(|c| c * MM_TO_M));
            json!({
                "mesh": mesh_summary(&mesh),
                "skeleton": skeleton_summary(&ch.skeleton),
                "skin": weights_summary(&ch.skin.weights),
                "rest_pose_dofs": ch.rest_pose.len(),
            })
        }
        "bvh" => {
            let file = bvh::read_bvh(path)?;
            let scale = file.infer_units_to_metres();
            let (skeleton, motion) = file
                .to_skeleton(scale)
                .with_context(|| format!("{}: BVH hierarchy", path.display()))?;
            json!({
                "bvh_joints": file.joints.len(),
                "end_sites": file.end_site_count(),
                "channels": file.channel_count(),
                "frame_time_s": file.frame_time,
                "units_to_metres": scale,
                "skeleton": skeleton_summary(&skeleton),
                "motion": motion_summary(&motion, Some(&skeleton)),
            })
        }
        "json" | "calibration" => cameras_summary(&calibration::read_cameras(path)?),
        other => bail!("{}: unsupported file type `.{other}`", path.display()),
    };
    Ok(json!({ "file": path.display().to_string(), "kind": kind_of(path), "summary": body }))
}

fn kind_of(path: &Path) -> &'static str {
    match extension(path).as_str() {
        "obj" | "ply" => "mesh",
        "skeleton" => "skeleton",
        "motion" => "motion",
        "skin" => "skin",
        "character" => "character",
        "bvh" => "bvh",
        _ => "cameras",
    }
}

fn sibling_skeleton(skin: &Path) -> Result<PathBuf> {
    let dir = skin
        .parent()
        .filter(|d| !d.as_os_str().is_empty())
        .unwrap_or(Path::new("."));
    let found: Vec<PathBuf> = std::fs::read_dir(dir)
        .with_context(|| format!("{}: cannot list the folder", dir.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| extension(p) == "skeleton")
        .collect();
    match found.as_slice() {
        [one] => Ok(one.clone()),
        _ => bail!(
            "{}: a .skin needs its skeleton: pass --skeleton (found {} .skeleton files beside it)",
            skin.display(),
            found.len()
        ),
    }
}

fn round(v: f64, digits: i32) -> f64 {
    let s = 10f64.powi(digits);
    (v * s).round() / s
}

fn mesh_summary(mesh: &Mesh) -> Value {
    let topo = MeshTopology::of(mesh);
    let (lo, hi) = mesh.bounds().unwrap_or(([0.0; 3], [0.0; 3]));
    json!({
        "vertices": mesh.vertex_count(),
        "triangles": mesh.triangle_count(),
        "bounds_min": lo.map(|v| round(v as f64, 4)),
        "bounds_max": hi.map(|v| round(v as f64, 4)),
        "size": ([0, 1, 2].map(|k| round((hi[k] - lo[k]) as f64, 4))),
        "surface_area": round(mesh.surface_area(), 4),
        "colors": mesh.colors.is_some(),
        "normals": mesh.normals.is_some(),
        "uvs": mesh.uvs.is_some(),
        "texture": mesh.texture.as_ref().map(|t| t.display().to_string()),
        "closed_manifold": topo.is_closed_manifold(),
        "components": topo.components,
        "boundary_loops": topo.boundary_loops,
        "non_manifold_edges": topo.non_manifold_edges,
        "non_manifold_vertices": topo.non_manifold_vertices,
        "problems": if topo.is_closed_manifold() { Value::Null } else { Value::String(topo.describe_problems()) },
    })
}

fn skeleton_summary(s: &Skeleton) -> Value {
    let bones = (0..s.joints.len())
        .filter(|&j| {
            s.joints[j]
                .parent
                .is_some_and(|_| s.joints[j].offset.length() > 0.0)
        })
        .count();
    let positions = s.joint_positions(&s.zero_pose()).unwrap_or_default();
    let (lo, hi) = positions
        .iter()
        .fold(([f64::MAX; 3], [f64::MIN; 3]), |(lo, hi), p| {
            (
                [lo[0].min(p.x), lo[1].min(p.y), lo[2].min(p.z)],
                [hi[0].max(p.x), hi[1].max(p.y), hi[2].max(p.z)],
            )
        });
    json!({
        "joints": s.joints.len(),
        "dofs": s.dofs.len(),
        "bones": bones,
        "markers": s.markers.len(),
        "root_chain": s.root_chain().iter().map(|&j| s.joints[j].name.clone()).collect::<Vec<_>>(),
        "root_dofs": s.root_dofs().len(),
        "pose_features": s.pose_feature_count(),
        "dofs_with_limits": s.dofs.iter().filter(|d| d.limits.is_some()).count(),
        "zero_pose_extent_m": ([0, 1, 2].map(|k| round(if positions.is_empty() { 0.0 } else { hi[k] - lo[k] }, 4))),
    })
}

fn motion_summary(m: &Motion, skeleton: Option<&Skeleton>) -> Value {
    let ranges: Vec<Value> = (0..m.dof_count)
        .map(|d| {
            let (lo, hi) = m.frames().fold((f64::MAX, f64::MIN), |(lo, hi), f| {
                (lo.min(f[d]), hi.max(f[d]))
            });
            let name = skeleton
                .map(|s| s.dofs[d].name.clone())
                .unwrap_or_else(|| format!("dof {d}"));
            json!({ "dof": name, "min": round(lo, 6), "max": round(hi, 6) })
        })
        .collect();
    json!({
        "frames": m.len(),
        "dofs": m.dof_count,
        "frame_ids": m.frame_ids.first().map(|a| format!("{a}..{}", m.frame_ids.last().unwrap_or(a))),
        "dof_ranges": if m.is_empty() { Vec::new() } else { ranges },
    })
}

fn weights_summary(w: &SkinWeights) -> Value {
    let max_influences = (0..w.vertex_count())
        .map(|v| w.influences(v).0.len())
        .max()
        .unwrap_or(0);
    let mut used: Vec<u32> = w.joints().to_vec();
    used.sort_unstable();
    used.dedup();
    json!({
        "vertices": w.vertex_count(),
        "joints_used": used.len(),
        "max_influences": max_influences,
        "mean_influences": round(w.joints().len() as f64 / w.vertex_count().max(1) as f64, 2),
        "max_sum_error": w.max_sum_error(),
    })
}

fn cameras_summary(cams: &[Camera]) -> Value {
    json!({
        "cameras": cams.len(),
        "list": cams.iter().map(|c| {
            let centre = c.centre();
            json!({
                "name": c.name,
                "resolution": [c.width, c.height],
                "focal": [round(c.fx, 3), round(c.fy, 3)],
                "centre_m": [round(centre.x, 4), round(centre.y, 4), round(centre.z, 4)],
                "distortion": !c.distortion.is_zero(),
            })
        }).collect::<Vec<_>>(),
    })
}

fn capture_summary(path: &Path) -> Result<Value> {
    let manifest = Manifest::read(path)?;
    let cameras = calibration::read_cameras(&manifest.cameras)?;
    let skeleton = crate::rigged::read_skeleton(&manifest.skeleton)?;
    let motion = crate::rigged::read_motion(&manifest.motion, &skeleton)?;
    let names: Vec<String> = cameras.iter().map(|c| c.name.clone()).collect();
    let validation = match manifest.validate_files(&names, motion.len()) {
        Ok(()) => "ok".to_string(),
        Err(e) => e.to_string(),
    };
    Ok(json!({
        "file": manifest.path.display().to_string(),
        "kind": "capture",
        "summary": {
            "name": manifest.name,
            "cameras": cameras_summary(&cameras),
            "skeleton": skeleton_summary(&skeleton),
            "motion_frames": motion.len(),
            "canonical_frame": manifest.canonical_frame,
            "train_frames": manifest.train.to_string(),
            "test_frames": manifest.test.map(|t| t.to_string()),
            "images": manifest.images.as_str(),
            "masks": manifest.masks.as_str(),
            "labels": manifest.labels.as_ref().map(|l| l.as_str().to_string()),
            "files": validation,
        }
    }))
}

/// Prints a JSON summary as indented `key: value` lines; long lists are shortened.
fn print_text(v: &Value, indent: usize) {
    let pad = "  ".repeat(indent);
    let Value::Object(map) = v else { return };
    for (k, v) in map {
        match v {
            Value::Object(_) => {
                println!("{pad}{k}:");
                print_text(v, indent + 1);
            }
            Value::Array(items) if items.iter().any(Value::is_object) => {
                println!("{pad}{k}: ({} entries)", items.len());
                for item in items.iter().take(8) {
                    let line: Vec<String> = item
                        .as_object()
                        .map(|m| {
                            m.iter()
                                .map(|(k, v)| format!("{k} {}", scalar(v)))
                                .collect()
                        })
                        .unwrap_or_default();
                    println!("{pad}  - {}", line.join(", "));
                }
                if items.len() > 8 {
                    println!("{pad}  … {} more (use --json for all)", items.len() - 8);
                }
            }
            Value::Null => {}
            _ => println!("{pad}{k}: {}", scalar(v)),
        }
    }
}

fn scalar(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        Value::Array(a) => format!("[{}]", a.iter().map(scalar).collect::<Vec<_>>().join(", ")),
        other => other.to_string(),
    }
}
