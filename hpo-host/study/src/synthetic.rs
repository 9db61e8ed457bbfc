//! Synthetic objectives for tests and optimiser benchmarks: the suite's standard test functions
//! (Branin, six-hump camel, Hartmann-3 and -6, Ackley, Rosenbrock, Levy, Styblinski–Tang,
//! Michalewicz, Hölder table, Rastrigin), and a noisy variant of any of them (additive Gaussian
//! noise with an explicit seed per evaluation).

use crate::space::{ParameterKind, ParameterSpec, Scale, SearchSpaceSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// A closed-form test function, evaluated on its natural domain (the usual definitions of the
/// BoTorch and SFU test-function libraries).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum SyntheticFunction {
    /// Branin–Hoo on `[−5, 10] × [0, 15]`; global minimum 0.397887 (three minimisers).
    Branin,
    /// Six-hump camel on `[−3, 3] × [−2, 2]`; global minimum −1.031628 (two minimisers, four
    /// more local minima).
    Sixhump,
    /// Hartmann-3 on `[0, 1]^3`; global minimum −3.862782.
    Hartmann3,
    /// Hartmann-6 on `[0, 1]^6`; global minimum −3.32237.
    Hartmann6,
    /// Ackley in 5-D on `[−32.768, 32.768]^5`; 0 at the origin, a wide nearly flat plateau
    /// around a narrow funnel, with a lattice of shallow local minima.
    Ackley5,
    /// Rosenbrock in 4-D on `[−5, 10]^4`; 0 at `(1, …, 1)`, at the end of a long curved valley.
    Rosenbrock4,
    /// Levy in 6-D on `[−10, 10]^6`; 0 at `(1, …, 1)`, many local minima.
    Levy6,
    /// Styblinski–Tang in 4-D on `[−5, 5]^4`; −156.664663 at `(−2.903534, …)`, off-centre
    /// (unit coordinate 0.21), 2^4 local minima.
    Styblinski4,
    /// Michalewicz in 5-D (m = 10) on `[0, π]^5`; −4.687658, steep ridges between plateaus.
    Michalewicz5,
    /// Hölder table on `[−10, 10]^2`; −19.208503 at `(±8.05502, ±9.66459)`, four minimisers
    /// near the corners of the box.
    Holdertable,
    /// Rastrigin in 4-D on `[−5.12, 5.12]^4`; 0 at the origin, a regular lattice of local
    /// minima (the suite's noisy function).
    Rastrigin4,
}

/// Why a synthetic evaluation failed.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum SyntheticError {
    /// Wrong number of inputs.
    #[error("{function:?} takes {expected} inputs, got {got}")]
    Arity {
        /// The function.
        function: SyntheticFunction,
        /// Its dimension.
        expected: usize,
        /// Inputs given.
        got: usize,
    },
}

const HARTMANN_ALPHA: [f64; 4] = [1.0, 1.2, 3.0, 3.2];
const HARTMANN_A: [[f64; 6]; 4] = [
    [10.0, 3.0, 17.0, 3.5, 1.7, 8.0],
    [0.05, 10.0, 17.0, 0.1, 8.0, 14.0],
    [3.0, 3.5, 1.7, 10.0, 17.0, 8.0],
    [17.0, 8.0, 0.05, 10.0, 0.1, 14.0],
];
const HARTMANN_P: [[f64; 6]; 4] = [
    [0.1312, 0.1696, 0.5569, 0.0124, 0.8283, 0.5886],
    [0.2329, 0.4135, 0.8307, 0.3736, 0.1004, 0.9991],
    [0.2348, 0.1451, 0.3522, 0.2883, 0.3047, 0.6650],
    [0.4047, 0.8828, 0.8732, 0.5743, 0.1091, 0.0381],
];
const HARTMANN3_A: [[f64; 3]; 4] = [[3.0, 10.0, 30.0], [0.1, 10.0, 35.0], [3.0, 10.0, 30.0], [0.1, 10.0, 35.0]];
const HARTMANN3_P: [[f64; 3]; 4] =
    [[0.3689, 0.1170, 0.2673], [0.4699, 0.4387, 0.7470], [0.1091, 0.8732, 0.5547], [0.03815, 0.5743, 0.8828]];

