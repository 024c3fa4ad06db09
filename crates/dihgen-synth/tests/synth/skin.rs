//! Linear blend skinning on the shared samples, on a vertex with six influences (two weight
//! sets, also read back from a glTF file), and on a 15k-vertex mesh against a serial reference.

use std::f32::consts::FRAC_PI_2;

use glam::{DMat4, DVec3, Mat4, Quat, Vec3};
use serde_json::json;

use dihgen_synth::character::{Character, Joint, Pose, Skeleton, SkinWeights};
use dihgen_synth::skin::{anchor_positions, joint_positions, skin, skinning_matrices};

fn assert_close(got: &[Vec3], expected: &[Vec3], tolerance: f32) {
    assert_eq!(got.len(), expected.len());
    for (v, (g, e)) in got.iter().zip(expected).enumerate() {
        assert!(
            g.abs_diff_eq(*e, tolerance),
            "vertex {v}: got {g}, expected {e}"
        );
    }
}

#[test]
fn rest_pose_reproduces_bind_positions() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    for name in ["gltf/simple_skin.gltf", "gltf/quad_skin.glb"] {
        let c = Character::load(&assets.join(name)).unwrap();
        let rest = Pose::bind(&c.skeleton);
        let m = skinning_matrices(&c.skeleton, &rest);
        let mut out = Vec::new();
        skin(&c, &m, Mat4::IDENTITY, &mut out);
        assert_close(&out, &c.positions, 1e-5);
        let bind: Vec<Vec3> = c.anchors.iter().map(|a| a.bind_position).collect();
        assert_close(&anchor_positions(&c, &m), &bind, 1e-5);
        let origins: Vec<Vec3> = c
            .skeleton
            .joints
            .iter()
            .map(|j| j.bind_world.w_axis.truncate())
            .collect();
        assert_eq!(joint_positions(&rest), origins);
    }
}

#[test]
fn simple_skin_with_joint_1_turned_90_degrees_about_z() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let c = Character::load(&assets.join("gltf/simple_skin.gltf")).unwrap();
    // Turn joint 1 about its own origin, as the sample's animation does at t = 1 s (where
    // it reaches 90°). Both joints' bind origin is (0.5, 1, 0).
    let mut pose = Pose::bind(&c.skeleton);
    pose.joint_world[1] = c.skeleton.joints[1].bind_world * Mat4::from_rotation_z(FRAC_PI_2);
    let m = skinning_matrices(&c.skeleton, &pose);
    // Vertex v = (x, y) with weights (w0, w1): w0 * v + w1 * (c + Rz(v - c)), c = (0.5, 1),
    // Rz(x, y) = (-y, x). E.g. v4 = (0, 1), w = (.5, .5): .5 (0, 1) + .5 (.5, .5) = (.25, .75).
    let expected = [
        (0.0, 0.0),
        (1.0, 0.0),
        (0.25, 0.5),
        (1.0, 0.75),
        (0.25, 0.75),
        (0.75, 1.25),
        (0.0, 0.75),
        (0.25, 1.5),
        (-0.5, 0.5),
        (-0.5, 1.5),
    ]
    .map(|(x, y)| Vec3::new(x, y, 0.0));
    let mut out = Vec::new();
    skin(&c, &m, Mat4::IDENTITY, &mut out);
    assert_close(&out, &expected, 1e-6);

    // `post` is applied after skinning: a camera 3 m in front, turned 180° about y.
    let post = Mat4::from_rotation_translation(
        Quat::from_rotation_y(std::f32::consts::PI),
        Vec3::new(0.0, 0.0, 3.0),
    );
    skin(&c, &m, post, &mut out);
    let expected: Vec<Vec3> = expected.iter().map(|p| Vec3::new(-p.x, p.y, 3.0)).collect();
    assert_close(&out, &expected, 1e-6);
}

/// Six joints, all at the origin in the bind pose (identity inverse bind matrices).
fn six_joint_skeleton() -> Skeleton {
    Skeleton {
        joints: (0..6)
            .map(|j| Joint {
                name: format!("j{j}"),
                parent: None,
                bind_world: Mat4::IDENTITY,
            })
            .collect(),
    }
}

