//! Upper-body gestures, shared by standing, walking and sitting clips: each adds keys to an
//! [`Upper`] over a time window (moving in, doing it, moving back to the rest posture) and
//! records its parameters. Targets are written for the left arm and mirrored for the right,
//! in metres for a 1.75 m body and scaled to the body.

use glam::DVec3;

use dihgen_types::rng::Rng;

use super::super::curves::Curve;
use super::super::library::Params;
use super::super::rig::Rig;
use super::super::skeleton::{v, SIGN};
use super::super::upper::{ArmGoal, Osc, Upper};
use super::{chance, mx, pick, side, side_name};

/// How far a held arm goal drifts: freely (waving, pointing, stretching) and with the hand
/// resting on the body (hips, face, crossed arms, pockets), metres.
const DRIFT_FREE: f64 = 0.09;
const DRIFT_CONTACT: f64 = 0.012;

/// Where a gesture happens.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Ctx {
    Standing,
    Walking,
    Seated,
}

/// The gestures.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Gesture {
    Wave,
    Point,
    ReachForward,
    ReachUp,
    ReachSide,
    ReachDown,
    ArmsCrossed,
    HandsOnHips,
    Phone,
    Face,
    Pockets,
    BehindBack,
    Carry,
    Stretch,
    LookAround,
    Talk,
}

impl Gesture {
    pub fn name(self) -> &'static str {
        match self {
            Gesture::Wave => "wave",
            Gesture::Point => "point",
            Gesture::ReachForward => "reach_forward",
            Gesture::ReachUp => "reach_up",
            Gesture::ReachSide => "reach_side",
            Gesture::ReachDown => "reach_down",
            Gesture::ArmsCrossed => "arms_crossed",
            Gesture::HandsOnHips => "hands_on_hips",
            Gesture::Phone => "phone",
            Gesture::Face => "hand_to_face",
            Gesture::Pockets => "pockets",
            Gesture::BehindBack => "behind_back",
            Gesture::Carry => "carry",
            Gesture::Stretch => "stretch",
            Gesture::LookAround => "look_around",
            Gesture::Talk => "talk",
        }
    }
}

/// What a gesture asks of the lower body: a heel raise (degrees, with its keys' times), a
/// weight shift toward a side (−1 … +1), and hip lowering (m), each over [in, out] windows.
#[derive(Debug, Clone, Default)]
pub(crate) struct Demands {
    /// The gesture's window and the arms it uses.
    pub window: [f64; 4],
    pub arms: Vec<usize>,
    pub heel: Option<([f64; 4], f64)>,
    pub shift: Option<([f64; 4], f64)>,
    pub lower: Option<([f64; 4], f64)>,
}

/// Adds to `c` a pulse of `delta`: rising over [w0, w1], held to w2, back over [w2, w3].
pub(crate) fn pulse(c: &mut Curve, w: [f64; 4], delta: f64) {
    c.pulse(w, delta);
}

/// Direction from elevation above straight down and plane of elevation (0: sideways in the
/// frontal plane, 90: straight forward), for the left arm, degrees.
fn dir(elev: f64, plane: f64) -> DVec3 {
    let (e, a) = (elev.to_radians(), plane.to_radians());
    v(e.sin() * a.cos(), -e.cos(), e.sin() * a.sin())
}

/// The body's arm dimensions: shoulder joint in the chest frame (left) and arm length.
fn shoulder(rig: &Rig) -> (DVec3, f64) {
    let b = &rig.b;
    (
        v(b.shoulder_half, b.shoulder_up, -0.01 * b.scale()),
        b.upper_arm + b.forearm,
    )
}

/// The window of a gesture within [t0, t1]: moving in and out take 0.5–1.0 s each.
fn window(rng: &mut Rng, t0: f64, t1: f64) -> [f64; 4] {
    let span = (t1 - t0).max(0.8);
    let m_in = rng.uniform(0.45, 0.95).min(0.4 * span);
    let m_out = rng.uniform(0.45, 0.95).min(0.4 * span);
    [t0, t0 + m_in, t0 + span - m_out, t0 + span]
}

