//! Stepping: feet planted on the floor in a planned sequence (walking straight or on curves,
//! starting and stopping, side and back steps, turning on the spot), and the pelvis carried
//! over them.
//!
//! Each foot has a list of [`Plant`]s. While planted the foot rolls over the heel after touching
//! down heel first and over the toe base before lifting off (or the other way round when
//! stepping backwards), so the loaded point never slides. Between plants the ankle follows a
//! Hermite curve that leaves with the velocity the roll-off gave it and lands at rest, lifted
//! early in the swing (knee flexion in early swing). The hip centre follows the support point
//! (the loaded foot, the load passing from one foot to the other in double support) smoothed
//! with a Gaussian of 0.3 s, which gives the forward progression and the lateral sway of about
//! ±2.5 cm of normal walking; it is lowered to what the stance legs reach, which gives the
//! vertical excursion. Pelvis rotation follows the feet, its list the load; the arms swing
//! against the legs.

use glam::DVec3;

use super::curves::{ease, hermite, smooth, Sampled};
use super::rig::{contact, Base, FootPose, LegGoal, Rig};
use super::skeleton::{rxd, ryd, rzd, v, SIGN};
use super::upper::Additive;

/// A time far before or after any clip.
pub(crate) const FOREVER: f64 = 1e6;

/// One planted interval of a foot.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Plant {
    pub t_on: f64,
    pub t_off: f64,
    /// Floor point below the ankle of the flat foot.
    pub print: DVec3,
    /// Foot yaw (toe-out included) and the body heading it belongs to, degrees.
    pub yaw: f64,
    pub heading: f64,
    /// Foot pitch at touch-down and at lift-off (positive: toes up, on the heel).
    pub land: f64,
    pub off: f64,
    /// Durations of the landing roll and of the lift-off roll, seconds.
    pub roll_in: f64,
    pub roll_out: f64,
    /// Swing after this plant: apex height of the ankle lift and where in the swing it peaks.
    pub lift: f64,
    pub lift_peak: f64,
}

impl Plant {
    /// A foot standing flat from the beginning of time.
    pub fn standing(print: DVec3, yaw: f64, heading: f64) -> Plant {
        Plant {
            t_on: -FOREVER,
            t_off: FOREVER,
            print,
            yaw,
            heading,
            land: 0.0,
            off: 0.0,
            roll_in: 0.1,
            roll_out: 0.1,
            lift: 0.05,
            lift_peak: 0.4,
        }
    }

    fn pitch(&self, t: f64) -> f64 {
        let a = t - self.t_on;
        let b = self.t_off - t;
        if a < self.roll_in {
            self.land * (1.0 - ease(a / self.roll_in))
        } else if b < self.roll_out {
            let u = 1.0 - b / self.roll_out;
            self.off * hermite(0.0, 0.0, 1.0, 2.8, u)
        } else {
            0.0
        }
    }
}

/// How the pelvis and arms move over the steps.
#[derive(Debug, Clone, Copy)]
pub(crate) struct GaitStyle {
    /// Forward pelvis tilt, degrees.
    pub tilt: f64,
    /// Pelvis rotation per metre of fore-aft foot separation, degrees.
    pub yaw_gain: f64,
    /// Pelvis list at full single support, degrees.
    pub roll_gain: f64,
    /// Shoulder flexion per metre of the same-side foot behind the hip centre, degrees.
    pub arm_gain: f64,
    /// Rise of the hip centre in single support, metres.
    pub bob: f64,
    /// Lowering of the hip centre below the straight-leg height, metres.
    pub dip: f64,
    /// Least knee flexion of a stance leg, degrees.
    pub knee_min: f64,
    /// Smoothing of the support point, seconds.
    pub sigma: f64,
    /// Forward lean of the trunk, degrees.
    pub lean: f64,
}

impl GaitStyle {
    pub fn walk(speed: f64) -> GaitStyle {
        GaitStyle {
            tilt: 5.0 + 1.5 * speed,
            yaw_gain: 7.0,
            roll_gain: 3.0,
            arm_gain: 40.0,
            bob: 0.012 + 0.01 * speed,
            dip: 0.005,
            knee_min: 3.0,
            sigma: 0.3,
            lean: 1.0 + 2.0 * speed,
        }
    }

    pub fn shuffle() -> GaitStyle {
        GaitStyle {
            tilt: 5.0,
            yaw_gain: 3.0,
            roll_gain: 2.0,
            arm_gain: 12.0,
            bob: 0.004,
            dip: 0.008,
            knee_min: 4.0,
            sigma: 0.25,
            lean: 1.0,
        }
    }
}

