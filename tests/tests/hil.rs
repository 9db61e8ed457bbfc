//! Issue #7: hardware-in-the-loop over iceoryx2 with real processes (`egodrive-sim serve`,
//! `egodrive-node`, a Python client), each test in its own domain, each wait bounded.

use std::io::Read;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use egodrive_ipc::payload::{COMMAND_WATCHDOG, STEP_MISSED};
use egodrive_ipc::{CommandV1, Domain, Ipc, Role, Services, StepResultV1, peers};
use egodrive_shared::{NetworkShape, SafetyRule};
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

#[path = "../support/spawned_binaries.rs"]
mod spawned_binaries;
use spawned_binaries::bin_dir;

/// A child process killed (SIGKILL) when dropped.
struct Proc(Child);

impl Drop for Proc {
    fn drop(&mut self) {
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

impl Proc {
    fn kill9(&mut self) {
        self.0.kill().expect("SIGKILL");
        self.0.wait().expect("reaped");
    }
}

fn domain(test: &str) -> Domain {
    format!("t{}{}", std::process::id(), test).parse().unwrap()
}

/// A policy file for the node (fresh random weights of the small network).
fn policy_file(d: &Domain) -> PathBuf {
    let shape = NetworkShape { downsample: 2, actor_hidden: [32, 32], critic_hidden: [32, 32], ..NetworkShape::PAPER };
    let bytes = egodrive_tests::host_policy(&shape, 3);
    let path = std::env::temp_dir().join(format!("egodrive-hil-{d}.policy"));
    std::fs::write(&path, bytes.as_bytes()).unwrap();
    path
}

/// `egodrive-sim serve` with `agents` agents in `d`, stdin closed.
fn sim_command(d: &Domain, agents: usize, pace: &str) -> Command {
    let cfg = std::env::temp_dir().join(format!("egodrive-hil-{d}-sim.toml"));
    std::fs::write(&cfg, format!("agents = {agents}\n")).unwrap();
    let mut cmd = Command::new(bin_dir().join("egodrive-sim"));
    cmd.arg("--config").arg(&cfg).args(["serve", "--domain", d.as_str(), "--pace", pace]).stdin(Stdio::null());
    cmd
}

/// `egodrive-node` in `d` with the weight file `policy`, stdin closed.
fn node_command(d: &Domain, policy: &PathBuf, deadline_ms: u64) -> Command {
    let mut cmd = Command::new(bin_dir().join("egodrive-node"));
    cmd.args(["--domain", d.as_str(), "--deadline-ms", &deadline_ms.to_string(), "--policy"])
        .arg(policy)
        .stdin(Stdio::null());
    cmd
}

fn sim(d: &Domain, agents: usize, pace: &str) -> Proc {
    Proc(sim_command(d, agents, pace).stdout(Stdio::null()).spawn().expect("egodrive-sim"))
}

fn node(d: &Domain, policy: &PathBuf, deadline_ms: u64) -> Proc {
    Proc(node_command(d, policy, deadline_ms).stdout(Stdio::null()).spawn().expect("egodrive-node"))
}

/// Receives from `sub` until `f` says stop (true) or `timeout` passes (panics).
fn until<T: core::fmt::Debug + ZeroCopySend>(
    sub: &Subscriber<Ipc, T, ()>,
    timeout: Duration,
    what: &str,
    mut f: impl FnMut(&T) -> bool,
) {
    let started = Instant::now();
    loop {
        while let Some(s) = sub.receive().expect("receive") {
            if f(s.payload()) {
                return;
            }
        }
        assert!(started.elapsed() < timeout, "timed out after {timeout:?} waiting for {what}");
        std::thread::sleep(Duration::from_micros(200));
    }
}

#[test]
fn issue7_killed_sim_makes_the_node_stop_the_car_within_one_deadline() {
    let d = domain("ks");
    let deadline = Duration::from_millis(150);
    let observer = Services::open(&d, Role::Observer).unwrap();
    let commands = observer.commands.subscriber_builder().create().unwrap();
    let policy = policy_file(&d);
    let mut sim = sim(&d, 1, "real-time");
    let _node = node(&d, &policy, deadline.as_millis() as u64);
    let mut normal = 0;
    until(&commands, Duration::from_secs(20), "five normal commands", |c: &CommandV1| {
        normal += usize::from(c.flags & COMMAND_WATCHDOG == 0);
        normal >= 5
    });
    sim.kill9();
    let killed = Instant::now();
    let mut stop: Option<CommandV1> = None;
    until(&commands, Duration::from_secs(5), "the watchdog's stop", |c: &CommandV1| {
        if c.flags & COMMAND_WATCHDOG != 0 {
            stop = Some(c.clone());
        }
        stop.is_some()
    });
    let stop = stop.unwrap();
    let after_kill = killed.elapsed();
    let flags = stop.command.safety.flags;
    assert!(flags.contains(SafetyRule::MinimumRiskManeuver), "flags {flags:?}");
    assert!(flags.contains(SafetyRule::InputStale), "flags {flags:?}");
    assert_eq!(stop.command.safety.fallback_used, 1);
    // The last observation reached the node at most one decision (100 ms) before the kill;
    // the stop follows one deadline after it (scheduling slack allowed: 2 cores, shared).
    assert!(after_kill <= deadline + Duration::from_millis(150), "stop {after_kill:?} after the kill");
    eprintln!("watchdog stop {after_kill:?} after the kill (deadline {deadline:?})");
}

#[test]
fn issue7_killed_node_is_marked_missed_and_a_restarted_node_resumes() {
    let d = domain("kn");
    let observer = Services::open(&d, Role::Observer).unwrap();
    let steps = observer.steps.subscriber_builder().create().unwrap();
    let policy = policy_file(&d);
    let _sim = sim(&d, 2, "lock-step");
    let mut first = node(&d, &policy, 500);
    let mut answered = 0;
    until(&steps, Duration::from_secs(20), "answered steps", |s: &StepResultV1| {
        answered += usize::from(s.flags & STEP_MISSED == 0);
        answered >= 6
    });
    first.kill9();
    let mut missed_ticks = vec![];
    until(&steps, Duration::from_secs(10), "missed steps", |s: &StepResultV1| {
        if s.flags & STEP_MISSED != 0 && s.frame.agent == 0 {
            missed_ticks.push(s.frame.tick);
        }
        missed_ticks.len() >= 3
    });
    assert!(missed_ticks.windows(2).all(|w| w[1] > w[0]), "the sim keeps stepping: {missed_ticks:?}");
    let _second = node(&d, &policy, 500);
    let mut resumed = 0;
    until(&steps, Duration::from_secs(20), "answered steps after the restart", |s: &StepResultV1| {
        if s.flags & STEP_MISSED == 0 {
            resumed += 1;
        }
        resumed >= 6
    });
}

fn services_in(d: &Domain) -> usize {
    let config = d.config().unwrap();
    let mut n = 0;
    let _ = <Ipc as iceoryx2::service::Service>::list(&config, |_| {
        n += 1;
        CallbackProgression::Continue
    });
    n
}

#[test]
fn issue7_restarting_everything_after_kill9_leaves_no_stale_services() {
    let d = domain("rs");
    let policy = policy_file(&d);
    for round in 0..2 {
        let mut s = sim(&d, 1, "lock-step");
        let mut n = node(&d, &policy, 500);
        {
            let observer = Services::open(&d, Role::Observer).unwrap();
            let steps = observer.steps.subscriber_builder().create().unwrap();
            let mut answered = 0;
            until(&steps, Duration::from_secs(20), "answered steps", |st: &StepResultV1| {
                answered += usize::from(st.flags & STEP_MISSED == 0);
                answered >= 3
            });
        }
        s.kill9();
        n.kill9();
        // Both processes are reaped, yet one CI run (2026-12-24) found no dead node on the
        // first call: poll until no node is left, rather than expect exactly two at once.
        let config = d.config().unwrap();
        let deadline = Instant::now() + Duration::from_secs(5);
        let mut cleaned = peers::cleanup_dead(&config);
        while peers::count_all(&config) > 0 && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(50));
            cleaned += peers::cleanup_dead(&config);
        }
        assert!(cleaned <= 2, "round {round}: cleaned {cleaned} nodes of two processes");
        assert_eq!(peers::count_all(&config), 0, "round {round}: no node left");
        assert_eq!(services_in(&d), 0, "round {round}: no service left");
    }
}

