//! Golden tables for several platforms side by side: one folder per platform under a
//! root (`tests/golden/tiny/<platform's folder name>/`), each holding its tables and a
//! `platform.txt` with the platform's line ([`crate::golden::platform`]).
//!
//! A platform decides the last bits of a closed-loop run, so a table is golden only on
//! the platform it was blessed on. With one set per platform, every platform that has
//! been blessed gets an exact comparison, not only the last one a developer used.
//!
//! A set is only good for the tree it was blessed on, and a developer can bless only the
//! platform they are on. So blessing a change that moved the results (this platform's
//! tables differ from its set, or it had none) removes the other platforms' sets, which
//! are stale now and could not be re-blessed from here; they are named in [`Blessed`].
//! A bless that leaves this platform's tables as they were keeps them, and
//! [`Bless::Add`] (adding a platform to a tree whose results did not move) always does.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use crate::error::{ReportError, Result};

/// The file in each set that names its platform.
pub const PLATFORM_FILE: &str = "platform.txt";

/// How a bless treats the other platforms' sets.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Bless {
    /// After a change meant to move the results: write this platform's set, and remove
    /// the others if this platform's tables moved (or it had no set).
    Replace,
    /// Add or rewrite this platform's set and keep every other one: for a tree whose
    /// results did not move, blessed on a platform that had no set yet.
    Add,
}

impl Bless {
    /// The mode a `LANEKEEP_BLESS` value asks for: `add` adds, anything else replaces.
    pub fn from_env_value(value: &str) -> Self {
        if value.trim().eq_ignore_ascii_case("add") {
            Self::Add
        } else {
            Self::Replace
        }
    }
}

/// One platform's golden tables.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct GoldenSet {
    /// Its folder.
    pub dir: PathBuf,
    /// The platform it was blessed on (its `platform.txt`, trimmed).
    pub platform: String,
}

impl GoldenSet {
    /// The text of one of its tables.
    pub fn table(&self, name: &str) -> Result<String> {
        let path = self.dir.join(name);
        std::fs::read_to_string(&path).map_err(|e| ReportError::Input {
            path,
            reason: format!(
                "cannot read this golden table of platform {:?}: {e} (bless with LANEKEEP_BLESS=1)",
                self.platform
            ),
        })
    }

    fn tables(&self) -> Result<BTreeMap<String, String>> {
        let mut out = BTreeMap::new();
        for entry in read_dir(&self.dir)? {
            let name = entry.file_name().to_string_lossy().into_owned();
            if name.ends_with(".csv") {
                let text = self.table(&name)?;
                out.insert(name, text);
            }
        }
        Ok(out)
    }
}

/// What a bless wrote and removed.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Blessed {
    /// This platform's set, as written.
    pub set: GoldenSet,
    /// Whether its tables differ from the set it replaced (true where there was none).
    pub moved: bool,
    /// The other platforms' sets removed as stale.
    pub removed: Vec<GoldenSet>,
}

/// The golden sets under one root folder.
#[derive(Debug, Clone)]
pub struct GoldenSets {
    root: PathBuf,
}

/// A platform's folder name: its line in lower case, every run of characters other than
/// letters, digits and dots made one `-`. Readable in a listing; `platform.txt` inside
/// holds the exact line, which is what a comparison checks.
pub fn folder_name(platform: &str) -> String {
    let mut out = String::new();
    for c in platform.trim().chars().flat_map(char::to_lowercase) {
        if c.is_ascii_alphanumeric() || c == '.' {
            out.push(c);
        } else if !out.is_empty() && !out.ends_with('-') {
            out.push('-');
        }
    }
    while out.ends_with('-') {
        out.pop();
    }
    out
}

fn io(path: &Path, source: std::io::Error) -> ReportError {
    ReportError::Io {
        path: path.to_path_buf(),
        source,
    }
}

