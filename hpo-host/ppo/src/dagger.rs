//! DAgger pretraining (Ross et al. 2011): a scripted expert labels every decision the learner
//! reaches, and the network is refitted on all labels so far, before PPO takes over.
//!
//! Why: PPO from a random network never learns to pass an obstacle here (0 % laps in every
//! configuration of docs/lap-target.md), while a DAgger fit on the quick network laps within
//! minutes. Iteration 0 is behaviour cloning (the expert drives); iteration i lets the expert
//! drive each decision with probability 0.5^i and the policy (the runtime, deterministic,
//! through its cage) otherwise. The labels are the expert's actions: the 12 outputs its plan was
//! expanded from ([`Expert`]). A network of several plans fits each label with the plan of its
//! manoeuvre ([`plan_of`]) and learns the choice from them.
//!
//! Everything is seeded from the run's seed: the episodes, who drives each decision, the
//! standing decisions kept, the shuffles and the initial weights.

use burn::optim::AdamConfig;
use burn::prelude::*;
use egodrive_runtime::{Mode, Runtime};
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};
use egodrive_shared::{Command, Trajectory};
use egodrive_sim::drivers::answer;
use egodrive_sim::{VecEnv, World};
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

pub use crate::config::DaggerConfig;
use crate::config::TrainConfig;
use crate::error::TrainError;
use crate::imitation::{Demonstrations, Expert, clone_pass};
use crate::input::{ego_input, network_input};
use crate::model::ActorCritic;

/// What one DAgger iteration did (a row of the run folder's `dagger.csv`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct DaggerIteration {
    /// 0 for the behaviour-cloning fit.
    pub iteration: usize,
    /// Share of the decisions the expert drove.
    pub expert_share: f64,
    /// Labelled decisions aggregated so far.
    pub decisions: usize,
    /// Mean loss of the refit's last pass.
    pub loss: f32,
    /// Seconds the iteration took, collection and fit.
    pub seconds: f32,
}

/// Mixed into the run's seed for the DAgger stage's episodes and draws, so they are not the
/// PPO stage's.
const DAGGER_STREAM: u64 = 0x6461_6767_6572_5f31;

/// Which plan of a three-plan network an expert's `plan` for agent `agent` is: 0 keeps the lane,
/// 1 changes to the lane of higher index, 2 to the lower, by the lane its last point lies in.
pub fn plan_of(world: &World, agent: usize, plan: &Trajectory) -> u8 {
    let (Some(me), Some(end)) = (world.agents().get(agent), plan.points.last()) else { return 0 };
    let track = world.track();
    let pose = me.vehicle.pose;
    let (c, s) = (pose.yaw.cos(), pose.yaw.sin());
    let f = track.project(pose.x + c * end.x - s * end.y, pose.y + s * end.x + c * end.y);
    let (lane, target) = (track.nearest_lane(me.frenet.d), track.nearest_lane(f.d));
    match target.cmp(&lane) {
        std::cmp::Ordering::Equal => 0,
        std::cmp::Ordering::Greater => 1,
        std::cmp::Ordering::Less => 2,
    }
}

/// The aggregated labelled decisions.
#[derive(Default)]
struct Labelled {
    images: Vec<u8>,
    ego: Vec<f32>,
    labels: Vec<f32>,
    plans: Vec<u8>,
}

