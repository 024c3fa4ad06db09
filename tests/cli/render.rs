//! End-to-end tests of `dihgen render` on the embedded MakeHuman characters and clips:
//! determinism, shard-split equivalence, resume, readback and label consistency.

use std::path::Path;
use std::process::{Command, Output};

use dihgen_format::manifest::Dataset;
use dihgen_testkit::assert_mentions;
use dihgen_testkit::dir::files;

/// `dihgen render` in shards of 4 (10 samples, seed 11, unless `extra` says otherwise).
fn render_cmd(out: &Path, extra: &[&str]) -> Command {
    let mut cmd = crate::dihgen();
    cmd.args(["render", "--no-progress", "--shard-size", "4"]);
    if !extra.contains(&"--count") {
        cmd.args(["--count", "10"]);
    }
    if !extra.contains(&"--seed") {
        cmd.args(["--seed", "11"]);
    }
    cmd.arg("--out").arg(out).args(extra);
    cmd
}

/// Runs [`render_cmd`], asserting that it succeeds.
fn render(out: &Path, extra: &[&str]) -> Output {
    crate::run_ok(&mut render_cmd(out, extra))
}

/// Runs [`render_cmd`], asserting that it fails; returns its stderr.
fn refused(out: &Path, extra: &[&str]) -> String {
    crate::run_err(&mut render_cmd(out, extra))
}

#[test]
fn same_seed_gives_identical_shards_also_when_split_over_processes() {
    let tmp = tempfile::tempdir().unwrap();
    let (a, b, split) = (
        tmp.path().join("a"),
        tmp.path().join("b"),
        tmp.path().join("split"),
    );
    let out = render(&a, &[]);
    assert!(String::from_utf8_lossy(&out.stdout).contains("images/s"));
    render(&b, &[]);
    for i in ["1", "0", "2"] {
        render(&split, &["--shard-count", "3", "--shard-index", i]);
    }
    let (fa, fb, fs) = (files(&a), files(&b), files(&split));
    let names: Vec<&String> = fa.keys().collect();
    assert_eq!(
        names,
        [
            "dih-000000.json",
            "dih-000000.tar",
            "dih-000001.json",
            "dih-000001.tar",
            "dih-000002.json",
            "dih-000002.tar",
            "manifest.json"
        ]
    );
    assert!(fa == fb, "two runs with the same seed differ");
    assert!(
        fa == fs,
        "a run split over 3 processes differs from a single-process run"
    );

    let other = tmp.path().join("other");
    render(&other, &["--seed", "12"]);
    assert_ne!(
        files(&other)["dih-000000.tar"],
        fa["dih-000000.tar"],
        "the seed has no effect"
    );
}

#[test]
fn resume_renders_only_missing_shards_and_refuses_to_overwrite_without_it() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    render(&dir, &[]);
    let before = files(&dir);
    // Simulate an interrupted run (kill -9 while writing shard 1): the shard lost, the dead
    // writer's claim and temporary file left behind.
    std::fs::remove_file(dir.join("dih-000001.tar")).unwrap();
    let dead = dihgen_format::shard::Owner {
        pid: 4_194_303,
        ..dihgen_format::shard::Owner::me()
    };
    std::fs::write(
        dir.join("dih-000001.claim"),
        serde_json::to_vec(&dead).unwrap(),
    )
    .unwrap();
    let host: String = dead
        .host
        .chars()
        .map(|c| if c.is_ascii_alphanumeric() { c } else { '_' })
        .collect();
    let partial = format!("dih-000001.tar.tmp.{host}-4194303");
    std::fs::write(dir.join(&partial), b"partial").unwrap();

    let msg = refused(&dir, &[]);
    assert!(msg.contains("--resume"), "{msg}");

    let msg = refused(&dir, &["--resume", "--seed", "3"]);
    assert!(msg.contains("different configuration"), "{msg}");

    let resumed = render(&dir, &["--resume"]);
    let stdout = String::from_utf8_lossy(&resumed.stdout);
    assert!(stdout.contains("wrote 4 samples in 1 shards"), "{stdout}");
    let after = files(&dir);
    assert!(!after.contains_key(&partial) && !after.contains_key("dih-000001.claim"));
    assert!(
        before == after,
        "resumed output differs from the uninterrupted run"
    );
}

