//! `dihgen train`: trains RPM or CPM on dihgen shards with intermediate supervision, SGD with
//! momentum (state kept in our own tensors, so it can be checkpointed), on-the-fly loading and
//! augmentation, atomic checkpoints with exact resume, a JSON-lines metrics log and a loss plot.
//!
//! Determinism: the samples and augmentations of iteration `i` depend only on the seed and `i`
//! (sample `k = i·batch + j` of the run is item `k % N` of epoch `k / N`'s shuffle), so the
//! "RNG state" of a run is its seed and iteration, and a resumed run sees the same batches.

use std::collections::BTreeMap;
use std::fs::{self, File};
use std::io::{BufReader, Read, Write};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use tch::{nn, Device, Kind, Tensor};

use dihgen_data::background::Fold;
use dihgen_data::maps::{self, MapConfig, Points, HEATMAPS, PAFS};
use crate::net::{Arch, Net};
use dihgen_data::pipeline::{Mode, Pipeline, PipelineConfig, Workspace};
use dihgen_types::rng::Rng;
use dihgen_types::sample::SampleMeta;
use dihgen_format::shard::{self, Dataset};

/// Where to train.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum DeviceChoice {
    /// CUDA when available, else the CPU.
    Auto,
    Cpu,
    Cuda,
}

impl std::str::FromStr for DeviceChoice {
    type Err = anyhow::Error;
    fn from_str(s: &str) -> Result<Self> {
        match s {
            "auto" => Ok(Self::Auto),
            "cpu" => Ok(Self::Cpu),
            "cuda" => Ok(Self::Cuda),
            _ => bail!("unknown device {s:?} (expected auto, cpu or cuda)"),
        }
    }
}

impl DeviceChoice {
    /// The tch device, or an error when CUDA is asked for but absent.
    pub fn device(self) -> Result<Device> {
        match self {
            Self::Auto => Ok(Device::cuda_if_available()),
            Self::Cpu => Ok(Device::Cpu),
            Self::Cuda if tch::Cuda::is_available() => Ok(Device::Cuda(0)),
            Self::Cuda => bail!("--device cuda: libtorch finds no CUDA device"),
        }
    }
}

/// Augmentation settings of the data path (`[pipeline.augment]`).
pub use dihgen_data::pipeline::Augment;

/// Everything a training run depends on; stored in every checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct TrainConfig {
    /// Training dataset (a dihgen render output folder).
    pub data: PathBuf,
    /// Validation dataset; without it, validation uses the `val` fold of `data` (samples whose
    /// `fold` is `val`). Training reads only the `train` fold of `data` (and samples without a
    /// fold); the `test` fold is never read.
    pub val_data: Option<PathBuf>,
    /// Output folder: checkpoint, metrics log.
    pub out: PathBuf,
    pub arch: Arch,
    pub stages: usize,
    /// RPM width w (ignored by CPM).
    pub width: i64,
    /// Network input size (the Kinect v2 frame scaled by about 0.867 by default).
    pub input_width: u32,
    pub input_height: u32,
    /// Depth clip (meters): [0, max_depth_m] maps linearly to [−0.5, 0.5].
    pub max_depth_m: f32,
    pub batch: usize,
    pub iterations: u64,
    /// Initial learning rate.
    pub lr: f64,
    pub momentum: f64,
    pub weight_decay: f64,
    /// Divide the learning rate by 10 every this many iterations.
    pub lr_step: Option<u64>,
    /// Divide the learning rate by 10 when the mean training loss over a window of
    /// `plateau_window` iterations has not improved for this many windows.
    pub plateau_patience: Option<u64>,
    pub plateau_window: u64,
    pub maps: MapSettings,
    /// The data path: backgrounds, compositing, sensor noise and augmentation (`[pipeline]`).
    pub pipeline: PipelineConfig,
    pub seed: u64,
    /// Loader threads.
    pub loader_threads: usize,
    pub checkpoint_every: u64,
    /// Validation loss every this many iterations (0: never), over `val_batches` batches.
    pub val_every: u64,
    pub val_batches: u64,
    pub device: DeviceChoice,
    /// Continue from `out/checkpoint.ot`.
    pub resume: bool,
    /// Initialise from a checkpoint of a network with fewer stages (progressive training).
    pub init_from: Option<PathBuf>,
    /// VGG-19 weights for CPM (local file).
    pub vgg_weights: Option<PathBuf>,
}

/// Ground-truth settings (see [`MapConfig`]; the stride is the network's, 8).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MapSettings {
    pub sigma: f32,
    pub paf_distance: f32,
}

impl Default for MapSettings {
    fn default() -> Self {
        let m = MapConfig::default();
        Self {
            sigma: m.sigma,
            paf_distance: m.paf_distance,
        }
    }
}

impl Default for TrainConfig {
    fn default() -> Self {
        Self {
            data: PathBuf::from("data"),
            val_data: None,
            out: PathBuf::from("runs/train"),
            arch: Arch::Rpm,
            stages: 2,
            width: 64,
            input_width: 444,
            input_height: 368,
            max_depth_m: 8.0,
            batch: 10,
            iterations: 100_000,
            lr: 4e-6,
            momentum: 0.9,
            weight_decay: 5e-4,
            lr_step: None,
            plateau_patience: Some(5),
            plateau_window: 500,
            maps: MapSettings::default(),
            pipeline: PipelineConfig::default(),
            seed: 1,
            loader_threads: 2,
            checkpoint_every: 1000,
            val_every: 0,
            val_batches: 10,
            device: DeviceChoice::Auto,
            resume: false,
            init_from: None,
            vgg_weights: None,
        }
    }
}

impl TrainConfig {
    /// Reads a TOML config file (unknown keys are errors).
    pub fn load(path: &Path) -> Result<Self> {
        let text =
            fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        let config: Self =
            toml::from_str(&text).with_context(|| format!("invalid config {}", path.display()))?;
        config
            .validate()
            .with_context(|| format!("invalid config {}", path.display()))?;
        Ok(config)
    }

    /// Checks value ranges, naming the setting.
    pub fn validate(&self) -> Result<()> {
        ensure!(self.stages >= 1, "stages must be at least 1");
        ensure!(
            self.arch == Arch::Cpm || self.width >= 1,
            "width must be positive"
        );
        ensure!(
            self.input_width >= 16 && self.input_height >= 16,
            "input_width and input_height must be at least 16"
        );
        ensure!(self.batch >= 1, "batch must be at least 1");
        ensure!(self.lr > 0.0 && self.lr.is_finite(), "lr must be positive");
        ensure!(self.max_depth_m > 0.0, "max_depth_m must be positive");
        ensure!(
            self.loader_threads >= 1,
            "loader_threads must be at least 1"
        );
        ensure!(
            self.checkpoint_every >= 1,
            "checkpoint_every must be at least 1"
        );
        ensure!(
            self.plateau_window >= 1,
            "plateau_window must be at least 1"
        );
        ensure!(self.maps.sigma > 0.0, "maps.sigma must be positive");
        self.pipeline.validate()?;
        Ok(())
    }

