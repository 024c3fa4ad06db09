//! Loading characters from glTF 2.0: the shared samples, a synthetic rig exercising the parts
//! of the format dihgen relies on, and malformed files that must fail with a clear message.

use std::path::{Path, PathBuf};

use glam::{Mat4, Quat, Vec3};
use serde_json::{json, Value};

use dihgen_synth::character::{Character, Pose};
use dihgen_testkit::assert_mentions;

fn load_err(path: &Path) -> String {
    match Character::load(path) {
        Ok(_) => panic!("{} loaded but must fail", path.display()),
        Err(e) => format!("{e:#}"),
    }
}

/// The glTF sample `name` of the shared assets, loaded (its id is the file stem); `None`
/// without them.
fn shared_sample(name: &str) -> Option<Character> {
    let path = dihgen_testkit::assets()?.join("gltf").join(name);
    let c = Character::load(&path).unwrap();
    assert_eq!(
        Some(c.id.as_str()),
        path.file_stem().and_then(|s| s.to_str())
    );
    Some(c)
}

fn joint_names(c: &Character) -> Vec<&str> {
    c.skeleton.joints.iter().map(|j| j.name.as_str()).collect()
}

#[test]
fn simple_skin_sample() {
    let Some(c) = shared_sample("simple_skin.gltf") else {
        return;
    };
    // Nodes 1 and 2 are the joints; node 2 is a child of node 1.
    let names = joint_names(&c);
    assert_eq!(names, ["node_1", "node_2"]);
    let parents: Vec<_> = c.skeleton.joints.iter().map(|j| j.parent).collect();
    assert_eq!(parents, [None, Some(0)]);
    // Both inverse bind matrices are translate(-0.5, -1, 0).
    for joint in &c.skeleton.joints {
        let expected = Mat4::from_translation(Vec3::new(0.5, 1.0, 0.0));
        assert!(joint.bind_world.abs_diff_eq(expected, 1e-7), "{joint:?}");
    }
    // 10 vertices in two columns x = 0, 1 at y = 0, 0.5, ..., 2; 8 triangles.
    assert_eq!(c.positions.len(), 10);
    for (v, p) in c.positions.iter().enumerate() {
        assert_eq!(*p, Vec3::new((v % 2) as f32, (v / 2) as f32 * 0.5, 0.0));
    }
    assert_eq!(c.indices.len(), 24);
    assert_eq!(&c.indices[..6], &[0, 1, 3, 0, 3, 2]);
    // Weights of joint 1 grow 0, 0.25, ..., 1 with the row; zero weights are dropped.
    assert_eq!(c.weights.len(), 10);
    assert_eq!(c.weights.offsets, [0, 1, 2, 4, 6, 8, 10, 12, 14, 15, 16]);
    for v in 0..10 {
        let w1 = (v / 2) as f32 * 0.25;
        let expected: Vec<(u16, f32)> = [(0, 1.0 - w1), (1, w1)]
            .into_iter()
            .filter(|&(_, w)| w > 0.0)
            .collect();
        let (joints, weights) = c.weights.influences(v);
        let got: Vec<(u16, f32)> = joints
            .iter()
            .copied()
            .zip(weights.iter().copied())
            .collect();
        assert_eq!(got, expected, "vertex {v}");
    }
    assert!(c.anchors.is_empty());
    assert_eq!(
        Pose::bind(&c.skeleton).joint_world[1],
        c.skeleton.joints[1].bind_world
    );
}

