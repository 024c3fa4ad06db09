//! Multi-person poses from part confidence maps and part affinity fields (Cao et al., CVPR 2017).
//!
//! Input: 17 part confidence maps (`label::KEYPOINTS` order) and 32 part affinity field channels
//! (limb `l` of `label::LIMBS` is channels `2l` = x and `2l + 1` = y of the unit vector pointing
//! from the limb's first to its second keypoint), channel-major, at the network's resolution.
//!
//! 1. **Upsampling.** Maps are upsampled bilinearly to the input size with the pixel-centre
//!    convention of OpenCV `resize` and PyTorch `interpolate(align_corners = false)`: input pixel
//!    `x` reads map coordinate `(x + 0.5) · w_map / w_in − 0.5`, clamped to the map. Part maps are
//!    upsampled in full (rows whose source rows are all ≤ τ are left at 0: a bilinear value never
//!    exceeds its sources, so this changes no peak). Affinity fields are read from the same
//!    bilinear field at each line-integral sample point, which is the upsampled field without
//!    materialising 32 full-size channels.
//! 2. **Peaks.** A part candidate is an input pixel above τ (`peak_threshold`) that is a maximum
//!    of its 3×3 neighbourhood (plateaus keep their first pixel in raster order); candidates closer
//!    than `nms_radius` to a stronger one of the same part are suppressed.
//! 3. **Limbs.** For each limb and each candidate pair (a, b), the field is sampled at
//!    `paf_samples` evenly spaced points from a to b (both ends included) and projected on the unit
//!    vector a→b. The connection score is the mean projection plus
//!    `min(length_penalty · H / |ab| − 1, 0)` (H = input height), which penalises connections
//!    longer than `length_penalty · H`. A pair is kept when at least `min_sample_fraction` of the
//!    samples exceed `paf_sample_threshold` and the score is positive. Pairs are then taken
//!    greedily by decreasing score, each candidate used at most once per limb.
//! 4. **Assembly.** Limbs are processed in `label::LIMBS` order (a tree rooted at the neck). A
//!    connection extends the person that holds one of its ends (if that person's slot for the other
//!    end is free), merges two people that hold its ends when their parts are disjoint, or starts a
//!    new person. A part candidate belongs to at most one person and each person has at most one
//!    candidate per part. People with fewer than `min_parts` parts are dropped.
//!
//! People are returned by decreasing score (sum of their part and connection scores).

use crate::label::LIMBS;
use crate::predictions::{PredictedKeypoint, PredictedPerson};

/// Number of part confidence maps.
pub const PART_CHANNELS: usize = 17;
/// Number of part affinity field channels (x, y per limb).
pub const PAF_CHANNELS: usize = 2 * LIMBS.len();

/// Parameters of peak finding and association.
#[derive(Debug, Clone, PartialEq)]
pub struct AssociationConfig {
    /// τ: minimum part-map value of a candidate.
    pub peak_threshold: f32,
    /// Candidates closer than this (input pixels) to a stronger candidate are suppressed.
    pub nms_radius: f32,
    /// Line-integral sample points per candidate pair (≥ 2).
    pub paf_samples: usize,
    /// A sample counts as supporting when its projection exceeds this.
    pub paf_sample_threshold: f32,
    /// Fraction of supporting samples a connection needs.
    pub min_sample_fraction: f32,
    /// Connections longer than this fraction of the input height are penalised.
    pub length_penalty: f32,
    /// People with fewer parts are dropped.
    pub min_parts: usize,
}

impl Default for AssociationConfig {
    fn default() -> Self {
        Self {
            peak_threshold: 0.1,
            nms_radius: 4.0,
            paf_samples: 10,
            paf_sample_threshold: 0.05,
            min_sample_fraction: 0.8,
            length_penalty: 0.5,
            min_parts: 4,
        }
    }
}

