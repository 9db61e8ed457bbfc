//! The scripted baseline: privileged ground truth in, trajectories through the same
//! controller out.
//!
//! Each decision it (1) picks a lane: it keeps its lane unless something blocks it within
//! `clear_distance`, then moves one lane over to the adjacent lane that is clear alongside
//! and farthest clear ahead; (2) picks a speed: cruise, capped by the lateral acceleration
//! the curvature allows and by what it needs to stop behind a blocker in its lane; (3) places
//! the six knots on a smooth blend from its current offset to the chosen lane centre, at the
//! distances its speed ramp covers, and expands them with the runtime's
//! [`expand`](egodrive_runtime::trajectory::expand), trying gentler speed ramps until the
//! controller's acceptance check passes.

use egodrive_runtime::speed::MonotoneSpeed;
use egodrive_runtime::trajectory::expand;
use egodrive_shared::dims::{ACTION_DIM, KNOTS};
use egodrive_shared::{Command, LateralFrame, Trajectory, TrajectoryConfig};

use super::{Driver, answer};
use crate::controller::check;
use crate::env::VecEnv;
use crate::track::Track;
use crate::world::World;

/// The baseline's tuning.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct BaselineConfig {
    /// Cruise speed, m/s. Default 18.
    pub cruise_speed: f32,
    /// Lateral acceleration it allows itself in turns, m/s². Default 2.5.
    pub max_lateral_accel: f32,
    /// How far ahead a blocker makes it change lanes, m. Default 70.
    pub clear_distance: f32,
    /// Gap kept to a blocker it has to stop behind, m. Default 15.
    pub stop_gap: f32,
    /// Lane-change length per unit speed, s (at least 25 m). Default 3.
    pub change_time: f32,
    /// Lateral margin added to the car's half width when judging whether something blocks a
    /// lane, m. Default 0.4.
    pub lateral_margin: f32,
    /// Deceleration it plans with before turns and blockers, m/s². Default 0.6.
    pub comfort_decel: f32,
    /// Share of the action's lateral range its path may use. Default 0.85.
    pub lateral_use: f32,
    /// Whether it sees obstacles and other cars. Default true; `false` makes a blind lane
    /// keeper (for collision tests and demonstrations).
    pub avoid_obstacles: bool,
    /// How far ahead of its front it knows of obstacles and cars, m. Default infinite (its
    /// path check looks 150 m ahead). A finite sight makes it a yardstick for a driver that
    /// sees only as far as a camera resolves obstacles (`examples/sight_limited_baseline.rs`);
    /// what is beside and behind it stays known, so the yardstick is an optimistic one.
    pub sight: f32,
}

impl Default for BaselineConfig {
    fn default() -> Self {
        Self {
            cruise_speed: 18.0,
            max_lateral_accel: 2.5,
            clear_distance: 70.0,
            stop_gap: 15.0,
            change_time: 3.0,
            lateral_margin: 0.4,
            comfort_decel: 0.6,
            lateral_use: 0.85,
            avoid_obstacles: true,
            sight: f32::INFINITY,
        }
    }
}

impl BaselineConfig {
    /// The yardstick for a camera driver (`examples/sight_limited_baseline.rs`): it knows of
    /// obstacles and cars only `sight` m ahead, cruises at `cruise` m/s, reacts as soon as it
    /// sees something, keeps a 5 m gap where it must stop (15 m with unlimited sight) and
    /// brakes as hard as its sight needs, between 0.6 and 3.5 m/s².
    pub fn sight_limited(sight: f32, cruise: f32) -> Self {
        let stop_gap = if sight.is_finite() { 5.0 } else { 15.0 };
        let room = (sight - stop_gap).max(1.0);
        Self {
            cruise_speed: cruise,
            clear_distance: sight.min(70.0),
            stop_gap,
            comfort_decel: (1.2 * cruise * cruise / (2.0 * room)).clamp(0.6, 3.5),
            sight,
            ..Self::default()
        }
    }
}

