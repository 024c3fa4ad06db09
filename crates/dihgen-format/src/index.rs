//! The one reader of shard files: [`scan_shard`] finds where every sample's members lie (the tar
//! member table, grouped by sample and checked), [`decode_sample`] decodes one of them, and
//! [`SampleIndex`] scans a whole dataset once, keeping for each sample its member spans and what
//! the caller wants of its labels, so that images can be read later by random access (the
//! trainer's loader, the viewer).

use std::collections::BTreeSet;
use std::fs::{self, File};
use std::os::unix::fs::FileExt;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, ensure, Context, Result};
use rayon::prelude::*;

use dihgen_types::sample::SampleMeta;

use crate::codec::{decode_depth_exr, decode_depth_png, decode_mask_png};
use crate::manifest::Dataset;
use crate::shard::{check_parts, validate_key, validate_meta, SampleRecord};

/// Tar member suffixes, in the order they are written.
pub(crate) const DEPTH_PNG: &str = "depth.png";
pub(crate) const MASK_PNG: &str = "mask.png";
pub(crate) const PARTS_PNG: &str = "parts.png";
pub(crate) const META_JSON: &str = "json";
pub(crate) const DEPTH_EXR: &str = "depth.exr";

/// Byte range `[offset, length]` of a tar member's data inside its shard file.
pub type Span = [u64; 2];

/// Where one sample's members lie in its shard file.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct SampleMembers {
    pub key: String,
    pub depth_png: Span,
    pub mask_png: Span,
    /// The part map; absent in schema-1 samples and in runs with `--no-parts`.
    pub parts_png: Option<Span>,
    pub json: Span,
    pub depth_exr: Option<Span>,
}

const BLOCK: usize = 512;

/// One tar member: name and data span.
struct Member {
    name: String,
    start: usize,
    len: usize,
}

