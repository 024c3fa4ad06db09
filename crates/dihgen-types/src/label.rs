//! The 17 DIH keypoints, their 16 limbs, and labelling from rendered buffers: projection,
//! visibility by depth test, bounding boxes.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::sample::Keypoint;

/// Keypoint names in the order of the authors' released code.
pub const KEYPOINTS: [&str; 17] = [
    "Neck",
    "Head",
    "HeadTop",
    "LeftHip",
    "LeftKnee",
    "LeftAnkle",
    "LeftShoulder",
    "LeftElbow",
    "LeftWrist",
    "RightHip",
    "RightKnee",
    "RightAnkle",
    "RightShoulder",
    "RightElbow",
    "RightWrist",
    "LeftEye",
    "RightEye",
];

/// The 16 limbs (pairs of keypoint indices) used for part affinity fields.
pub const LIMBS: [(usize, usize); 16] = [
    (0, 1),
    (1, 2),
    (0, 3),
    (3, 4),
    (4, 5),
    (0, 6),
    (6, 7),
    (7, 8),
    (0, 9),
    (9, 10),
    (10, 11),
    (0, 12),
    (12, 13),
    (13, 14),
    (1, 15),
    (1, 16),
];

/// Index of a keypoint by name.
pub fn keypoint_index(name: &str) -> Option<usize> {
    KEYPOINTS.iter().position(|k| *k == name)
}

/// Keypoint index with its left/right counterpart swapped (for horizontal flips).
pub fn mirrored(index: usize) -> usize {
    let name = KEYPOINTS[index];
    let other = if let Some(rest) = name.strip_prefix("Left") {
        format!("Right{rest}")
    } else if let Some(rest) = name.strip_prefix("Right") {
        format!("Left{rest}")
    } else {
        return index;
    };
    keypoint_index(&other).unwrap_or(index)
}

/// Visibility and rejection settings.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LabelConfig {
    /// A keypoint is visible when the closest surface on its camera ray lies at most this far
    /// (meters) in front of it. Joint centres sit inside the body, about 5–12 cm behind the skin
    /// facing the camera, so the default accepts that while an arm or another body part crossing
    /// in front (usually further away from the joint) marks it occluded.
    pub visibility_tolerance: f32,
    /// Reject a sample when fewer keypoints than this fall inside the image.
    pub min_keypoints_in_image: usize,
    /// Reject a sample when the person's projected height in the image is below this, pixels.
    pub min_person_height_px: f32,
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            visibility_tolerance: 0.12,
            min_keypoints_in_image: 8,
            min_person_height_px: 40.0,
        }
    }
}

/// Projects the keypoints into the camera; visibility is 0 outside the image (or behind the
/// camera) and provisionally 2 inside, until `apply_depth_test` runs on the rendered depth.
pub fn project(camera: &Camera, world: &[Vec3; 17]) -> Vec<Keypoint> {
    world
        .iter()
        .zip(KEYPOINTS)
        .map(|(w, name)| {
            let c = camera.world_to_camera.transform_point3(*w);
            let pixel = if c.z > 1e-6 {
                camera.intrinsics.project(c)
            } else {
                [f32::NAN, f32::NAN]
            };
            let inside = c.z > 1e-6 && camera.intrinsics.contains(pixel);
            Keypoint {
                name: name.to_string(),
                world: w.to_array(),
                camera: c.to_array(),
                pixel: if pixel[0].is_finite() {
                    pixel
                } else {
                    [0.0, 0.0]
                },
                visibility: if inside { 2 } else { 0 },
            }
        })
        .collect()
}

/// Marks in-image keypoints as occluded when the closest surface on their camera ray (the
/// rendered depth at their pixel) lies more than `tolerance` in front of them.
pub fn apply_depth_test(keypoints: &mut [Keypoint], depth: &[f32], width: u32, tolerance: f32) {
    for kp in keypoints.iter_mut().filter(|k| k.visibility > 0) {
        let u = kp.pixel[0].round() as usize;
        let v = kp.pixel[1].round() as usize;
        let d = depth[v * width as usize + u];
        let occluded = d > 0.0 && d < kp.camera[2] - tolerance;
        kp.visibility = if occluded { 1 } else { 2 };
    }
}

