//! Embeds the default characters (`characters/*.glb`) and motion clips (`mocap/*.bvh` with
//! their `*.json` sidecars) of the repository root in the binary, so that `dihgen render` works
//! from any directory with no other files.

use std::fmt::Write as _;
use std::path::{Path, PathBuf};

fn listing(dir: &Path, ext: &str) -> Vec<PathBuf> {
    let mut files: Vec<PathBuf> = std::fs::read_dir(dir)
        .map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    files.retain(|p| p.extension().is_some_and(|e| e == ext));
    files.sort();
    files
}

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap()).join("../..");
    let root = std::fs::canonicalize(&root).unwrap_or(root);
    let mut code = String::new();
    let characters = root.join("characters");
    println!("cargo:rerun-if-changed={}", characters.display());
    writeln!(
        code,
        "/// Embedded `glb` files of `{}`: (file stem, bytes).",
        characters.display()
    )
    .unwrap();
    writeln!(code, "pub const CHARACTERS: &[(&str, &[u8])] = &[").unwrap();
    for f in listing(&characters, "glb") {
        let stem = f.file_stem().unwrap().to_string_lossy().into_owned();
        writeln!(
            code,
            "    ({stem:?}, include_bytes!({:?})),",
            f.display().to_string()
        )
        .unwrap();
    }
    writeln!(code, "];").unwrap();
    let mocap = root.join("mocap");
    println!("cargo:rerun-if-changed={}", mocap.display());
    writeln!(
        code,
        "/// Embedded `bvh` files of `{}` with their `json` sidecars: (file stem, BVH bytes, \
         sidecar bytes).",
        mocap.display()
    )
    .unwrap();
    writeln!(
        code,
        "/// An embedded clip: file stem, BVH bytes, sidecar bytes.\n\
         pub type Motion = (&'static str, &'static [u8], Option<&'static [u8]>);"
    )
    .unwrap();
    writeln!(code, "pub const MOTIONS: &[Motion] = &[").unwrap();
    for f in listing(&mocap, "bvh") {
        let stem = f.file_stem().unwrap().to_string_lossy().into_owned();
        let side = f.with_extension("json");
        let side = if side.is_file() {
            format!("Some(include_bytes!({:?}))", side.display().to_string())
        } else {
            "None".to_string()
        };
        writeln!(
            code,
            "    ({stem:?}, include_bytes!({:?}), {side}),",
            f.display().to_string()
        )
        .unwrap();
    }
    writeln!(code, "];").unwrap();
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("embedded.rs");
    std::fs::write(out, code).unwrap();
}
