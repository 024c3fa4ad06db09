//! Where the 17 keypoints sit on a character, and their world positions in a pose.

use anyhow::{anyhow, Result};
use glam::{Mat4, Vec3};

use crate::character::{Character, Pose};

/// Where a keypoint sits on a character.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Site {
    /// The origin (head) of a joint.
    Joint(&'static str),
    /// A named anchor point attached to a joint.
    Anchor(&'static str),
    /// Halfway between the origin of a joint and an anchor.
    Between(&'static str, &'static str),
}

/// The one place that says where each DIH keypoint sits, in `KEYPOINTS` order.
///
/// Joint names are the CMU cgspeed names of the MakeHuman `cmu_mb` rig. The DIH shoulder, elbow
/// and wrist are the heads of the upper arm (`LeftArm`), forearm (`LeftForeArm`) and hand
/// (`LeftHand`): cgspeed's `LeftShoulder` is the clavicle. Head is the centre of the head, halfway
/// between the skull base (the `Head` joint) and the top of the skull; HeadTop and the eyes are
/// anchors that the character builder places on the mesh (top of the skull, eyeball centres).
pub(crate) const SITES: [Site; 17] = [
    Site::Joint("Neck"),
    Site::Between("Head", "HeadTop"),
    Site::Anchor("HeadTop"),
    Site::Joint("LeftUpLeg"),
    Site::Joint("LeftLeg"),
    Site::Joint("LeftFoot"),
    Site::Joint("LeftArm"),
    Site::Joint("LeftForeArm"),
    Site::Joint("LeftHand"),
    Site::Joint("RightUpLeg"),
    Site::Joint("RightLeg"),
    Site::Joint("RightFoot"),
    Site::Joint("RightArm"),
    Site::Joint("RightForeArm"),
    Site::Joint("RightHand"),
    Site::Anchor("LeftEye"),
    Site::Anchor("RightEye"),
];

#[derive(Debug, Clone, Copy)]
enum Resolved {
    Joint(usize),
    Anchor {
        joint: usize,
        bind: Vec3,
    },
    Between {
        joint: usize,
        anchor_joint: usize,
        bind: Vec3,
    },
}

/// The keypoint sites of one character, resolved to its joints and anchors.
#[derive(Debug, Clone)]
pub struct KeypointRig {
    sites: Vec<Resolved>,
    bind_inverse: Vec<Mat4>,
}

impl KeypointRig {
    /// Resolves `SITES` on a character; the error names the missing joint or anchor.
    pub fn new(character: &Character) -> Result<Self> {
        let joint = |name: &str| {
            character
                .skeleton
                .joints
                .iter()
                .position(|j| j.name == name)
                .ok_or_else(|| {
                    anyhow!(
                    "character '{}' has no joint named '{name}', which keypoint labelling needs \
                     (dihgen characters use the CMU cgspeed joint names of MakeHuman's cmu_mb rig)",
                    character.id
                )
                })
        };
        let anchor = |name: &str| {
            character
                .anchors
                .iter()
                .find(|a| a.name == name)
                .ok_or_else(|| {
                    anyhow!(
                    "character '{}' has no anchor node named '{name}' (a child node of a joint); \
                     build characters with `dihgen character build`",
                    character.id
                )
                })
        };
        let sites = SITES
            .iter()
            .map(|site| {
                Ok(match *site {
                    Site::Joint(j) => Resolved::Joint(joint(j)?),
                    Site::Anchor(a) => {
                        let a = anchor(a)?;
                        Resolved::Anchor {
                            joint: a.joint,
                            bind: a.bind_position,
                        }
                    }
                    Site::Between(j, a) => {
                        let a = anchor(a)?;
                        Resolved::Between {
                            joint: joint(j)?,
                            anchor_joint: a.joint,
                            bind: a.bind_position,
                        }
                    }
                })
            })
            .collect::<Result<Vec<_>>>()?;
        let bind_inverse = character
            .skeleton
            .joints
            .iter()
            .map(|j| j.bind_world.inverse())
            .collect();
        Ok(Self {
            sites,
            bind_inverse,
        })
    }

    /// World positions of the 17 keypoints in a pose.
    pub fn world_positions(&self, pose: &Pose) -> [Vec3; 17] {
        let joint_pos = |j: usize| pose.joint_world[j].w_axis.truncate();
        let anchor_pos = |j: usize, bind: Vec3| {
            (pose.joint_world[j] * self.bind_inverse[j]).transform_point3(bind)
        };
        let mut out = [Vec3::ZERO; 17];
        for (o, site) in out.iter_mut().zip(&self.sites) {
            *o = match *site {
                Resolved::Joint(j) => joint_pos(j),
                Resolved::Anchor { joint, bind } => anchor_pos(joint, bind),
                Resolved::Between {
                    joint,
                    anchor_joint,
                    bind,
                } => (joint_pos(joint) + anchor_pos(anchor_joint, bind)) * 0.5,
            };
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_keypoint_has_a_site() {
        assert_eq!(SITES.len(), dihgen_types::label::KEYPOINTS.len());
    }
}
