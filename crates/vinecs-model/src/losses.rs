//! The training losses of the paper, as differentiable tensor functions returning `[1]`
//! tensors. The CPU side (rasterizer, boundary vertices, distance transforms, contour
//! matching) supplies plain arrays; these functions turn them into constant tensors.
//!
//! Every loss is a mean over its terms (not the paper's sum) so that loss weights do not
//! change with the mesh resolution, the number of views or the number of sampled pixels.

use crate::ops::{PixelSamples, float_tensor, index_tensor, interpolate};
use burn::tensor::{Device, Tensor};
use std::collections::BTreeSet;

fn zero(device: &Device) -> Tensor<1> {
    Tensor::zeros([1], device)
}

/// Ground-truth inputs of the silhouette loss for `I` images of `width × height` pixels.
#[derive(Clone, Debug, Default)]
pub struct SilhouetteTargets {
    /// Image width in pixels.
    pub width: usize,
    /// Image height in pixels.
    pub height: usize,
    /// Per image, the row-major distance transform (pixels) to the ground-truth contour.
    pub distance: Vec<Vec<f32>>,
    /// `(image, vertex)` pairs: the model's boundary vertices in each image
    /// (from `vinecs_raster::boundary_vertices`).
    pub boundary: Vec<(u32, u32)>,
    /// `(image, vertex, pixel centre)`: each ground-truth contour pixel with its nearest
    /// projected boundary vertex within the match radius (see [`match_contour_pixels`]).
    pub contour_matches: Vec<(u32, u32, [f32; 2])>,
}

/// Bilinearly samples each image's distance map at the projections of its boundary vertices:
/// `[B_total]`. Sample positions are clamped to the pixel-centre grid; the gradient with
/// respect to `uv` is the bilinear spatial gradient of the distance map.
pub fn sample_distance(uv: Tensor<3>, targets: &SilhouetteTargets) -> Tensor<1> {
    let [i, n, _] = uv.dims();
    let device = uv.device();
    let m = targets.boundary.len();
    let (w, h) = (targets.width, targets.height);
    let rows: Vec<i64> = targets
        .boundary
        .iter()
        .map(|&(img, v)| img as i64 * n as i64 + v as i64)
        .collect();
    let p = uv
        .reshape([i * n, 2])
        .select(0, index_tensor(rows, &device)); // [M,2]
    let host: Vec<f32> = p
        .clone()
        .detach()
        .into_data()
        .try_to_vec::<f32>()
        .expect("f32 positions");
    let mut x0s = Vec::with_capacity(m);
    let mut y0s = Vec::with_capacity(m);
    let mut corners = Vec::with_capacity(m * 4);
    for (b, &(img, _)) in targets.boundary.iter().enumerate() {
        let gx = (host[2 * b] - 0.5).clamp(0.0, (w - 1) as f32);
        let gy = (host[2 * b + 1] - 0.5).clamp(0.0, (h - 1) as f32);
        let x0 = (gx.floor() as usize).min(w.saturating_sub(2));
        let y0 = (gy.floor() as usize).min(h.saturating_sub(2));
        let x1 = (x0 + 1).min(w - 1);
        let y1 = (y0 + 1).min(h - 1);
        let d = &targets.distance[img as usize];
        corners.extend_from_slice(&[
            d[y0 * w + x0],
            d[y0 * w + x1],
            d[y1 * w + x0],
            d[y1 * w + x1],
        ]);
        x0s.push(x0 as f32);
        y0s.push(y0 as f32);
    }
    let c = float_tensor(corners, [m, 4], &device);
    let col = |t: &Tensor<2>, k: usize| t.clone().slice([0..m, k..k + 1]);
    let fx = (col(&p, 0).clamp(0.5, w as f32 - 0.5) - 0.5) - float_tensor(x0s, [m, 1], &device);
    let fy = (col(&p, 1).clamp(0.5, h as f32 - 0.5) - 0.5) - float_tensor(y0s, [m, 1], &device);
    let top = col(&c, 0) + fx.clone() * (col(&c, 1) - col(&c, 0));
    let bottom = col(&c, 2) + fx * (col(&c, 3) - col(&c, 2));
    (top.clone() + fy * (bottom - top)).reshape([m])
}

