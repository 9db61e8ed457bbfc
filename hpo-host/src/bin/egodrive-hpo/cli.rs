//! Argument parsing and the subcommands' wiring; the logic lives in the library.

use anyhow::{Context, Result, bail};
use clap::{Args, Parser, Subcommand};
use egodrive_study::bench::{self, BenchObjective, BenchSettings};
use egodrive_study::engine::OptimizerSettings;
use egodrive_study::objective::{CommandObjective, TrialInput, TrialOutput};
use egodrive_study::proposal::{BatchStrategy, Lie};
use egodrive_study::space::SearchSpaceSpec;
use egodrive_study::storage::{self, SqliteStore, StorageUrl, StudyStore};
use egodrive_study::study::{self, StudySpec};

use crate::presets::{StudyPreset, check_trainer_objective};
use egodrive_study::synthetic::{SyntheticFunction, SyntheticObjective};
use std::io::{Read, Write};
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::time::Duration;

#[derive(Parser)]
#[command(name = "egodrive-hpo", version, about = "EGO hyperparameter study for egodrive")]
struct Cli {
    #[command(subcommand)]
    command: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// Optimiser benchmarks (JSON on stdout).
    #[command(subcommand)]
    Bench(BenchCmd),
    /// Run (or resume) a study: initial design, then EGO, trials in child processes.
    ///
    /// `q` (the EGO batch size) defaults to `workers`. With `schedule = "batch"` a study is
    /// reproducible by its seed: the same trials (points, and values of a deterministic
    /// objective) for any `workers` at a fixed `q`, and after a kill and resume, because results
    /// are told to the optimiser in trial-number order and every ask waits for all slots to be
    /// free. With `schedule = "async"` only the initial design and trial seeds are: a free slot
    /// asks at once, on whichever trials happen to have finished by then.
    #[command(verbatim_doc_comment)]
    Study(StudyArgs),
    /// Join a study in a shared store (PostgreSQL) as one of many workers, on any machine.
    Worker(crate::cluster::WorkerArgs),
    /// List a study's trials (table or CSV).
    Trials(TrialsArgs),
    /// Write a study's report (HTML, Markdown, SVG, CSV); works while the study runs.
    Report(ReportArgs),
    /// Evaluate a synthetic function on the trial JSON read from stdin (a study's trial child).
    EvalSynthetic(EvalSyntheticArgs),
    /// Train a PPO policy: metrics CSV, best/final policy, learning curve in --out.
    Train(TrainArgs),
    /// Evaluate a trained policy (deterministic) on held-out seeds (JSON on stdout).
    Eval(crate::policy::EvalArgs),
    /// Record in a weight file the runtime settings its policy was trained with (a config's
    /// trajectory scaling and frame, safety limits and camera), for files written without.
    Stamp(crate::policy::StampArgs),
}

#[derive(Args)]
struct TrainArgs {
    /// The training config (TOML: every hyperparameter, sim and reward setting, seed).
    #[arg(long, conflicts_with = "preset")]
    config: Option<PathBuf>,
    /// A named config instead of a file: quick (DAgger, then PPO), quick-ppo (PPO alone), quick-trial, paper.
    #[arg(long)]
    preset: Option<String>,
    /// Output folder (default: runs/train, or runs/trial-N with --trial).
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override the number of updates.
    #[arg(long)]
    updates: Option<usize>,
    /// Continue the run in --out from its last checkpoint (same config), if it has one.
    #[arg(long)]
    resume: bool,
    /// Start from this policy (weight file of the same network shape) instead of random
    /// weights: fine-tuning. Recorded as `init_policy` in the run's config.toml.
    #[arg(long)]
    init_policy: Option<PathBuf>,
    /// Run as a study trial: read the trial JSON from stdin, apply its hyperparameters and
    /// seed, and print the objective JSON as the last stdout line.
    #[arg(long)]
    trial: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Where experience comes from: this process (in-process) or `egodrive-sim serve` and
    /// `egodrive-node` over iceoryx2 (ipc; bit-identical metrics for the same seed).
    #[arg(long, value_enum, default_value_t = Transport::InProcess)]
    transport: Transport,
    /// iceoryx2 domain of `--transport ipc`.
    #[arg(long, default_value = "train")]
    domain: String,
    /// With `--transport ipc`: attach to a simulator and node already serving the domain
    /// instead of starting them.
    #[arg(long)]
    attach: bool,
}