/// Joint j translated by (0, j, 0), and joint 5 also turned 90° about z.
fn six_joint_pose() -> Pose {
    let mut joint_world: Vec<Mat4> = (0..6)
        .map(|j| Mat4::from_translation(Vec3::new(0.0, j as f32, 0.0)))
        .collect();
    joint_world[5] *= Mat4::from_rotation_z(FRAC_PI_2);
    Pose { joint_world }
}

/// Vertex 0 = (1, 0, 0) with weights 0.3, 0.2, 0.15, 0.1 | 0.1, 0.15 on joints 0..5:
/// joints 0..4 move it to (1, j, 0), joint 5 to (0, 6, 0). So x = 1 - 0.15 = 0.85 and
/// y = 0.2 + 0.3 + 0.3 + 0.4 + 0.15 * 6 = 2.1.
const SIX_INFLUENCES: Vec3 = Vec3::new(0.85, 2.1, 0.0);

#[test]
fn vertex_with_six_influences() {
    let c = Character {
        id: "six".into(),
        skeleton: six_joint_skeleton(),
        positions: vec![Vec3::X],
        indices: vec![],
        weights: SkinWeights {
            offsets: vec![0, 6],
            joints: vec![0, 1, 2, 3, 4, 5],
            weights: vec![0.3, 0.2, 0.15, 0.1, 0.1, 0.15],
        },
        anchors: vec![],
    };
    let m = skinning_matrices(&c.skeleton, &six_joint_pose());
    let mut out = Vec::new();
    skin(&c, &m, Mat4::IDENTITY, &mut out);
    assert_close(&out, &[SIX_INFLUENCES], 1e-6);
}

#[test]
fn two_weight_sets_are_read_from_gltf() {
    // One triangle; vertex 0 has the six influences above split over JOINTS_0/WEIGHTS_0 and
    // JOINTS_1/WEIGHTS_1, vertices 1 and 2 belong to joint 5 only. No inverseBindMatrices:
    // glTF says they are then identity.
    let positions: [f32; 9] = [1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 1.0];
    let joints0: [u8; 12] = [0, 1, 2, 3, 5, 0, 0, 0, 5, 0, 0, 0];
    let weights0: [f32; 12] = [0.3, 0.2, 0.15, 0.1, 1.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0];
    let joints1: [u8; 12] = [4, 5, 0, 0, 0, 0, 0, 0, 0, 0, 0, 0];
    let weights1: [f32; 12] = [0.1, 0.15, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0];
    let mut bin: Vec<u8> = positions.iter().flat_map(|x| x.to_le_bytes()).collect();
    bin.extend(joints0);
    bin.extend(weights0.iter().flat_map(|x| x.to_le_bytes()));
    bin.extend(joints1);
    bin.extend(weights1.iter().flat_map(|x| x.to_le_bytes()));
    let view = |offset: usize, length: usize| json!({"buffer": 0, "byteOffset": offset, "byteLength": length});
    let accessor = |view: usize, component: u32, ty: &str| json!({"bufferView": view, "componentType": component, "count": 3, "type": ty});
    let doc = json!({
        "asset": {"version": "2.0"},
        "nodes": [
            {"name": "mesh", "mesh": 0, "skin": 0},
            {"name": "j0"}, {"name": "j1"}, {"name": "j2"},
            {"name": "j3"}, {"name": "j4"}, {"name": "j5"}
        ],
        "skins": [{"joints": [1, 2, 3, 4, 5, 6]}],
        "meshes": [{"primitives": [{"attributes": {
            "POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2, "JOINTS_1": 3, "WEIGHTS_1": 4
        }}]}],
        "accessors": [
            accessor(0, 5126, "VEC3"), accessor(1, 5121, "VEC4"), accessor(2, 5126, "VEC4"),
            accessor(3, 5121, "VEC4"), accessor(4, 5126, "VEC4")
        ],
        "bufferViews": [view(0, 36), view(36, 12), view(48, 48), view(96, 12), view(108, 48)],
        "buffers": [{"uri": "two%20sets.bin", "byteLength": bin.len()}],
    });
    let dir = tempfile::tempdir().unwrap();
    std::fs::write(dir.path().join("two sets.bin"), &bin).unwrap();
    let path = dir.path().join("two_sets.gltf");
    std::fs::write(&path, doc.to_string()).unwrap();

    let c = Character::load(&path).unwrap();
    assert_eq!(c.skeleton, six_joint_skeleton());
    assert_eq!(c.indices, [0, 1, 2]);
    let (joints, weights) = c.weights.influences(0);
    assert_eq!(joints, [0, 1, 2, 3, 4, 5]);
    let expected = [0.3, 0.2, 0.15, 0.1, 0.1, 0.15];
    assert!(
        weights
            .iter()
            .zip(expected)
            .all(|(w, e)| (w - e).abs() < 1e-6),
        "{weights:?}"
    );
    assert_eq!(c.weights.influences(1), (&[5u16][..], &[1.0f32][..]));

    let m = skinning_matrices(&c.skeleton, &six_joint_pose());
    let mut out = Vec::new();
    skin(&c, &m, Mat4::IDENTITY, &mut out);
    // Joint 5 maps (x, y, z) to (-y, x + 5, z).
    assert_close(
        &out,
        &[
            SIX_INFLUENCES,
            Vec3::new(-1.0, 5.0, 0.0),
            Vec3::new(0.0, 5.0, 1.0),
        ],
        1e-6,
    );
}

