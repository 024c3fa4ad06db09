//! MakeHuman clothes proxies (`.mhclo` + `.obj`) fitted to shaped bodies.
//!
//! A `.mhclo` file gives, per garment vertex, either one base-mesh vertex (the garment vertex
//! sits on it) or three base-mesh reference vertices with weights and an offset:
//! `p = w0·v0 + w1·v1 + w2·v2 + S·d`, where `S = diag(sx, sy, sz)` and `sx` is the x distance
//! between the two `x_scale` reference vertices of the shaped body divided by the distance
//! stored in the file (likewise y, z), so offsets grow with the body. References may be helper
//! vertices (tights, skirt), which is why [`Built`] keeps the whole shaped base mesh.
//! Garment vertices take the skin weights of their reference vertices (mixed by the weights),
//! and body faces touching a vertex of the garment's `delete_verts` are hidden.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, ensure, Context, Result};
use glam::{DVec3, Vec3};

use dihgen_synth::character::{Character, SkinWeights};
use dihgen_types::rng::Rng;

use crate::cast::Sex;
use crate::makehuman::{parse_obj, read_text, Built, OBJ_TO_METERS};

/// Most skin influences kept per garment vertex.
const MAX_INFLUENCES: usize = 8;

/// How one garment vertex follows the base mesh.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct RefVertex {
    pub verts: [usize; 3],
    pub weights: [f64; 3],
    /// Offset in base-mesh units, scaled by the x/y/z scale references.
    pub offset: DVec3,
}

/// A parsed MakeHuman garment.
#[derive(Debug, Clone, PartialEq)]
pub struct Garment {
    pub name: String,
    /// Lower-case `tag` values.
    pub tags: Vec<String>,
    /// Layer order (`z_depth`): inner garments first.
    pub z_depth: i32,
    /// `x_scale`, `y_scale`, `z_scale`: (vertex a, vertex b, base-mesh distance).
    pub scales: [Option<(usize, usize, f64)>; 3],
    pub refs: Vec<RefVertex>,
    /// Triangles over garment vertices.
    pub triangles: Vec<[u32; 3]>,
    /// Base-mesh vertices hidden under the garment.
    pub delete_verts: Vec<usize>,
    /// The `.mhclo` file it came from.
    pub source: PathBuf,
}

/// hm08 vertex count: every reference must be below it.
const BASE_VERTICES: usize = 19158;

