//! Synthetic, body-like depth samples for the dataset-format tests.
//!
//! Each person is a standing stick figure of capsules (torso, limbs, head) placed in front of a
//! Kinect v2-like camera and ray-cast analytically, so depth, mask, keypoints and visibility are
//! mutually consistent like the renderer's output.

use std::ops::Range;
use std::path::Path;

use glam::{Mat4, Vec3, Vec4};

use dihgen_format::manifest::{write_manifest, Manifest};
use dihgen_format::shard::{SampleRecord, ShardCounts, ShardInfo, ShardWriter};
use dihgen_types::camera::Intrinsics;
use dihgen_types::label::{mask_bbox, KEYPOINTS};
use dihgen_types::rng::Rng;
use dihgen_types::sample::{Keypoint, Person, SampleMeta, SCHEMA};

/// Camera height above the floor (m); the camera looks along world −z.
const CAM_HEIGHT: f32 = 1.2;

fn world_to_camera() -> Mat4 {
    // 180° about x: camera x = world x, camera y = −(world y − h), camera z = −world z.
    Mat4::from_cols(
        Vec4::new(1.0, 0.0, 0.0, 0.0),
        Vec4::new(0.0, -1.0, 0.0, 0.0),
        Vec4::new(0.0, 0.0, -1.0, 0.0),
        Vec4::new(0.0, CAM_HEIGHT, 0.0, 1.0),
    )
}

/// World keypoints of a standing person at floor position (x, z), arms posed by `rng`.
fn body(rng: &mut Rng, x: f32, z: f32) -> [Vec3; 17] {
    let p = |dx: f32, y: f32, dz: f32| Vec3::new(x + dx, y, z + dz);
    let mut k = [Vec3::ZERO; 17];
    k[0] = p(0.0, 1.48, 0.0); // Neck
    k[1] = p(0.0, 1.62, 0.02); // Head
    k[2] = p(0.0, 1.75, 0.0); // HeadTop
                              // The person faces the camera (world +z), so their left side is world +x (image right).
    for (side, hip, knee, ankle, sh, el, wr, eye) in [
        (1.0f32, 3, 4, 5, 6, 7, 8, 15),
        (-1.0, 9, 10, 11, 12, 13, 14, 16),
    ] {
        k[hip] = p(0.1 * side, 0.95, 0.0);
        let stride = rng.uniform(-0.15, 0.15) as f32;
        k[knee] = p(0.11 * side, 0.52, stride);
        k[ankle] = p(0.12 * side, 0.08, stride * 0.5);
        k[sh] = p(0.19 * side, 1.43, 0.0);
        let a = rng.uniform(0.2, 2.6) as f32; // arm raise angle from hanging down
        let b = a + rng.uniform(-0.6, 0.9) as f32;
        let fwd = rng.uniform(0.0, 0.35) as f32;
        k[el] = k[sh] + Vec3::new(side * 0.29 * a.sin(), -0.29 * a.cos(), fwd * 0.5);
        k[wr] = k[el] + Vec3::new(side * 0.26 * b.sin(), -0.26 * b.cos(), fwd);
        k[eye] = p(0.035 * side, 1.65, 0.09);
    }
    k
}

/// Capsules (endpoint keypoints, radius in m) making up a body.
fn capsules(k: &[Vec3; 17]) -> Vec<(Vec3, Vec3, f32)> {
    let mid_hip = (k[3] + k[9]) * 0.5;
    let mut c = vec![
        (
            k[0] + Vec3::new(0.0, -0.05, 0.0),
            mid_hip + Vec3::new(0.0, 0.05, 0.0),
            0.16,
        ),
        (k[0], k[1], 0.06),
        (
            k[1] + Vec3::new(0.0, 0.02, 0.0),
            k[1] + Vec3::new(0.0, 0.05, 0.0),
            0.11,
        ),
        (k[6], k[12], 0.07),
    ];
    for &(a, b, r) in &[(3, 4, 0.08), (4, 5, 0.06), (9, 10, 0.08), (10, 11, 0.06)] {
        c.push((k[a], k[b], r));
    }
    for &(a, b, r) in &[(6, 7, 0.05), (7, 8, 0.04), (12, 13, 0.05), (13, 14, 0.04)] {
        c.push((k[a], k[b], r));
    }
    c
}

