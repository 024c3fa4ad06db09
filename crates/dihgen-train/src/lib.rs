//! The libtorch (tch) trainer: the networks ([`rpm`], [`cpm`], [`net`]), the training loop
//! ([`train`]), inference with a checkpoint ([`infer`]) and the FPS protocol ([`fps`]). The only
//! crate that links libtorch.

pub mod cpm;
pub mod fps;
pub mod infer;
pub mod net;
pub mod rpm;
pub mod train;
