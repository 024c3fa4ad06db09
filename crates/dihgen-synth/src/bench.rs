//! `dihgen bench render`: end-to-end throughput of a render run, with a per-stage profile.

use std::time::Duration;

use anyhow::Result;

use crate::config::RenderConfig;
use crate::run::{self, Generator, RunOptions, RunSummary};

/// Throughput figures of repeated render runs.
#[derive(Debug, Clone)]
pub struct BenchReport {
    pub device: String,
    pub images: u64,
    pub runs: Vec<RunSummary>,
    /// Peak resident memory of this process, bytes (Linux VmHWM), if known.
    pub peak_rss: Option<u64>,
}

/// Renders `config.count` images `runs` times into a temporary folder.
pub fn render(config: RenderConfig, runs: usize) -> Result<BenchReport> {
    let generator = Generator::new(config)?;
    let mut summaries = Vec::new();
    for _ in 0..runs.max(1) {
        let dir = tempfile::tempdir()?;
        let options = RunOptions::whole(dir.path());
        summaries.push(run::run(&generator, &options)?);
    }
    Ok(BenchReport {
        device: summaries[0].device.clone(),
        images: generator.config().count,
        runs: summaries,
        peak_rss: peak_rss(),
    })
}

fn median(mut xs: Vec<f64>) -> f64 {
    xs.sort_by(f64::total_cmp);
    xs[xs.len() / 2]
}

impl std::fmt::Display for BenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let per_image = |d: Duration| d.as_secs_f64() * 1e3 / self.images as f64;
        let rate = median(
            self.runs
                .iter()
                .map(|r| self.images as f64 / r.elapsed.as_secs_f64())
                .collect(),
        );
        writeln!(f, "device: {}", self.device)?;
        writeln!(
            f,
            "images per run: {}, runs: {}",
            self.images,
            self.runs.len()
        )?;
        writeln!(
            f,
            "end-to-end: {rate:.1} images/s (median of {} runs)",
            self.runs.len()
        )?;
        writeln!(
            f,
            "busy time per image, median (stages overlap: render runs beside encode+write):"
        )?;
        let stage = |g: fn(&RunSummary) -> Duration| {
            median(self.runs.iter().map(|r| per_image(g(r))).collect())
        };
        writeln!(
            f,
            "  pose+camera+skin  {:7.3} ms",
            stage(|r| r.stages.pose_skin)
        )?;
        writeln!(
            f,
            "  render+readback   {:7.3} ms",
            stage(|r| r.stages.render)
        )?;
        writeln!(
            f,
            "  labels+encode     {:7.3} ms",
            stage(|r| r.stages.label_encode)
        )?;
        writeln!(
            f,
            "  tar write         {:7.3} ms",
            stage(|r| r.stages.write)
        )?;
        if let Some(b) = self.peak_rss {
            writeln!(
                f,
                "peak memory (VmHWM): {:.0} MiB",
                b as f64 / (1024.0 * 1024.0)
            )?;
        }
        Ok(())
    }
}

/// Peak resident set size from /proc/self/status.
fn peak_rss() -> Option<u64> {
    let status = std::fs::read_to_string("/proc/self/status").ok()?;
    let line = status.lines().find(|l| l.starts_with("VmHWM:"))?;
    let kib: u64 = line.split_whitespace().nth(1)?.parse().ok()?;
    Some(kib * 1024)
}

// ---------------------------------------------------------------------------------------------
// `dihgen bench composite` and `dihgen bench inpaint`: the per-sample cost of the on-the-fly
// data path (compositing + sensor noise + augmentation, no PNG decode) and of inpainting, on
// real rendered bodies and real depth backgrounds.

/// Settings of [`composite`].
#[derive(Debug, Clone)]
pub struct CompositeBenchOptions {
    /// Folder of real depth backgrounds (see `background::BackgroundSet`).
    pub backgrounds: std::path::PathBuf,
    /// A rendered dataset to take the bodies from; `None` renders `bodies` of them first with
    /// the CPU rasteriser, at the (cropped) background intrinsics.
    pub data: Option<std::path::PathBuf>,
    /// Bodies to render when `data` is `None`.
    pub bodies: u64,
    /// Sample size `[w, h]`: backgrounds are centre-cropped to it (the principal point moves
    /// with the crop, the focal lengths stay).
    pub size: [u32; 2],
    /// Timed samples per run.
    pub samples: usize,
    /// Runs; the best and the median are reported.
    pub runs: usize,
    pub noise: dihgen_data::noise::NoiseModel,
    /// Name of the noise preset, for the report.
    pub noise_name: String,
    pub augment: dihgen_data::augment::AugmentConfig,
    /// Compositing policy. The default moves the body closer down to a depth scale of 0.1:
    /// bodies of the paper's 8 m zone are mostly behind indoor frames, and rejecting them would
    /// time only the few (large) near bodies.
    pub composite: dihgen_data::composite::CompositeConfig,
    pub seed: u64,
}

