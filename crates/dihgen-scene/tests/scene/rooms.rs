//! Procedural room backgrounds: floors, determinism, stand areas, the embedded set and the CLI.

use glam::Vec3;

use dihgen_data::background::{fit_floor, BackgroundConfig, BackgroundSet, FloorFit};
use dihgen_scene::room::{
    build_set, generate, RoomOptions, LABEL_CLUTTER, LABEL_FLOOR, LABEL_FURNITURE,
};
use dihgen_types::camera::Intrinsics;

/// Frames of the committed default set (see backgrounds/README.md).
const DEFAULT_COUNT: u64 = 48;
const DEFAULT_SEED: u64 = 0;

fn opts() -> RoomOptions {
    RoomOptions::default()
}

#[test]
fn floor_pixels_lie_on_the_known_plane_before_and_after_quantisation() {
    let dir = tempfile::tempdir().unwrap();
    build_set(dir.path(), 6, 11, &opts()).unwrap();
    let set = BackgroundSet::open(dir.path(), &BackgroundConfig::default()).unwrap();
    let k = set.intrinsics;
    for i in 0..6u64 {
        let f = generate(11, i, &opts()).unwrap();
        let plane = f.meta.floor.plane();
        let bg = set.load(i as usize).unwrap();
        assert_eq!(bg.floor, Some(plane), "frame {i}: floor from the sidecar");
        let mut floor = 0;
        for (p, (&z, &l)) in f.depth.iter().zip(&f.labels).enumerate() {
            let (u, v) = ((p as u32 % k.width) as f32, (p as u32 / k.width) as f32);
            if l == LABEL_FLOOR {
                floor += 1;
                let e = plane.height(k.unproject(u, v, z)).abs();
                assert!(e < 1e-4, "frame {i} pixel ({u}, {v}): {e} m off the floor");
                // The written millimeters are the rounded depth, so within 1 mm of the plane.
                let zq = bg.depth[p];
                assert!((zq - z).abs() <= 0.00051, "frame {i}: {zq} vs {z}");
                let eq = plane.height(k.unproject(u, v, zq)).abs();
                assert!(
                    eq < 1e-3,
                    "frame {i} pixel ({u}, {v}): {eq} m off after rounding"
                );
            } else if z > 0.0 {
                // Everything else is on or above the floor.
                assert!(plane.height(k.unproject(u, v, z)) > -1e-3, "frame {i}");
            }
            assert_eq!(
                z == 0.0,
                l == 0,
                "frame {i}: labels mark exactly the valid pixels"
            );
            assert!(z <= opts().max_range_m, "frame {i}: {z} beyond the range");
        }
        assert!(floor > 2000, "frame {i}: only {floor} floor pixels");
    }
}

#[test]
fn ransac_floor_of_generated_frames_matches_the_known_one() {
    let k = opts().intrinsics;
    for i in 0..12u64 {
        let f = generate(21, i, &opts()).unwrap();
        let known = f.meta.floor.plane();
        let fit = fit_floor(&f.depth, &k, &FloorFit::default())
            .unwrap_or_else(|| panic!("frame {i}: RANSAC found no floor"));
        let angle = fit
            .normal
            .dot(known.normal)
            .clamp(-1.0, 1.0)
            .acos()
            .to_degrees();
        assert!(angle < 1.0, "frame {i}: normals {angle}° apart");
        assert!(
            (fit.offset - known.offset).abs() < 0.02,
            "frame {i}: fitted height {} vs known {}",
            fit.offset,
            known.offset
        );
    }
}

#[test]
fn frames_depend_only_on_seed_and_index() {
    let a = generate(5, 3, &opts()).unwrap();
    assert_eq!(a, generate(5, 3, &opts()).unwrap());
    assert_ne!(a.depth, generate(5, 4, &opts()).unwrap().depth);
    assert_ne!(a.depth, generate(6, 3, &opts()).unwrap().depth);
    let (d1, d2) = (tempfile::tempdir().unwrap(), tempfile::tempdir().unwrap());
    build_set(d1.path(), 4, 9, &opts()).unwrap();
    build_set(d2.path(), 2, 9, &opts()).unwrap();
    for name in ["room-00000.png", "room-00001.json", "camera-intrinsics.txt"] {
        assert_eq!(
            std::fs::read(d1.path().join(name)).unwrap(),
            std::fs::read(d2.path().join(name)).unwrap(),
            "{name}"
        );
    }
}