impl Garment {
    /// Parses `<name>.mhclo` and the `obj_file` it names (relative to the `.mhclo`).
    pub fn load(mhclo: &Path) -> Result<Garment> {
        let text = read_text(mhclo)?;
        let p = mhclo.display();
        let mut name = None;
        let mut obj_file = None;
        let mut tags = Vec::new();
        let mut z_depth = 0;
        let mut scales = [None; 3];
        let mut refs = Vec::new();
        let mut delete_verts = Vec::new();
        #[derive(PartialEq)]
        enum Section {
            Header,
            Verts,
            Delete,
        }
        let mut section = Section::Header;
        let vertex = |tok: &str, n: usize| -> Result<usize> {
            let v: usize = tok
                .parse()
                .map_err(|_| anyhow!("{p}:{n}: bad vertex index '{tok}'"))?;
            ensure!(
                v < BASE_VERTICES,
                "{p}:{n}: vertex {v} out of range (the hm08 base mesh has {BASE_VERTICES})"
            );
            Ok(v)
        };
        let number = |tok: &str, n: usize| -> Result<f64> {
            tok.parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| anyhow!("{p}:{n}: bad number '{tok}'"))
        };
        for (i, line) in text.lines().enumerate() {
            let n = i + 1;
            let line = line.split('#').next().unwrap_or("").trim();
            let tok: Vec<&str> = line.split_whitespace().collect();
            let Some(&key) = tok.first() else {
                if section == Section::Verts {
                    section = Section::Header;
                }
                continue;
            };
            let starts_numeric = key.parse::<f64>().is_ok();
            if section == Section::Verts && starts_numeric {
                match tok.len() {
                    1 => refs.push(RefVertex {
                        verts: [vertex(tok[0], n)?; 3],
                        weights: [1.0, 0.0, 0.0],
                        offset: DVec3::ZERO,
                    }),
                    9 => {
                        let mut r = RefVertex {
                            verts: [0; 3],
                            weights: [0.0; 3],
                            offset: DVec3::ZERO,
                        };
                        for k in 0..3 {
                            r.verts[k] = vertex(tok[k], n)?;
                            r.weights[k] = number(tok[3 + k], n)?;
                        }
                        r.offset =
                            DVec3::new(number(tok[6], n)?, number(tok[7], n)?, number(tok[8], n)?);
                        refs.push(r);
                    }
                    k => bail!(
                        "{p}:{n}: reference vertex line has {k} fields, expected 1 or 9 \
                         (v0 v1 v2 w0 w1 w2 dx dy dz)"
                    ),
                }
                continue;
            }
            if section == Section::Delete && (starts_numeric || key == "-") {
                let mut k = 0;
                while k < tok.len() {
                    let a = vertex(tok[k], n)?;
                    if tok.get(k + 1) == Some(&"-") {
                        let b = vertex(
                            tok.get(k + 2)
                                .ok_or_else(|| anyhow!("{p}:{n}: range '{a} -' has no end"))?,
                            n,
                        )?;
                        ensure!(a <= b, "{p}:{n}: range {a} - {b} is reversed");
                        delete_verts.extend(a..=b);
                        k += 3;
                    } else {
                        delete_verts.push(a);
                        k += 1;
                    }
                }
                continue;
            }
            section = Section::Header;
            match key {
                "name" => name = tok.get(1).map(|s| s.to_string()),
                "obj_file" => obj_file = Some(tok[1..].join(" ")),
                "tag" => tags.push(tok[1..].join(" ").to_lowercase()),
                "z_depth" => {
                    z_depth = tok
                        .get(1)
                        .and_then(|s| s.parse().ok())
                        .ok_or_else(|| anyhow!("{p}:{n}: z_depth needs an integer"))?
                }
                "x_scale" | "y_scale" | "z_scale" => {
                    ensure!(
                        tok.len() == 4,
                        "{p}:{n}: {key} needs 'vertex vertex distance'"
                    );
                    let d = number(tok[3], n)?;
                    ensure!(d > 0.0, "{p}:{n}: {key} distance {d} must be positive");
                    let axis = (key.as_bytes()[0] - b'x') as usize;
                    scales[axis] = Some((vertex(tok[1], n)?, vertex(tok[2], n)?, d));
                }
                "verts" => section = Section::Verts,
                "delete_verts" => section = Section::Delete,
                _ => {}
            }
        }
        let obj_file = obj_file.ok_or_else(|| anyhow!("{p}: no 'obj_file' line"))?;
        ensure!(
            !refs.is_empty(),
            "{p}: no reference vertices ('verts' section)"
        );
        let obj_path = mhclo
            .parent()
            .unwrap_or_else(|| Path::new("."))
            .join(&obj_file);
        let obj = parse_obj(&read_text(&obj_path)?, &obj_path)?;
        ensure!(
            obj.positions.len() == refs.len(),
            "{}: {} vertices, but {p} has {} reference vertices",
            obj_path.display(),
            obj.positions.len(),
            refs.len()
        );
        let mut triangles = Vec::new();
        for f in &obj.faces {
            for i in 1..f.vertices.len() - 1 {
                triangles.push([
                    f.vertices[0] as u32,
                    f.vertices[i] as u32,
                    f.vertices[i + 1] as u32,
                ]);
            }
        }
        ensure!(!triangles.is_empty(), "{}: no faces", obj_path.display());
        delete_verts.sort_unstable();
        delete_verts.dedup();
        let name = name.unwrap_or_else(|| {
            mhclo
                .file_stem()
                .map(|s| s.to_string_lossy().into_owned())
                .unwrap_or_default()
        });
        Ok(Garment {
            name,
            tags,
            z_depth,
            scales,
            refs,
            triangles,
            delete_verts,
            source: mhclo.to_path_buf(),
        })
    }

    /// Whether this garment is footwear (tag `shoes` or a name containing `shoe`).
    pub(crate) fn is_shoes(&self) -> bool {
        self.tags.iter().any(|t| t == "shoes") || self.name.to_lowercase().contains("shoe")
    }

    /// Garment vertex positions on a shaped body (`base` = all base-mesh vertices, world frame).
    pub fn fit(&self, base: &[Vec3]) -> Result<Vec<Vec3>> {
        ensure!(
            base.len() >= BASE_VERTICES,
            "{}: the body has {} base-mesh vertices, expected the full hm08 mesh ({BASE_VERTICES})",
            self.source.display(),
            base.len()
        );
        let mut scale = DVec3::ZERO;
        for axis in 0..3 {
            scale[axis] = match self.scales[axis] {
                Some((a, b, d)) => (base[a].as_dvec3()[axis] - base[b].as_dvec3()[axis]).abs() / d,
                None => OBJ_TO_METERS,
            };
        }
        Ok(self
            .refs
            .iter()
            .map(|r| {
                let mut p = r.offset * scale;
                for k in 0..3 {
                    p += r.weights[k] * base[r.verts[k]].as_dvec3();
                }
                p.as_vec3()
            })
            .collect())
    }

    /// Skin influences of each garment vertex, mixed from its reference vertices.
    pub fn influences(&self, built: &Built) -> Result<Vec<Vec<(u16, f32)>>> {
        self.refs
            .iter()
            .enumerate()
            .map(|(i, r)| {
                let mut acc: BTreeMap<u16, f64> = BTreeMap::new();
                for k in 0..3 {
                    if r.weights[k] <= 0.0 {
                        continue;
                    }
                    for &(j, w) in &built.base_influences[r.verts[k]] {
                        *acc.entry(j).or_default() += r.weights[k] * w as f64;
                    }
                }
                let mut v: Vec<(u16, f64)> = acc.into_iter().filter(|e| e.1 > 0.0).collect();
                v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
                v.truncate(MAX_INFLUENCES);
                let total: f64 = v.iter().map(|e| e.1).sum();
                ensure!(
                    total > 0.0,
                    "{}: garment vertex {i} has no skin weights (its reference vertices {:?} \
                     are unweighted)",
                    self.source.display(),
                    r.verts
                );
                Ok(v.into_iter()
                    .map(|(j, w)| (j, (w / total) as f32))
                    .collect())
            })
            .collect()
    }
}

