//! Skinning weights (sparse, CSR) and CPU skinning: linear blend skinning, dual
//! quaternion skinning and a batched many-frames fast path.

use crate::error::{PoseError, SkinError};
use crate::model::Skeleton;
use crate::motion::Motion;
use glam::{DAffine3, DMat3, DQuat, DVec3};
use rayon::prelude::*;

/// Per-vertex sparse skinning weights in CSR layout: vertex `v`'s influences are
/// `joints[offsets[v]..offsets[v+1]]` with the matching `weights`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SkinWeights {
    offsets: Vec<usize>,
    joints: Vec<u32>,
    weights: Vec<f32>,
}

impl SkinWeights {
    /// Builds weights from one `(joint, weight)` list per vertex.
    pub fn from_lists(lists: &[Vec<(u32, f32)>]) -> Self {
        let mut s = SkinWeights {
            offsets: Vec::with_capacity(lists.len() + 1),
            joints: Vec::new(),
            weights: Vec::new(),
        };
        s.offsets.push(0);
        for l in lists {
            for &(j, w) in l {
                s.joints.push(j);
                s.weights.push(w);
            }
            s.offsets.push(s.joints.len());
        }
        s
    }

    /// Builds weights from CSR arrays, checking that they are consistent.
    pub fn from_csr(
        offsets: Vec<usize>,
        joints: Vec<u32>,
        weights: Vec<f32>,
    ) -> Result<Self, SkinError> {
        if joints.len() != weights.len() {
            return Err(SkinError::SizeMismatch {
                what: "weights per joint index",
                expected: joints.len(),
                got: weights.len(),
            });
        }
        let ok = offsets.first() == Some(&0)
            && offsets.last() == Some(&joints.len())
            && offsets.windows(2).all(|w| w[0] <= w[1]);
        if !ok {
            return Err(SkinError::SizeMismatch {
                what: "CSR offsets (must start at 0, not decrease, end at the entry count)",
                expected: joints.len(),
                got: offsets.last().copied().unwrap_or(0),
            });
        }
        Ok(SkinWeights {
            offsets,
            joints,
            weights,
        })
    }

    /// Builds weights from a dense row-major `vertices × n_joints` matrix, keeping
    /// non-zero entries.
    pub fn from_dense(dense: &[f32], n_joints: usize) -> Result<Self, SkinError> {
        if n_joints == 0 || !dense.len().is_multiple_of(n_joints) {
            return Err(SkinError::SizeMismatch {
                what: "dense weights length (a multiple of the joint count)",
                expected: n_joints,
                got: dense.len(),
            });
        }
        let lists: Vec<Vec<(u32, f32)>> = dense
            .chunks(n_joints)
            .map(|row| {
                row.iter()
                    .enumerate()
                    .filter(|(_, w)| **w != 0.0)
                    .map(|(j, &w)| (j as u32, w))
                    .collect()
            })
            .collect();
        Ok(Self::from_lists(&lists))
    }

    /// The dense row-major `vertices × n_joints` matrix.
    pub fn to_dense(&self, n_joints: usize) -> Result<Vec<f32>, SkinError> {
        let mut d = vec![0.0f32; self.vertex_count() * n_joints];
        for v in 0..self.vertex_count() {
            let (js, ws) = self.influences(v);
            for (&j, &w) in js.iter().zip(ws) {
                if j as usize >= n_joints {
                    return Err(SkinError::JointOutOfRange {
                        vertex: v,
                        joint: j as usize,
                        count: n_joints,
                    });
                }
                d[v * n_joints + j as usize] += w;
            }
        }
        Ok(d)
    }

