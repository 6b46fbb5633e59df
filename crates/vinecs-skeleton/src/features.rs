//! Pose features for the networks (the paper's normalized pose θ̃), independent of how a
//! file parameterizes a joint: units (BVH degrees, Skeletool radians), Euler order and
//! wrap-around. A [`PoseInput`] pairs an encoding with the training frames' statistics,
//! so the networks see standardized features whatever the capture.

use crate::error::PoseError;
use crate::model::{JointKind, Skeleton};
use glam::{DMat3, DVec3};
use serde::{Deserialize, Serialize};

/// How the non-root part of a pose is encoded. The root's translation and yaw are
/// always dropped; its tilt enters as the world up vector in the root frame (3 numbers).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum PoseEncoding {
    /// Every non-root DOF value as stored in the file (BVH: degrees). Only for runs
    /// trained before pose inputs were made unit-free; never a default.
    Dofs,
    /// Every non-root DOF as the joint quantity it drives: rotations in radians wrapped
    /// to (−π, π], translations in metres.
    Angles,
    /// Per articulated joint (a chain of zero-offset single-axis joints, e.g. one BVH
    /// joint's rotation channels), the first two columns of its local rotation minus the
    /// identity's (the continuous 6D representation of Zhou et al. 2019); non-root
    /// translations in metres.
    #[default]
    Rotation6d,
}

impl PoseEncoding {
    /// The name used in configs and `model.json`.
    pub fn name(self) -> &'static str {
        match self {
            PoseEncoding::Dofs => "dofs",
            PoseEncoding::Angles => "angles",
            PoseEncoding::Rotation6d => "rotation6d",
        }
    }
}

/// Wraps an angle to (−π, π].
fn wrap_angle(a: f64) -> f64 {
    let w = a.rem_euclid(std::f64::consts::TAU);
    if w > std::f64::consts::PI {
        w - std::f64::consts::TAU
    } else {
        w
    }
}

/// One encoded unit of a pose.
#[derive(Clone, Debug, PartialEq)]
enum Part {
    /// A raw DOF value (the `Dofs` encoding).
    Raw(usize),
    /// A DOF as the angle it turns its largest-weight revolute target by, wrapped.
    Angle { dof: usize, weight: f64 },
    /// A DOF as the distance it moves its largest-weight prismatic target, metres.
    Length { dof: usize, weight: f64 },
    /// The local rotation of a chain of joints, from the global frame of `base` (or the
    /// world when `None`) to the global frame of `last`: 6 numbers.
    Rotation { base: Option<usize>, last: usize },
}

/// The parts of a skeleton's pose features for an encoding, in a fixed order.
fn parts(skeleton: &Skeleton, encoding: PoseEncoding) -> Vec<Part> {
    let root_dofs = skeleton.root_dofs();
    let non_root: Vec<usize> = (0..skeleton.dofs.len())
        .filter(|i| !root_dofs.contains(i))
        .collect();
    // The largest-|weight| target of a DOF decides its kind and unit.
    let main_target = |d: usize| {
        skeleton.dofs[d]
            .targets
            .iter()
            .copied()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
    };
    match encoding {
        PoseEncoding::Dofs => non_root.into_iter().map(Part::Raw).collect(),
        PoseEncoding::Angles => non_root
            .into_iter()
            .filter_map(|d| {
                let (j, weight) = main_target(d)?;
                Some(match skeleton.joints[j].kind {
                    JointKind::Revolute => Part::Angle { dof: d, weight },
                    JointKind::Prismatic => Part::Length { dof: d, weight },
                })
            })
            .collect(),
        PoseEncoding::Rotation6d => {
            let n = skeleton.joints.len();
            let root_chain = skeleton.root_chain();
            // Joints a non-root DOF turns, and joints a non-root DOF translates.
            let mut turned = vec![false; n];
            let mut out = Vec::new();
            for &d in &non_root {
                for &(j, w) in &skeleton.dofs[d].targets {
                    if w == 0.0 || root_chain.contains(&j) {
                        continue;
                    }
                    if skeleton.joints[j].kind == JointKind::Revolute {
                        turned[j] = true;
                    }
                }
                if let Some((j, weight)) = main_target(d)
                    && skeleton.joints[j].kind == JointKind::Prismatic
                {
                    out.push(Part::Length { dof: d, weight });
                }
            }
            // Group each joint with its parent when it sits on it (zero offset) as the
            // parent's only child: one articulated joint, however many axes it has.
            let mut group_of: Vec<usize> = (0..n).collect();
            let mut members: Vec<Vec<usize>> = vec![Vec::new(); n];
            for j in 0..n {
                let joint = &skeleton.joints[j];
                let start = match joint.parent {
                    Some(p)
                        if !root_chain.contains(&p)
                            && joint.offset == DVec3::ZERO
                            && skeleton.children(p).len() == 1 =>
                    {
                        group_of[p]
                    }
                    _ => j,
                };
                group_of[j] = start;
                members[start].push(j);
            }
            let mut rotations: Vec<Part> = (0..n)
                .filter(|&s| !members[s].is_empty() && members[s].iter().any(|&j| turned[j]))
                .map(|s| Part::Rotation {
                    base: skeleton.joints[s].parent,
                    last: *members[s].last().expect("non-empty group"),
                })
                .collect();
            rotations.append(&mut out);
            rotations
        }
    }
}