impl SyntheticFunction {
    /// Every function, in the suite's order.
    pub const ALL: [SyntheticFunction; 11] = [
        SyntheticFunction::Branin,
        SyntheticFunction::Sixhump,
        SyntheticFunction::Hartmann3,
        SyntheticFunction::Hartmann6,
        SyntheticFunction::Ackley5,
        SyntheticFunction::Rosenbrock4,
        SyntheticFunction::Levy6,
        SyntheticFunction::Styblinski4,
        SyntheticFunction::Michalewicz5,
        SyntheticFunction::Holdertable,
        SyntheticFunction::Rastrigin4,
    ];

    /// Number of inputs.
    pub fn dim(self) -> usize {
        match self {
            SyntheticFunction::Branin | SyntheticFunction::Sixhump | SyntheticFunction::Holdertable => 2,
            SyntheticFunction::Hartmann3 => 3,
            SyntheticFunction::Rosenbrock4 | SyntheticFunction::Styblinski4 | SyntheticFunction::Rastrigin4 => 4,
            SyntheticFunction::Ackley5 | SyntheticFunction::Michalewicz5 => 5,
            SyntheticFunction::Hartmann6 | SyntheticFunction::Levy6 => 6,
        }
    }

    /// The name used in study files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SyntheticFunction::Branin => "branin",
            SyntheticFunction::Sixhump => "sixhump",
            SyntheticFunction::Hartmann3 => "hartmann3",
            SyntheticFunction::Hartmann6 => "hartmann6",
            SyntheticFunction::Ackley5 => "ackley5",
            SyntheticFunction::Rosenbrock4 => "rosenbrock4",
            SyntheticFunction::Levy6 => "levy6",
            SyntheticFunction::Styblinski4 => "styblinski4",
            SyntheticFunction::Michalewicz5 => "michalewicz5",
            SyntheticFunction::Holdertable => "holdertable",
            SyntheticFunction::Rastrigin4 => "rastrigin4",
        }
    }

    /// The known global minimum.
    pub fn minimum(self) -> f64 {
        match self {
            SyntheticFunction::Branin => 0.397_887_357_729_738,
            SyntheticFunction::Sixhump => -1.031_628_453_489_877,
            SyntheticFunction::Hartmann3 => -3.862_782_147_820_756,
            SyntheticFunction::Hartmann6 => -3.322_368_011_391_339,
            SyntheticFunction::Ackley5
            | SyntheticFunction::Rosenbrock4
            | SyntheticFunction::Levy6
            | SyntheticFunction::Rastrigin4 => 0.0,
            SyntheticFunction::Styblinski4 => -39.166_165_703_771_42 * 4.0,
            SyntheticFunction::Michalewicz5 => -4.687_658,
            SyntheticFunction::Holdertable => -19.208_502_567_886_74,
        }
    }

    /// Its natural domain as a search space (`x1…xd`, linear floats).
    pub fn space(self) -> SearchSpaceSpec {
        let p = |name: &str, low, high| ParameterSpec {
            name: name.into(),
            kind: ParameterKind::Float,
            low,
            high,
            scale: Scale::Linear,
        };
        let cube = |low: f64, high: f64| SearchSpaceSpec {
            parameters: (1..=self.dim()).map(|i| p(&format!("x{i}"), low, high)).collect(),
        };
        match self {
            SyntheticFunction::Branin => SearchSpaceSpec { parameters: vec![p("x1", -5.0, 10.0), p("x2", 0.0, 15.0)] },
            SyntheticFunction::Sixhump => SearchSpaceSpec { parameters: vec![p("x1", -3.0, 3.0), p("x2", -2.0, 2.0)] },
            SyntheticFunction::Hartmann3 | SyntheticFunction::Hartmann6 => SearchSpaceSpec::unit_box(self.dim()),
            SyntheticFunction::Ackley5 => cube(-32.768, 32.768),
            SyntheticFunction::Rosenbrock4 => cube(-5.0, 10.0),
            SyntheticFunction::Levy6 | SyntheticFunction::Holdertable => cube(-10.0, 10.0),
            SyntheticFunction::Styblinski4 => cube(-5.0, 5.0),
            SyntheticFunction::Michalewicz5 => cube(0.0, std::f64::consts::PI),
            SyntheticFunction::Rastrigin4 => cube(-5.12, 5.12),
        }
    }

    /// Evaluates the function.
    pub fn eval(self, x: &[f64]) -> Result<f64, SyntheticError> {
        use std::f64::consts::{E, PI};
        if x.len() != self.dim() {
            return Err(SyntheticError::Arity { function: self, expected: self.dim(), got: x.len() });
        }
        let d = x.len() as f64;
        Ok(match self {
            SyntheticFunction::Branin => {
                let (a, b) = (x[0], x[1]);
                let t = b - 5.1 / (4.0 * PI * PI) * a * a + 5.0 / PI * a - 6.0;
                t * t + 10.0 * (1.0 - 1.0 / (8.0 * PI)) * a.cos() + 10.0
            }
            SyntheticFunction::Sixhump => {
                let (a, b) = (x[0], x[1]);
                (4.0 - 2.1 * a * a + a.powi(4) / 3.0) * a * a + a * b + (-4.0 + 4.0 * b * b) * b * b
            }
            SyntheticFunction::Hartmann3 => -(0..4)
                .map(|i| {
                    let s: f64 = (0..3).map(|j| HARTMANN3_A[i][j] * (x[j] - HARTMANN3_P[i][j]).powi(2)).sum();
                    HARTMANN_ALPHA[i] * (-s).exp()
                })
                .sum::<f64>(),
            SyntheticFunction::Hartmann6 => -(0..4)
                .map(|i| {
                    let s: f64 = (0..6).map(|j| HARTMANN_A[i][j] * (x[j] - HARTMANN_P[i][j]).powi(2)).sum();
                    HARTMANN_ALPHA[i] * (-s).exp()
                })
                .sum::<f64>(),
            SyntheticFunction::Ackley5 => {
                let sq = x.iter().map(|v| v * v).sum::<f64>() / d;
                let cs = x.iter().map(|v| (2.0 * PI * v).cos()).sum::<f64>() / d;
                -20.0 * (-0.2 * sq.sqrt()).exp() - cs.exp() + 20.0 + E
            }
            SyntheticFunction::Rosenbrock4 => {
                x.windows(2).map(|w| 100.0 * (w[1] - w[0] * w[0]).powi(2) + (1.0 - w[0]).powi(2)).sum()
            }
            SyntheticFunction::Levy6 => {
                let w: Vec<f64> = x.iter().map(|v| 1.0 + (v - 1.0) / 4.0).collect();
                let n = w.len();
                let mid: f64 =
                    w[..n - 1].iter().map(|wi| (wi - 1.0).powi(2) * (1.0 + 10.0 * (PI * wi + 1.0).sin().powi(2))).sum();
                (PI * w[0]).sin().powi(2) + mid + (w[n - 1] - 1.0).powi(2) * (1.0 + (2.0 * PI * w[n - 1]).sin().powi(2))
            }
            SyntheticFunction::Styblinski4 => 0.5 * x.iter().map(|v| v.powi(4) - 16.0 * v * v + 5.0 * v).sum::<f64>(),
            SyntheticFunction::Michalewicz5 => -x
                .iter()
                .enumerate()
                .map(|(i, v)| v.sin() * ((i as f64 + 1.0) * v * v / PI).sin().powi(20))
                .sum::<f64>(),
            SyntheticFunction::Holdertable => {
                let r = (x[0] * x[0] + x[1] * x[1]).sqrt();
                -(x[0].sin() * x[1].cos() * (1.0 - r / PI).abs().exp()).abs()
            }
            SyntheticFunction::Rastrigin4 => {
                10.0 * d + x.iter().map(|v| v * v - 10.0 * (2.0 * PI * v).cos()).sum::<f64>()
            }
        })
    }
}

