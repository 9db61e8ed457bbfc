//! Objectives a study can optimise, and the protocol of the command objective.
//!
//! Every trial runs in a child process. The protocol, the same for every objective:
//! - **input**: the trial as JSON on stdin, `{"trial": 7, "seed": 123, "params": {"lr": 3e-4, …}}`,
//!   and in the environment: `EGODRIVE_TRIAL`, `EGODRIVE_SEED`, and `EGODRIVE_PARAM_<NAME>` for
//!   each parameter (name upper-cased);
//! - **output**: the last non-empty line of stdout is either a number (the objective value) or
//!   a JSON object `{"value": 1.5, "curve": [0.1, 0.7, 1.5]}` whose optional `curve` is the
//!   learning curve (one value per update) stored with the trial;
//! - **intermediate results** (optional, issue #51): while it runs, a line
//!   `{"step": 20, "value": 0.7}` on stdout reports the objective as it stands after `step`
//!   units of resource (PPO updates; any increasing count): the value the trial would report if
//!   it stopped now (the PPO trainer prints its best objective so far after every update). The
//!   study stores each line as it arrives ([`Intermediate`]), so a killed study keeps them, and
//!   a pruner (`[pruner]`, see [`crate::pruner`]) may stop the trial on them. Exactly the two
//!   keys: an integer `step` and a finite number `value`; such lines are never taken for the
//!   final result. Flush stdout after each line, or the study sees them late. A trial the study
//!   stops gets SIGTERM (to its process group), and SIGKILL if it is still there after a grace
//!   period ([`RunningTrial::stop`]);
//! - **failure**: a non-zero exit, a missing or non-finite value, or running past the timeout
//!   (the child is then killed) marks the trial failed; the study goes on.
//!
//! Objectives:
//! - [`ObjectiveSpec::Synthetic`]: Branin, Hartmann-6, optionally noisy, run as
//!   `egodrive-hpo eval-synthetic` (the current executable) so it exercises the same path;
//! - [`ObjectiveSpec::Command`]: any program, so users can tune any training script;
//! - [`ObjectiveSpec::PpoTrainer`]: the PPO trainer, run as the child
//!   `egodrive-hpo train --trial --preset NAME | --config FILE`, which applies the trial's
//!   hyperparameters, trains, and prints its objective (best mean episode return) and
//!   learning curve by this protocol.

use crate::synthetic::{SyntheticFunction, SyntheticObjective};
use serde::{Deserialize, Serialize};
use std::collections::BTreeMap;
use std::io::{BufRead, Read, Write};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

/// An objective as written in a study file (unchecked): `[objective] kind = "…"`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum ObjectiveSpec {
    /// A synthetic function.
    Synthetic {
        /// Which function.
        function: SyntheticFunction,
        /// Additive Gaussian noise (0 = noiseless).
        #[serde(default)]
        noise_sd: f64,
        /// Artificial delay per evaluation, in milliseconds (tests, demos; default 0).
        #[serde(default)]
        delay_ms: u64,
    },
    /// Any program speaking the protocol above.
    Command {
        /// Program to run (looked up in `PATH` if not a path).
        program: PathBuf,
        /// Arguments.
        #[serde(default)]
        args: Vec<String>,
        /// Extra environment variables; numbers and booleans are written as strings.
        #[serde(default, deserialize_with = "env_values")]
        env: BTreeMap<String, String>,
        /// Kill and fail a trial after this many seconds (default: no limit).
        #[serde(default)]
        timeout_s: Option<f64>,
    },
    /// The PPO trainer on the built-in simulator: each trial is `egodrive-hpo train --trial`
    /// on a training preset or config file, with the trial's hyperparameters applied.
    PpoTrainer {
        /// A training preset of `egodrive-hpo train --preset` (`quick-trial`, `paper`, ...);
        /// used when `config` is absent.
        #[serde(default)]
        preset: Option<String>,
        /// A training config file (TOML), relative to the working directory.
        #[serde(default)]
        config: Option<PathBuf>,
        /// Kill and fail a trial after this many seconds (default: no limit).
        #[serde(default)]
        timeout_s: Option<f64>,
    },
}

