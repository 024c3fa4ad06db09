//! Retargeting the shared CMU clips onto test skeletons built from 01_01's zero pose.

use glam::{Mat3, Mat4, Quat, Vec3};

use dihgen_synth::bvh::{Bvh, Channel};
use dihgen_synth::character::{Joint, Skeleton};
use dihgen_synth::retarget::{Naming, Retarget};

/// Largest allowed angle between a character bone and the source bone, in degrees.
const BOUND_DEG: f32 = 1.0;

const CLIPS: [&str; 4] = ["01_01.bvh", "131_01.bvh", "131_02.bvh", "scaled_131_01.bvh"];

/// CMU length unit in meters.
const CMU_UNIT: f32 = 0.056444;

fn load(name: &str) -> Option<Bvh> {
    dihgen_testkit::assets().map(|a| Bvh::load(a.join("mocap/cmu").join(name)).unwrap())
}

/// Skeleton (1) of 01_01 ([`a_pose_character`]); `None` without the shared assets.
fn a_pose_01_01() -> Option<TestChar> {
    load("01_01.bvh").map(|base| a_pose_character(&base))
}

/// A test character: skeleton plus the bind direction of leaf end sites (by joint).
struct TestChar {
    skeleton: Skeleton,
    end_dirs: Vec<Option<Vec3>>,
}

/// Skeleton (1): 01_01's zero pose in meters with other limb proportions, the clavicle and hip
/// joints moved off their parents, both arms rotated 45° down into an A-pose, translation-only
/// bind transforms, cgspeed names with MakeHuman's LeftHandFinger1/RightHandFinger1.
fn a_pose_character(src: &Bvh) -> TestChar {
    let rest = src.rest_positions();
    let n = src.joints.len();
    let factor = |name: &str| -> f32 {
        if name.contains("Leg") || name.contains("Foot") {
            1.12
        } else if name.contains("Arm") || name.contains("Hand") {
            0.9
        } else if name.contains("Spine") || name.contains("Neck") || name.contains("Head") {
            1.05
        } else {
            1.0
        }
    };
    let mut pos = vec![Vec3::ZERO; n];
    for (j, joint) in src.joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            pos[j] = pos[p] + (rest[j] - rest[p]) * factor(&joint.name) * CMU_UNIT;
        } else {
            pos[j] = Vec3::new(0.1, 1.0, -0.2);
        }
    }
    let idx = |name: &str| src.joint_index(name).unwrap();
    for (joint, target, t) in [
        ("LeftShoulder", "LeftArm", 0.2),
        ("RightShoulder", "RightArm", 0.2),
        ("LHipJoint", "LeftUpLeg", 0.3),
        ("RHipJoint", "RightUpLeg", 0.3),
    ] {
        let (j, k) = (idx(joint), idx(target));
        pos[j] = pos[src.joints[j].parent.unwrap()].lerp(pos[k], t);
    }
    let mut end_dirs: Vec<Option<Vec3>> = src
        .joints
        .iter()
        .map(|j| j.end_site.map(Vec3::normalize))
        .collect();
    for (arm, angle) in [("LeftArm", -45f32), ("RightArm", 45f32)] {
        let a = idx(arm);
        let r = Quat::from_rotation_z(angle.to_radians());
        let pivot = pos[a];
        for j in 0..n {
            let mut k = Some(j);
            while let Some(kk) = k {
                if kk == a {
                    break;
                }
                k = src.joints[kk].parent;
            }
            if k == Some(a) {
                pos[j] = pivot + r * (pos[j] - pivot);
                end_dirs[j] = end_dirs[j].map(|d| r * d);
            }
        }
    }
    let joints = src
        .joints
        .iter()
        .enumerate()
        .map(|(j, bj)| Joint {
            name: match bj.name.as_str() {
                "LFingers" => "LeftHandFinger1".into(),
                "RFingers" => "RightHandFinger1".into(),
                other => other.into(),
            },
            parent: bj.parent,
            bind_world: Mat4::from_translation(pos[j]),
        })
        .collect();
    TestChar {
        skeleton: Skeleton { joints },
        end_dirs,
    }
}

