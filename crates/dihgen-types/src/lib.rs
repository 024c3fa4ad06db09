//! The shared vocabulary of dihgen: what every later stage of the data flow speaks.
//!
//! - [`camera`]: the pinhole camera model (intrinsics, world-to-camera) and the paper's random
//!   views; [`floor`]: the floor plane of a view.
//! - [`label`]: the 17 keypoints and 16 limbs, and labelling from rendered buffers; [`part`]: the
//!   body parts of the part maps and which parts each keypoint is seen through.
//! - [`sample`]: the per-sample metadata written next to every depth image; [`fold`]: the
//!   identity-disjoint train/val/test folds.
//! - [`rng`]: seeded, splittable random streams (every sample owns one).
//! - [`draw`]: the depth colormap shared by previews, overlays and the viewer.
//! - [`bounds`]: the valid ranges of numeric settings, checked when a configuration is read.

pub mod bounds;
pub mod camera;
pub mod draw;
pub mod floor;
pub mod fold;
pub mod label;
pub mod part;
pub mod rng;
pub mod sample;
