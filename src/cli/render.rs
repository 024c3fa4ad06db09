//! `dihgen render`: a labelled synthetic depth dataset into tar shards, and the render settings
//! shared with `dihgen bench render`.

use std::path::PathBuf;

use anyhow::Result;
use clap::Args;

use dihgen_format::validate::Scope;
use dihgen_synth::config::{BackgroundsConfig, RenderConfig, RendererKind};
use dihgen_synth::run::{self, Generator, RunOptions};

#[derive(Args)]
pub struct RenderArgs {
    /// Output dataset folder.
    #[arg(long)]
    out: PathBuf,
    #[command(flatten)]
    settings: Settings,
    /// Index of this process among --shard-count processes (e.g. $SLURM_ARRAY_TASK_ID).
    #[arg(long, default_value_t = 0)]
    shard_index: u64,
    /// Number of processes sharing the run; process i writes the shards s with s % n == i.
    #[arg(long, default_value_t = 1)]
    shard_count: u64,
    /// Keep shards that are already complete and render only the missing ones.
    #[arg(long)]
    resume: bool,
    /// Do not draw a progress bar.
    #[arg(long)]
    no_progress: bool,
    /// Validate the shards this process wrote (as `dihgen validate` does) before finishing.
    #[arg(long)]
    validate: bool,
}

/// Render settings: a TOML file, overridden by flags.
#[derive(Args)]
pub struct Settings {
    /// TOML config file (see docs/config.md).
    #[arg(long)]
    config: Option<PathBuf>,
    /// Number of samples.
    #[arg(long)]
    count: Option<u64>,
    #[arg(long)]
    seed: Option<u64>,
    /// Samples per shard.
    #[arg(long)]
    shard_size: Option<u64>,
    /// Character files or folders (default: the embedded characters).
    #[arg(long, num_args = 1..)]
    characters: Option<Vec<PathBuf>>,
    /// BVH files or folders (default: the embedded clips).
    #[arg(long, num_args = 1..)]
    mocap: Option<Vec<PathBuf>>,
    /// Joint mapping file (TOML or JSON) for BVH files of an unknown skeleton naming.
    #[arg(long)]
    mocap_mapping: Option<PathBuf>,
    /// Image width and height in pixels.
    #[arg(long, num_args = 2, value_names = ["W", "H"])]
    resolution: Option<Vec<u32>>,
    /// Focal lengths fx fy and principal point cx cy, pixels.
    #[arg(long, num_args = 4, value_names = ["FX", "FY", "CX", "CY"])]
    intrinsics: Option<Vec<f32>>,
    /// Also write float32 depth as OpenEXR.
    #[arg(long)]
    depth_exr: bool,
    /// Leave out the body-part maps (`<key>.parts.png`); visibility is still decided by part.
    #[arg(long)]
    no_parts: bool,
    /// Images per GPU submission.
    #[arg(long)]
    batch: Option<usize>,
    /// Rasteriser: auto (wgpu on a hardware GPU, else cpu), wgpu (a GPU, or lavapipe on the
    /// CPU) or cpu (dihgen's own rasteriser).
    #[arg(long, value_name = "auto|wgpu|cpu")]
    renderer: Option<RendererKind>,
    /// People per image: a number, or a range MIN..MAX drawn uniformly (1 to 4).
    #[arg(long, value_parser = parse_people, value_name = "N|MIN..MAX")]
    people: Option<[u32; 2]>,
    /// Probability that a person's pose is mirrored left/right.
    #[arg(long, value_name = "P")]
    mirror: Option<f64>,
    /// Pose-diversity threshold: mean per-joint distance (meters) a frame must keep from the
    /// frames already selected, in any clip of the library; 0 uses every frame.
    #[arg(long, value_name = "METERS")]
    pose_threshold: Option<f32>,
    /// Render without identity-disjoint train/val/test folds.
    #[arg(long)]
    no_folds: bool,
    /// Render the bodies for depth backgrounds: `default` (the embedded set) or a folder of
    /// depth frames; cameras stand on each frame's floor, with the folder's intrinsics.
    #[arg(long, value_name = "default|DIR")]
    backgrounds: Option<PathBuf>,
    /// Write finished composites (background + body + the `[pipeline]` noise and augmentation,
    /// the trainer's own data path) to the shards instead of clean bodies.
    #[arg(long)]
    composite: bool,
}

