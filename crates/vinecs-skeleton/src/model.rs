//! The DOF skeleton: joints, degrees of freedom, markers, forward kinematics and
//! pose features.

use crate::error::{PoseError, SkeletonError};
use crate::motion::Motion;
use glam::{DAffine3, DVec3};
use rayon::prelude::*;

/// How a joint moves with its parameter.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum JointKind {
    /// Rotation about the joint's unit axis by the parameter (radians).
    Revolute,
    /// Translation along the joint's unit axis by the parameter (metres).
    Prismatic,
}

/// One joint of the tree: a rest offset in the parent's frame plus a one-parameter motion.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Unique joint name.
    pub name: String,
    /// Revolute or prismatic.
    pub kind: JointKind,
    /// Index of the parent joint (always smaller than this joint's index), `None` for a root.
    pub parent: Option<usize>,
    /// Rest offset from the parent joint, in the parent's frame, metres.
    pub offset: DVec3,
    /// Motion axis as stored (normalized when used).
    pub axis: DVec3,
    /// Factor applied to the offset: the joint sits at `scale * offset` from its parent.
    pub scale: f64,
}

/// A degree of freedom: one pose value driving one or more joints with weights.
#[derive(Debug, Clone, PartialEq)]
pub struct Dof {
    /// DOF name.
    pub name: String,
    /// Optional `(lower, upper)` limits on the DOF value (informational; FK does not clamp).
    pub limits: Option<(f64, f64)>,
    /// `(joint index, weight)`: joint parameter += weight × DOF value (radians or metres).
    pub targets: Vec<(usize, f64)>,
}

/// A marker attached to a joint (kept from Skeletool files).
#[derive(Debug, Clone, PartialEq)]
pub struct Marker {
    /// Marker name.
    pub name: String,
    /// Index of the joint it is attached to.
    pub joint: usize,
    /// Marker type as written in the file (e.g. `point`).
    pub kind: String,
    /// Position in metres as stored in the file (Skeletool: in the skeleton's rest frame).
    pub offset: DVec3,
    /// Further numbers of the marker line, verbatim (file units, e.g. a size in mm and a colour).
    pub extra: Vec<f64>,
}

/// A DOF skeleton: a tree of joints (parents before children), DOFs, markers.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Skeleton {
    /// Joints, each parent before its children.
    pub joints: Vec<Joint>,
    /// Degrees of freedom; the pose vector has one value per DOF.
    pub dofs: Vec<Dof>,
    /// Markers attached to joints.
    pub markers: Vec<Marker>,
    /// The `scaling joints` section of a Skeletool file, one raw line per entry.
    pub scaling_joints: Vec<String>,
    /// The `textureEntries` section of a Skeletool file, one raw line per entry.
    pub texture_entries: Vec<String>,
}

impl Skeleton {
    /// Builds a skeleton from joints in any order (parent indices refer to the given
    /// order), reordering them so parents precede children (stable: an already valid
    /// order is kept) and remapping DOF targets and markers. Fails on unknown parents,
    /// cycles, duplicate names, bad axes and bad DOF targets.
    pub fn new(
        joints: Vec<Joint>,
        dofs: Vec<Dof>,
        markers: Vec<Marker>,
        scaling_joints: Vec<String>,
    ) -> Result<Self, SkeletonError> {
        let n = joints.len();
        for j in &joints {
            if let Some(p) = j.parent
                && p >= n
            {
                return Err(SkeletonError::UnknownParent {
                    joint: j.name.clone(),
                    parent: p,
                    count: n,
                });
            }
        }
        // Depth-first order from the roots, children in their given order.
        let mut children: Vec<Vec<usize>> = vec![Vec::new(); n];
        let mut roots = Vec::new();
        for (i, j) in joints.iter().enumerate() {
            match j.parent {
                Some(p) => children[p].push(i),
                None => roots.push(i),
            }
        }
        // Keep the original order when it is already valid, else a DFS order.
        let already = joints
            .iter()
            .enumerate()
            .all(|(i, j)| j.parent.is_none_or(|p| p < i));
        let order: Vec<usize> = if already {
            (0..n).collect()
        } else {
            let mut order = Vec::with_capacity(n);
            let mut stack: Vec<usize> = roots.iter().rev().copied().collect();
            while let Some(i) = stack.pop() {
                order.push(i);
                stack.extend(children[i].iter().rev().copied());
            }
            if order.len() < n {
                let mut seen = vec![false; n];
                for &i in &order {
                    seen[i] = true;
                }
                let bad = (0..n).find(|&i| !seen[i]).unwrap_or(0);
                return Err(SkeletonError::Cycle {
                    joint: joints[bad].name.clone(),
                });
            }
            order
        };
        let mut new_index = vec![0usize; n];
        for (new, &old) in order.iter().enumerate() {
            new_index[old] = new;
        }
        let mut sorted: Vec<Joint> = order.iter().map(|&o| joints[o].clone()).collect();
        for j in &mut sorted {
            j.parent = j.parent.map(|p| new_index[p]);
        }
        let mut dofs = dofs;
        for d in &mut dofs {
            for t in &mut d.targets {
                if t.0 >= n || !t.1.is_finite() {
                    return Err(SkeletonError::BadTarget {
                        dof: d.name.clone(),
                        joint: t.0,
                        weight: t.1,
                    });
                }
                t.0 = new_index[t.0];
            }
        }
        let mut markers = markers;
        for m in &mut markers {
            if m.joint >= n {
                return Err(SkeletonError::BadMarker {
                    marker: m.name.clone(),
                    joint: m.joint,
                });
            }
            m.joint = new_index[m.joint];
        }
        let s = Skeleton {
            joints: sorted,
            dofs,
            markers,
            scaling_joints,
            texture_entries: Vec::new(),
        };
        s.validate()?;
        Ok(s)
    }

