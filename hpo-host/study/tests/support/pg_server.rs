//! A throwaway PostgreSQL server for tests: `initdb` into a temporary directory, `pg_ctl start`
//! on a free loopback port (its unix socket in the same directory), password authentication,
//! stopped (`pg_ctl stop -m immediate`) and deleted on drop.
//!
//! Finds the server binaries in `$EGODRIVE_PG_BIN`, else the newest `/usr/lib/postgresql/*/bin`
//! (Debian's `postgresql` package, which `scripts/setup.sh` installs), else `PATH`. PostgreSQL
//! refuses to run as root: as root it runs the server as the `postgres` user (created by the
//! Debian package) through `runuser`. Without binaries `start` returns `None` so a developer
//! machine skips these tests, unless `EGODRIVE_REQUIRE_POSTGRES=1` (CI) makes that a failure.
//!
//! Shared by the library's unit tests (`#[path]`) and the integration tests.

#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};

/// A running server.
pub struct PgServer {
    dir: tempfile::TempDir,
    bin: PathBuf,
    run_as: Option<String>,
    /// Loopback port.
    pub port: u16,
    /// The role's password (tests pass it as `PGPASSWORD`, never in the URL).
    pub password: String,
    /// `postgres://egodrive@127.0.0.1:PORT/postgres`, without the password.
    pub url: String,
}

fn find_bin() -> Option<PathBuf> {
    if let Ok(p) = std::env::var("EGODRIVE_PG_BIN") {
        return Some(PathBuf::from(p));
    }
    let mut versions: Vec<(u32, PathBuf)> = std::fs::read_dir("/usr/lib/postgresql")
        .into_iter()
        .flatten()
        .flatten()
        .filter_map(|e| {
            let v: u32 = e.file_name().to_str()?.parse().ok()?;
            let bin = e.path().join("bin");
            bin.join("initdb").exists().then_some((v, bin))
        })
        .collect();
    versions.sort();
    if let Some((_, bin)) = versions.pop() {
        return Some(bin);
    }
    let path = std::env::var_os("PATH")?;
    std::env::split_paths(&path).find(|d| d.join("initdb").exists() && d.join("pg_ctl").exists())
}

fn free_port() -> u16 {
    let l = std::net::TcpListener::bind("127.0.0.1:0").expect("binds a free port");
    l.local_addr().expect("has an address").port()
}

impl PgServer {
    /// Starts a server, or `None` when PostgreSQL is not installed (and not required).
    pub fn start() -> Option<PgServer> {
        let Some(bin) = find_bin() else {
            if std::env::var("EGODRIVE_REQUIRE_POSTGRES").is_ok_and(|v| v == "1") {
                panic!("EGODRIVE_REQUIRE_POSTGRES=1 but no initdb found (apt-get install postgresql)");
            }
            eprintln!("skipping: PostgreSQL server binaries not found (apt-get install postgresql)");
            return None;
        };
        // SAFETY: geteuid(2) has no preconditions and cannot fail.
        let root = unsafe { libc::geteuid() } == 0;
        let dir = tempfile::Builder::new().prefix("egodrive-pg").tempdir().expect("tempdir");
        let run_as = if root {
            let out = Command::new("id").args(["-u", "postgres"]).output().expect("runs id");
            assert!(out.status.success(), "running as root needs a `postgres` user (Debian's postgresql package)");
            let uid: u32 = String::from_utf8_lossy(&out.stdout).trim().parse().expect("uid");
            std::os::unix::fs::chown(dir.path(), Some(uid), None).expect("chowns the server directory");
            Some("postgres".to_owned())
        } else {
            None
        };
        let password = format!("pw-{}-{}", std::process::id(), free_port());
        let pwfile = dir.path().join("pwfile");
        std::fs::write(&pwfile, &password).expect("writes the password file");
        if let Some(user) = &run_as {
            let out = Command::new("chown").arg(user).arg(&pwfile).output().expect("runs chown");
            assert!(out.status.success());
        }
        let data = dir.path().join("data");
        let mut server = PgServer { port: 0, url: String::new(), password, dir, bin, run_as };
        server.run(
            "initdb",
            &[
                "-D",
                path_str(&data),
                "-U",
                "egodrive",
                "--auth=scram-sha-256",
                "--pwfile",
                path_str(&pwfile),
                "--no-sync",
                "-E",
                "UTF8",
                "--locale=C",
            ],
        );
        // A port can be taken between probing and binding: retry a few times.
        for _ in 0..5 {
            let port = free_port();
            let opts = format!(
                "-p {port} -k {} -c listen_addresses=127.0.0.1 -c fsync=off -c synchronous_commit=off \
                 -c full_page_writes=off -c max_connections=200",
                path_str(server.dir.path())
            );
            let log = server.dir.path().join("server.log");
            if server.try_run(
                "pg_ctl",
                &["-D", path_str(&data), "-l", path_str(&log), "-w", "-t", "60", "-o", &opts, "start"],
            ) {
                server.port = port;
                server.url = format!("postgres://egodrive@127.0.0.1:{port}/postgres");
                return Some(server);
            }
        }
        let log = std::fs::read_to_string(server.dir.path().join("server.log")).unwrap_or_default();
        panic!("pg_ctl start failed; server log:\n{log}");
    }

    fn command(&self, tool: &str, args: &[&str]) -> Command {
        let exe = self.bin.join(tool);
        let mut c = match &self.run_as {
            Some(user) => {
                let mut c = Command::new("runuser");
                c.args(["-u", user, "--"]).arg(exe);
                c
            }
            None => Command::new(exe),
        };
        c.args(args).current_dir(self.dir.path()).stdin(Stdio::null());
        c
    }

    fn try_run(&self, tool: &str, args: &[&str]) -> bool {
        let out = self.command(tool, args).output().unwrap_or_else(|e| panic!("runs {tool}: {e}"));
        if !out.status.success() {
            eprintln!(
                "{tool} failed: {}{}",
                String::from_utf8_lossy(&out.stdout),
                String::from_utf8_lossy(&out.stderr)
            );
        }
        out.status.success()
    }

    fn run(&self, tool: &str, args: &[&str]) {
        assert!(self.try_run(tool, args), "{tool} failed");
    }

    /// The server's directory (data, socket, log).
    pub fn dir(&self) -> &Path {
        self.dir.path()
    }
}

fn path_str(p: &Path) -> &str {
    p.to_str().expect("temporary paths are UTF-8")
}

impl Drop for PgServer {
    fn drop(&mut self) {
        let data = self.dir.path().join("data");
        let _ = self.command("pg_ctl", &["-D", path_str(&data), "-m", "immediate", "-w", "stop"]).output();
    }
}
