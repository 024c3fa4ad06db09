//! Per-sample cost of compositing + augmentation + noise on a 512×424 sample (no PNG decode),
//! and of inpainting a 512×424 frame with 10% missing pixels, on one core.
//!
//! `cargo run --release --example composite_bench`

use std::time::Instant;

use dihgen::augment::{AugmentConfig, Augmenter};
use dihgen::camera::Intrinsics;
use dihgen::composite::{composite_into, CompositeConfig, DepthSample};
use dihgen::inpaint::{InpaintOptions, Inpainter};
use dihgen::noise::{NoiseModel, Noiser};
use dihgen::rng::Rng;
use dihgen::sample::Keypoint;

fn main() {
    let k = Intrinsics::kinect_v2();
    let (w, h) = (k.width as usize, k.height as usize);
    // Background: a room (floor + back wall); body: an ellipse-ish silhouette of ~15% of the frame.
    let mut bg = vec![0f32; w * h];
    for v in 0..h {
        for u in 0..w {
            let ray_y = (v as f32 - k.cy) / k.fy;
            let floor = if ray_y > 0.01 {
                1.2 / ray_y
            } else {
                f32::INFINITY
            };
            bg[v * w + u] = floor.min(5.0);
        }
    }
    let mut depth = vec![0f32; w * h];
    let mut mask = vec![0u8; w * h];
    for v in 60..400 {
        for u in 200..310 {
            let (a, b) = ((u as f32 - 255.0) / 55.0, (v as f32 - 230.0) / 170.0);
            if a * a + b * b < 1.0 {
                depth[v * w + u] = 3.0 + 0.1 * (1.0 - a * a).sqrt();
                mask[v * w + u] = 1;
            }
        }
    }
    let kps: Vec<Keypoint> = dihgen::label::KEYPOINTS
        .iter()
        .enumerate()
        .map(|(i, n)| Keypoint {
            name: n.to_string(),
            world: [0.0; 3],
            camera: k
                .unproject(240.0 + (i % 3) as f32 * 15.0, 80.0 + i as f32 * 18.0, 3.0)
                .to_array(),
            pixel: [240.0 + (i % 3) as f32 * 15.0, 80.0 + i as f32 * 18.0],
            visibility: 2,
        })
        .collect();
    let body = DepthSample {
        intrinsics: k,
        depth,
        mask,
        people: vec![kps],
    };
    let cc = CompositeConfig::default();
    let ac = AugmentConfig {
        flip_probability: 0.5,
        ..Default::default()
    };
    let model = NoiseModel::kinect_v1();
    let (mut aug, mut noiser) = (Augmenter::new(), Noiser::new());
    let mut out = body.clone();
    let n = 1000;
    let (mut t_c, mut t_a, mut t_n) = (0.0, 0.0, 0.0);
    // FNV-1a over every output, to check that optimisations leave the results unchanged.
    let mut hash = 0xcbf2_9ce4_8422_2325u64;
    let mut mix = |bytes: &[u8]| {
        for b in bytes {
            hash = (hash ^ *b as u64).wrapping_mul(0x100_0000_01b3);
        }
    };
    for i in 0..n {
        let mut rng = Rng::for_item(1, i);
        let t0 = Instant::now();
        composite_into(&body, &bg, &cc, &mut out).unwrap();
        let t1 = Instant::now();
        noiser.apply(&mut out.depth, Some(&body.mask), &k, &model, &mut rng);
        let t2 = Instant::now();
        aug.apply(&mut out, &ac, &mut rng);
        let t3 = Instant::now();
        if i % 50 == 0 {
            mix(bytemuck::cast_slice(&out.depth));
            mix(&out.mask);
        }
        t_c += (t1 - t0).as_secs_f64();
        t_n += (t2 - t1).as_secs_f64();
        t_a += (t3 - t2).as_secs_f64();
    }
    let ms = |t: f64| t * 1e3 / n as f64;
    println!(
        "512x424 sample: composite {:.3} ms + noise (Kinect v1, body only) {:.3} ms + augment {:.3} ms = {:.3} ms",
        ms(t_c), ms(t_n), ms(t_a), ms(t_c + t_n + t_a)
    );
    // Whole-frame noise (fully synthetic scenes).
    let t0 = Instant::now();
    for i in 0..100 {
        let mut d = bg.clone();
        noiser.apply(&mut d, None, &k, &model, &mut Rng::new(i));
        if i % 10 == 0 {
            mix(bytemuck::cast_slice(&d));
        }
    }
    println!(
        "whole-frame Kinect v1 noise: {:.3} ms",
        t0.elapsed().as_secs_f64() * 10.0
    );

    // Inpainting: 10% of the pixels missing in blobs of 1–7 px.
    let mut rng = Rng::new(9);
    let mut hole = vec![false; w * h];
    let mut missing = 0;
    while missing < w * h / 10 {
        let (cx, cy, r) = (
            rng.below(w as u64) as i64,
            rng.below(h as u64) as i64,
            rng.below(4) as i64,
        );
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                if x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && missing < w * h / 10 {
                    let i = y as usize * w + x as usize;
                    if !hole[i] {
                        hole[i] = true;
                        missing += 1;
                    }
                }
            }
        }
    }
    let mut inp = Inpainter::new();
    let mut img = bg.clone();
    let runs = 50;
    let t0 = Instant::now();
    for _ in 0..runs {
        img.copy_from_slice(&bg);
        inp.inpaint_masked(
            &mut img,
            |i| hole[i],
            k.width,
            k.height,
            InpaintOptions::default(),
        )
        .unwrap();
    }
    mix(bytemuck::cast_slice(&img));
    println!("output checksum {hash:016x}");
    println!(
        "inpaint 512x424, {missing} px missing (10%), radius 3: {:.2} ms",
        t0.elapsed().as_secs_f64() * 1e3 / runs as f64
    );
}
