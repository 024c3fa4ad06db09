//! Valid ranges of numeric settings. Values that parse but make no physical sense — NaN or an
//! infinity, a camera below the floor, a focal length of 1e-30, a scale of 1e30 — are refused
//! when a configuration is read, with the key, the value and the range, instead of producing
//! samples that are silently wrong.

use std::fmt::Debug;

use anyhow::{ensure, Result};

use crate::camera::Intrinsics;

/// Largest accepted image side, pixels (the largest render size).
pub const MAX_IMAGE_SIDE: u32 = 8192;

/// Horizontal and vertical fields of view that a depth camera may have, degrees: from a 1°
/// telephoto to a 170° fisheye, which bounds fx and fy for a given image size.
pub const FIELD_OF_VIEW_DEG: [f64; 2] = [1.0, 170.0];

/// The valid range of one numeric setting: its key as written in the config files, the bounds
/// (inclusive) and the unit. [`RANGES`] lists them all; docs/config.md shows each (a test keeps
/// the two equal).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Range {
    pub key: &'static str,
    pub lo: f64,
    pub hi: f64,
    pub unit: &'static str,
}

impl Range {
    const fn new(key: &'static str, lo: f64, hi: f64, unit: &'static str) -> Self {
        Self { key, lo, hi, unit }
    }

    /// Checks one value of this setting (see [`check`]).
    pub fn check<T: Into<f64> + Debug + Copy>(&self, value: T) -> Result<()> {
        check(self.key, value, self.lo, self.hi, self.unit)
    }

    /// Checks a `[min, max]` value of this setting (see [`check_span`]).
    pub fn check_span<T: Into<f64> + Debug + Copy>(&self, span: [T; 2]) -> Result<()> {
        check_span(self.key, span, self.lo, self.hi, self.unit)
    }
}

/// `camera.zone_radius`: radius of the recording zone around the character.
pub const CAMERA_ZONE_RADIUS: Range = Range::new("camera.zone_radius", 0.1, 50.0, "m");
/// `camera.height`: above the floor, below any ceiling a depth camera is mounted under.
pub const CAMERA_HEIGHT: Range = Range::new("camera.height", 0.05, 5.0, "m");
/// `labels.visibility_tolerance`.
pub const LABELS_VISIBILITY_TOLERANCE: Range =
    Range::new("labels.visibility_tolerance", 0.0, 1.0, "m");
/// `labels.min_person_height_px`: at most the largest image side.
pub const LABELS_MIN_PERSON_HEIGHT_PX: Range = Range::new(
    "labels.min_person_height_px",
    0.0,
    MAX_IMAGE_SIDE as f64,
    "px",
);
/// `framing.head_outside_fraction`.
pub const FRAMING_HEAD_OUTSIDE_FRACTION: Range =
    Range::new("framing.head_outside_fraction", 0.0, 1.0, "");
/// `poses.threshold`.
pub const POSES_THRESHOLD: Range = Range::new("poses.threshold", 0.0, 1.0, "m");
/// `poses.mirror_probability`.
pub const POSES_MIRROR_PROBABILITY: Range = Range::new("poses.mirror_probability", 0.0, 1.0, "");
/// `people_separation`.
pub const PEOPLE_SEPARATION: Range = Range::new("people_separation", 0.0, 10.0, "m");
/// `backgrounds.margin`.
pub const BACKGROUNDS_MARGIN: Range = Range::new("backgrounds.margin", 0.0, 5.0, "m");
/// `pipeline.margin`.
pub const PIPELINE_MARGIN: Range = Range::new("pipeline.margin", 0.0, 5.0, "m");
/// `pipeline.visibility_tolerance`.
pub const PIPELINE_VISIBILITY_TOLERANCE: Range =
    Range::new("pipeline.visibility_tolerance", 0.0, 1.0, "m");
/// `pipeline.augment.pixel_dropout`.
pub const AUGMENT_PIXEL_DROPOUT: Range = Range::new("pipeline.augment.pixel_dropout", 0.0, 1.0, "");
/// `pipeline.augment.rotation_probability`.
pub const AUGMENT_ROTATION_PROBABILITY: Range =
    Range::new("pipeline.augment.rotation_probability", 0.0, 1.0, "");