#[test]
fn issue7_python_client_on_the_pypi_bindings_answers_observations() {
    let python = std::env::var("EGODRIVE_PYTHON").map(PathBuf::from).unwrap_or_else(|_| {
        let venv = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../target/pyenv/bin/python");
        if venv.is_file() { venv } else { PathBuf::from("python3") }
    });
    let has_bindings =
        Command::new(&python).args(["-c", "import iceoryx2"]).status().map(|s| s.success()).unwrap_or(false);
    assert!(has_bindings, "{} lacks the iceoryx2 bindings: run scripts/setup.sh", python.display());
    let d = domain("py");
    let config = d.config().unwrap();
    let observer = Services::open(&d, Role::Observer).unwrap();
    let steps = observer.steps.subscriber_builder().create().unwrap();
    // The client connects with scripts/hil_snippet.py (the README's snippet, so this runs it)
    // under a node name of its own, and takes twice the decision period (100 ms) per answer:
    // lock-step must wait for it. It starts first, so lock-step has someone to wait for from
    // step 0.
    let script = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../scripts/hil_client.py");
    let client = Command::new(&python)
        .arg(&script)
        .args([
            "--domain",
            d.as_str(),
            "--name",
            "hil-test-client",
            "--steps",
            "8",
            "--delay",
            "0.2",
            "--timeout",
            "60",
        ])
        .stdout(Stdio::piped())
        .spawn()
        .expect("python client");
    let mut client = Proc(client);
    let started = Instant::now();
    while peers::answering(&config, &observer) == 0 {
        assert!(started.elapsed() < Duration::from_secs(30), "the Python client never published commands");
        if let Some(status) = client.0.try_wait().unwrap() {
            panic!("python client exited before connecting: {status}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    // Issue #52: no node carries the name `egodrive-node`; lock-step must wait all the same.
    assert_eq!(peers::alive(&config, Role::Node), 0, "the client must not pose as egodrive-node");
    let mut sim =
        Proc(sim_command(&d, 1, "lock-step").args(["--max-steps", "8"]).stdout(Stdio::piped()).spawn().expect("sim"));
    let mut results = vec![];
    until(&steps, Duration::from_secs(60), "eight steps answered by the Python client", |s: &StepResultV1| {
        results.push((s.frame.tick, s.flags & STEP_MISSED != 0));
        results.len() >= 8
    });
    let missed: Vec<u64> = results.iter().filter(|r| r.1).map(|r| r.0).collect();
    assert!(missed.is_empty(), "lock-step marked ticks {missed:?} missed while the client answered");
    let (status, _, out) = exit_within(&mut sim.0, Duration::from_secs(30), "the sim after --max-steps");
    assert!(status.success(), "sim: {status}\n{out}");
    assert!(out.contains("served 8 steps (0 agent-steps missed"), "sim summary: {out}");
    let (status, _, out) = exit_within(&mut client.0, Duration::from_secs(30), "the Python client");
    assert!(status.success(), "python client failed: {status}\n{out}");
    assert_eq!(out.lines().filter(|l| l.starts_with("answered ")).count(), 8, "client output: {out}");
}

/// Which binary a signal test stops.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
enum Target {
    Sim,
    Node,
}

/// Sends `signal` (`INT`, `TERM`) to `child` with the `kill` command.
fn send_signal(child: &Child, signal: &str) {
    let status =
        Command::new("kill").arg(format!("-{signal}")).arg(child.id().to_string()).status().expect("running kill");
    assert!(status.success(), "kill -{signal} {}: {status}", child.id());
}

/// Waits up to `timeout` for `child` to exit; its status, how long it took, and its stdout and
/// stderr (both piped; read after the exit, as the binaries print a few lines only).
fn exit_within(child: &mut Child, timeout: Duration, what: &str) -> (std::process::ExitStatus, Duration, String) {
    let started = Instant::now();
    let status = loop {
        if let Some(status) = child.try_wait().expect("try_wait") {
            break status;
        }
        assert!(started.elapsed() < timeout, "{what} still running {timeout:?} after the signal");
        std::thread::sleep(Duration::from_millis(2));
    };
    let took = started.elapsed();
    let mut out = String::new();
    for pipe in
        [child.stdout.take().map(|p| Box::new(p) as Box<dyn Read>), child.stderr.take().map(|p| Box::new(p) as _)]
            .into_iter()
            .flatten()
    {
        let mut pipe = pipe;
        pipe.read_to_string(&mut out).expect("reading the output");
    }
    (status, took, out)
}

/// The node's watchdog deadline in the signal tests, and the slack allowed on top of it for a
/// stop (two shared cores; the process also removes its iceoryx2 resources on the way out).
const SIGNAL_DEADLINE: Duration = Duration::from_millis(500);
const SIGNAL_SLACK: Duration = Duration::from_millis(500);

/// Issue #52: `signal` stops `target` (beside the other binary, in lock-step) within one
/// deadline, with its summary printed and exit status 0; after the other is stopped with
/// SIGTERM too, the domain holds no node (alive or dead) and no service.
fn signal_stops(target: Target, signal: &str, tag: &str) {
    let d = domain(tag);
    let policy = policy_file(&d);
    let piped = |mut c: Command| c.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("spawn");
    let mut sim = Proc(piped(sim_command(&d, 2, "lock-step")));
    let mut node = Proc(piped(node_command(&d, &policy, SIGNAL_DEADLINE.as_millis() as u64)));
    {
        let observer = Services::open(&d, Role::Observer).unwrap();
        let steps = observer.steps.subscriber_builder().create().unwrap();
        let mut answered = 0;
        until(&steps, Duration::from_secs(20), "answered steps", |s: &StepResultV1| {
            answered += usize::from(s.flags & STEP_MISSED == 0);
            answered >= 6
        });
        // The observer's node leaves here, so only the two binaries' nodes are left to count.
    }
    let (first, second) = match target {
        Target::Sim => (&mut sim, &mut node),
        Target::Node => (&mut node, &mut sim),
    };
    send_signal(&first.0, signal);
    let (status, took, out) = exit_within(&mut first.0, SIGNAL_DEADLINE + SIGNAL_SLACK, &format!("{target:?}"));
    eprintln!("{target:?} stopped {took:?} after SIG{signal}");
    assert!(status.success(), "{target:?} after SIG{signal}: {status}\n{out}");
    // The summary's first count: steps of two agents each, or commands.
    let (summary, at_least) = match target {
        Target::Sim => ("served ", 3),
        Target::Node => ("node: ", 6),
    };
    let line = out.lines().find(|l| l.starts_with(summary)).unwrap_or_else(|| panic!("no summary in {out:?}"));
    let count: u64 = line[summary.len()..].split(' ').next().and_then(|n| n.parse().ok()).expect("a count");
    assert!(count >= at_least, "{target:?} summary {line:?}: less than the test saw answered");
    send_signal(&second.0, "TERM");
    let (status, _, out) = exit_within(&mut second.0, SIGNAL_DEADLINE + SIGNAL_SLACK, "the other binary");
    assert!(status.success(), "the other binary after SIGTERM: {status}\n{out}");
    // No cleanup here: the processes must have removed their own nodes.
    let config = d.config().unwrap();
    assert_eq!(peers::count_all(&config), 0, "nodes left in the domain after SIG{signal} to {target:?}");
    assert_eq!(services_in(&d), 0, "services left in the domain after SIG{signal} to {target:?}");
}

#[test]
fn issue52_sigint_stops_the_sim_cleanly() {
    signal_stops(Target::Sim, "INT", "si");
}

#[test]
fn issue52_sigterm_stops_the_sim_cleanly() {
    signal_stops(Target::Sim, "TERM", "st");
}

#[test]
fn issue52_sigint_stops_the_node_cleanly() {
    signal_stops(Target::Node, "INT", "ni");
}

#[test]
fn issue52_sigterm_stops_the_node_cleanly() {
    signal_stops(Target::Node, "TERM", "nt");
}

/// The README's Python lines are the ones `scripts/hil_snippet.py` runs (the Python client test
/// above executes that file): a README line that drifts from the code fails here.
#[test]
fn issue52_the_readme_python_lines_are_the_snippet_the_test_runs() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    let readme = std::fs::read_to_string(root.join("README.md")).expect("README.md");
    let snippet = std::fs::read_to_string(root.join("scripts/hil_snippet.py")).expect("hil_snippet.py");
    let block = readme.split("```python\n").nth(1).and_then(|b| b.split("```").next()).expect("a python block");
    let lines: Vec<&str> = block.lines().map(str::trim).filter(|l| !l.is_empty()).collect();
    assert!(lines.len() >= 3, "{lines:?}");
    for line in lines {
        assert!(snippet.lines().any(|l| l.trim() == line), "README line not in scripts/hil_snippet.py: {line}");
    }
}

/// The shipped policy, whose weight file records the settings it was trained with.
fn shipped_policy() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../policies/three-plan-30m.policy")
}

/// Issue #52: the shipped policy over `serve` + `egodrive-node` for 1,000 lock-step decisions.
/// The node runs it with the limits its weight file records (inside the vehicle's), so the
/// car controller rejects none of its commands.
#[test]
fn issue52_the_shipped_policy_over_the_node_is_never_rejected() {
    let d = domain("shipped");
    let config = d.config().unwrap();
    let observer = Services::open(&d, Role::Observer).unwrap();
    let mut node = Proc(
        node_command(&d, &shipped_policy(), 1000).stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("node"),
    );
    // The node publishes its first command only when observations come: wait for it to be
    // alive, so lock-step waits for it from step 0.
    let started = Instant::now();
    while peers::alive(&config, Role::Node) == 0 {
        assert!(started.elapsed() < Duration::from_secs(30), "the node never came up");
        if let Some(status) = node.0.try_wait().unwrap() {
            let mut err = String::new();
            node.0.stderr.take().unwrap().read_to_string(&mut err).unwrap();
            panic!("the node exited: {status}\n{err}");
        }
        std::thread::sleep(Duration::from_millis(20));
    }
    drop(observer);
    let mut sim = Proc(
        sim_command(&d, 1, "lock-step").args(["--max-steps", "1000"]).stdout(Stdio::piped()).spawn().expect("sim"),
    );
    let (status, _, out) = exit_within(&mut sim.0, Duration::from_secs(600), "the sim after 1,000 steps");
    assert!(status.success(), "sim: {status}\n{out}");
    assert!(
        out.contains("served 1000 steps (0 agent-steps missed, 0 resets, 0 commands rejected by the controller)"),
        "sim summary: {out}"
    );
}

/// Issue #52: a node given a policy whose recorded limits allow more than the vehicle accepts
/// refuses to start, and says which limit and which range.
#[test]
fn issue52_a_node_refuses_a_policy_looser_than_the_vehicle() {
    let d = domain("loose");
    let weights = std::fs::read(shipped_policy()).unwrap();
    let aligned = egodrive_shared::weights::AlignedBytes::from_slice(&weights);
    let file = egodrive_shared::WeightFile::parse(aligned.as_bytes()).unwrap();
    let mut settings = file.header().settings.expect("the shipped policy records its settings");
    settings.limits.max_jerk = 12.0;
    let loose = egodrive_shared::weights::restamp(&file, Some(settings)).unwrap();
    let path = std::env::temp_dir().join(format!("egodrive-hil-{d}-loose.policy"));
    std::fs::write(&path, loose).unwrap();
    let out = node_command(&d, &path, 200).output().expect("node");
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "the node started with jerk 12 against the vehicle's 4: {err}");
    assert!(err.contains("max_jerk = 12") && err.contains("controller.max_jerk = 4"), "node error: {err}");
    // The same limits against a vehicle that accepts them: the node starts (and is stopped).
    let vehicle = std::env::temp_dir().join(format!("egodrive-hil-{d}-vehicle.toml"));
    std::fs::write(&vehicle, "max_jerk = 15.0\n").unwrap();
    let mut node = Proc(node_command(&d, &path, 200).arg("--vehicle").arg(&vehicle).spawn().expect("node"));
    std::thread::sleep(Duration::from_millis(1500));
    assert!(node.0.try_wait().unwrap().is_none(), "the node exited with a vehicle that accepts its limits");
    let _ = std::fs::remove_file(&path);
}
