//! [`TrainConfig`]: every hyperparameter, the network shape, the simulator and the safety
//! limits, from TOML (unknown keys refused, missing keys defaulted), with presets.

use egodrive_shared::dims::{MAX_EGO_INPUTS, MAX_PLANS};
use egodrive_shared::network::ShapeError;
use egodrive_shared::{NetworkShape, RuntimeSettings, SafetyLimits};
use egodrive_sim::SimConfig;
use serde::{Deserialize, Serialize};

use crate::loss::RatioMode;

mod dagger;

pub use dagger::DaggerConfig;

/// PPO hyperparameters, named as in Unity ML-Agents (the paper's names come from there).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Minibatch size. Default 512.
    pub batch_size: usize,
    /// Experiences per update; 0 means 20 × `batch_size` (ML-Agents' default ratio).
    pub buffer_size: usize,
    /// Steps after which an agent's experience is cut and bootstrapped. Default 128.
    pub time_horizon: usize,
    /// Discount γ. Default 0.99.
    pub gamma: f32,
    /// GAE λ. Default 0.95.
    pub lambda: f32,
    /// Passes over the buffer per update. Default 3.
    pub num_epoch: usize,
    /// Initial Adam learning rate, decayed linearly to ~0. Default 3e-4.
    pub learning_rate: f64,
    /// Initial entropy coefficient β, decayed linearly to 1e-5. Default 5e-3.
    pub beta: f64,
    /// Initial clip range ε, decayed linearly to 0.1. Default 0.2.
    pub epsilon: f64,
    /// Updates of a full run (paper: 300). Default 300.
    pub max_updates: usize,
    /// Stop when the objective has not improved for this many updates (paper: about 50).
    /// Default 50.
    pub patience: usize,
    /// Episodes the objective pools: the mean return of the most recent episodes, those of
    /// the latest updates back until at least this many are counted (all there are, early
    /// on). The objective picks `best.policy`, drives the early stop and is a study trial's
    /// value. Why not one update's mean: the quick preset ends 6–11 episodes an update, and
    /// the best of 120 such means is mostly a fluke (seed 1 of 2026-12-24 stopped early on a
    /// best of 189.3 between updates of 103.6 and 110.8). 1 is one update's mean, as before.
    /// Default 50 (ML-Agents' reported mean pools a summary period's episodes likewise).
    pub objective_episodes: usize,
    /// Per-dimension (ML-Agents) or joint (CleanRL/SB3) probability ratio.
    pub ratio: RatioMode,
    /// Adam's ε. Default 1e-8 (PyTorch/ML-Agents; burn's own default is 1e-5).
    pub adam_epsilon: f32,
    /// Correlation ρ of each agent's exploration noise from one decision to the next, in
    /// [0, 1): z_t = ρ·z_{t−1} + √(1−ρ²)·η_t with η_t standard normal, restarted with each
    /// episode. Every draw stays standard normal, so the runtime's log-prob is unchanged;
    /// ρ > 0 holds a perturbation for about 1/(1−ρ) decisions (gSDE and Ornstein–Uhlenbeck
    /// exploration do the same), which a trajectory replanned at 10 Hz needs before a lateral
    /// perturbation moves the car. Default 0 (ML-Agents: independent draws).
    pub noise_correlation: f32,
    /// Correlation length of the exploration noise across the six knots of one plan, in
    /// knots: lateral offsets (and speeds) of knots j and k correlate by
    /// exp(−(j−k)²/(2·length²)), every draw still standard normal, so the per-dimension
    /// ratio is unchanged. A smooth perturbation is a plan the cage's limit repair keeps;
    /// independent draws make a zig-zag it discards. Default 0 (independent knots).
    pub knot_noise_length: f32,
    /// Data-parallel shards of each minibatch, each on its own thread (see `learner`). The
    /// gradients are summed in shard order, so a run is reproducible for a given value on any
    /// machine; different values agree to float rounding per step. Default 1, because a study
    /// runs two trials at once on two cores; 2 makes one run's update 1.8x faster there. Seeds
    /// 1-5 learn as well with either on build 3621ba5 (held-out return 165.0 both, README); an
    /// earlier build's gap (161 against 177) is in docs/lap-target.md.
    pub learner_shards: usize,
    /// log σ of every action dimension at the start of the run, replacing the documented
    /// initialisation's (`model::INITIAL_LOG_STD`, −1.6) or an `init_policy`'s. Unset by
    /// default. Fine-tuning a policy whose actions need sub-metre precision (a lane change)
    /// under σ = e^−1.6 ≈ 0.2 of the ±12 m lateral range perturbs it by metres.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_log_std: Option<f32>,
    /// Growth of the lateral outputs' exploration noise along the horizon, at the start of the
    /// run: knot k's lateral log σ is the initial log σ + growth·ln(k/6), so σ grows as
    /// (t/T)^growth. Why: reaching a lateral offset δ within time t takes a lateral
    /// acceleration of about 2δ/t², so the same noise on every knot is a plan whose first
    /// knots break the v²κ limit and the cage erases; grown this way (3) the cage keeps most of
    /// every sampled plan (`bench exploration`). Shapes a fresh network only (not an
    /// `init_policy` or a DAgger fit). Default 0 (the same σ on every knot).
    pub lateral_noise_growth: f32,
    /// log σ of the speed outputs at the start of the run, where it should differ from the
    /// lateral ones' (`initial_log_std`). Unset by default.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub initial_speed_log_std: Option<f32>,
    /// Updates at the start of the run that train only the critic's own layers, on the
    /// unclipped value loss, while the actor acts unchanged (default 0). Fine-tuning needs
    /// them: an imitated actor comes with an untrained critic, whose value loss otherwise
    /// reaches the shared encoder and moves the actor with it.
    pub critic_warmup_updates: usize,
    /// Subtracted from the learning reward of each decision in which the safety cage's
    /// corridor rule acted (it bent the plan back onto the road or braked for the edge), as
    /// shielded RL charges its shield's interventions. A policy trained through a cage that
    /// steers otherwise learns to leave the steering at the road's edge to the cage (README,
    /// "PPO leans on the cage that steers"). The episode returns reported, and the objective,
    /// stay the simulator's reward. Default 0 (the paper's reward).
    pub corridor_penalty: f32,
    /// Weight of a penalty on the policy's distance from the policy the run started from
    /// (`init_policy`): ½·((μ − μ₀)/σ)² per dimension of the plan driven, the KL divergence at
    /// equal σ (default 0, none). Fine-tuning an imitated network with PPO otherwise unlearns
    /// it within a few updates (docs/lap-target.md, "PPO of three plans").
    pub anchor_weight: f32,
    /// How the runtime picks among a network's plans while training (ignored for one plan):
    /// `best`, the best-scoring plan, as it deploys; or `sampled`, a plan drawn from softmax
    /// of the scores, so that the choice of manoeuvre is an action PPO learns (its
    /// log-probability joins the surrogate as one more ratio, its entropy the bonus).
    /// Default `best`: with it the scores get no gradient.
    pub plan_choice: PlanChoice,
    /// Whether the critic learns normalised value targets ([`crate::value_norm`]): λ-returns
    /// over their running standard deviation, so the value clip (ε) is a share of a standard
    /// deviation whatever the reward's scale. Default true.
    pub value_normalization: bool,
    /// Correlation of each agent's choice draw from one decision to the next, in [0, 1): the
    /// uniform draw is Φ(z_t) with z_t = ρ·z_{t−1} + √(1−ρ²)·η_t, restarted each episode, so
    /// every draw is still uniform and the choice's probability unchanged. A choice redrawn
    /// independently at 10 Hz would flicker between plans; a lane change takes about 30
    /// decisions. Default 0.97. Used only with `plan_choice = "sampled"`.
    pub choice_correlation: f32,
}