#[test]
fn the_auto_renderer_is_resolved_printed_recorded_and_kept_on_resume() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    let run = render(&dir, &["--count", "4"]);
    let (want, other) = match dihgen_render::hardware_adapter() {
        Some(_) => ("wgpu", "cpu"),
        None => ("cpu", "wgpu"),
    };
    let stderr = String::from_utf8_lossy(&run.stderr);
    assert!(
        stderr.contains(&format!("renderer: {want} (auto: ")),
        "{stderr}"
    );
    let manifest = Dataset::open(&dir).unwrap().manifest().clone();
    assert_eq!(
        manifest.config["renderer"], want,
        "the manifest records the resolved one"
    );
    // Resuming (or extending) the dataset with the other renderer is refused, naming the flag.
    std::fs::remove_file(dir.join("dih-000000.tar")).unwrap();
    let msg = refused(&dir, &["--count", "4", "--resume", "--renderer", other]);
    assert!(
        msg.contains(&format!("resume with --renderer {want}")),
        "{msg}"
    );
    render(&dir, &["--count", "4", "--resume", "--renderer", want]);
    render(&dir, &["--count", "4", "--resume"]);
}

#[test]
fn shards_read_back_with_labels_consistent_with_depth_and_mask() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    render(&dir, &["--depth-exr"]);
    let dataset = Dataset::open(&dir).unwrap();
    assert_eq!(dataset.len(), 10);
    let manifest = dataset.manifest();
    assert!(manifest.is_complete());
    let mut visible_checked = 0;
    let mut occluded = 0;
    for (i, sample) in dataset.samples().enumerate() {
        let s = sample.unwrap();
        assert_eq!(s.meta.index, i as u64);
        assert_eq!(s.key, format!("s{i:09}"));
        let k = s.meta.intrinsics;
        let (w, h) = (k.width as usize, k.height as usize);
        assert_eq!((s.depth_mm.len(), s.mask.len()), (w * h, w * h));
        // Depth exactly where the mask is, and the EXR agrees with the PNG to the millimeter.
        let exr = s.depth_exr.as_ref().expect("--depth-exr writes EXR");
        for (p, ((&mm, &m), &e)) in s.depth_mm.iter().zip(&s.mask).zip(exr).enumerate() {
            assert_eq!(mm > 0, m == 1, "sample {i} pixel {p}");
            assert!(m <= 1);
            assert!((e * 1000.0 - mm as f32).abs() <= 0.5 + 1e-3);
        }
        let person = &s.meta.people[0];
        // One of the embedded default cast (f01..f12, m01..m12).
        let id = person.character.as_str();
        assert!(
            id.len() == 3
                && (id.starts_with('f') || id.starts_with('m'))
                && id[1..].parse::<u32>().is_ok(),
            "{id}"
        );
        let params = person
            .character_params
            .as_ref()
            .expect("character parameters recorded");
        assert!(params["params"]["height_m"].is_number(), "{params}");
        let area = s.mask.iter().filter(|m| **m == 1).count() as u32;
        assert_eq!(person.mask_area, area);
        assert!(
            person.bbox_mask[3] >= 40.0,
            "person smaller than min_person_height_px"
        );
        assert!(person.keypoints.iter().filter(|k| k.visibility > 0).count() >= 8);
        for kp in &person.keypoints {
            let [u, v] = kp.pixel;
            let inside = u >= -0.5 && v >= -0.5 && u < w as f32 - 0.5 && v < h as f32 - 0.5;
            assert_eq!(
                kp.visibility > 0,
                inside && kp.camera[2] > 0.0,
                "{}",
                kp.name
            );
            if kp.visibility == 1 {
                occluded += 1;
            }
            if kp.visibility != 2 {
                continue;
            }
            // Projection round trip: the depth at a visible keypoint's pixel unprojects onto the
            // body surface in front of the keypoint (its own flesh and clothes, at most the
            // visibility tolerance), along the keypoint's own camera ray.
            let p = v.round() as usize * w + u.round() as usize;
            if s.mask[p] == 0 {
                continue;
            }
            let z = s.depth_mm[p] as f32 / 1000.0;
            let surface = k.unproject(u.round(), v.round(), z);
            let kp_cam = glam::Vec3::from(kp.camera);
            // A sharply bent elbow or knee of the decimated mesh can stick out of its own
            // surface by a few centimetres.
            assert!(
                kp_cam.z - z > -0.12,
                "{}: surface {} m behind the keypoint",
                kp.name,
                z - kp_cam.z
            );
            assert!(
                (surface - kp_cam).length()
                    < dihgen_types::label::VISIBILITY_TOLERANCE_M + 0.02 * kp_cam.z,
                "{}: {surface} vs {kp_cam}",
                kp.name
            );
            visible_checked += 1;
        }
    }
    assert!(
        visible_checked > 50,
        "only {visible_checked} visible keypoints checked"
    );
    assert!(occluded > 0, "10 random views should occlude some keypoint");
}

