//! Association on synthetic maps painted from known skeletons: the people come back, grouped right.

use std::time::Instant;

use dihgen_eval::associate::{AssociationConfig, Associator, Maps, PAF_CHANNELS, PART_CHANNELS};
use dihgen_eval::predictions::PredictedPerson;
use dihgen_types::label::{KEYPOINTS, LIMBS};

/// Keypoints of a standing person in units of its height, x right of centre, y down from the top.
const TEMPLATE: [(f32, f32); 17] = [
    (0.0, 0.18),    // Neck
    (0.0, 0.09),    // Head
    (0.0, 0.0),     // HeadTop
    (0.07, 0.52),   // LeftHip
    (0.08, 0.75),   // LeftKnee
    (0.08, 0.97),   // LeftAnkle
    (0.12, 0.2),    // LeftShoulder
    (0.18, 0.36),   // LeftElbow
    (0.2, 0.5),     // LeftWrist
    (-0.07, 0.52),  // RightHip
    (-0.08, 0.75),  // RightKnee
    (-0.08, 0.97),  // RightAnkle
    (-0.12, 0.2),   // RightShoulder
    (-0.18, 0.36),  // RightElbow
    (-0.2, 0.5),    // RightWrist
    (0.04, 0.055),  // LeftEye
    (-0.04, 0.055), // RightEye
];

/// A person of `height` pixels whose head top is at (cx, top).
fn person(cx: f32, top: f32, height: f32) -> [[f32; 2]; 17] {
    TEMPLATE.map(|(x, y)| [cx + x * height, top + y * height])
}

/// Part maps (Gaussians, max over people) and affinity fields (unit limb vectors within one map
/// pixel of the limb, averaged where people overlap) at `stride` for an `iw × ih` input.
struct Painted {
    w: usize,
    h: usize,
    parts: Vec<f32>,
    pafs: Vec<f32>,
}

fn paint(people: &[[[f32; 2]; 17]], iw: usize, ih: usize, w: usize, h: usize) -> Painted {
    let (sx, sy) = (w as f32 / iw as f32, h as f32 / ih as f32);
    let to_map = |p: [f32; 2]| [(p[0] + 0.5) * sx - 0.5, (p[1] + 0.5) * sy - 0.5];
    let sigma = 1.0f32;
    let mut parts = vec![0.0f32; PART_CHANNELS * w * h];
    let mut pafs = vec![0.0f32; PAF_CHANNELS * w * h];
    for (k, ch) in parts.chunks_mut(w * h).enumerate() {
        for p in people {
            let [u, v] = to_map(p[k]);
            for y in 0..h {
                for x in 0..w {
                    let d2 = (x as f32 - u).powi(2) + (y as f32 - v).powi(2);
                    let g = (-d2 / (2.0 * sigma * sigma)).exp();
                    ch[y * w + x] = ch[y * w + x].max(g);
                }
            }
        }
    }
    for (l, &(a, b)) in LIMBS.iter().enumerate() {
        let mut count = vec![0u32; w * h];
        for p in people {
            let (pa, pb) = (to_map(p[a]), to_map(p[b]));
            let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
            let len = (dx * dx + dy * dy).sqrt();
            let (ux, uy) = (dx / len, dy / len);
            for y in 0..h {
                for x in 0..w {
                    let (rx, ry) = (x as f32 - pa[0], y as f32 - pa[1]);
                    let t = (rx * ux + ry * uy).clamp(0.0, len);
                    let (cx, cy) = (rx - t * ux, ry - t * uy);
                    if cx * cx + cy * cy <= 1.0 {
                        let i = y * w + x;
                        pafs[2 * l * w * h + i] += ux;
                        pafs[(2 * l + 1) * w * h + i] += uy;
                        count[i] += 1;
                    }
                }
            }
        }
        for (i, &c) in count.iter().enumerate() {
            if c > 1 {
                pafs[2 * l * w * h + i] /= c as f32;
                pafs[(2 * l + 1) * w * h + i] /= c as f32;
            }
        }
    }
    Painted { w, h, parts, pafs }
}

impl Painted {
    fn maps(&self) -> Maps<'_> {
        Maps {
            width: self.w,
            height: self.h,
            parts: &self.parts,
            pafs: &self.pafs,
        }
    }
}

