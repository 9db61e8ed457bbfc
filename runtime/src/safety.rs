//! The safety cage (DESIGN §4): rules independent of the network, applied in order.
//!
//! 1. input validity — version, dimensions, finite and plausible ego state, age;
//! 2. action — finite, clamped into [−1, 1];
//! 3. trajectory limits — speed, acceleration, jerk, curvature, lateral acceleration v²κ,
//!    heading change; a violating plan is blended toward its smooth core, a constant-
//!    acceleration plan fitted to the same knots that, in the lane frame, shifts smoothly to
//!    the lane offset they aim at ([`Knots::lane_smoothed`]: a noisy lane change is
//!    executed, not erased) and otherwise holds a constant curvature ([`Knots::smoothed`])
//!    (bisection on the share kept, bounded), and verified;
//! 4. corridor — the car's body must stay on drivable pixels within stopping distance (its
//!    centre and sides at the reference point, the rear axle, and its front bumper's corners,
//!    which reach the edge first and are in view even at a standstill); a path that leaves them is
//!    first bent back onto them (the smallest bend, of a bounded set, that keeps the road and
//!    every limit); where no bend does, the car brakes before the edge along the bend that
//!    leaves the road least;
//! 5. obstacles — obstacle pixels across the front bumper along the path (the bumper line
//!    swept pixel by pixel, so a bicycle one pixel wide counts), within stopping distance or
//!    the TTC threshold, make the cage brake to stop before them;
//! 6. minimum-risk manoeuvre — a controlled stop along the current arc, when the input is
//!    stale or invalid, the action is not finite, or no repair satisfies the limits.
//!
//! Every rule that acts sets its [`SafetyRule`] flag. The invariant, tested over random and
//! adversarial inputs: every output satisfies every limit, or is the minimum-risk manoeuvre.

use egodrive_shared::camera::PixelPoint;
use egodrive_shared::dims::{ACTION_DIM, IMAGE_CHANNELS, IMAGE_HEIGHT, IMAGE_WIDTH};
use egodrive_shared::{
    CameraModel, Class, EgoState, LaneModel, LateralFrame, MESSAGE_VERSION, Observation, SafetyFlags, SafetyLimits,
    SafetyReport, SafetyRule, SegmentationImage, Trajectory, TrajectoryConfig, TrajectoryPoint,
};

use crate::approach::{ARC_SPEED, BUDGET_SCALES, approach, arc_curvature, arc_offsets};
use crate::lane::KnotFrame;
use crate::speed::{BrakingProfile, SpeedProfile};
use crate::spline::Path;
use crate::trajectory::{Knots, Plan, point_dt};

/// Bisection steps of the limit repair.
const REPAIR_STEPS: usize = 6;
/// Largest plausible ego speed, m/s; beyond it the input is invalid.
const MAX_PLAUSIBLE_SPEED: f32 = 100.0;
/// Largest plausible |acceleration|, m/s².
const MAX_PLAUSIBLE_ACCEL: f32 = 50.0;
/// Largest plausible |yaw rate|, rad/s.
const MAX_PLAUSIBLE_YAW_RATE: f32 = 10.0;
/// Largest plausible |steering angle|, rad.
const MAX_PLAUSIBLE_STEERING: f32 = 2.0;
/// Most ground points sampled across the bumper line of one path point.
const MAX_SWEEP_SAMPLES: usize = 32;
/// Lateral margin of the bumper sweep beyond the car's half width, m: a pixel shows what its
/// centre ray meets, so an obstacle overlapping the car's side by a sliver may be labelled
/// only on pixels just beyond it.
const SWEEP_MARGIN: f32 = 0.2;
/// Most ground lines across the car's width that [`SafetyCage::leaves_room`] tests at one path
/// point (a metre apart over a 3 s path at 8 m/s).
const MAX_ROOM_LINES: usize = 32;
/// Steps of the corridor bend: up to this many times [`BEND_STEP`] to either side.
const BEND_STEPS: usize = 12;
/// Smallest corridor bend, curvature added to the path, 1/m (0.06 at the most: a 17 m
/// radius, the tightest the lateral-acceleration limit allows at about 8 m/s).
const BEND_STEP: f32 = 0.005;
/// How much further the bent path must keep the road than the stopping distance, s of
/// travel at the current speed.
const BEND_LOOKAHEAD: f32 = 1.0;
/// The limits that depend on the speed profile alone.
const LONGITUDINAL: u32 = SafetyRule::SpeedLimit as u32 | SafetyRule::AccelLimit as u32 | SafetyRule::JerkLimit as u32;
/// Tolerance of the limit checks for float rounding.
const SLACK: f32 = 1e-3;