/// Collects `decisions` labelled decisions into `data` from episodes seeded `seed`: the
/// expert drives each decision with probability `share`, `runtime` otherwise.
fn collect(
    cfg: &TrainConfig,
    d: &DaggerConfig,
    runtime: &mut Runtime,
    share: f64,
    seed: u64,
    rng: &mut ChaCha8Rng,
    data: &mut Labelled,
) -> Result<(), TrainError> {
    let mut env = VecEnv::new(cfg.sim.clone())?;
    env.reset(seed);
    let mut expert = Expert::new(d.expert(), cfg.sim.trajectory);
    let mut commands = vec![Command::default(); env.len()];
    let (downsample, ego) = (cfg.network.downsample as usize, cfg.network.ego_inputs as usize);
    let mut collected = 0;
    while collected < d.decisions {
        for (i, cmd) in commands.iter_mut().enumerate() {
            let obs = &env.observations()[i];
            let (plan, label) = expert.decide(env.world(), i);
            let standing = obs.ego.speed < 0.3 && label.iter().skip(1).step_by(2).all(|v| *v < -0.95);
            if !standing || rng.random_bool(d.standing_share) {
                data.plans.push(plan_of(env.world(), i, &plan));
                data.images.extend(network_input(obs, downsample));
                data.ego.extend(ego_input(obs, ego));
                data.labels.extend(label);
                collected += 1;
            }
            if rng.random_bool(share) {
                *cmd = answer(obs, plan);
            } else {
                runtime.step(obs, Mode::Deterministic, obs.header.timestamp_ns, cmd);
            }
        }
        env.step(&commands)?;
    }
    Ok(())
}

/// Runs the DAgger stage of `cfg` (its `[dagger]` section, `d`) from the network's documented
/// initialisation and returns the fitted policy as a weight file; `on_iteration` sees each
/// iteration as it ends.
pub fn pretrain(
    cfg: &TrainConfig,
    d: &DaggerConfig,
    mut on_iteration: impl FnMut(&DaggerIteration),
) -> Result<Vec<u8>, TrainError> {
    let device = Device::flex().autodiff();
    let mut model = ActorCritic::init(&cfg.network, cfg.seed, &device);
    let mut optim = AdamConfig::new().with_epsilon(1e-5).init();
    let rt_cfg = cfg.runtime_settings();
    let stream = cfg.seed ^ DAGGER_STREAM;
    let mut rng = ChaCha8Rng::seed_from_u64(stream);
    let export = |model: &ActorCritic, iteration: usize| {
        let meta = PolicyMetadata {
            run_id: format!("dagger-seed-{}", cfg.seed),
            seed: cfg.seed,
            update: iteration as u32,
            hyperparameters: vec![
                ("dagger_iterations".into(), d.iterations as f64),
                ("dagger_decisions".into(), d.decisions as f64),
                ("dagger_passes".into(), d.passes as f64),
                ("expert_sight".into(), f64::from(d.sight)),
                ("expert_cruise_speed".into(), f64::from(d.cruise_speed)),
            ],
            settings: Some(rt_cfg),
        };
        model.valid().to_weight_file(&cfg.network, &meta)
    };
    let side = cfg.network.input_side();
    let mut data = Labelled::default();
    // The last iteration's weights after each of its last `averaged_passes` passes.
    let mut averaged = vec![];
    for iteration in 0..=d.iterations {
        let started = std::time::Instant::now();
        let share = DaggerConfig::expert_share(iteration);
        let weights = AlignedBytes::from_slice(&export(&model, iteration)?);
        let mut runtime = Runtime::new(&weights, rt_cfg).map_err(TrainError::Runtime)?;
        let seed = stream.wrapping_add(iteration as u64);
        collect(cfg, d, &mut runtime, share, seed, &mut rng, &mut data)?;
        let (passes, lr) =
            if iteration == 0 { (2 * d.passes, d.learning_rate) } else { (d.passes, d.refit_learning_rate) };
        let plans: &[u8] = if cfg.network.plans > 1 { &data.plans } else { &[] };
        let demos = Demonstrations { images: &data.images, ego: &data.ego, labels: &data.labels, plans, side };
        let mut order: Vec<usize> = (0..data.plans.len()).collect();
        let mut loss = f32::NAN;
        for pass in 0..passes {
            order.shuffle(&mut rng);
            (model, loss) = clone_pass(model, &mut optim, &demos, &order, lr, &device);
            if iteration == d.iterations && pass + d.averaged_passes >= passes {
                averaged.push(export(&model, d.iterations + 1)?);
            }
        }
        if !loss.is_finite() {
            return Err(TrainError::Dagger(format!("iteration {iteration}'s fit diverged (loss {loss})")));
        }
        let done = DaggerIteration {
            iteration,
            expert_share: share,
            decisions: data.plans.len(),
            loss,
            seconds: started.elapsed().as_secs_f32(),
        };
        log::info!("dagger iteration {iteration}: {} decisions, fit loss {loss:.5}", done.decisions);
        on_iteration(&done);
    }
    if averaged.len() == 1 {
        return Ok(averaged.remove(0));
    }
    average_policies(&averaged).map_err(TrainError::Dagger)
}

