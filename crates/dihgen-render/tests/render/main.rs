//! The wgpu and CPU rasterisers: conventions, exact depth, agreement between the two.

mod render;
