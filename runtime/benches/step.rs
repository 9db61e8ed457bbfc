//! `Runtime::step` on the paper-sized network (84×84, 16/32 channels, 256-unit layers), one
//! core. Criterion measures the mean; a plain loop afterwards prints p50/p99 per step, the
//! figures the README and issue #2 quote.
//!
//! `cargo bench -p egodrive-runtime --bench step`

#[path = "../tests/support/mod.rs"]
mod support;

use std::hint::black_box;
use std::time::Instant;

use criterion::{Criterion, criterion_group, criterion_main};
use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::{CameraModel, Command, NetworkShape, SafetyRule};
use support::*;

fn scenes() -> Vec<egodrive_shared::Observation> {
    let cam = CameraModel::default();
    vec![
        observation(road_scene(&cam, None), 12.0),
        observation(road_scene(&cam, Some((18.0, 0.3))), 15.0),
        observation(road_scene(&cam, Some((35.0, -3.0))), 8.0),
    ]
}

fn bench_step(c: &mut Criterion) {
    for (name, shape) in [("paper_84x84_256", NetworkShape::PAPER), ("small_42x42_64", SMALL)] {
        let weights = random_policy(&shape, 11);
        let mut rt = Runtime::new(&weights, RuntimeConfig::default()).unwrap();
        let obs = scenes();
        let mut cmd = Command::default();
        let mut rng = SplitMix(5);
        c.bench_function(&format!("step/{name}/sampled"), |b| {
            let mut i = 0usize;
            b.iter(|| {
                let noise: [f32; 12] = core::array::from_fn(|_| rng.unit());
                let o = &obs[i % obs.len()];
                i += 1;
                black_box(rt.step(black_box(o), Mode::Sampled(noise), o.header.timestamp_ns, &mut cmd))
            })
        });
        // The corridor rule's worst case: the road ends inside the stopping distance, so
        // every bend is tried and fails before the cage brakes.
        let ending = observation(road_ending_scene(&CameraModel::default(), 6.0), 8.0);
        c.bench_function(&format!("step/{name}/road_ends"), |b| {
            b.iter(|| {
                let noise: [f32; 12] = core::array::from_fn(|_| rng.unit());
                black_box(rt.step(black_box(&ending), Mode::Sampled(noise), ending.header.timestamp_ns, &mut cmd))
            })
        });
        // A network of three plans whose lane is blocked 10 m ahead: the plan it chooses stops,
        // so the runtime puts its other plans through the cage too (the most work a step of
        // such a network does).
        let plans3 = random_policy(&NetworkShape { plans: 3, ..shape }, 11);
        let mut rt3 = Runtime::new(&plans3, RuntimeConfig::default()).unwrap();
        let blocked = observation(road_scene(&CameraModel::default(), Some((10.0, 0.0))), 8.0);
        rt3.step(&blocked, Mode::Deterministic, blocked.header.timestamp_ns, &mut cmd);
        let acted: Vec<_> = SafetyRule::ALL.iter().filter(|r| cmd.safety.flags.contains(**r)).collect();
        println!("step/{name}/three_plans_blocked: the deterministic step's rules {acted:?}");
        c.bench_function(&format!("step/{name}/three_plans_blocked"), |b| {
            b.iter(|| {
                let noise: [f32; 12] = core::array::from_fn(|_| rng.unit());
                black_box(rt3.step(black_box(&blocked), Mode::Sampled(noise), blocked.header.timestamp_ns, &mut cmd))
            })
        });
        // Percentiles: criterion reports the mean, the ECU engineer needs the tail.
        let mut samples: Vec<f64> = (0..3000)
            .map(|i| {
                let o = &obs[i % obs.len()];
                let noise: [f32; 12] = core::array::from_fn(|_| rng.unit());
                let t = Instant::now();
                black_box(rt.step(black_box(o), Mode::Sampled(noise), o.header.timestamp_ns, &mut cmd));
                t.elapsed().as_secs_f64() * 1e3
            })
            .collect();
        samples.sort_by(|a, b| a.total_cmp(b));
        let pct = |p: f64| samples[((samples.len() - 1) as f64 * p) as usize];
        println!(
            "step/{name}: p50 {:.4} ms, p99 {:.4} ms, max {:.4} ms over {} steps; static memory {} bytes (weights excluded, {} parameters)",
            pct(0.5),
            pct(0.99),
            samples[samples.len() - 1],
            samples.len(),
            std::mem::size_of::<Runtime>(),
            shape.parameter_count(),
        );
    }
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(60).measurement_time(std::time::Duration::from_secs(4));
    targets = bench_step
}
criterion_main!(benches);