/// Silhouette loss (supplement, after Habermann et al.) on projected vertices `uv [I, N, 2]`:
/// `mean_{boundary} d(π(x_i))² + mean_{contour pixels} ‖π(x_p) − p‖²`.
/// Term 1's gradient is `2 d ∇d` (bilinear); term 2 pulls the matched vertex onto the pixel.
pub fn silhouette_loss(uv: Tensor<3>, targets: &SilhouetteTargets) -> Tensor<1> {
    silhouette_loss_scaled(uv, targets, [1.0, 1.0])
}

/// [`silhouette_loss`] with its two terms multiplied by `scales` (the summed reduction).
pub fn silhouette_loss_scaled(
    uv: Tensor<3>,
    targets: &SilhouetteTargets,
    scales: [f32; 2],
) -> Tensor<1> {
    let device = uv.device();
    let [i, n, _] = uv.dims();
    let mut loss = zero(&device);
    if !targets.boundary.is_empty() {
        loss = loss
            + sample_distance(uv.clone(), targets)
                .square()
                .mean()
                .mul_scalar(scales[0])
                .reshape([1]);
    }
    let m = targets.contour_matches.len();
    if m > 0 {
        let rows: Vec<i64> = targets
            .contour_matches
            .iter()
            .map(|&(img, v, _)| img as i64 * n as i64 + v as i64)
            .collect();
        let pix: Vec<f32> = targets.contour_matches.iter().flat_map(|c| c.2).collect();
        let p = uv
            .reshape([i * n, 2])
            .select(0, index_tensor(rows, &device));
        let d = p - float_tensor(pix, [m, 2], &device);
        loss = loss
            + d.square()
                .sum_dim(1)
                .mean()
                .mul_scalar(scales[1])
                .reshape([1]);
    }
    loss
}

/// Matches every contour pixel of image `image` to its nearest projected boundary vertex
/// within `radius` pixels (brute force over that image's boundary vertices), appending
/// `(image, vertex, pixel)` to `out`. `uv` are the image's projected positions `[N][2]`.
pub fn match_contour_pixels(
    image: u32,
    uv: &[[f32; 2]],
    boundary: &[u32],
    contour_pixels: &[[f32; 2]],
    radius: f32,
    out: &mut Vec<(u32, u32, [f32; 2])>,
) {
    let r2 = radius * radius;
    for p in contour_pixels {
        let mut best = (f32::INFINITY, u32::MAX);
        for &v in boundary {
            let q = uv[v as usize];
            let d = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
            if d < best.0 {
                best = (d, v);
            }
        }
        if best.0 <= r2 {
            out.push((image, best.1, *p));
        }
    }
}

/// Rendering loss: mean over the samples of `Σ_rgb |render − target|`, where the render
/// interpolates per-vertex colours `[I, N, 3]` at each sample (see [`crate::ops::interpolate`]).
/// The samples are the pixels covered by the model and inside the eroded ground-truth mask;
/// `targets` holds their captured colours.
pub fn rendering_loss(
    colours: Tensor<3>,
    uv: Tensor<3>,
    samples: &PixelSamples,
    targets: &[[f32; 3]],
) -> Tensor<1> {
    let device = colours.device();
    if samples.is_empty() {
        return zero(&device);
    }
    let s = samples.len();
    let rendered = interpolate(colours, uv, samples);
    let t = float_tensor(targets.iter().flat_map(|c| *c).collect(), [s, 3], &device);
    (rendered - t).abs().sum().div_scalar(s as f32).reshape([1])
}

/// Uniform one-ring neighbourhoods padded to a fixed width `K`: row `i` lists `K` neighbour
/// ids with weights `1/|N_i|` (padding entries point at `i` with weight 0).
#[derive(Clone, Debug, PartialEq)]
pub struct NeighbourTable {
    /// Vertex count `N`.
    pub vertices: usize,
    /// Padded width `K` (the largest valence).
    pub width: usize,
    /// Neighbour ids, `[N · K]`.
    pub indices: Vec<i64>,
    /// Averaging weights, `[N · K]`.
    pub weights: Vec<f32>,
}

