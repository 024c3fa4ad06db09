//! Free upper-body movement, layered over any lower body: arm postures drawn from the whole
//! reachable range (hanging, bent in front, forward, out to the side, overhead, raised and
//! bent, behind the body, across the chest, hands on the hips), each arm keyed on its own or
//! both in mirror image, with the trunk flexing, bending sideways and twisting on its own
//! timeline. The draws are independent of what the legs do, so that stances, steps, lunges,
//! leg lifts and hops are covered with every arm carriage, not just their canonical one.
//!
//! Every drawn posture is checked before it is used, on an upright body and with the trunk
//! flexed, bent and twisted: the arm stays within its joint ranges and out of the trunk, head
//! and legs (see `plausibility`).

use glam::DVec3;

use dihgen_types::rng::Rng;

use super::super::curves::Curve;
use super::super::library::Params;
use super::super::plausibility::{angle_violations, arm_overlap};
use super::super::rig::{hang_abduction, Rig};
use super::super::skeleton::{v, Pose};
use super::super::upper::{Additive, ArmGoal, ArmTrack, Osc, Reach, Upper};
use super::{chance, mx};

/// Arm carriages, for the left arm (mirrored for the right).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub(crate) enum Carriage {
    /// Hanging, nearly straight, a little forward, out or back.
    Down,
    /// Hanging relaxed close to the body: the upper arm down or a little behind, the elbow
    /// bent up to 50°, the forearm turned in.
    Relaxed,
    /// Upper arm low, elbow bent 60–120°: hands in front of the belly or chest.
    LowBent,
    /// Raised forward, from half-bent to straight.
    Forward,
    /// Raised out to the side.
    Side,
    /// Overhead, nearly straight.
    Up,
    /// Raised with the elbow bent: hands by the head or above it.
    UpBent,
    /// Extended behind the body.
    Back,
    /// Hand across the chest toward the other shoulder.
    Across,
    /// Hand on the hip.
    Hips,
}

/// All carriages with their draw weights.
pub(crate) const CARRIAGES: [(Carriage, f64); 10] = [
    (Carriage::Down, 0.07),
    (Carriage::Relaxed, 0.14),
    (Carriage::LowBent, 0.15),
    (Carriage::Forward, 0.12),
    (Carriage::Side, 0.12),
    (Carriage::Up, 0.10),
    (Carriage::UpBent, 0.12),
    (Carriage::Back, 0.10),
    (Carriage::Across, 0.04),
    (Carriage::Hips, 0.04),
];

/// A carriage drawn from `weights`.
pub(crate) fn draw_carriage(rng: &mut Rng, weights: &[(Carriage, f64)]) -> Carriage {
    let total: f64 = weights.iter().map(|w| w.1).sum();
    let mut x = rng.uniform(0.0, total);
    for &(c, w) in weights {
        if x < w {
            return c;
        }
        x -= w;
    }
    weights[weights.len() - 1].0
}

/// Direction from elevation above straight down and plane of elevation (0: sideways, 90:
/// forward, negative: behind), for the left arm, degrees.
fn dir(elev: f64, plane: f64) -> DVec3 {
    let (e, a) = (elev.to_radians(), plane.to_radians());
    v(e.sin() * a.cos(), -e.cos(), e.sin() * a.sin())
}

