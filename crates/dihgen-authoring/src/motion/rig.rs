//! A body's skeleton with the solvers that pose it: two-bone inverse kinematics for legs and
//! arms, feet placed on the floor, the hip height the legs can reach, the centre of mass and
//! balancing it over the feet.
//!
//! A frame is solved from a [`Base`] (pelvis, hip centre, leg goals: what the lower body does)
//! and an upper-body callback (spine, head and arms): the hip height is limited to what the
//! stance legs reach, the upper body is posed, the legs are solved to their goals and, when the
//! base asks for it, the hip centre is moved until the centre of mass is over the target point.

use glam::{DMat3, DQuat, DVec3};

use super::curves::{soft_min, soft_relu};
use super::skeleton::{
    fk, rxd, ryd, rzd, skeleton, v, Body, Bone, Pose, World, ARM, CLAVICLE, FINGERS, FOOT, FOREARM,
    HAND, HEAD, HIPJ, HIPS, LEG, NECK1, SIGN, SPINE, SPINE1, TOE, UPLEG,
};
use super::upper::Additive;

/// Segment masses as fractions of body mass and centre-of-mass positions as fractions of the
/// segment length from its proximal joint, after Dempster as tabulated by Winter (2009, table
/// 4.1): hand 0.006 at 0.506, forearm 0.016 at 0.430, upper arm 0.028 at 0.436, foot 0.0145 at
/// 0.50, shank 0.0465 at 0.433, thigh 0.100 at 0.433, head and neck 0.081, trunk 0.497
/// (thorax 0.216, abdomen 0.139, pelvis 0.142).
pub(crate) const MASS_HAND: f64 = 0.006;
pub(crate) const MASS_FOREARM: f64 = 0.016;
pub(crate) const MASS_UPPER_ARM: f64 = 0.028;
pub(crate) const MASS_FOOT: f64 = 0.0145;
pub(crate) const MASS_SHANK: f64 = 0.0465;
pub(crate) const MASS_THIGH: f64 = 0.100;
pub(crate) const MASS_HEAD: f64 = 0.081;
pub(crate) const MASS_THORAX: f64 = 0.216;
pub(crate) const MASS_ABDOMEN: f64 = 0.139;
pub(crate) const MASS_PELVIS: f64 = 0.142;

/// Centre of mass of a posed body from joint positions (Winter's segment table above).
pub(crate) fn centre_of_mass(b: &Body, w: &World) -> DVec3 {
    let p = &w.pos;
    let seg = |a: DVec3, c: DVec3, f: f64| a + (c - a) * f;
    let mut sum = DVec3::ZERO;
    for s in 0..2 {
        let hand_end = p[HAND[s]] + (p[FINGERS[s]] - p[HAND[s]]) * 2.0;
        sum += seg(p[HAND[s]], hand_end, 0.506) * MASS_HAND;
        sum += seg(p[FOREARM[s]], p[HAND[s]], 0.430) * MASS_FOREARM;
        sum += seg(p[ARM[s]], p[FOREARM[s]], 0.436) * MASS_UPPER_ARM;
        sum += seg(p[FOOT[s]], p[TOE[s]], 0.5) * MASS_FOOT;
        sum += seg(p[LEG[s]], p[FOOT[s]], 0.433) * MASS_SHANK;
        sum += seg(p[UPLEG[s]], p[LEG[s]], 0.433) * MASS_THIGH;
    }
    let hc = (p[UPLEG[0]] + p[UPLEG[1]]) * 0.5;
    let up = (p[SPINE1] - p[HIPS]).normalize_or_zero();
    sum += (p[HEAD] + up * 0.02 * b.scale()) * MASS_HEAD;
    sum += seg(p[SPINE], p[NECK1], 0.5) * MASS_THORAX;
    sum += seg(p[HIPS], p[SPINE], 0.5) * MASS_ABDOMEN;
    sum += seg(hc, p[HIPS], 0.5) * MASS_PELVIS;
    sum
}

