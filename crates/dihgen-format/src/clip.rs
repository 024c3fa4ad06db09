//! The sidecar `<clip>.json` of a motion clip `<clip>.bvh`: what the clip shows (its action
//! class and variation parameters), what the body needs to be supported by (a seat, a kneeling
//! surface), and the clip's distinct frames within the whole library.
//!
//! ```json
//! {
//!   "schema": 1,
//!   "class": "sit_gesture",
//!   "family": "sitting",
//!   "seed": 41,
//!   "params": { "seat_height_m": 0.46, "hand": "left", "amplitude": 0.8 },
//!   "supports": [
//!     { "kind": "seat", "height_m": 0.46, "position": [0.0, 0.46, -0.12], "frames": [0, 149] }
//!   ],
//!   "distinct": { "reference": "m05", "threshold_m": 0.03, "frames": [0, 7, 12, 30] }
//! }
//! ```
//!
//! A clip without a sidecar (a user's BVH file) reads as class `user`, family `user`, without
//! supports; its distinct frames are then selected when a run starts.

use std::collections::BTreeMap;

use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};

/// Version of the clip sidecar layout.
pub const CLIP_SCHEMA: u32 = 1;

/// Class and family of a clip without a sidecar.
pub const USER_CLASS: &str = "user";

/// Action classes whose bodies leave the floor (jumps and hops): their frames in flight stand
/// above it, so floor contact is required of the other classes only.
pub const AIRBORNE_CLASSES: [&str; 4] = ["jump", "hop", "jump_free", "hop_free"];

/// The sidecar of one clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ClipMeta {
    pub schema: u32,
    /// Action class (`idle`, `wave`, `walk`, `sit_down`, ...; `user` for clips without a sidecar).
    pub class: String,
    /// Group of classes: `standing`, `locomotion`, `bending`, `kneeling`, `sitting`, `layered`,
    /// `exercise`, or `user`.
    pub family: String,
    /// Seed the clip was authored from.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub seed: Option<u64>,
    /// Variation parameters by name (speed, amplitude, handedness, direction, lean, ...).
    #[serde(default, skip_serializing_if = "BTreeMap::is_empty")]
    pub params: BTreeMap<String, serde_json::Value>,
    /// What the body rests on besides the floor.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub supports: Vec<Support>,
    /// The clip's frames that are distinct within the whole library.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub distinct: Option<DistinctFrames>,
}

/// A support the body needs during some frames of a clip.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Support {
    /// `seat` (the pelvis rests on it), `kneel` (a knee or both rest on it, at floor height or
    /// raised) or `step` (the feet stand on it).
    pub kind: String,
    /// Height of the supporting surface above the floor, meters.
    pub height_m: f32,
    /// Centre of the supporting surface in the clip's world frame (Y up, floor y = 0, the
    /// clip's units converted to meters).
    pub position: [f32; 3],
    /// First and last frame (inclusive) during which the body rests on it.
    pub frames: [u32; 2],
}

/// Distinct frames of a clip: those kept by one greedy pass over every frame of every clip of
/// the library on the reference character's skeleton, so that near-copies in different clips
/// count once.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DistinctFrames {
    /// Id of the character whose skeleton the poses were compared on.
    pub reference: String,
    /// Mean per-joint distance a kept frame keeps from every frame kept before it, meters.
    pub threshold_m: f32,
    /// Kept frame indices, increasing.
    pub frames: Vec<u32>,
}

impl ClipMeta {
    /// The sidecar of a clip without one: class and family `user`.
    pub fn user() -> Self {
        Self {
            schema: CLIP_SCHEMA,
            class: USER_CLASS.into(),
            family: USER_CLASS.into(),
            seed: None,
            params: BTreeMap::new(),
            supports: Vec::new(),
            distinct: None,
        }
    }