/// The cage's configuration: limits, the camera it reads pixels through, and the scaling
/// of the policy's action.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SafetyCage {
    /// Limits.
    pub limits: SafetyLimits,
    /// Camera model of the observation's image.
    pub camera: CameraModel,
    /// Action scaling and knot timing.
    pub trajectory: TrajectoryConfig,
}

/// A stop the image demands: the distance to stop within, m, and the rule that demands it.
type Stop = (f32, SafetyRule);

/// What rule 3 made of a plan ([`SafetyCage::repair_limits`]).
#[derive(Debug, Clone, Copy, PartialEq)]
struct LimitRepair {
    /// The knots kept: the plan's own, or a blend of them and their smooth core.
    knots: Knots,
    /// The plan built from `knots`.
    plan: Plan,
    /// `plan` sampled.
    trajectory: Trajectory,
    /// Share of the plan kept, 1 for a plan within every limit, 0 for its core.
    blend: f32,
    /// The limits the plan as made violated; none when `blend` is 1.
    violated: SafetyFlags,
    /// The frame `knots` are in: the observation's, or the ego frame where the repair fell
    /// back to the ego-frame arc.
    frame: KnotFrame,
}

/// What the lane-targets frame's approach made of the targets
/// ([`SafetyCage::approach_targets`]). One lives on the stack per step (no heap to box the
/// larger variant in).
#[allow(clippy::large_enum_variant)]
enum Approached {
    /// Knots for rule 3 to check (and repair, where they still break a limit).
    Knots(Knots),
    /// A slow car's arc, already within every limit.
    Arc(LimitRepair),
}

/// How a trajectory was produced.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Outcome {
    /// The policy's plan, untouched.
    Nominal,
    /// The policy's plan, repaired or braked by a rule.
    Intervened,
    /// The minimum-risk manoeuvre.
    MinimumRisk,
}

impl SafetyCage {
    /// Rule 1: the observation's validity and age at `now_ns` (in the lane frame, the lane
    /// model's too: without it no knot can be placed).
    pub fn check_input(&self, obs: &Observation, now_ns: u64) -> Result<(), SafetyRule> {
        let h = &obs.header;
        if h.version != MESSAGE_VERSION
            || h.height as usize != IMAGE_HEIGHT
            || h.width as usize != IMAGE_WIDTH
            || h.channels as usize != IMAGE_CHANNELS
        {
            return Err(SafetyRule::InputInvalid);
        }
        let e = &obs.ego;
        let plausible = |v: f32, max: f32| v.is_finite() && libm::fabsf(v) <= max;
        if !(plausible(e.speed, MAX_PLAUSIBLE_SPEED)
            && plausible(e.accel, MAX_PLAUSIBLE_ACCEL)
            && plausible(e.yaw_rate, MAX_PLAUSIBLE_YAW_RATE)
            && plausible(e.steering, MAX_PLAUSIBLE_STEERING))
        {
            return Err(SafetyRule::InputInvalid);
        }
        if self.trajectory.lateral_frame.is_lane_relative() && !obs.lane.is_plausible() {
            return Err(SafetyRule::InputInvalid);
        }
        let max_age_ns = (self.limits.max_observation_age as f64 * 1e9) as u64;
        for stamp in [h.timestamp_ns, e.timestamp_ns] {
            // From the future or too old: either way not a picture of now.
            if stamp > now_ns || now_ns - stamp > max_age_ns {
                return Err(SafetyRule::InputStale);
            }
        }
        Ok(())
    }

    /// Rule 3's check: the limits `traj` violates, starting from `v0`.
    pub fn limit_violations(&self, traj: &Trajectory, v0: f32) -> SafetyFlags {
        let l = &self.limits;
        let mut flags = SafetyFlags::NONE;
        let heading0 = traj.points[0].heading;
        for p in &traj.points {
            if !p.is_finite() {
                flags.insert(SafetyRule::LimitsUnsatisfiable);
                continue;
            }
            if p.speed > l.max_speed.max(v0) + SLACK || p.speed < -SLACK {
                flags.insert(SafetyRule::SpeedLimit);
            }
            if p.accel > l.max_accel + SLACK || p.accel < -l.max_decel - SLACK {
                flags.insert(SafetyRule::AccelLimit);
            }
            if libm::fabsf(p.jerk) > l.max_jerk + SLACK {
                flags.insert(SafetyRule::JerkLimit);
            }
            let k = libm::fabsf(p.curvature);
            if k > l.max_curvature + SLACK || libm::fabsf(p.dkappa_ds) > l.max_curvature_rate + SLACK {
                flags.insert(SafetyRule::CurvatureLimit);
            }
            if p.speed * p.speed * k > l.max_lateral_accel + SLACK {
                flags.insert(SafetyRule::LateralAccelLimit);
            }
            if libm::fabsf(wrap_angle(p.heading - heading0)) > l.max_heading_change + SLACK {
                flags.insert(SafetyRule::HeadingLimit);
            }
        }
        flags
    }

