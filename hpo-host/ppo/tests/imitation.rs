//! Imitation kept in the PPO loss (`imitation`): the expert's labels reach the learner, the
//! term pulls the policy's mean toward them and nothing else, its weight follows its schedule,
//! and a rollout without a world to label from is refused. The examples' behaviour-cloning
//! pass fits the mean to its labels and nothing else.

mod common;
#[path = "../../../runtime/tests/support/mod.rs"]
mod support;

use burn::prelude::*;
use burn::tensor::TensorData;
use egodrive_ppo::imitation::{Demonstrations, Expert, ImitationConfig, action_of, clone_pass};
use egodrive_ppo::learner::{Learner, Minibatch, StepSettings};
use egodrive_ppo::loss::RatioMode;
use egodrive_ppo::rollout::{InProcess, Rollout};
use egodrive_ppo::{ActorCritic, Preset, TrainConfig, train};
use egodrive_ppo::{TrainError, train_with};
use egodrive_runtime::{Mode, Runtime, expand};
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};
use egodrive_shared::{Command, Observation, TensorKind, WeightFile};
use egodrive_sim::drivers::answer;
use egodrive_sim::{AgentStep, BaselineDriver, VecEnv};

/// Deterministic values in (−1, 1).
fn noise(n: usize, k: f32) -> Vec<f32> {
    (0..n).map(|i| ((i as f32 * 0.37 + k).sin() * 43.7).fract()).collect()
}

fn settings(imitation_weight: f32) -> StepSettings {
    StepSettings {
        learning_rate: 3e-3,
        epsilon: 0.2,
        beta: 0.0,
        ratio: RatioMode::PerDimension,
        critic_only: false,
        imitation_weight,
    }
}

/// A minibatch with zero advantages, so the surrogate pulls the actor nowhere (its returns and
/// values are zero too), and the expert's actions `expert` if given.
fn batch(side: usize, b: usize, expert: Option<&[f32]>) -> Minibatch {
    let px = 3 * side * side;
    let bytes: Vec<u8> = noise(b * px, 0.3).iter().map(|v| (v.abs() * 255.0) as u8).collect();
    let (actions, logp) = (noise(b * 12, 1.0), noise(b * 12, 2.0));
    let mut mb = Minibatch::with_capacity(b, side);
    for i in 0..b {
        let a: [f32; 12] = std::array::from_fn(|j| actions[i * 12 + j]);
        let l: [f32; 12] = std::array::from_fn(|j| logp[i * 12 + j]);
        mb.push(&bytes[i * px..(i + 1) * px], &a, &l, 0.0, 0.0, 0.0);
        if let Some(e) = expert {
            mb.push_expert_action(&std::array::from_fn(|j| e[i * 12 + j]));
        }
    }
    mb
}

fn weights(l: &Learner, shape: &egodrive_shared::NetworkShape) -> AlignedBytes {
    AlignedBytes::from_slice(&l.model().to_weight_file(shape, &PolicyMetadata::default()).unwrap())
}

/// The mean squared distance of the model's mean from the expert's actions on `side` inputs.
fn distance(l: &Learner, side: usize, b: usize, expert: &[f32]) -> f32 {
    let px = 3 * side * side;
    let pixels: Vec<f32> = noise(b * px, 0.3).iter().map(|v| ((v.abs() * 255.0) as u8) as f32 / 255.0).collect();
    let device = Device::flex();
    let x = Tensor::<4>::from_data(TensorData::new(pixels, [b, 3, side, side]), &device);
    let mean = l.model().valid().forward(x, None).mean;
    let e = Tensor::<2>::from_data(TensorData::new(expert.to_vec(), [b, ACTION_DIM]), &device);
    (mean - e).square().mean().into_scalar::<f32>()
}

