//! Episode statistics of a driver: lap completion, collisions and returns.

use egodrive_shared::SafetyRule;

use crate::drivers::Driver;
use crate::env::VecEnv;
use crate::error::SimError;

/// Number of safety-cage rules, the length of [`EpisodeRecord::safety_rules`].
pub const SAFETY_RULES: usize = SafetyRule::ALL.len();

/// How one episode went.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct EpisodeRecord {
    /// Seed of the reset it started from.
    pub seed: u64,
    /// Agent index.
    pub agent: usize,
    /// Decisions it lasted.
    pub steps: u32,
    /// Its return (sum of rewards).
    pub total_return: f32,
    /// Decision at which it completed its first full lap, if it did, before any collision
    /// or off-road.
    pub lap_step: Option<u32>,
    /// It ended in a collision.
    pub collided: bool,
    /// It ended off the road.
    pub off_road: bool,
    /// It ended standing still (stalled).
    pub stalled: bool,
    /// Trajectories the controller rejected.
    pub rejections: u32,
    /// Full laps completed in the episode.
    pub laps: u32,
    /// Distance driven along the track in the episode, m (net progress; a lap is the
    /// track's length). Shows how far short of a lap an episode ended.
    pub distance: f32,
    /// Mean disturbance rating D ∈ [0, 10] of the episode's decisions (comfort; 0 is best).
    pub mean_disturbance: f32,
    /// Decisions in which each safety-cage rule acted on the driver's command, in
    /// [`SafetyRule::ALL`] order (all zero for drivers that bypass the cage).
    pub safety_rules: [u32; SAFETY_RULES],
    /// Decisions in which any rule but [`SafetyRule::ActionClamped`] acted (clamping the
    /// action into range is routine; the training metrics count interventions the same way).
    pub interventions: u32,
}

/// Episodes of a driver and their summary.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct EvalSummary {
    /// Every recorded episode.
    pub episodes: Vec<EpisodeRecord>,
}

impl EvalSummary {
    /// Share of episodes that completed a full lap without collision or leaving the road.
    pub fn lap_completion_rate(&self) -> f32 {
        self.share(|e| e.lap_step.is_some())
    }

    /// Share of episodes that ended in a collision.
    pub fn collision_rate(&self) -> f32 {
        self.share(|e| e.collided)
    }

    /// Share of episodes that ended off the road.
    pub fn off_road_rate(&self) -> f32 {
        self.share(|e| e.off_road)
    }

    /// Share of episodes that ended stalled.
    pub fn stall_rate(&self) -> f32 {
        self.share(|e| e.stalled)
    }

    /// Mean episode return.
    pub fn mean_return(&self) -> f32 {
        if self.episodes.is_empty() {
            return 0.0;
        }
        self.episodes.iter().map(|e| e.total_return).sum::<f32>() / self.episodes.len() as f32
    }

    /// Mean distance driven along the track per episode, m.
    pub fn mean_distance(&self) -> f32 {
        if self.episodes.is_empty() {
            return 0.0;
        }
        self.episodes.iter().map(|e| e.distance).sum::<f32>() / self.episodes.len() as f32
    }

    /// Share of decisions whose trajectory the controller rejected.
    pub fn rejection_rate(&self) -> f32 {
        let steps: u64 = self.episodes.iter().map(|e| e.steps as u64).sum();
        let rejected: u64 = self.episodes.iter().map(|e| e.rejections as u64).sum();
        if steps == 0 { 0.0 } else { rejected as f32 / steps as f32 }
    }

    /// Share of decisions in which the safety cage intervened ([`SafetyFlags::is_intervention`]).
    ///
    /// [`SafetyFlags::is_intervention`]: egodrive_shared::SafetyFlags::is_intervention
    pub fn intervention_rate(&self) -> f32 {
        self.decision_share(|e| e.interventions)
    }

