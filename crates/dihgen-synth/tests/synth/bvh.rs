//! BVH parsing and forward kinematics on the shared CMU clips.

use std::path::{Path, PathBuf};

use dihgen_synth::bvh::{Bvh, Channel};

fn cmu(name: &str) -> Option<PathBuf> {
    dihgen_testkit::assets().map(|a| a.join("mocap/cmu").join(name))
}

#[test]
fn parses_the_cmu_clips() {
    let Some(dir) = cmu("") else { return };
    // (file, joints, frames, frame time, channels)
    let expect = [
        ("01_01.bvh", 31, 2752, 0.0083333),
        ("131_01.bvh", 31, 994, 0.0083333),
        ("131_02.bvh", 31, 1247, 0.0083333),
        ("scaled_131_01.bvh", 31, 995, 0.008333),
    ];
    for (file, joints, frames, ft) in expect {
        let b = Bvh::load(dir.join(file)).unwrap();
        assert_eq!(b.joints.len(), joints, "{file}");
        assert_eq!(b.num_frames, frames, "{file}");
        assert!((b.frame_time - ft).abs() < 1e-12, "{file}");
        assert_eq!(b.num_channels, 96, "{file}");
        assert_eq!(b.motion.len(), frames * 96, "{file}");
        assert_eq!(
            b.joints.iter().filter(|j| j.end_site.is_some()).count(),
            7,
            "{file}"
        );
        assert_eq!(b.joints[0].channels.len(), 6);
        assert!(b.joints[1..]
            .iter()
            .all(|j| j.channels.len() == 3 && j.parent.is_some()));
    }
    let b = Bvh::load(dir.join("131_01.bvh")).unwrap();
    let ls = b.joint_index("LeftShoulder").unwrap();
    assert_eq!(b.joints[b.joints[ls].parent.unwrap()].name, "LeftCollar");
    assert_eq!(
        b.joints[ls].channels,
        vec![Channel::Zrotation, Channel::Xrotation, Channel::Yrotation]
    );
    assert_eq!(b.joints[ls].offset.to_array(), [3.05381, 1.47088, -0.01697]);
    let b = Bvh::load(dir.join("scaled_131_01.bvh")).unwrap();
    let knee = b.joint_index("LeftKnee").unwrap();
    assert_eq!(b.joints[knee].offset.to_array(), [0.140731, -0.386656, 0.0]);
}

// ---- forward kinematics checked by hand ------------------------------------------------------

type M3 = [[f64; 3]; 3];

fn rx(deg: f64) -> M3 {
    let (s, c) = deg.to_radians().sin_cos();
    [[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]]
}
fn ry(deg: f64) -> M3 {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]]
}
fn rz(deg: f64) -> M3 {
    let (s, c) = deg.to_radians().sin_cos();
    [[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]]
}
fn mul(a: &M3, b: &M3) -> M3 {
    let mut m = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            m[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    m
}
fn apply(a: &M3, v: [f64; 3]) -> [f64; 3] {
    [0, 1, 2].map(|i| (0..3).map(|k| a[i][k] * v[k]).sum())
}
fn add(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] + b[0], a[1] + b[1], a[2] + b[2]]
}

/// A world frame computed by hand: rotation and position.
#[derive(Clone, Copy)]
struct Frame {
    r: M3,
    p: [f64; 3],
}

impl Frame {
    /// Child frame: offset in this frame, then the child's local rotation.
    fn child(&self, offset: [f64; 3], local: M3) -> Frame {
        Frame {
            r: mul(&self.r, &local),
            p: add(self.p, apply(&self.r, offset)),
        }
    }
}

