//! WebDataset-style tar shards: the on-disk dataset format.
//!
//! A dataset directory holds the shards `<name>-000000.tar`, `<name>-000001.tar`, ... (6-digit
//! index, a fixed number of samples per shard, the last one may be short), one sidecar
//! `<name>-000000.json` per shard (its [`ShardSidecar`]: file, size, SHA-256 and render counts),
//! and `manifest.json` (a [`crate::manifest::Manifest`] built from the sidecars).
//!
//! Each sample in a shard is a run of consecutive tar members sharing the key (no dots):
//! 1. `<key>.depth.png`: 16-bit grayscale depth in millimeters, 0 = no data (Kinect convention);
//! 2. `<key>.mask.png`: 8-bit gray, 0 = background, k = person k (`Person::mask_id`);
//! 3. `<key>.parts.png` (schema 2, unless rendered with `--no-parts`): 8-bit gray body-part id
//!    of every pixel (`dihgen_types::part::Part`, 0 = none); the mask says whose part it is;
//! 4. `<key>.json`: the [`SampleMeta`], compact serde_json (no whitespace, no trailing newline);
//! 5. optionally `<key>.depth.exr`: single channel `Z`, float32 meters, 0 = no data.
//!
//! Tar headers are deterministic (ustar, mtime 0, uid/gid 0, mode 0644, no user or group
//! names), so the same samples always give byte-identical shards. A shard is written by the one
//! process that claims it (`<name>-000000.claim`, see [`Takeover`]) into a temporary file of that
//! process, fsynced and renamed, then its sidecar is written atomically; so an interrupted run
//! never leaves a partial file under a final name, and two writers never mix their bytes.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::{self, File};
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, ensure, Context, Result};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use dihgen_types::label::KEYPOINTS;
use dihgen_types::part::MAX_PART_ID;
use dihgen_types::sample::{SampleMeta, PROP_MASK_ID, SCHEMA};

use crate::atomic::{sync_dir, write_atomic};
use crate::codec::{
    check_len, depth_image_m_to_mm, encode_depth_exr, encode_depth_mm_png, encode_mask_png,
};
use crate::index::{
    decode_sample, scan_shard, SampleMembers, DEPTH_EXR, DEPTH_PNG, MASK_PNG, META_JSON, PARTS_PNG,
};
use crate::manifest::MANIFEST_SCHEMA;

/// Longest allowed sample key (keeps every member name within the 100-byte ustar name field).
const MAX_KEY_LEN: usize = 80;

/// File name of shard `index` of dataset `name`: `<name>-000042.tar`.
pub fn shard_file_name(name: &str, index: u64) -> String {
    format!("{name}-{index:06}.tar")
}

/// File name of the sidecar of shard `index` of dataset `name`: `<name>-000042.json`.
pub(crate) fn sidecar_file_name(name: &str, index: u64) -> String {
    format!("{name}-{index:06}.json")
}

/// One sample of a shard: labels plus decoded images (size from `meta.intrinsics`).
#[derive(Debug, Clone, PartialEq)]
pub struct SampleRecord {
    /// Sample key (no dots); equals `meta.key`.
    pub key: String,
    pub meta: SampleMeta,
    /// Depth in millimeters, row-major, 0 = no data.
    pub depth_mm: Vec<u16>,
    /// Person mask, row-major: 0 background, k = person k.
    pub mask: Vec<u8>,
    /// Body-part map, row-major (`dihgen_types::part` ids, 0 = none), written as
    /// `<key>.parts.png`; `None` for schema-1 samples and runs without part maps.
    pub parts: Option<Vec<u8>>,
    /// Optional float32 depth in meters (0 = no data), written as `<key>.depth.exr`.
    pub depth_exr: Option<Vec<f32>>,
}

