//! The runtime's cage, with limits inside the simulated controller's ranges
//! (`ControllerLimits::safety_limits_within`, what training uses), turns any action —
//! exploration noise included — into a trajectory the controller accepts, and keeps what the
//! action meant: a plan that bends left stays bent left.

use egodrive_runtime::{Outcome, SafetyCage};
use egodrive_shared::{CameraModel, Class, EgoState, Observation, SafetyLimits, SafetyReport, SegmentationImage};
use egodrive_sim::config::ControllerLimits;
use egodrive_sim::controller::acceptance::check;
use rand::{Rng, SeedableRng};

fn road(speed: f32) -> Observation {
    let ego = EgoState { speed, ..EgoState::default() };
    Observation::new(0, 0, 0, ego, SegmentationImage::filled(Class::Road))
}

#[test]
fn noisy_actions_become_plans_the_controller_accepts() {
    let controller = ControllerLimits::default();
    let cage = SafetyCage {
        limits: controller.safety_limits_within(SafetyLimits::default()),
        camera: CameraModel::default(),
        trajectory: Default::default(),
    };
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let (mut accepted, mut total, mut stops) = (0, 0, 0);
    for &v0 in &[0.0f32, 3.0, 8.0, 12.0, 18.0] {
        let obs = road(v0);
        for &sigma in &[0.1f32, 0.37, 1.0] {
            for _ in 0..200 {
                let mean: f32 = rng.random_range(-0.5..0.5);
                let action: [f32; 12] = core::array::from_fn(|_| mean + sigma * rng.random_range(-1.7f32..1.7));
                let mut report = SafetyReport::default();
                let (traj, outcome) = cage.apply(&action, &obs, &mut report);
                total += 1;
                stops += usize::from(outcome == Outcome::MinimumRisk);
                if check(&traj, v0, &controller).is_ok() {
                    accepted += 1;
                }
            }
        }
    }
    // Measured 100 % (3,000 of 3,000) when written; the bound leaves room for float drift.
    assert!(accepted * 100 >= total * 99, "{accepted} of {total} accepted");
    assert!(stops * 100 <= total, "{stops} minimum-risk stops of {total}");
}

#[test]
fn the_repair_keeps_the_direction_of_a_bend() {
    let cage = SafetyCage {
        limits: ControllerLimits::default().safety_limits_within(SafetyLimits::default()),
        camera: CameraModel::default(),
        trajectory: Default::default(),
    };
    let obs = road(10.0);
    // A wiggly plan whose knots trend left (positive lateral), at constant speed.
    let mut action = [0.0f32; 12];
    for k in 0..6 {
        action[2 * k] = 0.02 * ((k + 1) * (k + 1)) as f32 + if k % 2 == 0 { 0.15 } else { -0.15 };
        action[2 * k + 1] = 0.0;
    }
    let mut report = SafetyReport::default();
    let (traj, outcome) = cage.apply(&action, &obs, &mut report);
    assert_eq!(outcome, Outcome::Intervened, "the wiggle violates the limits");
    assert!(report.blend < 1.0);
    let end = traj.points[22];
    assert!(end.y > 1.0, "still bends left: {end:?}");
    assert!(check(&traj, 10.0, &ControllerLimits::default()).is_ok());
}

/// Issue #52: every minimum-risk manoeuvre the runtime can emit with its default limits is one
/// the default controller accepts, whatever the car is doing when the stop begins: speeds
/// 0–22 m/s, accelerations across the vehicle's −4.5…4 m/s², and turning at any curvature the
/// vehicle can hold there (|κ| ≤ 0.2, v²|κ| ≤ 4). Both ways the runtime emits one: the cage's
/// own (`minimum_risk`), and a `step` on a stale observation, which is what the node's
/// watchdog publishes when observations stop.
#[test]
fn every_minimum_risk_manoeuvre_is_one_the_controller_accepts() {
    use egodrive_runtime::{Mode, Runtime, RuntimeConfig, Status};
    use egodrive_shared::{Command, NetworkShape};
    let controller = ControllerLimits::default();
    let config = RuntimeConfig::default();
    assert_eq!(controller.admits(&config.limits), Ok(()), "the defaults sit inside the vehicle");
    let cage = SafetyCage { limits: config.limits, camera: config.camera, trajectory: config.trajectory };
    let shape = NetworkShape { downsample: 2, actor_hidden: [32, 32], critic_hidden: [32, 32], ..NetworkShape::PAPER };
    let weights = egodrive_tests::host_policy(&shape, 5);
    let mut runtime = Runtime::new(weights.as_bytes(), config).unwrap();
    const NOW: u64 = 10_000_000_000;
    let (mut checked, mut refused) = (0usize, vec![]);
    for si in 0..=88 {
        let speed = si as f32 * 0.25;
        for ai in 0..=17 {
            let accel = -4.5 + ai as f32 * 0.5;
            let k_max = if speed > 0.0 { 0.2f32.min(4.0 / (speed * speed)) } else { 0.2 };
            for ki in -4..=4 {
                let yaw_rate = speed * k_max * ki as f32 / 4.0;
                let ego = EgoState { speed, accel, yaw_rate, timestamp_ns: NOW - 1_000_000_000, ..EgoState::default() };
                let stop = cage.minimum_risk(&ego);
                if let Err(r) = check(&stop, speed, &controller) {
                    refused.push(("cage", speed, accel, yaw_rate, r));
                }
                // The watchdog's stop: the last observation, one second old.
                let obs = Observation::new(0, 1, ego.timestamp_ns, ego, SegmentationImage::filled(Class::Road));
                let mut cmd = Command::default();
                assert_eq!(runtime.step(&obs, Mode::Deterministic, NOW, &mut cmd), Status::MinimumRisk);
                if let Err(r) = check(&cmd.trajectory, speed, &controller) {
                    refused.push(("watchdog", speed, accel, yaw_rate, r));
                }
                checked += 2;
            }
        }
    }
    assert!(
        refused.is_empty(),
        "{} of {checked} stops refused, e.g. {:?}",
        refused.len(),
        &refused[..refused.len().min(5)]
    );
}
