//! Exercise classes: standing freely in narrow, wide and staggered stances with deep weight
//! shifts and knee bends; lunges forward, backward and sideways; knee lifts, leg raises to the
//! front, side and back, kicks, marching and jogging on the spot. Each has a free upper body
//! ([`free_upper`]): arm carriages drawn independently of what the legs do.

use glam::{DQuat, DVec3};

use dihgen_types::rng::Rng;

use super::super::curves::{plateau, ramp, Curve};
use super::super::library::{ClassDef, Frame, Motion, Params};
use super::super::rig::{contact, Base, FootPose, LegGoal, Rig};
use super::super::skeleton::{rxd, ryd, rzd, v, SIGN};
use super::super::upper::Upper;
use super::free::{free_upper, Carriage, FreeStyle};
use super::standing::standing_motion;
use super::{chance, draw, pick, side, side_name, weight_shifts, Stance};

/// The exercise classes.
pub(crate) fn classes() -> Vec<ClassDef> {
    let c = |name, count, make| ClassDef {
        name,
        family: "exercise",
        count,
        make,
    };
    vec![
        c("free_stance", 34, free_stance),
        c("lunge", 30, lunge),
        c("leg_lift", 36, leg_lift),
        c("jog_in_place", 46, jog_in_place),
    ]
}

/// Standing in a narrow, wide (up to 1 m) or staggered stance, shifting the weight deeply
/// between the feet and bending the knees, the arms moving freely.
fn free_stance(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let duration = p.num("duration_s", rng.uniform(2.8, 4.2), 0.1);
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let (width, stagger) = match rng.below(4) {
        0 => (rng.uniform(0.05, 0.3), rng.uniform(-0.1, 0.1)),
        1 | 2 => (rng.uniform(0.35, 1.0), rng.uniform(-0.35, 0.35)),
        _ => (
            rng.uniform(0.12, 0.4),
            rng.uniform(0.2, 0.6) * if chance(rng, 0.5) { 1.0 } else { -1.0 },
        ),
    };
    let width = p.num("stance_width_m", width, 0.005);
    let stagger = p.num("stagger_m", stagger, 0.005);
    let toe_out = draw(rng, 0.0, 30.0, 0.5);
    let mut stance = Stance::new(rng, DVec3::ZERO, heading, width * k, toe_out, stagger * k);
    let depth = p.num("weight_shift", rng.uniform(0.4, 1.0), 0.05);
    let every = rng.uniform(0.8, 2.0);
    stance.shift = weight_shifts(rng, duration, every, depth);
    let deep = 0.03 + 0.22 * width;
    let mut lower = Curve::constant(draw(rng, 0.0, 0.03, 0.001));
    let mut t = 0.0;
    while t < duration {
        t += rng.uniform(0.7, 1.6);
        lower.key(t, rng.uniform(0.0, deep));
    }
    stance.lower = lower;
    stance.tilt = Curve::constant(draw(rng, 2.0, 12.0, 0.5));
    stance.com_fwd = Curve::constant(draw(rng, 0.02, 0.06, 0.005));
    let upper = free_upper(rig, rng, p, duration, FreeStyle::new());
    standing_motion(duration, stance, upper)
}

