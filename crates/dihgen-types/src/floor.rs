//! The floor plane of a view, in the camera frame.

use glam::Vec3;

/// A plane in the camera frame: `normal · p + offset = 0`, with `normal` a unit vector pointing
/// up (away from the floor, towards the camera side), so `offset` is the camera's height above it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorPlane {
    pub normal: Vec3,
    pub offset: f32,
    /// Number of sampled points within the inlier threshold.
    pub inliers: usize,
    /// Inliers over all sampled valid points.
    pub inlier_fraction: f32,
}

impl FloorPlane {
    /// Signed height of a camera-frame point above the plane, meters.
    pub fn height(&self, p: Vec3) -> f32 {
        self.normal.dot(p) + self.offset
    }

    /// A world-to-camera matrix for this view in the project's world convention (Y up, floor
    /// y = 0): the camera sits at height `offset` above the world origin, which is the foot of
    /// the camera on the floor; yaw is fixed by the camera's optical axis.
    pub fn world_to_camera(&self) -> glam::Mat4 {
        let up = self.normal;
        // World z: the optical axis projected onto the floor (x_world = y × z).
        let fwd = (Vec3::Z - up * up.dot(Vec3::Z)).normalize_or(Vec3::X.cross(up));
        let right = up.cross(fwd);
        // Rows of the camera-to-world rotation: the world axes expressed in the camera frame.
        let mut cam_to_world =
            glam::Mat4::from_mat3(glam::Mat3::from_cols(right, up, fwd).transpose());
        cam_to_world.w_axis = Vec3::new(0.0, self.offset, 0.0).extend(1.0);
        cam_to_world.inverse()
    }
}
