//! The first convolution (8×8, stride 4, on the camera image) as one burn operation of its
//! own, with its own backward pass, on burn's flex CPU backend.
//!
//! Why: as a matrix product over an im2col patch matrix, the paper network's first
//! convolution streams 79 MB of patches (256 samples) from memory, forward and again for the
//! weight's gradient, and uses each element for only 16 multiply-adds: by `perf` it ran at
//! about half the rate of the update's other products (docs/throughput.md). Here the images
//! are regrouped into 4×4 blocks ([`Blocks`]), no larger than the images, and the
//! convolution is two products over views of each image's blocks, in cache, forward and for
//! the weight's gradient, which reuses the blocks. The images never get a gradient (they are
//! the network's input). burn's own `Conv2d` stays the test oracle (`tests/parity.rs`,
//! values and gradients).
//!
//! [`first_conv`] runs on a flex device, with or without autodiff ([`crate::flex::supported`];
//! other backends keep the plain patch-matrix product).

use crate::flex::{Strided, host, matmul};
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
use egodrive_shared::dims::{CONV1_KERNEL, CONV1_STRIDE, IMAGE_CHANNELS};

/// Values in one patch: channels × kernel².
const PATCH: usize = IMAGE_CHANNELS * CONV1_KERNEL * CONV1_KERNEL;

/// The first convolution as backend operations: `first_conv` is `first_conv_blocks` then
/// `first_conv_from_blocks`, so the backward pass keeps the regrouped images, no larger
/// than the images, instead of regrouping them again.
#[backend_extension(Flex, Autodiff)]
pub trait FirstConvBackend: Backend {
    /// `images` `[batch, 3, side, side]`, `weight` `[c1, 3, 8, 8]` (OIHW), `bias` `[c1]` →
    /// the convolution before its ReLU as rows of channels, `[batch·out·(out + 1), c1]`, in
    /// (batch, y, x) order with x in 0..=out: the last position of each row (x = out) lies
    /// past the output and is to be ignored (it costs one row in 21 and saves copying the
    /// others out). Differentiable in `weight` and `bias`; the images get no gradient.
    fn first_conv(images: FloatTensor<Self>, weight: FloatTensor<Self>, bias: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::first_conv_from_blocks(Self::first_conv_blocks(images), weight, bias)
    }

    /// The images regrouped into 4×4 blocks, `[batch, grid² + 1, 48]` ([`Blocks`]; the last
    /// block is zeros). No gradient.
    fn first_conv_blocks(images: FloatTensor<Self>) -> FloatTensor<Self>;

    /// [`FirstConvBackend::first_conv`] on regrouped images.
    fn first_conv_from_blocks(
        blocks: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self>;

    /// The gradient of the weight, `[c1, 3, 8, 8]`, from the output's gradient `grad` (its
    /// rows past the output must be 0, as a gradient that reached only the others is) and
    /// the same regrouped images.
    fn first_conv_weight_grad(blocks: FloatTensor<Self>, grad: FloatTensor<Self>) -> FloatTensor<Self>;
}

/// The first convolution before its ReLU (see [`FirstConvBackend::first_conv`] for the
/// rows' order); the device must be flex ([`crate::flex::supported`]). Differentiable in `weight` and `bias`.
pub fn first_conv(images: Tensor<4>, weight: Tensor<4>, bias: Tensor<1>) -> Tensor<2> {
    Tensor::from_dispatch(<Dispatch as FirstConvBackend>::first_conv(
        images.into_dispatch(),
        weight.into_dispatch(),
        bias.into_dispatch(),
    ))
}

/// Output positions per row of [`first_conv`]'s rows for an input of `side`² pixels: the
/// output side plus the one position past it.
pub fn row_pitch(side: usize) -> usize {
    Blocks::new(side).grid
}

impl FirstConvBackend for Flex {
    fn first_conv_blocks(images: FlexTensor) -> FlexTensor {
        let s = images.layout().shape();
        let (batch, side) = (s[0], s[2]);
        let geometry = Blocks::new(side);
        let per_image = geometry.values_per_image();
        let mut blocks = Vec::with_capacity(batch * per_image);
        let pixels = host(&images);
        for image in pixels.chunks_exact(IMAGE_CHANNELS * side * side).take(batch) {
            // Zeroed image by image, while the regrouping that overwrites it is in cache.
            let start = blocks.len();
            blocks.resize(start + per_image, 0.0);
            geometry.regroup(image, side, &mut blocks[start..]);
        }
        FlexTensor::from_data(TensorData::new(blocks, [batch, per_image / BLOCK, BLOCK]))
    }

