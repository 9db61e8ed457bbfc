//! Golden test: fixed weights and observations give fixed output bits, at every opt-level
//! and on every target (CI runs it at opt-level 0, at 3, and for aarch64 under qemu).

mod support;

use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::{CameraModel, Command, NetworkShape};
use support::*;

const FIXTURE: &[u8] = include_bytes!("fixtures/golden-small.policy");

fn run(weights: &[u8], scene: Option<(f32, f32)>, speed: f32, mode: Mode) -> (Command, egodrive_runtime::Status) {
    let mut rt = Runtime::new(weights, RuntimeConfig::default()).expect("fixture loads");
    let obs = observation(road_scene(&CameraModel::default(), scene), speed);
    let mut cmd = Command::default();
    let status = rt.step(&obs, mode, obs.header.timestamp_ns, &mut cmd);
    (cmd, status)
}

fn noise() -> [f32; 12] {
    let mut rng = SplitMix(99);
    core::array::from_fn(|_| rng.unit() * 2.0)
}

#[test]
fn committed_fixture_is_what_the_generator_writes() {
    let regenerated = random_policy(&SMALL, 7);
    assert_eq!(&regenerated[..], FIXTURE, "regenerate with `cargo run -p egodrive-runtime --example write_fixture`");
}

#[test]
fn small_fixture_gives_the_golden_hashes() {
    let weights = egodrive_shared::weights::AlignedBytes::from_slice(FIXTURE);
    let cases = [
        run(&weights, None, 10.0, Mode::Deterministic),
        run(&weights, None, 10.0, Mode::Sampled(noise())),
        run(&weights, Some((9.0, 0.0)), 15.0, Mode::Deterministic),
    ];
    let hashes = cases.each_ref().map(|(c, _)| command_hash(c));
    println!("small fixture hashes: {hashes:#018x?}");
    let flags = cases.each_ref().map(|(c, _)| c.safety.flags.0);
    println!("small fixture flags: {flags:?}");
    // The third case brakes for the car ahead: the cage's braking path is in the hash.
    assert!(cases[2].0.safety.flags.contains(egodrive_shared::SafetyRule::Obstacle));
    assert_eq!(hashes, GOLDEN_SMALL);
}

#[test]
fn paper_network_gives_the_golden_hashes() {
    let weights = random_policy(&NetworkShape::PAPER, 11);
    let file_crc = egodrive_shared::WeightFile::parse(&weights).unwrap().crc();
    let cases = [
        run(&weights, None, 12.0, Mode::Deterministic),
        run(&weights, Some((25.0, 0.5)), 18.0, Mode::Sampled(noise())),
    ];
    let hashes = cases.each_ref().map(|(c, _)| command_hash(c));
    println!("paper fixture crc {file_crc:#010x}, hashes: {hashes:#018x?}");
    // The random policy's knots break the limits: the repair path is in the hash.
    assert!(cases.iter().all(|(c, _)| c.safety.blend < 1.0));
    assert_eq!((file_crc, hashes), GOLDEN_PAPER);
}

/// Hashes of the small-fixture commands, pinned on x86_64 and checked everywhere else.
const GOLDEN_SMALL: [u64; 3] = [0x324ec8659fae0408, 0x433bc76a59aacef2, 0x153a6f67b6abaff4];
/// CRC of the generated paper-size weight file, and the hashes of its commands (the second
/// brakes for the car 25 m ahead since the cage sweeps the bumper line pixel by pixel).
const GOLDEN_PAPER: (u32, [u64; 2]) = (0xed542af6, [0x77368661e280cf83, 0xbc1061c28d1170a0]);
