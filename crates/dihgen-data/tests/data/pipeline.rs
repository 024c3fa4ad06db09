//! The data path on real inputs: rendered bodies composited over the real Kinect v1 frames of
//! the shared 7-Scenes folder (other intrinsics than the bodies: the resampling policy), with
//! noise and augmentation; fold-tied background pools, matched frames, reproducibility and the
//! finished sample's labels.

use std::sync::Arc;

use dihgen_data::composite::DepthSample;
use dihgen_data::pipeline::{
    self, Backgrounds, Mode, NoisePreset, Pipeline, PipelineConfig, Workspace,
};
use dihgen_format::codec::Plane;
use dihgen_format::manifest::Dataset;
use dihgen_types::camera::Intrinsics;
use dihgen_types::fold::Fold;
use dihgen_types::sample::{BackgroundRef, SampleMeta};
use dihgen_types::{label, part};

/// The rendered bodies of `render --count <count> --seed <seed>`, with their part maps.
pub(crate) fn bodies(count: u64, seed: u64) -> Vec<(SampleMeta, DepthSample)> {
    let dir = dihgen_testkit::render_dataset(count, seed);
    let ds = Dataset::open(dir.path()).unwrap();
    ds.samples()
        .map(|r| {
            let r = r.unwrap();
            let k = r.meta.intrinsics;
            let depth = Plane {
                width: k.width,
                height: k.height,
                data: r.depth_mm.clone(),
            };
            let mask = Plane {
                width: k.width,
                height: k.height,
                data: r.mask.clone(),
            };
            let parts = r.parts.as_ref().map(|p| Plane {
                width: k.width,
                height: k.height,
                data: p.clone(),
            });
            let body = pipeline::body_sample(&r.meta, &depth, &mask, parts.as_ref()).unwrap();
            assert_eq!(body.parts, r.parts.clone().unwrap_or_default());
            // The loader's direct decode gives the same sample.
            let depth_png =
                dihgen_format::codec::encode_depth_mm_png(&r.depth_mm, k.width, k.height);
            let mask_png = dihgen_format::codec::encode_mask_png(&r.mask, k.width, k.height);
            let parts_png = r
                .parts
                .as_ref()
                .map(|p| dihgen_format::codec::encode_mask_png(p, k.width, k.height).unwrap());
            let mut direct = pipeline::reproject(&body, Intrinsics::kinect_v2());
            let mut buf = Vec::new();
            pipeline::decode_body_into(
                &r.meta,
                &depth_png.unwrap(),
                &mask_png.unwrap(),
                parts_png.as_deref(),
                &mut direct,
                &mut buf,
            )
            .unwrap();
            assert_eq!(direct, body);
            (r.meta, body)
        })
        .collect()
}

/// `config` over the shared 7-Scenes frames; `None` without them.
fn seven_scenes(config: &PipelineConfig) -> Option<PipelineConfig> {
    Some(PipelineConfig {
        backgrounds: Some(dihgen_testkit::seven_scenes()?),
        ..config.clone()
    })
}

/// The default data path with Kinect v1 noise over the shared 7-Scenes frames.
fn kinect_v1_over_seven_scenes() -> Option<PipelineConfig> {
    seven_scenes(&PipelineConfig {
        noise: NoisePreset::KinectV1,
        ..PipelineConfig::default()
    })
}

