//! The paper's precision/recall protocol (section "Evaluation protocol"), with the choices it
//! leaves open fixed as follows:
//!
//! - **Ground truth.** Keypoints in the image count, visible (2) or occluded (1); keypoints outside
//!   the image (0) do not. `h`, the height of a person, is the height of the bounding box of that
//!   person's in-image keypoints (`label::keypoint_bbox`).
//! - **Matching.** Per image and landmark type, all ground-truth/prediction pairs within
//!   `d = κ·h` (distance ≤ d, h of the ground-truth point's person) are taken greedily by
//!   increasing distance (ties: ground truth, then prediction, in file order), each point at most
//!   once. Matched predictions are true positives, the other predictions of the type false
//!   positives, unmatched ground truth false negatives.
//! - **Averaging.** Per image and type, precision = TP / predictions and recall = TP / ground
//!   truth; a type with neither ground truth nor predictions in an image is skipped; precision of
//!   a type with ground truth but no predictions is 1 (it made no false positive) and recall of a
//!   type with predictions but no ground truth is 1 (it missed nothing), so that a missed person
//!   lowers recall only and a spurious one precision only. Values are averaged over the types
//!   (of the landmark set), then over the images (those with at least one type not skipped),
//!   then over κ ∈ `KAPPAS` (0.05 to 0.15 in steps of 0.01).
//! - **Sets.** The complete body is all 17 types; the upper body is `UPPER_BODY` (head — see
//!   `HEAD` — neck, shoulders, elbows, wrists).
//! - **Threshold sweep.** The precision–recall curve drops predicted keypoints with score < τ for
//!   each τ of `EvalConfig::taus` and repeats the protocol; the headline numbers use every
//!   prediction given.

use anyhow::{bail, Context, Result};
use rayon::prelude::*;
use serde::{Deserialize, Serialize};

use dihgen_types::label::{keypoint_bbox, KEYPOINTS};
use dihgen_types::sample::SampleMeta;

use crate::predictions::Predictions;

/// The DIH keypoints that make up the head: Head, HeadTop, LeftEye, RightEye.
pub const HEAD: [usize; 4] = [1, 2, 15, 16];

/// Upper-body landmark types: the head (`HEAD`), neck, shoulders, elbows and wrists.
pub(crate) const UPPER_BODY: [usize; 11] = [0, 1, 2, 6, 7, 8, 12, 13, 14, 15, 16];

/// κ values of the protocol: 0.05 to 0.15 in steps of 0.01.
pub(crate) const KAPPAS: [f32; 11] = [
    0.05, 0.06, 0.07, 0.08, 0.09, 0.10, 0.11, 0.12, 0.13, 0.14, 0.15,
];

/// Evaluation settings.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EvalConfig {
    /// Distance thresholds as fractions of the person height.
    pub kappas: Vec<f32>,
    /// Keypoint score thresholds τ of the precision–recall curve.
    pub taus: Vec<f32>,
}

impl Default for EvalConfig {
    /// `KAPPAS`, and τ from 0 to 0.95 in steps of 0.05.
    fn default() -> Self {
        Self {
            kappas: KAPPAS.to_vec(),
            taus: (0..20).map(|i| i as f32 * 0.05).collect(),
        }
    }
}

/// Mean precision and recall; `None` where no image entered the average.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PrecisionRecall {
    pub precision: Option<f64>,
    pub recall: Option<f64>,
}

/// Precision and recall of one landmark type.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct LandmarkRow {
    pub landmark: String,
    /// Ground-truth points (in the image) and predictions of this type over the dataset.
    pub ground_truth: u64,
    pub predictions: u64,
    pub precision: Option<f64>,
    pub recall: Option<f64>,
}

/// Complete and upper body at one κ.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct KappaRow {
    pub kappa: f32,
    pub complete: PrecisionRecall,
    pub upper: PrecisionRecall,
}

/// One point of the precision–recall curve (averaged over κ).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CurvePoint {
    pub tau: f32,
    pub complete: PrecisionRecall,
    pub upper: PrecisionRecall,
}