/// Where a training run's experience comes from.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
enum Transport {
    /// Simulator and runtime in this process.
    InProcess,
    /// Simulator and runtime node as processes, over iceoryx2 shared memory.
    Ipc,
}

#[derive(Args)]
struct StudyArgs {
    /// The study file (TOML).
    #[arg(long, conflicts_with = "preset")]
    config: Option<PathBuf>,
    /// A named study instead of a file.
    #[arg(long, value_enum)]
    preset: Option<StudyPreset>,
    /// The study's SQLite file (default: <name>.sqlite next to the study file, or in the current
    /// directory), or a shared store `postgres://user@host/db` (password from PGPASSWORD or the
    /// URL): then this process creates or attaches to the study and runs as one of its workers.
    /// Default: $EGODRIVE_STORAGE if set. Overrides nothing in the study file (which names no
    /// storage); with --seed N and no --storage the default file is <name>-seed<N>.sqlite.
    #[arg(long)]
    storage: Option<String>,
    /// Run the study with this seed instead of the file's `seed` (one file, many seeds).
    #[arg(long)]
    seed: Option<u64>,
    /// With a shared store: create (or check) the study and exit; workers run it.
    #[arg(long)]
    create_only: bool,
    /// Replace the study's `[pruner]` (docs/pruning.md): none, median or asha; a preset's own
    /// ASHA settings for a preset (quick: rungs at 3 and 9 of its 15 updates), else the defaults,
    /// changed by --eta, --min-resource and --max-resource. The default storage file is then
    /// `<name>-<pruner>.sqlite` (with --seed N: `<name>-<pruner>-seed<N>.sqlite`).
    #[arg(long, value_enum)]
    pruner: Option<PrunerArg>,
    /// With --pruner asha: the reduction factor η.
    #[arg(long, requires = "pruner")]
    eta: Option<u64>,
    /// With --pruner asha: the first rung's step.
    #[arg(long, requires = "pruner")]
    min_resource: Option<u64>,
    /// With --pruner asha: no rung at or past this step.
    #[arg(long, requires = "pruner")]
    max_resource: Option<u64>,
    #[command(flatten)]
    worker: crate::cluster::WorkerFlags,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Where a finished SQLite study writes its report (as `egodrive-hpo report`; default
    /// `<name>-report` next to the study's file).
    #[arg(long)]
    report: Option<PathBuf>,
    /// Do not write the report when the study finishes.
    #[arg(long, conflicts_with = "report")]
    no_report: bool,
}

/// The pruner named on the command line.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum PrunerArg {
    /// No pruning.
    None,
    /// The median of complete trials at the same step.
    Median,
    /// Asynchronous successive halving.
    Asha,
}

#[derive(Args)]
struct TrialsArgs {
    /// The study's SQLite file, or a `postgres://` URL (with --name).
    #[arg(long)]
    study: String,
    /// The study's name in a PostgreSQL store.
    #[arg(long)]
    name: Option<String>,
    /// Write CSV instead of a table.
    #[arg(long)]
    csv: bool,
    /// Write to this file instead of stdout.
    #[arg(long)]
    output: Option<PathBuf>,
}

#[derive(Args)]
struct ReportArgs {
    /// The study's SQLite file, or a `postgres://` URL (with --name).
    #[arg(long)]
    study: String,
    /// The study's name in a PostgreSQL store.
    #[arg(long)]
    name: Option<String>,
    /// Output folder: report.html, report.md, the plots as SVG, and CSV exports.
    #[arg(long)]
    out: PathBuf,
    /// Rows of the top-trials table.
    #[arg(long, default_value_t = 10)]
    top_k: usize,
    /// Skip the GP part of the ablation (one GP refit per input).
    #[arg(long)]
    no_gp_ablation: bool,
}

