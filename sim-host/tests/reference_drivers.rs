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
