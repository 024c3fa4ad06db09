//! `dihgen infer` and `dihgen eval --model/--compare`: poses from depth frames with a trained
//! model, and the paper's evaluation of models on a labelled dataset. The network runs behind the
//! [`Engine`] trait (`dihgen_train::engine::TorchEngine` runs libtorch checkpoints); everything
//! around it, from reading frames to writing reports, is here.
//!
//! Inputs are dihgen dataset folders (with `manifest.json`), 16-bit millimeter depth PNG files
//! (0 = no data), float32 meter depth EXR files (one channel, as `render --depth-exr` and the
//! background folders write them; converted to millimeters with `dihgen_format::codec::depth_m_to_mm`), or
//! folders of such files (their `*.png` and `*.exr` files, sorted by name). Each frame is
//! optionally inpainted (`--inpaint`: `inpaint::inpaint_depth_mm`, 0 and 65535 missing, radius 3),
//! preprocessed exactly as in training (`dihgen_data::loader::depth_input`: resized to the network input, depth
//! clipped and scaled), run through the engine (`batch` frames at a
//! time), and the last stage's maps are associated into people (`associate::Associator`).
//!
//! Sizes: all frames of one run must have the same size, and its aspect ratio must be within 5 %
//! of the network input's ([`Engine::input`]);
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

use dihgen_data::inpaint::{self, InpaintOptions};
use dihgen_data::loader::depth_input;
use dihgen_data::maps;
use dihgen_format::codec::Plane;
use dihgen_format::manifest::Dataset;
use dihgen_format::shard;
use dihgen_types::fold::Fold;
use dihgen_types::sample::SampleMeta;

use crate::associate::{AssociationConfig, Associator, Maps};
use crate::fps::{self, FpsConfig, FpsReport};
use crate::metrics::{self, EvalConfig, Report};
use crate::predictions::{self, PredictedPerson, Predictions};
use crate::report::{self, ResultsTable, TableRow};

/// Network stride (input pixels per map cell).
pub(crate) const STRIDE: u32 = 8;

/// Largest relative difference between the aspect ratios of the images and the network input.
pub(crate) const MAX_ASPECT_MISMATCH: f64 = 0.05;

/// The network input an engine expects.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct InputSpec {
    pub width: u32,
    pub height: u32,
    /// Depth clip (meters): [0, max_depth_m] maps linearly to [−0.5, 0.5].
    pub max_depth_m: f32,
}

/// The last stage's maps of a batch on the host, channel-major per image: `parts` holds
/// `n × 17 × height × width` values, `pafs` `n × 32 × height × width`.
#[derive(Debug, Clone, PartialEq)]
pub struct StageMaps {
    pub parts: Vec<f32>,
    pub pafs: Vec<f32>,
    pub width: usize,
    pub height: usize,
}

/// What the results table says about a model.
#[derive(Debug, Clone, PartialEq)]
pub struct ModelInfo {
    /// "RPM-2S", "CPM-1S", ...
    pub architecture: String,
    pub stages: usize,
    /// RPM's width (None for CPM).
    pub width: Option<i64>,
    /// How the network was initialised before training (see `report::TableRow`).
    pub initialisation: String,
    /// Trainable parameters.
    pub parameters: i64,
}

/// A loaded pose network: what runs the forward pass.
pub trait Engine {
    /// The model file, for messages.
    fn path(&self) -> &Path;
    /// The network input (the training config's size and depth clip).
    fn input(&self) -> InputSpec;
    /// The last stage's maps of `n` stacked inputs of [`Engine::input`]'s size.
    fn forward(&self, input: &[f32], n: usize) -> Result<StageMaps>;
    /// Where the network runs, for summaries ("CPU: ...", "CUDA 0: ...").
    fn device(&self) -> String;
    /// The paper's FPS protocol on this network.
    fn time_forward(&self, config: &FpsConfig) -> Result<FpsReport>;
    /// Architecture, initialisation and size for the results table.
    fn info(&self) -> ModelInfo;
}