impl NeighbourTable {
    /// The one-ring table of a triangle mesh with `vertices` vertices.
    pub fn from_triangles(vertices: usize, triangles: &[[u32; 3]]) -> Self {
        let mut sets = vec![BTreeSet::new(); vertices];
        for t in triangles {
            for k in 0..3 {
                let (a, b) = (t[k] as usize, t[(k + 1) % 3] as usize);
                sets[a].insert(b);
                sets[b].insert(a);
            }
        }
        let width = sets.iter().map(|s| s.len()).max().unwrap_or(0).max(1);
        let mut indices = Vec::with_capacity(vertices * width);
        let mut weights = Vec::with_capacity(vertices * width);
        for (i, s) in sets.iter().enumerate() {
            let w = if s.is_empty() {
                0.0
            } else {
                1.0 / s.len() as f32
            };
            for &k in s {
                indices.push(k as i64);
                weights.push(w);
            }
            for _ in s.len()..width {
                indices.push(i as i64);
                weights.push(0.0);
            }
        }
        NeighbourTable {
            vertices,
            width,
            indices,
            weights,
        }
    }

    /// Host-side uniform Laplacian `δ_i = v_i − mean_{k ∈ N_i} v_k` of `points [N][3]`.
    pub fn delta_host(&self, points: &[[f32; 3]]) -> Vec<f32> {
        let mut out = Vec::with_capacity(self.vertices * 3);
        for (i, p) in points.iter().enumerate().take(self.vertices) {
            let mut m = [0.0f32; 3];
            let mut has = false;
            for s in 0..self.width {
                let w = self.weights[i * self.width + s];
                if w > 0.0 {
                    has = true;
                    let q = points[self.indices[i * self.width + s] as usize];
                    for c in 0..3 {
                        m[c] += w * q[c];
                    }
                }
            }
            for c in 0..3 {
                out.push(if has { p[c] - m[c] } else { 0.0 });
            }
        }
        out
    }
}

/// Uniform Laplacian vectors `δ_i(v) = v_i − mean_{k ∈ N_i} v_k` of points `[B, N, 3]`.
pub fn laplacian_vectors(points: Tensor<3>, table: &NeighbourTable) -> Tensor<3> {
    let [b, n, _] = points.dims();
    let device = points.device();
    let k = table.width;
    let nb = points
        .clone()
        .select(1, index_tensor(table.indices.clone(), &device))
        .reshape([b, n, k, 3]);
    let w = float_tensor(table.weights.clone(), [1, n, k, 1], &device);
    let mean = (nb * w).sum_dim(2).reshape([b, n, 3]);
    // Isolated vertices (all weights 0) keep δ = 0.
    let has: Vec<f32> = table
        .weights
        .chunks(k)
        .map(|r| if r.iter().any(|&x| x > 0.0) { 1.0 } else { 0.0 })
        .collect();
    (points - mean) * float_tensor(has, [1, n, 1], &device)
}

/// The paper's Laplacian loss, `mean_i ‖v_i − mean_{k ∈ N_i} v_k‖²`, of points `[B, N, 3]`.
pub fn laplacian_loss_absolute(points: Tensor<3>, table: &NeighbourTable) -> Tensor<1> {
    let [b, n, _] = points.dims();
    laplacian_vectors(points, table)
        .square()
        .sum()
        .div_scalar((b * n) as f32)
        .reshape([1])
}

/// The default deviation Laplacian loss, `mean_i ‖δ_i(v) − A_i δ_i(v̄)‖²`, with rest Laplacians
/// `rest_delta [N, 3]` and per-vertex blended linear parts `blended [B, N, 3, 3]`
/// (see [`crate::ops::blended_linear`]); zero for rigid motion of the whole mesh.
pub fn laplacian_loss_deviation(
    points: Tensor<3>,
    rest_delta: Tensor<2>,
    blended: Tensor<4>,
    table: &NeighbourTable,
) -> Tensor<1> {
    let [b, n, _] = points.dims();
    let delta = laplacian_vectors(points, table);
    let rotated = (blended * rest_delta.reshape([1, n, 1, 3]))
        .sum_dim(3)
        .reshape([b, n, 3]);
    (delta - rotated)
        .square()
        .sum()
        .div_scalar((b * n) as f32)
        .reshape([1])
}

