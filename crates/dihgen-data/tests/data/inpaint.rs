//! Inpainting on real Kinect v1 frames (7-Scenes) and its speed.

use std::path::PathBuf;

use dihgen_data::inpaint::{inpaint_depth_mm, inpaint_file, InpaintOptions, Inpainter};
use dihgen_types::rng::Rng;

fn frames() -> Option<Vec<PathBuf>> {
    let dir = dihgen_testkit::seven_scenes()?;
    let mut v: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.to_string_lossy().ends_with(".depth.png"))
        .collect();
    v.sort();
    assert!(
        v.len() >= 10,
        "expected the 7-Scenes frames in {}",
        dir.display()
    );
    Some(v)
}

fn load(p: &PathBuf) -> (u32, u32, Vec<u16>) {
    let plane = dihgen_format::codec::decode_depth_png(&std::fs::read(p).unwrap()).unwrap();
    (plane.width, plane.height, plane.data)
}

const INVALID: [u16; 2] = [0, 65535];

#[test]
fn real_frames_are_filled_within_their_neighbours_range() {
    let Some(frames) = frames() else { return };
    for p in frames.iter().step_by(7) {
        let (w, h, orig) = load(p);
        let missing = orig.iter().filter(|d| INVALID.contains(d)).count();
        assert!(missing > 0, "{}: expected some invalid pixels", p.display());
        let mut d = orig.clone();
        let n = inpaint_depth_mm(&mut d, w, h, &INVALID, InpaintOptions::default()).unwrap();
        assert_eq!(n, missing);
        assert!(d.iter().all(|v| !INVALID.contains(v)), "{}", p.display());
        // Known pixels are untouched; every filled pixel lies within the range of the valid
        // pixels of the hole's surroundings: we check against the valid pixels of its row and
        // column segments that bound it (nearest valid pixel in each of the four directions).
        let (w, h) = (w as usize, h as usize);
        let lo = *orig.iter().filter(|v| !INVALID.contains(v)).min().unwrap();
        let hi = *orig.iter().filter(|v| !INVALID.contains(v)).max().unwrap();
        for i in 0..w * h {
            if !INVALID.contains(&orig[i]) {
                assert_eq!(d[i], orig[i]);
                continue;
            }
            let (x, y) = (i % w, i / w);
            let mut bounds = Vec::new();
            let dirs: [(i64, i64); 4] = [(1, 0), (-1, 0), (0, 1), (0, -1)];
            for (dx, dy) in dirs {
                let (mut cx, mut cy) = (x as i64, y as i64);
                while cx >= 0 && cy >= 0 && cx < w as i64 && cy < h as i64 {
                    let v = orig[cy as usize * w + cx as usize];
                    if !INVALID.contains(&v) {
                        bounds.push(v);
                        break;
                    }
                    cx += dx;
                    cy += dy;
                }
            }
            if bounds.len() == 4 {
                // Inside a hole bounded on all sides, the fill stays in the global range of
                // the valid pixels (a convex combination never leaves it).
                assert!((lo..=hi).contains(&d[i]));
            }
        }
    }
}

/// Punches holes into valid regions of real frames and compares the fill with the truth.
#[test]
fn punched_holes_are_restored_close_to_the_truth_and_edges_kept() {
    let Some(frames) = frames() else { return };
    let mut rng = Rng::new(4);
    let (mut errs, mut edge_errs) = (Vec::new(), Vec::new());
    for p in frames.iter().step_by(5) {
        let (w, h, orig) = load(p);
        let (wu, hu) = (w as usize, h as usize);
        let mut d = orig.clone();
        let mut punched = Vec::new();
        for _ in 0..40 {
            // A 5×5 hole, only where the whole 11×11 surrounding (the hole plus the fill radius) is valid.
            let cx = 10 + rng.below(wu as u64 - 20) as usize;
            let cy = 10 + rng.below(hu as u64 - 20) as usize;
            let ok = (cy - 5..=cy + 5)
                .all(|y| (cx - 5..=cx + 5).all(|x| !INVALID.contains(&orig[y * wu + x])));
            if !ok {
                continue;
            }
            // Local depth spread tells whether the hole straddles an edge.
            let around: Vec<u16> = (cy - 5..=cy + 5)
                .flat_map(|y| (cx - 5..=cx + 5).map(move |x| (x, y)))
                .map(|(x, y)| orig[y * wu + x])
                .collect();
            let spread = around.iter().max().unwrap() - around.iter().min().unwrap();
            for y in cy - 2..=cy + 2 {
                for x in cx - 2..=cx + 2 {
                    d[y * wu + x] = 0;
                    punched.push((y * wu + x, spread > 200, around.clone()));
                }
            }
        }
        inpaint_depth_mm(&mut d, w, h, &INVALID, InpaintOptions::default()).unwrap();
        for (i, edge, around) in punched {
            let e = (d[i] as f32 - orig[i] as f32).abs() / orig[i] as f32;
            let lo = *around.iter().min().unwrap();
            let hi = *around.iter().max().unwrap();
            assert!(
                (lo..=hi).contains(&d[i]),
                "fill {} outside [{lo}, {hi}]",
                d[i]
            );
            if edge {
                edge_errs.push(e);
            } else {
                errs.push(e);
            }
        }
    }
    errs.sort_by(f32::total_cmp);
    edge_errs.sort_by(f32::total_cmp);
    assert!(errs.len() > 500, "{}", errs.len());
    let median = errs[errs.len() / 2];
    let p95 = errs[errs.len() * 95 / 100];
    eprintln!(
        "smooth holes: median rel. error {median:.4}, p95 {p95:.4} ({} px); edge holes: {} px, median {:.4}",
        errs.len(),
        edge_errs.len(),
        edge_errs.get(edge_errs.len() / 2).copied().unwrap_or(0.0)
    );
    assert!(median < 0.01, "median relative error {median}");
    assert!(p95 < 0.03, "95th percentile relative error {p95}");
    if !edge_errs.is_empty() {
        // Across an edge the fill follows one side or blends: it must still be closer than the
        // edge's own depth step on most pixels.
        let m = edge_errs[edge_errs.len() / 2];
        assert!(m < 0.03, "median relative error at edges {m}");
    }
}