impl Default for CompositeBenchOptions {
    fn default() -> Self {
        Self {
            backgrounds: "../shared/assets/depth-backgrounds/7scenes".into(),
            data: None,
            bodies: 24,
            size: [512, 424],
            samples: 2000,
            runs: 5,
            noise: dihgen_data::noise::NoiseModel::kinect_v1(),
            noise_name: "kinect-v1".into(),
            augment: dihgen_data::augment::AugmentConfig::default(),
            composite: dihgen_data::composite::CompositeConfig {
                conflict: dihgen_data::composite::Conflict::MoveCloser { min_scale: 0.1 },
                ..Default::default()
            },
            seed: 0,
        }
    }
}

/// Mean milliseconds per sample of each stage in one run (noise and augmentation over the
/// composites that were not rejected).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StageMs {
    pub composite: f64,
    pub noise: f64,
    pub augment: f64,
}

impl StageMs {
    /// Sum of the stages.
    pub fn total(&self) -> f64 {
        self.composite + self.noise + self.augment
    }
}

/// Picks one stage's figure.
type StageOf = fn(&StageMs) -> f64;

/// Figures of [`composite`].
#[derive(Debug, Clone)]
pub struct CompositeBenchReport {
    pub size: [u32; 2],
    pub bodies: usize,
    /// Mean silhouette area of the bodies, pixels.
    pub body_pixels: f64,
    pub backgrounds: usize,
    pub samples: usize,
    pub noise_name: String,
    /// Pairs the compositing rejected per run (background in front, body not moved).
    pub rejected: usize,
    /// Wall-clock figures of each run.
    pub runs: Vec<StageMs>,
    /// Thread CPU-time figures of each run (NaN where the platform has no thread clock).
    pub cpu_runs: Vec<StageMs>,
    /// FNV-1a hash of every 50th output (depth and mask): equal across runs and machines.
    pub checksum: u64,
    /// 1-, 5- and 15-minute load averages at the end (/proc/loadavg), if known.
    pub load: Option<[f64; 3]>,
}

/// Wall-clock and thread CPU time stamps.
#[derive(Debug, Clone, Copy)]
struct Stamp {
    wall: std::time::Instant,
    cpu: Option<Duration>,
}

impl Stamp {
    fn now() -> Self {
        Stamp {
            wall: std::time::Instant::now(),
            cpu: dihgen_data::timing::thread_cpu_time(),
        }
    }

    /// Seconds (wall, CPU) from `self` to `later`.
    fn to(&self, later: &Stamp) -> (f64, f64) {
        let cpu = match (self.cpu, later.cpu) {
            (Some(a), Some(b)) => b.saturating_sub(a).as_secs_f64(),
            _ => f64::NAN,
        };
        ((later.wall - self.wall).as_secs_f64(), cpu)
    }
}

/// Centre crop of a background to `size`, with the matching intrinsics.
fn crop_background(
    b: &dihgen_data::background::Background,
    k: &dihgen_types::camera::Intrinsics,
    size: [u32; 2],
    path: &std::path::Path,
) -> Result<(dihgen_types::camera::Intrinsics, Vec<f32>)> {
    anyhow::ensure!(
        b.width >= size[0] && b.height >= size[1],
        "{}: background is {}×{}, smaller than the sample size {}×{}",
        path.display(),
        b.width,
        b.height,
        size[0],
        size[1]
    );
    let (x0, y0) = ((b.width - size[0]) / 2, (b.height - size[1]) / 2);
    let mut depth = Vec::with_capacity((size[0] * size[1]) as usize);
    for y in y0..y0 + size[1] {
        let row = (y * b.width + x0) as usize;
        depth.extend_from_slice(&b.depth[row..row + size[0] as usize]);
    }
    let k = dihgen_types::camera::Intrinsics {
        width: size[0],
        height: size[1],
        cx: k.cx - x0 as f32,
        cy: k.cy - y0 as f32,
        ..*k
    };
    Ok((k, depth))
}

