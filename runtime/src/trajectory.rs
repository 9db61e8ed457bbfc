//! Trajectory expansion: 12 network outputs → 6 knots → 23 points × 10 values.
//!
//! Knot k sits at time k·Δt. Its speed is the output mapped from [−1, 1] to
//! [0, speed_range]; the speed curve through the ego speed and the knot speeds is a
//! monotone cubic, and its integral places each knot longitudinally. Lateral outputs map
//! from [−1, 1] to ±lateral_range in the ego frame. The path is a centripetal Catmull-Rom
//! spline through the ego pose and the knots; the 23 points are spaced uniformly in time,
//! each at the arc length the speed curve has covered by then.

use egodrive_shared::dims::{ACTION_DIM, KNOTS, TRAJECTORY_POINTS};
use egodrive_shared::{Trajectory, TrajectoryConfig, TrajectoryPoint};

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

    /// Straight ahead at constant `speed`: the cage's repair reference.
    pub fn straight(speed: f32) -> Knots {
        Knots { lateral: [0.0; KNOTS], speed: [speed; KNOTS] }
    }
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
    /// The policy's plan through `knots`, starting at `ego_speed`.
    pub fn from_knots(knots: &Knots, ego_speed: f32, config: &TrajectoryConfig) -> Self {
        let mut v = [0.0f32; SPEED_KNOTS];
        v[0] = ego_speed.max(0.0);
        for k in 0..KNOTS {
            v[k + 1] = knots.speed[k].max(0.0);
        }
        let speed = MonotoneSpeed::new(config.knot_dt, v);
        let xy: [[f32; 2]; KNOTS] = core::array::from_fn(|k| [speed.distance_at_knot(k + 1), knots.lateral[k]]);
        Self {
            path: Path::Spline(SplinePath::through(&xy)),
            profile: SpeedProfile::Monotone(speed),
            point_dt: point_dt(config),
        }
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

/// Expands an action in [−1, 1]¹² into the trajectory, with no safety rule applied.
pub fn expand(action: &[f32; ACTION_DIM], ego_speed: f32, config: &TrajectoryConfig) -> Trajectory {
    Plan::from_knots(&Knots::from_action(action, config), ego_speed, config).sample()
}