#[derive(Subcommand)]
enum BenchCmd {
    /// Repeated seeded EGO runs on a synthetic or command objective.
    Optimizer(OptimizerArgs),
    /// One cold GP fit and one q-point proposal at given sizes.
    Timing(TimingArgs),
    /// The optimiser on the standard suite of test functions: median, quartiles and successes
    /// per function (Markdown on stdout, JSON with --json); `bench/ego_suite.py` runs the same
    /// suite with Optuna, egobox and random search beside it.
    Suite(SuiteArgs),
    /// Claims per second of a PostgreSQL store at several worker counts.
    Claims(crate::cluster::ClaimsArgs),
    /// PPO update throughput (samples/s) and end-to-end training throughput (env steps/s).
    Ppo(crate::policy::BenchPpoArgs),
    /// How much of each plan PPO explores with at the start of a run the safety cage keeps.
    Exploration(crate::policy::BenchExplorationArgs),
    /// ASHA against no pruning at the same budget of total updates, on synthetic learning
    /// curves with known final values (JSON on stdout; docs/pruning.md).
    Pruning(PruningArgs),
}

#[derive(Args)]
struct PruningArgs {
    /// Seeded runs per arm.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    seed_offset: u64,
    /// Trial slots of the simulated study.
    #[arg(long, default_value_t = 4)]
    workers: usize,
    /// Updates of a full trial.
    #[arg(long, default_value_t = 100)]
    max_updates: u64,
    /// The budget in full trials (total updates = this × --max-updates).
    #[arg(long, default_value_t = 30)]
    budget_trials: usize,
    /// Initial-design trials.
    #[arg(long, default_value_t = 12)]
    initial: usize,
    /// Noise sd per update.
    #[arg(long, default_value_t = 0.1)]
    noise_sd: f64,
    /// ASHA's reduction factor η.
    #[arg(long, default_value_t = 3)]
    eta: u64,
    /// ASHA's first rung, updates.
    #[arg(long, default_value_t = 10)]
    min_resource: u64,
    /// Runs at once (threads).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Optimiser settings as a study's `[optimizer]` table (TOML).
    #[arg(long)]
    optimizer: Option<PathBuf>,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum StrategyArg {
    KrigingBeliever,
    ClMin,
    ClMean,
    ClMax,
    Qei,
}

impl StrategyArg {
    fn to_strategy(self, samples: usize) -> BatchStrategy {
        match self {
            StrategyArg::KrigingBeliever => BatchStrategy::KrigingBeliever,
            StrategyArg::ClMin => BatchStrategy::ConstantLiar { lie: Lie::Min },
            StrategyArg::ClMean => BatchStrategy::ConstantLiar { lie: Lie::Mean },
            StrategyArg::ClMax => BatchStrategy::ConstantLiar { lie: Lie::Max },
            StrategyArg::Qei => BatchStrategy::MonteCarloQei { samples },
        }
    }
}

#[derive(Args)]
struct OptimizerArgs {
    /// Synthetic function (ignored with --command).
    #[arg(long, value_enum, default_value = "hartmann6")]
    function: SyntheticFunction,
    /// Additive noise sd on the synthetic function.
    #[arg(long, default_value_t = 0.0)]
    noise_sd: f64,
    /// A command objective instead (protocol: see `egodrive_study::objective`); needs --space.
    #[arg(long, num_args = 1.., allow_hyphen_values = true)]
    command: Option<Vec<String>>,
    /// The search space of the command objective (TOML with [[parameter]] tables).
    #[arg(long)]
    space: Option<PathBuf>,
    /// Initial design size.
    #[arg(long, default_value_t = 20)]
    init: usize,
    /// Total evaluations per run, the initial design included (default 60: 20 initial + 40
    /// more, 10 batches at q = 4). The JSON says what ran: init, batches, q, evaluations.
    #[arg(long, conflicts_with = "iters")]
    evals: Option<usize>,
    /// Batches (asks of q points) after the initial design, instead of --evals: the budget is
    /// then init + iters × q evaluations (`--iters 40 --q 4` is 180).
    #[arg(long)]
    iters: Option<usize>,
    /// Batch size q.
    #[arg(long, default_value_t = 4)]
    q: usize,
    /// Number of seeded runs.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    seed_offset: u64,
    /// Batch strategy.
    #[arg(long, value_enum, default_value = "kriging-believer")]
    strategy: StrategyArg,
    /// Monte-Carlo samples of qEI.
    #[arg(long, default_value_t = 512)]
    mc_samples: usize,
    /// Count runs below this (default: the function's success threshold in `bench suite`,
    /// e.g. −3.2 for hartmann6, 0.4 for branin).
    #[arg(long)]
    threshold: Option<f64>,
    /// Optimiser settings as a study's `[optimizer]` table (TOML; --strategy and
    /// --mc-samples are then ignored).
    #[arg(long)]
    optimizer: Option<PathBuf>,
}

#[derive(Args)]
struct SuiteArgs {
    /// Functions to run (default: the whole suite; comma-separated names).
    #[arg(long, value_enum, value_delimiter = ',')]
    functions: Vec<SyntheticFunction>,
    /// Initial design size.
    #[arg(long, default_value_t = 20)]
    init: usize,
    /// Total evaluations per run, the initial design included.
    #[arg(long, default_value_t = 60)]
    evals: usize,
    /// Batch size q.
    #[arg(long, default_value_t = 4)]
    q: usize,
    /// Seeded runs per function.
    #[arg(long, default_value_t = 10)]
    seeds: u64,
    /// First seed.
    #[arg(long, default_value_t = 0)]
    seed_offset: u64,
    /// Batch strategy.
    #[arg(long, value_enum, default_value = "kriging-believer")]
    strategy: StrategyArg,
    /// Optimiser settings as a study's `[optimizer]` table (TOML; --strategy is then ignored).
    #[arg(long)]
    optimizer: Option<PathBuf>,
    /// Runs at once (threads; per-ask times are then inflated on a loaded machine).
    #[arg(long, default_value_t = 1)]
    jobs: usize,
    /// Also write the JSON report here.
    #[arg(long)]
    json: Option<PathBuf>,
    /// Print the suite's definition (domains, noise, thresholds, check values) as JSON and exit.
    #[arg(long)]
    list: bool,
}

#[derive(Args)]
struct TimingArgs {
    /// Function giving the data.
    #[arg(long, value_enum, default_value = "hartmann6")]
    function: SyntheticFunction,
    /// Points for the cold-fit probe.
    #[arg(long, default_value_t = 400)]
    fit_points: usize,
    /// Points for the proposal probe.
    #[arg(long, default_value_t = 380)]
    propose_points: usize,
    /// Batch size.
    #[arg(long, default_value_t = 4)]
    q: usize,
    /// Batch strategy.
    #[arg(long, value_enum, default_value = "kriging-believer")]
    strategy: StrategyArg,
    /// Seed.
    #[arg(long, default_value_t = 0)]
    seed: u64,
    /// Optimiser settings as a study's `[optimizer]` table (TOML; --strategy is then ignored).
    #[arg(long)]
    optimizer: Option<PathBuf>,
}

#[derive(Args)]
struct EvalSyntheticArgs {
    #[arg(long, value_enum)]
    function: SyntheticFunction,
    #[arg(long, default_value_t = 0.0)]
    noise_sd: f64,
    /// Sleep this long before answering (tests, demos).
    #[arg(long, default_value_t = 0)]
    delay_ms: u64,
}

/// Parses the command line and runs the subcommand.
pub fn run() -> Result<ExitCode> {
    let cli = Cli::parse();
    match cli.command {
        Cmd::Bench(BenchCmd::Optimizer(a)) => bench_optimizer(a),
        Cmd::Bench(BenchCmd::Timing(a)) => bench_timing(a),
        Cmd::Bench(BenchCmd::Suite(a)) => bench_suite(a),
        Cmd::Bench(BenchCmd::Claims(a)) => crate::cluster::bench_claims(a),
        Cmd::Bench(BenchCmd::Ppo(a)) => crate::policy::bench_ppo(a),
        Cmd::Bench(BenchCmd::Exploration(a)) => crate::policy::bench_exploration(a),
        Cmd::Bench(BenchCmd::Pruning(a)) => bench_pruning(a),
        Cmd::Worker(a) => crate::cluster::worker(a),
        Cmd::Study(a) => study(a),
        Cmd::Trials(a) => trials(a),
        Cmd::Report(a) => report(a),
        Cmd::EvalSynthetic(a) => eval_synthetic(a),
        Cmd::Train(a) => train(a),
        Cmd::Eval(a) => crate::policy::eval(a),
        Cmd::Stamp(a) => crate::policy::stamp(a),
    }
}

fn study(a: StudyArgs) -> Result<ExitCode> {
    let (spec, dir) = match (&a.config, a.preset) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            let spec = StudySpec::from_toml(&text).with_context(|| format!("in {}", path.display()))?;
            (spec, path.parent().map(|p| p.to_path_buf()).unwrap_or_default())
        }
        (None, Some(p)) => (p.spec(), PathBuf::from(".")),
        (None, None) => bail!("give --config FILE or --preset NAME"),
    };
    let mut spec = spec;
    if let Some(seed) = a.seed {
        spec.seed = seed;
    }
    if let Some(kind) = a.pruner {
        spec.pruner = crate::presets::pruner(kind, a.preset, a.eta, a.min_resource, a.max_resource);
    }
    check_trainer_objective(&spec)?;
    let plan = spec.check()?;
    // Each --seed and --pruner gets its own default file: one study file holds one study.
    let pruner_part = match a.pruner {
        Some(PrunerArg::None) => "-none",
        Some(PrunerArg::Median) => "-median",
        Some(PrunerArg::Asha) => "-asha",
        None => "",
    };
    let default_file = match a.seed {
        Some(seed) => format!("{}{pruner_part}-seed{seed}.sqlite", plan.name),
        None => format!("{}{pruner_part}.sqlite", plan.name),
    };
    let url =
        StorageUrl::from_arg_or_env(a.storage.as_deref()).unwrap_or_else(|| StorageUrl::Sqlite(dir.join(default_file)));
    let path = match url {
        StorageUrl::Sqlite(path) => path,
        shared @ StorageUrl::Postgres(_) => {
            if a.create_only {
                let mut store = storage::open_store(&shared, &plan.name)?;
                let existed = study::create_or_check(&mut store, &plan, std::path::Path::new(&shared.to_string()))?;
                let verb = if existed { "attached to" } else { "created" };
                println!(
                    "{verb} study {} at {shared}; start workers with `egodrive-hpo worker --study {}`",
                    plan.name, plan.name
                );
                return Ok(ExitCode::SUCCESS);
            }
            return crate::cluster::run_worker(&shared, &plan.name, Some(&plan), &a.worker, a.quiet);
        }
    };
    let mut store = SqliteStore::open(&path)?;
    let exe = std::env::current_exe().context("locating the egodrive-hpo executable")?;
    let bar = if a.quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(plan.total as u64) };
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} done, {msg} [{elapsed_precise}]")?);
    let last = study::run(&mut store, &plan, &path, &exe, |p| {
        bar.set_position(p.finished as u64);
        let best = p.best.map(|b| format!("{b:.6}")).unwrap_or_else(|| "-".into());
        bar.set_message(format!(
            "{} running, {} failed, {} pruned, best {best}, phase {:?}",
            p.running, p.failed, p.pruned, p.phase
        ));
    })?;
    bar.finish_and_clear();
    let best = last.best.map(|b| b.to_string()).unwrap_or_else(|| "none".into());
    let last_reported = egodrive_study::report::last_reported_steps(&store)?;
    let spent: u64 = store
        .trials()?
        .iter()
        .map(|t| egodrive_study::report::updates_spent(t, last_reported.get(&t.number).copied()))
        .sum();
    println!(
        "study {} finished: {} trials ({} failed, {} pruned), best {best}, {spent} updates; storage {}",
        plan.name,
        last.finished,
        last.failed,
        last.pruned,
        path.display()
    );
    if !a.no_report {
        let out = a.report.unwrap_or_else(|| path.with_file_name(format!("{}-report", plan.name)));
        let options = egodrive_study::report::ReportOptions { top_k: 10, gp_ablation: true };
        let report = egodrive_study::report::Report::from_store(&store, &options)
            .with_context(|| format!("analysing {}", path.display()))?;
        let files = report.write(&out)?;
        println!("report: {} ({} files)", out.join("report.html").display(), files.len());
    }
    Ok(ExitCode::SUCCESS)
}

