//! Episodes: collisions and off-road end them (terminal), the step limit truncates them, the
//! clock runs at the decision rate, and everything repeats bit for bit from a seed.

use egodrive_runtime::trajectory::expand;
use egodrive_sim::drivers::{BaselineConfig, Driver, answer};
use egodrive_sim::{BaselineDriver, ObstacleConfig, SimConfig, VecEnv};

fn no_obstacles() -> ObstacleConfig {
    ObstacleConfig { cones: 0, barricades: 0, cars: 0, bicycles: 0, ..ObstacleConfig::default() }
}

#[test]
fn driving_blind_into_an_obstacle_is_a_terminal_collision() {
    let obstacles = ObstacleConfig { cones: 3, barricades: 3, cars: 0, bicycles: 0, ..ObstacleConfig::default() };
    let config = SimConfig { agents: 1, obstacles, ..SimConfig::default() };
    let weights = config.reward;
    let mut env = VecEnv::new(config).unwrap();
    env.reset(5);
    let mut blind = BaselineDriver::new(BaselineConfig { avoid_obstacles: false, ..BaselineConfig::default() });
    for _ in 0..3000 {
        let commands = blind.commands(&env);
        let step = env.step(&commands).unwrap()[0].clone();
        if step.collided {
            assert!(step.terminated && !step.truncated && !step.off_road);
            assert_eq!(step.reward_terms.collision, -weights.collision);
            let last = step.final_observation.expect("the ended episode's last frame");
            assert!(last.image.pixels.chunks(3).any(|p| {
                let c = egodrive_shared::Class::from_color([p[0], p[1], p[2]]);
                matches!(c, Some(egodrive_shared::Class::Cone | egodrive_shared::Class::Barricade))
            }));
            // The agent already restarted.
            assert_eq!(env.agents()[0].episode.steps, 0);
            assert!(env.observations()[0].header.sequence > last.header.sequence);
            return;
        }
        assert_eq!(step.reward_terms.collision, 0.0);
    }
    panic!("the blind driver never hit anything");
}

#[test]
fn veering_off_the_pavement_is_a_terminal_off_road() {
    let config = SimConfig { agents: 1, obstacles: no_obstacles(), ..SimConfig::default() };
    let weights = config.reward;
    let mut env = VecEnv::new(config).unwrap();
    env.reset(2);
    for _ in 0..600 {
        let obs = env.observations()[0].clone();
        // Knots on a gentle left arc (towards the infield) at a steady speed.
        let mut action = [0.0f32; 12];
        for k in 0..6 {
            action[2 * k] = 0.02 * ((k + 1) * (k + 1)) as f32;
            action[2 * k + 1] = 2.0 * obs.ego.speed / 20.0 - 1.0;
        }
        let cmd = answer(&obs, expand(&action, obs.ego.speed, &env.config().trajectory));
        let step = env.step(&[cmd]).unwrap()[0].clone();
        assert!(step.controller.is_accepted(), "{:?}", step.controller);
        if step.off_road {
            assert!(step.terminated && !step.collided);
            assert_eq!(step.reward_terms.off_road, -weights.off_road);
            return;
        }
    }
    panic!("the car never left the road");
}

/// Agent 0 of `env` told to hold still: every command a stop at 3 m/s² (what the cage's
/// minimum-risk manoeuvre plans) from the current speed, all knots at speed 0.
fn stop_command(env: &VecEnv) -> egodrive_shared::Command {
    let obs = env.observations()[0].clone();
    let mut action = [0.0f32; 12];
    for k in 0..6 {
        let t = 0.5 * (k + 1) as f32;
        action[2 * k + 1] = 2.0 * (obs.ego.speed - 3.0 * t).max(0.0) / 20.0 - 1.0;
    }
    answer(&obs, expand(&action, obs.ego.speed, &env.config().trajectory))
}

#[test]
fn standing_still_for_the_stall_timeout_ends_the_episode_as_a_stall() {
    let config = SimConfig { agents: 1, obstacles: no_obstacles(), stall_timeout: 3.0, ..SimConfig::default() };
    let mut env = VecEnv::new(config).unwrap();
    env.reset(4);
    let mut first_still = None;
    for _ in 0..200 {
        let step = env.step(&[stop_command(&env)]).unwrap()[0].clone();
        if step.done() {
            assert!(step.stalled && step.terminated && !step.truncated && !step.collided && !step.off_road);
            let still = first_still.expect("it stalled without standing still");
            // 3 s at 10 decisions a second, counting the first decision that ended still.
            assert_eq!(step.episode_steps, still + 29);
            // The stall crosses the iceoryx2 wire form intact.
            let frame = egodrive_ipc::Frame { tick: 1, reset_id: 0, agent: 0 };
            let back = egodrive_sim::serve::step_from_wire(&egodrive_sim::serve::step_to_wire(frame, &step, false));
            assert!(back.stalled && back.terminated);
            return;
        }
        assert!(!step.stalled);
        if env.agents()[0].vehicle.speed.abs() < egodrive_sim::config::STALL_SPEED {
            first_still.get_or_insert(step.episode_steps);
        } else {
            // Once stopped, it stays stopped.
            assert!(first_still.is_none());
        }
    }
    panic!("standing still never ended the episode");
}

