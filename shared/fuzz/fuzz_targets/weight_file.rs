//! Weight-file decoding never panics, and whatever it accepts the runtime can load and step.
//!
//! `RUSTC_BOOTSTRAP=1 cargo fuzz run weight_file -- -max_total_time=60` (from `shared/`;
//! `.ci/run` seeds the corpus with the golden fixture).
#![no_main]

use egodrive_runtime::{Mode, Runtime, RuntimeConfig};
use egodrive_shared::weights::AlignedBytes;
use egodrive_shared::{Class, Command, EgoState, Observation, SegmentationImage, WeightFile};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    check(data);
    // Again with the CRC trailer made to match, so mutations reach the header decoder, the
    // shape and tensor-table checks and the runtime instead of stopping at the checksum.
    if data.len() >= 4 {
        let mut fixed = data.to_vec();
        let body = fixed.len() - 4;
        let crc = crc::Crc::<u32>::new(&crc::CRC_32_ISO_HDLC).checksum(&fixed[..body]);
        fixed[body..].copy_from_slice(&crc.to_le_bytes());
        check(&fixed);
    }
});

fn check(data: &[u8]) {
    let bytes = AlignedBytes::from_slice(data);
    if WeightFile::parse(&bytes).is_ok() {
        let mut rt = Runtime::new(&bytes, RuntimeConfig::default()).expect("a parsed file loads");
        let ego = EgoState { speed: 8.0, ..Default::default() };
        let obs = Observation::new(0, 0, 0, ego, SegmentationImage::filled(Class::Road));
        let mut cmd = Command::default();
        rt.step(&obs, Mode::Deterministic, 0, &mut cmd);
    }
}