    /// Share of decisions in which `rule` acted.
    pub fn rule_rate(&self, rule: SafetyRule) -> f32 {
        // `SafetyRule::ALL` is in bit order: a rule's index is its bit's position.
        let index = (rule as u32).trailing_zeros() as usize;
        self.decision_share(|e| e.safety_rules.get(index).copied().unwrap_or(0))
    }

    fn decision_share(&self, count: impl Fn(&EpisodeRecord) -> u32) -> f32 {
        let steps: u64 = self.episodes.iter().map(|e| e.steps as u64).sum();
        let counted: u64 = self.episodes.iter().map(|e| count(e) as u64).sum();
        if steps == 0 { 0.0 } else { counted as f32 / steps as f32 }
    }

    fn share(&self, f: impl Fn(&EpisodeRecord) -> bool) -> f32 {
        if self.episodes.is_empty() {
            return 0.0;
        }
        self.episodes.iter().filter(|e| f(e)).count() as f32 / self.episodes.len() as f32
    }
}

/// How far [`evaluate`] follows each episode.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Horizon {
    /// To its end (collision, off-road, stall or time-out): returns are full episode returns.
    #[default]
    FullEpisode,
    /// To its end or its first completed lap, whichever comes first: enough to judge lap
    /// completion in less time; returns are then returns up to that point.
    FirstLap,
}

/// Runs the first episode of every agent after `env.reset(seed)` for each seed, with
/// `driver` acting for all agents (agents whose episode ended keep driving in new episodes
/// until every agent's first episode is recorded).
pub fn evaluate(env: &mut VecEnv, driver: &mut dyn Driver, seeds: &[u64]) -> Result<EvalSummary, SimError> {
    evaluate_to(env, driver, seeds, Horizon::FullEpisode)
}

/// [`evaluate`] with a choice of how far to follow each episode.
pub fn evaluate_to(
    env: &mut VecEnv,
    driver: &mut dyn Driver,
    seeds: &[u64],
    horizon: Horizon,
) -> Result<EvalSummary, SimError> {
    let mut summary = EvalSummary::default();
    let n = env.len();
    for &seed in seeds {
        env.reset(seed);
        let mut done = vec![false; n];
        let mut lap_step: Vec<Option<u32>> = vec![None; n];
        let mut disturbance = vec![0.0f64; n];
        let mut distance = vec![0.0f64; n];
        let mut rules = vec![[0u32; SAFETY_RULES]; n];
        let mut interventions = vec![0u32; n];
        while done.iter().any(|d| !d) {
            let commands = driver.commands(env);
            let steps = env.step(&commands)?;
            for (i, (step, command)) in steps.iter().zip(&commands).enumerate() {
                if done[i] {
                    continue;
                }
                let flags = command.safety.flags;
                for (count, rule) in rules[i].iter_mut().zip(SafetyRule::ALL) {
                    *count += u32::from(flags.contains(rule));
                }
                interventions[i] += u32::from(flags.is_intervention());
                disturbance[i] += step.disturbance as f64;
                distance[i] += step.progress as f64;
                let clean = !step.collided && !step.off_road;
                if lap_step[i].is_none() && step.laps_completed >= 1 && clean {
                    lap_step[i] = Some(step.episode_steps);
                }
                let lap_done = horizon == Horizon::FirstLap && lap_step[i].is_some();
                if step.done() || lap_done {
                    done[i] = true;
                    summary.episodes.push(EpisodeRecord {
                        seed,
                        agent: i,
                        steps: step.episode_steps,
                        total_return: step.episode_return,
                        lap_step: lap_step[i],
                        collided: step.collided,
                        off_road: step.off_road,
                        stalled: step.stalled,
                        rejections: step.episode_rejections,
                        laps: step.laps_completed,
                        distance: distance[i] as f32,
                        mean_disturbance: (disturbance[i] / step.episode_steps.max(1) as f64) as f32,
                        safety_rules: rules[i],
                        interventions: interventions[i],
                    });
                }
            }
        }
    }
    Ok(summary)
}
