//! Retargeting: a motion recorded on one skeleton (usually a BVH clip) mapped onto
//! another skeleton by joint names and rest-pose alignment (docs/retarget.md).
//!
//! Both skeletons are cut into *segments*: chains of zero-offset single-axis joints
//! that together form one anatomical joint (a BVH joint's channel chain, a Skeletool
//! `LeftArm_abd, LeftArm_flex, LeftArm_twist` chain). Segments are paired by name
//! (a user map first, then built-in aliases). For every paired segment the source's
//! world rotation relative to its rest pose is transferred to the target after
//! aligning the two rest poses bone by bone; the target's DOF values are then solved
//! chain by chain (damped Gauss–Newton on the chain's single-axis DOFs), parents
//! first, so a child compensates what its parent's DOFs could not reproduce.

use crate::bvh::BvhFile;
use crate::model::{JointKind, Skeleton};
use crate::motion::Motion;
use glam::{DMat3, DQuat, DVec3};
use std::path::{Path, PathBuf};
use vinecs_geometry::FileError;
use vinecs_geometry::io::read_text;

/// Why a motion could not be retargeted; every variant names the file at fault.
#[derive(Debug, thiserror::Error)]
pub enum RetargetError {
    /// A file was unreadable or malformed.
    #[error(transparent)]
    File(#[from] FileError),
    /// A name map line names a joint the skeleton does not have.
    #[error("{}: line {line}: the {which} skeleton has no joint `{joint}`", file.display())]
    UnknownJoint {
        /// The name map file.
        file: PathBuf,
        /// Line of the entry.
        line: usize,
        /// `source` or `target`.
        which: &'static str,
        /// The name as written.
        joint: String,
    },
    /// No joint of the source pairs with a joint of the target.
    #[error(
        "{}: no joint maps onto the target skeleton (source joints: {source_joints}; target joints: {target_joints}); give a name map (--map)",
        file.display()
    )]
    NothingMapped {
        /// The source motion file.
        file: PathBuf,
        /// The source's segment names.
        source_joints: String,
        /// The target's segment names.
        target_joints: String,
    },
    /// A frame holds a value that cannot be retargeted.
    #[error("{}: frame {frame}: joint `{joint}`: {what}", file.display())]
    BadFrame {
        /// The source motion file.
        file: PathBuf,
        /// Index of the source frame.
        frame: usize,
        /// The joint (source or target) at fault.
        joint: String,
        /// What is wrong.
        what: String,
    },
    /// The inputs do not fit together.
    #[error("{}: {message}", file.display())]
    Invalid {
        /// The file at fault.
        file: PathBuf,
        /// What is wrong.
        message: String,
    },
}

/// A user-supplied list of `source joint = target joint` pairs, applied before the aliases.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct NameMap {
    /// The file the map came from (names it in errors).
    pub file: PathBuf,
    /// `(line, source name, target name)` in file order.
    pub pairs: Vec<(usize, String, String)>,
}

impl NameMap {
    /// Reads a name map: one `Source = "Target"` per line (TOML key/value syntax, quotes
    /// optional), `#` comments and `[section]` headers ignored.
    pub fn read(path: &Path) -> Result<Self, RetargetError> {
        Self::parse(&read_text(path)?, path)
    }

    /// Parses the text of a name map (`path` names it in errors).
    pub fn parse(text: &str, path: &Path) -> Result<Self, RetargetError> {
        let unquote = |s: &str| {
            let s = s.trim();
            s.strip_prefix('"')
                .and_then(|s| s.strip_suffix('"'))
                .unwrap_or(s)
                .to_string()
        };
        let mut pairs = Vec::new();
        for (i, raw) in text.lines().enumerate() {
            // A `#` inside quotes would be part of a name; joint names never hold one.
            let line = raw.split('#').next().unwrap_or("").trim();
            if line.is_empty() || line.starts_with('[') {
                continue;
            }
            let Some((k, v)) = line.split_once('=') else {
                return Err(FileError::parse(
                    path,
                    i + 1,
                    "name map",
                    format!("expected `source = \"target\"`, found `{line}`"),
                )
                .into());
            };
            let (k, v) = (unquote(k), unquote(v));
            if k.is_empty() || v.is_empty() {
                return Err(FileError::parse(path, i + 1, "name map", "empty joint name").into());
            }
            pairs.push((i + 1, k, v));
        }
        Ok(NameMap {
            file: path.to_path_buf(),
            pairs,
        })
    }
}

/// How to retarget.
#[derive(Debug, Clone, PartialEq)]
pub struct RetargetOptions {
    /// Pairs applied before the built-in aliases.
    pub names: Option<NameMap>,
    /// Source frames to retarget, in order (default: all).
    pub frames: Option<Vec<usize>>,
    /// Put the first retargeted frame's root over the target's rest root position
    /// (horizontally); otherwise the root follows the scaled source trajectory.
    pub recentre: bool,
    /// When set, the horizontal root travel is shrunk (towards the first frame's
    /// position) so that no frame is further than this many metres from it.
    pub max_horizontal_travel: Option<f64>,
    /// Clamp solved DOF values to the target's DOF limits.
    pub respect_limits: bool,
}

impl Default for RetargetOptions {
    fn default() -> Self {
        RetargetOptions {
            names: None,
            frames: None,
            recentre: false,
            max_horizontal_travel: None,
            respect_limits: true,
        }
    }
}

/// A pair of corresponding bones: a mapped segment and its mapped child (or its end),
/// as joint indices in each skeleton. Their world directions should agree.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct BonePair {
    /// Source joint the bone starts at.
    pub source: usize,
    /// Source joint the bone ends at.
    pub source_end: usize,
    /// Target joint the bone starts at.
    pub target: usize,
    /// Target joint the bone ends at.
    pub target_end: usize,
}

