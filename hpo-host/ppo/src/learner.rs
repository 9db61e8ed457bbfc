//! One PPO minibatch step (forward, loss, backward, Adam), data-parallel over shards.
//!
//! burn's flex backend runs each operation on one thread, and the shapes of this network are
//! too small for its gemm to gain from splitting one product (measured: slower with rayon).
//! So the minibatch is split into a fixed number of shards instead: each shard runs forward,
//! loss and backward on its own thread, on a fork of the model with its own autodiff graph,
//! and its loss is weighted by its share of the minibatch, so the summed gradients are the
//! gradient of the whole minibatch's loss. The gradients are summed in shard order, so a run
//! is reproducible for a given shard count whatever the machine; different shard counts agree
//! to float rounding (tested).

use std::ops::Range;

use burn::module::Module;
use burn::optim::{AdamConfig, GradientsAccumulator, GradientsParams, ModuleOptimizer};
use burn::prelude::*;
use burn::tensor::TensorData;
use egodrive_shared::dims::ACTION_DIM;

use burn::tensor::activation::log_softmax;
use rayon::prelude::*;

use crate::loss::{ChoiceTerms, RatioMode, Targets, imitation_loss, ppo_loss, value_only_loss};
use crate::model::{ActorCritic, nearest_plan, plan_knots};

/// One minibatch's samples, as flat row-major host buffers.
#[derive(Debug, Clone, Default)]
pub struct Minibatch {
    /// Network inputs as bytes, `[len, 3, side, side]` (CHW per sample); scaled to [0, 1]
    /// only into each shard's tensor, so the f32 images are written once.
    images: Vec<u8>,
    /// Raw (unclamped) actions taken, `[len, 12]`.
    actions: Vec<f32>,
    /// Per-dimension log-probabilities when acting, `[len, 12]`.
    old_log_prob: Vec<f32>,
    /// Normalised advantages, `[len]`.
    advantages: Vec<f32>,
    /// Value targets (λ-returns), `[len]`.
    returns: Vec<f32>,
    /// Values when acting, `[len]`.
    old_values: Vec<f32>,
    /// The expert's actions, `[len, 12]`, when every sample has one (imitation).
    expert_actions: Vec<f32>,
    /// Ego inputs, `[len, ego_inputs]`, for a network that takes them.
    ego: Vec<f32>,
    /// The knots of the plan the runtime drove, `[len, 12]`, for a network of several plans
    /// ([`driven_plan`](crate::model::driven_plan)).
    driven: Vec<f32>,
    /// The plan each sample's choice draw picked, `[len]`, and its log-probability when
    /// acting, for `ppo.plan_choice = "sampled"`.
    chosen: Vec<i64>,
    chosen_log_prob: Vec<f32>,
}

/// A minibatch whose images or ego inputs do not match the learner's network input.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("a minibatch of {samples} samples holds {values} {input} values; the network takes {per_sample} per sample")]
pub struct ShapeError {
    /// Samples in the minibatch.
    pub samples: usize,
    /// Which input: `image` or `ego`.
    pub input: &'static str,
    /// Values of that input it holds.
    pub values: usize,
    /// Values per sample the network takes (3 × side² image values; `ego_inputs`).
    pub per_sample: usize,
}

impl Minibatch {
    /// An empty minibatch with room for `samples` samples of `3 × side²` input bytes.
    pub fn with_capacity(samples: usize, side: usize) -> Self {
        Self {
            images: Vec::with_capacity(samples * 3 * side * side),
            actions: Vec::with_capacity(samples * ACTION_DIM),
            old_log_prob: Vec::with_capacity(samples * ACTION_DIM),
            advantages: Vec::with_capacity(samples),
            returns: Vec::with_capacity(samples),
            old_values: Vec::with_capacity(samples),
            expert_actions: Vec::new(),
            ego: Vec::new(),
            driven: Vec::new(),
            chosen: Vec::new(),
            chosen_log_prob: Vec::new(),
        }
    }

    /// Appends one sample: its network input bytes (scaled to [0, 1] for the network), the raw action
    /// and its per-dimension log-probabilities, the normalised advantage, the value target and
    /// the value when acting.
    pub fn push(
        &mut self,
        input: &[u8],
        action: &[f32; ACTION_DIM],
        log_prob: &[f32; ACTION_DIM],
        advantage: f32,
        target: f32,
        value: f32,
    ) {
        self.images.extend_from_slice(input);
        self.actions.extend(action);
        self.old_log_prob.extend(log_prob);
        self.advantages.push(advantage);
        self.returns.push(target);
        self.old_values.push(value);
    }

    /// Appends the expert's action for the sample pushed last. The imitation term is formed
    /// only when every sample has one.
    pub fn push_expert_action(&mut self, action: &[f32; ACTION_DIM]) {
        self.expert_actions.extend(action);
    }