/// Four people side by side in a 444×368 input, of heights 240 to 300 px.
fn four_apart() -> [[[f32; 2]; 17]; 4] {
    [
        person(60.0, 60.0, 260.0),
        person(170.0, 40.0, 300.0),
        person(280.0, 70.0, 240.0),
        person(385.0, 50.0, 280.0),
    ]
}

fn run(people: &[[[f32; 2]; 17]], iw: usize, ih: usize, stride: usize) -> Vec<PredictedPerson> {
    let m = paint(people, iw, ih, iw.div_ceil(stride), ih.div_ceil(stride));
    let maps = m.maps();
    Associator::new(AssociationConfig::default())
        .run(&maps, iw, ih)
        .unwrap()
}

/// Every truth person is found once, with all 17 parts within `tol` pixels, and nothing else.
fn assert_recovers(truth: &[[[f32; 2]; 17]], found: &[PredictedPerson], tol: f32) {
    assert_eq!(found.len(), truth.len(), "people found: {found:#?}");
    let mut used = vec![false; found.len()];
    for (t, gt) in truth.iter().enumerate() {
        let neck = gt[0];
        let (i, p) = found
            .iter()
            .enumerate()
            .filter(|(_, p)| p.keypoints[0].is_some())
            .min_by(|a, b| {
                let d = |p: &PredictedPerson| {
                    let k = p.keypoints[0].unwrap();
                    (k.x - neck[0]).hypot(k.y - neck[1])
                };
                d(a.1).total_cmp(&d(b.1))
            })
            .expect("a person with a neck");
        assert!(!used[i], "person {i} matched twice");
        used[i] = true;
        for (k, q) in gt.iter().enumerate() {
            let kp =
                p.keypoints[k].unwrap_or_else(|| panic!("person {t}: {} missing", KEYPOINTS[k]));
            let d = (kp.x - q[0]).hypot(kp.y - q[1]);
            assert!(
                d <= tol,
                "person {t}: {} at ({}, {}), truth {q:?}, {d} px off",
                KEYPOINTS[k],
                kp.x,
                kp.y
            );
        }
    }
}

#[test]
fn one_person() {
    let truth = [person(220.0, 40.0, 300.0)];
    assert_recovers(&truth, &run(&truth, 448, 368, 8), 2.0);
}

#[test]
fn two_people_with_crossing_arms() {
    let mut a = person(160.0, 50.0, 280.0);
    let mut b = person(290.0, 60.0, 270.0);
    // A's left arm reaches right and down across B's right arm, which reaches left and down.
    a[7] = [210.0, 140.0];
    a[8] = [280.0, 175.0];
    b[13] = [240.0, 130.0];
    b[14] = [170.0, 170.0];
    let found = run(&[a, b], 448, 368, 8);
    assert_recovers(&[a, b], &found, 2.0);
}

#[test]
fn two_people_whose_necks_share_one_peak_are_both_found() {
    // B's neck is 3 px from A's, so the two give one neck peak; B leans 70° to the side, so
    // nothing else of the two overlaps. Without joining fragments through the shared neck, one
    // person came out whole and the other's arms and legs were dropped.
    let a = person(200.0, 40.0, 280.0);
    let (nx, ny) = (a[0][0] + 3.0, a[0][1] + 1.0);
    let (sin, cos) = 70f32.to_radians().sin_cos();
    let upright = person(0.0, 0.0, 240.0);
    let b = upright.map(|[x, y]| {
        let (dx, dy) = (x - upright[0][0], y - upright[0][1]);
        [nx + dx * cos - dy * sin, ny + dx * sin + dy * cos]
    });
    let found = run(&[a, b], 448, 368, 8);
    assert_eq!(found.len(), 2, "people found: {found:#?}");
    // Both are whole, and every part of either truth is found. (Which limb at the shared neck
    // goes to whom, nothing in the maps says: the per-limb matching picks.)
    for p in &found {
        assert_eq!(p.keypoints.iter().flatten().count(), 17, "{p:#?}");
    }
    for (t, gt) in [a, b].iter().enumerate() {
        for (k, q) in gt.iter().enumerate() {
            let d = found
                .iter()
                .filter_map(|p| p.keypoints[k])
                .map(|kp| (kp.x - q[0]).hypot(kp.y - q[1]))
                .fold(f32::INFINITY, f32::min);
            assert!(d <= 4.0, "person {t}: {} {d} px off", KEYPOINTS[k]);
        }
    }
    // The two share the one neck candidate.
    assert_eq!(found[0].keypoints[0], found[1].keypoints[0]);
}

