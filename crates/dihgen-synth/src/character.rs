//! A rigged character: skeleton, skinned triangle mesh and keypoint anchors.
//!
//! Characters are stored as glTF 2.0 (`.glb` or `.gltf` with external buffers). All coordinates
//! are in the dihgen world convention: Y up, meters, the floor is y = 0.

use std::path::Path;

use anyhow::{Context, Result};
use glam::{Mat4, Vec3};

/// One joint of a skeleton, in the bind (rest) pose.
#[derive(Debug, Clone, PartialEq)]
pub struct Joint {
    /// Node name, e.g. `LeftUpLeg`.
    pub name: String,
    /// Index of the parent joint; parents always come before their children.
    pub parent: Option<usize>,
    /// Joint-to-world transform in the bind pose (the inverse of the inverse bind matrix).
    pub bind_world: Mat4,
}

/// A joint hierarchy in topological order (parents before children).
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Skeleton {
    pub joints: Vec<Joint>,
}

/// Skin influences of every vertex, stored compactly (CSR): vertex `v` is influenced by
/// `joints[offsets[v]..offsets[v + 1]]` with the matching `weights`, which sum to 1.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct SkinWeights {
    pub offsets: Vec<u32>,
    pub joints: Vec<u16>,
    pub weights: Vec<f32>,
}

/// A named point rigidly attached to a joint (an eye centre, the top of the head).
#[derive(Debug, Clone, PartialEq)]
pub struct Anchor {
    pub name: String,
    /// Index into `Skeleton::joints`.
    pub joint: usize,
    /// Bind-pose world position of the point.
    pub bind_position: Vec3,
}

/// A skinned character ready to be posed and rendered.
#[derive(Debug, Clone, PartialEq)]
pub struct Character {
    /// Identifier, by default the file stem (`f_avg_01`).
    pub id: String,
    pub skeleton: Skeleton,
    /// Bind-pose vertex positions in world coordinates (all primitives merged).
    pub positions: Vec<Vec3>,
    /// Triangle list indexing `positions`.
    pub indices: Vec<u32>,
    pub weights: SkinWeights,
    /// Keypoint anchors that are not joints (eyes, head top).
    pub anchors: Vec<Anchor>,
}

/// A posed skeleton: the joint-to-world transform of every joint of a `Skeleton`, index for
/// index. The skinning matrix of joint `j` is `joint_world[j] * bind_world[j].inverse()`.
#[derive(Debug, Clone, PartialEq)]
pub struct Pose {
    pub joint_world: Vec<Mat4>,
}

impl Skeleton {
    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }
}

impl SkinWeights {
    /// Number of vertices described.
    pub fn len(&self) -> usize {
        self.offsets.len().saturating_sub(1)
    }

    /// True when no vertex is described.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Joint indices and weights of the influences on vertex `v`.
    pub fn influences(&self, v: usize) -> (&[u16], &[f32]) {
        let range = self.offsets[v] as usize..self.offsets[v + 1] as usize;
        (&self.joints[range.clone()], &self.weights[range])
    }
}

impl Character {
    /// Loads a rigged character from a glTF 2.0 file (`.glb`, or `.gltf` with embedded or
    /// external buffers).
    ///
    /// The skin used by the mesh node(s) defines the skeleton: joints are ordered parents
    /// first, a joint's parent is its nearest ancestor node that is also a joint, and
    /// `bind_world` is the inverse of the joint's inverse bind matrix. Vertex positions are
    /// taken as stored: glTF ignores the transform of a skinned mesh node, and with
    /// `bind_world = inverse(inverseBindMatrix)` the stored positions are exactly the bind-pose
    /// world positions. Every triangle primitive (lists, strips and fans) of every skinned
    /// mesh node is merged. Non-joint nodes without a mesh that are children of a joint become
    /// anchors. All `JOINTS_n`/`WEIGHTS_n` sets are read; a vertex's weights must sum to 1
    /// (within 0.02); zero weights are dropped and the rest normalized to sum exactly 1. The whole file is validated first (non-finite values,
    /// out-of-range indices, inconsistent attribute lengths, ...) and every problem found is
    /// reported, with the file, the accessor, mesh or node, and what is wrong.
    pub fn load(path: &Path) -> Result<Character> {
        let bytes =
            std::fs::read(path).with_context(|| format!("cannot read {}", path.display()))?;
        Self::from_file_bytes(&bytes, path)
    }

