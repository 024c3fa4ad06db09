//! A dataset folder: `manifest.json` (a [`Manifest`] built from the shards' sidecars) and the
//! [`Dataset`] opened through it.

use std::collections::BTreeMap;
use std::fs;
use std::io;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, ensure, Context, Result};
use serde::{Deserialize, Serialize};

use dihgen_types::fold::Fold;

use crate::atomic::write_atomic;
use crate::shard::{
    read_sidecar, shard_file_name, shard_is_complete, sidecar_file_name, validate_name,
    SampleRecord, ShardCounts, ShardInfo, ShardReader, ShardSidecar,
};

/// File name of the dataset manifest inside a dataset directory.
pub const MANIFEST_FILE: &str = "manifest.json";

/// Version of the manifest and sidecar layout.
pub(crate) const MANIFEST_SCHEMA: u32 = 1;

/// Dataset totals summed over the present shards.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct Totals {
    /// Samples stored in the shards.
    pub samples: u64,
    /// Images rendered, including rejected ones.
    pub rendered: u64,
    /// Rejected images by reason.
    pub rejected: BTreeMap<String, u64>,
    /// People in the stored samples.
    #[serde(default)]
    pub people: u64,
    /// Fraction of the people whose keypoint lies outside the image, by keypoint name (for
    /// framing: with the default `framing.head_outside_fraction`, HeadTop is cut for at most 5 %).
    #[serde(default)]
    pub outside_image: BTreeMap<String, f64>,
    /// Fraction of the people whose keypoint is visible (visibility 2), by keypoint name.
    #[serde(default)]
    pub visible: BTreeMap<String, f64>,
}

/// `manifest.json`: what a dataset is, how it was made, and which shards it has.
///
/// Contains no timestamps or host details, so a split run and a single-process run with the
/// same parameters give the same manifest.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Manifest {
    pub schema: u32,
    /// Version of dihgen that wrote the manifest.
    pub dihgen_version: String,
    /// Dataset name (the shard file prefix).
    pub name: String,
    pub seed: u64,
    pub samples_per_shard: u64,
    /// Number of shards the full run produces.
    pub shards_expected: u64,
    /// Creation parameters (the render configuration).
    pub config: serde_json::Value,
    /// Present, verified shards sorted by index.
    pub shards: Vec<ShardInfo>,
    pub totals: Totals,
    /// Identity-disjoint folds of the run: each fold's characters and clips and the fraction of
    /// the run's images in it; empty for runs without folds.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub folds: Vec<FoldSummary>,
    /// Pose-diversity selection: how many distinct poses each clip contributed.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub poses: Vec<ClipPoses>,
    /// The motion library as the run used it: its distinct poses by action class.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub library: Option<LibrarySummary>,
}

/// The motion library of a run: how its distinct poses were counted and how many it has and
/// the run drew, by action class.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LibrarySummary {
    /// Character whose skeleton the poses were compared on.
    pub reference: String,
    /// Mean per-joint distance between distinct poses, meters.
    pub threshold_m: f32,
    /// Clips in the library, drawn or skipped.
    pub clips: u64,
    /// Distinct poses over the whole library (near-copies in different clips count once).
    pub distinct_poses: u64,
    /// Those of the clips the run draws (all but the `skipped` ones).
    pub drawable_poses: u64,
    /// Distinct poses drawn by the stored samples.
    pub poses_drawn: u64,
    /// Clips not drawn, with the reason (`needs_support`: a seat or kneeling surface the
    /// renderer cannot show yet).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub skipped: Vec<SkippedClip>,
    pub classes: Vec<ClassPoses>,
}

/// A clip a run does not draw.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SkippedClip {
    pub clip: String,
    pub reason: String,
}

/// The distinct poses of one action class.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClassPoses {
    /// Action class (the clip sidecars' `class`; `user` for clips without one).
    pub class: String,
    /// Family of the class (the sidecars' `family`, such as `standing` or `locomotion`).
    pub family: String,
    /// Clips of the class.
    pub clips: u64,
    /// Distinct poses of those clips (skipped ones included), counted library-wide.
    pub distinct_poses: u64,
    /// How many of them the stored samples drew.
    pub poses_drawn: u64,
}

/// One fold of a run, as the manifest records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldSummary {
    pub name: Fold,
    /// Character ids of this fold (sorted).
    pub characters: Vec<String>,
    /// Clip ids of this fold (sorted).
    pub clips: Vec<String>,
    /// Images of the whole run (all shards) in this fold.
    pub images: u64,
    /// `images` over the run's sample count.
    pub image_fraction: f64,
    /// Action classes of the fold's clips (sorted).
    #[serde(default)]
    pub classes: Vec<String>,
    /// Distinct poses of the fold's clips, and how many of them the stored samples drew.
    #[serde(default)]
    pub distinct_poses: u64,
    #[serde(default)]
    pub poses_drawn: u64,
}