fn read_dir(dir: &Path) -> Result<Vec<std::fs::DirEntry>> {
    let mut entries = std::fs::read_dir(dir)
        .map_err(|e| io(dir, e))?
        .collect::<std::io::Result<Vec<_>>>()
        .map_err(|e| io(dir, e))?;
    entries.sort_by_key(std::fs::DirEntry::file_name);
    Ok(entries)
}

impl GoldenSets {
    /// The sets under `root` (which need not exist yet).
    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    /// The root folder.
    pub fn root(&self) -> &Path {
        &self.root
    }

    /// Every set, by folder name. A folder without `platform.txt`, or whose name is not
    /// its platform's [`folder_name`], or a file beside the folders, is an error: the
    /// layout is checked, not guessed at. Folders whose names start with `.` (a bless
    /// in progress) are skipped.
    pub fn list(&self) -> Result<Vec<GoldenSet>> {
        if !self.root.exists() {
            return Ok(Vec::new());
        }
        let mut out = Vec::new();
        for entry in read_dir(&self.root)? {
            let name = entry.file_name().to_string_lossy().into_owned();
            let path = entry.path();
            if name.starts_with('.') {
                continue;
            }
            if !path.is_dir() {
                return Err(ReportError::Input {
                    path,
                    reason: "a file among the golden sets: each platform's tables go in its own folder with a platform.txt".into(),
                });
            }
            let file = path.join(PLATFORM_FILE);
            let platform = std::fs::read_to_string(&file)
                .map_err(|e| ReportError::Input {
                    path: file.clone(),
                    reason: format!("a golden set's platform: {e}"),
                })?
                .trim()
                .to_string();
            if folder_name(&platform) != name {
                return Err(ReportError::Input {
                    path: file,
                    reason: format!(
                        "names platform {platform:?}, whose folder would be {:?}, not {name:?}",
                        folder_name(&platform)
                    ),
                });
            }
            out.push(GoldenSet {
                dir: path,
                platform,
            });
        }
        Ok(out)
    }

    /// The set blessed on exactly this platform, if any.
    pub fn find(&self, platform: &str) -> Result<Option<GoldenSet>> {
        Ok(self
            .list()?
            .into_iter()
            .find(|s| s.platform == platform.trim()))
    }

