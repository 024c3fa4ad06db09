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
    /// Iterations of linear learning-rate warm-up (0: none).
    #[arg(long)]
    warmup_iterations: Option<u64>,
    /// Scale gradients down to this norm when larger (0: no clipping).
    #[arg(long)]
    clip_grad_norm: Option<f64>,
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
        override_given!(c <- self: data, out, stages, width, batch, iterations, lr, warmup_iterations, clip_grad_norm);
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

/// `dihgen train`: a run, or with `--lr-find` a learning-rate sweep.
#[derive(Args)]
pub struct TrainCommand {
    #[command(flatten)]
    settings: TrainArgs,
    /// Instead of training: run the first iterations once per learning rate and suggest the
    /// one with the lowest validation loss (writes <out>/lr-find.json).
    #[arg(long)]
    lr_find: bool,
    /// Iterations per learning rate of --lr-find.
    #[arg(long, default_value_t = 100)]
    lr_find_iterations: u64,
    /// Learning rates of --lr-find, comma-separated (default: 1e-6, 3e-6, … 1e-3).
    #[arg(long, value_delimiter = ',')]
    lr_candidates: Vec<f64>,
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
pub fn run(a: TrainCommand) -> Result<()> {
    let config = a.settings.config()?;
    if a.lr_find {
        return lr_find(&config, &a.lr_candidates, a.lr_find_iterations);
    }
    let s = dihgen_train::train::train(&config)?;
    say!(
        "trained {} iterations, final loss {:.4}; checkpoint {}",
        s.iterations,
        s.final_loss,
        s.checkpoint.display()
    );
    Ok(())
}

#[cfg(feature = "train")]
fn lr_find(config: &TrainConfig, candidates: &[f64], iterations: u64) -> Result<()> {
    use dihgen_train::train::LR_FIND_CANDIDATES;
    let candidates = if candidates.is_empty() {
        &LR_FIND_CANDIDATES[..]
    } else {
        candidates
    };
    let show = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{v:.3}"));
    say!(
        "lr-find: {} learning rates, {iterations} iterations each, validation over {} batches",
        candidates.len(),
        config.val_batches.max(1)
    );
    say!(
        "{:>9}  {:>11}  {:>11}  {:>11}",
        "lr",
        "train loss",
        "val loss",
        "zeros loss"
    );
    let r = dihgen_train::train::lr_find(config, candidates, iterations, |t| {
        let val = match t.diverged_at {
            Some(i) => format!("diverged at {i}"),
            None => show(t.val_loss),
        };
        say!(
            "{:>9.1e}  {:>11}  {:>11}  {:>11.3}",
            t.lr,
            show(t.train_loss),
            val,
            t.zero_loss
        );
        Ok(())
    })?;
    say!(
        "suggested lr: {:.1e} (lowest validation loss); {}",
        r.suggested,
        config.out.join("lr-find.json").display()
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
pub fn run(_: TrainCommand) -> Result<()> {
    super::needs_libtorch()
}

#[cfg(not(feature = "train"))]
pub fn model(_: ModelCommand) -> Result<()> {
    super::needs_libtorch()
}
