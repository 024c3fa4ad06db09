//! Real depth backgrounds: folder loading, intrinsics, train/val/test folds and floor planes.
//!
//! A background folder holds depth images (16-bit PNG in millimeters, or float EXR in meters)
//! and optionally `camera-intrinsics.txt` (a 3×3 matrix, as in the 7-Scenes data). Depth is
//! returned in meters with 0 = no data.
//!
//! A frame may have a sidecar `<stem>.json` ([`BackgroundMeta`], written by
//! `dihgen backgrounds build` for procedural rooms) that gives its floor plane exactly; frames
//! without one get their floor from the RANSAC fit [`fit_floor`].

use std::path::{Path, PathBuf};

use anyhow::{bail, ensure, Context, Result};
use glam::Vec3;
use serde::{Deserialize, Serialize};

use dihgen_format::background::{sidecar_name, BackgroundMeta};
use dihgen_types::camera::Intrinsics;
use dihgen_types::floor::FloorPlane;
use dihgen_types::fold::Fold;
use dihgen_types::rng::Rng;

/// How a background folder is read.
#[derive(Debug, Clone, PartialEq)]
pub struct BackgroundConfig {
    /// Millimeter values that mean "no data" in PNGs (7-Scenes: 0 and 65535).
    pub invalid_mm: Vec<u16>,
    /// Intrinsics to use when the folder has no `camera-intrinsics.txt` (or to override it).
    pub intrinsics: Option<Intrinsics>,
    /// Fractions of the train, val and test folds (must sum to 1).
    pub folds: [f64; 3],
    /// How frames are assigned to folds.
    pub fold_policy: FoldPolicy,
}

impl Default for BackgroundConfig {
    fn default() -> Self {
        Self {
            invalid_mm: vec![0, 65535],
            intrinsics: None,
            folds: [0.85, 0.05, 0.10],
            fold_policy: FoldPolicy::Sorted,
        }
    }
}

/// Fold assignment of the frames of a folder: `sorted` or `hash` in config files.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum FoldPolicy {
    /// Frames in file-name order are cut into consecutive blocks (train, then val, then test).
    /// Background folders are usually video sequences: consecutive blocks keep near-identical
    /// neighbouring frames in the same fold.
    Sorted,
    /// Each frame's fold comes from the SHA-256 of its file name, so adding or removing frames
    /// never moves the others; fold sizes are then only approximately the fractions.
    Hash,
}

/// One background depth frame.
#[derive(Debug, Clone, PartialEq)]
pub struct Background {
    /// File name (no directory).
    pub name: String,
    pub width: u32,
    pub height: u32,
    /// Depth in meters, row-major, 0 = no data.
    pub depth: Vec<f32>,
    /// The floor in the camera frame: the sidecar's known plane, else the RANSAC fit (`None`
    /// when the fit finds none, or for [`load_frame`], which does not look for floors).
    pub floor: Option<FloorPlane>,
    /// The sidecar of a procedural frame, `None` for frames without one.
    pub meta: Option<BackgroundMeta>,
}

/// A folder of backgrounds: sorted frame paths, intrinsics and folds (frames load on demand).
#[derive(Debug, Clone)]
pub struct BackgroundSet {
    pub dir: PathBuf,
    pub intrinsics: Intrinsics,
    /// Frame files sorted by name, with their fold (for the embedded set: file names).
    pub frames: Vec<(PathBuf, Fold)>,
    config: BackgroundConfig,
    /// Frames come from [`crate::embedded::BACKGROUNDS`], not from `dir`.
    embedded: bool,
}

/// Name of the folder shown for the embedded default set.
pub(crate) const EMBEDDED_DIR: &str = "<embedded backgrounds>";

/// The bytes of a file of the embedded default set, by file name.
fn embedded_file(name: &str) -> Option<&'static [u8]> {
    crate::embedded::BACKGROUNDS
        .iter()
        .find(|(n, _)| *n == name)
        .map(|(_, b)| *b)
}