    /// As [`Character::load`], for the already read bytes of the file at `path` (its folder
    /// holds any external buffers).
    pub(crate) fn from_file_bytes(bytes: &[u8], path: &Path) -> Result<Character> {
        let id = path
            .file_stem()
            .map(|s| s.to_string_lossy().into_owned())
            .unwrap_or_default();
        let base = path.parent().unwrap_or_else(|| Path::new("."));
        gltf_load::load(bytes, &path.display().to_string(), base, id)
    }

    /// Reads a character from the bytes of a self-contained `.glb` (e.g. one embedded in the
    /// binary); `id` names it in errors and in the labels.
    pub fn from_glb(bytes: &[u8], id: &str) -> Result<Character> {
        gltf_load::load(bytes, &format!("{id}.glb"), Path::new("."), id.to_string())
    }

    /// Index of the joint called `name`.
    pub fn joint_index(&self, name: &str) -> Option<usize> {
        self.skeleton.joint_index(name)
    }

    /// The anchor called `name` (e.g. `HeadTop`, `LeftEye`).
    pub fn anchor(&self, name: &str) -> Option<&Anchor> {
        self.anchors.iter().find(|a| a.name == name)
    }
}

impl Pose {
    /// The rest pose of `skeleton`: every joint at its bind transform.
    pub fn bind(skeleton: &Skeleton) -> Pose {
        Pose {
            joint_world: skeleton.joints.iter().map(|j| j.bind_world).collect(),
        }
    }
}

/// glTF 2.0 reading and validation.
mod gltf_load {
    use super::{Anchor, Character, Joint, Skeleton, SkinWeights};
    use anyhow::{anyhow, bail, Context, Result};
    use glam::{Mat4, Vec3};
    use gltf::accessor::{DataType, Dimensions};
    use gltf::mesh::Mode;
    use gltf::{Accessor, Document, Semantic};
    use std::path::Path;

    /// Largest magnitude of a vertex coordinate, meters.
    const MAX_COORDINATE_M: f32 = 1e4;

    /// Problems found while validating a file; all are reported together.
    #[derive(Default)]
    struct Problems(Vec<String>);

    impl Problems {
        fn check<T>(&mut self, result: Result<T>) -> Option<T> {
            result.map_err(|e| self.0.push(format!("{e:#}"))).ok()
        }

        fn report(&self, file: &str) -> Result<()> {
            match self.0.as_slice() {
                [] => Ok(()),
                [one] => bail!("{file}: {one}"),
                many => bail!(
                    "{file}: {} problems:\n  - {}",
                    many.len(),
                    many.join("\n  - ")
                ),
            }
        }
    }

    /// One decoded, validated primitive.
    struct Primitive {
        mode: Mode,
        positions: Vec<Vec3>,
        indices: Option<Vec<u32>>,
        /// Every `JOINTS_n`/`WEIGHTS_n` set, in increasing `n`.
        sets: Vec<WeightSet>,
    }

    struct WeightSet {
        n: u32,
        joints: Vec<[u32; 4]>,
        weights: Vec<[f32; 4]>,
    }