#[test]
fn the_term_pulls_the_mean_to_the_expert_on_two_shards_and_leaves_log_std_alone() {
    let device = Device::flex().autodiff();
    let shape = support::SMALL;
    let side = shape.input_side();
    let b = 16;
    let expert: Vec<f32> = noise(b * 12, 7.0).iter().map(|v| 0.6 * v).collect();
    let start = ActorCritic::init(&shape, 3, &device);
    let mut with = Learner::new(start.clone(), 1e-8, 2, side, &device);
    let mb = batch(side, b, Some(&expert));
    let before = distance(&with, side, b, &expert);
    let first = with.step(&mb, settings(1.0)).unwrap();
    let mut last = first;
    for _ in 0..60 {
        last = with.step(&mb, settings(1.0)).unwrap();
    }
    let after = distance(&with, side, b, &expert);
    println!(
        "imitation term {} -> {}; squared distance to the expert {before} -> {after}",
        first.imitation, last.imitation
    );
    assert!(first.imitation > 0.0 && last.imitation < 0.2 * first.imitation);
    assert!(after < 0.2 * before, "{before} -> {after}");
    // σ is detached in the term, and β = 0 with zero advantages leaves nothing else on it.
    let (f0, f1) = (weights(&Learner::new(start, 1e-8, 1, side, &device), &shape), weights(&with, &shape));
    let (w0, w1) = (WeightFile::parse(&f0).unwrap(), WeightFile::parse(&f1).unwrap());
    assert_eq!(w0.tensor(TensorKind::ActorLogStd), w1.tensor(TensorKind::ActorLogStd));
}

#[test]
fn a_cloning_pass_fits_the_mean_to_the_labels_and_leaves_log_std_alone() {
    let device = Device::flex().autodiff();
    let shape = support::SMALL;
    let side = shape.input_side();
    let b = 160;
    let images: Vec<u8> = noise(b * 3 * side * side, 0.3).iter().map(|v| (v.abs() * 255.0) as u8).collect();
    let labels: Vec<f32> = noise(b * 12, 7.0).iter().map(|v| 0.6 * v).collect();
    let demos = Demonstrations { images: &images, ego: &[], labels: &labels, plans: &[], side };
    let start = ActorCritic::init(&shape, 3, &device);
    let learner = |m: &ActorCritic| Learner::new(m.clone(), 1e-8, 1, side, &device);
    let before = distance(&learner(&start), side, b, &labels);
    let mut optim = burn::optim::AdamConfig::new().init();
    // An index past the data is skipped, not a panic.
    let order: Vec<usize> = (0..b).chain([b + 5]).collect();
    let (mut model, first) = clone_pass(start.clone(), &mut optim, &demos, &order, 3e-3, &device);
    let mut last = first;
    for _ in 0..80 {
        (model, last) = clone_pass(model, &mut optim, &demos, &order, 3e-3, &device);
    }
    let after = distance(&learner(&model), side, b, &labels);
    println!("cloning loss {first} -> {last}; squared distance to the labels {before} -> {after}");
    assert!(last < 0.5 * first, "{first} -> {last}");
    assert!(after < 0.5 * before, "{before} -> {after}");
    let (f0, f1) = (weights(&learner(&start), &shape), weights(&learner(&model), &shape));
    let (w0, w1) = (WeightFile::parse(&f0).unwrap(), WeightFile::parse(&f1).unwrap());
    assert_eq!(w0.tensor(TensorKind::ActorLogStd), w1.tensor(TensorKind::ActorLogStd));
    // A pass over fewer than 128 decisions takes no step.
    let (same, loss) = clone_pass(model.clone(), &mut optim, &demos, &order[..100], 3e-3, &device);
    assert_eq!(loss, 0.0);
    assert_eq!(weights(&learner(&same), &shape)[..], weights(&learner(&model), &shape)[..]);
}

#[test]
fn weight_zero_or_no_labels_or_a_critic_only_step_is_plain_ppo_bit_for_bit() {
    let device = Device::flex().autodiff();
    let shape = support::SMALL;
    let side = shape.input_side();
    let b = 12;
    let expert: Vec<f32> = noise(b * 12, 9.0);
    let start = ActorCritic::init(&shape, 4, &device);
    let step = |mb: &Minibatch, s: StepSettings| {
        let mut l = Learner::new(start.clone(), 1e-8, 1, side, &device);
        let loss = l.step(mb, s).unwrap();
        (weights(&l, &shape).to_vec(), loss.imitation.to_bits())
    };
    let plain = step(&batch(side, b, None), settings(0.0));
    assert_eq!(step(&batch(side, b, Some(&expert)), settings(0.0)), plain);
    assert_eq!(step(&batch(side, b, None), settings(1.0)), plain);
    let critic_only = |w| StepSettings { critic_only: true, ..settings(w) };
    assert_eq!(step(&batch(side, b, Some(&expert)), critic_only(1.0)), step(&batch(side, b, None), critic_only(0.0)));
    assert_ne!(step(&batch(side, b, Some(&expert)), settings(1.0)).0, plain.0);
}