/// Opens the study store at `url` for reading: an SQLite file must exist (reading never
/// creates one); a shared store needs the study's name.
fn open_existing(url: &StorageUrl, name: Option<&str>) -> Result<Box<dyn StudyStore + Send>> {
    Ok(match url {
        StorageUrl::Sqlite(path) => {
            if !path.exists() {
                bail!("{} does not exist", path.display());
            }
            Box::new(SqliteStore::open(path)?)
        }
        StorageUrl::Postgres(_) => {
            let name = name.context("a postgres:// store needs --name STUDY")?;
            storage::open_store(url, name)?
        }
    })
}

fn trials(a: TrialsArgs) -> Result<ExitCode> {
    let url = StorageUrl::parse(&a.study);
    let store = open_existing(&url, a.name.as_deref())?;
    let header = store.header()?.with_context(|| format!("{url} holds no study"))?;
    let trials = store.trials()?;
    let mut out: Box<dyn std::io::Write> = match &a.output {
        Some(p) => Box::new(std::fs::File::create(p).with_context(|| format!("creating {}", p.display()))?),
        None => Box::new(std::io::stdout().lock()),
    };
    if a.csv {
        storage::write_csv(&mut out, &header.space, &trials)?;
    } else {
        let names: Vec<&str> = header.space.parameters().iter().map(|p| p.name.as_str()).collect();
        writeln!(out, "{:>5} {:>8} {:>9} {:>14}  {}", "#", "phase", "state", "value", names.join("  "))?;
        for t in &trials {
            let v = t.value.map(|v| format!("{v:.6}")).unwrap_or_else(|| "-".into());
            let params: Vec<String> = t.params.iter().map(|p| format!("{p:.4e}")).collect();
            let phase = format!("{:?}", t.phase).to_lowercase();
            let state = format!("{:?}", t.state).to_lowercase();
            writeln!(out, "{:>5} {:>8} {:>9} {:>14}  {}", t.number, phase, state, v, params.join("  "))?;
        }
    }
    Ok(ExitCode::SUCCESS)
}

