//! Checks a written dataset end to end (`dihgen validate`, `render --validate`): every shard
//! against its sidecar and the manifest, every sample against the schema, and every label
//! against physics and against the images it describes.
//!
//! What a sample must satisfy (tolerances are for float32 labels):
//! - **files**: the tar's size and SHA-256 are its sidecar's and the manifest's; the tar is
//!   intact; shard `s` holds the samples `s · samples_per_shard ..` in order, keyed `s%09d`, with
//!   the manifest's seed; the images have the intrinsics' size;
//! - **ranges**: intrinsics as a render config accepts them ([`check_intrinsics`]); the
//!   world-to-camera rotation orthonormal (within 1e-3; determinant +1, or −1 only in composites,
//!   whose flip mirrors the camera), last row `[0, 0, 0, 1]`, `camera_position = −Rᵀt` (1 mm);
//!   the camera above the floor and at most [`MAX_CAMERA_HEIGHT_M`] up;
//! - **keypoints**: `camera = world_to_camera · world` (1 mm); `pixel` its projection (0.01 px);
//!   visibility 0 exactly when the projection is outside the image or behind the camera (in
//!   composites also for a keypoint outside the original view that augmentation brought into
//!   the empty margin);
//! - **masks and depth**: mask values 0 or a person's `mask_id`; each person's `mask_area` and
//!   `bbox_mask` those of the mask; a person with a visible keypoint has mask pixels; depth under
//!   every mask pixel (in composites, whose sensor noise drops pixels, under at least half of
//!   those of a person of 100 pixels or more);
//!   the median depth under a person's mask within [`DEPTH_SLACK_M`] of its keypoints' depths;
//!   an EXR depth equal to the PNG depth (1 mm);
//! - **people**: a stature in [`STATURE_M`] (from bone lengths, so whatever the pose); no
//!   keypoint more than [`BELOW_FLOOR_M`] under the floor; an upright person's lower ankle at
//!   most [`STANDING_ANKLE_M`] above it, except in clips of [`AIRBORNE_CLASSES`] and users' own
//!   clips (class `user`), which may leave the floor;
//! - **folds and backgrounds**: a sample's people belong to its fold's characters and clips;
//!   a background's floor plane is unit and is the world floor seen from the sample's camera.

use std::collections::BTreeMap;
use std::fs;
use std::path::Path;

use anyhow::Result;
use glam::{Mat3, Mat4, Vec3};
use rayon::prelude::*;
use sha2::{Digest, Sha256};

use dihgen_types::bounds::check_intrinsics;
use dihgen_types::camera::in_image;
use dihgen_types::label::{keypoint_index, mask_bbox};
use dihgen_types::sample::SampleMeta;

use crate::clip::{AIRBORNE_CLASSES, USER_CLASS};
use crate::index::{decode_sample, scan_shard};
use crate::manifest::{sidecar_indices, FoldSummary, Manifest, MANIFEST_FILE};
use crate::shard::{
    check_mask_ids, hex, read_sidecar, shard_file_name, sidecar_file_name, ShardInfo,
};

/// Plausible human stature, meters (children of about 7 years to very tall adults).
pub const STATURE_M: [f32; 2] = [1.2, 2.2];
/// Height of the ankle joint above the sole, meters, added to the bone chain for a stature.
const ANKLE_HEIGHT_M: f32 = 0.08;
/// How far a keypoint may lie under the floor plane, meters (mocap foot sliding, a heel's skin).
pub const BELOW_FLOOR_M: f32 = 0.05;
/// How high the lower ankle of an upright, grounded person may be, meters.
pub const STANDING_ANKLE_M: f32 = 0.25;
/// Highest camera above the floor, meters (the render config's `camera.height` limit).
pub const MAX_CAMERA_HEIGHT_M: f32 = 5.0;
/// How far the median depth under a person's mask may lie outside its keypoints' depths, meters.
pub const DEPTH_SLACK_M: f32 = 0.6;
/// Problems kept in a report (all are counted).
const KEPT_PROBLEMS: usize = 200;

/// What [`validate_dataset`] looks at.
#[derive(Debug, Clone, Copy)]
pub struct Scope {
    /// Validate the shards `s` with `s % count == index` only (the shards one process of a split
    /// render wrote); `(0, 1)` is the whole dataset, which also checks for sidecars the manifest
    /// does not list.
    pub index: u64,
    pub count: u64,
}

impl Scope {
    /// Every shard.
    pub fn whole() -> Self {
        Self { index: 0, count: 1 }
    }

