//! Evaluation and inference outputs shown beside the dataset: `report.json` of `dihgen eval`
//! and `predictions.json` of `dihgen infer`, with each image's missed and spurious keypoints.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use rayon::prelude::*;

use dihgen_eval::metrics::{match_image, ImageMatch, Report};
use dihgen_eval::predictions::{PredictedPerson, Predictions};
use dihgen_types::sample::SampleMeta;

use super::index::Index;

/// κ of the per-image error counts (the middle of the protocol's range).
pub(crate) const ERROR_KAPPA: f32 = 0.10;

/// The loaded results folder.
pub struct Results {
    pub dir: PathBuf,
    /// `report.json`, when present.
    pub report: Option<Report>,
    /// Predictions by sample id (aligned with the index); `None` where the file has no entry.
    pub predictions: Option<Vec<Option<Vec<PredictedPerson>>>>,
    /// Matching outcome per sample id at [`ERROR_KAPPA`].
    pub errors: Vec<Option<ImageMatch>>,
}

impl Results {
    /// Loads `dir` (holding `report.json` and/or `predictions.json`) for `index` of the dataset
    /// in `data_dir`; predictions for keys the dataset lacks are an error.
    pub fn load(dir: &Path, index: &Index, data_dir: &Path) -> Result<Results> {
        let report_path = dir.join("report.json");
        let pred_path = dir.join("predictions.json");
        if !report_path.is_file() && !pred_path.is_file() {
            bail!(
                "{}: neither report.json (dihgen eval) nor predictions.json (dihgen infer) found",
                dir.display()
            );
        }
        let report = if report_path.is_file() {
            let bytes = std::fs::read(&report_path)
                .with_context(|| format!("reading {}", report_path.display()))?;
            Some(
                serde_json::from_slice::<Report>(&bytes)
                    .with_context(|| format!("{}: not an eval report", report_path.display()))?,
            )
        } else {
            None
        };
        let mut errors = vec![None; index.entries.len()];
        let predictions = if pred_path.is_file() {
            let preds = Predictions::read(&pred_path)?;
            let mut by_id: Vec<Option<Vec<PredictedPerson>>> = vec![None; index.entries.len()];
            let keys: std::collections::BTreeMap<&str, usize> = index
                .entries
                .iter()
                .enumerate()
                .map(|(i, e)| (e.key.as_str(), i))
                .collect();
            let unknown: Vec<&String> = preds
                .images
                .keys()
                .filter(|k| !keys.contains_key(k.as_str()))
                .collect();
            if let Some(first) = unknown.first() {
                bail!(
                    "{}: {} image key(s) are not samples of {} (first: {first}); wrong dataset?",
                    pred_path.display(),
                    unknown.len(),
                    data_dir.display()
                );
            }
            for (k, people) in preds.images {
                by_id[keys[k.as_str()]] = Some(people);
            }
            let metas: Vec<Option<ImageMatch>> = (0..index.entries.len())
                .into_par_iter()
                .map(|id| -> Result<Option<ImageMatch>> {
                    let Some(people) = &by_id[id] else {
                        return Ok(None);
                    };
                    let meta = read_meta(index, data_dir, id)?;
                    Ok(Some(match_image(&meta, people, ERROR_KAPPA)))
                })
                .collect::<Result<_>>()?;
            errors = metas;
            Some(by_id)
        } else {
            None
        };
        Ok(Results {
            dir: dir.to_path_buf(),
            report,
            predictions,
            errors,
        })
    }

    /// Predictions of sample `id`, when loaded.
    pub fn people(&self, id: usize) -> Option<&[PredictedPerson]> {
        self.predictions.as_ref()?.get(id)?.as_deref()
    }
}

