//! `dihgen train` and `dihgen model summary` (libtorch, feature `train`), and the training
//! settings shared with `dihgen bench train|loader`.

use std::path::PathBuf;

use anyhow::Result;
use clap::{Args, Subcommand};

use dihgen_model::config::TrainConfig;

/// Training settings: a TOML file, overridden by flags.
#[derive(Args)]
pub struct TrainArgs {
    /// TOML training config (see docs/training.md).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Training dataset folder (dihgen shards).
    #[arg(long)]
    pub data: Option<PathBuf>,
    /// Output folder: checkpoint.ot, metrics.jsonl, loss.svg, loss.png.
    #[arg(long)]
    out: Option<PathBuf>,
    /// rpm or cpm.
    #[arg(long)]
    arch: Option<String>,
    #[arg(long)]
    stages: Option<usize>,
    /// RPM width w.
    #[arg(long)]
    width: Option<i64>,
    #[arg(long)]
    batch: Option<usize>,
    #[arg(long)]
    iterations: Option<u64>,
    /// Initial learning rate.
    #[arg(long)]
    lr: Option<f64>,
    /// auto, cpu or cuda.
    #[arg(long)]
    device: Option<String>,
    /// Continue from the checkpoint in --out.
    #[arg(long)]
    resume: bool,
    /// Fill the missing depth of composites before augmentation (`[pipeline] inpaint`).
    #[arg(long)]
    inpaint: bool,
}

impl TrainArgs {
    /// The config file (or the defaults) with the flags applied.
    pub fn config(self) -> Result<TrainConfig> {
        let mut c = match &self.config {
            Some(p) => TrainConfig::load(p)?,
            None => TrainConfig::default(),
        };
        override_given!(c <- self: data, out, stages, width, batch, iterations, lr);
        if let Some(v) = self.arch {
            c.arch = v.parse()?;
        }
        if let Some(v) = self.device {
            c.device = v.parse()?;
        }
        c.resume |= self.resume;
        c.pipeline.inpaint |= self.inpaint;
        Ok(c)
    }
}

/// A network to build from scratch: the family, its stages and width (`model summary`,
/// `bench fps`).
#[derive(Args)]
pub struct NetArgs {
    /// rpm or cpm.
    #[arg(long, default_value = "rpm")]
    pub arch: String,
    #[arg(long, default_value_t = 2)]
    pub stages: usize,
    /// RPM width w (ignored by CPM).
    #[arg(long, default_value_t = 64)]
    pub width: i64,
}

#[derive(Subcommand)]
pub enum ModelCommand {
    /// Print the layers and exact parameter counts of a network.
    Summary {
        #[command(flatten)]
        net: NetArgs,
    },
}

#[cfg(feature = "train")]
pub fn run(a: TrainArgs) -> Result<()> {
    let s = dihgen_train::train::train(&a.config()?)?;
    say!(
        "trained {} iterations, final loss {:.4}; checkpoint {}",
        s.iterations,
        s.final_loss,
        s.checkpoint.display()
    );
    Ok(())
}

#[cfg(feature = "train")]
pub fn model(command: ModelCommand) -> Result<()> {
    let ModelCommand::Summary { net } = command;
    say_raw!(
        "{}",
        dihgen_train::train::model_summary(net.arch.parse()?, net.stages, net.width)
    );
    Ok(())
}

#[cfg(not(feature = "train"))]
pub fn run(_: TrainArgs) -> Result<()> {
    super::needs_libtorch()
}

#[cfg(not(feature = "train"))]
pub fn model(_: ModelCommand) -> Result<()> {
    super::needs_libtorch()
}