/// A sample encoded into its tar member payloads, ready for [`ShardWriter::add_encoded`].
///
/// Encoding is the expensive part of writing; renderer workers can call
/// [`SampleRecord::encode`] in parallel and hand the results to a single writer.
#[derive(Debug, Clone, PartialEq)]
pub struct EncodedSample {
    pub key: String,
    pub depth_png: Vec<u8>,
    pub mask_png: Vec<u8>,
    pub parts_png: Option<Vec<u8>>,
    pub json: Vec<u8>,
    pub depth_exr: Option<Vec<u8>>,
}

impl EncodedSample {
    /// Tar members in writing order: (member name, payload).
    fn members(&self) -> Vec<(String, &[u8])> {
        let mut out = vec![
            (
                format!("{}.{DEPTH_PNG}", self.key),
                self.depth_png.as_slice(),
            ),
            (format!("{}.{MASK_PNG}", self.key), self.mask_png.as_slice()),
        ];
        if let Some(parts) = &self.parts_png {
            out.push((format!("{}.{PARTS_PNG}", self.key), parts.as_slice()));
        }
        out.push((format!("{}.{META_JSON}", self.key), self.json.as_slice()));
        if let Some(exr) = &self.depth_exr {
            out.push((format!("{}.{DEPTH_EXR}", self.key), exr.as_slice()));
        }
        out
    }
}

/// Checks that `key` can be a sample key: non-empty ASCII alphanumerics, `_` or `-`, no dots.
pub(crate) fn validate_key(key: &str) -> Result<()> {
    ensure!(!key.is_empty(), "sample key is empty");
    ensure!(
        key.len() <= MAX_KEY_LEN,
        "sample key {key:?} is longer than {MAX_KEY_LEN} bytes"
    );
    ensure!(
        key.bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-'),
        "sample key {key:?} may only contain ASCII letters, digits, '_' and '-' (no dots)"
    );
    Ok(())
}

fn finite(values: &[f32]) -> bool {
    values.iter().all(|v| v.is_finite())
}

/// Checks a sample's labels for what the JSON and the readers rely on: 17 keypoints named as in
/// `label::KEYPOINTS`, visibility 0..=2, finite numbers (serde_json would write NaN as null),
/// distinct non-zero mask ids.
pub fn validate_meta(meta: &SampleMeta) -> Result<()> {
    validate_key(&meta.key)?;
    let k = &meta.key;
    ensure!(
        (1..=SCHEMA).contains(&meta.schema),
        "sample {k}: sample schema {} is not supported (this dihgen reads schemas 1 to {SCHEMA}); \
         update dihgen",
        meta.schema
    );
    let i = &meta.intrinsics;
    ensure!(
        i.width > 0 && i.height > 0,
        "sample {k}: empty image size {}×{}",
        i.width,
        i.height
    );
    ensure!(
        finite(&[i.fx, i.fy, i.cx, i.cy]),
        "sample {k}: non-finite intrinsics"
    );
    ensure!(
        meta.world_to_camera.iter().all(|r| finite(r)) && finite(&meta.camera_position),
        "sample {k}: non-finite camera pose"
    );
    let mut ids = BTreeSet::new();
    for (p, person) in meta.people.iter().enumerate() {
        ensure!(
            person.mask_id > 0,
            "sample {k}: person {p} has mask_id 0 (0 is background)"
        );
        ensure!(
            ids.insert(person.mask_id),
            "sample {k}: mask_id {} is used twice",
            person.mask_id
        );
        ensure!(
            person.keypoints.len() == KEYPOINTS.len(),
            "sample {k}: person {p} has {} keypoints, expected {}",
            person.keypoints.len(),
            KEYPOINTS.len()
        );
        ensure!(
            finite(&person.bbox_keypoints) && finite(&person.bbox_mask),
            "sample {k}: person {p} has a non-finite bounding box"
        );
        for (j, (kp, name)) in person.keypoints.iter().zip(KEYPOINTS).enumerate() {
            ensure!(
                kp.name == name,
                "sample {k}: person {p} keypoint {j} is named {:?}, expected {name:?}",
                kp.name
            );
            ensure!(
                kp.visibility <= 2,
                "sample {k}: person {p} keypoint {name} has visibility {}, expected 0, 1 or 2",
                kp.visibility
            );
            ensure!(
                finite(&kp.world) && finite(&kp.camera) && finite(&kp.pixel),
                "sample {k}: person {p} keypoint {name} has non-finite coordinates"
            );
        }
    }
    for (i, prop) in meta.props.iter().enumerate() {
        ensure!(
            finite(&prop.size)
                && prop.size.iter().all(|&v| v > 0.0)
                && prop.seat_height.is_finite()
                && prop.seat_height >= 0.0
                && prop.seat_height <= prop.size[1],
            "sample {k}: prop {i} ({}) has size {:?} and seat height {}, expected positive \
             finite sizes and a seat height from 0 to the prop's height",
            prop.kind,
            prop.size,
            prop.seat_height
        );
        ensure!(
            prop.prop_to_camera.iter().all(|r| finite(r)),
            "sample {k}: prop {i} ({}) has a non-finite prop_to_camera",
            prop.kind
        );
        if let Some(id) = prop.supports {
            ensure!(
                ids.contains(&id),
                "sample {k}: prop {i} ({}) supports mask id {id}, which is no person's",
                prop.kind
            );
        }
    }
    Ok(())
}

