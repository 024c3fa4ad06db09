//! `dihgen infer` and `dihgen eval --model/--compare`: poses from depth frames with a trained
//! checkpoint, and the paper's evaluation of checkpoints on a labelled dataset.
//!
//! Inputs are dihgen dataset folders (with `manifest.json`), 16-bit millimeter depth PNG files
//! (0 = no data), float32 meter depth EXR files (one channel, as `render --depth-exr` and the
//! background folders write them; converted to millimeters with `shard::depth_m_to_mm`), or
//! folders of such files (their `*.png` and `*.exr` files, sorted by name). Each frame is
//! optionally inpainted (`--inpaint`: `inpaint::inpaint_depth_mm`, 0 and 65535 missing, radius 3),
//! preprocessed exactly as in training (`train::depth_input`: resized to the network input, depth
//! clipped and scaled), run through the network (eval mode, no gradients, `batch` frames at a
//! time), and the last stage's maps are associated into people (`associate::Associator`).
//!
//! Sizes: all frames of one run must have the same size, and its aspect ratio must be within 5 %
//! of the network input's (`input_width / input_height` of the checkpoint's training config);
//! otherwise the run stops with an error naming the file and both sizes, since resizing would
//! distort the people.
//!
//! Coordinates: the maps of an input `W × H` are `⌊W/8⌋ × ⌊H/8⌋`, map cell `c` being centred on
//! input pixel `8c + 3.5` (the training ground truth's convention). Association therefore runs on
//! the maps' exact footprint `8⌊W/8⌋ × 8⌊H/8⌋` in input pixels, and each keypoint is mapped back
//! to the original image by the pixel-centre scaling `u = (x + 0.5) · W₀ / W − 0.5` (likewise for
//! y), clamped to the image.
//!
//! Output of `infer`: `<out>/predictions.json` (the `predictions` format, keyed by sample key for
//! datasets and by file stem for image files; what `dihgen eval --predictions` reads),
//! `<out>/results_coco.json` (`predictions::coco_results`; image ids count from 1 in input
//! order, a dataset's samples in dataset order, so that for one dataset input they are
//! `dihgen export coco`'s ids), optionally `<out>/images/<key>.json` with one image each and
//! `<out>/overlay/<key>.png` (`overlay`).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, ensure, Context, Result};
use serde::Serialize;
use tch::{nn, Device, Kind, Tensor};

use dihgen_eval::associate::{AssociationConfig, Associator, Maps};
use crate::fps::{self, FpsConfig};
use dihgen_data::inpaint::{self, InpaintOptions};
use dihgen_data::maps;
use dihgen_eval::metrics::{self, EvalConfig, Report};
use crate::net::{self, Arch, Net};
use dihgen_eval::predictions::{self, PredictedPerson, Predictions};
use dihgen_eval::report::{self, ResultsTable, TableRow};
use dihgen_types::sample::SampleMeta;
use dihgen_format::shard::{self, Dataset, Plane};
use crate::train::{self, DeviceChoice, TrainConfig};

/// Network stride (input pixels per map cell).
const STRIDE: u32 = 8;

/// Largest relative difference between the aspect ratios of the images and the network input.
pub const MAX_ASPECT_MISMATCH: f64 = 0.05;

/// How frames are turned into people: device, checks, preprocessing, association.
#[derive(Debug, Clone)]
pub struct EngineOptions {
    pub device: DeviceChoice,
    /// The architecture the caller expects the checkpoint to hold (`--arch`), if any.
    pub expect_arch: Option<Arch>,
    pub association: AssociationConfig,
    /// Inpaint missing depth before the network.
    pub inpaint: bool,
    /// Frames per forward pass (≥ 1).
    pub batch: usize,
}

impl Default for EngineOptions {
    fn default() -> Self {
        Self {
            device: DeviceChoice::Auto,
            expect_arch: None,
            association: AssociationConfig::default(),
            inpaint: false,
            batch: 1,
        }
    }
}