/// Parses `--people`: `N` or `MIN..MAX`.
fn parse_people(text: &str) -> std::result::Result<[u32; 2], String> {
    let num = |t: &str| {
        t.trim()
            .parse::<u32>()
            .map_err(|_| format!("expected a number or MIN..MAX, got {text:?}"))
    };
    let [lo, hi] = match text.split_once("..") {
        Some((a, b)) => [num(a)?, num(b.strip_prefix('=').unwrap_or(b))?],
        None => [num(text)?; 2],
    };
    if !(1..=4).contains(&lo) || lo > hi || hi > 4 {
        return Err(format!(
            "people must lie in 1..4 with MIN <= MAX, got {text:?}"
        ));
    }
    Ok([lo, hi])
}

impl Settings {
    /// The config file (or the defaults) with the flags applied, validated.
    pub fn resolve(self) -> Result<RenderConfig> {
        let mut c = match &self.config {
            Some(p) => RenderConfig::load(p)?,
            None => RenderConfig::default(),
        };
        if let Some(v) = self.count {
            c.count = v;
        }
        if let Some(v) = self.seed {
            c.seed = v;
        }
        if let Some(v) = self.shard_size {
            c.shard_size = v;
        }
        if let Some(v) = self.characters {
            c.characters = v;
        }
        if let Some(v) = self.mocap {
            c.mocap = v;
        }
        if let Some(v) = self.mocap_mapping {
            c.mocap_mapping = Some(v);
        }
        if let Some(r) = self.resolution {
            let (old_w, old_h) = (c.intrinsics.width, c.intrinsics.height);
            c.intrinsics.width = r[0];
            c.intrinsics.height = r[1];
            // Keep the principal point at the image centre when only the resolution changes.
            if self.intrinsics.is_none() {
                c.intrinsics.cx += (r[0] as f32 - old_w as f32) / 2.0;
                c.intrinsics.cy += (r[1] as f32 - old_h as f32) / 2.0;
            }
        }
        if let Some(k) = self.intrinsics {
            (
                c.intrinsics.fx,
                c.intrinsics.fy,
                c.intrinsics.cx,
                c.intrinsics.cy,
            ) = (k[0], k[1], k[2], k[3]);
        }
        if self.depth_exr {
            c.depth_exr = true;
        }
        if self.no_parts {
            c.parts = false;
        }
        if let Some(b) = self.batch {
            c.batch = b;
        }
        if let Some(r) = self.renderer {
            c.renderer = r;
        }
        if let Some(p) = self.people {
            c.people = p;
        }
        if let Some(p) = self.mirror {
            c.poses.mirror_probability = p;
        }
        if let Some(t) = self.pose_threshold {
            c.poses.threshold = t;
        }
        if self.no_folds {
            c.folds.enabled = false;
        }
        if self.composite {
            c.composite = true;
        }
        if let Some(source) = self.backgrounds {
            match &mut c.backgrounds {
                Some(b) => b.source = source,
                None => c.backgrounds = Some(BackgroundsConfig::new(source)),
            }
        }
        c.validate()?;
        Ok(c)
    }
}

pub fn run(args: RenderArgs) -> Result<()> {
    let config = args.settings.resolve()?;
    let generator = Generator::new(config)?;
    for w in generator.warnings() {
        eprintln!("warning: {w}");
    }
    let (renderer, why) = generator.renderer();
    eprintln!("renderer: {} ({why})", renderer.as_str());
    let options = RunOptions {
        out: args.out.clone(),
        shard_index: args.shard_index,
        shard_count: args.shard_count,
        resume: args.resume,
        progress: !args.no_progress,
    };
    let s = run::run(&generator, &options)?;
    let secs = s.elapsed.as_secs_f64();
    say!(
        "wrote {} samples in {} shards to {} ({} shards already complete) in {secs:.1} s: {:.1} images/s on {}",
        s.rendered,
        s.shards_written,
        args.out.display(),
        s.shards_skipped,
        s.rendered as f64 / secs.max(1e-9),
        s.device
    );
    if !s.rejected.is_empty() {
        let list: Vec<String> = s
            .rejected
            .iter()
            .map(|(k, v)| format!("{k}: {v}"))
            .collect();
        say!("rejected draws: {}", list.join(", "));
    }
    say!("manifest: {}", args.out.join("manifest.json").display());
    if args.validate {
        let scope = Scope {
            index: args.shard_index,
            count: args.shard_count,
        };
        super::validate::check(&args.out, scope, 20, !args.no_progress)?;
    }
    Ok(())
}
