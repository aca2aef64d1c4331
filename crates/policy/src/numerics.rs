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

use std::path::Path;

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

/// The L1 data cache that Linux lists in one CPU's `cache/` folder of sysfs
/// (`/sys/devices/system/cpu/cpuN/cache`), or `None` where it lists none or not in the
/// usual form.
fn sysfs_l1(caches: &Path) -> Option<L1Data> {
    let read = |dir: &Path, f: &str| {
        std::fs::read_to_string(dir.join(f))
            .ok()
            .map(|v| v.trim().to_string())
    };
    let dir = std::fs::read_dir(caches)
        .ok()?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .find(|d| {
            read(d, "level").as_deref() == Some("1") && read(d, "type").as_deref() == Some("Data")
        })?;
    let kib: usize = read(&dir, "size")?.strip_suffix('K')?.parse().ok()?;
    Some(L1Data {
        bytes: kib * 1024,
        ways: read(&dir, "ways_of_associativity")?.parse().ok()?,
        line_bytes: read(&dir, "coherency_line_size")?.parse().ok()?,
    })
}

/// The distinct L1 data caches of the CPUs under `cpus` (sysfs's
/// `/sys/devices/system/cpu`), in the order first met by CPU number.
fn l1_kinds(cpus: &Path) -> Vec<L1Data> {
    let Ok(entries) = std::fs::read_dir(cpus) else {
        return Vec::new();
    };
    let mut numbered: Vec<(usize, std::path::PathBuf)> = entries
        .filter_map(|e| {
            let e = e.ok()?;
            let n = e.file_name().to_str()?.strip_prefix("cpu")?.parse().ok()?;
            Some((n, e.path()))
        })
        .collect();
    numbered.sort();
    let mut kinds = Vec::new();
    for (_, cpu) in numbered {
        if let Some(l1) = sysfs_l1(&cpu.join("cache"))
            && !kinds.contains(&l1)
        {
            kinds.push(l1);
        }
    }
    kinds
}

/// A warning for a machine whose cores do not all have the same L1 data cache (hybrid
/// CPUs: Alder Lake's performance and efficiency cores), where gemm takes its block
/// length from the L1 of whichever core its first product ran on, so that two runs of
/// one config and seed can give different bits; `None` where they all match (or Linux
/// does not list them).
pub fn uneven_l1_warning() -> Option<String> {
    uneven_l1_in(Path::new("/sys/devices/system/cpu"))
}

fn uneven_l1_in(cpus: &Path) -> Option<String> {
    let kinds = l1_kinds(cpus);
    (kinds.len() > 1).then(|| {
        let list: Vec<String> = kinds
            .iter()
            .map(|l| format!("{} B {}-way", l.bytes, l.ways))
            .collect();
        format!(
            "this machine's cores have L1 data caches of {} kinds ({}): gemm's block \
             length, and so the results' last bits, can differ from run to run; pin the \
             process to cores of one kind (taskset) for bit-identical results",
            kinds.len(),
            list.join(", ")
        )
    })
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
    /// leaves but read apart from gemm), and this machine's line naming it: a line built
    /// from gemm's defaults instead of the CPU's, or without the L1, would call two
    /// different machines the same.
    #[cfg(target_os = "linux")]
    #[test]
    fn the_l1_is_the_one_linux_reports() {
        let caches = Path::new("/sys/devices/system/cpu/cpu0/cache");
        let sysfs = sysfs_l1(caches)
            .unwrap_or_else(|| panic!("{} lists no L1 data cache", caches.display()));
        assert_eq!(L1Data::gemm(), sysfs);
        // And the line names it: a key without it would call the two L1s above the same.
        let named = format!(
            "L1d {} B {}-way {} B lines",
            sysfs.bytes, sysfs.ways, sysfs.line_bytes
        );
        assert!(describe().contains(&named), "{}", describe());
    }

    /// A made-up sysfs tree: CPUs 0 and 1 with the L1s given, and the entries beside
    /// them that are not CPUs.
    fn tree(name: &str, l1s: &[(&str, &str)]) -> std::path::PathBuf {
        let root =
            std::env::temp_dir().join(format!("lanekeep-numerics-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        for (i, (size, ways)) in l1s.iter().enumerate() {
            let caches = root.join(format!("cpu{i}/cache"));
            for (index, level, kind, size) in [
                ("index0", "1", "Data", *size),
                ("index1", "1", "Instruction", "64K"),
            ] {
                let d = caches.join(index);
                std::fs::create_dir_all(&d).unwrap();
                for (f, v) in [
                    ("level", level),
                    ("type", kind),
                    ("size", size),
                    ("ways_of_associativity", ways),
                    ("coherency_line_size", "64"),
                ] {
                    std::fs::write(d.join(f), format!("{v}\n")).unwrap();
                }
            }
            std::fs::write(caches.join("uevent"), "").unwrap();
        }
        std::fs::create_dir_all(root.join("cpufreq")).unwrap();
        std::fs::write(root.join("online"), "0-1\n").unwrap();
        root
    }

    #[test]
    fn cores_with_two_kinds_of_l1_are_named_and_cores_of_one_kind_are_not() {
        let hybrid = tree("hybrid", &[("48K", "12"), ("32K", "8")]);
        let w = uneven_l1_in(&hybrid).expect("two kinds of L1");
        assert!(w.contains("2 kinds (49152 B 12-way, 32768 B 8-way)"), "{w}");
        let even = tree("even", &[("32K", "8"), ("32K", "8")]);
        assert_eq!(l1_kinds(&even).len(), 1);
        assert_eq!(uneven_l1_in(&even), None);
        assert_eq!(uneven_l1_in(&hybrid.join("missing")), None);
        for d in [hybrid, even] {
            std::fs::remove_dir_all(d).unwrap();
        }
    }
}
