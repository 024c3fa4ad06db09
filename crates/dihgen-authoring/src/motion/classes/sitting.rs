//! Sitting classes on a seat 0.35–0.55 m high: sitting upright or leaning forward or back with
//! idle movements, legs crossed, talking gestures, sitting down and standing up.
//!
//! The pelvis rests on the seat at the ischial tuberosities (see `plausibility::seat_point`),
//! which stay where they are while the pelvis tilts and rolls; the feet stay planted in front.

use glam::DVec3;

use dihgen_types::rng::Rng;

use super::super::curves::{ease5, ramp, Curve};
use super::super::library::{ClassDef, Frame, Motion, Params};
use super::super::rig::{contact, two_bone, Base, FootPose, LegGoal, Rig};
use super::super::skeleton::{rxd, ryd, rzd, v, SIGN};
use super::super::upper::{Additive, ArmGoal, ArmTrack, Upper};
use super::gesture::{self, pulse, Ctx, Gesture};
use super::{chance, draw, mx, pick, side, side_name};

/// The sitting classes.
pub(crate) fn classes() -> Vec<ClassDef> {
    let c = |name, count, make| ClassDef {
        name,
        family: "sitting",
        count,
        make,
    };
    vec![
        c("sit", 6, sit),
        c("sit_cross_legs", 3, sit_cross_legs),
        c("sit_gesture", 10, sit_gesture),
        c("sit_down", 8, sit_down),
        c("stand_up", 8, stand_up),
    ]
}

/// Offset of the seat contact point from the hip centre in the pelvis frame, 1.75 m body.
const SEAT_OFFSET: [f64; 3] = [0.0, -0.095, -0.05];

/// Sitting on a seat: where the pelvis rests, how it tilts, where the feet are.
#[derive(Debug, Clone)]
pub(crate) struct Seated {
    pub seat_h: f64,
    pub heading: f64,
    /// The seat contact point (under the ischial tuberosities), world.
    pub rest: DVec3,
    /// Pelvis tilt (anterior +), rotation and list, degrees.
    pub tilt: Curve,
    pub turn: Curve,
    pub list: Curve,
    pub prints: [DVec3; 2],
    pub yaw: [f64; 2],
    pub heel: [Curve; 2],
    /// Crossed leg and how far it is crossed (0 … 1).
    pub cross: Option<(usize, Curve)>,
}

impl Seated {
    /// A seat of height `h`, facing `heading`, feet `reach` m in front of the seat point,
    /// `width` apart.
    pub fn new(rig: &Rig, h: f64, heading: f64, reach: f64, width: f64, toe_out: f64) -> Seated {
        let hd = ryd(heading);
        let rest = v(0.0, h, 0.0);
        let _ = rig;
        let prints = [
            rest + hd * v(0.5 * width, -h, reach),
            rest + hd * v(-0.5 * width, -h, reach),
        ];
        Seated {
            seat_h: h,
            heading,
            rest,
            tilt: Curve::constant(-12.0),
            turn: Curve::constant(0.0),
            list: Curve::constant(0.0),
            prints,
            yaw: [heading + toe_out, heading - toe_out],
            heel: [Curve::constant(0.0), Curve::constant(0.0)],
            cross: None,
        }
    }