/// Speed ramps tried in turn, m/s² (the first that the controller accepts wins).
const RAMPS: [f32; 7] = [1.0, 0.7, 0.45, 0.3, 0.18, 0.1, 0.0];

/// Lane-change lengths tried in turn, as multiples of the nominal one.
const CHANGE_STRETCH: [f32; 3] = [1.0, 1.6, 2.5];

/// The scripted driver; it remembers each agent's chosen lane.
#[derive(Debug, Clone, Default)]
pub struct BaselineDriver {
    /// Tuning.
    pub config: BaselineConfig,
    lanes: Vec<Option<usize>>,
    direct_plans: u64,
}

/// The lane and speed the baseline chooses for a car ([`BaselineDriver::intent`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Intent {
    /// Index of the lane to drive in (0 the outermost).
    pub lane: usize,
    /// Speed to aim for, m/s.
    pub speed: f32,
}

/// `config` with ego-frame knots: unchanged if it has them, else the ego-frame lateral range
/// ([`TrajectoryConfig::ego_frame`]) with its knot timing and speed range.
pub fn ego_frame_of(config: &TrajectoryConfig) -> TrajectoryConfig {
    if config.lateral_frame == LateralFrame::EGO {
        *config
    } else {
        TrajectoryConfig { knot_dt: config.knot_dt, speed_range: config.speed_range, ..TrajectoryConfig::ego_frame() }
    }
}

/// Something ahead in a lane: distance from the car's front to its rear, m, and its speed.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Blocker {
    gap: f32,
    speed: f32,
}

impl BaselineDriver {
    /// A baseline with `config`.
    pub fn new(config: BaselineConfig) -> Self {
        Self { config, lanes: Vec::new(), direct_plans: 0 }
    }

    /// How many trajectories it had to build directly instead of through the runtime's
    /// action expansion.
    pub fn direct_plans(&self) -> u64 {
        self.direct_plans
    }

    /// The nearest thing ahead (from `behind` m behind the car's centre) in `lane`.
    fn blocker(&self, world: &World, agent: usize, lane: usize, behind: f32) -> Option<Blocker> {
        let track = world.track();
        let me = world.agents().get(agent)?;
        let params = &world.config().vehicle;
        let half_body = 0.5 * (params.front_overhang + params.rear_overhang);
        let centre = track.lane_offset(lane);
        let reach = params.half_width + self.config.lateral_margin;
        let mut best: Option<Blocker> = None;
        let mut consider = |s: f32, d: f32, half_len: f32, half_wid: f32, speed: f32| {
            if (d - centre).abs() >= reach + half_wid {
                return;
            }
            let gap = track.delta_s(me.frenet.s, s) - half_len - half_body;
            if gap > -behind && gap <= self.config.sight && best.is_none_or(|b| gap < b.gap) {
                best = Some(Blocker { gap, speed });
            }
        };
        for ob in world.obstacles().iter().filter(|o| o.active) {
            let (hl, hw, _) = ob.kind.dimensions();
            consider(ob.at.s, ob.at.d, hl, hw, ob.current_speed);
        }
        for (j, other) in world.agents().iter().enumerate() {
            if j != agent {
                consider(other.frenet.s, other.frenet.d, half_body, params.half_width, other.vehicle.speed);
            }
        }
        best
    }

