//! The render configuration: every knob of a `dihgen render` run, loadable from TOML.
//!
//! The whole configuration is recorded in the dataset manifest, so a dataset says how it was made.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use dihgen_data::background::FoldPolicy;
use dihgen_data::composite::Conflict;
use dihgen_data::pipeline::OnConflict;
use dihgen_types::bounds;
use dihgen_types::camera::{Intrinsics, ViewSampling};
use dihgen_types::label::LabelConfig;

/// The rasteriser of a run. Both follow the same conventions and give the same masks; depth
/// agrees to well under a millimeter (see `tests/render.rs`), so a dataset records which one
/// made it.
///
/// Written `auto`, `wgpu` or `cpu` in config files and on the command line; a dataset's
/// manifest records the one that rendered it (never `auto`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum RendererKind {
    /// wgpu on a hardware GPU adapter, the CPU rasteriser otherwise (the default).
    Auto,
    /// wgpu: a GPU when there is one, else Mesa's lavapipe (Vulkan on the CPU) or GL.
    Wgpu,
    /// dihgen's own multi-threaded CPU rasteriser: on machines without a GPU it renders
    /// bodies with 3–4× less CPU time than lavapipe.
    Cpu,
}

impl std::str::FromStr for RendererKind {
    type Err = String;

    fn from_str(s: &str) -> std::result::Result<Self, Self::Err> {
        match s {
            "auto" => Ok(Self::Auto),
            "wgpu" => Ok(Self::Wgpu),
            "cpu" => Ok(Self::Cpu),
            _ => Err(format!(
                "unknown renderer {s:?} (expected auto, wgpu or cpu)"
            )),
        }
    }
}

impl RendererKind {
    /// The renderer's name as config files write it.
    pub fn as_str(self) -> &'static str {
        match self {
            Self::Auto => "auto",
            Self::Wgpu => "wgpu",
            Self::Cpu => "cpu",
        }
    }

    /// The renderer a run uses, and why: `Auto` becomes wgpu when wgpu has a hardware GPU
    /// adapter ([`dihgen_render::hardware_adapter`]) and the CPU rasteriser otherwise, which on
    /// machines without a GPU needs 3–4× less CPU per image than wgpu on lavapipe.
    pub fn resolve(self) -> (RendererKind, String) {
        match self {
            Self::Auto => match dihgen_render::hardware_adapter() {
                Some(gpu) => (Self::Wgpu, format!("auto: hardware GPU {gpu}")),
                None => (
                    Self::Cpu,
                    "auto: no hardware GPU adapter (--renderer wgpu would render through a \
                     software Vulkan driver)"
                        .to_string(),
                ),
            },
            kind => (kind, "--renderer / config".to_string()),
        }
    }
}

