//! Procedural motions: a smooth random walk of every DOF inside its limits, the root
//! drifting and turning, plus motions read from `.motion` / `.bvh` files.

use crate::noise::Rng;
use glam::DQuat;
use serde::{Deserialize, Serialize};
use std::path::Path;
use vinecs_skeleton::{FileError, JointKind, Motion, Skeleton};

/// How a procedural motion moves.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct MotionOptions {
    /// Number of frames.
    pub frames: usize,
    /// 0 = stays in the canonical pose, 1 = every DOF sweeps its whole (capped) range.
    pub amplitude: f64,
    /// Typical period of a DOF's oscillation, in frames.
    pub period_frames: f64,
    /// How far the root wanders on the ground plane (metres, per axis).
    pub root_translation: f64,
    /// How far the root turns about the vertical (radians either way).
    pub root_yaw: f64,
    /// Frames over which the motion eases in from the canonical pose (0: starts anywhere).
    /// With `ease_in > 0`, frame 0 is exactly the canonical pose.
    pub ease_in: usize,
    /// The widest range (radians) a DOF sweeps even when its limits allow more.
    pub max_range: f64,
}

impl Default for MotionOptions {
    fn default() -> Self {
        MotionOptions {
            frames: 200,
            amplitude: 0.8,
            period_frames: 60.0,
            root_translation: 0.3,
            root_yaw: 1.2,
            ease_in: 12,
            max_range: 2.3,
        }
    }
}

/// What the procedural motion does with one DOF.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum DofRole {
    /// Kept at its canonical value (root pitch/roll, vertical translation, scales, bone lengths).
    Fixed,
    /// A root translation along a horizontal world direction; `metres_per_unit` of motion per DOF unit.
    RootHorizontal { metres_per_unit: f64 },
    /// A root rotation about the world vertical; `radians_per_unit` per DOF unit.
    RootYaw { radians_per_unit: f64 },
    /// An articulated DOF moving within `[lo, hi]`.
    Joint { lo: f64, hi: f64 },
}

/// Classifies every DOF by probing its effect on the root frame (root DOFs) and by the
/// kind of joints it drives (other DOFs): no naming convention is assumed.
pub fn dof_roles(skeleton: &Skeleton, canonical: &[f64], max_range: f64) -> Vec<DofRole> {
    let root_dofs = skeleton.root_dofs();
    let chain = skeleton.root_chain();
    let root = chain.last().copied();
    let base = skeleton.global_transforms(canonical).ok();
    skeleton
        .dofs
        .iter()
        .enumerate()
        .map(|(d, dof)| {
            let c = canonical[d];
            if root_dofs.contains(&d) {
                let (Some(root), Some(base)) = (root, base.as_ref()) else {
                    return DofRole::Fixed;
                };
                let eps = 1e-3;
                let mut p = canonical.to_vec();
                p[d] += eps;
                let Ok(g) = skeleton.global_transforms(&p) else {
                    return DofRole::Fixed;
                };
                let dt = (g[root].translation - base[root].translation) / eps;
                let dr = DQuat::from_mat3(&g[root].matrix3.mul_mat3(&base[root].matrix3.inverse()));
                let (axis, angle) = dr.normalize().to_axis_angle();
                let rate = angle / eps;
                if dt.length() > 1e-6 && dt.y.abs() < 0.3 * dt.length() && rate.abs() < 1e-3 {
                    DofRole::RootHorizontal {
                        metres_per_unit: dt.length(),
                    }
                } else if rate.abs() > 1e-3 && axis.y.abs() > 0.9 {
                    DofRole::RootYaw {
                        radians_per_unit: rate * axis.y.signum(),
                    }
                } else {
                    DofRole::Fixed
                }
            } else {
                let articulated = dof
                    .targets
                    .iter()
                    .any(|&(j, w)| w != 0.0 && skeleton.joints[j].kind == JointKind::Revolute);
                if !articulated {
                    return DofRole::Fixed;
                }
                let (lo, hi) = dof.limits.unwrap_or((c - 0.6, c + 0.6));
                let (lo, hi) = (lo.min(c), hi.max(c));
                let half = 0.5 * max_range;
                let (mut lo, mut hi) = (lo, hi);
                // Keep the range at most max_range wide, containing the canonical value.
                if hi - lo > max_range {
                    let mid = c.clamp(lo + half, hi - half);
                    lo = mid - half;
                    hi = mid + half;
                }
                DofRole::Joint { lo, hi }
            }
        })
        .collect()
}

/// A smooth signal in [-1, 1]: a few random low-frequency sinusoids, soft-clipped.
struct Wave {
    parts: Vec<(f64, f64, f64)>, // (amplitude, angular frequency per frame, phase)
}

impl Wave {
    fn new(rng: &mut Rng, period: f64) -> Self {
        let parts = (0..3)
            .map(|_| {
                let p = period * rng.range(0.5, 2.0);
                (
                    rng.range(0.4, 1.0),
                    std::f64::consts::TAU / p.max(2.0),
                    rng.range(0.0, std::f64::consts::TAU),
                )
            })
            .collect();
        Wave { parts }
    }