/// A foot pose: ankle position, anatomical world rotation of the foot, local toe rotation.
#[derive(Debug, Clone, Copy)]
pub(crate) struct FootPose {
    pub ankle: DVec3,
    pub foot: DQuat,
    pub toe: DQuat,
}

/// What one leg is solved to: a foot pose, optionally with the knee pointing toward `pole`
/// (default: along the foot), and whether the leg limits the hip height (a supporting leg).
#[derive(Debug, Clone, Copy)]
pub(crate) struct LegGoal {
    pub foot: FootPose,
    pub pole: Option<DVec3>,
    pub support: bool,
    /// How much of the hip centre's move by the solver (lowered to the stance legs' reach,
    /// shifted for balance) a free foot follows: 0 stays where it is in the world, 1 moves with
    /// the hips (a raised leg).
    pub carry: f64,
}

impl LegGoal {
    pub fn support(foot: FootPose) -> LegGoal {
        LegGoal {
            foot,
            pole: None,
            support: true,
            carry: 0.0,
        }
    }

    pub fn free(foot: FootPose, pole: Option<DVec3>) -> LegGoal {
        LegGoal {
            foot,
            pole,
            support: false,
            carry: 0.0,
        }
    }
}

/// Contact bits of a frame: which points rest on the floor or a support.
pub(crate) mod contact {
    /// Heel and ball (toe base) of the left and right foot, the knees, the seat.
    pub const HEEL: [u8; 2] = [1, 4];
    pub const BALL: [u8; 2] = [2, 8];
    pub const KNEE: [u8; 2] = [16, 32];
    pub const SEAT: u8 = 64;
    pub const FEET: u8 = 1 | 2 | 4 | 8;
}

/// What the lower body does in one frame.
#[derive(Debug, Clone)]
pub(crate) struct Base {
    /// Pelvis orientation in the world (its heading included).
    pub pelvis: DQuat,
    /// Hip centre: horizontal position, and the wanted height (lowered to what the supporting
    /// legs reach).
    pub hc: DVec3,
    pub legs: [LegGoal; 2],
    /// Least knee flexion of a supporting leg, degrees.
    pub knee_min: f64,
    /// Most ankle dorsiflexion of a flat supporting foot (degrees); beyond it the heel rises
    /// (rolling over the ball of the foot) instead.
    pub dorsi_max: f64,
    /// Contact bits ([`contact`]).
    pub contacts: u8,
    /// Point (x, z) the centre of mass is kept over, if the pose is balanced statically.
    pub balance: Option<DVec3>,
    /// What the lower body adds to the upper body (gait arm swing, trunk counter-rotation).
    pub add: Additive,
}

/// A body, its skeleton and solvers.
pub(crate) struct Rig {
    pub b: Body,
    pub sk: Vec<Bone>,
}

fn quat_from_axes(x: DVec3, y: DVec3, z: DVec3) -> DQuat {
    DQuat::from_mat3(&DMat3::from_cols(x, y, z)).normalize()
}

/// Two-bone IK: the direction of the upper bone, the unit direction (perpendicular to it) toward
/// which the lower bone bends, and the flexion angle in degrees (0 = straight). The middle joint
/// points toward `pole`. Out-of-reach targets give the straight chain pointing at them.
pub(crate) fn two_bone(
    root: DVec3,
    target: DVec3,
    l1: f64,
    l2: f64,
    pole: DVec3,
) -> (DVec3, DVec3, f64) {
    let d = target - root;
    let dh = d.normalize();
    let dist = d
        .length()
        .clamp((l1 - l2).abs() + 1e-6, (l1 + l2) * (1.0 - 1e-9));
    let cos_inner = ((l1 * l1 + l2 * l2 - dist * dist) / (2.0 * l1 * l2)).clamp(-1.0, 1.0);
    let flex = 180.0 - cos_inner.acos().to_degrees();
    let cos_a = ((l1 * l1 + dist * dist - l2 * l2) / (2.0 * l1 * dist)).clamp(-1.0, 1.0);
    let alpha = cos_a.acos();
    let mut q = pole - pole.dot(dh) * dh;
    if q.length_squared() < 1e-12 {
        q = dh.any_orthonormal_vector();
    }
    let q = q.normalize();
    let u = dh * alpha.cos() + q * alpha.sin();
    let b = dh * alpha.sin() - q * alpha.cos();
    (u, b, flex)
}

