//! The PPO loop: rollouts through the runtime, segments, updates, schedules, early stop.
//!
//! Choices the paper leaves open, as made here (ML-Agents defaults unless noted):
//! - ratio per action dimension, each clipped (switch: `ppo.ratio = "joint"`);
//! - advantages normalised over the whole buffer before the epochs;
//! - no gradient clipping (ML-Agents has none);
//! - observations scaled to [0, 1] (byte / 255), nothing else;
//! - the sampled action is stored unclamped (the log-probability is of what was sampled);
//!   the runtime's safety cage clamps what is executed;
//! - a final minibatch smaller than half a batch is dropped;
//! - a network of three plans (`network.plans = 3`): the ratio is that of the plan the runtime
//!   drove, its best-scoring one or the one it swapped in around an obstacle, found as the plan
//!   nearest the knots the command carries (`model::driven_plan`). By default the runtime
//!   drives the best-scoring plan, a choice with no probability, and the scores get no
//!   gradient, so a fresh network's keep plan stays first (`ActorCritic::with_manoeuvres`)
//!   and a fine-tuned one keeps the scores it was fitted with. With
//!   `ppo.plan_choice = "sampled"` the runtime draws the plan from softmax of the scores by
//!   the trainer's uniform draw (held from decision to decision, `ppo.choice_correlation`);
//!   before the update the trainer finds from the acting network's scores the plan each
//!   draw picked and its probability (`choose_plans`), and the learner adds that choice's
//!   ratio as a 13th column of the per-dimension surrogate and its entropy to the bonus, as
//!   ML-Agents does for a hybrid action. The knots' ratio stays that of the plan driven,
//!   which differs from the one drawn where the runtime swapped a blocked plan out (the
//!   swap is then part of the world the choice acted in).

//!
//! The loop itself is [`train_from`]: each update [`collect`]s a buffer of experience through
//! the runtime, then [`update`]s the network on it; [`start`] chooses the network the run
//! starts from. A `[dagger]` stage runs before, in [`crate::run`].

use burn::prelude::*;
use egodrive_runtime::Runtime;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::buffer::normalise_advantages;
use crate::config::TrainConfig;
use crate::error::TrainError;
use crate::learner::Learner;
use crate::metrics::{UpdateMetrics, recent_return};
use crate::model::ActorCritic;
use crate::rollout::Rollout;
use crate::value_norm::ValueNorm;

pub mod collect;
pub mod start;
pub mod update;

pub use start::needs_start_policy;
pub use update::choice_of;

/// What a run produced.
#[derive(Debug, Clone)]
pub struct TrainReport {
    /// One row per update.
    pub metrics: Vec<UpdateMetrics>,
    /// Best objective: the mean return of the most recent `ppo.objective_episodes` episodes
    /// (the study's objective: the paper's best mean episode return, pooled over updates).
    pub best_return: f32,
    /// The update that reached it.
    pub best_update: usize,
    /// The weight file of the policy that collected that update's episodes (the newest of
    /// the pooled ones).
    pub best_policy: Vec<u8>,
    /// The weight file after the last update.
    pub final_policy: Vec<u8>,
    /// Whether early stopping ended the run.
    pub stopped_early: bool,
}

/// Where a run stands after an update: enough to continue it after a kill.
///
/// A resumed run continues the update count, the schedules, the best-so-far and the early
/// stop from here, with the network's weights as they were. Two things restart: Adam's
/// moment estimates (they start from zero again, as at the first update) and the agents'
/// episodes (the simulator and the noise are re-seeded from the run's seed and this update).
/// So a resumed run is a valid continuation, not a bit-identical replay of an unbroken one.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    /// The next update to run.
    pub next_update: usize,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Updates since the best return last improved.
    pub since_best: usize,
    /// Best objective so far.
    pub best_return: f32,
    /// The update that reached it.
    pub best_update: usize,
    /// Every update's metrics so far.
    pub metrics: Vec<UpdateMetrics>,
    /// The current weights, in the runtime's weight-file format.
    pub weights: Vec<u8>,
    /// The best update's weights.
    pub best_policy: Vec<u8>,
    /// The value targets' statistics (`ppo.value_normalization`); absent in checkpoints
    /// written before they existed, which resume with fresh statistics.
    #[serde(default)]
    pub value_norm: Option<ValueNorm>,
}