/// Parses a 3×3 intrinsics matrix (whitespace-separated, row-major) into fx, fy, cx, cy.
pub(crate) fn parse_intrinsics_matrix(text: &str, what: &str) -> Result<[f32; 4]> {
    let mut v = Vec::with_capacity(9);
    for (line_no, line) in text.lines().enumerate() {
        for tok in line.split_whitespace() {
            let x: f64 = tok.parse().with_context(|| {
                format!("{what}: line {}: {tok:?} is not a number", line_no + 1)
            })?;
            v.push(x);
        }
    }
    ensure!(
        v.len() == 9,
        "{what}: expected a 3×3 matrix (9 numbers), found {}",
        v.len()
    );
    ensure!(
        v[1] == 0.0 && v[3] == 0.0 && v[6] == 0.0 && v[7] == 0.0 && v[8] == 1.0,
        "{what}: not a pinhole intrinsics matrix [fx 0 cx; 0 fy cy; 0 0 1]: {v:?}"
    );
    ensure!(
        v[0] > 0.0 && v[4] > 0.0,
        "{what}: focal lengths must be positive, got fx = {}, fy = {}",
        v[0],
        v[4]
    );
    Ok([v[0] as f32, v[4] as f32, v[2] as f32, v[5] as f32])
}

/// Loads one depth frame (PNG in mm with `invalid_mm` as no data, or EXR in meters); its floor
/// and sidecar are left `None` (see [`BackgroundSet::load`]).
pub fn load_frame(path: &Path, invalid_mm: &[u16]) -> Result<Background> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let name = path
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    decode_frame(&name, &bytes, invalid_mm, &path.display().to_string())
}

/// Decodes a depth frame named `name` (its extension picks the format); `path` names it in errors.
fn decode_frame(name: &str, bytes: &[u8], invalid_mm: &[u16], path: &str) -> Result<Background> {
    let name = name.to_string();
    let lower = name.to_ascii_lowercase();
    let (width, height, depth) = if lower.ends_with(".png") {
        let p = dihgen_format::codec::decode_depth_png(bytes)
            .with_context(|| format!("decoding {path}"))?;
        let d = p
            .data
            .iter()
            .map(|&v| {
                if invalid_mm.contains(&v) {
                    0.0
                } else {
                    v as f32 * 1e-3
                }
            })
            .collect();
        (p.width, p.height, d)
    } else if lower.ends_with(".exr") {
        let p = dihgen_format::codec::decode_depth_exr(bytes)
            .with_context(|| format!("decoding {path}"))?;
        let d = p
            .data
            .iter()
            .map(|&v| if v.is_finite() && v > 0.0 { v } else { 0.0 })
            .collect();
        (p.width, p.height, d)
    } else {
        bail!("{path}: not a depth image (expected .png or .exr)");
    };
    Ok(Background {
        name,
        width,
        height,
        depth,
        floor: None,
        meta: None,
    })
}

/// Fold of item `index` of `n` under the sorted policy: consecutive blocks with boundaries at
/// round(n·train) and round(n·(train + val)).
fn sorted_fold(index: usize, n: usize, folds: [f64; 3]) -> Fold {
    let a = (n as f64 * folds[0]).round() as usize;
    let b = (n as f64 * (folds[0] + folds[1])).round() as usize;
    if index < a {
        Fold::Train
    } else if index < b {
        Fold::Val
    } else {
        Fold::Test
    }
}

/// Fold of a file name under the hash policy: the first 8 bytes of SHA-256(name) as a fraction.
pub(crate) fn hash_fold(name: &str, folds: [f64; 3]) -> Fold {
    use sha2::{Digest, Sha256};
    let h = Sha256::digest(name.as_bytes());
    let x = u64::from_be_bytes(h[..8].try_into().expect("8 bytes")) as f64 / 2f64.powi(64);
    if x < folds[0] {
        Fold::Train
    } else if x < folds[0] + folds[1] {
        Fold::Val
    } else {
        Fold::Test
    }
}

impl BackgroundSet {
    /// Lists the depth frames of `dir` (`*.png`, `*.exr`, sorted by name) and reads the
    /// intrinsics (config override, else `camera-intrinsics.txt`; the size comes from the first
    /// frame).
    pub fn open(dir: &Path, config: &BackgroundConfig) -> Result<Self> {
        let mut paths: Vec<PathBuf> = std::fs::read_dir(dir)
            .with_context(|| format!("listing background folder {}", dir.display()))?
            .map(|e| e.map(|e| e.path()))
            .collect::<std::io::Result<_>>()
            .with_context(|| format!("listing background folder {}", dir.display()))?;
        paths.retain(|p| {
            let n = p.to_string_lossy().to_ascii_lowercase();
            p.is_file() && (n.ends_with(".png") || n.ends_with(".exr"))
        });
        paths.sort();
        Self::from_listing(dir, paths, config, false)
    }

