//! What our own operations on burn's flex CPU backend share (the first and the second
//! convolution, `first_conv` and `row_conv`, which build on this module): where they run, the host view of a tensor's values, and the matrix
//! product they call.

use std::borrow::Cow;

use burn::backend::DispatchDevice;
use burn::backend::flex::FlexTensor;
use burn::prelude::*;

/// Whether `device` is a flex device, with or without autodiff: where our operations run
/// (other backends keep burn's own operations).
pub fn supported(device: &Device) -> bool {
    matches!(device.clone().inner().as_dispatch(), DispatchDevice::Flex(_))
}

/// A flex tensor's values in row-major order, borrowed where it is contiguous.
pub(crate) fn host(t: &FlexTensor) -> Cow<'_, [f32]> {
    match t.as_slice::<f32>() {
        Some(v) => Cow::Borrowed(v),
        None => Cow::Owned(t.to_contiguous().as_slice::<f32>().map(<[f32]>::to_vec).unwrap_or_default()),
    }
}

/// A matrix laid over a slice: element (i, j) at `i·row_stride + j·col_stride`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Strided {
    pub rows: usize,
    pub cols: usize,
    pub row_stride: usize,
    pub col_stride: usize,
}

impl Strided {
    /// One past the largest offset of an element.
    fn span(self) -> usize {
        if self.rows == 0 || self.cols == 0 {
            0
        } else {
            (self.rows - 1) * self.row_stride + (self.cols - 1) * self.col_stride + 1
        }
    }
}

/// `dst = [dst +] lhs · rhs` on this thread, by the `gemm` crate (burn flex's own matrix
/// product; called directly so that a product can write into a slice of a larger output).
///
/// Panics if the shapes disagree or a matrix reaches past its slice: both are bugs of this
/// module, the shapes come from tensors it checked.
#[allow(unsafe_code)]
pub(crate) fn matmul(dst: &mut [f32], d: Strided, accumulate: bool, lhs: &[f32], l: Strided, rhs: &[f32], r: Strided) {
    assert!(d.rows == l.rows && d.cols == r.cols && l.cols == r.rows, "matmul shapes {d:?} = {l:?} · {r:?}");
    assert!(d.span() <= dst.len() && l.span() <= lhs.len() && r.span() <= rhs.len(), "matmul out of bounds");
    // Distinct elements of `dst` must not share an offset, or gemm's writes would race.
    assert!(d.rows <= 1 || d.cols <= 1 || (d.row_stride != d.col_stride && d.row_stride > 0 && d.col_stride > 0));
    let i = |s: usize| s as isize;
    // SAFETY: every offset gemm reads or writes is below the span checked against its slice
    // above; `dst` is a unique borrow, so it aliases neither input; no thread pool is used.
    unsafe {
        gemm::gemm(
            d.rows,
            d.cols,
            l.cols,
            dst.as_mut_ptr(),
            i(d.col_stride),
            i(d.row_stride),
            accumulate,
            lhs.as_ptr(),
            i(l.col_stride),
            i(l.row_stride),
            rhs.as_ptr(),
            i(r.col_stride),
            i(r.row_stride),
            1.0,
            1.0,
            false,
            false,
            false,
            gemm::Parallelism::None,
        );
    }
}