/// Skeleton (2): skeleton (1) with an arbitrary rotation in every bind transform.
fn rotated_bind(c: &TestChar) -> Skeleton {
    let mut s = c.skeleton.clone();
    for (j, joint) in s.joints.iter_mut().enumerate() {
        let axis = Vec3::new(
            1.0 + j as f32,
            2.0 - (j % 5) as f32,
            0.5 * (j % 3) as f32 - 0.3,
        )
        .normalize();
        let r = Quat::from_axis_angle(axis, 0.3 + 0.37 * j as f32);
        joint.bind_world *= Mat4::from_quat(r);
    }
    s
}

/// Skeleton (3): skeleton (1) without Neck1, the hip joints, finger bases and thumbs, plus an
/// unmatched `Root` on the floor above the hips and an unmatched `LeftEye` under the head.
fn reduced(c: &TestChar) -> Skeleton {
    let drop = [
        "Neck1",
        "LHipJoint",
        "RHipJoint",
        "LeftFingerBase",
        "RightFingerBase",
        "LThumb",
        "RThumb",
    ];
    let old = &c.skeleton.joints;
    let hips = old[0].bind_world.w_axis.truncate();
    let mut joints = vec![Joint {
        name: "Root".into(),
        parent: None,
        bind_world: Mat4::from_translation(hips * Vec3::new(1.0, 0.0, 1.0)),
    }];
    let mut new_index = vec![None; old.len()];
    for (j, joint) in old.iter().enumerate() {
        if drop.contains(&joint.name.as_str()) {
            continue;
        }
        let mut p = joint.parent;
        while let Some(pp) = p {
            if new_index[pp].is_some() {
                break;
            }
            p = old[pp].parent;
        }
        new_index[j] = Some(joints.len());
        joints.push(Joint {
            name: joint.name.clone(),
            parent: Some(p.map_or(0, |p| new_index[p].unwrap())),
            bind_world: joint.bind_world,
        });
        if joint.name == "Head" {
            let head = joint.bind_world.w_axis.truncate();
            joints.push(Joint {
                name: "LeftEye".into(),
                parent: Some(joints.len() - 1),
                bind_world: Mat4::from_translation(head + Vec3::new(0.03, 0.05, 0.08)),
            });
        }
    }
    Skeleton { joints }
}

fn position(m: &Mat4) -> Vec3 {
    m.w_axis.truncate()
}

/// World rotation change of joint `j`: the rotation part of the skinning matrix.
fn rotation_change(pose: &[Mat4], s: &Skeleton, j: usize) -> Quat {
    let skin = pose[j] * s.joints[j].bind_world.inverse();
    Quat::from_mat3(&Mat3::from_mat4(skin)).normalize()
}

fn angle_deg(a: Vec3, b: Vec3) -> f32 {
    a.angle_between(b).to_degrees()
}

/// Max angle (degrees) over all frames and all bones present in both skeletons, and the
/// number of bones checked.
fn max_bone_error(rt: &Retarget, s: &Skeleton, src: &Bvh) -> (f32, usize) {
    let m = rt.matched();
    let src_of = |j: usize| m.iter().find(|e| e.0 == j).map(|e| e.1);
    let rest = src.rest_positions();
    let mut bones = Vec::new();
    for (b, _) in m {
        let mut a = s.joints[*b].parent;
        while let Some(aa) = a {
            if src_of(aa).is_some() {
                break;
            }
            a = s.joints[aa].parent;
        }
        let Some(a) = a else { continue };
        let (sa, sb) = (src_of(a).unwrap(), src_of(*b).unwrap());
        let char_len =
            (position(&s.joints[*b].bind_world) - position(&s.joints[a].bind_world)).length();
        let src_len = (rest[sb] - rest[sa]).length()
            / (rest[1..].iter().map(|p| p.length()).fold(0.0, f32::max));
        if char_len > 1e-4 && src_len > 1e-4 {
            bones.push((a, *b, sa, sb));
        }
    }
    let mut worst = 0f32;
    for f in 0..rt.num_frames() {
        let pose = rt.pose(f).joint_world;
        let w = src.world_transforms(f);
        for &(a, b, sa, sb) in &bones {
            let e = angle_deg(
                position(&pose[b]) - position(&pose[a]),
                position(&w[sb]) - position(&w[sa]),
            );
            assert!(e.is_finite());
            worst = worst.max(e);
        }
    }
    (worst, bones.len())
}

