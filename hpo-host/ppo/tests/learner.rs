//! The data-parallel learner: a minibatch split into shards on their own threads must give
//! the gradient and the loss of the whole minibatch through burn's plain autodiff.

#[path = "../../../runtime/tests/support/mod.rs"]
mod support;

use burn::optim::{GradientsParams, SgdConfig};
use burn::prelude::*;
use burn::tensor::TensorData;
use egodrive_ppo::ActorCritic;
use egodrive_ppo::learner::{Learner, Minibatch, StepSettings};
use egodrive_ppo::loss::{RatioMode, Targets, ppo_loss};
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};
use egodrive_shared::{NetworkShape, WeightFile};

/// Deterministic values in (−1, 1).
fn noise(n: usize, k: f32) -> Vec<f32> {
    (0..n).map(|i| ((i as f32 * 0.37 + k).sin() * 43.7).fract()).collect()
}

#[test]
fn sharded_gradients_equal_the_whole_minibatchs_and_repeat_bit_for_bit() {
    let device = Device::flex().autodiff();
    let shape: NetworkShape = support::SMALL;
    let side = shape.input_side();
    let b = 10;
    let px = 3 * side * side;
    let bytes: Vec<u8> = noise(b * px, 0.3).iter().map(|v| (v.abs() * 255.0) as u8).collect();
    let (actions, logp) = (noise(b * 12, 1.0), noise(b * 12, 2.0));
    let (adv, ret, val) = (noise(b, 3.0), noise(b, 4.0), noise(b, 5.0));
    let mut batch = Minibatch::with_capacity(b, side);
    for i in 0..b {
        let a: [f32; 12] = actions[i * 12..(i + 1) * 12].try_into().unwrap();
        let l: [f32; 12] = logp[i * 12..(i + 1) * 12].try_into().unwrap();
        batch.push(&bytes[i * px..(i + 1) * px], &a, &l, adv[i], ret[i], val[i]);
    }
    let settings = StepSettings {
        learning_rate: 1e-3,
        epsilon: 0.2,
        beta: 1e-2,
        ratio: RatioMode::PerDimension,
        critic_only: false,
        imitation_weight: 0.0,
    };
    let model = ActorCritic::init(&shape, 11, &device);
    let export =
        |m: &ActorCritic| AlignedBytes::from_slice(&m.to_weight_file(&shape, &PolicyMetadata::default()).unwrap());
    // Plain SGD of learning rate 1 turns gradients into weight differences we can compare.
    let sgd = |grads: GradientsParams| export(&SgdConfig::new().init().step(1.0, model.clone(), grads));

    // The oracle: the whole minibatch through burn's autodiff in one graph.
    let images: Vec<f32> = bytes.iter().map(|v| *v as f32 / 255.0).collect();
    let t = Targets {
        actions: Tensor::from_data(TensorData::new(actions.clone(), [b, 12]), &device),
        old_log_prob: Tensor::from_data(TensorData::new(logp.clone(), [b, 12]), &device),
        advantages: Tensor::from_data(TensorData::new(adv.clone(), [b]), &device),
        returns: Tensor::from_data(TensorData::new(ret.clone(), [b]), &device),
        old_values: Tensor::from_data(TensorData::new(val.clone(), [b]), &device),
    };
    let x = Tensor::<4>::from_data(TensorData::new(images, [b, 3, side, side]), &device);
    let whole = ppo_loss(model.forward(x, None), t, settings.epsilon, settings.beta, settings.ratio, None);
    let whole_parts = [whole.policy, whole.value, whole.entropy, whole.approx_kl, whole.clip_fraction];
    let oracle = sgd(GradientsParams::from_grads(whole.total.backward(), &model));
    let before = export(&model);
    let (w0, wo) = (WeightFile::parse(&before).unwrap(), WeightFile::parse(&oracle).unwrap());

    for shards in [1, 2, 3, 4] {
        let learner = Learner::new(model.clone(), 1e-8, shards, side, &device);
        let (grads, loss) = learner.gradients(&batch, settings).unwrap();
        let parts = [loss.policy, loss.value, loss.entropy, loss.approx_kl, loss.clip_fraction];
        for (p, w) in parts.iter().zip(whole_parts) {
            assert!((p - w).abs() <= 1e-5 * w.abs().max(1.0), "{shards} shards: loss part {p} vs {w}");
        }
        let stepped = sgd(grads);
        let ws = WeightFile::parse(&stepped).unwrap();
        for kind in shape.tensors().map(|t| t.kind) {
            let grad = |w: &WeightFile<'_>| -> Vec<f32> {
                w0.tensor(kind).iter().zip(w.tensor(kind)).map(|(a, b)| a - b).collect()
            };
            let (gs, go) = (grad(&ws), grad(&wo));
            let scale = go.iter().fold(0.0f32, |m, g| m.max(g.abs()));
            let worst = gs.iter().zip(&go).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
            assert!(worst <= 1e-4 * scale.max(1e-6), "{shards} shards, {kind:?}: {worst:e} against {scale:e}");
        }
        // The same shard count again: the same bits (gradients summed in shard order).
        let (again, _) = learner.gradients(&batch, settings).unwrap();
        assert_eq!(sgd(again).as_bytes(), stepped.as_bytes(), "{shards} shards twice");
    }
}

