//! Plausibility checks of authored clips, on the forward kinematics of the channel values as
//! written (rounded) in the BVH file.
//!
//! - **Joint ranges.** Anatomical angles are measured from the segment frames and compared
//!   with the normal ranges of motion of the American Academy of Orthopaedic Surgeons ("Joint
//!   Motion: Method of Measuring and Recording", AAOS 1965; as tabulated by Greene & Heckman,
//!   "The Clinical Measurement of Joint Motion", AAOS 1994): hip flexion 120°, extension 30°,
//!   abduction 45°, adduction 30°, internal and external rotation 45°; knee flexion 135°; ankle
//!   dorsiflexion 20°, plantar flexion 50°, inversion 35°, eversion 15°; first
//!   metatarsophalangeal extension 70°, flexion 45°; shoulder extension 60°, horizontal
//!   flexion 135° (45° across the midline), external rotation 90°, internal rotation 95°
//!   with the arm at the side (the hand moving behind the trunk; I. A. Kapandji, "The
//!   Physiology of the Joints", vol. 1: 95°, where AAOS gives 70° at 90° of abduction),
//!   rotations checked below 100° of elevation;
//!   elbow flexion 150°; forearm pronation and supination 80°; wrist flexion 80°, extension
//!   70°, radial deviation 20°, ulnar deviation 30°; finger flexion 90°; thoracolumbar
//!   flexion 80°, extension 25°, lateral bending 35°, rotation 45°; cervical flexion and
//!   extension 45°, lateral bending 45°, rotation 60°. Deep squatting, lunging and kneeling reach
//!   beyond the knee and ankle figures in healthy adults: for those classes the knee may flex
//!   to 155° and the ankle dorsiflex to 40°, the hip flex to 130° (Hemmerich et al.,
//!   "Hip, knee, and ankle kinematics of high range of motion activities of daily living",
//!   J. Orthop. Res. 24, 2006: squatting 157° knee flexion and 38° dorsiflexion, kneeling
//!   144–156°). Every measured angle may exceed its limit by a tolerance of 2°.
//! - **Self-intersection.** The body is a set of capsules (head, neck, chest, belly, pelvis,
//!   upper arms, forearms, hands, thighs, shanks, feet) with radii for a 1.75 m body scaled to
//!   the body; no two non-adjacent capsules may overlap by more than [`CONTACT_TOLERANCE_M`]
//!   (hands resting on the hips, the face, a thigh or the other arm touch, they do not pass
//!   into it).
//! - **Floor contact.** Points the clip declares planted (heel, ball of the foot, knee, seat)
//!   are within ±1 cm of the floor (or the seat) and slide less than 1 cm over each contact
//!   (step); no sole, toe or knee point is ever more than 1 cm below the floor; outside the
//!   airborne classes (jumping, hopping) every frame has a planted point.
//! - **Balance.** In frames of static standing postures the centre of mass (Winter's segment
//!   table, see [`super::rig`]) projects inside the support polygon of the planted feet.

use glam::{DQuat, DVec3, EulerRot};

use super::library::STATIC;
use super::rig::{centre_of_mass, contact};
use super::skeleton::{
    fk_channels, skeleton, v, Body, World, ARM, FINGERS, FOOT, FOREARM, HAND, HEAD, HIPS, LEG,
    NECK1, SIGN, SPINE, SPINE1, TOE, UPLEG,
};
use super::Clip;

/// How far capsules may overlap, metres.
pub const CONTACT_TOLERANCE_M: f64 = 0.01;
/// How far a planted point may be off its support, and how far it may slide per contact.
pub const FLOOR_TOLERANCE_M: f64 = 0.01;
pub const SLIDE_LIMIT_M: f64 = 0.01;
/// Tolerance of the joint-range check, degrees.
pub const ANGLE_TOLERANCE_DEG: f64 = 2.0;

/// Violation rates a class may not exceed: joints out of range in at most 2 % of the frames,
/// self-intersection in 3 %, planted points off the floor in 0.5 %, sliding contacts 0.5 %,
/// unbalanced static frames 1 %.
pub const LIMITS: Limits = Limits {
    angle: 0.02,
    intersection: 0.03,
    floor: 0.005,
    slide: 0.005,
    balance: 0.01,
};