    /// Checks every invariant: parents precede children, unique names, finite offsets
    /// and scales, non-zero axes, DOF targets and markers in range.
    pub fn validate(&self) -> Result<(), SkeletonError> {
        let n = self.joints.len();
        let mut names = std::collections::HashSet::with_capacity(n);
        for (i, j) in self.joints.iter().enumerate() {
            if !names.insert(j.name.as_str()) {
                return Err(SkeletonError::DuplicateJoint {
                    name: j.name.clone(),
                });
            }
            if let Some(p) = j.parent
                && p >= i
            {
                return Err(SkeletonError::Unordered { joint: i });
            }
            if !(j.offset.is_finite() && j.scale.is_finite()) {
                return Err(SkeletonError::NonFiniteJoint {
                    joint: j.name.clone(),
                });
            }
            if !j.axis.is_finite() || j.axis.try_normalize().is_none() {
                return Err(SkeletonError::BadAxis {
                    joint: j.name.clone(),
                });
            }
        }
        for d in &self.dofs {
            for &(j, w) in &d.targets {
                if j >= n || !w.is_finite() {
                    return Err(SkeletonError::BadTarget {
                        dof: d.name.clone(),
                        joint: j,
                        weight: w,
                    });
                }
            }
        }
        for m in &self.markers {
            if m.joint >= n {
                return Err(SkeletonError::BadMarker {
                    marker: m.name.clone(),
                    joint: m.joint,
                });
            }
        }
        Ok(())
    }

    /// Index of the joint with this name.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    /// Index of the DOF with this name.
    pub fn dof_index(&self, name: &str) -> Option<usize> {
        self.dofs.iter().position(|d| d.name == name)
    }

    /// Indices of the children of joint `j`, in order.
    pub fn children(&self, j: usize) -> Vec<usize> {
        self.joints
            .iter()
            .enumerate()
            .filter(|(_, c)| c.parent == Some(j))
            .map(|(i, _)| i)
            .collect()
    }

    /// The all-zero pose.
    pub fn zero_pose(&self) -> Vec<f64> {
        vec![0.0; self.dofs.len()]
    }

    fn check_pose(&self, pose: &[f64]) -> Result<(), PoseError> {
        if pose.len() != self.dofs.len() {
            return Err(PoseError::WrongLength {
                expected: self.dofs.len(),
                got: pose.len(),
            });
        }
        if let Some(i) = pose.iter().position(|v| !v.is_finite()) {
            return Err(PoseError::NonFinite {
                dof: self.dofs[i].name.clone(),
                index: i,
                value: pose[i],
            });
        }
        Ok(())
    }

    /// Joint parameters (radians / metres) of a pose: Σ weight × DOF value per joint.
    pub fn joint_parameters(&self, pose: &[f64]) -> Result<Vec<f64>, PoseError> {
        let mut params = vec![0.0; self.joints.len()];
        self.joint_parameters_into(pose, &mut params)?;
        Ok(params)
    }

    fn joint_parameters_into(&self, pose: &[f64], params: &mut [f64]) -> Result<(), PoseError> {
        self.check_pose(pose)?;
        params.fill(0.0);
        let n = params.len();
        for (d, &v) in self.dofs.iter().zip(pose) {
            for &(j, w) in &d.targets {
                if j >= n {
                    return Err(SkeletonError::BadTarget {
                        dof: d.name.clone(),
                        joint: j,
                        weight: w,
                    }
                    .into());
                }
                params[j] += w * v;
            }
        }
        Ok(())
    }

