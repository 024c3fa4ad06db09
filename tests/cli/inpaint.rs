//! `dihgen inpaint` on a real Kinect frame, and the error for a missing file.

#[test]
fn cli_inpaints_a_real_frame_and_names_a_missing_file() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("filled.png");
    let input = assets.join("depth-backgrounds/7scenes/frame-000000.depth.png");
    let run = crate::dihgen()
        .arg("inpaint")
        .arg(&input)
        .arg(&out)
        .output()
        .unwrap();
    assert!(
        run.status.success(),
        "{}",
        String::from_utf8_lossy(&run.stderr)
    );
    let img = image::open(&out).unwrap().into_luma16();
    assert_eq!(img.dimensions(), (640, 480));
    assert!(
        img.pixels().all(|p| p.0[0] != 0 && p.0[0] != 65535),
        "holes left after inpainting"
    );

    let missing = tmp.path().join("nope.png");
    let run = crate::dihgen()
        .arg("inpaint")
        .arg(&missing)
        .arg(&out)
        .output()
        .unwrap();
    assert!(!run.status.success());
    let msg = String::from_utf8_lossy(&run.stderr);
    assert!(msg.contains("nope.png"), "{msg}");
}
