//! Ground-truth maps at the network's output stride: part confidence maps (one Gaussian peak per
//! annotated keypoint, maximum over people) and part affinity fields (the unit vector along each
//! limb near its segment, averaged over the people overlapping a cell).
//!
//! Plain Rust, shared by the trainer and the evaluator. Output cell `(u, v)` covers input pixels
//! `stride·u .. stride·u + stride − 1`, so its centre is input pixel `stride·u + (stride − 1)/2`
//! (pixel convention: the centre of the top-left pixel is (0, 0)). Distances are measured in
//! output cells.

use dihgen_types::camera::in_image;
use dihgen_types::label::{KEYPOINTS, LIMBS};
use dihgen_types::sample::{Keypoint, Person};

/// Number of part confidence maps (one per keypoint).
pub const HEATMAPS: usize = KEYPOINTS.len();
/// Number of part affinity field channels (x and y for each limb).
pub const PAFS: usize = 2 * LIMBS.len();

/// Keypoints of one person in input-image pixels; `None` where not annotated in the image.
pub type Points = [Option<[f32; 2]>; HEATMAPS];

/// Shape of the ground truth.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MapConfig {
    /// Output stride of the network (input pixels per output cell).
    pub stride: u32,
    /// σ of the peaks `exp(−d²/σ)`, `d` in output cells.
    pub sigma: f32,
    /// Half width of a limb's affinity field: cells within this distance (output cells) of the
    /// limb segment carry the limb's direction.
    pub paf_distance: f32,
}

impl Default for MapConfig {
    fn default() -> Self {
        Self {
            stride: 8,
            sigma: 1.5,
            paf_distance: 1.0,
        }
    }
}

/// Ground-truth maps of one sample, channel-major (`[channel][row][column]`).
#[derive(Debug, Clone, PartialEq)]
pub struct GroundTruth {
    pub width: usize,
    pub height: usize,
    /// `HEATMAPS × height × width` part confidence maps in [0, 1].
    pub heatmaps: Vec<f32>,
    /// `PAFS × height × width` part affinity fields: channel `2l` is x, `2l + 1` is y of limb `l`.
    pub pafs: Vec<f32>,
}

impl GroundTruth {
    /// Value of part confidence map `k` at cell (`x`, `y`).
    pub fn heatmap(&self, k: usize, x: usize, y: usize) -> f32 {
        self.heatmaps[(k * self.height + y) * self.width + x]
    }

    /// Affinity vector of limb `l` at cell (`x`, `y`).
    pub fn paf(&self, l: usize, x: usize, y: usize) -> [f32; 2] {
        let at = |c: usize| self.pafs[(c * self.height + y) * self.width + x];
        [at(2 * l), at(2 * l + 1)]
    }
}

/// The annotated keypoints of a person: visible and occluded ones count, those outside the image
/// (visibility 0) do not.
pub fn person_points(person: &Person) -> Points {
    let mut points = [None; HEATMAPS];
    for (slot, k) in points.iter_mut().zip(&person.keypoints) {
        if k.visibility > 0 && k.pixel.iter().all(|c| c.is_finite()) {
            *slot = Some(k.pixel);
        }
    }
    points
}

/// The annotated keypoints of a person (as [`person_points`]) moved from an image of
/// `from = [width, height]` pixels into a network input of `to` pixels by the pixel-centre
/// scaling `u' = (u + 0.5) · W' / W − 0.5`: where the trainer's ground truth puts them.
pub fn input_points(keypoints: &[Keypoint], from: [u32; 2], to: [u32; 2]) -> Points {
    let (sx, sy) = (to[0] as f32 / from[0] as f32, to[1] as f32 / from[1] as f32);
    let mut points = [None; HEATMAPS];
    for (slot, k) in points.iter_mut().zip(keypoints) {
        if k.visibility > 0 && k.pixel.iter().all(|c| c.is_finite()) {
            *slot = Some([(k.pixel[0] + 0.5) * sx - 0.5, (k.pixel[1] + 0.5) * sy - 0.5]);
        }
    }
    points
}

/// Output map size of a network with `stride` for an input of `width × height` (rounding down,
/// as PyTorch's pooling does).
pub fn output_size(width: u32, height: u32, stride: u32) -> (usize, usize) {
    ((width / stride) as usize, (height / stride) as usize)
}

