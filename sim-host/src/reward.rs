//! The reward (DESIGN §5): every term weighted in [`RewardWeights`] and reported per step.
//!
//! Terms, each already signed and weighted in [`RewardBreakdown`]:
//! - **accepted** (+`accepted`) when the controller accepted the trajectory;
//! - **rejected** (−`rejected`) when it refused it;
//! - **placement** (+`placement` × share of the trajectory's points inside the lane corridor,
//!   i.e. where the car's body stays on the pavement), for any finite trajectory;
//! - **collision** (−`collision`, terminal) on touching an obstacle or another car;
//! - **off_road** (−`off_road`, terminal) when the body centre leaves the pavement, i.e. at
//!   least half the car is on non-drivable surface;
//! - **progress** (+`progress` per metre along the lane centre, negative when going back);
//! - **deviation** (−`deviation` × |offset from the nearest lane centre| / half a lane,
//!   capped at 1);
//! - **comfort** (−`comfort` × D/10) with D the [`disturbance_rating`] of the executed
//!   motion over the step.

use crate::config::RewardWeights;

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
}

impl RewardBreakdown {
    /// Names of the terms, in field order (for CSV headers and reports).
    pub const NAMES: [&'static str; 8] =
        ["accepted", "rejected", "placement", "collision", "off_road", "progress", "deviation", "comfort"];

    /// The terms in field order.
    pub fn terms(&self) -> [f32; 8] {
        [
            self.accepted,
            self.rejected,
            self.placement,
            self.collision,
            self.off_road,
            self.progress,
            self.deviation,
            self.comfort,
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
}

/// The weighted terms for `outcome`.
pub fn evaluate(outcome: &StepOutcome, w: &RewardWeights) -> RewardBreakdown {
    RewardBreakdown {
        accepted: if outcome.accepted { w.accepted } else { 0.0 },
        rejected: if outcome.accepted { 0.0 } else { -w.rejected },
        placement: w.placement * outcome.placement_share.clamp(0.0, 1.0),
        collision: if outcome.collided { -w.collision } else { 0.0 },
        off_road: if outcome.off_road { -w.off_road } else { 0.0 },
        progress: w.progress * outcome.progress,
        deviation: -w.deviation * outcome.deviation.clamp(0.0, 1.0),
        comfort: -w.comfort * outcome.disturbance.clamp(0.0, 10.0) / 10.0,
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
        };
        let r = evaluate(&crash, &w);
        assert_eq!(r.accepted, 0.0);
        assert_eq!(r.rejected, -w.rejected);
        assert_eq!(r.placement, 0.5 * w.placement);
        assert_eq!(r.collision, -w.collision);
        assert_eq!(r.off_road, -w.off_road);
        assert_eq!(r.progress, 2.0 * w.progress);
        assert_eq!(r.deviation, -w.deviation);
        assert_eq!(r.comfort, -0.5 * w.comfort);
        assert!((r.total() - r.terms().iter().sum::<f32>()).abs() < 1e-6);
        let good = evaluate(&StepOutcome { accepted: true, ..StepOutcome::default() }, &w);
        assert_eq!((good.accepted, good.rejected), (w.accepted, 0.0));
    }
}
