//! The tch trainer on real rendered shards: overfitting a handful of samples, checkpoints with
//! exact resume, and errors for missing/corrupt checkpoints and empty datasets.

use std::path::{Path, PathBuf};

use dihgen_data::loader::{Index, Loader};
use dihgen_data::pipeline::{Mode, Pipeline, PipelineConfig};
use dihgen_model::config::{metrics_path, DeviceChoice, TrainConfig};
use dihgen_testkit::assert_mentions;
use dihgen_train::net::Arch;
use dihgen_train::train::{self, Metrics};
use dihgen_types::fold::Fold::{self, Test, Train, Val};

/// A small, fast configuration: RPM-1S at 128×104 on the CPU.
fn small_config(data: &Path, out: PathBuf) -> TrainConfig {
    TrainConfig {
        data: data.to_path_buf(),
        out,
        arch: Arch::Rpm,
        stages: 1,
        width: 32,
        input_width: 128,
        input_height: 104,
        batch: 4,
        iterations: 4,
        lr: 2e-5,
        plateau_patience: None,
        loader_threads: 2,
        checkpoint_every: 2,
        device: DeviceChoice::Cpu,
        ..Default::default()
    }
}

fn metrics(out: &Path) -> Vec<Metrics> {
    std::fs::read_to_string(metrics_path(out))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn overfitting_a_few_samples_lowers_the_loss_and_puts_peaks_near_the_keypoints() {
    let data = dihgen_testkit::render_dataset(4, 21);
    let out = tempfile::tempdir().unwrap();
    let config = TrainConfig {
        iterations: 100,
        // The top of the paper's range: the dressed default cast takes longer to fit.
        lr: 4e-5,
        checkpoint_every: 1000,
        pipeline: PipelineConfig::clean(),
        ..small_config(data.path(), out.path().to_path_buf())
    };
    let summary = train::train(&config).unwrap();
    assert_eq!(summary.iterations, 100);
    eprintln!("losses: {:?}", summary.losses);
    let first: f64 = summary.losses[..5].iter().sum::<f64>() / 5.0;
    let last: f64 = summary.losses[95..].iter().sum::<f64>() / 5.0;
    assert!(last < 0.5 * first, "loss {first} → {last}");
    assert_eq!(metrics(out.path()).len(), 100);
    let plot = image::open(train::plot_path(out.path())).unwrap();
    assert_eq!((plot.width(), plot.height()), (640, 320));
    let svg = std::fs::read_to_string(out.path().join("loss.svg")).unwrap();
    for label in [
        ">iteration</text>",
        ">loss (log scale)</text>",
        ">smoothed</text>",
    ] {
        assert!(svg.contains(label), "loss.svg lacks {label}");
    }

    // The trained heatmaps peak near the labelled keypoints of the training samples.
    let (_vs, net, _) = train::load_net(&summary.checkpoint, tch::Device::Cpu).unwrap();
    let index = std::sync::Arc::new(Index::open(data.path()).unwrap());
    let pipeline = std::sync::Arc::new(Pipeline::open(&config.pipeline).unwrap());
    let mut loader = Loader::new(index, pipeline, &config.loader(), Mode::Eval, 0);
    let batch = loader.next_batch().unwrap();
    let (mw, mh) = dihgen_data::maps::output_size(128, 104, 8);
    let x = tch::Tensor::from_slice(&batch.input).view([4, 1, 104, 128]);
    let (_, heat) = tch::no_grad(|| net.forward(&x, false)).pop().unwrap();
    let (mut near, mut total) = (0, 0);
    for (s, people) in batch.people.iter().enumerate() {
        let Some(person) = people.first() else {
            continue;
        };
        for (k, p) in person.iter().enumerate() {
            let Some([px, py]) = *p else { continue };
            let (cx, cy) = ((px - 3.5) / 8.0, (py - 3.5) / 8.0);
            if cx < 0.0 || cy < 0.0 || cx > mw as f32 - 1.0 || cy > mh as f32 - 1.0 {
                continue;
            }
            let map = heat.get(s as i64).get(k as i64).flatten(0, -1);
            let best = map.argmax(0, false).int64_value(&[]) as usize;
            let (bx, by) = ((best % mw) as f32, (best / mw) as f32);
            total += 1;
            if (bx - cx).hypot(by - cy) <= 2.0 {
                near += 1;
            }
        }
    }
    assert!(total >= 10, "only {total} keypoints in the maps");
    assert!(
        near * 10 >= total * 8,
        "{near} of {total} peaks within 2 cells"
    );
}

#[test]
fn a_high_learning_rate_stays_finite_and_learns_with_the_default_warm_up_and_clipping() {
    // 1e-4 is the top of the range the defaults must handle; without warm-up, clipping and
    // zero-initialised outputs it gave NaN at iteration 3.
    let data = dihgen_testkit::render_dataset(4, 22);
    let out = tempfile::tempdir().unwrap();
    let config = TrainConfig {
        iterations: 60,
        lr: 1e-4,
        checkpoint_every: 1000,
        pipeline: PipelineConfig::clean(),
        ..small_config(data.path(), out.path().to_path_buf())
    };
    assert_eq!(config.warmup_iterations, 100);
    assert_eq!(config.clip_grad_norm, 1000.0);
    train::train(&config).unwrap();
    let m = metrics(out.path());
    assert_eq!(m.len(), 60);
    for r in &m {
        assert!(r.loss.is_finite() && r.grad_norm.is_finite(), "{r:?}");
        assert!(r.zero_loss > 0.0, "{r:?}");
    }
    // A fresh network predicts zeros: it starts at the all-zeros loss and falls below it.
    assert!(
        (m[0].loss - m[0].zero_loss).abs() <= 1e-3 * m[0].zero_loss,
        "{:?}",
        m[0]
    );
    let tail = |f: fn(&Metrics) -> f64| m[50..].iter().map(f).sum::<f64>() / 10.0;
    let (loss, zeros) = (tail(|r| r.loss), tail(|r| r.zero_loss));
    assert!(loss < 0.8 * zeros, "loss {loss} vs all-zeros {zeros}");
    // The warm-up ramps the rate linearly, and the checkpoint records both settings.
    assert!((m[0].lr - 1e-6).abs() < 1e-12 && (m[49].lr - 5e-5).abs() < 1e-12);
    let ck = train::load_checkpoint(&dihgen_model::config::checkpoint_path(out.path())).unwrap();
    assert_eq!(ck.state.config.warmup_iterations, 100);
    assert_eq!(ck.state.config.clip_grad_norm, 1000.0);
}

#[test]
fn lr_find_tries_each_rate_from_the_same_start_and_chooses_on_the_val_fold() {
    let plain = dihgen_testkit::render_dataset(6, 25);
    let data = with_folds(plain.path(), &[Train, Train, Val, Train, Test, Val]);
    let out = tempfile::tempdir().unwrap();
    let config = TrainConfig {
        val_batches: 1,
        warmup_iterations: 2,
        ..small_config(data.path(), out.path().into())
    };
    let mut seen = Vec::new();
    let r = train::lr_find(&config, &[1e-6, 1e-4], 4, |t| {
        seen.push(t.clone());
        Ok(())
    })
    .unwrap();
    assert_eq!(r.trials, seen);
    assert_eq!(r.iterations, 4);
    assert_eq!(
        r.trials.iter().map(|t| t.lr).collect::<Vec<_>>(),
        [1e-6, 1e-4]
    );
    // The same first batches for both: the same all-zeros loss.
    assert_eq!(r.trials[0].zero_loss, r.trials[1].zero_loss);
    let val: Vec<f64> = r.trials.iter().map(|t| t.val_loss.unwrap()).collect();
    assert!(
        val.iter().all(|v| v.is_finite()) && val[0] != val[1],
        "{val:?}"
    );
    let best = if val[0] <= val[1] { 1e-6 } else { 1e-4 };
    assert_eq!(r.suggested, best);
    let written: train::LrFind =
        serde_json::from_slice(&std::fs::read(out.path().join("lr-find.json")).unwrap()).unwrap();
    assert_eq!(written.suggested, r.suggested);
    for (w, t) in written.trials.iter().zip(&r.trials) {
        assert_eq!((w.lr, w.diverged_at), (t.lr, t.diverged_at));
        assert!((w.val_loss.unwrap() - t.val_loss.unwrap()).abs() < 1e-9 * t.val_loss.unwrap());
    }

    // Absurd candidates are refused with the flag, the key and the value.
    for bad in [f64::NAN, 0.0, 2.0] {
        let err = format!(
            "{:#}",
            train::lr_find(&config, &[1e-5, bad], 1, |_| Ok(())).unwrap_err()
        );
        assert_mentions(&err, &["--lr-candidates", "lr"]);
    }

    // The validation samples decide, never the test fold: without val samples, an error.
    let no_val = with_folds(plain.path(), &[Train, Test]);
    let config = TrainConfig {
        val_batches: 1,
        ..small_config(no_val.path(), tempfile::tempdir().unwrap().path().into())
    };
    let err = format!(
        "{:#}",
        train::lr_find(&config, &[1e-5], 1, |_| Ok(())).unwrap_err()
    );
    assert_mentions(&err, &["--lr-find", "validation", "no val samples"]);
}

#[test]
fn bench_train_times_the_training_loop_on_the_dataset_or_the_network_alone() {
    let data = dihgen_testkit::render_dataset(4, 23);
    let out = tempfile::tempdir().unwrap();
    let config = small_config(data.path(), out.path().into());
    let r = train::bench_train(&config, 2, true).unwrap();
    assert!(r.work.starts_with("training loop on"), "{}", r.work);
    assert!(r.seconds_per_iteration > 0.0 && r.loader_samples_per_s.unwrap() > 0.0);
    let r = train::bench_train(&config, 1, false).unwrap();
    assert_eq!(r.work, "network alone on random inputs");
    assert!(r.seconds_per_iteration > 0.0 && r.loader_samples_per_s.is_none());
}

#[test]
fn checkpoints_round_trip_and_resume_continues_exactly() {
    let data = dihgen_testkit::render_dataset(6, 22);
    let straight = tempfile::tempdir().unwrap();
    let full = train::train(&small_config(data.path(), straight.path().into())).unwrap();

    let split = tempfile::tempdir().unwrap();
    let first = TrainConfig {
        iterations: 2,
        ..small_config(data.path(), split.path().into())
    };
    train::train(&first).unwrap();
    let ck = train::load_checkpoint(&dihgen_model::config::checkpoint_path(split.path())).unwrap();
    assert_eq!(ck.state.iteration, 2);
    assert_eq!(ck.state.samples_drawn, 8);
    assert_eq!(ck.state.config, first);
    assert!(!ck.model.is_empty() && ck.model.len() > ck.momentum.len());
    assert!(ck
        .momentum
        .values()
        .any(|t| t.abs().sum(tch::Kind::Float).double_value(&[]) > 0.0));

    let resumed = TrainConfig {
        resume: true,
        ..small_config(data.path(), split.path().into())
    };
    train::train(&resumed).unwrap();
    let a: Vec<f64> = metrics(straight.path()).iter().map(|m| m.loss).collect();
    let b: Vec<f64> = metrics(split.path()).iter().map(|m| m.loss).collect();
    assert_eq!(a.len(), 4);
    assert_eq!(b.len(), 4);
    for (i, (x, y)) in a.iter().zip(&b).enumerate() {
        assert!(
            (x - y).abs() <= 1e-6 * x.abs(),
            "iteration {}: {x} uninterrupted, {y} resumed",
            i + 1
        );
    }
    // The log holds the same losses (JSON parsing may differ in the last bit).
    for (x, y) in full.losses.iter().zip(&a) {
        assert!((x - y).abs() <= 1e-12 * x.abs(), "{x} returned, {y} logged");
    }
}

#[test]
fn missing_or_corrupt_checkpoints_and_empty_datasets_are_clear_errors() {
    let data = dihgen_testkit::render_dataset(1, 23);
    let out = tempfile::tempdir().unwrap();
    let resume = TrainConfig {
        resume: true,
        ..small_config(data.path(), out.path().into())
    };
    let err = format!("{:#}", train::train(&resume).unwrap_err());
    assert_mentions(&err, &["does not exist", "checkpoint.ot"]);

    std::fs::write(
        dihgen_model::config::checkpoint_path(out.path()),
        b"not a checkpoint",
    )
    .unwrap();
    let err = format!("{:#}", train::train(&resume).unwrap_err());
    assert_mentions(&err, &["corrupt", "checkpoint.ot"]);

    // The same shard with its samples removed: a valid, empty tar of the listed size, which the
    // manifest contradicts.
    let shard = std::fs::read_dir(data.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "tar"))
        .unwrap();
    let len = std::fs::metadata(&shard).unwrap().len() as usize;
    std::fs::write(&shard, vec![0u8; len]).unwrap();
    let config = small_config(data.path(), out.path().join("fresh"));
    let err = format!("{:#}", train::train(&config).unwrap_err());
    assert_mentions(
        &err,
        &["dih-000000.tar", "holds 0 samples, the manifest says 1"],
    );
}