    /// Writes this platform's set (`tables`: file name and text) and, per `mode`, removes
    /// the other platforms' stale sets. The new set is written beside the old one and
    /// renamed into place, so an interrupted bless leaves the old set or the new one.
    pub fn bless(
        &self,
        platform: &str,
        tables: &[(String, String)],
        mode: Bless,
    ) -> Result<Blessed> {
        let platform = platform.trim().to_string();
        let name = folder_name(&platform);
        if name.is_empty() {
            return Err(ReportError::Input {
                path: self.root.clone(),
                reason: format!(
                    "cannot bless for platform {platform:?}: it has no letters or digits to name a folder"
                ),
            });
        }
        let mut new = BTreeMap::new();
        for (file, text) in tables {
            if !file.ends_with(".csv") || file.contains(['/', '\\']) || file.starts_with('.') {
                return Err(ReportError::Input {
                    path: self.root.join(file),
                    reason: "a golden table is a plain `.csv` file name".into(),
                });
            }
            new.insert(file.clone(), text.clone());
        }
        let moved = match self.find(&platform)? {
            Some(set) => set.tables()? != new,
            None => true,
        };
        std::fs::create_dir_all(&self.root).map_err(|e| io(&self.root, e))?;
        let dir = self.root.join(&name);
        let fresh = self.root.join(format!(".{name}.new"));
        let retired = self.root.join(format!(".{name}.old"));
        for stale in [&fresh, &retired] {
            if stale.exists() {
                std::fs::remove_dir_all(stale).map_err(|e| io(stale, e))?;
            }
        }
        std::fs::create_dir(&fresh).map_err(|e| io(&fresh, e))?;
        for (file, text) in &new {
            let path = fresh.join(file);
            std::fs::write(&path, text).map_err(|e| io(&path, e))?;
        }
        let file = fresh.join(PLATFORM_FILE);
        std::fs::write(&file, format!("{platform}\n")).map_err(|e| io(&file, e))?;
        if dir.exists() {
            std::fs::rename(&dir, &retired).map_err(|e| io(&dir, e))?;
        }
        std::fs::rename(&fresh, &dir).map_err(|e| io(&fresh, e))?;
        if retired.exists() {
            std::fs::remove_dir_all(&retired).map_err(|e| io(&retired, e))?;
        }
        let mut removed = Vec::new();
        if mode == Bless::Replace && moved {
            for other in self.list()? {
                if other.platform != platform {
                    std::fs::remove_dir_all(&other.dir).map_err(|e| io(&other.dir, e))?;
                    removed.push(other);
                }
            }
        }
        Ok(Blessed {
            set: GoldenSet { dir, platform },
            moved,
            removed,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const AVX2: &str = "x86_64 [avx2 fma]; L1d 32768 B 8-way 64 B lines; adapter llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, llvmpipe, Mesa 22.3.6 (LLVM 15.0.6))";
    const AVX512: &str = "x86_64 [avx2 avx512f fma]; L1d 49152 B 12-way 64 B lines; adapter llvmpipe (LLVM 15.0.6, 256 bits) (Vulkan, llvmpipe, Mesa 22.3.6 (LLVM 15.0.6))";

    fn root(tag: &str) -> GoldenSets {
        let dir =
            std::env::temp_dir().join(format!("lanekeep-golden-set-{tag}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        GoldenSets::new(dir)
    }

    fn tables(distance: &str) -> Vec<(String, String)> {
        vec![
            (
                "distance-naive.csv".into(),
                format!("iteration,run,a_distance_m\n0,1,{distance}\n"),
            ),
            (
                "distance-dagger.csv".into(),
                "iteration,run,a_distance_m\n0,1,7.0\n".into(),
            ),
        ]
    }

    fn platforms(sets: &GoldenSets) -> Vec<String> {
        sets.list()
            .unwrap()
            .into_iter()
            .map(|s| s.platform)
            .collect()
    }

    #[test]
    fn a_folder_name_is_the_line_made_readable_and_tells_platforms_apart() {
        assert_eq!(
            folder_name(AVX2),
            "x86-64-avx2-fma-l1d-32768-b-8-way-64-b-lines-adapter-llvmpipe-llvm-15.0.6-256-bits-vulkan-llvmpipe-mesa-22.3.6-llvm-15.0.6"
        );
        assert_ne!(folder_name(AVX2), folder_name(AVX512));
        assert_eq!(folder_name(&format!("  {AVX2}\n")), folder_name(AVX2));
    }

    #[test]
    fn each_platform_finds_its_own_set_and_an_unblessed_one_none() {
        let sets = root("find");
        assert!(sets.list().unwrap().is_empty(), "no root yet: no sets");
        sets.bless(AVX2, &tables("12.5"), Bless::Replace).unwrap();
        let added = sets.bless(AVX512, &tables("13.0"), Bless::Add).unwrap();
        assert!(added.moved && added.removed.is_empty());
        let avx2 = sets.find(AVX2).unwrap().unwrap();
        assert!(avx2.table("distance-naive.csv").unwrap().contains("12.5"));
        let avx512 = sets.find(AVX512).unwrap().unwrap();
        assert!(avx512.table("distance-naive.csv").unwrap().contains("13.0"));
        assert_eq!(
            std::fs::read_to_string(avx512.dir.join(PLATFORM_FILE)).unwrap(),
            format!("{AVX512}\n")
        );
        assert_eq!(
            sets.find("x86_64 [avx2 fma]; another adapter").unwrap(),
            None
        );
        let missing = avx2.table("distance-ewc_sd.csv").unwrap_err().to_string();
        assert!(
            missing.contains("distance-ewc_sd.csv") && missing.contains("LANEKEEP_BLESS"),
            "{missing}"
        );
        std::fs::remove_dir_all(sets.root()).unwrap();
    }

    #[test]
    fn a_bless_that_moves_the_results_removes_the_other_platforms_stale_sets() {
        let sets = root("moved");
        sets.bless(AVX2, &tables("12.5"), Bless::Replace).unwrap();
        sets.bless(AVX512, &tables("13.0"), Bless::Add).unwrap();
        // The same tables again on AVX2: nothing moved, AVX-512's set stays.
        let same = sets.bless(AVX2, &tables("12.5"), Bless::Replace).unwrap();
        assert!(!same.moved && same.removed.is_empty());
        assert_eq!(platforms(&sets).len(), 2);
        // Adding with moved tables keeps the others too.
        let add = sets.bless(AVX2, &tables("12.6"), Bless::Add).unwrap();
        assert!(add.moved && add.removed.is_empty());
        // A change that moves AVX2's tables makes AVX-512's set stale: removed, named.
        let moved = sets.bless(AVX2, &tables("12.7"), Bless::Replace).unwrap();
        assert!(moved.moved);
        assert_eq!(
            moved
                .removed
                .iter()
                .map(|s| s.platform.as_str())
                .collect::<Vec<_>>(),
            [AVX512]
        );
        assert_eq!(platforms(&sets), [AVX2]);
        assert!(
            sets.find(AVX2)
                .unwrap()
                .unwrap()
                .table("distance-naive.csv")
                .unwrap()
                .contains("12.7")
        );
        // A first bless on a platform with no set cannot tell whether the results
        // moved, so it replaces the rest.
        let first = sets.bless(AVX512, &tables("13.0"), Bless::Replace).unwrap();
        assert!(first.moved);
        assert_eq!(platforms(&sets), [AVX512]);
        // No bless leaves its scratch folders behind.
        let names: Vec<_> = std::fs::read_dir(sets.root())
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names.len(), 1, "{names:?}");
        std::fs::remove_dir_all(sets.root()).unwrap();
    }

    #[test]
    fn a_layout_that_is_not_one_named_folder_per_platform_is_refused_naming_the_file() {
        let sets = root("layout");
        sets.bless(AVX2, &tables("12.5"), Bless::Replace).unwrap();
        // The old flat layout: a table beside the folders.
        let stray = sets.root().join("distance-naive.csv");
        std::fs::write(&stray, "iteration,run\n").unwrap();
        let e = sets.list().unwrap_err().to_string();
        assert!(
            e.contains("distance-naive.csv") && e.contains("own folder"),
            "{e}"
        );
        std::fs::remove_file(&stray).unwrap();
        // A folder whose platform.txt names another platform.
        let dir = sets.find(AVX2).unwrap().unwrap().dir;
        std::fs::write(dir.join(PLATFORM_FILE), AVX512).unwrap();
        let e = sets.find(AVX2).unwrap_err().to_string();
        assert!(e.contains("platform.txt") && e.contains("not"), "{e}");
        std::fs::remove_file(dir.join(PLATFORM_FILE)).unwrap();
        let e = sets.list().unwrap_err().to_string();
        assert!(e.contains("platform.txt"), "{e}");
        // A table name with a path in it, and a platform that names no folder.
        let bad = vec![("../x.csv".to_string(), String::new())];
        assert!(sets.bless(AVX2, &bad, Bless::Add).is_err());
        let e = sets
            .bless(" ; ", &tables("1.0"), Bless::Add)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no letters or digits"), "{e}");
        assert!(sets.root().is_dir(), "the root stays where it was");
        std::fs::remove_dir_all(sets.root()).unwrap();
    }

    #[test]
    fn the_bless_mode_comes_from_the_environment_value() {
        assert_eq!(Bless::from_env_value("add"), Bless::Add);
        assert_eq!(Bless::from_env_value(" ADD\n"), Bless::Add);
        assert_eq!(Bless::from_env_value("1"), Bless::Replace);
        assert_eq!(Bless::from_env_value(""), Bless::Replace);
    }
}
