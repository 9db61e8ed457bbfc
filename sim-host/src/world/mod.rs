//! [`World`]: the whole simulated state (track, cars, obstacles, clock) and the order of
//! the stages of one decision step.
//!
//! A step runs, for all agents together: the controller stage (offer each command), the
//! physics stage ([`physics`]: substeps, obstacle motion, contacts), the clock, the reward
//! stage ([`crate::reward`]), the spawn stage (obstacles passed or hit go ahead again, ended
//! episodes restart) and the observation stage (camera, then noise).

mod agent_step;
pub mod physics;

pub use agent_step::AgentStep;

use egodrive_shared::dims::TRAJECTORY_POINTS;
use egodrive_shared::{Command, EgoState, Observation, SegmentationImage, Trajectory};

use crate::camera::{Camera, ClassFrame, TaggedSolid};
use crate::config::{STALL_SPEED, SimConfig};
use crate::controller::{Controller, RejectReason};
use crate::noise::{self, NoiseStats};
use crate::obstacle::Obstacle;
use crate::reward::{self, RewardBreakdown, StepOutcome, disturbance_rating};
use crate::rng::{Purpose, SplitMix, stream};
use crate::spawn;
use crate::track::{Frenet, Pose, Track};
use crate::vehicle::VehicleState;
use physics::MotionReport;

/// Running totals of one agent's current episode.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EpisodeStats {
    /// Decisions so far.
    pub steps: u32,
    /// Sum of rewards so far.
    pub total_return: f32,
    /// Sum of each reward term so far.
    pub terms: RewardBreakdown,
    /// Progress along the track so far, m.
    pub progress: f32,
    /// Trajectories the controller rejected.
    pub rejections: u32,
    /// Consecutive decisions ended standing still.
    pub still_steps: u32,
}

/// One agent's car and bookkeeping.
#[derive(Debug, Clone, PartialEq)]
pub struct AgentState {
    /// The car.
    pub vehicle: VehicleState,
    /// Its controller.
    pub controller: Controller,
    /// Track coordinates of the body centre.
    pub frenet: Frenet,
    /// The current episode.
    pub episode: EpisodeStats,
    /// Sequence number of the current observation.
    pub sequence: u64,
    /// Frames rendered since the world's reset (seeds the noise).
    pub frames: u64,
    /// Episodes started since the world's reset (seeds the start pose).
    pub episodes: u64,
    /// The last trajectory offered, in world coordinates (for viewers), and whether it
    /// was accepted.
    pub last_offer: Option<([(f32, f32); TRAJECTORY_POINTS], bool)>,
    /// Perception noise of the current observation.
    pub last_noise: NoiseStats,
    spawn_rng: SplitMix,
}

/// The simulated proving ground with all its agents.
#[derive(Debug, Clone)]
pub struct World {
    config: SimConfig,
    track: Track,
    camera: Camera,
    seed: u64,
    time_ns: u64,
    agents: Vec<AgentState>,
    obstacles: Vec<Obstacle>,
    depth: Vec<f32>,
    clean: Box<ClassFrame>,
    noisy: Box<ClassFrame>,
    solids: Vec<TaggedSolid>,
}

impl World {
    /// A world for a validated `config`, reset with seed 0.
    pub fn new(config: SimConfig) -> Self {
        let track = Track::new(config.track);
        let camera = Camera::new(config.camera).with_supersampling(config.obstacle_supersampling);
        let mut world = Self {
            config,
            track,
            camera,
            seed: 0,
            time_ns: 0,
            agents: Vec::new(),
            obstacles: Vec::new(),
            depth: Vec::new(),
            clean: Box::default(),
            noisy: Box::default(),
            solids: Vec::new(),
        };
        world.reset(0);
        world
    }

    /// The configuration.
    pub fn config(&self) -> &SimConfig {
        &self.config
    }

    /// The track.
    pub fn track(&self) -> &Track {
        &self.track
    }

    /// The camera.
    pub fn camera(&self) -> &Camera {
        &self.camera
    }

    /// The agents.
    pub fn agents(&self) -> &[AgentState] {
        &self.agents
    }

    /// The obstacles (inactive ones wait off-track).
    pub fn obstacles(&self) -> &[Obstacle] {
        &self.obstacles
    }

    /// Simulation time, ns.
    pub fn time_ns(&self) -> u64 {
        self.time_ns
    }

