//! The controller's acceptance check: value ranges after Apollo's trajectory checker.

use egodrive_shared::Trajectory;

use crate::config::ControllerLimits;

/// Why the controller refused a trajectory. Checked in declaration order; the first
/// violation is the reason.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum RejectReason {
    /// The command answers another agent's or an older observation: its frame is unknown.
    WrongObservation,
    /// A value is NaN or infinite.
    NonFinite,
    /// Point 0 is not at the ego pose (position or heading too far off).
    StartOffPose,
    /// Point 0's speed is not the ego speed.
    StartSpeedMismatch,
    /// Point times do not strictly increase.
    TimeNotIncreasing,
    /// Arc length decreases somewhere.
    ArcLengthDecreasing,
    /// A point's speed is outside [min_speed, max_speed].
    SpeedOutOfRange,
    /// A point's acceleration is outside [min_accel, max_accel].
    AccelOutOfRange,
    /// A point's lateral acceleration v²|κ| exceeds the limit.
    LateralAccelOutOfRange,
    /// A point's |jerk| exceeds the limit.
    JerkOutOfRange,
    /// A point's |curvature| exceeds the limit.
    CurvatureOutOfRange,
    /// A point's |dκ/ds| exceeds the limit.
    CurvatureRateOutOfRange,
}

impl RejectReason {
    /// Every reason, in check order.
    pub const ALL: [RejectReason; 12] = [
        RejectReason::WrongObservation,
        RejectReason::NonFinite,
        RejectReason::StartOffPose,
        RejectReason::StartSpeedMismatch,
        RejectReason::TimeNotIncreasing,
        RejectReason::ArcLengthDecreasing,
        RejectReason::SpeedOutOfRange,
        RejectReason::AccelOutOfRange,
        RejectReason::LateralAccelOutOfRange,
        RejectReason::JerkOutOfRange,
        RejectReason::CurvatureOutOfRange,
        RejectReason::CurvatureRateOutOfRange,
    ];

    /// Index in [`RejectReason::ALL`].
    pub fn index(self) -> usize {
        self as usize
    }

    /// A short snake_case name, for logs and CSV headers.
    pub fn name(self) -> &'static str {
        match self {
            RejectReason::WrongObservation => "wrong_observation",
            RejectReason::NonFinite => "non_finite",
            RejectReason::StartOffPose => "start_off_pose",
            RejectReason::StartSpeedMismatch => "start_speed_mismatch",
            RejectReason::TimeNotIncreasing => "time_not_increasing",
            RejectReason::ArcLengthDecreasing => "arc_length_decreasing",
            RejectReason::SpeedOutOfRange => "speed_out_of_range",
            RejectReason::AccelOutOfRange => "accel_out_of_range",
            RejectReason::LateralAccelOutOfRange => "lateral_accel_out_of_range",
            RejectReason::JerkOutOfRange => "jerk_out_of_range",
            RejectReason::CurvatureOutOfRange => "curvature_out_of_range",
            RejectReason::CurvatureRateOutOfRange => "curvature_rate_out_of_range",
        }
    }
}

impl core::fmt::Display for RejectReason {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.write_str(self.name())
    }
}

/// What the controller did with one trajectory.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum ControllerVerdict {
    /// Accepted: it is now the running plan.
    Accepted,
    /// Rejected for this reason: the previous plan keeps running.
    Rejected(RejectReason),
}

impl ControllerVerdict {
    /// Whether the trajectory was accepted.
    pub fn is_accepted(self) -> bool {
        self == ControllerVerdict::Accepted
    }
}

/// How often each reason fired.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct RejectionCounts([u64; RejectReason::ALL.len()]);

impl RejectionCounts {
    /// Counts one rejection.
    pub fn record(&mut self, reason: RejectReason) {
        if let Some(c) = self.0.get_mut(reason.index()) {
            *c += 1;
        }
    }

    /// Rejections for `reason`.
    pub fn get(&self, reason: RejectReason) -> u64 {
        self.0.get(reason.index()).copied().unwrap_or(0)
    }

    /// All rejections.
    pub fn total(&self) -> u64 {
        self.0.iter().sum()
    }

    /// Adds `other`'s counts.
    pub fn add(&mut self, other: &RejectionCounts) {
        for (a, b) in self.0.iter_mut().zip(other.0) {
            *a += b;
        }
    }
}

/// Checks `trajectory` (ego frame of the observation, whose speed was `ego_speed`) against
/// `limits`; the error is the first violation in [`RejectReason`] order.
pub fn check(trajectory: &Trajectory, ego_speed: f32, limits: &ControllerLimits) -> Result<(), RejectReason> {
    let pts = &trajectory.points;
    if !pts.iter().all(|p| p.is_finite()) {
        return Err(RejectReason::NonFinite);
    }
    let first = &pts[0];
    if first.x.hypot(first.y) > limits.max_start_offset || first.heading.abs() > limits.max_start_heading {
        return Err(RejectReason::StartOffPose);
    }
    if (first.speed - ego_speed).abs() > limits.max_start_speed_error {
        return Err(RejectReason::StartSpeedMismatch);
    }
    if pts.windows(2).any(|w| !(w[1].time > w[0].time)) {
        return Err(RejectReason::TimeNotIncreasing);
    }
    if pts.windows(2).any(|w| w[1].arc_length < w[0].arc_length) {
        return Err(RejectReason::ArcLengthDecreasing);
    }
    if pts.iter().any(|p| p.speed < limits.min_speed || p.speed > limits.max_speed) {
        return Err(RejectReason::SpeedOutOfRange);
    }
    if pts.iter().any(|p| p.accel < limits.min_accel || p.accel > limits.max_accel) {
        return Err(RejectReason::AccelOutOfRange);
    }
    if pts.iter().any(|p| p.speed * p.speed * p.curvature.abs() > limits.max_lateral_accel) {
        return Err(RejectReason::LateralAccelOutOfRange);
    }
    if pts.iter().any(|p| p.jerk.abs() > limits.max_jerk) {
        return Err(RejectReason::JerkOutOfRange);
    }
    if pts.iter().any(|p| p.curvature.abs() > limits.max_curvature) {
        return Err(RejectReason::CurvatureOutOfRange);
    }
    if pts.iter().any(|p| p.dkappa_ds.abs() > limits.max_dkappa_ds) {
        return Err(RejectReason::CurvatureRateOutOfRange);
    }
    Ok(())
}
