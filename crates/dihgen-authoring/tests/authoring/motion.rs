//! The default mocap clips: committed files match the generator, the skeleton matches CMU's
//! cgspeed conversion, and the motion is physically plausible (checked with an independent
//! BVH reader and forward kinematics written here).

use std::path::Path;

use glam::{DQuat, DVec3};

use dihgen_authoring::motion::{self, CMU_UNIT_M};

/// A joint of a parsed BVH hierarchy.
struct J {
    name: String,
    parent: Option<usize>,
    offset: DVec3,
    channels: Vec<String>,
    end: Option<DVec3>,
}

struct Bvh {
    joints: Vec<J>,
    frame_time: f64,
    frames: Vec<Vec<f64>>,
}

fn parse(text: &str, what: &str) -> Bvh {
    let mut tok = text.split_whitespace().peekable();
    let mut joints: Vec<J> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new();
    let num = |t: Option<&str>| -> f64 {
        t.unwrap_or_else(|| panic!("{what}: truncated"))
            .parse()
            .unwrap_or_else(|e| panic!("{what}: bad number: {e}"))
    };
    assert_eq!(tok.next(), Some("HIERARCHY"), "{what}");
    loop {
        match tok.next().unwrap_or_else(|| panic!("{what}: no MOTION")) {
            "ROOT" | "JOINT" => {
                let name = tok.next().unwrap().to_string();
                let parent = stack.iter().rev().find_map(|s| *s);
                joints.push(J {
                    name,
                    parent,
                    offset: DVec3::ZERO,
                    channels: vec![],
                    end: None,
                });
            }
            "End" => {
                assert_eq!(tok.next(), Some("Site"));
                stack.push(None);
                assert_eq!(tok.next(), Some("{"));
                assert_eq!(tok.next(), Some("OFFSET"));
                let o = DVec3::new(num(tok.next()), num(tok.next()), num(tok.next()));
                let owner = stack.iter().rev().find_map(|s| *s).unwrap();
                joints[owner].end = Some(o * CMU_UNIT_M);
                continue;
            }
            "{" => stack.push(Some(joints.len() - 1)),
            "}" => {
                stack.pop();
            }
            "OFFSET" => {
                let o = DVec3::new(num(tok.next()), num(tok.next()), num(tok.next()));
                joints.last_mut().unwrap().offset = o * CMU_UNIT_M;
            }
            "CHANNELS" => {
                let n = num(tok.next()) as usize;
                let ch = (0..n).map(|_| tok.next().unwrap().to_string()).collect();
                joints.last_mut().unwrap().channels = ch;
            }
            "MOTION" => break,
            other => panic!("{what}: unexpected token {other}"),
        }
    }
    assert_eq!(tok.next(), Some("Frames:"));
    let n = num(tok.next()) as usize;
    assert_eq!((tok.next(), tok.next()), (Some("Frame"), Some("Time:")));
    let frame_time = num(tok.next());
    let per: usize = joints.iter().map(|j| j.channels.len()).sum();
    let values: Vec<f64> = tok.map(|t| num(Some(t))).collect();
    assert_eq!(values.len(), n * per, "{what}: frame data size");
    let frames = values.chunks(per).map(|c| c.to_vec()).collect();
    Bvh {
        joints,
        frame_time,
        frames,
    }
}

impl Bvh {
    fn index(&self, name: &str) -> usize {
        self.joints
            .iter()
            .position(|j| j.name == name)
            .unwrap_or_else(|| panic!("no joint {name}"))
    }

    /// World positions (metres) and rotations of all joints in frame `f`.
    fn fk(&self, f: usize) -> (Vec<DVec3>, Vec<DQuat>) {
        let vals = &self.frames[f];
        let mut k = 0;
        let mut pos: Vec<DVec3> = Vec::new();
        let mut rot: Vec<DQuat> = Vec::new();
        for j in &self.joints {
            let mut t = DVec3::ZERO;
            let mut r = DQuat::IDENTITY;
            for c in &j.channels {
                let x = vals[k];
                k += 1;
                match c.as_str() {
                    "Xposition" => t.x = x * CMU_UNIT_M,
                    "Yposition" => t.y = x * CMU_UNIT_M,
                    "Zposition" => t.z = x * CMU_UNIT_M,
                    "Xrotation" => r *= DQuat::from_rotation_x(x.to_radians()),
                    "Yrotation" => r *= DQuat::from_rotation_y(x.to_radians()),
                    "Zrotation" => r *= DQuat::from_rotation_z(x.to_radians()),
                    other => panic!("channel {other}"),
                }
            }
            match j.parent {
                None => {
                    pos.push(j.offset + t);
                    rot.push(r);
                }
                Some(p) => {
                    pos.push(pos[p] + rot[p] * j.offset);
                    rot.push(rot[p] * r);
                }
            }
        }
        (pos, rot)
    }