    /// The seed of the last reset.
    pub fn seed(&self) -> u64 {
        self.seed
    }

    /// Restarts everything from `seed`: clock at 0, agents spread round the lap, obstacles
    /// spawned ahead of them.
    pub fn reset(&mut self, seed: u64) {
        self.seed = seed;
        self.time_ns = 0;
        let n = self.config.agents;
        let lap = self.track.lap_length();
        self.agents = (0..n)
            .map(|i| {
                let mut rng = stream(seed, Purpose::Start, i as u32, 0);
                let s = self.track.wrap(lap * i as f32 / n as f32 + rng.range(0.0, 10.0));
                let lane = rng.below(self.track.lanes() as u32) as usize;
                let mut agent = AgentState {
                    vehicle: VehicleState::default(),
                    controller: Controller::new(),
                    frenet: Frenet::default(),
                    episode: EpisodeStats::default(),
                    sequence: 0,
                    frames: 0,
                    episodes: 1,
                    last_offer: None,
                    last_noise: NoiseStats::default(),
                    spawn_rng: stream(seed, Purpose::Spawn, i as u32, 0),
                };
                self.place_agent(&mut agent, s, self.track.lane_offset(lane));
                agent
            })
            .collect();
        let kinds = spawn::obstacle_kinds(&self.config.obstacles);
        self.obstacles = (0..n)
            .flat_map(|owner| {
                kinds.iter().map(move |kind| Obstacle {
                    kind: *kind,
                    owner: owner as u32,
                    lane: 0,
                    at: Frenet::default(),
                    speed: 0.0,
                    current_speed: 0.0,
                    active: false,
                })
            })
            .collect();
        for i in 0..self.obstacles.len() {
            self.respawn_obstacle(i);
        }
    }

    fn place_agent(&self, agent: &mut AgentState, s: f32, d: f32) {
        let params = &self.config.vehicle;
        // The body centre sits on (s, d): the rear axle is half the body offset behind it.
        let centre_offset = 0.5 * (params.front_overhang - params.rear_overhang);
        let pose = self.track.pose(s - centre_offset, d);
        agent.vehicle = VehicleState::at(pose, self.config.initial_speed);
        agent.controller.clear_plan();
        let (cx, cy) = agent.vehicle.body_centre(params);
        agent.frenet = self.track.project(cx, cy);
        agent.episode = EpisodeStats::default();
        agent.last_offer = None;
    }

    fn agent_stations(&self) -> Vec<f32> {
        self.agents.iter().map(|a| a.frenet.s).collect()
    }

    fn respawn_obstacle(&mut self, index: usize) {
        let Some(owner) = self.obstacles.get(index).map(|o| o.owner as usize) else { return };
        let stations = self.agent_stations();
        let Some(agent) = self.agents.get_mut(owner) else { return };
        let owner_s = agent.frenet.s;
        spawn::respawn(
            &self.track,
            &self.config.obstacles,
            &mut self.obstacles,
            index,
            owner_s,
            &stations,
            &mut agent.spawn_rng,
        );
    }

    /// Starts a new episode for agent `i` at a free place on the track.
    fn restart_agent(&mut self, i: usize) {
        let Some(agent) = self.agents.get(i) else { return };
        let mut rng = stream(self.seed, Purpose::Start, i as u32, agent.episodes);
        let lap = self.track.lap_length();
        let others: Vec<f32> =
            self.agents.iter().enumerate().filter(|(j, _)| *j != i).map(|(_, a)| a.frenet.s).collect();
        let mut choice = (agent.frenet.s, 1usize);
        for _ in 0..32 {
            let s = rng.range(0.0, lap);
            let lane = rng.below(self.track.lanes() as u32) as usize;
            choice = (s, lane);
            let cars_clear = others.iter().all(|o| self.track.delta_s(*o, s).abs() > 40.0);
            let obstacles_clear = self.obstacles.iter().all(|o| {
                let ahead = self.track.delta_s(s, o.at.s);
                !o.active || !(-12.0..50.0).contains(&ahead)
            });
            if cars_clear && obstacles_clear {
                break;
            }
        }
        let mut agent = self.agents[i].clone();
        self.place_agent(&mut agent, choice.0, self.track.lane_offset(choice.1));
        agent.episodes += 1;
        self.agents[i] = agent;
        for k in 0..self.obstacles.len() {
            if self.obstacles[k].owner as usize == i {
                self.respawn_obstacle(k);
            }
        }
    }