/// Lunges on the spot: from a long staggered stance the hips sink and rise again (the back
/// heel up), or from a wide stance the weight goes over one bent knee, the other leg
/// straight; one to three times, the arms moving freely or held.
fn lunge(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let sideways = chance(rng, 0.45);
    p.text("kind", if sideways { "side" } else { "split" });
    let lead = side(rng);
    p.text("lead_leg", side_name(lead));
    let reps = rng.below(3) as usize + 1;
    p.int("reps", reps as i64);
    let (mut stance, stagger) = if sideways {
        let width = p.num("stance_width_m", rng.uniform(0.6, 0.8), 0.005);
        let toe_out = draw(rng, 5.0, 30.0, 0.5);
        let st = Stance::new(rng, DVec3::ZERO, heading, width * k, toe_out, 0.0);
        (st, 0.0)
    } else {
        let width = rng.uniform(0.12, 0.32);
        let stagger = p.num("stagger_m", rng.uniform(0.45, 0.95), 0.005);
        let toe_out = draw(rng, 0.0, 15.0, 0.5);
        let st = Stance::new(
            rng,
            DVec3::ZERO,
            heading,
            width * k,
            toe_out,
            stagger * SIGN[lead] * k,
        );
        (st, stagger)
    };
    stance.tilt = Curve::constant(draw(rng, 0.0, 4.0, 0.5));
    stance.com_fwd = Curve::constant(if sideways { 0.03 } else { 0.0 });
    stance.dorsi_max = 34.0;
    stance.shift = Curve::constant(0.0);
    if !sideways {
        // Knees bent between the lunges, the more the longer the stance (the back thigh
        // within the hip's range).
        let long = (stagger - 0.45).max(0.0);
        stance.lower = Curve::constant(rng.uniform(0.04, 0.1) + 0.35 * long);
        stance.shift = Curve::constant(-SIGN[lead] * rng.uniform(0.05, 0.25));
        // The back heel is up through the lunges, more so at the bottom.
        stance.heel[1 - lead] = Curve::constant(rng.uniform(6.0, 14.0));
    }
    let mut t = rng.uniform(0.2, 0.6);
    let mut to = lead;
    for _ in 0..reps {
        let down = rng.uniform(0.45, 1.0);
        let hold = rng.uniform(0.0, 0.8);
        let up = rng.uniform(0.4, 0.9);
        let w = [t, t + down, t + down + hold, t + down + hold + up];
        if sideways {
            // Over the bent knee of one side.
            let shift = SIGN[to] * rng.uniform(0.5, 0.85);
            stance.shift.pulse(w, shift);
            stance.lower.pulse(w, rng.uniform(0.08, 0.3));
            if chance(rng, 0.5) {
                to = 1 - to;
            }
        } else {
            stance.shift.pulse(w, SIGN[lead] * rng.uniform(-0.2, 0.3));
            stance.lower.pulse(w, rng.uniform(0.1, 0.24));
            stance.heel[1 - lead].pulse(w, rng.uniform(0.0, 10.0));
        }
        stance.tilt.pulse(w, rng.uniform(-8.0, 0.0));
        t = w[3] + rng.uniform(0.1, 0.6);
    }
    let duration = p.num("duration_s", t + rng.uniform(0.1, 0.4), 0.1);
    let mut style = FreeStyle::new();
    style.trunk = [8.0, 10.0, 16.0];
    style.flexion = (-4.0, 14.0);
    let upper = free_upper(rig, rng, p, duration, style);
    standing_motion(duration, stance, upper)
}

/// How a raised leg is lifted.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum LiftKind {
    /// Thigh up, knee bent.
    Knee,
    /// Straight leg raised forward.
    Front,
    /// Leg raised out to the side.
    Side,
    /// Leg extended behind.
    Back,
    /// A fast forward kick, the knee straightening on the way up.
    Kick,
}

/// One raise of a leg: its free leg, time window (rise over [w0, w1], held, down over
/// [w2, w3]) and peak hip flexion, abduction, knee flexion (at the start and at the peak) and
/// ankle plantar flexion, degrees.
#[derive(Debug, Clone, Copy)]
struct Raise {
    leg: usize,
    w: [f64; 4],
    flex: f64,
    abd: f64,
    knee: [f64; 2],
    plantar: f64,
}

