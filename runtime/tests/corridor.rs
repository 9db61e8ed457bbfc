//! The corridor rule steers before it brakes: a plan that runs off the road's edge is bent
//! back onto the road where a bend within the limits keeps it there, and braked before the
//! edge only where none does.

mod support;

use egodrive_runtime::{Outcome, SafetyCage};
use egodrive_shared::dims::{ACTION_DIM, IMAGE_HEIGHT, IMAGE_WIDTH};
use egodrive_shared::{
    CameraModel, Class, EgoState, Observation, SafetyLimits, SafetyReport, SafetyRule, SegmentationImage, Trajectory,
    TrajectoryConfig,
};

const SPEED: f32 = 6.0;

/// The cage with ego-frame knots: these scenes put the road where no lane model says it is.
fn cage() -> SafetyCage {
    SafetyCage {
        limits: support::wide_limits(),
        camera: CameraModel::default(),
        trajectory: TrajectoryConfig::ego_frame(),
    }
}

/// A frame of road between `right(x)` and `right(x) + 8` m (y to the left), terrain around.
fn scene(right: impl Fn(f32) -> f32) -> SegmentationImage {
    let camera = CameraModel::default();
    let mut img = SegmentationImage::filled(Class::Sky);
    for row in 0..IMAGE_HEIGHT {
        for col in 0..IMAGE_WIDTH {
            let Some((x, y)) = camera.ground_at_pixel(row, col) else { continue };
            let edge = right(x);
            let class = if y > edge && y < edge + 8.0 { Class::Road } else { Class::Terrain };
            img.set(row, col, class);
        }
    }
    img
}

fn observe(image: SegmentationImage) -> Observation {
    let ego = EgoState { speed: SPEED, timestamp_ns: 1_000_000_000, ..Default::default() };
    Observation::new(0, 1, 1_000_000_000, ego, image)
}

/// Straight ahead at a steady `SPEED`.
fn straight() -> [f32; ACTION_DIM] {
    let speed = 2.0 * SPEED / TrajectoryConfig::ego_frame().speed_range - 1.0;
    core::array::from_fn(|i| if i % 2 == 0 { 0.0 } else { speed })
}

fn apply(image: SegmentationImage) -> (Trajectory, Outcome, SafetyReport) {
    let mut report = SafetyReport::default();
    let (traj, outcome) = cage().apply(&straight(), &observe(image), &mut report);
    (traj, outcome, report)
}

/// The car heads 11° (0.2 rad) towards the road's right edge, 1.5 m to its right: straight on,
/// it leaves the road 12 m ahead, as a car does whose plan turns too little on a bend.
fn edge_ahead(x: f32) -> f32 {
    -1.5 + 0.2 * x
}

#[test]
fn a_path_off_the_road_is_bent_back_onto_it_without_braking() {
    let (traj, outcome, report) = apply(scene(edge_ahead));
    assert_eq!(outcome, Outcome::Intervened);
    assert!(report.flags.contains(SafetyRule::Corridor), "flags {:b}", report.flags.0);
    assert_eq!(report.stop_distance, 0.0, "bent, not braked");
    assert!(cage().limit_violations(&traj, SPEED).is_empty());
    let half_width = support::wide_limits().half_width;
    for p in traj.points.iter().filter(|p| p.arc_length < 15.0) {
        assert!(p.y > edge_ahead(p.x) + half_width, "{:.1} m ahead, {:+.2} m: off the road", p.x, p.y);
    }
    let last = traj.points[traj.points.len() - 1];
    assert!((last.speed - SPEED).abs() < 0.1, "kept its speed: {last:?}");
}

#[test]
fn a_straight_road_needs_no_bend() {
    let (traj, outcome, report) = apply(scene(|_| -4.0));
    assert_eq!(outcome, Outcome::Nominal, "flags {:b}", report.flags.0);
    assert!(traj.points.iter().all(|p| p.y.abs() < 1e-4));
}

#[test]
fn a_road_that_ends_is_braked_for() {
    // Terrain across the whole view from 6 m on, inside the stopping distance: no bend keeps
    // the road, so the car stops before its end.
    let (traj, outcome, report) = apply(scene(|x| if x < 6.0 { -4.0 } else { 1e3 }));
    assert_eq!(outcome, Outcome::Intervened);
    assert!(report.flags.contains(SafetyRule::Corridor));
    assert!(report.stop_distance > 0.0 && report.stop_distance < 6.0, "{}", report.stop_distance);
    assert!(traj.points.iter().all(|p| p.y.abs() < 1e-4), "braked along its own path");
    assert!(traj.points[traj.points.len() - 1].speed < 0.5);
}

