//! Differentiable geometry ops: linear blend skinning, pinhole projection and the
//! barycentric interpolation over a rasterizer's visibility (nvdiffrast style).
//!
//! Gradient contracts (all through burn's autodiff unless noted):
//! - [`lbs`]: `∂x_i/∂w_ij = S_j [x̄_i; 1]`, `∂x_i/∂S_j = w_ij [x̄_i; 1]ᵀ`, `∂x_i/∂x̄_i = Σ_j w_ij R_j`.
//! - [`project`]: the pinhole Jacobian `∂u/∂x_c = (fx/z, 0, -fx x/z²)`, `∂v/∂x_c = (0, fy/z, -fy y/z²)`;
//!   `∂depth/∂x_c = (0, 0, 1)`; gradients also reach `K`, `R`, `t`.
//! - [`interpolate`]: visibility (which triangle covers a pixel) is a constant input; the
//!   pixel's barycentrics are recomputed from the three projected vertices, so gradients
//!   reach the interpolated attributes (`∂c/∂a_k = λ_k`) and the projected vertex positions
//!   (`∂c/∂p_k = Σ_m a_m ∂λ_m/∂p_k`). Occlusion edges get no gradient (the silhouette loss
//!   covers them).

use burn::tensor::{Device, Int, Tensor, TensorData};
use vinecs_capture::Camera;

/// Linear blend skinning of shared canonical points `[N, 3]` with per-pose weights
/// `[B, N, J]` and skinning transforms `[B, J, 3, 4]` (rows of `S_j = G_j(θ) G_j(θ_c)⁻¹`),
/// giving posed points `[B, N, 3]`: `x_i = Σ_j w_ij S_j [x̄_i; 1]`.
pub fn lbs(points: Tensor<2>, weights: Tensor<3>, transforms: Tensor<4>) -> Tensor<3> {
    lbs_batched(points.unsqueeze_dim::<3>(0), weights, transforms)
}

/// [`lbs`] with per-pose canonical points `[B, N, 3]` (or `[1, N, 3]`, broadcast), as the
/// displacement ablation needs.
pub fn lbs_batched(points: Tensor<3>, weights: Tensor<3>, transforms: Tensor<4>) -> Tensor<3> {
    let [b, n, _] = weights.dims();
    let [_, j, _, _] = transforms.dims();
    let [pb, pn, _] = points.dims();
    let blended = weights
        .matmul(transforms.reshape([b, j, 12]))
        .reshape([b, n, 3, 4]);
    let ones = Tensor::ones([pb, pn, 1], &points.device());
    let homo = Tensor::cat(vec![points, ones], 2).reshape([pb, pn, 1, 4]);
    (blended * homo).sum_dim(3).reshape([b, n, 3])
}

/// Per-vertex blended linear parts `A_i = Σ_j w_ij R_j`, `[B, N, 3, 3]`, of skinning
/// transforms `[B, J, 3, 4]`.
pub fn blended_linear(weights: Tensor<3>, transforms: Tensor<4>) -> Tensor<4> {
    let [b, n, _] = weights.dims();
    let [_, j, _, _] = transforms.dims();
    let lin = transforms
        .slice([0..b, 0..j, 0..3, 0..3])
        .reshape([b, j, 9]);
    weights.matmul(lin).reshape([b, n, 3, 3])
}

/// Skinning transforms of one pose as a `[J, 3, 4]` row-major f32 array (input to
/// [`lbs`] after stacking poses), from `vinecs_skeleton::Skeleton::skinning_transforms`.
pub fn transforms_to_rows(transforms: &[glam::DAffine3]) -> Vec<f32> {
    let mut out = Vec::with_capacity(transforms.len() * 12);
    for t in transforms {
        let m = t.matrix3;
        for r in 0..3 {
            out.push(m.x_axis[r] as f32);
            out.push(m.y_axis[r] as f32);
            out.push(m.z_axis[r] as f32);
            out.push(t.translation[r] as f32);
        }
    }
    out
}

/// Cameras as tensors: intrinsics `k [V, 3, 3]`, world→camera rotations `r [V, 3, 3]` and
/// translations `t [V, 3]` (OpenCV pinhole, `x_c = R X + t`).
#[derive(Clone, Debug)]
pub struct CameraTensors {
    /// Intrinsic matrices `K`, `[V, 3, 3]`.
    pub k: Tensor<3>,
    /// Rotations `R`, `[V, 3, 3]`.
    pub r: Tensor<3>,
    /// Translations `t`, `[V, 3]`.
    pub t: Tensor<2>,
}

impl CameraTensors {
    /// Tensors of `cameras` on `device` (distortion is ignored: images are undistorted at import).
    pub fn from_cameras(cameras: &[Camera], device: &Device) -> Self {
        let v = cameras.len();
        let mut k = Vec::with_capacity(v * 9);
        let mut r = Vec::with_capacity(v * 9);
        let mut t = Vec::with_capacity(v * 3);
        for c in cameras {
            let km = c.intrinsic_matrix();
            for row in 0..3 {
                for col in 0..3 {
                    k.push(km.col(col)[row] as f32);
                    r.push(c.rotation.col(col)[row] as f32);
                }
                t.push(c.translation[row] as f32);
            }
        }
        CameraTensors {
            k: Tensor::from_data(TensorData::new(k, [v, 3, 3]), device),
            r: Tensor::from_data(TensorData::new(r, [v, 3, 3]), device),
            t: Tensor::from_data(TensorData::new(t, [v, 3]), device),
        }
    }

