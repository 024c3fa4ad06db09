//! dihgen: synthetic depth datasets of people, and the tools around them.
//!
//! Data flows one way through the modules:
//! - assets: `bvh` (motion capture), `character` (rigged glTF), `makehuman`, `cast` and `clothes`
//!   (the character builder), `glb` (its writer), `motion` (default clips), `assets` (embedded
//!   defaults);
//! - posed body: `retarget`, `pose_select`, `skin`;
//! - camera: `camera`; render: `render`; labels: `label`, `sample`;
//! - shards: `shard`, `dataset` (the render run), `split` (identity-disjoint folds);
//! - training-time processing: `background` (with `room`, procedural backgrounds), `composite`,
//!   `augment`, `noise`, `inpaint`;
//! - training (feature `train`, tch): `maps` (ground truth), `net`, `rpm`, `cpm`, `train`;
//! - evaluation: `predictions` (pose results file), `associate` (part association), `metrics`,
//!   `report` (the results table), `overlay` (skeleton images), `infer` and `fps` (feature `train`);
//! - exporters and viewers: `coco`, `preview`; plus `config`, `rng` and `bench`.

pub mod assets;
pub mod associate;
pub mod augment;
pub mod background;
pub mod bench;
pub mod bvh;
pub mod camera;
pub mod cast;
pub mod character;
pub mod clothes;
pub mod coco;
pub mod composite;
pub mod config;
#[cfg(feature = "train")]
pub mod cpm;
pub mod dataset;
pub mod decimate;
pub mod default_cast;
#[cfg(feature = "train")]
pub mod fps;
pub mod garment;
pub mod glb;
#[cfg(feature = "train")]
pub mod infer;
pub mod inpaint;
pub mod label;
pub mod makehuman;
pub mod maps;
pub mod metrics;
pub mod motion;
#[cfg(feature = "train")]
pub mod net;
pub mod noise;
pub mod overlay;
pub mod pipeline;
pub mod plot;
pub mod pose_select;
pub mod predictions;
pub mod preview;
pub mod render;
pub mod report;
pub mod retarget;
pub mod rng;
pub mod room;
#[cfg(feature = "train")]
pub mod rpm;
pub mod sample;
pub mod shard;
pub mod simd;
pub mod skin;
pub mod split;
#[cfg(feature = "train")]
pub mod train;
pub mod view;
