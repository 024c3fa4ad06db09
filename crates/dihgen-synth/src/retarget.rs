//! Retargeting of a BVH clip onto a character skeleton.
//!
//! **Matching.** Joints are matched by name through [`ALIASES`], which maps the names of each
//! known [`Naming`] to canonical CMU cgspeed names. The naming of each side (the BVH and the
//! character) is detected once, as the naming whose table knows the most of its joint names, so
//! that colliding names (3dsMax-friendly `LeftShoulder` is the cgspeed upper arm `LeftArm`) are
//! resolved per skeleton, never per joint. Names compare case-insensitively, after dropping a
//! namespace prefix up to the last `:` (`mixamorig:Hips`).
//!
//! **Rotations.** Every posed character joint gets a world rotation change `Q` (posed joint-to-world
//! = `T(p) * Q * bind_world` without its translation), so bind rotations of any kind are carried
//! along unchanged. For a matched joint `a` with source joint `s`:
//! `Q_a = F_a * S_s * C_a`, where `S_s` is the source joint's world rotation (identity in the BVH
//! zero pose), `C_a` a constant rest correction that turns the character's bind directions into
//! the source's zero-pose directions, and `F_a` a per-frame fix (identity unless the source has
//! joints between `s` and its matched children that the character lacks).
//! - Bones: a bone goes from `a` to each matched joint `b` whose nearest matched ancestor is `a`.
//!   Bones of zero length in the source or character (CMU's `LHipJoint`, `LeftShoulder`, ... sit on
//!   their parent) carry no direction; for the rest correction they are replaced by the bones from
//!   `a` to the next matched descendants, so e.g. `Hips` is aligned by the directions to both hips
//!   and the spine.
//! - `C_a` is the rotation that best maps the character's bind directions onto the source's rest
//!   directions: the shortest arc for one direction (or several collinear ones), otherwise the
//!   weighted least-squares rotation (Kabsch problem, solved with Horn's unit-quaternion method),
//!   each direction weighted by the character's bone length so that the error at the bone ends is
//!   minimised.
//! - `F_a` maps `S_s * C_a` applied to the bind directions of `a`'s own non-degenerate bones onto
//!   the source's directions in that frame, with the same solver. With one such bone the bone's
//!   direction then equals the source's exactly.
//! - Joints without a usable bone (leaves such as `Head`, `LThumb`) use the rest correction of
//!   their nearest matched ancestor: they keep their bind orientation relative to the parent bone
//!   and then follow the source joint's world rotation change.
//! - Unmatched character joints inherit their parent's `Q` (identity above the hips).
//!
//! **Translation.** The character's hips follow the source hips scaled by the ratio of leg lengths
//! (hip-to-knee plus knee-to-ankle, averaged over both legs, character over source). Joints above
//! the hips move with them without rotating. **Grounding:** one vertical offset per clip, chosen so
//! that over the whole clip the lowest foot joint (ankle or toe) relative to its own bind height
//! touches that bind height: at some frame one foot joint is exactly at its bind height and no
//! foot joint ever goes below it. Jumps keep their airtime; the horizontal path is the source's,
//! scaled.

use std::sync::Arc;

use anyhow::{bail, Result};
use glam::{Mat4, Quat, Vec3};

use crate::bvh::Bvh;
use crate::character::{Pose, Skeleton};

/// A joint naming convention of CMU-derived skeletons.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Naming {
    /// The cgspeed BVH conversion (`01_01.bvh`), also used by MakeHuman's `cmu_mb` rig (which
    /// calls the finger joints `LeftHandFinger1`/`RightHandFinger1`).
    Cgspeed,
    /// The "3dsMax-friendly" BVH conversion (`131_01.bvh`).
    Max3ds,
    /// The "Daz-friendly" BVH conversion (`hip`, `abdomen`, `chest`, `lThigh`, `rShldr`, ...).
    Daz,
    /// Mixamo rigs (`mixamorig:Hips`, `Spine`, `Spine1`, `Spine2`, ...; the prefix is optional).
    Mixamo,
}

/// Detection order: on equal scores the earlier naming wins.
const NAMINGS: [Naming; 4] = [Naming::Cgspeed, Naming::Max3ds, Naming::Daz, Naming::Mixamo];