    fn fk_into(
        &self,
        pose: &[f64],
        params: &mut [f64],
        out: &mut [DAffine3],
    ) -> Result<(), PoseError> {
        self.joint_parameters_into(pose, params)?;
        for (i, j) in self.joints.iter().enumerate() {
            let axis = j
                .axis
                .try_normalize()
                .ok_or_else(|| SkeletonError::BadAxis {
                    joint: j.name.clone(),
                })?;
            let local = match j.kind {
                JointKind::Revolute => DAffine3::from_axis_angle(axis, params[i]),
                JointKind::Prismatic => DAffine3::from_translation(axis * params[i]),
            };
            let mut g = local;
            g.translation += j.scale * j.offset;
            out[i] = match j.parent {
                None => g,
                Some(p) if p < i => out[p] * g,
                Some(_) => return Err(SkeletonError::Unordered { joint: i }.into()),
            };
        }
        Ok(())
    }

    /// Global (world) transform of every joint for a pose:
    /// `G_j = G_parent · Translate(scale_j · offset_j) · Local_j(param_j)`.
    pub fn global_transforms(&self, pose: &[f64]) -> Result<Vec<DAffine3>, PoseError> {
        let mut params = vec![0.0; self.joints.len()];
        let mut out = vec![DAffine3::IDENTITY; self.joints.len()];
        self.fk_into(pose, &mut params, &mut out)?;
        Ok(out)
    }

    /// World positions of every joint for a pose.
    pub fn joint_positions(&self, pose: &[f64]) -> Result<Vec<DVec3>, PoseError> {
        Ok(self
            .global_transforms(pose)?
            .iter()
            .map(|g| g.translation)
            .collect())
    }

    /// Global transforms of every frame of a motion, in parallel: a flat
    /// `frames × joints` vector (frame `f`, joint `j` at `f * joints.len() + j`).
    pub fn global_transforms_batch(&self, motion: &Motion) -> Result<Vec<DAffine3>, PoseError> {
        let nj = self.joints.len();
        if motion.dof_count != self.dofs.len() {
            return Err(PoseError::WrongLength {
                expected: self.dofs.len(),
                got: motion.dof_count,
            });
        }
        if motion.values.len() != motion.len() * motion.dof_count {
            return Err(PoseError::WrongLength {
                expected: motion.len() * motion.dof_count,
                got: motion.values.len(),
            });
        }
        let mut out = vec![DAffine3::IDENTITY; nj * motion.len()];
        if nj == 0 {
            for f in 0..motion.len() {
                self.check_pose(motion.frame(f))
                    .map_err(|e| in_frame(f, e))?;
            }
            return Ok(out);
        }
        out.par_chunks_mut(nj).enumerate().try_for_each_init(
            || vec![0.0; nj],
            |params, (f, chunk)| {
                self.fk_into(motion.frame(f), params, chunk)
                    .map_err(|e| in_frame(f, e))
            },
        )?;
        Ok(out)
    }

    /// Skinning transforms `S_j = G_j(pose) · G_j(canonical)^-1`: they map the template
    /// (built at the canonical pose) to the pose.
    pub fn skinning_transforms(
        &self,
        pose: &[f64],
        canonical_pose: &[f64],
    ) -> Result<Vec<DAffine3>, PoseError> {
        let canon = self.global_transforms(canonical_pose)?;
        let posed = self.global_transforms(pose)?;
        Ok(posed
            .iter()
            .zip(&canon)
            .map(|(g, c)| *g * c.inverse())
            .collect())
    }

    /// The root chain: the first root joint, then, while the current joint has a
    /// single child with a zero offset, that child (e.g. a BVH root's channel joints,
    /// or ddc's `Root_tx … GlobalScale`). Empty for an empty skeleton.
    pub fn root_chain(&self) -> Vec<usize> {
        let Some(root) = self.joints.iter().position(|j| j.parent.is_none()) else {
            return Vec::new();
        };
        let mut chain = vec![root];
        let mut cur = root;
        loop {
            let kids = self.children(cur);
            if kids.len() == 1 && self.joints[kids[0]].offset == DVec3::ZERO {
                cur = kids[0];
                chain.push(cur);
            } else {
                return chain;
            }
        }
    }

    /// The root DOFs: DOFs with at least one target, all of whose targets are root-chain joints.
    pub fn root_dofs(&self) -> Vec<usize> {
        let chain = self.root_chain();
        self.dofs
            .iter()
            .enumerate()
            .filter(|(_, d)| {
                !d.targets.is_empty() && d.targets.iter().all(|(j, _)| chain.contains(j))
            })
            .map(|(i, _)| i)
            .collect()
    }
}

fn in_frame(frame: usize, e: PoseError) -> PoseError {
    PoseError::InFrame {
        frame,
        source: Box::new(e),
    }
}
