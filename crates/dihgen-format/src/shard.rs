//! WebDataset-style tar shards: the on-disk dataset format.
//!
//! A dataset directory holds the shards `<name>-000000.tar`, `<name>-000001.tar`, ... (6-digit
//! index, a fixed number of samples per shard, the last one may be short), one sidecar
//! `<name>-000000.json` per shard (its [`ShardSidecar`]: file, size, SHA-256 and render counts),
//! and `manifest.json` (a [`Manifest`] built from the sidecars).
//!
//! Each sample in a shard is a run of consecutive tar members sharing the key (no dots):
//! 1. `<key>.depth.png`: 16-bit grayscale depth in millimeters, 0 = no data (Kinect convention);
//! 2. `<key>.mask.png`: 8-bit gray, 0 = background, k = person k (`Person::mask_id`);
//! 3. `<key>.json`: the [`SampleMeta`], compact serde_json (no whitespace, no trailing newline);
//! 4. optionally `<key>.depth.exr`: single channel `Z`, float32 meters, 0 = no data.
//!
//! Tar headers are deterministic (ustar, mtime 0, uid/gid 0, mode 0644, no user or group
//! names), so the same samples always give byte-identical shards. Shards and sidecars are written
//! under a `.tmp` name, fsynced and renamed, so an interrupted run never leaves a partial file
//! under a final name.

use std::collections::{BTreeMap, BTreeSet};
use std::fs::{self, File};
use std::io::{self, BufWriter, Cursor, Write};
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, ensure, Context, Result};
use image::codecs::png::{CompressionType, FilterType, PngDecoder, PngEncoder};
use image::{ColorType, ExtendedColorType, ImageDecoder, ImageEncoder};
use serde::{Deserialize, Serialize};
use sha2::{Digest, Sha256};

use dihgen_types::label::KEYPOINTS;
use dihgen_types::sample::SampleMeta;

/// File name of the dataset manifest inside a dataset directory.
pub const MANIFEST_FILE: &str = "manifest.json";

/// Version of the manifest and sidecar layout.
pub const MANIFEST_SCHEMA: u32 = 1;

/// Largest depth a 16-bit millimeter PNG can hold, in meters; anything farther is stored as 0.
pub const MAX_DEPTH_M: f32 = 65.535;

/// Tar member suffixes, in the order they are written.
const DEPTH_PNG: &str = "depth.png";
const MASK_PNG: &str = "mask.png";
const META_JSON: &str = "json";
const DEPTH_EXR: &str = "depth.exr";

/// Longest allowed sample key (keeps every member name within the 100-byte ustar name field).
const MAX_KEY_LEN: usize = 80;

/// File name of shard `index` of dataset `name`: `<name>-000042.tar`.
pub fn shard_file_name(name: &str, index: u64) -> String {
    format!("{name}-{index:06}.tar")
}

/// File name of the sidecar of shard `index` of dataset `name`: `<name>-000042.json`.
pub fn sidecar_file_name(name: &str, index: u64) -> String {
    format!("{name}-{index:06}.json")
}

// ---------------------------------------------------------------------------------------------
// Image encoding
// ---------------------------------------------------------------------------------------------

/// A decoded single-channel image, row-major.
#[derive(Debug, Clone, PartialEq)]
pub struct Plane<T> {
    pub width: u32,
    pub height: u32,
    pub data: Vec<T>,
}

fn check_len(what: &str, len: usize, width: u32, height: u32) -> Result<()> {
    let expected = width as u64 * height as u64;
    ensure!(
        width > 0 && height > 0,
        "{what}: empty image size {width}×{height}"
    );
    ensure!(
        len as u64 == expected,
        "{what}: buffer has {len} pixels, but {width}×{height} needs {expected}"
    );
    Ok(())
}

/// Depth in meters to the 16-bit millimeter value stored in depth PNGs.
///
/// Rounds to the nearest millimeter. Zero, negative and non-finite depths, and depths beyond
/// [`MAX_DEPTH_M`] (which do not fit in 16 bits), become 0 = no data.
pub fn depth_m_to_mm(depth_m: f32) -> u16 {
    // Most pixels of a render are background, so this is hot; NaN fails `is_gt` too.
    if depth_m.partial_cmp(&0.0).is_none_or(|o| o.is_le()) {
        return 0;
    }
    // Adding 0.5 and truncating rounds half up, as `round` does for positive values.
    let mm = depth_m as f64 * 1000.0 + 0.5;
    if mm < u16::MAX as f64 + 1.0 {
        mm as u16
    } else {
        0
    }
}

