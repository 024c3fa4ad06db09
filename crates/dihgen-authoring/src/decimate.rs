//! Mesh simplification of skinned characters: quadric-error-metric edge collapse (Garland &
//! Heckbert 1997) that carries the skin weights along, for light committed characters.
//!
//! Every vertex accumulates the area-weighted plane quadrics of its triangles; open borders
//! (garment hems, holes left by delete groups) get extra quadrics of planes perpendicular to
//! their triangles, so silhouettes of borders are kept. Edges are collapsed cheapest first into
//! the position minimising the summed quadric. A collapse is refused when it would make the
//! surface non-manifold (link condition), flip or crush a triangle, or pull an interior edge
//! between two border vertices. The surviving vertex takes the blend of both vertices' skin
//! influences at the point of the edge it moved to, pruned to [`MAX_INFLUENCES`] and renormalised.
//! Everything runs in f64 with ties broken by vertex index, so the output is deterministic.

use std::cmp::Reverse;
use std::collections::BinaryHeap;

use anyhow::{ensure, Result};
use glam::{DMat3, DVec3, Vec3};

use dihgen_synth::character::{Character, SkinWeights};

/// Most skin influences a decimated vertex keeps (two glTF `JOINTS_n`/`WEIGHTS_n` sets).
pub(crate) const MAX_INFLUENCES: usize = 8;

/// Blended influences below this weight are dropped (they cannot move a vertex visibly).
const MIN_WEIGHT: f64 = 1e-4;

/// How far to simplify.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecimateOptions {
    /// Stop when no more than this many triangles remain.
    pub target_triangles: usize,
    /// Weight of the border-preserving planes relative to the triangles' own planes.
    pub border_weight: f64,
    /// Smallest cosine allowed between a triangle's normal before and after a collapse.
    pub min_normal_cos: f64,
    /// Weight of the skin-weight difference of an edge's ends in its cost (keeps vertices where
    /// the skinning changes quickly, e.g. around joints).
    pub skin_weight: f64,
}

impl Default for DecimateOptions {
    fn default() -> Self {
        Self {
            target_triangles: 8000,
            border_weight: 10.0,
            min_normal_cos: 0.3,
            skin_weight: 1.0,
        }
    }
}

/// What a decimation did.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DecimateReport {
    pub vertices_before: usize,
    pub vertices_after: usize,
    pub triangles_before: usize,
    pub triangles_after: usize,
}

/// Symmetric 4×4 quadric `[A b; bᵀ c]`, upper triangle stored.
#[derive(Debug, Clone, Copy, Default)]
struct Quadric([f64; 10]);

impl Quadric {
    /// Quadric of the plane `n·x + d = 0` (unit `n`), times `w`.
    fn plane(n: DVec3, d: f64, w: f64) -> Quadric {
        let (a, b, c) = (n.x, n.y, n.z);
        Quadric(
            [
                a * a,
                a * b,
                a * c,
                a * d,
                b * b,
                b * c,
                b * d,
                c * c,
                c * d,
                d * d,
            ]
            .map(|x| x * w),
        )
    }

    fn add(&mut self, o: &Quadric) {
        for (a, b) in self.0.iter_mut().zip(o.0) {
            *a += b;
        }
    }

    fn error(&self, p: DVec3) -> f64 {
        let q = &self.0;
        let (x, y, z) = (p.x, p.y, p.z);
        q[0] * x * x
            + 2.0 * q[1] * x * y
            + 2.0 * q[2] * x * z
            + 2.0 * q[3] * x
            + q[4] * y * y
            + 2.0 * q[5] * y * z
            + 2.0 * q[6] * y
            + q[7] * z * z
            + 2.0 * q[8] * z
            + q[9]
    }

    /// The minimiser of the quadric, when the system is well conditioned.
    fn optimum(&self) -> Option<DVec3> {
        let q = &self.0;
        let a = DMat3::from_cols(
            DVec3::new(q[0], q[1], q[2]),
            DVec3::new(q[1], q[4], q[5]),
            DVec3::new(q[2], q[5], q[7]),
        );
        let scale = q[0].abs() + q[4].abs() + q[7].abs();
        let det = a.determinant();
        if scale.is_nan() || scale <= 0.0 || det.abs() < 1e-9 * scale * scale * scale {
            return None;
        }
        let p = a.inverse() * DVec3::new(-q[3], -q[6], -q[8]);
        p.is_finite().then_some(p)
    }
}

