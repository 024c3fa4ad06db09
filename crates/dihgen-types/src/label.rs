//! The 17 DIH keypoints, their 16 limbs, and labelling from rendered buffers: projection,
//! visibility by body part and depth, bounding boxes.

use glam::Vec3;
use serde::{Deserialize, Serialize};

use crate::camera::Camera;
use crate::part::{Reach, SEEN_THROUGH};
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
    /// A joint keypoint is visible when the surface seen at its pixel is one of its own body
    /// parts (see [`crate::part::SEEN_THROUGH`]) of the same person and lies at most this far
    /// (meters) in front of it. Which part is seen tells flesh and clothes over the joint from an
    /// arm, another person or furniture in front, so the bound only has to cover the body's own
    /// thickness: a hip under a coat seen from the side lies up to about 30 cm behind the coat.
    pub visibility_tolerance: f32,
    /// Reject a sample when fewer keypoints than this fall inside the image.
    pub min_keypoints_in_image: usize,
    /// Reject a sample when the person's projected height in the image is below this, pixels.
    pub min_person_height_px: f32,
}

impl Default for LabelConfig {
    fn default() -> Self {
        Self {
            visibility_tolerance: VISIBILITY_TOLERANCE_M,
            min_keypoints_in_image: 8,
            min_person_height_px: 40.0,
        }
    }
}

/// Default `visibility_tolerance`, meters.
pub const VISIBILITY_TOLERANCE_M: f32 = 0.35;

/// Depth-only tolerance of samples without a part map (schema 1), meters: the rule those
/// samples were labelled with.
pub const SCHEMA1_TOLERANCE_M: f32 = 0.12;

/// The rendered buffers a visibility test reads, row-major, `width` pixels wide.
#[derive(Debug, Clone, Copy)]
pub struct Surfaces<'a> {
    pub width: u32,
    /// Camera z of the closest surface, meters, 0 = none.
    pub depth: &'a [f32],
    /// Person mask (0 = none).
    pub mask: &'a [u8],
    /// Part map (`part::Part` ids, 0 = none); empty for samples without one.
    pub parts: &'a [u8],
}

/// Decides the visibility of in-image keypoints (index `k` is `KEYPOINTS[k]`) of the person with
/// mask value `mask_id` from the surface seen at each keypoint's pixel.
///
/// A keypoint is visible (2) when that surface belongs to the same person, is one of the
/// keypoint's own parts ([`SEEN_THROUGH`]), and lies at most `tolerance` in front of it (the
/// eyes and HeadTop, which lie on the surface, use their own tighter bound); otherwise it is
/// occluded (1). A pixel without any surface (depth 0: the keypoint projects just off the edge of
/// its silhouette, or the sensor lost it) covers nothing, so the keypoint is visible. Without a
/// part map (`surfaces.parts` empty: schema-1 samples) the schema-1 rule
/// applies: occluded when any surface lies more than [`SCHEMA1_TOLERANCE_M`] in front.
pub fn apply_visibility(
    keypoints: &mut [Keypoint],
    mask_id: u8,
    surfaces: &Surfaces,
    tolerance: f32,
) {
    if surfaces.parts.is_empty() {
        apply_depth_test(
            keypoints,
            surfaces.depth,
            surfaces.width,
            SCHEMA1_TOLERANCE_M,
        );
        return;
    }
    for (k, kp) in keypoints.iter_mut().enumerate() {
        if kp.visibility == 0 {
            continue;
        }
        let i = pixel_index(kp, surfaces.width);
        let rule = &SEEN_THROUGH[k.min(SEEN_THROUGH.len() - 1)];
        let reach = match rule.reach {
            Reach::Joint => tolerance,
            Reach::Surface(r) => r,
        };
        let d = surfaces.depth[i];
        let own = surfaces.mask[i] == mask_id
            && rule.parts.iter().any(|p| p.id() == surfaces.parts[i])
            && d >= kp.camera[2] - reach;
        // No surface at all: the keypoint is on the edge of the silhouette, nothing covers it.
        kp.visibility = if own || d <= 0.0 { 2 } else { 1 };
    }
}

/// Row-major index of the pixel a keypoint (inside the image) falls on.
fn pixel_index(kp: &Keypoint, width: u32) -> usize {
    let u = kp.pixel[0].round() as usize;
    let v = kp.pixel[1].round() as usize;
    v * width as usize + u
}

/// Projects the keypoints into the camera; visibility is 0 outside the image (or behind the
/// camera) and provisionally 2 inside, until [`apply_visibility`] runs on the rendered buffers.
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