    /// Draws a seat and a sitting posture: seat 0.35–0.55 m, feet 0.30–0.60 m ahead
    /// (scaled), pelvis tilted back 5–22°.
    pub fn draw(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Seated {
        let k = rig.b.scale();
        let h = p.num("seat_height_m", rng.uniform(0.35, 0.55), 0.01);
        let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
        // Lower legs reach the floor: on a high seat the feet go further forward.
        // The feet stay within reach (hip to ankle at most 0.9 of the leg) and in front of the
        // knees' plumb line (knees flexed 70–110°).
        let b = &rig.b;
        let hip_y = h + 0.095 * k - b.ankle_h;
        let far = ((0.9 * b.leg()).powi(2) - hip_y * hip_y).max(0.0).sqrt() + 0.05 * k;
        let near = (b.thigh * 0.75 + 0.05 * k).min(far - 0.05 * k);
        let reach = p.num("feet_forward_m", rng.uniform(near, far), 0.01);
        let width = draw(rng, 0.14, 0.24, 0.01) * k;
        let mut s = Seated::new(rig, h, heading, reach, width, draw(rng, 0.0, 10.0, 1.0));
        s.tilt = Curve::constant(-p.num("pelvis_back_deg", rng.uniform(5.0, 22.0), 0.5));
        s
    }

    /// The seat contact point, the pelvis orientation and the hip centre at `t`.
    fn pelvis(&self, rig: &Rig, t: f64) -> (glam::DQuat, DVec3) {
        let pelvis =
            ryd(self.heading + self.turn.at(t)) * rxd(self.tilt.at(t)) * rzd(self.list.at(t));
        let k = rig.b.scale();
        let off = pelvis * v(SEAT_OFFSET[0], SEAT_OFFSET[1], SEAT_OFFSET[2]) * k;
        (pelvis, self.rest - off)
    }

    /// Seat surface centre: 8 cm in front of the seat point (a 0.42 m deep seat).
    pub fn seat_centre(&self) -> DVec3 {
        self.rest + ryd(self.heading) * v(0.0, 0.0, 0.08)
    }

    pub fn base(&self, rig: &Rig, t: f64) -> Base {
        let (pelvis, hc) = self.pelvis(rig, t);
        let mut contacts = contact::SEAT;
        let mut legs = [0, 1].map(|s| {
            let heel = self.heel[s].at(t).max(0.0);
            contacts |= if heel > 0.3 {
                contact::BALL[s]
            } else {
                contact::BALL[s] | contact::HEEL[s]
            };
            LegGoal::free(rig.foot_on_floor(self.prints[s], self.yaw[s], -heel), None)
        });
        if let Some((c, amount)) = &self.cross {
            let x = amount.at(t).clamp(0.0, 1.0);
            if x > 0.0 {
                let c = *c;
                let o = 1 - c;
                let b = &rig.b;
                let k = b.scale();
                let hip_o = hc + rig.hip_rel(pelvis, o);
                let fo = &legs[o].foot;
                let (u, _, _) = two_bone(hip_o, fo.ankle, b.thigh, b.shank, fo.foot * DVec3::Z);
                let knee_o = hip_o + u * b.thigh;
                let hip_c = hc + rig.hip_rel(pelvis, c);
                let fwd = ryd(self.heading) * DVec3::Z;
                let lat_c = ryd(self.heading) * DVec3::X * SIGN[c];
                let fc = &legs[c].foot;
                let (u0, b0, f0) = two_bone(hip_c, fc.ankle, b.thigh, b.shank, fc.foot * DVec3::Z);
                let shank0 = u0 * f0.to_radians().cos() + b0 * f0.to_radians().sin();
                let over = knee_o + DVec3::Y * 0.33 * k + lat_c * 0.03 * k + fwd * 0.06 * k;
                let thigh1 = (over - hip_c).normalize();
                let shank1 = (-DVec3::Y * 0.65 + fwd * 0.6 - lat_c * 0.25).normalize();
                let lift = (std::f64::consts::PI * x).sin() * 0.45;
                let thigh = (u0.lerp(thigh1, ease5(x)) + DVec3::Y * lift).normalize();
                let shank = shank0.lerp(shank1, ease5(x)).normalize();
                let knee = hip_c + thigh * b.thigh;
                let ankle = knee + shank * b.shank;
                // The raised foot hangs from the shank, plantar flexed 20°.
                let y_axis = -shank;
                let z_axis = (fwd - y_axis * fwd.dot(y_axis)).normalize();
                let frame = glam::DQuat::from_mat3(&glam::DMat3::from_cols(
                    y_axis.cross(z_axis),
                    y_axis,
                    z_axis,
                ));
                let foot = ryd(self.yaw[c]).slerp(frame * rxd(8.0), ease5(x));
                legs[c] = LegGoal::free(
                    FootPose {
                        ankle,
                        foot,
                        toe: glam::DQuat::IDENTITY,
                    },
                    Some(knee - (hip_c + ankle) * 0.5),
                );
                if x > 0.02 {
                    contacts &= !(contact::HEEL[c] | contact::BALL[c]);
                }
            }
        }
        Base {
            pelvis,
            hc,
            legs,
            knee_min: 0.0,
            dorsi_max: 90.0,
            contacts,
            balance: None,
            add: Additive::default(),
        }
    }
}

/// Resting arms of a seated person: hands on the thighs, in the lap, arms crossed or hanging.
pub(crate) fn seated_rest(rig: &Rig, rng: &mut Rng, p: &mut Params) -> [ArmGoal; 2] {
    let k = rig.b.scale();
    let kind = pick(rng, &["thighs", "thighs", "lap", "hang"]);
    p.text("rest", kind);
    match kind {
        "thighs" => [0, 1].map(|a| {
            let t = v(
                rig.b.hip_half + rng.uniform(-0.01, 0.02) * k,
                rng.uniform(0.15, 0.18) * k,
                rng.uniform(0.18, 0.3) * k,
            );
            ArmGoal::pelvis(mx(t, a), mx(v(1.0, -0.6, -0.4), a))
                .pron(rng.uniform(50.0, 80.0))
                .wrist(rng.uniform(-10.0, 10.0), 0.0)
                .fingers(20.0)
        }),
        "lap" => {
            let y = rng.uniform(0.17, 0.2) * k;
            let z = rng.uniform(0.18, 0.24) * k;
            [0, 1].map(|a| {
                ArmGoal::pelvis(mx(v(0.075 * k, y, z), a), mx(v(1.0, -0.8, -0.3), a))
                    .pron(rng.uniform(40.0, 70.0))
                    .fingers(35.0)
            })
        }
        _ => [0, 1].map(|_| ArmGoal::gravity(0.02 * k, 0.06 * k, rng.uniform(10.0, 25.0))),
    }
}

/// Upper body of a seated person: trunk posture by the lean (upright, forward, back).
pub(crate) fn seated_upper(
    rig: &Rig,
    rng: &mut Rng,
    p: &mut Params,
    seated: &mut Seated,
) -> (Upper, [ArmGoal; 2]) {
    let lean = pick(rng, &["upright", "upright", "forward", "back"]);
    p.text("lean", lean);
    let noise = rng.uniform(0.5, 1.1);
    let mut u = Upper::new(rng, noise);
    let (tilt, flex) = match lean {
        "forward" => (rng.uniform(-5.0, 8.0), rng.uniform(18.0, 32.0)),
        "back" => (rng.uniform(-28.0, -18.0), rng.uniform(-4.0, 6.0)),
        _ => (rng.uniform(-20.0, -6.0), rng.uniform(4.0, 16.0)),
    };
    seated.tilt = Curve::constant(tilt);
    u.spine[0] = Curve::constant(flex);
    u.neck[0] = Curve::constant(rng.uniform(0.0, 12.0) - 0.3 * (tilt + flex).min(0.0));
    let rest = seated_rest(rig, rng, p);
    for a in 0..2 {
        u.arms[a] = ArmTrack::new(rest[a]);
    }
    let amp = rng.uniform(0.5, 1.3);
    u.wander(rng, 10.0, [10.0 * amp, 6.0 * amp, 10.0 * amp, 10.0, 15.0]);
    (u, rest)
}

/// Idle movements while seated: pelvis shifts, glances, heel raises.
fn fidget(rng: &mut Rng, s: &mut Seated, u: &mut Upper, duration: f64) {
    let n = (duration / 2.5).ceil() as usize;
    for _ in 0..n {
        let at = rng.uniform(0.0, (duration - 1.5).max(0.1));
        let w = [at, at + 0.6, at + rng.uniform(0.9, 1.6), at + 2.0];
        match rng.below(4) {
            0 => pulse(&mut s.list, w, rng.uniform(-4.0, 4.0)),
            1 => pulse(&mut u.neck[1], w, rng.uniform(-40.0, 40.0)),
            2 => {
                let f = side(rng);
                pulse(&mut s.heel[f], w, rng.uniform(5.0, 25.0));
            }
            _ => pulse(&mut s.turn, w, rng.uniform(-6.0, 6.0)),
        }
    }
}

/// A seated clip.
pub(crate) fn seated_motion(rig: &Rig, duration: f64, seated: Seated, upper: Upper) -> Motion {
    let seat = (seated.seat_h, seated.seat_centre());
    let _ = rig;
    Motion {
        duration,
        seat: Some(seat),
        frame: Box::new(move |rig: &Rig, t: f64| {
            let mut base = seated.base(rig, t);
            let add = base.add;
            let pose = rig.solve(&mut base, &|r, p| upper.apply(r, p, t, &add));
            Frame {
                pose,
                contacts: base.contacts,
            }
        }),
    }
}

/// Sitting still with idle movements.
fn sit(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let duration = p.num("duration_s", rng.uniform(3.0, 5.0), 0.1);
    let mut s = Seated::draw(rig, rng, p);
    let (mut u, rest) = seated_upper(rig, rng, p, &mut s);
    fidget(rng, &mut s, &mut u, duration);
    if chance(rng, 0.4) {
        let at = rng.uniform(0.3, (duration - 3.0).max(0.4));
        let g = pick(
            rng,
            &[Gesture::Face, Gesture::ArmsCrossed, Gesture::LookAround],
        );
        gesture::add(&mut u, rig, rng, p, g, at, at + 2.8, Ctx::Seated, rest);
    }
    seated_motion(rig, duration, s, u)
}

/// Sitting with one leg crossed over the other, crossing or uncrossing during the clip.
fn sit_cross_legs(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let duration = p.num("duration_s", rng.uniform(4.0, 7.0), 0.1);
    let mut s = Seated::draw(rig, rng, p);
    let c = side(rng);
    p.text("crossed_leg", side_name(c));
    let mut amount = Curve::default();
    match rng.below(3) {
        0 => {
            let a = rng.uniform(0.3, 1.5);
            amount.key(a, 0.0).key(a + rng.uniform(1.0, 1.6), 1.0);
            p.text("action", "cross");
        }
        1 => {
            let a = rng.uniform(1.0, duration - 2.0);
            amount
                .key(0.0, 1.0)
                .key(a, 1.0)
                .key(a + rng.uniform(1.0, 1.6), 0.0);
            p.text("action", "uncross");
        }
        _ => {
            amount.key(0.0, 1.0);
            p.text("action", "hold");
        }
    }
    s.cross = Some((c, amount));
    let (mut u, _) = seated_upper(rig, rng, p, &mut s);
    fidget(rng, &mut s, &mut u, duration);
    seated_motion(rig, duration, s, u)
}

/// Sitting and talking with hand gestures.
fn sit_gesture(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let duration = p.num("duration_s", rng.uniform(4.0, 7.0), 0.1);
    let mut s = Seated::draw(rig, rng, p);
    if chance(rng, 0.3) {
        let c = side(rng);
        s.cross = Some((c, Curve::constant(1.0)));
    }
    let (mut u, rest) = seated_upper(rig, rng, p, &mut s);
    let mut t = rng.uniform(0.2, 0.8);
    while t + 1.8 < duration {
        let len = rng.uniform(1.6, 3.0).min(duration - t - 0.1);
        gesture::add(
            &mut u,
            rig,
            rng,
            p,
            Gesture::Talk,
            t,
            t + len,
            Ctx::Seated,
            rest,
        );
        t += len + rng.uniform(0.2, 0.8);
    }
    seated_motion(rig, duration, s, u)
}

/// Sitting down from standing in front of the seat (`down` true) or standing up from it:
/// the trunk leans forward, the hips move back over the feet and down onto the seat.
fn transfer(rig: &Rig, rng: &mut Rng, p: &mut Params, down: bool) -> Motion {
    let k = rig.b.scale();
    let mut s = Seated::draw(rig, rng, p);
    let (mut u, rest) = seated_upper(rig, rng, p, &mut s);
    let hold0 = rng.uniform(0.4, 1.0);
    let move_t = p.num("transfer_s", rng.uniform(1.4, 2.4), 0.05);
    let hold1 = rng.uniform(0.6, 1.4);
    let duration = p.num("duration_s", hold0 + move_t + hold1, 0.1);
    // x: 0 standing, 1 seated.
    let (t0, t1) = (hold0, hold0 + move_t);
    let x = move |t: f64| {
        let r = ramp(t, t0, t1);
        if down {
            r
        } else {
            1.0 - r
        }
    };
    let heading = s.heading;
    let fwd = ryd(heading) * DVec3::Z;
    // Feet come back under the knees for the transfer.
    let mid = (s.prints[0] + s.prints[1]) * 0.5;
    let back = (mid - s.rest).dot(fwd) - (0.2 + rng.uniform(0.0, 0.12)) * k;
    for f in &mut s.prints {
        *f -= fwd * back.max(0.0);
    }
    let lean_max = p.num("lean_deg", rng.uniform(28.0, 45.0), 1.0);
    let seated_tilt = s.tilt.at(0.0);
    let seated_flex = u.spine[0].at(0.0);
    let stand_hc = (s.prints[0] + s.prints[1]) * 0.5 + fwd * (0.05 * k);
    let seat = (s.seat_h, s.seat_centre());
    let arms_on_thighs = chance(rng, 0.4);
    if arms_on_thighs {
        p.text("push_off", "thighs");
    }
    let stand_arms = [0, 1].map(|_| ArmGoal::gravity(0.03 * k, 0.07 * k, 15.0));
    for a in 0..2 {
        let seated_goal = rest[a];
        let mut tr = ArmTrack::new(if down { stand_arms[a] } else { seated_goal });
        tr.to(t0, if down { stand_arms[a] } else { seated_goal });
        let mid_goal = if arms_on_thighs {
            ArmGoal::pelvis(
                mx(v(rig.b.hip_half, 0.1 * k, 0.3 * k), a),
                mx(v(1.0, -0.3, -0.5), a),
            )
            .pron(70.0)
        } else {
            ArmGoal::gravity(0.12 * k, 0.08 * k, 25.0)
        };
        tr.to(0.5 * (t0 + t1), mid_goal);
        tr.to(t1, if down { seated_goal } else { stand_arms[a] });
        u.arms[a] = tr;
    }
    let flex0 = u.spine[0].clone();
    let _ = flex0;
    u.spine[0] = Curve::constant(0.0);
    let stand_flex = rng.uniform(0.0, 5.0);
    let seated_for = s.clone();
    let _ = rest;
    Motion {
        duration,
        seat: Some(seat),
        frame: Box::new(move |rig: &Rig, t: f64| {
            let xt = x(t);
            let seated = seated_for.base(rig, t);
            // Trunk lean peaks at seat-off, in the middle of the transfer.
            let lean = lean_max * (std::f64::consts::PI * xt).sin().powi(2);
            let tilt = seated_tilt * xt + 6.0 * (1.0 - xt) + 0.6 * lean;
            let pelvis = ryd(heading) * rxd(tilt);
            let sp = (pelvis * v(SEAT_OFFSET[0], SEAT_OFFSET[1], SEAT_OFFSET[2])) * rig.b.scale();
            let seated_hc = seated_for.rest - sp;
            // Hips go back first, down later.
            let hx = ease5((xt * 1.3).min(1.0));
            let hy = ease5(((xt - 0.15) / 0.85).max(0.0));
            let stand_y = rig.b.hip_height();
            let hc = v(
                stand_hc.x + (seated_hc.x - stand_hc.x) * hx,
                stand_y + (seated_hc.y - stand_y) * hy,
                stand_hc.z + (seated_hc.z - stand_hc.z) * hx,
            );
            let mut contacts = seated.contacts & contact::FEET;
            if xt >= 0.999 {
                contacts |= contact::SEAT;
            }
            let legs = [0, 1].map(|i| LegGoal {
                support: xt < 0.6,
                ..seated.legs[i]
            });
            let base = Base {
                pelvis,
                hc,
                legs,
                knee_min: 3.0,
                dorsi_max: 36.0,
                contacts,
                balance: None,
                add: Additive {
                    spine: [
                        stand_flex * (1.0 - xt) + seated_flex * xt + 0.4 * lean,
                        0.0,
                        0.0,
                    ],
                    ..Additive::default()
                },
            };
            let mut base = base;
            let add = base.add;
            let pose = rig.solve(&mut base, &|r, p| u.apply(r, p, t, &add));
            Frame {
                pose,
                contacts: base.contacts,
            }
        }),
    }
}

fn sit_down(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    transfer(rig, rng, p, true)
}

fn stand_up(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    transfer(rig, rng, p, false)
}