    fn holds(&self, shard: u64) -> bool {
        shard % self.count.max(1) == self.index
    }
}

/// One problem: where (a file, a member, a sample) and what.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    pub place: String,
    pub message: String,
}

impl std::fmt::Display for Problem {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}: {}", self.place, self.message)
    }
}

/// The outcome of [`validate_dataset`].
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Shards looked at, of the manifest's `shards_expected`.
    pub shards: u64,
    pub shards_expected: u64,
    pub samples: u64,
    pub people: u64,
    /// Number of problems found, and the first [`KEPT_PROBLEMS`] of them in dataset order.
    pub problem_count: u64,
    pub problems: Vec<Problem>,
}

impl Report {
    /// Whether no problem was found.
    pub fn is_valid(&self) -> bool {
        self.problem_count == 0
    }

    fn push(&mut self, problem: Problem) {
        self.problem_count += 1;
        if self.problems.len() < KEPT_PROBLEMS {
            self.problems.push(problem);
        }
    }
}

/// What the dataset as a whole says about its samples.
struct DatasetFacts {
    manifest: Manifest,
    /// Sample count of the run (`config.count`), if recorded.
    count: Option<u64>,
    composite: bool,
    /// Action class of each clip.
    classes: BTreeMap<String, String>,
}

/// Validates the dataset in `dir` (see the module documentation); `progress` is called with the
/// number of samples of each shard once it is checked. Only a dataset that cannot be opened at
/// all (no readable manifest) is an `Err`; everything else is a [`Problem`] in the report.
pub fn validate_dataset(
    dir: &Path,
    scope: Scope,
    progress: &(dyn Fn(u64) + Sync),
) -> Result<Report> {
    let manifest = Manifest::read(dir)?;
    let manifest_path = dir.join(MANIFEST_FILE).display().to_string();
    let mut report = Report {
        shards_expected: manifest.shards_expected,
        ..Default::default()
    };
    let problem = |message: String| Problem {
        place: manifest_path.clone(),
        message,
    };
    if scope.count <= 1 {
        let on_disk = sidecar_indices(dir, &manifest.name)?;
        for index in on_disk {
            if !manifest.shards.iter().any(|s| s.index == index) {
                report.push(problem(format!(
                    "{} is not listed (rerun the render with --resume to collect it)",
                    sidecar_file_name(&manifest.name, index)
                )));
            }
        }
        let samples: u64 = manifest.shards.iter().map(|s| s.samples).sum();
        if samples != manifest.totals.samples {
            report.push(problem(format!(
                "totals.samples is {}, but the listed shards hold {samples}",
                manifest.totals.samples
            )));
        }
    }
    for pair in manifest.shards.windows(2) {
        if pair[1].index <= pair[0].index {
            report.push(problem(format!(
                "shards are not listed in increasing index order ({} after {})",
                pair[1].index, pair[0].index
            )));
        }
    }
    let config = &manifest.config;
    let cx = DatasetFacts {
        count: config.get("count").and_then(|c| c.as_u64()),
        composite: config.get("composite").and_then(|c| c.as_bool()) == Some(true),
        classes: manifest
            .poses
            .iter()
            .map(|p| (p.clip.clone(), p.class.clone()))
            .collect(),
        manifest,
    };
    let listed: Vec<&ShardInfo> = cx
        .manifest
        .shards
        .iter()
        .filter(|s| scope.holds(s.index))
        .collect();
    let per_shard: Vec<(u64, u64, Vec<Problem>)> = listed
        .par_iter()
        .map(|info| {
            let out = check_shard(dir, info, &cx);
            progress(info.samples);
            out
        })
        .collect();
    for (samples, people, problems) in per_shard {
        report.shards += 1;
        report.samples += samples;
        report.people += people;
        for p in problems {
            report.push(p);
        }
    }
    Ok(report)
}

