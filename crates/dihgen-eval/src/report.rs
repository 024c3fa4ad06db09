//! The results table of `dihgen eval --model/--compare`, laid out like the paper's Table I:
//! architecture, stages, w, parameters, FPS, AP/AR complete body, AP/AR upper body; one row per
//! model, written as Markdown (`table.md`) and JSON (`table.json`).
//!
//! Conventions of the Markdown table (the JSON holds the unrounded values): parameters in
//! millions with two decimals as in the paper ("2.84 M"); FPS (forward pass, the paper's
//! protocol, see `fps`) and end-to-end frames/s with one decimal (three significant digits below
//! 10 frames/s); AP/AR in percent with two
//! decimals; `--` for CPM's w and for a value that could not be computed; the initialisation of
//! each network from its checkpoint's training config (VGG-19 weights, a checkpoint with fewer
//! stages, or scratch).

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

use dihgen_format::atomic::write_atomic;

use crate::metrics::{md_row, pr_cells, PrecisionRecall};

/// How the FPS column was measured.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct FpsProtocol {
    /// Timed forward passes (the median is reported).
    pub frames: usize,
    /// Untimed forward passes before them.
    pub warmup: usize,
    /// Input size of the timed passes.
    pub width: u32,
    pub height: u32,
    /// Always 1 (the paper's protocol).
    pub batch: usize,
}

/// One model of the table.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TableRow {
    /// Short name: the checkpoint's folder (for `…/checkpoint.ot`) or file stem.
    pub model: String,
    pub checkpoint: String,
    /// "RPM-2S", "CPM-1S", ... (the paper's names).
    pub architecture: String,
    pub stages: usize,
    /// RPM width; `None` for CPM.
    pub width: Option<i64>,
    /// "scratch", "VGG-19 weights (<file>)" or "from <checkpoint>" (progressive training).
    pub initialisation: String,
    /// Trainable parameters.
    pub parameters: i64,
    /// Forward-pass frames/s: 1000 / median milliseconds.
    pub fps: f64,
    pub forward_median_ms: f64,
    /// Frames/s of the whole evaluation run: decoding and preprocessing, forward pass, map
    /// upsampling and association (1000 / median milliseconds per frame).
    pub end_to_end_fps: f64,
    /// Where it ran (CPU model and threads, or GPU name).
    pub device: String,
    /// Evaluated images (the dataset's test fold, or all of it).
    pub images: u64,
    pub complete: PrecisionRecall,
    pub upper: PrecisionRecall,
}

/// Table I: the FPS protocol and one row per model, in the order given.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ResultsTable {
    pub dataset: String,
    pub protocol: FpsProtocol,
    pub rows: Vec<TableRow>,
}

/// The paper's architecture name: "RPM-2S".
pub fn architecture_name(arch: &str, stages: usize) -> String {
    format!("{}-{stages}S", arch.to_uppercase())
}

/// Short label of a checkpoint path (see `TableRow::model`).
pub fn model_label(checkpoint: &Path) -> String {
    let stem = checkpoint
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_default();
    if stem == "checkpoint" {
        if let Some(dir) = checkpoint.parent().and_then(|p| p.file_name()) {
            return dir.to_string_lossy().into_owned();
        }
    }
    stem
}

fn pct(v: Option<f64>) -> String {
    v.map_or_else(|| "--".to_string(), |v| format!("{:.2}", 100.0 * v))
}

/// Frames/s with one decimal as in the paper, or three significant digits below 10 (CPU rates).
fn rate(v: f64) -> String {
    if v.is_finite() && v >= 10.0 {
        format!("{v:.1}")
    } else if v.is_finite() && v > 0.0 {
        let decimals = (2.0 - v.log10().floor()).clamp(0.0, 6.0) as usize;
        format!("{v:.decimals$}")
    } else {
        "--".to_string()
    }
}