/// A 15k-vertex, 4-influence mesh on a 40-joint chain: the parallel skinning matches a
/// serial double-precision reference. Prints the median time of `skin` (see the report for
/// release-build numbers).
#[test]
fn large_mesh_matches_serial_reference() {
    let joints: usize = 40;
    let n = 15_000;
    let mut rng = dihgen_free_rng(7);
    let skeleton = Skeleton {
        joints: (0..joints)
            .map(|j| Joint {
                name: format!("j{j}"),
                parent: j.checked_sub(1),
                bind_world: Mat4::from_translation(Vec3::new(0.0, j as f32 * 0.05, 0.0)),
            })
            .collect(),
    };
    let mut weights = SkinWeights {
        offsets: vec![0],
        ..Default::default()
    };
    let mut positions = Vec::with_capacity(n);
    for v in 0..n {
        positions.push(Vec3::new(rng() - 0.5, rng() * 2.0, rng() - 0.5));
        let raw: [f32; 4] = [rng() + 0.01, rng() + 0.01, rng() + 0.01, rng() + 0.01];
        let total: f32 = raw.iter().sum();
        for (k, w) in raw.iter().enumerate() {
            weights.joints.push(((v + 7 * k) % joints) as u16);
            weights.weights.push(w / total);
        }
        weights.offsets.push(weights.joints.len() as u32);
    }
    let c = Character {
        id: "big".into(),
        skeleton,
        positions,
        indices: vec![],
        weights,
        anchors: vec![],
    };
    let pose = Pose {
        joint_world: c
            .skeleton
            .joints
            .iter()
            .enumerate()
            .map(|(j, joint)| joint.bind_world * Mat4::from_rotation_x(0.05 * j as f32))
            .collect(),
    };
    let post =
        Mat4::from_rotation_translation(Quat::from_rotation_y(0.3), Vec3::new(0.2, -1.0, 4.0));
    let m = skinning_matrices(&c.skeleton, &pose);

    let mut out = Vec::new();
    let mut times = Vec::new();
    for _ in 0..50 {
        let start = std::time::Instant::now();
        skin(&c, &m, post, &mut out);
        times.push(start.elapsed());
    }
    times.sort();
    eprintln!(
        "skin: {n} vertices x 4 influences, median {:?} (min {:?})",
        times[25], times[0]
    );

    let post64 = post.as_dmat4();
    for (v, got) in out.iter().enumerate() {
        let (js, ws) = c.weights.influences(v);
        let p = c.positions[v].as_dvec3();
        let blended: DVec3 = js
            .iter()
            .zip(ws)
            .map(|(&j, &w)| {
                let mj: DMat4 = pose.joint_world[j as usize].as_dmat4()
                    * c.skeleton.joints[j as usize]
                        .bind_world
                        .as_dmat4()
                        .inverse();
                mj.transform_point3(p) * w as f64
            })
            .sum();
        let expected = post64.transform_point3(blended).as_vec3();
        assert!(
            got.abs_diff_eq(expected, 1e-5),
            "vertex {v}: {got} vs {expected}"
        );
    }
}

/// A tiny deterministic generator of floats in [0, 1), independent of the crate under test.
fn dihgen_free_rng(seed: u64) -> impl FnMut() -> f32 {
    let mut state = seed;
    move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 40) as f32 / (1u64 << 24) as f32
    }
}