/// Network output maps, channel-major (`channel · height · width + y · width + x`).
#[derive(Debug, Clone, Copy)]
pub struct Maps<'a> {
    pub width: usize,
    pub height: usize,
    /// `PART_CHANNELS` part confidence maps.
    pub parts: &'a [f32],
    /// `PAF_CHANNELS` part affinity field channels.
    pub pafs: &'a [f32],
}

/// A part candidate in input pixels.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    pub x: f32,
    pub y: f32,
    pub score: f32,
}

/// Source index pair and weight of the second for each destination coordinate.
fn axis_weights(src: usize, dst: usize) -> Vec<(usize, usize, f32)> {
    let scale = src as f32 / dst as f32;
    (0..dst)
        .map(|d| {
            let s = ((d as f32 + 0.5) * scale - 0.5).clamp(0.0, (src - 1) as f32);
            let i0 = s.floor() as usize;
            let i1 = (i0 + 1).min(src - 1);
            (i0, i1, s - i0 as f32)
        })
        .collect()
}

/// Bilinear upsampling of one channel (`sw × sh` → `dw × dh`), convention as in the module doc.
pub fn upsample_bilinear(src: &[f32], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<f32> {
    let mut out = vec![0.0; dw * dh];
    let mut rows = vec![0.0; sh * dw];
    upsample_into(
        src,
        sw,
        sh,
        &axis_weights(sw, dw),
        &axis_weights(sh, dh),
        f32::NEG_INFINITY,
        &mut rows,
        &mut out,
    );
    out
}

/// Upsamples into `out`, skipping work where it cannot matter: destination rows whose two source
/// rows are all ≤ `skip_below` are set to 0 (bilinear values never exceed their sources). Returns
/// which destination rows were computed.
#[allow(clippy::too_many_arguments)]
fn upsample_into(
    src: &[f32],
    sw: usize,
    sh: usize,
    xw: &[(usize, usize, f32)],
    yw: &[(usize, usize, f32)],
    skip_below: f32,
    rows: &mut [f32],
    out: &mut [f32],
) -> Vec<bool> {
    let dw = xw.len();
    let hot: Vec<bool> = (0..sh)
        .map(|y| src[y * sw..(y + 1) * sw].iter().any(|&v| v > skip_below))
        .collect();
    // A source row is interpolated when it or a neighbour is hot (destination rows mix two
    // adjacent source rows).
    for y in 0..sh {
        let needed = hot[y] || (y > 0 && hot[y - 1]) || (y + 1 < sh && hot[y + 1]);
        if !needed {
            continue;
        }
        let s = &src[y * sw..(y + 1) * sw];
        for (o, &(i0, i1, t)) in rows[y * dw..(y + 1) * dw].iter_mut().zip(xw) {
            *o = s[i0] + (s[i1] - s[i0]) * t;
        }
    }
    let mut computed = vec![false; yw.len()];
    for (dy, &(j0, j1, t)) in yw.iter().enumerate() {
        let o = &mut out[dy * dw..(dy + 1) * dw];
        if !hot[j0] && !hot[j1] {
            o.fill(0.0);
            continue;
        }
        computed[dy] = true;
        let (r0, r1) = (&rows[j0 * dw..(j0 + 1) * dw], &rows[j1 * dw..(j1 + 1) * dw]);
        for ((o, &a), &b) in o.iter_mut().zip(r0).zip(r1) {
            *o = a + (b - a) * t;
        }
    }
    computed
}

/// Part candidates of one full-resolution map (`w × h`), strongest first.
pub fn find_peaks(map: &[f32], w: usize, h: usize, config: &AssociationConfig) -> Vec<Peak> {
    find_peaks_rows(map, w, h, None, config)
}

fn find_peaks_rows(
    map: &[f32],
    w: usize,
    h: usize,
    active: Option<&[bool]>,
    config: &AssociationConfig,
) -> Vec<Peak> {
    let tau = config.peak_threshold;
    let mut peaks = Vec::new();
    for y in 0..h {
        if active.is_some_and(|a| !a[y]) {
            continue;
        }
        let row = &map[y * w..(y + 1) * w];
        for x in 0..w {
            let v = row[x];
            if v <= tau {
                continue;
            }
            let mut is_max = true;
            'n: for dy in -1i32..=1 {
                let yy = y as i32 + dy;
                if yy < 0 || yy >= h as i32 {
                    continue;
                }
                for dx in -1i32..=1 {
                    let xx = x as i32 + dx;
                    if (dx == 0 && dy == 0) || xx < 0 || xx >= w as i32 {
                        continue;
                    }
                    let n = map[yy as usize * w + xx as usize];
                    // Earlier pixels in raster order win ties.
                    let earlier = dy < 0 || (dy == 0 && dx < 0);
                    if n > v || (earlier && n == v) {
                        is_max = false;
                        break 'n;
                    }
                }
            }
            if is_max {
                peaks.push(Peak {
                    x: x as f32,
                    y: y as f32,
                    score: v,
                });
            }
        }
    }
    // Stable sort keeps raster order among equal scores.
    peaks.sort_by(|a, b| b.score.total_cmp(&a.score));
    let r2 = config.nms_radius * config.nms_radius;
    let mut kept: Vec<Peak> = Vec::with_capacity(peaks.len());
    for p in peaks {
        if kept
            .iter()
            .all(|k| (k.x - p.x).powi(2) + (k.y - p.y).powi(2) >= r2)
        {
            kept.push(p);
        }
    }
    kept
}

