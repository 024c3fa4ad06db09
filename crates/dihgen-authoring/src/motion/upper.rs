//! The upper body over time: spine and neck angle curves, arm goals blended along
//! minimum-jerk profiles, rhythmic oscillations (waving), arm swing, breathing and small
//! irregular movements.
//!
//! Angles are anatomical and in degrees: spine flexion (forward +), lateral bend (left +) and
//! axial rotation (left +) in total over LowerBack, Spine and Spine1 (0.35, 0.35, 0.30 of it);
//! neck flexion (looking down +), rotation (left +) and lateral bend (left ear down +) over
//! Neck, Neck1 and Head (0.3, 0.3, 0.4).

use glam::{DQuat, DVec3};

use dihgen_types::rng::Rng;

use super::curves::{ramp, Curve, Noise};
use super::rig::{finger_rot, hand_rot, set_arm, Rig};
use super::skeleton::{
    rxd, ryd, rzd, Pose, ARM, CLAVICLE, FINGERS, FOREARM, HAND, HEAD, HIPS, LOWERBACK, NECK, NECK1,
    SIGN, SPINE, SPINE1,
};

/// Where an arm's wrist goes.
#[derive(Debug, Clone, Copy)]
pub(crate) enum Reach {
    /// Shoulder flexion, abduction, humeral rotation (internal +) and elbow flexion.
    Angles([f64; 4]),
    /// Wrist target and elbow pole direction in the chest (Spine1) frame, metres from Spine1.
    Chest(DVec3, DVec3),
    /// Wrist target in the head frame (metres from the Head joint), elbow pole in the chest
    /// frame: a hand at the ear, chin or face.
    Head(DVec3, DVec3),
    /// Wrist target relative to the hip centre in the pelvis frame, elbow pole in the chest
    /// frame: hands on the hips, in pockets, behind the back.
    Pelvis(DVec3, DVec3),
    /// Wrist target and elbow pole direction in the world.
    World(DVec3, DVec3),
    /// The arm hanging with gravity whatever the trunk does: the wrist below the shoulder in
    /// the world, `forward` metres toward the body heading, the elbow flexed by `elbow`°.
    Hang { forward: f64, out: f64, elbow: f64 },
}

/// One arm posture: the reach plus wrist flexion (palmar +) and radial deviation, forearm
/// pronation, finger flexion and clavicle elevation and protraction.
#[derive(Debug, Clone, Copy)]
pub(crate) struct ArmGoal {
    pub reach: Reach,
    pub wrist: [f64; 2],
    pub pron: f64,
    pub fingers: f64,
    pub clav: [f64; 2],
}

impl ArmGoal {
    /// The goal moved a little: targets by up to `m` metres, angles by up to 60°·`m`/0.1.
    pub fn dither(mut self, rng: &mut Rng, m: f64) -> ArmGoal {
        let d = DVec3::new(rng.uniform(-m, m), rng.uniform(-m, m), rng.uniform(-m, m));
        self.reach = match self.reach {
            Reach::Angles(a) => {
                let k = 60.0 * m / 0.1;
                Reach::Angles([
                    a[0] + rng.uniform(-k, k),
                    (a[1] + rng.uniform(-k, k) * 0.5).max(0.0),
                    a[2] + rng.uniform(-k, k) * 0.5,
                    (a[3] + rng.uniform(-k, k)).clamp(0.0, 140.0),
                ])
            }
            Reach::Chest(t, p) => Reach::Chest(t + d, p),
            Reach::Head(t, p) => Reach::Head(t + d, p),
            Reach::Pelvis(t, p) => Reach::Pelvis(t + d, p),
            Reach::World(t, p) => Reach::World(t + d, p),
            Reach::Hang {
                forward,
                out,
                elbow,
            } => Reach::Hang {
                forward: forward + d.z,
                out: out + d.x.abs(),
                elbow,
            },
        };
        self.wrist[0] += rng.uniform(-8.0, 8.0);
        self
    }

    pub fn angles(flex: f64, abd: f64, twist: f64, elbow: f64) -> ArmGoal {
        ArmGoal {
            reach: Reach::Angles([flex, abd, twist, elbow]),
            wrist: [0.0, 0.0],
            pron: 0.0,
            fingers: 15.0,
            clav: [0.0, 0.0],
        }
    }

    pub fn chest(target: DVec3, pole: DVec3) -> ArmGoal {
        ArmGoal {
            reach: Reach::Chest(target, pole),
            ..ArmGoal::angles(0.0, 0.0, 0.0, 0.0)
        }
    }

