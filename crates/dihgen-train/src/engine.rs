//! The libtorch engine behind `dihgen infer` and `dihgen eval --model`: a checkpoint of
//! `dihgen train` loaded onto a device, run in eval mode without gradients.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use tch::{nn, Device, Kind, Tensor};

use dihgen_data::maps;
use dihgen_eval::fps::{FpsConfig, FpsReport};
use dihgen_eval::infer::{Engine, InputSpec, ModelInfo, StageMaps};
use dihgen_eval::report;
use dihgen_model::config::{DeviceChoice, TrainConfig};

use crate::fps;
use crate::net::{self, Arch, Net};
use crate::train;

/// Network stride (input pixels per map cell).
const STRIDE: u32 = 8;

/// A trained network loaded from a checkpoint.
pub struct TorchEngine {
    net: Net,
    _vs: nn::VarStore,
    state: train::CheckpointState,
    path: PathBuf,
    device: Device,
    parameters: i64,
}

impl TorchEngine {
    /// Loads a checkpoint onto `device`. Errors name the file: unreadable or foreign files,
    /// tensors that do not fit the checkpoint's own recorded network (name and shapes), another
    /// architecture than `expect_arch`.
    pub fn load(path: &Path, device: DeviceChoice, expect_arch: Option<Arch>) -> Result<Self> {
        let device = train::device(device)?;
        let (vs, net, state) = train::load_net(path, device)
            .with_context(|| format!("{} is not a usable dihgen checkpoint", path.display()))?;
        let c = &state.config;
        if let Some(want) = expect_arch {
            if want != c.arch {
                bail!(
                    "checkpoint {} holds a {} network (its training config), not {:?} as asked \
                     (--arch {})",
                    path.display(),
                    report::architecture_name(arch_name(c.arch), c.stages),
                    want,
                    arch_name(want)
                );
            }
        }
        Ok(Self {
            parameters: net::parameter_count(&vs),
            net,
            _vs: vs,
            state,
            path: path.to_path_buf(),
            device,
        })
    }

    /// The checkpoint's training config (architecture, input size, depth clip).
    pub fn config(&self) -> &TrainConfig {
        &self.state.config
    }

    /// Trainable parameters of the network.
    pub fn parameters(&self) -> i64 {
        self.parameters
    }

    pub fn net(&self) -> &Net {
        &self.net
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// How the network was initialised before training (see `report::TableRow`).
    pub fn initialisation(&self) -> String {
        let c = self.config();
        let name = |p: &Path| {
            p.file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into())
        };
        let mut parts = Vec::new();
        if let (Arch::Cpm, Some(v)) = (c.arch, &c.vgg_weights) {
            parts.push(format!("VGG-19 weights ({})", name(v)));
        }
        if let Some(f) = &c.init_from {
            parts.push(format!("from {}", report::model_label(f)));
        }
        if parts.is_empty() {
            "scratch".into()
        } else {
            parts.join(", then ")
        }
    }

    /// Last-stage (part maps, PAFs) of `n` stacked inputs on the host, channel-major per image,
    /// and the map size.
    fn maps(&self, input: &[f32], n: usize) -> Result<(Vec<f32>, Vec<f32>, usize, usize)> {
        let c = self.config();
        let (w, h) = (c.input_width, c.input_height);
        let x = Tensor::from_slice(input)
            .view([n as i64, 1, h as i64, w as i64])
            .to_device(self.device);
        let (paf, heat) = tch::no_grad(|| self.net.forward(&x, false))
            .pop()
            .context("the network has no stages")?;
        let (mw, mh) = maps::output_size(w, h, STRIDE);
        let host = |t: Tensor, what: &str, channels: usize| -> Result<Vec<f32>> {
            let t = t.to_device(Device::Cpu).to_kind(Kind::Float).contiguous();
            let expect = n * channels * mw * mh;
            let v = Vec::<f32>::try_from(t.flatten(0, -1))
                .with_context(|| format!("reading the network's {what}"))?;
            if v.len() != expect {
                bail!(
                    "the network's {what} hold {} values, expected {expect} ({n} × {channels} × \
                     {mh} × {mw})",
                    v.len()
                );
            }
            Ok(v)
        };
        let heat = host(heat, "part maps", maps::HEATMAPS)?;
        let paf = host(paf, "affinity fields", maps::PAFS)?;
        Ok((heat, paf, mw, mh))
    }
}

fn arch_name(a: Arch) -> &'static str {
    match a {
        Arch::Rpm => "rpm",
        Arch::Cpm => "cpm",
    }
}

impl Engine for TorchEngine {
    fn path(&self) -> &Path {
        &self.path
    }

    fn input(&self) -> InputSpec {
        let c = self.config();
        InputSpec {
            width: c.input_width,
            height: c.input_height,
            max_depth_m: c.max_depth_m,
        }
    }

    fn forward(&self, input: &[f32], n: usize) -> Result<StageMaps> {
        let (parts, pafs, width, height) = self.maps(input, n)?;
        Ok(StageMaps {
            parts,
            pafs,
            width,
            height,
        })
    }

    fn device(&self) -> String {
        fps::device_description(self.device)
    }

    fn time_forward(&self, config: &FpsConfig) -> Result<FpsReport> {
        fps::forward_fps(&self.net, self.device, config)
    }

    fn info(&self) -> ModelInfo {
        let c = self.config();
        ModelInfo {
            architecture: report::architecture_name(arch_name(c.arch), c.stages),
            stages: c.stages,
            width: (c.arch == Arch::Rpm).then_some(c.width),
            initialisation: self.initialisation(),
            parameters: self.parameters,
        }
    }
}