impl Raise {
    fn draw(rng: &mut Rng, kind: LiftKind, leg: usize, w: [f64; 4]) -> Raise {
        let (flex, abd, knee) = match kind {
            LiftKind::Knee => (
                rng.uniform(45.0, 108.0),
                rng.uniform(0.0, 15.0),
                [rng.uniform(60.0, 120.0); 2],
            ),
            LiftKind::Front => (
                rng.uniform(20.0, 70.0),
                rng.uniform(0.0, 10.0),
                [rng.uniform(0.0, 20.0); 2],
            ),
            LiftKind::Side => (
                rng.uniform(-5.0, 25.0),
                rng.uniform(18.0, 40.0),
                [rng.uniform(0.0, 30.0); 2],
            ),
            LiftKind::Back => (
                -rng.uniform(8.0, 24.0),
                rng.uniform(0.0, 12.0),
                [rng.uniform(0.0, 70.0); 2],
            ),
            LiftKind::Kick => (
                rng.uniform(40.0, 85.0),
                rng.uniform(0.0, 12.0),
                [rng.uniform(60.0, 100.0), rng.uniform(0.0, 20.0)],
            ),
        };
        Raise {
            leg,
            w,
            flex,
            abd,
            knee,
            plantar: rng.uniform(0.0, 35.0),
        }
    }

    /// How far the leg is raised at `t` (0: on the floor, 1: at its peak).
    fn weight(&self, t: f64) -> f64 {
        let w = self.w;
        plateau(t, w[0], w[1], w[2], w[3])
    }

    /// Knee flexion at `t`.
    fn knee_at(&self, t: f64) -> f64 {
        let up = ramp(t, self.w[0], self.w[1]) * (1.0 - ramp(t, self.w[2], self.w[3]));
        self.knee[0] + (self.knee[1] - self.knee[0]) * up
    }
}

/// The foot of the leg of raise `r` at its peak hip flexion and abduction and knee flexion
/// `knee` (degrees), from the hips at `hc` with orientation `pelvis`, and the knee's pole.
fn raised_foot(rig: &Rig, pelvis: DQuat, hc: DVec3, r: &Raise, knee: f64) -> (FootPose, DVec3) {
    let b = &rig.b;
    let o = r.leg;
    let hip = hc + rig.hip_rel(pelvis, o);
    let thigh = pelvis * rzd(SIGN[o] * r.abd) * rxd(-r.flex);
    let shank = thigh * rxd(knee);
    let knee_pos = hip + thigh * v(0.0, -b.thigh, 0.0);
    let ankle = knee_pos + shank * v(0.0, -b.shank, 0.0);
    let foot = FootPose {
        ankle,
        foot: (shank * rxd(r.plantar)).normalize(),
        toe: DQuat::IDENTITY,
    };
    (foot, thigh * DVec3::Z)
}

