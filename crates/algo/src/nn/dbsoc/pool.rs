//! Max-pooling over 2 × 2 blocks with stride 2 — the only pooling DBSoC uses — as one direct
//! pass forward and one backward on the CPU backend.
//!
//! burn-flex pools through its general 3-D kernel (any window, stride, padding, dilation) at
//! about 10 ns a value, which made pooling the largest cost of a DBSoC training step (the first
//! layer pools 640 × 10 × 32 × 24 values per step). Here the forward pass keeps, per output,
//! which of its four inputs was the largest (two bits, stored as a byte), and the backward pass
//! sends each output gradient to that input: no window bookkeeping and no index tensor.
//!
//! Ties go to the first of the four in row-major order (top-left, top-right, bottom-left,
//! bottom-right), as in PyTorch; a NaN wins over any number, so it propagates. An odd last row
//! or column is dropped (floor), as `MaxPool2d` does without padding. On other backends (CUDA)
//! and other float types, [`max_pool_2x2`] falls back to burn's `MaxPool2d`.

use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{unary, Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{backend_extension, Autodiff, Backend, Dispatch, Flex, TensorMetadata};
use burn::nn::pool::MaxPool2dConfig;
use burn::tensor::{DType, Device, Tensor, TensorData};
use std::sync::Arc;

#[backend_extension(Flex, Autodiff)]
pub trait MaxPool2x2Backend: Backend {
    /// `[N, C, H, W]` → `[N, C, ⌊H/2⌋, ⌊W/2⌋]`, the maximum of each 2 × 2 block.
    fn max_pool_2x2(x: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// 2 × 2 max-pooling with stride 2 of `x` (`[N, C, H, W]`), differentiable where `x` is.
pub fn max_pool_2x2(x: Tensor<4>) -> Tensor<4> {
    if direct(&x) {
        Tensor::from_dispatch(<Dispatch as MaxPool2x2Backend>::max_pool_2x2(x.into_dispatch()))
    } else {
        MaxPool2dConfig::new([2, 2]).with_strides([2, 2]).init().forward(x)
    }
}

/// Whether `x` takes the direct kernel (CPU backend, f32) rather than burn's `MaxPool2d`.
fn direct(x: &Tensor<4>) -> bool {
    x.device().without_autodiff() == Device::flex() && x.dtype() == DType::F32
}

/// Which input of each output's 2 × 2 block was the largest (0..4, row-major), and the input's
/// shape: what the backward pass needs.
#[derive(Debug, Clone)]
pub struct Winners {
    input: [usize; 4],
    which: Arc<Vec<u8>>,
}

fn dims4(shape: &[usize]) -> [usize; 4] {
    match shape {
        [n, c, h, w] => [*n, *c, *h, *w],
        other => panic!("max_pool_2x2 expects [N, C, H, W], got {other:?}"),
    }
}

/// The pooled values, and the winners when `keep` (training).
fn forward(x: &FlexTensor, keep: bool) -> (FlexTensor, Winners) {
    let input = dims4(&x.shape().dims::<4>());
    let [n, c, h, w] = input;
    let (ho, wo) = (h / 2, w / 2);
    let x = x.to_contiguous();
    let values: &[f32] = x.storage();
    let mut out = Vec::with_capacity(n * c * ho * wo);
    let mut which = Vec::with_capacity(if keep { n * c * ho * wo } else { 0 });
    // `max(1)`: a plane smaller than one block pools to nothing (and chunks must not be empty).
    for plane in values.chunks_exact((h * w).max(1)) {
        for i in 0..ho {
            let top = &plane[2 * i * w..2 * i * w + 2 * wo];
            let bottom = &plane[(2 * i + 1) * w..(2 * i + 1) * w + 2 * wo];
            for (t, b) in top.chunks_exact(2).zip(bottom.chunks_exact(2)) {
                let mut best = t[0];
                let mut at = 0u8;
                for (k, &v) in [t[1], b[0], b[1]].iter().enumerate() {
                    // A NaN is taken over a number and then kept.
                    if v > best || (v.is_nan() && !best.is_nan()) {
                        best = v;
                        at = k as u8 + 1;
                    }
                }
                out.push(best);
                if keep {
                    which.push(at);
                }
            }
        }
    }
    let pooled = FlexTensor::from_data(TensorData::new(out, [n, c, ho, wo]));
    // Without `keep`, `which` is empty: only a tracked (autodiff) call needs the winners.
    let winners = Winners {
        input,
        which: Arc::new(which),
    };
    (pooled, winners)
}

/// The input's gradient: each output's gradient at its block's winner, zero elsewhere.
fn backward(grad: &FlexTensor, winners: &Winners) -> FlexTensor {
    let [n, c, h, w] = winners.input;
    let (ho, wo) = (h / 2, w / 2);
    let grad = grad.to_contiguous();
    let g: &[f32] = grad.storage();
    let mut dx = vec![0f32; n * c * h * w];
    if ho * wo == 0 {
        // Nothing was pooled, so nothing flows back.
        return FlexTensor::from_data(TensorData::new(dx, [n, c, h, w]));
    }
    for (plane, (gp, wp)) in dx
        .chunks_exact_mut(h * w)
        .zip(g.chunks_exact(ho * wo).zip(winners.which.chunks_exact(ho * wo)))
    {
        for i in 0..ho {
            for j in 0..wo {
                let k = wp[i * wo + j] as usize;
                plane[(2 * i + k / 2) * w + 2 * j + k % 2] = gp[i * wo + j];
            }
        }
    }
    FlexTensor::from_data(TensorData::new(dx, [n, c, h, w]))
}

impl MaxPool2x2Backend for Flex {
    fn max_pool_2x2(x: FlexTensor) -> FlexTensor {
        forward(&x, false).0
    }
}

#[derive(Debug)]
struct MaxPool2x2Grad;

impl Backward<Flex, 1> for MaxPool2x2Grad {
    type State = Winners;

    fn backward(self, ops: Ops<Winners, 1>, grads: &mut Gradients, _: &mut Checkpointer) {
        let winners = ops.state;
        unary::<Flex, _>(ops.parents, ops.node, grads, |grad| backward(&grad, &winners));
    }
}

impl<C: CheckpointStrategy> MaxPool2x2Backend for Autodiff<Flex, C> {
    fn max_pool_2x2(x: FloatTensor<Self>) -> FloatTensor<Self> {
        let (primitive, node) = x.into_parts();
        match MaxPool2x2Grad.prepare::<C>([node]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let (pooled, winners) = forward(&primitive, true);
                prep.finish(winners, pooled)
            }
            OpsKind::UnTracked(prep) => prep.finish(forward(&primitive, false).0),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::nn::{cpu, cpu_autodiff};
    use burn::tensor::Distribution;

    fn reference(x: Tensor<4>) -> Tensor<4> {
        MaxPool2dConfig::new([2, 2]).with_strides([2, 2]).init().forward(x)
    }

    fn values(t: Tensor<4>) -> Vec<f32> {
        crate::nn::policy::to_vec(t)
    }

    #[test]
    fn forward_equals_burns_max_pool_including_odd_sizes() {
        for device in [cpu(), cpu_autodiff()] {
            assert!(
                direct(&Tensor::<4>::zeros([1, 1, 2, 2], &device)),
                "the CPU takes the direct kernel"
            );
            for [h, w] in [[8, 6], [7, 5], [2, 2], [32, 24], [1, 4], [3, 1]] {
                let x = Tensor::<4>::random([3, 2, h, w], Distribution::Normal(0.0, 1.0), &device);
                let ours = max_pool_2x2(x.clone());
                assert_eq!(ours.dims(), [3, 2, h / 2, w / 2]);
                assert_eq!(values(ours), values(reference(x)), "{h} × {w}");
            }
        }
    }

    #[test]
    fn gradient_equals_burns_max_pool_without_ties() {
        let device = cpu_autodiff();
        // Normal values have no ties; weight each output differently so the routing shows.
        let data = Tensor::<4>::random([2, 3, 9, 6], Distribution::Normal(0.0, 1.0), &cpu()).into_data();
        let weights = Tensor::<4>::random([2, 3, 4, 3], Distribution::Normal(0.0, 1.0), &device);
        let grad_of = |pool: fn(Tensor<4>) -> Tensor<4>| {
            let x = Tensor::<4>::from_data(data.clone(), &device).require_grad();
            let loss = (pool(x.clone()) * weights.clone()).sum();
            let grads = loss.backward();
            values(x.grad(&grads).expect("gradient"))
        };
        let ours = grad_of(max_pool_2x2);
        let theirs = grad_of(reference);
        assert_eq!(ours, theirs);
        // 2 · 3 · 4 · 3 outputs each send their gradient to exactly one input.
        assert_eq!(ours.iter().filter(|g| **g != 0.0).count(), 2 * 3 * 4 * 3);
    }

    #[test]
    fn ties_go_to_the_first_input_and_nan_propagates() {
        let device = cpu_autodiff();
        let x = Tensor::<4>::from_data(
            TensorData::new(vec![1.0f32, 1.0, 0.0, f32::NAN, 1.0, 1.0, 2.0, 3.0], [1, 1, 2, 4]),
            &device,
        )
        .require_grad();
        let y = max_pool_2x2(x.clone());
        let out = values(y.clone());
        assert_eq!(out[0], 1.0);
        assert!(out[1].is_nan());
        let grads = y.sum().backward();
        let g = values(x.grad(&grads).expect("gradient"));
        assert_eq!(g, vec![1.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0]);
    }
}
