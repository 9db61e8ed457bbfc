//! Pruners: stopping hopeless trials on their intermediate results (issue #51), and how the
//! surrogate reads the trials they stop.
//!
//! A trial reports its objective as it goes (the trial protocol's `{"step": …, "value": …}`
//! lines, [`crate::objective`]); a pruner judges those values against the other trials' at the
//! same step and may stop it. Three settings, `[pruner] kind = …` in a study file:
//!
//! - `none` (default): no trial is stopped; the study is exactly what it was before pruners.
//! - `median`: after `startup_trials` complete trials, a running trial whose value at a step
//!   (from `warmup_steps` on) is worse than the median of the complete trials' values at that
//!   step is stopped (Optuna's `MedianPruner`).
//! - `asha`: asynchronous successive halving (Li et al. 2020, "A system for massively parallel
//!   hyperparameter tuning"; the stopping form Optuna's `SuccessiveHalvingPruner` and Ray Tune's
//!   ASHA use). Rungs sit at `min_resource · eta^k` steps, below `max_resource` when set. When a
//!   trial reaches rung k it is ranked against every trial that reached rung k so far (itself
//!   included, whatever their state): it runs on if it is among the best
//!   `max(1, ⌊n / eta⌋)` of those `n`, else it is stopped. A decision never waits for a rung
//!   to fill, so no slot idles, and each (trial, rung) is decided once and stored
//!   ([`RungDecision`]): a resumed study keeps its rungs, and a retried trial passes a rung it
//!   was promoted at.
//!
//! ## The surrogate and pruned trials
//! A pruned trial's value is the objective it had reached at its last rung, not a finished run's:
//! told to the GP as it is, it would read every stopped trial as worse than it is (they are
//! judged early) and every slow starter as hopeless. With `surrogate = "extrapolate"` (default)
//! the GP sees a pruned trial at the value the complete trials suggest it would have finished
//! at: its value at the step it reached plus the median gain the complete trials made from that
//! step to their end ([`extrapolate_pruned`]), a learning-curve extrapolation fitted on the
//! study's own curves. The point is never proposed again. With `surrogate = "ignore"` the GP
//! does not see pruned trials at all (as failed ones); `bench pruning` measures both (see
//! `docs/pruning.md`). Until one complete trial has reached a pruned trial's step, that trial is
//! ignored; while fewer than two trials are complete, pruned trials without a stand-in enter at
//! the value they reached ([`stand_ins`]), so the GP has its two points.

use crate::engine::Direction;
use crate::storage::{RungDecision, TrialRecord, TrialState};
use serde::{Deserialize, Serialize};
use std::collections::{BTreeMap, BTreeSet};

/// How the GP reads pruned trials.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum PrunedSurrogate {
    /// At their value carried to the end by the complete trials' median gain (default).
    #[default]
    Extrapolate,
    /// Not at all (like failed trials: never proposed again, not in the GP).
    Ignore,
}

/// The `[pruner]` table of a study file (unchecked).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "kebab-case", deny_unknown_fields)]
pub enum PrunerSpec {
    /// No pruning (default).
    #[default]
    None,
    /// Stop a trial worse than the complete trials' median at the same step.
    Median {
        /// Complete trials needed before any trial is stopped (default 5).
        #[serde(default = "default_startup")]
        startup_trials: usize,
        /// Steps before which no trial is stopped (default 1: from the first report on).
        #[serde(default = "default_warmup")]
        warmup_steps: u64,
        /// How the GP reads pruned trials (default `extrapolate`).
        #[serde(default)]
        surrogate: PrunedSurrogate,
    },
    /// Asynchronous successive halving.
    Asha {
        /// Reduction factor η: the best 1/η of a rung run on (default 3, at least 2).
        #[serde(default = "default_eta")]
        eta: u64,
        /// Steps of the first rung (default 1, at least 1).
        #[serde(default = "default_min_resource")]
        min_resource: u64,
        /// No rung at or past this many steps (default: none, rungs up to the trial's end; set
        /// it to the trials' budget, e.g. the PPO `max_updates`, for the textbook rungs).
        #[serde(default)]
        max_resource: Option<u64>,
        /// How the GP reads pruned trials (default `extrapolate`).
        #[serde(default)]
        surrogate: PrunedSurrogate,
    },
}

