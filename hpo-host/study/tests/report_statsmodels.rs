//! The report's ANOVA against an independent implementation: statsmodels' `ols` + `anova_lm`
//! with `typ=1` (installed by `scripts/setup.sh`), on fixed data, to 1e-8 relative; and the
//! report's CSV exports read by pandas without options.
//!
//! The Python interpreter is `$EGODRIVE_PYTHON`, else the venv `scripts/setup.sh` makes in
//! `target/pyenv`, else `python3`.

mod common;

use egodrive_study::report::anova::anova;
use egodrive_study::report::{Report, ReportOptions};
use egodrive_study::storage::SqliteStore;
use std::path::{Path, PathBuf};
use std::process::Command;

fn python() -> PathBuf {
    if let Some(p) = std::env::var_os("EGODRIVE_PYTHON") {
        return p.into();
    }
    let venv = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../target/pyenv/bin/python");
    if venv.exists() { venv } else { PathBuf::from("python3") }
}

fn run_python(script: &str, args: &[&Path]) -> String {
    let py = python();
    let out =
        Command::new(&py).arg("-c").arg(script).args(args).output().unwrap_or_else(|e| {
            panic!("cannot run {} ({e}); run scripts/setup.sh or set EGODRIVE_PYTHON", py.display())
        });
    assert!(
        out.status.success(),
        "{} failed (statsmodels and pandas are installed by scripts/setup.sh):\n{}",
        py.display(),
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).expect("utf-8")
}

/// Fixed data: 40 observations of six inputs, some correlated (so the order of the sequential
/// sums of squares matters), a response with strong, weak and null effects.
fn data() -> (Vec<String>, Vec<Vec<f64>>, Vec<f64>) {
    let names: Vec<String> = (1..=6).map(|j| format!("x{j}")).collect();
    // A fixed linear congruential stream: the data are part of the test, not of any RNG crate.
    let mut state: u64 = 0x2545_f491_4f6c_dd1d;
    let mut u = || {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        (state >> 11) as f64 / (1u64 << 53) as f64
    };
    let mut rows = Vec::new();
    let mut y = Vec::new();
    for _ in 0..40 {
        let x1 = u();
        let x2 = 0.6 * x1 + 0.4 * u();
        let x3 = u();
        let x4 = u() * 10.0 - 3.0;
        let x5 = 0.3 * x3 + 0.7 * u();
        let x6 = u().powi(2);
        y.push(4.0 * x1 - 1.5 * x2 + 2.0 * x3 + 0.05 * x4 + 0.3 * x5 + 0.8 * (u() - 0.5));
        rows.push(vec![x1, x2, x3, x4, x5, x6]);
    }
    (names, rows, y)
}

const STATSMODELS: &str = r#"
import sys
import pandas as pd
import statsmodels.formula.api as smf
from statsmodels.stats.anova import anova_lm
d = pd.read_csv(sys.argv[1], float_precision="round_trip")
m = smf.ols("y ~ x1 + x2 + x3 + x4 + x5 + x6", data=d).fit()
t = anova_lm(m, typ=1)
for name, row in t.iterrows():
    vals = [row["df"], row["sum_sq"], row["mean_sq"], row["F"], row["PR(>F)"]]
    print(name, " ".join(format(float(v), ".17g") for v in vals))
"#;

fn rel(a: f64, b: f64) -> f64 {
    if a == b { 0.0 } else { (a - b).abs() / b.abs().max(f64::MIN_POSITIVE) }
}

