//! Standing classes: idle sway and gestures performed on both feet (waving, pointing,
//! reaching, arms crossed, hands on hips, phone, hand to face, pockets, hands behind the back,
//! carrying, stretching, looking around, talking), with weight shifts, glances and the centre
//! of mass kept over the feet.

use glam::DVec3;

use dihgen_types::rng::Rng;

use super::super::library::{ClassDef, Frame, Motion, Params};
use super::super::rig::{hang_abduction, Rig};
use super::super::skeleton::v;
use super::super::upper::{ArmGoal, Upper};
use super::gesture::{self, pulse, Ctx, Demands, Gesture};
use super::{chance, draw, mx, pick, weight_shifts, Stance};

/// The standing classes.
pub(crate) fn classes() -> Vec<ClassDef> {
    let c = |name, count, make| ClassDef {
        name,
        family: "standing",
        count,
        make,
    };
    vec![
        c("idle", 8, idle),
        c("wave", 14, |r, g, p| one(r, g, p, Gesture::Wave)),
        c("point", 12, |r, g, p| one(r, g, p, Gesture::Point)),
        c("reach_forward", 10, |r, g, p| {
            one(r, g, p, Gesture::ReachForward)
        }),
        c("reach_up", 16, |r, g, p| one(r, g, p, Gesture::ReachUp)),
        c("reach_side", 14, |r, g, p| one(r, g, p, Gesture::ReachSide)),
        c("reach_down", 14, |r, g, p| one(r, g, p, Gesture::ReachDown)),
        c("arms_crossed", 10, |r, g, p| {
            one(r, g, p, Gesture::ArmsCrossed)
        }),
        c("hands_on_hips", 6, |r, g, p| {
            one(r, g, p, Gesture::HandsOnHips)
        }),
        c("phone", 12, |r, g, p| one(r, g, p, Gesture::Phone)),
        c("hand_to_face", 10, |r, g, p| one(r, g, p, Gesture::Face)),
        c("pockets", 5, |r, g, p| one(r, g, p, Gesture::Pockets)),
        c("behind_back", 8, |r, g, p| {
            one(r, g, p, Gesture::BehindBack)
        }),
        c("carry", 10, |r, g, p| one(r, g, p, Gesture::Carry)),
        c("stretch", 16, |r, g, p| one(r, g, p, Gesture::Stretch)),
        c("look_around", 6, |r, g, p| {
            one(r, g, p, Gesture::LookAround)
        }),
        c("talk", 10, |r, g, p| one(r, g, p, Gesture::Talk)),
    ]
}

/// A resting arm posture for standing: hanging (a little forward or behind, elbow, humeral
/// rotation and shoulder elevation varied), hands clasped in front or holding a wrist.
pub(crate) fn rest_arms(rig: &Rig, rng: &mut Rng, p: &mut Params) -> [ArmGoal; 2] {
    let kind = pick(rng, &["hang", "hang", "hang", "clasped"]);
    p.text("rest", kind);
    let k = rig.b.scale();
    match kind {
        "clasped" => {
            let y = rng.uniform(-0.14, -0.06) * k;
            let z = rng.uniform(0.18, 0.22) * k;
            [0, 1].map(|a| {
                ArmGoal::pelvis(mx(v(0.05 * k, y, z), a), mx(v(1.0, -0.8, -0.3), a))
                    .pron(rng.uniform(40.0, 70.0))
                    .fingers(40.0)
            })
        }
        _ => [0, 1].map(|_| {
            ArmGoal::angles(
                rng.uniform(-15.0, 10.0),
                hang_abduction(&rig.b, rng.uniform(1.0, 8.0)),
                rng.uniform(0.0, 25.0),
                rng.uniform(8.0, 45.0),
            )
            .fingers(rng.uniform(8.0, 30.0))
            .clav(rng.uniform(0.0, 10.0), rng.uniform(-4.0, 6.0))
        }),
    }
}

/// Applies a gesture's demands to the stance.
pub(crate) fn apply_demands(stance: &mut Stance, d: &Demands) {
    if let Some((w, deg)) = d.heel {
        for s in 0..2 {
            pulse(&mut stance.heel[s], w, deg);
        }
    }
    if let Some((w, x)) = d.shift {
        pulse(&mut stance.shift, w, x);
    }
    if let Some((w, m)) = d.lower {
        pulse(&mut stance.lower, w, m);
        pulse(&mut stance.tilt, w, 10.0 + 100.0 * m);
        stance.is_static = true;
    }
}

/// A standing clip: the stance and upper body sampled per frame.
pub(crate) fn standing_motion(duration: f64, stance: Stance, upper: Upper) -> Motion {
    Motion {
        duration,
        seat: None,
        frame: Box::new(move |rig: &Rig, t: f64| {
            let mut base = stance.base(rig, t);
            let add = base.add;
            let pose = rig.solve(&mut base, &|r, p| upper.apply(r, p, t, &add));
            Frame {
                pose,
                contacts: base.contacts,
            }
        }),
    }
}

