//! Body parts: the 18-part segmentation of a person (plus the prop id), which skeleton joint
//! drives which part, and which parts each keypoint may be seen through.
//!
//! Part ids are what `<key>.parts.png` stores: 0 = no part (background), 1–18 the body parts of
//! [`Part`], 19 reserved for props. The person a pixel belongs to is given by the mask, not by
//! the part map.

use serde::{Deserialize, Serialize};

/// One body part; the discriminant is the id stored in part maps.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
#[repr(u8)]
pub enum Part {
    Head = 1,
    Neck = 2,
    UpperTorsoLeft = 3,
    UpperTorsoRight = 4,
    PelvisLeft = 5,
    PelvisRight = 6,
    UpperArmLeft = 7,
    UpperArmRight = 8,
    ForearmLeft = 9,
    ForearmRight = 10,
    HandLeft = 11,
    HandRight = 12,
    ThighLeft = 13,
    ThighRight = 14,
    ShinLeft = 15,
    ShinRight = 16,
    FootLeft = 17,
    FootRight = 18,
    /// A support or prop (chair, box); reserved for rendered props.
    Prop = 19,
}

/// Largest part id a part map may hold.
pub const MAX_PART_ID: u8 = Part::Prop as u8;

impl Part {
    /// Every part, in id order (id = index + 1).
    pub const ALL: [Part; 19] = [
        Part::Head,
        Part::Neck,
        Part::UpperTorsoLeft,
        Part::UpperTorsoRight,
        Part::PelvisLeft,
        Part::PelvisRight,
        Part::UpperArmLeft,
        Part::UpperArmRight,
        Part::ForearmLeft,
        Part::ForearmRight,
        Part::HandLeft,
        Part::HandRight,
        Part::ThighLeft,
        Part::ThighRight,
        Part::ShinLeft,
        Part::ShinRight,
        Part::FootLeft,
        Part::FootRight,
        Part::Prop,
    ];

    /// The id written into part maps.
    pub fn id(self) -> u8 {
        self as u8
    }

    /// The part with map id `id` (1–19).
    pub fn from_id(id: u8) -> Option<Part> {
        Part::ALL.get(usize::from(id).checked_sub(1)?).copied()
    }

    /// Snake-case name, as in the docs and the viewer's legend (`upper_arm_left`).
    pub fn name(self) -> &'static str {
        PART_NAMES[self as usize - 1]
    }

    /// The same part on the other side of the body (itself for head, neck and props).
    pub fn mirrored(self) -> Part {
        let id = self.id();
        if (Part::UpperTorsoLeft.id()..=Part::FootRight.id()).contains(&id) {
            // Left parts have odd ids, their right counterparts the next even id.
            Part::from_id(if id % 2 == 1 { id + 1 } else { id - 1 }).expect("paired id")
        } else {
            self
        }
    }
}

const PART_NAMES: [&str; 19] = [
    "head",
    "neck",
    "upper_torso_left",
    "upper_torso_right",
    "pelvis_left",
    "pelvis_right",
    "upper_arm_left",
    "upper_arm_right",
    "forearm_left",
    "forearm_right",
    "hand_left",
    "hand_right",
    "thigh_left",
    "thigh_right",
    "shin_left",
    "shin_right",
    "foot_left",
    "foot_right",
    "prop",
];

/// A part-map id with left and right swapped (for horizontal flips); 0 and unknown ids stay.
pub fn mirrored_id(id: u8) -> u8 {
    Part::from_id(id).map_or(id, |p| p.mirrored().id())
}

/// What a skeleton joint drives, before the torso is split into left and right.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum JointRegion {
    /// A part of its own (head, neck, a limb segment).
    Part(Part),
    /// The upper torso (chest, shoulders, upper back): left or right by the side of the body.
    UpperTorso,
    /// The pelvis: left or right by the side of the body.
    Pelvis,
}

/// The region that the CMU cgspeed joint `name` (MakeHuman's `cmu_mb` rig) drives, for the
/// joints that start a region; `None` for joints that belong to their parent's region (fingers,
/// toes, roll bones).
///
/// `LeftShoulder` is cgspeed's clavicle and belongs to the upper torso; the upper arm starts at
/// `LeftArm`. `LowerBack` and the hip joints belong to the pelvis, `Spine` and `Spine1` to the
/// upper torso, `Neck1` to the neck.
pub fn joint_region(name: &str) -> Option<JointRegion> {
    use JointRegion::{Part as P, Pelvis, UpperTorso};
    Some(match name {
        "Hips" | "LowerBack" | "LHipJoint" | "RHipJoint" => Pelvis,
        "Spine" | "Spine1" | "LeftShoulder" | "RightShoulder" => UpperTorso,
        "Neck" | "Neck1" => P(Part::Neck),
        "Head" => P(Part::Head),
        "LeftArm" => P(Part::UpperArmLeft),
        "RightArm" => P(Part::UpperArmRight),
        "LeftForeArm" => P(Part::ForearmLeft),
        "RightForeArm" => P(Part::ForearmRight),
        "LeftHand" => P(Part::HandLeft),
        "RightHand" => P(Part::HandRight),
        "LeftUpLeg" => P(Part::ThighLeft),
        "RightUpLeg" => P(Part::ThighRight),
        "LeftLeg" => P(Part::ShinLeft),
        "RightLeg" => P(Part::ShinRight),
        "LeftFoot" => P(Part::FootLeft),
        "RightFoot" => P(Part::FootRight),
        _ => return None,
    })
}