    /// Rule 3: `knots` (offsets in `frame`) as a plan from `v0` within every limit. A plan
    /// that violates one is blended toward its smooth core by bisection on the share kept; an
    /// error carrying the limits the plan violated where every core violates them (the cage
    /// then falls back to the minimum-risk manoeuvre).
    ///
    /// In the ego frame the speeds and offsets are blended together toward the ego-frame arc
    /// ([`Knots::smoothed`]). In the lane frame they are repaired one after the other: first
    /// the speeds toward their constant-acceleration ramp, for the limits that depend on the
    /// speed profile alone (speed, acceleration, jerk), then the offsets toward the lane
    /// shift nearest them ([`Knots::lane_smoothed`], or the arc where that shift breaks a
    /// limit) for the rest. Why: a speed profile the jerk limit rejects says nothing about
    /// the lateral plan, and blending both together erased a lane change for a speed step
    /// (issue #48); the report's blend is the share of the offsets kept.
    fn repair_limits(&self, knots: &Knots, v0: f32, frame: &KnotFrame) -> Result<LimitRepair, SafetyFlags> {
        let cfg = &self.trajectory;
        let plan = Plan::from_knots(knots, v0, frame, cfg);
        let trajectory = plan.sample();
        let violated = self.limit_violations(&trajectory, v0);
        if violated.is_empty() {
            return Ok(LimitRepair { knots: *knots, plan, trajectory, blend: 1.0, violated, frame: *frame });
        }
        let build_in = |k: Knots, f: &KnotFrame| {
            let p = Plan::from_knots(&k, v0, f, cfg);
            let t = p.sample();
            (k, p, t)
        };
        let build = |k: Knots| build_in(k, frame);
        let ok = |t: &Trajectory, mask: u32| self.limit_violations(t, v0).0 & mask == 0;
        if let KnotFrame::Ego = frame {
            let reference = knots.smoothed(v0, frame, &self.limits, cfg);
            let blended = |lambda: f32| build(knots.blend(&reference, lambda));
            return self.bisect(blended, |t| ok(t, u32::MAX), violated, *frame).ok_or(violated);
        }
        // Stage 1: the speed profile alone.
        let mut kept = *knots;
        if violated.0 & LONGITUDINAL != 0 {
            // Only the core's speeds are blended toward: the ramp alone, not the whole arc.
            let ramp = Knots { lateral: knots.lateral, speed: knots.speed_core(v0, &self.limits, cfg).1 };
            let blended = |lambda: f32| build(knots.blend_speed(&ramp, lambda));
            kept = self.bisect(blended, |t| ok(t, LONGITUDINAL), violated, *frame).ok_or(violated)?.knots;
        }
        let (k1, p1, t1) = build(kept);
        if ok(&t1, u32::MAX) {
            return Ok(LimitRepair { knots: k1, plan: p1, trajectory: t1, blend: 1.0, violated, frame: *frame });
        }
        // Stage 2: the offsets, at those speeds, toward the lane shift nearest them.
        let shift = kept.lane_smoothed(v0, frame, &self.limits, cfg);
        let blended = |lambda: f32| build(kept.blend_lateral(&shift, lambda));
        if let Some(repair) = self.bisect(blended, |t| ok(t, u32::MAX), violated, *frame) {
            return Ok(repair);
        }
        // Where no shift keeps the limits (a slow car turned across its lane, say), the knots
        // as the ego frame places them, toward the ego-frame arc, as the ego frame repairs.
        let along = Plan::knot_distances(&kept, v0, cfg);
        let mut ego = kept;
        for (lateral, s) in ego.lateral.iter_mut().zip(along) {
            *lateral = frame.to_ego(s, *lateral)[1];
        }
        let arc = ego.smoothed(v0, &KnotFrame::Ego, &self.limits, cfg);
        let build_ego = |k: Knots| build_in(k, &KnotFrame::Ego);
        let blended = |lambda: f32| build_ego(ego.blend_lateral(&arc, lambda));
        self.bisect(blended, |t| ok(t, u32::MAX), violated, KnotFrame::Ego).ok_or(violated)
    }

    /// The largest share λ ∈ [0, 1] (by [`REPAIR_STEPS`] bisection steps) whose `candidate`
    /// `passes`, as a repair of a plan that violated `violated`; `None` when λ = 0 fails too.
    fn bisect(
        &self,
        candidate: impl Fn(f32) -> (Knots, Plan, Trajectory),
        passes: impl Fn(&Trajectory) -> bool,
        violated: SafetyFlags,
        frame: KnotFrame,
    ) -> Option<LimitRepair> {
        let (k0, p0, t0) = candidate(0.0);
        if !passes(&t0) {
            return None;
        }
        let mut best = LimitRepair { knots: k0, plan: p0, trajectory: t0, blend: 0.0, violated, frame };
        let (mut lo, mut hi) = (0.0f32, 1.0f32);
        for _ in 0..REPAIR_STEPS {
            let mid = 0.5 * (lo + hi);
            let (k, p, t) = candidate(mid);
            if passes(&t) {
                lo = mid;
                best = LimitRepair { knots: k, plan: p, trajectory: t, blend: mid, violated, frame };
            } else {
                hi = mid;
            }
        }
        Some(best)
    }

