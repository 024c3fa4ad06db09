//! The render run's scene composition on the embedded characters and clips: identity-disjoint
//! folds, pose-diversity frames, mirroring, multi-person scenes and their occlusion labels.

use std::collections::BTreeSet;
use std::path::{Path, PathBuf};
use std::process::Command;

use glam::Vec3;

use dihgen_authoring::motion::plausibility::AIRBORNE_CLASSES;
use dihgen_data::background::{BackgroundConfig, BackgroundSet};
use dihgen_format::manifest::Dataset;
use dihgen_synth::config::RenderConfig;
use dihgen_synth::run::{Generator, PersonSpec};
use dihgen_testkit::assert_mentions;
use dihgen_testkit::dir::files;
use dihgen_types::camera::Camera;
use dihgen_types::sample::{Person, SampleMeta};

use crate::samples;

/// `dihgen render` on the CPU rasteriser into `out`, with `args`.
fn render_cmd(out: &Path, args: &[&str]) -> Command {
    let mut cmd = crate::dihgen();
    cmd.args(["render", "--no-progress", "--renderer", "cpu", "--out"])
        .arg(out)
        .args(args);
    cmd
}

/// Runs [`render_cmd`], asserting that it succeeds.
fn render(out: &Path, args: &[&str]) {
    crate::run_ok(&mut render_cmd(out, args));
}

/// Runs [`render_cmd`], asserting that it fails; returns its stderr.
fn refused(out: &Path, args: &[&str]) -> String {
    crate::run_err(&mut render_cmd(out, args))
}

/// Writes `toml` into the config file `dir/name`; returns its path.
fn config_file(dir: &Path, name: &str, toml: &str) -> PathBuf {
    let path = dir.join(name);
    std::fs::write(&path, toml).unwrap();
    path
}

/// The arguments of a run of `config` composited over the matched frames of the default rooms.
fn composite_args(config: &Path) -> [&str; 5] {
    let config = config.to_str().unwrap();
    [
        "--config",
        config,
        "--backgrounds",
        "default",
        "--composite",
    ]
}

/// The embedded characters and clips on the CPU rasteriser.
fn cpu_generator() -> Generator {
    Generator::new(RenderConfig {
        renderer: dihgen_synth::config::RendererKind::Cpu,
        ..Default::default()
    })
    .unwrap()
}

/// The index of the clip called `name` among `generator`'s.
fn clip(generator: &Generator, name: &str) -> usize {
    generator
        .clip_ids()
        .iter()
        .position(|c| *c == name)
        .unwrap()
}

/// The index of the frame of `set` whose file is called `name`.
fn frame_index(set: &BackgroundSet, name: &str) -> Option<usize> {
    set.frames
        .iter()
        .position(|(p, _)| p.file_name().unwrap().to_str() == Some(name))
}

fn world(p: &Person, name: &str) -> Vec3 {
    Vec3::from(p.keypoints.iter().find(|k| k.name == name).unwrap().world)
}

/// The clips of a dataset whose action class leaves the floor (jumps and hops): their frames in
/// flight stand above it, so floor contact is checked on the others.
fn airborne_clips(dir: &Path) -> BTreeSet<String> {
    Dataset::open(dir)
        .unwrap()
        .manifest()
        .poses
        .iter()
        .filter(|p| AIRBORNE_CLASSES.contains(&p.class.as_str()))
        .map(|p| p.clip.clone())
        .collect()
}

/// The body's own left, from its head: up × forward, up along the neck (from Neck to Head) and
/// forward from the head centre to between the eyes, so that it holds also when the body bends
/// over and the face looks at the floor.
fn body_left(p: &Person) -> Vec3 {
    let f = (world(p, "LeftEye") + world(p, "RightEye")) * 0.5 - world(p, "Head");
    let up = world(p, "Head") - world(p, "Neck");
    up.cross(f).normalize()
}