/// Dresses a built character: hides the body faces under the garments (dropping body vertices
/// no longer used), appends the fitted, skinned garments (in `z_depth` order), and lifts the
/// whole character so that its lowest vertex (e.g. a shoe sole) is on y = 0.
pub fn dress(built: &Built, garments: &[&Garment]) -> Result<Character> {
    let body = &built.character;
    let mut hidden = vec![false; built.base_positions.len()];
    for g in garments {
        for &v in &g.delete_verts {
            hidden[v] = true;
        }
    }
    // Body triangles with no hidden vertex, and the body vertices they use.
    let mut used = vec![u32::MAX; body.positions.len()];
    let mut kept = Vec::new();
    let mut indices = Vec::with_capacity(body.indices.len());
    for t in body.indices.chunks_exact(3) {
        if t.iter().any(|&i| hidden[built.body_vertices[i as usize]]) {
            continue;
        }
        indices.extend_from_slice(t);
    }
    for &i in &indices {
        used[i as usize] = 0;
    }
    for (i, u) in used.iter_mut().enumerate() {
        if *u == 0 {
            *u = kept.len() as u32;
            kept.push(i);
        }
    }
    for i in indices.iter_mut() {
        *i = used[*i as usize];
    }
    let mut positions: Vec<Vec3> = kept.iter().map(|&i| body.positions[i]).collect();
    let mut weights = SkinWeights {
        offsets: vec![0],
        joints: Vec::new(),
        weights: Vec::new(),
    };
    for &i in &kept {
        let (j, w) = body.weights.influences(i);
        weights.joints.extend_from_slice(j);
        weights.weights.extend_from_slice(w);
        weights.offsets.push(weights.joints.len() as u32);
    }
    let surface = SurfaceQuery::new(&body.positions, &body.indices, 0.03)?;
    let mut order: Vec<&Garment> = garments.to_vec();
    order.sort_by(|a, b| a.z_depth.cmp(&b.z_depth).then(a.name.cmp(&b.name)));
    for g in order {
        let base = positions.len() as u32;
        let mut fitted = g.fit(&built.base_positions)?;
        push_out(&surface, &mut fitted);
        positions.extend(fitted);
        for infl in g.influences(built)? {
            for (j, w) in infl {
                weights.joints.push(j);
                weights.weights.push(w);
            }
            weights.offsets.push(weights.joints.len() as u32);
        }
        for t in &g.triangles {
            indices.extend(t.iter().map(|&i| base + i));
        }
    }
    let (_, skeleton, anchors) = stand_on_floor(&mut positions, body);
    Ok(Character {
        id: body.id.clone(),
        skeleton,
        positions,
        indices,
        weights,
        anchors,
    })
}

