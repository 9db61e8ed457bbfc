//! The outputs as targets ([`LateralFrame::LANE_TARGETS`](egodrive_shared::LateralFrame)):
//! knots the car can follow, approached from where it is toward where the policy points.
//!
//! In the plain lane frame a knot is where the plan must pass; six independent offsets and
//! speeds are almost never a plan the limits accept (noise of a few decimetres on one knot
//! 0.5 s ahead is a v²κ or jerk violation), so the cage repairs nearly every plan and a
//! policy learns what the repair made of its output, not the output. Here a knot's offset
//! and speed are the *targets* for its stretch of the horizon, and the knots are built one
//! after the other from the car's own speed, acceleration, lane offset and heading:
//!
//! - speed: the acceleration moves toward the one that reaches the target speed and can be
//!   taken back within the jerk budget (the time-optimal approach), by at most the jerk
//!   budget per knot interval, inside the acceleration budgets;
//! - offset: along the lane, the path's curvature relative to the lane moves toward the one
//!   that reaches the target offset and can be straightened within the lateral-acceleration
//!   budget, by at most the curvature-rate budget per metre, inside the curvature and v²κ
//!   budgets left after the lane's own bend.
//!
//! The budgets are shares of the safety limits ([`BUDGET`]), so the spline through the knots
//! keeps a margin for what it adds between them, and the cage's check (rule 3) still verifies
//! the result. Every output in [−1, 1]¹² is then a smooth plan: a held offset of one lane width
//! is a lane change at the lateral acceleration the speed allows, a held speed is a ramp, and
//! exploration noise moves the plan instead of being repaired away.

use egodrive_shared::dims::KNOTS;
use egodrive_shared::{EgoState, LaneModel, SafetyLimits, TrajectoryConfig};

use crate::lane::KnotFrame;
use crate::speed::{MonotoneSpeed, SPEED_KNOTS};
use crate::trajectory::Knots;

/// Share of each safety limit the approach plans with.
pub const BUDGET: f32 = 0.6;
/// Share of the jerk and curvature-rate limits the approach plans with: the monotone cubic and
/// the spline between knots change faster than the knots' own rates.
pub const RATE_BUDGET: f32 = 0.45;
/// Integration steps per knot interval: the approach laws are continuous, and one step per
/// interval (5 m at 10 m/s) overshoots.
const SUBSTEPS: usize = 8;
/// Largest slope of the path relative to the lane (about 8.5°).
pub const MAX_SLOPE: f32 = 0.15;

/// Shares of the budgets tried in turn ([`SafetyCage::apply`](crate::SafetyCage::apply)): the
/// first whose plan keeps every limit is driven. The spline and the monotone cubic between
/// the knots bend and jerk more than the knots do (most at low speed, where knots lie close
/// together), so a plan is measured, not assumed; gentler budgets converge on holding the
/// speed and the lane, which every limit accepts.
pub const BUDGET_SCALES: [f32; 4] = [1.0, 0.5, 0.25, 0.1];

/// `targets` (a policy's knots read as targets) approached from the car's state `ego` in the
/// lane `lane`, within `scale` × the [`BUDGET`]s of `limits`.
pub fn approach(
    targets: &Knots,
    ego: &EgoState,
    lane: &LaneModel,
    limits: &SafetyLimits,
    config: &TrajectoryConfig,
    scale: f32,
) -> Knots {
    let limits = &SafetyLimits {
        max_accel: scale * limits.max_accel,
        max_decel: scale * limits.max_decel,
        max_jerk: scale * limits.max_jerk,
        max_lateral_accel: scale * limits.max_lateral_accel,
        max_curvature: scale * limits.max_curvature,
        max_curvature_rate: scale * limits.max_curvature_rate,
        ..*limits
    };
    let v0 = if ego.speed.is_finite() { ego.speed.max(0.0) } else { 0.0 };
    let a0 = if ego.accel.is_finite() { ego.accel } else { 0.0 };
    let speed = approach_speed(&targets.speed, v0, a0, limits, config.knot_dt);
    let mut v = [0.0f32; SPEED_KNOTS];
    v[0] = v0;
    for (slot, s) in v.iter_mut().skip(1).zip(&speed) {
        *slot = *s;
    }
    let profile = MonotoneSpeed::new(config.knot_dt, v);
    let along: [f32; KNOTS] = core::array::from_fn(|k| profile.distance_at_knot(k + 1));
    // The path's curvature relative to the lane's now: a lane change under way goes on bending.
    let turning = if v0 > 1.0 && ego.yaw_rate.is_finite() { ego.yaw_rate / v0 } else { 0.0 };
    let lane_bend = if lane.curvature.is_finite() { lane.curvature } else { 0.0 };
    let lateral = approach_offset(&targets.lateral, &v, &along, lane, turning - lane_bend, limits);
    Knots { lateral, speed }
}

