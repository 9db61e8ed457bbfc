//! The `egodrive-sim` and `egodrive-node` binaries that the IPC tests spawn as real processes,
//! shared by `tests/tests/hil.rs` and `hpo-host/ppo/tests/ipc_equivalence.rs` (`#[path]`).

use std::path::{Path, PathBuf};
use std::sync::OnceLock;

/// The folder of the binaries, built once per test run: reused when they are newer than their
/// sources (`scripts/test.sh` builds them first), since a nested cargo would wait for the lock
/// of any build running beside the tests; rebuilt otherwise, or with `EGODRIVE_REBUILD` set.
pub fn bin_dir() -> &'static PathBuf {
    static DIR: OnceLock<PathBuf> = OnceLock::new();
    DIR.get_or_init(|| {
        let exe = std::env::current_exe().expect("test executable");
        let dir = exe.parent().and_then(|d| d.parent()).expect("target/<profile>").to_path_buf();
        let root = Path::new(env!("CARGO_MANIFEST_DIR"))
            .ancestors()
            .find(|d| d.join("Cargo.lock").is_file())
            .expect("the workspace root")
            .to_path_buf();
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
fn binaries_stale(dir: &Path, root: &Path) -> bool {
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
