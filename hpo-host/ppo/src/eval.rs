//! Held-out evaluation of a trained policy: the deterministic policy (the mean action)
//! through the runtime, on seeds training never used.

use std::collections::BTreeMap;

use egodrive_shared::SafetyRule;
use egodrive_shared::weights::AlignedBytes;
use egodrive_sim::eval::{EvalSummary, evaluate};
use egodrive_sim::{PolicyDriver, VecEnv};
use serde::Serialize;

use crate::config::TrainConfig;
use crate::error::TrainError;

/// First held-out seed. Training resets the simulator once, from the run's seed (a small
/// number), and never again, so evaluation seeds from here on are never trained on.
pub const HELD_OUT_SEED_BASE: u64 = 1_000_000;

/// Takes the runtime settings `weights` records as what the policy was trained with
/// (trajectory scaling and frame, safety limits, camera) into `cfg`, so the policy is
/// evaluated with its own runtime whatever config it is evaluated under. Returns which of
/// `cfg`'s settings differed (`"trajectory"`, `"limits"`, `"camera"`), or `None` when the file
/// records none (weight format before version 4): then `cfg` is left as it is.
pub fn adopt_recorded_settings(cfg: &mut TrainConfig, weights: &[u8]) -> Result<Option<Vec<&'static str>>, TrainError> {
    let bytes = AlignedBytes::from_slice(weights);
    let file = egodrive_shared::WeightFile::parse(bytes.as_bytes())
        .map_err(|e| TrainError::Runtime(egodrive_runtime::LoadError::Weights(e)))?;
    let Some(recorded) = file.header().settings else { return Ok(None) };
    let own = cfg.runtime_settings();
    let mut differed = vec![];
    if own.trajectory != recorded.trajectory {
        differed.push("trajectory");
    }
    if own.limits != recorded.limits {
        differed.push("limits");
    }
    if own.camera != recorded.camera {
        differed.push("camera");
    }
    cfg.sim.trajectory = recorded.trajectory;
    cfg.sim.camera = recorded.camera;
    cfg.limits = recorded.limits;
    Ok(Some(differed))
}

/// The `n` held-out seeds `eval` uses.
pub fn held_out_seeds(n: usize) -> Vec<u64> {
    (0..n as u64).map(|k| HELD_OUT_SEED_BASE + k).collect()
}

/// What the deterministic policy did on held-out seeds (one episode per agent and seed).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct PolicyEvaluation {
    /// Seeds evaluated.
    pub seeds: Vec<u64>,
    /// Episodes recorded.
    pub episodes: usize,
    /// Mean episode return.
    pub mean_return: f32,
    /// Standard deviation of the episode return.
    pub std_return: f32,
    /// Mean full laps completed per episode.
    pub mean_laps: f32,
    /// Mean distance driven along the track per episode, m (a lap of the default track is
    /// 1,228 m).
    pub mean_distance: f32,
    /// Share of episodes that completed at least one lap without collision or off-road.
    pub lap_completion_rate: f32,
    /// Share of episodes that ended in a collision.
    pub collision_rate: f32,
    /// Share of episodes that ended off the road.
    pub off_road_rate: f32,
    /// Share of episodes that ended standing still (stalled).
    pub stall_rate: f32,
    /// Share of decisions whose trajectory the controller rejected.
    pub reject_rate: f32,
    /// Mean disturbance rating D ∈ [0, 10] (comfort; 0 is best).
    pub mean_disturbance: f32,
    /// Mean episode length, decisions.
    pub mean_length: f32,
    /// Share of decisions in which the safety cage intervened: any rule but the routine clamp
    /// of the action into range (the training metrics' `intervention_rate`).
    pub intervention_rate: f32,
    /// Share of decisions in which each cage rule acted, by rule name (`Obstacle`: the cage
    /// braked for obstacle pixels on the path; all zero for the scripted drivers, which
    /// bypass the cage).
    pub safety_rules: BTreeMap<String, f32>,
}

impl PolicyEvaluation {
    /// Summarises `summary`.
    pub fn from_summary(seeds: &[u64], summary: &EvalSummary) -> Self {
        let e = &summary.episodes;
        let n = e.len().max(1) as f32;
        let mean = |f: &dyn Fn(&egodrive_sim::eval::EpisodeRecord) -> f32| e.iter().map(f).sum::<f32>() / n;
        let mr = summary.mean_return();
        Self {
            seeds: seeds.to_vec(),
            episodes: e.len(),
            mean_return: mr,
            std_return: mean(&|r| (r.total_return - mr).powi(2)).sqrt(),
            mean_laps: mean(&|r| r.laps as f32),
            mean_distance: summary.mean_distance(),
            lap_completion_rate: summary.lap_completion_rate(),
            collision_rate: summary.collision_rate(),
            off_road_rate: summary.off_road_rate(),
            stall_rate: summary.stall_rate(),
            reject_rate: summary.rejection_rate(),
            mean_disturbance: mean(&|r| r.mean_disturbance),
            mean_length: mean(&|r| r.steps as f32),
            intervention_rate: summary.intervention_rate(),
            safety_rules: SafetyRule::ALL.iter().map(|&rule| (format!("{rule:?}"), summary.rule_rate(rule))).collect(),
        }
    }
}