/// Ground truth of `people` (keypoints in the pixels of an `input_width × input_height` image);
/// keypoints outside that image are left out, and so are limbs with a missing end.
pub fn ground_truth(
    people: &[Points],
    input_width: u32,
    input_height: u32,
    config: &MapConfig,
) -> GroundTruth {
    let (w, h) = output_size(input_width, input_height, config.stride);
    let mut heatmaps = vec![0f32; HEATMAPS * w * h];
    let mut pafs = vec![0f32; PAFS * w * h];
    ground_truth_into(
        people,
        input_width,
        input_height,
        config,
        &mut heatmaps,
        &mut pafs,
    );
    GroundTruth {
        width: w,
        height: h,
        heatmaps,
        pafs,
    }
}

/// As [`ground_truth`], writing the maps into `heatmaps` (`HEATMAPS × h × w`) and `pafs`
/// (`PAFS × h × w`), e.g. straight into a batch; only cells near the people are visited.
pub(crate) fn ground_truth_into(
    people: &[Points],
    input_width: u32,
    input_height: u32,
    config: &MapConfig,
    heatmaps: &mut [f32],
    pafs: &mut [f32],
) {
    let (w, h) = output_size(input_width, input_height, config.stride);
    assert!(
        heatmaps.len() == HEATMAPS * w * h && pafs.len() == PAFS * w * h,
        "ground_truth_into: map buffers must be {HEATMAPS} and {PAFS} maps of {w}×{h}"
    );
    heatmaps.fill(0.0);
    pafs.fill(0.0);
    let s = config.stride as f32;
    let inside = |p: [f32; 2]| in_image(p, input_width, input_height);
    // Keypoints in output-cell coordinates.
    let cells: Vec<[Option<[f32; 2]>; HEATMAPS]> = people
        .iter()
        .map(|pts| {
            pts.map(|p| {
                p.filter(|&p| inside(p))
                    .map(|p| [(p[0] - (s - 1.0) / 2.0) / s, (p[1] - (s - 1.0) / 2.0) / s])
            })
        })
        .collect();

    // Beyond this distance the peak is below 1e-6 of its height; skip those cells.
    let reach = (config.sigma * 6.0_f32 * std::f32::consts::LN_10).sqrt();
    for person in &cells {
        for (k, p) in person.iter().enumerate() {
            let Some([px, py]) = *p else { continue };
            let map = &mut heatmaps[k * w * h..(k + 1) * w * h];
            let (x0, x1) = span(px, reach, w);
            let (y0, y1) = span(py, reach, h);
            for y in y0..y1 {
                for x in x0..x1 {
                    let d2 = (x as f32 - px).powi(2) + (y as f32 - py).powi(2);
                    let v = (-d2 / config.sigma).exp();
                    let cell = &mut map[y * w + x];
                    *cell = cell.max(v);
                }
            }
        }
    }

    let mut count = vec![0u32; w * h];
    for (l, &(a, b)) in LIMBS.iter().enumerate() {
        count.fill(0);
        let (xs, ys) = pafs[2 * l * w * h..(2 * l + 2) * w * h].split_at_mut(w * h);
        for person in &cells {
            let (Some(pa), Some(pb)) = (person[a], person[b]) else {
                continue;
            };
            let (dx, dy) = (pb[0] - pa[0], pb[1] - pa[1]);
            let len = (dx * dx + dy * dy).sqrt();
            if len < 1e-6 {
                continue;
            }
            let (ux, uy) = (dx / len, dy / len);
            let r = config.paf_distance;
            let (x0, x1) = span_between(pa[0], pb[0], r, w);
            let (y0, y1) = span_between(pa[1], pb[1], r, h);
            for y in y0..y1 {
                for x in x0..x1 {
                    let (qx, qy) = (x as f32 - pa[0], y as f32 - pa[1]);
                    let t = (qx * ux + qy * uy).clamp(0.0, len);
                    let d2 = (qx - t * ux).powi(2) + (qy - t * uy).powi(2);
                    if d2 <= r * r {
                        let i = y * w + x;
                        xs[i] += ux;
                        ys[i] += uy;
                        count[i] += 1;
                    }
                }
            }
        }
        for (i, &c) in count.iter().enumerate() {
            if c > 1 {
                xs[i] /= c as f32;
                ys[i] /= c as f32;
            }
        }
    }
}

/// Cell range `[lo, hi)` within `reach` of `c`, clipped to `0..n`.
fn span(c: f32, reach: f32, n: usize) -> (usize, usize) {
    span_between(c, c, reach, n)
}

