//! A small box-constrained quasi-Newton minimiser (projected L-BFGS with a backtracking Armijo
//! line search), used for the GP's likelihood and for refining acquisition maxima.
//!
//! It is deliberately small: both problems have at most a few dozen variables, cheap-to-bound
//! boxes and analytic gradients. An objective may decline a point (return `None`, e.g. when a
//! covariance matrix is not positive definite there); the line search then backtracks.

/// Settings of [`minimize`].
#[derive(Debug, Clone, Copy)]
pub struct LbfgsSettings {
    /// Iterations at most (default 100).
    pub max_iters: usize,
    /// Pairs kept in memory (default 8).
    pub memory: usize,
    /// Stop when the projected gradient's max-norm falls below this (default 1e-6).
    pub gtol: f64,
    /// Stop when an iteration improves `f` by less than `ftol · (1 + |f|)` (default 1e-10).
    pub ftol: f64,
}

impl Default for LbfgsSettings {
    fn default() -> Self {
        LbfgsSettings { max_iters: 100, memory: 8, gtol: 1e-6, ftol: 1e-10 }
    }
}

/// The result of [`minimize`].
#[derive(Debug, Clone)]
pub struct Minimum {
    /// The best point found.
    pub x: Vec<f64>,
    /// The objective there.
    pub f: f64,
    /// Iterations done.
    pub iters: usize,
    /// Objective evaluations done.
    pub evals: usize,
}

fn project(x: &mut [f64], lo: &[f64], hi: &[f64]) {
    for ((v, &l), &h) in x.iter_mut().zip(lo).zip(hi) {
        *v = v.clamp(l, h);
    }
}

fn dot(a: &[f64], b: &[f64]) -> f64 {
    a.iter().zip(b).map(|(x, y)| x * y).sum()
}