    /// Number of vertices.
    pub fn vertex_count(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// The joint indices and weights of vertex `v` (empty when out of range).
    pub fn influences(&self, v: usize) -> (&[u32], &[f32]) {
        match (self.offsets.get(v), self.offsets.get(v + 1)) {
            (Some(&a), Some(&b)) => (&self.joints[a..b], &self.weights[a..b]),
            _ => (&[], &[]),
        }
    }

    /// CSR row offsets (`vertex_count() + 1` entries).
    pub fn offsets(&self) -> &[usize] {
        &self.offsets
    }

    /// Joint index of every entry.
    pub fn joints(&self) -> &[u32] {
        &self.joints
    }

    /// Weight of every entry.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// Largest joint index used, if any.
    pub fn max_joint(&self) -> Option<u32> {
        self.joints.iter().copied().max()
    }

    /// Scales every vertex's weights to sum to 1 (vertices summing to 0 are left alone).
    pub fn normalize(&mut self) {
        for v in 0..self.vertex_count() {
            let (a, b) = (self.offsets[v], self.offsets[v + 1]);
            let sum: f64 = self.weights[a..b].iter().map(|&w| w as f64).sum();
            if sum > 0.0 {
                for w in &mut self.weights[a..b] {
                    *w = (*w as f64 / sum) as f32;
                }
            }
        }
    }

    /// The largest `|Σ weights − 1|` over vertices (0 for no vertices).
    pub fn max_sum_error(&self) -> f64 {
        (0..self.vertex_count())
            .map(|v| {
                let s: f64 = self.influences(v).1.iter().map(|&w| w as f64).sum();
                (s - 1.0).abs()
            })
            .fold(0.0, f64::max)
    }

    fn check(&self, n_vertices: usize, n_transforms: usize) -> Result<(), SkinError> {
        if self.vertex_count() != n_vertices {
            return Err(SkinError::SizeMismatch {
                what: "vertices in the weights",
                expected: n_vertices,
                got: self.vertex_count(),
            });
        }
        for v in 0..self.vertex_count() {
            let (js, ws) = self.influences(v);
            for (&j, &w) in js.iter().zip(ws) {
                if j as usize >= n_transforms {
                    return Err(SkinError::JointOutOfRange {
                        vertex: v,
                        joint: j as usize,
                        count: n_transforms,
                    });
                }
                if !w.is_finite() {
                    return Err(SkinError::BadWeight {
                        vertex: v,
                        weight: w,
                    });
                }
            }
        }
        Ok(())
    }
}

fn check_out(rest: &[[f32; 3]], out: &[[f32; 3]]) -> Result<(), SkinError> {
    if out.len() != rest.len() {
        return Err(SkinError::SizeMismatch {
            what: "output vertices",
            expected: rest.len(),
            got: out.len(),
        });
    }
    Ok(())
}

/// Linear blend skinning: `out_v = Σ_j w_vj · S_j · rest_v`, in f64, with `transforms`
/// the skinning transforms (one per joint).
pub fn linear_blend_skinning(
    rest: &[[f32; 3]],
    weights: &SkinWeights,
    transforms: &[DAffine3],
    out: &mut [[f32; 3]],
) -> Result<(), SkinError> {
    check_out(rest, out)?;
    weights.check(rest.len(), transforms.len())?;
    out.par_iter_mut().enumerate().for_each(|(v, o)| {
        let p = DVec3::from(rest[v].map(f64::from));
        let (js, ws) = weights.influences(v);
        let mut acc = DVec3::ZERO;
        for (&j, &w) in js.iter().zip(ws) {
            acc += w as f64 * transforms[j as usize].transform_point3(p);
        }
        *o = acc.as_vec3().to_array();
    });
    Ok(())
}

/// A unit dual quaternion `real + ε dual` for a rigid transform.
#[derive(Clone, Copy, Debug)]
struct DualQuat {
    real: DQuat,
    dual: DQuat,
}

impl DualQuat {
    /// The rigid part of an affine transform: columns normalized (scale removed),
    /// rotation from the resulting matrix, translation kept.
    fn from_affine(a: &DAffine3) -> Self {
        let m = a.matrix3;
        let m = DMat3::from_cols(
            m.x_axis.try_normalize().unwrap_or(DVec3::X),
            m.y_axis.try_normalize().unwrap_or(DVec3::Y),
            m.z_axis.try_normalize().unwrap_or(DVec3::Z),
        );
        let real = DQuat::from_mat3(&m).normalize();
        let t = a.translation;
        let dual = DQuat::from_xyzw(t.x, t.y, t.z, 0.0) * real * 0.5;
        DualQuat { real, dual }
    }
}

/// Dual quaternion skinning (Kavan et al.): per-joint unit dual quaternions, blended
/// with each influence's sign aligned to the hemisphere of the vertex's dominant
/// (largest-weight) influence, then normalized. DQS uses only the rigid part of the
/// transforms: any scale or shear in them is dropped (columns normalized).
pub fn dual_quaternion_skinning(
    rest: &[[f32; 3]],
    weights: &SkinWeights,
    transforms: &[DAffine3],
    out: &mut [[f32; 3]],
) -> Result<(), SkinError> {
    check_out(rest, out)?;
    weights.check(rest.len(), transforms.len())?;
    let dqs: Vec<DualQuat> = transforms.iter().map(DualQuat::from_affine).collect();
    out.par_iter_mut().enumerate().for_each(|(v, o)| {
        let p = DVec3::from(rest[v].map(f64::from));
        let (js, ws) = weights.influences(v);
        let Some(dom) = ws
            .iter()
            .enumerate()
            .max_by(|a, b| a.1.total_cmp(b.1))
            .map(|(k, _)| js[k] as usize)
        else {
            *o = [0.0; 3];
            return;
        };
        let pivot = dqs[dom].real;
        let (mut r, mut d) = (
            DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0),
            DQuat::from_xyzw(0.0, 0.0, 0.0, 0.0),
        );
        for (&j, &w) in js.iter().zip(ws) {
            let q = dqs[j as usize];
            let s = if q.real.dot(pivot) < 0.0 {
                -(w as f64)
            } else {
                w as f64
            };
            r += q.real * s;
            d += q.dual * s;
        }
        let len = r.length();
        if len <= 1e-300 {
            *o = [0.0; 3];
            return;
        }
        let (r, d) = (r * (1.0 / len), d * (1.0 / len));
        let rv = DVec3::new(r.x, r.y, r.z);
        let dv = DVec3::new(d.x, d.y, d.z);
        let t = 2.0 * (r.w * dv - d.w * rv + rv.cross(dv));
        // Rotation by a (possibly non-unit after blending, here unit) quaternion.
        let q = p + 2.0 * rv.cross(rv.cross(p) + r.w * p);
        *o = (q + t).as_vec3().to_array();
    });
    Ok(())
}

