//! Tar shard format: round trips, determinism, atomic writes, resume checks and error reports.

use std::fs;
use std::path::Path;
use std::time::Instant;

use dihgen_format::codec::*;
use dihgen_format::manifest::*;
use dihgen_format::shard::*;
use dihgen_testkit::assert_mentions;

const SEED: u64 = 7;

/// Shard `index` of `name` holding the synthetic samples `samples`, two draws rejected.
fn write_shard(dir: &Path, name: &str, index: u64, samples: std::ops::Range<u64>) -> ShardInfo {
    dihgen_testkit::synthetic::write_shard(dir, name, SEED, index, samples, 2)
}

fn errors_of(path: &Path) -> Vec<String> {
    ShardReader::open(path)
        .unwrap()
        .filter_map(|r| r.err())
        .map(|e| format!("{e:#}"))
        .collect()
}

/// A tar of raw members, for building damaged shards.
fn raw_tar(path: &Path, members: &[(String, Vec<u8>)]) {
    let mut b = tar::Builder::new(fs::File::create(path).unwrap());
    for (name, data) in members {
        let mut h = tar::Header::new_ustar();
        h.set_size(data.len() as u64);
        h.set_mode(0o644);
        b.append_data(&mut h, name, data.as_slice()).unwrap();
    }
    b.finish().unwrap();
}

fn members_of(e: &EncodedSample) -> Vec<(String, Vec<u8>)> {
    vec![
        (format!("{}.depth.png", e.key), e.depth_png.clone()),
        (format!("{}.mask.png", e.key), e.mask_png.clone()),
        (format!("{}.json", e.key), e.json.clone()),
    ]
}

#[test]
fn write_then_read_back_identical() {
    let dir = tempfile::tempdir().unwrap();
    let info = write_shard(dir.path(), "train", 0, 0..5);
    assert_eq!(info.file, "train-000000.tar");
    assert_eq!(info.samples, 5);
    assert_eq!(
        file_sha256(&dir.path().join(&info.file)).unwrap(),
        (info.sha256.clone(), info.bytes)
    );

    let read: Vec<SampleRecord> = ShardReader::open(&dir.path().join(&info.file))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(read.len(), 5);
    for (i, rec) in read.iter().enumerate() {
        let (meta, depth_m, mask) = dihgen_testkit::synthetic::sample(
            SEED,
            i as u64,
            dihgen_testkit::synthetic::people_in(i as u64),
        );
        assert_eq!(rec.key, meta.key);
        assert_eq!(rec.meta, meta);
        assert_eq!(rec.mask, mask);
        let mut person_px = 0;
        for (&mm, &m) in rec.depth_mm.iter().zip(&depth_m) {
            if m > 0.0 {
                person_px += 1;
                assert!((mm as f32 - m * 1000.0).abs() <= 0.5, "{mm} mm vs {m} m");
            } else {
                assert_eq!(mm, 0);
            }
        }
        let fraction = person_px as f64 / depth_m.len() as f64;
        assert!((0.02..0.5).contains(&fraction), "person covers {fraction}");
        match &rec.depth_exr {
            Some(exr) => {
                assert_eq!(i % 2, 0);
                assert_eq!(exr, &depth_m, "EXR depth is lossless");
            }
            None => assert_eq!(i % 2, 1),
        }
    }
    let sidecar = read_sidecar(dir.path(), "train", 0).unwrap().unwrap();
    assert_eq!(sidecar.shard, info);
    assert_eq!(sidecar.counts.rendered, 7);
}

