//! `dihgen mocap coverage`: how close a motion library comes to real motion capture.

use crate::dihgen;

/// Runs `mocap coverage` and returns its table rows: (clip, frames, median, p90, max), cm.
fn coverage(args: &[&std::ffi::OsStr]) -> Vec<(String, usize, f32, f32, f32)> {
    let out = dihgen()
        .args(["mocap", "coverage"])
        .args(args)
        .output()
        .unwrap();
    let text = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{text}{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let mut lines = text.lines();
    assert!(lines.next().unwrap().contains("library poses"), "{text}");
    assert!(lines.next().unwrap().starts_with("clip"), "{text}");
    lines
        .map(|l| {
            let f: Vec<&str> = l.split_whitespace().collect();
            let n = |i: usize| f[i].parse::<f32>().unwrap();
            (f[0].to_string(), f[1].parse().unwrap(), n(2), n(3), n(4))
        })
        .collect()
}

#[test]
fn a_library_covers_its_own_clip_and_is_further_from_another() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let cmu = assets.join("mocap/cmu");
    let (a, b) = (cmu.join("131_01.bvh"), cmu.join("131_02.bvh"));
    let rows = coverage(&[
        "--reference".as_ref(),
        a.as_os_str(),
        b.as_os_str(),
        "--mocap".as_ref(),
        a.as_os_str(),
    ]);
    assert_eq!(rows.len(), 2, "{rows:?}");
    let (own, other) = (&rows[0], &rows[1]);
    assert_eq!((own.0.as_str(), other.0.as_str()), ("131_01", "131_02"));
    // Every frame of the library's own clip is near one of its distinct poses.
    assert!(own.1 > 500 && own.2 < 2.0 && own.4 < 5.0, "{own:?}");
    assert!(own.2 <= own.3 && own.3 <= own.4, "{own:?}");
    // Another recording is further away, but not absurdly.
    assert!(other.2 > own.2 && other.4 < 60.0, "{other:?}");

    // A reference whose skeleton does not match is refused, naming the clip.
    let dir = tempfile::tempdir().unwrap();
    let text = std::fs::read_to_string(&b)
        .unwrap()
        .replace("LeftElbow", "LeftLowerArmX");
    let bad = dir.path().join("renamed.bvh");
    std::fs::write(&bad, text).unwrap();
    let out = dihgen()
        .args(["mocap", "coverage", "--reference"])
        .arg(&bad)
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(
        err.contains("renamed") && err.contains("LeftLowerArmX"),
        "{err}"
    );
}
