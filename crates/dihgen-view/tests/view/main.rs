//! Previews of datasets and the viewer's drawing.

mod preview;
mod segments;
