//! Keypoint visibility on a real rendered MakeHuman character: keypoints behind the body are
//! occluded, keypoints facing the camera are visible, and visible ones sit just behind the surface.

use glam::Vec3;

use dihgen_render::{MeshRef, RenderOptions, Renderer, Scene};
use dihgen_synth::character::{Character, Pose};
use dihgen_synth::rig::KeypointRig;
use dihgen_synth::skin;
use dihgen_types::camera::{Camera, Intrinsics};
use dihgen_types::label::{self, keypoint_index};
use dihgen_types::sample::Keypoint;

/// MakeHuman's default body, undressed (garments would hide the hips from the front), built
/// from `.deps/mpfb2`; None (with a skip message) when that folder is absent.
fn neutral() -> Option<Character> {
    let dir = dihgen_testkit::mpfb2()?;
    let spec = &dihgen_authoring::makehuman::default_specs()[0];
    Some(dihgen_authoring::makehuman::build(&dir, spec).unwrap())
}

/// Labels the rest pose of `character` seen from `eye`, aimed at the chest.
fn labels_from(character: &Character, eye: Vec3) -> (Vec<Keypoint>, Vec<f32>, Intrinsics) {
    let k = Intrinsics::kinect_v2();
    let cam = Camera::look_at(k, eye, Vec3::new(0.0, 1.2, 0.0));
    let pose = Pose::bind(&character.skeleton);
    let world = KeypointRig::new(character).unwrap().world_positions(&pose);
    let mut vertices = Vec::new();
    skin::skin(
        character,
        &skin::skinning_matrices(&character.skeleton, &pose),
        cam.world_to_camera,
        &mut vertices,
    );
    let mut renderer = Renderer::new(k, RenderOptions::default()).unwrap();
    let scene = Scene {
        meshes: vec![MeshRef {
            positions: &vertices,
            indices: &character.indices,
            mask_id: 1,
        }],
    };
    let frame = renderer.render(&[scene]).unwrap().remove(0);
    let mut kps = label::project(&cam, &world);
    label::apply_depth_test(
        &mut kps,
        &frame.depth,
        k.width,
        label::LabelConfig::default().visibility_tolerance,
    );
    (kps, frame.depth, k)
}

fn vis(kps: &[Keypoint], name: &str) -> u8 {
    kps[keypoint_index(name).unwrap()].visibility
}

#[test]
fn keypoints_behind_the_body_are_occluded_and_facing_ones_visible() {
    let Some(c) = neutral() else { return };
    // The character faces +Z; its left is +X.
    let (front, depth, k) = labels_from(&c, Vec3::new(0.0, 1.3, 2.5));
    for name in [
        "LeftEye",
        "RightEye",
        "Neck",
        "LeftHip",
        "RightHip",
        "LeftKnee",
        "RightKnee",
        "HeadTop",
    ] {
        assert_eq!(vis(&front, name), 2, "{name} seen from the front");
    }
    // Visible keypoints lie a few centimeters behind the surface seen at their pixel.
    for kp in front.iter().filter(|k| k.visibility == 2) {
        let p = kp.pixel[1].round() as usize * k.width as usize + kp.pixel[0].round() as usize;
        if depth[p] > 0.0 {
            let behind = kp.camera[2] - depth[p];
            assert!(
                (-0.02..0.12).contains(&behind),
                "{}: {behind} m behind the surface",
                kp.name
            );
        }
    }

    let (back, _, _) = labels_from(&c, Vec3::new(0.0, 1.3, -2.5));
    for name in ["LeftEye", "RightEye"] {
        assert_eq!(
            vis(&back, name),
            1,
            "{name} seen from behind: the back of the head hides it"
        );
    }
    assert_eq!(vis(&back, "HeadTop"), 2);

    let (left, _, _) = labels_from(&c, Vec3::new(2.5, 0.9, 0.0));
    assert_eq!(vis(&left, "LeftHip"), 2, "left hip seen from the left");
    for name in ["RightHip", "RightKnee", "RightShoulder"] {
        assert_eq!(
            vis(&left, name),
            1,
            "{name} seen from the left is behind the body"
        );
    }

    let (far, _, _) = labels_from(&c, Vec3::new(0.0, 1.3, 30.0));
    assert!(
        far.iter().all(|k| k.visibility == 2),
        "far away but in view: all visible"
    );
}

#[test]
fn keypoints_outside_the_image_are_flagged_zero() {
    let Some(c) = neutral() else { return };
    // Close to the chest, the feet and head fall outside the 70° field of view.
    let (kps, _, _) = labels_from(&c, Vec3::new(0.0, 1.2, 0.6));
    assert_eq!(vis(&kps, "LeftAnkle"), 0);
    assert_eq!(vis(&kps, "RightAnkle"), 0);
    assert!(kps.iter().any(|k| k.visibility > 0));
}
