//! Skeletool files (the DynaCap / DeepCharacters formats): `.skeleton`, `.motion`,
//! `.skin` and `.character`.
//!
//! Lengths in these files are millimetres; they are converted to metres on read and
//! back on write. Prismatic DOF weights (file: millimetres per DOF unit) become metres
//! per DOF unit, so DOF values in a pose are exactly the file's values. Writers choose
//! the file number whose conversion gives back exactly the value in memory, so
//! write → read round trips are exact.

/// Metres per Skeletool unit: Skeletool skeletons, motions and meshes are millimetres.
pub const MM_TO_M: f32 = 0.001;

use crate::model::{Dof, Joint, JointKind, Marker, Skeleton};
use crate::motion::Motion;
use crate::skin::SkinWeights;
use crate::text::{
    LineCursor, MM_PER_M, cap, parse_count_header, parse_f64, parse_usize, to_file_units,
};
use glam::DVec3;
use std::collections::HashMap;
use std::fmt::Write as _;
use std::path::{Path, PathBuf};
use vinecs_geometry::FileError;
use vinecs_geometry::io::{read_text, write_atomic};

const SKELETON_HEADER: &str = "Skeletool Skeleton Definition V1.0";
const MOTION_HEADER: &str = "Skeletool Motion File V1.0";
const SKIN_HEADER: &str = "Skeletool character skinning file V1.0";
const CHARACTER_HEADER: &str = "skeletool character file v1.0";

fn check_header(c: &mut LineCursor, expected: &str) -> Result<(), FileError> {
    let (n, l) = c.expect("header")?;
    if l.trim().eq_ignore_ascii_case(expected) {
        Ok(())
    } else {
        Err(c.err(
            n,
            "header",
            format!("expected `{expected}`, found `{}`", l.trim()),
        ))
    }
}

// ---------------------------------------------------------------- skeleton

/// Reads a `.skeleton` file.
pub fn read_skeleton(path: &Path) -> Result<Skeleton, FileError> {
    parse_skeleton(&read_text(path)?, path)
}

