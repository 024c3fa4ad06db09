//! Renderer throughput at 512×424 with a MakeHuman-sized body (~14k vertices, ~28k triangles).
//!
//! `cargo run --example render_throughput [-- --images N]` prints images/s for batch sizes 1, 8
//! and 32, synchronous and pipelined (two batches in flight), with the time split per image and
//! the process CPU time per image (all threads, including the CPU rasteriser's).
//! `--batch N` runs only that batch size; `--cull` enables back-face culling; `--cpu-only` skips
//! wgpu and measures only the CPU rasteriser ([`SoftRenderer`]); `--no-parts` renders without the
//! part map (the body has 18 parts, in latitude bands, sorted like a character's triangles).

use std::time::Instant;

use anyhow::{bail, Context, Result};
use glam::Vec3;

use dihgen_render::{ellipsoid_mesh, Frame, MeshRef, RenderOptions, Renderer, Scene, SoftRenderer};
use dihgen_types::camera::Intrinsics;

/// Distinct body poses (vertex sets), like skinning output for consecutive samples.
const POSES: usize = 32;

fn main() -> Result<()> {
    let mut images = 256usize;
    let mut batches = vec![1usize, 8, 32];
    let mut options = RenderOptions::default();
    let mut cpu_only = false;
    let mut args = std::env::args().skip(1);
    while let Some(a) = args.next() {
        match a.as_str() {
            "--images" => {
                let v = args.next().context("--images needs a number")?;
                images = v
                    .parse()
                    .with_context(|| format!("--images: bad number {v:?}"))?;
            }
            "--batch" => {
                let v = args.next().context("--batch needs a number")?;
                batches = vec![v
                    .parse()
                    .with_context(|| format!("--batch: bad number {v:?}"))?];
            }
            "--cull" => options.cull_back_faces = true,
            "--cpu-only" => cpu_only = true,
            "--no-parts" => options.parts = false,
            other => bail!(
                "unknown argument {other:?} (expected --images N, --batch N, --cull, --cpu-only, \
                 --no-parts)"
            ),
        }
    }
    let k = Intrinsics::kinect_v2();
    let (base, indices) = ellipsoid_mesh(Vec3::ZERO, Vec3::new(0.35, 0.9, 0.25), 120, 118);
    let poses: Vec<Vec<Vec3>> = (0..POSES)
        .map(|i| {
            let t = i as f32 / POSES as f32;
            let offset = Vec3::new(
                0.4 * (t * std::f32::consts::TAU).sin(),
                0.05 * t,
                2.0 + 0.3 * t,
            );
            base.iter().map(|&p| p + offset).collect()
        })
        .collect();
    println!(
        "body: {} vertices, {} triangles",
        base.len(),
        indices.len() / 3
    );
    // Triangles are generated ring by ring, so equal bands are consecutive runs.
    let triangles = indices.len() / 3;
    let parts: Vec<u8> = (0..triangles)
        .map(|t| (1 + t * 18 / triangles) as u8)
        .collect();
    let scenes: Vec<Scene> = poses
        .iter()
        .map(|p| Scene {
            meshes: vec![MeshRef {
                positions: p,
                indices: &indices,
                mask_id: 1,
                parts: &parts,
            }],
        })
        .collect();
    let empty: Vec<Scene> = (0..POSES).map(|_| Scene::default()).collect();

    let first = SoftRenderer::new(k, options)?.render(&scenes[..1])?;
    let covered = first[0].mask.iter().filter(|&&m| m != 0).count();
    println!(
        "coverage: {:.1}% of the image",
        100.0 * covered as f64 / first[0].mask.len() as f64
    );

    if !cpu_only {
        let mut renderer = Renderer::new(k, options)?;
        println!(
            "device: {}, options {options:?}",
            renderer.device_description()
        );

        println!(
            "{:<24} {:>5} {:>9} {:>7} | per image ms: {:>7} {:>7} {:>8} {:>7}",
            "run", "batch", "images/s", "cpu ms", "upload", "encode", "gpu_wait", "unpack"
        );
        for &batch in &batches {
            for pipelined in [false, true] {
                run(&mut renderer, &scenes, batch, images, pipelined, "body")?;
            }
        }
        run(
            &mut renderer,
            &empty,
            32,
            images,
            true,
            "empty (clear+readback)",
        )?;
    }
    let soft = SoftRenderer::new(k, options)?;
    println!("device: {}", soft.device_description());
    for &batch in &batches {
        let mut frames: Vec<Frame> = Vec::new();
        soft.render_into(&scenes[..batch.min(scenes.len())], &mut frames)?;
        let (start, cpu0) = (Instant::now(), cpu_seconds());
        let mut done = 0;
        for i in 0..images.div_ceil(batch) {
            let first = (i * batch) % scenes.len();
            soft.render_into(
                &scenes[first..(first + batch).min(scenes.len())],
                &mut frames,
            )?;
            done += frames.len();
        }
        let secs = start.elapsed().as_secs_f64();
        let cpu = match (cpu0, cpu_seconds()) {
            (Some(a), Some(b)) => format!("{:.2}", 1e3 * (b - a) / done as f64),
            _ => "n/a".to_string(),
        };
        println!(
            "{:<24} {batch:>5} {:>9.1} {cpu:>7}",
            "body, CPU rasteriser",
            done as f64 / secs
        );
    }
    Ok(())
}