#[test]
fn bone_directions_follow_the_source_on_every_frame() {
    let Some(c) = a_pose_01_01() else {
        return;
    };
    let rotated = rotated_bind(&c);
    let small = reduced(&c);
    for clip in CLIPS {
        let src = load(clip).unwrap();
        for (what, skel, expect_bones) in [
            ("A-pose", &c.skeleton, 20),
            ("rotated bind", &rotated, 20),
            ("reduced", &small, 19),
        ] {
            let rt = Retarget::new(&src, skel).unwrap();
            assert_eq!(rt.num_frames(), src.num_frames);
            let (worst, bones) = max_bone_error(&rt, skel, &src);
            eprintln!("{clip} onto {what}: {bones} bones, worst direction error {worst:.4}°");
            assert_eq!(bones, expect_bones, "{clip} {what}");
            assert!(
                worst < BOUND_DEG,
                "{clip} onto {what}: bone direction error {worst}° ≥ {BOUND_DEG}°"
            );
        }
    }
}

#[test]
fn joints_are_matched_through_the_detected_naming() {
    let Some(c) = a_pose_01_01() else {
        return;
    };
    let s = &c.skeleton;
    let name_of = |j: usize| s.joints[j].name.as_str();
    for (clip, naming, pairs) in [
        (
            "01_01.bvh",
            Naming::Cgspeed,
            [
                ("LeftArm", "LeftArm"),
                ("LeftShoulder", "LeftShoulder"),
                ("Neck1", "Neck1"),
                ("LeftHandFinger1", "LFingers"),
            ],
        ),
        (
            "131_01.bvh",
            Naming::Max3ds,
            [
                ("LeftArm", "LeftShoulder"),
                ("LeftShoulder", "LeftCollar"),
                ("Neck1", "Neck"),
                ("LeftHandFinger1", "LFingers"),
            ],
        ),
    ] {
        let src = load(clip).unwrap();
        let rt = Retarget::new(&src, s).unwrap();
        assert_eq!(rt.namings(), (naming, Naming::Cgspeed));
        assert_eq!(rt.matched().len(), 31, "{clip}");
        for (cj, sj) in pairs {
            assert!(
                rt.matched()
                    .iter()
                    .any(|&(a, b)| name_of(a) == cj && src.joints[b].name == sj),
                "{clip}: {cj} should match {sj}"
            );
        }
        // Every 3dsMax-friendly joint maps to the cgspeed joint at the same place in the hierarchy.
        for &(a, b) in rt.matched() {
            assert_eq!(s.joints[a].parent.is_some(), src.joints[b].parent.is_some());
            if let (Some(pa), Some(pb)) = (s.joints[a].parent, src.joints[b].parent) {
                assert!(
                    rt.matched().contains(&(pa, pb)),
                    "{clip}: parents of {} differ",
                    name_of(a)
                );
            }
        }
    }
}