/// Parses the text of a `.skeleton` file (`path` names it in errors).
pub fn parse_skeleton(text: &str, path: &Path) -> Result<Skeleton, FileError> {
    let mut c = LineCursor::new(text, path);
    check_header(&mut c, SKELETON_HEADER)?;
    let mut joints: Vec<Joint> = Vec::new();
    let mut parent_names: Vec<(usize, String)> = Vec::new();
    let mut raw_markers: Vec<(usize, Marker, String)> = Vec::new();
    // Each DOF with its targets as (line, joint name, file weight).
    type RawTargets = Vec<(usize, String, f64)>;
    let mut raw_dofs: Vec<(Dof, RawTargets)> = Vec::new();
    let mut scaling = Vec::new();
    let mut textures = Vec::new();
    let mut seen: Vec<&str> = Vec::new();
    while let Some((n, l)) = c.next_nonblank() {
        let key = l.trim().split(':').next().unwrap_or("").trim();
        let key = match key {
            "joints" | "markers" | "scaling joints" | "dofs" | "textureEntries" => key,
            _ => return Err(c.err(n, "section", format!("unknown section `{}`", l.trim()))),
        };
        if seen.contains(&key) {
            return Err(c.err(n, key, "section appears twice"));
        }
        seen.push(key);
        let count = parse_count_header(l, key, path, n)?;
        match key {
            "joints" => {
                joints.reserve(cap(count));
                for _ in 0..count {
                    let (n, l) = c.expect("joint")?;
                    let t: Vec<&str> = l.split_ascii_whitespace().collect();
                    if t.len() != 10 {
                        return Err(c.err(
                            n,
                            "joint",
                            format!(
                                "expected `name type parent ox oy oz ax ay az scale`, found {} fields",
                                t.len()
                            ),
                        ));
                    }
                    let kind = match t[1] {
                        "revolute" => JointKind::Revolute,
                        "prismatic" => JointKind::Prismatic,
                        other => {
                            return Err(c.err(
                                n,
                                "joint type",
                                format!("`{other}` is neither revolute nor prismatic"),
                            ));
                        }
                    };
                    let f = |i: usize, field: &str| parse_f64(Some(t[i]), path, n, field);
                    let offset = DVec3::new(
                        f(3, "joint offset x")?,
                        f(4, "joint offset y")?,
                        f(5, "joint offset z")?,
                    ) / MM_PER_M;
                    let axis = DVec3::new(
                        f(6, "joint axis x")?,
                        f(7, "joint axis y")?,
                        f(8, "joint axis z")?,
                    );
                    if axis.try_normalize().is_none() {
                        return Err(c.err(n, "joint axis", "axis is zero"));
                    }
                    let scale = f(9, "joint scale")?;
                    parent_names.push((n, t[2].to_string()));
                    joints.push(Joint {
                        name: t[0].to_string(),
                        kind,
                        parent: None,
                        offset,
                        axis,
                        scale,
                    });
                }
            }
            "markers" => {
                for _ in 0..count {
                    let (n, l) = c.expect("marker")?;
                    let t: Vec<&str> = l.split_ascii_whitespace().collect();
                    if t.len() < 6 {
                        return Err(c.err(n, "marker", "expected `name joint type ox oy oz ...`"));
                    }
                    let f = |i: usize, field: &str| parse_f64(Some(t[i]), path, n, field);
                    let offset = DVec3::new(
                        f(3, "marker offset x")?,
                        f(4, "marker offset y")?,
                        f(5, "marker offset z")?,
                    ) / MM_PER_M;
                    let mut extra = Vec::with_capacity(t.len() - 6);
                    for i in 6..t.len() {
                        extra.push(f(i, "marker value")?);
                    }
                    raw_markers.push((
                        n,
                        Marker {
                            name: t[0].to_string(),
                            joint: 0,
                            kind: t[2].to_string(),
                            offset,
                            extra,
                        },
                        t[1].to_string(),
                    ));
                }
            }
            "scaling joints" => {
                for _ in 0..count {
                    let (_, l) = c.expect("scaling joint")?;
                    scaling.push(l.trim().to_string());
                }
            }
            "textureEntries" => {
                for _ in 0..count {
                    let (_, l) = c.expect("texture entry")?;
                    textures.push(l.trim().to_string());
                }
            }
            _ => {
                // dofs
                for _ in 0..count {
                    let (n, l) = c.expect("dof")?;
                    let mut t = l.split_ascii_whitespace();
                    let name = t
                        .next()
                        .ok_or_else(|| c.err(n, "dof name", "missing"))?
                        .to_string();
                    let k = parse_usize(t.next(), path, n, "dof target count")?;
                    if t.next().is_some() {
                        return Err(c.err(n, "dof", "expected `name target_count`"));
                    }
                    let (n, l) = c.expect("dof limits")?;
                    let t: Vec<&str> = l.split_ascii_whitespace().collect();
                    let limits = match t.as_slice() {
                        ["nolimits"] => None,
                        ["limits", lo, hi] => {
                            let lo = parse_f64(Some(lo), path, n, "dof lower limit")?;
                            let hi = parse_f64(Some(hi), path, n, "dof upper limit")?;
                            Some((lo, hi))
                        }
                        _ => {
                            return Err(c.err(
                                n,
                                "dof limits",
                                format!(
                                    "expected `nolimits` or `limits lo hi`, found `{}`",
                                    l.trim()
                                ),
                            ));
                        }
                    };
                    let mut targets = Vec::with_capacity(cap(k).min(64));
                    for _ in 0..k {
                        let (n, l) = c.expect("dof target")?;
                        let t: Vec<&str> = l.split_ascii_whitespace().collect();
                        if t.len() != 2 {
                            return Err(c.err(n, "dof target", "expected `joint weight`"));
                        }
                        let w = parse_f64(Some(t[1]), path, n, "dof weight")?;
                        targets.push((n, t[0].to_string(), w));
                    }
                    let dof = Dof {
                        name,
                        limits,
                        targets: Vec::new(),
                    };
                    raw_dofs.push((dof, targets));
                }
            }
        }
    }
    if !seen.contains(&"joints") {
        return Err(FileError::invalid(path, "no `joints:` section"));
    }
    let index: HashMap<&str, usize> = joints
        .iter()
        .enumerate()
        .map(|(i, j)| (j.name.as_str(), i))
        .collect();
    let lookup = |name: &str, line: usize, field: &str| {
        index
            .get(name)
            .copied()
            .ok_or_else(|| FileError::parse(path, line, field, format!("unknown joint `{name}`")))
    };
    let mut parents = Vec::with_capacity(joints.len());
    for (n, p) in &parent_names {
        parents.push(if p == "none" {
            None
        } else {
            Some(lookup(p, *n, "joint parent")?)
        });
    }
    let mut markers = Vec::with_capacity(raw_markers.len());
    for (n, mut m, j) in raw_markers {
        m.joint = lookup(&j, n, "marker joint")?;
        markers.push(m);
    }
    let mut dofs = Vec::with_capacity(raw_dofs.len());
    for (mut d, targets) in raw_dofs {
        for (n, j, w) in targets {
            let ji = lookup(&j, n, "dof target joint")?;
            let w = match joints[ji].kind {
                JointKind::Prismatic => w / MM_PER_M,
                JointKind::Revolute => w,
            };
            d.targets.push((ji, w));
        }
        dofs.push(d);
    }
    for (j, p) in joints.iter_mut().zip(parents) {
        j.parent = p;
    }
    let mut s = Skeleton::new(joints, dofs, markers, scaling)
        .map_err(|e| FileError::invalid(path, e.to_string()))?;
    s.texture_entries = textures;
    Ok(s)
}