impl Rig {
    pub fn new(b: Body) -> Rig {
        Rig {
            sk: skeleton(&b),
            b,
        }
    }

    pub fn fk(&self, p: &Pose) -> World {
        fk(&self.sk, p)
    }

    /// The pose of a foot on the floor. `print` is the floor point below the ankle of the flat
    /// foot, `yaw_deg` its heading and `pitch_deg` its pitch (positive: toes up, rolling over
    /// the heel; negative: heel up, rolling over the toe base, the toes staying flat).
    pub fn foot_on_floor(&self, print: DVec3, yaw_deg: f64, pitch_deg: f64) -> FootPose {
        let b = &self.b;
        let heading = ryd(yaw_deg);
        let foot = heading * rxd(-pitch_deg);
        let ankle = if pitch_deg >= 0.0 {
            let heel = print + heading * v(0.0, 0.0, -b.heel_back);
            heel + foot * v(0.0, b.ankle_h, b.heel_back)
        } else {
            let mtp = print + heading * v(0.0, b.mtp_h, b.mtp_fwd);
            mtp + foot * v(0.0, b.ankle_h - b.mtp_h, -b.mtp_fwd)
        };
        let toe = rxd(-soft_relu(-pitch_deg, 4.0));
        FootPose { ankle, foot, toe }
    }

    /// Hip-joint position relative to the hip centre for a pelvis orientation.
    pub fn hip_rel(&self, pelvis: DQuat, side: usize) -> DVec3 {
        pelvis * v(SIGN[side] * self.b.hip_half, 0.0, 0.0)
    }

    /// Highest hip-centre height for which the leg still reaches `ankle` with the knee flexed
    /// at least `knee_min` degrees.
    pub fn reach_height(
        &self,
        pelvis: DQuat,
        side: usize,
        hc_xz: DVec3,
        ankle: DVec3,
        knee_min: f64,
    ) -> f64 {
        let (t, s) = (self.b.thigh, self.b.shank);
        let k = knee_min.to_radians();
        let len = (t * t + s * s + 2.0 * t * s * k.cos()).sqrt();
        let hip = hc_xz + self.hip_rel(pelvis, side);
        let horiz = ((hip.x - ankle.x).powi(2) + (hip.z - ankle.z).powi(2)).min(len * len * 0.99);
        ankle.y - self.hip_rel(pelvis, side).y + (len * len - horiz).sqrt()
    }

    /// Root position that puts the hip centre (midpoint of the hip joints) at `hc`.
    pub fn root_from_hip_centre(&self, pelvis: DQuat, hc: DVec3) -> DVec3 {
        hc - pelvis * v(0.0, -self.b.hip_down, self.b.hip_fwd)
    }

    /// Hip centre of a pose.
    pub fn hip_centre(&self, p: &Pose) -> DVec3 {
        p.root + p.rot[HIPS] * v(0.0, -self.b.hip_down, self.b.hip_fwd)
    }

    /// Solves one leg to its goal (the knee pointing along the foot unless a pole is given).
    pub fn leg_ik(&self, pose: &mut Pose, side: usize, goal: &LegGoal) {
        let w = self.fk(pose);
        let hip = w.pos[UPLEG[side]];
        let pelvis = w.rot[HIPJ[side]];
        let f = &goal.foot;
        let pole = goal.pole.unwrap_or(f.foot * DVec3::Z);
        let (u, b, flex) = two_bone(hip, f.ankle, self.b.thigh, self.b.shank, pole);
        let y = -u;
        let z = -b;
        let thigh = quat_from_axes(y.cross(z), y, z);
        pose.rot[UPLEG[side]] = pelvis.inverse() * thigh;
        pose.rot[LEG[side]] = rxd(flex);
        let shank = thigh * rxd(flex);
        pose.rot[FOOT[side]] = (shank.inverse() * f.foot).normalize();
        pose.rot[TOE[side]] = f.toe;
    }