    fn at(&self, t: f64) -> f64 {
        let total: f64 = self.parts.iter().map(|p| p.0).sum();
        let raw: f64 = self
            .parts
            .iter()
            .map(|(a, w, ph)| a * (w * t + ph).sin())
            .sum::<f64>()
            / total;
        (1.8 * raw).tanh() / 1.8f64.tanh()
    }
}

fn smoothstep(x: f64) -> f64 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// A smooth random motion of `options.frames` frames (frame ids 0..frames), deterministic in `seed`.
pub fn random_motion(
    skeleton: &Skeleton,
    canonical: &[f64],
    options: &MotionOptions,
    seed: u64,
) -> Motion {
    let roles = dof_roles(skeleton, canonical, options.max_range);
    let mut rng = Rng::new(seed);
    let waves: Vec<Wave> = roles
        .iter()
        .map(|_| Wave::new(&mut rng, options.period_frames))
        .collect();
    // A slower walk for the root.
    let root_waves: Vec<Wave> = roles
        .iter()
        .map(|_| Wave::new(&mut rng, 2.5 * options.period_frames))
        .collect();
    let mut motion = Motion::new(skeleton.dofs.len());
    let mut pose = canonical.to_vec();
    for f in 0..options.frames {
        let t = f as f64;
        let ease = if options.ease_in > 0 {
            smoothstep(t / options.ease_in as f64)
        } else {
            1.0
        };
        for (d, role) in roles.iter().enumerate() {
            let c = canonical[d];
            pose[d] = match *role {
                DofRole::Fixed => c,
                DofRole::RootHorizontal { metres_per_unit } => {
                    c + ease * options.root_translation * root_waves[d].at(t) / metres_per_unit
                }
                DofRole::RootYaw { radians_per_unit } => {
                    c + ease * options.root_yaw * root_waves[d].at(t) / radians_per_unit
                }
                DofRole::Joint { lo, hi } => {
                    let u = 0.5 + 0.5 * waves[d].at(t);
                    let target = lo + u * (hi - lo);
                    c + ease * options.amplitude * (target - c)
                }
            };
        }
        motion.push(f as i64, &pose);
    }
    motion
}

/// Adds Gaussian jitter of `sigma` to the non-root articulated DOFs of every frame
/// except `keep_frame` (the canonical frame stays exact), clamped to the DOF limits.
pub fn jitter_motion(
    skeleton: &Skeleton,
    motion: &Motion,
    sigma: f64,
    keep_frame: Option<usize>,
    seed: u64,
) -> Motion {
    let mut out = motion.clone();
    if sigma <= 0.0 {
        return out;
    }
    let root = skeleton.root_dofs();
    let n = motion.dof_count;
    for f in 0..motion.len() {
        if Some(f) == keep_frame {
            continue;
        }
        let mut rng = Rng::stream(seed, &[0x6a17, f as u64]);
        for d in 0..n {
            let dof = &skeleton.dofs[d];
            let articulated = dof
                .targets
                .iter()
                .any(|&(j, _)| skeleton.joints[j].kind == JointKind::Revolute);
            if root.contains(&d) || !articulated {
                continue;
            }
            let v = &mut out.values[f * n + d];
            *v += sigma * rng.normal();
            if let Some((lo, hi)) = dof.limits {
                *v = v.clamp(lo.min(hi), hi.max(lo));
            }
        }
    }
    out
}

/// Reads a motion for `skeleton` from a Skeletool `.motion` or a `.bvh` file (whose
/// hierarchy must map onto the same DOFs), keeping frames `range` (all when `None`).
pub fn read_motion_for(
    skeleton: &Skeleton,
    path: &Path,
    range: Option<std::ops::Range<usize>>,
) -> Result<Motion, FileError> {
    let ext = vinecs_geometry::lowercase_extension(path);
    let motion = if ext == "bvh" {
        let bvh = vinecs_skeleton::bvh::read_bvh(path)?;
        let units = bvh.infer_units_to_metres();
        let (_, m) = bvh
            .to_skeleton(units)
            .map_err(|e| FileError::invalid(path, e.to_string()))?;
        m
    } else {
        vinecs_skeleton::skeletool::read_motion(path)?
    };
    if motion.dof_count != skeleton.dofs.len() {
        return Err(FileError::invalid(
            path,
            format!(
                "motion has {} DOFs, the character's skeleton {}",
                motion.dof_count,
                skeleton.dofs.len()
            ),
        ));
    }
    let range = range.unwrap_or(0..motion.len());
    if range.end > motion.len() || range.is_empty() {
        return Err(FileError::invalid(
            path,
            format!(
                "frames {range:?} are not inside the motion's {} frames",
                motion.len()
            ),
        ));
    }
    let mut out = Motion::new(motion.dof_count);
    out.frame_time = motion.frame_time;
    for (k, f) in range.enumerate() {
        out.push(k as i64, motion.frame(f));
    }
    Ok(out)
}
