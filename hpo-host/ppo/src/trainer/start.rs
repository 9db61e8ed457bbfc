//! The network a run starts from: a fresh one, `init_policy`, the DAgger stage's fit, or (on
//! resume) the checkpoint's weights, and the anchor its PPO is held near.

use burn::prelude::*;
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{NetworkShape, WeightFile};

use super::Checkpoint;
use crate::config::TrainConfig;
use crate::error::TrainError;
use crate::model::ActorCritic;

/// Whether a run needs the policy it starts from (`init_policy` or the DAgger fit): a fresh
/// run starts from it, and a resumed one, which continues from its checkpoint, needs it again
/// only as the anchor.
pub fn needs_start_policy(cfg: &TrainConfig, resuming: bool) -> bool {
    !resuming || cfg.ppo.anchor_weight > 0.0
}

/// The network to train and the anchor (the network the run started from, for
/// `ppo.anchor_weight`). `pretrained` is the `[dagger]` stage's fit, required when the config
/// has that stage and the run needs its start policy.
pub(crate) fn models(
    cfg: &TrainConfig,
    resume: Option<&Checkpoint>,
    pretrained: Option<&[u8]>,
    device: &Device,
) -> Result<(ActorCritic, ActorCritic), TrainError> {
    // A fresh network of three plans starts as keep, change left, change right.
    let mut model = ActorCritic::init(&cfg.network, cfg.seed, device).with_manoeuvres(cfg.sim.trajectory.lateral_range);
    let start_needed = needs_start_policy(cfg, resume.is_some());
    if let (true, Some(path)) = (start_needed, &cfg.init_policy) {
        model = initial_model(path, &cfg.network, device)?;
    }
    if let (true, Some(_)) = (start_needed, &cfg.dagger) {
        let bytes = pretrained.ok_or_else(|| {
            TrainError::Dagger("the run has a [dagger] stage but no fitted policy to start from".into())
        })?;
        model = model_of(bytes, &cfg.network, device)
            .map_err(|reason| TrainError::Dagger(format!("the fitted policy is refused: {reason}")))?;
    }
    if let (true, Some(l)) = (start_needed, cfg.ppo.initial_log_std) {
        model = model.with_log_std(l, device);
    }
    // The noise profile shapes a fresh network's exploration; a start policy keeps its own σ
    // (unless `initial_log_std` replaces it, above).
    let p = &cfg.ppo;
    let fresh = cfg.init_policy.is_none() && cfg.dagger.is_none();
    if start_needed && fresh && (p.lateral_noise_growth > 0.0 || p.initial_speed_log_std.is_some()) {
        let lateral = p.initial_log_std.unwrap_or(crate::model::INITIAL_LOG_STD);
        let speed = p.initial_speed_log_std.unwrap_or(lateral);
        model = model.with_log_std_profile(lateral, p.lateral_noise_growth, speed, device);
    }
    let anchor = model.clone();
    if let Some(c) = resume {
        let aligned = AlignedBytes::from_slice(&c.weights);
        let file = WeightFile::parse(&aligned)
            .map_err(|e| TrainError::Checkpoint(format!("its weights are refused: {e:?}")))?;
        if file.shape() != &cfg.network {
            return Err(TrainError::Checkpoint("its network shape differs from the config's".into()));
        }
        model = ActorCritic::from_weight_file(&file, device);
    }
    Ok((model, anchor))
}

/// The model of the weight file at `path`, refused unless it parses and has `shape`.
fn initial_model(path: &std::path::Path, shape: &NetworkShape, device: &Device) -> Result<ActorCritic, TrainError> {
    let refuse = |reason: String| TrainError::InitPolicy { path: path.to_owned(), reason };
    let bytes = std::fs::read(path).map_err(|e| refuse(e.to_string()))?;
    model_of(&bytes, shape, device).map_err(refuse)
}

/// The model of the weight file `bytes`, refused (with why) unless it parses and has `shape`.
fn model_of(bytes: &[u8], shape: &NetworkShape, device: &Device) -> Result<ActorCritic, String> {
    let aligned = AlignedBytes::from_slice(bytes);
    let file = WeightFile::parse(&aligned).map_err(|e| format!("not a valid weight file: {e:?}"))?;
    if file.shape() != shape {
        return Err(format!("its network shape {:?} differs from the config's {shape:?}", file.shape()));
    }
    Ok(ActorCritic::from_weight_file(&file, device))
}
