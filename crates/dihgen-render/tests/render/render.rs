//! Off-screen renderer on analytic scenes: exact depth, pixel-centre projection, masks, part maps,
//! batching.
//!
//! These run on whatever adapter the machine has (lavapipe on CPU-only machines). Without any
//! adapter they fail with the renderer's error instead of passing silently.

use glam::Vec3;

use dihgen_render::{ellipsoid_mesh, Frame, MeshRef, RenderOptions, Renderer, Scene, SoftRenderer};
use dihgen_types::camera::Intrinsics;

fn renderer(k: Intrinsics) -> Renderer {
    renderer_with(k, RenderOptions::default())
}

fn renderer_with(k: Intrinsics, options: RenderOptions) -> Renderer {
    match Renderer::new(k, options) {
        Ok(r) => {
            eprintln!("rendering on {}", r.device_description());
            r
        }
        Err(e) => panic!("no renderer: {e:#}"),
    }
}

/// The wgpu renderer or the CPU rasteriser; the analytic tests run on both.
enum Backend {
    Gpu(Box<Renderer>),
    Soft(SoftRenderer),
}

impl Backend {
    fn render(&mut self, scenes: &[Scene]) -> anyhow::Result<Vec<Frame>> {
        match self {
            Backend::Gpu(r) => r.render(scenes),
            Backend::Soft(r) => r.render(scenes),
        }
    }
}

fn all(k: Intrinsics, options: RenderOptions) -> Vec<Backend> {
    let soft = SoftRenderer::new(k, options).expect("CPU rasteriser");
    vec![
        Backend::Gpu(Box::new(renderer_with(k, options))),
        Backend::Soft(soft),
    ]
}

/// Two triangles spanning the quad `c` (corners in order).
fn quad(c: [Vec3; 4]) -> (Vec<Vec3>, Vec<u32>) {
    (c.to_vec(), vec![0, 1, 2, 0, 2, 3])
}

/// A fronto-parallel rectangle at depth `z` whose corners project to pixel coordinates
/// `u0..u1` × `v0..v1`.
fn pixel_rect(k: &Intrinsics, u0: f32, u1: f32, v0: f32, v1: f32, z: f32) -> (Vec<Vec3>, Vec<u32>) {
    quad([
        k.unproject(u0, v0, z),
        k.unproject(u1, v0, z),
        k.unproject(u1, v1, z),
        k.unproject(u0, v1, z),
    ])
}

fn mesh<'a>(m: &'a (Vec<Vec3>, Vec<u32>), mask_id: u8) -> MeshRef<'a> {
    MeshRef {
        positions: &m.0,
        indices: &m.1,
        mask_id,
        parts: &[],
    }
}

fn mesh_with_parts<'a>(m: &'a (Vec<Vec3>, Vec<u32>), mask_id: u8, parts: &'a [u8]) -> MeshRef<'a> {
    MeshRef {
        parts,
        ..mesh(m, mask_id)
    }
}

/// Part ids of an [`ellipsoid_mesh`] by latitude: `bands` bands from the bottom pole, ids from 1.
fn latitude_parts(segments: u32, rings: u32, bands: u32) -> Vec<u8> {
    (0..rings * segments * 2)
        .map(|t| (1 + t / (2 * segments) * bands / rings) as u8)
        .collect()
}

/// Part ids of an [`ellipsoid_mesh`] by longitude: every ring cycles through the `bands`
/// ids from `first`, so the triangle list has `bands` runs per ring.
fn longitude_parts(segments: u32, rings: u32, bands: u32, first: u8) -> Vec<u8> {
    (0..rings * segments * 2)
        .map(|t| first + (t / 2 % segments * bands / segments) as u8)
        .collect()
}

/// Number of runs of equal consecutive ids.
fn runs(parts: &[u8]) -> usize {
    parts.chunk_by(|a, b| a == b).count()
}

fn render_one(r: &mut Backend, meshes: Vec<MeshRef>) -> Frame {
    let mut frames = r.render(&[Scene { meshes }]).expect("render");
    assert_eq!(frames.len(), 1);
    frames.pop().expect("one frame")
}

fn small() -> Intrinsics {
    Intrinsics {
        width: 160,
        height: 120,
        fx: 150.0,
        fy: 150.0,
        cx: 79.5,
        cy: 59.5,
    }
}

fn off_centre() -> Intrinsics {
    Intrinsics {
        width: 200,
        height: 150,
        fx: 260.0,
        fy: 190.0,
        cx: 83.3,
        cy: 91.6,
    }
}

