//! The precision/recall protocol on hand-made cases, on a rendered dataset, and its file errors.

use std::time::Instant;

use dihgen_eval::metrics::{eval_predictions, evaluate, EvalConfig, Report};
use dihgen_eval::predictions::{PredictedKeypoint, PredictedPerson, Predictions};
use dihgen_testkit::assert_mentions;
use dihgen_testkit::labels::{meta, person as gt_person};
use dihgen_types::sample::SampleMeta;

/// A body 100 px tall (HeadTop y = top, ankles y = top + 100) centred at x.
fn body(x: f32, top: f32) -> [[f32; 2]; 17] {
    let mut p = [[0.0; 2]; 17];
    for (k, q) in p.iter_mut().enumerate() {
        let y = match k {
            2 => 0.0,
            5 | 11 => 100.0,
            _ => 5.0 + 5.0 * k as f32,
        };
        *q = [x + 3.0 * k as f32 - 24.0, top + y];
    }
    p
}

fn predicted(pixels: &[[f32; 2]; 17], score: f32) -> PredictedPerson {
    PredictedPerson {
        keypoints: pixels.map(|[x, y]| Some(PredictedKeypoint::new(x, y, score))),
        score,
    }
}

fn preds(items: Vec<(&str, Vec<PredictedPerson>)>) -> Predictions {
    Predictions {
        images: items.into_iter().map(|(k, v)| (k.to_string(), v)).collect(),
    }
}

const ALL: [u8; 17] = [2; 17];

fn pr(r: &Report) -> (f64, f64, f64, f64) {
    (
        r.complete.precision.unwrap(),
        r.complete.recall.unwrap(),
        r.upper.precision.unwrap(),
        r.upper.recall.unwrap(),
    )
}

#[test]
fn perfect_prediction_scores_one() {
    let (a, b) = (body(100.0, 50.0), body(300.0, 80.0));
    let data = [
        meta("s0", vec![gt_person(&a, &ALL), gt_person(&b, &ALL)]),
        meta("s1", vec![gt_person(&b, &ALL)]),
        meta("s2", vec![]),
    ];
    let p = preds(vec![
        ("s0", vec![predicted(&b, 0.9), predicted(&a, 0.8)]),
        ("s1", vec![predicted(&b, 0.7)]),
        ("s2", vec![]),
    ]);
    let r = evaluate(&data, &p, &EvalConfig::default()).unwrap();
    assert_eq!(pr(&r), (1.0, 1.0, 1.0, 1.0));
    assert_eq!(r.images, 3);
    assert!(r
        .per_landmark
        .iter()
        .all(|l| l.precision == Some(1.0) && l.recall == Some(1.0) && l.ground_truth == 3));
    // The curve: every keypoint survives τ ≤ 0.7; above 0.9 nothing is left.
    let at = |tau: f32| {
        r.pr_curve
            .iter()
            .find(|c| (c.tau - tau).abs() < 1e-6)
            .unwrap()
    };
    assert_eq!(at(0.7).complete.recall, Some(1.0));
    assert_eq!(at(0.95).complete.recall, Some(0.0));
    assert_eq!(at(0.95).complete.precision, Some(1.0));
    let r75 = at(0.75).complete.recall.unwrap();
    assert!((r75 - 0.5).abs() < 1e-12, "s0 fully, s1 not: {r75}");
}

#[test]
fn a_missing_person_lowers_recall_only() {
    let (a, b) = (body(100.0, 50.0), body(300.0, 80.0));
    let data = [meta("s0", vec![gt_person(&a, &ALL), gt_person(&b, &ALL)])];
    let p = preds(vec![("s0", vec![predicted(&a, 1.0)])]);
    let r = evaluate(&data, &p, &EvalConfig::default()).unwrap();
    assert_eq!(pr(&r), (1.0, 0.5, 1.0, 0.5));
    // Nobody predicted at all: recall 0, precision untouched.
    let p = preds(vec![("s0", vec![])]);
    let r = evaluate(&data, &p, &EvalConfig::default()).unwrap();
    assert_eq!(pr(&r), (1.0, 0.0, 1.0, 0.0));
}

