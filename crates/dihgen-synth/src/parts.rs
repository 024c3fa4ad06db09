//! Which body part every triangle of a character belongs to (`dihgen_types::part`).
//!
//! A triangle's part is the region that carries most of the skinning weight of its three
//! vertices: each joint drives the region of its nearest ancestor that starts one
//! ([`joint_region`]), so fingers belong to the hand and toes to the foot. Hair is skinned to the
//! head and garments to the joints under them, so they take the part they cover. The torso and
//! pelvis are split into left and right by the side of the body's midplane (through the hips,
//! normal from the right to the left hip joint) that the triangle's bind-pose centroid lies on.

use anyhow::{anyhow, Result};
use glam::Vec3;

use dihgen_types::part::{joint_region, JointRegion, Part};

use crate::character::Character;

/// The part of every triangle of `character`, in `character.indices` order.
///
/// Needs the cgspeed joints `Hips`, `LeftUpLeg` and `RightUpLeg` (every dihgen character has
/// them; keypoint labelling needs them too). Joints above every region (a root above the hips)
/// count as pelvis.
pub fn triangle_parts(character: &Character) -> Result<Vec<u8>> {
    let joint = |name: &str| {
        character.joint_index(name).ok_or_else(|| {
            anyhow!(
                "character '{}' has no joint named '{name}', which the part map needs (dihgen \
                 characters use the CMU cgspeed joint names of MakeHuman's cmu_mb rig)",
                character.id
            )
        })
    };
    let at = |j: usize| character.skeleton.joints[j].bind_world.w_axis.truncate();
    let hips = at(joint("Hips")?);
    let left = (at(joint("LeftUpLeg")?) - at(joint("RightUpLeg")?)).normalize_or_zero();
    let regions = joint_regions(character);
    let w = &character.weights;
    let parts = character
        .indices
        .chunks_exact(3)
        .map(|t| {
            // Weight per region slot (see `slot`).
            let mut sum = [0f32; SLOTS];
            for &v in t {
                let (joints, weights) = w.influences(v as usize);
                for (&j, &wt) in joints.iter().zip(weights) {
                    sum[slot(regions[j as usize])] += wt;
                }
            }
            let best = (0..sum.len()).fold(0, |b, i| if sum[i] > sum[b] { i } else { b });
            let centroid = t
                .iter()
                .map(|&v| character.positions[v as usize])
                .sum::<Vec3>()
                / 3.0;
            let on_left = (centroid - hips).dot(left) >= 0.0;
            region_part(region_of_slot(best), on_left).id()
        })
        .collect();
    Ok(parts)
}

/// Reorders `character`'s triangles so that each part's triangles are consecutive (stable, by
/// part id) and returns their parts in the new order: renderers draw a run of one part at once.
pub fn sort_by_part(character: &mut Character) -> Result<Vec<u8>> {
    let parts = triangle_parts(character)?;
    let mut order: Vec<usize> = (0..parts.len()).collect();
    order.sort_by_key(|&t| parts[t]);
    let indices = order
        .iter()
        .flat_map(|&t| character.indices[3 * t..3 * t + 3].iter().copied())
        .collect();
    character.indices = indices;
    Ok(order.iter().map(|&t| parts[t]).collect())
}

/// The region of every joint: its own, or its nearest ancestor's (pelvis above all of them).
fn joint_regions(character: &Character) -> Vec<JointRegion> {
    let joints = &character.skeleton.joints;
    let mut out: Vec<JointRegion> = Vec::with_capacity(joints.len());
    for j in joints {
        // Parents come before their children, so the parent's region is known.
        let region = joint_region(&j.name)
            .or_else(|| j.parent.map(|p| out[p]))
            .unwrap_or(JointRegion::Pelvis);
        out.push(region);
    }
    out
}

/// Region slots: 0 pelvis, 1 upper torso, then part id + 1 for the parts of their own.
const SLOTS: usize = Part::ALL.len() + 2;

fn slot(region: JointRegion) -> usize {
    match region {
        JointRegion::Pelvis => 0,
        JointRegion::UpperTorso => 1,
        JointRegion::Part(p) => usize::from(p.id()) + 1,
    }
}

