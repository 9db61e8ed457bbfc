//! The second convolution (4×4, stride 2) on the first's output rows of channels, as one
//! burn operation of its own with its own backward pass, on burn's flex CPU backend.
//!
//! Why: as burn operations it was a `select` of every patch's rows, a 21 MB patch matrix
//! (paper network, 256 samples), one matrix product, and backward a 21 MB gradient of the
//! patches that burn flex's scatter-add summed element by element into a zeroed map; burn
//! flex also zeroes and then copies every product's output once more (by `perf`, the
//! scatter-add, zeroing and copies took about 12 % of a paper-size update). Here each image's
//! patches (81 × 256 values) are built in cache, forward and again backward, where their
//! gradient is summed into the map's a row of channels at a time and never stored whole.
//! `tests/parity.rs` checks the network built on it against burn's `Conv2d` in value and
//! gradient; the unit test below against `select` and `matmul`.

use burn::backend::TensorMetadata;
use burn::backend::autodiff::checkpoint::base::Checkpointer;
use burn::backend::autodiff::checkpoint::strategy::CheckpointStrategy;
use burn::backend::autodiff::grads::Gradients;
use burn::backend::autodiff::ops::{Backward, Ops, OpsKind};
use burn::backend::flex::FlexTensor;
use burn::backend::tensor::FloatTensor;
use burn::backend::{Autodiff, AutodiffBackend, Backend, Dispatch, Flex, backend_extension};
use burn::prelude::*;
use burn::tensor::TensorData;

use crate::flex::{Strided, host, matmul};

/// Where a convolution's patches lie in a map held as rows of channels.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PatchGrid {
    /// Maps (images) in the batch.
    pub batch: usize,
    /// Rows and columns of a map.
    pub side: usize,
    /// Rows of the input per row of a map (≥ `side`; those past `side` are never read).
    pub pitch: usize,
    /// Kernel side.
    pub kernel: usize,
    /// Kernel stride.
    pub stride: usize,
}

impl PatchGrid {
    /// Output side of the convolution.
    pub fn out(self) -> usize {
        self.side.saturating_sub(self.kernel) / self.stride.max(1) + 1
    }

    /// Input rows: `batch · side · pitch`.
    pub fn input_rows(self) -> usize {
        self.batch * self.side * self.pitch
    }

    /// Patch rows of one map: out².
    fn patches_per_map(self) -> usize {
        self.out() * self.out()
    }

    /// Calls `f(input row)` for every element of every patch of map `n`, in order: patch rows
    /// (oy, ox), kernel elements (ky, kx).
    pub(crate) fn for_each_in(self, n: usize, mut f: impl FnMut(usize)) {
        let (out, k, s) = (self.out(), self.kernel, self.stride);
        for oy in 0..out {
            for ox in 0..out {
                for ky in 0..k {
                    for kx in 0..k {
                        f((n * self.side + oy * s + ky) * self.pitch + ox * s + kx);
                    }
                }
            }
        }
    }

    /// Map `n`'s patches of `rows` (`c` channels a row) into `patches` (resized): one row
    /// per output position, columns in (ky, kx, c) order.
    fn gather(self, n: usize, rows: &[f32], c: usize, patches: &mut Vec<f32>) {
        patches.clear();
        self.for_each_in(n, |row| patches.extend_from_slice(rows.get(row * c..(row + 1) * c).unwrap_or_default()));
    }
}

/// The convolution as backend operations.
#[backend_extension(Flex, Autodiff)]
pub trait RowConvBackend: Backend {
    /// `rows` `[grid.input_rows(), c]`, `weight` `[c2, c, kernel, kernel]` (OIHW), `bias`
    /// `[c2]` → the convolution before its ReLU, `[batch·out², c2]` in (batch, y, x) order.
    /// Differentiable in all three.
    fn row_conv(
        rows: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        grid: PatchGrid,
    ) -> FloatTensor<Self>;

