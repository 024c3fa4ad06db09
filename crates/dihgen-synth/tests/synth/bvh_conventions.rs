//! BVH skeleton conventions: Daz-friendly CMU, Mixamo, user mapping files, the unknown-skeleton
//! error and unit independence, on small hand-written BVH files.

use std::sync::Arc;

use glam::Vec3;

use dihgen_synth::bvh::Bvh;
use dihgen_synth::character::Character;
use dihgen_synth::retarget::{self, JointMap, LengthUnit, Naming, Retarget};

/// Roles of the test skeleton: (role, parent role, offset in meters).
const ROLES: [(&str, Option<&str>, [f32; 3]); 22] = [
    ("hips", None, [0.0, 0.95, 0.0]),
    ("lupleg", Some("hips"), [0.09, -0.05, 0.0]),
    ("lleg", Some("lupleg"), [0.0, -0.42, 0.0]),
    ("lfoot", Some("lleg"), [0.0, -0.42, 0.0]),
    ("ltoe", Some("lfoot"), [0.0, -0.06, 0.12]),
    ("rupleg", Some("hips"), [-0.09, -0.05, 0.0]),
    ("rleg", Some("rupleg"), [0.0, -0.42, 0.0]),
    ("rfoot", Some("rleg"), [0.0, -0.42, 0.0]),
    ("rtoe", Some("rfoot"), [0.0, -0.06, 0.12]),
    ("spine1", Some("hips"), [0.0, 0.1, 0.0]),
    ("spine2", Some("spine1"), [0.0, 0.15, 0.0]),
    ("spine3", Some("spine2"), [0.0, 0.15, 0.0]),
    ("neck", Some("spine3"), [0.0, 0.15, 0.0]),
    ("head", Some("neck"), [0.0, 0.1, 0.0]),
    ("lcollar", Some("spine3"), [0.05, 0.12, 0.0]),
    ("larm", Some("lcollar"), [0.13, 0.0, 0.0]),
    ("lforearm", Some("larm"), [0.28, 0.0, 0.0]),
    ("lhand", Some("lforearm"), [0.25, 0.0, 0.0]),
    ("rcollar", Some("spine3"), [-0.05, 0.12, 0.0]),
    ("rarm", Some("rcollar"), [-0.13, 0.0, 0.0]),
    ("rforearm", Some("rarm"), [-0.28, 0.0, 0.0]),
    ("rhand", Some("rforearm"), [-0.25, 0.0, 0.0]),
];

