//! Whether a character can stand for a person: a file can be valid glTF and still not be a body
//! (one vertex at 3e38, a hand joint a metre from the hand, Left and Right swapped in the joint
//! names), and such a character silently draws spikes into depth and mask or labels the wrong
//! side. [`check_body`] refuses it, naming the joint, anchor or vertex.
//!
//! In the bind pose:
//! - the mesh is [`HEIGHT_M`] tall and at most [`WIDTH_M`] wide and deep;
//! - every keypoint site (the joints and anchors of [`crate::rig::SITES`]) is inside the mesh
//!   (the mesh lies around it in at least 5 of the 6 axis directions) or within [`NEAR_M`] of a
//!   vertex;
//! - every `Left…` keypoint lies on the body's left of its `Right…` counterpart, the left taken
//!   from the body itself: up from the hips' centre to the neck, forward from the head's centre
//!   to between the eyes.

use anyhow::{bail, Result};
use glam::Vec3;

use crate::character::{Character, Pose};
use crate::rig::{KeypointRig, Site, SITES};
use dihgen_types::label::KEYPOINTS;

/// Height of the bind-pose mesh, meters (a small child to a very tall adult in shoes and hat).
pub const HEIGHT_M: [f32; 2] = [0.5, 2.5];
/// Largest width and depth of the bind-pose mesh, meters (a tall person's arm span in a T pose).
pub const WIDTH_M: f32 = 2.5;
/// How far outside the mesh a keypoint site may lie, meters.
pub const NEAR_M: f32 = 0.05;

/// The joint or anchor names of a keypoint's site, for messages.
fn site_name(site: &Site) -> String {
    match site {
        Site::Joint(j) => format!("joint {j}"),
        Site::Anchor(a) => format!("anchor {a}"),
        Site::Between(j, a) => format!("joint {j} and anchor {a}"),
    }
}

/// Checks that `character` is a plausible human body (see the module documentation); every
/// problem found is listed.
pub fn check_body(character: &Character) -> Result<()> {
    let rig = KeypointRig::new(character)?;
    let sites = rig.world_positions(&Pose::bind(&character.skeleton));
    let mut problems = Vec::new();
    let positions = &character.positions;
    if positions.is_empty() {
        bail!("character '{}' has no vertices", character.id);
    }
    let (lo, hi) = positions
        .iter()
        .fold((Vec3::INFINITY, Vec3::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(*p), hi.max(*p))
        });
    let size = hi - lo;
    if !(HEIGHT_M[0]..=HEIGHT_M[1]).contains(&size.y) || size.x > WIDTH_M || size.z > WIDTH_M {
        let centre = sites.iter().copied().sum::<Vec3>() / sites.len() as f32;
        let (far, at) = positions
            .iter()
            .enumerate()
            .map(|(i, p)| (i, p.distance(centre)))
            .fold(
                (0, 0.0f32),
                |best, (i, d)| if d > best.1 { (i, d) } else { best },
            );
        problems.push(format!(
            "the bind-pose mesh is {:.3} × {:.3} × {:.3} m (x, y, z), expected a body {}–{} m \
             tall and at most {WIDTH_M} m wide and deep; vertex {far} at {:?} is {at:.3e} m from \
             the keypoints' centre",
            size.x, size.y, size.z, HEIGHT_M[0], HEIGHT_M[1], positions[far]
        ));
    } else {
        for ((site, name), p) in SITES.iter().zip(KEYPOINTS).zip(sites) {
            let around = directions_enclosed(character, p);
            if around >= 5 {
                continue;
            }
            let nearest = positions
                .iter()
                .map(|v| v.distance(p))
                .fold(f32::INFINITY, f32::min);
            if nearest > NEAR_M {
                problems.push(format!(
                    "keypoint {name} ({}) at [{:.3}, {:.3}, {:.3}] lies outside the mesh, {nearest:.3} \
                     m from its nearest vertex (expected inside the body or within {NEAR_M} m \
                     of it: a detached joint?)",
                    site_name(site),
                    p.x,
                    p.y,
                    p.z
                ));
            }
        }
    }
    problems.extend(sides(&sites));
    match problems.as_slice() {
        [] => Ok(()),
        [one] => bail!("character '{}': {one}", character.id),
        many => bail!(
            "character '{}': {} problems:\n  - {}",
            character.id,
            many.len(),
            many.join("\n  - ")
        ),
    }
}