#[test]
fn shards_are_byte_deterministic_with_fixed_headers() {
    let (a, b) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    let ia = write_shard(a.path(), "d", 3, 10..13);
    let ib = write_shard(b.path(), "d", 3, 10..13);
    assert_eq!(ia, ib);
    let (ba, bb) = (
        fs::read(a.path().join(&ia.file)).unwrap(),
        fs::read(b.path().join(&ib.file)).unwrap(),
    );
    assert_eq!(ba, bb);
    let mut archive = tar::Archive::new(ba.as_slice());
    let names: Vec<String> = archive
        .entries()
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            let h = e.header();
            assert_eq!(h.mtime().unwrap(), 0);
            assert_eq!((h.uid().unwrap(), h.gid().unwrap()), (0, 0));
            assert_eq!(h.mode().unwrap(), 0o644);
            assert_eq!(h.username_bytes().unwrap_or_default(), b"");
            assert_eq!(h.groupname_bytes().unwrap_or_default(), b"");
            String::from_utf8(e.path_bytes().into_owned()).unwrap()
        })
        .collect();
    assert_eq!(
        names,
        [
            "s000000010.depth.png",
            "s000000010.mask.png",
            "s000000010.json",
            "s000000010.depth.exr",
            "s000000011.depth.png",
            "s000000011.mask.png",
            "s000000011.json",
            "s000000012.depth.png",
            "s000000012.mask.png",
            "s000000012.json",
            "s000000012.depth.exr",
        ]
    );
}

#[test]
fn unfinished_writer_leaves_no_final_file() {
    let dir = tempfile::tempdir().unwrap();
    {
        let mut w = ShardWriter::create(dir.path(), "x", 0).unwrap();
        w.add(&dihgen_testkit::synthetic::record(SEED, 0, false))
            .unwrap();
        let names = names_in(dir.path());
        assert!(
            names.iter().any(|n| n.starts_with("x-000000.tar.tmp.")),
            "writes go to this process's temporary name: {names:?}"
        );
        assert!(names.contains(&"x-000000.claim".to_string()), "{names:?}");
        assert!(!dir.path().join("x-000000.tar").exists());
    }
    let left = names_in(dir.path());
    assert!(left.is_empty(), "dropped writer left {left:?}");
    assert!(!shard_is_complete(dir.path(), "x", 0).unwrap());
}

fn names_in(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    v.sort();
    v
}

#[test]
fn a_second_writer_of_a_claimed_shard_is_refused_and_the_first_writes_a_matching_shard() {
    let dir = tempfile::tempdir().unwrap();
    let mut first = ShardWriter::create(dir.path(), "x", 0).unwrap();
    first
        .add(&dihgen_testkit::synthetic::record(SEED, 0, false))
        .unwrap();
    for takeover in [Takeover::Never, Takeover::Stale] {
        let err = format!(
            "{:#}",
            ShardWriter::create_with(dir.path(), "x", 0, takeover)
                .err()
                .expect("the shard is claimed")
        );
        assert_mentions(
            &err,
            &[
                "x-000000.tar is being written by process",
                &std::process::id().to_string(),
                "x-000000.claim",
            ],
        );
    }
    // Other shards of the folder are free.
    drop(ShardWriter::create(dir.path(), "x", 1).unwrap());
    first.finish(&ShardCounts::default()).unwrap();
    assert!(shard_is_complete(dir.path(), "x", 0).unwrap());
    assert_eq!(names_in(dir.path()), ["x-000000.json", "x-000000.tar"]);
    // Finished, the shard can be written again.
    drop(ShardWriter::create(dir.path(), "x", 0).unwrap());
}

#[test]
fn a_stale_claim_is_taken_over_only_when_resuming() {
    let dir = tempfile::tempdir().unwrap();
    let gone = Owner {
        pid: 4_194_303,
        ..Owner::me()
    };
    assert!(!Path::new("/proc/4194303").exists());
    fs::write(
        dir.path().join("x-000000.claim"),
        serde_json::to_vec(&gone).unwrap(),
    )
    .unwrap();
    let leftover = format!(
        "x-000000.tar.tmp.{}-4194303",
        Owner::me()
            .host
            .replace(|c: char| !c.is_ascii_alphanumeric(), "_")
    );
    fs::write(dir.path().join(&leftover), b"partial").unwrap();
    let err = format!(
        "{:#}",
        ShardWriter::create(dir.path(), "x", 0)
            .err()
            .expect("a stale claim stops a fresh writer")
    );
    assert_mentions(&err, &["process 4194303", "--resume"]);
    let w = ShardWriter::create_with(dir.path(), "x", 0, Takeover::Stale).unwrap();
    assert!(
        !dir.path().join(&leftover).exists(),
        "the old writer's file is removed"
    );
    drop(w);
    assert!(names_in(dir.path()).is_empty());
}