/// The expert's label is the action its plan was expanded from, exactly, wherever the plan
/// came from the expansion; only directly built plans (braking) fall back to the projection.
#[test]
fn a_label_is_the_action_the_experts_plan_was_expanded_from() {
    // The expert's labels are ego-frame knots.
    let mut cfg = TrainConfig::preset(Preset::QuickPpo);
    cfg.sim.trajectory = egodrive_shared::TrajectoryConfig::ego_frame();
    let traj = cfg.sim.trajectory;
    let config = ImitationConfig::default().expert();
    let mut env = VecEnv::new(cfg.sim.clone()).unwrap();
    env.reset(21);
    let (mut expert, mut driver) = (Expert::new(config, traj), BaselineDriver::new(config));
    let mut commands = vec![Command::default(); env.len()];
    let (mut expanded, mut direct, mut projection_error) = (0, 0, 0.0f32);
    for _ in 0..300 {
        for (i, cmd) in commands.iter_mut().enumerate() {
            let (plan, action) = driver.plan_with_action(env.world(), i);
            let (same_plan, label) = expert.decide(env.world(), i);
            assert_eq!(same_plan, plan);
            match action {
                Some(a) => {
                    expanded += 1;
                    assert_eq!(label, a);
                    assert_eq!(expand(&a, env.world().agents()[i].vehicle.speed, &traj), plan);
                    let read_back = action_of(&plan, &traj);
                    projection_error =
                        a.iter().zip(read_back).map(|(x, y)| (x - y).abs()).fold(projection_error, f32::max);
                }
                None => {
                    direct += 1;
                    assert_eq!(label, action_of(&plan, &traj));
                }
            }
            *cmd = answer(&env.observations()[i], plan);
        }
        env.step(&commands).unwrap();
    }
    println!(
        "{expanded} plans from actions, {direct} built directly; the projection was off by up to {projection_error}"
    );
    assert!(expanded > 10 * direct, "{expanded} expanded, {direct} direct");
}

fn tiny() -> TrainConfig {
    let mut cfg = common::tiny_run(3);
    cfg.sim.trajectory = egodrive_shared::TrajectoryConfig::ego_frame();
    cfg.ppo.critic_warmup_updates = 1;
    cfg.imitation = Some(ImitationConfig { weight: 2.0, decay: 0.5, ..ImitationConfig::default() });
    cfg
}

#[test]
fn a_run_labels_every_decision_and_decays_the_weight_after_the_warm_up() {
    let mut rows = vec![];
    train(&tiny(), |m| rows.push((m.imitation_weight, m.imitation_loss))).unwrap();
    println!("(weight, term) by update: {rows:?}");
    assert_eq!(rows.iter().map(|r| r.0).collect::<Vec<_>>(), [0.0, 2.0, 1.0]);
    assert_eq!(rows[0].1, 0.0, "the critic warm-up forms no imitation term");
    assert!(rows[1].1 > 0.0 && rows[2].1 > 0.0, "a fresh policy is not the expert: {rows:?}");
    let text = toml::to_string(&tiny()).unwrap();
    assert!(text.contains("[imitation]") && TrainConfig::from_toml(&text).unwrap() == tiny());
    let mut bad = tiny();
    bad.imitation = Some(ImitationConfig { decay: 1.5, ..ImitationConfig::default() });
    assert_eq!(bad.check().unwrap_err().key, "imitation.decay");
}

/// The in-process rollout with its world hidden, as a transport's is.
struct NoWorld(InProcess);