fn report(a: ReportArgs) -> Result<ExitCode> {
    let url = StorageUrl::parse(&a.study);
    let store = open_existing(&url, a.name.as_deref())?;
    // A PPO training config named in the study file is relative to the working directory, as
    // for the study's trials.
    let options = egodrive_study::report::ReportOptions { top_k: a.top_k, gp_ablation: !a.no_gp_ablation };
    let report = egodrive_study::report::Report::from_store(&*store, &options)
        .with_context(|| format!("analysing {}", a.study))?;
    let files = report.write(&a.out)?;
    println!(
        "report of {} ({} trials, {} complete) in {}: {} files",
        report.header.name,
        report.trials.len(),
        report.counts.complete,
        a.out.display(),
        files.len()
    );
    Ok(ExitCode::SUCCESS)
}

fn optimizer_config(
    strategy: StrategyArg,
    samples: usize,
    file: Option<&Path>,
) -> Result<egodrive_study::engine::OptimizerConfig> {
    let settings = match file {
        Some(path) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            toml::from_str::<OptimizerSettings>(&text).with_context(|| format!("parsing {}", path.display()))?
        }
        None => OptimizerSettings { strategy: strategy.to_strategy(samples), ..OptimizerSettings::default() },
    };
    Ok(settings.check()?)
}

