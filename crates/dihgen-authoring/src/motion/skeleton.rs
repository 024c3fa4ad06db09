//! The cgspeed skeleton built for one body's proportions, anatomical poses, forward kinematics
//! and the BVH channels of a pose.
//!
//! Conventions (as in CMU's files): +Y up, the character faces +Z, its left is +X. In the zero
//! pose the arms point sideways (palms down, thumbs forward), the legs hang down splayed 20°
//! outwards in the frontal plane (the cgspeed convention, undone by a ∓20° Z rotation of the
//! UpLeg joints when standing) and the feet point forward.
//!
//! Segment lengths are fractions of the body height H after Drillis & Contini as tabulated by
//! D. A. Winter, "Biomechanics and Motor Control of Human Movement" (4th ed., 2009, fig. 4.1):
//! thigh 0.245 H, shank 0.246 H, upper arm 0.186 H, forearm 0.146 H, hand 0.108 H, shoulder
//! height 0.818 H, hip height 0.530 H, ankle height 0.039 H, foot length 0.152 H. Hip-joint
//! centres are 0.103 H apart and shoulder-joint centres 0.206 H (0.18 m and 0.36 m at 1.75 m,
//! typical adult joint-centre spacings). Bodies vary in height and in their leg, arm, shoulder
//! and hip proportions ([`Body::sample`]); the trunk takes up the rest of the height.

use glam::{DQuat, DVec3, EulerRot};

use dihgen_types::rng::Rng;

/// Metres per CMU BVH length unit ((1/0.45) inch, CMU's own unit).
pub const CMU_UNIT_M: f64 = 0.056444;

/// Frame time of the authored clips in seconds (30 fps).
pub(crate) const FRAME_TIME: f64 = 1.0 / 30.0;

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

/// Lateral splay of the legs in the zero pose (cgspeed convention).
pub(crate) const LEG_SPLAY_DEG: f64 = 20.0;

/// Body height of the reference proportions, metres.
pub(crate) const REF_HEIGHT: f64 = 1.75;

// Joint indices, in the depth-first order of the cgspeed hierarchy.
pub(crate) const HIPS: usize = 0;
pub(crate) const HIPJ: [usize; 2] = [1, 6];
pub(crate) const UPLEG: [usize; 2] = [2, 7];
pub(crate) const LEG: [usize; 2] = [3, 8];
pub(crate) const FOOT: [usize; 2] = [4, 9];
pub(crate) const TOE: [usize; 2] = [5, 10];
pub(crate) const LOWERBACK: usize = 11;
pub(crate) const SPINE: usize = 12;
pub(crate) const SPINE1: usize = 13;
pub(crate) const NECK: usize = 14;
pub(crate) const NECK1: usize = 15;
pub(crate) const HEAD: usize = 16;
pub(crate) const CLAVICLE: [usize; 2] = [17, 24];
pub(crate) const ARM: [usize; 2] = [18, 25];
pub(crate) const FOREARM: [usize; 2] = [19, 26];
pub(crate) const HAND: [usize; 2] = [20, 27];
pub(crate) const FINGERS: [usize; 2] = [22, 29];

/// Side sign: +1 for the left (+X) side, −1 for the right.
pub(crate) const SIGN: [f64; 2] = [1.0, -1.0];

pub(crate) fn v(x: f64, y: f64, z: f64) -> DVec3 {
    DVec3::new(x, y, z)
}

pub(crate) fn rxd(deg: f64) -> DQuat {
    DQuat::from_rotation_x(deg.to_radians())
}

pub(crate) fn ryd(deg: f64) -> DQuat {
    DQuat::from_rotation_y(deg.to_radians())
}

pub(crate) fn rzd(deg: f64) -> DQuat {
    DQuat::from_rotation_z(deg.to_radians())
}