/// A vertex's skin influences, (joint, weight), sorted by joint.
type Influences = Vec<(u16, f64)>;

fn blend(a: &Influences, b: &Influences, t: f64) -> Influences {
    let mut out: Influences = Vec::with_capacity(a.len() + b.len());
    let (mut i, mut k) = (0, 0);
    while i < a.len() || k < b.len() {
        let ja = a.get(i).map_or(u16::MAX, |x| x.0);
        let jb = b.get(k).map_or(u16::MAX, |x| x.0);
        if ja == jb {
            out.push((ja, (1.0 - t) * a[i].1 + t * b[k].1));
            i += 1;
            k += 1;
        } else if ja < jb {
            out.push((ja, (1.0 - t) * a[i].1));
            i += 1;
        } else {
            out.push((jb, t * b[k].1));
            k += 1;
        }
    }
    out.retain(|x| x.1 > MIN_WEIGHT);
    if out.len() > MAX_INFLUENCES {
        out.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
        out.truncate(MAX_INFLUENCES);
        out.sort_by_key(|x| x.0);
    }
    let sum: f64 = out.iter().map(|x| x.1).sum();
    out.iter_mut().for_each(|x| x.1 /= sum);
    out
}

/// L1 distance of two influence lists (0 for equal skinning, 2 for disjoint joints).
fn skin_distance(a: &Influences, b: &Influences) -> f64 {
    let (mut i, mut k, mut d) = (0, 0, 0.0);
    while i < a.len() || k < b.len() {
        let ja = a.get(i).map_or(u16::MAX, |x| x.0);
        let jb = b.get(k).map_or(u16::MAX, |x| x.0);
        if ja == jb {
            d += (a[i].1 - b[k].1).abs();
            i += 1;
            k += 1;
        } else if ja < jb {
            d += a[i].1;
            i += 1;
        } else {
            d += b[k].1;
            k += 1;
        }
    }
    d
}

/// A candidate collapse in the queue; stale when either end changed since it was pushed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord)]
struct Candidate {
    /// Cost bits (non-negative f64s order like their bits).
    cost: u64,
    u: u32,
    v: u32,
    stamp_u: u32,
    stamp_v: u32,
}

struct Mesh {
    pos: Vec<DVec3>,
    quadric: Vec<Quadric>,
    skin: Vec<Influences>,
    faces: Vec<[u32; 3]>,
    face_alive: Vec<bool>,
    /// Faces around each vertex (may hold dead faces, filtered on use).
    around: Vec<Vec<u32>>,
    stamp: Vec<u32>,
    alive: Vec<bool>,
    border: Vec<bool>,
    opts: DecimateOptions,
}

fn normal_of(p: [DVec3; 3]) -> DVec3 {
    (p[1] - p[0]).cross(p[2] - p[0])
}

