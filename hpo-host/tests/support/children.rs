//! What the end-to-end study tests share: how often each trial child really ran, waiting with a
//! watchdog, killing a process outright, and the binary with PostgreSQL credentials.

use crate::pg_server::PgServer;
use std::collections::BTreeMap;
use std::path::Path;
use std::process::{Child, Command};
use std::time::{Duration, Instant};

/// The `egodrive-hpo` binary under test.
pub const BIN: &str = env!("CARGO_BIN_EXE_egodrive-hpo");

/// How many times each trial number appears in `dir/evaluations.log` (each trial child appends
/// its number when it starts).
pub fn evaluations(dir: &Path) -> BTreeMap<u64, usize> {
    let text = std::fs::read_to_string(dir.join("evaluations.log")).unwrap_or_default();
    let mut counts = BTreeMap::new();
    for line in text.lines().filter(|l| !l.trim().is_empty()) {
        *counts.entry(line.trim().parse::<u64>().expect("a trial number")).or_insert(0) += 1;
    }
    counts
}

/// Polls `cond` until it holds, failing the test after `watchdog`.
pub fn wait_for(what: &str, watchdog: Duration, mut cond: impl FnMut() -> bool) {
    let t = Instant::now();
    while !cond() {
        assert!(t.elapsed() < watchdog, "timed out waiting for {what}");
        std::thread::sleep(Duration::from_millis(20));
    }
}

/// Kills `child` with SIGKILL (no chance to clean up) and reaps it.
pub fn sigkill(child: &mut Child) {
    // SAFETY: kill(2) on the pid of a child we spawned and have not reaped.
    let rc = unsafe { libc::kill(child.id() as i32, libc::SIGKILL) };
    assert_eq!(rc, 0, "kill failed");
    let _ = child.wait();
}

/// The binary with `pg`'s password in the environment, never on the command line or in the
/// URL, and no storage URL inherited from the caller's.
pub fn egodrive(pg: &PgServer) -> Command {
    let mut c = Command::new(BIN);
    c.env("PGPASSWORD", &pg.password).env("RUST_LOG", "info").env_remove("EGODRIVE_STORAGE");
    c
}
