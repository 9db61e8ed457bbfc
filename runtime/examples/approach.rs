//! A closed loop on the host: the runtime drives straight at a stopped car and its safety
//! cage brakes. Each step renders the synthetic scene from the car's position, runs
//! `Runtime::step`, and moves the car along the commanded trajectory for 0.1 s.
//!
//! `cargo run --release -p egodrive-runtime --example approach [-- WEIGHTS.policy]`
//! (default: the golden test's fixture policy).

#[path = "../tests/support/mod.rs"]
mod support;

use egodrive_runtime::{Mode, Runtime, RuntimeConfig, Status};
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{CameraModel, Command, EgoState, Observation, SafetyRule};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let bytes = match std::env::args().nth(1) {
        Some(path) => std::fs::read(&path).map_err(|e| format!("{path}: {e}"))?,
        None => include_bytes!("../tests/fixtures/golden-small.policy").to_vec(),
    };
    let weights = AlignedBytes::from_slice(&bytes);
    let mut rt = Runtime::new(&weights, RuntimeConfig::default()).map_err(|e| format!("refused: {e}"))?;
    let camera = CameraModel::default();
    let (mut position, mut speed, mut accel, obstacle) = (0.0f32, 14.0f32, 0.0f32, 60.0f32);
    println!("policy {:#010x}; a stopped car {obstacle} m ahead, starting at {speed} m/s", rt.policy_id());
    println!("{:>4} {:>8} {:>7} {:>12}  rules", "step", "gap [m]", "v [m/s]", "status");
    let mut cmd = Command::default();
    for step in 0..80u64 {
        let t = step * 100_000_000;
        let gap = obstacle - position;
        let image = support::road_scene(&camera, Some((gap, 0.0)));
        let ego = EgoState { speed, accel, timestamp_ns: t, ..Default::default() };
        let obs = Observation::new(0, step, t, ego, image);
        let status = rt.step(&obs, Mode::Deterministic, t, &mut cmd);
        // Follow the trajectory for one decision period (0.1 s) by interpolating it in time.
        let pts = &cmd.trajectory.points;
        let dt = pts[1].time;
        let (s1, v1) = (pts[1].arc_length, pts[1].speed);
        let frac = 0.1 / dt;
        position += s1 * frac;
        speed = pts[0].speed + (v1 - pts[0].speed) * frac;
        accel = pts[0].accel + (pts[1].accel - pts[0].accel) * frac;
        let rules: Vec<String> =
            SafetyRule::ALL.iter().filter(|r| cmd.safety.flags.contains(**r)).map(|r| format!("{r:?}")).collect();
        if step % 4 == 0 || status == Status::MinimumRisk {
            println!("{step:>4} {gap:>8.2} {speed:>7.2} {:>12}  {}", format!("{status:?}"), rules.join(","));
        }
        if speed < 0.05 && step > 5 {
            println!(
                "stopped {:.2} m behind the car's rear after {:.1} s",
                obstacle - position - 3.8,
                step as f32 * 0.1
            );
            return Ok(());
        }
    }
    println!("still moving after 8 s");
    Ok(())
}