/// Checks one shard: its files, then each of its samples. Returns the samples and people read
/// and the problems found.
fn check_shard(dir: &Path, info: &ShardInfo, cx: &DatasetFacts) -> (u64, u64, Vec<Problem>) {
    let name = &cx.manifest.name;
    let mut problems = Vec::new();
    let path = dir.join(shard_file_name(name, info.index));
    let shown = path.display().to_string();
    let mut at = |place: &str, message: String| {
        problems.push(Problem {
            place: place.to_string(),
            message,
        })
    };
    if info.file != shard_file_name(name, info.index) {
        at(
            &dir.join(MANIFEST_FILE).display().to_string(),
            format!("shard {} is listed as {:?}", info.index, info.file),
        );
    }
    let sidecar_path = dir.join(sidecar_file_name(name, info.index));
    match read_sidecar(dir, name, info.index) {
        Ok(Some(s)) if s.shard == *info => {}
        Ok(Some(s)) => at(
            &sidecar_path.display().to_string(),
            format!(
                "describes {} ({} samples, {} bytes, SHA-256 {}), but the manifest lists {} \
                 samples, {} bytes, SHA-256 {}",
                s.shard.file,
                s.shard.samples,
                s.shard.bytes,
                s.shard.sha256,
                info.samples,
                info.bytes,
                info.sha256
            ),
        ),
        Ok(None) => at(
            &sidecar_path.display().to_string(),
            "is missing (the manifest lists its shard)".into(),
        ),
        Err(e) => at(&sidecar_path.display().to_string(), format!("{e:#}")),
    }
    let bytes = match fs::read(&path) {
        Ok(b) => b,
        Err(e) => {
            at(&shown, format!("cannot be read: {e}"));
            return (0, 0, problems);
        }
    };
    let sha = hex(&Sha256::digest(&bytes));
    if bytes.len() as u64 != info.bytes || sha != info.sha256 {
        at(
            &shown,
            format!(
                "{} bytes with SHA-256 {sha}, but its sidecar and the manifest say {} bytes with \
                 {} (a modified or damaged shard: render it again with --resume)",
                bytes.len(),
                info.bytes,
                info.sha256
            ),
        );
    }
    let (members, damage) = scan_shard(&path, &bytes);
    if let Some(e) = damage {
        at(&shown, format!("{e:#}"));
    }
    if members.len() as u64 != info.samples {
        at(
            &shown,
            format!(
                "holds {} intact samples, the manifest says {}",
                members.len(),
                info.samples
            ),
        );
    }
    let first = info.index * cx.manifest.samples_per_shard;
    let mut people = 0u64;
    for (i, m) in members.iter().enumerate() {
        let place = format!("{shown}: sample {}", m.key);
        let expected = first + i as u64;
        match decode_sample(&path, &bytes, m) {
            Err(e) => {
                // The error names the shard and the member already.
                let text = format!("{e:#}");
                let text = text.strip_prefix(&format!("{shown}: ")).unwrap_or(&text);
                at(&shown, text.to_string())
            }
            Ok(record) => {
                people += record.meta.people.len() as u64;
                let mut found = Vec::new();
                // decode_sample checked the labels, key and image sizes; the mask values remain.
                if let Err(e) = check_mask_ids(&record.meta, &record.mask) {
                    found.push(format!("{e:#}"));
                }
                if record.meta.index != expected || record.meta.key != format!("s{expected:09}") {
                    found.push(format!(
                        "is sample {} (key {}), expected sample {expected} at this place in \
                         shard {}",
                        record.meta.index, record.meta.key, info.index
                    ));
                }
                if cx.count.is_some_and(|c| record.meta.index >= c) {
                    found.push(format!(
                        "index {} is beyond the run's count {}",
                        record.meta.index,
                        cx.count.unwrap_or(0)
                    ));
                }
                if record.meta.seed != cx.manifest.seed {
                    found.push(format!(
                        "seed {} differs from the manifest's {}",
                        record.meta.seed, cx.manifest.seed
                    ));
                }
                found.extend(check_camera(&record.meta, cx.composite));
                found.extend(check_keypoints(&record.meta, cx.composite));
                found.extend(check_images(
                    &record.meta,
                    &record.depth_mm,
                    &record.mask,
                    record.depth_exr.as_deref(),
                    cx.composite,
                ));
                found.extend(check_people(&record.meta, &cx.classes));
                found.extend(check_fold(&record.meta, &cx.manifest.folds));
                for message in found {
                    at(&place, message);
                }
            }
        }
    }
    (members.len() as u64, people, problems)
}

/// The rotation rows, translation and bottom row of a row-major world-to-camera matrix.
fn split_pose(m: &[[f32; 4]; 4]) -> (Mat3, Vec3, [f32; 4]) {
    let r = Mat3::from_cols(
        Vec3::new(m[0][0], m[1][0], m[2][0]),
        Vec3::new(m[0][1], m[1][1], m[2][1]),
        Vec3::new(m[0][2], m[1][2], m[2][2]),
    );
    (r, Vec3::new(m[0][3], m[1][3], m[2][3]), m[3])
}