/// Checks that every value of a sample's mask is 0, the `mask_id` of one of its people, or
/// (in a sample with props) the prop value 255.
pub(crate) fn check_mask_ids(meta: &SampleMeta, mask: &[u8]) -> Result<()> {
    let mut known = [false; 256];
    known[0] = true;
    known[PROP_MASK_ID as usize] = !meta.props.is_empty();
    for p in &meta.people {
        known[p.mask_id as usize] = true;
    }
    if let Some(i) = mask.iter().position(|&m| !known[m as usize]) {
        let w = meta.intrinsics.width.max(1);
        bail!(
            "sample {}: mask value {} at pixel ({}, {}) belongs to no person",
            meta.key,
            mask[i],
            i as u32 % w,
            i as u32 / w
        );
    }
    Ok(())
}

/// Checks a part map against its sample: ids up to [`MAX_PART_ID`], parts only on mask pixels,
/// and a sample schema that has part maps (2 on).
pub(crate) fn check_parts(meta: &SampleMeta, mask: &[u8], parts: &[u8]) -> Result<()> {
    let k = &meta.key;
    ensure!(
        meta.schema >= 2,
        "sample {k}: schema {} has no part maps, but the sample has one",
        meta.schema
    );
    // One branchless pass (vectorised); the slow search for the place only on a problem.
    let bad = parts.iter().zip(mask).fold(false, |bad, (&p, &m)| {
        bad | (p > MAX_PART_ID) | ((p != 0) & (m == 0))
    });
    if !bad {
        return Ok(());
    }
    let w = meta.intrinsics.width.max(1) as usize;
    let at = |i: usize| format!("pixel ({}, {})", i % w, i / w);
    if let Some(i) = parts.iter().position(|&p| p > MAX_PART_ID) {
        bail!(
            "sample {k}: part id {} at {} is not a part (1 to {MAX_PART_ID}, 0 = none)",
            parts[i],
            at(i)
        );
    }
    if let Some(i) = parts.iter().zip(mask).position(|(&p, &m)| p != 0 && m == 0) {
        bail!(
            "sample {k}: part {} at {} lies outside the mask",
            parts[i],
            at(i)
        );
    }
    Ok(())
}