/// The knot speeds from `v0` (accelerating at `a0`) toward `targets`, one knot interval `dt`
/// at a time.
fn approach_speed(targets: &[f32; KNOTS], v0: f32, a0: f32, limits: &SafetyLimits, dt: f32) -> [f32; KNOTS] {
    let up = BUDGET * limits.max_accel;
    let down = BUDGET * limits.max_decel;
    let jerk = RATE_BUDGET * limits.max_jerk;
    let top = limits.max_speed.max(v0);
    let (mut v, mut a) = (v0, a0.max(-down).min(up));
    let mut out = [0.0f32; KNOTS];
    let h = dt / SUBSTEPS as f32;
    for (slot, target) in out.iter_mut().zip(targets) {
        let target = target.max(0.0).min(top);
        for _ in 0..SUBSTEPS {
            let err = target - v;
            // The acceleration from which the jerk budget just brings the speed to the target.
            let reach = libm::fabsf(err) / h;
            let want = libm::copysignf(reach.min(libm::sqrtf(2.0 * jerk * libm::fabsf(err))), err);
            let next = want.max(a - jerk * h).min(a + jerk * h).max(-down).min(up);
            let moved = v + 0.5 * (a + next) * h;
            // At rest the car holds; it does not roll back, nor keep a braking acceleration.
            (v, a) = if moved <= 0.0 {
                (0.0, 0.0)
            } else if moved >= top {
                (top, 0.0)
            } else {
                (moved, next)
            };
        }
        *slot = v;
    }
    out
}

/// The knot offsets (at distances `along` the lane, speeds `v` with the car's own first)
/// from where the car is in `lane`, bending at `bend` relative to it, toward `targets`.
fn approach_offset(
    targets: &[f32; KNOTS],
    v: &[f32; SPEED_KNOTS],
    along: &[f32; KNOTS],
    lane: &LaneModel,
    bend: f32,
    limits: &SafetyLimits,
) -> [f32; KNOTS] {
    let (mut n, mut slope) = KnotFrame::Lane(*lane).ego_offset();
    slope = slope.clamp(-MAX_SLOPE, MAX_SLOPE);
    let lane_bend = if lane.curvature.is_finite() { libm::fabsf(lane.curvature) } else { 0.0 };
    let rate = RATE_BUDGET * limits.max_curvature_rate;
    let mut s = 0.0f32;
    let most_now = (BUDGET * limits.max_curvature - lane_bend).max(0.0);
    let mut bend = bend.max(-most_now).min(most_now);
    let mut out = [0.0f32; KNOTS];
    for (k, (slot, target)) in out.iter_mut().zip(targets).enumerate() {
        let ds = along.get(k).copied().unwrap_or(s) - s;
        s += ds;
        if !(ds > 1e-3) {
            // A car at rest cannot move sideways.
            *slot = n;
            continue;
        }
        let fast = v.get(k).copied().unwrap_or(0.0).max(v.get(k + 1).copied().unwrap_or(0.0));
        let v2 = (fast * fast).max(1e-3);
        let by_accel = (BUDGET * limits.max_lateral_accel - v2 * lane_bend).max(0.0) / v2;
        let most = by_accel.min((BUDGET * limits.max_curvature - lane_bend).max(0.0));
        let h = ds / SUBSTEPS as f32;
        for _ in 0..SUBSTEPS {
            // The slope from which half the curvature budget just straightens the path onto
            // the target: the other half covers the distance the rate budget takes to reverse
            // the bend.
            let err = target - n;
            let stop = libm::sqrtf(most * libm::fabsf(err));
            let want = libm::copysignf((libm::fabsf(err) / h).min(stop), err);
            let next_bend = ((want - slope) / h).max(bend - rate * h).min(bend + rate * h).max(-most).min(most);
            let next_slope = (slope + next_bend * h).clamp(-MAX_SLOPE, MAX_SLOPE);
            n += 0.5 * (slope + next_slope) * h;
            (slope, bend) = (next_slope, next_bend);
        }
        *slot = n;
    }
    out
}