    /// Rule 6: a controlled stop along the arc the car is on, at the MRM deceleration.
    pub fn minimum_risk(&self, ego: &EgoState) -> Trajectory {
        let l = &self.limits;
        let v0 = if ego.speed.is_finite() { ego.speed.clamp(0.0, MAX_PLAUSIBLE_SPEED) } else { 0.0 };
        let mut k = if ego.yaw_rate.is_finite() && v0 > 1.0 { ego.yaw_rate / v0 } else { 0.0 };
        let k_lat = if v0 > 0.0 { l.max_lateral_accel / (v0 * v0) } else { l.max_curvature };
        let k_max = l.max_curvature.min(k_lat);
        // max∘min rather than clamp: clamp panics on inverted bounds, and k_max is data.
        k = k.max(-k_max).min(k_max);
        let jerk = l.brake_jerk.min(l.max_jerk);
        let profile = SpeedProfile::Braking(BrakingProfile::new(v0, ego.accel, l.mrm_decel, jerk));
        Plan { path: Path::Arc { curvature: k }, profile, point_dt: point_dt(&self.trajectory) }.sample()
    }

    /// What the car can follow toward `targets` (the lane-targets frame): the plan of the
    /// boldest of the [`BUDGET_SCALES`] that keeps every limit, else an arc that turns the car
    /// toward the first target ([`arc_curvature`]), or half that bend, or straight ahead, at
    /// the gentlest speeds, whichever first keeps them; else the gentlest plan, for rule 3 to
    /// repair. Below [`ARC_SPEED`] the arcs come first: a slow car's knots lie centimetres
    /// apart, where a spline's bends break the curvature-rate limit, and a car at rest angled
    /// across its lane can turn back only by starting on an arc.
    fn approach_targets(&self, targets: &Knots, ego: &EgoState, lane: &LaneModel, frame: &KnotFrame) -> Approached {
        let cfg = &self.trajectory;
        let v0 = ego.speed.max(0.0);
        let keeps = |t: &Trajectory| self.limit_violations(t, v0).is_empty();
        let arcs = |knots: &Knots| -> Option<Approached> {
            let along = Plan::knot_distances(knots, v0, cfg);
            let v_peak = knots.speed.iter().fold(v0, |a, b| a.max(*b));
            for share in [1.0, 0.5, 0.0] {
                let kappa = arc_curvature(targets.lateral[0], lane, &self.limits, v_peak, share);
                let arc = Knots { lateral: arc_offsets(kappa, &along), ..*knots };
                let mut plan = Plan::from_knots(&arc, v0, &KnotFrame::Ego, cfg);
                plan.path = Path::Arc { curvature: kappa };
                let trajectory = plan.sample();
                if keeps(&trajectory) {
                    return Some(Approached::Arc(LimitRepair {
                        knots: arc,
                        plan,
                        trajectory,
                        blend: 1.0,
                        violated: SafetyFlags::NONE,
                        frame: KnotFrame::Ego,
                    }));
                }
            }
            None
        };
        if v0 < ARC_SPEED
            && let Some(found) = arcs(&approach(targets, ego, lane, &self.limits, cfg, 1.0))
        {
            return found;
        }
        let mut knots = *targets;
        for scale in BUDGET_SCALES {
            knots = approach(targets, ego, lane, &self.limits, cfg, scale);
            if keeps(&Plan::from_knots(&knots, v0, frame, cfg).sample()) {
                return Approached::Knots(knots);
            }
        }
        arcs(&knots).unwrap_or(Approached::Knots(knots))
    }

