//! Helpers the command-line tests share.
#![allow(dead_code)]

use std::path::PathBuf;
use std::process::{Command, Output};

/// Runs the `vinecs` binary quietly with `args`.
pub fn vinecs(args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_vinecs"))
        .arg("--quiet")
        .args(args)
        .output()
        .expect("the binary runs")
}

/// A fresh, empty scratch folder for one test.
pub fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vinecs-test-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
