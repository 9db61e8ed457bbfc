#[path = "../../../runtime/tests/support/mod.rs"]
mod support;

use burn::optim::{AdamConfig, GradientsParams};
use burn::prelude::*;
use burn::tensor::TensorData;
use egodrive_ppo::ActorCritic;
use egodrive_ppo::learner::{Learner, Minibatch, StepSettings};
use egodrive_ppo::loss::{RatioMode, Targets, log_prob, ppo_loss};
use egodrive_ppo::model::{driven_plan, ego_tensor};
use egodrive_ppo::seeding::seeded_draw;
use egodrive_ppo::{input, trainer};
use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};
use egodrive_shared::{CameraModel, Command, WeightFile};

fn input(obs: &egodrive_shared::Observation, d: usize) -> Vec<f32> {
    let side = 84 / d;
    let mut chw = vec![0f32; 3 * side * side];
    for r in 0..side {
        for c in 0..side {
            let rgb = obs.image.rgb(r * d + d / 2, c * d + d / 2).unwrap();
            for ch in 0..3 {
                chw[ch * side * side + r * side + c] = rgb[ch] as f32 / 255.0;
            }
        }
    }
    chw
}

#[test]
fn export_round_trips_and_log_probs_match_the_runtime() {
    let device = Device::flex().autodiff();
    // The paper's image-only network, and one that also reads the speed and acceleration:
    // the speeds differ between observations so that the ego inputs change the log-probs.
    for shape in [support::SMALL, egodrive_shared::NetworkShape { ego_inputs: 2, ..support::SMALL }] {
        let model = ActorCritic::init(&shape, 2, &device);
        let bytes = AlignedBytes::from_slice(&model.to_weight_file(&shape, &PolicyMetadata::default()).unwrap());
        let back = ActorCritic::from_weight_file(&WeightFile::parse(&bytes).unwrap(), &device);
        let mut rt = Runtime::new(&bytes, RuntimeConfig::default()).unwrap();
        let cam = CameraModel::default();
        let (mut xs, mut ego, mut acts, mut lps) = (vec![], vec![], vec![], vec![]);
        let scenes = [(None, 8.0), (Some((10.0, 0.0)), 3.0), (Some((20.0, -2.0)), 12.0), (None, 0.5)];
        for (i, (obstacle, speed)) in scenes.into_iter().enumerate() {
            let obs = support::observation(support::road_scene(&cam, obstacle), speed);
            let noise: [f32; 12] = core::array::from_fn(|k| ((i * 12 + k) as f32 * 0.7).sin());
            let mut cmd = Command::default();
            rt.step(&obs, Mode::Sampled(noise), obs.header.timestamp_ns, &mut cmd);
            xs.extend(input(&obs, 2));
            ego.extend(input::ego_input(&obs, shape.ego_inputs as usize));
            acts.extend(cmd.policy.raw_action);
            lps.extend(cmd.policy.log_prob);
        }
        let b = 4;
        let x = Tensor::<4>::from_data(TensorData::new(xs, [b, 3, 42, 42]), &device);
        let a = Tensor::<2>::from_data(TensorData::new(acts, [b, 12]), &device);
        for m in [&model, &back] {
            let out = m.forward(x.clone(), ego_tensor(&ego, b, &device));
            let lp: Vec<f32> = log_prob(a.clone(), out.mean, out.log_std).into_data().try_to_vec::<f32>().unwrap();
            let diff = lp.iter().zip(&lps).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max);
            println!("ego inputs {}: max |Δ log-prob| {diff:e}", shape.ego_inputs);
            assert!(diff < 1e-4);
        }
    }
}