    pub fn head(target: DVec3, pole: DVec3) -> ArmGoal {
        ArmGoal {
            reach: Reach::Head(target, pole),
            ..ArmGoal::angles(0.0, 0.0, 0.0, 0.0)
        }
    }

    pub fn pelvis(target: DVec3, pole: DVec3) -> ArmGoal {
        ArmGoal {
            reach: Reach::Pelvis(target, pole),
            ..ArmGoal::angles(0.0, 0.0, 0.0, 0.0)
        }
    }

    pub fn gravity(forward: f64, out: f64, elbow: f64) -> ArmGoal {
        ArmGoal {
            reach: Reach::Hang {
                forward,
                out,
                elbow,
            },
            ..ArmGoal::angles(0.0, 0.0, 0.0, 0.0)
        }
    }

    pub fn world(target: DVec3, pole: DVec3) -> ArmGoal {
        ArmGoal {
            reach: Reach::World(target, pole),
            ..ArmGoal::angles(0.0, 0.0, 0.0, 0.0)
        }
    }

    /// Relaxed hanging arm.
    pub fn hang() -> ArmGoal {
        ArmGoal::angles(4.0, 12.0, 5.0, 15.0)
    }

    pub fn wrist(mut self, flex: f64, dev: f64) -> ArmGoal {
        self.wrist = [flex, dev];
        self
    }

    pub fn pron(mut self, pron: f64) -> ArmGoal {
        self.pron = pron;
        self
    }

    pub fn fingers(mut self, flex: f64) -> ArmGoal {
        self.fingers = flex;
        self
    }

    pub fn clav(mut self, elevation: f64, protraction: f64) -> ArmGoal {
        self.clav = [elevation, protraction];
        self
    }
}

/// Local rotations of one arm's joints.
#[derive(Debug, Clone, Copy)]
struct ArmRot {
    clav: DQuat,
    arm: DQuat,
    fore: DQuat,
    hand: DQuat,
    fingers: DQuat,
}

impl ArmRot {
    fn slerp(&self, o: &ArmRot, w: f64) -> ArmRot {
        ArmRot {
            clav: self.clav.slerp(o.clav, w),
            arm: self.arm.slerp(o.arm, w),
            fore: self.fore.slerp(o.fore, w),
            hand: self.hand.slerp(o.hand, w),
            fingers: self.fingers.slerp(o.fingers, w),
        }
    }
}

/// A rhythmic oscillation of an arm between `t0` and `t1` (faded in and out over 0.25 s):
/// amplitudes of elbow flexion, humeral rotation, wrist flexion and deviation, shoulder
/// abduction, degrees, at `hz`.
#[derive(Debug, Clone, Copy)]
pub(crate) struct Osc {
    pub t0: f64,
    pub t1: f64,
    pub hz: f64,
    pub elbow: f64,
    pub twist: f64,
    pub wrist: [f64; 2],
    pub abd: f64,
}

/// Keyframed goals of one arm.
#[derive(Debug, Clone, Default)]
pub(crate) struct ArmTrack {
    keys: Vec<(f64, ArmGoal)>,
    pub osc: Vec<Osc>,
}

impl ArmTrack {
    pub fn new(first: ArmGoal) -> ArmTrack {
        ArmTrack {
            keys: vec![(0.0, first)],
            osc: Vec::new(),
        }
    }

    /// Moves to `g`, arriving at `t` (from the previous key's time).
    pub fn to(&mut self, t: f64, g: ArmGoal) -> &mut ArmTrack {
        debug_assert!(self.keys.last().is_none_or(|k| k.0 <= t + 1e-9));
        self.keys.push((t, g));
        self
    }

    /// Whether the track has a key at or after `t`.
    pub fn keyed_after(&self, t: f64) -> bool {
        self.keys.iter().any(|k| k.0 >= t)
    }

    /// The first goal (the rest posture).
    pub fn first(&self) -> ArmGoal {
        self.keys[0].1
    }

    /// Holds the last goal until `t`.
    pub fn hold(&mut self, t: f64) -> &mut ArmTrack {
        let last = self.keys.last().map(|k| k.1).unwrap_or_else(ArmGoal::hang);
        self.to(t, last)
    }

    /// The goals around `t` and the blend weight between them.
    fn around(&self, t: f64) -> (ArmGoal, ArmGoal, f64) {
        let first = self.keys[0];
        if t <= first.0 {
            return (first.1, first.1, 0.0);
        }
        for w in self.keys.windows(2) {
            if t < w[1].0 {
                return (w[0].1, w[1].1, ramp(t, w[0].0, w[1].0));
            }
        }
        let last = self.keys[self.keys.len() - 1].1;
        (last, last, 0.0)
    }
}