/// Moves an arm from its rest goal to `g` over the window and back, drifting around `g` by
/// up to `m` metres while it is held.
fn arm_window(
    u: &mut Upper,
    rng: &mut Rng,
    s: usize,
    w: [f64; 4],
    g: ArmGoal,
    rest: ArmGoal,
    m: f64,
) {
    u.arms[s].to(w[0], rest).to(w[1], g);
    let hold = w[2] - w[1];
    let n = (hold / 0.6).floor() as usize;
    for i in 0..n {
        let t = w[1] + hold * (i + 1) as f64 / (n + 1) as f64;
        u.arms[s].to(t, g.dither(rng, m));
    }
    u.arms[s].to(w[2], g).to(w[3], rest);
}

/// Random gesturing strokes of a free arm over the window (a hand that talks along).
pub(crate) fn strokes(
    u: &mut Upper,
    rig: &Rig,
    rng: &mut Rng,
    a: usize,
    w: [f64; 4],
    rest: ArmGoal,
) {
    let k = rig.b.scale();
    let n = rng.below(3) as usize + 1;
    let mut goals = Vec::new();
    for _ in 0..n {
        let t = v(
            rng.uniform(0.08, 0.32),
            rng.uniform(-0.3, 0.0),
            rng.uniform(0.24, 0.42),
        ) * k;
        goals.push(
            ArmGoal::chest(mx(t, a), mx(v(0.7, -1.0, -0.2), a))
                .pron(rng.uniform(-60.0, 30.0))
                .wrist(rng.uniform(-30.0, 15.0), 0.0)
                .fingers(rng.uniform(5.0, 40.0)),
        );
    }
    arm_path(u, a, w, &goals, rest);
    no_swing(u, a, w);
}

/// Moves an arm through several goals, spread over the active part of the window.
fn arm_path(u: &mut Upper, s: usize, w: [f64; 4], goals: &[ArmGoal], rest: ArmGoal) {
    u.arms[s].to(w[0], rest);
    let n = goals.len();
    for (i, g) in goals.iter().enumerate() {
        let t = if n == 1 {
            w[1]
        } else {
            w[1] + (w[2] - w[1]) * i as f64 / (n - 1) as f64
        };
        u.arms[s].to(t, *g);
    }
    u.arms[s].to(w[3], rest);
}

/// Stops the gait's arm swing of arm `s` during the window (the gesturing arm).
fn no_swing(u: &mut Upper, s: usize, w: [f64; 4]) {
    u.swing_gain[s].pulse(w, -1.0);
}

/// Lowers the irregular drift of arm `s` during the window (a hand resting on the body).
fn still(u: &mut Upper, s: usize, w: [f64; 4]) {
    u.arm_noise[s].pulse(w, -0.85);
}

