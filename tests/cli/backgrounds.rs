//! `dihgen backgrounds build`: a set that loads with its floors, and bad input refused.

use std::path::Path;

use dihgen_data::background::{BackgroundConfig, BackgroundSet};
use dihgen_types::camera::Intrinsics;

fn files(dir: &Path) -> Vec<String> {
    let mut names: Vec<String> = std::fs::read_dir(dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    names.sort();
    names
}

#[test]
fn cli_writes_a_loadable_set_and_rejects_bad_input() {
    let dir = tempfile::tempdir().unwrap();
    let out = crate::dihgen()
        .args([
            "backgrounds",
            "build",
            "--count",
            "3",
            "--seed",
            "4",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    assert_eq!(
        files(dir.path()),
        [
            "camera-intrinsics.txt",
            "room-00000.json",
            "room-00000.png",
            "room-00001.json",
            "room-00001.png",
            "room-00002.json",
            "room-00002.png"
        ]
    );
    let set = BackgroundSet::open(dir.path(), &BackgroundConfig::default()).unwrap();
    assert_eq!(set.intrinsics, Intrinsics::kinect_v2());
    for i in 0..3 {
        let b = set.load(i).unwrap();
        assert_eq!(b.floor, Some(b.meta.unwrap().floor.plane()));
        assert_eq!(set.load_depth(i).unwrap().depth, b.depth);
    }
    let bad = crate::dihgen()
        .args([
            "backgrounds",
            "build",
            "--count",
            "1",
            "--intrinsics",
            "300,300,x,1,2,3",
            "--out",
        ])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!bad.status.success());
    let err = String::from_utf8_lossy(&bad.stderr);
    assert!(err.contains("cx"), "{err}");
    // Extra depth images in the folder would silently join the set: refused.
    let stale = crate::dihgen()
        .args(["backgrounds", "build", "--count", "1", "--out"])
        .arg(dir.path())
        .output()
        .unwrap();
    assert!(!stale.status.success());
    let err = String::from_utf8_lossy(&stale.stderr);
    assert!(err.contains("room-00001.png"), "{err}");
}