/// Converts a whole depth image from meters to millimeters with [`depth_m_to_mm`].
pub fn depth_image_m_to_mm(depth_m: &[f32]) -> Vec<u16> {
    depth_m.iter().map(|&d| depth_m_to_mm(d)).collect()
}

fn png_encoder(out: &mut Vec<u8>) -> PngEncoder<&mut Vec<u8>> {
    // Fast (fdeflate) compression with the Up filter: depth and masks are mostly flat runs of
    // zeros with smooth blobs, which Up turns into long zero runs cheaply.
    PngEncoder::new_with_quality(out, CompressionType::Fast, FilterType::Up)
}

/// Encodes a depth image in meters as a 16-bit grayscale millimeter PNG (see [`depth_m_to_mm`]).
pub fn encode_depth_png(depth_m: &[f32], width: u32, height: u32) -> Result<Vec<u8>> {
    check_len("depth image", depth_m.len(), width, height)?;
    encode_depth_mm_png(&depth_image_m_to_mm(depth_m), width, height)
}

/// Encodes a depth image already in millimeters (0 = no data) as a 16-bit grayscale PNG.
pub fn encode_depth_mm_png(depth_mm: &[u16], width: u32, height: u32) -> Result<Vec<u8>> {
    check_len("depth image", depth_mm.len(), width, height)?;
    let mut out = Vec::with_capacity(depth_mm.len() / 4);
    png_encoder(&mut out)
        .write_image(
            bytemuck::cast_slice(depth_mm),
            width,
            height,
            ExtendedColorType::L16,
        )
        .context("encoding depth PNG")?;
    Ok(out)
}

/// Encodes a person mask (0 background, k = person k) as an 8-bit grayscale PNG.
pub fn encode_mask_png(mask: &[u8], width: u32, height: u32) -> Result<Vec<u8>> {
    check_len("mask image", mask.len(), width, height)?;
    let mut out = Vec::with_capacity(mask.len() / 16);
    png_encoder(&mut out)
        .write_image(mask, width, height, ExtendedColorType::L8)
        .context("encoding mask PNG")?;
    Ok(out)
}

fn decode_png(bytes: &[u8], what: &str, want: ColorType) -> Result<(u32, u32, Vec<u8>)> {
    let decoder =
        PngDecoder::new(Cursor::new(bytes)).with_context(|| format!("{what}: not a valid PNG"))?;
    let (width, height) = decoder.dimensions();
    let original = decoder.original_color_type();
    let want_ext = match want {
        ColorType::L16 => ExtendedColorType::L16,
        _ => ExtendedColorType::L8,
    };
    ensure!(
        original == want_ext && decoder.color_type() == want,
        "{what}: PNG is {original:?}, expected {want_ext:?} (single-channel {}-bit grayscale)",
        want.bits_per_pixel()
    );
    ensure!(
        width > 0 && height > 0,
        "{what}: PNG has empty size {width}×{height}"
    );
    let mut buf = vec![0u8; decoder.total_bytes() as usize];
    decoder
        .read_image(&mut buf)
        .with_context(|| format!("{what}: corrupt PNG data"))?;
    Ok((width, height, buf))
}

/// Decodes a 16-bit grayscale millimeter depth PNG; any other PNG type is an error.
pub fn decode_depth_png(bytes: &[u8]) -> Result<Plane<u16>> {
    let (width, height, buf) = decode_png(bytes, "depth PNG", ColorType::L16)?;
    // The decoder returns native-endian samples; `u16::from_ne_bytes` avoids alignment issues.
    let data = buf
        .chunks_exact(2)
        .map(|c| u16::from_ne_bytes([c[0], c[1]]))
        .collect();
    Ok(Plane {
        width,
        height,
        data,
    })
}

/// Decodes an 8-bit grayscale mask PNG; any other PNG type is an error.
pub fn decode_mask_png(bytes: &[u8]) -> Result<Plane<u8>> {
    let (width, height, data) = decode_png(bytes, "mask PNG", ColorType::L8)?;
    Ok(Plane {
        width,
        height,
        data,
    })
}

