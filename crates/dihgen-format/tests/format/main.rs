//! The on-disk formats on real and synthetic datasets: shards, sidecars, manifests, codecs.

mod shard;