/// Writes a `.skeleton` file atomically (millimetres, Skeletool layout).
pub fn write_skeleton(path: &Path, s: &Skeleton) -> Result<(), FileError> {
    s.validate()
        .map_err(|e| FileError::invalid(path, e.to_string()))?;
    let mut o = String::with_capacity(64 * 1024);
    let mm = |v: f64| to_file_units(v, MM_PER_M);
    let _ = writeln!(o, "{SKELETON_HEADER}");
    let _ = writeln!(o, "joints: {}", s.joints.len());
    for j in &s.joints {
        let kind = match j.kind {
            JointKind::Revolute => "revolute",
            JointKind::Prismatic => "prismatic",
        };
        let parent = j.parent.map_or("none", |p| s.joints[p].name.as_str());
        let _ = writeln!(
            o,
            "  {:<20} {:<9} {:<20} {} {} {} {} {} {} {}",
            j.name,
            kind,
            parent,
            mm(j.offset.x),
            mm(j.offset.y),
            mm(j.offset.z),
            j.axis.x,
            j.axis.y,
            j.axis.z,
            j.scale
        );
    }
    let _ = writeln!(o, "markers: {}", s.markers.len());
    for m in &s.markers {
        let _ = write!(
            o,
            "  {:<20} {:<20} {} {} {} {}",
            m.name,
            s.joints[m.joint].name,
            m.kind,
            mm(m.offset.x),
            mm(m.offset.y),
            mm(m.offset.z)
        );
        for e in &m.extra {
            let _ = write!(o, " {e}");
        }
        o.push('\n');
    }
    let _ = writeln!(o, "scaling joints: {}", s.scaling_joints.len());
    for l in &s.scaling_joints {
        let _ = writeln!(o, "  {l}");
    }
    let _ = writeln!(o, "dofs: {}", s.dofs.len());
    for d in &s.dofs {
        let _ = writeln!(o, "  {:<20} {}", d.name, d.targets.len());
        match d.limits {
            None => o.push_str("      nolimits\n"),
            Some((lo, hi)) => {
                let _ = writeln!(o, "      limits {lo} {hi}");
            }
        }
        for &(j, w) in &d.targets {
            let w = match s.joints[j].kind {
                JointKind::Prismatic => to_file_units(w, MM_PER_M),
                JointKind::Revolute => w,
            };
            let _ = writeln!(o, "      {:<20} {w}", s.joints[j].name);
        }
    }
    let _ = writeln!(o, "textureEntries: {}", s.texture_entries.len());
    for l in &s.texture_entries {
        let _ = writeln!(o, "  {l}");
    }
    write_atomic(path, |w| w.write_all(o.as_bytes()))
}