/// Everything that determines the output of a render run.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RenderConfig {
    /// Number of accepted samples in the whole dataset.
    pub count: u64,
    /// Seed of the run; the same seed and config give byte-identical shards.
    pub seed: u64,
    /// Samples per shard (the last shard may be short).
    pub shard_size: u64,
    /// Shard file prefix: `<name>-000000.tar`.
    pub name: String,
    /// Character files (.glb/.gltf) or folders of them; empty = the embedded defaults.
    pub characters: Vec<PathBuf>,
    /// Motion clips (.bvh) or folders of them; empty = the embedded defaults.
    pub mocap: Vec<PathBuf>,
    /// A joint mapping file (TOML or JSON) for BVH skeletons of an unknown naming.
    pub mocap_mapping: Option<PathBuf>,
    /// Depth camera intrinsics (default: Kinect v2-like 512×424, f = 365).
    pub intrinsics: Intrinsics,
    /// Viewpoint sampling (default: the paper's 8 m recording zone).
    pub camera: ViewSampling,
    /// Visibility test and sample rejection.
    pub labels: LabelConfig,
    /// How much of a person may be cut off by the image border.
    pub framing: FramingConfig,
    /// Also write float32 depth in OpenEXR (`<key>.depth.exr`, meters).
    pub depth_exr: bool,
    /// Write each sample's body-part map (`<key>.parts.png`). The parts are rendered either
    /// way: keypoint visibility is decided by them.
    pub parts: bool,
    /// Which rasteriser renders depth and masks.
    pub renderer: RendererKind,
    /// Images rendered per GPU submission.
    pub batch: usize,
    /// Draws tried for one sample before the run stops with an error.
    pub max_attempts: u32,
    /// Relative weight of each character (by id) when a character is drawn for an image;
    /// characters not listed weigh 1, so an empty table draws them uniformly.
    pub character_weights: BTreeMap<String, f64>,
    /// Pose-diversity frame selection and mirroring.
    pub poses: PoseConfig,
    /// Identity-disjoint train/val/test folds.
    pub folds: FoldConfig,
    /// Number of people per image, uniform in `[min, max]` (1..=4).
    pub people: [u32; 2],
    /// Smallest horizontal distance between the joints of two people of a scene, meters: keeps
    /// bodies from interpenetrating.
    pub people_separation: f32,
    /// Render the bodies for depth backgrounds (cameras standing on each frame's floor).
    pub backgrounds: Option<BackgroundsConfig>,
    /// Write finished composites (background, body, sensor noise, augmentation through
    /// [`dihgen_data::pipeline::Pipeline`], the trainer's own data path) instead of clean bodies.
    pub composite: bool,
    /// The data path of `composite` (the trainer's `[pipeline]` section).
    pub pipeline: dihgen_data::pipeline::PipelineConfig,
}

/// Bodies rendered for depth backgrounds: per sample a frame of the sample's fold is drawn, the
/// body is rendered with the folder's intrinsics and a camera whose height, pitch and roll come
/// from the frame's floor plane, standing on visible floor in front of the background.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackgroundsConfig {
    /// A folder of depth frames (16-bit mm PNG or EXR, with `camera-intrinsics.txt`), or
    /// `default` for the embedded set.
    pub source: PathBuf,
    /// Millimeter values that mean "no data" in PNG frames.
    #[serde(default = "default_invalid_mm")]
    pub invalid_mm: Vec<u16>,
    /// How frames are assigned to folds: `sorted` (consecutive blocks) or `hash` (by name).
    #[serde(default = "default_fold_policy")]
    pub fold_policy: FoldPolicy,
    /// Required gap between a body and the background behind it, meters.
    #[serde(default = "default_margin")]
    pub margin: f32,
    /// When the background is in front of a placed body: `move_closer` (stand it nearer the
    /// camera along the floor, by at most a factor `min_scale` of its distance) or `reject`
    /// (place it elsewhere).
    #[serde(default = "default_conflict")]
    pub conflict: OnConflict,
    /// Smallest distance factor `move_closer` may apply.
    #[serde(default = "default_min_scale")]
    pub min_scale: f32,
    /// Floor positions tried per person before the background frame is redrawn.
    #[serde(default = "default_placement_attempts")]
    pub placement_attempts: u32,
}

fn default_invalid_mm() -> Vec<u16> {
    vec![0, 65535]
}
fn default_fold_policy() -> FoldPolicy {
    FoldPolicy::Sorted
}
fn default_margin() -> f32 {
    0.05
}
fn default_conflict() -> OnConflict {
    OnConflict::MoveCloser
}
fn default_min_scale() -> f32 {
    0.5
}
fn default_placement_attempts() -> u32 {
    10
}

impl BackgroundsConfig {
    /// Settings for a folder (or `default`) with every other key at its default.
    pub fn new(source: PathBuf) -> Self {
        Self {
            source,
            invalid_mm: default_invalid_mm(),
            fold_policy: default_fold_policy(),
            margin: default_margin(),
            conflict: default_conflict(),
            min_scale: default_min_scale(),
            placement_attempts: default_placement_attempts(),
        }
    }

