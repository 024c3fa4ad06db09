//! Builds the reference MakeHuman characters of `makehuman::default_specs` from `.deps/mpfb2`
//! (see `scripts/fetch-anny.sh`) and checks their geometry, rig, skin, anchors and glTF
//! encoding, and that builds are reproducible. The committed default cast is checked by
//! `tests/default_cast.rs`.

use std::path::{Path, PathBuf};
use std::process::Command;

use glam::Vec3;

use dihgen_authoring::makehuman::{self, Built, CharacterSpec};
use dihgen_synth::character::Character;

fn build_all(dir: &Path) -> Vec<(CharacterSpec, Built)> {
    makehuman::default_specs()
        .into_iter()
        .map(|s| {
            let b = makehuman::build_detailed(dir, &s).unwrap();
            (s, b)
        })
        .collect()
}

fn joint(c: &Character, name: &str) -> Vec3 {
    let j = c
        .skeleton
        .joints
        .iter()
        .find(|j| j.name == name)
        .unwrap_or_else(|| panic!("joint {name}"));
    j.bind_world.w_axis.truncate()
}

fn anchor(c: &Character, name: &str) -> Vec3 {
    c.anchors
        .iter()
        .find(|a| a.name == name)
        .unwrap_or_else(|| panic!("anchor {name}"))
        .bind_position
}

fn glb_bytes(spec: &CharacterSpec, c: &Character) -> Vec<u8> {
    dihgen_authoring::glb::to_glb(c, &serde_json::to_value(spec.params).unwrap()).unwrap()
}

const CMU_JOINTS: [&str; 31] = [
    "Hips",
    "LHipJoint",
    "LeftUpLeg",
    "LeftLeg",
    "LeftFoot",
    "LeftToeBase",
    "RHipJoint",
    "RightUpLeg",
    "RightLeg",
    "RightFoot",
    "RightToeBase",
    "LowerBack",
    "Spine",
    "Spine1",
    "Neck",
    "Neck1",
    "Head",
    "LeftShoulder",
    "LeftArm",
    "LeftForeArm",
    "LeftHand",
    "LeftFingerBase",
    "LeftHandFinger1",
    "LThumb",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RightFingerBase",
    "RightHandFinger1",
    "RThumb",
];