/// The seed of the simulator and noise streams of a run resumed at `update`.
pub fn resume_seed(seed: u64, update: usize) -> u64 {
    // SplitMix64 finaliser: resumed streams are unrelated to the first one and to each other.
    let mut z = seed ^ (update as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The weight file of `model` after `update` updates, with the run's seed and settings.
fn export(cfg: &TrainConfig, model: &ActorCritic, update: usize) -> Result<Vec<u8>, TrainError> {
    let p = &cfg.ppo;
    Ok(model.valid().to_weight_file(
        &cfg.network,
        &PolicyMetadata {
            run_id: format!("ppo-seed-{}", cfg.seed),
            seed: cfg.seed,
            update: update as u32,
            hyperparameters: vec![
                ("batch_size".into(), p.batch_size as f64),
                ("buffer_size".into(), p.buffer() as f64),
                ("time_horizon".into(), p.time_horizon as f64),
                ("gamma".into(), p.gamma as f64),
                ("lambda".into(), p.lambda as f64),
                ("num_epoch".into(), p.num_epoch as f64),
                ("learning_rate".into(), p.learning_rate),
                ("beta".into(), p.beta),
                ("epsilon".into(), p.epsilon),
            ],
            settings: Some(cfg.runtime_settings()),
        },
    )?)
}

/// Trains a policy with `cfg` on the experience of `rollout` (in-process or over a
/// transport), from scratch or from `resume`; after each update `on_update` sees its metrics
/// and the checkpoint to persist. A config with a `[dagger]` stage starts its PPO from
/// `pretrained`, the weight file of that stage's fit ([`crate::dagger::pretrain`]; the run
/// folder keeps it, so a resumed run need not fit it again), which [`crate::run::train_with`]
/// fits first.
pub fn train_from(
    cfg: &TrainConfig,
    rollout: &mut dyn Rollout,
    resume: Option<Checkpoint>,
    pretrained: Option<&[u8]>,
    mut on_update: impl FnMut(&UpdateMetrics, &Checkpoint),
) -> Result<TrainReport, TrainError> {
    cfg.check()?;
    let device = Device::flex().autodiff();
    let start = resume.as_ref().map_or(0, |c| c.next_update);
    let stream_seed = if start == 0 { cfg.seed } else { resume_seed(cfg.seed, start) };
    let mut rng = ChaCha8Rng::seed_from_u64(stream_seed);
    let (model, anchor) = start::models(cfg, resume.as_ref(), pretrained, &device)?;
    rollout.reset(stream_seed)?;
    let rt_cfg = cfg.runtime_settings();
    let p = &cfg.ppo;
    let schedules = update::Schedules::new(p);
    let side = cfg.network.input_side();
    let mut report = TrainReport {
        metrics: vec![],
        best_return: f32::NEG_INFINITY,
        best_update: 0,
        best_policy: vec![],
        final_policy: vec![],
        stopped_early: false,
    };
    let mut env_steps = 0u64;
    let mut since_best = 0;
    let mut norm = ValueNorm::new(p.value_normalization);
    if let Some(n) = resume.as_ref().and_then(|c| c.value_norm) {
        norm = n;
    }
    if let Some(c) = resume {
        (report.metrics, report.best_return, report.best_update, report.best_policy) =
            (c.metrics, c.best_return, c.best_update, c.best_policy);
        (env_steps, since_best) = (c.env_steps, c.since_best);
    }
    let mut learner =
        Learner::new(model, p.adam_epsilon, p.learner_shards, side, &device).with_anchor(&anchor, p.anchor_weight);
    let mut policy_bytes = export(cfg, learner.model(), start)?;
    let mut collector = collect::Collector::new(cfg, rollout, stream_seed)?;
    for update in start..p.max_updates {
        let started = std::time::Instant::now();
        let weights = AlignedBytes::from_slice(&policy_bytes);
        let mut rt = Runtime::new(&weights, rt_cfg).map_err(TrainError::Runtime)?;
        rollout.load_policy(&policy_bytes)?;
        let mut batch = collector.collect(rollout, &mut rt, &mut rng, &mut env_steps, &norm)?;
        let acting = norm;
        norm.update(batch.buffer.iter().map(|e| e.target));
        normalise_advantages(&mut batch.buffer);
        if collector.samples_choice() {
            let steps = batch.buffer.iter_mut().map(|e| &mut e.step).chain(collector.open_steps_mut());
            update::choose_plans(&learner, steps, side, p.batch_size, cfg.network.plans as usize)?;
        }
        let settings = schedules.settings(cfg, update);
        let norms = update::Norms { acting, learning: norm };
        let losses = update::epochs(&mut learner, &batch.buffer, settings, cfg, &mut rng, norms)?;
        let learned = update::Learned { losses: &losses, values: &norm };
        report.metrics.push(update::metrics_row(update, env_steps, &batch, learned, &schedules, settings, started));
        let objective = recent_return(&report.metrics, p.objective_episodes);
        if let Some(last) = report.metrics.last_mut() {
            last.objective = objective;
        }
        log::info!(
            "update {update}: mean return {:.2} over {} episodes, objective {objective:.2}",
            report.metrics.last().map_or(f32::NAN, |m| m.mean_return),
            batch.returns.len()
        );
        if objective.is_finite() && objective > report.best_return {
            (report.best_return, report.best_update, report.best_policy) = (objective, update, policy_bytes);
            since_best = 0;
        } else {
            since_best += 1;
        }
        policy_bytes = export(cfg, learner.model(), update + 1)?;
        let checkpoint = Checkpoint {
            next_update: update + 1,
            env_steps,
            since_best,
            best_return: report.best_return,
            best_update: report.best_update,
            metrics: report.metrics.clone(),
            weights: policy_bytes.clone(),
            best_policy: report.best_policy.clone(),
            value_norm: Some(norm),
        };
        if let Some(last) = report.metrics.last() {
            on_update(last, &checkpoint);
        }
        if since_best >= p.patience {
            report.stopped_early = true;
            break;
        }
    }
    report.final_policy = policy_bytes;
    Ok(report)
}
