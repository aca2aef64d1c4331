//! Any bytes as an experiment config and as a sim config: a config that passes every
//! limit, or an error; never a panic.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let _ = lanekeep_imitation::experiment::ExperimentConfig::from_toml_str(
        &text,
        Path::new("fuzz.toml"),
        Path::new("/nonexistent"),
    );
    if let Ok(sim) = toml::from_str::<lanekeep_sim::SimConfig>(&text) {
        let _ = sim.validate();
    }
});
