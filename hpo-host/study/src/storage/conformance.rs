//! The conformance suite every [`StudyStore`] must pass; each backend's tests call it, so the
//! SQLite and PostgreSQL stores are held to one behaviour (claims, fencing, leases, coordinator).

use super::*;
use crate::engine::{Direction, FitSummary};
use crate::space::SearchSpaceSpec;

fn header() -> StudyHeader {
    StudyHeader {
        name: "t".into(),
        config_toml: "x = 1".into(),
        space: SearchSpaceSpec::paper().check().expect("valid"),
        seed: 42,
        direction: Direction::Maximize,
        created_at: 1.0,
    }
}

fn trial(phase: Phase, k: f64) -> NewTrial {
    NewTrial {
        phase,
        unit: vec![k / 10.0; 6],
        params: vec![k; 6],
        seed: k as u64,
        ask_batch: None,
        propose_seconds: None,
        created_at: k,
    }
}

pub fn round_trips_header_trials_and_fits<S: StudyStore>(store: &mut S) {
    assert!(store.header().expect("reads").is_none());
    store.create(&header(), &[trial(Phase::Initial, 1.0), trial(Phase::Initial, 2.0)]).expect("creates");
    assert_eq!(store.header().expect("reads"), Some(header()));
    assert!(matches!(store.create(&header(), &[]), Err(StoreError::AlreadyCreated)));
    store.start_trial(1, 5.0).expect("starts");
    store
        .finish_trial(1, &TrialOutcome::Complete { value: 3.5, curve: vec![1.0, 3.5], max_updates: Some(300) }, 6.0)
        .expect("finishes");
    store.start_trial(2, 5.0).expect("starts");
    store.finish_trial(2, &TrialOutcome::Failed { error: "NaN".into() }, 7.0).expect("finishes");
    let fit = FitRecord {
        ask_batch: 1,
        finished_trials: 2,
        fit: FitSummary {
            points: 1,
            hyperparameters: crate::gp::GpHyperparameters { theta: vec![1.0; 6], nugget: 1e-3 },
            process_variance: 1.0,
            nlml: -3.0,
            loo_r2: 0.5,
            jitter: 0.0,
            fit_seconds: 0.1,
        },
        created_at: 8.0,
    };
    let mut t3 = trial(Phase::Ego, 3.0);
    t3.ask_batch = Some(1);
    assert_eq!(store.add_trials(&[t3], Some(&fit)).expect("adds"), vec![3]);
    let trials = store.trials().expect("reads");
    assert_eq!(trials.len(), 3);
    assert_eq!(
        (trials[0].state, trials[0].value, trials[0].curve.clone(), trials[0].max_updates),
        (TrialState::Complete, Some(3.5), vec![1.0, 3.5], Some(300))
    );
    assert_eq!((trials[1].state, trials[1].error.as_deref()), (TrialState::Failed, Some("NaN")));
    assert_eq!((trials[2].state, trials[2].phase, trials[2].ask_batch), (TrialState::Queued, Phase::Ego, Some(1)));
    assert_eq!(store.fits().expect("reads"), vec![fit]);
    assert!(matches!(store.start_trial(99, 1.0), Err(StoreError::NoSuchTrial { number: 99 })));
}

pub fn requeues_running_trials<S: StudyStore>(store: &mut S) {
    store.create(&header(), &[trial(Phase::Initial, 1.0), trial(Phase::Initial, 2.0)]).expect("creates");
    store.start_trial(1, 1.0).expect("starts");
    store.start_trial(2, 1.0).expect("starts");
    store
        .finish_trial(2, &TrialOutcome::Complete { value: 1.0, curve: vec![], max_updates: None }, 2.0)
        .expect("finishes");
    assert_eq!(store.requeue_running().expect("requeues"), 1);
    let t = store.trials().expect("reads");
    assert_eq!((t[0].state, t[0].attempts), (TrialState::Queued, 1));
    assert_eq!(t[1].state, TrialState::Complete);
}

fn outcome(v: f64) -> TrialOutcome {
    TrialOutcome::Complete { value: v, curve: vec![v], max_updates: None }
}