    fn map_config(&self) -> MapConfig {
        MapConfig {
            stride: 8,
            sigma: self.maps.sigma,
            paf_distance: self.maps.paf_distance,
        }
    }
}

/// File of the latest checkpoint in an output folder.
pub fn checkpoint_path(out: &Path) -> PathBuf {
    out.join("checkpoint.ot")
}

/// File of the metrics log (JSON lines) in an output folder.
pub fn metrics_path(out: &Path) -> PathBuf {
    out.join("metrics.jsonl")
}

// ---------------------------------------------------------------------------------------------
// Data

/// Where one sample's members sit in its shard file.
#[derive(Debug, Clone)]
struct Entry {
    shard: usize,
    depth: (u64, usize),
    mask: (u64, usize),
    meta: SampleMeta,
}

/// Random-access index of the samples of a dataset (labels in memory, images read on demand).
#[derive(Debug)]
pub struct Index {
    shards: Vec<PathBuf>,
    entries: Vec<Entry>,
    /// The fold these samples are drawn as (backgrounds come from its pool).
    fold: Fold,
}

impl Index {
    /// Scans every shard of the dataset at `dir`; fails on a folder with no samples. Samples are
    /// treated as the train fold unless they record another.
    pub fn open(dir: &Path) -> Result<Self> {
        Self::scan(dir, Fold::Train, |_| true)
    }

    /// The samples of `dir` in `fold`: those recording it, plus those recording no fold when
    /// `unlabelled` is set; fails when there are none.
    pub fn open_fold(dir: &Path, fold: Fold, unlabelled: bool) -> Result<Self> {
        let index = Self::scan(dir, fold, |f| f.map_or(unlabelled, |f| f == fold))?;
        Ok(index)
    }

    /// The fold these samples are drawn as.
    pub fn fold(&self) -> Fold {
        self.fold
    }

    /// Labels of sample `i`.
    pub fn meta(&self, i: usize) -> &SampleMeta {
        &self.entries[i].meta
    }

    fn scan(dir: &Path, fold: Fold, keep: impl Fn(Option<Fold>) -> bool) -> Result<Self> {
        let mut skipped = 0usize;
        let dataset =
            Dataset::open(dir).with_context(|| format!("opening dataset {}", dir.display()))?;
        let mut shards = Vec::new();
        let mut entries = Vec::new();
        for info in dataset.shards() {
            let path = dir.join(&info.file);
            let file = File::open(&path).with_context(|| format!("opening {}", path.display()))?;
            let mut archive = tar::Archive::new(BufReader::new(file));
            let mut parts: BTreeMap<String, [Option<(u64, usize)>; 2]> = BTreeMap::new();
            let mut metas: BTreeMap<String, SampleMeta> = BTreeMap::new();
            for entry in archive
                .entries()
                .with_context(|| format!("{}: not a tar archive", path.display()))?
            {
                let mut entry =
                    entry.with_context(|| format!("{}: corrupt tar", path.display()))?;
                let name = String::from_utf8_lossy(&entry.path_bytes()).into_owned();
                let Some((key, suffix)) = name.split_once('.') else {
                    bail!("{}: member {name} has no type suffix", path.display());
                };
                let at = (entry.raw_file_position(), entry.size() as usize);
                let slot = parts.entry(key.to_string()).or_default();
                match suffix {
                    "depth.png" => slot[0] = Some(at),
                    "mask.png" => slot[1] = Some(at),
                    "json" => {
                        let mut text = Vec::new();
                        entry
                            .read_to_end(&mut text)
                            .with_context(|| format!("{}: reading {name}", path.display()))?;
                        let meta: SampleMeta =
                            serde_json::from_slice(&text).with_context(|| {
                                format!("{}: member {name}: invalid sample JSON", path.display())
                            })?;
                        shard::validate_meta(&meta)
                            .with_context(|| format!("{}: member {name}", path.display()))?;
                        metas.insert(key.to_string(), meta);
                    }
                    _ => {}
                }
            }
            let shard = shards.len();
            shards.push(path.clone());
            for (key, slot) in parts {
                let (Some(depth), Some(mask), Some(meta)) = (slot[0], slot[1], metas.remove(&key))
                else {
                    bail!(
                        "{}: sample {key} lacks its depth.png, mask.png or json member",
                        path.display()
                    );
                };
                let sample_fold = match &meta.fold {
                    Some(f) => Some(
                        dihgen_data::pipeline::parse_fold(f)
                            .with_context(|| format!("{}: sample {key}", path.display()))?,
                    ),
                    None => None,
                };
                if !keep(sample_fold) {
                    skipped += 1;
                    continue;
                }
                entries.push(Entry {
                    shard,
                    depth,
                    mask,
                    meta,
                });
            }
        }
        ensure!(
            skipped > 0 || !entries.is_empty(),
            "dataset {} holds no samples (manifest lists {} shards)",
            dir.display(),
            shards.len()
        );
        ensure!(
            !entries.is_empty(),
            "dataset {} holds no {} samples ({skipped} samples of other folds)",
            dir.display(),
            fold_name(fold)
        );
        Ok(Self {
            shards,
            entries,
            fold,
        })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.entries.len()
    }

    /// Always false: an index holds at least one sample.
    pub fn is_empty(&self) -> bool {
        self.entries.is_empty()
    }

    fn read(&self, shard: usize, (offset, len): (u64, usize)) -> Result<Vec<u8>> {
        let path = &self.shards[shard];
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let mut buf = vec![0u8; len];
        file.read_exact_at(&mut buf, offset)
            .with_context(|| format!("{}: reading {len} bytes at {offset}", path.display()))?;
        Ok(buf)
    }
}

/// How samples become network inputs and targets.
#[derive(Debug, Clone)]
struct Prep {
    width: u32,
    height: u32,
    max_depth_m: f32,
    maps: MapConfig,
    pipeline: Arc<Pipeline>,
    mode: Mode,
    batch: usize,
    seed: u64,
}

