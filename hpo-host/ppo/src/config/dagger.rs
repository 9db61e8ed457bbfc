//! The `[dagger]` section: a DAgger stage before PPO (the algorithm is [`crate::dagger`]).

use egodrive_sim::drivers::BaselineConfig;
use serde::{Deserialize, Serialize};

use crate::imitation::ImitationConfig;

/// The `[dagger]` section of a training config: a DAgger stage before PPO.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DaggerConfig {
    /// Refits after the behaviour-cloning fit (iteration 0), each on data the policy helped
    /// collect. Default 4.
    pub iterations: usize,
    /// Labelled decisions collected per iteration. Default 30,000.
    pub decisions: usize,
    /// Passes over all data so far per refit; iteration 0 makes twice as many. Default 15.
    pub passes: usize,
    /// Adam's learning rate at iteration 0. Default 1e-3.
    pub learning_rate: f64,
    /// Adam's learning rate of the refits. Default 5e-4.
    pub refit_learning_rate: f64,
    /// How far ahead of its front the expert knows of obstacles and cars, m. Default 30.
    pub sight: f32,
    /// The expert's cruise speed, m/s. Default 6.5.
    pub cruise_speed: f32,
    /// Tune the expert as the sight-limited yardstick (`BaselineConfig::sight_limited`: a
    /// 5 m gap, braking as hard as its sight needs). Default true.
    pub yardstick: bool,
    /// Share of the decisions standing still with a standing label that are kept; the rest
    /// would fill the data with one state. Default 0.05.
    pub standing_share: f64,
    /// The fit returned is the mean of the weights after each of the last this many passes of
    /// the last iteration (stochastic weight averaging, Izmailov et al. 2018); 1 is the last
    /// pass's weights. Neighbouring fits differ by 20 points of laps closed loop
    /// (docs/lap-target.md); their mean is steadier than any one. Default 10 (of 15).
    pub averaged_passes: usize,
}

impl Default for DaggerConfig {
    fn default() -> Self {
        Self {
            iterations: 4,
            decisions: 30_000,
            passes: 15,
            learning_rate: 1e-3,
            refit_learning_rate: 5e-4,
            sight: 30.0,
            cruise_speed: 6.5,
            yardstick: true,
            standing_share: 0.05,
            averaged_passes: 10,
        }
    }
}

impl DaggerConfig {
    /// The first bad key, if any, and why.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        if self.decisions < 256 {
            return Err(("dagger.decisions", "must be at least 256 (one minibatch)"));
        }
        if self.passes == 0 {
            return Err(("dagger.passes", "must be at least 1"));
        }
        if !(self.learning_rate > 0.0 && self.learning_rate.is_finite()) {
            return Err(("dagger.learning_rate", "must be positive and finite"));
        }
        if !(self.refit_learning_rate > 0.0 && self.refit_learning_rate.is_finite()) {
            return Err(("dagger.refit_learning_rate", "must be positive and finite"));
        }
        if !(self.sight > 0.0 && self.sight.is_finite()) {
            return Err(("dagger.sight", "must be positive and finite"));
        }
        if !(self.cruise_speed > 0.0 && self.cruise_speed.is_finite()) {
            return Err(("dagger.cruise_speed", "must be positive and finite"));
        }
        if !(0.0..=1.0).contains(&self.standing_share) {
            return Err(("dagger.standing_share", "must be in [0, 1]"));
        }
        if self.averaged_passes == 0 || self.averaged_passes > self.passes {
            return Err(("dagger.averaged_passes", "must be between 1 and dagger.passes"));
        }
        Ok(())
    }

    /// The expert's tuning.
    pub fn expert(&self) -> BaselineConfig {
        let i = ImitationConfig {
            sight: self.sight,
            cruise_speed: self.cruise_speed,
            yardstick: self.yardstick,
            ..ImitationConfig::default()
        };
        i.expert()
    }

    /// The expert's share of the decisions at `iteration`: 0.5^iteration.
    pub fn expert_share(iteration: usize) -> f64 {
        0.5f64.powi(iteration.min(1_000) as i32)
    }
}