/// Claims hand each queued trial to one worker, in number order; results are fenced by
/// worker id; heartbeats renew only the trials the worker holds.
pub fn claims_are_exclusive_and_fenced<S: StudyStore>(store: &mut S) {
    store.create(&header(), &[trial(Phase::Initial, 1.0), trial(Phase::Initial, 2.0)]).expect("creates");
    let a = store.claim_next("a", 30.0).expect("claims").expect("a trial");
    assert_eq!((a.number, a.state, a.attempts, a.worker.as_deref()), (1, TrialState::Running, 1, Some("a")));
    let b = store.claim_next("b", 30.0).expect("claims").expect("a trial");
    assert_eq!(b.number, 2);
    assert!(store.claim_next("c", 30.0).expect("claims").is_none());
    assert_eq!(store.heartbeat("b", &[1, 2], 30.0).expect("beats"), vec![2]);
    assert!(!store.finish_claimed(1, "b", &outcome(9.0)).expect("fenced"), "b finished a's trial");
    assert!(store.finish_claimed(1, "a", &outcome(1.5)).expect("finishes"));
    assert!(!store.finish_claimed(1, "a", &outcome(2.5)).expect("fenced"), "finished twice");
    assert!(store.finish_claimed(2, "b", &TrialOutcome::Failed { error: "boom".into() }).expect("finishes"));
    let t = store.trials().expect("reads");
    assert_eq!((t[0].state, t[0].value, t[0].worker.as_deref()), (TrialState::Complete, Some(1.5), Some("a")));
    assert_eq!((t[1].state, t[1].error.as_deref()), (TrialState::Failed, Some("boom")));
    assert!(store.reclaim_expired(3).expect("reclaims") == Reclaimed::default());
}

/// An expired lease is requeued (and the old holder fenced off) until the attempt cap,
/// then the trial fails with the reason.
pub fn expired_leases_are_retried_up_to_the_cap<S: StudyStore>(store: &mut S) {
    store.create(&header(), &[trial(Phase::Initial, 1.0)]).expect("creates");
    assert_eq!(store.claim_next("a", 0.05).expect("claims").map(|t| t.number), Some(1));
    assert_eq!(store.reclaim_expired(2).expect("reclaims"), Reclaimed::default(), "reclaimed a live lease");
    std::thread::sleep(std::time::Duration::from_millis(120));
    assert_eq!(store.reclaim_expired(2).expect("reclaims").requeued, vec![1]);
    assert!(!store.finish_claimed(1, "a", &outcome(1.0)).expect("fenced"), "the expired holder wrote");
    assert_eq!(store.heartbeat("a", &[1], 30.0).expect("beats"), Vec::<u64>::new());
    let again = store.claim_next("b", 0.05).expect("claims").expect("requeued");
    assert_eq!((again.number, again.attempts, again.worker.as_deref()), (1, 2, Some("b")));
    std::thread::sleep(std::time::Duration::from_millis(120));
    assert_eq!(store.reclaim_expired(2).expect("reclaims").failed, vec![1]);
    let t = &store.trials().expect("reads")[0];
    assert_eq!((t.state, t.attempts), (TrialState::Failed, 2));
    assert!(t.error.as_deref().is_some_and(|e| e.contains("lease of worker b expired on attempt 2")), "{t:?}");
    assert!(store.claim_next("c", 1.0).expect("claims").is_none());
}

/// Two connections to one store: one coordinator at a time, handed over on release.
pub fn one_coordinator_at_a_time<S: StudyStore>(a: &mut S, b: &mut S) {
    assert!(a.try_coordinate("a", 30.0).expect("tries"));
    assert!(a.try_coordinate("a", 30.0).expect("tries"), "the holder keeps the role");
    assert!(!b.try_coordinate("b", 30.0).expect("tries"));
    assert_eq!(b.coordinator().expect("reads").map(|c| c.worker_id), Some("a".into()));
    a.release_coordinator("a").expect("releases");
    assert!(b.try_coordinate("b", 30.0).expect("tries"));
    assert!(!a.try_coordinate("a", 30.0).expect("tries"));
    assert_eq!(a.coordinator().expect("reads").map(|c| c.worker_id), Some("b".into()));
}