/// The frames a clip contributes after pose-diversity selection.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClipPoses {
    pub clip: String,
    /// Action class of the clip (`user` without a sidecar).
    #[serde(default)]
    pub class: String,
    /// Frames looked at (every `stride`-th frame of the clip).
    pub candidates: u64,
    /// Distinct poses kept; images draw their frame among these.
    pub distinct: u64,
}

/// Shard indices of the sidecars `<name>-NNNNNN.json` in `dir`, sorted.
pub(crate) fn sidecar_indices(dir: &Path, name: &str) -> Result<Vec<u64>> {
    let prefix = format!("{name}-");
    let mut out = Vec::new();
    for entry in fs::read_dir(dir).with_context(|| format!("listing {}", dir.display()))? {
        let entry = entry.with_context(|| format!("listing {}", dir.display()))?;
        let file = entry.file_name();
        let Some(file) = file.to_str() else { continue };
        let Some(digits) = file
            .strip_prefix(&prefix)
            .and_then(|s| s.strip_suffix(".json"))
        else {
            continue;
        };
        if digits.len() >= 6 && digits.bytes().all(|b| b.is_ascii_digit()) {
            if let Ok(index) = digits.parse::<u64>() {
                if sidecar_file_name(name, index) == file {
                    out.push(index);
                }
            }
        }
    }
    out.sort_unstable();
    Ok(out)
}

/// How [`Manifest::collect_with`] checks each shard against its sidecar.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Verify {
    /// Size and SHA-256 (reads every shard).
    Hash,
    /// Name, index and size only: for sidecars this run has just written next to their tars.
    Size,
}

/// Whether shard `index`'s tar has the file name and size its sidecar records.
fn shard_size_matches(dir: &Path, name: &str, index: u64, sidecar: &ShardSidecar) -> Result<bool> {
    let file = shard_file_name(name, index);
    if sidecar.shard.file != file || sidecar.shard.index != index {
        return Ok(false);
    }
    let path = dir.join(&file);
    match fs::metadata(&path) {
        Ok(m) => Ok(m.len() == sidecar.shard.bytes),
        Err(e) if e.kind() == io::ErrorKind::NotFound => Ok(false),
        Err(e) => Err(e).with_context(|| format!("reading {}", path.display())),
    }
}

impl Manifest {
    /// Builds the manifest of dataset `name` in `dir` from its shard sidecars.
    ///
    /// Every shard with a sidecar is verified (size and SHA-256); a sidecar that does not match
    /// its tar is an error. A tar without a sidecar (an interrupted shard) is left out.
    pub fn collect(
        dir: &Path,
        name: &str,
        config: serde_json::Value,
        seed: u64,
        samples_per_shard: u64,
        shards_expected: u64,
    ) -> Result<Manifest> {
        Self::collect_with(
            dir,
            name,
            config,
            seed,
            samples_per_shard,
            shards_expected,
            Verify::Hash,
        )
    }

    /// As [`Manifest::collect`], checking each shard as `verify` says: a render run that did not
    /// resume trusts the sidecars it and its sibling processes just wrote and checks sizes only,
    /// instead of reading the whole dataset again in every process.
    pub fn collect_with(
        dir: &Path,
        name: &str,
        config: serde_json::Value,
        seed: u64,
        samples_per_shard: u64,
        shards_expected: u64,
        verify: Verify,
    ) -> Result<Manifest> {
        validate_name(name)?;
        let mut shards = Vec::new();
        let mut totals = Totals::default();
        let mut counts = ShardCounts::default();
        for index in sidecar_indices(dir, name)? {
            let sidecar_path = dir.join(sidecar_file_name(name, index));
            let sidecar = read_sidecar(dir, name, index)?.ok_or_else(|| {
                anyhow!("{} disappeared while collecting", sidecar_path.display())
            })?;
            let matches = match verify {
                Verify::Hash => shard_is_complete(dir, name, index)?,
                Verify::Size => shard_size_matches(dir, name, index, &sidecar)?,
            };
            ensure!(
                matches,
                "{}: does not match {} (missing, truncated or modified shard; rerun with --resume)",
                sidecar_path.display(),
                shard_file_name(name, index)
            );
            ensure!(
                sidecar.shard.samples <= samples_per_shard,
                "{}: shard has {} samples, more than samples_per_shard = {samples_per_shard}",
                sidecar_path.display(),
                sidecar.shard.samples
            );
            totals.samples += sidecar.shard.samples;
            counts.add(&sidecar.counts);
            shards.push(sidecar.shard);
        }
        totals.rendered = counts.rendered;
        totals.rejected = counts.rejected;
        totals.people = counts.people;
        let fraction = |tally: &BTreeMap<String, u64>| {
            tally
                .iter()
                .map(|(k, &n)| (k.clone(), n as f64 / counts.people.max(1) as f64))
                .collect()
        };
        totals.outside_image = fraction(&counts.outside_image);
        totals.visible = fraction(&counts.visible);
        Ok(Manifest {
            schema: MANIFEST_SCHEMA,
            dihgen_version: env!("CARGO_PKG_VERSION").to_string(),
            name: name.to_string(),
            seed,
            samples_per_shard,
            shards_expected,
            config,
            shards,
            totals,
            folds: Vec::new(),
            poses: Vec::new(),
            library: None,
        })
    }

