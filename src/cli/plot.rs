//! `dihgen plot losses`: the loss curves of several training runs on one SVG (no libtorch).

use std::path::PathBuf;

use anyhow::{ensure, Result};
use clap::{Args, Subcommand};

use dihgen_model::config::metrics_path;
use dihgen_model::metrics::read_metrics;

#[derive(Subcommand)]
pub enum PlotCommand {
    /// Smoothed loss curves of training runs (their output folders) on one log-scale SVG.
    Losses(LossesArgs),
}

#[derive(Args)]
pub struct LossesArgs {
    /// Training output folders (each with metrics.jsonl); named in the legend by folder name.
    #[arg(required = true)]
    runs: Vec<PathBuf>,
    /// The SVG to write.
    #[arg(long)]
    out: PathBuf,
    /// Plot each loss divided by the all-zeros loss of its batch (1 = predicting zeros).
    #[arg(long)]
    relative: bool,
    /// Title above the plot.
    #[arg(long, default_value = "training loss")]
    title: String,
}

pub fn run(command: PlotCommand) -> Result<()> {
    let PlotCommand::Losses(a) = command;
    let mut runs = Vec::new();
    for dir in &a.runs {
        let path = metrics_path(dir);
        let metrics = read_metrics(&path)?;
        ensure!(
            !metrics.is_empty(),
            "{} holds no iterations",
            path.display()
        );
        if a.relative {
            ensure!(
                metrics.iter().all(|m| m.zero_loss > 0.0),
                "{} has no all-zeros loss (written before dihgen recorded it); plot it without \
                 --relative",
                path.display()
            );
        }
        let points = metrics
            .iter()
            .map(|m| {
                let y = if a.relative {
                    m.loss / m.zero_loss
                } else {
                    m.loss
                };
                (m.iteration as f64, y)
            })
            .collect();
        let name = dir.file_name().map_or_else(
            || dir.display().to_string(),
            |n| n.to_string_lossy().into_owned(),
        );
        runs.push((name, points));
    }
    let y_label = if a.relative {
        "loss ÷ all-zeros loss (log scale)"
    } else {
        "loss (log scale)"
    };
    let svg = dihgen_eval::plot::loss_comparison(&a.title, y_label, &runs);
    dihgen_format::atomic::write_atomic(&a.out, svg.as_bytes())?;
    say!("{} runs plotted to {}", runs.len(), a.out.display());
    Ok(())
}
