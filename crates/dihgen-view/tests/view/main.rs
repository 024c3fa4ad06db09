//! Previews of datasets.

mod preview;
