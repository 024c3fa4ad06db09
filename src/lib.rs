//! dihgen: synthetic depth datasets of people, and the tools around them.
//!
//! Data flows one way through the modules:
//! assets (`bvh`, `character`, `makehuman`) → posed body (`retarget`, `skin`) →
//! camera (`camera`) → render (`render`) → labels (`label`) → shards (`shard`, `dataset`).

pub mod bvh;
pub mod camera;
pub mod character;
pub mod label;
pub mod render;
pub mod rng;
pub mod sample;
