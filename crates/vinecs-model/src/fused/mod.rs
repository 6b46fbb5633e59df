//! Fused CPU ops with hand-written backward passes (burn backend extension on `Flex` and
//! `Autodiff<Flex>`), where the stock graph spends its time on elementwise work, gathers and
//! autodiff bookkeeping.
//!
//! - [`linear_softplus`]: `y = softplus_β(x Wᵀ + b)` in one node. Forward: one GEMM, then bias
//!   and softplus in place. Backward from the stored output only (no pre-activation kept):
//!   `σ(β z) = 1 − exp(−β y)`, `dZ = dY ⊙ σ(βz)`, `dX = dZ W`, `dW = dZᵀ X`, `db = Σ_rows dZ`.
//! - [`interpolate_l1`]: the rendering loss `mean_s Σ_rgb |Σ_k λ_k a_k − t|` in one node, with
//!   barycentrics recomputed from projected positions. Backward scatters into the per-vertex
//!   colours (`λ_k r`) and projected positions (through `∂λ/∂p`), `r = sign(render − t)·g/S`.
//!
//! On other devices (wgpu, cuda) the public functions fall back to the unfused tensor graph,
//! which has the same values and gradients.
//!
//! Layout: `kernels` holds the plain-slice code (SIMD softplus, the row-blocked GEMM
//! passes, the interpolation loss and its gradients; no burn types), `glue` the Flex
//! backend's forward ops on burn tensors, `autodiff` the `Backward` impls next to the
//! autodiff forward ops that record them.

mod autodiff;
mod glue;
mod kernels;

pub use kernels::{gemm_simd_level, softplus_simd_level};

use crate::ops::PixelSamples;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Backend, DispatchDevice, backend_extension};
use burn::tensor::{Device, Tensor};
use std::sync::Arc;

/// True when the fused ops can run on `device` (the Flex CPU backend, with or without autodiff).
pub fn supports(device: &Device) -> bool {
    matches!(
        device.clone().without_autodiff().as_dispatch(),
        DispatchDevice::Flex(_)
    )
}

/// The CPU-side data of [`interpolate_l1`]: flat corner rows, pixel centres and targets.
#[derive(Debug)]
pub struct GatherPlan {
    /// Vertex count `N` per image.
    pub vertices: usize,
    /// Per sample, the rows `image · N + vertex` of its triangle's corners.
    pub rows: Vec<[u32; 3]>,
    /// Per sample, the pixel centre.
    pub centre: Vec<[f32; 2]>,
    /// Per sample, the captured colour.
    pub target: Vec<[f32; 3]>,
}

impl GatherPlan {
    /// The plan for `samples` over meshes of `vertices` vertices with captured colours `target`.
    pub fn new(samples: &PixelSamples, vertices: usize, target: &[[f32; 3]]) -> Self {
        let rows = samples
            .image
            .iter()
            .zip(&samples.triangle)
            .map(|(&i, t)| t.map(|v| i * vertices as u32 + v))
            .collect();
        GatherPlan {
            vertices,
            rows,
            centre: samples.centre.clone(),
            target: target.to_vec(),
        }
    }
}

/// The backend extension carrying the fused ops.
#[backend_extension(Flex, Autodiff)]
pub trait FusedBackend: Backend {
    /// `softplus_β(x Wᵀ + b)` for `x [M, in]`, `w [out, in]`, `b [out]`.
    fn fused_linear_softplus(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self>;

    /// `softplus_β(x Wᵀ + r + b)` with a row term `r [M, out]` added to the GEMM.
    fn fused_linear_shift_softplus(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        r: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self>;

    /// `softplus_β(r + b)` for `r [M, out]`, `b [out]`.
    fn fused_shift_softplus(
        r: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self>;

    /// `[1]`: `mean_s Σ_rgb |Σ_k λ_k a_k − t|` for colours `[I, N, 3]` and positions `[I, N, 2]`.
    fn fused_interpolate_l1(
        colours: FloatTensor<Self>,
        uv: FloatTensor<Self>,
        plan: Arc<GatherPlan>,
    ) -> FloatTensor<Self>;
}

/// Fused `softplus_β(x Wᵀ + b)` for `x [M, in]`, `w [out, in]`, `b [out]`: one autodiff node
/// with a hand-written backward on Flex; the unfused graph elsewhere.
pub fn linear_softplus(x: Tensor<2>, w: Tensor<2>, b: Tensor<1>, beta: f32) -> Tensor<2> {
    if !supports(&x.device()) {
        return crate::nets::softplus_beta(x.matmul(w.transpose()) + b.unsqueeze_dim::<2>(0), beta);
    }
    let out = <burn::backend::Dispatch as FusedBackend>::fused_linear_softplus(
        x.into_dispatch(),
        w.into_dispatch(),
        b.into_dispatch(),
        beta,
    );
    Tensor::from_dispatch(out)
}

/// Fused `softplus_β(x Wᵀ + r + b)` with the linear part `(x [M, in], w [out, in])`
/// optional and a row term `r [M, out]` (an input's contribution computed elsewhere, such as
/// one shared by several poses): one autodiff node on Flex, the unfused graph elsewhere.
pub fn shift_softplus(
    linear: Option<(Tensor<2>, Tensor<2>)>,
    r: Tensor<2>,
    b: Tensor<1>,
    beta: f32,
) -> Tensor<2> {
    if !supports(&r.device()) {
        return crate::nets::shift_softplus_graph(linear, r, b, beta);
    }
    let out = match linear {
        Some((x, w)) => <burn::backend::Dispatch as FusedBackend>::fused_linear_shift_softplus(
            x.into_dispatch(),
            w.into_dispatch(),
            r.into_dispatch(),
            b.into_dispatch(),
            beta,
        ),
        None => <burn::backend::Dispatch as FusedBackend>::fused_shift_softplus(
            r.into_dispatch(),
            b.into_dispatch(),
            beta,
        ),
    };
    Tensor::from_dispatch(out)
}

/// Fused rendering loss over `samples` (see [`crate::losses::rendering_loss`], same value and
/// gradients): colours `[I, N, 3]`, projected positions `[I, N, 2]`, captured colours `targets`.
pub fn interpolate_l1(
    colours: Tensor<3>,
    uv: Tensor<3>,
    samples: &PixelSamples,
    targets: &[[f32; 3]],
) -> Tensor<1> {
    if !supports(&colours.device()) {
        return crate::losses::rendering_loss(colours, uv, samples, targets);
    }
    let [_, n, _] = colours.dims();
    interpolate_l1_planned(colours, uv, Arc::new(GatherPlan::new(samples, n, targets)))
}

/// [`interpolate_l1`] with a prepared (reusable) plan; Flex devices only.
pub fn interpolate_l1_planned(
    colours: Tensor<3>,
    uv: Tensor<3>,
    plan: Arc<GatherPlan>,
) -> Tensor<1> {
    let out = <burn::backend::Dispatch as FusedBackend>::fused_interpolate_l1(
        colours.into_dispatch(),
        uv.into_dispatch(),
        plan,
    );
    Tensor::from_dispatch(out)
}