/// What `infer` reads, runs and writes.
#[derive(Debug, Clone)]
pub struct InferOptions {
    /// Checkpoint written by `dihgen train`.
    pub model: PathBuf,
    /// Dataset folders, depth PNG/EXR files, or folders of them.
    pub inputs: Vec<PathBuf>,
    /// Output folder (created).
    pub out: PathBuf,
    pub device: DeviceChoice,
    pub association: AssociationConfig,
    /// Also write `<out>/images/<key>.json` per frame.
    pub per_image_json: bool,
    /// Also write `<out>/overlay/<key>.png` per frame.
    pub overlay: bool,
    pub inpaint: bool,
    pub batch: usize,
    pub expect_arch: Option<Arch>,
}

impl InferOptions {
    /// Options with the default device (auto), association and per-image files, batch 1.
    pub fn new(model: PathBuf, inputs: Vec<PathBuf>, out: PathBuf) -> Self {
        Self {
            model,
            inputs,
            out,
            device: DeviceChoice::Auto,
            association: AssociationConfig::default(),
            per_image_json: true,
            overlay: false,
            inpaint: false,
            batch: 1,
            expect_arch: None,
        }
    }

    fn engine(&self) -> EngineOptions {
        EngineOptions {
            device: self.device,
            expect_arch: self.expect_arch,
            association: self.association.clone(),
            inpaint: self.inpaint,
            batch: self.batch,
        }
    }
}

/// What a run did, with per-frame timings (milliseconds, means over frames).
#[derive(Debug, Clone, Serialize)]
pub struct InferSummary {
    pub frames: usize,
    pub people: usize,
    pub predictions: PathBuf,
    pub coco_results: PathBuf,
    pub device: String,
    /// Decoding and preprocessing (inpainting included).
    pub preprocess_ms: f64,
    /// Forward pass including the copy of the last stage's maps to the host (a batch's time is
    /// shared equally by its frames).
    pub forward_ms: f64,
    /// Map upsampling, peak finding and association.
    pub association_ms: f64,
    /// Median over frames of forward pass plus association (robust to the first frame's warm-up).
    pub median_ms_per_frame: f64,
    /// Median over frames of everything: decoding, preprocessing, forward, association.
    pub median_end_to_end_ms: f64,
    /// 1000 / `median_end_to_end_ms`: what a robot sees.
    pub end_to_end_fps: f64,
}

impl InferSummary {
    /// Mean milliseconds per frame of forward pass plus association.
    pub fn ms_per_frame(&self) -> f64 {
        self.forward_ms + self.association_ms
    }
}

/// One input frame: its key, where it came from, its COCO image id and depth in millimeters.
struct Frame {
    key: String,
    source: String,
    image_id: u64,
    depth: Plane<u16>,
}

/// A loaded network with its preprocessing settings and the association.
pub struct Engine {
    net: Net,
    _vs: nn::VarStore,
    state: train::CheckpointState,
    path: PathBuf,
    device: Device,
    parameters: i64,
    associator: Associator,
    inpaint: bool,
    batch: usize,
}

impl Engine {
    /// Loads a checkpoint. Errors name the file: unreadable or foreign files, tensors that do not
    /// fit the checkpoint's own recorded network (name and shapes), another architecture than
    /// `expect_arch`.
    pub fn load(path: &Path, options: &EngineOptions) -> Result<Self> {
        ensure!(options.batch >= 1, "batch must be at least 1");
        let device = options.device.device()?;
        let (vs, net, state) = train::load_net(path, device)
            .with_context(|| format!("{} is not a usable dihgen checkpoint", path.display()))?;
        let c = &state.config;
        if let Some(want) = options.expect_arch {
            if want != c.arch {
                bail!(
                    "checkpoint {} holds a {} network (its training config), not {:?} as asked \
                     (--arch {})",
                    path.display(),
                    report::architecture_name(arch_name(c.arch), c.stages),
                    want,
                    arch_name(want)
                );
            }
        }
        Ok(Self {
            parameters: net::parameter_count(&vs),
            net,
            _vs: vs,
            state,
            path: path.to_path_buf(),
            device,
            associator: Associator::new(options.association.clone()),
            inpaint: options.inpaint,
            batch: options.batch,
        })
    }