    /// The default procedural backgrounds compiled into the binary (backgrounds/ of the
    /// repository, Kinect v2 intrinsics), with their known floors.
    pub fn embedded(config: &BackgroundConfig) -> Result<Self> {
        let mut names: Vec<PathBuf> = crate::embedded::BACKGROUNDS
            .iter()
            .filter(|(n, _)| n.ends_with(".png") || n.ends_with(".exr"))
            .map(|(n, _)| PathBuf::from(n))
            .collect();
        names.sort();
        Self::from_listing(Path::new(EMBEDDED_DIR), names, config, true)
    }

    /// Reads a file of the set: from disk, or from the embedded table. `Ok(None)` if absent.
    fn read(&self, path: &Path) -> Result<Option<Vec<u8>>> {
        read_file(&self.dir, path, self.embedded)
    }

    fn from_listing(
        dir: &Path,
        paths: Vec<PathBuf>,
        config: &BackgroundConfig,
        embedded: bool,
    ) -> Result<Self> {
        let sum: f64 = config.folds.iter().sum();
        ensure!(
            config.folds.iter().all(|f| *f >= 0.0) && (sum - 1.0).abs() < 1e-9,
            "background folds must be non-negative and sum to 1, got {:?}",
            config.folds
        );
        ensure!(
            !paths.is_empty(),
            "background folder {} has no .png or .exr depth images",
            dir.display()
        );
        let first_bytes = read_file(dir, &paths[0], embedded)?
            .with_context(|| format!("{}: missing", paths[0].display()))?;
        let first = decode_frame(
            &paths[0].file_name().unwrap_or_default().to_string_lossy(),
            &first_bytes,
            &config.invalid_mm,
            &display(dir, &paths[0], embedded),
        )?;
        let intrinsics = match config.intrinsics {
            Some(k) => k,
            None => {
                let f = dir.join("camera-intrinsics.txt");
                let name = if embedded {
                    PathBuf::from("camera-intrinsics.txt")
                } else {
                    f.clone()
                };
                let what = display(dir, &name, embedded);
                let bytes = read_file(dir, &name, embedded)?.with_context(|| {
                    format!(
                        "reading {what} (a background folder needs it, or intrinsics in the config)"
                    )
                })?;
                let text =
                    String::from_utf8(bytes).with_context(|| format!("{what}: not UTF-8 text"))?;
                let [fx, fy, cx, cy] = parse_intrinsics_matrix(&text, &what)?;
                Intrinsics {
                    width: first.width,
                    height: first.height,
                    fx,
                    fy,
                    cx,
                    cy,
                }
            }
        };
        ensure!(
            (intrinsics.width, intrinsics.height) == (first.width, first.height),
            "{}: frame is {}×{}, intrinsics say {}×{}",
            display(dir, &paths[0], embedded),
            first.width,
            first.height,
            intrinsics.width,
            intrinsics.height
        );
        let n = paths.len();
        let frames = paths
            .into_iter()
            .enumerate()
            .map(|(i, p)| {
                let fold = match config.fold_policy {
                    FoldPolicy::Sorted => sorted_fold(i, n, config.folds),
                    FoldPolicy::Hash => hash_fold(
                        &p.file_name().unwrap_or_default().to_string_lossy(),
                        config.folds,
                    ),
                };
                (p, fold)
            })
            .collect();
        Ok(Self {
            dir: dir.to_path_buf(),
            intrinsics,
            frames,
            config: config.clone(),
            embedded,
        })
    }

    /// Paths of the frames in `fold`, in name order.
    pub fn fold(&self, fold: Fold) -> Vec<&Path> {
        self.frames
            .iter()
            .filter(|(_, f)| *f == fold)
            .map(|(p, _)| p.as_path())
            .collect()
    }