/// Garment vertices this close to the body (meters) are moved out to it.
const PUSH_RADIUS: f32 = 0.05;
/// Clearance (meters) of a pushed-out garment vertex above the body surface.
const CLEARANCE: f32 = 0.001;

/// Moves garment vertices that lie inside the body (MakeHuman's cuffs and collars dip up to
/// about 1 cm into the skin) out along the nearest body normal to `CLEARANCE` above it, so
/// that the rest-pose garment never hides inside the body's depth.
pub fn push_out(body: &SurfaceQuery, garment: &mut [Vec3]) {
    for p in garment.iter_mut() {
        if let Some((i, d)) = body.nearest(*p, PUSH_RADIUS) {
            if d < 0.0 {
                *p += body.normal(i) * (CLEARANCE - d);
            }
        }
    }
}

/// The garments of a MakeHuman assets folder, split into suits and shoes.
#[derive(Debug, Clone)]
pub struct Wardrobe {
    pub suits: Vec<Garment>,
    pub shoes: Vec<Garment>,
}

fn find_mhclo(dir: &Path, out: &mut Vec<PathBuf>) -> Result<()> {
    let entries =
        std::fs::read_dir(dir).with_context(|| format!("cannot list {}", dir.display()))?;
    for e in entries {
        let path = e
            .with_context(|| format!("cannot list {}", dir.display()))?
            .path();
        if path.is_dir() {
            find_mhclo(&path, out)?;
        } else if path.extension().is_some_and(|x| x == "mhclo") {
            out.push(path);
        }
    }
    Ok(())
}

impl Wardrobe {
    /// Loads every `.mhclo` below `dir` (sorted by path).
    pub fn load(dir: &Path) -> Result<Wardrobe> {
        let mut files = Vec::new();
        find_mhclo(dir, &mut files)?;
        files.sort();
        ensure!(
            !files.is_empty(),
            "{}: no .mhclo garments found (expected e.g. clothes/<name>/<name>.mhclo)",
            dir.display()
        );
        let mut w = Wardrobe {
            suits: Vec::new(),
            shoes: Vec::new(),
        };
        for f in files {
            let g = Garment::load(&f)?;
            if g.is_shoes() {
                w.shoes.push(g);
            } else {
                w.suits.push(g);
            }
        }
        Ok(w)
    }

    /// A deterministic outfit for item `index` of a cast: one suit fitting `sex` by name
    /// (`female*` / `male*`, or unprefixed for anyone) and one pair of shoes, where available.
    pub(crate) fn outfit_for(&self, sex: Sex, seed: u64, index: u64) -> Vec<&Garment> {
        let mut rng = Rng::for_item(seed ^ 0x636c_6f74_6865_7321, index);
        let fits = |g: &&Garment| {
            let n = g.name.to_lowercase();
            match sex {
                Sex::Female => !n.starts_with("male"),
                Sex::Male => !n.starts_with("female"),
            }
        };
        let suits: Vec<&Garment> = self.suits.iter().filter(fits).collect();
        let mut out = Vec::new();
        if !suits.is_empty() {
            out.push(suits[rng.below(suits.len() as u64) as usize]);
        }
        if !self.shoes.is_empty() {
            out.push(&self.shoes[rng.below(self.shoes.len() as u64) as usize]);
        }
        out
    }
}

