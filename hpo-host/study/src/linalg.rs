//! Dense symmetric positive-definite kernels on nalgebra matrices: Cholesky factorisation and
//! the inverse from the factor, written over contiguous slices so the GP's hot loops vectorise.
//!
//! Matrices are symmetric, so nalgebra's column-major storage can be read as row-major.

use nalgebra::DMatrix;

/// A lower Cholesky factor `L` (row-major, `n × n`) of a symmetric positive-definite matrix.
#[derive(Debug, Clone)]
pub struct CholeskyFactor {
    n: usize,
    l: Vec<f64>,
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    // Four accumulators so the loop vectorises without reassociation flags.
    let mut acc = [0.0f64; 4];
    let chunks = a.len() / 4;
    for c in 0..chunks {
        let (x, y) = (&a[4 * c..4 * c + 4], &b[4 * c..4 * c + 4]);
        acc[0] += x[0] * y[0];
        acc[1] += x[1] * y[1];
        acc[2] += x[2] * y[2];
        acc[3] += x[3] * y[3];
    }
    let mut s = (acc[0] + acc[1]) + (acc[2] + acc[3]);
    for i in 4 * chunks..a.len() {
        s += a[i] * b[i];
    }
    s
}

impl CholeskyFactor {
    /// Factorises the symmetric matrix `a` (only its lower triangle is read); `None` when a
    /// pivot is not positive (not numerically positive definite).
    pub fn new(a: &DMatrix<f64>) -> Option<Self> {
        let n = a.nrows();
        let src = a.as_slice();
        let mut l = vec![0.0; n * n];
        for i in 0..n {
            for j in 0..=i {
                // a is symmetric: element (i, j) sits at i + j·n (column-major) = (j, i) row-major.
                let s = src[j * n + i] - dot(&l[i * n..i * n + j], &l[j * n..j * n + j]);
                if i == j {
                    if !(s > 0.0) {
                        return None;
                    }
                    l[i * n + i] = s.sqrt();
                } else {
                    l[i * n + j] = s / l[j * n + j];
                }
            }
        }
        Some(CholeskyFactor { n, l })
    }

    /// `ln |A| = 2 Σ ln L_ii`.
    pub fn log_det(&self) -> f64 {
        2.0 * (0..self.n).map(|i| self.l[i * self.n + i].ln()).sum::<f64>()
    }

    /// `L⁻¹` (lower triangular) as an nalgebra matrix.
    pub fn inverse_factor(&self) -> DMatrix<f64> {
        DMatrix::from_row_slice(self.n, self.n, &self.inverse_factor_rows())
    }

    /// `A⁻¹ = L⁻ᵀ L⁻¹`, as a symmetric nalgebra matrix.
    pub fn inverse(&self) -> DMatrix<f64> {
        let n = self.n;
        let m = self.inverse_factor_rows();
        // A⁻¹_ik = Σ_{r ≥ max(i,k)} M_ri M_rk: accumulate the lower triangle row by row of M.
        let mut out = vec![0.0; n * n];
        for r in 0..n {
            let mr = &m[r * n..r * n + r + 1];
            for i in 0..=r {
                let mri = mr[i];
                if mri != 0.0 {
                    let o = &mut out[i * n..i * n + i + 1];
                    for (v, s) in o.iter_mut().zip(&mr[..=i]) {
                        *v += mri * s;
                    }
                }
            }
        }
        for i in 0..n {
            for k in 0..i {
                out[k * n + i] = out[i * n + k];
            }
        }
        DMatrix::from_vec(n, n, out)
    }

    /// Rows of `M = L⁻¹`, row-major.
    fn inverse_factor_rows(&self) -> Vec<f64> {
        let n = self.n;
        // Rows of M = L⁻¹: row i = (e_i − Σ_{m<i} L_im · row m) / L_ii.
        let mut m = vec![0.0; n * n];
        for i in 0..n {
            let (done, rest) = m.split_at_mut(i * n);
            let row = &mut rest[..n];
            row[i] = 1.0;
            for k in 0..i {
                let lik = self.l[i * n + k];
                if lik != 0.0 {
                    let src = &done[k * n..k * n + k + 1];
                    for (r, s) in row[..=k].iter_mut().zip(src) {
                        *r -= lik * s;
                    }
                }
            }
            let inv = 1.0 / self.l[i * n + i];
            row[..=i].iter_mut().for_each(|v| *v *= inv);
        }
        m
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inverse_times_matrix_is_identity() {
        let n = 37;
        let a = DMatrix::from_fn(n, n, |i, k| {
            let d = (i as f64 - k as f64) / 7.0;
            (-d * d).exp() + if i == k { 1e-3 } else { 0.0 }
        });
        let f = CholeskyFactor::new(&a).expect("positive definite");
        let p = &a * f.inverse();
        let mi = f.inverse_factor();
        let back = mi.transpose() * &mi;
        assert!((back - f.inverse()).abs().max() < 1e-8);
        let err = (p - DMatrix::<f64>::identity(n, n)).abs().max();
        assert!(err < 1e-8, "{err}");
        let nal = nalgebra::Cholesky::new(a).expect("positive definite");
        let ld = 2.0 * nal.l().diagonal().iter().map(|v| v.ln()).sum::<f64>();
        assert!((ld - f.log_det()).abs() < 1e-9);
    }

    #[test]
    fn indefinite_matrix_is_refused() {
        let a = DMatrix::from_row_slice(2, 2, &[1.0, 2.0, 2.0, 1.0]);
        assert!(CholeskyFactor::new(&a).is_none());
    }
}