#[test]
fn leaves_follow_the_source_rotation() {
    let Some(c) = a_pose_01_01() else {
        return;
    };
    let s = &c.skeleton;
    for (clip, leaves) in [
        (
            "01_01.bvh",
            vec![
                ("LeftHandFinger1", "LFingers"),
                ("RightHandFinger1", "RFingers"),
                ("Head", "Head"),
                ("LThumb", "LThumb"),
            ],
        ),
        (
            "131_02.bvh",
            vec![
                ("LeftHandFinger1", "LFingers"),
                ("RightHandFinger1", "RFingers"),
                ("LThumb", "LThumb"),
            ],
        ),
    ] {
        let src = load(clip).unwrap();
        let rt = Retarget::new(&src, s).unwrap();
        let mut worst = 0f32;
        for f in (0..src.num_frames).step_by(7) {
            let pose = rt.pose(f).joint_world;
            let (srot, _) = src.world_rt(f);
            for (cj, sj) in &leaves {
                let j = s.joints.iter().position(|x| x.name == *cj).unwrap();
                let k = src.joint_index(sj).unwrap();
                let got = rotation_change(&pose, s, j) * c.end_dirs[j].unwrap();
                let want = srot[k] * src.joints[k].end_site.unwrap();
                worst = worst.max(angle_deg(got, want));
            }
        }
        eprintln!("{clip}: worst leaf end-site direction error {worst:.4}°");
        assert!(worst < BOUND_DEG, "{clip}: leaf direction error {worst}°");
    }
}

#[test]
fn bind_rotations_do_not_change_the_posed_skeleton() {
    let Some(src) = load("131_01.bvh") else {
        return;
    };
    let base = load("01_01.bvh").unwrap();
    let c = a_pose_character(&base);
    let rotated = rotated_bind(&c);
    let a = Retarget::new(&src, &c.skeleton).unwrap();
    let b = Retarget::new(&src, &rotated).unwrap();
    for f in (0..src.num_frames).step_by(13) {
        let (pa, pb) = (a.pose(f).joint_world, b.pose(f).joint_world);
        for j in 0..pa.len() {
            assert!(
                position(&pa[j]).distance(position(&pb[j])) < 1e-4,
                "frame {f} joint {j}"
            );
            let skin_a = pa[j] * c.skeleton.joints[j].bind_world.inverse();
            let skin_b = pb[j] * rotated.joints[j].bind_world.inverse();
            assert!(
                skin_a.abs_diff_eq(skin_b, 1e-4),
                "frame {f} joint {j}: skinning differs"
            );
        }
    }
}

#[test]
fn unmatched_joints_inherit_their_parents_rotation() {
    let Some(src) = load("01_01.bvh") else { return };
    let c = a_pose_character(&src);
    let s = reduced(&c);
    let rt = Retarget::new(&src, &s).unwrap();
    let find = |n: &str| s.joints.iter().position(|j| j.name == n).unwrap();
    let (root, hips, head, eye) = (find("Root"), find("Hips"), find("Head"), find("LeftEye"));
    for f in (0..src.num_frames).step_by(50) {
        let pose = rt.pose(f).joint_world;
        let qe = rotation_change(&pose, &s, eye);
        let qh = rotation_change(&pose, &s, head);
        assert!(qe.dot(qh).abs() > 1.0 - 1e-6);
        let eye_offset = position(&s.joints[eye].bind_world) - position(&s.joints[head].bind_world);
        assert!((position(&pose[eye]) - position(&pose[head]) - qh * eye_offset).length() < 1e-5);
        assert!(rotation_change(&pose, &s, root).dot(Quat::IDENTITY).abs() > 1.0 - 1e-6);
        let root_offset =
            position(&s.joints[hips].bind_world) - position(&s.joints[root].bind_world);
        assert!((position(&pose[hips]) - position(&pose[root]) - root_offset).length() < 1e-5);
    }
}