/// Adds gesture `g` to `u` over [t0, t1], returning what it asks of the legs. `rest` is the
/// posture of each arm before and after.
#[allow(clippy::too_many_arguments)]
pub(crate) fn add(
    u: &mut Upper,
    rig: &Rig,
    rng: &mut Rng,
    p: &mut Params,
    g: Gesture,
    t0: f64,
    t1: f64,
    ctx: Ctx,
    rest: [ArmGoal; 2],
) -> Demands {
    let k = rig.b.scale();
    let (sh, len) = shoulder(rig);
    let w = window(rng, t0, t1);
    let mut d = Demands {
        window: w,
        ..Demands::default()
    };
    p.text("gesture", g.name());
    match g {
        Gesture::Wave => {
            let both = chance(rng, 0.3);
            let high = chance(rng, 0.6);
            let s = side(rng);
            p.text("hand", if both { "both" } else { side_name(s) });
            p.text("height", if high { "high" } else { "low" });
            let hz = p.num("wave_hz", rng.uniform(1.4, 2.8), 0.05);
            let arms: Vec<usize> = if both { vec![0, 1] } else { vec![s] };
            let elev = p.num(
                "elevation_deg",
                if high {
                    rng.uniform(105.0, 165.0)
                } else {
                    rng.uniform(40.0, 80.0)
                },
                1.0,
            );
            let plane = p.num(
                "plane_deg",
                if high {
                    rng.uniform(5.0, 60.0)
                } else {
                    rng.uniform(50.0, 85.0)
                },
                1.0,
            );
            let reach = if high {
                rng.uniform(0.72, 0.92)
            } else {
                rng.uniform(0.52, 0.68)
            };
            for &a in &arms {
                let target = mx(sh + dir(elev, plane) * (len * reach), a);
                let pole = if high {
                    mx(v(1.0, -0.6, -0.3), a)
                } else {
                    mx(v(0.4, -1.0, -0.2), a)
                };
                let goal = ArmGoal::chest(target, pole)
                    .fingers(rng.uniform(0.0, 12.0))
                    .wrist(rng.uniform(-25.0, 0.0), 0.0)
                    .pron(rng.uniform(-40.0, 0.0));
                arm_window(u, rng, a, w, goal, rest[a], DRIFT_FREE);
                let phase = if a == s { 0.0 } else { rng.uniform(0.0, 0.3) };
                let amp = rng.uniform(0.7, 1.3);
                u.arms[a].osc.push(if high {
                    Osc {
                        t0: w[1] - 0.1 + phase,
                        t1: w[2] + 0.1,
                        hz,
                        elbow: rng.uniform(0.0, 12.0) * amp,
                        twist: rng.uniform(12.0, 24.0) * amp,
                        wrist: [0.0, rng.uniform(4.0, 14.0) * amp],
                        abd: rng.uniform(0.0, 6.0) * amp,
                    }
                } else {
                    Osc {
                        t0: w[1] - 0.1 + phase,
                        t1: w[2] + 0.1,
                        hz: hz * 1.2,
                        elbow: rng.uniform(0.0, 8.0) * amp,
                        twist: rng.uniform(0.0, 10.0) * amp,
                        wrist: [rng.uniform(15.0, 30.0) * amp, rng.uniform(0.0, 10.0)],
                        abd: 0.0,
                    }
                });
                no_swing(u, a, w);
            }
            let yaw = rng.uniform(-35.0, 35.0);
            pulse(&mut u.neck[1], w, yaw);
            pulse(&mut u.neck[0], w, rng.uniform(-10.0, 2.0));
            if !both && high && ctx != Ctx::Seated {
                pulse(&mut u.spine[1], w, -SIGN[s] * rng.uniform(0.0, 6.0));
            }
        }
        Gesture::Point => {
            let az = p.num("azimuth_deg", rng.uniform(-110.0, 110.0), 1.0);
            let el = p.num("elevation_deg", rng.uniform(-40.0, 35.0), 1.0);
            let s = if az.abs() < 25.0 {
                side(rng)
            } else if az > 0.0 {
                0
            } else {
                1
            };
            p.text("hand", side_name(s));
            let max_twist = if ctx == Ctx::Seated { 20.0 } else { 30.0 };
            let tw = (0.35 * az).clamp(-max_twist, max_twist);
            let local = az - tw;
            // A hand crosses the body only a little.
            let local = if s == 0 {
                local.max(-35.0)
            } else {
                local.min(35.0)
            };
            let (a, e) = (local.to_radians(), el.to_radians());
            let dir_c = v(a.sin() * e.cos(), e.sin(), a.cos() * e.cos());
            let target = mx(sh, s) + dir_c * (len * rng.uniform(0.94, 0.99));
            let goal = ArmGoal::chest(target, mx(v(0.5, -1.0, -0.3), s))
                .fingers(rng.uniform(50.0, 75.0))
                .pron(rng.uniform(20.0, 60.0));
            // Sometimes a second direction follows.
            if chance(rng, 0.35) {
                let a2 = (local + rng.uniform(-40.0, 40.0)).to_radians();
                let e2 = (el + rng.uniform(-20.0, 20.0))
                    .clamp(-45.0, 40.0)
                    .to_radians();
                let dir2 = v(a2.sin() * e2.cos(), e2.sin(), a2.cos() * e2.cos());
                let goal2 =
                    ArmGoal::chest(mx(sh, s) + dir2 * (len * 0.96), mx(v(0.5, -1.0, -0.3), s))
                        .fingers(65.0)
                        .pron(40.0);
                arm_path(u, s, w, &[goal, goal, goal2, goal2], rest[s]);
            } else {
                arm_window(u, rng, s, w, goal, rest[s], DRIFT_FREE);
            }
            no_swing(u, s, w);
            pulse(&mut u.spine[2], w, tw);
            pulse(&mut u.neck[1], w, (az - tw).clamp(-55.0, 55.0) * 0.85);
            pulse(&mut u.neck[0], w, (-el * 0.6).clamp(-25.0, 30.0));
        }
        Gesture::ReachForward | Gesture::ReachUp | Gesture::ReachSide | Gesture::ReachDown => {
            let both = chance(rng, 0.35);
            let s = side(rng);
            p.text("hand", if both { "both" } else { side_name(s) });
            let arms: Vec<usize> = if both { vec![0, 1] } else { vec![s] };
            let (elev, plane, flex, lat, reach) = match g {
                Gesture::ReachForward => (
                    rng.uniform(60.0, 110.0),
                    rng.uniform(55.0, 100.0),
                    rng.uniform(5.0, 30.0),
                    0.0,
                    rng.uniform(0.92, 0.99),
                ),
                Gesture::ReachUp => (
                    rng.uniform(145.0, 168.0),
                    rng.uniform(20.0, 90.0),
                    rng.uniform(-10.0, 0.0),
                    0.0,
                    rng.uniform(0.94, 0.99),
                ),
                Gesture::ReachSide => (
                    rng.uniform(75.0, 120.0),
                    rng.uniform(-10.0, 25.0),
                    rng.uniform(0.0, 8.0),
                    rng.uniform(5.0, 18.0),
                    rng.uniform(0.94, 0.99),
                ),
                _ => (
                    rng.uniform(15.0, 50.0),
                    rng.uniform(60.0, 90.0),
                    if ctx == Ctx::Seated {
                        rng.uniform(15.0, 30.0)
                    } else {
                        rng.uniform(20.0, 40.0)
                    },
                    0.0,
                    rng.uniform(0.9, 0.98),
                ),
            };
            p.num("elevation_deg", elev, 1.0);
            p.num("plane_deg", plane, 1.0);
            p.num("trunk_flexion_deg", flex, 1.0);
            for &a in &arms {
                let (e, pl) = if both {
                    (
                        elev + rng.uniform(-6.0, 6.0),
                        plane + rng.uniform(-8.0, 8.0),
                    )
                } else {
                    (elev, plane)
                };
                let target = mx(sh + dir(e, pl) * (len * reach), a);
                let pole = mx(v(0.8, -1.0, -0.4), a);
                let open = ArmGoal::chest(target, pole).fingers(5.0).wrist(-10.0, 0.0);
                let grasp = ArmGoal::chest(target, pole).fingers(55.0).wrist(5.0, 0.0);
                arm_path(u, a, w, &[open, grasp, grasp], rest[a]);
                no_swing(u, a, w);
            }
            pulse(&mut u.spine[0], w, flex);
            if g == Gesture::ReachSide {
                pulse(&mut u.spine[1], w, SIGN[s] * lat);
                d.shift = Some((w, 0.7 * SIGN[s]));
            }
            if g == Gesture::ReachUp {
                pulse(&mut u.neck[0], w, -rng.uniform(15.0, 35.0));
                if ctx == Ctx::Standing && chance(rng, 0.55) {
                    d.heel = Some((w, p.num("heel_raise_deg", rng.uniform(8.0, 28.0), 1.0)));
                }
            } else {
                pulse(&mut u.neck[0], w, rng.uniform(5.0, 25.0));
            }
            if g == Gesture::ReachDown && ctx == Ctx::Standing {
                d.lower = Some((w, p.num("hip_lowering_m", rng.uniform(0.01, 0.07), 0.005)));
            }
            if !both {
                pulse(&mut u.spine[2], w, SIGN[s] * -rng.uniform(0.0, 12.0));
            }
        }
        Gesture::ArmsCrossed => {
            let top = side(rng);
            p.text("top_arm", side_name(top));
            let y = rng.uniform(-0.10, -0.03) * k;
            let z = rng.uniform(0.19, 0.23) * k;
            let x = rng.uniform(0.09, 0.14) * k;
            for a in 0..2 {
                let (dy, dz) = if a == top {
                    (0.0, 0.06 * k)
                } else {
                    (-0.16 * k, 0.0)
                };
                let target = v(-SIGN[a] * x, y + dy, z + dz);
                let goal = ArmGoal::chest(target, mx(v(0.9, -1.0, -0.2), a))
                    .fingers(rng.uniform(25.0, 55.0))
                    .pron(rng.uniform(0.0, 30.0));
                arm_window(u, rng, a, w, goal, rest[a], DRIFT_CONTACT);
                no_swing(u, a, w);
                still(u, a, w);
            }
            pulse(&mut u.spine[0], w, rng.uniform(-4.0, 3.0));
        }
        Gesture::HandsOnHips => {
            let both = chance(rng, 0.7);
            let s = side(rng);
            p.text("hand", if both { "both" } else { side_name(s) });
            let arms: Vec<usize> = if both { vec![0, 1] } else { vec![s] };
            for &a in &arms {
                let target = v(
                    rig.b.hip_half + rng.uniform(0.115, 0.14) * k,
                    rng.uniform(0.07, 0.12) * k,
                    rng.uniform(-0.03, 0.03) * k,
                );
                let goal = ArmGoal::pelvis(mx(target, a), mx(v(1.0, -0.2, -0.7), a))
                    .wrist(-rng.uniform(20.0, 40.0), -rng.uniform(0.0, 6.0))
                    .pron(rng.uniform(40.0, 70.0))
                    .fingers(rng.uniform(10.0, 30.0));
                arm_window(u, rng, a, w, goal, rest[a], DRIFT_CONTACT);
                no_swing(u, a, w);
                still(u, a, w);
            }
        }
        Gesture::Phone | Gesture::Face => {
            let s = side(rng);
            p.text("hand", side_name(s));
            let goal = if g == Gesture::Phone {
                p.text("spot", "ear");
                let t = v(0.14, rng.uniform(-0.12, -0.09), rng.uniform(0.16, 0.2)) * k;
                ArmGoal::head(mx(t, s), mx(v(0.4, -1.0, 0.4), s))
                    .fingers(rng.uniform(35.0, 55.0))
                    .wrist(rng.uniform(-25.0, -5.0), rng.uniform(0.0, 10.0))
                    .pron(rng.uniform(-20.0, 10.0))
            } else {
                let spot = pick(rng, &["chin", "mouth", "cheek", "forehead", "head"]);
                p.text("spot", spot);
                let t = match spot {
                    "chin" => v(0.04, -0.21, 0.19),
                    "mouth" => v(0.05, -0.17, 0.22),
                    "cheek" => v(0.11, -0.15, 0.19),
                    "forehead" => v(0.06, -0.07, 0.24),
                    _ => v(0.14, -0.02, 0.13),
                } * k;
                ArmGoal::head(mx(t, s), mx(v(0.3, -1.0, 0.2), s))
                    .fingers(rng.uniform(20.0, 60.0))
                    .wrist(rng.uniform(-20.0, 10.0), 0.0)
                    .pron(rng.uniform(-10.0, 30.0))
            };
            arm_window(u, rng, s, w, goal, rest[s], DRIFT_CONTACT);
            no_swing(u, s, w);
            still(u, s, w);
            if g == Gesture::Phone {
                pulse(&mut u.neck[2], w, SIGN[s] * rng.uniform(-2.0, 10.0));
            } else {
                pulse(&mut u.neck[0], w, rng.uniform(0.0, 12.0));
            }
            // The other hand sometimes supports the elbow or talks.
            if g == Gesture::Face && chance(rng, 0.35) {
                let o = 1 - s;
                let target = v(-SIGN[o] * 0.02 * k, -0.2 * k, 0.2 * k);
                let goal = ArmGoal::chest(target, mx(v(0.8, -1.0, -0.2), o)).fingers(40.0);
                arm_window(u, rng, o, w, goal, rest[o], DRIFT_CONTACT);
                no_swing(u, o, w);
                still(u, o, w);
            }
        }
        Gesture::Pockets | Gesture::BehindBack => {
            let both = chance(rng, 0.75);
            let s = side(rng);
            p.text("hand", if both { "both" } else { side_name(s) });
            let arms: Vec<usize> = if both { vec![0, 1] } else { vec![s] };
            let back_pockets = g == Gesture::Pockets && chance(rng, 0.25);
            if g == Gesture::Pockets {
                p.text("pockets", if back_pockets { "back" } else { "front" });
            }
            let (y, z) = (rng.uniform(-0.11, -0.06) * k, rng.uniform(0.02, 0.06) * k);
            for &a in &arms {
                let goal = if g == Gesture::Pockets && !back_pockets {
                    let t = v(rig.b.hip_half + rng.uniform(0.11, 0.125) * k, y, z);
                    ArmGoal::pelvis(mx(t, a), mx(v(0.8, -0.3, -0.8), a))
                        .pron(rng.uniform(40.0, 70.0))
                        .fingers(25.0)
                } else if g == Gesture::Pockets {
                    let t = v(rig.b.hip_half + 0.02 * k, -0.05 * k, -0.15 * k);
                    ArmGoal::pelvis(mx(t, a), mx(v(1.0, -0.4, -0.4), a))
                        .pron(rng.uniform(60.0, 85.0))
                        .fingers(20.0)
                } else {
                    let t = v(
                        rng.uniform(0.06, 0.10) * k,
                        rng.uniform(0.0, 0.06) * k,
                        -rng.uniform(0.17, 0.2) * k,
                    );
                    ArmGoal::pelvis(mx(t, a), mx(v(1.0, -0.3, -0.3), a))
                        .pron(rng.uniform(50.0, 80.0))
                        .fingers(rng.uniform(20.0, 50.0))
                };
                arm_window(u, rng, a, w, goal, rest[a], DRIFT_CONTACT);
                no_swing(u, a, w);
                still(u, a, w);
            }
        }
        Gesture::Carry => {
            let both = chance(rng, 0.7);
            let s = side(rng);
            p.text("hand", if both { "both" } else { side_name(s) });
            if both {
                let width = p.num("object_width_m", rng.uniform(0.28, 0.45), 0.01) * k;
                let y = rng.uniform(-0.32, -0.15) * k;
                let z = rng.uniform(0.26, 0.36) * k;
                for a in 0..2 {
                    let t = v(SIGN[a] * width * 0.5, y, z);
                    let goal = ArmGoal::chest(t, mx(v(1.0, -1.0, -0.2), a))
                        .pron(rng.uniform(-10.0, 20.0))
                        .fingers(45.0);
                    arm_window(u, rng, a, w, goal, rest[a], DRIFT_CONTACT);
                    no_swing(u, a, w);
                    still(u, a, w);
                }
                pulse(&mut u.spine[0], w, -rng.uniform(0.0, 5.0));
            } else {
                let t = v(
                    rng.uniform(0.08, 0.2),
                    rng.uniform(-0.28, -0.12),
                    rng.uniform(0.24, 0.34),
                ) * k;
                let goal = ArmGoal::chest(mx(t, s), mx(v(0.6, -1.0, -0.2), s))
                    .pron(rng.uniform(0.0, 30.0))
                    .fingers(50.0);
                arm_window(u, rng, s, w, goal, rest[s], DRIFT_CONTACT);
                no_swing(u, s, w);
                still(u, s, w);
            }
            pulse(&mut u.neck[0], w, rng.uniform(0.0, 15.0));
        }
        Gesture::Stretch => {
            let kind = pick(rng, &["overhead", "side", "forward", "open", "twist"]);
            p.text("stretch", kind);
            let s = side(rng);
            match kind {
                "overhead" | "side" => {
                    let lat = if kind == "side" {
                        SIGN[1 - s] * rng.uniform(10.0, 22.0)
                    } else {
                        0.0
                    };
                    for a in 0..2 {
                        let up = v(
                            0.06 * k,
                            rig.b.shoulder_up + len * rng.uniform(0.88, 0.94),
                            rng.uniform(0.08, 0.15) * k,
                        );
                        let goal = ArmGoal::chest(mx(up, a), mx(v(1.0, 0.0, 0.3), a))
                            .fingers(rng.uniform(0.0, 30.0))
                            .wrist(-20.0, 0.0);
                        if kind == "side" && a != s {
                            arm_window(u, rng, a, w, ArmGoal::hang(), rest[a], DRIFT_FREE);
                        } else {
                            arm_window(u, rng, a, w, goal, rest[a], DRIFT_FREE);
                        }
                        no_swing(u, a, w);
                    }
                    pulse(&mut u.spine[0], w, -rng.uniform(3.0, 12.0));
                    pulse(&mut u.spine[1], w, lat);
                    pulse(&mut u.neck[0], w, -rng.uniform(5.0, 20.0));
                }
                "forward" => {
                    for a in 0..2 {
                        let t = v(
                            SIGN[a] * 0.03 * k,
                            rig.b.shoulder_up + rng.uniform(-0.1, 0.05) * k,
                            len * rng.uniform(0.9, 0.96) + 0.05 * k,
                        );
                        let goal = ArmGoal::chest(t, mx(v(1.0, -0.5, 0.0), a))
                            .clav(0.0, rng.uniform(10.0, 20.0))
                            .wrist(-30.0, 0.0)
                            .pron(80.0);
                        arm_window(u, rng, a, w, goal, rest[a], DRIFT_FREE);
                        no_swing(u, a, w);
                    }
                    pulse(&mut u.spine[0], w, rng.uniform(8.0, 20.0));
                    pulse(&mut u.neck[0], w, rng.uniform(10.0, 25.0));
                }
                "open" => {
                    for a in 0..2 {
                        let goal = ArmGoal::angles(
                            -rng.uniform(10.0, 30.0),
                            rng.uniform(60.0, 85.0),
                            -rng.uniform(30.0, 60.0),
                            rng.uniform(10.0, 40.0),
                        )
                        .clav(0.0, -rng.uniform(5.0, 15.0));
                        arm_window(u, rng, a, w, goal, rest[a], DRIFT_FREE);
                        no_swing(u, a, w);
                    }
                    pulse(&mut u.spine[0], w, -rng.uniform(5.0, 15.0));
                    pulse(&mut u.neck[0], w, -rng.uniform(5.0, 20.0));
                }
                _ => {
                    let tw = SIGN[s] * rng.uniform(20.0, 38.0);
                    for a in 0..2 {
                        let t = v(SIGN[a] * 0.12 * k, -0.02 * k, 0.3 * k);
                        let goal = ArmGoal::chest(t, mx(v(1.0, -0.3, -0.3), a)).fingers(30.0);
                        arm_window(u, rng, a, w, goal, rest[a], DRIFT_FREE);
                        no_swing(u, a, w);
                    }
                    pulse(&mut u.spine[2], w, tw);
                    pulse(&mut u.neck[1], w, tw * 0.6);
                }
            }
        }
        Gesture::LookAround => {
            let n = rng.below(4) as usize + 2;
            p.int("glances", n as i64);
            let step = (w[3] - w[0]) / n as f64;
            let max_yaw = if ctx == Ctx::Seated { 50.0 } else { 70.0 };
            for i in 0..n {
                let yaw = rng.uniform(-max_yaw, max_yaw);
                let pitch = rng.uniform(-20.0, 25.0);
                let twist = 0.6 * (yaw.abs() - 25.0).max(0.0) * yaw.signum();
                let m = rng.uniform(0.35, 0.8).min(0.45 * step);
                let a = w[0] + i as f64 * step;
                // Each glance fades into the next: its fall is the next one's rise.
                let win = [a, a + m, a + step, a + step + m];
                let win = if i + 1 == n {
                    [a, a + m, w[3] - 0.6, w[3]]
                } else {
                    win
                };
                u.neck[1].pulse(win, yaw - twist);
                u.neck[0].pulse(win, pitch);
                u.spine[2].pulse([win[0], win[1] + 0.2 * m, win[2], win[3]], twist);
            }
        }
        Gesture::Talk => {
            let both = chance(rng, 0.5);
            let s = side(rng);
            p.text("hand", if both { "both" } else { side_name(s) });
            let arms: Vec<usize> = if both { vec![0, 1] } else { vec![s] };
            let strokes = rng.below(4) as usize + 2;
            for &a in &arms {
                let mut goals = Vec::new();
                for _ in 0..strokes {
                    let low = if ctx == Ctx::Seated { -0.22 } else { -0.36 };
                    let t = v(
                        rng.uniform(0.06, 0.3),
                        rng.uniform(low, -0.05),
                        rng.uniform(0.24, 0.42),
                    ) * k;
                    goals.push(
                        ArmGoal::chest(mx(t, a), mx(v(0.7, -1.0, -0.2), a))
                            .pron(rng.uniform(-60.0, 30.0))
                            .wrist(rng.uniform(-30.0, 15.0), 0.0)
                            .fingers(rng.uniform(5.0, 40.0)),
                    );
                }
                arm_path(u, a, w, &goals, rest[a]);
                no_swing(u, a, w);
            }
            pulse(&mut u.neck[1], w, rng.uniform(-25.0, 25.0));
            pulse(&mut u.spine[2], w, rng.uniform(-8.0, 8.0));
        }
    }
    d.arms = (0..2)
        .filter(|&a| u.arms[a].keyed_after(w[0] - 1e-9))
        .collect();
    d
}
