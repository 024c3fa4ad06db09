//! `infer` end to end: a tiny RPM trained for a few iterations on rendered shards, run on the
//! same shards and on depth PNGs; the predictions load and evaluate; bad inputs are clear errors.

use std::path::{Path, PathBuf};

use dihgen_eval::associate::AssociationConfig;
use dihgen_eval::infer::{InferOptions, InferSummary, RunOptions};
use dihgen_eval::predictions::Predictions;
use dihgen_model::config::DeviceChoice;
use dihgen_testkit::assert_mentions;
use dihgen_train::engine::TorchEngine;
use dihgen_train::net::Arch;

/// A rendered dataset, a run folder and a tiny model trained on the dataset in `train/`.
struct Trained {
    data: tempfile::TempDir,
    run: tempfile::TempDir,
    model: PathBuf,
}

/// Renders `count` samples with `seed` and trains a tiny model for 3 iterations on them.
fn trained(count: u64, seed: u64) -> Trained {
    let data = dihgen_testkit::render_dataset(count, seed);
    let run = tempfile::tempdir().unwrap();
    let model = crate::tiny_model(data.path(), &run.path().join("train"), 4, 3);
    Trained { data, run, model }
}

/// One `infer` run of a checkpoint on the CPU.
struct Opts {
    model: PathBuf,
    inputs: Vec<PathBuf>,
    out: PathBuf,
    expect_arch: Option<Arch>,
    association: AssociationConfig,
    inpaint: bool,
    batch: usize,
    overlay: bool,
}

/// `model` on `input` into `out`, with the default settings.
fn options(model: &Path, input: &Path, out: &Path) -> Opts {
    Opts {
        model: model.into(),
        inputs: vec![input.into()],
        out: out.into(),
        expect_arch: None,
        association: AssociationConfig::default(),
        inpaint: false,
        batch: 1,
        overlay: false,
    }
}

/// Loads the checkpoint into the libtorch engine and runs `dihgen_eval::infer::infer`.
fn infer(o: &Opts) -> anyhow::Result<InferSummary> {
    let engine = TorchEngine::load(&o.model, DeviceChoice::Cpu, o.expect_arch)?;
    let options = InferOptions {
        overlay: o.overlay,
        run: RunOptions {
            association: o.association.clone(),
            inpaint: o.inpaint,
            batch: o.batch,
        },
        ..InferOptions::new(o.inputs.clone(), o.out.clone())
    };
    dihgen_eval::infer::infer(&engine, &options)
}

/// Association settings under which even a barely trained network yields people: every local
/// maximum is a candidate and every pair with a positive line integral a connection.
fn permissive() -> AssociationConfig {
    AssociationConfig {
        peak_threshold: -10.0,
        paf_sample_threshold: -10.0,
        min_sample_fraction: 0.0,
        length_penalty: 10.0,
        min_parts: 2,
        ..AssociationConfig::default()
    }
}

/// [`options`] with the [`permissive`] association.
fn permissive_options(model: &Path, input: &Path, out: &Path) -> Opts {
    Opts {
        association: permissive(),
        ..options(model, input, out)
    }
}

/// Writes `w × h` depth PNGs with a ramp.
fn write_png(path: &Path, w: u32, h: u32) {
    let depth: Vec<u16> = (0..w * h).map(|i| 1000 + (i % w) as u16).collect();
    let png = dihgen_format::codec::encode_depth_mm_png(&depth, w, h).unwrap();
    std::fs::write(path, png).unwrap();
}

fn err_of(r: anyhow::Result<InferSummary>) -> String {
    format!("{:#}", r.expect_err("an error"))
}

