//! The pose networks behind one type: architecture choice, construction and a layer summary.

use std::collections::BTreeMap;
use std::fmt::Write as _;

use tch::nn;
use tch::Tensor;

use crate::cpm::Cpm;
use crate::rpm::{Rpm, StageOutputs};

pub use dihgen_model::Arch;

/// A constructed network.
#[derive(Debug)]
pub enum Net {
    Rpm(Box<Rpm>),
    Cpm(Box<Cpm>),
}

/// libtorch has one random generator per process; see [`with_torch_rng`].
static TORCH_RNG: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Runs `f`, which seeds or draws from libtorch's process-wide random generator, while no other
/// thread does: a seeded network then gets its seed's weights even when other networks or
/// random tensors are made at the same time in the process (parallel tests, a library user's
/// threads).
pub fn with_torch_rng<T>(f: impl FnOnce() -> T) -> T {
    let _only = TORCH_RNG.lock().unwrap_or_else(|e| e.into_inner());
    f()
}

impl Net {
    /// Builds `arch` with `stages` stages (and `width` for RPM) under `p`, its initial weights
    /// drawn from libtorch's generator as it stands.
    pub fn new(p: &nn::Path, arch: Arch, stages: usize, width: i64) -> Self {
        with_torch_rng(|| Self::build(p, arch, stages, width))
    }

    /// As [`Net::new`], with the generator seeded with `seed` first: the same seed gives the
    /// same initial weights.
    pub fn seeded(p: &nn::Path, arch: Arch, stages: usize, width: i64, seed: u64) -> Self {
        with_torch_rng(|| {
            tch::manual_seed(seed as i64);
            Self::build(p, arch, stages, width)
        })
    }

    fn build(p: &nn::Path, arch: Arch, stages: usize, width: i64) -> Self {
        match arch {
            Arch::Rpm => Net::Rpm(Box::new(Rpm::new(p, stages, width))),
            Arch::Cpm => Net::Cpm(Box::new(Cpm::new(p, stages))),
        }
    }

    /// Per-stage (PAF, heatmap) outputs for a `[N, 1, H, W]` scaled depth input.
    pub fn forward(&self, x: &Tensor, train: bool) -> StageOutputs {
        match self {
            Net::Rpm(m) => m.forward(x, train),
            Net::Cpm(m) => m.forward(x),
        }
    }
}

/// Number of trainable scalars (weights, biases, batch-norm scales and shifts) of a var store.
pub(crate) fn parameter_count(vs: &nn::VarStore) -> i64 {
    vs.trainable_variables()
        .iter()
        .map(|t| t.numel() as i64)
        .sum()
}

/// Trainable parameters of `arch` with `stages` stages (and `width` for RPM).
pub fn parameters(arch: Arch, stages: usize, width: i64) -> i64 {
    let vs = nn::VarStore::new(tch::Device::Cpu);
    let _net = Net::new(&vs.root(), arch, stages, width);
    parameter_count(&vs)
}

/// Layers (variable groups) with their parameter shapes and counts, and the exact total.
pub fn summary(arch: Arch, stages: usize, width: i64) -> String {
    let vs = nn::VarStore::new(tch::Device::Cpu);
    let _net = Net::new(&vs.root(), arch, stages, width);
    let mut layers: BTreeMap<String, Vec<(String, Vec<i64>, i64)>> = BTreeMap::new();
    let vars = vs.variables();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    for name in names {
        let t = &vars[name];
        if !t.requires_grad() {
            continue;
        }
        let (layer, param) = name.rsplit_once('.').unwrap_or((name, ""));
        layers.entry(layer.to_string()).or_default().push((
            param.to_string(),
            t.size(),
            t.numel() as i64,
        ));
    }
    let title = match arch {
        Arch::Rpm => format!("RPM-{stages}S w={width}"),
        Arch::Cpm => format!("CPM-{stages}S"),
    };
    let mut out = format!("{title}\n");
    for (layer, params) in &layers {
        let n: i64 = params.iter().map(|p| p.2).sum();
        let shapes: Vec<String> = params
            .iter()
            .map(|p| format!("{} {:?}", p.0, p.1))
            .collect();
        writeln!(out, "  {layer:<28} {n:>10}  {}", shapes.join(", ")).unwrap();
    }
    writeln!(out, "total parameters: {}", parameter_count(&vs)).unwrap();
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    fn count(arch: Arch, stages: usize, width: i64) -> i64 {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let _ = Net::new(&vs.root(), arch, stages, width);
        parameter_count(&vs)
    }

    #[test]
    fn parameter_counts_match_table_one() {
        assert_eq!(count(Arch::Rpm, 1, 64), 511_729);
        assert_eq!(count(Arch::Rpm, 2, 64), 2_838_242);
        assert_eq!(count(Arch::Rpm, 3, 64), 5_164_755);
        assert_eq!(count(Arch::Rpm, 1, 128), 1_835_825);
        assert_eq!(count(Arch::Rpm, 2, 128), 10_519_266);
        assert_eq!(count(Arch::Cpm, 1, 0), 8_383_217);
        assert_eq!(count(Arch::Cpm, 2, 0), 17_066_658);
    }

    #[test]
    fn outputs_are_at_stride_eight_for_every_stage() {
        let x = Tensor::zeros([1, 1, 368, 444], (tch::Kind::Float, tch::Device::Cpu));
        for stages in 1..=3 {
            let vs = nn::VarStore::new(tch::Device::Cpu);
            let net = Net::new(&vs.root(), Arch::Rpm, stages, 16);
            let out = tch::no_grad(|| net.forward(&x, false));
            assert_eq!(out.len(), stages);
            for (paf, heat) in &out {
                assert_eq!(paf.size(), [1, 32, 46, 55]);
                assert_eq!(heat.size(), [1, 17, 46, 55]);
            }
        }
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let net = Net::new(&vs.root(), Arch::Cpm, 2, 0);
        let x = Tensor::zeros([1, 1, 96, 120], (tch::Kind::Float, tch::Device::Cpu));
        let out = tch::no_grad(|| net.forward(&x, false));
        assert_eq!(out.len(), 2);
        assert_eq!(out[1].0.size(), [1, 32, 12, 15]);
        assert_eq!(out[1].1.size(), [1, 17, 12, 15]);
    }

    #[test]
    fn summary_lists_layers_and_the_exact_total() {
        let s = summary(Arch::Rpm, 2, 64);
        assert!(s.contains("total parameters: 2838242"), "{s}");
        assert!(s.contains("stage2.paf.conv0"), "{s}");
        assert!(s.contains("features.res1.skip"), "{s}");
    }
}
