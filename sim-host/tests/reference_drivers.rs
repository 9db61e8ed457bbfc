//! The references a policy is judged beside: a standing car through the cage goes nowhere.

use egodrive_shared::SafetyLimits;
use egodrive_sim::drivers::{CagedDriver, ReferenceAction};
use egodrive_sim::eval::evaluate;
use egodrive_sim::{SimConfig, VecEnv};

#[test]
fn the_standing_driver_stops_and_stays_stopped() {
    let mut env = VecEnv::new(SimConfig { agents: 2, max_episode_steps: 300, ..SimConfig::default() }).unwrap();
    let mut d = CagedDriver::new(ReferenceAction::Standing, &env, SafetyLimits::default());
    let s = evaluate(&mut env, &mut d, &[1_000_000]).unwrap();
    // It rolls while it brakes from the start speed, then never moves: far short of a lap.
    assert!(s.mean_distance() < 50.0, "{}", s.mean_distance());
    assert_eq!(s.lap_completion_rate(), 0.0);
}

/// Under the default reward (DESIGN §5) standing still earns about nothing, random actions
/// through the cage earn less than that, and the scripted lane and speed choice acting
/// through the 12 lane-relative outputs and the cage drives on, as the baseline does.
#[test]
fn the_reward_orders_the_references_as_their_driving_does() {
    use egodrive_sim::BaselineDriver;
    use egodrive_sim::drivers::BaselineConfig;
    let cfg = SimConfig { agents: 2, max_episode_steps: 800, ..SimConfig::default() };
    let limits = cfg.controller.safety_limits_within(SafetyLimits::default());
    let seeds = [1_000_000];
    let run = |d: &mut dyn egodrive_sim::drivers::Driver| {
        let mut env = VecEnv::new(cfg.clone()).unwrap();
        evaluate(&mut env, d, &seeds).unwrap()
    };
    let env = VecEnv::new(cfg.clone()).unwrap();
    let baseline = run(&mut BaselineDriver::new(BaselineConfig::default()));
    let standing = run(&mut CagedDriver::new(ReferenceAction::Standing, &env, limits));
    let random = run(&mut CagedDriver::new(ReferenceAction::Random { seed: 1 }, &env, limits));
    let scripted = run(&mut CagedDriver::new(ReferenceAction::Scripted, &env, limits));
    let r = |s: &egodrive_sim::eval::EvalSummary| s.mean_return();
    println!(
        "returns: baseline {:.1}, standing {:.1}, random through the cage {:.1}, scripted through the cage {:.1}",
        r(&baseline),
        r(&standing),
        r(&random),
        r(&scripted)
    );
    assert!(r(&baseline) > 80.0, "{}", r(&baseline));
    assert!(r(&standing).abs() <= 0.05 * r(&baseline), "standing {} against {}", r(&standing), r(&baseline));
    assert!(r(&random) < r(&standing), "random {} against standing {}", r(&random), r(&standing));
    assert!(scripted.mean_distance() > 0.6 * baseline.mean_distance(), "{} m", scripted.mean_distance());
    assert!(r(&scripted) > 0.5 * r(&baseline), "{}", r(&scripted));
}
