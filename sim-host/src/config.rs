//! [`SimConfig`]: every parameter of the simulator, with units and defaults, and its check.
//!
//! One struct holds what a run needs (agent count, rates, track layout, obstacles, vehicle,
//! controller ranges, tracking gains, noise and reward weights). It deserialises from TOML or
//! JSON with unknown keys refused and missing keys defaulted; [`SimConfig::validate`] names
//! the first bad key and why it is bad.
//!
//! ```
//! use egodrive_sim::SimConfig;
//! let config = SimConfig { agents: 2, ..SimConfig::default() };
//! assert!(config.validate().is_ok());
//! assert_eq!(config.decision_dt(), 0.1);
//! ```

use egodrive_shared::{CameraModel, TrajectoryConfig};
use serde::{Deserialize, Serialize};

use crate::error::{ConfigError, Rule};

/// Below this speed, m/s, a car stands still (see [`SimConfig::stall_timeout`]).
pub const STALL_SPEED: f32 = 0.5;

/// The whole simulator configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SimConfig {
    /// Agents stepping together on one track. Default 5.
    pub agents: usize,
    /// Physics steps per second, Hz; a multiple of `decision_hz`. Default 20.
    pub physics_hz: u32,
    /// Decisions (observations and commands) per second, Hz. Default 10.
    pub decision_hz: u32,
    /// Decisions per episode before a time-out (truncation). Default 2000 (200 s; the
    /// baseline needs about 1,150–1,400 decisions per lap with obstacles).
    pub max_episode_steps: u32,
    /// Speed of a freshly spawned agent, m/s. Default 8.
    pub initial_speed: f32,
    /// Standing still (under [`STALL_SPEED`]) this long ends the episode as a terminal
    /// *stall*, s; 0 never. Default 0. A car the cage has stopped 2 m behind an obstacle
    /// cannot move again — the curvature-rate limit allows no swerve round it from a
    /// standstill — and without an end it sits out the episode collecting the acceptance and
    /// placement reward (measured: quick policies stood 1,500 of 2,000 decisions); with a
    /// timeout, evaluation counts such episodes (`stall_rate`) and training sees them as
    /// failures.
    pub stall_timeout: f32,
    /// Camera sub-samples per pixel side for obstacles, in [1, 4]: 1 labels a pixel by
    /// what its centre ray hits; n > 1 also casts an n×n grid of rays inside the pixel and
    /// labels it with the nearest obstacle any of them hits, so an obstacle narrower than a
    /// pixel still shows ([`crate::camera::Camera::with_supersampling`]). Default 1.
    pub obstacle_supersampling: u32,
    /// Share of camera pixels mislabelled by perception noise, in [0, 0.5]. Default 0.05.
    pub noise_rate: f32,
    /// Share of the noise placed on class-boundary pixels, in [0, 1]. Default 0.85.
    pub noise_boundary_share: f32,
    /// Track layout.
    pub track: TrackLayout,
    /// Obstacle counts and spawn rules.
    pub obstacles: ObstacleConfig,
    /// Vehicle geometry and actuators.
    pub vehicle: VehicleParams,
    /// The car controller's acceptance ranges.
    pub controller: ControllerLimits,
    /// The car controller's tracking gains.
    pub tracking: TrackingGains,
    /// Reward weights.
    pub reward: RewardWeights,
    /// The camera on every car (the runtime must use the same).
    pub camera: CameraModel,
    /// How actions become trajectories, for the drivers that expand actions (the random
    /// driver, the baseline, the policy driver); the trainer's runtime should use the same.
    pub trajectory: TrajectoryConfig,
    /// Errors of the front camera's lane model ([`crate::lane`]).
    pub lane_noise: LaneNoise,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            agents: 5,
            physics_hz: 20,
            decision_hz: 10,
            max_episode_steps: 2000,
            initial_speed: 8.0,
            stall_timeout: 0.0,
            obstacle_supersampling: 1,
            noise_rate: 0.05,
            noise_boundary_share: 0.85,
            track: TrackLayout::default(),
            obstacles: ObstacleConfig::default(),
            vehicle: VehicleParams::default(),
            controller: ControllerLimits::default(),
            tracking: TrackingGains::default(),
            reward: RewardWeights::default(),
            camera: CameraModel::default(),
            trajectory: TrajectoryConfig::default(),
            lane_noise: LaneNoise::default(),
        }
    }
}