/// How a keypoint's visibility is bounded in depth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Reach {
    /// A joint centre inside the body: the seen surface may lie up to the configured
    /// `visibility_tolerance` in front of it.
    Joint,
    /// A point on the surface: the seen surface may lie at most this far in front (meters).
    Surface(f32),
}

/// The visibility rule of one keypoint: the parts it may be seen through and how far in front
/// of it that surface may lie.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeenThrough {
    pub parts: &'static [Part],
    pub reach: Reach,
}

/// How far in front of an eye centre the head's surface may lie for the eye to be visible.
pub const EYE_REACH_M: f32 = 0.04;
/// How far in front of the top of the skull the head's surface (hair) may lie.
pub const HEAD_TOP_REACH_M: f32 = 0.08;

const fn joint(parts: &'static [Part]) -> SeenThrough {
    SeenThrough {
        parts,
        reach: Reach::Joint,
    }
}

/// The visibility rule of every keypoint, in `label::KEYPOINTS` order.
pub const SEEN_THROUGH: [SeenThrough; 17] = {
    use Part::*;
    [
        joint(&[Neck, Head, UpperTorsoLeft, UpperTorsoRight]),
        joint(&[Head, Neck]),
        SeenThrough {
            parts: &[Head],
            reach: Reach::Surface(HEAD_TOP_REACH_M),
        },
        joint(&[PelvisLeft, ThighLeft]),
        joint(&[ThighLeft, ShinLeft]),
        joint(&[ShinLeft, FootLeft]),
        joint(&[UpperTorsoLeft, UpperArmLeft]),
        joint(&[UpperArmLeft, ForearmLeft]),
        joint(&[ForearmLeft, HandLeft]),
        joint(&[PelvisRight, ThighRight]),
        joint(&[ThighRight, ShinRight]),
        joint(&[ShinRight, FootRight]),
        joint(&[UpperTorsoRight, UpperArmRight]),
        joint(&[UpperArmRight, ForearmRight]),
        joint(&[ForearmRight, HandRight]),
        SeenThrough {
            parts: &[Head],
            reach: Reach::Surface(EYE_REACH_M),
        },
        SeenThrough {
            parts: &[Head],
            reach: Reach::Surface(EYE_REACH_M),
        },
    ]
};

#[cfg(test)]
mod tests {
    use super::*;
    use crate::label::{mirrored, KEYPOINTS};

    #[test]
    fn ids_names_and_mirroring_agree() {
        for (i, p) in Part::ALL.iter().enumerate() {
            assert_eq!(p.id() as usize, i + 1);
            assert_eq!(Part::from_id(p.id()), Some(*p));
            assert_eq!(p.mirrored().mirrored(), *p);
            let (name, other) = (p.name(), p.mirrored().name());
            if let Some(stem) = name.strip_suffix("_left") {
                assert_eq!(other, format!("{stem}_right"));
            } else if name.ends_with("_right") {
                assert!(other.ends_with("_left"));
            } else {
                assert_eq!(other, name);
            }
        }
        assert_eq!(Part::from_id(0), None);
        assert_eq!(Part::from_id(20), None);
        assert_eq!(mirrored_id(0), 0);
        assert_eq!(mirrored_id(Part::HandLeft.id()), Part::HandRight.id());
    }

    #[test]
    fn a_mirrored_keypoint_is_seen_through_the_mirrored_parts() {
        for (k, rule) in SEEN_THROUGH.iter().enumerate() {
            let m = &SEEN_THROUGH[mirrored(k)];
            let mut flipped: Vec<u8> = rule.parts.iter().map(|p| p.mirrored().id()).collect();
            let mut theirs: Vec<u8> = m.parts.iter().map(|p| p.id()).collect();
            flipped.sort();
            theirs.sort();
            assert_eq!(flipped, theirs, "{}", KEYPOINTS[k]);
            assert_eq!(rule.reach, m.reach);
        }
    }

    #[test]
    fn every_essential_joint_starts_a_region() {
        for j in ["Hips", "Spine1", "Neck", "Head", "LeftArm", "RightFoot"] {
            assert!(joint_region(j).is_some(), "{j}");
        }
        assert_eq!(joint_region("LeftHandIndex1"), None);
    }
}