/// The numbers of frame `k` read straight from the file's text.
fn frame_values(path: &Path, k: usize) -> Vec<f64> {
    let text = std::fs::read_to_string(path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let ft = lines
        .iter()
        .position(|l| l.starts_with("Frame Time:"))
        .unwrap();
    lines[ft + 1 + k]
        .split_whitespace()
        .map(|w| w.parse().unwrap())
        .collect()
}

fn zyx(v: &[f64], c: usize) -> M3 {
    mul(&mul(&rz(v[c]), &ry(v[c + 1])), &rx(v[c + 2]))
}
fn zxy(v: &[f64], c: usize) -> M3 {
    mul(&mul(&rz(v[c]), &rx(v[c + 1])), &ry(v[c + 2]))
}

fn assert_frame(b: &Bvh, frame: usize, joint: &str, f: &Frame) {
    let w = b.world_transforms(frame)[b.joint_index(joint).unwrap()];
    for i in 0..3 {
        let got = w.w_axis[i] as f64;
        assert!(
            (got - f.p[i]).abs() < 1e-3,
            "frame {frame} {joint} position[{i}]: {got} vs {}",
            f.p[i]
        );
        for j in 0..3 {
            let got = w.col(j)[i] as f64;
            assert!(
                (got - f.r[i][j]).abs() < 1e-5,
                "frame {frame} {joint} R[{i}][{j}]: {got} vs {}",
                f.r[i][j]
            );
        }
    }
}

#[test]
fn forward_kinematics_of_01_01_matches_hand_computation() {
    let Some(path) = cmu("01_01.bvh") else { return };
    let b = Bvh::load(&path).unwrap();
    for k in [0, 1500, 2751] {
        let v = frame_values(&path, k);
        assert_eq!(v.len(), 96);
        // Channel layout (file order): Hips 0..6, LHipJoint 6, LeftUpLeg 9, LeftLeg 12, LeftFoot 15,
        // LowerBack 36, Spine 39, Spine1 42, LeftShoulder 54, LeftArm 57, LeftForeArm 60, LeftHand 63.
        let hips = Frame {
            r: zyx(&v, 3),
            p: [v[0], v[1], v[2]],
        };
        let lhip = hips.child([0.0, 0.0, 0.0], zyx(&v, 6));
        let lupleg = lhip.child([1.36306, -1.79463, 0.83929], zyx(&v, 9));
        let lleg = lupleg.child([2.44811, -6.72613, 0.0], zyx(&v, 12));
        let lfoot = lleg.child([2.56220, -7.03959, 0.0], zyx(&v, 15));
        let lowerback = hips.child([0.0, 0.0, 0.0], zyx(&v, 36));
        let spine = lowerback.child([0.02827, 2.03559, -0.19338], zyx(&v, 39));
        let spine1 = spine.child([0.05672, 2.04885, -0.04275], zyx(&v, 42));
        let lshoulder = spine1.child([0.0, 0.0, 0.0], zyx(&v, 54));
        let larm = lshoulder.child([3.36241, 1.20089, -0.31121], zyx(&v, 57));
        let lforearm = larm.child([4.98300, 0.0, 0.0], zyx(&v, 60));
        let lhand = lforearm.child([3.48356, 0.0, 0.0], zyx(&v, 63));
        for (name, f) in [
            ("Hips", hips),
            ("LeftUpLeg", lupleg),
            ("LeftLeg", lleg),
            ("LeftFoot", lfoot),
            ("Spine1", spine1),
            ("LeftForeArm", lforearm),
            ("LeftHand", lhand),
        ] {
            assert_frame(&b, k, name, &f);
        }
    }
}

#[test]
fn forward_kinematics_of_131_01_uses_zxy_order() {
    let Some(path) = cmu("131_01.bvh") else {
        return;
    };
    let b = Bvh::load(&path).unwrap();
    for k in [0, 600] {
        let v = frame_values(&path, k);
        let hips = Frame {
            r: zyx(&v, 3),
            p: [v[0], v[1], v[2]],
        };
        let lowerback = hips.child([0.0; 3], zyx(&v, 36));
        let chest = lowerback.child([-0.02305, 1.98660, 0.00319], zyx(&v, 39));
        let chest2 = chest.child([-0.00718, 1.99033, -0.00533], zyx(&v, 42));
        let collar = chest2.child([0.0; 3], zyx(&v, 54));
        let shoulder = collar.child([3.05381, 1.47088, -0.01697], zxy(&v, 57));
        let elbow = shoulder.child([0.0, -4.25106, 0.0], zxy(&v, 60));
        let wrist = elbow.child([0.0, -3.27592, 0.0], zxy(&v, 63));
        assert_frame(&b, k, "LeftShoulder", &shoulder);
        assert_frame(&b, k, "LeftElbow", &elbow);
        assert_frame(&b, k, "LeftWrist", &wrist);
    }
    // local_transforms agrees with world_transforms.
    let local = b.local_transforms(600);
    let world = b.world_transforms(600);
    let e = b.joint_index("LeftElbow").unwrap();
    let chain = world[b.joints[e].parent.unwrap()] * local[e];
    assert!(chain.abs_diff_eq(world[e], 1e-3));
}

// ---- malformed variants of a real file -------------------------------------------------------

fn expect_error(dir: &Path, name: &str, text: &str, line: usize, what: &str) {
    let path = dir.join(name);
    std::fs::write(&path, text).unwrap();
    let err = format!("{:#}", Bvh::load(&path).expect_err(name));
    let place = format!("{}:{line}:", path.display());
    assert!(err.contains(&place), "{name}: expected '{place}' in: {err}");
    assert!(err.contains(what), "{name}: expected '{what}' in: {err}");
}

#[test]
fn malformed_files_give_errors_naming_the_line() {
    let Some(path) = cmu("01_01.bvh") else { return };
    let text = std::fs::read_to_string(&path).unwrap();
    let lines: Vec<&str> = text.lines().collect();
    let join = |ls: &[&str]| ls.join("\n") + "\n";
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    assert_eq!(lines[184], "MOTION");
    // Line numbers are 1-based: frame k is on line 188 + k.

    expect_error(
        dir,
        "trunc_hier.bvh",
        &join(&lines[..50]),
        50,
        "missing '}'",
    );
    expect_error(
        dir,
        "trunc_offset.bvh",
        &text[..text.find("0.15764").unwrap()],
        24,
        "unexpected end",
    );
    // Truncated in the middle of frame 1000's line.
    let cut = text.find(lines[187 + 1000]).unwrap() + lines[187 + 1000].len() / 2;
    expect_error(
        dir,
        "trunc_motion.bvh",
        &text[..cut],
        1188,
        "frame 1000 has",
    );
    // Truncated at a line boundary: fewer frames than announced.
    expect_error(
        dir,
        "trunc_frames.bvh",
        &join(&lines[..1188]),
        1188,
        "file has 1001 frame lines",
    );

    let mut missing = lines.clone();
    let short = lines[199].rsplit_once(' ').unwrap().0.to_string();
    missing[199] = &short;
    expect_error(
        dir,
        "missing_value.bvh",
        &join(&missing),
        200,
        "frame 12 has 95 values",
    );

    let mut nonnum = lines.clone();
    let bad = format!("1.2.3 {}", lines[220].split_once(' ').unwrap().1);
    nonnum[220] = &bad;
    expect_error(
        dir,
        "non_numeric.bvh",
        &join(&nonnum),
        221,
        "'1.2.3' is not a finite number",
    );

    let mut extra = lines.clone();
    extra.insert(34, "\t}");
    expect_error(
        dir,
        "extra_brace.bvh",
        &join(&extra),
        36,
        "expected 'ROOT' or 'MOTION', found 'JOINT'",
    );

    let mut fewer = lines.clone();
    fewer.remove(33); // the `}` closing LeftUpLeg
    expect_error(dir, "missing_brace.bvh", &join(&fewer), 183, "missing '}'");

    let unknown = text.replacen(
        "CHANNELS 3 Zrotation Yrotation Xrotation",
        "CHANNELS 3 Zrotation Yrotation Qrotation",
        1,
    );
    expect_error(
        dir,
        "unknown_channel.bvh",
        &unknown,
        9,
        "unknown channel 'Qrotation'",
    );
}
