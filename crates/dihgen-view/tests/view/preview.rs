//! Contact sheets: size, depth colours under the mask, outline, keypoint markers.

use dihgen_format::manifest::Dataset;
use dihgen_view::preview::*;

fn load(path: &std::path::Path) -> image::RgbImage {
    image::open(path).unwrap().to_rgb8()
}

#[test]
fn sheet_shows_depth_outline_and_keypoints() {
    let dir = tempfile::tempdir().unwrap();
    dihgen_testkit::synthetic::write_dataset(dir.path(), "p", 3, 6, 4);
    let out = dir.path().join("sheet.png");
    preview(dir.path(), &out, 5, 3).unwrap();
    let sheet = load(&out);
    let (tw, th) = (512u32, 424u32);
    assert_eq!(
        sheet.dimensions(),
        (3 * (tw + GAP) + GAP, 2 * (th + GAP) + GAP)
    );
    let overlay = [LIMB_COLOR, VISIBLE_COLOR, OCCLUDED_COLOR];

    let ds = Dataset::open(dir.path()).unwrap();
    let (mut checked_visible, mut checked_occluded) = (0, 0);
    for (i, rec) in ds.samples().take(5).map(|r| r.unwrap()).enumerate() {
        let (ox, oy) = (
            GAP + (i as u32 % 3) * (tw + GAP),
            GAP + (i as u32 / 3) * (th + GAP),
        );
        let px = |x: u32, y: u32| sheet.get_pixel(ox + x, oy + y).0;
        let m = |x: i64, y: i64| {
            if x < 0 || y < 0 || x >= tw as i64 || y >= th as i64 {
                None
            } else {
                Some(rec.mask[(y as u32 * tw + x as u32) as usize])
            }
        };
        let (mut interior, mut outline, mut background) = (0, 0, 0);
        for y in 0..th as i64 {
            for x in 0..tw as i64 {
                let c = px(x as u32, y as u32);
                if overlay.contains(&c) {
                    continue;
                }
                let v = m(x, y).unwrap();
                let edge = [(1, 0), (-1, 0), (0, 1), (0, -1)]
                    .iter()
                    .any(|(dx, dy)| m(x + dx, y + dy) != Some(v));
                if v == 0 {
                    assert_eq!(c, [0, 0, 0], "tile {i}: background at ({x}, {y})");
                    background += 1;
                } else if edge {
                    assert_eq!(c, OUTLINE_COLOR, "tile {i}: mask boundary at ({x}, {y})");
                    outline += 1;
                } else {
                    assert!(
                        c != [0, 0, 0] && c != OUTLINE_COLOR,
                        "tile {i}: depth at ({x}, {y}) is {c:?}"
                    );
                    interior += 1;
                }
            }
        }
        assert!(
            interior > 1000 && outline > 100 && background > 100_000,
            "{interior} {outline} {background}"
        );

        // Keypoint markers, where no other marker is near enough to overlap.
        let kps: Vec<_> = rec
            .meta
            .people
            .iter()
            .flat_map(|p| p.keypoints.iter())
            .collect();
        for kp in kps.iter().filter(|k| k.visibility > 0) {
            let (x, y) = (kp.pixel[0].round() as i64, kp.pixel[1].round() as i64);
            let isolated = kps.iter().filter(|o| o.visibility > 0).all(|o| {
                std::ptr::eq(*o, *kp)
                    || (o.pixel[0].round() as i64 - x)
                        .abs()
                        .max((o.pixel[1].round() as i64 - y).abs())
                        > 7
            });
            if !isolated || x < 4 || y < 4 || x >= tw as i64 - 4 || y >= th as i64 - 4 {
                continue;
            }
            if kp.visibility == 2 {
                assert_eq!(
                    px(x as u32, y as u32),
                    VISIBLE_COLOR,
                    "tile {i} {}",
                    kp.name
                );
                checked_visible += 1;
            } else {
                for (dx, dy) in [(3, 0), (-3, 0), (0, 3), (0, -3)] {
                    assert_eq!(
                        px((x + dx) as u32, (y + dy) as u32),
                        OCCLUDED_COLOR,
                        "tile {i} {}",
                        kp.name
                    );
                }
                assert_ne!(px(x as u32, y as u32), OCCLUDED_COLOR, "ring is hollow");
                checked_occluded += 1;
            }
        }
    }
    assert!(
        checked_visible > 20 && checked_occluded > 0,
        "{checked_visible} {checked_occluded}"
    );
    // The unused sixth slot stays frame-coloured.
    let (ox, oy) = (GAP + 2 * (tw + GAP), GAP + th + GAP);
    assert_eq!(sheet.get_pixel(ox + 100, oy + 100).0, GAP_COLOR);
    // Keep a copy for looking at.
    if let Ok(dst) = std::env::var("DIHGEN_PREVIEW_OUT") {
        std::fs::copy(&out, dst).unwrap();
    }
}

#[test]
fn scaled_sheet_and_bad_options() {
    let dir = tempfile::tempdir().unwrap();
    dihgen_testkit::synthetic::write_dataset(dir.path(), "p", 4, 3, 3);
    let out = dir.path().join("small.png");
    let opts = PreviewOptions {
        count: 10,
        columns: 4,
        scale: 0.5,
    };
    let layout = preview_with(dir.path(), &out, &opts).unwrap();
    assert_eq!((layout.samples, layout.columns, layout.rows), (3, 3, 1));
    assert_eq!((layout.tile_width, layout.tile_height), (256, 212));
    let sheet = load(&out);
    assert_eq!(sheet.dimensions(), (3 * (256 + GAP) + GAP, 212 + 2 * GAP));
    assert_eq!(sheet.dimensions(), (layout.width, layout.height));
    let greens = sheet.pixels().filter(|p| p.0 == VISIBLE_COLOR).count();
    assert!(greens > 50, "{greens} visible keypoint pixels");

    for bad in [
        PreviewOptions {
            count: 0,
            columns: 2,
            scale: 1.0,
        },
        PreviewOptions {
            count: 2,
            columns: 0,
            scale: 1.0,
        },
        PreviewOptions {
            count: 2,
            columns: 2,
            scale: 0.0,
        },
    ] {
        assert!(preview_with(dir.path(), &out, &bad).is_err());
    }
    let empty = tempfile::tempdir().unwrap();
    let err = format!("{:#}", preview(empty.path(), &out, 4, 2).unwrap_err());
    assert!(err.contains("manifest.json"), "{err}");
}