/// Writes a two-frame BVH with the given joint names per role (`None`: the joint is absent, its
/// children hang from the nearest present ancestor), offsets in meters × `scale`.
fn bvh_text(names: &dyn Fn(&str) -> Option<String>, scale: f32) -> String {
    fn write(
        role: &str,
        names: &dyn Fn(&str) -> Option<String>,
        scale: f32,
        offset: Vec3,
        depth: usize,
        out: &mut String,
        channels: &mut usize,
    ) {
        let pad = "  ".repeat(depth);
        let own = ROLES.iter().find(|r| r.0 == role).unwrap();
        let offset = offset + Vec3::from(own.2);
        let children: Vec<&str> = ROLES
            .iter()
            .filter(|r| r.1 == Some(role))
            .map(|r| r.0)
            .collect();
        let Some(name) = names(role) else {
            for c in children {
                write(c, names, scale, offset, depth, out, channels);
            }
            return;
        };
        let kw = if depth == 0 { "ROOT" } else { "JOINT" };
        let o = offset * scale;
        out.push_str(&format!("{pad}{kw} {name}\n{pad}{{\n"));
        out.push_str(&format!("{pad}  OFFSET {} {} {}\n", o.x, o.y, o.z));
        if depth == 0 {
            out.push_str(&format!(
                "{pad}  CHANNELS 6 Xposition Yposition Zposition Zrotation Xrotation Yrotation\n"
            ));
            *channels += 6;
        } else {
            out.push_str(&format!(
                "{pad}  CHANNELS 3 Zrotation Xrotation Yrotation\n"
            ));
            *channels += 3;
        }
        if children.is_empty() {
            out.push_str(&format!(
                "{pad}  End Site\n{pad}  {{\n{pad}    OFFSET 0 {} 0\n{pad}  }}\n",
                0.05 * scale
            ));
        }
        for c in children {
            write(c, names, scale, Vec3::ZERO, depth + 1, out, channels);
        }
        out.push_str(&format!("{pad}}}\n"));
    }
    let mut out = String::from("HIERARCHY\n");
    let mut channels = 0;
    write("hips", names, scale, Vec3::ZERO, 0, &mut out, &mut channels);
    out.push_str("MOTION\nFrames: 2\nFrame Time: 0.0083333\n");
    for f in 0..2 {
        let mut vals = vec![0.0f32; channels];
        vals[0] = 0.1 * f as f32 * scale;
        vals[1] = 0.95 * scale;
        // A bent left knee and raised right arm in frame 1 (same channel slots per naming).
        for (k, v) in vals.iter_mut().enumerate().skip(6) {
            if f == 1 {
                *v = ((k * 7) % 23) as f32 - 11.0;
            }
        }
        out.push_str(
            &vals
                .iter()
                .map(|v| format!("{v}"))
                .collect::<Vec<_>>()
                .join(" "),
        );
        out.push('\n');
    }
    out
}

fn character() -> Character {
    dihgen_synth::assets::characters(&[]).unwrap().remove(0)
}

fn table<'a>(pairs: &'a [(&'a str, &'a str)]) -> impl Fn(&str) -> Option<String> + 'a {
    move |role| {
        pairs
            .iter()
            .find(|p| p.0 == role)
            .map(|p| p.1.to_string())
            .filter(|s| !s.is_empty())
    }
}

const MIXAMO: [(&str, &str); 22] = [
    ("hips", "mixamorig:Hips"),
    ("lupleg", "mixamorig:LeftUpLeg"),
    ("lleg", "mixamorig:LeftLeg"),
    ("lfoot", "mixamorig:LeftFoot"),
    ("ltoe", "mixamorig:LeftToeBase"),
    ("rupleg", "mixamorig:RightUpLeg"),
    ("rleg", "mixamorig:RightLeg"),
    ("rfoot", "mixamorig:RightFoot"),
    ("rtoe", "mixamorig:RightToeBase"),
    ("spine1", "mixamorig:Spine"),
    ("spine2", "mixamorig:Spine1"),
    ("spine3", "mixamorig:Spine2"),
    ("neck", "mixamorig:Neck"),
    ("head", "mixamorig:Head"),
    ("lcollar", "mixamorig:LeftShoulder"),
    ("larm", "mixamorig:LeftArm"),
    ("lforearm", "mixamorig:LeftForeArm"),
    ("lhand", "mixamorig:LeftHand"),
    ("rcollar", "mixamorig:RightShoulder"),
    ("rarm", "mixamorig:RightArm"),
    ("rforearm", "mixamorig:RightForeArm"),
    ("rhand", "mixamorig:RightHand"),
];

const DAZ: [(&str, &str); 22] = [
    ("hips", "hip"),
    ("lupleg", "lThigh"),
    ("lleg", "lShin"),
    ("lfoot", "lFoot"),
    ("ltoe", ""),
    ("rupleg", "rThigh"),
    ("rleg", "rShin"),
    ("rfoot", "rFoot"),
    ("rtoe", ""),
    ("spine1", "abdomen"),
    ("spine2", "chest"),
    ("spine3", ""),
    ("neck", "neck"),
    ("head", "head"),
    ("lcollar", "lCollar"),
    ("larm", "lShldr"),
    ("lforearm", "lForeArm"),
    ("lhand", "lHand"),
    ("rcollar", "rCollar"),
    ("rarm", "rShldr"),
    ("rforearm", "rForeArm"),
    ("rhand", "rHand"),
];

