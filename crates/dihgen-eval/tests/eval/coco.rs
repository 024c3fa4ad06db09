//! COCO keypoints export: structure checked here, and with pycocotools when it is installed.

use serde_json::Value;

use dihgen_eval::coco::export_coco;
use dihgen_format::manifest::Dataset;
use dihgen_types::label::{KEYPOINTS, LIMBS};

/// A JSON array of numbers as f32.
fn floats(v: &Value) -> Vec<f32> {
    v.as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect()
}

#[test]
fn export_matches_dataset_and_passes_pycocotools() {
    let dir = tempfile::tempdir().unwrap();
    dihgen_testkit::synthetic::write_dataset(dir.path(), "val", 11, 9, 4);
    let out = dir.path().join("coco.json");
    let summary = export_coco(dir.path(), &out).unwrap();

    let ds = Dataset::open(dir.path()).unwrap();
    let records: Vec<_> = ds.samples().map(|r| r.unwrap()).collect();
    let people: usize = records.iter().map(|r| r.meta.people.len()).sum();
    assert_eq!(summary.images, 9);
    assert_eq!(
        summary.annotations + summary.skipped_empty_people,
        people as u64
    );
    assert_eq!(summary.skipped_empty_people, 0);

    let coco: Value = serde_json::from_slice(&std::fs::read(&out).unwrap()).unwrap();
    let images = coco["images"].as_array().unwrap();
    let anns = coco["annotations"].as_array().unwrap();
    assert_eq!(images.len(), 9);
    assert_eq!(anns.len() as u64, summary.annotations);
    assert_eq!(
        images[0]["file_name"],
        "val-000000.tar/s000000000.depth.png"
    );
    assert_eq!(
        images[5]["file_name"],
        "val-000001.tar/s000000005.depth.png"
    );
    assert_eq!(
        (images[0]["width"].as_u64(), images[0]["height"].as_u64()),
        (Some(512), Some(424))
    );
    let cat = &coco["categories"][0];
    assert_eq!(cat["id"], 1);
    assert_eq!(cat["name"], "person");
    assert_eq!(cat["keypoints"].as_array().unwrap().len(), 17);
    assert_eq!(cat["keypoints"][16], KEYPOINTS[16]);
    assert_eq!(cat["skeleton"].as_array().unwrap().len(), LIMBS.len());
    assert_eq!(
        cat["skeleton"][2],
        serde_json::json!([1, 4]),
        "Neck–LeftHip, 1-based"
    );

    // Every annotation against its source person.
    let mut ann = anns.iter();
    let mut seen_v = [0usize; 3];
    for (i, rec) in records.iter().enumerate() {
        for person in &rec.meta.people {
            let a = ann.next().unwrap();
            assert_eq!(a["image_id"].as_u64(), Some(i as u64 + 1));
            assert_eq!(a["category_id"], 1);
            assert_eq!(a["iscrowd"], 0);
            let kps = floats(&a["keypoints"]);
            assert_eq!(kps.len(), 51);
            let mut labelled = 0;
            for (j, kp) in person.keypoints.iter().enumerate() {
                seen_v[kp.visibility as usize] += 1;
                assert_eq!(kps[3 * j + 2], kp.visibility as f32);
                if kp.visibility == 0 {
                    assert_eq!((kps[3 * j], kps[3 * j + 1]), (0.0, 0.0));
                } else {
                    labelled += 1;
                    assert_eq!(kps[3 * j], kp.pixel[0]);
                    assert_eq!(kps[3 * j + 1], kp.pixel[1]);
                }
            }
            assert_eq!(a["num_keypoints"].as_u64(), Some(labelled));
            // COCO's box starts at the first mask pixel's centre, the sample's at its edge.
            let b = person.bbox_mask;
            assert_eq!(floats(&a["bbox"]), [b[0] + 0.5, b[1] + 0.5, b[2], b[3]]);
            assert_eq!(a["area"].as_f64(), Some(person.mask_area as f64));
        }
    }
    assert!(ann.next().is_none());
    assert!(
        seen_v.iter().all(|&n| n > 0),
        "the test data covers all visibilities: {seen_v:?}"
    );

    if !dihgen_testkit::pycocotools() {
        return;
    }
    let output = dihgen_testkit::python()
        .arg(dihgen_testkit::repo().join("scripts/check_coco.py"))
        .arg(&out)
        .args([
            "--images",
            "9",
            "--annotations",
            &summary.annotations.to_string(),
        ])
        .output()
        .unwrap();
    let stdout = String::from_utf8_lossy(&output.stdout);
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(
        output.status.success(),
        "check_coco.py failed:\n{stdout}\n{stderr}"
    );
    let report: Value = serde_json::from_str(stdout.trim()).unwrap();
    assert_eq!(report["ap"], 1.0);
    assert!(report["ap_displaced"].as_f64().unwrap() < 0.5);

    // The checker rejects a broken file.
    let mut broken = coco.clone();
    broken["annotations"][0]["num_keypoints"] = Value::from(99);
    let bad = dir.path().join("broken.json");
    std::fs::write(&bad, serde_json::to_vec(&broken).unwrap()).unwrap();
    let output = dihgen_testkit::python()
        .arg(dihgen_testkit::repo().join("scripts/check_coco.py"))
        .arg(&bad)
        .output()
        .unwrap();
    assert!(!output.status.success());
    assert!(String::from_utf8_lossy(&output.stderr).contains("num_keypoints 99"));
}

#[test]
fn export_of_missing_dataset_names_the_manifest() {
    let dir = tempfile::tempdir().unwrap();
    let err = format!(
        "{:#}",
        export_coco(dir.path(), &dir.path().join("c.json")).unwrap_err()
    );
    assert!(err.contains("manifest.json"), "{err}");
}