/// A stepping sequence of both feet with the sampled hip-centre path.
pub(crate) struct Steps {
    pub feet: [Vec<Plant>; 2],
    pub style: GaitStyle,
    /// Smoothed support point (x, z), heading (x: degrees) and load (x: left, y: right).
    path: Sampled,
    heading: Sampled,
    load: Sampled,
}

/// State of one foot at a time.
struct FootState {
    pose: FootPose,
    contacts: u8,
    /// Heading of the plant it stands on (or interpolated in swing).
    heading: f64,
}

impl Steps {
    /// Prepares the sampled paths over [t0, t1].
    pub fn new(rig: &Rig, feet: [Vec<Plant>; 2], style: GaitStyle, t0: f64, t1: f64) -> Steps {
        let dt = 1.0 / 120.0;
        let n = ((t1 - t0) / dt).ceil() as usize + 2;
        let mut support = Vec::with_capacity(n);
        let mut heading = Vec::with_capacity(n);
        let mut load = Vec::with_capacity(n);
        let mut s = Steps {
            feet,
            style,
            path: Sampled {
                t0,
                dt,
                x: vec![DVec3::ZERO],
            },
            heading: Sampled {
                t0,
                dt,
                x: vec![DVec3::ZERO],
            },
            load: Sampled {
                t0,
                dt,
                x: vec![DVec3::ZERO],
            },
        };
        let mid = 0.045 * rig.b.scale();
        let mut prev_heading: Option<f64> = None;
        for i in 0..n {
            let t = t0 + i as f64 * dt;
            let w = s.weights(t);
            let mut p = DVec3::ZERO;
            let mut h = 0.0;
            for side in 0..2 {
                let st = s.foot(rig, side, t);
                let centre =
                    st.pose.ankle * DVec3::new(1.0, 0.0, 1.0) + ryd(st.heading) * v(0.0, 0.0, mid);
                p += centre * w[side];
                h += 0.5 * st.heading;
            }
            if let Some(ph) = prev_heading {
                h += 360.0 * ((ph - h) / 360.0).round();
            }
            prev_heading = Some(h);
            support.push(p);
            heading.push(v(h, 0.0, 0.0));
            load.push(v(w[0], w[1], 0.0));
        }
        s.path.x = smooth(&support, style.sigma / dt);
        s.heading.x = smooth(&heading, 0.2 / dt);
        s.load.x = smooth(&load, 0.1 / dt);
        s
    }

    /// Index of the plant a foot stands on at `t` (`Ok`) or swings toward (`Err`).
    fn plant_at(&self, side: usize, t: f64) -> Result<usize, usize> {
        let plants = &self.feet[side];
        for (k, p) in plants.iter().enumerate() {
            if t <= p.t_off {
                return if t >= p.t_on { Ok(k) } else { Err(k) };
            }
        }
        Ok(plants.len() - 1)
    }

    fn foot(&self, rig: &Rig, side: usize, t: f64) -> FootState {
        let plants = &self.feet[side];
        match self.plant_at(side, t) {
            Ok(k) => {
                let p = &plants[k];
                let pitch = p.pitch(t);
                let contacts = if pitch > 0.3 {
                    contact::HEEL[side]
                } else if pitch < -0.3 {
                    contact::BALL[side]
                } else {
                    contact::HEEL[side] | contact::BALL[side]
                };
                FootState {
                    pose: rig.foot_on_floor(p.print, p.yaw, pitch),
                    contacts,
                    heading: p.heading,
                }
            }
            Err(k) => {
                let (a, b) = (&plants[k - 1], &plants[k]);
                let span = b.t_on - a.t_off;
                let u = ((t - a.t_off) / span).clamp(0.0, 1.0);
                let h = 1e-3;
                let start = rig.foot_on_floor(a.print, a.yaw, a.off);
                let before = rig.foot_on_floor(a.print, a.yaw, a.pitch(a.t_off - h));
                let vel = (start.ankle - before.ankle) / h;
                let rate = (a.off - a.pitch(a.t_off - h)) / h;
                let end = rig.foot_on_floor(b.print, b.yaw, b.land);
                let pk = a.lift_peak;
                let e = 2.0 * (1.0 - pk) / pk;
                let lift = a.lift * (u / pk).powi(2) * ((1.0 - u) / (1.0 - pk)).max(0.0).powf(e);
                let ankle =
                    hermite(start.ankle, vel * span, end.ankle, DVec3::ZERO, u) + v(0.0, lift, 0.0);
                let pitch = hermite(a.off, rate * span, b.land, 0.0, u);
                let yaw = a.yaw + (b.yaw - a.yaw) * ease(u);
                let heading = a.heading + (b.heading - a.heading) * ease(u);
                FootState {
                    pose: FootPose {
                        ankle,
                        foot: ryd(yaw) * rxd(-pitch),
                        toe: rxd(-super::curves::soft_relu(-pitch, 4.0)),
                    },
                    contacts: 0,
                    heading,
                }
            }
        }
    }

