//! # egodrive-study
//!
//! egodrive's hyperparameter study engine: Efficient Global Optimization (EGO) after the paper in
//! `shared/seed/` — a maximin Latin-hypercube initial design, a Gaussian-process surrogate
//! with the paper's Gaussian ARD kernel and a fitted nugget, expected improvement (LogEI) and
//! q-point batches (Kriging believer, constant liar, Monte-Carlo qEI), trials in child
//! processes on parallel slots, and a resumable SQLite study file. It builds without the
//! deep-learning stack: the PPO trainer is a child process like any other objective
//! ([`objective::ObjectiveSpec::PpoTrainer`] names the `egodrive-hpo train` child, which the
//! `egodrive-hpo` binary provides); synthetic and command objectives serve tests, benchmarks
//! and other training scripts.
//!
//! ```
//! use egodrive_study::engine::{Direction, Optimizer, OptimizerSettings};
//! use egodrive_study::synthetic::SyntheticFunction;
//!
//! let f = SyntheticFunction::Branin;
//! let space = f.space().check()?;
//! let mut opt = Optimizer::new(space.clone(), OptimizerSettings::default().check()?, Direction::Minimize);
//! for u in [[0.1, 0.2], [0.8, 0.3], [0.5, 0.9], [0.3, 0.6], [0.9, 0.9]] {
//!     opt.tell(u.to_vec(), f.eval(&space.from_unit(&u))?)?;
//! }
//! let proposal = opt.ask(2, &[], 7)?; // two new points, no trials running
//! assert_eq!(proposal.points.len(), 2);
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! ## Contents
//! - [`space`] — [`SearchSpace`](space::SearchSpace): parameters, scales (linear, log10,
//!   logit), integers, the paper's six ([`SearchSpaceSpec::paper`](space::SearchSpaceSpec::paper)).
//! - [`design`] — [`MaximinLatinHypercube`](design::MaximinLatinHypercube), [`SamplingMethod`](design::SamplingMethod).
//! - [`gp`] — [`GaussianProcess`](gp::GaussianProcess): fit, predict, condition, leave-one-out.
//! - [`linalg`] — Cholesky factor and inverses behind the GP.
//! - [`optim`] — the small box-constrained L-BFGS used by the fit and the maximiser.
//! - [`acquisition`] — EI, LogEI, Monte-Carlo qEI ([`Acquisition`](acquisition::Acquisition)).
//! - [`proposal`] — acquisition maximisation and [`BatchStrategy`](proposal::BatchStrategy).
//! - [`engine`] — the ask/tell [`Optimizer`](engine::Optimizer).
//! - [`objective`] — objectives and the child-process protocol.
//! - [`pruner`] — [`Pruner`](pruner::Pruner): median and ASHA pruners on intermediate results,
//!   and how the GP reads pruned trials.
//! - [`synthetic`] — Branin, Hartmann-6, noisy variants.
//! - [`storage`] — [`StudyStore`](storage::StudyStore), [`SqliteStore`](storage::SqliteStore),
//!   [`PostgresStore`](storage::postgres::PostgresStore), migrations, CSV export.
//! - [`study`] — study files, presets and the runner.
//! - [`worker`] — workers sharing a store across machines: claims, leases, the coordinator.
//! - [`report`] — [`Report`](report::Report): the Results section for any study (ANOVA,
//!   ablation, GP LOO R², history, convergence, timing) as HTML, Markdown and CSV.
//! - [`bench`] — the optimiser benchmark and timing probes.
//! - [`clock`] — the wall clock trials are stamped with.
#![warn(missing_docs)]
// Index loops over matrix rows and columns read as the formulas they implement.
#![allow(clippy::needless_range_loop)]

pub mod acquisition;
pub mod bench;
pub mod clock;
pub mod design;
pub mod engine;
pub mod gp;
pub mod linalg;
pub mod objective;
pub mod optim;
pub mod proposal;
pub mod pruner;
pub mod report;
pub mod space;
pub mod storage;
pub mod study;
pub mod synthetic;
pub mod worker;