/// Reads `[objective].env`: strings as they are, numbers and booleans as their TOML text (a
/// user writes `OMP_NUM_THREADS = 1`); anything else is an error naming the variable.
fn env_values<'de, D: serde::Deserializer<'de>>(d: D) -> Result<BTreeMap<String, String>, D::Error> {
    struct Env;
    impl<'de> serde::de::Visitor<'de> for Env {
        type Value = BTreeMap<String, String>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("a table of environment variables")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(self, mut map: A) -> Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some(key) = map.next_key::<String>()? {
                let value = match map.next_value::<toml::Value>()? {
                    toml::Value::String(s) => s,
                    toml::Value::Integer(i) => i.to_string(),
                    toml::Value::Float(x) => x.to_string(),
                    toml::Value::Boolean(b) => b.to_string(),
                    other => {
                        return Err(serde::de::Error::custom(format!(
                            "env.{key}: expected a string, number or boolean, got a {}",
                            other.type_str()
                        )));
                    }
                };
                out.insert(key, value);
            }
            Ok(out)
        }
    }
    d.deserialize_map(Env)
}

/// Why an objective spec was rejected.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ObjectiveError {
    /// The PPO objective names neither a preset nor a config file, or both.
    #[error("the ppo-trainer objective needs exactly one of `preset` and `config`")]
    PpoTrainerSource,
    /// Noise must be finite and non-negative.
    #[error("noise_sd must be finite and >= 0, got {value}")]
    BadNoise {
        /// The value.
        value: f64,
    },
    /// The timeout must be positive and finite.
    #[error("timeout_s must be > 0 and finite, got {value}")]
    BadTimeout {
        /// The value.
        value: f64,
    },
    /// An empty program name.
    #[error("command objective has an empty program")]
    EmptyProgram,
}

/// A checked objective.
#[derive(Debug, Clone, PartialEq)]
pub enum Objective {
    /// A synthetic function.
    Synthetic {
        /// Function and noise.
        objective: SyntheticObjective,
        /// Artificial delay per evaluation.
        delay: Duration,
    },
    /// A command.
    Command(CommandObjective),
    /// The PPO trainer, re-invoking this executable as `train --trial`.
    Ppo {
        /// `--preset NAME` or `--config FILE`.
        source: Vec<String>,
        /// Per-trial time limit.
        timeout: Option<Duration>,
    },
}

impl ObjectiveSpec {
    /// Validates the spec.
    pub fn check(&self) -> Result<Objective, ObjectiveError> {
        match self {
            ObjectiveSpec::Synthetic { function, noise_sd, delay_ms } => {
                if !(noise_sd.is_finite() && *noise_sd >= 0.0) {
                    return Err(ObjectiveError::BadNoise { value: *noise_sd });
                }
                Ok(Objective::Synthetic {
                    objective: SyntheticObjective { function: *function, noise_sd: *noise_sd },
                    delay: Duration::from_millis(*delay_ms),
                })
            }
            ObjectiveSpec::Command { program, args, env, timeout_s } => {
                if program.as_os_str().is_empty() {
                    return Err(ObjectiveError::EmptyProgram);
                }
                let timeout = match timeout_s {
                    Some(t) if !(t.is_finite() && *t > 0.0) => return Err(ObjectiveError::BadTimeout { value: *t }),
                    Some(t) => Some(Duration::from_secs_f64(*t)),
                    None => None,
                };
                Ok(Objective::Command(CommandObjective {
                    program: program.clone(),
                    args: args.clone(),
                    env: env.clone(),
                    timeout,
                }))
            }
            ObjectiveSpec::PpoTrainer { preset, config, timeout_s } => {
                let source = match (preset, config) {
                    // The preset's name is the trainer's to check (`egodrive-hpo` does, before a
                    // study starts): the engine does not know the trainer's presets.
                    (Some(name), None) => vec!["--preset".to_owned(), name.clone()],
                    (None, Some(path)) => vec!["--config".to_owned(), path.display().to_string()],
                    _ => return Err(ObjectiveError::PpoTrainerSource),
                };
                let timeout = match timeout_s {
                    Some(t) if !(t.is_finite() && *t > 0.0) => return Err(ObjectiveError::BadTimeout { value: *t }),
                    Some(t) => Some(Duration::from_secs_f64(*t)),
                    None => None,
                };
                Ok(Objective::Ppo { source, timeout })
            }
        }
    }
}