impl SampleRecord {
    /// Builds a record from a rendered float depth image in meters (converted with
    /// [`depth_m_to_mm`]), its mask and part map; `keep_exr` also stores the float depth as
    /// `<key>.depth.exr`.
    pub fn from_render(
        meta: SampleMeta,
        depth_m: &[f32],
        mask: Vec<u8>,
        parts: Option<Vec<u8>>,
        keep_exr: bool,
    ) -> Result<Self> {
        let (w, h) = (meta.intrinsics.width, meta.intrinsics.height);
        check_len(
            &format!("sample {}: depth image", meta.key),
            depth_m.len(),
            w,
            h,
        )?;
        let depth_exr = keep_exr
            .then(|| {
                depth_m
                    .iter()
                    .map(|&d| if d.is_finite() && d > 0.0 { d } else { 0.0 })
            })
            .map(|it| it.collect());
        Ok(Self {
            key: meta.key.clone(),
            depth_mm: depth_image_m_to_mm(depth_m),
            mask,
            parts,
            depth_exr,
            meta,
        })
    }

    /// Image width and height (from the intrinsics).
    pub fn size(&self) -> (u32, u32) {
        (self.meta.intrinsics.width, self.meta.intrinsics.height)
    }

    /// Checks the record's consistency: key, labels, image sizes, and that every mask value is
    /// 0 or the `mask_id` of a person.
    pub fn validate(&self) -> Result<()> {
        validate_meta(&self.meta)?;
        let key = &self.key;
        ensure!(
            *key == self.meta.key,
            "sample {key}: meta.key is {:?}",
            self.meta.key
        );
        let (w, h) = self.size();
        check_len(
            &format!("sample {key}: depth image"),
            self.depth_mm.len(),
            w,
            h,
        )?;
        check_len(&format!("sample {key}: mask"), self.mask.len(), w, h)?;
        if let Some(exr) = &self.depth_exr {
            check_len(&format!("sample {key}: EXR depth"), exr.len(), w, h)?;
        }
        check_mask_ids(&self.meta, &self.mask)?;
        if let Some(parts) = &self.parts {
            check_len(&format!("sample {key}: part map"), parts.len(), w, h)?;
            check_parts(&self.meta, &self.mask, parts)?;
        }
        Ok(())
    }

    /// Validates and encodes the record into its tar member payloads.
    pub fn encode(&self) -> Result<EncodedSample> {
        self.validate()?;
        let (w, h) = self.size();
        let key = &self.key;
        Ok(EncodedSample {
            key: key.clone(),
            depth_png: encode_depth_mm_png(&self.depth_mm, w, h)
                .with_context(|| format!("sample {key}"))?,
            mask_png: encode_mask_png(&self.mask, w, h).with_context(|| format!("sample {key}"))?,
            parts_png: match &self.parts {
                Some(p) => Some(encode_mask_png(p, w, h).with_context(|| format!("sample {key}"))?),
                None => None,
            },
            json: serde_json::to_vec(&self.meta)
                .with_context(|| format!("sample {key}: serializing JSON"))?,
            depth_exr: match &self.depth_exr {
                Some(d) => {
                    Some(encode_depth_exr(d, w, h).with_context(|| format!("sample {key}"))?)
                }
                None => None,
            },
        })
    }
}

/// A finished shard: file name (relative to the dataset directory), sample count, size, hash.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardInfo {
    /// Shard index (the 6-digit number in the file name).
    pub index: u64,
    /// File name inside the dataset directory, e.g. `train-000003.tar`.
    pub file: String,
    pub samples: u64,
    pub bytes: u64,
    /// Lower-case hex SHA-256 of the tar file.
    pub sha256: String,
}

/// Render counts of one shard (or, summed, of a dataset).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardCounts {
    /// Samples rendered and written to this shard.
    pub rendered: u64,
    /// Draws rejected before rendering (and drawn again), by rejection reason.
    pub rejected: BTreeMap<String, u64>,
    /// People in the stored samples.
    #[serde(default)]
    pub people: u64,
    /// People whose keypoint lies outside the image (visibility 0), by keypoint name.
    #[serde(default)]
    pub outside_image: BTreeMap<String, u64>,
    /// People whose keypoint is visible (visibility 2), by keypoint name.
    #[serde(default)]
    pub visible: BTreeMap<String, u64>,
    /// Ids of the library's distinct poses the stored samples drew (sorted, each once).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub poses: Vec<u32>,
}