    /// Loads frame `index` (in name order), checking its size against the intrinsics, with its
    /// floor: the sidecar's known plane when `<stem>.json` exists, else [`fit_floor`] with
    /// [`FloorFit::default`] (several ms per frame; see [`BackgroundSet::load_depth`]).
    pub fn load(&self, index: usize) -> Result<Background> {
        let mut b = self.load_depth(index)?;
        let (path, _) = &self.frames[index];
        let side = path.with_file_name(sidecar_name(&b.name));
        if let Some(json) = self.read(&side)? {
            let side_what = display(&self.dir, &side, self.embedded);
            let meta = BackgroundMeta::parse(&json, &side_what)?;
            ensure!(
                (meta.intrinsics.width, meta.intrinsics.height) == (b.width, b.height),
                "{side_what}: sidecar is for a {}×{} frame, {} is {}×{}",
                meta.intrinsics.width,
                meta.intrinsics.height,
                display(&self.dir, path, self.embedded),
                b.width,
                b.height
            );
            b.floor = Some(meta.floor.plane());
            b.meta = Some(meta);
        } else {
            b.floor = fit_floor(&b.depth, &self.intrinsics, &FloorFit::default());
        }
        Ok(b)
    }

    /// Loads frame `index` like [`BackgroundSet::load`] but only its depth (`floor` and `meta`
    /// stay `None`): for callers that need no floor and should not pay for the RANSAC fit.
    pub fn load_depth(&self, index: usize) -> Result<Background> {
        let (path, _) = self.frames.get(index).with_context(|| {
            format!(
                "background {}: no frame {index} (it has {})",
                self.dir.display(),
                self.frames.len()
            )
        })?;
        let what = display(&self.dir, path, self.embedded);
        let bytes = self
            .read(path)?
            .with_context(|| format!("reading {what}: missing"))?;
        let name = path
            .file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned();
        let b = decode_frame(&name, &bytes, &self.config.invalid_mm, &what)?;
        ensure!(
            (b.width, b.height) == (self.intrinsics.width, self.intrinsics.height),
            "{what}: frame is {}×{}, the folder's intrinsics are {}×{}",
            b.width,
            b.height,
            self.intrinsics.width,
            self.intrinsics.height
        );
        Ok(b)
    }

    /// Whether the frames come from the embedded default set.
    pub fn is_embedded(&self) -> bool {
        self.embedded
    }

    /// Frame `i`'s id, as samples record it: its path relative to the folder, or
    /// `default/<name>` for the embedded set.
    pub fn frame_id(&self, i: usize) -> String {
        let path = &self.frames[i].0;
        let rel = path
            .strip_prefix(&self.dir)
            .unwrap_or(path)
            .to_string_lossy()
            .into_owned();
        if self.embedded {
            format!("default/{rel}")
        } else {
            rel
        }
    }

    /// The set named by a `--backgrounds` / `pipeline.backgrounds` value: `default` is the
    /// embedded procedural set, anything else a folder.
    pub fn open_source(source: &Path, config: &BackgroundConfig) -> Result<Self> {
        if source.as_os_str() == "default" {
            Self::embedded(config)
        } else {
            Self::open(source, config)
        }
    }
}

/// Reads `path` (a file name when `embedded`); `Ok(None)` when it does not exist.
fn read_file(dir: &Path, path: &Path, embedded: bool) -> Result<Option<Vec<u8>>> {
    if embedded {
        return Ok(embedded_file(&path.to_string_lossy()).map(<[u8]>::to_vec));
    }
    match std::fs::read(path) {
        Ok(b) => Ok(Some(b)),
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => Ok(None),
        Err(e) => {
            Err(e).with_context(|| format!("reading {} (in {})", path.display(), dir.display()))
        }
    }
}

/// How a file of a set is named in messages.
fn display(dir: &Path, path: &Path, embedded: bool) -> String {
    if embedded {
        format!("{} {}", dir.display(), path.display())
    } else {
        path.display().to_string()
    }
}