impl Objective {
    /// The child process that evaluates this objective; `exe` is the `egodrive-hpo` executable
    /// (synthetic objectives re-invoke it as `eval-synthetic`).
    pub fn child_command(&self, exe: &Path) -> CommandObjective {
        match self {
            Objective::Synthetic { objective, delay } => CommandObjective {
                program: exe.to_path_buf(),
                args: vec![
                    "eval-synthetic".into(),
                    "--function".into(),
                    objective.function.name().into(),
                    "--noise-sd".into(),
                    objective.noise_sd.to_string(),
                    "--delay-ms".into(),
                    delay.as_millis().to_string(),
                ],
                env: BTreeMap::new(),
                timeout: None,
            },
            Objective::Command(c) => c.clone(),
            Objective::Ppo { source, timeout } => CommandObjective {
                program: exe.to_path_buf(),
                args: ["train".to_owned(), "--trial".to_owned(), "--quiet".to_owned()]
                    .into_iter()
                    .chain(source.iter().cloned())
                    .collect(),
                env: BTreeMap::new(),
                timeout: *timeout,
            },
        }
    }
}

/// What a trial child is given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialInput {
    /// Trial number in the study.
    pub trial: u64,
    /// The trial's seed (for the trainer or the noise).
    pub seed: u64,
    /// Parameter values by name, in space order.
    pub params: serde_json::Map<String, serde_json::Value>,
}

/// What a trial child reported.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TrialOutput {
    /// The objective value.
    pub value: f64,
    /// The learning curve, if reported.
    #[serde(default)]
    pub curve: Vec<f64>,
    /// The budget of updates the trial ran under, if it has one (the PPO trainer reports its
    /// `max_updates`): the report counts a curve shorter than it as stopped early.
    #[serde(default)]
    pub max_updates: Option<u64>,
}

/// Why a trial child did not produce a value.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The program could not be started.
    #[error("could not start {program:?}: {source}")]
    Spawn {
        /// The program.
        program: PathBuf,
        /// The OS error.
        source: std::io::Error,
    },
    /// Talking to the child failed.
    #[error("i/o with the trial process failed: {source}")]
    Io {
        /// The OS error.
        #[from]
        source: std::io::Error,
    },
    /// It ran past its timeout and was killed.
    #[error("killed after the timeout of {seconds} s")]
    Timeout {
        /// The limit.
        seconds: f64,
    },
    /// It exited unsuccessfully.
    #[error("exited with {status}; stderr ends: {stderr_tail}")]
    Exit {
        /// The exit status.
        status: std::process::ExitStatus,
        /// The end of its stderr.
        stderr_tail: String,
    },
    /// Its last line is neither a number nor `{"value": …}`.
    #[error("no objective value in the last line of stdout: {last_line:?}")]
    NoValue {
        /// The line.
        last_line: String,
    },
    /// The value is NaN or infinite.
    #[error("the objective value is not finite: {value}")]
    NotFinite {
        /// The value.
        value: f64,
    },
}

/// One intermediate result of a running trial: the objective as it stands after `step` units of
/// resource (the protocol line `{"step": 20, "value": 0.7}`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Intermediate {
    /// Resource spent so far (PPO updates), counted from 1.
    pub step: u64,
    /// The objective if the trial stopped now (study direction).
    pub value: f64,
}

/// Parses one stdout line as an intermediate result; `None` for any other line (a non-finite
/// value is not an intermediate result either).
pub fn parse_intermediate(line: &str) -> Option<Intermediate> {
    let line = line.trim();
    if !line.starts_with('{') || !line.contains("\"step\"") {
        return None;
    }
    serde_json::from_str::<Intermediate>(line).ok().filter(|r| r.value.is_finite())
}

/// Parses the protocol's output: the last non-empty line of `stdout` that is not an
/// intermediate result.
pub fn parse_output(stdout: &str) -> Result<TrialOutput, RunError> {
    let last =
        stdout.lines().rev().map(str::trim).find(|l| !l.is_empty() && parse_intermediate(l).is_none()).unwrap_or("");
    let parsed = if let Ok(v) = last.parse::<f64>() {
        Some(TrialOutput { value: v, curve: Vec::new(), max_updates: None })
    } else {
        serde_json::from_str::<TrialOutput>(last).ok()
    };
    let out = parsed.ok_or_else(|| RunError::NoValue { last_line: last.chars().take(200).collect() })?;
    if !out.value.is_finite() {
        return Err(RunError::NotFinite { value: out.value });
    }
    Ok(out)
}

/// A program evaluated as a child process.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandObjective {
    /// Program.
    pub program: PathBuf,
    /// Arguments.
    pub args: Vec<String>,
    /// Extra environment.
    pub env: BTreeMap<String, String>,
    /// Kill after this long.
    pub timeout: Option<Duration>,
}

