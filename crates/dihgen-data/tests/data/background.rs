//! Background folders on the real 7-Scenes Kinect v1 frames.

use dihgen_data::background::{fit_floor, BackgroundConfig, BackgroundSet, FloorFit, FoldPolicy};
use dihgen_types::camera::Intrinsics;
use dihgen_types::fold::Fold;

#[test]
fn seven_scenes_folder_loads_with_intrinsics_folds_and_invalid_pixels() {
    let Some(dir) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let set = BackgroundSet::open(&dir, &BackgroundConfig::default()).unwrap();
    assert_eq!(set.intrinsics, Intrinsics::kinect_v1());
    assert_eq!(set.frames.len(), 50);
    for policy in [FoldPolicy::Sorted, FoldPolicy::Hash] {
        let cfg = BackgroundConfig {
            fold_policy: policy,
            ..Default::default()
        };
        let set = BackgroundSet::open(&dir, &cfg).unwrap();
        let (tr, va, te) = (
            set.fold(Fold::Train),
            set.fold(Fold::Val),
            set.fold(Fold::Test),
        );
        assert_eq!(tr.len() + va.len() + te.len(), 50, "{policy:?}");
        let mut all: Vec<_> = tr.iter().chain(&va).chain(&te).collect();
        all.sort();
        all.dedup();
        assert_eq!(all.len(), 50, "{policy:?}: folds overlap");
        assert!(tr.len() >= 35 && !te.is_empty(), "{policy:?}");
        // Reopening gives the same assignment.
        let again = BackgroundSet::open(&dir, &cfg).unwrap();
        assert_eq!(again.frames, set.frames);
    }
    // The first frame that has pixels marked 65535.
    let (idx, raw) = (0..set.frames.len())
        .map(|i| {
            (
                i,
                dihgen_format::codec::decode_depth_png(&std::fs::read(&set.frames[i].0).unwrap())
                    .unwrap(),
            )
        })
        .find(|(_, r)| r.data.contains(&65535))
        .expect("some 7-Scenes frame has 65535 = invalid pixels");
    let b = set.load(idx).unwrap();
    assert_eq!(b.depth.len(), 640 * 480);
    for (d, r) in b.depth.iter().zip(&raw.data) {
        if *r == 0 || *r == 65535 {
            assert_eq!(*d, 0.0);
        } else {
            assert!((*d - *r as f32 * 1e-3).abs() < 1e-6);
        }
    }
    // Without the invalid value 65535 those pixels read as 65.535 m.
    let cfg = BackgroundConfig {
        invalid_mm: vec![0],
        ..Default::default()
    };
    let b2 = BackgroundSet::open(&dir, &cfg).unwrap().load(idx).unwrap();
    assert!(b2.depth.iter().any(|d| (*d - 65.535).abs() < 1e-4));
    assert!(set.load(99).is_err());
}

#[test]
fn missing_intrinsics_is_a_clear_error() {
    let Some(frames) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let src = frames.join("frame-000000.depth.png");
    let dir = tempfile::tempdir().unwrap();
    std::fs::copy(&src, dir.path().join("a.png")).unwrap();
    let e = BackgroundSet::open(dir.path(), &BackgroundConfig::default()).unwrap_err();
    assert!(format!("{e:#}").contains("camera-intrinsics.txt"), "{e:#}");
    let cfg = BackgroundConfig {
        intrinsics: Some(Intrinsics::kinect_v1()),
        ..Default::default()
    };
    assert_eq!(
        BackgroundSet::open(dir.path(), &cfg).unwrap().frames.len(),
        1
    );
}

#[test]
fn real_frames_have_a_floor_with_many_inliers() {
    let Some(frames) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let set = BackgroundSet::open(&frames, &BackgroundConfig::default()).unwrap();
    let mut found = 0;
    let mut heights = Vec::new();
    for i in (0..set.frames.len()).step_by(5) {
        let b = set.load(i).unwrap();
        if let Some(p) = fit_floor(&b.depth, &set.intrinsics, &FloorFit::default()) {
            eprintln!(
                "{}: height {:.3} m, normal {:?}, inliers {} ({:.1}%)",
                b.name,
                p.offset,
                p.normal,
                p.inliers,
                p.inlier_fraction * 100.0
            );
            if p.inliers >= 500 {
                found += 1;
                heights.push(p.offset);
            }
        }
    }
    assert!(
        found >= 5,
        "a floor with ≥ 500 inliers in only {found} of 10 frames"
    );
    // One handheld sequence: the camera height stays within a plausible human range.
    assert!(
        heights.iter().all(|h| (0.3..2.5).contains(h)),
        "{heights:?}"
    );
}