    /// Solves one arm so that its wrist reaches `target`, the elbow pointing toward `pole`.
    pub fn arm_ik(&self, pose: &mut Pose, side: usize, target: DVec3, pole: DVec3) {
        let w = self.fk(pose);
        let shoulder = w.pos[ARM[side]];
        let parent = w.rot[CLAVICLE[side]];
        let s = SIGN[side];
        let (u, b, flex) = two_bone(shoulder, target, self.b.upper_arm, self.b.forearm, pole);
        let x = s * u;
        let z = b;
        let y = z.cross(x);
        pose.rot[ARM[side]] = parent.inverse() * quat_from_axes(x, y, z);
        pose.rot[FOREARM[side]] = ryd(-s * flex);
    }

    /// Swings an arm out or in (3° at a time, up to 45°) while it would pass more
    /// than 4 mm into the thighs or pelvis: a hand brushes past the body, it does not go in.
    fn keep_arms_off_legs(&self, p: &mut Pose) {
        for s in 0..2 {
            for _ in 0..15 {
                let w = self.fk(p);
                let (now, legs) = super::plausibility::arm_overlap(&self.b, &w, s);
                if legs < 0.004 * self.b.scale() {
                    break;
                }
                // Away from the body (abduction) or toward it, whichever leaves less overlap.
                let mut best = (now, None);
                for deg in [3.0, -3.0] {
                    let mut q = p.clone();
                    q.rot[ARM[s]] = rzd(SIGN[s] * deg) * p.rot[ARM[s]];
                    let o = super::plausibility::arm_overlap(&self.b, &self.fk(&q), s);
                    let o = o.0 + o.1.max(0.0) * 1e-3;
                    if o < best.0 || best.1.is_none() && deg > 0.0 {
                        best = (o, Some(q.rot[ARM[s]]));
                    }
                }
                if let Some(r) = best.1 {
                    p.rot[ARM[s]] = r;
                }
            }
        }
    }

    /// Raises the heel of a planted flat foot (pivoting about the ball) when the ankle would
    /// dorsiflex more than `base.dorsi_max`, clearing the heel contact once it is off the floor.
    fn limit_dorsiflexion(&self, p: &mut Pose, s: usize, g: &LegGoal, base: &mut Base) {
        for _ in 0..3 {
            let w = self.fk(p);
            let q = (w.rot[LEG[s]].inverse() * w.rot[FOOT[s]]).normalize();
            let f = q * DVec3::Z;
            let dorsi = f.y.atan2(f.z).to_degrees();
            if dorsi <= base.dorsi_max {
                return;
            }
            let mtp = w.pos[TOE[s]];
            let extra = rxd(dorsi - base.dorsi_max + 0.5);
            let foot = (w.rot[FOOT[s]] * extra).normalize();
            let b = &self.b;
            let goal = LegGoal {
                foot: FootPose {
                    ankle: mtp + foot * v(0.0, b.ankle_h - b.mtp_h, -b.mtp_fwd),
                    foot,
                    toe: (p.rot[TOE[s]] * extra.inverse()).normalize(),
                },
                ..*g
            };
            self.leg_ik(p, s, &goal);
            let heel = self.fk(p).pos[FOOT[s]] + foot * v(0.0, -b.ankle_h, -b.heel_back);
            if heel.y > 0.008 * b.scale() {
                base.contacts &= !contact::HEEL[s];
                base.contacts |= contact::BALL[s];
            }
        }
    }

    /// Keeps the ankle of a foot in the air within 15° dorsiflexion and 45° plantar flexion.
    fn limit_free_ankle(&self, p: &mut Pose, s: usize) {
        let f = p.rot[FOOT[s]] * DVec3::Z;
        let pitch = f.y.atan2(f.z).to_degrees();
        if pitch > 15.0 {
            p.rot[FOOT[s]] *= rxd(pitch - 15.0);
        } else if pitch < -45.0 {
            p.rot[FOOT[s]] *= rxd(pitch + 45.0);
        }
    }