/// Unreal-style names that no built-in naming knows.
const UNREAL: [(&str, &str); 22] = [
    ("hips", "pelvis"),
    ("lupleg", "thigh_l"),
    ("lleg", "calf_l"),
    ("lfoot", "foot_l"),
    ("ltoe", "ball_l"),
    ("rupleg", "thigh_r"),
    ("rleg", "calf_r"),
    ("rfoot", "foot_r"),
    ("rtoe", "ball_r"),
    ("spine1", "spine_01"),
    ("spine2", "spine_02"),
    ("spine3", "spine_03"),
    ("neck", "neck_01"),
    ("head", "head"),
    ("lcollar", "clavicle_l"),
    ("larm", "upperarm_l"),
    ("lforearm", "lowerarm_l"),
    ("lhand", "hand_l"),
    ("rcollar", "clavicle_r"),
    ("rarm", "upperarm_r"),
    ("rforearm", "lowerarm_r"),
    ("rhand", "hand_r"),
];

/// The canonical joint of each role (what a correct mapping gives).
const CANON: [(&str, &str); 22] = [
    ("hips", "Hips"),
    ("lupleg", "LeftUpLeg"),
    ("lleg", "LeftLeg"),
    ("lfoot", "LeftFoot"),
    ("ltoe", "LeftToeBase"),
    ("rupleg", "RightUpLeg"),
    ("rleg", "RightLeg"),
    ("rfoot", "RightFoot"),
    ("rtoe", "RightToeBase"),
    ("spine1", "LowerBack"),
    ("spine2", "Spine"),
    ("spine3", "Spine1"),
    ("neck", "Neck"),
    ("head", "Head"),
    ("lcollar", "LeftShoulder"),
    ("larm", "LeftArm"),
    ("lforearm", "LeftForeArm"),
    ("lhand", "LeftHand"),
    ("rcollar", "RightShoulder"),
    ("rarm", "RightArm"),
    ("rforearm", "RightForeArm"),
    ("rhand", "RightHand"),
];

/// Character joint names matched by a retarget, sorted.
fn matched_names(rt: &Retarget, c: &Character) -> Vec<String> {
    let mut v: Vec<String> = rt
        .matched()
        .iter()
        .map(|&(j, _)| c.skeleton.joints[j].name.clone())
        .collect();
    v.sort();
    v
}

#[test]
fn mixamo_and_daz_skeletons_map() {
    let c = character();
    for (pairs, naming, expect) in [(&MIXAMO, Naming::Mixamo, 22), (&DAZ, Naming::Daz, 19)] {
        let bvh = Bvh::parse(&bvh_text(&table(pairs), 1.0), "test.bvh").unwrap();
        let rt = Retarget::new(&bvh, &c.skeleton).unwrap();
        assert_eq!(rt.namings(), (naming, Naming::Cgspeed));
        let names = matched_names(&rt, &c);
        assert_eq!(names.len(), expect, "{naming:?}: {names:?}");
        for (role, bvh_name) in pairs.iter() {
            if bvh_name.is_empty() {
                continue;
            }
            let canon = retarget::canonical_name(naming, bvh_name);
            let want = CANON.iter().find(|c| c.0 == *role).unwrap().1;
            // Daz's abdomen/chest are the cgspeed Spine/Spine1 (no LowerBack).
            let want = match (naming, *role) {
                (Naming::Daz, "spine1") => "Spine",
                (Naming::Daz, "spine2") => "Spine1",
                _ => want,
            };
            assert_eq!(canon, Some(want), "{naming:?} {bvh_name}");
        }
        // The pose is usable: finite and the hips follow the root.
        let pose = rt.pose(1);
        assert!(pose.joint_world.iter().all(|m| m.is_finite()));
    }
    // Without the prefix, Mixamo is still told from cgspeed by Spine2.
    let bare: Vec<(&str, &str)> = MIXAMO
        .iter()
        .map(|(r, n)| (*r, n.trim_start_matches("mixamorig:")))
        .collect();
    let bvh = Bvh::parse(&bvh_text(&table(&bare), 1.0), "bare.bvh").unwrap();
    assert_eq!(
        Retarget::new(&bvh, &c.skeleton).unwrap().namings().0,
        Naming::Mixamo
    );
}