#[test]
fn bodies_over_real_frames_stay_in_front_with_consistent_labels() {
    let Some(config) = seven_scenes(&PipelineConfig::clean()) else {
        return;
    };
    let p = Pipeline::open(&config).unwrap();
    let bgs = p.backgrounds().unwrap();
    assert_eq!(bgs.frames().len(), 50);
    assert!(!bgs.pool(Fold::Val).is_empty() && !bgs.pool(Fold::Test).is_empty());
    let mut ws = Workspace::new();
    let mut composited = 0;
    for (item, (meta, body)) in bodies(12, 31).iter().enumerate() {
        let o = p
            .process(&mut ws, body, meta, Fold::Train, 9, item as u64, Mode::Eval)
            .unwrap();
        let s = ws.sample();
        let Some(id) = &o.background else {
            continue;
        };
        composited += 1;
        let frame = bgs.get(id).unwrap();
        // Background folds are tied to the sample's fold.
        let fold = meta.fold.unwrap_or(Fold::Train);
        assert_eq!(frame.fold, fold, "{id}");
        // Resampled into the background's Kinect v1 camera.
        assert!(o.resampled);
        assert_eq!(s.intrinsics, frame.intrinsics);
        assert_eq!(s.depth.len(), 640 * 480);
        let mut body_px = 0;
        for ((&d, &m), &b) in s.depth.iter().zip(&s.mask).zip(&frame.depth) {
            if m != 0 {
                body_px += 1;
                assert!(d > 0.0);
                if b > 0.0 {
                    assert!(
                        d <= b - config.margin + 1e-4,
                        "body {d} behind background {b}"
                    );
                }
            } else {
                assert_eq!(d, b);
            }
        }
        assert!(body_px > 0);
        for kp in &s.people[0] {
            if kp.visibility == 0 {
                continue;
            }
            // Re-projected through the background camera, inside it, and depth-tested against
            // the composite.
            let q = s.intrinsics.project(glam::Vec3::from_array(kp.camera));
            assert!((q[0] - kp.pixel[0]).abs() < 1e-3 && (q[1] - kp.pixel[1]).abs() < 1e-3);
            let (u, v) = (kp.pixel[0].round() as usize, kp.pixel[1].round() as usize);
            assert!(u < 640 && v < 480, "{}: {:?}", kp.name, kp.pixel);
            let i = v * 640 + u;
            let d = s.depth[i];
            let visible = if s.parts.is_empty() {
                // Schema 1: only depth in front hides a keypoint.
                !(d > 0.0 && d < kp.camera[2] - label::SCHEMA1_TOLERANCE_M)
            } else {
                // Its own body part, at most the tolerance (or the surface reach) in front.
                let rule = &part::SEEN_THROUGH[label::keypoint_index(&kp.name).unwrap()];
                let reach = match rule.reach {
                    part::Reach::Joint => config.visibility_tolerance,
                    part::Reach::Surface(r) => r,
                };
                s.mask[i] == 1
                    && rule.parts.iter().any(|p| p.id() == s.parts[i])
                    && d > 0.0
                    && d >= kp.camera[2] - reach
            };
            assert_eq!(kp.visibility, if visible { 2 } else { 1 }, "{}", kp.name);
        }
        // The part map was resampled with the mask.
        if !body.parts.is_empty() {
            assert_eq!(s.parts.len(), s.mask.len());
            assert!(s.parts.iter().any(|p| *p != 0));
            for (&p, &m) in s.parts.iter().zip(&s.mask) {
                assert!(p == 0 || m != 0, "part {p} off the mask");
            }
        }
        let finished = pipeline::finished_meta(meta, s, &o);
        dihgen_format::shard::validate_meta(&finished).unwrap();
        assert_eq!(finished.intrinsics, frame.intrinsics);
        assert_eq!(
            finished.people[0].mask_area as usize,
            s.mask.iter().filter(|m| **m == 1).count()
        );
    }
    // The office frames are mostly within 1–3 m while bodies stand up to 8 m away, so many
    // draws are rejected (min_scale 0.5); at least one body must have found a frame.
    eprintln!("{composited} of 12 bodies composited over 7-Scenes frames");
    assert!(composited >= 1, "no body composited");
}