    /// Number of views `V`.
    pub fn views(&self) -> usize {
        self.k.dims()[0]
    }
}

/// Projects posed points `[B, N, 3]` into every camera: pixel coordinates `[B, V, N, 2]`
/// (pixel centres at integer + 0.5) and camera depths `[B, V, N]`.
pub fn project(points: Tensor<3>, cameras: &CameraTensors) -> (Tensor<4>, Tensor<3>) {
    let [b, n, _] = points.dims();
    let v = cameras.views();
    let rt = cameras.r.clone().swap_dims(1, 2).unsqueeze_dim::<4>(0); // [1,V,3,3]
    let xc = points.unsqueeze_dim::<4>(1).matmul(rt) + cameras.t.clone().reshape([1, v, 1, 3]);
    let kt = cameras.k.clone().swap_dims(1, 2).unsqueeze_dim::<4>(0);
    let hom = xc.clone().matmul(kt); // [B,V,N,3]
    let z = hom.clone().slice([0..b, 0..v, 0..n, 2..3]);
    let uv = hom.slice([0..b, 0..v, 0..n, 0..2]) / z;
    let depth = xc.slice([0..b, 0..v, 0..n, 2..3]).reshape([b, v, n]);
    (uv, depth)
}

/// The covered pixels to shade, from the (non-differentiable) rasterizer: for each sample
/// its image (a flattened pose × view index), pixel centre and front triangle's vertices.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct PixelSamples {
    /// Image index of each sample, in `0..I`.
    pub image: Vec<u32>,
    /// Pixel centre `(x + 0.5, y + 0.5)` of each sample.
    pub centre: Vec<[f32; 2]>,
    /// The three vertex ids of the sample's front triangle.
    pub triangle: Vec<[u32; 3]>,
}

impl PixelSamples {
    /// Number of samples.
    pub fn len(&self) -> usize {
        self.image.len()
    }

    /// True without samples.
    pub fn is_empty(&self) -> bool {
        self.image.is_empty()
    }

    /// Flat row indices `image · N + vertex` into `[I · N]` rows, corner `k` (0, 1, 2).
    pub fn corner_rows(&self, n_vertices: usize, k: usize) -> Vec<i64> {
        self.image
            .iter()
            .zip(&self.triangle)
            .map(|(&i, t)| i as i64 * n_vertices as i64 + t[k] as i64)
            .collect()
    }
}

/// An index tensor from `i64` values.
pub fn index_tensor(values: Vec<i64>, device: &Device) -> Tensor<1, Int> {
    let n = values.len();
    Tensor::from_data(TensorData::new(values, [n]), device)
}

/// A float tensor of shape `shape` from row-major `values`.
pub fn float_tensor<const D: usize>(
    values: Vec<f32>,
    shape: [usize; D],
    device: &Device,
) -> Tensor<D> {
    Tensor::from_data(TensorData::new(values, shape), device)
}

/// Barycentric coordinates `[S, 3]` of each sample's pixel centre in its triangle, recomputed
/// from projected vertex positions `uv [I, N, 2]` (differentiable in `uv`).
pub fn barycentrics(uv: Tensor<3>, samples: &PixelSamples) -> Tensor<2> {
    let [i, n, _] = uv.dims();
    let device = uv.device();
    let s = samples.len();
    let flat = uv.reshape([i * n, 2]);
    let p: Vec<Tensor<2>> = (0..3)
        .map(|k| {
            flat.clone()
                .select(0, index_tensor(samples.corner_rows(n, k), &device))
        })
        .collect();
    let centre: Vec<f32> = samples.centre.iter().flat_map(|c| *c).collect();
    let q = float_tensor(centre, [s, 2], &device);
    let col = |t: &Tensor<2>, c: usize| t.clone().slice([0..s, c..c + 1]);
    // Signed doubled areas: λ0 ∝ cross(p1 - q, p2 - q), etc.
    let cross = |a: &Tensor<2>, b: &Tensor<2>| {
        let da = a.clone() - q.clone();
        let db = b.clone() - q.clone();
        col(&da, 0) * col(&db, 1) - col(&da, 1) * col(&db, 0)
    };
    let l0 = cross(&p[1], &p[2]);
    let l1 = cross(&p[2], &p[0]);
    let l2 = cross(&p[0], &p[1]);
    let area = l0.clone() + l1.clone() + l2.clone();
    Tensor::cat(vec![l0, l1, l2], 1) / area
}

/// Interpolates per-vertex attributes `values [I, N, C]` at the samples, `[S, C]`:
/// `Σ_k λ_k a_{t_k}` with barycentrics from [`barycentrics`].
pub fn interpolate(values: Tensor<3>, uv: Tensor<3>, samples: &PixelSamples) -> Tensor<2> {
    let [i, n, c] = values.dims();
    let device = values.device();
    let s = samples.len();
    let lambda = barycentrics(uv, samples);
    let flat = values.reshape([i * n, c]);
    let mut out: Option<Tensor<2>> = None;
    for k in 0..3 {
        let a = flat
            .clone()
            .select(0, index_tensor(samples.corner_rows(n, k), &device));
        let term = a * lambda.clone().slice([0..s, k..k + 1]);
        out = Some(match out {
            None => term,
            Some(o) => o + term,
        });
    }
    out.expect("three corners")
}
