//! The one data path from a clean rendered body sample to a finished training sample, shared by
//! the trainer's on-the-fly loader and `dihgen render --composite`:
//!
//! 1. **Composite** over a depth background ([`crate::composite`]): the body lies in front of the
//!    background at every body pixel (moved toward the camera or rejected, as configured).
//! 2. **Sensor noise** ([`crate::noise`], optional preset): on the body only over real depth (it
//!    has its own noise). A synthetic (procedural) frame is noised whole once per variant when
//!    the pipeline opens (`synthetic_noise_variants`), and then treated as a recorded frame; with
//!    0 variants the whole frame is noised for every sample.
//! 3. **Inpainting** ([`crate::inpaint`], optional): every missing pixel of a composite (the
//!    background's own holes and the sensor noise's shadows, edge and grazing dropouts) is
//!    filled, as `eval --inpaint` and `infer --inpaint` fill real frames before the network. A
//!    background's own holes are filled once, from the background alone, when the pipeline
//!    opens; per sample only the holes the body and its noise leave are filled. A clean body
//!    (nothing composited) is left as is: its zeros are empty space.
//! 4. **Augmentation** ([`crate::augment`]): the paper's pixel dropout of 20 % of the silhouette
//!    and rotation with p = 0.1 by an angle uniform in ±30° (keypoints rotated with it), plus
//!    optional scale jitter, crop and flip. Off in [`Mode::Eval`] (validation is deterministic).
//!    It comes after inpainting: its zeroed pixels and rotated-in corners are the paper's
//!    augmentation, not sensor holes.
//!
//! Keypoints, visibility, the mask and the part map stay consistent through every step: the
//! part map (schema 2; empty for schema-1 samples, which skip all of its work) is resampled
//! and augmented with the mask (left/right ids swapped on a flip), and loses its id wherever
//! the noise or the dropout remove depth (inpainting fills depth, not parts).
//!
//! # Which background
//! - A sample that records `meta.background` was rendered with that frame's intrinsics and a
//!   camera standing on its floor, so it is composited over exactly that frame: the feet stand
//!   on its floor by construction and nothing is resampled.
//! - Any other sample draws a frame from the pool of its fold (`meta.fold`, else the caller's
//!   fold): background folds are tied to body folds, so train bodies only ever see train
//!   backgrounds and the test fold is never touched by training.
//!
//! # Placement of bodies not rendered for their background
//! The body stays where its camera saw it (its depth, size and position in the image are
//! unchanged); only the compositing conflict policy may move it toward the camera (scaling its
//! depth about the camera centre, which keeps every pixel and the mask in place) or reject the
//! pair. A rejected pair draws another frame, up to `draws` frames per sample; when all are
//! rejected (or the sample's matched frame rejects and no other frame fits) the clean body is
//! used unchanged and [`Outcome::background`] is `None`. Such a body does not generally stand on
//! the background's floor: render with the background's cameras (`meta.background`) for that.
//!
//! # Resampling when intrinsics differ
//! The composite takes the background's camera (its intrinsics and size). The body is re-seen
//! through that camera from the same centre and orientation: each background pixel takes the
//! body pixel on the same viewing ray (nearest neighbour); the z-depth of a point is the same in
//! both cameras, so depth values are copied unchanged, and keypoints are re-projected from their
//! camera-frame coordinates. Where the background's field of view is narrower (a Kinect v1 frame,
//! 57° × 43°, covers only the centre of a Kinect v2 body render, 70° × 60°) this is a centre crop
//! scaled by the focal-length ratio (585 / 365 ≈ 1.6 for those two); body parts outside it are cut
//! off and their keypoints become "outside the image" (visibility 0). Where it is wider, the
//! region beyond the body render shows background only, and keypoints that were outside the
//! render stay unannotated.
//!
//! # Reproducibility
//! Every random choice comes from `Rng::for_item(seed ^ stream, item)` with one stream per step
//! (background draw, noise, augmentation), so a sample's result depends only on the seed, its
//! item number and the configuration, and switching one step off does not change the draws of
//! the others.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{ensure, Context, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use dihgen_format::codec::Plane;
use dihgen_types::bounds;
use dihgen_types::camera::Intrinsics;
use dihgen_types::fold::Fold;
use dihgen_types::rng::Rng;
use dihgen_types::sample::SampleMeta;

use crate::augment::{Applied, AugmentConfig, Augmenter};
use crate::background::{BackgroundConfig, BackgroundSet, FoldPolicy};
use crate::composite::{
    composite_into, composite_nearest_into, mask_bounds, CompositeConfig, Conflict, DepthSample,
    MaskSpans,
};
use crate::inpaint::{is_missing, InpaintOptions, Inpainter};
use crate::noise::{NoiseModel, Noiser};

const DRAW_STREAM: u64 = 0xB6D0_0000_0000_0011;
const NOISE_STREAM: u64 = 0x2015_0000_0000_0012;
const AUGMENT_STREAM: u64 = 0xA5A5_0000_0000_0013;
const VARIANT_STREAM: u64 = 0x7A21_0000_0000_0014;
const BACKGROUND_NOISE_STREAM: u64 = 0xB9A0_0000_0000_0015;

/// A background's own holes as filled from it alone: (pixel index, value) per hole.
type Fill = Vec<(u32, f32)>;

/// Gives the composite's pixels off the body that are holes of the background as drawn the
/// background's own fill (`fill`: index and value of each of its holes); returns how many.
fn take_background_fill(depth: &mut [f32], mask: &[u8], fill: &[(u32, f32)]) -> usize {
    let mut n = 0;
    for &(i, v) in fill {
        let i = i as usize;
        // The body may cover the hole, or the noise leave it as it was (a hole).
        if mask[i] == 0 && is_missing(depth[i]) {
            depth[i] = v;
            n += 1;
        }
    }
    n
}

/// For inpainting: the fill of the holes of every background as drawn (each noised variant of
/// a synthetic frame, else the frame itself) from the background alone, computed once, as
/// (pixel index, value) pairs; empty for synthetic frames noised whole per sample (no variants).
fn background_fills(
    backgrounds: &Backgrounds,
    noised: &[Vec<Vec<f32>>],
    noise: Option<&NoiseModel>,
    options: InpaintOptions,
) -> Result<Vec<Vec<Fill>>> {
    backgrounds
        .frames
        .par_iter()
        .enumerate()
        .map(|(i, f)| {
            let drawn: Vec<&Vec<f32>> = match noised.get(i) {
                Some(v) if !v.is_empty() => v.iter().collect(),
                _ if f.synthetic && noise.is_some() => Vec::new(),
                _ => vec![&f.depth],
            };
            let mut inpainter = Inpainter::new();
            drawn
                .into_iter()
                .map(|raw| {
                    let mut d = raw.clone();
                    let k = f.intrinsics;
                    inpainter
                        .inpaint_missing(&mut d, k.width, k.height, options)
                        .with_context(|| {
                            format!(
                                "backgrounds {}: inpainting frame {}",
                                backgrounds.source, f.id
                            )
                        })?;
                    Ok((0u32..)
                        .zip(raw.iter().zip(d))
                        .filter(|(_, (r, _))| is_missing(**r))
                        .map(|(i, (_, v))| (i, v))
                        .collect())
                })
                .collect()
        })
        .collect()
}

/// The noised variants of every synthetic frame of `backgrounds` (empty for other frames),
/// each seeded by the frame's id and the variant's number, so they do not depend on the run.
fn noised_variants(
    backgrounds: &Backgrounds,
    model: &NoiseModel,
    variants: u32,
) -> Vec<Vec<Vec<f32>>> {
    use rayon::prelude::*;
    backgrounds
        .frames
        .par_iter()
        .map(|f| {
            if !f.synthetic || variants == 0 {
                return Vec::new();
            }
            let id_hash = dihgen_types::rng::Fnv::of(f.id.as_bytes());
            let mut noiser = Noiser::new();
            (0..variants as u64)
                .map(|v| {
                    let mut depth = f.depth.clone();
                    let mut rng = Rng::for_item(id_hash ^ BACKGROUND_NOISE_STREAM, v);
                    noiser.apply(&mut depth, None, &f.intrinsics, model, &mut rng);
                    depth
                })
                .collect()
        })
        .collect()
}

