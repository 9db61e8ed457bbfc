//! Studies across machines (issue #8): the `worker` subcommand, `study --storage postgres://…`
//! and the claim benchmark. The logic is in `egodrive_study::worker` and `egodrive_study::storage`.

use anyhow::{Context, Result, bail};
use clap::Args;
use egodrive_study::storage::postgres::PostgresStore;
use egodrive_study::storage::{
    self, NewTrial, Phase, StorageUrl, StudyHeader, StudyStore, TrialOutcome, WorkerInfo, open_store,
};
use egodrive_study::study::StudyPlan;
use egodrive_study::worker::{self, WorkerSettings};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::{Duration, Instant};

/// How a worker runs (shared by `worker` and `study --storage postgres://…`).
#[derive(Args, Clone)]
pub struct WorkerFlags {
    /// Trials this worker runs at once (default: the study's `workers`).
    #[arg(long)]
    pub slots: Option<usize>,
    /// This worker's id (default: host-pid, plus the Slurm array or Kubernetes completion index).
    #[arg(long)]
    pub worker_id: Option<String>,
    /// Lease of a claimed trial in seconds: a trial without a heartbeat this long is reclaimed.
    #[arg(long, default_value_t = 60.0)]
    pub lease_s: f64,
    /// Heartbeat period in seconds (default: a third of the lease).
    #[arg(long)]
    pub heartbeat_s: Option<f64>,
    /// Starts per trial before a trial whose lease keeps expiring is failed.
    #[arg(long, default_value_t = 3)]
    pub max_attempts: u32,
    /// Seconds to wait for the study to be created by another process.
    #[arg(long, default_value_t = 120.0)]
    pub wait_s: f64,
}

/// `egodrive-hpo worker`.
#[derive(Args)]
pub struct WorkerArgs {
    /// The shared store: `postgres://user@host:5432/db` (password from PGPASSWORD or the URL;
    /// missing parts from PGHOST, PGPORT, PGUSER, PGDATABASE), or a SQLite file for several
    /// workers on one machine. Default: $EGODRIVE_STORAGE.
    #[arg(long)]
    pub storage: Option<String>,
    /// The study's name (its schema in PostgreSQL).
    #[arg(long)]
    pub study: String,
    /// The study file: lets this worker create the study if nobody has yet.
    #[arg(long)]
    pub config: Option<PathBuf>,
    #[command(flatten)]
    pub flags: WorkerFlags,
    /// No progress bar.
    #[arg(long)]
    pub quiet: bool,
}

/// `egodrive-hpo bench claims`.
#[derive(Args)]
pub struct ClaimsArgs {
    /// The PostgreSQL server (default: $EGODRIVE_STORAGE).
    #[arg(long)]
    pub storage: Option<String>,
    /// Concurrent workers to measure, comma-separated.
    #[arg(long, value_delimiter = ',', default_value = "1,4,16")]
    pub workers: Vec<usize>,
    /// Queued trials per measurement.
    #[arg(long, default_value_t = 4000)]
    pub trials: usize,
}

fn settings(flags: &WorkerFlags, default_slots: usize) -> Result<WorkerSettings> {
    if !(flags.lease_s.is_finite() && flags.lease_s > 0.0) {
        bail!("--lease-s must be > 0");
    }
    let id = flags.worker_id.clone().unwrap_or_else(worker::default_worker_id);
    let mut s = WorkerSettings::new(id, flags.slots.unwrap_or(default_slots));
    s.lease = Duration::from_secs_f64(flags.lease_s);
    let hb = flags.heartbeat_s.unwrap_or(flags.lease_s / 3.0);
    if !(hb.is_finite() && hb > 0.0 && hb < flags.lease_s) {
        bail!("--heartbeat-s must be > 0 and shorter than the lease");
    }
    s.heartbeat = Duration::from_secs_f64(hb);
    s.max_attempts = flags.max_attempts.max(1);
    s.wait_for_study = Duration::from_secs_f64(flags.wait_s.max(0.0));
    Ok(s)
}

/// Runs a worker on `url` until the study is done.
pub fn run_worker(
    url: &StorageUrl,
    name: &str,
    plan: Option<&StudyPlan>,
    flags: &WorkerFlags,
    quiet: bool,
) -> Result<ExitCode> {
    let s = settings(flags, plan.map(|p| p.workers).unwrap_or(1))?;
    let exe = std::env::current_exe().context("locating the egodrive-hpo executable")?;
    log::info!("{}: study {name:?} at {url}, {} slot(s), lease {:?}", s.worker_id, s.slots, s.lease);
    let bar = if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(0) };
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} done, {msg} [{elapsed_precise}]")?);
    let location = PathBuf::from(url.to_string());
    let open = || open_store(url, name);
    let summary = worker::run_worker(open, name, plan, &exe, &location, &s, |p| {
        bar.set_length(p.total as u64);
        bar.set_position(p.finished as u64);
        let best = p.best.map(|b| format!("{b:.6}")).unwrap_or_else(|| "-".into());
        bar.set_message(format!("{} running, {} failed, best {best}, phase {:?}", p.running, p.failed, p.phase));
    })
    .with_context(|| format!("worker {} on study {name:?} at {url}", s.worker_id))?;
    bar.finish_and_clear();
    let best = summary.progress.as_ref().and_then(|p| p.best).map(|b| b.to_string()).unwrap_or_else(|| "none".into());
    println!(
        "worker {} done: {} completed, {} failed, {} pruned, {} lost lease(s){}; study {name} best {best}; storage {url}",
        s.worker_id,
        summary.completed,
        summary.failed,
        summary.pruned,
        summary.lost,
        if summary.coordinated {
            format!(
                "; coordinated: {} proposed, {} reclaimed, {} rung decisions",
                summary.proposed, summary.reclaimed, summary.rung_decisions
            )
        } else {
            String::new()
        }
    );
    Ok(ExitCode::SUCCESS)
}

