//! `dihgen infer`: poses in depth images with a trained model (libtorch, feature `train`), and
//! the engine settings shared with `dihgen eval --model`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

#[derive(Args)]
pub struct InferArgs {
    /// Checkpoint written by `dihgen train` (checkpoint.ot).
    #[arg(long)]
    model: PathBuf,
    /// Dihgen dataset folders, depth PNG (16-bit millimeters) or EXR (float meters) files, or
    /// folders of them.
    #[arg(long, num_args = 1.., required = true)]
    input: Vec<PathBuf>,
    /// Output folder: predictions.json (the `eval --predictions` format), results_coco.json,
    /// images/<key>.json and, with --overlay, overlay/<key>.png.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    engine: EngineArgs,
    /// Do not write one JSON per image.
    #[arg(long)]
    no_image_json: bool,
    /// Write overlay/<key>.png: colorized depth with the predicted skeletons.
    #[arg(long)]
    overlay: bool,
}

/// How models are run (infer, eval --model).
#[derive(Args)]
pub struct EngineArgs {
    /// auto, cpu or cuda.
    #[arg(long, default_value = "auto")]
    device: String,
    /// Expected architecture (rpm or cpm): a checkpoint of another one is an error.
    #[arg(long)]
    arch: Option<String>,
    /// Fill missing depth (fast-marching inpainting) before the network.
    #[arg(long)]
    inpaint: bool,
    /// Frames per forward pass.
    #[arg(long, default_value_t = 1)]
    batch: usize,
}

#[cfg(feature = "train")]
impl EngineArgs {
    /// Preprocessing, batching and association around the network.
    pub fn run_options(&self) -> dihgen_eval::infer::RunOptions {
        dihgen_eval::infer::RunOptions {
            inpaint: self.inpaint,
            batch: self.batch,
            ..Default::default()
        }
    }

    /// Loads a checkpoint onto the device asked for, checking its architecture.
    pub fn load(&self, model: &std::path::Path) -> Result<dihgen_train::engine::TorchEngine> {
        let device = self.device.parse()?;
        let arch = self.arch.as_deref().map(str::parse).transpose()?;
        dihgen_train::engine::TorchEngine::load(model, device, arch)
    }
}

#[cfg(feature = "train")]
pub fn run(a: InferArgs) -> Result<()> {
    use dihgen_eval::infer::{self, InferOptions};
    let run = a.engine.run_options();
    let engine = a.engine.load(&a.model)?;
    let options = InferOptions {
        per_image_json: !a.no_image_json,
        overlay: a.overlay,
        run,
        ..InferOptions::new(a.input, a.out)
    };
    let s = infer::infer(&engine, &options)?;
    say!(
        "{} frames, {} people on {}: {:.1} ms/frame (forward + association), {:.1} frames/s \
         end to end (median); wrote {} and {}",
        s.frames,
        s.people,
        s.device,
        s.ms_per_frame(),
        s.end_to_end_fps,
        s.predictions.display(),
        s.coco_results.display()
    );
    Ok(())
}

#[cfg(not(feature = "train"))]
pub fn run(_: InferArgs) -> Result<()> {
    super::needs_libtorch()
}
