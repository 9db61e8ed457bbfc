//! The study: its file (TOML, the raw stage), the checked plan, presets, and the runner that
//! drives the ask/tell engine with trials in child processes on `workers` slots.
//!
//! Life of a study (see DESIGN §7): the maximin Latin-hypercube initial design is created and
//! stored as queued trials when the study file is first opened; the runner starts queued trials
//! on up to `initial_workers` slots; once every initial trial has finished, EGO proposes new
//! trials — in `batch` mode `q` at a time when all slots are free (the paper's qEI rounds), in
//! `async` mode one per free slot with the running trials as pending points — until the budget
//! is spent. A failed or NaN trial is recorded and the study goes on. Killing the runner loses
//! only the trials that were running: `run` requeues them and never repeats a finished one.
//!
//! Reproducibility: results are told to the optimiser in trial-number order — a finished trial
//! waits until every lower-numbered trial has finished — which is also the order a resumed study
//! replays them in. In `batch` mode every ask happens with all slots free, so on exactly the
//! trials before it: a study's trials (points and values, given a deterministic objective) are
//! the same for a given seed whatever `workers` is and whether or not it was killed and resumed,
//! as long as `q` is fixed (it defaults to `workers`, so set it to compare runs with different
//! `workers`). In `async` mode only the initial design and the trial seeds are reproducible: a
//! free slot asks at once, and which trials have finished by then (and which are pending) depends
//! on the order the children happen to finish in.
//!
//! Pruning (issue #51, [`crate::pruner`]): children's intermediate results are stored as they
//! arrive; with a pruner, the runner decides each rung of each running trial once (stored), stops
//! a pruned child (SIGTERM, then SIGKILL) and starts the next queued trial on its slot. Pruned
//! trials are told to the optimiser as failed (never proposed again) and, with `surrogate =
//! "extrapolate"`, seen by the GP at their extrapolated final value. With `pruner = "none"` the
//! trials and values are those of a study without pruners.
//!
//! ## Layout
//! `spec` — the study file ([`StudySpec`]) and its validation into a [`StudyPlan`]; `runner` —
//! creating or resuming a study in a store, its initial design and seeds, and [`run`].

mod runner;
mod spec;

pub use runner::{
    STREAM_ASK, STREAM_TRIAL, StudyError, StudyProgress, create_or_check, derive_seed, ego_trials, initial_design,
    load_prune_state, prepare, run, set_provisional, trial_input,
};
pub use spec::{BudgetSpec, Schedule, StudyPlan, StudySpec, StudySpecError};
