//! `dihgen eval --model/--compare` and `dihgen bench fps` through the CLI: a tiny RPM trained in
//! the test is evaluated on the test fold of a rendered dataset; the results table has the
//! paper's columns, exact parameter counts and measured FPS.
use std::path::Path;
use std::process::Command;

use dihgen_eval::report::ResultsTable;
use dihgen_testkit::assert_mentions;
use dihgen_train::net::Arch;
use dihgen_types::fold::Fold;

/// Trains RPM-1S (w = 32) at 128×104 on the CPU for 2 iterations of 2 clean, unaugmented bodies
/// through `dihgen train`; returns the checkpoint. Barely trained: enough to run the evaluation
/// end to end, not to judge accuracy.
pub(crate) fn tiny_model(data: &Path, out: &Path) -> std::path::PathBuf {
    std::fs::create_dir_all(out).unwrap();
    let config = out.join("train.toml");
    std::fs::write(
        &config,
        "input_width = 128\ninput_height = 104\nloader_threads = 1\ncheckpoint_every = 1000\n\
         [pipeline.augment]\npixel_dropout = 0.0\nrotation_probability = 0.0\n",
    )
    .unwrap();
    crate::run_ok(
        crate::dihgen()
            .arg("train")
            .arg("--config")
            .arg(&config)
            .arg("--data")
            .arg(data)
            .arg("--out")
            .arg(out)
            .args([
                "--arch", "rpm", "--stages", "1", "--width", "32", "--batch", "2",
            ])
            .args(["--iterations", "2", "--lr", "2e-5", "--device", "cpu"]),
    );
    out.join("checkpoint.ot")
}

/// Copies a rendered dataset, assigning folds: sample i is "test" when i % 2 == 1 (else
/// "train"), or `other` when given.
fn with_folds(src: &Path, dst: &Path) -> Vec<String> {
    with_folds_as(src, dst, Fold::Test)
}

/// [`with_folds`] with `other` for the odd samples; returns their keys.
fn with_folds_as(src: &Path, dst: &Path, other: Fold) -> Vec<String> {
    let dataset = dihgen_format::manifest::Dataset::open(src).unwrap();
    std::fs::create_dir_all(dst).unwrap();
    let mut writer =
        dihgen_format::shard::ShardWriter::create(dst, &dataset.manifest().name, 0).unwrap();
    let mut test_keys = Vec::new();
    for (i, r) in dataset.samples().enumerate() {
        let mut r = r.unwrap();
        let fold = if i % 2 == 1 { other } else { Fold::Train };
        r.meta.fold = Some(fold);
        if fold == other {
            test_keys.push(r.key.clone());
        }
        writer.add(&r).unwrap();
    }
    let info = writer.finish(&Default::default()).unwrap();
    let mut manifest = dataset.manifest().clone();
    manifest.shards = vec![info];
    dihgen_format::manifest::write_manifest(dst, &manifest).unwrap();
    test_keys
}

/// `dihgen eval` on the CPU, timing `frames` forward passes at 128×104 after `warmup`.
fn eval_cmd(frames: &str, warmup: &str) -> Command {
    let mut cmd = crate::dihgen();
    cmd.args([
        "eval", "--device", "cpu", "--frames", frames, "--warmup", warmup,
    ])
    .args(["--fps-size", "128", "104"]);
    cmd
}

