//! A network of several plans: the runtime drives the best-scoring plan, and where the cage
//! would stop that plan for an obstacle it drives the best-scoring other plan the cage passes
//! clear instead, so a car does not wait behind a barricade its own network offers a way
//! around.

mod support;

use egodrive_runtime::{Mode, Runtime, RuntimeConfig, Status};
use egodrive_shared::dims::{ACTION_DIM, IMAGE_HEIGHT, IMAGE_WIDTH, KNOTS};
use egodrive_shared::network::TensorKind;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata, encode};
use egodrive_shared::{CameraModel, Class, Command, NetworkShape, SafetyRule, SegmentationImage, TrajectoryConfig};
use support::{SMALL, observation, road_scene};

const SPEED: f32 = 6.0;
/// The lane-change plan's lateral offsets at the six knots (0.5 s apart), m: one lane left.
const CHANGE: [f32; KNOTS] = [0.3, 1.1, 2.2, 3.0, 3.4, 3.5];

/// Knots at a steady `SPEED` with the given lateral offsets, as network outputs.
fn knots(lateral: [f32; KNOTS]) -> [f32; ACTION_DIM] {
    let cfg = TrajectoryConfig::ego_frame();
    let speed = 2.0 * SPEED / cfg.speed_range - 1.0;
    core::array::from_fn(|i| if i % 2 == 0 { lateral[i / 2] / cfg.lateral_range } else { speed })
}

/// A network of three plans whose every weight is zero: its outputs are its head's biases,
/// so it proposes keep, change left and change right, scored `scores`, whatever it sees.
fn three_plans(scores: [f32; 3]) -> AlignedBytes {
    let shape = NetworkShape { plans: 3, ..SMALL };
    let mirrored = CHANGE.map(|y| -y);
    let mut head: Vec<f32> = [knots([0.0; KNOTS]), knots(CHANGE), knots(mirrored)].concat();
    head.extend(scores);
    let log_std = vec![-3.0; ACTION_DIM];
    let tensors: Vec<(TensorKind, Vec<f32>)> = shape
        .tensors()
        .iter()
        .map(|spec| {
            let values = match spec.kind {
                TensorKind::ActorMeanBias => head.clone(),
                TensorKind::ActorLogStd => log_std.clone(),
                _ => vec![0.0; spec.len()],
            };
            (spec.kind, values)
        })
        .collect();
    let meta =
        PolicyMetadata { run_id: "three-plans".into(), seed: 0, update: 0, hyperparameters: vec![], settings: None };
    let bytes = encode(&shape, &meta, |kind| {
        tensors.iter().find(|(k, _)| *k == kind).map(|(_, v)| v.as_slice()).unwrap_or(&[])
    })
    .expect("the three-plan network encodes");
    AlignedBytes::from_slice(&bytes)
}

/// `road_scene` with a barricade across `lanes` (y within the range, m left) from `at` m ahead.
fn barricade(at: f32, lanes: (f32, f32)) -> SegmentationImage {
    let camera = CameraModel::default();
    let mut img = road_scene(&camera, None);
    for row in 0..IMAGE_HEIGHT {
        for col in 0..IMAGE_WIDTH {
            if camera.ground_at_pixel(row, col).is_some_and(|(x, y)| x >= at && y > lanes.0 && y < lanes.1) {
                img.set(row, col, Class::Car);
            }
        }
    }
    img
}

fn step(weights: &AlignedBytes, image: SegmentationImage, mode: Mode) -> (Command, Status) {
    // Ego-frame knots, as the three-plan networks were trained with, and the wider limits the
    // lane change of these scenes was sized for (before the defaults moved inside the car
    // controller's ranges).
    let limits = support::wide_limits();
    let config = RuntimeConfig { trajectory: TrajectoryConfig::ego_frame(), limits, ..RuntimeConfig::default() };
    let mut rt = Runtime::new(weights, config).expect("the network loads");
    let mut cmd = Command::default();
    let status = rt.step(&observation(image, SPEED), mode, 1_000_000_000, &mut cmd);
    (cmd, status)
}

fn end_y(cmd: &Command) -> f32 {
    cmd.trajectory.points.last().map(|p| p.y).unwrap_or(f32::NAN)
}