#[test]
fn rewriting_a_shard_removes_its_stale_sidecar_first() {
    let dir = tempfile::tempdir().unwrap();
    write_shard(dir.path(), "x", 0, 0..2);
    assert!(shard_is_complete(dir.path(), "x", 0).unwrap());
    let w = ShardWriter::create(dir.path(), "x", 0).unwrap();
    assert!(!dir.path().join("x-000000.json").exists());
    assert!(!shard_is_complete(dir.path(), "x", 0).unwrap());
    drop(w);
}

#[test]
fn shard_is_complete_detects_damage() {
    let dir = tempfile::tempdir().unwrap();
    let info = write_shard(dir.path(), "t", 1, 0..3);
    let tar = dir.path().join(&info.file);
    let sidecar = dir.path().join("t-000001.json");
    assert!(shard_is_complete(dir.path(), "t", 1).unwrap());
    assert!(
        !shard_is_complete(dir.path(), "t", 0).unwrap(),
        "other index"
    );
    let good = fs::read(&tar).unwrap();

    // Truncated tar.
    fs::write(&tar, &good[..good.len() - 1024]).unwrap();
    assert!(!shard_is_complete(dir.path(), "t", 1).unwrap());
    // Same size, one byte changed.
    let mut bad = good.clone();
    bad[good.len() / 2] ^= 0x40;
    fs::write(&tar, &bad).unwrap();
    assert!(!shard_is_complete(dir.path(), "t", 1).unwrap());
    // Restored.
    fs::write(&tar, &good).unwrap();
    assert!(shard_is_complete(dir.path(), "t", 1).unwrap());
    // Corrupt sidecar, then missing sidecar, then missing tar.
    let side = fs::read(&sidecar).unwrap();
    fs::write(&sidecar, &side[..side.len() / 2]).unwrap();
    assert!(!shard_is_complete(dir.path(), "t", 1).unwrap());
    fs::remove_file(&sidecar).unwrap();
    assert!(!shard_is_complete(dir.path(), "t", 1).unwrap());
    fs::write(&sidecar, &side).unwrap();
    fs::remove_file(&tar).unwrap();
    assert!(!shard_is_complete(dir.path(), "t", 1).unwrap());
}

#[test]
fn truncated_tar_is_reported_with_file_and_member() {
    let dir = tempfile::tempdir().unwrap();
    let info = write_shard(dir.path(), "t", 0, 0..3);
    let path = dir.path().join(&info.file);
    let good = fs::read(&path).unwrap();

    // Locate member boundaries.
    let mut archive = tar::Archive::new(good.as_slice());
    let spans: Vec<(String, u64, u64)> = archive
        .entries()
        .unwrap()
        .map(|e| {
            let e = e.unwrap();
            (
                String::from_utf8(e.path_bytes().into_owned()).unwrap(),
                e.raw_file_position(),
                e.size(),
            )
        })
        .collect();

    // Cut inside the data of the second sample's mask PNG.
    let (name, start, size) = spans
        .iter()
        .find(|s| s.0 == "s000000001.mask.png")
        .unwrap()
        .clone();
    fs::write(&path, &good[..(start + size / 2) as usize]).unwrap();
    let items: Vec<_> = ShardReader::open(&path).unwrap().collect();
    assert_eq!(items.len(), 2, "first sample intact, then the error");
    assert!(items[0].is_ok());
    let err = format!("{:#}", items[1].as_ref().unwrap_err());
    assert_mentions(&err, &["t-000000.tar", &name, "truncated"]);

    // Cut exactly at a header boundary (after a whole member): the end marker is missing.
    let (name, start, size) = spans
        .iter()
        .find(|s| s.0 == "s000000002.json")
        .unwrap()
        .clone();
    let cut = (start + size.div_ceil(512) * 512) as usize;
    fs::write(&path, &good[..cut]).unwrap();
    let errs = errors_of(&path);
    assert_eq!(errs.len(), 1);
    assert_mentions(&errs[0], &["t-000000.tar", &name, "end-of-archive"]);

    // Cut inside a header block.
    fs::write(&path, &good[..(spans[3].1 - 300) as usize]).unwrap();
    let errs = errors_of(&path);
    assert_eq!(errs.len(), 1);
    assert_mentions(&errs[0], &["t-000000.tar", &spans[2].0]);
}