    /// The nearest obstacle or car (up to 150 m ahead) that the car's body would touch when
    /// following `path`.
    fn blocker_on_path(&self, world: &World, agent: usize, path: &LateralPath) -> Option<Blocker> {
        if !self.config.avoid_obstacles {
            return None;
        }
        let track = world.track();
        let me = world.agents().get(agent)?;
        let params = &world.config().vehicle;
        let half_body = 0.5 * (params.front_overhang + params.rear_overhang);
        let mut best: Option<Blocker> = None;
        let mut consider = |s: f32, d: f32, half_len: f32, half_wid: f32, speed: f32| {
            let x = track.delta_s(me.frenet.s, s);
            if !(x > -(half_len + half_body) && x < 150.0 && x - half_len - half_body <= self.config.sight) {
                return;
            }
            // Offsets the body sweeps while passing it.
            let lo = path.at(x - half_len - half_body);
            let hi = path.at(x + half_len + half_body);
            let (a, b) = if lo < hi { (lo, hi) } else { (hi, lo) };
            // The safety margin fades for things already close: what the body clears
            // without it, it may creep past.
            let gap = x - half_len - half_body;
            let reach = params.half_width + 0.05 + self.config.lateral_margin * (gap / 10.0).clamp(0.0, 1.0);
            if d + half_wid + reach < a || d - half_wid - reach > b {
                return;
            }
            let gap = gap.max(0.0);
            if best.is_none_or(|bl| gap < bl.gap) {
                best = Some(Blocker { gap, speed });
            }
        };
        for ob in world.obstacles().iter().filter(|o| o.active) {
            let (hl, hw, _) = ob.kind.dimensions();
            consider(ob.at.s, ob.at.d, hl, hw, ob.current_speed);
        }
        for (j, other) in world.agents().iter().enumerate() {
            if j != agent {
                consider(other.frenet.s, other.frenet.d, half_body, params.half_width, other.vehicle.speed);
            }
        }
        best
    }

    fn clear_ahead(&self, world: &World, agent: usize, lane: usize) -> f32 {
        self.blocker(world, agent, lane, 0.0).map(|b| b.gap).unwrap_or(f32::INFINITY)
    }

    /// Whether `lane` is free beside the car: nothing in it from just behind the car (12 m
    /// behind for anything faster, which could run into it) to 10 m ahead of it.
    fn free_beside(&self, world: &World, agent: usize, lane: usize) -> bool {
        let track = world.track();
        let Some(me) = world.agents().get(agent) else { return false };
        let params = &world.config().vehicle;
        let half_body = 0.5 * (params.front_overhang + params.rear_overhang);
        let centre = track.lane_offset(lane);
        let reach = params.half_width + self.config.lateral_margin;
        let occupies = |s: f32, d: f32, half_len: f32, half_wid: f32, speed: f32| {
            if (d - centre).abs() >= reach + half_wid {
                return false;
            }
            let x = track.delta_s(me.frenet.s, s);
            // Anything faster must not reach the car within 3 s.
            let closing = speed - me.vehicle.speed;
            let back = if closing > 0.5 { (3.0 * closing).max(12.0) } else { 1.0 };
            x + half_len > -half_body - back && x - half_len < half_body + 10.0
        };
        let obstacles = world.obstacles().iter().filter(|o| o.active).any(|o| {
            let (hl, hw, _) = o.kind.dimensions();
            occupies(o.at.s, o.at.d, hl, hw, o.current_speed)
        });
        let cars = world.agents().iter().enumerate().any(|(j, other)| {
            if j == agent {
                return false;
            }
            let here = occupies(other.frenet.s, other.frenet.d, half_body, params.half_width, other.vehicle.speed);
            // A car drifting towards the lane claims it already (where it will be in 2 s); two
            // cars merging into one lane at once are sorted by agent index, lower first.
            let rel = crate::track::wrap_angle(other.vehicle.pose.yaw - track.pose(other.frenet.s, other.frenet.d).yaw);
            let soon = other.frenet.d + 2.0 * other.vehicle.speed * rel.sin();
            let merging =
                j < agent && occupies(other.frenet.s, soon, half_body, params.half_width, other.vehicle.speed);
            here || merging
        });
        !obstacles && !cars
    }

    fn choose_lane(&mut self, world: &World, agent: usize) -> usize {
        let track = world.track();
        let Some(me) = world.agents().get(agent) else { return 0 };
        let current = track.nearest_lane(me.frenet.d);
        let mut lane = self.lanes.get(agent).copied().flatten().unwrap_or(current);
        let mut changing = lane != current;
        // A lane change that has not yet left the current lane is called off if the target
        // lane stops being free (e.g. something faster comes up from behind in it).
        let offset = (me.frenet.d - track.lane_offset(current)).abs();
        if changing && offset < 0.25 * track.layout().lane_width && !self.free_beside(world, agent, lane) {
            lane = current;
            changing = false;
        }
        let ahead = self.clear_ahead(world, agent, lane);
        if !changing && ahead < self.config.clear_distance && self.config.avoid_obstacles {
            let mut best = (ahead, lane);
            for candidate in [current.wrapping_sub(1), current + 1] {
                if candidate < track.lanes() && self.free_beside(world, agent, candidate) {
                    let clear = self.clear_ahead(world, agent, candidate);
                    if clear > best.0 + 5.0 {
                        best = (clear, candidate);
                    }
                }
            }
            lane = best.1;
        }
        if let Some(slot) = self.lanes.get_mut(agent) {
            *slot = Some(lane);
        }
        lane
    }