/// One paired segment.
#[derive(Debug, Clone, PartialEq)]
pub struct MappedJoint {
    /// The source segment's name.
    pub source: String,
    /// The target segment's name.
    pub target: String,
    /// `map` (user map) or the alias part it resolved to, e.g. `left upleg`.
    pub how: String,
}

/// A retargeted motion and what the mapping did.
#[derive(Debug, Clone, PartialEq)]
pub struct Retargeted {
    /// Target DOF values, one frame per selected source frame (frame ids 0..).
    pub motion: Motion,
    /// The source frame of every output frame.
    pub source_frames: Vec<usize>,
    /// Paired segments, in target order.
    pub mapped: Vec<MappedJoint>,
    /// Target segments that move but were not paired (kept at their rest values).
    pub unmapped_target: Vec<String>,
    /// Source segments that were not paired (ignored).
    pub unmapped_source: Vec<String>,
    /// Bones whose directions the retargeting transfers (used by checks).
    pub bones: Vec<BonePair>,
    /// Factor applied to the source root trajectory (ratio of leg lengths or hip heights).
    pub root_scale: f64,
}

/// Evenly spaced source frames: `range` (default all) resampled to `fps` when given
/// (nearest frame at times k / fps), else every frame.
pub fn sample_frames(
    frame_count: usize,
    frame_time: f64,
    range: Option<std::ops::Range<usize>>,
    fps: Option<f64>,
) -> Vec<usize> {
    let range = range.unwrap_or(0..frame_count);
    let end = range.end.min(frame_count);
    match fps {
        Some(fps) if fps > 0.0 && frame_time > 0.0 => {
            let step = 1.0 / (fps * frame_time);
            (0..)
                .map(|k| range.start + (k as f64 * step).round() as usize)
                .take_while(|&f| f < end)
                .collect()
        }
        _ => (range.start..end).collect(),
    }
}

/// `n` source frames spread evenly over the fraction `from..to` of a clip of
/// `frame_count` frames (the synth presets take train and test from different parts).
pub fn clip_part(frame_count: usize, from: f64, to: f64, n: usize) -> Vec<usize> {
    let a = (from.clamp(0.0, 1.0) * frame_count as f64).floor() as usize;
    let b = ((to.clamp(0.0, 1.0) * frame_count as f64).floor() as usize).min(frame_count);
    if b <= a || n == 0 {
        return Vec::new();
    }
    let span = (b - a) as f64;
    (0..n)
        .map(|k| (a + (k as f64 * span / n as f64).floor() as usize).min(b - 1))
        .collect()
}

/// Reads a BVH clip (degrees; units converted to metres by
/// [`BvhFile::infer_units_to_metres`]) and retargets it onto `target`, whose rest pose
/// is `target_rest`.
pub fn retarget_bvh_file(
    path: &Path,
    target: &Skeleton,
    target_rest: &[f64],
    options: &RetargetOptions,
) -> Result<Retargeted, RetargetError> {
    let bvh = crate::bvh::read_bvh(path)?;
    retarget_bvh(&bvh, path, target, target_rest, options)
}

/// Retargets a parsed BVH clip (`path` names it in errors); the clip's rest pose is its
/// all-zero channel pose.
pub fn retarget_bvh(
    bvh: &BvhFile,
    path: &Path,
    target: &Skeleton,
    target_rest: &[f64],
    options: &RetargetOptions,
) -> Result<Retargeted, RetargetError> {
    let (source, motion) =
        bvh.to_skeleton(bvh.infer_units_to_metres())
            .map_err(|e| RetargetError::Invalid {
                file: path.to_path_buf(),
                message: format!("BVH hierarchy: {e}"),
            })?;
    let rest = source.zero_pose();
    retarget(&source, &motion, &rest, path, target, target_rest, options)
}

// ------------------------------------------------------------------ segments

/// A chain of zero-offset joints forming one anatomical joint.
#[derive(Debug, Clone)]
struct Segment {
    joints: Vec<usize>,
    /// Name used in reports: the chain's common name.
    name: String,
    /// Names tried for aliases and map entries, best first.
    candidates: Vec<String>,
    /// Index of the parent segment.
    parent: Option<usize>,
}

impl Segment {
    fn last(&self) -> usize {
        *self.joints.last().expect("segments are never empty")
    }
}

fn segments(sk: &Skeleton) -> (Vec<Segment>, Vec<usize>) {
    let n = sk.joints.len();
    let child_count: Vec<usize> = {
        let mut c = vec![0; n];
        for j in &sk.joints {
            if let Some(p) = j.parent {
                c[p] += 1;
            }
        }
        c
    };
    let mut seg_of = vec![0usize; n];
    let mut segs: Vec<Segment> = Vec::new();
    for (i, j) in sk.joints.iter().enumerate() {
        match j.parent {
            Some(p) if j.offset == DVec3::ZERO && child_count[p] == 1 => {
                seg_of[i] = seg_of[p];
                segs[seg_of[p]].joints.push(i);
            }
            p => {
                seg_of[i] = segs.len();
                segs.push(Segment {
                    joints: vec![i],
                    name: String::new(),
                    candidates: Vec::new(),
                    parent: p.map(|p| seg_of[p]),
                });
            }
        }
    }
    for s in &mut segs {
        let names: Vec<&str> = s
            .joints
            .iter()
            .map(|&j| sk.joints[j].name.as_str())
            .collect();
        let last = *names.last().expect("non-empty");
        let mut lcp = names[0].to_string();
        for n in &names[1..] {
            let k = lcp
                .char_indices()
                .zip(n.chars())
                .find(|((_, a), b)| a != b)
                .map_or(lcp.len().min(n.len()), |((i, _), _)| i);
            lcp.truncate(k);
        }
        let lcp = lcp.trim_end_matches(['_', '.', ' ', '-']).to_string();
        let mut cands = vec![last.to_string()];
        if !lcp.is_empty() {
            cands.push(lcp.clone());
        }
        // Skeletool bone names: the name without its last `_` part (`LeftLeg_flex` →
        // `LeftLeg`, `calf_l_x` → `calf_l`), then the part before the first `_`.
        for n in names.iter().rev() {
            for head in [n.rsplit_once('_'), n.split_once('_')]
                .into_iter()
                .flatten()
                .map(|(h, _)| h)
            {
                if head.len() > 1 {
                    cands.push(head.to_string());
                }
            }
        }
        cands.extend(names.iter().rev().map(|n| n.to_string()));
        cands.dedup();
        // A BVH chain's last joint carries the name (`Hips_Xposition … Hips`); a
        // Skeletool chain shares a prefix (`LeftArm_abd … LeftArm_twist` → `LeftArm`).
        s.name = if lcp.len() > 1 && !names.contains(&lcp.as_str()) {
            lcp
        } else if names.len() == 1
            && let Some((head, _)) = last.rsplit_once('_')
            && head.len() > 1
        {
            head.to_string()
        } else {
            last.to_string()
        };
        s.candidates = cands;
    }
    (segs, seg_of)
}