impl Mesh {
    fn live_faces(&self, v: u32) -> impl Iterator<Item = u32> + '_ {
        self.around[v as usize]
            .iter()
            .copied()
            .filter(|&f| self.face_alive[f as usize])
    }

    fn neighbours(&self, v: u32) -> Vec<u32> {
        let mut n: Vec<u32> = self
            .live_faces(v)
            .flat_map(|f| self.faces[f as usize])
            .filter(|&x| x != v)
            .collect();
        n.sort_unstable();
        n.dedup();
        n
    }

    /// Best position and cost of collapsing edge (u, v).
    fn plan(&self, u: u32, v: u32) -> (DVec3, f64) {
        let (pu, pv) = (self.pos[u as usize], self.pos[v as usize]);
        let mut q = self.quadric[u as usize];
        q.add(&self.quadric[v as usize]);
        let mid = (pu + pv) * 0.5;
        let len = pu.distance(pv);
        let mut best = [pu, pv, mid]
            .into_iter()
            .map(|p| (p, q.error(p)))
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .expect("three candidates");
        if let Some(p) = q.optimum() {
            // Keep the optimum near the edge: far-off minimisers of flat regions make spikes.
            if p.distance(mid) <= len {
                let e = q.error(p);
                if e < best.1 {
                    best = (p, e);
                }
            }
        }
        let skin = skin_distance(&self.skin[u as usize], &self.skin[v as usize]);
        let cost = best.1.max(0.0) + self.opts.skin_weight * skin * skin * len.powi(4);
        (best.0, cost)
    }

    fn push(&self, heap: &mut BinaryHeap<Reverse<Candidate>>, u: u32, v: u32) {
        let (a, b) = if u < v { (u, v) } else { (v, u) };
        let (_, cost) = self.plan(a, b);
        heap.push(Reverse(Candidate {
            cost: cost.to_bits(),
            u: a,
            v: b,
            stamp_u: self.stamp[a as usize],
            stamp_v: self.stamp[b as usize],
        }));
    }

    /// Whether collapsing (u, v) into `p` keeps the mesh manifold and its triangles unflipped.
    fn allowed(&self, u: u32, v: u32, p: DVec3) -> bool {
        let shared = self
            .live_faces(u)
            .filter(|&f| self.faces[f as usize].contains(&v))
            .count();
        if shared == 0 {
            return false;
        }
        let (nu, nv) = (self.neighbours(u), self.neighbours(v));
        let common = nu.iter().filter(|x| nv.binary_search(x).is_ok()).count();
        if common != shared {
            return false;
        }
        // An interior edge between two border vertices would pinch the surface.
        if shared == 2 && self.border[u as usize] && self.border[v as usize] {
            return false;
        }
        for (moving, other) in [(u, v), (v, u)] {
            for f in self.live_faces(moving) {
                let tri = self.faces[f as usize];
                if tri.contains(&other) {
                    continue;
                }
                let before = tri.map(|x| self.pos[x as usize]);
                let after = tri.map(|x| if x == moving { p } else { self.pos[x as usize] });
                let (n0, n1) = (normal_of(before), normal_of(after));
                let (l0, l1) = (n0.length(), n1.length());
                if l1 <= 1e-12 * (1.0 + l0) || l0 == 0.0 {
                    return false;
                }
                if n0.dot(n1) < self.opts.min_normal_cos * l0 * l1 {
                    return false;
                }
            }
        }
        true
    }

    fn collapse(&mut self, u: u32, v: u32, p: DVec3) {
        let (pu, pv) = (self.pos[u as usize], self.pos[v as usize]);
        let e = pv - pu;
        let t = if e.length_squared() > 0.0 {
            ((p - pu).dot(e) / e.length_squared()).clamp(0.0, 1.0)
        } else {
            0.5
        };
        self.skin[u as usize] = blend(&self.skin[u as usize], &self.skin[v as usize], t);
        let qv = self.quadric[v as usize];
        self.quadric[u as usize].add(&qv);
        self.pos[u as usize] = p;
        let moved: Vec<u32> = self.live_faces(v).collect();
        for f in moved {
            let tri = &mut self.faces[f as usize];
            if tri.contains(&u) {
                self.face_alive[f as usize] = false;
            } else {
                for x in tri.iter_mut() {
                    if *x == v {
                        *x = u;
                    }
                }
                self.around[u as usize].push(f);
            }
        }
        let alive = &self.face_alive;
        self.around[u as usize].retain(|&f| alive[f as usize]);
        self.around[v as usize].clear();
        self.alive[v as usize] = false;
        self.border[u as usize] |= self.border[v as usize];
        self.stamp[u as usize] += 1;
        self.stamp[v as usize] += 1;
    }
}