#[test]
fn infer_on_a_rendered_dataset_writes_predictions_that_evaluate() {
    let Trained { data, run, model } = trained(4, 31);
    let out = run.path().join("infer");
    let with_overlay = Opts {
        overlay: true,
        ..options(&model, data.path(), &out)
    };
    let summary = infer(&with_overlay).unwrap();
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
    let dataset = dihgen_format::manifest::Dataset::open(data.path()).unwrap();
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
        let overlay = image::open(out.join("overlay").join(format!("{}.png", meta.key)));
        let overlay = overlay.unwrap().to_rgb8();
        assert_eq!(
            overlay.dimensions(),
            (meta.intrinsics.width, meta.intrinsics.height)
        );
        // The person is colored, the empty background black.
        assert!(overlay.pixels().any(|p| p.0 == [0, 0, 0]));
        assert!(overlay.pixels().any(|p| p.0 != [0, 0, 0]));
    }
    let coco: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&summary.coco_results).unwrap()).unwrap();
    let people: usize = preds.images.values().map(Vec::len).sum();
    assert_eq!(coco.as_array().unwrap().len(), people);
    assert!(summary.end_to_end_fps > 0.0 && summary.median_end_to_end_ms > 0.0);
    let report = dihgen_eval::metrics::evaluate(
        &metas,
        &preds,
        &dihgen_eval::metrics::EvalConfig::default(),
    )
    .unwrap();
    assert!(report.to_json().unwrap().contains("precision"));

    // The same frames as PNG files give the same people, keyed by file stem; runs repeat exactly.
    let pngs = run.path().join("pngs");
    std::fs::create_dir_all(&pngs).unwrap();
    for r in dataset.samples() {
        let r = r.unwrap();
        let (w, h) = r.size();
        let png = dihgen_format::codec::encode_depth_mm_png(&r.depth_mm, w, h).unwrap();
        std::fs::write(pngs.join(format!("{}.png", r.key)), png).unwrap();
    }
    let out2 = run.path().join("infer-png");
    let again = infer(&options(&model, &pngs, &out2)).unwrap();
    assert_eq!(
        std::fs::read(&again.predictions).unwrap(),
        std::fs::read(&summary.predictions).unwrap()
    );
}

#[test]
fn unreadable_images_and_foreign_checkpoints_are_clear_errors() {
    let Trained { data, run, model } = trained(1, 32);

    let bad = run.path().join("broken.png");
    std::fs::write(&bad, b"not a png").unwrap();
    let err = infer(&options(&model, &bad, &run.path().join("a"))).unwrap_err();
    let err = format!("{err:#}");
    assert_mentions(&err, &["broken.png", "depth PNG"]);

    let gray8 = run.path().join("gray8.png");
    image::GrayImage::new(8, 8).save(&gray8).unwrap();
    let err = infer(&options(&model, &gray8, &run.path().join("b"))).unwrap_err();
    let err = format!("{err:#}");
    assert!(err.contains("gray8.png"), "{err}");

    let foreign = run.path().join("foreign.ot");
    tch::Tensor::save_multi(
        &[("weight", &tch::Tensor::zeros([3], tch::kind::FLOAT_CPU))],
        &foreign,
    )
    .unwrap();
    let err = infer(&options(&foreign, data.path(), &run.path().join("c"))).unwrap_err();
    let err = format!("{err:#}");
    assert_mentions(&err, &["foreign.ot", "not a usable dihgen checkpoint"]);
}