/// Name aliases: (naming, name in that naming, canonical cgspeed name). The canonical set is
/// the 31 joints of the cgspeed CMU skeleton.
pub(crate) const ALIASES: &[(Naming, &str, &str)] = &[
    (Naming::Cgspeed, "Hips", "Hips"),
    (Naming::Cgspeed, "LHipJoint", "LHipJoint"),
    (Naming::Cgspeed, "LeftUpLeg", "LeftUpLeg"),
    (Naming::Cgspeed, "LeftLeg", "LeftLeg"),
    (Naming::Cgspeed, "LeftFoot", "LeftFoot"),
    (Naming::Cgspeed, "LeftToeBase", "LeftToeBase"),
    (Naming::Cgspeed, "RHipJoint", "RHipJoint"),
    (Naming::Cgspeed, "RightUpLeg", "RightUpLeg"),
    (Naming::Cgspeed, "RightLeg", "RightLeg"),
    (Naming::Cgspeed, "RightFoot", "RightFoot"),
    (Naming::Cgspeed, "RightToeBase", "RightToeBase"),
    (Naming::Cgspeed, "LowerBack", "LowerBack"),
    (Naming::Cgspeed, "Spine", "Spine"),
    (Naming::Cgspeed, "Spine1", "Spine1"),
    (Naming::Cgspeed, "Neck", "Neck"),
    (Naming::Cgspeed, "Neck1", "Neck1"),
    (Naming::Cgspeed, "Head", "Head"),
    (Naming::Cgspeed, "LeftShoulder", "LeftShoulder"),
    (Naming::Cgspeed, "LeftArm", "LeftArm"),
    (Naming::Cgspeed, "LeftForeArm", "LeftForeArm"),
    (Naming::Cgspeed, "LeftHand", "LeftHand"),
    (Naming::Cgspeed, "LeftFingerBase", "LeftFingerBase"),
    (Naming::Cgspeed, "LFingers", "LFingers"),
    (Naming::Cgspeed, "LeftHandFinger1", "LFingers"),
    (Naming::Cgspeed, "LThumb", "LThumb"),
    (Naming::Cgspeed, "RightShoulder", "RightShoulder"),
    (Naming::Cgspeed, "RightArm", "RightArm"),
    (Naming::Cgspeed, "RightForeArm", "RightForeArm"),
    (Naming::Cgspeed, "RightHand", "RightHand"),
    (Naming::Cgspeed, "RightFingerBase", "RightFingerBase"),
    (Naming::Cgspeed, "RFingers", "RFingers"),
    (Naming::Cgspeed, "RightHandFinger1", "RFingers"),
    (Naming::Cgspeed, "RThumb", "RThumb"),
    (Naming::Max3ds, "Hips", "Hips"),
    (Naming::Max3ds, "LHipJoint", "LHipJoint"),
    (Naming::Max3ds, "LeftHip", "LeftUpLeg"),
    (Naming::Max3ds, "LeftKnee", "LeftLeg"),
    (Naming::Max3ds, "LeftAnkle", "LeftFoot"),
    (Naming::Max3ds, "LeftToe", "LeftToeBase"),
    (Naming::Max3ds, "RHipJoint", "RHipJoint"),
    (Naming::Max3ds, "RightHip", "RightUpLeg"),
    (Naming::Max3ds, "RightKnee", "RightLeg"),
    (Naming::Max3ds, "RightAnkle", "RightFoot"),
    (Naming::Max3ds, "RightToe", "RightToeBase"),
    (Naming::Max3ds, "lowerback", "LowerBack"),
    (Naming::Max3ds, "Chest", "Spine"),
    (Naming::Max3ds, "Chest2", "Spine1"),
    (Naming::Max3ds, "lowerneck", "Neck"),
    (Naming::Max3ds, "Neck", "Neck1"),
    (Naming::Max3ds, "Head", "Head"),
    (Naming::Max3ds, "LeftCollar", "LeftShoulder"),
    (Naming::Max3ds, "LeftShoulder", "LeftArm"),
    (Naming::Max3ds, "LeftElbow", "LeftForeArm"),
    (Naming::Max3ds, "LeftWrist", "LeftHand"),
    (Naming::Max3ds, "lhand", "LeftFingerBase"),
    (Naming::Max3ds, "LFingers", "LFingers"),
    (Naming::Max3ds, "LThumb", "LThumb"),
    (Naming::Max3ds, "RightCollar", "RightShoulder"),
    (Naming::Max3ds, "RightShoulder", "RightArm"),
    (Naming::Max3ds, "RightElbow", "RightForeArm"),
    (Naming::Max3ds, "RightWrist", "RightHand"),
    (Naming::Max3ds, "rhand", "RightFingerBase"),
    (Naming::Max3ds, "RFingers", "RFingers"),
    (Naming::Max3ds, "RThumb", "RThumb"),
    (Naming::Daz, "hip", "Hips"),
    (Naming::Daz, "lButtock", "LHipJoint"),
    (Naming::Daz, "lThigh", "LeftUpLeg"),
    (Naming::Daz, "lShin", "LeftLeg"),
    (Naming::Daz, "lFoot", "LeftFoot"),
    (Naming::Daz, "lToe", "LeftToeBase"),
    (Naming::Daz, "rButtock", "RHipJoint"),
    (Naming::Daz, "rThigh", "RightUpLeg"),
    (Naming::Daz, "rShin", "RightLeg"),
    (Naming::Daz, "rFoot", "RightFoot"),
    (Naming::Daz, "rToe", "RightToeBase"),
    (Naming::Daz, "abdomen", "Spine"),
    (Naming::Daz, "chest", "Spine1"),
    (Naming::Daz, "neck", "Neck"),
    (Naming::Daz, "head", "Head"),
    (Naming::Daz, "lCollar", "LeftShoulder"),
    (Naming::Daz, "lShldr", "LeftArm"),
    (Naming::Daz, "lForeArm", "LeftForeArm"),
    (Naming::Daz, "lHand", "LeftHand"),
    (Naming::Daz, "lThumb1", "LThumb"),
    (Naming::Daz, "lIndex1", "LFingers"),
    (Naming::Daz, "rCollar", "RightShoulder"),
    (Naming::Daz, "rShldr", "RightArm"),
    (Naming::Daz, "rForeArm", "RightForeArm"),
    (Naming::Daz, "rHand", "RightHand"),
    (Naming::Daz, "rThumb1", "RThumb"),
    (Naming::Daz, "rIndex1", "RFingers"),
    (Naming::Mixamo, "Hips", "Hips"),
    (Naming::Mixamo, "LeftUpLeg", "LeftUpLeg"),
    (Naming::Mixamo, "LeftLeg", "LeftLeg"),
    (Naming::Mixamo, "LeftFoot", "LeftFoot"),
    (Naming::Mixamo, "LeftToeBase", "LeftToeBase"),
    (Naming::Mixamo, "RightUpLeg", "RightUpLeg"),
    (Naming::Mixamo, "RightLeg", "RightLeg"),
    (Naming::Mixamo, "RightFoot", "RightFoot"),
    (Naming::Mixamo, "RightToeBase", "RightToeBase"),
    (Naming::Mixamo, "Spine", "LowerBack"),
    (Naming::Mixamo, "Spine1", "Spine"),
    (Naming::Mixamo, "Spine2", "Spine1"),
    (Naming::Mixamo, "Neck", "Neck"),
    (Naming::Mixamo, "Head", "Head"),
    (Naming::Mixamo, "LeftShoulder", "LeftShoulder"),
    (Naming::Mixamo, "LeftArm", "LeftArm"),
    (Naming::Mixamo, "LeftForeArm", "LeftForeArm"),
    (Naming::Mixamo, "LeftHand", "LeftHand"),
    (Naming::Mixamo, "LeftHandThumb1", "LThumb"),
    (Naming::Mixamo, "LeftHandIndex1", "LFingers"),
    (Naming::Mixamo, "RightShoulder", "RightShoulder"),
    (Naming::Mixamo, "RightArm", "RightArm"),
    (Naming::Mixamo, "RightForeArm", "RightForeArm"),
    (Naming::Mixamo, "RightHand", "RightHand"),
    (Naming::Mixamo, "RightHandThumb1", "RThumb"),
    (Naming::Mixamo, "RightHandIndex1", "RFingers"),
];