/// Simplifies `character`'s mesh to about `opts.target_triangles` triangles, keeping its
/// skeleton and anchors; unused vertices are dropped, the rest keep their original order.
pub fn decimate(
    character: &Character,
    opts: &DecimateOptions,
) -> Result<(Character, DecimateReport)> {
    let n = character.positions.len();
    ensure!(
        character.indices.len().is_multiple_of(3),
        "character '{}': index count {} is not a multiple of 3",
        character.id,
        character.indices.len()
    );
    ensure!(
        character.weights.len() == n,
        "character '{}': skin weights for {} of {n} vertices",
        character.id,
        character.weights.len()
    );
    let faces: Vec<[u32; 3]> = character
        .indices
        .chunks_exact(3)
        .map(|t| [t[0], t[1], t[2]])
        .collect();
    if let Some((f, _)) = faces
        .iter()
        .enumerate()
        .find(|(_, t)| t.iter().any(|&i| i as usize >= n))
    {
        anyhow::bail!(
            "character '{}': triangle {f} indexes past its {n} vertices",
            character.id
        );
    }
    let pos: Vec<DVec3> = character.positions.iter().map(|p| p.as_dvec3()).collect();
    let skin: Vec<Influences> = (0..n)
        .map(|v| {
            let (j, w) = character.weights.influences(v);
            let mut s: Influences = j.iter().zip(w).map(|(&j, &w)| (j, w as f64)).collect();
            s.sort_by_key(|x| x.0);
            s
        })
        .collect();
    let mut around = vec![Vec::new(); n];
    let mut face_alive = vec![true; faces.len()];
    let mut quadric = vec![Quadric::default(); n];
    // Edge → faces using it, to find the borders (edges with a single triangle).
    let mut edges: Vec<(u32, u32, u32)> = Vec::with_capacity(faces.len() * 3);
    for (f, t) in faces.iter().enumerate() {
        if t[0] == t[1] || t[1] == t[2] || t[0] == t[2] {
            face_alive[f] = false;
            continue;
        }
        let p = t.map(|i| pos[i as usize]);
        let nrm = normal_of(p);
        let area2 = nrm.length();
        if area2 > 0.0 {
            let unit = nrm / area2;
            let q = Quadric::plane(unit, -unit.dot(p[0]), area2 * 0.5);
            for &i in t {
                quadric[i as usize].add(&q);
            }
        }
        for &i in t {
            around[i as usize].push(f as u32);
        }
        for k in 0..3 {
            let (a, b) = (t[k], t[(k + 1) % 3]);
            edges.push((a.min(b), a.max(b), f as u32));
        }
    }
    edges.sort_unstable();
    let mut border = vec![false; n];
    let mut i = 0;
    while i < edges.len() {
        let mut k = i + 1;
        while k < edges.len() && edges[k].0 == edges[i].0 && edges[k].1 == edges[i].1 {
            k += 1;
        }
        if k - i == 1 {
            let (a, b, f) = edges[i];
            border[a as usize] = true;
            border[b as usize] = true;
            let t = faces[f as usize];
            let fnrm = normal_of(t.map(|x| pos[x as usize]));
            let dir = pos[b as usize] - pos[a as usize];
            let side = dir.cross(fnrm);
            if side.length() > 0.0 {
                let unit = side.normalize();
                let w = opts.border_weight * dir.length_squared();
                let q = Quadric::plane(unit, -unit.dot(pos[a as usize]), w);
                quadric[a as usize].add(&q);
                quadric[b as usize].add(&q);
            }
        }
        i = k;
    }
    let mut mesh = Mesh {
        pos,
        quadric,
        skin,
        faces,
        face_alive,
        around,
        stamp: vec![0; n],
        alive: vec![true; n],
        border,
        opts: *opts,
    };
    let mut heap = BinaryHeap::new();
    let mut last = (u32::MAX, u32::MAX);
    for &(a, b, _) in &edges {
        if (a, b) != last {
            mesh.push(&mut heap, a, b);
            last = (a, b);
        }
    }
    let triangles_before = mesh.face_alive.iter().filter(|&&a| a).count();
    let mut triangles = triangles_before;
    while triangles > opts.target_triangles {
        let Some(Reverse(c)) = heap.pop() else { break };
        let (u, v) = (c.u, c.v);
        if !mesh.alive[u as usize]
            || !mesh.alive[v as usize]
            || mesh.stamp[u as usize] != c.stamp_u
            || mesh.stamp[v as usize] != c.stamp_v
        {
            continue;
        }
        let (p, _) = mesh.plan(u, v);
        if !mesh.allowed(u, v, p) {
            continue;
        }
        let removed = mesh
            .live_faces(u)
            .filter(|&f| mesh.faces[f as usize].contains(&v))
            .count();
        mesh.collapse(u, v, p);
        triangles -= removed;
        for w in mesh.neighbours(u) {
            mesh.push(&mut heap, u, w);
        }
    }

    // Compact: keep referenced vertices in their original order.
    let mut remap = vec![u32::MAX; n];
    for (f, t) in mesh.faces.iter().enumerate() {
        if mesh.face_alive[f] {
            for &i in t {
                remap[i as usize] = 0;
            }
        }
    }
    let mut positions = Vec::new();
    let mut weights = SkinWeights {
        offsets: vec![0],
        joints: Vec::new(),
        weights: Vec::new(),
    };
    for (v, r) in remap.iter_mut().enumerate() {
        if *r == u32::MAX {
            continue;
        }
        *r = positions.len() as u32;
        positions.push(mesh.pos[v].as_vec3());
        let mut s = mesh.skin[v].clone();
        s.sort_by(|x, y| y.1.total_cmp(&x.1).then(x.0.cmp(&y.0)));
        let sum: f32 = s.iter().map(|x| x.1 as f32).sum();
        for (j, w) in s {
            weights.joints.push(j);
            weights.weights.push(w as f32 / sum);
        }
        weights.offsets.push(weights.joints.len() as u32);
    }
    let indices: Vec<u32> = mesh
        .faces
        .iter()
        .zip(&mesh.face_alive)
        .filter(|(_, &a)| a)
        .flat_map(|(t, _)| t.map(|i| remap[i as usize]))
        .collect();
    let report = DecimateReport {
        vertices_before: n,
        vertices_after: positions.len(),
        triangles_before: character.indices.len() / 3,
        triangles_after: indices.len() / 3,
    };
    let out = Character {
        id: character.id.clone(),
        skeleton: character.skeleton.clone(),
        positions,
        indices,
        weights,
        anchors: character.anchors.clone(),
    };
    Ok((out, report))
}