/// How the runtime picks a plan while training ([`PpoConfig::plan_choice`]).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum PlanChoice {
    /// The best-scoring plan (the runtime's `Mode::Sampled`).
    #[default]
    Best,
    /// A plan drawn from softmax of the scores (the runtime's `Mode::SampledChoice`).
    Sampled,
}

impl Default for PpoConfig {
    fn default() -> Self {
        Self {
            batch_size: 512,
            buffer_size: 0,
            time_horizon: 128,
            gamma: 0.99,
            lambda: 0.95,
            num_epoch: 3,
            learning_rate: 3e-4,
            beta: 5e-3,
            epsilon: 0.2,
            max_updates: 300,
            patience: 50,
            objective_episodes: 50,
            ratio: RatioMode::PerDimension,
            adam_epsilon: 1e-8,
            noise_correlation: 0.0,
            knot_noise_length: 0.0,
            learner_shards: 1,
            initial_log_std: None,
            lateral_noise_growth: 0.0,
            initial_speed_log_std: None,
            critic_warmup_updates: 0,
            corridor_penalty: 0.0,
            anchor_weight: 0.0,
            plan_choice: PlanChoice::Best,
            value_normalization: true,
            choice_correlation: 0.97,
        }
    }
}

impl PpoConfig {
    /// The buffer size in force.
    pub fn buffer(&self) -> usize {
        if self.buffer_size == 0 { 20 * self.batch_size } else { self.buffer_size }
    }
}