/// A user joint mapping: source joint name → canonical dihgen (CMU cgspeed) joint name, for
/// skeletons none of the built-in namings covers.
///
/// File formats (by extension): TOML `.toml` with a `[joints]` table (`"bvh name" = "Hips"`),
/// or JSON `.json` with a `"joints"` object of the same pairs.
#[derive(Debug, Clone, Default, PartialEq, serde::Deserialize, serde::Serialize)]
pub struct JointMap {
    pub joints: std::collections::BTreeMap<String, String>,
}

/// Canonical joint names a mapping may target.
pub(crate) fn canonical_joints() -> Vec<&'static str> {
    let mut v: Vec<&'static str> = ALIASES
        .iter()
        .filter(|(n, ..)| *n == Naming::Cgspeed)
        .map(|&(_, _, c)| c)
        .collect();
    v.dedup();
    v
}

impl JointMap {
    /// Reads a mapping file (TOML or JSON by extension) and checks its targets.
    pub fn load(path: &std::path::Path) -> Result<JointMap> {
        let p = path.display();
        let text = std::fs::read_to_string(path)
            .map_err(|e| anyhow::anyhow!("cannot read joint mapping {p}: {e}"))?;
        let map: JointMap = match path.extension().and_then(|e| e.to_str()) {
            Some("toml") => {
                toml::from_str(&text).map_err(|e| anyhow::anyhow!("{p}: invalid TOML: {e}"))?
            }
            Some("json") => serde_json::from_str(&text)
                .map_err(|e| anyhow::anyhow!("{p}: invalid JSON: {e}"))?,
            _ => bail!("{p}: joint mapping must be a .toml or .json file"),
        };
        map.check().map_err(|e| anyhow::anyhow!("{p}: {e}"))?;
        Ok(map)
    }

    /// Fails on a target that is not a canonical joint.
    pub fn check(&self) -> Result<()> {
        let valid = canonical_joints();
        for (src, dst) in &self.joints {
            if !valid.contains(&dst.as_str()) {
                bail!(
                    "joint '{src}' maps to '{dst}', which is not a dihgen joint (one of: {})",
                    valid.join(", ")
                );
            }
        }
        Ok(())
    }

    /// The canonical name of source joint `name` (exact match first, then case-insensitive
    /// without a namespace prefix).
    pub fn canonical(&self, name: &str) -> Option<&'static str> {
        let dst = self.joints.get(name).or_else(|| {
            let bare = strip_namespace(name);
            self.joints
                .iter()
                .find(|(k, _)| strip_namespace(k).eq_ignore_ascii_case(bare))
                .map(|(_, v)| v)
        })?;
        canonical_joints().into_iter().find(|c| c == dst)
    }
}

/// Canonical joints both skeletons must have: every joint that drives one of the 17 keypoints
/// (the hips and legs, the spine up to the neck and head, the clavicles and arms). Every known
/// naming has them all; a joint left out would silently keep its bind pose and bend the limbs
/// below it.
const ESSENTIAL: [&str; 19] = [
    "Hips",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "Spine",
    "Spine1",
    "Neck",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
];

/// Canonical joints used for grounding.
const FEET: [&str; 4] = ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"];

fn strip_namespace(name: &str) -> &str {
    name.rsplit(':').next().unwrap_or(name)
}

/// Canonical cgspeed name of `name` in `naming`, if the alias table knows it.
pub fn canonical_name(naming: Naming, name: &str) -> Option<&'static str> {
    let name = strip_namespace(name);
    ALIASES
        .iter()
        .find(|(n, alias, _)| *n == naming && alias.eq_ignore_ascii_case(name))
        .map(|&(_, _, c)| c)
}

/// The naming whose alias table knows the most of `names` (earlier in cgspeed, 3dsMax, Daz,
/// Mixamo on a tie); a `mixamorig` namespace prefix selects Mixamo.
pub(crate) fn detect_naming<'a>(names: impl Iterator<Item = &'a str> + Clone) -> Naming {
    if names
        .clone()
        .any(|n| n.to_ascii_lowercase().starts_with("mixamorig"))
    {
        return Naming::Mixamo;
    }
    let score = |naming| {
        names
            .clone()
            .filter(|n| canonical_name(naming, n).is_some())
            .count()
    };
    let mut best = Naming::Cgspeed;
    for naming in NAMINGS {
        if score(naming) > score(best) {
            best = naming;
        }
    }
    best
}

