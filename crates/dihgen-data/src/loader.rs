//! The training loader: a random-access index of a dataset's samples, and worker threads that
//! turn them into batches (decode, the data path of [`crate::pipeline`], resize to the network
//! input, ground-truth maps at the output stride), in iteration order.
//!
//! Determinism: the samples and augmentations of iteration `i` depend only on the seed and `i`
//! (sample `k = i·batch + j` of the run is item `k % N` of epoch `k / N`'s shuffle), so a
//! resumed run sees the same batches.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::atomic::{AtomicU64, AtomicUsize, Ordering};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::{Arc, Mutex};
use std::time::Instant;

use anyhow::{anyhow, ensure, Context, Result};
use serde::{Deserialize, Serialize};

use dihgen_format::index::SampleIndex;
use dihgen_format::manifest::Dataset;
use dihgen_types::fold::Fold;
use dihgen_types::rng::Rng;
use dihgen_types::sample::SampleMeta;

use crate::maps::{self, MapConfig, Points, HEATMAPS, PAFS};
use crate::pipeline::{Mode, Pipeline, PipelineConfig, Workspace};

/// How the loader turns samples into batches.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LoaderConfig {
    /// Network input size.
    pub input_width: u32,
    pub input_height: u32,
    /// Depth clip (meters): [0, max_depth_m] maps linearly to [−0.5, 0.5].
    pub max_depth_m: f32,
    /// Ground truth at the network's stride.
    pub maps: MapConfig,
    /// Samples per batch.
    pub batch: usize,
    /// Seed of the epoch shuffles and of every sample's data path.
    pub seed: u64,
    /// Worker threads.
    pub threads: usize,
}

/// Random-access index of the samples of a dataset in one fold (labels in memory, images read
/// on demand).
#[derive(Debug)]
pub struct Index {
    samples: SampleIndex<SampleMeta>,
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
        Self::scan(dir, fold, |f| f.map_or(unlabelled, |f| f == fold))
    }

    /// The fold these samples are drawn as.
    pub fn fold(&self) -> Fold {
        self.fold
    }

    /// Labels of sample `i`.
    pub fn meta(&self, i: usize) -> &SampleMeta {
        &self.samples.samples()[i].value
    }

    fn scan(dir: &Path, fold: Fold, keep: impl Fn(Option<Fold>) -> bool + Sync) -> Result<Self> {
        let skipped = AtomicUsize::new(0);
        let dataset =
            Dataset::open(dir).with_context(|| format!("opening dataset {}", dir.display()))?;
        let samples = SampleIndex::build(&dataset, |s| {
            if keep(s.meta.fold) {
                Ok(Some(s.meta))
            } else {
                skipped.fetch_add(1, Ordering::Relaxed);
                Ok(None)
            }
        })?;
        let skipped = skipped.into_inner();
        ensure!(
            skipped > 0 || !samples.is_empty(),
            "dataset {} holds no samples (manifest lists {} shards)",
            dir.display(),
            samples.shards().len()
        );
        ensure!(
            !samples.is_empty(),
            "dataset {} holds no {} samples ({skipped} samples of other folds)",
            dir.display(),
            fold
        );
        Ok(Self { samples, fold })
    }

    /// Number of samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Always false: an index holds at least one sample.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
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
    fn new(config: &LoaderConfig, pipeline: Arc<Pipeline>, mode: Mode) -> Self {
        Self {
            width: config.input_width,
            height: config.input_height,
            max_depth_m: config.max_depth_m,
            maps: config.maps,
            pipeline,
            mode,
            batch: config.batch,
            seed: config.seed,
        }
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
    let e = &index.samples.samples()[item];
    let shard = &index.samples.shards()[e.shard];
    let shown = || format!("{} sample {}", shard.display(), e.value.key);
    let mut clock = thread_cpu_seconds();
    let mut lap = |slot: &mut f64| {
        let now = thread_cpu_seconds();
        *slot += now - clock;
        clock = now;
    };
    let depth_png = index.samples.read(e.shard, e.members.depth_png)?;
    let mask_png = index.samples.read(e.shard, e.members.mask_png)?;
    let parts_png = match e.members.parts_png {
        Some(span) => Some(
            index
                .samples
                .read(e.shard, span)
                .with_context(|| format!("{}: parts.png", shown()))?,
        ),
        None => None,
    };
    lap(&mut times.read);
    let body = &mut ws.body;
    crate::pipeline::decode_body_into(
        &e.value,
        &depth_png,
        &mask_png,
        parts_png.as_deref(),
        body,
        &mut ws.png,
    )
    .with_context(|| shard.display().to_string())?;
    lap(&mut times.decode);
    let outcome = prep
        .pipeline
        .process_in_place(
            &mut ws.pipeline,
            body,
            &e.value,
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
    let people: Vec<Points> = s
        .people
        .iter()
        .map(|kps| maps::input_points(kps, [k0.width, k0.height], [prep.width, prep.height]))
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
    body: crate::composite::DepthSample,
    png: Vec<u8>,
}

impl LoaderWork {
    fn new() -> Self {
        Self {
            pipeline: Workspace::new(),
            body: crate::composite::DepthSample {
                intrinsics: dihgen_types::camera::Intrinsics::kinect_v2(),
                depth: Vec::new(),
                mask: Vec::new(),
                parts: Vec::new(),
                people: Vec::new(),
            },
            png: Vec::new(),
        }
    }
}

/// CPU time of the calling thread in seconds (`crate::timing::thread_cpu_time`), so that stage costs do
/// not depend on what else the machine runs; elsewhere a monotonic wall clock.
pub(crate) fn thread_cpu_seconds() -> f64 {
    if let Some(t) = crate::timing::thread_cpu_time() {
        return t.as_secs_f64();
    }
    static START: std::sync::OnceLock<Instant> = std::sync::OnceLock::new();
    START.get_or_init(Instant::now).elapsed().as_secs_f64()
}

/// CPU seconds spent per loader stage (thread CPU time), summed over `samples` samples.
#[derive(Debug, Clone, Copy, Default, PartialEq, Serialize, Deserialize)]
pub struct StageTimes {
    pub samples: u64,
    /// Reading the PNG members (depth, mask, part map) from the shard file.
    pub read: f64,
    /// PNG decode of depth (to meters), mask and part map.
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
pub(crate) fn sample_input(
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
    depth: &dihgen_format::codec::Plane<u16>,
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
        config: &LoaderConfig,
        mode: Mode,
        first: u64,
    ) -> Self {
        let prep = Arc::new(Prep::new(config, pipeline, mode));
        let threads = config.threads;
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

/// Times `batches` batches of the training loader on the train fold of `data` through
/// `pipeline` (after one warm-up batch), and the same batches' stages on a single thread.
pub fn bench(
    data: &Path,
    pipeline: &PipelineConfig,
    config: &LoaderConfig,
    batches: u64,
) -> Result<LoaderBench> {
    let index = Arc::new(Index::open_fold(data, Fold::Train, true)?);
    let pipeline = Arc::new(Pipeline::open(pipeline)?);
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
        threads: config.threads,
        composited: composited as f64 / total as f64,
        stages,
    })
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
        let plane = dihgen_format::codec::Plane {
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
