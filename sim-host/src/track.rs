//! The three-lane stadium oval: centre-line geometry as a function of station, projection of
//! world points to (station, lateral offset), lanes, and the surface class at any point.
//!
//! World frame: origin at the oval's centre, x along the straights, y up the page, z up.
//! Cars drive counter-clockwise, so "left" (positive offset) points to the infield. The
//! reference line is the middle lane's centre: the bottom straight runs from
//! (−L/2, −R) to (L/2, −R), then the right turn about (L/2, 0), the top straight back, and
//! the left turn about (−L/2, 0). Station `s` = 0 at the start of the bottom straight.

use core::f32::consts::{FRAC_PI_2, PI, TAU};

use egodrive_shared::Class;

use crate::config::TrackLayout;

/// A position and heading in the world frame.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Pose {
    /// x, m.
    pub x: f32,
    /// y, m.
    pub y: f32,
    /// Heading, rad, counter-clockwise from +x.
    pub yaw: f32,
}

impl Pose {
    /// The world point at (`fx` forward, `fy` left) in this pose's frame.
    pub fn to_world(&self, fx: f32, fy: f32) -> (f32, f32) {
        let (s, c) = self.yaw.sin_cos();
        (self.x + c * fx - s * fy, self.y + s * fx + c * fy)
    }

    /// The world point (`wx`, `wy`) in this pose's frame (forward, left).
    pub fn to_local(&self, wx: f32, wy: f32) -> (f32, f32) {
        let (s, c) = self.yaw.sin_cos();
        let (dx, dy) = (wx - self.x, wy - self.y);
        (c * dx + s * dy, -s * dx + c * dy)
    }
}

/// Track coordinates of a point: station along the reference line and offset to its left.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Frenet {
    /// Station along the reference line, m, in [0, lap length).
    pub s: f32,
    /// Lateral offset, m, positive to the left (towards the infield).
    pub d: f32,
}

/// The oval's geometry.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Track {
    layout: TrackLayout,
    half_straight: f32,
    radius: f32,
    lap: f32,
    road_half: f32,
}

/// Wraps an angle into (−π, π].
pub fn wrap_angle(a: f32) -> f32 {
    let mut a = a % TAU;
    if a > PI {
        a -= TAU;
    } else if a <= -PI {
        a += TAU;
    }
    a
}

impl Track {
    /// The oval of `layout` (assumed validated by [`crate::SimConfig::validate`]).
    pub fn new(layout: TrackLayout) -> Self {
        let radius = layout.turn_radius;
        Self {
            layout,
            half_straight: 0.5 * layout.straight_length,
            radius,
            lap: 2.0 * layout.straight_length + TAU * radius,
            road_half: 0.5 * layout.lane_width * layout.lanes as f32,
        }
    }

    /// The layout this track was built from.
    pub fn layout(&self) -> &TrackLayout {
        &self.layout
    }

    /// Length of one lap on the reference line (the middle lane's centre), m.
    pub fn lap_length(&self) -> f32 {
        self.lap
    }

    /// Half the paved width (edge to reference line), m.
    pub fn road_half_width(&self) -> f32 {
        self.road_half
    }

    /// Number of lanes.
    pub fn lanes(&self) -> usize {
        self.layout.lanes as usize
    }

    /// Offset of lane `lane`'s centre, m; lane 0 is the outermost (rightmost).
    pub fn lane_offset(&self, lane: usize) -> f32 {
        (lane as f32 - 0.5 * (self.layout.lanes as f32 - 1.0)) * self.layout.lane_width
    }

    /// The lane whose centre is nearest to offset `d`.
    pub fn nearest_lane(&self, d: f32) -> usize {
        let idx = (d / self.layout.lane_width + 0.5 * (self.layout.lanes as f32 - 1.0)).round();
        idx.clamp(0.0, self.layout.lanes as f32 - 1.0) as usize
    }

