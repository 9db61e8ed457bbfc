//! `egodrive-hpo eval`: a trained policy on held-out seeds.

use anyhow::{Context, Result};
use clap::Args;
use egodrive_ppo::eval::{HELD_OUT_SEED_BASE, Reference, adopt_recorded_settings, evaluate_driver, evaluate_policy};
use std::path::{Path, PathBuf};
use std::process::ExitCode;

/// Arguments of `eval`.
#[derive(Args)]
pub struct EvalArgs {
    /// The policy (weight file), e.g. runs/train/best.policy.
    #[arg(long)]
    policy: PathBuf,
    /// Held-out seeds to evaluate (one episode per agent and seed).
    #[arg(long, default_value_t = 20)]
    seeds: usize,
    /// The first seed: seeds N, N+1, ... (default: the held-out base, 1,000,000, which no
    /// training run resets from).
    #[arg(long, default_value_t = HELD_OUT_SEED_BASE)]
    first_seed: u64,
    /// The training config the policy was trained with (default: config.toml beside the
    /// policy, else the quick preset). Its simulator is used, and its runtime settings where
    /// the policy records none (or with `--settings-from config`).
    #[arg(long, conflicts_with = "preset")]
    config: Option<PathBuf>,
    /// A named config instead: quick, quick-ppo, quick-trial, paper.
    #[arg(long)]
    preset: Option<String>,
    /// Episode length limit in decisions (default: the config's).
    #[arg(long)]
    max_episode_steps: Option<u32>,
    /// Also evaluate, on the same seeds and config, the references no policy can game: the
    /// scripted baseline, a standing car and the random driver, both through the policy's
    /// safety cage, the random driver without it, and the scripted lane and speed choice acting
    /// through the 12 outputs and the cage; printed beside the policy's figures.
    #[arg(long)]
    references: bool,
    /// Whose runtime settings (trajectory scaling and frame, safety limits, camera) to run the
    /// policy with: `policy`, what its weight file records as trained with (the default; a
    /// file that records none falls back to the config's, with a warning), or `config`.
    #[arg(long, value_enum, default_value_t = SettingsFrom::Policy)]
    settings_from: SettingsFrom,
}

/// Where `eval` takes the runtime settings from.
#[derive(Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum SettingsFrom {
    /// The policy's weight file (format version 4 and later).
    Policy,
    /// The training config (`--config`, `--preset`, or config.toml beside the policy).
    Config,
}

/// The training config a command names: the TOML file at `path`, else the preset `preset`,
/// else `None`.
pub fn training_config(path: Option<&Path>, preset: Option<&str>) -> Result<Option<egodrive_ppo::TrainConfig>> {
    Ok(match (path, preset) {
        (Some(path), _) => {
            let text = std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
            Some(egodrive_ppo::TrainConfig::from_toml(&text).with_context(|| format!("in {}", path.display()))?)
        }
        (None, Some(name)) => Some(egodrive_ppo::TrainConfig::preset(name.parse()?)),
        (None, None) => None,
    })
}

