//! Where a policy's collisions happen (issue #4's lap target).
//!
//! ```text
//! cargo run --release -p egodrive-ppo --example collisions -- CONFIG POLICY SEEDS
//! ```
//!
//! Runs the deterministic policy through the runtime, as `eval` does, on the first `SEEDS`
//! held-out seeds. For each collision it prints the decision before it: the car's speed and
//! offset from its lane's centre, the nearest active obstacle within 15 m along the track (kind,
//! how far ahead, its lateral offset from the car, its speed) and the nearest other car. It
//! also says whether the car stood still (under 0.3 m/s) in the 20 s before, as a stop behind
//! an obstacle leaves it. At the end it counts the collisions by obstacle kind
//! and other cars, after a standstill or not, and while changing lanes or not.
//!
//! With `TRACE=N` in the environment it also prints each colliding car's last `N` decisions:
//! its speed and acceleration, the rules the cage applied and the stop distance it imposed,
//! the plan's speed one point ahead, and the controller's verdict. (That is how the creep into
//! obstacles after a stop was traced to the car controller, not the cage: every decision the
//! cage planned a stop, and the car rolled on.)
//!
//! With `OFF_ROAD=1` it reports each exit from the road the same way, and each traced decision
//! also shows the car's lane and lateral offset, the plan the network chose and every plan's
//! score (a network of three plans: keep, change to the higher-index lane, to the lower).

use egodrive_ppo::config::TrainConfig;
use egodrive_ppo::eval::held_out_seeds;
use egodrive_runtime::{Mode, Policy, Runtime, RuntimeConfig, Scratch};
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::weights::{AlignedBytes, WeightFile};
use egodrive_shared::{Command, SafetyRule};
use egodrive_sim::{AgentStep, VecEnv, World};
use std::collections::{BTreeMap, VecDeque};

type Error = Box<dyn std::error::Error>;

/// A collision within this many decisions of a standstill (20 s at 10 Hz) counts as one
/// after a standstill.
const STOOD_WITHIN: u32 = 200;

/// What surrounded one car in the decision before a collision.
#[derive(Debug, Clone, Default)]
struct Scene {
    speed: f32,
    accel: f32,
    lane_offset: f32,
    lane: usize,
    d: f32,
    /// The car's heading minus the road's, rad (positive: towards the infield).
    heading_error: f32,
    obstacle: Option<(String, f32, f32, f32)>,
    other_car: Option<(f32, f32)>,
}

fn scene(world: &World, i: usize) -> Scene {
    let (track, me) = (world.track(), &world.agents()[i]);
    let lane = track.nearest_lane(me.frenet.d);
    let obstacle = world
        .obstacles()
        .iter()
        .filter(|o| o.active)
        .map(|o| (o, track.delta_s(me.frenet.s, o.at.s)))
        .filter(|(_, x)| x.abs() < 15.0)
        .min_by(|a, b| a.1.abs().total_cmp(&b.1.abs()))
        .map(|(o, x)| (format!("{:?}", o.kind), x, o.at.d - me.frenet.d, o.current_speed));
    let other_car = world
        .agents()
        .iter()
        .enumerate()
        .filter(|(j, _)| *j != i)
        .map(|(_, a)| (track.delta_s(me.frenet.s, a.frenet.s), a.frenet.d - me.frenet.d))
        .filter(|(x, _)| x.abs() < 15.0)
        .min_by(|a, b| a.0.abs().total_cmp(&b.0.abs()));
    Scene {
        speed: me.vehicle.speed,
        accel: me.vehicle.accel,
        lane_offset: me.frenet.d - track.lane_offset(lane),
        lane,
        d: me.frenet.d,
        heading_error: egodrive_sim::track::wrap_angle(me.vehicle.pose.yaw - track.pose(me.frenet.s, me.frenet.d).yaw),
        obstacle,
        other_car,
    }
}