#[test]
fn default_characters_are_sound() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let built = build_all(&dir);
    let neutral = &built[0].1.character;
    for (spec, b) in &built {
        let c = &b.character;
        let id = &spec.id;
        // Only the body surface: every vertex of the `body` group, nothing else.
        assert_eq!(b.body_group_vertices, 13380, "{id}");
        assert_eq!(
            c.positions.len(),
            b.body_group_vertices,
            "{id}: helper vertices in output"
        );
        assert_eq!(c.indices.len(), 13378 * 2 * 3, "{id}: triangles");
        assert!(c.indices.iter().all(|&i| (i as usize) < c.positions.len()));

        // Placement: feet on the floor, centred between the hips, plausible height.
        let min = c.positions.iter().fold(Vec3::INFINITY, |a, p| a.min(*p));
        let max = c
            .positions
            .iter()
            .fold(Vec3::NEG_INFINITY, |a, p| a.max(*p));
        assert!(min.y.abs() < 1e-6, "{id}: lowest vertex at y = {}", min.y);
        let height = max.y - min.y;
        let (le, re, top) = (
            anchor(c, "LeftEye"),
            anchor(c, "RightEye"),
            anchor(c, "HeadTop"),
        );
        eprintln!("{id}: height {height:.4} m, eyes {le} {re}, head top {top}");
        assert!((1.55..1.95).contains(&height), "{id}: height {height} m");
        let hips = (joint(c, "LeftUpLeg") + joint(c, "RightUpLeg")) / 2.0;
        assert!(
            hips.x.abs() < 1e-5 && hips.z.abs() < 1e-5,
            "{id}: hip centre {hips}"
        );

        // Skeleton: the 31 CMU joints, parents first.
        assert_eq!(c.skeleton.joints.len(), 31);
        for name in CMU_JOINTS {
            joint(c, name);
        }
        for (k, j) in c.skeleton.joints.iter().enumerate() {
            assert!(
                j.parent.is_none_or(|p| p < k),
                "{id}: {} before its parent",
                j.name
            );
        }
        assert_eq!(c.skeleton.joints[0].name, "Hips");
        assert!(c.skeleton.joints[1..].iter().all(|j| j.parent.is_some()));

        // The character's left is +X, it faces +Z, and left/right mirror each other.
        for (l, r) in [
            ("LeftUpLeg", "RightUpLeg"),
            ("LeftArm", "RightArm"),
            ("LeftHand", "RightHand"),
            ("LeftFoot", "RightFoot"),
        ] {
            let (pl, pr) = (joint(c, l), joint(c, r));
            assert!(pl.x > 0.05 && pr.x < -0.05, "{id}: {l} {pl} / {r} {pr}");
            assert!(
                (pl * Vec3::new(-1.0, 1.0, 1.0)).distance(pr) < 2e-3,
                "{id}: {l} vs {r}"
            );
        }
        assert!(
            joint(c, "LeftToeBase").z > joint(c, "LeftFoot").z + 0.05,
            "{id}: toes not at +Z"
        );
        assert!(joint(c, "Head").y > joint(c, "Neck").y && joint(c, "Neck").y > joint(c, "Hips").y);

        // Skin: every vertex weighted, normalized, valid joints.
        let w = &c.weights;
        assert_eq!(w.offsets.len(), c.positions.len() + 1);
        for v in 0..c.positions.len() {
            let (a, e) = (w.offsets[v] as usize, w.offsets[v + 1] as usize);
            assert!(e > a, "{id}: vertex {v} unweighted");
            let sum: f32 = w.weights[a..e].iter().sum();
            assert!(
                (sum - 1.0).abs() < 1e-5,
                "{id}: vertex {v} weights sum {sum}"
            );
            assert!(w.joints[a..e].iter().all(|&j| (j as usize) < 31));
        }
        // The most influenced body vertex has 7 joints (8 occur only on helper geometry).
        assert_eq!(
            (0..c.positions.len())
                .map(|v| w.offsets[v + 1] - w.offsets[v])
                .max(),
            Some(7)
        );

        // Anchors: eyes in front of the head joint, about 6 cm apart; head top on the skull.
        let (le, re, top) = (
            anchor(c, "LeftEye"),
            anchor(c, "RightEye"),
            anchor(c, "HeadTop"),
        );
        let head = joint(c, "Head");
        assert!(le.x > 0.02 && re.x < -0.02, "{id}: eyes {le} {re}");
        assert!(
            (0.05..0.075).contains(&le.distance(re)),
            "{id}: eye distance {}",
            le.distance(re)
        );
        assert!(
            le.z > head.z + 0.05 && (le.y - re.y).abs() < 1e-4,
            "{id}: eyes {le} {re}, head {head}"
        );
        assert!(
            le.y > head.y && le.y < top.y - 0.08,
            "{id}: eyes {le}, head top {top}"
        );
        assert!(
            top.x.abs() < 0.011 && (max.y - top.y) < 0.005,
            "{id}: head top {top}, max y {}",
            max.y
        );
        assert!(c
            .anchors
            .iter()
            .all(|a| c.skeleton.joints[a.joint].name == "Head"));

        // The rig follows the shape: female and male joints differ from the neutral ones.
        if id != "mh_neutral" {
            let moved = (0..31)
                .map(|k| {
                    c.skeleton.joints[k]
                        .bind_world
                        .w_axis
                        .distance(neutral.skeleton.joints[k].bind_world.w_axis)
                })
                .fold(0.0f32, f32::max);
            assert!(
                moved > 0.01,
                "{id}: joints moved at most {moved} m from mh_neutral"
            );
        }
    }

    // MPFB's default_position is for its default human, which is mh_neutral.
    let b = &built[0].1;
    let worst = b
        .character
        .skeleton
        .joints
        .iter()
        .zip(&b.rig_default_heads)
        .map(|(j, r)| j.bind_world.w_axis.truncate().distance(*r))
        .fold(0.0f32, f32::max);
    eprintln!("mh_neutral: joint heads within {worst:.5} m of the rig's default_position");
    for (j, reference) in b.character.skeleton.joints.iter().zip(&b.rig_default_heads) {
        let d = j.bind_world.w_axis.truncate().distance(*reference);
        assert!(
            d < 0.005,
            "{}: head {} is {d} m from the rig's default_position",
            j.name,
            j.bind_world.w_axis
        );
    }
}

