//! One module per command: its arguments (clap) and what it runs. Commands write to stdout
//! through [`say!`] and [`say_raw!`], which end the program quietly when stdout is a closed pipe
//! (`dihgen render ... | head -1`) and report other write errors.

use std::io::Write;

/// Prints a formatted line to stdout (see [`write_stdout`]).
macro_rules! say {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!("{}\n", format_args!($($arg)*)))?
    };
}

/// Prints formatted text to stdout without a newline (see [`write_stdout`]).
macro_rules! say_raw {
    ($($arg:tt)*) => {
        $crate::cli::write_stdout(format_args!($($arg)*))?
    };
}

/// `override_given!(config <- flags: a, b)`: each of the fields `a`, `b` of `config` becomes
/// that of `flags` where the flag was given (`Some`), so that flags override a config file.
macro_rules! override_given {
    ($config:ident <- $flags:ident: $($field:ident),+ $(,)?) => {
        $(
            if let Some(v) = $flags.$field {
                $config.$field = v;
            }
        )+
    };
}

pub mod backgrounds;
pub mod bench;
pub mod character;
pub mod eval;
pub mod export;
pub mod infer;
pub mod inpaint;
pub mod mocap;
pub mod plot;
pub mod preview;
pub mod render;
pub mod train;
pub mod validate;
pub mod view;

/// Writes to stdout and flushes. A closed pipe (the reader exited) ends the program quietly with
/// success, as for any Unix filter; another error is returned naming stdout.
pub fn write_stdout(text: std::fmt::Arguments) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match out.write_fmt(text).and_then(|()| out.flush()) {
        Ok(()) => Ok(()),
        Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => std::process::exit(0),
        Err(e) => Err(anyhow::Error::new(e).context("writing to stdout")),
    }
}

/// The error of the commands that need libtorch in a build without it.
#[cfg(not(feature = "train"))]
fn needs_libtorch() -> anyhow::Result<()> {
    anyhow::bail!(
        "this dihgen was built without the `train` feature (libtorch): run \
         scripts/setup-torch.sh, then use `cargo run --release --features train -- ...`"
    )
}
