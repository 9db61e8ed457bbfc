//! Trajectory expansion: 12 network outputs → 6 knots → 23 points × 10 values.
//!
//! Knot k sits at time k·Δt. Its speed is the output mapped from [−1, 1] to
//! [0, speed_range]; the speed curve through the ego speed and the knot speeds is a
//! monotone cubic, and its integral places each knot longitudinally. Lateral outputs map
//! from [−1, 1] to ±lateral_range in the config's frame ([`KnotFrame`]: from the current
//! lane's centre, or from the car's axis). The path is a centripetal Catmull-Rom spline
//! through the ego pose and the knots placed in the ego frame; the 23 points are spaced
//! uniformly in time, each at the arc length the speed curve has covered by then.

use egodrive_shared::dims::{ACTION_DIM, KNOTS, TRAJECTORY_POINTS};
use egodrive_shared::{SafetyLimits, Trajectory, TrajectoryConfig, TrajectoryPoint};

use crate::lane::KnotFrame;
use crate::speed::{MonotoneSpeed, SPEED_KNOTS, SpeedProfile};
use crate::spline::{Path, SplinePath};

/// The six knots in physical units: lateral offset (m) and speed (m/s).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Knots {
    /// Lateral offset of each knot, m (positive left).
    pub lateral: [f32; KNOTS],
    /// Speed at each knot, m/s.
    pub speed: [f32; KNOTS],
}

impl Knots {
    /// Scales a (clamped) action into knots: outputs are interleaved (lateral, speed).
    pub fn from_action(action: &[f32; ACTION_DIM], config: &TrajectoryConfig) -> Self {
        let mut lateral = [0.0; KNOTS];
        let mut speed = [0.0; KNOTS];
        for (k, pair) in action.chunks_exact(2).enumerate().take(KNOTS) {
            if let ([lat, spd], Some(l), Some(s)) = (pair, lateral.get_mut(k), speed.get_mut(k)) {
                *l = lat * config.lateral_range;
                *s = (spd + 1.0) * 0.5 * config.speed_range;
            }
        }
        Self { lateral, speed }
    }

    /// The knots a share `lambda` of the way from `reference` to `self` (0 = reference).
    pub fn blend(&self, reference: &Knots, lambda: f32) -> Knots {
        let mut out = *reference;
        for k in 0..KNOTS {
            out.lateral[k] = reference.lateral[k] + lambda * (self.lateral[k] - reference.lateral[k]);
            out.speed[k] = reference.speed[k] + lambda * (self.speed[k] - reference.speed[k]);
        }
        out
    }

    /// These knots' offsets with speeds a share `lambda` of the way from `reference`'s to
    /// these (0 = the reference's speeds).
    pub fn blend_speed(&self, reference: &Knots, lambda: f32) -> Knots {
        let mut out = *self;
        for (v, r) in out.speed.iter_mut().zip(&reference.speed) {
            *v = r + lambda * (*v - r);
        }
        out
    }

    /// These knots' speeds with offsets a share `lambda` of the way from `reference`'s to
    /// these (0 = the reference's offsets).
    pub fn blend_lateral(&self, reference: &Knots, lambda: f32) -> Knots {
        let mut out = *self;
        for (l, r) in out.lateral.iter_mut().zip(&reference.lateral) {
            *l = r + lambda * (*l - r);
        }
        out
    }

    /// The speeds' least-squares constant-acceleration ramp from `v0`, kept a margin inside
    /// `limits`: the ramp's knot speeds and how far along each knot lies.
    pub(crate) fn speed_core(
        &self,
        v0: f32,
        limits: &SafetyLimits,
        config: &TrajectoryConfig,
    ) -> (f32, [f32; KNOTS], [f32; KNOTS]) {
        let knot_dt = config.knot_dt;
        let v0 = v0.max(0.0);
        let horizon = KNOTS as f32 * knot_dt;
        let times: [f32; KNOTS] = core::array::from_fn(|k| (k + 1) as f32 * knot_dt);
        let (mut tv, mut tt) = (0.0f32, 0.0f32);
        for (t, v) in times.iter().zip(&self.speed) {
            tv += t * (v - v0);
            tt += t * t;
        }
        let top = limits.max_speed.max(v0);
        // The ramp neither leaves [0, top] within the horizon nor exceeds the accel limits,
        // so the speed curve has no kink (a kink is a jerk spike).
        let accel = if tt > 0.0 { tv / tt } else { 0.0 };
        let accel = accel
            .min(MARGIN * limits.max_accel)
            .max(-MARGIN * limits.max_decel)
            .min((top - v0) / horizon)
            .max(-v0 / horizon);
        let speed = times.map(|t| v0 + accel * t);
        let along = times.map(|t| v0 * t + 0.5 * accel * t * t);
        (accel, speed, along)
    }

