//! The study command line (issue #53) through the real `egodrive-hpo` binary and SQLite files:
//! a changed objective is refused, `--seed` runs one file under many seeds, a program that
//! cannot start stops the study at once, `[objective].env` takes numbers and booleans, and a
//! closed stdout pipe ends a listing quietly.
#![cfg(unix)]

use egodrive_study::engine::Direction;
use egodrive_study::space::SearchSpaceSpec;
use egodrive_study::storage::{NewTrial, Phase, SqliteStore, StudyHeader, StudyStore, TrialState};
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Output, Stdio};

const BIN: &str = env!("CARGO_BIN_EXE_egodrive-hpo");

const BRANIN: &str = r#"
name = "cli"
direction = "minimize"
seed = 3
workers = 1
[budget]
total = 3
initial = 2
[objective]
kind = "synthetic"
function = "branin"
"#;

const SPACE: &str = r#"
[space]
[[space.parameter]]
name = "x"
type = "float"
low = 0.0
high = 1.0
"#;

fn study(dir: &Path, body: &str, extra: &[&str]) -> Output {
    let config = dir.join("study.toml");
    std::fs::write(&config, body).expect("writes the study file");
    Command::new(BIN)
        .args(["study", "--quiet", "--no-report", "--config"])
        .arg(&config)
        .args(extra)
        .output()
        .expect("runs the study")
}

fn stderr(out: &Output) -> String {
    String::from_utf8_lossy(&out.stderr).into_owned()
}

fn header(db: &Path) -> StudyHeader {
    SqliteStore::open(db).expect("opens").header().expect("reads").expect("has a study")
}

#[test]
fn a_changed_objective_under_the_same_name_is_refused() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("s.sqlite");
    let db_arg = db.to_str().expect("utf-8");
    let out = study(dir.path(), BRANIN, &["--storage", db_arg]);
    assert!(out.status.success(), "{}", stderr(&out));
    // The same file again: nothing to do, no error.
    let out = study(dir.path(), BRANIN, &["--storage", db_arg]);
    assert!(out.status.success(), "{}", stderr(&out));
    let noisy = BRANIN.replace("function = \"branin\"", "function = \"branin\"\nnoise_sd = 0.5");
    let out = study(dir.path(), &noisy, &["--storage", db_arg]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("holds study \"cli\" with another objective"), "{}", stderr(&out));
    let trials = SqliteStore::open(&db).expect("opens").trials().expect("reads");
    assert_eq!(trials.len(), 3, "the refused run added trials");
}