/// Sensor noise preset: `none`, `kinect_v1` or `kinect_v2` in config files and on the command
/// line (`kinect-v1` and `kinect-v2` are accepted too).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NoisePreset {
    /// Clean depth.
    None,
    /// Kinect v1 (structured light): [`NoiseModel::kinect_v1`].
    #[serde(alias = "kinect-v1")]
    KinectV1,
    /// Kinect v2 (time of flight): [`NoiseModel::kinect_v2`].
    #[serde(alias = "kinect-v2")]
    KinectV2,
}

impl std::str::FromStr for NoisePreset {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        match s {
            "none" => Ok(Self::None),
            "kinect_v1" | "kinect-v1" => Ok(Self::KinectV1),
            "kinect_v2" | "kinect-v2" => Ok(Self::KinectV2),
            _ => Err(format!(
                "unknown noise {s:?} (expected none, kinect_v1 or kinect_v2)"
            )),
        }
    }
}

impl NoisePreset {
    /// The preset's name as config files write it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::None => "none",
            Self::KinectV1 => "kinect_v1",
            Self::KinectV2 => "kinect_v2",
        }
    }

    /// The noise model, or `None` for clean depth.
    pub fn model(self) -> Option<NoiseModel> {
        match self {
            Self::None => None,
            Self::KinectV1 => Some(NoiseModel::kinect_v1()),
            Self::KinectV2 => Some(NoiseModel::kinect_v2()),
        }
    }
}

/// What compositing does when the background is in front of the body somewhere.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OnConflict {
    /// Move the body toward the camera (down to `min_scale` of its depth), else reject.
    MoveCloser,
    /// Reject the pair.
    Reject,
}

/// The `[pipeline]` section of the train TOML (also used by `render --composite`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PipelineConfig {
    /// Folder of depth backgrounds (16-bit mm PNG or EXR, with `camera-intrinsics.txt`), or
    /// `default` for the embedded procedural set; absent: no compositing (clean bodies).
    pub backgrounds: Option<PathBuf>,
    /// Millimeter values that mean "no data" in background PNGs.
    pub invalid_mm: Vec<u16>,
    /// Background intrinsics when the folder has no `camera-intrinsics.txt` (or to override it).
    pub background_intrinsics: Option<Intrinsics>,
    /// Train/val/test fractions of the background frames.
    pub folds: [f64; 3],
    pub fold_policy: FoldPolicy,
    /// Required gap between the body and the background behind it, meters.
    pub margin: f32,
    pub on_conflict: OnConflict,
    /// Smallest depth scale `MoveCloser` may apply.
    pub min_scale: f32,
    /// Keypoint visibility after compositing (`label::apply_visibility`): how far (meters) in
    /// front of a joint its own body part may lie for the joint to be visible (see
    /// `LabelConfig::visibility_tolerance`). Samples without a part map keep the schema-1
    /// depth-only test.
    pub visibility_tolerance: f32,
    /// Background frames tried per sample before falling back to the clean body.
    pub draws: u32,
    pub noise: NoisePreset,
    /// Noised copies made of each synthetic (procedural) background when the pipeline opens;
    /// a sample draws one and gets noise on its body only, as over a recorded frame. 0 noises
    /// the whole frame for every sample instead (fresh background noise, about 20× slower).
    pub synthetic_noise_variants: u32,
    /// Fill the missing depth of composites after the noise and before augmentation (see the
    /// module docs).
    pub inpaint: bool,
    /// Inpainting neighbourhood radius, pixels.
    pub inpaint_radius: u32,
    pub augment: AugmentConfig,
}

impl Default for PipelineConfig {
    fn default() -> Self {
        let b = BackgroundConfig::default();
        let c = CompositeConfig::default();
        let min_scale = match c.conflict {
            Conflict::MoveCloser { min_scale } => min_scale,
            Conflict::Reject => 0.5,
        };
        Self {
            backgrounds: None,
            invalid_mm: b.invalid_mm,
            background_intrinsics: None,
            folds: b.folds,
            fold_policy: FoldPolicy::Sorted,
            margin: c.margin,
            on_conflict: OnConflict::MoveCloser,
            min_scale,
            visibility_tolerance: dihgen_types::label::VISIBILITY_TOLERANCE_M,
            draws: 8,
            noise: NoisePreset::None,
            synthetic_noise_variants: 4,
            inpaint: false,
            inpaint_radius: InpaintOptions::default().radius,
            augment: AugmentConfig::default(),
        }
    }
}

impl PipelineConfig {
    /// Clean bodies, no noise, no augmentation: the data exactly as rendered.
    pub fn clean() -> Self {
        Self {
            augment: AugmentConfig::none(),
            ..Default::default()
        }
    }

    /// Checks value ranges, naming the setting.
    pub fn validate(&self) -> Result<()> {
        ensure!(
            self.synthetic_noise_variants <= 64,
            "pipeline.synthetic_noise_variants must be at most 64 (each is a frame in memory), got {}",
            self.synthetic_noise_variants
        );
        ensure!(
            (1..=16).contains(&self.inpaint_radius),
            "pipeline.inpaint_radius must be in 1..=16 pixels, got {}",
            self.inpaint_radius
        );
        let a = &self.augment;
        bounds::AUGMENT_PIXEL_DROPOUT.check(a.pixel_dropout)?;
        bounds::AUGMENT_ROTATION_PROBABILITY.check(a.rotation_probability)?;
        bounds::AUGMENT_FLIP_PROBABILITY.check(a.flip_probability)?;
        bounds::AUGMENT_ROTATION_MAX_DEG.check(a.rotation_max_deg)?;
        bounds::AUGMENT_SCALE.check_span(a.scale)?;
        if let Some([w, h]) = a.crop {
            ensure!(
                w >= 1 && h >= 1,
                "pipeline.augment.crop must be at least 1×1"
            );
        }
        bounds::PIPELINE_MARGIN.check(self.margin)?;
        bounds::PIPELINE_VISIBILITY_TOLERANCE.check(self.visibility_tolerance)?;
        if let Some(k) = &self.background_intrinsics {
            bounds::check_intrinsics("pipeline.background_intrinsics", k)?;
        }
        ensure!(
            self.min_scale > 0.0 && self.min_scale <= 1.0,
            "pipeline.min_scale must be in (0, 1], got {}",
            self.min_scale
        );
        ensure!(self.draws >= 1, "pipeline.draws must be at least 1");
        let sum: f64 = self.folds.iter().sum();
        ensure!(
            self.folds.iter().all(|f| *f >= 0.0) && (sum - 1.0).abs() < 1e-9,
            "pipeline.folds must be non-negative and sum to 1, got {:?}",
            self.folds
        );
        Ok(())
    }

    fn inpaint_options(&self) -> InpaintOptions {
        InpaintOptions {
            radius: self.inpaint_radius,
        }
    }

    fn background_config(&self) -> BackgroundConfig {
        BackgroundConfig {
            invalid_mm: self.invalid_mm.clone(),
            intrinsics: self.background_intrinsics,
            folds: self.folds,
            fold_policy: self.fold_policy,
        }
    }

    fn composite_config(&self) -> CompositeConfig {
        CompositeConfig {
            margin: self.margin,
            conflict: match self.on_conflict {
                OnConflict::MoveCloser => Conflict::MoveCloser {
                    min_scale: self.min_scale,
                },
                OnConflict::Reject => Conflict::Reject,
            },
            visibility_tolerance: self.visibility_tolerance,
        }
    }
}