impl ShardCounts {
    /// Adds `other` into `self`.
    pub fn add(&mut self, other: &ShardCounts) {
        self.rendered += other.rendered;
        for (reason, n) in &other.rejected {
            *self.rejected.entry(reason.clone()).or_default() += n;
        }
        self.people += other.people;
        for (name, n) in &other.outside_image {
            *self.outside_image.entry(name.clone()).or_default() += n;
        }
        for (name, n) in &other.visible {
            *self.visible.entry(name.clone()).or_default() += n;
        }
        self.poses.extend(&other.poses);
        self.poses.sort_unstable();
        self.poses.dedup();
    }
}

/// The per-shard sidecar `<name>-000000.json`, written right after its tar.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ShardSidecar {
    pub schema: u32,
    pub shard: ShardInfo,
    pub counts: ShardCounts,
}

/// A `Write` adapter that hashes and counts everything written through it.
struct HashWriter<W> {
    inner: W,
    hasher: Sha256,
    bytes: u64,
}

impl<W: Write> Write for HashWriter<W> {
    fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
        let n = self.inner.write(buf)?;
        self.hasher.update(&buf[..n]);
        self.bytes += n as u64;
        Ok(n)
    }

    fn flush(&mut self) -> io::Result<()> {
        self.inner.flush()
    }
}

pub(crate) fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

pub(crate) fn validate_name(name: &str) -> Result<()> {
    ensure!(
        !name.is_empty()
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-'),
        "dataset name {name:?} must be non-empty ASCII letters, digits, '_' or '-'"
    );
    Ok(())
}

/// File name of the claim of shard `index` of dataset `name`: `<name>-000042.claim`.
pub fn claim_file_name(name: &str, index: u64) -> String {
    format!("{name}-{index:06}.claim")
}

/// Who writes a shard: the host name and process id, as a claim file records them.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct Owner {
    pub host: String,
    pub pid: u32,
}

impl Owner {
    /// This process.
    pub fn me() -> Self {
        let host = fs::read_to_string("/proc/sys/kernel/hostname")
            .or_else(|_| fs::read_to_string("/etc/hostname"))
            .map(|h| h.trim().to_string())
            .ok()
            .filter(|h| !h.is_empty())
            .unwrap_or_else(|| "unknown-host".into());
        Self {
            host,
            pid: std::process::id(),
        }
    }

    /// Whether the owner still runs: known only for processes of this host (`None` elsewhere).
    fn alive(&self) -> Option<bool> {
        (self.host == Owner::me().host).then(|| Path::new(&format!("/proc/{}", self.pid)).exists())
    }

    /// The writer's temporary file of shard `file`: unique per host and process, so that two
    /// writers never share one.
    fn tmp_path(&self, dir: &Path, file: &str) -> PathBuf {
        let safe: String = self
            .host
            .chars()
            .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
            .collect();
        dir.join(format!("{file}.tmp.{safe}-{}", self.pid))
    }
}

impl std::fmt::Display for Owner {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "process {} on {}", self.pid, self.host)
    }
}

/// Which earlier claims on a shard a new writer may take over.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Takeover {
    /// None: any claim stops the new writer (a fresh render).
    Never,
    /// Claims whose owner is not seen running: a process of this host that has exited, or any
    /// process of another host (`render --resume`: the user restarts an interrupted run).
    Stale,
}

/// The exclusive right to write one shard: the claim file `<name>-NNNNNN.claim`, created with
/// `O_EXCL` (atomic also on network file systems where `flock` is unreliable) and removed when
/// the writer finishes or is dropped.
struct Claim {
    path: PathBuf,
    owner: Owner,
}

