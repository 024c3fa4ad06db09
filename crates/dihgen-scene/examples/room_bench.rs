//! Time per frame of the procedural backgrounds: layout + geometry + render, and PNG encoding.
//!
//! `cargo run --release --example room_bench [FRAMES]` (one thread; `backgrounds build` runs
//! frames in parallel on all cores).

use std::time::Instant;

use dihgen_scene::room::{encode_depth_png_small, generate, RoomOptions};

fn main() -> anyhow::Result<()> {
    let n: u64 = std::env::args()
        .nth(1)
        .map(|s| s.parse())
        .transpose()?
        .unwrap_or(24);
    let o = RoomOptions::default();
    let k = o.intrinsics;
    let (mut gen, mut enc, mut fast, mut bytes, mut fast_bytes) = (0.0, 0.0, 0.0, 0, 0);
    for i in 0..n {
        let t = Instant::now();
        let f = generate(0, i, &o)?;
        gen += t.elapsed().as_secs_f64();
        let t = Instant::now();
        bytes += encode_depth_png_small(&f.depth, k.width, k.height)?.len();
        enc += t.elapsed().as_secs_f64();
        let t = Instant::now();
        fast_bytes += dihgen_format::codec::encode_depth_png(&f.depth, k.width, k.height)?.len();
        fast += t.elapsed().as_secs_f64();
    }
    let ms = |s: f64| s * 1e3 / n as f64;
    println!(
        "{n} frames {}×{}: generate {:.1} ms, encode (backgrounds) {:.1} ms / {:.1} KiB, encode (shard setting) {:.1} ms / {:.1} KiB per frame",
        k.width,
        k.height,
        ms(gen),
        ms(enc),
        bytes as f64 / 1024.0 / n as f64,
        ms(fast),
        fast_bytes as f64 / 1024.0 / n as f64
    );
    Ok(())
}
