//! Procedural motion clips authored in the CMU cgspeed BVH skeleton.
//!
//! The repository cannot carry CMU motion data, so it ships its own default clips (standing idle,
//! walking, turning on the spot, picking something up from the floor). They use the joint names,
//! hierarchy, channel layout, Y-up axes, T-pose zero pose and length unit of the cgspeed
//! "CMU-friendly" BVH conversion, so that real CMU files can replace them unchanged.
//!
//! Conventions (as in CMU's files): +Y up, the character faces +Z, its left is +X. In the zero
//! pose the arms point sideways (palms down, thumbs forward), the legs hang down splayed 20°
//! outwards in the frontal plane (the cgspeed convention, undone by a ∓20° Z rotation of the
//! UpLeg joints when standing) and the feet point forward.
//!
//! Bone lengths come from average adult anthropometry, not from CMU: body height H = 1.75 m and
//! the segment-length fractions of Drillis & Contini as tabulated by D. A. Winter,
//! "Biomechanics and Motor Control of Human Movement" (4th ed., 2009, fig. 4.1): thigh 0.245 H,
//! shank 0.246 H, upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, shoulder height 0.818 H,
//! hip height 0.530 H, ankle height 0.039 H, foot length 0.152 H. Hip-joint centres are 0.18 m
//! apart and shoulder-joint centres 0.36 m apart (typical adult joint-centre spacings, narrower
//! than Winter's outer hip and shoulder breadths).
//!
//! Motions are built from anatomical joint angles plus analytic two-bone inverse kinematics: the
//! feet are placed on the floor first (rolling over heel and forefoot in gait, never sliding)
//! and the legs are solved to reach them, so the root translation follows from the stance legs.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

use anyhow::{Context, Result};
use glam::{DMat3, DQuat, DVec3, EulerRot};

use dihgen_format::atomic::write_atomic;

/// Metres per CMU BVH length unit ((1/0.45) inch, CMU's own unit).
pub const CMU_UNIT_M: f64 = 0.056444;

/// Frame time of the authored clips in seconds (30 fps).
pub(crate) const FRAME_TIME: f64 = 1.0 / 30.0;

/// A motion clip in the CMU cgspeed skeleton.
#[derive(Debug, Clone, PartialEq)]
pub struct Clip {
    /// Clip name; the file is `<name>.bvh`.
    pub name: String,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Channel values per frame in hierarchy order, as written in the BVH file: root position
    /// (CMU units) and Z, Y, X rotations (degrees) for the root, then Z, Y, X for each joint.
    pub frames: Vec<Vec<f64>>,
}

/// Number of joints of the cgspeed skeleton (the root included).
pub(crate) const JOINT_COUNT: usize = 31;

/// Joint names of the cgspeed skeleton in hierarchy (depth-first) order.
pub(crate) const JOINT_NAMES: [&str; JOINT_COUNT] = [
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
    "LFingers",
    "LThumb",
    "RightShoulder",
    "RightArm",
    "RightForeArm",
    "RightHand",
    "RightFingerBase",
    "RFingers",
    "RThumb",
];

/// Channels per frame: 6 for the root, 3 for each other joint.
pub(crate) const CHANNEL_COUNT: usize = 6 + 3 * (JOINT_COUNT - 1);

// Anthropometry (metres), see the module documentation.
const HEIGHT: f64 = 1.75;
const THIGH: f64 = 0.245 * HEIGHT;
const SHANK: f64 = 0.246 * HEIGHT;
const UPPER_ARM: f64 = 0.186 * HEIGHT;
const FOREARM: f64 = 0.146 * HEIGHT;
const HAND: f64 = 0.108 * HEIGHT;
/// Ankle-joint height above the sole (0.039 H).
const ANKLE_H: f64 = 0.039 * HEIGHT;
/// Height of the metatarsophalangeal (toe base) joint centre above the sole.
const MTP_H: f64 = 0.02;
/// Forward distance from the ankle to the toe base joint.
const MTP_FWD: f64 = 0.14;
/// Backward distance from the ankle to the heel contact point (foot length 0.152 H in all).
const HEEL_BACK: f64 = 0.05;
/// Hip-joint centre relative to the Hips root: half the 0.18 m spacing, down, forward.
const HIP_OFFSET: [f64; 3] = [0.09, -0.09, 0.04];
/// Lateral splay of the legs in the zero pose (cgspeed convention).
const LEG_SPLAY_DEG: f64 = 20.0;

// Joint indices, in the depth-first order of the cgspeed hierarchy.
const HIPS: usize = 0;
const HIPJ: [usize; 2] = [1, 6];
const UPLEG: [usize; 2] = [2, 7];
const LEG: [usize; 2] = [3, 8];
const FOOT: [usize; 2] = [4, 9];
const TOE: [usize; 2] = [5, 10];
const LOWERBACK: usize = 11;
const SPINE: usize = 12;
const SPINE1: usize = 13;
const NECK: usize = 14;
const NECK1: usize = 15;
const HEAD: usize = 16;
const CLAVICLE: [usize; 2] = [17, 24];
const ARM: [usize; 2] = [18, 25];
const FOREARM_J: [usize; 2] = [19, 26];
const HAND_J: [usize; 2] = [20, 27];
const FINGERS: [usize; 2] = [22, 29];

/// Side sign: +1 for the left (+X) side, −1 for the right.
const SIGN: [f64; 2] = [1.0, -1.0];

/// One joint of the authored skeleton.
struct Bone {
    name: &'static str,
    parent: Option<usize>,
    /// BVH offset from the parent, metres.
    offset: DVec3,
    /// End Site offset, metres.
    end: Option<DVec3>,
    /// Zero-pose correction: rotation from the anatomical (straight) frame of this joint to its
    /// BVH zero-pose frame; the legs use the cgspeed splay, everything else the identity.
    corr: DQuat,
}