#[test]
fn folds_are_identity_disjoint_and_recorded_in_samples_and_manifest() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    render(&dir, &["--count", "24", "--seed", "4", "--shard-size", "8"]);
    let manifest = Dataset::open(&dir).unwrap().manifest().clone();
    assert_eq!(manifest.folds.len(), 3);
    let names: Vec<&str> = manifest.folds.iter().map(|f| f.name.as_str()).collect();
    assert_eq!(names, ["train", "val", "test"]);
    let mut all_chars = BTreeSet::new();
    let mut all_clips = BTreeSet::new();
    for f in &manifest.folds {
        assert!(!f.characters.is_empty() && !f.clips.is_empty(), "{f:?}");
        for c in &f.characters {
            assert!(all_chars.insert(c.clone()), "character {c} in two folds");
        }
        for c in &f.clips {
            assert!(all_clips.insert(c.clone()), "clip {c} in two folds");
        }
    }
    let recs = samples(&dir);
    let mut images = [0u64; 3];
    for s in &recs {
        let fold = s.meta.fold.expect("fold recorded");
        let k = names.iter().position(|n| *n == fold.as_str()).unwrap();
        images[k] += 1;
        let p = &s.meta.people[0];
        assert!(
            manifest.folds[k].characters.contains(&p.character),
            "{}",
            s.key
        );
        assert!(manifest.folds[k].clips.contains(&p.clip), "{}", s.key);
    }
    for (f, n) in manifest.folds.iter().zip(images) {
        assert_eq!(f.images, n, "{}", f.name);
        assert!((f.image_fraction - n as f64 / 24.0).abs() < 1e-12);
    }

    // The same generator: every frame comes from its clip's distinct poses, and the folds
    // approach the paper's 85/5/10 over many images.
    let generator = Generator::new(RenderConfig {
        count: 24,
        seed: 4,
        ..Default::default()
    })
    .unwrap();
    let clips = generator.clip_ids();
    for s in &recs {
        let p = &s.meta.people[0];
        let m = clips.iter().position(|c| *c == p.clip).unwrap();
        assert!(generator.distinct_frames(m).contains(&p.frame), "{}", s.key);
    }
    for (c, poses) in clips.iter().zip(&manifest.poses) {
        assert_eq!(*c, poses.clip);
        let m = clips.iter().position(|x| x == c).unwrap();
        assert_eq!(poses.distinct, generator.distinct_frames(m).len() as u64);
        assert!(poses.distinct <= poses.candidates, "{poses:?}");
    }
    // Distinct poses are counted once over the library: a clip may add none of its own, but
    // every fold draws from some.
    for f in &manifest.folds {
        let own = manifest
            .poses
            .iter()
            .filter(|p| f.clips.contains(&p.clip))
            .map(|p| p.distinct)
            .sum::<u64>();
        assert!(own > 0, "fold {} has no distinct pose", f.name);
    }
    let mut counts = [0usize; 3];
    for i in 0..20_000 {
        counts[generator.fold_of_sample(i).unwrap()] += 1;
    }
    for (n, target) in counts.iter().zip([0.85, 0.05, 0.10]) {
        assert!((*n as f64 / 20_000.0 - target).abs() < 0.01, "{counts:?}");
    }

    // Too few characters for folds: a clear error that names the way out.
    let male = dihgen_testkit::repo().join("characters/m01.glb");
    let one = tmp.path().join("one");
    let msg = refused(
        &one,
        &["--count", "1", "--characters", male.to_str().unwrap()],
    );
    assert_mentions(&msg, &["at least 3 distinct characters", "--no-folds"]);
}

#[test]
fn character_weights_steer_the_draw() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("w.toml");
    // Every default character but m05 weighted 0.
    let mut text = String::from("count = 12\n[folds]\nenabled = false\n[character_weights]\n");
    for sex in ["f", "m"] {
        for n in 1..=12 {
            if format!("{sex}{n:02}") != "m05" {
                text += &format!("{sex}{n:02} = 0.0\n");
            }
        }
    }
    std::fs::write(&cfg, text).unwrap();
    let dir = tmp.path().join("d");
    render(&dir, &["--config", cfg.to_str().unwrap()]);
    for s in samples(&dir) {
        assert_eq!(s.meta.people[0].character, "m05");
        assert_eq!(s.meta.fold, None);
    }
    std::fs::write(&cfg, "[character_weights]\nnobody = 2.0\n").unwrap();
    let msg = refused(&tmp.path().join("e"), &["--config", cfg.to_str().unwrap()]);
    assert_mentions(&msg, &["nobody", "m05"]);
}

