//! The `run/rig/` folder (documented in docs/rig.md): weights, labels, vertex
//! sets, geodesics and metadata, each written atomically.

use crate::{BoneHeatOptions, Geodesics, RigError, VertexSets};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vinecs_geometry::FileError;
use vinecs_geometry::io::{read_bytes, read_text, write_atomic, write_bytes_atomic};
use vinecs_run::RunDir;
use vinecs_skeleton::SkinWeights;

/// First 8 bytes of `geodesics.bin`.
const GEODESICS_MAGIC: &[u8; 8] = b"VNGEOD01";

/// What `rig.json` records about how the rig was made.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RigMeta {
    /// Format tag, `"vinecs-rig"`.
    pub format: String,
    /// Format version, 1.
    pub version: u32,
    /// The template mesh the rig belongs to.
    pub template: String,
    /// The skeleton file.
    pub skeleton: String,
    /// Vertex count of the template.
    pub vertex_count: usize,
    /// Names of all skeleton joints (weights and geodesics index them).
    pub joint_names: Vec<String>,
    /// The skinning joints that own bone segments.
    pub skinning_joints: Vec<usize>,
    /// The canonical pose the bones were taken at.
    pub canonical_pose: Vec<f64>,
    /// Bone-heat options used.
    pub options: BoneHeatOptions,
    /// Where the labels came from (`"label images"`, `"skin colour"`, a file, or `"none"`).
    pub label_source: String,
    /// Named timings in seconds.
    pub timings: BTreeMap<String, f64>,
    /// Named counts (unheated vertices, fallback vertices, bones, …).
    pub counts: BTreeMap<String, usize>,
    /// Metres per unit of the `template` file (0.001 for a Skeletool mesh in millimetres).
    /// Missing in rigs written before it was recorded: see [`RigMeta::read_template`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub template_scale: Option<f32>,
    /// Where the initial weights came from when not from bone heat (a transfer).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weights_source: Option<String>,
}

impl RigMeta {
    /// The pose the template was rigged at: the recorded canonical pose when it has one
    /// value per DOF of `skeleton`, else the motion's `canonical_frame` (`None` when the
    /// motion has no such frame).
    pub fn canonical_pose_or_frame(
        &self,
        skeleton: &vinecs_skeleton::Skeleton,
        motion: &vinecs_skeleton::Motion,
        canonical_frame: usize,
    ) -> Option<Vec<f64>> {
        if self.canonical_pose.len() == skeleton.dofs.len() {
            Some(self.canonical_pose.clone())
        } else {
            motion.get(canonical_frame).map(<[f64]>::to_vec)
        }
    }

    /// The template file the rig was made for, when it still exists: `template` as
    /// recorded, else resolved against `run_dir` when relative.
    pub fn template_file(&self, run_dir: &Path) -> Option<PathBuf> {
        let path = PathBuf::from(&self.template);
        if path.is_file() {
            return Some(path);
        }
        let inside = run_dir.join(&path);
        (path.is_relative() && inside.is_file()).then_some(inside)
    }

    /// Reads the rig's template mesh in metres. `template` is resolved against `run_dir`
    /// when relative and not found as is. Rigs written before `template_scale` was
    /// recorded took a Skeletool mesh as is (millimetres): those are recognised by a
    /// bounding-box diagonal over 20 units, which no human-sized template in metres has.
    pub fn read_template(&self, run_dir: &Path) -> Result<vinecs_geometry::Mesh, FileError> {
        let path = self
            .template_file(run_dir)
            .unwrap_or_else(|| PathBuf::from(&self.template));
        let mut mesh = vinecs_geometry::read_mesh(&path)?;
        let scale = self.template_scale.unwrap_or_else(|| match mesh.bounds() {
            Some((lo, hi)) if (0..3).map(|k| (hi[k] - lo[k]).powi(2)).sum::<f32>() > 400.0 => {
                vinecs_skeleton::skeletool::MM_TO_M
            }
            _ => 1.0,
        });
        scale_positions(&mut mesh, scale);
        Ok(mesh)
    }
}

/// Multiplies every vertex position by `scale` (file units to metres).
pub fn scale_positions(mesh: &mut vinecs_geometry::Mesh, scale: f32) {
    if scale != 1.0 {
        for p in &mut mesh.positions {
            *p = p.map(|c| c * scale);
        }
    }
}

