//! Issue #7: the node loop's hot path, in-process (the node in a thread, each test in its own
//! domain, each wait bounded): what it answers when samples queue up, the watchdog's copy of
//! the last observation, the trainer's noise in either order, and new weights that come
//! before an observation.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc;
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use egodrive_ipc::payload::COMMAND_WATCHDOG;
use egodrive_ipc::{
    CommandV1, Domain, Frame, Ipc, MAX_AGENTS, NoiseV1, ObservationV1, PolicyHeaderV1, Role, Services, WaitMode, Wake,
};
use egodrive_node::{Exit, NodeOptions, NodePorts, NodeState, NodeStats, NoiseSource, Stepper, serve_policy};
use egodrive_runtime::{Mode, Status};
use egodrive_shared::{Class, Command, EgoState, Observation, SegmentationImage};
use iceoryx2::port::subscriber::Subscriber;

/// Echoes the header and writes the first noise draw (0 in deterministic mode) into
/// `policy.raw_action[0]`, so a test sees which mode a command was made in.
struct Recorder;

impl Stepper for Recorder {
    fn step(&mut self, obs: &Observation, mode: Mode, _now_ns: u64, cmd: &mut Command) -> Status {
        cmd.header.agent = obs.header.agent;
        cmd.header.sequence = obs.header.sequence;
        cmd.policy.raw_action[0] = match mode {
            Mode::Deterministic => 0.0,
            Mode::Sampled(eps) | Mode::SampledChoice { noise: eps, .. } => eps[0],
        };
        Status::Nominal
    }
    fn max_age_ns(&self) -> u64 {
        1_000
    }
}

fn domain(test: &str) -> Domain {
    format!("n{}{}", std::process::id(), test).parse().unwrap()
}

/// The node in a thread: opens its ports, says so, waits for `go`, then serves (taking new
/// weights as `egodrive_node::run` does) until stopped; returns its counters and the policy
/// sequence numbers it took.
struct NodeThread {
    stop: Arc<AtomicBool>,
    go: mpsc::Sender<()>,
    handle: JoinHandle<(NodeStats, Vec<u64>)>,
}

impl NodeThread {
    fn start(d: &Domain, wait: WaitMode, noise: NoiseSource, deadline: Duration) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let (ready_tx, ready_rx) = mpsc::channel();
        let (go, go_rx) = mpsc::channel::<()>();
        let handle = {
            let (d, stop) = (d.clone(), stop.clone());
            std::thread::spawn(move || {
                let ports = NodePorts::open(&d).unwrap();
                let mut opts = NodeOptions::new(d);
                (opts.wait, opts.noise, opts.deadline) = (wait, noise, deadline);
                ready_tx.send(()).unwrap();
                go_rx.recv().unwrap();
                let (mut state, mut seq, mut taken) = (NodeState::default(), 0, vec![]);
                while let Exit::NewPolicy(h, _) =
                    serve_policy(&ports, &mut Recorder, seq, &mut state, &opts, &stop).unwrap()
                {
                    seq = h.policy_seq;
                    taken.push(seq);
                }
                (state.stats, taken)
            })
        };
        ready_rx.recv_timeout(Duration::from_secs(20)).expect("the node thread opened its ports");
        NodeThread { stop, go, handle }
    }

    fn go(&self) {
        self.go.send(()).unwrap();
    }

    fn finish(self, wake: &Services) -> (NodeStats, Vec<u64>) {
        self.stop.store(true, Ordering::Relaxed);
        let _ = wake.wake(Wake::Node).notifier_builder().create().unwrap().notify();
        self.handle.join().unwrap()
    }
}

fn observation(tick: u64, agent: u32) -> ObservationV1 {
    let obs = Observation::new(agent, tick, 1_000 + tick, EgoState::default(), SegmentationImage::filled(Class::Road));
    ObservationV1 { frame: Frame { tick, reset_id: 0, agent }, observation: obs }
}

/// Every command that arrives within `window`.
fn commands_within(sub: &Subscriber<Ipc, CommandV1, ()>, window: Duration) -> Vec<CommandV1> {
    let started = Instant::now();
    let mut got = vec![];
    while started.elapsed() < window {
        while let Some(s) = sub.receive().unwrap() {
            got.push(s.payload().clone());
        }
        std::thread::sleep(Duration::from_millis(1));
    }
    got
}

/// The first command for `frame`, waiting at most `timeout` (panics).
fn command_for(sub: &Subscriber<Ipc, CommandV1, ()>, frame: Frame, timeout: Duration) -> CommandV1 {
    let started = Instant::now();
    loop {
        while let Some(s) = sub.receive().unwrap() {
            if s.payload().frame == frame {
                return s.payload().clone();
            }
        }
        assert!(started.elapsed() < timeout, "no command for {frame:?} within {timeout:?}");
        std::thread::sleep(Duration::from_millis(1));
    }
}

fn frames(commands: &[CommandV1]) -> Vec<(u32, u64)> {
    let mut f: Vec<_> = commands.iter().map(|c| (c.frame.agent, c.frame.tick)).collect();
    f.sort_unstable();
    f
}