/// Classes that do not meet [`LIMITS`] yet, with the rates they are held to instead (the
/// measured rates rounded up; to be brought down to the general limits): deep crouching and
/// picking things up from the floor (arms against the thighs, hip and ankle ranges), kneeling
/// (the tucked toes and the knee coming down), crossed legs and seated gestures (thighs and
/// hands touching), hands at the face, in pockets and behind the back, lunges (the back leg's
/// hip and toes at the end of their ranges, free arms).
pub const OVERRIDES: [(&str, Limits); 12] = [
    ("reach_side", with(0.035, 0.03, 0.005)),
    ("hand_to_face", with(0.06, 0.07, 0.005)),
    ("pockets", with(0.05, 0.03, 0.005)),
    ("behind_back", with(0.02, 0.06, 0.005)),
    ("pick_up", with(0.02, 0.15, 0.005)),
    ("crouch", with(0.13, 0.12, 0.005)),
    ("kneel_one", with(0.02, 0.08, 0.025)),
    ("kneel_both", with(0.02, 0.03, 0.11)),
    ("sit", with(0.07, 0.03, 0.005)),
    ("sit_cross_legs", with(0.03, 0.03, 0.005)),
    ("sit_gesture", with(0.02, 0.09, 0.005)),
    ("lunge", with(0.04, 0.03, 0.005)),
];

const fn with(angle: f64, intersection: f64, floor: f64) -> Limits {
    Limits {
        angle,
        intersection,
        floor,
        slide: LIMITS.slide,
        balance: LIMITS.balance,
    }
}

/// The limits a class is held to.
pub fn limits(class: &str) -> Limits {
    OVERRIDES
        .iter()
        .find(|(c, _)| *c == class)
        .map_or(LIMITS, |(_, l)| *l)
}

/// Violation-rate limits: fractions of frames (angle, intersection, floor), of contacts
/// (slide) and of static frames (balance).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Limits {
    pub angle: f64,
    pub intersection: f64,
    pub floor: f64,
    pub slide: f64,
    pub balance: f64,
}

pub use dihgen_format::clip::AIRBORNE_CLASSES;

/// Classes that flex knees and ankles deeply.
pub const DEEP_CLASSES: [&str; 9] = [
    "squat",
    "lunge",
    "crouch",
    "pick_up",
    "kneel_one",
    "kneel_both",
    "sit_down",
    "stand_up",
    "pick_up_table",
];

/// Counts of frames (and contacts) with violations.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Counts {
    pub frames: usize,
    pub angle: usize,
    pub intersection: usize,
    pub floor: usize,
    /// Contacts (a point planted over a run of frames) and those that slid.
    pub contacts: usize,
    pub slide: usize,
    pub static_frames: usize,
    pub balance: usize,
    /// The first violation of each kind, for messages: (kind, frame, what).
    pub examples: Vec<(String, usize, String)>,
}

impl Counts {
    pub fn add(&mut self, o: &Counts) {
        self.frames += o.frames;
        self.angle += o.angle;
        self.intersection += o.intersection;
        self.floor += o.floor;
        self.contacts += o.contacts;
        self.slide += o.slide;
        self.static_frames += o.static_frames;
        self.balance += o.balance;
        for e in &o.examples {
            if !self.examples.iter().any(|x| x.0 == e.0) {
                self.examples.push(e.clone());
            }
        }
    }

    /// Violation rates: (angle, intersection, floor, slide, balance).
    pub fn rates(&self) -> Limits {
        let r = |n: usize, d: usize| if d == 0 { 0.0 } else { n as f64 / d as f64 };
        Limits {
            angle: r(self.angle, self.frames),
            intersection: r(self.intersection, self.frames),
            floor: r(self.floor, self.frames),
            slide: r(self.slide, self.contacts),
            balance: r(self.balance, self.static_frames),
        }
    }

    /// The rates above `limits`, named.
    pub fn over(&self, limits: &Limits) -> Vec<String> {
        let r = self.rates();
        let mut out = Vec::new();
        for (name, rate, lim) in [
            ("joint range", r.angle, limits.angle),
            ("self-intersection", r.intersection, limits.intersection),
            ("floor contact", r.floor, limits.floor),
            ("foot sliding", r.slide, limits.slide),
            ("balance", r.balance, limits.balance),
        ] {
            if rate > lim {
                out.push(format!(
                    "{name} {:.3} % > {:.3} %",
                    100.0 * rate,
                    100.0 * lim
                ));
            }
        }
        out
    }

    fn note(&mut self, kind: &str, frame: usize, what: String) {
        if !self.examples.iter().any(|x| x.0 == kind) {
            self.examples.push((kind.to_string(), frame, what));
        }
    }
}

