//! The viewer's sample index: one compact entry per sample with where its tar members lie and
//! the figures the filters, sort orders and dashboard need, built once and cached beside the
//! dataset in `.dihgen-view/index.bin` (keyed by the SHA-256 of `manifest.json`).
//!
//! The cache file is `DIHVIDX1`, a little-endian u32 length and the JSON of the index without
//! its entries, then the entries in a fixed binary layout (see [`Index::encode`]), so that
//! 200,000 entries load in a fraction of a second.
//!
//! A sample whose depth or mask PNG does not decode, or whose two sizes differ, is indexed as
//! broken: its labels are kept (filters and the dashboard count it), it has no depth figures,
//! and it is not rendered. The part map (`<key>.parts.png`, absent in schema-1 samples and runs
//! without part maps) is only located here; it is decoded when the `segments` layer is drawn.
//!
//! Per-person figures: `height_px` is the height of the person's mask bounding box; `distance`
//! is the distance in meters from the camera centre to the mid-hip point; `azimuth` is the
//! horizontal angle in degrees of the camera as seen from the body (0 = in front, +90 = on the
//! person's left, ±180 = behind), the body's facing taken from its hips.

use std::collections::{BTreeMap, BTreeSet};
use std::fs;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use dihgen_format::atomic::write_atomic;
use dihgen_format::codec::{decode_depth_png, decode_mask_png};
use dihgen_format::index::{SampleIndex, Scanned};
use dihgen_format::manifest::{Dataset, MANIFEST_FILE};
use dihgen_types::label::KEYPOINTS;
use dihgen_types::sample::SampleMeta;

/// Version of the cached index layout; a different version rebuilds the cache.
/// 2: the per-entry depth byte became flags (has depth, broken).
/// 3: the span of the part map and its flag.
pub(crate) const INDEX_SCHEMA: u32 = 3;

/// Folder of the viewer's cache inside a dataset directory.
pub(crate) const CACHE_DIR: &str = ".dihgen-view";

/// Byte range `[offset, length]` of a tar member inside its shard.
pub use dihgen_format::index::Span;

/// One person of an indexed sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PersonEntry {
    /// Index into [`Index::characters`].
    pub character: u32,
    /// Index into [`Index::clips`].
    pub clip: u32,
    pub frame: u32,
    /// Visibility digits of the 17 keypoints (`'0'`, `'1'` or `'2'`), in `KEYPOINTS` order.
    pub vis: String,
    /// Height of the mask bounding box, pixels.
    pub height_px: f32,
    /// Camera-to-mid-hip distance, meters.
    pub distance: f32,
    /// Camera azimuth relative to the body, degrees in (-180, 180].
    pub azimuth: f32,
}

impl PersonEntry {
    /// Number of keypoints with visibility 2.
    pub fn visible(&self) -> usize {
        self.vis.bytes().filter(|&b| b == b'2').count()
    }
}

/// One indexed sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Entry {
    pub key: String,
    /// Index into [`Index::shards`].
    pub shard: u32,
    pub json: Span,
    pub depth: Span,
    pub mask: Span,
    /// The part map; absent without one.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub parts: Option<Span>,
    pub width: u32,
    pub height: u32,
    /// Index into [`Index::folds`]; absent for samples without a fold.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fold: Option<u32>,
    pub people: Vec<PersonEntry>,
    /// Height of the camera above the floor, meters.
    pub camera_height: f32,
    /// Minimum, median and maximum depth of the person pixels, meters; absent without any.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub depth_m: Option<[f32; 3]>,
    /// Whether the depth or mask PNG does not decode or their sizes differ.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub broken: bool,
}

impl Entry {
    /// Fraction of the sample's keypoints (17 per person) that are visible; 0 without people.
    pub(crate) fn visible_fraction(&self) -> f32 {
        let total = self.people.len() * KEYPOINTS.len();
        if total == 0 {
            return 0.0;
        }
        self.people.iter().map(PersonEntry::visible).sum::<usize>() as f32 / total as f32
    }
}

/// Pose diversity of one motion clip over the dataset.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ClipStats {
    /// People rendered with this clip.
    pub people: u64,
    /// Distinct frames of the clip used.
    pub distinct_frames: u64,
    /// RMS distance in meters of a keypoint from its mean position over the clip's people, with
    /// the poses taken relative to the mid hip and the body's facing.
    pub spread_m: f64,
}

/// The whole index of a dataset.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Index {
    pub schema: u32,
    /// SHA-256 (hex) of the dataset's `manifest.json` the index was built from.
    pub manifest_sha256: String,
    /// Dataset name (from the manifest).
    pub name: String,
    /// Shard file names.
    pub shards: Vec<String>,
    pub folds: Vec<String>,
    pub characters: Vec<String>,
    pub clips: Vec<String>,
    /// Per clip, aligned with `clips`.
    pub clip_stats: Vec<ClipStats>,
    pub entries: Vec<Entry>,
}

const MAGIC: &[u8; 8] = b"DIHVIDX1";

/// Bits of an entry's flags byte in the cache file.
const FLAG_DEPTH: u8 = 1;
const FLAG_BROKEN: u8 = 2;
const FLAG_PARTS: u8 = 4;

