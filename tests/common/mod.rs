//! Shared helpers for integration tests.
#![allow(dead_code)]

use std::path::PathBuf;

/// Root of the repository (where Cargo.toml is).
pub fn repo() -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
}

/// The shared third-party test assets (`DIHGEN_TEST_ASSETS`, default `../shared/assets`).
///
/// Returns `None` (and prints why) when the folder is absent, so that a user's fresh clone still
/// passes; with `DIHGEN_REQUIRE_TEST_ASSETS=1` (set by `.ci/run`) a missing folder panics.
pub fn assets() -> Option<PathBuf> {
    let dir = std::env::var_os("DIHGEN_TEST_ASSETS")
        .map(PathBuf::from)
        .unwrap_or_else(|| repo().join("../shared/assets"));
    if dir.is_dir() {
        return Some(dir);
    }
    if std::env::var("DIHGEN_REQUIRE_TEST_ASSETS").as_deref() == Ok("1") {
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

/// Path of the built `dihgen` binary for CLI tests.
pub fn dihgen() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_dihgen"))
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

/// Renders `count` samples with `seed` through the CLI into a fresh folder.
pub fn render_dataset(count: u32, seed: u32) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    let out = dihgen()
        .args(["render", "--no-progress", "--count", &count.to_string()])
        .args(["--seed", &seed.to_string(), "--no-folds", "--out"])
        .arg(dir.path())
        .output()
        .expect("run dihgen");
    assert!(
        out.status.success(),
        "dihgen render failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    dir
}

/// Trains RPM-1S (w = 32) at 128×104 on the CPU for `iterations` iterations of `batch` clean
/// bodies of the dataset at `data`; returns the checkpoint. Such a model is barely trained: tests
/// use it to run inference and evaluation end to end, not to judge accuracy.
#[cfg(feature = "train")]
pub fn tiny_model(
    data: &std::path::Path,
    out: &std::path::Path,
    batch: usize,
    iterations: u64,
) -> PathBuf {
    use dihgen_train::train::{self, DeviceChoice, TrainConfig};
    let config = TrainConfig {
        data: data.to_path_buf(),
        out: out.to_path_buf(),
        arch: dihgen_train::net::Arch::Rpm,
        stages: 1,
        width: 32,
        input_width: 128,
        input_height: 104,
        batch,
        iterations,
        lr: 2e-5,
        plateau_patience: None,
        loader_threads: (batch / 2).clamp(1, 2),
        checkpoint_every: 1000,
        pipeline: dihgen_data::pipeline::PipelineConfig::clean(),
        device: DeviceChoice::Cpu,
        ..Default::default()
    };
    train::train(&config).unwrap().checkpoint
}
