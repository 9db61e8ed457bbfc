//! The safety cage sees every obstacle kind the simulator renders early enough to stop
//! for it: an obstacle in the car's path, rendered by the real camera (with and without
//! perception noise), makes the cage plan a stop before it at every gap up to the distance
//! a stop from cruising speed needs, and nothing in the path makes it brake for nothing.

use egodrive_runtime::SafetyCage;
use egodrive_runtime::speed::BrakingProfile;
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::{CameraModel, Class, EgoState, Observation, SafetyLimits, SafetyReport, SafetyRule};
use egodrive_shared::{SegmentationImage, TrajectoryConfig};
use egodrive_sim::camera::{Camera, ClassFrame, TaggedSolid};
use egodrive_sim::obstacle::ObstacleKind;
use egodrive_sim::rng::SplitMix;
use egodrive_sim::track::Track;
use egodrive_sim::{ControllerLimits, TrackLayout, VehicleParams, noise};

const KINDS: [ObstacleKind; 4] =
    [ObstacleKind::Cone, ObstacleKind::Barricade, ObstacleKind::Car, ObstacleKind::Bicycle];

/// The cage training and evaluation use: the default limits a margin inside the
/// default controller's ranges.
fn cage() -> SafetyCage {
    SafetyCage {
        limits: ControllerLimits::default().safety_limits_within(SafetyLimits::default()),
        camera: CameraModel::default(),
        trajectory: TrajectoryConfig::default(),
    }
}

/// Straight ahead at a constant `speed`.
fn cruise(speed: f32, config: &TrajectoryConfig) -> [f32; ACTION_DIM] {
    let mut action = [0.0; ACTION_DIM];
    for pair in action.chunks_exact_mut(2) {
        pair[1] = 2.0 * speed / config.speed_range - 1.0;
    }
    action
}

/// The observation of a car on the bottom straight's middle lane driving at `speed`, with
/// `kind` standing `gap` m ahead of its front bumper, `lateral` m to the left, under
/// perception noise `noise_rate` drawn from `seed`.
fn observe(kind: Option<ObstacleKind>, gap: f32, lateral: f32, speed: f32, noise_rate: f32, seed: u64) -> Observation {
    let track = Track::new(TrackLayout::default());
    let pose = track.pose(60.0, 0.0);
    let front = VehicleParams::default().front_overhang;
    let mut solids = Vec::new();
    if let Some(kind) = kind {
        let (hl, _, _) = kind.dimensions();
        let at = egodrive_sim::Pose { x: pose.x + front + gap + hl, y: pose.y + lateral, yaw: pose.yaw };
        let solid = kind.solid_at(at);
        solids.push(TaggedSolid { solid, class: kind.class() });
    }
    let camera = Camera::new(CameraModel::default());
    let (mut clean, mut noisy) = (ClassFrame::default(), ClassFrame::default());
    camera.render(&pose, &track, &solids, &mut clean, &mut Vec::new());
    noise::apply(&clean, &mut noisy, noise_rate, 0.85, &mut SplitMix::new(seed));
    let mut image = SegmentationImage::filled(Class::Sky);
    noisy.paint(&mut image);
    let ego = EgoState { speed, accel: 0.0, yaw_rate: 0.0, steering: 0.0, timestamp_ns: 0 };
    Observation::new(0, 1, 0, ego, image)
}

/// What the cage does with a constant-speed straight plan at `speed` through `obs`.
fn judge(obs: &Observation, speed: f32) -> (SafetyReport, f32) {
    let cage = cage();
    let mut report = SafetyReport::default();
    let (traj, _) = cage.apply(&cruise(speed, &cage.trajectory), obs, &mut report);
    let last = traj.points[traj.points.len() - 1];
    (report, last.arc_length)
}

