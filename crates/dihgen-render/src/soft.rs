//! CPU depth + silhouette rasteriser with the same conventions as the wgpu [`Renderer`].
//!
//! Made for CPU-only machines: it writes only what we need (camera z, a mask id and a part id) and
//! skips the
//! general graphics pipeline, which makes it several times cheaper than rendering through lavapipe.
//! Images of a batch are rendered in parallel with rayon.
//!
//! Geometry: vertices are projected with the pinhole model (OpenCV pixel centres at integer
//! coordinates) and snapped to 1/256 pixel; a pixel is covered when its centre lies inside the
//! triangle, with the top-left rule for centres exactly on an edge, as on GPUs. Depth is
//! 1 / (screen-space interpolated 1/z), i.e. the perspective-correct camera z (relative error
//! ~1e-7), and the strictly closest surface wins (ties: first drawn).
//! Triangles are clipped in camera space at the near plane (and at a guard band far outside the
//! image); pixels beyond the far plane are dropped.
//!
//! [`Renderer`]: super::Renderer

use anyhow::Result;
use glam::{Vec3, Vec4};
use rayon::prelude::*;

use dihgen_types::camera::Intrinsics;

use super::{validate_mesh, validate_setup, Frame, MeshRef, RenderOptions, Scene};

/// Sub-pixel resolution of the snapped vertex positions.
const SUB: f64 = 256.0;
const SUB_I: i64 = 256;
/// Pixels beyond each image border kept before clipping (keeps fixed-point products in range).
const GUARD: f32 = 4096.0;

/// CPU rasteriser producing the same [`Frame`]s as [`super::Renderer`].
#[derive(Debug, Clone)]
pub struct SoftRenderer {
    intrinsics: Intrinsics,
    options: RenderOptions,
    /// Clip planes `a·x + b·y + c·z + d ≥ 0`: near plane, then the guard band.
    planes: [Vec4; 5],
}

/// What a triangle writes besides its depth.
#[derive(Debug, Clone, Copy)]
struct Ids {
    mask: u8,
    part: u8,
}

/// A projected vertex: fixed-point pixel position and inverse depth.
#[derive(Debug, Clone, Copy, Default)]
struct Screen {
    x: i64,
    y: i64,
    iz: f64,
}

impl SoftRenderer {
    /// A rasteriser for this camera; checks the intrinsics and options like [`super::Renderer`].
    pub fn new(intrinsics: Intrinsics, options: RenderOptions) -> Result<SoftRenderer> {
        validate_setup(&intrinsics, &options)?;
        let k = intrinsics;
        let (w, h) = (k.width as f32, k.height as f32);
        // u = fx x / z + cx ≥ −G  ⇔  fx x + (cx + G) z ≥ 0 (z > 0), and likewise for the others.
        let planes = [
            Vec4::new(0.0, 0.0, 1.0, -options.near),
            Vec4::new(k.fx, 0.0, k.cx + GUARD, 0.0),
            Vec4::new(-k.fx, 0.0, w - 1.0 + GUARD - k.cx, 0.0),
            Vec4::new(0.0, k.fy, k.cy + GUARD, 0.0),
            Vec4::new(0.0, -k.fy, h - 1.0 + GUARD - k.cy, 0.0),
        ];
        Ok(SoftRenderer {
            intrinsics,
            options,
            planes,
        })
    }

    /// Describes the rasteriser, like [`super::Renderer::device_description`].
    pub fn device_description(&self) -> String {
        format!(
            "dihgen CPU rasteriser ({} threads)",
            rayon::current_num_threads()
        )
    }

    /// Renders a batch, one image per rayon task.
    pub fn render(&self, scenes: &[Scene]) -> Result<Vec<Frame>> {
        let mut frames = Vec::new();
        self.render_into(scenes, &mut frames)?;
        Ok(frames)
    }