/// A synthetic objective: a function plus optional Gaussian noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SyntheticObjective {
    /// The function.
    pub function: SyntheticFunction,
    /// Standard deviation of additive noise (0 = noiseless; the "noisy variant" otherwise).
    #[serde(default)]
    pub noise_sd: f64,
}

impl SyntheticObjective {
    /// Evaluates at `x`; the noise draw is seeded by `seed` (e.g. the trial's seed).
    pub fn eval(&self, x: &[f64], seed: u64) -> Result<f64, SyntheticError> {
        let f = self.function.eval(x)?;
        if self.noise_sd > 0.0 {
            let e: f64 = ChaCha8Rng::seed_from_u64(seed).sample(StandardNormal);
            Ok(f + self.noise_sd * e)
        } else {
            Ok(f)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_minima_are_reached_at_known_minimisers() {
        let b = SyntheticFunction::Branin;
        for x in [[-std::f64::consts::PI, 12.275], [std::f64::consts::PI, 2.275], [9.42478, 2.475]] {
            assert!((b.eval(&x).expect("2-D") - b.minimum()).abs() < 1e-5);
        }
        let h = SyntheticFunction::Hartmann6;
        let xs = [0.20169, 0.150011, 0.476874, 0.275332, 0.311652, 0.6573];
        assert!((h.eval(&xs).expect("6-D") - h.minimum()).abs() < 1e-4);
        assert!(matches!(h.eval(&[0.0]), Err(SyntheticError::Arity { .. })));
        let at = |f: SyntheticFunction, x: &[f64]| f.eval(x).expect("right arity") - f.minimum();
        assert!(at(SyntheticFunction::Sixhump, &[0.0898, -0.7126]).abs() < 1e-4);
        assert!(at(SyntheticFunction::Hartmann3, &[0.114614, 0.555649, 0.852547]).abs() < 1e-5);
        assert!(at(SyntheticFunction::Ackley5, &[0.0; 5]).abs() < 1e-12);
        assert!(at(SyntheticFunction::Rosenbrock4, &[1.0; 4]).abs() < 1e-12);
        assert!(at(SyntheticFunction::Levy6, &[1.0; 6]).abs() < 1e-12);
        assert!(at(SyntheticFunction::Styblinski4, &[-2.903534; 4]).abs() < 1e-6);
        let m = [2.202906, std::f64::consts::FRAC_PI_2, 1.284992, 1.923058, 1.720470];
        assert!(at(SyntheticFunction::Michalewicz5, &m).abs() < 1e-4);
        assert!(at(SyntheticFunction::Holdertable, &[8.05502, -9.66459]).abs() < 1e-4);
        assert!(at(SyntheticFunction::Rastrigin4, &[0.0; 4]).abs() < 1e-12);
    }

    #[test]
    fn no_function_goes_below_its_minimum_on_random_points() {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        for f in SyntheticFunction::ALL {
            let space = f.space().check().expect("valid");
            for _ in 0..20_000 {
                let u: Vec<f64> = (0..f.dim()).map(|_| rng.random::<f64>()).collect();
                let v = f.eval(&space.from_unit(&u)).expect("right arity");
                assert!(v >= f.minimum() - 1e-6, "{f:?} at {u:?}: {v} < {}", f.minimum());
            }
        }
    }

    #[test]
    fn noise_is_reproducible_per_seed() {
        let o = SyntheticObjective { function: SyntheticFunction::Branin, noise_sd: 2.0 };
        let x = [1.0, 2.0];
        assert_eq!(o.eval(&x, 5), o.eval(&x, 5));
        assert_ne!(o.eval(&x, 5), o.eval(&x, 6));
    }
}
