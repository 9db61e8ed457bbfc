//! Imitation kept in the PPO loss: a scripted expert labels every decision the policy reaches,
//! and a behaviour-cloning term pulls the policy's mean toward its plan while PPO optimises the
//! reward (DAPG's augmented loss, Rajeswaran et al. 2018, with DAgger's labels of the learner's
//! own states, Ross et al. 2011, instead of a fixed demonstration set).
//!
//! Why: PPO fine-tuning of an imitated policy gives its lane changes up before their reward is
//! seen (docs/lap-target.md, "Fine-tuning the imitated policy"); the term is meant to keep
//! them while its weight decays, so that PPO takes over from a policy that still passes
//! obstacles. Measured, it cut collisions but did not keep the passes (same file).

use burn::optim::{GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::TensorData;
use egodrive_shared::dims::{ACTION_DIM, KNOTS};
use egodrive_shared::{Trajectory, TrajectoryConfig};
use egodrive_sim::drivers::BaselineConfig;
use egodrive_sim::{BaselineDriver, World};
use serde::{Deserialize, Serialize};

use crate::model::ActorCritic;

/// The `[imitation]` section of a training config.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImitationConfig {
    /// Weight w₀ of the imitation term at the first update. Default 1: the term's gradient
    /// per sample is then of the surrogate's size (both are in units of σ²).
    pub weight: f32,
    /// Factor by which the weight shrinks each update (DAPG's λ₁), in (0, 1]. Default 0.97,
    /// so the term is 2.6 % of its start after 120 updates.
    pub decay: f32,
    /// How far ahead of its front the expert knows of obstacles and cars, m (what the camera
    /// resolves). Default 25.
    pub sight: f32,
    /// The expert's cruise speed, m/s. Default 8.
    pub cruise_speed: f32,
    /// Tune the expert as the sight-limited yardstick ([`BaselineConfig::sight_limited`]: a
    /// 5 m gap, braking as hard as its sight needs) rather than the baseline's defaults with
    /// this sight and speed; the DAgger example's `EXPERT=yardstick`. Default false.
    pub yardstick: bool,
}

impl Default for ImitationConfig {
    fn default() -> Self {
        Self { weight: 1.0, decay: 0.97, sight: 25.0, cruise_speed: 8.0, yardstick: false }
    }
}

impl ImitationConfig {
    /// The term's weight at `update`: w₀·λ₁^update.
    pub fn weight_at(&self, update: usize) -> f32 {
        self.weight * self.decay.powi(update.min(i32::MAX as usize) as i32)
    }

    /// The first bad key, if any, and why.
    pub fn check(&self) -> Result<(), (&'static str, &'static str)> {
        if !(self.weight >= 0.0 && self.weight.is_finite()) {
            return Err(("imitation.weight", "must be non-negative and finite"));
        }
        if !(self.decay > 0.0 && self.decay <= 1.0) {
            return Err(("imitation.decay", "must be in (0, 1]"));
        }
        if !(self.sight > 0.0) {
            return Err(("imitation.sight", "must be positive"));
        }
        if !(self.cruise_speed > 0.0 && self.cruise_speed.is_finite()) {
            return Err(("imitation.cruise_speed", "must be positive and finite"));
        }
        Ok(())
    }

    /// The expert's tuning: the baseline with this sight and cruise speed, as the DAgger
    /// example's experts (`examples/dagger.rs`), its defaults or the yardstick's.
    pub fn expert(&self) -> BaselineConfig {
        if self.yardstick {
            return BaselineConfig::sight_limited(self.sight, self.cruise_speed);
        }
        BaselineConfig { sight: self.sight, cruise_speed: self.cruise_speed, ..BaselineConfig::default() }
    }
}

/// The scripted expert that labels decisions with actions.
#[derive(Debug)]
pub struct Expert {
    driver: BaselineDriver,
    trajectory: TrajectoryConfig,
}

impl Expert {
    /// An expert with `config`, labelling in the action space of `trajectory`.
    pub fn new(config: BaselineConfig, trajectory: TrajectoryConfig) -> Self {
        Self { driver: BaselineDriver::new(config), trajectory }
    }

    /// The expert's plan for agent `agent` in `world` as it is now (the state its current
    /// observation shows) and its label: the action the plan was expanded from, or, for the
    /// plans the baseline builds directly (braking), the action read back off the plan
    /// ([`action_of`]).
    pub fn decide(&mut self, world: &World, agent: usize) -> (Trajectory, [f32; ACTION_DIM]) {
        let (plan, action) = self.driver.plan_with_action(world, agent);
        let label = action.unwrap_or_else(|| action_of(&plan, &self.trajectory));
        (plan, label)
    }

