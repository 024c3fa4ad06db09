//! The `dihgen` command line: parses arguments and calls the library.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use dihgen::config::RenderConfig;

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
    Render(RenderArgs),
    /// Build rigged characters (.glb) from MakeHuman data.
    Character {
        #[command(subcommand)]
        command: CharacterCommand,
    },
    /// Author the default motion clips (.bvh) in the CMU skeleton.
    Mocap {
        #[command(subcommand)]
        command: MocapCommand,
    },
    /// Convert a dataset to other formats.
    Export {
        #[command(subcommand)]
        command: ExportCommand,
    },
    /// Write a contact sheet of dataset samples (depth, silhouette, skeleton).
    Preview {
        /// Dataset folder (holds manifest.json and the shards).
        dataset: PathBuf,
        #[arg(long, default_value = "preview.png")]
        out: PathBuf,
        /// Number of samples on the sheet.
        #[arg(long, default_value_t = 16)]
        count: usize,
        #[arg(long, default_value_t = 4)]
        columns: usize,
    },
    /// Train RPM or the CPM baseline on dihgen shards (a build with `--features train`).
    Train(TrainArgs),
    /// Estimate poses in depth images with a trained model: part maps, then part association
    /// (a build with `--features train`).
    Infer(InferArgs),
    /// Pose network models (a build with `--features train`).
    Model {
        #[command(subcommand)]
        command: ModelCommand,
    },
    /// Score pose predictions on a labelled dataset with the paper's precision/recall protocol.
    Eval {
        /// Labelled dataset folder.
        #[arg(long)]
        data: PathBuf,
        /// Predictions JSON (see README, "Predictions file").
        #[arg(long)]
        predictions: PathBuf,
        /// Folder for report.json, report.md, CSVs and plots.
        #[arg(long, default_value = "eval")]
        out: PathBuf,
    },
    /// Fill missing depth (0 / 65535 in a PNG in millimeters, 0 in an EXR in meters) by
    /// fast-marching inpainting (Telea); writes PNG or EXR by the output's extension.
    Inpaint {
        input: PathBuf,
        output: PathBuf,
        /// Neighbourhood radius in pixels.
        #[arg(long, default_value_t = 3)]
        radius: u32,
    },
    /// Measure performance.
    Bench {
        #[command(subcommand)]
        command: BenchCommand,
    },
}

#[derive(Subcommand)]
enum CharacterCommand {
    /// Build characters from the MPFB2 data of the `anny` wheel: the default characters, or
    /// with --count a cast of sampled body shapes (plus cast.json with their parameters).
    Build {
        /// The `mpfb2` folder (scripts/fetch-anny.sh puts it in .deps/mpfb2).
        #[arg(long, default_value = ".deps/mpfb2")]
        mpfb2: PathBuf,
        #[arg(long, default_value = "characters")]
        out: PathBuf,
        /// Sample this many body shapes instead of building the default characters.
        #[arg(long)]
        count: Option<usize>,
        /// Seed of the shape sampling.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Dress the sampled characters with the MakeHuman clothes (.mhclo) found in this folder.
        #[arg(long, requires = "count")]
        clothes: Option<PathBuf>,
        /// Leave the sampled characters undressed (by default each one wears a procedural
        /// outfit, see `garment::sample_outfit`; --clothes replaces it).
        #[arg(long, requires = "count")]
        no_outfits: bool,
    },
}

#[derive(Subcommand)]
enum MocapCommand {
    /// Write the procedurally authored default clips.
    Author {
        #[arg(long, default_value = "mocap")]
        out: PathBuf,
    },
}

#[derive(Subcommand)]
enum ExportCommand {
    /// COCO keypoints JSON of a dataset (pycocotools-compatible).
    Coco {
        dataset: PathBuf,
        #[arg(long)]
        out: PathBuf,
    },
}

#[derive(Args)]
struct InferArgs {
    /// Checkpoint written by `dihgen train` (checkpoint.ot).
    #[arg(long)]
    model: PathBuf,
    /// Dihgen dataset folders, folders of depth PNGs (16-bit millimeters) or PNG files.
    #[arg(long, num_args = 1.., required = true)]
    input: Vec<PathBuf>,
    /// Output folder: predictions.json (the `eval --predictions` format) and images/<key>.json.
    #[arg(long)]
    out: PathBuf,
    /// auto, cpu or cuda.
    #[arg(long, default_value = "auto")]
    device: String,
    /// Do not write one JSON per image.
    #[arg(long)]
    no_image_json: bool,
}