// ------------------------------------------------------------------ names

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Side {
    Centre,
    Left,
    Right,
}

/// `(side, lower-case alphanumeric base)` of a joint name: namespaces (`mixamorig:`)
/// dropped, side markers (`Left*`, `L_*`, `*_l`, CMU's `LHipJoint`) taken out.
fn normalize(name: &str) -> (Side, String) {
    let name = name.rsplit(':').next().unwrap_or(name);
    let mut side = Side::Centre;
    let mut rest = name.to_string();
    for (p, s) in [
        ("Left", Side::Left),
        ("left", Side::Left),
        ("Right", Side::Right),
        ("right", Side::Right),
    ] {
        if let Some(r) = name.strip_prefix(p) {
            side = s;
            rest = r.to_string();
            break;
        }
    }
    if side == Side::Centre {
        let tokens: Vec<&str> = name
            .split(['_', '.', ' ', '-'])
            .filter(|t| !t.is_empty())
            .collect();
        let side_of = |t: &str| match t {
            "L" | "l" | "left" | "Left" => Some(Side::Left),
            "R" | "r" | "right" | "Right" => Some(Side::Right),
            _ => None,
        };
        if let Some(k) = tokens.iter().position(|t| side_of(t).is_some())
            && tokens.len() > 1
        {
            side = side_of(tokens[k]).expect("checked");
            rest = tokens
                .iter()
                .enumerate()
                .filter(|&(i, _)| i != k)
                .map(|(_, t)| *t)
                .collect();
        } else {
            let mut cs = name.chars();
            if let (Some(c0), Some(c1)) = (cs.next(), cs.next())
                && (c0 == 'L' || c0 == 'R')
                && c1.is_ascii_uppercase()
            {
                side = if c0 == 'L' { Side::Left } else { Side::Right };
                rest = name[1..].to_string();
            }
        }
    }
    let base = rest
        .chars()
        .filter(|c| c.is_ascii_alphanumeric())
        .collect::<String>()
        .to_ascii_lowercase();
    (side, base)
}

/// The alias parts, in resolution order (a segment serves one part): each with the
/// bases that name it, best first. `arm` comes before `clavicle` so that a skeleton
/// with `Collar` + `Shoulder` (the shoulder is the upper arm) and one with
/// `Shoulder` + `Arm` (the shoulder is the clavicle) both resolve.
const PARTS: [(&str, bool, &[&str]); 13] = [
    ("hips", false, &["hips", "pelvis", "hip"]),
    (
        "spine",
        false,
        &["spine", "lowerback", "abdomen", "spine01"],
    ),
    (
        "chest",
        false,
        &[
            "chest",
            "spine2",
            "spine1",
            "upperchest",
            "spine03",
            "spine02",
            "thorax",
        ],
    ),
    ("neck", false, &["neck", "neck1", "neck01"]),
    ("head", false, &["head"]),
    ("arm", true, &["upperarm", "arm", "humerus", "shoulder"]),
    ("clavicle", true, &["collar", "clavicle", "shoulder"]),
    ("forearm", true, &["forearm", "lowerarm", "elbow"]),
    ("hand", true, &["hand", "wrist"]),
    (
        "upleg",
        true,
        &["upleg", "upperleg", "thigh", "hip", "femur"],
    ),
    ("leg", true, &["leg", "lowerleg", "knee", "shin", "calf"]),
    ("foot", true, &["foot", "ankle"]),
    ("toe", true, &["toebase", "toe", "toes", "ball"]),
];

fn is_alias(base: &str) -> bool {
    PARTS.iter().any(|(_, _, names)| names.contains(&base))
}

/// The `(side, base)` key of a segment: its first candidate name that is an alias.
fn segment_key(s: &Segment) -> Option<(Side, String)> {
    s.candidates
        .iter()
        .map(|c| normalize(c))
        .find(|(_, b)| is_alias(b))
}

/// Segment of every resolved part `(part name, side)` in a skeleton; `used` marks
/// segments already taken (by the user map).
fn resolve_parts(segs: &[Segment], movable: &[bool], used: &mut [bool]) -> Vec<(String, usize)> {
    // Segments no DOF moves (end sites, `HeadEE`) take no part: `LeftHand_End` is not a hand.
    let keys: Vec<Option<(Side, String)>> = segs
        .iter()
        .zip(movable)
        .map(|(s, &m)| if m { segment_key(s) } else { None })
        .collect();
    let mut out = Vec::new();
    for (part, sided, bases) in PARTS {
        let sides: &[Side] = if sided {
            &[Side::Left, Side::Right]
        } else {
            &[Side::Centre]
        };
        for &side in sides {
            let found = bases.iter().find_map(|b| {
                (0..segs.len()).find(|&s| {
                    !used[s]
                        && keys[s]
                            .as_ref()
                            .is_some_and(|(sd, kb)| *sd == side && kb == b)
                })
            });
            if let Some(s) = found {
                used[s] = true;
                let label = match side {
                    Side::Centre => part.to_string(),
                    Side::Left => format!("left {part}"),
                    Side::Right => format!("right {part}"),
                };
                out.push((label, s));
            }
        }
    }
    out
}

