//! A render run: draws samples, renders them in batches and writes shards.
//!
//! Sample `i` of a run depends only on the seed, the config and `i` (its random stream is
//! `Rng::for_item(seed, i)`), so any split of the shards over processes produces the same files.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::OnceLock;
use std::time::{Duration, Instant};

use anyhow::{Context, Result};
use glam::{Mat4, Vec2, Vec3};
use rayon::prelude::*;

use dihgen_data::background::{BackgroundConfig, BackgroundSet};
use dihgen_data::composite::{Conflict, DepthSample};
use dihgen_data::pipeline::{
    finished_meta, Backgrounds as PipelineBackgrounds, Frame as PipelineFrame, Mode, Pipeline,
    Workspace,
};
use dihgen_format::background::StandArea;
use dihgen_format::manifest::{ClassPoses, ClipPoses, FoldSummary, LibrarySummary, SkippedClip};
use dihgen_format::shard::{self, EncodedSample, SampleRecord, ShardCounts, ShardWriter, Takeover};
use dihgen_render::{Renderer, SoftRenderer};
use dihgen_scene::prop::Seat;
use dihgen_types::camera::Intrinsics;
use dihgen_types::camera::{Camera, Torso, ViewSampling};
use dihgen_types::floor::FloorPlane;
use dihgen_types::fold::Fold as BgFold;
use dihgen_types::fold::Fold;
use dihgen_types::label::{self, KEYPOINTS};
use dihgen_types::rng::Rng;
use dihgen_types::sample::{
    BackgroundRef, Keypoint, Person, PropMeta, SampleMeta, PROP_MASK_ID, SCHEMA,
};

use crate::assets::{self, Clip};
use crate::character::{Character, Pose};
use crate::config::RendererKind;
use crate::config::{BackgroundsConfig, RenderConfig};
use crate::pose_select;
use crate::retarget::{Matching, Retarget};
use crate::rig::KeypointRig;
use crate::skin;
use crate::split::Splits;
use crate::support;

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

impl RunOptions {
    /// One process writing every shard into `out`, fresh (no resume), without a progress bar.
    pub fn whole(out: impl Into<PathBuf>) -> Self {
        Self {
            out: out.into(),
            shard_index: 0,
            shard_count: 1,
            resume: false,
            progress: false,
        }
    }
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
    Gpu(dihgen_render::Ticket),
    Done(Vec<dihgen_render::Frame>),
}

impl Raster {
    fn new(kind: RendererKind, intrinsics: dihgen_types::camera::Intrinsics) -> Result<Self> {
        let options = dihgen_render::RenderOptions::default();
        Ok(match kind.resolve().0 {
            RendererKind::Wgpu => Raster::Wgpu(Box::new(Renderer::new(intrinsics, options)?)),
            _ => Raster::Cpu(SoftRenderer::new(intrinsics, options)?),
        })
    }

    fn device_description(&self) -> String {
        match self {
            Raster::Wgpu(r) => r.device_description(),
            Raster::Cpu(r) => r.device_description(),
        }
    }

    /// Most images one submission takes (the GPU's readback buffer limit; none on the CPU).
    fn max_batch(&self) -> usize {
        match self {
            Raster::Wgpu(r) => r.max_batch(),
            Raster::Cpu(_) => usize::MAX,
        }
    }

    fn submit(&mut self, scenes: &[dihgen_render::Scene]) -> Result<Pending> {
        Ok(match self {
            Raster::Wgpu(r) => Pending::Gpu(r.submit(scenes)?),
            Raster::Cpu(r) => Pending::Done(r.render(scenes)?),
        })
    }

    fn wait(&mut self, pending: Pending) -> Result<Vec<dihgen_render::Frame>> {
        match (self, pending) {
            (Raster::Wgpu(r), Pending::Gpu(ticket)) => r.wait(ticket),
            (_, Pending::Done(frames)) => Ok(frames),
            (Raster::Cpu(_), Pending::Gpu(_)) => {
                anyhow::bail!("internal error: a GPU ticket was redeemed on the CPU rasteriser")
            }
        }
    }
}

/// One person of a drawn scene, posed, placed and skinned.
struct DrawnPerson {
    /// Who it is.
    id: Identity,
    /// Skinned vertices in the camera frame.
    vertices: Vec<Vec3>,
    /// Projected keypoints (visibility provisional until the depth test).
    keypoints: Vec<Keypoint>,
    /// Horizontal (x, z) world positions of the skeleton's joints (and of the corners of its
    /// seat), for the separation test.
    footprint: Vec<Vec2>,
    /// The seat under a sitting person.
    prop: Option<DrawnProp>,
}

/// A person's pose, its keypoints in the world, and the placement (a turn and move on the
/// floor) that took the clip's own pose there.
struct Posed {
    pose: Pose,
    world: [Vec3; 17],
    placement: Mat4,
}

/// A seat under a person, ready to render (mask value [`PROP_MASK_ID`]).
struct DrawnProp {
    seat: Seat,
    /// Seat-to-camera transform.
    to_camera: Mat4,
    /// Vertices in the camera frame and triangles.
    mesh: dihgen_scene::mesh::Mesh,
    /// The prop part id of every triangle.
    parts: Vec<u8>,
}

/// Random stream of the seats (xor-ed into the run seed).
const SEAT_STREAM: u64 = 0x5ea7_0000_0000_0001;

/// A drawn, accepted sample before rendering.
struct Drawn {
    index: u64,
    fold: Option<usize>,
    /// The background frame (index in the set) and its floor in the camera frame.
    background: Option<(usize, FloorPlane)>,
    camera: Camera,
    people: Vec<DrawnPerson>,
    rejections: Vec<&'static str>,
}

/// One encoded sample, ready for the tar writer, with the draws rejected before it.
struct Encoded {
    sample: EncodedSample,
    rejections: Vec<&'static str>,
    /// Per person, the visibility of every keypoint.
    visibility: Vec<[u8; 17]>,
    /// Library pose ids of the people.
    poses: Vec<u32>,
}

/// A person placed explicitly in a scene (see [`Generator::render_scene`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PersonSpec {
    /// Index into [`Generator::character_ids`].
    pub character: usize,
    /// Index into [`Generator::clip_ids`].
    pub clip: usize,
    /// Frame of the clip.
    pub frame: u32,
    /// Mirror the pose left/right.
    pub mirrored: bool,
    /// Where the person stands: a turn about the vertical axis through the hips' midpoint
    /// (radians), then that midpoint moved to world (x, z) on the floor. `None` keeps the clip's
    /// own root position and heading.
    pub placement: Option<(f32, [f32; 2])>,
}

/// A sample as [`Generator::plan`] draws it.
#[derive(Debug, Clone, PartialEq)]
pub struct PlannedSample {
    /// `None` in runs without folds.
    pub fold: Option<Fold>,
    pub people: Vec<PlannedPerson>,
}

/// A person of a [`PlannedSample`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PlannedPerson {
    /// Index into [`Generator::character_ids`].
    pub character: usize,
    /// Index into [`Generator::clip_ids`].
    pub clip: usize,
    pub frame: u32,
    pub mirrored: bool,
    /// The library's distinct pose (the run's pose ids number the drawn clips' distinct frames
    /// in clip order).
    pub pose: u32,
}

/// Which character, clip, frame and mirroring a person uses; `pose` is the id of the
/// library's distinct pose (`None` for explicitly composed scenes).
#[derive(Debug, Clone, Copy, PartialEq)]
struct Identity {
    character: usize,
    clip: usize,
    frame: u32,
    mirrored: bool,
    pose: Option<u32>,
}

/// The loaded inputs and everything precomputed from them.
pub struct Generator {
    config: RenderConfig,
    /// Why `config.renderer` is the renderer it is (see [`RendererKind::resolve`]).
    renderer_reason: String,
    /// What the inputs' readers accepted with a warning.
    warnings: Vec<String>,
    /// The cast, each character's triangles sorted by body part.
    characters: Vec<Character>,
    /// The body part of every triangle of each character ([`crate::parts`]).
    parts: Vec<Vec<u8>>,
    /// Build parameters of each character, recorded in the sample JSON.
    params: Vec<Option<serde_json::Value>>,
    clips: Vec<Clip>,
    /// The checked joint matching of each `[character][clip]` pair, and its retarget, built
    /// when first used (a library of hundreds of clips on two dozen characters would otherwise
    /// take seconds before the first sample).
    matchings: Vec<Vec<Matching>>,
    retargets: Vec<Vec<OnceLock<Retarget>>>,
    rigs: Vec<KeypointRig>,
    /// Drawing weight of each character.
    weights: Vec<f64>,
    /// Distinct frames of each clip (library-wide pose-diversity selection, empty for clips
    /// that are skipped); images draw among these.
    frames: Vec<Vec<u32>>,
    /// Frames looked at per clip by the selection.
    candidates: Vec<u64>,
    /// Id of the character whose skeleton the poses were compared on.
    reference: String,
    /// Why clips are not drawn (they need a support the renderer cannot show yet), by clip.
    skipped: Vec<Option<&'static str>>,
    /// The distinct poses, as (clip, frame); a pose id indexes this.
    poses: Vec<(u32, u32)>,
    /// Identity-disjoint folds, when enabled.
    splits: Option<Splits>,
    /// Character indices and pose ids of each fold (all of them in runs without folds).
    fold_characters: Vec<Vec<usize>>,
    fold_poses: Vec<Vec<u32>>,
    /// Background frames the bodies are rendered for, when configured.
    backgrounds: Option<Backgrounds>,
    /// The trainer's data path, for runs that write finished composites.
    pipeline: Option<Pipeline>,
}