impl Claim {
    fn acquire(dir: &Path, name: &str, index: u64, takeover: Takeover) -> Result<Claim> {
        let path = dir.join(claim_file_name(name, index));
        let owner = Owner::me();
        let body = serde_json::to_vec(&owner)?;
        for attempt in 0..2 {
            match fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
            {
                Ok(mut f) => {
                    f.write_all(&body)
                        .and_then(|()| f.sync_all())
                        .with_context(|| format!("writing claim {}", path.display()))?;
                    return Ok(Claim { path, owner });
                }
                Err(e) if e.kind() == io::ErrorKind::AlreadyExists && attempt == 0 => {
                    let held: Option<Owner> = fs::read(&path)
                        .ok()
                        .and_then(|b| serde_json::from_slice(&b).ok());
                    let who = held
                        .as_ref()
                        .map_or("an unknown writer".to_string(), |o| o.to_string());
                    let shard = shard_file_name(name, index);
                    let live = held.as_ref().and_then(Owner::alive);
                    ensure!(
                        live != Some(true),
                        "{shard} is being written by {who} (claim {}); run one writer per shard \
                         (--shard-index/--shard-count split a run over processes)",
                        path.display()
                    );
                    ensure!(
                        takeover == Takeover::Stale,
                        "{shard} was claimed by {who} (claim {}), a writer that is not running \
                         or runs elsewhere; if no process writes this folder any more, run again \
                         with --resume to take the claim over",
                        path.display()
                    );
                    if let Some(old) = &held {
                        let _ = fs::remove_file(old.tmp_path(dir, &shard));
                    }
                    fs::remove_file(&path)
                        .with_context(|| format!("taking over stale claim {}", path.display()))?;
                }
                Err(e) => {
                    return Err(e).with_context(|| format!("claiming {}", path.display()));
                }
            }
        }
        bail!(
            "{}: another writer claimed the shard while this one took over its stale claim",
            path.display()
        )
    }
}

impl Drop for Claim {
    fn drop(&mut self) {
        let _ = fs::remove_file(&self.path);
    }
}

/// Writes one shard: [`create`](Self::create) claims it (see [`Takeover`]) and members go to a
/// temporary file of this process (`<name>-NNNNNN.tar.tmp.<host>-<pid>`); [`finish`](Self::finish)
/// renames it to its final name, writes the sidecar and releases the claim, so a final-named
/// shard always matches its sidecar. Dropping an unfinished writer deletes the temporary file.
pub struct ShardWriter {
    dir: PathBuf,
    name: String,
    index: u64,
    tmp: PathBuf,
    builder: Option<tar::Builder<HashWriter<BufWriter<File>>>>,
    keys: BTreeSet<String>,
    /// Held until the writer is finished or dropped.
    _claim: Claim,
}

impl ShardWriter {
    /// Starts shard `index` of dataset `name` in `dir` (created if missing), refusing a shard
    /// another writer has claimed ([`Takeover::Never`]).
    pub fn create(dir: &Path, name: &str, index: u64) -> Result<Self> {
        Self::create_with(dir, name, index, Takeover::Never)
    }