/// The joint each pose feature of `encoding` describes (`None` for the up vector, which
/// belongs to no joint), one entry per feature.
pub(crate) fn feature_joints(skeleton: &Skeleton, encoding: PoseEncoding) -> Vec<Option<usize>> {
    let main_target = |d: usize| {
        skeleton.dofs[d]
            .targets
            .iter()
            .max_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
            .map(|t| t.0)
    };
    let mut out = Vec::new();
    for part in parts(skeleton, encoding) {
        let joint = match part {
            Part::Raw(d) | Part::Angle { dof: d, .. } | Part::Length { dof: d, .. } => {
                main_target(d)
            }
            Part::Rotation { last, .. } => Some(last),
        };
        out.extend(std::iter::repeat_n(joint, part_width(&part)));
    }
    out.extend([None; 3]);
    out
}

fn part_width(p: &Part) -> usize {
    match p {
        Part::Rotation { .. } => 6,
        _ => 1,
    }
}

/// The root frame's view of the world up vector (tilt without yaw), normalized.
fn up_in_root(skeleton: &Skeleton, g: &[glam::DAffine3]) -> DVec3 {
    match skeleton.root_chain().last() {
        Some(&r) => (g[r].matrix3.inverse() * DVec3::Y)
            .try_normalize()
            .unwrap_or(DVec3::Y),
        None => DVec3::Y,
    }
}

impl Skeleton {
    /// Number of pose features of `encoding` for this skeleton (the encoded non-root
    /// pose, then 3 for the up vector).
    pub fn pose_feature_count(&self, encoding: PoseEncoding) -> usize {
        parts(self, encoding).iter().map(part_width).sum::<usize>() + 3
    }

    /// The joint each pose feature of `encoding` describes, one entry per feature (`None`
    /// for the up vector, which belongs to no joint).
    pub fn pose_feature_joints(&self, encoding: PoseEncoding) -> Vec<Option<usize>> {
        feature_joints(self, encoding)
    }

    /// Pose features for the networks, unstandardized: the non-root pose encoded by
    /// `encoding`, then the world up vector (0, 1, 0) in the root frame (the global
    /// frame of the last root-chain joint). Invariant to root translation and yaw.
    pub fn pose_features(
        &self,
        pose: &[f64],
        encoding: PoseEncoding,
    ) -> Result<Vec<f64>, PoseError> {
        let g = self.global_transforms(pose)?;
        let mut f = Vec::with_capacity(self.pose_feature_count(encoding));
        for part in parts(self, encoding) {
            match part {
                Part::Raw(d) => f.push(pose[d]),
                Part::Angle { dof, weight } => f.push(wrap_angle(pose[dof] * weight)),
                Part::Length { dof, weight } => f.push(pose[dof] * weight),
                Part::Rotation { base, last } => {
                    let parent = base.map_or(DMat3::IDENTITY, |b| g[b].matrix3);
                    let local = parent.transpose() * g[last].matrix3;
                    let c0 = local.x_axis - DVec3::X;
                    let c1 = local.y_axis - DVec3::Y;
                    f.extend_from_slice(&[c0.x, c0.y, c0.z, c1.x, c1.y, c1.z]);
                }
            }
        }
        let up = up_in_root(self, &g);
        f.extend_from_slice(&[up.x, up.y, up.z]);
        Ok(f)
    }
}

