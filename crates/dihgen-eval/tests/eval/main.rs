//! Association, the precision/recall protocol and COCO export on real and synthetic data.

mod associate;
mod coco;
mod metrics;