    fn first_conv_from_blocks(blocks: FlexTensor, weight: FlexTensor, bias: FlexTensor) -> FlexTensor {
        let geometry = Blocks::of(&blocks);
        let c1 = weight.layout().shape()[0];
        let rows = conv_output(&geometry, c1, &host(&blocks), &host(&weight), &host(&bias));
        let n = rows.len() / c1.max(1);
        FlexTensor::from_data(TensorData::new(rows, [n, c1]))
    }

    fn first_conv_weight_grad(blocks: FlexTensor, grad: FlexTensor) -> FlexTensor {
        let geometry = Blocks::of(&blocks);
        let c1 = grad.layout().shape()[1];
        let dw = weight_gradient(&geometry, c1, &host(&blocks), &host(&grad));
        FlexTensor::from_data(TensorData::new(dw, [c1, IMAGE_CHANNELS, CONV1_KERNEL, CONV1_KERNEL]))
    }
}

impl<B: FirstConvBackend, C: CheckpointStrategy> FirstConvBackend for Autodiff<B, C> {
    fn first_conv_blocks(images: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::from_inner(B::first_conv_blocks(images.into_primitive()))
    }

    fn first_conv_from_blocks(
        blocks: FloatTensor<Self>,
        weight: FloatTensor<Self>,
        bias: FloatTensor<Self>,
    ) -> FloatTensor<Self> {
        /// The backward step: the regrouped images are its state, the weight and bias its
        /// parents.
        #[derive(Debug)]
        struct FirstConvStep;

        impl<B: FirstConvBackend> Backward<B, 2> for FirstConvStep {
            type State = B::FloatTensorPrimitive;

            fn backward(self, ops: Ops<Self::State, 2>, grads: &mut Gradients, _: &mut Checkpointer) {
                let [weight, bias] = ops.parents;
                let grad = grads.consume::<B>(&ops.node);
                if let Some(node) = bias {
                    let c1 = grad.shape().dims::<2>()[1];
                    let db = B::float_reshape(B::float_sum_dim(grad.clone(), 0), Shape::new([c1]));
                    grads.register::<B>(node.id, db);
                }
                if let Some(node) = weight {
                    grads.register::<B>(node.id, B::first_conv_weight_grad(ops.state, grad));
                }
            }
        }

        let blocks = blocks.into_primitive();
        let (weight, weight_node) = weight.into_parts();
        let (bias, bias_node) = bias.into_parts();
        match FirstConvStep.prepare::<C>([weight_node, bias_node]).compute_bound().stateful() {
            OpsKind::Tracked(prep) => prep.finish(blocks.clone(), B::first_conv_from_blocks(blocks, weight, bias)),
            OpsKind::UnTracked(prep) => prep.finish(B::first_conv_from_blocks(blocks, weight, bias)),
        }
    }

