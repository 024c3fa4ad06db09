//! Procedural indoor depth backgrounds: furnished rooms seen from robot-like camera poses.
//!
//! A frame is a room (rectangular or L-shaped, 3–10 m sides, 2.4–3.2 m high) with doorways that
//! open into neighbouring spaces, windows (through which the sensor sees nothing) and wall
//! recesses, furnished with tables, chairs, shelves with books, cabinets, sofas, radiators, bins
//! and boxes built from cuboids and cylinders. Pieces never interpenetrate and leave a free
//! floor area in front of the camera where a person can stand. The camera is 0.5–1.8 m high,
//! pitched −25°..+10° (positive looks up), rolled ±3°. The scene is rendered by
//! [`SoftRenderer`]; depth beyond the maximum range (camera z) is 0.
//!
//! World frame: Y up, meters, floor y = 0. Frame `i` of a set with seed `s` depends only on
//! `(s, i)` and the options, through [`Rng::for_item`].

use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, ensure, Context, Result};
use glam::{Affine3A, Mat3, Mat4, Quat, Vec2, Vec3};
use rayon::prelude::*;

use dihgen_format::background::{
    sidecar_name, BackgroundMeta, CameraPose, FloorSidecar, RoomSummary, StandArea,
};
use dihgen_render::{MeshRef, RenderOptions, Scene, SoftRenderer};
use dihgen_types::camera::Intrinsics;
use dihgen_types::floor::FloorPlane;
use dihgen_types::rng::Rng;

use crate::mesh::Mesh;

/// Surface label of floor pixels (also in doorway thresholds, floor-level alcoves and the
/// neighbouring spaces, which share the plane y = 0).
pub const LABEL_FLOOR: u8 = 1;
/// Surface label of walls, including door and window reveals and recesses.
pub(crate) const LABEL_WALL: u8 = 2;
/// Surface label of ceilings.
pub(crate) const LABEL_CEILING: u8 = 3;
/// Surface label of furniture.
pub const LABEL_FURNITURE: u8 = 4;
/// Surface label of small objects: books, things on tables and cabinets.
pub const LABEL_CLUTTER: u8 = 5;
const LABELS: [u8; 5] = [
    LABEL_FLOOR,
    LABEL_WALL,
    LABEL_CEILING,
    LABEL_FURNITURE,
    LABEL_CLUTTER,
];

/// Generator name written into sidecars.
pub(crate) const GENERATOR: &str = "dihgen backgrounds build";

/// Settings of the room generator.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RoomOptions {
    pub intrinsics: Intrinsics,
    /// Camera z beyond which the sensor returns no data, meters.
    pub max_range_m: f32,
    /// Camera height above the floor, uniform in `[min, max]`, meters.
    pub camera_height_m: [f32; 2],
    /// Camera pitch (positive looks up), uniform in `[min, max]`, degrees; poses whose stand
    /// area would not be in view are redrawn, which favours downward pitches for high cameras.
    pub pitch_deg: [f32; 2],
    /// Camera roll, uniform in `[-roll, roll]`, degrees.
    pub roll_deg: f32,
    /// Radius of the free floor disk kept for a person in front of the camera, meters.
    pub stand_radius_m: f32,
}

impl Default for RoomOptions {
    fn default() -> Self {
        Self {
            intrinsics: Intrinsics::kinect_v2(),
            max_range_m: 8.0,
            camera_height_m: [0.5, 1.8],
            pitch_deg: [-25.0, 10.0],
            roll_deg: 3.0,
            stand_radius_m: 0.6,
        }
    }
}

/// Parses `kinect_v2`, `kinect_v1` or `fx,fy,cx,cy,w,h`.
pub fn parse_intrinsics(s: &str) -> Result<Intrinsics> {
    match s {
        "kinect_v2" | "kinect-v2" => return Ok(Intrinsics::kinect_v2()),
        "kinect_v1" | "kinect-v1" => return Ok(Intrinsics::kinect_v1()),
        _ => {}
    }
    let v: Vec<&str> = s.split(',').map(str::trim).collect();
    ensure!(
        v.len() == 6,
        "intrinsics {s:?}: expected kinect_v2, kinect_v1 or fx,fy,cx,cy,w,h (6 numbers)"
    );
    let f = |i: usize, name: &str| -> Result<f32> {
        let x: f32 = v[i]
            .parse()
            .with_context(|| format!("intrinsics {s:?}: {name} = {:?} is not a number", v[i]))?;
        ensure!(x.is_finite(), "intrinsics {s:?}: {name} is not finite");
        Ok(x)
    };
    let u = |i: usize, name: &str| -> Result<u32> {
        let x: u32 = v[i].parse().with_context(|| {
            format!(
                "intrinsics {s:?}: {name} = {:?} is not a whole number",
                v[i]
            )
        })?;
        ensure!(x > 0, "intrinsics {s:?}: {name} must be positive");
        Ok(x)
    };
    let k = Intrinsics {
        fx: f(0, "fx")?,
        fy: f(1, "fy")?,
        cx: f(2, "cx")?,
        cy: f(3, "cy")?,
        width: u(4, "w")?,
        height: u(5, "h")?,
    };
    ensure!(
        k.fx > 0.0 && k.fy > 0.0,
        "intrinsics {s:?}: fx and fy must be positive"
    );
    Ok(k)
}

/// One generated background frame.
#[derive(Debug, Clone, PartialEq)]
pub struct RoomFrame {
    /// Depth in meters (camera z), row-major, 0 = no data.
    pub depth: Vec<f32>,
    /// Surface label per pixel (`LABEL_*`), 0 where there is no data.
    pub labels: Vec<u8>,
    /// The sidecar: floor plane, camera pose, stand areas, room summary.
    pub meta: BackgroundMeta,
}

/// File name of frame `index` of a set.
pub fn frame_name(index: u64) -> String {
    format!("room-{index:05}.png")
}

/// Meshes by label (index = label − 1).
#[derive(Debug, Default, Clone)]
struct Geometry {
    meshes: [Mesh; 5],
}

impl Geometry {
    fn mesh(&mut self, label: u8) -> &mut Mesh {
        &mut self.meshes[label as usize - 1]
    }
}

/// A footprint on the floor: an oriented rectangle in the x–z plane.
#[derive(Debug, Clone, Copy)]
struct Footprint {
    centre: Vec2,
    half: Vec2,
    yaw: f32,
}

impl Footprint {
    /// Local x and z axes in world x–z coordinates.
    fn axes(&self) -> [Vec2; 2] {
        let (s, c) = self.yaw.sin_cos();
        // Rotation about +Y by yaw maps local x to (cos, −sin) and local z to (sin, cos).
        [Vec2::new(c, -s), Vec2::new(s, c)]
    }

    fn corners(&self) -> [Vec2; 4] {
        let [ax, az] = self.axes();
        let (x, z) = (ax * self.half.x, az * self.half.y);
        [
            self.centre - x - z,
            self.centre + x - z,
            self.centre + x + z,
            self.centre - x + z,
        ]
    }

    fn contains(&self, p: Vec2) -> bool {
        let [ax, az] = self.axes();
        let d = p - self.centre;
        d.dot(ax).abs() < self.half.x && d.dot(az).abs() < self.half.y
    }

    /// Separating-axis overlap test, with `gap` of clearance required.
    fn overlaps(&self, o: &Footprint, gap: f32) -> bool {
        let (a, b) = (self.corners(), o.corners());
        for axis in self.axes().into_iter().chain(o.axes()) {
            let pa = a.map(|p| p.dot(axis));
            let pb = b.map(|p| p.dot(axis));
            let (amin, amax) = (
                pa.iter().cloned().fold(f32::MAX, f32::min),
                pa.iter().cloned().fold(f32::MIN, f32::max),
            );
            let (bmin, bmax) = (
                pb.iter().cloned().fold(f32::MAX, f32::min),
                pb.iter().cloned().fold(f32::MIN, f32::max),
            );
            if amax + gap <= bmin || bmax + gap <= amin {
                return false;
            }
        }
        true
    }