#[test]
fn builds_are_reproducible() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    for (spec, b) in build_all(&dir) {
        let extras = serde_json::to_value(spec.params).unwrap();
        let (p1, p2) = (tmp.path().join("a.glb"), tmp.path().join("b.glb"));
        dihgen_authoring::glb::write_glb_with_extras(&b.character, &extras, &p1).unwrap();
        dihgen_authoring::glb::write_glb_with_extras(&b.character, &extras, &p2).unwrap();
        let (a, bb) = (std::fs::read(&p1).unwrap(), std::fs::read(&p2).unwrap());
        assert_eq!(a, bb, "{}: two writes differ", spec.id);
        // A second build from scratch gives the same bytes too.
        assert_eq!(a, glb_bytes(&spec, &makehuman::build(&dir, &spec).unwrap()));
    }
}

#[test]
fn glb_round_trips_through_gltf_crate() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    for (spec, b) in build_all(&dir) {
        let c = &b.character;
        let bytes = glb_bytes(&spec, c);
        let gltf = gltf::Gltf::from_slice(&bytes).unwrap();
        assert_eq!(gltf.skins().count(), 1);
        let (doc, buffers, _) = gltf::import_slice(&bytes).unwrap();
        let skin = doc.skins().next().unwrap();
        let names: Vec<&str> = skin.joints().map(|n| n.name().unwrap()).collect();
        let expected: Vec<&str> = c.skeleton.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, expected);
        let ibm: Vec<[[f32; 4]; 4]> = skin
            .reader(|b| Some(&buffers[b.index()]))
            .read_inverse_bind_matrices()
            .unwrap()
            .collect();
        assert_eq!(ibm.len(), 31);

        // World transforms of the joint nodes reproduce the bind pose.
        let mut world = vec![glam::Mat4::IDENTITY; doc.nodes().count()];
        let scene = doc.default_scene().unwrap();
        let mut stack: Vec<(gltf::Node, glam::Mat4)> =
            scene.nodes().map(|n| (n, glam::Mat4::IDENTITY)).collect();
        while let Some((n, parent)) = stack.pop() {
            let w = parent * glam::Mat4::from_cols_array_2d(&n.transform().matrix());
            world[n.index()] = w;
            stack.extend(n.children().map(|ch| (ch, w)));
        }
        for (k, j) in c.skeleton.joints.iter().enumerate() {
            let node = skin.joints().nth(k).unwrap().index();
            assert!(world[node].abs_diff_eq(j.bind_world, 1e-5), "{}", j.name);
            assert!((glam::Mat4::from_cols_array_2d(&ibm[k]) * j.bind_world)
                .abs_diff_eq(glam::Mat4::IDENTITY, 1e-5));
        }
        for a in &c.anchors {
            let node = doc
                .nodes()
                .find(|n| n.name() == Some(a.name.as_str()))
                .unwrap();
            assert!(
                world[node.index()]
                    .w_axis
                    .truncate()
                    .abs_diff_eq(a.bind_position, 1e-5),
                "{}",
                a.name
            );
            let head = skin.joints().nth(a.joint).unwrap();
            assert!(
                head.children().any(|ch| ch.index() == node.index()),
                "{} not under its joint",
                a.name
            );
        }

        let mesh = doc.meshes().next().unwrap();
        let prim = mesh.primitives().next().unwrap();
        assert_eq!(prim.mode(), gltf::mesh::Mode::Triangles);
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        let pos: Vec<[f32; 3]> = reader.read_positions().unwrap().collect();
        assert_eq!(pos.len(), c.positions.len());
        assert!(pos
            .iter()
            .zip(&c.positions)
            .all(|(a, b)| Vec3::from(*a) == *b));
        assert_eq!(reader.read_normals().unwrap().count(), c.positions.len());
        let idx: Vec<u32> = reader.read_indices().unwrap().into_u32().collect();
        assert_eq!(idx, c.indices);
        assert!(reader.read_joints(2).is_none());
        // Two sets of 4 influences carry every (up to 7) weight of each vertex.
        let joints: Vec<Vec<[u16; 4]>> = (0..2)
            .map(|s| reader.read_joints(s).unwrap().into_u16().collect())
            .collect();
        let weights: Vec<Vec<[f32; 4]>> = (0..2)
            .map(|s| reader.read_weights(s).unwrap().into_f32().collect())
            .collect();
        let w = &c.weights;
        for v in 0..c.positions.len() {
            let (a, e) = (w.offsets[v] as usize, w.offsets[v + 1] as usize);
            for k in 0..8 {
                let (j, wt) = (joints[k / 4][v][k % 4], weights[k / 4][v][k % 4]);
                if a + k < e {
                    assert_eq!(
                        (j, wt),
                        (w.joints[a + k], w.weights[a + k]),
                        "vertex {v} influence {k}"
                    );
                } else {
                    assert_eq!((j, wt), (0, 0.0), "vertex {v} padding {k}");
                }
            }
        }
    }
}

