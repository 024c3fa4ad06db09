//! Evaluation: [`predictions`] (the pose results file), [`associate`] (part association with
//! PAFs), [`metrics`] (the paper's precision/recall protocol), [`report`] and [`plot`] (tables
//! and figures), [`coco`] (export) and [`overlay`] (skeletons drawn on depth); [`infer`] runs a
//! network behind its [`infer::Engine`] trait over frames and datasets, [`oracle`] scores the
//! ground-truth maps through the same decoding (its upper bound), and [`fps`] times it.

pub mod associate;
pub mod coco;
pub mod fps;
pub mod infer;
pub mod metrics;
pub mod oracle;
pub mod overlay;
pub mod plot;
pub mod predictions;
pub mod report;
