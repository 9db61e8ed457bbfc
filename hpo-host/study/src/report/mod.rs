//! The study report (issue #6): the paper's Results section regenerated for any study, from
//! its storage alone, at any time (also while it runs: queued and running trials are listed but
//! enter no fit).
//!
//! [`Report::from_store`] reads a [`StudyStore`] and analyses it: the optimisation history, the
//! reward convergence per phase, the GP's leave-one-out R² after the initial design and after
//! EGO, the best hyperparameters and the top-k trials, the sequential ANOVA of the linear model
//! `value ~ x1 + … + xp` ([`anova`]), the leave-one-input-out ablation ([`ablation`]), the time
//! analysis, and the study's configuration and seeds. [`Report::write`] puts into a folder
//! `report.html` (self-contained, SVG inline), `report.md` (with the SVGs beside it) and the CSV
//! exports `trials.csv`, `curves.csv`, `convergence.csv`, `anova.csv` and `ablation.csv`.
//!
//! Inputs enter the linear model and the GP on the search scale mapped to the unit cube (the
//! coordinates the GP is fitted on: log10 for log parameters, logit for the discount). A
//! sequential ANOVA is invariant to an affine change of any input, so the table is the one of
//! `lm(value ~ x1 + … )` on the scaled parameters. The output is deterministic: the GP refits
//! use a seed derived from the study seed ([`Report::gp_seed`]), and the only time stamps
//! printed are the study's own.

pub mod ablation;
pub mod anova;
pub mod plots;
pub mod render;

use crate::engine::Direction;
use crate::gp::{GaussianProcess, GpConfig};
use crate::storage::{FitRecord, Phase, StoreError, StudyHeader, StudyStore, TrialRecord, TrialState};
use crate::study::{StudySpec, derive_seed};
use ablation::Ablation;
use anova::AnovaTable;
use plots::{ConvergencePoint, DurationBar, HistoryPoint, PlotError};
use std::path::{Path, PathBuf};

/// Why a report could not be made.
#[derive(Debug, thiserror::Error)]
pub enum ReportError {
    /// Reading the study failed.
    #[error("reading the study")]
    Store(#[from] StoreError),
    /// The storage holds no study.
    #[error("the storage holds no study")]
    NoStudy,
    /// The study file stored with the study does not parse with this build: the report would
    /// otherwise refit with settings other than the study's.
    #[error("the study file stored with the study does not parse with this build")]
    Spec(#[source] crate::study::StudySpecError),
    /// The stored study's GP settings are refused by this build.
    #[error("the stored study's GP settings are refused")]
    GpSettings(#[source] crate::gp::GpSettingsError),
    /// A plot could not be drawn.
    #[error(transparent)]
    Plot(#[from] PlotError),
    /// Writing an output file failed.
    #[error("writing {path}")]
    Io {
        /// The file.
        path: PathBuf,
        /// Cause.
        source: std::io::Error,
    },
}

/// What the report computes beyond the defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ReportOptions {
    /// Rows of the top-trials table (default 10).
    pub top_k: usize,
    /// Refit the GP without each input for the ablation (default true; p + 1 GP fits).
    pub gp_ablation: bool,
}

impl Default for ReportOptions {
    fn default() -> Self {
        ReportOptions { top_k: 10, gp_ablation: true }
    }
}

/// Trials by state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, serde::Serialize)]
pub struct StateCounts {
    /// Queued.
    pub queued: usize,
    /// Running.
    pub running: usize,
    /// Complete.
    pub complete: usize,
    /// Failed.
    pub failed: usize,
    /// Pruned (stopped by the study's pruner).
    pub pruned: usize,
}

/// Compute spent by the trials of one phase in one end state (issue #51: what pruning saved).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ComputeRow {
    /// The phase; `None` for all trials.
    pub phase: Option<Phase>,
    /// `complete`, `pruned`, `failed`, or `all`.
    pub state: &'static str,
    /// Trials.
    pub trials: usize,
    /// Resource spent ([`updates_spent`]): the step a pruned trial reached, the last
    /// intermediate step (else the curve length) of the others.
    pub updates: u64,
    /// Their trial time, seconds.
    pub trial_s: f64,
}

/// The resource a finished trial spent: the step a pruned trial reached; otherwise the last
/// step it reported an intermediate result at (`last_reported`), else its curve's length.
pub fn updates_spent(t: &TrialRecord, last_reported: Option<u64>) -> u64 {
    t.pruned_step.or(last_reported).unwrap_or(t.curve.len() as u64)
}

/// The last step each trial reported an intermediate result at.
pub fn last_reported_steps<S: StudyStore + ?Sized>(
    store: &S,
) -> Result<std::collections::BTreeMap<u64, u64>, StoreError> {
    let mut last = std::collections::BTreeMap::new();
    for r in store.intermediate()? {
        let e = last.entry(r.trial).or_insert(r.step);
        *e = (*e).max(r.step);
    }
    Ok(last)
}

/// One parameter of the best trial, placed in its range.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct ParamPosition {
    /// Parameter name.
    pub name: String,
    /// Value.
    pub value: f64,
    /// Range low end.
    pub low: f64,
    /// Range high end.
    pub high: f64,
    /// Scale (`linear`, `log10`, `logit`).
    pub scale: String,
    /// Position in the range on the search scale, 0 = low, 1 = high.
    pub position: f64,
}

/// The best complete trial.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BestTrial {
    /// Trial number.
    pub number: u64,
    /// Its phase.
    pub phase: Phase,
    /// Objective value.
    pub value: f64,
    /// Seed.
    pub seed: u64,
    /// Its parameters in their ranges.
    pub params: Vec<ParamPosition>,
}