#[test]
fn every_frame_shows_floor_low_and_a_free_stand_area() {
    let o = opts();
    let k = o.intrinsics;
    let (w, h) = (k.width as usize, k.height as usize);
    for i in 0..24u64 {
        let f = generate(31, i, &o).unwrap();
        let m = &f.meta;
        let low = &f.labels[w * (2 * h / 3)..];
        let floor_low = low.iter().filter(|&&l| l == LABEL_FLOOR).count();
        assert!(
            floor_low as f32 > 0.1 * low.len() as f32,
            "frame {i}: {floor_low} floor pixels in the lower third"
        );
        // Pose within the configured ranges, and the sidecar's floor consistent with it.
        let c = m.camera;
        assert!((0.5..=1.8).contains(&c.height_m), "frame {i}: {c:?}");
        assert!((-25.0..=10.0).contains(&c.pitch_deg) && c.roll_deg.abs() <= 3.0);
        let (p, r) = (c.pitch_deg.to_radians(), c.roll_deg.to_radians());
        let want = Vec3::new(-r.sin() * p.cos(), -r.cos() * p.cos(), p.sin());
        assert!((Vec3::from_array(m.floor.normal) - want).length() < 1e-4);
        assert_eq!(m.floor.offset, c.height_m);
        let plane = m.floor.plane();
        // The primary stand area: in view, its centre visible as floor at the right depth.
        let s = m.stand[0];
        assert!(s.radius_m >= 0.5);
        let centre = Vec3::from_array(s.centre_camera);
        assert!(plane.height(centre).abs() < 1e-4);
        let [u, v] = k.project(centre);
        assert!(u >= 0.0 && u < k.width as f32 && v >= 0.4 * h as f32 && v < h as f32);
        let px = v.round() as usize * w + u.round() as usize;
        assert_eq!(f.labels[px], LABEL_FLOOR, "frame {i}: stand centre hidden");
        assert!((f.depth[px] - centre.z).abs() < 0.05, "frame {i}");
        // The floor frame of FloorPlane::world_to_camera puts the centre on y = 0.
        let back = plane
            .world_to_camera()
            .transform_point3(Vec3::from_array(s.centre_floor_frame));
        assert!((back - centre).length() < 1e-3, "frame {i}");
        // No furniture in the column above any stand area (up to 2 m).
        for s in &m.stand {
            let centre = Vec3::from_array(s.centre_camera);
            for (q, (&z, &l)) in f.depth.iter().zip(&f.labels).enumerate() {
                if l != LABEL_FURNITURE && l != LABEL_CLUTTER {
                    continue;
                }
                let pt = k.unproject((q % w) as f32, (q / w) as f32, z);
                let up = plane.height(pt);
                let horizontal = (pt - centre) - plane.normal * plane.normal.dot(pt - centre);
                assert!(
                    !(horizontal.length() < s.radius_m - 0.01 && up < 2.0),
                    "frame {i}: furniture at {pt} inside the stand area {s:?}"
                );
            }
        }
    }
}

#[test]
fn other_intrinsics_and_ranges_are_honoured() {
    let o = RoomOptions {
        intrinsics: Intrinsics::kinect_v1(),
        max_range_m: 4.0,
        ..RoomOptions::default()
    };
    let f = generate(2, 0, &o).unwrap();
    assert_eq!(f.depth.len(), 640 * 480);
    assert!(f.depth.iter().all(|&z| z <= 4.0));
    assert_eq!(f.meta.intrinsics, o.intrinsics);
}

#[test]
fn embedded_default_set_loads_with_floors_and_is_the_documented_build() {
    let set = BackgroundSet::embedded(&BackgroundConfig::default()).unwrap();
    assert!(set.is_embedded());
    assert_eq!(set.intrinsics, Intrinsics::kinect_v2());
    assert_eq!(set.frames.len() as u64, DEFAULT_COUNT);
    for i in 0..set.frames.len() {
        let b = set.load(i).unwrap();
        let meta = b.meta.as_ref().unwrap();
        assert_eq!((meta.seed, meta.index), (DEFAULT_SEED, i as u64));
        let floor = b.floor.unwrap();
        // The known floor is where the depth says: a good share of valid pixels lie on it.
        let k = set.intrinsics;
        let on = b
            .depth
            .iter()
            .enumerate()
            .filter(|(p, &z)| {
                let (u, v) = ((*p as u32 % k.width) as f32, (*p as u32 / k.width) as f32);
                z > 0.0 && floor.height(k.unproject(u, v, z)).abs() < 1e-3
            })
            .count();
        assert!(on > 5000, "embedded frame {i}: {on} floor pixels");
    }
    // The committed files are exactly what the documented command writes.
    let dir = tempfile::tempdir().unwrap();
    build_set(dir.path(), DEFAULT_COUNT, DEFAULT_SEED, &opts()).unwrap();
    let repo = dihgen_testkit::repo().join("backgrounds");
    let written = dihgen_testkit::dir::names(dir.path());
    let committed: Vec<String> = dihgen_testkit::dir::names(&repo)
        .into_iter()
        .filter(|n| n != "README.md")
        .collect();
    assert_eq!(written, committed);
    for n in &written {
        assert!(
            std::fs::read(dir.path().join(n)).unwrap() == std::fs::read(repo.join(n)).unwrap(),
            "backgrounds/{n} differs from a fresh `dihgen backgrounds build --count {DEFAULT_COUNT} --seed {DEFAULT_SEED}`"
        );
    }
}

#[test]
fn real_frames_without_sidecars_get_a_fitted_floor() {
    let Some(frames) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let set = BackgroundSet::open(&frames, &BackgroundConfig::default()).unwrap();
    let b = set.load(0).unwrap();
    assert!(b.meta.is_none());
    let want = fit_floor(&b.depth, &set.intrinsics, &FloorFit::default());
    assert!(want.is_some());
    assert_eq!(b.floor, want);
    // load_depth: the same pixels, no floor.
    let d = set.load_depth(0).unwrap();
    assert_eq!((d.depth, d.floor, d.meta), (b.depth, None, None));
}

#[test]
fn a_broken_sidecar_is_named_in_the_error() {
    let dir = tempfile::tempdir().unwrap();
    build_set(dir.path(), 1, 1, &opts()).unwrap();
    std::fs::write(dir.path().join("room-00000.json"), "{\"generator\": 3}").unwrap();
    let set = BackgroundSet::open(dir.path(), &BackgroundConfig::default()).unwrap();
    let e = format!("{:#}", set.load(0).unwrap_err());
    assert!(e.contains("room-00000.json"), "{e}");
}
