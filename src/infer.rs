//! `dihgen infer`: poses from depth frames with a trained checkpoint.
//!
//! Inputs are dihgen dataset folders (with `manifest.json`), 16-bit millimeter depth PNG files
//! (0 = no data), or folders of such PNGs (their `*.png` files, sorted by name). Each frame is
//! preprocessed exactly as in training (`train::depth_input`: resized to the network input, depth
//! clipped and scaled), run through the network (batch 1, eval mode, no gradients), and the last
//! stage's maps are associated into people (`associate::Associator`).
//!
//! Coordinates: the maps of an input `W × H` are `⌊W/8⌋ × ⌊H/8⌋`, map cell `c` being centred on
//! input pixel `8c + 3.5` (the training ground truth's convention). Association therefore runs on
//! the maps' exact footprint `8⌊W/8⌋ × 8⌊H/8⌋` in input pixels, and each keypoint is mapped back
//! to the original image by the pixel-centre scaling `u = (x + 0.5) · W₀ / W − 0.5` (likewise for
//! y), clamped to the image. Frames of different sizes are all resized to the network input.
//!
//! Output: `<out>/predictions.json` (the `predictions` format, keyed by sample key for datasets
//! and by file stem for PNGs; what `dihgen eval --predictions` reads) and, optionally,
//! `<out>/images/<key>.json` with the same layout holding one image.

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use serde::Serialize;
use tch::{Device, Kind, Tensor};

use crate::associate::{AssociationConfig, Associator, Maps};
use crate::maps;
use crate::net::Net;
use crate::predictions::{PredictedPerson, Predictions};
use crate::shard::{self, Dataset, Plane};
use crate::train::{self, DeviceChoice, TrainConfig};

/// Network stride (input pixels per map cell).
const STRIDE: u32 = 8;

/// What `infer` reads, runs and writes.
#[derive(Debug, Clone)]
pub struct InferOptions {
    /// Checkpoint written by `dihgen train`.
    pub model: PathBuf,
    /// Dataset folders, depth PNG files, or folders of depth PNGs.
    pub inputs: Vec<PathBuf>,
    /// Output folder (created).
    pub out: PathBuf,
    pub device: DeviceChoice,
    pub association: AssociationConfig,
    /// Also write `<out>/images/<key>.json` per frame.
    pub per_image_json: bool,
}

impl InferOptions {
    /// Options with the default device (auto), association and per-image files.
    pub fn new(model: PathBuf, inputs: Vec<PathBuf>, out: PathBuf) -> Self {
        Self {
            model,
            inputs,
            out,
            device: DeviceChoice::Auto,
            association: AssociationConfig::default(),
            per_image_json: true,
        }
    }
}

/// What a run did, with per-frame timings (milliseconds, means over frames).
#[derive(Debug, Clone, Serialize)]
pub struct InferSummary {
    pub frames: usize,
    pub people: usize,
    pub predictions: PathBuf,
    pub device: String,
    /// Decoding and preprocessing.
    pub preprocess_ms: f64,
    /// Forward pass including the copy of the last stage's maps to the host.
    pub forward_ms: f64,
    /// Peak finding and association.
    pub association_ms: f64,
    /// Median over frames of forward pass plus association (robust to the first frame's warm-up).
    pub median_ms_per_frame: f64,
}

impl InferSummary {
    /// Mean milliseconds per frame of forward pass plus association.
    pub fn ms_per_frame(&self) -> f64 {
        self.forward_ms + self.association_ms
    }
}

/// One input frame: its key and depth in millimeters.
struct Frame {
    key: String,
    source: String,
    depth: Plane<u16>,
}

/// A loaded network with its preprocessing settings.
struct Model {
    net: Net,
    config: TrainConfig,
    device: Device,
}

impl Model {
    fn load(path: &Path, device: Device) -> Result<Self> {
        let (_vs, net, state) = train::load_net(path, device)
            .with_context(|| format!("{} is not a usable dihgen checkpoint", path.display()))?;
        Ok(Self {
            net,
            config: state.config,
            device,
        })
    }

    /// Last-stage (part maps, PAFs) on the host, channel-major, and the map size.
    fn forward(&self, input: &[f32]) -> Result<(Vec<f32>, Vec<f32>, usize, usize)> {
        let (w, h) = (self.config.input_width, self.config.input_height);
        let x = Tensor::from_slice(input)
            .view([1, 1, h as i64, w as i64])
            .to_device(self.device);
        let (paf, heat) = tch::no_grad(|| self.net.forward(&x, false))
            .pop()
            .context("the network has no stages")?;
        let (mw, mh) = maps::output_size(w, h, STRIDE);
        let host = |t: Tensor, what: &str| -> Result<Vec<f32>> {
            let t = t.to_device(Device::Cpu).to_kind(Kind::Float).contiguous();
            let n = t.numel();
            let v = Vec::<f32>::try_from(t.flatten(0, -1))
                .with_context(|| format!("reading the network's {what}"))?;
            if v.len() != n {
                bail!("the network's {what} hold {} values, expected {n}", v.len());
            }
            Ok(v)
        };
        let heat = host(heat, "part maps")?;
        let paf = host(paf, "affinity fields")?;
        Ok((heat, paf, mw, mh))
    }
}