#[test]
fn exr_inputs_batches_and_inpainting() {
    let Trained { data, run, model } = trained(4, 33);
    let base_out = run.path().join("base");
    let base = infer(&permissive_options(&model, data.path(), &base_out)).unwrap();
    let base_preds = Predictions::read(&base.predictions).unwrap();
    assert!(base.people > 0, "the permissive association finds people");

    // EXR files in meters give exactly the dataset's predictions.
    let exrs = run.path().join("exr");
    std::fs::create_dir_all(&exrs).unwrap();
    let dataset = dihgen_format::manifest::Dataset::open(data.path()).unwrap();
    for r in dataset.samples() {
        let r = r.unwrap();
        let (w, h) = r.size();
        let m: Vec<f32> = r.depth_mm.iter().map(|&d| d as f32 / 1000.0).collect();
        let exr = dihgen_format::codec::encode_depth_exr(&m, w, h).unwrap();
        std::fs::write(exrs.join(format!("{}.exr", r.key)), exr).unwrap();
    }
    let from_exr = infer(&permissive_options(
        &model,
        &exrs,
        &run.path().join("from-exr"),
    ))
    .unwrap();
    assert_eq!(
        std::fs::read(&from_exr.predictions).unwrap(),
        std::fs::read(&base.predictions).unwrap()
    );

    // Batches of 3 (a full and a partial one): every frame gets its predictions, and the
    // network's maps of a batch equal those of its frames run one by one up to float rounding.
    // (The people a permissive association finds on the nearly flat maps of a barely trained
    // network can move with that rounding, so the maps are compared, not the people.)
    let batched = infer(&Opts {
        batch: 3,
        ..permissive_options(&model, data.path(), &run.path().join("batched"))
    })
    .unwrap();
    assert_eq!(batched.frames, 4);
    let batched = Predictions::read(&batched.predictions).unwrap();
    assert!(batched.images.keys().eq(base_preds.images.keys()));
    let engine = TorchEngine::load(&model, DeviceChoice::Cpu, None).unwrap();
    let x = dihgen_train::net::with_torch_rng(|| {
        tch::Tensor::rand([3, 1, 104, 128], (tch::Kind::Float, tch::Device::Cpu))
    }) - 0.5;
    let (_, together) = tch::no_grad(|| engine.net().forward(&x, false))
        .pop()
        .unwrap();
    for i in 0..3 {
        let (_, alone) = tch::no_grad(|| engine.net().forward(&x.narrow(0, i, 1), false))
            .pop()
            .unwrap();
        let diff = (together.narrow(0, i, 1) - alone)
            .abs()
            .max()
            .double_value(&[]);
        assert!(diff < 1e-4, "frame {i}: batched maps differ by {diff}");
    }

    // Inpainting fills the empty background with depth, which changes what the network sees.
    let inpainted = infer(&Opts {
        inpaint: true,
        overlay: true,
        ..permissive_options(&model, data.path(), &run.path().join("inpainted"))
    })
    .unwrap();
    assert_eq!(inpainted.frames, 4);
    assert_ne!(
        std::fs::read(&inpainted.predictions).unwrap(),
        std::fs::read(&base.predictions).unwrap()
    );
    // The overlay shows the frame as the network saw it: no black (no data) pixel is left.
    let key = base_preds.images.keys().next().unwrap();
    let overlay = image::open(
        run.path()
            .join("inpainted/overlay")
            .join(format!("{key}.png")),
    );
    assert!(overlay
        .unwrap()
        .to_rgb8()
        .pixels()
        .all(|p| p.0 != [0, 0, 0]));
}