fn find_segment(sk: &Skeleton, segs: &[Segment], seg_of: &[usize], name: &str) -> Option<usize> {
    segs.iter()
        .position(|s| s.name == name || s.candidates.iter().any(|c| c == name))
        .or_else(|| sk.joint_index(name).map(|j| seg_of[j]))
}

// ------------------------------------------------------------------ rotations

/// The rotation `A` minimizing Σ |A t_i − s_i|² (Horn's quaternion method, largest
/// eigenvector by power iteration); the minimal rotation for one direction.
fn align(target_dirs: &[DVec3], source_dirs: &[DVec3]) -> DQuat {
    let pairs: Vec<(DVec3, DVec3)> = target_dirs
        .iter()
        .zip(source_dirs)
        .filter_map(|(t, s)| Some((t.try_normalize()?, s.try_normalize()?)))
        .collect();
    let Some(&(t0, s0)) = pairs.first() else {
        return DQuat::IDENTITY;
    };
    let spread = pairs
        .iter()
        .map(|(t, _)| t.cross(t0).length())
        .fold(0.0, f64::max);
    let minimal = DQuat::from_rotation_arc(t0, s0);
    if pairs.len() < 2 || spread < 0.2 {
        return minimal;
    }
    // M = Σ s tᵀ; Horn's symmetric 4×4 matrix N, whose top eigenvector is the rotation.
    let mut m = [[0.0f64; 3]; 3];
    for (t, s) in &pairs {
        let (t, s) = (t.to_array(), s.to_array());
        for a in 0..3 {
            for b in 0..3 {
                m[a][b] += t[a] * s[b];
            }
        }
    }
    let (sxx, sxy, sxz) = (m[0][0], m[0][1], m[0][2]);
    let (syx, syy, syz) = (m[1][0], m[1][1], m[1][2]);
    let (szx, szy, szz) = (m[2][0], m[2][1], m[2][2]);
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    // Shift to make N positive definite, so power iteration finds the largest eigenvalue.
    let shift = pairs.len() as f64 * 2.0;
    let q0 = minimal;
    let mut v = [q0.w, q0.x, q0.y, q0.z];
    for _ in 0..500 {
        let mut w = [0.0; 4];
        for a in 0..4 {
            w[a] = shift * v[a] + (0..4).map(|b| n[a][b] * v[b]).sum::<f64>();
        }
        let len = w.iter().map(|x| x * x).sum::<f64>().sqrt();
        if len <= 0.0 {
            return minimal;
        }
        v = w.map(|x| x / len);
    }
    DQuat::from_xyzw(v[1], v[2], v[3], v[0]).normalize()
}

/// Rotation vector (axis × angle) of a rotation matrix.
fn log_rotation(m: DMat3) -> DVec3 {
    let q = DQuat::from_mat3(&m).normalize();
    let q = if q.w < 0.0 { -q } else { q };
    let (axis, angle) = q.to_axis_angle();
    if angle.abs() < 1e-15 {
        DVec3::ZERO
    } else {
        axis * angle
    }
}

/// Solves `a x = b` (n ≤ a dozen) by Gaussian elimination with partial pivoting.
fn solve_dense(mut a: Vec<Vec<f64>>, mut b: Vec<f64>) -> Option<Vec<f64>> {
    let n = b.len();
    for c in 0..n {
        let p = (c..n).max_by(|&i, &k| a[i][c].abs().total_cmp(&a[k][c].abs()))?;
        if a[p][c].abs() < 1e-300 {
            return None;
        }
        a.swap(c, p);
        b.swap(c, p);
        for r in c + 1..n {
            let f = a[r][c] / a[c][c];
            let (top, bottom) = a.split_at_mut(r);
            for (x, y) in bottom[0][c..].iter_mut().zip(&top[c][c..]) {
                *x -= f * y;
            }
            b[r] -= f * b[c];
        }
    }
    let mut x = vec![0.0; n];
    for r in (0..n).rev() {
        let s: f64 = (r + 1..n).map(|k| a[r][k] * x[k]).sum();
        x[r] = (b[r] - s) / a[r][r];
    }
    Some(x)
}

// ------------------------------------------------------------------ chain solve

/// One target segment's solve: its chain joints, the DOFs it decides, what drives each joint.
struct ChainSolver<'a> {
    sk: &'a Skeleton,
    chain: Vec<usize>,
    /// DOFs decided by this chain.
    dofs: Vec<usize>,
    /// For every chain joint: `(dof, weight)` of every DOF driving it.
    drivers: Vec<Vec<(usize, f64)>>,
    /// Solve for the end position too (the root chain).
    position: bool,
    limits: bool,
}