impl ResultsTable {
    /// The table in Markdown, with the protocol and devices below it.
    pub fn to_markdown(&self) -> String {
        let p = &self.protocol;
        let mut s = format!(
            "# Results on {}\n\n\
             | Model | Architecture | Stages | w | Initialisation | N. Parameters | FPS | \
             End-to-end FPS | AP complete | AR complete | AP upper | AR upper | Images |\n\
             |---|---|---|---|---|---|---|---|---|---|---|---|---|\n",
            self.dataset
        );
        for r in &self.rows {
            let model = [
                r.model.clone(),
                r.architecture.clone(),
                r.stages.to_string(),
                r.width.map_or_else(|| "--".to_string(), |w| w.to_string()),
                r.initialisation.clone(),
                format!("{:.2} M", r.parameters as f64 / 1e6),
                rate(r.fps),
                rate(r.end_to_end_fps),
            ];
            let scores = pr_cells(&r.complete, &r.upper, pct);
            s += &md_row(
                model
                    .into_iter()
                    .chain(scores)
                    .chain([r.images.to_string()]),
            );
        }
        s += &format!(
            "\nFPS: forward pass only, median over {} frames at {}×{}, batch {}, after {} \
             warm-up passes. End-to-end FPS: median per frame of decoding, preprocessing \
             (to each checkpoint's input size), forward pass, map upsampling and association \
             over the evaluated images. AP/AR in \
             percent, averaged over κ (the paper's protocol, `report.md` of each model).\n\n",
            p.frames, p.width, p.height, p.batch, p.warmup
        );
        let mut devices: Vec<&str> = self.rows.iter().map(|r| r.device.as_str()).collect();
        devices.dedup();
        for d in devices {
            s += &format!("Device: {d}\n");
        }
        s
    }

    /// Pretty JSON of the whole table.
    pub fn to_json(&self) -> Result<String> {
        Ok(serde_json::to_string_pretty(self)? + "\n")
    }

    /// Writes `table.md` and `table.json` into `dir` (created).
    pub fn write(&self, dir: &Path) -> Result<()> {
        std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
        for (name, text) in [
            ("table.md", self.to_markdown()),
            ("table.json", self.to_json()?),
        ] {
            let path = dir.join(name);
            write_atomic(&path, text.as_bytes())
                .with_context(|| format!("writing {}", path.display()))?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn row(arch: &str, stages: usize, width: Option<i64>, params: i64) -> TableRow {
        TableRow {
            model: format!("{arch}{stages}"),
            checkpoint: format!("runs/{arch}{stages}/checkpoint.ot"),
            architecture: architecture_name(arch, stages),
            stages,
            width,
            initialisation: "scratch".into(),
            parameters: params,
            fps: 35.24,
            forward_median_ms: 1000.0 / 35.24,
            end_to_end_fps: 20.0,
            device: "CPU: Test (2 logical CPUs), libtorch 2 threads".into(),
            images: 10,
            complete: PrecisionRecall {
                precision: Some(0.65463),
                recall: Some(0.5677),
            },
            upper: PrecisionRecall {
                precision: Some(0.7486),
                recall: None,
            },
        }
    }

    #[test]
    fn markdown_follows_table_one() {
        let table = ResultsTable {
            dataset: "data/test".into(),
            protocol: FpsProtocol {
                frames: 2000,
                warmup: 20,
                width: 444,
                height: 368,
                batch: 1,
            },
            rows: vec![
                row("rpm", 2, Some(64), 2_838_242),
                row("cpm", 1, None, 8_383_217),
            ],
        };
        let md = table.to_markdown();
        assert!(
            md.contains(
                "| rpm2 | RPM-2S | 2 | 64 | scratch | 2.84 M | 35.2 | 20.0 | 65.46 | 56.77 | 74.86 | -- | 10 |"
            ),
            "{md}"
        );
        assert!(
            md.contains("| cpm1 | CPM-1S | 1 | -- | scratch | 8.38 M |"),
            "{md}"
        );
        assert!(
            md.contains("median over 2000 frames at 444×368, batch 1"),
            "{md}"
        );
        assert_eq!(md.matches("Device: ").count(), 1, "{md}");
        assert_eq!(rate(0.14893), "0.149");
        assert_eq!(rate(5.0), "5.00");
        assert_eq!(rate(0.0), "--");
        let back: ResultsTable = serde_json::from_str(&table.to_json().unwrap()).unwrap();
        assert_eq!(back, table);
    }

    #[test]
    fn labels_name_the_run_folder() {
        assert_eq!(model_label(Path::new("runs/rpm2s/checkpoint.ot")), "rpm2s");
        assert_eq!(model_label(Path::new("best.ot")), "best");
    }
}