    /// The gradient of `rows` from the output's gradient `grad`.
    fn row_conv_input_grad(weight: FloatTensor<Self>, grad: FloatTensor<Self>, grid: PatchGrid) -> FloatTensor<Self>;

    /// The gradient of the weight from the output's gradient `grad` and the same `rows`.
    fn row_conv_weight_grad(rows: FloatTensor<Self>, grad: FloatTensor<Self>, grid: PatchGrid) -> FloatTensor<Self>;
}

/// See [`RowConvBackend::row_conv`]; the device must be flex ([`crate::flex::supported`]).
pub fn row_conv(rows: Tensor<2>, weight: Tensor<4>, bias: Tensor<1>, grid: PatchGrid) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as RowConvBackend>::row_conv(
        rows.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
        grid,
    ))
}

/// The OIHW weight `[c2, c, k, k]` as the `[k²·c, c2]` matrix the patches multiply, row
/// (ky, kx, ci).
fn weight_matrix(weight: &[f32], c2: usize, c: usize, k: usize) -> Vec<f32> {
    let mut w = vec![0.0; k * k * c * c2];
    for_each_weight(c2, c, k, |matrix, oihw| {
        if let (Some(d), Some(s)) = (w.get_mut(matrix), weight.get(oihw)) {
            *d = *s;
        }
    });
    w
}

/// The inverse of [`weight_matrix`].
fn weight_from_matrix(w: &[f32], c2: usize, c: usize, k: usize) -> Vec<f32> {
    let mut weight = vec![0.0; k * k * c * c2];
    for_each_weight(c2, c, k, |matrix, oihw| {
        if let (Some(s), Some(d)) = (w.get(matrix), weight.get_mut(oihw)) {
            *d = *s;
        }
    });
    weight
}

/// Calls `f(offset in the matrix, offset in OIHW)` for every weight.
fn for_each_weight(c2: usize, c: usize, k: usize, mut f: impl FnMut(usize, usize)) {
    for j in 0..c2 {
        for ci in 0..c {
            for ky in 0..k {
                for kx in 0..k {
                    f(((ky * k + kx) * c + ci) * c2 + j, ((j * c + ci) * k + ky) * k + kx);
                }
            }
        }
    }
}

impl RowConvBackend for Flex {
    fn row_conv(rows: FlexTensor, weight: FlexTensor, bias: FlexTensor, grid: PatchGrid) -> FlexTensor {
        let c = rows.layout().shape()[1];
        let c2 = weight.layout().shape()[0];
        let (rows, bias) = (host(&rows), host(&bias));
        let w = weight_matrix(&host(&weight), c2, c, grid.kernel);
        let (p, kk) = (grid.patches_per_map(), grid.kernel * grid.kernel * c);
        let mut out = Vec::with_capacity(grid.batch * p * c2);
        let mut patches = Vec::with_capacity(p * kk);
        let bias = bias.get(..c2).unwrap_or_default();
        for n in 0..grid.batch {
            grid.gather(n, &rows, c, &mut patches);
            let start = out.len();
            for _ in 0..p {
                out.extend_from_slice(bias);
            }
            let d = Strided { rows: p, cols: c2, row_stride: c2, col_stride: 1 };
            let l = Strided { rows: p, cols: kk, row_stride: kk, col_stride: 1 };
            let r = Strided { rows: kk, cols: c2, row_stride: c2, col_stride: 1 };
            matmul(&mut out[start..], d, true, &patches, l, &w, r);
        }
        FlexTensor::from_data(TensorData::new(out, [grid.batch * p, c2]))
    }