    /// Station wrapped into [0, lap length).
    pub fn wrap(&self, s: f32) -> f32 {
        let w = s.rem_euclid(self.lap);
        if w >= self.lap { 0.0 } else { w }
    }

    /// Signed along-track distance from `from` to `to`, in (−lap/2, lap/2].
    pub fn delta_s(&self, from: f32, to: f32) -> f32 {
        let mut d = (to - from).rem_euclid(self.lap);
        if d > 0.5 * self.lap {
            d -= self.lap;
        }
        d
    }

    /// Signed curvature of the line at offset `d` at station `s`, 1/m (positive turns left).
    pub fn curvature(&self, s: f32, d: f32) -> f32 {
        let s = self.wrap(s);
        let l = self.layout.straight_length;
        let on_turn = (s >= l && s < l + PI * self.radius) || s >= 2.0 * l + PI * self.radius;
        if on_turn { 1.0 / (self.radius - d) } else { 0.0 }
    }

    /// The world pose at station `s`, offset `d`, heading along the track.
    pub fn pose(&self, s: f32, d: f32) -> Pose {
        let s = self.wrap(s);
        let (l, h, r) = (self.layout.straight_length, self.half_straight, self.radius);
        let turn = PI * r;
        if s < l {
            Pose { x: -h + s, y: -r + d, yaw: 0.0 }
        } else if s < l + turn {
            let theta = -FRAC_PI_2 + (s - l) / r;
            let rr = r - d;
            Pose { x: h + rr * theta.cos(), y: rr * theta.sin(), yaw: wrap_angle(theta + FRAC_PI_2) }
        } else if s < 2.0 * l + turn {
            Pose { x: h - (s - l - turn), y: r - d, yaw: PI }
        } else {
            let theta = FRAC_PI_2 + (s - 2.0 * l - turn) / r;
            let rr = r - d;
            Pose { x: -h + rr * theta.cos(), y: rr * theta.sin(), yaw: wrap_angle(theta + FRAC_PI_2) }
        }
    }

    /// The track coordinates of world point (`x`, `y`).
    pub fn project(&self, x: f32, y: f32) -> Frenet {
        let (l, h, r) = (self.layout.straight_length, self.half_straight, self.radius);
        if x.abs() <= h {
            if y < 0.0 { Frenet { s: x + h, d: y + r } } else { Frenet { s: l + PI * r + (h - x), d: r - y } }
        } else if x > h {
            let dx = x - h;
            let theta = y.atan2(dx);
            Frenet { s: l + (theta + FRAC_PI_2) * r, d: r - (dx * dx + y * y).sqrt() }
        } else {
            let dx = x + h;
            let mut theta = y.atan2(dx);
            if theta < 0.0 {
                theta += TAU;
            }
            let s = 2.0 * l + PI * r + (theta - FRAC_PI_2) * r;
            Frenet { s: self.wrap(s), d: r - (dx * dx + y * y).sqrt() }
        }
    }

