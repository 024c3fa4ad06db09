//! Seats that support a sitting person: chairs with and without armrests, stools, benches,
//! boxes and sofas, built from the same boxes and cylinders as the room furniture.
//!
//! A seat lives in its own frame: y up, the origin on the floor under the centre of the seat's
//! top, +z the way a person sitting on it faces (the front edge is at z = +depth/2, a backrest
//! at z = −depth/2), +x the sitter's left. Its size is drawn per sample, its seat height is
//! given (the caller measures it on the sitting body).

use glam::{Affine3A, Vec2, Vec3};
use serde::{Deserialize, Serialize};

use dihgen_types::rng::Rng;

use crate::mesh::Mesh;
use crate::room::uniform;

/// What kind of seat.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum SeatKind {
    /// Four legs and a backrest.
    Chair,
    /// A chair with armrests.
    Armchair,
    /// A round seat on a post, no backrest.
    Stool,
    /// A long seat on two side panels.
    Bench,
    /// A solid block.
    Box,
    /// A padded block with a backrest and arms.
    Sofa,
}

impl SeatKind {
    /// Every kind, in the order a draw picks from.
    pub const ALL: [SeatKind; 6] = [
        SeatKind::Chair,
        SeatKind::Armchair,
        SeatKind::Stool,
        SeatKind::Bench,
        SeatKind::Box,
        SeatKind::Sofa,
    ];

    /// Snake-case name, as serialized (`armchair`).
    pub fn name(self) -> &'static str {
        match self {
            SeatKind::Chair => "chair",
            SeatKind::Armchair => "armchair",
            SeatKind::Stool => "stool",
            SeatKind::Bench => "bench",
            SeatKind::Box => "box",
            SeatKind::Sofa => "sofa",
        }
    }
}

/// One seat: its kind and size, meters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Seat {
    pub kind: SeatKind,
    /// Extent along x (across the sitter).
    pub width: f32,
    /// Extent along z (front to back), the seat surface only.
    pub depth: f32,
    /// Height of the seat's top above the floor.
    pub seat_height: f32,
    /// Height of the highest part (the backrest's top; the seat height without one).
    pub height: f32,
}

/// Thickness of a backrest, meters.
const BACK: f32 = 0.05;
/// Width of a sofa's or armchair's arm, meters.
const ARM: f32 = 0.08;

impl Seat {
    /// A seat of a random kind and size whose top is `seat_height` above the floor.
    pub fn draw(rng: &mut Rng, seat_height: f32) -> Seat {
        let kind = SeatKind::ALL[rng.below(SeatKind::ALL.len() as u64) as usize];
        let (width, depth, back) = match kind {
            SeatKind::Chair => (uniform(rng, 0.42, 0.5), uniform(rng, 0.38, 0.46), true),
            SeatKind::Armchair => (uniform(rng, 0.6, 0.75), uniform(rng, 0.45, 0.55), true),
            SeatKind::Stool => {
                let d = uniform(rng, 0.32, 0.4);
                (d, d, false)
            }
            SeatKind::Bench => (uniform(rng, 1.0, 1.6), uniform(rng, 0.3, 0.42), false),
            SeatKind::Box => (uniform(rng, 0.4, 0.6), uniform(rng, 0.35, 0.5), false),
            SeatKind::Sofa => (uniform(rng, 0.9, 1.9), uniform(rng, 0.5, 0.6), true),
        };
        let height = if back {
            seat_height + uniform(rng, 0.35, 0.5)
        } else {
            seat_height
        };
        Seat {
            kind,
            width,
            depth,
            seat_height,
            height,
        }
    }

