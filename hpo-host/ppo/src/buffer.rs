//! Experience: per-agent trajectory segments cut at the time horizon or the episode's end,
//! turned into advantages and value targets, and gathered into the update buffer.

use egodrive_shared::dims::ACTION_DIM;

use crate::gae::{SegmentEnd, gae};

/// One decision of one agent, as the learner needs it.
#[derive(Debug, Clone, PartialEq)]
pub struct Step {
    /// Network input: downsampled RGB bytes, CHW.
    pub input: Vec<u8>,
    /// The network's ego inputs ([`ego_input`](crate::input::ego_input)); empty for a
    /// network without.
    pub ego: Vec<f32>,
    /// Raw action taken (before the safety cage's clamp).
    pub action: [f32; ACTION_DIM],
    /// Per-dimension log-probability when acting.
    pub log_prob: [f32; ACTION_DIM],
    /// The knots of the plan the runtime drove (the command's `policy.mean`).
    pub mean: [f32; ACTION_DIM],
    /// Critic value when acting.
    pub value: f32,
    /// Reward received.
    pub reward: f32,
    /// The scripted expert's action for this decision's state, when imitation is on.
    pub expert_action: Option<[f32; ACTION_DIM]>,
    /// The uniform draw the runtime picked the plan with (`ppo.plan_choice = "sampled"`).
    pub choice: Option<f32>,
    /// The plan that draw picked and its log-probability under the network that acted,
    /// found before the update ([`Learner::scores`](crate::learner::Learner::scores)).
    pub chosen: Option<(usize, f32)>,
}

/// A step with its learning targets, ready for the update.
#[derive(Debug, Clone, PartialEq)]
pub struct Experience {
    /// The step.
    pub step: Step,
    /// GAE advantage (normalised over the buffer before the update).
    pub advantage: f32,
    /// λ-return.
    pub target: f32,
}

/// Why an agent's step ended its segment, if it did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Boundary {
    /// The episode goes on and the horizon is not reached.
    Continue,
    /// The episode terminated.
    Terminal,
    /// The episode timed out; the value of its final observation.
    TimeOut(f32),
}

/// Accumulates each agent's steps and cuts segments (ML-Agents `time_horizon`).
#[derive(Debug)]
pub struct Segmenter {
    open: Vec<Vec<Step>>,
    horizon: usize,
    gamma: f32,
    lambda: f32,
}

impl Segmenter {
    /// One open segment per agent.
    pub fn new(agents: usize, horizon: usize, gamma: f32, lambda: f32) -> Self {
        Self { open: vec![Vec::new(); agents], horizon: horizon.max(1), gamma, lambda }
    }

    /// Records `step` for `agent`. `next_value` is V of the agent's next observation (used
    /// when the horizon cuts the segment). Finished segments go to `out`.
    pub fn push(&mut self, agent: usize, step: Step, boundary: Boundary, next_value: f32, out: &mut Vec<Experience>) {
        let Some(open) = self.open.get_mut(agent) else { return };
        open.push(step);
        let end = match boundary {
            Boundary::Terminal => Some(SegmentEnd::Terminal),
            Boundary::TimeOut(v) => Some(SegmentEnd::TimeOut(v)),
            Boundary::Continue if open.len() >= self.horizon => Some(SegmentEnd::HorizonCut(next_value)),
            Boundary::Continue => None,
        };
        if let Some(end) = end {
            let steps = std::mem::take(open);
            let rewards: Vec<f32> = steps.iter().map(|s| s.reward).collect();
            let values: Vec<f32> = steps.iter().map(|s| s.value).collect();
            let (adv, ret) = gae(&rewards, &values, end, self.gamma, self.lambda);
            out.extend(steps.into_iter().zip(adv).zip(ret).map(|((step, advantage), target)| Experience {
                step,
                advantage,
                target,
            }));
        }
    }

    /// Steps in `agent`'s open segment.
    pub fn open_len(&self, agent: usize) -> usize {
        self.open.get(agent).map_or(0, Vec::len)
    }

    /// The steps held in open segments, which the next update's buffer will take.
    pub fn open_steps_mut(&mut self) -> impl Iterator<Item = &mut Step> {
        self.open.iter_mut().flatten()
    }

    /// Steps held in open segments.
    pub fn pending(&self) -> usize {
        self.open.iter().map(Vec::len).sum()
    }
}

/// Normalises advantages to zero mean and unit variance over `buffer` (ML-Agents).
pub fn normalise_advantages(buffer: &mut [Experience]) {
    let n = buffer.len() as f64;
    if n < 2.0 {
        return;
    }
    let mean = buffer.iter().map(|e| e.advantage as f64).sum::<f64>() / n;
    let var = buffer.iter().map(|e| (e.advantage as f64 - mean).powi(2)).sum::<f64>() / n;
    let std = var.sqrt() + 1e-8;
    for e in buffer {
        e.advantage = ((e.advantage as f64 - mean) / std) as f32;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn step(reward: f32, value: f32) -> Step {
        Step {
            input: vec![],
            ego: vec![],
            action: [0.0; ACTION_DIM],
            log_prob: [0.0; ACTION_DIM],
            mean: [0.0; ACTION_DIM],
            value,
            reward,
            expert_action: None,
            choice: None,
            chosen: None,
        }
    }

    #[test]
    fn the_horizon_cuts_and_bootstraps_with_the_next_value() {
        let mut seg = Segmenter::new(2, 2, 0.9, 0.5);
        let mut out = vec![];
        seg.push(0, step(1.0, 1.0), Boundary::Continue, 2.0, &mut out);
        assert!(out.is_empty());
        seg.push(0, step(1.0, 2.0), Boundary::Continue, 3.0, &mut out);
        let (adv, _) = gae(&[1.0, 1.0], &[1.0, 2.0], SegmentEnd::HorizonCut(3.0), 0.9, 0.5);
        assert_eq!(out.iter().map(|e| e.advantage).collect::<Vec<_>>(), adv);
        assert_eq!(seg.pending(), 0);
    }

    #[test]
    fn terminal_and_time_out_end_a_segment_early() {
        let mut seg = Segmenter::new(2, 100, 0.9, 0.5);
        let mut out = vec![];
        seg.push(1, step(1.0, 1.0), Boundary::Continue, 0.5, &mut out);
        seg.push(1, step(-5.0, 0.5), Boundary::Terminal, 9.9, &mut out);
        assert_eq!(out.len(), 2);
        // Terminal: the last advantage is r − V, nothing bootstrapped.
        assert!((out[1].advantage - (-5.5)).abs() < 1e-6);
        seg.push(0, step(1.0, 1.0), Boundary::TimeOut(4.0), 9.9, &mut out);
        assert!((out[2].advantage - (1.0 + 0.9 * 4.0 - 1.0)).abs() < 1e-6);
    }

    #[test]
    fn advantages_are_normalised_over_the_buffer() {
        let mut b: Vec<Experience> = [1.0f32, 2.0, 3.0, 6.0]
            .iter()
            .map(|a| Experience { step: step(0.0, 0.0), advantage: *a, target: 0.0 })
            .collect();
        normalise_advantages(&mut b);
        let mean: f32 = b.iter().map(|e| e.advantage).sum::<f32>() / 4.0;
        let var: f32 = b.iter().map(|e| e.advantage * e.advantage).sum::<f32>() / 4.0;
        assert!(mean.abs() < 1e-6 && (var - 1.0).abs() < 1e-5);
    }
}