    /// The expert's label alone ([`decide`](Self::decide)).
    pub fn label(&mut self, world: &World, agent: usize) -> [f32; ACTION_DIM] {
        self.decide(world, agent).1
    }
}

/// The action read off a trajectory: its lateral offset and speed at the knot times. A
/// projection, not the inverse of the expansion: the expansion places each knot at the
/// distance its speed profile covers, so a plan expanded from an action reads back up to 0.027
/// of the range away from it on the expert's plans (`tests/imitation.rs`; 0.06 for random
/// actions). For plans that came from no action.
pub fn action_of(t: &Trajectory, cfg: &TrajectoryConfig) -> [f32; ACTION_DIM] {
    let mut a = [0.0; ACTION_DIM];
    let pts = &t.points;
    for k in 0..KNOTS {
        let time = (k + 1) as f32 * cfg.knot_dt;
        let i = pts.iter().rposition(|p| p.time <= time).unwrap_or(0).min(pts.len() - 2);
        let (p, q) = (&pts[i], &pts[i + 1]);
        let u = ((time - p.time) / (q.time - p.time).max(1e-6)).clamp(0.0, 1.0);
        a[2 * k] = ((p.y + u * (q.y - p.y)) / cfg.lateral_range).clamp(-1.0, 1.0);
        a[2 * k + 1] = ((p.speed + u * (q.speed - p.speed)) / cfg.speed_range * 2.0 - 1.0).clamp(-1.0, 1.0);
    }
    a
}

/// Labelled decisions for a behaviour-cloning fit: network inputs (bytes, CHW, `side`² pixels
/// per channel, as [`network_input`](crate::input::network_input) makes them) and one action
/// label per decision.
#[derive(Debug, Clone, Copy)]
pub struct Demonstrations<'a> {
    /// The decisions' network inputs, one after another.
    pub images: &'a [u8],
    /// The decisions' ego inputs, the network's `ego_inputs` each ([`ego_input`](
    /// crate::input::ego_input)); empty for a network without.
    pub ego: &'a [f32],
    /// The decisions' labels, [`ACTION_DIM`] each.
    pub labels: &'a [f32],
    /// The plan each label belongs to, one per decision, for a network of several plans
    /// (for 3: 0 keeps the lane, 1 changes to the lane of higher index, 2 to the lower);
    /// empty for a network of one.
    pub plans: &'a [u8],
    /// Side of the network input, pixels.
    pub side: usize,
}

/// Weight of the plans' cross-entropy beside the knots' mean squared error. The knots' error
/// of the DAgger fits is about 0.003 and a choice at even odds costs ln 3 ≈ 1.1, so at 1 the
/// choice would drown the knots; 0.05 is a first guess, not tuned (docs/lap-target.md,
/// "Three plans").
pub const PLAN_CHOICE_WEIGHT: f32 = 0.05;