/// The element-wise mean of every tensor of `files`, weight files of one network shape, with
/// the first file's metadata: weight averaging ("model soup", Wortsman et al. 2022; SWA,
/// Izmailov et al. 2018) of policies of one lineage. Refused (with why) for no files, a file
/// that does not parse, or shapes that differ.
pub fn average_policies(files: &[Vec<u8>]) -> Result<Vec<u8>, String> {
    use egodrive_shared::WeightFile;
    let aligned: Vec<AlignedBytes> = files.iter().map(|b| AlignedBytes::from_slice(b)).collect();
    let parsed = aligned
        .iter()
        .enumerate()
        .map(|(i, b)| WeightFile::parse(b.as_bytes()).map_err(|e| format!("policy {i}: {e:?}")))
        .collect::<Result<Vec<_>, _>>()?;
    let first = parsed.first().ok_or("no policies to average")?;
    let shape = *first.shape();
    if let Some(i) = parsed.iter().position(|f| *f.shape() != shape) {
        return Err(format!("policy {i} has another network shape than policy 0"));
    }
    let means: Vec<(egodrive_shared::TensorKind, Vec<f32>)> = shape
        .tensors()
        .into_iter()
        .map(|spec| {
            let mut sum = vec![0.0f64; spec.len()];
            for f in &parsed {
                for (s, v) in sum.iter_mut().zip(f.tensor(spec.kind)) {
                    *s += f64::from(*v);
                }
            }
            (spec.kind, sum.iter().map(|s| (s / parsed.len() as f64) as f32).collect())
        })
        .collect();
    let header = first.header();
    let metadata = PolicyMetadata {
        run_id: header.run_id.to_string(),
        seed: header.seed,
        update: header.update,
        hyperparameters: header.hyperparameters.iter().map(|h| (h.name.to_string(), h.value)).collect(),
        settings: header.settings,
    };
    let tensor = |kind| means.iter().find(|(k, _)| *k == kind).map(|(_, v)| v.as_slice()).unwrap_or(&[]);
    egodrive_shared::weights::encode(&shape, &metadata, tensor).map_err(|e| format!("{e:?}"))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bad_values_are_named() {
        let ok = DaggerConfig::default();
        assert!(ok.check().is_ok());
        assert_eq!(DaggerConfig { passes: 0, ..ok.clone() }.check().unwrap_err().0, "dagger.passes");
        assert_eq!(DaggerConfig { decisions: 10, ..ok.clone() }.check().unwrap_err().0, "dagger.decisions");
        assert_eq!(DaggerConfig { sight: f32::NAN, ..ok.clone() }.check().unwrap_err().0, "dagger.sight");
        assert_eq!(DaggerConfig { standing_share: 1.5, ..ok.clone() }.check().unwrap_err().0, "dagger.standing_share");
        assert_eq!(DaggerConfig { averaged_passes: 16, ..ok }.check().unwrap_err().0, "dagger.averaged_passes");
    }

    #[test]
    fn the_expert_drives_less_each_iteration() {
        assert_eq!([0, 1, 3].map(DaggerConfig::expert_share), [1.0, 0.5, 0.125]);
    }
}