// ---------------------------------------------------------------- motion

/// Reads a `.motion` file.
pub fn read_motion(path: &Path) -> Result<Motion, FileError> {
    parse_motion(&read_text(path)?, path)
}

fn parse_frame_id(tok: &str, path: &Path, line: usize) -> Result<i64, FileError> {
    if let Ok(v) = tok.parse::<i64>() {
        return Ok(v);
    }
    match tok.parse::<f64>() {
        Ok(v) if v.is_finite() && v.fract() == 0.0 && v.abs() < 9.0e15 => Ok(v as i64),
        _ => Err(FileError::parse(
            path,
            line,
            "frame id",
            format!("`{tok}` is not an integer"),
        )),
    }
}

/// Parses the text of a `.motion` file: a header, then `frame_id value…` per line.
/// Every frame must have the same number of values, all finite.
pub fn parse_motion(text: &str, path: &Path) -> Result<Motion, FileError> {
    let mut c = LineCursor::new(text, path);
    check_header(&mut c, MOTION_HEADER)?;
    let mut m = Motion::new(0);
    let mut first = true;
    while let Some((n, l)) = c.next_nonblank() {
        let mut t = l.split_ascii_whitespace();
        let id = parse_frame_id(t.next().unwrap_or(""), path, n)?;
        let before = m.values.len();
        for (k, tok) in t.enumerate() {
            match tok.parse::<f64>() {
                Ok(v) if v.is_finite() => m.values.push(v),
                _ => {
                    return Err(FileError::parse(
                        path,
                        n,
                        format!("dof {k}"),
                        format!("`{tok}` is not a finite number"),
                    ));
                }
            }
        }
        let count = m.values.len() - before;
        if first {
            m.dof_count = count;
            m.values.reserve(count * 1024);
            first = false;
        } else if count != m.dof_count {
            return Err(FileError::parse(
                path,
                n,
                "frame",
                format!("{count} dof values, earlier frames have {}", m.dof_count),
            ));
        }
        m.frame_ids.push(id);
    }
    Ok(m)
}

/// Writes a `.motion` file atomically; every value must be finite.
pub fn write_motion(path: &Path, m: &Motion) -> Result<(), FileError> {
    if !m.is_consistent() {
        return Err(FileError::invalid(
            path,
            "motion has non-finite values or an inconsistent size",
        ));
    }
    write_atomic(path, |w| {
        let mut line = String::with_capacity(16 * m.dof_count + 16);
        writeln!(w, "{MOTION_HEADER}")?;
        for (i, id) in m.frame_ids.iter().enumerate() {
            line.clear();
            let _ = write!(line, "{id}");
            for v in m.frame(i) {
                let _ = write!(line, " {v}");
            }
            line.push('\n');
            w.write_all(line.as_bytes())?;
        }
        Ok(())
    })
}

// ---------------------------------------------------------------- skin

/// A Skeletool skin: bone names, the joint each bone maps to, and per-vertex weights
/// indexed by joint (not by bone).
#[derive(Debug, Clone, PartialEq)]
pub struct Skin {
    /// Bone names as in the file.
    pub bone_names: Vec<String>,
    /// The joint of every bone: the last joint whose name, up to its first `_`, equals the bone name.
    pub bone_joints: Vec<usize>,
    /// Per-vertex weights, joint indices.
    pub weights: SkinWeights,
}

/// The joint a Skeletool bone name maps to: the last joint whose name, up to its
/// first `_`, equals the bone name (`LeftArm` → `LeftArm_ry`).
pub fn bone_joint(skeleton: &Skeleton, bone: &str) -> Option<usize> {
    skeleton
        .joints
        .iter()
        .rposition(|j| j.name.split('_').next() == Some(bone))
}

/// Reads a `.skin` file against its skeleton.
pub fn read_skin(path: &Path, skeleton: &Skeleton) -> Result<Skin, FileError> {
    parse_skin(&read_text(path)?, path, skeleton)
}