#[test]
fn a_minibatch_of_the_wrong_input_size_is_refused_not_learned() {
    let device = Device::flex().autodiff();
    let shape: NetworkShape = support::SMALL;
    let side = shape.input_side();
    let mut learner = Learner::new(ActorCritic::init(&shape, 1, &device), 1e-8, 2, side, &device);
    let mut batch = Minibatch::with_capacity(2, side);
    for _ in 0..2 {
        batch.push(&vec![7u8; 3 * side * side - 1], &[0.0; 12], &[0.0; 12], 1.0, 1.0, 0.0);
    }
    let before = learner.model().to_weight_file(&shape, &PolicyMetadata::default()).unwrap();
    let settings = StepSettings {
        learning_rate: 1e-3,
        epsilon: 0.2,
        beta: 1e-2,
        ratio: RatioMode::Joint,
        critic_only: false,
        imitation_weight: 0.0,
    };
    let err = learner.step(&batch, settings).unwrap_err();
    assert_eq!(err.samples, 2);
    assert!(err.to_string().contains("image values"), "{err}");
    let after = learner.model().to_weight_file(&shape, &PolicyMetadata::default()).unwrap();
    assert_eq!(before, after, "a refused minibatch must leave the weights alone");
}

/// Adam steps on the quick preset's network with one shard and with two: rounding apart, the
/// same trajectory (so a shard count is a speed setting, not a change of algorithm).
#[test]
fn one_and_two_shards_follow_the_same_adam_trajectory_on_the_quick_network() {
    let device = Device::flex().autodiff();
    let shape =
        NetworkShape { ego_inputs: 0, ..egodrive_ppo::TrainConfig::preset(egodrive_ppo::Preset::QuickPpo).network };
    let side = shape.input_side();
    let (b, px) = (256, 3 * side * side);
    let bytes: Vec<u8> = noise(b * px, 0.3).iter().map(|v| (v.abs() * 255.0) as u8).collect();
    let (actions, logp) = (noise(b * 12, 1.0), noise(b * 12, 2.0));
    let (adv, ret, val) = (noise(b, 3.0), noise(b, 4.0), noise(b, 5.0));
    let mut batch = Minibatch::with_capacity(b, side);
    for i in 0..b {
        let a: [f32; 12] = std::array::from_fn(|j| actions[i * 12 + j]);
        // Old log-probs near the fresh policy's, so the ratios are not all clipped.
        let l: [f32; 12] = std::array::from_fn(|j| logp[i * 12 + j] - 2.0);
        batch.push(&bytes[i * px..(i + 1) * px], &a, &l, adv[i], ret[i], val[i]);
    }
    let settings = StepSettings {
        learning_rate: 3e-4,
        epsilon: 0.2,
        beta: 1e-2,
        ratio: RatioMode::PerDimension,
        critic_only: false,
        imitation_weight: 0.0,
    };
    let model = ActorCritic::init(&shape, 3, &device);
    let mut learners: Vec<Learner> = [1, 2].map(|k| Learner::new(model.clone(), 1e-8, k, side, &device)).into();
    let weights =
        |l: &Learner| AlignedBytes::from_slice(&l.model().to_weight_file(&shape, &PolicyMetadata::default()).unwrap());
    let start = weights(&learners[0]);
    for _ in 0..20 {
        for l in &mut learners {
            l.step(&batch, settings).unwrap();
        }
    }
    let (w1, w2) = (weights(&learners[0]), weights(&learners[1]));
    let (f0, f1, f2) =
        (WeightFile::parse(&start).unwrap(), WeightFile::parse(&w1).unwrap(), WeightFile::parse(&w2).unwrap());
    for kind in shape.tensors().map(|t| t.kind) {
        let moved = f0.tensor(kind).iter().zip(f1.tensor(kind)).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        let apart = f1.tensor(kind).iter().zip(f2.tensor(kind)).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        // Adam moves every tensor by about lr per step: 20 steps ≈ 6e-3.
        println!("{kind:?}: moved {moved:e}, one and two shards {apart:e} apart");
        assert!(moved > 1e-3, "{kind:?} moved only {moved:e}");
        assert!(apart <= 1e-5, "{kind:?}: one and two shards {apart:e} apart after 20 steps");
    }
}