/// Encodes a float32 depth image in meters as a single-channel (`Z`) ZIP-compressed OpenEXR.
///
/// Zero, negative and non-finite depths are stored as 0 = no data.
pub fn encode_depth_exr(depth_m: &[f32], width: u32, height: u32) -> Result<Vec<u8>> {
    use exr::prelude::*;
    check_len("EXR depth image", depth_m.len(), width, height)?;
    let data: Vec<f32> = depth_m
        .iter()
        .map(|&d| if d.is_finite() && d > 0.0 { d } else { 0.0 })
        .collect();
    let channels = AnyChannels::sort(SmallVec::from_vec(vec![AnyChannel::new(
        "Z",
        FlatSamples::F32(data),
    )]));
    let encoding = Encoding {
        compression: Compression::ZIP16,
        blocks: Blocks::ScanLines,
        line_order: LineOrder::Increasing,
    };
    let layer = Layer::new(
        (width as usize, height as usize),
        LayerAttributes::default(),
        encoding,
        channels,
    );
    let mut out = Cursor::new(Vec::new());
    // Sequential writing keeps the block order, and therefore the bytes, deterministic.
    Image::from_layer(layer)
        .write()
        .non_parallel()
        .to_buffered(&mut out)
        .map_err(|e| anyhow!("encoding depth EXR: {e}"))?;
    Ok(out.into_inner())
}

/// Decodes a depth EXR written by [`encode_depth_exr`]: one float32 channel (`Z`), meters.
pub fn decode_depth_exr(bytes: &[u8]) -> Result<Plane<f32>> {
    use exr::prelude::*;
    let image = read()
        .no_deep_data()
        .largest_resolution_level()
        .all_channels()
        .first_valid_layer()
        .all_attributes()
        .non_parallel()
        .from_buffered(Cursor::new(bytes))
        .map_err(|e| anyhow!("depth EXR: not a valid OpenEXR file: {e}"))?;
    let layer = image.layer_data;
    let names: Vec<String> = layer
        .channel_data
        .list
        .iter()
        .map(|c| c.name.to_string())
        .collect();
    ensure!(
        names.len() == 1,
        "depth EXR: expected exactly one channel (Z), found {}: {names:?}",
        names.len()
    );
    let channel = &layer.channel_data.list[0];
    let FlatSamples::F32(data) = &channel.sample_data else {
        bail!("depth EXR: channel {} is not float32", names[0]);
    };
    let (width, height) = (layer.size.width() as u32, layer.size.height() as u32);
    check_len("depth EXR", data.len(), width, height)?;
    Ok(Plane {
        width,
        height,
        data: data.clone(),
    })
}

// ---------------------------------------------------------------------------------------------
// Samples
// ---------------------------------------------------------------------------------------------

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
            (format!("{}.{META_JSON}", self.key), self.json.as_slice()),
        ];
        if let Some(exr) = &self.depth_exr {
            out.push((format!("{}.{DEPTH_EXR}", self.key), exr.as_slice()));
        }
        out
    }
}

/// Checks that `key` can be a sample key: non-empty ASCII alphanumerics, `_` or `-`, no dots.
pub fn validate_key(key: &str) -> Result<()> {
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
    Ok(())
}

