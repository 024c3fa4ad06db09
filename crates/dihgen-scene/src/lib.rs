//! Procedural geometry that is rendered with people: furnished rooms, rendered into the depth
//! backgrounds of `dihgen backgrounds build`, and the props that support a person (seats).

pub mod mesh;
pub mod prop;
pub mod room;