/// The hip, knee and ankle joints of the left and the right leg.
type Legs = [[&'static str; 3]; 2];

/// [`Legs`] in the cgspeed naming (01_01 and the test characters).
const CGSPEED_LEGS: Legs = [
    ["LeftUpLeg", "LeftLeg", "LeftFoot"],
    ["RightUpLeg", "RightLeg", "RightFoot"],
];

/// [`Legs`] in the 3dsMax-friendly naming (131_01).
const MAX3DS_LEGS: Legs = [
    ["LeftHip", "LeftKnee", "LeftAnkle"],
    ["RightHip", "RightKnee", "RightAnkle"],
];

/// Hip-to-ankle length (thigh + shin, mean of both legs) from joint positions.
fn leg_length(pos: impl Fn(&str) -> Vec3, legs: Legs) -> f32 {
    let [[lu, ll, lf], [ru, rl, rf]] = legs.map(|leg| leg.map(&pos));
    0.5 * ((ll - lu).length() + (lf - ll).length() + (rl - ru).length() + (rf - rl).length())
}

#[test]
fn root_translation_is_scaled_by_leg_length_and_feet_touch_the_floor() {
    let Some(c) = a_pose_01_01() else {
        return;
    };
    let s = &c.skeleton;
    let bind = |n: &str| position(&s.joints.iter().find(|j| j.name == n).unwrap().bind_world);
    let char_leg = leg_length(bind, CGSPEED_LEGS);
    let mut scales = Vec::new();
    for (clip, names) in [
        ("01_01.bvh", CGSPEED_LEGS),
        ("131_01.bvh", MAX3DS_LEGS),
        ("scaled_131_01.bvh", MAX3DS_LEGS),
    ] {
        let src = load(clip).unwrap();
        let rest = src.rest_positions();
        let src_leg = leg_length(|n| rest[src.joint_index(n).unwrap()], names);
        let k = char_leg / src_leg;
        let rt = Retarget::new(&src, s).unwrap();
        assert!(
            (rt.scale() - k).abs() < 1e-5 * k,
            "{clip}: scale {} vs {k}",
            rt.scale()
        );
        scales.push(k);

        let feet: Vec<usize> = ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"]
            .iter()
            .map(|n| s.joints.iter().position(|j| j.name == *n).unwrap())
            .collect();
        let src_hips0 = position(&src.world_transforms(0)[0]);
        let hips0 = position(&rt.pose(0).joint_world[0]);
        let mut lowest = f32::INFINITY;
        let mut airborne = 0;
        for f in 0..src.num_frames {
            let pose = rt.pose(f).joint_world;
            let moved = position(&pose[0]) - hips0;
            let src_moved = position(&src.world_transforms(f)[0]) - src_hips0;
            assert!(
                (moved - k * src_moved).length() < 1e-4,
                "{clip} frame {f}: {moved} vs {}",
                k * src_moved
            );
            let lift = feet
                .iter()
                .map(|&j| position(&pose[j]).y - bind(&s.joints[j].name).y)
                .fold(f32::INFINITY, f32::min);
            lowest = lowest.min(lift);
            if lift > 0.05 {
                airborne += 1;
            }
        }
        eprintln!(
            "{clip}: scale {k:.5}, ground offset {:.4}, {airborne} frames with both feet ≥ 5 cm up",
            rt.ground_offset()
        );
        assert!(
            lowest.abs() < 1e-5,
            "{clip}: lowest foot joint is {lowest} m from its bind height"
        );
        if clip == "01_01.bvh" {
            // Forward jumps: the airtime is kept.
            assert!(airborne > 50, "{clip}: only {airborne} airborne frames");
        }
    }
    // The metric copy of 131_01 is the same motion in meters.
    assert!(
        (scales[1] / scales[2] - CMU_UNIT).abs() < 1e-4,
        "{scales:?}"
    );
}

#[test]
fn missing_leg_joints_are_named() {
    let Some(src) = load("01_01.bvh") else { return };
    let c = a_pose_character(&src);
    let mut s = c.skeleton.clone();
    for j in &mut s.joints {
        if j.name == "LeftLeg" || j.name == "RightFoot" {
            j.name = format!("{}_renamed", j.name);
        }
    }
    let err = format!("{:#}", Retarget::new(&src, &s).unwrap_err());
    assert!(
        err.contains("in the character: [LeftLeg, RightFoot]"),
        "{err}"
    );
}

#[test]
fn pose_is_fast() {
    let Some(src) = load("01_01.bvh") else { return };
    let c = a_pose_character(&src);
    let rt = Retarget::new(&src, &c.skeleton).unwrap();
    let start = std::time::Instant::now();
    let mut sum = 0f32;
    for f in 0..rt.num_frames() {
        sum += rt.pose(f).joint_world[5].w_axis.y;
    }
    let per = start.elapsed().as_secs_f64() / rt.num_frames() as f64;
    eprintln!(
        "pose(): {:.2} µs per frame for 31 joints (checksum {sum})",
        per * 1e6
    );
    assert!(sum.is_finite());
}

#[test]
fn shared_cmu_clips_retarget_onto_the_default_makehuman_characters() {
    if dihgen_testkit::assets().is_none() {
        return;
    }
    for (id, bytes) in dihgen_synth::assets::embedded::CHARACTERS {
        let character = dihgen_synth::character::Character::from_glb(bytes, id).unwrap();
        let skel = &character.skeleton;
        for clip in CLIPS {
            let src = load(clip).unwrap();
            let rt = Retarget::new(&src, skel).unwrap();
            assert_eq!(
                rt.matched().len(),
                31,
                "{id} {clip}: every rig joint matched"
            );
            let (worst, bones) = max_bone_error(&rt, skel, &src);
            eprintln!("{clip} onto {id}: {bones} bones, worst direction error {worst:.4}°");
            assert!(bones >= 19, "{id} {clip}: only {bones} bones compared");
            assert!(
                worst < BOUND_DEG,
                "{clip} onto {id}: bone direction error {worst}° ≥ {BOUND_DEG}°"
            );
            // Feet on the floor: over the clip, the lowest ankle or toe joint is at its bind
            // height (the character's bind pose stands on y = 0).
            let feet: Vec<usize> = ["LeftFoot", "RightFoot", "LeftToeBase", "RightToeBase"]
                .iter()
                .map(|n| skel.joint_index(n).unwrap())
                .collect();
            let lowest = (0..rt.num_frames())
                .flat_map(|f| {
                    let p = rt.pose(f).joint_world;
                    feet.iter()
                        .map(|&j| p[j].w_axis.y - skel.joints[j].bind_world.w_axis.y)
                        .collect::<Vec<_>>()
                })
                .fold(f32::MAX, f32::min);
            assert!(
                lowest.abs() < 0.01,
                "{id} {clip}: lowest foot joint {lowest} m off its bind height"
            );
        }
    }
}

#[test]
fn hips_far_from_their_path_are_refused_naming_the_frame_and_channel() {
    // The shared clips, jumps and climbs of 01_01 included, keep their hips within range.
    for name in CLIPS {
        let Some(clip) = load(name) else { return };
        dihgen_synth::retarget::check_root_motion(&clip, None).unwrap();
    }
    let Some(mut clip) = load("01_01.bvh") else {
        return;
    };
    // Frame 40's hips 5,000 units (about 235 m on 0.8 m legs) down, then 1e4 units aside.
    let row = 40 * clip.num_channels;
    let channel = |want: Channel| clip.joints[0].channels.iter().position(|c| *c == want);
    let (x, y) = (
        channel(Channel::Xposition).unwrap(),
        channel(Channel::Yposition).unwrap(),
    );
    clip.motion[row + clip.joints[0].channel_start + y] -= 5000.0;
    let err = dihgen_synth::retarget::check_root_motion(&clip, None)
        .unwrap_err()
        .to_string();
    assert!(
        err.starts_with("frame 40: the hips (joint 'Hips', channel Yposition) are")
            && err.contains("more than 3 m"),
        "{err}"
    );
    clip.motion[row + clip.joints[0].channel_start + y] += 5000.0;
    clip.motion[row + clip.joints[0].channel_start + x] += 1e4;
    let err = dihgen_synth::retarget::check_root_motion(&clip, None)
        .unwrap_err()
        .to_string();
    assert!(
        err.contains("channel Xposition") && err.contains("more than 100 m"),
        "{err}"
    );
}