    /// Rules 2–6 for a valid observation: turns the policy's `action` into the trajectory
    /// to execute, recording what acted in `report`.
    pub fn apply(
        &self,
        action: &[f32; ACTION_DIM],
        obs: &Observation,
        report: &mut SafetyReport,
    ) -> (Trajectory, Outcome) {
        if action.iter().any(|a| !a.is_finite()) {
            return self.fallback(SafetyRule::ActionNonFinite, &obs.ego, report);
        }
        let mut clamped = *action;
        for a in clamped.iter_mut() {
            if *a < -1.0 || *a > 1.0 {
                *a = a.clamp(-1.0, 1.0);
                report.clamped_values += 1;
            }
        }
        if report.clamped_values > 0 {
            report.flags.insert(SafetyRule::ActionClamped);
        }
        let v0 = obs.ego.speed.max(0.0);
        let cfg = &self.trajectory;
        let mut knots = Knots::from_action(&clamped, cfg);
        let frame = KnotFrame::new(cfg.lateral_frame, &obs.lane);
        let mut arc = None;
        if cfg.lateral_frame == LateralFrame::LANE_TARGETS {
            // The outputs are targets (the action's meaning, not a rule).
            match self.approach_targets(&knots, &obs.ego, &obs.lane, &frame) {
                Approached::Knots(k) => knots = k,
                Approached::Arc(plan) => arc = Some(plan),
            }
        }
        let repair = match arc.map_or_else(|| self.repair_limits(&knots, v0, &frame), Ok) {
            Ok(repair) => repair,
            Err(violated) => {
                report.flags.0 |= violated.0;
                return self.fallback(SafetyRule::LimitsUnsatisfiable, &obs.ego, report);
            }
        };
        report.flags.0 |= repair.violated.0;
        report.blend = repair.blend;
        let LimitRepair { knots: kept, mut plan, trajectory: mut traj, frame: kept_frame, .. } = repair;
        let mut stop = self.stop_point(&traj, &obs.image, v0, obs.ego.accel);
        if let Some((_, SafetyRule::Corridor)) = stop
            && let Some((p, t, s)) = self.bend_into_corridor(&kept, &traj, obs, &kept_frame)
        {
            // The corridor rule acted by steering; a stop it still needs (an obstacle on the
            // bent path, or the edge where no bend keeps the road) follows below.
            report.flags.insert(SafetyRule::Corridor);
            (plan, traj, stop) = (p, t, s);
        }
        if let Some((distance, rule)) = stop {
            report.flags.insert(rule);
            let l = &self.limits;
            let jerk = l.brake_jerk.min(l.max_jerk);
            let (braking, in_time) = BrakingProfile::to_stop_within(v0, obs.ego.accel, distance, l.max_decel, jerk);
            if !in_time {
                report.flags.insert(SafetyRule::CannotStopInTime);
            }
            report.stop_distance = distance;
            plan.profile = SpeedProfile::Braking(braking);
            traj = plan.sample();
            if !self.limit_violations(&traj, v0).is_empty() {
                return self.fallback(SafetyRule::LimitsUnsatisfiable, &obs.ego, report);
            }
        }
        let outcome = if report.flags.is_empty() { Outcome::Nominal } else { Outcome::Intervened };
        (traj, outcome)
    }

    /// The minimum-risk manoeuvre, flagged with its cause.
    pub fn fallback(&self, cause: SafetyRule, ego: &EgoState, report: &mut SafetyReport) -> (Trajectory, Outcome) {
        report.flags.insert(cause);
        report.flags.insert(SafetyRule::MinimumRiskManeuver);
        report.fallback_used = 1;
        report.blend = 0.0;
        (self.minimum_risk(ego), Outcome::MinimumRisk)
    }

    /// Rule 4's steering: the smallest bend of `knots` (whose path is `unbent`; an arc of
    /// curvature added to the path: the knot at distance x moves by κx²/2, for κ up to [`BEND_STEPS`] ×
    /// [`BEND_STEP`], left before right at each size) whose path keeps every limit and the
    /// car's body on the drivable area within stopping distance plus [`BEND_LOOKAHEAD`]; where
    /// none does, the bend that leaves it least (fewest points off it), if that is fewer than
    /// the unbent path leaves. Returns the bent plan with the stop the image still demands
    /// along it (the road's edge included, where no bend keeps the road).
    ///
    /// Why bend rather than brake: a path that leaves the road is mostly one that turns too
    /// little, after a lane change onto the outer lane of a bend, say. Braked along that path,
    /// a car at a few metres per second with its heading ten degrees off the road's rolls off
    /// the road before it stops; the bend that keeps the road keeps it on, and one that only
    /// turns it away from the edge still buys the brakes room. Curvature steps rather than
    /// fixed offsets: a slow car's path is short, and an offset of a fixed size at its end is
    /// a bend no limit allows.
    fn bend_into_corridor(
        &self,
        knots: &Knots,
        unbent: &Trajectory,
        obs: &Observation,
        frame: &KnotFrame,
    ) -> Option<(Plan, Trajectory, Option<Stop>)> {
        let (v0, a0, cfg) = (obs.ego.speed.max(0.0), obs.ego.accel, &self.trajectory);
        let along = Plan::knot_distances(knots, v0, cfg);
        // A bend that only just keeps the edge beyond stopping distance lets the car creep up
        // to it decision by decision: the bend must keep it further off.
        let horizon = self.stopping_reach(v0, a0) + self.limits.stop_margin + v0 * BEND_LOOKAHEAD;
        // Every bend starts where the car is, so the bumper check is the same for all.
        let front = self.checks_bumper(unbent, &obs.image);
        let mut fewest = self.points_off_road(unbent, &obs.image, horizon, front);
        let mut best = None;
        for step in 1..=BEND_STEPS {
            for side in [1.0f32, -1.0] {
                let kappa = side * BEND_STEP * step as f32;
                let mut bent = *knots;
                for (lateral, x) in bent.lateral.iter_mut().zip(along) {
                    *lateral += 0.5 * kappa * x * x;
                }
                let plan = Plan::from_knots(&bent, v0, frame, cfg);
                let traj = plan.sample();
                if !self.limit_violations(&traj, v0).is_empty() {
                    continue;
                }
                let off = self.points_off_road(&traj, &obs.image, horizon, front);
                if off < fewest {
                    (fewest, best) = (off, Some((plan, traj)));
                    if off == 0 {
                        break;
                    }
                }
            }
            if fewest == 0 {
                break;
            }
        }
        best.map(|(plan, traj)| {
            let stop = self.stop_point(&traj, &obs.image, v0, a0);
            (plan, traj, stop)
        })
    }