#[test]
fn fronto_parallel_plane_has_exact_depth_everywhere() {
    for k in [Intrinsics::kinect_v2(), off_centre()] {
        for mut r in all(k, RenderOptions::default()) {
            for z in [1.234f32, 4.5, 0.4, 31.0] {
                let w = k.width as f32;
                let h = k.height as f32;
                let plane = pixel_rect(&k, -0.6 * w, 1.6 * w, -0.6 * h, 1.6 * h, z);
                let f = render_one(&mut r, vec![mesh(&plane, 3)]);
                assert_eq!(f.depth.len(), (k.width * k.height) as usize);
                for (i, (&d, &m)) in f.depth.iter().zip(&f.mask).enumerate() {
                    assert!((d - z).abs() <= 1e-5 * z, "z {z}: pixel {i} has depth {d}");
                    assert_eq!(m, 3, "z {z}: pixel {i} mask");
                }
            }
        }
    }
}

#[test]
fn tilted_plane_matches_ray_plane_depth() {
    let k = off_centre();
    for mut r in all(k, RenderOptions::default()) {
        // Plane n·p = d, tilted about both image axes.
        let n = Vec3::new(0.35, -0.25, 1.0).normalize();
        let d = n.dot(Vec3::new(0.0, 0.0, 3.0));
        let hit = |u: f32, v: f32| {
            let ray = k.unproject(u, v, 1.0);
            ray * (d / n.dot(ray))
        };
        let (w, h) = (k.width as f32, k.height as f32);
        let plane = quad([
            hit(-20.0, -20.0),
            hit(w + 20.0, -20.0),
            hit(w + 20.0, h + 20.0),
            hit(-20.0, h + 20.0),
        ]);
        let f = render_one(&mut r, vec![mesh(&plane, 1)]);
        let mut worst = 0.0f64;
        for v in 0..k.height {
            for u in 0..k.width {
                let ray = glam::DVec3::new(
                    (f64::from(u) - f64::from(k.cx)) / f64::from(k.fx),
                    (f64::from(v) - f64::from(k.cy)) / f64::from(k.fy),
                    1.0,
                );
                let expected = f64::from(d) / n.as_dvec3().dot(ray);
                let got = f64::from(f.depth[(v * k.width + u) as usize]);
                worst = worst.max((got - expected).abs());
                assert!(
                    (got - expected).abs() < 1e-4,
                    "pixel ({u}, {v}): depth {got}, expected {expected}"
                );
            }
        }
        // The depth really varies across the image, so a constant answer cannot pass.
        let (lo, hi) = f
            .depth
            .iter()
            .fold((f32::MAX, f32::MIN), |(a, b), &x| (a.min(x), b.max(x)));
        assert!(hi - lo > 0.5, "depth range {lo}..{hi}");
        eprintln!("tilted plane: worst depth error {worst:e} m");
    }
}

/// An axis-aligned box from `lo` to `hi` as 12 triangles.
fn aabb(lo: Vec3, hi: Vec3) -> (Vec<Vec3>, Vec<u32>) {
    let p: Vec<Vec3> = (0..8)
        .map(|i| {
            Vec3::new(
                if i & 1 == 0 { lo.x } else { hi.x },
                if i & 2 == 0 { lo.y } else { hi.y },
                if i & 4 == 0 { lo.z } else { hi.z },
            )
        })
        .collect();
    let faces = [
        [0, 1, 3, 2],
        [4, 6, 7, 5],
        [0, 4, 5, 1],
        [2, 3, 7, 6],
        [0, 2, 6, 4],
        [1, 5, 7, 3],
    ];
    let centre = (lo + hi) / 2.0;
    let idx = faces
        .iter()
        .flat_map(|f| {
            // Counter-clockwise seen from outside.
            let [a, b, c] = [f[0], f[1], f[2]].map(|i: u32| p[i as usize]);
            if (b - a).cross(c - a).dot(a - centre) > 0.0 {
                [f[0], f[1], f[2], f[0], f[2], f[3]]
            } else {
                [f[0], f[2], f[1], f[0], f[3], f[2]]
            }
        })
        .collect();
    (p, idx)
}

/// True when every triangle of a closed mesh around `inside` is counter-clockwise seen from outside.
fn wound_outward(m: &(Vec<Vec3>, Vec<u32>), inside: Vec3) -> bool {
    m.1.chunks(3).all(|t| {
        let [a, b, c] = [0, 1, 2].map(|i| m.0[t[i] as usize]);
        let n = (b - a).cross(c - a);
        n.length() < 1e-12 || n.dot((a + b + c) / 3.0 - inside) > 0.0
    })
}