#[test]
fn anova_equals_statsmodels_anova_lm_typ1() {
    let (names, rows, y) = data();
    let dir = tempfile::tempdir().expect("tempdir");
    let csv = dir.path().join("data.csv");
    let mut text = format!("{},y\n", names.join(","));
    for (r, v) in rows.iter().zip(&y) {
        let cells: Vec<String> = r.iter().map(|x| format!("{x:e}")).collect();
        text.push_str(&format!("{},{v:e}\n", cells.join(",")));
    }
    std::fs::write(&csv, text).expect("writes");
    let out = run_python(STATSMODELS, &[&csv]);
    let table = anova("y", &names, &rows, &y).expect("fits");
    let mut lines = out.lines();
    let mut max = [0.0f64; 4]; // Sum Sq, Mean Sq, F, Pr(>F)
    for term in &table.terms {
        let line = lines.next().expect("a row per term");
        let f: Vec<&str> = line.split_whitespace().collect();
        assert_eq!(f[0], term.term);
        let v: Vec<f64> = f[1..].iter().map(|s| s.parse().expect("number")).collect();
        assert_eq!(v[0], term.df as f64);
        for (k, (ours, theirs)) in
            [term.sum_sq, term.mean_sq, term.f_value, term.p_value].iter().zip(&v[1..]).enumerate()
        {
            let r = rel(*ours, *theirs);
            assert!(r <= 1e-8, "{} column {k}: ours {ours:e}, statsmodels {theirs:e}, rel {r:e}", term.term);
            max[k] = max[k].max(r);
        }
    }
    let line = lines.next().expect("the residual row");
    let f: Vec<&str> = line.split_whitespace().collect();
    assert_eq!(f[0], "Residual");
    let v: Vec<f64> = f[1..].iter().map(|s| s.parse().expect("number")).collect();
    assert_eq!(v[0], table.residual_df as f64);
    for (k, (ours, theirs)) in [table.residual_sum_sq, table.residual_mean_sq].iter().zip(&v[1..3]).enumerate() {
        let r = rel(*ours, *theirs);
        assert!(r <= 1e-8, "residual column {k}: ours {ours:e}, statsmodels {theirs:e}");
        max[k] = max[k].max(r);
    }
    assert!(v[3].is_nan() && v[4].is_nan(), "statsmodels leaves the residual F and p empty");
    eprintln!(
        "max relative difference to statsmodels: Sum Sq {:.2e}, Mean Sq {:.2e}, F {:.2e}, Pr(>F) {:.2e}",
        max[0], max[1], max[2], max[3]
    );
    eprintln!("{}", table.to_r_string());
    // The data exercise the whole range: a strong term, a null one.
    assert!(table.terms.iter().any(|t| t.p_value < 1e-6) && table.terms.iter().any(|t| t.p_value > 0.1));
}

const PANDAS: &str = r#"
import sys
import pandas as pd
for path in sys.argv[1:]:
    d = pd.read_csv(path)
    print(path.rsplit("/", 1)[-1], d.shape[0], d.shape[1], ",".join(str(t) for t in d.dtypes))
"#;

#[test]
fn pandas_reads_the_csv_exports_without_options() {
    let dir = tempfile::tempdir().expect("tempdir");
    let db = dir.path().join("golden.sqlite");
    common::write_study(&db, true);
    let report =
        Report::from_store(&SqliteStore::open(&db).expect("opens"), &ReportOptions::default()).expect("analyses");
    let out = dir.path().join("out");
    report.write(&out).expect("writes");
    let names = ["trials.csv", "curves.csv", "convergence.csv", "anova.csv", "ablation.csv"];
    let paths: Vec<PathBuf> = names.iter().map(|n| out.join(n)).collect();
    let refs: Vec<&Path> = paths.iter().map(|p| p.as_path()).collect();
    let text = run_python(PANDAS, &refs);
    let shapes: Vec<(String, usize, usize, String)> = text
        .lines()
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            (f[0].to_string(), f[1].parse().expect("rows"), f[2].parse().expect("cols"), f[3].to_string())
        })
        .collect();
    eprintln!("{shapes:?}");
    let curve_points: usize = report.trials.iter().map(|t| t.curve.len()).sum();
    let header = std::fs::read_to_string(&paths[0]).expect("reads");
    let columns = header.lines().next().expect("a header").split(',').count();
    assert!(header.lines().next().expect("a header").contains(",x1,x2,x3,x4,x5,x6,"));
    assert_eq!((shapes[0].1, shapes[0].2), (65, columns), "trials.csv: a row per trial, a column per parameter");
    assert_eq!((shapes[1].1, shapes[1].2), (curve_points, 4));
    // pandas < 3 names text columns `object`, pandas 3 `str`.
    let dtypes = shapes[1].3.replace("object", "str");
    assert!(dtypes.starts_with("int64,str,int64,float64"), "curves.csv dtypes {}", shapes[1].3);
    assert_eq!((shapes[2].1, shapes[2].2), (8 + 8, 5));
    assert_eq!((shapes[3].1, shapes[3].2), (7, 7));
    assert_eq!((shapes[4].1, shapes[4].2), (6, 3));
}