/// One batch on the host: input `[B, 1, H, W]`, PAFs `[B, 32, h, w]`, heatmaps `[B, 17, h, w]`.
#[derive(Debug, Clone, Default)]
pub struct Batch {
    pub size: usize,
    pub input: Vec<f32>,
    pub pafs: Vec<f32>,
    pub heatmaps: Vec<f32>,
    /// Keypoints of each sample in network-input pixels (after the data path).
    pub people: Vec<Vec<Points>>,
    /// Background frame each sample was composited over (`None`: clean body).
    pub backgrounds: Vec<Option<String>>,
    /// Dataset item of each sample.
    pub items: Vec<usize>,
}

impl Prep {
    fn new(config: &TrainConfig, pipeline: Arc<Pipeline>, mode: Mode) -> Self {
        Self {
            width: config.input_width,
            height: config.input_height,
            max_depth_m: config.max_depth_m,
            maps: config.map_config(),
            pipeline,
            mode,
            batch: config.batch,
            seed: config.seed,
        }
    }
}

fn fold_name(f: Fold) -> &'static str {
    match f {
        Fold::Train => "train",
        Fold::Val => "val",
        Fold::Test => "test",
    }
}

const ORDER_STREAM: u64 = 0x0DE5_0000_0000_0002;

fn epoch_order(n: usize, seed: u64, epoch: u64) -> Vec<u32> {
    let mut order: Vec<u32> = (0..n as u32).collect();
    let mut rng = Rng::for_item(seed ^ ORDER_STREAM, epoch);
    for i in (1..n).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        order.swap(i, j);
    }
    order
}

#[allow(clippy::too_many_arguments)]
/// Decodes one sample, runs the data path (composite, noise, augmentation), resizes it to the
/// network input and makes its ground truth; `k` is the sample's position in the run (its
/// random streams).
fn prepare(
    index: &Index,
    prep: &Prep,
    ws: &mut LoaderWork,
    item: usize,
    k: u64,
    batch: &mut Batch,
    slot: usize,
    times: &mut StageTimes,
) -> Result<()> {
    let e = &index.entries[item];
    let shown = || format!("{} sample {}", index.shards[e.shard].display(), e.meta.key);
    let mut clock = thread_cpu_seconds();
    let mut lap = |slot: &mut f64| {
        let now = thread_cpu_seconds();
        *slot += now - clock;
        clock = now;
    };
    let depth_png = index.read(e.shard, e.depth)?;
    let mask_png = index.read(e.shard, e.mask)?;
    lap(&mut times.read);
    let body = &mut ws.body;
    dihgen_data::pipeline::decode_body_into(&e.meta, &depth_png, &mask_png, body, &mut ws.png)
        .with_context(|| index.shards[e.shard].display().to_string())?;
    lap(&mut times.decode);
    let outcome = prep
        .pipeline
        .process_in_place(
            &mut ws.pipeline,
            body,
            &e.meta,
            index.fold,
            prep.seed,
            k,
            prep.mode,
        )
        .with_context(shown)?;
    lap(&mut times.pipeline);
    let s = &ws.body;
    let (w, h) = (prep.width as usize, prep.height as usize);
    let input = &mut batch.input[slot * w * h..(slot + 1) * w * h];
    let k0 = s.intrinsics;
    sample_input(
        &s.depth,
        k0.width,
        k0.height,
        prep.width,
        prep.height,
        prep.max_depth_m,
        input,
    );
    lap(&mut times.input);
    // Sample pixel → input pixel (pixel centres scale).
    let (sx, sy) = (
        prep.width as f32 / k0.width as f32,
        prep.height as f32 / k0.height as f32,
    );
    let people: Vec<Points> = s
        .people
        .iter()
        .map(|kps| {
            let mut pts: Points = [None; HEATMAPS];
            for (slot, kp) in pts.iter_mut().zip(kps) {
                if kp.visibility > 0 && kp.pixel.iter().all(|c| c.is_finite()) {
                    *slot = Some([
                        (kp.pixel[0] + 0.5) * sx - 0.5,
                        (kp.pixel[1] + 0.5) * sy - 0.5,
                    ]);
                }
            }
            pts
        })
        .collect();
    let (n_h, n_p) = (HEATMAPS * batch_cells(prep), PAFS * batch_cells(prep));
    maps::ground_truth_into(
        &people,
        prep.width,
        prep.height,
        &prep.maps,
        &mut batch.heatmaps[slot * n_h..(slot + 1) * n_h],
        &mut batch.pafs[slot * n_p..(slot + 1) * n_p],
    );
    batch.people[slot] = people;
    lap(&mut times.maps);
    batch.backgrounds[slot] = outcome.background;
    batch.items[slot] = item;
    times.samples += 1;
    Ok(())
}

/// A loader thread's reusable buffers.
#[derive(Debug)]
struct LoaderWork {
    pipeline: Workspace,
    /// The sample being prepared (clean body, then the finished sample).
    body: dihgen_data::composite::DepthSample,
    png: Vec<u8>,
}

impl LoaderWork {
    fn new() -> Self {
        Self {
            pipeline: Workspace::new(),
            body: dihgen_data::composite::DepthSample {
                intrinsics: dihgen_types::camera::Intrinsics::kinect_v2(),
                depth: Vec::new(),
                mask: Vec::new(),
                people: Vec::new(),
            },
            png: Vec::new(),
        }
    }
}

/// CPU time of the calling thread in seconds (`dihgen_data::timing::thread_cpu_time`), so that stage costs do
/// not depend on what else the machine runs; elsewhere a monotonic wall clock.
pub fn thread_cpu_seconds() -> f64 {
    if let Some(t) = dihgen_data::timing::thread_cpu_time() {
        return t.as_secs_f64();
    }
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// CPU seconds spent per loader stage (thread CPU time), summed over `samples` samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    pub samples: u64,
    /// Reading the PNG members from the shard file.
    pub read: f64,
    /// PNG decode of depth (to meters) and mask.
    pub decode: f64,
    /// The data path (composite, noise, augmentation).
    pub pipeline: f64,
    /// Resize and depth normalisation to the network input.
    pub input: f64,
    /// Ground-truth maps at the output stride.
    pub maps: f64,
}

fn batch_cells(prep: &Prep) -> usize {
    let (mw, mh) = maps::output_size(prep.width, prep.height, prep.maps.stride);
    mw * mh
}

/// Source index of each output position when resizing `from` pixels to `to` (nearest
/// neighbour on pixel centres, as [`depth_input`]).
fn resize_table(from: u32, to: u32) -> Vec<usize> {
    let s = to as f32 / from as f32;
    (0..to)
        .map(|x| (((x as f32 + 0.5) / s - 0.5).round().max(0.0) as usize).min(from as usize - 1))
        .collect()
}