    /// The knots' lane-frame smooth core, the cage's first repair reference in the lane
    /// frame: the speeds' ramp ([`Knots::speed_core`]) and, laterally, a minimum-jerk shift
    /// q(τ) = 10τ³ − 15τ⁴ + 6τ⁵ from where the car is in the lane to the offset that fits the
    /// knots best, the car's heading relative to the lane fading out over the horizon; the
    /// shift shrunk until the plan keeps a margin inside `limits`.
    ///
    /// Why a shift, not an arc: the lateral offsets are relative to the lane, so the plan
    /// the policy means is a lane change (or a return to the centre line) along the road; a
    /// constant-curvature arc in the ego frame erases it. A noisy (exploring) plan is repaired
    /// into the shift nearest to it, so exploration that aims at the next lane gets there.
    pub fn lane_smoothed(&self, v0: f32, frame: &KnotFrame, limits: &SafetyLimits, config: &TrajectoryConfig) -> Knots {
        let v0 = v0.max(0.0);
        let (_, speed, along) = self.speed_core(v0, limits, config);
        let (e, m0) = frame.ego_offset();
        let horizon = KNOTS as f32 * config.knot_dt;
        let reach = along.last().copied().unwrap_or(0.0).max(1e-3);
        let shape: [f32; KNOTS] = core::array::from_fn(|k| {
            let tau = (k + 1) as f32 * config.knot_dt / horizon;
            tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
        });
        // The car's heading relative to the lane, fading out over the horizon: the shift
        // leaves along the car's heading, as the spline does.
        let fade: [f32; KNOTS] = core::array::from_fn(|k| {
            let u = 1.0 - (along[k] / reach).min(1.0);
            m0 * along[k] * u * u
        });
        let (mut qd, mut qq) = (0.0f32, 0.0f32);
        for ((q, l), f) in shape.iter().zip(&self.lateral).zip(&fade) {
            qd += q * (l - e - f);
            qq += q * q;
        }
        let mut shift = if qq > 1e-6 { qd / qq } else { 0.0 };
        let lateral = |shift: f32| -> [f32; KNOTS] { core::array::from_fn(|k| e + fade[k] + shift * shape[k]) };
        let mut out = Knots { lateral: lateral(shift), speed };
        for _ in 0..5 {
            let worst = worst_bend(&Plan::from_knots(&out, v0, frame, config).sample(), limits);
            if !(worst > MARGIN) {
                break;
            }
            shift *= (MARGIN / worst).min(0.8);
            out.lateral = lateral(shift);
        }
        out
    }

    /// The knots' ego-frame smooth core, the cage's repair reference in the ego frame and its
    /// second one in the lane frame: the speeds' ramp and the ego-frame positions' least-squares
    /// constant-curvature arc through the ego pose, kept a margin inside `limits`, returned as
    /// offsets in `frame`.
    ///
    /// Why not straight ahead: on a bend, "straight at the current speed" drives off the
    /// road, and it throws away what the policy meant. Independent noise on six knots
    /// makes a wiggly spline that no jerk or v²κ limit accepts; its smooth core keeps the
    /// intended acceleration and curvature, so a noisy (exploring) or slightly wrong plan
    /// is repaired into the drivable plan nearest to it instead of into a straight line.
    pub fn smoothed(&self, v0: f32, frame: &KnotFrame, limits: &SafetyLimits, config: &TrajectoryConfig) -> Knots {
        let v0 = v0.max(0.0);
        let horizon = KNOTS as f32 * config.knot_dt;
        let (accel, speed, along) = self.speed_core(v0, limits, config);
        let here = Plan::knot_distances(self, v0, config);
        // The knots' ego-frame lateral positions.
        let mine: [f32; KNOTS] = core::array::from_fn(|k| frame.to_ego(here[k], self.lateral[k])[1]);
        // y = c·x² has curvature 2c at the ego; fit c to the lateral offsets.
        let (mut xy, mut xx) = (0.0f32, 0.0f32);
        for (x, y) in along.iter().zip(&mine) {
            let x2 = x * x;
            xy += x2 * y;
            xx += x2 * x2;
        }
        let c = if xx > 1e-6 { xy / xx } else { 0.0 };
        let v_peak = v0.max(v0 + accel * horizon);
        let reach = along.last().copied().unwrap_or(0.0).max(1e-3);
        let k_max = MARGIN
            * limits
                .max_curvature
                .min(limits.max_lateral_accel / (v_peak * v_peak).max(1e-6))
                .min(libm::sinf(limits.max_heading_change.min(1.5)) / reach);
        let c = c.max(-0.5 * k_max).min(0.5 * k_max);
        // Knots on the circle of curvature 2c through the ego pose (a parabola's curvature
        // drifts along it, and the controller limits dκ/ds).
        let kappa = 2.0 * c;
        let lateral = along.map(|x| {
            let kx = kappa * x;
            if libm::fabsf(kx) < 1e-4 {
                0.5 * kappa * x * x
            } else {
                (1.0 - libm::sqrtf((1.0 - kx * kx).max(0.0))) / kappa
            }
        });
        let mut out = Knots { lateral, speed };
        // The spline's clamped start bends harder than the circle it passes through: measure
        // the plan and shrink the bend (curvature, its rate and v²κ all scale with it).
        for _ in 0..5 {
            let worst = worst_bend(&Plan::from_knots(&out, v0, &KnotFrame::Ego, config).sample(), limits);
            if !(worst > MARGIN) {
                break;
            }
            // Not every measure scales exactly with the bend: shrink by at least a fifth.
            let shrink = (MARGIN / worst).min(0.8);
            for l in out.lateral.iter_mut() {
                *l *= shrink;
            }
        }
        // Back into `frame`: each ego-frame knot's offset from the frame's axis.
        if let KnotFrame::Lane(_) = frame {
            let at = Plan::knot_distances(&out, v0, config);
            for (lateral, x) in out.lateral.iter_mut().zip(at) {
                *lateral = frame.from_ego(x, *lateral).1;
            }
        }
        out
    }
}