/// Everything `dihgen eval` reports.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Report {
    pub images: u64,
    pub ground_truth_people: u64,
    pub predicted_people: u64,
    pub config: EvalConfig,
    /// Averaged over `config.kappas`: the paper's AP / AR.
    pub complete: PrecisionRecall,
    pub upper: PrecisionRecall,
    pub per_kappa: Vec<KappaRow>,
    /// The paper's Figure 6 (averaged over κ).
    pub per_landmark: Vec<LandmarkRow>,
    /// The paper's Figure 5.
    pub pr_curve: Vec<CurvePoint>,
}

/// Sums of precision and recall and how many values entered them.
#[derive(Debug, Clone, Copy, Default)]
struct Acc {
    p: f64,
    r: f64,
    n: u64,
}

impl Acc {
    fn add(&mut self, p: f64, r: f64) {
        self.p += p;
        self.r += r;
        self.n += 1;
    }
    fn merge(&mut self, o: &Acc) {
        self.p += o.p;
        self.r += o.r;
        self.n += o.n;
    }
    fn mean(&self) -> PrecisionRecall {
        let f = |s: f64| (self.n > 0).then(|| s / self.n as f64);
        PrecisionRecall {
            precision: f(self.p),
            recall: f(self.r),
        }
    }
}

/// Accumulators for every (threshold setting, κ): 17 types, complete, upper.
#[derive(Debug, Clone)]
struct Sums {
    settings: usize,
    kappas: usize,
    acc: Vec<[Acc; 19]>,
    gt: [u64; 17],
    pred: [u64; 17],
}

impl Sums {
    fn new(settings: usize, kappas: usize) -> Self {
        Self {
            settings,
            kappas,
            acc: vec![[Acc::default(); 19]; settings * kappas],
            gt: [0; 17],
            pred: [0; 17],
        }
    }
    fn merge(&mut self, o: &Sums) {
        for (a, b) in self.acc.iter_mut().zip(&o.acc) {
            for (x, y) in a.iter_mut().zip(b) {
                x.merge(y);
            }
        }
        for t in 0..17 {
            self.gt[t] += o.gt[t];
            self.pred[t] += o.pred[t];
        }
    }
    /// Mean over κ of the per-κ means of slot `slot` at setting `s`.
    fn over_kappas(&self, s: usize, slot: usize) -> PrecisionRecall {
        let rows: Vec<PrecisionRecall> = (0..self.kappas)
            .map(|k| self.acc[s * self.kappas + k][slot].mean())
            .collect();
        let mean = |f: &dyn Fn(&PrecisionRecall) -> Option<f64>| {
            let v: Option<Vec<f64>> = rows.iter().map(f).collect();
            v.filter(|v| !v.is_empty())
                .map(|v| v.iter().sum::<f64>() / v.len() as f64)
        };
        PrecisionRecall {
            precision: mean(&|r| r.precision),
            recall: mean(&|r| r.recall),
        }
    }
}

/// One image, per landmark type: ground truth (x, y, h), predictions (x, y, score).
struct Image {
    gt: Vec<Vec<(f32, f32, f32)>>,
    pred: Vec<Vec<(f32, f32, f32)>>,
}

