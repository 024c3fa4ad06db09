//! Writes a `Character` as binary glTF 2.0 (`.glb`), byte-deterministically.
//!
//! Layout: one skinned mesh with one triangle primitive (POSITION, NORMAL, JOINTS_n/WEIGHTS_n
//! in as many sets of 4 as the most influenced vertex needs, indices), one skin whose joints
//! are nodes `0..J` with their bind-pose local transforms, the keypoint anchors as child nodes
//! of their joints (marked with `extras.dihgen_anchor`), and the mesh node at the scene root.

use std::path::Path;

use anyhow::{anyhow, ensure, Context, Result};
use glam::{Mat4, Quat, Vec3};
use serde_json::{json, Value};

use dihgen_format::atomic::write_atomic;
use dihgen_synth::character::Character;

const GLB_MAGIC: u32 = 0x4654_6C67;
const CHUNK_JSON: u32 = 0x4E4F_534A;
const CHUNK_BIN: u32 = 0x004E_4942;
const ARRAY_BUFFER: u32 = 34962;
const ELEMENT_ARRAY_BUFFER: u32 = 34963;
const FLOAT: u32 = 5126;
const UNSIGNED_BYTE: u32 = 5121;
const UNSIGNED_SHORT: u32 = 5123;
const UNSIGNED_INT: u32 = 5125;

/// Writes `character` to `path` (through a temporary file and a rename).
pub fn write_glb(character: &Character, path: &Path) -> Result<()> {
    write_glb_with_extras(character, &Value::Null, path)
}

/// Like [`write_glb`], adding `extras` (e.g. the build parameters) to the scene's extras.
pub fn write_glb_with_extras(character: &Character, extras: &Value, path: &Path) -> Result<()> {
    let bytes = to_glb(character, extras)
        .with_context(|| format!("cannot encode character '{}' as glTF", character.id))?;
    write_atomic(path, &bytes)
}

/// How a GLB's vertex attributes are encoded; every choice is core glTF 2.0 and read by
/// [`Character::load`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct GlbOptions {
    /// Write `NORMAL` (dihgen renders depth only and never reads them; other viewers shade
    /// with them).
    pub normals: bool,
    /// `JOINTS_n` as unsigned bytes (when the skeleton has at most 256 joints) and `WEIGHTS_n`
    /// as normalized unsigned shorts summing to exactly 65535 per vertex, instead of unsigned
    /// shorts and floats.
    pub compact_skin: bool,
}

impl Default for GlbOptions {
    /// The full layout: normals, float weights.
    fn default() -> Self {
        Self {
            normals: true,
            compact_skin: false,
        }
    }
}

impl GlbOptions {
    /// The smallest layout: no normals, compact skin (36 bytes per vertex with up to 8
    /// influences instead of 72).
    pub fn compact() -> Self {
        Self {
            normals: false,
            compact_skin: true,
        }
    }
}

/// Weights quantized to `u16` units that sum to exactly 65535 (largest remainders round up).
fn quantize_weights(w: &[f32]) -> Vec<u16> {
    const FULL: u32 = 65535;
    let sum: f64 = w.iter().map(|&x| x as f64).sum();
    let scaled: Vec<f64> = w.iter().map(|&x| x as f64 / sum * FULL as f64).collect();
    let mut q: Vec<u32> = scaled.iter().map(|x| x.floor() as u32).collect();
    let mut left = FULL - q.iter().sum::<u32>().min(FULL);
    let mut order: Vec<usize> = (0..w.len()).collect();
    order.sort_by(|&a, &b| {
        (scaled[b] - scaled[b].floor())
            .total_cmp(&(scaled[a] - scaled[a].floor()))
            .then(a.cmp(&b))
    });
    for &k in order.iter().cycle().take(w.len() * 2) {
        if left == 0 {
            break;
        }
        q[k] += 1;
        left -= 1;
    }
    q.into_iter().map(|x| x.min(FULL) as u16).collect()
}

