//! One update's experience: the agents act through the runtime (sampled, with the trainer's
//! noise), and their steps are cut into segments with bootstrapped returns and advantages.

use egodrive_runtime::{Mode, Runtime};
use egodrive_shared::dims::ACTION_DIM;
use egodrive_shared::{Command, Observation, SafetyFlags, SafetyRule};
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;

use crate::buffer::{Boundary, Experience, Segmenter, Step};
use crate::config::{PlanChoice, TrainConfig};
use crate::error::TrainError;
use crate::exploration::{ChoiceDraws, ExplorationNoise};
use crate::imitation::Expert;
use crate::input::{ego_input, network_input};
use crate::rollout::Rollout;
use crate::value_norm::ValueNorm;

/// Mixed into the stream seed for the choice draws' generator.
const CHOICE_STREAM: u64 = 0x636f_6963_655f_7631;

/// What one update collected.
pub(crate) struct Collected {
    /// Complete segments, at least `ppo.buffer()` experiences.
    pub buffer: Vec<Experience>,
    /// Returns of the episodes that ended.
    pub returns: Vec<f32>,
    /// Their lengths, in decisions.
    pub lengths: Vec<f32>,
    /// Decisions the controller rejected.
    pub rejects: u64,
    /// Decisions the cage intervened on.
    pub interventions: u64,
    /// Decisions made.
    pub decisions: u64,
    /// Distances along the track of the episodes that ended, m.
    pub distances: Vec<f32>,
    /// Their full laps.
    pub laps: Vec<f32>,
    /// Episodes that ended in a collision.
    pub collisions: u64,
    /// Episodes that ended off the road.
    pub off_roads: u64,
}

/// What collection carries from update to update: open segments, the noise of running
/// episodes (an episode's noise does not restart at an update boundary), the plan-choice
/// draws and the imitation expert.
pub(crate) struct Collector<'c> {
    cfg: &'c TrainConfig,
    seg: Segmenter,
    noise: ExplorationNoise,
    choices: ChoiceDraws,
    choice_rng: ChaCha8Rng,
    expert: Option<Expert>,
    sample_choice: bool,
}

impl<'c> Collector<'c> {
    /// A collector for `rollout`'s agents, its streams seeded from `stream_seed`.
    pub(crate) fn new(cfg: &'c TrainConfig, rollout: &dyn Rollout, stream_seed: u64) -> Result<Self, TrainError> {
        let p = &cfg.ppo;
        let n = rollout.agents();
        let expert = cfg.imitation.as_ref().map(|i| Expert::new(i.expert(), cfg.sim.trajectory));
        if expert.is_some() && rollout.world().is_none() {
            return Err(TrainError::ImitationNeedsWorld);
        }
        Ok(Self {
            cfg,
            seg: Segmenter::new(n, p.time_horizon, p.gamma, p.lambda),
            noise: ExplorationNoise::new(n, p.noise_correlation).with_knot_correlation(p.knot_noise_length),
            choices: ChoiceDraws::new(n, p.choice_correlation),
            // The choice draws come from a stream of their own, so a run that does not sample
            // its plan draws exactly what it did before the option existed.
            choice_rng: ChaCha8Rng::seed_from_u64(stream_seed ^ CHOICE_STREAM),
            expert,
            sample_choice: cfg.network.plans > 1 && p.plan_choice == PlanChoice::Sampled,
        })
    }

    /// Whether the runtime draws the plan of a network of several plans (`ppo.plan_choice`).
    pub(crate) fn samples_choice(&self) -> bool {
        self.sample_choice
    }

    /// The steps still in open segments (the next update's buffer takes them).
    pub(crate) fn open_steps_mut(&mut self) -> impl Iterator<Item = &mut Step> {
        self.seg.open_steps_mut()
    }

