//! A render run: draws samples, renders them in batches and writes shards.
//!
//! Sample `i` of a run depends only on the seed, the config and `i` (its random stream is
//! `Rng::for_item(seed, i)`), so any split of the shards over processes produces the same files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use glam::Vec3;
use rayon::prelude::*;

use crate::assets::{self, Clip};
use crate::camera::{Camera, Torso};
use crate::character::Character;
use crate::config::RenderConfig;
use crate::config::RendererKind;
use crate::label::{self, KeypointRig};
use crate::render::{self, Renderer, SoftRenderer};
use crate::retarget::Retarget;
use crate::rng::Rng;
use crate::sample::{Keypoint, Person, SampleMeta, SCHEMA};
use crate::shard::{self, EncodedSample, SampleRecord, ShardCounts, ShardWriter};
use crate::skin;

/// How this process takes part in a run.
#[derive(Debug, Clone)]
pub struct RunOptions {
    pub out: PathBuf,
    /// This process's index among `shard_count` processes.
    pub shard_index: u64,
    pub shard_count: u64,
    /// Skip shards that are already complete instead of refusing to overwrite them.
    pub resume: bool,
    /// Show a progress bar on the terminal.
    pub progress: bool,
}

/// Busy time of each stage, summed over the run.
#[derive(Debug, Clone, Copy, Default)]
pub struct StageTimes {
    /// Posing, camera sampling, skinning and rejection tests.
    pub pose_skin: Duration,
    /// Rendering, including upload and readback.
    pub render: Duration,
    /// Visibility tests, labels and PNG/EXR/JSON encoding.
    pub label_encode: Duration,
    /// Tar writing, fsync and rename.
    pub write: Duration,
}

/// What a run did.
#[derive(Debug, Clone)]
pub struct RunSummary {
    pub rendered: u64,
    pub rejected: BTreeMap<String, u64>,
    pub shards_written: u64,
    pub shards_skipped: u64,
    pub elapsed: Duration,
    pub stages: StageTimes,
    pub device: String,
}

/// The rasteriser of a run.
enum Raster {
    Wgpu(Box<Renderer>),
    Cpu(SoftRenderer),
}

/// A submitted batch: on the GPU, or already rendered by the CPU rasteriser.
enum Pending {
    Gpu(render::Ticket),
    Done(Vec<render::Frame>),
}

impl Raster {
    fn new(kind: RendererKind, intrinsics: crate::camera::Intrinsics) -> Result<Self> {
        let options = render::RenderOptions::default();
        Ok(match kind {
            RendererKind::Wgpu => Raster::Wgpu(Box::new(Renderer::new(intrinsics, options)?)),
            RendererKind::Cpu => Raster::Cpu(SoftRenderer::new(intrinsics, options)?),
        })
    }

    fn device_description(&self) -> String {
        match self {
            Raster::Wgpu(r) => r.device_description(),
            Raster::Cpu(r) => r.device_description(),
        }
    }

    fn submit(&mut self, scenes: &[render::Scene]) -> Result<Pending> {
        Ok(match self {
            Raster::Wgpu(r) => Pending::Gpu(r.submit(scenes)?),
            Raster::Cpu(r) => Pending::Done(r.render(scenes)?),
        })
    }

    fn wait(&mut self, pending: Pending) -> Result<Vec<render::Frame>> {
        match (self, pending) {
            (Raster::Wgpu(r), Pending::Gpu(ticket)) => r.wait(ticket),
            (_, Pending::Done(frames)) => Ok(frames),
            (Raster::Cpu(_), Pending::Gpu(_)) => {
                anyhow::bail!("internal error: a GPU ticket was redeemed on the CPU rasteriser")
            }
        }
    }
}

/// A drawn, accepted sample before rendering.
struct Drawn {
    index: u64,
    character: usize,
    clip: usize,
    frame: u32,
    camera: Camera,
    /// Skinned vertices in the camera frame.
    vertices: Vec<Vec3>,
    keypoints: Vec<Keypoint>,
    rejections: Vec<&'static str>,
}

/// One encoded sample, ready for the tar writer, with the draws rejected before it.
struct Encoded {
    sample: EncodedSample,
    rejections: Vec<&'static str>,
}

/// The loaded inputs and everything precomputed from them.
pub struct Generator {
    config: RenderConfig,
    characters: Vec<Character>,
    /// Build parameters of each character, recorded in the sample JSON.
    params: Vec<Option<serde_json::Value>>,
    clips: Vec<Clip>,
    /// `retargets[character][clip]`.
    retargets: Vec<Vec<Retarget>>,
    rigs: Vec<KeypointRig>,
}