    /// The checkpoint's training config (architecture, input size, depth clip).
    pub fn config(&self) -> &TrainConfig {
        &self.state.config
    }

    /// Trainable parameters of the network.
    pub fn parameters(&self) -> i64 {
        self.parameters
    }

    pub fn net(&self) -> &Net {
        &self.net
    }

    pub fn device(&self) -> Device {
        self.device
    }

    /// How the network was initialised before training (see `report::TableRow`).
    pub fn initialisation(&self) -> String {
        let c = self.config();
        let name = |p: &Path| {
            p.file_name()
                .map_or_else(|| p.display().to_string(), |n| n.to_string_lossy().into())
        };
        let mut parts = Vec::new();
        if let (Arch::Cpm, Some(v)) = (c.arch, &c.vgg_weights) {
            parts.push(format!("VGG-19 weights ({})", name(v)));
        }
        if let Some(f) = &c.init_from {
            parts.push(format!("from {}", report::model_label(f)));
        }
        if parts.is_empty() {
            "scratch".into()
        } else {
            parts.join(", then ")
        }
    }

    /// Last-stage (part maps, PAFs) of `n` stacked inputs on the host, channel-major per image,
    /// and the map size.
    fn forward(&self, input: &[f32], n: usize) -> Result<(Vec<f32>, Vec<f32>, usize, usize)> {
        let c = self.config();
        let (w, h) = (c.input_width, c.input_height);
        let x = Tensor::from_slice(input)
            .view([n as i64, 1, h as i64, w as i64])
            .to_device(self.device);
        let (paf, heat) = tch::no_grad(|| self.net.forward(&x, false))
            .pop()
            .context("the network has no stages")?;
        let (mw, mh) = maps::output_size(w, h, STRIDE);
        let host = |t: Tensor, what: &str, channels: usize| -> Result<Vec<f32>> {
            let t = t.to_device(Device::Cpu).to_kind(Kind::Float).contiguous();
            let expect = n * channels * mw * mh;
            let v = Vec::<f32>::try_from(t.flatten(0, -1))
                .with_context(|| format!("reading the network's {what}"))?;
            if v.len() != expect {
                bail!(
                    "the network's {what} hold {} values, expected {expect} ({n} × {channels} × \
                     {mh} × {mw})",
                    v.len()
                );
            }
            Ok(v)
        };
        let heat = host(heat, "part maps", maps::HEATMAPS)?;
        let paf = host(paf, "affinity fields", maps::PAFS)?;
        Ok((heat, paf, mw, mh))
    }
}

fn arch_name(a: Arch) -> &'static str {
    match a {
        Arch::Rpm => "rpm",
        Arch::Cpm => "cpm",
    }
}

/// Timings and counts of a run.
#[derive(Default)]
struct RunStats {
    frames: usize,
    people: usize,
    pre_s: f64,
    fwd_s: f64,
    assoc_s: f64,
    /// Per frame: forward + association, and everything (ms).
    fa_ms: Vec<f64>,
    e2e_ms: Vec<f64>,
}

/// A frame preprocessed for the network.
struct Prepared {
    frame: Frame,
    input: Vec<f32>,
    pre_s: f64,
}

type Sink<'s> = dyn FnMut(&Frame, Vec<PredictedPerson>) -> Result<()> + 's;

/// Pushes frames through an engine in batches; checks sizes (see the module doc).
struct Runner<'e> {
    engine: &'e Engine,
    pending: Vec<Prepared>,
    first: Option<(u32, u32, String)>,
    keys: BTreeMap<String, String>,
    stats: RunStats,
}

impl<'e> Runner<'e> {
    fn new(engine: &'e Engine) -> Self {
        Self {
            engine,
            pending: Vec::new(),
            first: None,
            keys: BTreeMap::new(),
            stats: RunStats::default(),
        }
    }