/// The smallest per-feature scale used for standardization: a feature that barely moves
/// in the training frames must not turn a small test-pose change into a huge input.
pub const MIN_FEATURE_SCALE: f64 = 0.05;

/// A pose encoding with the training frames' statistics: the networks' pose input is
/// `(features − mean) / scale`, stored with the network (`model.json`) and applied
/// whenever the field poses.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct PoseInput {
    /// How poses are encoded.
    pub encoding: PoseEncoding,
    /// Mean of each feature over the training frames.
    pub mean: Vec<f64>,
    /// Standard deviation of each feature over the training frames, at least
    /// [`MIN_FEATURE_SCALE`] (1 where standardization is off).
    pub scale: Vec<f64>,
}

impl PoseInput {
    /// Unstandardized features of `encoding` (mean 0, scale 1).
    pub fn plain(skeleton: &Skeleton, encoding: PoseEncoding) -> Self {
        let p = skeleton.pose_feature_count(encoding);
        PoseInput {
            encoding,
            mean: vec![0.0; p],
            scale: vec![1.0; p],
        }
    }

    /// Fits the statistics of `encoding` to the training poses: each feature's mean,
    /// and as scale either each feature's own deviation (`per_feature`) or one common
    /// scale, the root of the summed variances, so the centred pose vector has unit
    /// RMS length over the training frames and its features keep their relative sizes;
    /// both at least [`MIN_FEATURE_SCALE`]. Fails on a bad pose.
    pub fn fit<'a>(
        skeleton: &Skeleton,
        encoding: PoseEncoding,
        poses: impl IntoIterator<Item = &'a [f64]>,
        per_feature: bool,
    ) -> Result<Self, PoseError> {
        let mut input = PoseInput::plain(skeleton, encoding);
        let rows = poses
            .into_iter()
            .map(|p| skeleton.pose_features(p, encoding))
            .collect::<Result<Vec<_>, _>>()?;
        if rows.is_empty() {
            return Ok(input);
        }
        let n = rows.len() as f64;
        let mut variances = Vec::with_capacity(input.dim());
        for (k, m) in input.mean.iter_mut().enumerate() {
            let mean = rows.iter().map(|r| r[k]).sum::<f64>() / n;
            variances.push(rows.iter().map(|r| (r[k] - mean).powi(2)).sum::<f64>() / n);
            *m = mean;
        }
        let common = variances.iter().sum::<f64>().sqrt();
        for (s, v) in input.scale.iter_mut().zip(&variances) {
            *s = if per_feature { v.sqrt() } else { common }.max(MIN_FEATURE_SCALE);
        }
        Ok(input)
    }

    /// Number of features.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// The standardized features of `pose`. Fails when the pose does not fit the
    /// skeleton or the skeleton does not fit these statistics.
    pub fn features(&self, skeleton: &Skeleton, pose: &[f64]) -> Result<Vec<f64>, PoseError> {
        let raw = skeleton.pose_features(pose, self.encoding)?;
        if raw.len() != self.mean.len() || self.scale.len() != self.mean.len() {
            return Err(PoseError::WrongLength {
                expected: self.mean.len(),
                got: raw.len(),
            });
        }
        Ok(raw
            .iter()
            .zip(self.mean.iter().zip(&self.scale))
            .map(|(v, (m, s))| (v - m) / s)
            .collect())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wrap_keeps_range() {
        for a in [-7.0, -3.2, -1.0, 0.0, 1.0, 3.2, 7.0, 100.0] {
            let w = wrap_angle(a);
            assert!(w > -std::f64::consts::PI - 1e-12 && w <= std::f64::consts::PI + 1e-12);
            assert!(
                ((a - w) / std::f64::consts::TAU).fract().abs() < 1e-9
                    || ((a - w) / std::f64::consts::TAU).fract().abs() > 1.0 - 1e-9
            );
        }
        assert!((wrap_angle(181f64.to_radians()) - (-179f64).to_radians()).abs() < 1e-12);
    }
}