/// Bounding box `[x, y, w, h]` of the in-image keypoints (zeros when there are none).
pub fn keypoint_bbox(keypoints: &[Keypoint]) -> [f32; 4] {
    let pts: Vec<[f32; 2]> = keypoints
        .iter()
        .filter(|k| k.visibility > 0)
        .map(|k| k.pixel)
        .collect();
    if pts.is_empty() {
        return [0.0; 4];
    }
    let (mut x0, mut y0, mut x1, mut y1) = (f32::MAX, f32::MAX, f32::MIN, f32::MIN);
    for p in pts {
        x0 = x0.min(p[0]);
        y0 = y0.min(p[1]);
        x1 = x1.max(p[0]);
        y1 = y1.max(p[1]);
    }
    [x0, y0, x1 - x0, y1 - y0]
}

/// Bounding box `[x, y, w, h]` (pixel edges) and pixel count of mask value `id`.
pub fn mask_bbox(mask: &[u8], width: u32, id: u8) -> ([f32; 4], u32) {
    let w = width as usize;
    let (mut x0, mut y0, mut x1, mut y1, mut area) = (usize::MAX, usize::MAX, 0, 0, 0u32);
    for (i, _) in mask.iter().enumerate().filter(|(_, m)| **m == id) {
        let (x, y) = (i % w, i / w);
        x0 = x0.min(x);
        y0 = y0.min(y);
        x1 = x1.max(x);
        y1 = y1.max(y);
        area += 1;
    }
    if area == 0 {
        return ([0.0; 4], 0);
    }
    (
        [
            x0 as f32 - 0.5,
            y0 as f32 - 0.5,
            (x1 - x0 + 1) as f32,
            (y1 - y0 + 1) as f32,
        ],
        area,
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::camera::Intrinsics;

    fn camera() -> Camera {
        Camera::look_at(
            Intrinsics::kinect_v2(),
            Vec3::new(0.0, 1.0, 3.0),
            Vec3::new(0.0, 1.0, 0.0),
        )
    }

    #[test]
    fn limbs_form_a_tree_over_all_keypoints() {
        let mut reached = [false; 17];
        reached[0] = true;
        for (a, b) in LIMBS {
            assert!(reached[a], "limb {a}-{b} starts at an unreached keypoint");
            assert!(!reached[b], "keypoint {b} reached twice");
            reached[b] = true;
        }
        assert!(reached.iter().all(|r| *r));
    }

    #[test]
    fn mirroring_swaps_left_and_right() {
        assert_eq!(
            mirrored(keypoint_index("LeftWrist").unwrap()),
            keypoint_index("RightWrist").unwrap()
        );
        assert_eq!(
            mirrored(keypoint_index("RightEye").unwrap()),
            keypoint_index("LeftEye").unwrap()
        );
        assert_eq!(mirrored(0), 0);
    }

    #[test]
    fn depth_test_flags_occluded_and_outside_keypoints() {
        let cam = camera();
        let mut world = [Vec3::new(0.0, 1.0, 0.0); 17];
        world[1] = Vec3::new(0.0, 1.2, 0.0);
        world[2] = Vec3::new(30.0, 1.0, 0.0); // far outside the field of view
        world[3] = Vec3::new(0.0, 1.0, 5.0); // behind the camera
        let mut kps = project(&cam, &world);
        assert_eq!(kps[2].visibility, 0);
        assert_eq!(kps[3].visibility, 0);
        let k = cam.intrinsics;
        // A surface 0.5 m in front of keypoint 0, and the body surface 5 cm in front of keypoint 1.
        let mut depth = vec![0.0f32; (k.width * k.height) as usize];
        let px = |kp: &Keypoint| {
            kp.pixel[1].round() as usize * k.width as usize + kp.pixel[0].round() as usize
        };
        depth[px(&kps[0])] = 2.5;
        let p1 = px(&kps[1]);
        depth[p1] = 2.95;
        apply_depth_test(&mut kps, &depth, k.width, 0.12);
        assert_eq!(kps[0].visibility, 1, "a surface 0.5 m in front occludes");
        assert_eq!(kps[1].visibility, 2, "the skin 5 cm in front does not");
        assert_eq!(kps[2].visibility, 0);
    }

    #[test]
    fn mask_bbox_covers_pixel_edges() {
        let mut mask = vec![0u8; 20 * 10];
        mask[3 * 20 + 4] = 1;
        mask[5 * 20 + 9] = 1;
        mask[0] = 2;
        let (bbox, area) = mask_bbox(&mask, 20, 1);
        assert_eq!(bbox, [3.5, 2.5, 6.0, 3.0]);
        assert_eq!(area, 2);
        assert_eq!(mask_bbox(&mask, 20, 3), ([0.0; 4], 0));
    }
}