    /// Smallest distance from the rectangle to the segment `p..q` (0 if they meet).
    fn distance_to_segment(&self, p: Vec2, q: Vec2) -> f32 {
        if self.contains(p) || self.contains(q) {
            return 0.0;
        }
        let c = self.corners();
        let mut d = f32::MAX;
        for i in 0..4 {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            if segments_cross(a, b, p, q) {
                return 0.0;
            }
            d = d
                .min(point_segment_distance(a, p, q))
                .min(point_segment_distance(p, a, b))
                .min(point_segment_distance(q, a, b));
        }
        d
    }

    /// Local-to-world transform of a piece standing on this footprint at height `y`.
    fn transform(&self, y: f32) -> Affine3A {
        Affine3A::from_rotation_translation(
            Quat::from_rotation_y(self.yaw),
            Vec3::new(self.centre.x, y, self.centre.y),
        )
    }
}

fn point_segment_distance(p: Vec2, a: Vec2, b: Vec2) -> f32 {
    let ab = b - a;
    let t = ((p - a).dot(ab) / ab.length_squared().max(1e-12)).clamp(0.0, 1.0);
    (a + ab * t).distance(p)
}

fn segments_cross(a: Vec2, b: Vec2, p: Vec2, q: Vec2) -> bool {
    let side = |o: Vec2, d: Vec2, x: Vec2| d.perp_dot(x - o);
    let (d1, d2) = (side(a, b - a, p), side(a, b - a, q));
    let (d3, d4) = (side(p, q - p, a), side(p, q - p, b));
    d1 * d2 < 0.0 && d3 * d4 < 0.0
}

/// An axis-aligned rectangle of floor, `lo..hi` in x–z.
#[derive(Debug, Clone, Copy)]
struct Rect {
    lo: Vec2,
    hi: Vec2,
}

impl Rect {
    fn contains(&self, p: Vec2) -> bool {
        p.x > self.lo.x && p.x < self.hi.x && p.y > self.lo.y && p.y < self.hi.y
    }