/// Loads the backgrounds of `dir`, centre-cropped to `size`.
fn load_backgrounds(
    dir: &std::path::Path,
    size: [u32; 2],
) -> Result<(dihgen_types::camera::Intrinsics, Vec<Vec<f32>>)> {
    use anyhow::Context;
    let set = dihgen_data::background::BackgroundSet::open(
        dir,
        &dihgen_data::background::BackgroundConfig::default(),
    )?;
    let mut k = set.intrinsics;
    let mut frames = Vec::new();
    for (i, (path, _)) in set.frames.iter().enumerate() {
        let b = set
            .load(i)
            .with_context(|| format!("background {}", path.display()))?;
        let (kc, depth) = crop_background(&b, &set.intrinsics, size, path)?;
        k = kc;
        frames.push(depth);
    }
    Ok((k, frames))
}

/// A shard record as a composite body (depth in meters, person `i` = mask id `i + 1`).
fn body_sample(r: &dihgen_format::shard::SampleRecord) -> dihgen_data::composite::DepthSample {
    let mut people: Vec<&dihgen_types::sample::Person> = r.meta.people.iter().collect();
    people.sort_by_key(|p| p.mask_id);
    dihgen_data::composite::DepthSample {
        intrinsics: r.meta.intrinsics,
        depth: r.depth_mm.iter().map(|&d| d as f32 * 1e-3).collect(),
        mask: r.mask.clone(),
        parts: r.parts.clone().unwrap_or_default(),
        people: people.iter().map(|p| p.keypoints.clone()).collect(),
    }
}

/// Reads the bodies of a rendered dataset.
fn read_bodies(dir: &std::path::Path) -> Result<Vec<dihgen_data::composite::DepthSample>> {
    let data = dihgen_format::manifest::Dataset::open(dir)?;
    data.samples()
        .map(|r| r.map(|r| body_sample(&r)))
        .collect::<Result<Vec<_>>>()
}

/// Times compositing + noise (on the body) + augmentation per sample on the calling thread.
pub fn composite(options: &CompositeBenchOptions) -> Result<CompositeBenchReport> {
    use dihgen_data::augment::Augmenter;
    use dihgen_data::composite::{composite_into, DepthSample};
    use dihgen_data::noise::Noiser;
    use dihgen_types::rng::Rng;

    let (k, backgrounds) = load_backgrounds(&options.backgrounds, options.size)?;
    let bodies = match &options.data {
        Some(dir) => read_bodies(dir)?,
        None => {
            let config = RenderConfig {
                count: options.bodies.max(1),
                seed: options.seed,
                intrinsics: k,
                renderer: crate::config::RendererKind::Cpu,
                ..RenderConfig::default()
            };
            let generator = Generator::new(config)?;
            let dir = tempfile::tempdir()?;
            run::run(&generator, &RunOptions::whole(dir.path()))?;
            read_bodies(dir.path())?
        }
    };
    anyhow::ensure!(!bodies.is_empty(), "bench composite: no bodies");
    let n = (options.size[0] * options.size[1]) as usize;
    for b in &bodies {
        anyhow::ensure!(
            (b.intrinsics.width, b.intrinsics.height) == (options.size[0], options.size[1])
                && b.depth.len() == n,
            "bench composite: bodies are {}×{}, the sample size is {}×{}",
            b.intrinsics.width,
            b.intrinsics.height,
            options.size[0],
            options.size[1]
        );
    }
    let body_pixels = bodies
        .iter()
        .map(|b| b.mask.iter().filter(|m| **m != 0).count() as f64)
        .sum::<f64>()
        / bodies.len() as f64;
    let cc = options.composite;
    let (mut aug, mut noiser) = (Augmenter::new(), Noiser::new());
    let mut spans = dihgen_data::composite::MaskSpans::default();
    let mut out = DepthSample {
        intrinsics: k,
        depth: Vec::new(),
        mask: Vec::new(),
        parts: Vec::new(),
        people: Vec::new(),
    };
    let mut runs = Vec::new();
    let mut cpu_runs = Vec::new();
    let mut checksum = 0;
    let mut rejected = 0;
    for _ in 0..options.runs.max(1) {
        let mut hash = dihgen_types::rng::Fnv::new();
        // (wall, CPU) seconds of composite, noise, augment.
        let mut t = [(0.0f64, 0.0f64); 3];
        let add = |acc: &mut (f64, f64), d: (f64, f64)| {
            acc.0 += d.0;
            acc.1 += d.1;
        };
        rejected = 0;
        let mut accepted = 0usize;
        for i in 0..options.samples.max(1) {
            let mut rng = Rng::for_item(options.seed, i as u64);
            let body = &bodies[i % bodies.len()];
            let bg = &backgrounds[rng.below(backgrounds.len() as u64) as usize];
            let t0 = Stamp::now();
            // The body's mask spans are computed once per sample, as the pipeline does.
            spans.fill(&body.mask, body.intrinsics.width as usize);
            let done = composite_into(body, spans.bounds, bg, &cc, &mut out)?;
            let t1 = Stamp::now();
            add(&mut t[0], t0.to(&t1));
            if done.is_none() {
                rejected += 1;
                continue;
            }
            noiser.apply_within(
                &mut out.depth,
                &body.mask,
                &spans,
                &body.intrinsics,
                &options.noise,
                &mut rng,
            );
            let t2 = Stamp::now();
            aug.apply_within(&mut out, &spans, &options.augment, &mut rng);
            let t3 = Stamp::now();
            add(&mut t[1], t1.to(&t2));
            add(&mut t[2], t2.to(&t3));
            accepted += 1;
            if i % 50 == 0 {
                hash.add(bytemuck::cast_slice(&out.depth));
                hash.add(&out.mask);
            }
        }
        let ms = |t: f64, n: usize| t * 1e3 / n.max(1) as f64;
        let n = options.samples.max(1);
        runs.push(StageMs {
            composite: ms(t[0].0, n),
            noise: ms(t[1].0, accepted),
            augment: ms(t[2].0, accepted),
        });
        cpu_runs.push(StageMs {
            composite: ms(t[0].1, n),
            noise: ms(t[1].1, accepted),
            augment: ms(t[2].1, accepted),
        });
        checksum = hash.0;
    }
    Ok(CompositeBenchReport {
        size: options.size,
        bodies: bodies.len(),
        body_pixels,
        backgrounds: backgrounds.len(),
        samples: options.samples.max(1),
        noise_name: options.noise_name.clone(),
        rejected,
        runs,
        cpu_runs,
        checksum,
        load: dihgen_data::timing::load_average(),
    })
}

