//! Pose predictions and their JSON file, the input of `dihgen eval --predictions`.
//!
//! # File format
//!
//! One JSON object:
//!
//! ```json
//! {
//!   "schema": 1,
//!   "images": {
//!     "s000000000": [
//!       { "score": 12.5,
//!         "keypoints": [[231.0, 88.5, 0.93], null, [230.2, 60.1, 0.71], ...] }
//!     ],
//!     "s000000001": []
//!   }
//! }
//! ```
//!
//! - `images` maps each sample key of the dataset (`SampleMeta::key`) to the people predicted in
//!   that image. Every image of the dataset must be present (write `[]` when nothing was found), and
//!   a key the dataset does not have is an error.
//! - `keypoints` holds exactly 17 entries in `label::KEYPOINTS` order. A found keypoint is
//!   `[x, y, score]`: pixel coordinates in the input image (OpenCV: the centre of the top-left
//!   pixel is (0, 0)) and its confidence (the peak value of its part map, any finite number). A
//!   missing keypoint is `null`; there is no other way to mark one missing, so a score of 0 is a
//!   real, low-confidence keypoint.
//! - `score` (optional, default 0) is the person's overall score; the metrics do not use it.
//!
//! Keys are written in sorted order, so the same predictions give byte-identical files.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use serde::{Deserialize, Serialize};

use dihgen_types::label::KEYPOINTS;

/// Version of the predictions file layout.
pub const SCHEMA: u32 = 1;

/// One predicted keypoint: pixel position and confidence.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PredictedKeypoint {
    pub x: f32,
    pub y: f32,
    pub score: f32,
}

impl PredictedKeypoint {
    /// The keypoint at pixel (x, y) with confidence `score`.
    pub const fn new(x: f32, y: f32, score: f32) -> Self {
        Self { x, y, score }
    }
}

/// One predicted person: up to 17 keypoints in `label::KEYPOINTS` order.
#[derive(Debug, Clone, PartialEq)]
pub struct PredictedPerson {
    /// `None` where the part was not found.
    pub keypoints: [Option<PredictedKeypoint>; 17],
    /// Overall score of the person (the association's sum of part and limb scores).
    pub score: f32,
}

impl PredictedPerson {
    /// Number of keypoints present.
    pub fn parts(&self) -> usize {
        self.keypoints.iter().filter(|k| k.is_some()).count()
    }
}

/// Predictions for a whole dataset, by sample key.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Predictions {
    pub images: BTreeMap<String, Vec<PredictedPerson>>,
}

#[derive(Serialize, Deserialize)]
struct RawFile {
    schema: u32,
    #[serde(deserialize_with = "unique_keys")]
    images: BTreeMap<String, Vec<RawPerson>>,
}

/// Reads a JSON object into a map, refusing a key that appears twice (serde's maps keep the
/// last value silently): two prediction lists for one image are a mistake, not a choice.
fn unique_keys<'de, D, V>(deserializer: D) -> std::result::Result<BTreeMap<String, V>, D::Error>
where
    D: serde::Deserializer<'de>,
    V: Deserialize<'de>,
{
    struct Unique<V>(std::marker::PhantomData<V>);
    impl<'de, V: Deserialize<'de>> serde::de::Visitor<'de> for Unique<V> {
        type Value = BTreeMap<String, V>;
        fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
            f.write_str("an object of image keys")
        }
        fn visit_map<A: serde::de::MapAccess<'de>>(
            self,
            mut map: A,
        ) -> std::result::Result<Self::Value, A::Error> {
            let mut out = BTreeMap::new();
            while let Some(key) = map.next_key::<String>()? {
                if out.contains_key(&key) {
                    return Err(serde::de::Error::custom(format!(
                        "image key {key:?} appears twice in images"
                    )));
                }
                let value = map.next_value()?;
                out.insert(key, value);
            }
            Ok(out)
        }
    }
    deserializer.deserialize_map(Unique(std::marker::PhantomData))
}

#[derive(Serialize, Deserialize)]
struct RawPerson {
    #[serde(default)]
    score: f32,
    keypoints: Vec<Option<Vec<f64>>>,
}

impl Predictions {
    /// Serialises to the documented JSON layout (pretty-printed, sorted keys).
    pub fn to_json(&self) -> Result<Vec<u8>> {
        let raw = RawFile {
            schema: SCHEMA,
            images: self
                .images
                .iter()
                .map(|(k, people)| {
                    let people = people
                        .iter()
                        .map(|p| RawPerson {
                            score: p.score,
                            keypoints: p
                                .keypoints
                                .iter()
                                .map(|k| k.map(|k| vec![k.x as f64, k.y as f64, k.score as f64]))
                                .collect(),
                        })
                        .collect();
                    (k.clone(), people)
                })
                .collect(),
        };
        Ok(serde_json::to_vec_pretty(&raw)?)
    }

    /// Writes the file (atomically).
    pub fn write(&self, path: &Path) -> Result<()> {
        dihgen_format::atomic::write_atomic(path, &self.to_json()?)
            .with_context(|| format!("writing predictions {}", path.display()))
    }