/// A background set with the floors of its frames and the frames each fold draws from.
struct Backgrounds {
    set: BackgroundSet,
    /// Floor plane of each frame (`None`: no floor found; such frames are never drawn).
    floors: Vec<Option<FloorPlane>>,
    /// Frame indices with a floor on which a person can stand in view, per fold (one pool in
    /// runs without folds).
    pools: Vec<Vec<usize>>,
    margin: f32,
    conflict: Conflict,
    attempts: u32,
    /// Renders a placed body alone, for the exact in-front-of-the-background test.
    check: SoftRenderer,
}

impl Backgrounds {
    /// Opens the set, fits every frame's floor and builds the per-fold pools of the frames whose
    /// camera stands within `view.height` above the floor and that show floor within the view's
    /// distances from which `probe` meters up is in the image ([`standing_spots`]). The others
    /// could never be drawn: close-ups of a desk, floor seen only at the camera's feet.
    fn open(
        cfg: &BackgroundsConfig,
        folds: Option<[f64; 3]>,
        view: &ViewSampling,
        probe: f32,
    ) -> Result<Self> {
        let fractions = folds.map(|f| {
            let t: f64 = f.iter().sum();
            f.map(|x| x / t)
        });
        let bc = BackgroundConfig {
            invalid_mm: cfg.invalid_mm.clone(),
            intrinsics: None,
            folds: fractions.unwrap_or(crate::split::DEFAULT_FRACTIONS),
            fold_policy: cfg.fold_policy,
        };
        let set = BackgroundSet::open_source(&cfg.source, &bc)?;
        // Known floors from the frames' sidecars, else the RANSAC fit; and whether the frame's
        // camera stands at a configured height above it, with a spot in view where someone can
        // stand.
        let k = set.intrinsics;
        let viewed = (0..set.frames.len())
            .into_par_iter()
            .map(|i| {
                let b = set.load(i)?;
                let use_of = match b.floor {
                    None => FrameUse::NoFloor,
                    Some(f) if f.offset < view.height[0] || f.offset > view.height[1] => {
                        FrameUse::CameraHeight
                    }
                    Some(f) => {
                        // The floor in view, and the free floor procedural frames name.
                        let range = [view.min_distance, view.zone_radius];
                        let mut spots = floor_points(&b.depth, &k, &f, range);
                        if let Some(meta) = &b.meta {
                            spots.extend(stand_points(&meta.stand, &f));
                        }
                        if standing_spots(&spots, &k, &f, probe).is_empty() {
                            FrameUse::NoStandingSpot
                        } else {
                            FrameUse::Usable
                        }
                    }
                };
                Ok((b.floor, use_of))
            })
            .collect::<Result<Vec<_>>>()?;
        let floors: Vec<Option<FloorPlane>> = viewed.iter().map(|v| v.0).collect();
        let count = |u: FrameUse| viewed.iter().filter(|v| v.1 == u).count();
        let left_out = format!(
            "{} without a floor, {} whose camera is outside camera.height = [{}, {}] m above \
             its floor, {} without a floor spot {}–{} m away from which a point {probe} m up (a \
             standing person's {}) is in the image",
            count(FrameUse::NoFloor),
            count(FrameUse::CameraHeight),
            view.height[0],
            view.height[1],
            count(FrameUse::NoStandingSpot),
            view.min_distance,
            view.zone_radius,
            if probe > STANDING_PROBE {
                "head"
            } else {
                "shoulders"
            }
        );
        let usable = count(FrameUse::Usable);
        if usable < set.frames.len() {
            eprintln!(
                "backgrounds {}: {} of {} frames left out ({left_out})",
                cfg.source.display(),
                set.frames.len() - usable,
                set.frames.len()
            );
        }
        let with_floor = |fold: Option<BgFold>| -> Vec<usize> {
            (0..set.frames.len())
                .filter(|&i| {
                    viewed[i].1 == FrameUse::Usable && fold.is_none_or(|f| set.frames[i].1 == f)
                })
                .collect()
        };
        let pools = match fractions {
            Some(_) => vec![
                with_floor(Some(BgFold::Train)),
                with_floor(Some(BgFold::Val)),
                with_floor(Some(BgFold::Test)),
            ],
            None => vec![with_floor(None)],
        };
        for (k, pool) in pools.iter().enumerate() {
            anyhow::ensure!(
                !pool.is_empty(),
                "backgrounds {}: no frame of the {} fold can take a standing person (of {} frames: \
                 {left_out}); relax camera.height, camera.min_distance or camera.zone_radius, \
                 let heads be cut (framing.head_outside_fraction = 1), or use these frames for \
                 `train` compositing, which needs no floor",
                cfg.source.display(),
                if fractions.is_some() {
                    Fold::ALL[k].as_str()
                } else {
                    "(all)"
                },
                set.frames.len()
            );
        }
        let intrinsics = set.intrinsics;
        Ok(Self {
            set,
            floors,
            pools,
            margin: cfg.margin,
            conflict: cfg.conflict_policy(),
            attempts: cfg.placement_attempts,
            check: SoftRenderer::new(
                intrinsics,
                dihgen_render::RenderOptions {
                    parts: false,
                    ..Default::default()
                },
            )?,
        })
    }
}

/// Floor points (camera frame) of a background frame that a person could stand on: pixels of
/// valid depth on the floor plane (within 3 cm), at a horizontal distance in `range`.
fn floor_points(depth: &[f32], k: &Intrinsics, floor: &FloorPlane, range: [f32; 2]) -> Vec<Vec3> {
    let (w, h) = (k.width as usize, k.height as usize);
    let mut out = Vec::new();
    for v in (0..h).step_by(4) {
        for u in (0..w).step_by(4) {
            let z = depth[v * w + u];
            if z <= 0.0 {
                continue;
            }
            let p = k.unproject(u as f32, v as f32, z);
            let along = p - floor.normal * floor.normal.dot(p);
            let d = along.length();
            if floor.height(p).abs() < 0.03 && d >= range[0] && d <= range[1] {
                out.push(p);
            }
        }
    }
    out
}

/// What a background frame can be used for by `render --backgrounds`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum FrameUse {
    Usable,
    NoFloor,
    /// The frame's camera height above its floor is outside `camera.height`.
    CameraHeight,
    /// No floor spot in range from which the probe height is in the image.
    NoStandingSpot,
}

/// Height above the floor that must be in the image for a person standing on a spot to fit:
/// about the shoulders of a short adult, meters.
const STANDING_PROBE: f32 = 1.4;

/// Height above the floor that must be in the image for a standing person's head to fit: the
/// top of the head of a tall adult of the default cast, meters. Frames and spots are held to it
/// unless the framing lets every head be cut (`framing.head_outside_fraction = 1`).
const HEAD_PROBE: f32 = 1.85;

/// The probe height of the framing (see [`HEAD_PROBE`]).
fn probe_height(framing: &crate::config::FramingConfig) -> f32 {
    if framing.head_outside_fraction >= 1.0 {
        STANDING_PROBE
    } else {
        HEAD_PROBE
    }
}

/// The character of the default cast whose skeleton poses are compared on (1.74 m, close to the
/// adult mean and to the 1.75 m skeleton the default clips are authored on); the first character
/// of other casts.
pub const REFERENCE_CHARACTER: &str = "m05";

/// Index of HeadTop in `dihgen_types::label::KEYPOINTS`.
const HEAD_TOP: usize = 2;

/// The floor points (camera frame) where a person standing upright has feet and the point
/// `probe` meters up in the image ([`probe_height`]).
fn standing_spots(spots: &[Vec3], k: &Intrinsics, floor: &FloorPlane, probe: f32) -> Vec<Vec3> {
    let seen = |p: Vec3| {
        let [u, v] = k.project(p);
        p.z > 0.0 && u >= 0.0 && v >= 0.0 && u < k.width as f32 && v < k.height as f32
    };
    // The floor normal points up when the camera is above the floor (positive height).
    let up = floor.normal;
    spots
        .iter()
        .copied()
        .filter(|&p| seen(p) && seen(p + up * probe))
        .collect()
}