/// Segment lengths and joint spacings of one body, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct Body {
    pub height: f64,
    pub thigh: f64,
    pub shank: f64,
    pub upper_arm: f64,
    pub forearm: f64,
    pub hand: f64,
    /// Ankle-joint height above the sole.
    pub ankle_h: f64,
    /// Height of the metatarsophalangeal (toe base) joint centre above the sole.
    pub mtp_h: f64,
    /// Forward distance from the ankle to the toe base joint.
    pub mtp_fwd: f64,
    /// Backward distance from the ankle to the heel contact point.
    pub heel_back: f64,
    /// Toe length from the toe base joint to the toe tip.
    pub toe: f64,
    /// Half the hip-joint spacing.
    pub hip_half: f64,
    /// Hip-joint centres below the Hips root.
    pub hip_down: f64,
    /// Hip-joint centres in front of the Hips root.
    pub hip_fwd: f64,
    /// Hips root to Spine, Spine to Spine1.
    pub lumbar: f64,
    pub thoracic: f64,
    /// Spine1 to Neck1, Neck1 to Head, Head to the top of the head.
    pub neck: f64,
    pub head: f64,
    pub head_top: f64,
    /// Half the shoulder-joint spacing and the shoulders' height above Spine1.
    pub shoulder_half: f64,
    pub shoulder_up: f64,
}

impl Body {
    /// The reference proportions (Winter's fractions) at height `h`.
    pub fn standard(h: f64) -> Body {
        let k = h / REF_HEIGHT;
        Body {
            height: h,
            thigh: 0.245 * h,
            shank: 0.246 * h,
            upper_arm: 0.186 * h,
            forearm: 0.146 * h,
            hand: 0.108 * h,
            ankle_h: 0.039 * h,
            mtp_h: 0.02 * k,
            mtp_fwd: 0.14 * k,
            heel_back: 0.05 * k,
            toe: 0.06 * k,
            hip_half: 0.09 * k,
            hip_down: 0.09 * k,
            hip_fwd: 0.04 * k,
            lumbar: 0.18 * k,
            thoracic: 0.1825 * k,
            neck: 0.07 * k,
            head: 0.10 * k,
            head_top: 0.20 * k,
            shoulder_half: 0.18 * k,
            shoulder_up: 0.05 * k,
        }
    }

    /// A body drawn for one clip: height uniform in 1.50–1.95 m (the default cast's range),
    /// legs and arms ±4 %, shoulder spacing ±6 % and hip spacing −8 to +12 % of the
    /// reference proportions; the trunk takes up the rest of the height. Returns the body and
    /// its recorded parameters (height, leg, arm, shoulder, hip factors).
    pub fn sample(rng: &mut Rng) -> (Body, [f64; 5]) {
        let h = round_to(rng.uniform(1.50, 1.95), 0.005);
        let leg = round_to(rng.uniform(0.96, 1.04), 0.005);
        let arm = round_to(rng.uniform(0.96, 1.04), 0.005);
        let sh = round_to(rng.uniform(0.94, 1.06), 0.005);
        let hip = round_to(rng.uniform(0.92, 1.12), 0.005);
        let mut b = Body::standard(h);
        let legs_before = b.thigh + b.shank;
        b.thigh *= leg;
        b.shank *= leg;
        b.upper_arm *= arm;
        b.forearm *= arm;
        b.hand *= arm;
        b.shoulder_half *= sh;
        b.hip_half *= hip;
        // The trunk, neck and head absorb the change in leg length so the height stays `h`.
        let upper = b.hip_down + b.lumbar + b.thoracic + b.neck + b.head + b.head_top;
        let k = (upper - (b.thigh + b.shank - legs_before)) / upper;
        for x in [
            &mut b.hip_down,
            &mut b.lumbar,
            &mut b.thoracic,
            &mut b.neck,
            &mut b.head,
            &mut b.head_top,
            &mut b.shoulder_up,
        ] {
            *x *= k;
        }
        (b, [h, leg, arm, sh, hip])
    }