    /// Parses the documented JSON layout; `source` names the file in errors.
    pub fn from_json(bytes: &[u8], source: &str) -> Result<Predictions> {
        let raw: RawFile = serde_json::from_slice(bytes)
            .with_context(|| format!("{source}: not a valid predictions file"))?;
        if raw.schema != SCHEMA {
            bail!(
                "{source}: predictions schema {} is not supported (expected {SCHEMA})",
                raw.schema
            );
        }
        let mut images = BTreeMap::new();
        for (key, people) in raw.images {
            let mut out = Vec::with_capacity(people.len());
            for (i, p) in people.into_iter().enumerate() {
                let place = format!("{source}: images.{key}[{i}]");
                if p.keypoints.len() != KEYPOINTS.len() {
                    bail!(
                        "{place}.keypoints has {} entries, expected {}",
                        p.keypoints.len(),
                        KEYPOINTS.len()
                    );
                }
                if !p.score.is_finite() {
                    bail!("{place}.score is not finite");
                }
                let mut keypoints = [None; 17];
                for (j, k) in p.keypoints.into_iter().enumerate() {
                    let Some(v) = k else { continue };
                    let name = KEYPOINTS[j];
                    if v.len() != 3 {
                        bail!(
                            "{place}.keypoints[{j}] ({name}) has {} numbers, expected [x, y, score] or null",
                            v.len()
                        );
                    }
                    if v.iter()
                        .any(|x| !x.is_finite() || x.abs() > f32::MAX as f64)
                    {
                        bail!("{place}.keypoints[{j}] ({name}) is not finite: {v:?}");
                    }
                    keypoints[j] = Some(PredictedKeypoint::new(
                        v[0] as f32,
                        v[1] as f32,
                        v[2] as f32,
                    ));
                }
                out.push(PredictedPerson {
                    keypoints,
                    score: p.score,
                });
            }
            images.insert(key, out);
        }
        Ok(Predictions { images })
    }

    /// Reads and parses a predictions file.
    pub fn read(path: &Path) -> Result<Predictions> {
        let bytes = std::fs::read(path)
            .with_context(|| format!("reading predictions {}", path.display()))?;
        Self::from_json(&bytes, &path.display().to_string())
    }
}

/// One detection of a COCO keypoints results file.
#[derive(Serialize)]
struct CocoResult {
    image_id: u64,
    category_id: u32,
    keypoints: Vec<f32>,
    score: f32,
}

/// A COCO keypoints results file (`results_coco.json`, what pycocotools' `COCO.loadRes` reads):
/// one object per predicted person with `image_id`, `category_id` 1 (person), `keypoints` as
/// 17 `[x, y, score]` triples in `label::KEYPOINTS` order (`0, 0, 0` for a missing keypoint)
/// and the person's `score`. `images` gives each image's COCO id with its people, in output
/// order; the ids are the caller's (`dihgen infer` uses `dihgen export coco`'s).
pub fn coco_results<'a>(
    images: impl IntoIterator<Item = (u64, &'a [PredictedPerson])>,
) -> Result<Vec<u8>> {
    let mut out = Vec::new();
    for (image_id, people) in images {
        for p in people {
            let mut keypoints = Vec::with_capacity(3 * KEYPOINTS.len());
            for k in &p.keypoints {
                match k {
                    Some(k) => keypoints.extend([k.x, k.y, k.score]),
                    None => keypoints.extend([0.0, 0.0, 0.0]),
                }
            }
            out.push(CocoResult {
                image_id,
                category_id: 1,
                keypoints,
                score: p.score,
            });
        }
    }
    serde_json::to_vec(&out).context("serializing COCO results")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trip_is_exact() {
        let mut kp = [None; 17];
        kp[0] = Some(PredictedKeypoint::new(1.5, 2.25, 0.5));
        kp[16] = Some(PredictedKeypoint::new(0.0, -3.0, 0.0));
        let mut p = Predictions::default();
        p.images.insert(
            "s1".into(),
            vec![PredictedPerson {
                keypoints: kp,
                score: 3.0,
            }],
        );
        p.images.insert("s0".into(), vec![]);
        let json = p.to_json().unwrap();
        let back = Predictions::from_json(&json, "x.json").unwrap();
        assert_eq!(back, p);
        assert_eq!(back.to_json().unwrap(), json);

        let coco = coco_results([(7, &p.images["s1"][..]), (8, &p.images["s0"][..])]).unwrap();
        let v: serde_json::Value = serde_json::from_slice(&coco).unwrap();
        let a = v.as_array().unwrap();
        assert_eq!(a.len(), 1);
        assert_eq!(a[0]["image_id"], 7);
        assert_eq!(a[0]["category_id"], 1);
        assert_eq!(a[0]["score"], 3.0);
        let k: Vec<f64> = a[0]["keypoints"]
            .as_array()
            .unwrap()
            .iter()
            .map(|x| x.as_f64().unwrap())
            .collect();
        assert_eq!(k.len(), 51);
        assert_eq!(&k[..6], &[1.5, 2.25, 0.5, 0.0, 0.0, 0.0]);
        assert_eq!(&k[48..], &[0.0, -3.0, 0.0]);
    }

    #[test]
    fn an_image_key_given_twice_is_refused_naming_the_key() {
        let text = br#"{"schema": 1, "images": {"s0": [], "s1": [], "s0": []}}"#;
        let err = format!("{:#}", Predictions::from_json(text, "p.json").unwrap_err());
        dihgen_testkit::assert_mentions(&err, &["p.json", "\"s0\" appears twice"]);
        let once = br#"{"schema": 1, "images": {"s0": [], "s1": []}}"#;
        assert_eq!(
            Predictions::from_json(once, "p.json").unwrap().images.len(),
            2
        );
    }
}