/// Canonical name per joint (the first joint wins if two map to the same canonical name), by
/// the detected naming, with a user mapping's entries added to it and overriding it.
fn canonical_names(names: &[&str], map: Option<&JointMap>) -> (Naming, Vec<Option<&'static str>>) {
    let naming = detect_naming(names.iter().copied());
    let mut out: Vec<Option<&'static str>> = Vec::with_capacity(names.len());
    for n in names {
        let c = map
            .and_then(|m| m.canonical(n))
            .or_else(|| canonical_name(naming, n));
        out.push(c.filter(|c| !out.contains(&Some(*c))));
    }
    (naming, out)
}

/// How far the hips may move from their median position over a clip, meters, horizontally and
/// vertically, measured on a body with legs of [`NOMINAL_LEG_M`] (the clip's root motion is
/// scaled to each character's legs): a walk across a large hall, a climb onto a high step.
pub const ROOT_RANGE_M: [f32; 2] = [100.0, 3.0];
/// Leg length (hip to ankle) of the body on which [`ROOT_RANGE_M`] is measured, meters.
pub const NOMINAL_LEG_M: f32 = 0.8;

/// Checks that the hips of `clip` stay within [`ROOT_RANGE_M`] of their median position in
/// every frame: one frame at y = −1e4 would lift every other frame of the grounded clip far off
/// the floor. The error names the frame and the position channel. A clip whose hips or legs
/// are not found is left to [`Matching::new`], which names what is missing.
pub fn check_root_motion(clip: &Bvh, map: Option<&JointMap>) -> Result<()> {
    let names: Vec<&str> = clip.joints.iter().map(|j| j.name.as_str()).collect();
    let (_, canon) = canonical_names(&names, map);
    let find = |c: &str| canon.iter().position(|n| *n == Some(c));
    // ESSENTIAL[1..7]: the upper legs, legs and feet, left then right.
    let legs: [Option<usize>; 6] = std::array::from_fn(|i| find(ESSENTIAL[1 + i]));
    let (Some(hips), [Some(a), Some(b), Some(c), Some(d), Some(e), Some(f)]) = (find("Hips"), legs)
    else {
        return Ok(());
    };
    let rest = clip.rest_positions();
    let leg = 0.5
        * (rest[a].distance(rest[b])
            + rest[b].distance(rest[c])
            + rest[d].distance(rest[e])
            + rest[e].distance(rest[f]));
    if !(leg.is_finite() && leg > 0.0) || clip.num_frames == 0 {
        return Ok(());
    }
    let m_per_unit = NOMINAL_LEG_M / leg;
    let path: Vec<Vec3> = (0..clip.num_frames)
        .map(|f| clip.world_rt(f).1[hips] * m_per_unit)
        .collect();
    let median = |k: usize| {
        let mut v: Vec<f32> = path.iter().map(|p| p[k]).collect();
        let mid = v.len() / 2;
        *v.select_nth_unstable_by(mid, f32::total_cmp).1
    };
    let centre = Vec3::new(median(0), median(1), median(2));
    let joint = &clip.joints[hips].name;
    for (frame, p) in path.iter().enumerate() {
        let d = *p - centre;
        let (horizontal, vertical) = (d.x.hypot(d.z), d.y.abs());
        if horizontal > ROOT_RANGE_M[0] || vertical > ROOT_RANGE_M[1] {
            let (channel, far, limit) = if vertical > ROOT_RANGE_M[1] {
                ("Yposition", vertical, ROOT_RANGE_M[1])
            } else if d.x.abs() >= d.z.abs() {
                ("Xposition", horizontal, ROOT_RANGE_M[0])
            } else {
                ("Zposition", horizontal, ROOT_RANGE_M[0])
            };
            bail!(
                "frame {frame}: the hips (joint '{joint}', channel {channel}) are {far:.1} m from \
                 their median position in the clip, more than {limit} m (the clip scaled to \
                 legs of {NOMINAL_LEG_M} m from its {leg:.2} units)"
            );
        }
    }
    Ok(())
}

/// Length unit of a BVH skeleton, guessed from its leg (hip to ankle) length.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum LengthUnit {
    Meters,
    Centimeters,
    Inches,
}

impl LengthUnit {
    /// Meters per unit.
    pub fn meters(self) -> f32 {
        match self {
            LengthUnit::Meters => 1.0,
            LengthUnit::Centimeters => 0.01,
            LengthUnit::Inches => 0.0254,
        }
    }
}

/// Guesses the unit of a leg length (hip to ankle, about 0.6–1.0 m in adults): the unit that
/// puts it closest (in log scale) to 0.8 m.
pub fn detect_unit(leg_length: f32) -> LengthUnit {
    [
        LengthUnit::Meters,
        LengthUnit::Centimeters,
        LengthUnit::Inches,
    ]
    .into_iter()
    .min_by(|a, b| {
        let err = |u: LengthUnit| (leg_length * u.meters() / 0.8).ln().abs();
        err(*a).total_cmp(&err(*b))
    })
    .unwrap_or(LengthUnit::Meters)
}

/// Shortest-arc rotation taking direction `u` to `v` (any lengths, non-zero).
fn arc(u: Vec3, v: Vec3) -> Quat {
    Quat::from_rotation_arc(u.normalize(), v.normalize())
}