#[test]
fn corrupt_members_are_reported_with_file_and_member() {
    let dir = tempfile::tempdir().unwrap();
    let good = dihgen_testkit::synthetic::record(SEED, 1, false)
        .encode()
        .unwrap();
    let path = dir.path().join("bad.tar");

    // Each edit of the sample's members, and what the first error names.
    type Edit = fn(&mut Vec<(String, Vec<u8>)>, &EncodedSample);
    let cases: [(Edit, &[&str]); 7] = [
        // Corrupt depth PNG data.
        (
            |m, _| {
                let n = m[0].1.len();
                m[0].1[n / 2] ^= 0xff;
                m[0].1[n / 2 + 1] ^= 0xff;
            },
            &["bad.tar", "s000000001.depth.png"],
        ),
        // Mask stored as 16-bit.
        (
            |m, good| m[1].1 = good.depth_png.clone(),
            &["s000000001.mask.png", "L16"],
        ),
        // Invalid JSON: serde's line and column are included.
        (
            |m, _| m[2].1 = b"{\n  \"schema\": 1,\n  \"key\": oops\n}".to_vec(),
            &["s000000001.json", "line 3 column"],
        ),
        // Valid JSON of the wrong shape.
        (
            |m, _| m[2].1 = br#"{"schema": 1, "key": "s000000001"}"#.to_vec(),
            &["s000000001.json", "missing field"],
        ),
        // Missing member.
        (
            |m, _| {
                m.remove(1);
            },
            &["bad.tar", "missing member s000000001.mask.png"],
        ),
        // Image size disagreeing with the intrinsics.
        (
            |m, _| m[1].1 = encode_mask_png(&[0u8; 12], 4, 3).unwrap(),
            &["s000000001.mask.png", "4×3"],
        ),
        // Unknown member type.
        (
            |m, _| m.push(("s000000001.rgb.png".to_string(), vec![1, 2, 3])),
            &["s000000001.rgb.png"],
        ),
    ];
    for (edit, names) in cases {
        let mut m = members_of(&good);
        edit(&mut m, &good);
        raw_tar(&path, &m);
        assert_mentions(&errors_of(&path)[0], names);
    }
    // A member without a suffix.
    raw_tar(&path, &[("README".to_string(), b"hi".to_vec())]);
    assert!(errors_of(&path)[0].contains("member README"));
}

#[test]
fn invalid_records_are_refused_when_writing() {
    let dir = tempfile::tempdir().unwrap();
    let mut w = ShardWriter::create(dir.path(), "x", 0).unwrap();
    let mut rec = dihgen_testkit::synthetic::record(SEED, 0, false);
    rec.mask[100] = 9;
    let err = format!("{:#}", w.add(&rec).unwrap_err());
    assert!(err.contains("mask value 9 at pixel (100, 0)"), "{err}");
    let mut rec = dihgen_testkit::synthetic::record(SEED, 0, false);
    rec.meta.people[0].keypoints[4].pixel[0] = f32::NAN;
    let err = format!("{:#}", w.add(&rec).unwrap_err());
    assert_mentions(&err, &["LeftKnee", "non-finite"]);
    let mut rec = dihgen_testkit::synthetic::record(SEED, 0, false);
    rec.key = "s0.1".to_string();
    rec.meta.key = rec.key.clone();
    assert!(format!("{:#}", w.add(&rec).unwrap_err()).contains("no dots"));
    let rec = dihgen_testkit::synthetic::record(SEED, 0, false);
    w.add(&rec).unwrap();
    assert!(format!("{:#}", w.add(&rec).unwrap_err()).contains("added twice"));
}