#[test]
fn box_front_face_depth_and_empty_background() {
    let k = small();
    for mut r in all(k, RenderOptions::default()) {
        let (lo, hi) = (Vec3::new(-0.15, -0.2, 2.2), Vec3::new(0.35, 0.1, 2.7));
        let cube = aabb(lo, hi);
        let f = render_one(&mut r, vec![mesh(&cube, 7)]);
        // Front face rectangle and the silhouette's bounding rectangle in pixels.
        let front = [k.project(lo), k.project(hi.with_z(lo.z))];
        let corners: Vec<[f32; 2]> = cube.0.iter().map(|&p| k.project(p)).collect();
        let umin = corners.iter().map(|c| c[0]).fold(f32::MAX, f32::min);
        let umax = corners.iter().map(|c| c[0]).fold(f32::MIN, f32::max);
        let vmin = corners.iter().map(|c| c[1]).fold(f32::MAX, f32::min);
        let vmax = corners.iter().map(|c| c[1]).fold(f32::MIN, f32::max);
        let (mut inside, mut outside) = (0, 0);
        for v in 0..k.height {
            for u in 0..k.width {
                let i = (v * k.width + u) as usize;
                let (uf, vf) = (u as f32, v as f32);
                if uf > front[0][0] + 0.5
                    && uf < front[1][0] - 0.5
                    && vf > front[0][1] + 0.5
                    && vf < front[1][1] - 0.5
                {
                    inside += 1;
                    assert!(
                        (f.depth[i] - lo.z).abs() <= 1e-5 * lo.z,
                        "({u}, {v}) front depth {}",
                        f.depth[i]
                    );
                    assert_eq!(f.mask[i], 7);
                } else if uf < umin - 0.5 || uf > umax + 0.5 || vf < vmin - 0.5 || vf > vmax + 0.5 {
                    outside += 1;
                    assert_eq!(f.depth[i], 0.0, "({u}, {v}) background depth");
                    assert_eq!(f.mask[i], 0, "({u}, {v}) background mask");
                } else if f.mask[i] != 0 {
                    // Side faces: between the front and back planes.
                    assert!(
                        f.depth[i] >= lo.z - 1e-5 && f.depth[i] <= hi.z + 1e-5,
                        "side depth {}",
                        f.depth[i]
                    );
                }
            }
        }
        assert!(
            inside > 500 && outside > 5000,
            "inside {inside}, outside {outside}"
        );
    }
}

/// Pixels covered by a rectangle whose corners project to `u0..u1` × `v0..v1` must be exactly the
/// integer pixel centres strictly inside it.
fn check_coverage(k: Intrinsics, rects: &[[f32; 4]]) {
    for mut r in all(k, RenderOptions::default()) {
        for &[u0, u1, v0, v1] in rects {
            let sq = pixel_rect(&k, u0, u1, v0, v1, 2.5);
            let f = render_one(&mut r, vec![mesh(&sq, 1)]);
            for v in 0..k.height {
                for u in 0..k.width {
                    let i = (v * k.width + u) as usize;
                    let (uf, vf) = (u as f32, v as f32);
                    let expected = uf > u0 && uf < u1 && vf > v0 && vf < v1;
                    assert_eq!(
                        f.mask[i] == 1,
                        expected,
                        "rect {u0}..{u1} × {v0}..{v1}: pixel ({u}, {v})"
                    );
                    assert_eq!(f.depth[i] != 0.0, expected);
                }
            }
        }
    }
}

#[test]
fn square_covers_exactly_the_pixel_centres_inside_it() {
    // Edges a quarter pixel off the centres: a half-pixel or whole-pixel convention error, or a
    // wrong principal point, moves a whole row or column in or out.
    check_coverage(
        small(),
        &[
            [10.25, 20.75, 30.75, 36.25],
            [-3.75, 2.25, 117.25, 125.0],
            [79.25, 79.75, 59.25, 59.75],
        ],
    );
}

#[test]
fn non_square_intrinsics_project_like_opencv() {
    let k = off_centre();
    check_coverage(
        k,
        &[
            [40.25, 120.75, 10.75, 11.25],
            [82.75, 83.75, 91.25, 92.75],
            [150.25, 199.75, 100.25, 149.75],
        ],
    );
    // A point on the optical axis lands on the pixel nearest the principal point.
    for mut r in all(k, RenderOptions::default()) {
        let dot = pixel_rect(&k, k.cx - 0.45, k.cx + 0.45, k.cy - 0.45, k.cy + 0.45, 1.7);
        let f = render_one(&mut r, vec![mesh(&dot, 4)]);
        let lit: Vec<usize> = (0..f.mask.len()).filter(|&i| f.mask[i] == 4).collect();
        let expected = (k.cy.round() as u32 * k.width + k.cx.round() as u32) as usize;
        assert_eq!(lit, vec![expected]);
    }
}

