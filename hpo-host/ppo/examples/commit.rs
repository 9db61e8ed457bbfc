//! How far a policy would get if every lane change it leans towards were driven in full
//! (issue #4's lap target): a probe of whether its stops come from hedged decisions.
//!
//! ```text
//! cargo run --release -p egodrive-ppo --example commit -- CONFIG POLICY SEEDS THETA [CHANGE_TIME]
//! ```
//!
//! Runs the deterministic policy through the runtime on `eval`'s first `SEEDS` held-out seeds
//! and summarises the episodes as `egodrive-hpo eval` does. At each decision it measures the
//! policy's lean: how far the last lateral knot lies from the centre of the car's lane
//! towards an adjacent lane's centre, at that knot's distance ahead (0 = keeping the lane,
//! 1 = the whole change). Where the lean exceeds `THETA`, the lateral knots are replaced by
//! the scripted baseline's full lane change to that lane (a cubic blend over `CHANGE_TIME` s at
//! the car's speed, at least 20 m; default 3 s), and that change is held until the car is
//! within 0.3 m of the lane's centre. The speed knots stay the policy's, and the replaced action
//! reaches the runtime as sampled-mode noise, so the cage and the controller judge it as they
//! judge the policy's own.
//!
//! The probe reads the lanes' geometry from the simulator (an oracle), which the runtime does
//! not have. With `EGO_ONLY=1` it estimates the lane-keeping path from the yaw rate and dead-
//! reckons the change instead, as a runtime could without a map (lane width 3.5 m).

use egodrive_ppo::config::TrainConfig;
use egodrive_ppo::eval::{PolicyEvaluation, held_out_seeds};
use egodrive_runtime::speed::MonotoneSpeed;
use egodrive_runtime::{Knots, Mode, Runtime, RuntimeConfig};
use egodrive_shared::dims::{ACTION_DIM, KNOTS};
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{Command, TrajectoryConfig};
use egodrive_sim::VecEnv;
use egodrive_sim::drivers::Driver;
use egodrive_sim::drivers::baseline::{blend, lateral_at};
use egodrive_sim::track::wrap_angle;

type Error = Box<dyn std::error::Error>;

/// Lane width the ego-only estimate assumes, m.
const LANE_WIDTH: f32 = 3.5;

/// Forward distance of each knot along the policy's own speed plan.
fn knot_distances(knots: &Knots, v0: f32, cfg: &TrajectoryConfig) -> [f32; KNOTS] {
    let mut v = [v0; KNOTS + 1];
    for (slot, s) in v.iter_mut().skip(1).zip(&knots.speed) {
        *slot = *s;
    }
    let profile = MonotoneSpeed::new(cfg.knot_dt, v);
    core::array::from_fn(|k| profile.distance_at_knot(k + 1))
}

/// A lane change held by the ego-only variant: side (+1 left), distance driven since it
/// began, heading to the road, lateral offset from the old lane's centre, road curvature.
#[derive(Debug, Clone, Copy)]
struct Latch {
    side: f32,
    driven: f32,
    heading: f32,
    offset: f32,
    curvature: f32,
}

/// The policy with its leaning decisions committed.
struct Committing<'w> {
    /// Gives the policy's mean (its cage's outcome is not used).
    peek: Runtime<'w>,
    /// Acts.
    act: Runtime<'w>,
    theta: f32,
    change_time: f32,
    ego_only: bool,
    /// Per agent: the lane being changed to (oracle variant).
    target: Vec<Option<usize>>,
    /// Per agent: the change being held (ego-only variant).
    latch: Vec<Option<Latch>>,
    committed: usize,
    decisions: usize,
}