/// One background frame held in memory.
#[derive(Debug, Clone, PartialEq)]
pub struct Frame {
    /// Id as samples record it (`BackgroundRef::id`): the path relative to the folder, or
    /// `default/<name>` for the embedded set.
    pub id: String,
    pub intrinsics: Intrinsics,
    /// Depth in meters, row-major, 0 = no data.
    pub depth: Vec<f32>,
    pub fold: Fold,
    /// Clean synthetic depth (procedural rooms): sensor noise then covers the whole frame (once
    /// per noised variant, see `PipelineConfig::synthetic_noise_variants`).
    pub synthetic: bool,
}

/// A pool of background frames by id and by fold, decoded once and shared by all workers.
#[derive(Debug, Clone)]
pub struct Backgrounds {
    source: String,
    frames: Vec<Frame>,
    by_id: BTreeMap<String, usize>,
    by_fold: [Vec<usize>; 3],
}

impl Backgrounds {
    /// A pool from frames already in memory (e.g. the embedded procedural set); `source` names it
    /// in messages. Ids must be unique and depth sizes must match their intrinsics.
    pub fn from_frames(source: &str, frames: Vec<Frame>) -> Result<Self> {
        let mut by_id = BTreeMap::new();
        let mut by_fold: [Vec<usize>; 3] = Default::default();
        for (i, f) in frames.iter().enumerate() {
            let n = f.intrinsics.width as usize * f.intrinsics.height as usize;
            ensure!(
                f.depth.len() == n && n > 0,
                "backgrounds {source}: frame {} has {} depth values, its intrinsics say {}×{}",
                f.id,
                f.depth.len(),
                f.intrinsics.width,
                f.intrinsics.height
            );
            ensure!(
                by_id.insert(f.id.clone(), i).is_none(),
                "backgrounds {source}: frame id {} appears twice",
                f.id
            );
            by_fold[f.fold.index()].push(i);
        }
        ensure!(!frames.is_empty(), "backgrounds {source}: no frames");
        Ok(Self {
            source: source.to_string(),
            frames,
            by_id,
            by_fold,
        })
    }

    /// Loads every frame of a background folder, or of the embedded set for `default` (decoded
    /// in parallel, kept in memory: about 1.2 MB per 640×480 frame).
    pub(crate) fn open_folder(dir: &Path, config: &BackgroundConfig) -> Result<Self> {
        let set = BackgroundSet::open_source(dir, config)?;
        let frames = (0..set.frames.len())
            .into_par_iter()
            .map(|i| {
                Ok(Frame {
                    id: set.frame_id(i),
                    intrinsics: set.intrinsics,
                    depth: set.load(i)?.depth,
                    fold: set.frames[i].1,
                    synthetic: set.is_embedded(),
                })
            })
            .collect::<Result<Vec<_>>>()?;
        Self::from_frames(&dir.display().to_string(), frames)
    }

    /// Where the frames came from (for messages).
    pub fn source(&self) -> &str {
        &self.source
    }

    /// All frames, in load order.
    pub fn frames(&self) -> &[Frame] {
        &self.frames
    }

    /// The frame with this id.
    pub fn get(&self, id: &str) -> Option<&Frame> {
        self.position(id).map(|i| &self.frames[i])
    }

    /// Index (into [`Self::frames`]) of the frame with this id.
    pub fn position(&self, id: &str) -> Option<usize> {
        self.by_id.get(id).copied()
    }

    /// Indices (into [`Self::frames`]) of the frames of a fold.
    pub fn pool(&self, fold: Fold) -> &[usize] {
        &self.by_fold[fold.index()]
    }
}

/// Whether the random augmentation runs.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Mode {
    /// Training: composite, noise and the configured augmentation.
    Train,
    /// Validation and finished-sample export without augmentation: composite and noise only,
    /// deterministic per (seed, item).
    Eval,
}

/// Per-thread buffers of the pipeline.
#[derive(Debug, Default)]
pub struct Workspace {
    noiser: Noiser,
    inpainter: Inpainter,
    augmenter: Augmenter,
    resampled: Option<DepthSample>,
    /// Mask spans of the body, of its reprojection, and of the sample as composited.
    body_spans: MaskSpans,
    resampled_spans: MaskSpans,
    spans: MaskSpans,
    scratch: Option<DepthSample>,
    out: Option<DepthSample>,
}

impl Workspace {
    pub fn new() -> Self {
        Self::default()
    }

    /// The sample produced by the last [`Pipeline::process`] call.
    pub fn sample(&self) -> &DepthSample {
        self.out
            .as_ref()
            .expect("Workspace::sample called before Pipeline::process")
    }

    /// Takes the last produced sample out of the workspace.
    pub fn take_sample(&mut self) -> Option<DepthSample> {
        self.out.take()
    }
}

/// What the pipeline did to one sample.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Id of the background composited over; `None` for a clean body (no backgrounds configured,
    /// or every draw rejected).
    pub background: Option<String>,
    /// Whether that background was the sample's matched frame (`meta.background`).
    pub matched: bool,
    /// Depth scale applied to the body by compositing (1 when untouched).
    pub scale: f32,
    /// Background frames tried (rejections + the accepted one).
    pub draws: u32,
    /// Whether the body was resampled into a background camera with other intrinsics.
    pub resampled: bool,
    /// Pixels filled by inpainting (0 when it is off).
    pub inpainted: usize,
    /// The augmentation applied (`None` in [`Mode::Eval`]).
    pub augment: Option<Applied>,
}

/// The configured data path; immutable, shared by the loader threads.
#[derive(Debug, Clone)]
pub struct Pipeline {
    config: PipelineConfig,
    backgrounds: Option<std::sync::Arc<Backgrounds>>,
    /// Per frame of `backgrounds`: its noised variants (synthetic frames with a noise model and
    /// `synthetic_noise_variants` > 0), else none.
    noised: std::sync::Arc<Vec<Vec<Vec<f32>>>>,
    /// With `inpaint`: per frame, the fill of each background as drawn (see
    /// `background_fills`).
    fills: std::sync::Arc<Vec<Vec<Fill>>>,
    composite: CompositeConfig,
    noise: Option<NoiseModel>,
    augment: AugmentConfig,
}

impl Pipeline {
    /// A pipeline over `backgrounds` (or clean bodies with `None`); `config.backgrounds` is not
    /// read here.
    pub fn new(
        config: &PipelineConfig,
        backgrounds: Option<std::sync::Arc<Backgrounds>>,
    ) -> Result<Self> {
        config.validate()?;
        let noise = config.noise.model();
        let noised = match (&backgrounds, noise) {
            (Some(b), Some(model)) => noised_variants(b, &model, config.synthetic_noise_variants),
            _ => Vec::new(),
        };
        let fills = match &backgrounds {
            Some(b) if config.inpaint => {
                background_fills(b, &noised, noise.as_ref(), config.inpaint_options())?
            }
            _ => Vec::new(),
        };
        Ok(Self {
            config: config.clone(),
            backgrounds,
            noised: std::sync::Arc::new(noised),
            fills: std::sync::Arc::new(fills),
            composite: config.composite_config(),
            noise,
            augment: config.augment,
        })
    }

    /// A pipeline with the backgrounds of `config.backgrounds` loaded (if set).
    pub fn open(config: &PipelineConfig) -> Result<Self> {
        config.validate()?;
        let backgrounds = match &config.backgrounds {
            Some(dir) => Some(std::sync::Arc::new(
                Backgrounds::open_folder(dir, &config.background_config())
                    .with_context(|| format!("pipeline.backgrounds = {}", dir.display()))?,
            )),
            None => None,
        };
        Self::new(config, backgrounds)
    }

    pub fn config(&self) -> &PipelineConfig {
        &self.config
    }

