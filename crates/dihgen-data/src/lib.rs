//! The training-time data path, shared by `dihgen train` and `render --composite`: depth
//! backgrounds, compositing, sensor noise, inpainting, augmentation and ground-truth maps.
//! No libtorch in here.

pub mod augment;
pub mod background;
pub mod composite;
pub mod inpaint;
pub mod loader;
pub mod maps;
pub mod noise;
pub mod pipeline;
pub mod simd;
pub mod timing;

/// The embedded default backgrounds (`backgrounds/` at the repository root, by build.rs).
pub mod embedded {
    include!(concat!(env!("OUT_DIR"), "/embedded.rs"));
}