    /// The seat's triangles in its own frame (see the module docs).
    pub fn mesh(&self) -> Mesh {
        let mut m = Mesh::default();
        let id = Affine3A::IDENTITY;
        let (hx, hz, h) = (0.5 * self.width, 0.5 * self.depth, self.seat_height);
        let mut bx = |lo: [f32; 3], hi: [f32; 3]| {
            m.cuboid(&id, Vec3::from_array(lo), Vec3::from_array(hi));
        };
        let back = |bx: &mut dyn FnMut([f32; 3], [f32; 3]), from: f32| {
            bx([-hx, from, -hz - BACK], [hx, self.height, -hz]);
        };
        match self.kind {
            SeatKind::Chair | SeatKind::Armchair => {
                let th = 0.04f32.min(h);
                bx([-hx, h - th, -hz], [hx, h, hz]);
                let l = 0.02;
                for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                    let c = Vec3::new(sx * (hx - l), 0.0, sz * (hz - l));
                    bx([c.x - l, 0.0, c.z - l], [c.x + l, h - th, c.z + l]);
                }
                back(&mut bx, 0.0);
                if self.kind == SeatKind::Armchair {
                    let top = h + 0.22;
                    for s in [-1.0f32, 1.0] {
                        let x = s * (hx - 0.5 * ARM);
                        bx([x - 0.5 * ARM, h, -hz], [x + 0.5 * ARM, top, hz]);
                    }
                }
            }
            SeatKind::Stool => {
                let th = 0.04f32.min(h);
                m.cylinder(&id, Vec3::new(0.0, h - th, 0.0), hx, th);
                m.cylinder(&id, Vec3::ZERO, 0.035, h - th);
                m.cylinder(&id, Vec3::ZERO, 0.6 * hx, 0.02f32.min(h - th));
            }
            SeatKind::Bench => {
                let th = 0.05f32.min(h);
                bx([-hx, h - th, -hz], [hx, h, hz]);
                let p = 0.04;
                for s in [-1.0f32, 1.0] {
                    let x = s * (hx - 0.15);
                    bx([x - p, 0.0, -hz + 0.03], [x + p, h - th, hz - 0.03]);
                }
            }
            SeatKind::Box => bx([-hx, 0.0, -hz], [hx, h, hz]),
            SeatKind::Sofa => {
                bx([-hx, 0.0, -hz], [hx, h, hz]);
                back(&mut bx, 0.0);
                let top = h + 0.2;
                for s in [-1.0f32, 1.0] {
                    let x = s * (hx + 0.5 * ARM);
                    bx([x - 0.5 * ARM, 0.0, -hz - BACK], [x + 0.5 * ARM, top, hz]);
                }
            }
        }
        m
    }

    /// The corners of the seat's floor footprint in its own frame (x, z), backrest and arms
    /// included.
    pub fn footprint(&self) -> [Vec2; 4] {
        let arms = if self.kind == SeatKind::Sofa {
            ARM
        } else {
            0.0
        };
        let (hx, hz) = (0.5 * self.width + arms, 0.5 * self.depth);
        let back = if self.height > self.seat_height {
            BACK
        } else {
            0.0
        };
        [
            Vec2::new(-hx, -hz - back),
            Vec2::new(hx, -hz - back),
            Vec2::new(hx, hz),
            Vec2::new(-hx, hz),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_kind_has_its_seat_at_the_given_height_and_stays_in_its_footprint() {
        let mut rng = Rng::for_item(3, 0);
        let mut kinds = std::collections::BTreeSet::new();
        for _ in 0..200 {
            let seat = Seat::draw(&mut rng, 0.45);
            kinds.insert(format!("{:?}", seat.kind));
            let m = seat.mesh();
            assert!(m.indices.len().is_multiple_of(3) && !m.indices.is_empty());
            let top = m.positions.iter().map(|p| p.y).fold(f32::MIN, f32::max);
            let low = m.positions.iter().map(|p| p.y).fold(f32::MAX, f32::min);
            assert!((top - seat.height).abs() < 1e-5, "{seat:?}");
            assert!(low.abs() < 1e-6, "{seat:?} stands on the floor");
            // Something is at the seat height over the seat's centre...
            let at_seat = m
                .positions
                .iter()
                .any(|p| (p.y - 0.45).abs() < 1e-5 && p.x.abs() <= 0.5 * seat.width);
            assert!(at_seat, "{seat:?}");
            // ... and nothing leaves the footprint.
            let f = seat.footprint();
            for p in &m.positions {
                assert!(
                    p.x >= f[0].x - 1e-5
                        && p.x <= f[2].x + 1e-5
                        && p.z >= f[0].y - 1e-5
                        && p.z <= f[2].y + 1e-5,
                    "{seat:?}: {p}"
                );
            }
        }
        assert_eq!(kinds.len(), SeatKind::ALL.len(), "{kinds:?}");
    }
}
