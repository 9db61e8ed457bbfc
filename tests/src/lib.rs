//! Helpers for egodrive's cross-crate integration tests (the tests live in `tests/tests/`).
//!
//! Index of the test files:
//! - `runtime_contract.rs`: a policy written by the host-side encoder drives the no_std
//!   runtime; determinism across independent runtimes and runs.
#![warn(missing_docs)]

use egodrive_shared::NetworkShape;
use egodrive_shared::network::TensorKind;
use egodrive_shared::weights::{AlignedBytes, PolicyMetadata, encode};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};

/// A freshly initialised policy of `shape` (uniform ±√(3/fan-in)), as a host would export it.
pub fn host_policy(shape: &NetworkShape, seed: u64) -> AlignedBytes {
    let mut rng = StdRng::seed_from_u64(seed);
    let tensors: Vec<(TensorKind, Vec<f32>)> = shape
        .tensors()
        .iter()
        .map(|spec| {
            let fan_in = if spec.rank >= 2 { spec.len() / spec.dims[spec.rank as usize - 1] as usize } else { 1 };
            let bound = if spec.rank >= 2 { (3.0 / fan_in as f32).sqrt() } else { 0.05 };
            (spec.kind, (0..spec.len()).map(|_| rng.random_range(-bound..bound)).collect())
        })
        .collect();
    let meta =
        PolicyMetadata { run_id: format!("host-{seed}"), seed, update: 0, hyperparameters: vec![], settings: None };
    let bytes =
        encode(shape, &meta, |k| tensors.iter().find(|(t, _)| *t == k).map_or(&[][..], |(_, v)| v)).expect("encodes");
    AlignedBytes::from_slice(&bytes)
}