#[test]
fn mirrored_poses_keep_left_keypoints_on_the_body_left() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    render(
        &dir,
        &[
            "--count",
            "16",
            "--seed",
            "2",
            "--mirror",
            "0.5",
            "--no-folds",
        ],
    );
    let recs = samples(&dir);
    let mirrored = recs.iter().filter(|s| s.meta.people[0].mirrored).count();
    assert!((3..=13).contains(&mirrored), "{mirrored} of 16 mirrored");
    for s in &recs {
        let p = &s.meta.people[0];
        let left = body_left(p);
        for (l, r) in [("LeftShoulder", "RightShoulder"), ("LeftHip", "RightHip")] {
            let across = world(p, l) - world(p, r);
            assert!(
                across.dot(left) > 0.05,
                "{} (mirrored {}): {l} is on the body's right",
                s.key,
                p.mirrored
            );
        }
    }
    // The flag is written only when set.
    let json = |m: &SampleMeta| serde_json::to_string(m).unwrap();
    for s in &recs {
        assert_eq!(
            json(&s.meta).contains("\"mirrored\""),
            s.meta.people[0].mirrored
        );
    }

    // A mirrored pose is the reflection of the original with sides swapped.
    let generator = cpu_generator();
    let walk = clip(&generator, "walk_000");
    let k = generator.config().intrinsics;
    let camera = Camera::look_at(k, Vec3::new(0.0, 1.3, 3.5), Vec3::new(0.0, 1.0, 0.0));
    let spec = |mirrored| PersonSpec {
        character: 0,
        clip: walk,
        frame: 20,
        mirrored,
        placement: None,
    };
    let a = generator.render_scene(0, &camera, &[spec(false)]).unwrap();
    let b = generator.render_scene(0, &camera, &[spec(true)]).unwrap();
    let (pa, pb) = (&a.meta.people[0], &b.meta.people[0]);
    for (i, kp) in pb.keypoints.iter().enumerate() {
        let other = &pa.keypoints[dihgen_types::label::mirrored(i)];
        let reflected = Vec3::from(other.world) * Vec3::new(-1.0, 1.0, 1.0);
        assert!(
            (Vec3::from(kp.world) - reflected).length() < 0.01,
            "{}: {:?} vs reflected {reflected}",
            kp.name,
            kp.world
        );
    }
    assert_ne!(a.mask, b.mask);
}

#[test]
fn multi_person_runs_are_deterministic_with_one_mask_id_per_person() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, split) = (tmp.path().join("a"), tmp.path().join("split"));
    let args = [
        "--count",
        "8",
        "--seed",
        "6",
        "--shard-size",
        "3",
        "--people",
        "2..4",
    ];
    render(&a, &args);
    for i in ["1", "0"] {
        let mut v = args.to_vec();
        v.extend(["--shard-count", "2", "--shard-index", i]);
        render(&split, &v);
    }
    assert!(files(&a) == files(&split), "split multi-person run differs");
    let mut sizes = BTreeSet::new();
    for s in samples(&a) {
        let people = &s.meta.people;
        sizes.insert(people.len());
        assert!((2..=4).contains(&people.len()), "{}", s.key);
        for (i, p) in people.iter().enumerate() {
            assert_eq!(p.mask_id as usize, i + 1);
            let area = s.mask.iter().filter(|m| **m == p.mask_id).count() as u32;
            assert_eq!(p.mask_area, area, "{} person {i}", s.key);
            assert!(area > 0, "{} person {i} invisible", s.key);
            // Kept apart on the floor (joints ≥ 0.5 m; keypoints sit on or near joints).
            for q in &people[i + 1..] {
                for a in &p.keypoints {
                    for b in &q.keypoints {
                        let (a, b) = (Vec3::from(a.world), Vec3::from(b.world));
                        let d = ((a.x - b.x).powi(2) + (a.z - b.z).powi(2)).sqrt();
                        assert!(d > 0.35, "{}: people {d} m apart", s.key);
                    }
                }
            }
        }
        let props = !s.meta.props.is_empty();
        assert!(s
            .mask
            .iter()
            .all(|m| (*m as usize) <= people.len() || (props && *m == 255)));
        for (mm, m) in s.depth_mm.iter().zip(&s.mask) {
            assert_eq!(*mm > 0, *m > 0);
        }
    }
    assert!(sizes.len() >= 2, "people counts drawn: {sizes:?}");

    let msg = refused(&tmp.path().join("bad"), &["--people", "0..5"]);
    assert!(msg.contains("1..4"), "{msg}");
}