/// `pipeline.augment.rotation_max_deg`.
pub const AUGMENT_ROTATION_MAX_DEG: Range =
    Range::new("pipeline.augment.rotation_max_deg", 0.0, 180.0, "°");
/// `pipeline.augment.scale`: a quarter to four times the rendered size; beyond that people
/// shrink to a few pixels or the intrinsics leave any real camera's.
pub const AUGMENT_SCALE: Range = Range::new("pipeline.augment.scale", 0.25, 4.0, "");
/// `pipeline.augment.flip_probability`.
pub const AUGMENT_FLIP_PROBABILITY: Range =
    Range::new("pipeline.augment.flip_probability", 0.0, 1.0, "");
/// `lr` (training): SGD learning rate.
pub const LR: Range = Range::new("lr", 0.0, 1.0, "");
/// `clip_grad_norm` (training): the gradient norm above which gradients are scaled down (0: off).
pub const CLIP_GRAD_NORM: Range = Range::new("clip_grad_norm", 0.0, 1e9, "");
/// `momentum` (training).
pub const MOMENTUM: Range = Range::new("momentum", 0.0, 0.999, "");
/// `weight_decay` (training).
pub const WEIGHT_DECAY: Range = Range::new("weight_decay", 0.0, 1.0, "");
/// `max_depth_m` (training): depth normalisation range.
pub const MAX_DEPTH_M: Range = Range::new("max_depth_m", 0.5, 20.0, "m");
/// `maps.sigma` (training): part map Gaussian width.
pub const MAPS_SIGMA: Range = Range::new("maps.sigma", 0.1, 64.0, "map cells");
/// `maps.paf_distance` (training): PAF half-width.
pub const MAPS_PAF_DISTANCE: Range = Range::new("maps.paf_distance", 0.1, 64.0, "map cells");

/// Every numeric setting's range, in the order of docs/config.md. (Intrinsics are checked by
/// field of view, [`check_intrinsics`]; counts and sizes by their own rules.)
pub const RANGES: [Range; 23] = [
    CAMERA_ZONE_RADIUS,
    CAMERA_HEIGHT,
    LABELS_VISIBILITY_TOLERANCE,
    LABELS_MIN_PERSON_HEIGHT_PX,
    FRAMING_HEAD_OUTSIDE_FRACTION,
    POSES_THRESHOLD,
    POSES_MIRROR_PROBABILITY,
    PEOPLE_SEPARATION,
    BACKGROUNDS_MARGIN,
    PIPELINE_MARGIN,
    PIPELINE_VISIBILITY_TOLERANCE,
    AUGMENT_PIXEL_DROPOUT,
    AUGMENT_ROTATION_PROBABILITY,
    AUGMENT_ROTATION_MAX_DEG,
    AUGMENT_SCALE,
    AUGMENT_FLIP_PROBABILITY,
    LR,
    CLIP_GRAD_NORM,
    MOMENTUM,
    WEIGHT_DECAY,
    MAX_DEPTH_M,
    MAPS_SIGMA,
    MAPS_PAF_DISTANCE,
];

/// Checks that setting `key` is a finite `value` within `[lo, hi]` (inclusive), in `unit`.
/// The value is printed as written (`1e-30`, `NaN`).
pub fn check<T: Into<f64> + Debug + Copy>(
    key: &str,
    value: T,
    lo: f64,
    hi: f64,
    unit: &str,
) -> Result<()> {
    let v: f64 = value.into();
    ensure!(
        v.is_finite() && v >= lo && v <= hi,
        "{key} must be a number in [{lo}, {hi}]{}{unit}, got {value:?}",
        if unit.is_empty() { "" } else { " " }
    );
    Ok(())
}