#[test]
fn closest_mesh_wins_the_mask_whatever_the_draw_order() {
    let k = small();
    for mut r in all(k, RenderOptions::default()) {
        let near = pixel_rect(&k, 20.25, 90.75, 20.25, 80.75, 2.0);
        let far = pixel_rect(&k, 50.25, 140.75, 40.25, 110.75, 3.0);
        let a = render_one(&mut r, vec![mesh(&near, 1), mesh(&far, 2)]);
        let b = render_one(&mut r, vec![mesh(&far, 2), mesh(&near, 1)]);
        assert_eq!(a, b);
        let at = |u: u32, v: u32| (v * k.width + u) as usize;
        let check = |u, v, mask: u8, depth: f32| {
            assert_eq!(a.mask[at(u, v)], mask, "({u}, {v}) mask");
            assert!(
                (a.depth[at(u, v)] - depth).abs() <= 1e-5 * depth,
                "({u}, {v}) depth"
            );
        };
        check(70, 60, 1, 2.0); // overlap: the nearer person
        check(120, 100, 2, 3.0); // only the far one
        check(30, 30, 1, 2.0); // only the near one
        check(5, 115, 0, 0.0); // background
        let ones = a.mask.iter().filter(|&&m| m == 1).count();
        let twos = a.mask.iter().filter(|&&m| m == 2).count();
        assert_eq!(ones, 70 * 60);
        assert_eq!(twos, 90 * 70 - 40 * 40);
    }
}

#[test]
fn geometry_outside_near_and_far_is_clipped() {
    let k = small();
    for mut r in all(
        k,
        RenderOptions {
            near: 0.1,
            far: 10.0,
            ..Default::default()
        },
    ) {
        let too_near = pixel_rect(&k, -10.0, 170.0, -10.0, 130.0, 0.09);
        let too_far = pixel_rect(&k, -10.0, 170.0, -10.0, 130.0, 10.5);
        let ok = pixel_rect(&k, 10.25, 20.75, 10.25, 20.75, 9.5);
        let f = render_one(
            &mut r,
            vec![mesh(&too_near, 1), mesh(&too_far, 2), mesh(&ok, 3)],
        );
        assert_eq!(f.mask.iter().filter(|&&m| m == 3).count(), 100);
        assert!(f.mask.iter().all(|&m| m == 0 || m == 3));
        let empty = render_one(&mut r, vec![]);
        assert!(empty.depth.iter().all(|&d| d == 0.0) && empty.mask.iter().all(|&m| m == 0));
    }
}

/// A varied set of scenes: bodies, boxes, planes and empty images.
struct Scenes {
    meshes: Vec<(Vec<Vec3>, Vec<u32>)>,
    /// Per mesh: latitude bands, longitude bands (many runs), one id per box face, none.
    parts: Vec<Vec<u8>>,
}

impl Scenes {
    fn new(k: &Intrinsics) -> Self {
        let meshes = vec![
            ellipsoid_mesh(Vec3::new(-0.2, 0.0, 2.0), Vec3::new(0.3, 0.8, 0.2), 60, 40),
            ellipsoid_mesh(
                Vec3::new(0.25, 0.1, 2.4),
                Vec3::new(0.25, 0.7, 0.25),
                48,
                30,
            ),
            aabb(Vec3::new(-0.5, 0.3, 3.0), Vec3::new(0.6, 0.9, 3.5)),
            pixel_rect(k, -50.0, 250.0, -50.0, 200.0, 4.0),
        ];
        let parts = vec![
            latitude_parts(60, 40, 6),
            longitude_parts(48, 30, 4, 10),
            (0..12).map(|t| 20 + t / 2).collect(),
            Vec::new(),
        ];
        Self { meshes, parts }
    }

    fn scenes(&self) -> Vec<Scene<'_>> {
        let m = |i: usize, id: u8| mesh_with_parts(&self.meshes[i], id, &self.parts[i]);
        vec![
            Scene {
                meshes: vec![m(0, 1)],
            },
            Scene {
                meshes: vec![m(0, 1), m(1, 2)],
            },
            Scene { meshes: vec![] },
            Scene {
                meshes: vec![m(3, 3), m(1, 1), m(2, 2)],
            },
            Scene {
                meshes: vec![m(1, 2), m(0, 1), m(0, 5)],
            },
        ]
    }
}

