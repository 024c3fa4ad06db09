//! Embeds the default characters (`characters/*.glb`) and motion clips (`mocap/*.bvh`) of the
//! repository root in the binary, so that `dihgen render` works from any directory with no other
//! files.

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
    for (dir, ext, name) in [
        ("characters", "glb", "CHARACTERS"),
        ("mocap", "bvh", "MOTIONS"),
    ] {
        let dir = root.join(dir);
        println!("cargo:rerun-if-changed={}", dir.display());
        writeln!(
            code,
            "/// Embedded `{ext}` files of `{}`: (file stem, bytes).",
            dir.display()
        )
        .unwrap();
        writeln!(code, "pub const {name}: &[(&str, &[u8])] = &[").unwrap();
        for f in listing(&dir, ext) {
            let stem = f.file_stem().unwrap().to_string_lossy().into_owned();
            writeln!(
                code,
                "    ({stem:?}, include_bytes!({:?})),",
                f.display().to_string()
            )
            .unwrap();
        }
        writeln!(code, "];").unwrap();
    }
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("embedded.rs");
    std::fs::write(out, code).unwrap();
}