    fn check_size(&mut self, frame: &Frame) -> Result<()> {
        let (w, h) = (frame.depth.width, frame.depth.height);
        match &self.first {
            Some((w0, h0, first)) => {
                if (w, h) != (*w0, *h0) {
                    bail!(
                        "{}: image is {w}×{h} but {first}, the run's first image, is {w0}×{h0}; \
                         all images of a run must have the same size",
                        frame.source
                    );
                }
            }
            None => {
                let c = self.engine.config();
                let (iw, ih) = (c.input_width, c.input_height);
                let ratio = (w as f64 / h as f64) / (iw as f64 / ih as f64);
                if (ratio - 1.0).abs() > MAX_ASPECT_MISMATCH {
                    bail!(
                        "{}: image is {w}×{h} (aspect {:.3}) but the network input of {} is \
                         {iw}×{ih} (aspect {:.3}); resizing would distort people by more than \
                         {:.0} %",
                        frame.source,
                        w as f64 / h as f64,
                        self.engine.path.display(),
                        iw as f64 / ih as f64,
                        100.0 * MAX_ASPECT_MISMATCH
                    );
                }
                self.first = Some((w, h, frame.source.clone()));
            }
        }
        Ok(())
    }

    /// Adds a frame that took `decode_s` seconds to read; runs a batch when one is full.
    fn push(&mut self, mut frame: Frame, decode_s: f64, sink: &mut Sink<'_>) -> Result<()> {
        let t0 = Instant::now();
        if let Some(prev) = self.keys.insert(frame.key.clone(), frame.source.clone()) {
            bail!(
                "{}: key {:?} is also the key of {prev}; keys must be unique",
                frame.source,
                frame.key
            );
        }
        self.check_size(&frame)?;
        let c = self.engine.config();
        let (iw, ih) = (c.input_width, c.input_height);
        if self.engine.inpaint {
            let d = &mut frame.depth;
            inpaint::inpaint_depth_mm(
                &mut d.data,
                d.width,
                d.height,
                &[0, u16::MAX],
                InpaintOptions::default(),
            )
            .with_context(|| format!("{}: inpainting", frame.source))?;
        }
        let mut input = vec![0f32; iw as usize * ih as usize];
        train::depth_input(&frame.depth, iw, ih, c.max_depth_m, 0.0, &mut input, |_| {
            false
        });
        self.pending.push(Prepared {
            frame,
            input,
            pre_s: decode_s + t0.elapsed().as_secs_f64(),
        });
        if self.pending.len() >= self.engine.batch {
            self.flush(sink)?;
        }
        Ok(())
    }

    fn flush(&mut self, sink: &mut Sink<'_>) -> Result<()> {
        if self.pending.is_empty() {
            return Ok(());
        }
        let batch = std::mem::take(&mut self.pending);
        let n = batch.len();
        let c = self.engine.config();
        let (iw, ih) = (c.input_width, c.input_height);
        let t1 = Instant::now();
        let input: Vec<f32> = batch.iter().flat_map(|p| p.input.iter().copied()).collect();
        let (heat, paf, mw, mh) = self
            .engine
            .forward(&input, n)
            .with_context(|| format!("{}: forward pass", batch[0].frame.source))?;
        let fwd_s = t1.elapsed().as_secs_f64() / n as f64;
        let (nh, np) = (maps::HEATMAPS * mw * mh, maps::PAFS * mw * mh);
        let (fw, fh) = (mw * STRIDE as usize, mh * STRIDE as usize);
        for (i, p) in batch.into_iter().enumerate() {
            let t2 = Instant::now();
            let m = Maps {
                width: mw,
                height: mh,
                parts: &heat[i * nh..(i + 1) * nh],
                pafs: &paf[i * np..(i + 1) * np],
            };
            let mut found = self
                .engine
                .associator
                .run(&m, fw, fh)
                .with_context(|| format!("{}: association", p.frame.source))?;
            let d = &p.frame.depth;
            for person in &mut found {
                for k in person.keypoints.iter_mut().flatten() {
                    k.x = to_image(k.x, iw, d.width);
                    k.y = to_image(k.y, ih, d.height);
                }
            }
            let assoc_s = t2.elapsed().as_secs_f64();
            let s = &mut self.stats;
            s.frames += 1;
            s.people += found.len();
            s.pre_s += p.pre_s;
            s.fwd_s += fwd_s;
            s.assoc_s += assoc_s;
            s.fa_ms.push(1e3 * (fwd_s + assoc_s));
            s.e2e_ms.push(1e3 * (p.pre_s + fwd_s + assoc_s));
            sink(&p.frame, found)?;
        }
        Ok(())
    }