/// Area-weighted vertex normals of a triangle mesh, normalized.
///
/// Fails on a vertex that only touches degenerate triangles (or none), naming it.
pub fn vertex_normals(positions: &[Vec3], indices: &[u32]) -> Result<Vec<Vec3>> {
    ensure!(
        indices.len().is_multiple_of(3),
        "index count {} is not a multiple of 3",
        indices.len()
    );
    let mut acc = vec![glam::DVec3::ZERO; positions.len()];
    for (t, tri) in indices.chunks_exact(3).enumerate() {
        let mut p = [glam::DVec3::ZERO; 3];
        for k in 0..3 {
            let v = *positions.get(tri[k] as usize).ok_or_else(|| {
                anyhow!(
                    "triangle {t}: index {} out of range ({} vertices)",
                    tri[k],
                    positions.len()
                )
            })?;
            p[k] = v.as_dvec3();
        }
        // |cross| is twice the area: the sum weights each face by its area.
        let n = (p[1] - p[0]).cross(p[2] - p[0]);
        for &v in tri {
            acc[v as usize] += n;
        }
    }
    acc.iter()
        .enumerate()
        .map(|(v, n)| {
            let len = n.length();
            ensure!(
                len > 0.0 && len.is_finite(),
                "vertex {v} has no normal (no non-degenerate triangle)"
            );
            Ok((*n / len).as_vec3())
        })
        .collect()
}

/// Collects bufferViews in one binary buffer, each 4-byte aligned.
struct Bin {
    data: Vec<u8>,
    views: Vec<Value>,
}

impl Bin {
    fn push(&mut self, bytes: &[u8], target: Option<u32>) -> usize {
        while !self.data.len().is_multiple_of(4) {
            self.data.push(0);
        }
        let mut view = json!({
            "buffer": 0,
            "byteOffset": self.data.len(),
            "byteLength": bytes.len(),
        });
        if let Some(t) = target {
            view["target"] = json!(t);
        }
        self.data.extend_from_slice(bytes);
        self.views.push(view);
        self.views.len() - 1
    }
}

fn f32_bytes(v: impl IntoIterator<Item = f32>) -> Vec<u8> {
    v.into_iter().flat_map(f32::to_le_bytes).collect()
}

/// Local TRS properties of a node (identity parts left out).
fn trs(local: Mat4, node: &mut Value) {
    let (s, r, t) = local.to_scale_rotation_translation();
    if t != Vec3::ZERO {
        node["translation"] = json!(t.to_array());
    }
    if !r.abs_diff_eq(Quat::IDENTITY, 1e-7) {
        node["rotation"] = json!(r.normalize().to_array());
    }
    if !s.abs_diff_eq(Vec3::ONE, 1e-6) {
        node["scale"] = json!(s.to_array());
    }
}

/// Checks that `c` is self-consistent before encoding it.
fn check(c: &Character) -> Result<()> {
    let n = c.positions.len();
    let j = c.skeleton.joints.len();
    ensure!(n > 0, "no vertices");
    ensure!(
        j > 0 && j <= u16::MAX as usize,
        "{j} joints (need 1..=65535)"
    );
    ensure!(
        !c.indices.is_empty() && c.indices.len().is_multiple_of(3),
        "index count {} is not a positive multiple of 3",
        c.indices.len()
    );
    if let Some(i) = c.indices.iter().position(|&i| i as usize >= n) {
        return Err(anyhow!(
            "index {i} = {} out of range ({n} vertices)",
            c.indices[i]
        ));
    }
    for (v, p) in c.positions.iter().enumerate() {
        ensure!(p.is_finite(), "vertex {v} position {p} is not finite");
    }
    for (k, joint) in c.skeleton.joints.iter().enumerate() {
        if let Some(p) = joint.parent {
            ensure!(
                p < k,
                "joint {k} '{}': parent {p} does not come before it",
                joint.name
            );
        }
        ensure!(
            joint.bind_world.is_finite() && joint.bind_world.determinant().abs() > 1e-12,
            "joint {k} '{}': bind transform is not invertible",
            joint.name
        );
    }
    let w = &c.weights;
    ensure!(
        w.offsets.len() == n + 1 && w.offsets[0] == 0,
        "skin weights: {} offsets for {n} vertices (need {})",
        w.offsets.len(),
        n + 1
    );
    ensure!(
        w.joints.len() == w.weights.len()
            && *w.offsets.last().unwrap_or(&0) as usize == w.joints.len(),
        "skin weights: offsets, joints and weights disagree in length"
    );
    for v in 0..n {
        let (a, b) = (w.offsets[v] as usize, w.offsets[v + 1] as usize);
        ensure!(a < b, "vertex {v} has no skin weights");
        let mut seen = std::collections::BTreeSet::new();
        let mut sum = 0.0f64;
        for k in a..b {
            ensure!(
                (w.joints[k] as usize) < j,
                "vertex {v}: joint {} out of range",
                w.joints[k]
            );
            ensure!(
                seen.insert(w.joints[k]),
                "vertex {v}: joint {} listed twice",
                w.joints[k]
            );
            ensure!(
                w.weights[k].is_finite() && w.weights[k] > 0.0,
                "vertex {v}: weight {} not positive",
                w.weights[k]
            );
            sum += w.weights[k] as f64;
        }
        ensure!(
            (sum - 1.0).abs() < 1e-4,
            "vertex {v}: weights sum to {sum}, not 1"
        );
    }
    for a in &c.anchors {
        ensure!(
            a.joint < j,
            "anchor '{}': joint {} out of range",
            a.name,
            a.joint
        );
        ensure!(
            a.bind_position.is_finite(),
            "anchor '{}': position not finite",
            a.name
        );
    }
    Ok(())
}