#[test]
fn bad_config_is_reported_with_file_and_line() {
    let tmp = tempfile::tempdir().unwrap();
    let cfg = tmp.path().join("bad.toml");
    std::fs::write(&cfg, "count = 3\n[camera]\nzone_radius = \"far\"\n").unwrap();
    let msg = refused(&tmp.path().join("o"), &["--config", cfg.to_str().unwrap()]);
    assert_mentions(&msg, &["bad.toml", "zone_radius", "line 3"]);
    assert!(!msg.contains("panicked"), "{msg}");

    let args = ["--count", "2", "--mocap", "/nonexistent/clips"];
    let msg = refused(&tmp.path().join("o2"), &args);
    assert_mentions(&msg, &["/nonexistent/clips", "does not exist"]);
}

/// Values that parse but make no physical sense are refused with the key, the value and the
/// range, before anything is written.
#[test]
fn absurd_but_finite_settings_are_refused_by_key_and_range() {
    let tmp = tempfile::tempdir().unwrap();
    for (i, (toml, key, range)) in [
        (
            "[pipeline]\nvisibility_tolerance = nan",
            "pipeline.visibility_tolerance",
            "[0, 1] m",
        ),
        (
            "[camera]\nheight = [-5.0, -1.0]",
            "camera.height[0]",
            "[0.05, 5] m",
        ),
        (
            "[intrinsics]\nwidth = 512\nheight = 424\nfx = 1e-30\nfy = 365.0\ncx = 255.5\ncy = 211.5",
            "intrinsics.fx",
            "[22.39, 29334.7] px, got 1e-30",
        ),
        (
            "[pipeline.augment]\nscale = [1e-30, 1.0]",
            "pipeline.augment.scale[0]",
            "[0.25, 4]",
        ),
        (
            "[pipeline.augment]\nscale = [1.0, 1e30]",
            "pipeline.augment.scale[1]",
            "[0.25, 4]",
        ),
        (
            "[labels]\nmin_person_height_px = nan",
            "labels.min_person_height_px",
            "[0, 8192] px",
        ),
        (
            "[labels]\nvisibility_tolerance = inf",
            "labels.visibility_tolerance",
            "[0, 1] m",
        ),
    ]
    .into_iter()
    .enumerate()
    {
        let cfg = tmp.path().join(format!("absurd{i}.toml"));
        std::fs::write(&cfg, format!("count = 2\n{toml}\n")).unwrap();
        let out = tmp.path().join(format!("o{i}"));
        let msg = refused(&out, &["--config", cfg.to_str().unwrap()]);
        assert_mentions(&msg, &[&format!("absurd{i}.toml"), key, range]);
        assert!(!out.exists(), "{toml}: output written");
    }
    let msg = refused(&tmp.path().join("r"), &["--resolution", "8193", "8193"]);
    assert_mentions(&msg, &["intrinsics", "1..=8192"]);
}

/// The largest accepted image renders through wgpu in batches the adapter's buffers hold: five
/// 8192×8192 images need 1.7 GB of readback, which a power-of-two staging buffer would round up
/// past lavapipe's 2 GiB − 1 limit.
#[test]
fn the_largest_resolution_renders_through_wgpu_in_batches_the_adapter_holds() {
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("big");
    let args = [
        "--renderer",
        "wgpu",
        "--resolution",
        "8192",
        "8192",
        "--count",
        "5",
    ];
    let printed = render(&out, &[&args[..], &["--batch", "8", "--no-folds"]].concat());
    let text = String::from_utf8_lossy(&printed.stdout);
    assert_mentions(&text, &["wrote 5 samples"]);
    let samples: Vec<_> = Dataset::open(&out)
        .unwrap()
        .samples()
        .map(|s| s.unwrap())
        .collect();
    assert_eq!(samples.len(), 5);
    for s in &samples {
        assert_eq!(s.size(), (8192, 8192));
        assert!(s.meta.people[0].mask_area > 0, "{}: nobody rendered", s.key);
    }
}

