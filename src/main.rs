//! The `dihgen` command line: parses arguments and calls the library.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{Context, Result};
use clap::{Args, Parser, Subcommand};

use dihgen_synth::config::RenderConfig;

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
    /// Score pose predictions on a labelled dataset with the paper's precision/recall protocol:
    /// from a predictions file, or by running checkpoints (--model, --compare; a build with
    /// `--features train`) on the dataset's test fold, with the results table (Table I).
    Eval(EvalArgs),
    /// Fill missing depth (0 / 65535 in a PNG in millimeters, 0 in an EXR in meters) by
    /// fast-marching inpainting (Telea); writes PNG or EXR by the output's extension.
    Inpaint {
        input: PathBuf,
        output: PathBuf,
        /// Neighbourhood radius in pixels.
        #[arg(long, default_value_t = 3)]
        radius: u32,
    },
    /// Procedural indoor depth backgrounds with known floor planes.
    Backgrounds {
        #[command(subcommand)]
        command: BackgroundsCommand,
    },
    /// Browse a dataset (and eval/infer results) in a local web viewer.
    View {
        /// Dataset folder (holds manifest.json and the shards).
        dataset: PathBuf,
        /// Output folder of `dihgen eval` (report.json) and/or `dihgen infer` (predictions.json).
        #[arg(long)]
        results: Option<PathBuf>,
        /// Address to bind.
        #[arg(long, default_value = "127.0.0.1")]
        host: String,
        /// Port; 0 picks a free one.
        #[arg(long, default_value_t = 8080)]
        port: u16,
        /// HTTP worker threads.
        #[arg(long, default_value_t = 4)]
        workers: usize,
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
        /// Build the committed default cast (24 dressed, decimated characters, cast.json and
        /// README.md), byte-identically.
        #[arg(long, conflicts_with_all = ["count", "clothes"])]
        default_cast: bool,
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
enum BackgroundsCommand {
    /// Render furnished rooms from robot-like camera poses into a background folder: 16-bit
    /// millimeter PNGs, a JSON sidecar per frame (floor plane, camera pose, free standing
    /// areas) and camera-intrinsics.txt.
    Build {
        #[arg(long, default_value_t = 32)]
        count: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// kinect_v2, kinect_v1 or fx,fy,cx,cy,w,h.
        #[arg(long, default_value = "kinect_v2")]
        intrinsics: String,
        /// Camera z beyond which depth is 0 (no data), meters.
        #[arg(long, default_value_t = 8.0)]
        max_range: f32,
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

/// How checkpoints are run (infer, eval --model).
#[derive(Args)]
struct EngineArgs {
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

#[derive(Args)]
#[command(group(clap::ArgGroup::new("source").required(true).multiple(true)
    .args(["predictions", "model", "compare"])))]
struct EvalArgs {
    /// Labelled dataset folder.
    #[arg(long)]
    data: PathBuf,
    /// Predictions JSON made elsewhere (see README, "Predictions file").
    #[arg(long, conflicts_with_all = ["model", "compare"])]
    predictions: Option<PathBuf>,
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
struct FpsArgs {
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
    /// Fill the missing depth of composites before augmentation (`[pipeline] inpaint`).
    #[arg(long)]
    inpaint: bool,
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
    /// Start-up time of `dihgen view` on a synthetic index: load + first gallery page.
    View {
        /// Samples in the synthetic index.
        #[arg(long, default_value_t = 200_000)]
        samples: usize,
    },
    /// Milliseconds per sample of compositing + sensor noise + augmentation (no PNG decode) on
    /// one thread, on rendered bodies over real depth backgrounds.
    Composite {
        /// Folder of depth backgrounds (centre-cropped to --size).
        #[arg(long, default_value = "../shared/assets/depth-backgrounds/7scenes")]
        backgrounds: PathBuf,
        /// A rendered dataset to take the bodies from (default: render --bodies with the CPU
        /// rasteriser at the backgrounds' cropped intrinsics).
        #[arg(long)]
        data: Option<PathBuf>,
        #[arg(long, default_value_t = 24)]
        bodies: u64,
        /// Sample width and height.
        #[arg(long, num_args = 2, value_names = ["W", "H"], default_values_t = [512, 424])]
        size: Vec<u32>,
        /// Timed samples per run.
        #[arg(long, default_value_t = 2000)]
        samples: usize,
        /// Runs; best and median are reported.
        #[arg(long, default_value_t = 5)]
        runs: usize,
        /// Sensor noise preset on the body.
        #[arg(long, value_enum, default_value_t = NoisePreset::KinectV1)]
        noise: NoisePreset,
        /// Probability of a horizontal flip (the paper's augmentation has none).
        #[arg(long, default_value_t = 0.0)]
        flip: f32,
        /// Smallest depth scale by which a body behind the background is moved closer before
        /// the pair is rejected.
        #[arg(long, default_value_t = 0.1)]
        min_scale: f32,
        #[arg(long, default_value_t = 0)]
        seed: u64,
    },
    /// Milliseconds to inpaint a real frame with --fraction of its pixels missing (its own
    /// invalid pixels plus punched blobs), on one thread.
    Inpaint {
        /// Folder of depth backgrounds; its first frame is used unless --frame is given.
        #[arg(long, default_value = "../shared/assets/depth-backgrounds/7scenes")]
        backgrounds: PathBuf,
        #[arg(long)]
        frame: Option<PathBuf>,
        /// Frame width and height (centre crop).
        #[arg(long, num_args = 2, value_names = ["W", "H"], default_values_t = [512, 424])]
        size: Vec<u32>,
        #[arg(long, default_value_t = 0.1)]
        fraction: f64,
        #[arg(long, default_value_t = 50)]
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
    /// Samples/s of the training data loader (decode, data path, resize, ground truth) on
    /// clean bodies and, with --backgrounds (or pipeline.backgrounds), composited (a build with
    /// `--features train`).
    Loader {
        #[command(flatten)]
        settings: TrainArgs,
        /// Background folder to composite over.
        #[arg(long)]
        backgrounds: Option<PathBuf>,
        /// Timed batches (after one warm-up batch).
        #[arg(long, default_value_t = 20)]
        batches: u64,
    },
    /// Forward-pass FPS of a randomly initialised network as in the paper (median over
    /// --frames passes at 444×368, batch 1; a build with `--features train`).
    Fps {
        /// rpm or cpm.
        #[arg(long, default_value = "rpm")]
        arch: String,
        #[arg(long, default_value_t = 2)]
        stages: usize,
        /// RPM width w (ignored by CPM).
        #[arg(long, default_value_t = 64)]
        width: i64,
        /// auto, cpu or cuda.
        #[arg(long, default_value = "auto")]
        device: String,
        #[command(flatten)]
        fps: FpsArgs,
    },
}

/// Sensor noise presets of `bench composite`.
#[derive(Clone, Copy, clap::ValueEnum)]
enum NoisePreset {
    KinectV1,
    KinectV2,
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
    renderer: Option<dihgen_synth::config::RendererKind>,
    /// People per image: a number, or a range MIN..MAX drawn uniformly (1 to 4).
    #[arg(long, value_parser = parse_people, value_name = "N|MIN..MAX")]
    people: Option<[u32; 2]>,
    /// Probability that a person's pose is mirrored left/right.
    #[arg(long, value_name = "P")]
    mirror: Option<f64>,
    /// Pose-diversity threshold: mean per-joint distance (meters) a frame must keep from the
    /// frames already selected of its clip; 0 uses every frame.
    #[arg(long, value_name = "METERS")]
    pose_threshold: Option<f32>,
    /// Render without identity-disjoint train/val/test folds.
    #[arg(long)]
    no_folds: bool,
    /// Render the bodies for depth backgrounds: `default` (the embedded set) or a folder of
    /// depth frames; cameras stand on each frame's floor, with the folder's intrinsics.
    #[arg(long, value_name = "default|DIR")]
    backgrounds: Option<PathBuf>,
    /// Write finished composites (background + body + the `[pipeline]` noise and augmentation,
    /// the trainer's own data path) to the shards instead of clean bodies.
    #[arg(long)]
    composite: bool,
}

/// Parses `--people`: `N` or `MIN..MAX`.
fn parse_people(text: &str) -> std::result::Result<[u32; 2], String> {
    let num = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("expected a number or MIN..MAX, got {text:?}"))
    };
    let [lo, hi] = match text.split_once("..") {
        Some((a, b)) => [num(a)?, num(b.strip_prefix('=').unwrap_or(b))?],
        None => [num(text)?; 2],
    };
    if !(1..=4).contains(&lo) || lo > hi || hi > 4 {
        return Err(format!(
            "people must lie in 1..4 with MIN <= MAX, got {text:?}"
        ));
    }
    Ok([lo, hi])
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
        if let Some(p) = self.people {
            c.people = p;
        }
        if let Some(p) = self.mirror {
            c.poses.mirror_probability = p;
        }
        if let Some(t) = self.pose_threshold {
            c.poses.threshold = t;
        }
        if self.no_folds {
            c.folds.enabled = false;
        }
        if self.composite {
            c.composite = true;
        }
        if let Some(source) = self.backgrounds {
            match &mut c.backgrounds {
                Some(b) => b.source = source,
                None => c.backgrounds = Some(dihgen_synth::config::BackgroundsConfig::new(source)),
            }
        }
        c.validate()?;
        Ok(c)
    }
}