/// A GP leave-one-out R².
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize)]
pub struct LooFit {
    /// Points the GP was fitted on.
    pub points: usize,
    /// Closed-form leave-one-out R².
    pub loo_r2: f64,
}

/// The GP's leave-one-out R² after the initial design and after EGO.
#[derive(Debug, Clone, PartialEq, Default, serde::Serialize)]
pub struct LooSummary {
    /// Refitted by the report on the complete initial-design trials (raw values).
    pub after_initial: Option<LooFit>,
    /// Refitted by the report on every complete trial (raw values).
    pub after_ego: Option<LooFit>,
    /// The study's own first fit (after the initial design), as stored: after the optimiser's
    /// output transform.
    pub recorded_first: Option<LooFit>,
    /// The study's last stored fit (the closing fit once the study is done).
    pub recorded_last: Option<LooFit>,
}

/// Wall time of one phase (or of the whole study when `phase` is `None`).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct PhaseTime {
    /// The phase; `None` for all trials.
    pub phase: Option<Phase>,
    /// Finished trials with both time stamps.
    pub trials: usize,
    /// Sum of their wall times, seconds.
    pub total_s: f64,
    /// Mean per trial.
    pub mean_s: f64,
    /// Median per trial.
    pub median_s: f64,
    /// Longest trial.
    pub max_s: f64,
    /// From the first start to the last finish, seconds.
    pub span_s: f64,
    /// Worker slots of the phase (from the study configuration).
    pub workers: Option<usize>,
    /// `total_s / (span_s · workers)`: the share of the slots' time spent in trials.
    pub efficiency: Option<f64>,
}

/// Which complete trials stopped before their budget of updates (each trainer trial reports its
/// budget with its result: `max_updates` in the trial protocol).
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub enum StoppedEarly {
    /// Known from the learning-curve lengths.
    Known {
        /// Complete trials whose curve is shorter than `max_updates`.
        stopped: usize,
        /// Complete trials.
        complete: usize,
        /// The largest budget the trials reported.
        max_updates: usize,
    },
    /// Not known, and why.
    Unknown(String),
}

/// The time analysis.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TimeAnalysis {
    /// Initial design, EGO, all.
    pub phases: Vec<PhaseTime>,
    /// Seconds spent fitting and proposing, summed over the asks.
    pub propose_s: f64,
    /// Asks (EGO batches).
    pub asks: usize,
    /// Share stopped early.
    pub stopped_early: StoppedEarly,
    /// Compute per phase and end state (every finished trial).
    pub compute: Vec<ComputeRow>,
}

/// The SVG plots, each a complete `<svg>` element.
#[derive(Debug, Clone, PartialEq)]
pub struct Plots {
    /// Optimisation history.
    pub history: String,
    /// Reward convergence.
    pub convergence: String,
    /// % of total SS.
    pub percent_ss: String,
    /// Ablation.
    pub ablation: String,
    /// Trial durations.
    pub durations: String,
}

