//! HIL round trip: an `ObservationV1` (21,264 B) published → the node's `CommandV1` (1,200 B)
//! received, beside a raw iceoryx2 ping-pong of the same sizes (the oracle), in one run, in
//! busy-poll and blocking modes.
//!
//! Paths, each measured the same way from the same client code:
//! - `raw iceoryx2`: ping-pong on minimal services (buffer 4, no history, no events beyond
//!   one per direction): what iceoryx2 itself costs;
//! - `raw, egodrive services`: the same ping-pong loop answering on egodrive's own services
//!   (`egodrive_ipc::Services`: buffers of 128, history of 32, safe overflow, wake events):
//!   what the service settings cost;
//! - `egodrive node (echo)`: the real node loop ([`egodrive_node::serve_policy`]) with a
//!   stepper that only answers the header, so `overhead` (this − raw) is the node's transport
//!   work alone, with no policy compute in it;
//! - `node + runtime step`: the node loop running the runtime on the small golden policy
//!   (`runtime/tests/fixtures/golden-small.policy`); the node times each step, and
//!   `round trip − its step` subtracts it trip by trip (it reads the image where it lies, in
//!   shared memory, so its step includes pulling the 21 KB from the other core's cache);
//!   `runtime step alone` is the same step on a local copy, warm, in this process.
//!
//! Both sides of every path write their payload in place into a loaned sample (one copy of
//! a prepared payload), so the client does the same work on every path. Rounds alternate
//! between the paths (each round starts its answering thread afresh, warms up, then measures)
//! so that a change of the machine's load hits all of them alike. The overhead rows are
//! differences of the percentiles, not percentiles of differences.
//!
//! `cargo run --release -p egodrive-node --example hil_bench -- [round trips per path]`
//! (default 20,000; the runtime path uses a quarter of them).

use std::mem::MaybeUninit;
use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use egodrive_ipc::{
    CommandV1, Domain, Frame, Ipc, ObservationV1, RawFrameV1, RawReplyV1, Role, RuntimeSettings, Services, WaitMode,
    Wake,
};
use egodrive_node::{
    EchoStepper, NodeOptions, NodePorts, NodeState, NoiseSource, RuntimeStepper, Stepper, serve_policy,
};
use egodrive_runtime::{Mode, Runtime, RuntimeConfig, Status};
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{Class, Command, EgoState, Observation, SegmentationImage};
use iceoryx2::port::listener::Listener;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::Publisher;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::*;

const ROUNDS: usize = 4;
const WARMUP_PER_ROUND: usize = 500;
const POLICY: &[u8] = include_bytes!("../../runtime/tests/fixtures/golden-small.policy");

/// Writes `src` into a loaned sample's payload as one copy, with no stack temporary.
fn write_copy<T: ZeroCopySend>(dst: &mut MaybeUninit<T>, src: &T) {
    // SAFETY: every payload here is plain data (`ZeroCopySend`: `#[repr(C)]`, integers and
    // floats only, no `Drop`), so a bitwise copy of a valid value is a valid value; `dst` is
    // a fresh loan, so they do not overlap.
    unsafe { core::ptr::copy_nonoverlapping(src, dst.as_mut_ptr(), 1) }
}

/// The client's ports: publishes the request, waits for the matching reply.
struct Client<'a, T: ZeroCopySend + core::fmt::Debug + 'static, R: ZeroCopySend + core::fmt::Debug + 'static> {
    publ: &'a Publisher<Ipc, T, ()>,
    sub: &'a Subscriber<Ipc, R, ()>,
    notifier: &'a Notifier<Ipc>,
    listener: &'a Listener<Ipc>,
    template: &'a T,
    set: fn(&mut T, u64),
    matches: fn(&R, u64) -> bool,
}