#[test]
fn exr_round_trip() {
    let (meta, depth, _) = dihgen_testkit::synthetic::sample(SEED, 5, 2);
    let (w, h) = (meta.intrinsics.width, meta.intrinsics.height);
    let mut noisy = depth.clone();
    noisy[0] = f32::NAN;
    noisy[1] = -3.0;
    noisy[2] = 123.456;
    let exr = encode_depth_exr(&noisy, w, h).unwrap();
    let back = decode_depth_exr(&exr).unwrap();
    assert_eq!((back.width, back.height), (w, h));
    assert_eq!(&back.data[3..], &noisy[3..]);
    assert_eq!(&back.data[..3], &[0.0, 0.0, 123.456]);
    assert_eq!(
        encode_depth_exr(&noisy, w, h).unwrap(),
        exr,
        "deterministic bytes"
    );
    assert!(decode_depth_exr(b"not an exr").is_err());
    assert!(encode_depth_exr(&noisy, w, h + 1).is_err());
}

#[test]
fn depth_png_limits() {
    let depth = [0.0, 0.0005, 1.0, 65.535, 65.6, f32::INFINITY];
    let png = encode_depth_png(&depth, 3, 2).unwrap();
    assert_eq!(
        decode_depth_png(&png).unwrap().data,
        [0, 1, 1000, 65535, 0, 0]
    );
}

#[test]
fn dataset_and_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let manifest = dihgen_testkit::synthetic::write_dataset(dir.path(), "train", SEED, 7, 3);
    assert_eq!(manifest.shards.len(), 3);
    assert!(manifest.is_complete());
    assert_eq!(
        manifest
            .shards
            .iter()
            .map(|s| s.samples)
            .collect::<Vec<_>>(),
        [3, 3, 1]
    );
    assert_eq!(manifest.totals.samples, 7);
    assert_eq!(manifest.totals.rendered, 10);
    assert_eq!(manifest.totals.rejected["too_small"], 3);

    let ds = Dataset::open(dir.path()).unwrap();
    assert_eq!(ds.len(), 7);
    let keys: Vec<String> = ds.samples().map(|r| r.unwrap().key).collect();
    let want: Vec<String> = (0..7).map(|i| format!("s{i:09}")).collect();
    assert_eq!(keys, want);

    // A split run (shards written by separate "processes", in another order, into another
    // directory) yields the same manifest bytes.
    let other = tempfile::tempdir().unwrap();
    for (s, range) in [(2u64, 6..7), (0, 0..3), (1, 3..6)] {
        dihgen_testkit::synthetic::write_shard(other.path(), "train", SEED, s, range, 1);
    }
    let config = serde_json::json!({ "synthetic": true, "total": 7 });
    let m2 = Manifest::collect(other.path(), "train", config, SEED, 3, 3).unwrap();
    write_manifest(other.path(), &m2).unwrap();
    assert_eq!(
        fs::read(dir.path().join("manifest.json")).unwrap(),
        fs::read(other.path().join("manifest.json")).unwrap()
    );

    // A partial run is not complete; a sidecar whose tar was damaged is an error naming it.
    fs::remove_file(other.path().join("train-000001.json")).unwrap();
    let partial =
        Manifest::collect(other.path(), "train", serde_json::json!({}), SEED, 3, 3).unwrap();
    assert!(!partial.is_complete());
    assert_eq!(partial.totals.samples, 4);
    let t0 = other.path().join("train-000000.tar");
    let bytes = fs::read(&t0).unwrap();
    fs::write(&t0, &bytes[..bytes.len() - 512]).unwrap();
    let err = format!(
        "{:#}",
        Manifest::collect(other.path(), "train", serde_json::json!({}), SEED, 3, 3).unwrap_err()
    );
    assert_mentions(&err, &["train-000000.json", "train-000000.tar"]);
}

