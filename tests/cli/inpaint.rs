//! `dihgen inpaint` on a real Kinect frame, and the error for a missing file.

#[test]
fn cli_inpaints_a_real_frame_and_names_a_missing_file() {
    let Some(frames) = dihgen_testkit::seven_scenes() else {
        return;
    };
    let tmp = tempfile::tempdir().unwrap();
    let out = tmp.path().join("filled.png");
    let input = frames.join("frame-000000.depth.png");
    crate::run_ok(crate::dihgen().arg("inpaint").arg(&input).arg(&out));
    let img = image::open(&out).unwrap().into_luma16();
    assert_eq!(img.dimensions(), (640, 480));
    assert!(
        img.pixels().all(|p| p.0[0] != 0 && p.0[0] != 65535),
        "holes left after inpainting"
    );

    let missing = tmp.path().join("nope.png");
    let msg = crate::run_err(crate::dihgen().arg("inpaint").arg(&missing).arg(&out));
    assert!(msg.contains("nope.png"), "{msg}");
}