/// Weight sums further than this from 1 are renormalized on read.
const SKIN_RENORMALIZE_TOLERANCE: f64 = 1e-4;

/// Parses the text of a `.skin` file against its skeleton.
///
/// Handles the glued-index quirk of Skeletool's writer: every weight but the last on
/// a line has the vertex index glued onto its digits (vertex 1000: `0.7768331000`).
/// The quirk is detected per file (at least 90 % of the lines with several weights
/// carry it; a line without it is then an error) and the index is stripped; vertices whose weights then
/// still sum further than 1e-4 from 1 are renormalized.
pub fn parse_skin(text: &str, path: &Path, skeleton: &Skeleton) -> Result<Skin, FileError> {
    let mut c = LineCursor::new(text, path);
    check_header(&mut c, SKIN_HEADER)?;
    let (n, l) = c.expect("bones")?;
    if l.trim() != "bones:" {
        return Err(c.err(n, "bones", "expected `bones:`"));
    }
    let (n, l) = c.expect("bone names")?;
    let bone_names: Vec<String> = l.split_ascii_whitespace().map(str::to_string).collect();
    let mut bone_joints = Vec::with_capacity(bone_names.len());
    for b in &bone_names {
        bone_joints.push(
            bone_joint(skeleton, b)
                .ok_or_else(|| c.err(n, "bone names", format!("no joint for bone `{b}`")))?,
        );
    }
    let (n, l) = c.expect("vertex weights")?;
    if l.trim() != "vertex weights:" {
        return Err(c.err(n, "vertex weights", "expected `vertex weights:`"));
    }
    // First pass: tokens per line, and detection of the glued index.
    let mut rows: Vec<(usize, Vec<&str>)> = Vec::new();
    let (mut multi, mut conforming) = (0usize, 0usize);
    while let Some((n, l)) = c.next_nonblank() {
        let t: Vec<&str> = l.split_ascii_whitespace().collect();
        if t.len().is_multiple_of(2) {
            return Err(c.err(n, "vertex weights", "expected `vertex (bone weight)*`"));
        }
        if t.len() >= 5 {
            multi += 1;
            if is_glued(&t) {
                conforming += 1;
            }
        }
        rows.push((n, t));
    }
    // Glued when (nearly) every line with several weights carries the glued index;
    // then a line without it is an error rather than a silent positional parse.
    let glued = multi > 0 && conforming * 10 >= multi * 9;
    let mut lists: Vec<Vec<(u32, f32)>> = Vec::with_capacity(rows.len());
    for (v, (n, t)) in rows.iter().enumerate() {
        let n = *n;
        let idx = parse_usize(Some(t[0]), path, n, "vertex index")?;
        if idx != v {
            return Err(c.err(
                n,
                "vertex index",
                format!("expected vertex {v}, found {idx}"),
            ));
        }
        let pairs = (t.len() - 1) / 2;
        if glued && pairs >= 2 && !is_glued(t) {
            return Err(c.err(
                n,
                "weight",
                format!("a weight lacks the glued vertex index `{}`", t[0]),
            ));
        }
        let mut list = Vec::with_capacity(pairs);
        let mut sum = 0.0f64;
        for k in 0..pairs {
            let b = parse_usize(Some(t[1 + 2 * k]), path, n, "bone index")?;
            let j = *bone_joints.get(b).ok_or_else(|| {
                c.err(
                    n,
                    "bone index",
                    format!("bone {b} out of range ({} bones)", bone_names.len()),
                )
            })?;
            let mut w = t[2 + 2 * k];
            if glued && k + 1 < pairs {
                w = &w[..w.len() - t[0].len()];
            }
            let wv: f32 = match w.parse::<f32>() {
                Ok(x) if x.is_finite() && x >= 0.0 => x,
                _ => {
                    return Err(c.err(n, "weight", format!("`{w}` is not a non-negative number")));
                }
            };
            sum += wv as f64;
            list.push((j as u32, wv));
        }
        if sum > 0.0 && (sum - 1.0).abs() > SKIN_RENORMALIZE_TOLERANCE {
            for e in &mut list {
                e.1 = (e.1 as f64 / sum) as f32;
            }
        }
        lists.push(list);
    }
    Ok(Skin {
        bone_names,
        bone_joints,
        weights: SkinWeights::from_lists(&lists),
    })
}