fn default_startup() -> usize {
    5
}
fn default_warmup() -> u64 {
    1
}
fn default_eta() -> u64 {
    3
}
fn default_min_resource() -> u64 {
    1
}

impl PrunerSpec {
    /// Whether this is `none` (the study file then leaves `[pruner]` out when re-serialised).
    pub fn is_none(&self) -> bool {
        matches!(self, PrunerSpec::None)
    }

    /// Validates the settings.
    pub fn check(&self) -> Result<Pruner, PrunerError> {
        match *self {
            PrunerSpec::None => Ok(Pruner::None),
            PrunerSpec::Median { startup_trials, warmup_steps, surrogate } => {
                Ok(Pruner::Median { startup_trials, warmup_steps, surrogate })
            }
            PrunerSpec::Asha { eta, min_resource, max_resource, surrogate } => {
                if eta < 2 {
                    return Err(PrunerError::Eta { eta });
                }
                if min_resource < 1 {
                    return Err(PrunerError::MinResource);
                }
                if let Some(max) = max_resource
                    && max <= min_resource
                {
                    return Err(PrunerError::MaxResource { min: min_resource, max });
                }
                Ok(Pruner::Asha { eta, min_resource, max_resource, surrogate })
            }
        }
    }
}

/// Why a `[pruner]` table was rejected.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum PrunerError {
    /// η below 2 halves nothing.
    #[error("pruner.eta must be at least 2, got {eta}")]
    Eta {
        /// The value.
        eta: u64,
    },
    /// The first rung must be at step 1 or later.
    #[error("pruner.min_resource must be at least 1")]
    MinResource,
    /// No rung would fit below the maximum.
    #[error("pruner.max_resource ({max}) must exceed pruner.min_resource ({min})")]
    MaxResource {
        /// Minimum.
        min: u64,
        /// Maximum.
        max: u64,
    },
}

/// A checked pruner.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Pruner {
    /// No pruning.
    None,
    /// Median of complete trials.
    Median {
        /// Complete trials before any prune.
        startup_trials: usize,
        /// First step that may be pruned.
        warmup_steps: u64,
        /// The surrogate's reading of pruned trials.
        surrogate: PrunedSurrogate,
    },
    /// Asynchronous successive halving.
    Asha {
        /// η.
        eta: u64,
        /// First rung's step.
        min_resource: u64,
        /// No rung at or past this.
        max_resource: Option<u64>,
        /// The surrogate's reading of pruned trials.
        surrogate: PrunedSurrogate,
    },
}

/// What the pruner knows: every trial, their intermediate results and the decisions taken.
#[derive(Debug, Clone, Default)]
pub struct PruneState {
    /// Intermediate results by trial, then step.
    pub reports: BTreeMap<u64, BTreeMap<u64, f64>>,
    /// The (trial, rung) pairs decided.
    pub decided: BTreeSet<(u64, u32)>,
}

impl PruneState {
    /// Records intermediate results of `trial`.
    pub fn report(&mut self, trial: u64, step: u64, value: f64) {
        self.reports.entry(trial).or_default().insert(step, value);
    }

    /// The value of `trial` at the first step it reported at or after `step`.
    pub fn value_at(&self, trial: u64, step: u64) -> Option<(u64, f64)> {
        self.reports.get(&trial)?.range(step..).next().map(|(&s, &v)| (s, v))
    }
}

impl Pruner {
    /// Whether any trial can be stopped.
    pub fn is_active(&self) -> bool {
        !matches!(self, Pruner::None)
    }

