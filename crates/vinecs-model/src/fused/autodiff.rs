//! The fused ops on `Autodiff<Flex>`: each op's `Backward` next to the forward that
//! records it on the graph.

use super::glue::{flex_tensor, host, softplus_layer_forward, with_host};
use super::kernels::{interpolate_l1_grads, interpolate_l1_value, softplus_layer_backward};
use super::{FusedBackend, GatherPlan};
use burn::backend::autodiff::checkpoint::{base::Checkpointer, strategy::CheckpointStrategy};
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, Flex};
use std::sync::Arc;

/// The backward of the fused softplus layers, for parents `[x, w, b]` (`N = 3`),
/// `[x, w, r, b]` (`N = 4`) or `[r, b]` (`N = 2`).
#[derive(Debug)]
struct SoftplusLayerBackward<const N: usize>;

/// What the backward keeps: the linear part's operands (if any) and the output.
#[derive(Clone, Debug)]
struct SoftplusLayerState {
    linear: Option<(FloatTensor<Flex>, FloatTensor<Flex>)>,
    y: FloatTensor<Flex>,
    beta: f32,
}

impl<const N: usize> Backward<Flex, N> for SoftplusLayerBackward<N> {
    type State = SoftplusLayerState;

    fn backward(self, ops: Ops<Self::State, N>, grads: &mut Gradients, _c: &mut Checkpointer) {
        let SoftplusLayerState { linear, y, beta } = ops.state;
        let mut parents = ops.parents.into_iter();
        let (node_x, node_w) = match linear {
            Some(_) => (parents.next().flatten(), parents.next().flatten()),
            None => (None, None),
        };
        let node_r = if N != 3 {
            parents.next().flatten()
        } else {
            None
        };
        let node_b = parents.next().flatten();
        let [m, out] = [y.layout().shape()[0], y.layout().shape()[1]];
        let k = linear.as_ref().map_or(0, |(x, _)| x.layout().shape()[1]);
        // The incoming gradient is usually fresh and ours alone: scale it in place rather
        // than copying [rows, out] floats out and back in; it is then dR as it stands.
        let mut dz = grads.consume::<Flex>(&ops.node);
        // (`try_storage_mut` is `None` unless the storage is ours alone.)
        let in_place = dz.is_contiguous()
            && dz
                .try_storage_mut::<f32>()
                .is_some_and(|g| g.len() == m * out);
        let mut owned = if in_place { Vec::new() } else { host(&dz) };
        let (dx, dw, db) = {
            let dz_slice: &mut [f32] = match dz.try_storage_mut::<f32>() {
                Some(g) if in_place => g,
                _ => &mut owned,
            };
            with_host(&y, |yv| match &linear {
                Some((x, w)) => with_host(x, |xv| {
                    with_host(w, |wv| {
                        softplus_layer_backward(
                            dz_slice,
                            yv,
                            Some((xv, wv, node_x.is_some())),
                            [m, k, out],
                            beta,
                        )
                    })
                }),
                None => softplus_layer_backward(dz_slice, yv, None, [m, 0, out], beta),
            })
        };
        if let Some(node) = node_b {
            grads.register::<Flex>(node.id, flex_tensor(db, vec![out]));
        }
        if let (Some(node), Some(dx)) = (node_x, dx) {
            grads.register::<Flex>(node.id, flex_tensor(dx, vec![m, k]));
        }
        if let (Some(node), Some(dw)) = (node_w, dw) {
            grads.register::<Flex>(node.id, flex_tensor(dw, vec![out, k]));
        }
        if let Some(node) = node_r {
            let dr = if in_place {
                dz
            } else {
                flex_tensor(owned, vec![m, out])
            };
            grads.register::<Flex>(node.id, dr);
        }
    }
}

#[derive(Debug)]
struct InterpolateL1Backward;

impl Backward<Flex, 2> for InterpolateL1Backward {
    type State = (FloatTensor<Flex>, FloatTensor<Flex>, ArcPlan);

    fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _c: &mut Checkpointer) {
        let [node_c, node_uv] = ops.parents;
        let g = host(&grads.consume::<Flex>(&ops.node))[0];
        let (colours, uv, plan) = ops.state;
        let cshape = colours.layout().shape().to_vec();
        let pshape = uv.layout().shape().to_vec();
        let (dc, duv) = interpolate_l1_grads(&host(&colours), &host(&uv), &plan.0, g);
        if let Some(node) = node_c {
            grads.register::<Flex>(node.id, flex_tensor(dc, cshape));
        }
        if let Some(node) = node_uv {
            grads.register::<Flex>(node.id, flex_tensor(duv, pshape));
        }
    }
}

/// `Arc<GatherPlan>` with a `Debug` that does not print the arrays.
#[derive(Clone)]
struct ArcPlan(Arc<GatherPlan>);

impl std::fmt::Debug for ArcPlan {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "GatherPlan({} samples)", self.0.rows.len())
    }
}

/// Records a fused softplus layer's output `y` on the autodiff graph with its parents.
fn record_softplus_layer<C: CheckpointStrategy, const N: usize>(
    nodes: [burn::backend::autodiff::ops::NodeGuard; N],
    linear: Option<(FloatTensor<Flex>, FloatTensor<Flex>)>,
    y: FloatTensor<Flex>,
    beta: f32,
) -> FloatTensor<Autodiff<Flex, C>> {
    match SoftplusLayerBackward::<N>
        .prepare::<C>(nodes)
        .compute_bound()
        .stateful()
    {
        OpsKind::Tracked(prep) => {
            let state = SoftplusLayerState {
                linear,
                y: y.clone(),
                beta,
            };
            prep.finish(state, y)
        }
        OpsKind::UnTracked(prep) => prep.finish(y),
    }
}

impl<C: CheckpointStrategy> FusedBackend for Autodiff<Flex, C> {
    fn fused_linear_softplus(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self> {
        let (xp, wp) = (x.primitive().clone(), w.primitive().clone());
        let y = softplus_layer_forward(Some((&xp, &wp)), None, b.primitive(), beta);
        let nodes = [x.node(), w.node(), b.node()];
        record_softplus_layer::<C, 3>(nodes, Some((xp, wp)), y, beta)
    }

    fn fused_linear_shift_softplus(
        x: FloatTensor<Self>,
        w: FloatTensor<Self>,
        r: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self> {
        let (xp, wp) = (x.primitive().clone(), w.primitive().clone());
        let y = softplus_layer_forward(Some((&xp, &wp)), Some(r.primitive()), b.primitive(), beta);
        let nodes = [x.node(), w.node(), r.node(), b.node()];
        record_softplus_layer::<C, 4>(nodes, Some((xp, wp)), y, beta)
    }

    fn fused_shift_softplus(
        r: FloatTensor<Self>,
        b: FloatTensor<Self>,
        beta: f32,
    ) -> FloatTensor<Self> {
        let y = softplus_layer_forward(None, Some(r.primitive()), b.primitive(), beta);
        record_softplus_layer::<C, 2>([r.node(), b.node()], None, y, beta)
    }

    fn fused_interpolate_l1(
        colours: FloatTensor<Self>,
        uv: FloatTensor<Self>,
        plan: Arc<GatherPlan>,
    ) -> FloatTensor<Self> {
        let value = |c: &FloatTensor<Flex>, p: &FloatTensor<Flex>, plan: &GatherPlan| {
            flex_tensor(
                vec![interpolate_l1_value(&host(c), &host(p), plan)],
                vec![1],
            )
        };
        match InterpolateL1Backward
            .prepare::<C>([colours.node(), uv.node()])
            .compute_bound()
            .stateful()
        {
            OpsKind::Tracked(prep) => {
                let c = colours.primitive().clone();
                let p = uv.primitive().clone();
                let out = value(&c, &p, &plan);
                prep.finish((c, p, ArcPlan(plan)), out)
            }
            OpsKind::UnTracked(prep) => {
                prep.finish(value(colours.primitive(), uv.primitive(), &plan))
            }
        }
    }
}
