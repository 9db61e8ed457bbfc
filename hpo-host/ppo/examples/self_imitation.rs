//! Self-imitation for issue #4's lap target: the policy's own successful passes, distilled into
//! its mean.
//!
//! Why: on a simulator dense with approaches whose stalls end the episode, PPO raises the passes
//! of its *sampled* policy (exploration noise included) several-fold while its deterministic
//! mean still stops behind every obstacle (docs/lap-target.md). The passing behaviour lives in
//! the noise. This collects the sampled policy's decisions through the runtime, keeps the
//! approaches that ended in a pass (and the decisions outside approaches), labels each with the
//! trajectory the cage actually executed (read back into the action space, `action_of`), and
//! fits the mean to them: filtered behaviour cloning of the policy's own successes (in the spirit
//! of self-imitation learning, Oh et al. 2018). Iterations aggregate their data.
//!
//! ```sh
//! cargo run --release -p egodrive-ppo --example self_imitation -- CONFIG POLICY ITERATIONS DECISIONS PASSES OUT
//! ```
//!
//! `OVERSAMPLE=k` repeats each decision of a successful approach k times per pass (default 4);
//! `KEEP=p` keeps each decision outside approaches with probability p (default 1).

use burn::optim::AdamConfig;
use burn::prelude::*;
use egodrive_ppo::config::TrainConfig;
use egodrive_ppo::exploration::ExplorationNoise;
use egodrive_ppo::imitation::{Demonstrations, action_of, clone_pass};
use egodrive_ppo::input::{ego_input, network_input};
use egodrive_ppo::model::ActorCritic;
use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::Command;
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata, WeightFile};
use egodrive_sim::VecEnv;
use rand::seq::SliceRandom;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;

#[path = "support/approach.rs"]
mod approach;
use approach::{AHEAD, in_path};

type Error = Box<dyn std::error::Error>;

/// The binary's allocator (see the dev-dependency's note).
#[global_allocator]
static ALLOCATOR: mimalloc::MiMalloc = mimalloc::MiMalloc;

/// Decisions kept for the fit: network inputs, labels, and whether each came from a pass.
#[derive(Default)]
struct Dataset {
    images: Vec<u8>,
    ego: Vec<f32>,
    labels: Vec<f32>,
    passing: Vec<bool>,
}

/// One agent's decisions of the approach in progress.
#[derive(Default)]
struct Pending {
    obstacle: Option<usize>,
    images: Vec<u8>,
    ego: Vec<f32>,
    labels: Vec<f32>,
}

fn export(model: &ActorCritic, cfg: &TrainConfig, it: usize) -> Result<Vec<u8>, Error> {
    let meta = PolicyMetadata {
        run_id: "self-imitation".into(),
        seed: cfg.seed,
        update: it as u32,
        hyperparameters: vec![],
        settings: Some(cfg.runtime_settings()),
    };
    Ok(model.valid().to_weight_file(&cfg.network, &meta).map_err(|e| format!("{e:?}"))?)
}

