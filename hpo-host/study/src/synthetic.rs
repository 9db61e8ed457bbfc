//! Synthetic objectives for tests and optimiser benchmarks: Branin, Hartmann-6, and a noisy
//! variant of either (additive Gaussian noise with an explicit seed per evaluation).

use crate::space::{ParameterKind, ParameterSpec, Scale, SearchSpaceSpec};
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use rand_distr::StandardNormal;
use serde::{Deserialize, Serialize};

/// A closed-form test function, evaluated on its natural domain.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[cfg_attr(feature = "cli", derive(clap::ValueEnum))]
#[serde(rename_all = "lowercase")]
pub enum SyntheticFunction {
    /// Branin–Hoo on `[−5, 10] × [0, 15]`; global minimum 0.397887 (three minimisers).
    Branin,
    /// Hartmann-6 on `[0, 1]^6`; global minimum −3.32237.
    Hartmann6,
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

impl SyntheticFunction {
    /// Number of inputs.
    pub fn dim(self) -> usize {
        match self {
            SyntheticFunction::Branin => 2,
            SyntheticFunction::Hartmann6 => 6,
        }
    }

    /// The name used in study files and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            SyntheticFunction::Branin => "branin",
            SyntheticFunction::Hartmann6 => "hartmann6",
        }
    }

    /// The known global minimum.
    pub fn minimum(self) -> f64 {
        match self {
            SyntheticFunction::Branin => 0.397_887_357_729_738,
            SyntheticFunction::Hartmann6 => -3.322_368_011_391_339,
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
        match self {
            SyntheticFunction::Branin => SearchSpaceSpec { parameters: vec![p("x1", -5.0, 10.0), p("x2", 0.0, 15.0)] },
            SyntheticFunction::Hartmann6 => SearchSpaceSpec::unit_box(6),
        }
    }

    /// Evaluates the function.
    pub fn eval(self, x: &[f64]) -> Result<f64, SyntheticError> {
        if x.len() != self.dim() {
            return Err(SyntheticError::Arity { function: self, expected: self.dim(), got: x.len() });
        }
        Ok(match self {
            SyntheticFunction::Branin => {
                use std::f64::consts::PI;
                let (a, b) = (x[0], x[1]);
                let t = b - 5.1 / (4.0 * PI * PI) * a * a + 5.0 / PI * a - 6.0;
                t * t + 10.0 * (1.0 - 1.0 / (8.0 * PI)) * a.cos() + 10.0
            }
            SyntheticFunction::Hartmann6 => -(0..4)
                .map(|i| {
                    let s: f64 = (0..6).map(|j| HARTMANN_A[i][j] * (x[j] - HARTMANN_P[i][j]).powi(2)).sum();
                    HARTMANN_ALPHA[i] * (-s).exp()
                })
                .sum::<f64>(),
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
    }

    #[test]
    fn noise_is_reproducible_per_seed() {
        let o = SyntheticObjective { function: SyntheticFunction::Branin, noise_sd: 2.0 };
        let x = [1.0, 2.0];
        assert_eq!(o.eval(&x, 5), o.eval(&x, 5));
        assert_ne!(o.eval(&x, 5), o.eval(&x, 6));
    }
}
