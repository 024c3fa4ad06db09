//! Decimated bodies against the full MakeHuman mesh: depth differences and silhouette overlap
//! rendered with the CPU rasteriser from several views and poses at 2 m.

use glam::Vec3;

use dihgen_authoring::default_cast;
use dihgen_authoring::makehuman::Builder;
use dihgen_render::{MeshRef, RenderOptions, Scene, SoftRenderer};
use dihgen_synth::bvh::Bvh;
use dihgen_synth::character::{Character, Pose};
use dihgen_synth::retarget::Retarget;
use dihgen_synth::skin;
use dihgen_types::camera::{Camera, Intrinsics};

/// Depth comparison of two renders of the same scene.
#[derive(Debug, Default)]
struct Stats {
    /// |Δz| on pixels covered by both, meters.
    diffs: Vec<f32>,
    /// |Δz| on pixels covered by both whose 3×3 neighbourhood in the full render is covered and
    /// spans under 2 cm (away from depth edges).
    smooth: Vec<f32>,
    union: usize,
    both: usize,
}

impl Stats {
    fn percentile(v: &mut [f32], q: f64) -> f32 {
        v.sort_by(f32::total_cmp);
        v[((v.len() - 1) as f64 * q).round() as usize]
    }

    fn iou(&self) -> f64 {
        self.both as f64 / self.union as f64
    }
}

fn render(r: &SoftRenderer, c: &Character, pose: &Pose, cam: &Camera) -> dihgen_render::Frame {
    let mut v = Vec::new();
    skin::skin(
        c,
        &skin::skinning_matrices(&c.skeleton, pose),
        cam.world_to_camera,
        &mut v,
    );
    let scene = Scene {
        meshes: vec![MeshRef {
            positions: &v,
            indices: &c.indices,
            mask_id: 1,
            parts: &[],
        }],
    };
    r.render(&[scene]).unwrap().remove(0)
}

/// Embedded clips the decimation is checked in: standing, walking, turning, bending down,
/// crouching and reaching up.
const CLIPS: [&str; 6] = [
    "idle_000",
    "walk_000",
    "turn_000",
    "pick_up_000",
    "crouch_000",
    "reach_up_000",
];

/// Poses: the bind pose and frames of embedded clips and of the shared CMU clips.
fn poses(c: &Character) -> Vec<(String, Pose)> {
    let mut out = vec![("bind".to_string(), Pose::bind(&c.skeleton))];
    let clips = dihgen_synth::assets::clips(&[]).unwrap();
    for clip in clips.iter().filter(|c| CLIPS.contains(&c.id.as_str())) {
        let rt = Retarget::new_shared(clip.bvh.clone(), &c.skeleton).unwrap();
        let f = rt.num_frames() / 2;
        out.push((format!("{}#{f}", clip.id), rt.pose(f)));
    }
    assert_eq!(out.len(), 1 + CLIPS.len(), "embedded clips {CLIPS:?}");
    if let Some(a) = dihgen_testkit::assets() {
        for name in ["01_01.bvh", "131_02.bvh"] {
            let bvh = Bvh::load(a.join("mocap/cmu").join(name)).unwrap();
            let rt = Retarget::new(&bvh, &c.skeleton).unwrap();
            let f = rt.num_frames() / 3;
            out.push((format!("{name}#{f}"), rt.pose(f)));
        }
    }
    out
}

/// Renders `full` and `low` in every pose from 4 azimuths and 2 heights at 2 m.
fn compare(full: &Character, low: &Character) -> Stats {
    let k = Intrinsics::kinect_v2();
    let r = SoftRenderer::new(k, RenderOptions::default()).unwrap();
    let mut s = Stats::default();
    for (_, pose) in poses(full) {
        let hips = pose.joint_world[0].w_axis.truncate();
        for az in [0.0f32, 60.0, 135.0, 230.0] {
            for h in [1.0f32, 2.2] {
                let a = az.to_radians();
                let eye = hips + Vec3::new(a.sin() * 2.0, 0.0, a.cos() * 2.0);
                let eye = Vec3::new(eye.x, h, eye.z);
                let cam = Camera::look_at(k, eye, hips);
                let (f, l) = (render(&r, full, &pose, &cam), render(&r, low, &pose, &cam));
                let (w, hh) = (k.width as usize, k.height as usize);
                for y in 0..hh {
                    for x in 0..w {
                        let i = y * w + x;
                        let (a, b) = (f.depth[i] > 0.0, l.depth[i] > 0.0);
                        s.union += (a || b) as usize;
                        if !(a && b) {
                            continue;
                        }
                        s.both += 1;
                        let d = (f.depth[i] - l.depth[i]).abs();
                        s.diffs.push(d);
                        if x == 0 || y == 0 || x + 1 == w || y + 1 == hh {
                            continue;
                        }
                        let (mut lo, mut hi) = (f32::INFINITY, 0.0f32);
                        for dy in [-1i64, 0, 1] {
                            for dx in [-1i64, 0, 1] {
                                let j = (y as i64 + dy) as usize * w + (x as i64 + dx) as usize;
                                let z = if f.depth[j] > 0.0 { f.depth[j] } else { 1e9 };
                                lo = lo.min(z);
                                hi = hi.max(z);
                            }
                        }
                        if hi - lo < 0.02 {
                            s.smooth.push(d);
                        }
                    }
                }
            }
        }
    }
    s
}

/// The committed (decimated, compactly encoded) shortest, tallest, thinnest and heaviest
/// characters against their full meshes, rebuilt: depth within 1 cm (99th percentile) and
/// silhouettes overlapping by more than 98 %.
#[test]
fn committed_cast_depth_matches_full_meshes() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let builder = Builder::new(&dir).unwrap();
    let plan = default_cast::default_cast_plan();
    let pick = |key: &dyn Fn(&default_cast::Planned) -> f64| {
        (0..plan.len())
            .max_by(|&a, &b| key(&plan[a]).total_cmp(&key(&plan[b])))
            .unwrap()
    };
    let mut chosen = vec![
        pick(&|p| -p.target_height_m),
        pick(&|p| p.target_height_m),
        pick(&|p| -p.spec.params.weight),
        pick(&|p| p.spec.params.weight),
    ];
    chosen.dedup();
    for k in chosen {
        let m = default_cast::build_member(&builder, &plan[k]).unwrap();
        let path = dihgen_testkit::repo()
            .join("characters")
            .join(&m.entry.file);
        let low = Character::load(&path).unwrap();
        let mut s = compare(&m.full, &low);
        let p99 = Stats::percentile(&mut s.diffs, 0.99);
        let max = Stats::percentile(&mut s.diffs, 1.0);
        let sp99 = Stats::percentile(&mut s.smooth, 0.99);
        let smax = Stats::percentile(&mut s.smooth, 1.0);
        eprintln!(
            "{}: {} -> {} triangles; |dz| p99 {:.2} mm, max {:.0} mm; away from depth edges p99 {:.2} mm, max {:.1} mm; silhouette IoU {:.4} ({} px)",
            m.entry.id,
            m.full.indices.len() / 3,
            low.indices.len() / 3,
            p99 * 1e3,
            max * 1e3,
            sp99 * 1e3,
            smax * 1e3,
            s.iou(),
            s.union
        );
        assert!(p99 < 0.01, "{}: 99th percentile {p99} m", m.entry.id);
        assert!(
            sp99 < 0.01,
            "{}: smooth 99th percentile {sp99} m",
            m.entry.id
        );
        assert!(s.iou() > 0.98, "{}: IoU {}", m.entry.id, s.iou());
    }
}
