//! What a store holds: the study header, trials (phase, state, point, result), GP fits, workers
//! and the coordinator, as the engine and the report see them; the backends map them to rows.

use crate::engine::{Direction, FitSummary};
use crate::space::SearchSpace;
use serde::{Deserialize, Serialize};

/// Which phase of the study a trial belongs to.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Phase {
    /// The Latin-hypercube initial design.
    Initial,
    /// Proposed by EGO.
    Ego,
}

/// A trial's state.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum TrialState {
    /// Created, not started (or requeued after a killed study).
    Queued,
    /// Its child process is running.
    Running,
    /// Finished with a value.
    Complete,
    /// Finished without a usable value (crash, NaN, timeout).
    Failed,
    /// Stopped by the study's pruner (issue #51) at [`TrialRecord::pruned_step`]: its value is
    /// the objective it had reached there, not a finished run's.
    Pruned,
}

impl Phase {
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            Phase::Initial => "initial",
            Phase::Ego => "ego",
        }
    }
}

impl TrialState {
    pub(crate) fn as_str(self) -> &'static str {
        match self {
            TrialState::Queued => "queued",
            TrialState::Running => "running",
            TrialState::Complete => "complete",
            TrialState::Failed => "failed",
            TrialState::Pruned => "pruned",
        }
    }

    /// Whether the trial has finished (complete, failed or pruned).
    pub fn is_finished(self) -> bool {
        matches!(self, TrialState::Complete | TrialState::Failed | TrialState::Pruned)
    }
}

pub(super) fn parse_phase(s: &str) -> Option<Phase> {
    match s {
        "initial" => Some(Phase::Initial),
        "ego" => Some(Phase::Ego),
        _ => None,
    }
}

pub(super) fn parse_state(s: &str) -> Option<TrialState> {
    match s {
        "queued" => Some(TrialState::Queued),
        "running" => Some(TrialState::Running),
        "complete" => Some(TrialState::Complete),
        "failed" => Some(TrialState::Failed),
        "pruned" => Some(TrialState::Pruned),
        _ => None,
    }
}

/// The study's identity, written once at creation.
#[derive(Debug, Clone, PartialEq)]
pub struct StudyHeader {
    /// Name.
    pub name: String,
    /// The study spec as TOML (defaults filled in), for the record.
    pub config_toml: String,
    /// The checked search space.
    pub space: SearchSpace,
    /// The study seed.
    pub seed: u64,
    /// Objective direction.
    pub direction: Direction,
    /// Unix time of creation, seconds.
    pub created_at: f64,
}

/// A trial to be created.
#[derive(Debug, Clone, PartialEq)]
pub struct NewTrial {
    /// Phase.
    pub phase: Phase,
    /// Snapped unit-cube point.
    pub unit: Vec<f64>,
    /// Decoded parameter values.
    pub params: Vec<f64>,
    /// The trial's seed.
    pub seed: u64,
    /// The ask it came from (EGO trials).
    pub ask_batch: Option<u64>,
    /// Seconds the proposal took (EGO trials).
    pub propose_seconds: Option<f64>,
    /// Unix time of creation.
    pub created_at: f64,
}

/// A stored trial.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct TrialRecord {
    /// Trial number (1-based, creation order).
    pub number: u64,
    /// Phase.
    pub phase: Phase,
    /// State.
    pub state: TrialState,
    /// Snapped unit-cube point.
    pub unit: Vec<f64>,
    /// Parameter values.
    pub params: Vec<f64>,
    /// Seed.
    pub seed: u64,
    /// Objective value (complete trials; a pruned trial: the value it had reached when stopped).
    pub value: Option<f64>,
    /// Learning curve as reported (a pruned trial: its intermediate values, in step order).
    pub curve: Vec<f64>,
    /// The step (resource) a pruned trial had reached when it was stopped.
    pub pruned_step: Option<u64>,
    /// The budget of updates the trial ran under, as its trainer reported it (the trial
    /// protocol's `max_updates`); `None` for objectives that report none.
    pub max_updates: Option<u64>,
    /// Why it failed.
    pub error: Option<String>,
    /// Times it was started.
    pub attempts: u32,
    /// Creation time (unix s).
    pub created_at: f64,
    /// Last start time.
    pub started_at: Option<f64>,
    /// Finish time.
    pub finished_at: Option<f64>,
    /// The ask it came from.
    pub ask_batch: Option<u64>,
    /// Seconds the proposal took.
    pub propose_seconds: Option<f64>,
    /// The worker that holds (running) or last held it; `None` for single-machine studies.
    pub worker: Option<String>,
}

/// A worker process taking part in a study.
#[derive(Debug, Clone, PartialEq)]
pub struct WorkerInfo {
    /// Unique id (fences its writes).
    pub worker_id: String,
    /// Host name.
    pub host: String,
    /// Process id on that host.
    pub pid: u32,
    /// Trials it runs at once.
    pub slots: usize,
}

/// Who coordinates the study (proposes trials, reclaims expired leases).
#[derive(Debug, Clone, PartialEq)]
pub struct CoordinatorRecord {
    /// The coordinating worker.
    pub worker_id: String,
    /// Since when (unix s, the store's clock).
    pub since: f64,
}

/// What [`StudyStore::reclaim_expired`](super::StudyStore::reclaim_expired) did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Reclaimed {
    /// Trials put back in the queue for another attempt.
    pub requeued: Vec<u64>,
    /// Trials failed because they reached the attempt cap.
    pub failed: Vec<u64>,
}

/// The reason stored with a trial failed by
/// [`StudyStore::reclaim_expired`](super::StudyStore::reclaim_expired).
pub fn lease_expired_reason(attempts: i64, worker: Option<&str>) -> String {
    format!("the lease of worker {} expired on attempt {attempts}, the cap: not retried", worker.unwrap_or("?"))
}

/// How a trial ended.
#[derive(Debug, Clone, PartialEq)]
pub enum TrialOutcome {
    /// With a value and a learning curve.
    Complete {
        /// Value.
        value: f64,
        /// Curve.
        curve: Vec<f64>,
        /// The update budget the trial reported, if any.
        max_updates: Option<u64>,
    },
    /// Without a usable value.
    Failed {
        /// The reason, as displayed.
        error: String,
    },
}

/// One stored intermediate result of a trial (the trial protocol's `{"step": …, "value": …}`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct IntermediateRecord {
    /// Trial number.
    pub trial: u64,
    /// Resource spent (PPO updates).
    pub step: u64,
    /// The objective at that step.
    pub value: f64,
    /// Unix time it was stored.
    pub at: f64,
}

/// A pruner's decision on one trial at one rung, taken once by the coordinator and kept, so a
/// resumed study never decides a rung twice ([`StudyStore::record_rung`](super::StudyStore::record_rung)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct RungDecision {
    /// Trial number.
    pub trial: u64,
    /// Rung index (ASHA: rung k sits at `min_resource · eta^k`; the median pruner records only
    /// its one decision, a prune, as rung 0).
    pub rung: u32,
    /// The step whose value was judged.
    pub step: u64,
    /// That value.
    pub value: f64,
    /// Promoted (runs on) or pruned (stopped).
    pub promoted: bool,
    /// Unix time of the decision.
    pub decided_at: f64,
}

/// A stored GP fit.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FitRecord {
    /// The ask it served.
    pub ask_batch: u64,
    /// Finished trials at the time.
    pub finished_trials: usize,
    /// The fit.
    pub fit: FitSummary,
    /// Unix time.
    pub created_at: f64,
}