/// Reads the sample JSON of sample `id` from its shard.
pub(crate) fn read_meta(index: &Index, data_dir: &Path, id: usize) -> Result<SampleMeta> {
    let e = &index.entries[id];
    let path = data_dir.join(&index.shards[e.shard as usize]);
    let bytes = super::read_span(&path, e.json)?;
    serde_json::from_slice(&bytes).with_context(|| {
        format!(
            "{}: member {}.json: invalid sample JSON",
            path.display(),
            e.key
        )
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::index::tests::{meta, person, tiny_dataset};
    use dihgen_eval::metrics::{evaluate, EvalConfig};
    use dihgen_eval::predictions::PredictedKeypoint;

    fn kp(x: f32, y: f32) -> Option<PredictedKeypoint> {
        Some(PredictedKeypoint::new(x, y, 1.0))
    }

    #[test]
    fn image_matching_counts_missed_and_spurious() {
        // Keypoint k of the person is at (10 + k, 5 + k); its height h is 16 px, so κh = 1.6.
        let m = meta(
            0,
            None,
            [0.0, 1.5, 3.0],
            vec![person(1, "a", "c", [2; 17], 90.0)],
        );
        let mut first = [None; 17];
        for (k, slot) in first.iter_mut().enumerate().take(10) {
            let shift = if k < 5 { 0.5 } else { 5.0 };
            *slot = kp(10.0 + k as f32 + shift, 5.0 + k as f32);
        }
        let mut second = [None; 17];
        second[0] = kp(200.0, 200.0);
        let people = vec![
            PredictedPerson {
                keypoints: first,
                score: 1.0,
            },
            PredictedPerson {
                keypoints: second,
                score: 1.0,
            },
        ];
        let got = match_image(&m, &people, ERROR_KAPPA);
        assert_eq!(got.missed_total(), 12);
        assert_eq!(got.spurious_total(), 6);
        assert_eq!((got.ground_truth[0], got.predictions[0]), (1, 2));
        assert_eq!((got.missed[0], got.spurious[0]), (0, 1));
        assert_eq!((got.missed[7], got.spurious[7]), (1, 1));
        assert_eq!((got.missed[12], got.spurious[12]), (1, 0));
        // The same outcome as the evaluator's: at κ = 0.10 the Neck has precision 1/2, recall 1.
        let mut preds = Predictions::default();
        preds.images.insert(m.key.clone(), people);
        let config = EvalConfig {
            kappas: vec![ERROR_KAPPA],
            taus: vec![],
        };
        let report = evaluate([&m], &preds, &config).unwrap();
        let neck = &report.per_landmark[0];
        assert_eq!((neck.precision, neck.recall), (Some(0.5), Some(1.0)));
        let wrist = &report.per_landmark[8];
        assert_eq!((wrist.precision, wrist.recall), (Some(0.0), Some(0.0)));
    }

    #[test]
    fn results_folder_is_checked_against_the_dataset() {
        let data = tempfile::tempdir().unwrap();
        tiny_dataset(data.path());
        let (index, _) = Index::open(data.path()).unwrap();
        let res = tempfile::tempdir().unwrap();
        let err = Results::load(res.path(), &index, data.path())
            .err()
            .unwrap();
        assert!(
            format!("{err:#}").contains("neither report.json"),
            "{err:#}"
        );
        let mut preds = Predictions::default();
        preds.images.insert("s000000001".into(), vec![]);
        preds.write(&res.path().join("predictions.json")).unwrap();
        let r = Results::load(res.path(), &index, data.path()).unwrap();
        assert!(r.report.is_none());
        assert!(r.errors[0].is_none() && r.people(0).is_none());
        let m = r.errors[1].as_ref().unwrap();
        assert_eq!((m.missed_total(), m.spurious_total()), (16 + 17, 0));
        preds.images.insert("s999".into(), vec![]);
        preds.write(&res.path().join("predictions.json")).unwrap();
        let err = Results::load(res.path(), &index, data.path())
            .err()
            .unwrap();
        assert!(format!("{err:#}").contains("first: s999"), "{err:#}");
    }
}
