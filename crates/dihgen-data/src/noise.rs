//! Depth-camera noise for clean synthetic depth, with Kinect v1 (structured light) and Kinect
//! v2 (time of flight) presets. Each term follows a published model:
//!
//! - Axial noise σ(z, θ) = c0 + c1·z + c2·(z − z0)² + a·z^p·θ²/(π/2 − θ)² meters, θ the angle
//!   between the surface normal and the viewing ray. Kinect v1: Nguyen, Izadi, Lovell 2012
//!   ("Modeling Kinect sensor noise for improved 3D reconstruction and tracking"):
//!   0.0012 + 0.0019 (z − 0.4)² + 0.0001 z^−½ θ²/(π/2 − θ)², which matches the quadratic growth
//!   of Khoshelham & Elberink 2012 (≈ 1.5 mm at 0.5 m to ≈ 4 cm at 5 m). Kinect v2: Fankhauser
//!   et al. 2015 ("Kinect v2 for mobile robot navigation: evaluation and modeling"):
//!   0.0015 − 0.0005 z + 0.0003 z² + 0.0001 z^1.5 θ²/(π/2 − θ)².
//! - Disparity quantization (structured light, Khoshelham & Elberink 2012): disparity f·b/z is
//!   quantized to 1/8 pixel, so the depth step grows as z²/(8 f b) (≈ 7 cm at 5 m for
//!   f = 580 px, b = 7.5 cm).
//! - Missing data at depth discontinuities (structured light: the correlation window straddles
//!   the edge, Khoshelham & Elberink 2012): pixels next to a jump larger than `edge_jump`
//!   (relative) are dropped with probability `edge_dropout`.
//! - Projector shadow (structured light): a pixel is invalid when the segment to the projector,
//!   offset by the baseline along x, is blocked; computed per row in projector disparity.
//! - Flying pixels (time of flight, mixed returns at edges; Fankhauser et al. 2015, Sarbolandi
//!   et al. 2015): edge pixels take a depth uniformly between the two sides with probability
//!   `flying_pixels`.
//! - Grazing-angle dropout: Nguyen et al. 2012 and Fankhauser et al. 2015 both find the noise
//!   diverging past about 70°; beyond `grazing_deg` a pixel is dropped with a probability rising
//!   linearly to 1 at 90°.
//! - Random dropout (low-reflectivity / dark surfaces, which the synthetic depth cannot
//!   represent): each pixel is dropped with probability `random_dropout`.
//! - Range: depth outside `range` is no data.
//!
//! Every pixel's random numbers are hashed from its index and a per-call key drawn from the
//! sample's generator (counter-based, so the per-pixel loop vectorises): Gaussian draws are an
//! 8-term Irwin–Hall sum of 16-bit values (unit variance, tails cut at ±4.9σ), and edge,
//! grazing and random dropout each have their own uniform (16, 16 and 24 bits).

use dihgen_types::camera::Intrinsics;
use dihgen_types::rng::Rng;

use crate::composite::MaskSpans;

/// Axial noise model σ(z, θ) (see the module docs).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct AxialNoise {
    pub c0: f32,
    pub c1: f32,
    pub c2: f32,
    pub z0: f32,
    pub angle_coeff: f32,
    pub angle_pow: f32,
}

impl AxialNoise {
    /// σ in meters at depth `z` (meters) and incidence angle `theta` (radians).
    pub fn sigma(&self, z: f32, theta: f32) -> f32 {
        self.sigma_with(z, pow(z, self.angle_pow), theta)
    }

    /// [`Self::sigma`] with `z^angle_pow` given.
    #[inline]
    fn sigma_with(&self, z: f32, zpow: f32, theta: f32) -> f32 {
        let t = theta.clamp(0.0, 1.5);
        let q = std::f32::consts::FRAC_PI_2 - t;
        let angle = self.angle_coeff * zpow * t * t / (q * q);
        let dz = z - self.z0;
        (self.c0 + self.c1 * z + self.c2 * dz * dz + angle).max(0.0)
    }
}

/// `z^p`, with the exponents of the presets done by square roots instead of `powf`.
#[inline]
fn pow(z: f32, p: f32) -> f32 {
    if p == -0.5 {
        1.0 / z.sqrt()
    } else if p == 0.5 {
        z.sqrt()
    } else if p == 1.5 {
        z * z.sqrt()
    } else if p == 0.0 {
        1.0
    } else if p == 1.0 {
        z
    } else if p == 2.0 {
        z * z
    } else {
        z.powf(p)
    }
}

/// arccos of `c` in [0, 1] (Abramowitz & Stegun 4.4.45, error below 7·10⁻⁵ rad).
#[inline]
fn acos_unit(c: f32) -> f32 {
    let c = c.clamp(0.0, 1.0);
    (1.0 - c).sqrt() * (1.570_728_8 + c * (-0.212_114_4 + c * (0.074_261 - 0.018_729_3 * c)))
}

/// A depth-camera noise model.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoiseModel {
    pub axial: AxialNoise,
    /// Subpixel disparity step (1/8 for Kinect v1); `None` disables quantization.
    pub disparity_step: Option<f32>,
    /// Projector (or emitter) offset along the camera's x axis, meters; `None`: no shadow.
    pub projector_baseline: Option<f32>,
    /// Focal length used for disparity, pixels (the camera's fx when `None`).
    pub disparity_focal: Option<f32>,
    /// Relative depth jump between neighbours that counts as an edge.
    pub edge_jump: f32,
    /// Probability of dropping an edge pixel.
    pub edge_dropout: f32,
    /// Probability that an edge pixel becomes a flying pixel.
    pub flying_pixels: f32,
    /// Incidence angle beyond which dropout starts, degrees.
    pub grazing_deg: f32,
    pub random_dropout: f32,
    /// Valid depth range, meters.
    pub range: [f32; 2],
}

