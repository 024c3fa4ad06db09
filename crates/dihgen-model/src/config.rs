//! The configuration of a training run (`dihgen train --config`), stored in every checkpoint.

use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};

use dihgen_data::loader::LoaderConfig;
use dihgen_data::maps::MapConfig;
use dihgen_data::pipeline::PipelineConfig;
use dihgen_types::bounds;

use crate::Arch;

/// Where to train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    /// CUDA when available, else the CPU.
    Auto,
    Cpu,
    Cuda,
}

impl std::str::FromStr for DeviceChoice {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            _ => bail!("unknown device {s:?} (expected auto, cpu or cuda)"),
        }
    }
}

/// Everything a training run depends on; stored in every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Training dataset (a dihgen render output folder).
    pub data: PathBuf,
    /// Validation dataset; without it, validation uses the `val` fold of `data` (samples whose
    /// `fold` is `val`). Training reads only the `train` fold of `data` (and samples without a
    /// fold); the `test` fold is never read.
    pub val_data: Option<PathBuf>,
    /// Output folder: checkpoint, metrics log.
    pub out: PathBuf,
    pub arch: Arch,
    pub stages: usize,
    /// RPM width w (ignored by CPM).
    pub width: i64,
    /// Network input size (the Kinect v2 frame scaled by about 0.867 by default).
    pub input_width: u32,
    pub input_height: u32,
    /// Depth clip (meters): [0, max_depth_m] maps linearly to [−0.5, 0.5].
    pub max_depth_m: f32,
    pub batch: usize,
    pub iterations: u64,
    /// Initial learning rate.
    pub lr: f64,
    /// Linear learning-rate warm-up: iteration `i` (from 0) of the first `warmup_iterations`
    /// uses `lr · (i + 1) / warmup_iterations` (0: none). Keeps the first steps of a
    /// from-scratch run, whose gradients are the largest, from throwing the weights away.
    pub warmup_iterations: u64,
    /// Gradient-norm clipping: when the L2 norm of all gradients together exceeds this, they
    /// are scaled down to it before the update (0: off). Bounds every step at `lr · clip`.
    pub clip_grad_norm: f64,
    pub momentum: f64,
    pub weight_decay: f64,
    /// Divide the learning rate by 10 every this many iterations.
    pub lr_step: Option<u64>,
    /// Divide the learning rate by 10 when the mean training loss over a window of
    /// `plateau_window` iterations has not improved for this many windows.
    pub plateau_patience: Option<u64>,
    pub plateau_window: u64,
    pub maps: MapSettings,
    /// The data path: backgrounds, compositing, sensor noise and augmentation (`[pipeline]`).
    pub pipeline: PipelineConfig,
    pub seed: u64,
    /// Loader threads.
    pub loader_threads: usize,
    pub checkpoint_every: u64,
    /// Validation loss every this many iterations (0: never), over `val_batches` batches.
    pub val_every: u64,
    pub val_batches: u64,
    pub device: DeviceChoice,
    /// Continue from `out/checkpoint.ot`.
    pub resume: bool,
    /// Initialise from a checkpoint of a network with fewer stages (progressive training).
    pub init_from: Option<PathBuf>,
    /// VGG-19 weights for CPM (local file).
    pub vgg_weights: Option<PathBuf>,
}

/// Ground-truth settings (see [`MapConfig`]; the stride is the network's, 8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapSettings {
    pub sigma: f32,
    pub paf_distance: f32,
}

impl Default for MapSettings {
    fn default() -> Self {
        let m = MapConfig::default();
        Self {
            sigma: m.sigma,
            paf_distance: m.paf_distance,
        }
    }
}

/// Default `warmup_iterations`.
pub const WARMUP_ITERATIONS: u64 = 100;
/// Default `clip_grad_norm`.
pub const CLIP_GRAD_NORM: f64 = 1000.0;

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            data: PathBuf::from("data"),
            val_data: None,
            out: PathBuf::from("runs/train"),
            arch: Arch::Rpm,
            stages: 2,
            width: 64,
            input_width: 444,
            input_height: 368,
            max_depth_m: 8.0,
            batch: 10,
            iterations: 100_000,
            lr: 4e-6,
            warmup_iterations: WARMUP_ITERATIONS,
            clip_grad_norm: CLIP_GRAD_NORM,
            momentum: 0.9,
            weight_decay: 5e-4,
            lr_step: None,
            plateau_patience: Some(5),
            plateau_window: 500,
            maps: MapSettings::default(),
            pipeline: PipelineConfig::default(),
            seed: 1,
            loader_threads: 2,
            checkpoint_every: 1000,
            val_every: 0,
            val_batches: 10,
            device: DeviceChoice::Auto,
            resume: false,
            init_from: None,
            vgg_weights: None,
        }
    }
}

