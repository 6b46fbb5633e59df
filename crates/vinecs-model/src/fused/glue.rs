//! The fused ops on the Flex backend: host views of Flex tensors and the forward ops of
//! [`FusedBackend`] on plain (non-autodiff) tensors.

use super::kernels::{
    Operand, block_mut, gemm_into, interpolate_l1_value, par_fill_rows, softplus_dispatch,
};
use super::{FusedBackend, GatherPlan};
use burn::backend::Flex;
use burn::backend::ops::FloatTensorOps;
use burn::backend::tensor::FloatTensor;
use burn::tensor::TensorData;
use std::sync::Arc;

pub(super) fn host(t: &FloatTensor<Flex>) -> Vec<f32> {
    let c = t.to_contiguous();
    c.as_slice::<f32>().expect("f32 contiguous tensor").to_vec()
}

pub(super) fn with_host<R>(t: &FloatTensor<Flex>, f: impl FnOnce(&[f32]) -> R) -> R {
    match t.as_slice::<f32>() {
        Some(s) => f(s),
        None => f(&host(t)),
    }
}

pub(super) fn with_host_opt<R>(
    t: Option<&FloatTensor<Flex>>,
    f: impl FnOnce(Option<&[f32]>) -> R,
) -> R {
    match t {
        Some(t) => with_host(t, |s| f(Some(s))),
        None => f(None),
    }
}

pub(super) fn flex_tensor(values: Vec<f32>, shape: Vec<usize>) -> FloatTensor<Flex> {
    Flex::float_from_data(TensorData::new(values, shape), &Default::default())
}

/// `softplus_β(x Wᵀ + r + b)` with the linear part `(x, w)` and the row term `r [m, out]`
/// each optional, block by block (see [`block_rows`]).
pub(super) fn softplus_layer_forward(
    linear: Option<(&FloatTensor<Flex>, &FloatTensor<Flex>)>,
    shift: Option<&FloatTensor<Flex>>,
    b: &FloatTensor<Flex>,
    beta: f32,
) -> FloatTensor<Flex> {
    let bias = host(b);
    let out = bias.len();
    let m = linear
        .map(|(x, _)| x)
        .or(shift)
        .map_or(0, |t| t.layout().shape()[0]);
    let k = linear.map_or(0, |(x, _)| x.layout().shape()[1]);
    if m == 0 || out == 0 {
        return flex_tensor(Vec::new(), vec![m, out]);
    }
    let fill = |ops: Option<(Operand, Operand)>, rs: Option<&[f32]>| {
        par_fill_rows(m, out, |r0, dst, rows| {
            // SAFETY: `dst` holds `rows · out` floats, written here before they are read; `rs`
            // and the rows `r0..r0 + rows` of `x` exist.
            unsafe {
                if let Some(rs) = rs {
                    std::ptr::copy_nonoverlapping(rs[r0 * out..].as_ptr(), dst, rows * out);
                }
                match ops {
                    Some((xo, wt)) if k > 0 => gemm_into(
                        [rows, out, k],
                        dst,
                        rs.is_some(),
                        xo.offset_rows(r0),
                        wt,
                        gemm::Parallelism::None,
                    ),
                    _ if rs.is_none() => dst.write_bytes(0, rows * out),
                    _ => {}
                }
                softplus_dispatch(block_mut(dst, rows * out), &bias, beta);
            }
        })
    };
    let y = with_host_opt(shift, |rs| match linear {
        Some((x, w)) => with_host(x, |xs| {
            with_host(w, |ws| {
                fill(Some((Operand::rows(xs, k), Operand::transposed(ws, k))), rs)
            })
        }),
        None => fill(None, rs),
    });
    flex_tensor(y, vec![m, out])
}

impl FusedBackend for Flex {
    fn fused_linear_softplus(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self> {
        softplus_layer_forward(Some((&x, &w)), None, &b, beta)
    }

    fn fused_linear_shift_softplus(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        r: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self> {
        softplus_layer_forward(Some((&x, &w)), Some(&r), &b, beta)
    }

    fn fused_shift_softplus(
        r: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self> {
        softplus_layer_forward(None, Some(&r), &b, beta)
    }

    fn fused_interpolate_l1(
        colours: FloatTensor<Self>,
        uv: FloatTensor<Self>,
        plan: Arc<GatherPlan>,
    ) -> FloatTensor<Self> {
        let c = host(&colours);
        let p = host(&uv);
        flex_tensor(vec![interpolate_l1_value(&c, &p, &plan)], vec![1])
    }
}
