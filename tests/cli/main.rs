//! The `dihgen` command line end to end on real inputs: each module runs one command (or a
//! family of them) through the built binary and checks what it writes and prints.

mod backgrounds;
mod bench;
mod character;
mod docs;
#[cfg(feature = "train")]
mod eval;
mod inpaint;
mod mocap;
mod render;
mod scenes;
mod view;
mod webdriver;

/// The built `dihgen` binary.
pub fn dihgen() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_dihgen"))
}

/// Renders `count` samples with `seed` through the CLI (no folds) into a fresh folder.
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