/// Depth PNG files and dataset folders named by the inputs, in order.
enum Source {
    Dataset(PathBuf),
    Png(PathBuf),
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
            let mut pngs: Vec<PathBuf> = std::fs::read_dir(input)
                .with_context(|| format!("listing {}", input.display()))?
                .map(|e| e.map(|e| e.path()))
                .collect::<std::io::Result<_>>()
                .with_context(|| format!("listing {}", input.display()))?;
            pngs.retain(|p| {
                p.is_file() && p.extension().is_some_and(|e| e.eq_ignore_ascii_case("png"))
            });
            pngs.sort();
            if pngs.is_empty() {
                bail!(
                    "{} holds neither a dihgen dataset (manifest.json) nor PNG files",
                    input.display()
                );
            }
            out.extend(pngs.into_iter().map(Source::Png));
        } else if input.is_file() {
            out.push(Source::Png(input.clone()));
        } else {
            bail!("input {} does not exist", input.display());
        }
    }
    Ok(out)
}

fn read_png(path: &Path) -> Result<Frame> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let depth = shard::decode_depth_png(&bytes)
        .with_context(|| format!("{}: not a 16-bit millimeter depth PNG", path.display()))?;
    let key = path
        .file_stem()
        .and_then(|s| s.to_str())
        .with_context(|| format!("{}: file name is not valid UTF-8", path.display()))?
        .to_string();
    Ok(Frame {
        key,
        source: path.display().to_string(),
        depth,
    })
}

/// Maps a keypoint from the network input (`iw × ih`) to the original image (`w0 × h0`).
fn to_image(v: f32, input: u32, original: u32) -> f32 {
    ((v + 0.5) * original as f32 / input as f32 - 0.5).clamp(0.0, original as f32 - 1.0)
}

/// Runs the model on every input frame and writes the predictions (see the module doc).
pub fn infer(options: &InferOptions) -> Result<InferSummary> {
    let device = options.device.device()?;
    let model = Model::load(&options.model, device)?;
    let sources = sources(&options.inputs)?;
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("creating {}", options.out.display()))?;
    let images_dir = options.out.join("images");
    if options.per_image_json {
        std::fs::create_dir_all(&images_dir)
            .with_context(|| format!("creating {}", images_dir.display()))?;
    }
    let associator = Associator::new(options.association.clone());
    let (iw, ih) = (model.config.input_width, model.config.input_height);
    let mut input = vec![0f32; iw as usize * ih as usize];
    let mut predictions = Predictions::default();
    let mut first_source = std::collections::BTreeMap::<String, String>::new();
    let (mut t_pre, mut t_fwd, mut t_assoc, mut people) = (0f64, 0f64, 0f64, 0usize);
    let mut per_frame = Vec::new();

    let mut process = |frame: Frame, t0: Instant| -> Result<()> {
        if let Some(prev) = first_source.insert(frame.key.clone(), frame.source.clone()) {
            bail!(
                "{}: key {:?} is also the key of {prev}; keys must be unique",
                frame.source,
                frame.key
            );
        }
        let d = &frame.depth;
        train::depth_input(d, iw, ih, model.config.max_depth_m, 0.0, &mut input, |_| {
            false
        });
        let t1 = Instant::now();
        let (heat, paf, mw, mh) = model
            .forward(&input)
            .with_context(|| format!("{}: forward pass", frame.source))?;
        let t2 = Instant::now();
        let maps = Maps {
            width: mw,
            height: mh,
            parts: &heat,
            pafs: &paf,
        };
        let (fw, fh) = (mw as u32 * STRIDE, mh as u32 * STRIDE);
        let mut found: Vec<PredictedPerson> = associator
            .run(&maps, fw as usize, fh as usize)
            .with_context(|| format!("{}: association", frame.source))?;
        for p in &mut found {
            for k in p.keypoints.iter_mut().flatten() {
                k.x = to_image(k.x, iw, d.width);
                k.y = to_image(k.y, ih, d.height);
            }
        }
        let t3 = Instant::now();
        t_pre += (t1 - t0).as_secs_f64();
        t_fwd += (t2 - t1).as_secs_f64();
        t_assoc += (t3 - t2).as_secs_f64();
        per_frame.push(1e3 * (t3 - t1).as_secs_f64());
        people += found.len();
        if options.per_image_json {
            let mut one = Predictions::default();
            one.images.insert(frame.key.clone(), found.clone());
            one.write(&images_dir.join(format!("{}.json", frame.key)))?;
        }
        predictions.images.insert(frame.key, found);
        Ok(())
    };

    for source in &sources {
        match source {
            Source::Png(path) => {
                let t0 = Instant::now();
                process(read_png(path)?, t0)?;
            }
            Source::Dataset(dir) => {
                let dataset = Dataset::open(dir)?;
                let mut t0 = Instant::now();
                for record in dataset.samples() {
                    let r = record.with_context(|| format!("reading dataset {}", dir.display()))?;
                    let (width, height) = r.size();
                    let frame = Frame {
                        source: format!("{} sample {}", dir.display(), r.key),
                        key: r.key,
                        depth: Plane {
                            width,
                            height,
                            data: r.depth_mm,
                        },
                    };
                    process(frame, t0)?;
                    t0 = Instant::now();
                }
            }
        }
    }
    let frames = predictions.images.len();
    let path = options.out.join("predictions.json");
    predictions.write(&path)?;
    per_frame.sort_by(f64::total_cmp);
    let median = match per_frame.len() {
        0 => 0.0,
        n if n % 2 == 1 => per_frame[n / 2],
        n => 0.5 * (per_frame[n / 2 - 1] + per_frame[n / 2]),
    };
    let per = |t: f64| {
        if frames == 0 {
            0.0
        } else {
            1e3 * t / frames as f64
        }
    };
    Ok(InferSummary {
        frames,
        people,
        predictions: path,
        device: format!("{device:?}"),
        preprocess_ms: per(t_pre),
        forward_ms: per(t_fwd),
        association_ms: per(t_assoc),
        median_ms_per_frame: median,
    })
}