/// On Linux, makes the child receive SIGKILL when the study process dies (even by SIGKILL),
/// so a killed study leaves no orphaned trainers behind; its trials are requeued on resume.
#[cfg(target_os = "linux")]
fn die_with_parent(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    // SAFETY: the closure runs in the forked child before exec and only makes the prctl(2)
    // system call, which is async-signal-safe; it touches no memory shared with the parent.
    unsafe {
        cmd.pre_exec(|| {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            Ok(())
        });
    }
}

/// Elsewhere children outlive a killed study; their results are discarded on resume.
#[cfg(not(target_os = "linux"))]
fn die_with_parent(_cmd: &mut Command) {}

/// On Linux, the child leads a process group of its own, so stopping a trial reaches the
/// processes it started too (a shell's children): no orphan outlives a pruned trial.
#[cfg(target_os = "linux")]
fn own_process_group(cmd: &mut Command) {
    use std::os::unix::process::CommandExt;
    cmd.process_group(0);
}

#[cfg(not(target_os = "linux"))]
fn own_process_group(_cmd: &mut Command) {}

/// Sends `signal` to the process group `pid` leads (Linux; elsewhere nothing).
#[cfg(target_os = "linux")]
fn signal_group(pid: u32, signal: libc::c_int) {
    // SAFETY: kill(2) with a negative pid signals that process group; it touches no memory.
    // The group is the child's own (`own_process_group`) and the child is not yet reaped, so
    // the id cannot have been reused.
    unsafe {
        libc::kill(-(pid as libc::pid_t), signal);
    }
}

/// The grace period [`RunningTrial::stop`] gives a trial between SIGTERM and SIGKILL.
pub const STOP_GRACE: Duration = Duration::from_secs(5);

/// A started trial process.
pub struct RunningTrial {
    child: std::process::Child,
    stdout: std::thread::JoinHandle<std::io::Result<String>>,
    stderr: std::thread::JoinHandle<std::io::Result<String>>,
    reports: std::sync::mpsc::Receiver<Intermediate>,
    started: Instant,
    timeout: Option<Duration>,
}

impl CommandObjective {
    /// Starts the child with `input` on stdin and in the environment.
    pub fn start(&self, input: &TrialInput) -> Result<RunningTrial, RunError> {
        let mut cmd = Command::new(&self.program);
        cmd.args(&self.args).stdin(Stdio::piped()).stdout(Stdio::piped()).stderr(Stdio::piped());
        cmd.env("EGODRIVE_TRIAL", input.trial.to_string()).env("EGODRIVE_SEED", input.seed.to_string());
        for (k, v) in &input.params {
            cmd.env(format!("EGODRIVE_PARAM_{}", k.to_ascii_uppercase()), v.to_string());
        }
        cmd.envs(&self.env);
        die_with_parent(&mut cmd);
        own_process_group(&mut cmd);
        let mut child = cmd.spawn().map_err(|source| RunError::Spawn { program: self.program.clone(), source })?;
        let json = serde_json::to_vec(input).map_err(|e| RunError::Io { source: e.into() })?;
        if let Some(mut stdin) = child.stdin.take() {
            // A child that exits without reading stdin closes the pipe: not an error by itself.
            if let Err(e) = stdin.write_all(&json)
                && e.kind() != std::io::ErrorKind::BrokenPipe
            {
                return Err(e.into());
            }
        }
        let mut out =
            child.stdout.take().ok_or_else(|| RunError::Io { source: std::io::ErrorKind::BrokenPipe.into() })?;
        let mut err =
            child.stderr.take().ok_or_else(|| RunError::Io { source: std::io::ErrorKind::BrokenPipe.into() })?;
        let (tx, reports) = std::sync::mpsc::channel();
        // Lines are read as they come, so intermediate results reach the study while it runs.
        let stdout = std::thread::spawn(move || {
            let mut reader = std::io::BufReader::new(&mut out);
            let mut all = Vec::new();
            let mut line = Vec::new();
            loop {
                line.clear();
                if reader.read_until(b'\n', &mut line)? == 0 {
                    break;
                }
                if let Some(r) = std::str::from_utf8(&line).ok().and_then(parse_intermediate) {
                    // The receiver is gone only once the trial was dropped.
                    let _ = tx.send(r);
                }
                all.extend_from_slice(&line);
            }
            String::from_utf8(all).map_err(|e| std::io::Error::new(std::io::ErrorKind::InvalidData, e))
        });
        let stderr = std::thread::spawn(move || {
            let mut s = String::new();
            err.read_to_string(&mut s).map(|_| s)
        });
        Ok(RunningTrial { child, stdout, stderr, reports, started: Instant::now(), timeout: self.timeout })
    }

