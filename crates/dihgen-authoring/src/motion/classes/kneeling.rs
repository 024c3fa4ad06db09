//! Kneeling classes: going down on one knee (the other foot planted in front), on both knees
//! (upright or sitting back toward the heels), staying there doing something and, for one
//! knee, getting back up.
//!
//! The kneeling pose is built from the floor up: the back foot rests on the ball with the toes
//! extended, the shank runs forward from it to where the tibial tuberosity touches the floor
//! (see `plausibility::knee_point`), the thigh rises from the knee. The hips come down to that
//! pose from standing, so the leg's inverse kinematics lands the knee on the floor.

use glam::DVec3;

use dihgen_types::rng::Rng;

use super::super::curves::{bump, ease5, hermite, ramp, Curve};
use super::super::library::{ClassDef, Frame, Motion, Params};
use super::super::rig::{contact, Base, FootPose, LegGoal, Rig};
use super::super::skeleton::{rxd, ryd, v, SIGN};
use super::super::upper::{Additive, ArmGoal, ArmTrack, Upper};
use super::gesture::{self, pulse, Ctx, Gesture};
use super::{chance, draw, mx, pick, side, side_name};

/// The kneeling classes.
pub(crate) fn classes() -> Vec<ClassDef> {
    let c = |name, count, make| ClassDef {
        name,
        family: "kneeling",
        count,
        make,
    };
    vec![c("kneel_one", 6, kneel_one), c("kneel_both", 8, kneel_both)]
}

/// A kneeling leg: foot on the ball behind, knee on the floor, thigh rising at `lean`°
/// forward of vertical. Returns the foot pose, the knee position and the hip position.
fn kneeling_leg(
    rig: &Rig,
    print: DVec3,
    heading: f64,
    toe_out: f64,
    pitch: f64,
    lean: f64,
) -> (FootPose, DVec3, DVec3) {
    let b = &rig.b;
    let k = b.scale();
    let fwd = ryd(heading) * DVec3::Z;
    let foot = rig.foot_on_floor(print, heading + toe_out, -pitch);
    // Shank from the ankle forward and down until the tuberosity touches the floor.
    let knee_at = |alpha: f64| -> (DVec3, f64) {
        let a = alpha.to_radians();
        let dir = fwd * a.cos() - DVec3::Y * a.sin();
        let knee = foot.ankle + dir * b.shank;
        let down = (-DVec3::Y - dir * (-DVec3::Y).dot(dir)).normalize();
        let point = knee - dir * 0.06 * k + down * 0.045 * k;
        (knee, point.y)
    };
    let (mut lo, mut hi) = (-20.0, 70.0);
    for _ in 0..50 {
        let mid = 0.5 * (lo + hi);
        if knee_at(mid).1 > 0.0 {
            lo = mid;
        } else {
            hi = mid;
        }
    }
    let (knee, _) = knee_at(0.5 * (lo + hi));
    let l = lean.to_radians();
    let hip = knee + (DVec3::Y * l.cos() + fwd * l.sin()) * b.thigh;
    (foot, knee, hip)
}

/// Phases of going down on one knee and up again: step back [s0, s1], down [d0, d1], hold,
/// up [u0, u1], step forward [f0, f1].
#[derive(Clone, Copy)]
struct Phases {
    s: [f64; 2],
    d: [f64; 2],
    u: [f64; 2],
    f: [f64; 2],
}

