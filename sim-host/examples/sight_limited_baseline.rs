//! The scripted baseline with a limited sight: how many laps a driver completes that knows
//! of obstacles and cars only as far ahead as a camera resolves them, at several cruise
//! speeds. An optimistic yardstick for a camera-only policy: within its sight it knows every
//! obstacle exactly (a camera gives a pixel or two), and it still knows what is beside and
//! behind it. It reacts as soon as it sees something, keeps a 5 m gap when it must stop, and
//! brakes as hard as it needs to stop within its sight (up to 3.5 m/s²).
//!
//! `cargo run --release -p egodrive-sim --example sight_limited_baseline [SEEDS]`

use egodrive_sim::drivers::BaselineConfig;
use egodrive_sim::eval::evaluate;
use egodrive_sim::{BaselineDriver, SimConfig, VecEnv};

const SIGHTS: [f32; 6] = [15.0, 20.0, 25.0, 30.0, 40.0, 70.0];
const CRUISE: [f32; 4] = [6.0, 8.0, 10.0, 18.0];

fn main() {
    let n: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(10);
    let seeds: Vec<u64> = (0..n).collect();
    let config = SimConfig::default();
    println!(
        "{} seeds × {} agents, {} decisions; cells: laps without collision / collisions / mean distance",
        n, config.agents, config.max_episode_steps
    );
    print!("{:>10}", "cruise");
    for sight in SIGHTS {
        print!(" {:>20}", format!("sight {sight:.0} m"));
    }
    println!(" {:>20}", "unlimited");
    for cruise in CRUISE {
        print!("{:>10}", format!("{cruise:.0} m/s"));
        for sight in SIGHTS.iter().copied().chain([f32::INFINITY]) {
            let stop_gap = if sight.is_finite() { 5.0 } else { 15.0 };
            let room = (sight - stop_gap).max(1.0);
            let tuning = BaselineConfig {
                cruise_speed: cruise,
                clear_distance: sight.min(70.0),
                stop_gap,
                comfort_decel: (1.2 * cruise * cruise / (2.0 * room)).clamp(0.6, 3.5),
                sight,
                ..BaselineConfig::default()
            };
            let mut env = VecEnv::new(config.clone()).expect("default config");
            let s = evaluate(&mut env, &mut BaselineDriver::new(tuning), &seeds).expect("evaluation");
            print!(
                " {:>20}",
                format!(
                    "{:.0}% / {:.0}% / {:.0} m",
                    100.0 * s.lap_completion_rate(),
                    100.0 * s.collision_rate(),
                    s.mean_distance()
                )
            );
        }
        println!();
    }
}