#[test]
fn a_person_behind_another_has_its_hidden_keypoints_occluded() {
    let generator = cpu_generator();
    let stand = clip(&generator, "idle_000");
    let k = generator.config().intrinsics;
    // Camera at 1.2 m looking along +z; the front person at 2.5 m, the other 2 m behind it and
    // shifted 0.4 m sideways, so its body is partly hidden and partly visible.
    let camera = Camera::look_at(k, Vec3::new(0.0, 1.2, 0.0), Vec3::new(0.0, 1.0, 5.0));
    let front = PersonSpec {
        character: 0,
        clip: stand,
        frame: 0,
        mirrored: false,
        placement: Some((0.3, [0.0, 2.5])),
    };
    let back = PersonSpec {
        character: 1,
        placement: Some((-0.4, [0.4, 4.5])),
        ..front
    };
    let scene = generator.render_scene(7, &camera, &[front, back]).unwrap();
    assert_eq!(
        scene,
        generator.render_scene(7, &camera, &[front, back]).unwrap()
    );
    let w = k.width as usize;
    let ids: BTreeSet<u8> = scene.mask.iter().copied().collect();
    assert_eq!(ids, BTreeSet::from([0, 1, 2]));
    let (p1, p2) = (&scene.meta.people[0], &scene.meta.people[1]);
    for p in [p1, p2] {
        let area = scene.mask.iter().filter(|m| **m == p.mask_id).count() as u32;
        assert_eq!(p.mask_area, area);
    }
    // The back person alone: nothing hides it.
    let alone = generator.render_scene(7, &camera, &[back]).unwrap();
    let alone_p = &alone.meta.people[0];
    assert!(
        alone_p.mask_area > p2.mask_area,
        "the front person hides nothing"
    );
    let (mut hidden, mut seen) = (0, 0);
    for (kp, solo) in p2.keypoints.iter().zip(&alone_p.keypoints) {
        assert_eq!(kp.pixel, solo.pixel);
        if kp.visibility == 0 {
            continue;
        }
        let pixel = kp.pixel[1].round() as usize * w + kp.pixel[0].round() as usize;
        if scene.mask[pixel] == 1 {
            // Behind the front body: occluded, although it is visible without it.
            assert_eq!(kp.visibility, 1, "{} behind the front person", kp.name);
            if solo.visibility == 2 {
                hidden += 1;
            }
        } else {
            assert_eq!(kp.visibility, solo.visibility, "{}", kp.name);
            seen += 1;
        }
    }
    assert!(hidden >= 3 && seen >= 3, "hidden {hidden}, seen {seen}");
    // The front person's labels are those it has alone.
    let front_alone = generator.render_scene(7, &camera, &[front]).unwrap();
    assert_eq!(front_alone.meta.people[0].keypoints, p1.keypoints);
}

/// Renders 10 samples for backgrounds `source` (`extra` TOML lines added) and checks them
/// against the frames of `set`: tied folds, the recorded floor, feet on it and bodies in front.
fn check_background_run(source: &str, extra: &str, set: &BackgroundSet) {
    let tmp = tempfile::tempdir().unwrap();
    let toml = format!(
        "count = 10\nseed = 3\nshard_size = 5\npeople = [1, 2]\n{extra}\n\
         [backgrounds]\nsource = {source:?}\n"
    );
    let cfg = config_file(tmp.path(), "bg.toml", &toml);
    let (dir, split) = (tmp.path().join("d"), tmp.path().join("split"));
    let c = cfg.to_str().unwrap();
    render(&dir, &["--config", c]);
    for i in ["1", "0"] {
        render(
            &split,
            &["--config", c, "--shard-count", "2", "--shard-index", i],
        );
    }
    assert!(files(&dir) == files(&split), "split background run differs");

    let airborne = airborne_clips(&dir);
    let (mut feet_checked, mut pixels) = (0, 0);
    for s in samples(&dir) {
        let m = &s.meta;
        let k = m.intrinsics;
        assert_eq!(k, set.intrinsics);
        let r = m.background.as_ref().expect("background recorded");
        let name = r.id.strip_prefix("default/").unwrap_or(&r.id);
        assert_eq!(set.is_embedded(), r.id.starts_with("default/"), "{}", r.id);
        let frame = frame_index(set, name)
            .unwrap_or_else(|| panic!("{}: unknown background {}", s.key, r.id));
        // Tied folds: a train body only on a train background, and so on.
        assert_eq!(m.fold, Some(set.frames[frame].1), "{}", s.key);
        // The recorded floor is the frame's (known or fitted) floor, and it is the world's y = 0.
        let bg = set.load(frame).unwrap();
        let plane = bg.floor.expect("frame with a floor");
        let n = Vec3::new(r.floor[0], r.floor[1], r.floor[2]);
        assert!((n - plane.normal).length() < 1e-5 && (r.floor[3] - plane.offset).abs() < 1e-5);
        let w2c = glam::Mat4::from_cols_array_2d(&m.world_to_camera).transpose();
        for p in [
            Vec3::ZERO,
            Vec3::X * 3.0,
            Vec3::Z * 3.0,
            Vec3::new(-2.0, 0.0, 1.0),
        ] {
            let c = w2c.transform_point3(p);
            assert!(
                (n.dot(c) + r.floor[3]).abs() < 1e-3,
                "{}: world floor off the plane",
                s.key
            );
        }
        for person in &m.people {
            // A seated person stands on the floor together with the seat, which may hide the
            // soles: their pixels count together.
            let seated = m.props.iter().any(|p| p.supports == Some(person.mask_id));
            let mut lowest = f32::INFINITY;
            for (i, (&mm, &id)) in s.depth_mm.iter().zip(&s.mask).enumerate() {
                if id != person.mask_id && !(seated && id == 255) {
                    continue;
                }
                let (u, v) = ((i % k.width as usize) as f32, (i / k.width as usize) as f32);
                let b = bg.depth[i];
                let z = mm as f32 / 1000.0;
                // In front of the background at every body pixel; where the background is the
                // floor the soles touch it, so there it may be level with the body.
                let on_floor = b > 0.0 && (n.dot(k.unproject(u, v, b)) + r.floor[3]).abs() < 0.05;
                assert!(
                    b == 0.0 || z < b || (on_floor && z <= b + 0.02),
                    "{}: body pixel ({u}, {v}) at {z} m behind the background at {b} m",
                    s.key
                );
                pixels += 1;
                let p = k.unproject(u, v, z);
                lowest = lowest.min(n.dot(p) + r.floor[3]);
            }
            if person.mask_area == 0 {
                continue;
            }
            assert!(lowest > -0.02, "{}: body {lowest} m below the floor", s.key);
            let ankles_seen = person
                .keypoints
                .iter()
                .filter(|kp| kp.name.ends_with("Ankle"))
                .all(|kp| kp.visibility == 2);
            if ankles_seen && !airborne.contains(&person.clip) {
                eprintln!(
                    "{} person {}: lowest body point {lowest:.4} m above the floor",
                    s.key, person.mask_id
                );
                assert!(lowest < 0.02, "{}: feet {lowest} m above the floor", s.key);
                feet_checked += 1;
            }
        }
    }
    assert!(
        feet_checked >= 3 && pixels > 10_000,
        "feet {feet_checked}, pixels {pixels}"
    );
}

