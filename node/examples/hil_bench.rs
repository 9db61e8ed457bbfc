//! HIL round trip (an `ObservationV1` published → the node's `CommandV1` received) beside a
//! raw iceoryx2 ping-pong of the same payload sizes (21,240 B out, 1,200 B back), in one run,
//! in busy-poll and blocking modes. The node side is the real node loop
//! ([`egodrive_node::serve_policy`]) with a stepper that only answers the header, so the
//! difference is the transport layer's own overhead.
//!
//! `cargo run --release -p egodrive-node --example hil_bench -- [iterations]`

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use egodrive_ipc::{
    CommandV1, Domain, Frame, Ipc, ObservationV1, RawFrameV1, RawReplyV1, Role, Services, WaitMode, Wake,
};
use egodrive_node::{EchoStepper, NodeOptions, NodePorts, NodeState, NoiseSource, serve_policy};
use egodrive_shared::{Class, EgoState, Observation, SegmentationImage};
use iceoryx2::prelude::*;

fn percentile(v: &mut [f64], q: f64) -> f64 {
    v.sort_by(f64::total_cmp);
    v[((v.len() - 1) as f64 * q).round() as usize]
}

fn raw(domain: &Domain, iterations: usize, wait: WaitMode) -> Vec<f64> {
    let config = domain.config().unwrap();
    let stop = Arc::new(AtomicBool::new(false));
    let pong = {
        let (config, stop) = (config.clone(), stop.clone());
        std::thread::spawn(move || {
            let node = NodeBuilder::new().config(&config).create::<Ipc>().unwrap();
            let ping = node.service_builder(&"bench/raw/ping".try_into().unwrap()).publish_subscribe::<RawFrameV1>();
            let ping = ping.subscriber_max_buffer_size(4).open_or_create().unwrap();
            let reply = node.service_builder(&"bench/raw/pong".try_into().unwrap()).publish_subscribe::<RawReplyV1>();
            let reply = reply.subscriber_max_buffer_size(4).open_or_create().unwrap();
            let sub = ping.subscriber_builder().create().unwrap();
            let publ = reply.publisher_builder().create().unwrap();
            let ev_in =
                node.service_builder(&"bench/raw/ev-ping".try_into().unwrap()).event().open_or_create().unwrap();
            let ev_out =
                node.service_builder(&"bench/raw/ev-pong".try_into().unwrap()).event().open_or_create().unwrap();
            let listener = ev_in.listener_builder().create().unwrap();
            let notifier = ev_out.notifier_builder().create().unwrap();
            let answer = RawReplyV1 { bytes: [0; 150] };
            while !stop.load(Ordering::Relaxed) {
                if let Some(s) = sub.receive().unwrap() {
                    let mut a = answer.clone();
                    a.bytes[0] = s.payload().bytes[0];
                    publ.loan_uninit().unwrap().write_payload(a).send().unwrap();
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
    let ping = node.service_builder(&"bench/raw/ping".try_into().unwrap()).publish_subscribe::<RawFrameV1>();
    let ping = ping.subscriber_max_buffer_size(4).open_or_create().unwrap();
    let reply = node.service_builder(&"bench/raw/pong".try_into().unwrap()).publish_subscribe::<RawReplyV1>();
    let reply = reply.subscriber_max_buffer_size(4).open_or_create().unwrap();
    let publ = ping.publisher_builder().create().unwrap();
    let sub = reply.subscriber_builder().create().unwrap();
    let ev_in = node.service_builder(&"bench/raw/ev-ping".try_into().unwrap()).event().open_or_create().unwrap();
    let ev_out = node.service_builder(&"bench/raw/ev-pong".try_into().unwrap()).event().open_or_create().unwrap();
    let notifier = ev_in.notifier_builder().create().unwrap();
    let listener = ev_out.listener_builder().create().unwrap();
    std::thread::sleep(Duration::from_millis(200));
    let frame = RawFrameV1 { bytes: [7; 2655] };
    let mut out = Vec::with_capacity(iterations);
    for i in 0..iterations + iterations / 10 {
        let mut f = frame.clone();
        f.bytes[0] = i as u64;
        let t0 = Instant::now();
        publ.loan_uninit().unwrap().write_payload(f).send().unwrap();
        if wait == WaitMode::Blocking {
            notifier.notify().unwrap();
        }
        loop {
            if let Some(s) = sub.receive().unwrap() {
                if s.payload().bytes[0] == i as u64 {
                    break;
                }
            } else if wait == WaitMode::Blocking {
                let _ = listener.timed_wait(|_| {}, Duration::from_millis(10));
            } else {
                core::hint::spin_loop();
            }
        }
        if i >= iterations / 10 {
            out.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    stop.store(true, Ordering::Relaxed);
    pong.join().unwrap();
    out
}

fn ours(domain: &Domain, iterations: usize, wait: WaitMode) -> Vec<f64> {
    let stop = Arc::new(AtomicBool::new(false));
    let node_thread = {
        let (domain, stop) = (domain.clone(), stop.clone());
        std::thread::spawn(move || {
            let ports = NodePorts::open(&domain).unwrap();
            let mut opts = NodeOptions::new(domain);
            opts.wait = wait;
            opts.noise = NoiseSource::Deterministic;
            opts.deadline = Duration::from_secs(3600);
            let mut state = NodeState::default();
            serve_policy(&ports, &mut EchoStepper, 0, &mut state, &opts, &stop).unwrap();
        })
    };
    let services = Services::open(domain, Role::Observer).unwrap();
    let publ = services.observations.publisher_builder().create().unwrap();
    let sub = services.commands.subscriber_builder().create().unwrap();
    let wake_node = services.wake(Wake::Node).notifier_builder().create().unwrap();
    let listener = services.wake(Wake::Sim).listener_builder().create().unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let obs = Observation::new(0, 0, 0, EgoState::default(), SegmentationImage::filled(Class::Road));
    let mut out = Vec::with_capacity(iterations);
    for i in 0..iterations + iterations / 10 {
        let frame = Frame { tick: i as u64, reset_id: 0, agent: 0 };
        let mut o = obs.clone();
        o.header.sequence = i as u64;
        let t0 = Instant::now();
        publ.loan_uninit().unwrap().write_payload(ObservationV1 { frame, observation: o }).send().unwrap();
        if wait == WaitMode::Blocking {
            wake_node.notify().unwrap();
        }
        loop {
            if let Some(s) = sub.receive().unwrap() {
                let c: &CommandV1 = s.payload();
                if c.frame == frame {
                    break;
                }
            } else if wait == WaitMode::Blocking {
                let _ = listener.timed_wait(|_| {}, Duration::from_millis(10));
            } else {
                core::hint::spin_loop();
            }
        }
        if i >= iterations / 10 {
            out.push(t0.elapsed().as_secs_f64() * 1e6);
        }
    }
    stop.store(true, Ordering::Relaxed);
    let _ = wake_node.notify();
    node_thread.join().unwrap();
    out
}

fn main() {
    let iterations: usize = std::env::args().nth(1).and_then(|a| a.parse().ok()).unwrap_or(20_000);
    println!("HIL round trip, {iterations} iterations, 21,240 B observation / 1,200 B command, µs");
    println!("{:<10} {:<22} {:>8} {:>8}", "mode", "path", "p50", "p99");
    for (wait, name) in [(WaitMode::BusyPoll, "busy-poll"), (WaitMode::Blocking, "blocking")] {
        let d: Domain = format!("bench{}", std::process::id()).parse().unwrap();
        let n = if wait == WaitMode::Blocking { iterations / 4 } else { iterations };
        let mut r = raw(&d, n, wait);
        let mut o = ours(&d, n, wait);
        let (r50, r99) = (percentile(&mut r, 0.5), percentile(&mut r, 0.99));
        let (o50, o99) = (percentile(&mut o, 0.5), percentile(&mut o, 0.99));
        println!("{name:<10} {:<22} {r50:>8.2} {r99:>8.2}", "raw iceoryx2 ping-pong");
        println!("{name:<10} {:<22} {o50:>8.2} {o99:>8.2}", "egodrive node loop");
        println!("{name:<10} {:<22} {:>8.2} {:>8.2}", "overhead", o50 - r50, o99 - r99);
    }
}