/// Checks a `[min, max]` range setting: both ends within `[lo, hi]` and `min ≤ max`.
pub fn check_span<T: Into<f64> + Debug + Copy>(
    key: &str,
    span: [T; 2],
    lo: f64,
    hi: f64,
    unit: &str,
) -> Result<()> {
    check(&format!("{key}[0]"), span[0], lo, hi, unit)?;
    check(&format!("{key}[1]"), span[1], lo, hi, unit)?;
    ensure!(
        span[0].into() <= span[1].into(),
        "{key} must be [min, max] with min <= max, got {span:?}"
    );
    Ok(())
}

/// Checks intrinsics named `key`: the image within 1..=[`MAX_IMAGE_SIDE`] pixels a side, focal
/// lengths that give a field of view within [`FIELD_OF_VIEW_DEG`], the principal point inside
/// the image.
pub fn check_intrinsics(key: &str, k: &Intrinsics) -> Result<()> {
    ensure!(
        (1..=MAX_IMAGE_SIDE).contains(&k.width) && (1..=MAX_IMAGE_SIDE).contains(&k.height),
        "{key} width and height must be in 1..={MAX_IMAGE_SIDE} pixels, got {}×{}",
        k.width,
        k.height
    );
    for (name, f, side) in [("fx", k.fx, k.width), ("fy", k.fy, k.height)] {
        let (lo, hi) = focal_range(side);
        check(&format!("{key}.{name}"), f, lo, hi, "px")?;
    }
    check(&format!("{key}.cx"), k.cx, 0.0, k.width as f64, "px")?;
    check(
        &format!("{key}.cy"),
        k.cy as f64,
        0.0,
        k.height as f64,
        "px",
    )?;
    Ok(())
}

/// The focal lengths (pixels) that give an image side of `side` pixels a field of view within
/// [`FIELD_OF_VIEW_DEG`], rounded outward to 0.01 px.
fn focal_range(side: u32) -> (f64, f64) {
    let f = |fov: f64| side as f64 / (2.0 * (fov.to_radians() / 2.0).tan());
    let [narrow, wide] = FIELD_OF_VIEW_DEG;
    (
        (f(wide) * 100.0).floor() / 100.0,
        (f(narrow) * 100.0).ceil() / 100.0,
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn values_outside_their_range_and_non_finite_ones_are_refused_by_name() {
        assert!(check("a.b", 0.5, 0.0, 1.0, "m").is_ok());
        assert!(check("a.b", 1.0, 0.0, 1.0, "m").is_ok());
        for bad in [f64::NAN, f64::INFINITY, -1e-9, 1.0 + 1e-9, 1e30] {
            let e = check("a.b", bad, 0.0, 1.0, "m").unwrap_err().to_string();
            assert!(e.contains("a.b") && e.contains("[0, 1] m"), "{e}");
        }
        let e = check_span("c", [2.0, 1.0], 0.0, 5.0, "m").unwrap_err();
        assert!(e.to_string().contains("min <= max"), "{e}");
        let e = check_span("c", [-5.0, -1.0], 0.05, 5.0, "m").unwrap_err();
        assert!(e.to_string().contains("c[0]"), "{e}");
    }

    #[test]
    fn intrinsics_need_a_field_of_view_between_1_and_170_degrees() {
        check_intrinsics("intrinsics", &Intrinsics::kinect_v2()).unwrap();
        check_intrinsics("intrinsics", &Intrinsics::kinect_v1()).unwrap();
        // 512 px wide: fx from 512 / (2 tan 85°) ≈ 22.4 to 512 / (2 tan 0.5°) ≈ 29,335.
        let (lo, hi) = focal_range(512);
        assert!(
            (lo - 22.39).abs() < 0.01 && (hi - 29335.1).abs() < 1.0,
            "{lo} {hi}"
        );
        for (fx, cx) in [
            (1e-30, 255.5),
            (1e9, 255.5),
            (365.0, -1.0),
            (365.0, f32::NAN),
        ] {
            let k = Intrinsics {
                fx,
                cx,
                ..Intrinsics::kinect_v2()
            };
            assert!(check_intrinsics("intrinsics", &k).is_err(), "{k:?}");
        }
        let big = Intrinsics {
            width: 8193,
            ..Intrinsics::kinect_v2()
        };
        assert!(check_intrinsics("intrinsics", &big).is_err());
    }
}