/// The critic warm-up (`critic_only`), on two shards: the critic's own layers learn the
/// returns, and every other tensor (encoder, actor, log σ) keeps its exact bits.
#[test]
fn a_critic_only_step_trains_the_critic_and_leaves_encoder_and_actor_bit_for_bit() {
    use egodrive_shared::TensorKind::{CriticFc1Bias, CriticFc1Weight, CriticFc2Bias, CriticFc2Weight};
    use egodrive_shared::TensorKind::{CriticValueBias, CriticValueWeight};
    let device = Device::flex().autodiff();
    let shape =
        NetworkShape { ego_inputs: 0, ..egodrive_ppo::TrainConfig::preset(egodrive_ppo::Preset::QuickPpo).network };
    let side = shape.input_side();
    let (b, px) = (64, 3 * side * side);
    let bytes: Vec<u8> = noise(b * px, 0.3).iter().map(|v| (v.abs() * 255.0) as u8).collect();
    let (actions, logp, adv) = (noise(b * 12, 1.0), noise(b * 12, 2.0), noise(b, 3.0));
    let mut batch = Minibatch::with_capacity(b, side);
    for i in 0..b {
        let a: [f32; 12] = std::array::from_fn(|j| actions[i * 12 + j]);
        let l: [f32; 12] = std::array::from_fn(|j| logp[i * 12 + j]);
        // Returns far from the fresh critic's values (≈ 0), as a fine-tuned actor's are.
        batch.push(&bytes[i * px..(i + 1) * px], &a, &l, adv[i], 20.0 + 5.0 * adv[i], 0.0);
    }
    let settings = StepSettings {
        learning_rate: 1e-2,
        epsilon: 0.2,
        beta: 1e-2,
        ratio: RatioMode::PerDimension,
        critic_only: true,
        imitation_weight: 0.0,
    };
    let mut learner = Learner::new(ActorCritic::init(&shape, 5, &device), 1e-8, 2, side, &device);
    let weights =
        |l: &Learner| AlignedBytes::from_slice(&l.model().to_weight_file(&shape, &PolicyMetadata::default()).unwrap());
    let start = weights(&learner);
    let first = learner.step(&batch, settings).unwrap();
    let mut last = first;
    for _ in 0..30 {
        last = learner.step(&batch, settings).unwrap();
    }
    println!("value loss {} -> {}", first.value, last.value);
    assert!(last.value < 0.5 * first.value, "value loss {} -> {}", first.value, last.value);
    assert_eq!((last.policy, last.approx_kl, last.clip_fraction), (0.0, 0.0, 0.0));
    let end = weights(&learner);
    let (f0, f1) = (WeightFile::parse(&start).unwrap(), WeightFile::parse(&end).unwrap());
    let critic = [CriticFc1Weight, CriticFc1Bias, CriticFc2Weight, CriticFc2Bias, CriticValueWeight, CriticValueBias];
    for kind in shape.tensors().map(|t| t.kind) {
        let moved = f0.tensor(kind).iter().zip(f1.tensor(kind)).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        if critic.contains(&kind) {
            assert!(moved > 1e-3, "{kind:?} moved only {moved:e}");
        } else {
            assert_eq!(f0.tensor(kind), f1.tensor(kind), "{kind:?} changed by {moved:e} in a critic-only step");
        }
    }
}

/// `ppo.anchor_weight`: the penalty on the distance from the policy the run started from
/// holds the mean near it under the same surrogate steps.
#[test]
fn an_anchor_holds_the_policy_near_the_one_it_started_from() {
    let device = Device::flex().autodiff();
    let shape: NetworkShape = support::SMALL;
    let side = shape.input_side();
    let (b, px) = (16, 3 * side * side);
    let bytes: Vec<u8> = noise(b * px, 0.9).iter().map(|v| (v.abs() * 255.0) as u8).collect();
    let (actions, logp, adv) = (noise(b * 12, 1.5), noise(b * 12, 2.5), noise(b, 3.5));
    let mut batch = Minibatch::with_capacity(b, side);
    for i in 0..b {
        let a: [f32; 12] = std::array::from_fn(|j| actions[i * 12 + j]);
        let l: [f32; 12] = std::array::from_fn(|j| logp[i * 12 + j] - 2.0);
        batch.push(&bytes[i * px..(i + 1) * px], &a, &l, adv[i], 0.0, 0.0);
    }
    let settings = StepSettings {
        learning_rate: 1e-3,
        epsilon: 0.2,
        beta: 0.0,
        ratio: RatioMode::PerDimension,
        critic_only: false,
        imitation_weight: 0.0,
    };
    let start = ActorCritic::init(&shape, 4, &device);
    let pixels: Vec<f32> = bytes.iter().map(|v| *v as f32 / 255.0).collect();
    let mean_of = |m: &ActorCritic| -> Vec<f32> {
        m.forward_pixels(&pixels, &[], b, side, &device).mean.into_data().try_to_vec::<f32>().unwrap()
    };
    let initial = mean_of(&start);
    let drift = |weight: f32| {
        let mut learner = Learner::new(start.clone(), 1e-8, 1, side, &device).with_anchor(&start, weight);
        for _ in 0..20 {
            learner.step(&batch, settings).unwrap();
        }
        mean_of(learner.model()).iter().zip(&initial).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max)
    };
    let (free, held) = (drift(0.0), drift(100.0));
    println!("largest move of the mean in 20 steps: {free:e} free, {held:e} anchored");
    assert!(free > 1e-3, "the surrogate moves the mean: {free:e}");
    assert!(held < 0.25 * free, "the anchor holds it: {held:e} against {free:e}");
}