/// Points (camera frame) on a grid over the free floor disks of a procedural frame, kept 0.2 m
/// inside each disk's rim.
fn stand_points(areas: &[StandArea], floor: &FloorPlane) -> Vec<Vec3> {
    let n = floor.normal;
    let e1 = (Vec3::X - n * n.x).normalize_or(Vec3::Z);
    let e2 = n.cross(e1);
    let mut out = Vec::new();
    for a in areas {
        let c = Vec3::from_array(a.centre_camera);
        let r = (a.radius_m - 0.2).max(0.0);
        let steps = (r / 0.1).floor() as i32;
        for i in -steps..=steps {
            for j in -steps..=steps {
                let (x, y) = (i as f32 * 0.1, j as f32 * 0.1);
                if x * x + y * y <= r * r {
                    out.push(c + e1 * x + e2 * y);
                }
            }
        }
    }
    out
}

/// Background points within this distance of the floor plane count as floor, meters.
const FLOOR_BAND: f32 = 0.05;
/// How far a body pixel may lie behind a floor pixel: where the soles touch the floor both have
/// the same depth, up to the floor's noise and pixel size, meters.
const FLOOR_CONTACT: f32 = 0.02;

/// The depth factor that brings a body rendered alone (`depth`, 0 off the body) in front of the
/// background at every body pixel (1 when it already is). Off the floor the body must clear the
/// background by `margin`; floor pixels conflict only when the floor lies [`FLOOR_CONTACT`] in
/// front of the body, because a body standing on the floor touches it at the soles, where both
/// have the same depth.
fn needed_scale(
    depth: &[f32],
    k: &Intrinsics,
    background: &[f32],
    floor: &FloorPlane,
    margin: f32,
) -> f32 {
    let w = k.width as usize;
    let mut scale = 1.0f32;
    for (i, (&z, &b)) in depth.iter().zip(background).enumerate() {
        if z <= 0.0 || b <= 0.0 {
            continue;
        }
        let (u, v) = ((i % w) as f32, (i / w) as f32);
        let on_floor = floor.height(k.unproject(u, v, b)).abs() < FLOOR_BAND;
        let clear = if on_floor {
            b + FLOOR_CONTACT
        } else {
            b - margin
        };
        if clear < z {
            scale = scale.min((clear / z).max(0.0));
        }
    }
    scale
}

/// Sample key of a global sample index: stable under shard splitting, no dots.
pub(crate) fn sample_key(index: u64) -> String {
    format!("s{index:09}")
}

/// The world (x, z) corners of a drawn seat's footprint.
fn seat_footprint(prop: &DrawnProp, camera: &Camera) -> impl Iterator<Item = Vec2> {
    let to_world = camera.world_to_camera.inverse() * prop.to_camera;
    prop.seat.footprint().into_iter().map(move |c| {
        let w = to_world.transform_point3(Vec3::new(c.x, 0.0, c.y));
        Vec2::new(w.x, w.z)
    })
}

/// A turn by `yaw` about the vertical axis through `pivot`, then `pivot` moved to `to`
/// (both on the floor).
fn placement_transform(yaw: f32, pivot: Vec3, to: Vec2) -> Mat4 {
    Mat4::from_translation(Vec3::new(to.x, 0.0, to.y))
        * Mat4::from_rotation_y(yaw)
        * Mat4::from_translation(-Vec3::new(pivot.x, 0.0, pivot.z))
}

impl Generator {
    /// Loads characters and clips, retargets every clip onto every character, selects each
    /// clip's distinct poses and splits characters and clips into folds.
    pub fn new(mut config: RenderConfig) -> Result<Self> {
        config.validate()?;
        let (renderer, renderer_reason) = config.renderer.resolve();
        config.renderer = renderer;
        let backgrounds = match &config.backgrounds {
            Some(b) => Some(
                Backgrounds::open(
                    b,
                    config.folds.enabled.then_some(config.folds.fractions),
                    &config.camera,
                    probe_height(&config.framing),
                )
                .context("loading the backgrounds")?,
            ),
            None => None,
        };
        if let Some(b) = &backgrounds {
            // Bodies are rendered with the backgrounds' own camera, so nothing is resampled.
            config.intrinsics = b.set.intrinsics;
        }
        let (mut characters, params): (Vec<_>, Vec<_>) = assets::cast(&config.characters)?
            .into_iter()
            .map(|m| (m.character, m.params))
            .unzip();
        let parts = characters
            .iter_mut()
            .map(crate::parts::sort_by_part)
            .collect::<Result<Vec<_>>>()?;
        let clips = assets::clips(&config.mocap)?;
        let warnings = clips
            .iter()
            .flat_map(|c| c.bvh.warnings.iter().cloned())
            .collect();
        let mapping = config
            .mocap_mapping
            .as_deref()
            .map(crate::retarget::JointMap::load)
            .transpose()?;
        // The hips' path of every clip, in parallel; the first error in order wins.
        let paths: Vec<Result<()>> = clips
            .par_iter()
            .map(|k| {
                crate::retarget::check_root_motion(&k.bvh, mapping.as_ref())
                    .with_context(|| k.source.clone())
            })
            .collect();
        paths.into_iter().collect::<Result<()>>()?;
        // Every pair is checked now (cheap: joint names); retargets are built when first used.
        let matchings = characters
            .iter()
            .map(|c| {
                clips
                    .iter()
                    .map(|k| {
                        Matching::new(&k.bvh, &c.skeleton, mapping.as_ref()).with_context(|| {
                            format!("retargeting clip '{}' onto character '{}'", k.id, c.id)
                        })
                    })
                    .collect::<Result<Vec<_>>>()
            })
            .collect::<Result<Vec<_>>>()?;
        let retargets = characters
            .iter()
            .map(|_| clips.iter().map(|_| OnceLock::new()).collect())
            .collect();
        let rigs = characters
            .iter()
            .map(KeypointRig::new)
            .collect::<Result<Vec<_>>>()?;

        for id in config.character_weights.keys() {
            anyhow::ensure!(
                characters.iter().any(|c| &c.id == id),
                "character_weights names '{id}', which is not in the cast (characters: {})",
                characters
                    .iter()
                    .map(|c| c.id.as_str())
                    .collect::<Vec<_>>()
                    .join(", ")
            );
        }
        let weights: Vec<f64> = characters
            .iter()
            .map(|c| config.character_weights.get(&c.id).copied().unwrap_or(1.0))
            .collect();

        let reference = characters
            .iter()
            .position(|c| c.id == REFERENCE_CHARACTER)
            .unwrap_or(0);
        let skipped: Vec<Option<&'static str>> = clips
            .iter()
            .map(|c| c.meta.needs_unrendered_support().then_some("needs_support"))
            .collect();
        let (frames, candidates) = pose_select::library_frames(
            &clips,
            &characters[reference],
            &matchings[reference],
            &config.poses,
        )?;
        let reference = characters[reference].id.clone();
        let mut poses = Vec::new();
        for (m, f) in frames.iter().enumerate() {
            if skipped[m].is_none() {
                poses.extend(f.iter().map(|&f| (m as u32, f)));
            }
        }
        anyhow::ensure!(
            !poses.is_empty(),
            "every clip needs a support (a seat or kneeling surface) that dihgen cannot render \
             yet: add clips of standing, walking or bending people"
        );
        let drawn_clips: Vec<usize> = (0..clips.len()).filter(|&m| skipped[m].is_none()).collect();
        let (splits, fold_characters, fold_clips) = if config.folds.enabled {
            let cids: Vec<(String, String, f64)> = characters
                .iter()
                .zip(&params)
                .map(|(c, p)| {
                    let field = |k: &str| p.as_ref().and_then(|p| p.get("params")?.get(k).cloned());
                    let sex = field("sex").and_then(|v| v.as_str().map(str::to_string));
                    let height = field("height_m").and_then(|v| v.as_f64());
                    (
                        c.id.clone(),
                        sex.unwrap_or_else(|| "unknown".into()),
                        height.unwrap_or(0.0),
                    )
                })
                .collect();
            let mids: Vec<(String, String)> = drawn_clips
                .iter()
                .map(|&m| (clips[m].id.clone(), clips[m].meta.class.clone()))
                .collect();
            let splits = Splits::new(&cids, &mids, config.folds.fractions, config.folds.seed)
                .context(
                    "splitting the cast and clips into folds (pass --no-folds or set \
                     folds.enabled = false to render without identity-disjoint folds)",
                )?;
            let of = |ids: &[String], names: &[String]| -> Vec<usize> {
                (0..ids.len())
                    .filter(|&i| names.contains(&ids[i]))
                    .collect()
            };
            let all_c: Vec<String> = characters.iter().map(|c| c.id.clone()).collect();
            let all_m: Vec<String> = clips.iter().map(|c| c.id.clone()).collect();
            let fc: Vec<Vec<usize>> = splits
                .folds
                .iter()
                .map(|f| of(&all_c, &f.characters))
                .collect();
            let fm: Vec<Vec<usize>> = splits.folds.iter().map(|f| of(&all_m, &f.clips)).collect();
            (Some(splits), fc, fm)
        } else {
            (
                None,
                vec![(0..characters.len()).collect()],
                vec![drawn_clips],
            )
        };
        let fold_poses: Vec<Vec<u32>> = fold_clips
            .iter()
            .map(|clips_of_fold| {
                (0..poses.len() as u32)
                    .filter(|&id| clips_of_fold.contains(&(poses[id as usize].0 as usize)))
                    .collect()
            })
            .collect();
        for (k, pool) in fold_poses.iter().enumerate() {
            anyhow::ensure!(
                !pool.is_empty(),
                "the {} fold has no pose to draw (its clips all need supports)",
                splits.as_ref().map_or("all", |_| Fold::ALL[k].as_str())
            );
        }
        let pipeline = if config.composite {
            Some(match &backgrounds {
                // The frames the bodies were rendered for, under the ids the samples record.
                Some(b) => {
                    let frames = (0..b.set.frames.len())
                        .into_par_iter()
                        .map(|i| {
                            Ok(PipelineFrame {
                                id: b.set.frame_id(i),
                                intrinsics: b.set.intrinsics,
                                depth: b.set.load(i)?.depth,
                                fold: b.set.frames[i].1,
                                synthetic: b.set.is_embedded(),
                            })
                        })
                        .collect::<Result<Vec<_>>>()?;
                    let source = b.set.dir.display().to_string();
                    let pool = PipelineBackgrounds::from_frames(&source, frames)?;
                    Pipeline::new(&config.pipeline, Some(std::sync::Arc::new(pool)))?
                }
                None => Pipeline::open(&config.pipeline)?,
            })
        } else {
            None
        };
        for (k, fold) in fold_characters.iter().enumerate() {
            anyhow::ensure!(
                fold.iter().any(|&c| weights[c] > 0.0),
                "every character of fold '{}' has weight 0 in character_weights",
                splits.as_ref().map_or("all", |_| Fold::ALL[k].as_str())
            );
        }
        Ok(Self {
            config,
            renderer_reason,
            warnings,
            characters,
            parts,
            params,
            clips,
            matchings,
            retargets,
            rigs,
            weights,
            frames,
            candidates,
            reference,
            skipped,
            poses,
            splits,
            fold_characters,
            fold_poses,
            backgrounds,
            pipeline,
        })
    }