fn v(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

fn rxd(deg: f64) -> DQuat {
    DQuat::from_rotation_x(deg.to_radians())
}

fn ryd(deg: f64) -> DQuat {
    DQuat::from_rotation_y(deg.to_radians())
}

fn rzd(deg: f64) -> DQuat {
    DQuat::from_rotation_z(deg.to_radians())
}

/// The skeleton in hierarchy order, offsets in metres.
fn skeleton() -> Vec<Bone> {
    let mut b: Vec<Bone> = Vec::with_capacity(JOINT_COUNT);
    fn push(
        b: &mut Vec<Bone>,
        parent: Option<usize>,
        offset: DVec3,
        end: Option<DVec3>,
        corr: DQuat,
    ) -> usize {
        b.push(Bone {
            name: JOINT_NAMES[b.len()],
            parent,
            offset,
            end,
            corr,
        });
        b.len() - 1
    }
    let id = DQuat::IDENTITY;
    push(&mut b, None, DVec3::ZERO, None, id);
    for s in SIGN {
        let splay = rzd(s * LEG_SPLAY_DEG);
        let hipj = push(&mut b, Some(HIPS), DVec3::ZERO, None, id);
        let hip = v(s * HIP_OFFSET[0], HIP_OFFSET[1], HIP_OFFSET[2]);
        let up = push(&mut b, Some(hipj), hip, None, splay);
        let leg = push(&mut b, Some(up), splay * v(0.0, -THIGH, 0.0), None, splay);
        let foot = push(&mut b, Some(leg), splay * v(0.0, -SHANK, 0.0), None, splay);
        push(
            &mut b,
            Some(foot),
            splay * v(0.0, MTP_H - ANKLE_H, MTP_FWD),
            Some(splay * v(0.0, -0.012, 0.06)),
            splay,
        );
    }
    let lb = push(&mut b, Some(HIPS), DVec3::ZERO, None, id);
    let sp = push(&mut b, Some(lb), v(0.0, 0.18, -0.005), None, id);
    let sp1 = push(&mut b, Some(sp), v(0.0, 0.1825, 0.005), None, id);
    let neck = push(&mut b, Some(sp1), DVec3::ZERO, None, id);
    let neck1 = push(&mut b, Some(neck), v(0.0, 0.07, 0.01), None, id);
    push(
        &mut b,
        Some(neck1),
        v(0.0, 0.10, 0.0),
        Some(v(0.0, 0.20, 0.02)),
        id,
    );
    for s in SIGN {
        let cl = push(&mut b, Some(sp1), DVec3::ZERO, None, id);
        let arm = push(&mut b, Some(cl), v(s * 0.18, 0.05, -0.01), None, id);
        let fore = push(&mut b, Some(arm), v(s * UPPER_ARM, 0.0, 0.0), None, id);
        let hand = push(&mut b, Some(fore), v(s * FOREARM, 0.0, 0.0), None, id);
        let fb = push(&mut b, Some(hand), DVec3::ZERO, None, id);
        push(
            &mut b,
            Some(fb),
            v(s * HAND * 0.5, 0.0, 0.0),
            Some(v(s * HAND * 0.5, 0.0, 0.0)),
            id,
        );
        push(
            &mut b,
            Some(hand),
            DVec3::ZERO,
            Some(v(s * 0.04, 0.0, 0.04)),
            id,
        );
    }
    debug_assert_eq!(b.len(), JOINT_COUNT);
    b
}

/// A pose: root position (metres) and per-joint anatomical local rotations (for the root: the
/// pelvis orientation in the world).
#[derive(Clone)]
struct Pose {
    root: DVec3,
    rot: [DQuat; JOINT_COUNT],
}

impl Pose {
    fn new() -> Self {
        Pose {
            root: DVec3::ZERO,
            rot: [DQuat::IDENTITY; JOINT_COUNT],
        }
    }
}

/// World positions and anatomical world orientations of all joints.
struct World {
    pos: Vec<DVec3>,
    rot: Vec<DQuat>,
}

fn fk(sk: &[Bone], p: &Pose) -> World {
    let mut pos = Vec::with_capacity(JOINT_COUNT);
    let mut rot: Vec<DQuat> = Vec::with_capacity(JOINT_COUNT);
    for (j, bone) in sk.iter().enumerate() {
        match bone.parent {
            None => {
                pos.push(p.root);
                rot.push(p.rot[j]);
            }
            Some(par) => {
                let bvh_parent = rot[par] * sk[par].corr.inverse();
                pos.push(pos[par] + bvh_parent * bone.offset);
                rot.push((rot[par] * p.rot[j]).normalize());
            }
        }
    }
    World { pos, rot }
}

/// BVH Euler angles (Z, Y, X order, R = Rz·Ry·Rx) in degrees, choosing among the equivalent
/// solutions the one nearest to `prev` so that the channel curves stay continuous.
fn euler_zyx(q: DQuat, prev: Option<[f64; 3]>) -> [f64; 3] {
    let (z, y, x) = q.to_euler(EulerRot::ZYX);
    let a = [z.to_degrees(), y.to_degrees(), x.to_degrees()];
    let b = [a[0] + 180.0, 180.0 - a[1], a[2] + 180.0];
    let Some(p) = prev else {
        return a;
    };
    let near = |c: [f64; 3]| -> [f64; 3] {
        let mut o = c;
        for i in 0..3 {
            o[i] += 360.0 * ((p[i] - c[i]) / 360.0).round();
        }
        o
    };
    let (na, nb) = (near(a), near(b));
    let dist = |c: [f64; 3]| (0..3).map(|i| (c[i] - p[i]).powi(2)).sum::<f64>();
    if dist(na) <= dist(nb) {
        na
    } else {
        nb
    }
}

/// Channel values of a pose (see [`Clip::frames`]).
fn channels(sk: &[Bone], p: &Pose, prev: Option<&[f64]>) -> Vec<f64> {
    let mut out = Vec::with_capacity(CHANNEL_COUNT);
    out.extend((p.root / CMU_UNIT_M).to_array());
    for (j, bone) in sk.iter().enumerate() {
        let corr_parent = bone.parent.map_or(DQuat::IDENTITY, |par| sk[par].corr);
        let q = (corr_parent * p.rot[j] * bone.corr.inverse()).normalize();
        let base = if j == 0 { 3 } else { 3 + 3 * j };
        let prev_e = prev.map(|pr| [pr[base], pr[base + 1], pr[base + 2]]);
        out.extend(euler_zyx(q, prev_e));
    }
    out
}

fn clamp01(t: f64) -> f64 {
    t.clamp(0.0, 1.0)
}

/// Cubic ease 0 → 1 with zero slope at both ends (C1).
fn ease(t: f64) -> f64 {
    let t = clamp01(t);
    t * t * (3.0 - 2.0 * t)
}

/// Quintic ease 0 → 1 with zero slope and curvature at both ends (C2).
fn ease5(t: f64) -> f64 {
    let t = clamp01(t);
    t * t * t * (t * (6.0 * t - 15.0) + 10.0)
}

/// Smooth bump: 0 outside [0, 1], sin²(πt) inside (C1).
fn bump(t: f64) -> f64 {
    if (0.0..=1.0).contains(&t) {
        (std::f64::consts::PI * t).sin().powi(2)
    } else {
        0.0
    }
}

/// C1 approximation of max(0, x) with a quadratic blend of half-width `w`.
fn soft_relu(x: f64, w: f64) -> f64 {
    if x >= w {
        x
    } else if x <= -w {
        0.0
    } else {
        (x + w).powi(2) / (4.0 * w)
    }
}

/// Smooth minimum (log-sum-exp), never above the true minimum.
fn soft_min(vals: &[f64], k: f64) -> f64 {
    let m = vals.iter().copied().fold(f64::INFINITY, f64::min);
    let s: f64 = vals.iter().map(|&x| (-(x - m) / k).exp()).sum();
    m - k * s.ln()
}

fn quat_from_axes(x: DVec3, y: DVec3, z: DVec3) -> DQuat {
    DQuat::from_mat3(&DMat3::from_cols(x, y, z)).normalize()
}

/// Two-bone IK: the direction of the upper bone, the unit direction (perpendicular to it) toward
/// which the lower bone bends, and the flexion angle in degrees (0 = straight). The middle joint
/// points toward `pole`. Out-of-reach targets give the straight chain pointing at them.
fn two_bone(root: DVec3, target: DVec3, l1: f64, l2: f64, pole: DVec3) -> (DVec3, DVec3, f64) {
    let d = target - root;
    let dh = d.normalize();
    let dist = d
        .length()
        .clamp((l1 - l2).abs() + 1e-6, (l1 + l2) * (1.0 - 1e-9));
    let cos_inner = ((l1 * l1 + l2 * l2 - dist * dist) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
    let flex = 180.0 - cos_inner.acos().to_degrees();
    let cos_a = ((l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist)).clamp(-1.0, 1.0);
    let alpha = cos_a.acos();
    let q = (pole - pole.dot(dh) * dh).normalize();
    let u = dh * alpha.cos() + q * alpha.sin();
    let b = dh * alpha.sin() - q * alpha.cos();
    (u, b, flex)
}

/// The pose of a foot on the floor: ankle position, anatomical world rotation of the foot and
/// local toe rotation. `print` is the floor point below the ankle of the flat foot, `yaw_deg`
/// its heading and `pitch_deg` its pitch (positive: toes up, rolling over the heel; negative:
/// heel up, rolling over the toe base, the toes staying flat on the floor).
fn foot_on_floor(print: DVec3, yaw_deg: f64, pitch_deg: f64) -> (DVec3, DQuat, DQuat) {
    let heading = ryd(yaw_deg);
    let foot = heading * rxd(-pitch_deg);
    let ankle = if pitch_deg >= 0.0 {
        let heel = print + heading * v(0.0, 0.0, -HEEL_BACK);
        heel + foot * v(0.0, ANKLE_H, HEEL_BACK)
    } else {
        let mtp = print + heading * v(0.0, MTP_H, MTP_FWD);
        mtp + foot * v(0.0, ANKLE_H - MTP_H, -MTP_FWD)
    };
    let toe = rxd(-soft_relu(-pitch_deg, 4.0));
    (ankle, foot, toe)
}

/// Solves one leg so that its ankle reaches `ankle` with the foot in world rotation `foot`
/// (the knee pointing along the foot).
fn leg_ik(sk: &[Bone], pose: &mut Pose, side: usize, ankle: DVec3, foot: DQuat, toe: DQuat) {
    let w = fk(sk, pose);
    let hip = w.pos[UPLEG[side]];
    let pelvis = w.rot[HIPJ[side]];
    let pole = foot * DVec3::Z;
    let (u, b, flex) = two_bone(hip, ankle, THIGH, SHANK, pole);
    let y = -u;
    let z = -b;
    let thigh = quat_from_axes(y.cross(z), y, z);
    pose.rot[UPLEG[side]] = pelvis.inverse() * thigh;
    pose.rot[LEG[side]] = rxd(flex);
    let shank = thigh * rxd(flex);
    pose.rot[FOOT[side]] = (shank.inverse() * foot).normalize();
    pose.rot[TOE[side]] = toe;
}

/// Solves one arm so that its wrist reaches `target`, the elbow pointing toward `pole`.
fn arm_ik(sk: &[Bone], pose: &mut Pose, side: usize, target: DVec3, pole: DVec3) {
    let w = fk(sk, pose);
    let shoulder = w.pos[ARM[side]];
    let parent = w.rot[CLAVICLE[side]];
    let s = SIGN[side];
    let (u, b, flex) = two_bone(shoulder, target, UPPER_ARM, FOREARM, pole);
    let x = s * u;
    let z = b;
    let y = z.cross(x);
    pose.rot[ARM[side]] = parent.inverse() * quat_from_axes(x, y, z);
    pose.rot[FOREARM_J[side]] = ryd(-s * flex);
}

/// Arm from anatomical angles (degrees): shoulder flexion (forward), abduction from the hanging
/// position, humeral rotation (positive: internal) and elbow flexion.
fn set_arm(pose: &mut Pose, side: usize, flex: f64, abd: f64, twist: f64, elbow: f64) {
    let s = SIGN[side];
    pose.rot[ARM[side]] = rxd(-flex) * rzd(-s * (90.0 - abd)) * rxd(-s * twist);
    pose.rot[FOREARM_J[side]] = ryd(-s * elbow);
}

/// Finger flexion (degrees) at the finger base.
fn set_fingers(pose: &mut Pose, side: usize, flex: f64) {
    pose.rot[FINGERS[side]] = rzd(-SIGN[side] * flex);
}

/// Hip-joint positions relative to the hip centre for a pelvis orientation.
fn hip_rel(pelvis: DQuat, side: usize) -> DVec3 {
    pelvis * v(SIGN[side] * HIP_OFFSET[0], 0.0, 0.0)
}

/// Highest hip-centre height for which the leg still reaches `ankle` with the knee flexed at
/// least `knee_min` degrees.
fn reach_height(
    pelvis: DQuat,
    side: usize,
    hip_centre_xz: DVec3,
    ankle: DVec3,
    knee_min: f64,
) -> f64 {
    let k = knee_min.to_radians();
    let len = (THIGH * THIGH + SHANK * SHANK + 2.0 * THIGH * SHANK * k.cos()).sqrt();
    let hip = hip_centre_xz + hip_rel(pelvis, side);
    let horiz = ((hip.x - ankle.x).powi(2) + (hip.z - ankle.z).powi(2)).min(len * len * 0.99);
    ankle.y - hip_rel(pelvis, side).y + (len * len - horiz).sqrt()
}

/// Root position that puts the hip centre (midpoint of the hip joints) at `hc`.
fn root_from_hip_centre(pelvis: DQuat, hc: DVec3) -> DVec3 {
    hc - pelvis * v(0.0, HIP_OFFSET[1], HIP_OFFSET[2])
}

/// Samples `frames` frames of a pose function into a clip.
fn build(name: &str, frames: usize, mut pose_at: impl FnMut(&[Bone], f64) -> Pose) -> Clip {
    let sk = skeleton();
    let mut out: Vec<Vec<f64>> = Vec::with_capacity(frames);
    for i in 0..frames {
        let p = pose_at(&sk, i as f64 * FRAME_TIME);
        let ch = channels(&sk, &p, out.last().map(|f| f.as_slice()));
        out.push(ch);
    }
    Clip {
        name: name.to_string(),
        frame_time: FRAME_TIME,
        frames: out,
    }
}

fn tau() -> f64 {
    std::f64::consts::TAU
}

/// Standing still for 8 s: postural sway with weight shifts, breathing, glances, small arm
/// movements. All signals have periods dividing 8 s, so the clip loops seamlessly.
fn stand_idle() -> Clip {
    let period = 8.0;
    let frames = (period / FRAME_TIME).round() as usize;
    build("stand_idle", frames, |sk, t| {
        let w = tau() * t / period;
        let mut p = Pose::new();
        let sway = 0.032 * w.sin() + 0.006 * (3.0 * w + 0.7).sin();
        let roll = 3.0 * sway / 0.032;
        let pelvis = ryd(3.0 * (w + 0.5).sin()) * rxd(4.0 + 0.8 * (2.0 * w).sin()) * rzd(roll);
        p.rot[HIPS] = pelvis;
        let prints = [v(0.10, 0.0, 0.0), v(-0.10, 0.0, 0.02)];
        let feet: Vec<_> = (0..2)
            .map(|s| foot_on_floor(prints[s], SIGN[s] * 8.0, 0.0))
            .collect();
        let hc_xz = v(sway, 0.0, 0.025 + 0.008 * (2.0 * w + 1.0).sin());
        let reach: Vec<f64> = (0..2)
            .map(|s| reach_height(pelvis, s, hc_xz, feet[s].0, 4.0))
            .collect();
        let hc = v(hc_xz.x, soft_min(&reach, 0.004) - 0.002, hc_xz.z);
        p.root = root_from_hip_centre(pelvis, hc);
        let breath = (2.0 * w).sin();
        p.rot[LOWERBACK] = rzd(-0.8 * roll) * rxd(-2.0) * ryd(-1.5 * (w + 0.5).sin());
        p.rot[SPINE] = rxd(-0.6 * breath) * rzd(-0.2 * roll);
        p.rot[SPINE1] = rxd(1.0 - breath);
        let look = 12.0 * (w + 2.0).sin() + 4.0 * (3.0 * w + 1.0).sin();
        p.rot[NECK] = rxd(3.0);
        p.rot[NECK1] = ryd(0.4 * look) * rxd(1.5 * (2.0 * w + 0.3).sin());
        p.rot[HEAD] = ryd(0.6 * look) * rxd(2.0 + 2.5 * (2.0 * w + 2.0).sin()) * rzd(-0.3 * roll);
        for s in 0..2 {
            let sg = SIGN[s];
            p.rot[CLAVICLE[s]] = rzd(sg * 1.5 * breath) * ryd(sg * 2.0);
            set_arm(
                &mut p,
                s,
                3.0 * (w + sg).sin(),
                7.0 + 1.5 * roll * sg,
                8.0,
                14.0 + 4.0 * (w + 1.5 * sg).sin(),
            );
            set_fingers(&mut p, s, 15.0);
        }
        for (s, f) in feet.iter().enumerate() {
            leg_ik(sk, &mut p, s, f.0, f.1, f.2);
        }
        p
    })
}

// Gait parameters of `walk`.
const GAIT_CYCLE_S: f64 = 1.1;
const STEP_M: f64 = 0.62;
const STANCE: f64 = 0.62;
const HEEL_STRIKE_PITCH: f64 = 15.0;
const TOE_OFF_PITCH: f64 = 40.0;
/// Slope of the forefoot-rocker pitch curve at toe-off (relative to its mean slope).
const TOE_OFF_SLOPE: f64 = 2.8;
const SWING_LIFT_M: f64 = 0.055;

/// Foot pitch (degrees) over the stance phase φ ∈ [0, STANCE]: heel rocker, foot flat,
/// forefoot rocker.
fn stance_pitch(phi: f64) -> f64 {
    if phi < 0.12 {
        HEEL_STRIKE_PITCH * (1.0 - ease(phi / 0.12))
    } else if phi < 0.35 {
        0.0
    } else {
        let u = (phi - 0.35) / (STANCE - 0.35);
        -TOE_OFF_PITCH * hermite(0.0, 0.0, 1.0, TOE_OFF_SLOPE, u)
    }
}

/// Pitch rate of the foot at toe-off, degrees per unit of gait phase.
fn toe_off_pitch_rate() -> f64 {
    -TOE_OFF_PITCH * TOE_OFF_SLOPE / (STANCE - 0.35)
}

/// Cubic Hermite interpolation on u ∈ [0, 1] from p0 (slope m0) to p1 (slope m1).
fn hermite<T>(p0: T, m0: T, p1: T, m1: T, u: f64) -> T
where
    T: std::ops::Mul<f64, Output = T> + std::ops::Add<Output = T>,
{
    let u2 = u * u;
    let u3 = u2 * u;
    p0 * (2.0 * u3 - 3.0 * u2 + 1.0)
        + m0 * (u3 - 2.0 * u2 + u)
        + p1 * (3.0 * u2 - 2.0 * u3)
        + m1 * (u3 - u2)
}

/// Walking forward: four gait cycles (eight steps) at 1.13 m/s, as a cycle that loops (with
/// the forward offset of four strides).
fn walk() -> Clip {
    let cycles = 4.0;
    let frames = (cycles * GAIT_CYCLE_S / FRAME_TIME).round() as usize;
    let stride = 2.0 * STEP_M;
    build("walk", frames, |sk, t| {
        let mut p = Pose::new();
        let phase = t / GAIT_CYCLE_S;
        let phl = phase.fract();
        let c = tau() * phl;
        let yaw = -4.0 * c.cos();
        let roll = 3.0 * (c + 0.1 * tau()).sin();
        let pelvis = ryd(yaw) * rxd(6.0 + 1.0 * (2.0 * c).cos()) * rzd(roll);
        p.rot[HIPS] = pelvis;
        // Hip centre over the left ankle at φ = 0.25, swaying toward the stance foot.
        let hc_z = stride * (phase - 0.25);
        let hc_x = 0.02 * (c - 0.05 * tau()).sin();
        let mut feet = Vec::with_capacity(2);
        for (s, sign) in SIGN.into_iter().enumerate() {
            let u = phase - 0.5 * s as f64;
            let k = u.floor();
            let phi = u - k;
            let print = |kk: f64| v(sign * 0.08, 0.0, kk * stride + s as f64 * STEP_M);
            let toe_out = sign * 6.0;
            let f = if phi < STANCE {
                foot_on_floor(print(k), toe_out, stance_pitch(phi))
            } else {
                // Swing: the foot leaves the floor still rolling over the toes (matching the
                // ankle velocity of late stance) and lands on the heel at rest.
                let s_sw = (phi - STANCE) / (1.0 - STANCE);
                let rate = toe_off_pitch_rate() * (1.0 - STANCE);
                let eps = 0.01;
                let (a0, _, _) = foot_on_floor(print(k), toe_out, -TOE_OFF_PITCH);
                let (a0b, _, _) = foot_on_floor(print(k), toe_out, -TOE_OFF_PITCH + eps);
                let v0 = (a0b - a0) / eps * rate;
                let (a1, _, _) = foot_on_floor(print(k + 1.0), toe_out, HEEL_STRIKE_PITCH);
                let pitch = hermite(-TOE_OFF_PITCH, rate, HEEL_STRIKE_PITCH, 0.0, s_sw);
                // The knee folds early in the swing, lifting the foot before it swings
                // forward: lift ∝ s²(1 − s)^4.67, peaking at 30 % of the swing.
                let lift =
                    SWING_LIFT_M * (s_sw / 0.3).powi(2) * ((1.0 - s_sw) / 0.7).max(0.0).powf(4.67);
                let ankle = hermite(a0, v0, a1, DVec3::ZERO, s_sw) + v(0.0, lift, 0.0);
                let foot = ryd(toe_out) * rxd(-pitch);
                (ankle, foot, rxd(-soft_relu(-pitch, 4.0)))
            };
            feet.push(f);
        }
        let hc_xz = v(hc_x, 0.0, hc_z);
        let profile = 0.8975 + 0.0225 * (2.0 * tau() * (phl - 0.25)).cos();
        let r0 = reach_height(pelvis, 0, hc_xz, feet[0].0, 3.0);
        let r1 = reach_height(pelvis, 1, hc_xz, feet[1].0, 3.0);
        let hc = v(hc_x, soft_min(&[profile, r0, r1], 0.006), hc_z);
        p.root = root_from_hip_centre(pelvis, hc);
        // Trunk counter-rotates against the pelvis; the head keeps looking ahead.
        let counter = 2.2 * c.cos();
        p.rot[LOWERBACK] = ryd(counter) * rxd(-4.0) * rzd(-0.6 * roll);
        p.rot[SPINE] = ryd(counter) * rxd(-1.0) * rzd(-0.3 * roll);
        p.rot[SPINE1] = ryd(counter) * rxd(2.0);
        let trunk_yaw = yaw + 3.0 * counter;
        p.rot[NECK] = rxd(4.0);
        p.rot[NECK1] = ryd(-0.5 * trunk_yaw);
        p.rot[HEAD] = ryd(-0.5 * trunk_yaw) * rxd(2.0 + 1.0 * (2.0 * c).cos());
        for s in 0..2 {
            let sg = SIGN[s];
            let swing = -sg * c.cos();
            p.rot[CLAVICLE[s]] = ryd(sg * 2.0 * swing);
            set_arm(&mut p, s, 5.0 + 16.0 * swing, 9.0, 6.0, 22.0 + 9.0 * swing);
            set_fingers(&mut p, s, 20.0);
        }
        for (s, f) in feet.iter().enumerate() {
            leg_ik(sk, &mut p, s, f.0, f.1, f.2);
        }
        p
    })
}

/// Turning on the spot through 360° to the left, in sixteen small steps.
fn turn() -> Clip {
    let t0 = 0.5;
    let steps = 16;
    let step_period = 0.45;
    let swing = 0.36;
    let t_turn = steps as f64 * step_period;
    let total = t0 + t_turn + 0.6;
    let frames = (total / FRAME_TIME).round() as usize;
    let heading = move |t: f64| 360.0 * ease5((t - t0) / t_turn);
    let heading_rate = move |t: f64| {
        let x = (t - t0) / t_turn;
        if (0.0..=1.0).contains(&x) {
            30.0 * x * x * (1.0 - x) * (1.0 - x)
        } else {
            0.0
        }
    };
    // Planted yaw of each foot after each of its steps.
    let mut plan: [Vec<(f64, f64, f64)>; 2] = [Vec::new(), Vec::new()];
    let mut last = [0.0f64; 2];
    for j in 0..steps {
        let side = j % 2;
        let start = t0 + j as f64 * step_period;
        let end = start + swing;
        let target = if j + 2 >= steps {
            360.0
        } else {
            heading(end + 0.6 * step_period)
        };
        plan[side].push((start, last[side], target));
        last[side] = target;
    }
    build("turn", frames, move |sk, t| {
        let mut p = Pose::new();
        let psi = heading(t);
        let pelvis = ryd(psi) * rxd(5.0);
        p.rot[HIPS] = pelvis;
        let mut shift = 0.0;
        let mut feet = Vec::with_capacity(2);
        for s in 0..2 {
            let mut yaw = 0.0;
            let mut lift = 0.0;
            for &(start, from, to) in &plan[s] {
                let x = (t - start) / swing;
                if x >= 0.0 {
                    yaw = from + (to - from) * ease(x);
                    lift = bump(x);
                }
                shift -= SIGN[s] * bump((t - start + 0.08) / (swing + 0.16));
            }
            let print = ryd(yaw) * v(SIGN[s] * 0.09, 0.0, 0.0);
            let (mut ankle, foot, toe) = foot_on_floor(print, yaw + SIGN[s] * 5.0, 0.0);
            ankle.y += 0.045 * lift;
            feet.push((ankle, foot * rxd(6.0 * lift), toe));
        }
        let hc_xz = ryd(psi) * v(0.028 * shift, 0.0, 0.0);
        let r0 = reach_height(pelvis, 0, hc_xz, feet[0].0, 4.0);
        let r1 = reach_height(pelvis, 1, hc_xz, feet[1].0, 4.0);
        let hc = v(hc_xz.x, soft_min(&[0.905, r0, r1], 0.006), hc_xz.z);
        p.root = root_from_hip_centre(pelvis, hc);
        // The upper body and the gaze lead into the turn.
        let lead = heading_rate(t) / 1.875;
        p.rot[LOWERBACK] = ryd(4.0 * lead) * rxd(-3.0) * rzd(-0.8 * shift);
        p.rot[SPINE] = ryd(4.0 * lead);
        p.rot[SPINE1] = ryd(3.0 * lead) * rxd(2.0);
        p.rot[NECK] = rxd(4.0);
        p.rot[NECK1] = ryd(7.0 * lead);
        p.rot[HEAD] = ryd(10.0 * lead) * rxd(3.0);
        for (s, sg) in SIGN.into_iter().enumerate() {
            set_arm(
                &mut p,
                s,
                4.0 - sg * 6.0 * lead,
                9.0 + 4.0 * lead,
                6.0,
                18.0 + 8.0 * lead,
            );
            set_fingers(&mut p, s, 18.0);
        }
        for (s, f) in feet.iter().enumerate() {
            leg_ik(sk, &mut p, s, f.0, f.1, f.2);
        }
        p
    })
}

/// Bending down (hips back, knees and spine flexing) to pick up an object in front of the right
/// foot with the right hand, and standing up holding it.
fn pick_up() -> Clip {
    let total = 5.6;
    let frames = (total / FRAME_TIME).round() as usize;
    let (down0, down1, up0, up1) = (0.6, 2.0, 2.8, 4.4);
    let object = v(-0.13, 0.0, 0.36);
    build("pick_up", frames, move |sk, t| {
        let mut p = Pose::new();
        let b = if t < up0 {
            ease5((t - down0) / (down1 - down0))
        } else {
            1.0 - ease5((t - up0) / (up1 - up0))
        };
        let reach_w = ease5((t - down0) / (down1 - down0));
        let carry_w = ease5((t - up0) / (up1 - up0));
        let breath = (tau() * t / 4.0).sin();
        let pelvis = rxd(5.0 + 33.0 * b) * rzd(1.5 * b);
        p.rot[HIPS] = pelvis;
        let prints = [v(0.11, 0.0, 0.0), v(-0.11, 0.0, 0.03)];
        let feet: Vec<_> = (0..2)
            .map(|s| foot_on_floor(prints[s], SIGN[s] * 10.0, 0.0))
            .collect();
        let hc_xz = v(-0.015 * b, 0.0, 0.025 - 0.21 * b);
        let profile = 0.94 - 0.34 * b;
        let r0 = reach_height(pelvis, 0, hc_xz, feet[0].0, 4.0);
        let r1 = reach_height(pelvis, 1, hc_xz, feet[1].0, 4.0);
        let hc = v(
            hc_xz.x,
            soft_min(&[profile, r0, r1], 0.005) - 0.002,
            hc_xz.z,
        );
        p.root = root_from_hip_centre(pelvis, hc);
        p.rot[LOWERBACK] = rxd(-2.0 + 16.0 * b) * ryd(-4.0 * b);
        p.rot[SPINE] = rxd(14.0 * b) * ryd(-4.0 * b);
        p.rot[SPINE1] = rxd(2.0 + 10.0 * b - 0.8 * breath);
        p.rot[NECK] = rxd(3.0 - 12.0 * b);
        p.rot[NECK1] = rxd(-8.0 * b) * ryd(-6.0 * b);
        p.rot[HEAD] = rxd(3.0 - 12.0 * b + 10.0 * carry_w * (1.0 - b)) * ryd(-6.0 * b);
        let trunk = 5.0 + 33.0 * b + 28.0 * b + 10.0 * b;
        // Left arm hangs, following gravity as the trunk flexes.
        set_arm(
            &mut p,
            0,
            0.9 * trunk * b.sqrt().min(1.0) + 2.0,
            9.0,
            8.0,
            15.0 + 15.0 * b,
        );
        set_fingers(&mut p, 0, 15.0);
        p.rot[CLAVICLE[1]] = ryd(-6.0 * b);
        // Right arm: hanging → reaching the object (IK) → carrying it in front of the waist.
        set_arm(&mut p, 1, 2.0, 8.0, 8.0, 14.0);
        let hang = (p.rot[ARM[1]], p.rot[FOREARM_J[1]]);
        set_arm(&mut p, 1, 22.0, 12.0, 25.0, 85.0);
        let carry = (p.rot[ARM[1]], p.rot[FOREARM_J[1]]);
        let w = fk(sk, &p);
        let pole = w.rot[SPINE1] * v(-0.8, 0.3, -1.0);
        arm_ik(sk, &mut p, 1, object + v(0.0, 0.10, -0.04), pole);
        let ik = (p.rot[ARM[1]], p.rot[FOREARM_J[1]]);
        let reach = (hang.0.slerp(ik.0, reach_w), hang.1.slerp(ik.1, reach_w));
        p.rot[ARM[1]] = reach.0.slerp(carry.0, carry_w);
        p.rot[FOREARM_J[1]] = reach.1.slerp(carry.1, carry_w);
        p.rot[HAND_J[1]] = rxd(-25.0 * reach_w * (1.0 - carry_w));
        let grasp = ease((t - (down1 + 0.2)) / 0.5);
        set_fingers(&mut p, 1, 12.0 + 45.0 * grasp);
        for (s, f) in feet.iter().enumerate() {
            leg_ik(sk, &mut p, s, f.0, f.1, f.2);
        }
        p
    })
}

/// The default clips shipped in `mocap/`: `stand_idle`, `walk`, `turn`, `pick_up`.
pub(crate) fn default_clips() -> Vec<Clip> {
    vec![stand_idle(), walk(), turn(), pick_up()]
}

fn fmt_num(out: &mut String, x: f64, decimals: usize) {
    let s = format!("{x:.decimals$}");
    if s.trim_start_matches('-')
        .bytes()
        .all(|c| c == b'0' || c == b'.')
    {
        out.push_str(&format!("{:.decimals$}", 0.0));
    } else {
        out.push_str(&s);
    }
}

fn fmt_vec(out: &mut String, m: DVec3) {
    let u = m / CMU_UNIT_M;
    for (i, c) in u.to_array().into_iter().enumerate() {
        if i > 0 {
            out.push(' ');
        }
        fmt_num(out, c, 5);
    }
}

/// BVH text of a clip in the cgspeed layout (tabs, CMU units, 4 decimals in the motion).
pub(crate) fn write_bvh(clip: &Clip) -> String {
    let sk = skeleton();
    let mut out = String::new();
    out.push_str("HIERARCHY\n");
    let children =
        |j: usize| -> Vec<usize> { (0..sk.len()).filter(|&c| sk[c].parent == Some(j)).collect() };
    fn emit(
        sk: &[Bone],
        j: usize,
        depth: usize,
        out: &mut String,
        children: &dyn Fn(usize) -> Vec<usize>,
    ) {
        let ind = "\t".repeat(depth);
        let bone = &sk[j];
        if bone.parent.is_none() {
            let _ = writeln!(out, "{ind}ROOT {}", bone.name);
        } else {
            let _ = writeln!(out, "{ind}JOINT {}", bone.name);
        }
        let _ = writeln!(out, "{ind}{{");
        out.push_str(&format!("{ind}\tOFFSET "));
        fmt_vec(out, bone.offset);
        out.push('\n');
        if bone.parent.is_none() {
            let _ = writeln!(
                out,
                "{ind}\tCHANNELS 6 Xposition Yposition Zposition Zrotation Yrotation Xrotation"
            );
        } else {
            let _ = writeln!(out, "{ind}\tCHANNELS 3 Zrotation Yrotation Xrotation");
        }
        for c in children(j) {
            emit(sk, c, depth + 1, out, children);
        }
        if let Some(e) = bone.end {
            let _ = writeln!(out, "{ind}\tEnd Site");
            let _ = writeln!(out, "{ind}\t{{");
            out.push_str(&format!("{ind}\t\tOFFSET "));
            fmt_vec(out, e);
            out.push('\n');
            let _ = writeln!(out, "{ind}\t}}");
        }
        let _ = writeln!(out, "{ind}}}");
    }
    emit(&sk, 0, 0, &mut out, &children);
    out.push_str("MOTION\n");
    let _ = writeln!(out, "Frames: {}", clip.frames.len());
    let _ = writeln!(out, "Frame Time: {:.7}", clip.frame_time);
    for f in &clip.frames {
        for (i, &x) in f.iter().enumerate() {
            if i > 0 {
                out.push(' ');
            }
            fmt_num(&mut out, x, 4);
        }
        out.push('\n');
    }
    out
}

/// Writes the default clips as `<name>.bvh` into `out_dir` (each via a temporary file renamed
/// into place) and returns their paths.
pub fn author_defaults(out_dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("creating mocap folder {}", out_dir.display()))?;
    let mut paths = Vec::new();
    for clip in default_clips() {
        let path = out_dir.join(format!("{}.bvh", clip.name));
        write_atomic(&path, write_bvh(&clip).as_bytes())?;
        paths.push(path);
    }
    Ok(paths)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn euler_matches_bvh_order() {
        let (z, y, x) = (30.0f64, -50.0f64, 70.0f64);
        let q = rzd(z) * ryd(y) * rxd(x);
        let e = euler_zyx(q, None);
        assert!(
            (e[0] - z).abs() < 1e-9 && (e[1] - y).abs() < 1e-9 && (e[2] - x).abs() < 1e-9,
            "{e:?}"
        );
    }

    #[test]
    fn euler_continuity_picks_nearest_solution() {
        let prev = [0.0, 89.0, 0.0];
        let e = euler_zyx(ryd(91.0), Some(prev));
        assert!(
            (e[1] - 91.0).abs() < 1e-9 && e[0].abs() < 1e-9 && e[2].abs() < 1e-9,
            "{e:?}"
        );
        let e = euler_zyx(ryd(-170.0), Some([0.0, 185.0, 0.0]));
        let q = rzd(e[0]) * ryd(e[1]) * rxd(e[2]);
        assert!(q.angle_between(ryd(-170.0)) < 1e-9);
        assert!((e[1] - 190.0).abs() < 1e-9, "{e:?}");
    }

    #[test]
    fn two_bone_reaches_target_and_bends_away_from_pole() {
        let root = v(0.1, 1.0, 0.0);
        let target = v(0.0, 0.3, 0.2);
        let (u, b, flex) = two_bone(root, target, 0.45, 0.4, DVec3::Z);
        let mid = root + u * 0.45;
        let lower = (u * flex.to_radians().cos() + b * flex.to_radians().sin()) * 0.4;
        assert!((mid + lower - target).length() < 1e-9);
        assert!(
            mid.z > (root.z + target.z) / 2.0,
            "middle joint points to the pole"
        );
        assert!(flex > 0.0 && flex < 180.0);
    }

    #[test]
    fn leg_ik_places_ankle_and_foot() {
        let sk = skeleton();
        let mut p = Pose::new();
        p.rot[HIPS] = ryd(20.0) * rxd(10.0);
        p.root = v(0.0, 0.95, 0.0);
        let (ankle, foot, toe) = foot_on_floor(v(0.1, 0.0, 0.2), 25.0, -20.0);
        leg_ik(&sk, &mut p, 0, ankle, foot, toe);
        let w = fk(&sk, &p);
        assert!((w.pos[FOOT[0]] - ankle).length() < 1e-9);
        assert!(w.rot[FOOT[0]].angle_between(foot) < 1e-9);
        // The rolled-over toe base stays at its floor position.
        let mtp = v(0.1, 0.0, 0.2) + ryd(25.0) * v(0.0, MTP_H, MTP_FWD);
        assert!((w.pos[TOE[0]] - mtp).length() < 1e-9);
    }

    #[test]
    fn zero_pose_is_cgspeed_t_pose() {
        let sk = skeleton();
        // The pose whose BVH channels are all zero.
        let mut zero = Pose::new();
        for (j, bone) in sk.iter().enumerate() {
            let cp = bone.parent.map_or(DQuat::IDENTITY, |par| sk[par].corr);
            zero.rot[j] = cp.inverse() * bone.corr;
        }
        assert!(channels(&sk, &zero, None).iter().all(|c| c.abs() < 1e-9));
        let w = fk(&sk, &zero);
        let dir = |a: usize, b: usize| (w.pos[b] - w.pos[a]).normalize();
        assert!(dir(ARM[0], FOREARM_J[0]).abs_diff_eq(DVec3::X, 1e-12));
        assert!(dir(ARM[1], FOREARM_J[1]).abs_diff_eq(-DVec3::X, 1e-12));
        let splay = LEG_SPLAY_DEG.to_radians();
        assert!(dir(UPLEG[0], LEG[0]).abs_diff_eq(v(splay.sin(), -splay.cos(), 0.0), 1e-12));
        assert!(dir(UPLEG[1], LEG[1]).abs_diff_eq(v(-splay.sin(), -splay.cos(), 0.0), 1e-12));
        assert!(dir(SPINE, SPINE1).y > 0.99);
        // Standing straight (UpLeg Z = ∓20°): feet flat on the floor, head top at body height.
        let mut p = Pose::new();
        p.root = v(0.0, -HIP_OFFSET[1] + THIGH + SHANK + ANKLE_H, 0.0);
        let w = fk(&sk, &p);
        assert!((w.pos[FOOT[0]].y - ANKLE_H).abs() < 1e-12);
        assert!((w.pos[TOE[0]].y - MTP_H).abs() < 1e-12);
        let head_top = w.pos[HEAD] + w.rot[HEAD] * sk[HEAD].end.unwrap();
        assert!((head_top.y - HEIGHT).abs() < 0.02, "{}", head_top.y);
        let ch = channels(&sk, &p, None);
        assert!(
            (ch[3 + 3 * UPLEG[0]] + LEG_SPLAY_DEG).abs() < 1e-9,
            "left UpLeg Z"
        );
        assert!(
            (ch[3 + 3 * UPLEG[1]] - LEG_SPLAY_DEG).abs() < 1e-9,
            "right UpLeg Z"
        );
    }

    #[test]
    fn soft_min_is_below_min_and_smooth() {
        assert!(soft_min(&[1.0, 2.0], 0.01) <= 1.0);
        assert!((soft_min(&[1.0, 5.0], 0.01) - 1.0).abs() < 1e-12);
        assert!((soft_relu(1.0, 0.5) - 1.0).abs() < 1e-12 && soft_relu(-1.0, 0.5) == 0.0);
        assert!((soft_relu(0.5 - 1e-9, 0.5) - 0.5).abs() < 1e-6);
    }
}