fn bench_optimizer(a: OptimizerArgs) -> Result<ExitCode> {
    let config = optimizer_config(a.strategy, a.mc_samples, a.optimizer.as_deref())?;
    let (obj, space) = match &a.command {
        Some(cmd) => {
            let path = a.space.as_ref().context("--command needs --space FILE")?;
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            let spec: SearchSpaceSpec = toml::from_str(&text).with_context(|| format!("parsing {}", path.display()))?;
            let (program, args) = cmd.split_first().context("--command needs a program")?;
            let c = CommandObjective {
                program: program.into(),
                args: args.to_vec(),
                env: Default::default(),
                timeout: None,
            };
            (BenchObjective::Command(c), spec.check()?)
        }
        None => (
            BenchObjective::Synthetic(SyntheticObjective { function: a.function, noise_sd: a.noise_sd }),
            a.function.space().check()?,
        ),
    };
    let threshold = a.threshold.unwrap_or_else(|| {
        bench::standard_suite().iter().find(|f| f.function == a.function).map_or(f64::NEG_INFINITY, |f| f.success_below)
    });
    let evaluations = match (a.evals, a.iters) {
        (_, Some(iters)) => a.init + iters * a.q,
        (Some(evals), None) => evals,
        (None, None) => 60,
    };
    let settings =
        BenchSettings { init: a.init, evaluations, q: a.q, seeds: a.seeds, seed_offset: a.seed_offset, threshold };
    let bar = indicatif::ProgressBar::new(a.seeds);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} runs {msg}")?);
    let report = bench::run_benchmark(&obj, &space, &config, &settings, |seed, best| {
        bar.inc(1);
        bar.set_message(format!("seed {seed}: best {best:.5}"));
    })?;
    bar.finish_and_clear();
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}