#[test]
fn dataset_reports_sample_count_mismatch_and_missing_shard() {
    let dir = tempfile::tempdir().unwrap();
    dihgen_testkit::synthetic::write_dataset(dir.path(), "d", SEED, 4, 2);
    // Replace shard 1 with a valid one-sample shard (under another name, then moved).
    let tmp = tempfile::tempdir().unwrap();
    let info = write_shard(tmp.path(), "d", 1, 2..3);
    fs::copy(tmp.path().join(&info.file), dir.path().join("d-000001.tar")).unwrap();
    let mut m = Manifest::read(dir.path()).unwrap();
    m.shards[1].bytes = info.bytes;
    write_manifest(dir.path(), &m).unwrap();
    let ds = Dataset::open(dir.path()).unwrap();
    let errs: Vec<String> = ds
        .samples()
        .filter_map(|r| r.err())
        .map(|e| format!("{e:#}"))
        .collect();
    assert_eq!(errs.len(), 1);
    assert_mentions(&errs[0], &["d-000001.tar", "holds 1 samples"]);

    fs::remove_file(dir.path().join("d-000000.tar")).unwrap();
    let err = format!("{:#}", Dataset::open(dir.path()).unwrap_err());
    assert_mentions(&err, &["d-000000.tar", "missing"]);
    fs::write(
        dir.path().join("manifest.json"),
        "{\"schema\": 1,\n  \"name\": 3}",
    )
    .unwrap();
    let err = format!("{:#}", Dataset::open(dir.path()).unwrap_err());
    assert_mentions(&err, &["manifest.json", "line 2"]);
}

/// 2× nearest-neighbour zoom about the image centre: a closer person, ~4× the coverage.
fn zoomed(rec: &SampleRecord) -> SampleRecord {
    let (w, h) = rec.size();
    let mut out = rec.clone();
    for y in 0..h {
        for x in 0..w {
            let src = ((h / 4 + y / 2) * w + w / 4 + x / 2) as usize;
            out.depth_mm[(y * w + x) as usize] = rec.depth_mm[src];
            out.mask[(y * w + x) as usize] = rec.mask[src];
        }
    }
    out
}

fn bench(label: &str, samples: &[SampleRecord]) {
    let (w, h) = samples[0].size();
    let reps = 10;
    let n = (reps * samples.len()) as f64;
    let per_image_ms = |f: &mut dyn FnMut(&SampleRecord) -> usize| {
        let t = Instant::now();
        let mut bytes = 0;
        for _ in 0..reps {
            for s in samples {
                bytes += f(s);
            }
        }
        (
            t.elapsed().as_secs_f64() * 1e3 / n,
            bytes as f64 / n / 1024.0,
        )
    };
    let (depth_ms, depth_kib) =
        per_image_ms(&mut |s| encode_depth_mm_png(&s.depth_mm, w, h).unwrap().len());
    let (mask_ms, mask_kib) = per_image_ms(&mut |s| encode_mask_png(&s.mask, w, h).unwrap().len());
    let encoded: Vec<_> = samples.iter().map(|s| s.encode().unwrap()).collect();
    let t = Instant::now();
    for _ in 0..reps {
        for e in &encoded {
            decode_depth_png(&e.depth_png).unwrap();
            decode_mask_png(&e.mask_png).unwrap();
        }
    }
    let decode_ms = t.elapsed().as_secs_f64() * 1e3 / n;
    let dir = tempfile::tempdir().unwrap();
    let t = Instant::now();
    let mut writer = ShardWriter::create(dir.path(), "bench", 0).unwrap();
    for r in 0..reps {
        for s in samples {
            let mut s = s.clone();
            s.key = format!("{}r{r}", s.key);
            s.meta.key = s.key.clone();
            writer.add(&s).unwrap();
        }
    }
    writer.finish(&ShardCounts::default()).unwrap();
    let write_ms = t.elapsed().as_secs_f64() * 1e3 / n;
    let cover: f64 = samples
        .iter()
        .map(|s| s.mask.iter().filter(|&&m| m > 0).count() as f64 / s.mask.len() as f64)
        .sum::<f64>()
        / samples.len() as f64;
    println!(
        "{label} {w}x{h}, person cover {:.1}%: depth PNG {depth_ms:.3} ms {depth_kib:.1} KiB; \
         mask PNG {mask_ms:.3} ms {mask_kib:.1} KiB; decode both {decode_ms:.3} ms; \
         full add() incl. JSON, tar, sha256 {write_ms:.3} ms",
        cover * 100.0
    );
}

