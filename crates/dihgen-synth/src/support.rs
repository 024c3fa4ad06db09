//! Seats under sitting people: where a clip's seat stands for one character, measured on the
//! character's own body.
//!
//! A clip whose sidecar has a `seat` support is authored for one skeleton; retargeting scales
//! its root motion by the leg-length ratio, so the seat scales the same way: its top at the
//! sidecar's seat height times that ratio (plus the clip's grounding offset), its back edge 12 cm
//! behind the hip joint of the body in the middle of the support's frames, facing the way the
//! pelvis faces there. It then stands there for the whole clip (a person sitting down walks up
//! to it, one standing up leaves it). Supports at floor height (`kneel` with height 0) need
//! nothing. (The height is not measured on the mesh: a skirt or coat hem hangs below the
//! buttocks.)

use glam::{Mat4, Vec3};

use dihgen_scene::mesh::Mesh;
use dihgen_scene::prop::Seat;
use dihgen_types::part::Part;
use dihgen_types::rng::Rng;

use crate::character::{Character, Pose};

/// How far behind the hip joint the seat's back edge is, meters.
const BACK_GAP_M: f32 = 0.12;

/// Where the seat of a sitting pose stands, in the pose's world frame.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeatFit {
    /// Height of the seat's top.
    pub height: f32,
    /// The hip joint (`Hips`) on the floor: (x, 0, z).
    pub hips: Vec3,
    /// The horizontal direction the pelvis faces (unit).
    pub forward: Vec3,
}

/// Meters per unit of a BVH whose hip-to-ankle leg is `leg` units long: meters, centimeters,
/// inches or CMU's unit ((1/0.45) inch, that of `dihgen mocap author`), whichever makes the leg
/// closest to 0.8 m.
pub fn bvh_unit_m(leg: f32) -> f32 {
    [1.0f32, 0.01, 0.0254, 0.0254 / 0.45]
        .into_iter()
        .min_by(|a, b| {
            let e = |u: f32| (leg * u / 0.8).ln().abs();
            e(*a).total_cmp(&e(*b))
        })
        .expect("four units")
}

/// Fits a seat of top `height` under `pose` of `character`; `None` without the hip joints or
/// when the hips' sideways axis is vertical.
pub fn fit_seat(character: &Character, pose: &Pose, height: f32) -> Option<SeatFit> {
    let hips_j = character.joint_index("Hips")?;
    let left_j = character.joint_index("LeftUpLeg")?;
    let right_j = character.joint_index("RightUpLeg")?;
    let at = |j: usize| pose.joint_world[j].w_axis.truncate();
    let left = (at(left_j) - at(right_j)).with_y(0.0).try_normalize()?;
    Some(SeatFit {
        height,
        hips: at(hips_j).with_y(0.0),
        forward: left.cross(Vec3::Y).normalize(),
    })
}

/// A seat drawn for `fit` and its frame: the seat-to-world transform (see
/// `dihgen_scene::prop` for the seat's own frame).
pub fn place_seat(fit: &SeatFit, rng: &mut Rng) -> (Seat, Mat4) {
    let seat = Seat::draw(rng, fit.height);
    let centre = fit.hips + fit.forward * (0.5 * seat.depth - BACK_GAP_M);
    let yaw = fit.forward.x.atan2(fit.forward.z);
    let to_world = Mat4::from_translation(centre) * Mat4::from_rotation_y(yaw);
    (seat, to_world)
}

/// A seat's mesh in the frame `to_frame · seat-to-world` (e.g. the camera frame), with the prop
/// part id on every triangle.
pub fn seat_mesh(seat: &Seat, to_frame: Mat4) -> (Mesh, Vec<u8>) {
    let mut mesh = seat.mesh();
    for p in &mut mesh.positions {
        *p = to_frame.transform_point3(*p);
    }
    let parts = vec![Part::Prop.id(); mesh.indices.len() / 3];
    (mesh, parts)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bvh_units_are_told_by_the_leg_length() {
        assert_eq!(bvh_unit_m(0.85), 1.0);
        assert_eq!(bvh_unit_m(82.0), 0.01);
        assert_eq!(bvh_unit_m(32.0), 0.0254);
        assert_eq!(bvh_unit_m(14.7), 0.0254 / 0.45);
    }

    #[test]
    fn a_placed_seat_faces_forward_with_its_back_edge_behind_the_hips() {
        let fit = SeatFit {
            height: 0.45,
            hips: Vec3::new(1.0, 0.0, 2.0),
            forward: Vec3::X,
        };
        let (seat, to_world) = place_seat(&fit, &mut Rng::for_item(1, 2));
        // The seat's own +z (its front) points along `forward`.
        let front = to_world.transform_vector3(Vec3::Z);
        assert!((front - Vec3::X).length() < 1e-6, "{front}");
        let back_edge = to_world.transform_point3(Vec3::new(0.0, 0.0, -0.5 * seat.depth));
        assert!((back_edge - (fit.hips - Vec3::X * BACK_GAP_M)).length() < 1e-5);
        assert_eq!(seat.seat_height, 0.45);
    }
}
