//! `dihgen export coco`: a dataset's labels as COCO keypoints JSON.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum ExportCommand {
    /// COCO keypoints JSON of a dataset (pycocotools-compatible).
    Coco {
        dataset: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
}

pub fn run(command: ExportCommand) -> Result<()> {
    let ExportCommand::Coco { dataset, out } = command;
    let summary = dihgen_eval::coco::export_coco(&dataset, &out)?;
    say!(
        "wrote {}: {} images, {} people, {} labelled keypoints ({} people without mask pixels left out)",
        out.display(),
        summary.images,
        summary.annotations,
        summary.labelled_keypoints,
        summary.skipped_empty_people
    );
    Ok(())
}
