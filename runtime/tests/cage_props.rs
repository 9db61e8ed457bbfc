//! Safety-cage properties over random and adversarial inputs: every command's trajectory
//! satisfies every limit or is the minimum-risk manoeuvre, with the right flags set.

mod support;

use egodrive_runtime::{Mode, Runtime, RuntimeConfig, Status};
use egodrive_shared::dims::IMAGE_LEN;
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{CameraModel, Class, Command, EgoState, Observation, SafetyRule, SegmentationImage};
use proptest::prelude::*;
use support::*;

const NOW: u64 = 50_000_000_000;

fn weights() -> &'static AlignedBytes {
    static W: std::sync::OnceLock<AlignedBytes> = std::sync::OnceLock::new();
    W.get_or_init(|| AlignedBytes::from_slice(include_bytes!("fixtures/golden-small.policy")))
}

/// Floats a hostile or broken peer might send.
fn wild_f32() -> impl Strategy<Value = f32> {
    prop_oneof![
        4 => -30.0f32..30.0,
        1 => Just(f32::NAN),
        1 => Just(f32::INFINITY),
        1 => Just(f32::NEG_INFINITY),
        1 => prop_oneof![Just(1e30f32), Just(-1e30f32), Just(f32::MAX), Just(f32::MIN_POSITIVE)],
    ]
}

#[derive(Debug, Clone)]
enum Scene {
    Road(Option<(f32, f32)>),
    AllObstacle,
    RandomClasses(u64),
    RandomBytes(u64),
}

fn scene_strategy() -> impl Strategy<Value = Scene> {
    prop_oneof![
        3 => prop::option::of((3.0f32..60.0, -4.0f32..4.0)).prop_map(Scene::Road),
        1 => Just(Scene::AllObstacle),
        1 => any::<u64>().prop_map(Scene::RandomClasses),
        1 => any::<u64>().prop_map(Scene::RandomBytes),
    ]
}

fn render(scene: &Scene) -> SegmentationImage {
    match scene {
        Scene::Road(obstacle) => road_scene(&CameraModel::default(), *obstacle),
        Scene::AllObstacle => SegmentationImage::filled(Class::Cone),
        Scene::RandomClasses(seed) => {
            let mut rng = SplitMix(*seed);
            let mut img = SegmentationImage::filled(Class::Road);
            for r in 0..84 {
                for c in 0..84 {
                    img.set(r, c, Class::ALL[(rng.next_u64() % 9) as usize]);
                }
            }
            img
        }
        Scene::RandomBytes(seed) => {
            let mut rng = SplitMix(*seed);
            let mut img = SegmentationImage::filled(Class::Road);
            for b in img.pixels.iter_mut().take(IMAGE_LEN) {
                *b = rng.next_u64() as u8;
            }
            img
        }
    }
}