/// Bounds-checked little-endian reader over the cache bytes.
struct Reader<'a> {
    b: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize) -> Result<&'a [u8]> {
        let end = self
            .at
            .checked_add(n)
            .filter(|&e| e <= self.b.len())
            .ok_or_else(|| anyhow!("truncated at byte {} (wanted {n} more)", self.at))?;
        let s = &self.b[self.at..end];
        self.at = end;
        Ok(s)
    }
    fn u16(&mut self) -> Result<u16> {
        Ok(u16::from_le_bytes(self.take(2)?.try_into()?))
    }
    fn u32(&mut self) -> Result<u32> {
        Ok(u32::from_le_bytes(self.take(4)?.try_into()?))
    }
    fn u64(&mut self) -> Result<u64> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into()?))
    }
    fn f32(&mut self) -> Result<f32> {
        Ok(f32::from_le_bytes(self.take(4)?.try_into()?))
    }
}

/// A string table built in first-seen order, then sorted so that ids are deterministic.
#[derive(Default)]
struct Table(BTreeSet<String>);

impl Table {
    fn ids(&self) -> (Vec<String>, BTreeMap<String, u32>) {
        let names: Vec<String> = self.0.iter().cloned().collect();
        let ids = names
            .iter()
            .enumerate()
            .map(|(i, n)| (n.clone(), i as u32))
            .collect();
        (names, ids)
    }
}

/// A sample read from a shard, before its strings are interned.
/// (Only the compact entry is kept, so memory stays proportional to the index size.)
struct Raw {
    /// The entry with its fold, character and clip ids still unset.
    entry: Entry,
    fold: Option<String>,
    /// Character and clip of each person.
    names: Vec<(String, String)>,
    /// Why the sample is broken (see [`Entry::broken`]).
    broken: Option<String>,
}

/// SHA-256 of the dataset's manifest file, hex.
pub(crate) fn manifest_hash(dir: &Path) -> Result<String> {
    let path = dir.join(MANIFEST_FILE);
    let bytes = fs::read(&path).with_context(|| format!("reading {}", path.display()))?;
    Ok(hex(&Sha256::digest(&bytes)))
}

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

/// Path of the cached index of dataset `dir`.
pub(crate) fn cache_path(dir: &Path) -> PathBuf {
    dir.join(CACHE_DIR).join("index.bin")
}

fn median_range(mut values: Vec<u16>) -> Option<[f32; 3]> {
    if values.is_empty() {
        return None;
    }
    values.sort_unstable();
    let m = |v: u16| v as f32 / 1000.0;
    Some([
        m(values[0]),
        m(values[values.len() / 2]),
        m(values[values.len() - 1]),
    ])
}

/// Depths in millimetres of the pixels that are both valid and on a person, from a sample's
/// depth and mask PNGs; the error names the shard and member that does not decode.
fn person_depths(s: &Scanned) -> Result<Vec<u16>> {
    let (path, key) = (s.path, &s.members.key);
    let d = decode_depth_png(s.member(s.members.depth_png))
        .with_context(|| format!("{}: member {key}.depth.png", path.display()))?;
    let m = decode_mask_png(s.member(s.members.mask_png))
        .with_context(|| format!("{}: member {key}.mask.png", path.display()))?;
    ensure!(
        (d.width, d.height) == (m.width, m.height),
        "{}: sample {key}: depth is {}×{} but mask is {}×{}",
        path.display(),
        d.width,
        d.height,
        m.width,
        m.height
    );
    Ok(d.data
        .iter()
        .zip(&m.data)
        .filter(|(&z, &id)| z != 0 && id != 0)
        .map(|(&z, _)| z)
        .collect())
}

/// One sample's compact entry and the body poses of its people (for the clip statistics), from
/// its labels and its decoded depth and mask (broken when those do not decode).
fn read_sample(s: Scanned) -> Result<(Raw, Vec<BodyPose>)> {
    let (depth, mask) = (s.members.depth_png, s.members.mask_png);
    let (person_depth, broken) = match person_depths(&s) {
        Ok(d) => (d, None),
        Err(e) => (Vec::new(), Some(format!("{e:#}"))),
    };
    let meta = &s.meta;
    let raw = Raw {
        entry: Entry {
            key: meta.key.clone(),
            shard: s.shard as u32,
            json: s.members.json,
            depth,
            mask,
            parts: s.members.parts_png,
            width: meta.intrinsics.width,
            height: meta.intrinsics.height,
            fold: None,
            people: meta.people.iter().map(|p| person_entry(meta, p)).collect(),
            camera_height: meta.camera_position[1],
            depth_m: median_range(person_depth),
            broken: broken.is_some(),
        },
        fold: meta.fold.map(|f| f.to_string()),
        names: meta
            .people
            .iter()
            .map(|p| (p.character.clone(), p.clip.clone()))
            .collect(),
        broken,
    };
    let poses = meta.people.iter().map(BodyPose::of).collect();
    Ok((raw, poses))
}