/// A copy of the dataset at `src` whose sample `i` records fold `folds[i % folds.len()]`.
fn with_folds(src: &Path, folds: &[Fold]) -> tempfile::TempDir {
    use dihgen_format::manifest::{Dataset, Manifest};
    use dihgen_format::shard::{ShardCounts, ShardWriter};
    let ds = Dataset::open(src).unwrap();
    let m = ds.manifest().clone();
    let dir = tempfile::tempdir().unwrap();
    let mut w = ShardWriter::create(dir.path(), &m.name, 0).unwrap();
    let mut n = 0;
    for (i, r) in ds.samples().enumerate() {
        let mut r = r.unwrap();
        r.meta.fold = Some(folds[i % folds.len()]);
        w.add(&r).unwrap();
        n += 1;
    }
    w.finish(&ShardCounts::default()).unwrap();
    let manifest = Manifest::collect(
        dir.path(),
        &m.name,
        m.config.clone(),
        m.seed,
        n.max(m.samples_per_shard),
        1,
    )
    .unwrap();
    dihgen_format::manifest::write_manifest(dir.path(), &manifest).unwrap();
    dir
}

#[test]
fn validation_loss_every_m_iterations_is_computed_on_the_val_fold() {
    let plain = dihgen_testkit::render_dataset(6, 24);
    let data = with_folds(plain.path(), &[Train, Train, Val, Train, Test, Val]);
    let out = tempfile::tempdir().unwrap();
    let config = TrainConfig {
        val_every: 2,
        val_batches: 1,
        ..small_config(data.path(), out.path().into())
    };
    // Training reads the train fold only, validation the val fold only; test is never read.
    let fold_of =
        |i: &Index| -> Vec<Fold> { (0..i.len()).map(|k| i.meta(k).fold.unwrap()).collect() };
    let train_index = Index::open_fold(data.path(), Train, true).unwrap();
    assert_eq!(fold_of(&train_index), [Train; 3]);
    let val_index = train::validation_index(&config).unwrap();
    assert_eq!(fold_of(&val_index), [Val; 2]);

    train::train(&config).unwrap();
    let m = metrics(out.path());
    let logged: Vec<Option<f64>> = m.iter().map(|m| m.val_loss).collect();
    assert!(logged[0].is_none() && logged[2].is_none(), "{logged:?}");
    let (v2, v4) = (logged[1].unwrap(), logged[3].unwrap());
    assert!(v2.is_finite() && v4.is_finite() && v2 != v4, "{logged:?}");

    // The logged value is the loss of the final network on the val-fold samples.
    let (_vs, net, _) = train::load_net(
        &dihgen_model::config::checkpoint_path(out.path()),
        tch::Device::Cpu,
    )
    .unwrap();
    let pipeline = std::sync::Arc::new(Pipeline::open(&config.pipeline).unwrap());
    let again = train::validation_loss(
        &net,
        std::sync::Arc::new(val_index),
        pipeline,
        &config,
        tch::Device::Cpu,
    )
    .unwrap();
    assert!(
        (again - v4).abs() <= 1e-9 * v4.abs(),
        "{again} vs logged {v4}"
    );

    // Without val_data, a dataset without folds has no validation samples: a clear error.
    let no_folds = TrainConfig {
        val_every: 2,
        ..small_config(plain.path(), tempfile::tempdir().unwrap().path().into())
    };
    let err = format!("{:#}", train::train(&no_folds).unwrap_err());
    assert_mentions(&err, &["val_data", "no val samples"]);
}

