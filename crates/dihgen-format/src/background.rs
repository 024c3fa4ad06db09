//! The sidecar `<stem>.json` of a procedural background frame (`dihgen backgrounds build`): its
//! camera, floor plane, free stand areas and room summary.

use anyhow::{ensure, Context, Result};
use glam::Vec3;
use serde::{Deserialize, Serialize};

use dihgen_types::camera::Intrinsics;
use dihgen_types::floor::FloorPlane;

/// Sidecar file name of a frame: `<stem>.json` (a `.depth` before the extension stays).
pub fn sidecar_name(frame_name: &str) -> String {
    let stem = frame_name
        .rsplit_once('.')
        .map(|(s, _)| s)
        .unwrap_or(frame_name);
    format!("{stem}.json")
}

/// Sidecar `<stem>.json` of a procedural background frame (`dihgen backgrounds build`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BackgroundMeta {
    /// What wrote the frame (`"dihgen backgrounds build"`).
    pub generator: String,
    /// Seed of the set and index of the frame: the frame depends only on these two (and the
    /// intrinsics).
    pub seed: u64,
    pub index: u64,
    pub intrinsics: Intrinsics,
    /// Camera z beyond which depth is 0 (no data), meters.
    pub max_range_m: f32,
    /// The floor plane in the camera frame: `normal · p + offset = 0`, `normal` unit and
    /// pointing up, meters (so `offset` is the camera height).
    pub floor: FloorSidecar,
    /// The camera's pose relative to the floor.
    pub camera: CameraPose,
    /// Row-major world-to-camera matrix in the room's world frame (Y up, floor y = 0).
    pub world_to_camera: [[f32; 4]; 4],
    /// Free floor areas in view where a person can stand: no furniture on them or between
    /// them and the camera.
    pub stand: Vec<StandArea>,
    /// What the room contains.
    pub room: RoomSummary,
}

/// A known floor plane as stored in a sidecar.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FloorSidecar {
    pub normal: [f32; 3],
    pub offset: f32,
}

/// Camera pose relative to the floor (degrees; pitch > 0 looks up; roll > 0 turns the camera's
/// x axis toward its y axis about the optical axis, i.e. its right side down). The floor normal
/// in the camera frame is (−sin roll·cos pitch, −cos roll·cos pitch, sin pitch).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraPose {
    pub height_m: f32,
    pub pitch_deg: f32,
    pub roll_deg: f32,
}

/// A free disk on the floor where a person can stand.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct StandArea {
    /// Centre on the floor in the camera frame, meters.
    pub centre_camera: [f32; 3],
    /// The same centre in the frame of [`FloorPlane::world_to_camera`] (y = 0).
    pub centre_floor_frame: [f32; 3],
    /// Radius of the free disk, meters.
    pub radius_m: f32,
}

/// Summary of a procedural room.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RoomSummary {
    /// `"rectangle"` or `"l-shape"`.
    pub shape: String,
    /// Bounding box of the room's floor (x and z extent) and its height, meters.
    pub size_m: [f32; 3],
    /// Furniture pieces (tables, chairs, shelves, cabinets, sofas, boxes, ...), in placement
    /// order.
    pub furniture: Vec<String>,
    pub doors: usize,
    pub windows: usize,
    pub recesses: usize,
}

impl FloorSidecar {
    /// The plane as a [`FloorPlane`] (`inliers` 0, `inlier_fraction` 1: it is exact, not fitted).
    pub fn plane(&self) -> FloorPlane {
        FloorPlane {
            normal: Vec3::from_array(self.normal),
            offset: self.offset,
            inliers: 0,
            inlier_fraction: 1.0,
        }
    }
}

impl BackgroundMeta {
    /// Parses a sidecar, naming `what` (its file) in errors.
    pub fn parse(bytes: &[u8], what: &str) -> Result<Self> {
        let meta: BackgroundMeta =
            serde_json::from_slice(bytes).with_context(|| format!("parsing {what}"))?;
        let n = Vec3::from_array(meta.floor.normal);
        ensure!(
            n.is_finite() && (n.length() - 1.0).abs() < 1e-3 && meta.floor.offset.is_finite(),
            "{what}: floor.normal must be a unit vector and floor.offset finite, got {:?}",
            meta.floor
        );
        Ok(meta)
    }
}
