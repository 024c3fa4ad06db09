//! Embeds the default characters (characters/*.glb) and motion clips (mocap/*.bvh) in the binary,
//! so that `dihgen render` works from any directory with no other files.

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
    let root = PathBuf::from(std::env::var("CARGO_MANIFEST_DIR").unwrap());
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
    // The default backgrounds: depth PNGs, their JSON sidecars and camera-intrinsics.txt, by
    // file name (README.md stays out).
    let dir = root.join("backgrounds");
    println!("cargo:rerun-if-changed={}", dir.display());
    writeln!(
        code,
        "/// Embedded files of `{}` (depth PNGs, sidecars, intrinsics): (file name, bytes).",
        dir.display()
    )
    .unwrap();
    writeln!(code, "pub const BACKGROUNDS: &[(&str, &[u8])] = &[").unwrap();
    let mut files: Vec<PathBuf> = ["png", "json", "txt"]
        .iter()
        .flat_map(|ext| listing(&dir, ext))
        .collect();
    files.sort();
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

    if std::env::var_os("CARGO_FEATURE_TRAIN").is_some() {
        libtorch_rpath();
    }
}

/// `train` feature: bakes libtorch's lib folder (`$LIBTORCH/lib`, set by .cargo/config.toml to
/// the venv of scripts/setup-torch.sh) into every linked target as an rpath, with symlinks
/// resolved so that the wheel's own `$ORIGIN`-relative rpaths (CUDA libraries) resolve too.
fn libtorch_rpath() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let Some(libtorch) = std::env::var_os("LIBTORCH") else {
        return;
    };
    let lib = PathBuf::from(libtorch).join("lib");
    println!("cargo:rerun-if-changed={}", lib.display());
    let lib = std::fs::canonicalize(&lib).unwrap_or(lib);
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
}
