//! The DAgger stage (`[dagger]`, the quick preset's first stage): a fit of the scripted
//! expert's labels that the runtime drives, the same for a seed, where PPO starts, and kept in
//! the run folder so that a resumed run does not fit it again.

use burn::prelude::*;
use egodrive_ppo::dagger::{DaggerConfig, average_policies, plan_of, pretrain};
use egodrive_ppo::imitation::Expert;
use egodrive_ppo::input::{ego_input, network_input};
use egodrive_ppo::run::{RunFiles, train_to_dir};
use egodrive_ppo::{ActorCritic, TrainConfig};
use egodrive_runtime::{Runtime, RuntimeConfig};
use egodrive_shared::WeightFile;
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};
use egodrive_sim::VecEnv;
use egodrive_sim::drivers::answer;
mod common;

/// A one-update run of three plans with the ego inputs, after a DAgger stage of two short
/// iterations.
fn tiny_dagger() -> TrainConfig {
    let mut cfg = common::tiny_run(1);
    cfg.network.ego_inputs = 4;
    cfg.network.plans = 3;
    // The expert labels ego-frame knots; the fit's own log σ is kept, as the quick preset's.
    cfg.sim.trajectory = egodrive_shared::TrajectoryConfig::ego_frame();
    (cfg.ppo.lateral_noise_growth, cfg.ppo.initial_log_std, cfg.ppo.initial_speed_log_std) = (0.0, None, None);
    cfg.dagger =
        Some(DaggerConfig { iterations: 1, decisions: 600, passes: 4, averaged_passes: 2, ..DaggerConfig::default() });
    cfg
}

fn model_of(bytes: &[u8], device: &Device) -> ActorCritic {
    let aligned = AlignedBytes::from_slice(bytes);
    ActorCritic::from_weight_file(&WeightFile::parse(&aligned).expect("a valid weight file"), device)
}

/// The largest difference between two policies' mean heads, log σ and values on the same
/// 4 inputs (uniform pixels, ego inputs in [−1, 1], from a fixed stream).
fn largest_difference(a: &[u8], b: &[u8], cfg: &TrainConfig) -> f32 {
    let (side, e) = (cfg.network.input_side(), cfg.network.ego_inputs as usize);
    let dev = Device::flex();
    let mut state = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        state ^= state << 13;
        state ^= state >> 7;
        state ^= state << 17;
        (state >> 40) as f32 / (1u64 << 24) as f32
    };
    let pixels: Vec<f32> = (0..4 * 3 * side * side).map(|_| next()).collect();
    let ego: Vec<f32> = (0..4 * e).map(|_| 2.0 * next() - 1.0).collect();
    let outputs = |bytes: &[u8]| {
        let o = model_of(bytes, &dev).forward_pixels(&pixels, &ego, 4, side, &dev);
        [o.head.into_data(), o.log_std.into_data(), o.value.into_data()].map(|t| t.try_to_vec::<f32>().unwrap())
    };
    let (oa, ob) = (outputs(a), outputs(b));
    oa.iter().zip(&ob).flat_map(|(x, y)| x.iter().zip(y).map(|(p, q)| (p - q).abs())).fold(0.0, f32::max)
}

/// Mean squared error between the knots of the plan each label belongs to and the expert's
/// labels, over 400 decisions the expert drives (episodes of seed 77, which no fit saw).
fn error_against_the_expert(model: &ActorCritic, cfg: &TrainConfig) -> f64 {
    let d = cfg.dagger.clone().unwrap();
    let mut env = VecEnv::new(cfg.sim.clone()).unwrap();
    env.reset(77);
    let mut expert = Expert::new(d.expert(), cfg.sim.trajectory);
    let (side, plans) = (cfg.network.input_side(), cfg.network.plans as usize);
    let dev = Device::flex();
    let valid = model.valid();
    let (mut sum, mut n) = (0.0f64, 0usize);
    for _ in 0..200 {
        let mut commands = Vec::new();
        for i in 0..env.len() {
            let obs = env.observations()[i].clone();
            let (plan, label) = expert.decide(env.world(), i);
            let which = plan_of(env.world(), i, &plan) as usize;
            let pix: Vec<f32> =
                network_input(&obs, cfg.network.downsample as usize).iter().map(|v| *v as f32 / 255.0).collect();
            let ego = ego_input(&obs, cfg.network.ego_inputs as usize);
            let head = valid.forward_pixels(&pix, &ego, 1, side, &dev).head.into_data().try_to_vec::<f32>().unwrap();
            assert!(head.len() >= plans * ACTION_DIM);
            let knots = &head[which * ACTION_DIM..(which + 1) * ACTION_DIM];
            sum += knots.iter().zip(&label).map(|(k, l)| f64::from(k - l).powi(2)).sum::<f64>();
            n += ACTION_DIM;
            commands.push(answer(&obs, plan));
        }
        env.step(&commands).unwrap();
    }
    sum / n as f64
}