#[test]
fn a_zero_stall_timeout_lets_a_car_stand_until_the_step_limit() {
    let config = SimConfig {
        agents: 1,
        obstacles: no_obstacles(),
        stall_timeout: 0.0,
        max_episode_steps: 150,
        ..SimConfig::default()
    };
    let mut env = VecEnv::new(config).unwrap();
    env.reset(4);
    for k in 1..=150u32 {
        let step = env.step(&[stop_command(&env)]).unwrap()[0].clone();
        assert!(!step.stalled);
        assert_eq!(step.done(), k == 150);
        assert_eq!(step.truncated, k == 150);
    }
}

#[test]
fn the_step_limit_truncates_and_hands_back_the_last_observation() {
    let config = SimConfig { agents: 2, max_episode_steps: 5, ..SimConfig::default() };
    let mut env = VecEnv::new(config).unwrap();
    env.reset(9);
    let mut driver = BaselineDriver::default();
    for k in 1..=5u32 {
        let before = env.observations()[0].header.sequence;
        let commands = driver.commands(&env);
        let steps = env.step(&commands).unwrap();
        assert_eq!(steps[0].episode_steps, k);
        if k < 5 {
            assert!(!steps[0].done() && steps[0].final_observation.is_none());
        } else {
            assert!(steps[0].truncated && !steps[0].terminated);
            let last = steps[0].final_observation.as_ref().expect("final observation");
            assert_eq!(last.header.sequence, before + 1);
            assert_eq!(env.observations()[0].header.sequence, before + 2);
            assert_eq!(env.agents()[0].episode.steps, 0);
        }
    }
}

#[test]
fn the_clock_advances_one_decision_per_step() {
    let mut env = VecEnv::new(SimConfig { agents: 1, ..SimConfig::default() }).unwrap();
    env.reset(4);
    assert_eq!(env.observations()[0].header.timestamp_ns, 0);
    let mut driver = BaselineDriver::default();
    for k in 1..=7u64 {
        let commands = driver.commands(&env);
        env.step(&commands).unwrap();
        let obs = &env.observations()[0];
        assert_eq!(obs.header.timestamp_ns, k * 100_000_000);
        assert_eq!(obs.ego.timestamp_ns, obs.header.timestamp_ns);
    }
    assert!(env.step(&[]).is_err());
}

/// Everything an agent step and its next observation consist of, as bits.
fn fingerprint(env: &VecEnv, steps: &[egodrive_sim::AgentStep]) -> Vec<u64> {
    let mut out = Vec::new();
    for (obs, step) in env.observations().iter().zip(steps) {
        out.extend(obs.image.pixels.chunks(8).map(|c| c.iter().fold(0u64, |h, b| h.wrapping_mul(257) ^ *b as u64)));
        out.push(obs.header.sequence);
        out.push(obs.ego.speed.to_bits() as u64);
        out.push(step.reward.to_bits() as u64);
        out.extend(step.reward_terms.terms().map(|t| t.to_bits() as u64));
    }
    for agent in env.agents() {
        let p = agent.vehicle.pose;
        out.extend([p.x, p.y, p.yaw, agent.vehicle.speed, agent.vehicle.steer].map(|v| v.to_bits() as u64));
    }
    for ob in env.world().obstacles() {
        out.extend([ob.at.s.to_bits() as u64, ob.at.d.to_bits() as u64, ob.active as u64]);
    }
    out
}

fn run(seed: u64, steps: usize) -> Vec<Vec<u64>> {
    let mut env = VecEnv::new(SimConfig::default()).unwrap();
    env.reset(seed);
    let mut driver = BaselineDriver::default();
    let mut random = egodrive_sim::RandomDriver::new(seed);
    (0..steps)
        .map(|k| {
            // Mix in random actions so rejections, crashes and restarts are exercised too.
            let commands = if k % 7 == 3 { random.commands(&env) } else { driver.commands(&env) };
            let out = env.step(&commands).unwrap().to_vec();
            fingerprint(&env, &out)
        })
        .collect()
}

#[test]
fn the_same_seed_and_actions_give_bit_identical_runs() {
    let (a, b) = (run(21, 250), run(21, 250));
    assert_eq!(a, b);
    assert_ne!(a, run(22, 250));
}
