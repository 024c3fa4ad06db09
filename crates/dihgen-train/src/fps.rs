//! FPS as in the paper: forward pass only, batch 1, the median time over `frames` passes (2,000
//! by default) at 444×368 after `warmup` untimed passes; the input tensor is made once on the
//! device, so decoding and copies are not timed, and on CUDA each pass ends with a device
//! synchronisation. `dihgen bench fps` times a randomly initialised network this way (weights
//! do not change the time), `dihgen eval --model` the trained one.

use std::time::Instant;

use anyhow::{ensure, Result};
use serde::Serialize;
use tch::{nn, Device, Kind, Tensor};

use crate::net::{self, Arch, Net};
use dihgen_eval::report::FpsProtocol;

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
fn cpu_info() -> Option<(String, usize)> {
    let text = std::fs::read_to_string("/proc/cpuinfo").ok()?;
    let name = text
        .lines()
        .find(|l| l.starts_with("model name"))
        .and_then(|l| l.split_once(':'))
        .map(|(_, v)| v.trim().to_string())?;
    let count = text.lines().filter(|l| l.starts_with("processor")).count();
    Some((name, count))
}

/// The GPU's name from `nvidia-smi` (None where it is absent).
fn gpu_name(index: usize) -> Option<String> {
    let out = std::process::Command::new("nvidia-smi")
        .args(["--query-gpu=name", "--format=csv,noheader"])
        .arg(format!("--id={index}"))
        .output()
        .ok()?;
    let name = String::from_utf8(out.stdout).ok()?.trim().to_string();
    (out.status.success() && !name.is_empty()).then_some(name)
}

/// A description of where the network runs: "CPU: <model> (<n> logical CPUs), libtorch <t>
/// threads" or "CUDA 0: <GPU name>" (the name from `nvidia-smi`, "unknown GPU" without it).
pub fn device_description(device: Device) -> String {
    match device {
        Device::Cuda(i) => format!(
            "CUDA {i}: {}",
            gpu_name(i).unwrap_or_else(|| "unknown GPU (nvidia-smi not found)".into())
        ),
        _ => {
            let threads = tch::get_num_threads();
            match cpu_info() {
                Some((name, n)) => {
                    format!("CPU: {name} ({n} logical CPUs), libtorch {threads} threads")
                }
                None => format!("CPU: unknown model, libtorch {threads} threads"),
            }
        }
    }
}

fn sync(device: Device) {
    if let Device::Cuda(i) = device {
        tch::Cuda::synchronize(i as i64);
    }
}

/// Times `net`'s forward pass on `device` (see the module doc).
pub fn forward_fps(net: &Net, device: Device, config: &FpsConfig) -> Result<FpsReport> {
    ensure!(
        config.frames >= 1,
        "FPS: at least one timed frame is needed"
    );
    ensure!(
        config.width >= 16 && config.height >= 16,
        "FPS: input size {}×{} is below 16×16",
        config.width,
        config.height
    );
    let x = crate::net::with_torch_rng(|| {
        Tensor::rand(
            [1, 1, config.height as i64, config.width as i64],
            (Kind::Float, device),
        )
    }) - 0.5;
    let pass = || {
        let out = tch::no_grad(|| net.forward(&x, false));
        sync(device);
        out
    };
    for _ in 0..config.warmup {
        pass();
    }
    let mut times = Vec::with_capacity(config.frames);
    for _ in 0..config.frames {
        let t0 = Instant::now();
        let out = pass();
        times.push(1e3 * t0.elapsed().as_secs_f64());
        drop(out);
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
        device: device_description(device),
    })
}

/// `dihgen bench fps`: builds a randomly initialised `arch` network (seeded) and times it;
/// returns the timing and the network's parameter count.
pub fn bench_fps(
    arch: Arch,
    stages: usize,
    width: i64,
    device: Device,
    config: &FpsConfig,
) -> Result<(FpsReport, i64)> {
    ensure!(stages >= 1, "stages must be at least 1");
    ensure!(arch == Arch::Cpm || width >= 1, "width must be positive");
    let vs = nn::VarStore::new(device);
    let net = Net::seeded(&vs.root(), arch, stages, width, 0);
    let report = forward_fps(&net, device, config)?;
    Ok((report, net::parameter_count(&vs)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&mut [3.0, 1.0, 2.0]), 2.0);
        assert_eq!(median(&mut [4.0, 1.0, 3.0, 2.0]), 2.5);
    }

    #[test]
    fn a_tiny_network_is_timed_on_the_cpu() {
        let config = FpsConfig {
            frames: 3,
            warmup: 1,
            width: 64,
            height: 48,
        };
        let (r, params) = bench_fps(Arch::Rpm, 1, 8, Device::Cpu, &config).unwrap();
        assert!(params > 0);
        assert_eq!(r.frames, 3);
        assert!(r.min_ms > 0.0 && r.min_ms <= r.median_ms && r.median_ms <= r.max_ms);
        assert!((r.fps - 1e3 / r.median_ms).abs() < 1e-9);
        assert!(r.device.starts_with("CPU: "), "{}", r.device);
        assert!(r.device.contains("threads"), "{}", r.device);
        let bad = FpsConfig {
            frames: 0,
            ..config
        };
        assert!(bench_fps(Arch::Rpm, 1, 8, Device::Cpu, &bad).is_err());
    }
}
