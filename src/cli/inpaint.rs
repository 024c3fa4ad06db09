//! `dihgen inpaint`: fills the missing depth of one image.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use dihgen_data::inpaint::{inpaint_file, InpaintOptions};

#[derive(Args)]
pub struct InpaintArgs {
    input: PathBuf,
    output: PathBuf,
    /// Neighbourhood radius in pixels.
    #[arg(long, default_value_t = 3)]
    radius: u32,
}

pub fn run(a: InpaintArgs) -> Result<()> {
    let report = inpaint_file(&a.input, &a.output, InpaintOptions { radius: a.radius })?;
    say!(
        "wrote {} ({}×{}, {} pixels filled)",
        a.output.display(),
        report.width,
        report.height,
        report.filled
    );
    Ok(())
}
