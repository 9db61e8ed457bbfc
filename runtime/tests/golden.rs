//! Golden test: fixed weights and observations give fixed output bits, at every opt-level
//! and on every target (CI runs it at opt-level 0, at 3, and for aarch64 under qemu).

mod support;

use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::{CameraModel, Command, NetworkShape, TrajectoryConfig};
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

/// The C interface's harnesses (host and Cortex-M4F, `scripts/c-abi.sh`) compare their hashes
/// with a file: it holds exactly these.
#[test]
fn the_c_harnesses_expect_the_golden_hashes() {
    let file = include_str!("../../runtime-c/tests/fixtures/golden-small.hashes");
    let pinned: Vec<String> = GOLDEN_SMALL.iter().map(|h| format!("{h:#018x}")).collect();
    assert_eq!(file.lines().collect::<Vec<_>>(), pinned);
}

/// The version-1 file of the same weights (committed before ego inputs existed) still gives
/// its golden hashes, and drives bit for bit as the current file but for the policy id (the
/// file's CRC, which the version changes).
#[test]
fn the_version_1_fixture_drives_as_the_current_one() {
    let old = egodrive_shared::weights::AlignedBytes::from_slice(include_bytes!("fixtures/golden-small-v1.policy"));
    let new = egodrive_shared::weights::AlignedBytes::from_slice(FIXTURE);
    let cases = [
        (None, 10.0, Mode::Deterministic),
        (None, 10.0, Mode::Sampled(noise())),
        (Some((9.0, 0.0)), 15.0, Mode::Deterministic),
    ];
    let mut old_hashes = [0u64; 3];
    for (slot, (scene, speed, mode)) in old_hashes.iter_mut().zip(cases) {
        let (mut a, _) = run(&old, scene, speed, mode);
        let (mut b, _) = run(&new, scene, speed, mode);
        *slot = command_hash(&a);
        assert_ne!(a.header.policy_id, b.header.policy_id);
        (a.header.policy_id, b.header.policy_id) = (0, 0);
        assert_eq!(command_hash(&a), command_hash(&b));
    }
    assert_eq!(old_hashes, GOLDEN_SMALL_V1);
}

/// The version-2 file (committed before plans existed) still gives the hashes pinned before
/// them, policy id included: reading a mean head of several plans changed no bit of a
/// network of one.
#[test]
fn the_version_2_fixture_gives_the_hashes_pinned_before_plans() {
    let old = egodrive_shared::weights::AlignedBytes::from_slice(include_bytes!("fixtures/golden-small-v2.policy"));
    let cases = [
        run(&old, None, 10.0, Mode::Deterministic),
        run(&old, None, 10.0, Mode::Sampled(noise())),
        run(&old, Some((9.0, 0.0)), 15.0, Mode::Deterministic),
    ];
    assert_eq!(cases.each_ref().map(|(c, _)| command_hash(c)), GOLDEN_SMALL_V2);
}

/// The version-3 file (committed before recorded settings) still gives the hashes pinned
/// before them, policy id included, and records no settings.
#[test]
fn the_version_3_fixture_gives_the_hashes_pinned_before_recorded_settings() {
    let old = egodrive_shared::weights::AlignedBytes::from_slice(include_bytes!("fixtures/golden-small-v3.policy"));
    assert_eq!(egodrive_shared::WeightFile::parse(old.as_bytes()).unwrap().header().settings, None);
    let cases = [
        run(&old, None, 10.0, Mode::Deterministic),
        run(&old, None, 10.0, Mode::Sampled(noise())),
        run(&old, Some((9.0, 0.0)), 15.0, Mode::Deterministic),
    ];
    assert_eq!(cases.each_ref().map(|(c, _)| command_hash(c)), GOLDEN_SMALL_V3);
    // The version-4 file of the same weights drives bit for bit the same; only the policy id
    // (its CRC) differs.
    let new = egodrive_shared::weights::AlignedBytes::from_slice(FIXTURE);
    for ((mut a, _), (scene, speed, mode)) in cases.into_iter().zip([
        (None, 10.0, Mode::Deterministic),
        (None, 10.0, Mode::Sampled(noise())),
        (Some((9.0, 0.0)), 15.0, Mode::Deterministic),
    ]) {
        let (mut b, _) = run(&new, scene, speed, mode);
        assert_ne!(a.header.policy_id, b.header.policy_id);
        (a.header.policy_id, b.header.policy_id) = (0, 0);
        assert_eq!(command_hash(&a), command_hash(&b));
    }
}