fn region_of_slot(slot: usize) -> JointRegion {
    match slot {
        0 => JointRegion::Pelvis,
        1 => JointRegion::UpperTorso,
        s => JointRegion::Part(Part::from_id(s as u8 - 1).expect("slot of a part id")),
    }
}

fn region_part(region: JointRegion, on_left: bool) -> Part {
    match (region, on_left) {
        (JointRegion::Part(p), _) => p,
        (JointRegion::Pelvis, true) => Part::PelvisLeft,
        (JointRegion::Pelvis, false) => Part::PelvisRight,
        (JointRegion::UpperTorso, true) => Part::UpperTorsoLeft,
        (JointRegion::UpperTorso, false) => Part::UpperTorsoRight,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::character::{Joint, Skeleton, SkinWeights};
    use glam::Mat4;

    /// Hips at the origin, the hip joints at x = ±0.1 (left is +x), a left foot and toe; one
    /// triangle per vertex group.
    fn body() -> Character {
        let joint = |name: &str, parent: Option<usize>, x: f32, y: f32| Joint {
            name: name.into(),
            parent,
            bind_world: Mat4::from_translation(Vec3::new(x, y, 0.0)),
        };
        let joints = vec![
            joint("Root", None, 0.0, 0.0),
            joint("Hips", Some(0), 0.0, 1.0),
            joint("LeftUpLeg", Some(1), 0.1, 0.9),
            joint("RightUpLeg", Some(1), -0.1, 0.9),
            joint("LeftFoot", Some(2), 0.1, 0.1),
            joint("LeftToeBase", Some(4), 0.15, 0.0),
        ];
        // Triangles: 0 right of the midplane on the hips, 1 left on the hips, 2 on the left
        // thigh, 3 on the toe (a joint without a region of its own), 4 on the root.
        let centres = [-0.2f32, 0.2, 0.1, 0.1, 0.0];
        let owners = [1u16, 1, 2, 5, 0];
        let mut positions = Vec::new();
        let (mut offsets, mut js, mut ws) = (vec![0u32], Vec::new(), Vec::new());
        for (x, j) in centres.iter().zip(owners) {
            for dy in [0.0, 0.1, 0.2] {
                positions.push(Vec3::new(*x, 1.0 + dy, 0.0));
                js.push(j);
                ws.push(1.0);
                offsets.push(js.len() as u32);
            }
        }
        Character {
            id: "test".into(),
            skeleton: Skeleton { joints },
            indices: (0..positions.len() as u32).rev().collect(),
            positions,
            weights: SkinWeights {
                offsets,
                joints: js,
                weights: ws,
            },
            anchors: Vec::new(),
        }
    }

    #[test]
    fn parts_come_from_the_dominant_region_and_the_side_of_the_body() {
        let c = body();
        // Indices run backwards: triangle 0 is the root's, 4 is the right pelvis.
        let want = [
            Part::PelvisLeft, // root at x = 0 counts as pelvis, on the midplane: left
            Part::FootLeft,
            Part::ThighLeft,
            Part::PelvisLeft,
            Part::PelvisRight,
        ];
        let got = triangle_parts(&c).unwrap();
        assert_eq!(got, want.map(|p| p.id()));
    }

    #[test]
    fn sorting_groups_each_part_and_keeps_every_triangle() {
        let mut c = body();
        let before = triangle_parts(&c).unwrap();
        let parts = sort_by_part(&mut c).unwrap();
        assert!(parts.windows(2).all(|w| w[0] <= w[1]), "{parts:?}");
        assert_eq!(triangle_parts(&c).unwrap(), parts);
        let mut a = before.clone();
        a.sort();
        assert_eq!(a, parts);
    }

    #[test]
    fn a_character_without_hip_joints_is_an_error() {
        let mut c = body();
        c.skeleton.joints[2].name = "Thigh".into();
        let e = triangle_parts(&c).unwrap_err().to_string();
        assert!(e.contains("'test'") && e.contains("LeftUpLeg"), "{e}");
    }
}