    pub fn backgrounds(&self) -> Option<&Backgrounds> {
        self.backgrounds.as_deref()
    }

    /// The depth of frame `index` as drawn: its noised `variant`, else the frame itself.
    fn drawn_depth<'a>(
        &'a self,
        bgs: &'a Backgrounds,
        index: usize,
        variant: Option<usize>,
    ) -> &'a [f32] {
        match variant {
            Some(v) => &self.noised[index][v],
            None => &bgs.frames[index].depth,
        }
    }

    /// Checks that the fold `fold` has background frames (call once before loading that fold).
    pub fn check_fold(&self, fold: Fold) -> Result<()> {
        if let Some(b) = &self.backgrounds {
            ensure!(
                !b.pool(fold).is_empty(),
                "backgrounds {}: no frame in the {} fold ({} frames: {} train, {} val, {} test); \
                 adjust pipeline.folds",
                b.source,
                fold,
                b.frames.len(),
                b.pool(Fold::Train).len(),
                b.pool(Fold::Val).len(),
                b.pool(Fold::Test).len()
            );
        }
        Ok(())
    }

    /// Runs the data path on `body` (a clean render with its `meta`), leaving the result in
    /// `ws` ([`Workspace::sample`]). `fold` is used when the sample records none; `seed` and
    /// `item` select the random streams.
    #[allow(clippy::too_many_arguments)]
    pub fn process(
        &self,
        ws: &mut Workspace,
        body: &DepthSample,
        meta: &SampleMeta,
        fold: Fold,
        seed: u64,
        item: u64,
        mode: Mode,
    ) -> Result<Outcome> {
        let mut s = ws.out.take().unwrap_or_else(|| empty(body.intrinsics));
        copy_sample(body, &mut s);
        let r = self.process_in_place(ws, &mut s, meta, fold, seed, item, mode);
        ws.out = Some(s);
        r
    }

    /// As [`Self::process`], turning `sample` (the clean body on entry) into the finished sample
    /// without copying it when nothing is composited (the loader's fast path).
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn process_in_place(
        &self,
        ws: &mut Workspace,
        sample: &mut DepthSample,
        meta: &SampleMeta,
        fold: Fold,
        seed: u64,
        item: u64,
        mode: Mode,
    ) -> Result<Outcome> {
        let fold = meta.fold.unwrap_or(fold);
        let mut outcome = Outcome {
            background: None,
            matched: false,
            scale: 1.0,
            draws: 0,
            resampled: false,
            inpainted: 0,
            augment: None,
        };
        let mut synthetic = false;
        // The accepted background: frame index and noised variant.
        let mut drawn = None;
        if let Some(bgs) = &self.backgrounds {
            let body: &DepthSample = sample;
            let mut out = ws.scratch.take().unwrap_or_else(|| empty(body.intrinsics));
            let mut rng = Rng::for_item(seed ^ DRAW_STREAM, item);
            let matched = match &meta.background {
                Some(r) => Some(bgs.position(&r.id).with_context(|| {
                    format!(
                        "sample {} was rendered for background {}, which backgrounds {} lack",
                        meta.key, r.id, bgs.source
                    )
                })?),
                None => None,
            };
            let pool = bgs.pool(fold);
            // The body re-seen through the last background camera (frames of a folder share
            // one), and the body's mask bounds in whichever image is composited.
            let mut resampled_for: Option<Intrinsics> = None;
            ws.body_spans
                .fill(&body.mask, body.intrinsics.width as usize);
            let mut variant_rng = Rng::for_item(seed ^ VARIANT_STREAM, item);
            for attempt in 0..self.config.draws {
                let index = match (attempt, matched) {
                    (0, Some(i)) => i,
                    _ if pool.is_empty() => break,
                    _ => pool[rng.below(pool.len() as u64) as usize],
                };
                let frame = &bgs.frames[index];
                // A noised variant of a synthetic frame stands in for it, as a recorded frame.
                let variant = match self.noised.get(index) {
                    Some(v) if !v.is_empty() => Some(variant_rng.below(v.len() as u64) as usize),
                    _ => None,
                };
                let depth = self.drawn_depth(bgs, index, variant);
                outcome.draws += 1;
                let resample = frame.intrinsics != body.intrinsics;
                let (src, spans) = if resample {
                    let r = ws.resampled.get_or_insert_with(|| empty(frame.intrinsics));
                    if resampled_for != Some(frame.intrinsics) {
                        reproject_into(body, ws.body_spans.bounds, frame.intrinsics, r);
                        resampled_for = Some(frame.intrinsics);
                        ws.resampled_spans
                            .fill(&r.mask, r.intrinsics.width as usize);
                    }
                    (&*r, &ws.resampled_spans)
                } else {
                    (body, &ws.body_spans)
                };
                let bounds = spans.bounds;
                // A rejected draw costs only the scan of the body's bounds: `composite_into`
                // rejects before it copies anything.
                let exact = attempt == 0 && matched.is_some() && !resample;
                // A body rendered for this frame is composited by the nearest surface: moving it
                // would lift its feet off the frame's floor.
                if exact {
                    composite_nearest_into(
                        src,
                        bounds,
                        depth,
                        self.composite.visibility_tolerance,
                        &mut out,
                    )
                    .with_context(|| format!("sample {} over {}", meta.key, frame.id))?;
                }
                let composited = if exact {
                    Some(1.0)
                } else {
                    composite_into(src, bounds, depth, &self.composite, &mut out)
                        .with_context(|| format!("sample {} over {}", meta.key, frame.id))?
                };
                if let Some(scale) = composited {
                    // The composite keeps the mask it was given, except where the nearest
                    // surface is the background's.
                    if exact {
                        ws.spans.fill(&out.mask, out.intrinsics.width as usize);
                    } else {
                        ws.spans.clone_from(spans);
                    }
                    outcome.background = Some(frame.id.clone());
                    outcome.matched = attempt == 0 && matched.is_some();
                    outcome.scale = scale;
                    outcome.resampled = resample;
                    synthetic = frame.synthetic && variant.is_none();
                    drawn = Some((index, variant));
                    break;
                }
            }
            if matched.is_none() && pool.is_empty() {
                self.check_fold(fold)
                    .with_context(|| format!("sample {}", meta.key))?;
            }
            if outcome.background.is_some() {
                std::mem::swap(sample, &mut out);
            } else {
                ws.spans.clone_from(&ws.body_spans);
            }
            ws.scratch = Some(out);
        } else {
            ws.spans
                .fill(&sample.mask, sample.intrinsics.width as usize);
        }
        if let Some(model) = &self.noise {
            let mut rng = Rng::for_item(seed ^ NOISE_STREAM, item);
            let k = sample.intrinsics;
            if synthetic {
                ws.noiser
                    .apply(&mut sample.depth, None, &k, model, &mut rng);
            } else {
                ws.noiser.apply_within(
                    &mut sample.depth,
                    &sample.mask,
                    &ws.spans,
                    &k,
                    model,
                    &mut rng,
                );
            }
            if !sample.parts.is_empty() {
                crate::noise::clear_parts_without_depth(
                    &mut sample.parts,
                    &sample.depth,
                    &ws.spans,
                    k.width as usize,
                );
            }
        }
        // A clean body's zeros are empty space, not sensor holes: only composites are filled.
        if let (true, Some((index, variant))) = (self.config.inpaint, drawn) {
            // The background's own holes off the body take its fill, computed once; the holes
            // the body and its noise leave are filled here.
            if let Some(fill) = self
                .fills
                .get(index)
                .and_then(|f| f.get(variant.unwrap_or(0)))
            {
                outcome.inpainted += take_background_fill(&mut sample.depth, &sample.mask, fill);
            }
            let k = sample.intrinsics;
            outcome.inpainted += ws
                .inpainter
                .inpaint_missing(
                    &mut sample.depth,
                    k.width,
                    k.height,
                    self.config.inpaint_options(),
                )
                .with_context(|| format!("sample {}: inpainting", meta.key))?;
        }
        if mode == Mode::Train && !self.config.augment.is_none() {
            let mut rng = Rng::for_item(seed ^ AUGMENT_STREAM, item);
            outcome.augment =
                Some(
                    ws.augmenter
                        .apply_within(sample, &ws.spans, &self.augment, &mut rng),
                );
        }
        Ok(outcome)
    }
}

