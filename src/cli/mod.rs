//! One module per command: its arguments (clap) and what it runs.

pub mod backgrounds;
pub mod bench;
pub mod character;
pub mod eval;
pub mod export;
pub mod infer;
pub mod inpaint;
pub mod mocap;
pub mod preview;
pub mod render;
pub mod train;
pub mod view;

/// The error of the commands that need libtorch in a build without it.
#[cfg(not(feature = "train"))]
fn needs_libtorch() -> anyhow::Result<()> {
    anyhow::bail!(
        "this dihgen was built without the `train` feature (libtorch): run \
         scripts/setup-torch.sh, then use `cargo run --release --features train -- ...`"
    )
}