impl<T: ZeroCopySend + core::fmt::Debug + 'static, R: ZeroCopySend + core::fmt::Debug + 'static> Client<'_, T, R> {
    /// `warmup` untimed then `n` timed round trips (µs), sequence numbers from `seq`.
    fn run(&self, wait: WaitMode, seq: &mut u64, warmup: usize, n: usize, out: &mut Vec<f64>) {
        for i in 0..warmup + n {
            *seq += 1;
            let t0 = Instant::now();
            let mut sample = self.publ.loan_uninit().unwrap();
            write_copy(sample.payload_mut(), self.template);
            // SAFETY: fully written by `write_copy`.
            let mut sample = unsafe { sample.assume_init() };
            (self.set)(sample.payload_mut(), *seq);
            sample.send().unwrap();
            if wait == WaitMode::Blocking {
                self.notifier.notify().unwrap();
            }
            'reply: loop {
                while let Some(s) = self.sub.receive().unwrap() {
                    if (self.matches)(s.payload(), *seq) {
                        break 'reply;
                    }
                }
                if wait == WaitMode::Blocking {
                    let _ = self.listener.timed_wait(|_| {}, Duration::from_millis(10));
                } else {
                    core::hint::spin_loop();
                }
            }
            if i >= warmup {
                out.push(t0.elapsed().as_secs_f64() * 1e6);
            }
        }
    }
}

fn observation_template() -> ObservationV1 {
    let ego = EgoState { timestamp_ns: 1_000_000_000, ..EgoState::default() };
    let obs = Observation::new(0, 0, 1_000_000_000, ego, SegmentationImage::filled(Class::Road));
    ObservationV1 { frame: Frame { tick: 0, reset_id: 0, agent: 0 }, observation: obs }
}

fn set_observation(o: &mut ObservationV1, seq: u64) {
    o.frame.tick = seq;
    o.observation.header.sequence = seq;
}

fn command_matches(c: &CommandV1, seq: u64) -> bool {
    c.frame.tick == seq
}

/// Raw ping-pong on minimal services.
fn raw(domain: &Domain, wait: WaitMode, seq: &mut u64, n: usize, out: &mut Vec<f64>) {
    let config = domain.config().unwrap();
    let open = |node: &Node<Ipc>| {
        let ping = node.service_builder(&"bench/raw/ping".try_into().unwrap()).publish_subscribe::<RawFrameV1>();
        let ping = ping.subscriber_max_buffer_size(4).open_or_create().unwrap();
        let pong = node.service_builder(&"bench/raw/pong".try_into().unwrap()).publish_subscribe::<RawReplyV1>();
        let pong = pong.subscriber_max_buffer_size(4).open_or_create().unwrap();
        let ev_ping = node.service_builder(&"bench/raw/ev-ping".try_into().unwrap()).event().open_or_create().unwrap();
        let ev_pong = node.service_builder(&"bench/raw/ev-pong".try_into().unwrap()).event().open_or_create().unwrap();
        (ping, pong, ev_ping, ev_pong)
    };
    let stop = Arc::new(AtomicBool::new(false));
    let ponger = {
        let (config, stop) = (config.clone(), stop.clone());
        std::thread::spawn(move || {
            let node = NodeBuilder::new().config(&config).create::<Ipc>().unwrap();
            let (ping, pong, ev_ping, ev_pong) = open(&node);
            let sub = ping.subscriber_builder().create().unwrap();
            let publ = pong.publisher_builder().create().unwrap();
            let listener = ev_ping.listener_builder().create().unwrap();
            let notifier = ev_pong.notifier_builder().create().unwrap();
            let reply = RawReplyV1 { bytes: [0; 150] };
            while !stop.load(Ordering::Relaxed) {
                if let Some(s) = sub.receive().unwrap() {
                    let mut r = publ.loan_uninit().unwrap();
                    write_copy(r.payload_mut(), &reply);
                    // SAFETY: fully written by `write_copy`.
                    let mut r = unsafe { r.assume_init() };
                    r.payload_mut().bytes[0] = s.payload().bytes[0];
                    r.send().unwrap();
                    if wait == WaitMode::Blocking {
                        notifier.notify().unwrap();
                    }
                } else if wait == WaitMode::Blocking {
                    let _ = listener.timed_wait(|_| {}, Duration::from_millis(10));
                } else {
                    core::hint::spin_loop();
                }
            }
        })
    };
    let node = NodeBuilder::new().config(&config).create::<Ipc>().unwrap();
    let (ping, pong, ev_ping, ev_pong) = open(&node);
    let publ = ping.publisher_builder().create().unwrap();
    let sub = pong.subscriber_builder().create().unwrap();
    let notifier = ev_ping.notifier_builder().create().unwrap();
    let listener = ev_pong.listener_builder().create().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let template = RawFrameV1 { bytes: [7; size_of::<ObservationV1>() / 8] };
    let client = Client {
        publ: &publ,
        sub: &sub,
        notifier: &notifier,
        listener: &listener,
        template: &template,
        set: |f, seq| f.bytes[0] = seq,
        matches: |r, seq| r.bytes[0] == seq,
    };
    client.run(wait, seq, WARMUP_PER_ROUND, n, out);
    stop.store(true, Ordering::Relaxed);
    let _ = notifier.notify();
    ponger.join().unwrap();
}