impl ChainSolver<'_> {
    /// World transforms of the chain joints for a pose, given the parent's world transform.
    fn fk(&self, parent: glam::DAffine3, pose: &[f64]) -> Vec<glam::DAffine3> {
        let mut g = parent;
        let mut out = Vec::with_capacity(self.chain.len());
        for (k, &j) in self.chain.iter().enumerate() {
            let joint = &self.sk.joints[j];
            let param: f64 = self.drivers[k].iter().map(|&(d, w)| w * pose[d]).sum();
            let axis = joint.axis.normalize();
            let mut local = match joint.kind {
                JointKind::Revolute => glam::DAffine3::from_axis_angle(axis, param),
                JointKind::Prismatic => glam::DAffine3::from_translation(axis * param),
            };
            local.translation += joint.scale * joint.offset;
            g *= local;
            out.push(g);
        }
        out
    }

    fn residual(&self, g_end: &glam::DAffine3, rot: DMat3, pos: DVec3) -> Vec<f64> {
        let e = log_rotation(rot * g_end.matrix3.transpose());
        let mut r = e.to_array().to_vec();
        if self.position {
            r.extend((pos - g_end.translation).to_array());
        }
        r
    }

    /// Damped Gauss–Newton from the values in `pose`; writes the solution into `pose`
    /// and returns the final rotation error (radians) plus position error (metres).
    fn solve(
        &self,
        parent: glam::DAffine3,
        rot: DMat3,
        pos: DVec3,
        pose: &mut [f64],
        iterations: usize,
    ) -> f64 {
        let n = self.dofs.len();
        let cost_of = |r: &[f64]| r.iter().map(|x| x * x).sum::<f64>();
        let mut g = self.fk(parent, pose);
        let mut r = self.residual(g.last().expect("chain"), rot, pos);
        let mut cost = cost_of(&r);
        let mut mu = 1e-4;
        for _ in 0..iterations {
            if cost < 1e-24 || n == 0 {
                break;
            }
            let end = g.last().expect("chain").translation;
            // Geometric Jacobian: a revolute joint turns the end about its world axis.
            let mut jac = vec![vec![0.0; n]; r.len()];
            for (c, &d) in self.dofs.iter().enumerate() {
                let mut col_r = DVec3::ZERO;
                let mut col_p = DVec3::ZERO;
                for (k, &j) in self.chain.iter().enumerate() {
                    let Some(&(_, w)) = self.drivers[k].iter().find(|(dd, _)| *dd == d) else {
                        continue;
                    };
                    let joint = &self.sk.joints[j];
                    let axis = g[k].matrix3 * joint.axis.normalize();
                    match joint.kind {
                        JointKind::Revolute => {
                            col_r += w * axis;
                            col_p += w * axis.cross(end - g[k].translation);
                        }
                        JointKind::Prismatic => col_p += w * axis,
                    }
                }
                let col: Vec<f64> = col_r
                    .to_array()
                    .into_iter()
                    .chain(col_p.to_array())
                    .collect();
                for (row, v) in jac.iter_mut().zip(col) {
                    row[c] = v;
                }
            }
            let mut h = vec![vec![0.0; n]; n];
            let mut grad = vec![0.0; n];
            for (row, &ri) in jac.iter().zip(&r) {
                for a in 0..n {
                    grad[a] += row[a] * ri;
                    for b in 0..n {
                        h[a][b] += row[a] * row[b];
                    }
                }
            }
            let mut improved = false;
            for _ in 0..8 {
                let mut hd = h.clone();
                for (a, row) in hd.iter_mut().enumerate() {
                    row[a] += mu * (h[a][a] + 1e-9);
                }
                let Some(step) = solve_dense(hd, grad.clone()) else {
                    mu *= 10.0;
                    continue;
                };
                let mut trial = pose.to_vec();
                for (c, &d) in self.dofs.iter().enumerate() {
                    trial[d] += step[c];
                    if self.limits
                        && let Some((lo, hi)) = self.sk.dofs[d].limits
                    {
                        trial[d] = trial[d].clamp(lo.min(hi), hi.max(lo));
                    }
                }
                let gt = self.fk(parent, &trial);
                let rt = self.residual(gt.last().expect("chain"), rot, pos);
                let ct = cost_of(&rt);
                if ct < cost {
                    let small = step.iter().all(|s| s.abs() < 1e-12);
                    pose.copy_from_slice(&trial);
                    (g, r, cost) = (gt, rt, ct);
                    mu = (mu * 0.3).max(1e-12);
                    improved = !small;
                    break;
                }
                mu *= 10.0;
            }
            if !improved {
                break;
            }
        }
        cost.sqrt()
    }
}

// ------------------------------------------------------------------ retarget

fn rest_transforms(
    sk: &Skeleton,
    rest: &[f64],
    file: &Path,
    which: &str,
) -> Result<Vec<glam::DAffine3>, RetargetError> {
    sk.global_transforms(rest)
        .map_err(|e| RetargetError::Invalid {
            file: file.to_path_buf(),
            message: format!("the {which} rest pose: {e}"),
        })
}

/// The first joints below a segment that are off its position (its child segments'
/// first joints), for a bone direction when no mapped child exists.
fn end_points(segs: &[Segment], s: usize, g: &[glam::DAffine3]) -> Option<(usize, DVec3)> {
    let here = g[segs[s].last()].translation;
    let kids: Vec<usize> = (0..segs.len())
        .filter(|&k| segs[k].parent == Some(s))
        .collect();
    let mut sum = DVec3::ZERO;
    let mut first = None;
    for &k in &kids {
        let j = segs[k].joints[0];
        let d = g[j].translation - here;
        if d.length() > 1e-9 {
            sum += d;
            first.get_or_insert(j);
        }
    }
    first.map(|j| (j, sum))
}

