//! The paper's FPS protocol (`dihgen_eval::fps`) on libtorch networks: on CUDA each pass ends
//! with a device synchronisation. `dihgen bench fps` times a randomly initialised network this
//! way (weights do not change the time), `dihgen eval --model` the trained one.

use anyhow::{ensure, Result};
use tch::{nn, Device, Kind, Tensor};

use dihgen_eval::fps::{cpu_info, time_passes, FpsConfig, FpsReport};

use crate::net::{self, Arch, Net};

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
pub(crate) fn forward_fps(net: &Net, device: Device, config: &FpsConfig) -> Result<FpsReport> {
    config.validate()?;
    let x = crate::net::with_torch_rng(|| {
        Tensor::rand(
            [1, 1, config.height as i64, config.width as i64],
            (Kind::Float, device),
        )
    }) - 0.5;
    time_passes(config, device_description(device), || {
        drop(tch::no_grad(|| net.forward(&x, false)));
        sync(device);
        Ok(())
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