/// Stance, upper body and rest arms of a standing clip of `duration` s: weight shifts, a
/// stance lean and knee bend, postural noise.
pub(crate) fn setup(
    rig: &Rig,
    rng: &mut Rng,
    p: &mut Params,
    duration: f64,
) -> (Stance, Upper, [ArmGoal; 2]) {
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let mut stance = Stance::natural(rng, rig.b.scale(), DVec3::ZERO, heading);
    let depth = p.num("weight_shift", rng.uniform(0.2, 0.9), 0.05);
    let every = rng.uniform(1.5, 3.5);
    stance.shift = weight_shifts(rng, duration, every, depth);
    let bend = draw(rng, 0.0, 0.025, 0.001);
    stance.lower = super::super::curves::Curve::constant(bend);
    stance.tilt = super::super::curves::Curve::constant(draw(rng, 2.0, 10.0, 0.5));
    stance.com_fwd = super::super::curves::Curve::constant(draw(rng, 0.02, 0.06, 0.005));
    let noise = rng.uniform(0.6, 1.4);
    let mut upper = Upper::new(rng, noise);
    let lean = p.num("lean_deg", rng.uniform(-4.0, 6.0), 0.5);
    upper.spine[0] = super::super::curves::Curve::constant(lean);
    upper.neck[0] = super::super::curves::Curve::constant(rng.uniform(-2.0, 8.0));
    let rest = rest_arms(rig, rng, p);
    for a in 0..2 {
        upper.arms[a] = super::super::upper::ArmTrack::new(rest[a]);
    }
    let amp = rng.uniform(0.5, 1.5);
    upper.wander(
        rng,
        duration,
        [10.0 * amp, 6.0 * amp, 10.0 * amp, 10.0, 12.0],
    );
    let mut t = 0.0;
    while t < duration {
        t += rng.uniform(0.8, 1.8);
        let base = stance.lower.keyed(0.0);
        stance.lower.key(
            t,
            (base + rng.uniform(-0.01, 0.05)).max(0.0) * rig.b.scale(),
        );
        stance.turn.key(t, rng.uniform(-10.0, 10.0));
    }
    (stance, upper, rest)
}

/// A standing clip of one gesture, performed once or twice.
fn one(rig: &Rig, rng: &mut Rng, p: &mut Params, g: Gesture) -> Motion {
    let reps = if chance(rng, 0.3) { 2 } else { 1 };
    let active = match g {
        Gesture::LookAround => rng.uniform(2.5, 4.0),
        Gesture::ArmsCrossed
        | Gesture::HandsOnHips
        | Gesture::Phone
        | Gesture::Pockets
        | Gesture::BehindBack => rng.uniform(1.8, 2.8),
        _ => rng.uniform(1.4, 2.6),
    };
    let lead = rng.uniform(0.1, 0.4);
    let duration = p.num(
        "duration_s",
        lead + reps as f64 * (active + 0.2) + rng.uniform(0.1, 0.3),
        0.1,
    );
    let (mut stance, mut upper, rest) = setup(rig, rng, p, duration);
    let mut t = lead;
    for _ in 0..reps {
        let d = gesture::add(
            &mut upper,
            rig,
            rng,
            p,
            g,
            t,
            t + active,
            Ctx::Standing,
            rest,
        );
        apply_demands(&mut stance, &d);
        // A free arm gestures along now and then.
        if d.arms.len() == 1 && chance(rng, 0.5) {
            let free = 1 - d.arms[0];
            gesture::strokes(&mut upper, rig, rng, free, d.window, rest[free]);
        }
        t += active + 0.2;
    }
    if g != Gesture::LookAround && chance(rng, 0.5) {
        let yaw = rng.uniform(-30.0, 30.0);
        let at = rng.uniform(0.0, duration * 0.6);
        pulse(&mut upper.neck[1], [at, at + 0.6, at + 1.4, at + 2.0], yaw);
    }
    standing_motion(duration, stance, upper)
}

/// Standing idle: weight shifts, glances, small arm movements, now and then a hand to the face.
fn idle(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let duration = p.num("duration_s", rng.uniform(3.0, 5.0), 0.1);
    let (stance, mut upper, rest) = setup(rig, rng, p, duration);
    let glances = rng.below(3) as usize + 1;
    for _ in 0..glances {
        let at = rng.uniform(0.0, duration - 1.5);
        let yaw = rng.uniform(-45.0, 45.0);
        pulse(
            &mut upper.neck[1],
            [at, at + 0.5, at + rng.uniform(0.8, 1.5), at + 2.0],
            yaw,
        );
    }
    if chance(rng, 0.4) {
        let at = rng.uniform(0.5, (duration - 3.0).max(0.6));
        let g = pick(
            rng,
            &[Gesture::Face, Gesture::Pockets, Gesture::ArmsCrossed],
        );
        gesture::add(
            &mut upper,
            rig,
            rng,
            p,
            g,
            at,
            at + 2.5,
            Ctx::Standing,
            rest,
        );
    }
    standing_motion(duration, stance, upper)
}
