//! dihgen's on-disk formats: image codecs, atomic writes, the WebDataset shards with their
//! sidecars and manifest, and the sidecars of background frames.

pub mod background;
pub mod shard;