/// Settings of the RANSAC floor fit.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FloorFit {
    /// Gravity direction in the camera frame (OpenCV: +y is down in a level camera).
    pub gravity: Vec3,
    /// Largest angle between the plane normal and "up" (−gravity), degrees.
    pub max_tilt_deg: f32,
    /// Inlier distance, meters.
    pub threshold: f32,
    /// Camera height above the floor must lie in this range, meters.
    pub height_range: [f32; 2],
    /// Only pixels below this fraction of the image height seed hypotheses (floor is low).
    pub lower_fraction: f32,
    /// Pixel stride when sampling points.
    pub stride: usize,
    pub iterations: usize,
    pub seed: u64,
}

impl Default for FloorFit {
    fn default() -> Self {
        Self {
            gravity: Vec3::Y,
            max_tilt_deg: 35.0,
            threshold: 0.03,
            height_range: [0.2, 3.0],
            lower_fraction: 0.5,
            stride: 4,
            iterations: 300,
            seed: 1,
        }
    }
}

/// Estimates the floor plane of a depth frame by RANSAC on back-projected points.
///
/// Hypotheses are planes through three points sampled from the lower part of the image whose
/// normal is within `max_tilt_deg` of up (−gravity) and that lie `height_range` below the camera.
/// Each is scored by its inliers minus the points clearly below it (more than 3 thresholds):
/// the floor is the lowest large horizontal surface, so a table top, which has floor below it,
/// loses. The best plane is refined by least squares on its inliers. Returns `None` when no
/// hypothesis passes.
pub fn fit_floor(depth: &[f32], k: &Intrinsics, fit: &FloorFit) -> Option<FloorPlane> {
    let (w, h) = (k.width as usize, k.height as usize);
    let stride = fit.stride.max(1);
    let mut pts = Vec::new();
    let mut low = Vec::new();
    for v in (0..h).step_by(stride) {
        for u in (0..w).step_by(stride) {
            let z = depth[v * w + u];
            if z > 0.0 && z.is_finite() {
                if v as f32 >= fit.lower_fraction * h as f32 {
                    low.push(pts.len());
                }
                pts.push(k.unproject(u as f32, v as f32, z));
            }
        }
    }
    if low.len() < 3 {
        return None;
    }
    let up = -fit.gravity.normalize();
    let cos_tilt = fit.max_tilt_deg.to_radians().cos();
    let mut rng = Rng::new(fit.seed);
    let mut best: Option<(i64, Vec3, f32)> = None;
    for _ in 0..fit.iterations {
        let a = pts[low[rng.below(low.len() as u64) as usize]];
        let b = pts[low[rng.below(low.len() as u64) as usize]];
        let c = pts[low[rng.below(low.len() as u64) as usize]];
        let n = (b - a).cross(c - a);
        if n.length_squared() < 1e-12 {
            continue;
        }
        let mut n = n.normalize();
        if n.dot(up) < 0.0 {
            n = -n;
        }
        if n.dot(up) < cos_tilt {
            continue;
        }
        let d = -n.dot(a);
        if !(fit.height_range[0]..=fit.height_range[1]).contains(&d) {
            continue;
        }
        let (mut inl, mut below) = (0i64, 0i64);
        for p in &pts {
            let s = n.dot(*p) + d;
            if s.abs() < fit.threshold {
                inl += 1;
            } else if s < -3.0 * fit.threshold {
                below += 1;
            }
        }
        let score = inl - below;
        if best.is_none_or(|(b, _, _)| score > b) {
            best = Some((score, n, d));
        }
    }
    let (_, mut n, mut d) = best?;
    // Two rounds of least-squares refinement (smallest-eigenvector of the inlier covariance).
    for _ in 0..2 {
        let inl: Vec<Vec3> = pts
            .iter()
            .copied()
            .filter(|p| (n.dot(*p) + d).abs() < fit.threshold)
            .collect();
        if inl.len() < 3 {
            break;
        }
        let c = inl.iter().copied().sum::<Vec3>() / inl.len() as f32;
        let mut cov = glam::Mat3::ZERO;
        for p in &inl {
            let q = *p - c;
            cov += glam::Mat3::from_cols(q * q.x, q * q.y, q * q.z);
        }
        let m = smallest_eigenvector(cov);
        let m = if m.dot(up) < 0.0 { -m } else { m };
        n = m;
        d = -n.dot(c);
    }
    let inliers = pts
        .iter()
        .filter(|p| (n.dot(**p) + d).abs() < fit.threshold)
        .count();
    Some(FloorPlane {
        normal: n,
        offset: d,
        inliers,
        inlier_fraction: inliers as f32 / pts.len() as f32,
    })
}