    /// Like [`SoftRenderer::render`], but reuses the allocations of `frames`.
    pub fn render_into(&self, scenes: &[Scene], frames: &mut Vec<Frame>) -> Result<()> {
        for (s, scene) in scenes.iter().enumerate() {
            for (m, mesh) in scene.meshes.iter().enumerate() {
                validate_mesh(s, m, mesh)?;
            }
        }
        frames.resize_with(scenes.len(), Frame::default);
        frames
            .par_iter_mut()
            .zip(scenes.par_iter())
            .for_each_init(Vec::new, |scratch, (frame, scene)| {
                self.render_scene(scene, frame, scratch)
            });
        Ok(())
    }

    fn render_scene(&self, scene: &Scene, frame: &mut Frame, scratch: &mut Vec<Option<Screen>>) {
        let n = (self.intrinsics.width * self.intrinsics.height) as usize;
        frame.depth.clear();
        frame.depth.resize(n, 0.0);
        frame.mask.clear();
        frame.mask.resize(n, 0);
        frame.parts.clear();
        if self.options.parts {
            frame.parts.resize(n, 0);
        }
        // While drawing, `depth` holds 1/z (0 = empty), so that the depth test needs no division.
        for mesh in &scene.meshes {
            self.draw_mesh(mesh, frame, scratch);
        }
        for d in frame.depth.iter_mut().filter(|d| **d > 0.0) {
            *d = (1.0 / f64::from(*d)) as f32;
        }
    }

    /// Projects a camera point that lies inside all clip planes.
    fn project(&self, p: Vec3) -> Screen {
        let k = &self.intrinsics;
        let (x, y, z) = (f64::from(p.x), f64::from(p.y), f64::from(p.z));
        let u = f64::from(k.fx) * x / z + f64::from(k.cx);
        let v = f64::from(k.fy) * y / z + f64::from(k.cy);
        Screen {
            x: (u * SUB).round() as i64,
            y: (v * SUB).round() as i64,
            iz: 1.0 / z,
        }
    }

    fn inside(&self, p: Vec3) -> bool {
        self.planes.iter().all(|q| q.truncate().dot(p) + q.w >= 0.0)
    }

    fn draw_mesh(&self, mesh: &MeshRef, frame: &mut Frame, scratch: &mut Vec<Option<Screen>>) {
        scratch.clear();
        scratch.extend(
            mesh.positions
                .iter()
                .map(|&p| self.inside(p).then(|| self.project(p))),
        );
        for (n, t) in mesh.indices.chunks_exact(3).enumerate() {
            let [a, b, c] = [t[0], t[1], t[2]].map(|i| i as usize);
            let ids = Ids {
                mask: mesh.mask_id,
                part: mesh.parts.get(n).copied().unwrap_or(0),
            };
            match (scratch[a], scratch[b], scratch[c]) {
                (Some(p0), Some(p1), Some(p2)) => self.triangle(p0, p1, p2, ids, frame),
                _ => self.clipped(
                    [mesh.positions[a], mesh.positions[b], mesh.positions[c]],
                    ids,
                    frame,
                ),
            }
        }
    }

    /// Clips a triangle against the near plane and guard band, then draws the pieces.
    fn clipped(&self, tri: [Vec3; 3], ids: Ids, frame: &mut Frame) {
        let mut poly = [Vec3::ZERO; 8];
        let mut next = [Vec3::ZERO; 8];
        poly[..3].copy_from_slice(&tri);
        let mut len = 3;
        for q in &self.planes {
            let dist = |p: Vec3| q.truncate().dot(p) + q.w;
            let mut out = 0;
            for i in 0..len {
                let (p, r) = (poly[i], poly[(i + 1) % len]);
                let (dp, dr) = (dist(p), dist(r));
                if dp >= 0.0 {
                    next[out] = p;
                    out += 1;
                }
                if (dp >= 0.0) != (dr >= 0.0) {
                    next[out] = p + (r - p) * (dp / (dp - dr));
                    out += 1;
                }
            }
            std::mem::swap(&mut poly, &mut next);
            len = out;
            if len < 3 {
                return;
            }
        }
        let near = self.options.near;
        let screen: Vec<Screen> = poly[..len]
            .iter()
            .map(|&p| self.project(p.with_z(p.z.max(near))))
            .collect();
        for i in 1..len - 1 {
            self.triangle(screen[0], screen[i], screen[i + 1], ids, frame);
        }
    }