#[test]
fn a_clear_road_drives_the_best_scoring_plan() {
    let weights = three_plans([1.0, 0.0, -1.0]);
    let (cmd, status) = step(&weights, road_scene(&CameraModel::default(), None), Mode::Deterministic);
    assert_eq!(status, Status::Nominal, "{:?}", cmd.safety);
    assert_eq!(cmd.policy.mean, knots([0.0; KNOTS]));
    assert!(end_y(&cmd).abs() < 0.05, "the car keeps its lane: {}", end_y(&cmd));
}

#[test]
fn a_blocked_lane_drives_the_best_other_plan_the_cage_passes_clear() {
    // The barricade blocks the car's lane and the right lane from 15 m ahead. The right
    // change scores above the left (scores: keep, left, right), but only the left is clear.
    let weights = three_plans([1.0, -1.0, 0.0]);
    let image = barricade(15.0, (-5.25, 1.0));
    let (cmd, status) = step(&weights, image, Mode::Deterministic);
    assert_eq!(status, Status::Intervened);
    assert_eq!(cmd.policy.mean, knots(CHANGE), "{:?}", cmd.safety);
    assert!(end_y(&cmd) > 3.0, "the car changes to the left lane: {}", end_y(&cmd));
    assert!(cmd.safety.flags.contains(SafetyRule::OtherPlan));
    assert!(!cmd.safety.flags.contains(SafetyRule::Corridor));
    assert!(!cmd.safety.flags.contains(SafetyRule::Obstacle), "the plan driven needs no stop");
    assert!(cmd.trajectory.points.last().is_some_and(|p| p.speed > 0.9 * SPEED), "no stop is planned");
}

#[test]
fn the_best_scoring_other_plan_comes_first() {
    // Both changes are clear: the one of the higher score is driven.
    for (scores, side) in [([1.0, 0.0, -1.0], 1.0), ([1.0, -1.0, 0.0], -1.0)] {
        let (cmd, _) = step(&three_plans(scores), barricade(15.0, (-1.0, 1.0)), Mode::Deterministic);
        assert!(side * end_y(&cmd) > 3.0, "scores {scores:?}: {}", end_y(&cmd));
    }
}

#[test]
fn where_every_plan_is_blocked_the_best_scoring_plan_stops() {
    let weights = three_plans([1.0, 0.0, -1.0]);
    let (cmd, status) = step(&weights, barricade(15.0, (-5.25, 5.25)), Mode::Deterministic);
    assert_eq!(status, Status::Intervened);
    assert_eq!(cmd.policy.mean, knots([0.0; KNOTS]));
    assert!(cmd.safety.flags.contains(SafetyRule::Obstacle));
    assert!(!cmd.safety.flags.contains(SafetyRule::OtherPlan));
    assert!(end_y(&cmd).abs() < 0.05, "the car brakes in its lane: {}", end_y(&cmd));
    assert!(cmd.trajectory.points.last().is_some_and(|p| p.speed < 0.1), "a stop is planned");
}

#[test]
fn sampled_mode_adds_the_same_noise_to_the_plan_driven() {
    let weights = three_plans([1.0, 0.0, -1.0]);
    let eps: [f32; ACTION_DIM] = core::array::from_fn(|i| 0.1 * (i as f32 - 5.5));
    let (cmd, _) = step(&weights, barricade(15.0, (-1.0, 1.0)), Mode::Sampled(eps));
    let sigma = (-3.0f32).exp();
    for ((raw, mean), e) in cmd.policy.raw_action.iter().zip(&cmd.policy.mean).zip(eps) {
        assert!((raw - (mean + sigma * e)).abs() < 1e-6);
    }
    assert_eq!(cmd.policy.mean, knots(CHANGE));
}

