//! Pinhole depth camera: intrinsics, extrinsics and the paper's viewpoint sampling.
//!
//! Camera frame: OpenCV (x right, y down, z forward), meters. Pixel coordinates: the centre of the
//! top-left pixel is (0, 0).

use glam::{Mat4, Vec3};
use serde::{Deserialize, Serialize};

/// Pinhole intrinsics of a depth camera.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Intrinsics {
    pub width: u32,
    pub height: u32,
    pub fx: f32,
    pub fy: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Intrinsics {
    /// A Kinect v2-like depth camera: 512×424, fx = fy = 365, principal point at the centre.
    pub fn kinect_v2() -> Self {
        Self { width: 512, height: 424, fx: 365.0, fy: 365.0, cx: 255.5, cy: 211.5 }
    }

    /// Pixel coordinates of a camera-frame point (z > 0).
    pub fn project(&self, p: Vec3) -> [f32; 2] {
        [self.fx * p.x / p.z + self.cx, self.fy * p.y / p.z + self.cy]
    }

    /// Camera-frame point at pixel (u, v) and depth z along the optical axis.
    pub fn unproject(&self, u: f32, v: f32, z: f32) -> Vec3 {
        Vec3::new((u - self.cx) / self.fx * z, (v - self.cy) / self.fy * z, z)
    }
}

/// A placed camera: intrinsics plus the 4×4 world-to-camera matrix.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Camera {
    pub intrinsics: Intrinsics,
    pub world_to_camera: Mat4,
}