/// The rotation `R` that minimises `sum w |R u - v|^2` over pairs of unit vectors `(u, v, w)`.
///
/// With fewer than two non-collinear `u` the problem leaves a twist free; then the shortest arc
/// of the heaviest pair is returned. Otherwise Horn's closed form: the eigenvector of the largest
/// eigenvalue of a symmetric 4×4 matrix built from the weighted correlation of the pairs.
pub(crate) fn best_rotation(pairs: &[(Vec3, Vec3, f32)]) -> Quat {
    let Some(&(u0, v0, _)) = pairs.iter().max_by(|a, b| a.2.total_cmp(&b.2)) else {
        return Quat::IDENTITY;
    };
    if pairs.iter().all(|(u, _, _)| u.cross(u0).length() < 0.02) {
        return arc(u0, v0);
    }
    let mut s = [[0f64; 3]; 3];
    for &(u, v, w) in pairs {
        let (u, v) = (u.as_dvec3(), v.as_dvec3());
        for (i, row) in s.iter_mut().enumerate() {
            for (k, e) in row.iter_mut().enumerate() {
                *e += w as f64 * u[i] * v[k];
            }
        }
    }
    let [[sxx, sxy, sxz], [syx, syy, syz], [szx, szy, szz]] = s;
    let n = [
        [sxx + syy + szz, syz - szy, szx - sxz, sxy - syx],
        [syz - szy, sxx - syy - szz, sxy + syx, szx + sxz],
        [szx - sxz, sxy + syx, -sxx + syy - szz, syz + szy],
        [sxy - syx, szx + sxz, syz + szy, -sxx - syy + szz],
    ];
    let (vals, vecs) = jacobi_eigen4(n);
    let best = (0..4)
        .max_by(|&a, &b| vals[a].total_cmp(&vals[b]))
        .unwrap_or(0);
    let q = [vecs[0][best], vecs[1][best], vecs[2][best], vecs[3][best]];
    Quat::from_xyzw(q[1] as f32, q[2] as f32, q[3] as f32, q[0] as f32).normalize()
}

/// Eigen decomposition of a symmetric 4×4 matrix by cyclic Jacobi rotations: eigenvalues and
/// the matrix whose columns are the eigenvectors.
fn jacobi_eigen4(mut a: [[f64; 4]; 4]) -> ([f64; 4], [[f64; 4]; 4]) {
    let mut v = [[0f64; 4]; 4];
    for (i, row) in v.iter_mut().enumerate() {
        row[i] = 1.0;
    }
    let scale: f64 = a.iter().flatten().map(|x| x * x).sum::<f64>().sqrt();
    for _sweep in 0..50 {
        let off: f64 = (0..4)
            .flat_map(|i| (0..4).filter(move |&j| j != i).map(move |j| (i, j)))
            .map(|(i, j)| a[i][j] * a[i][j])
            .sum();
        if off.sqrt() <= 1e-14 * scale.max(f64::MIN_POSITIVE) {
            break;
        }
        for p in 0..3 {
            for q in p + 1..4 {
                if a[p][q].abs() < f64::MIN_POSITIVE {
                    continue;
                }
                let theta = (a[q][q] - a[p][p]) / (2.0 * a[p][q]);
                let t = theta.signum() / (theta.abs() + (theta * theta + 1.0).sqrt());
                let c = 1.0 / (t * t + 1.0).sqrt();
                let s = t * c;
                for row in a.iter_mut() {
                    let (akp, akq) = (row[p], row[q]);
                    row[p] = c * akp - s * akq;
                    row[q] = s * akp + c * akq;
                }
                let (rp, rq) = (a[p], a[q]);
                a[p] = std::array::from_fn(|k| c * rp[k] - s * rq[k]);
                a[q] = std::array::from_fn(|k| s * rp[k] + c * rq[k]);
                for row in v.iter_mut() {
                    let (vkp, vkq) = (row[p], row[q]);
                    row[p] = c * vkp - s * vkq;
                    row[q] = s * vkp + c * vkq;
                }
            }
        }
    }
    ([a[0][0], a[1][1], a[2][2], a[3][3]], v)
}

/// A bone used for the per-frame fix: to matched child `b` (source joint `src_child`).
#[derive(Debug, Clone)]
struct Bone {
    src_child: usize,
    /// Unit bind direction in the character.
    dir: Vec3,
    /// Character bone length.
    weight: f32,
}

#[derive(Debug, Clone)]
enum Plan {
    Matched {
        src: usize,
        rest: Quat,
        bones: Vec<Bone>,
    },
    Unmatched,
}

/// The joint matching of a clip and a character skeleton, checked: every joint that drives a
/// keypoint is matched on both sides, the clip has frames, the skeleton lists parents before
/// children and both legs have a length. [`Retarget::from_matching`] builds on it.
#[derive(Debug, Clone)]
pub struct Matching {
    naming: (Naming, Naming),
    src_canon: Vec<Option<&'static str>>,
    chr_canon: Vec<Option<&'static str>>,
    /// Leg length (hip to knee to ankle, mean of both legs) of the character and the clip.
    legs: (f32, f32),
}

impl Matching {
    /// The clip's leg length (hip to knee to ankle, mean of both legs) in BVH units.
    pub fn source_leg(&self) -> f32 {
        self.legs.1
    }