impl NoiseModel {
    /// Kinect v1 (structured light, 7.5 cm baseline).
    pub fn kinect_v1() -> Self {
        Self {
            axial: AxialNoise {
                c0: 0.0012,
                c1: 0.0,
                c2: 0.0019,
                z0: 0.4,
                angle_coeff: 0.0001,
                angle_pow: -0.5,
            },
            disparity_step: Some(0.125),
            projector_baseline: Some(0.075),
            disparity_focal: Some(580.0),
            edge_jump: 0.05,
            edge_dropout: 0.5,
            flying_pixels: 0.0,
            grazing_deg: 75.0,
            random_dropout: 0.0,
            range: [0.4, 8.0],
        }
    }

    /// Kinect v2 (time of flight).
    pub fn kinect_v2() -> Self {
        Self {
            axial: AxialNoise {
                c0: 0.0015,
                c1: -0.0005,
                c2: 0.0003,
                z0: 0.0,
                angle_coeff: 0.0001,
                angle_pow: 1.5,
            },
            disparity_step: None,
            projector_baseline: None,
            disparity_focal: None,
            edge_jump: 0.05,
            edge_dropout: 0.1,
            flying_pixels: 0.3,
            grazing_deg: 80.0,
            random_dropout: 0.002,
            range: [0.5, 8.0],
        }
    }
}

/// A 32-bit integer hash with good avalanche (Wellons' "lowbias32" constants): the source of
/// the per-pixel Gaussian draws, which, unlike a sequential generator, vectorises.
#[inline(always)]
fn hash32(mut x: u32) -> u32 {
    x ^= x >> 16;
    x = x.wrapping_mul(0x7feb_352d);
    x ^= x >> 15;
    x = x.wrapping_mul(0x846c_a68b);
    x ^ (x >> 16)
}

/// The random numbers of one pixel: a standard normal (an 8-term Irwin–Hall sum of 16-bit
/// values) and three uniforms in [0, 1), hashed from counter `c` (the pixel index) and `key`:
/// seven hashes in all. The two key halves enter before and after a hash, so that different
/// keys give unrelated draws (not the same draws at permuted counters).
#[inline(always)]
fn pixel_draws(key: u64, c: u32) -> (f32, [f32; 3]) {
    let base = hash32(hash32(c ^ key as u32) ^ (key >> 32) as u32);
    let draw = |r: u32| hash32(base ^ r.wrapping_mul(0x9e37_79b9));
    let halves = |h: u32| (h & 0xffff) + (h >> 16);
    let s = halves(base) + halves(draw(1)) + halves(draw(2)) + halves(draw(3));
    // Mean 8·32767.5, variance 8·(65536² − 1)/12.
    // (Conversions go through i32, which vector units convert directly; both fit.)
    let normal = (s as i32 as f32 - 262_140.0) * (1.0 / 53_509.9);
    // Edge and grazing dropout take 16 bits each; random dropout, whose rates are small, 24.
    let (h4, h5) = (draw(4), draw(5));
    let unit16 = |v: u32| v as i32 as f32 * (1.0 / 65_536.0);
    let u_drop = (h5 >> 8) as i32 as f32 * (1.0 / (1u32 << 24) as f32);
    (normal, [unit16(h4 & 0xffff), unit16(h4 >> 16), u_drop])
}

crate::simd::simd_dispatch!(
    /// The noised depth of row `y`'s candidate pixels (after [`geometry`] and [`candidates`])
    /// into `out` (columns `lo..`, `n` of them), flagging in `rows.quantize` those that got
    /// Gaussian noise. `first` is the frame index of column `lo`.
    fn draws => draws_body(
        rows: &mut RowWork,
        out: &mut [f32],
        model: &NoiseModel,
        key: u64,
        first: u32,
        n: usize,
    )
);

#[inline(always)]
fn draws_body(
    rows: &mut RowWork,
    out: &mut [f32],
    model: &NoiseModel,
    key: u64,
    first: u32,
    n: usize,
) {
    let (ed, fp, rd) = (
        model.edge_dropout,
        model.flying_pixels,
        model.random_dropout,
    );
    let inv_fp = if fp > 0.0 { 1.0 / fp } else { 0.0 };
    let z = &rows.z[1..n + 1];
    let (other, graze, sigma) = (&rows.other[..n], &rows.graze[..n], &rows.sigma[..n]);
    let (cand, quant) = (&rows.candidate[..n], &mut rows.quantize[..n]);
    let out = &mut out[..n];
    for j in 0..n {
        let (g, [u_edge, u_graze, u_drop]) = pixel_draws(key, first.wrapping_add(j as u32));
        let (zj, oj) = (z[j], other[j]);
        // An edge pixel is dropped, or (time of flight) becomes a flying pixel between the two
        // sides; `u_edge` given a flying pixel is uniform on [ed, ed + fp), so it also gives
        // the mix.
        let edge = oj > 0.0;
        let edge_drop = edge && u_edge < ed;
        let flying = edge && !edge_drop && u_edge < ed + fp;
        let plain = !edge_drop && !flying;
        let dropped = edge_drop || (plain && (u_graze < graze[j] || u_drop < rd));
        let fly = zj + (u_edge - ed) * inv_fp * (oj - zj);
        let v = if dropped {
            0.0
        } else if flying {
            fly
        } else {
            zj + sigma[j] * g
        };
        let c = cand[j] > 0.0;
        out[j] = if c { v } else { out[j] };
        quant[j] = if c && !dropped && !flying { 1.0 } else { 0.0 };
    }
}

/// Reusable noise buffers.
#[derive(Debug, Default)]
pub struct Noiser {
    /// The noised previous row, written back once the next row has read its original, and
    /// the current one: (frame index of the first column, values).
    noised: [(usize, Vec<f32>); 2],
    /// Projector-shadow flags for the whole frame (1 = shadowed); all 0 between calls.
    shadow: Vec<u8>,
    /// Indices set in `shadow` by the current call.
    shadowed: Vec<u32>,
    /// (u − cx)/fx for u = −1 ..= width and (v − cy)/fy for v = −1 ..= height.
    ray_x: Vec<f32>,
    ray_y: Vec<f32>,
    /// The mask's spans, for [`Noiser::apply`].
    spans: MaskSpans,
    rows: RowWork,
}

