//! Triangle meshes of procedural geometry, built from boxes and cylinders.

use glam::{Affine3A, Vec3};

/// A triangle soup: vertex positions and a triangle list.
#[derive(Debug, Default, Clone, PartialEq)]
pub struct Mesh {
    pub positions: Vec<Vec3>,
    pub indices: Vec<u32>,
}

impl Mesh {
    /// A quad `a b c d` (counter-clockwise seen from its front) as two triangles.
    pub fn quad(&mut self, a: Vec3, b: Vec3, c: Vec3, d: Vec3) {
        let i = self.positions.len() as u32;
        self.positions.extend([a, b, c, d]);
        self.indices.extend([i, i + 1, i + 2, i, i + 2, i + 3]);
    }

    /// An axis-aligned box `lo..hi` in the local frame `xf`.
    pub fn cuboid(&mut self, xf: &Affine3A, lo: Vec3, hi: Vec3) {
        let p = |x: f32, y: f32, z: f32| xf.transform_point3(Vec3::new(x, y, z));
        let c = [
            p(lo.x, lo.y, lo.z),
            p(hi.x, lo.y, lo.z),
            p(hi.x, hi.y, lo.z),
            p(lo.x, hi.y, lo.z),
            p(lo.x, lo.y, hi.z),
            p(hi.x, lo.y, hi.z),
            p(hi.x, hi.y, hi.z),
            p(lo.x, hi.y, hi.z),
        ];
        for f in [
            [0, 1, 2, 3],
            [5, 4, 7, 6],
            [4, 0, 3, 7],
            [1, 5, 6, 2],
            [3, 2, 6, 7],
            [4, 5, 1, 0],
        ] {
            self.quad(c[f[0]], c[f[1]], c[f[2]], c[f[3]]);
        }
    }

    /// A vertical closed cylinder standing on local point `base`.
    pub fn cylinder(&mut self, xf: &Affine3A, base: Vec3, radius: f32, height: f32) {
        const SEGMENTS: u32 = 20;
        let i0 = self.positions.len() as u32;
        for k in 0..SEGMENTS {
            let a = k as f32 / SEGMENTS as f32 * std::f32::consts::TAU;
            let o = Vec3::new(a.cos() * radius, 0.0, a.sin() * radius);
            self.positions.push(xf.transform_point3(base + o));
            self.positions
                .push(xf.transform_point3(base + o + Vec3::Y * height));
        }
        let bottom = self.positions.len() as u32;
        self.positions.push(xf.transform_point3(base));
        self.positions
            .push(xf.transform_point3(base + Vec3::Y * height));
        for k in 0..SEGMENTS {
            let (a, b) = (i0 + 2 * k, i0 + 2 * ((k + 1) % SEGMENTS));
            self.indices.extend([a, b, b + 1, a, b + 1, a + 1]);
            self.indices
                .extend([bottom, b, a, bottom + 1, a + 1, b + 1]);
        }
    }
}
