//! The weight file is refused, with a distinct error, when it is truncated, corrupted, of
//! another version, of the wrong shape, misaligned or non-finite, and never panics.

mod support;

use egodrive_runtime::{LoadError, Runtime, RuntimeConfig};
use egodrive_shared::network::{ShapeError, TensorKind, layout_fingerprint};
use egodrive_shared::weights::{AlignedBytes, PREAMBLE_LEN, PolicyMetadata, WeightHeader, assemble, encode};
use egodrive_shared::{NetworkShape, WeightError, WeightFile};
use support::*;

fn fixture() -> AlignedBytes {
    AlignedBytes::from_slice(include_bytes!("fixtures/golden-small.policy"))
}

fn parse(bytes: &[u8]) -> Result<(), WeightError> {
    WeightFile::parse(&AlignedBytes::from_slice(bytes)).map(|_| ())
}

/// Splits a valid file into its header and data region.
fn parts(bytes: &[u8]) -> (WeightHeader, Vec<u8>) {
    let file = WeightFile::parse(bytes).unwrap();
    let header = file.header().clone();
    let data_len = u32::from_le_bytes(bytes[16..20].try_into().unwrap()) as usize;
    let start = bytes.len() - 4 - data_len;
    (header, bytes[start..bytes.len() - 4].to_vec())
}

#[test]
fn a_valid_file_round_trips() {
    let bytes = fixture();
    let file = WeightFile::parse(&bytes).expect("valid");
    assert_eq!(*file.shape(), SMALL);
    assert_eq!(file.header().run_id.as_str(), "fixture-7");
    assert_eq!(file.header().seed, 7);
    assert_eq!(file.header().hyperparameters[0].name.as_str(), "learning_rate");
    assert_eq!(file.tensor(TensorKind::Conv1Weight).len(), 8 * 8 * 3 * 8);
    // Tensors are borrowed in place, 16-byte aligned.
    assert_eq!(file.tensor(TensorKind::ActorFc1Weight).as_ptr() as usize % 16, 0);
    assert!(Runtime::new(&bytes, RuntimeConfig::default()).is_ok());
}

#[test]
fn every_truncation_is_refused_as_truncated() {
    let bytes = fixture();
    for len in (0..bytes.len()).step_by(97).chain([bytes.len() - 1, 27, 28, 8]) {
        match parse(&bytes[..len]) {
            Err(WeightError::Truncated { got, .. }) => assert_eq!(got, len),
            other => panic!("prefix of {len} bytes gave {other:?}"),
        }
    }
}

#[test]
fn a_flipped_bit_is_refused_by_the_crc() {
    let bytes = fixture();
    for pos in (PREAMBLE_LEN..bytes.len() - 4).step_by(331) {
        for bit in [0u8, 5] {
            let mut b = bytes.to_vec();
            b[pos] ^= 1 << bit;
            assert!(matches!(parse(&b), Err(WeightError::CrcMismatch { .. })), "flip at {pos}.{bit}");
        }
    }
}

#[test]
fn another_version_is_refused() {
    let mut b = fixture().to_vec();
    b[8..12].copy_from_slice(&5u32.to_le_bytes());
    assert_eq!(parse(&b), Err(WeightError::UnsupportedVersion(5)));
    let mut b = fixture().to_vec();
    b[0] = b'X';
    assert_eq!(parse(&b), Err(WeightError::BadMagic));
}

/// A file written before ego inputs existed (format version 1, committed as it was) still
/// loads, as the image-only network it is, with the very tensors the version-2 file holds.
#[test]
fn a_version_1_file_is_read_as_an_image_only_network() {
    let old = AlignedBytes::from_slice(include_bytes!("fixtures/golden-small-v1.policy"));
    assert_eq!(u32::from_le_bytes(old[8..12].try_into().unwrap()), 1);
    let (old_file, new) = (WeightFile::parse(&old).expect("version 1 loads"), fixture());
    let new_file = WeightFile::parse(&new).unwrap();
    assert_eq!(u32::from_le_bytes(new[8..12].try_into().unwrap()), egodrive_shared::weights::FORMAT_VERSION);
    assert_eq!(*old_file.shape(), SMALL);
    assert_eq!(old_file.shape().ego_inputs, 0);
    assert_eq!(old_file.header(), &without_settings(new_file.header()));
    for spec in SMALL.tensors() {
        assert_eq!(old_file.tensor(spec.kind), new_file.tensor(spec.kind), "{:?}", spec.kind);
    }
}

/// A file written before plans existed (format version 2, committed as it was) still loads,
/// as the network of one plan it is, with the very tensors the current file holds.
#[test]
fn a_version_2_file_is_read_as_a_network_of_one_plan() {
    let old = AlignedBytes::from_slice(include_bytes!("fixtures/golden-small-v2.policy"));
    assert_eq!(u32::from_le_bytes(old[8..12].try_into().unwrap()), 2);
    let (old_file, new) = (WeightFile::parse(&old).expect("version 2 loads"), fixture());
    let new_file = WeightFile::parse(&new).unwrap();
    assert_eq!(old_file.shape().plans, 1);
    assert_eq!(old_file.header(), &without_settings(new_file.header()));
    for spec in SMALL.tensors() {
        assert_eq!(old_file.tensor(spec.kind), new_file.tensor(spec.kind), "{:?}", spec.kind);
    }
}