/// Intrinsics ranges, a rigid (or, in composites, mirrored) camera pose, the camera position and
/// height, and a background's floor seen from this camera.
fn check_camera(meta: &SampleMeta, composite: bool) -> Vec<String> {
    let mut out = Vec::new();
    if let Err(e) = check_intrinsics("intrinsics", &meta.intrinsics) {
        out.push(format!("{e:#}"));
    }
    let (r, t, bottom) = split_pose(&meta.world_to_camera);
    let gram = r * r.transpose();
    let off = (gram - Mat3::IDENTITY).to_cols_array();
    let worst = off.iter().fold(0f32, |a, v| a.max(v.abs()));
    let det = r.determinant();
    if worst > 1e-3 {
        out.push(format!(
            "world_to_camera's rotation is not orthonormal (R·Rᵀ differs from I by {worst:.2e})"
        ));
    } else if det < 0.0 && !composite {
        out.push("world_to_camera mirrors the world (determinant −1) in a dataset without composited flips".into());
    }
    let expected = [0.0, 0.0, 0.0, 1.0];
    if bottom
        .iter()
        .zip(expected)
        .any(|(v, e)| (v - e).abs() > 1e-5)
    {
        out.push(format!(
            "world_to_camera's last row is {bottom:?}, expected [0, 0, 0, 1]"
        ));
    }
    let centre = -(r.transpose() * t);
    let recorded = Vec3::from(meta.camera_position);
    if centre.distance(recorded) > 1e-3 {
        out.push(format!(
            "camera_position {recorded:?} is not the centre {centre:?} of world_to_camera"
        ));
    }
    if !(0.0..=MAX_CAMERA_HEIGHT_M).contains(&recorded.y) {
        out.push(format!(
            "the camera is {:.3} m above the floor, expected 0 to {MAX_CAMERA_HEIGHT_M} m",
            recorded.y
        ));
    }
    if let Some(bg) = &meta.background {
        let n = Vec3::new(bg.floor[0], bg.floor[1], bg.floor[2]);
        let world_up = r * Vec3::Y;
        let d = -world_up.dot(t);
        if (n.length() - 1.0).abs() > 1e-3 {
            out.push(format!(
                "background floor normal {n:?} is not a unit vector"
            ));
        } else if n.distance(world_up) > 1e-3 || (bg.floor[3] - d).abs() > 1e-2 {
            out.push(format!(
                "background floor {:?} is not the world floor y = 0 seen from the camera \
                 ([{:.4}, {:.4}, {:.4}, {d:.4}])",
                bg.floor, world_up.x, world_up.y, world_up.z
            ));
        }
    }
    out
}

/// Every keypoint's camera coordinates, pixel and visibility agree with the camera.
fn check_keypoints(meta: &SampleMeta, composite: bool) -> Vec<String> {
    let mut out = Vec::new();
    let m = Mat4::from_cols_array_2d(&meta.world_to_camera).transpose();
    let k = meta.intrinsics;
    for (p, person) in meta.people.iter().enumerate() {
        for kp in &person.keypoints {
            let at = format!("person {p} keypoint {}", kp.name);
            let c = m.transform_point3(Vec3::from(kp.world));
            let recorded = Vec3::from(kp.camera);
            if c.distance(recorded) > 1e-3 {
                out.push(format!(
                    "{at}: camera {recorded:?} is not world_to_camera · world = {c:?}"
                ));
                continue;
            }
            if recorded.z <= 1e-6 {
                if kp.visibility != 0 {
                    out.push(format!(
                        "{at}: behind the camera but visibility {}",
                        kp.visibility
                    ));
                }
                continue;
            }
            let q = k.project(recorded);
            let err = (q[0] - kp.pixel[0]).abs().max((q[1] - kp.pixel[1]).abs());
            let tol = 0.01 + 1e-5 * q[0].abs().max(q[1].abs());
            if err > tol {
                out.push(format!(
                    "{at}: pixel {:?} is not the projection {q:?} of its camera coordinates",
                    kp.pixel
                ));
            }
            let inside = in_image(kp.pixel, k.width, k.height);
            // A composite's rotation or crop can bring a keypoint that was outside the camera's
            // view into the output's empty margin: it stays 0, as there is no image of it.
            let margin = composite && inside && kp.visibility == 0;
            if inside != (kp.visibility > 0) && !margin {
                out.push(format!(
                    "{at}: visibility {} but the pixel {:?} is {} the {}×{} image",
                    kp.visibility,
                    kp.pixel,
                    if inside { "inside" } else { "outside" },
                    k.width,
                    k.height
                ));
            }
        }
    }
    out
}

