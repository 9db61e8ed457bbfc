//! Training from a given policy (`init_policy`): the run starts from its weights, and a file
//! that does not fit is refused before any experience is collected.

use burn::prelude::*;
use burn::tensor::Distribution;
use egodrive_ppo::TrainError;
use egodrive_ppo::seeding::seeded_draw;
mod common;

use egodrive_ppo::{ActorCritic, Preset, TrainConfig, train};
use egodrive_shared::WeightFile;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};

fn tiny() -> TrainConfig {
    common::tiny_run(1)
}

fn model_of(bytes: &[u8], device: &Device) -> ActorCritic {
    let aligned = AlignedBytes::from_slice(bytes);
    ActorCritic::from_weight_file(&WeightFile::parse(&aligned).expect("a valid weight file"), device)
}

/// The largest difference between two models' mean, log σ and value on the same inputs.
fn max_output_difference(a: &ActorCritic, b: &ActorCritic, side: usize, device: &Device) -> f32 {
    let x =
        seeded_draw(device, 11, || Tensor::<4>::random([4, 3, side, side], Distribution::Uniform(0.0, 1.0), device));
    let (oa, ob) = (a.forward(x.clone(), None), b.forward(x, None));
    largest_difference(oa.mean, ob.mean)
        .max(largest_difference(oa.log_std, ob.log_std))
        .max(largest_difference(oa.value, ob.value))
}

fn largest_difference<const D: usize>(p: Tensor<D>, q: Tensor<D>) -> f32 {
    let v: Vec<f32> = (p - q).abs().max().into_data().try_to_vec::<f32>().expect("f32");
    v[0]
}

#[test]
fn a_run_with_an_init_policy_starts_from_its_weights() {
    let device = Device::flex().autodiff();
    let cfg0 = tiny();
    let start = ActorCritic::init(&cfg0.network, 7, &device);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("start.policy");
    std::fs::write(&path, start.valid().to_weight_file(&cfg0.network, &PolicyMetadata::default()).unwrap()).unwrap();
    // A learning rate of 1e-12 leaves the weights where the run began.
    let mut cfg = TrainConfig { init_policy: Some(path), ..cfg0.clone() };
    cfg.ppo.learning_rate = 1e-12;
    let side = cfg.network.input_side();
    let tuned = model_of(&train(&cfg, |_| {}).unwrap().final_policy, &device);
    let fresh =
        model_of(&train(&TrainConfig { init_policy: None, ..cfg.clone() }, |_| {}).unwrap().final_policy, &device);
    let from_start = max_output_difference(&start, &tuned, side, &device);
    let from_fresh = max_output_difference(&start, &fresh, side, &device);
    println!("max |Δ output| from the init policy: {from_start:e}; a run without it: {from_fresh:e}");
    assert!(from_start < 1e-5, "{from_start}");
    assert!(from_fresh > 1e-3, "{from_fresh}");
}

#[test]
fn critic_warmup_updates_leave_the_init_policys_actor_acting_as_it_came() {
    let device = Device::flex().autodiff();
    let cfg0 = tiny();
    let start = ActorCritic::init(&cfg0.network, 9, &device);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("start.policy");
    std::fs::write(&path, start.valid().to_weight_file(&cfg0.network, &PolicyMetadata::default()).unwrap()).unwrap();
    let mut cfg = TrainConfig { init_policy: Some(path), ..cfg0 };
    cfg.ppo.max_updates = 2;
    cfg.ppo.critic_warmup_updates = 2;
    let report = train(&cfg, |m| assert_eq!((m.policy_loss, m.approx_kl), (0.0, 0.0))).unwrap();
    let warmed = model_of(&report.final_policy, &device);
    let side = cfg.network.input_side();
    let x =
        seeded_draw(&device, 13, || Tensor::<4>::random([4, 3, side, side], Distribution::Uniform(0.0, 1.0), &device));
    let (a, b) = (start.forward(x.clone(), None), warmed.forward(x, None));
    assert_eq!(largest_difference(a.mean, b.mean), 0.0);
    assert_eq!(largest_difference(a.log_std, b.log_std), 0.0);
    let moved = largest_difference(a.value, b.value);
    assert!(moved > 1e-4, "the critic moved only {moved:e}");
}

#[test]
fn a_clone_with_ego_inputs_is_trained_on_the_log_probs_it_acted_with() {
    // A network that reads the car's speed, started from a file as a clone would be: with a
    // learning rate of 1e-12, every update's ratio must stay 1, which holds only if the
    // trainer joins the same ego inputs to the images as the runtime did when it acted.
    let device = Device::flex().autodiff();
    let mut cfg0 = tiny();
    cfg0.network.ego_inputs = 1;
    let start = ActorCritic::init(&cfg0.network, 5, &device);
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("clone.policy");
    std::fs::write(&path, start.valid().to_weight_file(&cfg0.network, &PolicyMetadata::default()).unwrap()).unwrap();
    let mut cfg = TrainConfig { init_policy: Some(path), ..cfg0 };
    cfg.ppo.learning_rate = 1e-12;
    cfg.ppo.max_updates = 2;
    let mut updates = 0;
    let report = train(&cfg, |m| {
        updates += 1;
        assert!(m.approx_kl.abs() < 1e-6 && m.clip_fraction == 0.0, "update {}: {m:?}", m.update);
    })
    .unwrap();
    assert_eq!(updates, 2);
    let bytes = AlignedBytes::from_slice(&report.final_policy);
    let trained = WeightFile::parse(&bytes).unwrap();
    assert_eq!(trained.shape().ego_inputs, 1, "the policy file keeps its ego inputs");
}