/// Bilinear read of a low-resolution channel at an input-pixel position.
#[inline]
fn sample(ch: &[f32], mw: usize, mh: usize, sx: f32, sy: f32, x: f32, y: f32) -> f32 {
    let u = ((x + 0.5) * sx - 0.5).clamp(0.0, (mw - 1) as f32);
    let v = ((y + 0.5) * sy - 0.5).clamp(0.0, (mh - 1) as f32);
    let (i0, j0) = (u as usize, v as usize);
    let (i1, j1) = ((i0 + 1).min(mw - 1), (j0 + 1).min(mh - 1));
    let (tu, tv) = (u - i0 as f32, v - j0 as f32);
    let a = ch[j0 * mw + i0] + (ch[j0 * mw + i1] - ch[j0 * mw + i0]) * tu;
    let b = ch[j1 * mw + i0] + (ch[j1 * mw + i1] - ch[j1 * mw + i0]) * tu;
    a + (b - a) * tv
}

/// Reusable peak finding and association (keeps its scratch buffers between frames).
#[derive(Debug, Clone, Default)]
pub struct Associator {
    pub config: AssociationConfig,
    rows: Vec<f32>,
    full: Vec<f32>,
}

impl Associator {
    pub fn new(config: AssociationConfig) -> Self {
        Self {
            config,
            ..Self::default()
        }
    }

    /// Part candidates of every part, at the input size `(iw, ih)`.
    pub fn peaks(&mut self, maps: &Maps, iw: usize, ih: usize) -> Vec<Vec<Peak>> {
        let (mw, mh) = (maps.width, maps.height);
        let xw = axis_weights(mw, iw);
        let yw = axis_weights(mh, ih);
        self.rows.resize(mh * iw, 0.0);
        self.full.resize(iw * ih, 0.0);
        let tau = self.config.peak_threshold;
        (0..PART_CHANNELS)
            .map(|c| {
                let ch = &maps.parts[c * mw * mh..(c + 1) * mw * mh];
                if ch.iter().all(|&v| v <= tau) {
                    return Vec::new();
                }
                let active =
                    upsample_into(ch, mw, mh, &xw, &yw, tau, &mut self.rows, &mut self.full);
                find_peaks_rows(&self.full, iw, ih, Some(&active), &self.config)
            })
            .collect()
    }

