//! The `dihgen` command line end to end on real inputs: each module runs one command (or a
//! family of them) through the built binary and checks what it writes and prints.

mod backgrounds;
mod bench;
mod character;
mod docs;
#[cfg(feature = "train")]
mod eval;
mod inpaint;
mod labels;
mod mocap;
mod mutation;
mod plot;
mod render;
mod scenes;
mod validate;
mod view;
mod webdriver;

/// Every sample of the dataset in `dir`, decoded.
pub fn samples(dir: &std::path::Path) -> Vec<dihgen_format::shard::SampleRecord> {
    dihgen_format::manifest::Dataset::open(dir)
        .unwrap()
        .samples()
        .map(|s| s.unwrap())
        .collect()
}

/// The built `dihgen` binary.
pub fn dihgen() -> std::process::Command {
    std::process::Command::new(env!("CARGO_BIN_EXE_dihgen"))
}

/// Runs `cmd` to its end and asserts that it succeeded (what it printed in the message).
pub fn run_ok(cmd: &mut std::process::Command) -> std::process::Output {
    let out = cmd.output().expect("run dihgen");
    assert!(
        out.status.success(),
        "dihgen failed: {}\n{}",
        String::from_utf8_lossy(&out.stdout),
        String::from_utf8_lossy(&out.stderr)
    );
    out
}

/// [`run_ok`], returning what the command wrote to stdout.
pub fn stdout_of(cmd: &mut std::process::Command) -> String {
    String::from_utf8_lossy(&run_ok(cmd).stdout).into_owned()
}

/// Runs `cmd` to its end and asserts that it failed; returns its stderr.
pub fn run_err(cmd: &mut std::process::Command) -> String {
    let out = cmd.output().expect("run dihgen");
    assert!(
        !out.status.success(),
        "dihgen succeeded: {}",
        String::from_utf8_lossy(&out.stdout)
    );
    String::from_utf8_lossy(&out.stderr).into_owned()
}

/// Renders `count` samples with `seed` through the CLI (no folds) into a fresh folder.
pub fn render_dataset(count: u32, seed: u32) -> tempfile::TempDir {
    let dir = tempfile::tempdir().unwrap();
    run_ok(
        dihgen()
            .args(["render", "--no-progress", "--count", &count.to_string()])
            .args(["--seed", &seed.to_string(), "--no-folds", "--out"])
            .arg(dir.path()),
    );
    dir
}
