//! Pinhole depth camera: intrinsics, extrinsics and the paper's viewpoint sampling.
//!
//! Camera frame: OpenCV (x right, y down, z forward), meters. Pixel coordinates: the centre of the
//! top-left pixel is (0, 0).

use glam::{Mat4, Vec3};
use serde::{Deserialize, Serialize};

/// Whether pixel position `p` lies in an image of `width × height` pixels: pixel centres are at
/// integer coordinates, so the image spans [−0.5, width − 0.5) × [−0.5, height − 0.5).
pub fn in_image(p: [f32; 2], width: u32, height: u32) -> bool {
    p[0] >= -0.5 && p[1] >= -0.5 && p[0] < width as f32 - 0.5 && p[1] < height as f32 - 0.5
}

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
        Self {
            width: 512,
            height: 424,
            fx: 365.0,
            fy: 365.0,
            cx: 255.5,
            cy: 211.5,
        }
    }

    /// A Kinect v1-like depth camera as in Microsoft's 7-Scenes: 640×480, fx = fy = 585,
    /// principal point (320, 240).
    pub fn kinect_v1() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 585.0,
            fy: 585.0,
            cx: 320.0,
            cy: 240.0,
        }
    }

    /// Whether pixel position `p` lies in the image (see [`in_image`]).
    pub fn contains(&self, p: [f32; 2]) -> bool {
        in_image(p, self.width, self.height)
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

impl Camera {
    /// A camera at `eye` looking at `target`, with no roll (the image's x axis stays horizontal).
    pub fn look_at(intrinsics: Intrinsics, eye: Vec3, target: Vec3) -> Self {
        let z = (target - eye).normalize();
        // Near-vertical views have no well-defined horizon; pick a stable right vector then.
        let x = {
            let c = z.cross(Vec3::Y);
            if c.length_squared() < 1e-10 {
                Vec3::X
            } else {
                c.normalize()
            }
        };
        let y = z.cross(x);
        let rotation = Mat4::from_cols(
            Vec3::new(x.x, y.x, z.x).extend(0.0),
            Vec3::new(x.y, y.y, z.y).extend(0.0),
            Vec3::new(x.z, y.z, z.z).extend(0.0),
            glam::Vec4::W,
        );
        let world_to_camera = rotation * Mat4::from_translation(-eye);
        Self {
            intrinsics,
            world_to_camera,
        }
    }

    /// Camera centre in world coordinates.
    pub fn position(&self) -> Vec3 {
        self.world_to_camera.inverse().w_axis.truncate()
    }

    /// Row-major copy of the world-to-camera matrix, as stored in sample JSON.
    pub fn world_to_camera_rows(&self) -> [[f32; 4]; 4] {
        self.world_to_camera.transpose().to_cols_array_2d()
    }
}

/// The paper's viewpoint sampling: a recording zone that is a circle around the character, the
/// camera placed uniformly in it at a random height, aimed at a random point on the torso.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ViewSampling {
    /// Radius of the recording zone around the character, meters (paper: 8 m).
    pub zone_radius: f32,
    /// Minimum horizontal camera-to-character distance, meters.
    pub min_distance: f32,
    /// Camera height above the floor, uniform in `[min, max]`, meters.
    pub height: [f32; 2],
}

impl Default for ViewSampling {
    fn default() -> Self {
        Self {
            zone_radius: 8.0,
            min_distance: 1.0,
            height: [0.5, 2.0],
        }
    }
}

/// The torso as a quadrilateral of posed joint positions, used to aim the camera.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Torso {
    pub left_hip: Vec3,
    pub right_hip: Vec3,
    pub left_shoulder: Vec3,
    pub right_shoulder: Vec3,
}

impl Torso {
    /// A point of the torso quadrilateral at parameters (a across, b up), both in [0, 1].
    pub fn point(&self, a: f32, b: f32) -> Vec3 {
        let hips = self.left_hip.lerp(self.right_hip, a);
        let shoulders = self.left_shoulder.lerp(self.right_shoulder, a);
        hips.lerp(shoulders, b)
    }

    /// Horizontal centre of the torso, on the floor.
    pub(crate) fn ground_centre(&self) -> Vec3 {
        let c = (self.left_hip + self.right_hip) * 0.5;
        Vec3::new(c.x, 0.0, c.z)
    }
}

