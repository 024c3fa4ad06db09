//! `dihgen validate`: checks a written dataset (files, schema, ranges, labels against the
//! images and against physics) and names every sample with a problem.

use std::path::{Path, PathBuf};

use anyhow::Result;
use clap::Args;

use dihgen_format::validate::{describe, ensure_valid, validate_dataset, Scope};

#[derive(Args)]
pub struct ValidateArgs {
    /// Dataset folder (holds manifest.json and the shards).
    dataset: PathBuf,
    /// Problems to list before the count of the rest.
    #[arg(long, default_value_t = 20)]
    show: usize,
    /// Do not draw a progress bar.
    #[arg(long)]
    no_progress: bool,
}

pub fn run(a: ValidateArgs) -> Result<()> {
    check(&a.dataset, Scope::whole(), a.show, !a.no_progress)
}

/// Validates `dir` (the shards of `scope`), prints the summary line and fails listing the first
/// `show` problems; `render --validate` calls this on what it wrote.
pub fn check(dir: &Path, scope: Scope, show: usize, progress: bool) -> Result<()> {
    let bar = match progress {
        true => indicatif::ProgressBar::new(0),
        false => indicatif::ProgressBar::hidden(),
    };
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} samples validated  eta {eta}",
        )
        .expect("static template"),
    );
    if let Ok(m) = dihgen_format::manifest::Manifest::read(dir) {
        bar.set_length(m.totals.samples);
    }
    let start = std::time::Instant::now();
    let report = validate_dataset(dir, scope, &|n| bar.inc(n))?;
    bar.finish_and_clear();
    let secs = start.elapsed().as_secs_f64();
    say!(
        "validated {}: {} ({secs:.2} s, {:.0} samples/s)",
        dir.display(),
        describe(&report),
        report.samples as f64 / secs.max(1e-9)
    );
    ensure_valid(dir, &report, show)
}
