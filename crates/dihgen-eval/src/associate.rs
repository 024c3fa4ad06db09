//! Multi-person poses from part confidence maps and part affinity fields (Cao et al., CVPR 2017).
//!
//! Input: 17 part confidence maps (`label::KEYPOINTS` order) and 32 part affinity field channels
//! (limb `l` of `label::LIMBS` is channels `2l` = x and `2l + 1` = y of the unit vector pointing
//! from the limb's first to its second keypoint), channel-major, at the network's resolution.
//!
//! 1. **Upsampling.** Maps are upsampled bilinearly to the input size with the pixel-centre
//!    convention of OpenCV `resize` and PyTorch `interpolate(align_corners = false)`: input pixel
//!    `x` reads map coordinate `(x + 0.5) · w_map / w_in − 0.5`, clamped to the map. Part maps are
//!    evaluated only at the input pixels that can be peaks and their neighbours, with the same
//!    result as full upsampling (`Associator::peaks` says why). Affinity fields are read from the
//!    same bilinear field at each line-integral sample point, which is the upsampled field
//!    without materialising 32 full-size channels.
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
//!    candidate per part.
//! 5. **Shared necks.** A fragment left without a neck (two necks within about a map pixel give
//!    one peak, which each limb's matching uses once) is connected to the neck candidate with
//!    its best valid connection and joins that neck's person, or a second person sharing that
//!    neck when the two have parts in common (`Associator::share_necks`). People with fewer
//!    than `min_parts` parts are then dropped.
//!
//! Bilinear upsampling puts every maximum on the input pixels nearest a map pixel centre, so
//! positions are quantised to the network stride. With `refine` (default), each candidate found
//! on the upsampled map is moved to the vertex of a parabola fitted through the log values of its
//! nearest map pixel and its 4-neighbours (exact for Gaussian peaks), per axis, by at most half a
//! map pixel.
//!
//! People are returned by decreasing score (sum of their part and connection scores).

use anyhow::{bail, Result};

use dihgen_types::label::LIMBS;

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
    /// Refine each peak to sub-pixel precision (see the module doc).
    pub refine: bool,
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
            refine: true,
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

impl Maps<'_> {
    /// Checks that the slices hold `PART_CHANNELS` and `PAF_CHANNELS` channels of a non-empty map
    /// and that the input size `iw × ih` is not empty.
    pub fn check(&self, iw: usize, ih: usize) -> Result<()> {
        let (w, h) = (self.width, self.height);
        if w == 0 || h == 0 || iw == 0 || ih == 0 {
            bail!("empty maps ({w}×{h}) or input size ({iw}×{ih})");
        }
        if self.parts.len() != PART_CHANNELS * w * h {
            bail!(
                "part maps hold {} values, expected {PART_CHANNELS} channels of {w}×{h} = {}",
                self.parts.len(),
                PART_CHANNELS * w * h
            );
        }
        if self.pafs.len() != PAF_CHANNELS * w * h {
            bail!(
                "affinity fields hold {} values, expected {PAF_CHANNELS} channels of {w}×{h} = {}",
                self.pafs.len(),
                PAF_CHANNELS * w * h
            );
        }
        Ok(())
    }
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
#[cfg(test)]
fn upsample_bilinear(src: &[f32], sw: usize, sh: usize, dw: usize, dh: usize) -> Vec<f32> {
    let (xw, yw) = (axis_weights(sw, dw), axis_weights(sh, dh));
    let mut out = Vec::with_capacity(dw * dh);
    for &(j0, j1, ty) in &yw {
        for &(i0, i1, tx) in &xw {
            out.push(bilerp(src, sw, i0, i1, tx, j0, j1, ty));
        }
    }
    out
}

#[inline]
#[allow(clippy::too_many_arguments)]
fn bilerp(
    s: &[f32],
    w: usize,
    i0: usize,
    i1: usize,
    tx: f32,
    j0: usize,
    j1: usize,
    ty: f32,
) -> f32 {
    let a = s[j0 * w + i0] + (s[j0 * w + i1] - s[j0 * w + i0]) * tx;
    let b = s[j1 * w + i0] + (s[j1 * w + i1] - s[j1 * w + i0]) * tx;
    a + (b - a) * ty
}