fn bench_suite(a: SuiteArgs) -> Result<ExitCode> {
    let suite: Vec<bench::SuiteFunction> = bench::standard_suite()
        .into_iter()
        .filter(|f| a.functions.is_empty() || a.functions.contains(&f.function))
        .collect();
    if suite.is_empty() {
        bail!("none of --functions is in the suite");
    }
    // Written through `writeln!` so a closed pipe (`… | head`) is an error `main` ends quietly on.
    let mut out = std::io::stdout().lock();
    if a.list {
        writeln!(out, "{}", serde_json::to_string_pretty(&bench::suite_definition(&suite)?)?)?;
        return Ok(ExitCode::SUCCESS);
    }
    let config = optimizer_config(a.strategy, 512, a.optimizer.as_deref())?;
    let settings = BenchSettings {
        init: a.init,
        evaluations: a.evals,
        q: a.q,
        seeds: a.seeds,
        seed_offset: a.seed_offset,
        threshold: f64::NEG_INFINITY,
    };
    let bar = indicatif::ProgressBar::new(suite.len() as u64 * a.seeds);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} runs {msg}")?);
    let report = bench::run_suite(&suite, &config, &settings, a.jobs, |name, seed, best| {
        bar.inc(1);
        bar.set_message(format!("{name} seed {seed}: {best:.5}"));
    })?;
    bar.finish_and_clear();
    if let Some(path) = &a.json {
        std::fs::write(path, serde_json::to_string_pretty(&report)?)
            .with_context(|| format!("writing {}", path.display()))?;
    }
    write!(out, "{}", report.markdown())?;
    Ok(ExitCode::SUCCESS)
}

fn bench_pruning(a: PruningArgs) -> Result<ExitCode> {
    let config = optimizer_config(StrategyArg::KrigingBeliever, 512, a.optimizer.as_deref())?;
    let settings = bench::pruning::PruningBenchSettings {
        seeds: a.seeds,
        seed_offset: a.seed_offset,
        workers: a.workers,
        max_updates: a.max_updates,
        budget_trials: a.budget_trials,
        initial: a.initial,
        noise_sd: a.noise_sd,
        eta: a.eta,
        min_resource: a.min_resource,
    };
    let bar = indicatif::ProgressBar::new(3 * a.seeds);
    bar.set_style(indicatif::ProgressStyle::with_template("{bar:30} {pos}/{len} runs {msg}")?);
    let report = bench::pruning::run_pruning_bench(&settings, &config, a.jobs, |arm, seed, regret| {
        bar.inc(1);
        bar.set_message(format!("{arm} seed {seed}: regret {regret:.4}"));
    })?;
    bar.finish_and_clear();
    let mut out = std::io::stdout().lock();
    writeln!(out, "{}", serde_json::to_string_pretty(&report)?)?;
    Ok(ExitCode::SUCCESS)
}

fn bench_timing(a: TimingArgs) -> Result<ExitCode> {
    let config = optimizer_config(a.strategy, 512, a.optimizer.as_deref())?;
    let report = bench::run_timing(a.function, &config, a.fit_points, a.propose_points, a.q, a.seed)?;
    println!("{}", serde_json::to_string_pretty(&report)?);
    Ok(ExitCode::SUCCESS)
}