    /// Parses and checks a sidecar; `source` names it in errors.
    pub fn parse(bytes: &[u8], source: &str) -> Result<Self> {
        let meta: ClipMeta = serde_json::from_slice(bytes)
            .with_context(|| format!("{source}: not a valid clip sidecar"))?;
        ensure!(
            meta.schema == CLIP_SCHEMA,
            "{source}: clip sidecar schema {} is not supported (expected {CLIP_SCHEMA})",
            meta.schema
        );
        ensure!(!meta.class.is_empty(), "{source}: class is empty");
        for (i, s) in meta.supports.iter().enumerate() {
            ensure!(
                ["seat", "kneel", "step"].contains(&s.kind.as_str()),
                "{source}: supports[{i}].kind is {:?}, expected seat, kneel or step",
                s.kind
            );
            ensure!(
                s.height_m.is_finite() && (0.0..=1.5).contains(&s.height_m),
                "{source}: supports[{i}].height_m is {}, expected 0 to 1.5 m",
                s.height_m
            );
            ensure!(
                s.position.iter().all(|v| v.is_finite() && v.abs() <= 100.0),
                "{source}: supports[{i}].position {:?} is not within 100 m of the origin",
                s.position
            );
            ensure!(
                s.frames[0] <= s.frames[1],
                "{source}: supports[{i}].frames {:?} is not [first, last]",
                s.frames
            );
        }
        if let Some(d) = &meta.distinct {
            ensure!(
                d.threshold_m.is_finite() && d.threshold_m >= 0.0,
                "{source}: distinct.threshold_m is {}, expected a non-negative distance",
                d.threshold_m
            );
            ensure!(
                d.frames.windows(2).all(|w| w[0] < w[1]),
                "{source}: distinct.frames must be increasing"
            );
        }
        Ok(meta)
    }

    /// Whether the clip needs a support that `render` cannot show yet: anything but a seat
    /// (rendered as a seat prop) or kneeling at floor height (the floor itself). `render` skips
    /// such clips.
    pub fn needs_unrendered_support(&self) -> bool {
        self.supports
            .iter()
            .any(|s| !(s.kind == "seat" || (s.kind == "kneel" && s.height_m.abs() < 0.01)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_worked_example_parses_and_bad_values_are_named() {
        let doc = r#"{"schema": 1, "class": "sit_gesture", "family": "sitting", "seed": 41,
            "params": {"seat_height_m": 0.46, "hand": "left"},
            "supports": [{"kind": "seat", "height_m": 0.46, "position": [0.0, 0.46, -0.12],
                          "frames": [0, 149]}],
            "distinct": {"reference": "m05", "threshold_m": 0.03, "frames": [0, 7, 12]}}"#;
        let meta = ClipMeta::parse(doc.as_bytes(), "a.json").unwrap();
        assert!(!meta.needs_unrendered_support(), "a seat is rendered");
        let raised = doc.replace(
            "\"seat\", \"height_m\": 0.46",
            "\"kneel\", \"height_m\": 0.3",
        );
        let raised = ClipMeta::parse(raised.as_bytes(), "r.json").unwrap();
        assert!(
            raised.needs_unrendered_support(),
            "a raised kneeling surface is not"
        );
        let back = serde_json::to_vec(&meta).unwrap();
        assert_eq!(ClipMeta::parse(&back, "b.json").unwrap(), meta);
        for (from, to, want) in [
            ("\"seat\"", "\"sofa\"", "supports[0].kind"),
            (
                "0.46, \"position\"",
                "9.0, \"position\"",
                "supports[0].height_m",
            ),
            ("[0, 7, 12]", "[0, 12, 7]", "increasing"),
            ("\"schema\": 1", "\"schema\": 2", "schema 2"),
        ] {
            let err = format!(
                "{:#}",
                ClipMeta::parse(doc.replace(from, to).as_bytes(), "a.json").unwrap_err()
            );
            assert!(err.contains("a.json") && err.contains(want), "{err}");
        }
        assert!(!ClipMeta::user().needs_unrendered_support());
    }
}