    /// How the GP reads pruned trials (`None`: there are none).
    pub fn surrogate(&self) -> Option<PrunedSurrogate> {
        match *self {
            Pruner::None => None,
            Pruner::Median { surrogate, .. } | Pruner::Asha { surrogate, .. } => Some(surrogate),
        }
    }

    /// The step of ASHA rung `k` (`None` past `max_resource`, or for other pruners).
    pub fn rung_step(&self, k: u32) -> Option<u64> {
        let Pruner::Asha { eta, min_resource, max_resource, .. } = *self else { return None };
        let step = eta.checked_pow(k).and_then(|p| p.checked_mul(min_resource))?;
        match max_resource {
            Some(max) if step >= max => None,
            _ => Some(step),
        }
    }

    /// The decisions due now for the running trials (`running`, in number order): each is to be
    /// stored with [`StudyStore::record_rung`](crate::storage::StudyStore::record_rung) and, if a
    /// prune, the trial stopped. At most one prune per trial; `at` stamps them.
    pub fn decide(
        &self,
        trials: &[TrialRecord],
        state: &PruneState,
        direction: Direction,
        at: f64,
    ) -> Vec<RungDecision> {
        let mut out = Vec::new();
        let running = trials.iter().filter(|t| t.state == TrialState::Running);
        match *self {
            Pruner::None => {}
            Pruner::Asha { eta, .. } => {
                for t in running {
                    let Some(last) = state.reports.get(&t.number).and_then(|r| r.keys().next_back().copied()) else {
                        continue;
                    };
                    for k in 0.. {
                        let Some(rung_step) = self.rung_step(k) else { break };
                        if rung_step > last {
                            break;
                        }
                        if state.decided.contains(&(t.number, k)) {
                            continue;
                        }
                        let Some((step, value)) = state.value_at(t.number, rung_step) else { break };
                        // Every trial that reached the rung, in any state, itself included.
                        let mut peers: Vec<f64> = state
                            .reports
                            .keys()
                            .filter_map(|&n| state.value_at(n, rung_step).map(|(_, v)| direction.to_internal(v)))
                            .collect();
                        peers.sort_by(f64::total_cmp);
                        let keep = (peers.len() as u64 / eta).max(1) as usize;
                        let promoted = direction.to_internal(value) <= peers[keep - 1];
                        out.push(RungDecision { trial: t.number, rung: k, step, value, promoted, decided_at: at });
                        if !promoted {
                            break;
                        }
                    }
                }
            }
            Pruner::Median { startup_trials, warmup_steps, .. } => {
                let complete: Vec<u64> =
                    trials.iter().filter(|t| t.state == TrialState::Complete).map(|t| t.number).collect();
                if complete.len() < startup_trials {
                    return out;
                }
                for t in running {
                    if state.decided.contains(&(t.number, 0)) {
                        continue;
                    }
                    let Some((&step, &value)) = state.reports.get(&t.number).and_then(|r| r.iter().next_back()) else {
                        continue;
                    };
                    if step < warmup_steps {
                        continue;
                    }
                    let mut at_step: Vec<f64> = complete
                        .iter()
                        .filter_map(|&n| state.value_at(n, step).map(|(_, v)| direction.to_internal(v)))
                        .collect();
                    if at_step.is_empty() {
                        continue;
                    }
                    at_step.sort_by(f64::total_cmp);
                    let median = median(&at_step);
                    if direction.to_internal(value) > median {
                        out.push(RungDecision {
                            trial: t.number,
                            rung: 0,
                            step,
                            value,
                            promoted: false,
                            decided_at: at,
                        });
                    }
                }
            }
        }
        out
    }
}

/// The median of a sorted, non-empty slice (the mean of the middle two for an even length).
fn median(sorted: &[f64]) -> f64 {
    let n = sorted.len();
    if n % 2 == 1 { sorted[n / 2] } else { 0.5 * (sorted[n / 2 - 1] + sorted[n / 2]) }
}