/// Unit vectors (lateral = towards the person's left, forward) of the body on the floor plane
/// from its hips; `None` when the hips coincide horizontally.
fn body_frame(meta: &dihgen_types::sample::Person) -> Option<([f64; 3], [f64; 3], [f64; 3])> {
    let l = meta.keypoints.get(3)?.world;
    let r = meta.keypoints.get(9)?.world;
    let mid = [
        (l[0] + r[0]) as f64 / 2.0,
        (l[1] + r[1]) as f64 / 2.0,
        (l[2] + r[2]) as f64 / 2.0,
    ];
    let (lx, lz) = ((l[0] - r[0]) as f64, (l[2] - r[2]) as f64);
    let n = lx.hypot(lz);
    if n < 1e-6 {
        return None;
    }
    let lateral = [lx / n, 0.0, lz / n];
    let forward = [-lz / n, 0.0, lx / n];
    Some((mid, lateral, forward))
}

/// A person's entry, with character and clip ids left 0 (set when the tables are known).
fn person_entry(meta: &SampleMeta, p: &dihgen_types::sample::Person) -> PersonEntry {
    let vis: String = p
        .keypoints
        .iter()
        .map(|k| char::from(b'0' + k.visibility.min(2)))
        .collect();
    let (mut distance, mut azimuth) = (f32::NAN, f32::NAN);
    if let (Some(l), Some(r)) = (p.keypoints.get(3), p.keypoints.get(9)) {
        let c: Vec<f32> = (0..3).map(|i| (l.camera[i] + r.camera[i]) / 2.0).collect();
        distance = (c[0] * c[0] + c[1] * c[1] + c[2] * c[2]).sqrt();
    }
    if let Some((mid, lateral, forward)) = body_frame(p) {
        let cam = meta.camera_position;
        let to = [cam[0] as f64 - mid[0], cam[2] as f64 - mid[2]];
        let x = to[0] * lateral[0] + to[1] * lateral[2];
        let z = to[0] * forward[0] + to[1] * forward[2];
        azimuth = x.atan2(z).to_degrees() as f32;
        if azimuth <= -180.0 {
            azimuth += 360.0;
        }
    }
    PersonEntry {
        character: 0,
        clip: 0,
        frame: p.frame,
        vis,
        height_px: p.bbox_mask[3],
        distance,
        azimuth,
    }
}

/// A person's frame number and keypoints relative to the mid hip, in the body's frame (lateral,
/// up, forward; `None` when the hips coincide horizontally).
struct BodyPose {
    frame: u32,
    keypoints: Option<Vec<[f64; 3]>>,
}

impl BodyPose {
    fn of(p: &dihgen_types::sample::Person) -> Self {
        let keypoints = body_frame(p).map(|(mid, lateral, forward)| {
            p.keypoints
                .iter()
                .take(KEYPOINTS.len())
                .map(|kp| {
                    let d = [
                        kp.world[0] as f64 - mid[0],
                        kp.world[1] as f64 - mid[1],
                        kp.world[2] as f64 - mid[2],
                    ];
                    [
                        d[0] * lateral[0] + d[2] * lateral[2],
                        d[1],
                        d[0] * forward[0] + d[2] * forward[2],
                    ]
                })
                .collect()
        });
        Self {
            frame: p.frame,
            keypoints,
        }
    }
}

/// Accumulates body-frame, root-relative poses per clip.
#[derive(Default, Clone)]
struct PoseAcc {
    n: u64,
    sum: Vec<f64>,
    sumsq: f64,
    frames: BTreeSet<u32>,
}

impl PoseAcc {
    fn add(&mut self, p: &BodyPose) {
        self.frames.insert(p.frame);
        let Some(keypoints) = &p.keypoints else {
            return;
        };
        if self.sum.is_empty() {
            self.sum = vec![0.0; 3 * KEYPOINTS.len()];
        }
        for (k, v) in keypoints.iter().enumerate() {
            for (a, x) in v.iter().enumerate() {
                self.sum[3 * k + a] += x;
                self.sumsq += x * x;
            }
        }
        self.n += 1;
    }

    fn stats(&self) -> ClipStats {
        let spread_m = if self.n == 0 {
            0.0
        } else {
            let n = self.n as f64;
            let mean_sq: f64 = self.sum.iter().map(|s| (s / n) * (s / n)).sum();
            ((self.sumsq / n - mean_sq).max(0.0) / KEYPOINTS.len() as f64).sqrt()
        };
        ClipStats {
            people: self.n,
            distinct_frames: self.frames.len() as u64,
            spread_m,
        }
    }
}

impl Index {
    /// Builds the index of an opened dataset by reading every shard once.
    pub fn build(dataset: &Dataset) -> Result<Index> {
        Ok(Index::build_reporting(dataset)?.0)
    }

