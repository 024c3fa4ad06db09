//! Part maps and visibility by body part through the CLI: the visible rates of a fixed seed are
//! the ones docs/labels.md documents, both renderers draw the same part maps, `--no-parts` only
//! leaves the maps out, and schema-1 datasets (no part maps) still validate, preview and train.

use std::collections::BTreeMap;
use std::path::Path;

use dihgen_format::manifest::{write_manifest, Dataset};
use dihgen_format::shard::ShardWriter;
use dihgen_testkit::dir::files;

fn render(out: &Path, args: &[&str]) {
    crate::run_ok(
        crate::dihgen()
            .args(["render", "--no-progress", "--out"])
            .arg(out)
            .args(args),
    );
}

/// The "range" column of the visible-rate table in docs/labels.md: keypoint → [lo, hi] %.
fn documented_ranges() -> BTreeMap<String, [f64; 2]> {
    let doc = std::fs::read_to_string(dihgen_testkit::repo().join("docs/labels.md")).unwrap();
    let table = doc
        .split("| keypoint | depth test (schema 1) | by part | range |")
        .nth(1)
        .expect("docs/labels.md has the visible-rate table");
    table
        .lines()
        .skip(2)
        .take_while(|l| l.starts_with('|'))
        .map(|l| {
            let cells: Vec<&str> = l.split('|').map(str::trim).collect();
            let (lo, hi) = cells[4].trim_end_matches(" %").split_once('–').unwrap();
            (
                cells[1].to_string(),
                [lo.parse().unwrap(), hi.parse().unwrap()],
            )
        })
        .collect()
}

#[test]
fn visible_rates_of_a_fixed_seed_lie_in_the_documented_ranges() {
    let dir = tempfile::tempdir().unwrap();
    render(
        dir.path(),
        &["--count", "300", "--seed", "11", "--renderer", "cpu"],
    );
    let dataset = Dataset::open(dir.path()).unwrap();
    let visible = &dataset.manifest().totals.visible;
    let ranges = documented_ranges();
    assert_eq!(ranges.len(), 17, "{ranges:?}");
    let mut wrong = Vec::new();
    for (name, [lo, hi]) in &ranges {
        let rate = 100.0 * visible.get(name).copied().unwrap_or(0.0);
        if !(*lo..=*hi).contains(&rate) {
            wrong.push(format!("{name}: {rate:.1} % not in {lo}–{hi} %"));
        }
    }
    assert!(wrong.is_empty(), "{}", wrong.join("\n"));
    // The target: hips visible in at least 60 % of the default render.
    assert!(visible["LeftHip"] >= 0.6 && visible["RightHip"] >= 0.6);
}

#[test]
fn both_renderers_draw_the_same_part_maps_and_no_parts_only_leaves_them_out() {
    let run = tempfile::tempdir().unwrap();
    let (cpu, gpu, bare) = (
        run.path().join("cpu"),
        run.path().join("wgpu"),
        run.path().join("bare"),
    );
    let common = ["--count", "12", "--seed", "5", "--people", "1..3"];
    render(&cpu, &[&common[..], &["--renderer", "cpu"]].concat());
    render(&gpu, &[&common[..], &["--renderer", "wgpu"]].concat());
    render(
        &bare,
        &[&common[..], &["--renderer", "cpu", "--no-parts"]].concat(),
    );
    let (a, b, c) = (
        crate::samples(&cpu),
        crate::samples(&gpu),
        crate::samples(&bare),
    );
    let (mut same, mut pixels) = (0usize, 0usize);
    for (x, y) in a.iter().zip(&b) {
        let (px, py) = (x.parts.as_ref().unwrap(), y.parts.as_ref().unwrap());
        for i in 0..x.mask.len() {
            if x.mask[i] != 0 && y.mask[i] != 0 {
                pixels += 1;
                same += usize::from(px[i] == py[i]);
            }
        }
        assert!(px.iter().zip(&x.mask).all(|(&p, &m)| (p == 0) == (m == 0)));
        assert!(px.iter().all(|&p| (0..=18).contains(&p)));
    }
    assert!(pixels > 10_000, "{pixels} mask pixels");
    let agree = same as f64 / pixels as f64;
    assert!(
        agree >= 0.995,
        "part maps agree on {:.3} % of the mask",
        100.0 * agree
    );

    // --no-parts: the same depth, mask and labels, without the parts member.
    assert_eq!(a.len(), c.len());
    for (x, y) in a.iter().zip(&c) {
        assert_eq!(
            (&x.meta, &x.depth_mm, &x.mask),
            (&y.meta, &y.depth_mm, &y.mask)
        );
        assert!(y.parts.is_none());
    }
    let names = files(&bare);
    assert!(!names.keys().any(|n| n.contains("parts")));
    let tar = names.iter().find(|(n, _)| n.ends_with(".tar")).unwrap().1;
    assert!(!String::from_utf8_lossy(tar).contains(".parts.png"));
    let tar = files(&cpu)
        .into_iter()
        .find(|(n, _)| n.ends_with(".tar"))
        .unwrap()
        .1;
    assert!(String::from_utf8_lossy(&tar).contains("s000000000.parts.png"));
}