#[test]
fn training_mode_is_reproducible_and_uses_the_fold_pools_and_matched_frames() {
    let Some(config) = kinect_v1_over_seven_scenes() else {
        return;
    };
    let p = Pipeline::open(&config).unwrap();
    let samples = bodies(3, 32);
    let mut ws = Workspace::new();
    let mut run = |meta: &SampleMeta, body: &DepthSample, item: u64| {
        let o = p
            .process(&mut ws, body, meta, Fold::Train, 4, item, Mode::Train)
            .unwrap();
        (o, ws.sample().clone())
    };
    let (meta, body) = &samples[0];
    let (o1, s1) = run(meta, body, 7);
    let (o2, s2) = run(meta, body, 7);
    assert_eq!(o1, o2);
    assert_eq!(s1, s2);
    let zeroed = o1.augment.unwrap().zeroed;
    assert!(zeroed > 0, "pixel dropout removed nothing");
    let (_, s3) = run(meta, body, 8);
    assert_ne!(s1.depth, s3.depth);

    // A validation-fold body only ever sees validation-fold frames.
    let bgs = p.backgrounds().unwrap();
    let mut val = meta.clone();
    val.fold = Some(Fold::Val);
    for item in 0..20 {
        if let (
            pipeline::Outcome {
                background: Some(id),
                ..
            },
            _,
        ) = run(&val, body, item)
        {
            assert_eq!(bgs.get(&id).unwrap().fold, Fold::Val, "{id}");
        }
    }

    // A body rendered for a frame is composited over exactly that frame (same intrinsics: no
    // resampling); here the body is re-seen in the frame's camera first to give it a match.
    let frame = &bgs.frames()[bgs.pool(Fold::Train)[3]];
    let mut matched_body = pipeline::reproject(body, frame.intrinsics);
    // Bring the body close so that it clears every frame.
    for d in matched_body.depth.iter_mut() {
        *d *= 0.3;
    }
    for kp in matched_body.people.iter_mut().flatten() {
        kp.camera.iter_mut().for_each(|c| *c *= 0.3);
    }
    let mut m = meta.clone();
    m.intrinsics = frame.intrinsics;
    m.background = Some(BackgroundRef {
        id: frame.id.clone(),
        floor: [0.0, -1.0, 0.0, 1.2],
    });
    let clean = Pipeline::new(
        &PipelineConfig::clean(),
        Some(Arc::new(
            Backgrounds::from_frames("7scenes", bgs.frames().to_vec()).unwrap(),
        )),
    )
    .unwrap();
    let o = clean
        .process(&mut ws, &matched_body, &m, Fold::Train, 4, 0, Mode::Eval)
        .unwrap();
    assert!(o.matched && !o.resampled);
    assert_eq!(o.background.as_deref(), Some(frame.id.as_str()));
    let finished = pipeline::finished_meta(&m, ws.sample(), &o);
    assert_eq!(finished.background, m.background);
}

#[test]
fn inpainting_fills_every_hole_of_noised_composites_and_keeps_the_rest() {
    let Some(holes_kept) = kinect_v1_over_seven_scenes() else {
        return;
    };
    let filled = PipelineConfig {
        inpaint: true,
        ..holes_kept.clone()
    };
    let (a, b) = (
        Pipeline::open(&holes_kept).unwrap(),
        Pipeline::open(&filled).unwrap(),
    );
    let (mut wa, mut wb) = (Workspace::new(), Workspace::new());
    let mut composited = 0;
    for (item, (meta, body)) in bodies(24, 31).iter().enumerate() {
        let run = |p: &Pipeline, ws: &mut Workspace, mode| {
            let o = p
                .process(ws, body, meta, Fold::Train, 5, item as u64, mode)
                .unwrap();
            (o, ws.sample().clone())
        };
        let (oa, sa) = run(&a, &mut wa, Mode::Eval);
        let (ob, sb) = run(&b, &mut wb, Mode::Eval);
        // The same draws and labels; only the holes differ.
        assert_eq!(oa.background, ob.background);
        assert_eq!((&sa.mask, &sa.people), (&sb.mask, &sb.people));
        let missing: Vec<usize> = (0..sa.depth.len())
            .filter(|&i| dihgen_data::inpaint::is_missing(sa.depth[i]))
            .collect();
        if oa.background.is_none() {
            assert_eq!((ob.inpainted, sb.depth), (0, sa.depth));
            continue;
        }
        composited += 1;
        assert!(missing.len() > 1000, "{} holes", missing.len());
        assert_eq!(ob.inpainted, missing.len());
        let (lo, hi) = sa
            .depth
            .iter()
            .filter(|d| **d > 0.0)
            .fold((f32::MAX, 0.0f32), |(lo, hi), d| (lo.min(*d), hi.max(*d)));
        for (i, (&da, &db)) in sa.depth.iter().zip(&sb.depth).enumerate() {
            if da > 0.0 {
                assert_eq!(da, db, "pixel {i} was not a hole");
            } else {
                assert!(
                    (lo..=hi).contains(&db),
                    "pixel {i}: {db} outside {lo}..{hi}"
                );
            }
        }
        // Training applies the augmentation after the fill: its dropout zeros stay.
        let (ot, st) = run(&b, &mut wb, Mode::Train);
        let dropped = st.depth.iter().filter(|d| **d == 0.0).count();
        assert!(ot.augment.is_some() && dropped > 0, "{dropped}");
    }
    assert!(composited >= 2, "{composited}");
}
