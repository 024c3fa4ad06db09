//! Linear blend skinning: pose a character's mesh, anchors and joints.

use glam::{Mat4, Vec3, Vec4};
use rayon::prelude::*;

use crate::character::{Character, Pose, Skeleton};

/// Vertices per parallel work item: large enough to amortize scheduling, small enough to
/// balance a 15k-vertex mesh over a few cores.
const CHUNK: usize = 2048;

/// Skinning matrix of every joint: `joint_world[j] * bind_world[j].inverse()`, which maps a
/// bind-pose world position attached to joint `j` to its posed world position.
///
/// Panics if `pose` does not have one transform per joint of `skeleton` (a programming error).
pub fn skinning_matrices(skeleton: &Skeleton, pose: &Pose) -> Vec<Mat4> {
    assert_eq!(
        skeleton.joints.len(),
        pose.joint_world.len(),
        "pose has {} joint transforms for a skeleton of {} joints",
        pose.joint_world.len(),
        skeleton.joints.len()
    );
    skeleton
        .joints
        .iter()
        .zip(&pose.joint_world)
        .map(|(joint, world)| *world * joint.bind_world.inverse())
        .collect()
}

/// Posed vertex positions, `post * Σ w_i M_i v` over all influences of every vertex, into
/// `out` (resized to the vertex count). `post` is an affine transform applied afterwards, e.g.
/// world-to-camera, at no extra cost; weights are expected to sum to 1, as loaded characters'
/// do.
pub fn skin(character: &Character, matrices: &[Mat4], post: Mat4, out: &mut Vec<Vec3>) {
    let fused: Vec<Mat4> = matrices.iter().map(|m| post * *m).collect();
    let weights = &character.weights;
    out.resize(character.positions.len(), Vec3::ZERO);
    out.par_chunks_mut(CHUNK)
        .zip(character.positions.par_chunks(CHUNK))
        .enumerate()
        .for_each(|(chunk, (dst, src))| {
            let first = chunk * CHUNK;
            for (k, (d, v)) in dst.iter_mut().zip(src).enumerate() {
                let (joints, ws) = weights.influences(first + k);
                let p = v.extend(1.0);
                let mut acc = Vec4::ZERO;
                for (&j, &w) in joints.iter().zip(ws) {
                    acc += fused[j as usize] * (p * w);
                }
                *d = acc.truncate();
            }
        });
}

/// Posed world positions of the character's anchors, in `character.anchors` order.
pub fn anchor_positions(character: &Character, matrices: &[Mat4]) -> Vec<Vec3> {
    character
        .anchors
        .iter()
        .map(|a| matrices[a.joint].transform_point3(a.bind_position))
        .collect()
}

/// World position of every joint's origin in `pose`.
pub fn joint_positions(pose: &Pose) -> Vec<Vec3> {
    pose.joint_world
        .iter()
        .map(|m| m.w_axis.truncate())
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::character::{Anchor, Joint, SkinWeights};

    /// Two joints: a root at the origin and a child one unit up the y axis.
    fn two_bones() -> Character {
        let bind = [Mat4::IDENTITY, Mat4::from_translation(Vec3::Y)];
        Character {
            id: "two_bones".into(),
            skeleton: Skeleton {
                joints: (0..2usize)
                    .map(|j| Joint {
                        name: format!("j{j}"),
                        parent: j.checked_sub(1),
                        bind_world: bind[j],
                    })
                    .collect(),
            },
            positions: vec![Vec3::new(1.0, 0.0, 0.0), Vec3::new(1.0, 2.0, 0.0)],
            indices: vec![],
            weights: SkinWeights {
                offsets: vec![0, 1, 3],
                joints: vec![0, 0, 1],
                weights: vec![1.0, 0.5, 0.5],
            },
            anchors: vec![Anchor {
                name: "tip".into(),
                joint: 1,
                bind_position: Vec3::new(0.0, 2.0, 0.0),
            }],
        }
    }

    #[test]
    fn translated_child_moves_half_weighted_vertex_by_half() {
        let c = two_bones();
        let pose = Pose {
            joint_world: vec![
                Mat4::IDENTITY,
                Mat4::from_translation(Vec3::new(0.0, 1.0, 4.0)),
            ],
        };
        let m = skinning_matrices(&c.skeleton, &pose);
        let mut out = Vec::new();
        skin(&c, &m, Mat4::from_translation(Vec3::X), &mut out);
        assert_eq!(
            out,
            vec![Vec3::new(2.0, 0.0, 0.0), Vec3::new(2.0, 2.0, 2.0)]
        );
        assert_eq!(anchor_positions(&c, &m), vec![Vec3::new(0.0, 2.0, 4.0)]);
        assert_eq!(
            joint_positions(&pose),
            vec![Vec3::ZERO, Vec3::new(0.0, 1.0, 4.0)]
        );
    }

    #[test]
    #[should_panic(expected = "pose has 1 joint transforms for a skeleton of 2 joints")]
    fn pose_of_wrong_size_is_rejected() {
        let pose = Pose {
            joint_world: vec![Mat4::IDENTITY],
        };
        skinning_matrices(&two_bones().skeleton, &pose);
    }
}