/// One candidate posture of the left arm of carriage `c`.
fn candidate(rig: &Rig, rng: &mut Rng, c: Carriage) -> ArmGoal {
    let b = &rig.b;
    let k = b.scale();
    let sh = v(b.shoulder_half, b.shoulder_up, -0.01 * k);
    let len = b.upper_arm + b.forearm;
    let (elev, plane, reach, pole) = match c {
        Carriage::Down => (
            rng.uniform(0.0, 30.0),
            rng.uniform(-60.0, 100.0),
            rng.uniform(0.86, 0.99),
            v(rng.uniform(0.3, 1.0), -1.0, rng.uniform(-0.8, 0.0)),
        ),
        Carriage::LowBent => (
            rng.uniform(5.0, 70.0),
            rng.uniform(20.0, 140.0),
            rng.uniform(0.32, 0.8),
            v(rng.uniform(0.3, 1.0), -1.0, rng.uniform(-0.8, 0.0)),
        ),
        Carriage::Forward => (
            rng.uniform(55.0, 135.0),
            rng.uniform(50.0, 110.0),
            rng.uniform(0.6, 0.99),
            v(
                rng.uniform(0.4, 1.0),
                rng.uniform(-1.0, -0.3),
                rng.uniform(-0.5, 0.0),
            ),
        ),
        Carriage::Side => (
            rng.uniform(45.0, 130.0),
            rng.uniform(-25.0, 45.0),
            rng.uniform(0.6, 0.99),
            v(
                rng.uniform(-0.2, 0.3),
                rng.uniform(-1.0, -0.2),
                rng.uniform(-1.0, -0.3),
            ),
        ),
        Carriage::Up => (
            rng.uniform(130.0, 175.0),
            rng.uniform(0.0, 110.0),
            rng.uniform(0.8, 0.99),
            v(1.0, rng.uniform(-0.4, 0.4), rng.uniform(-0.4, 0.3)),
        ),
        Carriage::UpBent => (
            rng.uniform(85.0, 160.0),
            rng.uniform(-15.0, 95.0),
            rng.uniform(0.42, 0.78),
            v(1.0, rng.uniform(-0.8, 0.2), rng.uniform(-0.6, 0.3)),
        ),
        Carriage::Back => (
            rng.uniform(5.0, 50.0),
            rng.uniform(-160.0, -80.0),
            rng.uniform(0.55, 0.99),
            v(
                rng.uniform(0.0, 0.8),
                rng.uniform(-1.0, -0.2),
                rng.uniform(-1.5, 0.3),
            ),
        ),
        Carriage::Across => (
            rng.uniform(55.0, 105.0),
            rng.uniform(100.0, 130.0),
            rng.uniform(0.5, 0.85),
            v(1.0, rng.uniform(-1.0, -0.2), rng.uniform(-0.5, 0.0)),
        ),
        Carriage::Relaxed => {
            return ArmGoal::angles(
                rng.uniform(-25.0, 12.0),
                hang_abduction(b, rng.uniform(-2.0, 8.0)),
                rng.uniform(0.0, 25.0),
                rng.uniform(8.0, 50.0),
            )
            .wrist(rng.uniform(-10.0, 25.0), rng.uniform(-5.0, 10.0))
            .pron(rng.uniform(-10.0, 40.0))
            .fingers(rng.uniform(5.0, 40.0))
            .clav(rng.uniform(-2.0, 10.0), rng.uniform(-6.0, 8.0));
        }
        Carriage::Hips => {
            let target = v(
                b.hip_half + rng.uniform(0.115, 0.14) * k,
                rng.uniform(0.07, 0.12) * k,
                rng.uniform(-0.03, 0.03) * k,
            );
            return ArmGoal::pelvis(target, v(1.0, -0.2, -0.7))
                .wrist(-rng.uniform(20.0, 40.0), -rng.uniform(0.0, 6.0))
                .pron(rng.uniform(40.0, 70.0))
                .fingers(rng.uniform(10.0, 30.0));
        }
    };
    ArmGoal::chest(sh + dir(elev, plane) * (len * reach), pole)
        .wrist(rng.uniform(-30.0, 20.0), rng.uniform(-5.0, 5.0))
        .pron(rng.uniform(-40.0, 60.0))
        .fingers(rng.uniform(0.0, 60.0))
        .clav(rng.uniform(-2.0, 10.0), rng.uniform(-6.0, 8.0))
}

/// Trunk postures (flexion, lateral bend, twist, degrees) a free arm posture is tried on: the
/// trunk moves on its own timeline under the arms.
const TRUNKS: [[f64; 3]; 5] = [
    [0.0, 0.0, 0.0],
    [14.0, 0.0, 14.0],
    [14.0, 0.0, -14.0],
    [0.0, 12.0, 0.0],
    [0.0, -12.0, 0.0],
];