    /// Matches the joints of `clip` (by its naming with `map`'s entries added) and `skeleton`;
    /// the error names what is missing and, for the BVH, the joints it could not name.
    pub fn new(clip: &Bvh, skeleton: &Skeleton, map: Option<&JointMap>) -> Result<Matching> {
        let src_names: Vec<&str> = clip.joints.iter().map(|j| j.name.as_str()).collect();
        let chr_names: Vec<&str> = skeleton.joints.iter().map(|j| j.name.as_str()).collect();
        let (src_naming, src_canon) = canonical_names(&src_names, map);
        let (chr_naming, chr_canon) = canonical_names(&chr_names, None);
        let find = |canon: &[Option<&str>], c: &str| canon.iter().position(|&x| x == Some(c));

        let missing = |canon: &[Option<&str>]| -> Vec<&str> {
            ESSENTIAL
                .iter()
                .copied()
                .filter(|c| find(canon, c).is_none())
                .collect()
        };
        let (ms, mc) = (missing(&src_canon), missing(&chr_canon));
        if !ms.is_empty() || !mc.is_empty() {
            let unmapped: Vec<&str> = src_names
                .iter()
                .zip(&src_canon)
                .filter(|(_, c)| c.is_none())
                .map(|(n, _)| *n)
                .collect();
            let hint = if ms.is_empty() {
                String::new()
            } else {
                format!(
                    "; BVH joints not mapped ({}): [{}]; map them to dihgen joints with a joint \
                     mapping file (--mocap-mapping: TOML `[joints]` or JSON `\"joints\"`, \
                     source name = dihgen name; its entries add to the built-in names)",
                    match map {
                        Some(_) => format!("{src_naming:?} naming and the mapping file"),
                        None => format!("{src_naming:?} naming"),
                    },
                    unmapped.join(", ")
                )
            };
            bail!(
                "cannot retarget: joints that drive keypoints are missing (canonical cgspeed names) \
                 in the BVH: [{}], in the character: [{}]{hint}",
                ms.join(", "),
                mc.join(", ")
            );
        }
        if clip.num_frames == 0 {
            bail!("cannot retarget: the BVH clip has no frames");
        }
        for (j, joint) in skeleton.joints.iter().enumerate() {
            if joint.parent.is_some_and(|p| p >= j) {
                bail!("character joint '{}' comes before its parent", joint.name);
            }
        }

        let bind_pos: Vec<Vec3> = skeleton
            .joints
            .iter()
            .map(|j| j.bind_world.w_axis.truncate())
            .collect();
        let src_rest = clip.rest_positions();

        // Leg lengths for the root scale.
        let leg = |pos: &dyn Fn(&str) -> Vec3| -> f32 {
            let side =
                |a: &str, b: &str, c: &str| (pos(b) - pos(a)).length() + (pos(c) - pos(b)).length();
            0.5 * (side("LeftUpLeg", "LeftLeg", "LeftFoot")
                + side("RightUpLeg", "RightLeg", "RightFoot"))
        };
        let chr_leg = leg(&|c| bind_pos[find(&chr_canon, c).expect("essential joint")]);
        let src_leg = leg(&|c| src_rest[find(&src_canon, c).expect("essential joint")]);
        if !(chr_leg > 0.0 && src_leg > 0.0 && chr_leg.is_finite()) {
            bail!("cannot retarget: zero leg length (character {chr_leg}, BVH {src_leg})");
        }
        Ok(Matching {
            naming: (src_naming, chr_naming),
            src_canon,
            chr_canon,
            legs: (chr_leg, src_leg),
        })
    }
}

/// A BVH clip prepared for one character skeleton; [`Retarget::pose`] gives the posed skeleton
/// of any frame.
#[derive(Debug, Clone)]
pub struct Retarget {
    clip: Arc<Bvh>,
    plans: Vec<Plan>,
    parents: Vec<Option<usize>>,
    bind_pos: Vec<Vec3>,
    /// Bind joint-to-world without translation.
    bind_linear: Vec<Mat4>,
    hips: usize,
    hips_src: usize,
    scale: f32,
    ground: f32,
    matched: Vec<(usize, usize)>,
    naming: (Naming, Naming),
}

impl Retarget {
    /// Prepares `clip` for `skeleton`. Fails, naming them, when a joint that drives a keypoint
    /// (hips, legs, spine, neck, head, clavicles, arms) is missing on either side, or when the
    /// clip has no frames.
    pub fn new(clip: &Bvh, skeleton: &Skeleton) -> Result<Retarget> {
        Retarget::new_shared(Arc::new(clip.clone()), skeleton)
    }

    /// As [`Retarget::new`], sharing the clip's motion data instead of copying it (for many
    /// characters per clip).
    pub fn new_shared(clip: Arc<Bvh>, skeleton: &Skeleton) -> Result<Retarget> {
        Retarget::new_mapped(clip, skeleton, None)
    }

    /// As [`Retarget::new_shared`], with a user mapping whose entries add to (and override) the
    /// built-in naming of the BVH joints.
    pub fn new_mapped(
        clip: Arc<Bvh>,
        skeleton: &Skeleton,
        map: Option<&JointMap>,
    ) -> Result<Retarget> {
        let matching = Matching::new(&clip, skeleton, map)?;
        Ok(Retarget::from_matching(clip, skeleton, &matching))
    }

