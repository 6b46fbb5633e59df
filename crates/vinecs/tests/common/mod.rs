//! Helpers the command-line tests share.
#![allow(dead_code)]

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

#[allow(unused_imports)]
pub use vinecs_testkit::{Scratch, scratch, shared_data, skip};