#[test]
fn batches_and_pipelining_match_single_renders() {
    let k = off_centre();
    let data = Scenes::new(&k);
    let scenes = data.scenes();
    // Two layers force the batch through several rounds of the same texture array.
    let mut r = renderer_with(
        k,
        RenderOptions {
            max_layers: 2,
            ..Default::default()
        },
    );
    let singles: Vec<Frame> = scenes
        .iter()
        .map(|s| r.render(std::slice::from_ref(s)).expect("single").remove(0))
        .collect();
    assert!(singles[1].mask.contains(&2) && singles[1].mask.contains(&1));
    assert!(singles[2].mask.iter().all(|&m| m == 0));
    // Each image has its own part map: parts only on people, several ids, none of another image.
    let ids = |f: &Frame| {
        let mut ids: Vec<u8> = f.parts.clone();
        ids.sort_unstable();
        ids.dedup();
        ids
    };
    for (i, f) in singles.iter().enumerate() {
        assert_eq!(f.parts.len(), f.mask.len(), "image {i}");
        assert!(
            f.parts.iter().zip(&f.mask).all(|(&p, &m)| p == 0 || m != 0),
            "image {i}: part without mask"
        );
    }
    // One latitude band of this body lies below the image.
    assert_eq!(ids(&singles[0]), [0, 1, 2, 3, 4, 5]);
    assert_eq!(ids(&singles[2]), [0]);
    assert!(ids(&singles[3]).contains(&20) && ids(&singles[3]).contains(&12));
    let batch = r.render(&scenes).expect("batch");
    assert_eq!(batch, singles);

    let first = r.submit(&scenes[..3]).expect("submit 1");
    let second = r.submit(&scenes[3..]).expect("submit 2");
    let mut tail = r.wait(second).expect("wait 2");
    let mut head = r.wait(first).expect("wait 1");
    head.append(&mut tail);
    assert_eq!(head, singles);

    let mut reused = Vec::new();
    let t = r.submit(&scenes).expect("submit");
    r.wait_into(t, &mut reused).expect("wait_into");
    assert_eq!(reused, singles);
    assert_eq!(r.stats().images, 5 + 5 + 5 + 5);
}

#[test]
fn two_renderers_give_identical_bytes() {
    let k = Intrinsics::kinect_v2();
    let data = Scenes::new(&k);
    let scenes = data.scenes();
    let bytes = |frames: &[Frame]| -> Vec<u8> {
        frames
            .iter()
            .flat_map(|f| {
                f.depth
                    .iter()
                    .flat_map(|d| d.to_le_bytes())
                    .chain(f.mask.iter().copied())
                    .chain(f.parts.iter().copied())
            })
            .collect()
    };
    let a = bytes(&renderer(k).render(&scenes).expect("run 1"));
    let b = bytes(&renderer(k).render(&scenes).expect("run 2"));
    assert!(a == b, "two runs differ");
    assert!(a.iter().any(|&x| x != 0));
}

#[test]
fn bad_meshes_are_rejected_with_their_place() {
    let k = small();
    let mut r = renderer(k);
    let sq = pixel_rect(&k, 1.25, 5.75, 1.25, 5.75, 2.0);
    let bad_index = vec![0, 1, 4];
    let mut err = |meshes: Vec<MeshRef>| {
        format!(
            "{:#}",
            r.render(&[Scene::default(), Scene { meshes }]).unwrap_err()
        )
    };
    let e = err(vec![
        mesh(&sq, 1),
        MeshRef {
            positions: &sq.0,
            indices: &bad_index,
            mask_id: 1,
            parts: &[],
        },
    ]);
    assert!(
        e.contains("scene 1, mesh 1") && e.contains("index 4"),
        "{e}"
    );
    let e = err(vec![MeshRef {
        positions: &sq.0,
        indices: &sq.1[..4],
        mask_id: 1,
        parts: &[],
    }]);
    assert!(e.contains("multiple of 3"), "{e}");
    let e = err(vec![mesh(&sq, 0)]);
    assert!(e.contains("mask id 0"), "{e}");
    let nan = vec![Vec3::new(f32::NAN, 0.0, 1.0); 3];
    let e = err(vec![MeshRef {
        positions: &nan,
        indices: &[0, 1, 2],
        mask_id: 1,
        parts: &[],
    }]);
    assert!(e.contains("vertex 0 is not finite"), "{e}");
    // The renderer still works afterwards.
    assert_eq!(
        r.render(&[Scene {
            meshes: vec![mesh(&sq, 1)]
        }])
        .expect("render")
        .remove(0)
        .mask
        .iter()
        .filter(|&&m| m == 1)
        .count(),
        16
    );
    let wrong = Renderer::new(
        k,
        RenderOptions {
            near: 1.0,
            far: 0.5,
            ..Default::default()
        },
    );
    assert!(format!("{:#}", wrong.err().expect("near > far is an error")).contains("near"));
}

