//! Procedural geometry that is rendered with people: furnished rooms, rendered into the depth
//! backgrounds of `dihgen backgrounds build`.

pub mod room;