    fn first_conv_weight_grad(blocks: FloatTensor<Self>, grad: FloatTensor<Self>) -> FloatTensor<Self> {
        Self::from_inner(B::first_conv_weight_grad(blocks.into_primitive(), grad.into_primitive()))
    }
}

/// The convolution before its ReLU of a batch of regrouped images (`blocks`,
/// [`Blocks::values_per_image`] values each): `geometry.rows()` rows of `c1` channels per image, in (batch, y, x) order
/// with x in 0..=out. `weight` is OIHW, `bias` has `c1` values.
///
/// One image at a time, in cache: two products over views of its blocks, no patch matrix.
pub fn conv_output(geometry: &Blocks, c1: usize, blocks: &[f32], weight: &[f32], bias: &[f32]) -> Vec<f32> {
    let (g, m) = (geometry.grid, geometry.rows());
    let halves = geometry.weight_halves(weight, c1);
    let batch = blocks.len() / geometry.values_per_image();
    let mut rows = Vec::with_capacity(batch * m * c1);
    let d = Strided { rows: m, cols: c1, row_stride: c1, col_stride: 1 };
    let w = Strided { rows: 2 * BLOCK, cols: c1, row_stride: c1, col_stride: 1 };
    let bias = bias.get(..c1).unwrap_or_default();
    for image in blocks.chunks_exact(geometry.values_per_image()) {
        // Every row starts as the bias; the products add to it.
        let start = rows.len();
        for _ in 0..m {
            rows.extend_from_slice(bias);
        }
        let dst = &mut rows[start..];
        for (dy, half) in halves.iter().enumerate() {
            matmul(dst, d, true, image.get(dy * g * BLOCK..).unwrap_or_default(), geometry.view(), half, w);
        }
    }
    rows
}

/// The gradient of the OIHW weight (`c1` × 192 values) from the output rows' gradient
/// `grad` ([`conv_output`]'s rows; 0 past the output) and the same regrouped images.
pub fn weight_gradient(geometry: &Blocks, c1: usize, blocks: &[f32], grad: &[f32]) -> Vec<f32> {
    let (g, m) = (geometry.grid, geometry.rows());
    let mut halves = [vec![0.0; 2 * BLOCK * c1], vec![0.0; 2 * BLOCK * c1]];
    let d = Strided { rows: 2 * BLOCK, cols: c1, row_stride: c1, col_stride: 1 };
    let g_view = Strided { rows: m, cols: c1, row_stride: c1, col_stride: 1 };
    let view = geometry.view();
    let transposed =
        Strided { rows: view.cols, cols: view.rows, row_stride: view.col_stride, col_stride: view.row_stride };
    for (n, (image, grad)) in
        blocks.chunks_exact(geometry.values_per_image()).zip(grad.chunks_exact(m * c1)).enumerate()
    {
        for (dy, half) in halves.iter_mut().enumerate() {
            let lhs = image.get(dy * g * BLOCK..).unwrap_or_default();
            matmul(half, d, n > 0, lhs, transposed, grad, g_view);
        }
    }
    geometry.weight_from_halves(&halves, c1)
}

/// Values in one 4×4 block of the image: channels × stride².
const BLOCK: usize = IMAGE_CHANNELS * CONV1_STRIDE * CONV1_STRIDE;

/// The first convolution in space-to-depth form. The image is regrouped into a grid of 4×4
/// blocks (`grid`² blocks of 48 values in (c, by, bx) order, row-major), so an 8×8 kernel at
/// stride 4 covers 2×2 whole blocks, and kernel row-half `dy` of output (y, x) reads blocks
/// (y + dy, x) and (y + dy, x + 1): 96 consecutive values. Counting positions q = y·grid + x
/// (with one position past the output in each row, x = out), that is a matrix view with rows
/// 48 values apart, so the convolution is two matrix products over the blocks themselves.
/// Why: building a patch matrix copied each pixel four times and, by `perf`, took as long as
/// the product; regrouping copies it once.
#[derive(Debug, Clone, Copy)]
pub struct Blocks {
    out: usize,
    grid: usize,
}

impl Blocks {
    /// The blocks of a `side`² image.
    pub fn new(side: usize) -> Self {
        let out = side.saturating_sub(CONV1_KERNEL) / CONV1_STRIDE + 1;
        // The kernel is two strides wide, so out + 1 blocks cover every output's window.
        Self { out, grid: out + 1 }
    }

    /// The geometry of a `[batch, grid² + 1, 48]` tensor of regrouped images.
    fn of(blocks: &FlexTensor) -> Self {
        let n = blocks.layout().shape()[1].saturating_sub(1);
        let grid = n.isqrt();
        Self { out: grid.saturating_sub(1), grid }
    }