#[test]
fn a_spurious_person_lowers_precision_only() {
    let a = body(100.0, 50.0);
    let data = [meta("s0", vec![gt_person(&a, &ALL)]), meta("s1", vec![])];
    let p = preds(vec![
        (
            "s0",
            vec![predicted(&a, 1.0), predicted(&body(350.0, 60.0), 0.5)],
        ),
        ("s1", vec![]),
    ]);
    let r = evaluate(&data, &p, &EvalConfig::default()).unwrap();
    assert_eq!(pr(&r), (0.5, 1.0, 0.5, 1.0));
    // In an image without people, a spurious person has precision 0 and recall 1.
    let p = preds(vec![
        ("s0", vec![predicted(&a, 1.0)]),
        ("s1", vec![predicted(&a, 1.0)]),
    ]);
    let r = evaluate(&data, &p, &EvalConfig::default()).unwrap();
    assert_eq!(pr(&r), (0.5, 1.0, 0.5, 1.0));
}

#[test]
fn kappa_h_threshold_is_inclusive() {
    let a = body(100.0, 50.0);
    let data = [meta("s0", vec![gt_person(&a, &ALL)])];
    assert_eq!(data[0].people[0].bbox_keypoints[3], 100.0);
    let shifted = |dx: f32| {
        preds(vec![(
            "s0",
            vec![predicted(&a.map(|[x, y]| [x + dx, y]), 1.0)],
        )])
    };
    let one = |k: f32| EvalConfig {
        kappas: vec![k],
        taus: vec![],
    };
    // d = 10 px = 0.10 · h: a match at κ = 0.10, none at 0.09 or for 10.01 px.
    let r = evaluate(&data, &shifted(10.0), &one(0.10)).unwrap();
    assert_eq!(pr(&r), (1.0, 1.0, 1.0, 1.0));
    let r = evaluate(&data, &shifted(10.0), &one(0.09)).unwrap();
    assert_eq!(pr(&r), (0.0, 0.0, 0.0, 0.0));
    let r = evaluate(&data, &shifted(10.01), &one(0.10)).unwrap();
    assert_eq!(pr(&r), (0.0, 0.0, 0.0, 0.0));
    // Over the default κ = 0.05..0.15, 6 of the 11 thresholds accept 10 px.
    let r = evaluate(&data, &shifted(10.0), &EvalConfig::default()).unwrap();
    let (p, rc, _, _) = pr(&r);
    assert!(
        (p - 6.0 / 11.0).abs() < 1e-12 && (rc - 6.0 / 11.0).abs() < 1e-12,
        "{p} {rc}"
    );
    assert_eq!(r.per_kappa[4].complete.recall, Some(0.0));
    assert_eq!(r.per_kappa[5].complete.recall, Some(1.0));
}

#[test]
fn matching_is_one_to_one_and_closest_first() {
    // Two people whose Neck points are 4 px apart, one Neck prediction 1 px from the second.
    let a = body(100.0, 50.0);
    let mut b = body(300.0, 50.0);
    b[0] = [a[0][0] + 4.0, a[0][1]];
    let data = [meta("s0", vec![gt_person(&a, &ALL), gt_person(&b, &ALL)])];
    let mut only_neck = predicted(&a, 1.0);
    only_neck.keypoints = [None; 17];
    only_neck.keypoints[0] = Some(PredictedKeypoint::new(b[0][0] - 1.0, b[0][1], 1.0));
    let r = evaluate(
        &data,
        &preds(vec![("s0", vec![only_neck])]),
        &EvalConfig::default(),
    )
    .unwrap();
    let neck = &r.per_landmark[0];
    assert_eq!((neck.precision, neck.recall), (Some(1.0), Some(0.5)));
    // Types without predictions: recall 0, precision 1 (no false positives).
    assert_eq!(
        (r.per_landmark[3].precision, r.per_landmark[3].recall),
        (Some(1.0), Some(0.0))
    );
}