    /// The speed to aim for along `path`, and the distance to stop within. With `ranged`, the
    /// speed also keeps a bend's sideways offset over the horizon within the ego-frame knots'
    /// lateral range (the baseline's own plans); lane-relative knots need no such limit.
    fn target_speed(&self, world: &World, agent: usize, path: &LateralPath, ranged: bool) -> (f32, Option<f32>) {
        let track = world.track();
        let Some(me) = world.agents().get(agent) else { return (0.0, None) };
        let mut v = self.config.cruise_speed;
        let mut stop_within = None;
        let cfg = &ego_frame_of(&world.config().trajectory);
        let horizon = KNOTS as f32 * cfg.knot_dt;
        // Turns within braking reach: keep the lateral acceleration comfortable, and keep the
        // curve's sideways offset over the horizon (x²κ/2 at x = v·horizon) inside the action's
        // lateral range; brake towards such a limit at the comfortable deceleration.
        for k in 0..=40 {
            let ahead = 5.0 * k as f32;
            let kappa = track.curvature(me.frenet.s + ahead, me.frenet.d).abs();
            if kappa > 0.0 {
                let by_accel = (self.config.max_lateral_accel / kappa).sqrt();
                let by_range = (2.0 * self.config.lateral_use * cfg.lateral_range / kappa).sqrt() / horizon;
                let v_turn = if ranged { by_accel.min(by_range) } else { by_accel };
                v = v.min((v_turn * v_turn + 2.0 * self.config.comfort_decel * ahead).sqrt());
            }
        }
        // Stop behind the nearest thing on the planned path.
        if let Some(b) = self.blocker_on_path(world, agent, path) {
            let room = (b.gap - self.config.stop_gap).max(0.0);
            v = v.min((b.speed * b.speed + 2.0 * self.config.comfort_decel * room).sqrt());
            if b.speed < 0.5 {
                stop_within = Some((b.gap - 2.0).max(0.0));
            }
        }
        (v.max(0.0), stop_within)
    }

    /// What the baseline would do with agent `agent` now: the lane it chooses and the speed it
    /// aims for (0 where it would stop behind something), from the simulator's ground truth.
    pub fn intent(&mut self, world: &World, agent: usize) -> Intent {
        let Some(me) = world.agents().get(agent) else { return Intent { lane: 0, speed: 0.0 } };
        let lane = self.choose_lane(world, agent);
        let track = world.track();
        let pose = me.vehicle.pose;
        let rear = track.project(pose.x, pose.y);
        let relative = crate::track::wrap_angle(pose.yaw - track.pose(rear.s, rear.d).yaw);
        // The lateral path `plan_with_action` would plan, for the speed it would aim at.
        let mut length = (self.config.change_time * me.vehicle.speed.max(5.0)).max(25.0);
        let current = track.nearest_lane(me.frenet.d);
        if lane != current {
            let room = self.clear_ahead(world, agent, current);
            length = length.min((room + 2.0).max(14.0));
        }
        let m0 = relative.clamp(-0.3, 0.3).tan();
        let path = LateralPath { d0: me.frenet.d, m0, goal: track.lane_offset(lane), length };
        let ranged = world.config().trajectory.lateral_frame == LateralFrame::EGO;
        let (speed, _) = self.target_speed(world, agent, &path, ranged);
        Intent { lane, speed }
    }

    /// The baseline's trajectory for agent `agent` (ego frame of its current observation).
    pub fn plan(&mut self, world: &World, agent: usize) -> Trajectory {
        self.plan_with_action(world, agent).0
    }