#[test]
fn an_init_policy_that_does_not_fit_is_refused_by_name() {
    let device = Device::flex().autodiff();
    let cfg0 = tiny();
    let dir = tempfile::tempdir().unwrap();
    let mut paper = cfg0.network;
    paper.downsample = 1;
    let wrong_shape = dir.path().join("paper-input.policy");
    let bytes =
        ActorCritic::init(&paper, 1, &device).valid().to_weight_file(&paper, &PolicyMetadata::default()).unwrap();
    std::fs::write(&wrong_shape, &bytes).unwrap();
    let corrupt = dir.path().join("corrupt.policy");
    let mut flipped = bytes.clone();
    let mid = flipped.len() / 2;
    flipped[mid] ^= 0x55;
    std::fs::write(&corrupt, &flipped).unwrap();
    let missing = dir.path().join("missing.policy");
    for (path, why) in [(&wrong_shape, "network shape"), (&corrupt, "not a valid weight file"), (&missing, "")] {
        let cfg = TrainConfig { init_policy: Some(path.clone()), ..cfg0.clone() };
        match train(&cfg, |_| {}) {
            Err(e @ TrainError::InitPolicy { .. }) => {
                let text = e.to_string();
                assert!(text.starts_with("init_policy ") && text.contains(why), "{text}");
            }
            other => panic!("{} was not refused: {:?}", path.display(), other.map(|r| r.best_return)),
        }
    }
}

#[test]
fn the_shipped_fine_tuning_configs_are_valid() {
    let cfg = TrainConfig::from_toml(include_str!("../configs/fine_tune.toml")).unwrap();
    cfg.check().unwrap();
    assert_eq!((cfg.ppo.critic_warmup_updates, cfg.ppo.initial_log_std), (10, Some(-3.0)));
    assert_eq!(cfg.sim.obstacle_supersampling, 2, "the DAgger policy's camera");
    assert!(cfg.imitation.is_none());
    let with = TrainConfig::from_toml(include_str!("../configs/imitation.toml")).unwrap();
    with.check().unwrap();
    assert_eq!(TrainConfig { imitation: None, ..with.clone() }, cfg, "imitation.toml is fine_tune.toml and a section");
    assert_eq!(with.imitation.map(|i| (i.weight, i.decay, i.sight, i.cruise_speed)), Some((1.0, 0.97, 25.0, 8.0)));

    // The 84×84 clone's configs: the DAgger example's `NET=84` simulator, and PPO from it.
    let clone = TrainConfig::from_toml(include_str!("../configs/clone84.toml")).unwrap();
    clone.check().unwrap();
    let mut dagger = TrainConfig::preset(Preset::QuickPpo);
    (dagger.network.downsample, dagger.network.ego_inputs) = (1, 0);
    dagger.sim.trajectory = egodrive_shared::TrajectoryConfig::ego_frame();
    dagger.sim.obstacle_supersampling = 2;
    dagger.sim.max_episode_steps = 2000;
    assert_eq!((&clone.network, &clone.sim, &clone.limits), (&dagger.network, &dagger.sim, &dagger.limits));
    let kept = TrainConfig::from_toml(include_str!("../configs/imitation84.toml")).unwrap();
    kept.check().unwrap();
    assert_eq!(kept.network, clone.network, "same shape as the clone it starts from");
    assert_eq!(
        (kept.ppo.critic_warmup_updates, kept.ppo.initial_log_std, kept.sim.stall_timeout),
        (10, Some(-4.0), 3.0)
    );
    let im = kept.imitation.unwrap();
    assert_eq!((im.weight, im.decay, im.sight, im.cruise_speed, im.yardstick), (1.0, 1.0, 15.0, 6.5, true));

    // PPO from the clone that also reads its speed: imitation84.toml's run without the term,
    // 60 updates, and the network's one ego input.
    let ego = TrainConfig::from_toml(include_str!("../configs/fine_tune_ego84.toml")).unwrap();
    ego.check().unwrap();
    assert_eq!(ego.network.ego_inputs, 1);
    let mut expected = TrainConfig { imitation: None, ..kept };
    expected.ppo.max_updates = 60;
    expected.ppo.patience = 60;
    expected.network.ego_inputs = 1;
    assert_eq!(
        ego, expected,
        "fine_tune_ego84.toml is imitation84.toml less the term, 60 updates (patience 60), speed in"
    );

    // PPO from the shipped three-plan network: clone84.toml's simulator and the network's shape.
    let three = TrainConfig::from_toml(include_str!("../configs/fine_tune_three_plans.toml")).unwrap();
    three.check().unwrap();
    assert_eq!((&three.sim, &three.limits), (&clone.sim, &clone.limits));
    let shipped = std::fs::read(concat!(env!("CARGO_MANIFEST_DIR"), "/../../policies/three-plan-30m.policy")).unwrap();
    let shipped = AlignedBytes::from_slice(&shipped);
    assert_eq!(&three.network, WeightFile::parse(&shipped).unwrap().shape(), "the shipped network's shape");
    assert_eq!((three.ppo.anchor_weight, three.ppo.learning_rate, three.ppo.max_updates), (10.0, 1e-5, 22));
}