    /// As [`create`](Self::create), taking over the claims `takeover` allows. An existing
    /// sidecar of this shard is removed first, so a stale one can never vouch for the new tar.
    pub fn create_with(dir: &Path, name: &str, index: u64, takeover: Takeover) -> Result<Self> {
        validate_name(name)?;
        fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let claim = Claim::acquire(dir, name, index, takeover)?;
        let sidecar = dir.join(sidecar_file_name(name, index));
        match fs::remove_file(&sidecar) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(e).with_context(|| format!("removing stale {}", sidecar.display()))
            }
        }
        let tmp = claim.owner.tmp_path(dir, &shard_file_name(name, index));
        let file = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
        let sink = HashWriter {
            inner: BufWriter::with_capacity(1 << 20, file),
            hasher: Sha256::new(),
            bytes: 0,
        };
        Ok(Self {
            dir: dir.to_path_buf(),
            name: name.to_string(),
            index,
            tmp,
            builder: Some(tar::Builder::new(sink)),
            keys: BTreeSet::new(),
            _claim: claim,
        })
    }

    /// Number of samples added so far.
    pub fn samples(&self) -> u64 {
        self.keys.len() as u64
    }

    /// Encodes and appends one sample.
    pub fn add(&mut self, record: &SampleRecord) -> Result<()> {
        let encoded = record.encode()?;
        self.add_encoded(&encoded)
    }

    /// Appends one already-encoded sample (see [`SampleRecord::encode`]).
    pub fn add_encoded(&mut self, sample: &EncodedSample) -> Result<()> {
        validate_key(&sample.key)?;
        ensure!(
            !self.keys.contains(&sample.key),
            "shard {}: sample key {} added twice",
            self.tmp.display(),
            sample.key
        );
        let builder = self
            .builder
            .as_mut()
            .ok_or_else(|| anyhow!("shard writer is closed"))?;
        for (member, data) in sample.members() {
            let mut header = tar::Header::new_ustar();
            header.set_size(data.len() as u64);
            header.set_mode(0o644);
            header.set_mtime(0);
            header.set_uid(0);
            header.set_gid(0);
            header.set_entry_type(tar::EntryType::Regular);
            builder
                .append_data(&mut header, &member, data)
                .with_context(|| format!("writing member {member} to {}", self.tmp.display()))?;
        }
        self.keys.insert(sample.key.clone());
        Ok(())
    }

    /// Completes the tar, fsyncs it, renames it to its final name, then writes the sidecar
    /// (with `counts`) the same way. Returns the shard's [`ShardInfo`].
    pub fn finish(mut self, counts: &ShardCounts) -> Result<ShardInfo> {
        let builder = self
            .builder
            .take()
            .ok_or_else(|| anyhow!("shard writer is closed"))?;
        let tmp = self.tmp.clone();
        let sink = builder
            .into_inner()
            .with_context(|| format!("finishing {}", tmp.display()))?;
        let HashWriter {
            inner,
            hasher,
            bytes,
        } = sink;
        let file = inner
            .into_inner()
            .map_err(|e| e.into_error())
            .with_context(|| format!("flushing {}", tmp.display()))?;
        file.sync_all()
            .with_context(|| format!("fsync of {}", tmp.display()))?;
        drop(file);
        let file_name = shard_file_name(&self.name, self.index);
        let path = self.dir.join(&file_name);
        fs::rename(&tmp, &path)
            .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
        sync_dir(&self.dir)?;
        let info = ShardInfo {
            index: self.index,
            file: file_name,
            samples: self.keys.len() as u64,
            bytes,
            sha256: hex(&hasher.finalize()),
        };
        let sidecar = ShardSidecar {
            schema: MANIFEST_SCHEMA,
            shard: info.clone(),
            counts: counts.clone(),
        };
        let mut json = serde_json::to_vec_pretty(&sidecar)?;
        json.push(b'\n');
        write_atomic(
            &self.dir.join(sidecar_file_name(&self.name, self.index)),
            &json,
        )?;
        Ok(info)
    }
}

impl Drop for ShardWriter {
    fn drop(&mut self) {
        if let Some(builder) = self.builder.take() {
            // Unfinished shard: discard it (best effort; a leftover temporary file is never read,
            // and a run taking over the claim removes it).
            drop(builder);
            let _ = fs::remove_file(&self.tmp);
        }
    }
}

/// Reads the sidecar of shard `index`; `Ok(None)` if it does not exist.
pub fn read_sidecar(dir: &Path, name: &str, index: u64) -> Result<Option<ShardSidecar>> {
    let path = dir.join(sidecar_file_name(name, index));
    let bytes = match fs::read(&path) {
        Ok(b) => b,
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(None),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    };
    let sidecar: ShardSidecar = serde_json::from_slice(&bytes)
        .with_context(|| format!("{}: invalid shard sidecar JSON", path.display()))?;
    Ok(Some(sidecar))
}