impl SampleRecord {
    /// Builds a record from a rendered float depth image in meters (converted with
    /// [`depth_m_to_mm`]); `keep_exr` also stores the float depth as `<key>.depth.exr`.
    pub fn from_render(
        meta: SampleMeta,
        depth_m: &[f32],
        mask: Vec<u8>,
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
        let mut known = [false; 256];
        known[0] = true;
        for p in &self.meta.people {
            known[p.mask_id as usize] = true;
        }
        if let Some(i) = self.mask.iter().position(|&m| !known[m as usize]) {
            bail!(
                "sample {key}: mask value {} at pixel ({}, {}) belongs to no person",
                self.mask[i],
                i as u32 % w,
                i as u32 / w
            );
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

// ---------------------------------------------------------------------------------------------
// Writing
// ---------------------------------------------------------------------------------------------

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
}

impl ShardCounts {
    /// Adds `other` into `self`.
    pub fn add(&mut self, other: &ShardCounts) {
        self.rendered += other.rendered;
        for (reason, n) in &other.rejected {
            *self.rejected.entry(reason.clone()).or_default() += n;
        }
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

fn hex(bytes: &[u8]) -> String {
    bytes.iter().map(|b| format!("{b:02x}")).collect()
}

fn tmp_path(path: &Path) -> PathBuf {
    let mut s = path.as_os_str().to_owned();
    s.push(".tmp");
    PathBuf::from(s)
}

fn sync_dir(dir: &Path) -> Result<()> {
    // Makes the renames durable; directories can be opened read-only and fsynced on Unix.
    #[cfg(unix)]
    File::open(dir)
        .and_then(|d| d.sync_all())
        .with_context(|| format!("fsync of directory {}", dir.display()))?;
    #[cfg(not(unix))]
    let _ = dir;
    Ok(())
}

/// Writes `bytes` to `path` via `<path>.tmp.<pid>`, fsync and rename. The process id keeps
/// processes of a split run that write the same file (the manifest) out of each other's way.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> Result<()> {
    let mut tmp = tmp_path(path).into_os_string();
    tmp.push(format!(".{}", std::process::id()));
    let tmp = PathBuf::from(tmp);
    let mut f = File::create(&tmp).with_context(|| format!("creating {}", tmp.display()))?;
    f.write_all(bytes)
        .with_context(|| format!("writing {}", tmp.display()))?;
    f.sync_all()
        .with_context(|| format!("fsync of {}", tmp.display()))?;
    drop(f);
    fs::rename(&tmp, path)
        .with_context(|| format!("renaming {} to {}", tmp.display(), path.display()))?;
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        sync_dir(dir)?;
    }
    Ok(())
}

fn validate_name(name: &str) -> Result<()> {
    ensure!(
        !name.is_empty()
            && name
                .bytes()
                .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-'),
        "dataset name {name:?} must be non-empty ASCII letters, digits, '_' or '-'"
    );
    Ok(())
}

/// Writes one shard: members go to `<name>-NNNNNN.tar.tmp`; [`finish`](Self::finish) renames it
/// to its final name and writes the sidecar. Dropping an unfinished writer deletes the temp file.
pub struct ShardWriter {
    dir: PathBuf,
    name: String,
    index: u64,
    tmp: PathBuf,
    builder: Option<tar::Builder<HashWriter<BufWriter<File>>>>,
    keys: BTreeSet<String>,
}

impl ShardWriter {
    /// Starts shard `index` of dataset `name` in `dir` (created if missing). An existing sidecar
    /// of this shard is removed first, so a stale one can never vouch for the new tar.
    pub fn create(dir: &Path, name: &str, index: u64) -> Result<Self> {
        validate_name(name)?;
        fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let sidecar = dir.join(sidecar_file_name(name, index));
        match fs::remove_file(&sidecar) {
            Ok(()) => {}
            Err(e) if e.kind() == io::ErrorKind::NotFound => {}
            Err(e) => {
                return Err(e).with_context(|| format!("removing stale {}", sidecar.display()))
            }
        }
        let tmp = tmp_path(&dir.join(shard_file_name(name, index)));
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
            // Unfinished shard: discard it (best effort; a leftover .tmp is never read anyway).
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

// ---------------------------------------------------------------------------------------------
// Manifest
// ---------------------------------------------------------------------------------------------

/// Dataset totals summed over the present shards.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Totals {
    /// Samples stored in the shards.
    pub samples: u64,
    /// Images rendered, including rejected ones.
    pub rendered: u64,
    /// Rejected images by reason.
    pub rejected: BTreeMap<String, u64>,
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
}

/// One fold of a run, as the manifest records it.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FoldSummary {
    /// `train`, `val` or `test`.
    pub name: String,
    /// Character ids of this fold (sorted).
    pub characters: Vec<String>,
    /// Clip ids of this fold (sorted).
    pub clips: Vec<String>,
    /// Images of the whole run (all shards) in this fold.
    pub images: u64,
    /// `images` over the run's sample count.
    pub image_fraction: f64,
}

/// The frames a clip contributes after pose-diversity selection.
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct ClipPoses {
    pub clip: String,
    /// Frames looked at (every `stride`-th frame of the clip).
    pub candidates: u64,
    /// Distinct poses kept; images draw their frame among these.
    pub distinct: u64,
}

/// Shard indices of the sidecars `<name>-NNNNNN.json` in `dir`, sorted.
fn sidecar_indices(dir: &Path, name: &str) -> Result<Vec<u64>> {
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
        })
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

// ---------------------------------------------------------------------------------------------
// Reading
// ---------------------------------------------------------------------------------------------

struct Member {
    name: String,
    start: usize,
    len: usize,
}

/// Iterates the samples of one shard, in file order.
///
/// The shard is read into memory on [`open`](Self::open); structural damage (a truncated or
/// corrupt tar) is reported as the iterator's last item, after the intact samples before it.
pub struct ShardReader {
    path: PathBuf,
    bytes: Vec<u8>,
    members: Vec<Member>,
    next: usize,
    pending_error: Option<anyhow::Error>,
    expected_samples: Option<u64>,
    yielded: u64,
    seen: BTreeSet<String>,
    done: bool,
}

const BLOCK: usize = 512;

fn scan_members(path: &Path, bytes: &[u8]) -> (Vec<Member>, Option<anyhow::Error>) {
    let shown = path.display();
    let mut members = Vec::new();
    let mut archive = tar::Archive::new(bytes);
    let entries = match archive.entries() {
        Ok(e) => e,
        Err(e) => return (members, Some(anyhow!("{shown}: not a tar archive: {e}"))),
    };
    let after = |members: &Vec<Member>| match members.last() {
        Some(m) => format!("after member {}", m.name),
        None => "at the first member".to_string(),
    };
    let mut end = 0usize;
    for entry in entries {
        let entry = match entry {
            Ok(e) => e,
            Err(e) => {
                let err = anyhow!("{shown}: truncated or corrupt tar {}: {e}", after(&members));
                return (members, Some(err));
            }
        };
        let name = String::from_utf8_lossy(&entry.path_bytes()).into_owned();
        if entry.header().entry_type() != tar::EntryType::Regular {
            let err = anyhow!(
                "{shown}: member {name} is a {:?}, expected a regular file",
                entry.header().entry_type()
            );
            return (members, Some(err));
        }
        let start = entry.raw_file_position() as usize;
        let len = entry.size() as usize;
        if start.saturating_add(len) > bytes.len() {
            let have = bytes.len().saturating_sub(start);
            let err =
                anyhow!("{shown}: truncated tar: member {name} has {have} of its {len} bytes");
            return (members, Some(err));
        }
        end = start + len.div_ceil(BLOCK) * BLOCK;
        members.push(Member { name, start, len });
    }
    // The tar crate stops quietly at end of file; a complete archive ends in two zero blocks.
    let tail = bytes.get(end..).unwrap_or(&[]);
    if tail.len() < 2 * BLOCK || tail.iter().any(|&b| b != 0) {
        let err = anyhow!(
            "{shown}: truncated tar: no end-of-archive marker {}",
            after(&members)
        );
        return (members, Some(err));
    }
    (members, None)
}

impl ShardReader {
    /// Opens a shard file.
    pub fn open(path: &Path) -> Result<Self> {
        let bytes = fs::read(path).with_context(|| format!("reading shard {}", path.display()))?;
        let (members, pending_error) = scan_members(path, &bytes);
        Ok(Self {
            path: path.to_path_buf(),
            bytes,
            members,
            next: 0,
            pending_error,
            expected_samples: None,
            yielded: 0,
            seen: BTreeSet::new(),
            done: false,
        })
    }