/// Encodes `character` as a GLB file; `extras` (unless null) goes to `scenes[0].extras.params`.
pub fn to_glb(c: &Character, extras: &Value) -> Result<Vec<u8>> {
    to_glb_with(c, extras, &GlbOptions::default())
}

/// Like [`to_glb`], with the given attribute encoding.
pub fn to_glb_with(c: &Character, extras: &Value, options: &GlbOptions) -> Result<Vec<u8>> {
    check(c)?;
    let n = c.positions.len();
    let joints = &c.skeleton.joints;
    let mut bin = Bin {
        data: Vec::new(),
        views: Vec::new(),
    };
    let mut accessors: Vec<Value> = Vec::new();
    let mut accessor =
        |view: usize, component: u32, count: usize, kind: &str, extra: Option<(Value, Value)>| {
            let mut a = json!({
                "bufferView": view,
                "componentType": component,
                "count": count,
                "type": kind,
            });
            if let Some((min, max)) = extra {
                a["min"] = min;
                a["max"] = max;
            }
            accessors.push(a);
            accessors.len() - 1
        };

    let mut attributes = serde_json::Map::new();
    let (mut min, mut max) = (Vec3::splat(f32::INFINITY), Vec3::splat(f32::NEG_INFINITY));
    for p in &c.positions {
        min = min.min(*p);
        max = max.max(*p);
    }
    let view = bin.push(
        &f32_bytes(c.positions.iter().flat_map(|p| p.to_array())),
        Some(ARRAY_BUFFER),
    );
    let pos = accessor(
        view,
        FLOAT,
        n,
        "VEC3",
        Some((json!(min.to_array()), json!(max.to_array()))),
    );
    attributes.insert("POSITION".into(), json!(pos));
    if options.normals {
        let normals = vertex_normals(&c.positions, &c.indices)?;
        let view = bin.push(
            &f32_bytes(normals.iter().flat_map(|p| p.to_array())),
            Some(ARRAY_BUFFER),
        );
        attributes.insert(
            "NORMAL".into(),
            json!(accessor(view, FLOAT, n, "VEC3", None)),
        );
    }
    let byte_joints = options.compact_skin && joints.len() <= 256;
    let short_weights = options.compact_skin;

    let w = &c.weights;
    let max_infl = (0..n)
        .map(|v| (w.offsets[v + 1] - w.offsets[v]) as usize)
        .max()
        .unwrap_or(1);
    let mut normalized = Vec::new();
    let quantized: Vec<Vec<u16>> = if short_weights {
        (0..n)
            .map(|v| quantize_weights(c.weights.influences(v).1))
            .collect()
    } else {
        Vec::new()
    };
    for set in 0..max_infl.div_ceil(4) {
        let mut jb = Vec::with_capacity(n * 8);
        let mut wb = Vec::with_capacity(n * 16);
        for v in 0..n {
            let (a, b) = (w.offsets[v] as usize, w.offsets[v + 1] as usize);
            for k in 0..4 {
                let i = a + set * 4 + k;
                let (jj, ww) = if i < b {
                    (w.joints[i], w.weights[i])
                } else {
                    (0, 0.0)
                };
                // A weight quantized to 0 must not name a joint (validator: "used with zero
                // weight").
                let q = quantized
                    .get(v)
                    .map_or(1, |q| if i < b { q[i - a] } else { 0 });
                let jj = if short_weights && i < b && q == 0 {
                    0
                } else {
                    jj
                };
                if byte_joints {
                    jb.push(jj as u8);
                } else {
                    jb.extend_from_slice(&jj.to_le_bytes());
                }
                if short_weights {
                    wb.extend_from_slice(&q.to_le_bytes());
                } else {
                    wb.extend_from_slice(&ww.to_le_bytes());
                }
            }
        }
        let joint_type = if byte_joints {
            UNSIGNED_BYTE
        } else {
            UNSIGNED_SHORT
        };
        let view = bin.push(&jb, Some(ARRAY_BUFFER));
        attributes.insert(
            format!("JOINTS_{set}"),
            json!(accessor(view, joint_type, n, "VEC4", None)),
        );
        let view = bin.push(&wb, Some(ARRAY_BUFFER));
        let weights = accessor(
            view,
            if short_weights { UNSIGNED_SHORT } else { FLOAT },
            n,
            "VEC4",
            None,
        );
        if short_weights {
            normalized.push(weights);
        }
        attributes.insert(format!("WEIGHTS_{set}"), json!(weights));
    }

    let (index_bytes, index_type) = if n <= u16::MAX as usize {
        let b: Vec<u8> = c
            .indices
            .iter()
            .flat_map(|&i| (i as u16).to_le_bytes())
            .collect();
        (b, UNSIGNED_SHORT)
    } else {
        (
            c.indices.iter().flat_map(|i| i.to_le_bytes()).collect(),
            UNSIGNED_INT,
        )
    };
    let view = bin.push(&index_bytes, Some(ELEMENT_ARRAY_BUFFER));
    let indices = accessor(view, index_type, c.indices.len(), "SCALAR", None);

    let ibm: Vec<f32> = joints
        .iter()
        .flat_map(|j| j.bind_world.inverse().to_cols_array())
        .collect();
    let view = bin.push(&f32_bytes(ibm), None);
    let ibm = accessor(view, FLOAT, joints.len(), "MAT4", None);
    for a in normalized {
        accessors[a]["normalized"] = json!(true);
    }

    // Nodes: joints 0..J, then the mesh node, then the anchors.
    let mesh_node = joints.len();
    let mut nodes: Vec<Value> = Vec::with_capacity(joints.len() + 1 + c.anchors.len());
    let mut children: Vec<Vec<usize>> = vec![Vec::new(); joints.len()];
    for (k, j) in joints.iter().enumerate() {
        let local = match j.parent {
            Some(p) => {
                children[p].push(k);
                joints[p].bind_world.inverse() * j.bind_world
            }
            None => j.bind_world,
        };
        let mut node = json!({ "name": j.name });
        trs(local, &mut node);
        nodes.push(node);
    }
    nodes.push(json!({ "name": c.id, "mesh": 0, "skin": 0 }));
    for (k, a) in c.anchors.iter().enumerate() {
        let local = joints[a.joint]
            .bind_world
            .inverse()
            .transform_point3(a.bind_position);
        let mut node = json!({ "name": a.name, "extras": { "dihgen_anchor": true } });
        trs(Mat4::from_translation(local), &mut node);
        nodes.push(node);
        children[a.joint].push(mesh_node + 1 + k);
    }
    for (k, ch) in children.iter().enumerate() {
        if !ch.is_empty() {
            nodes[k]["children"] = json!(ch);
        }
    }
    let mut roots: Vec<usize> = (0..joints.len())
        .filter(|&k| joints[k].parent.is_none())
        .collect();
    roots.push(mesh_node);

    let mut scene_extras = json!({ "dihgen_character": c.id });
    if !extras.is_null() {
        scene_extras["params"] = extras.clone();
    }
    let mut skin = json!({
        "name": format!("{}_skin", c.id),
        "inverseBindMatrices": ibm,
        "joints": (0..joints.len()).collect::<Vec<_>>(),
    });
    if roots.len() == 2 {
        skin["skeleton"] = json!(roots[0]);
    }
    while !bin.data.len().is_multiple_of(4) {
        bin.data.push(0);
    }
    let doc = json!({
        "asset": { "version": "2.0", "generator": "dihgen" },
        "scene": 0,
        "scenes": [{ "name": c.id, "nodes": roots, "extras": scene_extras }],
        "nodes": nodes,
        "meshes": [{
            "name": c.id,
            "primitives": [{ "attributes": attributes, "indices": indices, "mode": 4 }],
        }],
        "skins": [skin],
        "accessors": accessors,
        "bufferViews": bin.views,
        "buffers": [{ "byteLength": bin.data.len() }],
    });
    let mut json_bytes = serde_json::to_vec(&doc).context("cannot serialize glTF JSON")?;
    while !json_bytes.len().is_multiple_of(4) {
        json_bytes.push(b' ');
    }
    let total = 12 + 8 + json_bytes.len() + 8 + bin.data.len();
    let total = u32::try_from(total).map_err(|_| anyhow!("GLB of {total} bytes exceeds 4 GiB"))?;
    let mut out = Vec::with_capacity(total as usize);
    out.extend_from_slice(&GLB_MAGIC.to_le_bytes());
    out.extend_from_slice(&2u32.to_le_bytes());
    out.extend_from_slice(&total.to_le_bytes());
    out.extend_from_slice(&(json_bytes.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_JSON.to_le_bytes());
    out.extend_from_slice(&json_bytes);
    out.extend_from_slice(&(bin.data.len() as u32).to_le_bytes());
    out.extend_from_slice(&CHUNK_BIN.to_le_bytes());
    out.extend_from_slice(&bin.data);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use dihgen_synth::character::{Anchor, Joint, Skeleton, SkinWeights};

    /// Two joints, one triangle, one anchor; vertex 2 has two influences.
    fn tiny() -> Character {
        let joint = |name: &str, parent, t: Vec3| Joint {
            name: name.into(),
            parent,
            bind_world: Mat4::from_translation(t),
        };
        Character {
            id: "tiny".into(),
            skeleton: Skeleton {
                joints: vec![
                    joint("Root", None, Vec3::new(0.0, 1.0, 0.0)),
                    joint("Tip", Some(0), Vec3::new(0.0, 2.0, 0.0)),
                ],
            },
            positions: vec![Vec3::ZERO, Vec3::X, Vec3::Y],
            indices: vec![0, 1, 2],
            weights: SkinWeights {
                offsets: vec![0, 1, 2, 4],
                joints: vec![0, 1, 0, 1],
                weights: vec![1.0, 1.0, 0.25, 0.75],
            },
            anchors: vec![Anchor {
                name: "Top".into(),
                joint: 1,
                bind_position: Vec3::new(0.0, 2.5, 0.0),
            }],
        }
    }

    #[test]
    fn normals_are_area_weighted_unit_vectors() {
        // Two triangles sharing vertex 0: a big one in the XY plane, a small one in XZ.
        let p = [
            Vec3::ZERO,
            Vec3::new(2.0, 0.0, 0.0),
            Vec3::new(0.0, 2.0, 0.0),
            Vec3::new(0.0, 0.0, 1.0),
            Vec3::new(1.0, 0.0, 0.0),
        ];
        let n = vertex_normals(&p, &[0, 1, 2, 0, 3, 4]).unwrap();
        let expected = Vec3::new(0.0, 1.0, 4.0).normalize();
        assert!(n[0].abs_diff_eq(expected, 1e-6), "{}", n[0]);
        assert!(n[1].abs_diff_eq(Vec3::Z, 1e-6));
        let err = vertex_normals(&[Vec3::ZERO, Vec3::X, Vec3::X * 2.0], &[0, 1, 2]).unwrap_err();
        assert!(err.to_string().contains("vertex 0 has no normal"), "{err}");
    }

    #[test]
    fn glb_layout_is_valid_and_round_trips() {
        let c = tiny();
        let bytes = to_glb(&c, &json!({"k": 1})).unwrap();
        assert_eq!(&bytes[0..4], b"glTF");
        assert_eq!(
            u32::from_le_bytes(bytes[8..12].try_into().unwrap()) as usize,
            bytes.len()
        );
        assert_eq!(bytes.len() % 4, 0);
        assert_eq!(bytes, to_glb(&c, &json!({"k": 1})).unwrap());
        let (doc, buffers, _) = gltf::import_slice(&bytes).unwrap();
        let skin = doc.skins().next().unwrap();
        assert_eq!(skin.joints().count(), 2);
        let tip = doc.nodes().find(|n| n.name() == Some("Tip")).unwrap();
        assert_eq!(tip.transform().decomposed().0, [0.0, 1.0, 0.0]);
        let top = tip.children().next().unwrap();
        assert_eq!(top.name(), Some("Top"));
        assert_eq!(top.transform().decomposed().0, [0.0, 0.5, 0.0]);
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        let reader = prim.reader(|b| Some(&buffers[b.index()]));
        assert!(reader.read_joints(1).is_none(), "one set of 4 suffices");
        let j0: Vec<[u16; 4]> = reader.read_joints(0).unwrap().into_u16().collect();
        assert_eq!(j0[2], [0, 1, 0, 0]);
        let w0: Vec<[f32; 4]> = reader.read_weights(0).unwrap().into_f32().collect();
        assert_eq!(w0[2], [0.25, 0.75, 0.0, 0.0]);
        let ibm: Vec<[[f32; 4]; 4]> = skin
            .reader(|b| Some(&buffers[b.index()]))
            .read_inverse_bind_matrices()
            .unwrap()
            .collect();
        assert_eq!(ibm[1][3], [0.0, -2.0, 0.0, 1.0]);
    }

    #[test]
    fn quantized_weights_sum_exactly_to_one() {
        assert_eq!(quantize_weights(&[1.0]), vec![65535]);
        let q = quantize_weights(&[1.0 / 3.0, 1.0 / 3.0, 1.0 / 3.0]);
        assert_eq!(q.iter().map(|&x| x as u32).sum::<u32>(), 65535);
        assert!(q.iter().all(|&x| (21844..=21846).contains(&x)), "{q:?}");
        let w = [0.61, 0.2, 0.1, 0.05, 0.03, 0.01];
        let q = quantize_weights(&w);
        assert_eq!(q.iter().map(|&x| x as u32).sum::<u32>(), 65535);
        for (a, b) in w.iter().zip(&q) {
            assert!((*a as f64 - *b as f64 / 65535.0).abs() <= 1.0 / 65535.0);
        }
    }

    #[test]
    fn compact_layout_round_trips_through_the_loader() {
        let c = tiny();
        let full = to_glb(&c, &Value::Null).unwrap();
        let small = to_glb_with(&c, &Value::Null, &GlbOptions::compact()).unwrap();
        assert!(small.len() < full.len());
        let (doc, _, _) = gltf::import_slice(&small).unwrap();
        let prim = doc.meshes().next().unwrap().primitives().next().unwrap();
        assert!(prim.get(&gltf::Semantic::Normals).is_none());
        let w = prim.get(&gltf::Semantic::Weights(0)).unwrap();
        assert!(w.normalized());
        assert_eq!(w.data_type(), gltf::accessor::DataType::U16);
        let j = prim.get(&gltf::Semantic::Joints(0)).unwrap();
        assert_eq!(j.data_type(), gltf::accessor::DataType::U8);
        let back = Character::from_glb(&small, "tiny").unwrap();
        assert_eq!(back.positions, c.positions);
        assert_eq!(back.indices, c.indices);
        assert_eq!(back.weights.offsets, c.weights.offsets);
        assert_eq!(back.weights.joints, c.weights.joints);
        for (a, b) in back.weights.weights.iter().zip(&c.weights.weights) {
            assert!((a - b).abs() < 2e-5, "{a} vs {b}");
        }
    }

    #[test]
    fn inconsistent_characters_are_rejected() {
        let mut c = tiny();
        c.weights.weights[3] = 0.5;
        let err = to_glb(&c, &Value::Null).unwrap_err();
        assert!(err.to_string().contains("vertex 2: weights sum"), "{err}");
        let mut c = tiny();
        c.indices[1] = 7;
        assert!(to_glb(&c, &Value::Null)
            .unwrap_err()
            .to_string()
            .contains("out of range"));
    }
}