/// Per-row buffers of [`Noiser::apply`]: the visited columns `lo..hi` of one row, their
/// neighbours, and the per-pixel terms computed before the random draws.
#[derive(Debug, Default, Clone)]
struct RowWork {
    /// Depth of columns `lo − 1 ..= hi` (0 outside the image).
    z: Vec<f32>,
    /// Depth of the rows above and below, columns `lo..hi` (0 outside the image).
    up: Vec<f32>,
    down: Vec<f32>,
    /// `z^p` of the axial model's angle term.
    zpow: Vec<f32>,
    /// The farthest neighbour across a depth jump, 0 when the pixel is not on an edge.
    other: Vec<f32>,
    /// Grazing-angle dropout probability (0 below `grazing_deg`).
    graze: Vec<f32>,
    /// Axial σ at the pixel's depth and incidence angle.
    sigma: Vec<f32>,
    /// The pixel got Gaussian noise and still needs quantization and the range test.
    quantize: Vec<f32>,
    /// Scratch: the pixel is masked or a 4-neighbour of a masked pixel (nonzero).
    near: Vec<u8>,
    /// 1 where the pixel is to be noised, else 0 (f32, as the vectorised loops read flags):
    /// it has depth, is not in the projector's shadow and (with a
    /// mask) is a masked pixel or a 4-neighbour of one.
    candidate: Vec<f32>,
}

impl RowWork {
    /// Loads columns `lo..hi` of row `y` and its neighbours from `depth` (`w × h`).
    fn load(&mut self, depth: &[f32], w: usize, h: usize, y: usize, lo: usize, hi: usize) {
        let n = hi - lo;
        let row = &depth[y * w..(y + 1) * w];
        self.z.clear();
        self.z.push(if lo > 0 { row[lo - 1] } else { 0.0 });
        self.z.extend_from_slice(&row[lo..hi]);
        self.z.push(if hi < w { row[hi] } else { 0.0 });
        let neighbour = |v: &mut Vec<f32>, r: Option<usize>| {
            v.clear();
            match r {
                Some(r) => v.extend_from_slice(&depth[r * w + lo..r * w + hi]),
                None => v.resize(n, 0.0),
            }
        };
        neighbour(&mut self.up, y.checked_sub(1));
        neighbour(&mut self.down, (y + 1 < h).then_some(y + 1));
        for v in [
            &mut self.zpow,
            &mut self.other,
            &mut self.graze,
            &mut self.sigma,
        ] {
            v.resize(n.max(v.len()), 0.0);
        }
        self.quantize.resize(n.max(self.quantize.len()), 0.0);
        self.candidate.resize(n.max(self.candidate.len()), 0.0);
        self.near.resize(n.max(self.near.len()), 0);
    }
}

crate::simd::simd_dispatch!(
    /// `rows.candidate` of row `y`'s columns `lo..hi` (after [`RowWork::load`]; the frame is
    /// `w × h`): depth, no shadow, and near the mask when there is one.
    fn candidates => candidates_body(
        rows: &mut RowWork,
        mask: Option<&[u8]>,
        shadow: &[u8],
        size: [usize; 2],
        y: usize,
        span: [usize; 2],
    )
);

#[inline(always)]
fn candidates_body(
    rows: &mut RowWork,
    mask: Option<&[u8]>,
    shadow: &[u8],
    [w, h]: [usize; 2],
    y: usize,
    [lo, hi]: [usize; 2],
) {
    let n = hi - lo;
    let near = &mut rows.near[..n];
    if let Some(m) = mask {
        let row = |r: usize| &m[r * w + lo..r * w + hi];
        let cur = row(y);
        near.copy_from_slice(cur);
        for (c, &v) in near[1..].iter_mut().zip(&cur[..n - 1]) {
            *c |= v;
        }
        for (c, &v) in near[..n - 1].iter_mut().zip(&cur[1..]) {
            *c |= v;
        }
        if lo > 0 {
            near[0] |= m[y * w + lo - 1];
        }
        if hi < w {
            near[n - 1] |= m[y * w + hi];
        }
        for r in [y.checked_sub(1), (y + 1 < h).then_some(y + 1)]
            .into_iter()
            .flatten()
        {
            for (c, &v) in near.iter_mut().zip(row(r)) {
                *c |= v;
            }
        }
    } else {
        near.fill(1);
    }
    let z = &rows.z[1..n + 1];
    let shadow = &shadow[y * w + lo..y * w + hi];
    let out = &mut rows.candidate[..n];
    for (((c, &z), &s), &m) in out.iter_mut().zip(z).zip(shadow).zip(&*near) {
        *c = if m != 0 && z > 0.0 && s == 0 {
            1.0
        } else {
            0.0
        };
    }
}

/// The exponent of the axial model's angle term, resolved once per call so that the per-pixel
/// loop has no branch on it.
#[derive(Debug, Clone, Copy)]
enum PowKind {
    InvSqrt,
    Sqrt,
    ThreeHalves,
    One,
    Other(f32),
}

impl PowKind {
    fn of(p: f32) -> Self {
        match p {
            -0.5 => Self::InvSqrt,
            0.5 => Self::Sqrt,
            1.5 => Self::ThreeHalves,
            1.0 => Self::One,
            _ => Self::Other(p),
        }
    }

    /// `out[j] = z[j]^p`.
    fn apply(self, z: &[f32], out: &mut [f32]) {
        let pairs = out.iter_mut().zip(z);
        match self {
            Self::InvSqrt => pairs.for_each(|(o, z)| *o = 1.0 / z.sqrt()),
            Self::Sqrt => pairs.for_each(|(o, z)| *o = z.sqrt()),
            Self::ThreeHalves => pairs.for_each(|(o, z)| *o = z * z.sqrt()),
            Self::One => pairs.for_each(|(o, z)| *o = *z),
            Self::Other(p) => pairs.for_each(|(o, z)| *o = pow(*z, p)),
        }
    }
}

/// Scan steps of the projector-shadow scan whose disparities are computed at once.
const SHADOW_BLOCK: usize = 64;

crate::simd::simd_dispatch!(
    /// `out[j] = fb / z[j]` (the projector disparity; values for z ≤ 0 are not used).
    fn disparities => disparities_body(z: &[f32], fb: f32, out: &mut [f32])
);

