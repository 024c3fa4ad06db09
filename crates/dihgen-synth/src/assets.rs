//! The inputs of a render run: characters and motion clips, from files or the embedded defaults.

use std::path::{Path, PathBuf};
use std::sync::Arc;

use anyhow::{Context, Result};
use rayon::prelude::*;

use dihgen_format::clip::ClipMeta;

use crate::bvh::Bvh;
use crate::character::Character;
use crate::plausible;

/// Files and folder contents compiled into the binary (see build.rs).
pub mod embedded {
    include!(concat!(env!("OUT_DIR"), "/embedded.rs"));
}

/// Expands files and folders into a sorted list of files with one of `exts`.
pub(crate) fn expand(paths: &[PathBuf], exts: &[&str]) -> Result<Vec<PathBuf>> {
    let wanted = |p: &Path| {
        p.extension()
            .and_then(|e| e.to_str())
            .is_some_and(|e| exts.contains(&e))
    };
    let mut out = Vec::new();
    for p in paths {
        if p.is_dir() {
            let mut files: Vec<PathBuf> = std::fs::read_dir(p)
                .with_context(|| format!("cannot list folder {}", p.display()))?
                .filter_map(|e| e.ok().map(|e| e.path()))
                .filter(|f| wanted(f))
                .collect();
            files.sort();
            anyhow::ensure!(
                !files.is_empty(),
                "folder {} has no {} files",
                p.display(),
                exts.join("/")
            );
            out.extend(files);
        } else if p.is_file() {
            out.push(p.clone());
        } else {
            anyhow::bail!("{} does not exist", p.display());
        }
    }
    Ok(out)
}

/// A character with the build parameters its glTF file records.
pub struct CastMember {
    pub character: Character,
    /// The scene `extras` written by `dihgen character build` (macro sliders, outfit), without
    /// the id; `None` for characters made elsewhere.
    pub params: Option<serde_json::Value>,
}

/// The build parameters in the first scene's `extras` of a glTF file's JSON (or `.glb` bytes).
pub fn gltf_params(bytes: &[u8]) -> Option<serde_json::Value> {
    let gltf = gltf::Gltf::from_slice_without_validation(bytes).ok()?;
    let raw = gltf
        .document
        .scenes()
        .next()?
        .extras()
        .as_ref()?
        .get()
        .to_string();
    let mut extras: serde_json::Map<String, serde_json::Value> = serde_json::from_str(&raw).ok()?;
    extras.remove("dihgen_character");
    (!extras.is_empty()).then_some(serde_json::Value::Object(extras))
}

/// Loads characters with their build parameters, or the embedded defaults when `paths` is empty.
pub fn cast(paths: &[PathBuf]) -> Result<Vec<CastMember>> {
    if paths.is_empty() {
        anyhow::ensure!(
            !embedded::CHARACTERS.is_empty(),
            "this dihgen was built without default characters"
        );
        // Parsed and checked in parallel; the first error in order wins.
        let cast: Vec<Result<CastMember>> = embedded::CHARACTERS
            .par_iter()
            .map(|(id, bytes)| {
                let character = Character::from_glb(bytes, id)
                    .and_then(|c| plausible::check_body(&c).map(|()| c))
                    .with_context(|| format!("embedded character {id}"))?;
                Ok(CastMember {
                    character,
                    params: gltf_params(bytes),
                })
            })
            .collect();
        return cast.into_iter().collect();
    }
    let cast: Vec<Result<CastMember>> = expand(paths, &["glb", "gltf"])?
        .par_iter()
        .map(|p| {
            let bytes = std::fs::read(p).with_context(|| format!("cannot read {}", p.display()))?;
            let character = Character::from_file_bytes(&bytes, p)?;
            plausible::check_body(&character)
                .with_context(|| format!("{} is not a plausible body", p.display()))?;
            Ok(CastMember {
                character,
                params: gltf_params(&bytes),
            })
        })
        .collect();
    cast.into_iter().collect()
}

/// Loads characters from paths, or the embedded defaults when `paths` is empty.
pub fn characters(paths: &[PathBuf]) -> Result<Vec<Character>> {
    Ok(cast(paths)?.into_iter().map(|m| m.character).collect())
}

/// A motion clip with its identifier (the file stem) and its sidecar (class, supports, distinct
/// frames; [`ClipMeta::user`] for a BVH file without one).
pub struct Clip {
    pub id: String,
    /// The file it was read from (`<id>.bvh (embedded)` for the default clips), for messages.
    pub source: String,
    pub bvh: Arc<Bvh>,
    pub meta: ClipMeta,
}

/// Loads motion clips from paths, or the embedded defaults when `paths` is empty. A file
/// `<stem>.json` next to `<stem>.bvh` is its sidecar.
pub fn clips(paths: &[PathBuf]) -> Result<Vec<Clip>> {
    if paths.is_empty() {
        anyhow::ensure!(
            !embedded::MOTIONS.is_empty(),
            "this dihgen was built without default motions"
        );
        // Parsed in parallel (most of a default run's start-up); the first error in order wins.
        let clips: Vec<Result<Clip>> = embedded::MOTIONS
            .par_iter()
            .map(|(id, bytes, side)| {
                let text = std::str::from_utf8(bytes)
                    .with_context(|| format!("embedded clip {id} is not UTF-8"))?;
                let meta = match side {
                    Some(b) => ClipMeta::parse(b, &format!("{id}.json (embedded)"))?,
                    None => ClipMeta::user(),
                };
                let source = format!("{id}.bvh (embedded)");
                Ok(Clip {
                    id: id.to_string(),
                    bvh: Arc::new(Bvh::parse(text, &source)?),
                    source,
                    meta,
                })
            })
            .collect();
        return clips.into_iter().collect();
    }
    let clips: Vec<Result<Clip>> = expand(paths, &["bvh"])?
        .par_iter()
        .map(|p| {
            let id = p
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default();
            let side = p.with_extension("json");
            let meta = match std::fs::read(&side) {
                Ok(bytes) => ClipMeta::parse(&bytes, &side.display().to_string())?,
                Err(e) if e.kind() == std::io::ErrorKind::NotFound => ClipMeta::user(),
                Err(e) => {
                    return Err(e).with_context(|| format!("reading {}", side.display()));
                }
            };
            Ok(Clip {
                id,
                source: p.display().to_string(),
                bvh: Arc::new(Bvh::load(p)?),
                meta,
            })
        })
        .collect();
    clips.into_iter().collect()
}
