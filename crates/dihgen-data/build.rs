//! Embeds the default backgrounds (`backgrounds/` at the repository root: depth PNGs, their
//! JSON sidecars and `camera-intrinsics.txt`, by file name; README.md stays out).

use std::fmt::Write as _;
use std::path::PathBuf;

fn main() {
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap()).join("../..");
    let root = std::fs::canonicalize(&root).unwrap_or(root);
    let dir = root.join("backgrounds");
    println!("cargo:rerun-if-changed={}", dir.display());
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|rd| rd.filter_map(|e| e.ok()).map(|e| e.path()).collect())
        .unwrap_or_default();
    files.retain(|p| {
        p.extension()
            .is_some_and(|e| e == "png" || e == "json" || e == "txt")
    });
    files.sort();
    let mut code = String::new();
    writeln!(
        code,
        "/// Embedded files of `{}` (depth PNGs, sidecars, intrinsics): (file name, bytes).",
        dir.display()
    )
    .unwrap();
    writeln!(code, "pub const BACKGROUNDS: &[(&str, &[u8])] = &[").unwrap();
    for f in files {
        let name = f.file_name().unwrap().to_string_lossy().into_owned();
        writeln!(
            code,
            "    ({name:?}, include_bytes!({:?})),",
            f.display().to_string()
        )
        .unwrap();
    }
    writeln!(code, "];").unwrap();
    let out = PathBuf::from(std::env::var("OUT_DIR").unwrap()).join("embedded.rs");
    std::fs::write(out, code).unwrap();
}