    /// As [`build`](Self::build), with why each broken sample is broken, in dataset order.
    fn build_reporting(dataset: &Dataset) -> Result<(Index, Vec<String>)> {
        let dir = dataset.dir();
        let shards: Vec<String> = dataset.shards().iter().map(|s| s.file.clone()).collect();
        let scanned = SampleIndex::build(dataset, |s| read_sample(s).map(Some))?;
        let (mut folds, mut characters, mut clips) =
            (Table::default(), Table::default(), Table::default());
        let mut poses: BTreeMap<String, PoseAcc> = BTreeMap::new();
        for sample in scanned.samples() {
            let (r, bodies) = &sample.value;
            if let Some(f) = &r.fold {
                folds.0.insert(f.clone());
            }
            for ((c, k), body) in r.names.iter().zip(bodies) {
                characters.0.insert(c.clone());
                clips.0.insert(k.clone());
                poses.entry(k.clone()).or_default().add(body);
            }
        }
        let (folds, fold_ids) = folds.ids();
        let (characters, character_ids) = characters.ids();
        let (clips, clip_ids) = clips.ids();
        let acc: Vec<PoseAcc> = clips
            .iter()
            .map(|c| poses.remove(c).unwrap_or_default())
            .collect();
        let mut entries = Vec::with_capacity(scanned.len());
        let mut broken = Vec::new();
        for sample in scanned.samples() {
            let r = &sample.value.0;
            broken.extend(r.broken.clone());
            let mut e = r.entry.clone();
            e.fold = r.fold.as_ref().map(|f| fold_ids[f]);
            for (p, (c, k)) in e.people.iter_mut().zip(&r.names) {
                p.character = character_ids[c];
                p.clip = clip_ids[k];
            }
            entries.push(e);
        }
        let index = Index {
            schema: INDEX_SCHEMA,
            manifest_sha256: manifest_hash(dir)?,
            name: dataset.manifest().name.clone(),
            shards,
            folds,
            characters,
            clips,
            clip_stats: acc.iter().map(PoseAcc::stats).collect(),
            entries,
        };
        Ok((index, broken))
    }

    /// Number of broken samples (see [`Entry::broken`]).
    pub fn broken(&self) -> usize {
        self.entries.iter().filter(|e| e.broken).count()
    }

    /// Loads the cached index of `dir` when it matches the manifest, else builds and caches it
    /// (written under a temporary name and renamed). Returns the index and whether it was built.
    pub fn open(dir: &Path) -> Result<(Index, bool)> {
        let dataset = Dataset::open(dir)?;
        let hash = manifest_hash(dir)?;
        let path = cache_path(dir);
        if let Ok(bytes) = fs::read(&path) {
            if let Ok(index) = Index::decode(&bytes) {
                if index.schema == INDEX_SCHEMA && index.manifest_sha256 == hash {
                    index
                        .check()
                        .with_context(|| format!("{}: inconsistent index", path.display()))?;
                    return Ok((index, false));
                }
            }
        }
        eprintln!(
            "indexing {} samples of {} (once; cached in {})",
            dataset.len(),
            dir.display(),
            path.display()
        );
        let (index, broken) = Index::build_reporting(&dataset)?;
        const SHOWN: usize = 5;
        for why in broken.iter().take(SHOWN) {
            eprintln!("warning: indexed as broken: {why}");
        }
        if broken.len() > SHOWN {
            eprintln!(
                "warning: {} more samples indexed as broken",
                broken.len() - SHOWN
            );
        }
        if let Err(e) = index.save(&path) {
            // A read-only dataset still opens; it is just indexed again next time.
            eprintln!("warning: could not cache the index: {e:#}");
        }
        Ok((index, true))
    }

    /// Writes the index to `path` atomically (creating its folder).
    pub fn save(&self, path: &Path) -> Result<()> {
        if let Some(parent) = path.parent() {
            fs::create_dir_all(parent).with_context(|| format!("creating {}", parent.display()))?;
        }
        write_atomic(path, &self.encode()?).with_context(|| format!("writing {}", path.display()))
    }

    /// Reads an index file written by [`save`](Self::save) and checks its references.
    pub fn load(path: &Path) -> Result<Index> {
        let bytes = fs::read(path).with_context(|| format!("reading {}", path.display()))?;
        let index = Index::decode(&bytes)
            .with_context(|| format!("{}: invalid index file", path.display()))?;
        ensure!(
            index.schema == INDEX_SCHEMA,
            "{}: index schema {} (expected {INDEX_SCHEMA})",
            path.display(),
            index.schema
        );
        index
            .check()
            .with_context(|| format!("{}: inconsistent index", path.display()))?;
        Ok(index)
    }

    /// Checks that every id in the entries refers to an existing table row.
    pub fn check(&self) -> Result<()> {
        ensure!(
            self.clip_stats.len() == self.clips.len(),
            "{} clip stats for {} clips",
            self.clip_stats.len(),
            self.clips.len()
        );
        for e in &self.entries {
            ensure!(
                (e.shard as usize) < self.shards.len(),
                "sample {}: shard {} of {}",
                e.key,
                e.shard,
                self.shards.len()
            );
            if let Some(f) = e.fold {
                ensure!(
                    (f as usize) < self.folds.len(),
                    "sample {}: fold {f}",
                    e.key
                );
            }
            for p in &e.people {
                if p.character as usize >= self.characters.len()
                    || p.clip as usize >= self.clips.len()
                    || p.vis.len() != KEYPOINTS.len()
                {
                    bail!("sample {}: bad person record", e.key);
                }
            }
        }
        Ok(())
    }

