//! Posed bodies and the render run.
//!
//! Data flows: [`bvh`] (motion capture) and [`character`] (rigged glTF), with the embedded
//! defaults in [`assets`], checked to be [`plausible`] bodies → [`retarget`] (the clip onto the
//! character), [`pose_select`] (distinct frames), [`skin`] → the camera and rendering
//! (`dihgen_render`) → [`rig`] (where the keypoints sit), [`parts`] (which body part each
//! triangle is), [`support`] (seats under sitting people) and labels → shards, all driven by [`run`] with its [`config`] and the
//! identity-disjoint folds of [`split`]. [`bench`] times a run.

pub mod assets;
pub mod bench;
pub mod bvh;
pub mod character;
pub mod config;
pub mod coverage;
pub mod parts;
pub mod plausible;
pub mod pose_select;
pub mod retarget;
pub mod rig;
pub mod run;
pub mod skin;
pub mod split;
pub mod support;
