//! The per-sample label record, `<key>.json` inside a shard.
//!
//! This is the contract between the renderer and everything that reads datasets (trainer,
//! evaluator, exporters, viewers). Bump `SCHEMA` on any incompatible change.

use serde::{Deserialize, Serialize};

use crate::camera::Intrinsics;
use crate::fold::Fold;

/// Version of the sample layout. Schema 2 added the part map (`<key>.parts.png`) and labels
/// visibility by body part; readers accept schema 1 samples, which have no part map.
pub const SCHEMA: u32 = 2;

/// Labels and provenance of one rendered depth image.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct SampleMeta {
    pub schema: u32,
    /// Sample key: `s` followed by the zero-padded global sample index (no dots).
    pub key: String,
    /// Global sample index within the run.
    pub index: u64,
    /// Seed of the run this sample belongs to.
    pub seed: u64,
    pub intrinsics: Intrinsics,
    /// World-to-camera transform, row-major 4×4 (world: Y up, meters; camera: OpenCV).
    pub world_to_camera: [[f32; 4]; 4],
    /// Camera centre in world coordinates.
    pub camera_position: [f32; 3],
    /// One entry per person; the mask value of person `i` is `people[i].mask_id`.
    pub people: Vec<Person>,
    /// The props in the image (seats under sitting people); their pixels have mask value
    /// [`PROP_MASK_ID`] and part `prop`. Absent when there are none.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub props: Vec<PropMeta>,
    /// Identity-disjoint fold of this sample (`train`, `val` or `test`); absent in runs without
    /// folds.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub fold: Option<Fold>,
    /// The background this sample's camera was matched to; absent for bodies rendered on their
    /// own.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub background: Option<BackgroundRef>,
}

/// Mask value of prop pixels: never a person's.
pub const PROP_MASK_ID: u8 = 255;

/// A prop rendered with the people: a seat under a sitting person.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct PropMeta {
    /// `chair`, `armchair`, `stool`, `bench`, `box` or `sofa`.
    pub kind: String,
    /// The mask id of the person it supports (absent when that person is hidden).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub supports: Option<u8>,
    /// Width (across the sitter), height (highest point) and depth (front to back), meters.
    pub size: [f32; 3],
    /// Height of the seat's top above the floor, meters.
    pub seat_height: f32,
    /// Prop-to-camera transform, row-major 4×4. The prop's frame: y up, origin on the floor
    /// under the centre of the seat, +z the way its sitter faces, +x the sitter's left.
    pub prop_to_camera: [[f32; 4]; 4],
}

/// A background frame a sample belongs with: the body was rendered with this frame's intrinsics
/// and a camera standing on its floor, so compositing over it needs no resampling.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct BackgroundRef {
    /// Frame id: its path relative to the background folder, or `default/<name>` for the embedded
    /// set.
    pub id: String,
    /// Floor plane in this sample's camera frame, `[nx, ny, nz, d]` with `n·p + d = 0`, `n` unit
    /// and pointing up (towards the camera side), meters.
    pub floor: [f32; 4],
}

/// One person in a sample.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Person {
    /// Value of this person's pixels in the mask (1-based).
    pub mask_id: u8,
    /// Character identifier (file stem of the character's glTF).
    pub character: String,
    /// The character's build parameters (MakeHuman macro sliders, outfit) as its glTF scene
    /// `extras` record them; absent for characters without such extras.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub character_params: Option<serde_json::Value>,
    /// Motion clip identifier (file stem of the BVH).
    pub clip: String,
    /// Frame of the clip.
    pub frame: u32,
    /// The clip's pose was mirrored left/right (joints swapped and reflected); the labels follow
    /// the mirrored body, so `Left…` keypoints are on the body's left.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub mirrored: bool,
    /// The 17 DIH keypoints in `label::KEYPOINTS` order.
    pub keypoints: Vec<Keypoint>,
    /// Bounding box `[x, y, w, h]` in pixels of the in-image keypoints.
    pub bbox_keypoints: [f32; 4],
    /// Bounding box `[x, y, w, h]` in pixels of the person's mask pixels.
    pub bbox_mask: [f32; 4],
    /// Number of mask pixels of this person.
    pub mask_area: u32,
}

/// One labelled keypoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Keypoint {
    pub name: String,
    /// World coordinates, meters.
    pub world: [f32; 3],
    /// Camera-frame coordinates (OpenCV), meters.
    pub camera: [f32; 3],
    /// Pixel coordinates (centre of the top-left pixel is (0, 0)).
    pub pixel: [f32; 2],
    /// 2 = visible, 1 = occluded (in the image, behind a surface), 0 = outside the image.
    pub visibility: u8,
}
