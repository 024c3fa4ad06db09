//! Part maps through the data path on rendered bodies: they follow the mask through
//! compositing and augmentation (left and right swapped on a flip), lose their ids where the
//! sensor noise removes depth, and their absence (schema 1) leaves every other byte as it was.

use std::sync::Arc;

use dihgen_data::augment::{AugmentConfig, Augmenter};
use dihgen_data::composite::{composite, CompositeConfig, Composited, DepthSample};
use dihgen_data::pipeline::{
    Backgrounds, Frame, Mode, NoisePreset, Outcome, Pipeline, PipelineConfig, Workspace,
};
use dihgen_types::fold::Fold;
use dihgen_types::part::{mirrored_id, MAX_PART_ID};
use dihgen_types::rng::Rng;
use dihgen_types::sample::SampleMeta;

use crate::pipeline::bodies;

/// Rendered bodies with a part map: the renderer's, or where it wrote none, one whose parts are
/// distinct regions of the mask's box (nine bands down, left and right halves apart).
fn bodies_with_parts(count: u64, seed: u64) -> Vec<(SampleMeta, DepthSample)> {
    let mut v = bodies(count, seed);
    for (_, b) in &mut v {
        if b.parts.is_empty() {
            b.parts = region_parts(&b.mask, b.intrinsics.width as usize);
        }
        assert!(b.parts.iter().any(|p| *p != 0));
    }
    v
}

fn region_parts(mask: &[u8], w: usize) -> Vec<u8> {
    let set = || mask.iter().enumerate().filter(|(_, m)| **m != 0);
    let (x0, x1) = set().fold((w, 0), |(a, b), (i, _)| (a.min(i % w), b.max(i % w)));
    let (y0, y1) = set().fold((usize::MAX, 0), |(a, b), (i, _)| {
        (a.min(i / w), b.max(i / w))
    });
    let xm = (x0 + x1) / 2;
    let bands = (y1 + 1 - y0).div_ceil(9);
    (0..mask.len())
        .map(|i| match mask[i] {
            0 => 0,
            _ => (1 + 2 * ((i / w - y0) / bands) + usize::from(i % w > xm)) as u8,
        })
        .collect()
}

/// A slanted wall with holes behind every pixel of `body`.
fn wall(body: &DepthSample) -> Vec<f32> {
    let w = body.intrinsics.width as usize;
    let far = body.depth.iter().fold(0.0f32, |a, d| a.max(*d)) + 0.5;
    (0..body.depth.len())
        .map(|i| match i % 13 {
            0 => 0.0,
            _ => far + 0.002 * (i % w) as f32,
        })
        .collect()
}

/// A pool of one wall frame in the body's camera, in every fold.
fn wall_frames(body: &DepthSample) -> Arc<Backgrounds> {
    let frames = [Fold::Train, Fold::Val, Fold::Test]
        .into_iter()
        .map(|fold| Frame {
            id: format!("wall-{fold}"),
            intrinsics: body.intrinsics,
            depth: wall(body),
            fold,
            synthetic: false,
        })
        .collect();
    Arc::new(Backgrounds::from_frames("walls", frames).unwrap())
}

/// Part ids are valid and set only on the mask and where there is depth.
fn assert_parts_on_seen_body(s: &DepthSample) {
    assert_eq!(s.parts.len(), s.mask.len());
    for (i, ((&p, &m), &d)) in s.parts.iter().zip(&s.mask).zip(&s.depth).enumerate() {
        assert!(
            p == 0 || (p <= MAX_PART_ID && m != 0 && d > 0.0),
            "pixel {i}: part {p}, mask {m}, depth {d}"
        );
    }
}

#[test]
fn part_maps_follow_a_rotated_flipped_composite() {
    let (_, body) = bodies_with_parts(1, 41).remove(0);
    let Composited::Done { sample: c, scale } =
        composite(&body, &wall(&body), &CompositeConfig::default()).unwrap()
    else {
        panic!("the wall behind the body rejected it");
    };
    assert_eq!((scale, &c.parts), (1.0, &body.parts));
    let k = c.intrinsics;
    let config = AugmentConfig {
        pixel_dropout: 0.2,
        rotation_probability: 1.0,
        rotation_max_deg: 30.0,
        scale: [0.9, 1.1],
        flip_probability: 1.0,
        crop: Some([k.width - 40, k.height - 30]),
    };
    // The same warp of a sample whose depth is its pixel index + 1 tells where each output
    // pixel was sampled from (0: outside the source).
    let mut tags = c.clone();
    tags.depth = (1..=c.depth.len()).map(|i| i as f32).collect();
    let (mut a, mut b) = (Augmenter::new(), Augmenter::new());
    for seed in 0..4 {
        let mut out = c.clone();
        let applied = a.apply(&mut out, &config, &mut Rng::new(seed));
        assert!(applied.flipped && applied.rotation_deg != 0.0 && applied.zeroed > 0);
        let mut src = tags.clone();
        let geometry_only = AugmentConfig {
            pixel_dropout: 0.0,
            ..config
        };
        b.apply(&mut src, &geometry_only, &mut Rng::new(seed));
        assert_eq!(src.intrinsics, out.intrinsics);
        let (mut swapped, mut dropped) = (0, 0);
        for i in 0..out.depth.len() {
            let (mask, part, depth) = match src.depth[i] as usize {
                0 => (0, 0, 0.0),
                j => (c.mask[j - 1], mirrored_id(c.parts[j - 1]), c.depth[j - 1]),
            };
            assert_eq!(out.mask[i], mask, "seed {seed}, pixel {i}");
            if out.depth[i] == 0.0 && depth > 0.0 {
                // Pixel dropout: the depth and the part go, the mask stays.
                dropped += 1;
                assert_eq!(out.parts[i], 0, "seed {seed}, pixel {i}");
            } else {
                assert_eq!(out.depth[i], depth, "seed {seed}, pixel {i}");
                assert_eq!(out.parts[i], part, "seed {seed}, pixel {i}");
                swapped += usize::from(part != 0 && part != c.parts[src.depth[i] as usize - 1]);
            }
        }
        assert_eq!(dropped, applied.zeroed);
        eprintln!("seed {seed}: {swapped} left/right ids swapped, {dropped} dropped");
        assert!(
            swapped > 1000,
            "seed {seed}: {swapped} left/right ids swapped"
        );
        assert_parts_on_seen_body(&out);
    }
}