#[test]
fn a_network_of_three_plans_rates_the_plan_the_runtime_drove() {
    // Three plans started as manoeuvres: keep, one lane left, one lane right, the keep plan
    // scored first. A car 20–25 m ahead in the lane makes the cage stop the keep plan, so the
    // runtime drives a change instead; the trainer's log-prob must be that change's. (At
    // 10 m/s, about the fresh network's planned speed, so the limits leave the change whole;
    // σ ≈ 0.05, a fine-tune's.)
    let device = Device::flex().autodiff();
    let shape = egodrive_shared::NetworkShape { plans: 3, ..support::SMALL };
    let lateral_range = egodrive_shared::TrajectoryConfig::default().lateral_range;
    let model = ActorCritic::init(&shape, 3, &device).with_manoeuvres(lateral_range).with_log_std(-3.0, &device);
    let bytes = AlignedBytes::from_slice(&model.to_weight_file(&shape, &PolicyMetadata::default()).unwrap());
    let mut rt = Runtime::new(&bytes, RuntimeConfig::default()).unwrap();
    let cam = CameraModel::default();
    let (mut xs, mut acts, mut lps, mut driven) = (vec![], vec![], vec![], vec![]);
    let (mut swapped, mut with_plan, mut without) =
        (vec![], Minibatch::with_capacity(4, 42), Minibatch::with_capacity(4, 42));
    for (i, obstacle) in [None, Some((20.0, 0.0)), Some((25.0, 0.0)), None].into_iter().enumerate() {
        let obs = support::observation(support::road_scene(&cam, obstacle), 10.0);
        let noise: [f32; 12] = core::array::from_fn(|k| ((i * 12 + k) as f32 * 0.7).sin());
        let mut cmd = Command::default();
        rt.step(&obs, Mode::Sampled(noise), obs.header.timestamp_ns, &mut cmd);
        swapped.push(cmd.safety.flags.contains(egodrive_shared::SafetyRule::OtherPlan));
        xs.extend(input(&obs, 2));
        acts.extend(cmd.policy.raw_action);
        lps.extend(cmd.policy.log_prob);
        driven.extend(cmd.policy.mean);
        // The trainer's path: the command's knots go with the sample into the minibatch.
        let p = &cmd.policy;
        for batch in [&mut with_plan, &mut without] {
            batch.push(&input::network_input(&obs, 2), &p.raw_action, &p.log_prob, 1.0, 0.0, p.value);
        }
        with_plan.push_driven(&p.mean);
    }
    assert_eq!(swapped, [false, true, true, false], "the runtime swaps a change in behind the car only");
    let b = 4;
    let x = Tensor::<4>::from_data(TensorData::new(xs, [b, 3, 42, 42]), &device);
    let a = Tensor::<2>::from_data(TensorData::new(acts, [b, 12]), &device);
    let driven = Tensor::<2>::from_data(TensorData::new(driven, [b, 12]), &device);
    let out = model.forward(x, None);
    let max_diff = |mean: Tensor<2>| {
        let lp: Vec<f32> = log_prob(a.clone(), mean, out.log_std.clone()).into_data().try_to_vec::<f32>().unwrap();
        lp.iter().zip(&lps).map(|(p, q)| (p - q).abs()).fold(0.0f32, f32::max)
    };
    let of_driven = max_diff(driven_plan(out.head.clone(), 3, driven));
    let of_best = max_diff(out.mean.clone());
    println!("max |Δ log-prob|: the plan driven {of_driven:e}, the best-scoring plan {of_best:e}");
    assert!(of_driven < 1e-4);
    assert!(of_best > 1.0, "the best-scoring plan is not the one the runtime drove behind the car");
    // And through the learner: the first step's ratio is 1 only with the knots driven.
    let learner = Learner::new(model.clone(), 1e-8, 2, 42, &device);
    let settings = StepSettings {
        learning_rate: 1e-4,
        epsilon: 0.2,
        beta: 0.0,
        ratio: RatioMode::PerDimension,
        critic_only: false,
        imitation_weight: 0.0,
    };
    let kl = |batch: &Minibatch| learner.gradients(batch, settings).unwrap().1;
    let (rated, unrated) = (kl(&with_plan), kl(&without));
    println!(
        "learner: approx KL {:e}, clip fraction {} (without the knots: {:e}, {})",
        rated.approx_kl, rated.clip_fraction, unrated.approx_kl, unrated.clip_fraction
    );
    assert!(rated.approx_kl.abs() < 1e-5 && rated.clip_fraction == 0.0, "{rated:?}");
    assert!(unrated.clip_fraction > 0.0, "{unrated:?}");
}