    /// The baseline's trajectory for agent `agent`, and the action it expanded it from, when
    /// it came from the runtime's action expansion (None for the plans it builds directly:
    /// braking, and manoeuvres the spline cannot express). Imitation labels with that action:
    /// reading it back off the trajectory at the knot times is only a projection, off by up
    /// to 0.027 of the range on 1,500 of its plans (hpo-host/ppo/tests/imitation.rs).
    pub fn plan_with_action(&mut self, world: &World, agent: usize) -> (Trajectory, Option<[f32; ACTION_DIM]>) {
        let n = world.agents().len();
        if self.lanes.len() != n {
            self.lanes = vec![None; n];
        }
        let Some(me) = world.agents().get(agent) else { return (Trajectory::default(), None) };
        // A new episode forgets the lane.
        if me.episode.steps == 0
            && let Some(slot) = self.lanes.get_mut(agent)
        {
            *slot = None;
        }
        let lane = self.choose_lane(world, agent);
        let track = world.track();
        let pose = me.vehicle.pose;
        let v0 = me.vehicle.speed;
        let rear = track.project(pose.x, pose.y);
        let goal = track.lane_offset(lane);
        // The baseline plans in the ego frame whatever the world's policies use (its actions
        // label imitation in that frame: `ego_frame_of`).
        let cfg = &ego_frame_of(&world.config().trajectory);
        let limits = &world.config().controller;
        let mut base_len = (self.config.change_time * v0.max(5.0)).max(25.0);
        // A lane change around something close ahead must be completed before reaching it.
        let current = track.nearest_lane(me.frenet.d);
        if lane != current {
            let room = self.clear_ahead(world, agent, current);
            base_len = base_len.min((room + 2.0).max(14.0));
        }
        // The path leaves along the car's heading relative to the lane (slope m0 = dd/dx), so
        // the trajectory starts without a curvature jump.
        let relative = crate::track::wrap_angle(pose.yaw - track.pose(rear.s, rear.d).yaw);
        let m0 = relative.clamp(-0.3, 0.3).tan();
        let path = LateralPath { d0: me.frenet.d, m0, goal, length: base_len };
        let (v_target, stop_within) = self.target_speed(world, agent, &path, true);
        let braking = v_target < v0 - 0.5;
        let (mut last, mut last_action) = (Trajectory::default(), None);
        // The direct builder: braking tries it first (the action expansion's ramps end in a
        // jerk spike where they meet the target, which caps its braking near a stop); otherwise
        // it is the fallback when the runtime's spline cannot express the manoeuvre within the
        // controller's ranges (typically a lane change at low speed, where its knots crowd and
        // dκ/ds grows). It follows the same lateral plan.
        let start = LateralPath { d0: rear.d, ..path };
        let speed = SpeedGoal { v0, a0: me.vehicle.accel, target: v_target, stop_within };
        let direct = || direct_trajectory(track, &pose, rear, &start, &speed, cfg);
        if braking {
            self.direct_plans += 1;
            let t = direct();
            if check(&t, v0, limits).is_ok() {
                return (t, None);
            }
            last = t;
        }
        for &stretch in &CHANGE_STRETCH {
            let change_len = base_len * stretch;
            for ramp in RAMPS {
                // Holding the speed is no answer when the target is elsewhere (from standstill
                // it would accept standing still for ever).
                if ramp == 0.0 && (v_target - v0).abs() > 0.5 {
                    continue;
                }
                let mut speeds = [0.0f32; KNOTS + 1];
                speeds[0] = v0;
                for (k, v) in speeds.iter_mut().enumerate().skip(1) {
                    let t = k as f32 * cfg.knot_dt;
                    let dv = (v_target - v0).clamp(-ramp * t, ramp * t);
                    *v = (v0 + dv).clamp(0.0, cfg.speed_range);
                }
                let profile = MonotoneSpeed::new(cfg.knot_dt, speeds);
                let mut action = [0.0f32; ACTION_DIM];
                for k in 0..KNOTS {
                    let x = profile.distance_at_knot(k + 1);
                    let d = blend(rear.d, m0, goal, change_len, x);
                    let y = lateral_at(track, &pose, rear.s, d, x);
                    action[2 * k] = (y / cfg.lateral_range).clamp(-1.0, 1.0);
                    action[2 * k + 1] = (speeds[k + 1] / cfg.speed_range * 2.0 - 1.0).clamp(-1.0, 1.0);
                }
                (last, last_action) = (expand(&action, v0, cfg), Some(action));
                if check(&last, v0, limits).is_ok() {
                    return (last, last_action);
                }
            }
        }
        if !braking {
            self.direct_plans += 1;
            let t = direct();
            if check(&t, v0, limits).is_ok() {
                return (t, None);
            }
        }
        log::debug!("baseline agent {agent}: no candidate passed the controller check");
        (last, last_action)
    }
}

