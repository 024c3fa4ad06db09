//! `train` feature: bakes libtorch's lib folder (`$LIBTORCH/lib`, set by .cargo/config.toml to
//! the venv of scripts/setup-torch.sh) into the `dihgen` binary and its tests as an rpath, with
//! symlinks resolved so that the wheel's own `$ORIGIN`-relative rpaths (CUDA libraries) resolve
//! too. Without the feature nothing links libtorch and this does nothing.

fn main() {
    if std::env::var_os("CARGO_FEATURE_TRAIN").is_none() {
        return;
    }
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let Some(libtorch) = std::env::var_os("LIBTORCH") else {
        return;
    };
    let lib = std::path::PathBuf::from(libtorch).join("lib");
    println!("cargo:rerun-if-changed={}", lib.display());
    let lib = std::fs::canonicalize(&lib).unwrap_or(lib);
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
}