/// The tar member table of a shard held in memory, in file order, and the error of structural
/// damage (not a tar, a truncated or corrupt archive, a member that is not a regular file, no
/// end-of-archive marker) after the intact members before it.
fn tar_members(path: &Path, bytes: &[u8]) -> (Vec<Member>, Option<anyhow::Error>) {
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

/// Groups one sample's consecutive members (`group`, all with key `key`) into its spans, checking
/// the member types: each of depth.png, mask.png and json once, parts.png and depth.exr at most
/// once.
fn sample_members(path: &Path, key: &str, group: &[Member]) -> Result<SampleMembers> {
    let shown = path.display();
    let mut spans: [Option<Span>; 5] = [None; 5];
    let kinds = [DEPTH_PNG, MASK_PNG, META_JSON, DEPTH_EXR, PARTS_PNG];
    for m in group {
        let suffix = &m.name[key.len() + 1..];
        let slot = kinds.iter().position(|k| *k == suffix).ok_or_else(|| {
            anyhow!(
                "{shown}: member {}: unknown member type {suffix:?} (expected {DEPTH_PNG}, \
                 {MASK_PNG}, {PARTS_PNG}, {META_JSON} or {DEPTH_EXR})",
                m.name
            )
        })?;
        ensure!(
            spans[slot]
                .replace([m.start as u64, m.len as u64])
                .is_none(),
            "{shown}: member {} appears twice",
            m.name
        );
    }
    let get = |slot: usize| {
        spans[slot].ok_or_else(|| {
            anyhow!(
                "{shown}: sample {key}: missing member {key}.{}",
                kinds[slot]
            )
        })
    };
    let json = get(2)?;
    Ok(SampleMembers {
        key: key.to_string(),
        depth_png: get(0)?,
        mask_png: get(1)?,
        parts_png: spans[4],
        json,
        depth_exr: spans[3],
    })
}

/// The samples of a shard held in memory, in file order, and the error that ends the scan early
/// (structural damage, a member without a type suffix, an invalid key, a sample whose members
/// are not consecutive, unknown, repeated or missing members) after the intact samples before
/// it. A sample cut short by damage at the end is left out: the damage is reported instead.
pub(crate) fn scan_shard(path: &Path, bytes: &[u8]) -> (Vec<SampleMembers>, Option<anyhow::Error>) {
    let (members, damage) = tar_members(path, bytes);
    let shown = path.display();
    let mut samples = Vec::new();
    let mut seen = BTreeSet::new();
    let mut next = 0;
    while next < members.len() {
        let first = &members[next];
        let Some((key, _)) = first.name.split_once('.') else {
            let err = anyhow!(
                "{shown}: member {} has no type suffix (expected <key>.<type>)",
                first.name
            );
            return (samples, Some(err));
        };
        if let Err(e) = validate_key(key) {
            return (
                samples,
                Some(e.context(format!("{shown}: member {}", first.name))),
            );
        }
        let mut end = next;
        while end < members.len() && members[end].name.split_once('.').map(|(k, _)| k) == Some(key)
        {
            end += 1;
        }
        if end == members.len() && damage.is_some() {
            // The last group may be cut short by the damage; report the damage instead.
            break;
        }
        if !seen.insert(key.to_string()) {
            let err = anyhow!(
                "{shown}: member {} belongs to sample {key}, whose members appeared earlier \
                 (a sample's members must be consecutive)",
                first.name
            );
            return (samples, Some(err));
        }
        match sample_members(path, key, &members[next..end]) {
            Ok(s) => samples.push(s),
            Err(e) => return (samples, Some(e)),
        }
        next = end;
    }
    (samples, damage)
}

/// The bytes of a member of a shard held in memory.
fn member(bytes: &[u8], span: Span) -> &[u8] {
    &bytes[span[0] as usize..(span[0] + span[1]) as usize]
}

/// Parses and checks a sample's JSON member (its key must be the members' key).
pub(crate) fn decode_meta(
    path: &Path,
    bytes: &[u8],
    members: &SampleMembers,
) -> Result<SampleMeta> {
    let (shown, key) = (path.display(), &members.key);
    let meta: SampleMeta = serde_json::from_slice(member(bytes, members.json))
        .with_context(|| format!("{shown}: member {key}.{META_JSON}: invalid sample JSON"))?;
    ensure!(
        meta.key == *key,
        "{shown}: member {key}.{META_JSON}: key is {:?}, expected {key:?}",
        meta.key
    );
    validate_meta(&meta).with_context(|| format!("{shown}: member {key}.{META_JSON}"))?;
    Ok(meta)
}

/// Decodes one sample of a shard held in memory: labels and images, each image checked against
/// the size of the intrinsics.
pub(crate) fn decode_sample(
    path: &Path,
    bytes: &[u8],
    members: &SampleMembers,
) -> Result<SampleRecord> {
    let (shown, key) = (path.display(), &members.key);
    let meta = decode_meta(path, bytes, members)?;
    let (w, h) = (meta.intrinsics.width, meta.intrinsics.height);
    let check_size = |kind: &str, pw: u32, ph: u32| {
        ensure!(
            (pw, ph) == (w, h),
            "{shown}: member {key}.{kind}: image is {pw}×{ph}, but the intrinsics say {w}×{h}"
        );
        Ok(())
    };
    let depth = decode_depth_png(member(bytes, members.depth_png))
        .with_context(|| format!("{shown}: member {key}.{DEPTH_PNG}"))?;
    check_size(DEPTH_PNG, depth.width, depth.height)?;
    let mask = decode_mask_png(member(bytes, members.mask_png))
        .with_context(|| format!("{shown}: member {key}.{MASK_PNG}"))?;
    check_size(MASK_PNG, mask.width, mask.height)?;
    let parts = match members.parts_png {
        Some(span) => {
            let parts = decode_mask_png(member(bytes, span))
                .with_context(|| format!("{shown}: member {key}.{PARTS_PNG}"))?;
            check_size(PARTS_PNG, parts.width, parts.height)?;
            check_parts(&meta, &mask.data, &parts.data)
                .with_context(|| format!("{shown}: member {key}.{PARTS_PNG}"))?;
            Some(parts.data)
        }
        None => None,
    };
    let depth_exr = match members.depth_exr {
        Some(span) => {
            let exr = decode_depth_exr(member(bytes, span))
                .with_context(|| format!("{shown}: member {key}.{DEPTH_EXR}"))?;
            check_size(DEPTH_EXR, exr.width, exr.height)?;
            Some(exr.data)
        }
        None => None,
    };
    Ok(SampleRecord {
        key: key.clone(),
        meta,
        depth_mm: depth.data,
        mask: mask.data,
        parts,
        depth_exr,
    })
}

/// One sample as [`SampleIndex::build`] shows it to its caller: where it lies and its labels,
/// with its shard's bytes at hand.
pub struct Scanned<'a> {
    /// Index of its shard in [`SampleIndex::shards`], and the shard's path.
    pub shard: usize,
    pub path: &'a Path,
    pub members: &'a SampleMembers,
    pub meta: SampleMeta,
    bytes: &'a [u8],
}

