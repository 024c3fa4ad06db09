//! The metrics log of a training run, `<out>/metrics.jsonl`: one JSON object per iteration,
//! written by `dihgen train`, read by `dihgen plot losses` and the loss plots. A line:
//!
//! ```json
//! {"iteration":120,"loss":181.6,"stages":[[61.2,33.9],[55.8,30.7]],"lr":4e-6,
//!  "samples_per_s":9.8,"val_loss":null,"zero_loss":222.1,"grad_norm":209.2}
//! ```

use std::path::Path;

use anyhow::{Context, Result};
use serde::{Deserialize, Serialize};

/// One iteration's record.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Metrics {
    pub iteration: u64,
    pub loss: f64,
    /// Per stage: (PAF, heatmap) loss.
    pub stages: Vec<(f64, f64)>,
    pub lr: f64,
    pub samples_per_s: f64,
    pub val_loss: Option<f64>,
    /// The loss of predicting zeros everywhere on the same batch: a run that stays near it has
    /// learnt nothing yet.
    #[serde(default)]
    pub zero_loss: f64,
    /// The norm of all gradients before clipping.
    #[serde(default)]
    pub grad_norm: f64,
}

/// Reads a metrics log; an unreadable file or a line that is not a record is an error naming
/// the file and the line.
pub fn read_metrics(path: &Path) -> Result<Vec<Metrics>> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("reading the metrics log {}", path.display()))?;
    text.lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
        .map(|(n, l)| {
            serde_json::from_str(l)
                .with_context(|| format!("{} line {}: not a metrics record", path.display(), n + 1))
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_documented_line_reads_and_a_bad_line_is_named() {
        let dir = std::env::temp_dir().join(format!("dihgen-metrics-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let file = dir.join("metrics.jsonl");
        let line = r#"{"iteration":120,"loss":181.6,"stages":[[61.2,33.9],[55.8,30.7]],"lr":4e-6,"samples_per_s":9.8,"val_loss":null,"zero_loss":222.1,"grad_norm":209.2}"#;
        // Logs written before zero_loss and grad_norm existed still read.
        let old = r#"{"iteration":1,"loss":2.0,"stages":[[1.0,1.0]],"lr":1e-5,"samples_per_s":1.0,"val_loss":3.0}"#;
        std::fs::write(&file, format!("{old}\n{line}\n")).unwrap();
        let m = read_metrics(&file).unwrap();
        assert_eq!(m.len(), 2);
        assert_eq!(
            (m[0].zero_loss, m[1].iteration, m[1].zero_loss),
            (0.0, 120, 222.1)
        );
        std::fs::write(&file, format!("{line}\n{{\"iteration\": 2}}\n")).unwrap();
        let e = format!("{:#}", read_metrics(&file).unwrap_err());
        assert!(e.contains("metrics.jsonl line 2"), "{e}");
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