#[test]
fn eval_model_and_compare_write_table_one() {
    let rendered = crate::render_dataset(4, 41);
    let run = tempfile::tempdir().unwrap();
    let data = run.path().join("data");
    let test_keys = with_folds(rendered.path(), &data);
    assert_eq!(test_keys.len(), 2);
    let model = tiny_model(rendered.path(), &run.path().join("rpm1s"));

    let out = run.path().join("eval");
    let stdout = crate::stdout_of(
        eval_cmd("3", "1")
            .arg("--model")
            .arg(&model)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&out),
    );
    assert!(
        stdout.contains("| rpm1s | RPM-1S | 1 | 32 | scratch |"),
        "{stdout}"
    );
    let table: ResultsTable =
        serde_json::from_slice(&std::fs::read(out.join("table.json")).unwrap()).unwrap();
    assert_eq!(table.rows.len(), 1);
    let row = &table.rows[0];
    assert_eq!(
        row.parameters,
        dihgen_train::net::parameters(Arch::Rpm, 1, 32)
    );
    assert_eq!((row.stages, row.width), (1, Some(32)));
    assert_eq!(row.images, 2, "only the test fold is evaluated");
    assert!(row.fps > 0.0 && row.end_to_end_fps > 0.0);
    assert!(row.device.starts_with("CPU: "), "{}", row.device);
    assert_eq!(table.protocol.frames, 3);
    assert_eq!((table.protocol.width, table.protocol.height), (128, 104));
    let md = std::fs::read_to_string(out.join("table.md")).unwrap();
    assert!(
        md.contains("median over 3 frames at 128×104, batch 1"),
        "{md}"
    );
    // The per-model report scores exactly the test fold's images.
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["images"], 2);
    let preds = dihgen_eval::predictions::Predictions::read(&out.join("predictions.json")).unwrap();
    assert_eq!(preds.images.keys().cloned().collect::<Vec<_>>(), test_keys);
    assert!(out.join("results_coco.json").is_file() && out.join("fps.json").is_file());

    // Two models side by side: one folder each, rows in the order given.
    let other = run.path().join("copy/checkpoint.ot");
    std::fs::create_dir_all(other.parent().unwrap()).unwrap();
    std::fs::copy(&model, &other).unwrap();
    let out2 = run.path().join("compare");
    crate::run_ok(
        eval_cmd("2", "0")
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&out2)
            .arg("--compare")
            .arg(&model)
            .arg(&other),
    );
    let table: ResultsTable =
        serde_json::from_slice(&std::fs::read(out2.join("table.json")).unwrap()).unwrap();
    let names: Vec<&str> = table.rows.iter().map(|r| r.model.as_str()).collect();
    assert_eq!(names, ["rpm1s", "copy"]);
    assert_eq!(table.rows[0].complete, table.rows[1].complete);
    assert!(out2.join("rpm1s/report.md").is_file() && out2.join("copy/report.md").is_file());

    // A checkpoint of another architecture than asked for is refused by name.
    let err = crate::run_err(
        crate::dihgen()
            .args(["eval", "--device", "cpu", "--arch", "cpm", "--model"])
            .arg(&model)
            .arg("--data")
            .arg(&data),
    );
    assert_mentions(&err, &["RPM-1S", "--arch cpm"]);
}

#[test]
fn bench_fps_times_a_random_network() {
    let stdout = crate::stdout_of(crate::dihgen().args([
        "bench", "fps", "--arch", "rpm", "--stages", "1", "--width", "16", "--device", "cpu",
        "--frames", "3", "--warmup", "1",
    ]));
    assert_mentions(&stdout, &["RPM-1S w=16", "at 444×368, batch 1, 3 frames"]);
    assert_mentions(&stdout, &["FPS", "on CPU: "]);
}

#[test]
fn train_lr_find_prints_a_loss_per_rate_and_suggests_one() {
    let rendered = crate::render_dataset(6, 43);
    let run = tempfile::tempdir().unwrap();
    let data = run.path().join("data");
    with_folds_as(rendered.path(), &data, Fold::Val);
    let out = run.path().join("find");
    let config = run.path().join("find.toml");
    std::fs::write(
        &config,
        "input_width = 128\ninput_height = 104\nloader_threads = 1\nval_batches = 1\n",
    )
    .unwrap();
    let stdout = crate::stdout_of(
        crate::dihgen()
            .args(["train", "--lr-find", "--config"])
            .arg(&config)
            .arg("--data")
            .arg(&data)
            .arg("--out")
            .arg(&out)
            .args([
                "--arch", "rpm", "--stages", "1", "--width", "16", "--batch", "2",
            ])
            .args(["--device", "cpu", "--warmup-iterations", "1"])
            .args(["--lr-find-iterations", "3", "--lr-candidates", "1e-5,1e-4"]),
    );
    eprintln!("{stdout}");
    assert!(
        stdout.contains("2 learning rates, 3 iterations each"),
        "{stdout}"
    );
    for row in ["1.0e-5", "1.0e-4"] {
        assert!(
            stdout.lines().any(|l| l.trim_start().starts_with(row)),
            "no row for {row}: {stdout}"
        );
    }
    let found: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out.join("lr-find.json")).unwrap()).unwrap();
    let trials = found["trials"].as_array().unwrap();
    assert_eq!(trials.len(), 2);
    let best = trials
        .iter()
        .min_by(|a, b| {
            a["val_loss"]
                .as_f64()
                .unwrap()
                .total_cmp(&b["val_loss"].as_f64().unwrap())
        })
        .unwrap();
    assert_eq!(found["suggested"], best["lr"]);
    let suggested = format!("suggested lr: {:.1e}", best["lr"].as_f64().unwrap());
    assert!(stdout.contains(&suggested), "{stdout}");
    // It trains nothing: no checkpoint.
    assert!(!out.join("checkpoint.ot").exists());
}