/// Who answers on egodrive's services.
#[derive(Clone, Copy, PartialEq)]
enum Answerer {
    /// A raw ping-pong loop on the services.
    Raw,
    /// The node loop with [`EchoStepper`].
    NodeEcho,
    /// The node loop with the runtime on the golden policy.
    NodeRuntime,
}

/// The raw answering loop on egodrive's services (the node loop's oracle).
fn raw_on_services(domain: &Domain, wait: WaitMode, stop: &AtomicBool) {
    let services = Services::open(domain, Role::Observer).unwrap();
    let sub = services.observations.subscriber_builder().create().unwrap();
    let publ = services.commands.publisher_builder().create().unwrap();
    let listener = services.wake(Wake::Node).listener_builder().create().unwrap();
    let notifier = services.wake(Wake::Sim).notifier_builder().create().unwrap();
    let reply =
        CommandV1 { frame: Frame::default(), policy_seq: 0, flags: 0, reserved: 0, command: Command::default() };
    while !stop.load(Ordering::Relaxed) {
        if let Some(s) = sub.receive().unwrap() {
            let mut r = publ.loan_uninit().unwrap();
            write_copy(r.payload_mut(), &reply);
            // SAFETY: fully written by `write_copy`.
            let mut r = unsafe { r.assume_init() };
            r.payload_mut().frame = s.payload().frame;
            r.send().unwrap();
            if wait == WaitMode::Blocking {
                notifier.notify().unwrap();
            }
        } else if wait == WaitMode::Blocking {
            let _ = listener.timed_wait(|_| {}, Duration::from_millis(10));
        } else {
            core::hint::spin_loop();
        }
    }
}

/// A stepper that times each step of the one it wraps (µs, into a buffer sized up front).
struct Timed<S> {
    inner: S,
    times: Vec<f64>,
}

impl<S: Stepper> Stepper for Timed<S> {
    fn step(&mut self, obs: &Observation, mode: Mode, now_ns: u64, cmd: &mut Command) -> Status {
        let t0 = Instant::now();
        let status = self.inner.step(obs, mode, now_ns, cmd);
        self.times.push(t0.elapsed().as_secs_f64() * 1e6);
        status
    }
    fn max_age_ns(&self) -> u64 {
        self.inner.max_age_ns()
    }
}