#[test]
fn back_face_culling_changes_nothing_for_closed_outward_meshes() {
    let k = off_centre();
    let body = ellipsoid_mesh(Vec3::new(0.1, 0.0, 2.0), Vec3::new(0.3, 0.8, 0.2), 60, 40);
    let cube = aabb(Vec3::new(-0.6, -0.3, 2.5), Vec3::new(0.0, 0.4, 3.0));
    assert!(
        wound_outward(&body, Vec3::new(0.1, 0.0, 2.0)),
        "ellipsoid winding"
    );
    assert!(
        wound_outward(&cube, Vec3::new(-0.3, 0.05, 2.75)),
        "box winding"
    );
    let scene = [Scene {
        meshes: vec![mesh(&body, 1), mesh(&cube, 2)],
    }];
    let both = renderer(k).render(&scene).expect("render");
    let culling = RenderOptions {
        cull_back_faces: true,
        ..Default::default()
    };
    let mut culled = renderer_with(k, culling);
    assert_eq!(culled.render(&scene).expect("render culled"), both);
    assert!(both[0].mask.contains(&1) && both[0].mask.contains(&2));
    // Inside-out geometry loses its near faces with culling, proving the option takes effect.
    let flipped = (
        cube.0.clone(),
        cube.1.chunks(3).flat_map(|t| [t[0], t[2], t[1]]).collect(),
    );
    let f = culled
        .render(&[Scene {
            meshes: vec![mesh(&flipped, 2)],
        }])
        .expect("render flipped");
    // Through the middle of the box the far wall (z = 3) shows instead of the near one (z = 2.5).
    let [u, v] = k.project(Vec3::new(-0.3, 0.05, 2.5));
    let middle = f[0].depth[(v.round() as u32 * k.width + u.round() as u32) as usize];
    assert!(
        (middle - 3.0).abs() < 1e-5,
        "culled inside-out box: depth {middle} in the middle"
    );
}

#[test]
fn cpu_rasteriser_agrees_with_the_gpu_on_bodies() {
    let k = Intrinsics::kinect_v2();
    let data = Scenes::new(&k);
    let scenes = data.scenes();
    let gpu = renderer(k).render(&scenes).expect("gpu");
    let cpu_renderer = SoftRenderer::new(k, RenderOptions::default()).expect("cpu");
    let cpu = cpu_renderer.render(&scenes).expect("cpu");
    assert_eq!(
        cpu,
        cpu_renderer.render(&scenes).expect("cpu again"),
        "CPU determinism"
    );
    let singles: Vec<Frame> = scenes
        .iter()
        .map(|s| {
            cpu_renderer
                .render(std::slice::from_ref(s))
                .expect("single")
                .remove(0)
        })
        .collect();
    assert_eq!(cpu, singles, "CPU batch vs single");
    for (i, (g, c)) in gpu.iter().zip(&cpu).enumerate() {
        let covered = g.mask.iter().filter(|&&m| m != 0).count();
        let mask_diff = g.mask.iter().zip(&c.mask).filter(|(a, b)| a != b).count();
        // Both snap to 1/256 pixel and apply the top-left rule; allow rare rounding differences.
        assert!(
            mask_diff * 1000 <= covered.max(1),
            "scene {i}: {mask_diff} of {covered} differ"
        );
        let part_diff = g.parts.iter().zip(&c.parts).filter(|(a, b)| a != b).count();
        assert_eq!(g.parts.len(), c.parts.len(), "scene {i}: part map sizes");
        assert!(
            part_diff * 1000 <= covered.max(1) * 5,
            "scene {i}: {part_diff} of {covered} part ids differ"
        );
        // Steep silhouettes amplify sub-pixel snapping differences; elsewhere they agree closely.
        let (mut worst, mut loose) = (0.0f32, 0usize);
        for (p, (&dg, &dc)) in g.depth.iter().zip(&c.depth).enumerate() {
            if g.mask[p] == c.mask[p] && dg > 0.0 {
                let err = (dg - dc).abs();
                worst = worst.max(err);
                loose += usize::from(err > 1e-5 * dg);
            }
        }
        eprintln!(
            "scene {i}: {mask_diff} mask differences, worst depth {worst:e} m, {loose} loose"
        );
        assert!(worst < 2e-3, "scene {i}: depth differs by {worst} m");
        assert!(
            loose * 20 <= covered.max(1),
            "scene {i}: {loose} of {covered} beyond 1e-5"
        );
    }
    let culling = RenderOptions {
        cull_back_faces: true,
        ..Default::default()
    };
    let culled = SoftRenderer::new(k, culling)
        .expect("cpu")
        .render(&scenes[..2])
        .expect("culled");
    assert_eq!(
        culled[..],
        cpu[..2],
        "culling closed outward bodies changes nothing"
    );
}

