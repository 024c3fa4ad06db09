//! The action classes, by family, and what they share: standing on both feet with weight
//! shifts and balance ([`Stance`]), and small helpers for drawing variations.

pub(crate) mod bending;
pub(crate) mod exercise;
pub(crate) mod free;
pub(crate) mod gesture;
pub(crate) mod kneeling;
pub(crate) mod layered;
pub(crate) mod locomotion;
pub(crate) mod sitting;
pub(crate) mod standing;

use glam::DVec3;

use dihgen_types::rng::Rng;

use super::curves::{Curve, Noise};
use super::library::STATIC;
use super::rig::{contact, Base, LegGoal, Rig};
use super::skeleton::{rxd, ryd, rzd, v, SIGN};
use super::upper::Additive;

/// `p` with its x mirrored for `side` (targets are written for the left side).
pub(crate) fn mx(p: DVec3, side: usize) -> DVec3 {
    v(SIGN[side] * p.x, p.y, p.z)
}

/// A uniform draw rounded to `step`.
pub(crate) fn draw(rng: &mut Rng, lo: f64, hi: f64, step: f64) -> f64 {
    ((rng.uniform(lo, hi) / step).round() * step).clamp(lo.min(hi), lo.max(hi))
}

/// 0 or 1 with equal odds (a side).
pub(crate) fn side(rng: &mut Rng) -> usize {
    rng.below(2) as usize
}

/// True with probability `p`.
pub(crate) fn chance(rng: &mut Rng, p: f64) -> bool {
    rng.f64() < p
}

/// One of `items`.
pub(crate) fn pick<T: Copy>(rng: &mut Rng, items: &[T]) -> T {
    items[rng.below(items.len() as u64) as usize]
}

/// Name of a side in the parameters.
pub(crate) fn side_name(s: usize) -> &'static str {
    ["left", "right"][s]
}

/// Heel raise (degrees of foot pitch) up to which the heel still counts as on the floor (it is
/// then less than 1 cm up).
pub(crate) const HEEL_DOWN_DEG: f64 = 2.5;

/// Standing on both feet planted on the floor: weight shifts between them, the hips lowered
/// (knees bent), the pelvis tilted and turned, heels raised (on the toes), and the centre of
/// mass kept over a point between the feet that follows the weight shift.
#[derive(Debug, Clone)]
pub(crate) struct Stance {
    pub prints: [DVec3; 2],
    pub yaw: [f64; 2],
    pub heading: f64,
    /// Weight shift: −1 on the right foot … +1 on the left foot.
    pub shift: Curve,
    /// Hip centre lowered below the straight-leg height, metres.
    pub lower: Curve,
    /// Pelvis anterior tilt, rotation (left +) and extra list (left side up +), degrees.
    pub tilt: Curve,
    pub turn: Curve,
    pub list: Curve,
    /// Heel raise of each foot, degrees of foot pitch.
    pub heel: [Curve; 2],
    /// Centre-of-mass target ahead of the ankles, metres.
    pub com_fwd: Curve,
    /// Postural sway of the centre-of-mass target (lateral, fore-aft), metres.
    pub sway: [Noise; 2],
    /// Whether frames count as static standing (balance checked).
    pub is_static: bool,
    /// Most ankle dorsiflexion before the heels rise, degrees.
    pub dorsi_max: f64,
}

impl Stance {
    /// Feet `width` apart (ankle to ankle) with `toe_out` degrees, one foot `stagger` metres
    /// ahead of the other (left +), facing `heading` from `centre`.
    pub fn new(
        rng: &mut Rng,
        centre: DVec3,
        heading: f64,
        width: f64,
        toe_out: f64,
        stagger: f64,
    ) -> Stance {
        let h = ryd(heading);
        let prints = [
            centre + h * v(0.5 * width, 0.0, 0.5 * stagger),
            centre + h * v(-0.5 * width, 0.0, -0.5 * stagger),
        ];
        Stance {
            prints,
            yaw: [heading + toe_out, heading - toe_out],
            heading,
            shift: Curve::constant(0.0),
            lower: Curve::constant(0.0),
            tilt: Curve::constant(5.0),
            turn: Curve::constant(0.0),
            list: Curve::constant(0.0),
            heel: [Curve::constant(0.0), Curve::constant(0.0)],
            com_fwd: Curve::constant(0.04),
            sway: [
                Noise::new(rng, 0.006, 0.08, 0.4, 3),
                Noise::new(rng, 0.005, 0.08, 0.4, 3),
            ],
            is_static: true,
            dorsi_max: 17.0,
        }
    }