#[test]
fn glb_files_pass_khronos_validator() {
    let repo = dihgen_testkit::repo();
    if !repo.join("node_modules/gltf-validator").is_dir() {
        if dihgen_testkit::required() {
            panic!(
                "node_modules/gltf-validator missing (run npm ci; DIHGEN_REQUIRE_TEST_ASSETS=1)"
            );
        }
        eprintln!("skipped: node_modules/gltf-validator missing (run npm ci)");
        return;
    }
    let mut files: Vec<PathBuf> = Vec::new();
    let tmp = tempfile::tempdir().unwrap();
    if let Some(dir) = dihgen_testkit::mpfb2() {
        let spec = &makehuman::default_specs()[0];
        let fresh = tmp.path().join("fresh.glb");
        dihgen_authoring::glb::write_glb(&makehuman::build(&dir, spec).unwrap(), &fresh).unwrap();
        files.push(fresh);
        // A sampled character dressed with the shared MakeHuman garments.
        if let Some(assets) = dihgen_testkit::assets() {
            let opts = dihgen_authoring::cast::CastOptions {
                count: 1,
                seed: 2,
                clothes: Some(assets.join("makehuman/clothes")),
                outfits: false,
            };
            let cast = dihgen_authoring::cast::build_cast_with(&dir, &opts, tmp.path()).unwrap();
            files.push(tmp.path().join(&cast.characters[0].file));
        }
    }
    if files.is_empty() {
        return;
    }
    let out = Command::new("node")
        .arg(repo.join("scripts/validate-gltf.mjs"))
        .args(&files)
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&out.stdout);
    eprintln!("{stdout}{}", String::from_utf8_lossy(&out.stderr));
    assert!(out.status.success(), "validator reported errors:\n{stdout}");
    assert_eq!(stdout.lines().count(), files.len());
    for line in stdout.lines() {
        assert!(line.contains(": 0 errors, 0 warnings"), "{line}");
    }
}