/// `nx` × `ny` square cells of 4 pixels, two triangles each, at depth `z`. Cell edges lie at
/// u = 10.25 + 4i and v = 20.75 + 4j, so no pixel centre lies on an edge or cell diagonal.
fn pixel_grid(k: &Intrinsics, nx: u32, ny: u32, z: f32) -> (Vec<Vec3>, Vec<u32>) {
    let positions = (0..=ny)
        .flat_map(|j| (0..=nx).map(move |i| (i, j)))
        .map(|(i, j)| k.unproject(10.25 + 4.0 * i as f32, 20.75 + 4.0 * j as f32, z))
        .collect();
    let at = |i: u32, j: u32| j * (nx + 1) + i;
    let indices = (0..ny)
        .flat_map(|j| (0..nx).map(move |i| (i, j)))
        .flat_map(|(i, j)| {
            let (a, b, c, d) = (at(i, j), at(i + 1, j), at(i, j + 1), at(i + 1, j + 1));
            [a, b, d, a, d, c]
        })
        .collect();
    (positions, indices)
}

/// The triangle of [`pixel_grid`] that covers pixel (u, v), if any.
fn grid_triangle(nx: u32, ny: u32, u: u32, v: u32) -> Option<usize> {
    let (x, y) = (u as f32 - 10.25, v as f32 - 20.75);
    let (i, j) = ((x / 4.0).floor(), (y / 4.0).floor());
    if x < 0.0 || y < 0.0 || i >= nx as f32 || j >= ny as f32 {
        return None;
    }
    // Triangle a-b-d lies above the diagonal a-d (x - 4i > y - 4j), a-d-c below.
    let upper = x - 4.0 * i > y - 4.0 * j;
    Some(2 * (j as usize * nx as usize + i as usize) + usize::from(!upper))
}

#[test]
fn parts_follow_the_closest_surface_on_both_backends() {
    let k = small();
    for mut r in all(k, RenderOptions::default()) {
        let near = pixel_rect(&k, 20.25, 90.75, 20.25, 80.75, 2.0);
        let far = pixel_rect(&k, 50.25, 140.75, 40.25, 110.75, 3.0);
        let plain = pixel_rect(&k, 2.25, 15.75, 90.25, 115.75, 2.5);
        // The far rectangle's two triangles (upper right, lower left of its diagonal) differ.
        let (near_parts, far_parts) = ([5, 5], [9, 11]);
        let meshes = |near_first: bool| {
            let n = mesh_with_parts(&near, 1, &near_parts);
            let f = mesh_with_parts(&far, 2, &far_parts);
            let (a, b) = if near_first { (n, f) } else { (f, n) };
            vec![a, b, mesh(&plain, 3)]
        };
        let a = render_one(&mut r, meshes(true));
        let b = render_one(&mut r, meshes(false));
        assert_eq!(a, b, "draw order");
        assert_eq!(a.parts.len(), (k.width * k.height) as usize);
        let inside = |u: f32, v: f32, r: [f32; 4]| u > r[0] && u < r[1] && v > r[2] && v < r[3];
        let mut skipped = 0;
        for v in 0..k.height {
            for u in 0..k.width {
                let i = (v * k.width + u) as usize;
                let (uf, vf) = (u as f32, v as f32);
                // Signed distance-like measure to the far diagonal (50.25, 40.25)–(140.75, 110.75).
                let side = (140.75 - 50.25) * (vf - 40.25) - (110.75 - 40.25) * (uf - 50.25);
                let expected = if inside(uf, vf, [20.25, 90.75, 20.25, 80.75]) {
                    (1, 5)
                } else if inside(uf, vf, [50.25, 140.75, 40.25, 110.75]) {
                    if side.abs() < 1.0 {
                        skipped += 1;
                        continue;
                    }
                    (2, if side < 0.0 { 9 } else { 11 })
                } else if inside(uf, vf, [2.25, 15.75, 90.25, 115.75]) {
                    (3, 0)
                } else {
                    (0, 0)
                };
                assert_eq!((a.mask[i], a.parts[i]), expected, "pixel ({u}, {v})");
            }
        }
        assert!(skipped < 150, "{skipped} pixels near the diagonal");
        for id in [5, 9, 11] {
            assert!(a.parts.contains(&id), "part {id} visible");
        }
    }
}

