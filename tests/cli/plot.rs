//! `dihgen plot losses` on metrics logs in the format `dihgen train` writes.

use std::path::Path;

/// A run folder whose metrics.jsonl holds `n` iterations falling from the all-zeros loss by
/// `rate` per iteration (`zero_loss` left out when `old`, as logs from before it was recorded).
fn run_folder(root: &Path, name: &str, n: u64, rate: f64, old: bool) {
    let dir = root.join(name);
    std::fs::create_dir_all(&dir).unwrap();
    let mut text = String::new();
    for i in 1..=n {
        let loss = 220.0 * (1.0 - rate * i as f64);
        let extra = if old {
            String::new()
        } else {
            ",\"zero_loss\":220.0,\"grad_norm\":150.0".to_string()
        };
        text.push_str(&format!(
            "{{\"iteration\":{i},\"loss\":{loss},\"stages\":[[{a},{a}]],\"lr\":1e-5,\
             \"samples_per_s\":10.0,\"val_loss\":null{extra}}}\n",
            a = loss / 2.0
        ));
    }
    std::fs::write(dir.join("metrics.jsonl"), text).unwrap();
}

#[test]
fn plot_losses_draws_one_curve_per_run_and_refuses_what_it_cannot_plot() {
    let root = tempfile::tempdir().unwrap();
    run_folder(root.path(), "lr-1e-5", 50, 0.002, false);
    run_folder(root.path(), "lr-1e-4", 50, 0.008, false);
    let out = root.path().join("sweep.svg");
    let stdout = crate::stdout_of(
        crate::dihgen()
            .args(["plot", "losses", "--relative", "--title", "sweep", "--out"])
            .arg(&out)
            .arg(root.path().join("lr-1e-5"))
            .arg(root.path().join("lr-1e-4")),
    );
    assert!(stdout.contains("2 runs plotted"), "{stdout}");
    let svg = std::fs::read_to_string(&out).unwrap();
    assert_eq!(svg.matches("<polyline").count(), 2);
    for label in [
        ">lr-1e-5</text>",
        ">lr-1e-4</text>",
        ">sweep</text>",
        ">iteration</text>",
    ] {
        assert!(svg.contains(label), "no {label}");
    }
    assert!(svg.contains("all-zeros loss (log scale)</text>"));

    // A log from before the all-zeros loss was recorded plots, but not relative to it.
    run_folder(root.path(), "old", 5, 0.01, true);
    let err = crate::run_err(
        crate::dihgen()
            .args(["plot", "losses", "--relative", "--out"])
            .arg(&out)
            .arg(root.path().join("old")),
    );
    assert!(
        err.contains("old/metrics.jsonl") && err.contains("without --relative"),
        "{err}"
    );
    crate::run_ok(
        crate::dihgen()
            .args(["plot", "losses", "--out"])
            .arg(&out)
            .arg(root.path().join("old")),
    );
    // A folder without a log, and a garbled line, are named.
    let err = crate::run_err(
        crate::dihgen()
            .args(["plot", "losses", "--out"])
            .arg(&out)
            .arg(root.path().join("missing")),
    );
    assert!(err.contains("missing/metrics.jsonl"), "{err}");
    std::fs::write(
        root.path().join("old/metrics.jsonl"),
        "{\"iteration\": 1}\n",
    )
    .unwrap();
    let err = crate::run_err(
        crate::dihgen()
            .args(["plot", "losses", "--out"])
            .arg(&out)
            .arg(root.path().join("old")),
    );
    assert!(err.contains("metrics.jsonl line 1"), "{err}");
}
