//! Trajectory tracking: pure-pursuit steering and a PI speed loop with feed-forward; a plan at
//! rest one actuator lag ahead is a stop, held on the brake.

use egodrive_shared::Trajectory;
use egodrive_shared::dims::TRAJECTORY_POINTS;

use crate::config::{TrackingGains, VehicleParams};
use crate::track::Pose;
use crate::vehicle::{Actuation, VehicleState};

/// One point of an accepted plan, in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct PlanPoint {
    /// World x, m.
    pub x: f32,
    /// World y, m.
    pub y: f32,
    /// Planned speed, m/s.
    pub speed: f32,
    /// Planned acceleration, m/s².
    pub accel: f32,
    /// Time from acceptance, s.
    pub time: f32,
}

/// An accepted trajectory, fixed in the world at the pose it was planned from.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WorldPlan {
    /// The 23 points.
    pub points: [PlanPoint; TRAJECTORY_POINTS],
}

impl WorldPlan {
    /// `trajectory` (ego frame of `origin`) placed in the world.
    pub fn from_ego(trajectory: &Trajectory, origin: &Pose) -> Self {
        let points = trajectory.points.map(|p| {
            let (x, y) = origin.to_world(p.x, p.y);
            PlanPoint { x, y, speed: p.speed, accel: p.accel, time: p.time }
        });
        Self { points }
    }

    /// Planned speed and acceleration at time `t` after acceptance (linear between points;
    /// after the end, a stop is requested).
    pub fn reference(&self, t: f32) -> Option<(f32, f32)> {
        let pts = &self.points;
        if t >= pts[TRAJECTORY_POINTS - 1].time {
            return None;
        }
        let i = pts.iter().rposition(|p| p.time <= t).unwrap_or(0).min(TRAJECTORY_POINTS - 2);
        let (a, b) = (&pts[i], &pts[i + 1]);
        let u = ((t - a.time) / (b.time - a.time).max(1e-6)).clamp(0.0, 1.0);
        Some((a.speed + u * (b.speed - a.speed), a.accel + u * (b.accel - a.accel)))
    }

    /// The point `distance` metres along the path from the path point nearest to (`x`, `y`),
    /// continuing straight past the end.
    pub fn lookahead(&self, x: f32, y: f32, distance: f32) -> (f32, f32) {
        let pts = &self.points;
        // Nearest segment.
        let mut best = (f32::INFINITY, 0usize, 0.0f32);
        for i in 0..TRAJECTORY_POINTS - 1 {
            let (a, b) = (&pts[i], &pts[i + 1]);
            let (sx, sy) = (b.x - a.x, b.y - a.y);
            let len2 = sx * sx + sy * sy;
            let u = if len2 > 1e-9 { (((x - a.x) * sx + (y - a.y) * sy) / len2).clamp(0.0, 1.0) } else { 0.0 };
            let (px, py) = (a.x + u * sx, a.y + u * sy);
            let d2 = (x - px) * (x - px) + (y - py) * (y - py);
            if d2 < best.0 {
                best = (d2, i, u);
            }
        }
        let (_, mut i, u) = best;
        let mut remaining = distance;
        let (mut cx, mut cy) = {
            let (a, b) = (&pts[i], &pts[i + 1]);
            (a.x + u * (b.x - a.x), a.y + u * (b.y - a.y))
        };
        loop {
            let b = &pts[i + 1];
            let seg = (b.x - cx).hypot(b.y - cy);
            if seg >= remaining {
                let f = if seg > 1e-9 { remaining / seg } else { 0.0 };
                return (cx + f * (b.x - cx), cy + f * (b.y - cy));
            }
            remaining -= seg;
            cx = b.x;
            cy = b.y;
            i += 1;
            if i + 1 >= TRAJECTORY_POINTS {
                break;
            }
        }
        // Past the end: straight on along the last segment with length.
        let mut k = TRAJECTORY_POINTS - 1;
        while k > 0 && (pts[k].x - pts[k - 1].x).hypot(pts[k].y - pts[k - 1].y) < 1e-3 {
            k -= 1;
        }
        if k == 0 {
            return (cx, cy);
        }
        let (a, b) = (&pts[k - 1], &pts[k]);
        let len = (b.x - a.x).hypot(b.y - a.y);
        (cx + remaining * (b.x - a.x) / len, cy + remaining * (b.y - a.y) / len)
    }
}

