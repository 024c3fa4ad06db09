//! `dihgen backgrounds build`: procedural indoor depth backgrounds with known floor planes.

use std::path::PathBuf;

use anyhow::Result;
use clap::Subcommand;

use dihgen_scene::room::{self, RoomOptions};

#[derive(Subcommand)]
pub enum BackgroundsCommand {
    /// Render furnished rooms from robot-like camera poses into a background folder: 16-bit
    /// millimeter PNGs, a JSON sidecar per frame (floor plane, camera pose, free standing
    /// areas) and camera-intrinsics.txt.
    Build {
        #[arg(long, default_value_t = 32)]
        count: u64,
        #[arg(long, default_value_t = 0)]
        seed: u64,
        #[arg(long)]
        out: PathBuf,
        /// kinect_v2, kinect_v1 or fx,fy,cx,cy,w,h.
        #[arg(long, default_value = "kinect_v2")]
        intrinsics: String,
        /// Camera z beyond which depth is 0 (no data), meters.
        #[arg(long, default_value_t = 8.0)]
        max_range: f32,
    },
}

pub fn run(command: BackgroundsCommand) -> Result<()> {
    let BackgroundsCommand::Build {
        count,
        seed,
        out,
        intrinsics,
        max_range,
    } = command;
    let options = RoomOptions {
        intrinsics: room::parse_intrinsics(&intrinsics)?,
        max_range_m: max_range,
        ..Default::default()
    };
    let r = room::build_set(&out, count, seed, &options)?;
    say!(
        "wrote {} backgrounds to {} ({:.1} KiB) in {:.2} s ({:.1} frames/s)",
        r.frames,
        out.display(),
        r.bytes as f64 / 1024.0,
        r.seconds,
        r.frames as f64 / r.seconds
    );
    Ok(())
}