#[test]
fn four_people_side_by_side() {
    let truth = four_apart();
    assert_recovers(&truth, &run(&truth, 444, 368, 8), 2.5);
}

#[test]
fn side_by_side_at_different_scales() {
    let truth = [
        person(110.0, 20.0, 330.0),
        person(260.0, 150.0, 170.0),
        person(360.0, 200.0, 120.0),
    ];
    assert_recovers(&truth, &run(&truth, 448, 368, 4), 2.0);
}

#[test]
fn empty_maps_and_too_few_parts_give_nobody() {
    assert!(run(&[], 448, 368, 8).is_empty());
    // Only the neck and the head parts (5) are left.
    let m = paint(&[person(200.0, 50.0, 300.0)], 448, 368, 56, 46);
    let mut parts = m.parts.clone();
    for k in 3..17 {
        if k != 15 && k != 16 {
            parts[k * 56 * 46..(k + 1) * 56 * 46].fill(0.0);
        }
    }
    let maps = Maps {
        width: 56,
        height: 46,
        parts: &parts,
        pafs: &m.pafs,
    };
    let mut a = Associator::new(AssociationConfig::default());
    let found = a.run(&maps, 448, 368).unwrap();
    assert_eq!(found.len(), 1);
    assert_eq!(found[0].parts(), 5);
    a.config.min_parts = 6;
    assert!(a.run(&maps, 448, 368).unwrap().is_empty());
}

/// CPU time of this thread (Linux `schedstat`), so a loaded machine does not inflate timings.
fn thread_cpu_ns() -> Option<u64> {
    let s = std::fs::read_to_string("/proc/thread-self/schedstat").ok()?;
    s.split_whitespace().next()?.parse().ok()
}

/// Timing of the whole association (upsampling, peaks, limbs, assembly) on one core.
/// `cargo test --release --test associate -- --ignored --nocapture`
#[test]
#[ignore]
fn bench_four_people() {
    let m = paint(&four_apart(), 444, 368, 56, 46);
    let maps = m.maps();
    let a = Associator::new(AssociationConfig::default());
    let n = 1000;
    let (wall, cpu) = (Instant::now(), thread_cpu_ns());
    for _ in 0..n {
        assert_eq!(a.run(&maps, 444, 368).unwrap().len(), 4);
    }
    let wall_ms = wall.elapsed().as_secs_f64() * 1e3 / n as f64;
    let cpu_ms = thread_cpu_ns()
        .zip(cpu)
        .map(|(b, a)| (b - a) as f64 * 1e-6 / n as f64);
    let (wall_p, cpu_p) = (Instant::now(), thread_cpu_ns());
    for _ in 0..n {
        assert_eq!(a.peaks(&maps, 444, 368).unwrap()[0].len(), 4);
    }
    let peaks_wall = wall_p.elapsed().as_secs_f64() * 1e3 / n as f64;
    let peaks_cpu = thread_cpu_ns()
        .zip(cpu_p)
        .map(|(b, a)| (b - a) as f64 * 1e-6 / n as f64);
    println!(
        "association, 4 people, maps 56x46 -> 444x368, mean per frame: \
         {wall_ms:.3} ms wall, {cpu_ms:.3?} ms thread CPU; \
         of which upsampling + peaks {peaks_wall:.3} ms wall, {peaks_cpu:.3?} ms CPU"
    );
}

/// Association output scored by the evaluation protocol: the painted people score P = R = 1.
#[test]
fn associated_people_score_perfectly() {
    use dihgen_eval::metrics::{evaluate, EvalConfig};
    use dihgen_eval::predictions::Predictions;
    use dihgen_testkit::labels;
    let truth = &four_apart()[..3];
    let people = truth.iter().map(|t| labels::person(t, &[2; 17])).collect();
    let meta = labels::meta("s000000000", people);
    let mut preds = Predictions::default();
    preds
        .images
        .insert(meta.key.clone(), run(truth, 444, 368, 8));
    let json = preds.to_json().unwrap();
    let preds = Predictions::from_json(&json, "mem").unwrap();
    let r = evaluate([&meta], &preds, &EvalConfig::default()).unwrap();
    assert_eq!(r.complete.precision, Some(1.0));
    assert_eq!(r.complete.recall, Some(1.0));
    assert_eq!(r.upper.recall, Some(1.0));
}
