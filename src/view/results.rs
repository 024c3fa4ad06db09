//! Evaluation and inference outputs shown beside the dataset: `report.json` of `dihgen eval`
//! and `predictions.json` of `dihgen infer`, with each image's missed and spurious keypoints.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use rayon::prelude::*;

use super::index::Index;
use crate::metrics::{match_image, ImageMatch, Report};
use crate::predictions::{PredictedPerson, Predictions};
use crate::sample::SampleMeta;

/// κ of the per-image error counts (the middle of the protocol's range).
pub const ERROR_KAPPA: f32 = 0.10;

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
pub fn read_meta(index: &Index, data_dir: &Path, id: usize) -> Result<SampleMeta> {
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