/// Follows the running plan.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Tracker {
    plan: Option<WorldPlan>,
    age: f32,
    integral: f32,
}

impl Tracker {
    /// Makes `plan` the running plan, starting now.
    pub fn accept(&mut self, plan: WorldPlan) {
        self.plan = Some(plan);
        self.age = 0.0;
    }

    /// The running plan, if any.
    pub fn plan(&self) -> Option<&WorldPlan> {
        self.plan.as_ref()
    }

    /// Pedals and steering for the next `dt` seconds; advances the plan clock.
    pub fn actuate(&mut self, v: &VehicleState, params: &VehicleParams, gains: &TrackingGains, dt: f32) -> Actuation {
        let Some(plan) = &self.plan else {
            return pedals(-gains.brake_decel, v, params, 0.0);
        };
        // Pure pursuit on the rear axle.
        let ld = (gains.lookahead_time * v.speed).clamp(gains.min_lookahead, gains.max_lookahead);
        let (tx, ty) = plan.lookahead(v.pose.x, v.pose.y, ld);
        let (lx, ly) = v.pose.to_local(tx, ty);
        let l2 = (lx * lx + ly * ly).max(1e-6);
        let steer = (2.0 * params.wheelbase * ly / l2).atan();

        // PI speed loop with the plan's acceleration as feed-forward; brake once it ran out.
        let t = self.age + dt;
        self.age = t;
        let demand = match plan.reference(t) {
            Some((v_ref, a_now)) => {
                // Feed-forward the plan's acceleration one actuator lag ahead: through the
                // first-order lag the car then delivers about the plan's acceleration now,
                // instead of trailing it by the lag (which made every replanned braking ramp
                // start again from a weaker deceleration).
                let ahead = plan.reference(t + params.accel_lag);
                let a_ref = ahead.map_or(a_now, |(_, a)| a);
                // A plan at rest one lag ahead is a stop: past its stop the plan's acceleration
                // is 0, and with the speed error near 0 (every replan starts from the measured
                // speed) nothing would brake, so the car would roll on at whatever the integral
                // holds. Hold it as a driver does, on the brake.
                let stopping = ahead.is_none_or(|(v_ahead, _)| v_ahead <= 0.0);
                let error = v_ref - v.speed;
                // Anti-windup: at standstill the brakes hold the car, so a negative integral
                // (left over from braking) must not keep them on once the plan moves off; and
                // a positive one (left over from pulling away or a grade) must not push the
                // car through a stop.
                if v.speed <= 0.0 {
                    self.integral = self.integral.max(0.0);
                }
                if stopping {
                    self.integral = self.integral.min(0.0);
                }
                self.integral =
                    (self.integral + gains.speed_ki * error * dt).clamp(-gains.integral_limit, gains.integral_limit);
                let demand = a_ref + gains.speed_kp * error + self.integral;
                if stopping { demand.min(-gains.brake_decel) } else { demand }
            }
            None => -gains.brake_decel,
        };
        pedals(demand, v, params, steer)
    }
}

/// Pedal positions that deliver acceleration `demand` (resistance compensated).
fn pedals(demand: f32, v: &VehicleState, params: &VehicleParams, steer: f32) -> Actuation {
    let resist = if v.speed > 0.0 { params.rolling_resistance + params.drag * v.speed * v.speed } else { 0.0 };
    let net = demand + resist;
    if v.speed <= 0.0 && demand <= 0.0 {
        return Actuation { steer, throttle: 0.0, brake: 1.0 };
    }
    if net >= 0.0 {
        Actuation { steer, throttle: (net / params.max_drive_accel).min(1.0), brake: 0.0 }
    } else {
        Actuation { steer, throttle: 0.0, brake: (-net / params.max_brake_decel).min(1.0) }
    }
}
