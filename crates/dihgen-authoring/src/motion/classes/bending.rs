//! Bending classes: picking something up from the floor (stooping, squatting or in between)
//! and from table height, crouching and squatting. The feet stay planted and the centre of
//! mass over them: the hips move back as the trunk bends forward.

use glam::DVec3;

use dihgen_types::rng::Rng;

use super::super::curves::Curve;
use super::super::library::{ClassDef, Motion, Params};
use super::super::rig::Rig;
use super::super::skeleton::{ryd, v, ARM, HAND, SIGN};
use super::super::upper::{ArmGoal, ArmTrack};
use super::gesture::{self, pulse, Ctx, Gesture};
use super::standing::{setup, standing_motion};
use super::{chance, draw, mx, pick, side, side_name, Stance};

/// The bending classes.
pub(crate) fn classes() -> Vec<ClassDef> {
    let c = |name, count, make| ClassDef {
        name,
        family: "bending",
        count,
        make,
    };
    vec![
        c("pick_up", 20, pick_up),
        c("pick_up_table", 10, pick_up_table),
        c("crouch", 12, crouch),
        c("squat", 12, squat),
    ]
}

/// Window keys of one bend: down over [a, b], held to c, up over [c, d].
fn bend_window(rng: &mut Rng, p: &mut Params, lead: f64) -> [f64; 4] {
    let down = p.num("down_s", rng.uniform(0.9, 1.6), 0.05);
    let hold = rng.uniform(0.25, 0.7);
    let up = p.num("up_s", rng.uniform(0.9, 1.6), 0.05);
    [
        lead,
        lead + down,
        lead + down + hold,
        lead + down + hold + up,
    ]
}