impl ViewSampling {
    /// Checks that the ranges make sense, naming the offending setting.
    pub fn validate(&self) -> anyhow::Result<()> {
        use crate::bounds::{CAMERA_HEIGHT, CAMERA_ZONE_RADIUS};
        CAMERA_ZONE_RADIUS.check(self.zone_radius)?;
        anyhow::ensure!(
            self.min_distance >= 0.0 && self.min_distance < self.zone_radius,
            "camera.min_distance must be in [0, zone_radius = {}) m, got {}",
            self.zone_radius,
            self.min_distance
        );
        CAMERA_HEIGHT.check_span(self.height)?;
        Ok(())
    }

    /// Draws a camera for a character whose torso is `torso`.
    pub fn sample(
        &self,
        rng: &mut crate::rng::Rng,
        intrinsics: Intrinsics,
        torso: &Torso,
    ) -> Camera {
        let (r0, r1) = (self.min_distance as f64, self.zone_radius as f64);
        // Uniform over the annulus area: r² is uniform in [r0², r1²].
        let r = (rng.uniform(r0 * r0, r1 * r1)).sqrt() as f32;
        let theta = rng.uniform(0.0, std::f64::consts::TAU) as f32;
        let h = rng.uniform(self.height[0] as f64, self.height[1] as f64) as f32;
        let centre = torso.ground_centre();
        let eye = centre + Vec3::new(r * theta.cos(), h, r * theta.sin());
        let target = torso.point(rng.f64() as f32, rng.f64() as f32);
        Camera::look_at(intrinsics, eye, target)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::rng::Rng;

    fn torso() -> Torso {
        Torso {
            left_hip: Vec3::new(0.1, 0.9, 0.0),
            right_hip: Vec3::new(-0.1, 0.9, 0.0),
            left_shoulder: Vec3::new(0.18, 1.45, 0.0),
            right_shoulder: Vec3::new(-0.18, 1.45, 0.0),
        }
    }

    #[test]
    fn project_unproject_round_trip() {
        let k = Intrinsics {
            width: 640,
            height: 480,
            fx: 585.0,
            fy: 590.0,
            cx: 320.0,
            cy: 240.0,
        };
        let p = Vec3::new(0.3, -0.2, 2.5);
        let [u, v] = k.project(p);
        assert!((k.unproject(u, v, p.z) - p).length() < 1e-6);
        assert_eq!(k.project(Vec3::new(0.0, 0.0, 3.0)), [320.0, 240.0]);
    }

    #[test]
    fn look_at_puts_the_target_on_the_optical_axis_and_keeps_up_up() {
        let k = Intrinsics::kinect_v2();
        let eye = Vec3::new(3.0, 1.2, -4.0);
        let target = Vec3::new(0.0, 1.0, 0.0);
        let cam = Camera::look_at(k, eye, target);
        let t = cam.world_to_camera.transform_point3(target);
        assert!(t.x.abs() < 1e-5 && t.y.abs() < 1e-5, "{t}");
        assert!((t.z - (target - eye).length()).abs() < 1e-5);
        // A point above the target appears higher in the image: smaller v, i.e. negative y.
        let above = cam.world_to_camera.transform_point3(target + Vec3::Y * 0.5);
        assert!(above.y < 0.0);
        assert!((cam.position() - eye).length() < 1e-5);
        // The camera frame is right-handed with x to the right.
        let right = cam
            .world_to_camera
            .transform_vector3((target - eye).cross(Vec3::Y));
        assert!(right.x > 0.0);
    }

    #[test]
    fn sampled_cameras_stay_in_the_zone_and_aim_at_the_torso() {
        let s = ViewSampling::default();
        let k = Intrinsics::kinect_v2();
        let t = torso();
        let mut rng = Rng::new(5);
        let mut far = 0;
        for _ in 0..2000 {
            let cam = s.sample(&mut rng, k, &t);
            let p = cam.position();
            let d = Vec3::new(p.x, 0.0, p.z).length();
            assert!(
                d >= s.min_distance - 1e-4 && d <= s.zone_radius + 1e-4,
                "{d}"
            );
            assert!(p.y >= s.height[0] - 1e-4 && p.y <= s.height[1] + 1e-4);
            if d > s.zone_radius * std::f32::consts::FRAC_1_SQRT_2 {
                far += 1;
            }
            // The torso centre projects near the image centre (the aim point is on the torso).
            let c = cam.world_to_camera.transform_point3(t.point(0.5, 0.5));
            let [u, v] = k.project(c);
            assert!(
                (u - k.cx).abs() < 120.0 && (v - k.cy).abs() < 200.0,
                "{u} {v}"
            );
        }
        // Uniform over the disk area: about half of the cameras lie beyond r/sqrt(2).
        let frac = far as f32 / 2000.0;
        assert!((frac - 0.5).abs() < 0.05, "{frac}");
    }
}