    /// Raises the ankle goal of a raised foot until its heel, ball and toes are 1.2 cm above
    /// the floor, solving the leg again.
    fn clear_floor(&self, p: &mut Pose, s: usize, g: &mut LegGoal) {
        use super::plausibility::{ball_point, heel_point, toe_tip};
        let clear = 0.012 * self.b.scale();
        for _ in 0..3 {
            let w = self.fk(p);
            let low = heel_point(&self.b, &w, s)
                .y
                .min(ball_point(&self.b, &w, s).y)
                .min(toe_tip(&self.b, &w, s).y);
            if low >= clear {
                return;
            }
            g.foot.ankle.y += clear - low;
            self.leg_ik(p, s, g);
            self.limit_free_ankle(p, s);
        }
    }

    /// Solves a frame: hip height limited by the supporting legs, the upper body posed by
    /// `upper` (spine, head, arms; it may read the current pose), the legs solved, and the hip
    /// centre moved (up to 0.25 m) until the centre of mass is over `base.balance`.
    pub fn solve(&self, base: &mut Base, upper: &dyn Fn(&Rig, &mut Pose)) -> Pose {
        let mut p = Pose::new();
        p.rot[HIPS] = base.pelvis;
        let start = base.hc;
        let mut hc = base.hc;
        let rounds = if base.balance.is_some() { 6 } else { 1 };
        for round in 0..rounds {
            let mut limits = vec![hc.y];
            for (s, g) in base.legs.iter().enumerate() {
                if g.support {
                    let xz = v(hc.x, 0.0, hc.z);
                    limits.push(self.reach_height(base.pelvis, s, xz, g.foot.ankle, base.knee_min));
                }
            }
            let y = soft_min(&limits, 0.005 * self.b.scale());
            p.root = self.root_from_hip_centre(base.pelvis, v(hc.x, y, hc.z));
            upper(self, &mut p);
            for s in 0..2 {
                let mut g = base.legs[s];
                if !g.support && g.carry != 0.0 {
                    g.foot.ankle += (v(hc.x, y, hc.z) - start) * g.carry;
                }
                self.leg_ik(&mut p, s, &g);
                if base.contacts & (contact::HEEL[s] | contact::BALL[s]) != 0 {
                    if g.support {
                        self.limit_dorsiflexion(&mut p, s, &g, base);
                    }
                } else {
                    self.limit_free_ankle(&mut p, s);
                    if g.carry != 0.0 {
                        self.clear_floor(&mut p, s, &mut g);
                    }
                }
            }
            let Some(target) = base.balance else {
                self.keep_arms_off_legs(&mut p);
                break;
            };
            if round + 1 == rounds {
                self.keep_arms_off_legs(&mut p);
                break;
            }
            let wd = self.fk(&p);
            let com = centre_of_mass(&self.b, &wd);
            // A heel the ankle lifted: balance over the balls of the feet instead.
            let heels_up = (0..2).any(|s| {
                base.legs[s].support
                    && base.contacts & contact::HEEL[s] == 0
                    && base.contacts & contact::BALL[s] != 0
            });
            let target = if heels_up {
                let b = &self.b;
                let mut c = DVec3::ZERO;
                for s in 0..2 {
                    let f = wd.rot[FOOT[s]] * DVec3::Z;
                    c += wd.pos[TOE[s]] + v(f.x, 0.0, f.z).normalize_or_zero() * 0.02 * b.scale();
                }
                c * 0.5
            } else {
                target
            };
            let mut shift = v(target.x - com.x, 0.0, target.z - com.z) * 1.15;
            let total = v(hc.x - start.x, 0.0, hc.z - start.z) + shift;
            let max = 0.35 * self.b.scale();
            if total.length() > max {
                shift = total * (max / total.length()) - v(hc.x - start.x, 0.0, hc.z - start.z);
            }
            hc += shift;
        }
        p
    }
}

/// Least shoulder abduction (degrees) at which a hanging arm clears the hips and thighs of the
/// body (the forearm passing 0.11 m outside the hip joints, scaled), plus `extra`.
pub(crate) fn hang_abduction(b: &Body, extra: f64) -> f64 {
    let clear = b.hip_half + 0.16 * b.scale() - b.shoulder_half;
    let deg = (clear / (b.upper_arm + b.forearm))
        .clamp(-1.0, 1.0)
        .asin()
        .to_degrees();
    deg.max(2.0) + extra
}