#[test]
fn alternating_part_ids_are_drawn_run_by_run_in_triangle_order() {
    let k = small();
    let (nx, ny) = (30, 20);
    let grid = pixel_grid(&k, nx, ny, 2.0);
    let triangles = (nx * ny * 2) as usize;
    // Even cell rows change the id every triangle, odd ones every four triangles.
    let parts: Vec<u8> = (0..triangles)
        .map(|t| {
            let row = t / (2 * nx as usize);
            let key = if row.is_multiple_of(2) { t * 7 } else { t / 4 };
            1 + (key % 13) as u8
        })
        .collect();
    assert!(runs(&parts) > triangles / 2, "{} runs", runs(&parts));
    // The grid twice in one mesh with other ids: the first copy wins every tie.
    let doubled = (
        grid.0.clone(),
        grid.1.iter().chain(&grid.1).copied().collect::<Vec<u32>>(),
    );
    let doubled_parts: Vec<u8> = parts.iter().chain(&parts).map(|&p| p + 100).collect();
    let later: Vec<u8> = parts.iter().rev().copied().collect();
    for mut r in all(k, RenderOptions::default()) {
        let alone = render_one(&mut r, vec![mesh_with_parts(&grid, 4, &parts)]);
        for v in 0..k.height {
            for u in 0..k.width {
                let i = (v * k.width + u) as usize;
                let expected = grid_triangle(nx, ny, u, v).map_or((0, 0), |t| (4, parts[t]));
                assert_eq!(
                    (alone.mask[i], alone.parts[i]),
                    expected,
                    "pixel ({u}, {v})"
                );
            }
        }
        // Coplanar later meshes (sharing the index slice) and duplicate triangles lose ties.
        let tied = render_one(
            &mut r,
            vec![
                mesh_with_parts(&grid, 4, &parts),
                mesh_with_parts(&grid, 5, &later),
                mesh_with_parts(&doubled, 6, &doubled_parts),
            ],
        );
        assert_eq!(tied, alone, "ties keep the first drawn surface");
        let first_copy_wins =
            render_one(&mut r, vec![mesh_with_parts(&doubled, 6, &doubled_parts)]);
        assert!(first_copy_wins
            .parts
            .iter()
            .zip(&alone.parts)
            .all(|(&d, &a)| d == if a == 0 { 0 } else { a + 100 }));
    }
}

#[test]
fn cpu_rasteriser_agrees_with_the_gpu_on_part_maps() {
    let k = Intrinsics::kinect_v2();
    let (segments, rings) = (120, 118);
    let front = ellipsoid_mesh(
        Vec3::new(-0.1, 0.0, 2.2),
        Vec3::new(0.3, 0.9, 0.2),
        segments,
        rings,
    );
    let back = ellipsoid_mesh(
        Vec3::new(0.2, 0.1, 2.6),
        Vec3::new(0.35, 0.8, 0.3),
        segments,
        rings,
    );
    let bands = latitude_parts(segments, rings, 18);
    let slices = longitude_parts(segments, rings, 8, 30);
    let scenes = [Scene {
        meshes: vec![
            mesh_with_parts(&front, 1, &bands),
            mesh_with_parts(&back, 2, &slices),
        ],
    }];
    let gpu = renderer(k).render(&scenes).expect("gpu").remove(0);
    let cpu = SoftRenderer::new(k, RenderOptions::default())
        .expect("cpu")
        .render(&scenes)
        .expect("cpu")
        .remove(0);
    let covered = cpu.mask.iter().filter(|&&m| m != 0).count();
    let same = (0..cpu.mask.len())
        .filter(|&i| cpu.mask[i] != 0 && gpu.mask[i] == cpu.mask[i] && gpu.parts[i] == cpu.parts[i])
        .count();
    eprintln!("part maps: {same} of {covered} mask pixels agree");
    assert!(covered > 20_000, "covered {covered}");
    assert!(same * 1000 >= covered * 995, "{same} of {covered} agree");
    let mut ids = gpu.parts.clone();
    ids.sort_unstable();
    ids.dedup();
    assert!(ids.len() > 15, "visible part ids {ids:?}");
}

#[test]
fn without_parts_the_part_map_stays_empty_and_nothing_else_changes() {
    let k = off_centre();
    let data = Scenes::new(&k);
    let scenes = data.scenes();
    let off = RenderOptions {
        parts: false,
        ..Default::default()
    };
    let with = all(k, RenderOptions::default());
    for (mut on, mut off) in with.into_iter().zip(all(k, off)) {
        let a = on.render(&scenes).expect("with parts");
        let b = off.render(&scenes).expect("without parts");
        assert_eq!(a.len(), b.len());
        for (i, (a, b)) in a.iter().zip(&b).enumerate() {
            assert!(b.parts.is_empty(), "image {i}: {} part ids", b.parts.len());
            assert_eq!(a.parts.len(), a.mask.len(), "image {i}");
            assert_eq!(a.depth, b.depth, "image {i} depth");
            assert_eq!(a.mask, b.mask, "image {i} mask");
        }
    }
    // Frames reused from a renderer with parts lose their part maps.
    let mut frames = renderer(k).render(&scenes).expect("with parts");
    assert!(frames.iter().any(|f| f.parts.iter().any(|&p| p != 0)));
    let mut r = renderer_with(
        k,
        RenderOptions {
            max_layers: 2,
            ..off
        },
    );
    let t = r.submit(&scenes).expect("submit");
    r.wait_into(t, &mut frames).expect("wait_into");
    assert!(frames.iter().all(|f| f.parts.is_empty()));
}
