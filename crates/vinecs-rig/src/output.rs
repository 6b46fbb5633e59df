//! The `run/rig/` folder (documented in docs/rig.md): weights, labels, vertex
//! sets, geodesics and metadata, each written atomically.

use crate::{BoneHeatOptions, Geodesics, RigError, VertexSets};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use vinecs_geometry::FileError;
use vinecs_geometry::io::{read_bytes, read_text, write_atomic, write_bytes_atomic};
use vinecs_skeleton::SkinWeights;

/// File names inside `run/rig/`.
const WEIGHTS: &str = "weights.json";
const LABELS: &str = "labels.txt";
const SETS: &str = "sets.json";
const GEODESICS: &str = "geodesics.bin";
const META: &str = "rig.json";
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
        run_dir.join("rig")
    }

    /// Writes every file to `run_dir/rig/`, each atomically (`rig.json` last, so
    /// its presence means the rest is complete).
    pub fn write(&self, run_dir: &Path) -> Result<(), RigError> {
        let dir = Self::dir(run_dir);
        write_weights_json(
            &dir.join(WEIGHTS),
            &self.weights,
            self.meta.joint_names.len(),
        )?;
        let labels_path = dir.join(LABELS);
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
        write_json(&dir.join(SETS), &self.sets)?;
        write_geodesics(&dir.join(GEODESICS), &self.geodesics)?;
        write_json(&dir.join(META), &self.meta)?;
        Ok(())
    }

    /// Reads `run_dir/rig/` back, checking that the files agree on sizes.
    pub fn read(run_dir: &Path) -> Result<Self, RigError> {
        let dir = Self::dir(run_dir);
        let meta_path = dir.join(META);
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
        let weights = read_weights_json(&dir.join(WEIGHTS))?;
        let labels_path = dir.join(LABELS);
        let labels = if labels_path.exists() {
            Some(read_labels_txt(&labels_path)?)
        } else {
            None
        };
        let sets: VertexSets = read_json(&dir.join(SETS))?;
        let geodesics = read_geodesics(&dir.join(GEODESICS))?;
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