    /// People in a frame whose input image is `iw × ih` pixels.
    ///
    /// # Panics
    /// If the map slices do not hold `PART_CHANNELS` / `PAF_CHANNELS` channels of the given size.
    pub fn run(&mut self, maps: &Maps, iw: usize, ih: usize) -> Vec<PredictedPerson> {
        let (mw, mh) = (maps.width, maps.height);
        assert_eq!(maps.parts.len(), PART_CHANNELS * mw * mh, "part map size");
        assert_eq!(maps.pafs.len(), PAF_CHANNELS * mw * mh, "affinity field size");
        let peaks = self.peaks(maps, iw, ih);
        self.assemble(maps, iw, ih, &peaks)
    }

    /// Association of given candidates with the affinity fields of `maps`.
    pub fn assemble(
        &self,
        maps: &Maps,
        iw: usize,
        ih: usize,
        peaks: &[Vec<Peak>],
    ) -> Vec<PredictedPerson> {
        let cfg = &self.config;
        let (mw, mh) = (maps.width, maps.height);
        let (sx, sy) = (mw as f32 / iw as f32, mh as f32 / ih as f32);
        let n = cfg.paf_samples.max(2);
        let need = cfg.min_sample_fraction * n as f32;
        // people: part slots (candidate index per part), score.
        let mut people: Vec<([Option<usize>; 17], f32)> = Vec::new();
        // owner[part][candidate] = person index.
        let mut owner: Vec<Vec<Option<usize>>> = peaks.iter().map(|p| vec![None; p.len()]).collect();
        let mut cands: Vec<(f32, usize, usize)> = Vec::new();
        for (l, &(pa, pb)) in LIMBS.iter().enumerate() {
            let (ca, cb) = (&peaks[pa], &peaks[pb]);
            if ca.is_empty() || cb.is_empty() {
                continue;
            }
            let fx = &maps.pafs[2 * l * mw * mh..(2 * l + 1) * mw * mh];
            let fy = &maps.pafs[(2 * l + 1) * mw * mh..(2 * l + 2) * mw * mh];
            cands.clear();
            for (i, a) in ca.iter().enumerate() {
                for (j, b) in cb.iter().enumerate() {
                    let (dx, dy) = (b.x - a.x, b.y - a.y);
                    let len = (dx * dx + dy * dy).sqrt();
                    if len < 1e-3 {
                        continue;
                    }
                    let (ux, uy) = (dx / len, dy / len);
                    let mut sum = 0.0;
                    let mut support = 0usize;
                    for k in 0..n {
                        let t = k as f32 / (n - 1) as f32;
                        let (x, y) = (a.x + dx * t, a.y + dy * t);
                        let p = sample(fx, mw, mh, sx, sy, x, y) * ux
                            + sample(fy, mw, mh, sx, sy, x, y) * uy;
                        sum += p;
                        if p > cfg.paf_sample_threshold {
                            support += 1;
                        }
                    }
                    let score = sum / n as f32
                        + (cfg.length_penalty * ih as f32 / len - 1.0).min(0.0);
                    if support as f32 >= need && score > 0.0 {
                        cands.push((score, i, j));
                    }
                }
            }
            cands.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)).then(x.2.cmp(&y.2)));
            let mut used_a = vec![false; ca.len()];
            let mut used_b = vec![false; cb.len()];
            for &(score, i, j) in &cands {
                if used_a[i] || used_b[j] {
                    continue;
                }
                used_a[i] = true;
                used_b[j] = true;
                match (owner[pa][i], owner[pb][j]) {
                    (Some(x), Some(y)) if x == y => {}
                    (Some(x), Some(y)) => {
                        let disjoint = (0..17)
                            .all(|k| people[x].0[k].is_none() || people[y].0[k].is_none());
                        if disjoint {
                            let (parts_y, score_y) = std::mem::replace(&mut people[y], ([None; 17], 0.0));
                            for (k, slot) in parts_y.iter().enumerate() {
                                if let Some(c) = slot {
                                    people[x].0[k] = Some(*c);
                                    owner[k][*c] = Some(x);
                                }
                            }
                            people[x].1 += score_y + score;
                        }
                    }
                    (Some(x), None) => {
                        if people[x].0[pb].is_none() {
                            people[x].0[pb] = Some(j);
                            owner[pb][j] = Some(x);
                            people[x].1 += score + cb[j].score;
                        }
                    }
                    (None, Some(y)) => {
                        if people[y].0[pa].is_none() {
                            people[y].0[pa] = Some(i);
                            owner[pa][i] = Some(y);
                            people[y].1 += score + ca[i].score;
                        }
                    }
                    (None, None) => {
                        let mut parts = [None; 17];
                        parts[pa] = Some(i);
                        parts[pb] = Some(j);
                        owner[pa][i] = Some(people.len());
                        owner[pb][j] = Some(people.len());
                        people.push((parts, ca[i].score + cb[j].score + score));
                    }
                }
            }
        }
        let mut out: Vec<PredictedPerson> = people
            .into_iter()
            .filter(|(parts, _)| parts.iter().flatten().count() >= cfg.min_parts.max(1))
            .map(|(parts, score)| {
                let mut keypoints = [None; 17];
                for (k, slot) in parts.iter().enumerate() {
                    if let Some(c) = slot {
                        let p = peaks[k][*c];
                        keypoints[k] = Some(PredictedKeypoint {
                            x: p.x,
                            y: p.y,
                            score: p.score,
                        });
                    }
                }
                PredictedPerson { keypoints, score }
            })
            .collect();
        out.sort_by(|a, b| b.score.total_cmp(&a.score));
        out
    }
}

