//! The scripted baseline proves the world drivable; uniform random actions do not drive.
//! Full-episode figures over more seeds: `egodrive-sim eval --seeds 20 [--driver random]`.

use egodrive_sim::drivers::BaselineConfig;
use egodrive_sim::eval::{EvalSummary, Horizon, evaluate_to};
use egodrive_sim::{BaselineDriver, RandomDriver, SimConfig, VecEnv};

/// 4 seeds × 5 agents: the first episode of every agent, 20 episodes with obstacles.
const SEEDS: [u64; 4] = [0, 1, 2, 3];

fn report(name: &str, s: &EvalSummary) {
    println!(
        "{name}: {} episodes, lap without collision {:.0}%, collisions {:.0}%, off road {:.0}%, mean return {:.1}",
        s.episodes.len(),
        100.0 * s.lap_completion_rate(),
        100.0 * s.collision_rate(),
        100.0 * s.off_road_rate(),
        s.mean_return()
    );
}

#[test]
fn the_baseline_completes_a_lap_without_collision_in_95_percent_of_20_seeded_episodes() {
    let config = SimConfig::default();
    assert!(config.obstacles.per_agent() >= 4, "episodes must have obstacles");
    let mut env = VecEnv::new(config).unwrap();
    // Each episode is followed to its first lap (or its end): what the claim is about.
    let summary = evaluate_to(&mut env, &mut BaselineDriver::default(), &SEEDS, Horizon::FirstLap).unwrap();
    report("baseline (returns up to the first lap)", &summary);
    assert_eq!(summary.episodes.len(), 20);
    assert!(summary.lap_completion_rate() >= 0.95, "{:#?}", summary.episodes);
    assert!(summary.mean_return() > 50.0);
    // The distance driven agrees with the lap count: a lap is the track's length.
    let lap = egodrive_sim::track::Track::new(egodrive_sim::TrackLayout::default()).lap_length();
    for e in &summary.episodes {
        let laps = (e.distance / lap).floor() as u32;
        assert_eq!(laps, e.laps, "{e:?}");
        if e.lap_step.is_some() {
            assert!(e.distance >= lap && e.distance < lap + 30.0, "{e:?}");
        }
    }
}

#[test]
fn uniform_random_actions_almost_never_complete_a_lap() {
    let mut env = VecEnv::new(SimConfig::default()).unwrap();
    // Five full episodes (`egodrive-sim eval --driver random --seeds 20` runs 100).
    let summary = evaluate_to(&mut env, &mut RandomDriver::new(7), &SEEDS[..1], Horizon::FullEpisode).unwrap();
    report("random", &summary);
    assert_eq!(summary.episodes.len(), 5);
    assert_eq!(summary.lap_completion_rate(), 0.0);
    assert!(summary.mean_return() < 0.0);
}

#[test]
fn a_baseline_that_sees_only_15_m_ahead_runs_into_what_it_sees_too_late() {
    let config = SimConfig { max_episode_steps: 600, ..SimConfig::default() };
    let seeds = [0, 1];
    let run = |sight: f32| {
        let mut env = VecEnv::new(config.clone()).unwrap();
        let tuning = BaselineConfig { sight, ..BaselineConfig::default() };
        evaluate_to(&mut env, &mut BaselineDriver::new(tuning), &seeds, Horizon::FullEpisode).unwrap()
    };
    let (full, short) = (run(f32::INFINITY), run(15.0));
    report("baseline, unlimited sight", &full);
    report("baseline, 15 m sight", &short);
    // At 18 m/s, 15 m is under a second: too late to stop or to change lanes.
    assert_eq!(full.collision_rate(), 0.0);
    assert!(short.collision_rate() >= 0.5, "{:#?}", short.episodes);
    assert!(short.mean_distance() < full.mean_distance());
}

#[test]
fn the_sight_limited_yardstick_passes_what_it_sees_at_6_5_m_s_with_15_m_of_sight() {
    let config = SimConfig { max_episode_steps: 600, ..SimConfig::default() };
    let mut env = VecEnv::new(config).unwrap();
    let mut driver = BaselineDriver::new(BaselineConfig::sight_limited(15.0, 6.5));
    let summary = evaluate_to(&mut env, &mut driver, &[0, 1], Horizon::FullEpisode).unwrap();
    report("yardstick, 15 m sight, 6.5 m/s", &summary);
    // Slow enough to change lanes within 15 m: no collision, and it does not stop for long
    // behind anything (60 s at 6.5 m/s is 390 m).
    assert_eq!(summary.collision_rate(), 0.0, "{:#?}", summary.episodes);
    assert!(summary.mean_distance() > 300.0, "{:#?}", summary.episodes);
}