/// Scores one image into `sums` (settings: all predictions, then each τ).
fn score_image(img: &Image, config: &EvalConfig, sums: &mut Sums) {
    let kmax = config.kappas.iter().copied().fold(0.0f32, f32::max);
    let mut pairs: Vec<(f32, usize, usize)> = Vec::new();
    let mut used_g: Vec<bool> = Vec::new();
    let mut used_p: Vec<bool> = Vec::new();
    // per (setting, κ, type): Some((p, r)) unless skipped
    let nk = config.kappas.len();
    let mut cell: Vec<Option<(f64, f64)>> = vec![None; sums.settings * nk * 17];
    for t in 0..17 {
        let (g, p) = (&img.gt[t], &img.pred[t]);
        sums.gt[t] += g.len() as u64;
        sums.pred[t] += p.len() as u64;
        pairs.clear();
        for (gi, &(gx, gy, h)) in g.iter().enumerate() {
            for (pi, &(px, py, _)) in p.iter().enumerate() {
                let d = (gx - px).hypot(gy - py);
                if d <= kmax * h {
                    pairs.push((d, gi, pi));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        for s in 0..sums.settings {
            let tau = if s == 0 {
                f32::NEG_INFINITY
            } else {
                config.taus[s - 1]
            };
            let n_pred = p.iter().filter(|q| q.2 >= tau).count();
            if g.is_empty() && n_pred == 0 {
                continue;
            }
            for (k, &kappa) in config.kappas.iter().enumerate() {
                used_g.clear();
                used_g.resize(g.len(), false);
                used_p.clear();
                used_p.resize(p.len(), false);
                let mut tp = 0usize;
                for &(d, gi, pi) in &pairs {
                    if used_g[gi] || used_p[pi] || p[pi].2 < tau || d > kappa * g[gi].2 {
                        continue;
                    }
                    used_g[gi] = true;
                    used_p[pi] = true;
                    tp += 1;
                }
                let precision = if n_pred == 0 {
                    1.0
                } else {
                    tp as f64 / n_pred as f64
                };
                let recall = if g.is_empty() {
                    1.0
                } else {
                    tp as f64 / g.len() as f64
                };
                cell[(s * nk + k) * 17 + t] = Some((precision, recall));
            }
        }
    }
    for s in 0..sums.settings {
        for k in 0..nk {
            let cells = &cell[(s * nk + k) * 17..(s * nk + k + 1) * 17];
            let acc = &mut sums.acc[s * nk + k];
            for (t, c) in cells.iter().enumerate() {
                if let Some((p, r)) = c {
                    acc[t].add(*p, *r);
                }
            }
            for (slot, set) in [
                (17, &(0..17).collect::<Vec<_>>()[..]),
                (18, &UPPER_BODY[..]),
            ] {
                let vals: Vec<(f64, f64)> = set.iter().filter_map(|&t| cells[t]).collect();
                if !vals.is_empty() {
                    let n = vals.len() as f64;
                    acc[slot].add(
                        vals.iter().map(|v| v.0).sum::<f64>() / n,
                        vals.iter().map(|v| v.1).sum::<f64>() / n,
                    );
                }
            }
        }
    }
}

/// Evaluates predictions against the labels of a dataset (see the module doc).
///
/// Every sample must have an entry in `predictions` and every entry a sample; errors name the
/// offending keys.
pub fn evaluate<'a>(
    samples: impl IntoIterator<Item = &'a SampleMeta>,
    predictions: &Predictions,
    config: &EvalConfig,
) -> Result<Report> {
    if config.kappas.is_empty() || config.kappas.iter().any(|k| !(k.is_finite() && *k > 0.0)) {
        bail!("κ values must be positive: {:?}", config.kappas);
    }
    let mut images = Vec::new();
    let mut seen = std::collections::BTreeSet::new();
    let mut missing = Vec::new();
    let (mut gt_people, mut pred_people) = (0u64, 0u64);
    for meta in samples {
        seen.insert(meta.key.as_str());
        let Some(people) = predictions.images.get(&meta.key) else {
            missing.push(meta.key.clone());
            continue;
        };
        let mut gt = vec![Vec::new(); 17];
        for person in &meta.people {
            if person.keypoints.len() != KEYPOINTS.len() {
                bail!(
                    "sample {}: a person has {} keypoints, expected 17",
                    meta.key,
                    person.keypoints.len()
                );
            }
            let h = keypoint_bbox(&person.keypoints)[3];
            for (t, kp) in person.keypoints.iter().enumerate() {
                if kp.visibility > 0 {
                    gt[t].push((kp.pixel[0], kp.pixel[1], h));
                }
            }
        }
        let mut pred = vec![Vec::new(); 17];
        for person in people {
            for (t, kp) in person.keypoints.iter().enumerate() {
                if let Some(k) = kp {
                    pred[t].push((k.x, k.y, k.score));
                }
            }
        }
        gt_people += meta.people.len() as u64;
        pred_people += people.len() as u64;
        images.push(Image { gt, pred });
    }
    if !missing.is_empty() {
        bail!(
            "{} dataset image(s) have no entry in the predictions (write [] for an image without \
             people), first: {}",
            missing.len(),
            missing[..missing.len().min(5)].join(", ")
        );
    }
    let unknown: Vec<&str> = predictions
        .images
        .keys()
        .map(String::as_str)
        .filter(|k| !seen.contains(k))
        .collect();
    if !unknown.is_empty() {
        bail!(
            "{} prediction key(s) are not images of the dataset, first: {}",
            unknown.len(),
            unknown[..unknown.len().min(5)].join(", ")
        );
    }
    if images.is_empty() {
        bail!("the dataset has no images to evaluate");
    }
    let settings = 1 + config.taus.len();
    let nk = config.kappas.len();
    // Fixed chunks summed in order: the same result whatever the thread count.
    let parts: Vec<Sums> = images
        .par_chunks(64)
        .map(|chunk| {
            let mut sums = Sums::new(settings, nk);
            for img in chunk {
                score_image(img, config, &mut sums);
            }
            sums
        })
        .collect();
    let mut sums = Sums::new(settings, nk);
    for p in &parts {
        sums.merge(p);
    }
    let per_kappa = config
        .kappas
        .iter()
        .enumerate()
        .map(|(k, &kappa)| KappaRow {
            kappa,
            complete: sums.acc[k][17].mean(),
            upper: sums.acc[k][18].mean(),
        })
        .collect();
    let per_landmark = (0..17)
        .map(|t| {
            let pr = sums.over_kappas(0, t);
            LandmarkRow {
                landmark: KEYPOINTS[t].to_string(),
                ground_truth: sums.gt[t],
                predictions: sums.pred[t],
                precision: pr.precision,
                recall: pr.recall,
            }
        })
        .collect();
    let pr_curve = config
        .taus
        .iter()
        .enumerate()
        .map(|(i, &tau)| CurvePoint {
            tau,
            complete: sums.over_kappas(i + 1, 17),
            upper: sums.over_kappas(i + 1, 18),
        })
        .collect();
    Ok(Report {
        images: images.len() as u64,
        ground_truth_people: gt_people,
        predicted_people: pred_people,
        config: config.clone(),
        complete: sums.over_kappas(0, 17),
        upper: sums.over_kappas(0, 18),
        per_kappa,
        per_landmark,
        pr_curve,
    })
}

/// Reads a dataset and a predictions file, evaluates, and writes the report files into `out_dir`
/// (see `Report::write`). This is `dihgen eval --data DIR --predictions FILE --out DIR`.
pub fn eval_predictions(
    data_dir: &std::path::Path,
    predictions: &std::path::Path,
    out_dir: &std::path::Path,
) -> Result<Report> {
    let preds = Predictions::read(predictions)?;
    let dataset = dihgen_format::manifest::Dataset::open(data_dir)?;
    let metas = dataset
        .samples()
        .map(|r| r.map(|r| r.meta))
        .collect::<Result<Vec<_>>>()
        .with_context(|| format!("reading dataset {}", data_dir.display()))?;
    let report = evaluate(&metas, &preds, &EvalConfig::default()).with_context(|| {
        format!(
            "evaluating {} against {}",
            predictions.display(),
            data_dir.display()
        )
    })?;
    report.write(out_dir)?;
    Ok(report)
}

/// Per-type outcome of one image's matching at one κ (see the module doc): ground-truth
/// keypoints in the image, predictions, and how many of each were left unmatched.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct ImageMatch {
    pub ground_truth: [u32; 17],
    pub predictions: [u32; 17],
    /// Unmatched ground truth (false negatives).
    pub missed: [u32; 17],
    /// Unmatched predictions (false positives).
    pub spurious: [u32; 17],
}

impl ImageMatch {
    /// Total missed keypoints.
    pub fn missed_total(&self) -> u32 {
        self.missed.iter().sum()
    }

    /// Total spurious keypoints.
    pub fn spurious_total(&self) -> u32 {
        self.spurious.iter().sum()
    }
}

/// Matches the predictions of one image against its labels at distance threshold `kappa·h`,
/// with the protocol's greedy rule (every prediction given, no score threshold).
pub fn match_image(
    meta: &SampleMeta,
    people: &[crate::predictions::PredictedPerson],
    kappa: f32,
) -> ImageMatch {
    let mut out = ImageMatch::default();
    for t in 0..17 {
        let gt: Vec<(f32, f32, f32)> = meta
            .people
            .iter()
            .filter_map(|p| {
                let kp = p.keypoints.get(t).filter(|k| k.visibility > 0)?;
                Some((kp.pixel[0], kp.pixel[1], keypoint_bbox(&p.keypoints)[3]))
            })
            .collect();
        let pred: Vec<(f32, f32)> = people
            .iter()
            .filter_map(|p| p.keypoints[t].map(|k| (k.x, k.y)))
            .collect();
        let mut pairs = Vec::new();
        for (gi, &(gx, gy, h)) in gt.iter().enumerate() {
            for (pi, &(px, py)) in pred.iter().enumerate() {
                let d = (gx - px).hypot(gy - py);
                if d <= kappa * h {
                    pairs.push((d, gi, pi));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let (mut used_g, mut used_p) = (vec![false; gt.len()], vec![false; pred.len()]);
        let mut tp = 0u32;
        for (_, gi, pi) in pairs {
            if !used_g[gi] && !used_p[pi] {
                used_g[gi] = true;
                used_p[pi] = true;
                tp += 1;
            }
        }
        out.ground_truth[t] = gt.len() as u32;
        out.predictions[t] = pred.len() as u32;
        out.missed[t] = gt.len() as u32 - tp;
        out.spurious[t] = pred.len() as u32 - tp;
    }
    out
}

fn num(v: Option<f64>) -> String {
    v.map_or_else(|| "n/a".to_string(), |v| format!("{v:.4}"))
}

fn csv_num(v: Option<f64>) -> String {
    v.map_or_else(String::new, |v| format!("{v:.6}"))
}

/// The complete-body then the upper-body precision and recall of a table row, each written by
/// `cell`.
pub(crate) fn pr_cells(
    complete: &PrecisionRecall,
    upper: &PrecisionRecall,
    cell: fn(Option<f64>) -> String,
) -> [String; 4] {
    [
        cell(complete.precision),
        cell(complete.recall),
        cell(upper.precision),
        cell(upper.recall),
    ]
}

/// `cells` as one row of a Markdown table.
pub(crate) fn md_row(cells: impl IntoIterator<Item = String>) -> String {
    format!(
        "| {} |\n",
        cells.into_iter().collect::<Vec<_>>().join(" | ")
    )
}

/// `cells` as one CSV line.
fn csv_row(cells: impl IntoIterator<Item = String>) -> String {
    cells.into_iter().collect::<Vec<_>>().join(",") + "\n"
}

/// The header columns after the first of [`pr_cells`] rows in CSV.
const PR_CSV_COLUMNS: &str = "precision_complete,recall_complete,precision_upper,recall_upper";

impl LandmarkRow {
    /// Landmark, ground truth and predictions, then precision and recall written by `cell`.
    fn cells(&self, cell: fn(Option<f64>) -> String) -> [String; 5] {
        [
            self.landmark.clone(),
            self.ground_truth.to_string(),
            self.predictions.to_string(),
            cell(self.precision),
            cell(self.recall),
        ]
    }
}

impl Report {
    /// Pretty JSON of the whole report.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self)? + "\n")
    }

    /// Summary, per-κ and per-landmark tables in Markdown.
    pub fn to_markdown(&self) -> String {
        let mut s = format!(
            "# Evaluation\n\n{} images, {} ground-truth people, {} predicted people; \
             κ from {} to {}.\n\n| | AP | AR |\n|---|---|---|\n",
            self.images,
            self.ground_truth_people,
            self.predicted_people,
            self.config.kappas.first().copied().unwrap_or(0.0),
            self.config.kappas.last().copied().unwrap_or(0.0),
        );
        for (name, pr) in [
            ("complete body", &self.complete),
            ("upper body", &self.upper),
        ] {
            s += &format!("| {name} | {} | {} |\n", num(pr.precision), num(pr.recall));
        }
        s += "\n| κ | AP complete | AR complete | AP upper | AR upper |\n|---|---|---|---|---|\n";
        for r in &self.per_kappa {
            let kappa = format!("{:.2}", r.kappa);
            s += &md_row(
                [kappa]
                    .into_iter()
                    .chain(pr_cells(&r.complete, &r.upper, num)),
            );
        }
        s += "\n| landmark | ground truth | predictions | precision | recall |\n|---|---|---|---|---|\n";
        for r in &self.per_landmark {
            s += &md_row(r.cells(num));
        }
        s += "\nPlots: `pr_curve.svg` and `.png` (x recall, y precision, both 0–1; blue complete \
              body, orange upper body; one point per τ), `per_landmark.svg` and `.png` (one pair \
              of bars per landmark in `label::KEYPOINTS` order; blue precision, orange recall; \
              grid every 0.1; the SVGs carry axes, labels and a legend).\n";
        s
    }

    /// Per-landmark table as CSV.
    pub(crate) fn per_landmark_csv(&self) -> String {
        let mut s = String::from("landmark,ground_truth,predictions,precision,recall\n");
        for r in &self.per_landmark {
            s += &csv_row(r.cells(csv_num));
        }
        s
    }

    /// Precision–recall curve as CSV (one row per τ).
    pub(crate) fn pr_curve_csv(&self) -> String {
        let mut s = format!("tau,{PR_CSV_COLUMNS}\n");
        for p in &self.pr_curve {
            let tau = format!("{:.4}", p.tau);
            s += &csv_row(
                [tau]
                    .into_iter()
                    .chain(pr_cells(&p.complete, &p.upper, csv_num)),
            );
        }
        s
    }

    /// Per-κ summary as CSV.
    pub(crate) fn per_kappa_csv(&self) -> String {
        let mut s = format!("kappa,{PR_CSV_COLUMNS}\n");
        for r in &self.per_kappa {
            let kappa = format!("{:.2}", r.kappa);
            s += &csv_row(
                [kappa]
                    .into_iter()
                    .chain(pr_cells(&r.complete, &r.upper, csv_num)),
            );
        }
        s
    }

    /// Writes `report.json`, `report.md`, `per_landmark.csv`, `per_kappa.csv`, `pr_curve.csv`,
    /// and the plots `pr_curve.png`/`.svg` and `per_landmark.png`/`.svg` into `dir` (created if
    /// needed).
    pub fn write(&self, dir: &std::path::Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        let w =
            |name: &str, bytes: &[u8]| dihgen_format::atomic::write_atomic(&dir.join(name), bytes);
        w("report.json", self.to_json()?.as_bytes())?;
        w("report.md", self.to_markdown().as_bytes())?;
        w("per_landmark.csv", self.per_landmark_csv().as_bytes())?;
        w("per_kappa.csv", self.per_kappa_csv().as_bytes())?;
        w("pr_curve.csv", self.pr_curve_csv().as_bytes())?;
        w("pr_curve.png", &png(&plot_pr_curve(self))?)?;
        w("per_landmark.png", &png(&plot_per_landmark(self))?)?;
        w("pr_curve.svg", self.pr_curve_svg().as_bytes())?;
        w("per_landmark.svg", self.per_landmark_svg().as_bytes())?;
        Ok(())
    }

    /// The precision–recall curve (one point per τ) as SVG, with axes and legend.
    pub(crate) fn pr_curve_svg(&self) -> String {
        use crate::plot::{lines, Series, BLUE, ORANGE};
        let series = |name: &str, colour, upper: bool| Series {
            name: name.into(),
            colour,
            points: self
                .pr_curve
                .iter()
                .map(|p| {
                    let pr = if upper { p.upper } else { p.complete };
                    Some((pr.recall?, pr.precision?))
                })
                .collect(),
        };
        lines(
            "Precision-recall over the detection threshold",
            "recall",
            "precision",
            &[
                series("complete body", BLUE, false),
                series("upper body", ORANGE, true),
            ],
        )
    }

    /// Precision and recall per landmark (averaged over κ) as SVG bars.
    pub(crate) fn per_landmark_svg(&self) -> String {
        use crate::plot::{bars, Series, BLUE, ORANGE};
        let names: Vec<String> = self
            .per_landmark
            .iter()
            .map(|r| r.landmark.clone())
            .collect();
        let series = |name: &str, colour, value: fn(&LandmarkRow) -> Option<f64>| Series {
            name: name.into(),
            colour,
            points: self
                .per_landmark
                .iter()
                .enumerate()
                .map(|(i, r)| value(r).map(|v| (i as f64, v)))
                .collect(),
        };
        bars(
            "Precision and recall per landmark",
            "value",
            &names,
            &[
                series("precision", BLUE, |r| r.precision),
                series("recall", ORANGE, |r| r.recall),
            ],
        )
    }
}

const BLUE: [u8; 3] = [31, 119, 180];
const ORANGE: [u8; 3] = [255, 127, 14];

/// A white RGB canvas with a unit plot area inside margins.
struct Canvas {
    img: image::RgbImage,
    x0: f32,
    y0: f32,
    w: f32,
    h: f32,
}

impl Canvas {
    fn new(width: u32, height: u32) -> Self {
        let mut img = image::RgbImage::from_pixel(width, height, image::Rgb([255, 255, 255]));
        let (x0, y0) = (40.0, 20.0);
        let (w, h) = (width as f32 - 60.0, height as f32 - 60.0);
        // Grid every 0.1 and the frame.
        for i in 0..=10 {
            let f = i as f32 / 10.0;
            let c = if i == 0 || i == 10 {
                [0, 0, 0]
            } else {
                [220, 220, 220]
            };
            for k in 0..=(w as u32) {
                put(&mut img, x0 + k as f32, y0 + h * (1.0 - f), c);
            }
            for k in 0..=(h as u32) {
                put(&mut img, x0 + w * f, y0 + k as f32, c);
            }
        }
        Self { img, x0, y0, w, h }
    }
    /// Plot coordinates (0..1, 0..1, y up) to pixels.
    fn at(&self, u: f32, v: f32) -> (f32, f32) {
        (self.x0 + u * self.w, self.y0 + (1.0 - v) * self.h)
    }
    fn line(&mut self, a: (f32, f32), b: (f32, f32), c: [u8; 3]) {
        let n = ((b.0 - a.0).abs().max((b.1 - a.1).abs()).ceil() as usize).max(1);
        for i in 0..=n {
            let t = i as f32 / n as f32;
            let (x, y) = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            for (dx, dy) in [(0.0, 0.0), (1.0, 0.0), (0.0, 1.0), (1.0, 1.0)] {
                put(&mut self.img, x + dx - 0.5, y + dy - 0.5, c);
            }
        }
    }
    fn dot(&mut self, p: (f32, f32), c: [u8; 3]) {
        for dy in -3..=3 {
            for dx in -3..=3 {
                if dx * dx + dy * dy <= 9 {
                    put(&mut self.img, p.0 + dx as f32, p.1 + dy as f32, c);
                }
            }
        }
    }
    fn rect(&mut self, u0: f32, u1: f32, v: f32, c: [u8; 3]) {
        let (a, b) = (self.at(u0, 0.0), self.at(u1, v));
        for y in (b.1.round() as i64)..=(a.1.round() as i64) {
            for x in (a.0.round() as i64)..=(b.0.round() as i64) {
                put(&mut self.img, x as f32, y as f32, c);
            }
        }
    }
}

fn put(img: &mut image::RgbImage, x: f32, y: f32, c: [u8; 3]) {
    let (x, y) = (x.round(), y.round());
    if x >= 0.0 && y >= 0.0 && (x as u32) < img.width() && (y as u32) < img.height() {
        img.put_pixel(x as u32, y as u32, image::Rgb(c));
    }
}

fn png(img: &image::RgbImage) -> Result<Vec<u8>> {
    let mut out = std::io::Cursor::new(Vec::new());
    img.write_to(&mut out, image::ImageFormat::Png)?;
    Ok(out.into_inner())
}

/// Precision (y) against recall (x), one polyline per landmark set.
fn plot_pr_curve(r: &Report) -> image::RgbImage {
    let mut c = Canvas::new(480, 480);
    for (sel, colour) in [(0, BLUE), (1, ORANGE)] {
        let pts: Vec<(f32, f32)> = r
            .pr_curve
            .iter()
            .filter_map(|p| {
                let pr = if sel == 0 { p.complete } else { p.upper };
                Some(c.at(pr.recall? as f32, pr.precision? as f32))
            })
            .collect();
        for w in pts.windows(2) {
            c.line(w[0], w[1], colour);
        }
        for p in pts {
            c.dot(p, colour);
        }
    }
    c.img
}

/// Precision and recall bars per landmark.
fn plot_per_landmark(r: &Report) -> image::RgbImage {
    let mut c = Canvas::new(760, 360);
    let n = r.per_landmark.len().max(1) as f32;
    for (i, row) in r.per_landmark.iter().enumerate() {
        let u = i as f32 / n;
        let bw = 0.4 / n;
        if let Some(p) = row.precision {
            c.rect(u + 0.1 / n, u + 0.1 / n + bw, p as f32, BLUE);
        }
        if let Some(q) = row.recall {
            c.rect(u + 0.5 / n, u + 0.5 / n + bw, q as f32, ORANGE);
        }
    }
    c.img
}
