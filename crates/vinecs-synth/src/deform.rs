//! Ground-truth deformation: what the synthetic "actor" really does, which static
//! skinning can only approximate.
//!
//! * [`Deformation::Lbs`] / [`Deformation::Dqs`]: the GT weights with plain linear blend /
//!   dual quaternion skinning (controls: a perfect method reproduces them exactly).
//! * [`Deformation::Correctives`] (LBS base) / [`Deformation::CorrectivesDqs`] (DQS base):
//!   pose-dependent corrective displacements added in the canonical space before
//!   skinning — muscle bulges on the proximal and distal segments of every flexing limb
//!   (upper arm and forearm at the elbow, thigh and calf at the knee) growing with the
//!   flexion angle, bigger on the flexor side, plus a thickening of the inner elbow/knee
//!   that counters LBS's collapse — and, for characters with a skirt, pose-dependent
//!   skinning of the skirt: each skirt vertex blends its static transform with the
//!   transforms of the two thighs, by its membership, its height on the skirt, its
//!   proximity to each leg and how far each leg is swung. The skirt's effective
//!   skinning weights therefore change with the pose.
//!
//! Limbs are found from the skeleton's geometry, not its joint names: a limb joint J is
//! an anatomical joint (a chain of zero-offset joints) off the body's vertical axis whose
//! parent segment and one child segment are both long (> 10 % of the body height) and
//! roughly collinear in the canonical pose.

use crate::SynthCharacter;
use glam::{DAffine3, DMat3, DVec3};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};
use vinecs_geometry::normals::vertex_normals;
use vinecs_skeleton::{Skeleton, dual_quaternion_skinning, linear_blend_skinning};

/// The ground-truth deformation model.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum Deformation {
    Lbs,
    Dqs,
    Correctives,
    CorrectivesDqs,
}

impl Deformation {
    /// The name used on the command line and in `gt/synth.json`.
    pub fn name(self) -> &'static str {
        match self {
            Deformation::Lbs => "lbs",
            Deformation::Dqs => "dqs",
            Deformation::Correctives => "correctives",
            Deformation::CorrectivesDqs => "correctives-dqs",
        }
    }

    /// Every mode.
    pub const ALL: [Deformation; 4] = [
        Deformation::Lbs,
        Deformation::Dqs,
        Deformation::Correctives,
        Deformation::CorrectivesDqs,
    ];
}

impl std::str::FromStr for Deformation {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        Deformation::ALL
            .into_iter()
            .find(|d| d.name() == s)
            .ok_or_else(|| {
                format!("unknown deformation `{s}` (lbs, dqs, correctives, correctives-dqs)")
            })
    }
}

/// Strengths of the correctives, in metres for a 1.75 m tall character (scaled with
/// the character's height).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct CorrectiveOptions {
    /// Proximal muscle bulge (biceps, thigh) at 90° of flexion.
    pub proximal_bulge: f64,
    /// Distal muscle bulge (forearm, calf) at 90° of flexion.
    pub distal_bulge: f64,
    /// Outward push of the inner elbow / knee at 90° of flexion.
    pub inner_thickening: f64,
    /// How strongly the skirt follows the legs (0 = static skirt weights, 1 = the hem follows fully).
    pub skirt_follow: f64,
}

impl Default for CorrectiveOptions {
    fn default() -> Self {
        CorrectiveOptions {
            proximal_bulge: 0.025,
            distal_bulge: 0.018,
            inner_thickening: 0.015,
            skirt_follow: 0.6,
        }
    }
}

/// A limb found in the skeleton: proximal segment P→J, distal segment J→C.
#[derive(Clone, Debug)]
pub struct Limb {
    /// The last joint (full frame) of the proximal anatomical joint (e.g. shoulder).
    pub proximal: usize,
    /// The last joint of the limb's anatomical joint (e.g. elbow).
    pub joint: usize,
    /// The head joint of the child segment's end (e.g. wrist).
    pub child: usize,
    /// Head joints (where positions are read) of P, J and C.
    heads: [usize; 3],
    /// Per vertex: weight on the proximal / distal group, position along each segment,
    /// distance to the joint.
    prox_mask: Vec<f32>,
    dist_mask: Vec<f32>,
    prox_t: Vec<f32>,
    dist_t: Vec<f32>,
    joint_dist: Vec<f32>,
    radius: f64,
}

