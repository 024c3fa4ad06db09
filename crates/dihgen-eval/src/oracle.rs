//! `dihgen eval --oracle`: the decoding's upper bound. The ground-truth maps of each evaluated
//! sample, made at the network's stride for an input of `W × H` exactly as the trainer makes
//! them, go through the same association, mapping back to the image and scoring as a
//! network's output. A network can at best reach these figures at this input size; what it
//! loses beyond them is the network's, what the oracle loses is the decoding's (the stride,
//! peak suppression, the PAF line integral, people growing from found limbs).

use std::path::Path;

use anyhow::{ensure, Context, Result};

use dihgen_data::maps::{self, MapConfig};
use dihgen_format::manifest::Dataset;

use crate::associate::{AssociationConfig, Associator, Maps};
use crate::infer::{is_evaluated, to_image, MAX_ASPECT_MISMATCH, STRIDE};
use crate::metrics::{self, EvalConfig, Report};
use crate::predictions::{PredictedPerson, Predictions};

/// The oracle's people of one sample: its labelled keypoints moved into a `width × height`
/// input, their ground-truth maps (`config`), associated and moved back to the image.
fn decode_truth(
    meta: &dihgen_types::sample::SampleMeta,
    width: u32,
    height: u32,
    config: &MapConfig,
    associator: &Associator,
) -> Result<Vec<PredictedPerson>> {
    let k = meta.intrinsics;
    let people: Vec<maps::Points> = meta
        .people
        .iter()
        .map(|p| maps::input_points(&p.keypoints, [k.width, k.height], [width, height]))
        .collect();
    let truth = maps::ground_truth(&people, width, height, config);
    let m = Maps {
        width: truth.width,
        height: truth.height,
        parts: &truth.heatmaps,
        pafs: &truth.pafs,
    };
    let footprint = |cells: usize| cells * config.stride as usize;
    let mut found = associator.run(&m, footprint(truth.width), footprint(truth.height))?;
    for person in &mut found {
        for kp in person.keypoints.iter_mut().flatten() {
            kp.x = to_image(kp.x, width, k.width);
            kp.y = to_image(kp.y, height, k.height);
        }
    }
    Ok(found)
}

/// Scores the ground-truth maps of the evaluated samples of the dataset in `data` (its test
/// fold, or all of a dataset without folds) at a `width × height` network input with the
/// paper's protocol, and writes the report files into `out` (see [`Report::write`]).
pub fn eval_oracle(data: &Path, width: u32, height: u32, out: &Path) -> Result<Report> {
    ensure!(
        width >= STRIDE && height >= STRIDE,
        "--input {width} {height}: the network input must be at least {STRIDE}×{STRIDE} pixels"
    );
    let dataset = Dataset::open(data)?;
    let config = MapConfig::default();
    let associator = Associator::new(AssociationConfig::default());
    let mut metas = Vec::new();
    let mut predictions = Predictions::default();
    for record in dataset.samples() {
        let meta = record
            .with_context(|| format!("reading dataset {}", data.display()))?
            .meta;
        if !is_evaluated(&meta) {
            continue;
        }
        let k = meta.intrinsics;
        let (a, b) = (
            k.width as f64 / k.height as f64,
            width as f64 / height as f64,
        );
        ensure!(
            (a / b - 1.0).abs() <= MAX_ASPECT_MISMATCH,
            "sample {}: its {}×{} image and the {width}×{height} input differ in aspect ratio \
             by more than {:.0} %; choose an --input of the images' shape",
            meta.key,
            k.width,
            k.height,
            MAX_ASPECT_MISMATCH * 100.0
        );
        let people = decode_truth(&meta, width, height, &config, &associator)
            .with_context(|| format!("sample {}: association", meta.key))?;
        predictions.images.insert(meta.key.clone(), people);
        metas.push(meta);
    }
    ensure!(
        !metas.is_empty(),
        "dataset {} has no samples of the test fold to evaluate",
        data.display()
    );
    let report = metrics::evaluate(&metas, &predictions, &EvalConfig::default())
        .with_context(|| format!("scoring the oracle on {}", data.display()))?;
    std::fs::create_dir_all(out).with_context(|| format!("creating {}", out.display()))?;
    predictions.write(&out.join("predictions.json"))?;
    report.write(out)?;
    Ok(report)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn input_and_image_coordinates_are_inverse() {
        use dihgen_types::sample::Keypoint;
        for v in [0.0f32, 3.25, 255.5, 511.0] {
            let kp = Keypoint {
                name: "Neck".into(),
                world: [0.0; 3],
                camera: [0.0; 3],
                pixel: [v, v * 0.5],
                visibility: 2,
            };
            let [x, y] = maps::input_points(&[kp], [512, 424], [444, 368])[0].unwrap();
            let (bx, by) = (to_image(x, 444, 512), to_image(y, 368, 424));
            assert!(
                (bx - v).abs() < 1e-4 && (by - v * 0.5).abs() < 1e-4,
                "{v}: {bx} {by}"
            );
        }
    }
}
