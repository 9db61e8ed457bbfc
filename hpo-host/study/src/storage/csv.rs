//! CSV export of a study's trials (the report's `trials.csv`, `egodrive-hpo trials --csv`): one
//! row per trial, one column per parameter, whatever the backend.

use super::TrialRecord;
use crate::space::SearchSpace;

/// Writes trials as CSV: one row per trial, one column per parameter; `pruned_step` is empty
/// for trials that were not pruned.
pub fn write_csv<W: std::io::Write>(out: &mut W, space: &SearchSpace, trials: &[TrialRecord]) -> std::io::Result<()> {
    let names: Vec<&str> = space.parameters().iter().map(|p| p.name.as_str()).collect();
    writeln!(
        out,
        "number,phase,state,value,{},seed,attempts,started_at,finished_at,duration_s,curve_len,pruned_step,error",
        names.join(",")
    )?;
    for t in trials {
        let opt = |v: Option<f64>| v.map(|x| x.to_string()).unwrap_or_default();
        let duration = match (t.started_at, t.finished_at) {
            (Some(s), Some(f)) => Some(f - s),
            _ => None,
        };
        let params: Vec<String> = t.params.iter().map(|v| v.to_string()).collect();
        let error = t.error.as_deref().unwrap_or("").replace('"', "\"\"");
        writeln!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},\"{}\"",
            t.number,
            t.phase.as_str(),
            t.state.as_str(),
            opt(t.value),
            params.join(","),
            t.seed,
            t.attempts,
            opt(t.started_at),
            opt(t.finished_at),
            opt(duration),
            t.curve.len(),
            t.pruned_step.map(|s| s.to_string()).unwrap_or_default(),
            error
        )?;
    }
    Ok(())
}