#[inline(always)]
fn disparities_body(z: &[f32], fb: f32, out: &mut [f32]) {
    for (o, &z) in out.iter_mut().zip(z) {
        *o = fb / z;
    }
}

crate::simd::simd_dispatch!(
    /// Disparity quantization and the valid range, on the pixels of `row` flagged in `noised`.
    fn quantize => quantize_body(row: &mut [f32], noised: &[f32], model: &NoiseModel, fb: f32)
);

#[inline(always)]
fn quantize_body(row: &mut [f32], noised: &[f32], model: &NoiseModel, fb: f32) {
    let [r0, r1] = model.range;
    let in_range = |z: f32| if z >= r0 && z <= r1 { z } else { 0.0 };
    match model.disparity_step {
        Some(step) => {
            let (inv_step, fb_step) = (1.0 / step, fb / step);
            for (v, &q) in row.iter_mut().zip(noised) {
                // Nearest lattice step (below 8 · 43,500 for z ≥ 1 mm, so within the range of
                // `simd::round`).
                let disp = fb / v.max(1e-3);
                let steps = crate::simd::round(disp * inv_step).max(1.0);
                let zq = in_range(fb_step / steps);
                *v = if q > 0.0 { zq } else { *v };
            }
        }
        None => {
            for (v, &q) in row.iter_mut().zip(noised) {
                let zq = in_range(*v);
                *v = if q > 0.0 { zq } else { *v };
            }
        }
    }
}

crate::simd::simd_dispatch!(
    /// The per-pixel terms of one row (`rows.other`, `rows.graze`, `rows.sigma` for its `n`
    /// visited columns) from the depth around each pixel: `rx` holds the ray x of columns
    /// `lo − 1 ..= hi`, `ry` the ray y of rows `y − 1 ..= y + 1`.
    fn geometry => geometry_body(
    rows: &mut RowWork,
    rx: &[f32],
    ry: &[f32],
    model: &NoiseModel,
    cos_graze: f32,
    lim: f32,
    n: usize,
));

#[inline(always)]
fn geometry_body(
    rows: &mut RowWork,
    rx: &[f32],
    ry: &[f32],
    model: &NoiseModel,
    cos_graze: f32,
    lim: f32,
    n: usize,
) {
    let a = model.axial;
    let (ry0, ry1, ry2) = (ry[0], ry[1], ry[2]);
    let graze_span = 1.0 / (std::f32::consts::FRAC_PI_2 - lim);
    // Every slice has exactly n elements, so the loop has no bounds checks and vectorises.
    let (zl_, zc_, zr_) = (&rows.z[..n], &rows.z[1..n + 1], &rows.z[2..n + 2]);
    let (rxl, rxc, rxr) = (&rx[..n], &rx[1..n + 1], &rx[2..n + 2]);
    let (up, down, zpow) = (&rows.up[..n], &rows.down[..n], &rows.zpow[..n]);
    let (other, graze, sigma) = (
        &mut rows.other[..n],
        &mut rows.graze[..n],
        &mut rows.sigma[..n],
    );
    for j in 0..n {
        let (l, z, r, u, d) = (zl_[j], zc_[j], zr_[j], up[j], down[j]);
        // The farthest neighbour across a jump (for flying pixels and edge dropout), if any.
        let jump = model.edge_jump * z;
        let (mut far, mut gap) = (0.0f32, jump);
        for nb in [l, r, u, d] {
            let g = (nb - z).abs();
            let take = nb > 0.0 && g > gap;
            far = if take { nb } else { far };
            gap = if take { g } else { gap };
        }
        other[j] = far;
        // Incidence angle from the local surface (neighbours on the same surface).
        let same = |nb: f32| nb > 0.0 && (nb - z).abs() <= jump;
        let (sl, sr, su, sd) = (same(l), same(r), same(u), same(d));
        let zl = if sl { l } else { z };
        let zr = if sr { r } else { z };
        let zu = if su { u } else { z };
        let zd = if sd { d } else { z };
        let (rx0, rx1, rx2) = (rxl[j], rxc[j], rxr[j]);
        // Tangents along the row and the column, their normal, and the viewing ray.
        let (ax, ay, az) = (rx2 * zr - rx0 * zl, ry1 * (zr - zl), zr - zl);
        let (bx, by, bz) = (rx1 * (zd - zu), ry2 * zd - ry0 * zu, zd - zu);
        let (nx, ny, nz) = (ay * bz - az * by, az * bx - ax * bz, ax * by - ay * bx);
        let dot = (nx * rx1 + ny * ry1 + nz).abs();
        let norms = (nx * nx + ny * ny + nz * nz) * (rx1 * rx1 + ry1 * ry1 + 1.0);
        let c = (dot / norms.sqrt().max(1e-12)).min(1.0);
        let surface = (sl || sr) && (su || sd);
        let c = if surface { c } else { 1.0 };
        let t = if surface { acos_unit(c) } else { 0.0 };
        graze[j] = if c < cos_graze {
            (t - lim) * graze_span
        } else {
            0.0
        };
        sigma[j] = a.sigma_with(z, zpow[j], t);
    }
}

/// Clears the part id of every pixel whose depth the noise removed (parts label seen surface:
/// no depth, no part), looking only within `spans`, the spans of the mask (parts lie on the
/// mask only) of the `w`-pixel-wide image.
pub fn clear_parts_without_depth(parts: &mut [u8], depth: &[f32], spans: &MaskSpans, w: usize) {
    for (y, &(a, b)) in spans.rows.iter().enumerate() {
        if a < b {
            let r = y * w + a as usize..y * w + b as usize;
            clear_parts_row(&mut parts[r.clone()], &depth[r]);
        }
    }
}

crate::simd::simd_dispatch!(
    /// `parts[i] = 0` where `depth[i]` is missing (one row of [`clear_parts_without_depth`]).
    fn clear_parts_row => clear_parts_row_body(parts: &mut [u8], depth: &[f32])
);

#[inline(always)]
fn clear_parts_row_body(parts: &mut [u8], depth: &[f32]) {
    for (p, &d) in parts.iter_mut().zip(depth) {
        *p = if crate::inpaint::is_missing(d) { 0 } else { *p };
    }
}

