//! The `dihgen` command line: parses the arguments and hands each command to its module under
//! `cli/`, which calls the library crates.

mod cli;

use std::process::ExitCode;

use anyhow::Result;
use clap::{Parser, Subcommand};
use cli::{
    backgrounds, bench, character, eval, export, infer, inpaint, mocap, plot, preview, render,
    train, validate, view,
};

#[derive(Parser)]
#[command(
    name = "dihgen",
    version,
    about = "Synthetic depth datasets of people, and depth pose networks"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Render a labelled synthetic depth dataset into tar shards.
    Render(render::RenderArgs),
    /// Build rigged characters (.glb) from MakeHuman data.
    Character {
        #[command(subcommand)]
        command: character::CharacterCommand,
    },
    /// Author the default motion clips (.bvh) in the CMU skeleton.
    Mocap {
        #[command(subcommand)]
        command: mocap::MocapCommand,
    },
    /// Convert a dataset to other formats.
    Export {
        #[command(subcommand)]
        command: export::ExportCommand,
    },
    /// Check a dataset: shards against their sidecars and the manifest, every sample against the
    /// schema, its labels against its images and against physics; names each bad sample.
    Validate(validate::ValidateArgs),
    /// Write a contact sheet of dataset samples (depth, silhouette, skeleton).
    Preview(preview::PreviewArgs),
    /// Train RPM or the CPM baseline on dihgen shards (a build with `--features train`).
    Train(train::TrainCommand),
    /// Estimate poses in depth images with a trained model: part maps, then part association
    /// (a build with `--features train`).
    Infer(infer::InferArgs),
    /// Plots of training runs.
    Plot {
        #[command(subcommand)]
        command: plot::PlotCommand,
    },
    /// Pose network models (a build with `--features train`).
    Model {
        #[command(subcommand)]
        command: train::ModelCommand,
    },
    /// Score pose predictions on a labelled dataset with the paper's precision/recall protocol:
    /// from a predictions file, or by running checkpoints (--model, --compare; a build with
    /// `--features train`) on the dataset's test fold, with the results table (Table I).
    Eval(eval::EvalArgs),
    /// Fill missing depth (0 / 65535 in a PNG in millimeters, 0 in an EXR in meters) by
    /// fast-marching inpainting (Telea); writes PNG or EXR by the output's extension.
    Inpaint(inpaint::InpaintArgs),
    /// Procedural indoor depth backgrounds with known floor planes.
    Backgrounds {
        #[command(subcommand)]
        command: backgrounds::BackgroundsCommand,
    },
    /// Browse a dataset (and eval/infer results) in a local web viewer.
    View(view::ViewArgs),
    /// Measure performance.
    Bench {
        #[command(subcommand)]
        command: bench::BenchCommand,
    },
}

fn run(cli: Cli) -> Result<()> {
    dihgen_data::simd::env_cap().map_err(anyhow::Error::msg)?;
    match cli.command {
        Command::Render(a) => render::run(a),
        Command::Character { command } => character::run(command),
        Command::Mocap { command } => mocap::run(command),
        Command::Export { command } => export::run(command),
        Command::Validate(a) => validate::run(a),
        Command::Preview(a) => preview::run(a),
        Command::Train(a) => train::run(a),
        Command::Infer(a) => infer::run(a),
        Command::Plot { command } => plot::run(command),
        Command::Model { command } => train::model(command),
        Command::Eval(a) => eval::run(a),
        Command::Inpaint(a) => inpaint::run(a),
        Command::Backgrounds { command } => backgrounds::run(command),
        Command::View(a) => view::run(a),
        Command::Bench { command } => bench::run(command),
    }
}

/// Mesa's Vulkan drivers probe for a Wayland display while wgpu enumerates adapters, and
/// libwayland prints "error: XDG_RUNTIME_DIR is invalid" on headless machines. dihgen never opens
/// a window, so on such machines point the probe at an empty runtime folder, where it fails
/// quietly. Runs first in `main`, before any thread exists.
fn quiet_wayland_probe() {
    if std::env::var_os("XDG_RUNTIME_DIR").is_none()
        && std::env::var_os("WAYLAND_DISPLAY").is_none()
    {
        let dir = std::env::temp_dir().join("dihgen-headless-runtime");
        if std::fs::create_dir_all(&dir).is_ok() {
            std::env::set_var("XDG_RUNTIME_DIR", &dir);
        }
    }
}

fn main() -> ExitCode {
    quiet_wayland_probe();
    match run(Cli::parse()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}
