//! The libtorch trainer and engine on real rendered shards.

mod infer;
mod train;

use std::path::{Path, PathBuf};

use dihgen_model::config::{DeviceChoice, TrainConfig};

/// Trains RPM-1S (w = 32) at 128×104 on the CPU for `iterations` iterations of `batch` clean
/// bodies of the dataset at `data`, at lr 1e-4 without warm-up (so that its maps, which start at
/// zero, have moved); returns the checkpoint. Such a model is barely trained: tests use it to
/// run inference end to end, not to judge accuracy.
fn tiny_model(data: &Path, out: &Path, batch: usize, iterations: u64) -> PathBuf {
    let config = TrainConfig {
        data: data.to_path_buf(),
        out: out.to_path_buf(),
        arch: dihgen_train::net::Arch::Rpm,
        stages: 1,
        width: 32,
        input_width: 128,
        input_height: 104,
        batch,
        iterations,
        lr: 1e-4,
        warmup_iterations: 0,
        plateau_patience: None,
        loader_threads: (batch / 2).clamp(1, 2),
        checkpoint_every: 1000,
        pipeline: dihgen_data::pipeline::PipelineConfig::clean(),
        device: DeviceChoice::Cpu,
        ..Default::default()
    };
    dihgen_train::train::train(&config).unwrap().checkpoint
}
