//! Configs shared by the runtime and its hosts: trajectory scaling and safety limits.
//!
//! Every field documents its unit and default. The safety limits deliberately differ from
//! the simulator's car-controller ranges: the cage is the vehicle's own last line, the
//! controller a black box the policy must learn to please.

use serde::{Deserialize, Serialize};

/// How the 12 network outputs become knots (DESIGN §3). `#[repr(C)]`: the C interface
/// (`runtime-c`) takes it as it is.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[repr(C)]
pub struct TrajectoryConfig {
    /// Time between knots, s. Knot k sits at k·knot_dt; default 0.5 (horizon 3 s).
    pub knot_dt: f32,
    /// Lateral range: an output of ±1 puts the knot ±`lateral_range` m to the left. Default 12:
    /// in the ego frame a 100 m-radius turn bends the lane centre ≈ 8 m aside within a 3 s
    /// horizon at 13 m/s, so 1.5 lanes (5.25 m) would force the car to crawl through turns.
    pub lateral_range: f32,
    /// Speed range: an output in [−1, 1] maps to [0, `speed_range`] m/s. Default 20.
    pub speed_range: f32,
}

impl Default for TrajectoryConfig {
    fn default() -> Self {
        Self { knot_dt: 0.5, lateral_range: 12.0, speed_range: 20.0 }
    }
}

impl TrajectoryConfig {
    /// Whether every value is finite and positive.
    pub fn is_valid(&self) -> bool {
        [self.knot_dt, self.lateral_range, self.speed_range].iter().all(|v| v.is_finite() && *v > 0.0)
    }
}

/// The safety cage's limits (DESIGN §4). `#[repr(C)]`: the C interface (`runtime-c`) takes
/// them as they are.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
#[repr(C)]
pub struct SafetyLimits {
    /// Oldest acceptable observation relative to the step's clock, s. Default 0.25.
    pub max_observation_age: f32,
    /// Highest speed, m/s. Default 22.
    pub max_speed: f32,
    /// Highest acceleration, m/s². Default 3.0.
    pub max_accel: f32,
    /// Hardest planned braking, m/s² (positive). Default 6.0.
    pub max_decel: f32,
    /// Largest |jerk|, m/s³. Default 12.
    pub max_jerk: f32,
    /// Largest |curvature|, 1/m. Default 0.25.
    pub max_curvature: f32,
    /// Largest |dκ/ds|, 1/m². Default 0.03.
    pub max_curvature_rate: f32,
    /// Largest lateral acceleration v²|κ|, m/s². Default 5.0.
    pub max_lateral_accel: f32,
    /// Largest heading change over the horizon, rad. Default 1.2.
    pub max_heading_change: f32,
    /// Deceleration of the minimum-risk manoeuvre, m/s² (positive). Default 3.0.
    pub mrm_decel: f32,
    /// Comfortable deceleration used for stopping distances, m/s². Default 3.5.
    pub comfort_decel: f32,
    /// Jerk of braking ramps, m/s³. Default 10.
    pub brake_jerk: f32,
    /// Margin kept before a stop point, m. Default 2.0.
    pub stop_margin: f32,
    /// Minimum time to collision before braking, s. Default 2.0.
    pub min_ttc: f32,
    /// Half the vehicle width, for the path's footprint, m. Default 0.9.
    pub half_width: f32,
    /// Distance from the reference point to the front bumper, m. Default 3.8.
    pub front_overhang: f32,
}

impl Default for SafetyLimits {
    fn default() -> Self {
        Self {
            max_observation_age: 0.25,
            max_speed: 22.0,
            max_accel: 3.0,
            max_decel: 6.0,
            max_jerk: 12.0,
            max_curvature: 0.25,
            max_curvature_rate: 0.03,
            max_lateral_accel: 5.0,
            max_heading_change: 1.2,
            mrm_decel: 3.0,
            comfort_decel: 3.5,
            brake_jerk: 10.0,
            stop_margin: 2.0,
            min_ttc: 2.0,
            half_width: 0.9,
            front_overhang: 3.8,
        }
    }
}

impl SafetyLimits {
    /// Whether every limit is finite and positive.
    pub fn is_valid(&self) -> bool {
        [
            self.max_observation_age,
            self.max_speed,
            self.max_accel,
            self.max_decel,
            self.max_jerk,
            self.max_curvature,
            self.max_curvature_rate,
            self.max_lateral_accel,
            self.max_heading_change,
            self.mrm_decel,
            self.comfort_decel,
            self.brake_jerk,
            self.stop_margin,
            self.min_ttc,
            self.half_width,
            self.front_overhang,
        ]
        .iter()
        .all(|v| v.is_finite() && *v > 0.0)
    }
}