/// Renders `images` images in batches of `batch` and prints the rate and time split.
fn run(
    r: &mut Renderer,
    scenes: &[Scene],
    batch: usize,
    images: usize,
    pipelined: bool,
    what: &str,
) -> Result<()> {
    let batches = images.div_ceil(batch);
    let pick = |i: usize| {
        let start = (i * batch) % scenes.len();
        let end = (start + batch).min(scenes.len());
        &scenes[start..end]
    };
    // Warm up the targets and staging buffers for this batch size.
    let mut frames: Vec<Frame> = Vec::new();
    let t = r.submit(pick(0))?;
    r.wait_into(t, &mut frames)?;
    r.reset_stats();
    let start = Instant::now();
    let cpu0 = cpu_seconds();
    let mut done = 0usize;
    if pipelined {
        let mut in_flight = Some(r.submit(pick(0))?);
        for i in 1..=batches {
            let next = if i < batches {
                Some(r.submit(pick(i))?)
            } else {
                None
            };
            let ticket = in_flight.take().expect("a batch is in flight");
            r.wait_into(ticket, &mut frames)?;
            done += frames.len();
            in_flight = next;
        }
    } else {
        for i in 0..batches {
            let t = r.submit(pick(i))?;
            r.wait_into(t, &mut frames)?;
            done += frames.len();
        }
    }
    let secs = start.elapsed().as_secs_f64();
    let cpu = match (cpu0, cpu_seconds()) {
        (Some(a), Some(b)) => format!("{:.2}", 1e3 * (b - a) / done as f64),
        _ => "n/a".to_string(),
    };
    let s = r.stats();
    let per = |d: std::time::Duration| 1e3 * d.as_secs_f64() / s.images as f64;
    let label = format!("{what}{}", if pipelined { ", pipelined" } else { "" });
    println!(
        "{label:<24} {batch:>5} {:>9.1} {cpu:>7} | per image ms: {:>7.3} {:>7.3} {:>8.3} {:>7.3}",
        done as f64 / secs,
        per(s.upload),
        per(s.encode),
        per(s.gpu_wait),
        per(s.unpack)
    );
    Ok(())
}

/// User + system CPU time of this process (all threads) from /proc, in seconds (Linux only).
fn cpu_seconds() -> Option<f64> {
    let stat = std::fs::read_to_string("/proc/self/stat").ok()?;
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let rest = &stat[stat.rfind(')')? + 2..];
    let fields: Vec<&str> = rest.split_whitespace().collect();
    let ticks: f64 = fields.get(11)?.parse::<f64>().ok()? + fields.get(12)?.parse::<f64>().ok()?;
    Some(ticks / 100.0)
}
