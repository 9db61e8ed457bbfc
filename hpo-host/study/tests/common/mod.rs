//! A synthetic study written through the real SQLite store, for the report tests: six inputs
//! on the unit box, `value = 5·x1 + 2·x3 + noise` (x1 matters most, x3 next, the rest not),
//! 30 initial-design and 30 EGO trials with learning curves and timings, one failed trial,
//! and, with `running = true`, two trials running and two queued (a study still in progress).
#![allow(dead_code)]

use egodrive_study::engine::{Direction, FitSummary};
use egodrive_study::gp::GpHyperparameters;
use egodrive_study::storage::{FitRecord, NewTrial, Phase, SqliteStore, StudyHeader, StudyStore, TrialOutcome};
use egodrive_study::study::StudySpec;
use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use std::path::Path;

/// Complete trials in the study.
pub const COMPLETE: usize = 60;

const SPEC: &str = r#"
name = "golden"
direction = "maximize"
seed = 5
workers = 2
initial_workers = 3
q = 2
[budget]
total = 65
initial = 31
[objective]
kind = "command"
program = "true"
[space]
[[space.parameter]]
name = "x1"
type = "float"
low = 0.0
high = 1.0
[[space.parameter]]
name = "x2"
type = "float"
low = 0.0
high = 1.0
[[space.parameter]]
name = "x3"
type = "float"
low = 0.0
high = 1.0
[[space.parameter]]
name = "x4"
type = "float"
low = 0.0
high = 1.0
[[space.parameter]]
name = "x5"
type = "float"
low = 0.0
high = 1.0
[[space.parameter]]
name = "x6"
type = "float"
low = 0.0
high = 1.0
"#;

/// The true response without noise.
pub fn truth(x: &[f64]) -> f64 {
    5.0 * x[0] + 2.0 * x[2]
}

fn fit(points: usize, loo_r2: f64) -> FitSummary {
    FitSummary {
        points,
        hyperparameters: GpHyperparameters { theta: vec![1.0; 6], nugget: 1e-3 },
        process_variance: 1.0,
        nlml: 0.0,
        loo_r2,
        jitter: 0.0,
        fit_seconds: 0.5,
    }
}

fn point(rng: &mut ChaCha8Rng) -> Vec<f64> {
    (0..6).map(|_| rng.random::<f64>()).collect()
}

/// Runs trial `number` for `secs` from `clock` and records its noisy value and learning curve.
fn finish(store: &mut SqliteStore, number: u64, unit: &[f64], rng: &mut ChaCha8Rng, clock: &mut f64, secs: f64) {
    store.start_trial(number, *clock).expect("starts");
    let noise: f64 = 0.1 * (rng.random::<f64>() - 0.5);
    let value = truth(unit) + noise;
    // A learning curve rising to the value over 8 updates; every fifth trial stops after 5.
    let len = if number.is_multiple_of(5) { 5 } else { 8 };
    let curve: Vec<f64> = (1..=len).map(|k| value * (1.0 - (-(k as f64) / 2.0).exp())).collect();
    store
        .finish_trial(number, &TrialOutcome::Complete { value, curve, max_updates: None }, *clock + secs)
        .expect("finishes");
    *clock += secs / 2.0;
}

/// Writes the study into `path` (a new SQLite file).
pub fn write_study(path: &Path, running: bool) {
    let plan = StudySpec::from_toml(SPEC).expect("parses").check().expect("valid");
    let mut store = SqliteStore::open(path).expect("opens");
    let mut rng = ChaCha8Rng::seed_from_u64(99);
    let t0 = 1_765_000_000.0;
    let trial = |phase, unit: Vec<f64>, seed, batch: Option<u64>| NewTrial {
        phase,
        params: unit.clone(),
        unit,
        seed,
        ask_batch: batch,
        propose_seconds: batch.map(|_| 0.7),
        created_at: t0,
    };
    // 31 initial trials, one of which fails.
    let initial: Vec<NewTrial> = (0..31).map(|i| trial(Phase::Initial, point(&mut rng), 1000 + i, None)).collect();
    let header = StudyHeader {
        name: plan.name.clone(),
        config_toml: plan.source.clone(),
        space: plan.space.clone(),
        seed: plan.seed,
        direction: Direction::Maximize,
        created_at: t0,
    };
    store.create(&header, &initial).expect("creates");
    let mut clock = t0;
    for (i, t) in initial.iter().enumerate() {
        let number = i as u64 + 1;
        if number == 7 {
            store.start_trial(number, clock).expect("starts");
            store
                .finish_trial(number, &TrialOutcome::Failed { error: "NaN return".into() }, clock + 1.0)
                .expect("fails");
            continue;
        }
        finish(&mut store, number, &t.unit, &mut rng, &mut clock, 3.0 + (i % 4) as f64);
    }
    // 30 EGO trials in asks of 2, each with its stored fit.
    for b in 0..15u64 {
        let new: Vec<NewTrial> =
            (0..2).map(|k| trial(Phase::Ego, point(&mut rng), 2000 + 2 * b + k, Some(b + 1))).collect();
        let record = FitRecord {
            ask_batch: b + 1,
            finished_trials: 31 + 2 * b as usize,
            fit: fit(30 + 2 * b as usize, 0.9),
            created_at: clock,
        };
        let numbers = store.add_trials(&new, Some(&record)).expect("adds");
        for (n, t) in numbers.iter().zip(&new) {
            finish(&mut store, *n, &t.unit, &mut rng, &mut clock, 2.0 + (*n % 3) as f64);
        }
    }
    if running {
        let new: Vec<NewTrial> = (0..4).map(|k| trial(Phase::Ego, point(&mut rng), 3000 + k, Some(16))).collect();
        let record = FitRecord { ask_batch: 16, finished_trials: 61, fit: fit(60, 0.95), created_at: clock };
        let numbers = store.add_trials(&new, Some(&record)).expect("adds");
        store.start_trial(numbers[0], clock).expect("starts");
        store.start_trial(numbers[1], clock).expect("starts");
    }
}