/// A whole training run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Seeds the network initialisation, the action noise, minibatch shuffling and the simulator.
    pub seed: u64,
    /// PPO hyperparameters.
    pub ppo: PpoConfig,
    /// Network sizes.
    pub network: NetworkShape,
    /// The simulator.
    pub sim: SimConfig,
    /// The runtime's safety limits.
    pub limits: SafetyLimits,
    /// Start from this weight file (actor, log σ and critic) instead of the documented random
    /// initialisation: fine-tuning a deployed or imitated policy. Its network shape must equal
    /// `network`. A resumed run continues from its checkpoint and does not read it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub init_policy: Option<std::path::PathBuf>,
    /// A scripted expert labelling every decision, and a behaviour-cloning term in the loss
    /// whose weight decays update by update (`imitation`). Unset by default: plain PPO.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub imitation: Option<crate::imitation::ImitationConfig>,
    /// A DAgger stage before PPO (`dagger`): the scripted expert labels the decisions the
    /// network reaches and the network is fitted to them, and PPO starts from that fit (its
    /// anchor, with `ppo.anchor_weight`). Unset by default: PPO from the documented random
    /// initialisation. The `quick` preset sets it.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub dagger: Option<DaggerConfig>,
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self::preset(Preset::Paper)
    }
}

/// The runtime's limits in training: a margin inside the simulated controller's acceptance
/// ranges. Independent Gaussian noise on six knots is never accepted by a controller with
/// Apollo's ranges (measured: 0 % at σ = 0.37, at most 2–31 % at σ = 0.01); the cage repairs
/// a plan toward its smooth core until it satisfies these limits, so exploration drives.
pub fn training_limits(sim: &SimConfig) -> SafetyLimits {
    sim.controller.safety_limits_within(SafetyLimits::default())
}

/// The simulator of the presets: `sim` as it is. The simulator's default reward is the
/// design's (DESIGN §5, [`egodrive_sim::RewardWeights`]): progress in lane pays, standing
/// still earns nothing. Until 2026-12-25 the presets raised the placement reward, paid at
/// rest, and a car that never moved earned 77 % of the scripted baseline's return
/// (docs/reward.md).
pub fn training_sim(sim: SimConfig) -> SimConfig {
    sim
}