    /// What reading the inputs accepted with a warning (a BVH file with one frame line more than
    /// it declares), for the caller to show.
    pub fn warnings(&self) -> &[String] {
        &self.warnings
    }

    /// The renderer of the run (never `auto`: resolved when the generator is made) and why.
    pub fn renderer(&self) -> (RendererKind, &str) {
        (self.config.renderer, &self.renderer_reason)
    }

    /// The run's configuration, with the renderer resolved and, for background runs, the
    /// backgrounds' intrinsics: what the manifest records.
    pub fn config(&self) -> &RenderConfig {
        &self.config
    }

    /// Character ids, in cast order (the indices of [`PersonSpec::character`]).
    pub fn character_ids(&self) -> Vec<&str> {
        self.characters.iter().map(|c| c.id.as_str()).collect()
    }

    /// Clip ids, in order (the indices of [`PersonSpec::clip`]).
    pub fn clip_ids(&self) -> Vec<&str> {
        self.clips.iter().map(|c| c.id.as_str()).collect()
    }

    /// The distinct frames of clip `clip` that images draw from.
    pub fn distinct_frames(&self, clip: usize) -> &[u32] {
        &self.frames[clip]
    }

    /// Fold index of sample `index` (its first draw), `None` in runs without folds.
    pub fn fold_of_sample(&self, index: u64) -> Option<usize> {
        let mut rng = Rng::for_item(self.config.seed, index);
        self.splits.as_ref().map(|s| s.draw_fold(&mut rng))
    }

    /// What sample `index` shows, drawn exactly as [`run`] draws it but without rendering: its
    /// fold and, per person, the character, clip, frame and library pose. For planning a
    /// dataset (how many distinct poses a run draws) and for tests.
    pub fn plan(&self, index: u64) -> Result<PlannedSample> {
        let drawn = self.draw(index)?;
        Ok(PlannedSample {
            fold: drawn.fold.map(|k| Fold::ALL[k]),
            people: drawn
                .people
                .iter()
                .map(|p| PlannedPerson {
                    character: p.id.character,
                    clip: p.id.clip,
                    frame: p.id.frame,
                    mirrored: p.id.mirrored,
                    pose: p.id.pose.expect("drawn people have a library pose"),
                })
                .collect(),
        })
    }

    /// The run's identity-disjoint folds (`None` without folds): the characters and the drawn
    /// clips of each.
    pub fn splits(&self) -> Option<&Splits> {
        self.splits.as_ref()
    }

    /// The action class of clip `clip` (its sidecar's, `user` without one).
    pub fn clip_class(&self, clip: usize) -> &str {
        &self.clips[clip].meta.class
    }

    /// What the manifest records about the run as a whole: folds with the fraction of the
    /// run's images in each, the distinct poses of each clip, and the library by class with
    /// the poses the stored samples drew (`drawn`, sorted pose ids).
    pub(crate) fn manifest_details(
        &self,
        drawn: &[u32],
    ) -> (Vec<FoldSummary>, Vec<ClipPoses>, LibrarySummary) {
        let poses = self
            .clips
            .iter()
            .zip(&self.frames)
            .zip(&self.candidates)
            .map(|((c, f), &n)| ClipPoses {
                clip: c.id.clone(),
                class: c.meta.class.clone(),
                candidates: n,
                distinct: f.len() as u64,
            })
            .collect();
        let clip_of = |id: u32| self.poses[id as usize].0 as usize;
        let mut classes: BTreeMap<&str, ClassPoses> = BTreeMap::new();
        for (m, c) in self.clips.iter().enumerate() {
            let e = classes.entry(&c.meta.class).or_insert_with(|| ClassPoses {
                class: c.meta.class.clone(),
                family: c.meta.family.clone(),
                clips: 0,
                distinct_poses: 0,
                poses_drawn: 0,
            });
            e.clips += 1;
            e.distinct_poses += self.frames[m].len() as u64;
        }
        for &id in drawn {
            let class = &self.clips[clip_of(id)].meta.class;
            if let Some(e) = classes.get_mut(class.as_str()) {
                e.poses_drawn += 1;
            }
        }
        let library = LibrarySummary {
            reference: self.reference.clone(),
            threshold_m: self.config.poses.threshold,
            clips: self.clips.len() as u64,
            distinct_poses: self.frames.iter().map(|f| f.len() as u64).sum(),
            drawable_poses: self.poses.len() as u64,
            poses_drawn: drawn.len() as u64,
            skipped: self
                .clips
                .iter()
                .zip(&self.skipped)
                .filter_map(|(c, r)| {
                    r.map(|r| SkippedClip {
                        clip: c.id.clone(),
                        reason: r.to_string(),
                    })
                })
                .collect(),
            classes: classes.into_values().collect(),
        };
        let Some(splits) = &self.splits else {
            return (Vec::new(), poses, library);
        };
        let mut images = [0u64; 3];
        for i in 0..self.config.count {
            if let Some(k) = self.fold_of_sample(i) {
                images[k] += 1;
            }
        }
        let folds = splits
            .folds
            .iter()
            .zip(images)
            .enumerate()
            .map(|(k, (f, n))| {
                let pool = &self.fold_poses[k];
                let mut classes: Vec<String> = self
                    .clips
                    .iter()
                    .filter(|c| f.clips.contains(&c.id))
                    .map(|c| c.meta.class.clone())
                    .collect();
                classes.sort();
                classes.dedup();
                FoldSummary {
                    name: f.name,
                    characters: f.characters.clone(),
                    clips: f.clips.clone(),
                    images: n,
                    image_fraction: n as f64 / self.config.count as f64,
                    classes,
                    distinct_poses: pool.len() as u64,
                    poses_drawn: pool
                        .iter()
                        .filter(|id| drawn.binary_search(id).is_ok())
                        .count() as u64,
                }
            })
            .collect();
        (folds, poses, library)
    }

