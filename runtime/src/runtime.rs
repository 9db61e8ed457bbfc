//! [`Runtime`]: weights validated once at load, then an infallible `step`.

use egodrive_shared::dims::{ACTION_DIM, MAX_PLANS};
use egodrive_shared::{
    Command, CommandHeader, MESSAGE_VERSION, Observation, PolicyOutput, SafetyReport, SafetyRule, Trajectory,
    WeightError, WeightFile,
};

use crate::policy::{Forward, Policy, Scratch, drawn_plan};
use crate::safety::{Outcome, SafetyCage};

/// ½·ln(2π), the Gaussian log-density's constant.
const HALF_LN_TAU: f32 = 0.918_938_5;

/// Everything the runtime is configured with besides its weights: the shared
/// [`RuntimeSettings`](egodrive_shared::RuntimeSettings), which a weight file records as what
/// its policy was trained with ([`WeightHeader::settings`](egodrive_shared::WeightHeader)).
pub type RuntimeConfig = egodrive_shared::RuntimeSettings;

/// How the action is chosen.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Mode {
    /// The policy's mean (deployment).
    Deterministic,
    /// mean + σ·ε with the caller's standard-normal draws ε (training): the runtime stays
    /// pure and replayable.
    Sampled([f32; ACTION_DIM]),
    /// As `Sampled`, and for a network of several plans the plan drawn too, from softmax of
    /// the plans' scores by the caller's uniform draw `choice` ∈ [0, 1)
    /// ([`drawn_plan`](crate::policy::drawn_plan)), rather than the best-scoring one: the
    /// choice is then an action PPO can learn (training with `ppo.plan_choice = "sampled"`).
    /// A network of one plan acts as in `Sampled`.
    SampledChoice {
        /// ε, one per action dimension.
        noise: [f32; ACTION_DIM],
        /// The uniform draw that picks the plan.
        choice: f32,
    },
}

/// What one step did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Status {
    /// The policy's trajectory went out untouched.
    Nominal,
    /// A safety rule changed the trajectory (see the command's report).
    Intervened,
    /// The minimum-risk manoeuvre went out.
    MinimumRisk,
}

/// Why the runtime could not be created.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LoadError {
    /// The weight file was refused.
    Weights(WeightError),
    /// The trajectory config has a non-finite or non-positive value.
    TrajectoryConfig,
    /// The safety limits have a non-finite or non-positive value.
    SafetyLimits,
    /// The camera model is not usable (non-finite, or field of view outside (0, π)).
    Camera,
}

impl From<WeightError> for LoadError {
    fn from(e: WeightError) -> Self {
        LoadError::Weights(e)
    }
}

impl core::fmt::Display for LoadError {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        match self {
            LoadError::Weights(e) => write!(f, "{e}"),
            LoadError::TrajectoryConfig => {
                write!(f, "trajectory config has a non-finite or non-positive value, or an unknown lateral frame")
            }
            LoadError::SafetyLimits => write!(f, "safety limits have a non-finite or non-positive value"),
            LoadError::Camera => write!(f, "camera model is not usable"),
        }
    }
}

/// The deployed policy: network, trajectory expansion and safety cage, with all memory
/// inside the struct. Create once (weights validated), then [`Runtime::step`] every decision.
#[derive(Clone)]
pub struct Runtime<'w> {
    policy: Policy<'w>,
    cage: SafetyCage,
    scratch: Scratch,
    policy_id: u32,
}

impl core::fmt::Debug for Runtime<'_> {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        f.debug_struct("Runtime")
            .field("policy", &self.policy)
            .field("policy_id", &self.policy_id)
            .finish_non_exhaustive()
    }
}

impl<'w> Runtime<'w> {
    /// Validates `weights` (which must start 16-byte aligned) and `config`, and borrows the
    /// tensors in place.
    pub fn new(weights: &'w [u8], config: RuntimeConfig) -> Result<Self, LoadError> {
        if !config.trajectory.is_valid() {
            return Err(LoadError::TrajectoryConfig);
        }
        if !config.limits.is_valid() {
            return Err(LoadError::SafetyLimits);
        }
        let c = &config.camera;
        let camera_ok = [c.hfov, c.height, c.pitch, c.forward_offset].iter().all(|v| v.is_finite())
            && c.hfov > 0.0
            && c.hfov < core::f32::consts::PI
            && c.height > 0.0;
        if !camera_ok {
            return Err(LoadError::Camera);
        }
        let file = WeightFile::parse(weights)?;
        log::debug!("egodrive runtime: loaded policy {:#010x}", file.crc());
        Ok(Self {
            policy: Policy::new(&file),
            cage: SafetyCage { limits: config.limits, camera: config.camera, trajectory: config.trajectory },
            scratch: Scratch::new(),
            policy_id: file.crc(),
        })
    }

    /// The CRC-32 of the loaded weight file.
    pub fn policy_id(&self) -> u32 {
        self.policy_id
    }

    /// The safety cage in use.
    pub fn cage(&self) -> &SafetyCage {
        &self.cage
    }