/// Named starting points.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Preset {
    /// Sized for 2 CPU cores and ≤ 15 minutes: the quick network (42×42 input, 64-unit heads)
    /// with the four ego inputs and three plans, fitted by DAgger from the sight-limited
    /// scripted expert, then PPO held near the fit.
    Quick,
    /// PPO alone from the documented random initialisation: the quick network with the four
    /// ego inputs, one plan of lane-relative knots read as targets, 150 updates, about 12
    /// minutes on 2 cores.
    QuickPpo,
    /// One trial of the quick study: the quick network and simulator, 15 updates of 3,072
    /// steps (27–39 s on 2 cores), so the 10-trial quick study, two at a time, takes 2 min
    /// 46 s (measured: README, the study's figures).
    QuickTrial,
    /// The paper: 84×84, 256-unit heads, 300 updates, buffer 20 × batch.
    Paper,
}

impl Preset {
    /// Every preset, in the order help texts list them.
    pub const ALL: [Preset; 4] = [Preset::Quick, Preset::QuickPpo, Preset::QuickTrial, Preset::Paper];

    /// Its name on the command line and in study files (`train --preset NAME`).
    pub const fn name(self) -> &'static str {
        match self {
            Preset::Quick => "quick",
            Preset::QuickPpo => "quick-ppo",
            Preset::QuickTrial => "quick-trial",
            Preset::Paper => "paper",
        }
    }
}

impl std::str::FromStr for Preset {
    type Err = ConfigError;
    fn from_str(s: &str) -> Result<Self, ConfigError> {
        Preset::ALL.into_iter().find(|p| p.name() == s).ok_or_else(|| {
            let names: Vec<&str> = Preset::ALL.iter().map(|p| p.name()).collect();
            ConfigError { key: "preset", reason: format!("unknown preset `{s}` ({})", names.join(", ")) }
        })
    }
}

/// A config value that cannot be used, named by its key.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("config key `{key}`: {reason}")]
pub struct ConfigError {
    /// The offending key, dotted.
    pub key: &'static str,
    /// Why it cannot be used.
    pub reason: String,
}

impl TrainConfig {
    /// The runtime settings this config trains with: what every policy it writes records and
    /// what the node and `eval` then run that policy with.
    pub fn runtime_settings(&self) -> RuntimeSettings {
        RuntimeSettings { trajectory: self.sim.trajectory, limits: self.limits, camera: self.sim.camera }
    }