/// Lowest and highest y of a mesh (the floor contact and the standing height).
pub fn y_range(positions: &[Vec3]) -> (f32, f32) {
    positions
        .iter()
        .fold((f32::INFINITY, f32::NEG_INFINITY), |(lo, hi), p| {
            (lo.min(p.y), hi.max(p.y))
        })
}

#[cfg(test)]
mod tests {
    use super::*;
    use dihgen_synth::character::{Joint, Skeleton};
    use glam::Mat4;

    /// A closed UV sphere of radius 1 with `rings × segments` quads, skinned half/half to two
    /// joints by height.
    fn sphere(rings: usize, segments: usize) -> Character {
        let mut positions = vec![Vec3::Y];
        for r in 1..rings {
            let th = std::f32::consts::PI * r as f32 / rings as f32;
            for s in 0..segments {
                let ph = std::f32::consts::TAU * s as f32 / segments as f32;
                positions.push(Vec3::new(
                    th.sin() * ph.cos(),
                    th.cos(),
                    th.sin() * ph.sin(),
                ));
            }
        }
        positions.push(-Vec3::Y);
        let last = positions.len() as u32 - 1;
        let ring = |r: usize, s: usize| (1 + (r - 1) * segments + s % segments) as u32;
        let mut indices = Vec::new();
        for s in 0..segments {
            indices.extend([0, ring(1, s + 1), ring(1, s)]);
            indices.extend([last, ring(rings - 1, s), ring(rings - 1, s + 1)]);
        }
        for r in 1..rings - 1 {
            for s in 0..segments {
                let (a, b, c, d) = (
                    ring(r, s),
                    ring(r, s + 1),
                    ring(r + 1, s),
                    ring(r + 1, s + 1),
                );
                indices.extend([a, b, d, a, d, c]);
            }
        }
        let mut weights = SkinWeights {
            offsets: vec![0],
            joints: Vec::new(),
            weights: Vec::new(),
        };
        for p in &positions {
            let t = (p.y + 1.0) / 2.0;
            weights.joints.extend([0, 1]);
            weights.weights.extend([1.0 - t, t]);
            weights.offsets.push(weights.joints.len() as u32);
        }
        let joint = |name: &str, parent| Joint {
            name: name.into(),
            parent,
            bind_world: Mat4::IDENTITY,
        };
        Character {
            id: "sphere".into(),
            skeleton: Skeleton {
                joints: vec![joint("A", None), joint("B", Some(0))],
            },
            positions,
            indices,
            weights,
            anchors: Vec::new(),
        }
    }

    #[test]
    fn quadric_of_three_planes_has_their_corner_as_optimum() {
        let mut q = Quadric::plane(DVec3::X, -1.0, 1.0);
        q.add(&Quadric::plane(DVec3::Y, -2.0, 1.0));
        q.add(&Quadric::plane(DVec3::Z, 3.0, 1.0));
        let p = q.optimum().unwrap();
        assert!(p.abs_diff_eq(DVec3::new(1.0, 2.0, -3.0), 1e-12), "{p}");
        assert!(q.error(p).abs() < 1e-12);
        assert!((q.error(DVec3::new(2.0, 2.0, -3.0)) - 1.0).abs() < 1e-12);
        // One plane alone has no unique optimum.
        assert!(Quadric::plane(DVec3::X, 0.0, 1.0).optimum().is_none());
    }

