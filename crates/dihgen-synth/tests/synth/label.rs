//! Keypoint visibility by body part on real rendered MakeHuman characters, in hand-built
//! scenes: the body's own flesh and clothes over a joint leave it visible, a forearm, another
//! person or a prop in front occludes it, and the eyes are seen from the front only.

use glam::{Mat4, Vec3};

use dihgen_render::{MeshRef, RenderOptions, Scene, SoftRenderer};
use dihgen_synth::character::{Character, Pose};
use dihgen_synth::parts::sort_by_part;
use dihgen_synth::rig::KeypointRig;
use dihgen_synth::skin;
use dihgen_types::camera::{Camera, Intrinsics};
use dihgen_types::label::{self, keypoint_index};
use dihgen_types::part::Part;
use dihgen_types::sample::Keypoint;

/// MakeHuman's default body, undressed, built from `.deps/mpfb2`; None (with a skip message)
/// when that folder is absent.
fn neutral() -> Option<Character> {
    let dir = dihgen_testkit::mpfb2()?;
    let spec = &dihgen_authoring::makehuman::default_specs()[0];
    Some(dihgen_authoring::makehuman::build(&dir, spec).unwrap())
}

/// A character of the committed default cast (`f07` wears trousers, a pullover, a coat and
/// long hair).
fn cast(id: &str) -> Character {
    Character::load(&dihgen_testkit::repo().join(format!("characters/{id}.glb"))).unwrap()
}

/// What a hand-built scene adds in front of the character.
enum Extra {
    None,
    /// A second copy of the character (mask 2), moved this far toward the camera.
    Person(f32),
    /// The character's own left forearm (mask 1), moved in front of its right hip.
    Forearm,
    /// A 20 cm cube (a prop, mask 255) this far in front of the right hip.
    Prop(f32),
}

/// Labels the rest pose of `character` seen from `eye`, aimed at the hips, with `extra` in the
/// scene: the keypoints of person 1, the depth and the part map.
fn labels_with(
    character: &Character,
    eye: Vec3,
    extra: Extra,
) -> (Vec<Keypoint>, Vec<f32>, Vec<u8>, Intrinsics) {
    let mut c = character.clone();
    let parts = sort_by_part(&mut c).unwrap();
    let k = Intrinsics::kinect_v2();
    let pose = Pose::bind(&c.skeleton);
    let world = KeypointRig::new(&c).unwrap().world_positions(&pose);
    let hip = world[keypoint_index("RightHip").unwrap()];
    let cam = Camera::look_at(k, eye, Vec3::new(0.0, 1.0, 0.0));
    let to_eye = (eye - hip).normalize();
    let skinned = |post: Mat4| {
        let mut v = Vec::new();
        let m = skin::skinning_matrices(&c.skeleton, &pose);
        skin::skin(&c, &m, cam.world_to_camera * post, &mut v);
        v
    };
    let body = skinned(Mat4::IDENTITY);
    let mut meshes = vec![MeshRef {
        positions: &body,
        indices: &c.indices,
        mask_id: 1,
        parts: &parts,
    }];
    let (moved, forearm, forearm_parts, forearm_idx, cube);
    let cube_idx: Vec<u32> = CUBE.iter().flatten().copied().collect();
    let cube_parts = [Part::Prop.id(); 12];
    match extra {
        Extra::None => {}
        Extra::Person(d) => {
            moved = skinned(Mat4::from_translation(to_eye * d));
            meshes.push(MeshRef {
                positions: &moved,
                indices: &c.indices,
                mask_id: 2,
                parts: &parts,
            });
        }
        Extra::Forearm => {
            let arm = Part::ForearmLeft.id();
            let (mut idx, mut centre, mut n) = (Vec::new(), Vec3::ZERO, 0.0);
            for (t, &p) in c.indices.chunks_exact(3).zip(&parts) {
                if p == arm {
                    idx.extend_from_slice(t);
                    for &v in t {
                        centre += c.positions[v as usize];
                        n += 1.0;
                    }
                }
            }
            let shift = hip + to_eye * 0.2 - centre / n;
            forearm = skinned(Mat4::from_translation(shift));
            forearm_parts = vec![arm; idx.len() / 3];
            forearm_idx = idx;
            meshes.push(MeshRef {
                positions: &forearm,
                indices: &forearm_idx,
                mask_id: 1,
                parts: &forearm_parts,
            });
        }
        Extra::Prop(d) => {
            let centre = hip + to_eye * d;
            cube = CORNERS
                .iter()
                .map(|c| {
                    cam.world_to_camera
                        .transform_point3(centre + Vec3::from(*c) * 0.1)
                })
                .collect::<Vec<_>>();
            meshes.push(MeshRef {
                positions: &cube,
                indices: &cube_idx,
                mask_id: 255,
                parts: &cube_parts,
            });
        }
    }
    let renderer = SoftRenderer::new(k, RenderOptions::default()).unwrap();
    let frame = renderer.render(&[Scene { meshes }]).unwrap().remove(0);
    let mut kps = label::project(&cam, &world);
    let surfaces = label::Surfaces {
        width: k.width,
        depth: &frame.depth,
        mask: &frame.mask,
        parts: &frame.parts,
    };
    label::apply_visibility(
        &mut kps,
        1,
        &surfaces,
        label::LabelConfig::default().visibility_tolerance,
    );
    (kps, frame.depth, frame.parts, k)
}

