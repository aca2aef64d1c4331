//! Inputs are never outputs: every command checks, before it writes anything, that no
//! output path is, lies inside, or contains one of its inputs (an export into the dataset
//! it reads, a model saved inside its training data, a map drawn over its track file).
//! Paths are compared after resolving `.`, `..` and symbolic links, so two spellings of one
//! place are one place.

use std::path::{Component, Path, PathBuf};

use crate::error::{ImitationError, Result};

/// `path` made absolute, with every symbolic link in its existing part resolved and
/// `.`/`..` folded, so that two spellings of one place compare equal. Works for paths
/// that do not exist yet (an output about to be created).
pub fn resolve(path: &Path) -> PathBuf {
    let abs = std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf());
    // The longest prefix that exists is canonicalised; the rest is appended and folded.
    let mut existing = abs.as_path();
    let mut rest = Vec::new();
    let base = loop {
        if let Ok(c) = existing.canonicalize() {
            break c;
        }
        match (existing.parent(), existing.file_name()) {
            (Some(parent), Some(name)) => {
                rest.push(name.to_os_string());
                existing = parent;
            }
            _ => break existing.to_path_buf(),
        }
    };
    let mut out = base;
    for name in rest.into_iter().rev() {
        out.push(name);
    }
    let mut folded = PathBuf::new();
    for c in out.components() {
        match c {
            Component::CurDir => {}
            Component::ParentDir => {
                folded.pop();
            }
            other => folded.push(other),
        }
    }
    folded
}

/// Refuses `output` (what `what` writes: a folder, a file, or a path stem) when it is,
/// lies inside, or contains any of `inputs`; the error names both paths.
pub fn check_apart(output: &Path, inputs: &[&Path], what: &str) -> Result<()> {
    let out = resolve(output);
    for input in inputs {
        let inp = resolve(input);
        let how = if out == inp {
            "is"
        } else if out.starts_with(&inp) {
            "lies inside"
        } else if inp.starts_with(&out) {
            "contains"
        } else {
            continue;
        };
        return Err(ImitationError::Refused {
            path: output.to_path_buf(),
            reason: format!(
                "the {what} {how} the input {}; choose an output apart from the inputs \
                 (nothing was written)",
                input.display()
            ),
        });
    }
    Ok(())
}

/// Refuses to replace `path` when it exists and is not recognisably what this command
/// writes (`ours` looks at its first 4 KiB as text): a file of the same name that someone
/// else made is never overwritten. `what` names the kind of file in the error.
pub fn check_replaceable(path: &Path, what: &str, ours: impl Fn(&str) -> bool) -> Result<()> {
    use std::io::Read;
    let Ok(file) = std::fs::File::open(path) else {
        return Ok(());
    };
    let mut head = Vec::new();
    file.take(4096)
        .read_to_end(&mut head)
        .map_err(|source| ImitationError::Io {
            path: path.to_path_buf(),
            source,
        })?;
    if ours(&String::from_utf8_lossy(&head)) {
        return Ok(());
    }
    Err(ImitationError::Refused {
        path: path.to_path_buf(),
        reason: format!(
            "exists and is not a {what} that lanekeep wrote; remove it or choose another name \
             (nothing was written)"
        ),
    })
}

/// Whether `dir` is absent or holds nothing but lanekeep's lock file.
pub fn is_empty_folder(dir: &Path) -> Result<bool> {
    match std::fs::read_dir(dir) {
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(true),
        Err(source) => Err(ImitationError::Io {
            path: dir.to_path_buf(),
            source,
        }),
        Ok(entries) => Ok(entries
            .filter_map(|e| e.ok())
            .all(|e| e.file_name() == crate::lock::LOCK_FILE)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn equal_inside_and_containing_are_refused_whatever_the_spelling() {
        let dir = std::env::temp_dir().join(format!("lanekeep-paths-{}", std::process::id()));
        let data = dir.join("data");
        std::fs::create_dir_all(&data).unwrap();
        let odd = dir.join("data/../data/./");
        for (out, how) in [
            (data.clone(), "is"),
            (odd.clone(), "is"),
            (data.join("export"), "lies inside"),
            (dir.clone(), "contains"),
        ] {
            let e = check_apart(&out, &[&data], "export")
                .unwrap_err()
                .to_string();
            assert!(e.contains(how) && e.contains("nothing was written"), "{e}");
        }
        check_apart(&dir.join("elsewhere"), &[&data], "export").unwrap();
        // A sibling whose name starts the same is apart.
        check_apart(&dir.join("data2"), &[&data], "export").unwrap();
        #[cfg(unix)]
        {
            let link = dir.join("link");
            let _ = std::fs::remove_file(&link);
            std::os::unix::fs::symlink(&data, &link).unwrap();
            assert!(check_apart(&link.join("x"), &[&data], "export").is_err());
        }
        assert!(is_empty_folder(&dir.join("absent")).unwrap());
        assert!(!is_empty_folder(&dir).unwrap());
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