/// The three-lane stadium oval (DESIGN §5). The reference line is the middle lane's centre.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackLayout {
    /// Length of each of the two straights, m. Default 300.
    pub straight_length: f32,
    /// Radius of the turns on the middle lane's centre, m. Default 100.
    pub turn_radius: f32,
    /// Lane width, m. Default 3.5.
    pub lane_width: f32,
    /// Lanes; odd, so the middle lane's centre is the reference line. Default 3.
    pub lanes: u32,
    /// Shoulder width beyond each road edge, m. Default 2.5.
    pub shoulder_width: f32,
    /// Painted line width, m. Default 0.15.
    pub line_width: f32,
    /// Length of one dash of the lane lines between lanes, m. Default 6.
    pub dash_length: f32,
    /// Period of the dashes (dash plus gap), m. Default 12.
    pub dash_period: f32,
}

impl Default for TrackLayout {
    fn default() -> Self {
        Self {
            straight_length: 300.0,
            turn_radius: 100.0,
            lane_width: 3.5,
            lanes: 3,
            shoulder_width: 2.5,
            line_width: 0.15,
            dash_length: 6.0,
            dash_period: 12.0,
        }
    }
}

/// Obstacles each agent's spawner keeps ahead of it.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ObstacleConfig {
    /// Traffic cones per agent (static). Default 1.
    pub cones: u32,
    /// Barricades per agent (static). Default 1.
    pub barricades: u32,
    /// Cars per agent (movable). Default 1.
    pub cars: u32,
    /// Bicycles per agent (movable). Default 1.
    pub bicycles: u32,
    /// Nearest spawn distance ahead of the owning agent, m. Default 60.
    pub spawn_ahead_min: f32,
    /// Farthest spawn distance ahead of the owning agent, m. Default 300.
    pub spawn_ahead_max: f32,
    /// Least distance along the track between any two obstacles at spawn, m. Default 30.
    pub min_spacing: f32,
    /// How far behind its owner an obstacle must fall to count as passed, m. Default 15.
    pub pass_distance: f32,
    /// Lowest speed of a spawned car, m/s. Default 3.
    pub car_speed_min: f32,
    /// Highest speed of a spawned car, m/s (drawn uniformly). Default 8.
    pub car_speed_max: f32,
    /// Lowest speed of a spawned bicycle, m/s. Default 2.
    pub bicycle_speed_min: f32,
    /// Highest speed of a spawned bicycle, m/s (drawn uniformly). Default 5.
    pub bicycle_speed_max: f32,
}

impl Default for ObstacleConfig {
    fn default() -> Self {
        Self {
            cones: 1,
            barricades: 1,
            cars: 1,
            bicycles: 1,
            spawn_ahead_min: 60.0,
            spawn_ahead_max: 300.0,
            min_spacing: 30.0,
            pass_distance: 15.0,
            car_speed_min: 3.0,
            car_speed_max: 8.0,
            bicycle_speed_min: 2.0,
            bicycle_speed_max: 5.0,
        }
    }
}

impl ObstacleConfig {
    /// Obstacles per agent.
    pub fn per_agent(&self) -> usize {
        (self.cones + self.barricades + self.cars + self.bicycles) as usize
    }
}

/// Geometry and actuators of every car (the kinematic bicycle with actuator lag).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleParams {
    /// Distance between the axles, m. Default 2.8.
    pub wheelbase: f32,
    /// Body length behind the rear axle (the reference point), m. Default 1.0.
    pub rear_overhang: f32,
    /// Body length ahead of the rear axle, m. Default 3.8.
    pub front_overhang: f32,
    /// Half the body width, m. Default 0.9.
    pub half_width: f32,
    /// Body height, m (for other cameras). Default 1.5.
    pub height: f32,
    /// Largest front-wheel angle, rad. Default 0.55.
    pub max_steer: f32,
    /// Fastest front-wheel angle change, rad/s. Default 1.2.
    pub max_steer_rate: f32,
    /// Time constant of the steering actuator, s. Default 0.15.
    pub steer_lag: f32,
    /// Time constant of the drive and brake actuators, s. Default 0.25.
    pub accel_lag: f32,
    /// Acceleration at full gas, m/s². Default 4.
    pub max_drive_accel: f32,
    /// Deceleration at full brake, m/s². Default 8.
    pub max_brake_decel: f32,
    /// Rolling resistance, m/s². Default 0.1.
    pub rolling_resistance: f32,
    /// Air drag coefficient: deceleration per speed squared, 1/m. Default 0.0004.
    pub drag: f32,
}