/// How frames are turned into people around the engine: preprocessing, batching, association.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub association: AssociationConfig,
    /// Inpaint missing depth before the network.
    pub inpaint: bool,
    /// Frames per forward pass (≥ 1).
    pub batch: usize,
}

impl Default for RunOptions {
    fn default() -> Self {
        Self {
            association: AssociationConfig::default(),
            inpaint: false,
            batch: 1,
        }
    }
}

/// What `infer` reads and writes.
#[derive(Debug, Clone)]
pub struct InferOptions {
    /// Dataset folders, depth PNG/EXR files, or folders of them.
    pub inputs: Vec<PathBuf>,
    /// Output folder (created).
    pub out: PathBuf,
    /// Also write `<out>/images/<key>.json` per frame.
    pub per_image_json: bool,
    /// Also write `<out>/overlay/<key>.png` per frame.
    pub overlay: bool,
    pub run: RunOptions,
}

impl InferOptions {
    /// Options with the default association and per-image files, batch 1.
    pub fn new(inputs: Vec<PathBuf>, out: PathBuf) -> Self {
        Self {
            inputs,
            out,
            per_image_json: true,
            overlay: false,
            run: RunOptions::default(),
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
    engine: &'e dyn Engine,
    associator: Associator,
    inpaint: bool,
    batch: usize,
    pending: Vec<Prepared>,
    first: Option<(u32, u32, String)>,
    keys: BTreeMap<String, String>,
    stats: RunStats,
}

impl<'e> Runner<'e> {
    fn new(engine: &'e dyn Engine, options: &RunOptions) -> Result<Self> {
        ensure!(options.batch >= 1, "batch must be at least 1");
        Ok(Self {
            engine,
            associator: Associator::new(options.association.clone()),
            inpaint: options.inpaint,
            batch: options.batch,
            pending: Vec::new(),
            first: None,
            keys: BTreeMap::new(),
            stats: RunStats::default(),
        })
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
                let c = self.engine.input();
                let (iw, ih) = (c.width, c.height);
                let ratio = (w as f64 / h as f64) / (iw as f64 / ih as f64);
                if (ratio - 1.0).abs() > MAX_ASPECT_MISMATCH {
                    bail!(
                        "{}: image is {w}×{h} (aspect {:.3}) but the network input of {} is \
                         {iw}×{ih} (aspect {:.3}); resizing would distort people by more than \
                         {:.0} %",
                        frame.source,
                        w as f64 / h as f64,
                        self.engine.path().display(),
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
        let c = self.engine.input();
        let (iw, ih) = (c.width, c.height);
        if self.inpaint {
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
        depth_input(&frame.depth, iw, ih, c.max_depth_m, 0.0, &mut input, |_| {
            false
        });
        self.pending.push(Prepared {
            frame,
            input,
            pre_s: decode_s + t0.elapsed().as_secs_f64(),
        });
        if self.pending.len() >= self.batch {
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
        let c = self.engine.input();
        let (iw, ih) = (c.width, c.height);
        let t1 = Instant::now();
        let input: Vec<f32> = batch.iter().flat_map(|p| p.input.iter().copied()).collect();
        let StageMaps {
            parts: heat,
            pafs: paf,
            width: mw,
            height: mh,
        } = self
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
        let m = dihgen_format::codec::decode_depth_exr(&bytes)
            .with_context(|| format!("{}: not a float32 meter depth EXR", path.display()))?;
        Plane {
            width: m.width,
            height: m.height,
            data: dihgen_format::codec::depth_image_m_to_mm(&m.data),
        }
    } else {
        dihgen_format::codec::decode_depth_png(&bytes)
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
pub(crate) fn to_image(v: f32, input: u32, original: u32) -> f32 {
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
            let png = crate::overlay::overlay_png(&frame.depth, &people)
                .with_context(|| format!("{}: overlay", frame.source))?;
            dihgen_format::atomic::write_atomic(&path, &png)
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
        dihgen_format::atomic::write_atomic(&coco_path, &coco)
            .with_context(|| format!("writing {}", coco_path.display()))?;
        Ok((path, coco_path))
    }
}

fn summary(stats: &mut RunStats, engine: &dyn Engine, files: (PathBuf, PathBuf)) -> InferSummary {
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
        device: engine.device(),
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

/// Runs the engine on every input frame and writes the outputs (see the module doc).
pub fn infer(engine: &dyn Engine, options: &InferOptions) -> Result<InferSummary> {
    let sources = sources(&options.inputs)?;
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    let mut collector = Collector::new(
        options.per_image_json.then(|| options.out.join("images")),
        options.overlay.then(|| options.out.join("overlay")),
    )?;
    let mut sink = |f: &Frame, p: Vec<PredictedPerson>| collector.add(f, p);
    let mut runner = Runner::new(engine, &options.run)?;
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
    Ok(summary(&mut stats, engine, files))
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
    pub run: RunOptions,
    pub fps: FpsConfig,
    pub eval: EvalConfig,
}

/// The samples `eval --model` scores: those of the test fold (`meta.fold == "test"`), and those
/// without a fold (datasets rendered without folds are evaluated whole).
pub(crate) fn is_evaluated(meta: &SampleMeta) -> bool {
    meta.fold.is_none_or(|f| f == Fold::Test)
}

/// Evaluates one model on `options.data` (see `is_evaluated`) with the paper's protocol,
/// writing into `out`: predictions.json, results_coco.json (ids of `dihgen export coco`), the
/// report files of `metrics::Report::write`, and `fps.json`; returns the report and the
/// model's row of the results table.
pub(crate) fn eval_model(
    engine: &dyn Engine,
    options: &EvalModelOptions,
    out: &Path,
) -> Result<(Report, TableRow)> {
    let model = engine.path();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let dir = &options.data;
    let dataset = Dataset::open(dir)?;
    let mut collector = Collector::new(None, None)?;
    let mut metas = Vec::new();
    let mut sink = |f: &Frame, p: Vec<PredictedPerson>| collector.add(f, p);
    let mut runner = Runner::new(engine, &options.run)?;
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
    let run = summary(&mut stats, engine, files);
    let report = metrics::evaluate(&metas, &collector.predictions, &options.eval)
        .with_context(|| format!("evaluating {} on {}", model.display(), dir.display()))?;
    report.write(out)?;
    let timing = engine
        .time_forward(&options.fps)
        .with_context(|| format!("timing {}", model.display()))?;
    let fps_path = out.join("fps.json");
    let json = serde_json::json!({ "forward": &timing, "run": &run });
    dihgen_format::atomic::write_atomic(&fps_path, serde_json::to_string_pretty(&json)?.as_bytes())
        .with_context(|| format!("writing {}", fps_path.display()))?;
    let info = engine.info();
    let row = TableRow {
        model: report::model_label(model),
        checkpoint: model.display().to_string(),
        architecture: info.architecture,
        stages: info.stages,
        width: info.width,
        initialisation: info.initialisation,
        parameters: info.parameters,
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

/// `dihgen eval --model A [--compare B C ...]`: evaluates each model (loaded by `load`) into its
/// own folder of `out` (`out` itself for a single model, else `out/<label>`, with `-2`, `-3`,
/// ... for repeated labels) and writes the results table (`table.md`, `table.json`) into `out`.
pub fn eval_models(
    models: &[PathBuf],
    load: &mut dyn FnMut(&Path) -> Result<Box<dyn Engine>>,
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
        let engine = load(model)?;
        rows.push(eval_model(engine.as_ref(), options, &dir)?.1);
    }
    let table = ResultsTable {
        dataset: options.data.display().to_string(),
        protocol: options.fps.protocol(),
        rows,
    };
    table.write(out)?;
    Ok(table)
}
