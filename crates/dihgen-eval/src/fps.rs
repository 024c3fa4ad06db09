//! FPS as in the paper: forward pass only, batch 1, the median time over `frames` passes (2,000
//! by default) at 444×368 after `warmup` untimed passes, with the input made once on the device,
//! so decoding and copies are not timed. [`time_passes`] times any engine's pass this way.

use std::time::Instant;

use anyhow::{ensure, Result};
use serde::Serialize;

use crate::report::FpsProtocol;

/// What to time.
#[derive(Debug, Clone, PartialEq)]
pub struct FpsConfig {
    pub frames: usize,
    pub warmup: usize,
    pub width: u32,
    pub height: u32,
}

impl Default for FpsConfig {
    /// The paper's protocol: 2,000 frames at 444×368, after 20 warm-up passes.
    fn default() -> Self {
        Self {
            frames: 2000,
            warmup: 20,
            width: 444,
            height: 368,
        }
    }
}

impl FpsConfig {
    /// Checks that at least one frame is timed at an input of at least 16×16.
    pub fn validate(&self) -> Result<()> {
        ensure!(self.frames >= 1, "FPS: at least one timed frame is needed");
        ensure!(
            self.width >= 16 && self.height >= 16,
            "FPS: input size {}×{} is below 16×16",
            self.width,
            self.height
        );
        Ok(())
    }

    /// The protocol as recorded in the results table.
    pub fn protocol(&self) -> FpsProtocol {
        FpsProtocol {
            frames: self.frames,
            warmup: self.warmup,
            width: self.width,
            height: self.height,
            batch: 1,
        }
    }
}

/// A timing: per-pass milliseconds (median, mean, min, max), frames/s and the device.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FpsReport {
    pub frames: usize,
    pub warmup: usize,
    pub width: u32,
    pub height: u32,
    pub median_ms: f64,
    pub mean_ms: f64,
    pub min_ms: f64,
    pub max_ms: f64,
    /// 1000 / median_ms.
    pub fps: f64,
    pub device: String,
}

/// Median of a non-empty list (mean of the middle two for an even count).
pub fn median(values: &mut [f64]) -> f64 {
    values.sort_by(f64::total_cmp);
    let n = values.len();
    match n {
        0 => f64::NAN,
        _ if n % 2 == 1 => values[n / 2],
        _ => 0.5 * (values[n / 2 - 1] + values[n / 2]),
    }
}

/// The CPU's model name and logical CPU count from `/proc/cpuinfo` (None where unreadable).
pub fn cpu_info() -> Option<(String, usize)> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let name = text
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())?;
    let count = text.lines().filter(|l| l.starts_with("processor")).count();
    Some((name, count))
}

/// Times `pass` by the protocol of `config` (see the module doc); `device` describes where it
/// runs. `pass` must finish its work before returning (synchronise a GPU).
pub fn time_passes(
    config: &FpsConfig,
    device: String,
    mut pass: impl FnMut() -> Result<()>,
) -> Result<FpsReport> {
    config.validate()?;
    for _ in 0..config.warmup {
        pass()?;
    }
    let mut times = Vec::with_capacity(config.frames);
    for _ in 0..config.frames {
        let t0 = Instant::now();
        pass()?;
        times.push(1e3 * t0.elapsed().as_secs_f64());
    }
    let mean_ms = times.iter().sum::<f64>() / times.len() as f64;
    let min_ms = times.iter().copied().fold(f64::INFINITY, f64::min);
    let max_ms = times.iter().copied().fold(0.0, f64::max);
    let median_ms = median(&mut times);
    Ok(FpsReport {
        frames: config.frames,
        warmup: config.warmup,
        width: config.width,
        height: config.height,
        median_ms,
        mean_ms,
        min_ms,
        max_ms,
        fps: 1e3 / median_ms,
        device,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
    }
}