const CORNERS: [[f32; 3]; 8] = [
    [-1.0, -1.0, -1.0],
    [1.0, -1.0, -1.0],
    [1.0, 1.0, -1.0],
    [-1.0, 1.0, -1.0],
    [-1.0, -1.0, 1.0],
    [1.0, -1.0, 1.0],
    [1.0, 1.0, 1.0],
    [-1.0, 1.0, 1.0],
];

const CUBE: [[u32; 3]; 12] = [
    [0, 1, 2],
    [0, 2, 3],
    [4, 6, 5],
    [4, 7, 6],
    [0, 4, 5],
    [0, 5, 1],
    [3, 2, 6],
    [3, 6, 7],
    [0, 3, 7],
    [0, 7, 4],
    [1, 5, 6],
    [1, 6, 2],
];

fn vis(kps: &[Keypoint], name: &str) -> u8 {
    kps[keypoint_index(name).unwrap()].visibility
}

/// The character faces +Z; its left is +X.
const FRONT: Vec3 = Vec3::new(0.0, 1.3, 2.5);
const BACK: Vec3 = Vec3::new(0.0, 1.3, -2.5);
const LEFT: Vec3 = Vec3::new(2.5, 0.9, 0.0);

#[test]
fn own_clothes_leave_joints_visible_and_the_back_of_the_head_hides_the_eyes() {
    let coat = cast("f07");
    let (front, depth, parts, k) = labels_with(&coat, FRONT, Extra::None);
    for name in [
        "LeftEye", "RightEye", "Neck", "Head", "HeadTop", "LeftHip", "RightHip",
    ] {
        assert_eq!(
            vis(&front, name),
            2,
            "{name} under the coat, seen from the front"
        );
    }
    // The part seen at the hips is the pelvis or thigh of their side, through the coat.
    let at = |kp: &Keypoint| {
        kp.pixel[1].round() as usize * k.width as usize + kp.pixel[0].round() as usize
    };
    let left_hip = &front[keypoint_index("LeftHip").unwrap()];
    assert!(
        [Part::PelvisLeft.id(), Part::ThighLeft.id()].contains(&parts[at(left_hip)]),
        "part {} at the left hip",
        parts[at(left_hip)]
    );
    assert!(depth[at(left_hip)] < left_hip.camera[2]);

    let (back, _, _, _) = labels_with(&coat, BACK, Extra::None);
    for name in ["LeftEye", "RightEye"] {
        assert_eq!(vis(&back, name), 1, "{name} seen from behind");
    }
    assert_eq!(
        vis(&back, "Head"),
        2,
        "the skull and hair over the head centre"
    );

    let (left, _, _, _) = labels_with(&coat, LEFT, Extra::None);
    assert_eq!(vis(&left, "LeftHip"), 2, "left hip seen from the left");
    for name in ["RightHip", "RightKnee", "RightShoulder", "RightEye"] {
        assert_eq!(
            vis(&left, name),
            1,
            "{name} seen from the left is behind the body"
        );
    }
}

#[test]
fn a_forearm_another_person_or_a_prop_in_front_occludes_the_hip() {
    let c = cast("f07");
    let (alone, _, _, _) = labels_with(&c, FRONT, Extra::None);
    assert_eq!(vis(&alone, "RightHip"), 2);
    let (arm, _, _, _) = labels_with(&c, FRONT, Extra::Forearm);
    assert_eq!(
        vis(&arm, "RightHip"),
        1,
        "the left forearm across the right hip"
    );
    assert_eq!(vis(&arm, "LeftHip"), 2);
    // Closer than the 0.35 m tolerance: only whose surface it is tells.
    let (person, _, _, _) = labels_with(&c, FRONT, Extra::Person(0.3));
    assert_eq!(vis(&person, "RightHip"), 1, "a second person in front");
    assert_eq!(vis(&person, "Neck"), 1);
    let (prop, _, _, _) = labels_with(&c, FRONT, Extra::Prop(0.3));
    assert_eq!(vis(&prop, "RightHip"), 1, "a box in front of the hip");
    assert_eq!(vis(&prop, "LeftEye"), 2);
}

#[test]
fn an_undressed_body_is_labelled_like_a_dressed_one() {
    let Some(c) = neutral() else { return };
    let (front, _, _, _) = labels_with(&c, FRONT, Extra::None);
    for name in [
        "LeftEye", "RightEye", "Neck", "LeftHip", "RightHip", "LeftKnee", "HeadTop",
    ] {
        assert_eq!(vis(&front, name), 2, "{name} seen from the front");
    }
    let (back, _, _, _) = labels_with(&c, BACK, Extra::None);
    assert_eq!(vis(&back, "LeftEye"), 1);
    let (far, _, _, _) = labels_with(&c, Vec3::new(0.0, 1.3, 30.0), Extra::None);
    assert!(
        far.iter()
            .filter(|k| !k.name.ends_with("Eye") && k.name != "HeadTop")
            .all(|k| k.visibility == 2),
        "far away but in view: all but the surface keypoints visible: {:?}",
        far.iter().map(|k| k.visibility).collect::<Vec<_>>()
    );
}

#[test]
fn keypoints_outside_the_image_are_flagged_zero() {
    let c = cast("f07");
    // Close to the hips, the feet and head fall outside the 70° field of view.
    let (kps, _, _, _) = labels_with(&c, Vec3::new(0.0, 1.0, 0.6), Extra::None);
    assert_eq!(vis(&kps, "LeftAnkle"), 0);
    assert_eq!(vis(&kps, "HeadTop"), 0);
    assert!(kps.iter().any(|k| k.visibility > 0));
}