    /// Appends the ego inputs of the sample pushed last (the first `ego_inputs` values of
    /// `EgoState::features`), for a network that takes them.
    pub fn push_ego(&mut self, ego: &[f32]) {
        self.ego.extend_from_slice(ego);
    }

    /// Appends the knots of the plan the runtime drove for the sample pushed last (the
    /// command's `policy.mean`), for a network of several plans: the surrogate's ratio is
    /// that plan's. Ignored unless every sample has them.
    pub fn push_driven(&mut self, knots: &[f32; ACTION_DIM]) {
        self.driven.extend(knots);
    }

    /// Appends the plan the choice draw picked for the sample pushed last and its
    /// log-probability when acting (`ppo.plan_choice = "sampled"`): the choice is then an
    /// action in the surrogate. Ignored unless every sample has one.
    pub fn push_chosen(&mut self, plan: usize, log_prob: f32) {
        self.chosen.push(plan as i64);
        self.chosen_log_prob.push(log_prob);
    }

    /// Samples in the minibatch.
    pub fn len(&self) -> usize {
        self.advantages.len()
    }

    /// Whether the minibatch holds no sample.
    pub fn is_empty(&self) -> bool {
        self.advantages.is_empty()
    }

    /// The images of samples `rows` (scaled to [0, 1]) and their targets as tensors.
    #[allow(clippy::type_complexity)]
    fn shard(
        &self,
        rows: Range<usize>,
        side: usize,
        device: &Device,
    ) -> (
        Tensor<4>,
        Option<Tensor<2>>,
        Targets,
        Option<Tensor<2>>,
        Option<Tensor<2>>,
        Option<(Tensor<2, Int>, Tensor<2>)>,
    ) {
        let b = rows.len();
        let px = 3 * side * side;
        let pixels: Vec<f32> = self.images[rows.start * px..rows.end * px].iter().map(|v| *v as f32 / 255.0).collect();
        let images = Tensor::from_data(TensorData::new(pixels, [b, 3, side, side]), device);
        let slice = |v: &[f32], width: usize| v[rows.start * width..rows.end * width].to_vec();
        let t = Targets {
            actions: Tensor::from_data(TensorData::new(slice(&self.actions, ACTION_DIM), [b, ACTION_DIM]), device),
            old_log_prob: Tensor::from_data(
                TensorData::new(slice(&self.old_log_prob, ACTION_DIM), [b, ACTION_DIM]),
                device,
            ),
            advantages: Tensor::from_data(TensorData::new(slice(&self.advantages, 1), [b]), device),
            returns: Tensor::from_data(TensorData::new(slice(&self.returns, 1), [b]), device),
            old_values: Tensor::from_data(TensorData::new(slice(&self.old_values, 1), [b]), device),
        };
        let expert = (self.expert_actions.len() == self.len() * ACTION_DIM).then(|| {
            Tensor::from_data(TensorData::new(slice(&self.expert_actions, ACTION_DIM), [b, ACTION_DIM]), device)
        });
        let width = self.ego.len() / self.len().max(1);
        let ego = crate::model::ego_tensor(&slice(&self.ego, width), b, device);
        let driven = (self.driven.len() == self.len() * ACTION_DIM)
            .then(|| Tensor::from_data(TensorData::new(slice(&self.driven, ACTION_DIM), [b, ACTION_DIM]), device));
        let chosen = (self.chosen.len() == self.len()).then(|| {
            let plan = self.chosen[rows.clone()].to_vec();
            let old = self.chosen_log_prob[rows.clone()].to_vec();
            (
                Tensor::from_data(TensorData::new(plan, [b, 1]), device),
                Tensor::from_data(TensorData::new(old, [b, 1]), device),
            )
        });
        (images, ego, t, expert, driven, chosen)
    }
}

/// The loss of one minibatch step, by part (means over the minibatch).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct StepLoss {
    /// Clipped surrogate loss.
    pub policy: f32,
    /// Clipped value loss.
    pub value: f32,
    /// Entropy of the Gaussian policy (summed over dimensions).
    pub entropy: f32,
    /// Approximate KL(old‖new).
    pub approx_kl: f32,
    /// Share of ratios outside [1 − ε, 1 + ε].
    pub clip_fraction: f32,
    /// The imitation term before its weight ([`imitation_loss`]); 0 without expert actions.
    pub imitation: f32,
}

/// The schedules' values in force for a step.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StepSettings {
    /// Adam learning rate.
    pub learning_rate: f64,
    /// Clip range ε.
    pub epsilon: f32,
    /// Entropy coefficient β.
    pub beta: f32,
    /// How the probability ratio is formed.
    pub ratio: RatioMode,
    /// Train the critic's own layers only, on [`value_only_loss`]: the shared encoder, the
    /// actor and log σ keep their weights (the critic warm-up).
    pub critic_only: bool,
    /// Weight of the imitation term ([`imitation_loss`]) in the loss; it is formed only when
    /// this is positive and the minibatch carries expert actions, and never in critic-only
    /// steps.
    pub imitation_weight: f32,
}