/// Whether the left-arm posture `g` keeps its joint ranges and stays off the body, on an
/// upright body and with the trunk flexed, bent sideways and twisted.
fn fits(rig: &Rig, g: ArmGoal) -> bool {
    let mut quiet = Rng::new(1);
    let mut u = Upper::new(&mut quiet, 0.0);
    u.arms[0] = ArmTrack::new(g);
    TRUNKS.iter().all(|trunk| {
        u.spine = trunk.map(Curve::constant);
        let mut p = Pose::new();
        p.root = v(0.0, rig.b.hip_down + rig.b.hip_height(), 0.0);
        u.apply(rig, &mut p, 0.0, &Additive::default());
        let w = rig.fk(&p);
        angle_violations(&w, false)
            .iter()
            .all(|(name, ..)| !name.starts_with("left"))
            && arm_overlap(&rig.b, &w, 0).0 <= 0.0
    })
}

/// Whether the left arm blends from goal `a` to goal `b` without passing into the body of an
/// upright body.
fn passes(rig: &Rig, a: ArmGoal, b: ArmGoal) -> bool {
    let mut quiet = Rng::new(1);
    let mut u = Upper::new(&mut quiet, 0.0);
    let mut track = ArmTrack::new(a);
    track.to(1.0, b);
    u.arms[0] = track;
    [0.25, 0.5, 0.75].iter().all(|&t| {
        let mut p = Pose::new();
        p.root = v(0.0, rig.b.hip_down + rig.b.hip_height(), 0.0);
        u.apply(rig, &mut p, t, &Additive::default());
        arm_overlap(&rig.b, &rig.fk(&p), 0).0 <= 0.0
    })
}

/// A posture of arm `side` of carriage `c` that fits the body (hanging if none of a few
/// draws does).
pub(crate) fn arm_posture(rig: &Rig, rng: &mut Rng, side: usize, c: Carriage) -> ArmGoal {
    for _ in 0..12 {
        let g = candidate(rig, rng, c);
        if fits(rig, g) {
            return mirror(g, side);
        }
    }
    ArmGoal::hang()
}

/// A left-arm goal for arm `side` (targets and poles mirrored for the right).
pub(crate) fn mirror(mut g: ArmGoal, side: usize) -> ArmGoal {
    g.reach = match g.reach {
        Reach::Chest(t, p) => Reach::Chest(mx(t, side), mx(p, side)),
        Reach::Head(t, p) => Reach::Head(mx(t, side), mx(p, side)),
        Reach::Pelvis(t, p) => Reach::Pelvis(mx(t, side), mx(p, side)),
        r => r,
    };
    g
}

/// How a free upper body moves.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FreeStyle {
    /// Carriage weights.
    pub carriages: &'static [(Carriage, f64)],
    /// Time to move to a new posture and time held there (ranges), seconds.
    pub moves: (f64, f64),
    pub holds: (f64, f64),
    /// Chance that both arms take mirror-image postures.
    pub symmetric: f64,
    /// Trunk amplitude (flexion, lateral bend, twist) around a base flexion, degrees.
    pub trunk: [f64; 3],
    pub flexion: (f64, f64),
}

impl FreeStyle {
    pub fn new() -> FreeStyle {
        FreeStyle {
            carriages: &CARRIAGES,
            moves: (0.35, 1.0),
            holds: (0.0, 0.9),
            symmetric: 0.35,
            trunk: [12.0, 14.0, 20.0],
            flexion: (-6.0, 16.0),
        }
    }
}

