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

/// Headless Chromium, when installed (`VINECS_REQUIRE_CHROMIUM=1`, set by `.ci/run` after
/// installing it, makes a missing one a failure).
pub fn chromium() -> Option<String> {
    vinecs_testkit::optional_tool(
        &["chromium", "chromium-browser", "google-chrome"],
        "VINECS_REQUIRE_CHROMIUM",
    )
}

/// Runs headless Chromium on `page` (a file, with an optional `#fragment`) with a fresh
/// profile in `profile`, console messages on stderr, and `args` (`--screenshot=…`,
/// `--dump-dom`, a window size); returns (stdout, stderr).
pub fn chromium_page(
    chrome: &str,
    page: &std::path::Path,
    fragment: &str,
    profile: &std::path::Path,
    args: &[&str],
) -> (String, String) {
    let out = Command::new("timeout")
        .arg("120")
        .arg(chrome)
        .args([
            "--headless",
            "--no-sandbox",
            "--disable-gpu",
            // WebGL on the CPU (SwiftShader) for the report's 3D view, without the warning
            // Chromium prints when it falls back to it on its own.
            "--enable-unsafe-swiftshader",
            "--disable-background-networking",
            "--disable-component-update",
            "--disable-sync",
            "--no-first-run",
            "--enable-logging=stderr",
            "--v=0",
        ])
        .arg(format!("--user-data-dir={}", profile.display()))
        .args(args)
        .arg(format!("file://{}{fragment}", page.display()))
        .output()
        .expect("chromium runs");
    (
        String::from_utf8_lossy(&out.stdout).into_owned(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// Fails with the messages when Chromium's stderr has console errors (`what` names the page).
pub fn assert_no_console_errors(stderr: &str, what: &str) {
    let console = console_errors(stderr);
    assert!(
        console.is_empty(),
        "{what}: console errors:\n{}",
        console.join("\n")
    );
}

/// Console messages and uncaught exceptions in Chromium's stderr, except the software GL
/// driver's performance notes (SwiftShader's "GPU stall due to ReadPixels" when the
/// compositor reads a WebGL frame back), which say nothing about the page.
pub fn console_errors(stderr: &str) -> Vec<&str> {
    stderr
        .lines()
        .filter(|l| l.contains("CONSOLE") || l.contains("Uncaught"))
        .filter(|l| !l.contains("GL Driver Message (OpenGL, Performance"))
        .collect()
}