/// Part candidates of one full-resolution map (`w × h`), strongest first.
#[cfg(test)]
fn find_peaks(map: &[f32], w: usize, h: usize, config: &AssociationConfig) -> Vec<Peak> {
    let mut peaks = Vec::new();
    for y in 0..h {
        for x in 0..w {
            if let Some(p) = local_max(map, w, h, x, y, config.peak_threshold) {
                peaks.push(p);
            }
        }
    }
    suppress(peaks, config.nms_radius)
}

/// The pixel as a candidate if it is above τ and a 3×3 maximum.
#[inline]
#[cfg(test)]
fn local_max(map: &[f32], w: usize, h: usize, x: usize, y: usize, tau: f32) -> Option<Peak> {
    let v = map[y * w + x];
    (v > tau && is_local_max(v, x, y, w, h, &|x, y| map[y * w + x])).then_some(Peak {
        x: x as f32,
        y: y as f32,
        score: v,
    })
}

/// Whether `v` at (x, y) is a 3×3 maximum of `value`; earlier pixels in raster order win ties.
#[inline]
fn is_local_max(
    v: f32,
    x: usize,
    y: usize,
    w: usize,
    h: usize,
    value: &impl Fn(usize, usize) -> f32,
) -> bool {
    for yy in y.saturating_sub(1)..(y + 2).min(h) {
        for xx in x.saturating_sub(1)..(x + 2).min(w) {
            if xx == x && yy == y {
                continue;
            }
            let n = value(xx, yy);
            let earlier = yy < y || (yy == y && xx < x);
            if n > v || (earlier && n == v) {
                return false;
            }
        }
    }
    true
}

/// Pixels that are first or last of their map cell along one axis, listed under the map pixel
/// nearest to them.
fn edge_pixels(w: &[(usize, usize, f32)], src: usize, dst: usize) -> Vec<Vec<usize>> {
    let mut out = vec![Vec::new(); src];
    let scale = src as f32 / dst as f32;
    for k in 0..w.len() {
        let edge = k == 0 || k + 1 == w.len() || w[k - 1].0 != w[k].0 || w[k + 1].0 != w[k].0;
        if edge {
            let s = ((k as f32 + 0.5) * scale - 0.5).clamp(0.0, (src - 1) as f32);
            out[(s.round() as usize).min(src - 1)].push(k);
        }
    }
    out
}

/// Non-maximum suppression: strongest first, dropping candidates within `radius` of a kept one.
/// Equal scores keep raster order (the input order), so the result is deterministic.
fn suppress(mut peaks: Vec<Peak>, radius: f32) -> Vec<Peak> {
    peaks.sort_by(|a, b| {
        b.score
            .total_cmp(&a.score)
            .then(a.y.total_cmp(&b.y))
            .then(a.x.total_cmp(&b.x))
    });
    let r2 = radius * radius;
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
    bilerp(ch, mw, i0, i1, u - i0 as f32, j0, j1, v - j0 as f32)
}