/// Evaluates the weight file `weights` under `cfg`'s simulator and safety limits (the ones it
/// was trained with) on `seeds`.
pub fn evaluate_policy(weights: &[u8], cfg: &TrainConfig, seeds: &[u64]) -> Result<PolicyEvaluation, TrainError> {
    let bytes = AlignedBytes::from_slice(weights);
    let mut env = VecEnv::new(cfg.sim.clone())?;
    let mut driver = PolicyDriver::with_limits(&bytes, &env, cfg.limits).map_err(TrainError::Runtime)?;
    let summary = evaluate(&mut env, &mut driver, seeds)?;
    Ok(PolicyEvaluation::from_summary(seeds, &summary))
}

/// The scripted baseline driver (and, for scale, the random driver) under `cfg`'s simulator
/// on `seeds`: the yardsticks a learned policy is judged against ([`evaluate_driver`] has
/// the standing car and the random driver through the cage too).
pub fn evaluate_reference(cfg: &TrainConfig, seeds: &[u64], random: bool) -> Result<PolicyEvaluation, TrainError> {
    evaluate_driver(cfg, seeds, if random { Reference::Random } else { Reference::Baseline })
}

/// Which reference driver [`evaluate_driver`] runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reference {
    /// The scripted baseline (privileged ground truth; bypasses the cage).
    Baseline,
    /// A car that brakes at the start and never moves again, through the policy's cage.
    Standing,
    /// Uniform random actions through the policy's cage (as a policy's actions are executed).
    CagedRandom,
    /// Uniform random actions expanded without the cage (the older, harsher scale).
    Random,
    /// The scripted baseline's lane and speed choice acting through the 12 outputs and the
    /// policy's cage ([`egodrive_sim::drivers::ReferenceAction::Scripted`]): what the action
    /// space can express.
    CagedScripted,
}

/// `reference` under `cfg`'s simulator and safety limits on `seeds`.
pub fn evaluate_driver(cfg: &TrainConfig, seeds: &[u64], reference: Reference) -> Result<PolicyEvaluation, TrainError> {
    use egodrive_sim::drivers::{CagedDriver, ReferenceAction};
    let mut env = VecEnv::new(cfg.sim.clone())?;
    let seed = seeds.first().copied().unwrap_or(0);
    let summary = match reference {
        Reference::Baseline => evaluate(
            &mut env,
            &mut egodrive_sim::BaselineDriver::new(egodrive_sim::drivers::BaselineConfig::default()),
            seeds,
        )?,
        Reference::Standing => {
            let mut d = CagedDriver::new(ReferenceAction::Standing, &env, cfg.limits);
            evaluate(&mut env, &mut d, seeds)?
        }
        Reference::CagedRandom => {
            let mut d = CagedDriver::new(ReferenceAction::Random { seed }, &env, cfg.limits);
            evaluate(&mut env, &mut d, seeds)?
        }
        Reference::Random => evaluate(&mut env, &mut egodrive_sim::RandomDriver::new(seed), seeds)?,
        Reference::CagedScripted => {
            let mut d = CagedDriver::new(ReferenceAction::Scripted, &env, cfg.limits);
            evaluate(&mut env, &mut d, seeds)?
        }
    };
    Ok(PolicyEvaluation::from_summary(seeds, &summary))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Preset;
    use crate::model::ActorCritic;
    use burn::prelude::*;
    use egodrive_shared::weights::PolicyMetadata;
    use egodrive_shared::{LateralFrame, TrajectoryConfig};

    /// `eval` runs a policy with the settings its file records, not the config's.
    #[test]
    fn recorded_settings_replace_the_configs() {
        let trained = TrainConfig::preset(Preset::QuickPpo);
        let mut settings = trained.runtime_settings();
        settings.trajectory = TrajectoryConfig::ego_frame();
        settings.limits.max_jerk = 3.0;
        let model = ActorCritic::init(&trained.network, 1, &Device::flex().autodiff()).valid();
        let meta = PolicyMetadata { settings: Some(settings), ..PolicyMetadata::default() };
        let weights = model.to_weight_file(&trained.network, &meta).unwrap();
        let mut cfg = TrainConfig::preset(Preset::QuickPpo);
        assert_eq!(cfg.sim.trajectory.lateral_frame, LateralFrame::LANE_TARGETS);
        let differed = adopt_recorded_settings(&mut cfg, &weights).unwrap();
        assert_eq!(differed, Some(vec!["trajectory", "limits"]));
        assert_eq!(cfg.runtime_settings(), settings);
        // A file that records none leaves the config as it is.
        let bare = model.to_weight_file(&trained.network, &PolicyMetadata::default()).unwrap();
        let mut cfg = TrainConfig::preset(Preset::QuickPpo);
        assert_eq!(adopt_recorded_settings(&mut cfg, &bare).unwrap(), None);
        assert_eq!(cfg.runtime_settings(), trained.runtime_settings());
    }
}