    /// The conflict policy as the compositor takes it.
    pub(crate) fn conflict_policy(&self) -> Conflict {
        match self.conflict {
            OnConflict::MoveCloser => Conflict::MoveCloser {
                min_scale: self.min_scale,
            },
            OnConflict::Reject => Conflict::Reject,
        }
    }
}

/// Framing: people may stand partly outside the image, as on a real robot, but their head is
/// cut off only for a bounded share of them (a person is drawn again when it is not its turn).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FramingConfig {
    /// Fraction of people whose HeadTop may lie outside the image: each person draw may cut
    /// the head with this probability, else a draw with the head cut is rejected
    /// (`head_outside_image`). 1 allows any framing.
    pub head_outside_fraction: f64,
}

impl Default for FramingConfig {
    fn default() -> Self {
        Self {
            head_outside_fraction: 0.05,
        }
    }
}

/// Which frames of each clip are drawn, and mirroring.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PoseConfig {
    /// A frame is kept only when its root-aligned pose differs from every frame kept before it,
    /// in any clip of the library, by at least this mean per-joint distance, meters (0 keeps
    /// every frame looked at).
    pub threshold: f32,
    /// Look at every `stride`-th frame of each clip.
    pub stride: usize,
    /// Probability that a person's pose is mirrored left/right (joints swapped and reflected);
    /// one half by default, so that a left-handed wave is as likely as a right-handed one.
    pub mirror_probability: f64,
}

impl Default for PoseConfig {
    fn default() -> Self {
        Self {
            threshold: crate::pose_select::DEFAULT_THRESHOLD_M,
            stride: 1,
            mirror_probability: 0.5,
        }
    }
}

/// Identity-disjoint folds: characters and clips are split over train/val/test (at least one of
/// each per fold) and every image draws its fold with `fractions`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoldConfig {
    /// Split into folds (needs at least 3 characters and 3 clips).
    pub enabled: bool,
    /// Target image fractions of train, val and test (the paper: 85/5/10).
    pub fractions: [f64; 3],
    /// Seed of the identity split, kept apart from the run's seed so that datasets rendered
    /// with different seeds share their folds.
    pub seed: u64,
}

impl Default for FoldConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            fractions: crate::split::DEFAULT_FRACTIONS,
            seed: 0,
        }
    }
}

impl Default for RenderConfig {
    fn default() -> Self {
        Self {
            count: 2000,
            seed: 0,
            shard_size: 1000,
            name: "dih".into(),
            characters: Vec::new(),
            mocap: Vec::new(),
            mocap_mapping: None,
            intrinsics: Intrinsics::kinect_v2(),
            camera: ViewSampling::default(),
            labels: LabelConfig::default(),
            framing: FramingConfig::default(),
            depth_exr: false,
            parts: true,
            renderer: RendererKind::Auto,
            batch: 32,
            max_attempts: 1000,
            character_weights: BTreeMap::new(),
            poses: PoseConfig::default(),
            folds: FoldConfig::default(),
            people: [1, 1],
            people_separation: 0.5,
            backgrounds: None,
            composite: false,
            pipeline: dihgen_data::pipeline::PipelineConfig::default(),
        }
    }
}