/// The stand-in values the GP reads for pruned trials, (trial number, value) in number order:
/// [`extrapolate_pruned`] under `extrapolate`, none under `ignore`. While fewer than two trials
/// are complete (the GP needs two points), every pruned trial without a stand-in enters at the
/// value it reached, so a study whose first trials were mostly pruned can still ask.
pub fn stand_ins(surrogate: PrunedSurrogate, trials: &[TrialRecord], state: &PruneState) -> Vec<(u64, f64)> {
    let mut out = match surrogate {
        PrunedSurrogate::Extrapolate => extrapolate_pruned(trials, state),
        PrunedSurrogate::Ignore => Vec::new(),
    };
    let complete = trials.iter().filter(|t| t.state == TrialState::Complete && t.value.is_some()).count();
    if complete + out.len() < 2 {
        let have: BTreeSet<u64> = out.iter().map(|o| o.0).collect();
        out.extend(
            trials
                .iter()
                .filter(|t| t.state == TrialState::Pruned && !have.contains(&t.number))
                .filter_map(|t| Some((t.number, t.value?))),
        );
        out.sort_by_key(|o| o.0);
    }
    out
}

/// The values the GP reads for pruned trials under `surrogate = "extrapolate"`: each pruned
/// trial's value at the step it reached plus the median, over complete trials that reported at
/// or after that step, of (final value − value there). Pruned trials no complete trial reached
/// are left out. Returns (trial number, value), in number order.
pub fn extrapolate_pruned(trials: &[TrialRecord], state: &PruneState) -> Vec<(u64, f64)> {
    let complete: Vec<(u64, f64)> = trials
        .iter()
        .filter(|t| t.state == TrialState::Complete)
        .filter_map(|t| t.value.map(|v| (t.number, v)))
        .collect();
    trials
        .iter()
        .filter(|t| t.state == TrialState::Pruned)
        .filter_map(|t| {
            let (step, value) = (t.pruned_step?, t.value?);
            let mut gains: Vec<f64> =
                complete.iter().filter_map(|&(n, fin)| state.value_at(n, step).map(|(_, v)| fin - v)).collect();
            if gains.is_empty() {
                return None;
            }
            gains.sort_by(f64::total_cmp);
            Some((t.number, value + median(&gains)))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::storage::Phase;

    fn trial(number: u64, state: TrialState, value: Option<f64>) -> TrialRecord {
        TrialRecord {
            number,
            phase: Phase::Initial,
            state,
            unit: vec![0.5],
            params: vec![0.5],
            seed: number,
            value,
            curve: Vec::new(),
            pruned_step: None,
            max_updates: None,
            error: None,
            attempts: 1,
            created_at: 0.0,
            started_at: None,
            finished_at: None,
            ask_batch: None,
            propose_seconds: None,
            worker: None,
        }
    }

    fn asha(eta: u64, min_resource: u64, max_resource: Option<u64>) -> Pruner {
        PrunerSpec::Asha { eta, min_resource, max_resource, surrogate: PrunedSurrogate::Extrapolate }
            .check()
            .expect("valid")
    }

    #[test]
    fn asha_rungs_sit_at_min_resource_times_powers_of_eta() {
        let p = asha(3, 2, Some(50));
        let rungs: Vec<u64> = (0..10).map_while(|k| p.rung_step(k)).collect();
        assert_eq!(rungs, vec![2, 6, 18]);
        assert_eq!(asha(2, 1, None).rung_step(4), Some(16));
        assert!(matches!(
            PrunerSpec::Asha { eta: 1, min_resource: 1, max_resource: None, surrogate: PrunedSurrogate::Ignore }
                .check(),
            Err(PrunerError::Eta { eta: 1 })
        ));
        assert!(matches!(
            PrunerSpec::Asha { eta: 3, min_resource: 5, max_resource: Some(5), surrogate: PrunedSurrogate::Ignore }
                .check(),
            Err(PrunerError::MaxResource { min: 5, max: 5 })
        ));
    }

    /// Maximising: at rung 0 (step 1) three trials reached before; the newcomer is promoted
    /// only if it is in the best ⌊4/2⌋ = 2 of the 4.
    #[test]
    fn asha_promotes_the_best_fraction_of_a_rung_and_stops_the_rest() {
        let p = asha(2, 1, None);
        let mut state = PruneState::default();
        for (n, v) in [(1, 5.0), (2, 3.0), (3, 1.0)] {
            state.report(n, 1, v);
            state.decided.insert((n, 0));
        }
        let trials = |v: f64, s: &mut PruneState| {
            s.report(4, 1, v);
            let ts = vec![
                trial(1, TrialState::Complete, Some(9.0)),
                trial(2, TrialState::Running, None),
                trial(3, TrialState::Pruned, Some(1.0)),
                trial(4, TrialState::Running, None),
            ];
            p.decide(&ts, s, Direction::Maximize, 7.0)
        };
        let d = trials(4.0, &mut state.clone());
        assert_eq!(d.len(), 1);
        assert_eq!((d[0].trial, d[0].rung, d[0].step, d[0].promoted), (4, 0, 1, true));
        let d = trials(2.0, &mut state.clone());
        assert_eq!((d[0].trial, d[0].promoted), (4, false));
        // The first trial at a rung is always promoted; a decided rung is never decided again.
        let mut alone = PruneState::default();
        alone.report(1, 1, -100.0);
        let d = p.decide(&[trial(1, TrialState::Running, None)], &alone, Direction::Maximize, 0.0);
        assert!(d.len() == 1 && d[0].promoted);
        alone.decided.insert((1, 0));
        assert!(p.decide(&[trial(1, TrialState::Running, None)], &alone, Direction::Maximize, 0.0).is_empty());
    }

    #[test]
    fn the_median_pruner_waits_for_its_startup_trials() {
        let p = PrunerSpec::Median { startup_trials: 2, warmup_steps: 2, surrogate: PrunedSurrogate::Extrapolate }
            .check()
            .expect("valid");
        let mut state = PruneState::default();
        for (n, v) in [(1, 1.0), (2, 2.0)] {
            state.report(n, 1, v);
            state.report(n, 2, v);
        }
        state.report(3, 1, 5.0);
        let one = [trial(1, TrialState::Complete, Some(1.0)), trial(3, TrialState::Running, None)];
        assert!(p.decide(&one, &state, Direction::Minimize, 0.0).is_empty(), "one complete trial is not enough");
        let two = [
            trial(1, TrialState::Complete, Some(1.0)),
            trial(2, TrialState::Complete, Some(2.0)),
            trial(3, TrialState::Running, None),
        ];
        assert!(p.decide(&two, &state, Direction::Minimize, 0.0).is_empty(), "step 1 is in the warm-up");
        state.report(3, 2, 5.0);
        let d = p.decide(&two, &state, Direction::Minimize, 0.0);
        assert_eq!((d.len(), d[0].trial, d[0].step, d[0].promoted), (1, 3, 2, false));
    }

    #[test]
    fn a_pruned_trial_is_carried_to_the_end_by_the_median_gain_of_complete_trials() {
        let mut state = PruneState::default();
        // Complete trials gained 4 and 6 from step 2 to their end; the pruned one stopped at 2.
        for (n, at2, fin) in [(1, 1.0, 5.0), (2, 2.0, 8.0)] {
            state.report(n, 2, at2);
            state.report(n, 9, fin);
        }
        let mut pruned = trial(3, TrialState::Pruned, Some(0.5));
        pruned.pruned_step = Some(2);
        let mut early = trial(4, TrialState::Pruned, Some(0.1));
        early.pruned_step = Some(20); // no complete trial reached step 20
        let ts =
            vec![trial(1, TrialState::Complete, Some(5.0)), trial(2, TrialState::Complete, Some(8.0)), pruned, early];
        assert_eq!(extrapolate_pruned(&ts, &state), vec![(3, 5.5)]);
    }
}