    /// Makes the iterator fail at the end unless the shard held exactly `n` samples.
    pub fn expect_samples(mut self, n: u64) -> Self {
        self.expected_samples = Some(n);
        self
    }

    /// Path of the shard file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    fn decode_group(&self, key: &str, group: &[Member]) -> Result<SampleRecord> {
        let shown = self.path.display();
        let mut parts: BTreeMap<&str, &[u8]> = BTreeMap::new();
        for m in group {
            let suffix = &m.name[key.len() + 1..];
            ensure!(
                [DEPTH_PNG, MASK_PNG, META_JSON, DEPTH_EXR].contains(&suffix),
                "{shown}: member {}: unknown member type {suffix:?} (expected {DEPTH_PNG}, \
                 {MASK_PNG}, {META_JSON} or {DEPTH_EXR})",
                m.name
            );
            let data = &self.bytes[m.start..m.start + m.len];
            ensure!(
                parts.insert(suffix, data).is_none(),
                "{shown}: member {} appears twice",
                m.name
            );
        }
        let get = |suffix: &str| {
            parts
                .get(suffix)
                .copied()
                .ok_or_else(|| anyhow!("{shown}: sample {key}: missing member {key}.{suffix}"))
        };
        let json = get(META_JSON)?;
        let meta: SampleMeta = serde_json::from_slice(json)
            .with_context(|| format!("{shown}: member {key}.{META_JSON}: invalid sample JSON"))?;
        ensure!(
            meta.key == key,
            "{shown}: member {key}.{META_JSON}: key is {:?}, expected {key:?}",
            meta.key
        );
        validate_meta(&meta).with_context(|| format!("{shown}: member {key}.{META_JSON}"))?;
        let (w, h) = (meta.intrinsics.width, meta.intrinsics.height);
        let check_size = |member: &str, pw: u32, ph: u32| {
            ensure!(
                (pw, ph) == (w, h),
                "{shown}: member {key}.{member}: image is {pw}×{ph}, but the intrinsics say {w}×{h}"
            );
            Ok(())
        };
        let depth = decode_depth_png(get(DEPTH_PNG)?)
            .with_context(|| format!("{shown}: member {key}.{DEPTH_PNG}"))?;
        check_size(DEPTH_PNG, depth.width, depth.height)?;
        let mask = decode_mask_png(get(MASK_PNG)?)
            .with_context(|| format!("{shown}: member {key}.{MASK_PNG}"))?;
        check_size(MASK_PNG, mask.width, mask.height)?;
        let depth_exr = match parts.get(DEPTH_EXR) {
            Some(bytes) => {
                let exr = decode_depth_exr(bytes)
                    .with_context(|| format!("{shown}: member {key}.{DEPTH_EXR}"))?;
                check_size(DEPTH_EXR, exr.width, exr.height)?;
                Some(exr.data)
            }
            None => None,
        };
        Ok(SampleRecord {
            key: key.to_string(),
            meta,
            depth_mm: depth.data,
            mask: mask.data,
            depth_exr,
        })
    }

