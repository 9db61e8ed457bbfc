//! Normalised value targets (`ppo.value_normalization`): the critic learns λ-returns in units of
//! their running standard deviation, as MAPPO's `ValueNorm` and PopArt do.
//!
//! Why: the simulator's returns run from about −20 (a crash) to a few hundred (laps), while the
//! value loss and its clip (ε, 0.2 → 0.1) are in the critic's output units. In reward units the
//! clip lets a value of 30 move by 0.2 an update, so the critic cannot follow what a pass is
//! worth; normalised, the clip is a fifth of a standard deviation, whatever the reward's scale.
//!
//! The trainer keeps values in reward units everywhere (GAE, bootstraps, metrics): the
//! runtime's value output is denormalised as it is collected, and targets and old values are
//! normalised only inside the loss. The statistics are a debiased exponential moving average of
//! each update's targets, so they follow the returns as the policy improves; a checkpoint
//! carries them.

use serde::{Deserialize, Serialize};

/// Weight of the past in the moving average, per update.
const DECAY: f64 = 0.9;
/// Smallest standard deviation used, reward units (a buffer of equal returns).
const MIN_STD: f64 = 1e-2;

/// Running mean and variance of the value targets.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ValueNorm {
    mean: f64,
    mean_sq: f64,
    /// 1 − DECAY^updates: divides the averages so that early updates are not biased to 0.
    debias: f64,
    /// Off: the identity (the critic learns raw returns).
    enabled: bool,
}

impl ValueNorm {
    /// Statistics before any update; `enabled = false` gives the identity.
    pub fn new(enabled: bool) -> Self {
        Self { mean: 0.0, mean_sq: 0.0, debias: 0.0, enabled }
    }

    /// Folds one update's targets into the statistics.
    pub fn update(&mut self, targets: impl Iterator<Item = f32>) {
        let (mut n, mut sum, mut sq) = (0usize, 0.0f64, 0.0f64);
        for t in targets.filter(|t| t.is_finite()) {
            n += 1;
            sum += f64::from(t);
            sq += f64::from(t) * f64::from(t);
        }
        if n == 0 || !self.enabled {
            return;
        }
        let (m, q) = (sum / n as f64, sq / n as f64);
        self.mean = DECAY * self.mean + (1.0 - DECAY) * m;
        self.mean_sq = DECAY * self.mean_sq + (1.0 - DECAY) * q;
        self.debias = DECAY * self.debias + (1.0 - DECAY);
    }

    /// The mean and standard deviation now (0 and 1 before any update or when off).
    pub fn moments(&self) -> (f64, f64) {
        if !self.enabled || self.debias <= 0.0 {
            return (0.0, 1.0);
        }
        let mean = self.mean / self.debias;
        let var = (self.mean_sq / self.debias - mean * mean).max(0.0);
        (mean, var.sqrt().max(MIN_STD))
    }

    /// `value` in reward units → the critic's units.
    pub fn normalize(&self, value: f32) -> f32 {
        let (mean, std) = self.moments();
        ((f64::from(value) - mean) / std) as f32
    }

    /// The critic's output → reward units.
    pub fn denormalize(&self, output: f32) -> f32 {
        let (mean, std) = self.moments();
        (mean + std * f64::from(output)) as f32
    }
}

/// Explained variance of `predicted` for `targets`: 1 − Var(targets − predicted)/Var(targets)
/// (1 perfect, 0 no better than the mean, negative worse); NaN for fewer than two targets or
/// targets without variance.
pub fn explained_variance(predicted: &[f32], targets: &[f32]) -> f32 {
    let n = predicted.len().min(targets.len());
    if n < 2 {
        return f32::NAN;
    }
    let var = |v: &mut dyn Iterator<Item = f64>| {
        let xs: Vec<f64> = v.collect();
        let m = xs.iter().sum::<f64>() / xs.len() as f64;
        xs.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / xs.len() as f64
    };
    let vt = var(&mut targets.iter().take(n).map(|&t| f64::from(t)));
    let vr = var(&mut predicted.iter().zip(targets).take(n).map(|(&p, &t)| f64::from(t) - f64::from(p)));
    if vt <= 0.0 { f32::NAN } else { (1.0 - vr / vt) as f32 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn normalised_targets_have_unit_scale_and_round_trip() {
        let mut norm = ValueNorm::new(true);
        assert_eq!(norm.normalize(30.0), 30.0);
        let targets: Vec<f32> = (0..100).map(|i| 30.0 + (i % 10) as f32).collect();
        norm.update(targets.iter().copied());
        let (mean, std) = norm.moments();
        assert!((mean - 34.5).abs() < 1e-6, "{mean}");
        assert!((std - 8.25f64.sqrt()).abs() < 1e-6, "{std}");
        assert!(norm.normalize(34.5).abs() < 1e-6);
        assert!((norm.denormalize(norm.normalize(41.0)) - 41.0).abs() < 1e-4);
        let off = ValueNorm::new(false);
        assert_eq!((off.normalize(30.0), off.denormalize(2.0)), (30.0, 2.0));
    }

    #[test]
    fn explained_variance_is_one_for_a_perfect_critic_and_zero_for_the_mean() {
        let t = [1.0, 2.0, 3.0, 4.0];
        assert!((explained_variance(&t, &t) - 1.0).abs() < 1e-6);
        assert!(explained_variance(&[2.5; 4], &t).abs() < 1e-6);
        assert!(explained_variance(&[1.0], &[1.0]).is_nan());
    }
}