    /// How many of `traj`'s points within arc length `horizon` put some of the car's body
    /// off the drivable area (with `front`, its bumper too).
    fn points_off_road(&self, traj: &Trajectory, image: &SegmentationImage, horizon: f32, front: bool) -> u32 {
        let mut off = 0;
        for p in traj.points.iter().filter(|p| p.arc_length <= horizon) {
            off += u32::from(self.body_off_road(image, p, front));
        }
        off
    }

    /// Whether the car's body at trajectory point `p` is off the drivable area, as the image
    /// shows it: its centre and both sides at the reference point and, with `front`, the
    /// corners of its front bumper.
    ///
    /// Why the bumper: the reference point is the rear axle, and the camera's nearest visible
    /// ground lies about 2 m ahead of it. A slow car's path is shorter than that, so its
    /// reference points are never seen, and a car stopped half-way through a lane change,
    /// heading at the edge, crept off the road unchecked. The bumper, 3.8 m ahead, is in view
    /// even at a standstill, and at any speed it reaches the edge first.
    fn body_off_road(&self, image: &SegmentationImage, p: &TrajectoryPoint, front: bool) -> bool {
        let (c, s) = (libm::cosf(p.heading), libm::sinf(p.heading));
        let w = self.limits.half_width;
        let off = |(x, y): (f32, f32)| self.off_road_at(image, x, y);
        [(p.x, p.y), (p.x - s * w, p.y + c * w), (p.x + s * w, p.y - c * w)].into_iter().any(off)
            || (front && self.bumper_corners(p, (c, s)).into_iter().any(off))
    }

    /// Whether the ground point (x, y) is off the drivable area (an obstacle is not: rule 5's).
    fn off_road_at(&self, image: &SegmentationImage, x: f32, y: f32) -> bool {
        self.majority(image, x, y, |class| !class.is_drivable() && !class.is_obstacle())
    }

    /// The corners of the front bumper of the car at trajectory point `p`, whose heading has
    /// cosine and sine `heading`.
    fn bumper_corners(&self, p: &TrajectoryPoint, heading: (f32, f32)) -> [(f32, f32); 2] {
        let ((c, s), w, f) = (heading, self.limits.half_width, self.limits.front_overhang);
        let (x, y) = (p.x + c * f, p.y + s * f);
        [(x - s * w, y + c * w), (x + s * w, y - c * w)]
    }

    /// Whether the corridor rule checks the front bumper along `traj`: while the bumper is on
    /// the road where the path begins. One already over the edge (the car's nose on the
    /// shoulder, its body on the road) would otherwise stop the car for good, since only a car
    /// that moves can turn back; its reference points are still checked.
    ///
    /// Until 2026-12-24 the bumper was checked only for a car whose whole range (stopping
    /// distance plus margin) was out of the camera's view, below about 0.6 m/s; creeps at
    /// 0.4–0.9 m/s still left the road, and checking it at every speed drove the three-plan
    /// network to 45 % laps against 41.5 % (docs/lap-target.md, "A slow car's bumper").
    fn checks_bumper(&self, traj: &Trajectory, image: &SegmentationImage) -> bool {
        traj.points.first().is_none_or(|p| {
            let heading = (libm::cosf(p.heading), libm::sinf(p.heading));
            !self.bumper_corners(p, heading).into_iter().any(|(x, y)| self.off_road_at(image, x, y))
        })
    }