#[test]
fn rendered_dataset_exports_to_coco_that_pycocotools_loads_and_previews() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    render(&dir, &[]);

    let coco = tmp.path().join("coco.json");
    crate::run_ok(
        crate::dihgen()
            .args(["export", "coco"])
            .arg(&dir)
            .arg("--out")
            .arg(&coco),
    );
    let json: serde_json::Value = serde_json::from_slice(&std::fs::read(&coco).unwrap()).unwrap();
    assert_eq!(json["images"].as_array().unwrap().len(), 10);
    assert_eq!(json["annotations"].as_array().unwrap().len(), 10);
    assert_eq!(
        json["categories"][0]["keypoints"].as_array().unwrap().len(),
        17
    );

    if dihgen_testkit::pycocotools() {
        let check = dihgen_testkit::python()
            .arg(dihgen_testkit::repo().join("scripts/check_coco.py"))
            .arg(&coco)
            .args(["--images", "10", "--annotations", "10"])
            .output()
            .unwrap();
        assert!(
            check.status.success(),
            "pycocotools rejected the export: {}{}",
            String::from_utf8_lossy(&check.stdout),
            String::from_utf8_lossy(&check.stderr)
        );
    }

    let sheet = tmp.path().join("sheet.png");
    crate::run_ok(
        crate::dihgen()
            .arg("preview")
            .arg(&dir)
            .args(["--count", "6", "--columns", "3", "--out"])
            .arg(&sheet),
    );
    let img = image::open(&sheet).unwrap();
    assert!(
        img.width() >= 3 * 512 && img.height() >= 2 * 424,
        "{}×{}",
        img.width(),
        img.height()
    );
}

#[test]
fn cpu_rasteriser_gives_the_same_labels_and_masks_as_wgpu() {
    let tmp = tempfile::tempdir().unwrap();
    let (gpu, cpu) = (tmp.path().join("wgpu"), tmp.path().join("cpu"));
    render(&gpu, &["--count", "4", "--renderer", "wgpu"]);
    render(&cpu, &["--count", "4", "--renderer", "cpu"]);
    let a: Vec<_> = Dataset::open(&gpu)
        .unwrap()
        .samples()
        .map(|s| s.unwrap())
        .collect();
    let b: Vec<_> = Dataset::open(&cpu)
        .unwrap()
        .samples()
        .map(|s| s.unwrap())
        .collect();
    assert_eq!(a.len(), 4);
    for (x, y) in a.iter().zip(&b) {
        let vis = |s: &dihgen_format::shard::SampleRecord| {
            s.meta.people[0]
                .keypoints
                .iter()
                .map(|k| k.visibility)
                .collect::<Vec<_>>()
        };
        assert_eq!(vis(x), vis(y), "{}", x.key);
        let mask_diff = x.mask.iter().zip(&y.mask).filter(|(p, q)| p != q).count();
        assert!(
            mask_diff * 1000 <= x.mask.len(),
            "{}: {mask_diff} mask pixels differ",
            x.key
        );
        let depth_diff = x
            .depth_mm
            .iter()
            .zip(&y.depth_mm)
            .filter(|(p, q)| p.abs_diff(**q) > 1)
            .count();
        assert!(
            depth_diff * 1000 <= x.depth_mm.len(),
            "{}: {depth_diff} depth pixels differ by > 1 mm",
            x.key
        );
    }
}