/// A network that also reads the ego state gives fixed bits too.
#[test]
fn a_network_with_ego_inputs_gives_the_golden_hashes() {
    let weights = random_policy(&NetworkShape { ego_inputs: 4, ..SMALL }, 13);
    let hashes = [run(&weights, None, 4.0, Mode::Deterministic), run(&weights, None, 10.0, Mode::Deterministic)]
        .each_ref()
        .map(|(c, _)| command_hash(c));
    println!("ego network hashes: {hashes:#018x?}");
    assert_eq!(hashes, GOLDEN_EGO);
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

/// Hashes of the ego-input network's commands at 4 and 10 m/s.
const GOLDEN_EGO: [u64; 2] = [0x3f5ff9ada6b28e1c, 0x246e1cfc467fa2f5];
/// Hashes of the small-fixture commands, pinned on x86_64 and checked everywhere else. Re-pinned
/// on 2026-12-25 for issue #48: the observation carries a lane model (message version 2), the
/// knots are lane-relative by default (lateral range 4.5 m), the lane frame repairs speeds and
/// offsets one after the other, and the default safety limits moved inside the car
/// controller's ranges (jerk 3.6, curvature 0.18, v²κ 3.6); every hash below changed with it.
const GOLDEN_SMALL: [u64; 3] = [0x116400de44ba083b, 0x6577d92a3f51c25a, 0x18bae44a213a749c];
/// The same for the version-3 file of the same weights, pinned before version 4 (settings).
const GOLDEN_SMALL_V3: [u64; 3] = [0x0780f968d27c2139, 0xcfac1fb1a90561f8, 0x388d5005b75d514a];
/// The same for the version-2 file of the same weights, pinned before version 3 (plans).
const GOLDEN_SMALL_V2: [u64; 3] = [0xb5a657f9931b956d, 0x1a0f6879e00125ec, 0x7ef51d2e46f10962];
/// The same for the version-1 file of the same weights, pinned before version 2.
const GOLDEN_SMALL_V1: [u64; 3] = [0xdc84131ac2e0348c, 0x7849a38d7ad2b4ed, 0x8ec2725501b1ac2b];
/// (Every golden hash includes the policy id, the file's CRC, which format versions 3 and 4
/// changed.)
/// CRC of the generated paper-size weight file, and the hashes of its commands (the second
/// brakes for the car 25 m ahead since the cage sweeps the bumper line pixel by pixel).
const GOLDEN_PAPER: (u32, [u64; 2]) = (0x02e69038, [0x2be76e8cf5f35ec5, 0xae7cb8bd76cb00ce]);

/// The lane frame with a lane model that is not the default (the car 0.6 m right of the centre
/// of a lane bending left, heading 0.05 rad off it), and the ego frame of older policies: both
/// give fixed bits too.
#[test]
fn the_lane_and_ego_frames_give_the_golden_hashes() {
    let weights = egodrive_shared::weights::AlignedBytes::from_slice(FIXTURE);
    let lane = egodrive_shared::LaneModel {
        center_offset: 0.6,
        heading: 0.05,
        curvature: 0.01,
        curvature_rate: 0.0002,
        ..egodrive_shared::LaneModel::centred(3.5)
    };
    let obs = observation(road_scene(&CameraModel::default(), None), 9.0).with_lane(lane);
    let hashes = [
        RuntimeConfig::default(),
        RuntimeConfig { trajectory: TrajectoryConfig::ego_frame(), ..RuntimeConfig::default() },
    ]
    .map(|config| {
        let mut rt = Runtime::new(&weights, config).expect("fixture loads");
        let mut cmd = Command::default();
        rt.step(&obs, Mode::Sampled(noise()), obs.header.timestamp_ns, &mut cmd);
        command_hash(&cmd)
    });
    println!("frame hashes: {hashes:#018x?}");
    assert_ne!(hashes[0], hashes[1], "the frame changes the plan");
    assert_eq!(hashes, GOLDEN_FRAMES);
}

/// Hashes of [`the_lane_and_ego_frames_give_the_golden_hashes`]: lane frame, ego frame.
const GOLDEN_FRAMES: [u64; 2] = [0x21f1fce706eafac0, 0x3f6e2118d3ea55d3];