    /// The distance within which the car must see the road's edge to stop comfortably before
    /// it: the braking distance with the ramp the jerk limit imposes, which at a low jerk limit
    /// is most of it.
    fn stopping_reach(&self, v0: f32, a0: f32) -> f32 {
        let l = &self.limits;
        let jerk = l.brake_jerk.min(l.max_jerk);
        let ramped = BrakingProfile::new(v0, a0, l.comfort_decel.min(l.max_decel), jerk).stopping_distance();
        (v0 * v0 / (2.0 * l.comfort_decel)).max(ramped)
    }

    /// Rules 4 and 5: the nearest stop the image demands along `traj`, as the distance to
    /// stop within and the rule that demands it.
    fn stop_point(&self, traj: &Trajectory, image: &SegmentationImage, v0: f32, a0: f32) -> Option<Stop> {
        let l = &self.limits;
        // An obstacle or the road's edge nearer than the stopping distance, or than the distance
        // the car covers within the TTC threshold, makes the cage act.
        let reach = self.stopping_reach(v0, a0);
        let ttc_reach = v0 * l.min_ttc;
        let front = self.checks_bumper(traj, image);
        let mut best: Option<Stop> = None;
        for p in traj.points.iter() {
            let (c, s) = (libm::cosf(p.heading), libm::sinf(p.heading));
            // Obstacles: across the front bumper, plus the stop margin, where the car will be
            // at this point; a hit means the car must stop before this point.
            let ahead = l.front_overhang + l.stop_margin;
            if self.obstacle_across(image, p.x + c * ahead, p.y + s * ahead, (c, s)) {
                if p.arc_length <= reach.max(ttc_reach) {
                    best = Some((p.arc_length, SafetyRule::Obstacle));
                }
                break;
            }
            // The car's body, not only its centre line, must stay on the road.
            if self.body_off_road(image, p, front) {
                if p.arc_length <= reach + l.stop_margin {
                    let d = (p.arc_length - l.stop_margin).max(0.0);
                    if best.is_none_or(|(b, _)| d < b) {
                        best = Some((d, SafetyRule::Corridor));
                    }
                }
                break;
            }
        }
        best
    }

    /// Whether `traj` leaves room for every obstacle in view, should it move on at up to the
    /// car's own speed: at each point, across the car's width, no obstacle shows from the
    /// front bumper plus the stop margin back to where an obstacle as fast as the car would
    /// have started from (one line a metre). A plan the runtime swaps in for a blocked one
    /// enters another lane, and the stop rule, which looks ahead of the bumper as if the
    /// scene stood still, misses a bicycle the car closes on beside it there.
    pub fn leaves_room(&self, traj: &Trajectory, image: &SegmentationImage, v0: f32) -> bool {
        let l = &self.limits;
        let front = l.front_overhang + l.stop_margin;
        !traj.points.iter().any(|p| {
            let (c, s) = (libm::cosf(p.heading), libm::sinf(p.heading));
            let back = (v0.max(0.0) * p.time).min(p.arc_length);
            let lines = libm::ceilf(front + back).clamp(0.0, MAX_ROOM_LINES as f32) as usize;
            (0..=lines).any(|k| {
                let a = front - k as f32 * (front + back) / lines.max(1) as f32;
                self.obstacle_across(image, p.x + c * a, p.y + s * a, (c, s))
            })
        })
    }

    /// Whether an obstacle shows anywhere across the car's width on the ground line through
    /// (x, y) perpendicular to `heading` (its cosine and sine): the line's projection is swept
    /// pixel by pixel, so an obstacle one or two pixels wide — a bicycle or a cone 15–25 m
    /// away, which a 3×3 majority vote misses until it is too close to stop for — is seen.
    fn obstacle_across(&self, image: &SegmentationImage, x: f32, y: f32, heading: (f32, f32)) -> bool {
        let (c, s) = heading;
        let w = self.limits.half_width + SWEEP_MARGIN;
        let (lx, ly, rx, ry) = (x - s * w, y + c * w, x + s * w, y - c * w);
        let horizon = self.camera.horizon_row();
        // About one sample per pixel of the projected line (NaN casts to 0; the clamp keeps
        // at least both ends and the middle).
        let count =
            |span: f32| (libm::ceilf(span.min(MAX_SWEEP_SAMPLES as f32)) as usize + 1).clamp(3, MAX_SWEEP_SAMPLES);
        match (self.camera.project_ground(lx, ly), self.camera.project_ground(rx, ry)) {
            // Both ends in front of the lens: a pinhole maps the ground line onto the image
            // segment between their pixels, so the samples step along that segment.
            (Some(a), Some(b)) => {
                let samples = count(libm::hypotf(a.col - b.col, a.row - b.row));
                let last = (samples - 1) as f32;
                (0..samples).any(|i| {
                    let t = i as f32 / last;
                    let p = PixelPoint { row: a.row + t * (b.row - a.row), col: a.col + t * (b.col - a.col) };
                    self.obstacle_at(image, p, horizon)
                })
            }
            // An end behind the lens: sample the ground line itself, the whole budget.
            _ => {
                let last = (MAX_SWEEP_SAMPLES - 1) as f32;
                (0..MAX_SWEEP_SAMPLES).any(|i| {
                    let t = i as f32 / last;
                    self.camera
                        .project_ground(lx + t * (rx - lx), ly + t * (ry - ly))
                        .is_some_and(|p| self.obstacle_at(image, p, horizon))
                })
            }
        }
    }