    /// Values per regrouped image: grid² blocks and one of zeros, which the last row's
    /// position past the output reads.
    pub fn values_per_image(self) -> usize {
        (self.grid * self.grid + 1) * BLOCK
    }

    /// Output rows per image: out rows of grid positions (q = y·grid + x).
    pub fn rows(self) -> usize {
        self.out * self.grid
    }

    /// Kernel row-half `dy`'s input: row q is 96 values from block q (offset by dy rows).
    fn view(self) -> Strided {
        Strided { rows: self.rows(), cols: 2 * BLOCK, row_stride: BLOCK, col_stride: 1 }
    }

    /// `image` (CHW, `side`² pixels) regrouped into `blocks` ([`Blocks::values_per_image`]
    /// values; the last block is left as it is, zeros).
    fn regroup(self, image: &[f32], side: usize, blocks: &mut [f32]) {
        let (g, s) = (self.grid, CONV1_STRIDE);
        let (dst, _) = blocks.as_chunks_mut::<CONV1_STRIDE>();
        let mut dst = dst.iter_mut();
        for by in 0..g {
            for bx in 0..g {
                for plane in image.chunks_exact(side * side).take(IMAGE_CHANNELS) {
                    for r in 0..s {
                        let start = (by * s + r) * side + bx * s;
                        let src = plane.get(start..start + s).and_then(|v| <&[f32; CONV1_STRIDE]>::try_from(v).ok());
                        if let (Some(d), Some(v)) = (dst.next(), src) {
                            *d = *v;
                        }
                    }
                }
            }
        }
    }

    /// Offset of kernel element (c, ky, kx) in half ky / 4's 96 rows: block kx / 4, then
    /// (c, ky % 4, kx % 4).
    fn half_row(c: usize, ky: usize, kx: usize) -> (usize, usize) {
        let s = CONV1_STRIDE;
        (ky / s, (kx / s) * BLOCK + (c * s + ky % s) * s + kx % s)
    }

    /// The OIHW weight as the two halves' `[96, c1]` row-major matrices.
    fn weight_halves(self, weight: &[f32], c1: usize) -> [Vec<f32>; 2] {
        let mut halves = [vec![0.0; 2 * BLOCK * c1], vec![0.0; 2 * BLOCK * c1]];
        for_each_kernel_element(c1, |j, c, ky, kx, oihw| {
            let (dy, row) = Self::half_row(c, ky, kx);
            if let (Some(v), Some(w)) = (halves.get_mut(dy).and_then(|h| h.get_mut(row * c1 + j)), weight.get(oihw)) {
                *v = *w;
            }
        });
        halves
    }