impl TrainConfig {
    /// Reads a TOML config file (unknown keys are errors).
    pub fn load(path: &Path) -> Result<Self> {
        let text =
            fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let config: Self =
            toml::from_str(&text).with_context(|| format!("invalid config {}", path.display()))?;
        config
            .validate()
            .with_context(|| format!("invalid config {}", path.display()))?;
        Ok(config)
    }

    /// Checks value ranges, naming the setting.
    pub fn validate(&self) -> Result<()> {
        ensure!(self.stages >= 1, "stages must be at least 1");
        ensure!(
            self.arch == Arch::Cpm || self.width >= 1,
            "width must be positive"
        );
        ensure!(
            self.input_width >= 16 && self.input_height >= 16,
            "input_width and input_height must be at least 16"
        );
        ensure!(self.batch >= 1, "batch must be at least 1");
        ensure!(
            self.input_width <= 4096 && self.input_height <= 4096,
            "input_width and input_height must be at most 4096"
        );
        ensure!(self.lr > 0.0, "lr must be positive, got {}", self.lr);
        bounds::LR.check(self.lr)?;
        bounds::MOMENTUM.check(self.momentum)?;
        bounds::CLIP_GRAD_NORM.check(self.clip_grad_norm)?;
        ensure!(
            self.warmup_iterations <= 1_000_000,
            "warmup_iterations must be at most 1000000, got {}",
            self.warmup_iterations
        );
        bounds::WEIGHT_DECAY.check(self.weight_decay)?;
        bounds::MAX_DEPTH_M.check(self.max_depth_m)?;
        ensure!(
            self.loader_threads >= 1,
            "loader_threads must be at least 1"
        );
        ensure!(
            self.checkpoint_every >= 1,
            "checkpoint_every must be at least 1"
        );
        ensure!(
            self.plateau_window >= 1,
            "plateau_window must be at least 1"
        );
        bounds::MAPS_SIGMA.check(self.maps.sigma)?;
        bounds::MAPS_PAF_DISTANCE.check(self.maps.paf_distance)?;
        self.pipeline.validate()?;
        Ok(())
    }

    /// The ground truth's settings at the network's stride, 8.
    pub(crate) fn map_config(&self) -> MapConfig {
        MapConfig {
            stride: 8,
            sigma: self.maps.sigma,
            paf_distance: self.maps.paf_distance,
        }
    }

    /// How the loader turns this run's samples into batches.
    pub fn loader(&self) -> LoaderConfig {
        LoaderConfig {
            input_width: self.input_width,
            input_height: self.input_height,
            max_depth_m: self.max_depth_m,
            maps: self.map_config(),
            batch: self.batch,
            seed: self.seed,
            threads: self.loader_threads,
        }
    }
}

/// File of the latest checkpoint in an output folder.
pub fn checkpoint_path(out: &Path) -> PathBuf {
    out.join("checkpoint.ot")
}

/// File of the metrics log (JSON lines) in an output folder.
pub fn metrics_path(out: &Path) -> PathBuf {
    out.join("metrics.jsonl")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn absurd_training_settings_are_refused_by_key() {
        TrainConfig::default().validate().unwrap();
        let dir = std::env::temp_dir().join(format!("dihgen-train-config-{}", std::process::id()));
        fs::create_dir_all(&dir).unwrap();
        for (toml, key) in [
            ("momentum = nan", "momentum"),
            ("weight_decay = 1e30", "weight_decay"),
            ("lr = inf", "lr"),
            ("clip_grad_norm = -1.0", "clip_grad_norm"),
            ("warmup_iterations = 100000000", "warmup_iterations"),
            ("max_depth_m = 1e-30", "max_depth_m"),
            ("[maps]\nsigma = nan", "maps.sigma"),
            ("[maps]\npaf_distance = -1.0", "maps.paf_distance"),
            (
                "[pipeline]\nvisibility_tolerance = nan",
                "pipeline.visibility_tolerance",
            ),
        ] {
            let file = dir.join("t.toml");
            fs::write(&file, toml).unwrap();
            let e = format!("{:#}", TrainConfig::load(&file).unwrap_err());
            assert!(e.contains("t.toml") && e.contains(key), "{toml}: {e}");
        }
        fs::remove_dir_all(&dir).unwrap();
    }
}