/// Runs `eval`, printing the evaluation as JSON.
pub fn eval(a: EvalArgs) -> Result<ExitCode> {
    let beside = a.policy.parent().map(|d| d.join("config.toml")).filter(|p| p.exists());
    let path = a.config.or(if a.preset.is_none() { beside } else { None });
    let mut cfg = training_config(path.as_deref(), a.preset.as_deref())?
        .unwrap_or_else(|| egodrive_ppo::TrainConfig::preset(egodrive_ppo::Preset::Quick));
    if let Some(n) = a.max_episode_steps {
        cfg.sim.max_episode_steps = n;
    }
    let weights = std::fs::read(&a.policy).with_context(|| format!("reading {}", a.policy.display()))?;
    let settings = match a.settings_from {
        SettingsFrom::Config => "config",
        SettingsFrom::Policy => match adopt_recorded_settings(&mut cfg, &weights)
            .with_context(|| format!("reading {}", a.policy.display()))?
        {
            Some(differed) => {
                if !differed.is_empty() {
                    log::warn!(
                        "{} was trained with other {} than the config's: evaluating with the policy's",
                        a.policy.display(),
                        differed.join(", ")
                    );
                }
                "policy"
            }
            None => {
                log::warn!(
                    "{} records no runtime settings (weight format before 4): evaluating with the config's",
                    a.policy.display()
                );
                "config"
            }
        },
    };
    let seeds: Vec<u64> = (0..a.seeds as u64).map(|k| a.first_seed + k).collect();
    let report =
        evaluate_policy(&weights, &cfg, &seeds).with_context(|| format!("evaluating {}", a.policy.display()))?;
    if a.references {
        let baseline = evaluate_driver(&cfg, &seeds, Reference::Baseline)?;
        let standing = evaluate_driver(&cfg, &seeds, Reference::Standing)?;
        let random_caged = evaluate_driver(&cfg, &seeds, Reference::CagedRandom)?;
        let random = evaluate_driver(&cfg, &seeds, Reference::Random)?;
        let scripted_caged = evaluate_driver(&cfg, &seeds, Reference::CagedScripted)?;
        let all = serde_json::json!({
            "settings": settings,
            "policy": report,
            "baseline": baseline,
            "standing": standing,
            "random_caged": random_caged,
            "random": random,
            "scripted_caged": scripted_caged,
        });
        println!("{}", serde_json::to_string_pretty(&all)?);
    } else {
        let mut json = serde_json::to_value(&report)?;
        if let Some(o) = json.as_object_mut() {
            o.insert("settings".into(), settings.into());
        }
        println!("{}", serde_json::to_string_pretty(&json)?);
    }
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `stamp`.
#[derive(Args)]
pub struct StampArgs {
    /// The weight file to stamp.
    #[arg(long)]
    policy: PathBuf,
    /// The training config whose runtime settings (trajectory scaling and frame, safety
    /// limits, camera) the policy was trained with.
    #[arg(long, conflicts_with = "preset")]
    config: Option<PathBuf>,
    /// A named config instead: quick, quick-ppo, quick-trial, paper.
    #[arg(long)]
    preset: Option<String>,
    /// Where to write the stamped file (default: over --policy).
    #[arg(long)]
    out: Option<PathBuf>,
}

/// Runs `stamp`: records a config's runtime settings in a weight file (format version 4), so
/// the node and `eval` run the policy with them without being told.
pub fn stamp(a: StampArgs) -> Result<ExitCode> {
    let Some(cfg) = training_config(a.config.as_deref(), a.preset.as_deref())? else {
        anyhow::bail!("give --config FILE or --preset NAME: the settings the policy was trained with")
    };
    let weights = std::fs::read(&a.policy).with_context(|| format!("reading {}", a.policy.display()))?;
    let aligned = egodrive_shared::weights::AlignedBytes::from_slice(&weights);
    let file = egodrive_shared::WeightFile::parse(aligned.as_bytes())
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.policy.display()))?;
    let stamped = egodrive_shared::weights::restamp(&file, Some(cfg.runtime_settings()))
        .map_err(|e| anyhow::anyhow!("{}: {e}", a.policy.display()))?;
    let out = a.out.unwrap_or(a.policy);
    std::fs::write(&out, &stamped).with_context(|| format!("writing {}", out.display()))?;
    println!("{}: {} bytes, runtime settings recorded", out.display(), stamped.len());
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `bench exploration`.
#[derive(Args)]
pub struct BenchExplorationArgs {
    /// Training preset whose start (network, log σ, noise correlations, simulator, limits) is
    /// measured.
    #[arg(long, default_value = "quick-ppo")]
    preset: String,
    /// Decisions per agent.
    #[arg(long, default_value_t = 400)]
    steps: usize,
    /// Replaces the preset's log σ at the start (`ppo.initial_log_std`).
    #[arg(long, allow_hyphen_values = true)]
    log_std: Option<f32>,
    /// Replaces the preset's `ppo.knot_noise_length`.
    #[arg(long)]
    knot_noise_length: Option<f32>,
    /// Replaces the preset's `ppo.noise_correlation`.
    #[arg(long)]
    noise_correlation: Option<f32>,
    /// Replaces the preset's `ppo.lateral_noise_growth`.
    #[arg(long)]
    lateral_noise_growth: Option<f32>,
    /// Replaces the preset's `sim.trajectory.lateral_frame`: `ego`, `lane` or `lane-targets`.
    #[arg(long)]
    lateral_frame: Option<String>,
}