/// Sample key of a global sample index: stable under shard splitting, no dots.
pub fn sample_key(index: u64) -> String {
    format!("s{index:09}")
}

impl Generator {
    /// Loads characters and clips and retargets every clip onto every character.
    pub fn new(config: RenderConfig) -> Result<Self> {
        config.validate()?;
        let (characters, params): (Vec<_>, Vec<_>) = assets::cast(&config.characters)?
            .into_iter()
            .map(|m| (m.character, m.params))
            .unzip();
        let clips = assets::clips(&config.mocap)?;
        let mapping = config
            .mocap_mapping
            .as_deref()
            .map(crate::retarget::JointMap::load)
            .transpose()?;
        let retargets = characters
            .iter()
            .map(|c| {
                clips
                    .iter()
                    .map(|k| {
                        Retarget::new_mapped(k.bvh.clone(), &c.skeleton, mapping.as_ref())
                            .with_context(|| {
                                format!("retargeting clip '{}' onto character '{}'", k.id, c.id)
                            })
                    })
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        let rigs = characters
            .iter()
            .map(KeypointRig::new)
            .collect::<Result<Vec<_>>>()?;
        Ok(Self {
            config,
            characters,
            params,
            clips,
            retargets,
            rigs,
        })
    }

    pub fn config(&self) -> &RenderConfig {
        &self.config
    }

    /// Draws sample `index`: character, clip, frame and camera, redrawn until it passes the
    /// rejection tests (too few keypoints in the image, person too small).
    fn draw(&self, index: u64) -> Result<Drawn> {
        let cfg = &self.config;
        let k = cfg.intrinsics;
        let mut rng = Rng::for_item(cfg.seed, index);
        let mut rejections = Vec::new();
        let mut vertices = Vec::new();
        for _ in 0..cfg.max_attempts {
            let character = rng.below(self.characters.len() as u64) as usize;
            let clip = rng.below(self.clips.len() as u64) as usize;
            let retarget = &self.retargets[character][clip];
            let frame = rng.below(retarget.num_frames() as u64) as u32;
            let pose = retarget.pose(frame as usize);
            let world = self.rigs[character].world_positions(&pose);
            let torso = Torso {
                left_hip: world[3],
                right_hip: world[9],
                left_shoulder: world[6],
                right_shoulder: world[12],
            };
            let camera = cfg.camera.sample(&mut rng, k, &torso);
            let keypoints = label::project(&camera, &world);
            let inside = keypoints.iter().filter(|kp| kp.visibility > 0).count();
            if inside < cfg.labels.min_keypoints_in_image {
                rejections.push("too_few_keypoints_in_image");
                continue;
            }
            let ch = &self.characters[character];
            let matrices = skin::skinning_matrices(&ch.skeleton, &pose);
            skin::skin(ch, &matrices, camera.world_to_camera, &mut vertices);
            if projected_height(&vertices, &camera) < cfg.labels.min_person_height_px {
                rejections.push("person_too_small");
                continue;
            }
            return Ok(Drawn {
                index,
                character,
                clip,
                frame,
                camera,
                vertices,
                keypoints,
                rejections,
            });
        }
        anyhow::bail!(
            "sample {index}: no acceptable view in {} draws ({} with too few keypoints in the image, {} too small); \
             relax labels.min_keypoints_in_image / labels.min_person_height_px or the camera ranges",
            cfg.max_attempts,
            rejections.iter().filter(|r| **r == "too_few_keypoints_in_image").count(),
            rejections.iter().filter(|r| **r == "person_too_small").count()
        )
    }

    /// The scenes to render for drawn samples (one person each).
    fn scenes<'a>(&'a self, drawn: &'a [Drawn]) -> Vec<render::Scene<'a>> {
        drawn
            .iter()
            .map(|d| render::Scene {
                meshes: vec![render::MeshRef {
                    positions: &d.vertices,
                    indices: &self.characters[d.character].indices,
                    mask_id: 1,
                }],
            })
            .collect()
    }

    /// Labels a rendered sample and encodes its shard members.
    fn encode(&self, drawn: Drawn, frame: render::Frame) -> Result<Encoded> {
        let cfg = &self.config;
        let k = cfg.intrinsics;
        let mut keypoints = drawn.keypoints;
        label::apply_depth_test(
            &mut keypoints,
            &frame.depth,
            k.width,
            cfg.labels.visibility_tolerance,
        );
        let (bbox_mask, mask_area) = label::mask_bbox(&frame.mask, k.width, 1);
        let meta = SampleMeta {
            schema: SCHEMA,
            key: sample_key(drawn.index),
            index: drawn.index,
            seed: cfg.seed,
            intrinsics: k,
            world_to_camera: drawn.camera.world_to_camera_rows(),
            camera_position: drawn.camera.position().to_array(),
            people: vec![Person {
                mask_id: 1,
                character: self.characters[drawn.character].id.clone(),
                character_params: self.params[drawn.character].clone(),
                clip: self.clips[drawn.clip].id.clone(),
                frame: drawn.frame,
                bbox_keypoints: label::keypoint_bbox(&keypoints),
                keypoints,
                bbox_mask,
                mask_area,
            }],
            fold: None,
            background: None,
        };
        let record = SampleRecord::from_render(meta, &frame.depth, frame.mask, cfg.depth_exr)?;
        Ok(Encoded {
            sample: record.encode()?,
            rejections: drawn.rejections,
        })
    }
}

/// Projected height in pixels of the skinned vertices in front of the camera, clipped to the image.
fn projected_height(vertices: &[Vec3], camera: &Camera) -> f32 {
    let k = &camera.intrinsics;
    let (mut lo, mut hi) = (f32::MAX, f32::MIN);
    for v in vertices.iter().filter(|v| v.z > 0.05) {
        let y = k.fy * v.y / v.z + k.cy;
        lo = lo.min(y);
        hi = hi.max(y);
    }
    let (lo, hi) = (lo.max(-0.5), hi.min(k.height as f32 - 0.5));
    (hi - lo).max(0.0)
}

/// Runs this process's share of the shards of a render run.
pub fn run(generator: &Generator, options: &RunOptions) -> Result<RunSummary> {
    let cfg = generator.config();
    anyhow::ensure!(
        options.shard_count > 0 && options.shard_index < options.shard_count,
        "--shard-index must be below --shard-count (got {} of {})",
        options.shard_index,
        options.shard_count
    );
    std::fs::create_dir_all(&options.out)
        .with_context(|| format!("cannot create output folder {}", options.out.display()))?;
    let config_json = serde_json::to_value(cfg)?;
    if options.out.join("manifest.json").exists() {
        let existing = shard::Manifest::read(&options.out)?;
        // Compared as parsed configs: JSON float text need not round-trip bit for bit.
        let same = serde_json::from_value::<RenderConfig>(existing.config).is_ok_and(|c| c == *cfg);
        anyhow::ensure!(
            same,
            "{} holds a dataset made with a different configuration (see its manifest.json); \
             choose another --out, or render with the same settings to resume or extend it",
            options.out.display()
        );
    }
    let start = Instant::now();
    let mine: Vec<u64> = (0..cfg.shard_total())
        .filter(|s| s % options.shard_count == options.shard_index)
        .collect();
    let mut todo = Vec::new();
    let mut skipped = 0;
    for &s in &mine {
        if shard::shard_is_complete(&options.out, &cfg.name, s)? {
            anyhow::ensure!(
                options.resume,
                "{} already holds shard {s} of this dataset; pass --resume to keep finished shards, \
                 or choose another --out",
                options.out.display()
            );
            skipped += 1;
        } else {
            todo.push(s);
        }
    }
    let samples: u64 = todo
        .iter()
        .map(|&s| shard_range(cfg, s).count() as u64)
        .sum();
    let bar = progress_bar(options.progress, samples);
    let mut renderer = Raster::new(cfg.renderer, cfg.intrinsics)?;
    let device = renderer.device_description();
    let mut stages = StageTimes::default();
    let mut rejected = BTreeMap::new();
    for &s in &todo {
        let (shard_rejected, t) = write_shard(generator, &mut renderer, &options.out, s, &bar)?;
        for (reason, n) in shard_rejected {
            *rejected.entry(reason).or_insert(0) += n;
        }
        stages.pose_skin += t.pose_skin;
        stages.render += t.render;
        stages.label_encode += t.label_encode;
        stages.write += t.write;
    }
    bar.finish_and_clear();
    let manifest = shard::Manifest::collect(
        &options.out,
        &cfg.name,
        config_json,
        cfg.seed,
        cfg.shard_size,
        cfg.shard_total(),
    )?;
    shard::write_manifest(&options.out, &manifest)?;
    Ok(RunSummary {
        rendered: samples,
        rejected,
        shards_written: todo.len() as u64,
        shards_skipped: skipped,
        elapsed: start.elapsed(),
        stages,
        device,
    })
}

fn shard_range(cfg: &RenderConfig, shard: u64) -> std::ops::Range<u64> {
    let start = shard * cfg.shard_size;
    start..(start + cfg.shard_size).min(cfg.count)
}

fn progress_bar(show: bool, total: u64) -> indicatif::ProgressBar {
    if !show {
        return indicatif::ProgressBar::hidden();
    }
    let bar = indicatif::ProgressBar::new(total);
    bar.set_style(
        indicatif::ProgressStyle::with_template(
            "{bar:40} {pos}/{len} images  {per_sec}  eta {eta}",
        )
        .expect("static template"),
    );
    bar
}

/// Renders and writes one shard; the GPU renders batch b while a second thread labels,
/// encodes and writes batch b − 1.
fn write_shard(
    generator: &Generator,
    renderer: &mut Raster,
    out: &Path,
    shard: u64,
    bar: &indicatif::ProgressBar,
) -> Result<(BTreeMap<String, u64>, StageTimes)> {
    let cfg = generator.config();
    let indices: Vec<u64> = shard_range(cfg, shard).collect();
    let mut writer = ShardWriter::create(out, &cfg.name, shard)?;
    let mut times = StageTimes::default();
    let (tx, rx) = std::sync::mpsc::sync_channel::<(Vec<Drawn>, Vec<render::Frame>)>(1);
    let consumer = |rx: std::sync::mpsc::Receiver<(Vec<Drawn>, Vec<render::Frame>)>| -> Result<(ShardWriter, Duration, Duration, BTreeMap<String, u64>)> {
        let (mut enc_t, mut write_t) = (Duration::ZERO, Duration::ZERO);
        let mut rejected = BTreeMap::new();
        for (drawn, frames) in rx {
            let t0 = Instant::now();
            let encoded: Vec<Encoded> = drawn
                .into_par_iter()
                .zip(frames.into_par_iter())
                .map(|(d, f)| generator.encode(d, f))
                .collect::<Result<_>>()?;
            let t1 = Instant::now();
            for e in encoded {
                for r in &e.rejections {
                    *rejected.entry(r.to_string()).or_insert(0) += 1;
                }
                writer.add_encoded(&e.sample)?;
                bar.inc(1);
            }
            enc_t += t1 - t0;
            write_t += t1.elapsed();
        }
        Ok((writer, enc_t, write_t, rejected))
    };
    let (writer, rejected) = std::thread::scope(|scope| -> Result<_> {
        let handle = scope.spawn(move || consumer(rx));
        // One batch stays in flight on the GPU while the CPU draws and skins the next one.
        let mut produce = || -> Result<()> {
            let mut in_flight: Option<(Vec<Drawn>, Pending)> = None;
            let mut batches = indices.chunks(cfg.batch);
            loop {
                let t0 = Instant::now();
                let next = match batches.next() {
                    Some(batch) => {
                        let drawn: Vec<Drawn> = batch
                            .par_iter()
                            .map(|&i| generator.draw(i))
                            .collect::<Result<_>>()?;
                        let t1 = Instant::now();
                        times.pose_skin += t1 - t0;
                        let ticket = renderer.submit(&generator.scenes(&drawn))?;
                        times.render += t1.elapsed();
                        Some((drawn, ticket))
                    }
                    None => None,
                };
                let Some((drawn, ticket)) = std::mem::replace(&mut in_flight, next) else {
                    if in_flight.is_none() {
                        break;
                    }
                    continue;
                };
                let t2 = Instant::now();
                let frames = renderer.wait(ticket)?;
                times.render += t2.elapsed();
                if tx.send((drawn, frames)).is_err() {
                    break;
                }
            }
            Ok(())
        };
        let produced = produce();
        drop(tx);
        let consumed = handle
            .join()
            .map_err(|_| anyhow::anyhow!("the shard writer thread panicked"))?;
        produced?;
        let (writer, enc_t, write_t, rejected) = consumed?;
        times.label_encode += enc_t;
        times.write += write_t;
        Ok((writer, rejected))
    })?;
    let t = Instant::now();
    let counts = ShardCounts {
        rendered: indices.len() as u64,
        rejected: rejected.clone(),
    };
    writer.finish(&counts)?;
    times.write += t.elapsed();
    Ok((rejected, times))
}
