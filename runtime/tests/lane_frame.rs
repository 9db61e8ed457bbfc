//! Lane-relative knots (DESIGN §3, issue #48): all zeros follows the lane through a bend, a held
//! offset of one lane width is a lane change the cage executes rather than erases, a car at
//! rest plans no sideways jump, and without a usable lane model the car stops.

mod support;

use egodrive_runtime::{KnotFrame, SafetyCage, expand_in};
use egodrive_shared::dims::{ACTION_DIM, KNOTS};
use egodrive_shared::{CameraModel, EgoState, LaneModel, SafetyLimits, SafetyReport, SafetyRule, TrajectoryConfig};
use support::*;

/// Every knot at lateral offset `lateral` (m, from the lane centre) and speed `speed` (m/s).
fn action(lateral: f32, speed: f32) -> [f32; ACTION_DIM] {
    let cfg = TrajectoryConfig::default();
    core::array::from_fn(|i| if i % 2 == 0 { lateral / cfg.lateral_range } else { 2.0 * speed / cfg.speed_range - 1.0 })
}

fn cage() -> SafetyCage {
    SafetyCage {
        limits: SafetyLimits::default(),
        camera: CameraModel::default(),
        trajectory: TrajectoryConfig::default(),
    }
}

#[test]
fn all_zeros_follows_the_lane_through_a_bend() {
    // A lane bending left at a 100 m radius, the car on its centre line and aligned.
    let cfg = TrajectoryConfig::default();
    let lane = LaneModel { curvature: 0.01, ..LaneModel::centred(3.5) };
    let traj = expand_in(&action(0.0, 9.0), 9.0, &lane, &cfg);
    for p in traj.points.iter().filter(|p| p.x > 5.0) {
        let centre = lane.center_at(p.x);
        assert!((p.y - centre).abs() < 0.1, "{:.1} m ahead: {:.2} against the centre's {centre:.2}", p.x, p.y);
    }
    assert!(cage().limit_violations(&traj, 9.0).is_empty());
    // 0.4 m right of the centre, the cage repairs the return into one within the limits that
    // still ends on the centre line.
    let off = LaneModel { center_offset: 0.4, ..lane };
    let obs = observation(road_scene(&CameraModel::default(), None), 9.0).with_lane(off);
    let mut report = SafetyReport::default();
    let (traj, _) = cage().apply(&action(0.0, 9.0), &obs, &mut report);
    assert!(cage().limit_violations(&traj, 9.0).is_empty());
    let end = traj.points[traj.points.len() - 1];
    assert!((end.y - off.center_at(end.x)).abs() < 0.15, "{end:?}");
    // The ego frame reads the same outputs as "straight ahead".
    let ego = expand_in(&action(0.0, 9.0), 9.0, &lane, &TrajectoryConfig::ego_frame());
    assert!(ego.points.iter().all(|p| p.y.abs() < 1e-4));
}

#[test]
fn a_held_offset_of_one_lane_is_a_lane_change_the_cage_executes() {
    let lane = LaneModel { lanes_left: 1, ..LaneModel::centred(3.5) };
    // At 6 m/s the change, within 18 m, turns faster than the curvature-rate limit allows
    // anywhere near a full lane: what is kept still heads for the next lane.
    for (speed, kept) in [(9.0, 2.5), (6.0, 0.5)] {
        let obs = observation(road_scene(&CameraModel::default(), None), speed).with_lane(lane);
        let mut report = SafetyReport::default();
        let (traj, _) = cage().apply(&action(3.5, speed), &obs, &mut report);
        // Reaching the next lane at the first knot breaks the limits: the repair keeps a lane
        // change (the lane shift nearest the knots), not a straight line.
        assert!(report.flags.is_intervention(), "{:?}", report.flags);
        assert!(!report.flags.contains(SafetyRule::MinimumRiskManeuver));
        assert!(cage().limit_violations(&traj, speed).is_empty());
        let end = traj.points[traj.points.len() - 1];
        assert!(end.y > kept, "at {speed} m/s the plan ends {:.2} m left: the lane change was erased", end.y);
    }
}

#[test]
fn a_car_at_rest_off_the_centre_plans_no_sideways_jump() {
    // At rest, 0.3 m off the centre, heading 0.05 rad off the lane: the plan "stay in the lane
    // centre, speed 0" has every knot at distance 0.
    let lane = LaneModel { center_offset: 0.3, heading: 0.05, ..LaneModel::centred(3.5) };
    let obs = observation(road_scene(&CameraModel::default(), None), 0.0).with_lane(lane);
    let mut report = SafetyReport::default();
    let (traj, _) = cage().apply(&action(0.0, 0.0), &obs, &mut report);
    assert_eq!(report.blend, 1.0, "{:?}", report.flags);
    assert!(cage().limit_violations(&traj, 0.0).is_empty());
    assert!(traj.points.iter().all(|p| p.y.abs() < 1e-3 && p.speed == 0.0));
}

#[test]
fn without_a_usable_lane_model_the_car_stops() {
    let cage = cage();
    for bad in [
        LaneModel { valid: 0, ..LaneModel::default() },
        LaneModel { center_offset: f32::NAN, ..LaneModel::default() },
        LaneModel { width: 0.5, ..LaneModel::default() },
        LaneModel { curvature: 2.0, ..LaneModel::default() },
    ] {
        let obs = observation(road_scene(&CameraModel::default(), None), 9.0).with_lane(bad);
        assert_eq!(cage.check_input(&obs, obs.header.timestamp_ns), Err(SafetyRule::InputInvalid), "{bad:?}");
    }
    // The ego frame does not read the lane model.
    let ego = SafetyCage { trajectory: TrajectoryConfig::ego_frame(), ..cage };
    let obs = observation(road_scene(&CameraModel::default(), None), 9.0)
        .with_lane(LaneModel { valid: 0, ..LaneModel::default() });
    assert_eq!(ego.check_input(&obs, obs.header.timestamp_ns), Ok(()));
}

#[test]
fn the_frame_maps_knots_and_back() {
    let lane = LaneModel { center_offset: -0.5, heading: 0.03, curvature: -0.008, ..LaneModel::centred(3.5) };
    let frame = KnotFrame::Lane(lane);
    for s in [4.0f32, 10.0, 20.0, 30.0] {
        for n in [-3.5f32, 0.0, 1.0, 3.5] {
            let [x, y] = frame.to_ego(s, n);
            let (_, back) = frame.from_ego(x, y);
            assert!((back - n).abs() < 0.02, "s {s}, n {n}: back {back}");
        }
    }
    let _ = (KNOTS, EgoState::default());
}
