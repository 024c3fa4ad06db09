//! Helpers of dihgen's test suites (one per crate, plus the CLI suite): where the shared
//! third-party assets and the MakeHuman data are, the Python of the test set-up, and small
//! datasets, rendered ([`render_dataset`]) or made of analytic stick figures ([`synthetic`]), and
//! hand-made labels ([`labels`]) and what a folder holds ([`dir`]).

pub mod dir;
pub mod labels;
pub mod synthetic;

use std::path::PathBuf;

use dihgen_synth::config::RenderConfig;
use dihgen_synth::run::{self, Generator, RunOptions};

/// Root of the repository (where the workspace Cargo.toml is).
pub fn repo() -> PathBuf {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../..");
    std::fs::canonicalize(&root).unwrap_or(root)
}

/// Whether missing test data is a failure (`DIHGEN_REQUIRE_TEST_ASSETS=1`, set by `.ci/run`)
/// rather than a skip.
pub fn required() -> bool {
    std::env::var("DIHGEN_REQUIRE_TEST_ASSETS").as_deref() == Ok("1")
}

/// The shared third-party test assets (`DIHGEN_TEST_ASSETS`, default `../shared/assets`).
///
/// Returns `None` (and prints why) when the folder is absent, so that a user's fresh clone still
/// passes; when [`required`], a missing folder panics.
pub fn assets() -> Option<PathBuf> {
    let dir = std::env::var_os("DIHGEN_TEST_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("../shared/assets"));
    if dir.is_dir() {
        return Some(dir);
    }
    if required() {
        panic!(
            "test assets not found at {} (DIHGEN_REQUIRE_TEST_ASSETS=1)",
            dir.display()
        );
    }
    eprintln!(
        "skipped: test assets not found at {} (set DIHGEN_TEST_ASSETS)",
        dir.display()
    );
    None
}

/// The real Kinect v1 depth frames of Microsoft's 7-Scenes among the shared assets
/// (`depth-backgrounds/7scenes`, with its `camera-intrinsics.txt`); `None` as for [`assets`].
pub fn seven_scenes() -> Option<PathBuf> {
    Some(assets()?.join("depth-backgrounds/7scenes"))
}

/// The MakeHuman data of the `anny` wheel (`.deps/mpfb2`, fetched by `scripts/fetch-anny.sh`);
/// `None` (and a printed skip) when absent, a panic when [`required`].
pub fn mpfb2() -> Option<PathBuf> {
    let dir = repo().join(".deps/mpfb2");
    if dir.join("3dobjs/base.obj").is_file() {
        return Some(dir);
    }
    if required() {
        panic!("{} missing: run scripts/fetch-anny.sh", dir.display());
    }
    eprintln!(
        "skipped: {} missing (run scripts/fetch-anny.sh)",
        dir.display()
    );
    None
}

/// The Python interpreter for test helper scripts: the project's venv made by
/// `scripts/setup.sh --test` (`.deps/venv`) when it exists, else `python3` from PATH.
pub fn python() -> std::process::Command {
    let venv = repo().join(".deps/venv/bin/python3");
    std::process::Command::new(if venv.exists() {
        venv
    } else {
        PathBuf::from("python3")
    })
}

/// Asserts that `message` (an error, a log, a report) contains every one of `parts`, naming the
/// first one it lacks.
#[track_caller]
pub fn assert_mentions(message: &str, parts: &[&str]) {
    for part in parts {
        assert!(message.contains(part), "message lacks {part:?}:\n{message}");
    }
}

/// Whether [`python`] imports pycocotools, for the checks of COCO files; `false` (and a printed
/// skip) when it does not, a panic instead when [`required`].
pub fn pycocotools() -> bool {
    let found = python()
        .args(["-c", "import pycocotools.coco, pycocotools.cocoeval"])
        .output()
        .is_ok_and(|o| o.status.success());
    if !found {
        if required() {
            panic!("pycocotools is not importable (DIHGEN_REQUIRE_TEST_ASSETS=1; run scripts/setup.sh --test)");
        }
        eprintln!("skipped: pycocotools check (run scripts/setup.sh --test)");
    }
    found
}

/// Renders `count` samples with `seed` from the embedded defaults, without folds, into a fresh
/// folder: what `dihgen render --count N --seed S --no-folds` writes.
pub fn render_dataset(count: u64, seed: u64) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let mut config = RenderConfig {
        count,
        seed,
        ..RenderConfig::default()
    };
    config.folds.enabled = false;
    config.validate().unwrap();
    let generator = Generator::new(config).expect("render set-up");
    let options = RunOptions::whole(dir.path());
    run::run(&generator, &options).expect("render");
    dir
}
