//! Golden test of the report on a synthetic study whose influential inputs are known
//! (`value = 5·x1 + 2·x3 + noise` over six inputs): the ANOVA's % of total SS and the
//! leave-one-out ablation (linear model and GP) rank x1 first, x3 second, the rest after;
//! a study still running is reported with its open trials listed but left out of every fit.

mod common;

use egodrive_study::report::{Report, ReportOptions, StoppedEarly};
use egodrive_study::storage::{SqliteStore, TrialState};

fn report(running: bool) -> (tempfile::TempDir, Report) {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("golden.sqlite");
    common::write_study(&db, running);
    let store = SqliteStore::open(&db).expect("opens");
    let r = Report::from_store(&store, &ReportOptions::default()).expect("analyses");
    (dir, r)
}

#[test]
fn anova_and_ablation_rank_the_known_influential_inputs() {
    let (_dir, r) = report(false);
    let a = r.anova.as_ref().expect("an ANOVA table");
    assert_eq!(a.observations, common::COMPLETE);
    let pct = a.percent_ss();
    eprintln!("% of total SS: {pct:?}, residual {:.3}", a.residual_percent_ss());
    assert!(pct[0] > pct[2], "x1 before x3: {pct:?}");
    for j in [1, 3, 4, 5] {
        assert!(pct[2] > 10.0 * pct[j], "x3 far above x{}: {pct:?}", j + 1);
    }
    // 5² / (5² + 2²) of the explained variance goes to x1 (up to the design's sampling).
    assert!(pct[0] > 70.0 && pct[0] < 95.0, "{pct:?}");
    assert!(a.terms[0].p_value < 1e-20 && a.terms[2].p_value < 1e-10, "{:?}", a.terms);
    assert!((100.0 - pct.iter().sum::<f64>() - a.residual_percent_ss()).abs() < 1e-9);

    let ab = r.ablation.as_ref().expect("an ablation");
    eprintln!("ablation: {:?}", ab.rows);
    assert_eq!(&ab.linear_ranking()[..2], &[0, 2]);
    assert_eq!(&ab.gp_ranking()[..2], &[0, 2]);
    let gp = |j: usize| ab.rows[j].gp_loo_r2_loss.expect("GP fitted");
    assert!(ab.linear_r2 > 0.99 && ab.gp_loo_r2.expect("GP fitted") > 0.95, "{ab:?}");
    for j in [1, 3, 4, 5] {
        assert!(ab.rows[2].linear_r2_loss > 10.0 * ab.rows[j].linear_r2_loss.abs(), "{ab:?}");
        assert!(gp(2) > 10.0 * gp(j).abs().max(1e-4), "{ab:?}");
    }

    // GP LOO R² after the initial design and after EGO, refitted, and the stored fits.
    let after_initial = r.loo.after_initial.expect("initial fit");
    let after_ego = r.loo.after_ego.expect("final fit");
    assert_eq!((after_initial.points, after_ego.points), (30, 60));
    assert!(after_initial.loo_r2 > 0.9 && after_ego.loo_r2 > 0.95, "{:?}", r.loo);
    assert_eq!(r.loo.recorded_first.map(|f| f.points), Some(30));

    // Best trial, history and convergence.
    let best = r.best.as_ref().expect("a best trial");
    let max = r.trials.iter().filter_map(|t| t.value).fold(f64::NEG_INFINITY, f64::max);
    assert_eq!(best.value, max);
    assert_eq!(r.history.len(), common::COMPLETE);
    assert!(r.history.windows(2).all(|w| w[1].best_so_far >= w[0].best_so_far));
    assert_eq!(r.top.len(), 10);
    assert_eq!(r.top[0], best.number);
    let (_, init) = &r.convergence[0];
    assert_eq!((init.len(), init[0].trials, init[7].trials), (8, 30, 24));

    // Time: trial times add up, efficiency in (0, 1], stopped-early unknown for a command objective.
    let all = &r.time.phases[2];
    assert_eq!(all.trials, common::COMPLETE + 1);
    let e = all.efficiency.expect("workers known");
    assert!(e > 0.0 && e <= 1.0 + 1e-12, "{e}");
    assert_eq!(r.time.asks, 15);
    assert!(matches!(r.time.stopped_early, StoppedEarly::Unknown(_)));
}