fn empty(k: Intrinsics) -> DepthSample {
    DepthSample {
        intrinsics: k,
        depth: Vec::new(),
        mask: Vec::new(),
        parts: Vec::new(),
        people: Vec::new(),
    }
}

fn copy_sample(src: &DepthSample, dst: &mut DepthSample) {
    dst.intrinsics = src.intrinsics;
    dst.depth.clear();
    dst.depth.extend_from_slice(&src.depth);
    dst.mask.clear();
    dst.mask.extend_from_slice(&src.mask);
    dst.parts.clear();
    dst.parts.extend_from_slice(&src.parts);
    dst.people.clone_from(&src.people);
}

/// Re-sees `body` through a camera with intrinsics `to` at the same centre and orientation
/// (nearest neighbour along viewing rays; see the module notes on resampling).
pub fn reproject(body: &DepthSample, to: Intrinsics) -> DepthSample {
    let mut out = empty(to);
    let bounds = mask_bounds(&body.mask, body.intrinsics.width as usize);
    reproject_into(body, bounds, to, &mut out);
    out
}

/// [`reproject`] into `out`; `bounds` are the body's mask bounds.
fn reproject_into(
    body: &DepthSample,
    bounds: Option<[usize; 4]>,
    to: Intrinsics,
    out: &mut DepthSample,
) {
    let k = body.intrinsics;
    let (w, h) = (to.width as usize, to.height as usize);
    let src = |u: usize, c: f32, f: f32, sc: f32, sf: f32, n: u32| -> Option<usize> {
        let s = ((u as f32 - c) / f * sf + sc).round();
        (s >= 0.0 && s < n as f32).then_some(s as usize)
    };
    let cols: Vec<Option<usize>> = (0..w)
        .map(|u| src(u, to.cx, to.fx, k.cx, k.fx, k.width))
        .collect();
    out.intrinsics = to;
    out.depth.clear();
    out.depth.resize(w * h, 0.0);
    out.mask.clear();
    out.mask.resize(w * h, 0);
    let parts = !body.parts.is_empty();
    out.parts.clear();
    if parts {
        out.parts.resize(w * h, 0);
    }
    let kw = k.width as usize;
    // Outside its mask a clean body has no data: copy only what maps into the mask's bounds.
    let [bx0, bx1, by0, by1] = bounds.unwrap_or([0, kw, 0, k.height as usize]);
    let ucols: Vec<(usize, usize)> = cols
        .iter()
        .enumerate()
        .filter_map(|(u, c)| c.filter(|su| (bx0..bx1).contains(su)).map(|su| (u, su)))
        .collect();
    let outside_mask_is_empty = body
        .depth
        .iter()
        .zip(&body.mask)
        .all(|(d, m)| *m != 0 || *d == 0.0);
    for v in 0..h {
        let Some(sv) = src(v, to.cy, to.fy, k.cy, k.fy, k.height) else {
            continue;
        };
        let (drow, mrow) = (
            &mut out.depth[v * w..(v + 1) * w],
            &mut out.mask[v * w..(v + 1) * w],
        );
        let (srow_d, srow_m) = (
            &body.depth[sv * kw..(sv + 1) * kw],
            &body.mask[sv * kw..(sv + 1) * kw],
        );
        if outside_mask_is_empty {
            if !(by0..by1).contains(&sv) {
                continue;
            }
            for &(u, su) in &ucols {
                drow[u] = srow_d[su];
                mrow[u] = srow_m[su];
            }
        } else {
            for (u, c) in cols.iter().enumerate() {
                if let Some(su) = *c {
                    drow[u] = srow_d[su];
                    mrow[u] = srow_m[su];
                }
            }
        }
        if parts {
            // Parts lie on the mask only, so its columns are all there is to copy.
            let (prow, srow_p) = (
                &mut out.parts[v * w..(v + 1) * w],
                &body.parts[sv * kw..(sv + 1) * kw],
            );
            if (by0..by1).contains(&sv) {
                for &(u, su) in &ucols {
                    prow[u] = srow_p[su];
                }
            }
        }
    }
    out.people.clone_from(&body.people);
    for kp in out.people.iter_mut().flatten() {
        if kp.visibility == 0 || kp.camera[2] <= 0.0 {
            kp.visibility = 0;
            continue;
        }
        kp.pixel = to.project(glam::Vec3::from_array(kp.camera));
        if !to.contains(kp.pixel) {
            kp.visibility = 0;
        }
    }
}

/// Person `i` of `meta` must have mask id `i + 1` (the mask's numbering of the people).
fn check_mask_ids(meta: &SampleMeta) -> Result<()> {
    for (i, p) in meta.people.iter().enumerate() {
        ensure!(
            p.mask_id as usize == i + 1,
            "sample {}: person {i} has mask id {}, expected {}",
            meta.key,
            p.mask_id,
            i + 1
        );
    }
    Ok(())
}

/// The clean body sample of a decoded shard entry: depth in meters, mask, part map (`None`
/// for samples without one: the sample's parts stay empty), and the keypoints of `meta`
/// (person `i` must have mask id `i + 1`).
pub fn body_sample(
    meta: &SampleMeta,
    depth_mm: &Plane<u16>,
    mask: &Plane<u8>,
    parts: Option<&Plane<u8>>,
) -> Result<DepthSample> {
    let k = meta.intrinsics;
    ensure!(
        (depth_mm.width, depth_mm.height) == (k.width, k.height)
            && (mask.width, mask.height) == (k.width, k.height),
        "sample {}: depth is {}×{} and mask {}×{}, the intrinsics say {}×{}",
        meta.key,
        depth_mm.width,
        depth_mm.height,
        mask.width,
        mask.height,
        k.width,
        k.height
    );
    if let Some(p) = parts {
        ensure!(
            (p.width, p.height) == (k.width, k.height),
            "sample {}: parts.png is {}×{}, the intrinsics say {}×{}",
            meta.key,
            p.width,
            p.height,
            k.width,
            k.height
        );
    }
    check_mask_ids(meta)?;
    Ok(DepthSample {
        intrinsics: k,
        depth: depth_mm.data.iter().map(|&mm| mm as f32 * 1e-3).collect(),
        mask: mask.data.clone(),
        parts: parts.map(|p| p.data.clone()).unwrap_or_default(),
        people: meta.people.iter().map(|p| p.keypoints.clone()).collect(),
    })
}

crate::simd::simd_dispatch!(
    /// Big-endian 16-bit millimeters (a PNG's samples) to meters.
    fn be_mm_to_m => be_mm_to_m_body(bytes: &[u8], out: &mut [f32])
);

#[inline(always)]
fn be_mm_to_m_body(bytes: &[u8], out: &mut [f32]) {
    for (o, c) in out.iter_mut().zip(bytes.chunks_exact(2)) {
        *o = u16::from_be_bytes([c[0], c[1]]) as f32 * 1e-3;
    }
}

