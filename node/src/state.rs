//! What the node keeps per agent across steps and policies: pending observations, the
//! trainer's draws, and each agent's last observation for the watchdog.

use std::time::{Duration, Instant};

use egodrive_ipc::payload::NOISE_CHOICE;
use egodrive_ipc::{Frame, Ipc, MAX_AGENTS, NoiseV1, ObservationV1};
use egodrive_runtime::Mode;
use egodrive_shared::dims::IMAGE_LEN;
use egodrive_shared::{EgoState, Observation, SegmentationImage};
use iceoryx2::sample::Sample;

use crate::options::{NodeStats, NoiseSource};

/// An observation sample, borrowed from the subscriber (shared memory).
pub(crate) type ObservationSample = Sample<Ipc, ObservationV1, ()>;

/// One agent's buffers, allocated when the agent is first seen and reused every step.
pub(crate) struct AgentSlot {
    /// Arrival of the unanswered observation in `pending`; `None` when there is none.
    pub(crate) pending_at: Option<Instant>,
    /// An observation kept past its sample: it waits for its noise, or another sample was
    /// queued behind it when it was received (the newest for the agent wins).
    pub(crate) pending: Box<ObservationV1>,
    /// The trainer's latest draws for this agent.
    pub(crate) noise: Option<NoiseV1>,
    /// Arrival of the last answered observation; `None` before the first.
    pub(crate) last_at: Option<Instant>,
    /// The last answered observation, for the watchdog's minimum-risk manoeuvre (while
    /// [`NodeState::answered`] holds this agent's sample, that sample is the newer one).
    pub(crate) last: Box<ObservationV1>,
}

impl AgentSlot {
    pub(crate) fn new() -> Self {
        let blank = || {
            let image = SegmentationImage { pixels: [0; IMAGE_LEN] };
            Box::new(ObservationV1 {
                frame: Frame::default(),
                observation: Observation::new(0, 0, 0, EgoState::default(), image),
            })
        };
        Self { pending_at: None, pending: blank(), noise: None, last_at: None, last: blank() }
    }

    /// The sampled mode of the trainer's draws for `obs`, if they came.
    pub(crate) fn draws_for(&self, obs: &ObservationV1) -> Option<Mode> {
        self.noise.filter(|z| z.frame == obs.frame).map(|z| match z.flags & NOISE_CHOICE {
            0 => Mode::Sampled(z.noise),
            _ => Mode::SampledChoice { noise: z.noise, choice: z.choice },
        })
    }
}

/// Per-agent state kept across policies.
#[derive(Default)]
pub struct NodeState {
    pub(crate) reset_id: u32,
    /// Indexed by agent, [`MAX_AGENTS`] long once the first observation arrived.
    pub(crate) agents: Vec<Option<AgentSlot>>,
    /// Agents with a pending observation.
    pub(crate) pending: usize,
    /// The sample answered last in place, still borrowed (one of the subscriber's borrowed
    /// samples; iceoryx2 keeps a sample valid after its publisher is gone): it is its
    /// agent's last observation until that agent's next one is answered (then it is simply
    /// dropped). It is copied into its slot only when another agent's sample takes its place
    /// or the watchdog fires. So a one-agent rig never copies an observation, nor does a
    /// many-agent one for the agent whose sample is the last of each drain.
    pub(crate) answered: Option<ObservationSample>,
    pub(crate) last_obs_at: Option<Instant>,
    pub(crate) last_watchdog: Option<Instant>,
    /// Counters.
    pub stats: NodeStats,
}

impl NodeState {
    /// The slot of `agent`, created on first sight (of its observation or its noise);
    /// `None` for an agent index the domain cannot carry (≥ [`MAX_AGENTS`]).
    pub(crate) fn slot(&mut self, agent: u32) -> Option<&mut AgentSlot> {
        let i = agent as usize;
        if i >= MAX_AGENTS {
            return None;
        }
        if self.agents.is_empty() {
            self.agents.resize_with(MAX_AGENTS, || None);
        }
        Some(self.agents[i].get_or_insert_with(AgentSlot::new))
    }

    /// Whether `obs` can be answered now, and how: `None` while its noise is missing.
    pub(crate) fn mode_for(&self, obs: &ObservationV1, noise: NoiseSource) -> Option<Mode> {
        match noise {
            NoiseSource::Deterministic => Some(Mode::Deterministic),
            NoiseSource::Trainer => self.agents.get(obs.frame.agent as usize)?.as_ref()?.draws_for(obs),
        }
    }

    /// Keeps a copy of `obs` as its agent's pending observation (replacing an older one).
    pub(crate) fn stash(&mut self, obs: &ObservationV1) {
        let Some(slot) = self.slot(obs.frame.agent) else { return };
        slot.pending.copy_from(obs);
        let now = Instant::now();
        let was_pending = slot.pending_at.replace(now).is_some();
        self.pending += usize::from(!was_pending);
        self.last_obs_at = Some(now);
    }

    /// How long until the watchdog is due (one deadline after both the last observation
    /// and the last stop); `None` before the first observation (or past the clock's range).
    pub(crate) fn watchdog_due_in(&self, deadline: Duration) -> Option<Duration> {
        let last_obs = self.last_obs_at?;
        let from = self.last_watchdog.map_or(last_obs, |w| w.max(last_obs));
        Some(from.checked_add(deadline)?.saturating_duration_since(Instant::now()))
    }

    /// Bookkeeping after `sample`, which `arrived` then, was answered in place (its
    /// command is sent).
    pub(crate) fn answered_in_place(&mut self, sample: ObservationSample, arrived: Instant) {
        self.last_obs_at = Some(arrived);
        let agent = sample.payload().frame.agent;
        if let Some(slot) = self.slot(agent) {
            slot.last_at = Some(arrived);
            // An older pending observation of the agent is superseded.
            if slot.pending_at.take().is_some() {
                self.pending -= 1;
            }
        }
        if let Some(older) = self.answered.replace(sample)
            && older.payload().frame.agent != agent
        {
            self.keep_last(&older);
        }
    }

    /// Copies the borrowed last answered sample into its slot and lets the sample go.
    pub(crate) fn release_answered(&mut self) {
        if let Some(sample) = self.answered.take() {
            self.keep_last(&sample);
        }
    }

    pub(crate) fn keep_last(&mut self, sample: &ObservationSample) {
        if let Some(slot) = self.slot(sample.payload().frame.agent) {
            slot.last.copy_from(sample.payload());
        }
    }

    /// Drops every pending observation (a reset began).
    pub(crate) fn clear_pending(&mut self) {
        for slot in self.agents.iter_mut().flatten() {
            slot.pending_at = None;
        }
        self.pending = 0;
    }
}