/// Writes a noised row held back (its start index and values) into `depth` and empties it;
/// the start is reset too, so that a row held from a larger image never indexes a smaller one.
fn write_back(depth: &mut [f32], (start, row): &mut (usize, Vec<f32>)) {
    depth[*start..*start + row.len()].copy_from_slice(row);
    *start = 0;
    row.clear();
}

impl Noiser {
    pub fn new() -> Self {
        Self::default()
    }

    /// Applies `model` to `depth` (meters, 0 = no data) in place. With `mask`, only pixels of
    /// the mask and their 4-neighbours are noised, and only shadows cast by masked pixels are
    /// applied (for a synthetic body composited over real depth, which has its own noise).
    pub fn apply(
        &mut self,
        depth: &mut [f32],
        mask: Option<&[u8]>,
        k: &Intrinsics,
        model: &NoiseModel,
        rng: &mut Rng,
    ) {
        match mask {
            None => self.noise(depth, None, k, model, rng),
            Some(m) => {
                let mut spans = std::mem::take(&mut self.spans);
                spans.fill(m, k.width as usize);
                self.noise(depth, Some((m, &spans)), k, model, rng);
                self.spans = spans;
            }
        }
    }

    /// [`Self::apply`] with a mask whose spans are known (those of the body it was copied from).
    pub fn apply_within(
        &mut self,
        depth: &mut [f32],
        mask: &[u8],
        spans: &MaskSpans,
        k: &Intrinsics,
        model: &NoiseModel,
        rng: &mut Rng,
    ) {
        self.noise(depth, Some((mask, spans)), k, model, rng)
    }

    fn noise(
        &mut self,
        depth: &mut [f32],
        masked: Option<(&[u8], &MaskSpans)>,
        k: &Intrinsics,
        model: &NoiseModel,
        rng: &mut Rng,
    ) {
        let mask = masked.map(|(m, _)| m);
        let spans = masked.map_or(&[][..], |(_, s)| &s.rows[..]);
        let (w, h) = (k.width as usize, k.height as usize);
        // Work only where anything can change: the whole frame, or per row the span of the
        // mask in that row and its neighbour rows, grown by one pixel. Pixels are visited in
        // row-major order either way, so the draws from `rng` do not depend on it.
        let bounds = match masked {
            None => [0, w, 0, h],
            Some((_, s)) => match s.bounds {
                Some(b) => b,
                None => return,
            },
        };
        if self.shadow.len() != w * h {
            self.shadow.clear();
            self.shadow.resize(w * h, 0);
        }
        self.shadowed.clear();
        if let Some(b) = model.projector_baseline {
            self.shadows(depth, masked, k, b, model, bounds[2]..bounds[3]);
        }
        let x0 = bounds[0].saturating_sub(1);
        let x1 = (bounds[1] + 1).min(w);
        let y0 = bounds[2].saturating_sub(1);
        let y1 = (bounds[3] + 1).min(h);
        let fb = model.disparity_focal.unwrap_or(k.fx) * model.projector_baseline.unwrap_or(0.075);
        let cos_graze = model.grazing_deg.to_radians().cos();
        let lim = model.grazing_deg.to_radians();
        // The same arithmetic as `Intrinsics::unproject`, once per column and row.
        self.ray_x.clear();
        self.ray_x
            .extend((-1..=w as i64).map(|u| (u as f32 - k.cx) / k.fx));
        self.ray_y.clear();
        self.ray_y
            .extend((-1..=h as i64).map(|v| (v as f32 - k.cy) / k.fy));
        let pow_kind = PowKind::of(model.axial.angle_pow);
        // The Gaussian draws' stream: one draw of `rng`, then a hash per pixel.
        let key = rng.next_u64();
        let rows = &mut self.rows;
        for y in y0..y1 {
            // Columns to visit in this row: the union of the spans of rows y − 1 ..= y + 1.
            let (lo, hi) = match mask {
                None => (x0, x1),
                Some(_) => {
                    let (mut lo, mut hi) = (w, 0);
                    for &(a, b) in &spans[y.saturating_sub(1)..(y + 2).min(h)] {
                        if a < b {
                            lo = lo.min(a as usize);
                            hi = hi.max(b as usize);
                        }
                    }
                    (lo.saturating_sub(1), (hi + 1).min(w))
                }
            };
            // Row y − 1's noised values go back once row y has read its original (rows below
            // it do not read it).
            let [prev, cur] = &mut self.noised;
            if lo < hi {
                rows.load(depth, w, h, y, lo, hi);
            }
            write_back(depth, prev);
            if lo >= hi {
                continue;
            }
            let n = hi - lo;
            // Geometry of every visited pixel (no branches, so it vectorises); pixels that are
            // skipped below are computed too and ignored.
            pow_kind.apply(&rows.z[1..n + 1], &mut rows.zpow[..n]);
            geometry(
                rows,
                &self.ray_x[lo..hi + 2],
                &self.ray_y[y..y + 3],
                model,
                cos_graze,
                lim,
                n,
            );
            candidates(&mut *rows, mask, &self.shadow, [w, h], y, [lo, hi]);
            cur.0 = y * w + lo;
            cur.1.clear();
            cur.1.extend_from_slice(&rows.z[1..n + 1]);
            draws(&mut *rows, &mut cur.1, model, key, (y * w + lo) as u32, n);
            // Disparity quantization and range of the Gaussian-noised pixels (vectorises).
            quantize(&mut cur.1, &rows.quantize[..n], model, fb);
            self.noised.swap(0, 1);
        }
        write_back(depth, &mut self.noised[0]);
        // Shadowed pixels outside the noised region, and the flags back to all 0.
        for &i in &self.shadowed {
            depth[i as usize] = 0.0;
            self.shadow[i as usize] = 0;
        }
    }