    fn overlaps(&self, o: &Rect, gap: f32) -> bool {
        self.lo.x < o.hi.x + gap
            && o.lo.x < self.hi.x + gap
            && self.lo.y < o.hi.y + gap
            && o.lo.y < self.hi.y + gap
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
enum OpeningKind {
    Door,
    Window,
    Recess { depth: f32 },
}

/// A hole in a wall: `u0..u1` along the wall, `v0..v1` in height.
#[derive(Debug, Clone, Copy)]
struct Opening {
    kind: OpeningKind,
    u0: f32,
    u1: f32,
    v0: f32,
    v1: f32,
}

/// A wall along a footprint edge `a → b`, with the room on the side of `inner`.
#[derive(Debug, Clone)]
struct Wall {
    a: Vec2,
    dir: Vec2,
    len: f32,
    inner: Vec2,
    openings: Vec<Opening>,
}

impl Wall {
    /// World point at `u` along the wall, height `v`, `out` meters behind its inner face.
    fn point(&self, u: f32, v: f32, out: f32) -> Vec3 {
        let p = self.a + self.dir * u - self.inner * out;
        Vec3::new(p.x, v, p.y)
    }
}

/// The room shell: floor polygon, floor rectangles, walls and the spaces behind doorways.
#[derive(Debug, Clone)]
struct Room {
    shape: &'static str,
    size: Vec2,
    height: f32,
    thickness: f32,
    polygon: Vec<Vec2>,
    rects: Vec<Rect>,
    walls: Vec<Wall>,
    neighbours: Vec<Neighbour>,
}

/// A space seen through a doorway.
#[derive(Debug, Clone, Copy)]
struct Neighbour {
    rect: Rect,
    /// Unit direction from the room into the space, and along the doorway's wall.
    out: Vec2,
    along: Vec2,
}

impl Room {
    fn inside(&self, p: Vec2) -> bool {
        self.rects.iter().any(|r| r.contains(p))
    }

    fn wall_distance(&self, p: Vec2) -> f32 {
        self.walls
            .iter()
            .map(|w| point_segment_distance(p, w.a, w.a + w.dir * w.len))
            .fold(f32::MAX, f32::min)
    }

    /// Whether the disk is inside the room.
    fn disk_inside(&self, p: Vec2, r: f32) -> bool {
        self.inside(p) && self.wall_distance(p) >= r
    }

    /// Whether a footprint lies inside the room (its corners inside, no room corner inside it).
    fn footprint_inside(&self, f: &Footprint) -> bool {
        f.corners().iter().all(|c| self.disk_inside(*c, 0.005))
            && !self.polygon.iter().any(|v| f.contains(*v))
    }

    /// Whether a piece would stand within 0.6 m of a doorway, or reach up into a window or
    /// recess it stands in front of (within 0.1 m).
    fn blocks_opening(&self, f: &Footprint, height: f32) -> bool {
        self.walls.iter().any(|w| {
            w.openings.iter().any(|o| {
                let d = f.distance_to_segment(w.a + w.dir * o.u0, w.a + w.dir * o.u1);
                match o.kind {
                    OpeningKind::Door => d < 0.6,
                    _ => d < 0.1 && height + 0.05 > o.v0,
                }
            })
        })
    }

    /// Whether the segment stays inside the room (crosses no wall).
    fn segment_inside(&self, p: Vec2, q: Vec2) -> bool {
        self.inside(p)
            && self.inside(q)
            && !self
                .walls
                .iter()
                .any(|w| segments_cross(w.a, w.a + w.dir * w.len, p, q))
    }
}

/// A uniform draw in `[lo, hi)`, single precision.
pub(crate) fn uniform(rng: &mut Rng, lo: f32, hi: f32) -> f32 {
    rng.uniform(lo as f64, hi as f64) as f32
}

fn chance(rng: &mut Rng, p: f64) -> bool {
    rng.f64() < p
}

/// Draws the shell: shape, size, walls with doors, windows and recesses, neighbouring spaces.
fn sample_room(rng: &mut Rng) -> Room {
    let (w, d) = (uniform(rng, 3.0, 10.0), uniform(rng, 3.0, 10.0));
    let height = uniform(rng, 2.4, 3.2);
    let thickness = uniform(rng, 0.1, 0.25);
    let l_shape = chance(rng, 0.4);
    let (mut polygon, mut rects) = if l_shape {
        let (cw, cd) = (w * uniform(rng, 0.3, 0.55), d * uniform(rng, 0.3, 0.55));
        (
            vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(w, 0.0),
                Vec2::new(w, d - cd),
                Vec2::new(w - cw, d - cd),
                Vec2::new(w - cw, d),
                Vec2::new(0.0, d),
            ],
            vec![
                Rect {
                    lo: Vec2::ZERO,
                    hi: Vec2::new(w, d - cd),
                },
                Rect {
                    lo: Vec2::new(0.0, d - cd),
                    hi: Vec2::new(w - cw, d),
                },
            ],
        )
    } else {
        (
            vec![
                Vec2::new(0.0, 0.0),
                Vec2::new(w, 0.0),
                Vec2::new(w, d),
                Vec2::new(0.0, d),
            ],
            vec![Rect {
                lo: Vec2::ZERO,
                hi: Vec2::new(w, d),
            }],
        )
    };
    // Which corner the notch of an L is in: mirror x and/or z.
    let (mx, mz) = (chance(rng, 0.5), chance(rng, 0.5));
    let mirror = |p: Vec2| {
        Vec2::new(
            if mx { w - p.x } else { p.x },
            if mz { d - p.y } else { p.y },
        )
    };
    for p in &mut polygon {
        *p = mirror(*p);
    }
    for r in &mut rects {
        let (a, b) = (mirror(r.lo), mirror(r.hi));
        *r = Rect {
            lo: a.min(b),
            hi: a.max(b),
        };
    }
    // Orient counter-clockwise in (x, z): the interior is then to the left of every edge.
    let area: f32 = (0..polygon.len())
        .map(|i| polygon[i].perp_dot(polygon[(i + 1) % polygon.len()]))
        .sum();
    if area < 0.0 {
        polygon.reverse();
    }
    let n = polygon.len();
    let mut walls: Vec<Wall> = (0..n)
        .map(|i| {
            let (a, b) = (polygon[i], polygon[(i + 1) % n]);
            let dir = (b - a).normalize();
            Wall {
                a,
                dir,
                len: a.distance(b),
                inner: dir.perp(),
                openings: Vec::new(),
            }
        })
        .collect();
    let mut room = Room {
        shape: if l_shape { "l-shape" } else { "rectangle" },
        size: Vec2::new(w, d),
        height,
        thickness,
        polygon,
        rects,
        walls: Vec::new(),
        neighbours: Vec::new(),
    };
    let mut doors = 0;
    for wall in &mut walls {
        let mut taken: Vec<(f32, f32)> = Vec::new();
        let try_add = |rng: &mut Rng, width: f32, taken: &mut Vec<(f32, f32)>| {
            let margin = 0.25;
            if wall.len < width + 2.0 * margin {
                return None;
            }
            for _ in 0..8 {
                let u0 = uniform(rng, margin, wall.len - width - margin);
                let u1 = u0 + width;
                if taken
                    .iter()
                    .all(|&(a, b)| u1 + margin < a || b + margin < u0)
                {
                    taken.push((u0, u1));
                    return Some((u0, u1));
                }
            }
            None
        };
        if doors < 2 && chance(rng, 0.4) {
            let width = if chance(rng, 0.25) {
                uniform(rng, 1.4, 2.4)
            } else {
                uniform(rng, 0.8, 1.0)
            };
            let top = uniform(rng, 2.0, 2.3).min(height - 0.15);
            if let Some((u0, u1)) = try_add(rng, width, &mut taken) {
                // The space behind: a box room beyond the wall's thickness.
                let depth = uniform(rng, 1.5, 5.0);
                let extra = (uniform(rng, 0.3, 2.0), uniform(rng, 0.3, 2.0));
                let (s0, s1) = (u0 - extra.0, u1 + extra.1);
                let c = [
                    wall.point(s0, 0.0, thickness),
                    wall.point(s1, 0.0, thickness + depth),
                ];
                let space = Rect {
                    lo: Vec2::new(c[0].x.min(c[1].x), c[0].z.min(c[1].z)),
                    hi: Vec2::new(c[0].x.max(c[1].x), c[0].z.max(c[1].z)),
                };
                let clear = room
                    .rects
                    .iter()
                    .chain(room.neighbours.iter().map(|n| &n.rect))
                    .all(|r| !r.overlaps(&space, thickness - 0.01));
                if clear {
                    room.neighbours.push(Neighbour {
                        rect: space,
                        out: -wall.inner,
                        along: wall.dir,
                    });
                    wall.openings.push(Opening {
                        kind: OpeningKind::Door,
                        u0,
                        u1,
                        v0: 0.0,
                        v1: top,
                    });
                    doors += 1;
                } else {
                    taken.pop();
                }
            }
        }
        if chance(rng, 0.45) {
            for _ in 0..1 + rng.below(2) {
                let width = uniform(rng, 0.6, 1.8);
                let sill = uniform(rng, 0.6, 1.1);
                let top = (sill + uniform(rng, 0.9, 1.5)).min(height - 0.15);
                if let Some((u0, u1)) = try_add(rng, width, &mut taken) {
                    wall.openings.push(Opening {
                        kind: OpeningKind::Window,
                        u0,
                        u1,
                        v0: sill,
                        v1: top,
                    });
                }
            }
        }
        if chance(rng, 0.15) {
            let width = uniform(rng, 0.6, 1.4);
            let bottom = if chance(rng, 0.3) {
                0.0
            } else {
                uniform(rng, 0.4, 1.0)
            };
            let top = (bottom + uniform(rng, 0.6, 2.0)).min(height - 0.2);
            let depth = uniform(rng, 0.15, 0.5);
            if let Some((u0, u1)) = try_add(rng, width, &mut taken) {
                wall.openings.push(Opening {
                    kind: OpeningKind::Recess { depth },
                    u0,
                    u1,
                    v0: bottom,
                    v1: top,
                });
            }
        }
        wall.openings
            .sort_by(|a, b| a.u0.partial_cmp(&b.u0).expect("finite"));
    }
    room.walls = walls;
    room
}

/// Adds floor, ceiling, walls with their openings, and the neighbouring spaces.
fn build_shell(room: &Room, g: &mut Geometry) {
    let h = room.height;
    let horizontal = |m: &mut Mesh, r: &Rect, y: f32| {
        m.quad(
            Vec3::new(r.lo.x, y, r.lo.y),
            Vec3::new(r.hi.x, y, r.lo.y),
            Vec3::new(r.hi.x, y, r.hi.y),
            Vec3::new(r.lo.x, y, r.hi.y),
        )
    };
    for r in &room.rects {
        horizontal(g.mesh(LABEL_FLOOR), r, 0.0);
        horizontal(g.mesh(LABEL_CEILING), r, h);
    }
    let t = room.thickness;
    for wall in &room.walls {
        // The inner face, cut into cells at the openings' edges; cells inside openings are holes.
        let mut us = vec![0.0, wall.len];
        let mut vs = vec![0.0, h];
        for o in &wall.openings {
            us.extend([o.u0, o.u1]);
            vs.extend([o.v0, o.v1]);
        }
        for x in [&mut us, &mut vs] {
            x.sort_by(|a, b| a.partial_cmp(b).expect("finite"));
            x.dedup();
        }
        for i in 0..us.len() - 1 {
            for j in 0..vs.len() - 1 {
                let (uc, vc) = ((us[i] + us[i + 1]) * 0.5, (vs[j] + vs[j + 1]) * 0.5);
                if wall
                    .openings
                    .iter()
                    .any(|o| o.u0 < uc && uc < o.u1 && o.v0 < vc && vc < o.v1)
                {
                    continue;
                }
                g.mesh(LABEL_WALL).quad(
                    wall.point(us[i], vs[j], 0.0),
                    wall.point(us[i + 1], vs[j], 0.0),
                    wall.point(us[i + 1], vs[j + 1], 0.0),
                    wall.point(us[i], vs[j + 1], 0.0),
                );
            }
        }
        for o in &wall.openings {
            let depth = match o.kind {
                OpeningKind::Recess { depth } => depth,
                _ => t,
            };
            let p = |u: f32, v: f32, out: f32| wall.point(u, v, out);
            let m = g.mesh(LABEL_WALL);
            // Reveals: the two sides and the top.
            m.quad(
                p(o.u0, o.v0, 0.0),
                p(o.u0, o.v1, 0.0),
                p(o.u0, o.v1, depth),
                p(o.u0, o.v0, depth),
            );
            m.quad(
                p(o.u1, o.v0, 0.0),
                p(o.u1, o.v0, depth),
                p(o.u1, o.v1, depth),
                p(o.u1, o.v1, 0.0),
            );
            m.quad(
                p(o.u0, o.v1, 0.0),
                p(o.u1, o.v1, 0.0),
                p(o.u1, o.v1, depth),
                p(o.u0, o.v1, depth),
            );
            // The bottom: a sill, or floor for doorways and floor-level alcoves.
            let bottom = if o.v0 == 0.0 { LABEL_FLOOR } else { LABEL_WALL };
            g.mesh(bottom).quad(
                p(o.u0, o.v0, 0.0),
                p(o.u0, o.v0, depth),
                p(o.u1, o.v0, depth),
                p(o.u1, o.v0, 0.0),
            );
            if let OpeningKind::Recess { depth } = o.kind {
                g.mesh(LABEL_WALL).quad(
                    p(o.u0, o.v0, depth),
                    p(o.u0, o.v1, depth),
                    p(o.u1, o.v1, depth),
                    p(o.u1, o.v0, depth),
                );
            }
        }
    }
    for r in room.neighbours.iter().map(|n| &n.rect) {
        horizontal(g.mesh(LABEL_FLOOR), r, 0.0);
        horizontal(g.mesh(LABEL_CEILING), r, h);
        let c = [
            Vec2::new(r.lo.x, r.lo.y),
            Vec2::new(r.hi.x, r.lo.y),
            Vec2::new(r.hi.x, r.hi.y),
            Vec2::new(r.lo.x, r.hi.y),
        ];
        // All four walls; the one against the room's wall is hidden behind it except in the
        // doorway, where the room's own reveals end exactly at it.
        for i in 0..4 {
            let (a, b) = (c[i], c[(i + 1) % 4]);
            let m = (a + b) * 0.5;
            let on_room_side = room
                .rects
                .iter()
                .any(|q| m.distance(m.clamp(q.lo, q.hi)) < room.thickness + 0.02);
            if on_room_side {
                continue;
            }
            g.mesh(LABEL_WALL).quad(
                Vec3::new(a.x, 0.0, a.y),
                Vec3::new(b.x, 0.0, b.y),
                Vec3::new(b.x, h, b.y),
                Vec3::new(a.x, h, a.y),
            );
        }
    }
}

/// Camera pose in the room: position, forward direction and the world-to-camera rotation.
#[derive(Debug, Clone, Copy)]
struct Pose {
    eye: Vec3,
    /// Rows: camera x (right), y (down), z (forward) in world coordinates.
    rotation: Mat3,
    pitch_deg: f32,
    roll_deg: f32,
}

impl Pose {
    fn new(eye: Vec3, yaw: f32, pitch_deg: f32, roll_deg: f32) -> Pose {
        let (pitch, roll) = (pitch_deg.to_radians(), roll_deg.to_radians());
        let z = Vec3::new(
            pitch.cos() * yaw.sin(),
            pitch.sin(),
            pitch.cos() * yaw.cos(),
        );
        let x = z.cross(Vec3::Y).normalize();
        let y = z.cross(x);
        let (s, c) = roll.sin_cos();
        let (xr, yr) = (x * c + y * s, y * c - x * s);
        Pose {
            eye,
            rotation: Mat3::from_cols(xr, yr, z).transpose(),
            pitch_deg,
            roll_deg,
        }
    }