impl Default for VehicleParams {
    fn default() -> Self {
        Self {
            wheelbase: 2.8,
            rear_overhang: 1.0,
            front_overhang: 3.8,
            half_width: 0.9,
            height: 1.5,
            max_steer: 0.55,
            max_steer_rate: 1.2,
            steer_lag: 0.15,
            accel_lag: 0.25,
            max_drive_accel: 4.0,
            max_brake_decel: 8.0,
            rolling_resistance: 0.1,
            drag: 0.0004,
        }
    }
}

/// The car controller's acceptance ranges: the vehicle's, shared with the node that checks a
/// runtime's limits against them ([`ControllerLimits::admits`]).
pub use egodrive_shared::ControllerLimits;

/// Gains of the controller's pure-pursuit steering and PI speed loop.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrackingGains {
    /// Pure-pursuit look-ahead per unit speed, s. Default 0.8.
    pub lookahead_time: f32,
    /// Shortest look-ahead, m. Default 4.
    pub min_lookahead: f32,
    /// Longest look-ahead, m. Default 25.
    pub max_lookahead: f32,
    /// Proportional gain of the speed loop, 1/s. Default 1.0.
    pub speed_kp: f32,
    /// Integral gain of the speed loop, 1/s². Default 0.1.
    pub speed_ki: f32,
    /// Bound on the speed loop's integral term, m/s². Default 0.5.
    pub integral_limit: f32,
    /// Deceleration when there is no trajectory to follow, m/s². Default 3.
    pub brake_decel: f32,
}

impl Default for TrackingGains {
    fn default() -> Self {
        Self {
            lookahead_time: 0.8,
            min_lookahead: 4.0,
            max_lookahead: 25.0,
            speed_kp: 1.0,
            speed_ki: 0.1,
            integral_limit: 0.5,
            brake_decel: 3.0,
        }
    }
}

/// Errors of the front camera's lane model ([`crate::lane`]), standard deviations.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LaneNoise {
    /// Per-frame noise on the centre offset, m. Default 0.05.
    pub offset: f32,
    /// Per-frame noise on the heading slope. Default 0.003.
    pub heading: f32,
    /// Per-frame noise on the curvature, 1/m. Default 0.0002.
    pub curvature: f32,
    /// Per-episode bias of the centre offset, m. Default 0.05.
    pub offset_bias: f32,
    /// Per-episode bias of the heading slope. Default 0.002.
    pub heading_bias: f32,
}

impl Default for LaneNoise {
    fn default() -> Self {
        Self { offset: 0.05, heading: 0.003, curvature: 0.0002, offset_bias: 0.05, heading_bias: 0.002 }
    }
}

impl LaneNoise {
    /// No errors: the lane model is the truth.
    pub const NONE: LaneNoise =
        LaneNoise { offset: 0.0, heading: 0.0, curvature: 0.0, offset_bias: 0.0, heading_bias: 0.0 };

    /// The standard deviations with their keys (for config checks).
    pub fn values(&self) -> [(&'static str, f32); 5] {
        [
            ("lane_noise.offset", self.offset),
            ("lane_noise.heading", self.heading),
            ("lane_noise.curvature", self.curvature),
            ("lane_noise.offset_bias", self.offset_bias),
            ("lane_noise.heading_bias", self.heading_bias),
        ]
    }
}

/// Weights of the reward terms (DESIGN §5); see [`crate::reward`] for each term.
///
/// Why these: progress in lane, safely and smoothly, is what pays. Progress (0.1) and
/// placement (0.05, paid per metre with the plan on the pavement) make 0.15 a metre, so a lap
/// of 1,228 m earns about 180 and a car at rest 0. A collision or an exit from the road (20)
/// costs what 133 m of driving earns and ends the episode, forgoing what the rest of it would
/// have earned: risking a pass pays only when it usually succeeds. Acceptance pays nothing (it
/// is expected, and paying it paid standing still); a rejected plan costs 0.1. The cage's
/// interventions (0.1 per plan it had to replace: as much as 0.7 m of driving earns) keep
/// random plans, which the cage turns into driving, below standing still; deviation (0.01 at half a lane) and comfort (0.05 at D = 10) are small enough that a
/// lane change, which is more than half a lane off a centre for about a second, costs what
/// a metre of progress earns.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RewardWeights {
    /// Reward when the controller accepts the trajectory, per decision. Default 0.
    pub accepted: f32,
    /// Penalty when the controller rejects the trajectory, per decision. Default 0.1.
    pub rejected: f32,
    /// Reward per metre of progress, times the share of trajectory points inside the lane
    /// corridor. Default 0.05.
    pub placement: f32,
    /// Penalty on collision (terminal). Default 20.
    pub collision: f32,
    /// Penalty on reaching non-drivable surface (terminal). Default 20.
    pub off_road: f32,
    /// Reward per metre of progress along the lane centre. Default 0.1.
    pub progress: f32,
    /// Penalty per decision at half a lane of deviation from the nearest lane centre. Default 0.01.
    pub deviation: f32,
    /// Penalty per decision at the worst disturbance rating (D = 10), scaled by D/10. Default 0.05.
    pub comfort: f32,
    /// Penalty per decision per unit of what the safety cage changed of the plan
    /// ([`crate::reward::cage_change`]). Default 0.1.
    pub intervention: f32,
}