/// Everything `vinecs rig` writes, in memory.
#[derive(Clone, Debug, PartialEq)]
pub struct RigOutput {
    /// Metadata (`rig.json`).
    pub meta: RigMeta,
    /// The initial (bone-heat) weights (`weights.json`).
    pub weights: SkinWeights,
    /// Per-vertex LIP labels (`labels.txt`), when any source was available.
    pub labels: Option<Vec<u8>>,
    /// A_j, R, G (`sets.json`).
    pub sets: VertexSets,
    /// Normalized geodesic distances to each A_j (`geodesics.bin`).
    pub geodesics: Geodesics,
}

#[derive(Serialize, Deserialize)]
struct WeightsFile {
    format: String,
    version: u32,
    vertex_count: usize,
    joint_count: usize,
    offsets: Vec<usize>,
    joints: Vec<u32>,
    weights: Vec<f32>,
}

fn json_err(path: &Path, e: serde_json::Error) -> FileError {
    FileError::parse(path, e.line(), "json", e.to_string())
}

fn write_json<T: Serialize>(path: &Path, value: &T) -> Result<(), FileError> {
    let text =
        serde_json::to_string_pretty(value).map_err(|e| FileError::invalid(path, e.to_string()))?;
    write_atomic(path, |w| w.write_all(text.as_bytes()))
}

fn read_json<T: for<'a> Deserialize<'a>>(path: &Path) -> Result<T, FileError> {
    serde_json::from_str(&read_text(path)?).map_err(|e| json_err(path, e))
}

/// Reads a `weights.json` file (CSR weights; see docs/rig.md).
pub fn read_weights_json(path: &Path) -> Result<SkinWeights, FileError> {
    let f: WeightsFile = read_json(path)?;
    if f.format != "vinecs-weights" || f.version != 1 {
        return Err(FileError::invalid(
            path,
            format!(
                "expected format vinecs-weights version 1, found {} {}",
                f.format, f.version
            ),
        ));
    }
    if f.offsets.len() != f.vertex_count + 1 {
        return Err(FileError::invalid(
            path,
            "offsets must have vertex_count + 1 entries",
        ));
    }
    if f.joints.iter().any(|&j| j as usize >= f.joint_count) {
        return Err(FileError::invalid(path, "a joint index is out of range"));
    }
    SkinWeights::from_csr(f.offsets, f.joints, f.weights)
        .map_err(|e| FileError::invalid(path, e.to_string()))
}

fn write_weights_json(path: &Path, w: &SkinWeights, joint_count: usize) -> Result<(), FileError> {
    write_json(
        path,
        &WeightsFile {
            format: "vinecs-weights".into(),
            version: 1,
            vertex_count: w.vertex_count(),
            joint_count,
            offsets: w.offsets().to_vec(),
            joints: w.joints().to_vec(),
            weights: w.weights().to_vec(),
        },
    )
}

/// Reads a labels file: one integer class id per line (ddc's segmentation.txt
/// layout; CRLF tolerated, blank lines skipped).
pub fn read_labels_txt(path: &Path) -> Result<Vec<u8>, FileError> {
    let text = read_text(path)?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(i, l)| {
            l.trim()
                .parse::<u8>()
                .map_err(|e| FileError::parse(path, i + 1, "label", e.to_string()))
        })
        .collect()
}

fn write_geodesics(path: &Path, g: &Geodesics) -> Result<(), FileError> {
    let mut bytes = Vec::with_capacity(24 + 4 * g.distances.len());
    bytes.extend_from_slice(GEODESICS_MAGIC);
    bytes.extend_from_slice(&(g.vertex_count as u32).to_le_bytes());
    bytes.extend_from_slice(&(g.joint_count as u32).to_le_bytes());
    bytes.extend_from_slice(&g.max_distance.to_le_bytes());
    bytes.extend_from_slice(&0u32.to_le_bytes());
    for d in &g.distances {
        bytes.extend_from_slice(&d.to_le_bytes());
    }
    write_bytes_atomic(path, &bytes)
}

