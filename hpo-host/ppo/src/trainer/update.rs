//! One update of the network on a collected buffer: the plan choices found, the schedules'
//! values, `num_epoch` passes of shuffled minibatches, and the update's row of metrics.

use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use super::collect::Collected;
use crate::buffer::{Experience, Step};
use crate::config::{PpoConfig, TrainConfig};
use crate::error::TrainError;
use crate::learner::{Learner, Minibatch, StepSettings};
use crate::metrics::UpdateMetrics;
use crate::schedule::LinearSchedule;
use crate::value_norm::{ValueNorm, explained_variance};

/// For each of `steps` with a choice draw and no choice found yet: the plan the runtime picked
/// with it and that plan's log-probability, from the scores of the network that acted (the
/// learner's, before the update), by the runtime's own rule
/// (`egodrive_runtime::policy::drawn_plan`). The trainer passes the update's buffer and the
/// steps still in open segments, which the next update's buffer takes after the network has
/// changed: each step's choice is found with the network that made it.
pub(crate) fn choose_plans<'a>(
    learner: &Learner,
    steps: impl Iterator<Item = &'a mut Step>,
    side: usize,
    chunk: usize,
    plans: usize,
) -> Result<(), TrainError> {
    let mut todo: Vec<&mut Step> = steps.filter(|st| st.choice.is_some() && st.chosen.is_none()).collect();
    let mut other = 0usize;
    for part in todo.chunks_mut(chunk.max(1)) {
        let mut batch = Minibatch::with_capacity(part.len(), side);
        for st in part.iter() {
            batch.push(&st.input, &st.action, &st.log_prob, 0.0, 0.0, st.value);
            batch.push_ego(&st.ego);
        }
        let scores = learner.scores(&batch)?;
        for (st, row) in part.iter_mut().zip(scores.chunks(plans.max(1))) {
            st.chosen = st.choice.map(|u| choice_of(row, u));
            if st.chosen.is_some_and(|(plan, _)| plan != egodrive_runtime::policy::best_plan(row) as usize) {
                other += 1;
            }
        }
    }
    log::info!("plan choice: {other} of {} decisions drew a plan other than the best-scoring one", todo.len());
    Ok(())
}

/// The plan a choice draw `u` picks under `scores`, by the runtime's rule
/// (`egodrive_runtime::policy::drawn_plan`), and its log-probability under softmax(`scores`).
pub fn choice_of(scores: &[f32], u: f32) -> (usize, f32) {
    let plan = egodrive_runtime::policy::drawn_plan(scores, u) as usize;
    let top = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let log_total = scores.iter().map(|s| f64::from(s - top).exp()).sum::<f64>().ln();
    let log_prob = f64::from(scores.get(plan).copied().unwrap_or(top) - top) - log_total;
    (plan, log_prob as f32)
}

/// The imitation term's weight at `update`: 0 without imitation and during the critic
/// warm-up, whose updates train the critic alone; the decay counts from the first update
/// after it.
pub(crate) fn imitation_weight(cfg: &TrainConfig, update: usize) -> f32 {
    let warmup = cfg.ppo.critic_warmup_updates;
    match &cfg.imitation {
        Some(i) if update >= warmup => i.weight_at(update - warmup),
        _ => 0.0,
    }
}

/// The run's linear decays: learning rate → ~0, β → 1e-5, ε → 0.1 (DESIGN §6).
pub(crate) struct Schedules {
    lr: LinearSchedule,
    beta: LinearSchedule,
    eps: LinearSchedule,
}

impl Schedules {
    pub(crate) fn new(p: &PpoConfig) -> Self {
        let total = p.max_updates as u64;
        Self {
            lr: LinearSchedule { start: p.learning_rate, end: 1e-10, steps: total },
            beta: LinearSchedule { start: p.beta, end: 1e-5, steps: total },
            eps: LinearSchedule { start: p.epsilon, end: 0.1, steps: total },
        }
    }

    /// The learner's settings at `update`.
    pub(crate) fn settings(&self, cfg: &TrainConfig, update: usize) -> StepSettings {
        let p = &cfg.ppo;
        StepSettings {
            learning_rate: self.lr.at(update as u64),
            epsilon: self.eps.at(update as u64) as f32,
            beta: self.beta.at(update as u64) as f32,
            ratio: p.ratio,
            critic_only: update < p.critic_warmup_updates,
            imitation_weight: imitation_weight(cfg, update),
        }
    }
}

/// The update's losses averaged over its minibatches: policy, value, entropy, approximate
/// KL, clip fraction, imitation.
pub(crate) type Losses = [f32; 6];

/// The value statistics of an update: those the buffer's values were collected under, and
/// those its targets are learned under (`acting` with the buffer's targets folded in).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Norms {
    pub acting: ValueNorm,
    pub learning: ValueNorm,
}