    fn finish(mut self, sink: &mut Sink<'_>) -> Result<RunStats> {
        self.flush(sink)?;
        Ok(self.stats)
    }
}

/// Depth image files and dataset folders named by the inputs, in order.
enum Source {
    Dataset(PathBuf),
    Image(PathBuf),
}

fn is_image(p: &Path) -> bool {
    p.extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("png") || e.eq_ignore_ascii_case("exr"))
}

fn sources(inputs: &[PathBuf]) -> Result<Vec<Source>> {
    if inputs.is_empty() {
        bail!("no inputs given");
    }
    let mut out = Vec::new();
    for input in inputs {
        if input.is_dir() {
            if input.join("manifest.json").is_file() {
                out.push(Source::Dataset(input.clone()));
                continue;
            }
            let mut files: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("listing {}", input.display()))?
                .map(|e| e.map(|e| e.path()))
                .collect::<std::io::Result<_>>()
                .with_context(|| format!("listing {}", input.display()))?;
            files.retain(|p| p.is_file() && is_image(p));
            files.sort();
            if files.is_empty() {
                bail!(
                    "{} holds neither a dihgen dataset (manifest.json) nor PNG/EXR files",
                    input.display()
                );
            }
            out.extend(files.into_iter().map(Source::Image));
        } else if input.is_file() {
            out.push(Source::Image(input.clone()));
        } else {
            bail!("input {} does not exist", input.display());
        }
    }
    Ok(out)
}

fn read_image(path: &Path, image_id: u64) -> Result<Frame> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let exr = path
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("exr"));
    let depth = if exr {
        let m = shard::decode_depth_exr(&bytes)
            .with_context(|| format!("{}: not a float32 meter depth EXR", path.display()))?;
        Plane {
            width: m.width,
            height: m.height,
            data: shard::depth_image_m_to_mm(&m.data),
        }
    } else {
        shard::decode_depth_png(&bytes)
            .with_context(|| format!("{}: not a 16-bit millimeter depth PNG", path.display()))?
    };
    let key = path
        .file_stem()
        .and_then(|s| s.to_str())
        .with_context(|| format!("{}: file name is not valid UTF-8", path.display()))?
        .to_string();
    Ok(Frame {
        key,
        source: path.display().to_string(),
        image_id,
        depth,
    })
}

/// Maps a keypoint from the network input (`iw × ih`) to the original image (`w0 × h0`).
fn to_image(v: f32, input: u32, original: u32) -> f32 {
    ((v + 0.5) * original as f32 / input as f32 - 0.5).clamp(0.0, original as f32 - 1.0)
}

/// Collects a run's predictions and COCO entries, and writes the optional per-image files.
struct Collector {
    predictions: Predictions,
    coco: Vec<(u64, Vec<PredictedPerson>)>,
    images_dir: Option<PathBuf>,
    overlay_dir: Option<PathBuf>,
}

impl Collector {
    fn new(images_dir: Option<PathBuf>, overlay_dir: Option<PathBuf>) -> Result<Self> {
        for d in images_dir.iter().chain(&overlay_dir) {
            std::fs::create_dir_all(d).with_context(|| format!("creating {}", d.display()))?;
        }
        Ok(Self {
            predictions: Predictions::default(),
            coco: Vec::new(),
            images_dir,
            overlay_dir,
        })
    }

    fn add(&mut self, frame: &Frame, people: Vec<PredictedPerson>) -> Result<()> {
        if let Some(dir) = &self.images_dir {
            let mut one = Predictions::default();
            one.images.insert(frame.key.clone(), people.clone());
            one.write(&dir.join(format!("{}.json", frame.key)))?;
        }
        if let Some(dir) = &self.overlay_dir {
            let path = dir.join(format!("{}.png", frame.key));
            let png = dihgen_eval::overlay::overlay_png(&frame.depth, &people)
                .with_context(|| format!("{}: overlay", frame.source))?;
            shard::write_atomic(&path, &png)
                .with_context(|| format!("writing {}", path.display()))?;
        }
        self.coco.push((frame.image_id, people.clone()));
        self.predictions.images.insert(frame.key.clone(), people);
        Ok(())
    }