/// Rewrites the dataset in `src` as schema 1 into `dst`: no part maps, `schema: 1`.
fn as_schema1(src: &Path, dst: &Path) {
    let dataset = Dataset::open(src).unwrap();
    std::fs::create_dir_all(dst).unwrap();
    let mut writer = ShardWriter::create(dst, &dataset.manifest().name, 0).unwrap();
    for r in dataset.samples() {
        let mut r = r.unwrap();
        r.meta.schema = 1;
        r.parts = None;
        writer.add(&r).unwrap();
    }
    let info = writer.finish(&Default::default()).unwrap();
    let mut manifest = dataset.manifest().clone();
    manifest.shards = vec![info];
    write_manifest(dst, &manifest).unwrap();
}

#[test]
fn schema1_datasets_still_validate_preview_and_train() {
    let run = tempfile::tempdir().unwrap();
    let (new, old) = (run.path().join("new"), run.path().join("old"));
    render(&new, &["--count", "6", "--seed", "3", "--no-folds"]);
    as_schema1(&new, &old);
    let records = crate::samples(&old);
    assert!(records
        .iter()
        .all(|r| r.meta.schema == 1 && r.parts.is_none()));
    crate::run_ok(
        crate::dihgen()
            .args(["validate", "--no-progress"])
            .arg(&old),
    );
    let sheet = run.path().join("sheet.png");
    crate::run_ok(
        crate::dihgen()
            .arg("preview")
            .arg(&old)
            .arg("--out")
            .arg(&sheet)
            .args(["--count", "4"]),
    );
    assert!(std::fs::metadata(&sheet).unwrap().len() > 1000);
    // A part map in a schema-1 sample is refused, naming the sample.
    let mut bad = records[0].clone();
    bad.parts = Some(vec![0; bad.mask.len()]);
    let e = bad.validate().unwrap_err().to_string();
    assert!(e.contains(&bad.key) && e.contains("schema 1"), "{e}");
    #[cfg(feature = "train")]
    {
        let model = crate::eval::tiny_model(&old, &run.path().join("train"));
        assert!(model.is_file());
    }
}

#[test]
fn seats_survive_compositing_and_coco_export_counts_only_people() {
    let run = tempfile::tempdir().unwrap();
    let data = run.path().join("seated");
    let clip = dihgen_testkit::repo().join("mocap/sit_000.bvh");
    let clip = clip.to_str().unwrap();
    let common = ["--count", "6", "--seed", "2", "--no-folds", "--mocap", clip];
    render(
        &data,
        &[&common[..], &["--backgrounds", "default", "--composite"]].concat(),
    );
    crate::run_ok(
        crate::dihgen()
            .args(["validate", "--no-progress"])
            .arg(&data),
    );
    let records = crate::samples(&data);
    for r in &records {
        assert_eq!(r.meta.props.len(), 1, "{}: one seat", r.key);
        let parts = r.parts.as_ref().unwrap();
        let seat: Vec<usize> = (0..r.mask.len()).filter(|&i| r.mask[i] == 255).collect();
        // In front of the room (the nearest surface wins the composite), with its own part
        // wherever the sensor noise left depth.
        assert!(seat.len() > 50, "{}: {} seat pixels", r.key, seat.len());
        let seen = seat.iter().filter(|&&i| r.depth_mm[i] > 0).count();
        assert!(
            2 * seen > seat.len(),
            "{}: {seen} of {} with depth",
            r.key,
            seat.len()
        );
        for &i in &seat {
            let want = if r.depth_mm[i] > 0 { 19 } else { 0 };
            assert_eq!(parts[i], want, "{}: pixel {i}", r.key);
        }
    }
    let coco = run.path().join("coco.json");
    crate::run_ok(
        crate::dihgen()
            .args(["export", "coco"])
            .arg(&data)
            .arg("--out")
            .arg(&coco),
    );
    let coco: serde_json::Value = serde_json::from_slice(&std::fs::read(&coco).unwrap()).unwrap();
    let people: usize = records.iter().map(|r| r.meta.people.len()).sum();
    assert_eq!(coco["annotations"].as_array().unwrap().len(), people);
}