    pub(super) fn load(bytes: &[u8], file: &str, base: &Path, id: String) -> Result<Character> {
        let file = file.to_string();
        let gltf = gltf::Gltf::from_slice_without_validation(bytes)
            .map_err(|e| anyhow!("{file}: not a valid glTF 2.0 file: {e}"))?;
        validate_json(&gltf.document, &file)?;
        let buffers = load_buffers(&gltf.document, base, gltf.blob.clone(), &file)?;
        let doc = &gltf.document;

        // Data first, so that a broken file is reported for its defects, not its lack of a skin.
        let mut problems = Problems::default();
        let parents = node_parents(doc, &mut problems);
        let ibms: Vec<Option<Vec<Mat4>>> = doc
            .skins()
            .map(|skin| problems.check(read_skin(&skin, &buffers)))
            .collect();
        let meshes: Vec<Vec<Option<Primitive>>> = doc
            .meshes()
            .map(|mesh| {
                mesh.primitives()
                    .map(|p| {
                        let what = format!("{} primitive {}", mesh_name(&mesh), p.index());
                        problems.check(decode_primitive(&p, &buffers).context(what))
                    })
                    .collect()
            })
            .collect();

        let mut skins: Vec<usize> = doc
            .nodes()
            .filter(|n| n.mesh().is_some())
            .filter_map(|n| n.skin().map(|s| s.index()))
            .collect();
        skins.sort_unstable();
        skins.dedup();
        let skin_problem = match skins.as_slice() {
            [] => Some("has no skin on any mesh node: dihgen needs a rigged character".into()),
            [_] => None,
            many => Some(format!(
                "has mesh nodes with {} different skins {many:?}: dihgen needs one skeleton",
                many.len()
            )),
        };
        if let Some(problem) = skin_problem {
            if problems.0.is_empty() {
                bail!("{file} {problem}");
            }
            problems.0.push(problem);
        }
        problems.report(&file)?;
        let skin = doc
            .skins()
            .nth(skins[0])
            .expect("skin index from the document");
        let Some(Some(ibms)) = ibms.get(skin.index()).cloned() else {
            unreachable!("skin problems were reported above")
        };

        let (skeleton, skin_to_joint) = build_skeleton(doc, &skin, &ibms, &parents, &file)?;
        let anchors = build_anchors(doc, &skin, &skeleton, &skin_to_joint, &parents, &file)?;

        let mut positions = Vec::new();
        let mut indices = Vec::new();
        let mut weights = SkinWeights {
            offsets: vec![0],
            ..SkinWeights::default()
        };
        for node in doc.nodes().filter(|n| n.skin().is_some()) {
            let Some(mesh) = node.mesh() else { continue };
            for (p, decoded) in mesh.primitives().zip(&meshes[mesh.index()]) {
                let prim = decoded
                    .as_ref()
                    .expect("primitive problems were reported above");
                let what = format!("{file}: {} primitive {}", mesh_name(&mesh), p.index());
                let local: Vec<u32> = match &prim.indices {
                    Some(idx) => idx.clone(),
                    None => (0..prim.positions.len() as u32).collect(),
                };
                let tris = triangulate(prim.mode, &local).with_context(|| what.clone())?;
                if positions.len() + prim.positions.len() > u32::MAX as usize {
                    bail!("{what}: more than 2^32 vertices in total");
                }
                let base = positions.len() as u32;
                indices.extend(tris.iter().map(|i| i + base));
                add_weights(prim, &skin_to_joint, &mut weights).with_context(|| what.clone())?;
                positions.extend_from_slice(&prim.positions);
            }
        }

        Ok(Character {
            id,
            skeleton,
            positions,
            indices,
            weights,
            anchors,
        })
    }

    /// The glTF crate's structural checks (references in range, required fields), which make
    /// the document safe to walk. Missing accessor `min`/`max` is tolerated: it is common,
    /// dihgen does not use them, and it would hide real defects of the data.
    fn validate_json(doc: &Document, file: &str) -> Result<()> {
        use gltf::json::validation::{Error, Validate};
        let root = doc.as_json();
        let mut errors = Vec::new();
        // gltf-json's own check of a POSITION accessor indexes the accessors unchecked (and
        // panics on a missing one), so the attribute references are checked first.
        for (m, mesh) in root.meshes.iter().enumerate() {
            for (p, prim) in mesh.primitives.iter().enumerate() {
                for (semantic, accessor) in &prim.attributes {
                    if accessor.value() >= root.accessors.len() {
                        errors.push(format!(
                            "meshes[{m}].primitives[{p}].attributes: {semantic:?} refers to \
                             accessor {}, but there are {} accessors",
                            accessor.value(),
                            root.accessors.len()
                        ));
                    }
                }
            }
        }
        if !errors.is_empty() {
            bail!("{file}: not a valid glTF 2.0 file: {}", errors.join("; "));
        }
        root.validate(root, gltf::json::Path::new, &mut |path, error| {
            let path = path().0;
            let bounds = path.ends_with(".min") || path.ends_with(".max");
            if !(error == Error::Missing && bounds) {
                errors.push(format!("{path}: {error}"));
            }
        });
        if errors.is_empty() {
            return Ok(());
        }
        bail!("{file}: not a valid glTF 2.0 file: {}", errors.join("; "))
    }

    /// Reads every buffer, naming the file of an external buffer that cannot be read.
    fn load_buffers(
        doc: &Document,
        base: &Path,
        mut blob: Option<Vec<u8>>,
        file: &str,
    ) -> Result<Vec<Vec<u8>>> {
        doc.buffers()
            .map(|buffer| {
                let what = format!("{file}: buffer {}", buffer.index());
                let data = match buffer.source() {
                    gltf::buffer::Source::Bin => blob
                        .take()
                        .ok_or_else(|| anyhow!("{what}: the .glb file has no binary chunk"))?,
                    gltf::buffer::Source::Uri(uri) if uri.starts_with("data:") => {
                        gltf::buffer::Data::from_source(buffer.source(), None)
                            .map_err(|e| anyhow!("{what}: bad data URI: {e}"))?
                            .0
                    }
                    gltf::buffer::Source::Uri(uri) => {
                        let relative = uri.strip_prefix("file://").unwrap_or(uri);
                        let target = base.join(percent_decode(relative));
                        std::fs::read(&target).with_context(|| {
                            format!("{what}: cannot read its file {}", target.display())
                        })?
                    }
                };
                if data.len() < buffer.length() {
                    bail!(
                        "{what}: declares {} bytes but has only {}",
                        buffer.length(),
                        data.len()
                    );
                }
                Ok(data)
            })
            .collect()
    }