#[test]
fn progressive_training_starts_a_two_stage_net_from_a_one_stage_checkpoint() {
    use tch::nn;
    let data = dihgen_testkit::render_dataset(2, 25);
    let one = tempfile::tempdir().unwrap();
    let first = TrainConfig {
        iterations: 2,
        ..small_config(data.path(), one.path().into())
    };
    train::train(&first).unwrap();
    let ck_path = dihgen_model::config::checkpoint_path(one.path());
    let ck = train::load_checkpoint(&ck_path).unwrap();

    let two = TrainConfig {
        stages: 2,
        init_from: Some(ck_path.clone()),
        ..small_config(data.path(), tempfile::tempdir().unwrap().path().into())
    };
    let build = || {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let _net =
            dihgen_train::net::Net::seeded(&vs.root(), two.arch, two.stages, two.width, two.seed);
        vs
    };
    let fresh = build();
    let started = build();
    let copied = train::init_from(&started, &two, &ck_path).unwrap();
    assert_eq!(copied, ck.model.len());
    let (fv, sv) = (fresh.variables(), started.variables());
    let (mut shared, mut later) = (0, 0);
    for (name, t) in &sv {
        if let Some(src) = ck.model.get(name) {
            assert!(t.equal(src), "{name} not copied");
            assert!(
                name.starts_with("features") || name.starts_with("stage1"),
                "{name}"
            );
            shared += 1;
        } else {
            assert!(
                name.starts_with("stage2"),
                "{name} missing from the checkpoint"
            );
            assert!(t.equal(&fv[name]), "{name} is not freshly initialised");
            later += 1;
        }
    }
    assert!(shared > 0 && later > 0);
    // The trained shared weights differ from a fresh initialisation.
    assert!(ck.model.iter().any(|(n, t)| !t.equal(&fv[n])));
    // A run started this way trains.
    let s = train::train(&TrainConfig {
        iterations: 1,
        ..two.clone()
    })
    .unwrap();
    assert!(s.final_loss.is_finite());

    // Incompatible checkpoints are refused with the reason.
    for bad in [
        TrainConfig {
            width: 16,
            ..two.clone()
        },
        TrainConfig {
            stages: 1,
            ..two.clone()
        },
    ] {
        let vs = nn::VarStore::new(tch::Device::Cpu);
        let _net = dihgen_train::net::Net::new(&vs.root(), bad.arch, bad.stages, bad.width);
        let err = format!("{:#}", train::init_from(&vs, &bad, &ck_path).unwrap_err());
        assert_mentions(&err, &["init_from", "checkpoint.ot", "fewer stages"]);
    }
}

