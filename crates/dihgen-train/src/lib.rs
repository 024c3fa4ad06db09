//! The libtorch (tch) trainer: the networks ([`rpm`], [`cpm`], [`net`]), the training loop
//! ([`train`]), the inference engine of checkpoints ([`engine`]) and the FPS protocol on them
//! ([`fps`]). The only crate that links libtorch; what the networks and a run are is described
//! without it in `dihgen_model`.

pub mod cpm;
pub mod engine;
pub mod fps;
pub mod net;
pub mod rpm;
pub mod train;