/// Standing on one leg with the other raised, a number of times: knee lifts, leg raises to
/// the front, side and back, kicks, or marching on the spot (alternate knee lifts). The weight
/// moves over the standing foot before each raise and the centre of mass is kept over it.
fn leg_lift(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let march = chance(rng, 0.25);
    let kind = if march {
        LiftKind::Knee
    } else {
        pick(
            rng,
            &[
                LiftKind::Knee,
                LiftKind::Knee,
                LiftKind::Front,
                LiftKind::Side,
                LiftKind::Side,
                LiftKind::Back,
                LiftKind::Kick,
            ],
        )
    };
    p.text(
        "kind",
        match (march, kind) {
            (true, _) => "march",
            (_, LiftKind::Knee) => "knee",
            (_, LiftKind::Front) => "front",
            (_, LiftKind::Side) => "side",
            (_, LiftKind::Back) => "back",
            (_, LiftKind::Kick) => "kick",
        },
    );
    let width = rng.uniform(0.06, 0.26);
    let toe_out = draw(rng, 0.0, 15.0, 0.5);
    let mut stance = Stance::new(rng, DVec3::ZERO, heading, width * k, toe_out, 0.0);
    stance.tilt = Curve::constant(draw(rng, 0.0, 8.0, 0.5));
    stance.lower = Curve::constant(draw(rng, 0.0, 0.03, 0.001));
    let n = if march {
        rng.below(5) as usize + 4
    } else {
        rng.below(3) as usize + 1
    };
    p.int("raises", n as i64);
    let alternate = march || chance(rng, 0.4);
    let mut leg = side(rng);
    let mut t = rng.uniform(0.3, 0.6);
    let mut raises = Vec::new();
    // Weight over the standing foot: 1 over the left foot … −1 over the right.
    let mut over = Curve::constant(0.0);
    for i in 0..n {
        let (shift, rise, hold, fall) = if march {
            (
                rng.uniform(0.2, 0.3),
                rng.uniform(0.22, 0.35),
                rng.uniform(0.0, 0.1),
                rng.uniform(0.22, 0.35),
            )
        } else if kind == LiftKind::Kick {
            (
                rng.uniform(0.3, 0.5),
                rng.uniform(0.15, 0.25),
                rng.uniform(0.0, 0.1),
                rng.uniform(0.25, 0.4),
            )
        } else {
            (
                rng.uniform(0.3, 0.6),
                rng.uniform(0.3, 0.7),
                rng.uniform(0.0, 0.6),
                rng.uniform(0.3, 0.7),
            )
        };
        let stand = SIGN[1 - leg];
        let w = [t + shift, t + shift + rise, t + shift + rise + hold];
        let w = [w[0], w[1], w[2], w[2] + fall];
        over.key(t, over.keyed(t)).key(w[0], stand);
        let next_same = !alternate || i + 1 == n;
        if next_same || !march {
            over.key(w[3], stand).key(w[3] + shift, 0.0);
        }
        raises.push(Raise::draw(rng, kind, leg, w));
        t = w[3]
            + if march {
                0.0
            } else {
                shift + rng.uniform(0.1, 0.5)
            };
        if alternate {
            leg = 1 - leg;
        }
    }
    let duration = p.num("duration_s", t + rng.uniform(0.2, 0.5), 0.1);
    let mut style = FreeStyle::new();
    style.trunk = [6.0, 8.0, 14.0];
    style.flexion = (-4.0, 12.0);
    let upper = free_upper(rig, rng, p, duration, style);
    lifted_motion(
        duration,
        Lifted {
            stance,
            over,
            raises,
        },
        upper,
    )
}

/// A stance from which legs are raised.
struct Lifted {
    stance: Stance,
    /// Centre of mass over the standing foot (1: the left, −1: the right, 0: as the stance).
    over: Curve,
    raises: Vec<Raise>,
}

impl Lifted {
    fn base(&self, rig: &Rig, t: f64) -> Base {
        let st = &self.stance;
        let mut base = st.base(rig, t);
        let o = self.over.at(t).clamp(-1.0, 1.0);
        if o != 0.0 {
            let s = if o > 0.0 { 0 } else { 1 };
            let fwd = ryd(st.yaw[s]) * DVec3::Z;
            let centre = st.prints[s] + fwd * (0.5 * (rig.b.mtp_fwd - rig.b.heel_back));
            let target = base.balance.unwrap_or(centre);
            base.balance = Some(target.lerp(centre, o.abs()));
        }
        for r in &self.raises {
            let w = r.weight(t);
            if w <= 0.0 {
                continue;
            }
            let l = r.leg;
            let floor = base.legs[l].foot;
            let (up, pole) = raised_foot(rig, base.pelvis, base.hc, r, r.knee_at(t));
            let b = &rig.b;
            let k = b.scale();
            let mut foot = FootPose {
                ankle: floor.ankle.lerp(up.ankle, w) + DVec3::Y * (0.03 * k * w),
                foot: floor.foot.slerp(up.foot, w * w).normalize(),
                toe: floor.toe.slerp(up.toe, w),
            };
            // The heel and toes clear the floor (a little more than the hips may sink).
            let heel = foot.ankle + foot.foot * v(0.0, -b.ankle_h, -b.heel_back);
            let mtp = foot.ankle + foot.foot * v(0.0, b.mtp_h - b.ankle_h, b.mtp_fwd);
            let tip = mtp + foot.foot * v(0.0, 0.0, b.toe);
            let low = heel.y.min(mtp.y).min(tip.y);
            foot.ankle.y += (0.02 * k * w.sqrt() - low).max(0.0);
            // The knee turns from along the planted foot to the front of the raised thigh.
            let along = floor.foot * DVec3::Z;
            let pole = (along * (1.0 - w) + (pole + along * 0.5) * w).normalize_or_zero();
            base.legs[l] = LegGoal {
                foot,
                pole: Some(pole),
                support: false,
                carry: w,
            };
            base.contacts &= !(contact::HEEL[l] | contact::BALL[l]);
        }
        base
    }
}