impl Default for RewardWeights {
    fn default() -> Self {
        Self {
            accepted: 0.0,
            rejected: 0.1,
            placement: 0.05,
            collision: 20.0,
            off_road: 20.0,
            progress: 0.1,
            deviation: 0.01,
            comfort: 0.05,
            intervention: 0.1,
        }
    }
}

/// A check on one value, naming its key.
fn positive(key: &'static str, value: f32) -> Result<(), ConfigError> {
    finite(key, value)?;
    if !(value > 0.0) {
        return Err(ConfigError { key, value: value as f64, rule: Rule::NotPositive });
    }
    Ok(())
}

fn finite(key: &'static str, value: f32) -> Result<(), ConfigError> {
    if !value.is_finite() {
        return Err(ConfigError { key, value: value as f64, rule: Rule::NotFinite });
    }
    Ok(())
}

fn non_negative(key: &'static str, value: f32) -> Result<(), ConfigError> {
    finite(key, value)?;
    if !(value >= 0.0) {
        return Err(ConfigError { key, value: value as f64, rule: Rule::Negative });
    }
    Ok(())
}

fn within(key: &'static str, value: f32, lo: f32, hi: f32) -> Result<(), ConfigError> {
    finite(key, value)?;
    if !(value >= lo && value <= hi) {
        return Err(ConfigError { key, value: value as f64, rule: Rule::OutOfRange { lo: lo as f64, hi: hi as f64 } });
    }
    Ok(())
}

impl SimConfig {
    /// Seconds per decision step.
    pub fn decision_dt(&self) -> f32 {
        1.0 / self.decision_hz as f32
    }

    /// Seconds per physics step.
    pub fn physics_dt(&self) -> f32 {
        1.0 / self.physics_hz as f32
    }

    /// Physics steps per decision.
    pub fn substeps(&self) -> u32 {
        self.physics_hz / self.decision_hz.max(1)
    }

    /// Nanoseconds per decision step.
    pub fn decision_ns(&self) -> u64 {
        1_000_000_000 / self.decision_hz.max(1) as u64
    }

    /// Checks every value; the error names the first bad key and the rule it breaks.
    pub fn validate(&self) -> Result<(), ConfigError> {
        if self.agents == 0 || self.agents > 64 {
            return Err(ConfigError {
                key: "agents",
                value: self.agents as f64,
                rule: Rule::OutOfRange { lo: 1.0, hi: 64.0 },
            });
        }
        if self.decision_hz == 0 {
            return Err(ConfigError { key: "decision_hz", value: 0.0, rule: Rule::NotPositive });
        }
        if self.physics_hz == 0 || !self.physics_hz.is_multiple_of(self.decision_hz) {
            return Err(ConfigError {
                key: "physics_hz",
                value: self.physics_hz as f64,
                rule: Rule::NotMultipleOf { of: "decision_hz" },
            });
        }
        if self.max_episode_steps == 0 {
            return Err(ConfigError { key: "max_episode_steps", value: 0.0, rule: Rule::NotPositive });
        }
        non_negative("initial_speed", self.initial_speed)?;
        non_negative("stall_timeout", self.stall_timeout)?;
        within("obstacle_supersampling", self.obstacle_supersampling as f32, 1.0, 4.0)?;
        within("noise_rate", self.noise_rate, 0.0, 0.5)?;
        within("noise_boundary_share", self.noise_boundary_share, 0.0, 1.0)?;
        self.validate_track()?;
        self.validate_obstacles()?;
        self.validate_vehicle()?;
        self.validate_controller()?;
        self.validate_reward()?;
        let c = &self.camera;
        within("camera.hfov", c.hfov, 0.1, 3.0)?;
        positive("camera.height", c.height)?;
        within("camera.pitch", c.pitch, -0.7, 0.7)?;
        finite("camera.forward_offset", c.forward_offset)?;
        let t = &self.trajectory;
        positive("trajectory.knot_dt", t.knot_dt)?;
        positive("trajectory.lateral_range", t.lateral_range)?;
        positive("trajectory.speed_range", t.speed_range)?;
        if !t.lateral_frame.is_known() {
            return Err(ConfigError {
                key: "trajectory.lateral_frame",
                value: t.lateral_frame.0 as f64,
                rule: Rule::OutOfRange { lo: 0.0, hi: 1.0 },
            });
        }
        for (key, value) in self.lane_noise.values() {
            within(key, value, 0.0, 1.0)?;
        }
        Ok(())
    }

