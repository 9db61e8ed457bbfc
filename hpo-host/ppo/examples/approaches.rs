//! How a policy's approaches to an obstacle in its path end (issue #4's lap target).
//!
//! ```text
//! cargo run --release -p egodrive-ppo --example approaches -- CONFIG POLICY SEEDS [trace] [sampled]
//! ```
//!
//! Runs the deterministic policy (with `sampled`: the policy as it explores in training, its
//! mean plus σ times the trainer's exploration noise with `CONFIG`'s correlations, seeded by
//! the episode's seed) through the runtime, with `CONFIG`'s simulator and limits, on
//! the first `SEEDS` held-out seeds, every agent for the config's episode length. An approach
//! begins when an active obstacle is 0–30 m ahead of the car along the track and within 1.8 m
//! of it laterally, so that it stands in the car's path. It is followed whatever the car does
//! sideways, and ends as a pass (the obstacle falls behind the car), a stop (the car under 0.3 m/s with the obstacle within 15 m; the agent is
//! not followed further, since the cage holds it there), or with the episode (a termination is
//! counted). `trace` also prints agent 0's decisions during each approach: the six knots the
//! network planned (its mean), the last lateral knot, where the executed trajectory ends, the limit
//! repair's blend and the obstacle rule's stop distance.

use egodrive_ppo::config::TrainConfig;
use egodrive_ppo::eval::held_out_seeds;
use egodrive_ppo::exploration::ExplorationNoise;
use egodrive_runtime::{Knots, Mode, Runtime, RuntimeConfig};
use egodrive_shared::Command;
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::weights::AlignedBytes;
use egodrive_sim::VecEnv;
use rand::SeedableRng;

#[path = "support/approach.rs"]
mod approach;
use approach::{AHEAD, in_path};

type Error = Box<dyn std::error::Error>;

/// What the approaches came to, over all agents and seeds.
#[derive(Debug, Default)]
struct Tally {
    approaches: usize,
    passes: usize,
    stops: usize,
    terminated: usize,
    /// The repair's blend in every decision of an approach.
    blends: Vec<f32>,
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "approaches CONFIG POLICY SEEDS [trace] [sampled]";
    let (Some(config), Some(policy), Some(seeds)) = (args.get(1), args.get(2), args.get(3)) else {
        return Err(usage.into());
    };
    let cfg = TrainConfig::from_toml(&std::fs::read_to_string(config)?)?;
    cfg.check()?;
    let weights = AlignedBytes::from_slice(&std::fs::read(policy)?);
    let trace = args.iter().skip(4).any(|a| a == "trace");
    let sampled = args.iter().skip(4).any(|a| a == "sampled");
    let rt_cfg = RuntimeConfig { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
    let mut env = VecEnv::new(cfg.sim.clone())?;
    let agents = env.len();
    let mut runtimes = (0..agents)
        .map(|_| Runtime::new(&weights, rt_cfg).map_err(|e| format!("{policy}: {e:?}")))
        .collect::<Result<Vec<_>, _>>()?;
    let mut tally = Tally::default();
    for seed in held_out_seeds(seeds.parse()?) {
        env.reset(seed);
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(seed);
        let mut noise =
            ExplorationNoise::new(agents, cfg.ppo.noise_correlation).with_knot_correlation(cfg.ppo.knot_noise_length);
        let mut commands = vec![Command::default(); agents];
        // Per agent: the obstacle being approached, and whether the agent is no longer followed.
        let mut approaching: Vec<Option<usize>> = vec![None; agents];
        let mut finished = vec![false; agents];
        for step in 0..cfg.sim.max_episode_steps {
            let draws = noise.next(&mut rng).to_vec();
            for (i, (runtime, cmd)) in runtimes.iter_mut().zip(commands.iter_mut()).enumerate() {
                let obs = &env.observations()[i];
                let mode = if sampled { Mode::Sampled(draws[i]) } else { Mode::Deterministic };
                runtime.step(obs, mode, obs.header.timestamp_ns, cmd);
                if finished[i] {
                    continue;
                }
                let world = env.world();
                let me = &world.agents()[i];
                // An approach is followed until its obstacle is behind the car, whichever lane
                // the car is in by then: a lane change leaves the path before it passes.
                let ahead = |k: usize| world.obstacles().get(k).map(|o| world.track().delta_s(me.frenet.s, o.at.s));
                if let Some(k) = approaching[i] {
                    match ahead(k) {
                        Some(x) if x < 0.0 => {
                            tally.passes += 1;
                            approaching[i] = None;
                        }
                        Some(x) if x <= AHEAD + 10.0 => {}
                        // Respawned or gone.
                        _ => approaching[i] = None,
                    }
                }
                if approaching[i].is_none()
                    && let Some((k, _)) = in_path(world, i)
                {
                    tally.approaches += 1;
                    approaching[i] = Some(k);
                }
                let Some((k, x)) = approaching[i].and_then(|k| Some((k, ahead(k)?))) else { continue };
                tally.blends.push(cmd.safety.blend);
                if trace && i == 0 {
                    let planned = cmd.policy.mean[ACTION_DIM - 2] * cfg.sim.trajectory.lateral_range;
                    let end = cmd.trajectory.points[cmd.trajectory.points.len() - 1].y;
                    let knots = Knots::from_action(&cmd.policy.mean, &cfg.sim.trajectory);
                    let lateral: Vec<String> = knots.lateral.iter().map(|y| format!("{y:+.1}")).collect();
                    let speed: Vec<String> = knots.speed.iter().map(|v| format!("{v:.1}")).collect();
                    println!("   planned knots: lateral [{}] m, speed [{}] m/s", lateral.join(" "), speed.join(" "));
                    println!(
                        "seed {seed} t{step:4} ahead {x:5.1} m, d {:+.2}, obstacle d {:+.2}, v {:4.1} | \
                         last knot {planned:+.1} m, executed end y {end:+.2} m, blend {:.2}, stop {:.1} m",
                        me.frenet.d,
                        world.obstacles()[k].at.d,
                        me.vehicle.speed,
                        cmd.safety.blend,
                        cmd.safety.stop_distance
                    );
                }
                if me.vehicle.speed < 0.3 && x < 15.0 {
                    tally.stops += 1;
                    finished[i] = true;
                }
            }
            for (i, s) in env.step(&commands)?.iter().enumerate() {
                if s.done() {
                    noise.restart(i);
                }
                if s.done() && !finished[i] {
                    tally.terminated += usize::from(s.terminated);
                    finished[i] = true;
                }
            }
            if finished.iter().all(|f| *f) {
                break;
            }
        }
    }
    tally.blends.sort_by(f32::total_cmp);
    let mean = tally.blends.iter().sum::<f32>() / tally.blends.len().max(1) as f32;
    let median = tally.blends.get(tally.blends.len() / 2).copied().unwrap_or(0.0);
    println!(
        "approaches {}, passes {}, stops {}, terminated {}; blend while approaching: mean {mean:.3}, median {median:.3}",
        tally.approaches, tally.passes, tally.stops, tally.terminated
    );
    Ok(())
}