    /// Whether the ground point seen at pixel position `point` may be hidden by an obstacle:
    /// its pixel shows an obstacle class, and so does the pixel above it or one beside it. A
    /// real obstacle stands up and has width; perception noise mostly flips lone pixels, which
    /// the pairing ignores. A pixel shows what its centre ray meets, and far away one row spans
    /// metres of ground: a point in the upper (farther) half of its pixel is also tested in the
    /// row above, so an obstacle just short of it is not missed. Nothing at or above the
    /// `horizon` row is ground.
    fn obstacle_at(&self, image: &SegmentationImage, point: PixelPoint, horizon: f32) -> bool {
        let Some((row, col)) = point.index() else { return false };
        if (row as f32) < horizon {
            return false;
        }
        let is = |r: usize, c: usize| image.class(r, c).is_some_and(Class::is_obstacle);
        let standing = |r: usize| {
            is(r, col)
                && ((r > 0 && is(r - 1, col))
                    || (col > 0 && is(r, col - 1))
                    || (col + 1 < IMAGE_WIDTH && is(r, col + 1)))
        };
        standing(row) || (point.row - (row as f32) < 0.5 && row > 0 && standing(row - 1))
    }

    /// Whether most of the 3×3 pixels around the ground point (x, y) satisfy `pred`
    /// (robust to single mislabelled pixels); false when the point is not visible.
    fn majority(&self, image: &SegmentationImage, x: f32, y: f32, pred: fn(Class) -> bool) -> bool {
        let Some((row, col)) = self.camera.project_ground(x, y).and_then(|p| p.index()) else { return false };
        if (row as f32) < self.camera.horizon_row() {
            return false;
        }
        let (mut yes, mut seen) = (0u32, 0u32);
        for r in row.saturating_sub(1)..=(row + 1).min(IMAGE_HEIGHT - 1) {
            for c in col.saturating_sub(1)..=(col + 1).min(IMAGE_WIDTH - 1) {
                seen += 1;
                // A non-palette colour counts as unknown: neither drivable nor obstacle.
                if image.class(r, c).is_some_and(pred) {
                    yes += 1;
                }
            }
        }
        2 * yes > seen
    }
}

/// `a` wrapped into (−π, π].
fn wrap_angle(a: f32) -> f32 {
    use core::f32::consts::{PI, TAU};
    if !a.is_finite() {
        return a;
    }
    let w = a - TAU * libm::floorf((a + PI) / TAU);
    if w <= -PI { w + TAU } else { w }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every output, in every lane state and at every speed, is a plan within every limit:
    /// the approach, not the cage's repair, makes it one (rule 3 then has nothing to do).
    #[test]
    fn every_output_becomes_a_plan_within_every_limit() {
        let limits = SafetyLimits::default();
        let cfg = TrajectoryConfig { lateral_frame: egodrive_shared::LateralFrame::LANE_TARGETS, ..Default::default() };
        let cage = SafetyCage { limits, camera: Default::default(), trajectory: cfg };
        let mut seed = 12345u64;
        let mut unit = || {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            ((seed >> 11) as f32 / (1u64 << 53) as f32) * 2.0 - 1.0
        };
        for v0 in [0.0f32, 0.5, 2.0, 5.0, 10.0, 15.0, 20.0] {
            for _ in 0..150 {
                let action: [f32; 12] = core::array::from_fn(|_| unit());
                let mut lane = LaneModel::centred(3.5);
                lane.center_offset = 1.5 * unit();
                lane.heading = 0.2 * unit();
                lane.curvature = 0.01 * unit();
                let ego = EgoState { speed: v0, accel: 2.0 * unit(), yaw_rate: 0.2 * unit(), ..EgoState::default() };
                let frame = KnotFrame::Lane(lane);
                let trajectory = match cage.approach_targets(&Knots::from_action(&action, &cfg), &ego, &lane, &frame) {
                    Approached::Knots(k) => Plan::from_knots(&k, v0, &frame, &cfg).sample(),
                    Approached::Arc(repair) => repair.trajectory,
                };
                let broken = cage.limit_violations(&trajectory, v0);
                assert!(broken.is_empty(), "v0 {v0}, action {action:?}, lane {lane:?}: {broken:?}");
            }
        }
    }
}