/// The network input of a depth image in meters (`w0 × h0`, 0 = no data): resized to
/// `width × height` (nearest neighbour on pixel centres, as [`depth_input`]), clipped to
/// `[0, max_depth_m]` and scaled to `[−0.5, 0.5]`.
pub fn sample_input(
    depth_m: &[f32],
    w0: u32,
    h0: u32,
    width: u32,
    height: u32,
    max_depth_m: f32,
    out: &mut [f32],
) {
    debug_assert_eq!(out.len(), width as usize * height as usize);
    let cols = resize_table(w0, width);
    let rows = resize_table(h0, height);
    let scale = 1.0 / max_depth_m;
    for (orow, &v) in out.chunks_exact_mut(width as usize).zip(&rows) {
        let src = &depth_m[v * w0 as usize..(v + 1) * w0 as usize];
        for (o, &u) in orow.iter_mut().zip(&cols) {
            *o = (src[u].max(0.0) * scale).min(1.0) - 0.5;
        }
    }
}

/// The network input of a millimeter depth image: resized (nearest neighbour, pixel centres) to
/// `width × height`, rotated by `angle` (radians) about the input centre, depth clipped to
/// `[0, max_depth_m]` and scaled to `[−0.5, 0.5]` (no data is −0.5). `drop(i)` is asked in raster
/// order of the input for each source pixel `i` it reads and blanks it when true (silhouette
/// dropout); training and inference share this so their inputs agree.
pub fn depth_input(
    depth: &shard::Plane<u16>,
    width: u32,
    height: u32,
    max_depth_m: f32,
    angle: f32,
    out: &mut [f32],
    mut drop: impl FnMut(usize) -> bool,
) {
    let (w0, h0) = (depth.width as f32, depth.height as f32);
    let (w, h) = (width as usize, height as usize);
    debug_assert_eq!(out.len(), w * h, "depth_input: output buffer size");
    let (sx, sy) = (width as f32 / w0, height as f32 / h0);
    let (cx, cy) = ((w as f32 - 1.0) / 2.0, (h as f32 - 1.0) / 2.0);
    let (sin, cos) = angle.sin_cos();
    let scale = 1.0 / (max_depth_m * 1000.0);
    for y in 0..h {
        for x in 0..w {
            let (qx, qy) = (x as f32 - cx, y as f32 - cy);
            let (rx, ry) = (cos * qx + sin * qy + cx, -sin * qx + cos * qy + cy);
            let u = ((rx + 0.5) / sx - 0.5).round();
            let v = ((ry + 0.5) / sy - 0.5).round();
            let mut mm = 0.0f32;
            if u >= 0.0 && v >= 0.0 && u < w0 && v < h0 {
                let i = v as usize * depth.width as usize + u as usize;
                mm = depth.data[i] as f32;
                if drop(i) {
                    mm = 0.0;
                }
            }
            out[y * w + x] = (mm * scale).min(1.0) - 0.5;
        }
    }
}

/// Builds the batch of `iteration` into `spare`'s buffers when given one (a batch the trainer
/// is done with: every value is overwritten), else into new ones.
fn make_batch(
    index: &Index,
    prep: &Prep,
    ws: &mut LoaderWork,
    iteration: u64,
    order: &mut (u64, Vec<u32>),
    times: &mut StageTimes,
    spare: Option<Batch>,
) -> Result<Batch> {
    let (w, h) = (prep.width as usize, prep.height as usize);
    let cells = batch_cells(prep);
    let b = prep.batch;
    let mut batch = spare.unwrap_or_default();
    batch.size = b;
    batch.input.resize(b * w * h, 0.0);
    batch.pafs.resize(b * PAFS * cells, 0.0);
    batch.heatmaps.resize(b * HEATMAPS * cells, 0.0);
    batch.people.resize(b, Vec::new());
    batch.backgrounds.resize(b, None);
    batch.items.resize(b, 0);
    let n = index.len() as u64;
    for slot in 0..b {
        let k = iteration * b as u64 + slot as u64;
        let item = match prep.mode {
            Mode::Train => {
                let epoch = k / n;
                if order.0 != epoch || order.1.is_empty() {
                    *order = (epoch, epoch_order(index.len(), prep.seed, epoch));
                }
                order.1[(k % n) as usize] as usize
            }
            // Validation walks the samples in order.
            Mode::Eval => (k % n) as usize,
        };
        prepare(index, prep, ws, item, k, &mut batch, slot, times)?;
    }
    Ok(batch)
}

/// Multithreaded batch loader: worker threads build batches of consecutive iterations ahead of
/// the trainer; batches come out in iteration order.
pub struct Loader {
    rx: Receiver<(u64, Result<Batch>)>,
    pending: BTreeMap<u64, Result<Batch>>,
    next: u64,
    /// Batches handed back by [`Loader::recycle`], whose buffers the workers fill again.
    spares: Arc<Mutex<Vec<Batch>>>,
    max_spares: usize,
}

impl Loader {
    /// Batches of `config.batch` samples from `index` through `pipeline`, starting at iteration
    /// `first`. In [`Mode::Train`] the samples of each epoch are shuffled; in [`Mode::Eval`] they
    /// come in order and unaugmented, so every validation sees the same inputs.
    pub fn new(
        index: Arc<Index>,
        pipeline: Arc<Pipeline>,
        config: &TrainConfig,
        mode: Mode,
        first: u64,
    ) -> Self {
        let prep = Arc::new(Prep::new(config, pipeline, mode));
        let threads = config.loader_threads;
        let (tx, rx) = sync_channel(threads * 2);
        let claim = Arc::new(AtomicU64::new(first));
        let spares = Arc::new(Mutex::new(Vec::new()));
        for _ in 0..threads {
            let (tx, claim, index, prep) = (tx.clone(), claim.clone(), index.clone(), prep.clone());
            let spares = spares.clone();
            std::thread::spawn(move || {
                let mut order = (u64::MAX, Vec::new());
                let mut ws = LoaderWork::new();
                let mut times = StageTimes::default();
                loop {
                    let i = claim.fetch_add(1, Ordering::Relaxed);
                    let spare = spares.lock().ok().and_then(|mut s| s.pop());
                    let batch =
                        make_batch(&index, &prep, &mut ws, i, &mut order, &mut times, spare);
                    if tx.send((i, batch)).is_err() {
                        break;
                    }
                }
            });
        }
        Self {
            rx,
            pending: BTreeMap::new(),
            next: first,
            spares,
            max_spares: threads,
        }
    }

    /// Hands a batch the caller is done with back to the workers, whose next batches then reuse
    /// its buffers instead of faulting in fresh pages (about 10 % more samples/s here).
    pub fn recycle(&self, batch: Batch) {
        if let Ok(mut spares) = self.spares.lock() {
            if spares.len() < self.max_spares {
                spares.push(batch);
            }
        }
    }