/// Anatomical joints: `group[j]` is the first joint of the zero-offset chain `j` is in.
pub fn anatomical_groups(skeleton: &Skeleton) -> Vec<usize> {
    let n = skeleton.joints.len();
    let mut child_count = vec![0usize; n];
    for j in &skeleton.joints {
        if let Some(p) = j.parent {
            child_count[p] += 1;
        }
    }
    let mut group = (0..n).collect::<Vec<_>>();
    for (i, j) in skeleton.joints.iter().enumerate() {
        if let Some(p) = j.parent
            && j.offset.length() < 1e-9
            && child_count[p] == 1
        {
            group[i] = group[p];
        }
    }
    group
}

/// The last joint of every group (the one carrying the full local frame).
fn group_last(group: &[usize]) -> Vec<usize> {
    let mut last = (0..group.len()).collect::<Vec<_>>();
    for (i, &g) in group.iter().enumerate() {
        last[g] = i; // joints are parent-first, so the last write wins
    }
    last
}

/// Finds the limbs (elbows, knees) of a skeleton from its canonical geometry.
pub fn find_limbs(skeleton: &Skeleton, canonical: &[f64]) -> Vec<(usize, usize, usize)> {
    let Ok(pos) = skeleton.joint_positions(canonical) else {
        return Vec::new();
    };
    let group = anatomical_groups(skeleton);
    let (ylo, yhi) = pos
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.y), b.max(p.y)));
    let height = (yhi - ylo).max(1e-6);
    let root = skeleton
        .root_chain()
        .last()
        .map(|&r| pos[r])
        .unwrap_or(DVec3::ZERO);
    let heads: Vec<usize> = (0..group.len()).filter(|&j| group[j] == j).collect();
    let mut limbs = Vec::new();
    for &j in &heads {
        let Some(parent) = skeleton.joints[j].parent else {
            continue;
        };
        let p = group[parent];
        let lateral = DVec3::new(pos[j].x - root.x, 0.0, pos[j].z - root.z).length();
        let prox = pos[j] - pos[p];
        if lateral < 0.04 * height || prox.length() < 0.1 * height {
            continue;
        }
        let children: Vec<usize> = heads
            .iter()
            .copied()
            .filter(|&c| {
                skeleton.joints[c].parent.map(|q| group[q]) == Some(j)
                    && (pos[c] - pos[j]).length() > 0.1 * height
            })
            .collect();
        if children.len() != 1 {
            continue;
        }
        let c = children[0];
        let dist = pos[c] - pos[j];
        if prox.normalize().dot(dist.normalize()) < 45f64.to_radians().cos() {
            continue;
        }
        limbs.push((p, j, c));
    }
    limbs
}