/// In how many of the 6 axis directions (±x, ±y, ±z) a ray from `p` meets the mesh.
fn directions_enclosed(character: &Character, p: Vec3) -> usize {
    let mut hit = [[false; 2]; 3];
    let v = &character.positions;
    for tri in character.indices.chunks_exact(3) {
        let [a, b, c] = [0, 1, 2].map(|k| v[tri[k] as usize]);
        for (axis, h) in hit.iter_mut().enumerate() {
            if h[0] && h[1] {
                continue;
            }
            // The plane across the axis: coordinates (u, w); the axis coordinate is t.
            let (u, w) = ((axis + 1) % 3, (axis + 2) % 3);
            let (pa, pb, pc) = (
                [a[u] - p[u], a[w] - p[w]],
                [b[u] - p[u], b[w] - p[w]],
                [c[u] - p[u], c[w] - p[w]],
            );
            let cross = |s: [f32; 2], t: [f32; 2]| s[0] * t[1] - s[1] * t[0];
            let (e0, e1, e2) = (cross(pb, pc), cross(pc, pa), cross(pa, pb));
            let inside =
                (e0 >= 0.0 && e1 >= 0.0 && e2 >= 0.0) || (e0 <= 0.0 && e1 <= 0.0 && e2 <= 0.0);
            let area = e0 + e1 + e2;
            if !inside || area == 0.0 {
                continue;
            }
            let t = (e0 * a[axis] + e1 * b[axis] + e2 * c[axis]) / area;
            h[usize::from(t > p[axis])] = true;
        }
    }
    hit.iter().flatten().filter(|h| **h).count()
}

/// Left keypoints on the body's left of their right counterparts.
fn sides(sites: &[Vec3; 17]) -> Vec<String> {
    let at = |name: &str| {
        sites[KEYPOINTS
            .iter()
            .position(|k| *k == name)
            .expect("a keypoint name")]
    };
    let up = at("Neck") - (at("LeftHip") + at("RightHip")) * 0.5;
    let forward = (at("LeftEye") + at("RightEye")) * 0.5 - at("Head");
    let left = up.cross(forward);
    if left.length() < 1e-6 {
        return vec!["the body has no left: its neck, hips and eyes are in a line".into()];
    }
    let left = left.normalize();
    let mut out = Vec::new();
    for (i, name) in KEYPOINTS.iter().enumerate() {
        let Some(part) = name.strip_prefix("Left") else {
            continue;
        };
        let right = format!("Right{part}");
        let offset = (sites[i] - at(&right)).dot(left);
        if offset <= 0.0 {
            let j = KEYPOINTS.iter().position(|k| *k == right).expect("a pair");
            out.push(format!(
                "keypoint {name} ({}) lies {:.3} m to the body's right of {right} ({}) in the \
                 bind pose (are Left and Right swapped in the joint names?)",
                site_name(&SITES[i]),
                -offset,
                site_name(&SITES[j])
            ));
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Mat4;

    fn cast() -> Vec<Character> {
        crate::assets::characters(&[]).expect("the embedded cast")
    }

    #[test]
    fn the_embedded_cast_is_plausible() {
        for c in cast() {
            check_body(&c).unwrap();
        }
    }

    #[test]
    fn a_far_vertex_is_named() {
        let mut c = cast().swap_remove(0);
        c.positions[1234] = Vec3::new(3e38, 1.0, 0.0);
        let err = check_body(&c).unwrap_err().to_string();
        assert!(err.contains("vertex 1234 at"), "{err}");
        assert!(err.contains("expected a body 0.5–2.5 m tall"), "{err}");
    }

    #[test]
    fn a_detached_hand_joint_is_named() {
        let mut c = cast().swap_remove(0);
        let hand = c.joint_index("LeftHand").unwrap();
        let joint = &mut c.skeleton.joints[hand];
        joint.bind_world = Mat4::from_translation(Vec3::new(0.0, 0.0, 0.6)) * joint.bind_world;
        let err = check_body(&c).unwrap_err().to_string();
        assert!(
            err.contains("keypoint LeftWrist (joint LeftHand)") && err.contains("a detached joint"),
            "{err}"
        );
    }

    #[test]
    fn swapped_left_and_right_names_are_named() {
        let mut c = cast().swap_remove(0);
        let names = |c: &Character, a: &str, b: &str| {
            (c.joint_index(a).unwrap(), c.joint_index(b).unwrap())
        };
        let (l, r) = names(&c, "LeftArm", "RightArm");
        c.skeleton.joints[l].name = "RightArm".into();
        c.skeleton.joints[r].name = "LeftArm".into();
        let err = check_body(&c).unwrap_err().to_string();
        assert!(
            err.contains("keypoint LeftShoulder (joint LeftArm) lies")
                && err.contains("to the body's right of RightShoulder"),
            "{err}"
        );
        assert!(!err.contains("LeftElbow"), "only the swapped pair: {err}");
    }
}