    /// A preset.
    pub fn preset(preset: Preset) -> Self {
        match preset {
            Preset::Paper => Self {
                seed: 1,
                ppo: PpoConfig::default(),
                network: NetworkShape::PAPER,
                sim: training_sim(SimConfig::default()),
                limits: training_limits(&SimConfig::default()),
                init_policy: None,
                imitation: None,
                dagger: None,
            },
            Preset::QuickPpo => Self {
                seed: 1,
                ppo: PpoConfig {
                    batch_size: 256,
                    buffer_size: 4096,
                    time_horizon: 64,
                    max_updates: 150,
                    patience: 150,
                    beta: 1e-3,
                    // One ratio from the summed log-probabilities: the knots' draws are
                    // correlated, and per-dimension ratios treat them as independent
                    // (docs/ppo-alone.md).
                    ratio: crate::loss::RatioMode::Joint,
                    noise_correlation: 0.9,
                    // Exploration as held plans: the same σ on every knot (0.37, 1.7 m of
                    // lateral target), smooth across knots and correlated in time, quieter
                    // speeds. The outputs are targets the runtime approaches within the limits
                    // (the lane-targets frame), so the cage keeps every sampled plan
                    // (`bench exploration`: 1.00).
                    knot_noise_length: 6.0,
                    lateral_noise_growth: 0.0,
                    initial_log_std: Some(-1.0),
                    initial_speed_log_std: Some(-3.0),
                    // The simulator's reward charges what the cage changed (its intervention
                    // term), the corridor rule included.
                    corridor_penalty: 0.0,
                    ..PpoConfig::default()
                },
                network: NetworkShape {
                    downsample: 2,
                    actor_hidden: [64, 64],
                    critic_hidden: [64, 64],
                    // The car's speed, acceleration, yaw rate and steering: a plan's speeds
                    // must start at the car's own, which the image does not show.
                    ego_inputs: 4,
                    ..NetworkShape::PAPER
                },
                sim: training_sim(SimConfig {
                    max_episode_steps: 600,
                    trajectory: egodrive_shared::TrajectoryConfig {
                        lateral_frame: egodrive_shared::LateralFrame::LANE_TARGETS,
                        ..Default::default()
                    },
                    ..SimConfig::default()
                }),
                limits: training_limits(&SimConfig::default()),
                init_policy: None,
                imitation: None,
                dagger: None,
            },
            Preset::Quick => {
                // DAgger, then PPO held near the fit (docs/lap-target.md, "DAgger in the quick
                // preset"): the fit's lane changes need sub-metre precision, which the
                // from-scratch log σ (−1.6, metres of lateral noise) and learning rate undo
                // within a few updates, and its critic starts untrained.
                let mut c = Self::preset(Preset::QuickPpo);
                // The expert labels ego-frame knots (`BaselineDriver::plan_with_action`).
                c.sim.trajectory = egodrive_shared::TrajectoryConfig::ego_frame();
                c.ppo.corridor_penalty = 0.1;
                c.network.ego_inputs = 4;
                c.network.plans = 3;
                c.sim.obstacle_supersampling = 2;
                // A lap (1,228 m) takes about 1,600 decisions at the expert's 6.5 m/s: episodes
                // this long let `eval` count laps on the preset's own config.
                c.sim.max_episode_steps = 2000;
                c.dagger = Some(DaggerConfig::default());
                c.ppo = PpoConfig {
                    learning_rate: 1e-5,
                    initial_log_std: Some(-4.0),
                    critic_warmup_updates: 10,
                    anchor_weight: 10.0,
                    max_updates: 30,
                    ratio: PpoConfig::default().ratio,
                    knot_noise_length: 0.0,
                    lateral_noise_growth: 0.0,
                    initial_speed_log_std: None,
                    ..c.ppo
                };
                c
            }
            Preset::QuickTrial => {
                let mut c = Self::preset(Preset::QuickPpo);
                // The buffer holds the largest batch of the paper's range (2,560).
                (c.ppo.buffer_size, c.ppo.max_updates, c.ppo.patience) = (3072, 15, 15);
                c
            }
        }
    }