/// Decodes a shard entry straight into `out`, reusing its buffers: the 16-bit millimeter depth
/// PNG to meters, the 8-bit mask PNG, the 8-bit part map PNG when the sample has one (else
/// `out.parts` is left empty), and the keypoints of `meta` (as [`body_sample`], without the
/// intermediate images). `buf` is scratch space kept by the caller.
pub fn decode_body_into(
    meta: &SampleMeta,
    depth_png: &[u8],
    mask_png: &[u8],
    parts_png: Option<&[u8]>,
    out: &mut DepthSample,
    buf: &mut Vec<u8>,
) -> Result<()> {
    let k = meta.intrinsics;
    let n = k.width as usize * k.height as usize;
    // The png crate directly: no colour transformations and no checksum verification (the
    // shard's SHA-256 sidecar guards the bytes), decoding into the caller's buffers.
    fn read(
        bytes: &[u8],
        meta: &SampleMeta,
        what: &str,
        depth: png::BitDepth,
        out: &mut Vec<u8>,
    ) -> Result<()> {
        let k = meta.intrinsics;
        let mut d = png::Decoder::new(std::io::Cursor::new(bytes));
        d.set_transformations(png::Transformations::IDENTITY);
        d.ignore_checksums(true);
        let mut r = d
            .read_info()
            .with_context(|| format!("sample {}: {what}: not a valid PNG", meta.key))?;
        let (color, bits) = r.output_color_type();
        let (w, h) = (r.info().width, r.info().height);
        ensure!(
            color == png::ColorType::Grayscale && bits == depth && (w, h) == (k.width, k.height),
            "sample {}: {what} is a {color:?} {bits:?}-bit {w}×{h} PNG, expected grayscale \
             {depth:?}-bit {}×{} (the intrinsics)",
            meta.key,
            k.width,
            k.height
        );
        out.resize(r.output_buffer_size().unwrap_or(0), 0);
        r.next_frame(out)
            .with_context(|| format!("sample {}: {what}: corrupt PNG data", meta.key))?;
        Ok(())
    }
    read(depth_png, meta, "depth.png", png::BitDepth::Sixteen, buf)?;
    out.depth.resize(n, 0.0);
    be_mm_to_m(&buf[..2 * n], &mut out.depth);
    read(
        mask_png,
        meta,
        "mask.png",
        png::BitDepth::Eight,
        &mut out.mask,
    )?;
    out.mask.truncate(n);
    match parts_png {
        Some(bytes) => {
            read(
                bytes,
                meta,
                "parts.png",
                png::BitDepth::Eight,
                &mut out.parts,
            )?;
            out.parts.truncate(n);
        }
        None => out.parts.clear(),
    }
    check_mask_ids(meta)?;
    out.intrinsics = k;
    out.people.clear();
    out.people
        .extend(meta.people.iter().map(|p| p.keypoints.clone()));
    Ok(())
}

/// The label record of a finished sample: `meta` with the intrinsics, keypoints, visibility,
/// boxes and mask areas of `sample`, and the camera and the background's floor plane rolled and
/// mirrored as the augmentation did (`world` coordinates and `world_to_camera` otherwise
/// describe the clean render; a depth scale from compositing is in [`Outcome::scale`]; props'
/// `prop_to_camera` turn with the camera frame, and a depth scale s < 1 moves them s times
/// closer, shrunk with the body).
/// `background` is kept only when the composite used that matched frame.
pub fn finished_meta(meta: &SampleMeta, sample: &DepthSample, outcome: &Outcome) -> SampleMeta {
    let mut m = meta.clone();
    let k = sample.intrinsics;
    m.intrinsics = k;
    if outcome.scale != 1.0 {
        for prop in &mut m.props {
            for row in prop.prop_to_camera.iter_mut().take(3) {
                for v in row.iter_mut() {
                    *v *= outcome.scale;
                }
            }
        }
    }
    for (person, kps) in m.people.iter_mut().zip(&sample.people) {
        person.keypoints = kps.clone();
        person.bbox_keypoints = dihgen_types::label::keypoint_bbox(kps);
        let (bbox, area) = dihgen_types::label::mask_bbox(&sample.mask, k.width, person.mask_id);
        person.bbox_mask = bbox;
        person.mask_area = area;
    }
    if let Some(a) = &outcome.augment {
        let t = a.rotation_deg.to_radians();
        let (c, s) = (t.cos(), t.sin());
        let f = if a.flipped { -1.0 } else { 1.0 };
        // Camera-frame points map as p' = R·F·p (augment's convention).
        let rf = [[c * f, -s, 0.0], [s * f, c, 0.0], [0.0, 0.0, 1.0]];
        let w = meta.world_to_camera;
        let mut out = w;
        for (r, row) in rf.iter().enumerate() {
            for col in 0..4 {
                out[r][col] = (0..3).map(|j| row[j] * w[j][col]).sum();
            }
        }
        m.world_to_camera = out;
        // Props move with the camera frame too; on a flip their x axis turns with them, so that
        // it still points to the (mirrored) sitter's left and the frame stays right-handed.
        for prop in &mut m.props {
            let p = prop.prop_to_camera;
            for (out, row) in prop.prop_to_camera.iter_mut().zip(&rf) {
                for (col, v) in out.iter_mut().enumerate() {
                    let flip = if col == 0 { f } else { 1.0 };
                    *v = flip * (0..3).map(|j| row[j] * p[j][col]).sum::<f32>();
                }
            }
        }
        // The floor plane n·p + d = 0 moves with the camera frame: n' = R·F·n (orthonormal).
        if let Some(bg) = &mut m.background {
            let n = [bg.floor[0], bg.floor[1], bg.floor[2]];
            for (r, row) in rf.iter().enumerate() {
                bg.floor[r] = (0..3).map(|j| row[j] * n[j]).sum();
            }
        }
    }
    if !outcome.matched {
        m.background = None;
    }
    m
}

#[cfg(test)]
mod tests {
    use super::*;
    use dihgen_testkit::assert_mentions;

    fn k(w: u32, h: u32, f: f32) -> Intrinsics {
        Intrinsics {
            width: w,
            height: h,
            fx: f,
            fy: f,
            cx: (w as f32 - 1.0) / 2.0,
            cy: (h as f32 - 1.0) / 2.0,
        }
    }

    /// A box-shaped "body" at depth `z` with a keypoint at its centre.
    fn body(k: Intrinsics, z: f32) -> DepthSample {
        let (w, h) = (k.width as usize, k.height as usize);
        let mut depth = vec![0.0; w * h];
        let mut mask = vec![0; w * h];
        for y in h / 4..3 * h / 4 {
            for x in w / 3..2 * w / 3 {
                depth[y * w + x] = z;
                mask[y * w + x] = 1;
            }
        }
        let (u, v) = ((w / 2) as f32, (h / 2) as f32);
        let camera = k.unproject(u, v, z).to_array();
        DepthSample::neck_only(k, depth, mask, camera, [u, v])
    }

    #[test]
    fn reprojection_into_a_narrower_lens_is_a_centre_crop_keeping_depth_and_rays() {
        let wide = k(64, 48, 40.0);
        let narrow = k(64, 48, 80.0);
        let b = body(wide, 2.0);
        let r = reproject(&b, narrow);
        assert_eq!(r.intrinsics, narrow);
        // The body's box (a third of the width in the wide image) now spans two thirds.
        let cols = (0..64).filter(|&x| r.mask[24 * 64 + x] != 0).count();
        assert!((40..=44).contains(&cols), "{cols}");
        for (d, m) in r.depth.iter().zip(&r.mask) {
            assert_eq!(*d, if *m != 0 { 2.0 } else { 0.0 });
        }
        let kp = &r.people[0][0];
        assert_eq!(kp.visibility, 2);
        let p = narrow.project(glam::Vec3::from_array(kp.camera));
        assert_eq!(p, kp.pixel);
        let (u, v) = (kp.pixel[0].round() as usize, kp.pixel[1].round() as usize);
        assert_eq!(r.mask[v * 64 + u], 1);
        // A keypoint near the wide image's border leaves the narrow one.
        let mut b2 = b.clone();
        b2.people[0][0].camera = wide.unproject(2.0, 24.0, 2.0).to_array();
        b2.people[0][0].pixel = [2.0, 24.0];
        assert_eq!(reproject(&b2, narrow).people[0][0].visibility, 0);
    }

