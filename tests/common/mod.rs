//! Helpers shared by the binary's end-to-end tests.

use std::path::PathBuf;
use std::process::{Command, Output};

/// The repository root (the tests run the binary from there).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// Runs `lanekeep ARGS` in the repository root.
pub fn lanekeep(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_lanekeep"))
        .args(args)
        .current_dir(repo())
        .output()
        .expect("run lanekeep")
}

/// Runs `lanekeep ARGS`, which must succeed; its stdout.
pub fn ok(args: &[&str]) -> String {
    let out = lanekeep(args);
    assert!(
        out.status.success(),
        "lanekeep {args:?} failed:\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    String::from_utf8(out.stdout).unwrap()
}

/// Runs `lanekeep ARGS`, which must fail; its stderr.
pub fn fails(args: &[&str]) -> String {
    let out = lanekeep(args);
    assert!(
        !out.status.success(),
        "lanekeep {args:?} succeeded:\n{}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8(out.stderr).unwrap()
}

/// A fresh, empty scratch folder for one test.
pub fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lanekeep-cli-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `lanekeep ARGS` started in the background, output captured.
pub fn spawn(args: &[&str]) -> std::process::Child {
    Command::new(env!("CARGO_BIN_EXE_lanekeep"))
        .args(args)
        .current_dir(repo())
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .expect("run lanekeep")
}