/// Minimises `f` over the box `[lo, hi]` from `x0`. `f` returns the value and the gradient, or
/// `None` where it is undefined. Returns `None` if `f` is undefined at the (projected) start.
pub fn minimize<F>(mut f: F, x0: &[f64], lo: &[f64], hi: &[f64], settings: &LbfgsSettings) -> Option<Minimum>
where
    F: FnMut(&[f64]) -> Option<(f64, Vec<f64>)>,
{
    let n = x0.len();
    let mut x = x0.to_vec();
    project(&mut x, lo, hi);
    let (mut fx, mut g) = f(&x)?;
    if !fx.is_finite() {
        return None;
    }
    let mut evals = 1;
    let mut s_hist: Vec<Vec<f64>> = Vec::new();
    let mut y_hist: Vec<Vec<f64>> = Vec::new();
    let mut iters = 0;
    // Coordinates held at a bound by a gradient pointing outward are frozen for the step.
    let free = |x: &[f64], g: &[f64], i: usize| !((x[i] <= lo[i] && g[i] > 0.0) || (x[i] >= hi[i] && g[i] < 0.0));
    while iters < settings.max_iters {
        iters += 1;
        let pg_norm = (0..n).filter(|&i| free(&x, &g, i)).map(|i| g[i].abs()).fold(0.0, f64::max);
        if pg_norm < settings.gtol {
            break;
        }
        // Two-loop recursion on the free coordinates.
        let mask: Vec<bool> = (0..n).map(|i| free(&x, &g, i)).collect();
        let mut q: Vec<f64> = (0..n).map(|i| if mask[i] { g[i] } else { 0.0 }).collect();
        let m = s_hist.len();
        let mut alpha = vec![0.0; m];
        for k in (0..m).rev() {
            let rho = 1.0 / dot(&y_hist[k], &s_hist[k]);
            alpha[k] = rho * dot(&s_hist[k], &q);
            for i in 0..n {
                q[i] -= alpha[k] * y_hist[k][i];
            }
        }
        if m > 0 {
            let gamma = dot(&s_hist[m - 1], &y_hist[m - 1]) / dot(&y_hist[m - 1], &y_hist[m - 1]);
            q.iter_mut().for_each(|v| *v *= gamma);
        } else {
            // First step: at most a move of 0.1 box-widths in the steepest coordinate.
            let width = (0..n).map(|i| hi[i] - lo[i]).fold(0.0, f64::max);
            let gmax = q.iter().map(|v| v.abs()).fold(0.0, f64::max);
            if gmax > 0.0 {
                let scale = 0.1 * width / gmax;
                q.iter_mut().for_each(|v| *v *= scale);
            }
        }
        for k in 0..m {
            let rho = 1.0 / dot(&y_hist[k], &s_hist[k]);
            let beta = rho * dot(&y_hist[k], &q);
            for i in 0..n {
                q[i] += s_hist[k][i] * (alpha[k] - beta);
            }
        }
        let mut d: Vec<f64> = (0..n).map(|i| if mask[i] { -q[i] } else { 0.0 }).collect();
        if dot(&d, &g) >= 0.0 {
            // Not a descent direction: restart from steepest descent.
            s_hist.clear();
            y_hist.clear();
            let gmax = g.iter().map(|v| v.abs()).fold(0.0, f64::max).max(1e-300);
            d = (0..n).map(|i| if mask[i] { -g[i] * 0.1 / gmax } else { 0.0 }).collect();
        }
        // Backtracking along the projected path.
        let mut t = 1.0;
        let mut accepted = None;
        for _ in 0..30 {
            let mut xt: Vec<f64> = (0..n).map(|i| x[i] + t * d[i]).collect();
            project(&mut xt, lo, hi);
            let step: Vec<f64> = (0..n).map(|i| xt[i] - x[i]).collect();
            let decrease = dot(&g, &step);
            if decrease >= 0.0 && step.iter().all(|s| *s == 0.0) {
                break;
            }
            evals += 1;
            if let Some((ft, gt)) = f(&xt)
                && ft.is_finite()
                && ft <= fx + 1e-4 * decrease
            {
                accepted = Some((xt, ft, gt, step));
                break;
            }
            t *= 0.5;
        }
        let Some((xt, ft, gt, step)) = accepted else { break };
        let yk: Vec<f64> = (0..n).map(|i| gt[i] - g[i]).collect();
        if dot(&step, &yk) > 1e-12 * dot(&yk, &yk).sqrt() * dot(&step, &step).sqrt() {
            s_hist.push(step);
            y_hist.push(yk);
            if s_hist.len() > settings.memory {
                s_hist.remove(0);
                y_hist.remove(0);
            }
        }
        let improvement = fx - ft;
        x = xt;
        fx = ft;
        g = gt;
        if improvement < settings.ftol * (1.0 + fx.abs()) {
            break;
        }
    }
    Some(Minimum { x, f: fx, iters, evals })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn finds_the_rosenbrock_minimum() {
        let f = |x: &[f64]| {
            let (a, b) = (x[0], x[1]);
            let v = (1.0 - a).powi(2) + 100.0 * (b - a * a).powi(2);
            let g = vec![-2.0 * (1.0 - a) - 400.0 * a * (b - a * a), 200.0 * (b - a * a)];
            Some((v, g))
        };
        let s = LbfgsSettings { max_iters: 500, ..Default::default() };
        let m = minimize(f, &[-1.2, 1.0], &[-5.0, -5.0], &[5.0, 5.0], &s).expect("defined");
        assert!((m.x[0] - 1.0).abs() < 1e-4 && (m.x[1] - 1.0).abs() < 1e-4, "{:?}", m);
    }

    #[test]
    fn stops_on_an_active_bound() {
        let f = |x: &[f64]| {
            Some(((x[0] - 3.0).powi(2) + (x[1] + 1.0).powi(2), vec![2.0 * (x[0] - 3.0), 2.0 * (x[1] + 1.0)]))
        };
        let m = minimize(f, &[0.5, 0.5], &[0.0, 0.0], &[1.0, 1.0], &LbfgsSettings::default()).expect("defined");
        assert_eq!(m.x, vec![1.0, 0.0]);
    }
}
