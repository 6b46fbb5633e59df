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
    /// The file: .obj .ply .skeleton .motion .skin .character .bvh .json (cameras:
    /// vinecs or OpenCV-style) .calibration .yml (EasyMocap intri/extri), or a capture
    /// folder / capture.toml (exits non-zero when referenced files are missing).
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
    if let Some(files) = summary
        .pointer("/summary/files")
        .and_then(Value::as_str)
        .filter(|f| *f != "ok")
    {
        bail!("{files}");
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
        "json" | "calibration" | "yml" | "yaml" => {
            cameras_summary(&calibration::read_cameras(path)?)
        }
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
        "pose_features": s.pose_feature_count(vinecs_skeleton::PoseEncoding::default()),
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
                "principal_point": [round(c.cx, 3), round(c.cy, 3)],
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
    let truth = manifest.truth.as_ref().map(|t| {
        let test: Vec<usize> = manifest
            .test
            .map(|r| r.frames().collect())
            .unwrap_or_default();
        let present = test
            .iter()
            .filter(|&&f| manifest.truth_path(f).is_some_and(|p| p.is_file()))
            .count();
        format!(
            "{} ({present} of {} test frames have one)",
            t.as_str(),
            test.len()
        )
    });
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
            "truth": truth,
            "truth_template": manifest.truth_template.as_ref().map(|t| t.display().to_string()),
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

#[cfg(test)]
mod tests {
    use super::*;
    use vinecs_capture::calibration::write_cameras_json;
    use vinecs_capture::image::{Image, write_mask, write_rgb};

    const BVH: &str = "HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0 0\n  CHANNELS 3 Xposition Yposition Zposition\n  JOINT Head\n  {\n    OFFSET 0 1.7 0\n    CHANNELS 1 Yrotation\n    End Site\n    {\n      OFFSET 0 0.1 0\n    }\n  }\n}\nMOTION\nFrames: 2\nFrame Time: 0.033333\n0 0 0 0\n0 0 0 5\n";

    /// Found by fuzzing: `inspect` printed "files: 2 of 4 referenced files are missing"
    /// and exited 0.
    #[test]
    fn inspect_fails_when_capture_files_are_missing() {
        let dir = std::env::temp_dir().join(format!("vinecs-inspect-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("body.bvh"), BVH).unwrap();
        let cam = Camera::look_at(
            "c0",
            8,
            6,
            1.0,
            glam::DVec3::new(0.0, 1.0, 4.0),
            glam::DVec3::new(0.0, 1.0, 0.0),
            glam::DVec3::Y,
        );
        write_cameras_json(&dir.join("cameras.json"), &[cam]).unwrap();
        std::fs::write(
            dir.join("capture.toml"),
            "format = \"vinecs-capture\"\nversion = 1\ncameras = \"cameras.json\"\nskeleton = \"body.bvh\"\nmotion = \"body.bvh\"\nimages = \"images/{camera}/{frame}.png\"\nmasks = \"masks/{camera}/{frame}.png\"\n[frames]\ntrain = \"0..2\"\n",
        )
        .unwrap();
        let args = || Args {
            file: dir.clone(),
            json: true,
            skeleton: None,
        };
        let err = run(args()).unwrap_err().to_string();
        assert!(err.contains("4 of 4 referenced files are missing"), "{err}");
        for f in 0..2 {
            write_rgb(
                &dir.join(format!("images/c0/{f}.png")),
                &Image::new(8, 6, [0.5; 3]),
            )
            .unwrap();
            write_mask(
                &dir.join(format!("masks/c0/{f}.png")),
                &Image::new(8, 6, true),
            )
            .unwrap();
        }
        run(args()).unwrap();
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