#[test]
fn where_no_bend_keeps_the_road_the_car_brakes_turning_away_from_the_edge() {
    // Heading 27° at the edge 2 m to the right: the tightest bend the limits allow still
    // crosses it, but later and less than the path straight on.
    let (traj, outcome, report) = apply(scene(|x| -2.0 + 0.5 * x));
    assert_eq!(outcome, Outcome::Intervened);
    assert!(report.flags.contains(SafetyRule::Corridor));
    assert!(report.stop_distance > 0.0, "braked");
    assert!(cage().limit_violations(&traj, SPEED).is_empty());
    let last = traj.points[traj.points.len() - 1];
    assert!(last.speed < 0.5, "stopped: {last:?}");
    assert!(last.y > 0.05, "turned away from the edge: {last:?}");
}

/// `SPEED`'s action at another steady speed.
fn steady(speed: f32) -> [f32; ACTION_DIM] {
    let knot = 2.0 * speed / TrajectoryConfig::ego_frame().speed_range - 1.0;
    core::array::from_fn(|i| if i % 2 == 0 { 0.0 } else { knot })
}

/// A car heading 15° (0.27 rad) at the road's right edge: its rear axle 2.2 m from the edge,
/// its front bumper's right corner 0.27 m inside it. At a creep its path's reference points lie
/// in the ground nearer than the camera sees (about 2.1 m ahead of the rear axle), or only just
/// beyond it, but the bumper would cross the edge about 1 m on.
fn creeping_at_the_edge(x: f32) -> f32 {
    -2.2 + 0.27 * x
}

/// The car of `creeping_at_the_edge` at a steady `speed`: the plan as the policy made it takes
/// the bumper over the edge, and the cage's keeps it on the road.
fn stops_before_its_bumper_leaves_the_road(speed: f32) {
    let limits = SafetyLimits::default();
    let ego = EgoState { speed, timestamp_ns: 1_000_000_000, ..Default::default() };
    let obs = Observation::new(0, 1, 1_000_000_000, ego, scene(creeping_at_the_edge));
    let bumper_right = |p: &egodrive_shared::TrajectoryPoint| {
        let (c, s) = (p.heading.cos(), p.heading.sin());
        let (x, y) = (p.x + c * limits.front_overhang, p.y + s * limits.front_overhang);
        (x + s * limits.half_width, y - c * limits.half_width)
    };
    // The hazard is real: the plan as the policy made it takes the bumper over the edge.
    let mut report = SafetyReport::default();
    let plan = SafetyCage { limits: SafetyLimits { half_width: 0.0, front_overhang: 0.0, ..limits }, ..cage() }
        .apply(&steady(speed), &obs, &mut report)
        .0;
    let (x, y) = bumper_right(&plan.points[plan.points.len() - 1]);
    assert!(y < creeping_at_the_edge(x), "{speed} m/s: the unchecked plan keeps the road: ({x:.2}, {y:.2})");

    let mut report = SafetyReport::default();
    let (traj, outcome) = cage().apply(&steady(speed), &obs, &mut report);
    assert_eq!(outcome, Outcome::Intervened, "{speed} m/s");
    assert!(report.flags.contains(SafetyRule::Corridor), "{speed} m/s: flags {:b}", report.flags.0);
    assert!(cage().limit_violations(&traj, speed).is_empty());
    for p in traj.points.iter() {
        let (x, y) = bumper_right(p);
        assert!(y > creeping_at_the_edge(x), "{speed} m/s: bumper off the road at ({x:.2}, {y:.2}): {p:?}");
    }
}

#[test]
fn a_creeping_car_stops_before_its_bumper_leaves_the_road() {
    // 0.5 m/s: the path's 1.5 m is all out of view.
    stops_before_its_bumper_leaves_the_road(0.5);
}

#[test]
fn a_slow_car_keeps_its_bumper_on_the_road_where_it_sees_its_path() {
    // 0.9 and 1.5 m/s: the rule's range (stopping distance plus margin) reaches into view, yet
    // the reference points there are still on the road; before 2026-12-24 the bumper was not
    // checked at these speeds, and such creeps left the road (docs/lap-target.md).
    for speed in [0.9, 1.5] {
        stops_before_its_bumper_leaves_the_road(speed);
    }
}