    fn validate_track(&self) -> Result<(), ConfigError> {
        let t = &self.track;
        positive("track.straight_length", t.straight_length)?;
        positive("track.lane_width", t.lane_width)?;
        if t.lanes == 0 || t.lanes.is_multiple_of(2) || t.lanes > 7 {
            return Err(ConfigError { key: "track.lanes", value: t.lanes as f64, rule: Rule::NotOddLaneCount });
        }
        let road_half = 0.5 * t.lane_width * t.lanes as f32;
        positive("track.shoulder_width", t.shoulder_width)?;
        // The inner shoulder must not reach the turn centre.
        within("track.turn_radius", t.turn_radius, road_half + t.shoulder_width + 1.0, 1.0e4)?;
        within("track.line_width", t.line_width, 0.01, 0.5 * t.lane_width)?;
        positive("track.dash_period", t.dash_period)?;
        within("track.dash_length", t.dash_length, 0.0, t.dash_period)?;
        Ok(())
    }

    fn validate_obstacles(&self) -> Result<(), ConfigError> {
        let o = &self.obstacles;
        if o.per_agent() > 16 {
            return Err(ConfigError {
                key: "obstacles.cones",
                value: o.per_agent() as f64,
                rule: Rule::OutOfRange { lo: 0.0, hi: 16.0 },
            });
        }
        positive("obstacles.spawn_ahead_min", o.spawn_ahead_min)?;
        within("obstacles.spawn_ahead_max", o.spawn_ahead_max, o.spawn_ahead_min, 0.45 * self.lap_length_estimate())?;
        non_negative("obstacles.min_spacing", o.min_spacing)?;
        positive("obstacles.pass_distance", o.pass_distance)?;
        non_negative("obstacles.car_speed_min", o.car_speed_min)?;
        within("obstacles.car_speed_max", o.car_speed_max, o.car_speed_min, 40.0)?;
        non_negative("obstacles.bicycle_speed_min", o.bicycle_speed_min)?;
        within("obstacles.bicycle_speed_max", o.bicycle_speed_max, o.bicycle_speed_min, 40.0)?;
        Ok(())
    }

    fn validate_vehicle(&self) -> Result<(), ConfigError> {
        let v = &self.vehicle;
        positive("vehicle.wheelbase", v.wheelbase)?;
        non_negative("vehicle.rear_overhang", v.rear_overhang)?;
        positive("vehicle.front_overhang", v.front_overhang)?;
        positive("vehicle.half_width", v.half_width)?;
        positive("vehicle.height", v.height)?;
        within("vehicle.max_steer", v.max_steer, 0.01, 1.2)?;
        positive("vehicle.max_steer_rate", v.max_steer_rate)?;
        non_negative("vehicle.steer_lag", v.steer_lag)?;
        non_negative("vehicle.accel_lag", v.accel_lag)?;
        positive("vehicle.max_drive_accel", v.max_drive_accel)?;
        positive("vehicle.max_brake_decel", v.max_brake_decel)?;
        non_negative("vehicle.rolling_resistance", v.rolling_resistance)?;
        non_negative("vehicle.drag", v.drag)?;
        Ok(())
    }