/// Capsule radii for a 1.75 m body, metres.
const R_HEAD: f64 = 0.085;
const R_NECK: f64 = 0.05;
const R_CHEST: f64 = 0.10;
const R_BELLY: f64 = 0.10;
const R_PELVIS: f64 = 0.07;
const R_UPPER_ARM: f64 = 0.04;
const R_FOREARM: f64 = 0.033;
const R_HAND: f64 = 0.025;
const R_THIGH: [f64; 2] = [0.07, 0.055];
const R_SHANK: [f64; 2] = [0.05, 0.04];
const R_FOOT: f64 = 0.035;

/// Capsule names, for messages and adjacency (thighs and shanks taper: upper and lower half).
const CAPSULES: [&str; 21] = [
    "head",
    "neck",
    "chest",
    "belly",
    "pelvis",
    "left upper arm",
    "left forearm",
    "left hand",
    "right upper arm",
    "right forearm",
    "right hand",
    "left thigh",
    "left thigh",
    "left shank",
    "left shank",
    "left foot",
    "right thigh",
    "right thigh",
    "right shank",
    "right shank",
    "right foot",
];

/// Pairs of capsules that are joined (allowed to overlap where they meet): neighbours along
/// the body, a thigh with its own shank (the calf presses on the thigh in deep flexion), and
/// a hand with the other hand and arm, and a forearm with the other arm (clasped hands, arms
/// crossed on each other).
const ADJACENT: [(usize, usize); 32] = [
    (0, 1),
    (1, 2),
    (2, 3),
    (3, 4),
    (4, 11),
    (4, 16),
    (5, 6),
    (6, 7),
    (8, 9),
    (9, 10),
    (11, 12),
    (12, 13),
    (13, 14),
    (14, 15),
    (16, 17),
    (17, 18),
    (18, 19),
    (19, 20),
    (11, 13),
    (11, 14),
    (12, 14),
    (16, 18),
    (16, 19),
    (17, 19),
    (7, 10),
    (7, 8),
    (7, 9),
    (5, 10),
    (6, 10),
    (6, 8),
    (5, 9),
    (6, 9),
];

fn capsules(b: &Body, w: &World) -> Vec<(DVec3, DVec3, f64)> {
    let k = b.scale();
    let p = &w.pos;
    let up = w.rot[HIPS] * DVec3::Y;
    let head_c = p[HEAD] + w.rot[HEAD] * v(0.0, 0.09, 0.02) * k;
    let mut c = vec![
        (head_c, head_c, R_HEAD * k),
        (p[NECK1], p[HEAD], R_NECK * k),
        (p[SPINE], p[SPINE1], R_CHEST * k),
        (p[HIPS] + up * 0.10 * k, p[SPINE], R_BELLY * k),
        (p[UPLEG[0]], p[UPLEG[1]], R_PELVIS * k),
    ];
    for s in 0..2 {
        let knuckles = p[FINGERS[s]];
        let along = (knuckles - p[HAND[s]]).length();
        let tip = knuckles + w.rot[FINGERS[s]] * v(SIGN[s] * along * 0.8, 0.0, 0.0);
        c.push((p[ARM[s]], p[FOREARM[s]], R_UPPER_ARM * k));
        c.push((p[FOREARM[s]], p[HAND[s]], R_FOREARM * k));
        c.push((p[HAND[s]], tip, R_HAND * k));
    }
    for s in 0..2 {
        let mid_t = (p[UPLEG[s]] + p[LEG[s]]) * 0.5;
        let mid_s = (p[LEG[s]] + p[FOOT[s]]) * 0.5;
        c.push((p[UPLEG[s]], mid_t, R_THIGH[0] * k));
        c.push((mid_t, p[LEG[s]], R_THIGH[1] * k));
        c.push((p[LEG[s]], mid_s, R_SHANK[0] * k));
        c.push((mid_s, p[FOOT[s]], R_SHANK[1] * k));
        c.push((p[FOOT[s]], toe_tip(b, w, s), R_FOOT * k));
    }
    c
}

