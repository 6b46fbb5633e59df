//! Shared helpers of the integration tests: the shared test-data lookup.
#![allow(dead_code)]

use std::path::PathBuf;

/// `what` inside the shared data folder (`VINECS_TEST_DATA`, else
/// `<workspace>/../shared/data`): `None`, with a note, when it is missing; a panic when
/// it is missing under `CI=true`.
pub fn shared_data(what: &str) -> Option<PathBuf> {
    let dir = std::env::var_os("VINECS_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../../shared/data"));
    let path = dir.join(what);
    if path.exists() {
        return Some(path);
    }
    if std::env::var("CI").is_ok_and(|v| v == "true") {
        panic!("test data {} is missing (CI=true)", path.display());
    }
    eprintln!(
        "skipping: test data {} not found (set VINECS_TEST_DATA)",
        path.display()
    );
    None
}

/// A fresh temporary folder for one test.
pub fn temp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("vinecs-import-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