    fn validate_controller(&self) -> Result<(), ConfigError> {
        let c = &self.controller;
        finite("controller.min_speed", c.min_speed)?;
        positive("controller.max_speed", c.max_speed)?;
        within("controller.min_accel", c.min_accel, -100.0, 0.0)?;
        positive("controller.max_accel", c.max_accel)?;
        positive("controller.max_lateral_accel", c.max_lateral_accel)?;
        positive("controller.max_jerk", c.max_jerk)?;
        positive("controller.max_curvature", c.max_curvature)?;
        positive("controller.max_dkappa_ds", c.max_dkappa_ds)?;
        positive("controller.max_start_offset", c.max_start_offset)?;
        positive("controller.max_start_heading", c.max_start_heading)?;
        positive("controller.max_start_speed_error", c.max_start_speed_error)?;
        let g = &self.tracking;
        positive("tracking.lookahead_time", g.lookahead_time)?;
        positive("tracking.min_lookahead", g.min_lookahead)?;
        within("tracking.max_lookahead", g.max_lookahead, g.min_lookahead, 1.0e3)?;
        non_negative("tracking.speed_kp", g.speed_kp)?;
        non_negative("tracking.speed_ki", g.speed_ki)?;
        non_negative("tracking.integral_limit", g.integral_limit)?;
        positive("tracking.brake_decel", g.brake_decel)?;
        Ok(())
    }

    fn validate_reward(&self) -> Result<(), ConfigError> {
        let r = &self.reward;
        non_negative("reward.accepted", r.accepted)?;
        non_negative("reward.rejected", r.rejected)?;
        non_negative("reward.placement", r.placement)?;
        non_negative("reward.collision", r.collision)?;
        non_negative("reward.off_road", r.off_road)?;
        non_negative("reward.progress", r.progress)?;
        non_negative("reward.deviation", r.deviation)?;
        non_negative("reward.comfort", r.comfort)?;
        non_negative("reward.intervention", r.intervention)?;
        Ok(())
    }

    fn lap_length_estimate(&self) -> f32 {
        2.0 * self.track.straight_length + 2.0 * core::f32::consts::PI * self.track.turn_radius
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_config_is_valid() {
        assert_eq!(SimConfig::default().validate(), Ok(()));
    }

    #[test]
    fn toml_round_trips_defaults_missing_keys_and_refuses_unknown_ones() {
        let text = toml::to_string(&SimConfig::default()).unwrap();
        assert_eq!(toml::from_str::<SimConfig>(&text).unwrap(), SimConfig::default());
        let partial: SimConfig = toml::from_str("agents = 3\n[reward]\ncollision = 20.0\n").unwrap();
        assert_eq!((partial.agents, partial.reward.collision), (3, 20.0));
        assert_eq!(partial.reward.progress, RewardWeights::default().progress);
        assert!(toml::from_str::<SimConfig>("agentz = 3").is_err());
        assert!(toml::from_str::<SimConfig>("[reward]\ncolision = 1.0").is_err());
    }

    #[test]
    fn each_bad_value_is_named_with_its_rule() {
        let bad = SimConfig { physics_hz: 25, ..SimConfig::default() };
        let err = bad.validate().unwrap_err();
        assert_eq!(err.key, "physics_hz");
        assert!(matches!(err.rule, Rule::NotMultipleOf { .. }));

        let mut bad = SimConfig::default();
        bad.controller.max_jerk = f32::NAN;
        assert_eq!(bad.validate().unwrap_err().key, "controller.max_jerk");

        let bad = SimConfig { noise_rate: 0.7, ..SimConfig::default() };
        let err = bad.validate().unwrap_err();
        assert_eq!((err.key, err.rule), ("noise_rate", Rule::OutOfRange { lo: 0.0, hi: 0.5 }));

        for n in [0, 5] {
            let bad = SimConfig { obstacle_supersampling: n, ..SimConfig::default() };
            let err = bad.validate().unwrap_err();
            assert_eq!((err.key, err.rule), ("obstacle_supersampling", Rule::OutOfRange { lo: 1.0, hi: 4.0 }));
        }

        let mut bad = SimConfig::default();
        bad.track.lanes = 2;
        assert_eq!(bad.validate().unwrap_err().key, "track.lanes");

        let bad = SimConfig { agents: 0, ..SimConfig::default() };
        assert_eq!(bad.validate().unwrap_err().key, "agents");
        assert!(bad.validate().unwrap_err().to_string().contains("agents"));
    }
}