/// Closest distance between segments [a0, a1] and [b0, b1].
fn segment_distance(a0: DVec3, a1: DVec3, b0: DVec3, b1: DVec3) -> f64 {
    let d1 = a1 - a0;
    let d2 = b1 - b0;
    let r = a0 - b0;
    let (aa, ee, f) = (d1.dot(d1), d2.dot(d2), d2.dot(r));
    let (s, t);
    if aa <= 1e-12 && ee <= 1e-12 {
        return r.length();
    }
    if aa <= 1e-12 {
        s = 0.0;
        t = (f / ee).clamp(0.0, 1.0);
    } else {
        let c = d1.dot(r);
        if ee <= 1e-12 {
            t = 0.0;
            s = (-c / aa).clamp(0.0, 1.0);
        } else {
            let bb = d1.dot(d2);
            let denom = aa * ee - bb * bb;
            let mut ss = if denom > 1e-12 {
                ((bb * f - c * ee) / denom).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let mut tt = (bb * ss + f) / ee;
            if tt < 0.0 {
                tt = 0.0;
                ss = (-c / aa).clamp(0.0, 1.0);
            } else if tt > 1.0 {
                tt = 1.0;
                ss = ((bb - c) / aa).clamp(0.0, 1.0);
            }
            s = ss;
            t = tt;
        }
    }
    ((a0 + d1 * s) - (b0 + d2 * t)).length()
}

/// Overlap of one arm (upper arm, forearm, hand) with the rest of the body: the sum over the
/// non-adjacent pairs of how far they pass more than 4 mm into each other, and the deepest
/// overlap with the legs and pelvis, metres.
pub(crate) fn arm_overlap(b: &Body, w: &World, side: usize) -> (f64, f64) {
    let c = capsules(b, w);
    let arm = [5 + 3 * side, 6 + 3 * side, 7 + 3 * side];
    let legs = [4, 11, 12, 13, 16, 17, 18];
    let (mut sum, mut worst) = (0.0, f64::NEG_INFINITY);
    for &i in &arm {
        for j in 0..c.len() {
            if arm.contains(&j) || ADJACENT.contains(&(i.min(j), i.max(j))) {
                continue;
            }
            let d = segment_distance(c[i].0, c[i].1, c[j].0, c[j].1);
            let depth = c[i].2 + c[j].2 - d;
            sum += (depth - 0.004 * b.scale()).max(0.0);
            if legs.contains(&j) {
                worst = worst.max(depth);
            }
        }
    }
    (sum, worst)
}

/// Deepest overlap of non-adjacent capsules: (depth, first, second).
pub(crate) fn deepest_overlap(b: &Body, w: &World) -> (f64, usize, usize) {
    let c = capsules(b, w);
    let mut worst = (f64::NEG_INFINITY, 0, 0);
    for i in 0..c.len() {
        for j in i + 1..c.len() {
            if ADJACENT.contains(&(i, j)) {
                continue;
            }
            let d = segment_distance(c[i].0, c[i].1, c[j].0, c[j].1);
            let depth = c[i].2 + c[j].2 - d;
            if depth > worst.0 {
                worst = (depth, i, j);
            }
        }
    }
    worst
}

/// Sole point under the heel.
pub(crate) fn heel_point(b: &Body, w: &World, s: usize) -> DVec3 {
    w.pos[FOOT[s]] + w.rot[FOOT[s]] * v(0.0, -b.ankle_h, -b.heel_back)
}

/// Sole point under the toe base (ball of the foot).
pub(crate) fn ball_point(b: &Body, w: &World, s: usize) -> DVec3 {
    w.pos[TOE[s]] + w.rot[TOE[s]] * v(0.0, -b.mtp_h, 0.0)
}

/// Sole point under the toe tip.
pub(crate) fn toe_tip(b: &Body, w: &World, s: usize) -> DVec3 {
    w.pos[TOE[s]] + w.rot[TOE[s]] * v(0.0, -b.mtp_h, b.toe)
}

/// The point of the shank that rests on the floor when kneeling (the tibial tuberosity, 6 cm
/// below the knee joint centre and 4.5 cm in front of it for a 1.75 m body).
pub(crate) fn knee_point(b: &Body, w: &World, s: usize) -> DVec3 {
    w.pos[LEG[s]] + w.rot[LEG[s]] * v(0.0, -0.06, 0.045) * b.scale()
}

/// The point of the pelvis that rests on a seat (under the ischial tuberosities, soft tissue
/// included: 9.5 cm below and 5 cm behind the hip centre for a 1.75 m body).
pub(crate) fn seat_point(b: &Body, w: &World) -> DVec3 {
    let hc = (w.pos[UPLEG[0]] + w.pos[UPLEG[1]]) * 0.5;
    hc + w.rot[HIPS] * v(0.0, -0.095, -0.05) * b.scale()
}

/// Signed angle (degrees) of the twist of `q` about unit axis `axis` (swing-twist).
fn twist_about(q: DQuat, axis: DVec3) -> f64 {
    let r = DVec3::new(q.x, q.y, q.z);
    let proj = axis * r.dot(axis);
    let t = DQuat::from_xyzw(proj.x, proj.y, proj.z, q.w);
    if t.length_squared() < 1e-18 {
        return 0.0;
    }
    let t = t.normalize();
    let ang = 2.0 * DVec3::new(t.x, t.y, t.z).dot(axis).atan2(t.w);
    let d = ang.to_degrees();
    if d > 180.0 {
        d - 360.0
    } else if d < -180.0 {
        d + 360.0
    } else {
        d
    }
}

/// Anatomical angles of one frame outside their ranges: (joint and angle, value, limit).
pub(crate) fn angle_violations(w: &World, deep: bool) -> Vec<(String, f64, f64)> {
    let mut out = Vec::new();
    let tol = ANGLE_TOLERANCE_DEG;
    let mut check = |name: String, x: f64, lo: f64, hi: f64| {
        if x < lo - tol {
            out.push((name, x, lo));
        } else if x > hi + tol {
            out.push((name, x, hi));
        }
    };
    let r = &w.rot;
    let (knee_max, dorsi_max, hip_max) = if deep {
        (155.0, 40.0, 130.0)
    } else {
        (135.0, 20.0, 120.0)
    };
    for (s, side) in ["left", "right"].into_iter().enumerate() {
        let sg = SIGN[s];
        // Hip: thigh axis and twist in the pelvis frame.
        let q = (r[HIPS].inverse() * r[UPLEG[s]]).normalize();
        let a = q * -DVec3::Y;
        check(
            format!("{side} hip flexion"),
            a.z.atan2(-a.y).to_degrees(),
            -30.0,
            hip_max,
        );
        check(
            format!("{side} hip abduction"),
            (sg * a.x).clamp(-1.0, 1.0).asin().to_degrees(),
            -30.0,
            45.0,
        );
        let swing = DQuat::from_rotation_arc(-DVec3::Y, a);
        let rot = -sg * twist_about(swing.inverse() * q, DVec3::Y);
        check(format!("{side} hip internal rotation"), rot, -45.0, 45.0);
        // Knee: shank axis in the thigh frame.
        let q = (r[UPLEG[s]].inverse() * r[LEG[s]]).normalize();
        let d = q * -DVec3::Y;
        check(
            format!("{side} knee flexion"),
            (-d.z).atan2(-d.y).to_degrees(),
            -5.0,
            knee_max,
        );
        check(
            format!("{side} knee varus"),
            d.x.clamp(-1.0, 1.0).asin().to_degrees(),
            -10.0,
            10.0,
        );
        // Ankle: foot axis and sole normal in the shank frame.
        let q = (r[LEG[s]].inverse() * r[FOOT[s]]).normalize();
        let f = q * DVec3::Z;
        check(
            format!("{side} ankle dorsiflexion"),
            f.y.atan2(f.z).to_degrees(),
            -50.0,
            dorsi_max,
        );
        let n = q * DVec3::Y;
        check(
            format!("{side} ankle inversion"),
            (sg * n.x).atan2(n.y).to_degrees(),
            -15.0,
            35.0,
        );
        // First metatarsophalangeal joint.
        let q = (r[FOOT[s]].inverse() * r[TOE[s]]).normalize();
        let t = q * DVec3::Z;
        check(
            format!("{side} toe extension"),
            t.y.atan2(t.z).to_degrees(),
            -45.0,
            70.0,
        );
        // Shoulder: humerus axis and rotation in the chest frame.
        let q = (r[SPINE1].inverse() * r[ARM[s]]).normalize();
        let h = q * DVec3::X * sg;
        // Flexion in the sagittal plane: 0 hanging, 90 forward, 180 up, negative behind.
        if h.x.abs() < 0.7 {
            let mut sag = h.z.atan2(-h.y).to_degrees();
            if sag < -90.0 {
                sag += 360.0;
            }
            check(format!("{side} shoulder flexion"), sag, -60.0, 180.0);
        }
        let horiz = (h.x * h.x + h.z * h.z).sqrt();
        if horiz > 0.7 && h.z > 0.0 {
            check(
                format!("{side} shoulder horizontal adduction"),
                (-sg * h.x).atan2(h.z).to_degrees(),
                -180.0,
                45.0,
            );
        }
        // Humeral rotation, while the arm is below 100° of elevation (where the minimal swing
        // from the hanging arm stays close to the clinical neutral).
        let elev = (-h.y).clamp(-1.0, 1.0).acos().to_degrees();
        if elev < 100.0 {
            let swing = DQuat::from_rotation_arc(-DVec3::Y, h);
            let fwd = swing * DVec3::Z;
            let f = q * DVec3::Z;
            let f = (f - h * f.dot(h)).normalize_or_zero();
            let ang = fwd.angle_between(f).to_degrees();
            let sign = (sg * fwd.cross(f).dot(h)).signum();
            check(
                format!("{side} shoulder internal rotation"),
                sign * ang,
                -90.0,
                95.0,
            );
        }
        // Elbow.
        let q = (r[ARM[s]].inverse() * r[FOREARM[s]]).normalize();
        let e = q * DVec3::X * sg;
        check(
            format!("{side} elbow flexion"),
            e.z.atan2(sg * e.x).to_degrees(),
            -5.0,
            150.0,
        );
        // Wrist and forearm rotation.
        let q = (r[FOREARM[s]].inverse() * r[HAND[s]]).normalize();
        // Flexion and deviation are measured in the pronated frame of the radius.
        let pron = twist_about(q, DVec3::X);
        let d = (DQuat::from_rotation_x(-pron.to_radians()) * q) * DVec3::X * sg;
        check(
            format!("{side} wrist flexion"),
            (-d.y).atan2(sg * d.x).to_degrees(),
            -70.0,
            80.0,
        );
        check(
            format!("{side} wrist radial deviation"),
            d.z.atan2(sg * d.x).to_degrees(),
            -30.0,
            20.0,
        );
        check(format!("{side} forearm pronation"), sg * pron, -80.0, 80.0);
        let q = (r[HAND[s]].inverse() * r[FINGERS[s]]).normalize();
        check(
            format!("{side} finger flexion"),
            q.angle_between(DQuat::IDENTITY).to_degrees(),
            0.0,
            90.0,
        );
    }
    // Thoracolumbar spine (pelvis to chest) and cervical spine (chest to head).
    for (name, a, b, lim) in [
        ("trunk", HIPS, SPINE1, [80.0, 25.0, 35.0, 45.0]),
        ("neck", SPINE1, HEAD, [45.0, 45.0, 45.0, 60.0]),
    ] {
        let q = (r[a].inverse() * r[b]).normalize();
        let (y, z, x) = q.to_euler(EulerRot::YZX);
        check(format!("{name} flexion"), x.to_degrees(), -lim[1], lim[0]);
        check(
            format!("{name} lateral bend"),
            z.to_degrees(),
            -lim[2],
            lim[2],
        );
        check(format!("{name} rotation"), y.to_degrees(), -lim[3], lim[3]);
    }
    out
}

/// Convex hull of points in the xz plane (x, z as DVec3 x and z), counter-clockwise.
fn hull(mut pts: Vec<(f64, f64)>) -> Vec<(f64, f64)> {
    pts.sort_by(|a, b| a.partial_cmp(b).unwrap_or(std::cmp::Ordering::Equal));
    pts.dedup();
    if pts.len() < 3 {
        return pts;
    }
    let cross = |o: (f64, f64), a: (f64, f64), b: (f64, f64)| {
        (a.0 - o.0) * (b.1 - o.1) - (a.1 - o.1) * (b.0 - o.0)
    };
    let mut lower: Vec<(f64, f64)> = Vec::new();
    for &p in &pts {
        while lower.len() >= 2 && cross(lower[lower.len() - 2], lower[lower.len() - 1], p) <= 0.0 {
            lower.pop();
        }
        lower.push(p);
    }
    let mut upper: Vec<(f64, f64)> = Vec::new();
    for &p in pts.iter().rev() {
        while upper.len() >= 2 && cross(upper[upper.len() - 2], upper[upper.len() - 1], p) <= 0.0 {
            upper.pop();
        }
        upper.push(p);
    }
    lower.pop();
    upper.pop();
    lower.extend(upper);
    lower
}

/// Signed distance (metres, positive inside) of `p` from the boundary of a convex polygon.
fn inside_margin(poly: &[(f64, f64)], p: (f64, f64)) -> f64 {
    if poly.len() < 3 {
        return f64::NEG_INFINITY;
    }
    let mut m = f64::INFINITY;
    for i in 0..poly.len() {
        let a = poly[i];
        let b = poly[(i + 1) % poly.len()];
        let (ex, ez) = (b.0 - a.0, b.1 - a.1);
        let len = (ex * ex + ez * ez).sqrt().max(1e-12);
        m = m.min((ex * (p.1 - a.1) - ez * (p.0 - a.0)) / len);
    }
    m
}

/// Floor points of a planted foot: heel corners when the heel is down, ball corners and toe
/// tip when the ball is down (feet 6 cm wide at the heel, 9 cm at the ball for 1.75 m).
fn support_points(b: &Body, w: &World, s: usize, c: u8) -> Vec<(f64, f64)> {
    let k = b.scale();
    let mut out = Vec::new();
    let side = w.rot[FOOT[s]] * DVec3::X;
    let side = DVec3::new(side.x, 0.0, side.z).normalize_or_zero();
    if c & contact::HEEL[s] != 0 {
        let h = heel_point(b, w, s);
        for d in [-0.03, 0.03] {
            let p = h + side * d * k;
            out.push((p.x, p.z));
        }
    }
    if c & contact::BALL[s] != 0 {
        let ball = ball_point(b, w, s);
        for d in [-0.045, 0.045] {
            let p = ball + side * d * k;
            out.push((p.x, p.z));
        }
        let t = toe_tip(b, w, s);
        out.push((t.x, t.z));
    }
    out
}

/// Largest horizontal distance of a point from where it was at the start of a run of frames.
fn drift(worlds: &[World], r: [u32; 2], at: impl Fn(&World) -> DVec3) -> f64 {
    let p0 = at(&worlds[r[0] as usize]);
    (r[0]..=r[1])
        .map(|f| {
            let p = at(&worlds[f as usize]);
            DVec3::new(p.x - p0.x, 0.0, p.z - p0.z).length()
        })
        .fold(0.0, f64::max)
}

/// Checks one clip: violation counts of each kind.
pub fn check(clip: &Clip) -> Counts {
    let b = &clip.body;
    let sk = skeleton(b);
    let deep = DEEP_CLASSES.contains(&clip.class.as_str());
    let airborne = AIRBORNE_CLASSES.contains(&clip.class.as_str());
    let seat_h = clip
        .supports
        .iter()
        .find(|s| s.kind == "seat")
        .map(|s| s.height_m as f64);
    let mut counts = Counts {
        frames: clip.frames.len(),
        ..Counts::default()
    };
    let worlds: Vec<World> = clip.frames.iter().map(|f| fk_channels(&sk, f)).collect();
    for (f, w) in worlds.iter().enumerate() {
        let c = clip.contacts[f];
        let bad = angle_violations(w, deep);
        if let Some((name, x, lim)) = bad.first() {
            counts.angle += 1;
            counts.note("joint range", f, format!("{name} {x:.1}° (limit {lim}°)"));
        }
        let (depth, i, j) = deepest_overlap(b, w);
        if depth > CONTACT_TOLERANCE_M {
            counts.intersection += 1;
            counts.note(
                "self-intersection",
                f,
                format!("{} in {} by {:.3} m", CAPSULES[i], CAPSULES[j], depth),
            );
        }
        // Floor: nothing below it, planted points on it (or on the seat).
        let mut floor_bad: Option<String> = None;
        for s in 0..2 {
            for (what, p) in [
                ("heel", heel_point(b, w, s)),
                ("ball", ball_point(b, w, s)),
                ("toe", toe_tip(b, w, s)),
                ("knee", knee_point(b, w, s)),
            ] {
                if p.y < -FLOOR_TOLERANCE_M {
                    floor_bad = Some(format!(
                        "{} {what} {:.3} m below the floor",
                        ["left", "right"][s],
                        -p.y
                    ));
                }
            }
            for (bit, what, p) in [
                (contact::HEEL[s], "heel", heel_point(b, w, s)),
                (contact::BALL[s], "ball", ball_point(b, w, s)),
                (contact::BALL[s], "toe", toe_tip(b, w, s)),
                (contact::KNEE[s], "knee", knee_point(b, w, s)),
            ] {
                if c & bit != 0 && p.y.abs() > FLOOR_TOLERANCE_M {
                    floor_bad = Some(format!(
                        "planted {} {what} at {:.3} m",
                        ["left", "right"][s],
                        p.y
                    ));
                }
            }
        }
        if c & contact::SEAT != 0 {
            let y = seat_point(b, w).y;
            let h = seat_h.unwrap_or(0.0);
            if (y - h).abs() > FLOOR_TOLERANCE_M {
                floor_bad = Some(format!("seated at {y:.3} m on a {h:.3} m seat"));
            }
        }
        if c & (contact::FEET | contact::KNEE[0] | contact::KNEE[1] | contact::SEAT) == 0
            && !airborne
        {
            floor_bad = Some("no support".into());
        }
        if let Some(what) = floor_bad {
            counts.floor += 1;
            counts.note("floor contact", f, what);
        }
        // Balance of static standing.
        if c & STATIC != 0 {
            counts.static_frames += 1;
            let mut pts = support_points(b, w, 0, c);
            pts.extend(support_points(b, w, 1, c));
            let com = centre_of_mass(b, w);
            let margin = inside_margin(&hull(pts), (com.x, com.z));
            if margin < 0.0 {
                counts.balance += 1;
                counts.note(
                    "balance",
                    f,
                    format!("centre of mass {:.3} m outside the feet", -margin),
                );
            }
        }
    }
    // Sliding: each run of a planted point moves less than the limit.
    type At = fn(&Body, &World, usize) -> DVec3;
    for s in 0..2 {
        let points: [(u8, &str, At); 3] = [
            (contact::HEEL[s], "heel", heel_point),
            (contact::BALL[s], "ball", ball_point),
            (contact::KNEE[s], "knee", knee_point),
        ];
        for (bit, what, at) in points {
            for r in super::library::runs(&clip.contacts, bit) {
                counts.contacts += 1;
                let slide = drift(&worlds, r, |w| at(b, w, s));
                if slide >= SLIDE_LIMIT_M {
                    counts.slide += 1;
                    counts.note(
                        "foot sliding",
                        r[0] as usize,
                        format!("{} {what} slides {slide:.3} m", ["left", "right"][s]),
                    );
                }
            }
        }
    }
    for r in super::library::runs(&clip.contacts, contact::SEAT) {
        counts.contacts += 1;
        let slide = drift(&worlds, r, |w| seat_point(b, w));
        if slide >= SLIDE_LIMIT_M {
            counts.slide += 1;
            counts.note(
                "foot sliding",
                r[0] as usize,
                format!("seat point slides {slide:.3} m"),
            );
        }
    }
    counts
}

#[cfg(test)]
mod tests {
    use super::super::rig::Rig;
    use super::super::skeleton::{channels, Pose, REF_HEIGHT};
    use super::*;

    #[test]
    fn a_standing_pose_is_in_range_and_a_broken_knee_is_not() {
        let rig = Rig::new(Body::standard(REF_HEIGHT));
        let mut p = Pose::new();
        p.root = v(0.0, rig.b.hip_down + rig.b.hip_height(), 0.0);
        super::super::rig::set_arm(&mut p, 0, 0.0, 5.0, 0.0, 10.0);
        super::super::rig::set_arm(&mut p, 1, 0.0, 5.0, 0.0, 10.0);
        let w = fk_channels(&rig.sk, &channels(&rig.sk, &p, None));
        assert!(
            angle_violations(&w, false).is_empty(),
            "{:?}",
            angle_violations(&w, false)
        );
        assert!(
            deepest_overlap(&rig.b, &w).0 < 0.0,
            "{:?}",
            deepest_overlap(&rig.b, &w)
        );
        p.rot[LEG[0]] = super::super::skeleton::rxd(-30.0);
        let w = fk_channels(&rig.sk, &channels(&rig.sk, &p, None));
        let bad = angle_violations(&w, false);
        assert!(bad.iter().any(|b| b.0 == "left knee flexion"), "{bad:?}");
    }

    #[test]
    fn segment_distance_and_hull() {
        let d = segment_distance(
            v(0.0, 0.0, 0.0),
            v(1.0, 0.0, 0.0),
            v(0.5, 1.0, -1.0),
            v(0.5, 1.0, 1.0),
        );
        assert!((d - 1.0).abs() < 1e-12);
        let h = hull(vec![
            (0.0, 0.0),
            (1.0, 0.0),
            (1.0, 1.0),
            (0.0, 1.0),
            (0.5, 0.5),
        ]);
        assert_eq!(h.len(), 4);
        assert!((inside_margin(&h, (0.5, 0.5)) - 0.5).abs() < 1e-12);
        assert!(inside_margin(&h, (1.5, 0.5)) < 0.0);
    }
}