/// SHA-256 (lower-case hex) and size of a file.
pub fn file_sha256(path: &Path) -> Result<(String, u64)> {
    let mut f = File::open(path).with_context(|| format!("opening {}", path.display()))?;
    let mut hasher = Sha256::new();
    let bytes =
        io::copy(&mut f, &mut hasher).with_context(|| format!("reading {}", path.display()))?;
    Ok((hex(&hasher.finalize()), bytes))
}

/// Whether shard `index` is finished: its tar and sidecar both exist, the sidecar parses and
/// describes this shard, and the tar's size and SHA-256 match it. `--resume` skips such shards.
///
/// A missing, unparsable or mismatching file gives `Ok(false)` (the shard is redone); only I/O
/// errors such as permission problems are errors.
pub fn shard_is_complete(dir: &Path, name: &str, index: u64) -> Result<bool> {
    let sidecar = match read_sidecar(dir, name, index) {
        Ok(Some(s)) => s,
        Ok(None) => return Ok(false),
        Err(e) if e.downcast_ref::<serde_json::Error>().is_some() => return Ok(false),
        Err(e) => return Err(e),
    };
    let file = shard_file_name(name, index);
    if sidecar.shard.file != file || sidecar.shard.index != index {
        return Ok(false);
    }
    let path = dir.join(&file);
    match fs::metadata(&path) {
        Ok(m) if m.len() == sidecar.shard.bytes => {}
        Ok(_) => return Ok(false),
        Err(e) if e.kind() == io::ErrorKind::NotFound => return Ok(false),
        Err(e) => return Err(e).with_context(|| format!("reading {}", path.display())),
    }
    let (sha, _) = file_sha256(&path)?;
    Ok(sha == sidecar.shard.sha256)
}

/// Iterates the samples of one shard, in file order.
///
/// The shard is read into memory on [`open`](Self::open) and scanned ([`scan_shard`]);
/// structural damage (a truncated or corrupt tar, misplaced or unknown members) is reported as
/// the iterator's last item, after the intact samples before it.
pub struct ShardReader {
    path: PathBuf,
    bytes: Vec<u8>,
    samples: std::vec::IntoIter<SampleMembers>,
    pending_error: Option<anyhow::Error>,
    expected_samples: Option<u64>,
    yielded: u64,
    done: bool,
}

impl ShardReader {
    /// Opens a shard file.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = fs::read(path).with_context(|| format!("reading shard {}", path.display()))?;
        let (samples, pending_error) = scan_shard(path, &bytes);
        Ok(Self {
            path: path.to_path_buf(),
            bytes,
            samples: samples.into_iter(),
            pending_error,
            expected_samples: None,
            yielded: 0,
            done: false,
        })
    }

    /// Makes the iterator fail at the end unless the shard held exactly `n` samples.
    pub(crate) fn expect_samples(mut self, n: u64) -> Self {
        self.expected_samples = Some(n);
        self
    }

    /// Path of the shard file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn next_sample(&mut self) -> Option<Result<SampleRecord>> {
        let Some(members) = self.samples.next() else {
            if let Some(err) = self.pending_error.take() {
                return Some(Err(err));
            }
            if let Some(n) = self.expected_samples.filter(|&n| n != self.yielded) {
                return Some(Err(anyhow!(
                    "{}: shard holds {} samples, the manifest says {n}",
                    self.path.display(),
                    self.yielded
                )));
            }
            return None;
        };
        self.yielded += 1;
        Some(decode_sample(&self.path, &self.bytes, &members))
    }
}

impl Iterator for ShardReader {
    type Item = Result<SampleRecord>;

    fn next(&mut self) -> Option<Self::Item> {
        if self.done {
            return None;
        }
        let item = self.next_sample();
        if !matches!(item, Some(Ok(_))) {
            self.done = true;
        }
        item
    }
}