#[test]
fn issue7_node_answers_each_agents_newest_queued_observation_and_the_watchdog_stops_them() {
    let d = domain("q");
    let client = Services::open(&d, Role::Observer).unwrap();
    let publ = client.observations.publisher_builder().create().unwrap();
    let commands = client.commands.subscriber_builder().create().unwrap();
    let deadline = Duration::from_millis(150);
    let node = NodeThread::start(&d, WaitMode::BusyPoll, NoiseSource::Deterministic, deadline);
    // Queued before the node looks: agent 0 three times, an agent the domain cannot carry,
    // then agent 1 (the last sample, answered in place).
    for (tick, agent) in [(1, 0), (2, 0), (3, 0), (4, MAX_AGENTS as u32 + 8), (5, 1)] {
        publ.send_copy(observation(tick, agent)).unwrap();
    }
    node.go();
    let got = commands_within(&commands, deadline * 3);
    let (normal, stops): (Vec<_>, Vec<_>) = got.into_iter().partition(|c| c.flags & COMMAND_WATCHDOG == 0);
    assert_eq!(frames(&normal), [(0, 3), (1, 5)], "one command per agent, for its newest observation");
    assert!(normal.iter().all(|c| c.command.header.sequence == c.frame.tick), "each stepped on its own observation");
    // The watchdog answers the last observation of each agent: agent 0's was copied (it had
    // samples behind it), agent 1's is the sample still borrowed from shared memory.
    let mut stopped = frames(&stops);
    stopped.dedup();
    assert_eq!(stopped, [(0, 3), (1, 5)], "the watchdog stops every agent seen, on its last observation");
    assert!(stops.iter().all(|c| c.command.header.sequence == c.frame.tick));
    let (stats, _) = node.finish(&client);
    assert_eq!((stats.commands, stats.ignored), (2, 1));
    // The watchdog keeps firing after the window closes, until the node is stopped.
    assert!(stats.watchdog >= stops.len() as u64, "{} sent, {} received", stats.watchdog, stops.len());
}

#[test]
fn issue7_node_answers_with_the_trainers_noise_whichever_comes_first() {
    let d = domain("z");
    let client = Services::open(&d, Role::Observer).unwrap();
    let obs_pub = client.observations.publisher_builder().create().unwrap();
    let noise_pub = client.noise.publisher_builder().create().unwrap();
    let commands = client.commands.subscriber_builder().create().unwrap();
    let wake = client.wake(Wake::Node).notifier_builder().create().unwrap();
    let node = NodeThread::start(&d, WaitMode::Blocking, NoiseSource::Trainer, Duration::from_secs(5));
    node.go();
    let draws = |x: f32| [x; 12];
    // Noise first: it must be kept for an agent the node has not seen yet.
    let a = observation(1, 2);
    noise_pub.send_copy(NoiseV1 { frame: a.frame, noise: draws(0.25), choice: 0.0, flags: 0 }).unwrap();
    wake.notify().unwrap();
    std::thread::sleep(Duration::from_millis(50));
    obs_pub.send_copy(a.clone()).unwrap();
    wake.notify().unwrap();
    let c = command_for(&commands, a.frame, Duration::from_secs(10));
    assert_eq!(c.command.policy.raw_action[0], 0.25, "sampled with the trainer's draws");
    // Observation first: no command until its noise comes.
    let b = observation(2, 2);
    obs_pub.send_copy(b.clone()).unwrap();
    wake.notify().unwrap();
    assert!(commands_within(&commands, Duration::from_millis(150)).is_empty(), "nothing before the noise");
    noise_pub.send_copy(NoiseV1 { frame: b.frame, noise: draws(-1.5), choice: 0.0, flags: 0 }).unwrap();
    wake.notify().unwrap();
    let c = command_for(&commands, b.frame, Duration::from_secs(10));
    assert_eq!(c.command.policy.raw_action[0], -1.5);
    let (stats, _) = node.finish(&client);
    assert_eq!((stats.commands, stats.watchdog), (2, 0));
}

#[test]
fn issue7_weights_published_before_an_observation_act_on_it() {
    let d = domain("p");
    let client = Services::open(&d, Role::Observer).unwrap();
    let obs_pub = client.observations.publisher_builder().create().unwrap();
    let policy_pub = client.policy.publisher_builder().initial_max_slice_len(16).create().unwrap();
    let commands = client.commands.subscriber_builder().create().unwrap();
    let node = NodeThread::start(&d, WaitMode::BusyPoll, NoiseSource::Deterministic, Duration::from_secs(5));
    // Both queued before the node looks: the policy first.
    let mut sample = policy_pub.loan_slice_uninit(4).unwrap();
    *sample.user_header_mut() = PolicyHeaderV1 { policy_seq: 5, weights_len: 4, config_len: 0 };
    sample.write_from_fn(|i| i as u8).send().unwrap();
    let o = observation(1, 0);
    obs_pub.send_copy(o.clone()).unwrap();
    node.go();
    let c = command_for(&commands, o.frame, Duration::from_secs(10));
    assert_eq!(c.policy_seq, 5, "answered by the weights published before it");
    assert!(commands_within(&commands, Duration::from_millis(100)).is_empty(), "answered once");
    let (stats, taken) = node.finish(&client);
    assert_eq!(taken, [5]);
    assert_eq!(stats.commands, 1);
}
