//! `dihgen backgrounds build`: a set that loads with its floors, and bad input refused.

use dihgen_data::background::{BackgroundConfig, BackgroundSet};
use dihgen_testkit::dir;
use dihgen_types::camera::Intrinsics;

#[test]
fn cli_writes_a_loadable_set_and_rejects_bad_input() {
    let out = tempfile::tempdir().unwrap();
    let build = |args: &[&str]| {
        let mut cmd = crate::dihgen();
        cmd.args(["backgrounds", "build"])
            .args(args)
            .arg("--out")
            .arg(out.path());
        cmd
    };
    crate::run_ok(&mut build(&["--count", "3", "--seed", "4"]));
    assert_eq!(
        dir::names(out.path()),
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
    let set = BackgroundSet::open(out.path(), &BackgroundConfig::default()).unwrap();
    assert_eq!(set.intrinsics, Intrinsics::kinect_v2());
    for i in 0..3 {
        let b = set.load(i).unwrap();
        assert_eq!(b.floor, Some(b.meta.unwrap().floor.plane()));
        assert_eq!(set.load_depth(i).unwrap().depth, b.depth);
    }
    let err = crate::run_err(&mut build(&[
        "--count",
        "1",
        "--intrinsics",
        "300,300,x,1,2,3",
    ]));
    assert!(err.contains("cx"), "{err}");
    // Extra depth images in the folder would silently join the set: refused.
    let err = crate::run_err(&mut build(&["--count", "1"]));
    assert!(err.contains("room-00001.png"), "{err}");
}

/// A real 7-Scenes frame whose PNG header declares 20000×20000 pixels (the CRC fixed, so only
/// the size is wrong) among valid frames: refused from its header, at once, naming that file.
#[test]
fn a_background_declaring_an_absurd_size_is_refused_by_name_before_decoding() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let scenes = assets.join("depth-backgrounds/7scenes");
    let dir = tempfile::tempdir().unwrap();
    for f in [
        "camera-intrinsics.txt",
        "frame-000000.depth.png",
        "frame-000020.depth.png",
    ] {
        std::fs::copy(scenes.join(f), dir.path().join(f)).unwrap();
    }
    let mut png = std::fs::read(scenes.join("frame-000040.depth.png")).unwrap();
    // IHDR: length (8..12), type (12..16), width (16..20), height (20..24), ..., CRC (29..33).
    assert_eq!(&png[12..16], b"IHDR");
    png[16..20].copy_from_slice(&20000u32.to_be_bytes());
    png[20..24].copy_from_slice(&20000u32.to_be_bytes());
    let mut crc = flate2::Crc::new();
    crc.update(&png[12..29]);
    png[29..33].copy_from_slice(&crc.sum().to_be_bytes());
    std::fs::write(dir.path().join("frame-000040.depth.png"), &png).unwrap();
    let out = tempfile::tempdir().unwrap();
    let start = std::time::Instant::now();
    let err = crate::run_err(
        crate::dihgen()
            .args([
                "render",
                "--no-progress",
                "--count",
                "2",
                "--no-folds",
                "--backgrounds",
            ])
            .arg(dir.path())
            .arg("--out")
            .arg(out.path().join("d")),
    );
    dihgen_testkit::assert_mentions(&err, &["frame-000040.depth.png", "20000×20000", "8192"]);
    assert!(!err.contains("frame-000020"), "{err}");
    assert!(start.elapsed().as_secs() < 20, "took {:?}", start.elapsed());
}
