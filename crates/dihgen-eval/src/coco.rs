//! Export of a dataset's labels as a COCO keypoints JSON file.
//!
//! Images are named `<shard file>/<key>.depth.png`, one annotation per person with the 17 DIH
//! keypoints (`label::KEYPOINTS`; visibility copied, which has COCO's meaning: 0 not labelled /
//! outside, 1 occluded, 2 visible), and the person's mask bounding box and area. Pixel
//! coordinates are copied unchanged (centre of the top-left pixel at (0, 0)); the mask bbox is
//! `[min_x, min_y, max_x - min_x + 1, max_y - min_y + 1]` of the person's mask pixels.

use std::path::Path;

use anyhow::{ensure, Context, Result};
use serde::Serialize;

use dihgen_format::atomic::write_atomic;
use dihgen_format::manifest::Dataset;
use dihgen_types::label::{KEYPOINTS, LIMBS};

/// What [`export_coco`] wrote.
#[derive(Debug, Clone, Default, PartialEq, Eq)]
pub struct CocoSummary {
    pub images: u64,
    pub annotations: u64,
    /// Keypoints with visibility > 0 over all annotations.
    pub labelled_keypoints: u64,
    /// People left out because no pixel of theirs is in the mask (fully occluded); COCO's
    /// area-normalised OKS is undefined for them.
    pub skipped_empty_people: u64,
}

#[derive(Serialize)]
struct CocoFile {
    info: CocoInfo,
    images: Vec<CocoImage>,
    annotations: Vec<CocoAnnotation>,
    categories: Vec<CocoCategory>,
}

#[derive(Serialize)]
struct CocoInfo {
    description: String,
    version: String,
}

#[derive(Serialize)]
struct CocoImage {
    id: u64,
    file_name: String,
    width: u32,
    height: u32,
}

#[derive(Serialize)]
struct CocoAnnotation {
    id: u64,
    image_id: u64,
    category_id: u32,
    keypoints: Vec<f32>,
    num_keypoints: u32,
    bbox: [f32; 4],
    area: f32,
    iscrowd: u8,
}

#[derive(Serialize)]
struct CocoCategory {
    id: u32,
    name: &'static str,
    supercategory: &'static str,
    keypoints: Vec<&'static str>,
    skeleton: Vec<[usize; 2]>,
}

/// Per-mask-id bounding boxes and pixel counts of a mask image.
struct MaskStats {
    min: [[u32; 2]; 256],
    max: [[u32; 2]; 256],
    area: [u32; 256],
}

impl MaskStats {
    fn new(mask: &[u8], width: u32) -> Self {
        let mut s = MaskStats {
            min: [[u32::MAX; 2]; 256],
            max: [[0; 2]; 256],
            area: [0; 256],
        };
        for (i, &m) in mask.iter().enumerate() {
            if m == 0 {
                continue;
            }
            let (x, y) = (i as u32 % width, i as u32 / width);
            let m = m as usize;
            s.min[m] = [s.min[m][0].min(x), s.min[m][1].min(y)];
            s.max[m] = [s.max[m][0].max(x), s.max[m][1].max(y)];
            s.area[m] += 1;
        }
        s
    }

    fn bbox(&self, id: u8) -> [f32; 4] {
        let (lo, hi) = (self.min[id as usize], self.max[id as usize]);
        [
            lo[0] as f32,
            lo[1] as f32,
            (hi[0] - lo[0] + 1) as f32,
            (hi[1] - lo[1] + 1) as f32,
        ]
    }
}

/// Writes the COCO keypoints JSON of the dataset in `dataset_dir` to `out_json` (compact JSON,
/// written via a temp file and rename). Image and annotation ids count from 1 in dataset order.
pub fn export_coco(dataset_dir: &Path, out_json: &Path) -> Result<CocoSummary> {
    let dataset = Dataset::open(dataset_dir)?;
    let mut summary = CocoSummary::default();
    let mut images = Vec::new();
    let mut annotations = Vec::new();
    for shard in dataset.shards() {
        for record in dataset.open_shard(shard)? {
            let record = record?;
            let (width, height) = record.size();
            let image_id = images.len() as u64 + 1;
            images.push(CocoImage {
                id: image_id,
                file_name: format!("{}/{}.depth.png", shard.file, record.key),
                width,
                height,
            });
            let stats = MaskStats::new(&record.mask, width);
            for person in &record.meta.people {
                let area = stats.area[person.mask_id as usize];
                if area == 0 {
                    summary.skipped_empty_people += 1;
                    continue;
                }
                let mut keypoints = Vec::with_capacity(3 * KEYPOINTS.len());
                let mut labelled = 0;
                for kp in &person.keypoints {
                    if kp.visibility == 0 {
                        keypoints.extend([0.0, 0.0, 0.0]);
                    } else {
                        keypoints.extend([kp.pixel[0], kp.pixel[1], kp.visibility as f32]);
                        labelled += 1;
                    }
                }
                summary.labelled_keypoints += labelled as u64;
                annotations.push(CocoAnnotation {
                    id: annotations.len() as u64 + 1,
                    image_id,
                    category_id: 1,
                    keypoints,
                    num_keypoints: labelled,
                    bbox: stats.bbox(person.mask_id),
                    area: area as f32,
                    iscrowd: 0,
                });
            }
        }
    }
    ensure!(
        !images.is_empty(),
        "{}: the dataset has no samples to export",
        dataset_dir.display()
    );
    summary.images = images.len() as u64;
    summary.annotations = annotations.len() as u64;
    let file = CocoFile {
        info: CocoInfo {
            description: format!("dihgen synthetic depth dataset {}", dataset.manifest().name),
            version: dataset.manifest().dihgen_version.clone(),
        },
        images,
        annotations,
        categories: vec![CocoCategory {
            id: 1,
            name: "person",
            supercategory: "person",
            keypoints: KEYPOINTS.to_vec(),
            skeleton: LIMBS.iter().map(|&(a, b)| [a + 1, b + 1]).collect(),
        }],
    };
    let json = serde_json::to_vec(&file).context("serializing COCO JSON")?;
    write_atomic(out_json, &json).with_context(|| format!("writing {}", out_json.display()))?;
    Ok(summary)
}
