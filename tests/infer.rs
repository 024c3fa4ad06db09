//! `infer` end to end: a tiny RPM trained for a few iterations on rendered shards, run on the
//! same shards and on depth PNGs; the predictions load and evaluate; bad inputs are clear errors.
#![cfg(feature = "train")]

mod common;

use std::path::Path;

use dihgen::infer::{self, InferOptions};
use dihgen::net::Arch;
use dihgen::predictions::Predictions;
use dihgen::train::{self, DeviceChoice, TrainConfig};

/// Trains RPM-1S (w = 32) at 128×104 on the CPU for a few iterations; returns the checkpoint.
fn tiny_model(data: &Path, out: &Path) -> std::path::PathBuf {
    let config = TrainConfig {
        data: data.to_path_buf(),
        out: out.to_path_buf(),
        arch: Arch::Rpm,
        stages: 1,
        width: 32,
        input_width: 128,
        input_height: 104,
        batch: 4,
        iterations: 3,
        lr: 2e-5,
        plateau_patience: None,
        loader_threads: 2,
        checkpoint_every: 1000,
        pipeline: dihgen::pipeline::PipelineConfig::clean(),
        device: DeviceChoice::Cpu,
        ..Default::default()
    };
    train::train(&config).unwrap().checkpoint
}

fn options(model: &Path, input: &Path, out: &Path) -> InferOptions {
    InferOptions {
        device: DeviceChoice::Cpu,
        ..InferOptions::new(model.into(), vec![input.into()], out.into())
    }
}

#[test]
fn infer_on_a_rendered_dataset_writes_predictions_that_evaluate() {
    let data = common::render_dataset(4, 31);
    let run = tempfile::tempdir().unwrap();
    let model = tiny_model(data.path(), &run.path().join("train"));
    let out = run.path().join("infer");
    let summary = infer::infer(&options(&model, data.path(), &out)).unwrap();
    eprintln!(
        "{} frames on {}: preprocess {:.2} ms, forward {:.2} ms, association {:.2} ms per frame (means); median forward + association {:.2} ms",
        summary.frames,
        summary.device,
        summary.preprocess_ms,
        summary.forward_ms,
        summary.association_ms,
        summary.median_ms_per_frame
    );
    assert_eq!(summary.frames, 4);
    assert!(summary.forward_ms > 0.0);

    let preds = Predictions::read(&summary.predictions).unwrap();
    let dataset = dihgen::shard::Dataset::open(data.path()).unwrap();
    let metas: Vec<_> = dataset.samples().map(|r| r.unwrap().meta).collect();
    let keys: Vec<&str> = metas.iter().map(|m| m.key.as_str()).collect();
    assert_eq!(
        preds.images.keys().map(String::as_str).collect::<Vec<_>>(),
        keys
    );
    for meta in &metas {
        let (w, h) = (meta.intrinsics.width as f32, meta.intrinsics.height as f32);
        for p in &preds.images[&meta.key] {
            for k in p.keypoints.iter().flatten() {
                assert!(k.x >= 0.0 && k.x <= w - 1.0 && k.y >= 0.0 && k.y <= h - 1.0);
            }
        }
        let one = Predictions::read(&out.join("images").join(format!("{}.json", meta.key)));
        assert_eq!(one.unwrap().images[&meta.key], preds.images[&meta.key]);
    }
    let report =
        dihgen::metrics::evaluate(&metas, &preds, &dihgen::metrics::EvalConfig::default()).unwrap();
    assert!(report.to_json().unwrap().contains("precision"));

    // The same frames as PNG files give the same people, keyed by file stem; runs repeat exactly.
    let pngs = run.path().join("pngs");
    std::fs::create_dir_all(&pngs).unwrap();
    for r in dataset.samples() {
        let r = r.unwrap();
        let (w, h) = r.size();
        let png = dihgen::shard::encode_depth_mm_png(&r.depth_mm, w, h).unwrap();
        std::fs::write(pngs.join(format!("{}.png", r.key)), png).unwrap();
    }
    let out2 = run.path().join("infer-png");
    let again = infer::infer(&options(&model, &pngs, &out2)).unwrap();
    assert_eq!(
        std::fs::read(&again.predictions).unwrap(),
        std::fs::read(&summary.predictions).unwrap()
    );
}

#[test]
fn unreadable_images_and_foreign_checkpoints_are_clear_errors() {
    let data = common::render_dataset(1, 32);
    let run = tempfile::tempdir().unwrap();
    let model = tiny_model(data.path(), &run.path().join("train"));

    let bad = run.path().join("broken.png");
    std::fs::write(&bad, b"not a png").unwrap();
    let err = infer::infer(&options(&model, &bad, &run.path().join("a"))).unwrap_err();
    let err = format!("{err:#}");
    assert!(
        err.contains("broken.png") && err.contains("depth PNG"),
        "{err}"
    );

    let gray8 = run.path().join("gray8.png");
    image::GrayImage::new(8, 8).save(&gray8).unwrap();
    let err = infer::infer(&options(&model, &gray8, &run.path().join("b"))).unwrap_err();
    let err = format!("{err:#}");
    assert!(err.contains("gray8.png"), "{err}");

    let foreign = run.path().join("foreign.ot");
    tch::Tensor::save_multi(
        &[("weight", &tch::Tensor::zeros([3], tch::kind::FLOAT_CPU))],
        &foreign,
    )
    .unwrap();
    let err = infer::infer(&options(&foreign, data.path(), &run.path().join("c"))).unwrap_err();
    let err = format!("{err:#}");
    assert!(
        err.contains("foreign.ot") && err.contains("not a usable dihgen checkpoint"),
        "{err}"
    );
}
