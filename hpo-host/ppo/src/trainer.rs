//! The PPO loop: rollouts through the runtime, segments, updates, schedules, early stop.
//!
//! Choices the paper leaves open, as made here (ML-Agents defaults unless noted):
//! - ratio per action dimension, each clipped (switch: `ppo.ratio = "joint"`);
//! - advantages normalised over the whole buffer before the epochs;
//! - no gradient clipping (ML-Agents has none);
//! - observations scaled to [0, 1] (byte / 255), nothing else;
//! - the sampled action is stored unclamped (the log-probability is of what was sampled);
//!   the runtime's safety cage clamps what is executed;
//! - a final minibatch smaller than half a batch is dropped;
//! - a network of three plans (`network.plans = 3`): the ratio is that of the plan the runtime
//!   drove, its best-scoring one or the one it swapped in around an obstacle, found as the plan
//!   nearest the knots the command carries (`model::driven_plan`). By default the runtime
//!   drives the best-scoring plan, a choice with no probability, and the scores get no
//!   gradient, so a fresh network's keep plan stays first (`ActorCritic::with_manoeuvres`)
//!   and a fine-tuned one keeps the scores it was fitted with. With
//!   `ppo.plan_choice = "sampled"` the runtime draws the plan from softmax of the scores by
//!   the trainer's uniform draw (held from decision to decision, `ppo.choice_correlation`);
//!   before the update the trainer finds from the acting network's scores the plan each
//!   draw picked and its probability (`choose_plans`), and the learner adds that choice's
//!   ratio as a 13th column of the per-dimension surrogate and its entropy to the bonus, as
//!   ML-Agents does for a hybrid action. The knots' ratio stays that of the plan driven,
//!   which differs from the one drawn where the runtime swapped a blocked plan out (the
//!   swap is then part of the world the choice acted in).

use burn::prelude::*;
use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata};
use egodrive_shared::{Command, Observation, SafetyFlags, SafetyRule};
use egodrive_shared::{NetworkShape, WeightFile};
use rand::SeedableRng;
use rand::seq::SliceRandom;
use rand_chacha::ChaCha8Rng;

use crate::buffer::{Boundary, Experience, Segmenter, Step, normalise_advantages};
use crate::config::{PlanChoice, TrainConfig};
use crate::exploration::{ChoiceDraws, ExplorationNoise};
use crate::imitation::Expert;
use crate::learner::{Learner, Minibatch, StepSettings};
use crate::model::ActorCritic;
use crate::rollout::{InProcess, Rollout};
use crate::schedule::LinearSchedule;

