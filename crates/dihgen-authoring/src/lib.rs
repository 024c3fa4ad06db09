//! Authoring the embedded defaults: MakeHuman characters ([`makehuman`]), sampled casts
//! ([`cast`], [`default_cast`]), garments ([`garment`] procedural, [`clothes`] from MakeHuman
//! assets), mesh decimation ([`decimate`]), the glb writer ([`glb`]) and the default motion
//! clips ([`motion`]). Only `dihgen character build` and `dihgen mocap author` use this crate.

pub mod cast;
pub mod clothes;
pub mod decimate;
pub mod default_cast;
pub mod garment;
pub mod glb;
pub mod makehuman;
pub mod motion;