impl Plots {
    /// `(file stem, title, svg)` of every plot, in report order.
    pub fn all(&self) -> [(&'static str, &'static str, &str); 5] {
        [
            ("history", "Optimisation history", &self.history),
            ("convergence", "Reward convergence", &self.convergence),
            ("percent_ss", "Share of the total sum of squares", &self.percent_ss),
            ("ablation", "Leave-one-out ablation", &self.ablation),
            ("durations", "Trial durations", &self.durations),
        ]
    }
}

/// The analysed study.
#[derive(Debug, Clone)]
pub struct Report {
    /// The study header.
    pub header: StudyHeader,
    /// The study file as stored, parsed.
    pub spec: StudySpec,
    /// Every trial, in number order.
    pub trials: Vec<TrialRecord>,
    /// Trials by state.
    pub counts: StateCounts,
    /// Parameter names.
    pub names: Vec<String>,
    /// Complete trials in number order with the best so far.
    pub history: Vec<HistoryPoint>,
    /// Pruned trials at the value they reached (`best_so_far` is the complete trials' best).
    pub pruned_history: Vec<HistoryPoint>,
    /// The best trial.
    pub best: Option<BestTrial>,
    /// The top-k complete trials, best first (trial numbers).
    pub top: Vec<u64>,
    /// Mean ± std of the learning curves per update, per phase.
    pub convergence: Vec<(Phase, Vec<ConvergencePoint>)>,
    /// GP leave-one-out R².
    pub loo: LooSummary,
    /// The sequential ANOVA, or why there is none yet.
    pub anova: Result<AnovaTable, String>,
    /// The ablation, or why there is none yet.
    pub ablation: Result<Ablation, String>,
    /// Time analysis.
    pub time: TimeAnalysis,
    /// Seed of the report's GP refits.
    pub gp_seed: u64,
    /// The plots.
    pub plots: Plots,
}

/// Stream of [`derive_seed`] the report's GP refits draw from (ASCII "REPORT").
const STREAM_REPORT: u64 = 0x5245_504f_5254;

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) }
}

fn complete_value(t: &TrialRecord) -> Option<f64> {
    match (t.state, t.value) {
        (TrialState::Complete, Some(v)) if v.is_finite() => Some(v),
        _ => None,
    }
}

fn duration(t: &TrialRecord) -> Option<f64> {
    match (t.state.is_finished(), t.started_at, t.finished_at) {
        (true, Some(s), Some(f)) if f >= s => Some(f - s),
        _ => None,
    }
}

fn convergence(trials: &[TrialRecord], phase: Phase) -> Vec<ConvergencePoint> {
    let curves: Vec<&Vec<f64>> = trials
        .iter()
        .filter(|t| t.phase == phase && complete_value(t).is_some() && !t.curve.is_empty())
        .map(|t| &t.curve)
        .collect();
    let len = curves.iter().map(|c| c.len()).max().unwrap_or(0);
    (0..len)
        .filter_map(|k| {
            let v: Vec<f64> = curves.iter().filter_map(|c| c.get(k).copied()).filter(|v| v.is_finite()).collect();
            if v.is_empty() {
                return None;
            }
            let n = v.len() as f64;
            let mean = v.iter().sum::<f64>() / n;
            let std =
                if v.len() > 1 { (v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1.0)).sqrt() } else { 0.0 };
            Some(ConvergencePoint { update: k + 1, trials: v.len(), mean, std })
        })
        .collect()
}

fn gp_loo(x: &[Vec<f64>], y: &[f64], config: &GpConfig) -> Option<LooFit> {
    if y.len() < 3 {
        return None;
    }
    match GaussianProcess::fit(x, y, config, None) {
        Ok(gp) => Some(LooFit { points: y.len(), loo_r2: gp.loo_r2() }),
        Err(e) => {
            log::warn!("report GP fit on {} points failed: {e}", y.len());
            None
        }
    }
}

