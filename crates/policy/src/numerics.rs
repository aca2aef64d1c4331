//! What decides the bits of this machine's float32 kernels, as one line: the vector
//! extensions they dispatch on, and the level-1 data cache that gemm derives its
//! reduction block length from.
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
//! Where gemm reads the L1 from: on Linux, sysfs (`/sys/devices/system/cpu/cpu*/cache`),
//! once per process, not the core it runs on. It walks every CPU's folder and keeps the
//! L1 of the last one it meets, its size divided by the CPUs that share it (two where
//! the hypervisor or the kernel lists SMT siblings), and `kernel_params` floors that at
//! 32 KiB, 2 ways and 64-byte lines. So one machine reads the same L1 every run, hybrid
//! CPUs included, wherever the threads land, and `taskset` does not change it.
//!
//! Golden tables (`tests/golden/*/<platform>/platform.txt`) are exact only where this line, and the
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
    /// The L1 as gemm's block lengths see it: what it read (its own defaults where it
    /// could read nothing), floored as `kernel_params` floors it. Two readings that differ
    /// only below those floors (a 32 KiB L1 that two SMT siblings share reads as 16 KiB)
    /// give the same block lengths, so they are one L1 here.
    pub fn gemm() -> Self {
        Self::as_gemm_uses(gemm_common::cache::CACHE_INFO[0])
    }

    fn as_gemm_uses(read: gemm_common::cache::CacheInfo) -> Self {
        Self {
            bytes: read.cache_bytes.max(32 * 1024),
            ways: read.associativity.max(2),
            line_bytes: read.cache_line_bytes.max(64),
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
    use std::path::Path;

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

    /// One CPU's L1 data cache as sysfs lists it (`cpuN/cache/indexM`), read apart
    /// from gemm: size over the CPUs in its `shared_cpu_list`, ways, line bytes.
    fn sysfs_l1(caches: &Path) -> Option<gemm_common::cache::CacheInfo> {
        let read = |dir: &Path, f: &str| {
            std::fs::read_to_string(dir.join(f))
                .ok()
                .map(|v| v.trim().to_string())
        };
        let dir = std::fs::read_dir(caches)
            .ok()?
            .filter_map(|e| e.ok().map(|e| e.path()))
            .find(|d| {
                read(d, "level").as_deref() == Some("1")
                    && read(d, "type").as_deref() == Some("Data")
            })?;
        let size = read(&dir, "size")?;
        let (digits, unit) = if let Some(d) = size.strip_suffix('K') {
            (d, 1024)
        } else if let Some(d) = size.strip_suffix('M') {
            (d, 1024 * 1024)
        } else {
            (size.as_str(), 1)
        };
        let bytes: usize = digits.parse::<usize>().ok()? * unit;
        let sharers: usize = read(&dir, "shared_cpu_list")?
            .split(',')
            .map(|item| match item.split_once('-') {
                Some((a, b)) => b.parse::<usize>().unwrap() + 1 - a.parse::<usize>().unwrap(),
                None => 1,
            })
            .sum();
        Some(gemm_common::cache::CacheInfo {
            cache_bytes: bytes / sharers.max(1),
            associativity: read(&dir, "ways_of_associativity")?.parse().ok()?,
            cache_line_bytes: read(&dir, "coherency_line_size")?.parse().ok()?,
        })
    }

    /// gemm's L1 against Linux's: it must be one of the L1s sysfs lists for this
    /// machine's CPUs (one where they all match, as here), read the way gemm reads them
    /// and floored the way it uses them. An L1 from gemm's defaults instead of the
    /// CPU's (where they differ) would fail it, and so would the raw reading where SMT
    /// siblings share the L1 (16 KiB read, floored to 32 KiB); and the line must name
    /// that L1, or it would call two different machines the same.
    #[cfg(target_os = "linux")]
    #[test]
    fn the_l1_is_one_that_linux_lists() {
        let cpus = Path::new("/sys/devices/system/cpu");
        let listed: Vec<L1Data> = std::fs::read_dir(cpus)
            .unwrap_or_else(|e| panic!("{}: {e}", cpus.display()))
            .filter_map(|e| e.ok())
            .filter(|e| {
                let name = e.file_name();
                let name = name.to_string_lossy();
                name.strip_prefix("cpu")
                    .is_some_and(|n| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit()))
            })
            .filter_map(|e| sysfs_l1(&e.path().join("cache")))
            .map(L1Data::as_gemm_uses)
            .collect();
        assert!(
            !listed.is_empty(),
            "{} lists no L1 data cache",
            cpus.display()
        );
        let gemm = L1Data::gemm();
        assert!(listed.contains(&gemm), "gemm: {gemm:?}, sysfs: {listed:?}");
        let named = format!(
            "L1d {} B {}-way {} B lines",
            gemm.bytes, gemm.ways, gemm.line_bytes
        );
        assert!(describe().contains(&named), "{}", describe());
    }

    /// The floors: an L1 listed smaller than gemm lets it count is the floor itself, so
    /// a 32 KiB L1 shared by two SMT siblings (read as 16 KiB) keys as the unshared one.
    #[test]
    fn an_l1_below_gemms_floors_keys_as_the_floor() {
        let read = |bytes, ways, line| {
            L1Data::as_gemm_uses(gemm_common::cache::CacheInfo {
                cache_bytes: bytes,
                associativity: ways,
                cache_line_bytes: line,
            })
        };
        assert_eq!(read(16 * 1024, 8, 64), read(32 * 1024, 8, 64));
        assert_eq!(read(0, 1, 32), read(32 * 1024, 2, 64));
        assert_ne!(read(48 * 1024, 12, 64), read(32 * 1024, 8, 64));
    }

    /// The sysfs reader of the test above on made-up trees: sizes in K and M, and the
    /// size divided among the CPUs of `shared_cpu_list` (ranges and single CPUs).
    #[test]
    fn the_sysfs_reader_divides_the_l1_among_the_cpus_sharing_it() {
        let root = std::env::temp_dir().join(format!("lanekeep-numerics-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let cases = [
            ("32K", "0", 32 * 1024),
            ("32K", "0,64", 16 * 1024),
            ("48K", "0-1", 24 * 1024),
            ("1M", "4-7,12", 1024 * 1024 / 5),
        ];
        for (i, (size, shared, want)) in cases.iter().enumerate() {
            let caches = root.join(format!("cpu{i}/cache"));
            for (index, kind) in [("index0", "Instruction"), ("index1", "Data")] {
                let d = caches.join(index);
                std::fs::create_dir_all(&d).unwrap();
                for (f, v) in [
                    ("level", "1"),
                    ("type", kind),
                    ("size", if kind == "Data" { size } else { "64K" }),
                    ("shared_cpu_list", shared),
                    ("ways_of_associativity", "8"),
                    ("coherency_line_size", "64"),
                ] {
                    std::fs::write(d.join(f), format!("{v}\n")).unwrap();
                }
            }
            std::fs::write(caches.join("uevent"), "").unwrap();
            let l1 = sysfs_l1(&caches).expect("an L1 data cache");
            assert_eq!(l1.cache_bytes, *want, "{size} shared by {shared}");
            assert_eq!((l1.associativity, l1.cache_line_bytes), (8, 64));
        }
        assert!(sysfs_l1(&root.join("cpu9/cache")).is_none());
        std::fs::remove_dir_all(&root).unwrap();
    }
}
