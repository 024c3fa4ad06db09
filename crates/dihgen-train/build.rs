//! Bakes libtorch's lib folder (`$LIBTORCH/lib`, set by .cargo/config.toml to the venv of
//! scripts/setup-torch.sh) into this crate's tests and examples as an rpath, with symlinks
//! resolved so that the wheel's own `$ORIGIN`-relative rpaths (CUDA libraries) resolve too. The
//! `dihgen` binary's build.rs does the same for the CLI.

fn main() {
    println!("cargo:rerun-if-env-changed=LIBTORCH");
    let Some(libtorch) = std::env::var_os("LIBTORCH") else {
        return;
    };
    let lib = std::path::PathBuf::from(libtorch).join("lib");
    println!("cargo:rerun-if-changed={}", lib.display());
    let lib = std::fs::canonicalize(&lib).unwrap_or(lib);
    println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
}