#[test]
fn coco_results_use_the_image_ids_of_export_coco() {
    let Trained { data, run, model } = trained(3, 34);
    let out = run.path().join("infer");
    let s = infer(&permissive_options(&model, data.path(), &out)).unwrap();
    let gt = run.path().join("gt.json");
    dihgen_eval::coco::export_coco(data.path(), &gt).unwrap();
    let gt_json: serde_json::Value = serde_json::from_slice(&std::fs::read(&gt).unwrap()).unwrap();
    let ids: Vec<(u64, String)> = gt_json["images"]
        .as_array()
        .unwrap()
        .iter()
        .map(|i| {
            let name = i["file_name"].as_str().unwrap();
            let key = name
                .rsplit('/')
                .next()
                .unwrap()
                .trim_end_matches(".depth.png");
            (i["id"].as_u64().unwrap(), key.to_string())
        })
        .collect();
    let preds = Predictions::read(&s.predictions).unwrap();
    let results: serde_json::Value =
        serde_json::from_slice(&std::fs::read(&s.coco_results).unwrap()).unwrap();
    let results = results.as_array().unwrap();
    // Results come image by image in dataset order, each with its export id.
    let mut expected = Vec::new();
    for (id, key) in &ids {
        expected.extend(std::iter::repeat_n(*id, preds.images[key].len()));
    }
    let got: Vec<u64> = results
        .iter()
        .map(|r| r["image_id"].as_u64().unwrap())
        .collect();
    assert_eq!(got, expected);
    assert!(!got.is_empty());

    // pycocotools loads the results against the export and evaluates them.
    if !dihgen_testkit::pycocotools() {
        return;
    }
    let script = r#"
import sys, json, contextlib, io
import numpy as np
from pycocotools.coco import COCO
from pycocotools.cocoeval import COCOeval
with contextlib.redirect_stdout(io.StringIO()):
    gt = COCO(sys.argv[1])
    dt = gt.loadRes(sys.argv[2])
    e = COCOeval(gt, dt, "keypoints")
    e.params.kpt_oks_sigmas = np.full(17, 0.08)
    e.evaluate(); e.accumulate(); e.summarize()
print(json.dumps({"detections": len(dt.getAnnIds()), "ap": float(e.stats[0])}))
"#;
    let out = dihgen_testkit::python()
        .args(["-c", script])
        .arg(&gt)
        .arg(&s.coco_results)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "pycocotools: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let report: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(report["detections"].as_u64(), Some(results.len() as u64));
    let ap = report["ap"].as_f64().unwrap();
    assert!((-1.0..=1.0).contains(&ap), "{ap}");
}

#[test]
fn mismatched_sizes_and_checkpoints_are_clear_errors() {
    let Trained { data, run, model } = trained(1, 35);
    let out = run.path().join("out");

    // Images of one run must share one size.
    let mixed = run.path().join("mixed");
    std::fs::create_dir_all(&mixed).unwrap();
    write_png(&mixed.join("a.png"), 128, 104);
    write_png(&mixed.join("b.png"), 256, 208);
    let err = err_of(infer(&options(&model, &mixed, &out)));
    assert_mentions(&err, &["b.png", "256×208", "128×104"]);

    // An aspect ratio far from the network input's (128×104) is refused.
    let tall = run.path().join("tall.png");
    write_png(&tall, 100, 200);
    let err = err_of(infer(&options(&model, &tall, &out)));
    assert_mentions(&err, &["tall.png", "100×200", "aspect"]);

    // A checkpoint of another architecture than asked for.
    let err = err_of(infer(&Opts {
        expect_arch: Some(Arch::Cpm),
        ..options(&model, data.path(), &out)
    }));
    assert_mentions(&err, &["checkpoint.ot", "RPM-1S", "--arch cpm"]);

    // Tensors that do not fit the checkpoint's own recorded network: name and shapes.
    let edit = |name: &str, change: &dyn Fn(&mut serde_json::Value)| {
        let tensors = tch::Tensor::load_multi(&model).unwrap();
        let edited: Vec<(String, tch::Tensor)> = tensors
            .into_iter()
            .map(|(n, t)| {
                if n != "state" {
                    return (n, t);
                }
                let bytes: Vec<u8> = Vec::try_from(&t).unwrap();
                let mut state: serde_json::Value = serde_json::from_slice(&bytes).unwrap();
                change(&mut state);
                (
                    n,
                    tch::Tensor::from_slice(&serde_json::to_vec(&state).unwrap()),
                )
            })
            .collect();
        let path = run.path().join(name);
        tch::Tensor::save_multi(&edited, &path).unwrap();
        path
    };
    let narrow = edit("narrow.ot", &|s| s["config"]["width"] = 16.into());
    let err = err_of(infer(&options(&narrow, data.path(), &out)));
    assert_mentions(&err, &["narrow.ot", "has shape [32", "the network [16"]);
    let relabelled = edit("relabelled.ot", &|s| s["config"]["arch"] = "cpm".into());
    let err = err_of(infer(&options(&relabelled, data.path(), &out)));
    assert_mentions(&err, &["relabelled.ot", "no tensor for "]);
}