/// True when every weight but the last on a tokenized skin line ends with the
/// line's vertex index.
fn is_glued(t: &[&str]) -> bool {
    let pairs = (t.len() - 1) / 2;
    (0..pairs.saturating_sub(1)).all(|k| {
        let w = t[2 + 2 * k];
        w.len() > t[0].len() && w.ends_with(t[0])
    })
}

/// Writes a `.skin` file atomically, reproducing Skeletool's glued-index layout so
/// Skeletool tools and [`parse_skin`] read it back identically.
pub fn write_skin(path: &Path, skin: &Skin) -> Result<(), FileError> {
    if skin.bone_names.len() != skin.bone_joints.len() {
        return Err(FileError::invalid(
            path,
            "bone_names and bone_joints differ in length",
        ));
    }
    let mut bone_of: HashMap<usize, usize> = HashMap::new();
    for (b, &j) in skin.bone_joints.iter().enumerate() {
        bone_of.entry(j).or_insert(b);
    }
    let mut o = String::with_capacity(64 * skin.weights.vertex_count() + 1024);
    let _ = writeln!(o, "{SKIN_HEADER}");
    o.push_str("bones:\n  ");
    for b in &skin.bone_names {
        let _ = write!(o, " {b}");
    }
    o.push_str(" \nvertex weights:\n");
    for v in 0..skin.weights.vertex_count() {
        let (joints, weights) = skin.weights.influences(v);
        let _ = write!(o, "{v}");
        for (k, (&j, &w)) in joints.iter().zip(weights).enumerate() {
            let b = bone_of.get(&(j as usize)).ok_or_else(|| {
                FileError::invalid(path, format!("vertex {v}: joint {j} is not a bone"))
            })?;
            if !(w.is_finite() && w >= 0.0) {
                return Err(FileError::invalid(
                    path,
                    format!("vertex {v}: invalid weight {w}"),
                ));
            }
            let _ = write!(o, " {b} {w}");
            if k + 1 < joints.len() {
                let _ = write!(o, "{v}");
            }
        }
        o.push('\n');
    }
    write_atomic(path, |w| w.write_all(o.as_bytes()))
}

// ---------------------------------------------------------------- character

/// The contents of a `.character` file: the paths it names, as written (relative
/// to the file's folder unless absolute).
#[derive(Debug, Clone, PartialEq)]
pub struct CharacterFile {
    /// The `.skeleton` file.
    pub skeleton: PathBuf,
    /// The mesh (OBJ) file.
    pub mesh: PathBuf,
    /// The `.skin` file.
    pub skin: PathBuf,
    /// The `.motion` file whose first frame is the rest (canonical) pose.
    pub pose: PathBuf,
}

/// A loaded character. The mesh is not loaded here (the geometry crate reads OBJ
/// files): `mesh_path` says where it is.
#[derive(Debug, Clone, PartialEq)]
pub struct Character {
    /// The skeleton.
    pub skeleton: Skeleton,
    /// The skinning weights.
    pub skin: Skin,
    /// The rest pose: first frame of the `pose` motion file.
    pub rest_pose: Vec<f64>,
    /// The mesh file, resolved against the `.character` file's folder.
    pub mesh_path: PathBuf,
    /// The `.skeleton` file, resolved the same way.
    pub skeleton_path: PathBuf,
}