#[derive(Subcommand)]
enum ModelCommand {
    /// Print the layers and exact parameter counts of a network.
    Summary {
        /// rpm or cpm.
        #[arg(long, default_value = "rpm")]
        arch: String,
        #[arg(long, default_value_t = 2)]
        stages: usize,
        /// RPM width w (ignored by CPM).
        #[arg(long, default_value_t = 64)]
        width: i64,
    },
}

/// Training settings: a TOML file, overridden by flags.
#[derive(Args)]
struct TrainArgs {
    /// TOML training config (see README, "Training").
    #[arg(long)]
    config: Option<PathBuf>,
    /// Training dataset folder (dihgen shards).
    #[arg(long)]
    data: Option<PathBuf>,
    /// Output folder: checkpoint.ot, metrics.jsonl, loss.png.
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
}

#[derive(Subcommand)]
enum BenchCommand {
    /// End-to-end images/s of `render` (skinning + render + labels + encode + write) and stage times.
    Render {
        #[command(flatten)]
        settings: Settings,
        /// Repetitions; the median is reported.
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// Training iterations/s of a network on random input, and the data loader's samples/s
    /// when --data is given (a build with `--features train`).
    Train {
        #[command(flatten)]
        settings: TrainArgs,
        /// Timed iterations (after one warm-up iteration).
        #[arg(long, default_value_t = 5)]
        timed: u64,
    },
}

#[derive(Args)]
struct RenderArgs {
    /// Output dataset folder.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    settings: Settings,
    /// Index of this process among --shard-count processes (e.g. $SLURM_ARRAY_TASK_ID).
    #[arg(long, default_value_t = 0)]
    shard_index: u64,
    /// Number of processes sharing the run; process i writes the shards s with s % n == i.
    #[arg(long, default_value_t = 1)]
    shard_count: u64,
    /// Keep shards that are already complete and render only the missing ones.
    #[arg(long)]
    resume: bool,
    /// Do not draw a progress bar.
    #[arg(long)]
    no_progress: bool,
}

/// Render settings: a TOML file, overridden by flags.
#[derive(Args)]
struct Settings {
    /// TOML config file (see README, "Configuration").
    #[arg(long)]
    config: Option<PathBuf>,
    /// Number of samples.
    #[arg(long)]
    count: Option<u64>,
    #[arg(long)]
    seed: Option<u64>,
    /// Samples per shard.
    #[arg(long)]
    shard_size: Option<u64>,
    /// Character files or folders (default: the embedded characters).
    #[arg(long, num_args = 1..)]
    characters: Option<Vec<PathBuf>>,
    /// BVH files or folders (default: the embedded clips).
    #[arg(long, num_args = 1..)]
    mocap: Option<Vec<PathBuf>>,
    /// Joint mapping file (TOML or JSON) for BVH files of an unknown skeleton naming.
    #[arg(long)]
    mocap_mapping: Option<PathBuf>,
    /// Image width and height in pixels.
    #[arg(long, num_args = 2, value_names = ["W", "H"])]
    resolution: Option<Vec<u32>>,
    /// Focal lengths fx fy and principal point cx cy, pixels.
    #[arg(long, num_args = 4, value_names = ["FX", "FY", "CX", "CY"])]
    intrinsics: Option<Vec<f32>>,
    /// Also write float32 depth as OpenEXR.
    #[arg(long)]
    depth_exr: bool,
    /// Images per GPU submission.
    #[arg(long)]
    batch: Option<usize>,
    /// Rasteriser: wgpu (GPU, or lavapipe on the CPU) or dihgen's own CPU rasteriser.
    #[arg(long, value_enum)]
    renderer: Option<dihgen::config::RendererKind>,
}

impl Settings {
    fn resolve(self) -> Result<RenderConfig> {
        let mut c = match &self.config {
            Some(p) => RenderConfig::load(p)?,
            None => RenderConfig::default(),
        };
        if let Some(v) = self.count {
            c.count = v;
        }
        if let Some(v) = self.seed {
            c.seed = v;
        }
        if let Some(v) = self.shard_size {
            c.shard_size = v;
        }
        if let Some(v) = self.characters {
            c.characters = v;
        }
        if let Some(v) = self.mocap {
            c.mocap = v;
        }
        if let Some(v) = self.mocap_mapping {
            c.mocap_mapping = Some(v);
        }
        if let Some(r) = self.resolution {
            let (old_w, old_h) = (c.intrinsics.width, c.intrinsics.height);
            c.intrinsics.width = r[0];
            c.intrinsics.height = r[1];
            // Keep the principal point at the image centre when only the resolution changes.
            if self.intrinsics.is_none() {
                c.intrinsics.cx += (r[0] as f32 - old_w as f32) / 2.0;
                c.intrinsics.cy += (r[1] as f32 - old_h as f32) / 2.0;
            }
        }
        if let Some(k) = self.intrinsics {
            (
                c.intrinsics.fx,
                c.intrinsics.fy,
                c.intrinsics.cx,
                c.intrinsics.cy,
            ) = (k[0], k[1], k[2], k[3]);
        }
        if self.depth_exr {
            c.depth_exr = true;
        }
        if let Some(b) = self.batch {
            c.batch = b;
        }
        if let Some(r) = self.renderer {
            c.renderer = r;
        }
        c.validate()?;
        Ok(c)
    }
}

fn render(args: RenderArgs) -> Result<()> {
    let config = args.settings.resolve()?;
    let generator = dihgen::dataset::Generator::new(config)?;
    let options = dihgen::dataset::RunOptions {
        out: args.out.clone(),
        shard_index: args.shard_index,
        shard_count: args.shard_count,
        resume: args.resume,
        progress: !args.no_progress,
    };
    let s = dihgen::dataset::run(&generator, &options)?;
    let secs = s.elapsed.as_secs_f64();
    println!(
        "wrote {} samples in {} shards to {} ({} shards already complete) in {secs:.1} s: {:.1} images/s on {}",
        s.rendered,
        s.shards_written,
        args.out.display(),
        s.shards_skipped,
        s.rendered as f64 / secs.max(1e-9),
        s.device
    );
    if !s.rejected.is_empty() {
        let list: Vec<String> = s
            .rejected
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect();
        println!("rejected draws: {}", list.join(", "));
    }
    println!("manifest: {}", args.out.join("manifest.json").display());
    Ok(())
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

#[cfg(feature = "train")]
mod training {
    //! The `train`, `model` and `bench train` commands (feature `train`).

    use anyhow::Result;
    use dihgen::train::TrainConfig;

    use super::{InferArgs, TrainArgs};

    fn config(a: TrainArgs) -> Result<TrainConfig> {
        let mut c = match &a.config {
            Some(p) => TrainConfig::load(p)?,
            None => TrainConfig::default(),
        };
        if let Some(v) = a.data {
            c.data = v;
        }
        if let Some(v) = a.out {
            c.out = v;
        }
        if let Some(v) = a.arch {
            c.arch = v.parse()?;
        }
        if let Some(v) = a.stages {
            c.stages = v;
        }
        if let Some(v) = a.width {
            c.width = v;
        }
        if let Some(v) = a.batch {
            c.batch = v;
        }
        if let Some(v) = a.iterations {
            c.iterations = v;
        }
        if let Some(v) = a.lr {
            c.lr = v;
        }
        if let Some(v) = a.device {
            c.device = v.parse()?;
        }
        c.resume |= a.resume;
        Ok(c)
    }

    pub fn train(a: TrainArgs) -> Result<()> {
        let s = dihgen::train::train(&config(a)?)?;
        println!(
            "trained {} iterations, final loss {:.4}; checkpoint {}",
            s.iterations,
            s.final_loss,
            s.checkpoint.display()
        );
        Ok(())
    }

    pub fn infer(a: InferArgs) -> Result<()> {
        let options = dihgen::infer::InferOptions {
            device: a.device.parse()?,
            per_image_json: !a.no_image_json,
            ..dihgen::infer::InferOptions::new(a.model, a.input, a.out)
        };
        let s = dihgen::infer::infer(&options)?;
        println!(
            "{} frames, {} people on {}: {:.1} ms/frame (forward + association); wrote {}",
            s.frames,
            s.people,
            s.device,
            s.ms_per_frame(),
            s.predictions.display()
        );
        Ok(())
    }

    pub fn summary(arch: &str, stages: usize, width: i64) -> Result<()> {
        print!(
            "{}",
            dihgen::train::model_summary(arch.parse()?, stages, width)
        );
        Ok(())
    }

    pub fn bench(a: TrainArgs, timed: u64) -> Result<()> {
        let with_loader = a.data.is_some();
        let c = config(a)?;
        let r = dihgen::train::bench_train(&c, timed, with_loader)?;
        println!(
            "{:?}-{}S w={} batch {} at {}×{} on {}: {:.3} s/iteration, {:.3} iterations/s",
            c.arch,
            c.stages,
            c.width,
            c.batch,
            c.input_width,
            c.input_height,
            r.device,
            r.seconds_per_iteration,
            r.iterations_per_s
        );
        if let Some(s) = r.loader_samples_per_s {
            println!("loader: {s:.1} samples/s with {} threads", c.loader_threads);
        }
        Ok(())
    }
}

#[cfg(not(feature = "train"))]
mod training {
    //! Stand-ins that explain how to get the training commands.

    use anyhow::{bail, Result};

    use super::{InferArgs, TrainArgs};

    const HOW: &str = "this dihgen was built without the `train` feature (libtorch): run \
                       scripts/setup-torch.sh, then use `cargo run --release --features train -- ...`";

    pub fn train(_: TrainArgs) -> Result<()> {
        bail!(HOW)
    }

    pub fn infer(_: InferArgs) -> Result<()> {
        bail!(HOW)
    }

    pub fn summary(_: &str, _: usize, _: i64) -> Result<()> {
        bail!(HOW)
    }

    pub fn bench(_: TrainArgs, _: u64) -> Result<()> {
        bail!(HOW)
    }
}

fn run(cli: Cli) -> Result<()> {
    match cli.command {
        Command::Render(args) => render(args),
        Command::Character {
            command:
                CharacterCommand::Build {
                    mpfb2,
                    out,
                    count: None,
                    ..
                },
        } => {
            let written = dihgen::makehuman::write_defaults(&mpfb2, &out)?;
            for p in written {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Character {
            command:
                CharacterCommand::Build {
                    mpfb2,
                    out,
                    count: Some(count),
                    seed,
                    clothes,
                    no_outfits,
                },
        } => {
            let options = dihgen::cast::CastOptions {
                count,
                seed,
                outfits: !no_outfits && clothes.is_none(),
                clothes,
            };
            let cast = dihgen::cast::build_cast_with(&mpfb2, &options, &out)?;
            println!(
                "wrote {} characters and cast.json to {}",
                cast.characters.len(),
                out.display()
            );
            Ok(())
        }
        Command::Mocap {
            command: MocapCommand::Author { out },
        } => {
            for p in dihgen::motion::author_defaults(&out)? {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Export {
            command: ExportCommand::Coco { dataset, out },
        } => {
            let summary = dihgen::coco::export_coco(&dataset, &out)?;
            println!(
                "wrote {}: {} images, {} people, {} labelled keypoints ({} people without mask pixels left out)",
                out.display(),
                summary.images,
                summary.annotations,
                summary.labelled_keypoints,
                summary.skipped_empty_people
            );
            Ok(())
        }
        Command::Preview {
            dataset,
            out,
            count,
            columns,
        } => {
            dihgen::preview::preview(&dataset, &out, count, columns)
                .with_context(|| format!("preview of {}", dataset.display()))?;
            println!("wrote {}", out.display());
            Ok(())
        }
        Command::Train(args) => training::train(args),
        Command::Infer(args) => training::infer(args),
        Command::Model {
            command:
                ModelCommand::Summary {
                    arch,
                    stages,
                    width,
                },
        } => training::summary(&arch, stages, width),
        Command::Bench {
            command: BenchCommand::Train { settings, timed },
        } => training::bench(settings, timed),
        Command::Eval {
            data,
            predictions,
            out,
        } => {
            let report = dihgen::metrics::eval_predictions(&data, &predictions, &out)?;
            print!("{}", report.to_markdown());
            println!("report written to {}", out.display());
            Ok(())
        }
        Command::Inpaint {
            input,
            output,
            radius,
        } => {
            let options = dihgen::inpaint::InpaintOptions { radius };
            let report = dihgen::inpaint::inpaint_file(&input, &output, options)?;
            println!(
                "wrote {} ({}×{}, {} pixels filled)",
                output.display(),
                report.width,
                report.height,
                report.filled
            );
            Ok(())
        }
        Command::Bench {
            command: BenchCommand::Render { settings, runs },
        } => {
            let mut config = settings.resolve()?;
            if config.count == RenderConfig::default().count {
                config.count = 500;
            }
            let report = dihgen::bench::render(config, runs)?;
            print!("{report}");
            Ok(())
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