#[test]
fn quad_skin_sample_reads_three_weight_sets() {
    let Some(c) = shared_sample("quad_skin.glb") else {
        return;
    };
    let names = joint_names(&c);
    let expected = [
        "000", "001", "002", "003", "009", "004", "005", "006", "007", "008",
    ];
    assert_eq!(names, expected.map(|n| format!("Bone.{n}")));
    // The bones hang from the non-joint "Armature" node: all are roots.
    assert!(c.skeleton.joints.iter().all(|j| j.parent.is_none()));
    // All ten inverse bind matrices are the same (almost) rotation of -90° about x.
    let ibm = Mat4::from_cols_array(&[
        1.0,
        2.295_088e-16,
        1.514_955_4e-8,
        0.0,
        -1.514_955_4e-8,
        -1.192_092_9e-7,
        1.0,
        0.0,
        2.035_476_5e-15,
        -1.0,
        -1.343_588_4e-7,
        0.0,
        0.0,
        0.0,
        0.0,
        1.0,
    ]);
    for joint in &c.skeleton.joints {
        assert!((joint.bind_world * ibm).abs_diff_eq(Mat4::IDENTITY, 1e-6));
    }
    assert_eq!(c.positions.len(), 4);
    assert_eq!(c.positions[0], Vec3::new(-1.0, -1.0, 1.343_588_3e-7));
    assert_eq!(c.indices, [0, 1, 2, 0, 2, 3]);
    // Non-zero influences over JOINTS_0..2 per vertex: 10, 5, 4 and 5.
    assert_eq!(c.weights.offsets, [0, 10, 15, 19, 24]);
    let (joints, weights) = c.weights.influences(2);
    assert_eq!(joints, [0, 1, 2, 3]);
    let expected = [0.056_583_096, 0.499_026_36, 0.040_767_58, 0.403_622_96];
    for (w, e) in weights.iter().zip(expected) {
        assert!((w - e).abs() < 1e-6, "{weights:?}");
    }
    for v in 0..4 {
        let sum: f32 = c.weights.influences(v).1.iter().sum();
        assert!((sum - 1.0).abs() < 1e-6);
    }
    // Vertex 0: joint 2 is named Bone.002 and gets WEIGHTS_2's 0.004876.
    let (joints, weights) = c.weights.influences(0);
    let k = joints.iter().position(|&j| j == 2).unwrap();
    assert!((weights[k] - 0.004_876_427).abs() < 1e-7);
    // Each bone has a child "Bone.xxx_end" one unit along the bone: an anchor.
    assert_eq!(c.anchors.len(), 10);
    let end = c.anchor("Bone.009_end").unwrap();
    assert_eq!(end.joint, c.joint_index("Bone.009").unwrap());
    assert!(end
        .bind_position
        .abs_diff_eq(Vec3::new(0.0, 0.0, -1.0), 1e-6));
    assert!(c.anchor("HeadTop").is_none());
    assert!(c.joint_index("Bone.010").is_none());
}

#[test]
fn malformed_samples_fail_naming_file_and_defect() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let dir = assets.join("gltf/malformed");
    let cases: &[(&str, &[&str])] = &[
        // Positions are ±inf; the file also has no skin, but the data defect comes first.
        (
            "BoxWithInfinites.glb",
            &[
                "POSITION accessor 2 (unnamed)",
                "24 of 24 positions are not finite",
                "-inf",
            ],
        ),
        (
            "IncorrectVertexArrays/Cube.gltf",
            &[
                "mesh 1 'TruncatedCube' primitive 0",
                "multiple of 3 vertices without indices, found 35",
                "mesh 5 'TruncatedIndexedCube' primitive 0",
                "multiple of 3 indices, found 35",
            ],
        ),
        (
            "MissingBin.gltf",
            &["buffer 0", "BoxTextured0.bin", "No such file"],
        ),
        (
            "sceneWrongType.gltf",
            &["invalid type: string \"hello\"", "line 6"],
        ),
        (
            "wrongTypes/badArray.gltf",
            &["expected a sequence", "line 44"],
        ),
        (
            "wrongTypes/badNumber.gltf",
            &["\"not a number\", expected f32", "line 132"],
        ),
        (
            "wrongTypes/badObject.gltf",
            &["\"not an object\"", "line 125"],
        ),
        (
            "wrongTypes/badString.gltf",
            &["integer `42`, expected a string", "line 12"],
        ),
        ("wrongTypes/badUint.gltf", &["integer `-1`", "line 128"]),
    ];
    for (name, parts) in cases {
        let path = dir.join(name);
        let message = load_err(&path);
        assert_mentions(&message, &[&path.display().to_string()]);
        assert_mentions(&message, parts);
    }
    // Defect first, then the missing skin, both reported.
    let message = load_err(&dir.join("BoxWithInfinites.glb"));
    let defect = message.find("not finite").unwrap();
    let no_skin = message.find("has no skin").unwrap();
    assert!(defect < no_skin, "{message}");
}

