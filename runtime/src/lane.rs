//! The frame the knots' lateral offsets are measured in (DESIGN §3).
//!
//! In the lane frame a knot is (distance along the current lane, offset from its centre
//! line); the observation's [`LaneModel`] places that in the ego frame. So a policy's all-zero
//! output follows the lane through any bend, and a held offset of one lane width is a lane
//! change, and exploration noise perturbs a lane-following plan instead of an ego-frame
//! straight line whose every bend the network must produce itself. The ego frame (offsets
//! from the car's own axis) remains for policies trained in it.

use egodrive_shared::dims::KNOTS;
use egodrive_shared::{LaneModel, LateralFrame};

/// Distance within which a knot is drawn from its place in the lane toward the car's own
/// axis, m: the knot k m ahead lies (k/3)² of the way from the point k m straight ahead to its
/// place in the lane. Why: a car cannot move sideways without moving on. Without the fade a
/// car at rest (every knot at distance 0) with the lane model's offset (which flickers by
/// centimetres from frame to frame) or heading error plans a sideways jump that breaks the
/// curvature limit, and the cage replaces every plan of a car at rest; a fade quadratic in the
/// distance keeps such a start-up plan's curvature bounded. At 9 m/s the first knot lies 4.5 m
/// ahead and has its whole place in the lane.
pub const NEAR_FADE: f32 = 3.0;

/// Where the knots' lateral offsets are measured from, for one observation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum KnotFrame {
    /// From the car's own x axis: a knot (s, n) is the ego-frame point (s, n).
    Ego,
    /// From the centre line of the lane the model describes.
    Lane(LaneModel),
}

impl KnotFrame {
    /// The frame `frame` names, with `lane` as the observation reports it.
    pub fn new(frame: LateralFrame, lane: &LaneModel) -> Self {
        if frame == LateralFrame::LANE { KnotFrame::Lane(*lane) } else { KnotFrame::Ego }
    }

    /// The ego-frame point [x, y] of the knot `s` m along the frame's axis and `n` m to its
    /// left.
    pub fn to_ego(&self, s: f32, n: f32) -> [f32; 2] {
        match self {
            KnotFrame::Ego => [s, n],
            KnotFrame::Lane(lane) => {
                // The distance ahead at which the centre line has run `s` m (one correction
                // for its mean slope is within centimetres for the slopes a lane model has).
                let mid = lane.slope_at(0.5 * s);
                let x = s / libm::sqrtf(1.0 + mid * mid);
                let m = lane.slope_at(x);
                let norm = libm::sqrtf(1.0 + m * m);
                let (lx, ly) = (x - n * m / norm, lane.center_at(x) + n / norm);
                let w = near_weight(s);
                [s + w * (lx - s), w * ly]
            }
        }
    }

    /// The distance `s` along the frame's axis and the offset `n` from it of the ego-frame
    /// point (x, y): the inverse of [`KnotFrame::to_ego`], by three corrections of a first-order
    /// guess (within millimetres on a lane model's slopes and curvatures).
    pub fn from_ego(&self, x: f32, y: f32) -> (f32, f32) {
        match self {
            KnotFrame::Ego => (x, y),
            KnotFrame::Lane(lane) => {
                let m = lane.slope_at(x);
                let norm = libm::sqrtf(1.0 + m * m);
                let mut s = x * norm;
                let w = near_weight(s);
                // Near the car every offset maps to (nearly) its axis: take its own offset.
                if w <= 1e-3 {
                    return (s, self.ego_offset().0);
                }
                let mut n = (y / w - lane.center_at(x)) * norm;
                for _ in 0..3 {
                    let [xe, ye] = self.to_ego(s, n);
                    let w = near_weight(s).max(1e-3);
                    s += x - xe;
                    n += (y - ye) * norm / w;
                }
                (s, n)
            }
        }
    }

    /// The ego-frame point of knot `knot` (0–5) of a plan whose knots lie `s` m along the
    /// axis. In the lane frame the knot's offset `n` is where the plan heads: knot k lies a
    /// share q(τ) = 10τ³ − 15τ⁴ + 6τ⁵ (τ = (k+1)/6, the minimum-jerk shape: [`approach`]) of
    /// the way from the car's own offset to `n`, plus the car's heading relative to the lane,
    /// carried on and faded out over the horizon (m0·s·(1 − τ)²). So all zeros is a smooth
    /// return to the lane centre that leaves along the car's heading, a held offset of one
    /// lane width is a minimum-jerk lane change that keeps the lateral speed it has built up
    /// from one decision's plan to the next, and an output (the mean or its noise) moves the
    /// plan least near the car, where the car can least follow it. In the ego frame the knot
    /// is (s, n).
    pub fn place(&self, knot: usize, s: f32, n: f32) -> [f32; 2] {
        match self {
            KnotFrame::Ego => [s, n],
            KnotFrame::Lane(_) => {
                let (own, q) = self.own_line(knot, s);
                self.to_ego(s, own + q * (n - self.ego_offset().0))
            }
        }
    }

    /// The offset `n` that [`KnotFrame::place`] places at the ego-frame point (x, y) as knot
    /// `knot`, and the knot's distance along the axis.
    pub fn unplace(&self, knot: usize, x: f32, y: f32) -> (f32, f32) {
        let (s, reached) = self.from_ego(x, y);
        match self {
            KnotFrame::Ego => (s, reached),
            KnotFrame::Lane(_) => {
                let (own, q) = self.own_line(knot, s);
                (s, self.ego_offset().0 + (reached - own) / q.max(1e-3))
            }
        }
    }

    /// Where knot `knot`, `s` m along the lane, lies when its offset is the car's own: the
    /// car's offset plus its heading carried on and faded out, and the share q of the way to
    /// its own offset the knot goes.
    fn own_line(&self, knot: usize, s: f32) -> (f32, f32) {
        let (e, m0) = self.ego_offset();
        let tau = ((knot + 1) as f32 / KNOTS as f32).min(1.0);
        let u = 1.0 - tau;
        (e + m0 * s * u * u, approach(knot))
    }

    /// Where the car is in this frame: its offset from the axis, m, and the slope of its
    /// heading relative to the axis (0 and 0 in the ego frame).
    pub fn ego_offset(&self) -> (f32, f32) {
        match self {
            KnotFrame::Ego => (0.0, 0.0),
            KnotFrame::Lane(lane) => {
                let norm = libm::sqrtf(1.0 + lane.heading * lane.heading);
                (-lane.center_offset / norm, -lane.heading)
            }
        }
    }
}

/// The share of the way from the car's own offset to its own that knot `knot` (0–5) of a
/// lane-frame plan goes: the minimum-jerk shape q(τ) = 10τ³ − 15τ⁴ + 6τ⁵ at τ = (k+1)/6
/// (0.036, 0.21, 0.5, 0.79, 0.96, 1).
pub fn approach(knot: usize) -> f32 {
    let tau = ((knot + 1) as f32 / KNOTS as f32).min(1.0);
    tau * tau * tau * (10.0 + tau * (-15.0 + 6.0 * tau))
}

/// How far (0–1) a knot `s` m along the lane lies from the car's axis toward its place in the
/// lane ([`NEAR_FADE`]).
fn near_weight(s: f32) -> f32 {
    let u = (s / NEAR_FADE).clamp(0.0, 1.0);
    u * u
}
