//! `dihgen eval`: the paper's precision/recall protocol on a predictions file, on the ground
//! truth's maps decoded like a network's (`--oracle`, the decoding's upper bound), or on models run
//! over a dataset's test fold (libtorch, feature `train`) with the results table; and the FPS
//! settings shared with `dihgen bench fps`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use super::infer::EngineArgs;

#[derive(Args)]
#[command(group(clap::ArgGroup::new("source").required(true).multiple(true)
    .args(["predictions", "model", "compare", "oracle"])))]
pub struct EvalArgs {
    /// Labelled dataset folder.
    #[arg(long)]
    data: PathBuf,
    /// Predictions JSON made elsewhere (see docs/evaluation.md, "Predictions file").
    #[arg(long, conflicts_with_all = ["model", "compare"])]
    predictions: Option<PathBuf>,
    /// Score the ground-truth maps at the network's stride through the same association and
    /// protocol: the decoding's upper bound at the --input size (no network, no libtorch).
    #[arg(long, conflicts_with_all = ["predictions", "model", "compare"])]
    oracle: bool,
    /// Network input width and height of --oracle.
    #[arg(long, num_args = 2, value_names = ["W", "H"], default_values_t = [444, 368])]
    input: Vec<u32>,
    /// Checkpoint to run on the dataset's test fold (all samples when it has no folds).
    #[arg(long)]
    model: Option<PathBuf>,
    /// Checkpoints to put side by side in the results table (after --model, if given).
    #[arg(long, num_args = 1..)]
    compare: Vec<PathBuf>,
    /// Folder for report.json, report.md, CSVs and plots (with models: table.md, table.json,
    /// and one folder per model when there are several).
    #[arg(long, default_value = "eval")]
    out: PathBuf,
    #[command(flatten)]
    engine: EngineArgs,
    #[command(flatten)]
    fps: FpsArgs,
}

/// The FPS protocol: forward pass only, batch 1, median after warm-up.
#[derive(Args)]
pub struct FpsArgs {
    /// Timed forward passes (the median is reported).
    #[arg(long, default_value_t = 2000)]
    frames: usize,
    /// Untimed passes before them.
    #[arg(long, default_value_t = 20)]
    warmup: usize,
    /// Input width and height of the timed passes.
    #[arg(long, num_args = 2, value_names = ["W", "H"], default_values_t = [444, 368])]
    fps_size: Vec<u32>,
}

#[cfg(feature = "train")]
impl FpsArgs {
    pub fn config(&self) -> dihgen_eval::fps::FpsConfig {
        dihgen_eval::fps::FpsConfig {
            frames: self.frames,
            warmup: self.warmup,
            width: self.fps_size[0],
            height: self.fps_size[1],
        }
    }
}

pub fn run(a: EvalArgs) -> Result<()> {
    if a.oracle {
        let report = dihgen_eval::oracle::eval_oracle(&a.data, a.input[0], a.input[1], &a.out)?;
        say_raw!("{}", report.to_markdown());
        say!(
            "oracle report ({}×{} input) written to {}",
            a.input[0],
            a.input[1],
            a.out.display()
        );
        return Ok(());
    }
    match &a.predictions {
        Some(predictions) => {
            let report = dihgen_eval::metrics::eval_predictions(&a.data, predictions, &a.out)?;
            say_raw!("{}", report.to_markdown());
            say!("report written to {}", a.out.display());
            Ok(())
        }
        None => eval_models(a),
    }
}

#[cfg(feature = "train")]
fn eval_models(a: EvalArgs) -> Result<()> {
    use dihgen_eval::infer::{Engine, EvalModelOptions};
    let models: Vec<_> = a.model.iter().chain(&a.compare).cloned().collect();
    let options = EvalModelOptions {
        data: a.data,
        run: a.engine.run_options(),
        fps: a.fps.config(),
        eval: dihgen_eval::metrics::EvalConfig::default(),
    };
    let mut load =
        |m: &std::path::Path| -> Result<Box<dyn Engine>> { Ok(Box::new(a.engine.load(m)?)) };
    let table = dihgen_eval::infer::eval_models(&models, &mut load, &options, &a.out)?;
    say_raw!("{}", table.to_markdown());
    say!("results written to {}", a.out.display());
    Ok(())
}

#[cfg(not(feature = "train"))]
fn eval_models(_: EvalArgs) -> Result<()> {
    super::needs_libtorch()
}