/// Checks the invariant on one command and returns it for further assertions.
fn check_invariant(rt: &Runtime, obs: &Observation, cmd: &Command, status: Status) -> Result<(), TestCaseError> {
    let cage = rt.cage();
    let flags = cmd.safety.flags;
    if cmd.safety.fallback_used == 1 {
        prop_assert_eq!(status, Status::MinimumRisk);
        prop_assert!(flags.contains(SafetyRule::MinimumRiskManeuver));
        prop_assert_eq!(cmd.trajectory, cage.minimum_risk(&obs.ego));
        let causes = [
            SafetyRule::InputInvalid,
            SafetyRule::InputStale,
            SafetyRule::ActionNonFinite,
            SafetyRule::LimitsUnsatisfiable,
        ];
        prop_assert!(causes.iter().any(|r| flags.contains(*r)), "MRM without a cause: {:b}", flags.0);
        // The MRM is a controlled stop: finite, never speeding up.
        for w in cmd.trajectory.points.windows(2) {
            prop_assert!(w[1].is_finite() && w[1].speed <= w[0].speed + 1e-6);
        }
    } else {
        prop_assert!(!flags.contains(SafetyRule::MinimumRiskManeuver));
        let v0 = obs.ego.speed.max(0.0);
        let violated = cage.limit_violations(&cmd.trajectory, v0);
        prop_assert!(violated.is_empty(), "limits violated: {:b} (flags {:b})", violated.0, flags.0);
        let p0 = cmd.trajectory.points[0];
        prop_assert_eq!((p0.x, p0.y, p0.time), (0.0, 0.0, 0.0));
        prop_assert_eq!(status == Status::Nominal, flags.is_empty());
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(400))]

    #[test]
    fn every_output_is_within_limits_or_the_mrm(
        speed in wild_f32(), accel in wild_f32(), yaw_rate in wild_f32(), steering in wild_f32(),
        age_ms in prop_oneof![3 => 0u64..200, 1 => 200u64..10_000],
        future in prop::bool::weighted(0.05),
        noise in prop::array::uniform12(wild_f32()),
        scene in scene_strategy(),
        targets in prop::bool::ANY,
    ) {
        // Both lane frames: knots where the plan must pass, and knots read as targets.
        let mut config = RuntimeConfig::default();
        if targets {
            config.trajectory.lateral_frame = egodrive_shared::LateralFrame::LANE_TARGETS;
        }
        let mut rt = Runtime::new(weights(), config).unwrap();
        let stamp = if future { NOW + 1_000_000 } else { NOW - age_ms * 1_000_000 };
        let ego = EgoState { speed, accel, yaw_rate, steering, timestamp_ns: stamp };
        let obs = Observation::new(0, 7, stamp, ego, render(&scene));
        let mut cmd = Command::default();
        let status = rt.step(&obs, Mode::Sampled(noise), NOW, &mut cmd);
        check_invariant(&rt, &obs, &cmd, status)?;

        let flags = cmd.safety.flags;
        // A non-finite or implausible state is caught before anything else.
        let plausible = |v: f32, max: f32| v.is_finite() && v.abs() <= max;
        let valid = plausible(speed, 100.0) && plausible(accel, 50.0) && plausible(yaw_rate, 10.0) && plausible(steering, 2.0);
        prop_assert_eq!(valid, !flags.contains(SafetyRule::InputInvalid));
        if !flags.contains(SafetyRule::InputInvalid) && (future || age_ms > 250) {
            prop_assert!(flags.contains(SafetyRule::InputStale));
        }
        if cmd.safety.fallback_used == 0 {
            let nonfinite = noise.iter().any(|n| !n.is_finite());
            prop_assert!(!nonfinite || flags.contains(SafetyRule::ActionNonFinite));
            let out_of_range = cmd.policy.raw_action.iter().filter(|a| a.abs() > 1.0).count();
            prop_assert_eq!(cmd.safety.clamped_values as usize, out_of_range);
            prop_assert_eq!(out_of_range > 0, flags.contains(SafetyRule::ActionClamped));
        }
    }

    /// An image full of obstacle pixels always makes a moving car brake to a stop.
    #[test]
    fn obstacle_everywhere_brakes(speed in 0.5f32..30.0, noise in prop::array::uniform12(-3.0f32..3.0)) {
        let mut rt = Runtime::new(weights(), RuntimeConfig::default()).unwrap();
        let ego = EgoState { speed, timestamp_ns: NOW, ..Default::default() };
        let obs = Observation::new(0, 1, NOW, ego, SegmentationImage::filled(Class::Barricade));
        let mut cmd = Command::default();
        let status = rt.step(&obs, Mode::Sampled(noise), NOW, &mut cmd);
        check_invariant(&rt, &obs, &cmd, status)?;
        prop_assert!(cmd.safety.flags.contains(SafetyRule::Obstacle) || cmd.safety.fallback_used == 1);
        let pts = &cmd.trajectory.points;
        for w in pts.windows(2) { prop_assert!(w[1].speed <= w[0].speed + 1e-5); }
        prop_assert!(pts[22].speed < speed);
    }
}

#[test]
fn nan_speed_is_invalid_input_and_gives_the_mrm() {
    let mut rt = Runtime::new(weights(), RuntimeConfig::default()).unwrap();
    let ego = EgoState { speed: f32::NAN, timestamp_ns: NOW, ..Default::default() };
    let obs = Observation::new(0, 1, NOW, ego, road_scene(&CameraModel::default(), None));
    let mut cmd = Command::default();
    assert_eq!(rt.step(&obs, Mode::Deterministic, NOW, &mut cmd), Status::MinimumRisk);
    assert!(cmd.safety.flags.contains(SafetyRule::InputInvalid));
    assert!(cmd.trajectory.points.iter().all(|p| p.is_finite() && p.speed == 0.0));
}

#[test]
fn stale_observation_gives_the_mrm_and_a_controlled_stop() {
    let mut rt = Runtime::new(weights(), RuntimeConfig::default()).unwrap();
    let ego = EgoState { speed: 15.0, timestamp_ns: NOW - 400_000_000, ..Default::default() };
    let obs = Observation::new(0, 1, NOW - 400_000_000, ego, road_scene(&CameraModel::default(), None));
    let mut cmd = Command::default();
    assert_eq!(rt.step(&obs, Mode::Deterministic, NOW, &mut cmd), Status::MinimumRisk);
    assert!(cmd.safety.flags.contains(SafetyRule::InputStale));
    let last = cmd.trajectory.points[22];
    // 15 m/s at 3 m/s² after a ramp at the 3.6 m/s³ jerk limit (0.83 s, 1.25 m/s): 7.25 m/s at
    // 3 s, still rolling, and within the car controller's ranges (jerk ±4, accel ≥ −4.5).
    assert!(last.speed < 7.5 && last.speed >= 0.0, "{last:?}");
    assert!(cmd.trajectory.points.iter().all(|p| p.accel >= -3.0 - 1e-4 && p.jerk.abs() <= 3.6 + 1e-4));
}

#[test]
fn wrong_image_dimensions_are_invalid() {
    let mut rt = Runtime::new(weights(), RuntimeConfig::default()).unwrap();
    let ego = EgoState { speed: 5.0, timestamp_ns: NOW, ..Default::default() };
    let mut obs = Observation::new(0, 1, NOW, ego, road_scene(&CameraModel::default(), None));
    obs.header.width = 64;
    let mut cmd = Command::default();
    assert_eq!(rt.step(&obs, Mode::Deterministic, NOW, &mut cmd), Status::MinimumRisk);
    assert!(cmd.safety.flags.contains(SafetyRule::InputInvalid));
}
