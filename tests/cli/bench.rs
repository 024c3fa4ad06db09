//! `dihgen bench composite` and `dihgen bench inpaint` on the real 7-Scenes backgrounds: they
//! run, print their figures, and their output checksums are reproducible.

fn run(args: &[&str]) -> String {
    crate::stdout_of(crate::dihgen().args(args))
}

fn line<'a>(text: &'a str, start: &str) -> &'a str {
    text.lines()
        .find(|l| l.trim_start().starts_with(start))
        .unwrap_or_else(|| panic!("no line starting with {start:?} in:\n{text}"))
}

/// The stage figures of a `bench composite` table line: CPU best and median, wall best and
/// median, positive and ordered.
fn figures(text: &str, stage: &str) -> [f64; 4] {
    let l = line(text, stage);
    let v: Vec<f64> = l
        .split_whitespace()
        .skip(1)
        .map(|x| x.parse().unwrap())
        .collect();
    assert_eq!(v.len(), 4, "{l}");
    assert!(
        v[0] > 0.0 && v[0] <= v[1] && v[2] > 0.0 && v[2] <= v[3],
        "{l}"
    );
    [v[0], v[1], v[2], v[3]]
}

#[test]
fn bench_composite_reports_every_stage_reproducibly() {
    let Some(bg) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let bg = bg.to_str().unwrap();
    let args = [
        "bench",
        "composite",
        "--backgrounds",
        bg,
        "--bodies",
        "2",
        "--samples",
        "40",
        "--runs",
        "2",
    ];
    let a = run(&args);
    assert!(a.contains("512×424 samples: 2 bodies"), "{a}");
    let stages = ["composite", "noise", "augment", "total"].map(|s| figures(&a, s));
    // The total is the sum of the stages in each run, so its best is at least theirs (up to
    // the printed rounding).
    let sum: f64 = stages[..3].iter().map(|s| s[0]).sum();
    assert!(stages[3][0] >= sum - 0.002, "{a}");
    assert!(line(&a, "machine load").contains('.'), "{a}");
    let b = run(&args);
    assert_eq!(line(&a, "output checksum"), line(&b, "output checksum"));
}

#[test]
fn bench_inpaint_fills_a_real_frame_with_ten_percent_missing() {
    let Some(bg) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let args = [
        "bench",
        "inpaint",
        "--backgrounds",
        bg.to_str().unwrap(),
        "--runs",
        "3",
    ];
    let a = run(&args);
    let head = line(&a, "inpaint");
    assert!(
        head.contains("cropped to 512×424") && head.contains("(10.0 %"),
        "{a}"
    );
    assert!(line(&a, "ms per frame").contains("(3 runs)"), "{a}");
    let b = run(&args);
    assert_eq!(line(&a, "output checksum"), line(&b, "output checksum"));
}