    /// Uniform size factor relative to the reference height.
    pub fn scale(&self) -> f64 {
        self.height / REF_HEIGHT
    }

    /// Leg length (hip joint to ankle, straight).
    pub fn leg(&self) -> f64 {
        self.thigh + self.shank
    }

    /// Hip-centre height standing straight with flat feet.
    pub fn hip_height(&self) -> f64 {
        self.ankle_h + self.shank + self.thigh
    }
}

/// `x` rounded to a multiple of `step`.
pub(crate) fn round_to(x: f64, step: f64) -> f64 {
    (x / step).round() * step
}

/// One joint of the authored skeleton.
#[derive(Debug, Clone)]
pub(crate) struct Bone {
    pub name: &'static str,
    pub parent: Option<usize>,
    /// BVH offset from the parent, metres.
    pub offset: DVec3,
    /// End Site offset, metres.
    pub end: Option<DVec3>,
    /// Zero-pose correction: rotation from the anatomical (straight) frame of this joint to its
    /// BVH zero-pose frame; the legs use the cgspeed splay, everything else the identity.
    pub corr: DQuat,
}

/// The skeleton of a body in hierarchy order, offsets in metres.
pub(crate) fn skeleton(b: &Body) -> Vec<Bone> {
    let mut sk: Vec<Bone> = Vec::with_capacity(JOINT_COUNT);
    fn push(
        sk: &mut Vec<Bone>,
        parent: Option<usize>,
        offset: DVec3,
        end: Option<DVec3>,
        corr: DQuat,
    ) -> usize {
        sk.push(Bone {
            name: JOINT_NAMES[sk.len()],
            parent,
            offset,
            end,
            corr,
        });
        sk.len() - 1
    }
    let id = DQuat::IDENTITY;
    let k = b.scale();
    push(&mut sk, None, DVec3::ZERO, None, id);
    for s in SIGN {
        let splay = rzd(s * LEG_SPLAY_DEG);
        let hipj = push(&mut sk, Some(HIPS), DVec3::ZERO, None, id);
        let hip = v(s * b.hip_half, -b.hip_down, b.hip_fwd);
        let up = push(&mut sk, Some(hipj), hip, None, splay);
        let leg = push(
            &mut sk,
            Some(up),
            splay * v(0.0, -b.thigh, 0.0),
            None,
            splay,
        );
        let foot = push(
            &mut sk,
            Some(leg),
            splay * v(0.0, -b.shank, 0.0),
            None,
            splay,
        );
        push(
            &mut sk,
            Some(foot),
            splay * v(0.0, b.mtp_h - b.ankle_h, b.mtp_fwd),
            Some(splay * v(0.0, -0.012 * k, b.toe)),
            splay,
        );
    }
    let lb = push(&mut sk, Some(HIPS), DVec3::ZERO, None, id);
    let sp = push(&mut sk, Some(lb), v(0.0, b.lumbar, -0.005 * k), None, id);
    let sp1 = push(&mut sk, Some(sp), v(0.0, b.thoracic, 0.005 * k), None, id);
    let neck = push(&mut sk, Some(sp1), DVec3::ZERO, None, id);
    let neck1 = push(&mut sk, Some(neck), v(0.0, b.neck, 0.01 * k), None, id);
    push(
        &mut sk,
        Some(neck1),
        v(0.0, b.head, 0.0),
        Some(v(0.0, b.head_top, 0.02 * k)),
        id,
    );
    for s in SIGN {
        let cl = push(&mut sk, Some(sp1), DVec3::ZERO, None, id);
        let arm = push(
            &mut sk,
            Some(cl),
            v(s * b.shoulder_half, b.shoulder_up, -0.01 * k),
            None,
            id,
        );
        let fore = push(&mut sk, Some(arm), v(s * b.upper_arm, 0.0, 0.0), None, id);
        let hand = push(&mut sk, Some(fore), v(s * b.forearm, 0.0, 0.0), None, id);
        let fb = push(&mut sk, Some(hand), DVec3::ZERO, None, id);
        push(
            &mut sk,
            Some(fb),
            v(s * b.hand * 0.5, 0.0, 0.0),
            Some(v(s * b.hand * 0.5, 0.0, 0.0)),
            id,
        );
        push(
            &mut sk,
            Some(hand),
            DVec3::ZERO,
            Some(v(s * 0.04 * k, 0.0, 0.04 * k)),
            id,
        );
    }
    debug_assert_eq!(sk.len(), JOINT_COUNT);
    sk
}