    /// Load weights of the two feet at `t` (summing to 1; equal when both stand still).
    fn weights(&self, t: f64) -> [f64; 2] {
        let k = [self.plant_at(0, t), self.plant_at(1, t)];
        match (k[0], k[1]) {
            (Ok(a), Ok(b)) => {
                let (pa, pb) = (&self.feet[0][a], &self.feet[1][b]);
                let on = pa.t_on.max(pb.t_on);
                let off = pa.t_off.min(pb.t_off);
                let leaving = if pa.t_off <= pb.t_off { 0 } else { 1 };
                let arriving = if pa.t_on >= pb.t_on { 0 } else { 1 };
                let ramp = 0.35;
                let lw = if on <= -FOREVER / 2.0 && off >= FOREVER / 2.0 {
                    None
                } else if on <= -FOREVER / 2.0 {
                    Some((leaving, 0.5 * ease((off - t) / ramp)))
                } else if off >= FOREVER / 2.0 {
                    Some((arriving, 0.5 * ease((t - on) / ramp)))
                } else {
                    Some((leaving, 1.0 - ease((t - on) / (off - on))))
                };
                match lw {
                    None => [0.5, 0.5],
                    Some((side, w)) => {
                        let mut out = [1.0 - w, 1.0 - w];
                        out[side] = w;
                        out
                    }
                }
            }
            (Ok(_), Err(_)) => [1.0, 0.0],
            (Err(_), Ok(_)) => [0.0, 1.0],
            (Err(_), Err(_)) => [0.5, 0.5],
        }
    }

    /// The lower body at `t`.
    pub fn base(&self, rig: &Rig, t: f64) -> Base {
        let st = [self.foot(rig, 0, t), self.foot(rig, 1, t)];
        let heading = self.heading.at(t).x;
        let load = self.load.at(t);
        let hc_xz = self.path.at(t);
        let undo = ryd(-heading);
        let fwd = |p: DVec3| (undo * (p - hc_xz)).z;
        let za = [fwd(st[0].pose.ankle), fwd(st[1].pose.ankle)];
        let g = &self.style;
        let yaw = -g.yaw_gain * (za[0] - za[1]);
        let roll = g.roll_gain * (load.x - load.y);
        let pelvis = ryd(heading + yaw) * rxd(g.tilt) * rzd(roll);
        let single = (load.x - load.y).abs();
        let hc = v(
            hc_xz.x,
            rig.b.hip_height() - g.dip * rig.b.scale() + g.bob * single * rig.b.scale(),
            hc_xz.z,
        );
        let mut swing = [0.0; 2];
        for (side, z) in za.iter().enumerate() {
            swing[side] = -g.arm_gain * z;
        }
        let legs = [LegGoal::support(st[0].pose), LegGoal::support(st[1].pose)];
        Base {
            pelvis,
            hc,
            legs,
            knee_min: g.knee_min,
            dorsi_max: 17.0,
            contacts: st[0].contacts | st[1].contacts,
            balance: None,
            add: Additive {
                swing,
                spine: [g.lean, -0.3 * roll, -0.6 * yaw],
                neck: [0.0, -0.4 * yaw, 0.0],
            },
        }
    }
}

/// Gait parameters of forward walking at `speed` (m/s) for a body of height `h`: step length
/// 0.415 H √(v / 1.3) (0.72 m at 1.3 m/s for 1.75 m, about 0.45 m at 0.5 m/s and 0.85 m at
/// 1.8 m/s), stance 62 % of the cycle at 1.3 m/s, longer when slower (Murray et al., J. Bone
/// Joint Surg. 46, 1964; Grieve & Gear, Ergonomics 9, 1966).
pub(crate) struct WalkGait {
    pub step: f64,
    pub period: f64,
    pub swing: f64,
    pub strike: f64,
    pub toe_off: f64,
}

impl WalkGait {
    pub fn new(speed: f64, h: f64) -> WalkGait {
        let step = 0.415 * h * (speed / 1.3).sqrt();
        let period = step / speed;
        let stance = (0.62 + 0.075 * (1.3 - speed)).clamp(0.57, 0.70);
        let stride = 2.0 * period;
        WalkGait {
            step,
            period,
            swing: (1.0 - stance) * stride,
            strike: (15.0 * (speed / 1.3).powf(0.7)).clamp(4.0, 22.0),
            toe_off: (38.0 * (speed / 1.3).powf(0.6)).clamp(12.0, 48.0),
        }
    }
}

