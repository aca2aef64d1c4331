//! One writer per output: an exclusive advisory lock (`flock`) on a lock file beside or
//! inside what a command writes, taken before anything there is read or deleted and held
//! until the command ends. The kernel drops the lock when the holder exits, however it
//! exits (kill -9 included), so a lock left by a dead process never blocks anyone; the
//! file itself stays and names the last holder's process id, which the error quotes
//! (but for a fresh start that did not go ahead, [`OutputLock::fresh_folder`], which
//! removes the file it created).

use std::fs::{File, OpenOptions, TryLockError};
use std::io::{Read, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};

use crate::error::{ImitationError, Result};

/// The lock file's name inside a locked folder.
pub const LOCK_FILE: &str = ".lanekeep.lock";

/// An exclusive lock, released on drop.
#[derive(Debug)]
pub struct OutputLock {
    file: File,
    path: PathBuf,
    /// For a fresh start ([`OutputLock::fresh_folder`]) until [`OutputLock::keep`]: what
    /// this lock created, removed again on drop, so that a start that fails or is refused
    /// leaves the folder as it found it.
    tidy: Option<Tidy>,
}

/// What a fresh start's lock created: its lock file, and the folder if it was missing.
#[derive(Debug)]
struct Tidy {
    dir: PathBuf,
    created_dir: bool,
    created_file: bool,
}

impl OutputLock {
    /// Locks the folder `dir` (created if missing) through `dir/.lanekeep.lock`.
    pub fn folder(dir: &Path, what: &str) -> Result<Self> {
        std::fs::create_dir_all(dir).map_err(|source| ImitationError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        Self::at(&dir.join(LOCK_FILE), dir, what).map(|(lock, _)| lock)
    }

    /// [`OutputLock::folder`] for a command that starts something new in `dir` and may
    /// still refuse or fail before its first output: until [`OutputLock::keep`], dropping
    /// the lock removes what taking it created (the lock file, and the folder if it was
    /// missing and holds nothing else), so a refused or failed start leaves no trace. A
    /// lock file that was there before stays.
    pub fn fresh_folder(dir: &Path, what: &str) -> Result<Self> {
        let created_dir = !dir.is_dir();
        std::fs::create_dir_all(dir).map_err(|source| ImitationError::Io {
            path: dir.to_path_buf(),
            source,
        })?;
        match Self::at(&dir.join(LOCK_FILE), dir, what) {
            Ok((mut lock, created_file)) => {
                lock.tidy = Some(Tidy {
                    dir: dir.to_path_buf(),
                    created_dir,
                    created_file,
                });
                Ok(lock)
            }
            Err(e) => {
                if created_dir {
                    let _ = std::fs::remove_dir(dir);
                }
                Err(e)
            }
        }
    }

    /// Keeps what [`OutputLock::fresh_folder`] created: the start is going ahead (call it
    /// before the first output is written).
    pub fn keep(&mut self) {
        self.tidy = None;
    }

    /// Locks `dir` as the output folder of `owner` (a command, e.g. `"lanekeep drive"`),
    /// for `what` (the words the lock file shows). The folder must be absent, empty but
    /// for the lock file, or last written by `owner` (its lock file says so): a folder
    /// holding anything else is refused before anything is written there, so a command
    /// never overwrites files it did not create.
    pub fn claim_folder(dir: &Path, owner: &str, what: &str) -> Result<Self> {
        if !crate::paths::is_empty_folder(dir)? {
            let last = std::fs::read_to_string(dir.join(LOCK_FILE)).unwrap_or_default();
            if !last.contains(&format!("({owner}")) {
                return Err(ImitationError::Refused {
                    path: dir.to_path_buf(),
                    reason: format!(
                        "holds files that `{owner}` did not write{}; choose a new or empty \
                         folder (nothing was written)",
                        match last.trim() {
                            "" => String::new(),
                            holder => format!(" (last written by {holder})"),
                        }
                    ),
                });
            }
        }
        Self::folder(dir, what)
    }

    /// Shares the folder `dir` with other part writers (a sweep's jobs, each running one
    /// part of an experiment under its own lock, see [`OutputLock::beside`]): refused
    /// while a whole-folder writer ([`OutputLock::folder`]) holds it, and keeps one from
    /// starting until every sharer has ended. The lock file then says that sweep jobs
    /// share it.
    pub fn folder_shared(dir: &Path, what: &str) -> Result<Self> {
        let lock = dir.join(LOCK_FILE);
        let io = |source| ImitationError::Io {
            path: lock.clone(),
            source,
        };
        let file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&lock)
            .map_err(io)?;
        match file.try_lock_shared() {
            Ok(()) => {
                // Every sharer writes the same words, so whatever a reader sees says who.
                let mut file = file;
                let words = b"lanekeep sweep jobs, each running one part of the experiment\n";
                let current = std::fs::read(&lock).unwrap_or_default();
                if current != words {
                    file.set_len(0).map_err(io)?;
                    file.seek(SeekFrom::Start(0)).map_err(io)?;
                    file.write_all(words).map_err(io)?;
                    file.flush().map_err(io)?;
                }
                Ok(Self {
                    file,
                    path: lock,
                    tidy: None,
                })
            }
            Err(TryLockError::WouldBlock) => {
                let holder = std::fs::read_to_string(&lock).unwrap_or_default();
                Err(ImitationError::Refused {
                    path: dir.to_path_buf(),
                    reason: format!(
                        "in use by another writer ({}), so {what} cannot start; wait for it \
                         to end",
                        match holder.trim() {
                            "" => "a process that has not said which",
                            h => h,
                        }
                    ),
                })
            }
            Err(TryLockError::Error(e)) => Err(io(e)),
        }
    }