    /// Renders agent `i`'s current observation (camera, then noise) and advances its
    /// sequence and frame counters.
    pub fn observe(&mut self, i: usize) -> Option<Observation> {
        self.solids.clear();
        for ob in self.obstacles.iter().filter(|o| o.active) {
            self.solids.push(TaggedSolid { solid: ob.solid(&self.track), class: ob.kind.class() });
        }
        for (j, other) in self.agents.iter().enumerate() {
            if j != i {
                self.solids.push(TaggedSolid {
                    solid: other.vehicle.body(&self.config.vehicle),
                    class: egodrive_shared::Class::Car,
                });
            }
        }
        let agent = self.agents.get_mut(i)?;
        self.camera.render(&agent.vehicle.pose, &self.track, &self.solids, &mut self.clean, &mut self.depth);
        let mut rng = stream(self.seed, Purpose::Noise, i as u32, agent.frames);
        agent.frames += 1;
        agent.last_noise = noise::apply(
            &self.clean,
            &mut self.noisy,
            self.config.noise_rate,
            self.config.noise_boundary_share,
            &mut rng,
        );
        agent.sequence += 1;
        let mut image = SegmentationImage::filled(egodrive_shared::Class::Sky);
        self.noisy.paint(&mut image);
        let truth = crate::lane::truth(&self.track, &agent.vehicle.pose);
        let lane =
            crate::lane::measured(truth, &self.config.lane_noise, self.seed, i as u32, agent.episodes, agent.frames);
        let v = &agent.vehicle;
        let ego = EgoState {
            speed: v.speed,
            accel: v.accel,
            yaw_rate: v.yaw_rate,
            steering: v.steer,
            timestamp_ns: self.time_ns,
        };
        Some(Observation::new(i as u32, agent.sequence, self.time_ns, ego, image).with_lane(lane))
    }

    /// The noise-free class frame of the last [`World::observe`] call.
    pub fn last_clean_frame(&self) -> &ClassFrame {
        &self.clean
    }

