//! Any bytes as a track file: a track or an error naming the file; never a panic, an
//! abort or an allocation beyond the format's limits.
#![no_main]

use std::path::Path;

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let text = String::from_utf8_lossy(data);
    let limits = lanekeep_track::Limits::default();
    if let Ok(track) = lanekeep_track::Track::from_toml_str(&text, Path::new("fuzz.toml"), &limits)
    {
        assert!(track.length() <= lanekeep_track::format::MAX_ROUTE_M);
        // A track that loads can be queried anywhere.
        let _ = track.point_at(track.length() * 0.5);
        let _ = track.curves();
    }
});