/// One pass of behaviour cloning: the decisions of `order` (indices into `demos`, repeats
/// allowed) in minibatches of 256 (a last one under 128 is dropped), each one Adam step on the
/// mean squared error between the policy's mean and the labels. A network of several plans
/// fits each label with the plan it belongs to (the others are left alone), and its scores by
/// their cross-entropy with those plans, weighted by [`PLAN_CHOICE_WEIGHT`]. Returns the model and the
/// pass's mean loss (NaN, and the model untouched, when the images or ego inputs do not
/// match the labels and the network). Used by the imitation examples (`dagger`, `self_imitation`).
pub fn clone_pass(
    mut model: ActorCritic,
    optim: &mut ModuleOptimizer,
    demos: &Demonstrations<'_>,
    order: &[usize],
    learning_rate: f64,
    device: &Device,
) -> (ActorCritic, f32) {
    let px = 3 * demos.side * demos.side;
    let e = model.ego_inputs();
    let decisions = demos.labels.len() / ACTION_DIM;
    let plans = model.plans();
    let plans_ok = if plans > 1 {
        demos.plans.len() == decisions && demos.plans.iter().all(|p| (*p as usize) < plans)
    } else {
        demos.plans.is_empty()
    };
    if demos.images.len() != decisions * px || demos.ego.len() != decisions * e || !plans_ok {
        // Nothing would line up with its label: no step, and a loss that no one can miss.
        log::error!(
            "clone_pass: {decisions} labels, {} image and {} ego values, {} plan labels (the network takes {px} and {e} each, and has {plans} plans)",
            demos.images.len(),
            demos.ego.len(),
            demos.plans.len()
        );
        return (model, f32::NAN);
    }
    let (mut sum, mut count) = (0.0, 0);
    for chunk in order.chunks(256).filter(|c| c.len() >= 128) {
        let b = chunk.len();
        let mut pix = Vec::with_capacity(b * px);
        let mut lab = Vec::with_capacity(b * ACTION_DIM);
        let mut ego = Vec::with_capacity(b * e);
        let mut plan = Vec::with_capacity(b);
        for &j in chunk {
            let (Some(image), Some(label), Some(ego_j)) = (
                demos.images.get(j * px..(j + 1) * px),
                demos.labels.get(j * ACTION_DIM..(j + 1) * ACTION_DIM),
                demos.ego.get(j * e..(j + 1) * e),
            ) else {
                continue;
            };
            pix.extend(image.iter().map(|v| *v as f32 / 255.0));
            lab.extend_from_slice(label);
            ego.extend_from_slice(ego_j);
            plan.push(demos.plans.get(j).copied().unwrap_or(0) as i64);
        }
        let b = lab.len() / ACTION_DIM;
        if b == 0 {
            continue;
        }
        let target = Tensor::<2>::from_data(TensorData::new(lab, [b, ACTION_DIM]), device);
        let out = model.forward_pixels(&pix, &ego, b, demos.side, device);
        // The value and log-std outputs join the loss with weight 0: an output that the backward
        // pass never reaches stays registered in burn's autodiff graph, and the graph's
        // bookkeeping then grew until it took 89 % of the CPU in a 100-pass fit.
        let unused = (out.value.sum() + out.log_std.sum()).mul_scalar(0.0);
        let loss = if plans > 1 {
            let index = Tensor::<3, Int>::from_data(TensorData::new(plan, [b, 1, 1]), device);
            let knots = out.head.clone().slice([0..b, 0..plans * ACTION_DIM]).reshape([b, plans, ACTION_DIM]);
            let fitted = knots.gather(1, index.clone().repeat_dim(2, ACTION_DIM)).reshape([b, ACTION_DIM]);
            let scores = out.head.slice([0..b, plans * ACTION_DIM..plans * (ACTION_DIM + 1)]);
            let log_p = burn::tensor::activation::log_softmax(scores, 1).gather(1, index.reshape([b, 1]));
            (fitted - target).square().mean() - log_p.mean().mul_scalar(PLAN_CHOICE_WEIGHT)
                + unused
                + out.mean.sum().mul_scalar(0.0)
        } else {
            (out.mean - target).square().mean() + unused
        };
        sum += loss.clone().detach().into_scalar::<f32>();
        count += 1;
        let grads = GradientsParams::from_grads(loss.backward(), &model);
        model = optim.step(learning_rate, model, grads);
    }
    (model, sum / count.max(1) as f32)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_weight_decays_geometrically() {
        let c = ImitationConfig { weight: 2.0, decay: 0.5, ..ImitationConfig::default() };
        assert_eq!([c.weight_at(0), c.weight_at(1), c.weight_at(3)], [2.0, 1.0, 0.25]);
        assert_eq!(ImitationConfig { decay: 1.0, ..c.clone() }.weight_at(10_000), 2.0);
    }

    #[test]
    fn the_yardstick_key_picks_the_sight_limited_tuning() {
        let c = ImitationConfig { sight: 15.0, cruise_speed: 6.5, ..ImitationConfig::default() };
        let default = c.expert();
        assert_eq!((default.sight, default.cruise_speed), (15.0, 6.5));
        assert_eq!(default.stop_gap, BaselineConfig::default().stop_gap);
        let yardstick = ImitationConfig { yardstick: true, ..c }.expert();
        assert_eq!(yardstick, BaselineConfig::sight_limited(15.0, 6.5));
        assert_ne!(yardstick.stop_gap, default.stop_gap);
        let toml = "weight = 1.0\ndecay = 1.0\nsight = 15.0\ncruise_speed = 6.5\nyardstick = true\n";
        assert!(toml::from_str::<ImitationConfig>(toml).unwrap().yardstick);
    }

    #[test]
    fn bad_values_are_named() {
        let ok = ImitationConfig::default();
        assert!(ok.check().is_ok());
        assert_eq!(ImitationConfig { decay: 0.0, ..ok.clone() }.check().unwrap_err().0, "imitation.decay");
        assert_eq!(ImitationConfig { weight: -1.0, ..ok.clone() }.check().unwrap_err().0, "imitation.weight");
        assert_eq!(ImitationConfig { sight: f32::NAN, ..ok }.check().unwrap_err().0, "imitation.sight");
    }
}