#[test]
fn unknown_skeleton_error_lists_unmapped_joints_and_mapping_files_fix_it() {
    let c = character();
    let bvh = Bvh::parse(&bvh_text(&table(&UNREAL), 1.0), "unreal.bvh").unwrap();
    let err = format!("{:#}", Retarget::new(&bvh, &c.skeleton).unwrap_err());
    for name in ["pelvis", "thigh_l", "calf_r", "upperarm_l", "neck_01"] {
        assert!(err.contains(name), "{name} not listed: {err}");
    }
    assert!(err.contains("mapping file"), "{err}");

    let dir = tempfile::tempdir().unwrap();
    let mut toml = String::from("# Unreal to dihgen\n[joints]\n");
    let mut json = serde_json::Map::new();
    for ((role, src), (_, dst)) in UNREAL.iter().zip(&CANON) {
        assert_eq!(role, &CANON.iter().find(|c| c.0 == *role).unwrap().0);
        toml.push_str(&format!("{src} = \"{dst}\"\n"));
        json.insert(src.to_string(), serde_json::Value::from(*dst));
    }
    let tp = dir.path().join("map.toml");
    std::fs::write(&tp, &toml).unwrap();
    let jp = dir.path().join("map.json");
    std::fs::write(&jp, serde_json::json!({ "joints": json }).to_string()).unwrap();
    let from_toml = JointMap::load(&tp).unwrap();
    assert_eq!(from_toml, JointMap::load(&jp).unwrap());
    let rt = Retarget::new_mapped(Arc::new(bvh.clone()), &c.skeleton, Some(&from_toml)).unwrap();
    assert_eq!(matched_names(&rt, &c).len(), 22);

    // A mapping to a joint dihgen does not have is named with its file.
    std::fs::write(&tp, "[joints]\npelvis = \"Pelvis\"\n").unwrap();
    let err = format!("{:#}", JointMap::load(&tp).unwrap_err());
    dihgen_testkit::assert_mentions(&err, &["map.toml", "'pelvis' maps to 'Pelvis'"]);
    let bad = dir.path().join("map.yaml");
    std::fs::write(&bad, "").unwrap();
    assert!(format!("{:#}", JointMap::load(&bad).unwrap_err()).contains(".toml or .json"));
}

/// The shared CMU clip 01_01 (cgspeed naming) with the upper arms, forearms and upper spine
/// renamed: what a partly unknown real skeleton looks like. The original and the renamed clip;
/// `None` without the shared assets.
fn renamed_01_01() -> Option<(Bvh, Bvh)> {
    let assets = dihgen_testkit::assets()?;
    let text = std::fs::read_to_string(assets.join("mocap/cmu/01_01.bvh")).unwrap();
    let mut renamed = text.clone();
    for (from, to) in RENAMED {
        let (a, b) = (format!("JOINT {from}\n"), format!("JOINT {to}\n"));
        assert!(renamed.contains(&a), "{from} not in 01_01.bvh");
        renamed = renamed.replace(&a, &b);
    }
    Some((
        Bvh::parse(&text, "01_01.bvh").unwrap(),
        Bvh::parse(&renamed, "renamed.bvh").unwrap(),
    ))
}

const RENAMED: [(&str, &str); 5] = [
    ("LeftArm", "L_UpperArm"),
    ("LeftForeArm", "L_LowerArm"),
    ("RightArm", "R_UpperArm"),
    ("RightForeArm", "R_LowerArm"),
    ("Spine1", "Chest_Upper"),
];