#[test]
fn training_over_real_backgrounds_composites_and_lowers_the_loss() {
    let Some(frames) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let data = dihgen_testkit::render_dataset(4, 26);
    let out = tempfile::tempdir().unwrap();
    let config = TrainConfig {
        iterations: 40,
        checkpoint_every: 1000,
        pipeline: PipelineConfig {
            backgrounds: Some(frames),
            // The office frames are close: let bodies move far toward the camera.
            min_scale: 0.1,
            noise: dihgen_data::pipeline::NoisePreset::KinectV1,
            augment: dihgen_data::augment::AugmentConfig::none(),
            ..PipelineConfig::default()
        },
        ..small_config(data.path(), out.path().to_path_buf())
    };
    let index = std::sync::Arc::new(Index::open(data.path()).unwrap());
    let pipeline = std::sync::Arc::new(Pipeline::open(&config.pipeline).unwrap());
    let bgs = pipeline.backgrounds().unwrap().clone();
    let mut loader = Loader::new(index, pipeline, &config.loader(), Mode::Train, 0);
    let mut composited = 0;
    for _ in 0..3 {
        let b = loader.next_batch().unwrap();
        let n = b.input.len() / b.size;
        for (slot, id) in b.backgrounds.iter().enumerate() {
            let Some(id) = id else { continue };
            assert_eq!(bgs.get(id).unwrap().fold, dihgen_types::fold::Fold::Train);
            composited += 1;
            // The composite fills the frame, unlike a clean body on "no data".
            let input = &b.input[slot * n..(slot + 1) * n];
            let empty = input.iter().filter(|v| **v == -0.5).count();
            assert!(empty < n / 2, "{empty} of {n} input pixels empty over {id}");
        }
    }
    assert!(
        composited >= 9,
        "only {composited} of 12 samples composited"
    );
    // A loader whose batches are handed back, so that later batches are built in their
    // buffers, gives the same batches as one that builds each in fresh buffers.
    let index = std::sync::Arc::new(Index::open(data.path()).unwrap());
    let pipeline = std::sync::Arc::new(Pipeline::open(&config.pipeline).unwrap());
    let mut fresh = Loader::new(
        index.clone(),
        pipeline.clone(),
        &config.loader(),
        Mode::Train,
        0,
    );
    let mut recycled = Loader::new(index, pipeline, &config.loader(), Mode::Train, 0);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    // (The workers run up to 2 × threads batches ahead, so the reuse begins a few batches in.)
    for i in 0..12 {
        let (a, b) = (fresh.next_batch().unwrap(), recycled.next_batch().unwrap());
        assert_eq!(a.items, b.items, "batch {i}");
        assert_eq!(a.backgrounds, b.backgrounds, "batch {i}");
        assert_eq!(a.people, b.people, "batch {i}");
        assert!(bits(&a.input) == bits(&b.input), "batch {i}: input");
        assert!(bits(&a.pafs) == bits(&b.pafs), "batch {i}: PAFs");
        assert!(
            bits(&a.heatmaps) == bits(&b.heatmaps),
            "batch {i}: heatmaps"
        );
        recycled.recycle(b);
    }

    // A fresh network predicts zeros; in 40 iterations it falls below the all-zeros loss.
    let summary = train::train(&TrainConfig {
        lr: 1e-4,
        warmup_iterations: 10,
        ..config
    })
    .unwrap();
    eprintln!("losses: {:?}", summary.losses);
    let m = metrics(out.path());
    let tail = |f: fn(&Metrics) -> f64| m[35..].iter().map(f).sum::<f64>() / 5.0;
    let (last, zeros) = (tail(|r| r.loss), tail(|r| r.zero_loss));
    assert!(last < 0.95 * zeros, "loss {last} vs all-zeros {zeros}");
}