/// Eigenvector of the smallest eigenvalue of a symmetric 3×3 matrix (inverse power iteration on
/// a shifted matrix, which converges for the covariances of plane-like point sets).
fn smallest_eigenvector(m: glam::Mat3) -> Vec3 {
    // Power iteration on (trace·I − M) finds the largest eigenvalue of that, i.e. M's smallest.
    let t = m.x_axis.x + m.y_axis.y + m.z_axis.z;
    let s = glam::Mat3::from_diagonal(Vec3::splat(t)) - m;
    let mut v = Vec3::new(0.3, 0.9, 0.3).normalize();
    for _ in 0..100 {
        let nv = s * v;
        if nv.length_squared() < 1e-30 {
            break;
        }
        v = nv.normalize();
    }
    v
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn intrinsics_matrix_parses_and_rejects_garbage() {
        let k = parse_intrinsics_matrix("585 0 320\n0 585 240\n0 0 1\n", "k.txt").unwrap();
        assert_eq!(k, [585.0, 585.0, 320.0, 240.0]);
        let e = parse_intrinsics_matrix("585 0 320\n0 x 240\n0 0 1", "k.txt").unwrap_err();
        assert!(format!("{e:#}").contains("line 2"), "{e:#}");
        assert!(parse_intrinsics_matrix("1 2 3", "k.txt").is_err());
    }

    #[test]
    fn sorted_folds_cut_consecutive_blocks() {
        let f: Vec<Fold> = (0..50)
            .map(|i| sorted_fold(i, 50, [0.85, 0.05, 0.10]))
            .collect();
        assert_eq!(f.iter().filter(|x| **x == Fold::Train).count(), 43);
        assert_eq!(f.iter().filter(|x| **x == Fold::Val).count(), 2);
        assert_eq!(f.iter().filter(|x| **x == Fold::Test).count(), 5);
        assert!(f.windows(2).all(|w| w[0] <= w[1]));
    }

    #[test]
    fn floor_of_a_synthetic_room_is_exact() {
        // Camera 1.3 m above a floor, pitched down 20°; a wall 4 m ahead; a table top 0.75 m high.
        let k = Intrinsics::kinect_v2();
        let pitch = 20f32.to_radians();
        // Up in the camera frame for a camera pitched down: rotate −Y about x.
        let up = Vec3::new(0.0, -pitch.cos(), -pitch.sin());
        let height = 1.3;
        let mut depth = vec![0f32; (k.width * k.height) as usize];
        for v in 0..k.height {
            for u in 0..k.width {
                let ray = k.unproject(u as f32, v as f32, 1.0);
                // Floor: up·(t ray) + height = 0.
                let mut z = f32::INFINITY;
                let denom = up.dot(ray);
                if denom < -1e-6 {
                    z = z.min(-height / denom);
                }
                // Table: up·p + height − 0.75 = 0, only for |x| < 0.5 around 2 m.
                if denom < -1e-6 {
                    let t = -(height - 0.75) / denom;
                    let p = ray * t;
                    if p.x.abs() < 0.5 && (1.8..2.6).contains(&p.z) {
                        z = z.min(t);
                    }
                }
                depth[(v * k.width + u) as usize] = if z < 4.0 { z } else { 4.0 };
            }
        }
        let plane = fit_floor(&depth, &k, &FloorFit::default()).unwrap();
        assert!(plane.normal.dot(up) > 0.9999, "{:?}", plane.normal);
        assert!((plane.offset - height).abs() < 1e-3, "{}", plane.offset);
        // A floor point is at height 0; the world-to-camera matrix maps it onto y = 0.
        let cam_to_world = plane.world_to_camera().inverse();
        let p = k.unproject(250.0, 400.0, depth[400 * 512 + 250]);
        assert!(plane.height(p).abs() < 1e-3);
        assert!(cam_to_world.transform_point3(p).y.abs() < 1e-3);
        assert!((cam_to_world.transform_point3(Vec3::ZERO).y - height).abs() < 1e-3);
    }
}