impl Committing<'_> {
    fn change_length(&self, v0: f32) -> f32 {
        (self.change_time * v0.max(5.0)).max(20.0)
    }

    /// Lateral knots (m) of the committed change, if one is held: the oracle variant.
    fn oracle(&mut self, env: &VecEnv, agent: usize, knots: &Knots) -> Option<[f32; KNOTS]> {
        let world = env.world();
        let (track, me) = (world.track(), world.agents().get(agent)?);
        let pose = me.vehicle.pose;
        let rear = track.project(pose.x, pose.y);
        let v0 = me.vehicle.speed.max(0.0);
        let xs = knot_distances(knots, v0, &world.config().trajectory);
        let slot = self.target.get_mut(agent)?;
        if me.episode.steps == 0 || slot.is_some_and(|t| (rear.d - track.lane_offset(t)).abs() < 0.3) {
            *slot = None;
        }
        if slot.is_none() {
            let current = track.nearest_lane(rear.d);
            let x = xs[KNOTS - 1];
            let keep = lateral_at(track, &pose, rear.s, track.lane_offset(current), x);
            let planned = knots.lateral[KNOTS - 1];
            let mut best = (self.theta, None);
            for lane in [current.wrapping_sub(1), current + 1].into_iter().filter(|l| *l < track.lanes()) {
                let lean = (planned - keep) / (lateral_at(track, &pose, rear.s, track.lane_offset(lane), x) - keep);
                if lean > best.0 {
                    best = (lean, Some(lane));
                }
            }
            *slot = best.1;
        }
        let target = (*slot)?;
        let m0 = wrap_angle(pose.yaw - track.pose(rear.s, rear.d).yaw).clamp(-0.3, 0.3).tan();
        let length = self.change_length(v0);
        Some(xs.map(|x| {
            let d = blend(rear.d, m0, track.lane_offset(target), length, x);
            lateral_at(track, &pose, rear.s, d, x)
        }))
    }

    /// The same from the ego state alone: the lane-keeping path is the arc of the yaw rate.
    fn ego_only(&mut self, env: &VecEnv, agent: usize, knots: &Knots) -> Option<[f32; KNOTS]> {
        let world = env.world();
        let obs = env.observations().get(agent)?;
        let dt = 1.0 / world.config().decision_hz as f32;
        let v0 = obs.ego.speed.max(0.0);
        let xs = knot_distances(knots, v0, &world.config().trajectory);
        let length = self.change_length(v0);
        let restart = world.agents().get(agent)?.episode.steps == 0;
        let slot = self.latch.get_mut(agent)?;
        if restart {
            *slot = None;
        }
        // Advance a held change by one decision period.
        *slot = slot.and_then(|l| {
            let heading = l.heading + (obs.ego.yaw_rate - v0 * l.curvature) * dt;
            let next = Latch { driven: l.driven + v0 * dt, heading, offset: l.offset + v0 * heading.sin() * dt, ..l };
            (next.driven < length).then_some(next)
        });
        if slot.is_none() {
            let curvature = obs.ego.yaw_rate / v0.max(1.0);
            let x = xs[KNOTS - 1];
            let lean = (knots.lateral[KNOTS - 1] - 0.5 * curvature * x * x) / LANE_WIDTH;
            if lean.abs() > self.theta {
                *slot = Some(Latch { side: lean.signum(), driven: 0.0, heading: 0.0, offset: 0.0, curvature });
            }
        }
        let l = (*slot)?;
        Some(xs.map(|x| {
            let goal = blend(0.0, 0.0, l.side * LANE_WIDTH, length, l.driven + x);
            goal - l.offset - x * l.heading.tan() + 0.5 * l.curvature * x * x
        }))
    }
}

impl Driver for Committing<'_> {
    fn drive(&mut self, env: &VecEnv, agent: usize) -> Command {
        let Some(obs) = env.observations().get(agent) else { return Command::default() };
        let mut cmd = Command::default();
        self.peek.step(obs, Mode::Deterministic, obs.header.timestamp_ns, &mut cmd);
        let (mean, log_std) = (cmd.policy.mean, cmd.policy.log_std);
        let cfg = env.config().trajectory;
        let knots = Knots::from_action(&mean, &cfg);
        if self.target.len() != env.len() {
            self.target = vec![None; env.len()];
            self.latch = vec![None; env.len()];
        }
        let change = if self.ego_only { self.ego_only(env, agent, &knots) } else { self.oracle(env, agent, &knots) };
        self.decisions += 1;
        let mut action = mean;
        if let Some(lateral) = change {
            self.committed += 1;
            for (a, y) in action.iter_mut().step_by(2).zip(lateral) {
                *a = (y / cfg.lateral_range).clamp(-1.0, 1.0);
            }
        }
        // The action as sampled-mode noise around the mean, so it takes the policy's own path
        // through the cage.
        let noise: [f32; ACTION_DIM] = core::array::from_fn(|i| (action[i] - mean[i]) / log_std[i].exp());
        let mut out = Command::default();
        self.act.step(obs, Mode::Sampled(noise), obs.header.timestamp_ns, &mut out);
        out
    }
}

fn main() -> Result<(), Error> {
    let args: Vec<String> = std::env::args().collect();
    let usage = "commit CONFIG POLICY SEEDS THETA [CHANGE_TIME]";
    let (Some(config), Some(policy), Some(seeds), Some(theta)) = (args.get(1), args.get(2), args.get(3), args.get(4))
    else {
        return Err(usage.into());
    };
    let cfg = TrainConfig::from_toml(&std::fs::read_to_string(config)?)?;
    cfg.check()?;
    let weights = AlignedBytes::from_slice(&std::fs::read(policy)?);
    let seeds = held_out_seeds(seeds.parse()?);
    let theta: f32 = theta.parse()?;
    let change_time: f32 = args.get(5).map(|s| s.parse()).transpose()?.unwrap_or(3.0);
    let rt_cfg = RuntimeConfig { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
    let runtime = || Runtime::new(&weights, rt_cfg).map_err(|e| format!("{policy}: {e:?}"));
    let mut env = VecEnv::new(cfg.sim.clone())?;
    let mut driver = Committing {
        peek: runtime()?,
        act: runtime()?,
        theta,
        change_time,
        ego_only: std::env::var("EGO_ONLY").is_ok_and(|v| v == "1"),
        target: Vec::new(),
        latch: Vec::new(),
        committed: 0,
        decisions: 0,
    };
    let summary = egodrive_sim::eval::evaluate(&mut env, &mut driver, &seeds)?;
    let ev = PolicyEvaluation::from_summary(&seeds, &summary);
    println!(
        "lean > {theta}, {change_time} s changes{}: return {:.1}, laps {:.1} %, collisions {:.1} %, off-road {:.1} %, \
         distance {:.0} m; a change held in {:.1} % of decisions",
        if driver.ego_only { " (ego-only)" } else { "" },
        ev.mean_return,
        100.0 * ev.lap_completion_rate,
        100.0 * ev.collision_rate,
        100.0 * ev.off_road_rate,
        ev.mean_distance,
        100.0 * driver.committed as f32 / driver.decisions.max(1) as f32
    );
    Ok(())
}