/// Encoding speed and size of realistic depth and mask images (run with `--ignored`).
#[test]
#[ignore]
fn bench_png_encoding() {
    let samples: Vec<_> = (0..16)
        .map(|i| dihgen_testkit::synthetic::record(SEED, i, false))
        .collect();
    bench("far", &samples);
    let close: Vec<_> = samples.iter().map(zoomed).collect();
    bench("close", &close);
}

#[test]
fn size_only_collection_trusts_sidecars_but_catches_truncation() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path();
    write_shard(dir, "d", 0, 0..3);
    write_shard(dir, "d", 1, 3..5);
    let collect =
        |v: Verify| Manifest::collect_with(dir, "d", serde_json::json!({}), SEED, 3, 2, v);
    let hashed = collect(Verify::Hash).unwrap();
    assert_eq!(collect(Verify::Size).unwrap(), hashed);
    assert!(hashed.is_complete());
    // Same size, one byte changed: only hashing notices.
    let tar = dir.join(shard_file_name("d", 1));
    let mut bytes = fs::read(&tar).unwrap();
    bytes[600] ^= 0xff;
    fs::write(&tar, &bytes).unwrap();
    assert!(collect(Verify::Size).is_ok());
    let e = format!("{:#}", collect(Verify::Hash).unwrap_err());
    assert_mentions(&e, &["d-000001.json", "--resume"]);
    // Truncated: both notice.
    fs::write(&tar, &bytes[..bytes.len() - 512]).unwrap();
    let e = format!("{:#}", collect(Verify::Size).unwrap_err());
    assert!(e.contains("d-000001.json"), "{e}");
}

/// Sample 1 with a part map: its members (depth, mask, parts, json) and the record.
fn with_parts() -> (SampleRecord, Vec<(String, Vec<u8>)>) {
    let mut rec = dihgen_testkit::synthetic::record(SEED, 1, false);
    rec.parts = Some(
        rec.mask
            .iter()
            .map(|&m| if m != 0 { 1 + m % 18 } else { 0 })
            .collect(),
    );
    let e = rec.encode().unwrap();
    let mut m = members_of(&e);
    m.insert(
        2,
        ("s000000001.parts.png".to_string(), e.parts_png.unwrap()),
    );
    (rec, m)
}