#[test]
fn occluded_ground_truth_counts_and_outside_does_not() {
    let a = body(100.0, 50.0);
    let mut vis = ALL;
    vis[8] = 1; // LeftWrist occluded
    vis[14] = 0; // RightWrist outside the image
    let data = [meta("s0", vec![gt_person(&a, &vis)])];
    let mut p = predicted(&a, 1.0);
    p.keypoints[8] = None;
    p.keypoints[14] = None;
    let r = evaluate(&data, &preds(vec![("s0", vec![p])]), &EvalConfig::default()).unwrap();
    assert_eq!(r.per_landmark[8].recall, Some(0.0));
    assert_eq!(r.per_landmark[8].ground_truth, 1);
    assert_eq!(
        r.per_landmark[14].recall, None,
        "skipped: neither GT nor prediction"
    );
    assert_eq!(r.per_landmark[14].ground_truth, 0);
    let (p, rc, up, ur) = pr(&r);
    assert_eq!((p, up), (1.0, 1.0));
    assert!((rc - 15.0 / 16.0).abs() < 1e-12, "{rc}");
    assert!((ur - 9.0 / 10.0).abs() < 1e-12, "{ur}");
}

/// Predictions equal to the ground truth of a dataset (in-image keypoints only), jittered.
fn gt_predictions(metas: &[SampleMeta], jitter: f32) -> Predictions {
    let mut rng = dihgen_types::rng::Rng::new(3);
    let mut out = Predictions::default();
    for m in metas {
        let people = m
            .people
            .iter()
            .map(|p| {
                let mut kp = [None; 17];
                for (k, q) in p.keypoints.iter().enumerate() {
                    if q.visibility > 0 {
                        let a = rng.uniform(0.0, std::f64::consts::TAU) as f32;
                        kp[k] = Some(PredictedKeypoint::new(
                            q.pixel[0] + jitter * a.cos(),
                            q.pixel[1] + jitter * a.sin(),
                            1.0,
                        ));
                    }
                }
                PredictedPerson {
                    keypoints: kp,
                    score: 1.0,
                }
            })
            .collect();
        out.images.insert(m.key.clone(), people);
    }
    out
}