/// The schema-1 rule: in-image keypoints are occluded when the closest surface on their camera
/// ray (the rendered depth at their pixel) lies more than `tolerance` in front of them.
fn apply_depth_test(keypoints: &mut [Keypoint], depth: &[f32], width: u32, tolerance: f32) {
    for kp in keypoints.iter_mut().filter(|k| k.visibility > 0) {
        let d = depth[pixel_index(kp, width)];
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

    /// Keypoints of a person 3 m from the camera, their pixels, and empty buffers.
    struct Scene {
        kps: Vec<Keypoint>,
        px: Vec<usize>,
        depth: Vec<f32>,
        mask: Vec<u8>,
        parts: Vec<u8>,
    }

    impl Scene {
        fn surfaces<'a>(&'a self, parts: &'a [u8]) -> Surfaces<'a> {
            Surfaces {
                width: camera().intrinsics.width,
                depth: &self.depth,
                mask: &self.mask,
                parts,
            }
        }
    }

    fn scene() -> Scene {
        let cam = camera();
        let mut world = [Vec3::new(0.0, 1.0, 0.0); 17];
        for (i, w) in world.iter_mut().enumerate() {
            w.x = 0.05 * i as f32;
        }
        world[16] = Vec3::new(30.0, 1.0, 0.0); // far outside the field of view
        let kps = project(&cam, &world);
        let k = cam.intrinsics;
        let n = (k.width * k.height) as usize;
        let px = kps
            .iter()
            .map(|kp| pixel_index(kp, k.width).min(n - 1))
            .collect();
        Scene {
            kps,
            px,
            depth: vec![0.0; n],
            mask: vec![0; n],
            parts: vec![0; n],
        }
    }

    #[test]
    fn without_parts_the_schema1_depth_test_applies() {
        let mut s = scene();
        assert_eq!(s.kps[16].visibility, 0);
        // A surface 0.5 m in front of keypoint 0, and the body surface 5 cm in front of keypoint 1.
        s.depth[s.px[0]] = 2.5;
        s.depth[s.px[1]] = 2.95;
        let mut kps = s.kps.clone();
        apply_visibility(&mut kps, 1, &s.surfaces(&[]), VISIBILITY_TOLERANCE_M);
        s.kps = kps;
        assert_eq!(s.kps[0].visibility, 1, "a surface 0.5 m in front occludes");
        assert_eq!(s.kps[1].visibility, 2, "the skin 5 cm in front does not");
        assert_eq!(s.kps[16].visibility, 0);
    }

    /// Visibility of keypoint `k` (at 3 m) when the pixel shows `part` of person `mask` at `d`.
    fn seen(k: usize, mask: u8, part: crate::part::Part, d: f32) -> u8 {
        let mut s = scene();
        let i = s.px[k];
        s.depth[i] = d;
        s.mask[i] = mask;
        s.parts[i] = part.id();
        let mut kps = s.kps.clone();
        apply_visibility(&mut kps, 1, &s.surfaces(&s.parts), VISIBILITY_TOLERANCE_M);
        kps[k].visibility
    }

    #[test]
    fn a_keypoint_is_visible_through_its_own_parts_within_its_bound() {
        use crate::part::Part::*;
        // (keypoint, mask value seen, part seen, surface this far in front, visibility, why);
        // every keypoint lies 3 m from the camera.
        let cases = [
            ("LeftHip", 1, PelvisLeft, 0.30, 2, "a coat over the hip"),
            ("LeftHip", 1, ThighLeft, 0.10, 2, "the thigh over the hip"),
            ("LeftHip", 1, ForearmRight, 0.10, 1, "a forearm across it"),
            ("LeftHip", 2, PelvisLeft, 0.10, 1, "another person in front"),
            ("LeftHip", 1, Prop, 0.10, 1, "a chair in front"),
            (
                "LeftHip",
                1,
                PelvisRight,
                0.10,
                1,
                "the other side of the pelvis",
            ),
            ("LeftHip", 1, PelvisLeft, 0.40, 1, "beyond the tolerance"),
            (
                "LeftHip",
                0,
                PelvisLeft,
                3.0,
                2,
                "no surface at all covers nothing",
            ),
            ("LeftHip", 0, PelvisLeft, 0.10, 1, "the background in front"),
            (
                "Neck",
                1,
                UpperTorsoRight,
                0.10,
                2,
                "the chest over the neck",
            ),
            ("Neck", 1, UpperArmRight, 0.10, 1, "an arm over the neck"),
            ("LeftEye", 1, Head, 0.01, 2, "the eye seen from the front"),
            (
                "LeftEye",
                1,
                Head,
                0.15,
                1,
                "the back of the skull in front",
            ),
            ("LeftEye", 1, HandLeft, 0.01, 1, "a hand over the eye"),
            ("Head", 1, Head, 0.12, 2, "the skull over the head centre"),
            ("Head", 1, Neck, 0.05, 2, "the neck over the head centre"),
            (
                "HeadTop",
                1,
                Head,
                0.06,
                2,
                "hair over the top of the skull",
            ),
            ("HeadTop", 1, Head, 0.12, 1, "the skull seen from below"),
        ];
        for (name, mask, part, ahead, want, why) in cases {
            let k = keypoint_index(name).unwrap();
            assert_eq!(seen(k, mask, part, 3.0 - ahead), want, "{name}: {why}");
        }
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