    /// Rasterises one projected triangle with a depth test.
    fn triangle(&self, p0: Screen, mut p1: Screen, mut p2: Screen, ids: Ids, frame: &mut Frame) {
        let mut area = (p1.x - p0.x) * (p2.y - p0.y) - (p1.y - p0.y) * (p2.x - p0.x);
        if area == 0 {
            return;
        }
        // With y pointing down, a triangle that is counter-clockwise on screen (front) has a
        // negative signed area.
        if area > 0 && self.options.cull_back_faces {
            return;
        }
        if area < 0 {
            std::mem::swap(&mut p1, &mut p2);
            area = -area;
        }
        let (w, h) = (self.intrinsics.width as i64, self.intrinsics.height as i64);
        let ceil_px = |v: i64| -((-v).div_euclid(SUB_I));
        let x_lo = ceil_px(p0.x.min(p1.x).min(p2.x)).max(0);
        let x_hi = p0.x.max(p1.x).max(p2.x).div_euclid(SUB_I).min(w - 1);
        let y_lo = ceil_px(p0.y.min(p1.y).min(p2.y)).max(0);
        let y_hi = p0.y.max(p1.y).max(p2.y).div_euclid(SUB_I).min(h - 1);
        if x_lo > x_hi || y_lo > y_hi {
            return;
        }
        // Edge functions, each ≥ 0 inside; e_ab is zero on edge a→b and opposite the third vertex.
        let edge = |a: Screen, b: Screen, px: i64, py: i64| {
            (b.x - a.x) * (py - a.y) - (b.y - a.y) * (px - a.x)
        };
        let (sx, sy) = (x_lo * SUB_I, y_lo * SUB_I);
        // Top-left rule (as on GPUs): a centre exactly on an edge counts only for top and left
        // edges, so pixels on an edge shared by two triangles are drawn exactly once.
        let bias = |a: Screen, b: Screen| {
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            i64::from(!(dy < 0 || (dy == 0 && dx > 0)))
        };
        let b = [bias(p1, p2), bias(p2, p0), bias(p0, p1)];
        let mut row = [
            edge(p1, p2, sx, sy) - b[0],
            edge(p2, p0, sx, sy) - b[1],
            edge(p0, p1, sx, sy) - b[2],
        ];
        let step_x = [
            (p1.y - p2.y) * SUB_I,
            (p2.y - p0.y) * SUB_I,
            (p0.y - p1.y) * SUB_I,
        ];
        let step_y = [
            (p2.x - p1.x) * SUB_I,
            (p0.x - p2.x) * SUB_I,
            (p1.x - p0.x) * SUB_I,
        ];
        let inv_area = 1.0 / area as f64;
        let min_iz = 1.0 / self.options.far;
        let width = w as usize;
        let parts = !frame.parts.is_empty();
        for y in y_lo..=y_hi {
            let mut e = row;
            let base = y as usize * width;
            for x in x_lo..=x_hi {
                if e[0] >= 0 && e[1] >= 0 && e[2] >= 0 {
                    let iz = ((e[0] + b[0]) as f64 * p0.iz
                        + (e[1] + b[1]) as f64 * p1.iz
                        + (e[2] + b[2]) as f64 * p2.iz)
                        * inv_area;
                    let iz = iz as f32;
                    let i = base + x as usize;
                    // Larger 1/z is closer; empty pixels hold 0. Ties keep the first surface.
                    if iz >= min_iz && iz > frame.depth[i] {
                        frame.depth[i] = iz;
                        frame.mask[i] = ids.mask;
                        if parts {
                            frame.parts[i] = ids.part;
                        }
                    }
                }
                for j in 0..3 {
                    e[j] += step_x[j];
                }
            }
            for j in 0..3 {
                row[j] += step_y[j];
            }
        }
    }
}