    fn world_to_camera(&self) -> Mat4 {
        Mat4::from_mat3(self.rotation) * Mat4::from_translation(-self.eye)
    }

    fn camera_point(&self, p: Vec3) -> Vec3 {
        self.rotation * (p - self.eye)
    }
}

/// A piece of furniture before it is built: kind, footprint size and height.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Kind {
    Table,
    RoundTable,
    Chair,
    Shelf,
    Cabinet,
    Sofa,
    Radiator,
    Bin,
    Boxes,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Table => "table",
            Kind::RoundTable => "round table",
            Kind::Chair => "chair",
            Kind::Shelf => "bookcase",
            Kind::Cabinet => "cabinet",
            Kind::Sofa => "sofa",
            Kind::Radiator => "radiator",
            Kind::Bin => "bin",
            Kind::Boxes => "boxes",
        }
    }

    /// Whether the piece goes with its back against a wall.
    fn against_wall(self, rng: &mut Rng) -> bool {
        match self {
            Kind::Shelf | Kind::Radiator => true,
            Kind::Cabinet | Kind::Sofa => chance(rng, 0.85),
            Kind::Table => chance(rng, 0.4),
            Kind::Chair | Kind::Boxes | Kind::Bin => chance(rng, 0.3),
            Kind::RoundTable => false,
        }
    }

    /// Half width, half depth and height.
    fn size(self, rng: &mut Rng, room_h: f32) -> (f32, f32, f32) {
        let mut u = |a: f32, b: f32| uniform(rng, a, b);
        match self {
            Kind::Table => (u(0.3, 0.9), u(0.3, 0.5), u(0.7, 0.78)),
            Kind::RoundTable => {
                let r = u(0.35, 0.6);
                (r, r, u(0.7, 0.76))
            }
            Kind::Chair => (u(0.2, 0.25), u(0.2, 0.25), u(0.8, 1.0)),
            Kind::Shelf => (u(0.3, 0.9), u(0.13, 0.22), u(0.8, 2.2).min(room_h - 0.1)),
            Kind::Cabinet => {
                let tall = u(0.0, 1.0) < 0.35;
                let h = if tall { u(1.6, 2.1) } else { u(0.5, 1.1) };
                (u(0.2, 0.75), u(0.18, 0.3), h.min(room_h - 0.1))
            }
            Kind::Sofa => (u(0.7, 1.2), u(0.4, 0.5), u(0.75, 0.9)),
            Kind::Radiator => (u(0.3, 0.8), u(0.04, 0.06), u(0.4, 0.6)),
            Kind::Bin => {
                let r = u(0.12, 0.3);
                (r, r, u(0.3, 0.8))
            }
            Kind::Boxes => (u(0.1, 0.35), u(0.1, 0.35), u(0.15, 0.6)),
        }
    }
}

/// A placed piece.
#[derive(Debug, Clone, Copy)]
struct Piece {
    kind: Kind,
    foot: Footprint,
    height: f32,
}

/// Places a piece of `kind` if it fits; returns it.
fn place(
    rng: &mut Rng,
    room: &Room,
    placed: &[Piece],
    keep_out: &dyn Fn(&Footprint) -> bool,
    kind: Kind,
) -> Option<Piece> {
    let (hx, hz, height) = kind.size(rng, room.height);
    let wall_side = kind.against_wall(rng);
    for _ in 0..20 {
        let foot = if wall_side {
            let total: f32 = room.walls.iter().map(|w| w.len).sum();
            let mut pick = uniform(rng, 0.0, total);
            let wall = room
                .walls
                .iter()
                .find(|w| {
                    pick -= w.len;
                    pick < 0.0
                })
                .unwrap_or(&room.walls[0]);
            if wall.len < 2.0 * hx + 0.1 {
                continue;
            }
            let u = uniform(rng, hx + 0.05, wall.len - hx - 0.05);
            let gap = uniform(rng, 0.01, 0.06);
            let c = wall.a + wall.dir * u + wall.inner * (hz + gap);
            Footprint {
                centre: c,
                half: Vec2::new(hx, hz),
                yaw: wall.inner.x.atan2(wall.inner.y),
            }
        } else {
            let c = Vec2::new(
                uniform(rng, 0.0, room.size.x),
                uniform(rng, 0.0, room.size.y),
            );
            Footprint {
                centre: c,
                half: Vec2::new(hx, hz),
                yaw: uniform(rng, 0.0, std::f32::consts::TAU),
            }
        };
        if room.footprint_inside(&foot)
            && !keep_out(&foot)
            && !room.blocks_opening(&foot, height)
            && placed.iter().all(|p| !p.foot.overlaps(&foot, 0.03))
        {
            return Some(Piece { kind, foot, height });
        }
    }
    None
}

/// Small objects on a surface of half size `half` at height `y` (local frame): one per slot
/// along x, so they never overlap.
fn clutter_on(g: &mut Geometry, rng: &mut Rng, xf: &Affine3A, half: Vec2, y: f32, max_h: f32) {
    let slots = ((half.x * 2.0 / 0.3) as usize).clamp(1, 6);
    let slot = half.x * 2.0 / slots as f32;
    for s in 0..slots {
        if !chance(rng, 0.5) {
            continue;
        }
        let cx = -half.x + slot * (s as f32 + 0.5);
        let w = uniform(rng, 0.3, 0.45) * slot;
        let d = uniform(rng, 0.2, 0.8) * half.y;
        let h = uniform(rng, 0.03, max_h);
        let cz = uniform(rng, -half.y + d, half.y - d);
        if chance(rng, 0.4) {
            g.mesh(LABEL_CLUTTER)
                .cylinder(xf, Vec3::new(cx, y, cz), w.min(d), h);
        } else {
            g.mesh(LABEL_CLUTTER).cuboid(
                xf,
                Vec3::new(cx - w, y, cz - d),
                Vec3::new(cx + w, y + h, cz + d),
            );
        }
    }
}