/// Cell range `[lo, hi)` within `reach` of the interval between `a` and `b`, clipped to `0..n`.
fn span_between(a: f32, b: f32, reach: f32, n: usize) -> (usize, usize) {
    let lo = (a.min(b) - reach).ceil().max(0.0);
    let hi = (a.max(b) + reach).floor() + 1.0;
    let hi = hi.clamp(0.0, n as f32);
    (lo.min(hi) as usize, hi as usize)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Neck at cell (10, 5), Head at cell (10, 2): limb 0 (Neck→Head) points up.
    fn skeleton() -> Points {
        let mut p = [None; HEATMAPS];
        let px = |c: f32| c * 8.0 + 3.5;
        p[0] = Some([px(10.0), px(5.0)]);
        p[1] = Some([px(10.0), px(2.0)]);
        p[3] = Some([px(14.0), px(9.0)]);
        p
    }

    #[test]
    fn peak_at_the_keypoint_and_zero_far_away() {
        let gt = ground_truth(&[skeleton()], 160, 96, &MapConfig::default());
        assert_eq!((gt.width, gt.height), (20, 12));
        assert!((gt.heatmap(0, 10, 5) - 1.0).abs() < 1e-6);
        let e = (-1.0f32 / 1.5).exp();
        assert!((gt.heatmap(0, 11, 5) - e).abs() < 1e-6);
        assert!((gt.heatmap(0, 10, 4) - e).abs() < 1e-6);
        assert_eq!(gt.heatmap(0, 0, 0), 0.0);
        assert_eq!(gt.heatmap(0, 19, 11), 0.0);
        // Keypoints that are absent give empty maps.
        assert!((0..gt.width * gt.height).all(|i| gt.heatmaps[2 * 240 + i] == 0.0));
        // The argmax of each present map is its keypoint.
        for (k, cell) in [(0, (10, 5)), (1, (10, 2)), (3, (14, 9))] {
            let map = &gt.heatmaps[k * 240..(k + 1) * 240];
            let best = (0..240).max_by(|&a, &b| map[a].total_cmp(&map[b])).unwrap();
            assert_eq!((best % 20, best / 20), cell, "keypoint {k}");
        }
    }

    #[test]
    fn paf_points_along_the_limb_near_it_and_is_zero_elsewhere() {
        let gt = ground_truth(&[skeleton()], 160, 96, &MapConfig::default());
        for y in 2..=5 {
            assert_eq!(gt.paf(0, 10, y), [0.0, -1.0], "on the limb at row {y}");
            assert_eq!(gt.paf(0, 11, y), [0.0, -1.0], "one cell beside it");
            assert_eq!(gt.paf(0, 12, y), [0.0, 0.0], "two cells beside it");
        }
        assert_eq!(gt.paf(0, 10, 8), [0.0, 0.0]);
        // Limb 2 (Neck→LeftHip) goes from (10, 5) to (14, 9): direction (1, 1)/√2.
        let d = std::f32::consts::FRAC_1_SQRT_2;
        let v = gt.paf(2, 12, 7);
        assert!((v[0] - d).abs() < 1e-6 && (v[1] - d).abs() < 1e-6);
        // Limbs with a missing end are left out.
        assert!(gt.pafs[2 * 3 * 240..].iter().all(|&v| v == 0.0));
        let total: f32 = gt.pafs.iter().map(|v| v.abs()).sum();
        assert!(total > 0.0);
    }

    #[test]
    fn overlapping_people_average_pafs_and_take_the_max_of_peaks() {
        let a = skeleton();
        let mut b = [None; HEATMAPS];
        // A second Neck→Head limb crossing the first one at (10, 3), pointing right.
        b[0] = Some([7.0 * 8.0 + 3.5, 3.0 * 8.0 + 3.5]);
        b[1] = Some([13.0 * 8.0 + 3.5, 3.0 * 8.0 + 3.5]);
        let gt = ground_truth(&[a, b], 160, 96, &MapConfig::default());
        let v = gt.paf(0, 10, 3);
        assert!(
            (v[0] - 0.5).abs() < 1e-6 && (v[1] + 0.5).abs() < 1e-6,
            "{v:?}"
        );
        assert_eq!(gt.paf(0, 7, 3), [1.0, 0.0]);
        assert!((gt.heatmap(0, 10, 5) - 1.0).abs() < 1e-6);
        assert!((gt.heatmap(0, 7, 3) - 1.0).abs() < 1e-6);
    }

    #[test]
    fn keypoints_outside_the_image_are_left_out() {
        let mut p = skeleton();
        p[1] = Some([-20.0, 10.0]);
        let gt = ground_truth(&[p], 160, 96, &MapConfig::default());
        assert!(gt.heatmaps[240..480].iter().all(|&v| v == 0.0));
        assert!(gt.pafs[..480].iter().all(|&v| v == 0.0));
        assert_eq!(output_size(444, 368, 8), (55, 46));
    }
}
