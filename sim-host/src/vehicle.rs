//! The kinematic bicycle with first-order actuator lag, stepped at the physics rate.
//!
//! The reference point is the rear axle centre on the ground (the ego frame's origin).
//! Steering and longitudinal acceleration follow their commands through first-order lags
//! (and a steering rate limit); the car never rolls backwards.

use crate::config::VehicleParams;
use crate::geometry::Solid;
use crate::track::{Pose, wrap_angle};

/// What the controller asks of the actuators.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Actuation {
    /// Front-wheel angle command, rad (positive left).
    pub steer: f32,
    /// Gas pedal in [0, 1].
    pub throttle: f32,
    /// Brake pedal in [0, 1].
    pub brake: f32,
}

/// The state of one car.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct VehicleState {
    /// Pose of the rear axle centre.
    pub pose: Pose,
    /// Forward speed, m/s (≥ 0).
    pub speed: f32,
    /// Longitudinal acceleration actually delivered, m/s².
    pub accel: f32,
    /// Longitudinal jerk over the last physics step, m/s³.
    pub jerk: f32,
    /// Front-wheel angle, rad.
    pub steer: f32,
    /// Yaw rate, rad/s.
    pub yaw_rate: f32,
    /// Lateral acceleration v·ψ̇, m/s².
    pub lateral_accel: f32,
}

impl VehicleState {
    /// A car at `pose` rolling at `speed`, actuators at rest.
    pub fn at(pose: Pose, speed: f32) -> Self {
        Self { pose, speed, ..Self::default() }
    }

    /// One physics step of `dt` seconds under `act`.
    pub fn step(&mut self, params: &VehicleParams, act: &Actuation, dt: f32) {
        // Steering: first-order lag towards the (limited) command, then the rate limit.
        let target = act.steer.clamp(-params.max_steer, params.max_steer);
        let alpha = lag_factor(dt, params.steer_lag);
        let max_step = params.max_steer_rate * dt;
        self.steer += ((target - self.steer) * alpha).clamp(-max_step, max_step);

        // Longitudinal: pedals → demanded acceleration, delivered through a lag.
        let resist =
            if self.speed > 0.0 { params.rolling_resistance + params.drag * self.speed * self.speed } else { 0.0 };
        let demand = act.throttle.clamp(0.0, 1.0) * params.max_drive_accel
            - act.brake.clamp(0.0, 1.0) * params.max_brake_decel
            - resist;
        let previous = self.accel;
        self.accel += (demand - self.accel) * lag_factor(dt, params.accel_lag);
        let mut speed = self.speed + self.accel * dt;
        if speed < 0.0 {
            // Brakes hold the car at rest; the delivered acceleration is what stopped it.
            speed = 0.0;
            self.accel = -self.speed / dt;
        }
        let mean_speed = 0.5 * (self.speed + speed);
        self.jerk = (self.accel - previous) / dt;
        self.speed = speed;

        // Kinematic bicycle about the rear axle, midpoint integration of the heading.
        self.yaw_rate = mean_speed * self.steer.tan() / params.wheelbase;
        let yaw_mid = self.pose.yaw + 0.5 * self.yaw_rate * dt;
        self.pose.x += mean_speed * yaw_mid.cos() * dt;
        self.pose.y += mean_speed * yaw_mid.sin() * dt;
        self.pose.yaw = wrap_angle(self.pose.yaw + self.yaw_rate * dt);
        self.lateral_accel = self.speed * self.yaw_rate;
    }

    /// The body as a solid, for collisions and other cars' cameras.
    pub fn body(&self, params: &VehicleParams) -> Solid {
        let mid = 0.5 * (params.front_overhang - params.rear_overhang);
        let (x, y) = self.pose.to_world(mid, 0.0);
        Solid::Box {
            centre: Pose { x, y, yaw: self.pose.yaw },
            half_length: 0.5 * (params.front_overhang + params.rear_overhang),
            half_width: params.half_width,
            height: params.height,
        }
    }

    /// Centre of the body's footprint in the world.
    pub fn body_centre(&self, params: &VehicleParams) -> (f32, f32) {
        self.pose.to_world(0.5 * (params.front_overhang - params.rear_overhang), 0.0)
    }
}

/// Share of the gap a first-order lag with time constant `tau` closes in `dt`.
fn lag_factor(dt: f32, tau: f32) -> f32 {
    if tau <= 0.0 { 1.0 } else { (dt / (tau + dt)).min(1.0) }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_gas_accelerates_through_the_lag_and_brakes_stop_without_reversing() {
        let p = VehicleParams::default();
        let mut v = VehicleState::at(Pose::default(), 0.0);
        let gas = Actuation { throttle: 1.0, ..Actuation::default() };
        v.step(&p, &gas, 0.05);
        assert!(v.accel > 0.0 && v.accel < p.max_drive_accel, "lagged {}", v.accel);
        for _ in 0..40 {
            v.step(&p, &gas, 0.05);
        }
        assert!(v.speed > 5.0 && v.pose.x > 5.0 && v.pose.y.abs() < 1e-4);
        let brake = Actuation { brake: 1.0, ..Actuation::default() };
        for _ in 0..100 {
            v.step(&p, &brake, 0.05);
        }
        assert_eq!(v.speed, 0.0);
    }

    #[test]
    fn constant_steering_drives_a_circle_of_the_bicycle_radius() {
        let p = VehicleParams::default();
        let mut v = VehicleState::at(Pose::default(), 10.0);
        let steer = 0.1f32;
        let act = Actuation { steer, throttle: 0.0, brake: 0.0 };
        for _ in 0..200 {
            v.step(&p, &act, 0.05);
            v.speed = 10.0;
        }
        let expected = 10.0 * steer.tan() / p.wheelbase;
        assert!((v.yaw_rate - expected).abs() < 1e-3, "{} vs {expected}", v.yaw_rate);
        assert!(v.steer <= p.max_steer);
    }
}
