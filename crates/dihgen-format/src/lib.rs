//! dihgen's on-disk formats: image [`codec`]s, [`atomic`] writes, the WebDataset [`shard`]s with
//! their sidecars, the dataset [`manifest`], the one reader of shard files and
//! dataset [`index`], the sidecars of [`background`] frames and motion [`clip`]s, and the
//! [`validate`] check of a whole written dataset.

pub mod atomic;
pub mod background;
pub mod clip;
pub mod codec;
pub mod index;
pub mod manifest;
pub mod shard;
pub mod validate;