/// An upper body moving freely over [0, duration]: arms through drawn postures, the trunk
/// and head wandering, now and then an arm swinging rhythmically.
pub(crate) fn free_upper(
    rig: &Rig,
    rng: &mut Rng,
    p: &mut Params,
    duration: f64,
    style: FreeStyle,
) -> Upper {
    let noise = rng.uniform(0.5, 1.1);
    let mut u = Upper::new(rng, noise);
    let flex = p.num(
        "trunk_flexion_deg",
        rng.uniform(style.flexion.0, style.flexion.1),
        0.5,
    );
    u.spine[0] = Curve::constant(flex);
    u.neck[0] = Curve::constant(rng.uniform(-8.0, 12.0));
    // Trunk and head on their own timeline.
    let mut t = 0.0;
    while t < duration {
        t += rng.uniform(0.6, 1.6);
        let amp = style.trunk;
        u.spine[0].key(t, flex + rng.uniform(-amp[0], amp[0]));
        u.spine[1].key(t, rng.uniform(-amp[1], amp[1]));
        u.spine[2].key(t, rng.uniform(-amp[2], amp[2]));
        u.neck[0].key(t, rng.uniform(-15.0, 20.0));
        u.neck[1].key(t, rng.uniform(-35.0, 35.0));
    }
    // Arms: a posture every move + hold, each arm on its own or both mirrored.
    let first = [0, 1].map(|s| {
        let c = draw_carriage(rng, style.carriages);
        arm_posture(rig, rng, s, c)
    });
    let mut tracks = [ArmTrack::new(first[0]), ArmTrack::new(first[1])];
    // Each arm's current goal as a left-arm goal.
    let mut last = [first[0], mirror(first[1], 1)];
    let mut kinds = Vec::new();
    let mut t = [rng.uniform(0.0, 0.5), rng.uniform(0.0, 0.5)];
    for s in 0..2 {
        tracks[s].to(t[s], first[s]);
    }
    loop {
        let sym = chance(rng, style.symmetric);
        let s = if t[0] <= t[1] { 0 } else { 1 };
        if t[s] >= duration {
            break;
        }
        let c = draw_carriage(rng, style.carriages);
        kinds.push(c);
        let g = arm_posture(rig, rng, 0, c);
        let mv = rng.uniform(style.moves.0, style.moves.1);
        let hold = rng.uniform(style.holds.0, style.holds.1);
        let arms: Vec<usize> = if sym { vec![0, 1] } else { vec![s] };
        // A move whose blend would pass through the body goes out to the side on the way.
        let via = if arms.iter().all(|&a| passes(rig, last[a], g)) {
            None
        } else {
            Some(arm_posture(rig, rng, 0, Carriage::Side))
        };
        let from = if sym { t[0].max(t[1]) } else { t[s] };
        for &a in &arms {
            tracks[a].hold(from);
            if let Some(via) = via {
                tracks[a].to(from + 0.5 * mv, mirror(via, a));
            }
            tracks[a]
                .to(from + mv, mirror(g, a))
                .to(from + mv + hold, mirror(g, a));
            t[a] = from + mv + hold;
            last[a] = g;
        }
    }
    u.arms = tracks;
    u.swing_gain = [Curve::constant(0.0), Curve::constant(0.0)];
    // Now and then an arm swings or pumps rhythmically.
    if chance(rng, 0.3) {
        let a = if chance(rng, 0.5) { 0 } else { 1 };
        let t0 = rng.uniform(0.0, 0.5 * duration);
        let t1 = (t0 + rng.uniform(1.0, 3.0)).min(duration);
        let hz = rng.uniform(0.8, 2.2);
        for arm in [a, 1 - a] {
            u.arms[arm].osc.push(Osc {
                t0,
                t1,
                hz,
                elbow: rng.uniform(0.0, 25.0),
                twist: rng.uniform(0.0, 20.0),
                wrist: [rng.uniform(0.0, 15.0), 0.0],
                abd: rng.uniform(0.0, 20.0),
            });
            if chance(rng, 0.5) {
                break;
            }
        }
    }
    let names: Vec<&str> = kinds.iter().map(|c| carriage_name(*c)).collect();
    p.text("arms", &names.join(","));
    u
}

/// Name of a carriage in the parameters.
pub(crate) fn carriage_name(c: Carriage) -> &'static str {
    match c {
        Carriage::Down => "down",
        Carriage::Relaxed => "relaxed",
        Carriage::LowBent => "low_bent",
        Carriage::Forward => "forward",
        Carriage::Side => "side",
        Carriage::Up => "up",
        Carriage::UpBent => "up_bent",
        Carriage::Back => "back",
        Carriage::Across => "across",
        Carriage::Hips => "hips",
    }
}