/// Runs the sampled policy of `weights` for `decisions` decisions from episodes seeded `seed`
/// and keeps what [`Dataset`] holds. Returns (approaches, passes).
fn collect(
    cfg: &TrainConfig,
    weights: &[u8],
    seed: u64,
    decisions: usize,
    keep: f64,
    data: &mut Dataset,
) -> Result<(usize, usize), Error> {
    let rt_cfg = RuntimeConfig { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
    let mut env = VecEnv::new(cfg.sim.clone())?;
    let agents = env.len();
    let mut runtimes = (0..agents)
        .map(|_| Runtime::new(weights, rt_cfg).map_err(|e| format!("{e:?}")))
        .collect::<Result<Vec<_>, _>>()?;
    env.reset(seed);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut noise =
        ExplorationNoise::new(agents, cfg.ppo.noise_correlation).with_knot_correlation(cfg.ppo.knot_noise_length);
    let mut pending: Vec<Pending> = (0..agents).map(|_| Pending::default()).collect();
    let mut commands = vec![Command::default(); agents];
    let (mut approaches, mut passes) = (0, 0);
    let d = cfg.network.downsample as usize;
    for _ in 0..decisions.div_ceil(agents) {
        let draws = noise.next(&mut rng).to_vec();
        for i in 0..agents {
            let obs = env.observations()[i].clone();
            runtimes[i].step(&obs, Mode::Sampled(draws[i]), obs.header.timestamp_ns, &mut commands[i]);
            let world = env.world();
            let me = &world.agents()[i];
            let p = &mut pending[i];
            if let Some(k) = p.obstacle {
                let ahead = world.obstacles().get(k).map(|o| world.track().delta_s(me.frenet.s, o.at.s));
                match ahead {
                    Some(x) if x < 0.0 => {
                        passes += 1;
                        data.images.append(&mut p.images);
                        data.ego.append(&mut p.ego);
                        data.passing.extend(std::iter::repeat_n(true, p.labels.len() / ACTION_DIM));
                        data.labels.append(&mut p.labels);
                        p.obstacle = None;
                    }
                    Some(x) if x <= AHEAD + 10.0 && me.vehicle.speed >= 0.3 => {}
                    // Stopped behind it, respawned or gone: not a pass.
                    _ => *p = Pending::default(),
                }
            }
            if p.obstacle.is_none()
                && let Some((k, _)) = in_path(world, i)
            {
                approaches += 1;
                p.obstacle = Some(k);
            }
            let label = action_of(&commands[i].trajectory, &cfg.sim.trajectory);
            let image = network_input(&obs, d);
            let ego = ego_input(&obs, cfg.network.ego_inputs as usize);
            if p.obstacle.is_some() {
                p.images.extend(image);
                p.ego.extend(ego);
                p.labels.extend(label);
            } else if me.vehicle.speed >= 0.3 && rng.random_bool(keep) {
                data.images.extend(image);
                data.ego.extend(ego);
                data.labels.extend(label);
                data.passing.push(false);
            }
        }
        for (i, s) in env.step(&commands)?.iter().enumerate() {
            if s.done() {
                noise.restart(i);
                pending[i] = Pending::default();
            }
        }
    }
    Ok((approaches, passes))
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "self_imitation CONFIG POLICY ITERATIONS DECISIONS PASSES OUT";
    let (Some(config), Some(policy), Some(iterations), Some(decisions), Some(passes), Some(out)) =
        (args.get(1), args.get(2), args.get(3), args.get(4), args.get(5), args.get(6))
    else {
        return Err(usage.into());
    };
    let (iterations, decisions, passes): (usize, usize, usize) =
        (iterations.parse()?, decisions.parse()?, passes.parse()?);
    let keep = std::env::var("KEEP").ok().and_then(|s| s.parse().ok()).unwrap_or(1.0f64).clamp(0.0, 1.0);
    let repeat = std::env::var("OVERSAMPLE").ok().and_then(|s| s.parse().ok()).unwrap_or(4usize).max(1);
    std::fs::create_dir_all(out)?;
    let cfg = TrainConfig::from_toml(&std::fs::read_to_string(config)?)?;
    cfg.check()?;
    let device = Device::flex().autodiff();
    let bytes = AlignedBytes::from_slice(&std::fs::read(policy)?);
    let file = WeightFile::parse(&bytes).map_err(|e| format!("{policy}: {e:?}"))?;
    let mut model = ActorCritic::from_weight_file(&file, &device);
    let mut optim = AdamConfig::new().with_epsilon(1e-5).init();
    let side = cfg.network.input_side();
    let mut data = Dataset::default();
    let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
    for it in 0..iterations {
        let weights = AlignedBytes::from_slice(&export(&model, &cfg, it)?);
        let t0 = std::time::Instant::now();
        let (approaches, passed) = collect(&cfg, &weights, 5000 + it as u64, decisions, keep, &mut data)?;
        let total = data.passing.len();
        let from_passes = data.passing.iter().filter(|p| **p).count();
        println!(
            "iter {it}: {approaches} approaches, {passed} passes in {decisions} sampled decisions ({:.1}s); data {total}, {from_passes} from passes",
            t0.elapsed().as_secs_f32()
        );
        let mut order: Vec<usize> =
            (0..total).flat_map(|j| std::iter::repeat_n(j, if data.passing[j] { repeat } else { 1 })).collect();
        let t1 = std::time::Instant::now();
        let demos = Demonstrations { images: &data.images, ego: &data.ego, labels: &data.labels, plans: &[], side };
        for e in 0..passes {
            order.shuffle(&mut rng);
            let (fitted, mse) = clone_pass(model, &mut optim, &demos, &order, 3e-4, &device);
            model = fitted;
            if e < 2 || e + 1 == passes || (e + 1) % 10 == 0 {
                println!("  epoch {e}: mse {mse:.5} ({:.1}s)", t1.elapsed().as_secs_f32());
            }
        }
        std::fs::write(format!("{out}/iter{it}.policy"), export(&model, &cfg, it + 1)?)?;
    }
    Ok(())
}
