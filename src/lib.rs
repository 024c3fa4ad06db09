//! dihgen: synthetic depth datasets of people, and the tools around them.
//!
//! Data flows one way through the modules:
//! assets (`bvh`, `character`, `makehuman`, `glb`, `motion`, `assets`) → posed body (`retarget`,
//! `skin`) → camera (`camera`) → render (`render`) → labels (`label`, `sample`) → shards
//! (`shard`, `dataset`) → exporters and viewers (`coco`, `preview`), with `config` and `bench`
//! around the run.

pub mod assets;
pub mod bench;
pub mod bvh;
pub mod camera;
pub mod character;
pub mod coco;
pub mod config;
#[cfg(feature = "train")]
pub mod cpm;
pub mod dataset;
pub mod glb;
pub mod label;
pub mod makehuman;
pub mod maps;
pub mod motion;
#[cfg(feature = "train")]
pub mod net;
pub mod preview;
pub mod render;
pub mod retarget;
pub mod rng;
#[cfg(feature = "train")]
pub mod rpm;
pub mod sample;
pub mod shard;
pub mod skin;
#[cfg(feature = "train")]
pub mod train;