/// Masks, mask statistics and depth agree with the people and with each other.
fn check_images(
    meta: &SampleMeta,
    depth_mm: &[u16],
    mask: &[u8],
    exr: Option<&[f32]>,
    composite: bool,
) -> Vec<String> {
    let mut out = Vec::new();
    let w = meta.intrinsics.width;
    if depth_mm.len() != mask.len() {
        return out;
    }
    for (p, person) in meta.people.iter().enumerate() {
        let (bbox, area) = mask_bbox(mask, w, person.mask_id);
        if area != person.mask_area {
            out.push(format!(
                "person {p}: mask_area is {}, the mask has {area} pixels of id {}",
                person.mask_area, person.mask_id
            ));
        }
        if bbox != person.bbox_mask {
            out.push(format!(
                "person {p}: bbox_mask is {:?}, the mask's is {bbox:?}",
                person.bbox_mask
            ));
        }
        let visible = person
            .keypoints
            .iter()
            .filter(|k| k.visibility == 2)
            .count();
        if area == 0 && visible > 0 {
            out.push(format!(
                "person {p} has {visible} visible keypoints but no mask pixel (id {})",
                person.mask_id
            ));
        }
        if area == 0 {
            continue;
        }
        let mut depths: Vec<u16> = mask
            .iter()
            .zip(depth_mm)
            .filter(|(m, d)| **m == person.mask_id && **d > 0)
            .map(|(_, d)| *d)
            .collect();
        let with_depth = depths.len() as u32;
        // Sensor noise drops a fraction of a composite's silhouette; on a sliver of a few
        // pixels that fraction may be anything.
        let needed = match composite {
            false => area,
            true if area >= 100 => area.div_ceil(2),
            true => 0,
        };
        if with_depth < needed {
            out.push(format!(
                "person {p}: {} of its {area} mask pixels have no depth",
                area - with_depth
            ));
        }
        if depths.is_empty() {
            continue;
        }
        let mid = depths.len() / 2;
        let median = *depths.select_nth_unstable(mid).1 as f32 / 1000.0;
        let zs = person.keypoints.iter().map(|k| k.camera[2]);
        let near = zs.clone().fold(f32::INFINITY, f32::min);
        let far = zs.fold(f32::NEG_INFINITY, f32::max);
        if median < near - DEPTH_SLACK_M || median > far + DEPTH_SLACK_M {
            out.push(format!(
                "person {p}: median depth under its mask is {median:.3} m, but its keypoints lie \
                 {near:.3}–{far:.3} m from the camera"
            ));
        }
    }
    if let Some(exr) = exr {
        let bad = exr
            .iter()
            .zip(depth_mm)
            .position(|(&e, &d)| (e * 1000.0 - d as f32).abs() > 1.0 && d != u16::MAX);
        if let Some(i) = bad {
            out.push(format!(
                "EXR depth {} m differs from PNG depth {} mm at pixel ({}, {})",
                exr[i],
                depth_mm[i],
                i as u32 % w,
                i as u32 / w
            ));
        }
    }
    out
}

/// The world position of keypoint `name` of a person.
fn world(person: &dihgen_types::sample::Person, name: &str) -> Vec3 {
    let i = keypoint_index(name).expect("a DIH keypoint name");
    Vec3::from(person.keypoints[i].world)
}

/// A person's stature from its bone lengths, whatever the pose: mean leg (ankle–knee–hip), hip
/// centre to neck, neck to head, head to head top, and the ankle's height above the sole.
pub fn stature(person: &dihgen_types::sample::Person) -> f32 {
    let w = |n: &str| world(person, n);
    let leg = |side: &str| {
        w(&format!("{side}Ankle")).distance(w(&format!("{side}Knee")))
            + w(&format!("{side}Knee")).distance(w(&format!("{side}Hip")))
    };
    let hips = (w("LeftHip") + w("RightHip")) * 0.5;
    (leg("Left") + leg("Right")) * 0.5
        + hips.distance(w("Neck"))
        + w("Neck").distance(w("Head"))
        + w("Head").distance(w("HeadTop"))
        + ANKLE_HEIGHT_M
}

