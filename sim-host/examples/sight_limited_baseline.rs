//! The scripted baseline with a limited sight: how many laps a driver completes that knows
//! of obstacles and cars only as far ahead as a camera resolves them, at several cruise
//! speeds. An optimistic yardstick for a camera-only policy: within its sight it knows every
//! obstacle exactly (a camera gives a pixel or two), and it still knows what is beside and
//! behind it. It reacts as soon as it sees something, keeps a 5 m gap when it must stop, and
//! brakes as hard as it needs to stop within its sight (up to 3.5 m/s²).
//!
//! `cargo run --release -p egodrive-sim --example sight_limited_baseline [SEEDS]`
//!
//! `CRUISE=6.5,7` replaces the cruise speeds, `STEPS=3000` the episode length, `SIGHTS=15,25`
//! the sights.

use egodrive_sim::drivers::BaselineConfig;
use egodrive_sim::eval::evaluate;
use egodrive_sim::{BaselineDriver, SimConfig, VecEnv};

const SIGHTS: [f32; 6] = [15.0, 20.0, 25.0, 30.0, 40.0, 70.0];
const CRUISE: [f32; 4] = [6.0, 8.0, 10.0, 18.0];

fn main() {
    let n: u64 = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(10);
    let seeds: Vec<u64> = (0..n).collect();
    let mut config = SimConfig::default();
    if let Some(steps) = std::env::var("STEPS").ok().and_then(|s| s.parse().ok()) {
        config.max_episode_steps = steps;
    }
    let sights: Vec<f32> = match std::env::var("SIGHTS") {
        Ok(list) => list.split(',').filter_map(|c| c.trim().parse().ok()).collect(),
        Err(_) => SIGHTS.iter().copied().chain([f32::INFINITY]).collect(),
    };
    let cruises: Vec<f32> = match std::env::var("CRUISE") {
        Ok(list) => list.split(',').filter_map(|c| c.trim().parse().ok()).collect(),
        Err(_) => CRUISE.to_vec(),
    };
    println!(
        "{} seeds × {} agents, {} decisions; cells: laps without collision / collisions / mean distance",
        n, config.agents, config.max_episode_steps
    );
    print!("{:>10}", "cruise");
    for sight in &sights {
        print!(" {:>20}", if sight.is_finite() { format!("sight {sight:.0} m") } else { "unlimited".into() });
    }
    println!();
    for cruise in cruises {
        print!("{:>10}", format!("{cruise} m/s"));
        for &sight in &sights {
            let tuning = BaselineConfig::sight_limited(sight, cruise);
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