#[test]
fn a_running_study_lists_its_open_trials_but_fits_only_complete_ones() {
    let (_dir, r) = report(true);
    assert_eq!((r.counts.running, r.counts.queued, r.counts.complete, r.counts.failed), (2, 2, 60, 1));
    assert_eq!(r.trials.len(), 65);
    assert_eq!(r.anova.as_ref().expect("ANOVA").observations, common::COMPLETE);
    assert_eq!(r.loo.after_ego.expect("fit").points, common::COMPLETE);
    let md = egodrive_study::report::render::markdown(&r);
    assert!(md.contains("still running"));
    let open = r.trials.iter().filter(|t| matches!(t.state, TrialState::Running | TrialState::Queued)).count();
    assert_eq!(open, 4);
    // Every trial has a row in the all-trials table of both renderings.
    let html = egodrive_study::report::render::html(&r);
    assert_eq!(html.matches("<td>running</td>").count(), 2);
    assert_eq!(html.matches("<td>queued</td>").count(), 2);
}

#[test]
fn the_report_is_deterministic_and_writes_every_file() {
    let (dir, r) = report(false);
    let (_dir2, r2) = report(false);
    let out = dir.path().join("out");
    let files = r.write(&out).expect("writes");
    let names: Vec<String> =
        files.iter().map(|f| f.file_name().expect("name").to_string_lossy().into_owned()).collect();
    for want in [
        "report.html",
        "report.md",
        "trials.csv",
        "curves.csv",
        "convergence.csv",
        "anova.csv",
        "ablation.csv",
        "history.svg",
    ] {
        assert!(names.iter().any(|n| n == want), "{want} missing from {names:?}");
    }
    assert_eq!(egodrive_study::report::render::html(&r), egodrive_study::report::render::html(&r2));
    let html = std::fs::read_to_string(out.join("report.html")).expect("reads");
    assert_eq!(html.matches("<svg").count(), 5);
    // Self-contained: no scripts, no style sheets, images or fonts loaded from anywhere.
    assert!(!html.contains("<script") && !html.contains("<link") && !html.contains(" src="), "self-contained");
    let md = std::fs::read_to_string(out.join("report.md")).expect("reads");
    assert!(md.contains("Analysis of Variance Table") && md.contains("Residuals"));
    let curves = std::fs::read_to_string(out.join("curves.csv")).expect("reads");
    // 60 curves: every fifth of length 5, the others 8.
    let expected: usize = r.trials.iter().map(|t| t.curve.len()).sum();
    assert_eq!(curves.lines().count(), expected + 1);
}

/// A stored study file that no longer parses, or whose GP settings are refused, is an error
/// naming why: the report does not refit with other settings than the study used.
#[test]
fn a_stored_study_file_the_report_cannot_use_is_refused() {
    use egodrive_study::report::ReportError;
    for (bad, what) in [("name = \"golden\"\ndirection = \"sideways\"\n", "does not parse"), ("", "gp")] {
        let dir = tempfile::tempdir().expect("tempdir");
        let db = dir.path().join("golden.sqlite");
        common::write_study(&db, false);
        let conn = rusqlite::Connection::open(&db).expect("opens");
        let stored: String = conn.query_row("SELECT config_toml FROM study", [], |r| r.get(0)).expect("reads");
        let text = if bad.is_empty() {
            // The stored file with a nugget range the GP refuses (lower bound above the upper).
            let line = stored.lines().find(|l| l.starts_with("nugget_bounds")).expect("stored GP settings");
            stored.replace(line, "nugget_bounds = [1.0, 1e-6]")
        } else {
            bad.to_owned()
        };
        conn.execute("UPDATE study SET config_toml = ?1", [&text]).expect("writes");
        drop(conn);
        let store = SqliteStore::open(&db).expect("opens");
        let err = Report::from_store(&store, &ReportOptions::default()).expect_err(what);
        match what {
            "does not parse" => assert!(matches!(err, ReportError::Spec(_)), "{err:?}"),
            _ => assert!(matches!(err, ReportError::GpSettings(_)), "{err:?}"),
        }
    }
}

/// Trials that report their update budget (as the PPO trainer does) give the share stopped
/// early: a curve shorter than its budget.
#[test]
fn trials_that_report_their_budget_give_the_share_stopped_early() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("golden.sqlite");
    common::write_study(&db, false);
    let conn = rusqlite::Connection::open(&db).expect("opens");
    // Every complete trial ran under a budget of 8 updates; those with a curve of 8 or more used it.
    conn.execute("UPDATE trials SET max_updates = 8 WHERE state = 'complete'", []).expect("writes");
    drop(conn);
    let store = SqliteStore::open(&db).expect("opens");
    let r = Report::from_store(&store, &ReportOptions::default()).expect("analyses");
    let done: Vec<_> = r.trials.iter().filter(|t| t.state == TrialState::Complete).collect();
    let short = done.iter().filter(|t| t.curve.len() < 8).count();
    assert_eq!(r.time.stopped_early, StoppedEarly::Known { stopped: short, complete: done.len(), max_updates: 8 });
    assert!(egodrive_study::report::render::markdown(&r).contains("trainer's 8 updates"));
}