    /// The inverse of [`Blocks::weight_halves`].
    fn weight_from_halves(self, halves: &[Vec<f32>; 2], c1: usize) -> Vec<f32> {
        let mut weight = vec![0.0; c1 * PATCH];
        for_each_kernel_element(c1, |j, c, ky, kx, oihw| {
            let (dy, row) = Self::half_row(c, ky, kx);
            if let (Some(v), Some(w)) = (halves.get(dy).and_then(|h| h.get(row * c1 + j)), weight.get_mut(oihw)) {
                *w = *v;
            }
        });
        weight
    }
}

/// Calls `f(j, c, ky, kx, offset)` for every element of an OIHW first-convolution weight.
fn for_each_kernel_element(c1: usize, mut f: impl FnMut(usize, usize, usize, usize, usize)) {
    let k = CONV1_KERNEL;
    for j in 0..c1 {
        for c in 0..IMAGE_CHANNELS {
            for ky in 0..k {
                for kx in 0..k {
                    f(j, c, ky, kx, ((j * IMAGE_CHANNELS + c) * k + ky) * k + kx);
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The convolution by its definition, in f64.
    fn naive(batch: usize, side: usize, c1: usize, images: &[f32], weight: &[f32], bias: &[f32]) -> Vec<f64> {
        let (k, s) = (CONV1_KERNEL, CONV1_STRIDE);
        let out = (side - k) / s + 1;
        let mut rows = Vec::new();
        for n in 0..batch {
            for y in 0..out {
                for x in 0..out {
                    for j in 0..c1 {
                        let mut acc = f64::from(bias[j]);
                        for c in 0..IMAGE_CHANNELS {
                            for ky in 0..k {
                                for kx in 0..k {
                                    let px = images[((n * IMAGE_CHANNELS + c) * side + y * s + ky) * side + x * s + kx];
                                    let w = weight[((j * IMAGE_CHANNELS + c) * k + ky) * k + kx];
                                    acc += f64::from(px) * f64::from(w);
                                }
                            }
                        }
                        rows.push(acc);
                    }
                }
            }
        }
        rows
    }

    fn values(n: usize, seed: u32) -> Vec<f32> {
        let mut x = seed;
        (0..n)
            .map(|_| {
                x = x.wrapping_mul(1_664_525).wrapping_add(1_013_904_223);
                (x >> 8) as f32 / 16_777_216.0 - 0.5
            })
            .collect()
    }

    #[test]
    fn output_and_weight_gradient_match_the_definition() {
        // A small image, the quick network's 42² (its 42 pixels leave two unused past the
        // last block) and the paper's 84².
        for (batch, side, c1) in [(3, 20, 5), (2, 42, 16), (1, 84, 16)] {
            check(batch, side, c1);
        }
    }

    fn check(batch: usize, side: usize, c1: usize) {
        let out = (side - CONV1_KERNEL) / CONV1_STRIDE + 1;
        let images = values(batch * IMAGE_CHANNELS * side * side, 1);
        let weight = values(c1 * PATCH, 2);
        let bias = values(c1, 3);
        let geometry = Blocks::new(side);
        let (pitch, per_image) = (geometry.grid, geometry.values_per_image());
        assert_eq!(pitch, out + 1);
        let mut blocks = vec![0.0; batch * per_image];
        for (image, dst) in images.chunks_exact(IMAGE_CHANNELS * side * side).zip(blocks.chunks_exact_mut(per_image)) {
            geometry.regroup(image, side, dst);
        }
        let rows = conv_output(&geometry, c1, &blocks, &weight, &bias);
        assert_eq!(rows.len(), batch * out * pitch * c1);
        let expected = naive(batch, side, c1, &images, &weight, &bias);
        // Row (n, y, x) of the output is row (n, y, x) with pitch out + 1 of ours.
        let ours = |n: usize, y: usize, x: usize, j: usize| rows[((n * out + y) * pitch + x) * c1 + j];
        for n in 0..batch {
            for y in 0..out {
                for x in 0..out {
                    for j in 0..c1 {
                        let e = expected[((n * out + y) * out + x) * c1 + j];
                        let a = f64::from(ours(n, y, x, j));
                        assert!((a - e).abs() < 1e-5, "{side}: ({n}, {y}, {x}, {j}): {a} against {e}");
                    }
                }
            }
        }
        // The loss Σ grad·output has the weight gradient Σ_positions patch·grad; check it by
        // the output's linearity in each weight. Our gradient is 0 past the output.
        let grad = values(batch * out * out * c1, 4);
        let mut padded = vec![0.0; rows.len()];
        for (i, g) in grad.iter().enumerate() {
            let (j, p) = (i % c1, i / c1);
            let (x, y, n) = (p % out, (p / out) % out, p / (out * out));
            padded[((n * out + y) * pitch + x) * c1 + j] = *g;
        }
        let dw = weight_gradient(&geometry, c1, &blocks, &padded);
        for idx in [0, 7, PATCH - 1, PATCH + 13, c1 * PATCH - 1] {
            let mut bumped = weight.clone();
            bumped[idx] += 1.0;
            let hi = naive(batch, side, c1, &images, &bumped, &bias);
            let slope: f64 = hi.iter().zip(&expected).zip(&grad).map(|((h, e), g)| (h - e) * f64::from(*g)).sum();
            assert!((f64::from(dw[idx]) - slope).abs() < 1e-4, "{side}: weight {idx}: {} against {slope}", dw[idx]);
        }
    }
}