/// Retargets `motion` (on `source`, whose rest pose is `source_rest`) onto `target`
/// (rest pose `target_rest`); `source_file` names the source in errors. See the module
/// documentation for the method.
#[allow(clippy::too_many_arguments)]
pub fn retarget(
    source: &Skeleton,
    motion: &Motion,
    source_rest: &[f64],
    source_file: &Path,
    target: &Skeleton,
    target_rest: &[f64],
    options: &RetargetOptions,
) -> Result<Retargeted, RetargetError> {
    let file = source_file.to_path_buf();
    let invalid = |message: String| RetargetError::Invalid {
        file: file.clone(),
        message,
    };
    if motion.dof_count != source.dofs.len()
        || motion.values.len() != motion.len() * motion.dof_count
    {
        return Err(invalid(format!(
            "the motion has {} DOFs per frame, the source skeleton {}",
            motion.dof_count,
            source.dofs.len()
        )));
    }
    if target_rest.len() != target.dofs.len() {
        return Err(invalid(format!(
            "the target rest pose has {} values, the target skeleton {} DOFs",
            target_rest.len(),
            target.dofs.len()
        )));
    }
    let frames: Vec<usize> = options
        .frames
        .clone()
        .unwrap_or_else(|| (0..motion.len()).collect());
    if let Some(&f) = frames.iter().find(|&&f| f >= motion.len()) {
        return Err(invalid(format!(
            "frame {f} is outside the clip's {} frames",
            motion.len()
        )));
    }
    // Non-finite values, named by frame and the joint the DOF drives.
    for &f in &frames {
        if let Some(d) = motion.frame(f).iter().position(|v| !v.is_finite()) {
            let dof = &source.dofs[d];
            let joint = dof
                .targets
                .first()
                .map_or(dof.name.clone(), |&(j, _)| source.joints[j].name.clone());
            return Err(RetargetError::BadFrame {
                file: file.clone(),
                frame: f,
                joint,
                what: format!("DOF `{}` is {}", dof.name, motion.frame(f)[d]),
            });
        }
    }
    let (src_segs, src_seg_of) = segments(source);
    let (tgt_segs, tgt_seg_of) = segments(target);
    let src_rest = rest_transforms(source, source_rest, source_file, "source")?;
    let tgt_rest = rest_transforms(target, target_rest, source_file, "target")?;

    // Pairing: the user map, then aliases on what is left.
    let mut src_used = vec![false; src_segs.len()];
    let mut tgt_used = vec![false; tgt_segs.len()];
    let mut pair_of_target: Vec<Option<(usize, String)>> = vec![None; tgt_segs.len()];
    if let Some(map) = &options.names {
        for (line, s, t) in &map.pairs {
            let unknown = |which, joint: &String| RetargetError::UnknownJoint {
                file: map.file.clone(),
                line: *line,
                which,
                joint: joint.clone(),
            };
            let si = find_segment(source, &src_segs, &src_seg_of, s)
                .ok_or_else(|| unknown("source", s))?;
            let ti = find_segment(target, &tgt_segs, &tgt_seg_of, t)
                .ok_or_else(|| unknown("target", t))?;
            src_used[si] = true;
            tgt_used[ti] = true;
            pair_of_target[ti] = Some((si, "map".into()));
        }
    }
    // A segment with no DOF cannot move: pairing it only matters for directions.
    let moves = |sk: &Skeleton, seg: &Segment| {
        sk.dofs.iter().any(|d| {
            d.targets
                .iter()
                .any(|(j, w)| *w != 0.0 && seg.joints.contains(j))
        })
    };
    let src_moves: Vec<bool> = src_segs.iter().map(|s| moves(source, s)).collect();
    let tgt_moves: Vec<bool> = tgt_segs.iter().map(|s| moves(target, s)).collect();
    let src_parts = resolve_parts(&src_segs, &src_moves, &mut src_used.clone());
    let tgt_parts = resolve_parts(&tgt_segs, &tgt_moves, &mut tgt_used.clone());
    for (label, ti) in &tgt_parts {
        if let Some((_, si)) = src_parts.iter().find(|(l, _)| l == label)
            && !src_used[*si]
        {
            src_used[*si] = true;
            pair_of_target[*ti] = Some((*si, label.clone()));
        }
    }
    if !pair_of_target
        .iter()
        .enumerate()
        .any(|(t, p)| p.is_some() && tgt_moves[t])
    {
        let list = |segs: &[Segment]| {
            segs.iter()
                .map(|s| s.name.as_str())
                .collect::<Vec<_>>()
                .join(", ")
        };
        return Err(RetargetError::NothingMapped {
            file,
            source_joints: list(&src_segs),
            target_joints: list(&tgt_segs),
        });
    }

    // Nearest paired ancestor segment of every segment.
    let paired_ancestor = |segs: &[Segment], paired: &dyn Fn(usize) -> bool, s: usize| {
        let mut p = segs[s].parent;
        while let Some(q) = p {
            if paired(q) {
                return Some(q);
            }
            p = segs[q].parent;
        }
        None
    };
    let src_pair: Vec<Option<usize>> = {
        let mut v = vec![None; src_segs.len()];
        for (t, p) in pair_of_target.iter().enumerate() {
            if let Some((s, _)) = p {
                v[*s] = Some(t);
            }
        }
        v
    };
    let tgt_paired = |t: usize| pair_of_target[t].is_some();
    let src_paired = |s: usize| src_pair[s].is_some();

    // Rest alignment per paired target segment: A · (target rest bone) = source rest bone.
    let mut align_of: Vec<DQuat> = vec![DQuat::IDENTITY; tgt_segs.len()];
    let mut bones = Vec::new();
    for t in 0..tgt_segs.len() {
        let Some((s, _)) = &pair_of_target[t] else {
            continue;
        };
        let s = *s;
        let (tp, sp) = (
            tgt_rest[tgt_segs[t].last()].translation,
            src_rest[src_segs[s].last()].translation,
        );
        let mut td = Vec::new();
        let mut sd = Vec::new();
        let mut candidates = Vec::new();
        for t2 in 0..tgt_segs.len() {
            let Some((s2, _)) = &pair_of_target[t2] else {
                continue;
            };
            if paired_ancestor(&tgt_segs, &tgt_paired, t2) == Some(t)
                && paired_ancestor(&src_segs, &src_paired, *s2) == Some(s)
            {
                let (tj, sj) = (tgt_segs[t2].last(), src_segs[*s2].last());
                let (a, b) = (tgt_rest[tj].translation - tp, src_rest[sj].translation - sp);
                if a.length() > 1e-9 && b.length() > 1e-9 {
                    td.push(a);
                    sd.push(b);
                    // An unpaired joint between the two (CMU's `Neck1`) bends the bone on
                    // one side only: its direction is not transferred, so no bone to check.
                    let straight = |segs: &[Segment], movable: &[bool], from: usize, to: usize| {
                        let mut p = segs[from].parent;
                        while let Some(q) = p {
                            if q == to {
                                return true;
                            }
                            if movable[q] {
                                return false;
                            }
                            p = segs[q].parent;
                        }
                        false
                    };
                    if !(straight(&tgt_segs, &tgt_moves, t2, t)
                        && straight(&src_segs, &src_moves, *s2, s))
                    {
                        candidates.push(None);
                        continue;
                    }
                    candidates.push(Some(BonePair {
                        source: src_segs[s].last(),
                        source_end: sj,
                        target: tgt_segs[t].last(),
                        target_end: tj,
                    }));
                }
            }
        }
        if td.is_empty()
            && let (Some((tj, a)), Some((sj, b))) = (
                end_points(&tgt_segs, t, &tgt_rest),
                end_points(&src_segs, s, &src_rest),
            )
        {
            td.push(a);
            sd.push(b);
            // An end direction is a mean of children: only a single child is a bone to check.
            let single = |segs: &[Segment], x: usize| {
                (0..segs.len())
                    .filter(|&k| segs[k].parent == Some(x))
                    .count()
                    == 1
            };
            if single(&tgt_segs, t) && single(&src_segs, s) {
                bones.push(BonePair {
                    source: src_segs[s].last(),
                    source_end: sj,
                    target: tgt_segs[t].last(),
                    target_end: tj,
                });
            }
        }
        // With several children one rotation is only a best fit of the rest bones, so
        // only single-bone segments make bones that must match exactly.
        if let [Some(bone)] = candidates[..] {
            bones.push(bone);
        }
        // One bone: the parent's alignment (which carries the facing and the twist about
        // the bone, that one direction cannot fix) then the least turn that points the
        // bone. Several bones (hips, chest) or none on top: a best-fit rotation.
        let inherited = paired_ancestor(&tgt_segs, &tgt_paired, t).map(|p| align_of[p]);
        align_of[t] = match (inherited, td.len()) {
            (Some(a), 0) => a,
            (Some(a), 1) => {
                DQuat::from_rotation_arc((a * td[0]).normalize(), sd[0].normalize()) * a
            }
            _ => align(&td, &sd),
        };
    }

    // Root trajectory scale: leg length ratio, else hip height ratio, else 1.
    let part_pos = |parts: &[(String, usize)], segs: &[Segment], g: &[glam::DAffine3], l: &str| {
        parts
            .iter()
            .find(|(p, _)| p == l)
            .map(|(_, s)| g[segs[*s].last()].translation)
    };
    let leg_length = |parts: &[(String, usize)], segs: &[Segment], g: &[glam::DAffine3]| {
        let mut total = 0.0;
        let mut sides = 0;
        for side in ["left", "right"] {
            let p = |n: &str| part_pos(parts, segs, g, &format!("{side} {n}"));
            if let (Some(a), Some(b), Some(c)) = (p("upleg"), p("leg"), p("foot")) {
                total += (b - a).length() + (c - b).length();
                sides += 1;
            }
        }
        (sides > 0).then(|| total / sides as f64)
    };
    let hip_height = |sk: &Skeleton, segs: &[Segment], g: &[glam::DAffine3]| {
        let root = segs.first()?.last();
        let low = (0..sk.joints.len())
            .map(|j| g[j].translation.y)
            .fold(f64::INFINITY, f64::min);
        let h = g[root].translation.y - low;
        (h > 1e-6).then_some(h)
    };
    let root_scale = match (
        leg_length(&src_parts, &src_segs, &src_rest),
        leg_length(&tgt_parts, &tgt_segs, &tgt_rest),
    ) {
        (Some(s), Some(t)) if s > 1e-6 => t / s,
        _ => match (
            hip_height(source, &src_segs, &src_rest),
            hip_height(target, &tgt_segs, &tgt_rest),
        ) {
            (Some(s), Some(t)) => t / s,
            _ => 1.0,
        },
    };

    // Source world transforms of every selected frame.
    let src_root = 0usize;
    let mut src_globals = Vec::with_capacity(frames.len());
    for &f in &frames {
        src_globals.push(source.global_transforms(motion.frame(f)).map_err(|e| {
            RetargetError::BadFrame {
                file: file.clone(),
                frame: f,
                joint: src_segs[src_root].name.clone(),
                what: e.to_string(),
            }
        })?);
    }
    // Where the target root goes: the source root's path scaled, optionally recentred
    // and with its horizontal travel bounded.
    let tgt_root_seg = 0usize;
    let src_root_joint = src_segs[src_root].last();
    let tgt_root_rest = tgt_rest[tgt_segs[tgt_root_seg].last()].translation;
    let mut root_path: Vec<DVec3> = src_globals
        .iter()
        .map(|g| root_scale * g[src_root_joint].translation)
        .collect();
    if let Some(first) = root_path.first().copied() {
        if options.recentre {
            let shift = DVec3::new(tgt_root_rest.x - first.x, 0.0, tgt_root_rest.z - first.z);
            for p in &mut root_path {
                *p += shift;
            }
        }
        if let Some(max) = options.max_horizontal_travel {
            let origin = root_path[0];
            let far = root_path
                .iter()
                .map(|p| DVec3::new(p.x - origin.x, 0.0, p.z - origin.z).length())
                .fold(0.0, f64::max);
            if far > max && far > 0.0 {
                let k = max / far;
                for p in &mut root_path {
                    p.x = origin.x + k * (p.x - origin.x);
                    p.z = origin.z + k * (p.z - origin.z);
                }
            }
        }
    }

    // Chain solvers for the paired target segments, parents first. A DOF belongs to the
    // first paired segment that it drives; DOFs of unpaired segments stay at rest.
    let mut claimed = vec![false; target.dofs.len()];
    let mut solvers: Vec<(usize, usize, ChainSolver)> = Vec::new();
    for t in 0..tgt_segs.len() {
        let Some((s, _)) = &pair_of_target[t] else {
            continue;
        };
        let chain = tgt_segs[t].joints.clone();
        let is_root = t == tgt_root_seg && src_segs[*s].parent.is_none();
        let drivers: Vec<Vec<(usize, f64)>> = chain
            .iter()
            .map(|&j| {
                target
                    .dofs
                    .iter()
                    .enumerate()
                    .flat_map(|(d, dof)| {
                        dof.targets
                            .iter()
                            .filter(move |(jj, w)| *jj == j && *w != 0.0)
                            .map(move |(_, w)| (d, *w))
                    })
                    .collect()
            })
            .collect();
        let mut dofs = Vec::new();
        for (k, &j) in chain.iter().enumerate() {
            let prismatic = target.joints[j].kind == JointKind::Prismatic;
            for &(d, _) in &drivers[k] {
                if !claimed[d] && !dofs.contains(&d) && (!prismatic || is_root) {
                    dofs.push(d);
                }
            }
        }
        for &d in &dofs {
            claimed[d] = true;
        }
        solvers.push((
            t,
            *s,
            ChainSolver {
                sk: target,
                chain,
                dofs,
                drivers,
                position: is_root,
                limits: options.respect_limits,
            },
        ));
    }

    let mut out = Motion::new(target.dofs.len());
    let spacing = if frames.len() > 1 {
        (frames[frames.len() - 1] as f64 - frames[0] as f64) / (frames.len() - 1) as f64
    } else {
        1.0
    };
    out.frame_time = motion.frame_time.map(|ft| ft * spacing.max(1.0));
    let mut previous = target_rest.to_vec();
    for (k, &f) in frames.iter().enumerate() {
        let gs = &src_globals[k];
        let mut pose = previous.clone();
        // Unclaimed DOFs stay at rest.
        for d in 0..pose.len() {
            if !claimed[d] {
                pose[d] = target_rest[d];
            }
        }
        for (t, s, solver) in &solvers {
            let sj = src_segs[*s].last();
            let delta = gs[sj].matrix3 * src_rest[sj].matrix3.transpose();
            let want =
                delta * DMat3::from_quat(align_of[*t]) * tgt_rest[tgt_segs[*t].last()].matrix3;
            let g = target
                .global_transforms(&pose)
                .map_err(|e| RetargetError::BadFrame {
                    file: file.clone(),
                    frame: f,
                    joint: tgt_segs[*t].name.clone(),
                    what: e.to_string(),
                })?;
            let parent = target.joints[solver.chain[0]]
                .parent
                .map_or(glam::DAffine3::IDENTITY, |p| g[p]);
            let start = pose.clone();
            let err = solver.solve(parent, want, root_path[k], &mut pose, 60);
            // A poor fit from the warm start (a branch flip): retry from the rest values.
            if err > 1e-3 {
                let mut alt = start.clone();
                for &d in &solver.dofs {
                    alt[d] = target_rest[d];
                }
                if solver.solve(parent, want, root_path[k], &mut alt, 60) < err - 1e-9 {
                    pose = alt;
                }
            }
            if let Some(&d) = solver.dofs.iter().find(|&&d| !pose[d].is_finite()) {
                return Err(RetargetError::BadFrame {
                    file: file.clone(),
                    frame: f,
                    joint: tgt_segs[*t].name.clone(),
                    what: format!(
                        "the solve gave a non-finite value for DOF `{}`",
                        target.dofs[d].name
                    ),
                });
            }
        }
        out.push(k as i64, &pose);
        previous = pose;
    }

    let name_of = |segs: &[Segment], s: usize| segs[s].name.clone();
    let mapped = pair_of_target
        .iter()
        .enumerate()
        .filter_map(|(t, p)| {
            p.as_ref().map(|(s, how)| MappedJoint {
                source: name_of(&src_segs, *s),
                target: name_of(&tgt_segs, t),
                how: how.clone(),
            })
        })
        .collect();
    let unmapped_target = (0..tgt_segs.len())
        .filter(|&t| pair_of_target[t].is_none() && tgt_moves[t])
        .map(|t| name_of(&tgt_segs, t))
        .collect();
    let unmapped_source = (0..src_segs.len())
        .filter(|&s| src_pair[s].is_none() && src_moves[s])
        .map(|s| name_of(&src_segs, s))
        .collect();
    Ok(Retargeted {
        motion: out,
        source_frames: frames,
        mapped,
        unmapped_target,
        unmapped_source,
        bones,
        root_scale,
    })
}

/// The angle (degrees) between the source and target world directions of every bone
/// pair, for every retargeted frame: `frames × bones`, frame-major.
pub fn bone_direction_errors(
    source: &Skeleton,
    source_motion: &Motion,
    target: &Skeleton,
    result: &Retargeted,
) -> Result<Vec<f64>, crate::PoseError> {
    let mut out = Vec::with_capacity(result.source_frames.len() * result.bones.len());
    for (k, &f) in result.source_frames.iter().enumerate() {
        let gs = source.global_transforms(source_motion.frame(f))?;
        let gt = target.global_transforms(result.motion.frame(k))?;
        for b in &result.bones {
            let ds = gs[b.source_end].translation - gs[b.source].translation;
            let dt = gt[b.target_end].translation - gt[b.target].translation;
            out.push(ds.angle_between(dt).to_degrees());
        }
    }
    Ok(out)
}
