//! Issue #7: training over iceoryx2 (`egodrive-sim serve` + `egodrive-node` as real child
//! processes) gives the in-process run's per-update metrics bit for bit.

use std::path::PathBuf;
use std::sync::OnceLock;
use std::time::Duration;

use egodrive_ipc::{Domain, RuntimeSettings};
use egodrive_ppo::ipc::{IpcOptions, IpcRollout};
mod common;

use egodrive_ppo::{TrainConfig, UpdateMetrics, train, train_with};

/// Builds the two binaries the test spawns (a no-op when they are fresh) and returns their folder.
fn bin_dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable");
        let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>").to_path_buf();
        // Built already and newer than their sources (scripts/test.sh builds them first)? Then
        // use them as they are: a nested cargo would wait for the lock of any build running
        // beside the tests.
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../..");
        if !binaries_stale(&dir, &root) && std::env::var_os("EGODRIVE_REBUILD").is_none() {
            return dir;
        }
        let mut cmd = std::process::Command::new(env!("CARGO"));
        cmd.args(["build", "-q", "-p", "egodrive-sim", "-p", "egodrive-node", "--bins"]);
        if dir.ends_with("release") {
            cmd.arg("--release");
        }
        let status = cmd.status().expect("running cargo build");
        assert!(status.success(), "building egodrive-sim and egodrive-node failed");
        dir
    })
}

/// Whether a source of the binaries' crates (`src/`, `Cargo.toml`, the lock file) under the
/// workspace `root` is newer than either binary in `dir`, or a binary is missing: reusing them
/// then would pit an old runtime against the new one after an edit.
fn binaries_stale(dir: &std::path::Path, root: &std::path::Path) -> bool {
    let built = ["egodrive-sim", "egodrive-node"]
        .iter()
        .map(|b| dir.join(b).metadata().and_then(|m| m.modified()).ok())
        .collect::<Option<Vec<_>>>()
        .and_then(|t| t.into_iter().min());
    let Some(built) = built else { return true };
    let mut pending = vec![root.join("Cargo.lock")];
    for krate in ["runtime", "shared", "sim-host", "node", "ipc"] {
        pending.push(root.join(krate).join("Cargo.toml"));
        pending.push(root.join(krate).join("src"));
    }
    while let Some(p) = pending.pop() {
        let Ok(meta) = p.metadata() else { continue };
        if meta.is_dir() {
            pending.extend(std::fs::read_dir(&p).into_iter().flatten().flatten().map(|e| e.path()));
        } else if meta.modified().is_ok_and(|m| m > built) {
            return true;
        }
    }
    false
}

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
    let cfg = tiny();
    let in_process = train(&cfg, |_| {}).expect("in-process training");
    let domain: Domain = format!("eq{}", std::process::id()).parse().unwrap();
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
        assert_eq!(bits(a), bits(b), "update {} differs:\n in-process {a:?}\n ipc        {b:?}", a.update);
    }
    assert!(in_process.metrics.iter().any(|m| m.episodes > 0), "the config must end episodes");
    assert_eq!(in_process.final_policy, over_ipc.final_policy);
}