    /// Prepares `clip` for `skeleton` with a joint matching that [`Matching::new`] checked on
    /// this clip and skeleton; cannot fail. It solves every frame once (for the grounding), so a
    /// run builds these when first used.
    pub fn from_matching(clip: Arc<Bvh>, skeleton: &Skeleton, matching: &Matching) -> Retarget {
        let (src_canon, chr_canon) = (&matching.src_canon, &matching.chr_canon);
        let (src_naming, chr_naming) = matching.naming;
        let find = |canon: &[Option<&str>], c: &str| canon.iter().position(|&x| x == Some(c));
        let n = skeleton.joints.len();
        let src_of: Vec<Option<usize>> = chr_canon
            .iter()
            .map(|c| c.and_then(|c| find(src_canon, c)))
            .collect();
        let matched: Vec<(usize, usize)> = src_of
            .iter()
            .enumerate()
            .filter_map(|(j, s)| s.map(|s| (j, s)))
            .collect();
        let parents: Vec<Option<usize>> = skeleton.joints.iter().map(|j| j.parent).collect();
        let bind_pos: Vec<Vec3> = skeleton
            .joints
            .iter()
            .map(|j| j.bind_world.w_axis.truncate())
            .collect();
        let bind_linear: Vec<Mat4> = skeleton
            .joints
            .iter()
            .map(|j| {
                let mut m = j.bind_world;
                m.w_axis = glam::Vec4::W;
                m
            })
            .collect();
        let src_rest = clip.rest_positions();
        let (chr_leg, src_leg) = matching.legs;
        let (eps_c, eps_s) = (1e-4 * chr_leg, 1e-4 * src_leg);

        // Nearest matched ancestor and matched children.
        let mut anc: Vec<Option<usize>> = vec![None; n];
        let mut kids: Vec<Vec<usize>> = vec![Vec::new(); n];
        for j in 0..n {
            anc[j] = parents[j].and_then(|p| if src_of[p].is_some() { Some(p) } else { anc[p] });
            if src_of[j].is_some() {
                if let Some(a) = anc[j] {
                    kids[a].push(j);
                }
            }
        }

        // Rest corrections and bones, parents first.
        let mut plans: Vec<Plan> = vec![Plan::Unmatched; n];
        let mut rests: Vec<Option<Quat>> = vec![None; n];
        for a in 0..n {
            let Some(sa) = src_of[a] else { continue };
            let usable = |b: usize| {
                let s = src_of[b].expect("matched");
                (src_rest[s] - src_rest[sa]).length() > eps_s
                    && (bind_pos[b] - bind_pos[a]).length() > eps_c
            };
            let mut pairs = Vec::new();
            let mut todo: Vec<usize> = kids[a].iter().rev().copied().collect();
            while let Some(b) = todo.pop() {
                if usable(b) {
                    let vc = bind_pos[b] - bind_pos[a];
                    let vs = src_rest[src_of[b].expect("matched")] - src_rest[sa];
                    pairs.push((vc.normalize(), vs.normalize(), vc.length()));
                } else {
                    todo.extend(kids[b].iter().rev().copied());
                }
            }
            let rest = if pairs.is_empty() {
                anc[a].and_then(|p| rests[p]).unwrap_or(Quat::IDENTITY)
            } else {
                best_rotation(&pairs)
            };
            rests[a] = Some(rest);
            let bones = kids[a]
                .iter()
                .filter(|&&b| usable(b))
                .map(|&b| {
                    let v = bind_pos[b] - bind_pos[a];
                    Bone {
                        src_child: src_of[b].expect("matched"),
                        dir: v.normalize(),
                        weight: v.length(),
                    }
                })
                .collect();
            plans[a] = Plan::Matched {
                src: sa,
                rest,
                bones,
            };
        }

        let hips = find(chr_canon, "Hips").expect("essential joint");
        let hips_src = find(src_canon, "Hips").expect("essential joint");
        let mut rt = Retarget {
            clip: Arc::clone(&clip),
            plans,
            parents,
            bind_pos,
            bind_linear,
            hips,
            hips_src,
            scale: chr_leg / src_leg,
            ground: 0.0,
            matched,
            naming: (src_naming, chr_naming),
        };

        // Grounding: lowest foot joint (relative to its bind height) over the clip.
        let feet: Vec<usize> = FEET.iter().filter_map(|c| find(chr_canon, c)).collect();
        let mut lowest = f32::INFINITY;
        let (mut q, mut p) = (Vec::new(), Vec::new());
        for f in 0..clip.num_frames {
            rt.solve(f, &mut q, &mut p);
            for &j in &feet {
                lowest = lowest.min(p[j].y - rt.bind_pos[j].y);
            }
        }
        rt.ground = -lowest;
        rt
    }

    /// Number of frames of the clip.
    pub fn num_frames(&self) -> usize {
        self.clip.num_frames
    }

    /// Seconds per frame of the clip.
    pub fn frame_time(&self) -> f64 {
        self.clip.frame_time
    }

    /// Matched joints as (character joint, BVH joint) index pairs, by character joint.
    pub fn matched(&self) -> &[(usize, usize)] {
        &self.matched
    }

    /// Detected namings of (BVH, character).
    pub fn namings(&self) -> (Naming, Naming) {
        self.naming
    }

    /// Root translation scale: character leg length over BVH leg length (BVH units to meters).
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// The vertical offset added to the scaled root height to ground the clip.
    pub fn ground_offset(&self) -> f32 {
        self.ground
    }

    /// The posed skeleton at `frame` (panics if `frame >= num_frames()`).
    pub fn pose(&self, frame: usize) -> Pose {
        let (mut q, mut p) = (Vec::new(), Vec::new());
        self.solve(frame, &mut q, &mut p);
        let joint_world = (0..q.len())
            .map(|j| Mat4::from_translation(p[j]) * Mat4::from_quat(q[j]) * self.bind_linear[j])
            .collect();
        Pose { joint_world }
    }

