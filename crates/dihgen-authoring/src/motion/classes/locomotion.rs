//! Locomotion classes: walking at 0.5–1.8 m/s straight and on curves, starting and stopping,
//! side and back steps, turning on the spot, jumping and hopping.

use glam::DVec3;

use dihgen_types::rng::Rng;

use super::super::curves::{ease, hermite, Curve};
use super::super::library::{ClassDef, Frame, Motion, Params};
use super::super::rig::{contact, hang_abduction, Base, FootPose, LegGoal, Rig};
use super::super::skeleton::{rxd, ryd, v, SIGN};
use super::super::steps::{
    plan_side_steps, plan_turn, plan_walk, GaitStyle, Path, Plant, Steps, WalkGait, WalkPlan,
    FOREVER,
};
use super::super::upper::{Additive, ArmGoal, ArmTrack, Upper};
use super::free::{free_upper, FreeStyle};
use super::{chance, draw, side, side_name};

/// The locomotion classes.
pub(crate) fn classes() -> Vec<ClassDef> {
    let c = |name, count, make| ClassDef {
        name,
        family: "locomotion",
        count,
        make,
    };
    vec![
        c("walk", 18, walk),
        c("walk_start_stop", 6, walk_start_stop),
        c("back_step", 4, back_step),
        c("side_step", 3, side_step),
        c("turn", 3, turn),
        c("step", 7, step),
        c("jump", 18, |r, g, p| jump(r, g, p, false)),
        c("hop", 6, |r, g, p| hop(r, g, p, false)),
        c("jump_free", 22, |r, g, p| jump(r, g, p, true)),
        c("hop_free", 20, |r, g, p| hop(r, g, p, true)),
    ]
}