    fn end_site(&self, pos: &[DVec3], rot: &[DQuat], name: &str) -> DVec3 {
        let i = self.index(name);
        pos[i] + rot[i] * self.joints[i].end.unwrap()
    }
}

fn committed(name: &str) -> Bvh {
    let path = dihgen_testkit::repo()
        .join("mocap")
        .join(format!("{name}.bvh"));
    let text = std::fs::read_to_string(&path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    parse(&text, &path.display().to_string())
}

const CLIPS: [&str; 4] = ["stand_idle", "walk", "turn", "pick_up"];

#[test]
fn committed_files_equal_generated() {
    let repo_mocap = dihgen_testkit::repo().join("mocap");
    if std::env::var("DIHGEN_UPDATE_MOCAP").as_deref() == Ok("1") {
        motion::author_defaults(&repo_mocap).unwrap();
    }
    let dir = tempfile::tempdir().unwrap();
    let written = motion::author_defaults(dir.path()).unwrap();
    let names: Vec<String> = written
        .iter()
        .map(|p| p.file_name().unwrap().to_string_lossy().into_owned())
        .collect();
    let expect: Vec<String> = CLIPS.iter().map(|c| format!("{c}.bvh")).collect();
    assert_eq!(names, expect);
    let mut in_repo: Vec<String> = std::fs::read_dir(&repo_mocap)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .filter(|n| n.ends_with(".bvh"))
        .collect();
    in_repo.sort();
    let mut sorted = expect.clone();
    sorted.sort();
    assert_eq!(in_repo, sorted, "mocap/ holds exactly the default clips");
    for p in &written {
        let name = p.file_name().unwrap();
        let fresh = std::fs::read(p).unwrap();
        let old = std::fs::read(repo_mocap.join(name)).unwrap();
        assert!(
            fresh == old,
            "mocap/{} differs from the generator: run `dihgen mocap author --out mocap/` \
             (or DIHGEN_UPDATE_MOCAP=1 cargo test --test motion) and commit",
            name.to_string_lossy()
        );
    }
    // The folder holds no stray temporary files.
    assert!(std::fs::read_dir(dir.path()).unwrap().count() == CLIPS.len());
    let total: u64 = written
        .iter()
        .map(|p| std::fs::metadata(p).unwrap().len())
        .sum();
    assert!(total < 800_000, "default clips are {total} bytes");
}

#[test]
fn hierarchy_matches_cmu_cgspeed() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let path = assets.join("mocap/cmu/01_01.bvh");
    let text = std::fs::read_to_string(&path).unwrap();
    let cmu = parse(&text, "01_01.bvh");
    for clip in CLIPS {
        let ours = committed(clip);
        assert_eq!(ours.joints.len(), cmu.joints.len(), "{clip}");
        for (a, b) in ours.joints.iter().zip(&cmu.joints) {
            assert_eq!(a.name, b.name, "{clip}");
            let pa = a.parent.map(|p| ours.joints[p].name.as_str());
            let pb = b.parent.map(|p| cmu.joints[p].name.as_str());
            assert_eq!(pa, pb, "{clip}: parent of {}", a.name);
            assert_eq!(a.channels, b.channels, "{clip}: channels of {}", a.name);
            assert_eq!(
                a.end.is_some(),
                b.end.is_some(),
                "{clip}: end site of {}",
                a.name
            );
            // Same zero-pose directions (T-pose, splayed legs, feet forward) within 15°.
            if a.offset.length() > 1e-6 && b.offset.length() > 1e-6 {
                let ang = a.offset.angle_between(b.offset).to_degrees();
                assert!(
                    ang < 15.0,
                    "{clip}: offset direction of {} differs by {ang:.1}°",
                    a.name
                );
            }
        }
        assert!((ours.frame_time - 1.0 / 30.0).abs() < 1e-6);
    }
}

fn foot_points(b: &Bvh, pos: &[DVec3], rot: &[DQuat]) -> [Vec<DVec3>; 2] {
    let side = |foot: &str, toe: &str| {
        vec![
            pos[b.index(foot)],
            pos[b.index(toe)],
            b.end_site(pos, rot, toe),
        ]
    };
    [
        side("LeftFoot", "LeftToeBase"),
        side("RightFoot", "RightToeBase"),
    ]
}

#[test]
fn feet_stay_on_the_floor() {
    for clip in CLIPS {
        let b = committed(clip);
        let mut lowest = f64::INFINITY;
        for f in 0..b.frames.len() {
            let (pos, rot) = b.fk(f);
            let pts = foot_points(&b, &pos, &rot);
            let low = pts
                .iter()
                .flatten()
                .map(|p| p.y)
                .fold(f64::INFINITY, f64::min);
            assert!(
                low > -0.01,
                "{clip} frame {f}: a foot is {low:.3} m below the floor"
            );
            assert!(
                low < 0.09,
                "{clip} frame {f}: both feet in the air (lowest {low:.3} m)"
            );
            lowest = lowest.min(low);
        }
        assert!(
            lowest < 0.015,
            "{clip}: feet never touch the floor ({lowest:.3} m)"
        );
    }
}

