//! Deterministic fixtures shared by the runtime's integration tests and benches.
#![allow(dead_code)]

use egodrive_shared::dims::{IMAGE_HEIGHT, IMAGE_WIDTH};
use egodrive_shared::network::TensorKind;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata, encode};
use egodrive_shared::{CameraModel, Class, EgoState, NetworkShape, Observation, SegmentationImage};

/// SplitMix64: a tiny integer PRNG whose stream is the same on every target.
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [−1, 1), exactly representable (24 random bits).
    pub fn unit(&mut self) -> f32 {
        ((self.next_u64() >> 40) as f32 / (1u64 << 23) as f32) - 1.0
    }
}

/// The small network of the committed golden fixture.
pub const SMALL: NetworkShape = NetworkShape {
    downsample: 2,
    conv1_channels: 8,
    conv2_channels: 16,
    actor_hidden: [64, 64],
    critic_hidden: [64, 32],
    ego_inputs: 0,
    plans: 1,
};

/// A policy with uniform weights scaled by 1/√fan-in (He-like), reproducible from `seed`.
pub fn random_policy(shape: &NetworkShape, seed: u64) -> AlignedBytes {
    let mut rng = SplitMix(seed);
    let tensors: Vec<(TensorKind, Vec<f32>)> = shape
        .tensors()
        .iter()
        .map(|spec| {
            let fan_in = match spec.rank {
                4 => spec.dims[0] * spec.dims[1] * spec.dims[2],
                2 => spec.dims[0],
                _ => 1,
            } as f32;
            let scale = match spec.kind {
                TensorKind::ActorLogStd => 0.5,
                k if spec.rank == 1 && k != TensorKind::ActorLogStd => 0.1,
                _ => (3.0 / fan_in).sqrt(),
            };
            let values = (0..spec.len()).map(|_| rng.unit() * scale).collect();
            (spec.kind, values)
        })
        .collect();
    let meta = PolicyMetadata {
        run_id: format!("fixture-{seed}"),
        seed,
        update: 0,
        hyperparameters: vec![("learning_rate".into(), 3e-4), ("batch_size".into(), 1024.0)],
        // Recorded, so the golden fixture exercises the version-4 header on every target.
        settings: Some(egodrive_shared::RuntimeSettings::default()),
    };
    let bytes =
        encode(shape, &meta, |kind| tensors.iter().find(|(k, _)| *k == kind).map(|(_, v)| v.as_slice()).unwrap_or(&[]))
            .expect("fixture policy encodes");
    AlignedBytes::from_slice(&bytes)
}

/// A synthetic but plausible frame: sky, terrain, a three-lane road ahead with lines and
/// shoulders, and `obstacle` (if any) as a box at (x ahead, y left) metres.
pub fn road_scene(camera: &CameraModel, obstacle: Option<(f32, f32)>) -> SegmentationImage {
    let mut img = SegmentationImage::filled(Class::Sky);
    for row in 0..IMAGE_HEIGHT {
        for col in 0..IMAGE_WIDTH {
            let Some((x, y)) = camera.ground_at_pixel(row, col) else { continue };
            let class = match y.abs() {
                a if a < 5.25 && ((a - 1.75).abs() < 0.08) => Class::RoadLine,
                a if a < 5.25 => Class::Road,
                a if a < 7.0 => Class::Shoulder,
                _ => Class::Terrain,
            };
            let class = match obstacle {
                Some((ox, oy)) if x >= ox && (y - oy).abs() < 0.9 => Class::Car,
                _ => class,
            };
            img.set(row, col, class);
        }
    }
    img
}

/// A road that ends `at` metres ahead, terrain across the whole view beyond: every path
/// leaves the road within a moving car's stopping distance, so the corridor rule tries every
/// bend before it brakes (the cage's slowest path).
pub fn road_ending_scene(camera: &CameraModel, at: f32) -> SegmentationImage {
    let mut img = road_scene(camera, None);
    for row in 0..IMAGE_HEIGHT {
        for col in 0..IMAGE_WIDTH {
            if camera.ground_at_pixel(row, col).is_some_and(|(x, _)| x >= at) {
                img.set(row, col, Class::Terrain);
            }
        }
    }
    img
}

/// An observation of `image` at time 1 s, driving at `speed`.
pub fn observation(image: SegmentationImage, speed: f32) -> Observation {
    let ego = EgoState { speed, accel: 0.0, yaw_rate: 0.0, steering: 0.0, timestamp_ns: 1_000_000_000 };
    Observation::new(0, 1, 1_000_000_000, ego, image)
}

/// FNV-1a over the bits of a command's numbers and flags.
pub fn command_hash(cmd: &egodrive_shared::Command) -> u64 {
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |bytes: &[u8]| {
        for b in bytes {
            h ^= *b as u64;
            h = h.wrapping_mul(0x0100_0000_01b3);
        }
    };
    for p in &cmd.trajectory.points {
        for v in p.values() {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    let pol = &cmd.policy;
    for arr in [&pol.raw_action, &pol.mean, &pol.log_std, &pol.log_prob] {
        for v in arr {
            eat(&v.to_bits().to_le_bytes());
        }
    }
    eat(&pol.value.to_bits().to_le_bytes());
    eat(&cmd.safety.flags.0.to_le_bytes());
    eat(&cmd.safety.clamped_values.to_le_bytes());
    eat(&cmd.safety.blend.to_bits().to_le_bytes());
    eat(&cmd.safety.stop_distance.to_bits().to_le_bytes());
    eat(&cmd.header.policy_id.to_le_bytes());
    h
}

/// Limits of a vehicle with wider ranges than the default's (the runtime's defaults before they
/// moved inside the simulator's controller): scenes sized for them say so.
pub fn wide_limits() -> egodrive_shared::SafetyLimits {
    egodrive_shared::SafetyLimits {
        max_decel: 6.0,
        max_jerk: 12.0,
        max_curvature: 0.25,
        max_curvature_rate: 0.03,
        max_lateral_accel: 5.0,
        brake_jerk: 10.0,
        ..Default::default()
    }
}
