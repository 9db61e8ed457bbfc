//! Issue #7: training over iceoryx2 (`egodrive-sim serve` + `egodrive-node` as real child
//! processes) gives the in-process run's per-update metrics bit for bit.

use std::time::Duration;

use egodrive_ipc::{Domain, RuntimeSettings};
use egodrive_ppo::ipc::{IpcOptions, IpcRollout};
mod common;

use egodrive_ppo::{PlanChoice, TrainConfig, UpdateMetrics, train, train_with};

#[path = "../../../tests/support/spawned_binaries.rs"]
mod spawned_binaries;
use spawned_binaries::bin_dir;

fn tiny() -> TrainConfig {
    let mut cfg = common::tiny_run(3);
    cfg.seed = 5;
    cfg.ppo.patience = 100;
    cfg
}

/// Every column but the wall-clock one, as bits.
fn bits(m: &UpdateMetrics) -> Vec<u64> {
    let f = |x: f32| u64::from(x.to_bits());
    vec![
        m.update as u64,
        m.env_steps,
        m.episodes as u64,
        f(m.mean_return),
        f(m.std_return),
        f(m.max_return),
        f(m.mean_length),
        f(m.policy_loss),
        f(m.value_loss),
        f(m.entropy),
        f(m.approx_kl),
        f(m.clip_fraction),
        m.learning_rate.to_bits(),
        m.beta.to_bits(),
        m.epsilon.to_bits(),
        f(m.reject_rate),
        f(m.intervention_rate),
    ]
}

#[test]
fn issue7_ipc_training_matches_in_process_bit_for_bit() {
    // The default network, and one of three plans whose choice the runtime draws
    // (`ppo.plan_choice = "sampled"`: the draw travels in `NoiseV1` with its flag).
    let mut drawn = tiny();
    drawn.network.plans = 3;
    drawn.ppo.plan_choice = PlanChoice::Sampled;
    for (name, cfg) in [("one plan", tiny()), ("three plans, choice drawn", drawn)] {
        let in_process = train(&cfg, |_| {}).expect("in-process training");
        let domain: Domain = format!("eq{}{}", std::process::id(), cfg.network.plans).parse().unwrap();
        let mut opts = IpcOptions::new(domain);
        opts.bin_dir = Some(bin_dir().clone());
        opts.timeout = Duration::from_secs(60);
        let settings = RuntimeSettings { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
        let mut rollout = IpcRollout::new(&cfg.sim, settings, &opts).expect("starting sim and node");
        let over_ipc = train_with(&cfg, &mut rollout, None, |_, _| {}).expect("training over iceoryx2");
        drop(rollout);
        assert_eq!(in_process.metrics.len(), 3);
        assert_eq!(over_ipc.metrics.len(), in_process.metrics.len());
        for (a, b) in in_process.metrics.iter().zip(&over_ipc.metrics) {
            assert_eq!(bits(a), bits(b), "{name}: update {} differs:\n in-process {a:?}\n ipc        {b:?}", a.update);
        }
        assert!(in_process.metrics.iter().any(|m| m.episodes > 0), "{name}: the config must end episodes");
        assert_eq!(in_process.final_policy, over_ipc.final_policy, "{name}");
        if cfg.ppo.plan_choice == PlanChoice::Sampled {
            // Not vacuous: drawing the choice changes the run, so a node that drove the
            // best-scoring plan instead would have been caught above.
            let best = TrainConfig {
                ppo: egodrive_ppo::PpoConfig { plan_choice: PlanChoice::Best, ..cfg.ppo.clone() },
                ..cfg.clone()
            };
            let best = train(&best, |_| {}).expect("in-process training, best plan");
            assert_ne!(best.final_policy, in_process.final_policy, "the drawn choice changed nothing");
        }
    }
}