/// A small rig in glTF form, written as `.gltf` + external `.bin`: Hips → (Twist, not a
/// joint) → Spine → Head, with HeadTop and the eyes under Head, and a body mesh of a
/// triangle strip (u8 joints, normalized u8 weights) and a triangle fan (u16 indices and
/// joints, float weights). The skin lists its joints child-first.
struct Rig {
    json: Value,
    strip_positions: Vec<f32>,
    strip_joints: Vec<u8>,
    strip_weights: Vec<u8>,
    fan_indices: Vec<u16>,
    fan_joints: Vec<u16>,
    fan_weights: Vec<f32>,
    ibms: Vec<f32>,
    /// JSON edits applied last: (JSON pointer, new value).
    patches: Vec<(&'static str, Value)>,
}

/// Node local transforms of the rig: (translation, rotation).
fn rig_nodes() -> Vec<(&'static str, Vec3, Quat, Vec<usize>)> {
    let half = std::f32::consts::FRAC_PI_2;
    vec![
        ("Body", Vec3::ZERO, Quat::IDENTITY, vec![]),
        ("Armature", Vec3::ZERO, Quat::IDENTITY, vec![2]),
        ("Hips", Vec3::new(0.0, 1.0, 0.0), Quat::IDENTITY, vec![3]),
        ("Twist", Vec3::new(0.0, 0.25, 0.0), Quat::IDENTITY, vec![4]),
        ("Spine", Vec3::new(0.0, 0.25, 0.0), Quat::IDENTITY, vec![5]),
        (
            "Head",
            Vec3::new(0.0, 0.5, 0.0),
            Quat::from_rotation_y(half),
            vec![6, 7, 8],
        ),
        ("HeadTop", Vec3::new(0.0, 0.2, 0.0), Quat::IDENTITY, vec![]),
        (
            "LeftEye",
            Vec3::new(0.03, 0.1, 0.08),
            Quat::IDENTITY,
            vec![],
        ),
        (
            "RightEye",
            Vec3::new(-0.03, 0.1, 0.08),
            Quat::IDENTITY,
            vec![],
        ),
    ]
}

/// Skin joint order (node indices), children before parents on purpose.
const SKIN_JOINTS: [usize; 3] = [5, 2, 4];

impl Rig {
    fn new() -> Rig {
        let nodes = rig_nodes();
        let world = |mut n: usize| {
            let mut m = Mat4::IDENTITY;
            loop {
                let (_, t, r, _) = &nodes[n];
                m = Mat4::from_rotation_translation(*r, *t) * m;
                match nodes.iter().position(|(_, _, _, c)| c.contains(&n)) {
                    Some(p) => n = p,
                    None => return m,
                }
            }
        };
        let ibms = SKIN_JOINTS
            .iter()
            .flat_map(|&n| world(n).inverse().to_cols_array())
            .collect();
        let json_nodes: Vec<Value> = nodes
            .iter()
            .enumerate()
            .map(|(i, (name, t, r, children))| {
                let mut node = json!({"name": name, "translation": t.to_array(),
                                      "rotation": r.to_array()});
                if !children.is_empty() {
                    node["children"] = json!(children);
                }
                if i == 0 {
                    node["mesh"] = json!(0);
                    node["skin"] = json!(0);
                }
                node
            })
            .collect();
        Rig {
            json: json!({
                "asset": {"version": "2.0"},
                "scene": 0,
                "scenes": [{"nodes": [0, 1]}],
                "nodes": json_nodes,
                "skins": [{"joints": SKIN_JOINTS, "inverseBindMatrices": 7}],
                "meshes": [{"name": "Body", "primitives": [
                    {"mode": 5, "attributes": {"POSITION": 0, "JOINTS_0": 1, "WEIGHTS_0": 2}},
                    {"mode": 6, "indices": 3,
                     "attributes": {"POSITION": 4, "JOINTS_0": 5, "WEIGHTS_0": 6}}
                ]}],
            }),
            strip_positions: vec![0.0, 1.0, 0.0, 0.2, 1.0, 0.0, 0.0, 1.5, 0.0, 0.2, 1.5, 0.0],
            // Skin joint 1 is Hips, 2 is Spine, 0 is Head.
            strip_joints: vec![1, 2, 0, 0, 1, 2, 0, 0, 1, 2, 0, 0, 1, 2, 0, 0],
            strip_weights: vec![255, 0, 0, 0, 255, 0, 0, 0, 128, 127, 0, 0, 0, 255, 0, 0],
            fan_indices: vec![0, 1, 2, 3],
            fan_joints: vec![0; 16],
            fan_weights: [1.0, 0.0, 0.0, 0.0].repeat(4),
            ibms,
            patches: vec![],
        }
    }