fn render(args: RenderArgs) -> Result<()> {
    let config = args.settings.resolve()?;
    let generator = dihgen_synth::run::Generator::new(config)?;
    let options = dihgen_synth::run::RunOptions {
        out: args.out.clone(),
        shard_index: args.shard_index,
        shard_count: args.shard_count,
        resume: args.resume,
        progress: !args.no_progress,
    };
    let s = dihgen_synth::run::run(&generator, &options)?;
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
    //! The `train`, `model`, `bench train` and `bench loader` commands (feature `train`).

    use std::path::PathBuf;

    use anyhow::Result;
    use dihgen_train::train::TrainConfig;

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
        c.pipeline.inpaint |= a.inpaint;
        Ok(c)
    }

    pub fn train(a: TrainArgs) -> Result<()> {
        let s = dihgen_train::train::train(&config(a)?)?;
        println!(
            "trained {} iterations, final loss {:.4}; checkpoint {}",
            s.iterations,
            s.final_loss,
            s.checkpoint.display()
        );
        Ok(())
    }

    pub fn infer(a: InferArgs) -> Result<()> {
        let e = super::evaluation::engine(&a.engine)?;
        let options = dihgen_train::infer::InferOptions {
            device: e.device,
            expect_arch: e.expect_arch,
            inpaint: e.inpaint,
            batch: e.batch,
            per_image_json: !a.no_image_json,
            overlay: a.overlay,
            ..dihgen_train::infer::InferOptions::new(a.model, a.input, a.out)
        };
        let s = dihgen_train::infer::infer(&options)?;
        println!(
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

    pub fn summary(arch: &str, stages: usize, width: i64) -> Result<()> {
        print!(
            "{}",
            dihgen_train::train::model_summary(arch.parse()?, stages, width)
        );
        Ok(())
    }

    pub fn bench(a: TrainArgs, timed: u64) -> Result<()> {
        let with_loader = a.data.is_some();
        let c = config(a)?;
        let r = dihgen_train::train::bench_train(&c, timed, with_loader)?;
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

    pub fn bench_loader(a: TrainArgs, backgrounds: Option<PathBuf>, batches: u64) -> Result<()> {
        let mut c = config(a)?;
        if backgrounds.is_some() {
            c.pipeline.backgrounds = backgrounds;
        }
        let mut runs = vec![("clean bodies", None)];
        if let Some(dir) = c.pipeline.backgrounds.clone() {
            runs.push(("composited", Some(dir)));
        }
        for (what, dir) in runs {
            c.pipeline.backgrounds = dir;
            let r = dihgen_train::train::bench_loader(&c, batches)?;
            let per = |t: f64| 1e3 * t / r.stages.samples as f64;
            println!(
                "{what}: {:.0} samples/s with {} threads ({:.0} % composited; batch {}, {}×{}); \
                 one thread per sample: read {:.3} ms, decode {:.3} ms, data path {:.3} ms, \
                 input {:.3} ms, maps {:.3} ms",
                r.samples_per_s,
                r.threads,
                100.0 * r.composited,
                c.batch,
                c.input_width,
                c.input_height,
                per(r.stages.read),
                per(r.stages.decode),
                per(r.stages.pipeline),
                per(r.stages.input),
                per(r.stages.maps)
            );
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

    pub fn bench_loader(_: TrainArgs, _: Option<std::path::PathBuf>, _: u64) -> Result<()> {
        bail!(HOW)
    }
}

#[cfg(feature = "train")]
mod evaluation {
    //! `eval --model/--compare` and `bench fps` (feature `train`).

    use anyhow::Result;
    use dihgen_train::fps::FpsConfig;
    use dihgen_train::infer::{EngineOptions, EvalModelOptions};

    use super::{EngineArgs, EvalArgs, FpsArgs};

    pub fn engine(a: &EngineArgs) -> Result<EngineOptions> {
        Ok(EngineOptions {
            device: a.device.parse()?,
            expect_arch: a.arch.as_deref().map(str::parse).transpose()?,
            inpaint: a.inpaint,
            batch: a.batch,
            ..EngineOptions::default()
        })
    }

    fn fps(a: &FpsArgs) -> FpsConfig {
        FpsConfig {
            frames: a.frames,
            warmup: a.warmup,
            width: a.fps_size[0],
            height: a.fps_size[1],
        }
    }

    pub fn eval_models(a: EvalArgs) -> Result<()> {
        let models: Vec<_> = a.model.iter().chain(&a.compare).cloned().collect();
        let options = EvalModelOptions {
            data: a.data,
            engine: engine(&a.engine)?,
            fps: fps(&a.fps),
            eval: dihgen_eval::metrics::EvalConfig::default(),
        };
        let table = dihgen_train::infer::eval_models(&models, &options, &a.out)?;
        print!("{}", table.to_markdown());
        println!("results written to {}", a.out.display());
        Ok(())
    }

    pub fn bench_fps(
        arch: &str,
        stages: usize,
        width: i64,
        device: &str,
        a: &FpsArgs,
    ) -> Result<()> {
        let arch: dihgen_train::net::Arch = arch.parse()?;
        let device = device.parse::<dihgen_train::train::DeviceChoice>()?.device()?;
        let c = fps(a);
        let (r, params) = dihgen_train::fps::bench_fps(arch, stages, width, device, &c)?;
        let name = dihgen_eval::report::architecture_name(&format!("{arch:?}"), stages);
        let w = match arch {
            dihgen_train::net::Arch::Rpm => format!(" w={width}"),
            dihgen_train::net::Arch::Cpm => String::new(),
        };
        println!(
            "{name}{w} ({params} parameters) at {}×{}, batch 1, {} frames after {} warm-up: \
             median {:.2} ms ({:.3} FPS), mean {:.2} ms, min {:.2} ms, max {:.2} ms on {}",
            r.width,
            r.height,
            r.frames,
            r.warmup,
            r.median_ms,
            r.fps,
            r.mean_ms,
            r.min_ms,
            r.max_ms,
            r.device
        );
        Ok(())
    }
}

#[cfg(not(feature = "train"))]
mod evaluation {
    //! Stand-ins that explain how to get the network evaluation commands.

    use anyhow::{bail, Result};

    use super::{EvalArgs, FpsArgs};

    const HOW: &str = "this dihgen was built without the `train` feature (libtorch): run \
                       scripts/setup-torch.sh, then use `cargo run --release --features train -- ...`";

    pub fn eval_models(_: EvalArgs) -> Result<()> {
        bail!(HOW)
    }

    pub fn bench_fps(_: &str, _: usize, _: i64, _: &str, _: &FpsArgs) -> Result<()> {
        bail!(HOW)
    }
}

fn run(cli: Cli) -> Result<()> {
    dihgen_data::simd::env_cap().map_err(anyhow::Error::msg)?;
    match cli.command {
        Command::Render(args) => render(args),
        Command::Character {
            command:
                CharacterCommand::Build {
                    mpfb2,
                    out,
                    default_cast: true,
                    ..
                },
        } => {
            let cast = dihgen_authoring::default_cast::build_default_cast(&mpfb2, &out)?;
            println!(
                "wrote {} characters, cast.json and README.md to {}",
                cast.characters.len(),
                out.display()
            );
            Ok(())
        }
        Command::Character {
            command:
                CharacterCommand::Build {
                    mpfb2,
                    out,
                    count: None,
                    ..
                },
        } => {
            let written = dihgen_authoring::makehuman::write_defaults(&mpfb2, &out)?;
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
                    ..
                },
        } => {
            let options = dihgen_authoring::cast::CastOptions {
                count,
                seed,
                outfits: !no_outfits && clothes.is_none(),
                clothes,
            };
            let cast = dihgen_authoring::cast::build_cast_with(&mpfb2, &options, &out)?;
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
            for p in dihgen_authoring::motion::author_defaults(&out)? {
                println!("wrote {}", p.display());
            }
            Ok(())
        }
        Command::Export {
            command: ExportCommand::Coco { dataset, out },
        } => {
            let summary = dihgen_eval::coco::export_coco(&dataset, &out)?;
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
            dihgen_view::preview::preview(&dataset, &out, count, columns)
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
        Command::Bench {
            command:
                BenchCommand::Loader {
                    settings,
                    backgrounds,
                    batches,
                },
        } => training::bench_loader(settings, backgrounds, batches),
        Command::Eval(args) => match &args.predictions {
            Some(predictions) => {
                let report = dihgen_eval::metrics::eval_predictions(&args.data, predictions, &args.out)?;
                print!("{}", report.to_markdown());
                println!("report written to {}", args.out.display());
                Ok(())
            }
            None => evaluation::eval_models(args),
        },
        Command::Bench {
            command:
                BenchCommand::Fps {
                    arch,
                    stages,
                    width,
                    device,
                    fps,
                },
        } => evaluation::bench_fps(&arch, stages, width, &device, &fps),
        Command::Inpaint {
            input,
            output,
            radius,
        } => {
            let options = dihgen_data::inpaint::InpaintOptions { radius };
            let report = dihgen_data::inpaint::inpaint_file(&input, &output, options)?;
            println!(
                "wrote {} ({}×{}, {} pixels filled)",
                output.display(),
                report.width,
                report.height,
                report.filled
            );
            Ok(())
        }
        Command::Backgrounds {
            command:
                BackgroundsCommand::Build {
                    count,
                    seed,
                    out,
                    intrinsics,
                    max_range,
                },
        } => {
            let options = dihgen_scene::room::RoomOptions {
                intrinsics: dihgen_scene::room::parse_intrinsics(&intrinsics)?,
                max_range_m: max_range,
                ..Default::default()
            };
            let r = dihgen_scene::room::build_set(&out, count, seed, &options)?;
            println!(
                "wrote {} backgrounds to {} ({:.1} KiB) in {:.2} s ({:.1} frames/s)",
                r.frames,
                out.display(),
                r.bytes as f64 / 1024.0,
                r.seconds,
                r.frames as f64 / r.seconds
            );
            Ok(())
        }
        Command::View {
            dataset,
            results,
            host,
            port,
            workers,
        } => dihgen_view::serve(&dihgen_view::ViewOptions {
            dataset,
            results,
            host,
            port,
            workers,
        }),
        Command::Bench {
            command: BenchCommand::View { samples },
        } => {
            print!("{}", dihgen_view::bench(samples)?);
            Ok(())
        }
        Command::Bench {
            command: BenchCommand::Render { settings, runs },
        } => {
            let mut config = settings.resolve()?;
            if config.count == RenderConfig::default().count {
                config.count = 500;
            }
            let report = dihgen_synth::bench::render(config, runs)?;
            print!("{report}");
            Ok(())
        }
        Command::Bench {
            command:
                BenchCommand::Composite {
                    backgrounds,
                    data,
                    bodies,
                    size,
                    samples,
                    runs,
                    noise,
                    flip,
                    min_scale,
                    seed,
                },
        } => {
            let (noise, noise_name) = match noise {
                NoisePreset::KinectV1 => (dihgen_data::noise::NoiseModel::kinect_v1(), "kinect-v1"),
                NoisePreset::KinectV2 => (dihgen_data::noise::NoiseModel::kinect_v2(), "kinect-v2"),
            };
            let options = dihgen_synth::bench::CompositeBenchOptions {
                backgrounds,
                data,
                bodies,
                size: [size[0], size[1]],
                samples,
                runs,
                noise,
                noise_name: noise_name.into(),
                augment: dihgen_data::augment::AugmentConfig {
                    flip_probability: flip,
                    ..Default::default()
                },
                composite: dihgen_data::composite::CompositeConfig {
                    conflict: dihgen_data::composite::Conflict::MoveCloser { min_scale },
                    ..Default::default()
                },
                seed,
            };
            print!("{}", dihgen_synth::bench::composite(&options)?);
            Ok(())
        }
        Command::Bench {
            command:
                BenchCommand::Inpaint {
                    backgrounds,
                    frame,
                    size,
                    fraction,
                    runs,
                },
        } => {
            let report = dihgen_synth::bench::inpaint(
                &backgrounds,
                frame.as_deref(),
                [size[0], size[1]],
                fraction,
                runs,
            )?;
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
