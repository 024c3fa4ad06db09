//! The `segments` layer over samples read back from a shard: each part id in its legend colour,
//! id-0 pixels as without the layer, and nothing for a sample without a part map.

use dihgen_format::manifest::{write_manifest, Dataset, Manifest};
use dihgen_format::shard::{SampleRecord, ShardCounts, ShardWriter};
use dihgen_types::part::MAX_PART_ID;
use dihgen_view::draw::{draw, part_color, Layers, Planes, Scene};

/// Part ids for a mask: runs of 16 person pixels (row-major) cycling through 1 to 19 and 0.
fn part_map(mask: &[u8]) -> Vec<u8> {
    let mut n = 0;
    mask.iter()
        .map(|&m| {
            if m == 0 {
                return 0;
            }
            n += 1;
            ((n / 16) % (MAX_PART_ID as usize + 1)) as u8
        })
        .collect()
}

/// Writes a two-sample dataset: sample 0 with a part map, sample 1 without.
fn dataset(dir: &std::path::Path) {
    let mut w = ShardWriter::create(dir, "seg", 0).unwrap();
    for i in 0..2 {
        let (meta, depth, mask) = dihgen_testkit::synthetic::sample(5, i, 2);
        let parts = (i == 0).then(|| part_map(&mask));
        w.add(&SampleRecord::from_render(meta, &depth, mask, parts, false).unwrap())
            .unwrap();
    }
    w.finish(&ShardCounts::default()).unwrap();
    let manifest = Manifest::collect(dir, "seg", serde_json::json!({}), 5, 2, 1).unwrap();
    write_manifest(dir, &manifest).unwrap();
}

fn render(rec: &SampleRecord, layers: &str) -> Vec<u8> {
    let (w, h) = (rec.meta.intrinsics.width, rec.meta.intrinsics.height);
    let scene = Scene {
        planes: Planes {
            width: w,
            height: h,
            depth_mm: &rec.depth_mm,
            mask: &rec.mask,
            parts: rec.parts.as_deref(),
        },
        meta: &rec.meta,
        predictions: None,
        range: [0.5, 8.0],
    };
    draw(&scene, Layers::parse(layers).unwrap(), w, h).rgb
}

#[test]
fn segments_layer_paints_each_part_and_leaves_the_rest() {
    let dir = tempfile::tempdir().unwrap();
    dataset(dir.path());
    let recs: Vec<_> = Dataset::open(dir.path())
        .unwrap()
        .samples()
        .map(|r| r.unwrap())
        .collect();
    let parts = recs[0].parts.as_ref().expect("sample 0 has a part map");
    let (under, over) = (
        render(&recs[0], "depth"),
        render(&recs[0], "depth,segments"),
    );
    let mut seen = [0usize; MAX_PART_ID as usize + 1];
    for (i, &id) in parts.iter().enumerate() {
        let (a, b) = (&under[3 * i..3 * i + 3], &over[3 * i..3 * i + 3]);
        match part_color(id) {
            Some(c) => assert_eq!(b, c, "pixel {i} of part {id}"),
            None => assert_eq!(b, a, "pixel {i} without a part"),
        }
        seen[id as usize] += 1;
    }
    assert!(seen.iter().all(|&n| n > 0), "every id drawn: {seen:?}");
    // A sample without a part map renders with the layer requested, as without it.
    assert_eq!(recs[1].parts, None);
    assert_eq!(
        render(&recs[1], "depth,outline,segments"),
        render(&recs[1], "depth,outline")
    );
}