/// Parses the text of a `.character` file: a header, then `skeleton`, `mesh`, `skin`
/// and `pose` keys, each followed by an indented path line.
pub fn parse_character(text: &str, path: &Path) -> Result<CharacterFile, FileError> {
    let mut c = LineCursor::new(text, path);
    check_header(&mut c, CHARACTER_HEADER)?;
    let mut found: [Option<PathBuf>; 4] = Default::default();
    const KEYS: [&str; 4] = ["skeleton", "mesh", "skin", "pose"];
    while let Some((n, l)) = c.next_nonblank() {
        let key = l.trim();
        let Some(k) = KEYS.iter().position(|&x| x == key) else {
            return Err(c.err(n, "key", format!("unknown key `{key}`")));
        };
        if found[k].is_some() {
            return Err(c.err(n, key, "given twice"));
        }
        let (_, v) = c.expect(key)?;
        let v = v.trim();
        if KEYS.contains(&v) {
            return Err(c.err(n + 1, key, "missing path"));
        }
        found[k] = Some(PathBuf::from(v));
    }
    let [skeleton, mesh, skin, pose] = found;
    let missing = |k: &str| FileError::invalid(path, format!("no `{k}` entry"));
    Ok(CharacterFile {
        skeleton: skeleton.ok_or_else(|| missing("skeleton"))?,
        mesh: mesh.ok_or_else(|| missing("mesh"))?,
        skin: skin.ok_or_else(|| missing("skin"))?,
        pose: pose.ok_or_else(|| missing("pose"))?,
    })
}

/// Reads a `.character` file and the skeleton, skin and rest pose it names.
pub fn read_character(path: &Path) -> Result<Character, FileError> {
    let f = parse_character(&read_text(path)?, path)?;
    let dir = path.parent().unwrap_or(Path::new(""));
    let skeleton_path = dir.join(&f.skeleton);
    let skeleton = read_skeleton(&skeleton_path)?;
    let skin_path = dir.join(&f.skin);
    let skin = read_skin(&skin_path, &skeleton)?;
    let pose_path = dir.join(&f.pose);
    let motion = read_motion(&pose_path)?;
    let rest_pose = motion
        .get(0)
        .ok_or_else(|| FileError::invalid(&pose_path, "the pose file has no frame"))?
        .to_vec();
    if rest_pose.len() != skeleton.dofs.len() {
        return Err(FileError::invalid(
            &pose_path,
            format!(
                "the pose has {} values, the skeleton {} dofs",
                rest_pose.len(),
                skeleton.dofs.len()
            ),
        ));
    }
    Ok(Character {
        skeleton,
        skin,
        rest_pose,
        mesh_path: dir.join(&f.mesh),
        skeleton_path,
    })
}

/// Writes only the `.character` index file naming the given paths.
pub fn write_character_file(path: &Path, f: &CharacterFile) -> Result<(), FileError> {
    let mut o = String::new();
    let _ = writeln!(o, "{CHARACTER_HEADER}");
    for (k, p) in [
        ("skeleton", &f.skeleton),
        ("mesh", &f.mesh),
        ("skin", &f.skin),
        ("pose", &f.pose),
    ] {
        let s = p.to_string_lossy();
        if s.trim().is_empty() || s.trim() != s || s.contains('\n') {
            return Err(FileError::invalid(
                path,
                format!("{k} path `{s}` cannot be written"),
            ));
        }
        let _ = writeln!(o, "{k}\n  {s}");
    }
    write_atomic(path, |w| w.write_all(o.as_bytes()))
}

/// Writes a character: `<stem>.skeleton`, `<stem>.skin` and `<stem>.motion` (the rest
/// pose) next to `path`, then the `.character` file naming them and the mesh path
/// (relative to `path`'s folder when it lies inside it).
pub fn write_character(path: &Path, ch: &Character) -> Result<(), FileError> {
    let dir = path.parent().unwrap_or(Path::new(""));
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "character".into());
    let files = CharacterFile {
        skeleton: PathBuf::from(format!("{stem}.skeleton")),
        skin: PathBuf::from(format!("{stem}.skin")),
        pose: PathBuf::from(format!("{stem}.motion")),
        mesh: ch
            .mesh_path
            .strip_prefix(dir)
            .ok()
            .filter(|p| !p.as_os_str().is_empty() && !dir.as_os_str().is_empty())
            .map(Path::to_path_buf)
            .unwrap_or_else(|| ch.mesh_path.clone()),
    };
    write_skeleton(&dir.join(&files.skeleton), &ch.skeleton)?;
    write_skin(&dir.join(&files.skin), &ch.skin)?;
    write_motion(&dir.join(&files.pose), &Motion::from_pose(&ch.rest_pose))?;
    write_character_file(path, &files)
}