/// The speed the direct builder aims for.
#[derive(Debug, Clone, Copy, PartialEq)]
struct SpeedGoal {
    /// Current speed, m/s.
    v0: f32,
    /// Current acceleration, m/s².
    a0: f32,
    /// Speed to approach, m/s.
    target: f32,
    /// Distance within which to stop, m (a standing blocker ahead).
    stop_within: Option<f32>,
}

/// The planned offset as a function of the distance ahead.
#[derive(Debug, Clone, Copy, PartialEq)]
struct LateralPath {
    d0: f32,
    m0: f32,
    goal: f32,
    length: f32,
}

impl LateralPath {
    fn at(&self, x: f32) -> f32 {
        blend(self.d0, self.m0, self.goal, self.length, x.max(0.0))
    }
}

/// Offset at distance `x` of a cubic Hermite from offset `d0` with slope `m0` to `goal` with
/// slope 0 over `length` (then `goal`): the shape of the baseline's lane changes.
pub fn blend(d0: f32, m0: f32, goal: f32, length: f32, x: f32) -> f32 {
    let u = (x / length).clamp(0.0, 1.0);
    let (u2, u3) = (u * u, u * u * u);
    let h00 = 2.0 * u3 - 3.0 * u2 + 1.0;
    let h10 = u3 - 2.0 * u2 + u;
    let h01 = -2.0 * u3 + 3.0 * u2;
    h00 * d0 + h10 * length * m0 + h01 * goal
}

