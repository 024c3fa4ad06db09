//! `dihgen preview`: a contact sheet of dataset samples.

use std::path::PathBuf;

use anyhow::{Context, Result};
use clap::Args;

#[derive(Args)]
pub struct PreviewArgs {
    /// Dataset folder (holds manifest.json and the shards).
    dataset: PathBuf,
    #[arg(long, default_value = "preview.png")]
    out: PathBuf,
    /// Number of samples on the sheet.
    #[arg(long, default_value_t = 16)]
    count: usize,
    #[arg(long, default_value_t = 4)]
    columns: usize,
}

pub fn run(a: PreviewArgs) -> Result<()> {
    dihgen_view::preview::preview(&a.dataset, &a.out, a.count, a.columns)
        .with_context(|| format!("preview of {}", a.dataset.display()))?;
    say!("wrote {}", a.out.display());
    Ok(())
}
