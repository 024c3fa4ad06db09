//! Hand-made ground truth for tests of the evaluation: a person at given keypoint pixels and the
//! metadata of a sample holding people, with every other field at a plain fixed value.

use dihgen_types::camera::Intrinsics;
use dihgen_types::label::{keypoint_bbox, KEYPOINTS};
use dihgen_types::sample::{Keypoint, Person, SampleMeta, SCHEMA};

/// Person 1 (character "c", clip "k", frame 0) whose 17 keypoints are at `pixels` with
/// `visibility`, 3 m in front of the camera; no mask.
pub fn person(pixels: &[[f32; 2]; 17], visibility: &[u8; 17]) -> Person {
    let keypoints: Vec<Keypoint> = (0..17)
        .map(|k| Keypoint {
            name: KEYPOINTS[k].into(),
            world: [0.0; 3],
            camera: [0.0, 0.0, 3.0],
            pixel: pixels[k],
            visibility: visibility[k],
        })
        .collect();
    Person {
        mask_id: 1,
        character: "c".into(),
        character_params: None,
        mirrored: false,
        clip: "k".into(),
        frame: 0,
        bbox_keypoints: keypoint_bbox(&keypoints),
        keypoints,
        bbox_mask: [0.0; 4],
        mask_area: 0,
    }
}

/// Sample `key` (index 0, seed 0, Kinect v2 intrinsics, no fold or background) of `people`.
pub fn meta(key: &str, people: Vec<Person>) -> SampleMeta {
    SampleMeta {
        schema: SCHEMA,
        key: key.into(),
        index: 0,
        seed: 0,
        intrinsics: Intrinsics::kinect_v2(),
        world_to_camera: [[0.0; 4]; 4],
        camera_position: [0.0; 3],
        people,
        props: Vec::new(),
        fold: None,
        background: None,
    }
}