    /// World rotation changes `q` and world positions `p` of all character joints at `frame`.
    fn solve(&self, frame: usize, q: &mut Vec<Quat>, p: &mut Vec<Vec3>) {
        let (srot, spos) = self.clip.world_rt(frame);
        let n = self.plans.len();
        q.clear();
        p.clear();
        let mut pairs: Vec<(Vec3, Vec3, f32)> = Vec::new();
        for (j, plan) in self.plans.iter().enumerate() {
            let qj = match plan {
                Plan::Unmatched => self.parents[j].map_or(Quat::IDENTITY, |pj| q[pj]),
                Plan::Matched { src, rest, bones } => {
                    let prior = (srot[*src] * *rest).normalize();
                    pairs.clear();
                    for b in bones {
                        let d = spos[b.src_child] - spos[*src];
                        if d.length_squared() > 0.0 {
                            pairs.push((prior * b.dir, d.normalize(), b.weight));
                        }
                    }
                    if pairs.is_empty() {
                        prior
                    } else {
                        (best_rotation(&pairs) * prior).normalize()
                    }
                }
            };
            q.push(qj);
        }
        let hips_pos = self.scale * spos[self.hips_src] + Vec3::Y * self.ground;
        let delta = hips_pos - self.bind_pos[self.hips];
        for j in 0..n {
            let pj = if j == self.hips {
                hips_pos
            } else {
                match self.parents[j] {
                    None => self.bind_pos[j] + delta,
                    Some(pa) => p[pa] + q[pa] * (self.bind_pos[j] - self.bind_pos[pa]),
                }
            };
            p.push(pj);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dihgen_types::rng::Rng;

    fn random_unit(rng: &mut Rng) -> Vec3 {
        loop {
            let v =
                Vec3::new(rng.f64() as f32, rng.f64() as f32, rng.f64() as f32) * 2.0 - Vec3::ONE;
            if v.length() > 0.1 && v.length() <= 1.0 {
                return v.normalize();
            }
        }
    }

    fn random_rotation(rng: &mut Rng) -> Quat {
        Quat::from_axis_angle(random_unit(rng), rng.f64() as f32 * 6.0)
    }

    #[test]
    fn best_rotation_recovers_a_known_rotation() {
        let mut rng = Rng::new(7);
        for _ in 0..50 {
            let r = random_rotation(&mut rng);
            let k = 2 + (rng.f64() * 4.0) as usize;
            let pairs: Vec<_> = (0..k)
                .map(|_| {
                    let u = random_unit(&mut rng);
                    (u, r * u, 0.1 + rng.f64() as f32)
                })
                .collect();
            let got = best_rotation(&pairs);
            assert!(got.dot(r).abs() > 1.0 - 1e-5, "{got} vs {r}");
        }
    }

    #[test]
    fn best_rotation_is_weighted_least_squares() {
        // Two inconsistent pairs: the heavier one dominates, and the result beats small perturbations.
        let pairs = [
            (Vec3::X, Vec3::Y, 10.0),
            (Vec3::Z, Vec3::new(0.0, 0.2, 1.0).normalize(), 1.0),
            (Vec3::Y, -Vec3::X, 1.0),
        ];
        let cost = |r: Quat| -> f32 {
            pairs
                .iter()
                .map(|&(u, v, w)| w * (r * u - v).length_squared())
                .sum()
        };
        let best = best_rotation(&pairs);
        let c0 = cost(best);
        let mut rng = Rng::new(3);
        for _ in 0..200 {
            let d = Quat::from_axis_angle(random_unit(&mut rng), 0.01);
            assert!(cost(d * best) >= c0 - 1e-5);
        }
        assert!((best * Vec3::X).angle_between(Vec3::Y) < 0.05);
    }

    #[test]
    fn best_rotation_of_collinear_pairs_is_the_shortest_arc() {
        let v = Vec3::new(1.0, 1.0, 0.0).normalize();
        let got = best_rotation(&[(Vec3::X, v, 1.0), (-Vec3::X, -v, 0.5)]);
        let expect = Quat::from_rotation_z(std::f32::consts::FRAC_PI_4);
        assert!(got.dot(expect).abs() > 1.0 - 1e-6, "{got}");
        assert_eq!(best_rotation(&[]), Quat::IDENTITY);
    }

    #[test]
    fn jacobi_diagonalises() {
        let a = [
            [4.0, 1.0, -2.0, 2.0],
            [1.0, 2.0, 0.0, 1.0],
            [-2.0, 0.0, 3.0, -2.0],
            [2.0, 1.0, -2.0, -1.0],
        ];
        let (vals, v) = jacobi_eigen4(a);
        for k in 0..4 {
            for i in 0..4 {
                let av: f64 = (0..4).map(|j| a[i][j] * v[j][k]).sum();
                assert!((av - vals[k] * v[i][k]).abs() < 1e-10);
            }
        }
        let trace: f64 = vals.iter().sum();
        assert!((trace - 8.0).abs() < 1e-10);
    }

    #[test]
    fn naming_detection_resolves_collisions() {
        let cg = [
            "Hips",
            "LeftUpLeg",
            "LeftShoulder",
            "LeftArm",
            "Neck",
            "Neck1",
        ];
        let max = [
            "Hips",
            "LeftHip",
            "LeftCollar",
            "LeftShoulder",
            "lowerneck",
            "Neck",
        ];
        assert_eq!(detect_naming(cg.iter().copied()), Naming::Cgspeed);
        assert_eq!(detect_naming(max.iter().copied()), Naming::Max3ds);
        assert_eq!(
            canonical_name(Naming::Max3ds, "LeftShoulder"),
            Some("LeftArm")
        );
        assert_eq!(
            canonical_name(Naming::Cgspeed, "LeftShoulder"),
            Some("LeftShoulder")
        );
        assert_eq!(canonical_name(Naming::Max3ds, "Neck"), Some("Neck1"));
        assert_eq!(
            canonical_name(Naming::Cgspeed, "mixamorig:leftarm"),
            Some("LeftArm")
        );
        assert_eq!(
            canonical_name(Naming::Cgspeed, "LeftHandFinger1"),
            Some("LFingers")
        );
        assert_eq!(canonical_name(Naming::Cgspeed, "LeftElbow"), None);
        // Every canonical name is a cgspeed name, and every naming maps onto distinct canonicals.
        for naming in [Naming::Cgspeed, Naming::Max3ds] {
            let mut seen: Vec<(&str, &str)> = Vec::new();
            for &(n, alias, canon) in ALIASES.iter().filter(|e| e.0 == naming) {
                assert_eq!(
                    canonical_name(Naming::Cgspeed, canon),
                    Some(canon),
                    "{n:?} {alias}"
                );
                assert!(
                    !seen.iter().any(|s| s.0.eq_ignore_ascii_case(alias)),
                    "duplicate alias {alias}"
                );
                seen.push((alias, canon));
            }
        }
    }
}
