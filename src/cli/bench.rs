//! `dihgen bench`: the benchmark commands, each printing its figure.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

use dihgen_data::augment::AugmentConfig;
use dihgen_data::composite::{CompositeConfig, Conflict};
use dihgen_data::pipeline::NoisePreset;
use dihgen_synth::bench::{self, CompositeBenchOptions};
use dihgen_synth::config::RenderConfig;

use super::eval::FpsArgs;
use super::render::Settings;
use super::train::{NetArgs, TrainArgs};

#[derive(Subcommand)]
pub enum BenchCommand {
    /// End-to-end images/s of `render` (skinning + render + labels + encode + write) and stage times.
    Render {
        #[command(flatten)]
        settings: Settings,
        /// Repetitions; the median is reported.
        #[arg(long, default_value_t = 3)]
        runs: usize,
    },
    /// Start-up time of `dihgen view` on a synthetic index: load + first gallery page; with
    /// --slow-clients, the latency of normal requests while slow clients hold connections.
    View {
        /// Samples in the synthetic index.
        #[arg(long, default_value_t = 200_000)]
        samples: usize,
        /// Clients that send a byte every 4 s and never finish their request head.
        #[arg(long)]
        slow_clients: Option<usize>,
        /// Sequential normal requests timed with --slow-clients.
        #[arg(long, default_value_t = 300, requires = "slow_clients")]
        requests: usize,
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
        /// Sensor noise on the body: kinect_v1 or kinect_v2.
        #[arg(long, default_value = "kinect_v1")]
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
    /// Training iterations/s: with --data, of the training loop itself (the same loader,
    /// threads and step as `dihgen train`) and the data loader's samples/s alone; without, of
    /// the network alone on random input (a build with `--features train`).
    Train {
        #[command(flatten)]
        settings: TrainArgs,
        /// Timed iterations (after one warm-up iteration).
        #[arg(long, default_value_t = 5)]
        timed: u64,
    },
    /// Samples/s of the training data loader (decode, data path, resize, ground truth) on
    /// clean bodies and, with --backgrounds (or pipeline.backgrounds), composited.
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
        #[command(flatten)]
        net: NetArgs,
        /// auto, cpu or cuda.
        #[arg(long, default_value = "auto")]
        device: String,
        #[command(flatten)]
        fps: FpsArgs,
    },
}

pub fn run(command: BenchCommand) -> Result<()> {
    match command {
        BenchCommand::Render { settings, runs } => {
            let mut config = settings.resolve()?;
            if config.count == RenderConfig::default().count {
                config.count = 500;
            }
            say_raw!("{}", bench::render(config, runs)?);
        }
        BenchCommand::View {
            samples,
            slow_clients,
            requests,
        } => match slow_clients {
            Some(n) => say_raw!("{}", dihgen_view::bench_slow_clients(samples, n, requests)?),
            None => say_raw!("{}", dihgen_view::bench(samples)?),
        },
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
        } => {
            let Some(model) = noise.model() else {
                anyhow::bail!(
                    "bench composite times the noise: --noise must be kinect_v1 or kinect_v2"
                );
            };
            let options = CompositeBenchOptions {
                backgrounds,
                data,
                bodies,
                size: [size[0], size[1]],
                samples,
                runs,
                noise: model,
                noise_name: noise.as_str().into(),
                augment: AugmentConfig {
                    flip_probability: flip,
                    ..Default::default()
                },
                composite: CompositeConfig {
                    conflict: Conflict::MoveCloser { min_scale },
                    ..Default::default()
                },
                seed,
            };
            say_raw!("{}", bench::composite(&options)?);
        }
        BenchCommand::Inpaint {
            backgrounds,
            frame,
            size,
            fraction,
            runs,
        } => {
            let report = bench::inpaint(
                &backgrounds,
                frame.as_deref(),
                [size[0], size[1]],
                fraction,
                runs,
            )?;
            say_raw!("{report}");
        }
        BenchCommand::Train { settings, timed } => train(settings, timed)?,
        BenchCommand::Loader {
            settings,
            backgrounds,
            batches,
        } => loader(settings, backgrounds, batches)?,
        BenchCommand::Fps { net, device, fps } => self::fps(&net, &device, &fps)?,
    }
    Ok(())
}

fn loader(a: TrainArgs, backgrounds: Option<PathBuf>, batches: u64) -> Result<()> {
    let mut c = a.config()?;
    if backgrounds.is_some() {
        c.pipeline.backgrounds = backgrounds;
    }
    let mut runs = vec![("clean bodies", None)];
    if let Some(dir) = c.pipeline.backgrounds.clone() {
        runs.push(("composited", Some(dir)));
    }
    for (what, dir) in runs {
        c.pipeline.backgrounds = dir;
        c.validate()?;
        let r = dihgen_data::loader::bench(&c.data, &c.pipeline, &c.loader(), batches)?;
        let per = |t: f64| 1e3 * t / r.stages.samples as f64;
        say!(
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

#[cfg(feature = "train")]
fn train(a: TrainArgs, timed: u64) -> Result<()> {
    let with_loader = a.data.is_some();
    let c = a.config()?;
    let r = dihgen_train::train::bench_train(&c, timed, with_loader)?;
    say!(
        "{:?}-{}S w={} batch {} at {}×{} on {}, {}: {:.3} s/iteration, {:.3} iterations/s",
        c.arch,
        c.stages,
        c.width,
        c.batch,
        c.input_width,
        c.input_height,
        r.device,
        r.work,
        r.seconds_per_iteration,
        r.iterations_per_s
    );
    if let Some(s) = r.loader_samples_per_s {
        say!("loader: {s:.1} samples/s with {} threads", c.loader_threads);
    }
    Ok(())
}

#[cfg(feature = "train")]
fn fps(net: &NetArgs, device: &str, a: &FpsArgs) -> Result<()> {
    use dihgen_train::net::Arch;
    let arch: Arch = net.arch.parse()?;
    let (stages, width) = (net.stages, net.width);
    let device = dihgen_train::train::device(device.parse()?)?;
    let c = a.config();
    let (r, params) = dihgen_train::fps::bench_fps(arch, stages, width, device, &c)?;
    let name = dihgen_eval::report::architecture_name(&format!("{arch:?}"), stages);
    let w = match arch {
        Arch::Rpm => format!(" w={width}"),
        Arch::Cpm => String::new(),
    };
    say!(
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

#[cfg(not(feature = "train"))]
fn train(_: TrainArgs, _: u64) -> Result<()> {
    super::needs_libtorch()
}

#[cfg(not(feature = "train"))]
fn fps(_: &NetArgs, _: &str, _: &FpsArgs) -> Result<()> {
    super::needs_libtorch()
}