/// Upper body of a walker: relaxed arms (elbows flexed 10–45°), a small forward lean and a
/// head looking ahead or slightly down.
pub(crate) fn walker_upper(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Upper {
    let mut u = Upper::new(rng, 0.5);
    let elbow = p.num("elbow_deg", rng.uniform(10.0, 45.0), 1.0);
    for a in 0..2 {
        u.arms[a] = ArmTrack::new(
            ArmGoal::angles(
                rng.uniform(-10.0, 6.0),
                hang_abduction(&rig.b, rng.uniform(2.0, 9.0)),
                rng.uniform(0.0, 25.0),
                elbow + rng.uniform(-5.0, 5.0),
            )
            .fingers(rng.uniform(10.0, 35.0))
            .clav(rng.uniform(0.0, 8.0), rng.uniform(-4.0, 6.0)),
        );
    }
    u.spine[0] = Curve::constant(rng.uniform(-2.0, 4.0));
    u.neck[0] = Curve::constant(rng.uniform(-2.0, 12.0));
    u.wander(rng, 12.0, [4.0, 3.0, 8.0, 8.0, 20.0]);
    u
}

/// A gait style drawn around the one for `speed`.
pub(crate) fn walker_style(rng: &mut Rng, p: &mut Params, speed: f64) -> GaitStyle {
    let mut g = GaitStyle::walk(speed);
    g.arm_gain *= p.num("arm_swing", rng.uniform(0.5, 1.5), 0.05);
    g.tilt += rng.uniform(-3.0, 4.0);
    g.yaw_gain *= rng.uniform(0.7, 1.3);
    g.roll_gain *= rng.uniform(0.6, 1.4);
    g.lean += rng.uniform(-1.5, 2.5);
    g
}

/// A clip sampled from a stepping plan and an upper body.
pub(crate) fn stepping_motion(duration: f64, steps: Steps, upper: Upper) -> Motion {
    Motion {
        duration,
        seat: None,
        frame: Box::new(move |rig: &Rig, t: f64| {
            let mut base = steps.base(rig, t);
            let add = base.add;
            let pose = rig.solve(&mut base, &|r, p| upper.apply(r, p, t, &add));
            Frame {
                pose,
                contacts: base.contacts,
            }
        }),
    }
}

/// A walk plan of `speed` m/s drawn for a body, from the origin with a random heading.
pub(crate) fn walk_plan(
    rig: &Rig,
    rng: &mut Rng,
    p: &mut Params,
    speed: f64,
    curved: bool,
) -> WalkPlan {
    let k = rig.b.scale();
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let turn_per_m = if curved {
        let sgn = if chance(rng, 0.5) { 1.0 } else { -1.0 };
        sgn * rng.uniform(10.0, 40.0)
    } else {
        rng.uniform(-2.0, 2.0)
    };
    p.num("turn_deg_per_m", turn_per_m, 0.1);
    let first = side(rng);
    p.text("first_foot", side_name(first));
    WalkPlan {
        speed,
        path: Path {
            start: DVec3::ZERO,
            heading,
            turn_per_m,
            travel: 0.0,
        },
        steps: 0,
        start: false,
        stop: false,
        first,
        t_first: 0.0,
        half_width: draw(rng, 0.085, 0.12, 0.005) * k,
        toe_out: draw(rng, 2.0, 12.0, 0.5),
        lift: draw(rng, 0.045, 0.075, 0.001) * k,
        stride_k: p.num("stride_scale", rng.uniform(0.9, 1.1), 0.01),
    }
}

/// Walking mid-stride for 3–5 s, straight or on a curve.
fn walk(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let speed = p.num("speed_mps", rng.uniform(0.5, 1.8), 0.01);
    let curved = chance(rng, 0.45);
    let mut plan = walk_plan(rig, rng, p, speed, curved);
    let duration = p.num("duration_s", rng.uniform(3.0, 5.0), 0.1);
    let g = WalkGait::new(speed, rig.b.height);
    plan.t_first = -1.2 - rng.uniform(0.0, 2.0 * g.period);
    plan.steps = ((duration - plan.t_first) / g.period).ceil() as usize + 2;
    let (feet, _) = plan_walk(rig, &plan);
    let style = walker_style(rng, p, speed);
    let steps = Steps::new(rig, feet, style, -2.0, duration + 0.5);
    let upper = walker_upper(rig, rng, p);
    stepping_motion(duration, steps, upper)
}

/// Starting to walk from standing, a few steps, and stopping.
fn walk_start_stop(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let speed = p.num("speed_mps", rng.uniform(0.5, 1.6), 0.01);
    let curved = chance(rng, 0.3);
    let mut plan = walk_plan(rig, rng, p, speed, curved);
    plan.start = true;
    plan.stop = true;
    plan.steps = rng.below(5) as usize;
    p.int("cruise_steps", plan.steps as i64);
    plan.t_first = rng.uniform(0.4, 1.0);
    let (feet, end) = plan_walk(rig, &plan);
    let duration = p.num("duration_s", end + rng.uniform(0.5, 1.0), 0.1);
    let style = walker_style(rng, p, speed);
    let steps = Steps::new(rig, feet, style, -1.0, duration + 0.5);
    let upper = walker_upper(rig, rng, p);
    stepping_motion(duration, steps, upper)
}

/// Stepping backwards 2–5 steps from standing and stopping.
fn back_step(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let speed = p.num("speed_mps", rng.uniform(0.3, 0.8), 0.01);
    let curved = chance(rng, 0.25);
    let mut plan = walk_plan(rig, rng, p, speed, curved);
    plan.path.travel = 180.0;
    plan.path.turn_per_m *= 0.5;
    plan.start = true;
    plan.stop = true;
    plan.steps = rng.below(3) as usize;
    plan.t_first = rng.uniform(0.4, 0.9);
    plan.lift *= 0.8;
    let (feet, end) = plan_walk(rig, &plan);
    let duration = p.num("duration_s", end + rng.uniform(0.5, 0.9), 0.1);
    let mut style = GaitStyle::shuffle();
    style.arm_gain = rng.uniform(5.0, 20.0);
    style.lean = rng.uniform(-3.0, 3.0);
    let steps = Steps::new(rig, feet, style, -1.0, duration + 0.5);
    let upper = walker_upper(rig, rng, p);
    stepping_motion(duration, steps, upper)
}

/// Side steps to the left or right, each followed by the other foot closing.
fn side_step(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let dir = if chance(rng, 0.5) { 1.0 } else { -1.0 };
    p.text("direction", if dir > 0.0 { "left" } else { "right" });
    let len = p.num("step_m", rng.uniform(0.2, 0.5), 0.01) * k;
    let n = rng.below(3) as usize + 1;
    p.int("steps", n as i64);
    let period = p.num("period_s", rng.uniform(0.5, 0.8), 0.01);
    let t_first = rng.uniform(0.3, 0.8);
    let half_width = draw(rng, 0.07, 0.12, 0.005) * k;
    let (feet, end) = plan_side_steps(
        rig,
        DVec3::ZERO,
        heading,
        dir,
        len,
        n,
        period,
        t_first,
        half_width,
    );
    let duration = p.num("duration_s", end + rng.uniform(0.4, 0.9), 0.1);
    let mut style = GaitStyle::shuffle();
    style.arm_gain = rng.uniform(0.0, 10.0);
    let steps = Steps::new(rig, feet, style, -1.0, duration + 0.5);
    let upper = walker_upper(rig, rng, p);
    stepping_motion(duration, steps, upper)
}

/// One to three single steps from standing to a new stance: forward, backward, sideways or
/// diagonally, into a narrow, wide or staggered stance, sometimes turning up to 40°, with
/// pauses between them.
fn step(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let mut heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let n = rng.below(3) as usize + 1;
    p.int("steps", n as i64);
    let hw = draw(rng, 0.07, 0.12, 0.005) * k;
    let mut feet: [Vec<Plant>; 2] = [0, 1].map(|s| {
        let print = ryd(heading) * v(SIGN[s] * hw, 0.0, 0.0);
        let mut pl = Plant::standing(print, heading + SIGN[s] * 6.0, heading);
        pl.lift = 0.05 * k;
        pl.lift_peak = 0.4;
        pl.off = -8.0;
        pl.roll_out = 0.15;
        vec![pl]
    });
    let mut t = rng.uniform(0.3, 0.7);
    let mut end = t;
    let mut foot = side(rng);
    for _ in 0..n {
        let other = feet[1 - foot].last().expect("plant").print;
        let turn = if chance(rng, 0.3) {
            rng.uniform(-40.0, 40.0)
        } else {
            0.0
        };
        heading += turn;
        let lat = rng.uniform(0.12, 0.62) * k;
        let fore = rng.uniform(-0.5, 0.5) * k;
        let print = other + ryd(heading) * v(SIGN[foot] * lat, 0.0, fore);
        let swing = rng.uniform(0.35, 0.6);
        let prev = feet[foot].last_mut().expect("plant");
        prev.t_off = t;
        let forward = fore - (prev.print - other).dot(ryd(heading) * DVec3::Z);
        let land = if forward > 0.1 * k {
            8.0
        } else if forward < -0.1 * k {
            -8.0
        } else {
            -3.0
        };
        let pl = Plant {
            t_on: t + swing,
            t_off: FOREVER,
            print,
            yaw: heading + SIGN[foot] * rng.uniform(0.0, 20.0),
            heading,
            land,
            off: -8.0,
            roll_in: 0.12,
            roll_out: 0.15,
            lift: rng.uniform(0.04, 0.08) * k,
            lift_peak: 0.4,
        };
        end = pl.t_on + pl.roll_in;
        feet[foot].push(pl);
        t = end + rng.uniform(0.2, 0.8);
        foot = if chance(rng, 0.7) { 1 - foot } else { foot };
    }
    let duration = p.num("duration_s", end + rng.uniform(0.4, 0.9), 0.1);
    let mut style = GaitStyle::shuffle();
    style.arm_gain = rng.uniform(0.0, 15.0);
    let steps = Steps::new(rig, feet, style, -1.0, duration + 0.5);
    let upper = walker_upper(rig, rng, p);
    stepping_motion(duration, steps, upper)
}

/// Turning on the spot by 60–360° in small steps.
fn turn(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let sgn = if chance(rng, 0.5) { 1.0 } else { -1.0 };
    let angle = p.num("angle_deg", sgn * rng.uniform(60.0, 360.0), 1.0);
    let per_step = p.num("per_step_deg", rng.uniform(30.0, 60.0), 1.0);
    let period = p.num("period_s", rng.uniform(0.4, 0.6), 0.01);
    let t_first = rng.uniform(0.3, 0.8);
    let (feet, end) = plan_turn(
        rig,
        DVec3::ZERO,
        heading,
        angle,
        per_step,
        period,
        t_first,
        draw(rng, 0.07, 0.11, 0.005) * k,
    );
    let duration = p.num("duration_s", end + rng.uniform(0.4, 0.9), 0.1);
    let mut style = GaitStyle::shuffle();
    style.arm_gain = rng.uniform(0.0, 10.0);
    let steps = Steps::new(rig, feet, style, -1.0, duration + 0.5);
    let mut upper = walker_upper(rig, rng, p);
    // The head leads into the turn.
    let lead = sgn * rng.uniform(10.0, 30.0);
    upper.neck[1].pulse([t_first - 0.3, t_first + 0.2, end - 0.5, end], lead);
    stepping_motion(duration, steps, upper)
}

/// Gravity, m/s².
const G: f64 = 9.81;

/// A hip-centre key: time, position, velocity.
#[derive(Debug, Clone, Copy)]
struct Key {
    t: f64,
    p: DVec3,
    v: DVec3,
}

/// Hip centre between keys (cubic Hermite, C1); in flight between the keys of a flight it is
/// the exact ballistic parabola.
fn hc_at(keys: &[Key], flights: &[(f64, f64)], t: f64) -> DVec3 {
    if t <= keys[0].t {
        return keys[0].p;
    }
    for w in keys.windows(2) {
        let (a, b) = (w[0], w[1]);
        if t <= b.t {
            let span = b.t - a.t;
            if flights
                .iter()
                .any(|&(f0, f1)| (f0 - a.t).abs() < 1e-9 && (f1 - b.t).abs() < 1e-9)
            {
                let dt = t - a.t;
                return a.p + a.v * dt - DVec3::Y * (0.5 * G * dt * dt);
            }
            let u = (t - a.t) / span;
            return hermite(a.p, a.v * span, b.p, b.v * span, u);
        }
    }
    keys[keys.len() - 1].p
}

/// A piece of a foot's schedule: planted (with a pitch curve; negative: heel up) or held
/// relative to the hip centre (a raised leg, offset in the heading frame).
#[derive(Debug, Clone)]
enum Seg {
    Plant {
        on: f64,
        off: f64,
        print: DVec3,
        yaw: f64,
        pitch: Curve,
    },
    Free {
        on: f64,
        off: f64,
        offset: DVec3,
    },
}

impl Seg {
    fn span(&self) -> (f64, f64) {
        match self {
            Seg::Plant { on, off, .. } | Seg::Free { on, off, .. } => (*on, *off),
        }
    }

    fn pose(&self, rig: &Rig, t: f64, hc: DVec3, heading: f64) -> FootPose {
        match self {
            Seg::Plant {
                print, yaw, pitch, ..
            } => rig.foot_on_floor(*print, *yaw, pitch.at(t)),
            Seg::Free { offset, .. } => FootPose {
                ankle: hc + ryd(heading) * *offset,
                foot: ryd(heading) * rxd(25.0),
                toe: glam::DQuat::IDENTITY,
            },
        }
    }
}

/// A foot's schedule: segments in time order; between two the foot flies from where the
/// first leaves it to where the second takes it, lifted by `lift`.
#[derive(Debug, Clone, Default)]
struct FootPlan {
    segs: Vec<Seg>,
    lift: f64,
}

impl FootPlan {
    /// The foot pose and, when planted, the pitch.
    fn pose(
        &self,
        rig: &Rig,
        t: f64,
        hcs: &dyn Fn(f64) -> (DVec3, f64),
    ) -> (FootPose, Option<f64>) {
        let n = self.segs.len();
        for (i, seg) in self.segs.iter().enumerate() {
            let (on, off) = seg.span();
            if t >= on && t <= off || (i + 1 == n && t > off) || (i == 0 && t < on) {
                let (hc, h) = hcs(t);
                let pitch = match seg {
                    Seg::Plant { pitch, .. } => Some(pitch.at(t)),
                    _ => None,
                };
                return (seg.pose(rig, t, hc, h), pitch);
            }
            let next = &self.segs[(i + 1).min(n - 1)];
            let (next_on, _) = next.span();
            if t > off && t < next_on {
                let (hc0, h0) = hcs(off);
                let (hc1, h1) = hcs(next_on);
                let a = seg.pose(rig, off, hc0, h0);
                let b = next.pose(rig, next_on, hc1, h1);
                let u = (t - off) / (next_on - off);
                let ankle = hermite(a.ankle, DVec3::ZERO, b.ankle, DVec3::ZERO, ease(u))
                    + DVec3::Y * (self.lift * (std::f64::consts::PI * u).sin());
                return (
                    FootPose {
                        ankle,
                        foot: a.foot.slerp(b.foot, ease(u)),
                        toe: a.toe.slerp(b.toe, u),
                    },
                    None,
                );
            }
        }
        let (hc, h) = hcs(t);
        (self.segs[n - 1].pose(rig, t, hc, h), None)
    }
}

/// A ballistic clip: hip-centre keys with flights, heading curve, feet, upper body.
struct Ballistic {
    keys: Vec<Key>,
    flights: Vec<(f64, f64)>,
    heading: Curve,
    tilt: Curve,
    feet: [FootPlan; 2],
    upper: Upper,
    spine: Curve,
}

fn ballistic_motion(duration: f64, b: Ballistic) -> Motion {
    Motion {
        duration,
        seat: None,
        frame: Box::new(move |rig: &Rig, t: f64| {
            let hc = hc_at(&b.keys, &b.flights, t);
            let heading = b.heading.at(t);
            let pelvis = ryd(heading) * rxd(b.tilt.at(t));
            let mut contacts = 0u8;
            let hcs = |tt: f64| (hc_at(&b.keys, &b.flights, tt), b.heading.at(tt));
            let legs = [0, 1].map(|s| {
                let (f, pitch) = b.feet[s].pose(rig, t, &hcs);
                if let Some(pitch) = pitch {
                    contacts |= if pitch < -super::HEEL_DOWN_DEG {
                        contact::BALL[s]
                    } else {
                        contact::BALL[s] | contact::HEEL[s]
                    };
                }
                LegGoal {
                    foot: f,
                    pole: None,
                    support: pitch.is_some(),
                    carry: 0.0,
                }
            });
            let mut base = Base {
                pelvis,
                hc,
                legs,
                knee_min: 3.0,
                dorsi_max: 17.0,
                contacts,
                balance: None,
                add: Additive {
                    spine: [b.spine.at(t), 0.0, 0.0],
                    ..Additive::default()
                },
            };
            let add = base.add;
            let pose = rig.solve(&mut base, &|r, p| b.upper.apply(r, p, t, &add));
            Frame {
                pose,
                contacts: base.contacts,
            }
        }),
    }
}

/// Jumping with both feet: one to three jumps forward (0–1 m) or in place, some turning in
/// the air, each with a countermovement, arm swing, flight and a landing absorbed by the knees.
/// With `free` arms the upper body moves freely ([`free_upper`]) and each landing has its own
/// stance width (up to jumping jacks' wide landings).
fn jump(rig: &Rig, rng: &mut Rng, p: &mut Params, free: bool) -> Motion {
    let b = rig.b;
    let k = b.scale();
    let mut heading_deg = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    // Big jumps with a countermovement and arm swing, or a series of small rebounding hops
    // with the arms held bent.
    let small = chance(rng, 0.5);
    p.text("style", if small { "small_hops" } else { "jumps" });
    let n = if small {
        rng.below(4) as usize + 3
    } else {
        rng.below(2) as usize + 1
    };
    p.int("jumps", n as i64);
    let hw = draw(rng, 0.08, 0.13, 0.005) * k;
    let stand_h = b.hip_height() - 0.01 * k;
    let mut centre = DVec3::ZERO;
    let mut t = rng.uniform(0.3, 0.7);
    let mut keys = vec![Key {
        t: 0.0,
        p: v(0.0, stand_h, 0.02 * k),
        v: DVec3::ZERO,
    }];
    let mut flights = Vec::new();
    let mut heading = Curve::constant(heading_deg);
    let mut tilt = Curve::constant(6.0);
    let mut spine = Curve::constant(2.0);
    let mut feet: [FootPlan; 2] = Default::default();
    // The ground phase each foot is in: (on, print, yaw, pitch).
    let mut ground: [(f64, DVec3, f64, Curve); 2] = [0, 1].map(|s| {
        let lat = ryd(heading_deg) * DVec3::X;
        (
            -1e6,
            lat * (SIGN[s] * hw),
            heading_deg + SIGN[s] * 6.0,
            Curve::constant(0.0),
        )
    });
    let mut upper = walker_upper(rig, rng, p);
    let swing_back = ArmGoal::angles(-rng.uniform(35.0, 55.0), 10.0, 0.0, rng.uniform(10.0, 30.0));
    let swing_up = ArmGoal::angles(rng.uniform(80.0, 140.0), 15.0, 0.0, rng.uniform(10.0, 40.0));
    let land_arms = ArmGoal::angles(rng.uniform(30.0, 70.0), 15.0, 0.0, rng.uniform(20.0, 50.0));
    let rest = upper.arms[0].first();
    let mut arm_keys: Vec<(f64, ArmGoal)> = vec![(0.0, rest)];
    let dist_total = p.num(
        "distance_m",
        if small {
            rng.uniform(0.0, 1.5)
        } else {
            rng.uniform(0.0, 1.0)
        },
        0.01,
    );
    let held = ArmGoal::angles(
        rng.uniform(0.0, 40.0),
        rng.uniform(10.0, 30.0),
        rng.uniform(0.0, 30.0),
        rng.uniform(60.0, 110.0),
    );
    let (swing_back, swing_up, land_arms, rest) = if small {
        (held, held.dither(rng, 0.03), held, held)
    } else {
        (swing_back, swing_up, land_arms, rest)
    };
    let turn_total = if chance(rng, 0.35) {
        p.num("turn_deg", pick_sign(rng) * rng.uniform(45.0, 180.0), 1.0)
    } else {
        0.0
    };
    for i in 0..n {
        let fwd = ryd(heading_deg) * DVec3::Z;
        let (dip, prep, push, flight) = if small {
            (
                rng.uniform(0.05, 0.12) * k,
                rng.uniform(0.12, 0.2),
                rng.uniform(0.12, 0.18),
                rng.uniform(0.15, 0.26),
            )
        } else {
            (
                rng.uniform(0.12, 0.24) * k,
                rng.uniform(0.35, 0.6),
                rng.uniform(0.2, 0.28),
                rng.uniform(0.24, 0.4),
            )
        };
        let dist = dist_total * k * rng.uniform(0.7, 1.3) / n as f64;
        let turn = turn_total / n as f64;
        let (a, bb, c) = (t, t + prep, t + prep + push);
        let d = c + flight;
        let (absorb, recover) = if small && i + 1 < n {
            (rng.uniform(0.1, 0.16), rng.uniform(0.05, 0.1))
        } else {
            (rng.uniform(0.25, 0.4), rng.uniform(0.4, 0.7))
        };
        let (e, f) = (d + absorb, d + absorb + recover);
        let land_hw = if free {
            draw(rng, 0.06, 0.32, 0.005) * k
        } else {
            hw
        };
        // Takeoff: hips up and forward, heels up; landing: toes first ahead.
        let crouch = centre + fwd * (-0.04 * k) + v(0.0, stand_h - dip, 0.0);
        let take = centre + fwd * (0.06 * k + 0.25 * dist) + v(0.0, stand_h + 0.04 * k, 0.0);
        let new_heading = heading_deg + turn;
        let nfwd = ryd(new_heading) * DVec3::Z;
        let nlat = ryd(new_heading) * DVec3::X;
        let land_centre = centre + fwd * dist;
        let land = land_centre + nfwd * (-0.05 * k) + v(0.0, stand_h - 0.03 * k, 0.0);
        let vel = {
            let dx = land - take;
            let horiz = v(dx.x, 0.0, dx.z) / flight;
            horiz + DVec3::Y * ((dx.y + 0.5 * G * flight * flight) / flight)
        };
        let vland = v(vel.x, vel.y - G * flight, vel.z);
        let low =
            land_centre + nfwd * (-0.03 * k) + v(0.0, stand_h - rng.uniform(0.1, 0.22) * k, 0.0);
        keys.push(Key {
            t: a,
            p: keys.last().unwrap().p,
            v: DVec3::ZERO,
        });
        keys.push(Key {
            t: bb,
            p: crouch,
            v: DVec3::ZERO,
        });
        keys.push(Key {
            t: c,
            p: take,
            v: vel,
        });
        keys.push(Key {
            t: d,
            p: land,
            v: vland,
        });
        flights.push((c, d));
        keys.push(Key {
            t: e,
            p: low,
            v: DVec3::ZERO,
        });
        keys.push(Key {
            t: f,
            p: land_centre + nfwd * (0.02 * k) + v(0.0, stand_h, 0.0),
            v: DVec3::ZERO,
        });
        heading.key(c, heading_deg).key(d, new_heading);
        tilt.key(a, 6.0)
            .key(bb, 30.0)
            .key(c, 5.0)
            .key(d, 10.0)
            .key(e, 25.0)
            .key(f, 6.0);
        spine
            .key(a, 2.0)
            .key(bb, 20.0)
            .key(c, 0.0)
            .key(d, 5.0)
            .key(e, 18.0)
            .key(f, 2.0);
        for s in 0..2 {
            let (g_on, print, yaw, mut pitch) = ground[s].clone();
            pitch.key(bb, 0.0).key(c, -38.0);
            feet[s].segs.push(Seg::Plant {
                on: g_on,
                off: c,
                print,
                yaw,
                pitch,
            });
            let mut lp = Curve::constant(-22.0);
            lp.key(d, -22.0).key(d + 0.12, 0.0);
            ground[s] = (
                d,
                land_centre + nlat * (SIGN[s] * land_hw),
                new_heading + SIGN[s] * 6.0,
                lp,
            );
            feet[s].lift = 0.08 * k + 0.25 * G * (flight / 2.0).powi(2);
        }
        centre = land_centre;
        heading_deg = new_heading;
        arm_keys.push((a, rest));
        arm_keys.push((bb, swing_back));
        arm_keys.push((c, swing_up));
        arm_keys.push((d, swing_up));
        arm_keys.push((e, land_arms));
        arm_keys.push((f, rest));
        t = f + if small { 0.0 } else { rng.uniform(0.1, 0.5) };
    }
    for s in 0..2 {
        let (g_on, print, yaw, pitch) = ground[s].clone();
        feet[s].segs.push(Seg::Plant {
            on: g_on,
            off: 1e6,
            print,
            yaw,
            pitch,
        });
    }
    for a in 0..2 {
        let mut tr = ArmTrack::new(rest);
        for &(tt, g) in &arm_keys {
            tr.to(tt, g);
        }
        upper.arms[a] = tr;
        upper.swing_gain[a] = Curve::constant(0.0);
    }
    let duration = p.num("duration_s", t + rng.uniform(0.2, 0.6), 0.1);
    if free {
        upper = free_upper(rig, rng, p, duration, FreeStyle::new());
    }
    ballistic_motion(
        duration,
        Ballistic {
            keys,
            flights,
            heading,
            tilt,
            feet,
            upper,
            spine,
        },
    )
}

fn pick_sign(rng: &mut Rng) -> f64 {
    if chance(rng, 0.5) {
        1.0
    } else {
        -1.0
    }
}

/// Hopping on one leg: the weight goes onto the stance leg and the other foot is raised, two to
/// six hops forward (0–0.5 m each) or in place, and the raised foot comes down again. With
/// `free_arms` the upper body moves freely ([`free_upper`]) and the raised foot is held
/// anywhere from low behind to a knee lift in front.
fn hop(rig: &Rig, rng: &mut Rng, p: &mut Params, free_arms: bool) -> Motion {
    let b = rig.b;
    let k = b.scale();
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let s = side(rng);
    let o = 1 - s;
    p.text("stance_leg", side_name(s));
    let n = rng.below(4) as usize + 2;
    p.int("hops", n as i64);
    let step = p.num("hop_m", rng.uniform(0.0, 0.45), 0.01) * k;
    let fwd = ryd(heading) * DVec3::Z;
    let lat = ryd(heading) * DVec3::X;
    let hw = draw(rng, 0.08, 0.12, 0.005) * k;
    let stand_h = b.hip_height() - 0.01 * k;
    let prints = [lat * hw, -lat * hw];
    let over = |c: DVec3| c + lat * (SIGN[s] * 0.5 * hw);
    let t0 = rng.uniform(0.3, 0.6);
    let t1 = t0 + rng.uniform(0.4, 0.7);
    let mut keys = vec![
        Key {
            t: 0.0,
            p: v(0.0, stand_h, 0.02 * k),
            v: DVec3::ZERO,
        },
        Key {
            t: t0,
            p: v(0.0, stand_h, 0.02 * k),
            v: DVec3::ZERO,
        },
        Key {
            t: t1,
            p: over(prints[s]) + v(0.0, stand_h - 0.03 * k, 0.02 * k),
            v: DVec3::ZERO,
        },
    ];
    let mut flights = Vec::new();
    let mut stance = FootPlan::default();
    let raised = if free_arms {
        v(
            SIGN[o] * b.hip_half * rng.uniform(0.9, 2.2),
            -rng.uniform(0.4, 0.65) * b.leg(),
            rng.uniform(-0.22, 0.3) * k,
        )
    } else {
        v(
            SIGN[o] * b.hip_half * 1.4,
            -(0.55 + rng.uniform(0.0, 0.1)) * b.leg(),
            -rng.uniform(0.05, 0.22) * k,
        )
    };
    let mut g_on = -1e6;
    let mut g_print = prints[s];
    let mut g_pitch = Curve::constant(0.0);
    let mut t = t1 + rng.uniform(0.1, 0.3);
    let mut centre = prints[s];
    for _ in 0..n {
        let dip = rng.uniform(0.04, 0.09) * k;
        let (a, c) = (t, t + rng.uniform(0.22, 0.32));
        let flight = rng.uniform(0.18, 0.3);
        let d = c + flight;
        let e = d + rng.uniform(0.15, 0.25);
        let take = over(centre) + fwd * (0.05 * k + 0.3 * step) + v(0.0, stand_h + 0.01 * k, 0.0);
        let next = centre + fwd * step;
        let land = over(next) + fwd * (-0.03 * k) + v(0.0, stand_h - 0.02 * k, 0.0);
        let low = over(next) + v(0.0, stand_h - 0.03 * k - dip, 0.0);
        let dx = land - take;
        let vel =
            v(dx.x, 0.0, dx.z) / flight + DVec3::Y * ((dx.y + 0.5 * G * flight * flight) / flight);
        keys.push(Key {
            t: a + 0.5 * (c - a),
            p: over(centre) + v(0.0, stand_h - 0.03 * k - dip, 0.0),
            v: DVec3::ZERO,
        });
        keys.push(Key {
            t: c,
            p: take,
            v: vel,
        });
        keys.push(Key {
            t: d,
            p: land,
            v: v(vel.x, vel.y - G * flight, vel.z),
        });
        keys.push(Key {
            t: e,
            p: low,
            v: DVec3::ZERO,
        });
        flights.push((c, d));
        g_pitch.key(a + 0.5 * (c - a), 0.0).key(c, -32.0);
        stance.segs.push(Seg::Plant {
            on: g_on,
            off: c,
            print: g_print,
            yaw: heading + SIGN[s] * 6.0,
            pitch: g_pitch,
        });
        g_on = d;
        g_print = next;
        g_pitch = Curve::constant(-20.0);
        g_pitch.key(d, -20.0).key(d + 0.1, 0.0);
        centre = next;
        t = e;
    }
    stance.segs.push(Seg::Plant {
        on: g_on,
        off: 1e6,
        print: g_print,
        yaw: heading + SIGN[s] * 6.0,
        pitch: g_pitch,
    });
    stance.lift = 0.06 * k;
    let down = t + rng.uniform(0.2, 0.5);
    let settle = down + rng.uniform(0.3, 0.6);
    keys.push(Key {
        t: down,
        p: over(centre) + v(0.0, stand_h - 0.02 * k, 0.0),
        v: DVec3::ZERO,
    });
    let final_print = centre + (prints[o] - prints[s]) + fwd * rng.uniform(-0.05, 0.1) * k;
    keys.push(Key {
        t: settle,
        p: (centre + final_print) * 0.5 + v(0.0, stand_h, 0.02 * k),
        v: DVec3::ZERO,
    });
    let free = FootPlan {
        segs: vec![
            Seg::Plant {
                on: -1e6,
                off: t1 - 0.25,
                print: prints[o],
                yaw: heading + SIGN[o] * 6.0,
                pitch: Curve::new(&[(t0, 0.0), (t1 - 0.25, -15.0)]),
            },
            Seg::Free {
                on: t1 + 0.05,
                off: down - 0.35,
                offset: raised,
            },
            Seg::Plant {
                on: down,
                off: 1e6,
                print: final_print,
                yaw: heading + SIGN[o] * 6.0,
                pitch: Curve::constant(0.0),
            },
        ],
        lift: 0.04 * k,
    };
    let mut feet: [FootPlan; 2] = Default::default();
    feet[s] = stance;
    feet[o] = free;
    let duration = p.num("duration_s", settle + rng.uniform(0.3, 0.6), 0.1);
    let mut upper = walker_upper(rig, rng, p);
    let balance = ArmGoal::angles(
        rng.uniform(-10.0, 40.0),
        rng.uniform(10.0, 35.0),
        rng.uniform(0.0, 30.0),
        rng.uniform(40.0, 110.0),
    );
    for a in 0..2 {
        let rest = upper.arms[a].first();
        let mut tr = ArmTrack::new(rest);
        tr.to(t0, rest)
            .to(t1, balance)
            .to(t, balance)
            .to(settle, rest);
        upper.arms[a] = tr;
        let mut osc = super::super::upper::Osc {
            t0: t1,
            t1: t,
            hz: 1.0 / 0.55,
            elbow: rng.uniform(0.0, 15.0),
            twist: 0.0,
            wrist: [0.0, 0.0],
            abd: rng.uniform(5.0, 15.0),
        };
        if a == 1 {
            osc.abd = -osc.abd;
        }
        upper.arms[a].osc.push(osc);
        upper.swing_gain[a] = Curve::constant(0.0);
    }
    let spine = Curve::constant(rng.uniform(2.0, 10.0));
    let mut tilt = Curve::constant(6.0);
    tilt.key(t1, 8.0);
    if free_arms {
        upper = free_upper(rig, rng, p, duration, FreeStyle::new());
    }
    ballistic_motion(
        duration,
        Ballistic {
            keys,
            flights,
            heading: Curve::constant(heading),
            tilt,
            feet,
            upper,
            spine,
        },
    )
}