/// A pose: root position (metres) and per-joint anatomical local rotations (for the root: the
/// pelvis orientation in the world).
#[derive(Debug, Clone)]
pub(crate) struct Pose {
    pub root: DVec3,
    pub rot: [DQuat; JOINT_COUNT],
}

impl Pose {
    pub fn new() -> Self {
        Pose {
            root: DVec3::ZERO,
            rot: [DQuat::IDENTITY; JOINT_COUNT],
        }
    }
}

/// World positions and anatomical world orientations of all joints.
pub(crate) struct World {
    pub pos: [DVec3; JOINT_COUNT],
    pub rot: [DQuat; JOINT_COUNT],
}

/// Forward kinematics of an anatomical pose.
pub(crate) fn fk(sk: &[Bone], p: &Pose) -> World {
    let mut pos = [DVec3::ZERO; JOINT_COUNT];
    let mut rot = [DQuat::IDENTITY; JOINT_COUNT];
    for (j, bone) in sk.iter().enumerate() {
        match bone.parent {
            None => {
                pos[j] = p.root;
                rot[j] = p.rot[j];
            }
            Some(par) => {
                let bvh_parent = rot[par] * sk[par].corr.inverse();
                pos[j] = pos[par] + bvh_parent * bone.offset;
                rot[j] = (rot[par] * p.rot[j]).normalize();
            }
        }
    }
    World { pos, rot }
}

/// Forward kinematics of BVH channel values (the file's semantics: R = Rz·Ry·Rx per joint,
/// offsets in the parent's frame): joint positions and *anatomical* world rotations (the BVH
/// rotation times the joint's zero-pose correction), for checks that read the written clip.
pub(crate) fn fk_channels(sk: &[Bone], ch: &[f64]) -> World {
    let mut pos = [DVec3::ZERO; JOINT_COUNT];
    let mut bvh = [DQuat::IDENTITY; JOINT_COUNT];
    let mut rot = [DQuat::IDENTITY; JOINT_COUNT];
    for (j, bone) in sk.iter().enumerate() {
        let base = if j == 0 { 3 } else { 3 + 3 * j };
        let r = rzd(ch[base]) * ryd(ch[base + 1]) * rxd(ch[base + 2]);
        match bone.parent {
            None => {
                pos[j] = v(ch[0], ch[1], ch[2]) * CMU_UNIT_M + bone.offset;
                bvh[j] = r;
            }
            Some(par) => {
                pos[j] = pos[par] + bvh[par] * bone.offset;
                bvh[j] = (bvh[par] * r).normalize();
            }
        }
        rot[j] = bvh[j] * bone.corr;
    }
    World { pos, rot }
}