    /// One decision step for every agent. `commands[i]` answers agent i's current
    /// observation; `observations` receives the next ones (the new episode's first for
    /// agents whose episode ended, whose last observation goes into the step's
    /// `final_observation`).
    pub fn step(&mut self, commands: &[Command], observations: &mut [Observation], out: &mut Vec<AgentStep>) {
        let n = self.agents.len();
        out.clear();
        // Controller stage.
        let mut verdicts = Vec::with_capacity(n);
        let mut placement = Vec::with_capacity(n);
        let mut cage_reports = vec![egodrive_shared::SafetyReport::default(); n];
        for (i, cmd) in commands.iter().enumerate().take(n) {
            cage_reports[i] = cmd.safety;
            let share = self.corridor_share(i, &cmd.trajectory);
            placement.push(share);
            let agent = &mut self.agents[i];
            let matches = cmd.header.agent as usize == i && cmd.header.sequence == agent.sequence;
            let verdict = if matches {
                agent.controller.offer(&cmd.trajectory, &agent.vehicle, &self.config.controller, i as u32)
            } else {
                agent.controller.reject(RejectReason::WrongObservation, i as u32)
            };
            if !cmd.safety.flags.is_empty() {
                log::trace!(
                    "agent {i}: cage {:?}, stop in {:.1} m, at {:.1} m/s, accepted {}",
                    cmd.safety.flags,
                    cmd.safety.stop_distance,
                    agent.vehicle.speed,
                    verdict.is_accepted()
                );
            }
            let pose = agent.vehicle.pose;
            agent.last_offer = Some((cmd.trajectory.points.map(|p| pose.to_world(p.x, p.y)), verdict.is_accepted()));
            verdicts.push(verdict);
        }

        // Physics stage.
        let mut reports = vec![MotionReport::default(); n];
        let mut hit = Vec::new();
        physics::advance(self, &mut reports, &mut hit);
        self.time_ns += self.config.decision_ns();

        // Reward stage and episode bookkeeping.
        let lane_half = 0.5 * self.config.track.lane_width;
        let lap = self.track.lap_length();
        let mut ended = Vec::new();
        for i in 0..n {
            let (report, verdict) = (&reports[i], verdicts[i]);
            let agent = &mut self.agents[i];
            let progress = self.track.delta_s(report.start.s, agent.frenet.s);
            let lane_centre = self.track.lane_offset(self.track.nearest_lane(agent.frenet.d));
            let outcome = StepOutcome {
                accepted: verdict.is_accepted(),
                placement_share: placement[i],
                collided: report.collided,
                off_road: report.off_road,
                progress,
                deviation: ((agent.frenet.d - lane_centre).abs() / lane_half).min(1.0),
                disturbance: disturbance_rating(&report.peaks),
                cage_change: reward::cage_change(&cage_reports[i]),
            };
            let terms = reward::evaluate(&outcome, &self.config.reward);
            let r = terms.total();
            let ep = &mut agent.episode;
            ep.steps += 1;
            ep.total_return += r;
            ep.terms.add(&terms);
            ep.progress += progress;
            ep.rejections += u32::from(!verdict.is_accepted());
            ep.still_steps = if agent.vehicle.speed.abs() < STALL_SPEED { ep.still_steps + 1 } else { 0 };
            let timeout = self.config.stall_timeout;
            let stalled = timeout > 0.0 && ep.still_steps as f32 >= timeout * self.config.decision_hz as f32;
            let terminated = report.collided || report.off_road || stalled;
            let truncated = !terminated && ep.steps >= self.config.max_episode_steps;
            let laps = (ep.progress.max(0.0) / lap).floor();
            if terminated || truncated {
                ended.push(i);
                log::debug!(
                    "agent {i}: episode ended after {} steps, return {:.2}, {:.0} m{}{}{}",
                    ep.steps,
                    ep.total_return,
                    ep.progress,
                    if report.collided { ", collision" } else { "" },
                    if report.off_road { ", off road" } else { "" },
                    if stalled { ", stalled" } else { "" }
                );
            }
            out.push(AgentStep {
                reward: r,
                terminated,
                truncated,
                reward_terms: terms,
                controller: verdict,
                collided: report.collided,
                off_road: report.off_road,
                stalled,
                disturbance: outcome.disturbance,
                progress,
                laps_completed: laps as u32,
                lap_progress: (ep.progress.max(0.0) - laps * lap) / lap,
                episode_return: ep.total_return,
                episode_steps: ep.steps,
                episode_rejections: ep.rejections,
                final_observation: None,
            });
        }

        // Spawn stage: obstacles hit, passed by their owner, or waiting for room.
        for k in 0..self.obstacles.len() {
            let ob = self.obstacles[k];
            let owner_s = self.agents.get(ob.owner as usize).map(|a| a.frenet.s).unwrap_or(0.0);
            let passed = self.track.delta_s(owner_s, ob.at.s) < -self.config.obstacles.pass_distance;
            if !ob.active || passed || hit.contains(&k) {
                self.respawn_obstacle(k);
            }
        }

        // Observation stage: last frames of ended episodes, restarts, then everyone's next frame.
        for &i in &ended {
            if let (Some(obs), Some(step)) = (self.observe(i), out.get_mut(i)) {
                step.final_observation = Some(Box::new(obs));
            }
        }
        for &i in &ended {
            self.restart_agent(i);
        }
        for (i, slot) in observations.iter_mut().enumerate().take(n) {
            if let Some(obs) = self.observe(i) {
                *slot = obs;
            }
        }
    }

    /// Share of `trajectory`'s points (ego frame of agent `i`) where the car's body would
    /// stay on the pavement; 0 for a non-finite trajectory.
    fn corridor_share(&self, i: usize, trajectory: &Trajectory) -> f32 {
        let Some(agent) = self.agents.get(i) else { return 0.0 };
        if !trajectory.points.iter().all(|p| p.is_finite()) {
            return 0.0;
        }
        let limit = self.track.road_half_width() - self.config.vehicle.half_width;
        let pose: Pose = agent.vehicle.pose;
        let inside = trajectory
            .points
            .iter()
            .filter(|p| {
                let (x, y) = pose.to_world(p.x, p.y);
                self.track.project(x, y).d.abs() <= limit
            })
            .count();
        inside as f32 / TRAJECTORY_POINTS as f32
    }

    /// Whether agent `i`'s controller accepted its last trajectory.
    pub fn last_verdict_accepted(&self, i: usize) -> Option<bool> {
        self.agents.get(i).and_then(|a| a.last_offer.map(|(_, ok)| ok))
    }
}