/// The actor-critic and its Adam state.
pub struct Learner {
    model: ActorCritic,
    optim: ModuleOptimizer,
    shards: usize,
    side: usize,
    device: Device,
    anchor: Option<(ActorCritic, f32)>,
}

impl Learner {
    /// A learner for `model` (on an autodiff `device`), with Adam's `adam_epsilon`, splitting
    /// each minibatch into `shards` (at least 1) shards of consecutive samples.
    pub fn new(model: ActorCritic, adam_epsilon: f32, shards: usize, side: usize, device: &Device) -> Self {
        let optim = AdamConfig::new().with_epsilon(adam_epsilon).init();
        Self { model, optim, shards: shards.max(1), side, device: device.clone(), anchor: None }
    }

    /// The same learner with a penalty of `weight` on the policy's distance from `anchor`'s
    /// (`ppo.anchor_weight`): ½·((μ − μ₀)/σ)² of each sample's plan driven, averaged over
    /// samples and dimensions, σ detached: the KL divergence from the anchor's Gaussian to
    /// the policy's at equal σ, per dimension. A weight of 0 or less adds nothing.
    pub fn with_anchor(mut self, anchor: &ActorCritic, weight: f32) -> Self {
        self.anchor = (weight > 0.0).then(|| (anchor.valid(), weight));
        self
    }

    /// The current model.
    pub fn model(&self) -> &ActorCritic {
        &self.model
    }

    /// Every plan's score for each sample of `batch` under the current model, `[len][plans]`
    /// flat, computed without an autodiff graph: before an update, the scores of the network
    /// that acted, from which the trainer finds the plan each choice draw picked and its
    /// probability (`ppo.plan_choice = "sampled"`).
    pub fn scores(&self, batch: &Minibatch) -> Result<Vec<f32>, ShapeError> {
        self.check_shape(batch)?;
        if batch.is_empty() {
            return Ok(vec![]);
        }
        let (images, ego, ..) = batch.shard(0..batch.len(), self.side, &self.device);
        let plans = self.model.plans();
        let head = self.model.valid().forward(images.inner(), ego.map(Tensor::inner)).head;
        let b = batch.len();
        let scores = head.slice([0..b, plans * ACTION_DIM..plans * (ACTION_DIM + 1)]);
        Ok(scores.into_data().try_to_vec::<f32>().unwrap_or_default())
    }

    fn check_shape(&self, batch: &Minibatch) -> Result<(), ShapeError> {
        let n = batch.len();
        let per_sample = 3 * self.side * self.side;
        if batch.images.len() != n * per_sample {
            return Err(ShapeError { samples: n, input: "image", values: batch.images.len(), per_sample });
        }
        let ego_inputs = self.model.ego_inputs();
        if batch.ego.len() != n * ego_inputs {
            return Err(ShapeError { samples: n, input: "ego", values: batch.ego.len(), per_sample: ego_inputs });
        }
        Ok(())
    }

    /// One Adam step on the gradient of `batch`'s loss; returns the loss by part. An empty
    /// minibatch changes nothing.
    pub fn step(&mut self, batch: &Minibatch, s: StepSettings) -> Result<StepLoss, ShapeError> {
        let (grads, loss) = self.gradients(batch, s)?;
        if !batch.is_empty() {
            let model = self.model.clone();
            self.model = self.optim.step(s.learning_rate, model, grads);
        }
        Ok(loss)
    }