/// The node loop; with `runtime`, the runtime's step times in the node, in order.
fn node_loop(domain: &Domain, wait: WaitMode, stop: &AtomicBool, runtime: Option<usize>) -> Vec<f64> {
    let ports = NodePorts::open(domain).unwrap();
    let mut opts = NodeOptions::new(domain.clone());
    opts.wait = wait;
    opts.noise = NoiseSource::Deterministic;
    opts.deadline = Duration::from_secs(3600);
    let mut state = NodeState::default();
    match runtime {
        Some(capacity) => {
            let mut stepper = Timed { inner: runtime_stepper(&WEIGHTS), times: Vec::with_capacity(capacity) };
            serve_policy(&ports, &mut stepper, 0, &mut state, &opts, stop).unwrap();
            stepper.times
        }
        None => {
            serve_policy(&ports, &mut EchoStepper, 0, &mut state, &opts, stop).unwrap();
            vec![]
        }
    }
}

static WEIGHTS: std::sync::LazyLock<AlignedBytes> = std::sync::LazyLock::new(|| AlignedBytes::from_slice(POLICY));

fn runtime_stepper(weights: &AlignedBytes) -> RuntimeStepper<'_> {
    let s = RuntimeSettings::default();
    let config = RuntimeConfig { trajectory: s.trajectory, limits: s.limits, camera: s.camera };
    let runtime = Runtime::new(weights.as_bytes(), config).expect("the golden policy loads");
    RuntimeStepper { runtime, max_age_ns: (f64::from(s.limits.max_observation_age) * 1e9) as u64 }
}

/// Round trips through egodrive's services, answered by `who`; with the runtime, each
/// timed trip's step time in the node goes to `steps`.
fn on_services(
    domain: &Domain,
    wait: WaitMode,
    who: Answerer,
    seq: &mut u64,
    n: usize,
    out: &mut Vec<f64>,
    steps: &mut Vec<f64>,
) {
    let stop = Arc::new(AtomicBool::new(false));
    let answerer = {
        let (domain, stop) = (domain.clone(), stop.clone());
        std::thread::spawn(move || match who {
            Answerer::Raw => {
                raw_on_services(&domain, wait, &stop);
                vec![]
            }
            Answerer::NodeEcho => node_loop(&domain, wait, &stop, None),
            Answerer::NodeRuntime => node_loop(&domain, wait, &stop, Some(WARMUP_PER_ROUND + n)),
        })
    };
    let services = Services::open(domain, Role::Observer).unwrap();
    let publ = services.observations.publisher_builder().create().unwrap();
    let sub = services.commands.subscriber_builder().create().unwrap();
    let notifier = services.wake(Wake::Node).notifier_builder().create().unwrap();
    let listener = services.wake(Wake::Sim).listener_builder().create().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let template = observation_template();
    let client = Client {
        publ: &publ,
        sub: &sub,
        notifier: &notifier,
        listener: &listener,
        template: &template,
        set: set_observation,
        matches: command_matches,
    };
    client.run(wait, seq, WARMUP_PER_ROUND, n, out);
    stop.store(true, Ordering::Relaxed);
    let _ = notifier.notify();
    let times = answerer.join().unwrap();
    if who == Answerer::NodeRuntime {
        assert_eq!(times.len(), WARMUP_PER_ROUND + n, "one step per round trip");
        steps.extend_from_slice(&times[WARMUP_PER_ROUND..]);
    }
}