/// Why training could not run.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    /// The config was refused.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// The simulator refused its config or a step.
    #[error("simulator: {0}")]
    Sim(#[from] egodrive_sim::SimError),
    /// The exported policy did not encode.
    #[error("exporting the policy: {0}")]
    Export(#[from] egodrive_shared::weights::EncodeError),
    /// The runtime refused the exported policy.
    #[error("the runtime refused the exported policy: {0}")]
    Runtime(egodrive_runtime::LoadError),
    /// A checkpoint to resume from cannot be used.
    #[error("the checkpoint cannot be resumed: {0}")]
    Checkpoint(String),
    /// The policy to start from (`init_policy`) cannot be used.
    #[error("init_policy {path}: {reason}")]
    InitPolicy {
        /// The weight file.
        path: std::path::PathBuf,
        /// Why it is refused.
        reason: String,
    },
    /// The iceoryx2 transport to the simulator and node failed (`--transport ipc`).
    #[error("transport: {0}")]
    Transport(#[from] egodrive_ipc::IpcError),
    /// A minibatch did not match the network (a bug, reported rather than a panic).
    #[error("learner: {0}")]
    Shape(#[from] crate::learner::ShapeError),
    /// Imitation needs the simulated world in this process (a scripted expert reads it).
    #[error("imitation needs the in-process simulator; this rollout does not expose its world")]
    ImitationNeedsWorld,
    /// The DAgger stage failed.
    #[error("dagger: {0}")]
    Dagger(String),
    /// A truncated step came without its final observation.
    #[error("a truncated episode of agent {agent} carried no final observation")]
    MissingFinalObservation {
        /// The agent.
        agent: usize,
    },
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct TrainReport {
    /// One row per update.
    pub metrics: Vec<UpdateMetrics>,
    /// Best objective: the mean return of the most recent `ppo.objective_episodes` episodes
    /// (the study's objective: the paper's best mean episode return, pooled over updates).
    pub best_return: f32,
    /// The update that reached it.
    pub best_update: usize,
    /// The weight file of the policy that collected that update's episodes (the newest of
    /// the pooled ones).
    pub best_policy: Vec<u8>,
    /// The weight file after the last update.
    pub final_policy: Vec<u8>,
    /// Whether early stopping ended the run.
    pub stopped_early: bool,
}

/// Where a run stands after an update: enough to continue it after a kill.
///
/// A resumed run continues the update count, the schedules, the best-so-far and the early
/// stop from here, with the network's weights as they were. Two things restart: Adam's
/// moment estimates (they start from zero again, as at the first update) and the agents'
/// episodes (the simulator and the noise are re-seeded from the run's seed and this update).
/// So a resumed run is a valid continuation, not a bit-identical replay of an unbroken one.
#[derive(Debug, Clone, serde::Serialize, serde::Deserialize)]
pub struct Checkpoint {
    /// The next update to run.
    pub next_update: usize,
    /// Environment steps so far.
    pub env_steps: u64,
    /// Updates since the best return last improved.
    pub since_best: usize,
    /// Best objective so far.
    pub best_return: f32,
    /// The update that reached it.
    pub best_update: usize,
    /// Every update's metrics so far.
    pub metrics: Vec<UpdateMetrics>,
    /// The current weights, in the runtime's weight-file format.
    pub weights: Vec<u8>,
    /// The best update's weights.
    pub best_policy: Vec<u8>,
}

/// Mixed into the stream seed for the choice draws' generator.
const CHOICE_STREAM: u64 = 0x636f_6963_655f_7631;

/// For each of `steps` with a choice draw and no choice found yet: the plan the runtime picked
/// with it and that plan's log-probability, from the scores of the network that acted (the
/// learner's, before the update), by the runtime's own rule
/// (`egodrive_runtime::policy::drawn_plan`). The trainer passes the update's buffer and the
/// steps still in open segments, which the next update's buffer takes after the network has
/// changed: each step's choice is found with the network that made it.
fn choose_plans<'a>(
    learner: &Learner,
    steps: impl Iterator<Item = &'a mut Step>,
    side: usize,
    chunk: usize,
    plans: usize,
) -> Result<(), TrainError> {
    let mut todo: Vec<&mut Step> = steps.filter(|st| st.choice.is_some() && st.chosen.is_none()).collect();
    let mut other = 0usize;
    for part in todo.chunks_mut(chunk.max(1)) {
        let mut batch = Minibatch::with_capacity(part.len(), side);
        for st in part.iter() {
            batch.push(&st.input, &st.action, &st.log_prob, 0.0, 0.0, st.value);
            batch.push_ego(&st.ego);
        }
        let scores = learner.scores(&batch)?;
        for (st, row) in part.iter_mut().zip(scores.chunks(plans.max(1))) {
            st.chosen = st.choice.map(|u| choice_of(row, u));
            if st.chosen.is_some_and(|(plan, _)| plan != egodrive_runtime::policy::best_plan(row) as usize) {
                other += 1;
            }
        }
    }
    log::info!("plan choice: {other} of {} decisions drew a plan other than the best-scoring one", todo.len());
    Ok(())
}

/// The plan a choice draw `u` picks under `scores`, by the runtime's rule
/// (`egodrive_runtime::policy::drawn_plan`), and its log-probability under softmax(`scores`).
pub fn choice_of(scores: &[f32], u: f32) -> (usize, f32) {
    let plan = egodrive_runtime::policy::drawn_plan(scores, u) as usize;
    let top = scores.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    let log_total = scores.iter().map(|s| f64::from(s - top).exp()).sum::<f64>().ln();
    let log_prob = f64::from(scores.get(plan).copied().unwrap_or(top) - top) - log_total;
    (plan, log_prob as f32)
}

/// The seed of the simulator and noise streams of a run resumed at `update`.
pub fn resume_seed(seed: u64, update: usize) -> u64 {
    // SplitMix64 finaliser: resumed streams are unrelated to the first one and to each other.
    let mut z = seed ^ (update as u64).wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One row of the per-update metrics.
#[derive(Debug, Clone, Default, PartialEq, serde::Serialize, serde::Deserialize)]
#[allow(missing_docs)] // each field is the metric its name says; units in the CSV header
pub struct UpdateMetrics {
    pub update: usize,
    pub env_steps: u64,
    pub episodes: usize,
    pub mean_return: f32,
    pub std_return: f32,
    pub max_return: f32,
    pub mean_length: f32,
    pub policy_loss: f32,
    pub value_loss: f32,
    pub entropy: f32,
    pub approx_kl: f32,
    pub clip_fraction: f32,
    pub learning_rate: f64,
    pub beta: f64,
    pub epsilon: f64,
    pub reject_rate: f32,
    pub intervention_rate: f32,
    pub steps_per_second: f32,
    /// The imitation term (before its weight) averaged over the update's minibatches; 0 when
    /// imitation is off.
    #[serde(default)]
    pub imitation_loss: f32,
    /// The imitation term's weight in this update.
    #[serde(default)]
    pub imitation_weight: f32,
    /// The objective after this update: the mean return of the most recent
    /// `ppo.objective_episodes` episodes ([`recent_return`]); NaN in rows written before it was.
    #[serde(default = "not_measured")]
    pub objective: f32,
}

fn not_measured() -> f32 {
    f32::NAN
}

/// The mean return of the most recent episodes in `metrics`: those of the latest updates, back
/// until at least `episodes` are pooled (all of them when fewer ended). NaN when none ended.
///
/// Pooled from each update's mean and episode count, so a resumed run, whose checkpoint holds
/// the metrics, continues the same objective.
pub fn recent_return(metrics: &[UpdateMetrics], episodes: usize) -> f32 {
    let (mut sum, mut count) = (0.0f64, 0usize);
    for m in metrics.iter().rev() {
        if count >= episodes {
            break;
        }
        if m.episodes > 0 && m.mean_return.is_finite() {
            sum += f64::from(m.mean_return) * m.episodes as f64;
            count += m.episodes;
        }
    }
    if count == 0 { f32::NAN } else { (sum / count as f64) as f32 }
}

/// CHW bytes of the network input (nearest-neighbour downsampling, like the runtime).
pub fn network_input(obs: &Observation, downsample: usize) -> Vec<u8> {
    let d = downsample.max(1);
    let side = 84 / d;
    let mut out = vec![0u8; 3 * side * side];
    for r in 0..side {
        for c in 0..side {
            let rgb = obs.image.rgb(r * d + d / 2, c * d + d / 2).unwrap_or([0; 3]);
            for ch in 0..3 {
                out[ch * side * side + r * side + c] = rgb[ch];
            }
        }
    }
    out
}

/// The network's ego inputs for `obs`: the first `ego_inputs` of `EgoState::features`, as
/// the runtime joins them (none for the paper's image-only network).
pub fn ego_input(obs: &Observation, ego_inputs: usize) -> Vec<f32> {
    obs.ego.features().into_iter().take(ego_inputs).collect()
}

/// The reward PPO learns from: the simulator's `reward`, less `corridor_penalty` where the
/// cage's corridor rule acted on the command (`ppo.corridor_penalty`).
fn learning_reward(reward: f32, safety: SafetyFlags, corridor_penalty: f32) -> f32 {
    if safety.contains(SafetyRule::Corridor) { reward - corridor_penalty } else { reward }
}

/// The imitation term's weight at `update`: 0 without imitation and during the critic
/// warm-up, whose updates train the critic alone; the decay counts from the first update
/// after it.
fn imitation_weight(cfg: &TrainConfig, update: usize) -> f32 {
    let warmup = cfg.ppo.critic_warmup_updates;
    match &cfg.imitation {
        Some(i) if update >= warmup => i.weight_at(update - warmup),
        _ => 0.0,
    }
}

/// Trains a policy with `cfg` in this process; `on_update` sees each update's metrics as they come.
pub fn train(cfg: &TrainConfig, mut on_update: impl FnMut(&UpdateMetrics)) -> Result<TrainReport, TrainError> {
    cfg.check()?;
    let mut rollout = InProcess::new(cfg.sim.clone())?;
    train_with(cfg, &mut rollout, None, |m, _| on_update(m))
}

/// Whether a run needs the policy it starts from (`init_policy` or the DAgger fit): a fresh
/// run starts from it, and a resumed one, which continues from its checkpoint, needs it again
/// only as the anchor.
pub fn needs_start_policy(cfg: &TrainConfig, resuming: bool) -> bool {
    !resuming || cfg.ppo.anchor_weight > 0.0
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

/// Trains a policy with `cfg` on the experience of `rollout` (in-process or over a
/// transport), from scratch or from `resume`; after each update `on_update` sees its
/// metrics and the checkpoint to persist.
pub fn train_with(
    cfg: &TrainConfig,
    rollout: &mut dyn Rollout,
    resume: Option<Checkpoint>,
    on_update: impl FnMut(&UpdateMetrics, &Checkpoint),
) -> Result<TrainReport, TrainError> {
    train_from(cfg, rollout, resume, None, on_update)
}

/// [`train_with`], with the PPO stage of a run with a `[dagger]` section starting from
/// `pretrained`, the weight file of that stage's fit ([`crate::dagger::pretrain`]), instead of
/// fitting it here (a run folder keeps it, so a resumed run need not fit it again).
pub fn train_from(
    cfg: &TrainConfig,
    rollout: &mut dyn Rollout,
    resume: Option<Checkpoint>,
    pretrained: Option<&[u8]>,
    mut on_update: impl FnMut(&UpdateMetrics, &Checkpoint),
) -> Result<TrainReport, TrainError> {
    cfg.check()?;
    let device = Device::flex().autodiff();
    let start = resume.as_ref().map_or(0, |c| c.next_update);
    let stream_seed = if start == 0 { cfg.seed } else { resume_seed(cfg.seed, start) };
    let mut rng = ChaCha8Rng::seed_from_u64(stream_seed);
    // A fresh network of three plans starts as keep, change left, change right.
    let mut model =
        ActorCritic::init(&cfg.network, cfg.seed, &device).with_manoeuvres(cfg.sim.trajectory.lateral_range);
    let start_needed = needs_start_policy(cfg, resume.is_some());
    if let (true, Some(path)) = (start_needed, &cfg.init_policy) {
        model = initial_model(path, &cfg.network, &device)?;
    }
    if let (true, Some(d)) = (start_needed, &cfg.dagger) {
        let fitted;
        let bytes = match pretrained {
            Some(b) => b,
            None => {
                fitted = crate::dagger::pretrain(cfg, d, |_| {})?;
                &fitted
            }
        };
        model = model_of(bytes, &cfg.network, &device)
            .map_err(|reason| TrainError::Dagger(format!("the fitted policy is refused: {reason}")))?;
    }
    if let (true, Some(l)) = (start_needed, cfg.ppo.initial_log_std) {
        model = model.with_log_std(l, &device);
    }
    let anchor = model.clone();
    if let Some(c) = &resume {
        let aligned = AlignedBytes::from_slice(&c.weights);
        let file = WeightFile::parse(&aligned)
            .map_err(|e| TrainError::Checkpoint(format!("its weights are refused: {e:?}")))?;
        if file.shape() != &cfg.network {
            return Err(TrainError::Checkpoint("its network shape differs from the config's".into()));
        }
        model = ActorCritic::from_weight_file(&file, &device);
    }
    rollout.reset(stream_seed)?;
    let rt_cfg = RuntimeConfig { trajectory: cfg.sim.trajectory, limits: cfg.limits, camera: cfg.sim.camera };
    let p = &cfg.ppo;
    let total = p.max_updates as u64;
    let lr = LinearSchedule { start: p.learning_rate, end: 1e-10, steps: total };
    let beta = LinearSchedule { start: p.beta, end: 1e-5, steps: total };
    let eps = LinearSchedule { start: p.epsilon, end: 0.1, steps: total };
    let d = cfg.network.downsample as usize;
    let side = cfg.network.input_side();
    let n = rollout.agents();
    let buffer_size = p.buffer();
    // Each sample's ratio is that of the plan the runtime drove (`model::driven_plan`).
    let several_plans = cfg.network.plans > 1;
    let mut seg = Segmenter::new(n, p.time_horizon, p.gamma, p.lambda);
    let mut report = TrainReport {
        metrics: vec![],
        best_return: f32::NEG_INFINITY,
        best_update: 0,
        best_policy: vec![],
        final_policy: vec![],
        stopped_early: false,
    };
    let mut env_steps = 0u64;
    let mut since_best = 0;
    if let Some(c) = resume {
        (report.metrics, report.best_return, report.best_update, report.best_policy) =
            (c.metrics, c.best_return, c.best_update, c.best_policy);
        (env_steps, since_best) = (c.env_steps, c.since_best);
    }
    let export = |model: &ActorCritic, update: usize| {
        model.valid().to_weight_file(
            &cfg.network,
            &PolicyMetadata {
                run_id: format!("ppo-seed-{}", cfg.seed),
                seed: cfg.seed,
                update: update as u32,
                hyperparameters: vec![
                    ("batch_size".into(), p.batch_size as f64),
                    ("buffer_size".into(), buffer_size as f64),
                    ("time_horizon".into(), p.time_horizon as f64),
                    ("gamma".into(), p.gamma as f64),
                    ("lambda".into(), p.lambda as f64),
                    ("num_epoch".into(), p.num_epoch as f64),
                    ("learning_rate".into(), p.learning_rate),
                    ("beta".into(), p.beta),
                    ("epsilon".into(), p.epsilon),
                ],
            },
        )
    };
    let mut learner =
        Learner::new(model, p.adam_epsilon, p.learner_shards, side, &device).with_anchor(&anchor, p.anchor_weight);
    let mut policy_bytes = export(learner.model(), start)?;
    // Carried across updates: an episode's noise does not restart at an update boundary.
    let mut noise = ExplorationNoise::new(n, p.noise_correlation).with_knot_correlation(p.knot_noise_length);
    // The choice draws come from a stream of their own, so a run that does not sample its
    // plan draws exactly what it did before the option existed.
    let sample_choice = several_plans && p.plan_choice == PlanChoice::Sampled;
    let mut choices = ChoiceDraws::new(n, p.choice_correlation);
    let mut choice_rng = ChaCha8Rng::seed_from_u64(stream_seed ^ CHOICE_STREAM);
    let mut expert = cfg.imitation.as_ref().map(|i| Expert::new(i.expert(), cfg.sim.trajectory));
    if expert.is_some() && rollout.world().is_none() {
        return Err(TrainError::ImitationNeedsWorld);
    }
    for update in start..p.max_updates {
        let started = std::time::Instant::now();
        let weights = AlignedBytes::from_slice(&policy_bytes);
        let mut rt = Runtime::new(&weights, rt_cfg).map_err(TrainError::Runtime)?;
        rollout.load_policy(&policy_bytes)?;
        let mut buffer: Vec<Experience> = Vec::with_capacity(buffer_size + n * p.time_horizon);
        let (mut returns, mut lengths) = (vec![], vec![]);
        let (mut rejects, mut interventions, mut decisions) = (0u64, 0u64, 0u64);
        let value_of = |rt: &mut Runtime, obs: &Observation| {
            let mut c = Command::default();
            rt.step(obs, Mode::Deterministic, obs.header.timestamp_ns, &mut c);
            c.policy.value
        };
        while buffer.len() < buffer_size {
            let inputs: Vec<(Vec<u8>, Vec<f32>)> = rollout
                .observations()
                .iter()
                .map(|obs| (network_input(obs, d), ego_input(obs, cfg.network.ego_inputs as usize)))
                .collect();
            // Labelled on the state the observations show, before the step.
            let labels: Vec<Option<[f32; ACTION_DIM]>> = match (&mut expert, rollout.world()) {
                (Some(e), Some(world)) => (0..n).map(|i| Some(e.label(world, i))).collect(),
                _ => vec![None; n],
            };
            let eps = noise.next(&mut rng);
            let drawn: Vec<Option<f32>> = match sample_choice {
                true => choices.next(&mut choice_rng).iter().copied().map(Some).collect(),
                false => vec![None; n],
            };
            let modes: Vec<Mode> = eps
                .iter()
                .zip(&drawn)
                .map(|(z, u)| match u {
                    Some(choice) => Mode::SampledChoice { noise: *z, choice: *choice },
                    None => Mode::Sampled(*z),
                })
                .collect();
            let (cmds, steps) = rollout.act_and_step(&mut rt, &modes)?;
            let (cmds, steps) = (cmds.to_vec(), steps.to_vec());
            env_steps += n as u64;
            for (i, (((st, (input, ego)), cmd), expert_action)) in
                steps.iter().zip(inputs).zip(&cmds).zip(labels).enumerate()
            {
                decisions += 1;
                if cmd.safety.flags.is_intervention() {
                    interventions += 1;
                }
                if !st.controller.is_accepted() {
                    rejects += 1;
                }
                let boundary = if st.terminated {
                    Boundary::Terminal
                } else if st.truncated {
                    let fin =
                        st.final_observation.as_deref().ok_or(TrainError::MissingFinalObservation { agent: i })?;
                    Boundary::TimeOut(value_of(&mut rt, fin))
                } else {
                    Boundary::Continue
                };
                let cuts = matches!(boundary, Boundary::Continue) && seg.open_len(i) + 1 >= p.time_horizon;
                let next_value = match rollout.observations().get(i) {
                    Some(next) if cuts => value_of(&mut rt, next),
                    _ => 0.0,
                };
                if st.done() {
                    noise.restart(i);
                    choices.restart(i);
                    returns.push(st.episode_return);
                    lengths.push(st.episode_steps as f32);
                }
                let c = &cmd.policy;
                let step = Step {
                    input,
                    ego,
                    action: c.raw_action,
                    log_prob: c.log_prob,
                    mean: c.mean,
                    value: c.value,
                    reward: learning_reward(st.reward, cmd.safety.flags, p.corridor_penalty),
                    expert_action,
                    choice: drawn.get(i).copied().flatten(),
                    chosen: None,
                };
                seg.push(i, step, boundary, next_value, &mut buffer);
            }
        }
        normalise_advantages(&mut buffer);
        if sample_choice {
            let steps = buffer.iter_mut().map(|e| &mut e.step).chain(seg.open_steps_mut());
            choose_plans(&learner, steps, side, p.batch_size, cfg.network.plans as usize)?;
        }
        let (lr_now, beta_now, eps_now) = (lr.at(update as u64), beta.at(update as u64), eps.at(update as u64));
        let settings = StepSettings {
            learning_rate: lr_now,
            epsilon: eps_now as f32,
            beta: beta_now as f32,
            ratio: p.ratio,
            critic_only: update < p.critic_warmup_updates,
            imitation_weight: imitation_weight(cfg, update),
        };
        let mut idx: Vec<usize> = (0..buffer.len()).collect();
        let mut sums = [0.0f32; 6];
        let mut batches = 0.0f32;
        for _ in 0..p.num_epoch {
            idx.shuffle(&mut rng);
            for chunk in idx.chunks(p.batch_size) {
                if chunk.len() < p.batch_size.div_ceil(2) {
                    continue;
                }
                let mut minibatch = Minibatch::with_capacity(chunk.len(), side);
                for e in chunk.iter().filter_map(|&k| buffer.get(k)) {
                    let st = &e.step;
                    minibatch.push(&st.input, &st.action, &st.log_prob, e.advantage, e.target, st.value);
                    minibatch.push_ego(&st.ego);
                    if several_plans {
                        minibatch.push_driven(&st.mean);
                    }
                    if let Some((plan, log_prob)) = st.chosen {
                        minibatch.push_chosen(plan, log_prob);
                    }
                    if let Some(a) = &st.expert_action {
                        minibatch.push_expert_action(a);
                    }
                }
                let loss = learner.step(&minibatch, settings)?;
                let parts = [loss.policy, loss.value, loss.entropy, loss.approx_kl, loss.clip_fraction, loss.imitation];
                for (s, v) in sums.iter_mut().zip(parts) {
                    *s += v;
                }
                batches += 1.0;
            }
        }
        let [pl, vl, ent, kl, cf, il] = sums.map(|s| s / batches.max(1.0));
        let mean = |v: &[f32]| if v.is_empty() { f32::NAN } else { v.iter().sum::<f32>() / v.len() as f32 };
        let mr = mean(&returns);
        let sr = if returns.len() > 1 {
            (returns.iter().map(|r| (r - mr).powi(2)).sum::<f32>() / returns.len() as f32).sqrt()
        } else {
            0.0
        };
        let m = UpdateMetrics {
            update,
            env_steps,
            episodes: returns.len(),
            mean_return: mr,
            std_return: sr,
            max_return: returns.iter().copied().fold(f32::NEG_INFINITY, f32::max),
            mean_length: mean(&lengths),
            policy_loss: pl,
            value_loss: vl,
            entropy: ent,
            approx_kl: kl,
            clip_fraction: cf,
            learning_rate: lr_now,
            beta: beta_now,
            epsilon: eps_now,
            reject_rate: rejects as f32 / decisions.max(1) as f32,
            intervention_rate: interventions as f32 / decisions.max(1) as f32,
            steps_per_second: buffer.len() as f32 / started.elapsed().as_secs_f32(),
            imitation_loss: il,
            imitation_weight: settings.imitation_weight,
            objective: f32::NAN,
        };
        report.metrics.push(m);
        let objective = recent_return(&report.metrics, p.objective_episodes);
        if let Some(last) = report.metrics.last_mut() {
            last.objective = objective;
        }
        log::info!("update {update}: mean return {mr:.2} over {} episodes, objective {objective:.2}", returns.len());
        if objective.is_finite() && objective > report.best_return {
            (report.best_return, report.best_update, report.best_policy) = (objective, update, policy_bytes);
            since_best = 0;
        } else {
            since_best += 1;
        }
        policy_bytes = export(learner.model(), update + 1)?;
        let checkpoint = Checkpoint {
            next_update: update + 1,
            env_steps,
            since_best,
            best_return: report.best_return,
            best_update: report.best_update,
            metrics: report.metrics.clone(),
            weights: policy_bytes.clone(),
            best_policy: report.best_policy.clone(),
        };
        if let Some(last) = report.metrics.last() {
            on_update(last, &checkpoint);
        }
        if since_best >= p.patience {
            report.stopped_early = true;
            break;
        }
    }
    report.final_policy = policy_bytes;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Rows of (mean return, episodes), one per update.
    fn rows(updates: &[(f32, usize)]) -> Vec<UpdateMetrics> {
        updates
            .iter()
            .enumerate()
            .map(|(update, &(mean_return, episodes))| UpdateMetrics {
                update,
                mean_return,
                episodes,
                ..Default::default()
            })
            .collect()
    }

    #[test]
    fn the_objective_pools_the_latest_updates_episodes() {
        let m = rows(&[(10.0, 2), (100.0, 1), (f32::NAN, 0), (40.0, 4)]);
        // One episode: the last update's mean, as the paper's per-update objective.
        assert_eq!(recent_return(&m, 1), 40.0);
        // Five: back over the update with no episode to the one of 100: (4·40 + 100) / 5.
        assert_eq!(recent_return(&m, 5), 52.0);
        // More than ended: all of them, (2·10 + 100 + 4·40) / 7.
        assert_eq!(recent_return(&m, 50), 40.0);
        // A fluke update of 6 episodes moves the objective by about a quarter of its excess.
        let fluke = rows(&[(100.0, 10), (100.0, 10), (190.0, 6), (105.0, 10)]);
        let pooled = recent_return(&fluke, 25);
        assert!((pooled - (1050.0 + 1140.0 + 1000.0) / 26.0).abs() < 1e-4, "{pooled}");
        assert!(pooled < 123.0);
        assert!(recent_return(&rows(&[(f32::NAN, 0)]), 50).is_nan());
        assert!(recent_return(&[], 50).is_nan());
    }

    #[test]
    fn only_the_corridor_rule_is_charged() {
        let mut corridor = SafetyFlags::NONE;
        corridor.insert(SafetyRule::Corridor);
        corridor.insert(SafetyRule::JerkLimit);
        let mut obstacle = SafetyFlags::NONE;
        obstacle.insert(SafetyRule::Obstacle);
        assert_eq!(learning_reward(1.5, corridor, 0.25), 1.25);
        assert_eq!(learning_reward(1.5, obstacle, 0.25), 1.5);
        assert_eq!(learning_reward(1.5, SafetyFlags::NONE, 0.25), 1.5);
        // No charge (the default) leaves the simulator's reward bit for bit.
        assert_eq!(learning_reward(-0.0f32, corridor, 0.0).to_bits(), (-0.0f32).to_bits());
    }
}
