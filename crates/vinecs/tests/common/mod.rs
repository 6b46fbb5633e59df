//! Helpers the command-line tests share.
#![allow(dead_code)]

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

/// Runs the `vinecs` binary quietly with `args`.
pub fn vinecs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vinecs"))
        .arg("--quiet")
        .args(args)
        .output()
        .expect("the binary runs")
}

/// Runs `vinecs --quiet args`, asserts it succeeds, and returns stdout then stderr.
pub fn vinecs_ok(args: &[&str]) -> String {
    let out = vinecs(args);
    let text = format!(
        "{}{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    assert!(out.status.success(), "vinecs {args:?} failed:\n{text}");
    text
}

/// A fresh, empty scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vinecs-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// `what` inside the shared data folder (`VINECS_TEST_DATA`, else `../shared/data` beside
/// the checkout); `None`, after saying so, when it is absent, except under `CI=true`.
pub fn shared_data(what: &str) -> Option<PathBuf> {
    let path = std::env::var_os("VINECS_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"))
        .join(what);
    if path.exists() {
        return Some(path);
    }
    assert!(
        std::env::var("CI").map_or(true, |v| v != "true"),
        "test data missing at {} under CI",
        path.display()
    );
    eprintln!("skipping: no test data at {}", path.display());
    None
}