    /// Draws the identity of a person of fold `fold`: a character (by weight) and a clip not
    /// used by `placed` when the fold has one left, a frame not used with the same character and
    /// clip when one is left, and mirroring.
    fn draw_identity(&self, rng: &mut Rng, fold: usize, placed: &[Identity]) -> Identity {
        let pick_unused = |all: &[usize], used: &dyn Fn(usize) -> bool| -> Vec<usize> {
            let free: Vec<usize> = all.iter().copied().filter(|&i| !used(i)).collect();
            if free.is_empty() {
                all.to_vec()
            } else {
                free
            }
        };
        let mut chars = pick_unused(&self.fold_characters[fold], &|c| {
            placed.iter().any(|p| p.character == c)
        });
        if chars.iter().all(|&c| self.weights[c] <= 0.0) {
            chars = self.fold_characters[fold].clone();
        }
        let total: f64 = chars.iter().map(|&c| self.weights[c]).sum();
        let mut u = rng.f64() * total;
        let mut character = *chars
            .iter()
            .rfind(|&&c| self.weights[c] > 0.0)
            .expect("positive weight");
        for &c in &chars {
            if u < self.weights[c] {
                character = c;
                break;
            }
            u -= self.weights[c];
        }
        // Every distinct pose of the fold is equally likely; a further person takes a pose of
        // a clip nobody placed uses, when the fold has one.
        let pool = &self.fold_poses[fold];
        let free = |id: u32| {
            let clip = self.poses[id as usize].0 as usize;
            !placed.iter().any(|p| p.clip == clip)
        };
        let mut pose = pool[rng.below(pool.len() as u64) as usize];
        if !free(pose) {
            let others: Vec<u32> = pool.iter().copied().filter(|&id| free(id)).collect();
            if !others.is_empty() {
                pose = others[rng.below(others.len() as u64) as usize];
            }
        }
        let (clip, frame) = self.poses[pose as usize];
        let mirrored = rng.f64() < self.config.poses.mirror_probability;
        Identity {
            character,
            clip: clip as usize,
            frame,
            mirrored,
            pose: Some(pose),
        }
    }

    /// The retarget of clip `clip` onto character `character`, built on first use.
    fn retarget(&self, character: usize, clip: usize) -> &Retarget {
        self.retargets[character][clip].get_or_init(|| {
            Retarget::from_matching(
                self.clips[clip].bvh.clone(),
                &self.characters[character].skeleton,
                &self.matchings[character][clip],
            )
        })
    }

    /// The clip's own pose of `id` at `frame` (mirrored when `id` is), before any placement.
    fn clip_pose(&self, id: &Identity, frame: u32) -> Pose {
        let pose = self.retarget(id.character, id.clip).pose(frame as usize);
        if id.mirrored {
            pose_select::mirror_pose(&self.characters[id.character].skeleton, &pose)
        } else {
            pose
        }
    }

    /// The pose of a person (mirrored and placed as asked), its 17 keypoints in the world and
    /// the placement applied to the clip's own pose.
    fn pose_person(&self, id: &Identity, placement: Option<(f32, Vec2)>) -> Posed {
        let mut pose = self.clip_pose(id, id.frame);
        let mut t = Mat4::IDENTITY;
        if let Some((yaw, to)) = placement {
            let rig = &self.rigs[id.character];
            let w = rig.world_positions(&pose);
            let pivot = (w[3] + w[9]) * 0.5;
            t = placement_transform(yaw, pivot, to);
            for m in &mut pose.joint_world {
                *m = t * *m;
            }
        }
        let world = self.rigs[id.character].world_positions(&pose);
        Posed {
            pose,
            world,
            placement: t,
        }
    }

    /// Whether the next person draw may have its head cut off by the image border
    /// (`framing.head_outside_fraction` of the draws may).
    fn may_cut_head(&self, rng: &mut Rng) -> bool {
        rng.f64() < self.config.framing.head_outside_fraction
    }

