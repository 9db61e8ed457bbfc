//! The scripted baseline proves the world drivable; uniform random actions do not drive.
//! Full-episode figures over more seeds: `egodrive-sim eval --seeds 20 [--driver random]`.

use egodrive_sim::drivers::{BaselineConfig, Driver};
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

/// The baseline's commands, with flags stamped as a cage would: the action clamped at every
/// decision, and the obstacle rule acting at every decision of agent 0.
struct StampedBaseline(BaselineDriver);

impl Driver for StampedBaseline {
    fn drive(&mut self, env: &VecEnv, agent: usize) -> egodrive_shared::Command {
        let mut cmd = self.0.drive(env, agent);
        cmd.safety.flags.insert(egodrive_shared::SafetyRule::ActionClamped);
        if agent == 0 {
            cmd.safety.flags.insert(egodrive_shared::SafetyRule::Obstacle);
        }
        cmd
    }
}

#[test]
fn evaluation_counts_the_decisions_each_safety_rule_acted_in() {
    use egodrive_shared::SafetyRule;
    let config = SimConfig { max_episode_steps: 60, ..SimConfig::default() };
    let seeds = [0, 1];
    // The baseline builds its trajectories itself: no rule ever acts on them.
    let mut env = VecEnv::new(config.clone()).unwrap();
    let plain = evaluate_to(&mut env, &mut BaselineDriver::default(), &seeds, Horizon::FullEpisode).unwrap();
    assert_eq!(plain.intervention_rate(), 0.0);
    assert!(plain.episodes.iter().all(|e| e.safety_rules == [0; egodrive_sim::eval::SAFETY_RULES]));

    let mut env = VecEnv::new(config).unwrap();
    let stamped =
        evaluate_to(&mut env, &mut StampedBaseline(BaselineDriver::default()), &seeds, Horizon::FullEpisode).unwrap();
    let at = |rule: SafetyRule| SafetyRule::ALL.iter().position(|r| *r == rule).unwrap();
    let (mut steps, mut agent0_steps) = (0u32, 0u32);
    for e in &stamped.episodes {
        steps += e.steps;
        assert_eq!(e.safety_rules[at(SafetyRule::ActionClamped)], e.steps, "{e:?}");
        // A clamp alone is routine, not an intervention.
        let expected = if e.agent == 0 { e.steps } else { 0 };
        assert_eq!(e.safety_rules[at(SafetyRule::Obstacle)], expected, "{e:?}");
        assert_eq!(e.interventions, expected, "{e:?}");
        if e.agent == 0 {
            agent0_steps += e.steps;
        }
    }
    assert_eq!(stamped.rule_rate(SafetyRule::ActionClamped), 1.0);
    assert_eq!(stamped.rule_rate(SafetyRule::Corridor), 0.0);
    let share = agent0_steps as f32 / steps as f32;
    assert!((stamped.intervention_rate() - share).abs() < 1e-6, "{} vs {share}", stamped.intervention_rate());
    assert!((stamped.rule_rate(SafetyRule::Obstacle) - share).abs() < 1e-6);
    // The stamps change nothing the simulator sees: the same episodes as the plain baseline.
    let outcome = |s: &EvalSummary| s.episodes.iter().map(|e| (e.steps, e.total_return)).collect::<Vec<_>>();
    assert_eq!(outcome(&stamped), outcome(&plain));
}