/// Runs `bench exploration`, printing JSON.
pub fn bench_exploration(a: BenchExplorationArgs) -> Result<ExitCode> {
    let mut cfg = egodrive_ppo::TrainConfig::preset(a.preset.parse()?);
    if a.log_std.is_some() {
        cfg.ppo.initial_log_std = a.log_std;
    }
    if let Some(l) = a.knot_noise_length {
        cfg.ppo.knot_noise_length = l;
    }
    if let Some(r) = a.noise_correlation {
        cfg.ppo.noise_correlation = r;
    }
    if let Some(g) = a.lateral_noise_growth {
        cfg.ppo.lateral_noise_growth = g;
    }
    if let Some(f) = &a.lateral_frame {
        cfg.sim.trajectory.lateral_frame =
            serde_json::from_value(serde_json::json!(f)).map_err(|e| anyhow::anyhow!("--lateral-frame {f:?}: {e}"))?;
    }
    cfg.check()?;
    let kept = egodrive_ppo::bench::exploration_kept(&cfg, a.steps)?;
    let frame = cfg.sim.trajectory.lateral_frame.name();
    println!(
        "{}",
        serde_json::to_string_pretty(&serde_json::json!({ "preset": a.preset, "lateral_frame": frame, "kept": kept }))?
    );
    Ok(ExitCode::SUCCESS)
}

/// Arguments of `bench ppo`.
#[derive(Args)]
pub struct BenchPpoArgs {
    /// Network and sim of this preset: quick-ppo (the quick network with the paper's
    /// image-only input and one plan, as bench/ppo_update.py builds it), quick, paper.
    #[arg(long, default_value = "quick-ppo")]
    preset: String,
    /// Minibatch size of the update probe.
    #[arg(long, default_value_t = 256)]
    batch: usize,
    /// Data-parallel shards (threads) of each minibatch, in the update and the training probe;
    /// default: the preset's `ppo.learner_shards`.
    #[arg(long)]
    shards: Option<usize>,
    /// Timed minibatch updates.
    #[arg(long, default_value_t = 20)]
    iterations: usize,
    /// Training updates of the end-to-end probe (0: skip it).
    #[arg(long, default_value_t = 3)]
    updates: usize,
}

/// Runs `bench ppo`, printing JSON.
pub fn bench_ppo(a: BenchPpoArgs) -> Result<ExitCode> {
    let mut cfg = egodrive_ppo::TrainConfig::preset(a.preset.parse()?);
    let shards = a.shards.unwrap_or(cfg.ppo.learner_shards);
    if shards == 0 || shards > a.batch {
        anyhow::bail!("--shards must be between 1 and --batch ({}), not {shards}", a.batch);
    }
    // The end-to-end probe trains with the same shard count.
    cfg.ppo.learner_shards = shards;
    let update = egodrive_ppo::bench::update_throughput(&cfg.network, a.batch, shards, a.iterations, cfg.seed);
    let training = if a.updates > 0 { Some(egodrive_ppo::bench::training_throughput(&cfg, a.updates)?) } else { None };
    let out = serde_json::json!({ "preset": a.preset, "update": update, "training": training });
    println!("{}", serde_json::to_string_pretty(&out)?);
    Ok(ExitCode::SUCCESS)
}