    /// Writes predictions.json and results_coco.json into `out`; returns their paths.
    fn write(&self, out: &Path) -> Result<(PathBuf, PathBuf)> {
        let path = out.join("predictions.json");
        self.predictions.write(&path)?;
        let coco_path = out.join("results_coco.json");
        let coco = predictions::coco_results(self.coco.iter().map(|(i, p)| (*i, &p[..])))?;
        shard::write_atomic(&coco_path, &coco)
            .with_context(|| format!("writing {}", coco_path.display()))?;
        Ok((path, coco_path))
    }
}

fn summary(stats: &mut RunStats, engine: &Engine, files: (PathBuf, PathBuf)) -> InferSummary {
    let frames = stats.frames;
    let per = |t: f64| {
        if frames == 0 {
            0.0
        } else {
            1e3 * t / frames as f64
        }
    };
    let e2e = if frames == 0 {
        0.0
    } else {
        fps::median(&mut stats.e2e_ms)
    };
    InferSummary {
        frames,
        people: stats.people,
        predictions: files.0,
        coco_results: files.1,
        device: fps::device_description(engine.device),
        preprocess_ms: per(stats.pre_s),
        forward_ms: per(stats.fwd_s),
        association_ms: per(stats.assoc_s),
        median_ms_per_frame: if frames == 0 {
            0.0
        } else {
            fps::median(&mut stats.fa_ms)
        },
        median_end_to_end_ms: e2e,
        end_to_end_fps: if e2e > 0.0 { 1e3 / e2e } else { 0.0 },
    }
}

/// Runs the model on every input frame and writes the outputs (see the module doc).
pub fn infer(options: &InferOptions) -> Result<InferSummary> {
    let engine = Engine::load(&options.model, &options.engine())?;
    let sources = sources(&options.inputs)?;
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    let mut collector = Collector::new(
        options.per_image_json.then(|| options.out.join("images")),
        options.overlay.then(|| options.out.join("overlay")),
    )?;
    let mut sink = |f: &Frame, p: Vec<PredictedPerson>| collector.add(f, p);
    let mut runner = Runner::new(&engine);
    let mut next_id = 1u64;
    for source in &sources {
        match source {
            Source::Image(path) => {
                let t0 = Instant::now();
                let frame = read_image(path, next_id)?;
                next_id += 1;
                runner.push(frame, t0.elapsed().as_secs_f64(), &mut sink)?;
            }
            Source::Dataset(dir) => {
                let dataset = Dataset::open(dir)?;
                let mut t0 = Instant::now();
                for record in dataset.samples() {
                    let r = record.with_context(|| format!("reading dataset {}", dir.display()))?;
                    let frame = dataset_frame(dir, r, next_id);
                    next_id += 1;
                    runner.push(frame, t0.elapsed().as_secs_f64(), &mut sink)?;
                    t0 = Instant::now();
                }
            }
        }
    }
    let mut stats = runner.finish(&mut sink)?;
    let files = collector.write(&options.out)?;
    Ok(summary(&mut stats, &engine, files))
}

fn dataset_frame(dir: &Path, r: shard::SampleRecord, image_id: u64) -> Frame {
    let (width, height) = r.size();
    Frame {
        source: format!("{} sample {}", dir.display(), r.key),
        key: r.key,
        image_id,
        depth: Plane {
            width,
            height,
            data: r.depth_mm,
        },
    }
}

/// What `eval --model` and `eval --compare` run.
#[derive(Debug, Clone)]
pub struct EvalModelOptions {
    /// Labelled dihgen dataset.
    pub data: PathBuf,
    pub engine: EngineOptions,
    pub fps: FpsConfig,
    pub eval: EvalConfig,
}

/// The samples `eval --model` scores: those of the test fold (`meta.fold == "test"`), and those
/// without a fold (datasets rendered without folds are evaluated whole).
pub fn is_evaluated(meta: &SampleMeta) -> bool {
    meta.fold.as_deref().is_none_or(|f| f == "test")
}