    /// Decodes `%XX` escapes of a relative URI.
    fn percent_decode(uri: &str) -> String {
        let bytes = uri.as_bytes();
        let mut out = Vec::with_capacity(bytes.len());
        let mut i = 0;
        while i < bytes.len() {
            let hex = bytes
                .get(i + 1..i + 3)
                .and_then(|h| u8::from_str_radix(std::str::from_utf8(h).ok()?, 16).ok());
            match (bytes[i], hex) {
                (b'%', Some(byte)) => {
                    out.push(byte);
                    i += 3;
                }
                (b, _) => {
                    out.push(b);
                    i += 1;
                }
            }
        }
        String::from_utf8_lossy(&out).into_owned()
    }

    fn node_name(node: &gltf::Node) -> String {
        node.name()
            .map(str::to_owned)
            .unwrap_or_else(|| format!("node_{}", node.index()))
    }

    fn mesh_name(mesh: &gltf::Mesh) -> String {
        match mesh.name() {
            Some(name) => format!("mesh {} '{name}'", mesh.index()),
            None => format!("mesh {}", mesh.index()),
        }
    }

    fn accessor_name(acc: &Accessor) -> String {
        match acc.name() {
            Some(name) => format!("accessor {} '{name}'", acc.index()),
            None => format!("accessor {} (unnamed)", acc.index()),
        }
    }

    /// Parent of every node; also checks transforms, single parents and the absence of cycles.
    fn node_parents(doc: &Document, problems: &mut Problems) -> Vec<Option<usize>> {
        let mut parents: Vec<Option<usize>> = vec![None; doc.nodes().len()];
        for node in doc.nodes() {
            let transform = node.transform();
            if transform
                .clone()
                .matrix()
                .iter()
                .flatten()
                .any(|v| !v.is_finite())
            {
                problems.0.push(format!(
                    "node {} '{}': its transform has a non-finite value: {transform:?}",
                    node.index(),
                    node_name(&node)
                ));
            }
            for child in node.children() {
                match parents[child.index()] {
                    Some(other) => problems.0.push(format!(
                        "node {} is a child of both node {other} and node {}",
                        child.index(),
                        node.index()
                    )),
                    None => parents[child.index()] = Some(node.index()),
                }
            }
        }
        for start in 0..parents.len() {
            let mut node = start;
            for _ in 0..=parents.len() {
                match parents[node] {
                    Some(p) if p == start => {
                        problems
                            .0
                            .push(format!("node {start} is its own ancestor (cycle)"));
                        parents[start] = None;
                        break;
                    }
                    Some(p) => node = p,
                    None => break,
                }
            }
        }
        parents
    }

    /// The inverse bind matrices of `skin` (identity when absent), checked.
    fn read_skin(skin: &gltf::Skin, buffers: &[Vec<u8>]) -> Result<Vec<Mat4>> {
        let what = format!("skin {}", skin.index());
        let joints: Vec<usize> = skin.joints().map(|n| n.index()).collect();
        if joints.is_empty() {
            bail!("{what}: has no joints");
        }
        if joints.len() > usize::from(u16::MAX) + 1 {
            bail!(
                "{what}: has {} joints, at most 65536 are supported",
                joints.len()
            );
        }
        let mut sorted = joints.clone();
        sorted.sort_unstable();
        if let Some(w) = sorted.windows(2).find(|w| w[0] == w[1]) {
            bail!("{what}: lists node {} twice as a joint", w[0]);
        }
        let Some(acc) = skin.inverse_bind_matrices() else {
            return Ok(vec![Mat4::IDENTITY; joints.len()]);
        };
        let what = format!("{what}: inverseBindMatrices {}", accessor_name(&acc));
        expect_type(&acc, Dimensions::Mat4, &[DataType::F32], false).context(what.clone())?;
        if acc.count() < joints.len() {
            bail!(
                "{what}: has {} matrices for {} joints",
                acc.count(),
                joints.len()
            );
        }
        let values = read_accessor(&acc, buffers).context(what.clone())?;
        let mats: Vec<Mat4> = values
            .chunks_exact(16)
            .map(|c| Mat4::from_cols_array(&std::array::from_fn(|i| c[i] as f32)))
            .collect();
        for (j, m) in mats.iter().enumerate().take(joints.len()) {
            if !m.is_finite() {
                bail!("{what}: matrix {j} has a non-finite value: {m:?}");
            }
            if m.determinant().abs() < 1e-12 {
                bail!("{what}: matrix {j} is not invertible: {m:?}");
            }
        }
        Ok(mats)
    }