/// `header` as a file before version 4 states it: no recorded settings.
fn without_settings(header: &egodrive_shared::WeightHeader) -> egodrive_shared::WeightHeader {
    egodrive_shared::WeightHeader { settings: None, ..header.clone() }
}

/// A file written before recorded settings (format version 3, committed as it was) still
/// loads, recording none, with the very header and tensors the current file holds otherwise.
#[test]
fn a_version_3_file_is_read_as_recording_no_settings() {
    let old = AlignedBytes::from_slice(include_bytes!("fixtures/golden-small-v3.policy"));
    assert_eq!(u32::from_le_bytes(old[8..12].try_into().unwrap()), 3);
    let (old_file, new) = (WeightFile::parse(&old).expect("version 3 loads"), fixture());
    let new_file = WeightFile::parse(&new).unwrap();
    assert_eq!(old_file.header().settings, None);
    assert_eq!(new_file.header().settings, Some(egodrive_shared::RuntimeSettings::default()));
    assert_eq!(old_file.header(), &without_settings(new_file.header()));
    for spec in SMALL.tensors() {
        assert_eq!(old_file.tensor(spec.kind), new_file.tensor(spec.kind), "{:?}", spec.kind);
    }
}

/// The settings a file records survive a round trip; `restamp` changes them and nothing else;
/// settings no runtime could use are a refused file.
#[test]
fn recorded_settings_round_trip_and_unusable_ones_are_refused() {
    use egodrive_shared::weights::restamp;
    use egodrive_shared::{LateralFrame, RuntimeSettings, TrajectoryConfig};
    let new = fixture();
    let file = WeightFile::parse(&new).unwrap();
    let ego = RuntimeSettings { trajectory: TrajectoryConfig::ego_frame(), ..RuntimeSettings::default() };
    let stamped = AlignedBytes::from_slice(&restamp(&file, Some(ego)).unwrap());
    let again = WeightFile::parse(&stamped).unwrap();
    assert_eq!(again.header().settings, Some(ego));
    assert_eq!(&without_settings(again.header()), &without_settings(file.header()));
    for spec in SMALL.tensors() {
        assert_eq!(again.tensor(spec.kind), file.tensor(spec.kind), "{:?}", spec.kind);
    }
    let mut bad = ego;
    bad.limits.max_jerk = f32::NAN;
    let b = AlignedBytes::from_slice(&restamp(&file, Some(bad)).unwrap());
    assert_eq!(parse(&b), Err(WeightError::BadSettings));
    let mut bad = ego;
    bad.trajectory.lateral_frame = LateralFrame(7);
    // A frame without a name is written as one no reader knows: the header does not decode.
    let b = AlignedBytes::from_slice(&restamp(&file, Some(bad)).unwrap());
    assert!(matches!(parse(&b), Err(WeightError::HeaderDecode | WeightError::BadSettings)), "{:?}", parse(&b).err());
}

/// Several plans widen the mean head alone: each plan's 12 outputs, then a score each.
#[test]
fn plans_widen_the_mean_head_alone() {
    let shape = NetworkShape { plans: 3, ..SMALL };
    let file_bytes = random_policy(&shape, 7);
    let file = WeightFile::parse(&file_bytes).expect("valid");
    assert_eq!(file.shape().plans, 3);
    assert_eq!(file.tensor(TensorKind::ActorMeanWeight).len(), 64 * 39);
    assert_eq!(file.tensor(TensorKind::ActorMeanBias).len(), 39);
    assert_eq!(file.tensor(TensorKind::ActorLogStd).len(), 12);
    let one = WeightFile::parse(&fixture()).map(|f| f.tensor(TensorKind::ActorFc2Weight).len()).unwrap();
    assert_eq!(file.tensor(TensorKind::ActorFc2Weight).len(), one);
    for plans in [0, 4] {
        let bad = NetworkShape { plans, ..SMALL };
        assert_eq!(bad.validate(), Err(ShapeError::Plans(plans)));
    }
}

#[test]
fn ego_inputs_add_rows_to_both_heads_first_weights() {
    let shape = NetworkShape { ego_inputs: 2, ..SMALL };
    let bytes = random_policy(&shape, 7);
    let file = WeightFile::parse(&bytes).expect("valid");
    assert_eq!(file.shape().ego_inputs, 2);
    assert_eq!(file.tensor(TensorKind::ActorFc1Weight).len(), (SMALL.flat_len() + 2) * 64);
    assert_eq!(file.tensor(TensorKind::CriticFc1Weight).len(), (SMALL.flat_len() + 2) * 64);
    assert_ne!(layout_fingerprint(&shape), layout_fingerprint(&SMALL));
    let (mut header, data) = parts(&bytes);
    header.network.ego_inputs = 5;
    let b = assemble(&header, &data).unwrap();
    assert_eq!(parse(&b), Err(WeightError::Shape(ShapeError::EgoInputs(5))));
}

