//! Throughput probes: the PPO update alone (samples/s through forward, loss, backward and
//! Adam on one minibatch) and whole training runs (environment steps/s, updates included).
//! `bench/ppo_update.py` measures the same update in PyTorch for comparison.

use burn::prelude::*;
use egodrive_shared::NetworkShape;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use crate::config::TrainConfig;
use crate::error::TrainError;
use crate::learner::{Learner, Minibatch, StepSettings};
use crate::loss::RatioMode;
use crate::model::ActorCritic;
use crate::run::train;

/// PPO update throughput.
#[derive(Debug, Clone, Serialize)]
pub struct UpdateThroughput {
    /// Input side after downsampling, px.
    pub input_side: usize,
    /// Width of each hidden layer of the heads.
    pub hidden: u16,
    /// Minibatch size.
    pub batch: usize,
    /// Data-parallel shards of each minibatch (threads).
    pub shards: usize,
    /// Timed minibatch updates (after warm-up).
    pub iterations: usize,
    /// Samples per second through a full update step.
    pub samples_per_second: f64,
    /// Mean time of one minibatch update, ms.
    pub ms_per_minibatch: f64,
    /// Median time of one minibatch update, ms: on a shared machine, where stolen time makes
    /// some updates slow, the figure to compare.
    pub median_ms: f64,
    /// Fastest minibatch update, ms.
    pub min_ms: f64,
}

/// Median and minimum of `times` (ms); `(NaN, NaN)` when there are none.
pub fn median_and_min(times: &[f64]) -> (f64, f64) {
    let mut sorted: Vec<f64> = times.iter().copied().filter(|t| !t.is_nan()).collect();
    sorted.sort_by(f64::total_cmp);
    let n = sorted.len();
    match (sorted.first(), n) {
        (None, _) => (f64::NAN, f64::NAN),
        (Some(&min), n) if n % 2 == 1 => (sorted[n / 2], min),
        (Some(&min), n) => ((sorted[n / 2 - 1] + sorted[n / 2]) / 2.0, min),
    }
}

/// Times `iterations` minibatch updates of `batch` random samples for `shape`, each split into
/// `shards` data-parallel shards (two warm-up updates first).
pub fn update_throughput(
    shape: &NetworkShape,
    batch: usize,
    shards: usize,
    iterations: usize,
    seed: u64,
) -> UpdateThroughput {
    let device = Device::flex().autodiff();
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let side = shape.input_side();
    let mut learner = Learner::new(ActorCritic::init(shape, seed, &device), 1e-8, shards, side, &device);
    let mut minibatch = Minibatch::with_capacity(batch, side);
    for _ in 0..batch {
        let input: Vec<u8> = (0..3 * side * side).map(|_| rng.random_range(0u8..=255)).collect();
        let mut draw = || -> f32 { rng.random_range(-1.0..1.0) };
        let (action, log_prob) = (std::array::from_fn(|_| draw()), std::array::from_fn(|_| draw()));
        minibatch.push(&input, &action, &log_prob, draw(), draw(), draw());
        let ego: Vec<f32> = (0..shape.ego_inputs).map(|_| draw()).collect();
        minibatch.push_ego(&ego);
    }
    let settings = StepSettings {
        learning_rate: 3e-4,
        epsilon: 0.2,
        beta: 1e-3,
        ratio: RatioMode::PerDimension,
        critic_only: false,
        imitation_weight: 0.0,
    };
    let mut step = || {
        // The minibatch was built for this learner's input side.
        let _ = learner.step(&minibatch, settings);
    };
    for _ in 0..2 {
        step();
    }
    let mut times = Vec::with_capacity(iterations);
    let started = std::time::Instant::now();
    for _ in 0..iterations {
        let t = std::time::Instant::now();
        step();
        times.push(t.elapsed().as_secs_f64() * 1e3);
    }
    let secs = started.elapsed().as_secs_f64();
    let (median_ms, min_ms) = median_and_min(&times);
    UpdateThroughput {
        input_side: side,
        hidden: shape.actor_hidden[0],
        batch,
        shards,
        iterations,
        samples_per_second: (batch * iterations) as f64 / secs,
        ms_per_minibatch: secs * 1e3 / iterations as f64,
        median_ms,
        min_ms,
    }
}

/// End-to-end training throughput.
#[derive(Debug, Clone, Serialize)]
pub struct TrainingThroughput {
    /// Input side after downsampling, px.
    pub input_side: usize,
    /// Width of each hidden layer of the heads.
    pub hidden: u16,
    /// Updates run.
    pub updates: usize,
    /// Environment steps taken.
    pub env_steps: u64,
    /// Environment steps per second of wall time, rollouts and updates included.
    pub env_steps_per_second: f64,
}