/// A copy of `src` where `rel` is replaced by `content` and everything else is linked.
fn patched(src: &Path, rel: &str, content: &[u8]) -> tempfile::TempDir {
    fn link_tree(src: &Path, dst: &Path, rel: &Path) {
        std::fs::create_dir_all(dst).unwrap();
        for e in std::fs::read_dir(src).unwrap() {
            let e = e.unwrap();
            let name = e.file_name();
            let (s, d) = (e.path(), dst.join(&name));
            match rel.strip_prefix(&name) {
                Ok(rest) if rest.as_os_str().is_empty() => {}
                Ok(rest) => link_tree(&s, &d, rest),
                Err(_) => std::os::unix::fs::symlink(&s, &d).unwrap(),
            }
        }
    }
    let tmp = tempfile::tempdir().unwrap();
    link_tree(src, tmp.path(), Path::new(rel));
    std::fs::write(tmp.path().join(rel), content).unwrap();
    tmp
}

fn build_error(dir: &Path) -> String {
    let spec = &makehuman::default_specs()[0];
    format!("{:#}", makehuman::build(dir, spec).unwrap_err())
}

#[test]
fn malformed_inputs_give_located_errors() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let obj = std::fs::read_to_string(dir.join(makehuman::BASE_OBJ)).unwrap();
    let lines: Vec<&str> = obj.lines().collect();

    // Truncated in the faces: part of the body is missing.
    let cut = lines[..45000].join("\n");
    let err = build_error(patched(&dir, makehuman::BASE_OBJ, cut.as_bytes()).path());
    assert!(
        err.contains("base.obj") && err.contains("truncated"),
        "{err}"
    );
    // Truncated in the vertices: the vertex groups no longer fit.
    let cut = lines[..5000].join("\n");
    let err = build_error(patched(&dir, makehuman::BASE_OBJ, cut.as_bytes()).path());
    assert!(
        err.contains("basemesh_vertex_groups.json") && err.contains("truncated"),
        "{err}"
    );
    // Truncated in the middle of a vertex line.
    let cut = format!("{}\nv 0.1 0.2", lines[..5000].join("\n"));
    let err = build_error(patched(&dir, makehuman::BASE_OBJ, cut.as_bytes()).path());
    assert!(
        err.contains("base.obj:5001: vertex has 2 coordinates"),
        "{err}"
    );

    // A face index out of range, named by line.
    let first_face = lines.iter().position(|l| l.starts_with("f ")).unwrap();
    let mut broken: Vec<String> = lines.iter().map(|l| l.to_string()).collect();
    broken[first_face] = "f 1 2 99999".into();
    let err = build_error(patched(&dir, makehuman::BASE_OBJ, broken.join("\n").as_bytes()).path());
    let expected = format!(
        "base.obj:{}: face vertex index 99999 out of range",
        first_face + 1
    );
    assert!(err.contains(&expected), "{err}");

    // A rig whose joint names a cube group that does not exist.
    let rig = std::fs::read_to_string(dir.join(makehuman::RIG)).unwrap();
    assert!(rig.contains("\"joint-head-2\""));
    let rig = rig.replacen("\"joint-head\"", "\"joint-no-such-cube\"", 1);
    let err = build_error(patched(&dir, makehuman::RIG, rig.as_bytes()).path());
    assert!(
        err.contains("rig.cmu_mb.json: joint 'Head' head")
            && err.contains("vertex group 'joint-no-such-cube' missing"),
        "{err}"
    );

    // Weights that leave a body vertex without influence.
    let weights = std::fs::read_to_string(dir.join(makehuman::WEIGHTS)).unwrap();
    let mut value: serde_json::Value = serde_json::from_str(&weights).unwrap();
    for list in value["weights"].as_object_mut().unwrap().values_mut() {
        list.as_array_mut()
            .unwrap()
            .retain(|e| e[0].as_u64() != Some(42));
    }
    let err = build_error(patched(&dir, makehuman::WEIGHTS, value.to_string().as_bytes()).path());
    assert!(
        err.contains("weights.cmu_mb.json: body vertex 42 (kept vertex 42) has no skin weights"),
        "{err}"
    );

    // Missing data folder.
    let err = build_error(Path::new("/nonexistent/mpfb2"));
    assert!(
        err.contains("/nonexistent/mpfb2") && err.contains("fetch-anny.sh"),
        "{err}"
    );
}