/// Builds the geometry of a placed piece.
fn build_piece(g: &mut Geometry, rng: &mut Rng, p: &Piece) {
    let xf = p.foot.transform(0.0);
    let (hx, hz, h) = (p.foot.half.x, p.foot.half.y, p.height);
    let f = LABEL_FURNITURE;
    let bx = |g: &mut Geometry, l: u8, lo: [f32; 3], hi: [f32; 3]| {
        g.mesh(l)
            .cuboid(&xf, Vec3::from_array(lo), Vec3::from_array(hi))
    };
    match p.kind {
        Kind::Table => {
            let top = uniform(rng, 0.025, 0.05);
            bx(g, f, [-hx, h - top, -hz], [hx, h, hz]);
            let (l, inset) = (uniform(rng, 0.02, 0.035), uniform(rng, 0.03, 0.08));
            for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let c = Vec3::new(sx * (hx - inset - l), 0.0, sz * (hz - inset - l));
                if chance(rng, 0.5) {
                    g.mesh(f).cylinder(&xf, c, l, h - top);
                } else {
                    bx(g, f, [c.x - l, 0.0, c.z - l], [c.x + l, h - top, c.z + l]);
                }
            }
            clutter_on(g, rng, &xf, Vec2::new(hx - 0.05, hz - 0.05), h, 0.35);
        }
        Kind::RoundTable => {
            let top = uniform(rng, 0.025, 0.04);
            g.mesh(f)
                .cylinder(&xf, Vec3::new(0.0, h - top, 0.0), hx, top);
            g.mesh(f)
                .cylinder(&xf, Vec3::ZERO, uniform(rng, 0.03, 0.05), h - top);
            g.mesh(f).cylinder(&xf, Vec3::ZERO, hx * 0.5, 0.03);
        }
        Kind::Chair => {
            let seat = uniform(rng, 0.42, 0.48);
            let th = uniform(rng, 0.03, 0.06);
            bx(g, f, [-hx, seat - th, -hz], [hx, seat, hz]);
            let l = 0.018;
            for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let c = Vec3::new(sx * (hx - l - 0.01), 0.0, sz * (hz - l - 0.01));
                bx(g, f, [c.x - l, 0.0, c.z - l], [c.x + l, seat - th, c.z + l]);
            }
            bx(g, f, [-hx, seat, -hz], [hx, h, -hz + 0.03]);
        }
        Kind::Shelf => {
            let p = 0.018;
            bx(g, f, [-hx, 0.0, -hz], [-hx + p, h, hz]);
            bx(g, f, [hx - p, 0.0, -hz], [hx, h, hz]);
            bx(g, f, [-hx + p, 0.0, -hz], [hx - p, h, -hz + 0.01]);
            let levels = ((h / 0.36) as usize).max(2);
            let gap = (h - p) / levels as f32;
            for k in 0..=levels {
                let y = k as f32 * gap;
                bx(g, f, [-hx + p, y, -hz + 0.01], [hx - p, y + p, hz]);
                if k == levels {
                    break;
                }
                // Books along the shelf, some gaps; never taller than the space above.
                let mut x = -hx + p + uniform(rng, 0.0, 0.1);
                while x < hx - p - 0.03 {
                    let bw = uniform(rng, 0.015, 0.07).min(hx - p - x);
                    if chance(rng, 0.8) {
                        let bh = uniform(rng, 0.5, 0.95) * (gap - p);
                        let bd = uniform(rng, 0.6, 0.95) * (2.0 * hz - 0.01);
                        bx(
                            g,
                            LABEL_CLUTTER,
                            [x, y + p, hz - bd],
                            [x + bw, y + p + bh, hz - 0.005],
                        );
                    }
                    x += bw
                        + if chance(rng, 0.15) {
                            uniform(rng, 0.05, 0.3)
                        } else {
                            0.002
                        };
                }
            }
        }
        Kind::Cabinet => {
            let plinth = uniform(rng, 0.0, 0.1);
            if plinth > 0.02 {
                bx(g, f, [-hx + 0.03, 0.0, -hz], [hx - 0.03, plinth, hz - 0.05]);
            }
            bx(g, f, [-hx, plinth, -hz], [hx, h, hz - 0.025]);
            // Handles on the front, inside the footprint.
            let doors = if hx > 0.35 { 2 } else { 1 };
            for k in 0..doors {
                let x = if doors == 2 {
                    (k as f32 - 0.5) * 0.1
                } else {
                    hx * 0.7
                };
                let y = if h > 1.3 { 1.0 } else { h - 0.1 };
                bx(
                    g,
                    f,
                    [x - 0.01, y - 0.08, hz - 0.025],
                    [x + 0.01, y + 0.08, hz],
                );
            }
            if h < 1.3 {
                clutter_on(g, rng, &xf, Vec2::new(hx - 0.03, hz - 0.05), h, 0.4);
            }
        }
        Kind::Sofa => {
            let seat = uniform(rng, 0.4, 0.46);
            let arm = uniform(rng, 0.1, 0.2);
            let back = uniform(rng, 0.15, 0.25);
            bx(g, f, [-hx + arm, 0.08, -hz + back], [hx - arm, seat, hz]);
            bx(g, f, [-hx, 0.08, -hz], [hx, h, -hz + back]);
            let arm_h = uniform(rng, 0.55, 0.65);
            bx(g, f, [-hx, 0.08, -hz + back], [-hx + arm, arm_h, hz]);
            bx(g, f, [hx - arm, 0.08, -hz + back], [hx, arm_h, hz]);
            for (sx, sz) in [(-1.0, -1.0), (1.0, -1.0), (1.0, 1.0), (-1.0, 1.0)] {
                let c = Vec3::new(sx * (hx - 0.05), 0.0, sz * (hz - 0.05));
                bx(
                    g,
                    f,
                    [c.x - 0.025, 0.0, c.z - 0.025],
                    [c.x + 0.025, 0.08, c.z + 0.025],
                );
            }
        }
        Kind::Radiator => {
            let bottom = uniform(rng, 0.1, 0.2);
            let fins = ((hx * 2.0 / 0.06) as usize).max(3);
            let pitch = hx * 2.0 / fins as f32;
            for k in 0..fins {
                let x = -hx + pitch * k as f32;
                bx(g, f, [x, bottom, -hz], [x + pitch * 0.6, h, hz]);
            }
        }
        Kind::Bin => {
            g.mesh(f).cylinder(&xf, Vec3::ZERO, hx, h);
        }
        Kind::Boxes => {
            bx(g, f, [-hx, 0.0, -hz], [hx, h, hz]);
            if chance(rng, 0.4) {
                let s = uniform(rng, 0.5, 0.9);
                let (ux, uz) = (hx * s, hz * s);
                let (ox, oz) = (
                    uniform(rng, ux - hx, hx - ux),
                    uniform(rng, uz - hz, hz - uz),
                );
                let h2 = uniform(rng, 0.1, 0.4);
                bx(g, f, [ox - ux, h, oz - uz], [ox + ux, h + h2, oz + uz]);
            }
        }
    }
}

