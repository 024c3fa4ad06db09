//! `dihgen view`: the browser QA viewer of a dataset and its results.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

#[derive(Args)]
pub struct ViewArgs {
    /// Dataset folder (holds manifest.json and the shards).
    dataset: PathBuf,
    /// Output folder of `dihgen eval` (report.json) and/or `dihgen infer` (predictions.json).
    #[arg(long)]
    results: Option<PathBuf>,
    /// Address to bind.
    #[arg(long, default_value = "127.0.0.1")]
    host: String,
    /// Port; 0 picks a free one.
    #[arg(long, default_value_t = 8080)]
    port: u16,
    /// Requests handled at once, 1..=64 (slow clients wait on their own threads, not these).
    #[arg(long, default_value_t = dihgen_view::DEFAULT_WORKERS)]
    workers: usize,
}

pub fn run(a: ViewArgs) -> Result<()> {
    dihgen_view::serve(&dihgen_view::ViewOptions {
        dataset: a.dataset,
        results: a.results,
        host: a.host,
        port: a.port,
        workers: a.workers,
    })
}