#[test]
fn a_sampled_plan_choice_is_an_action_ppo_learns() {
    // `ppo.plan_choice = "sampled"`: the runtime draws the plan from softmax of the scores by
    // the trainer's uniform draw. The trainer must find the plan each draw picked from the
    // network's scores, rate it with ratio 1 before any step, and an advantage for a choice
    // must raise that choice's probability (with the best plan driven, the scores get no
    // gradient at all).
    let device = Device::flex().autodiff();
    let shape = egodrive_shared::NetworkShape { plans: 3, ..support::SMALL };
    let lateral_range = egodrive_shared::TrajectoryConfig::default().lateral_range;
    let model = ActorCritic::init(&shape, 4, &device).with_manoeuvres(lateral_range).with_log_std(-3.0, &device);
    let bytes = AlignedBytes::from_slice(&model.to_weight_file(&shape, &PolicyMetadata::default()).unwrap());
    let mut rt = Runtime::new(&bytes, RuntimeConfig::default()).unwrap();
    let cam = CameraModel::default();
    let draws = [0.05f32, 0.3, 0.5, 0.62, 0.7, 0.8, 0.9, 0.97];
    let mut batch = Minibatch::with_capacity(draws.len(), 42);
    let (mut driven, mut xs, mut acted) = (vec![], vec![], vec![]);
    for (i, u) in draws.iter().enumerate() {
        // Open road, so that no plan is stopped and swapped: the plan driven is the one drawn.
        let obs = support::observation(support::road_scene(&cam, None), 8.0 + i as f32 * 0.25);
        let noise: [f32; 12] = core::array::from_fn(|k| ((i * 12 + k) as f32 * 0.7).sin());
        let mut cmd = Command::default();
        rt.step(&obs, Mode::SampledChoice { noise, choice: *u }, obs.header.timestamp_ns, &mut cmd);
        assert!(!cmd.safety.flags.contains(egodrive_shared::SafetyRule::OtherPlan));
        let p = &cmd.policy;
        batch.push(&input::network_input(&obs, 2), &p.raw_action, &p.log_prob, 0.0, 0.0, p.value);
        batch.push_driven(&p.mean);
        driven.push(p.mean);
        xs.extend(input(&obs, 2));
        acted.push((input::network_input(&obs, 2), *p));
    }
    let learner = Learner::new(model.clone(), 1e-8, 1, 42, &device);
    let scores = learner.scores(&batch).unwrap();
    let chosen: Vec<(usize, f32)> = scores.chunks(3).zip(draws).map(|(s, u)| trainer::choice_of(s, u)).collect();
    // The runtime drove the plan found: its knots are that plan's, to the forward passes'
    // agreement.
    let x = Tensor::<4>::from_data(TensorData::new(xs, [draws.len(), 3, 42, 42]), &device);
    let head: Vec<f32> = model.forward(x, None).head.into_data().try_to_vec::<f32>().unwrap();
    let width = head.len() / draws.len();
    for (i, ((plan, _), knots)) in chosen.iter().zip(&driven).enumerate() {
        let row = &head[i * width..(i + 1) * width];
        let of_plan = &row[plan * 12..(plan + 1) * 12];
        let gap = of_plan.iter().zip(knots).map(|(a, b)| (a - b).abs()).fold(0.0f32, f32::max);
        assert!(gap < 1e-4, "sample {i}: plan {plan} is {gap} from the knots driven");
    }
    let plans: std::collections::BTreeSet<usize> = chosen.iter().map(|c| c.0).collect();
    println!("choices {:?}", chosen);
    assert!(plans.len() >= 2, "the draws picked one plan only: {chosen:?}");
    // Reward the change to the left (plan 1) wherever it was drawn, and nothing else.
    let (mut rewarded, mut unrated) =
        (Minibatch::with_capacity(draws.len(), 42), Minibatch::with_capacity(draws.len(), 42));
    for ((input, p), (plan, log_prob)) in acted.iter().zip(&chosen) {
        let advantage = if *plan == 1 { 1.0 } else { -1.0 };
        for b in [&mut rewarded, &mut unrated] {
            b.push(input, &p.raw_action, &p.log_prob, advantage, 0.0, p.value);
            b.push_driven(&p.mean);
        }
        rewarded.push_chosen(*plan, *log_prob);
    }
    let settings = StepSettings {
        learning_rate: 1e-3,
        epsilon: 0.2,
        beta: 0.0,
        ratio: RatioMode::PerDimension,
        critic_only: false,
        imitation_weight: 0.0,
    };
    let first = learner.gradients(&rewarded, settings).unwrap().1;
    println!("first step: approx KL {:e}, clip fraction {}", first.approx_kl, first.clip_fraction);
    assert!(first.approx_kl.abs() < 1e-5 && first.clip_fraction == 0.0, "{first:?}");
    let p_left = |l: &Learner| {
        let s = l.scores(&rewarded).unwrap();
        s.chunks(3)
            .map(|r| {
                let z: f32 = r.iter().map(|v| v.exp()).sum();
                r[1].exp() / z
            })
            .sum::<f32>()
            / draws.len() as f32
    };
    let before = p_left(&learner);
    let moved = |batch: &Minibatch| {
        let mut l = Learner::new(model.clone(), 1e-8, 1, 42, &device);
        for _ in 0..10 {
            l.step(batch, StepSettings { learning_rate: 1e-2, ..settings }).unwrap();
        }
        p_left(&l) - before
    };
    let (rated, without) = (moved(&rewarded), moved(&unrated));
    println!("P(change left) {before}: +{rated} rated as a choice, {without:+} without");
    assert!(rated > 0.02 && rated > 5.0 * without.abs(), "P(change left) {before}: {rated:+}, without {without:+}");
}