    /// The batch of the next iteration.
    pub fn next_batch(&mut self) -> Result<Batch> {
        loop {
            if let Some(b) = self.pending.remove(&self.next) {
                self.next += 1;
                return b;
            }
            let (i, b) = self
                .rx
                .recv()
                .map_err(|_| anyhow!("data loader threads stopped"))?;
            self.pending.insert(i, b);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Optimisation

/// SGD with momentum and weight decay (PyTorch's update rule), momentum buffers owned here.
pub struct Sgd {
    names: Vec<String>,
    params: Vec<Tensor>,
    buffers: Vec<Tensor>,
    pub lr: f64,
    momentum: f64,
    weight_decay: f64,
}

impl Sgd {
    /// Optimises the trainable variables of `vs` (in name order).
    pub fn new(vs: &nn::VarStore, lr: f64, momentum: f64, weight_decay: f64) -> Self {
        let vars = vs.variables();
        let mut names: Vec<String> = vars
            .iter()
            .filter(|(_, t)| t.requires_grad())
            .map(|(n, _)| n.clone())
            .collect();
        names.sort();
        let params: Vec<Tensor> = names.iter().map(|n| vars[n].shallow_clone()).collect();
        let buffers = params.iter().map(|p| p.zeros_like()).collect();
        Self {
            names,
            params,
            buffers,
            lr,
            momentum,
            weight_decay,
        }
    }

    /// Clears the gradients.
    pub fn zero_grad(&mut self) {
        for p in &mut self.params {
            p.zero_grad();
        }
    }

    /// `buf = μ·buf + (g + λ·p)`, `p -= lr·buf`.
    pub fn step(&mut self) {
        tch::no_grad(|| {
            for (p, buf) in self.params.iter_mut().zip(&mut self.buffers) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                let g = g + &*p * self.weight_decay;
                let _ = buf.g_mul_scalar_(self.momentum).g_add_(&g);
                let _ = p.g_sub_(&(&*buf * self.lr));
            }
        });
    }
}

/// Per-stage losses of a batch: (PAF, heatmap) squared L2 errors summed over pixels and
/// channels, averaged over the batch.
pub fn stage_losses(
    outputs: &[(Tensor, Tensor)],
    pafs: &Tensor,
    heatmaps: &Tensor,
) -> Vec<(Tensor, Tensor)> {
    let n = pafs.size()[0] as f64;
    outputs
        .iter()
        .map(|(p, h)| {
            (
                (p - pafs).square().sum(Kind::Float) / n,
                (h - heatmaps).square().sum(Kind::Float) / n,
            )
        })
        .collect()
}

/// Learning-rate schedule state (part of the checkpoint).
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Schedule {
    pub lr: f64,
    pub best_window: Option<f64>,
    pub bad_windows: u64,
    pub window_sum: f64,
    pub window_len: u64,
}

impl Schedule {
    /// Updates after iteration `iteration` (1-based count of finished iterations) with its loss.
    fn update(&mut self, config: &TrainConfig, iteration: u64, loss: f64) {
        if let Some(step) = config.lr_step.filter(|&s| s > 0) {
            if iteration.is_multiple_of(step) {
                self.lr /= 10.0;
            }
        }
        let Some(patience) = config.plateau_patience else {
            return;
        };
        self.window_sum += loss;
        self.window_len += 1;
        if self.window_len < config.plateau_window {
            return;
        }
        let mean = self.window_sum / self.window_len as f64;
        self.window_sum = 0.0;
        self.window_len = 0;
        match self.best_window {
            Some(best) if mean >= best * (1.0 - 1e-4) => {
                self.bad_windows += 1;
                if self.bad_windows >= patience {
                    self.lr /= 10.0;
                    self.bad_windows = 0;
                }
            }
            _ => {
                self.best_window = Some(mean);
                self.bad_windows = 0;
            }
        }
    }
}

/// Run state stored in a checkpoint besides the tensors.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointState {
    pub format: u32,
    /// Finished iterations.
    pub iteration: u64,
    pub schedule: Schedule,
    /// The data and augmentation streams are functions of (seed, sample position).
    pub rng_seed: u64,
    pub samples_drawn: u64,
    pub config: TrainConfig,
}

const CHECKPOINT_FORMAT: u32 = 1;

/// Writes model, momentum buffers and state to `path` atomically (temporary file + rename).
pub fn save_checkpoint(
    path: &Path,
    vs: &nn::VarStore,
    sgd: &Sgd,
    state: &CheckpointState,
) -> Result<()> {
    let vars = vs.variables();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    let mut named: Vec<(String, Tensor)> = names
        .iter()
        .map(|n| (format!("model/{n}"), vars[*n].shallow_clone()))
        .collect();
    for (n, b) in sgd.names.iter().zip(&sgd.buffers) {
        named.push((format!("momentum/{n}"), b.shallow_clone()));
    }
    let json = serde_json::to_vec(state)?;
    named.push(("state".to_string(), Tensor::from_slice(&json)));
    let tmp = path.with_extension(format!("tmp{}", std::process::id()));
    Tensor::save_multi(&named, &tmp)
        .with_context(|| format!("writing checkpoint {}", tmp.display()))?;
    fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    Ok(())
}

/// A checkpoint read back: state, model tensors and momentum buffers by variable name.
pub struct Checkpoint {
    pub state: CheckpointState,
    pub model: BTreeMap<String, Tensor>,
    pub momentum: BTreeMap<String, Tensor>,
}

/// Reads a checkpoint, with errors naming the file.
pub fn load_checkpoint(path: &Path) -> Result<Checkpoint> {
    ensure!(
        path.is_file(),
        "checkpoint {} does not exist",
        path.display()
    );
    let tensors = Tensor::load_multi(path).map_err(|e| {
        anyhow!(
            "checkpoint {} is unreadable or corrupt: {e}",
            path.display()
        )
    })?;
    let mut state = None;
    let mut model = BTreeMap::new();
    let mut momentum = BTreeMap::new();
    for (name, t) in tensors {
        if name == "state" {
            let bytes: Vec<u8> = Vec::try_from(&t)
                .map_err(|e| anyhow!("checkpoint {}: state tensor: {e}", path.display()))?;
            let s: CheckpointState = serde_json::from_slice(&bytes)
                .with_context(|| format!("checkpoint {}: invalid state record", path.display()))?;
            ensure!(
                s.format == CHECKPOINT_FORMAT,
                "checkpoint {}: format {} (expected {CHECKPOINT_FORMAT})",
                path.display(),
                s.format
            );
            state = Some(s);
        } else if let Some(n) = name.strip_prefix("model/") {
            model.insert(n.to_string(), t);
        } else if let Some(n) = name.strip_prefix("momentum/") {
            momentum.insert(n.to_string(), t);
        }
    }
    let state = state.ok_or_else(|| anyhow!("checkpoint {}: no state record", path.display()))?;
    Ok(Checkpoint {
        state,
        model,
        momentum,
    })
}

/// Copies checkpoint tensors into `vs`; with `partial`, variables absent from the checkpoint
/// (later stages in progressive training) keep their initialisation.
fn restore_model(
    vs: &nn::VarStore,
    model: &BTreeMap<String, Tensor>,
    partial: bool,
    file: &Path,
) -> Result<usize> {
    let mut copied = 0;
    let vars = vs.variables();
    let mut names: Vec<&String> = vars.keys().collect();
    names.sort();
    for name in names {
        let mut dst = vars[name].shallow_clone();
        match model.get(name) {
            Some(src) => {
                ensure!(
                    src.size() == dst.size(),
                    "checkpoint {}: {name} has shape {:?}, the network {:?}",
                    file.display(),
                    src.size(),
                    dst.size()
                );
                tch::no_grad(|| dst.copy_(src));
                copied += 1;
            }
            None if partial => {}
            None => bail!("checkpoint {}: no tensor for {name}", file.display()),
        }
    }
    Ok(copied)
}

/// Progressive training: copies the features and stages of a trained network with fewer stages
/// (same architecture and width) from checkpoint `file` into the variables `vs` of the network
/// `config` describes; the later stages keep their fresh initialisation. Returns the number of
/// tensors copied.
pub fn init_from(vs: &nn::VarStore, config: &TrainConfig, file: &Path) -> Result<usize> {
    let ck = load_checkpoint(file)?;
    let c = &ck.state.config;
    ensure!(
        c.arch == config.arch
            && (config.arch == Arch::Cpm || c.width == config.width)
            && c.stages < config.stages,
        "init_from {}: the checkpoint is a {:?} network with {} stages of width {}; a {:?} network \
         with {} stages of width {} can only start from the same architecture and width with \
         fewer stages",
        file.display(),
        c.arch,
        c.stages,
        c.width,
        config.arch,
        config.stages,
        config.width
    );
    let vars = vs.variables();
    if let Some(extra) = ck.model.keys().find(|n| !vars.contains_key(*n)) {
        bail!(
            "init_from {}: tensor {extra} has no counterpart in the {}-stage network",
            file.display(),
            config.stages
        );
    }
    restore_model(vs, &ck.model, true, file)
}

/// One metrics record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub iteration: u64,
    pub loss: f64,
    /// Per stage: (PAF, heatmap) loss.
    pub stages: Vec<(f64, f64)>,
    pub lr: f64,
    pub samples_per_s: f64,
    pub val_loss: Option<f64>,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct TrainSummary {
    pub iterations: u64,
    pub final_loss: f64,
    pub losses: Vec<f64>,
    pub checkpoint: PathBuf,
}

fn to_tensors(b: &Batch, config: &TrainConfig, device: Device) -> (Tensor, Tensor, Tensor) {
    let (w, h) = (config.input_width as i64, config.input_height as i64);
    let (mw, mh) = maps::output_size(config.input_width, config.input_height, 8);
    let n = b.size as i64;
    let x = Tensor::from_slice(&b.input)
        .view([n, 1, h, w])
        .to_device(device);
    let p = Tensor::from_slice(&b.pafs)
        .view([n, PAFS as i64, mh as i64, mw as i64])
        .to_device(device);
    let hm = Tensor::from_slice(&b.heatmaps)
        .view([n, HEATMAPS as i64, mh as i64, mw as i64])
        .to_device(device);
    (x, p, hm)
}

/// Trains as configured: from scratch, from a (T−1)-stage checkpoint (`init_from`), or resumed
/// from `out/checkpoint.ot` (`resume`). Writes `out/checkpoint.ot` and `out/metrics.jsonl`.
pub fn train(config: &TrainConfig) -> Result<TrainSummary> {
    config.validate()?;
    let device = config.device.device()?;
    fs::create_dir_all(&config.out)
        .with_context(|| format!("creating {}", config.out.display()))?;
    let index = Arc::new(Index::open_fold(&config.data, Fold::Train, true)?);
    let val_index = match config.val_every {
        0 => None,
        _ => Some(Arc::new(validation_index(config)?)),
    };
    let pipeline = Arc::new(Pipeline::open(&config.pipeline)?);
    pipeline.check_fold(Fold::Train)?;
    if val_index.is_some() {
        pipeline.check_fold(Fold::Val)?;
    }
    let vs = nn::VarStore::new(device);
    let mut net = Net::seeded(
        &vs.root(),
        config.arch,
        config.stages,
        config.width,
        config.seed,
    );
    if let (Some(file), Net::Cpm(cpm)) = (&config.vgg_weights, &mut net) {
        cpm.load_vgg(file)?;
    }
    let mut sgd = Sgd::new(&vs, config.lr, config.momentum, config.weight_decay);
    let ckpt_path = checkpoint_path(&config.out);
    let log_path = metrics_path(&config.out);
    let mut state = CheckpointState {
        format: CHECKPOINT_FORMAT,
        iteration: 0,
        schedule: Schedule {
            lr: config.lr,
            ..Default::default()
        },
        rng_seed: config.seed,
        samples_drawn: 0,
        config: config.clone(),
    };
    if config.resume {
        let ck = load_checkpoint(&ckpt_path)?;
        let mut expected = ck.state.config.clone();
        expected.iterations = config.iterations;
        expected.resume = config.resume;
        expected.checkpoint_every = config.checkpoint_every;
        ensure!(
            &expected == config,
            "checkpoint {} was written with a different config (only iterations and \
             checkpoint_every may change on --resume)",
            ckpt_path.display()
        );
        restore_model(&vs, &ck.model, false, &ckpt_path)?;
        for (n, b) in sgd.names.iter().zip(&mut sgd.buffers) {
            let src = ck.momentum.get(n).ok_or_else(|| {
                anyhow!("checkpoint {}: no momentum for {n}", ckpt_path.display())
            })?;
            tch::no_grad(|| b.copy_(src));
        }
        state.iteration = ck.state.iteration;
        state.schedule = ck.state.schedule;
        state.samples_drawn = ck.state.samples_drawn;
        // Keep the log consistent with the checkpoint.
        if let Ok(text) = fs::read_to_string(&log_path) {
            let kept: String = text
                .lines()
                .filter(|l| {
                    serde_json::from_str::<Metrics>(l).is_ok_and(|m| m.iteration <= state.iteration)
                })
                .map(|l| format!("{l}\n"))
                .collect();
            shard::write_atomic(&log_path, kept.as_bytes())?;
        }
    } else {
        if let Some(file) = &config.init_from {
            init_from(&vs, config, file)?;
        }
        shard::write_atomic(&log_path, b"")?;
    }
    sgd.lr = state.schedule.lr;
    let mut log = fs::OpenOptions::new()
        .append(true)
        .open(&log_path)
        .with_context(|| format!("opening {}", log_path.display()))?;

    let mut loader = Loader::new(
        index,
        pipeline.clone(),
        config,
        Mode::Train,
        state.iteration,
    );
    let mut losses = Vec::new();
    while state.iteration < config.iterations {
        let t0 = Instant::now();
        let batch = loader.next_batch()?;
        let (x, pafs, heat) = to_tensors(&batch, config, device);
        loader.recycle(batch);
        let outputs = net.forward(&x, true);
        let per_stage = stage_losses(&outputs, &pafs, &heat);
        let total = per_stage
            .iter()
            .map(|(a, b)| a + b)
            .reduce(|a, b| a + b)
            .expect("at least one stage");
        sgd.zero_grad();
        total.backward();
        sgd.step();
        let loss = total.double_value(&[]);
        ensure!(
            loss.is_finite(),
            "training diverged at iteration {}: loss {loss} (lower lr)",
            state.iteration + 1
        );
        let stages: Vec<(f64, f64)> = per_stage
            .iter()
            .map(|(a, b)| (a.double_value(&[]), b.double_value(&[])))
            .collect();
        let lr_used = sgd.lr;
        state.iteration += 1;
        state.samples_drawn += config.batch as u64;
        state.schedule.update(config, state.iteration, loss);
        sgd.lr = state.schedule.lr;
        let val_loss =
            match &val_index {
                Some(vi) if state.iteration.is_multiple_of(config.val_every) => Some(
                    validation_loss(&net, vi.clone(), pipeline.clone(), config, device)?,
                ),
                _ => None,
            };
        let m = Metrics {
            iteration: state.iteration,
            loss,
            stages,
            lr: lr_used,
            samples_per_s: config.batch as f64 / t0.elapsed().as_secs_f64(),
            val_loss,
        };
        writeln!(log, "{}", serde_json::to_string(&m)?)
            .with_context(|| format!("writing {}", log_path.display()))?;
        losses.push(loss);
        if state.iteration.is_multiple_of(config.checkpoint_every)
            || state.iteration == config.iterations
        {
            save_checkpoint(&ckpt_path, &vs, &sgd, &state)?;
            let text = fs::read_to_string(&log_path)
                .with_context(|| format!("reading {}", log_path.display()))?;
            let all: Vec<f64> = text
                .lines()
                .filter_map(|l| serde_json::from_str::<Metrics>(l).ok())
                .map(|m| m.loss)
                .collect();
            plot_losses(&plot_path(&config.out), &all)?;
        }
    }
    Ok(TrainSummary {
        iterations: state.iteration,
        final_loss: losses.last().copied().unwrap_or(f64::NAN),
        losses,
        checkpoint: ckpt_path,
    })
}

/// The validation samples of a run: `val_data` (its `val` fold and unlabelled samples), else
/// the `val` fold of `data`.
pub fn validation_index(config: &TrainConfig) -> Result<Index> {
    match &config.val_data {
        Some(dir) => Index::open_fold(dir, Fold::Val, true),
        None => Index::open_fold(&config.data, Fold::Val, false).with_context(|| {
            format!(
                "val_every = {} needs validation data: set val_data or train on a dataset \
                 rendered with folds",
                config.val_every
            )
        }),
    }
}

/// Mean total loss over the first `val_batches` batches of the validation samples (in order,
/// composited and noised deterministically, unaugmented), with batch norm in inference mode.
pub fn validation_loss(
    net: &Net,
    index: Arc<Index>,
    pipeline: Arc<Pipeline>,
    config: &TrainConfig,
    device: Device,
) -> Result<f64> {
    let mut loader = Loader::new(index, pipeline, config, Mode::Eval, 0);
    let mut sum = 0.0;
    for _ in 0..config.val_batches.max(1) {
        let b = loader.next_batch()?;
        let (x, p, h) = to_tensors(&b, config, device);
        loader.recycle(b);
        let l = tch::no_grad(|| {
            stage_losses(&net.forward(&x, false), &p, &h)
                .iter()
                .map(|(a, b)| a.double_value(&[]) + b.double_value(&[]))
                .sum::<f64>()
        });
        sum += l;
    }
    Ok(sum / config.val_batches.max(1) as f64)
}

/// Layers and exact parameter counts of a network (`dihgen model summary`).
pub fn model_summary(arch: Arch, stages: usize, width: i64) -> String {
    crate::net::summary(arch, stages, width)
}

/// Training and loader throughput (`dihgen bench train`).
#[derive(Debug, Clone)]
pub struct BenchReport {
    pub device: String,
    pub seconds_per_iteration: f64,
    pub iterations_per_s: f64,
    /// Loader samples/s on its own (None without a dataset).
    pub loader_samples_per_s: Option<f64>,
}

/// Times `iterations` training iterations (after one warm-up) of a network on random inputs of
/// `config`'s size and batch, and the loader alone on `config.data` when it exists.
pub fn bench_train(
    config: &TrainConfig,
    iterations: u64,
    with_loader: bool,
) -> Result<BenchReport> {
    config.validate()?;
    let device = config.device.device()?;
    let vs = nn::VarStore::new(device);
    let net = Net::seeded(
        &vs.root(),
        config.arch,
        config.stages,
        config.width,
        config.seed,
    );
    let mut sgd = Sgd::new(&vs, config.lr, config.momentum, config.weight_decay);
    let (w, h) = (config.input_width as i64, config.input_height as i64);
    let (mw, mh) = maps::output_size(config.input_width, config.input_height, 8);
    let n = config.batch as i64;
    let x = crate::net::with_torch_rng(|| Tensor::rand([n, 1, h, w], (Kind::Float, device))) - 0.5;
    let p = Tensor::zeros(
        [n, PAFS as i64, mh as i64, mw as i64],
        (Kind::Float, device),
    );
    let hm = Tensor::zeros(
        [n, HEATMAPS as i64, mh as i64, mw as i64],
        (Kind::Float, device),
    );
    let mut step = || {
        let total = stage_losses(&net.forward(&x, true), &p, &hm)
            .iter()
            .map(|(a, b)| a + b)
            .reduce(|a, b| a + b)
            .expect("at least one stage");
        sgd.zero_grad();
        total.backward();
        sgd.step();
        total.double_value(&[])
    };
    step();
    let t0 = Instant::now();
    for _ in 0..iterations.max(1) {
        step();
    }
    let spi = t0.elapsed().as_secs_f64() / iterations.max(1) as f64;
    let loader_samples_per_s = if with_loader {
        Some(bench_loader(config, 5)?.samples_per_s)
    } else {
        None
    };
    Ok(BenchReport {
        device: format!("{device:?}"),
        seconds_per_iteration: spi,
        iterations_per_s: 1.0 / spi,
        loader_samples_per_s,
    })
}

/// Data-loader throughput and where its time goes (`dihgen bench loader`).
#[derive(Debug, Clone, PartialEq)]
pub struct LoaderBench {
    /// Samples/s of the multithreaded loader (`loader_threads` threads), batches in order.
    pub samples_per_s: f64,
    pub threads: usize,
    /// Fraction of the timed samples composited over a background.
    pub composited: f64,
    /// Stage times of the same number of samples on one thread (seconds, summed).
    pub stages: StageTimes,
}

/// Times `batches` batches of the training loader on `config.data` through `config.pipeline`
/// (after one warm-up batch), and the same batches' stages on a single thread.
pub fn bench_loader(config: &TrainConfig, batches: u64) -> Result<LoaderBench> {
    config.validate()?;
    let index = Arc::new(Index::open_fold(&config.data, Fold::Train, true)?);
    let pipeline = Arc::new(Pipeline::open(&config.pipeline)?);
    pipeline.check_fold(Fold::Train)?;
    let batches = batches.max(1);
    let prep = Prep::new(config, pipeline.clone(), Mode::Train);
    let (mut ws, mut order, mut stages) = (
        LoaderWork::new(),
        (u64::MAX, Vec::new()),
        StageTimes::default(),
    );
    let mut spare = make_batch(&index, &prep, &mut ws, 0, &mut order, &mut stages, None)?;
    stages = StageTimes::default();
    for i in 1..=batches {
        spare = make_batch(
            &index,
            &prep,
            &mut ws,
            i,
            &mut order,
            &mut stages,
            Some(spare),
        )?;
    }
    let mut loader = Loader::new(index, pipeline, config, Mode::Train, 0);
    loader.next_batch()?;
    let (t0, mut composited, mut total) = (Instant::now(), 0usize, 0usize);
    for _ in 0..batches {
        let b = loader.next_batch()?;
        composited += b.backgrounds.iter().filter(|b| b.is_some()).count();
        total += b.size;
        loader.recycle(b);
    }
    Ok(LoaderBench {
        samples_per_s: total as f64 / t0.elapsed().as_secs_f64(),
        threads: config.loader_threads,
        composited: composited as f64 / total as f64,
        stages,
    })
}

/// Loads a trained network from a checkpoint (for evaluation and inference).
pub fn load_net(path: &Path, device: Device) -> Result<(nn::VarStore, Net, CheckpointState)> {
    let ck = load_checkpoint(path)?;
    let c = &ck.state.config;
    let vs = nn::VarStore::new(device);
    let net = Net::new(&vs.root(), c.arch, c.stages, c.width);
    restore_model(&vs, &ck.model, false, path)?;
    Ok((vs, net, ck.state))
}

/// Draws the training loss (log scale) against the iteration as a PNG: a quick look at a run.
pub fn plot_losses(path: &Path, losses: &[f64]) -> Result<()> {
    let (w, h, margin) = (640u32, 320u32, 20u32);
    let mut img = image::RgbImage::from_pixel(w, h, image::Rgb([255, 255, 255]));
    let logs: Vec<f64> = losses
        .iter()
        .filter(|l| l.is_finite() && **l > 0.0)
        .map(|l| l.log10())
        .collect();
    if logs.len() >= 2 {
        let lo = logs.iter().copied().fold(f64::INFINITY, f64::min);
        let hi = logs.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let span = (hi - lo).max(1e-9);
        let (pw, ph) = ((w - 2 * margin) as f64, (h - 2 * margin) as f64);
        let at = |i: usize, v: f64| {
            let x = margin as f64 + pw * i as f64 / (logs.len() - 1) as f64;
            let y = margin as f64 + ph * (hi - v) / span;
            (x, y)
        };
        for i in 1..logs.len() {
            let (x0, y0) = at(i - 1, logs[i - 1]);
            let (x1, y1) = at(i, logs[i]);
            let steps = ((x1 - x0).abs().max((y1 - y0).abs()).ceil() as usize).max(1);
            for s in 0..=steps {
                let t = s as f64 / steps as f64;
                let (x, y) = (x0 + (x1 - x0) * t, y0 + (y1 - y0) * t);
                img.put_pixel(
                    x.round() as u32,
                    y.round() as u32,
                    image::Rgb([200, 30, 30]),
                );
            }
        }
    }
    for x in margin..w - margin {
        img.put_pixel(x, h - margin, image::Rgb([0, 0, 0]));
    }
    for y in margin..=h - margin {
        img.put_pixel(margin, y, image::Rgb([0, 0, 0]));
    }
    let mut png = Vec::new();
    img.write_to(&mut std::io::Cursor::new(&mut png), image::ImageFormat::Png)
        .with_context(|| format!("encoding {}", path.display()))?;
    shard::write_atomic(path, &png)
}

/// File of the loss-curve plot in an output folder.
pub fn plot_path(out: &Path) -> PathBuf {
    out.join("loss.png")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn training_input_matches_the_inference_preprocessing() {
        // A 512×424 millimeter image with a ramp and holes, resized to 444×368 both ways.
        let (w0, h0) = (512u32, 424u32);
        let mm: Vec<u16> = (0..w0 * h0)
            .map(|i| if i % 7 == 0 { 0 } else { (i % 9000) as u16 })
            .collect();
        let plane = shard::Plane {
            width: w0,
            height: h0,
            data: mm.clone(),
        };
        let meters: Vec<f32> = mm.iter().map(|&v| v as f32 * 1e-3).collect();
        let (mut a, mut b) = (vec![0.0; 444 * 368], vec![0.0; 444 * 368]);
        depth_input(&plane, 444, 368, 8.0, 0.0, &mut a, |_| false);
        sample_input(&meters, w0, h0, 444, 368, 8.0, &mut b);
        for (i, (x, y)) in a.iter().zip(&b).enumerate() {
            assert!((x - y).abs() < 1e-6, "pixel {i}: {x} vs {y}");
        }
        assert!(b.iter().all(|v| (-0.5..=0.5).contains(v)));
        assert!(b.contains(&0.5) && b.contains(&-0.5));
    }
}