/// Picks an object up from the floor (`table` false) or from a table top, with one hand or
/// both, and comes back up holding it.
fn pick_object(rig: &Rig, rng: &mut Rng, p: &mut Params, table: bool) -> Motion {
    let k = rig.b.scale();
    let lead = rng.uniform(0.3, 0.8);
    let w = bend_window(rng, p, lead);
    let duration = p.num("duration_s", w[3] + rng.uniform(0.5, 1.2), 0.1);
    let (mut stance, mut upper, rest) = setup(rig, rng, p, duration);
    stance.shift = Curve::constant(draw(rng, -0.3, 0.3, 0.05));
    let both = chance(rng, 0.35);
    let s = side(rng);
    p.text("hand", if both { "both" } else { side_name(s) });
    let (mut lower, mut tilt, mut flex) = if table {
        (
            rng.uniform(0.0, 0.04),
            rng.uniform(6.0, 18.0),
            rng.uniform(5.0, 22.0),
        )
    } else {
        match pick_style(rng, p) {
            "stoop" => (
                rng.uniform(0.04, 0.10),
                rng.uniform(38.0, 46.0),
                rng.uniform(40.0, 55.0),
            ),
            _ => (
                rng.uniform(0.12, 0.2),
                rng.uniform(30.0, 40.0),
                rng.uniform(32.0, 45.0),
            ),
        }
    };
    let fwd = ryd(stance.heading) * DVec3::Z;
    let lat = ryd(stance.heading) * DVec3::X;
    let mid = (stance.prints[0] + stance.prints[1]) * 0.5;
    let height = if table {
        p.num("table_height_m", rng.uniform(0.68, 0.82), 0.01)
    } else {
        0.0
    };
    let ahead = if table {
        rng.uniform(0.40, 0.6)
    } else {
        rng.uniform(0.45, 0.6)
    } * k;
    let aside = if both {
        0.0
    } else {
        SIGN[s] * rng.uniform(0.25, 0.38) * k
    };
    let mut object = mid + fwd * ahead + lat * aside + v(0.0, height, 0.0);
    let width = rng.uniform(0.12, 0.3) * k;
    let arms: Vec<usize> = if both { vec![0, 1] } else { vec![s] };
    let grip = |object: DVec3, a: usize| -> DVec3 {
        let off = if both { SIGN[a] * width * 0.5 } else { 0.0 };
        object + lat * off + v(0.0, 0.05 * k + 0.5 * rig.b.hand * 0.4, 0.0) - fwd * 0.03 * k
    };
    // Deepen the bend or pull the object closer until the hands reach it at the bottom.
    for _ in 0..6 {
        let mut st = stance.clone();
        pulse(&mut st.lower, w, lower);
        pulse(&mut st.tilt, w, tilt);
        let mut up = upper.clone();
        pulse(&mut up.spine[0], w, flex);
        let mut base = st.base(rig, w[1]);
        let add = base.add;
        let pose = rig.solve(&mut base, &|r, q| up.apply(r, q, w[1], &add));
        let wd = rig.fk(&pose);
        let mut worst: f64 = 0.0;
        for &a in &arms {
            let reach = rig.b.upper_arm + rig.b.forearm;
            let d = (grip(object, a) - wd.pos[ARM[a]]).length();
            worst = worst.max(d - 0.93 * reach);
        }
        let _ = HAND;
        if worst <= 0.0 {
            break;
        }
        if table {
            object -= fwd * worst.min(0.1);
        } else {
            lower = (lower + 0.03).min(0.42);
            tilt = (tilt + 2.0).min(48.0);
            flex = (flex + 4.0).min(62.0);
            object -= fwd * (0.3 * worst).min(0.05);
        }
    }
    p.num("hip_lowering_m", lower, 0.005);
    p.num("pelvis_tilt_deg", tilt, 0.5);
    p.num("trunk_flexion_deg", flex, 0.5);
    pulse(&mut stance.lower, w, lower);
    pulse(&mut stance.tilt, w, tilt);
    pulse(&mut upper.spine[0], w, flex);
    pulse(&mut upper.neck[0], w, rng.uniform(8.0, 25.0));
    if !table && lower > 0.25 && chance(rng, 0.5) {
        let heel = p.num("heel_raise_deg", rng.uniform(8.0, 25.0), 1.0);
        for f in 0..2 {
            pulse(&mut stance.heel[f], w, heel);
        }
    }
    let carry_y = rng.uniform(-0.3, -0.12) * k;
    let carry_z = rng.uniform(0.24, 0.34) * k;
    for a in 0..2 {
        let mut tr = ArmTrack::new(rest[a]);
        tr.to(w[0], rest[a]);
        if arms.contains(&a) {
            let pole = lat * (0.3 * SIGN[a]) - fwd;
            let open = ArmGoal::world(grip(object, a), pole)
                .fingers(10.0)
                .wrist(10.0, 0.0);
            let hold = ArmGoal::world(grip(object, a), pole)
                .fingers(55.0)
                .wrist(10.0, 0.0);
            let off = if both { SIGN[a] * width * 0.5 } else { 0.0 };
            let carry = ArmGoal::chest(
                v(
                    off + if both { 0.0 } else { SIGN[a] * 0.12 * k },
                    carry_y,
                    carry_z,
                ),
                mx(v(1.0, -1.0, -0.2), a),
            )
            .fingers(55.0);
            tr.to(w[1], open)
                .to(w[2], hold)
                .to(w[3], carry)
                .hold(duration);
        } else {
            let hang = ArmGoal::gravity(0.12 * k, 0.17 * k, rng.uniform(10.0, 30.0));
            tr.to(0.5 * (w[0] + w[1]), hang)
                .to(w[2], hang)
                .to(w[3], rest[a]);
        }
        upper.arms[a] = tr;
    }
    stance.is_static = true;
    stance.dorsi_max = 36.0;
    standing_motion(duration, stance, upper)
}

fn pick_style(rng: &mut Rng, p: &mut Params) -> &'static str {
    let s = pick(rng, &["stoop", "bent_knees"]);
    p.text("style", s);
    s
}

fn pick_up(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    pick_object(rig, rng, p, false)
}

fn pick_up_table(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    pick_object(rig, rng, p, true)
}