    /// Locks the output `path` (a file, or files sharing its stem) through `path.lock`
    /// beside it.
    pub fn beside(path: &Path, what: &str) -> Result<Self> {
        let mut name = path.file_name().unwrap_or_default().to_os_string();
        name.push(".lock");
        Self::at(&path.with_file_name(name), path, what).map(|(lock, _)| lock)
    }

    /// Takes the lock file `lock` for `target`; also says whether this call created it.
    fn at(lock: &Path, target: &Path, what: &str) -> Result<(Self, bool)> {
        let io = |source| ImitationError::Io {
            path: lock.to_path_buf(),
            source,
        };
        let open = |create_new: bool| {
            let mut o = OpenOptions::new();
            o.read(true).write(true);
            if create_new {
                o.create_new(true);
            } else {
                o.create(true).truncate(false);
            }
            o.open(lock)
        };
        let (mut file, created) = match open(true) {
            Ok(f) => (f, true),
            Err(e) if e.kind() == std::io::ErrorKind::AlreadyExists => {
                (open(false).map_err(io)?, false)
            }
            Err(e) => return Err(io(e)),
        };
        match file.try_lock() {
            Ok(()) => {}
            Err(TryLockError::WouldBlock) => {
                // The holder writes its name right after taking the lock: give it a moment.
                let mut holder = String::new();
                for _ in 0..50 {
                    holder.clear();
                    let _ = file.seek(SeekFrom::Start(0));
                    let _ = file.read_to_string(&mut holder);
                    if holder.ends_with('\n') {
                        break;
                    }
                    std::thread::sleep(std::time::Duration::from_millis(10));
                }
                let holder = holder.trim();
                // The file is the holder's now, whoever created it: it stays.
                return Err(ImitationError::Refused {
                    path: target.to_path_buf(),
                    reason: format!(
                        "in use by another writer ({}); wait for it to end, or choose another \
                         output",
                        if holder.is_empty() {
                            "a process that has not said which"
                        } else {
                            holder
                        }
                    ),
                });
            }
            Err(TryLockError::Error(e)) => return Err(io(e)),
        }
        // Ours now: say who holds it (the content is informative only; the lock is the
        // kernel's).
        file.set_len(0).map_err(io)?;
        file.seek(SeekFrom::Start(0)).map_err(io)?;
        writeln!(file, "process {} ({what})", std::process::id()).map_err(io)?;
        file.flush().map_err(io)?;
        Ok((
            Self {
                file,
                path: lock.to_path_buf(),
                tidy: None,
            },
            created,
        ))
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

/// Whether some process holds the lock file `lock` exclusively now (a job that runs).
/// A missing file is not held.
pub fn is_held(lock: &Path) -> bool {
    let Ok(file) = OpenOptions::new().read(true).write(true).open(lock) else {
        return false;
    };
    match file.try_lock_shared() {
        Ok(()) => {
            let _ = file.unlock();
            false
        }
        Err(TryLockError::WouldBlock) => true,
        Err(TryLockError::Error(_)) => false,
    }
}

/// A short exclusive turn on `lock` (created if missing), waited for: writers of one
/// shared file (an experiment's results.json, written by several jobs) take turns.
pub fn wait_turn(lock: &Path) -> Result<Turn> {
    let io = |source| ImitationError::Io {
        path: lock.to_path_buf(),
        source,
    };
    let file = OpenOptions::new()
        .read(true)
        .write(true)
        .create(true)
        .truncate(false)
        .open(lock)
        .map_err(io)?;
    file.lock().map_err(io)?;
    Ok(Turn(file))
}

/// A turn from [`wait_turn`], ended on drop.
#[derive(Debug)]
pub struct Turn(File);

impl Drop for Turn {
    fn drop(&mut self) {
        let _ = self.0.unlock();
    }
}

impl Drop for OutputLock {
    fn drop(&mut self) {
        // A fresh start that did not go ahead: remove what taking the lock created, the
        // lock file while still holding it (another writer that opened it meanwhile was
        // refused: every whole-folder lock is a try-lock), then the folder if it is empty.
        if let Some(t) = self.tidy.take() {
            if t.created_file {
                let _ = std::fs::remove_file(&self.path);
            }
            if t.created_dir {
                let _ = std::fs::remove_dir(&t.dir);
            }
        }
        let _ = self.file.unlock();
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_writer_is_refused_with_the_holders_pid_until_the_first_ends() {
        let dir = std::env::temp_dir().join(format!("lanekeep-lock-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        let first = OutputLock::folder(&dir, "experiment").unwrap();
        assert!(first.path().is_file());
        let e = OutputLock::folder(&dir, "experiment --resume")
            .unwrap_err()
            .to_string();
        assert!(e.contains(&dir.display().to_string()), "{e}");
        assert!(
            e.contains(&format!("process {} (experiment)", std::process::id())),
            "{e}"
        );
        drop(first);
        let again = OutputLock::folder(&dir, "experiment --resume").unwrap();
        // Beside a file.
        let model = dir.join("model");
        let m = OutputLock::beside(&model, "train").unwrap();
        assert_eq!(m.path(), dir.join("model.lock"));
        assert!(OutputLock::beside(&model, "train").is_err());
        drop((again, m));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn part_writers_share_a_folder_that_a_whole_writer_holds_alone() {
        let dir = std::env::temp_dir().join(format!("lanekeep-share-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let a = OutputLock::folder_shared(&dir, "job 1").unwrap();
        let b = OutputLock::folder_shared(&dir, "job 2").unwrap();
        let e = OutputLock::folder(&dir, "experiment --resume")
            .unwrap_err()
            .to_string();
        assert!(e.contains("sweep jobs"), "{e}");
        // Each part has its own lock; a busy one reads as held.
        let part = dir.join("base");
        let p = OutputLock::beside(&part, "job 1").unwrap();
        assert!(is_held(&dir.join("base.lock")));
        assert!(OutputLock::beside(&part, "job 3").is_err());
        drop(p);
        assert!(!is_held(&dir.join("base.lock")));
        assert!(!is_held(&dir.join("missing.lock")));
        drop((a, b));
        let whole = OutputLock::folder(&dir, "experiment --resume").unwrap();
        let e = OutputLock::folder_shared(&dir, "job 4")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("experiment --resume") && e.contains("job 4"),
            "{e}"
        );
        drop(whole);
        // Turns: the second waits for the first.
        let t = wait_turn(&dir.join("results.json.lock")).unwrap();
        let waited = std::thread::scope(|s| {
            let h = s.spawn(|| {
                let t0 = std::time::Instant::now();
                drop(wait_turn(&dir.join("results.json.lock")).unwrap());
                t0.elapsed()
            });
            std::thread::sleep(std::time::Duration::from_millis(200));
            drop(t);
            h.join().unwrap()
        });
        assert!(
            waited >= std::time::Duration::from_millis(150),
            "{waited:?}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn a_fresh_start_that_does_not_go_ahead_leaves_the_folder_as_it_found_it() {
        let root = std::env::temp_dir().join(format!("lanekeep-fresh-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        // A missing folder: created for the lock, and gone again with it.
        let new = root.join("new");
        let lock = OutputLock::fresh_folder(&new, "lanekeep experiment").unwrap();
        assert!(new.join(LOCK_FILE).is_file());
        drop(lock);
        assert!(!new.exists());
        // A folder of someone else's files: the lock file goes, the files stay.
        let used = root.join("used");
        std::fs::create_dir_all(&used).unwrap();
        std::fs::write(used.join("notes.txt"), "mine").unwrap();
        drop(OutputLock::fresh_folder(&used, "lanekeep sweep plan").unwrap());
        let names: Vec<_> = std::fs::read_dir(&used)
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["notes.txt"]);
        // A lock file that was there before stays; a kept start keeps what it made.
        let earlier = root.join("earlier");
        drop(OutputLock::folder(&earlier, "lanekeep experiment").unwrap());
        drop(OutputLock::fresh_folder(&earlier, "lanekeep experiment").unwrap());
        assert!(earlier.join(LOCK_FILE).is_file());
        let kept = root.join("kept");
        let mut lock = OutputLock::fresh_folder(&kept, "lanekeep experiment").unwrap();
        lock.keep();
        drop(lock);
        assert!(kept.join(LOCK_FILE).is_file());
        // Refused while another holds it: nothing of the holder's is removed.
        let held = OutputLock::folder(&root.join("held"), "lanekeep experiment").unwrap();
        assert!(OutputLock::fresh_folder(&root.join("held"), "lanekeep experiment").is_err());
        assert!(held.path().is_file());
        drop(held);
        let _ = std::fs::remove_dir_all(&root);
    }

    #[test]
    fn a_folder_is_claimed_only_when_new_empty_or_the_same_commands() {
        let dir = std::env::temp_dir().join(format!("lanekeep-claim-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        drop(OutputLock::claim_folder(&dir, "lanekeep drive", "lanekeep drive").unwrap());
        std::fs::write(dir.join("runs.json"), "[]").unwrap();
        // The same command again: its own files.
        drop(OutputLock::claim_folder(&dir, "lanekeep drive", "lanekeep drive").unwrap());
        // Another command: refused, naming who wrote it.
        let e = OutputLock::claim_folder(&dir, "lanekeep render", "lanekeep render")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("lanekeep drive") && e.contains("did not write"),
            "{e}"
        );
        // A folder of someone else's files, with no lock: refused, and left untouched.
        let foreign = dir.join("foreign");
        std::fs::create_dir_all(&foreign).unwrap();
        std::fs::write(foreign.join("labels.csv"), "mine").unwrap();
        assert!(OutputLock::claim_folder(&foreign, "lanekeep drive", "lanekeep drive").is_err());
        assert!(!foreign.join(LOCK_FILE).exists());
        assert_eq!(std::fs::read(foreign.join("labels.csv")).unwrap(), b"mine");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