#[test]
fn walk_moves_forward_without_foot_sliding() {
    let b = committed("walk");
    let n = b.frames.len();
    let first = b.fk(0).0[0];
    let last = b.fk(n - 1).0[0];
    assert!(last.z - first.z >= 2.0, "walked {:.2} m", last.z - first.z);
    assert!(
        (last.x - first.x).abs() < 0.1,
        "drifted sideways {:.2} m",
        last.x - first.x
    );
    for toe in ["LeftToeBase", "RightToeBase"] {
        let i = b.index(toe);
        let mut contact: Vec<DVec3> = Vec::new();
        let mut contacts = 0;
        let mut check = |c: &mut Vec<DVec3>| {
            if c.len() >= 3 {
                contacts += 1;
                let slide = c
                    .iter()
                    .map(|p| DVec3::new(p.x - c[0].x, 0.0, p.z - c[0].z).length());
                let slide = slide.fold(0.0, f64::max);
                assert!(slide < 0.02, "{toe}: stance foot slides {slide:.3} m");
            }
            c.clear();
        };
        for f in 0..n {
            let p = b.fk(f).0[i];
            if p.y < 0.03 {
                contact.push(p);
            } else {
                check(&mut contact);
            }
        }
        check(&mut contact);
        assert!(contacts >= 3, "{toe}: only {contacts} foot contacts");
    }
}

/// Heading of the pelvis (rotation of its forward axis about +Y), unwrapped, in degrees.
fn headings(b: &Bvh) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    for f in 0..b.frames.len() {
        let fwd = b.fk(f).1[0] * DVec3::Z;
        let mut h = fwd.x.atan2(fwd.z).to_degrees();
        if let Some(&prev) = out.last() {
            h += 360.0 * ((prev - h) / 360.0).round();
        }
        out.push(h);
    }
    out
}

#[test]
fn turn_goes_round_once_on_the_spot() {
    let b = committed("turn");
    let h = headings(&b);
    let total = h.last().unwrap() - h[0];
    assert!((total - 360.0).abs() < 15.0, "turned {total:.1}°");
    let start = b.fk(0).0[0];
    for f in 0..b.frames.len() {
        let p = b.fk(f).0[0];
        let d = DVec3::new(p.x - start.x, 0.0, p.z - start.z).length();
        assert!(
            d < 0.2,
            "frame {f}: root wandered {d:.2} m from where the turn started"
        );
    }
    // Other clips don't spin.
    for clip in ["stand_idle", "walk", "pick_up"] {
        let h = headings(&committed(clip));
        let spread =
            h.iter().cloned().fold(f64::MIN, f64::max) - h.iter().cloned().fold(f64::MAX, f64::min);
        assert!(spread < 20.0, "{clip}: pelvis heading varies {spread:.1}°");
    }
}

#[test]
fn pick_up_reaches_the_floor_and_stands_up() {
    let b = committed("pick_up");
    let mut lowest = f64::INFINITY;
    for f in 0..b.frames.len() {
        let (pos, rot) = b.fk(f);
        for hand in ["LFingers", "RFingers"] {
            lowest = lowest.min(b.end_site(&pos, &rot, hand).y);
        }
        lowest = lowest
            .min(pos[b.index("LeftHand")].y)
            .min(pos[b.index("RightHand")].y);
    }
    assert!(lowest < 0.25, "hands get down to {lowest:.2} m only");
    assert!(
        lowest > -0.01,
        "a hand goes through the floor ({lowest:.3} m)"
    );
    let head = |f: usize| {
        let (pos, rot) = b.fk(f);
        b.end_site(&pos, &rot, "Head").y
    };
    let n = b.frames.len();
    let low = (0..n).map(head).fold(f64::INFINITY, f64::min);
    assert!(
        head(0) > 1.6 && head(n - 1) > 1.6,
        "starts and ends standing"
    );
    assert!(low < 1.2, "head only goes down to {low:.2} m");
}

fn angle_at(a: DVec3, b: DVec3, c: DVec3) -> f64 {
    // Flexion: 0 when a, b, c are in line.
    (b - a).angle_between(c - b).to_degrees()
}