    /// Draws a standing stance for a body of scale `k`: mostly a natural one (feet 0.14–0.30 m
    /// apart), sometimes wide (up to 0.9 m) or staggered (one foot up to 0.35 m ahead).
    pub fn natural(rng: &mut Rng, k: f64, centre: DVec3, heading: f64) -> Stance {
        let (width, stagger) = match rng.below(10) {
            0..=5 => (draw(rng, 0.14, 0.30, 0.005), draw(rng, -0.08, 0.08, 0.005)),
            6 | 7 => (draw(rng, 0.30, 0.90, 0.005), draw(rng, -0.1, 0.1, 0.005)),
            _ => (
                draw(rng, 0.12, 0.30, 0.005),
                draw(rng, 0.15, 0.35, 0.005) * if chance(rng, 0.5) { 1.0 } else { -1.0 },
            ),
        };
        let toe_out = draw(rng, 0.0, 20.0, 0.5);
        Stance::new(rng, centre, heading, width * k, toe_out, stagger * k)
    }

    /// The point the centre of mass is kept over at `t` (over the balls of the feet when the
    /// heels are up).
    pub fn com_target(&self, rig: &Rig, t: f64) -> DVec3 {
        let heel = self.heel[0].at(t).min(self.heel[1].at(t));
        let on_toes =
            (heel / HEEL_DOWN_DEG).clamp(0.0, 1.0) * (rig.b.mtp_fwd + 0.025 * rig.b.scale());
        let mid = (self.prints[0] + self.prints[1]) * 0.5;
        let across = self.prints[0] - self.prints[1];
        let fwd = ryd(self.heading) * DVec3::Z;
        let side = ryd(self.heading) * DVec3::X;
        mid + across * (0.40 * self.shift.at(t).clamp(-1.0, 1.0))
            + fwd * (self.com_fwd.at(t) + on_toes + self.sway[1].at(t))
            + side * self.sway[0].at(t)
    }

    pub fn base(&self, rig: &Rig, t: f64) -> Base {
        let sh = self.shift.at(t).clamp(-1.0, 1.0);
        let pelvis = ryd(self.heading + self.turn.at(t))
            * rxd(self.tilt.at(t))
            * rzd(3.5 * sh + self.list.at(t));
        let target = self.com_target(rig, t);
        let mut contacts = if self.is_static { STATIC } else { 0 };
        let legs = [0, 1].map(|s| {
            let heel = self.heel[s].at(t).max(0.0);
            let f = rig.foot_on_floor(self.prints[s], self.yaw[s], -heel);
            contacts |= if heel > HEEL_DOWN_DEG {
                contact::BALL[s]
            } else {
                contact::BALL[s] | contact::HEEL[s]
            };
            LegGoal::support(f)
        });
        let k = rig.b.scale();
        Base {
            pelvis,
            hc: v(
                target.x,
                rig.b.hip_height() - self.lower.at(t) * k,
                target.z,
            ),
            legs,
            knee_min: 4.0,
            dorsi_max: self.dorsi_max,
            contacts,
            balance: Some(target),
            add: Additive::default(),
        }
    }
}

/// Weight-shift keys over [0, duration]: a shift every `every` seconds on average, each to a
/// random side and depth, moving over 0.6–1.2 s.
pub(crate) fn weight_shifts(rng: &mut Rng, duration: f64, every: f64, depth: f64) -> Curve {
    let mut c = Curve::default();
    let mut t = 0.0;
    let mut x = draw(rng, -depth, depth, 0.01);
    c.key(0.0, x);
    loop {
        t += rng.uniform(0.5, 1.5) * every;
        if t >= duration {
            break;
        }
        c.key(t, x);
        let d = rng.uniform(0.6, 1.2);
        x = if x.abs() > 0.3 && chance(rng, 0.6) {
            -x.signum() * rng.uniform(0.3, 1.0) * depth
        } else {
            rng.uniform(-1.0, 1.0) * depth
        };
        t += d;
        c.key(t.min(duration), x);
    }
    c
}