fn best_and_median(xs: impl Iterator<Item = f64>) -> (f64, f64) {
    let v: Vec<f64> = xs.collect();
    let best = v.iter().copied().fold(f64::INFINITY, f64::min);
    (best, median(v))
}

fn write_load(f: &mut std::fmt::Formatter<'_>, load: Option<[f64; 3]>) -> std::fmt::Result {
    match load {
        Some([a, b, c]) => writeln!(f, "machine load (1/5/15 min): {a:.2} {b:.2} {c:.2}"),
        None => writeln!(f, "machine load: unknown"),
    }
}

impl std::fmt::Display for CompositeBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}×{} samples: {} bodies (mean silhouette {:.0} px) over {} backgrounds, \
             {} samples × {} runs, noise {} on the body, one thread",
            self.size[0],
            self.size[1],
            self.bodies,
            self.body_pixels,
            self.backgrounds,
            self.samples,
            self.runs.len(),
            self.noise_name
        )?;
        writeln!(
            f,
            "ms per sample   CPU best  CPU median  wall best  wall median"
        )?;
        let stage = |runs: &[StageMs], g: fn(&StageMs) -> f64| best_and_median(runs.iter().map(g));
        let stages: [(&str, StageOf); 4] = [
            ("composite", |s| s.composite),
            ("noise    ", |s| s.noise),
            ("augment  ", |s| s.augment),
            ("total    ", |s| s.total()),
        ];
        for (name, g) in stages {
            let (cb, cm) = stage(&self.cpu_runs, g);
            let (wb, wm) = stage(&self.runs, g);
            writeln!(
                f,
                "  {name}    {cb:7.3}     {cm:7.3}    {wb:7.3}      {wm:7.3}"
            )?;
        }
        writeln!(
            f,
            "rejected pairs per run: {} of {}",
            self.rejected, self.samples
        )?;
        writeln!(f, "output checksum: {:016x}", self.checksum)?;
        write_load(f, self.load)
    }
}

