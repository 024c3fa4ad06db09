//! A rigged character: skeleton, skinned triangle mesh and keypoint anchors.
//!
//! Characters are stored as glTF 2.0 (`.glb` or `.gltf` with external buffers). All coordinates
//! are in the dihgen world convention: Y up, meters, the floor is y = 0.

use glam::{Mat4, Vec3};

/// One joint of a skeleton, in the bind (rest) pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Node name, e.g. `LeftUpLeg`.
    pub name: String,
    /// Index of the parent joint; parents always come before their children.
    pub parent: Option<usize>,
    /// Joint-to-world transform in the bind pose (the inverse of the inverse bind matrix).
    pub bind_world: Mat4,
}

/// A joint hierarchy in topological order (parents before children).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Skeleton {
    pub joints: Vec<Joint>,
}

/// Skin influences of every vertex, stored compactly (CSR): vertex `v` is influenced by
/// `joints[offsets[v]..offsets[v + 1]]` with the matching `weights`, which sum to 1.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SkinWeights {
    pub offsets: Vec<u32>,
    pub joints: Vec<u16>,
    pub weights: Vec<f32>,
}

/// A named point rigidly attached to a joint (an eye centre, the top of the head).
#[derive(Debug, Clone, PartialEq)]
pub struct Anchor {
    pub name: String,
    /// Index into `Skeleton::joints`.
    pub joint: usize,
    /// Bind-pose world position of the point.
    pub bind_position: Vec3,
}

/// A skinned character ready to be posed and rendered.
#[derive(Debug, Clone, PartialEq)]
pub struct Character {
    /// Identifier, by default the file stem (`f_avg_01`).
    pub id: String,
    pub skeleton: Skeleton,
    /// Bind-pose vertex positions in world coordinates (all primitives merged).
    pub positions: Vec<Vec3>,
    /// Triangle list indexing `positions`.
    pub indices: Vec<u32>,
    pub weights: SkinWeights,
    /// Keypoint anchors that are not joints (eyes, head top).
    pub anchors: Vec<Anchor>,
}

/// A posed skeleton: the joint-to-world transform of every joint of a `Skeleton`, index for
/// index. The skinning matrix of joint `j` is `joint_world[j] * bind_world[j].inverse()`.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    pub joint_world: Vec<Mat4>,
}