/// Jogging on the spot: the feet lift in turn (knees forward or heels kicked back), quickly,
/// with the hips bobbing, the weight on the balls of the feet and the arms held or moving
/// freely.
fn jog_in_place(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let width = rng.uniform(0.09, 0.24);
    let toe_out = draw(rng, 0.0, 15.0, 0.5);
    let mut stance = Stance::new(rng, DVec3::ZERO, heading, width * k, toe_out, 0.0);
    stance.is_static = false;
    stance.tilt = Curve::constant(draw(rng, 2.0, 10.0, 0.5));
    let n = rng.below(6) as usize + 6;
    p.int("steps", n as i64);
    let step = p.num("step_s", rng.uniform(0.26, 0.45), 0.01);
    let high = p.num("knee_lift", rng.uniform(0.0, 1.0), 0.05);
    let bob = rng.uniform(0.01, 0.05);
    let sink = draw(rng, 0.0, 0.04, 0.001);
    stance.lower = Curve::constant(sink);
    let heel = rng.uniform(0.0, 15.0);
    let mut leg = side(rng);
    let mut t = rng.uniform(0.3, 0.6);
    let mut raises = Vec::new();
    for _ in 0..n {
        let rise = step * rng.uniform(0.35, 0.45);
        let hold = step * rng.uniform(0.0, 0.1);
        let fall = step * rng.uniform(0.35, 0.45);
        let w = [t, t + rise, t + rise + hold, t + rise + hold + fall];
        let mut r = Raise::draw(rng, LiftKind::Knee, leg, w);
        r.flex = 10.0 + high * rng.uniform(30.0, 70.0);
        r.knee = [rng.uniform(35.0, 110.0); 2];
        stance
            .lower
            .pulse([w[2], w[3], w[3], w[3] + 0.5 * step], bob);
        stance.heel[1 - leg].pulse(w, heel);
        raises.push(r);
        t = w[3] + step * rng.uniform(0.0, 0.15);
        leg = 1 - leg;
    }
    let duration = p.num("duration_s", t + rng.uniform(0.2, 0.5), 0.1);
    let mut style = FreeStyle::new();
    style.carriages = &HELD;
    style.moves = (0.3, 0.8);
    style.holds = (0.5, 2.5);
    style.symmetric = 0.2;
    style.trunk = [6.0, 8.0, 10.0];
    let upper = free_upper(rig, rng, p, duration, style);
    lifted_motion(
        duration,
        Lifted {
            stance,
            over: Curve::constant(0.0),
            raises,
        },
        upper,
    )
}

/// Arm carriages held while jogging or hopping on the spot: mostly low, bent or behind.
const HELD: [(Carriage, f64); 8] = [
    (Carriage::Relaxed, 0.22),
    (Carriage::LowBent, 0.22),
    (Carriage::Back, 0.14),
    (Carriage::Down, 0.1),
    (Carriage::Forward, 0.1),
    (Carriage::UpBent, 0.08),
    (Carriage::Side, 0.07),
    (Carriage::Hips, 0.07),
];

/// A clip of legs raised from a stance, with an upper body.
fn lifted_motion(duration: f64, lifted: Lifted, upper: Upper) -> Motion {
    Motion {
        duration,
        seat: None,
        frame: Box::new(move |rig: &Rig, t: f64| {
            let mut base = lifted.base(rig, t);
            let add = base.add;
            let pose = rig.solve(&mut base, &|r, p| upper.apply(r, p, t, &add));
            Frame {
                pose,
                contacts: base.contacts,
            }
        }),
    }
}