/// Figures of [`inpaint`].
#[derive(Debug, Clone)]
pub struct InpaintBenchReport {
    pub frame: std::path::PathBuf,
    pub size: [u32; 2],
    /// Missing pixels: the frame's own invalid ones plus punched blobs up to the fraction.
    pub missing: usize,
    /// Of those, the frame's own.
    pub own_missing: usize,
    /// Wall-clock milliseconds per frame of each timed run.
    pub runs_ms: Vec<f64>,
    /// Thread CPU milliseconds of each timed run (NaN without a thread clock).
    pub cpu_ms: Vec<f64>,
    /// FNV-1a hash of the filled frame.
    pub checksum: u64,
    pub load: Option<[f64; 3]>,
}

/// Times inpainting of a real frame (the first of the `backgrounds` folder, or `frame`),
/// centre-cropped to `size`, with missing pixels brought up to `fraction` by punching blobs of
/// 1–7 px into valid depth; `runs` timed runs after one warm-up.
pub fn inpaint(
    backgrounds: &std::path::Path,
    frame: Option<&std::path::Path>,
    size: [u32; 2],
    fraction: f64,
    runs: usize,
) -> Result<InpaintBenchReport> {
    use dihgen_data::inpaint::{is_missing, InpaintOptions, Inpainter};
    use dihgen_types::rng::Rng;

    let set = dihgen_data::background::BackgroundSet::open(
        backgrounds,
        &dihgen_data::background::BackgroundConfig::default(),
    )?;
    let path = match frame {
        Some(p) => p.to_path_buf(),
        None => set.frames[0].0.clone(),
    };
    let b = dihgen_data::background::load_frame(
        &path,
        &dihgen_data::background::BackgroundConfig::default().invalid_mm,
    )?;
    let (_, depth) = crop_background(&b, &set.intrinsics, size, &path)?;
    let (w, h) = (size[0] as usize, size[1] as usize);
    let mut hole: Vec<bool> = depth.iter().map(|d| is_missing(*d)).collect();
    let own_missing = hole.iter().filter(|m| **m).count();
    let target = ((fraction.clamp(0.0, 0.9) * (w * h) as f64).round() as usize).max(own_missing);
    let mut missing = own_missing;
    let mut rng = Rng::new(9);
    while missing < target {
        let (cx, cy, r) = (
            rng.below(w as u64) as i64,
            rng.below(h as u64) as i64,
            rng.below(4) as i64,
        );
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                if x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && missing < target {
                    let i = y as usize * w + x as usize;
                    if !hole[i] {
                        hole[i] = true;
                        missing += 1;
                    }
                }
            }
        }
    }
    let mut inp = Inpainter::new();
    let mut img = depth.clone();
    let (mut runs_ms, mut cpu_ms) = (Vec::new(), Vec::new());
    for run in 0..=runs.max(1) {
        img.copy_from_slice(&depth);
        let t0 = Stamp::now();
        inp.inpaint_masked(
            &mut img,
            |i| hole[i],
            size[0],
            size[1],
            InpaintOptions::default(),
        )?;
        let (wall, cpu) = t0.to(&Stamp::now());
        if run > 0 {
            runs_ms.push(wall * 1e3);
            cpu_ms.push(cpu * 1e3);
        }
    }
    let mut hash = dihgen_types::rng::Fnv::new();
    hash.add(bytemuck::cast_slice(&img));
    Ok(InpaintBenchReport {
        frame: path,
        size,
        missing,
        own_missing,
        runs_ms,
        cpu_ms,
        checksum: hash.0,
        load: dihgen_data::timing::load_average(),
    })
}

impl std::fmt::Display for InpaintBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let n = (self.size[0] * self.size[1]) as f64;
        writeln!(
            f,
            "inpaint {} cropped to {}×{}: {} px missing ({:.1} %; {} of the frame's own), radius 3, one thread",
            self.frame.display(),
            self.size[0],
            self.size[1],
            self.missing,
            100.0 * self.missing as f64 / n,
            self.own_missing
        )?;
        let (cb, cm) = best_and_median(self.cpu_ms.iter().copied());
        let (wb, wm) = best_and_median(self.runs_ms.iter().copied());
        writeln!(
            f,
            "ms per frame: CPU best {cb:.3}, median {cm:.3}; wall best {wb:.3}, median {wm:.3} ({} runs)",
            self.runs_ms.len()
        )?;
        writeln!(f, "output checksum: {:016x}", self.checksum)?;
        write_load(f, self.load)
    }
}