#[test]
fn seed_overrides_the_file_and_gets_its_own_default_file() {
    let dir = tempfile::tempdir().expect("tempdir");
    let out = study(dir.path(), BRANIN, &["--seed", "9"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(header(&dir.path().join("cli-seed9.sqlite")).seed, 9);
    let out = study(dir.path(), BRANIN, &["--seed", "10"]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(header(&dir.path().join("cli-seed10.sqlite")).seed, 10);
    let db = dir.path().join("mine.sqlite");
    let out = study(dir.path(), BRANIN, &["--seed", "11", "--storage", db.to_str().expect("utf-8")]);
    assert!(out.status.success(), "{}", stderr(&out));
    assert_eq!(header(&db).seed, 11);
    assert!(!dir.path().join("cli.sqlite").exists());
}

#[test]
fn a_program_that_cannot_start_stops_the_study_at_the_first_trial() {
    let dir = tempfile::tempdir().expect("tempdir");
    let not_executable = dir.path().join("train.sh");
    std::fs::write(&not_executable, "#!/bin/sh\necho 1\n").expect("writes");
    for program in ["/nonexistent/egodrive-no-such-trainer", not_executable.to_str().expect("utf-8")] {
        let body = format!(
            "{}{SPACE}",
            BRANIN.replace(
                "kind = \"synthetic\"\nfunction = \"branin\"",
                &format!("kind = \"command\"\nprogram = {program:?}")
            )
        );
        let db = dir.path().join("c.sqlite");
        let _ = std::fs::remove_file(&db);
        let out = study(dir.path(), &body, &["--storage", db.to_str().expect("utf-8")]);
        assert!(!out.status.success());
        let err = stderr(&out);
        assert!(err.contains("trial 1 could not start") && err.contains(program), "{err}");
        assert!(!err.contains("at least 2"), "{err}");
        let trials = SqliteStore::open(&db).expect("opens").trials().expect("reads");
        assert!(trials.iter().all(|t| t.state != TrialState::Failed), "{trials:#?}");
    }
}

#[test]
fn env_takes_numbers_and_booleans_and_names_a_bad_key() {
    let dir = tempfile::tempdir().expect("tempdir");
    let objective = "kind = \"command\"\nprogram = \"sh\"\nargs = [\"-c\", \"test \\\"$FLAG\\\" = true && echo \\\"$N $X $EGODRIVE_PARAM_X\\\" | awk '{ print $1 + $2 + $3 }'\"]\n[objective.env]\nN = 3\nX = 0.5\nFLAG = true\n";
    let body = format!("{}{SPACE}", BRANIN.replace("kind = \"synthetic\"\nfunction = \"branin\"\n", objective));
    let db = dir.path().join("e.sqlite");
    let out = study(dir.path(), &body, &["--storage", db.to_str().expect("utf-8")]);
    assert!(out.status.success(), "{}", stderr(&out));
    let trials = SqliteStore::open(&db).expect("opens").trials().expect("reads");
    assert!(trials.iter().all(|t| (t.value.expect("complete") - 3.5 - t.params[0]).abs() < 1e-5), "{trials:#?}");
    let bad = body.replace("FLAG = true", "FLAG = true\nBAD = [1]");
    let out = study(dir.path(), &bad, &["--storage", db.to_str().expect("utf-8")]);
    assert!(!out.status.success());
    assert!(stderr(&out).contains("env.BAD"), "{}", stderr(&out));
}

#[test]
fn a_listing_into_a_closed_pipe_exits_quietly() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("big.sqlite");
    let space: SearchSpaceSpec =
        toml::from_str(&SPACE.replace("[space]\n", "").replace("space.parameter", "parameter")).expect("parses");
    let space = space.check().expect("valid");
    let header = StudyHeader {
        name: "big".into(),
        config_toml: String::new(),
        space,
        seed: 1,
        direction: Direction::Minimize,
        created_at: 0.0,
    };
    // Far more than a pipe buffer (64 KiB) of table rows, so the writer meets the closed pipe.
    let trials: Vec<NewTrial> = (0..5000)
        .map(|i| {
            let u = i as f64 / 5000.0;
            NewTrial {
                phase: Phase::Initial,
                unit: vec![u],
                params: vec![u],
                seed: i,
                ask_batch: None,
                propose_seconds: None,
                created_at: 0.0,
            }
        })
        .collect();
    SqliteStore::open(&db).expect("opens").create(&header, &trials).expect("creates");
    for csv in [false, true] {
        let mut cmd = Command::new(BIN);
        cmd.args(["trials", "--study"]).arg(&db);
        if csv {
            cmd.arg("--csv");
        }
        let mut child = cmd.stdout(Stdio::piped()).stderr(Stdio::piped()).spawn().expect("starts");
        let mut first = String::new();
        BufReader::new(child.stdout.take().expect("piped")).read_line(&mut first).expect("reads a line");
        assert!(!first.is_empty());
        // The reader (and the pipe) is dropped here.
        let out = child.wait_with_output().expect("waits");
        assert!(out.status.success(), "csv {csv}: {:?} {}", out.status, stderr(&out));
        assert!(!stderr(&out).contains("Broken pipe"), "{}", stderr(&out));
        assert!(stderr(&out).is_empty(), "{}", stderr(&out));
    }
}
