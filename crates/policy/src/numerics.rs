//! What decides the bits of this machine's float32 kernels, as one line: the vector
//! extensions they dispatch on, and the level-1 data cache that gemm reads its reduction
//! block length from.
//!
//! Every product here reduces each output in blocks of `kc` values, gemm's or, bit for
//! bit, the direct kernels' ([`crate::direct::gemm_block_len`] finds gemm's). gemm 0.19
//! derives `kc` from the micro-kernel's shape (the vector extensions) and the L1 data
//! cache's size, associativity and line length, nothing else (`kernel_params` in
//! gemm-common's `cache.rs`). Two CPUs with the same extensions and another L1 can take
//! other block lengths and so give other bits. By that formula a 32 KiB 8-way L1 (Zen 3,
//! Skylake) gives AVX2's f32 kernels `kc` = 512 and a 48 KiB 12-way one (Alder Lake's
//! performance cores, no AVX-512 either) 1,024, so PilotNet's conv2 (600 values a row)
//! is one block there instead of two of 300.
//!
//! Golden tables (`tests/golden/*/platform.txt`) are exact only where this line, and the
//! render adapter, match the ones they were blessed with.

/// The L1 data cache as gemm sees it: bytes, associativity (ways), line bytes.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct L1Data {
    /// Size in bytes.
    pub bytes: usize,
    /// Ways of associativity.
    pub ways: usize,
    /// Line length in bytes.
    pub line_bytes: usize,
}

impl L1Data {
    /// What gemm read from this CPU (its own defaults where it could not read it).
    pub fn gemm() -> Self {
        let l1 = gemm_common::cache::CACHE_INFO[0];
        Self {
            bytes: l1.cache_bytes,
            ways: l1.associativity,
            line_bytes: l1.cache_line_bytes,
        }
    }
}

/// The vector extensions the kernels (candle's gemm, [`crate::direct`], [`crate::wgrad`],
/// [`crate::dgrad`], the ELU) choose between, those this CPU has.
fn extensions() -> Vec<&'static str> {
    #[cfg(target_arch = "x86_64")]
    {
        [
            ("avx2", std::arch::is_x86_feature_detected!("avx2")),
            ("fma", std::arch::is_x86_feature_detected!("fma")),
            ("avx512f", std::arch::is_x86_feature_detected!("avx512f")),
        ]
        .into_iter()
        .filter_map(|(name, on)| on.then_some(name))
        .collect()
    }
    #[cfg(not(target_arch = "x86_64"))]
    {
        Vec::new()
    }
}

/// The line for `arch`, `extensions` and `l1`, e.g.
/// `x86_64 [avx2 fma]; L1d 32768 B 8-way 64 B lines`.
fn line(arch: &str, extensions: &[&str], l1: L1Data) -> String {
    format!(
        "{arch} [{}]; L1d {} B {}-way {} B lines",
        extensions.join(" "),
        l1.bytes,
        l1.ways,
        l1.line_bytes
    )
}

/// This machine's line: what two machines must share for the kernels to give the same
/// bits (with the same binary).
pub fn describe() -> String {
    line(std::env::consts::ARCH, &extensions(), L1Data::gemm())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_line_names_the_extensions_and_the_l1_that_decide_the_block_length() {
        let l1 = L1Data {
            bytes: 32768,
            ways: 8,
            line_bytes: 64,
        };
        assert_eq!(
            line("x86_64", &["avx2", "fma"], l1),
            "x86_64 [avx2 fma]; L1d 32768 B 8-way 64 B lines"
        );
        let wider = L1Data {
            bytes: 49152,
            ways: 12,
            ..l1
        };
        assert_ne!(
            line("x86_64", &["avx2", "fma"], l1),
            line("x86_64", &["avx2", "fma"], wider)
        );
        assert!(
            describe().starts_with(std::env::consts::ARCH),
            "{}",
            describe()
        );
    }

    /// gemm's reading of the L1 data cache against Linux's (sysfs, from the same CPUID
    /// leaves but read apart from gemm): a line built from gemm's defaults instead of the
    /// CPU's would call two different machines the same.
    #[cfg(target_os = "linux")]
    #[test]
    fn the_l1_is_the_one_linux_reports() {
        let read = |dir: &std::path::Path, f: &str| {
            std::fs::read_to_string(dir.join(f))
                .unwrap_or_else(|e| panic!("{}/{f}: {e}", dir.display()))
                .trim()
                .to_string()
        };
        let caches = std::path::Path::new("/sys/devices/system/cpu/cpu0/cache");
        let dir = std::fs::read_dir(caches)
            .unwrap_or_else(|e| panic!("{}: {e}", caches.display()))
            .map(|e| e.unwrap().path())
            .filter(|d| d.join("level").is_file())
            .find(|d| read(d, "level") == "1" && read(d, "type") == "Data")
            .expect("sysfs lists an L1 data cache");
        let size = read(&dir, "size");
        let kib: usize = size
            .strip_suffix('K')
            .and_then(|k| k.parse().ok())
            .unwrap_or_else(|| panic!("{}/size: {size}", dir.display()));
        let sysfs = L1Data {
            bytes: kib * 1024,
            ways: read(&dir, "ways_of_associativity").parse().unwrap(),
            line_bytes: read(&dir, "coherency_line_size").parse().unwrap(),
        };
        assert_eq!(L1Data::gemm(), sysfs);
    }
}