    fn next_sample(&mut self) -> Option<Result<SampleRecord>> {
        if self.next >= self.members.len() {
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
        }
        let first = &self.members[self.next];
        let Some((key, _)) = first.name.split_once('.') else {
            return Some(Err(anyhow!(
                "{}: member {} has no type suffix (expected <key>.<type>)",
                self.path.display(),
                first.name
            )));
        };
        let key = key.to_string();
        if let Err(e) = validate_key(&key) {
            return Some(Err(e.context(format!(
                "{}: member {}",
                self.path.display(),
                first.name
            ))));
        }
        let mut end = self.next;
        while end < self.members.len()
            && self.members[end].name.split_once('.').map(|(k, _)| k) == Some(key.as_str())
        {
            end += 1;
        }
        if end == self.members.len() {
            if let Some(err) = self.pending_error.take() {
                // The last group may be cut short by the damage; report the damage instead.
                return Some(Err(err));
            }
        }
        if !self.seen.insert(key.clone()) {
            return Some(Err(anyhow!(
                "{}: member {} belongs to sample {key}, whose members appeared earlier \
                 (a sample's members must be consecutive)",
                self.path.display(),
                self.members[self.next].name
            )));
        }
        let result = self.decode_group(&key, &self.members[self.next..end]);
        self.next = end;
        self.yielded += 1;
        Some(result)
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
    fn depth_conversion_rounds_and_clamps() {
        assert_eq!(depth_m_to_mm(1.2344), 1234);
        assert_eq!(depth_m_to_mm(1.2346), 1235);
        assert_eq!(depth_m_to_mm(0.0), 0);
        assert_eq!(depth_m_to_mm(-1.0), 0);
        assert_eq!(depth_m_to_mm(f32::NAN), 0);
        assert_eq!(depth_m_to_mm(f32::INFINITY), 0);
        assert_eq!(depth_m_to_mm(65.535), 65535);
        assert_eq!(depth_m_to_mm(65.6), 0);
        assert_eq!(depth_m_to_mm(0.0004), 0);
    }

    #[test]
    fn png_round_trip_and_type_checks() {
        let (w, h) = (7, 5);
        let depth: Vec<u16> = (0..w * h).map(|i| (i * 1000) as u16).collect();
        let png = encode_depth_mm_png(&depth, w, h).unwrap();
        let back = decode_depth_png(&png).unwrap();
        assert_eq!((back.width, back.height), (w, h));
        assert_eq!(back.data, depth);
        let err = decode_mask_png(&png).unwrap_err();
        assert!(format!("{err:#}").contains("L16"), "{err:#}");
        let mask: Vec<u8> = (0..w * h).map(|i| (i % 3) as u8).collect();
        let png = encode_mask_png(&mask, w, h).unwrap();
        assert_eq!(decode_mask_png(&png).unwrap().data, mask);
        assert!(decode_depth_png(&png).is_err());
        assert!(encode_mask_png(&mask, w + 1, h).is_err());
    }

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