/// Nearest-vertex signed distances to a surface (positive outside, along the vertex normals),
/// over a uniform grid of the surface vertices.
#[derive(Debug, Clone)]
pub struct SurfaceQuery {
    positions: Vec<Vec3>,
    normals: Vec<Vec3>,
    cell: f32,
    grid: BTreeMap<(i32, i32, i32), Vec<u32>>,
}

impl SurfaceQuery {
    /// Indexes a triangle mesh; `cell` is the grid size in meters (a few vertex spacings).
    pub fn new(positions: &[Vec3], indices: &[u32], cell: f32) -> Result<SurfaceQuery> {
        let normals = crate::glb::vertex_normals(positions, indices)?;
        let mut grid: BTreeMap<(i32, i32, i32), Vec<u32>> = BTreeMap::new();
        let mut used = vec![false; positions.len()];
        for &i in indices {
            used[i as usize] = true;
        }
        for (i, p) in positions.iter().enumerate() {
            if used[i] {
                grid.entry(Self::key(*p, cell)).or_default().push(i as u32);
            }
        }
        Ok(SurfaceQuery {
            positions: positions.to_vec(),
            normals,
            cell,
            grid,
        })
    }

    fn key(p: Vec3, cell: f32) -> (i32, i32, i32) {
        let k = (p / cell).floor();
        (k.x as i32, k.y as i32, k.z as i32)
    }

    /// Signed distance of `p` to the plane of its nearest surface vertex within `radius`, or
    /// `None` when no vertex is that close.
    pub fn signed_distance(&self, p: Vec3, radius: f32) -> Option<f32> {
        self.nearest(p, radius).map(|(_, d)| d)
    }

    /// Normal of surface vertex `i`.
    pub fn normal(&self, i: u32) -> Vec3 {
        self.normals[i as usize]
    }

    /// The nearest surface vertex within `radius` and the signed distance of `p` to its plane.
    pub fn nearest(&self, p: Vec3, radius: f32) -> Option<(u32, f32)> {
        let r = (radius / self.cell).ceil() as i32;
        let (kx, ky, kz) = Self::key(p, self.cell);
        let mut best: Option<(f32, u32)> = None;
        for x in kx - r..=kx + r {
            for y in ky - r..=ky + r {
                for z in kz - r..=kz + r {
                    for &i in self.grid.get(&(x, y, z)).into_iter().flatten() {
                        let d = self.positions[i as usize].distance_squared(p);
                        if d <= radius * radius && best.is_none_or(|b| d < b.0) {
                            best = Some((d, i));
                        }
                    }
                }
            }
        }
        best.map(|(_, i)| {
            (
                i,
                (p - self.positions[i as usize]).dot(self.normals[i as usize]),
            )
        })
    }
}

