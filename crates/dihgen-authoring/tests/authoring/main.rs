//! Building characters, casts, garments and clips from the real MakeHuman data.

mod cast;
mod character_build;
mod decimate_depth;
mod default_cast;
mod garment;
mod motion;