    #[test]
    fn reprojection_carries_the_part_map_with_the_mask() {
        for (from, to) in [
            (k(64, 48, 40.0), k(64, 48, 80.0)),
            (k(64, 48, 80.0), k(72, 50, 60.0)),
        ] {
            let mut b = body(from, 2.0);
            let w = from.width as usize;
            b.parts = (0..b.mask.len())
                .map(|i| {
                    if b.mask[i] != 0 {
                        1 + (i % w % 18) as u8
                    } else {
                        0
                    }
                })
                .collect();
            // Depth = source index + 1 on the body, so that each pixel says where it came from.
            b.depth = (0..b.mask.len())
                .map(|i| if b.mask[i] != 0 { (i + 1) as f32 } else { 0.0 })
                .collect();
            let r = reproject(&b, to);
            assert_eq!(r.parts.len(), r.mask.len());
            let mut seen = 0;
            for i in 0..r.depth.len() {
                let want = match r.depth[i] as usize {
                    0 => (0, 0),
                    j => (b.mask[j - 1], b.parts[j - 1]),
                };
                assert_eq!((r.mask[i], r.parts[i]), want, "pixel {i}");
                seen += usize::from(want.1 != 0);
            }
            assert!(seen > 100, "{seen}");
            let plain = reproject(
                &DepthSample {
                    parts: Vec::new(),
                    ..b.clone()
                },
                to,
            );
            assert_eq!((&plain.depth, &plain.mask), (&r.depth, &r.mask));
            assert!(plain.parts.is_empty());
        }
    }

    #[test]
    fn the_default_visibility_tolerance_is_the_part_rules() {
        assert_eq!(
            PipelineConfig::default().visibility_tolerance,
            dihgen_types::label::VISIBILITY_TOLERANCE_M
        );
    }

    fn frames(kk: Intrinsics, n: usize) -> Vec<Frame> {
        (0..n)
            .map(|i| Frame {
                id: format!("f{i}"),
                intrinsics: kk,
                depth: vec![4.0 + i as f32 * 0.1; (kk.width * kk.height) as usize],
                fold: match i % 3 {
                    0 => Fold::Train,
                    1 => Fold::Val,
                    _ => Fold::Test,
                },
                synthetic: false,
            })
            .collect()
    }

    fn meta(kk: Intrinsics, fold: Option<&str>, bg: Option<&str>) -> SampleMeta {
        SampleMeta {
            schema: dihgen_types::sample::SCHEMA,
            key: "s0".into(),
            index: 0,
            seed: 0,
            intrinsics: kk,
            world_to_camera: [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ],
            camera_position: [0.0; 3],
            people: Vec::new(),
            props: Vec::new(),
            fold: fold.map(|f| f.parse().expect("a fold name")),
            background: bg.map(|id| dihgen_types::sample::BackgroundRef {
                id: id.to_string(),
                floor: [0.0, -1.0, 0.0, 1.0],
            }),
        }
    }

    #[test]
    fn backgrounds_come_from_the_matched_frame_or_the_sample_fold_pool() {
        let kk = k(32, 24, 30.0);
        let bgs = std::sync::Arc::new(Backgrounds::from_frames("test", frames(kk, 9)).unwrap());
        let p = Pipeline::new(&PipelineConfig::clean(), Some(bgs.clone())).unwrap();
        let b = body(kk, 2.0);
        let mut ws = Workspace::new();
        let o = p
            .process(
                &mut ws,
                &b,
                &meta(kk, None, Some("f4")),
                Fold::Train,
                1,
                0,
                Mode::Eval,
            )
            .unwrap();
        assert_eq!(o.background.as_deref(), Some("f4"));
        assert!(o.matched);
        for item in 0..30 {
            for (fold, name) in [
                (Fold::Train, "train"),
                (Fold::Val, "val"),
                (Fold::Test, "test"),
            ] {
                let o = p
                    .process(
                        &mut ws,
                        &b,
                        &meta(kk, Some(name), None),
                        Fold::Train,
                        1,
                        item,
                        Mode::Train,
                    )
                    .unwrap();
                let id = o.background.unwrap();
                assert_eq!(bgs.get(&id).unwrap().fold, fold, "{id}");
            }
            // Without a recorded fold, the caller's fold.
            let o = p
                .process(
                    &mut ws,
                    &b,
                    &meta(kk, None, None),
                    Fold::Val,
                    1,
                    item,
                    Mode::Train,
                )
                .unwrap();
            assert_eq!(bgs.get(&o.background.unwrap()).unwrap().fold, Fold::Val);
        }
        let err = p
            .process(
                &mut ws,
                &b,
                &meta(kk, None, Some("nope")),
                Fold::Train,
                1,
                0,
                Mode::Eval,
            )
            .unwrap_err();
        assert!(format!("{err:#}").contains("nope"), "{err:#}");
    }

    #[test]
    fn bad_pipeline_settings_are_errors_naming_the_key() {
        let err = |toml_text: &str| -> String {
            match toml::from_str::<PipelineConfig>(toml_text) {
                Err(e) => e.to_string(),
                Ok(c) => format!("{:#}", Pipeline::open(&c).unwrap_err()),
            }
        };
        let e = err("noise = \"kinect_v3\"");
        assert_mentions(&e, &["kinect_v3", "kinect_v1"]);
        let e = err("synthetic_noise_variants = 65");
        assert_mentions(&e, &["pipeline.synthetic_noise_variants", "65"]);
        let e = err("synthetic_noise_variants = \"four\"");
        assert!(e.contains("synthetic_noise_variants"), "{e}");
        let e = err("[augment]\npixel_dropout = 1.5");
        assert_mentions(&e, &["pipeline.augment.pixel_dropout", "1.5"]);
        let e = err("backgrounds = \"/nonexistent/frames\"");
        assert_mentions(
            &e,
            &["pipeline.backgrounds = /nonexistent/frames", "listing"],
        );
        let e = err("draw = 3");
        assert_mentions(&e, &["unknown field", "draw"]);
        let e = err("inpaint = true\ninpaint_radius = 0");
        assert_mentions(&e, &["pipeline.inpaint_radius", "got 0"]);
        // The embedded rooms open by name.
        let p = Pipeline::open(&PipelineConfig {
            backgrounds: Some("default".into()),
            ..PipelineConfig::clean()
        })
        .unwrap();
        let b = p.backgrounds().unwrap();
        assert!(b
            .frames()
            .iter()
            .all(|f| f.synthetic && f.id.starts_with("default/")));
    }

    #[test]
    fn synthetic_frames_are_noised_once_per_variant_and_the_body_per_sample() {
        let kk = k(64, 48, 40.0);
        let mut fs = frames(kk, 3);
        for f in &mut fs {
            f.synthetic = true;
            f.fold = Fold::Train;
        }
        let config = PipelineConfig {
            noise: NoisePreset::KinectV2,
            augment: AugmentConfig::none(),
            synthetic_noise_variants: 2,
            ..Default::default()
        };
        let bgs = std::sync::Arc::new(Backgrounds::from_frames("rooms", fs.clone()).unwrap());
        let p = Pipeline::new(&config, Some(bgs)).unwrap();
        assert!(p.noised.iter().all(|v| v.len() == 2));
        let b = body(kk, 2.0);
        let mut ws = Workspace::new();
        let mut seen = std::collections::BTreeSet::new();
        for item in 0..40 {
            let m = meta(kk, Some("train"), None);
            let o = p
                .process(&mut ws, &b, &m, Fold::Train, 1, item, Mode::Eval)
                .unwrap();
            let s = ws.sample();
            let f = bgs_index(&fs, o.background.as_deref().unwrap());
            // Far from the body the pixels are exactly one of the frame's noised variants.
            let far = |i: usize| (i % 64) < 4;
            let which: Vec<usize> = (0..2)
                .filter(|&v| {
                    (0..s.depth.len())
                        .filter(|&i| far(i))
                        .all(|i| s.depth[i] == p.noised[f][v][i])
                })
                .collect();
            assert_eq!(which.len(), 1, "item {item}");
            seen.insert((f, which[0]));
            assert!((0..s.depth.len()).any(|i| far(i) && s.depth[i] != fs[f].depth[i]));
        }
        assert!(seen.len() >= 5, "{seen:?}");
        // With 0 variants the whole frame is noised per sample, differently each time.
        let fresh = Pipeline::new(
            &PipelineConfig {
                synthetic_noise_variants: 0,
                ..config
            },
            Some(std::sync::Arc::new(
                Backgrounds::from_frames("rooms", fs).unwrap(),
            )),
        )
        .unwrap();
        assert!(fresh.noised.iter().all(|v| v.is_empty()));
    }