/// Arm from anatomical angles (degrees): shoulder flexion (forward), abduction from the hanging
/// position, humeral rotation (positive: internal) and elbow flexion.
pub(crate) fn set_arm(pose: &mut Pose, side: usize, flex: f64, abd: f64, twist: f64, elbow: f64) {
    let s = SIGN[side];
    pose.rot[ARM[side]] = rxd(-flex) * rzd(-s * (90.0 - abd)) * rxd(-s * twist);
    pose.rot[FOREARM[side]] = ryd(-s * elbow);
}

/// Hand rotation at the wrist (degrees): flexion toward the palm, radial deviation toward the
/// thumb, pronation of the forearm (the palm turning down from the neutral thumb-up position).
pub(crate) fn hand_rot(side: usize, flex: f64, dev: f64, pron: f64) -> DQuat {
    let s = SIGN[side];
    rxd(s * pron) * rzd(-s * flex) * ryd(-s * dev)
}

/// Finger flexion (degrees) at the finger base.
pub(crate) fn finger_rot(side: usize, flex: f64) -> DQuat {
    rzd(-SIGN[side] * flex)
}

#[cfg(test)]
mod tests {
    use super::super::skeleton::REF_HEIGHT;
    use super::*;

    #[test]
    fn two_bone_reaches_target_and_bends_away_from_pole() {
        let root = v(0.1, 1.0, 0.0);
        let target = v(0.0, 0.3, 0.2);
        let (u, b, flex) = two_bone(root, target, 0.45, 0.4, DVec3::Z);
        let mid = root + u * 0.45;
        let lower = (u * flex.to_radians().cos() + b * flex.to_radians().sin()) * 0.4;
        assert!((mid + lower - target).length() < 1e-9);
        assert!(
            mid.z > (root.z + target.z) / 2.0,
            "middle joint at the pole"
        );
        assert!(flex > 0.0 && flex < 180.0);
    }

    #[test]
    fn leg_ik_places_ankle_and_foot_and_arm_ik_the_wrist() {
        let rig = Rig::new(Body::standard(REF_HEIGHT));
        let mut p = Pose::new();
        p.rot[HIPS] = ryd(20.0) * rxd(10.0);
        p.root = v(0.0, 0.95, 0.0);
        let f = rig.foot_on_floor(v(0.1, 0.0, 0.2), 25.0, -20.0);
        rig.leg_ik(&mut p, 0, &LegGoal::support(f));
        let w = rig.fk(&p);
        assert!((w.pos[FOOT[0]] - f.ankle).length() < 1e-9);
        assert!(w.rot[FOOT[0]].angle_between(f.foot) < 1e-9);
        let mtp = v(0.1, 0.0, 0.2) + ryd(25.0) * v(0.0, rig.b.mtp_h, rig.b.mtp_fwd);
        assert!((w.pos[TOE[0]] - mtp).length() < 1e-9);
        let target = w.pos[SPINE1] + v(-0.1, 0.1, 0.35);
        rig.arm_ik(&mut p, 0, target, v(1.0, -1.0, 0.0));
        assert!((rig.fk(&p).pos[HAND[0]] - target).length() < 1e-9);
    }

    #[test]
    fn standing_centre_of_mass_is_between_the_feet_at_hip_height() {
        let rig = Rig::new(Body::standard(REF_HEIGHT));
        let mut p = Pose::new();
        p.root = v(0.0, rig.b.hip_down + rig.b.hip_height(), 0.0);
        let com = centre_of_mass(&rig.b, &rig.fk(&p));
        // Standing straight in the T-pose: about 0.55 H high (Winter: 0.55–0.57 H).
        assert!(com.x.abs() < 1e-9, "{com}");
        assert!(
            (com.y / REF_HEIGHT - 0.56).abs() < 0.03,
            "{}",
            com.y / REF_HEIGHT
        );
    }
}
