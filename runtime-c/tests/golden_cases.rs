//! The golden cases as the C harnesses read them (`tests/fixtures/golden-small.cases`), and
//! their hashes through the C interface (`tests/fixtures/golden-small.hashes`): the same as
//! the runtime's own golden test, which pins the same hashes (`runtime/tests/golden.rs`).

#[path = "../../runtime/tests/support/mod.rs"]
mod support;

use core::ffi::c_void;

use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_runtime_c::ffi::{egodrive_runtime_init, egodrive_runtime_step};
use egodrive_runtime_c::{EGODRIVE_RUNTIME_MEMORY_SIZE, EgodriveOutcome, EgodriveStatus};
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{CameraModel, Command, Observation};
use support::{SplitMix, command_hash, observation, road_scene};

const WEIGHTS: &[u8] = include_bytes!("../../runtime/tests/fixtures/golden-small.policy");
const CASES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/golden-small.cases");
const HASHES: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/tests/fixtures/golden-small.hashes");

/// The runtime golden test's small-fixture cases: (observation, noise or none).
fn cases() -> Vec<(Observation, Option<[f32; 12]>)> {
    let camera = CameraModel::default();
    let mut rng = SplitMix(99);
    let noise: [f32; 12] = core::array::from_fn(|_| rng.unit() * 2.0);
    vec![
        (observation(road_scene(&camera, None), 10.0), None),
        (observation(road_scene(&camera, None), 10.0), Some(noise)),
        (observation(road_scene(&camera, Some((9.0, 0.0))), 15.0), None),
    ]
}

/// The cases file: "EGDCASE1", count u32, reserved u32, then per case the observation as
/// laid out in C (header, ego, lane, image), `now_ns` u64, `sampled` u32, 12 noise f32,
/// reserved u32 — every number little-endian, every case 21,312 bytes (a multiple of 8, so each
/// observation stays 8-byte aligned in a 16-aligned buffer).
fn encode(cases: &[(Observation, Option<[f32; 12]>)]) -> Vec<u8> {
    let mut out = b"EGDCASE1".to_vec();
    out.extend((cases.len() as u32).to_le_bytes());
    out.extend(0u32.to_le_bytes());
    for (obs, noise) in cases {
        let h = &obs.header;
        out.extend(h.version.to_le_bytes());
        out.extend(h.agent.to_le_bytes());
        out.extend(h.sequence.to_le_bytes());
        out.extend(h.timestamp_ns.to_le_bytes());
        for v in [h.height, h.width, h.channels, h.reserved] {
            out.extend(v.to_le_bytes());
        }
        let e = &obs.ego;
        for v in [e.speed, e.accel, e.yaw_rate, e.steering] {
            out.extend(v.to_le_bytes());
        }
        out.extend(e.timestamp_ns.to_le_bytes());
        let l = &obs.lane;
        for v in [l.center_offset, l.heading, l.curvature, l.curvature_rate, l.width] {
            out.extend(v.to_le_bytes());
        }
        out.extend([l.lanes_left, l.lanes_right, l.valid, l.reserved]);
        out.extend(obs.image.pixels);
        out.extend(h.timestamp_ns.to_le_bytes());
        out.extend(u32::from(noise.is_some()).to_le_bytes());
        for v in noise.unwrap_or([0.0; 12]) {
            out.extend(v.to_le_bytes());
        }
        out.extend(0u32.to_le_bytes());
    }
    out
}

#[test]
fn committed_cases_are_what_the_generator_writes() {
    let bytes = encode(&cases());
    assert_eq!(bytes.len(), 16 + 3 * 21_312);
    if std::env::var_os("EGODRIVE_WRITE_FIXTURES").is_some() {
        std::fs::write(CASES, &bytes).unwrap();
    }
    let committed = std::fs::read(CASES).expect("cases file");
    assert!(
        committed == bytes,
        "regenerate with EGODRIVE_WRITE_FIXTURES=1 cargo test -p egodrive-runtime-c --test golden_cases"
    );
}

/// 16-byte aligned runtime memory.
#[repr(C, align(16))]
struct Memory([u8; EGODRIVE_RUNTIME_MEMORY_SIZE]);

#[test]
fn the_c_interface_gives_the_committed_hashes_and_the_rust_runtime_agrees() {
    let weights = AlignedBytes::from_slice(WEIGHTS);
    let mut memory = Box::new(Memory([0; EGODRIVE_RUNTIME_MEMORY_SIZE]));
    let mem = memory.0.as_mut_ptr().cast::<c_void>();
    // SAFETY: the memory and the weights outlive every call below.
    let status =
        unsafe { egodrive_runtime_init(mem, memory.0.len(), weights.as_ptr(), weights.len(), core::ptr::null()) };
    assert_eq!(status, EgodriveStatus::Ok);
    let mut rust = Runtime::new(&weights, RuntimeConfig::default()).unwrap();
    let mut hashes = Vec::new();
    for (obs, noise) in cases() {
        let mut cmd = Command::default();
        let mut outcome = EgodriveOutcome::Nominal;
        let noise_ptr = noise.as_ref().map_or(core::ptr::null(), |n| n.as_ptr());
        // SAFETY: every pointer is to a live, aligned value of its type.
        let status =
            unsafe { egodrive_runtime_step(mem, &obs, noise_ptr, obs.header.timestamp_ns, &mut cmd, &mut outcome) };
        assert_eq!(status, EgodriveStatus::Ok);
        let mut direct = Command::default();
        let mode = noise.map_or(Mode::Deterministic, Mode::Sampled);
        let direct_status = rust.step(&obs, mode, obs.header.timestamp_ns, &mut direct);
        assert_eq!(command_hash(&cmd), command_hash(&direct));
        assert_eq!(outcome, direct_status.into());
        hashes.push(format!("{:#018x}", command_hash(&cmd)));
    }
    let committed = std::fs::read_to_string(HASHES).expect("hashes file");
    assert_eq!(committed.lines().collect::<Vec<_>>(), hashes);
}