    /// Runs one trial to completion (blocking).
    pub fn run(&self, input: &TrialInput) -> Result<TrialOutput, RunError> {
        let mut t = self.start(input)?;
        loop {
            if let Some(r) = t.poll() {
                return r;
            }
            std::thread::sleep(Duration::from_millis(5));
        }
    }
}

impl RunningTrial {
    /// The child's process id.
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Seconds since it started.
    pub fn elapsed(&self) -> f64 {
        self.started.elapsed().as_secs_f64()
    }

    /// `None` while running; the result once it has exited (or has been killed on timeout).
    pub fn poll(&mut self) -> Option<Result<TrialOutput, RunError>> {
        let status = match self.child.try_wait() {
            Ok(Some(s)) => s,
            Ok(None) => {
                if let Some(limit) = self.timeout
                    && self.started.elapsed() > limit
                {
                    // Kill failures mean it already exited; the wait reaps it either way.
                    self.kill();
                    return Some(Err(RunError::Timeout { seconds: limit.as_secs_f64() }));
                }
                return None;
            }
            Err(e) => return Some(Err(e.into())),
        };
        Some(self.finish(status))
    }

    fn finish(&mut self, status: std::process::ExitStatus) -> Result<TrialOutput, RunError> {
        let take = |h: &mut std::thread::JoinHandle<std::io::Result<String>>| {
            let h = std::mem::replace(h, std::thread::spawn(|| Ok(String::new())));
            h.join().unwrap_or_else(|_| Ok(String::new()))
        };
        let stdout = take(&mut self.stdout)?;
        let stderr = take(&mut self.stderr)?;
        if !status.success() {
            let tail: String = stderr.chars().rev().take(400).collect::<Vec<_>>().into_iter().rev().collect();
            return Err(RunError::Exit { status, stderr_tail: tail });
        }
        parse_output(&stdout)
    }

    /// The intermediate results the child printed since the last call, in the order printed.
    /// After [`poll`](Self::poll) returned a result, one more call returns the last of them.
    pub fn take_intermediate(&mut self) -> Vec<Intermediate> {
        self.reports.try_iter().collect()
    }

