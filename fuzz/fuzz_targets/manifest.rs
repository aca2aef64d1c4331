//! Any bytes as a dataset's manifest.json and labels.csv (split at the first 0xff byte),
//! beside one real frames chunk: the dataset opens or is refused; never a panic, an abort
//! or an allocation from an unchecked count.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let (manifest, labels) = match data.iter().position(|&b| b == 0xff) {
        Some(i) => (&data[..i], &data[i + 1..]),
        None => (data, &[][..]),
    };
    let dir = std::env::temp_dir().join(format!("lanekeep-fuzz-manifest-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("scratch folder");
    std::fs::write(dir.join("manifest.json"), manifest).expect("write");
    std::fs::write(dir.join("labels.csv"), labels).expect("write");
    std::fs::write(dir.join("frames-00000.bin"), [7u8; 2 * 8 * 4 * 3]).expect("write");
    if let Ok(ds) = lanekeep_imitation::Dataset::open(&dir) {
        let _ = ds.all_frames();
    }
    let _ = lanekeep_imitation::DatasetWriter::append(&dir);
});
