//! `dihgen mocap author`: the default motion clips (.bvh) in the CMU skeleton.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

#[derive(Subcommand)]
pub enum MocapCommand {
    /// Write the procedurally authored default clips.
    Author {
        #[arg(long, default_value = "mocap")]
        out: PathBuf,
    },
}

pub fn run(command: MocapCommand) -> Result<()> {
    let MocapCommand::Author { out } = command;
    for p in dihgen_authoring::motion::author_defaults(&out)? {
        say!("wrote {}", p.display());
    }
    Ok(())
}