/// A walking path: start point, initial heading (degrees), curvature (degrees of heading per
/// metre, left +) and direction of travel relative to the facing (0 forward, 180 backward).
#[derive(Debug, Clone, Copy)]
pub(crate) struct Path {
    pub start: DVec3,
    pub heading: f64,
    pub turn_per_m: f64,
    pub travel: f64,
}

impl Path {
    /// Position and facing heading after `u` metres.
    fn at(&self, u: f64) -> (DVec3, f64) {
        let k = self.turn_per_m.to_radians();
        let h0 = (self.heading + self.travel).to_radians();
        let (x, z) = if k.abs() < 1e-9 {
            (u * h0.sin(), u * h0.cos())
        } else {
            let h1 = h0 + k * u;
            ((h0.cos() - h1.cos()) / k, (h1.sin() - h0.sin()) / k)
        };
        (
            self.start + v(x, 0.0, z),
            self.heading + self.turn_per_m * u,
        )
    }
}

/// Options of a walk.
#[derive(Debug, Clone, Copy)]
pub(crate) struct WalkPlan {
    pub speed: f64,
    pub path: Path,
    /// Full steps at cruise speed, after the starting steps and before the stopping steps.
    pub steps: usize,
    pub start: bool,
    pub stop: bool,
    /// Foot that steps first (0 left, 1 right).
    pub first: usize,
    /// Time the first step lifts off (negative for a clip that starts mid-walk).
    pub t_first: f64,
    /// Half the step width, toe-out (degrees), swing lift (m), step-length factor.
    pub half_width: f64,
    pub toe_out: f64,
    pub lift: f64,
    pub stride_k: f64,
}

/// Plans the plants of a walk; returns them and the time the walk ends (last touch-down).
pub(crate) fn plan_walk(rig: &Rig, w: &WalkPlan) -> ([Vec<Plant>; 2], f64) {
    let back = w.path.travel.abs() > 90.0;
    let g = WalkGait::new(w.speed, rig.b.height);
    let step = g.step * w.stride_k * if back { 0.7 } else { 1.0 };
    let (land, off) = if back {
        (-10.0, 8.0)
    } else {
        (g.strike, -g.toe_off)
    };
    let roll_in = if back { 0.16 } else { 0.24 * g.period };
    // Heel rocker over the first 12 % of the cycle, forefoot rocker from 30 % to toe-off.
    let roll_out = if back {
        0.14
    } else {
        (1.4 * g.period - g.swing).max(0.1)
    };
    let mut lengths: Vec<f64> = Vec::new();
    if w.start {
        lengths.extend([0.45, 0.8]);
    }
    lengths.extend(std::iter::repeat_n(1.0, w.steps));
    if w.stop {
        lengths.extend([0.75, 0.0]);
    }
    let mut feet: [Vec<Plant>; 2] = [Vec::new(), Vec::new()];
    let mut u = 0.0;
    let place = |u: f64, side: usize| -> (DVec3, f64, f64) {
        let (c, h) = w.path.at(u);
        let print = c + ryd(h) * v(SIGN[side] * w.half_width, 0.0, 0.0);
        (print, h + SIGN[side] * w.toe_out, h)
    };
    // Initial plants: side by side at the start, or mid-stride (the first foot behind).
    for side in 0..2 {
        let u0 = if w.start || side != w.first {
            0.0
        } else {
            -step
        };
        let (print, yaw, h) = place(u0, side);
        let mut p = Plant::standing(print, yaw, h);
        p.lift = w.lift;
        p.lift_peak = if back { 0.5 } else { 0.3 };
        if w.start {
            p.off = -8.0;
            p.roll_out = 0.2;
        } else {
            p.off = off;
            p.roll_out = roll_out;
        }
        feet[side].push(p);
    }
    let mut t_land = w.t_first + g.swing;
    let mut foot = w.first;
    let mut end = t_land;
    let n = lengths.len();
    for (i, k) in lengths.iter().enumerate() {
        // The stopping step closes beside the other foot.
        u += step * k;
        let (print, yaw, h) = place(u, foot);
        let last = i + 1 == n;
        let mut p = Plant {
            t_on: t_land,
            t_off: FOREVER,
            print,
            yaw,
            heading: h,
            land: if last && w.stop { land * 0.3 } else { land },
            off,
            roll_in,
            roll_out,
            lift: w.lift,
            lift_peak: if back { 0.5 } else { 0.3 },
        };
        if w.start && i == 0 {
            p.land *= 0.6;
        }
        // The previous plant of this foot lifts off one swing before this landing.
        let prev = feet[foot].last_mut().expect("initial plant");
        prev.t_off = t_land - g.swing;
        if w.stop && i + 2 >= n {
            p.off = off * 0.5;
        }
        end = t_land + p.roll_in;
        feet[foot].push(p);
        t_land += g.period;
        foot = 1 - foot;
    }
    if w.stop {
        // The feet end standing side by side.
        for plants in &mut feet {
            if let Some(p) = plants.last_mut() {
                p.t_off = FOREVER;
            }
        }
    }
    (feet, end)
}