#[test]
fn bodies_rendered_for_real_backgrounds_stand_on_their_floor_in_front_of_them() {
    let Some(frames) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let folds = BackgroundConfig {
        folds: [0.5, 0.25, 0.25],
        ..BackgroundConfig::default()
    };
    let set = BackgroundSet::open(&frames, &folds).unwrap();
    // The 7-Scenes cameras look down at desks from close by: bodies are often cut at the hips,
    // and no head is ever in view, so the framing must allow cut heads. Only 12 of the 50 frames
    // show floor where someone can stand in view, some from a camera 0.2–0.5 m above it; folds
    // of a half and two quarters give each fold one of them.
    check_background_run(
        frames.to_str().unwrap(),
        "[labels]\nmin_keypoints_in_image = 4\n[camera]\nheight = [0.2, 2.0]\n\
         [folds]\nfractions = [0.5, 0.25, 0.25]\n[framing]\nhead_outside_fraction = 1.0",
        &set,
    );
}

#[test]
fn background_frames_where_nobody_can_stand_are_left_out_with_a_clear_error() {
    let Some(frames) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let frames = frames.to_str().unwrap();
    let args = ["--count", "2", "--seed", "1", "--backgrounds", frames];
    let err = refused(&tmp.path().join("d"), &args);
    // Before any draw: which frames were left out and why, and what to relax.
    assert_mentions(
        &err,
        &[
            "7scenes: 50 of 50 frames left out (0 without a floor, 12 whose camera is outside \
             camera.height = [0.5, 2] m above its floor, 38 without a floor spot 1–8 m away \
             from which a point 1.85 m up (a standing person's head) is in the image)",
            "no frame of the train fold can take a standing person",
            "relax camera.height",
            "framing.head_outside_fraction = 1",
        ],
    );
    assert!(!tmp.path().join("d/manifest.json").exists());
}

#[test]
fn bodies_rendered_for_the_default_rooms_stand_on_their_known_floor() {
    let set = BackgroundSet::embedded(&BackgroundConfig::default()).unwrap();
    check_background_run("default", "", &set);
}

