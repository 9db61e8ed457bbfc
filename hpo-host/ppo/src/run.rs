//! A training run: its stages in order (the `[dagger]` fit, then PPO), in this process
//! ([`train`], [`train_with`]) or on disk ([`train_to_dir`]: the config with its seed, the
//! per-update metrics CSV, the DAgger fit, the best and final policies in the runtime's weight
//! format, the checkpoint and the learning curve, in one folder).

use std::path::{Path, PathBuf};

use crate::config::TrainConfig;
use crate::error::TrainError;
use crate::metrics::{MetricsError, MetricsLog, UpdateMetrics, learning_curve_svg};
use crate::rollout::{InProcess, Rollout};
use crate::trainer::{Checkpoint, TrainReport, needs_start_policy, train_from};

/// Why a run could not complete.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// Training failed.
    #[error(transparent)]
    Train(#[from] TrainError),
    /// Metrics could not be written.
    #[error(transparent)]
    Metrics(#[from] MetricsError),
    /// A file could not be written.
    #[error("{path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// The config could not be serialised.
    #[error("serialising the config: {0}")]
    Config(#[from] toml::ser::Error),
    /// A run folder's config could not be read back.
    #[error("{path}: {reason}")]
    Resume {
        /// The file.
        path: PathBuf,
        /// Why it cannot be resumed.
        reason: String,
    },
}

/// The files of a run folder.
#[derive(Debug, Clone)]
pub struct RunFiles {
    /// `config.toml`: everything the run used, seed included.
    pub config: PathBuf,
    /// `metrics.csv`: one row per update.
    pub metrics: PathBuf,
    /// `best.policy`: the policy of the best update.
    pub best_policy: PathBuf,
    /// `final.policy`: the policy after the last update.
    pub final_policy: PathBuf,
    /// `learning_curve.svg`.
    pub curve: PathBuf,
    /// `checkpoint.bin`: where the run stands after its last update (replaced atomically).
    pub checkpoint: PathBuf,
    /// `dagger.policy`: the DAgger stage's fit, where PPO starts (runs with `[dagger]`).
    pub dagger_policy: PathBuf,
    /// `dagger.csv`: one row per DAgger iteration (runs with `[dagger]`).
    pub dagger_metrics: PathBuf,
}

impl RunFiles {
    /// The files under `dir`.
    pub fn in_dir(dir: &Path) -> Self {
        Self {
            config: dir.join("config.toml"),
            metrics: dir.join("metrics.csv"),
            best_policy: dir.join("best.policy"),
            final_policy: dir.join("final.policy"),
            curve: dir.join("learning_curve.svg"),
            checkpoint: dir.join("checkpoint.bin"),
            dagger_policy: dir.join("dagger.policy"),
            dagger_metrics: dir.join("dagger.csv"),
        }
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    std::fs::write(path, bytes).map_err(|source| RunError::Io { path: path.to_owned(), source })
}

/// Writes `bytes` to `path` through a temporary file and a rename, so a kill leaves either
/// the old file or the new one, never half of one.
fn write_atomic(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    let tmp = path.with_extension("tmp");
    write(&tmp, bytes)?;
    std::fs::rename(&tmp, path).map_err(|source| RunError::Io { path: path.to_owned(), source })
}

/// Reads the checkpoint of the run in `dir`, if it has one, after checking that the run used
/// `cfg` (a different config cannot be continued).
pub fn read_checkpoint(dir: &Path, cfg: &TrainConfig) -> Result<Option<Checkpoint>, RunError> {
    let files = RunFiles::in_dir(dir);
    let Ok(bytes) = std::fs::read(&files.checkpoint) else { return Ok(None) };
    let refuse = |path: &Path, reason: String| RunError::Resume { path: path.to_owned(), reason };
    let text = std::fs::read_to_string(&files.config).map_err(|e| refuse(&files.config, e.to_string()))?;
    let saved = TrainConfig::from_toml(&text).map_err(|e| refuse(&files.config, e.to_string()))?;
    if &saved != cfg {
        return Err(refuse(&files.config, "the run was started with a different config; use another --out".into()));
    }
    let c: Checkpoint = postcard::from_bytes(&bytes).map_err(|e| refuse(&files.checkpoint, e.to_string()))?;
    Ok(Some(c))
}

/// The DAgger stage's fit for the run of `files`: the one kept there when `reuse` and it is
/// there, else fitted now (with a progress bar unless `quiet`) and kept.
fn pretrain_to_dir(
    cfg: &TrainConfig,
    d: &crate::dagger::DaggerConfig,
    files: &RunFiles,
    quiet: bool,
    reuse: bool,
) -> Result<Vec<u8>, RunError> {
    if reuse && let Ok(bytes) = std::fs::read(&files.dagger_policy) {
        log::info!("starting PPO from the DAgger fit in {}", files.dagger_policy.display());
        return Ok(bytes);
    }
    let bar =
        if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(d.iterations as u64 + 1) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] dagger iteration {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let csv_error =
        |source| RunError::Metrics(MetricsError::Csv { path: files.dagger_metrics.display().to_string(), source });
    let mut rows = csv::Writer::from_path(&files.dagger_metrics).map_err(csv_error)?;
    let mut side_error = None;
    let bytes = crate::dagger::pretrain(cfg, d, |i| {
        bar.set_position(i.iteration as u64 + 1);
        bar.set_message(format!("{} decisions | fit loss {:.5} | {:.0} s", i.decisions, i.loss, i.seconds));
        if let Err(e) = rows.serialize(i).and_then(|()| rows.flush().map_err(csv::Error::from)) {
            side_error.get_or_insert(e);
        }
    })?;
    bar.finish();
    if let Some(e) = side_error {
        return Err(csv_error(e));
    }
    write_atomic(&files.dagger_policy, &bytes)?;
    Ok(bytes)
}

/// Trains a policy with `cfg` in this process; `on_update` sees each update's metrics as they come.
pub fn train(cfg: &TrainConfig, mut on_update: impl FnMut(&UpdateMetrics)) -> Result<TrainReport, TrainError> {
    cfg.check()?;
    let mut rollout = InProcess::new(cfg.sim.clone())?;
    train_with(cfg, &mut rollout, None, |m, _| on_update(m))
}

/// Trains a policy with `cfg` on the experience of `rollout` (in-process or over a
/// transport), from scratch or from `resume`; after each update `on_update` sees its metrics
/// and the checkpoint to persist. A `[dagger]` stage is fitted first, where the run needs it
/// ([`needs_start_policy`]), and PPO starts from its fit ([`train_from`]).
pub fn train_with(
    cfg: &TrainConfig,
    rollout: &mut dyn Rollout,
    resume: Option<Checkpoint>,
    on_update: impl FnMut(&UpdateMetrics, &Checkpoint),
) -> Result<TrainReport, TrainError> {
    cfg.check()?;
    let fitted = match &cfg.dagger {
        Some(d) if needs_start_policy(cfg, resume.is_some()) => Some(crate::dagger::pretrain(cfg, d, |_| {})?),
        _ => None,
    };
    train_from(cfg, rollout, resume, fitted.as_deref(), on_update)
}

/// Trains with `cfg` into `dir` (created if missing), with a progress bar unless `quiet`.
/// With `resume`, a run already in `dir` continues from its last checkpoint.
pub fn train_to_dir(cfg: &TrainConfig, dir: &Path, quiet: bool, resume: bool) -> Result<TrainReport, RunError> {
    let mut rollout = InProcess::new(cfg.sim.clone()).map_err(RunError::Train)?;
    train_to_dir_with(cfg, dir, quiet, resume, &mut rollout)
}

/// [`train_to_dir`] with experience from `rollout` (e.g. [`IpcRollout`](crate::ipc::IpcRollout)
/// for `--transport ipc`).
pub fn train_to_dir_with(
    cfg: &TrainConfig,
    dir: &Path,
    quiet: bool,
    resume: bool,
    rollout: &mut dyn Rollout,
) -> Result<TrainReport, RunError> {
    train_to_dir_reporting(cfg, dir, quiet, resume, rollout, |_| {})
}

/// [`train_to_dir_with`], calling `on_update` with each update's metrics once they are logged
/// (a study trial prints its intermediate objective there, issue #51).
pub fn train_to_dir_reporting(
    cfg: &TrainConfig,
    dir: &Path,
    quiet: bool,
    resume: bool,
    rollout: &mut dyn Rollout,
    mut on_update: impl FnMut(&UpdateMetrics),
) -> Result<TrainReport, RunError> {
    std::fs::create_dir_all(dir).map_err(|source| RunError::Io { path: dir.to_owned(), source })?;
    let files = RunFiles::in_dir(dir);
    let checkpoint = if resume { read_checkpoint(dir, cfg)? } else { None };
    // The DAgger fit of an earlier start of this very run is kept; any other is refitted.
    let same_run = resume
        && std::fs::read_to_string(&files.config)
            .ok()
            .and_then(|t| TrainConfig::from_toml(&t).ok())
            .is_some_and(|saved| &saved == cfg);
    write(&files.config, toml::to_string(cfg)?.as_bytes())?;
    let pretrained = match &cfg.dagger {
        Some(d) if needs_start_policy(cfg, checkpoint.is_some()) => {
            Some(pretrain_to_dir(cfg, d, &files, quiet, same_run)?)
        }
        _ => None,
    };
    // The CSV is rewritten from the checkpoint: rows of an update after it were lost work.
    let mut log = MetricsLog::create(&files.metrics)?;
    for m in checkpoint.iter().flat_map(|c| &c.metrics) {
        log.append(m)?;
    }
    let bar =
        if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(cfg.ppo.max_updates as u64) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] update {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    if let Some(c) = &checkpoint {
        bar.set_position(c.next_update as u64);
        log::info!("resuming {} at update {}", dir.display(), c.next_update);
    }
    let mut side_error = None;
    let report = train_from(cfg, rollout, checkpoint, pretrained.as_deref(), |m, c| {
        bar.set_position(m.update as u64 + 1);
        bar.set_message(format!(
            "return {:.1} | objective {:.1} | {:.0} steps/s",
            m.mean_return, m.objective, m.steps_per_second
        ));
        let saved = log.append(m).map_err(RunError::from).and_then(|()| {
            let bytes = postcard::to_allocvec(c)
                .map_err(|e| RunError::Resume { path: files.checkpoint.clone(), reason: e.to_string() })?;
            write_atomic(&files.checkpoint, &bytes)
        });
        if let Err(e) = saved {
            side_error.get_or_insert(e);
        }
        on_update(m);
    })?;
    bar.finish();
    if let Some(e) = side_error {
        return Err(e);
    }
    write(&files.best_policy, &report.best_policy)?;
    write(&files.final_policy, &report.final_policy)?;
    let stages = if cfg.dagger.is_some() { "PPO from the DAgger fit" } else { "PPO" };
    learning_curve_svg(&report.metrics, &format!("{stages}, seed {}", cfg.seed), &files.curve)?;
    Ok(report)
}