/// Plausible stature; nothing under the floor; upright people of grounded clips on it.
fn check_people(meta: &SampleMeta, classes: &BTreeMap<String, String>) -> Vec<String> {
    let mut out = Vec::new();
    for (p, person) in meta.people.iter().enumerate() {
        let s = stature(person);
        if !(STATURE_M[0]..=STATURE_M[1]).contains(&s) {
            out.push(format!(
                "person {p} ({}, clip {} frame {}): stature {s:.2} m from its bone lengths, \
                 expected {}–{} m",
                person.character, person.clip, person.frame, STATURE_M[0], STATURE_M[1]
            ));
            continue;
        }
        let lowest = person
            .keypoints
            .iter()
            .min_by(|a, b| a.world[1].total_cmp(&b.world[1]))
            .expect("17 keypoints");
        if lowest.world[1] < -BELOW_FLOOR_M {
            out.push(format!(
                "person {p} ({}, clip {} frame {}): keypoint {} is {:.3} m under the floor",
                person.character, person.clip, person.frame, lowest.name, -lowest.world[1]
            ));
        }
        let class = classes.get(&person.clip).map(String::as_str);
        let may_leave = class.is_none_or(|c| c == USER_CLASS || AIRBORNE_CLASSES.contains(&c));
        let ankle = world(person, "LeftAnkle")
            .y
            .min(world(person, "RightAnkle").y);
        let upright = world(person, "HeadTop").y - ankle >= 0.85 * (s - ANKLE_HEIGHT_M);
        if !may_leave && upright && ankle > STANDING_ANKLE_M {
            out.push(format!(
                "person {p} ({}, clip {} frame {}, class {}): stands upright with its lower \
                 ankle {ankle:.3} m above the floor, expected at most {STANDING_ANKLE_M} m",
                person.character,
                person.clip,
                person.frame,
                class.unwrap_or(USER_CLASS)
            ));
        }
    }
    out
}

/// A sample's people are of its fold's characters and clips (identity-disjoint folds).
fn check_fold(meta: &SampleMeta, folds: &[FoldSummary]) -> Vec<String> {
    let mut out = Vec::new();
    if folds.is_empty() {
        return out;
    }
    let Some(fold) = meta.fold else {
        out.push("has no fold, but the manifest records folds".into());
        return out;
    };
    let Some(summary) = folds.iter().find(|f| f.name == fold) else {
        out.push(format!("fold {fold} is not among the manifest's folds"));
        return out;
    };
    for (p, person) in meta.people.iter().enumerate() {
        let known =
            |list: &[String], id: &str| list.binary_search_by(|s| s.as_str().cmp(id)).is_ok();
        if !known(&summary.characters, &person.character) {
            out.push(format!(
                "person {p}: character {} is not one of fold {fold}'s",
                person.character
            ));
        }
        if !known(&summary.clips, &person.clip) {
            out.push(format!(
                "person {p}: clip {} is not one of fold {fold}'s",
                person.clip
            ));
        }
    }
    out
}

/// One line on what a report covers and whether it found problems.
pub fn describe(report: &Report) -> String {
    format!(
        "{} shards (of {} expected), {} samples, {} people: {}",
        report.shards,
        report.shards_expected,
        report.samples,
        report.people,
        match report.problem_count {
            0 => "valid".to_string(),
            1 => "1 problem".to_string(),
            n => format!("{n} problems"),
        }
    )
}

