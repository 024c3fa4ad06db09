//! What a pose network is, without libtorch: the architecture choice and the configuration of a
//! training run. `dihgen-train` builds and trains the networks with libtorch; the data loader
//! and inference read this description without it.

pub mod config;
pub mod metrics;

use serde::{Deserialize, Serialize};

/// Network architecture.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Arch {
    /// Residual Pose Machines (configurable width).
    Rpm,
    /// The CPM baseline on VGG-19 (128-channel stages; width is ignored).
    Cpm,
}

impl std::str::FromStr for Arch {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> anyhow::Result<Self> {
        match s {
            "rpm" => Ok(Arch::Rpm),
            "cpm" => Ok(Arch::Cpm),
            _ => anyhow::bail!("unknown architecture {s:?} (expected rpm or cpm)"),
        }
    }
}