    /// Reads and checks every attribute the character needs from one primitive.
    fn decode_primitive(p: &gltf::Primitive, buffers: &[Vec<u8>]) -> Result<Primitive> {
        let pos_acc = p
            .get(&Semantic::Positions)
            .ok_or_else(|| anyhow!("has no POSITION attribute"))?;
        let count = pos_acc.count();
        for (semantic, acc) in p.attributes() {
            if acc.count() != count {
                bail!(
                    "attribute {} ({}) has {} elements but POSITION has {count}",
                    semantic.to_string(),
                    accessor_name(&acc),
                    acc.count()
                );
            }
        }
        let what = format!("POSITION {}", accessor_name(&pos_acc));
        expect_type(&pos_acc, Dimensions::Vec3, &[DataType::F32], false).context(what.clone())?;
        let values = read_accessor(&pos_acc, buffers).context(what.clone())?;
        let positions: Vec<Vec3> = values
            .chunks_exact(3)
            .map(|c| Vec3::new(c[0] as f32, c[1] as f32, c[2] as f32))
            .collect();
        if let Some((v, bad)) = positions.iter().enumerate().find(|(_, v)| !v.is_finite()) {
            let n = positions.iter().filter(|v| !v.is_finite()).count();
            bail!(
                "{what}: {n} of {count} positions are not finite, the first is vertex {v}: {bad}"
            );
        }
        // glTF positions are meters: no character is kilometres across (a vertex at 3e38 would
        // draw spikes through depth and mask).
        if let Some((v, bad)) = positions
            .iter()
            .enumerate()
            .find(|(_, v)| v.abs().max_element() > MAX_COORDINATE_M)
        {
            bail!(
                "{what}: vertex {v} at {bad} lies farther than {MAX_COORDINATE_M:e} m from the \
                 origin on an axis (glTF positions are meters)"
            );
        }

        let indices = match p.indices() {
            None => None,
            Some(acc) => {
                let what = format!("indices {}", accessor_name(&acc));
                let types = [DataType::U8, DataType::U16, DataType::U32];
                expect_type(&acc, Dimensions::Scalar, &types, false).context(what.clone())?;
                let values = read_accessor(&acc, buffers).context(what.clone())?;
                if let Some((k, i)) = values.iter().enumerate().find(|(_, &i)| i >= count as f64) {
                    bail!("{what}: index {k} is {i} but there are only {count} vertices");
                }
                Some(values.iter().map(|&i| i as u32).collect())
            }
        };
        let elements = indices.as_ref().map_or(count, Vec::len);
        if p.mode() == Mode::Triangles && elements % 3 != 0 {
            let source = if indices.is_some() {
                "indices"
            } else {
                "vertices without indices"
            };
            bail!("mode Triangles needs a multiple of 3 {source}, found {elements}");
        }

        let mut sets = Vec::new();
        for (semantic, joints_acc) in p.attributes() {
            let Semantic::Joints(n) = semantic else {
                continue;
            };
            let weights_acc = p
                .get(&Semantic::Weights(n))
                .ok_or_else(|| anyhow!("has JOINTS_{n} but no WEIGHTS_{n}"))?;
            let what = format!("JOINTS_{n} {}", accessor_name(&joints_acc));
            let types = [DataType::U8, DataType::U16];
            expect_type(&joints_acc, Dimensions::Vec4, &types, false).context(what.clone())?;
            let joints = read_accessor(&joints_acc, buffers).context(what)?;
            let what = format!("WEIGHTS_{n} {}", accessor_name(&weights_acc));
            let types = [DataType::F32, DataType::U8, DataType::U16];
            expect_type(&weights_acc, Dimensions::Vec4, &types, true).context(what.clone())?;
            let weights = read_accessor(&weights_acc, buffers).context(what.clone())?;
            if let Some((k, w)) = weights
                .iter()
                .enumerate()
                .find(|(_, w)| !w.is_finite() || **w < 0.0)
            {
                bail!(
                    "{what}: vertex {} has weight {w} (weights must be finite and >= 0)",
                    k / 4
                );
            }
            let joints = joints
                .chunks_exact(4)
                .map(|c| std::array::from_fn(|i| c[i] as u32))
                .collect();
            let weights = weights
                .chunks_exact(4)
                .map(|c| std::array::from_fn(|i| c[i] as f32))
                .collect();
            sets.push(WeightSet { n, joints, weights });
        }
        for (semantic, _) in p.attributes() {
            if let Semantic::Weights(n) = semantic {
                if p.get(&Semantic::Joints(n)).is_none() {
                    bail!("has WEIGHTS_{n} but no JOINTS_{n}");
                }
            }
        }
        sets.sort_by_key(|s| s.n);
        Ok(Primitive {
            mode: p.mode(),
            positions,
            indices,
            sets,
        })
    }