    /// One decision: validate the observation, run the policy, expand the trajectory and
    /// apply the safety cage. Never fails and never panics; bad input yields the
    /// minimum-risk manoeuvre. `now_ns` is the caller's clock, on the observation's clock.
    pub fn step(&mut self, obs: &Observation, mode: Mode, now_ns: u64, cmd: &mut Command) -> Status {
        cmd.header = CommandHeader {
            version: MESSAGE_VERSION,
            agent: obs.header.agent,
            sequence: obs.header.sequence,
            timestamp_ns: obs.header.timestamp_ns,
            policy_id: self.policy_id,
            reserved: 0,
        };
        cmd.safety = SafetyReport::default();
        cmd.policy = PolicyOutput::default();
        if let Err(rule) = self.cage.check_input(obs, now_ns) {
            let (traj, _) = self.cage.fallback(rule, &obs.ego, &mut cmd.safety);
            cmd.trajectory = traj;
            return Status::MinimumRisk;
        }
        let mut fwd = self.policy.forward(&obs.image, &obs.ego, &mut self.scratch);
        let noise = match mode {
            Mode::Deterministic => [0.0; ACTION_DIM],
            Mode::Sampled(eps) => eps,
            Mode::SampledChoice { noise, choice } => {
                let plans = (self.policy.shape().plans as usize).min(MAX_PLANS);
                if plans > 1 {
                    fwd.plan = drawn_plan(fwd.scores.get(..plans).unwrap_or(&[]), choice);
                    fwd.mean = fwd.plans.get(fwd.plan as usize).copied().unwrap_or(fwd.mean);
                }
                noise
            }
        };
        let p = &mut cmd.policy;
        p.mean = fwd.mean;
        p.log_std = fwd.log_std;
        p.value = fwd.value;
        p.raw_action = sampled(&fwd.mean, &fwd.log_std, &noise);
        for ((lp, eps), log_std) in p.log_prob.iter_mut().zip(noise).zip(fwd.log_std) {
            *lp = -0.5 * eps * eps - log_std - HALF_LN_TAU;
        }
        let (mut traj, mut outcome) = self.cage.apply(&p.raw_action, obs, &mut cmd.safety);
        if outcome != Outcome::MinimumRisk
            && cmd.safety.flags.contains(SafetyRule::Obstacle)
            && let Some((knots, raw, (t, _, mut report))) = self.around_obstacle(&fwd, &noise, obs)
        {
            p.mean = knots;
            p.raw_action = raw;
            report.flags.insert(SafetyRule::OtherPlan);
            cmd.safety = report;
            (traj, outcome) = (t, Outcome::Intervened);
        }
        cmd.trajectory = traj;
        match outcome {
            Outcome::Nominal => Status::Nominal,
            Outcome::Intervened => Status::Intervened,
            Outcome::MinimumRisk => Status::MinimumRisk,
        }
    }
}

impl Runtime<'_> {
    /// For a network of several plans whose chosen plan stops for an obstacle: the
    /// best-scoring other plan that needs neither a stop nor a bend and leaves room for the
    /// obstacles in view to move on ([`SafetyCage::leaves_room`]), as its knots, its action
    /// and what the cage made of it. None for a network of one plan, or where no other plan
    /// is clean.
    ///
    /// Why only then: holding the network's own lane changes to that room as well halved
    /// the laps (docs/lap-target.md, "The runtime drives around"), and a plan that is not
    /// blocked needs no second opinion.
    fn around_obstacle(&self, fwd: &Forward, noise: &[f32; ACTION_DIM], obs: &Observation) -> Option<Swap> {
        let plans = (self.policy.shape().plans as usize).min(MAX_PLANS);
        if plans < 2 {
            return None;
        }
        let score = |k: &usize| fwd.scores.get(*k).copied().unwrap_or(f32::NEG_INFINITY);
        // Best score first, the first of equal scores first (as the choice itself); a
        // selection rather than a sort, so that no panic path links into the ECU image.
        let mut tried = [false; MAX_PLANS];
        if let Some(t) = tried.get_mut(fwd.plan as usize) {
            *t = true;
        }
        (1..plans).find_map(|_| {
            let k = (0..plans)
                .filter(|k| !tried.get(*k).copied().unwrap_or(true))
                .min_by(|a, b| score(b).total_cmp(&score(a)))?;
            if let Some(t) = tried.get_mut(k) {
                *t = true;
            }
            let knots = *fwd.plans.get(k)?;
            let raw = sampled(&knots, &fwd.log_std, noise);
            let mut report = SafetyReport::default();
            let (traj, outcome) = self.cage.apply(&raw, obs, &mut report);
            let clean = outcome != Outcome::MinimumRisk
                && !report.flags.contains(SafetyRule::Obstacle)
                && !report.flags.contains(SafetyRule::Corridor)
                && self.cage.leaves_room(&traj, &obs.image, obs.ego.speed);
            clean.then_some((knots, raw, (traj, outcome, report)))
        })
    }
}

/// A plan swapped in by [`Runtime::around_obstacle`]: its knots, its action, and the cage's
/// trajectory, outcome and report for it.
type Swap = ([f32; ACTION_DIM], [f32; ACTION_DIM], (Trajectory, Outcome, SafetyReport));

/// mean + σ·ε, the action sampled mode drives (ε = 0: the mean).
fn sampled(mean: &[f32; ACTION_DIM], log_std: &[f32; ACTION_DIM], eps: &[f32; ACTION_DIM]) -> [f32; ACTION_DIM] {
    core::array::from_fn(|i| {
        let (m, l, e) = (mean.get(i), log_std.get(i), eps.get(i));
        m.copied().unwrap_or(0.0) + libm::expf(l.copied().unwrap_or(0.0)) * e.copied().unwrap_or(0.0)
    })
}
