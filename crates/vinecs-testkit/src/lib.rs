//! Helpers every vinecs test shares (a `[dev-dependencies]` crate only).
//!
//! - [`in_ci`]: the one CI rule, `CI` is `true` or `1`.
//! - [`shared_data_root`] / [`shared_data`]: the shared test data (`VINECS_TEST_DATA`, else
//!   `../shared/data` relative to the workspace root).
//! - [`skip`]: a visible skip, `SKIPPED: <why>` on stderr, and a panic under CI, so a
//!   missing dataset or tool cannot silently pass CI.
//! - [`optional_tool`]: an outside program a test drives, skipped when absent unless CI
//!   installed it.
//! - [`scratch`]: a fresh folder unique to one test, removed when the test succeeds.

use std::fmt::Display;
use std::ops::Deref;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicUsize, Ordering};

/// The workspace root (the folder holding the root `Cargo.toml`).
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../..")
}

/// True when running under CI: the environment variable `CI` is `true` or `1`.
pub fn in_ci() -> bool {
    std::env::var("CI").is_ok_and(|v| is_ci_value(&v))
}

fn is_ci_value(v: &str) -> bool {
    v == "true" || v == "1"
}

/// Skips the calling test visibly: prints `SKIPPED: <why>` to stderr; under CI
/// ([`in_ci`]) it panics with `why` instead. The caller returns right after it.
#[track_caller]
pub fn skip(why: impl Display) {
    if in_ci() {
        panic!("CI (a skip is a failure here): {why}");
    }
    eprintln!("SKIPPED: {why}");
}

/// The first of `candidates` that runs (`<program> --version` succeeds), for tests that
/// drive an outside tool (Blender, Chromium). When none runs the test is skipped with
/// `SKIPPED:`, and it fails only when the environment variable `required_by` is `1`:
/// `.ci/run` sets it after installing the tool, so CI fails on a tool it could install
/// and skips one it could not (unlike [`skip`], which fails under CI).
#[track_caller]
pub fn optional_tool(candidates: &[&str], required_by: &str) -> Option<String> {
    let found = candidates.iter().find(|c| {
        std::process::Command::new(c)
            .arg("--version")
            .output()
            .is_ok_and(|o| o.status.success())
    });
    if let Some(c) = found {
        return Some(c.to_string());
    }
    let why = format!("none of {candidates:?} runs");
    if std::env::var(required_by).is_ok_and(|v| v == "1") {
        panic!("{why}, but {required_by}=1 says it was installed");
    }
    eprintln!("SKIPPED: {why} (install it; {required_by}=1 makes this a failure)");
    None
}

/// The shared test data folder: `$VINECS_TEST_DATA`, else `<workspace>/../shared/data`.
/// It may not exist; [`shared_data`] checks.
pub fn shared_data_root() -> PathBuf {
    std::env::var_os("VINECS_TEST_DATA")
        .map(PathBuf::from)
        .unwrap_or_else(|| workspace_root().join("../shared/data"))
}

/// `what` (a file or folder, e.g. `"ddc/ddc.character"`) inside [`shared_data_root`];
/// `None` after a [`skip`] (a panic under CI) when it does not exist.
#[track_caller]
pub fn shared_data(what: &str) -> Option<PathBuf> {
    let path = shared_data_root().join(what);
    if path.exists() {
        return Some(path);
    }
    skip(format!(
        "test data {} is missing (set VINECS_TEST_DATA to the shared data folder)",
        path.display()
    ));
    None
}

/// [`shared_data`], returning from the calling test when the data is missing:
/// `let ddc = vinecs_testkit::require_data!("ddc");`.
#[macro_export]
macro_rules! require_data {
    ($what:expr) => {
        match $crate::shared_data($what) {
            Some(path) => path,
            None => return,
        }
    };
}

/// A scratch folder from [`scratch`]: removed on drop unless the thread is panicking (a
/// failed test keeps its files, and says where). Derefs to its [`Path`].
#[derive(Debug)]
pub struct Scratch {
    path: PathBuf,
    keep: bool,
}

impl Scratch {
    /// The folder.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Keeps the folder after the test (for data made once per process, e.g. behind a
    /// `OnceLock`), returning its path.
    pub fn keep(mut self) -> PathBuf {
        self.keep = true;
        self.path.clone()
    }
}

impl Deref for Scratch {
    type Target = Path;
    fn deref(&self) -> &Path {
        &self.path
    }
}

impl AsRef<Path> for Scratch {
    fn as_ref(&self) -> &Path {
        &self.path
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        if self.keep {
            return;
        }
        if std::env::var_os("VINECS_KEEP_SCRATCH").is_some() {
            eprintln!("kept scratch folder {}", self.path.display());
        } else if std::thread::panicking() {
            eprintln!("test failed; its files are in {}", self.path.display());
        } else {
            let _ = std::fs::remove_dir_all(&self.path);
        }
    }
}

/// A fresh, empty folder for one test, unique per call (`name`, the process id and a
/// counter), under the system temp folder; removed when the returned [`Scratch`] drops
/// after a success (kept on failure, or with `VINECS_KEEP_SCRATCH` set).
pub fn scratch(name: &str) -> Scratch {
    static COUNT: AtomicUsize = AtomicUsize::new(0);
    let n = COUNT.fetch_add(1, Ordering::Relaxed);
    let path = std::env::temp_dir().join(format!("vinecs-test-{name}-{}-{n}", std::process::id()));
    let _ = std::fs::remove_dir_all(&path);
    std::fs::create_dir_all(&path)
        .unwrap_or_else(|e| panic!("scratch folder {}: {e}", path.display()));
    Scratch { path, keep: false }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn scratch_folders_are_unique_empty_and_removed_on_drop() {
        let a = scratch("kit");
        let b = scratch("kit");
        assert_ne!(a.path(), b.path());
        assert!(a.is_dir() && std::fs::read_dir(&a).unwrap().next().is_none());
        std::fs::write(a.join("f"), b"x").unwrap();
        let kept = a.path().to_path_buf();
        drop(a);
        assert!(!kept.exists());
        let k = scratch("kit-kept").keep();
        assert!(k.is_dir());
        std::fs::remove_dir_all(k).unwrap();
    }

    #[test]
    fn ci_is_true_or_1_only() {
        assert!(is_ci_value("true") && is_ci_value("1"));
        for v in ["", "0", "false", "TRUE", "yes"] {
            assert!(!is_ci_value(v), "{v}");
        }
    }

    #[test]
    fn data_root_is_beside_the_workspace_by_default() {
        let root = workspace_root();
        assert!(root.join("Cargo.toml").is_file());
        assert!(root.join("crates/vinecs-testkit").is_dir());
        if std::env::var_os("VINECS_TEST_DATA").is_none() {
            assert_eq!(shared_data_root(), root.join("../shared/data"));
        }
    }
}

/// Copies the files of `from` into `to` (created), recursively; panics on an I/O error.
pub fn copy_dir(from: &Path, to: &Path) {
    std::fs::create_dir_all(to).unwrap();
    for e in std::fs::read_dir(from).unwrap() {
        let e = e.unwrap();
        let target = to.join(e.file_name());
        if e.file_type().unwrap().is_dir() {
            copy_dir(&e.path(), &target);
        } else {
            std::fs::copy(e.path(), &target).unwrap();
        }
    }
}