    /// The cache file bytes: magic, header JSON (everything but the entries), then per entry:
    /// key (u16 length + bytes), shard u32, json/depth/mask/parts spans 8×u64 (parts 0, 0
    /// without a part map), width u32, height u32, fold i32 (−1: none), camera height f32, flags
    /// u8 (bit 0: has depth figures, bit 1: broken, bit 2: has a part map) + 3×f32 depth
    /// figures, people u16, and per person
    /// character u32, clip u32, frame u32, 17 visibility bytes, height, distance, azimuth f32.
    pub fn encode(&self) -> Result<Vec<u8>> {
        let header = Index {
            entries: Vec::new(),
            ..self.clone_header()
        };
        let head = serde_json::to_vec(&header)?;
        let mut out = Vec::with_capacity(head.len() + self.entries.len() * 140);
        out.extend_from_slice(MAGIC);
        out.extend_from_slice(&(head.len() as u32).to_le_bytes());
        out.extend_from_slice(&head);
        out.extend_from_slice(&(self.entries.len() as u64).to_le_bytes());
        let u32s = |out: &mut Vec<u8>, v: u32| out.extend_from_slice(&v.to_le_bytes());
        let f32s = |out: &mut Vec<u8>, v: f32| out.extend_from_slice(&v.to_le_bytes());
        for e in &self.entries {
            ensure!(
                e.key.len() <= u16::MAX as usize,
                "sample key {} is too long",
                e.key
            );
            ensure!(
                e.people.len() <= u16::MAX as usize,
                "sample {}: too many people",
                e.key
            );
            out.extend_from_slice(&(e.key.len() as u16).to_le_bytes());
            out.extend_from_slice(e.key.as_bytes());
            u32s(&mut out, e.shard);
            for span in [e.json, e.depth, e.mask, e.parts.unwrap_or([0, 0])] {
                for v in span {
                    out.extend_from_slice(&v.to_le_bytes());
                }
            }
            u32s(&mut out, e.width);
            u32s(&mut out, e.height);
            out.extend_from_slice(&e.fold.map_or(-1i32, |f| f as i32).to_le_bytes());
            f32s(&mut out, e.camera_height);
            let flags = if e.depth_m.is_some() { FLAG_DEPTH } else { 0 }
                | if e.broken { FLAG_BROKEN } else { 0 }
                | if e.parts.is_some() { FLAG_PARTS } else { 0 };
            out.push(flags);
            for v in e.depth_m.unwrap_or([0.0; 3]) {
                f32s(&mut out, v);
            }
            out.extend_from_slice(&(e.people.len() as u16).to_le_bytes());
            for p in &e.people {
                ensure!(
                    p.vis.len() == KEYPOINTS.len(),
                    "sample {}: bad visibility",
                    e.key
                );
                u32s(&mut out, p.character);
                u32s(&mut out, p.clip);
                u32s(&mut out, p.frame);
                out.extend_from_slice(p.vis.as_bytes());
                f32s(&mut out, p.height_px);
                f32s(&mut out, p.distance);
                f32s(&mut out, p.azimuth);
            }
        }
        Ok(out)
    }

    fn clone_header(&self) -> Index {
        Index {
            schema: self.schema,
            manifest_sha256: self.manifest_sha256.clone(),
            name: self.name.clone(),
            shards: self.shards.clone(),
            folds: self.folds.clone(),
            characters: self.characters.clone(),
            clips: self.clips.clone(),
            clip_stats: self.clip_stats.clone(),
            entries: Vec::new(),
        }
    }

    /// Parses bytes written by [`encode`](Self::encode); errors name the byte offset.
    pub fn decode(bytes: &[u8]) -> Result<Index> {
        let mut r = Reader { b: bytes, at: 0 };
        ensure!(
            r.take(MAGIC.len())? == MAGIC,
            "not a dihgen view index (bad magic)"
        );
        let n = r.u32()? as usize;
        let mut index: Index =
            serde_json::from_slice(r.take(n)?).context("invalid index header JSON")?;
        let count = r.u64()?;
        ensure!(
            count <= (bytes.len() / 76) as u64,
            "entry count {count} does not fit the file size {}",
            bytes.len()
        );
        let mut entries = Vec::with_capacity(count as usize);
        for _ in 0..count {
            let klen = r.u16()? as usize;
            let key = std::str::from_utf8(r.take(klen)?)
                .map_err(|_| anyhow!("sample key at byte {} is not UTF-8", r.at))?
                .to_string();
            let shard = r.u32()?;
            let mut spans = [[0u64; 2]; 4];
            for s in &mut spans {
                *s = [r.u64()?, r.u64()?];
            }
            let (width, height) = (r.u32()?, r.u32()?);
            let fold = r.u32()? as i32;
            let camera_height = r.f32()?;
            let flags = r.take(1)?[0];
            ensure!(
                flags & !(FLAG_DEPTH | FLAG_BROKEN | FLAG_PARTS) == 0,
                "sample {key}: unknown entry flags {flags:#04x} at byte {}",
                r.at - 1
            );
            let d = [r.f32()?, r.f32()?, r.f32()?];
            let np = r.u16()? as usize;
            let mut people = Vec::with_capacity(np);
            for _ in 0..np {
                let (character, clip, frame) = (r.u32()?, r.u32()?, r.u32()?);
                let vis = std::str::from_utf8(r.take(KEYPOINTS.len())?)
                    .map_err(|_| anyhow!("visibility at byte {} is not text", r.at))?
                    .to_string();
                people.push(PersonEntry {
                    character,
                    clip,
                    frame,
                    vis,
                    height_px: r.f32()?,
                    distance: r.f32()?,
                    azimuth: r.f32()?,
                });
            }
            entries.push(Entry {
                key,
                shard,
                json: spans[0],
                depth: spans[1],
                mask: spans[2],
                parts: (flags & FLAG_PARTS != 0).then_some(spans[3]),
                width,
                height,
                fold: (fold >= 0).then_some(fold as u32),
                people,
                camera_height,
                depth_m: (flags & FLAG_DEPTH != 0).then_some(d),
                broken: flags & FLAG_BROKEN != 0,
            });
        }
        ensure!(
            r.at == bytes.len(),
            "{} trailing bytes after the entries",
            bytes.len() - r.at
        );
        index.entries = entries;
        Ok(index)
    }

