//! The PPO loss with ML-Agents semantics: per-dimension ratio (or joint, a switch),
//! clipped surrogate, clipped value loss, entropy bonus.

use burn::prelude::*;

use crate::model::ActorCriticOutput;

/// ½·ln(2π).
const HALF_LN_TAU: f32 = 0.918_938_5;

/// How the probability ratio is formed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum RatioMode {
    /// One ratio per action dimension, each clipped (ML-Agents).
    PerDimension,
    /// One ratio from the summed log-probabilities (CleanRL, SB3).
    Joint,
}

/// A minibatch's learning targets.
pub struct Targets {
    /// Raw (unclamped) actions taken, `[batch, 12]`.
    pub actions: Tensor<2>,
    /// Per-dimension log-probabilities when acting, `[batch, 12]`.
    pub old_log_prob: Tensor<2>,
    /// Normalised advantages, `[batch]`.
    pub advantages: Tensor<1>,
    /// Value targets (λ-returns), `[batch]`.
    pub returns: Tensor<1>,
    /// Values when acting, `[batch]`.
    pub old_values: Tensor<1>,
}

/// The plan choice as an action (`ppo.plan_choice = "sampled"`): the log-probability of the
/// plan each sample chose, now and when acting, `[batch, 1]`, and the choice's entropy
/// (mean over the batch).
pub struct ChoiceTerms {
    /// log P(chosen plan) under the current network.
    pub log_prob: Tensor<2>,
    /// log P(chosen plan) when acting.
    pub old_log_prob: Tensor<2>,
    /// −Σ P·log P over the plans, averaged over the batch.
    pub entropy: Tensor<1>,
}

/// The scalar loss and its parts (the parts detached, for metrics).
pub struct PpoLoss {
    /// L_π + ½·L_v − β·H, to differentiate.
    pub total: Tensor<1>,
    /// Clipped surrogate loss.
    pub policy: f32,
    /// Clipped value loss.
    pub value: f32,
    /// Entropy of the Gaussian policy (summed over dimensions).
    pub entropy: f32,
    /// Approximate KL(old‖new), mean over the batch.
    pub approx_kl: f32,
    /// Share of ratios outside [1 − ε, 1 + ε].
    pub clip_fraction: f32,
}

/// Per-dimension log-density of `actions` under N(mean, exp(log_std)²), `[batch, 12]`.
pub fn log_prob(actions: Tensor<2>, mean: Tensor<2>, log_std: Tensor<1>) -> Tensor<2> {
    let log_std = log_std.unsqueeze_dim::<2>(0);
    let z = (actions - mean) / log_std.clone().exp();
    z.square().mul_scalar(-0.5) - log_std - HALF_LN_TAU
}

/// The critic's loss alone, unclipped: ½·(returns − v)², for the critic warm-up
/// (`ppo.critic_warmup_updates`). The PPO value loss lets v move at most ε past the value it
/// had when acting, per update, which a critic far from its targets (a fine-tuned actor's
/// untrained critic) would need a hundred updates to cross. The policy metrics are zero.
pub fn value_only_loss(out: ActorCriticOutput, t: Targets) -> PpoLoss {
    let value = (t.returns - out.value).square().mean();
    let entropy = (out.log_std + (HALF_LN_TAU + 0.5)).sum().detach().into_scalar::<f32>();
    PpoLoss {
        total: value.clone().mul_scalar(0.5),
        policy: 0.0,
        value: value.detach().into_scalar::<f32>(),
        entropy,
        approx_kl: 0.0,
        clip_fraction: 0.0,
    }
}

/// The behaviour-cloning term of [`imitation`](crate::imitation): the Gaussian negative
/// log-likelihood of the expert's actions under the policy, in the mean only (σ detached, so
/// imitation does not shrink exploration), ½·((a* − μ)/σ)², averaged over samples and
/// dimensions as the per-dimension surrogate is. Dividing by σ² keeps its gradient in the
/// surrogate's units whatever log σ is; a plain squared error would vanish beside the
/// surrogate at log σ = −3.
pub fn imitation_loss(mean: Tensor<2>, log_std: Tensor<1>, expert: Tensor<2>) -> Tensor<1> {
    let std = log_std.detach().exp().unsqueeze_dim::<2>(0);
    ((expert - mean) / std).square().mean().mul_scalar(0.5)
}

/// The PPO loss for one minibatch. With `choice`, the plan choice's log-ratio is one more
/// column beside the knots' (ML-Agents concatenates a hybrid action's discrete and
/// continuous log-probabilities the same way) and its entropy adds to the bonus.
pub fn ppo_loss(
    out: ActorCriticOutput,
    t: Targets,
    epsilon: f32,
    beta: f32,
    mode: RatioMode,
    choice: Option<ChoiceTerms>,
) -> PpoLoss {
    let logp = log_prob(t.actions, out.mean, out.log_std.clone());
    let mut log_ratio = logp - t.old_log_prob;
    let mut choice_entropy = None;
    if let Some(c) = choice {
        log_ratio = Tensor::cat(vec![log_ratio, c.log_prob - c.old_log_prob], 1);
        choice_entropy = Some(c.entropy);
    }
    let adv = t.advantages.unsqueeze_dim::<2>(1);
    let (ratio, adv) = match mode {
        RatioMode::PerDimension => (log_ratio.clone().exp(), adv),
        RatioMode::Joint => (log_ratio.clone().sum_dim(1).exp(), adv),
    };
    let surr1 = ratio.clone() * adv.clone();
    let surr2 = ratio.clone().clamp(1.0 - epsilon, 1.0 + epsilon) * adv;
    let policy = surr1.min_pair(surr2).mean().neg();

    let v = out.value;
    let v_clipped = t.old_values.clone() + (v.clone() - t.old_values).clamp(-epsilon, epsilon);
    let value = (t.returns.clone() - v).square().max_pair((t.returns - v_clipped).square()).mean();

    // Gaussian entropy per dimension: ½·ln(2πe) + log σ, summed over dimensions.
    let mut entropy = (out.log_std + (HALF_LN_TAU + 0.5)).sum();
    if let Some(h) = choice_entropy {
        entropy = entropy + h;
    }
    let total = policy.clone() + value.clone().mul_scalar(0.5) - entropy.clone().mul_scalar(beta);

    // The metrics need no gradient: on detached tensors they stay out of the autodiff graph.
    let scalar = |x: Tensor<1>| x.into_scalar::<f32>();
    let approx_kl = scalar(log_ratio.detach().sum_dim(1).neg().mean());
    let clipped = (ratio.detach() - 1.0).abs().greater_elem(epsilon).float();
    let clip_fraction = scalar(clipped.mean());
    PpoLoss {
        total,
        policy: scalar(policy.detach()),
        value: scalar(value.detach()),
        entropy: scalar(entropy.detach()),
        approx_kl,
        clip_fraction,
    }
}