    /// Checks an accessor's element type, component types and normalization.
    fn expect_type(
        acc: &Accessor,
        dims: Dimensions,
        types: &[DataType],
        allow_normalized_ints: bool,
    ) -> Result<()> {
        let want_normalized = allow_normalized_ints && acc.data_type() != DataType::F32;
        if acc.dimensions() != dims
            || !types.contains(&acc.data_type())
            || acc.normalized() != want_normalized
        {
            bail!(
                "has type {:?} of {:?}{}, expected {dims:?} of {types:?}{}",
                acc.dimensions(),
                acc.data_type(),
                if acc.normalized() {
                    " (normalized)"
                } else {
                    ""
                },
                if allow_normalized_ints {
                    " (integers normalized)"
                } else {
                    ""
                }
            );
        }
        Ok(())
    }

    /// Decodes all `count * components` values of an accessor (sparse ones included),
    /// mapping normalized integers to [0, 1] or [-1, 1].
    fn read_accessor(acc: &Accessor, buffers: &[Vec<u8>]) -> Result<Vec<f64>> {
        let ty = acc.data_type();
        let comps = acc.dimensions().multiplicity();
        let size = ty.size() * comps;
        if matches!(acc.dimensions(), Dimensions::Mat2 | Dimensions::Mat3) && ty.size() < 4 {
            bail!("matrices of 1- or 2-byte components are not supported");
        }
        let count = acc.count();
        let decode = |bytes: &[u8], dst: &mut [f64]| {
            for (c, d) in dst.iter_mut().enumerate() {
                *d = component(&bytes[c * ty.size()..], ty, acc.normalized());
            }
        };
        // Everything is checked before allocating: a corrupt count must not exhaust memory.
        let base = match acc.view() {
            Some(view) => {
                let data = view_bytes(&view, buffers)?;
                let stride = view.stride().unwrap_or(size);
                if stride < size {
                    bail!(
                        "buffer view {} has stride {stride} < element size {size}",
                        view.index()
                    );
                }
                let end = acc.offset() as u128
                    + stride as u128 * count.saturating_sub(1) as u128
                    + size as u128;
                if count > 0 && end > data.len() as u128 {
                    bail!(
                        "{count} elements of {size} bytes (stride {stride}) from offset {} need {end} bytes, but buffer view {} has {}",
                        acc.offset(),
                        view.index(),
                        data.len()
                    );
                }
                Some((data, stride))
            }
            None if count as u128 * size as u128 > 1 << 30 => {
                bail!("{count} elements without a buffer view is implausibly large")
            }
            None => None,
        };
        let mut out = vec![0.0; count * comps];
        if let Some((data, stride)) = base {
            for (e, dst) in out.chunks_exact_mut(comps).enumerate() {
                decode(&data[acc.offset() + e * stride..], dst);
            }
        }
        if let Some(sparse) = acc.sparse() {
            let n = sparse.count();
            let idx = sparse.indices();
            let idx_size = idx.index_type().size();
            let idx_data = view_bytes(&idx.view(), buffers)?;
            let val_data = view_bytes(&sparse.values().view(), buffers)?;
            let (idx_off, val_off) = (idx.offset(), sparse.values().offset());
            let past = |off: usize, len: usize, data: &[u8]| {
                off as u128 + n as u128 * len as u128 > data.len() as u128
            };
            if past(idx_off, idx_size, idx_data) || past(val_off, size, val_data) {
                bail!("sparse indices or values run past their buffer views");
            }
            for k in 0..n {
                let b = &idx_data[idx_off + k * idx_size..];
                let target = match idx_size {
                    1 => b[0] as usize,
                    2 => u16::from_le_bytes([b[0], b[1]]) as usize,
                    _ => u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as usize,
                };
                if target >= count {
                    bail!("sparse index {k} is {target}, but the accessor has {count} elements");
                }
                decode(
                    &val_data[val_off + k * size..],
                    &mut out[target * comps..(target + 1) * comps],
                );
            }
        }
        Ok(out)
    }