/// People from one frame's maps (see the module doc); `iw × ih` is the input image size.
pub fn associate(
    maps: &Maps,
    iw: usize,
    ih: usize,
    config: &AssociationConfig,
) -> Vec<PredictedPerson> {
    Associator::new(config.clone()).run(maps, iw, ih)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn upsampling_keeps_constants_and_interpolates_linearly() {
        let src = [1.0, 3.0];
        let up = upsample_bilinear(&src, 2, 1, 4, 1);
        // Source coordinates −0.25, 0.25, 0.75, 1.25 → clamped 0, 0.25, 0.75, 1.
        assert_eq!(up, vec![1.0, 1.5, 2.5, 3.0]);
        let c = vec![0.7; 6];
        assert!(upsample_bilinear(&c, 3, 2, 7, 5).iter().all(|&v| (v - 0.7).abs() < 1e-6));
    }

    #[test]
    fn row_skipping_matches_full_upsampling_above_threshold() {
        let (w, h) = (6, 5);
        let mut src = vec![0.0; w * h];
        src[2 * w + 3] = 1.0;
        src[2 * w + 4] = 0.4;
        let full = upsample_bilinear(&src, w, h, 48, 40);
        let mut rows = vec![0.0; h * 48];
        let mut out = vec![0.0; 48 * 40];
        upsample_into(
            &src,
            w,
            h,
            &axis_weights(w, 48),
            &axis_weights(h, 40),
            0.1,
            &mut rows,
            &mut out,
        );
        for (a, b) in full.iter().zip(&out) {
            assert!(*a <= 0.1 && *b == 0.0 || a == b, "{a} vs {b}");
        }
    }

    #[test]
    fn peaks_are_local_maxima_with_nms_and_plateau_ties() {
        let (w, h) = (10, 6);
        let mut m = vec![0.0; w * h];
        m[2 * w + 2] = 0.9;
        m[2 * w + 4] = 0.5; // within nms radius 4 of the stronger peak
        m[4 * w + 8] = 0.3;
        m[4 * w + 9] = 0.3; // plateau: only the first pixel
        m[0] = 0.05; // below τ
        let cfg = AssociationConfig::default();
        let p = find_peaks(&m, w, h, &cfg);
        assert_eq!(
            p,
            vec![
                Peak {
                    x: 2.0,
                    y: 2.0,
                    score: 0.9
                },
                Peak {
                    x: 8.0,
                    y: 4.0,
                    score: 0.3
                }
            ]
        );
    }
}