    /// Writes `<dir>/<name>.gltf` and `<name>.bin` and returns the `.gltf` path.
    fn write(mut self, dir: &Path, name: &str) -> PathBuf {
        let fan_positions: Vec<f32> = (0..4)
            .flat_map(|k| [0.1 * (k % 2) as f32, 2.0 + 0.1 * (k / 2) as f32, 0.1])
            .collect();
        let mut bin = Vec::new();
        let mut views = Vec::new();
        let mut push = |bytes: &[u8]| {
            views.push(json!({"buffer": 0, "byteOffset": bin.len(), "byteLength": bytes.len()}));
            bin.extend_from_slice(bytes);
            bin.resize(bin.len().next_multiple_of(4), 0);
        };
        let f32s = |v: &[f32]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let u16s = |v: &[u16]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        push(&f32s(&self.strip_positions));
        push(&self.strip_joints);
        push(&self.strip_weights);
        push(&u16s(&self.fan_indices));
        push(&f32s(&fan_positions));
        push(&u16s(&self.fan_joints));
        push(&f32s(&self.fan_weights));
        push(&f32s(&self.ibms));
        let acc = |view: usize, component: u32, count: usize, ty: &str, normalized: bool| {
            json!({"bufferView": view, "componentType": component, "count": count,
                   "type": ty, "normalized": normalized})
        };
        let accessors = [
            acc(0, 5126, self.strip_positions.len() / 3, "VEC3", false),
            acc(1, 5121, self.strip_joints.len() / 4, "VEC4", false),
            acc(2, 5121, self.strip_weights.len() / 4, "VEC4", true),
            acc(3, 5123, self.fan_indices.len(), "SCALAR", false),
            acc(4, 5126, 4, "VEC3", false),
            acc(5, 5123, self.fan_joints.len() / 4, "VEC4", false),
            acc(6, 5126, self.fan_weights.len() / 4, "VEC4", false),
            acc(7, 5126, self.ibms.len() / 16, "MAT4", false),
        ];
        let json = &mut self.json;
        json["accessors"] = json!(accessors);
        json["bufferViews"] = json!(views);
        json["buffers"] = json!([{"uri": format!("{name}.bin"), "byteLength": bin.len()}]);
        for (pointer, value) in self.patches {
            let (parent, key) = pointer.rsplit_once('/').unwrap();
            match json.pointer_mut(parent).expect("patched path exists") {
                Value::Array(items) => items[key.parse::<usize>().unwrap()] = value,
                object => object[key] = value,
            }
        }
        std::fs::write(dir.join(format!("{name}.bin")), bin).unwrap();
        let path = dir.join(format!("{name}.gltf"));
        std::fs::write(&path, serde_json::to_string_pretty(json).unwrap()).unwrap();
        path
    }
}

#[test]
fn rig_joints_anchors_and_primitives() {
    let dir = tempfile::tempdir().unwrap();
    let c = Character::load(&Rig::new().write(dir.path(), "rig")).unwrap();
    assert_eq!(c.id, "rig");
    let names = joint_names(&c);
    assert_eq!(names, ["Hips", "Spine", "Head"]);
    let parents: Vec<_> = c.skeleton.joints.iter().map(|j| j.parent).collect();
    assert_eq!(parents, [None, Some(0), Some(1)]);
    let head = c.skeleton.joints[c.joint_index("Head").unwrap()].bind_world;
    assert!(head.abs_diff_eq(
        Mat4::from_rotation_translation(
            Quat::from_rotation_y(std::f32::consts::FRAC_PI_2),
            Vec3::new(0.0, 2.0, 0.0)
        ),
        1e-6
    ));

    // Anchors: the non-joint children of joints (Twist under Hips, and the head points).
    let anchors: Vec<&str> = c.anchors.iter().map(|a| a.name.as_str()).collect();
    assert_eq!(anchors, ["Twist", "HeadTop", "LeftEye", "RightEye"]);
    let expect = [
        ("Twist", 0, Vec3::new(0.0, 1.25, 0.0)),
        ("HeadTop", 2, Vec3::new(0.0, 2.2, 0.0)),
        // Head is turned 90° about y: local (x, y, z) becomes (z, y, -x).
        ("LeftEye", 2, Vec3::new(0.08, 2.1, -0.03)),
        ("RightEye", 2, Vec3::new(0.08, 2.1, 0.03)),
    ];
    for (name, joint, position) in expect {
        let a = c.anchor(name).unwrap();
        assert_eq!(a.joint, joint, "{name}");
        assert!(a.bind_position.abs_diff_eq(position, 1e-6), "{name}: {a:?}");
    }

    // Strip (0,1,2), (1,3,2); fan (1,2,0), (2,3,0) offset by the strip's 4 vertices.
    assert_eq!(c.positions.len(), 8);
    assert_eq!(c.indices, [0, 1, 2, 1, 3, 2, 5, 6, 4, 6, 7, 4]);
    assert_eq!(c.positions[7], Vec3::new(0.1, 2.1, 0.1));
    // Skin joints remapped: skin 1 (Hips) → 0, 2 (Spine) → 1, 0 (Head) → 2.
    assert_eq!(c.weights.influences(0), (&[0u16][..], &[1.0f32][..]));
    assert_eq!(c.weights.influences(2).0, [0, 1]);
    let w = c.weights.influences(2).1;
    assert!((w[0] - 128.0 / 255.0).abs() < 1e-6 && (w[1] - 127.0 / 255.0).abs() < 1e-6);
    assert_eq!(c.weights.influences(3), (&[1u16][..], &[1.0f32][..]));
    for v in 4..8 {
        assert_eq!(c.weights.influences(v), (&[2u16][..], &[1.0f32][..]));
    }
}

/// Writes a broken variant of the rig and returns the load error and the file name.
fn broken(edit: impl FnOnce(&mut Rig)) -> (String, String) {
    let dir = tempfile::tempdir().unwrap();
    let mut rig = Rig::new();
    edit(&mut rig);
    let path = rig.write(dir.path(), "broken");
    (load_err(&path), path.display().to_string())
}

#[test]
fn rig_defects_are_reported() {
    type Edit = Box<dyn FnOnce(&mut Rig)>;
    let cases: Vec<(Edit, &[&str])> = vec![
        (
            Box::new(|r| r.strip_joints[4] = 7),
            &[
                "primitive 0",
                "vertex 1: JOINTS_0 has joint 7, but the skin has 3 joints",
            ],
        ),
        (
            Box::new(|r| r.strip_weights[4] = 0),
            &[
                "mesh 0 'Body' primitive 0",
                "vertex 1 has no non-zero weight",
            ],
        ),
        (
            Box::new(|r| r.fan_weights[5] = f32::NAN),
            &[
                "primitive 1",
                "WEIGHTS_0 accessor 6 (unnamed)",
                "vertex 1 has weight NaN",
            ],
        ),
        (
            Box::new(|r| r.fan_weights[0] = -0.5),
            &["WEIGHTS_0 accessor 6", "vertex 0 has weight -0.5"],
        ),
        (
            // gltf-json's validator would index the accessors with it and panic.
            Box::new(|r| {
                r.patches
                    .push(("/meshes/0/primitives/0/attributes/POSITION", json!(99)))
            }),
            &[
                "not a valid glTF 2.0 file",
                "meshes[0].primitives[0].attributes",
                "refers to accessor 99, but there are",
            ],
        ),
        (
            Box::new(|r| r.fan_weights[0] = 0.5),
            &[
                "mesh 0 'Body' primitive 1",
                "vertex 0: its weights (WEIGHTS_0) sum to 0.5, expected 1",
            ],
        ),
        (
            Box::new(|r| r.fan_indices[2] = 9),
            &[
                "indices accessor 3 (unnamed)",
                "index 2 is 9 but there are only 4 vertices",
            ],
        ),
        (
            Box::new(|r| r.fan_joints.truncate(12)),
            &["attribute JOINTS_0 (accessor 5 (unnamed)) has 3 elements but POSITION has 4"],
        ),
        (
            Box::new(|r| r.ibms[17] = f32::INFINITY),
            &[
                "skin 0",
                "inverseBindMatrices accessor 7",
                "matrix 1 has a non-finite value",
            ],
        ),
        (
            Box::new(|r| {
                r.patches
                    .push(("/nodes/2/translation", json!([1e39, 0, 0])))
            }),
            &[
                "node 2 'Hips'",
                "transform has a non-finite value",
                "translation: [inf, 0.0, 0.0]",
            ],
        ),
        (
            Box::new(|r| r.patches.push(("/meshes/0/primitives/1/mode", json!(1)))),
            &["primitive 1", "mode Lines is not supported"],
        ),
        (
            Box::new(|r| {
                let attributes = "/meshes/0/primitives/0/attributes";
                let mut value = r.json.pointer(attributes).unwrap().clone();
                value["WEIGHTS_1"] = json!(2);
                r.patches.push((attributes, value));
            }),
            &["primitive 0", "has WEIGHTS_1 but no JOINTS_1"],
        ),
        (
            Box::new(|r| {
                // The indices claim 40 u16 values from an 8-byte view.
                r.patches.push(("/accessors/3/count", json!(40)));
            }),
            &[
                "indices accessor 3",
                "40 elements of 2 bytes",
                "buffer view 3 has 8",
            ],
        ),
        (
            // Must fail on the bounds, not abort allocating 10^12 matrices.
            Box::new(|r| {
                r.patches
                    .push(("/accessors/7/count", json!(1_000_000_000_000u64)))
            }),
            &[
                "inverseBindMatrices accessor 7",
                "1000000000000 elements of 64 bytes",
            ],
        ),
        (
            Box::new(|r| {
                r.patches
                    .push(("/nodes/0", json!({"name": "Body", "mesh": 0})))
            }),
            &["has no skin on any mesh node: dihgen needs a rigged character"],
        ),
    ];
    for (edit, parts) in cases {
        let (message, file) = broken(edit);
        assert_mentions(&message, &[&file]);
        assert_mentions(&message, parts);
    }
}

#[test]
fn missing_file_is_named() {
    let message = load_err(Path::new("/nonexistent/dir/character.glb"));
    assert_mentions(
        &message,
        &["/nonexistent/dir/character.glb", "No such file"],
    );
}

#[test]
fn sparse_accessors_are_applied() {
    // Fan positions get one sparse substitution: element 0 (the fan's index data starts with
    // u16 0) takes the first strip position, (0, 1, 0).
    let mut rig = Rig::new();
    let sparse = json!({"count": 1, "indices": {"bufferView": 3, "componentType": 5123},
                        "values": {"bufferView": 0}});
    rig.patches.push(("/accessors/4/sparse", sparse));
    let dir = tempfile::tempdir().unwrap();
    let plain = Character::load(&Rig::new().write(dir.path(), "plain")).unwrap();
    let c = Character::load(&rig.write(dir.path(), "sparse")).unwrap();
    assert_eq!(plain.positions[4], Vec3::new(0.0, 2.0, 0.1));
    assert_eq!(c.positions[4], Vec3::new(0.0, 1.0, 0.0));
    assert_eq!(c.positions[5..], plain.positions[5..]);
}