/// Adds things on the walls (pictures, screens, boards) and the ceiling (lamps), and furniture
/// against the far wall of the spaces behind doorways; returns the names of what it added.
fn decorate(g: &mut Geometry, rng: &mut Rng, room: &Room, pieces: &[Piece]) -> Vec<String> {
    let mut names = Vec::new();
    let h = room.height;
    for wall in &room.walls {
        if !chance(rng, 0.5) {
            continue;
        }
        for _ in 0..1 + rng.below(2) {
            let width = uniform(rng, 0.3, 1.5);
            let tall = uniform(rng, 0.3, 1.0);
            let bottom = uniform(rng, 0.9, 1.6);
            let depth = uniform(rng, 0.015, 0.06);
            if wall.len < width + 0.4 || bottom + tall > h - 0.15 {
                continue;
            }
            let u0 = uniform(rng, 0.2, wall.len - width - 0.2);
            let u1 = u0 + width;
            let (a, b) = (wall.a + wall.dir * u0, wall.a + wall.dir * u1);
            let free = wall
                .openings
                .iter()
                .all(|o| u1 + 0.1 < o.u0 || o.u1 + 0.1 < u0)
                && pieces.iter().all(|p| {
                    p.height < bottom - 0.02 || p.foot.distance_to_segment(a, b) > depth + 0.02
                });
            if !free {
                continue;
            }
            let lo = wall.point(u0, bottom, 0.0);
            let hi = wall.point(u1, bottom + tall, -depth);
            g.mesh(LABEL_FURNITURE)
                .cuboid(&Affine3A::IDENTITY, lo.min(hi), lo.max(hi));
            names.push("wall picture".to_string());
        }
    }
    // Lamps, high enough to clear anyone standing below (bottom at least 2.15 m).
    for _ in 0..rng.below(3) {
        let p = Vec2::new(
            uniform(rng, 0.0, room.size.x),
            uniform(rng, 0.0, room.size.y),
        );
        let (r, shade) = (uniform(rng, 0.12, 0.3), uniform(rng, 0.06, 0.2));
        let drop = uniform(rng, 0.0, 0.5).min(h - 2.15 - shade).max(0.0);
        if !room.disk_inside(p, r + 0.2) {
            continue;
        }
        let xf = Affine3A::from_translation(Vec3::new(p.x, 0.0, p.y));
        let m = g.mesh(LABEL_FURNITURE);
        m.cylinder(&xf, Vec3::new(0.0, h - drop - shade, 0.0), r, shade);
        if drop > 0.0 {
            m.cylinder(&xf, Vec3::new(0.0, h - drop, 0.0), 0.012, drop);
        }
        names.push("lamp".to_string());
    }
    for nb in &room.neighbours {
        let ext = nb.rect.hi - nb.rect.lo;
        let centre = (nb.rect.lo + nb.rect.hi) * 0.5;
        let (half_depth, half_width) = (ext.dot(nb.out).abs() * 0.5, ext.dot(nb.along).abs() * 0.5);
        let far = centre + nb.out * half_depth;
        let mut u = -half_width + uniform(rng, 0.05, 0.5);
        loop {
            let kind = [Kind::Shelf, Kind::Cabinet, Kind::Boxes, Kind::Sofa][rng.below(4) as usize];
            let (hx, hz, height) = kind.size(rng, h);
            if u + 2.0 * hx > half_width - 0.05 || 2.0 * hz > half_depth {
                break;
            }
            if chance(rng, 0.6) {
                let foot = Footprint {
                    centre: far + nb.along * (u + hx) - nb.out * (hz + 0.02),
                    half: Vec2::new(hx, hz),
                    yaw: (-nb.out.x).atan2(-nb.out.y),
                };
                build_piece(g, rng, &Piece { kind, foot, height });
                names.push(format!("{} (next room)", kind.name()));
            }
            u += 2.0 * hx + uniform(rng, 0.1, 1.0);
        }
    }
    names
}

/// Draws the camera and the stand area in front of it; `None` if this room gave no pose.
fn sample_pose(rng: &mut Rng, room: &Room, o: &RoomOptions) -> Option<(Pose, Vec2)> {
    let k = &o.intrinsics;
    let half_fov = (k.cx.max(k.width as f32 - 1.0 - k.cx) / k.fx)
        .atan()
        .min(1.2);
    let r = o.stand_radius_m;
    for _ in 0..400 {
        let (pos, yaw) = if chance(rng, 0.7) {
            let wall = &room.walls[rng.below(room.walls.len() as u64) as usize];
            if wall.len < 1.0 {
                continue;
            }
            let u = uniform(rng, 0.4, wall.len - 0.4);
            let p = wall.a + wall.dir * u + wall.inner * uniform(rng, 0.3, 1.2);
            let dir = Vec2::from_angle(uniform(rng, -0.9, 0.9)).rotate(wall.inner);
            (p, dir.x.atan2(dir.y))
        } else {
            let p = Vec2::new(
                uniform(rng, 0.0, room.size.x),
                uniform(rng, 0.0, room.size.y),
            );
            (p, uniform(rng, 0.0, std::f32::consts::TAU))
        };
        if !room.disk_inside(pos, 0.3) {
            continue;
        }
        let height = uniform(rng, o.camera_height_m[0], o.camera_height_m[1]);
        let pitch = uniform(rng, o.pitch_deg[0], o.pitch_deg[1]);
        let roll = uniform(rng, -o.roll_deg, o.roll_deg);
        let pose = Pose::new(Vec3::new(pos.x, height, pos.y), yaw, pitch, roll);
        let forward = Vec2::new(yaw.sin(), yaw.cos());
        for _ in 0..10 {
            let a = uniform(
                rng,
                -(half_fov - 0.15).max(0.05),
                (half_fov - 0.15).max(0.05),
            );
            let dist = uniform(rng, 1.2, 4.5);
            let spot = pos + Vec2::from_angle(a).rotate(forward) * dist;
            if !room.disk_inside(spot, r) || !room.segment_inside(pos, spot) {
                continue;
            }
            let c = pose.camera_point(Vec3::new(spot.x, 0.0, spot.y));
            if c.z < 0.5 {
                continue;
            }
            let [u, v] = k.project(c);
            let (w, h) = (k.width as f32, k.height as f32);
            if u > 0.1 * w && u < 0.9 * w && v > 0.4 * h && v < h - 12.0 {
                return Some((pose, spot));
            }
        }
    }
    None
}