#[test]
fn a_partly_unknown_skeleton_is_refused_naming_its_unmapped_joints() {
    let Some((_, renamed)) = renamed_01_01() else {
        return;
    };
    let c = character();
    let err = format!("{:#}", Retarget::new(&renamed, &c.skeleton).unwrap_err());
    for (canonical, name) in RENAMED {
        assert!(
            err.contains(canonical) && err.contains(name),
            "{canonical} / {name} not named: {err}"
        );
    }
    assert!(err.contains("--mocap-mapping"), "{err}");
}

#[test]
fn a_mapping_file_adds_to_the_built_in_names() {
    let Some((original, renamed)) = renamed_01_01() else {
        return;
    };
    let c = character();
    // Only the five renamed joints are listed; the other 26 keep their cgspeed names.
    let map = JointMap {
        joints: RENAMED
            .iter()
            .map(|(canonical, name)| (name.to_string(), canonical.to_string()))
            .collect(),
    };
    let mapped = Retarget::new_mapped(Arc::new(renamed), &c.skeleton, Some(&map)).unwrap();
    let plain = Retarget::new(&original, &c.skeleton).unwrap();
    assert_eq!(mapped.matched(), plain.matched());
    for frame in [0, 400, 2000] {
        let a = dihgen_synth::skin::joint_positions(&mapped.pose(frame));
        let b = dihgen_synth::skin::joint_positions(&plain.pose(frame));
        for (p, q) in a.iter().zip(&b) {
            assert!(p.distance(*q) < 1e-5, "frame {frame}: {p} vs {q}");
        }
    }
    // An entry also overrides a built-in name: swapping the hands' names swaps them back.
    let swapped = Retarget::new_mapped(
        Arc::new(original.clone()),
        &c.skeleton,
        Some(&JointMap {
            joints: [("LeftHand", "RightHand"), ("RightHand", "LeftHand")]
                .iter()
                .map(|(a, b)| (a.to_string(), b.to_string()))
                .collect(),
        }),
    )
    .unwrap();
    assert_ne!(swapped.matched(), plain.matched());
}

#[test]
fn units_are_detected_and_do_not_change_the_pose() {
    let c = character();
    let mut poses = Vec::new();
    for (scale, unit) in [
        (1.0, LengthUnit::Meters),
        (100.0, LengthUnit::Centimeters),
        (1.0 / 0.0254, LengthUnit::Inches),
    ] {
        let bvh = Bvh::parse(&bvh_text(&table(&MIXAMO), scale), "u.bvh").unwrap();
        let rest = bvh.rest_positions();
        let hip = bvh.joint_index("mixamorig:LeftUpLeg").unwrap();
        let ankle = bvh.joint_index("mixamorig:LeftFoot").unwrap();
        assert_eq!(retarget::detect_unit(rest[hip].distance(rest[ankle])), unit);
        let rt = Retarget::new(&bvh, &c.skeleton).unwrap();
        poses.push(dihgen_synth::skin::joint_positions(&rt.pose(1)));
    }
    for p in &poses[1..] {
        for (a, b) in p.iter().zip(&poses[0]) {
            assert!(a.distance(*b) < 1e-4, "{a} vs {b}");
        }
    }
}

#[test]
fn shared_cmu_conventions_still_map() {
    let Some(a) = dihgen_testkit::assets() else {
        return;
    };
    let c = character();
    for (file, naming) in [
        ("01_01.bvh", Naming::Cgspeed),
        ("131_01.bvh", Naming::Max3ds),
    ] {
        let bvh = Bvh::load(a.join("mocap/cmu").join(file)).unwrap();
        let rt = Retarget::new(&bvh, &c.skeleton).unwrap();
        assert_eq!(rt.namings().0, naming, "{file}");
        assert!(rt.matched().len() >= 25, "{file}");
    }
}