/// Vertex offset (−0.5..0.5) of the parabola through (−1, l), (0, c), (1, r).
fn vertex(l: f32, c: f32, r: f32) -> f32 {
    let (l, c, r) = if l > 1e-6 && c > 1e-6 && r > 1e-6 {
        (l.ln(), c.ln(), r.ln())
    } else {
        (l, c, r)
    };
    let den = l - 2.0 * c + r;
    if den < -1e-12 {
        (0.5 * (l - r) / den).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

/// Sub-pixel position of a peak from the map channel it came from (module doc).
fn refine(ch: &[f32], mw: usize, mh: usize, iw: usize, ih: usize, p: &mut Peak) {
    let (sx, sy) = (mw as f32 / iw as f32, mh as f32 / ih as f32);
    let i = (((p.x + 0.5) * sx - 0.5).round().max(0.0) as usize).min(mw - 1);
    let j = (((p.y + 0.5) * sy - 0.5).round().max(0.0) as usize).min(mh - 1);
    let at = |x: usize, y: usize| ch[y * mw + x];
    let c = at(i, j);
    let ox = if i > 0 && i + 1 < mw {
        vertex(at(i - 1, j), c, at(i + 1, j))
    } else {
        0.0
    };
    let oy = if j > 0 && j + 1 < mh {
        vertex(at(i, j - 1), c, at(i, j + 1))
    } else {
        0.0
    };
    p.x = ((i as f32 + ox + 0.5) / sx - 0.5).clamp(0.0, (iw - 1) as f32);
    p.y = ((j as f32 + oy + 0.5) / sy - 0.5).clamp(0.0, (ih - 1) as f32);
}

/// Peak finding and association with one configuration.
#[derive(Debug, Clone, Default)]
pub struct Associator {
    pub config: AssociationConfig,
}

impl Associator {
    pub fn new(config: AssociationConfig) -> Self {
        Self { config }
    }

    /// Part candidates of every part, at the input size `(iw, ih)`.
    ///
    /// Equal to `find_peaks` on `upsample_bilinear` of each map (then refined; a unit test checks
    /// it), without materialising the upsampled maps:
    /// - within one map cell the upsampled map is linear along rows and columns, so a pixel whose
    ///   two neighbours on an axis lie in its cell has a larger neighbour or an equal earlier one;
    ///   peaks are therefore among the first and last pixels of a cell on both axes, which lie
    ///   next to a map pixel centre;
    /// - a bilinear value never exceeds its four sources, so such a pixel can only exceed τ when a
    ///   map pixel in the 3×3 neighbourhood of that centre does.
    ///
    /// Only those pixels are tested, reading the upsampled values they need on demand.
    pub fn peaks(&self, maps: &Maps, iw: usize, ih: usize) -> Result<Vec<Vec<Peak>>> {
        maps.check(iw, ih)?;
        Ok(self.peaks_unchecked(maps, iw, ih))
    }

    fn peaks_unchecked(&self, maps: &Maps, iw: usize, ih: usize) -> Vec<Vec<Peak>> {
        let (mw, mh) = (maps.width, maps.height);
        let xw = axis_weights(mw, iw);
        let yw = axis_weights(mh, ih);
        let (ex, ey) = (edge_pixels(&xw, mw, iw), edge_pixels(&yw, mh, ih));
        let tau = self.config.peak_threshold;
        let mut near = vec![false; mw * mh];
        (0..PART_CHANNELS)
            .map(|c| {
                let ch = &maps.parts[c * mw * mh..(c + 1) * mw * mh];
                // near[j][i]: some map pixel in the 3×3 around (i, j) is above τ.
                near.fill(false);
                let mut any = false;
                for j in 0..mh {
                    for i in 0..mw {
                        if ch[j * mw + i] > tau {
                            any = true;
                            for jj in j.saturating_sub(1)..(j + 2).min(mh) {
                                near[jj * mw + i.saturating_sub(1)..jj * mw + (i + 2).min(mw)]
                                    .fill(true);
                            }
                        }
                    }
                }
                if !any {
                    return Vec::new();
                }
                let value = |x: usize, y: usize| {
                    let ((i0, i1, tx), (j0, j1, ty)) = (xw[x], yw[y]);
                    bilerp(ch, mw, i0, i1, tx, j0, j1, ty)
                };
                let mut peaks = Vec::new();
                for j in 0..mh {
                    for i in 0..mw {
                        if !near[j * mw + i] {
                            continue;
                        }
                        for &y in &ey[j] {
                            for &x in &ex[i] {
                                let v = value(x, y);
                                if v > tau && is_local_max(v, x, y, iw, ih, &value) {
                                    peaks.push(Peak {
                                        x: x as f32,
                                        y: y as f32,
                                        score: v,
                                    });
                                }
                            }
                        }
                    }
                }
                // Raster order before suppression, as find_peaks produces.
                peaks.sort_by(|a, b| a.y.total_cmp(&b.y).then(a.x.total_cmp(&b.x)));
                let mut peaks = suppress(peaks, self.config.nms_radius);
                if self.config.refine {
                    for p in &mut peaks {
                        refine(ch, mw, mh, iw, ih, p);
                    }
                }
                peaks
            })
            .collect()
    }

    /// People in a frame whose input image is `iw × ih` pixels; errors on inconsistent sizes.
    pub fn run(&self, maps: &Maps, iw: usize, ih: usize) -> Result<Vec<PredictedPerson>> {
        maps.check(iw, ih)?;
        let peaks = self.peaks_unchecked(maps, iw, ih);
        Ok(self.assemble(maps, iw, ih, &peaks))
    }

    /// Association of the candidates with the affinity fields of `maps`.
    fn assemble(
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
        let mut people: Vec<(Slots, f32)> = Vec::new();
        // owner[part][candidate] = person index.
        let mut owner: Vec<Vec<Option<usize>>> =
            peaks.iter().map(|p| vec![None; p.len()]).collect();
        // The connection score of limb `l` from candidate `a` to `b`, when it is one.
        let connection = |l: usize, a: &Peak, b: &Peak| -> Option<f32> {
            let fx = &maps.pafs[2 * l * mw * mh..(2 * l + 1) * mw * mh];
            let fy = &maps.pafs[(2 * l + 1) * mw * mh..(2 * l + 2) * mw * mh];
            let (dx, dy) = (b.x - a.x, b.y - a.y);
            let len = (dx * dx + dy * dy).sqrt();
            if len < 1e-3 {
                return None;
            }
            let (ux, uy) = (dx / len, dy / len);
            let mut sum = 0.0;
            let mut support = 0usize;
            for k in 0..n {
                let t = k as f32 / (n - 1) as f32;
                let (x, y) = (a.x + dx * t, a.y + dy * t);
                let p =
                    sample(fx, mw, mh, sx, sy, x, y) * ux + sample(fy, mw, mh, sx, sy, x, y) * uy;
                sum += p;
                if p > cfg.paf_sample_threshold {
                    support += 1;
                }
            }
            let score = sum / n as f32 + (cfg.length_penalty * ih as f32 / len - 1.0).min(0.0);
            (support as f32 >= need && score > 0.0).then_some(score)
        };
        let mut cands: Vec<(f32, usize, usize)> = Vec::new();
        for (l, &(pa, pb)) in LIMBS.iter().enumerate() {
            let (ca, cb) = (&peaks[pa], &peaks[pb]);
            if ca.is_empty() || cb.is_empty() {
                continue;
            }
            cands.clear();
            for (i, a) in ca.iter().enumerate() {
                for (j, b) in cb.iter().enumerate() {
                    if let Some(score) = connection(l, a, b) {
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
                        if disjoint(&people[x].0, &people[y].0) {
                            let moved = absorb(&mut people, x, y, score);
                            for (k, slot) in moved.iter().enumerate() {
                                if let Some(c) = slot {
                                    owner[k][*c] = Some(x);
                                }
                            }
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
        self.share_necks(&mut people, peaks, connection);
        let mut out: Vec<PredictedPerson> = people
            .into_iter()
            .filter(|(parts, _)| parts.iter().flatten().count() >= cfg.min_parts.max(1))
            .map(|(parts, score)| {
                let mut keypoints = [None; 17];
                for (k, slot) in parts.iter().enumerate() {
                    if let Some(c) = slot {
                        let p = peaks[k][*c];
                        keypoints[k] = Some(PredictedKeypoint::new(p.x, p.y, p.score));
                    }
                }
                PredictedPerson { keypoints, score }
            })
            .collect();
        out.sort_by(|a, b| b.score.total_cmp(&a.score));
        out
    }

    /// Step 5 of the module doc: neck-less fragments joined through a neck candidate that the
    /// per-limb matching gave away. Two necks closer than about a map pixel give one peak, which
    /// each limb's matching gives to one person; the other's head, arms and legs, which the tree
    /// joins only through the neck, are left as neck-less fragments (and `min_parts` drops the
    /// small ones). Each fragment with a part that hangs from the neck (head, shoulders, hips)
    /// takes the neck candidate with the best valid connection to it, strongest first, and joins
    /// the person holding that neck when they have no part in common, else the second person
    /// sharing that neck (started by the first such fragment). Fragments without a valid
    /// connection stay as they are.
    fn share_necks(
        &self,
        people: &mut [(Slots, f32)],
        peaks: &[Vec<Peak>],
        connection: impl Fn(usize, &Peak, &Peak) -> Option<f32>,
    ) {
        const NECK: usize = 0;
        if peaks[NECK].is_empty() {
            return;
        }
        // (score, fragment, neck candidate): each neck-less fragment's best root connection.
        let mut joins: Vec<(f32, usize, usize)> = Vec::new();
        for (f, (parts, _)) in people.iter().enumerate() {
            if parts[NECK].is_some() || parts.iter().all(Option::is_none) {
                continue;
            }
            let mut best: Option<(f32, usize)> = None;
            for (l, &(a, b)) in LIMBS.iter().enumerate() {
                let Some(c) = parts[b].filter(|_| a == NECK) else {
                    continue;
                };
                for (k, neck) in peaks[NECK].iter().enumerate() {
                    if let Some(s) = connection(l, neck, &peaks[b][c]) {
                        if best.is_none_or(|(bs, _)| s > bs) {
                            best = Some((s, k));
                        }
                    }
                }
            }
            if let Some((s, k)) = best {
                joins.push((s, f, k));
            }
        }
        joins.sort_by(|x, y| y.0.total_cmp(&x.0).then(x.1.cmp(&y.1)));
        // The person holding each neck candidate, and the one formed to share it.
        let mut holder: Vec<Option<usize>> = vec![None; peaks[NECK].len()];
        for (i, (parts, _)) in people.iter().enumerate() {
            if let Some(k) = parts[NECK] {
                holder[k] = Some(i);
            }
        }
        let mut sharer: Vec<Option<usize>> = vec![None; peaks[NECK].len()];
        for (score, f, k) in joins {
            // The neck's own person first (its connection may just have lost the matching),
            // then the person sharing the neck, else the fragment starts that person.
            let target = [holder[k], sharer[k]]
                .into_iter()
                .flatten()
                .find(|&t| disjoint(&people[t].0, &people[f].0));
            match target {
                Some(t) => {
                    absorb(people, t, f, score);
                }
                None if sharer[k].is_none() => {
                    people[f].0[NECK] = Some(k);
                    people[f].1 += score + peaks[NECK][k].score;
                    sharer[k] = Some(f);
                }
                None => {}
            }
        }
    }
}

/// A person during assembly: the candidate index of each part.
type Slots = [Option<usize>; 17];

/// Whether two people hold no part in common.
fn disjoint(a: &Slots, b: &Slots) -> bool {
    a.iter().zip(b).all(|(x, y)| x.is_none() || y.is_none())
}

/// Moves the parts and score of `people[from]` into `people[into]`, adds the connection's
/// `score`, and leaves `from` empty; returns the moved slots.
fn absorb(people: &mut [(Slots, f32)], into: usize, from: usize, score: f32) -> Slots {
    let (parts, s) = std::mem::replace(&mut people[from], ([None; 17], 0.0));
    for (k, slot) in parts.iter().enumerate() {
        if slot.is_some() {
            people[into].0[k] = *slot;
        }
    }
    people[into].1 += s + score;
    parts
}

/// People from one frame's maps (see the module doc); `iw × ih` is the input image size.
pub fn associate(
    maps: &Maps,
    iw: usize,
    ih: usize,
    config: &AssociationConfig,
) -> Result<Vec<PredictedPerson>> {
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
        assert!(upsample_bilinear(&c, 3, 2, 7, 5)
            .iter()
            .all(|&v| (v - 0.7).abs() < 1e-6));
    }

    #[test]
    fn sparse_peaks_equal_peaks_of_the_full_upsampled_map() {
        let (w, h) = (23, 17);
        let mut parts = vec![0.0f32; PART_CHANNELS * w * h];
        let mut rng = dihgen_types::rng::Rng::new(5);
        for c in 0..PART_CHANNELS {
            for _ in 0..6 {
                let (u, v) = (
                    rng.uniform(0.0, w as f64) as f32,
                    rng.uniform(0.0, h as f64) as f32,
                );
                let a = rng.uniform(0.05, 1.0) as f32;
                for y in 0..h {
                    for x in 0..w {
                        let d2 = (x as f32 - u).powi(2) + (y as f32 - v).powi(2);
                        let g = a * (-d2 / 2.0).exp();
                        let i = c * w * h + y * w + x;
                        parts[i] = parts[i].max(g);
                    }
                }
            }
        }
        let pafs = vec![0.0f32; PAF_CHANNELS * w * h];
        let maps = Maps {
            width: w,
            height: h,
            parts: &parts,
            pafs: &pafs,
        };
        let config = AssociationConfig {
            refine: false,
            ..AssociationConfig::default()
        };
        let (iw, ih) = (181, 140);
        let sparse = Associator::new(config.clone())
            .peaks(&maps, iw, ih)
            .unwrap();
        let mut total = 0;
        for c in 0..PART_CHANNELS {
            let up = upsample_bilinear(&parts[c * w * h..(c + 1) * w * h], w, h, iw, ih);
            let full = find_peaks(&up, iw, ih, &config);
            assert_eq!(sparse[c], full, "channel {c}");
            total += full.len();
        }
        assert!(total > 40, "{total} peaks");
        let short = Maps {
            pafs: &pafs[1..],
            ..maps
        };
        let e = Associator::default()
            .run(&short, iw, ih)
            .unwrap_err()
            .to_string();
        assert!(e.contains("affinity fields hold"), "{e}");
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