    fn view_bytes<'b>(view: &gltf::buffer::View, buffers: &'b [Vec<u8>]) -> Result<&'b [u8]> {
        let buffer = &buffers[view.buffer().index()];
        let end = view.offset().checked_add(view.length());
        end.and_then(|end| buffer.get(view.offset()..end))
            .ok_or_else(|| {
                anyhow!(
                    "buffer view {} ({} bytes from byte {}) runs past the end of buffer {} ({} bytes)",
                    view.index(),
                    view.length(),
                    view.offset(),
                    view.buffer().index(),
                    buffer.len()
                )
            })
    }

    fn component(b: &[u8], ty: DataType, normalized: bool) -> f64 {
        let (value, max) = match ty {
            DataType::I8 => (b[0] as i8 as f64, 127.0),
            DataType::U8 => (b[0] as f64, 255.0),
            DataType::I16 => (i16::from_le_bytes([b[0], b[1]]) as f64, 32767.0),
            DataType::U16 => (u16::from_le_bytes([b[0], b[1]]) as f64, 65535.0),
            DataType::U32 => (u32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64, 1.0),
            DataType::F32 => (f32::from_le_bytes([b[0], b[1], b[2], b[3]]) as f64, 1.0),
        };
        if normalized {
            (value / max).max(-1.0)
        } else {
            value
        }
    }

    /// Triangle list for a primitive's element indices.
    fn triangulate(mode: Mode, idx: &[u32]) -> Result<Vec<u32>> {
        let n = idx.len();
        Ok(match mode {
            Mode::Triangles => idx.to_vec(),
            Mode::TriangleStrip => (0..n.saturating_sub(2))
                .flat_map(|i| {
                    let (b, c) = if i % 2 == 0 {
                        (i + 1, i + 2)
                    } else {
                        (i + 2, i + 1)
                    };
                    [idx[i], idx[b], idx[c]]
                })
                .collect(),
            Mode::TriangleFan => (1..n.saturating_sub(1))
                .flat_map(|i| [idx[i], idx[i + 1], idx[0]])
                .collect(),
            other => bail!("mode {other:?} is not supported: dihgen needs triangles"),
        })
    }

    /// Joints ordered parents first, and the map from skin joint index to skeleton index.
    fn build_skeleton(
        doc: &Document,
        skin: &gltf::Skin,
        ibms: &[Mat4],
        parents: &[Option<usize>],
        file: &str,
    ) -> Result<(Skeleton, Vec<usize>)> {
        let nodes: Vec<usize> = skin.joints().map(|n| n.index()).collect();
        let mut skin_index = vec![None; parents.len()];
        for (j, &n) in nodes.iter().enumerate() {
            skin_index[n] = Some(j);
        }
        let joint_parent = |j: usize| -> Option<usize> {
            let mut node = parents[nodes[j]];
            while let Some(n) = node {
                if skin_index[n].is_some() {
                    return skin_index[n];
                }
                node = parents[n];
            }
            None
        };
        // Emit each joint after its ancestors; keeps the skin's order when already topological.
        let mut order = Vec::with_capacity(nodes.len());
        let mut placed = vec![false; nodes.len()];
        for start in 0..nodes.len() {
            let mut chain = vec![];
            let mut j = Some(start);
            while let Some(k) = j.filter(|&k| !placed[k]) {
                chain.push(k);
                j = joint_parent(k);
            }
            for &k in chain.iter().rev() {
                placed[k] = true;
                order.push(k);
            }
        }
        let mut skin_to_joint = vec![0; nodes.len()];
        for (new, &old) in order.iter().enumerate() {
            skin_to_joint[old] = new;
        }
        let all: Vec<gltf::Node> = doc.nodes().collect();
        let joints: Vec<Joint> = order
            .iter()
            .map(|&j| Joint {
                name: node_name(&all[nodes[j]]),
                parent: joint_parent(j).map(|p| skin_to_joint[p]),
                bind_world: ibms[j].inverse(),
            })
            .collect();
        check_unique(joints.iter().map(|j| j.name.as_str()), "joints", file)?;
        Ok((Skeleton { joints }, skin_to_joint))
    }

    /// Non-joint, mesh-less children of joints, as anchors in node order.
    fn build_anchors(
        doc: &Document,
        skin: &gltf::Skin,
        skeleton: &Skeleton,
        skin_to_joint: &[usize],
        parents: &[Option<usize>],
        file: &str,
    ) -> Result<Vec<Anchor>> {
        let mut joint_of_node = vec![None; parents.len()];
        for (j, node) in skin.joints().enumerate() {
            joint_of_node[node.index()] = Some(skin_to_joint[j]);
        }
        let anchors: Vec<Anchor> = doc
            .nodes()
            .filter(|n| joint_of_node[n.index()].is_none() && n.mesh().is_none())
            .filter_map(|n| {
                let joint = joint_of_node[parents[n.index()]?]?;
                let local = Mat4::from_cols_array_2d(&n.transform().matrix());
                Some(Anchor {
                    name: node_name(&n),
                    joint,
                    bind_position: (skeleton.joints[joint].bind_world * local)
                        .transform_point3(Vec3::ZERO),
                })
            })
            .collect();
        check_unique(anchors.iter().map(|a| a.name.as_str()), "anchors", file)?;
        Ok(anchors)
    }

    fn check_unique<'n>(
        names: impl Iterator<Item = &'n str>,
        what: &str,
        file: &str,
    ) -> Result<()> {
        let mut names: Vec<&str> = names.collect();
        names.sort_unstable();
        match names.windows(2).find(|w| w[0] == w[1]) {
            Some(w) => bail!("{file}: two {what} are named '{}'", w[0]),
            None => Ok(()),
        }
    }

    /// Appends the normalized influences of a primitive's vertices (skeleton joint indices).
    fn add_weights(prim: &Primitive, skin_to_joint: &[usize], out: &mut SkinWeights) -> Result<()> {
        if prim.sets.is_empty() {
            bail!("has no JOINTS_0/WEIGHTS_0: every vertex must be skinned");
        }
        let mut influences: Vec<(u16, f32)> = Vec::new();
        for v in 0..prim.positions.len() {
            influences.clear();
            for set in &prim.sets {
                for (&j, &w) in set.joints[v].iter().zip(&set.weights[v]) {
                    let Some(&joint) = skin_to_joint.get(j as usize) else {
                        bail!(
                            "vertex {v}: JOINTS_{} has joint {j}, but the skin has {} joints",
                            set.n,
                            skin_to_joint.len()
                        );
                    };
                    if w > 0.0 {
                        influences.push((joint as u16, w));
                    }
                }
            }
            influences.sort_by_key(|i| i.0);
            influences.dedup_by(|later, first| {
                let same = later.0 == first.0;
                if same {
                    first.1 += later.1;
                }
                same
            });
            let total: f32 = influences.iter().map(|i| i.1).sum();
            if influences.is_empty() {
                bail!("vertex {v} has no non-zero weight");
            }
            // glTF skin weights sum to 1; 0.02 allows the rounding of 8-bit normalized weights.
            if (total - 1.0).abs() > 0.02 {
                let sets: Vec<String> = prim
                    .sets
                    .iter()
                    .map(|s| format!("WEIGHTS_{}", s.n))
                    .collect();
                bail!(
                    "vertex {v}: its weights ({}) sum to {total}, expected 1",
                    sets.join(", ")
                );
            }
            for &(j, w) in &influences {
                out.joints.push(j);
                out.weights.push(w / total);
            }
            out.offsets.push(out.joints.len() as u32);
        }
        Ok(())
    }

    #[cfg(test)]
    mod tests {
        use super::*;

        #[test]
        fn strips_and_fans_become_triangle_lists() {
            let idx = [10, 11, 12, 13, 14];
            assert_eq!(
                triangulate(Mode::TriangleStrip, &idx).unwrap(),
                [10, 11, 12, 11, 13, 12, 12, 13, 14]
            );
            assert_eq!(
                triangulate(Mode::TriangleFan, &idx).unwrap(),
                [11, 12, 10, 12, 13, 10, 13, 14, 10]
            );
            assert_eq!(
                triangulate(Mode::Triangles, &idx[..3]).unwrap(),
                [10, 11, 12]
            );
            assert!(triangulate(Mode::TriangleStrip, &idx[..2])
                .unwrap()
                .is_empty());
            let err = triangulate(Mode::Points, &idx).unwrap_err().to_string();
            assert!(err.contains("mode Points is not supported"), "{err}");
        }

        #[test]
        fn components_decode_little_endian_and_normalize() {
            assert_eq!(component(&[255], DataType::U8, true), 1.0);
            assert_eq!(component(&[255], DataType::U8, false), 255.0);
            assert_eq!(component(&[0x80], DataType::I8, true), -1.0);
            assert_eq!(component(&[0xff, 0x7f], DataType::I16, true), 1.0);
            assert_eq!(component(&[0x34, 0x12], DataType::U16, false), 4660.0);
            assert_eq!(component(&[0, 0, 0x80, 0x3f], DataType::F32, false), 1.0);
            assert_eq!(component(&[1, 0, 0, 1], DataType::U32, false), 16_777_217.0);
        }

        #[test]
        fn uris_are_percent_decoded() {
            assert_eq!(percent_decode("my%20body.bin"), "my body.bin");
            assert_eq!(percent_decode("100%.bin"), "100%.bin");
            assert_eq!(percent_decode("%e2%82%ac.bin"), "\u{20ac}.bin");
        }
    }
}