    /// Id (position) of the sample with `key`.
    pub fn find(&self, key: &str) -> Option<usize> {
        self.entries.iter().position(|e| e.key == key)
    }

    /// A synthetic index of `n` samples with varied figures, for benchmarks.
    pub fn synthetic(n: usize) -> Index {
        let mut rng = dihgen_types::rng::Rng::new(7);
        let characters: Vec<String> = (0..40).map(|i| format!("char{i:03}")).collect();
        let clips: Vec<String> = (0..60).map(|i| format!("clip{i:02}")).collect();
        let per_shard = 1000;
        let entries = (0..n)
            .map(|i| {
                let people = (0..1 + (i % 3))
                    .map(|_| PersonEntry {
                        character: rng.below(characters.len() as u64) as u32,
                        clip: rng.below(clips.len() as u64) as u32,
                        frame: rng.below(2000) as u32,
                        vis: (0..17)
                            .map(|_| char::from(b'0' + rng.below(3) as u8))
                            .collect(),
                        height_px: 40.0 + 300.0 * rng.f64() as f32,
                        distance: 1.0 + 7.0 * rng.f64() as f32,
                        azimuth: -180.0 + 360.0 * rng.f64() as f32,
                    })
                    .collect();
                let o = (i % per_shard) as u64 * 60_000;
                Entry {
                    key: format!("s{i:09}"),
                    shard: (i / per_shard) as u32,
                    json: [o, 4000],
                    depth: [o + 4608, 40_000],
                    mask: [o + 45_056, 4000],
                    parts: Some([o + 49_664, 4000]),
                    width: 512,
                    height: 424,
                    fold: Some((i % 3) as u32),
                    people,
                    camera_height: 0.5 + 1.5 * rng.f64() as f32,
                    depth_m: Some([2.0, 3.0, 4.0]),
                    broken: false,
                }
            })
            .collect();
        Index {
            schema: INDEX_SCHEMA,
            manifest_sha256: "0".repeat(64),
            name: "synthetic".into(),
            shards: (0..n.div_ceil(per_shard))
                .map(|i| dihgen_format::shard::shard_file_name("synthetic", i as u64))
                .collect(),
            folds: vec!["test".into(), "train".into(), "val".into()],
            characters,
            clip_stats: vec![ClipStats::default(); clips.len()],
            clips,
            entries,
        }
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use dihgen_format::manifest::{write_manifest, Manifest};
    use dihgen_format::shard::{SampleRecord, ShardCounts, ShardWriter};
    use dihgen_types::camera::Intrinsics;
    use dihgen_types::sample::{Keypoint, Person};

    /// A person standing at the origin facing +z (left hip at +x), 17 keypoints with the given
    /// visibilities, mask box `h` pixels tall.
    pub(crate) fn person(
        mask_id: u8,
        character: &str,
        clip: &str,
        vis: [u8; 17],
        h: f32,
    ) -> Person {
        let keypoints = KEYPOINTS
            .iter()
            .enumerate()
            .map(|(k, name)| {
                let x = match k {
                    3 => 0.1,
                    9 => -0.1,
                    _ => 0.01 * k as f32,
                };
                Keypoint {
                    name: name.to_string(),
                    world: [x, 1.0 + 0.02 * k as f32, 0.0],
                    camera: [x, 0.0, 3.0],
                    pixel: [10.0 + k as f32, 5.0 + k as f32],
                    visibility: vis[k],
                }
            })
            .collect();
        Person {
            mask_id,
            character: character.into(),
            character_params: None,
            clip: clip.into(),
            frame: 7,
            keypoints,
            bbox_keypoints: [10.0, 5.0, 16.0, 16.0],
            bbox_mask: [8.0, 4.0, 20.0, h],
            mask_area: 10,
            mirrored: false,
        }
    }

    pub(crate) fn meta(
        i: u64,
        fold: Option<&str>,
        camera: [f32; 3],
        people: Vec<Person>,
    ) -> SampleMeta {
        SampleMeta {
            schema: dihgen_types::sample::SCHEMA,
            key: format!("s{i:09}"),
            index: i,
            seed: 1,
            intrinsics: Intrinsics {
                width: 8,
                height: 6,
                fx: 5.0,
                fy: 5.0,
                cx: 3.5,
                cy: 2.5,
            },
            world_to_camera: [
                [1.0, 0.0, 0.0, 0.0],
                [0.0, 1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0, 0.0],
                [0.0, 0.0, 0.0, 1.0],
            ],
            camera_position: camera,
            people,
            props: Vec::new(),
            fold: fold.map(|f| f.parse().unwrap()),
            background: None,
        }
    }

    /// Part ids of the first four pixels of sample 0 of [`tiny_dataset`] (its person's mask
    /// pixels; the last one has no part).
    pub(crate) const TINY_PARTS: [u8; 4] = [1, 3, 4, 0];

    /// Writes a 3-sample dataset in two shards: camera in front, on the left, and behind.
    /// Sample 0 has a part map ([`TINY_PARTS`]), sample 1 is of schema 1 (none), sample 2 of
    /// schema 2 without one (as rendered with `--no-parts`).
    pub(crate) fn tiny_dataset(dir: &Path) {
        let all = [2u8; 17];
        let mut half = [2u8; 17];
        half[..8].copy_from_slice(&[1; 8]);
        half[16] = 0;
        let samples = [
            meta(
                0,
                Some("train"),
                [0.0, 1.5, 3.0],
                vec![person(1, "bob", "walk", all, 100.0)],
            ),
            SampleMeta {
                schema: 1,
                ..meta(
                    1,
                    Some("test"),
                    [3.0, 0.8, 0.0],
                    vec![
                        person(1, "amy", "walk", half, 50.0),
                        person(2, "bob", "turn", all, 80.0),
                    ],
                )
            },
            meta(2, None, [0.0, 1.0, -3.0], vec![]),
        ];
        let mut infos = Vec::new();
        for (s, chunk) in samples.chunks(2).enumerate() {
            let mut w = ShardWriter::create(dir, "tiny", s as u64).unwrap();
            for m in chunk {
                let mut depth = vec![0u16; 48];
                let mut mask = vec![0u8; 48];
                for (p, person) in m.people.iter().enumerate() {
                    for px in 0..4 {
                        mask[p * 8 + px] = person.mask_id;
                        depth[p * 8 + px] = 2000 + 500 * px as u16;
                    }
                }
                depth[47] = 9000;
                let parts = (m.index == 0).then(|| {
                    let mut parts = vec![0u8; 48];
                    parts[..4].copy_from_slice(&TINY_PARTS);
                    parts
                });
                w.add(&SampleRecord {
                    key: m.key.clone(),
                    meta: m.clone(),
                    depth_mm: depth,
                    mask,
                    parts,
                    depth_exr: None,
                })
                .unwrap();
            }
            infos.push(w.finish(&ShardCounts::default()).unwrap());
        }
        let manifest = Manifest::collect(dir, "tiny", serde_json::json!({}), 1, 2, 2).unwrap();
        assert_eq!(manifest.shards, infos);
        write_manifest(dir, &manifest).unwrap();
    }

    #[test]
    fn index_records_figures_and_member_ranges() {
        let dir = tempfile::tempdir().unwrap();
        tiny_dataset(dir.path());
        let index = Index::build(&Dataset::open(dir.path()).unwrap()).unwrap();
        assert_eq!(index.entries.len(), 3);
        assert_eq!(index.folds, ["test", "train"]);
        assert_eq!(index.characters, ["amy", "bob"]);
        assert_eq!(index.clips, ["turn", "walk"]);
        let [a, b, c] = &index.entries[..] else {
            panic!()
        };
        assert_eq!(
            (a.key.as_str(), a.shard, b.shard, c.shard),
            ("s000000000", 0, 0, 1)
        );
        assert_eq!((a.fold, b.fold, c.fold), (Some(1), Some(0), None));
        assert_eq!(a.visible_fraction(), 1.0);
        assert!((b.visible_fraction() - 25.0 / 34.0).abs() < 1e-6);
        assert_eq!(c.visible_fraction(), 0.0);
        assert_eq!(b.people[0].vis, "11111111222222220");
        assert_eq!(b.people[0].character, 0);
        assert_eq!(b.people[1].clip, 0);
        assert_eq!(a.people[0].height_px, 100.0);
        assert!((a.people[0].distance - 3.0).abs() < 1e-6);
        // Camera in front, on the person's left (+x), behind.
        assert!(a.people[0].azimuth.abs() < 1e-3, "{}", a.people[0].azimuth);
        assert!((b.people[0].azimuth - 90.0).abs() < 1e-3);
        assert_eq!(a.camera_height, 1.5);
        assert_eq!((b.parts, c.parts), (None, None));
        let png = crate::read_span(&dir.path().join(&index.shards[0]), a.parts.unwrap()).unwrap();
        assert_eq!(&decode_mask_png(&png).unwrap().data[..5], &[1, 3, 4, 0, 0]);
        assert_eq!(a.depth_m, Some([2.0, 3.0, 3.5]));
        assert_eq!(c.depth_m, None);
        let walk = &index.clip_stats[1];
        assert_eq!((walk.people, walk.distinct_frames), (2, 1));
        assert!(
            walk.spread_m.abs() < 1e-6,
            "identical poses: {}",
            walk.spread_m
        );
        // The recorded byte ranges hold the members.
        let bytes = crate::read_span(&dir.path().join(&index.shards[1]), c.json).unwrap();
        let back: SampleMeta = serde_json::from_slice(&bytes).unwrap();
        assert_eq!(back.key, "s000000002");
        let png = crate::read_span(&dir.path().join(&index.shards[0]), b.mask).unwrap();
        let mask = decode_mask_png(&png).unwrap();
        assert_eq!(&mask.data[..10], &[1, 1, 1, 1, 0, 0, 0, 0, 2, 2]);
        index.check().unwrap();
    }

    #[test]
    fn index_cache_is_reused_and_rebuilt_when_the_dataset_changes() {
        let dir = tempfile::tempdir().unwrap();
        tiny_dataset(dir.path());
        let (first, built) = Index::open(dir.path()).unwrap();
        assert!(built);
        assert!(cache_path(dir.path()).is_file());
        let (again, built) = Index::open(dir.path()).unwrap();
        assert!(!built);
        assert_eq!(again, first);
        // A changed manifest (here: the same content re-serialized compactly) rebuilds.
        let m = Manifest::read(dir.path()).unwrap();
        fs::write(
            dir.path().join(MANIFEST_FILE),
            serde_json::to_vec(&m).unwrap(),
        )
        .unwrap();
        let (rebuilt, built) = Index::open(dir.path()).unwrap();
        assert!(built);
        assert_ne!(rebuilt.manifest_sha256, first.manifest_sha256);
        // A corrupt cache is rebuilt too.
        fs::write(cache_path(dir.path()), b"DIHVIDX1garbage").unwrap();
        assert!(Index::open(dir.path()).unwrap().1);
        // An index whose ids point nowhere is refused on load.
        let mut bad = rebuilt.clone();
        bad.entries[0].people[0].character = 9;
        bad.save(&dir.path().join("bad.bin")).unwrap();
        let err = Index::load(&dir.path().join("bad.bin")).unwrap_err();
        assert!(format!("{err:#}").contains("bad person record"), "{err:#}");
        // A truncated file is refused with the place it ends.
        let bytes = rebuilt.encode().unwrap();
        let err = Index::decode(&bytes[..bytes.len() - 3]).unwrap_err();
        assert!(format!("{err:#}").contains("truncated at byte"), "{err:#}");
    }

    /// Overwrites the IHDR chunk of sample `id`'s depth (or mask) PNG with garbage, in place, so
    /// that the shard keeps its size and tar structure but the PNG no longer decodes.
    pub(crate) fn corrupt_png(dir: &Path, id: usize, depth: bool) {
        let index = Index::build(&Dataset::open(dir).unwrap()).unwrap();
        let e = &index.entries[id];
        let span = if depth { e.depth } else { e.mask };
        let path = dir.join(&index.shards[e.shard as usize]);
        let mut bytes = fs::read(&path).unwrap();
        let at = span[0] as usize + 8;
        bytes[at..at + 25].fill(0xab);
        fs::write(&path, bytes).unwrap();
    }

    #[test]
    fn a_sample_whose_png_does_not_decode_is_indexed_as_broken() {
        let dir = tempfile::tempdir().unwrap();
        tiny_dataset(dir.path());
        let healthy = Index::build(&Dataset::open(dir.path()).unwrap()).unwrap();
        corrupt_png(dir.path(), 1, true);
        corrupt_png(dir.path(), 2, false);
        let (index, built) = Index::open(dir.path()).unwrap();
        assert!(built);
        assert_eq!(index.broken(), 2);
        let [a, b, c] = &index.entries[..] else {
            panic!()
        };
        assert_eq!(a, &healthy.entries[0]);
        assert!(!a.broken && b.broken && c.broken);
        // Labels are kept, depth figures are not.
        assert_eq!((b.depth_m, c.depth_m), (None, None));
        assert_eq!(b.people, healthy.entries[1].people);
        assert_eq!(
            (b.key.as_str(), b.width, b.depth),
            ("s000000001", 8, healthy.entries[1].depth)
        );
        assert_eq!(index.characters, healthy.characters);
        assert_eq!(index.clip_stats, healthy.clip_stats);
        // The broken flags survive the cache.
        let (again, built) = Index::open(dir.path()).unwrap();
        assert!(!built);
        assert_eq!(again, index);
        // A cache of the previous schema is rebuilt.
        let mut old = index.clone();
        old.schema = 1;
        fs::write(cache_path(dir.path()), old.encode().unwrap()).unwrap();
        assert!(Index::open(dir.path()).unwrap().1);
        // Unknown flag bits are refused with the sample and the byte.
        let mut bytes = index.encode().unwrap();
        let flags_at = bytes.len() - 2 - 12 - 1;
        assert_eq!(bytes[flags_at], FLAG_BROKEN);
        bytes[flags_at] |= 0x80;
        let err = Index::decode(&bytes).unwrap_err();
        assert!(
            format!("{err:#}").contains("sample s000000002: unknown entry flags 0x82"),
            "{err:#}"
        );
    }

    #[test]
    fn synthetic_index_round_trips() {
        let dir = tempfile::tempdir().unwrap();
        let index = Index::synthetic(2500);
        assert_eq!(index.shards.len(), 3);
        index.save(&cache_path(dir.path())).unwrap();
        assert_eq!(Index::load(&cache_path(dir.path())).unwrap(), index);
        // Saved atomically into the folder it created: nothing but the index is left there.
        let names: Vec<_> = fs::read_dir(dir.path().join(CACHE_DIR))
            .unwrap()
            .map(|e| e.unwrap().file_name())
            .collect();
        assert_eq!(names, ["index.bin"]);
    }
}