/// `num_epoch` passes of shuffled minibatches of `batch` over `buffer`; a final minibatch
/// smaller than half a batch is dropped. Targets and old values enter the loss normalised
/// ([`crate::value_norm`]).
pub(crate) fn epochs(
    learner: &mut Learner,
    buffer: &[Experience],
    settings: StepSettings,
    cfg: &TrainConfig,
    rng: &mut ChaCha8Rng,
    norms: Norms,
) -> Result<Losses, TrainError> {
    let p = &cfg.ppo;
    let side = cfg.network.input_side();
    // Each sample's ratio is that of the plan the runtime drove (`model::driven_plan`).
    let several_plans = cfg.network.plans > 1;
    let mut idx: Vec<usize> = (0..buffer.len()).collect();
    let mut sums = [0.0f32; 6];
    let mut batches = 0.0f32;
    for _ in 0..p.num_epoch {
        idx.shuffle(rng);
        for chunk in idx.chunks(p.batch_size) {
            if chunk.len() < p.batch_size.div_ceil(2) {
                continue;
            }
            let mut minibatch = Minibatch::with_capacity(chunk.len(), side);
            for e in chunk.iter().filter_map(|&k| buffer.get(k)) {
                let st = &e.step;
                let (target, old) = (norms.learning.normalize(e.target), norms.acting.normalize(st.value));
                minibatch.push(&st.input, &st.action, &st.log_prob, e.advantage, target, old);
                minibatch.push_ego(&st.ego);
                if several_plans {
                    minibatch.push_driven(&st.mean);
                }
                if let Some((plan, log_prob)) = st.chosen {
                    minibatch.push_chosen(plan, log_prob);
                }
                if let Some(a) = &st.expert_action {
                    minibatch.push_expert_action(a);
                }
            }
            let loss = learner.step(&minibatch, settings)?;
            let parts = [loss.policy, loss.value, loss.entropy, loss.approx_kl, loss.clip_fraction, loss.imitation];
            for (s, v) in sums.iter_mut().zip(parts) {
                *s += v;
            }
            batches += 1.0;
        }
    }
    Ok(sums.map(|s| s / batches.max(1.0)))
}

/// What an update learned: its losses and the value statistics its critic now uses.
pub(crate) struct Learned<'a> {
    pub losses: &'a Losses,
    pub values: &'a ValueNorm,
}

/// The update's row of metrics (its objective is filled in by the loop, which pools
/// episodes across updates).
pub(crate) fn metrics_row(
    update: usize,
    env_steps: u64,
    batch: &Collected,
    learned: Learned<'_>,
    schedules: &Schedules,
    settings: StepSettings,
    started: std::time::Instant,
) -> UpdateMetrics {
    let norm = learned.values;
    let [pl, vl, ent, kl, cf, il] = *learned.losses;
    let returns = &batch.returns;
    let mean = |v: &[f32]| if v.is_empty() { f32::NAN } else { v.iter().sum::<f32>() / v.len() as f32 };
    let mr = mean(returns);
    let sr = if returns.len() > 1 {
        (returns.iter().map(|r| (r - mr).powi(2)).sum::<f32>() / returns.len() as f32).sqrt()
    } else {
        0.0
    };
    UpdateMetrics {
        update,
        env_steps,
        episodes: returns.len(),
        mean_return: mr,
        std_return: sr,
        max_return: returns.iter().copied().fold(f32::NEG_INFINITY, f32::max),
        mean_length: mean(&batch.lengths),
        policy_loss: pl,
        value_loss: vl,
        entropy: ent,
        approx_kl: kl,
        clip_fraction: cf,
        learning_rate: settings.learning_rate,
        beta: schedules.beta.at(update as u64),
        epsilon: schedules.eps.at(update as u64),
        reject_rate: batch.rejects as f32 / batch.decisions.max(1) as f32,
        intervention_rate: batch.interventions as f32 / batch.decisions.max(1) as f32,
        steps_per_second: batch.buffer.len() as f32 / started.elapsed().as_secs_f32(),
        imitation_loss: il,
        imitation_weight: settings.imitation_weight,
        objective: f32::NAN,
        explained_variance: explained_variance(
            &batch.buffer.iter().map(|e| e.step.value).collect::<Vec<_>>(),
            &batch.buffer.iter().map(|e| e.target).collect::<Vec<_>>(),
        ),
        mean_distance: mean(&batch.distances),
        mean_laps: mean(&batch.laps),
        collision_rate: batch.collisions as f32 / returns.len().max(1) as f32,
        off_road_rate: batch.off_roads as f32 / returns.len().max(1) as f32,
        value_mean: norm.moments().0 as f32,
        value_std: norm.moments().1 as f32,
    }
}
