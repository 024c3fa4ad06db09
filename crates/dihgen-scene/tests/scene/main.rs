//! Procedural rooms: floors, stand areas, determinism and the embedded default set.

mod rooms;