#[test]
fn composite_runs_write_the_pipeline_result_over_the_matched_background() {
    let tmp = tempfile::tempdir().unwrap();
    // No rotation, so every pixel off the body is the background's own.
    let cfg = config_file(
        tmp.path(),
        "c.toml",
        "count = 6\nseed = 8\npeople = [1, 2]\n[pipeline.augment]\nrotation_probability = 0.0\n",
    );
    let c = cfg.to_str().unwrap();
    let (clean, comp) = (tmp.path().join("clean"), tmp.path().join("comp"));
    render(&clean, &["--config", c, "--backgrounds", "default"]);
    render(&comp, &composite_args(&cfg));
    let set = BackgroundSet::embedded(&BackgroundConfig::default()).unwrap();
    let (mut body_px, mut dropped) = (0usize, 0usize);
    for (a, b) in samples(&clean).iter().zip(&samples(&comp)) {
        // The composite's mask is the clean one, less the sole pixels where the floor is a
        // few millimetres in front of the body (nearest surface wins).
        let floor_won = a
            .mask
            .iter()
            .zip(&b.mask)
            .filter(|(ma, mb)| ma != mb)
            .inspect(|(ma, mb)| assert!(**ma != 0 && **mb == 0, "{}: mask grew", a.key))
            .count();
        let area = a.mask.iter().filter(|m| **m != 0).count();
        assert!(floor_won * 50 <= area, "{}: {floor_won} of {area}", a.key);
        let r = b
            .meta
            .background
            .as_ref()
            .expect("composited over its matched frame");
        assert_eq!(Some(r), a.meta.background.as_ref());
        let name = r.id.strip_prefix("default/").unwrap();
        let frame = frame_index(&set, name).unwrap();
        let bg = set.load(frame).unwrap().depth;
        // A body rendered for its frame is not moved (its feet stay on the floor).
        assert_eq!(
            b.meta.people[0].keypoints[0].camera, a.meta.people[0].keypoints[0].camera,
            "{}",
            a.key
        );
        let scale = 1.0f32;
        for (((&m, &mb), (&za, &zb)), &g) in a
            .mask
            .iter()
            .zip(&b.mask)
            .zip(a.depth_mm.iter().zip(&b.depth_mm))
            .zip(&bg)
        {
            if m == 0 || mb == 0 {
                assert_eq!(
                    zb,
                    dihgen_format::codec::depth_m_to_mm(g),
                    "{}: background pixel",
                    a.key
                );
            } else {
                body_px += 1;
                if zb == 0 {
                    dropped += 1;
                } else {
                    let expect = za as f32 * scale;
                    assert!(
                        (zb as f32 - expect).abs() <= 1.0,
                        "{}: body pixel {zb} mm, clean {za} mm × {scale}",
                        a.key
                    );
                }
            }
        }
        for (pa, pb) in a.meta.people.iter().zip(&b.meta.people) {
            // In the image or not stays; occlusion is retested on the composite's depth.
            let vis = |p: &Person| {
                p.keypoints
                    .iter()
                    .map(|k| k.visibility > 0)
                    .collect::<Vec<_>>()
            };
            assert_eq!(vis(pa), vis(pb), "{}", a.key);
        }
    }
    // The paper's pixel dropout: 20 % of the silhouette.
    let frac = dropped as f64 / body_px as f64;
    assert!((frac - 0.2).abs() < 0.02, "dropout {frac}");
}

#[test]
fn composite_runs_give_the_same_bytes_at_every_vector_level() {
    // Noise, inpainting and the paper's augmentation, run with the CPU's widest vector loops
    // and capped to AVX2 and to baseline x86-64 (`DIHGEN_SIMD`).
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_file(
        tmp.path(),
        "c.toml",
        "count = 3\nseed = 12\n[pipeline]\nnoise = \"kinect_v1\"\ninpaint = true\n\
         [pipeline.augment]\nrotation_probability = 1.0\nflip_probability = 0.5\n",
    );
    let args = composite_args(&cfg);
    let run = |level: Option<&str>| {
        let out = tmp.path().join(level.unwrap_or("widest"));
        let mut cmd = render_cmd(&out, &args);
        match level {
            Some(l) => cmd.env("DIHGEN_SIMD", l),
            None => cmd.env_remove("DIHGEN_SIMD"),
        };
        crate::run_ok(&mut cmd);
        files(&out)
    };
    let widest = run(None);
    assert!(run(Some("avx2")) == widest, "AVX2 run differs");
    assert!(run(Some("baseline")) == widest, "baseline run differs");
    let refused = |level: &std::ffi::OsStr| {
        crate::run_err(
            crate::dihgen()
                .args(["render", "--count", "1", "--out"])
                .arg(tmp.path().join("never"))
                .env("DIHGEN_SIMD", level),
        )
    };
    let err = refused("sse9".as_ref());
    assert!(
        err.contains("DIHGEN_SIMD=\"sse9\" is not a vector level: use baseline, avx2 or avx512"),
        "{err}"
    );
    // A value that is not UTF-8 is an error too, not ignored.
    use std::os::unix::ffi::OsStrExt;
    let err = refused(std::ffi::OsStr::from_bytes(b"avx\xff"));
    assert!(err.contains("is not a vector level"), "{err}");
    assert!(!tmp.path().join("never").exists());
}