    /// Marks pixels of rows `rows` hidden from the projector at `baseline` along x: scanning
    /// each row away from the projector, a pixel is shadowed when a pixel nearer the projector
    /// side has a smaller projector coordinate u − f·b/z (it lies on the same projector ray, in
    /// front). With a mask, only shadows cast by masked pixels count: the scan of a row starts
    /// at its first masked pixel (from the projector side) and ends once it is past the last
    /// one and the front-most pixel is no longer a masked one; rows outside `rows` have no
    /// masked pixel and so no shadow.
    fn shadows(
        &mut self,
        depth: &[f32],
        masked: Option<(&[u8], &MaskSpans)>,
        k: &Intrinsics,
        baseline: f32,
        model: &NoiseModel,
        rows: std::ops::Range<usize>,
    ) {
        let w = k.width as usize;
        let (mask, spans) = (
            masked.map(|(m, _)| m),
            masked.map_or(&[][..], |(_, s)| &s.rows),
        );
        let fb = model.disparity_focal.unwrap_or(k.fx) * baseline.abs();
        // Projector on +x: occluders lie to the right; scan right to left. For −x mirror.
        let right_to_left = baseline > 0.0;
        for y in rows {
            let row = &depth[y * w..(y + 1) * w];
            // Scan steps s = 0 .. w map to columns; with a mask, start at the row's first
            // masked pixel in scan order and remember the step of its last one.
            let (start, last_masked) = match mask {
                None => (0, w),
                Some(_) => {
                    let (a, b) = spans[y];
                    if a >= b {
                        continue;
                    }
                    let (a, b) = (a as usize, b as usize);
                    if right_to_left {
                        (w - b, w - 1 - a)
                    } else {
                        (a, b - 1)
                    }
                }
            };
            let mut best = f32::INFINITY;
            let mut best_masked = false;
            // Disparities f·b/z of the next SHADOW_BLOCK scan steps, computed together (the
            // divisions vectorise) as the scan reaches them.
            let mut disparity = [0.0f32; SHADOW_BLOCK];
            let mut block = start;
            'scan: while block < w {
                let end = (block + SHADOW_BLOCK).min(w);
                let (c0, c1) = if right_to_left {
                    (w - end, w - block)
                } else {
                    (block, end)
                };
                disparities(&row[c0..c1], fb, &mut disparity[..c1 - c0]);
                for s in block..end {
                    let x = if right_to_left { w - 1 - s } else { s };
                    let z = row[x];
                    if z <= 0.0 {
                        continue;
                    }
                    let xs = if right_to_left { x as f32 } else { -(x as f32) };
                    let up = xs - disparity[x - c0];
                    if up > best + 0.5 {
                        if mask.is_none() || best_masked {
                            self.shadow[y * w + x] = 1;
                            self.shadowed.push((y * w + x) as u32);
                        }
                    } else {
                        best = up;
                        best_masked = mask.is_some_and(|m| m[y * w + x] != 0);
                        if mask.is_some() && !best_masked && s > last_masked {
                            break 'scan;
                        }
                    }
                }
                block = end;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use glam::Vec3;

    fn k() -> Intrinsics {
        Intrinsics::kinect_v2()
    }

    fn plane(z: f32) -> Vec<f32> {
        vec![z; (k().width * k().height) as usize]
    }

    fn stats(d: &[f32]) -> (f64, f64, usize) {
        let v: Vec<f64> = d.iter().filter(|z| **z > 0.0).map(|z| *z as f64).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / v.len() as f64;
        (m, var.sqrt(), v.len())
    }

    #[test]
    fn parts_are_cleared_where_the_noise_removed_depth_and_only_there() {
        let (clean, mask) = step_scene();
        let (w, h) = (k().width as usize, k().height as usize);
        let parts: Vec<u8> = (0..w * h)
            .map(|i| if mask[i] != 0 { 1 + (i % 18) as u8 } else { 0 })
            .collect();
        let mut d = clean.clone();
        let m = NoiseModel::kinect_v1();
        Noiser::new().apply(&mut d, Some(&mask), &k(), &m, &mut Rng::new(7));
        let spans = MaskSpans::of(&mask, w);
        let mut p = parts.clone();
        clear_parts_without_depth(&mut p, &d, &spans, w);
        let mut cleared = 0;
        for i in 0..w * h {
            let want = if d[i] == 0.0 { 0 } else { parts[i] };
            assert_eq!(p[i], want, "pixel {i}");
            cleared += usize::from(want != parts[i]);
        }
        assert!(cleared > 10, "{cleared}");
        crate::simd::at_every_wide_level(|| {
            let mut q = parts.clone();
            clear_parts_without_depth(&mut q, &d, &spans, w);
            assert_eq!(q, p);
        });
    }

    #[test]
    fn fast_acos_and_pow_match_the_library_functions() {
        for i in 0..=1000 {
            let c = i as f32 / 1000.0;
            assert!((acos_unit(c) - c.acos()).abs() < 1e-4, "{c}");
        }
        for z in [0.4f32, 1.0, 2.7, 8.0] {
            for p in [-0.5f32, 0.5, 1.5, 0.0, 1.0, 2.0, 0.7] {
                assert!((pow(z, p) / z.powf(p) - 1.0).abs() < 1e-6, "{z}^{p}");
            }
        }
    }

    #[test]
    fn every_vector_level_and_the_baseline_row_passes_agree_bit_for_bit() {
        crate::simd::at_every_wide_level(row_passes_agree_with_the_baseline);
    }

    fn row_passes_agree_with_the_baseline() {
        // Slopes, depth steps and holes, so that every branch of the model is taken.
        let k = Intrinsics::kinect_v2();
        let (w, h) = (k.width as usize, k.height as usize);
        let depth: Vec<f32> = (0..w * h)
            .map(|i| {
                let (x, y) = (i % w, i / w);
                if (x * 7 + y * 3) % 23 == 0 {
                    0.0
                } else {
                    let step = if (x / 40 + y / 30) % 2 == 0 { 0.0 } else { 0.7 };
                    0.8 + 0.004 * x as f32 + 0.01 * (y as f32 * 0.3).sin() + step
                }
            })
            .collect();
        let rx: Vec<f32> = (-1..=w as i64).map(|u| (u as f32 - k.cx) / k.fx).collect();
        let ry: Vec<f32> = (-1..=h as i64).map(|v| (v as f32 - k.cy) / k.fy).collect();
        let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        for model in [NoiseModel::kinect_v1(), NoiseModel::kinect_v2()] {
            let (cos_graze, lim) = (
                model.grazing_deg.to_radians().cos(),
                model.grazing_deg.to_radians(),
            );
            for y in [0, 1, 200, h - 1] {
                let (lo, hi) = (3, w - 2);
                let n = hi - lo;
                let mut a = RowWork::default();
                a.load(&depth, w, h, y, lo, hi);
                PowKind::of(model.axial.angle_pow).apply(&a.z[1..n + 1], &mut a.zpow[..n]);
                a.candidate[..n].fill(1.0);
                let mut b = a.clone();
                let (rxs, rys) = (&rx[lo..hi + 2], &ry[y..y + 3]);
                geometry(&mut a, rxs, rys, &model, cos_graze, lim, n);
                geometry_body(&mut b, rxs, rys, &model, cos_graze, lim, n);
                for (va, vb) in [
                    (&a.other, &b.other),
                    (&a.graze, &b.graze),
                    (&a.sigma, &b.sigma),
                ] {
                    assert_eq!(bits(&va[..n]), bits(&vb[..n]), "row {y}");
                }
                let (mut oa, mut ob) = (depth[y * w + lo..y * w + hi].to_vec(), Vec::new());
                ob.extend_from_slice(&oa);
                draws(&mut a, &mut oa, &model, 42, (y * w + lo) as u32, n);
                draws_body(&mut b, &mut ob, &model, 42, (y * w + lo) as u32, n);
                assert_eq!(bits(&a.quantize[..n]), bits(&b.quantize[..n]));
                quantize(&mut oa, &a.quantize[..n], &model, 43.5);
                quantize_body(&mut ob, &b.quantize[..n], &model, 43.5);
                assert_eq!(bits(&oa), bits(&ob), "row {y}");
                assert!(oa.iter().zip(&depth[y * w + lo..]).any(|(o, d)| o != d));
            }
        }
    }

    #[test]
    fn hashed_draws_are_normal_and_uniform_without_neighbour_correlation() {
        let normals = |key: u64| -> Vec<f32> {
            (0..200_000u32)
                .map(|c| pixel_draws(key, 17 + c).0)
                .collect()
        };
        let v = normals(0x1234_5678_9abc_def0);
        let d: Vec<f32> = v.iter().map(|x| x + 10.0).collect();
        let (m, s, _) = stats(&d);
        assert!((m - 10.0).abs() < 0.01 && (s - 1.0).abs() < 0.01, "{m} {s}");
        let lag1: f64 = v.windows(2).map(|p| (p[0] * p[1]) as f64).sum::<f64>() / v.len() as f64;
        assert!(lag1.abs() < 0.01, "lag-1 correlation {lag1}");
        // Keys differing in one low or one high bit give other draws.
        for key in [0x1234_5678_9abc_def1, 0x1234_5679_9abc_def0] {
            let o = normals(key);
            assert!(o.iter().zip(&v).filter(|(a, b)| a == b).count() < 100);
        }
        // The uniforms: mean 1/2, variance 1/12, uncorrelated with the normal and each other.
        for r in 0..3 {
            let u: Vec<f64> = (0..200_000u32)
                .map(|c| pixel_draws(7, c).1[r] as f64)
                .collect();
            let m = u.iter().sum::<f64>() / u.len() as f64;
            let var = u.iter().map(|x| (x - m) * (x - m)).sum::<f64>() / u.len() as f64;
            assert!(
                (m - 0.5).abs() < 0.005 && (var - 1.0 / 12.0).abs() < 0.002,
                "{m} {var}"
            );
            assert!(u.iter().all(|x| (0.0..1.0).contains(x)));
            let cov: f64 = (0..200_000u32)
                .map(|c| {
                    let (g, us) = pixel_draws(7, c);
                    g as f64 * (us[r] as f64 - 0.5)
                        + (us[r] as f64 - 0.5) * (us[(r + 1) % 3] as f64 - 0.5)
                })
                .sum::<f64>()
                / 200_000.0;
            assert!(cov.abs() < 0.005, "{cov}");
        }
    }

    #[test]
    fn axial_std_on_fronto_parallel_planes_matches_the_models() {
        for model in [NoiseModel::kinect_v1(), NoiseModel::kinect_v2()] {
            let m = NoiseModel {
                disparity_step: None,
                projector_baseline: None,
                random_dropout: 0.0,
                ..model
            };
            for z in [1.0f32, 3.0, 5.0] {
                let mut d = plane(z);
                Noiser::new().apply(&mut d, None, &k(), &m, &mut Rng::new(z as u64));
                let (mean, std, n) = stats(&d);
                let want = m.axial.sigma(z, 0.0) as f64;
                assert!(n == d.len());
                assert!((mean - z as f64).abs() < 0.001, "{mean}");
                // The plane is fronto-parallel, so θ only deviates by the noise itself.
                assert!(
                    (std / want - 1.0).abs() < 0.05,
                    "z {z}: std {std} want {want}"
                );
            }
        }
        // Published figures: Kinect v1 ≈ 1.4 cm at 3 m, ≈ 4 cm at 5 m.
        let a = NoiseModel::kinect_v1().axial;
        assert!((a.sigma(3.0, 0.0) - 0.0140).abs() < 5e-4);
        assert!((a.sigma(5.0, 0.0) - 0.0414).abs() < 5e-4);
    }

    #[test]
    fn quantization_puts_depth_on_the_disparity_lattice() {
        let m = NoiseModel {
            projector_baseline: None,
            ..NoiseModel::kinect_v1()
        };
        let mut d = plane(3.0);
        Noiser::new().apply(&mut d, None, &k(), &m, &mut Rng::new(1));
        let fb = 580.0 * 0.075f32;
        for z in d.iter().filter(|z| **z > 0.0) {
            let steps = fb / z / 0.125;
            assert!((steps - steps.round()).abs() < 1e-2, "{z}");
        }
        // Sheppard: var ≈ σ² + Δ²/12 with Δ = z²/(8 f b).
        let (_, std, _) = stats(&d);
        let (sigma, delta) = (m.axial.sigma(3.0, 0.0) as f64, 9.0 / (8.0 * fb as f64));
        let want = (sigma * sigma + delta * delta / 12.0).sqrt();
        assert!((std / want - 1.0).abs() < 0.05, "{std} {want}");
    }

    /// A box at 2 m in front of a wall at 4 m.
    fn step_scene() -> (Vec<f32>, Vec<u8>) {
        let k = k();
        let mut d = plane(4.0);
        let mut m = vec![0u8; d.len()];
        for y in 100..300 {
            for x in 200..300 {
                d[y * k.width as usize + x] = 2.0;
                m[y * k.width as usize + x] = 1;
            }
        }
        (d, m)
    }

    #[test]
    fn edge_hole_fraction_and_projector_shadow_match_the_configuration() {
        let k = k();
        let (clean, mask) = step_scene();
        let m = NoiseModel {
            disparity_step: None,
            ..NoiseModel::kinect_v1()
        };
        let mut d = clean.clone();
        Noiser::new().apply(&mut d, Some(&mask), &k, &m, &mut Rng::new(5));
        let w = k.width as usize;
        // Given the mask's spans, the same result.
        let mut within = clean.clone();
        let spans = MaskSpans::of(&mask, w);
        Noiser::new().apply_within(&mut within, &mask, &spans, &k, &m, &mut Rng::new(5));
        assert_eq!(within, d);
        // Shadow: left of the box (projector at +x), f·b·(1/2 − 1/4) = 365·0.075/4 ≈ 6.8 px.
        let fb = 580.0 * 0.075;
        let width = (fb * (0.5 - 0.25)) as usize;
        for y in 110..290 {
            for x in 200 - width + 1..199 {
                assert_eq!(d[y * w + x], 0.0, "({x},{y}) should be in shadow");
            }
            assert!(d[y * w + 200 - width - 2] > 0.0);
            // No shadow on the right side.
            assert!(d[y * w + 302] > 0.0);
        }
        // Edge pixels on the box's other three sides: dropped at the configured rate.
        let mut edges = Vec::new();
        for y in 110..290 {
            edges.push(y * w + 299);
            edges.push(y * w + 300);
        }
        let holes = edges.iter().filter(|i| d[**i] == 0.0).count() as f32 / edges.len() as f32;
        assert!((holes - 0.5).abs() < 0.06, "edge hole fraction {holes}");
        // Far from the box, the real background is untouched.
        assert_eq!(d[10 * w + 10], clean[10 * w + 10]);
    }

    #[test]
    fn flying_pixels_lie_between_the_two_sides() {
        let k = k();
        let (clean, _) = step_scene();
        let m = NoiseModel {
            axial: AxialNoise {
                c0: 0.0,
                c1: 0.0,
                c2: 0.0,
                z0: 0.0,
                angle_coeff: 0.0,
                angle_pow: 0.0,
            },
            edge_dropout: 0.0,
            flying_pixels: 1.0,
            random_dropout: 0.0,
            ..NoiseModel::kinect_v2()
        };
        let mut d = clean.clone();
        Noiser::new().apply(&mut d, None, &k, &m, &mut Rng::new(3));
        let w = k.width as usize;
        let mut flying = 0;
        for y in 110..290 {
            for x in [199, 200, 299, 300] {
                let z = d[y * w + x];
                assert!((2.0..=4.0).contains(&z));
                if z > 2.01 && z < 3.99 {
                    flying += 1;
                }
            }
        }
        assert!(flying > 600, "{flying} of 720 edge pixels fly");
    }

    #[test]
    fn reproducible_with_a_seed_and_grazing_surfaces_drop_out() {
        let k = k();
        // A floor seen at a grazing angle: depth grows fast towards the top rows.
        let mut d = vec![0f32; (k.width * k.height) as usize];
        for v in 0..k.height as usize {
            let ray_y = (v as f32 - k.cy) / k.fy;
            let z = if ray_y > 0.005 { 0.3 / ray_y } else { 0.0 };
            for u in 0..k.width as usize {
                d[v * k.width as usize + u] = if z < 8.0 { z } else { 0.0 };
            }
        }
        let m = NoiseModel::kinect_v2();
        let run = |seed| {
            let mut x = d.clone();
            Noiser::new().apply(&mut x, None, &k, &m, &mut Rng::new(seed));
            x
        };
        assert_eq!(run(1), run(1));
        assert_ne!(run(1), run(2));
        let out = run(1);
        let row_holes = |v: usize| {
            let r = &out[v * 512..(v + 1) * 512];
            r.iter().filter(|z| **z == 0.0).count() as f32 / 512.0
        };
        // Row 250: incidence ≈ 84° (grazing) vs row 420: ≈ 30° … 60° below the limit.
        let theta = |v: f32| {
            let n = Vec3::new(0.0, -1.0, 0.0);
            let r = k.unproject(256.0, v, 1.0).normalize();
            n.dot(r).abs().acos().to_degrees()
        };
        assert!(theta(250.0) > 83.0 && theta(420.0) < 65.0);
        assert!(row_holes(250) > 0.2, "{}", row_holes(250));
        assert!(row_holes(420) < 0.01, "{}", row_holes(420));
    }

    #[test]
    fn a_noiser_reused_on_a_smaller_image_gives_a_fresh_noisers_result() {
        // As in the trainer: a 640×480 composite, then a 512×424 clean body on the same worker.
        let big = Intrinsics {
            width: 640,
            height: 480,
            fx: 585.0,
            fy: 585.0,
            cx: 319.5,
            cy: 239.5,
        };
        let small = k();
        let wall = |k: &Intrinsics| {
            let (w, h) = (k.width as usize, k.height as usize);
            let mask: Vec<u8> = (0..w * h)
                .map(|i| u8::from((i % w) > w / 3 && (i / w) > h / 4))
                .collect();
            (vec![2.5f32; w * h], mask)
        };
        let m = NoiseModel::kinect_v1();
        let mut reused = Noiser::new();
        for k in [big, small] {
            let (mut a, mask) = wall(&k);
            let mut b = a.clone();
            reused.apply(&mut a, Some(&mask), &k, &m, &mut Rng::new(3));
            Noiser::new().apply(&mut b, Some(&mask), &k, &m, &mut Rng::new(3));
            assert_eq!(a, b, "{}×{}", k.width, k.height);
        }
    }
}