/// The margin the cores keep inside the limits they are checked against.
const MARGIN: f32 = 0.9;

/// The worst of `traj`'s bends measured against `limits`: its largest curvature, v²κ and
/// dκ/ds each over its limit (1 = at a limit).
fn worst_bend(traj: &Trajectory, limits: &SafetyLimits) -> f32 {
    let mut worst = 0.0f32;
    for p in &traj.points {
        let k = libm::fabsf(p.curvature);
        worst = worst
            .max(k / limits.max_curvature)
            .max(p.speed * p.speed * k / limits.max_lateral_accel)
            .max(libm::fabsf(p.dkappa_ds) / limits.max_curvature_rate);
    }
    worst
}

/// A path with a speed profile: everything needed to sample a trajectory.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Plan {
    /// Geometry.
    pub path: Path,
    /// Timing.
    pub profile: SpeedProfile,
    /// Time between trajectory points, s.
    pub point_dt: f32,
}

impl Plan {
    /// The policy's plan through `knots` (offsets in `frame`), starting at `ego_speed`.
    pub fn from_knots(knots: &Knots, ego_speed: f32, frame: &KnotFrame, config: &TrajectoryConfig) -> Self {
        let speed = Self::speed_through(knots, ego_speed, config);
        let xy: [[f32; 2]; KNOTS] =
            core::array::from_fn(|k| frame.to_ego(speed.distance_at_knot(k + 1), knots.lateral[k]));
        Self {
            path: Path::Spline(SplinePath::through(&xy)),
            profile: SpeedProfile::Monotone(speed),
            point_dt: point_dt(config),
        }
    }

    /// How far along the path each knot of the plan [`Plan::from_knots`] makes lies, m.
    pub fn knot_distances(knots: &Knots, ego_speed: f32, config: &TrajectoryConfig) -> [f32; KNOTS] {
        let speed = Self::speed_through(knots, ego_speed, config);
        core::array::from_fn(|k| speed.distance_at_knot(k + 1))
    }

    /// The speed profile through the knots' speeds from `ego_speed`.
    fn speed_through(knots: &Knots, ego_speed: f32, config: &TrajectoryConfig) -> MonotoneSpeed {
        let mut v = [0.0f32; SPEED_KNOTS];
        v[0] = ego_speed.max(0.0);
        for k in 0..KNOTS {
            v[k + 1] = knots.speed[k].max(0.0);
        }
        MonotoneSpeed::new(config.knot_dt, v)
    }

    /// The 23 points.
    pub fn sample(&self) -> Trajectory {
        let mut out = Trajectory::default();
        for (i, p) in out.points.iter_mut().enumerate() {
            let t = i as f32 * self.point_dt;
            let kin = self.profile.eval(t);
            let g = self.path.at(kin.s);
            *p = TrajectoryPoint {
                x: g.x,
                y: g.y,
                heading: g.heading,
                curvature: g.curvature,
                arc_length: kin.s,
                dkappa_ds: g.dkappa_ds,
                speed: kin.v,
                accel: kin.a,
                time: t,
                jerk: kin.j,
            };
        }
        out
    }
}

/// Time between trajectory points: the horizon over 22 intervals.
pub fn point_dt(config: &TrajectoryConfig) -> f32 {
    KNOTS as f32 * config.knot_dt / (TRAJECTORY_POINTS - 1) as f32
}

/// Expands an action in [−1, 1]¹² into the trajectory, with no safety rule applied, for a car
/// on the centre line of a straight lane ([`expand_in`] for any lane).
pub fn expand(action: &[f32; ACTION_DIM], ego_speed: f32, config: &TrajectoryConfig) -> Trajectory {
    expand_in(action, ego_speed, &egodrive_shared::LaneModel::default(), config)
}

/// Expands an action in [−1, 1]¹² into the trajectory for a car in `lane` (used in the lane
/// frame only), with no safety rule applied.
pub fn expand_in(
    action: &[f32; ACTION_DIM],
    ego_speed: f32,
    lane: &egodrive_shared::LaneModel,
    config: &TrajectoryConfig,
) -> Trajectory {
    let frame = KnotFrame::new(config.lateral_frame, lane);
    Plan::from_knots(&Knots::from_action(action, config), ego_speed, &frame, config).sample()
}