    fn row_conv_input_grad(weight: FlexTensor, grad: FlexTensor, grid: PatchGrid) -> FlexTensor {
        let [c2, c] = [weight.layout().shape()[0], weight.layout().shape()[1]];
        let w = weight_matrix(&host(&weight), c2, c, grid.kernel);
        let grad = host(&grad);
        let (p, kk) = (grid.patches_per_map(), grid.kernel * grid.kernel * c);
        let mut rows = vec![0.0f32; grid.input_rows() * c];
        let mut patches = vec![0.0; p * kk];
        // The patches' gradient, map by map: dP = dO · Wᵀ, summed into the rows it came from.
        let d = Strided { rows: p, cols: kk, row_stride: kk, col_stride: 1 };
        let l = Strided { rows: p, cols: c2, row_stride: c2, col_stride: 1 };
        let wt = Strided { rows: c2, cols: kk, row_stride: 1, col_stride: c2 };
        for (n, g) in grad.chunks_exact(p * c2).enumerate().take(grid.batch) {
            matmul(&mut patches, d, false, g, l, &w, wt);
            let mut src = patches.chunks_exact(c.max(1));
            grid.for_each_in(n, |row| {
                if let (Some(s), Some(dst)) = (src.next(), rows.get_mut(row * c..(row + 1) * c)) {
                    dst.iter_mut().zip(s).for_each(|(d, s)| *d += s);
                }
            });
        }
        FlexTensor::from_data(TensorData::new(rows, [grid.input_rows(), c]))
    }

    fn row_conv_weight_grad(rows: FlexTensor, grad: FlexTensor, grid: PatchGrid) -> FlexTensor {
        let c = rows.layout().shape()[1];
        let c2 = grad.layout().shape()[1];
        let (rows, grad) = (host(&rows), host(&grad));
        let (p, k) = (grid.patches_per_map(), grid.kernel);
        let kk = k * k * c;
        let mut dw = vec![0.0; kk * c2];
        let mut patches = Vec::with_capacity(p * kk);
        // dW = Σ_maps Pᵀ · dO.
        let d = Strided { rows: kk, cols: c2, row_stride: c2, col_stride: 1 };
        let pt = Strided { rows: kk, cols: p, row_stride: 1, col_stride: kk };
        let g = Strided { rows: p, cols: c2, row_stride: c2, col_stride: 1 };
        for (n, grad) in grad.chunks_exact(p * c2).enumerate().take(grid.batch) {
            grid.gather(n, &rows, c, &mut patches);
            matmul(&mut dw, d, n > 0, &patches, pt, grad, g);
        }
        let oihw = weight_from_matrix(&dw, c2, c, k);
        FlexTensor::from_data(TensorData::new(oihw, [c2, c, k, k]))
    }
}

impl<B: RowConvBackend, C: CheckpointStrategy> RowConvBackend for Autodiff<B, C> {
    fn row_conv(
        rows: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
        grid: PatchGrid,
    ) -> FloatTensor<Self> {
        /// The backward step: the rows and weight (forward values) and the grid are its state.
        #[derive(Debug)]
        struct RowConvStep;

        impl<B: RowConvBackend> Backward<B, 3> for RowConvStep {
            type State = (B::FloatTensorPrimitive, B::FloatTensorPrimitive, PatchGrid);

            fn backward(self, ops: Ops<Self::State, 3>, grads: &mut Gradients, _: &mut Checkpointer) {
                let [rows_node, weight_node, bias_node] = ops.parents;
                let grad = grads.consume::<B>(&ops.node);
                let (rows, weight, grid) = ops.state;
                if let Some(node) = bias_node {
                    let c2 = grad.shape().dims::<2>()[1];
                    let db = B::float_reshape(B::float_sum_dim(grad.clone(), 0), Shape::new([c2]));
                    grads.register::<B>(node.id, db);
                }
                if let Some(node) = weight_node {
                    grads.register::<B>(node.id, B::row_conv_weight_grad(rows, grad.clone(), grid));
                }
                if let Some(node) = rows_node {
                    grads.register::<B>(node.id, B::row_conv_input_grad(weight, grad, grid));
                }
            }
        }

        let (rows, rows_node) = rows.into_parts();
        let (weight, weight_node) = weight.into_parts();
        let (bias, bias_node) = bias.into_parts();
        match RowConvStep.prepare::<C>([rows_node, weight_node, bias_node]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => {
                let state = (rows.clone(), weight.clone(), grid);
                prep.finish(state, B::row_conv(rows, weight, bias, grid))
            }
            OpsKind::UnTracked(prep) => prep.finish(B::row_conv(rows, weight, bias, grid)),
        }
    }

