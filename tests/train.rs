//! The tch trainer on real rendered shards: overfitting a handful of samples, checkpoints with
//! exact resume, and errors for missing/corrupt checkpoints and empty datasets.
#![cfg(feature = "train")]

mod common;

use std::path::{Path, PathBuf};

use dihgen::net::Arch;
use dihgen::pipeline::{Mode, Pipeline, PipelineConfig};
use dihgen::train::{self, DeviceChoice, Metrics, TrainConfig};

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
    std::fs::read_to_string(train::metrics_path(out))
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str(l).unwrap())
        .collect()
}

#[test]
fn overfitting_a_few_samples_lowers_the_loss_and_puts_peaks_near_the_keypoints() {
    let data = common::render_dataset(4, 21);
    let out = tempfile::tempdir().unwrap();
    let config = TrainConfig {
        iterations: 50,
        checkpoint_every: 1000,
        pipeline: PipelineConfig::clean(),
        ..small_config(data.path(), out.path().to_path_buf())
    };
    let summary = train::train(&config).unwrap();
    assert_eq!(summary.iterations, 50);
    eprintln!("losses: {:?}", summary.losses);
    let first: f64 = summary.losses[..5].iter().sum::<f64>() / 5.0;
    let last: f64 = summary.losses[45..].iter().sum::<f64>() / 5.0;
    assert!(last < 0.5 * first, "loss {first} → {last}");
    assert_eq!(metrics(out.path()).len(), 50);
    let plot = image::open(train::plot_path(out.path())).unwrap();
    assert_eq!((plot.width(), plot.height()), (640, 320));

    // The trained heatmaps peak near the labelled keypoints of the training samples.
    let (_vs, net, _) = train::load_net(&summary.checkpoint, tch::Device::Cpu).unwrap();
    let index = std::sync::Arc::new(train::Index::open(data.path()).unwrap());
    let pipeline = std::sync::Arc::new(Pipeline::open(&config.pipeline).unwrap());
    let mut loader = train::Loader::new(index, pipeline, &config, Mode::Eval, 0);
    let batch = loader.next_batch().unwrap();
    let (mw, mh) = dihgen::maps::output_size(128, 104, 8);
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
fn checkpoints_round_trip_and_resume_continues_exactly() {
    let data = common::render_dataset(6, 22);
    let straight = tempfile::tempdir().unwrap();
    let full = train::train(&small_config(data.path(), straight.path().into())).unwrap();

    let split = tempfile::tempdir().unwrap();
    let first = TrainConfig {
        iterations: 2,
        ..small_config(data.path(), split.path().into())
    };
    train::train(&first).unwrap();
    let ck = train::load_checkpoint(&train::checkpoint_path(split.path())).unwrap();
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
    assert_eq!(full.losses, a);
}

#[test]
fn missing_or_corrupt_checkpoints_and_empty_datasets_are_clear_errors() {
    let data = common::render_dataset(1, 23);
    let out = tempfile::tempdir().unwrap();
    let resume = TrainConfig {
        resume: true,
        ..small_config(data.path(), out.path().into())
    };
    let err = format!("{:#}", train::train(&resume).unwrap_err());
    assert!(
        err.contains("does not exist") && err.contains("checkpoint.ot"),
        "{err}"
    );

    std::fs::write(train::checkpoint_path(out.path()), b"not a checkpoint").unwrap();
    let err = format!("{:#}", train::train(&resume).unwrap_err());
    assert!(
        err.contains("corrupt") && err.contains("checkpoint.ot"),
        "{err}"
    );

    // The same shard with its samples removed: a valid, empty tar of the listed size.
    let shard = std::fs::read_dir(data.path())
        .unwrap()
        .map(|e| e.unwrap().path())
        .find(|p| p.extension().is_some_and(|e| e == "tar"))
        .unwrap();
    let len = std::fs::metadata(&shard).unwrap().len() as usize;
    std::fs::write(&shard, vec![0u8; len]).unwrap();
    let config = small_config(data.path(), out.path().join("fresh"));
    let err = format!("{:#}", train::train(&config).unwrap_err());
    assert!(err.contains("holds no samples"), "{err}");
}