    /// Kills the child (used when a study stops early) and, on Linux, its process group.
    pub fn kill(&mut self) {
        #[cfg(target_os = "linux")]
        if matches!(self.child.try_wait(), Ok(None)) {
            signal_group(self.child.id(), libc::SIGKILL);
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }

    /// Stops the child cleanly (a pruned trial): SIGTERM to its process group, SIGKILL after
    /// `grace` if it is still running, then reaps it, so no process of the trial is left. Its
    /// output is dropped; the caller has already taken its intermediate results.
    pub fn stop(&mut self, grace: Duration) {
        #[cfg(target_os = "linux")]
        {
            if !matches!(self.child.try_wait(), Ok(None)) {
                return;
            }
            signal_group(self.child.id(), libc::SIGTERM);
            let deadline = Instant::now() + grace;
            while Instant::now() < deadline {
                if !matches!(self.child.try_wait(), Ok(None)) {
                    // The leader is gone; anything else left in its group goes too.
                    signal_group(self.child.id(), libc::SIGKILL);
                    return;
                }
                std::thread::sleep(Duration::from_millis(5));
            }
        }
        #[cfg(not(target_os = "linux"))]
        let _ = grace;
        self.kill();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn input() -> TrialInput {
        let mut params = serde_json::Map::new();
        params.insert("lr".into(), serde_json::json!(0.001));
        TrialInput { trial: 3, seed: 9, params }
    }

    fn sh(script: &str) -> CommandObjective {
        CommandObjective {
            program: "sh".into(),
            args: vec!["-c".into(), script.into()],
            env: BTreeMap::new(),
            timeout: Some(Duration::from_secs(20)),
        }
    }

    #[test]
    fn parses_a_number_or_a_json_object_on_the_last_line() {
        assert_eq!(parse_output("log\n1.5\n\n").expect("number").value, 1.5);
        let o = parse_output("{\"value\": 2.0, \"curve\": [1, 2]}").expect("json");
        assert_eq!((o.value, o.curve), (2.0, vec![1.0, 2.0]));
        assert!(matches!(parse_output("hello"), Err(RunError::NoValue { .. })));
        assert!(matches!(parse_output("NaN"), Err(RunError::NotFinite { .. })));
    }

    #[test]
    fn the_child_gets_the_trial_on_stdin_and_in_its_environment() {
        let c = sh(
            "read line; case \"$line\" in *'\"lr\":0.001'*) ;; *) exit 3;; esac; echo $EGODRIVE_PARAM_LR $EGODRIVE_TRIAL >&2; echo $EGODRIVE_SEED",
        );
        assert_eq!(c.run(&input()).expect("runs").value, 9.0);
    }

    #[test]
    fn failures_are_errors_not_values() {
        assert!(matches!(sh("exit 2").run(&input()), Err(RunError::Exit { .. })));
        let mut slow = sh("sleep 5; echo 1");
        slow.timeout = Some(Duration::from_millis(200));
        assert!(matches!(slow.run(&input()), Err(RunError::Timeout { .. })));
        let missing = CommandObjective { program: "/nonexistent/prog".into(), ..sh("") };
        assert!(matches!(missing.run(&input()), Err(RunError::Spawn { .. })));
        assert_eq!(
            ObjectiveSpec::PpoTrainer { preset: None, config: None, timeout_s: None }.check(),
            Err(ObjectiveError::PpoTrainerSource)
        );
    }

    #[test]
    fn intermediate_lines_are_recognised_and_never_taken_for_the_result() {
        assert_eq!(parse_intermediate(r#"{"step": 3, "value": 0.5}"#), Some(Intermediate { step: 3, value: 0.5 }));
        assert_eq!(parse_intermediate(r#"{"value": 0.5}"#), None);
        assert_eq!(parse_intermediate(r#"{"step": 1, "value": 0.5, "curve": []}"#), None);
        assert_eq!(parse_intermediate(r#"{"step": -1, "value": 0.5}"#), None);
        assert_eq!(parse_intermediate("0.5"), None);
        let out = parse_output("{\"step\": 1, \"value\": 0.5}\n2.5\n{\"step\": 2, \"value\": 0.7}\n").expect("value");
        assert_eq!(out.value, 2.5);
        assert!(matches!(parse_output("{\"step\": 1, \"value\": 0.5}\n"), Err(RunError::NoValue { .. })));
    }

    /// Whether process `pid` is gone (or a zombie waiting for init to reap it).
    #[cfg(target_os = "linux")]
    fn gone(pid: u32) -> bool {
        match std::fs::read_to_string(format!("/proc/{pid}/stat")) {
            Err(_) => true,
            Ok(stat) => stat.rsplit(')').next().is_some_and(|rest| rest.trim_start().starts_with('Z')),
        }
    }

    /// A trial's intermediate results arrive while it runs; stopping it ends the child and the
    /// process it started (its process group), leaving no orphan.
    #[cfg(target_os = "linux")]
    #[test]
    fn a_stopped_trial_leaves_no_process_behind() {
        let dir = tempfile::tempdir().expect("tempdir");
        let pidfile = dir.path().join("sleeper.pid");
        let c = sh(&format!(
            "echo '{{\"step\": 1, \"value\": 0.25}}'; sleep 60 & echo $! > '{}'; echo '{{\"step\": 2, \"value\": 0.5}}'; wait",
            pidfile.display()
        ));
        let mut t = c.start(&input()).expect("starts");
        let watchdog = Instant::now();
        let mut got = Vec::new();
        while got.len() < 2 {
            assert!(watchdog.elapsed() < Duration::from_secs(20), "no intermediate results: {got:?}");
            assert!(t.poll().is_none(), "the trial ended on its own");
            got.extend(t.take_intermediate());
            std::thread::sleep(Duration::from_millis(5));
        }
        assert_eq!(got, vec![Intermediate { step: 1, value: 0.25 }, Intermediate { step: 2, value: 0.5 }]);
        let sleeper: u32 = std::fs::read_to_string(&pidfile).expect("pid file").trim().parse().expect("a pid");
        let child = t.pid();
        assert!(!gone(sleeper), "the grandchild should be running before the stop");
        t.stop(Duration::from_secs(5));
        assert!(gone(child), "the trial process survived");
        while !gone(sleeper) {
            assert!(watchdog.elapsed() < Duration::from_secs(30), "the trial's own child {sleeper} is an orphan");
            std::thread::sleep(Duration::from_millis(10));
        }
    }
}