#[test]
fn a_change_that_would_close_on_a_car_beside_it_is_not_swapped_in() {
    // The car's lane and the right one are blocked from 15 m; a car is in the left lane 7–10 m
    // ahead. The left change's bumper passes beside it while it is still in its own lane, and
    // it is past the car's current position before the change gets there, so the stop rule,
    // which takes the scene to stand still, sees nothing. But should that car move on at up
    // to this one's speed the change would meet it in that lane: the runtime keeps its lane
    // and brakes.
    let weights = three_plans([1.0, 0.0, -1.0]);
    let mut image = barricade(15.0, (-5.25, 1.0));
    let camera = CameraModel::default();
    for row in 0..IMAGE_HEIGHT {
        for col in 0..IMAGE_WIDTH {
            if camera.ground_at_pixel(row, col).is_some_and(|(x, y)| (7.0..10.0).contains(&x) && y > 2.6 && y < 4.4) {
                image.set(row, col, Class::Car);
            }
        }
    }
    let (cmd, _) = step(&weights, image, Mode::Deterministic);
    assert_eq!(cmd.policy.mean, knots([0.0; KNOTS]), "{:?}", cmd.safety);
    assert!(cmd.safety.flags.contains(SafetyRule::Obstacle));
    assert!(!cmd.safety.flags.contains(SafetyRule::OtherPlan));
    assert!(cmd.trajectory.points.last().is_some_and(|p| p.speed < 0.1), "a stop is planned");
}

#[test]
fn a_sampled_choice_drives_the_plan_its_draw_picks_with_the_softmax_probability() {
    // Scores 1, 0, −1: softmax 0.665, 0.245, 0.090. The draw picks plan k where it falls
    // between the cumulative probabilities, on the road as in `drawn_plan` itself.
    let scores = [1.0f32, 0.0, -1.0];
    let z: f32 = scores.iter().map(|s| s.exp()).sum();
    let p: Vec<f32> = scores.iter().map(|s| s.exp() / z).collect();
    let weights = three_plans(scores);
    let plans = [knots([0.0; KNOTS]), knots(CHANGE), knots(CHANGE.map(|y| -y))];
    let eps = [0.0; ACTION_DIM];
    for (u, want) in [(0.0, 0), (p[0] - 1e-3, 0), (p[0] + 1e-3, 1), (p[0] + p[1] + 1e-3, 2), (0.999, 2)] {
        let (cmd, _) =
            step(&weights, road_scene(&CameraModel::default(), None), Mode::SampledChoice { noise: eps, choice: u });
        assert_eq!(cmd.policy.mean, plans[want], "draw {u}");
        assert!(!cmd.safety.flags.contains(SafetyRule::OtherPlan));
    }
    // A uniform grid of draws picks each plan in proportion to its probability.
    let n = 10_000;
    let mut counts = [0usize; 3];
    for i in 0..n {
        counts[egodrive_runtime::policy::drawn_plan(&scores, (i as f32 + 0.5) / n as f32) as usize] += 1;
    }
    for (c, p) in counts.iter().zip(&p) {
        assert!((*c as f32 / n as f32 - p).abs() < 2e-4, "{counts:?} against {p:?}");
    }
    // A draw outside [0, 1) or scores that are not finite: the best-scoring plan, no panic.
    for u in [f32::NAN, -0.1, 1.0, f32::INFINITY] {
        assert_eq!(egodrive_runtime::policy::drawn_plan(&scores, u), 0, "draw {u}");
    }
    assert_eq!(egodrive_runtime::policy::drawn_plan(&[0.0, f32::NAN, 2.0], 0.5), 2);
    assert_eq!(egodrive_runtime::policy::drawn_plan(&[], 0.5), 0);
    // The plan drawn still gives way where it is blocked: the runtime swaps in a clear one.
    let (cmd, _) = step(&weights, barricade(15.0, (-1.0, 1.0)), Mode::SampledChoice { noise: eps, choice: 0.01 });
    assert!(cmd.safety.flags.contains(SafetyRule::OtherPlan));
    assert_eq!(cmd.policy.mean, plans[1]);
}

#[test]
fn a_sampled_choice_changes_nothing_for_a_network_of_one_plan() {
    let shape_weights = support::random_policy(&SMALL, 3);
    let eps: [f32; ACTION_DIM] = core::array::from_fn(|i| 0.1 * (i as f32 - 5.5));
    let image = || road_scene(&CameraModel::default(), Some((20.0, 0.0)));
    let (a, _) = step(&shape_weights, image(), Mode::Sampled(eps));
    let (b, _) = step(&shape_weights, image(), Mode::SampledChoice { noise: eps, choice: 0.9 });
    assert_eq!(a, b);
}