    /// Projects, skins and tests one posed person against the rejection rules (framing with
    /// `may_cut_head`, see [`Generator::may_cut_head`]); `Err` names the rule it failed.
    fn view_person(
        &self,
        id: Identity,
        posed: &Posed,
        camera: &Camera,
        may_cut_head: bool,
    ) -> std::result::Result<DrawnPerson, &'static str> {
        let (pose, world) = (&posed.pose, &posed.world);
        let cfg = &self.config;
        let keypoints = label::project(camera, world);
        let inside = keypoints.iter().filter(|kp| kp.visibility > 0).count();
        if inside < cfg.labels.min_keypoints_in_image {
            return Err("too_few_keypoints_in_image");
        }
        if !may_cut_head && keypoints[HEAD_TOP].visibility == 0 {
            return Err("head_outside_image");
        }
        let ch = &self.characters[id.character];
        let matrices = skin::skinning_matrices(&ch.skeleton, pose);
        let mut vertices = Vec::new();
        skin::skin(ch, &matrices, camera.world_to_camera, &mut vertices);
        if projected_height(&vertices, camera) < cfg.labels.min_person_height_px {
            return Err("person_too_small");
        }
        let prop = self.seat_for(&id, posed.placement, camera);
        let mut footprint: Vec<Vec2> = skin::joint_positions(pose)
            .iter()
            .map(|p| Vec2::new(p.x, p.z))
            .collect();
        if let Some(p) = &prop {
            footprint.extend(seat_footprint(p, camera));
        }
        Ok(DrawnPerson {
            id,
            vertices,
            keypoints,
            footprint,
            prop,
        })
    }

    /// The seat under `id` (placed by `placement`, as its pose), when its clip sits on one: the clip's
    /// first seat support scaled to the character and placed under its hips in the middle of the
    /// support ([`support`]), moved with the person, its kind and size drawn from the person's
    /// identity.
    fn seat_for(&self, id: &Identity, placement: Mat4, camera: &Camera) -> Option<DrawnProp> {
        let support = self.clips[id.clip]
            .meta
            .supports
            .iter()
            .find(|s| s.kind == "seat")?;
        let contact = self.clip_pose(id, (support.frames[0] + support.frames[1]) / 2);
        let retarget = self.retarget(id.character, id.clip);
        let unit = support::bvh_unit_m(self.matchings[id.character][id.clip].source_leg());
        let height = support.height_m / unit * retarget.scale() + retarget.ground_offset();
        let fit = support::fit_seat(&self.characters[id.character], &contact, height)?;
        let key = (id.character as u64) << 40
            ^ (id.clip as u64) << 20
            ^ u64::from(id.frame) << 1
            ^ u64::from(id.mirrored);
        let mut rng = Rng::for_item(self.config.seed ^ SEAT_STREAM, key);
        let (seat, to_world) = support::place_seat(&fit, &mut rng);
        let to_camera = camera.world_to_camera * placement * to_world;
        let (mesh, parts) = support::seat_mesh(&seat, to_camera);
        Some(DrawnProp {
            seat,
            to_camera,
            mesh,
            parts,
        })
    }

    /// Whether a footprint keeps `people_separation` from every placed person.
    fn separated(&self, footprint: &[Vec2], placed: &[DrawnPerson]) -> bool {
        let min = self.config.people_separation;
        placed.iter().all(|p| {
            p.footprint.iter().all(|a| {
                footprint
                    .iter()
                    .all(|b| a.distance_squared(*b) >= min * min)
            })
        })
    }

    /// Places one more person in the view of `camera`: a random heading, standing on the floor
    /// along a random image column at a distance within the camera zone, apart from the people
    /// already placed and passing the rejection tests. `None` after 20 tries.
    fn place_another(
        &self,
        rng: &mut Rng,
        fold: usize,
        camera: &Camera,
        placed: &[DrawnPerson],
    ) -> Option<DrawnPerson> {
        let cfg = &self.config;
        let k = &camera.intrinsics;
        let cam_to_world = camera.world_to_camera.inverse();
        let eye = camera.position();
        let ids: Vec<Identity> = placed.iter().map(|p| p.id).collect();
        for _ in 0..20 {
            let id = self.draw_identity(rng, fold, &ids);
            let yaw = rng.uniform(0.0, std::f64::consts::TAU) as f32;
            let may_cut_head = self.may_cut_head(rng);
            let u = rng.uniform(-0.5, k.width as f64 - 0.5) as f32;
            let r = rng.uniform(
                cfg.camera.min_distance.max(0.5) as f64,
                cfg.camera.zone_radius as f64,
            ) as f32;
            let dir = cam_to_world.transform_vector3(k.unproject(u, k.cy, 1.0));
            let Some(h) = Vec2::new(dir.x, dir.z).try_normalize() else {
                continue;
            };
            let posed = self.pose_person(&id, Some((yaw, Vec2::new(eye.x, eye.z) + h * r)));
            let footprint: Vec<Vec2> = skin::joint_positions(&posed.pose)
                .iter()
                .map(|p| Vec2::new(p.x, p.z))
                .collect();
            if !self.separated(&footprint, placed) {
                continue;
            }
            if let Ok(p) = self.view_person(id, &posed, camera, may_cut_head) {
                return Some(p);
            }
        }
        None
    }

    /// Draws sample `index`: its fold, the number of people, then the first person (character,
    /// clip, frame, mirroring) and a camera aimed at it, then the others placed in view, redrawn
    /// until the scene passes the rejection tests (too few keypoints in the image, person too
    /// small, no room for another person).
    fn draw(&self, index: u64) -> Result<Drawn> {
        let cfg = &self.config;
        let k = cfg.intrinsics;
        let mut rng = Rng::for_item(cfg.seed, index);
        let fold = self.splits.as_ref().map(|s| s.draw_fold(&mut rng));
        let [lo, hi] = cfg.people;
        let count = lo + rng.below((hi - lo + 1) as u64) as u32;
        if let Some(bg) = &self.backgrounds {
            return self.draw_on_background(index, rng, fold, count as usize, bg);
        }
        let mut rejections = Vec::new();
        'attempt: for _ in 0..cfg.max_attempts {
            let id = self.draw_identity(&mut rng, fold.unwrap_or(0), &[]);
            let posed = self.pose_person(&id, None);
            let world = posed.world;
            let torso = Torso {
                left_hip: world[3],
                right_hip: world[9],
                left_shoulder: world[6],
                right_shoulder: world[12],
            };
            let camera = cfg.camera.sample(&mut rng, k, &torso);
            let may_cut_head = self.may_cut_head(&mut rng);
            let first = match self.view_person(id, &posed, &camera, may_cut_head) {
                Ok(p) => p,
                Err(reason) => {
                    rejections.push(reason);
                    continue;
                }
            };
            let mut people = vec![first];
            while people.len() < count as usize {
                match self.place_another(&mut rng, fold.unwrap_or(0), &camera, &people) {
                    Some(p) => people.push(p),
                    None => {
                        rejections.push("no_room_for_another_person");
                        continue 'attempt;
                    }
                }
            }
            return Ok(Drawn {
                index,
                fold,
                background: None,
                camera,
                people,
                rejections,
            });
        }
        let n = |r: &str| rejections.iter().filter(|x| **x == r).count();
        anyhow::bail!(
            "sample {index}: no acceptable scene in {} draws ({} with too few keypoints in the image, {} too small, \
             {} with the head cut off, {} without room for another person); relax \
             labels.min_keypoints_in_image / labels.min_person_height_px / \
             framing.head_outside_fraction / people_separation or the camera ranges",
            cfg.max_attempts,
            n("too_few_keypoints_in_image"),
            n("person_too_small"),
            n("head_outside_image"),
            n("no_room_for_another_person")
        )
    }

    /// Draws sample `index` for a background: a frame of the sample's fold, a camera on that
    /// frame's floor (height, pitch and roll from the plane, yaw free), then every person
    /// standing on visible floor in front of the background; redrawn until all people fit.
    fn draw_on_background(
        &self,
        index: u64,
        mut rng: Rng,
        fold: Option<usize>,
        count: usize,
        bg: &Backgrounds,
    ) -> Result<Drawn> {
        let cfg = &self.config;
        let k = cfg.intrinsics;
        let pool = &bg.pools[fold.unwrap_or(0)];
        let mut rejections = Vec::new();
        'attempt: for _ in 0..cfg.max_attempts {
            let frame = pool[rng.below(pool.len() as u64) as usize];
            let floor = bg.floors[frame].expect("pools hold frames with a floor");
            let loaded = bg.set.load(frame)?;
            let depth = loaded.depth;
            let yaw = rng.uniform(0.0, std::f64::consts::TAU) as f32;
            let camera = Camera {
                intrinsics: k,
                world_to_camera: floor.world_to_camera() * Mat4::from_rotation_y(yaw),
            };
            // Any visible floor; the first person stands where a person fits in view: on the
            // free floor that procedural frames name (their stand areas), else on a floor point
            // seen with room above it.
            let floor_spots = floor_points(
                &depth,
                &k,
                &floor,
                [cfg.camera.min_distance, cfg.camera.zone_radius],
            );
            let probe = probe_height(&cfg.framing);
            let stand = match &loaded.meta {
                Some(meta) => standing_spots(&stand_points(&meta.stand, &floor), &k, &floor, probe),
                None => Vec::new(),
            };
            let standing = if stand.is_empty() {
                standing_spots(&floor_spots, &k, &floor, probe)
            } else {
                Vec::new()
            };
            let first = if stand.is_empty() { &standing } else { &stand };
            let all_spots: Vec<Vec3> = stand.iter().chain(&floor_spots).copied().collect();
            if all_spots.is_empty() {
                rejections.push("no_floor_in_view");
                continue;
            }
            let mut people: Vec<DrawnPerson> = Vec::new();
            while people.len() < count {
                match self.place_on_floor(
                    &mut rng,
                    fold.unwrap_or(0),
                    &camera,
                    &people,
                    if people.is_empty() && !first.is_empty() {
                        first
                    } else {
                        &all_spots
                    },
                    &depth,
                    &floor,
                    bg,
                ) {
                    Ok(p) => people.push(p),
                    Err(reason) => {
                        rejections.push(reason);
                        continue 'attempt;
                    }
                }
            }
            return Ok(Drawn {
                index,
                fold,
                background: Some((frame, floor)),
                camera,
                people,
                rejections,
            });
        }
        let mut reasons: BTreeMap<&str, usize> = BTreeMap::new();
        for r in &rejections {
            *reasons.entry(r).or_default() += 1;
        }
        anyhow::bail!(
            "sample {index}: no acceptable scene on the backgrounds in {} draws (rejected: {reasons:?}); \
             relax the label limits, people_separation, backgrounds.min_scale or the camera ranges",
            cfg.max_attempts
        )
    }

    /// Stands one person on a floor point of the background (`spots`, camera frame) with a
    /// random heading, apart from the people already placed, passing the rejection tests and in
    /// front of the background at every body pixel (rendered alone to check); a body behind the background is moved
    /// closer along the floor or placed elsewhere, by the conflict policy. `Err` names the
    /// reason of the last failed try.
    #[allow(clippy::too_many_arguments)]
    fn place_on_floor(
        &self,
        rng: &mut Rng,
        fold: usize,
        camera: &Camera,
        placed: &[DrawnPerson],
        spots: &[Vec3],
        background: &[f32],
        floor: &FloorPlane,
        bg: &Backgrounds,
    ) -> std::result::Result<DrawnPerson, &'static str> {
        let k = &camera.intrinsics;
        let cam_to_world = camera.world_to_camera.inverse();
        let eye = camera.position();
        let eye = Vec2::new(eye.x, eye.z);
        let ids: Vec<Identity> = placed.iter().map(|p| p.id).collect();
        let mut reason = "behind_background";
        for _ in 0..bg.attempts {
            let id = self.draw_identity(rng, fold, &ids);
            let yaw = rng.uniform(0.0, std::f64::consts::TAU) as f32;
            let may_cut_head = self.may_cut_head(rng);
            let spot = cam_to_world.transform_point3(spots[rng.below(spots.len() as u64) as usize]);
            let mut at = Vec2::new(spot.x, spot.z);
            // At most two placements: where drawn, then (move_closer) nearer the camera.
            for _ in 0..2 {
                let posed = self.pose_person(&id, Some((yaw, at)));
                let footprint: Vec<Vec2> = skin::joint_positions(&posed.pose)
                    .iter()
                    .map(|p| Vec2::new(p.x, p.z))
                    .collect();
                if !self.separated(&footprint, placed) {
                    reason = "no_room_for_another_person";
                    break;
                }
                let person = match self.view_person(id, &posed, camera, may_cut_head) {
                    Ok(p) => p,
                    Err(r) => {
                        reason = r;
                        break;
                    }
                };
                // The person with its seat: both must be in front of the background.
                let mut meshes = vec![dihgen_render::MeshRef {
                    positions: &person.vertices,
                    indices: &self.characters[person.id.character].indices,
                    mask_id: 1,
                    parts: &[],
                }];
                if let Some(prop) = &person.prop {
                    meshes.push(dihgen_render::MeshRef {
                        positions: &prop.mesh.positions,
                        indices: &prop.mesh.indices,
                        mask_id: PROP_MASK_ID,
                        parts: &[],
                    });
                }
                let alone = bg
                    .check
                    .render(&[dihgen_render::Scene { meshes }])
                    .map_err(|_| "render_failed")?
                    .remove(0);
                let scale = needed_scale(&alone.depth, k, background, floor, bg.margin);
                if scale >= 1.0 {
                    return Ok(person);
                }
                reason = "behind_background";
                match bg.conflict {
                    Conflict::MoveCloser { min_scale } if scale >= min_scale => {
                        at = eye + (at - eye) * scale * 0.98;
                    }
                    _ => break,
                }
            }
        }
        Err(reason)
    }

    /// The scenes to render for drawn samples (person `i` has mask id `i + 1`).
    fn scenes<'a>(&'a self, drawn: &'a [Drawn]) -> Vec<dihgen_render::Scene<'a>> {
        drawn
            .iter()
            .map(|d| dihgen_render::Scene {
                meshes: d
                    .people
                    .iter()
                    .enumerate()
                    .map(|(i, p)| dihgen_render::MeshRef {
                        positions: &p.vertices,
                        indices: &self.characters[p.id.character].indices,
                        mask_id: i as u8 + 1,
                        parts: &self.parts[p.id.character],
                    })
                    .chain(d.people.iter().filter_map(|p| p.prop.as_ref()).map(|prop| {
                        dihgen_render::MeshRef {
                            positions: &prop.mesh.positions,
                            indices: &prop.mesh.indices,
                            mask_id: PROP_MASK_ID,
                            parts: &prop.parts,
                        }
                    }))
                    .collect(),
            })
            .collect()
    }

    /// Labels a rendered sample: every keypoint's visibility is decided by the body part of its
    /// own person seen at its pixel ([`label::apply_visibility`]), so a keypoint hidden by an arm
    /// or another person is occluded. The record keeps the part map whatever `parts` says (the
    /// data path of composite runs relabels with it); [`Generator::encode`] drops it.
    fn label(
        &self,
        mut drawn: Drawn,
        mut frame: dihgen_render::Frame,
    ) -> Result<(SampleRecord, Vec<&'static str>)> {
        let cfg = &self.config;
        let k = cfg.intrinsics;
        let seats: Vec<(u8, DrawnProp)> = drawn
            .people
            .iter_mut()
            .enumerate()
            .filter_map(|(i, p)| Some((i as u8 + 1, p.prop.take()?)))
            .collect();
        let surfaces = label::Surfaces {
            width: k.width,
            depth: &frame.depth,
            mask: &frame.mask,
            parts: &frame.parts,
        };
        let mut people: Vec<Person> = drawn
            .people
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                let mask_id = i as u8 + 1;
                let mut keypoints = p.keypoints;
                label::apply_visibility(
                    &mut keypoints,
                    mask_id,
                    &surfaces,
                    cfg.labels.visibility_tolerance,
                );
                let (bbox_mask, mask_area) = label::mask_bbox(&frame.mask, k.width, mask_id);
                Person {
                    mask_id,
                    character: self.characters[p.id.character].id.clone(),
                    character_params: self.params[p.id.character].clone(),
                    clip: self.clips[p.id.clip].id.clone(),
                    frame: p.id.frame,
                    mirrored: p.id.mirrored,
                    bbox_keypoints: label::keypoint_bbox(&keypoints),
                    keypoints,
                    bbox_mask,
                    mask_area,
                }
            })
            .collect();
        let renumbered = drop_hidden_people(&mut people, &mut frame.mask);
        let props = seats
            .iter()
            .map(|(id, prop)| PropMeta {
                kind: prop.seat.kind.name().to_string(),
                supports: Some(renumbered[*id as usize]).filter(|&m| m != 0),
                size: [prop.seat.width, prop.seat.height, prop.seat.depth],
                seat_height: prop.seat.seat_height,
                prop_to_camera: prop.to_camera.transpose().to_cols_array_2d(),
            })
            .collect();
        let meta = SampleMeta {
            schema: SCHEMA,
            key: sample_key(drawn.index),
            index: drawn.index,
            seed: cfg.seed,
            intrinsics: k,
            world_to_camera: drawn.camera.world_to_camera_rows(),
            camera_position: drawn.camera.position().to_array(),
            people,
            props,
            fold: drawn.fold.map(|f| Fold::ALL[f]),
            background: drawn.background.map(|(frame, floor)| BackgroundRef {
                id: self
                    .backgrounds
                    .as_ref()
                    .expect("drawn on a background")
                    .set
                    .frame_id(frame),
                floor: [floor.normal.x, floor.normal.y, floor.normal.z, floor.offset],
            }),
        };
        let parts = (!frame.parts.is_empty()).then_some(frame.parts);
        let record =
            SampleRecord::from_render(meta, &frame.depth, frame.mask, parts, cfg.depth_exr)?;
        Ok((record, drawn.rejections))
    }

    /// Labels a rendered sample and encodes its shard members.
    fn encode(&self, drawn: Drawn, frame: dihgen_render::Frame) -> Result<Encoded> {
        let poses = drawn.people.iter().filter_map(|p| p.id.pose).collect();
        let (mut record, rejections) = match &self.pipeline {
            Some(p) => self.finish(p, drawn, frame)?,
            None => self.label(drawn, frame)?,
        };
        if !self.config.parts {
            record.parts = None;
        }
        let visibility = record
            .meta
            .people
            .iter()
            .map(|p| std::array::from_fn(|k| p.keypoints[k].visibility))
            .collect();
        Ok(Encoded {
            sample: record.encode()?,
            rejections,
            visibility,
            poses,
        })
    }

    /// Labels a rendered sample and runs it through the trainer's data path: composite over its
    /// background, sensor noise and augmentation, as `[pipeline]` configures them.
    fn finish(
        &self,
        pipeline: &Pipeline,
        drawn: Drawn,
        frame: dihgen_render::Frame,
    ) -> Result<(SampleRecord, Vec<&'static str>)> {
        let cfg = &self.config;
        let index = drawn.index;
        let depth = frame.depth.clone();
        let (record, rejections) = self.label(drawn, frame)?;
        let meta = record.meta;
        let body = DepthSample {
            intrinsics: meta.intrinsics,
            depth,
            mask: record.mask,
            parts: record.parts.unwrap_or_default(),
            people: meta.people.iter().map(|p| p.keypoints.clone()).collect(),
        };
        let mut ws = Workspace::new();
        let outcome = pipeline
            .process(
                &mut ws,
                &body,
                &meta,
                BgFold::Train,
                cfg.seed,
                index,
                Mode::Train,
            )
            .with_context(|| format!("compositing sample {}", meta.key))?;
        let sample = ws.take_sample().context("the pipeline left no sample")?;
        let finished = finished_meta(&meta, &sample, &outcome);
        let parts = (!sample.parts.is_empty()).then_some(sample.parts);
        let record =
            SampleRecord::from_render(finished, &sample.depth, sample.mask, parts, cfg.depth_exr)?;
        Ok((record, rejections))
    }

    /// Renders one explicitly composed scene as sample `index` (with the config's renderer and
    /// labelling, no rejection tests): for tests and tools that need a known arrangement, such
    /// as one person standing in front of another.
    pub fn render_scene(
        &self,
        index: u64,
        camera: &Camera,
        people: &[PersonSpec],
    ) -> Result<SampleRecord> {
        anyhow::ensure!(
            (1..=255).contains(&people.len()),
            "a scene needs 1 to 255 people, got {}",
            people.len()
        );
        anyhow::ensure!(
            camera.intrinsics == self.config.intrinsics,
            "the scene's camera intrinsics differ from the config's"
        );
        let mut placed = Vec::new();
        for (i, spec) in people.iter().enumerate() {
            anyhow::ensure!(
                spec.character < self.characters.len() && spec.clip < self.clips.len(),
                "person {i}: character {} / clip {} out of range ({} characters, {} clips)",
                spec.character,
                spec.clip,
                self.characters.len(),
                self.clips.len()
            );
            let frames = self.retarget(spec.character, spec.clip).num_frames();
            anyhow::ensure!(
                (spec.frame as usize) < frames,
                "person {i}: frame {} beyond clip '{}' ({frames} frames)",
                spec.frame,
                self.clips[spec.clip].id
            );
            let id = Identity {
                character: spec.character,
                clip: spec.clip,
                frame: spec.frame,
                mirrored: spec.mirrored,
                pose: None,
            };
            let posed = self.pose_person(&id, spec.placement.map(|(y, p)| (y, Vec2::from(p))));
            let (pose, world) = (&posed.pose, &posed.world);
            let ch = &self.characters[id.character];
            let matrices = skin::skinning_matrices(&ch.skeleton, pose);
            let mut vertices = Vec::new();
            skin::skin(ch, &matrices, camera.world_to_camera, &mut vertices);
            placed.push(DrawnPerson {
                id,
                vertices,
                keypoints: label::project(camera, world),
                footprint: Vec::new(),
                prop: self.seat_for(&id, posed.placement, camera),
            });
        }
        let drawn = vec![Drawn {
            index,
            fold: None,
            background: None,
            camera: *camera,
            people: placed,
            rejections: Vec::new(),
        }];
        let mut raster = Raster::new(self.config.renderer, self.config.intrinsics)?;
        let pending = raster.submit(&self.scenes(&drawn))?;
        let frame = raster
            .wait(pending)?
            .pop()
            .context("the renderer returned no frame")?;
        let drawn = drawn.into_iter().next().expect("one scene");
        Ok(self.label(drawn, frame)?.0)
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
    let mut config_json = serde_json::to_value(cfg)?;
    if options.out.join("manifest.json").exists() {
        let existing = dihgen_format::manifest::Manifest::read(&options.out)?;
        // Compared as parsed configs: JSON float text need not round-trip bit for bit. Only
        // settings that change a sample's bytes must agree: the images per GPU submission
        // (`batch`) may differ, and the manifest keeps the configuration it records.
        let old = serde_json::from_value::<RenderConfig>(existing.config).ok();
        let output_of = |c: &RenderConfig| RenderConfig {
            batch: 0,
            ..c.clone()
        };
        if let Some(old) = old.as_ref().filter(|o| o.renderer != cfg.renderer) {
            let other = RenderConfig {
                renderer: cfg.renderer,
                ..old.clone()
            };
            anyhow::ensure!(
                output_of(&other) != output_of(cfg),
                "{} was rendered with --renderer {}, and this run would use {} ({}); the two \
                 renderers' depth differs in the last bits, so resume with --renderer {}",
                options.out.display(),
                old.renderer.as_str(),
                cfg.renderer.as_str(),
                generator.renderer_reason,
                old.renderer.as_str()
            );
        }
        let Some(old) = old.filter(|c| output_of(c) == output_of(cfg)) else {
            anyhow::bail!(
                "{} holds a dataset made with a different configuration (see its manifest.json); \
                 choose another --out, or render with the same settings to resume or extend it",
                options.out.display()
            );
        };
        config_json = serde_json::to_value(RenderConfig {
            batch: old.batch,
            ..cfg.clone()
        })?;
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
        let takeover = match options.resume {
            true => Takeover::Stale,
            false => Takeover::Never,
        };
        let (shard_rejected, t) =
            write_shard(generator, &mut renderer, &options.out, s, takeover, &bar)?;
        for (reason, n) in shard_rejected {
            *rejected.entry(reason).or_insert(0) += n;
        }
        stages.pose_skin += t.pose_skin;
        stages.render += t.render;
        stages.label_encode += t.label_encode;
        stages.write += t.write;
    }
    bar.finish_and_clear();
    // Sidecars of a fresh run were just written next to their tars: sizes suffice. A resumed
    // folder may hold shards from earlier, possibly damaged, runs: hash them.
    let verify = if options.resume {
        dihgen_format::manifest::Verify::Hash
    } else {
        dihgen_format::manifest::Verify::Size
    };
    let manifest = dihgen_format::manifest::Manifest::collect_with(
        &options.out,
        &cfg.name,
        config_json,
        cfg.seed,
        cfg.shard_size,
        cfg.shard_total(),
        verify,
    )?;
    let mut manifest = manifest;
    let drawn = dihgen_format::manifest::Manifest::drawn_poses(&options.out, &cfg.name)?;
    let (folds, poses, library) = generator.manifest_details(&drawn);
    (manifest.folds, manifest.poses, manifest.library) = (folds, poses, Some(library));
    dihgen_format::manifest::write_manifest(&options.out, &manifest)?;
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
    takeover: Takeover,
    bar: &indicatif::ProgressBar,
) -> Result<(BTreeMap<String, u64>, StageTimes)> {
    let cfg = generator.config();
    let indices: Vec<u64> = shard_range(cfg, shard).collect();
    let mut writer = ShardWriter::create_with(out, &cfg.name, shard, takeover)?;
    let mut times = StageTimes::default();
    let (tx, rx) = std::sync::mpsc::sync_channel::<(Vec<Drawn>, Vec<dihgen_render::Frame>)>(1);
    let consumer = |rx: std::sync::mpsc::Receiver<(Vec<Drawn>, Vec<dihgen_render::Frame>)>| -> Result<(ShardWriter, Duration, Duration, ShardCounts)> {
        let (mut enc_t, mut write_t) = (Duration::ZERO, Duration::ZERO);
        let mut counts = ShardCounts {
            rendered: indices.len() as u64,
            ..Default::default()
        };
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
                    *counts.rejected.entry(r.to_string()).or_insert(0) += 1;
                }
                counts.people += e.visibility.len() as u64;
                counts.poses.extend(&e.poses);
                for person in &e.visibility {
                    for (name, &v) in KEYPOINTS.iter().zip(person) {
                        let tally = match v {
                            0 => &mut counts.outside_image,
                            2 => &mut counts.visible,
                            _ => continue,
                        };
                        *tally.entry(name.to_string()).or_insert(0) += 1;
                    }
                }
                writer.add_encoded(&e.sample)?;
                bar.inc(1);
            }
            enc_t += t1 - t0;
            write_t += t1.elapsed();
        }
        Ok((writer, enc_t, write_t, counts))
    };
    let (writer, counts) = std::thread::scope(|scope| -> Result<_> {
        let handle = scope.spawn(move || consumer(rx));
        // One batch stays in flight on the GPU while the CPU draws and skins the next one.
        let mut produce = || -> Result<()> {
            let mut in_flight: Option<(Vec<Drawn>, Pending)> = None;
            let mut batches = indices.chunks(cfg.batch.min(renderer.max_batch()));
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
        let (writer, enc_t, write_t, counts) = consumed?;
        times.label_encode += enc_t;
        times.write += write_t;
        Ok((writer, counts))
    })?;
    let t = Instant::now();
    let mut counts = counts;
    counts.poses.sort_unstable();
    counts.poses.dedup();
    writer.finish(&counts)?;
    times.write += t.elapsed();
    Ok((counts.rejected, times))
}