#[test]
fn knees_and_elbows_stay_anatomical() {
    for clip in CLIPS {
        let b = committed(clip);
        for f in 0..b.frames.len() {
            let (pos, _) = b.fk(f);
            for side in ["Left", "Right"] {
                let hip = pos[b.index(&format!("{side}UpLeg"))];
                let knee = pos[b.index(&format!("{side}Leg"))];
                let ankle = pos[b.index(&format!("{side}Foot"))];
                let toe = pos[b.index(&format!("{side}ToeBase"))];
                let flex = angle_at(hip, knee, ankle);
                assert!(
                    flex < 140.0,
                    "{clip} frame {f}: {side} knee flexed {flex:.0}°"
                );
                // The knee points the way the foot points (never bends backwards).
                let mid = (hip + ankle) * 0.5;
                let fwd = DVec3::new(toe.x - ankle.x, 0.0, toe.z - ankle.z).normalize();
                let out = (knee - mid).dot(fwd);
                assert!(
                    flex < 10.0 || out > 0.0,
                    "{clip} frame {f}: {side} knee bends backwards"
                );
                let sh = pos[b.index(&format!("{side}Arm"))];
                let el = pos[b.index(&format!("{side}ForeArm"))];
                let wr = pos[b.index(&format!("{side}Hand"))];
                let flex = angle_at(sh, el, wr);
                assert!(
                    flex < 150.0,
                    "{clip} frame {f}: {side} elbow flexed {flex:.0}°"
                );
            }
        }
    }
}

#[test]
fn motion_is_continuous() {
    for clip in CLIPS {
        let b = committed(clip);
        let n = b.frames.len();
        let locals: Vec<Vec<DQuat>> = (0..n)
            .map(|f| {
                let (pos, rot) = b.fk(f);
                let _ = pos;
                b.joints
                    .iter()
                    .enumerate()
                    .map(|(i, j)| j.parent.map_or(rot[i], |p| rot[p].inverse() * rot[i]))
                    .collect()
            })
            .collect();
        let mut max_step = (0.0f64, String::new());
        let mut max_jerk = (0.0f64, String::new());
        for f in 1..n {
            for (i, j) in b.joints.iter().enumerate() {
                let step = locals[f - 1][i].angle_between(locals[f][i]).to_degrees();
                if step > max_step.0 {
                    max_step = (step, format!("{} at frame {f}", j.name));
                }
                if f >= 2 {
                    let prev = locals[f - 2][i]
                        .angle_between(locals[f - 1][i])
                        .to_degrees();
                    if (step - prev).abs() > max_jerk.0 {
                        max_jerk = ((step - prev).abs(), format!("{} at frame {f}", j.name));
                    }
                }
            }
            // Channel values too (no Euler wrap-around jumps).
            for (a, c) in b.frames[f - 1].iter().zip(&b.frames[f]).skip(3) {
                assert!(
                    (a - c).abs() < 20.0,
                    "{clip} frame {f}: channel jumps {a} → {c}"
                );
            }
        }
        eprintln!("{clip}: fastest {max_step:?}, largest speed change {max_jerk:?}");
        // At 30 fps the swinging knee of a walk turns up to ~14° per frame (~420°/s) and
        // accelerates by up to ~10° per frame² (~150 rad/s²), as in real gait; a pop would
        // exceed both.
        assert!(
            max_step.0 < 15.0,
            "{clip}: {} turns {:.1}° in one frame",
            max_step.1,
            max_step.0
        );
        assert!(
            max_jerk.0 < 12.0,
            "{clip}: {} changes speed by {:.1}°/frame",
            max_jerk.1,
            max_jerk.0
        );
        let root_step = (1..n)
            .map(|f| (b.fk(f).0[0] - b.fk(f - 1).0[0]).length())
            .fold(0.0, f64::max);
        assert!(
            root_step < 0.06,
            "{clip}: root moves {root_step:.3} m in one frame"
        );
    }
}

#[test]
fn author_defaults_reports_bad_folder() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let err = motion::author_defaults(&file.join("mocap")).unwrap_err();
    assert!(format!("{err:#}").contains("not-a-dir"), "{err:#}");
    let _ = Path::new("");
}

#[test]
fn default_clips_parse_with_dihgen_bvh_and_retarget_onto_the_default_characters() {
    let clips = dihgen_synth::assets::clips(&[]).unwrap();
    let names: Vec<&str> = clips.iter().map(|c| c.id.as_str()).collect();
    assert_eq!(names, ["pick_up", "stand_idle", "turn", "walk"]);
    for character in dihgen_synth::assets::characters(&[]).unwrap() {
        for clip in &clips {
            assert_eq!(clip.bvh.joints.len(), 31, "{}", clip.id);
            let rt =
                dihgen_synth::retarget::Retarget::new_shared(clip.bvh.clone(), &character.skeleton)
                    .unwrap();
            assert_eq!(rt.matched().len(), 31, "{} onto {}", clip.id, character.id);
            assert_eq!(rt.num_frames(), clip.bvh.num_frames);
        }
    }
}