/// One decision of a traced car: its state, what the cage did, and what the controller did.
fn decision(step: u32, scene: &Scene, cmd: &Command, outcome: &AgentStep, plan: &str) -> String {
    let rules: Vec<String> = SafetyRule::ALL
        .iter()
        .filter(|r| cmd.safety.flags.contains(**r) && **r != SafetyRule::ActionClamped)
        .map(|r| format!("{r:?}"))
        .collect();
    let ahead = cmd.trajectory.points.get(1).map_or(f32::NAN, |p| p.speed);
    format!(
        "t{step:4}: {:.3} m/s, {:+.3} m/s², lane {} d {:+.2} m heading {:+.1}°{plan}; executed y [{}] m; cage {} (stop in {:.2} m); plan {:.3} m/s one point ahead; {:?}",
        scene.speed,
        scene.accel,
        scene.lane,
        scene.d,
        scene.heading_error.to_degrees(),
        cmd.trajectory.points.iter().step_by(4).map(|p| format!("{:+.1}", p.y)).collect::<Vec<_>>().join(" "),
        if rules.is_empty() { "-".to_string() } else { rules.join("+") },
        cmd.safety.stop_distance,
        ahead,
        outcome.controller
    )
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    let (Some(config), Some(policy), Some(seeds)) = (args.get(1), args.get(2), args.get(3)) else {
        return Err("collisions CONFIG POLICY SEEDS".into());
    };
    let cfg = TrainConfig::from_toml(&std::fs::read_to_string(config)?)?;
    cfg.check()?;
    let weights = AlignedBytes::from_slice(&std::fs::read(policy)?);
    let rt_cfg = RuntimeConfig { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
    let mut env = VecEnv::new(cfg.sim.clone())?;
    let agents = cfg.sim.agents;
    let mut runtimes = (0..agents)
        .map(|_| Runtime::new(&weights, rt_cfg).map_err(|e| format!("{policy}: {e:?}")))
        .collect::<Result<Vec<_>, _>>()?;
    let off_road = std::env::var("OFF_ROAD").is_ok_and(|v| v == "1");
    // A second copy of the network, to read which plan it chose (the command carries only the
    // chosen plan's knots).
    let file = WeightFile::parse(&weights).map_err(|e| format!("{policy}: {e:?}"))?;
    let (network, mut scratch) = (Policy::new(&file), Scratch::new());
    let trace: usize = std::env::var("TRACE").ok().map(|n| n.parse()).transpose()?.unwrap_or(0);
    let (mut episodes, mut by_what) = (0usize, BTreeMap::<String, [usize; 4]>::new());
    for seed in held_out_seeds(seeds.parse()?) {
        env.reset(seed);
        let mut commands = vec![Command::default(); agents];
        // The last decision each car stood still in.
        let (mut still_at, mut done) = (vec![None::<u32>; agents], vec![false; agents]);
        let mut recent = vec![VecDeque::<String>::new(); agents];
        for step in 0..cfg.sim.max_episode_steps {
            for (i, (runtime, cmd)) in runtimes.iter_mut().zip(commands.iter_mut()).enumerate() {
                let obs = &env.observations()[i];
                runtime.step(obs, Mode::Deterministic, obs.header.timestamp_ns, cmd);
            }
            let before: Vec<Scene> = (0..agents).map(|i| scene(env.world(), i)).collect();
            for (i, s) in before.iter().enumerate() {
                if s.speed < 0.3 {
                    still_at[i] = Some(step);
                }
            }
            let env_obs = if trace > 0 { env.observations().to_vec() } else { Vec::new() };
            for (i, s) in env.step(&commands)?.iter().enumerate() {
                if done[i] {
                    continue;
                }
                if trace > 0 {
                    let obs = &env_obs[i];
                    let fwd = network.forward(&obs.image, &obs.ego, &mut scratch);
                    let lateral = cfg.sim.trajectory.lateral_range;
                    let plan = if network.shape().plans > 1 {
                        let ends: Vec<String> =
                            fwd.plans.iter().map(|k| format!("{:+.1}", k[ACTION_DIM - 2] * lateral)).collect();
                        let scores: Vec<String> = fwd.scores.iter().map(|v| format!("{v:+.2}")).collect();
                        format!(", plan {} (scores {}, ends {} m)", fwd.plan, scores.join(" "), ends.join(" "))
                    } else {
                        format!(", ends {:+.1} m", fwd.mean[ACTION_DIM - 2] * lateral)
                    };
                    let line = decision(step, &before[i], &commands[i], s, &plan);
                    if recent[i].len() == trace {
                        recent[i].pop_front();
                    }
                    recent[i].push_back(line);
                }
                if s.collided || (off_road && s.off_road) {
                    let b = &before[i];
                    let changing = b.lane_offset.abs() > 0.5;
                    let stood = still_at[i].is_some_and(|t| step - t < STOOD_WITHIN);
                    let what = match (&b.obstacle, &b.other_car) {
                        _ if !s.collided => format!("off-road from lane {}", b.lane),
                        (Some((_, x, ..)), Some((y, _))) if y.abs() < x.abs() => "another car".to_string(),
                        (Some((kind, ..)), _) => kind.clone(),
                        (None, Some(_)) => "another car".to_string(),
                        (None, None) => "nothing within 15 m".to_string(),
                    };
                    let row = by_what.entry(what.clone()).or_default();
                    row[0] += 1;
                    row[1] += usize::from(stood);
                    row[2] += usize::from(changing);
                    row[3] += usize::from(b.speed < 1.0);
                    println!(
                        "seed {seed} agent {i} t{step:4}: {what}; speed {:.1} m/s, off its lane centre {:+.2} m, stood still in the 20 s before: {}; obstacle {:?}; other car {:?}",
                        b.speed, b.lane_offset, stood, b.obstacle, b.other_car
                    );
                    for line in recent[i].drain(..) {
                        println!("    {line}");
                    }
                }
                if s.done() {
                    recent[i].clear();
                    done[i] = true;
                    episodes += 1;
                }
            }
            if done.iter().all(|d| *d) {
                break;
            }
        }
        episodes += done.iter().filter(|d| !**d).count();
    }
    println!(
        "{episodes} episodes; collisions by what was hit: total, within 20 s of a standstill, off the lane centre by > 0.5 m, under 1 m/s"
    );
    for (what, [n, stood, changing, slow]) in &by_what {
        println!("  {what}: {n}, {stood}, {changing}, {slow}");
    }
    Ok(())
}