/// The runtime's `step` alone on the bench's observation, µs per call.
fn step_alone(n: usize) -> Vec<f64> {
    let mut stepper = runtime_stepper(&WEIGHTS);
    let obs = observation_template();
    let mut cmd = Command::default();
    let now_ns = obs.observation.header.timestamp_ns;
    let status = stepper.step(&obs.observation, Mode::Deterministic, now_ns, &mut cmd);
    assert_ne!(status, Status::MinimumRisk, "the bench's observation must reach the policy, not the fallback");
    let mut out = Vec::with_capacity(n);
    for i in 0..WARMUP_PER_ROUND + n {
        let t0 = Instant::now();
        stepper.step(std::hint::black_box(&obs.observation), Mode::Deterministic, now_ns, &mut cmd);
        std::hint::black_box(&cmd);
        if i >= WARMUP_PER_ROUND {
            out.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    out
}

struct Stats {
    min: f64,
    p50: f64,
    p99: f64,
    p999: f64,
}

impl Stats {
    fn of(mut v: Vec<f64>) -> Self {
        v.sort_by(f64::total_cmp);
        let q = |q: f64| v[((v.len() - 1) as f64 * q).round() as usize];
        Stats { min: v[0], p50: q(0.5), p99: q(0.99), p999: q(0.999) }
    }
}

fn row(mode: &str, path: &str, n: usize, s: &Stats) {
    println!("{mode:<10} {path:<28} {n:>6} {:>8.2} {:>8.2} {:>8.2} {:>9.2}", s.min, s.p50, s.p99, s.p999);
}

fn diff(mode: &str, path: &str, a: &Stats, b: &Stats) {
    println!(
        "{mode:<10} {path:<28} {:>6} {:>8.2} {:>8.2} {:>8.2} {:>9.2}",
        "",
        a.min - b.min,
        a.p50 - b.p50,
        a.p99 - b.p99,
        a.p999 - b.p999
    );
}

fn loadavg() -> String {
    std::fs::read_to_string("/proc/loadavg")
        .map(|s| s.split_whitespace().take(3).collect::<Vec<_>>().join(" "))
        .unwrap_or_default()
}

fn main() {
    let n: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(20_000);
    let n_runtime = (n / 4).max(ROUNDS);
    let cores = std::thread::available_parallelism().map_or(0, |c| c.get());
    println!("HIL round trip, ObservationV1 21,264 B out / CommandV1 1,200 B back, µs");
    println!(
        "{ROUNDS} alternating rounds per mode, {WARMUP_PER_ROUND} warm-up round trips per path and round; \
         {cores} cores; load average at start {}",
        loadavg()
    );
    println!("{:<10} {:<28} {:>6} {:>8} {:>8} {:>8} {:>9}", "mode", "path", "n", "min", "p50", "p99", "p99.9");
    for (wait, mode) in [(WaitMode::BusyPoll, "busy-poll"), (WaitMode::Blocking, "blocking")] {
        let d: Domain = format!("bench{}{}", std::process::id(), mode.len()).parse().unwrap();
        let (mut r, mut rs, mut echo, mut rt, mut steps) = (vec![], vec![], vec![], vec![], vec![]);
        let mut seq = 0;
        let none = &mut vec![];
        for _ in 0..ROUNDS {
            raw(&d, wait, &mut seq, n / ROUNDS, &mut r);
            on_services(&d, wait, Answerer::Raw, &mut seq, n / ROUNDS, &mut rs, none);
            on_services(&d, wait, Answerer::NodeEcho, &mut seq, n / ROUNDS, &mut echo, none);
            on_services(&d, wait, Answerer::NodeRuntime, &mut seq, n_runtime / ROUNDS, &mut rt, &mut steps);
        }
        let less_step: Vec<f64> = rt.iter().zip(&steps).map(|(t, s)| t - s).collect();
        let (nr, nrs, ne, nrt) = (r.len(), rs.len(), echo.len(), rt.len());
        let (r, rs, echo) = (Stats::of(r), Stats::of(rs), Stats::of(echo));
        let (rt, steps, less_step) = (Stats::of(rt), Stats::of(steps), Stats::of(less_step));
        let alone = step_alone(nrt);
        let (nalone, alone) = (alone.len(), Stats::of(alone));
        row(mode, "raw iceoryx2", nr, &r);
        row(mode, "raw, egodrive services", nrs, &rs);
        row(mode, "egodrive node (echo)", ne, &echo);
        diff(mode, "overhead: node − raw", &echo, &r);
        diff(mode, "  of which services", &rs, &r);
        diff(mode, "  of which node loop", &echo, &rs);
        row(mode, "node + runtime step", nrt, &rt);
        row(mode, "  step, timed in the node", nrt, &steps);
        row(mode, "  round trip − its step", nrt, &less_step);
        row(mode, "runtime step alone", nalone, &alone);
    }
    println!("load average at end {}", loadavg());
}