/// Composites rotated, flipped, scaled and cropped over the default rooms: back-projected with
/// the sample's intrinsics, each person's lowest pixel lies on the floor plane the sample records
/// (the floor turns with the camera), within 2 cm.
#[test]
fn composite_floors_follow_every_augmentation() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = config_file(
        tmp.path(),
        "c.toml",
        "count = 16\nseed = 22\n[pipeline.augment]\nrotation_probability = 1.0\n\
         flip_probability = 0.5\nscale = [0.85, 1.15]\ncrop = [480, 400]\n",
    );
    let out = tmp.path().join("comp");
    render(&out, &composite_args(&cfg));
    let airborne = airborne_clips(&out);
    let mut checked = 0;
    for s in samples(&out) {
        let floor = s.meta.background.as_ref().expect("matched frame").floor;
        let (n, d) = (Vec3::new(floor[0], floor[1], floor[2]), floor[3]);
        let k = s.meta.intrinsics;
        let p = &s.meta.people[0];
        let in_image = |name: &str| {
            p.keypoints
                .iter()
                .any(|kp| kp.name == name && kp.visibility > 0)
        };
        if !(in_image("LeftAnkle") && in_image("RightAnkle")) || airborne.contains(&p.clip) {
            continue;
        }
        // The lowest body pixel (with its seat's, which may hide the soles), and whether it
        // lies on the image border (a sole cut off by the crop or the rotation says nothing
        // about the floor).
        let seated = s.meta.props.iter().any(|q| q.supports == Some(p.mask_id));
        let (lowest, cut) = s
            .mask
            .iter()
            .zip(&s.depth_mm)
            .enumerate()
            .filter(|(_, (&m, &z))| (m == p.mask_id || (seated && m == 255)) && z != 0)
            .map(|(i, (_, &z))| {
                let (u, v) = (i as u32 % k.width, i as u32 / k.width);
                let border = u == 0 || v == 0 || u + 1 == k.width || v + 1 == k.height;
                let (u, v, z) = (u as f32, v as f32, z as f32 / 1000.0);
                let pt = Vec3::new((u - k.cx) / k.fx * z, (v - k.cy) / k.fy * z, z);
                (n.dot(pt) + d, border)
            })
            .fold((f32::INFINITY, false), |a, b| if b.0 < a.0 { b } else { a });
        if cut {
            continue;
        }
        // On the balls of the feet (jogging) the lowest pixel seen from behind is the raised
        // heel, up to 2.5 cm up.
        assert!(
            lowest.abs() < 0.03,
            "{}: the lowest body point is {lowest:.3} m off the recorded floor",
            s.key
        );
        checked += 1;
    }
    assert!(
        checked >= 8,
        "only {checked} samples with both ankles in the image"
    );
}

/// Bodies rendered for the default rooms stand close to low cameras: without the framing rule a
/// third of them lose their head to the image border. By default at most 5 % of the people may
/// (`framing.head_outside_fraction`); the manifest reports, per keypoint, the fraction outside
/// the image and the draws redrawn for framing.
#[test]
fn framing_bounds_cut_off_heads_over_backgrounds_and_the_manifest_reports_it() {
    let tmp = tempfile::tempdir().unwrap();
    let headtop_out = |dir: &Path| -> (f64, f64) {
        let m = Dataset::open(dir).unwrap().manifest().clone();
        let recs = samples(dir);
        let people: Vec<&Person> = recs.iter().flat_map(|s| &s.meta.people).collect();
        let cut = people
            .iter()
            .filter(|p| p.keypoints[2].visibility == 0)
            .count() as f64
            / people.len() as f64;
        assert_eq!(m.totals.people, people.len() as u64);
        assert!(
            (m.totals
                .outside_image
                .get("HeadTop")
                .copied()
                .unwrap_or(0.0)
                - cut)
                .abs()
                < 1e-9
        );
        (
            cut,
            *m.totals.rejected.get("head_outside_image").unwrap_or(&0) as f64,
        )
    };
    let framed = tmp.path().join("framed");
    render(
        &framed,
        &["--count", "200", "--seed", "5", "--backgrounds", "default"],
    );
    let (cut, _) = headtop_out(&framed);
    assert!(
        cut <= 0.05,
        "HeadTop outside the image for {cut:.3} of the people"
    );
    // Two to four people: more heads to keep in view, and draws redrawn for it.
    let crowd = tmp.path().join("crowd");
    render(
        &crowd,
        &[
            "--count",
            "40",
            "--seed",
            "5",
            "--people",
            "2..4",
            "--backgrounds",
            "default",
        ],
    );
    let (cut_crowd, redrawn) = headtop_out(&crowd);
    assert!(cut_crowd <= 0.05, "{cut_crowd:.3} of 2–4 people cut");
    assert!(redrawn > 0.0, "the framing redraws are counted");

    let cfg = config_file(
        tmp.path(),
        "loose.toml",
        "[framing]\nhead_outside_fraction = 1.0\n",
    );
    let loose = tmp.path().join("loose");
    render(
        &loose,
        &[
            "--count",
            "200",
            "--seed",
            "5",
            "--backgrounds",
            "default",
            "--config",
            cfg.to_str().unwrap(),
        ],
    );
    let (cut_loose, redrawn_loose) = headtop_out(&loose);
    assert!(
        cut_loose > 0.15 && cut_loose > 3.0 * cut,
        "{cut_loose:.3} vs {cut:.3}"
    );
    assert_eq!(redrawn_loose, 0.0);
}