/// Crouching down (on the toes or flat-footed), staying there a while looking around or
/// with the hands on the knees or the floor, and standing up.
fn crouch(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let lead = rng.uniform(0.3, 0.8);
    let down = rng.uniform(0.9, 1.5);
    let hold = p.num("hold_s", rng.uniform(0.8, 2.0), 0.1);
    let up = rng.uniform(0.9, 1.5);
    let w = [
        lead,
        lead + down,
        lead + down + hold,
        lead + down + hold + up,
    ];
    let duration = p.num("duration_s", w[3] + rng.uniform(0.4, 0.9), 0.1);
    let (mut stance, mut upper, rest) = setup(rig, rng, p, duration);
    let toes = chance(rng, 0.6);
    p.text("heels", if toes { "up" } else { "down" });
    let lower = p.num(
        "hip_lowering_m",
        if toes {
            rng.uniform(0.40, 0.52)
        } else {
            rng.uniform(0.32, 0.44)
        },
        0.005,
    );
    stance.shift = Curve::constant(draw(rng, -0.3, 0.3, 0.05));
    pulse(&mut stance.lower, w, lower);
    pulse(&mut stance.tilt, w, rng.uniform(20.0, 36.0));
    if toes {
        let heel = rng.uniform(25.0, 45.0);
        for f in 0..2 {
            pulse(&mut stance.heel[f], w, heel);
        }
    }
    pulse(&mut upper.spine[0], w, rng.uniform(10.0, 28.0));
    let hands = pick(rng, &["knees", "front"]);
    p.text("hands", hands);
    for a in 0..2 {
        let g = match hands {
            "knees" => ArmGoal::pelvis(
                mx(v(rig.b.hip_half + 0.03 * k, 0.17 * k, 0.46 * k), a),
                mx(v(1.0, -0.5, -0.2), a),
            )
            .pron(70.0),
            "front" => ArmGoal::chest(mx(v(0.14, -0.15, 0.42) * k, a), mx(v(1.0, -1.0, 0.0), a))
                .fingers(30.0),
            _ => ArmGoal::gravity(0.22 * k, 0.2 * k, 10.0),
        };
        let mut tr = ArmTrack::new(rest[a]);
        tr.to(w[0], rest[a])
            .to(w[1], g)
            .to(w[2], g)
            .to(w[3], rest[a]);
        upper.arms[a] = tr;
    }
    if chance(rng, 0.5) {
        gesture::add(
            &mut upper,
            rig,
            rng,
            p,
            Gesture::LookAround,
            w[1],
            w[2],
            Ctx::Seated,
            rest,
        );
    }
    stance.is_static = true;
    stance.dorsi_max = 36.0;
    standing_motion(duration, stance, upper)
}

/// Squatting with the heels down, feet wide and turned out: one to three squats or one long
/// resting squat, arms forward for balance or hands clasped in front.
fn squat(rig: &Rig, rng: &mut Rng, p: &mut Params) -> Motion {
    let k = rig.b.scale();
    let reps = rng.below(2) as usize + 1;
    p.int("reps", reps as i64);
    let lead = rng.uniform(0.3, 0.7);
    let mut t = lead;
    let mut windows = Vec::new();
    for _ in 0..reps {
        let down = rng.uniform(0.8, 1.4);
        let hold = if reps == 1 {
            rng.uniform(0.8, 2.5)
        } else {
            rng.uniform(0.1, 0.4)
        };
        let up = rng.uniform(0.8, 1.4);
        windows.push([t, t + down, t + down + hold, t + down + hold + up]);
        t += down + hold + up + rng.uniform(0.1, 0.5);
    }
    let duration = p.num("duration_s", t + rng.uniform(0.3, 0.8), 0.1);
    let (_, mut upper, rest) = setup(rig, rng, p, duration);
    let heading = p.num("heading_deg", rng.uniform(-180.0, 180.0), 1.0);
    let width = p.num("stance_width_m", rng.uniform(0.30, 0.48), 0.01) * k;
    let toe_out = p.num("toe_out_deg", rng.uniform(18.0, 30.0), 0.5);
    let mut stance = Stance::new(rng, DVec3::ZERO, heading, width, toe_out, 0.0);
    let lower = p.num("hip_lowering_m", rng.uniform(0.28, 0.45), 0.005);
    let tilt = rng.uniform(25.0, 40.0);
    let flex = rng.uniform(8.0, 25.0);
    let arms = pick(rng, &["forward", "clasped"]);
    p.text("arms", arms);
    for w in &windows {
        pulse(&mut stance.lower, *w, lower);
        pulse(&mut stance.tilt, *w, tilt);
        pulse(&mut upper.spine[0], *w, flex);
    }
    for a in 0..2 {
        let g = match arms {
            "forward" => ArmGoal::angles(rng.uniform(70.0, 95.0), 5.0, 0.0, rng.uniform(0.0, 25.0)),
            "clasped" => ArmGoal::chest(mx(v(0.04, -0.12, 0.3) * k, a), mx(v(1.0, -1.0, 0.0), a))
                .fingers(40.0),
            _ => ArmGoal::gravity(0.15 * k, 0.2 * k, 15.0),
        };
        let mut tr = ArmTrack::new(rest[a]);
        for w in &windows {
            tr.to(w[0], rest[a])
                .to(w[1], g)
                .to(w[2], g)
                .to(w[3], rest[a]);
        }
        upper.arms[a] = tr;
    }
    stance.com_fwd = Curve::constant(0.05 * k);
    stance.dorsi_max = 36.0;
    standing_motion(duration, stance, upper)
}