/// `eval --oracle` at the default 444×368 input: the ground-truth maps of multi-person samples,
/// decoded and scored like a network's output, reach at least 95 % AP and AR; at 144×120 the
/// stride costs recall, so the upper bound falls.
#[test]
fn eval_oracle_scores_the_decoding_upper_bound_of_multi_person_data() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    render(&dir, &["--count", "60", "--people", "2..4", "--no-folds"]);
    let score = |input: [&str; 2]| {
        let out = tmp.path().join(format!("oracle-{}", input[0]));
        let printed = crate::stdout_of(
            crate::dihgen()
                .args(["eval", "--oracle", "--input", input[0], input[1], "--data"])
                .arg(&dir)
                .arg("--out")
                .arg(&out),
        );
        assert_mentions(&printed, &["oracle report", "60 images"]);
        let report: serde_json::Value =
            serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
        let get = |k: &str| report["complete"][k].as_f64().unwrap();
        (get("precision"), get("recall"))
    };
    let (ap, ar) = score(["444", "368"]);
    assert!(ap >= 0.95 && ar >= 0.95, "AP {ap}, AR {ar} at 444×368");
    let (_, small) = score(["144", "120"]);
    assert!(small < ar, "AR {small} at 144×120, {ar} at 444×368");
    let err = crate::run_err(
        crate::dihgen()
            .args(["eval", "--oracle", "--input", "300", "100", "--data"])
            .arg(&dir)
            .arg("--out")
            .arg(tmp.path().join("bad")),
    );
    assert_mentions(&err, &["aspect ratio", "--input"]);
    let err = crate::run_err(
        crate::dihgen()
            .args(["eval", "--oracle", "--data"])
            .arg(tmp.path().join("no-dataset"))
            .arg("--out")
            .arg(tmp.path().join("none")),
    );
    assert_mentions(&err, &["no-dataset", "manifest.json"]);
}

#[test]
fn eval_scores_ground_truth_predictions_perfectly_through_the_cli() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    render(&dir, &["--count", "4"]);
    let mut images = serde_json::Map::new();
    for s in Dataset::open(&dir).unwrap().samples() {
        let s = s.unwrap();
        let people: Vec<serde_json::Value> = s
            .meta
            .people
            .iter()
            .map(|p| {
                let kps: Vec<serde_json::Value> = p
                    .keypoints
                    .iter()
                    .map(|k| match k.visibility {
                        0 => serde_json::Value::Null,
                        _ => serde_json::json!([k.pixel[0], k.pixel[1], 1.0]),
                    })
                    .collect();
                serde_json::json!({ "score": 1.0, "keypoints": kps })
            })
            .collect();
        images.insert(s.key.clone(), serde_json::Value::Array(people));
    }
    let preds = tmp.path().join("preds.json");
    let body = serde_json::json!({ "schema": 1, "images": images });
    std::fs::write(&preds, serde_json::to_vec(&body).unwrap()).unwrap();
    let out_dir = tmp.path().join("eval");
    crate::run_ok(
        crate::dihgen()
            .args(["eval", "--data"])
            .arg(&dir)
            .arg("--predictions")
            .arg(&preds)
            .arg("--out")
            .arg(&out_dir),
    );
    let report: serde_json::Value =
        serde_json::from_slice(&std::fs::read(out_dir.join("report.json")).unwrap()).unwrap();
    assert_eq!(report["images"], 4);
    assert_eq!(report["complete"]["precision"], 1.0, "{report}");
    assert_eq!(report["complete"]["recall"], 1.0, "{report}");
}

#[test]
fn characters_from_files_carry_their_build_parameters() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    let male = dihgen_testkit::repo().join("characters/m01.glb");
    render(
        &dir,
        &[
            "--count",
            "2",
            "--no-folds",
            "--characters",
            male.to_str().unwrap(),
        ],
    );
    for s in Dataset::open(&dir).unwrap().samples() {
        let person = s.unwrap().meta.people.remove(0);
        assert_eq!(person.character, "m01");
        let params = person.character_params.unwrap();
        assert_eq!(params["params"]["sex"], "male");
        assert!(params["params"]["params"]["gender"].as_f64().unwrap() >= 0.9);
    }
}

/// The arguments of a short run: two samples without folds.
const SHORT: [&str; 3] = ["--count", "2", "--no-folds"];

/// A real CMU clip written with one frame line more than its `Frames:` line declares, and with
/// two joints renamed: the first renders with a warning, the second is refused.
#[test]
fn real_bvh_quirks_warn_or_stop_the_run_with_the_file_named() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(assets.join("mocap/cmu/131_01.bvh")).unwrap();
    let last = text.lines().rfind(|l| !l.trim().is_empty()).unwrap();
    let long = tmp.path().join("long.bvh");
    std::fs::write(&long, format!("{}\n{last}\n", text.trim_end())).unwrap();
    let mocap = ["--renderer", "cpu", "--mocap", long.to_str().unwrap()];
    let out = render(&tmp.path().join("long"), &[&SHORT[..], &mocap].concat());
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert_mentions(
        &stderr,
        &["warning: ", "long.bvh", "Frames: 994", "995 frame lines"],
    );
    let renamed = tmp.path().join("renamed.bvh");
    std::fs::write(
        &renamed,
        text.replace("JOINT LeftElbow\n", "JOINT L_Elbow\n")
            .replace("JOINT LeftElbow\r\n", "JOINT L_Elbow\r\n"),
    )
    .unwrap();
    let mocap = ["--mocap", renamed.to_str().unwrap()];
    let stderr = refused(&tmp.path().join("renamed"), &[&SHORT[..], &mocap].concat());
    assert_mentions(&stderr, &["renamed", "LeftForeArm", "L_Elbow"]);
}