/// Lifts a dressed mesh so its lowest vertex (a sole, a hem) touches the floor `y = 0`, moving
/// the body's skeleton and anchors with it; returns the lift and the moved skeleton and anchors.
pub(crate) fn stand_on_floor(
    positions: &mut [Vec3],
    body: &Character,
) -> (
    f32,
    dihgen_synth::character::Skeleton,
    Vec<dihgen_synth::character::Anchor>,
) {
    let lift = -positions.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    let up = Vec3::new(0.0, lift, 0.0);
    positions.iter_mut().for_each(|p| *p += up);
    let mut skeleton = body.skeleton.clone();
    for j in &mut skeleton.joints {
        j.bind_world.w_axis += up.extend(0.0);
    }
    let mut anchors = body.anchors.clone();
    anchors.iter_mut().for_each(|a| a.bind_position += up);
    (lift, skeleton, anchors)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn write(dir: &Path, name: &str, text: &str) -> PathBuf {
        let p = dir.join(name);
        std::fs::write(&p, text).unwrap();
        p
    }

    #[test]
    fn mhclo_sections_parse_and_errors_name_the_line() {
        let dir = tempfile::tempdir().unwrap();
        write(dir.path(), "g.obj", "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n");
        let p = write(
            dir.path(),
            "g.mhclo",
            "name g\nobj_file g.obj\ntag Shoes\nx_scale 1 2 0.5\nz_depth 3\nverts 0\n5\n1 2 3 0.5 0.25 0.25 0.1 0 -0.1\n4 4 4 1 0 0 0 0 0\n\ndelete_verts\n7 - 9 12\n20\n",
        );
        let g = Garment::load(&p).unwrap();
        assert_eq!(g.refs.len(), 3);
        assert_eq!(g.refs[0].verts, [5; 3]);
        assert_eq!(g.refs[1].weights, [0.5, 0.25, 0.25]);
        assert_eq!(g.delete_verts, vec![7, 8, 9, 12, 20]);
        assert_eq!(g.scales[0], Some((1, 2, 0.5)));
        assert!(g.is_shoes() && g.z_depth == 3);

        // Fitting: weights mix positions, offsets scale with the x reference distance.
        let mut base = vec![Vec3::ZERO; BASE_VERTICES];
        base[1] = Vec3::new(1.0, 0.0, 0.0);
        base[2] = Vec3::new(2.0, 0.0, 0.0);
        base[3] = Vec3::new(0.0, 4.0, 0.0);
        base[5] = Vec3::new(0.0, 0.0, 1.0);
        let fit = g.fit(&base).unwrap();
        assert_eq!(fit[0], Vec3::new(0.0, 0.0, 1.0));
        // 0.5·(1,0,0) + 0.25·(2,0,0) + 0.25·(0,4,0) + (0.1·(1/0.5), 0, -0.1·0.1).
        assert!(
            (fit[1] - Vec3::new(1.2, 1.0, -0.01)).length() < 1e-6,
            "{:?}",
            fit[1]
        );

        write(
            dir.path(),
            "b.mhclo",
            "obj_file g.obj\nverts 0\n1 2 3 0.5\n",
        );
        let err = format!(
            "{:#}",
            Garment::load(&dir.path().join("b.mhclo")).unwrap_err()
        );
        assert!(
            err.contains("b.mhclo:3: reference vertex line has 4 fields"),
            "{err}"
        );
        write(dir.path(), "c.mhclo", "obj_file g.obj\nverts 0\n1\n2\n");
        let err = format!(
            "{:#}",
            Garment::load(&dir.path().join("c.mhclo")).unwrap_err()
        );
        assert!(
            err.contains("3 vertices, but") && err.contains("2 reference"),
            "{err}"
        );
    }

    #[test]
    fn signed_distance_is_positive_outside_a_box() {
        // A closed cube of side 1 centred at the origin, outward-facing triangles.
        let v: Vec<Vec3> = (0..8)
            .map(|i| {
                Vec3::new(
                    (i & 1) as f32 - 0.5,
                    ((i >> 1) & 1) as f32 - 0.5,
                    ((i >> 2) & 1) as f32 - 0.5,
                )
            })
            .collect();
        let quads = [
            [0, 2, 3, 1],
            [4, 5, 7, 6],
            [0, 1, 5, 4],
            [2, 6, 7, 3],
            [0, 4, 6, 2],
            [1, 3, 7, 5],
        ];
        let mut idx = Vec::new();
        for q in quads {
            idx.extend([q[0], q[1], q[2], q[0], q[2], q[3]]);
        }
        let s = SurfaceQuery::new(&v, &idx, 0.5).unwrap();
        assert!(s.signed_distance(Vec3::splat(0.6), 1.0).unwrap() > 0.0);
        assert!(s.signed_distance(Vec3::splat(0.4), 1.0).unwrap() < 0.0);
        assert!(s.signed_distance(Vec3::splat(5.0), 1.0).is_none());
    }
}