    /// The gradient of `batch`'s loss with respect to every parameter of the current model,
    /// summed over the shards in shard order, and the loss by part.
    pub fn gradients(&self, batch: &Minibatch, s: StepSettings) -> Result<(GradientsParams, StepLoss), ShapeError> {
        let n = batch.len();
        self.check_shape(batch)?;
        if n == 0 {
            return Ok((GradientsParams::new(), StepLoss::default()));
        }
        let ranges = shard_ranges(n, self.shards);
        let (side, device, anchor) = (self.side, &self.device, self.anchor.as_ref());
        let shard = |model: ActorCritic, rows: Range<usize>| -> (GradientsParams, StepLoss) {
            let weight = rows.len() as f32 / n as f32;
            // Its own autodiff graph, so shards do not contend for one graph's lock.
            let model = model.fork(device);
            let b = rows.len();
            let (images, ego, t, expert, driven, chosen) = batch.shard(rows, side, device);
            // On the inner backend: a constant to the loss, and no autodiff graph to keep. Not
            // in critic-only steps, whose loss has no policy term.
            let anchored = anchor
                .filter(|_| !s.critic_only)
                .map(|(a, w)| (a.forward(images.clone().inner(), ego.clone().map(Tensor::inner)), *w));
            let mut out = model.forward(images, ego);
            let plans = model.plans();
            let index = driven.map(|d| nearest_plan(out.head.clone(), plans, d));
            if let Some(index) = &index {
                out.mean = plan_knots(out.head.clone(), plans, index.clone());
            }
            let anchor_term = anchored.map(|(a, w)| {
                let anchor_mean = match &index {
                    Some(index) => plan_knots(a.head, plans, index.clone().inner()),
                    None => a.mean,
                };
                let std = out.log_std.clone().detach().exp().unsqueeze_dim::<2>(0);
                ((out.mean.clone() - anchor_mean) / std).square().mean().mul_scalar(0.5 * w)
            });
            let choice = chosen.filter(|_| plans > 1).map(|(plan, old_log_prob)| {
                let scores = out.head.clone().slice([0..b, plans * ACTION_DIM..plans * (ACTION_DIM + 1)]);
                let log_p = log_softmax(scores, 1);
                let entropy = (log_p.clone().exp() * log_p.clone()).sum_dim(1).mean().neg();
                ChoiceTerms { log_prob: log_p.gather(1, plan), old_log_prob, entropy }
            });
            let imitate = expert.filter(|_| s.imitation_weight > 0.0 && !s.critic_only);
            let bc = imitate.map(|e| imitation_loss(out.mean.clone(), out.log_std.clone(), e));
            let mut loss = if s.critic_only {
                value_only_loss(out, t)
            } else {
                ppo_loss(out, t, s.epsilon, s.beta, s.ratio, choice)
            };
            if let Some(term) = anchor_term {
                loss.total = loss.total + term;
            }
            let mut imitation = 0.0;
            if let Some(bc) = bc {
                imitation = bc.clone().detach().into_scalar::<f32>();
                loss.total = loss.total + bc.mul_scalar(s.imitation_weight);
            }
            // Weighted by its share: the shards' gradients sum to the whole minibatch's.
            let mut all = loss.total.mul_scalar(weight).backward();
            let grads = if s.critic_only {
                // Parameters without a gradient are left alone by Adam, its moments included.
                GradientsParams::from_params(&mut all, &model, &model.critic_parameters())
            } else {
                GradientsParams::from_grads(all, &model)
            };
            let parts = StepLoss {
                policy: loss.policy * weight,
                value: loss.value * weight,
                entropy: loss.entropy * weight,
                approx_kl: loss.approx_kl * weight,
                clip_fraction: loss.clip_fraction * weight,
                imitation: imitation * weight,
            };
            (grads, parts)
        };
        let results: Vec<(GradientsParams, StepLoss)> = match ranges.as_slice() {
            [] => vec![],
            [only] => vec![shard(self.model.clone(), only.clone())],
            // On rayon's pool, whose threads persist: with a thread spawned for each step the
            // quick network's two-shard step took 4.7 ms at the median against 3.6 on the pool
            // (README, "Throughput now"). `collect` keeps the shard order.
            many => many.par_iter().map(|r| shard(self.model.clone(), r.clone())).collect(),
        };
        let mut sum = GradientsAccumulator::<ActorCritic>::new();
        let mut loss = StepLoss::default();
        for (grads, parts) in results {
            sum.accumulate(&self.model, grads);
            loss.policy += parts.policy;
            loss.value += parts.value;
            loss.entropy += parts.entropy;
            loss.approx_kl += parts.approx_kl;
            loss.clip_fraction += parts.clip_fraction;
            loss.imitation += parts.imitation;
        }
        Ok((sum.grads(), loss))
    }
}

/// `n` samples split into at most `shards` consecutive, non-empty ranges of near-equal size.
fn shard_ranges(n: usize, shards: usize) -> Vec<Range<usize>> {
    let k = shards.clamp(1, n.max(1));
    (0..k).map(|i| (i * n / k)..((i + 1) * n / k)).filter(|r| !r.is_empty()).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shards_cover_the_minibatch_once_in_order() {
        for (n, k) in [(256, 2), (255, 2), (10, 3), (3, 8), (1, 1), (7, 1)] {
            let r = shard_ranges(n, k);
            assert_eq!(r.first().map(|r| r.start), Some(0));
            assert_eq!(r.last().map(|r| r.end), Some(n));
            assert!(r.windows(2).all(|w| w[0].end == w[1].start));
            assert!(r.iter().all(|r| !r.is_empty()));
            assert!(r.len() <= k);
            let (min, max) = (r.iter().map(|r| r.len()).min(), r.iter().map(|r| r.len()).max());
            assert!(max.unwrap_or(0) - min.unwrap_or(0) <= 1, "{n} in {k}: {r:?}");
        }
    }
}