#[test]
fn rendered_dataset_end_to_end_and_file_errors() {
    use dihgen_synth::config::RenderConfig;
    use dihgen_synth::run::{run, Generator, RunOptions};
    let tmp = tempfile::tempdir().unwrap();
    let data = tmp.path().join("data");
    let generator = Generator::new(RenderConfig {
        count: 4,
        seed: 5,
        shard_size: 4,
        ..RenderConfig::default()
    })
    .unwrap();
    run(&generator, &RunOptions::whole(&data)).unwrap();
    let metas: Vec<SampleMeta> = dihgen_format::manifest::Dataset::open(&data)
        .unwrap()
        .samples()
        .map(|r| r.unwrap().meta)
        .collect();
    assert_eq!(metas.len(), 4);

    let exact = tmp.path().join("exact.json");
    gt_predictions(&metas, 0.0).write(&exact).unwrap();
    let out = tmp.path().join("report");
    let r = eval_predictions(&data, &exact, &out).unwrap();
    assert_eq!(pr(&r), (1.0, 1.0, 1.0, 1.0));
    for f in [
        "report.json",
        "report.md",
        "per_landmark.csv",
        "per_kappa.csv",
        "pr_curve.csv",
        "pr_curve.png",
        "per_landmark.png",
        "pr_curve.svg",
        "per_landmark.svg",
    ] {
        assert!(out.join(f).is_file(), "{f}");
    }
    let back: Report =
        serde_json::from_slice(&std::fs::read(out.join("report.json")).unwrap()).unwrap();
    assert_eq!(back, r);
    let png = image::open(out.join("pr_curve.png")).unwrap();
    assert_eq!((png.width(), png.height()), (480, 480));
    // The SVG curve: one dot per τ and series where a value exists, a legend, a label per
    // landmark in the bar chart.
    let svg = std::fs::read_to_string(out.join("pr_curve.svg")).unwrap();
    let dots = r
        .pr_curve
        .iter()
        .map(|p| {
            [p.complete, p.upper]
                .iter()
                .filter(|q| q.precision.is_some() && q.recall.is_some())
                .count()
        })
        .sum::<usize>();
    assert!(dots > 0);
    assert_eq!(svg.matches("<circle").count(), dots);
    assert!(svg.contains(">complete body</text>") && svg.ends_with("</svg>\n"));
    let bars = std::fs::read_to_string(out.join("per_landmark.svg")).unwrap();
    for name in dihgen_types::label::KEYPOINTS {
        assert!(bars.contains(&format!(">{name}</text>")), "{name}");
    }
    assert_eq!(
        std::fs::read_to_string(out.join("per_landmark.csv"))
            .unwrap()
            .lines()
            .count(),
        18
    );

    // Jitter of a few pixels fails the small thresholds on the far, small people.
    let jittered = tmp.path().join("jittered.json");
    gt_predictions(&metas, 6.0).write(&jittered).unwrap();
    let rj = eval_predictions(&data, &jittered, &tmp.path().join("rj")).unwrap();
    let (p, rc, _, _) = pr(&rj);
    assert!(p < 1.0 && rc < 1.0 && p > 0.0, "{p} {rc}");

    // Errors name the file and the place.
    let write = |name: &str, text: &str| {
        let path = tmp.path().join(name);
        std::fs::write(&path, text).unwrap();
        path
    };
    let err = |path: &std::path::Path| {
        format!(
            "{:#}",
            eval_predictions(&data, path, &tmp.path().join("x")).unwrap_err()
        )
    };
    let bad = write("bad.json", "{\"schema\": 1,\n \"images\": {\"s0\": [}\n");
    let e = err(&bad);
    assert_mentions(&e, &["bad.json", "line 2"]);

    let mut p = gt_predictions(&metas, 0.0);
    p.images.insert("nosuchkey".into(), vec![]);
    let unknown = tmp.path().join("unknown.json");
    p.write(&unknown).unwrap();
    let e = err(&unknown);
    assert_mentions(&e, &["unknown.json", "nosuchkey"]);

    let mut p = gt_predictions(&metas, 0.0);
    let first = p.images.keys().next().unwrap().clone();
    p.images.remove(&first);
    let missing = tmp.path().join("missing.json");
    p.write(&missing).unwrap();
    let e = err(&missing);
    assert_mentions(&e, &["missing.json", &first]);

    let key = &metas[0].key;
    let short = write(
        "short.json",
        &format!("{{\"schema\": 1, \"images\": {{\"{key}\": [{{\"keypoints\": [[1, 2, 0.5], null]}}]}}}}"),
    );
    let e = err(&short);
    assert_mentions(
        &e,
        &[
            "short.json",
            &format!("images.{key}[0].keypoints has 2 entries"),
        ],
    );
    let mut kps = vec!["null".to_string(); 17];
    kps[4] = "[1, 2]".into();
    let two = write(
        "two.json",
        &format!(
            "{{\"schema\": 1, \"images\": {{\"{key}\": [{{\"keypoints\": [{}]}}]}}}}",
            kps.join(",")
        ),
    );
    let e = err(&two);
    assert_mentions(&e, &["two.json", "keypoints[4] (LeftKnee) has 2 numbers"]);
}

/// `cargo test --release --test metrics -- --ignored --nocapture`
#[test]
#[ignore]
fn bench_ten_thousand_images() {
    let mut rng = dihgen_types::rng::Rng::new(9);
    let mut metas = Vec::new();
    for i in 0..10_000 {
        let people = (0..4)
            .map(|k| gt_person(&body(60.0 + 120.0 * k as f32, 50.0 + (i % 7) as f32), &ALL))
            .collect();
        metas.push(meta(&format!("s{i:09}"), people));
    }
    let p = {
        let mut out = Predictions::default();
        for m in &metas {
            let people = m
                .people
                .iter()
                .map(|p| {
                    let px: [[f32; 2]; 17] = std::array::from_fn(|k| {
                        let q = p.keypoints[k].pixel;
                        [
                            q[0] + rng.uniform(-8.0, 8.0) as f32,
                            q[1] + rng.uniform(-8.0, 8.0) as f32,
                        ]
                    });
                    predicted(&px, rng.uniform(0.0, 1.0) as f32)
                })
                .collect();
            out.images.insert(m.key.clone(), people);
        }
        out
    };
    let t = Instant::now();
    let r = evaluate(&metas, &p, &EvalConfig::default()).unwrap();
    println!(
        "evaluate: 10,000 images x 4 people, 11 kappas, {} taus, {} threads: {:.3} s (AP {:.3}, AR {:.3})",
        r.config.taus.len(),
        rayon::current_num_threads(),
        t.elapsed().as_secs_f64(),
        r.complete.precision.unwrap(),
        r.complete.recall.unwrap()
    );
}
