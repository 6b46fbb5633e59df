//! Shared helpers of the integration tests: the shared test-data lookup.
#![allow(dead_code)]

use std::path::PathBuf;

pub use vinecs_testkit::shared_data;

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vinecs-import-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