    fn row_conv_input_grad(weight: FloatTensor<Self>, grad: FloatTensor<Self>, grid: PatchGrid) -> FloatTensor<Self> {
        Self::from_inner(B::row_conv_input_grad(weight.into_primitive(), grad.into_primitive(), grid))
    }

    fn row_conv_weight_grad(rows: FloatTensor<Self>, grad: FloatTensor<Self>, grid: PatchGrid) -> FloatTensor<Self> {
        Self::from_inner(B::row_conv_weight_grad(rows.into_primitive(), grad.into_primitive(), grid))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::seeding::seeded_draw;
    use burn::tensor::Distribution;

    /// The convolution by burn's own operations: a `select` of the patches' rows, then a
    /// matrix product.
    fn by_select(rows: Tensor<2>, weight: Tensor<4>, bias: Tensor<1>, grid: PatchGrid) -> Tensor<2> {
        let [c2, c, k, _] = weight.dims();
        let mut index = Vec::new();
        for n in 0..grid.batch {
            grid.for_each_in(n, |row| index.push(row as i64));
        }
        let len = index.len();
        let index = Tensor::<1, Int>::from_data(TensorData::new(index, [len]), &rows.device());
        let patches = rows.select(0, index).reshape([grid.batch * grid.patches_per_map(), k * k * c]);
        let w: Tensor<2> = weight.permute([0, 2, 3, 1]).reshape([c2, k * k * c]).transpose();
        patches.matmul(w) + bias.unsqueeze::<2>()
    }

    #[test]
    fn convolution_and_its_gradients_are_burns_select_and_matmul() {
        let device = Device::flex().autodiff();
        // Maps with two columns past their side (as the first convolution's rows), 3 channels.
        let grid = PatchGrid { batch: 2, side: 7, pitch: 9, kernel: 4, stride: 2 };
        let p = grid.batch * grid.patches_per_map();
        let (rows, weight, bias, outer) = seeded_draw(&device, 5, || {
            let d = Distribution::Default;
            (
                Tensor::<2>::random([grid.input_rows(), 3], d, &device),
                Tensor::<4>::random([5, 3, 4, 4], d, &device),
                Tensor::<1>::random([5], d, &device),
                Tensor::<2>::random([p, 5], d, &device),
            )
        });
        let run = |f: &dyn Fn(Tensor<2>, Tensor<4>, Tensor<1>) -> Tensor<2>| {
            let (r, w, b) = (rows.clone().require_grad(), weight.clone().require_grad(), bias.clone().require_grad());
            let out = f(r.clone(), w.clone(), b.clone());
            let grads = (out.clone() * outer.clone()).sum().backward();
            let g = |t: Option<Tensor<2>>| t.expect("a gradient");
            let gw = w.grad(&grads).expect("a weight gradient").reshape([5, 48]);
            (out, g(r.grad(&grads)), gw, b.grad(&grads).expect("a bias gradient").unsqueeze::<2>())
        };
        let ours = run(&|r, w, b| row_conv(r, w, b, grid));
        let theirs = run(&|r, w, b| by_select(r, w, b, grid));
        let diff = |a: Tensor<2>, b: Tensor<2>| (a - b).abs().max().into_scalar::<f32>();
        assert!(diff(ours.0, theirs.0) <= 1e-5, "outputs differ");
        assert!(diff(ours.1, theirs.1) <= 1e-5, "input gradients differ");
        assert!(diff(ours.2, theirs.2) <= 1e-5, "weight gradients differ");
        assert!(diff(ours.3, theirs.3) <= 1e-5, "bias gradients differ");
    }
}