impl RenderConfig {
    /// Reads a TOML file; unknown keys are errors, missing keys take their defaults.
    pub fn load(path: &Path) -> Result<Self> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config file {}", path.display()))?;
        let config: Self =
            toml::from_str(&text).map_err(|e| anyhow::anyhow!("{}: {e}", path.display()))?;
        config
            .validate()
            .with_context(|| format!("invalid config file {}", path.display()))?;
        Ok(config)
    }

    /// Checks value ranges, naming the offending setting.
    pub fn validate(&self) -> Result<()> {
        anyhow::ensure!(self.count > 0, "count must be at least 1");
        anyhow::ensure!(self.shard_size > 0, "shard_size must be at least 1");
        anyhow::ensure!(self.batch > 0, "batch must be at least 1");
        anyhow::ensure!(
            !self.name.is_empty() && !self.name.contains(['/', '.', '\\']),
            "name must be a plain file prefix without '/', '\\' or '.', got {:?}",
            self.name
        );
        bounds::check_intrinsics("intrinsics", &self.intrinsics)?;
        self.camera.validate()?;
        let l = &self.labels;
        bounds::LABELS_VISIBILITY_TOLERANCE.check(l.visibility_tolerance)?;
        bounds::LABELS_MIN_PERSON_HEIGHT_PX.check(l.min_person_height_px)?;
        anyhow::ensure!(
            self.labels.min_keypoints_in_image <= 17,
            "labels.min_keypoints_in_image must be at most 17"
        );
        for (id, w) in &self.character_weights {
            anyhow::ensure!(
                w.is_finite() && *w >= 0.0,
                "character_weights.{id} must be a non-negative number, got {w}"
            );
        }
        let p = &self.poses;
        bounds::POSES_THRESHOLD.check(p.threshold)?;
        anyhow::ensure!(p.stride >= 1, "poses.stride must be at least 1");
        bounds::FRAMING_HEAD_OUTSIDE_FRACTION.check(self.framing.head_outside_fraction)?;
        bounds::POSES_MIRROR_PROBABILITY.check(p.mirror_probability)?;
        anyhow::ensure!(
            self.folds
                .fractions
                .iter()
                .all(|f| f.is_finite() && *f > 0.0),
            "folds.fractions must be three positive numbers, got {:?}",
            self.folds.fractions
        );
        let [lo, hi] = self.people;
        anyhow::ensure!(
            (1..=4).contains(&lo) && lo <= hi && hi <= 4,
            "people must be [min, max] with 1 <= min <= max <= 4, got [{lo}, {hi}]"
        );
        bounds::PEOPLE_SEPARATION.check(self.people_separation)?;
        // Checked also when unused (without `--composite`): a NaN is bad input wherever it is.
        self.pipeline
            .validate()
            .context("invalid [pipeline] section")?;
        if let Some(b) = &self.backgrounds {
            bounds::BACKGROUNDS_MARGIN.check(b.margin)?;
            anyhow::ensure!(
                b.min_scale > 0.0 && b.min_scale <= 1.0,
                "backgrounds.min_scale must be in (0, 1], got {}",
                b.min_scale
            );
            anyhow::ensure!(
                b.placement_attempts >= 1,
                "backgrounds.placement_attempts must be at least 1"
            );
        }
        Ok(())
    }

    /// Number of shards of the whole dataset.
    pub(crate) fn shard_total(&self) -> u64 {
        self.count.div_ceil(self.shard_size)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn toml_overrides_defaults_and_rejects_unknown_keys() {
        let dir = tempfile::tempdir().unwrap();
        let good = dir.path().join("good.toml");
        std::fs::write(&good, "count = 10\nseed = 3\n[camera]\nzone_radius = 4.0\n").unwrap();
        let c = RenderConfig::load(&good).unwrap();
        assert_eq!((c.count, c.seed, c.camera.zone_radius), (10, 3, 4.0));
        assert_eq!(c.intrinsics, Intrinsics::kinect_v2());

        let bad = dir.path().join("bad.toml");
        std::fs::write(&bad, "count = 10\n\ncolour = 3\n").unwrap();
        let e = format!("{:#}", RenderConfig::load(&bad).unwrap_err());
        assert!(
            e.contains("bad.toml") && e.contains("colour") && e.contains("line 3"),
            "{e}"
        );

        let range = dir.path().join("range.toml");
        std::fs::write(&range, "[camera]\nmin_distance = 9.0\n").unwrap();
        let e = format!("{:#}", RenderConfig::load(&range).unwrap_err());
        assert!(
            e.contains("range.toml") && e.contains("min_distance"),
            "{e}"
        );
    }

    #[test]
    fn shard_total_rounds_up() {
        let c = RenderConfig {
            count: 2001,
            shard_size: 1000,
            ..Default::default()
        };
        assert_eq!(c.shard_total(), 3);
    }
}