impl Rollout for NoWorld {
    fn agents(&self) -> usize {
        self.0.agents()
    }
    fn reset(&mut self, seed: u64) -> Result<(), TrainError> {
        self.0.reset(seed)
    }
    fn load_policy(&mut self, weights: &[u8]) -> Result<(), TrainError> {
        self.0.load_policy(weights)
    }
    fn observations(&self) -> &[Observation] {
        self.0.observations()
    }
    fn act_and_step(
        &mut self,
        policy: &mut Runtime<'_>,
        modes: &[Mode],
    ) -> Result<(&[Command], &[AgentStep]), TrainError> {
        self.0.act_and_step(policy, modes)
    }
}

#[test]
fn imitation_without_a_world_to_label_from_is_refused() {
    let cfg = tiny();
    let mut rollout = NoWorld(InProcess::new(cfg.sim.clone()).unwrap());
    let err = train_with(&cfg, &mut rollout, None, |_, _| {}).unwrap_err();
    assert!(matches!(err, TrainError::ImitationNeedsWorld), "{err}");
    assert!(err.to_string().contains("in-process"), "{err}");
}

/// A network of three plans fitted to labels of two manoeuvres learns to choose each label's
/// plan from the image, and fits that plan's knots to it: the mean it drives is the label's,
/// not the average of the two.
#[test]
fn a_network_of_three_plans_learns_to_choose_the_labels_plan() {
    let device = Device::flex().autodiff();
    let shape = egodrive_shared::NetworkShape { plans: 3, ..support::SMALL };
    let side = shape.input_side();
    let b = 256;
    let px = 3 * side * side;
    // Two kinds of image, dim and bright: the dim ones change to the higher lane, the bright
    // ones to the lower, each with its own knots.
    let base = noise(b * px, 0.3);
    let images: Vec<u8> = base
        .iter()
        .enumerate()
        .map(|(i, v)| if i / px < b / 2 { (v.abs() * 100.0) as u8 } else { 155 + (v.abs() * 100.0) as u8 })
        .collect();
    let plans: Vec<u8> = (0..b).map(|j| if j < b / 2 { 1 } else { 2 }).collect();
    let labels: Vec<f32> = (0..b).flat_map(|j| [if j < b / 2 { 0.5 } else { -0.5 }, 0.2].repeat(6)).collect();
    let demos = Demonstrations { images: &images, ego: &[], labels: &labels, plans: &plans, side };
    let mut model = ActorCritic::init(&shape, 3, &device);
    let mut optim = burn::optim::AdamConfig::new().init();
    let order: Vec<usize> = (0..b).collect();
    let mut losses = Vec::new();
    for _ in 0..150 {
        let (fitted, loss) = clone_pass(model, &mut optim, &demos, &order, 3e-3, &device);
        model = fitted;
        losses.push(loss);
    }
    let pixels: Vec<f32> = images.iter().map(|v| *v as f32 / 255.0).collect();
    let out = model.valid().forward_pixels(&pixels, &[], b, side, &Device::flex());
    let head: Vec<f32> = out.head.into_data().try_to_vec::<f32>().unwrap();
    let mean: Vec<f32> = out.mean.into_data().try_to_vec::<f32>().unwrap();
    let chose = (0..b)
        .filter(|&j| {
            let s = &head[j * 39 + 36..j * 39 + 39];
            let best = (0..3).fold(0, |m, k| if s[k] > s[m] { k } else { m });
            best == plans[j] as usize
        })
        .count();
    let error = mean.iter().zip(&labels).map(|(m, l)| (m - l) * (m - l)).sum::<f32>() / labels.len() as f32;
    println!("loss {} -> {}; chose the label's plan {chose} of {b}; squared error {error}", losses[0], losses[149]);
    assert!(chose >= b * 95 / 100, "{chose} of {b}");
    // The average of the two labels (laterals 0) would leave 0.25 on the laterals.
    assert!(error < 0.01, "{error}");
    // The loss needs its plan labels: without them no step is taken.
    let without = Demonstrations { plans: &[], ..demos };
    let (_, loss) = clone_pass(model, &mut optim, &without, &order, 3e-3, &device);
    assert!(loss.is_nan());
}
