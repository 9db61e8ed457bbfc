//! The frame the knots' lateral offsets are measured in (DESIGN §3).
//!
//! In the lane frame a knot is (distance along the current lane, offset from its centre
//! line); the observation's [`LaneModel`] places that in the ego frame. So a policy's all-zero
//! output follows the lane through any bend, and a held offset of one lane width is a lane
//! change, and exploration noise perturbs a lane-following plan instead of an ego-frame
//! straight line whose every bend the network must produce itself. The ego frame (offsets
//! from the car's own axis) remains for policies trained in it.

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
        if frame.is_lane_relative() { KnotFrame::Lane(*lane) } else { KnotFrame::Ego }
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

/// How far (0–1) a knot `s` m along the lane lies from the car's axis toward its place in the
/// lane ([`NEAR_FADE`]).
fn near_weight(s: f32) -> f32 {
    let u = (s / NEAR_FADE).clamp(0.0, 1.0);
    u * u
}