/// Drops the labels of people hidden entirely behind others (no pixel in the image) and
/// renumbers the mask so the remaining people keep the ids `1..=n` in order; returns the new
/// mask value of every old one (0 for a dropped person; props keep [`PROP_MASK_ID`]).
fn drop_hidden_people(people: &mut Vec<Person>, mask: &mut [u8]) -> [u8; 256] {
    let mut remap: [u8; 256] = std::array::from_fn(|i| i as u8);
    if people.len() < 2 || people.iter().all(|p| p.mask_area > 0) {
        return remap;
    }
    for p in people.iter().filter(|p| p.mask_area == 0) {
        remap[p.mask_id as usize] = 0;
    }
    people.retain(|p| p.mask_area > 0);
    for (i, p) in people.iter_mut().enumerate() {
        remap[p.mask_id as usize] = i as u8 + 1;
        p.mask_id = i as u8 + 1;
    }
    for m in mask.iter_mut() {
        *m = remap[*m as usize];
    }
    remap
}

#[cfg(test)]
mod tests {
    use super::*;

    fn person(mask_id: u8, mask_area: u32) -> Person {
        Person {
            mask_id,
            character: format!("c{mask_id}"),
            character_params: None,
            clip: "walk".into(),
            frame: 0,
            mirrored: false,
            keypoints: Vec::new(),
            bbox_keypoints: [0.0; 4],
            bbox_mask: [0.0; 4],
            mask_area,
        }
    }

