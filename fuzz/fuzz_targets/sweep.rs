//! Any bytes as a sweep file: a checked, expanded sweep, or an error; never a panic, and
//! never an unbounded expansion (at most `MAX_CELLS` cells).
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let repo = Path::new(env!("CARGO_MANIFEST_DIR")).join("..");
    if let Ok(spec) = lanekeep_sweep::SweepSpec::parse(&text, &repo.join("fuzz/sweep.toml"), &repo)
    {
        let cells: usize = spec.configs.iter().map(|row| row.len()).sum();
        assert!(cells <= lanekeep_sweep::file::MAX_CELLS);
        let plan = lanekeep_sweep::Plan::new(&spec);
        assert_eq!(plan.cells.len(), cells);
    }
});