/// Generates frame `index` of the set with `seed`.
pub fn generate(seed: u64, index: u64, options: &RoomOptions) -> Result<RoomFrame> {
    let o = options;
    ensure!(
        o.max_range_m.is_finite() && o.max_range_m > 0.5,
        "room: max range must be above 0.5 m, got {}",
        o.max_range_m
    );
    ensure!(
        o.camera_height_m[0] > 0.05 && o.camera_height_m[0] <= o.camera_height_m[1],
        "room: camera height range {:?} is not [min, max] with 0.05 < min <= max",
        o.camera_height_m
    );
    ensure!(
        o.pitch_deg[0] <= o.pitch_deg[1] && o.pitch_deg[0] > -80.0 && o.pitch_deg[1] < 80.0,
        "room: pitch range {:?} is not [min, max] within (−80°, 80°)",
        o.pitch_deg
    );
    let renderer = SoftRenderer::new(
        o.intrinsics,
        RenderOptions {
            near: 0.05,
            far: o.max_range_m,
            parts: false,
            ..RenderOptions::default()
        },
    )?;
    let mut rng = Rng::for_item(seed, index);
    let Layout {
        room,
        pose,
        spot,
        pieces,
    } = layout(&mut rng, seed, index, o)?;
    let cam2 = Vec2::new(pose.eye.x, pose.eye.z);
    let r = o.stand_radius_m;
    let mut g = Geometry::default();
    build_shell(&room, &mut g);
    for p in &pieces {
        build_piece(&mut g, &mut rng, p);
    }
    let mut furniture: Vec<String> = pieces.iter().map(|p| p.kind.name().to_string()).collect();
    furniture.extend(decorate(&mut g, &mut rng, &room, &pieces));
    // Into the camera frame, and render.
    let w2c = pose.world_to_camera();
    let cam_meshes: Vec<(u8, Vec<Vec3>, &Vec<u32>)> = LABELS
        .iter()
        .map(|&l| {
            let m = &g.meshes[l as usize - 1];
            (
                l,
                m.positions
                    .iter()
                    .map(|p| w2c.transform_point3(*p))
                    .collect(),
                &m.indices,
            )
        })
        .collect();
    let scene = Scene {
        meshes: cam_meshes
            .iter()
            .filter(|(_, p, _)| !p.is_empty())
            .map(|(l, p, i)| MeshRef {
                positions: p,
                indices: i,
                mask_id: *l,
                parts: &[],
            })
            .collect(),
    };
    let frame = renderer
        .render(std::slice::from_ref(&scene))?
        .pop()
        .context("renderer returned no frame")?;
    let normal = pose.rotation * Vec3::Y;
    let floor = FloorPlane {
        normal,
        offset: pose.eye.y,
        inliers: 0,
        inlier_fraction: 1.0,
    };
    let to_floor_frame = floor.world_to_camera().inverse();
    let stand_area = |p: Vec2, radius: f32| {
        let c = pose.camera_point(Vec3::new(p.x, 0.0, p.y));
        StandArea {
            centre_camera: c.to_array(),
            centre_floor_frame: to_floor_frame.transform_point3(c).to_array(),
            radius_m: radius,
        }
    };
    let mut stand = vec![stand_area(spot, r)];
    // Further free areas in view, for scenes with several people.
    let k = &o.intrinsics;
    for _ in 0..60 {
        if stand.len() >= 4 {
            break;
        }
        let p = Vec2::new(
            uniform(&mut rng, 0.0, room.size.x),
            uniform(&mut rng, 0.0, room.size.y),
        );
        let c = pose.camera_point(Vec3::new(p.x, 0.0, p.y));
        if c.z < 1.0 || c.z > o.max_range_m - 1.0 {
            continue;
        }
        let [u, v] = k.project(c);
        let free = room.disk_inside(p, 0.45)
            && room.segment_inside(cam2, p)
            && (u > 0.05 * k.width as f32 && u < 0.95 * k.width as f32)
            && (v > 0.3 * k.height as f32 && v < k.height as f32 - 8.0)
            && pieces.iter().all(|q| {
                q.foot.distance_to_segment(p, p) >= 0.45
                    && q.foot.distance_to_segment(cam2, p) >= 0.2
            })
            && stand
                .iter()
                .all(|s| Vec3::from_array(s.centre_camera).distance(c) > s.radius_m + 0.45);
        if free {
            stand.push(stand_area(p, 0.45));
        }
    }
    let count = |kind: fn(&OpeningKind) -> bool| {
        room.walls
            .iter()
            .flat_map(|w| &w.openings)
            .filter(|o| kind(&o.kind))
            .count()
    };
    let meta = BackgroundMeta {
        generator: GENERATOR.to_string(),
        seed,
        index,
        intrinsics: o.intrinsics,
        max_range_m: o.max_range_m,
        floor: FloorSidecar {
            normal: normal.to_array(),
            offset: pose.eye.y,
        },
        camera: CameraPose {
            height_m: pose.eye.y,
            pitch_deg: pose.pitch_deg,
            roll_deg: pose.roll_deg,
        },
        world_to_camera: w2c.transpose().to_cols_array_2d(),
        stand,
        room: RoomSummary {
            shape: room.shape.to_string(),
            size_m: [room.size.x, room.size.y, room.height],
            furniture,
            doors: count(|k| *k == OpeningKind::Door),
            windows: count(|k| *k == OpeningKind::Window),
            recesses: count(|k| matches!(k, OpeningKind::Recess { .. })),
        },
    };
    Ok(RoomFrame {
        depth: frame.depth,
        labels: frame.mask,
        meta,
    })
}

/// A room with its camera, primary stand spot and furniture, before geometry is built.
struct Layout {
    room: Room,
    pose: Pose,
    spot: Vec2,
    pieces: Vec<Piece>,
}

/// Draws the room, the camera pose, the stand spot and the furniture.
fn layout(rng: &mut Rng, seed: u64, index: u64, o: &RoomOptions) -> Result<Layout> {
    // A room may leave no valid camera pose (rare: a high camera with a small room); draw anew.
    let (room, pose, spot) = (|| {
        for _ in 0..100 {
            let room = sample_room(rng);
            if let Some((pose, spot)) = sample_pose(rng, &room, o) {
                return Ok((room, pose, spot));
            }
        }
        bail!("room {index} (seed {seed}): no camera pose found with the stand area in view")
    })()?;
    let cam2 = Vec2::new(pose.eye.x, pose.eye.z);
    let r = o.stand_radius_m;
    let keep_out = |f: &Footprint| {
        f.distance_to_segment(cam2, cam2) < 0.45
            || f.distance_to_segment(spot, spot) < r
            || f.distance_to_segment(cam2, spot) < 0.35
    };
    let area: f32 = room
        .rects
        .iter()
        .map(|q| (q.hi - q.lo).x * (q.hi - q.lo).y)
        .sum();
    let wanted = ((area / 3.5) as u64 + 2 + rng.below(5)).min(28);
    let mut pieces: Vec<Piece> = Vec::new();
    for _ in 0..wanted {
        let kind = match rng.below(100) {
            0..14 => Kind::Table,
            14..19 => Kind::RoundTable,
            19..35 => Kind::Chair,
            35..50 => Kind::Shelf,
            50..64 => Kind::Cabinet,
            64..72 => Kind::Sofa,
            72..78 => Kind::Radiator,
            78..86 => Kind::Bin,
            _ => Kind::Boxes,
        };
        if let Some(p) = place(rng, &room, &pieces, &keep_out, kind) {
            pieces.push(p);
            // Chairs pulled up to a free-standing table, facing it.
            if kind == Kind::Table || kind == Kind::RoundTable {
                for side in [1.0f32, -1.0] {
                    if !chance(rng, 0.6) {
                        continue;
                    }
                    let (hx, hz, ch) = Kind::Chair.size(rng, room.height);
                    let [_, az] = p.foot.axes();
                    let off = p.foot.half.y + hz + uniform(rng, 0.03, 0.2);
                    let foot = Footprint {
                        centre: p.foot.centre + az * side * off,
                        half: Vec2::new(hx, hz),
                        // The chair's front (+z) faces the table.
                        yaw: p.foot.yaw
                            + if side > 0.0 {
                                std::f32::consts::PI
                            } else {
                                0.0
                            },
                    };
                    if room.footprint_inside(&foot)
                        && !keep_out(&foot)
                        && !room.blocks_opening(&foot, ch)
                        && pieces.iter().all(|q| !q.foot.overlaps(&foot, 0.03))
                    {
                        pieces.push(Piece {
                            kind: Kind::Chair,
                            foot,
                            height: ch,
                        });
                    }
                }
            }
        }
    }
    Ok(Layout {
        room,
        pose,
        spot,
        pieces,
    })
}

/// Encodes depth in meters as a 16-bit millimeter PNG, compressed harder than
/// [`dihgen_format::codec::encode_depth_png`] (same pixel values) so that the committed default set stays
/// small: zlib's default level with the Sub filter gives ~33 KiB per 512×424 room in ~50 ms,
/// against ~190 KiB for the shards' fast setting and ~28 KiB in ~230 ms for the best one.
pub fn encode_depth_png_small(depth_m: &[f32], width: u32, height: u32) -> Result<Vec<u8>> {
    use image::codecs::png::{CompressionType, FilterType, PngEncoder};
    use image::{ExtendedColorType, ImageEncoder};
    ensure!(
        depth_m.len() == (width * height) as usize,
        "depth image has {} pixels, expected {width}×{height}",
        depth_m.len()
    );
    let mm = dihgen_format::codec::depth_image_m_to_mm(depth_m);
    let mut out = Vec::new();
    // The encoder takes native-endian samples (and writes them big-endian, as PNG wants).
    PngEncoder::new_with_quality(&mut out, CompressionType::Default, FilterType::Sub)
        .write_image(
            bytemuck::cast_slice(&mm),
            width,
            height,
            ExtendedColorType::L16,
        )
        .context("encoding depth PNG")?;
    Ok(out)
}

/// Result of [`build_set`].
#[derive(Debug, Clone, PartialEq)]
pub struct BuildReport {
    /// Frames written.
    pub frames: u64,
    /// Bytes written (PNGs, sidecars and the intrinsics file).
    pub bytes: u64,
    /// Wall time of the build.
    pub seconds: f64,
}