/// `egodrive-hpo worker`.
pub fn worker(a: WorkerArgs) -> Result<ExitCode> {
    let url =
        StorageUrl::from_arg_or_env(a.storage.as_deref()).context("give --storage URL or set EGODRIVE_STORAGE")?;
    let plan = match &a.config {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            let spec =
                egodrive_study::study::StudySpec::from_toml(&text).with_context(|| format!("in {}", path.display()))?;
            crate::presets::check_trainer_objective(&spec)?;
            let plan = spec.check()?;
            if plan.name != a.study {
                bail!("--study {:?} but {} names study {:?}", a.study, path.display(), plan.name);
            }
            Some(plan)
        }
        None => None,
    };
    run_worker(&url, &a.study, plan.as_ref(), &a.flags, a.quiet)
}

/// `egodrive-hpo bench claims`: claims per second with N concurrent workers, each on its own
/// connection, each claiming and finishing trials until the queue is empty.
pub fn bench_claims(a: ClaimsArgs) -> Result<ExitCode> {
    let url =
        StorageUrl::from_arg_or_env(a.storage.as_deref()).context("give --storage URL or set EGODRIVE_STORAGE")?;
    let StorageUrl::Postgres(u) = &url else { bail!("bench claims needs a postgres:// URL") };
    let space = egodrive_study::synthetic::SyntheticFunction::Branin.space().check()?;
    let mut results = Vec::new();
    for &n in &a.workers {
        let name = format!("bench_claims_{}_{n}", std::process::id());
        let mut store = PostgresStore::open(u, &name)?;
        let header = StudyHeader {
            name: name.clone(),
            config_toml: String::new(),
            space: space.clone(),
            seed: 0,
            direction: egodrive_study::engine::Direction::Minimize,
            created_at: 0.0,
        };
        let trials: Vec<NewTrial> = (0..a.trials)
            .map(|i| NewTrial {
                phase: Phase::Initial,
                unit: vec![0.5, 0.5],
                params: vec![2.5, 7.5],
                seed: i as u64,
                ask_batch: None,
                propose_seconds: None,
                created_at: 0.0,
            })
            .collect();
        store.create(&header, &trials)?;
        let barrier = std::sync::Arc::new(std::sync::Barrier::new(n + 1));
        let handles: Vec<_> = (0..n)
            .map(|w| {
                let u = u.clone();
                let name = name.clone();
                let barrier = std::sync::Arc::clone(&barrier);
                std::thread::spawn(move || -> Result<usize, storage::StoreError> {
                    let mut s = PostgresStore::open(&u, &name)?;
                    let id = format!("bench-{w}");
                    s.register_worker(&WorkerInfo { worker_id: id.clone(), host: "bench".into(), pid: 0, slots: 1 })?;
                    barrier.wait();
                    let mut claimed = 0;
                    while let Some(t) = s.claim_next(&id, 60.0)? {
                        let ok = s.finish_claimed(
                            t.number,
                            &id,
                            &TrialOutcome::Complete { value: 1.0, curve: vec![], max_updates: None },
                        )?;
                        assert!(ok, "fenced finish of a fresh claim failed");
                        claimed += 1;
                    }
                    Ok(claimed)
                })
            })
            .collect();
        barrier.wait();
        let t0 = Instant::now();
        let mut total = 0;
        for h in handles {
            total += h.join().map_err(|_| anyhow::anyhow!("a bench worker panicked"))??;
        }
        let secs = t0.elapsed().as_secs_f64();
        let done =
            store.trials()?.iter().filter(|t| t.state == storage::TrialState::Complete && t.attempts == 1).count();
        if total != a.trials || done != a.trials {
            bail!("{n} workers: {total} claims for {} trials, {done} complete once", a.trials);
        }
        store.drop_study()?;
        let rate = total as f64 / secs;
        eprintln!("{n:>3} worker(s): {total} claims in {secs:.2} s = {rate:.0} claims/s (claim + fenced finish)");
        results.push(serde_json::json!({"workers": n, "claims": total, "seconds": secs, "claims_per_s": rate}));
    }
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({ "storage": url.to_string(), "results": results }))?
    );
    Ok(ExitCode::SUCCESS)
}