/// `dihgen render ... | true`: the reader is gone before the summary is printed. The data is
/// written, and the run ends quietly with success instead of panicking on the closed pipe.
#[test]
fn a_closed_stdout_ends_the_run_quietly() {
    use std::process::Stdio;
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    let mut child = crate::dihgen()
        .args([
            "render",
            "--no-progress",
            "--count",
            "2",
            "--renderer",
            "cpu",
            "--out",
        ])
        .arg(&dir)
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    drop(child.stdout.take());
    let out = child.wait_with_output().unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "{:?}: {stderr}", out.status);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert_eq!(Dataset::open(&dir).unwrap().len(), 2);
}

/// Several processes on one folder at the same time: a split run (one shard subset each) gives
/// the single process's files, and two processes rendering the same shards leave each shard to
/// one writer, every final shard matching its sidecar.
#[test]
fn concurrent_writers_split_a_run_or_leave_each_shard_to_one() {
    let tmp = tempfile::tempdir().unwrap();
    let args = ["--count", "12", "--renderer", "cpu"];
    let single = tmp.path().join("single");
    render(&single, &args);
    let spawn = |dir: &Path, extra: &[&str]| {
        crate::dihgen()
            .args([
                "render",
                "--no-progress",
                "--shard-size",
                "4",
                "--seed",
                "11",
            ])
            .args(args)
            .args(extra)
            .arg("--out")
            .arg(dir)
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::piped())
            .spawn()
            .unwrap()
    };
    let split = tmp.path().join("split");
    let children = [
        spawn(&split, &["--shard-index", "0", "--shard-count", "2"]),
        spawn(&split, &["--shard-index", "1", "--shard-count", "2"]),
    ];
    for c in children {
        let out = c.wait_with_output().unwrap();
        assert!(
            out.status.success(),
            "{}",
            String::from_utf8_lossy(&out.stderr)
        );
    }
    assert!(files(&single) == files(&split), "split run differs");

    let same = tmp.path().join("same");
    let children = [spawn(&same, &[]), spawn(&same, &[])];
    let mut ok = 0;
    for c in children {
        let out = c.wait_with_output().unwrap();
        let stderr = String::from_utf8_lossy(&out.stderr);
        if out.status.success() {
            ok += 1;
        } else {
            assert!(
                stderr.contains("is being written by process") || stderr.contains("--resume"),
                "{stderr}"
            );
        }
    }
    assert!(ok >= 1, "one of the two writers finishes");
    for s in 0..3 {
        assert!(
            dihgen_format::shard::shard_is_complete(&same, "dih", s).unwrap(),
            "shard {s}"
        );
    }
    let names: Vec<String> = files(&same).into_keys().collect();
    assert!(
        names
            .iter()
            .all(|n| !n.contains(".tmp") && !n.ends_with(".claim")),
        "{names:?}"
    );
    // Whatever the interleaving, the shards are those of the single process.
    let (a, b) = (files(&single), files(&same));
    for s in 0..3 {
        let f = format!("dih-00000{s}.tar");
        assert!(a[&f] == b[&f], "{f}");
    }
}

/// A resumed run may submit images in other batch sizes (`--batch` changes no byte of output):
/// the finished dataset, manifest included, is the uninterrupted run's.
#[test]
fn resume_accepts_another_batch_size_and_gives_the_same_files() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    render(&dir, &["--renderer", "cpu"]);
    let before = files(&dir);
    std::fs::remove_file(dir.join("dih-000001.tar")).unwrap();
    render(&dir, &["--renderer", "cpu", "--resume", "--batch", "3"]);
    assert!(files(&dir) == before, "resumed output differs");
}