    #[test]
    fn standing_spots_need_the_feet_and_the_shoulders_in_view() {
        // A level camera 0.2 m above the floor (y down): the vertical half-angle of view is
        // atan(212 / 365) ≈ 30°, so a point 1.2 m above the camera is in view from 2.08 m on.
        let k = Intrinsics::kinect_v2();
        let floor = FloorPlane {
            normal: Vec3::new(0.0, -1.0, 0.0),
            offset: 0.2,
            inliers: 0,
            inlier_fraction: 1.0,
        };
        let spot = |z: f32| Vec3::new(0.0, 0.2, z);
        let spots = [
            spot(1.5),
            spot(2.0),
            spot(2.2),
            spot(5.0),
            Vec3::new(9.0, 0.2, 2.5),
        ];
        assert_eq!(
            standing_spots(&spots, &k, &floor, STANDING_PROBE),
            [spot(2.2), spot(5.0)]
        );
    }

    #[test]
    fn hidden_people_are_dropped_and_the_mask_renumbered() {
        let mut people = vec![person(1, 2), person(2, 0), person(3, 1)];
        let mut mask = vec![0, 1, 1, 3];
        drop_hidden_people(&mut people, &mut mask);
        let ids: Vec<_> = people
            .iter()
            .map(|p| (p.mask_id, p.character.as_str()))
            .collect();
        assert_eq!(ids, [(1, "c1"), (2, "c3")]);
        assert_eq!(mask, [0, 1, 1, 2]);
        // Nobody hidden: unchanged.
        let mut mask2 = mask.clone();
        drop_hidden_people(&mut people, &mut mask2);
        assert_eq!((people.len(), mask2), (2, mask));
    }
}
