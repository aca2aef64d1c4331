//! Reading a text file with a size limit checked before a byte is allocated, so that a
//! huge or endless input (a wrong path, `/dev/zero`) is an error, not an abort. Every
//! format lanekeep reads (tracks, configs, manifests, results) goes through here.

use std::io::Read;
use std::path::Path;

/// Reads `path` as UTF-8 text of at most `max_bytes` bytes. A larger file is an
/// [`std::io::ErrorKind::InvalidData`] error that states the limit; the caller names the file.
pub fn read_capped(path: &Path, max_bytes: u64) -> std::io::Result<String> {
    let file = std::fs::File::open(path)?;
    let meta = file.metadata()?;
    if meta.is_dir() {
        return Err(std::io::Error::new(
            std::io::ErrorKind::InvalidInput,
            "is a folder, not a file",
        ));
    }
    // The length a file reports can lie (pipes, /proc, a file still growing): read one
    // byte past the limit to know for certain.
    let mut bytes = Vec::with_capacity(meta.len().min(max_bytes) as usize);
    file.take(max_bytes + 1).read_to_end(&mut bytes)?;
    if bytes.len() as u64 > max_bytes {
        return Err(too_large(max_bytes));
    }
    String::from_utf8(bytes).map_err(|e| {
        std::io::Error::new(
            std::io::ErrorKind::InvalidData,
            format!("not UTF-8 text (byte {})", e.utf8_error().valid_up_to()),
        )
    })
}

/// Reads `path` (at most `max_bytes`) as TOML into `T`, absent keys taking `T`'s defaults
/// where it has them. The error is the reason alone, for the caller's error type, which
/// names the file: `what` says what the file should have been ("sim config").
pub fn read_toml<T: serde::de::DeserializeOwned>(
    path: &Path,
    max_bytes: u64,
    what: &str,
) -> Result<T, String> {
    let text = read_capped(path, max_bytes).map_err(|e| format!("cannot read {what}: {e}"))?;
    toml::from_str(&text).map_err(|e| format!("not a {what}: {}", e.to_string().trim_end()))
}

fn too_large(max_bytes: u64) -> std::io::Error {
    std::io::Error::new(
        std::io::ErrorKind::InvalidData,
        format!("larger than the limit of {max_bytes} bytes for this kind of file"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn refuses_what_is_too_large_a_folder_and_binary() {
        let dir = std::env::temp_dir().join(format!("lanekeep-read-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("a.toml");
        std::fs::write(&p, "x = 1\n").unwrap();
        assert_eq!(read_capped(&p, 6).unwrap(), "x = 1\n");
        let e = read_capped(&p, 5).unwrap_err();
        assert!(e.to_string().contains("limit of 5 bytes"), "{e}");
        assert!(
            read_capped(&dir, 100)
                .unwrap_err()
                .to_string()
                .contains("folder")
        );
        std::fs::write(&p, [0xff, 0xfe]).unwrap();
        assert!(
            read_capped(&p, 100)
                .unwrap_err()
                .to_string()
                .contains("UTF-8")
        );
        // An endless file is cut at the limit, not read to the end of memory.
        #[cfg(target_os = "linux")]
        assert!(read_capped(Path::new("/dev/zero"), 1 << 16).is_err());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