/// What the lower body adds to the upper body in a frame: arm swing (shoulder flexion),
/// spine (flexion, lateral bend, rotation) and neck angles, degrees.
#[derive(Debug, Clone, Copy, Default)]
pub(crate) struct Additive {
    pub swing: [f64; 2],
    pub spine: [f64; 3],
    pub neck: [f64; 3],
}

/// The whole upper body over time.
#[derive(Debug, Clone)]
pub(crate) struct Upper {
    pub spine: [Curve; 3],
    pub neck: [Curve; 3],
    pub arms: [ArmTrack; 2],
    /// How much of the gait's arm swing each arm takes (0 while it gestures).
    pub swing_gain: [Curve; 2],
    /// Breathing: spine extension amplitude (degrees) and rate (Hz).
    pub breath: (f64, f64),
    /// Size of each arm's irregular drift (small while a hand rests on the body).
    pub arm_noise: [Curve; 2],
    /// Irregular movements of the spine (3), neck (3) and arms (shoulder flexion, abduction).
    noise: Vec<Noise>,
}

impl Upper {
    /// Upright, arms hanging, with breathing and postural noise of the given size (1: a
    /// person standing at ease).
    pub fn new(rng: &mut Rng, noise: f64) -> Upper {
        let mut n = Vec::new();
        for amp in [1.2, 0.8, 1.2, 1.5, 3.0, 1.0, 2.5, 2.0, 2.5, 2.0] {
            n.push(Noise::new(rng, amp * noise, 0.05, 0.4, 3));
        }
        Upper {
            spine: [
                Curve::constant(1.0),
                Curve::constant(0.0),
                Curve::constant(0.0),
            ],
            neck: [
                Curve::constant(3.0),
                Curve::constant(0.0),
                Curve::constant(0.0),
            ],
            arms: [
                ArmTrack::new(ArmGoal::hang()),
                ArmTrack::new(ArmGoal::hang()),
            ],
            swing_gain: [Curve::constant(1.0), Curve::constant(1.0)],
            breath: (rng.uniform(0.6, 1.2), rng.uniform(0.2, 0.3)),
            arm_noise: [Curve::constant(1.0), Curve::constant(1.0)],
            noise: n,
        }
    }

    /// Slow wandering of the trunk and head over [0, duration]: new spine (flexion, lateral
    /// bend, rotation) and neck (flexion, rotation) targets every 0.7–1.5 s, within `amp`
    /// degrees of where they are.
    pub fn wander(&mut self, rng: &mut Rng, duration: f64, amp: [f64; 5]) {
        let mut t = 0.0;
        while t < duration {
            t += rng.uniform(0.7, 1.5);
            for (i, c) in self.spine.iter_mut().enumerate() {
                let base = c.keyed(0.0);
                c.key(t, base + rng.uniform(-amp[i], amp[i]));
            }
            for (i, c) in self.neck.iter_mut().take(2).enumerate() {
                let base = c.keyed(0.0);
                c.key(t, base + rng.uniform(-amp[3 + i], amp[3 + i]));
            }
        }
    }

    fn arm_rot(&self, rig: &Rig, pose: &mut Pose, side: usize, g: &ArmGoal) -> ArmRot {
        let s = SIGN[side];
        pose.rot[CLAVICLE[side]] = rzd(s * g.clav[0]) * ryd(-s * g.clav[1]);
        match g.reach {
            Reach::Angles([flex, abd, twist, elbow]) => {
                set_arm(pose, side, flex, abd, twist, elbow)
            }
            Reach::Hang {
                forward,
                out,
                elbow,
            } => {
                let w = rig.fk(pose);
                let fwd = w.rot[HIPS] * DVec3::Z;
                let fwd = DVec3::new(fwd.x, 0.0, fwd.z).normalize_or_zero();
                let lat = DVec3::Y.cross(fwd) * s;
                let e = elbow.to_radians();
                let (l1, l2) = (rig.b.upper_arm, rig.b.forearm);
                let reach = (l1 * l1 + l2 * l2 + 2.0 * l1 * l2 * e.cos()).sqrt();
                let target = w.pos[ARM[side]] - DVec3::Y * reach + fwd * forward + lat * out;
                rig.arm_ik(pose, side, target, -fwd + lat * 0.3);
            }
            Reach::Chest(target, pole)
            | Reach::Head(target, pole)
            | Reach::Pelvis(target, pole)
            | Reach::World(target, pole) => {
                let w = rig.fk(pose);
                let c = w.rot[SPINE1];
                let (target, pole) = match g.reach {
                    Reach::Chest(..) => (w.pos[SPINE1] + c * target, c * pole),
                    Reach::Head(..) => (w.pos[HEAD] + w.rot[HEAD] * target, c * pole),
                    Reach::Pelvis(..) => (rig.hip_centre(pose) + w.rot[HIPS] * target, c * pole),
                    _ => (target, pole),
                };
                // The scapula rotates upward with the raised arm (about 1° per 2° of humeral
                // elevation above 60°; Inman et al., J. Bone Joint Surg. 26, 1944).
                let dir = (target - w.pos[ARM[side]]).normalize_or_zero();
                let chest_up = w.rot[SPINE1] * DVec3::Y;
                let elev = (-dir.dot(chest_up)).clamp(-1.0, 1.0).acos().to_degrees();
                let extra = 0.35 * (elev - 60.0).max(0.0);
                pose.rot[CLAVICLE[side]] = rzd(s * (g.clav[0] + extra)) * ryd(-s * g.clav[1]);
                rig.arm_ik(pose, side, target, pole);
            }
        }
        ArmRot {
            clav: pose.rot[CLAVICLE[side]],
            arm: pose.rot[ARM[side]],
            fore: pose.rot[FOREARM[side]],
            hand: hand_rot(side, g.wrist[0], g.wrist[1], g.pron),
            fingers: finger_rot(side, g.fingers),
        }
    }