/// For a car too slow for the approach's bends (its knots lie centimetres apart, where any
/// bend of a spline through them breaks the curvature-rate limit): the curvature of the arc
/// that turns the car's heading toward the slope the approach aims at for `target` over
/// [`ARC_LENGTH`], `share` of it, within the budgets at `v_peak`. An arc has no curvature
/// rate at all, so even a crawling car can steer back toward its lane.
pub fn arc_curvature(target: f32, lane: &LaneModel, limits: &SafetyLimits, v_peak: f32, share: f32) -> f32 {
    let (n, slope) = KnotFrame::Lane(*lane).ego_offset();
    let most = BUDGET * limits.max_curvature;
    let err = target - n;
    // Constant bounds: clamp cannot panic (a NaN passes through, and the check catches it).
    let want = libm::copysignf((libm::fabsf(err) / ARC_LENGTH).min(libm::sqrtf(most * libm::fabsf(err))), err)
        .clamp(-MAX_SLOPE, MAX_SLOPE);
    let lane_bend = if lane.curvature.is_finite() { lane.curvature } else { 0.0 };
    let v2 = (v_peak * v_peak).max(1e-3);
    let k_max = most.min(BUDGET * limits.max_lateral_accel / v2);
    (share * ((want - slope) / ARC_LENGTH + lane_bend)).max(-k_max).min(k_max)
}

/// The ego-frame lateral offsets of the arc of curvature `kappa` at arc lengths `along`.
pub fn arc_offsets(kappa: f32, along: &[f32; KNOTS]) -> [f32; KNOTS] {
    along.map(|x| {
        let kx = kappa * x;
        if libm::fabsf(kx) < 1e-4 { 0.5 * kappa * x * x } else { (1.0 - libm::cosf(kx)) / kappa }
    })
}

/// Speed below which a car steers by arcs ([`arc_curvature`]) before the approach's splines, m/s.
pub const ARC_SPEED: f32 = 3.0;

/// Distance over which [`arc_curvature`] turns a slow car's heading, m.
pub const ARC_LENGTH: f32 = 8.0;

#[cfg(test)]
mod tests {
    use super::*;

    fn state(speed: f32) -> EgoState {
        EgoState { speed, ..EgoState::default() }
    }

    #[test]
    fn a_held_speed_is_a_ramp_within_the_budgets() {
        let limits = SafetyLimits::default();
        let cfg = TrajectoryConfig { lateral_frame: egodrive_shared::LateralFrame::LANE_TARGETS, ..Default::default() };
        let targets = Knots { lateral: [0.0; KNOTS], speed: [15.0; KNOTS] };
        let k = approach(&targets, &state(5.0), &LaneModel::centred(3.5), &limits, &cfg, 1.0);
        let mut last = 5.0;
        for v in k.speed {
            assert!(v >= last && v - last <= BUDGET * limits.max_accel * cfg.knot_dt + 1e-4, "{:?}", k.speed);
            last = v;
        }
        assert!(k.speed[KNOTS - 1] > 8.0, "{:?}", k.speed);
    }

    #[test]
    fn a_held_offset_of_one_lane_is_a_lane_change_that_starts_where_the_car_is() {
        let limits = SafetyLimits::default();
        let cfg = TrajectoryConfig { lateral_frame: egodrive_shared::LateralFrame::LANE_TARGETS, ..Default::default() };
        let targets = Knots { lateral: [3.5; KNOTS], speed: [10.0; KNOTS] };
        let k = approach(&targets, &state(10.0), &LaneModel::centred(3.5), &limits, &cfg, 1.0);
        // Monotone toward the next lane, no overshoot, most of the way by the horizon.
        let mut last = 0.0;
        for n in k.lateral {
            assert!(n >= last - 1e-4 && n <= 3.5 + 1e-3, "{:?}", k.lateral);
            last = n;
        }
        assert!(k.lateral[0] < 0.5 && k.lateral[KNOTS - 1] > 2.0, "{:?}", k.lateral);
    }

    #[test]
    fn a_car_at_rest_does_not_move_sideways() {
        let limits = SafetyLimits::default();
        let cfg = TrajectoryConfig::default();
        let targets = Knots { lateral: [-4.0; KNOTS], speed: [0.0; KNOTS] };
        let k = approach(&targets, &state(0.0), &LaneModel::centred(3.5), &limits, &cfg, 1.0);
        assert_eq!(k.speed, [0.0; KNOTS]);
        assert_eq!(k.lateral, [0.0; KNOTS]);
    }
}
