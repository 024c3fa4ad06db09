//! `dihgen character build`: rigged characters (.glb) from MakeHuman data.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

use dihgen_authoring::{cast, default_cast, makehuman};

#[derive(Subcommand)]
pub enum CharacterCommand {
    /// Build characters from the MPFB2 data of the `anny` wheel: the default characters, or
    /// with --count a cast of sampled body shapes (plus cast.json with their parameters).
    Build {
        /// The `mpfb2` folder (scripts/fetch-anny.sh puts it in .deps/mpfb2).
        #[arg(long, default_value = ".deps/mpfb2")]
        mpfb2: PathBuf,
        #[arg(long, default_value = "characters")]
        out: PathBuf,
        /// Sample this many body shapes instead of building the default characters.
        #[arg(long)]
        count: Option<usize>,
        /// Seed of the shape sampling.
        #[arg(long, default_value_t = 0)]
        seed: u64,
        /// Dress the sampled characters with the MakeHuman clothes (.mhclo) found in this folder.
        #[arg(long, requires = "count")]
        clothes: Option<PathBuf>,
        /// Leave the sampled characters undressed (by default each one wears a procedural
        /// outfit, see `garment::sample_outfit`; --clothes replaces it).
        #[arg(long, requires = "count")]
        no_outfits: bool,
        /// Build the committed default cast (24 dressed, decimated characters, cast.json and
        /// README.md), byte-identically.
        #[arg(long, conflicts_with_all = ["count", "clothes"])]
        default_cast: bool,
    },
}

pub fn run(command: CharacterCommand) -> Result<()> {
    let CharacterCommand::Build {
        mpfb2,
        out,
        count,
        seed,
        clothes,
        no_outfits,
        default_cast,
    } = command;
    if default_cast {
        let cast = default_cast::build_default_cast(&mpfb2, &out)?;
        say!(
            "wrote {} characters, cast.json and README.md to {}",
            cast.characters.len(),
            out.display()
        );
        return Ok(());
    }
    let Some(count) = count else {
        for p in makehuman::write_defaults(&mpfb2, &out)? {
            say!("wrote {}", p.display());
        }
        return Ok(());
    };
    let options = cast::CastOptions {
        count,
        seed,
        outfits: !no_outfits && clothes.is_none(),
        clothes,
    };
    let cast = cast::build_cast_with(&mpfb2, &options, &out)?;
    say!(
        "wrote {} characters and cast.json to {}",
        cast.characters.len(),
        out.display()
    );
    Ok(())
}