    /// Poses spine, neck and arms at time `t`, adding what the lower body drives (`add`).
    pub fn apply(&self, rig: &Rig, pose: &mut Pose, t: f64, add: &Additive) {
        let n = |i: usize| self.noise[i].at(t);
        let breath = self.breath.0 * (std::f64::consts::TAU * self.breath.1 * t).sin();
        // Kept inside the thoracolumbar and cervical ranges (see `plausibility`).
        let flex = (self.spine[0].at(t) + n(0) - breath + add.spine[0]).clamp(-22.0, 76.0);
        let lat = (self.spine[1].at(t) + n(1) + add.spine[1]).clamp(-32.0, 32.0);
        let twist = (self.spine[2].at(t) + n(2) + add.spine[2]).clamp(-42.0, 42.0);
        for (j, f) in [(LOWERBACK, 0.35), (SPINE, 0.35), (SPINE1, 0.30)] {
            pose.rot[j] = ryd(f * twist) * rzd(-f * lat) * rxd(f * flex);
        }
        let pitch = (self.neck[0].at(t) + n(3) + 0.5 * breath + add.neck[0]).clamp(-40.0, 40.0);
        let yaw = (self.neck[1].at(t) + n(4) + add.neck[1]).clamp(-56.0, 56.0);
        let roll = (self.neck[2].at(t) + n(5) + add.neck[2]).clamp(-40.0, 40.0);
        for (j, f) in [(NECK, 0.3), (NECK1, 0.3), (HEAD, 0.4)] {
            pose.rot[j] = ryd(f * yaw) * rzd(-f * roll) * rxd(f * pitch);
        }
        for side in 0..2 {
            let s = SIGN[side];
            let (a, b, w) = self.arms[side].around(t);
            let ra = self.arm_rot(rig, pose, side, &a);
            let r = if w > 0.0 {
                let rb = self.arm_rot(rig, pose, side, &b);
                ra.slerp(&rb, w)
            } else {
                ra
            };
            let swing = add.swing[side] * self.swing_gain[side].at(t).clamp(0.0, 1.0);
            let k = self.arm_noise[side].at(t).max(0.15);
            let drift = [k * n(6 + 2 * side), k * n(7 + 2 * side)];
            let mut arm = rxd(-(swing + drift[0])) * rzd(-s * drift[1] * 0.5) * r.arm;
            let mut fore = r.fore;
            let mut hand = r.hand;
            for o in &self.arms[side].osc {
                let env = ramp(t, o.t0, o.t0 + 0.25) * (1.0 - ramp(t, o.t1 - 0.25, o.t1));
                if env <= 0.0 {
                    continue;
                }
                let ph = (std::f64::consts::TAU * o.hz * (t - o.t0)).sin() * env;
                arm = rzd(-s * o.abd * ph) * arm * rxd(-s * o.twist * ph);
                fore *= ryd(-s * o.elbow * ph);
                hand *= hand_rot(side, o.wrist[0] * ph, o.wrist[1] * ph, 0.0);
            }
            pose.rot[CLAVICLE[side]] = r.clav;
            pose.rot[ARM[side]] = arm;
            pose.rot[FOREARM[side]] = fore;
            pose.rot[HAND[side]] = hand;
            pose.rot[FINGERS[side]] = r.fingers;
        }
    }
}
