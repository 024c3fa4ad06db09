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