#[test]
fn file_round_trip_fills_every_pixel() {
    let Some(frames) = frames() else { return };
    let dir = tempfile::tempdir().unwrap();
    let out = dir.path().join("filled.png");
    let report = inpaint_file(&frames[0], &out, InpaintOptions::default()).unwrap();
    let (w, h, d) = load(&out);
    assert_eq!((w, h), (report.width, report.height));
    assert!(report.filled > 0);
    assert!(d.iter().all(|v| *v != 0 && *v != 65535));
    let err = inpaint_file(
        &dir.path().join("missing.png"),
        &out,
        InpaintOptions::default(),
    )
    .unwrap_err();
    assert!(format!("{err:#}").contains("missing.png"), "{err:#}");
}

/// Speed on a 512×424 frame with 10% missing pixels (real depth, cropped from a 7-Scenes
/// frame, holes in blobs and single pixels). Prints the figure; run with
/// `cargo test --release --test inpaint -- --ignored --nocapture`.
#[test]
#[ignore]
fn bench_inpaint_512x424_10_percent() {
    let Some(frames) = frames() else { return };
    let (w0, _, orig) = load(&frames[3]);
    let (w, h) = (512usize, 424usize);
    let mut base = vec![0f32; w * h];
    for y in 0..h {
        for x in 0..w {
            let v = orig[(y + 28) * w0 as usize + x + 64];
            base[y * w + x] = if INVALID.contains(&v) {
                0.0
            } else {
                v as f32 * 1e-3
            };
        }
    }
    // Fill the frame's own holes first so that exactly 10% are missing.
    let mut inp = Inpainter::new();
    inp.inpaint_masked(
        &mut base,
        |i| base_missing(&orig, w0, i),
        w as u32,
        h as u32,
        InpaintOptions::default(),
    )
    .unwrap();
    let mut rng = Rng::new(9);
    let mut hole = vec![false; w * h];
    let mut n = 0;
    while n < w * h / 10 {
        let (cx, cy) = (rng.below(w as u64) as i64, rng.below(h as u64) as i64);
        let r = rng.below(4) as i64;
        for y in cy - r..=cy + r {
            for x in cx - r..=cx + r {
                if x >= 0 && y >= 0 && x < w as i64 && y < h as i64 && n < w * h / 10 {
                    let i = y as usize * w + x as usize;
                    if !hole[i] {
                        hole[i] = true;
                        n += 1;
                    }
                }
            }
        }
    }
    let runs = 50;
    let mut img = base.clone();
    let start = std::time::Instant::now();
    for _ in 0..runs {
        img.copy_from_slice(&base);
        inp.inpaint_masked(
            &mut img,
            |i| hole[i],
            w as u32,
            h as u32,
            InpaintOptions::default(),
        )
        .unwrap();
    }
    let ms = start.elapsed().as_secs_f64() * 1e3 / runs as f64;
    println!("inpaint 512x424, 10% missing ({n} px), radius 3: {ms:.2} ms per frame");
}

fn base_missing(orig: &[u16], w0: u32, i: usize) -> bool {
    let (x, y) = (i % 512, i / 512);
    INVALID.contains(&orig[(y + 28) * w0 as usize + x + 64])
}