/// Gap a stop from `speed` needs: the hardest jerk-limited stop the cage may plan, its stop
/// margin, and one decision (0.1 s) of travel before the stop starts.
fn needed_gap(speed: f32) -> f32 {
    let l = cage().limits;
    let stop = BrakingProfile::new(speed, 0.0, l.max_decel, l.brake_jerk.min(l.max_jerk)).stopping_distance();
    stop + l.stop_margin + 0.1 * speed
}

/// Gaps (m, every 0.5 m from 4 m up to a stop's need) at which `kind`, `lateral` m aside,
/// does not make the cage plan a stop, out of `seeds` noise draws each.
fn missed_gaps(kind: ObstacleKind, lateral: f32, speed: f32, noise_rate: f32, seeds: u64) -> (Vec<f32>, usize) {
    let need = needed_gap(speed);
    let (mut missed, mut tried) = (Vec::new(), 0);
    for half_metres in 8..=(2.0 * need).ceil() as u32 {
        let gap = half_metres as f32 / 2.0;
        for seed in 0..seeds {
            tried += 1;
            let (report, stop) = judge(&observe(Some(kind), gap, lateral, speed, noise_rate, seed), speed);
            let stopped = report.flags.contains(SafetyRule::Obstacle);
            if !stopped {
                missed.push(gap);
            } else if !report.flags.contains(SafetyRule::CannotStopInTime) {
                // The planned stop leaves the front bumper short of the obstacle.
                assert!(stop <= gap, "{kind:?} at {gap} m: the plan runs {stop:.1} m");
            }
        }
    }
    (missed, tried)
}

/// Cruising speed a stop must be planned from for `kind`: 10 m/s, the learned policy's pace,
/// except for cones. A cone is 0.5 m wide, under 1.3 px beyond 16 m, and the camera labels a
/// pixel by what its centre ray meets: a far cone can fall between pixel centres and not be
/// in the image at all. Cones are held to a stop from 7 m/s (from 12.5 m).
fn speed_for(kind: ObstacleKind) -> f32 {
    if kind == ObstacleKind::Cone { 7.0 } else { 10.0 }
}

/// Lateral placements: centred, and overlapping the car's side by a third of the obstacle.
fn placements(kind: ObstacleKind) -> [f32; 3] {
    let (_, hw, _) = kind.dimensions();
    let side = VehicleParams::default().half_width + hw / 3.0;
    [0.0, side, -side]
}

#[test]
fn every_obstacle_kind_in_the_path_is_seen_in_time_to_stop() {
    let mut misses = Vec::new();
    for kind in KINDS {
        let speed = speed_for(kind);
        for lateral in placements(kind) {
            let (missed, _) = missed_gaps(kind, lateral, speed, 0.0, 1);
            for gap in missed {
                misses.push(format!("{kind:?} at {gap} m, {lateral:+.2} m aside, from {speed} m/s"));
            }
        }
    }
    assert!(misses.is_empty(), "not seen in time to stop: {misses:?}");
}

#[test]
fn perception_noise_hides_few_obstacles_and_invents_almost_none() {
    let (mut missed, mut tried) = (0, 0);
    for kind in KINDS {
        for lateral in placements(kind) {
            let (m, t) = missed_gaps(kind, lateral, speed_for(kind), 0.05, 8);
            println!("{kind:?} {lateral:+.2} m aside, 5 % noise: missed at {m:?}");
            (missed, tried) = (missed + m.len(), tried + t);
        }
    }
    let share = missed as f32 / tried as f32;
    println!("missed {missed} of {tried} ({:.2} %)", 100.0 * share);
    assert!(share < 0.05, "5 % noise hid {missed} of {tried} obstacles within stopping range");

    let draws: usize = 400;
    let phantom = (0..draws)
        .filter(|seed| {
            let (report, _) = judge(&observe(None, 0.0, 0.0, 10.0, 0.05, *seed as u64), 10.0);
            report.flags.contains(SafetyRule::Obstacle)
        })
        .count();
    println!("phantom obstacles on an empty road: {phantom} of {draws}");
    assert!(phantom * 100 <= draws, "5 % noise made the cage brake for nothing {phantom} times in {draws}");
}
