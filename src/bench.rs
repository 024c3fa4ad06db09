//! `dihgen bench render`: end-to-end throughput of a render run, with a per-stage profile.

use std::time::Duration;

use anyhow::Result;

use crate::config::RenderConfig;
use crate::dataset::{self, Generator, RunOptions, RunSummary};

/// Throughput figures of repeated render runs.
#[derive(Debug, Clone)]
pub struct BenchReport {
    pub device: String,
    pub images: u64,
    pub runs: Vec<RunSummary>,
    /// Peak resident memory of this process, bytes (Linux VmHWM), if known.
    pub peak_rss: Option<u64>,
}

/// Renders `config.count` images `runs` times into a temporary folder.
pub fn render(config: RenderConfig, runs: usize) -> Result<BenchReport> {
    let generator = Generator::new(config)?;
    let mut summaries = Vec::new();
    for _ in 0..runs.max(1) {
        let dir = tempfile::tempdir()?;
        let options = RunOptions {
            out: dir.path().to_path_buf(),
            shard_index: 0,
            shard_count: 1,
            resume: false,
            progress: false,
        };
        summaries.push(dataset::run(&generator, &options)?);
    }
    Ok(BenchReport {
        device: summaries[0].device.clone(),
        images: generator.config().count,
        runs: summaries,
        peak_rss: peak_rss(),
    })
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let per_image = |d: Duration| d.as_secs_f64() * 1e3 / self.images as f64;
        let rate = median(
            self.runs
                .iter()
                .map(|r| self.images as f64 / r.elapsed.as_secs_f64())
                .collect(),
        );
        writeln!(f, "device: {}", self.device)?;
        writeln!(
            f,
            "images per run: {}, runs: {}",
            self.images,
            self.runs.len()
        )?;
        writeln!(
            f,
            "end-to-end: {rate:.1} images/s (median of {} runs)",
            self.runs.len()
        )?;
        writeln!(
            f,
            "busy time per image, median (stages overlap: render runs beside encode+write):"
        )?;
        let stage = |g: fn(&RunSummary) -> Duration| {
            median(self.runs.iter().map(|r| per_image(g(r))).collect())
        };
        writeln!(
            f,
            "  pose+camera+skin  {:7.3} ms",
            stage(|r| r.stages.pose_skin)
        )?;
        writeln!(
            f,
            "  render+readback   {:7.3} ms",
            stage(|r| r.stages.render)
        )?;
        writeln!(
            f,
            "  labels+encode     {:7.3} ms",
            stage(|r| r.stages.label_encode)
        )?;
        writeln!(
            f,
            "  tar write         {:7.3} ms",
            stage(|r| r.stages.write)
        )?;
        if let Some(b) = self.peak_rss {
            writeln!(
                f,
                "peak memory (VmHWM): {:.0} MiB",
                b as f64 / (1024.0 * 1024.0)
            )?;
        }
        Ok(())
    }
}

/// Peak resident set size from /proc/self/status.
fn peak_rss() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}