/// The kneel clip: `both` brings the front knee down too (and stays down).
fn kneel(rig: &Rig, rng: &mut Rng, p: &mut Params, both: bool) -> Motion {
    let b = rig.b;
    let k = b.scale();
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let back = side(rng);
    let front = 1 - back;
    p.text("kneeling_leg", side_name(back));
    let fwd = ryd(heading) * DVec3::Z;
    let lat = ryd(heading) * DVec3::X;
    let hw = b.hip_half;
    let pitch = p.num("toe_pitch_deg", rng.uniform(69.0, 71.0), 0.5);
    let lean = p.num("thigh_lean_deg", rng.uniform(0.0, 14.0), 0.5);
    let toe_out = SIGN[back] * draw(rng, 0.0, 10.0, 0.5);
    let back_print = lat * (SIGN[back] * hw);
    let (_, bknee, bhip) = kneeling_leg(rig, back_print, heading, toe_out, pitch, lean);
    let tilt = rng.uniform(18.0, 28.0);
    let pelvis_k = ryd(heading) * rxd(tilt);
    let hc_k = bhip - rig.hip_rel(pelvis_k, back);
    let front_hip = hc_k + rig.hip_rel(pelvis_k, front);
    let front_print = v(front_hip.x, 0.0, front_hip.z)
        + fwd * (b.thigh * rng.uniform(0.5, 0.65))
        + lat * (SIGN[front] * 0.02 * k);
    let start_back = front_print + lat * (SIGN[back] * 2.0 * hw) - lat * (SIGN[front] * 0.02 * k);
    // Timeline.
    // The hips go down while the back foot steps back, and come up while it steps forward.
    let s0 = rng.uniform(0.3, 0.7);
    let s1 = s0 + rng.uniform(0.6, 0.9);
    let d0 = s0;
    let d1 = s1 + p.num("down_s", rng.uniform(0.5, 1.0), 0.05);
    let hold = p.num("hold_s", rng.uniform(1.0, 2.2), 0.1);
    let (u, f, both_t, end);
    if both {
        let b0 = d1 + rng.uniform(0.2, 0.6);
        let b1 = b0 + rng.uniform(0.9, 1.4);
        both_t = Some([b0, b1]);
        u = [1e6, 1e6];
        f = [1e6, 1e6];
        end = b1 + hold;
    } else {
        both_t = None;
        let u0 = d1 + hold;
        let u1 = u0 + rng.uniform(1.1, 1.6);
        let f0 = u0 + 0.45 * (u1 - u0);
        let f1 = u1;
        u = [u0, u1];
        f = [f0, f1];
        end = f1 + rng.uniform(0.3, 0.8);
    }
    let ph = Phases {
        s: [s0, s1],
        d: [d0, d1],
        u,
        f,
    };
    let duration = p.num("duration_s", end, 0.1);
    // Double kneeling: the front leg mirrors the back one; the hips may sit back.
    let front_kneel_print = back_print + lat * (SIGN[front] * 2.0 * hw);
    let sit_back = if both {
        p.num("sit_back_deg", rng.uniform(0.0, 25.0), 0.5)
    } else {
        0.0
    };
    let fk_leg = kneeling_leg(rig, front_kneel_print, heading, -toe_out, pitch, lean);
    // Upper body.
    let noise = rng.uniform(0.5, 1.0);
    let mut upper = Upper::new(rng, noise);
    upper.spine[0] = Curve::constant(rng.uniform(0.0, 10.0));
    upper.wander(rng, 12.0, [8.0, 6.0, 15.0, 10.0, 25.0]);
    let rest = [0, 1].map(|_| ArmGoal::gravity(0.03 * k, 0.07 * k, rng.uniform(10.0, 25.0)));
    for a in 0..2 {
        upper.arms[a] = ArmTrack::new(rest[a]);
    }
    let (h0, h1) = if let Some(bt) = both_t {
        (bt[1], bt[1] + hold)
    } else {
        (d1, d1 + hold)
    };
    let activity = pick(rng, &["look", "knee", "floor", "talk", "point"]);
    p.text("activity", activity);
    match activity {
        "look" => {
            gesture::add(
                &mut upper,
                rig,
                rng,
                p,
                Gesture::LookAround,
                h0,
                h1,
                Ctx::Seated,
                rest,
            );
        }
        "talk" => {
            gesture::add(
                &mut upper,
                rig,
                rng,
                p,
                Gesture::Talk,
                h0,
                h1,
                Ctx::Seated,
                rest,
            );
        }
        "point" => {
            gesture::add(
                &mut upper,
                rig,
                rng,
                p,
                Gesture::Point,
                h0,
                h1,
                Ctx::Seated,
                rest,
            );
        }
        _ => {
            for a in 0..2 {
                let g = if activity == "knee" && !both {
                    ArmGoal::pelvis(
                        mx(v(b.hip_half + 0.04 * k, 0.10 * k, 0.36 * k), a),
                        mx(v(1.0, -0.4, -0.3), a),
                    )
                    .pron(70.0)
                } else {
                    // Hands down on the floor in front of the knees.
                    let at = bknee * DVec3::new(1.0, 0.0, 1.0)
                        + fwd * rng.uniform(0.3, 0.5) * k
                        + lat * (SIGN[a] * rng.uniform(0.12, 0.25) * k)
                        + DVec3::Y * 0.06 * k;
                    ArmGoal::world(at, -fwd + lat * (0.5 * SIGN[a]))
                        .wrist(-60.0, 0.0)
                        .fingers(10.0)
                };
                let m = 0.6;
                let mut tr = ArmTrack::new(rest[a]);
                tr.to(h0, rest[a])
                    .to(h0 + m, g)
                    .to(h1 - m, g)
                    .to(h1, rest[a]);
                upper.arms[a] = tr;
            }
            if activity == "floor" {
                pulse(
                    &mut upper.spine[0],
                    [h0, h0 + 0.6, h1 - 0.6, h1],
                    rng.uniform(35.0, 55.0),
                );
                pulse(&mut upper.neck[0], [h0, h0 + 0.6, h1 - 0.6, h1], 20.0);
            }
        }
    }
    let stand_h = b.hip_height();
    let stand_hc = move |t: f64| -> DVec3 {
        // Over the front foot while the back foot steps, between the feet otherwise.
        let w = bump(((t - ph.s[0] + 0.2) / (ph.s[1] - ph.s[0] + 0.4)).clamp(0.0, 1.0)).max(bump(
            ((t - ph.f[0] + 0.2) / (ph.f[1] - ph.f[0] + 0.4)).clamp(0.0, 1.0),
        ));
        let mid = (front_print + start_back) * 0.5;
        let over_front = front_print + fwd * 0.03 * k;
        let stand = mid.lerp(over_front, 0.7 * w);
        v(stand.x, stand_h, stand.z)
    };
    let back_plant = back_print;
    let front_goal = fk_leg;
    Motion {
        duration,
        seat: None,
        frame: Box::new(move |rig: &Rig, t: f64| {
            // Kneel amount of the back leg and of the front leg.
            let kb = ramp(t, ph.d[0], ph.d[1]) * (1.0 - ramp(t, ph.u[0], ph.u[1]));
            let kf = both_t.map_or(0.0, |bt| ramp(t, bt[0], bt[1]));
            let sb = both_t.map_or(0.0, |bt| ramp(t, bt[1], bt[1] + 1.0) * sit_back);
            let mut contacts = 0u8;
            // Back foot: steps back, then rolls onto the toes as the knee goes down.
            let stepping_back = t > ph.s[0] && t < ph.s[1];
            let stepping_fwd = t > ph.f[0] && t < ph.f[1];
            let back_foot = if t <= ph.s[0] || t >= ph.f[1] {
                contacts |= contact::HEEL[back] | contact::BALL[back];
                rig.foot_on_floor(start_back, heading + toe_out, 0.0)
            } else if stepping_back || stepping_fwd {
                let (from, to, x) = if stepping_back {
                    (start_back, back_plant, (t - ph.s[0]) / (ph.s[1] - ph.s[0]))
                } else {
                    (back_plant, start_back, (t - ph.f[0]) / (ph.f[1] - ph.f[0]))
                };
                let (pa, pb) = if stepping_back {
                    (0.0, 18.0)
                } else {
                    (18.0, 0.0)
                };
                let a = rig.foot_on_floor(from, heading + toe_out, -pa);
                let c = rig.foot_on_floor(to, heading + toe_out, -pb);
                let ankle = hermite(a.ankle, DVec3::ZERO, c.ankle, DVec3::ZERO, ease5(x))
                    + DVec3::Y * (0.05 * k * bump(x));
                let pitch = pa + (pb - pa) * ease5(x);
                FootPose {
                    ankle,
                    foot: ryd(heading + toe_out) * rxd(pitch),
                    toe: rxd(-pitch),
                }
            } else {
                contacts |= contact::BALL[back];
                let roll = ramp(t, ph.s[1], ph.d[1]) * (1.0 - ramp(t, ph.u[0], ph.f[0]));
                let pitch = 18.0 + (pitch - 18.0) * roll;
                rig.foot_on_floor(back_plant, heading + toe_out, -pitch)
            };
            // Front foot: planted flat until it comes back to kneel too.
            let front_flat = rig.foot_on_floor(front_print, heading - toe_out, 0.0);
            let front_foot = if kf <= 0.0 {
                contacts |= contact::HEEL[front] | contact::BALL[front];
                front_flat
            } else if kf >= 1.0 {
                contacts |= contact::BALL[front];
                front_goal.0
            } else {
                let ankle = hermite(
                    front_flat.ankle,
                    DVec3::ZERO,
                    front_goal.0.ankle,
                    DVec3::ZERO,
                    kf,
                ) + DVec3::Y * (0.18 * k * bump(kf));
                FootPose {
                    ankle,
                    foot: front_flat.foot.slerp(front_goal.0.foot, kf),
                    toe: front_flat.toe.slerp(front_goal.0.toe, kf),
                }
            };
            // Hips: standing, half kneeling, kneeling (sitting back rotates both thighs back
            // about the knees).
            let half_hc = hc_k;
            let sb_r = sb.to_radians();
            let thigh_dir = DVec3::Y * (lean.to_radians() - sb_r).cos()
                + fwd * (lean.to_radians() - sb_r).sin();
            let tilt_now = tilt - 0.5 * sb;
            let pelvis = ryd(heading) * rxd(tilt_now);
            let full_hc = {
                let hb = bknee + thigh_dir * b.thigh;
                let hf = front_goal.1 + thigh_dir * b.thigh;
                (hb + hf) * 0.5
            };
            let hc = stand_hc(t).lerp(half_hc, kb).lerp(
                full_hc,
                ease5(kf.max(if sb > 0.0 { 1.0 } else { 0.0 })) * kf.ceil(),
            );
            if kb >= 0.999 {
                contacts |= contact::KNEE[back];
            }
            if kf >= 0.999 {
                contacts |= contact::KNEE[front];
            }
            let mut legs = [LegGoal::free(back_foot, None); 2];
            legs[back] = LegGoal {
                foot: back_foot,
                pole: (kb > 0.0).then(|| fwd - DVec3::Y * 0.3),
                support: !stepping_back && !stepping_fwd && kb < 0.999,
                carry: 0.0,
            };
            legs[front] = LegGoal {
                foot: front_foot,
                pole: (kf > 0.0).then(|| fwd - DVec3::Y * 0.3),
                support: kf <= 0.0,
                carry: 0.0,
            };
            let _ = bhip;
            let base = Base {
                pelvis,
                hc,
                legs,
                knee_min: 3.0,
                dorsi_max: 40.0,
                contacts,
                balance: None,
                add: Additive {
                    spine: [10.0 * kb * (1.0 - kf) + 0.4 * sb, 0.0, 0.0],
                    ..Additive::default()
                },
            };
            let mut base = base;
            let add = base.add;
            let pose = rig.solve(&mut base, &|r, q| upper.apply(r, q, t, &add));
            Frame {
                pose,
                contacts: base.contacts,
            }
        }),
    }
}

fn kneel_one(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    kneel(rig, rng, p, false)
}

fn kneel_both(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let _ = chance;
    kneel(rig, rng, p, true)
}
