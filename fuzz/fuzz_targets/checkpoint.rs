//! Any bytes as a checkpoint's JSON and weights (split at the first 0xff byte): a network
//! or an error naming the file; never a panic, an abort or an allocation from an unchecked
//! architecture.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let (json, weights) = match data.iter().position(|&b| b == 0xff) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let _ = lanekeep_policy::checkpoint_from_bytes(
        &String::from_utf8_lossy(json),
        weights,
        Path::new("fuzz.json"),
        Path::new("fuzz.safetensors"),
        &candle_core::Device::Cpu,
    );
});
