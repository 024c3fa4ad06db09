//! `dihgen validate` and `render --validate` on rendered datasets, intact and damaged: a flipped
//! byte, a sidecar that lies, a NaN in a sample's JSON, a person whose mask is empty. The last
//! two are re-hashed into their sidecar and manifest, as a faulty writer would leave them, so
//! that the label checks (not the hashes) must catch them.

use std::fs;
use std::path::Path;

use dihgen_format::shard::{file_sha256, read_sidecar, ShardReader, ShardWriter};
use dihgen_testkit::assert_mentions;

const NAME: &str = "dih";

/// Copies the files of dataset `from` into a fresh folder.
fn copy(from: &Path) -> tempfile::TempDir {
    let to = tempfile::tempdir().unwrap();
    for entry in fs::read_dir(from).unwrap() {
        let entry = entry.unwrap();
        fs::copy(entry.path(), to.path().join(entry.file_name())).unwrap();
    }
    to
}

/// Records shard `index`'s current size and SHA-256 in its sidecar and in the manifest.
fn reseal(dir: &Path, index: u64) {
    let tar = dir.join(format!("{NAME}-{index:06}.tar"));
    let (sha, bytes) = file_sha256(&tar).unwrap();
    let sidecar = dir.join(format!("{NAME}-{index:06}.json"));
    let mut value: serde_json::Value =
        serde_json::from_slice(&fs::read(&sidecar).unwrap()).unwrap();
    value["shard"]["sha256"] = sha.clone().into();
    value["shard"]["bytes"] = bytes.into();
    fs::write(&sidecar, serde_json::to_vec_pretty(&value).unwrap()).unwrap();
    let manifest = dir.join("manifest.json");
    let mut value: serde_json::Value =
        serde_json::from_slice(&fs::read(&manifest).unwrap()).unwrap();
    let shard = &mut value["shards"][index as usize];
    shard["sha256"] = sha.into();
    shard["bytes"] = bytes.into();
    fs::write(&manifest, serde_json::to_vec_pretty(&value).unwrap()).unwrap();
}

/// `dihgen validate DIR`, expected to fail: its stderr.
fn invalid(dir: &Path) -> String {
    crate::run_err(crate::dihgen().args(["validate", "--no-progress"]).arg(dir))
}

#[test]
fn validate_passes_rendered_datasets_and_names_each_kind_of_damage() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    let out = crate::stdout_of(
        crate::dihgen()
            .args(["render", "--no-progress", "--count", "12", "--seed", "3"])
            .args([
                "--shard-size",
                "6",
                "--people",
                "1..3",
                "--validate",
                "--out",
            ])
            .arg(&dir),
    );
    assert_mentions(
        &out,
        &["validated", "2 shards (of 2 expected), 12 samples", "valid"],
    );
    let out = crate::stdout_of(
        crate::dihgen()
            .args(["validate", "--no-progress"])
            .arg(&dir),
    );
    assert!(out.contains(": valid"), "{out}");

    // A folder without a dataset, and a manifest that is not JSON, are named.
    let missing = tmp.path().join("nothing-here");
    assert_mentions(&invalid(&missing), &["nothing-here", "manifest.json"]);
    let garbled = copy(&dir);
    fs::write(
        garbled.path().join("manifest.json"),
        b"{\"schema\": 1, trunc",
    )
    .unwrap();
    assert_mentions(
        &invalid(garbled.path()),
        &["manifest.json", "invalid manifest JSON"],
    );

    // A flipped byte in shard 1: its hash, and what no longer decodes, with the file named.
    let flipped = copy(&dir);
    let tar = flipped.path().join("dih-000001.tar");
    let mut bytes = fs::read(&tar).unwrap();
    bytes[700] ^= 0x5a;
    fs::write(&tar, &bytes).unwrap();
    let err = invalid(flipped.path());
    assert_mentions(
        &err,
        &[
            "not a valid dataset",
            "dih-000001.tar",
            "SHA-256",
            "--resume",
        ],
    );

    // A sidecar that records another hash than its shard's and the manifest's.
    let lying = copy(&dir);
    let sidecar = lying.path().join("dih-000000.json");
    let mut value: serde_json::Value =
        serde_json::from_slice(&fs::read(&sidecar).unwrap()).unwrap();
    value["shard"]["sha256"] = "0".repeat(64).into();
    fs::write(&sidecar, serde_json::to_vec_pretty(&value).unwrap()).unwrap();
    let err = invalid(lying.path());
    assert_mentions(
        &err,
        &["dih-000000.json: describes dih-000000.tar", &"0".repeat(64)],
    );

    // A NaN in sample 0's JSON, as serde_json writes one (null), in place of a keypoint's depth.
    let nan = copy(&dir);
    let tar = nan.path().join("dih-000000.tar");
    let mut bytes = fs::read(&tar).unwrap();
    let at = bytes
        .windows(10)
        .position(|w| w == b"\"camera\":[")
        .expect("a keypoint's camera coordinates");
    let start = at + 10;
    let len = bytes[start..].iter().position(|&b| b == b',').unwrap();
    assert!(len >= 4, "a number of at least 4 characters");
    bytes[start..start + len].copy_from_slice(format!("{:<len$}", "null").as_bytes());
    fs::write(&tar, &bytes).unwrap();
    reseal(nan.path(), 0);
    let err = invalid(nan.path());
    assert_mentions(&err, &["dih-000000.tar", "member s000000000.json", "null"]);
    assert!(!err.contains("SHA-256"), "{err}");

    // A person whose mask is empty, written by the shard writer (which checks only that mask
    // values belong to people), so the shard's tar is well-formed and hashed.
    let empty = copy(&dir);
    let records: Vec<_> = ShardReader::open(&empty.path().join("dih-000001.tar"))
        .unwrap()
        .map(|r| r.unwrap())
        .collect();
    let counts = read_sidecar(empty.path(), NAME, 1).unwrap().unwrap().counts;
    let scratch = tempfile::tempdir().unwrap();
    let mut writer = ShardWriter::create(scratch.path(), NAME, 1).unwrap();
    for (i, mut record) in records.into_iter().enumerate() {
        if i == 2 {
            record.mask.fill(0);
            if let Some(parts) = &mut record.parts {
                parts.fill(0);
            }
        }
        writer.add(&record).unwrap();
    }
    writer.finish(&counts).unwrap();
    for file in ["dih-000001.tar", "dih-000001.json"] {
        fs::copy(scratch.path().join(file), empty.path().join(file)).unwrap();
    }
    reseal(empty.path(), 1);
    let err = invalid(empty.path());
    assert_mentions(
        &err,
        &[
            "sample s000000008",
            "visible keypoints but no mask pixel",
            "mask_area is",
        ],
    );
    assert!(!err.contains("SHA-256"), "{err}");
}

#[test]
fn render_validate_checks_the_shards_of_its_own_process() {
    let tmp = tempfile::tempdir().unwrap();
    let dir = tmp.path().join("d");
    let out = crate::stdout_of(
        crate::dihgen()
            .args([
                "render",
                "--no-progress",
                "--count",
                "8",
                "--shard-size",
                "4",
            ])
            .args([
                "--shard-count",
                "2",
                "--shard-index",
                "1",
                "--validate",
                "--out",
            ])
            .arg(&dir),
    );
    assert_mentions(&out, &["1 shards (of 2 expected), 4 samples", "valid"]);
}