    /// The distinct pose ids drawn by the samples of the shards in `dir` (the union of their
    /// sidecars' `counts.poses`), sorted.
    pub fn drawn_poses(dir: &Path, name: &str) -> Result<Vec<u32>> {
        let mut counts = ShardCounts::default();
        for index in sidecar_indices(dir, name)? {
            if let Some(sidecar) = read_sidecar(dir, name, index)? {
                counts.add(&sidecar.counts);
            }
        }
        Ok(counts.poses)
    }

    /// Whether all expected shards `0..shards_expected` are present.
    pub fn is_complete(&self) -> bool {
        self.shards.len() as u64 == self.shards_expected
            && self
                .shards
                .iter()
                .enumerate()
                .all(|(i, s)| s.index == i as u64)
    }

    /// Reads `dir/manifest.json`.
    pub fn read(dir: &Path) -> Result<Manifest> {
        let path = dir.join(MANIFEST_FILE);
        let bytes = fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
        let manifest: Manifest = serde_json::from_slice(&bytes)
            .with_context(|| format!("{}: invalid manifest JSON", path.display()))?;
        ensure!(
            manifest.schema == MANIFEST_SCHEMA,
            "{}: manifest schema {} is not supported (expected {MANIFEST_SCHEMA})",
            path.display(),
            manifest.schema
        );
        Ok(manifest)
    }
}

/// Writes `dir/manifest.json` (pretty JSON, trailing newline) via a temp file and rename.
pub fn write_manifest(dir: &Path, manifest: &Manifest) -> Result<PathBuf> {
    let path = dir.join(MANIFEST_FILE);
    let mut json = serde_json::to_vec_pretty(manifest)?;
    json.push(b'\n');
    write_atomic(&path, &json)?;
    Ok(path)
}

/// A dataset directory opened through its manifest.
#[derive(Debug, Clone)]
pub struct Dataset {
    dir: PathBuf,
    manifest: Manifest,
}

impl Dataset {
    /// Reads `dir/manifest.json` and checks that every listed shard exists with its size.
    pub fn open(dir: &Path) -> Result<Dataset> {
        let manifest = Manifest::read(dir)?;
        for shard in &manifest.shards {
            let path = dir.join(&shard.file);
            let meta = fs::metadata(&path).with_context(|| {
                format!(
                    "{}: listed shard {} is missing",
                    dir.join(MANIFEST_FILE).display(),
                    shard.file
                )
            })?;
            ensure!(
                meta.len() == shard.bytes,
                "{}: {} bytes, but the manifest says {}",
                path.display(),
                meta.len(),
                shard.bytes
            );
        }
        Ok(Dataset {
            dir: dir.to_path_buf(),
            manifest,
        })
    }

    /// The dataset directory.
    pub fn dir(&self) -> &Path {
        &self.dir
    }

    /// The parsed manifest.
    pub fn manifest(&self) -> &Manifest {
        &self.manifest
    }

    /// Shards in index order.
    pub fn shards(&self) -> &[ShardInfo] {
        &self.manifest.shards
    }

    /// Number of samples in the present shards.
    pub fn len(&self) -> u64 {
        self.manifest.shards.iter().map(|s| s.samples).sum()
    }

    /// Whether the dataset holds no samples.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Opens one shard, checking its sample count against the manifest.
    pub fn open_shard(&self, shard: &ShardInfo) -> Result<ShardReader> {
        Ok(ShardReader::open(&self.dir.join(&shard.file))?.expect_samples(shard.samples))
    }

    /// All samples of all shards in order; iteration stops after the first error.
    pub fn samples(&self) -> impl Iterator<Item = Result<SampleRecord>> + '_ {
        let mut failed = false;
        self.manifest
            .shards
            .iter()
            .flat_map(
                move |shard| -> Box<dyn Iterator<Item = Result<SampleRecord>>> {
                    match self.open_shard(shard) {
                        Ok(reader) => Box::new(reader),
                        Err(e) => Box::new(std::iter::once(Err(e))),
                    }
                },
            )
            .take_while(move |item| {
                let keep = !failed;
                failed |= item.is_err();
                keep
            })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn sidecar_index_parsing() {
        let dir = tempfile::tempdir().unwrap();
        for f in [
            "a-000001.json",
            "a-000000.json",
            "a-12.json",
            "ab-000002.json",
            "a-0000x1.json",
        ] {
            fs::write(dir.path().join(f), "{}").unwrap();
        }
        assert_eq!(sidecar_indices(dir.path(), "a").unwrap(), vec![0, 1]);
    }
}
