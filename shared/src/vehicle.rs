//! The vehicle's side of the contract (DESIGN §5): the ranges inside which the car controller
//! accepts a trajectory, and the check that a runtime's safety limits sit inside them.
//!
//! The controller is a black box to the policy; its ranges are the vehicle's. A runtime whose
//! cage allows more than the vehicle accepts emits plans the vehicle refuses, and the car then
//! keeps executing its last accepted plan. [`ControllerLimits::admits`] is the check a node
//! makes before it drives.

use serde::{Deserialize, Serialize};

use crate::config::SafetyLimits;

/// The car controller's acceptance ranges (after Apollo's trajectory checker, DESIGN §5).
/// They deliberately differ from the runtime's safety limits, which sit inside them.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ControllerLimits {
    /// Lowest point speed, m/s. Default −0.1.
    pub min_speed: f32,
    /// Highest point speed, m/s. Default 40.
    pub max_speed: f32,
    /// Lowest point acceleration, m/s². Default −4.5.
    pub min_accel: f32,
    /// Highest point acceleration, m/s². Default 4.
    pub max_accel: f32,
    /// Largest lateral acceleration v²|κ|, m/s². Default 4.
    pub max_lateral_accel: f32,
    /// Largest |jerk|, m/s³. Default 4.
    pub max_jerk: f32,
    /// Largest |curvature|, 1/m. Default 0.2.
    pub max_curvature: f32,
    /// Largest |dκ/ds|, 1/m². Default 0.02.
    pub max_dkappa_ds: f32,
    /// Largest distance of point 0 from the ego pose, m. Default 0.5.
    pub max_start_offset: f32,
    /// Largest |heading| of point 0 relative to the ego heading, rad. Default 0.2.
    pub max_start_heading: f32,
    /// Largest |speed of point 0 − ego speed|, m/s. Default 1.0.
    pub max_start_speed_error: f32,
}

impl Default for ControllerLimits {
    fn default() -> Self {
        Self {
            min_speed: -0.1,
            max_speed: 40.0,
            min_accel: -4.5,
            max_accel: 4.0,
            max_lateral_accel: 4.0,
            max_jerk: 4.0,
            max_curvature: 0.2,
            max_dkappa_ds: 0.02,
            max_start_offset: 0.5,
            max_start_heading: 0.2,
            max_start_speed_error: 1.0,
        }
    }
}

/// A safety limit that allows more than the vehicle accepts.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LimitOutside {
    /// The safety limit, as its key under `[limits]`, e.g. `max_jerk`.
    pub limit: &'static str,
    /// Its value.
    pub value: f32,
    /// The controller range it must not exceed, e.g. `controller.max_jerk`.
    pub vehicle: &'static str,
    /// That range's bound (a magnitude: the deceleration bounds compare with −`min_accel`).
    pub bound: f32,
}

impl core::fmt::Display for LimitOutside {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(
            f,
            "safety limit {} = {} allows more than the vehicle accepts ({} = {})",
            self.limit, self.value, self.vehicle, self.bound
        )
    }
}

#[cfg(feature = "std")]
impl std::error::Error for LimitOutside {}

impl ControllerLimits {
    /// Safety limits a margin inside these ranges: what a deployment's cage uses when it
    /// feeds this controller, so that every plan the cage lets through or repairs is one the
    /// controller accepts (the cage has no start-pose rules: it plans from the ego pose).
    /// Everything the controller does not constrain is taken from `base`.
    pub fn safety_limits_within(&self, base: SafetyLimits) -> SafetyLimits {
        const MARGIN: f32 = 0.9;
        SafetyLimits {
            max_speed: base.max_speed.min(MARGIN * self.max_speed),
            max_accel: base.max_accel.min(MARGIN * self.max_accel),
            max_decel: base.max_decel.min(MARGIN * -self.min_accel),
            max_jerk: base.max_jerk.min(MARGIN * self.max_jerk),
            max_curvature: base.max_curvature.min(MARGIN * self.max_curvature),
            max_curvature_rate: base.max_curvature_rate.min(MARGIN * self.max_dkappa_ds),
            max_lateral_accel: base.max_lateral_accel.min(MARGIN * self.max_lateral_accel),
            brake_jerk: base.brake_jerk.min(MARGIN * self.max_jerk),
            mrm_decel: base.mrm_decel.min(MARGIN * -self.min_accel),
            ..base
        }
    }

    /// `Ok` when every limit of `limits` that the controller also constrains is at or inside
    /// the controller's range (so every command the cage emits, braking and the minimum-risk
    /// manoeuvre included, is one it accepts); otherwise the first limit outside.
    pub fn admits(&self, limits: &SafetyLimits) -> Result<(), LimitOutside> {
        let decel = -self.min_accel;
        let pairs: [(&'static str, f32, &'static str, f32); 10] = [
            ("max_speed", limits.max_speed, "controller.max_speed", self.max_speed),
            ("max_accel", limits.max_accel, "controller.max_accel", self.max_accel),
            ("max_decel", limits.max_decel, "controller.min_accel", decel),
            ("mrm_decel", limits.mrm_decel, "controller.min_accel", decel),
            ("comfort_decel", limits.comfort_decel, "controller.min_accel", decel),
            ("max_jerk", limits.max_jerk, "controller.max_jerk", self.max_jerk),
            ("brake_jerk", limits.brake_jerk, "controller.max_jerk", self.max_jerk),
            ("max_curvature", limits.max_curvature, "controller.max_curvature", self.max_curvature),
            ("max_curvature_rate", limits.max_curvature_rate, "controller.max_dkappa_ds", self.max_dkappa_ds),
            ("max_lateral_accel", limits.max_lateral_accel, "controller.max_lateral_accel", self.max_lateral_accel),
        ];
        for (limit, value, vehicle, bound) in pairs {
            // `!(value <= bound)` also refuses NaN.
            if !(value <= bound) {
                return Err(LimitOutside { limit, value, vehicle, bound });
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_default_limits_sit_inside_the_default_vehicle() {
        assert_eq!(ControllerLimits::default().admits(&SafetyLimits::default()), Ok(()));
        let vehicle = ControllerLimits::default();
        assert_eq!(vehicle.admits(&vehicle.safety_limits_within(SafetyLimits::default())), Ok(()));
    }

    #[test]
    fn a_looser_limit_is_named_with_the_range_it_exceeds() {
        let limits = SafetyLimits { brake_jerk: 10.0, ..SafetyLimits::default() };
        let e = ControllerLimits::default().admits(&limits).unwrap_err();
        assert_eq!((e.limit, e.vehicle), ("brake_jerk", "controller.max_jerk"));
        let limits = SafetyLimits { max_decel: 6.0, ..SafetyLimits::default() };
        assert_eq!(ControllerLimits::default().admits(&limits).unwrap_err().vehicle, "controller.min_accel");
        let limits = SafetyLimits { max_curvature: f32::NAN, ..SafetyLimits::default() };
        assert_eq!(ControllerLimits::default().admits(&limits).unwrap_err().limit, "max_curvature");
    }
}