    /// The surface class at `at`. `footprint` is the size of the area one sample stands for
    /// (a camera pixel's ground width, m): painted lines are widened to it so that a line
    /// far away still shows as a line instead of flickering between samples.
    pub fn surface(&self, at: Frenet, footprint: f32) -> Class {
        let a = at.d.abs();
        let lw = self.layout.line_width;
        if a > self.road_half {
            return if a > self.road_half + self.layout.shoulder_width { Class::Terrain } else { Class::Shoulder };
        }
        let half = (0.5 * lw).max(0.5 * footprint);
        if (a - (self.road_half - 0.5 * lw)).abs() < half {
            return Class::RoadLine;
        }
        let lanes = self.layout.lanes as usize;
        for i in 1..lanes {
            let line = (i as f32 - 0.5 * lanes as f32) * self.layout.lane_width;
            if (at.d - line).abs() < half && at.s.rem_euclid(self.layout.dash_period) < self.layout.dash_length {
                return Class::RoadLine;
            }
        }
        Class::Road
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn track() -> Track {
        Track::new(TrackLayout::default())
    }

    #[test]
    fn lap_is_two_straights_and_two_half_circles_on_the_middle_lane() {
        let t = track();
        assert!((t.lap_length() - (600.0 + TAU * 100.0)).abs() < 1e-3);
        // Walk the reference line: the summed chord lengths match the lap length.
        let n = 20_000;
        let mut len = 0.0f64;
        let mut prev = t.pose(0.0, 0.0);
        for i in 1..=n {
            let p = t.pose(t.lap_length() * i as f32 / n as f32, 0.0);
            len += ((p.x - prev.x) as f64).hypot((p.y - prev.y) as f64);
            prev = p;
        }
        assert!((len - t.lap_length() as f64).abs() < 0.05, "walked {len}");
    }

    #[test]
    fn three_lanes_of_3_5_m_with_the_middle_one_on_the_reference_line() {
        let t = track();
        assert_eq!(t.lanes(), 3);
        assert_eq!([t.lane_offset(0), t.lane_offset(1), t.lane_offset(2)], [-3.5, 0.0, 3.5]);
        assert_eq!(t.road_half_width(), 5.25);
        for s in [10.0, 350.0, 700.0, 1100.0] {
            let (a, b) = (t.pose(s, t.lane_offset(0)), t.pose(s, t.lane_offset(1)));
            assert!(((a.x - b.x).hypot(a.y - b.y) - 3.5).abs() < 1e-3);
            assert_eq!(t.nearest_lane(t.lane_offset(2) - 1.0), 2);
        }
    }

    #[test]
    fn turns_have_radius_100_m_on_the_middle_lane() {
        let t = track();
        let mid_turn = 300.0 + 50.0 * PI;
        assert_eq!(t.curvature(mid_turn, 0.0), 0.01);
        assert!((t.curvature(mid_turn, -3.5) - 1.0 / 103.5).abs() < 1e-7);
        assert_eq!(t.curvature(150.0, 0.0), 0.0);
        // Measured curvature: heading change over arc length.
        let (a, b) = (t.pose(320.0, 0.0), t.pose(330.0, 0.0));
        assert!((wrap_angle(b.yaw - a.yaw) / 10.0 - 0.01).abs() < 1e-5);
        // The turn centre is 100 m from the reference line.
        let p = t.pose(mid_turn, 0.0);
        assert!(((p.x - 150.0).hypot(p.y) - 100.0).abs() < 1e-3);
    }

    #[test]
    fn projection_inverts_pose_all_round_the_lap() {
        let t = track();
        for i in 0..500 {
            let s = t.lap_length() * i as f32 / 500.0 + 0.3;
            for d in [-7.0, -3.5, 0.0, 2.0, 6.0] {
                let p = t.pose(s, d);
                let f = t.project(p.x, p.y);
                assert!(t.delta_s(s, f.s).abs() < 2e-3 && (f.d - d).abs() < 2e-3, "s {s} d {d} → {f:?}");
            }
        }
    }

    #[test]
    fn surface_classes_follow_the_cross_section() {
        let t = track();
        let at = |d: f32| t.surface(Frenet { s: 3.0, d }, 0.0);
        assert_eq!(at(0.5), Class::Road);
        assert_eq!(at(1.75), Class::RoadLine);
        assert_eq!(at(5.2), Class::RoadLine);
        assert_eq!(at(-6.0), Class::Shoulder);
        assert_eq!(at(9.0), Class::Terrain);
        // Between dashes the lane line is road.
        assert_eq!(t.surface(Frenet { s: 9.0, d: 1.75 }, 0.0), Class::Road);
        // A wide footprint widens the line.
        assert_eq!(t.surface(Frenet { s: 3.0, d: 1.5 }, 0.6), Class::RoadLine);
    }
}