fn stopped_early(done: &[&TrialRecord]) -> StoppedEarly {
    let budgets: Vec<u64> = done.iter().filter_map(|t| t.max_updates).collect();
    if done.is_empty() {
        return StoppedEarly::Unknown("no complete trial".into());
    }
    if budgets.len() < done.len() {
        return StoppedEarly::Unknown(format!(
            "unknown: {} of {} complete trials reported no update budget (a trainer reports one)",
            done.len() - budgets.len(),
            done.len()
        ));
    }
    StoppedEarly::Known {
        stopped: done.iter().filter(|t| t.max_updates.is_some_and(|m| (t.curve.len() as u64) < m)).count(),
        complete: done.len(),
        max_updates: budgets.iter().copied().max().unwrap_or(0) as usize,
    }
}

fn phase_time(trials: &[TrialRecord], phase: Option<Phase>, workers: Option<usize>) -> PhaseTime {
    let these: Vec<&TrialRecord> = trials.iter().filter(|t| phase.is_none_or(|p| t.phase == p)).collect();
    let mut d: Vec<f64> = these.iter().filter_map(|t| duration(t)).collect();
    let timed: Vec<&&TrialRecord> = these.iter().filter(|t| duration(t).is_some()).collect();
    let start = timed.iter().filter_map(|t| t.started_at).fold(f64::INFINITY, f64::min);
    let end = timed.iter().filter_map(|t| t.finished_at).fold(f64::NEG_INFINITY, f64::max);
    let span_s = if end >= start { end - start } else { 0.0 };
    let total_s: f64 = d.iter().sum();
    let n = d.len();
    let max_s = d.iter().copied().fold(0.0, f64::max);
    let efficiency = workers.filter(|_| span_s > 0.0).map(|w| total_s / (span_s * w as f64));
    PhaseTime {
        phase,
        trials: n,
        total_s,
        mean_s: if n > 0 { total_s / n as f64 } else { f64::NAN },
        median_s: median(&mut d),
        max_s,
        span_s,
        workers,
        efficiency,
    }
}

impl Report {
    /// Reads the study from `store` and analyses it.
    pub fn from_store<S: StudyStore + ?Sized>(store: &S, options: &ReportOptions) -> Result<Report, ReportError> {
        let header = store.header()?.ok_or(ReportError::NoStudy)?;
        let trials = store.trials()?;
        let fits = store.fits()?;
        let last_reported = last_reported_steps(store)?;
        Report::analyse(header, trials, &fits, &last_reported, options)
    }