/// Plants of side steps: `n` steps of `len` metres to the left (`dir` +1) or right (−1), each
/// followed by the other foot closing to `half_width` beside it.
#[allow(clippy::too_many_arguments)]
pub(crate) fn plan_side_steps(
    rig: &Rig,
    start: DVec3,
    heading: f64,
    dir: f64,
    len: f64,
    n: usize,
    period: f64,
    t_first: f64,
    half_width: f64,
) -> ([Vec<Plant>; 2], f64) {
    let lead = if dir > 0.0 { 0 } else { 1 };
    let mut feet: [Vec<Plant>; 2] = [Vec::new(), Vec::new()];
    let lat = ryd(heading) * DVec3::X;
    for side in 0..2 {
        let print = start + lat * (SIGN[side] * half_width);
        let mut p = Plant::standing(print, heading + SIGN[side] * 6.0, heading);
        p.lift = 0.04 * rig.b.scale();
        p.lift_peak = 0.45;
        p.off = -6.0;
        p.roll_out = 0.12;
        feet[side].push(p);
    }
    let swing = 0.55 * period;
    let mut t = t_first;
    let mut moved = 0.0;
    let mut end = t;
    for _ in 0..n {
        for (k, side) in [lead, 1 - lead].into_iter().enumerate() {
            if k == 0 {
                moved += dir * len;
            }
            let print = start + lat * (SIGN[side] * half_width + moved);
            let prev = feet[side].last_mut().expect("initial plant");
            prev.t_off = t;
            let p = Plant {
                t_on: t + swing,
                t_off: FOREVER,
                print,
                yaw: heading + SIGN[side] * 6.0,
                heading,
                land: -4.0,
                off: -6.0,
                roll_in: 0.1,
                roll_out: 0.12,
                lift: 0.04 * rig.b.scale(),
                lift_peak: 0.45,
            };
            end = p.t_on + p.roll_in;
            feet[side].push(p);
            t += period;
        }
    }
    (feet, end)
}

/// Plants of turning on the spot by `angle` degrees (left +) in steps of at most `per_step`.
#[allow(clippy::too_many_arguments)]
pub(crate) fn plan_turn(
    rig: &Rig,
    centre: DVec3,
    heading: f64,
    angle: f64,
    per_step: f64,
    period: f64,
    t_first: f64,
    half_width: f64,
) -> ([Vec<Plant>; 2], f64) {
    let mut feet: [Vec<Plant>; 2] = [Vec::new(), Vec::new()];
    let at = |h: f64, side: usize| centre + ryd(h) * v(SIGN[side] * half_width, 0.0, 0.0);
    for side in 0..2 {
        let mut p = Plant::standing(at(heading, side), heading + SIGN[side] * 6.0, heading);
        p.lift = 0.045 * rig.b.scale();
        p.lift_peak = 0.45;
        p.off = -5.0;
        p.roll_out = 0.12;
        feet[side].push(p);
    }
    let n = ((angle.abs() / per_step).ceil() as usize).max(1);
    // The foot on the side of the turn leads; the other follows to the same heading.
    let lead = if angle > 0.0 { 0 } else { 1 };
    let swing = 0.6 * period;
    let mut t = t_first;
    let mut end = t;
    for i in 0..n {
        let h = heading + angle * (i + 1) as f64 / n as f64;
        for side in [lead, 1 - lead] {
            let prev = feet[side].last_mut().expect("initial plant");
            prev.t_off = t;
            let p = Plant {
                t_on: t + swing,
                t_off: FOREVER,
                print: at(h, side),
                yaw: h + SIGN[side] * 6.0,
                heading: h,
                land: 0.0,
                off: -5.0,
                roll_in: 0.1,
                roll_out: 0.12,
                lift: 0.045 * rig.b.scale(),
                lift_peak: 0.45,
            };
            end = p.t_on + 0.1;
            feet[side].push(p);
            t += period;
        }
    }
    (feet, end)
}