    /// Sets one hyperparameter by its study name (the paper's six: `batch_size`,
    /// `time_horizon`, `discount`, `learning_rate`, `num_epoch`, `beta`; also `gamma`,
    /// `lambda`, `epsilon`, `buffer_size`). Integers must be whole numbers.
    pub fn apply_hyperparameter(&mut self, name: &str, value: f64) -> Result<(), ConfigError> {
        let whole = |key: &'static str| {
            if value.fract() == 0.0 && value >= 0.0 && value < u32::MAX as f64 {
                Ok(value as usize)
            } else {
                Err(ConfigError { key, reason: format!("must be a whole number, got {value}") })
            }
        };
        let p = &mut self.ppo;
        match name {
            "batch_size" => p.batch_size = whole("ppo.batch_size")?,
            "buffer_size" => p.buffer_size = whole("ppo.buffer_size")?,
            "time_horizon" => p.time_horizon = whole("ppo.time_horizon")?,
            "num_epoch" => p.num_epoch = whole("ppo.num_epoch")?,
            "discount" | "gamma" => p.gamma = value as f32,
            "lambda" => p.lambda = value as f32,
            "learning_rate" => p.learning_rate = value,
            "beta" => p.beta = value,
            "epsilon" => p.epsilon = value,
            other => {
                return Err(ConfigError {
                    key: "hyperparameter",
                    reason: format!("the trainer has no hyperparameter {other:?}"),
                });
            }
        }
        Ok(())
    }

    /// Parses TOML.
    pub fn from_toml(text: &str) -> Result<Self, toml::de::Error> {
        toml::from_str(text)
    }

    /// Checks every value; the first bad key is named.
    pub fn check(&self) -> Result<(), ConfigError> {
        let p = &self.ppo;
        let bad = |key, reason: &str| Err(ConfigError { key, reason: reason.to_owned() });
        if p.batch_size == 0 {
            return bad("ppo.batch_size", "must be at least 1");
        }
        if p.buffer() < p.batch_size {
            return bad("ppo.buffer_size", "must hold at least one minibatch");
        }
        if p.time_horizon == 0 {
            return bad("ppo.time_horizon", "must be at least 1");
        }
        if !(p.gamma > 0.0 && p.gamma <= 1.0) {
            return bad("ppo.gamma", "must be in (0, 1]");
        }
        if !(p.lambda >= 0.0 && p.lambda <= 1.0) {
            return bad("ppo.lambda", "must be in [0, 1]");
        }
        if !(p.lateral_noise_growth >= 0.0 && p.lateral_noise_growth <= 10.0) {
            return bad("ppo.lateral_noise_growth", "must be in [0, 10]");
        }
        if p.initial_speed_log_std.is_some_and(|l| !(-20.0..=2.0).contains(&l)) {
            return bad("ppo.initial_speed_log_std", "must be in [-20, 2]");
        }
        let expert_labels = self.dagger.is_some() || self.imitation.is_some();
        if expert_labels && self.sim.trajectory.lateral_frame != egodrive_shared::LateralFrame::EGO {
            return bad(
                "sim.trajectory.lateral_frame",
                "must be \"ego\" with [dagger] or [imitation]: the scripted expert labels ego-frame knots",
            );
        }
        if p.num_epoch == 0 {
            return bad("ppo.num_epoch", "must be at least 1");
        }
        if !(p.learning_rate > 0.0 && p.learning_rate.is_finite()) {
            return bad("ppo.learning_rate", "must be positive and finite");
        }
        if !(p.beta >= 0.0 && p.beta.is_finite()) {
            return bad("ppo.beta", "must be non-negative and finite");
        }
        if !(p.epsilon > 0.0 && p.epsilon < 1.0) {
            return bad("ppo.epsilon", "must be in (0, 1)");
        }
        if p.max_updates == 0 {
            return bad("ppo.max_updates", "must be at least 1");
        }
        if p.objective_episodes == 0 {
            return bad("ppo.objective_episodes", "must be at least 1");
        }
        if !(p.adam_epsilon > 0.0) {
            return bad("ppo.adam_epsilon", "must be positive");
        }
        if !(p.noise_correlation >= 0.0 && p.noise_correlation < 1.0) {
            return bad("ppo.noise_correlation", "must be in [0, 1)");
        }
        if !(p.knot_noise_length >= 0.0 && p.knot_noise_length <= 100.0) {
            return bad("ppo.knot_noise_length", "must be in [0, 100] knots");
        }
        if !(p.corridor_penalty >= 0.0 && p.corridor_penalty.is_finite()) {
            return bad("ppo.corridor_penalty", "must be non-negative and finite");
        }
        if !(p.anchor_weight >= 0.0 && p.anchor_weight.is_finite()) {
            return bad("ppo.anchor_weight", "must be non-negative and finite");
        }
        if !(p.choice_correlation >= 0.0 && p.choice_correlation < 1.0) {
            return bad("ppo.choice_correlation", "must be in [0, 1)");
        }
        if p.plan_choice == PlanChoice::Sampled && self.network.plans < 2 {
            return bad("ppo.plan_choice", "\"sampled\" draws among plans; it needs network.plans = 3");
        }
        if p.learner_shards == 0 || p.learner_shards > p.batch_size {
            return bad("ppo.learner_shards", "must be between 1 and ppo.batch_size");
        }
        if let Some(l) = p.initial_log_std
            && !(crate::model::LOG_STD_RANGE.0..=crate::model::LOG_STD_RANGE.1).contains(&l)
        {
            return bad("ppo.initial_log_std", "must be within the clamp range of log σ, [-20, 2]");
        }
        if let Some(Err((key, reason))) = self.imitation.as_ref().map(|i| i.check()) {
            return bad(key, reason);
        }
        if let Some(d) = &self.dagger {
            if let Err((key, reason)) = d.check() {
                return bad(key, reason);
            }
            if self.init_policy.is_some() {
                return bad("dagger", "a run starts from init_policy or from a DAgger fit, not both");
            }
        }
        match self.network.validate() {
            Err(ShapeError::EgoInputs(n)) => {
                let reason = format!(
                    "at most {MAX_EGO_INPUTS} (speed, acceleration, yaw rate, steering, in that order); got {n}"
                );
                return Err(ConfigError { key: "network.ego_inputs", reason });
            }
            Err(ShapeError::Plans(n)) => {
                return Err(ConfigError { key: "network.plans", reason: format!("must be 1 to {MAX_PLANS}; got {n}") });
            }
            Err(e) => return Err(ConfigError { key: "network", reason: format!("{e:?}") }),
            Ok(()) => {}
        }
        if !matches!(self.network.plans, 1 | 3) {
            // Three plans start as keep, change left, change right (`model::LANE_CHANGE`);
            // for another count there is no such start.
            return bad("network.plans", "PPO trains networks of one plan or three (keep, change left, change right)");
        }
        if let Err(e) = self.sim.validate() {
            return Err(ConfigError { key: "sim", reason: e.to_string() });
        }
        if !self.limits.is_valid() {
            return bad("limits", "every limit must be positive and finite");
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn presets_are_valid_and_the_buffer_defaults_to_twenty_batches() {
        for p in [Preset::Quick, Preset::QuickPpo, Preset::QuickTrial, Preset::Paper] {
            TrainConfig::preset(p).check().unwrap();
        }
        assert_eq!(TrainConfig::preset(Preset::Paper).ppo.buffer(), 20 * 512);
    }

    #[test]
    fn a_bad_key_is_named() {
        let mut c = TrainConfig::preset(Preset::QuickPpo);
        c.ppo.gamma = 1.5;
        assert_eq!(c.check().unwrap_err().key, "ppo.gamma");
        let mut c = TrainConfig::preset(Preset::QuickPpo);
        c.ppo.knot_noise_length = f32::NAN;
        assert_eq!(c.check().unwrap_err().key, "ppo.knot_noise_length");
        let mut c = TrainConfig::preset(Preset::QuickPpo);
        c.ppo.corridor_penalty = -0.1;
        assert_eq!(c.check().unwrap_err().key, "ppo.corridor_penalty");
        let mut c = TrainConfig::preset(Preset::QuickPpo);
        c.ppo.anchor_weight = f32::INFINITY;
        assert_eq!(c.check().unwrap_err().key, "ppo.anchor_weight");
        // PPO trains networks of one plan or three; a count the runtime cannot run is its
        // own reason.
        for (plans, why) in [(2, "one plan or three"), (7, "1 to 3")] {
            let mut c = TrainConfig::preset(Preset::QuickPpo);
            c.network.plans = plans;
            let e = c.check().unwrap_err();
            assert_eq!(e.key, "network.plans");
            assert!(e.reason.contains(why), "{}", e.reason);
        }
        let mut c = TrainConfig::preset(Preset::QuickPpo);
        c.ppo.plan_choice = PlanChoice::Sampled;
        let e = c.check().unwrap_err();
        assert_eq!(e.key, "ppo.plan_choice");
        assert!(e.reason.contains("network.plans = 3"), "{}", e.reason);
        c.network.plans = 3;
        assert!(c.check().is_ok());
        c.ppo.choice_correlation = 1.0;
        assert_eq!(c.check().unwrap_err().key, "ppo.choice_correlation");
        let mut c = TrainConfig::preset(Preset::QuickPpo);
        c.network.plans = 3;
        assert!(c.check().is_ok());
        // The quick preset's DAgger stage: its keys are checked, and it is where PPO starts,
        // so a policy to start from as well is refused.
        let mut c = TrainConfig::preset(Preset::Quick);
        c.dagger.as_mut().unwrap().passes = 0;
        assert_eq!(c.check().unwrap_err().key, "dagger.passes");
        let mut c = TrainConfig::preset(Preset::Quick);
        c.init_policy = Some("policies/three-plan-30m.policy".into());
        assert_eq!(c.check().unwrap_err().key, "dagger");
        let e = TrainConfig::from_toml("[ppo]\nbatchsize = 3\n").unwrap_err();
        assert!(e.to_string().contains("batchsize"), "{e}");
    }

    #[test]
    fn study_names_map_onto_the_config() {
        let mut c = TrainConfig::preset(Preset::Paper);
        for (k, v) in [
            ("batch_size", 1024.0),
            ("time_horizon", 300.0),
            ("discount", 0.95),
            ("learning_rate", 1e-4),
            ("num_epoch", 5.0),
            ("beta", 1e-3),
        ] {
            c.apply_hyperparameter(k, v).unwrap();
        }
        assert_eq!((c.ppo.batch_size, c.ppo.time_horizon, c.ppo.num_epoch, c.ppo.buffer()), (1024, 300, 5, 20 * 1024));
        assert_eq!((c.ppo.gamma, c.ppo.learning_rate, c.ppo.beta), (0.95, 1e-4, 1e-3));
        assert_eq!(c.apply_hyperparameter("batch_size", 10.5).unwrap_err().key, "ppo.batch_size");
        assert!(c.apply_hyperparameter("dropout", 0.1).is_err());
    }

    #[test]
    fn toml_round_trips() {
        for p in [Preset::Quick, Preset::QuickPpo, Preset::Paper] {
            let c = TrainConfig::preset(p);
            let text = toml::to_string(&c).unwrap();
            assert_eq!(TrainConfig::from_toml(&text).unwrap(), c);
        }
        // A config file without a `[dagger]` section is PPO alone, as before the section existed.
        assert_eq!(TrainConfig::from_toml("seed = 3\n").unwrap().dagger, None);
    }

    #[test]
    fn only_the_quick_preset_fits_by_dagger_first() {
        let quick = TrainConfig::preset(Preset::Quick);
        assert!(quick.dagger.is_some());
        assert_eq!((quick.network.plans, quick.network.ego_inputs), (3, 4));
        assert!(quick.ppo.anchor_weight > 0.0, "PPO is held near the fit");
        assert_eq!(quick.sim.trajectory.lateral_frame, egodrive_shared::LateralFrame::EGO, "the expert's frame");
        // PPO alone: one plan of lane-relative knots; the quick network also reads the car's
        // own state, the paper's the image only.
        for (p, ego) in [(Preset::QuickPpo, 4), (Preset::QuickTrial, 4), (Preset::Paper, 0)] {
            let c = TrainConfig::preset(p);
            assert_eq!((c.dagger, c.network.plans, c.network.ego_inputs), (None, 1, ego), "{p:?}");
            assert!(c.sim.trajectory.lateral_frame.is_lane_relative(), "{p:?}");
        }
    }

    #[test]
    fn an_expert_in_the_lane_frame_is_refused_by_key() {
        let mut c = TrainConfig::preset(Preset::Quick);
        c.sim.trajectory = egodrive_shared::TrajectoryConfig::default();
        let e = c.check().unwrap_err();
        assert_eq!(e.key, "sim.trajectory.lateral_frame");
    }
}