/// Evaluates one checkpoint on `options.data` (see `is_evaluated`) with the paper's protocol,
/// writing into `out`: predictions.json, results_coco.json (ids of `dihgen export coco`), the
/// report files of `metrics::Report::write`, and `fps.json`; returns the report and the
/// checkpoint's row of the results table.
pub fn eval_model(
    model: &Path,
    options: &EvalModelOptions,
    out: &Path,
) -> Result<(Report, TableRow)> {
    let engine = Engine::load(model, &options.engine)?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let dir = &options.data;
    let dataset = Dataset::open(dir)?;
    let mut collector = Collector::new(None, None)?;
    let mut metas = Vec::new();
    let mut sink = |f: &Frame, p: Vec<PredictedPerson>| collector.add(f, p);
    let mut runner = Runner::new(&engine);
    let mut t0 = Instant::now();
    for (i, record) in dataset.samples().enumerate() {
        let r = record.with_context(|| format!("reading dataset {}", dir.display()))?;
        if !is_evaluated(&r.meta) {
            t0 = Instant::now();
            continue;
        }
        metas.push(r.meta.clone());
        let frame = dataset_frame(dir, r, i as u64 + 1);
        runner.push(frame, t0.elapsed().as_secs_f64(), &mut sink)?;
        t0 = Instant::now();
    }
    ensure!(
        !metas.is_empty(),
        "dataset {} has no samples of the test fold to evaluate",
        dir.display()
    );
    let mut stats = runner.finish(&mut sink)?;
    let files = collector.write(out)?;
    let run = summary(&mut stats, &engine, files);
    let report = metrics::evaluate(&metas, &collector.predictions, &options.eval)
        .with_context(|| format!("evaluating {} on {}", model.display(), dir.display()))?;
    report.write(out)?;
    let timing = fps::forward_fps(engine.net(), engine.device(), &options.fps)
        .with_context(|| format!("timing {}", model.display()))?;
    let fps_path = out.join("fps.json");
    let json = serde_json::json!({ "forward": &timing, "run": &run });
    shard::write_atomic(&fps_path, serde_json::to_string_pretty(&json)?.as_bytes())
        .with_context(|| format!("writing {}", fps_path.display()))?;
    let c = engine.config();
    let row = TableRow {
        model: report::model_label(model),
        checkpoint: model.display().to_string(),
        architecture: report::architecture_name(arch_name(c.arch), c.stages),
        stages: c.stages,
        width: (c.arch == Arch::Rpm).then_some(c.width),
        initialisation: engine.initialisation(),
        parameters: engine.parameters(),
        fps: timing.fps,
        forward_median_ms: timing.median_ms,
        end_to_end_fps: run.end_to_end_fps,
        device: timing.device.clone(),
        images: report.images,
        complete: report.complete,
        upper: report.upper,
    };
    Ok((report, row))
}

/// `dihgen eval --model A [--compare B C ...]`: evaluates each checkpoint into its own folder of
/// `out` (`out` itself for a single model, else `out/<label>`, with `-2`, `-3`, ... for repeated
/// labels) and writes the results table (`table.md`, `table.json`) into `out`.
pub fn eval_models(
    models: &[PathBuf],
    options: &EvalModelOptions,
    out: &Path,
) -> Result<ResultsTable> {
    ensure!(!models.is_empty(), "no checkpoints to evaluate");
    let mut rows = Vec::new();
    let mut used = std::collections::BTreeSet::new();
    for model in models {
        let dir = if models.len() == 1 {
            out.to_path_buf()
        } else {
            let label = report::model_label(model);
            let mut name = label.clone();
            let mut n = 1;
            while !used.insert(name.clone()) {
                n += 1;
                name = format!("{label}-{n}");
            }
            out.join(name)
        };
        rows.push(eval_model(model, options, &dir)?.1);
    }
    let table = ResultsTable {
        dataset: options.data.display().to_string(),
        protocol: options.fps.protocol(),
        rows,
    };
    table.write(out)?;
    Ok(table)
}
