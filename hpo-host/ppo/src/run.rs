//! A training run on disk: the config (with its seed), the per-update metrics CSV, the best
//! and final policies in the runtime's weight format, and the learning curve, in one folder.

use std::path::{Path, PathBuf};

use crate::config::TrainConfig;
use crate::metrics::{MetricsError, MetricsLog, learning_curve_svg};
use crate::trainer::{TrainError, TrainReport, train};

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
        }
    }
}

fn write(path: &Path, bytes: &[u8]) -> Result<(), RunError> {
    std::fs::write(path, bytes).map_err(|source| RunError::Io { path: path.to_owned(), source })
}

/// Trains with `cfg` into `dir` (created if missing), with a progress bar unless `quiet`.
pub fn train_to_dir(cfg: &TrainConfig, dir: &Path, quiet: bool) -> Result<TrainReport, RunError> {
    std::fs::create_dir_all(dir).map_err(|source| RunError::Io { path: dir.to_owned(), source })?;
    let files = RunFiles::in_dir(dir);
    write(&files.config, toml::to_string(cfg)?.as_bytes())?;
    let mut log = MetricsLog::create(&files.metrics)?;
    let bar =
        if quiet { indicatif::ProgressBar::hidden() } else { indicatif::ProgressBar::new(cfg.ppo.max_updates as u64) };
    bar.set_style(
        indicatif::ProgressStyle::with_template("{elapsed_precise} [{bar:30}] update {pos}/{len} {msg}")
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
    );
    let mut log_error = None;
    let report = train(cfg, |m| {
        bar.set_position(m.update as u64 + 1);
        bar.set_message(format!("return {:.1} | {:.0} steps/s", m.mean_return, m.steps_per_second));
        if let Err(e) = log.append(m) {
            log_error.get_or_insert(e);
        }
    })?;
    bar.finish();
    if let Some(e) = log_error {
        return Err(e.into());
    }
    write(&files.best_policy, &report.best_policy)?;
    write(&files.final_policy, &report.final_policy)?;
    learning_curve_svg(&report.metrics, &format!("PPO, seed {}", cfg.seed), &files.curve)?;
    Ok(report)
}