/// Nearest ray parameter t (> 0) where the ray `dir` from the origin hits the capsule.
fn hit_capsule(dir: Vec3, a: Vec3, b: Vec3, r: f32) -> Option<f32> {
    let mut best: Option<f32> = None;
    let mut take = |t: f32| {
        if t > 0.0 && best.is_none_or(|b| t < b) {
            best = Some(t);
        }
    };
    // Spheres at both ends.
    for c in [a, b] {
        let bq = dir.dot(c);
        let disc = bq * bq - dir.length_squared() * (c.length_squared() - r * r);
        if disc >= 0.0 {
            take((bq - disc.sqrt()) / dir.length_squared());
        }
    }
    // Cylinder body.
    let axis = b - a;
    let len2 = axis.length_squared();
    if len2 > 1e-12 {
        let ax = axis / len2.sqrt();
        let d_perp = dir - ax * dir.dot(ax);
        let o_perp = -a - ax * (-a).dot(ax);
        let qa = d_perp.length_squared();
        let qb = 2.0 * d_perp.dot(o_perp);
        let qc = o_perp.length_squared() - r * r;
        let disc = qb * qb - 4.0 * qa * qc;
        if qa > 1e-12 && disc >= 0.0 {
            let t = (-qb - disc.sqrt()) / (2.0 * qa);
            let s = (dir * t - a).dot(ax);
            if s >= 0.0 && s * s <= len2 {
                take(t);
            }
        }
    }
    best
}

/// A synthetic sample: `people` persons (1..=3), rendered depth (m) and mask.
pub fn sample(seed: u64, index: u64, people: usize) -> (SampleMeta, Vec<f32>, Vec<u8>) {
    let intr = Intrinsics::kinect_v2();
    let (w, h) = (intr.width as usize, intr.height as usize);
    let mut rng = Rng::for_item(seed, index);
    let w2c = world_to_camera();
    let mut bodies = Vec::new();
    // Person 1 stands in the open, person 2 partly behind person 1 (occluded keypoints),
    // person 3 near the image border (keypoints outside the image).
    let (x0, z0) = (
        rng.uniform(-0.5, 0.5) as f32,
        -(rng.uniform(2.2, 3.2) as f32),
    );
    let side = if x0 > 0.0 { -1.0 } else { 1.0 };
    for p in 0..people {
        let (x, z) = match p {
            0 => (x0, z0),
            1 => (
                x0 + side * rng.uniform(0.25, 0.45) as f32,
                z0 - rng.uniform(0.8, 1.4) as f32,
            ),
            _ => (
                -side * rng.uniform(1.3, 1.5) as f32,
                -(rng.uniform(1.9, 2.3) as f32),
            ),
        };
        let k = body(&mut rng, x, z);
        let caps: Vec<_> = capsules(&k)
            .into_iter()
            .map(|(a, b, r)| (w2c.transform_point3(a), w2c.transform_point3(b), r))
            .collect();
        bodies.push((k, caps));
    }
    let mut depth = vec![0.0f32; w * h];
    let mut mask = vec![0u8; w * h];
    for v in 0..h {
        for u in 0..w {
            let dir = intr.unproject(u as f32, v as f32, 1.0);
            let mut best = f32::INFINITY;
            for (id, (_, caps)) in bodies.iter().enumerate() {
                for &(a, b, r) in caps {
                    if let Some(t) = hit_capsule(dir, a, b, r) {
                        if t < best {
                            best = t;
                            mask[v * w + u] = id as u8 + 1;
                        }
                    }
                }
            }
            if best.is_finite() {
                depth[v * w + u] = best; // dir.z = 1, so t is the z depth
            }
        }
    }
    let mut persons = Vec::new();
    for (id, (k, _)) in bodies.iter().enumerate() {
        let mask_id = id as u8 + 1;
        let mut keypoints = Vec::new();
        let (mut lo, mut hi) = ([f32::MAX; 2], [f32::MIN; 2]);
        for (j, name) in KEYPOINTS.iter().enumerate() {
            let cam = w2c.transform_point3(k[j]);
            let px = intr.project(cam);
            let (iu, iv) = (px[0].round(), px[1].round());
            let visibility = if iu < 0.0 || iv < 0.0 || iu >= w as f32 || iv >= h as f32 {
                0
            } else {
                let i = iv as usize * w + iu as usize;
                if mask[i] == mask_id && (depth[i] - cam.z).abs() < 0.25 {
                    2
                } else {
                    1
                }
            };
            if visibility > 0 {
                lo = [lo[0].min(px[0]), lo[1].min(px[1])];
                hi = [hi[0].max(px[0]), hi[1].max(px[1])];
            }
            keypoints.push(Keypoint {
                name: name.to_string(),
                world: k[j].to_array(),
                camera: cam.to_array(),
                pixel: px,
                visibility,
            });
        }
        // Pixel edges, as the renderer's labels give them.
        let (bbox_mask, area) = mask_bbox(&mask, w as u32, mask_id);
        let bbox_keypoints = if lo[0] <= hi[0] {
            [lo[0], lo[1], hi[0] - lo[0], hi[1] - lo[1]]
        } else {
            [0.0; 4]
        };
        persons.push(Person {
            mask_id,
            character: format!("synthetic_{:02}", rng.below(20)),
            character_params: None,
            mirrored: false,
            clip: "02_01".to_string(),
            frame: rng.below(300) as u32,
            keypoints,
            bbox_keypoints,
            bbox_mask,
            mask_area: area,
        });
    }
    let cam_to_world = w2c.inverse();
    let meta = SampleMeta {
        schema: SCHEMA,
        key: format!("s{index:09}"),
        index,
        seed,
        intrinsics: intr,
        world_to_camera: w2c.transpose().to_cols_array_2d(),
        camera_position: cam_to_world.transform_point3(Vec3::ZERO).to_array(),
        people: persons,
        props: Vec::new(),
        fold: None,
        background: None,
    };
    (meta, depth, mask)
}