fn segment_param(x: DVec3, a: DVec3, b: DVec3) -> f64 {
    let ab = b - a;
    ((x - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0)
}

fn distance_to_segment(x: DVec3, a: DVec3, b: DVec3) -> f64 {
    let t = segment_param(x, a, b);
    (x - (a + t * (b - a))).length()
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Rotation part of an affine transform.
fn rot(a: &DAffine3) -> DMat3 {
    a.matrix3
}

/// Per-vertex skirt blending data.
#[derive(Clone, Debug)]
struct SkirtField {
    hip: usize,
    legs: [usize; 2],
    /// The point down each thigh the leg angle is measured at (a joint head).
    leg_ends: [usize; 2],
    /// Per vertex: membership × height on the skirt × proximity to the left / right leg.
    left: Vec<f32>,
    right: Vec<f32>,
}

/// The ground-truth deformer of one character.
#[derive(Clone, Debug)]
pub struct Deformer {
    pub mode: Deformation,
    pub options: CorrectiveOptions,
    skeleton: Skeleton,
    canonical: Vec<f64>,
    rest: Vec<[f32; 3]>,
    normals: Vec<[f32; 3]>,
    weights: vinecs_skeleton::SkinWeights,
    limbs: Vec<Limb>,
    skirt: Option<SkirtField>,
    scale: f64,
}

impl Deformer {
    /// Precomputes the per-vertex fields of the correctives for a character.
    pub fn new(character: &SynthCharacter, mode: Deformation, options: CorrectiveOptions) -> Self {
        let skeleton = character.skeleton.clone();
        let canonical = character.canonical_pose.clone();
        let rest = character.mesh.positions.clone();
        let normals = vertex_normals(&character.mesh);
        let nv = rest.len();
        let pos = skeleton
            .joint_positions(&canonical)
            .unwrap_or_else(|_| vec![DVec3::ZERO; skeleton.joints.len()]);
        let (ylo, yhi) = pos
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), p| (a.min(p.y), b.max(p.y)));
        let scale = if pos.is_empty() {
            1.0
        } else {
            ((yhi - ylo) / 1.6).clamp(0.05, 20.0)
        };
        let group = anatomical_groups(&skeleton);
        let last = group_last(&group);
        let weights = character.weights.clone();
        let group_weight = |v: usize, g: usize| -> f32 {
            let (js, ws) = weights.influences(v);
            js.iter()
                .zip(ws)
                .filter(|(j, _)| group[**j as usize] == g)
                .map(|(_, w)| *w)
                .sum()
        };
        let limbs = find_limbs(&skeleton, &canonical)
            .into_iter()
            .map(|(p, j, c)| {
                let (a, b, e) = (pos[p], pos[j], pos[c]);
                let mut l = Limb {
                    proximal: last[p],
                    joint: last[j],
                    child: c,
                    heads: [p, j, c],
                    prox_mask: vec![0.0; nv],
                    dist_mask: vec![0.0; nv],
                    prox_t: vec![0.0; nv],
                    dist_t: vec![0.0; nv],
                    joint_dist: vec![0.0; nv],
                    radius: 0.3 * (b - a).length().min((e - b).length()),
                };
                for v in 0..nv {
                    let x = DVec3::from(rest[v].map(f64::from));
                    l.prox_mask[v] = group_weight(v, p);
                    l.dist_mask[v] = group_weight(v, j);
                    l.prox_t[v] = segment_param(x, a, b) as f32;
                    l.dist_t[v] = segment_param(x, b, e) as f32;
                    l.joint_dist[v] = (x - b).length() as f32;
                }
                l
            })
            .collect();
        let skirt = character.skirt.as_ref().and_then(|s| {
            let leg_end = |leg: usize| {
                // The first descendant head at least 15 % of the height down the leg.
                (0..skeleton.joints.len())
                    .filter(|&k| {
                        let mut q = skeleton.joints[k].parent;
                        while let Some(qq) = q {
                            if qq == leg {
                                return true;
                            }
                            q = skeleton.joints[qq].parent;
                        }
                        false
                    })
                    .find(|&k| (pos[k] - pos[leg]).length() > 0.15 * (yhi - ylo))
            };
            let ends = [leg_end(s.leg_joints[0])?, leg_end(s.leg_joints[1])?];
            let skirt_ys: Vec<f64> = (0..nv)
                .filter(|&v| s.membership.get(v).copied().unwrap_or(0.0) > 0.5)
                .map(|v| rest[v][1] as f64)
                .collect();
            let hem = skirt_ys.iter().copied().fold(f64::MAX, f64::min);
            let top = skirt_ys.iter().copied().fold(f64::MIN, f64::max);
            let mut left = vec![0.0f32; nv];
            let mut right = vec![0.0f32; nv];
            for v in 0..nv {
                let m = s.membership.get(v).copied().unwrap_or(0.0) as f64;
                if m <= 0.0 || !hem.is_finite() {
                    continue;
                }
                let x = DVec3::from(rest[v].map(f64::from));
                let h = ((top - x.y) / (top - hem).max(1e-6))
                    .clamp(0.0, 1.0)
                    .powf(1.5);
                let dl = distance_to_segment(x, pos[s.leg_joints[0]], pos[ends[0]]);
                let dr = distance_to_segment(x, pos[s.leg_joints[1]], pos[ends[1]]);
                let pl = 1.0 / (1.0 + (dl / dr.max(1e-9)).powi(4));
                left[v] = (m * h * pl) as f32;
                right[v] = (m * h * (1.0 - pl)) as f32;
            }
            Some(SkirtField {
                hip: s.hip_joint,
                legs: s.leg_joints,
                leg_ends: ends,
                left,
                right,
            })
        });
        Deformer {
            mode,
            options,
            skeleton,
            canonical,
            rest,
            normals,
            weights,
            limbs,
            skirt,
            scale,
        }
    }

    /// The limbs the correctives act on.
    pub fn limbs(&self) -> &[Limb] {
        &self.limbs
    }

    /// Canonical-space corrective displacements for a pose (zero without correctives).
    pub fn corrective_displacements(&self, g: &[DAffine3], gc: &[DAffine3]) -> Vec<[f32; 3]> {
        let nv = self.rest.len();
        let mut disp = vec![DVec3::ZERO; nv];
        let o = &self.options;
        for l in &self.limbs {
            let [hp, hj, hc] = l.heads;
            let (pp, pj, pc) = (g[hp].translation, g[hj].translation, g[hc].translation);
            let (cp, cj, cc) = (gc[hp].translation, gc[hj].translation, gc[hc].translation);
            // Distal bone seen from the proximal frame, mapped back to canonical world.
            let d_pose = rot(&gc[l.proximal]) * (rot(&g[l.proximal]).inverse() * (pc - pj));
            let d_can = cc - cj;
            let alpha = d_pose.angle_between(d_can);
            if !alpha.is_finite() || alpha < 1e-4 {
                continue;
            }
            let phi = (alpha / std::f64::consts::FRAC_PI_2).min(1.6);
            let u = (cj - cp).normalize_or_zero();
            let bp = (d_pose - d_pose.dot(u) * u).normalize_or_zero();
            // Proximal bone seen from the distal frame.
            let e_pose = rot(&gc[l.joint]) * (rot(&g[l.joint]).inverse() * (pp - pj));
            let w = d_can.normalize_or_zero();
            let bd = (e_pose - e_pose.dot(w) * w).normalize_or_zero();
            let s = self.scale;
            for v in 0..nv {
                let (mp, md) = (l.prox_mask[v] as f64, l.dist_mask[v] as f64);
                if mp <= 1e-4 && md <= 1e-4 {
                    continue;
                }
                let n = DVec3::from(self.normals[v].map(f64::from));
                let near = (-(l.joint_dist[v] as f64 / l.radius).powi(2)).exp();
                let mut m = 0.0;
                if mp > 1e-4 {
                    let side = n.dot(bp).max(0.0);
                    let bulge = (std::f64::consts::PI * l.prox_t[v] as f64).sin().powi(2);
                    m += mp
                        * (o.proximal_bulge * bulge * (0.4 + 0.6 * side)
                            + o.inner_thickening * near * side);
                }
                if md > 1e-4 {
                    let side = n.dot(bd).max(0.0);
                    let bulge = (std::f64::consts::PI * l.dist_t[v] as f64).sin().powi(2);
                    m += md
                        * (o.distal_bulge * bulge * (0.4 + 0.6 * side)
                            + o.inner_thickening * near * side);
                }
                disp[v] += n * (m * phi * s);
            }
        }
        disp.iter().map(|d| d.as_vec3().to_array()).collect()
    }

    /// The leg swing angles (radians) of the skirt's two legs relative to the hip.
    fn leg_angles(&self, sk: &SkirtField, g: &[DAffine3], gc: &[DAffine3]) -> [f64; 2] {
        [0, 1].map(|k| {
            let (a, b) = (sk.legs[k], sk.leg_ends[k]);
            let d_pose = rot(&gc[sk.hip])
                * (rot(&g[sk.hip]).inverse() * (g[b].translation - g[a].translation));
            let d_can = gc[b].translation - gc[a].translation;
            let ang = d_pose.angle_between(d_can);
            if ang.is_finite() { ang } else { 0.0 }
        })
    }

    /// Pose-dependent skirt blend factors `(w_left, w_right)` of a vertex for a pose
    /// (zero outside the skirt or without correctives).
    fn skirt_factors(&self, sk: &SkirtField, angles: [f64; 2], v: usize) -> (f64, f64) {
        let g = |a: f64| 0.2 + 0.8 * smoothstep(a / (std::f64::consts::PI / 3.0));
        let f = self.options.skirt_follow;
        (
            f * sk.left[v] as f64 * g(angles[0]),
            f * sk.right[v] as f64 * g(angles[1]),
        )
    }

    /// The ground-truth posed positions for a pose.
    pub fn pose(&self, pose: &[f64]) -> Vec<[f32; 3]> {
        let nv = self.rest.len();
        let mut out = vec![[0.0f32; 3]; nv];
        let Ok(g) = self.skeleton.global_transforms(pose) else {
            return out;
        };
        let Ok(gc) = self.skeleton.global_transforms(&self.canonical) else {
            return out;
        };
        let s: Vec<DAffine3> = g.iter().zip(&gc).map(|(a, c)| *a * c.inverse()).collect();
        let correctives = matches!(
            self.mode,
            Deformation::Correctives | Deformation::CorrectivesDqs
        );
        let dqs = matches!(self.mode, Deformation::Dqs | Deformation::CorrectivesDqs);
        let rest: Vec<[f32; 3]> = if correctives {
            let d = self.corrective_displacements(&g, &gc);
            self.rest
                .iter()
                .zip(&d)
                .map(|(r, d)| [r[0] + d[0], r[1] + d[1], r[2] + d[2]])
                .collect()
        } else {
            self.rest.clone()
        };
        let ok = if dqs {
            dual_quaternion_skinning(&rest, &self.weights, &s, &mut out)
        } else {
            linear_blend_skinning(&rest, &self.weights, &s, &mut out)
        };
        if ok.is_err() {
            return out;
        }
        if correctives && let Some(sk) = &self.skirt {
            let angles = self.leg_angles(sk, &g, &gc);
            out.par_iter_mut().enumerate().for_each(|(v, o)| {
                let (wl, wr) = self.skirt_factors(sk, angles, v);
                if wl + wr <= 1e-6 {
                    return;
                }
                let x = DVec3::from(rest[v].map(f64::from));
                let (js, ws) = self.weights.influences(v);
                let mut base = DVec3::ZERO;
                for (&j, &w) in js.iter().zip(ws) {
                    base += w as f64 * s[j as usize].transform_point3(x);
                }
                let p = (1.0 - wl - wr) * base
                    + wl * s[sk.legs[0]].transform_point3(x)
                    + wr * s[sk.legs[1]].transform_point3(x);
                *o = p.as_vec3().to_array();
            });
        }
        out
    }

    /// Plain LBS with the GT weights (the static-skinning baseline every mode is compared with).
    pub fn lbs(&self, pose: &[f64]) -> Vec<[f32; 3]> {
        let mut out = vec![[0.0f32; 3]; self.rest.len()];
        if let Ok(s) = self.skeleton.skinning_transforms(pose, &self.canonical) {
            let _ = linear_blend_skinning(&self.rest, &self.weights, &s, &mut out);
        }
        out
    }
}

/// Mean / max / 95th-percentile vertex distance between two mesh sequences, millimetres.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Difference {
    pub mean_mm: f64,
    pub p95_mm: f64,
    pub max_mm: f64,
}

/// Per-vertex distances of all frames pooled: mean, 95th percentile and maximum, in mm.
pub fn difference(a: &[Vec<[f32; 3]>], b: &[Vec<[f32; 3]>]) -> Difference {
    let mut d: Vec<f64> = a
        .iter()
        .zip(b)
        .flat_map(|(fa, fb)| {
            fa.iter().zip(fb).map(|(p, q)| {
                let dx = (p[0] - q[0]) as f64;
                let dy = (p[1] - q[1]) as f64;
                let dz = (p[2] - q[2]) as f64;
                1000.0 * (dx * dx + dy * dy + dz * dz).sqrt()
            })
        })
        .collect();
    if d.is_empty() {
        return Difference::default();
    }
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    d.sort_by(f64::total_cmp);
    Difference {
        mean_mm: mean,
        p95_mm: d[((d.len() - 1) as f64 * 0.95) as usize],
        max_mm: d[d.len() - 1],
    }
}