impl Scanned<'_> {
    /// The bytes of one of this sample's members.
    pub fn member(&self, span: Span) -> &[u8] {
        member(self.bytes, span)
    }
}

/// One indexed sample: its shard (an index into [`SampleIndex::shards`]), member spans, and
/// what the caller kept of it.
#[derive(Debug, Clone)]
pub struct Indexed<T> {
    pub shard: usize,
    pub members: SampleMembers,
    pub value: T,
}

/// Every sample of a dataset, scanned once, in dataset order: member spans and a caller-chosen
/// value per sample (its labels, or the few figures a viewer needs), images read on demand.
#[derive(Debug, Clone)]
pub struct SampleIndex<T> {
    shards: Vec<PathBuf>,
    samples: Vec<Indexed<T>>,
}

impl<T: Send> SampleIndex<T> {
    /// Scans every shard of `dataset` (the samples of a shard in parallel); `keep` makes each
    /// sample's value, or `None` to leave the sample out. The first error (a damaged shard, an
    /// invalid sample JSON, an error of `keep`) stops the scan.
    pub fn build(
        dataset: &Dataset,
        keep: impl Fn(Scanned) -> Result<Option<T>> + Sync,
    ) -> Result<Self> {
        let mut shards = Vec::new();
        let mut samples = Vec::new();
        for info in dataset.shards() {
            let path = dataset.dir().join(&info.file);
            let bytes =
                fs::read(&path).with_context(|| format!("reading shard {}", path.display()))?;
            let (found, damage) = scan_shard(&path, &bytes);
            if let Some(err) = damage {
                return Err(err);
            }
            ensure!(
                found.len() as u64 == info.samples,
                "{}: shard holds {} samples, the manifest says {}",
                path.display(),
                found.len(),
                info.samples
            );
            let shard = shards.len();
            let kept: Vec<Option<Indexed<T>>> = found
                .into_par_iter()
                .map(|members| {
                    let meta = decode_meta(&path, &bytes, &members)?;
                    let scanned = Scanned {
                        shard,
                        path: &path,
                        members: &members,
                        meta,
                        bytes: &bytes,
                    };
                    Ok(keep(scanned)?.map(|value| Indexed {
                        shard,
                        members,
                        value,
                    }))
                })
                .collect::<Result<_>>()?;
            samples.extend(kept.into_iter().flatten());
            shards.push(path);
        }
        Ok(Self { shards, samples })
    }
}

impl<T> SampleIndex<T> {
    /// Paths of the dataset's shard files, in index order.
    pub fn shards(&self) -> &[PathBuf] {
        &self.shards
    }

    /// The kept samples, in dataset order.
    pub fn samples(&self) -> &[Indexed<T>] {
        &self.samples
    }

    /// Number of kept samples.
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Whether no sample was kept.
    pub fn is_empty(&self) -> bool {
        self.samples.is_empty()
    }

    /// Reads one member of a sample of shard `shard` from disk.
    pub fn read(&self, shard: usize, span: Span) -> Result<Vec<u8>> {
        let path = &self.shards[shard];
        let file = File::open(path).with_context(|| format!("opening {}", path.display()))?;
        let (offset, len) = (span[0], span[1] as usize);
        let mut buf = vec![0u8; len];
        file.read_exact_at(&mut buf, offset)
            .with_context(|| format!("{}: reading {len} bytes at {offset}", path.display()))?;
        Ok(buf)
    }
}