/// A trajectory built directly: a jerk-limited approach to `v_target` along `path` (offset
/// from the rear axle's station `rear`), sampled on a fine polyline, heading, curvature and
/// dκ/ds from differences over 1 m windows, in the ego frame of `pose`.
fn direct_trajectory(
    track: &Track,
    pose: &crate::track::Pose,
    rear: crate::track::Frenet,
    path: &LateralPath,
    speed: &SpeedGoal,
    cfg: &egodrive_shared::TrajectoryConfig,
) -> Trajectory {
    let (v0, a0, v_target) = (speed.v0, speed.a0, speed.target);
    use egodrive_shared::dims::TRAJECTORY_POINTS;
    let point_dt = egodrive_runtime::trajectory::point_dt(cfg);
    // Speed profile: first-order approach (time constant 2 s) under accel and jerk limits.
    const FINE: usize = 8;
    let dt = point_dt / FINE as f32;
    let (mut v, mut a, mut s) = (v0.max(0.0), a0.clamp(-2.0, 1.5), 0.0f32);
    let mut kin = [(0.0f32, v, a, 0.0f32); TRAJECTORY_POINTS];
    for slot in kin.iter_mut().skip(1) {
        let mut jerk = 0.0;
        for _ in 0..FINE {
            let mut desired = (v_target - v) / 2.0;
            if let Some(stop) = speed.stop_within {
                // Stop before the blocker: the deceleration that stops in the room left.
                desired = desired.min(-v * v / (2.0 * (stop - s).max(0.5)));
            }
            let desired = desired.clamp(-4.0, 1.5);
            let step = (desired - a).clamp(-3.5 * dt, 2.5 * dt);
            jerk = step / dt;
            a += step;
            v += a * dt;
            if v <= 0.0 {
                v = 0.0;
                a = a.max(0.0);
            }
            s += v * dt;
        }
        *slot = (s, v, a, jerk);
    }
    // Dense polyline of the path by station.
    let total = s + 6.0;
    let h = 0.25f32;
    let n = ((total / h).ceil() as usize + 2).min(4000);
    let mut pts: Vec<(f32, f32)> = Vec::with_capacity(n);
    let mut arc: Vec<f32> = Vec::with_capacity(n);
    for k in 0..n {
        let sigma = k as f32 * h;
        let p = track.pose(rear.s + sigma, path.at(sigma));
        if let Some(&(px, py)) = pts.last() {
            let last = arc.last().copied().unwrap_or(0.0);
            arc.push(last + (p.x - px).hypot(p.y - py));
        } else {
            arc.push(0.0);
        }
        pts.push((p.x, p.y));
    }
    // Segment headings, unwrapped, placed at the segment midpoints; heading between them
    // is linear in arc length, so curvature differences stay smooth.
    let mut mids: Vec<(f32, f32)> = Vec::with_capacity(n);
    for k in 1..pts.len() {
        let (a, b) = (pts[k - 1], pts[k]);
        let mut theta = (b.1 - a.1).atan2(b.0 - a.0);
        if let Some(&(_, prev)) = mids.last() {
            theta = prev + crate::track::wrap_angle(theta - prev);
        }
        mids.push((0.5 * (arc[k - 1] + arc[k]), theta));
    }
    let locate = |at: f32| -> ((f32, f32), f32) {
        let at = at.clamp(0.0, arc.last().copied().unwrap_or(0.0));
        let k = arc.partition_point(|l| *l <= at).clamp(1, pts.len() - 1);
        let (a, b) = (pts[k - 1], pts[k]);
        let seg = (arc[k] - arc[k - 1]).max(1e-6);
        let u = ((at - arc[k - 1]) / seg).clamp(0.0, 1.0);
        let m = mids.partition_point(|(l, _)| *l <= at).clamp(1, mids.len().max(2) - 1);
        let theta = match (mids.get(m - 1), mids.get(m)) {
            (Some(&(l0, t0)), Some(&(l1, t1))) => t0 + (t1 - t0) * ((at - l0) / (l1 - l0).max(1e-6)).clamp(0.0, 1.0),
            (Some(&(_, t0)), None) => t0,
            _ => 0.0,
        };
        ((a.0 + u * (b.0 - a.0), a.1 + u * (b.1 - a.1)), theta)
    };
    let heading = |at: f32| locate(at).1;
    let w = 1.0f32;
    // Curvature centred on `at` (≥ w/2) over a window w.
    let kappa = |at: f32| (heading(at + 0.5 * w) - heading(at - 0.5 * w)) / w;
    let mut out = Trajectory::default();
    for (i, p) in out.points.iter_mut().enumerate() {
        let (si, vi, ai, ji) = kin[i];
        let ((wx, wy), theta) = locate(si);
        let (x, y) = pose.to_local(wx, wy);
        let centre = si.max(0.5 * w);
        let k = kappa(centre);
        let dk = (kappa(centre + w) - k) / w;
        p.x = x;
        p.y = y;
        p.heading = crate::track::wrap_angle(theta - pose.yaw);
        p.curvature = k;
        p.arc_length = si;
        p.dkappa_ds = dk;
        p.speed = vi;
        p.accel = ai;
        p.time = i as f32 * point_dt;
        p.jerk = ji;
    }
    out
}

pub use crate::lane::lateral_at;

impl Driver for BaselineDriver {
    fn drive(&mut self, env: &VecEnv, agent: usize) -> Command {
        let trajectory = self.plan(env.world(), agent);
        answer(&env.observations()[agent], trajectory)
    }
}

impl BaselineDriver {
    /// Commands for all agents (the [`Driver`] method, without importing the trait).
    pub fn commands(&mut self, env: &VecEnv) -> Vec<Command> {
        Driver::commands(self, env)
    }
}