    /// Steps every agent through `rt` until the buffer holds `ppo.buffer()` experiences.
    pub(crate) fn collect(
        &mut self,
        rollout: &mut dyn Rollout,
        rt: &mut Runtime,
        rng: &mut ChaCha8Rng,
        env_steps: &mut u64,
        norm: &ValueNorm,
    ) -> Result<Collected, TrainError> {
        let (cfg, p) = (self.cfg, &self.cfg.ppo);
        let d = cfg.network.downsample as usize;
        let n = rollout.agents();
        let buffer_size = p.buffer();
        let mut out = Collected {
            buffer: Vec::with_capacity(buffer_size + n * p.time_horizon),
            returns: vec![],
            lengths: vec![],
            rejects: 0,
            interventions: 0,
            decisions: 0,
            distances: vec![],
            laps: vec![],
            collisions: 0,
            off_roads: 0,
        };
        let lap = egodrive_sim::Track::new(cfg.sim.track).lap_length();
        // The critic's outputs in reward units (`ppo.value_normalization`).
        let value_of = |rt: &mut Runtime, obs: &Observation| {
            let mut c = Command::default();
            rt.step(obs, Mode::Deterministic, obs.header.timestamp_ns, &mut c);
            norm.denormalize(c.policy.value)
        };
        while out.buffer.len() < buffer_size {
            let inputs: Vec<(Vec<u8>, Vec<f32>)> = rollout
                .observations()
                .iter()
                .map(|obs| (network_input(obs, d), ego_input(obs, cfg.network.ego_inputs as usize)))
                .collect();
            // Labelled on the state the observations show, before the step.
            let labels: Vec<Option<[f32; ACTION_DIM]>> = match (&mut self.expert, rollout.world()) {
                (Some(e), Some(world)) => (0..n).map(|i| Some(e.label(world, i))).collect(),
                _ => vec![None; n],
            };
            let eps = self.noise.next(rng);
            let drawn: Vec<Option<f32>> = match self.sample_choice {
                true => self.choices.next(&mut self.choice_rng).iter().copied().map(Some).collect(),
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
            let (cmds, steps) = rollout.act_and_step(rt, &modes)?;
            let (cmds, steps) = (cmds.to_vec(), steps.to_vec());
            *env_steps += n as u64;
            for (i, (((st, (input, ego)), cmd), expert_action)) in
                steps.iter().zip(inputs).zip(&cmds).zip(labels).enumerate()
            {
                out.decisions += 1;
                if cmd.safety.flags.is_intervention() {
                    out.interventions += 1;
                }
                if !st.controller.is_accepted() {
                    out.rejects += 1;
                }
                let boundary = if st.terminated {
                    Boundary::Terminal
                } else if st.truncated {
                    let fin =
                        st.final_observation.as_deref().ok_or(TrainError::MissingFinalObservation { agent: i })?;
                    Boundary::TimeOut(value_of(rt, fin))
                } else {
                    Boundary::Continue
                };
                let cuts = matches!(boundary, Boundary::Continue) && self.seg.open_len(i) + 1 >= p.time_horizon;
                let next_value = match rollout.observations().get(i) {
                    Some(next) if cuts => value_of(rt, next),
                    _ => 0.0,
                };
                if st.done() {
                    self.noise.restart(i);
                    self.choices.restart(i);
                    out.returns.push(st.episode_return);
                    out.lengths.push(st.episode_steps as f32);
                    out.distances.push((st.laps_completed as f32 + st.lap_progress) * lap);
                    out.laps.push(st.laps_completed as f32);
                    out.collisions += u64::from(st.collided);
                    out.off_roads += u64::from(st.off_road);
                }
                let c = &cmd.policy;
                let step = Step {
                    input,
                    ego,
                    action: c.raw_action,
                    log_prob: c.log_prob,
                    mean: c.mean,
                    value: norm.denormalize(c.value),
                    reward: learning_reward(st.reward, cmd.safety.flags, p.corridor_penalty),
                    expert_action,
                    choice: drawn.get(i).copied().flatten(),
                    chosen: None,
                };
                self.seg.push(i, step, boundary, next_value, &mut out.buffer);
            }
        }
        Ok(out)
    }
}

/// The reward PPO learns from: the simulator's `reward`, less `corridor_penalty` where the
/// cage's corridor rule acted on the command (`ppo.corridor_penalty`).
fn learning_reward(reward: f32, safety: SafetyFlags, corridor_penalty: f32) -> f32 {
    if safety.contains(SafetyRule::Corridor) { reward - corridor_penalty } else { reward }
}

#[cfg(test)]
mod tests {
    use super::*;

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