/// The shortest and tallest characters of the default cast, seated in the middle of `sit_000`.
fn seated(generator: &Generator, character: &str, frame: u32) -> PersonSpec {
    let ids = generator.character_ids();
    PersonSpec {
        character: ids.iter().position(|c| *c == character).unwrap(),
        clip: clip(generator, "sit_000"),
        frame,
        mirrored: false,
        placement: Some((0.0, [0.0, 0.0])),
    }
}

#[test]
fn seated_people_rest_on_a_rendered_seat_that_occludes_what_is_behind_it() {
    let generator = cpu_generator();
    let k = generator.config().intrinsics;
    let mut occluded_by_seat = 0;
    for character in ["f01", "m12"] {
        for frame in [40, 65, 90] {
            let person = seated(&generator, character, frame);
            let front = Camera::look_at(k, Vec3::new(2.0, 1.0, 2.0), Vec3::new(0.0, 0.6, 0.0));
            let r = generator.render_scene(1, &front, &[person]).unwrap();
            let p = &r.meta.people[0];
            assert_eq!(r.meta.props.len(), 1, "{character}: one seat");
            let seat = &r.meta.props[0];
            assert_eq!(seat.supports, Some(1));
            // The hip joints sit a body's thickness above the seat, the feet are on the floor.
            let hips = 0.5 * (world(p, "LeftHip") + world(p, "RightHip"));
            let gap = hips.y - seat.seat_height;
            assert!(
                (0.06..0.17).contains(&gap),
                "{character} frame {frame}: hips {gap} m above the {} seat ({} m)",
                seat.kind,
                seat.seat_height
            );
            let feet = world(p, "LeftAnkle").y.min(world(p, "RightAnkle").y);
            assert!(feet < 0.15, "{character}: ankle {feet} m above the floor");
            // The seat's pixels: mask 255, the prop part, depth.
            let parts = r.parts.as_ref().unwrap();
            let seat_px: Vec<usize> = (0..r.mask.len()).filter(|&i| r.mask[i] == 255).collect();
            assert!(
                seat_px.len() > 200,
                "{character}: {} seat pixels",
                seat_px.len()
            );
            assert!(seat_px.iter().all(|&i| parts[i] == 19 && r.depth_mm[i] > 0));

            // Seen from behind and low, the seat hides what lies behind it.
            let left = (world(p, "LeftHip") - world(p, "RightHip"))
                .with_y(0.0)
                .normalize();
            let forward = left.cross(Vec3::Y);
            let eye = hips.with_y(0.35) - forward * 2.2;
            let back = Camera::look_at(k, eye, hips.with_y(0.45));
            let r = generator.render_scene(1, &back, &[person]).unwrap();
            let w = k.width as usize;
            for kp in r.meta.people[0]
                .keypoints
                .iter()
                .filter(|k| k.visibility > 0)
            {
                let i = kp.pixel[1].round() as usize * w + kp.pixel[0].round() as usize;
                if r.mask[i] == 255 {
                    assert_eq!(kp.visibility, 1, "{character}: {} behind the seat", kp.name);
                    occluded_by_seat += 1;
                }
            }
        }
    }
    assert!(
        occluded_by_seat >= 3,
        "{occluded_by_seat} keypoints behind seats"
    );
}
