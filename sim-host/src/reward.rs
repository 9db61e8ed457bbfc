//! The reward (DESIGN §5): every term weighted in [`RewardWeights`] and reported per step.
//!
//! The weights make progress in lane, safely and smoothly, what pays: every positive term
//! but acceptance is paid per metre driven, so a car at rest earns nothing, and a collision
//! or an exit from the road costs what 133 m of driving earns ([`RewardWeights`] gives each
//! weight's reason).
//!
//! Terms, each already signed and weighted in [`RewardBreakdown`]:
//! - **accepted** (+`accepted`) when the controller accepted the trajectory;
//! - **rejected** (−`rejected`) when it refused it;
//! - **placement** (+`placement` per metre of progress × share of the trajectory's points
//!   inside the lane corridor, i.e. where the car's body stays on the pavement);
//! - **collision** (−`collision`, terminal) on touching an obstacle or another car;
//! - **off_road** (−`off_road`, terminal) when the body centre leaves the pavement, i.e. at
//!   least half the car is on non-drivable surface;
//! - **progress** (+`progress` per metre along the lane centre, negative when going back);
//! - **deviation** (−`deviation` × |offset from the nearest lane centre| / half a lane,
//!   capped at 1);
//! - **comfort** (−`comfort` × D/10) with D the [`disturbance_rating`] of the executed
//!   motion over the step;
//! - **intervention** (−`intervention` × what the safety cage had to change: the share of the
//!   plan its limit repair replaced, plus 1 when its corridor rule steered or braked, 2 for
//!   the minimum-risk manoeuvre; braking for an obstacle is not charged). Shielded RL:
//!   without it a policy leans on the cage, and random actions through the cage earn more
//!   than standing still.

use crate::config::RewardWeights;
use egodrive_shared::{SafetyReport, SafetyRule};

/// The weighted reward terms of one step; their sum is the reward.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RewardBreakdown {
    /// Controller acceptance (≥ 0).
    pub accepted: f32,
    /// Controller rejection (≤ 0).
    pub rejected: f32,
    /// Trajectory placement in the corridor (≥ 0).
    pub placement: f32,
    /// Collision (≤ 0).
    pub collision: f32,
    /// Non-drivable surface (≤ 0).
    pub off_road: f32,
    /// Progress along the lane centre.
    pub progress: f32,
    /// Lateral deviation from the lane centre (≤ 0).
    pub deviation: f32,
    /// Comfort, from the disturbance rating (≤ 0).
    pub comfort: f32,
    /// What the safety cage had to change (≤ 0).
    pub intervention: f32,
}

impl RewardBreakdown {
    /// Names of the terms, in field order (for CSV headers and reports).
    pub const NAMES: [&'static str; 9] = [
        "accepted",
        "rejected",
        "placement",
        "collision",
        "off_road",
        "progress",
        "deviation",
        "comfort",
        "intervention",
    ];

    /// The terms in field order.
    pub fn terms(&self) -> [f32; 9] {
        [
            self.accepted,
            self.rejected,
            self.placement,
            self.collision,
            self.off_road,
            self.progress,
            self.deviation,
            self.comfort,
            self.intervention,
        ]
    }

    /// The reward: the sum of the terms.
    pub fn total(&self) -> f32 {
        self.terms().iter().sum()
    }

    /// Adds `other` term by term (for episode sums).
    pub fn add(&mut self, other: &RewardBreakdown) {
        self.accepted += other.accepted;
        self.rejected += other.rejected;
        self.placement += other.placement;
        self.collision += other.collision;
        self.off_road += other.off_road;
        self.progress += other.progress;
        self.deviation += other.deviation;
        self.comfort += other.comfort;
        self.intervention += other.intervention;
    }
}

/// What happened in one step, as the reward sees it.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct StepOutcome {
    /// The controller accepted the trajectory.
    pub accepted: bool,
    /// Share of trajectory points inside the lane corridor, in [0, 1] (0 if non-finite).
    pub placement_share: f32,
    /// A collision happened.
    pub collided: bool,
    /// The car reached non-drivable surface.
    pub off_road: bool,
    /// Progress along the track, m.
    pub progress: f32,
    /// |offset from the nearest lane centre| / half a lane, in [0, 1].
    pub deviation: f32,
    /// Disturbance rating D of the executed motion, in [0, 10].
    pub disturbance: f32,
    /// What the safety cage changed of the plan, in [0, 2] ([`cage_change`]).
    pub cage_change: f32,
}

/// What the safety cage changed of a plan, from its report: the share its limit repair
/// replaced (1 − blend, when a limit rule acted), plus 1 when its corridor rule acted; 2 for
/// the minimum-risk manoeuvre. 0 for a plan no cage touched (the scripted baseline's).
pub fn cage_change(report: &SafetyReport) -> f32 {
    const LIMITS: [SafetyRule; 6] = [
        SafetyRule::SpeedLimit,
        SafetyRule::AccelLimit,
        SafetyRule::JerkLimit,
        SafetyRule::CurvatureLimit,
        SafetyRule::LateralAccelLimit,
        SafetyRule::HeadingLimit,
    ];
    let f = report.flags;
    if f.contains(SafetyRule::MinimumRiskManeuver) {
        return 2.0;
    }
    let mut change = 0.0;
    if LIMITS.iter().any(|r| f.contains(*r)) {
        change += (1.0 - report.blend).clamp(0.0, 1.0);
    }
    if f.contains(SafetyRule::Corridor) {
        change += 1.0;
    }
    change
}

