//! The `dihgen` binary and its tests, with the `train` feature: bakes the folder of the libtorch that torch-sys linked (its `links` metadata) in as
//! an rpath, with symlinks resolved so that the wheel's own `$ORIGIN`-relative rpaths (CUDA
//! libraries) resolve too. .cargo/config.toml points torch-sys at scripts/setup-torch.sh's venv.

fn main() {
    println!("cargo:rerun-if-changed=build.rs");
    if let Some(lib) = std::env::var_os("DEP_TCH_LIBTORCH_LIB") {
        let lib = std::fs::canonicalize(&lib).unwrap_or_else(|_| lib.into());
        println!("cargo:rustc-link-arg=-Wl,-rpath,{}", lib.display());
    }
}
