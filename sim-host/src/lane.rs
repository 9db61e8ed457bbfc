//! The front camera's lane model (DESIGN §3): what a production camera reports of the current
//! lane, computed from the track and given the camera's errors.
//!
//! The truth is a least-squares cubic through the current lane's centre line sampled 0–40 m
//! ahead in the ego frame; the errors are an offset and heading bias drawn once per episode
//! (a calibration error) plus independent per-frame noise on offset, heading and curvature,
//! all seeded by (seed, agent, episode or frame), so a run replays bit for bit.

pub use crate::config::LaneNoise;
use crate::rng::{Purpose, stream};
use crate::track::{Pose, Track};
use egodrive_shared::LaneModel;

/// Distances ahead at which the centre line is sampled for the cubic, m.
const SAMPLES: [f32; 6] = [0.0, 8.0, 16.0, 24.0, 32.0, 40.0];

/// The ego-frame lateral position of the point at offset `d` on the track whose ego-frame
/// forward position is `x` (found by correcting the station twice), for a car at `pose` whose
/// rear axle is at station `s0`.
pub fn lateral_at(track: &Track, pose: &Pose, s0: f32, d: f32, x: f32) -> f32 {
    let mut s = s0 + x;
    let mut local = (x, 0.0);
    for _ in 0..3 {
        let p = track.pose(s, d);
        local = pose.to_local(p.x, p.y);
        s += x - local.0;
    }
    local.1
}

/// The true lane model of a car whose rear axle is at `pose`: the lane whose centre is nearest
/// to it, fitted by a cubic over [`SAMPLES`].
pub fn truth(track: &Track, pose: &Pose) -> LaneModel {
    let rear = track.project(pose.x, pose.y);
    let lane = track.nearest_lane(rear.d);
    let d = track.lane_offset(lane);
    // Least squares of y = c0 + c1 x + c2 x² + c3 x³ in the scaled variable u = x / 40,
    // which keeps the normal equations well conditioned; solved in f64.
    let scale = SAMPLES[SAMPLES.len() - 1] as f64;
    let mut ata = nalgebra::Matrix4::<f64>::zeros();
    let mut aty = nalgebra::Vector4::<f64>::zeros();
    for &x in &SAMPLES {
        let y = lateral_at(track, pose, rear.s, d, x) as f64;
        let u = x as f64 / scale;
        let basis = nalgebra::Vector4::new(1.0, u, u * u, u * u * u);
        ata += basis * basis.transpose();
        aty += basis * y;
    }
    // Six distinct samples make the system positive definite; zeros if it ever is not.
    let c = ata.cholesky().map(|ch| ch.solve(&aty)).unwrap_or_else(nalgebra::Vector4::zeros);
    let lanes = track.lanes();
    LaneModel {
        center_offset: c[0] as f32,
        heading: (c[1] / scale) as f32,
        curvature: (2.0 * c[2] / (scale * scale)) as f32,
        curvature_rate: (6.0 * c[3] / (scale * scale * scale)) as f32,
        width: track.layout().lane_width,
        // Lane 0 is the outermost (rightmost) lane; higher indices lie to the left.
        lanes_left: (lanes - 1 - lane) as u8,
        lanes_right: lane as u8,
        valid: 1,
        reserved: 0,
    }
}

/// The lane model agent `agent`'s camera reports: [`truth`] with `noise`'s errors, drawn for
/// episode `episode` and frame `frame` of world seed `seed`.
pub fn measured(truth: LaneModel, noise: &LaneNoise, seed: u64, agent: u32, episode: u64, frame: u64) -> LaneModel {
    // The episode's bias and the frame's noise come from disjoint streams (episodes count
    // down from the top of the step range, frames up from 0).
    let mut bias = stream(seed, Purpose::LaneModel, agent, u64::MAX - episode);
    let mut now = stream(seed, Purpose::LaneModel, agent, frame);
    let mut out = truth;
    out.center_offset += noise.offset_bias * bias.normal() + noise.offset * now.normal();
    out.heading += noise.heading_bias * bias.normal() + noise.heading * now.normal();
    out.curvature += noise.curvature * now.normal();
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::TrackLayout;

    #[test]
    fn a_car_on_a_lane_centre_sees_it_on_its_axis() {
        let track = Track::new(TrackLayout::default());
        let pose = track.pose(50.0, track.lane_offset(0));
        let lane = truth(&track, &pose);
        assert!(lane.center_offset.abs() < 1e-3 && lane.heading.abs() < 1e-4, "{lane:?}");
        assert_eq!((lane.lanes_left, lane.lanes_right), (2, 0));
        assert!(lane.is_plausible());
    }

    #[test]
    fn a_car_in_a_bend_sees_its_curvature_and_offset() {
        let track = Track::new(TrackLayout::default());
        let l = track.layout().straight_length;
        // In the first turn, 1 m right of the middle lane's centre (radius 100 m).
        let pose = track.pose(l + 50.0, -1.0);
        let lane = truth(&track, &pose);
        assert!((lane.center_offset - 1.0).abs() < 0.01, "{lane:?}");
        assert!((lane.curvature - 0.01).abs() < 0.001, "{lane:?}");
        // The model predicts the centre line 30 m ahead within a few centimetres.
        let rear = track.project(pose.x, pose.y);
        let y = lateral_at(&track, &pose, rear.s, 0.0, 30.0);
        assert!((lane.center_at(30.0) - y).abs() < 0.05, "{} vs {y}", lane.center_at(30.0));
    }

    #[test]
    fn the_errors_are_seeded() {
        let track = Track::new(TrackLayout::default());
        let t = truth(&track, &track.pose(10.0, 0.0));
        let noise = LaneNoise::default();
        let a = measured(t, &noise, 7, 1, 1, 5);
        assert_eq!(a, measured(t, &noise, 7, 1, 1, 5));
        assert_ne!(a, measured(t, &noise, 7, 1, 1, 6));
        assert_eq!(measured(t, &LaneNoise::NONE, 7, 1, 1, 5), t);
    }
}