/// Trains `cfg` for `updates` updates and reports environment steps per second.
pub fn training_throughput(cfg: &TrainConfig, updates: usize) -> Result<TrainingThroughput, TrainError> {
    let mut cfg = cfg.clone();
    // PPO's updates are timed, not a DAgger stage before them.
    cfg.dagger = None;
    cfg.ppo.max_updates = updates;
    cfg.ppo.patience = usize::MAX;
    let started = std::time::Instant::now();
    let report = train(&cfg, |_| {})?;
    let secs = started.elapsed().as_secs_f64();
    let env_steps = report.metrics.last().map_or(0, |m| m.env_steps);
    Ok(TrainingThroughput {
        input_side: cfg.network.input_side(),
        hidden: cfg.network.actor_hidden[0],
        updates: report.metrics.len(),
        env_steps,
        env_steps_per_second: env_steps as f64 / secs,
    })
}

#[cfg(test)]
mod tests {
    use super::median_and_min;

    #[test]
    fn median_and_min_of_odd_even_and_empty_samples() {
        assert_eq!(median_and_min(&[9.0, 1.0, 4.0]), (4.0, 1.0));
        // A stolen-time outlier moves the mean, not the median.
        assert_eq!(median_and_min(&[10.0, 12.0, 11.0, 200.0]), (11.5, 10.0));
        let (median, min) = median_and_min(&[]);
        assert!(median.is_nan() && min.is_nan());
    }
}

/// How much of the plans PPO explores with the cage keeps ([`exploration_kept`]).
#[derive(Debug, Clone, Serialize)]
pub struct ExplorationKept {
    /// Decisions sampled (agents × steps).
    pub decisions: usize,
    /// The exploration noise's log σ at the start of the run.
    pub log_std: f32,
    /// Mean share of each sampled plan the cage's limit repair kept (1 untouched, 0 its core
    /// or the minimum-risk manoeuvre).
    pub mean_kept: f32,
    /// Share of decisions whose plan kept at least 80 %.
    pub kept_80: f32,
    /// Share of decisions the limit repair changed at all.
    pub repaired: f32,
    /// Share of decisions that ended in the minimum-risk manoeuvre.
    pub minimum_risk: f32,
    /// Share of decisions in which each cage rule acted, by rule name.
    pub safety_rules: std::collections::BTreeMap<String, f32>,
}

/// Drives `cfg`'s simulator for `steps` decisions with the network a run of `cfg` starts from,
/// sampled with the run's exploration noise at the start (its log σ, its correlations), and
/// measures how much of each sampled plan the cage's limit repair keeps (issue #48: a plan the
/// cage erases teaches nothing).
pub fn exploration_kept(cfg: &TrainConfig, steps: usize) -> Result<ExplorationKept, TrainError> {
    use egodrive_runtime::{Mode, Runtime};
    use egodrive_shared::weights::AlignedBytes;
    use egodrive_shared::{Command, SafetyRule};

    let device = Device::flex().autodiff();
    let (model, _) = crate::trainer::start::models(cfg, None, None, &device)?;
    let out = crate::model::f32_values(model.log_std.val().into_data());
    let log_std = out.iter().sum::<f32>() / out.len().max(1) as f32;
    let bytes = model.to_weight_file(&cfg.network, &Default::default())?;
    let weights = AlignedBytes::from_slice(&bytes);
    let rt_cfg = cfg.runtime_settings();
    let mut rt = Runtime::new(&weights, rt_cfg).map_err(TrainError::Runtime)?;
    let mut env = egodrive_sim::VecEnv::new(cfg.sim.clone())?;
    env.reset(cfg.seed);
    let p = &cfg.ppo;
    let mut noise = crate::exploration::ExplorationNoise::new(env.len(), p.noise_correlation)
        .with_knot_correlation(p.knot_noise_length);
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    let (mut kept, mut at_80, mut repaired, mut mrm, mut n) = (0.0f64, 0usize, 0usize, 0usize, 0usize);
    let mut rules = [0usize; SafetyRule::ALL.len()];
    for _ in 0..steps {
        let eps = noise.next(&mut rng).to_vec();
        let mut cmds = Vec::with_capacity(env.len());
        for (i, obs) in env.observations().iter().enumerate() {
            let mut cmd = Command::default();
            rt.step(obs, Mode::Sampled(eps[i]), obs.header.timestamp_ns, &mut cmd);
            let s = &cmd.safety;
            let share = if s.flags.contains(SafetyRule::MinimumRiskManeuver) { 0.0 } else { s.blend };
            kept += f64::from(share);
            at_80 += usize::from(share >= 0.8);
            repaired += usize::from(share < 1.0);
            mrm += usize::from(s.flags.contains(SafetyRule::MinimumRiskManeuver));
            for (count, rule) in rules.iter_mut().zip(SafetyRule::ALL) {
                *count += usize::from(s.flags.contains(rule));
            }
            n += 1;
            cmds.push(cmd);
        }
        for (i, st) in env.step(&cmds)?.iter().enumerate() {
            if st.done() {
                noise.restart(i);
            }
        }
    }
    let share = |c: usize| c as f32 / n.max(1) as f32;
    Ok(ExplorationKept {
        decisions: n,
        log_std,
        mean_kept: (kept / n.max(1) as f64) as f32,
        kept_80: share(at_80),
        repaired: share(repaired),
        minimum_risk: share(mrm),
        safety_rules: SafetyRule::ALL.iter().zip(rules).map(|(r, c)| (format!("{r:?}"), share(c))).collect(),
    })
}