/// Writes frames `0..count` of the set with `seed` into `out`: `room-NNNNN.png` (16-bit mm),
/// `room-NNNNN.json` ([`BackgroundMeta`]) and `camera-intrinsics.txt`, the folder format of
/// [`dihgen_data::background::BackgroundSet::open`]. Frames are made in parallel.
pub fn build_set(out: &Path, count: u64, seed: u64, options: &RoomOptions) -> Result<BuildReport> {
    ensure!(count > 0, "backgrounds build: --count must be at least 1");
    let start = Instant::now();
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    let names: std::collections::BTreeSet<String> = (0..count).map(frame_name).collect();
    let mut stale: Vec<PathBuf> = std::fs::read_dir(out)
        .with_context(|| format!("listing {}", out.display()))?
        .filter_map(|e| e.ok().map(|e| e.path()))
        .filter(|p| {
            let n = p
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .to_ascii_lowercase();
            (n.ends_with(".png") || n.ends_with(".exr")) && !names.contains(&n)
        })
        .collect();
    stale.sort();
    if let Some(first) = stale.first() {
        bail!(
            "{}: holds {} depth image(s) this run would not overwrite (e.g. {}); they would join \
             the set — use an empty folder or remove them",
            out.display(),
            stale.len(),
            first.display()
        );
    }
    let k = options.intrinsics;
    let intr = format!("{} 0 {}\n0 {} {}\n0 0 1\n", k.fx, k.cx, k.fy, k.cy);
    dihgen_format::atomic::write_atomic(&out.join("camera-intrinsics.txt"), intr.as_bytes())?;
    let bytes: Vec<u64> = (0..count)
        .into_par_iter()
        .map(|i| -> Result<u64> {
            let f = generate(seed, i, options)?;
            let png = encode_depth_png_small(&f.depth, k.width, k.height)?;
            let mut json = serde_json::to_vec_pretty(&f.meta)?;
            json.push(b'\n');
            let name = frame_name(i);
            dihgen_format::atomic::write_atomic(&out.join(&name), &png)?;
            dihgen_format::atomic::write_atomic(&out.join(sidecar_name(&name)), &json)?;
            Ok((png.len() + json.len()) as u64)
        })
        .collect::<Result<_>>()?;
    Ok(BuildReport {
        frames: count,
        bytes: bytes.iter().sum::<u64>() + intr.len() as u64,
        seconds: start.elapsed().as_secs_f64(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn footprints_overlap_and_distances() {
        let a = Footprint {
            centre: Vec2::ZERO,
            half: Vec2::new(1.0, 0.5),
            yaw: 0.0,
        };
        let b = Footprint {
            centre: Vec2::new(2.5, 0.0),
            half: Vec2::new(1.0, 0.5),
            yaw: 0.0,
        };
        assert!(!a.overlaps(&b, 0.0));
        assert!(a.overlaps(&b, 0.6));
        let c = Footprint {
            yaw: std::f32::consts::FRAC_PI_4,
            centre: Vec2::new(1.9, 0.0),
            ..b
        };
        assert!(a.overlaps(&c, 0.0));
        assert!(
            (a.distance_to_segment(Vec2::new(3.0, -5.0), Vec2::new(3.0, 5.0)) - 2.0).abs() < 1e-5
        );
        assert_eq!(
            a.distance_to_segment(Vec2::new(-5.0, 0.0), Vec2::new(5.0, 0.0)),
            0.0
        );
    }

    #[test]
    fn pose_floor_normal_matches_pitch_and_roll() {
        let (pitch, roll) = (-20f32, 2.5f32);
        let pose = Pose::new(Vec3::new(1.0, 1.3, 2.0), 0.7, pitch, roll);
        let n = pose.rotation * Vec3::Y;
        let (p, r) = (pitch.to_radians(), roll.to_radians());
        let want = Vec3::new(-r.sin() * p.cos(), -r.cos() * p.cos(), p.sin());
        assert!((n - want).length() < 1e-5, "{n} {want}");
        // A floor point is on the plane n·p + h = 0 in the camera frame.
        let q = pose.camera_point(Vec3::new(3.0, 0.0, 5.0));
        assert!((n.dot(q) + 1.3).abs() < 1e-5);
    }

    #[test]
    fn rooms_have_inward_walls_and_fitting_neighbours() {
        for i in 0..200 {
            let mut rng = Rng::for_item(3, i);
            let room = sample_room(&mut rng);
            for w in &room.walls {
                let mid = w.a + w.dir * (w.len * 0.5) + w.inner * 0.05;
                assert!(room.inside(mid), "room {i}: wall normal points out");
            }
            for (a, n) in room.neighbours.iter().enumerate() {
                let gap = room.thickness - 0.02;
                assert!(room.rects.iter().all(|r| !r.overlaps(&n.rect, gap)));
                assert!(room.neighbours[a + 1..]
                    .iter()
                    .all(|m| !m.rect.overlaps(&n.rect, gap)));
                // The space lies beyond its doorway's wall.
                let c = (n.rect.lo + n.rect.hi) * 0.5;
                assert!(!room.inside(c) && n.out.length() > 0.99);
            }
        }
    }

    #[test]
    fn furniture_never_interpenetrates_and_keeps_the_stand_area_free() {
        let o = RoomOptions::default();
        let mut kinds = std::collections::BTreeSet::new();
        for i in 0..60 {
            let mut rng = Rng::for_item(8, i);
            let l = layout(&mut rng, 8, i, &o).unwrap();
            let cam = Vec2::new(l.pose.eye.x, l.pose.eye.z);
            assert!(l.room.disk_inside(l.spot, o.stand_radius_m), "room {i}");
            assert!(l.room.segment_inside(cam, l.spot), "room {i}");
            for (a, p) in l.pieces.iter().enumerate() {
                kinds.insert(p.kind.name());
                assert!(
                    l.room.footprint_inside(&p.foot),
                    "room {i}: {:?} outside",
                    p.kind
                );
                assert!(p.foot.distance_to_segment(l.spot, l.spot) >= o.stand_radius_m);
                assert!(p.foot.distance_to_segment(cam, l.spot) >= 0.35);
                for q in &l.pieces[a + 1..] {
                    assert!(
                        !p.foot.overlaps(&q.foot, 0.0),
                        "room {i}: {p:?} meets {q:?}"
                    );
                }
                // Nothing stands in a doorway or reaches up into a window or recess.
                for w in &l.room.walls {
                    for op in &w.openings {
                        let d = p
                            .foot
                            .distance_to_segment(w.a + w.dir * op.u0, w.a + w.dir * op.u1);
                        let ok = match op.kind {
                            OpeningKind::Door => d >= 0.6,
                            _ => d >= 0.1 || p.height < op.v0,
                        };
                        assert!(ok, "room {i}: {:?} at {d} m blocks a {:?}", p.kind, op.kind);
                    }
                }
            }
        }
        assert_eq!(kinds.len(), 9, "{kinds:?}");
    }

    #[test]
    fn every_layout_finds_a_pose_for_common_cameras() {
        let narrow = Intrinsics {
            width: 320,
            height: 240,
            fx: 400.0,
            fy: 400.0,
            cx: 159.5,
            cy: 119.5,
        };
        for (k, n) in [
            (Intrinsics::kinect_v2(), 1000),
            (Intrinsics::kinect_v1(), 300),
            (narrow, 300),
        ] {
            let o = RoomOptions {
                intrinsics: k,
                ..RoomOptions::default()
            };
            for i in 0..n {
                let mut rng = Rng::for_item(99, i);
                let l = layout(&mut rng, 99, i, &o).unwrap();
                assert!(l.pose.eye.y >= 0.5 && l.pose.eye.y <= 1.8);
            }
        }
    }

    #[test]
    fn intrinsics_arguments_parse() {
        assert_eq!(
            parse_intrinsics("kinect_v2").unwrap(),
            Intrinsics::kinect_v2()
        );
        assert_eq!(parse_intrinsics("kinect_v1").unwrap().width, 640);
        let k = parse_intrinsics("300,301,160,120,320,240").unwrap();
        assert_eq!(
            (k.fx, k.fy, k.cx, k.cy, k.width, k.height),
            (300.0, 301.0, 160.0, 120.0, 320, 240)
        );
        let e = parse_intrinsics("300,x,160,120,320,240").unwrap_err();
        assert!(format!("{e:#}").contains("fy"), "{e:#}");
        assert!(parse_intrinsics("1,2,3").is_err());
    }
}