#[test]
fn a_dagger_fit_learns_the_experts_plans_and_repeats_for_its_seed() {
    let cfg = tiny_dagger();
    let d = cfg.dagger.clone().unwrap();
    let mut iterations = vec![];
    let fit = pretrain(&cfg, &d, |i| iterations.push(i.clone())).unwrap();
    assert_eq!(iterations.len(), 2, "the behaviour-cloning fit and one refit");
    assert_eq!(iterations.iter().map(|i| i.expert_share).collect::<Vec<_>>(), [1.0, 0.5]);
    assert!(iterations[1].decisions >= 2 * d.decisions, "the refit fits all data so far");
    assert_eq!(pretrain(&cfg, &d, |_| {}).unwrap(), fit, "the same seed fits the same weights");
    let other = TrainConfig { seed: cfg.seed + 1, ..cfg.clone() };
    assert_ne!(pretrain(&other, &d, |_| {}).unwrap(), fit);

    // The runtime drives it, and it plans much nearer the expert than the network it started from.
    let rt_cfg = RuntimeConfig { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
    Runtime::new(&AlignedBytes::from_slice(&fit), rt_cfg).expect("the runtime loads the fit");
    let device = Device::flex().autodiff();
    let fitted = error_against_the_expert(&model_of(&fit, &device), &cfg);
    let initial = error_against_the_expert(&ActorCritic::init(&cfg.network, cfg.seed, &device), &cfg);
    println!("mean squared error against the expert's labels: fitted {fitted:.4}, initial {initial:.4}");
    assert!(fitted < 0.5 * initial, "fitted {fitted}, initial {initial}");
}

#[test]
fn ppo_starts_from_the_fit_kept_in_the_run_folder() {
    let device = Device::flex().autodiff();
    let mut cfg = tiny_dagger();
    // A learning rate of 1e-12 leaves the weights where the PPO stage began.
    cfg.ppo.learning_rate = 1e-12;
    let dir = tempfile::tempdir().unwrap();
    let files = RunFiles::in_dir(dir.path());
    let report = train_to_dir(&cfg, dir.path(), true, false).unwrap();
    let fit = std::fs::read(&files.dagger_policy).expect("the run keeps its DAgger fit");
    let rows = std::fs::read_to_string(&files.dagger_metrics).unwrap();
    assert_eq!(rows.lines().count(), 3, "a header and one row per iteration:\n{rows}");
    assert!(rows.starts_with("iteration,expert_share,decisions,loss,seconds"), "{rows}");
    let near = |a: &[u8], b: &[u8]| largest_difference(a, b, &cfg);
    assert!(near(&fit, &report.final_policy) < 1e-5, "PPO started from the fit");

    // A run resumed before its first checkpoint starts PPO from the fit it kept, not a new one.
    let other = ActorCritic::init(&cfg.network, 99, &device).valid();
    let other = other.to_weight_file(&cfg.network, &PolicyMetadata::default()).unwrap();
    std::fs::write(&files.dagger_policy, &other).unwrap();
    std::fs::remove_file(&files.checkpoint).unwrap();
    let resumed = train_to_dir(&cfg, dir.path(), true, true).unwrap();
    assert!(near(&other, &resumed.final_policy) < 1e-5, "the kept fit was used");

    // One that cannot be used is refused, by name.
    std::fs::write(&files.dagger_policy, b"not a policy").unwrap();
    std::fs::remove_file(&files.checkpoint).unwrap();
    let e = train_to_dir(&cfg, dir.path(), true, true).unwrap_err().to_string();
    assert!(e.contains("dagger") && e.contains("refused"), "{e}");

    // A fresh start fits again, to the same weights.
    train_to_dir(&cfg, dir.path(), true, false).unwrap();
    assert_eq!(std::fs::read(&files.dagger_policy).unwrap(), fit);
}

#[test]
fn an_averaged_policy_is_the_mean_of_every_weight() {
    let cfg = tiny_dagger();
    let device = Device::flex().autodiff();
    let file = |shape, seed| {
        ActorCritic::init(shape, seed, &device).valid().to_weight_file(shape, &PolicyMetadata::default()).unwrap()
    };
    let (a, b) = (file(&cfg.network, 1), file(&cfg.network, 2));
    let mean = average_policies(&[a.clone(), b.clone()]).unwrap();
    let [fa, fb, fm] = [&a, &b, &mean].map(|x| AlignedBytes::from_slice(x));
    let [fa, fb, fm] = [&fa, &fb, &fm].map(|x| WeightFile::parse(x.as_bytes()).unwrap());
    let mut compared = 0;
    for spec in cfg.network.tensors() {
        let (ta, tb, tm) = (fa.tensor(spec.kind), fb.tensor(spec.kind), fm.tensor(spec.kind));
        assert_eq!((ta.len(), tm.len()), (spec.len(), spec.len()));
        for ((x, y), m) in ta.iter().zip(tb).zip(tm) {
            assert!((m - (x + y) / 2.0).abs() <= 1e-7 * (1.0 + m.abs()), "{:?}: {m} against {x}, {y}", spec.kind);
            compared += 1;
        }
    }
    assert!(compared > 10_000);
    assert_ne!(mean, a);
    let one_plan = common::tiny_run(1).network;
    let e = average_policies(&[a.clone(), file(&one_plan, 1)]).unwrap_err();
    assert!(e.contains("another network shape"), "{e}");
    assert!(average_policies(&[]).is_err());
    assert!(average_policies(&[a, b"not a policy".to_vec()]).is_err());
}