#[test]
fn sensor_noise_clears_parts_exactly_where_it_removed_depth() {
    let samples = bodies_with_parts(3, 42);
    for preset in [NoisePreset::KinectV1, NoisePreset::KinectV2] {
        let clean_config = PipelineConfig::clean();
        let noisy_config = PipelineConfig {
            noise: preset,
            ..clean_config.clone()
        };
        let filled_config = PipelineConfig {
            inpaint: true,
            ..noisy_config.clone()
        };
        let mut cleared = 0;
        for (item, (meta, body)) in samples.iter().enumerate() {
            let bgs = wall_frames(body);
            let run = |config: &PipelineConfig| {
                let p = Pipeline::new(config, Some(bgs.clone())).unwrap();
                let mut ws = Workspace::new();
                let o = p
                    .process(&mut ws, body, meta, Fold::Train, 6, item as u64, Mode::Eval)
                    .unwrap();
                assert!(o.background.is_some());
                ws.take_sample().unwrap()
            };
            let (clean, noisy, filled) =
                (run(&clean_config), run(&noisy_config), run(&filled_config));
            assert_eq!(clean.parts, body.parts);
            assert_eq!(noisy.mask, clean.mask);
            for i in 0..noisy.parts.len() {
                let want = if noisy.depth[i] == 0.0 {
                    0
                } else {
                    clean.parts[i]
                };
                assert_eq!(noisy.parts[i], want, "{preset:?}: pixel {i}");
                cleared += usize::from(clean.parts[i] != 0 && want == 0);
            }
            // Inpainting fills the depth, not the parts.
            assert!(filled.depth.iter().all(|d| *d > 0.0));
            assert_eq!(filled.parts, noisy.parts);
        }
        eprintln!("{preset:?}: {cleared} parts cleared");
        assert!(cleared > 100, "{preset:?}: {cleared} parts cleared");
    }
}

/// The depth, mask and outcome of `samples` through `p`, with and without their part maps.
fn with_and_without_parts(
    p: &Pipeline,
    samples: &[(SampleMeta, DepthSample)],
    items: u64,
) -> usize {
    let (mut with, mut without) = (Workspace::new(), Workspace::new());
    let mut composited = 0;
    for (n, (meta, body)) in samples.iter().enumerate() {
        let schema1 = DepthSample {
            parts: Vec::new(),
            ..body.clone()
        };
        for item in 0..items {
            let item = n as u64 * items + item;
            let run = |ws: &mut Workspace, b: &DepthSample| -> (Outcome, DepthSample) {
                let o = p
                    .process(ws, b, meta, Fold::Train, 3, item, Mode::Train)
                    .unwrap();
                (o, ws.sample().clone())
            };
            let (oa, a) = run(&mut with, body);
            let (ob, b) = run(&mut without, &schema1);
            assert_eq!(oa, ob, "item {item}");
            let bits = |s: &DepthSample| s.depth.iter().map(|d| d.to_bits()).collect::<Vec<_>>();
            assert!(bits(&a) == bits(&b), "item {item}: depth differs");
            assert!(a.mask == b.mask, "item {item}: mask differs");
            assert!(b.parts.is_empty());
            assert_parts_on_seen_body(&a);
            assert!(a.parts.iter().any(|p| *p != 0));
            composited += usize::from(oa.background.is_some());
        }
    }
    composited
}

#[test]
fn samples_without_parts_run_as_before() {
    let samples = bodies_with_parts(2, 43);
    let config = PipelineConfig {
        noise: NoisePreset::KinectV1,
        inpaint: true,
        augment: AugmentConfig {
            rotation_probability: 0.7,
            scale: [0.9, 1.1],
            flip_probability: 0.5,
            ..AugmentConfig::default()
        },
        ..PipelineConfig::default()
    };
    // The embedded rooms (the same camera, synthetic: noised variants) and walls.
    let rooms = Pipeline::open(&PipelineConfig {
        backgrounds: Some("default".into()),
        ..config.clone()
    })
    .unwrap();
    assert!(with_and_without_parts(&rooms, &samples, 4) > 0);
    let walls = Pipeline::new(&config, Some(wall_frames(&samples[0].1))).unwrap();
    assert!(with_and_without_parts(&walls, &samples, 4) > 0);
    // The 7-Scenes frames: another camera, so the body is resampled into it.
    if let Some(dir) = dihgen_testkit::seven_scenes() {
        let frames = Pipeline::open(&PipelineConfig {
            backgrounds: Some(dir),
            ..config
        })
        .unwrap();
        with_and_without_parts(&frames, &samples, 6);
    }
}