#[test]
fn one_adam_step_lowers_the_loss_on_a_fixed_batch() {
    let device = Device::flex().autodiff();
    let shape = support::SMALL;
    let mut model = ActorCritic::init(&shape, 1, &device);
    let mut optim = AdamConfig::new().with_epsilon(1e-8).init();
    let b = 8;
    let (x, acts) = seeded_draw(&device, 3, || {
        (
            Tensor::<4>::random([b, 3, 42, 42], burn::tensor::Distribution::Uniform(0.0, 1.0), &device),
            Tensor::<2>::random([b, 12], burn::tensor::Distribution::Normal(0.0, 1.0), &device),
        )
    });
    let old = model.valid().forward(x.clone().inner(), None);
    let old_lp = log_prob(acts.clone().inner(), old.mean, old.log_std);
    let targets = || Targets {
        actions: acts.clone(),
        old_log_prob: Tensor::from_inner(old_lp.clone()),
        advantages: Tensor::from_data(
            TensorData::new(vec![1.0f32, -1.0, 0.5, -0.5, 2.0, -2.0, 0.1, -0.1], [b]),
            &device,
        ),
        returns: Tensor::from_data(TensorData::new(vec![1.0f32; 8], [b]), &device),
        old_values: Tensor::from_inner(old.value.clone()),
    };
    let first = ppo_loss(model.forward(x.clone(), None), targets(), 0.2, 1e-3, RatioMode::PerDimension, None);
    assert!(first.clip_fraction == 0.0 && first.approx_kl.abs() < 1e-6, "ratio 1 before any update");
    let before = first.total.clone().into_scalar::<f32>();
    let grads = GradientsParams::from_grads(first.total.backward(), &model);
    model = optim.step(3e-4, model, grads);
    let after = ppo_loss(model.forward(x, None), targets(), 0.2, 1e-3, RatioMode::PerDimension, None)
        .total
        .into_scalar::<f32>();
    println!("loss {before} → {after}");
    assert!(after < before);
}

#[test]
fn metrics_go_to_a_csv_pandas_can_read_and_an_svg() {
    use egodrive_ppo::metrics::{MetricsLog, learning_curve_svg};
    let dir = std::env::temp_dir().join(format!("egodrive-metrics-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rows: Vec<egodrive_ppo::UpdateMetrics> = (0..5)
        .map(|u| egodrive_ppo::UpdateMetrics {
            update: u,
            env_steps: 1000 * u as u64,
            mean_return: u as f32,
            std_return: 0.5,
            ..Default::default()
        })
        .collect();
    let mut log = MetricsLog::create(&dir.join("metrics.csv")).unwrap();
    for r in &rows {
        log.append(r).unwrap();
    }
    let text = std::fs::read_to_string(dir.join("metrics.csv")).unwrap();
    let mut lines = text.lines();
    assert!(lines.next().unwrap().starts_with("update,env_steps,episodes,mean_return"));
    assert_eq!(lines.count(), 5);
    learning_curve_svg(&rows, "test", &dir.join("curve.svg")).unwrap();
    let svg = std::fs::read_to_string(dir.join("curve.svg")).unwrap();
    assert!(svg.contains("<svg") && svg.contains("polyline"));
    std::fs::remove_dir_all(&dir).unwrap();
}