/// Number of people in sample `index` of the test datasets (1, 2, 1, 3, ...).
pub fn people_in(index: u64) -> usize {
    [1, 2, 1, 3][(index % 4) as usize]
}

/// A record for sample `index` (with EXR depth when `exr`).
pub fn record(seed: u64, index: u64, exr: bool) -> SampleRecord {
    let (meta, depth, mask) = sample(seed, index, people_in(index));
    SampleRecord::from_render(meta, &depth, mask, None, exr).expect("valid synthetic sample")
}

/// Writes shard `index` of dataset `name`: the samples `samples` (every other one with an EXR),
/// and counts that record `rejected` more draws, rejected as too small.
pub fn write_shard(
    dir: &Path,
    name: &str,
    seed: u64,
    index: u64,
    samples: Range<u64>,
    rejected: u64,
) -> ShardInfo {
    let mut writer = ShardWriter::create(dir, name, index).unwrap();
    for i in samples.clone() {
        writer.add(&record(seed, i, i % 2 == 0)).unwrap();
    }
    let counts = ShardCounts {
        rendered: samples.end - samples.start + rejected,
        rejected: [("too_small".to_string(), rejected)].into_iter().collect(),
        ..Default::default()
    };
    writer.finish(&counts).unwrap()
}

/// Writes a complete dataset `name` of `total` samples, `per_shard` per shard, plus manifest.
pub fn write_dataset(dir: &Path, name: &str, seed: u64, total: u64, per_shard: u64) -> Manifest {
    let shards = total.div_ceil(per_shard);
    for s in 0..shards {
        let samples = s * per_shard..((s + 1) * per_shard).min(total);
        write_shard(dir, name, seed, s, samples, 1);
    }
    let config = serde_json::json!({ "synthetic": true, "total": total });
    let manifest = Manifest::collect(dir, name, config, seed, per_shard, shards).unwrap();
    write_manifest(dir, &manifest).unwrap();
    manifest
}