/// BVH Euler angles (Z, Y, X order, R = Rz·Ry·Rx) in degrees, choosing among the equivalent
/// solutions the one nearest to `prev` so that the channel curves stay continuous.
pub(crate) fn euler_zyx(q: DQuat, prev: Option<[f64; 3]>) -> [f64; 3] {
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

/// Decimals of the written root position (CMU units: 0.06 mm) and joint angles (0.1°: at most
/// 1.6 mm at the end of a 0.9 m limb).
pub(crate) const POSITION_DECIMALS: i32 = 3;
pub(crate) const ANGLE_DECIMALS: i32 = 1;

fn quantize(x: f64, decimals: i32) -> f64 {
    let k = 10f64.powi(decimals);
    let q = (x * k).round() / k;
    if q == 0.0 {
        0.0
    } else {
        q
    }
}

/// Channel values of a pose (root position in CMU units, then Z, Y, X degrees per joint),
/// rounded to what the BVH file holds; `prev` (the previous frame) keeps the angles continuous.
pub(crate) fn channels(sk: &[Bone], p: &Pose, prev: Option<&[f64]>) -> Vec<f64> {
    let mut out = Vec::with_capacity(CHANNEL_COUNT);
    out.extend(
        (p.root / CMU_UNIT_M)
            .to_array()
            .map(|x| quantize(x, POSITION_DECIMALS)),
    );
    for (j, bone) in sk.iter().enumerate() {
        let corr_parent = bone.parent.map_or(DQuat::IDENTITY, |par| sk[par].corr);
        let q = (corr_parent * p.rot[j] * bone.corr.inverse()).normalize();
        let base = if j == 0 { 3 } else { 3 + 3 * j };
        let prev_e = prev.map(|pr| [pr[base], pr[base + 1], pr[base + 2]]);
        out.extend(euler_zyx(q, prev_e).map(|x| quantize(x, ANGLE_DECIMALS)));
    }
    out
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
    fn zero_pose_is_cgspeed_t_pose_and_standing_reaches_body_height() {
        let b = Body::standard(REF_HEIGHT);
        let sk = skeleton(&b);
        let mut zero = Pose::new();
        for (j, bone) in sk.iter().enumerate() {
            let cp = bone.parent.map_or(DQuat::IDENTITY, |par| sk[par].corr);
            zero.rot[j] = cp.inverse() * bone.corr;
        }
        assert!(channels(&sk, &zero, None).iter().all(|c| c.abs() < 1e-9));
        let w = fk(&sk, &zero);
        let dir = |a: usize, c: usize| (w.pos[c] - w.pos[a]).normalize();
        assert!(dir(ARM[0], FOREARM[0]).abs_diff_eq(DVec3::X, 1e-12));
        assert!(dir(ARM[1], FOREARM[1]).abs_diff_eq(-DVec3::X, 1e-12));
        let splay = LEG_SPLAY_DEG.to_radians();
        assert!(dir(UPLEG[0], LEG[0]).abs_diff_eq(v(splay.sin(), -splay.cos(), 0.0), 1e-12));
        assert!(dir(UPLEG[1], LEG[1]).abs_diff_eq(v(-splay.sin(), -splay.cos(), 0.0), 1e-12));
        for h in [1.5, 1.75, 1.95] {
            let mut rng = Rng::new((h * 100.0) as u64);
            for body in [Body::standard(h), Body::sample(&mut rng).0] {
                let sk = skeleton(&body);
                let mut p = Pose::new();
                p.root = v(0.0, body.hip_down + body.hip_height(), 0.0);
                let w = fk(&sk, &p);
                assert!((w.pos[FOOT[0]].y - body.ankle_h).abs() < 1e-12);
                assert!((w.pos[TOE[0]].y - body.mtp_h).abs() < 1e-12);
                let top = w.pos[HEAD] + w.rot[HEAD] * sk[HEAD].end.unwrap();
                assert!(
                    (top.y - body.height).abs() < 0.002,
                    "{} {}",
                    top.y,
                    body.height
                );
                let ch = channels(&sk, &p, None);
                assert!((ch[3 + 3 * UPLEG[0]] + LEG_SPLAY_DEG).abs() < 1e-9);
                // The written channels reproduce the pose.
                let back = fk_channels(&sk, &ch);
                for j in 0..JOINT_COUNT {
                    assert!((back.pos[j] - w.pos[j]).length() < 1e-4);
                    assert!(back.rot[j].angle_between(w.rot[j]) < 1e-3);
                }
            }
        }
    }
}
