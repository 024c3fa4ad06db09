//! `dihgen mocap`: author the procedural motion library (.bvh clips with .json sidecars, in the
//! CMU skeleton), and measure how close a library comes to real motion capture (`coverage`).

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{Context, Result};
use clap::Subcommand;

#[derive(Subcommand)]
pub enum MocapCommand {
    /// Author the motion library: every clip as BVH with its sidecar, and README.md.
    Author {
        /// Folder to write (library files of earlier runs no longer in it are removed).
        #[arg(long, default_value = "mocap")]
        out: PathBuf,
        /// Library seed (the same seed writes byte-identical files).
        #[arg(long, default_value_t = dihgen_authoring::motion::DEFAULT_SEED)]
        seed: u64,
        /// List every file written.
        #[arg(long)]
        verbose: bool,
    },
    /// How close the library comes to real motion: for every frame of the reference clips, the
    /// distance to the nearest library pose (median, p90 and max per clip, centimeters).
    Coverage {
        /// Reference clips (real motion capture): .bvh files or folders of them.
        #[arg(long = "reference", required = true, num_args = 1..)]
        references: Vec<PathBuf>,
        /// The library: .bvh files (with their .json sidecars) or folders; the embedded default
        /// library when omitted.
        #[arg(long, num_args = 1..)]
        mocap: Vec<PathBuf>,
        /// Joint-name mapping for the reference clips (TOML or JSON, as `mocap_mapping`).
        #[arg(long)]
        mapping: Option<PathBuf>,
        /// Distinct-pose threshold, meters (as `poses.threshold`).
        #[arg(long, default_value_t = dihgen_synth::pose_select::DEFAULT_THRESHOLD_M)]
        threshold: f32,
        /// Leave the library's mirror images out (as `poses.mirror_probability = 0`).
        #[arg(long)]
        no_mirror: bool,
        /// Also print, per clip, each keypoint's mean distance to the nearest library pose.
        #[arg(long)]
        per_keypoint: bool,
    },
}

pub fn run(command: MocapCommand) -> Result<()> {
    match command {
        MocapCommand::Author { out, seed, verbose } => author(&out, seed, verbose),
        MocapCommand::Coverage {
            references,
            mocap,
            mapping,
            threshold,
            no_mirror,
            per_keypoint,
        } => coverage(
            &references,
            &mocap,
            mapping.as_deref(),
            threshold,
            no_mirror,
            per_keypoint,
        ),
    }
}

fn author(out: &Path, seed: u64, verbose: bool) -> Result<()> {
    let start = Instant::now();
    let report = dihgen_authoring::motion::author_defaults(out, seed)?;
    if verbose {
        for p in &report.written {
            say!("wrote {}", p.display());
        }
    }
    for p in &report.removed {
        say!("removed {}", p.display());
    }
    say!(
        "{:<18} {:<10} {:>5} {:>7} {:>8} {:>8} {:>8} {:>8} {:>8} {:>8}",
        "class",
        "family",
        "clips",
        "frames",
        "distinct",
        "angle%",
        "inters%",
        "floor%",
        "slide%",
        "balance%"
    );
    let mut over = Vec::new();
    for c in &report.classes {
        let r = c.violations.rates();
        say!(
            "{:<18} {:<10} {:>5} {:>7} {:>8} {:>8.3} {:>8.3} {:>8.3} {:>8.3} {:>8.3}",
            c.name,
            c.family,
            c.clips,
            c.frames,
            c.distinct,
            100.0 * r.angle,
            100.0 * r.intersection,
            100.0 * r.floor,
            100.0 * r.slide,
            100.0 * r.balance
        );
        let bad = c
            .violations
            .over(&dihgen_authoring::motion::plausibility::limits(&c.name));
        if !bad.is_empty() {
            over.push(format!("{}: {}", c.name, bad.join(", ")));
            for (kind, frame, what) in &c.violations.examples {
                say!("    first {kind}: frame {frame}: {what}");
            }
        }
    }
    say!(
        "{} clips, {} frames, {} distinct poses, {:.1} MB in {}",
        report.classes.iter().map(|c| c.clips).sum::<usize>(),
        report.frames,
        report.distinct,
        report.bytes as f64 / 1e6,
        out.display()
    );
    say!(
        "authored in {:.1} s (clips {:.1} s, distinct poses {:.1} s, checks {:.1} s, writing {:.1} s)",
        start.elapsed().as_secs_f64(),
        report.seconds[0],
        report.seconds[1],
        report.seconds[2],
        report.seconds[3]
    );
    for o in &over {
        say!("over the plausibility limits: {o}");
    }
    Ok(())
}

fn coverage(
    references: &[PathBuf],
    mocap: &[PathBuf],
    mapping: Option<&Path>,
    threshold: f32,
    no_mirror: bool,
    per_keypoint: bool,
) -> Result<()> {
    use dihgen_synth::{assets, config::PoseConfig, retarget::JointMap, run::REFERENCE_CHARACTER};
    anyhow::ensure!(
        threshold.is_finite() && threshold >= 0.0,
        "--threshold must be >= 0 meters, got {threshold}"
    );
    let cast = assets::characters(&[])?;
    let reference = cast
        .iter()
        .find(|c| c.id == REFERENCE_CHARACTER)
        .context("the embedded cast has no reference character")?;
    let library = assets::clips(mocap)?;
    let clips = assets::clips(references)?;
    let map = mapping.map(JointMap::load).transpose()?;
    let poses = PoseConfig {
        threshold,
        stride: 1,
        mirror_probability: if no_mirror { 0.0 } else { 0.5 },
    };
    let report =
        dihgen_synth::coverage::coverage(&library, &clips, reference, &poses, map.as_ref())?;
    say!(
        "{} library poses from {} clip{} against {} reference clip{}, on {} ({})",
        report.poses,
        library.len(),
        if library.len() == 1 { "" } else { "s" },
        clips.len(),
        if clips.len() == 1 { "" } else { "s" },
        reference.id,
        if no_mirror {
            "no mirror images"
        } else {
            "with mirror images"
        }
    );
    say!(
        "{:<24} {:>7} {:>10} {:>7} {:>7}",
        "clip",
        "frames",
        "median cm",
        "p90 cm",
        "max cm"
    );
    for c in &report.clips {
        say!(
            "{:<24} {:>7} {:>10.1} {:>7.1} {:>7.1}",
            c.clip,
            c.distances.len(),
            100.0 * c.quantile(0.5),
            100.0 * c.quantile(0.9),
            100.0 * c.quantile(1.0)
        );
    }
    if per_keypoint {
        let names = dihgen_synth::coverage::COMPARED.map(|k| dihgen_types::label::KEYPOINTS[k]);
        say!("mean distance per keypoint to the nearest library pose, cm:");
        for c in &report.clips {
            let row: Vec<String> = names
                .iter()
                .zip(&c.per_keypoint)
                .map(|(n, d)| format!("{n} {:.1}", 100.0 * d))
                .collect();
            say!("{:<24} {}", c.clip, row.join(", "));
        }
    }
    Ok(())
}
