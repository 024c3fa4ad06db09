//! Layered classes: upper-body gestures over walking and over sitting.

use dihgen_types::rng::Rng;

use super::super::library::{ClassDef, Motion, Params};
use super::super::rig::Rig;
use super::super::steps::{plan_walk, Steps, WalkGait};
use super::gesture::{self, Ctx, Gesture};
use super::locomotion::{stepping_motion, walk_plan, walker_style, walker_upper};
use super::sitting::{seated_motion, seated_upper, Seated};
use super::{chance, pick};

/// The layered classes.
pub(crate) fn classes() -> Vec<ClassDef> {
    let c = |name, count, make| ClassDef {
        name,
        family: "layered",
        count,
        make,
    };
    vec![
        c("walk_gesture", 28, walk_gesture),
        c("seated_gesture", 12, seated_gesture),
    ]
}

const WALKING: [Gesture; 8] = [
    Gesture::Wave,
    Gesture::Point,
    Gesture::Phone,
    Gesture::Carry,
    Gesture::LookAround,
    Gesture::Pockets,
    Gesture::Talk,
    Gesture::Face,
];

const SEATED: [Gesture; 9] = [
    Gesture::Wave,
    Gesture::Point,
    Gesture::Phone,
    Gesture::ReachForward,
    Gesture::ReachSide,
    Gesture::Stretch,
    Gesture::LookAround,
    Gesture::Face,
    Gesture::ArmsCrossed,
];

/// Walking (0.6–1.4 m/s, straight or curved) with a gesture of the upper body.
fn walk_gesture(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let speed = p.num("speed_mps", rng.uniform(0.6, 1.4), 0.01);
    let curved = chance(rng, 0.35);
    let mut plan = walk_plan(rig, rng, p, speed, curved);
    let duration = p.num("duration_s", rng.uniform(3.5, 5.5), 0.1);
    let g = WalkGait::new(speed, rig.b.height);
    plan.t_first = -1.2 - rng.uniform(0.0, 2.0 * g.period);
    plan.steps = ((duration - plan.t_first) / g.period).ceil() as usize + 2;
    let (feet, _) = plan_walk(rig, &plan);
    let style = walker_style(rng, p, speed);
    let steps = Steps::new(rig, feet, style, -2.0, duration + 0.5);
    let mut upper = walker_upper(rig, rng, p);
    let rest = [upper_rest(&upper, 0), upper_rest(&upper, 1)];
    let gst = pick(rng, &WALKING);
    let t0 = rng.uniform(0.0, 0.6);
    let t1 = duration - rng.uniform(0.0, 0.6);
    gesture::add(&mut upper, rig, rng, p, gst, t0, t1, Ctx::Walking, rest);
    stepping_motion(duration, steps, upper)
}

/// The first goal of an arm track (its rest posture).
fn upper_rest(u: &super::super::upper::Upper, a: usize) -> super::super::upper::ArmGoal {
    u.arms[a].first()
}

/// Sitting with a gesture of the upper body.
fn seated_gesture(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let duration = p.num("duration_s", rng.uniform(3.5, 6.0), 0.1);
    let mut s = Seated::draw(rig, rng, p);
    let (mut u, rest) = seated_upper(rig, rng, p, &mut s);
    let gst = pick(rng, &SEATED);
    let t0 = rng.uniform(0.2, 0.8);
    let t1 = duration - rng.uniform(0.2, 0.8);
    gesture::add(&mut u, rig, rng, p, gst, t0, t1, Ctx::Seated, rest);
    seated_motion(rig, duration, s, u)
}