#[test]
fn a_wrong_tensor_shape_is_refused() {
    let (mut header, data) = parts(&fixture());
    header.tensors[4].spec.dims[1] += 1; // actor fc1 one unit wider than the header says
    let b = assemble(&header, &data).unwrap();
    assert_eq!(parse(&b), Err(WeightError::TensorShape { index: 4 }));
}

#[test]
fn a_shape_beyond_the_runtime_maxima_is_refused() {
    let (mut header, data) = parts(&fixture());
    header.network.conv1_channels = 17;
    let b = assemble(&header, &data).unwrap();
    assert_eq!(parse(&b), Err(WeightError::Shape(ShapeError::LayerWidth { layer: 0, width: 17 })));
    let wide = NetworkShape { actor_hidden: [512, 256], ..NetworkShape::PAPER };
    let e = encode(&wide, &PolicyMetadata::default(), |_| &[]).unwrap_err();
    assert!(e.to_string().contains("shape"), "{e}");
}

#[test]
fn another_layout_convention_is_refused() {
    let (mut header, data) = parts(&fixture());
    header.layout_fingerprint ^= 1;
    let b = assemble(&header, &data).unwrap();
    let expected = layout_fingerprint(&SMALL);
    assert_eq!(parse(&b), Err(WeightError::LayoutMismatch { stored: expected ^ 1, expected }));
}

#[test]
fn trailing_bytes_are_refused() {
    let mut b = fixture().to_vec();
    b.extend_from_slice(&[0; 16]);
    assert!(matches!(parse(&b), Err(WeightError::TrailingBytes { .. })));
}

#[test]
fn a_misaligned_buffer_is_refused() {
    let bytes = fixture();
    let mut shifted = vec![0u8; bytes.len() + 1];
    shifted[1..].copy_from_slice(&bytes);
    let aligned = AlignedBytes::from_slice(&shifted);
    assert_eq!(WeightFile::parse(&aligned[1..]).map(|_| ()), Err(WeightError::Misaligned));
}

#[test]
fn a_nan_parameter_is_refused() {
    let (header, mut data) = parts(&fixture());
    let at = header.tensors[TensorKind::CriticFc2Weight as usize].offset as usize + 8;
    data[at..at + 4].copy_from_slice(&f32::NAN.to_le_bytes());
    let b = assemble(&header, &data).unwrap();
    assert_eq!(parse(&b), Err(WeightError::NonFinite { kind: TensorKind::CriticFc2Weight }));
    let err = Runtime::new(&AlignedBytes::from_slice(&b), RuntimeConfig::default()).unwrap_err();
    assert_eq!(err, LoadError::Weights(WeightError::NonFinite { kind: TensorKind::CriticFc2Weight }));
}

#[test]
fn the_failures_are_distinct_errors() {
    use std::mem::discriminant;
    let bytes = fixture();
    let truncated = parse(&bytes[..100]).unwrap_err();
    let mut flipped = bytes.to_vec();
    flipped[1000] ^= 4;
    let flipped = parse(&flipped).unwrap_err();
    let mut version = bytes.to_vec();
    version[8] = 9;
    let version = parse(&version).unwrap_err();
    let (mut header, data) = parts(&bytes);
    header.tensors[2].spec.dims[3] = 15;
    let shape = parse(&assemble(&header, &data).unwrap()).unwrap_err();
    let kinds = [truncated, flipped, version, shape].map(|e| discriminant(&e));
    for i in 0..kinds.len() {
        for j in i + 1..kinds.len() {
            assert_ne!(kinds[i], kinds[j]);
        }
    }
}

#[test]
fn bad_configs_are_refused_before_weights() {
    let bytes = fixture();
    let mut cfg = RuntimeConfig::default();
    cfg.limits.max_speed = f32::NAN;
    assert_eq!(Runtime::new(&bytes, cfg).unwrap_err(), LoadError::SafetyLimits);
    let mut cfg = RuntimeConfig::default();
    cfg.trajectory.knot_dt = 0.0;
    assert_eq!(Runtime::new(&bytes, cfg).unwrap_err(), LoadError::TrajectoryConfig);
    let mut cfg = RuntimeConfig::default();
    cfg.camera.hfov = 4.0;
    assert_eq!(Runtime::new(&bytes, cfg).unwrap_err(), LoadError::Camera);
}

#[test]
fn random_garbage_never_panics() {
    let mut rng = SplitMix(3);
    let valid = fixture();
    for _ in 0..2000 {
        let mut b = valid.to_vec();
        let len = (rng.next_u64() as usize) % (b.len() + 64);
        b.resize(len, 0);
        for _ in 0..(rng.next_u64() % 8) {
            if !b.is_empty() {
                let i = rng.next_u64() as usize % b.len();
                b[i] = rng.next_u64() as u8;
            }
        }
        let _ = parse(&b);
    }
}