/// The weighted terms for `outcome`.
pub fn evaluate(outcome: &StepOutcome, w: &RewardWeights) -> RewardBreakdown {
    RewardBreakdown {
        accepted: if outcome.accepted { w.accepted } else { 0.0 },
        rejected: if outcome.accepted { 0.0 } else { -w.rejected },
        placement: w.placement * outcome.placement_share.clamp(0.0, 1.0) * outcome.progress.max(0.0),
        collision: if outcome.collided { -w.collision } else { 0.0 },
        off_road: if outcome.off_road { -w.off_road } else { 0.0 },
        progress: w.progress * outcome.progress,
        deviation: -w.deviation * outcome.deviation.clamp(0.0, 1.0),
        comfort: -w.comfort * outcome.disturbance.clamp(0.0, 10.0) / 10.0,
        intervention: -w.intervention * outcome.cage_change.clamp(0.0, 2.0),
    }
}

/// Peaks of the executed motion over one step.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct MotionPeaks {
    /// Largest |longitudinal acceleration|, m/s².
    pub long_accel: f32,
    /// Largest |lateral acceleration|, m/s².
    pub lat_accel: f32,
    /// Largest |longitudinal jerk|, m/s³.
    pub jerk: f32,
}

impl MotionPeaks {
    /// Widens the peaks by one sample.
    pub fn observe(&mut self, long_accel: f32, lat_accel: f32, jerk: f32) {
        self.long_accel = self.long_accel.max(long_accel.abs());
        self.lat_accel = self.lat_accel.max(lat_accel.abs());
        self.jerk = self.jerk.max(jerk.abs());
    }
}

/// Acceleration (m/s², combined) → D breakpoints: 0 none, 1–3 harmless, 4–6 unpleasant,
/// 7–9 dangerous, 10 uncontrollable (after the disturbance scale of Kleen 2012).
const ACCEL_SCALE: [(f32, f32); 6] = [(0.5, 0.0), (1.5, 1.0), (2.5, 3.0), (4.0, 6.0), (6.0, 9.0), (8.0, 10.0)];
/// Jerk (m/s³) → D breakpoints on the same scale.
const JERK_SCALE: [(f32, f32); 6] = [(1.0, 0.0), (2.0, 1.0), (4.0, 3.0), (8.0, 6.0), (15.0, 9.0), (25.0, 10.0)];

fn piecewise(table: &[(f32, f32); 6], x: f32) -> f32 {
    if !(x > table[0].0) {
        return if x.is_nan() { 10.0 } else { table[0].1 };
    }
    for w in table.windows(2) {
        let ((x0, y0), (x1, y1)) = (w[0], w[1]);
        if x <= x1 {
            return y0 + (y1 - y0) * (x - x0) / (x1 - x0);
        }
    }
    10.0
}

/// The disturbance rating D ∈ [0, 10] of motion with these peaks: the worse of the combined
/// acceleration's and the jerk's ratings.
pub fn disturbance_rating(peaks: &MotionPeaks) -> f32 {
    let accel = peaks.long_accel.hypot(peaks.lat_accel);
    piecewise(&ACCEL_SCALE, accel).max(piecewise(&JERK_SCALE, peaks.jerk))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn disturbance_grows_from_none_to_uncontrollable() {
        let d = |a: f32, j: f32| disturbance_rating(&MotionPeaks { long_accel: a, lat_accel: 0.0, jerk: j });
        assert_eq!(d(0.2, 0.5), 0.0);
        assert!((1.0..=3.0).contains(&d(2.0, 0.5)), "harmless {}", d(2.0, 0.5));
        assert!((4.0..=6.0).contains(&d(3.5, 0.5)));
        assert!((7.0..=9.0).contains(&d(5.0, 0.5)));
        assert_eq!(d(9.0, 0.0), 10.0);
        assert!(d(0.0, 10.0) > 6.0);
        assert_eq!(d(f32::NAN, 0.0), 10.0);
    }

    #[test]
    fn every_term_has_its_sign_and_weight() {
        let w = RewardWeights::default();
        let crash = StepOutcome {
            accepted: false,
            placement_share: 0.5,
            collided: true,
            off_road: true,
            progress: 2.0,
            deviation: 2.0,
            disturbance: 5.0,
            cage_change: 1.5,
        };
        let r = evaluate(&crash, &w);
        assert_eq!(r.accepted, 0.0);
        assert_eq!(r.rejected, -w.rejected);
        assert_eq!(r.placement, 0.5 * w.placement * 2.0);
        assert_eq!(r.collision, -w.collision);
        assert_eq!(r.off_road, -w.off_road);
        assert_eq!(r.progress, 2.0 * w.progress);
        assert_eq!(r.deviation, -w.deviation);
        assert_eq!(r.comfort, -0.5 * w.comfort);
        assert_eq!(r.intervention, -1.5 * w.intervention);
        assert!((r.total() - r.terms().iter().sum::<f32>()).abs() < 1e-6);
        let good = evaluate(&StepOutcome { accepted: true, ..StepOutcome::default() }, &w);
        assert_eq!((good.accepted, good.rejected), (w.accepted, 0.0));
    }

    #[test]
    fn standing_still_earns_nothing_and_a_crash_costs_more_than_a_hundred_metres() {
        let w = RewardWeights::default();
        let standing = StepOutcome { accepted: true, placement_share: 1.0, ..StepOutcome::default() };
        assert!(evaluate(&standing, &w).total().abs() < 1e-6);
        // 0.9 m a decision (9 m/s) in lane, on the pavement.
        let driving = StepOutcome { accepted: true, placement_share: 1.0, progress: 0.9, ..StepOutcome::default() };
        let per_metre = evaluate(&driving, &w).total() / 0.9;
        assert!(w.collision >= 100.0 * per_metre, "{} vs {per_metre}", w.collision);
    }
}