    /// Analyses a study's header, trials, stored GP fits and the last step each trial reported
    /// an intermediate result at ([`last_reported_steps`]).
    pub fn analyse(
        header: StudyHeader,
        trials: Vec<TrialRecord>,
        fits: &[FitRecord],
        last_reported: &std::collections::BTreeMap<u64, u64>,
        options: &ReportOptions,
    ) -> Result<Report, ReportError> {
        let spec = StudySpec::from_toml(&header.config_toml).map_err(ReportError::Spec)?;
        let space = &header.space;
        let names: Vec<String> = space.parameters().iter().map(|p| p.name.clone()).collect();
        let dir = header.direction;
        let mut counts = StateCounts::default();
        for t in &trials {
            match t.state {
                TrialState::Queued => counts.queued += 1,
                TrialState::Running => counts.running += 1,
                TrialState::Complete => counts.complete += 1,
                TrialState::Failed => counts.failed += 1,
                TrialState::Pruned => counts.pruned += 1,
            }
        }
        let done: Vec<&TrialRecord> = trials.iter().filter(|t| complete_value(t).is_some()).collect();

        // History and best.
        let mut history = Vec::with_capacity(done.len());
        let mut best: Option<(f64, &TrialRecord)> = None;
        for t in &done {
            let v = complete_value(t).unwrap_or(f64::NAN);
            if best.is_none_or(|(b, _)| dir.better(v, b)) {
                best = Some((v, t));
            }
            let best_so_far = best.map_or(v, |b| b.0);
            history.push(HistoryPoint { number: t.number, phase: t.phase, value: v, best_so_far });
        }
        let pruned_history: Vec<HistoryPoint> = trials
            .iter()
            .filter(|t| t.state == TrialState::Pruned)
            .filter_map(|t| {
                let value = t.value.filter(|v| v.is_finite())?;
                Some(HistoryPoint { number: t.number, phase: t.phase, value, best_so_far: value })
            })
            .collect();
        let best = best.map(|(value, t)| BestTrial {
            number: t.number,
            phase: t.phase,
            value,
            seed: t.seed,
            params: space
                .parameters()
                .iter()
                .zip(&t.params)
                .zip(&t.unit)
                .map(|((p, &v), &u)| ParamPosition {
                    name: p.name.clone(),
                    value: v,
                    low: p.low,
                    high: p.high,
                    scale: format!("{:?}", p.scale).to_lowercase(),
                    position: u,
                })
                .collect(),
        });
        let mut ranked: Vec<(f64, u64)> =
            done.iter().map(|t| (dir.to_internal(complete_value(t).unwrap_or(0.0)), t.number)).collect();
        ranked.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let top: Vec<u64> = ranked.iter().take(options.top_k).map(|r| r.1).collect();

        let convergence: Vec<(Phase, Vec<ConvergencePoint>)> =
            [Phase::Initial, Phase::Ego].into_iter().map(|p| (p, convergence(&trials, p))).collect();
        // Pruned trials' curves, each cut where it stopped (drawn grey; not in the means).
        let pruned_curves: Vec<Vec<f64>> = trials
            .iter()
            .filter(|t| t.state == TrialState::Pruned && !t.curve.is_empty())
            .map(|t| t.curve.clone())
            .collect();

        // GP refits and the stored fits.
        let gp_seed = derive_seed(header.seed, STREAM_REPORT, 0);
        let gp_config = spec.optimizer.gp.check().map_err(ReportError::GpSettings)?.with_seed(gp_seed);
        let x_all: Vec<Vec<f64>> = done.iter().map(|t| t.unit.clone()).collect();
        let y_all: Vec<f64> = done.iter().map(|t| complete_value(t).unwrap_or(0.0)).collect();
        let initial: Vec<&&TrialRecord> = done.iter().filter(|t| t.phase == Phase::Initial).collect();
        let x_init: Vec<Vec<f64>> = initial.iter().map(|t| t.unit.clone()).collect();
        let y_init: Vec<f64> = initial.iter().map(|t| complete_value(t).unwrap_or(0.0)).collect();
        let any_ego = done.iter().any(|t| t.phase == Phase::Ego);
        let after_initial = gp_loo(&x_init, &y_init, &gp_config);
        let after_ego = if any_ego { gp_loo(&x_all, &y_all, &gp_config) } else { None };
        let as_loo = |f: &FitRecord| LooFit { points: f.fit.points, loo_r2: f.fit.loo_r2 };
        let loo = LooSummary {
            after_initial,
            after_ego,
            recorded_first: fits.first().map(as_loo),
            recorded_last: fits.last().filter(|_| fits.len() > 1).map(as_loo),
        };

        // ANOVA and ablation on the complete trials.
        let anova = anova::anova("value", &names, &x_all, &y_all).map_err(|e| e.to_string());
        let ablation = ablation::ablation(&names, &x_all, &y_all, options.gp_ablation.then_some(&gp_config))
            .map_err(|e| e.to_string());

        // Time.
        let (iw, w) = (Some(spec.initial_workers.unwrap_or(spec.workers)), Some(spec.workers));
        let initial_t = phase_time(&trials, Some(Phase::Initial), iw);
        let ego_t = phase_time(&trials, Some(Phase::Ego), w);
        let mut all_t = phase_time(&trials, None, None);
        let slot_time: Option<f64> = [&initial_t, &ego_t]
            .iter()
            .filter(|p| p.trials > 0)
            .map(|p| p.workers.map(|w| w as f64 * p.span_s))
            .sum::<Option<f64>>();
        all_t.efficiency = slot_time.filter(|s| *s > 0.0).map(|s| all_t.total_s / s);
        let mut batches: Vec<(u64, f64)> =
            trials.iter().filter_map(|t| Some((t.ask_batch?, t.propose_seconds.unwrap_or(0.0)))).collect();
        batches.dedup_by_key(|b| b.0);
        let stopped_early = stopped_early(&done);
        let mut compute = Vec::new();
        for phase in [Some(Phase::Initial), Some(Phase::Ego), None] {
            for (state, which) in [
                ("complete", Some(TrialState::Complete)),
                ("pruned", Some(TrialState::Pruned)),
                ("failed", Some(TrialState::Failed)),
                ("all", None),
            ] {
                let these: Vec<&TrialRecord> = trials
                    .iter()
                    .filter(|t| t.state.is_finished() && phase.is_none_or(|p| t.phase == p))
                    .filter(|t| which.is_none_or(|w| t.state == w))
                    .collect();
                if these.is_empty() && which.is_some() {
                    continue;
                }
                compute.push(ComputeRow {
                    phase,
                    state,
                    trials: these.len(),
                    updates: these.iter().map(|t| updates_spent(t, last_reported.get(&t.number).copied())).sum(),
                    trial_s: these.iter().filter_map(|t| duration(t)).sum(),
                });
            }
        }
        let time = TimeAnalysis {
            phases: vec![initial_t, ego_t, all_t],
            propose_s: batches.iter().map(|b| b.1).sum(),
            asks: batches.len(),
            stopped_early,
            compute,
        };

        // Plots.
        let objective = match dir {
            Direction::Minimize => "objective (minimised)",
            Direction::Maximize => "objective (maximised)",
        };
        let bars: Vec<DurationBar> = trials
            .iter()
            .filter_map(|t| Some(DurationBar { number: t.number, phase: t.phase, seconds: duration(t)? }))
            .collect();
        let percent_ss = match &anova {
            Ok(a) => plots::percent_ss_svg(&names, &a.percent_ss(), a.residual_percent_ss())?,
            Err(e) => plots::note_svg("percent_ss", "Share of the total sum of squares", e)?,
        };
        let ablation_plot = match &ablation {
            Ok(a) => plots::ablation_svg(
                &names,
                &a.rows.iter().map(|r| r.linear_r2_loss).collect::<Vec<_>>(),
                &a.rows.iter().map(|r| r.gp_loo_r2_loss).collect::<Vec<_>>(),
            )?,
            Err(e) => plots::note_svg("ablation", "Leave-one-out ablation", e)?,
        };
        let plots = Plots {
            history: plots::history_svg(&history, &pruned_history, objective)?,
            convergence: plots::convergence_svg(&convergence, &pruned_curves)?,
            percent_ss,
            ablation: ablation_plot,
            durations: plots::durations_svg(&bars)?,
        };
        Ok(Report {
            header,
            spec,
            trials,
            counts,
            names,
            history,
            pruned_history,
            best,
            top,
            convergence,
            loo,
            anova,
            ablation,
            time,
            gp_seed,
            plots,
        })
    }