    fn bgs_index(fs: &[Frame], id: &str) -> usize {
        fs.iter().position(|f| f.id == id).unwrap()
    }

    #[test]
    fn inpainting_a_background_without_a_valid_pixel_is_an_error_naming_it() {
        let kk = k(32, 24, 30.0);
        let mut fs = frames(kk, 3);
        fs[1].depth.fill(0.0);
        let bgs = std::sync::Arc::new(Backgrounds::from_frames("walls", fs).unwrap());
        let config = PipelineConfig {
            inpaint: true,
            ..PipelineConfig::clean()
        };
        let e = format!("{:#}", Pipeline::new(&config, Some(bgs)).unwrap_err());
        assert_mentions(
            &e,
            &["backgrounds walls: inpainting frame f1", "no valid pixel"],
        );
    }

    #[test]
    fn rejected_draws_fall_back_to_the_clean_body_and_results_are_reproducible() {
        let kk = k(32, 24, 30.0);
        let mut fs = frames(kk, 3);
        // Every wall is in front of the body, so every draw is rejected.
        for f in &mut fs {
            f.depth.iter_mut().for_each(|d| *d = 1.0);
        }
        let bgs = std::sync::Arc::new(Backgrounds::from_frames("walls", fs).unwrap());
        let config = PipelineConfig {
            on_conflict: OnConflict::Reject,
            noise: NoisePreset::KinectV2,
            draws: 3,
            ..Default::default()
        };
        let p = Pipeline::new(&config, Some(bgs)).unwrap();
        let (b, m) = (body(kk, 2.0), meta(kk, None, None));
        let mut ws = Workspace::new();
        let mut train_item = |item| {
            let o = p
                .process(&mut ws, &b, &m, Fold::Train, 5, item, Mode::Train)
                .unwrap();
            (o, ws.sample().clone())
        };
        let (o, first) = train_item(3);
        assert_eq!((o.background, o.draws), (None, 3));
        assert_eq!(first.mask, b.mask);
        // Same (seed, item) → same bytes; another item → other draws.
        assert_eq!(train_item(3).1, first);
        assert_ne!(train_item(4).1.depth, first.depth);
    }

    #[test]
    fn every_vector_level_gives_the_baselines_bytes() {
        // A rounded body on a slanted wall with holes, so that compositing, every noise term,
        // inpainting and each augmentation (rotation, scale, flip, dropout) take their paths.
        let kk = k(96, 72, 70.0);
        let w = 96usize;
        let mut b = body(kk, 2.0);
        for (i, d) in b.depth.iter_mut().enumerate() {
            let (x, y) = ((i % w) as f32 - 48.0, (i / w) as f32 - 36.0);
            if *d > 0.0 {
                *d = 2.0 + 0.002 * (x * x + y * y) + 0.3 * (x > 4.0) as u8 as f32;
            }
        }
        let mut fs = frames(kk, 3);
        for f in &mut fs {
            for (i, d) in f.depth.iter_mut().enumerate() {
                let (x, y) = (i % w, i / w);
                *d = if (x * 5 + y * 11) % 17 == 0 || (x > 70 && y < 20) {
                    0.0
                } else {
                    3.5 + 0.01 * x as f32 + 0.02 * y as f32
                };
            }
        }
        let config = PipelineConfig {
            noise: NoisePreset::KinectV1,
            inpaint: true,
            augment: AugmentConfig {
                rotation_probability: 0.6,
                scale: [0.9, 1.1],
                flip_probability: 0.5,
                ..AugmentConfig::default()
            },
            ..Default::default()
        };
        let bgs = std::sync::Arc::new(Backgrounds::from_frames("walls", fs).unwrap());
        let p = Pipeline::new(&config, Some(bgs)).unwrap();
        let m = meta(kk, None, None);
        // Without a part map, and with one (left and right halves of the body apart).
        let mut with_parts = b.clone();
        with_parts.parts = (0..b.mask.len())
            .map(|i| match b.mask[i] {
                0 => 0,
                _ => 7 + u8::from(i % w > 48),
            })
            .collect();
        for b in [&b, &with_parts] {
            let run = || {
                let mut ws = Workspace::new();
                (0..12)
                    .map(|item| {
                        let o = p
                            .process(&mut ws, b, &m, Fold::Train, 9, item, Mode::Train)
                            .unwrap();
                        let s = ws.sample();
                        let bits: Vec<u32> = s.depth.iter().map(|d| d.to_bits()).collect();
                        (
                            o.background,
                            o.inpainted,
                            bits,
                            s.mask.clone(),
                            s.parts.clone(),
                            s.people.clone(),
                        )
                    })
                    .collect::<Vec<_>>()
            };
            let baseline = crate::simd::capped(crate::simd::Level::Baseline, run);
            assert!(baseline.iter().any(|s| s.0.is_some() && s.1 > 0));
            assert_eq!(baseline[0].4.is_empty(), b.parts.is_empty());
            for level in crate::simd::wide_levels() {
                assert!(crate::simd::capped(level, run) == baseline, "{level:?}");
            }
        }
    }

    #[test]
    fn finished_meta_follows_the_sample() {
        let kk = k(32, 24, 30.0);
        let mut m = meta(kk, Some("train"), None);
        let b = body(kk, 2.0);
        m.people.push(dihgen_types::sample::Person {
            mask_id: 1,
            character: "c".into(),
            character_params: None,
            mirrored: false,
            clip: "x".into(),
            frame: 0,
            keypoints: b.people[0].clone(),
            bbox_keypoints: [0.0; 4],
            bbox_mask: [0.0; 4],
            mask_area: 0,
        });
        let config = PipelineConfig {
            augment: AugmentConfig {
                rotation_probability: 1.0,
                pixel_dropout: 0.0,
                ..AugmentConfig::none()
            },
            ..PipelineConfig::clean()
        };
        let p = Pipeline::new(&config, None).unwrap();
        let mut ws = Workspace::new();
        let o = p
            .process(&mut ws, &b, &m, Fold::Train, 1, 0, Mode::Train)
            .unwrap();
        let s = ws.sample();
        let f = finished_meta(&m, s, &o);
        assert_eq!(
            f.people[0].mask_area as usize,
            s.mask.iter().filter(|v| **v == 1).count()
        );
        // world_to_camera still maps the keypoint's world point... here the identity rolled:
        // it maps the clean camera point to the rotated camera point.
        let p0 = b.people[0][0].camera;
        let w = f.world_to_camera;
        let q: Vec<f32> = (0..3)
            .map(|r| (0..3).map(|c| w[r][c] * p0[c]).sum::<f32>() + w[r][3])
            .collect();
        for (a, b) in q.iter().zip(f.people[0].keypoints[0].camera) {
            assert!((a - b).abs() < 1e-5, "{q:?}");
        }
    }
}