/// An error for a report with problems: the dataset, the summary and the first `shown` problems.
pub fn ensure_valid(dir: &Path, report: &Report, shown: usize) -> Result<()> {
    if report.is_valid() {
        return Ok(());
    }
    let mut text = String::new();
    for p in report.problems.iter().take(shown) {
        text.push_str(&format!("\n  {p}"));
    }
    let more = report.problem_count.saturating_sub(shown as u64);
    if more > 0 {
        text.push_str(&format!("\n  ... and {more} more"));
    }
    Err(anyhow::anyhow!(
        "{} is not a valid dataset: {}{text}",
        dir.display(),
        describe(report)
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    use dihgen_types::camera::{Camera, Intrinsics};
    use dihgen_types::label::project;
    use dihgen_types::sample::{Person, SampleMeta, SCHEMA};

    /// World keypoints of a 1.75 m person standing at the origin, facing +z.
    fn standing() -> [Vec3; 17] {
        let mut k = [Vec3::ZERO; 17];
        let at = |x: f32, y: f32| Vec3::new(x, y, 0.0);
        k[0] = at(0.0, 1.48);
        k[1] = at(0.0, 1.60);
        k[2] = at(0.0, 1.75);
        for (s, base) in [(1.0, 3), (-1.0, 9)] {
            k[base] = at(s * 0.1, 0.95);
            k[base + 1] = at(s * 0.1, 0.52);
            k[base + 2] = at(s * 0.1, 0.08);
            k[base + 3] = at(s * 0.2, 1.45);
            k[base + 4] = at(s * 0.25, 1.15);
            k[base + 5] = at(s * 0.27, 0.88);
        }
        k[15] = Vec3::new(0.03, 1.63, 0.08);
        k[16] = Vec3::new(-0.03, 1.63, 0.08);
        k
    }

    fn meta_of(world: &[Vec3; 17]) -> SampleMeta {
        let camera = Camera::look_at(
            Intrinsics::kinect_v2(),
            Vec3::new(0.3, 1.2, 3.0),
            Vec3::new(0.0, 1.0, 0.0),
        );
        let person = Person {
            mask_id: 1,
            character: "c".into(),
            character_params: None,
            clip: "walk_001".into(),
            frame: 0,
            mirrored: false,
            keypoints: project(&camera, world),
            bbox_keypoints: [0.0; 4],
            bbox_mask: [0.0; 4],
            mask_area: 0,
        };
        SampleMeta {
            schema: SCHEMA,
            key: "s000000000".into(),
            index: 0,
            seed: 1,
            intrinsics: camera.intrinsics,
            world_to_camera: camera.world_to_camera_rows(),
            camera_position: camera.position().to_array(),
            people: vec![person],
            props: Vec::new(),
            fold: None,
            background: None,
        }
    }

    fn classes() -> BTreeMap<String, String> {
        [("walk_001".to_string(), "walk".to_string())].into()
    }

    #[test]
    fn a_consistent_sample_passes_the_label_checks() {
        let meta = meta_of(&standing());
        assert_eq!(check_camera(&meta, false), Vec::<String>::new());
        assert_eq!(check_keypoints(&meta, false), Vec::<String>::new());
        assert_eq!(check_people(&meta, &classes()), Vec::<String>::new());
        let s = stature(&meta.people[0]);
        assert!((s - 1.75).abs() < 0.05, "{s}");
    }

    #[test]
    fn a_sheared_or_displaced_camera_is_named() {
        let mut meta = meta_of(&standing());
        meta.world_to_camera[0][1] += 0.1;
        let found = check_camera(&meta, false);
        assert!(found[0].contains("not orthonormal"), "{found:?}");
        let mut meta = meta_of(&standing());
        meta.camera_position[1] = -1.0;
        let found = check_camera(&meta, false).join("; ");
        assert!(found.contains("not the centre"), "{found}");
        assert!(found.contains("-1.000 m above the floor"), "{found}");
        // A mirrored camera (x → −x) is a composite's flip, nothing else's.
        let mut meta = meta_of(&standing());
        meta.world_to_camera[0] = meta.world_to_camera[0].map(|v| -v);
        assert!(check_camera(&meta, true).is_empty());
        assert!(check_camera(&meta, false)[0].contains("determinant"));
    }

    #[test]
    fn keypoints_must_agree_with_the_camera() {
        let mut meta = meta_of(&standing());
        meta.people[0].keypoints[4].pixel[0] += 0.5;
        meta.people[0].keypoints[7].camera[2] += 0.01;
        meta.people[0].keypoints[8].visibility = 0;
        let found = check_keypoints(&meta, false);
        assert_eq!(found.len(), 3, "{found:?}");
        assert!(found[0].contains("LeftKnee: pixel"), "{found:?}");
        assert!(found[1].contains("LeftElbow: camera"), "{found:?}");
        assert!(
            found[2].contains("LeftWrist: visibility 0 but the pixel"),
            "{found:?}"
        );
    }

    #[test]
    fn implausible_people_are_named_with_their_clip() {
        // Twice as tall.
        let giant = standing().map(|p| p * 2.0);
        let found = check_people(&meta_of(&giant), &classes());
        assert!(found[0].contains("stature 3.42 m"), "{found:?}");
        // Floating 0.5 m above the floor while walking; a jump may.
        let lifted = standing().map(|p| p + Vec3::Y * 0.5);
        let found = check_people(&meta_of(&lifted), &classes());
        assert!(
            found[0].contains("lower ankle 0.580 m above the floor"),
            "{found:?}"
        );
        let jump = [("walk_001".to_string(), "jump".to_string())].into();
        assert!(check_people(&meta_of(&lifted), &jump).is_empty());
        // Sunk into the floor.
        let sunk = standing().map(|p| p - Vec3::Y * 0.2);
        let found = check_people(&meta_of(&sunk), &classes());
        assert!(found[0].contains("0.120 m under the floor"), "{found:?}");
    }

    #[test]
    fn masks_and_depth_must_agree_with_the_people() {
        let meta = meta_of(&standing());
        let k = meta.intrinsics;
        let n = (k.width * k.height) as usize;
        let mut mask = vec![0u8; n];
        let mut depth = vec![0u16; n];
        let at = |u: u32, v: u32| (v * k.width + u) as usize;
        for v in 100..300 {
            for u in 200..260 {
                mask[at(u, v)] = 1;
                depth[at(u, v)] = 3000;
            }
        }
        let mut meta = meta;
        let (bbox, area) = mask_bbox(&mask, k.width, 1);
        meta.people[0].bbox_mask = bbox;
        meta.people[0].mask_area = area;
        assert_eq!(
            check_images(&meta, &depth, &mask, None, false),
            Vec::<String>::new()
        );
        // A hole in the depth under the mask, a wrong area, an EXR that disagrees.
        depth[at(210, 150)] = 0;
        meta.people[0].mask_area += 1;
        let mut exr: Vec<f32> = depth.iter().map(|&d| d as f32 / 1000.0).collect();
        exr[at(220, 150)] = 2.0;
        let found = check_images(&meta, &depth, &mask, Some(&exr), false);
        assert_eq!(found.len(), 3, "{found:?}");
        assert!(
            found[0].contains("mask_area is 12001, the mask has 12000"),
            "{found:?}"
        );
        assert!(
            found[1].contains("1 of its 12000 mask pixels have no depth"),
            "{found:?}"
        );
        assert!(
            found[2].contains("EXR depth 2 m differs from PNG depth 3000 mm"),
            "{found:?}"
        );
        // Composites may drop up to half of the silhouette's depth (sensor noise).
        meta.people[0].mask_area -= 1;
        assert!(check_images(&meta, &depth, &mask, None, true).is_empty());
        // An empty mask for a person with visible keypoints.
        let empty = vec![0u8; n];
        let found = check_images(&meta, &depth, &empty, None, false).join("; ");
        assert!(
            found.contains("visible keypoints but no mask pixel"),
            "{found}"
        );
    }

    #[test]
    fn a_written_dataset_validates_and_damage_is_named_by_file() {
        let tmp = tempfile::tempdir().unwrap();
        let dir = tmp.path();
        dihgen_testkit::synthetic::write_dataset(dir, "d", 7, 6, 4);
        let seen = std::sync::atomic::AtomicU64::new(0);
        let count = |n| {
            seen.fetch_add(n, std::sync::atomic::Ordering::Relaxed);
        };
        let report = validate_dataset(dir, Scope::whole(), &count).unwrap();
        assert!(report.is_valid(), "{:?}", report.problems);
        assert_eq!((report.shards, report.samples), (2, 6));
        assert_eq!(seen.into_inner(), 6);
        // Shard 1 only, as process 1 of 2 wrote it.
        let half = validate_dataset(dir, Scope { index: 1, count: 2 }, &|_| {}).unwrap();
        assert_eq!((half.shards, half.samples), (1, 2));

        // A flipped byte inside shard 0's first PNG.
        let shard = dir.join("d-000000.tar");
        let mut bytes = fs::read(&shard).unwrap();
        bytes[600] ^= 0x40;
        fs::write(&shard, &bytes).unwrap();
        // A sidecar that lists another sample count.
        let sidecar = dir.join("d-000001.json");
        let text = fs::read_to_string(&sidecar).unwrap();
        let changed = text.replacen("\"samples\": 2", "\"samples\": 3", 1);
        assert_ne!(changed, text);
        fs::write(&sidecar, changed).unwrap();
        let report = validate_dataset(dir, Scope::whole(), &|_| {}).unwrap();
        let all: Vec<String> = report.problems.iter().map(|p| p.to_string()).collect();
        let text = all.join("\n");
        assert!(
            all.iter()
                .any(|p| p.contains("d-000000.tar: ") && p.contains("SHA-256")),
            "{text}"
        );
        assert!(
            all.iter()
                .any(|p| p.contains("d-000001.json: describes d-000001.tar (3 samples")),
            "{text}"
        );
        assert!(
            describe(&report).ends_with("problems"),
            "{}",
            describe(&report)
        );
        let err = ensure_valid(dir, &report, 1).unwrap_err().to_string();
        assert!(
            err.contains("is not a valid dataset") && err.contains("more"),
            "{err}"
        );
    }
}