    /// The trial with this number.
    pub fn trial(&self, number: u64) -> Option<&TrialRecord> {
        self.trials.iter().find(|t| t.number == number)
    }

    /// Writes `report.html`, `report.md`, one SVG per plot and the CSV exports into `dir`
    /// (created if needed); returns the files written.
    pub fn write(&self, dir: &Path) -> Result<Vec<PathBuf>, ReportError> {
        let io = |path: &Path| {
            let path = path.to_path_buf();
            move |source| ReportError::Io { path, source }
        };
        std::fs::create_dir_all(dir).map_err(io(dir))?;
        let mut files: Vec<(String, Vec<u8>)> = vec![
            ("report.html".into(), render::html(self).into_bytes()),
            ("report.md".into(), render::markdown(self).into_bytes()),
        ];
        for (stem, _, svg) in self.plots.all() {
            files.push((format!("{stem}.svg"), svg.as_bytes().to_vec()));
        }
        let mut trials_csv = Vec::new();
        crate::storage::write_csv(&mut trials_csv, &self.header.space, &self.trials)
            .map_err(io(&dir.join("trials.csv")))?;
        files.push(("trials.csv".into(), trials_csv));
        files.push(("curves.csv".into(), render::curves_csv(self).into_bytes()));
        files.push(("convergence.csv".into(), render::convergence_csv(self).into_bytes()));
        files.push(("anova.csv".into(), render::anova_csv(self).into_bytes()));
        files.push(("ablation.csv".into(), render::ablation_csv(self).into_bytes()));
        let mut written = Vec::with_capacity(files.len());
        for (name, bytes) in files {
            let path = dir.join(name);
            std::fs::write(&path, bytes).map_err(io(&path))?;
            written.push(path);
        }
        Ok(written)
    }
}