#[test]
fn part_maps_round_trip_and_bad_ones_are_reported_with_the_member_and_pixel() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad.tar");
    let (rec, good) = with_parts();
    raw_tar(&path, &good);
    let back: Vec<SampleRecord> = ShardReader::open(&path)
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    assert_eq!(back.len(), 1);
    assert_eq!(back[0], rec);
    let (w, h) = rec.size();
    let outside = rec.mask.iter().position(|&m| m == 0).unwrap();
    let inside = rec.mask.iter().position(|&m| m != 0).unwrap();
    let parts_png = |edit: &dyn Fn(&mut Vec<u8>)| {
        let mut p = rec.parts.clone().unwrap();
        edit(&mut p);
        encode_mask_png(&p, w, h).unwrap()
    };
    let at = |i: usize| format!("pixel ({}, {})", i as u32 % w, i as u32 / w);
    let cases: Vec<(Vec<u8>, Vec<String>)> = vec![
        (
            parts_png(&|p| p[inside] = 20),
            vec![
                "part id 20".into(),
                at(inside),
                "s000000001.parts.png".into(),
            ],
        ),
        (
            parts_png(&|p| p[outside] = 3),
            vec!["outside the mask".into(), at(outside)],
        ),
        (
            encode_mask_png(&[0u8; 12], 4, 3).unwrap(),
            vec!["s000000001.parts.png".into(), "4×3".into()],
        ),
        (
            good[0].1.clone(),
            vec!["s000000001.parts.png".into(), "L16".into()],
        ),
    ];
    for (bytes, names) in cases {
        let mut m = good.clone();
        m[2].1 = bytes;
        raw_tar(&path, &m);
        let names: Vec<&str> = names.iter().map(String::as_str).collect();
        assert_mentions(&errors_of(&path)[0], &names);
    }
    // A schema-1 sample cannot carry a part map.
    let mut old = rec.clone();
    old.meta.schema = 1;
    let mut m = good.clone();
    m[3].1 = serde_json::to_vec(&old.meta).unwrap();
    raw_tar(&path, &m);
    assert_mentions(
        &errors_of(&path)[0],
        &["s000000001", "schema 1 has no part maps"],
    );
}

#[test]
fn props_must_be_finite_sized_and_support_a_person() {
    use dihgen_types::sample::PropMeta;
    let dir = tempfile::tempdir().unwrap();
    let mut w = ShardWriter::create(dir.path(), "x", 0).unwrap();
    let seat = PropMeta {
        kind: "chair".into(),
        supports: Some(1),
        size: [0.45, 0.9, 0.42],
        seat_height: 0.45,
        prop_to_camera: [
            [1.0, 0.0, 0.0, 0.0],
            [0.0, 1.0, 0.0, 0.5],
            [0.0, 0.0, 1.0, 3.0],
            [0.0, 0.0, 0.0, 1.0],
        ],
    };
    let with = |edit: &dyn Fn(&mut SampleRecord)| {
        let mut rec = dihgen_testkit::synthetic::record(SEED, 0, false);
        rec.meta.props = vec![seat.clone()];
        edit(&mut rec);
        rec
    };
    // Mask value 255 is a prop's only in a sample that lists props.
    let mut bare = with(&|r| r.mask[0] = 255);
    bare.meta.props.clear();
    assert_mentions(
        &format!("{:#}", w.add(&bare).unwrap_err()),
        &["mask value 255"],
    );
    type Edit = fn(&mut SampleRecord);
    let cases: [(Edit, &[&str]); 5] = [
        (
            |r| r.meta.props[0].size[0] = f32::NAN,
            &["prop 0 (chair)", "size"],
        ),
        (
            |r| r.meta.props[0].size[2] = -0.4,
            &["prop 0 (chair)", "positive"],
        ),
        (
            |r| r.meta.props[0].seat_height = 1e30,
            &["seat height 1000000"],
        ),
        (
            |r| r.meta.props[0].prop_to_camera[1][3] = f32::INFINITY,
            &["non-finite prop_to_camera"],
        ),
        (
            |r| r.meta.props[0].supports = Some(9),
            &["supports mask id 9", "no person"],
        ),
    ];
    for (edit, names) in cases {
        let err = format!("{:#}", w.add(&with(&edit)).unwrap_err());
        assert_mentions(&err, names);
    }
    w.add(&with(&|r| r.mask[0] = 255)).unwrap();
}