/// Poses many frames at once with LBS, the fast path for whole motions: FK per frame
/// (f64), skinning transforms against `canonical_pose` converted once per frame to f32
/// 3×4 matrices, then an f32 inner loop; frames run in parallel. `out` holds
/// `motion.len() × rest.len()` positions, frame-major.
pub fn pose_frames(
    skeleton: &Skeleton,
    motion: &Motion,
    canonical_pose: &[f64],
    rest: &[[f32; 3]],
    weights: &SkinWeights,
    out: &mut [[f32; 3]],
) -> Result<(), SkinError> {
    let nj = skeleton.joints.len();
    let nv = rest.len();
    if out.len() != nv * motion.len() {
        return Err(SkinError::SizeMismatch {
            what: "output positions (frames × vertices)",
            expected: nv * motion.len(),
            got: out.len(),
        });
    }
    weights.check(nv, nj)?;
    if motion.dof_count != skeleton.dofs.len()
        || motion.values.len() != motion.len() * motion.dof_count
    {
        return Err(PoseError::WrongLength {
            expected: skeleton.dofs.len(),
            got: motion.dof_count,
        }
        .into());
    }
    let canon_inv: Vec<DAffine3> = skeleton
        .global_transforms(canonical_pose)?
        .iter()
        .map(DAffine3::inverse)
        .collect();
    if nv == 0 {
        return Ok(());
    }
    let js = weights.joints();
    let ws = weights.weights();
    let offs = weights.offsets();
    out.par_chunks_mut(nv).enumerate().try_for_each_init(
        || vec![[0.0f32; 12]; nj],
        |mats, (f, frame_out)| -> Result<(), SkinError> {
            let g =
                skeleton
                    .global_transforms(motion.frame(f))
                    .map_err(|e| PoseError::InFrame {
                        frame: f,
                        source: Box::new(e),
                    })?;
            for ((m, g), ci) in mats.iter_mut().zip(&g).zip(&canon_inv) {
                *m = to_f32_3x4(&(*g * *ci));
            }
            for (v, o) in frame_out.iter_mut().enumerate() {
                let mut a = [0.0f32; 12];
                for k in offs[v]..offs[v + 1] {
                    let m = &mats[js[k] as usize];
                    let w = ws[k];
                    for i in 0..12 {
                        a[i] += w * m[i];
                    }
                }
                let [x, y, z] = rest[v];
                *o = [
                    a[0] * x + a[1] * y + a[2] * z + a[3],
                    a[4] * x + a[5] * y + a[6] * z + a[7],
                    a[8] * x + a[9] * y + a[10] * z + a[11],
                ];
            }
            Ok(())
        },
    )
}

/// Row-major 3×4 `[R | t]` in f32.
fn to_f32_3x4(a: &DAffine3) -> [f32; 12] {
    let m = a.matrix3;
    let t = a.translation;
    [
        m.x_axis.x as f32,
        m.y_axis.x as f32,
        m.z_axis.x as f32,
        t.x as f32,
        m.x_axis.y as f32,
        m.y_axis.y as f32,
        m.z_axis.y as f32,
        t.y as f32,
        m.x_axis.z as f32,
        m.y_axis.z as f32,
        m.z_axis.z as f32,
        t.z as f32,
    ]
}