/// The skinning regularizer's constant penalty `(d_geo(i, A_j) / d_max)^r`, `[N · J]`, from
/// geodesic distances `[N · J]` (vertex to each joint's set `A_j`); `d_max` defaults to the
/// largest finite entry. Unreachable (infinite) entries get penalty 1.
pub fn geodesic_penalty(geodesics: &[f32], exponent: f32, d_max: Option<f32>) -> Vec<f32> {
    let d_max = d_max.unwrap_or_else(|| {
        geodesics
            .iter()
            .copied()
            .filter(|d| d.is_finite())
            .fold(0.0f32, f32::max)
    });
    geodesics
        .iter()
        .map(|&d| {
            if !d.is_finite() || d_max <= 0.0 {
                1.0
            } else {
                (d / d_max).clamp(0.0, 1.0).powf(exponent)
            }
        })
        .collect()
}

/// Skinning regularizer: `mean_{b,i} Σ_j w_ij (d_geo(i, A_j)/d_max)^r` for weights
/// `[B, N, J]` and the penalty `[N, J]` from [`geodesic_penalty`].
pub fn skinning_regularizer(weights: Tensor<3>, penalty: Tensor<2>) -> Tensor<1> {
    let [b, n, j] = weights.dims();
    (weights * penalty.reshape([1, n, j]))
        .sum()
        .div_scalar((b * n) as f32)
        .reshape([1])
}

/// The rigid skin vertices `R ∩ G`: skin-labelled vertices whose largest initial weight
/// exceeds `u` (the paper: 0.95). `initial` is `[N · J]` row-major.
pub fn rigid_skin_vertices(initial: &[f32], joints: usize, is_skin: &[bool], u: f32) -> Vec<u32> {
    initial
        .chunks(joints)
        .zip(is_skin)
        .enumerate()
        .filter(|(_, (w, skin))| **skin && w.iter().copied().fold(f32::MIN, f32::max) > u)
        .map(|(i, _)| i as u32)
        .collect()
}

/// Part regularizer: `mean_{b, i ∈ R∩G} ‖w_i − w_init,i‖²` for weights `[B, N, J]`, initial
/// weights `[N, J]` and the vertex set from [`rigid_skin_vertices`].
pub fn part_regularizer(weights: Tensor<3>, initial: Tensor<2>, vertices: &[u32]) -> Tensor<1> {
    let device = weights.device();
    if vertices.is_empty() {
        return zero(&device);
    }
    let [b, _, j] = weights.dims();
    let m = vertices.len();
    let idx = index_tensor(vertices.iter().map(|&v| v as i64).collect(), &device);
    let w = weights.select(1, idx.clone());
    let w0 = initial.select(0, idx).reshape([1, m, j]);
    (w - w0)
        .square()
        .sum()
        .div_scalar((b * m) as f32)
        .reshape([1])
}

/// Oracle term (a diagnostic; `weights.oracle`): `mean_{b, i} ‖v_bi − t_bi‖²` in cm² for
/// posed vertices `[B, N, 3]` and their ground truth `[B, N, 3]`, both in metres.
pub fn oracle_loss(posed: Tensor<3>, truth: Tensor<3>) -> Tensor<1> {
    let [b, n, _] = posed.dims();
    (posed - truth)
        .mul_scalar(100.0)
        .square()
        .sum()
        .div_scalar((b * n) as f32)
        .reshape([1])
}

/// Pose-response penalty (not in the paper; `weights.pose_response`):
/// `mean_{b, i} ‖w_i(θ̃_b) − w_i(θ̄)‖²` for weights `[B, N, J]` at the batch's poses and
/// `[1, N, J]` at the mean training pose. Zero for a static field.
pub fn pose_response_penalty(weights: Tensor<3>, at_mean: Tensor<3>) -> Tensor<1> {
    let [b, n, j] = weights.dims();
    (weights - at_mean.expand([b, n, j]))
        .square()
        .sum()
        .div_scalar((b * n) as f32)
        .reshape([1])
}