/// Live slots count the workers that beat recently and have not left.
pub fn live_slots_count_registered_workers<S: StudyStore>(store: &mut S) {
    let w = |id: &str, slots| WorkerInfo { worker_id: id.into(), host: "h".into(), pid: 1, slots };
    store.register_worker(&w("a", 2)).expect("registers");
    store.register_worker(&w("b", 3)).expect("registers");
    assert_eq!(store.live_slots(60.0).expect("counts"), 5);
    store.worker_left("a").expect("leaves");
    assert_eq!(store.live_slots(60.0).expect("counts"), 3);
    store.heartbeat("b", &[], 30.0).expect("beats");
    assert_eq!(store.live_slots(60.0).expect("counts"), 3);
}

/// Intermediate results are stored as they come, fenced like results; a rung is decided once,
/// and a prune marks the running trial pruned with its curve, step and value.
pub fn keeps_intermediate_results_and_decides_each_rung_once<S: StudyStore>(store: &mut S) {
    use crate::objective::Intermediate;
    let r = |step, value| Intermediate { step, value };
    let decision =
        |trial, rung, step, value, promoted| RungDecision { trial, rung, step, value, promoted, decided_at: 10.0 };
    store.create(&header(), &[trial(Phase::Initial, 1.0), trial(Phase::Initial, 2.0)]).expect("creates");
    assert!(!store.report_intermediate(1, None, &[r(1, 0.5)]).expect("fenced"), "stored for a queued trial");
    store.claim_next("a", 30.0).expect("claims");
    store.claim_next("b", 30.0).expect("claims");
    assert!(store.report_intermediate(1, Some("a"), &[r(1, 0.5), r(2, 0.7)]).expect("stores"));
    assert!(!store.report_intermediate(1, Some("b"), &[r(3, 9.0)]).expect("fenced"), "b wrote a's trial");
    assert!(store.report_intermediate(1, Some("a"), &[r(2, 0.8), r(3, 0.9)]).expect("stores"));
    assert!(store.report_intermediate(2, Some("b"), &[r(1, 0.1)]).expect("stores"));
    let got: Vec<(u64, u64, f64)> =
        store.intermediate().expect("reads").iter().map(|i| (i.trial, i.step, i.value)).collect();
    assert_eq!(got, vec![(1, 1, 0.5), (1, 2, 0.8), (1, 3, 0.9), (2, 1, 0.1)]);
    let last = store.intermediate().expect("reads").iter().map(|i| i.at).fold(f64::NEG_INFINITY, f64::max);
    assert!(store.intermediate_since(last).expect("reads").iter().all(|i| i.at >= last));
    assert!(!store.intermediate_since(last).expect("reads").is_empty());
    assert!(store.intermediate_since(last + 3600.0).expect("reads").is_empty());
    assert_eq!(store.intermediate_since(f64::NEG_INFINITY).expect("reads").len(), 4);
    assert!(store.record_rung(&decision(1, 0, 1, 0.5, true)).expect("records"));
    assert!(!store.record_rung(&decision(1, 0, 1, 0.5, false)).expect("records"), "rung 0 decided twice");
    assert!(store.record_rung(&decision(2, 0, 1, 0.1, false)).expect("records"));
    let t = store.trials().expect("reads");
    assert_eq!((t[0].state, t[0].pruned_step), (TrialState::Running, None));
    assert_eq!(
        (t[1].state, t[1].value, t[1].curve.clone(), t[1].pruned_step),
        (TrialState::Pruned, Some(0.1), vec![0.1], Some(1))
    );
    assert!(t[1].state.is_finished());
    // The pruned trial's worker is fenced off: no more results, no completion.
    assert!(!store.report_intermediate(2, Some("b"), &[r(2, 0.2)]).expect("fenced"));
    assert!(!store.finish_claimed(2, "b", &outcome(0.3)).expect("fenced"), "a pruned trial completed");
    assert_eq!(store.heartbeat("b", &[2], 30.0).expect("beats"), Vec::<u64>::new());
    // A prune of a trial that is no longer running records nothing.
    assert!(store.finish_claimed(1, "a", &outcome(1.0)).expect("finishes"));
    assert!(!store.record_rung(&decision(1, 1, 3, 0.9, false)).expect("records"));
    let rungs: Vec<(u64, u32, bool)> =
        store.rungs().expect("reads").iter().map(|d| (d.trial, d.rung, d.promoted)).collect();
    assert_eq!(rungs, vec![(1, 0, true), (2, 0, false)]);
    assert_eq!(store.trials().expect("reads")[0].state, TrialState::Complete);
}