fn read_geodesics(path: &Path) -> Result<Geodesics, FileError> {
    let bytes = read_bytes(path)?;
    if bytes.len() < 24 || &bytes[..8] != GEODESICS_MAGIC {
        return Err(FileError::invalid(
            path,
            "not a vinecs geodesics file (bad magic)",
        ));
    }
    let word = |k: usize| [bytes[k], bytes[k + 1], bytes[k + 2], bytes[k + 3]];
    let n = u32::from_le_bytes(word(8)) as usize;
    let j = u32::from_le_bytes(word(12)) as usize;
    let max_distance = f32::from_le_bytes(word(16));
    let expected = n
        .checked_mul(j)
        .and_then(|c| c.checked_mul(4))
        .and_then(|c| c.checked_add(24));
    if expected != Some(bytes.len()) {
        return Err(FileError::invalid(
            path,
            format!("{} bytes for {n} vertices × {j} joints", bytes.len()),
        ));
    }
    let distances = bytes[24..]
        .chunks_exact(4)
        .map(|c| f32::from_le_bytes([c[0], c[1], c[2], c[3]]))
        .collect();
    Ok(Geodesics {
        vertex_count: n,
        joint_count: j,
        max_distance,
        distances,
    })
}

impl RigOutput {
    /// The folder inside a run that holds the rig.
    pub fn dir(run_dir: &Path) -> PathBuf {
        RunDir::new(run_dir).rig_dir()
    }

    /// Writes every file to `run_dir/rig/`, each atomically (`rig.json` last, so
    /// its presence means the rest is complete).
    pub fn write(&self, run_dir: &Path) -> Result<(), RigError> {
        let run = RunDir::new(run_dir);
        write_weights_json(
            &run.rig_weights(),
            &self.weights,
            self.meta.joint_names.len(),
        )?;
        let labels_path = run.rig_labels();
        match &self.labels {
            Some(labels) => {
                let mut text = String::with_capacity(3 * labels.len());
                for l in labels {
                    text.push_str(&l.to_string());
                    text.push('\n');
                }
                write_bytes_atomic(&labels_path, text.as_bytes())?;
            }
            None => {
                if labels_path.exists() {
                    std::fs::remove_file(&labels_path)
                        .map_err(|e| FileError::io(&labels_path, e))?;
                }
            }
        }
        write_json(&run.rig_sets(), &self.sets)?;
        write_geodesics(&run.rig_geodesics(), &self.geodesics)?;
        write_json(&run.rig_info(), &self.meta)?;
        Ok(())
    }

    /// Reads `run_dir/rig/rig.json` alone.
    pub fn read_meta(run_dir: &Path) -> Result<RigMeta, RigError> {
        let meta_path = RunDir::new(run_dir).rig_info();
        let meta: RigMeta = read_json(&meta_path)?;
        if meta.format != "vinecs-rig" || meta.version != 1 {
            return Err(FileError::invalid(
                &meta_path,
                format!(
                    "expected format vinecs-rig version 1, found {} {}",
                    meta.format, meta.version
                ),
            )
            .into());
        }
        Ok(meta)
    }

    /// Reads `run_dir/rig/` back, checking that the files agree on sizes.
    pub fn read(run_dir: &Path) -> Result<Self, RigError> {
        let run = RunDir::new(run_dir);
        let dir = run.rig_dir();
        let meta = Self::read_meta(run_dir)?;
        let weights = read_weights_json(&run.rig_weights())?;
        let labels_path = run.rig_labels();
        let labels = if labels_path.exists() {
            Some(read_labels_txt(&labels_path)?)
        } else {
            None
        };
        let sets: VertexSets = read_json(&run.rig_sets())?;
        let geodesics = read_geodesics(&run.rig_geodesics())?;
        let n = meta.vertex_count;
        let nj = meta.joint_names.len();
        let check = |what: &str, got: usize, want: usize| {
            if got == want {
                Ok(())
            } else {
                Err(RigError::Input(format!(
                    "{}: {what} has {got} entries, rig.json says {want}",
                    dir.display()
                )))
            }
        };
        check("weights.json", weights.vertex_count(), n)?;
        if let Some(l) = &labels {
            check("labels.txt", l.len(), n)?;
        }
        check("sets.json dominant", sets.dominant.len(), n)?;
        check("sets.json parts", sets.parts.len(), nj)?;
        check("geodesics.bin vertices", geodesics.vertex_count, n)?;
        check("geodesics.bin joints", geodesics.joint_count, nj)?;
        Ok(RigOutput {
            meta,
            weights,
            labels,
            sets,
            geodesics,
        })
    }
}