    #[test]
    fn blended_influences_are_pruned_and_normalised() {
        let a: Influences = (0..6).map(|j| (j, 1.0 / 6.0)).collect();
        let b: Influences = (4..10).map(|j| (j, 1.0 / 6.0)).collect();
        let m = blend(&a, &b, 0.5);
        assert_eq!(m.len(), MAX_INFLUENCES);
        assert!((m.iter().map(|x| x.1).sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(m.windows(2).all(|w| w[0].0 < w[1].0));
        // Joints 4 and 5 are shared, so they carry the most weight and survive pruning.
        assert!(m.iter().any(|x| x.0 == 4) && m.iter().any(|x| x.0 == 5));
        assert!(skin_distance(&blend(&a, &b, 0.0), &a) < 1e-12);
        assert!((skin_distance(&a, &a)).abs() < 1e-12);
        assert!((skin_distance(&vec![(0, 1.0)], &vec![(1, 1.0)]) - 2.0).abs() < 1e-12);
    }

    #[test]
    fn sphere_keeps_its_shape_and_weights() {
        let full = sphere(40, 80);
        let opts = DecimateOptions {
            target_triangles: 800,
            ..Default::default()
        };
        let (low, report) = decimate(&full, &opts).unwrap();
        assert!(
            report.triangles_after <= 800 && report.triangles_after > 700,
            "{report:?}"
        );
        assert_eq!(report.vertices_after, low.positions.len());
        assert_eq!(low.indices.len() / 3, report.triangles_after);
        // Closed and manifold: Euler characteristic of a sphere.
        let v = low.positions.len() as i64;
        let f = (low.indices.len() / 3) as i64;
        assert_eq!(v - 3 * f / 2 + f, 2, "V - E + F");
        for p in &low.positions {
            assert!((p.length() - 1.0).abs() < 0.01, "vertex {p} off the sphere");
        }
        // Weights stay normalised and close to the linear-in-height skinning of the input.
        for (k, p) in low.positions.iter().enumerate() {
            let (j, w) = low.weights.influences(k);
            assert!((w.iter().sum::<f32>() - 1.0).abs() < 1e-5);
            let wb = j.iter().zip(w).find(|x| *x.0 == 1).map_or(0.0, |x| *x.1);
            assert!(
                (wb - (p.y + 1.0) / 2.0).abs() < 0.03,
                "vertex {p}: weight {wb}"
            );
        }
        // Outward orientation kept: every triangle's normal points away from the centre.
        for t in low.indices.chunks_exact(3) {
            let p = [0, 1, 2].map(|k| low.positions[t[k] as usize]);
            let n = (p[1] - p[0]).cross(p[2] - p[0]);
            assert!(n.dot(p[0] + p[1] + p[2]) > 0.0);
        }
        assert_eq!(decimate(&full, &opts).unwrap().0, low, "deterministic");
    }

    #[test]
    fn open_border_stays_in_place() {
        // A hemisphere: the sphere's upper half, whose rim must stay on y = 0.
        let mut c = sphere(40, 80);
        let keep: Vec<u32> = c
            .indices
            .chunks_exact(3)
            .filter(|t| t.iter().all(|&i| c.positions[i as usize].y >= -1e-6))
            .flatten()
            .copied()
            .collect();
        c.indices = keep;
        let rim_before = c.positions.iter().filter(|p| p.y.abs() < 1e-6).count();
        assert_eq!(rim_before, 80);
        let (low, _) = decimate(
            &c,
            &DecimateOptions {
                target_triangles: 400,
                ..Default::default()
            },
        )
        .unwrap();
        let (lo, _) = y_range(&low.positions);
        assert!(lo.abs() < 1e-4, "rim moved to y = {lo}");
        for p in low.positions.iter().filter(|p| p.y.abs() < 1e-4) {
            assert!((p.length() - 1.0).abs() < 0.01, "rim vertex {p}");
        }
    }

    #[test]
    fn bad_indices_are_reported() {
        let mut c = sphere(4, 8);
        c.indices[5] = 999;
        let err = decimate(&c, &DecimateOptions::default()).unwrap_err();
        assert!(err.to_string().contains("triangle 1 indexes past"), "{err}");
    }
}