fn eval_synthetic(a: EvalSyntheticArgs) -> Result<ExitCode> {
    let mut text = String::new();
    std::io::stdin().read_to_string(&mut text).context("reading the trial from stdin")?;
    let input: TrialInput = serde_json::from_str(&text).context("parsing the trial JSON")?;
    let space = a.function.space().check()?;
    let mut x = Vec::with_capacity(space.dim());
    for p in space.parameters() {
        let v = input.params.get(&p.name).and_then(|v| v.as_f64());
        match v {
            Some(v) => x.push(v),
            None => bail!("trial JSON has no numeric parameter {:?}", p.name),
        }
    }
    std::thread::sleep(Duration::from_millis(a.delay_ms));
    let value = SyntheticObjective { function: a.function, noise_sd: a.noise_sd }.eval(&x, input.seed)?;
    println!("{}", serde_json::to_string(&TrialOutput { value, curve: vec![value], max_updates: None })?);
    Ok(ExitCode::SUCCESS)
}

fn train(a: TrainArgs) -> Result<ExitCode> {
    let Some(mut cfg) = crate::policy::training_config(a.config.as_deref(), a.preset.as_deref())? else {
        bail!("give --config FILE or --preset NAME")
    };
    if let Some(n) = a.updates {
        cfg.ppo.max_updates = n;
    }
    if let Some(p) = &a.init_policy {
        cfg.init_policy = Some(p.clone());
    }
    let mut out = a.out.clone().unwrap_or_else(|| PathBuf::from("runs/train"));
    if a.trial {
        let mut text = String::new();
        std::io::stdin().read_to_string(&mut text).context("reading the trial from stdin")?;
        let input: TrialInput = serde_json::from_str(&text).context("parsing the trial JSON")?;
        for (name, value) in &input.params {
            let v = value.as_f64().with_context(|| format!("trial parameter {name:?} is not a number"))?;
            cfg.apply_hyperparameter(name, v)?;
        }
        cfg.seed = input.seed;
        if a.out.is_none() {
            out = PathBuf::from(format!("runs/trial-{}", input.trial));
        }
    }
    cfg.check()?;
    // A trial reports its objective so far after every update (the trial protocol's intermediate
    // results, issue #51): the best objective up to that update, which is what it would report
    // if it stopped there.
    let mut best_so_far = f64::NEG_INFINITY;
    let trial = a.trial;
    let report_update = move |m: &egodrive_ppo::UpdateMetrics| {
        if !trial {
            return;
        }
        if m.objective.is_finite() && f64::from(m.objective) > best_so_far {
            best_so_far = f64::from(m.objective);
        }
        if best_so_far.is_finite() {
            let line = egodrive_study::objective::Intermediate { step: m.update as u64 + 1, value: best_so_far };
            if let Ok(text) = serde_json::to_string(&line) {
                let mut out = std::io::stdout().lock();
                // A closed stdout ends the trial at its result line, not here.
                let _ = writeln!(out, "{text}").and_then(|()| out.flush());
            }
        }
    };
    let quiet = a.quiet || a.trial;
    let report = match a.transport {
        Transport::InProcess => {
            let mut rollout = egodrive_ppo::InProcess::new(cfg.sim.clone())?;
            egodrive_ppo::run::train_to_dir_reporting(&cfg, &out, quiet, a.resume, &mut rollout, report_update)?
        }
        Transport::Ipc => {
            let mut opts = egodrive_ppo::ipc::IpcOptions::new(a.domain.parse()?);
            opts.spawn = !a.attach;
            let settings = cfg.runtime_settings();
            let mut rollout = egodrive_ppo::ipc::IpcRollout::new(&cfg.sim, settings, &opts)?;
            egodrive_ppo::run::train_to_dir_reporting(&cfg, &out, quiet, a.resume, &mut rollout, report_update)?
        }
    };
    if a.trial {
        let curve = report.metrics.iter().map(|m| m.mean_return as f64).collect();
        // The budget travels with the result, so the report can tell an early stop.
        let max_updates = Some(cfg.ppo.max_updates as u64);
        println!("{}", serde_json::to_string(&TrialOutput { value: report.best_return as f64, curve, max_updates })?);
    } else {
        println!(
            "best objective (mean return of the latest {} episodes) {:.2} at update {} ({} updates{}); files in {}",
            cfg.ppo.objective_episodes,
            report.best_return,
            report.best_update,
            report.metrics.len(),
            if report.stopped_early { ", stopped early" } else { "" },
            out.display()
        );
    }
    Ok(ExitCode::SUCCESS)
}
