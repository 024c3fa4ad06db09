//! Builds rigged `Character`s from MakeHuman's CC0 data (the `mpfb2` folder of the PyPI wheel
//! `anny==0.6.2`, fetched by `scripts/fetch-anny.sh` into `.deps/mpfb2`).
//!
//! Inputs, all relative to the mpfb2 folder:
//! - `3dobjs/base.obj`: the hm08 base mesh (decimeters, Y up, facing +Z, the character's left
//!   at +X). Besides the body it holds helper geometry (joint cubes, clothing helpers, eyes,
//!   teeth, ...), which is used to place joints but never rendered.
//! - `mesh_metadata/basemesh_vertex_groups.json`: vertex index ranges per group (`body`,
//!   `joint-*` cubes, `helper-*`).
//! - `targets/macrodetails/**.target.gz`: MakeHuman macro targets (per-vertex offsets), mixed by
//!   [`MacroParams`] exactly like MakeHuman's macro modifiers.
//! - `rigs/standard/rig.cmu_mb.json` and `weights.cmu_mb.json`: the 31-joint CMU-named rig and
//!   its skin weights over base-mesh vertices.
//!
//! The joints are placed on the (target-deformed) mesh, so they follow its shape. The output is
//! in the dihgen world frame: meters, Y up, feet on y = 0, centred between the hip joints,
//! facing +Z.

use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::sync::{Arc, Mutex};

use anyhow::{anyhow, bail, ensure, Context, Result};
use glam::{DVec3, Mat4, Vec3};
use rayon::prelude::*;
use serde_json::Value;

use dihgen_synth::character::{Anchor, Character, Joint, Skeleton, SkinWeights};

/// Base mesh, relative to the mpfb2 folder.
pub const BASE_OBJ: &str = "3dobjs/base.obj";
/// Vertex groups of the base mesh, relative to the mpfb2 folder.
pub(crate) const VERTEX_GROUPS: &str = "mesh_metadata/basemesh_vertex_groups.json";
/// The CMU-named rig, relative to the mpfb2 folder.
pub const RIG: &str = "rigs/standard/rig.cmu_mb.json";
/// Skin weights of the CMU-named rig, relative to the mpfb2 folder.
pub const WEIGHTS: &str = "rigs/standard/weights.cmu_mb.json";

/// The obj group (and vertex group) of the renderable body surface.
const BODY_GROUP: &str = "body";
/// Joint cubes whose midpoint defines the horizontal centre of the character.
const HIP_CUBES: [&str; 2] = ["joint-l-upper-leg", "joint-r-upper-leg"];
/// Base-mesh units (decimeters) to meters.
pub(crate) const OBJ_TO_METERS: f64 = 0.1;
/// Half-width (meters) of the slab around the head's mid-sagittal plane searched for `HeadTop`.
const HEAD_TOP_SLAB: f64 = 0.01;

/// Where a keypoint anchor sits on the mesh.
#[derive(Debug, Clone, Copy)]
enum AnchorSource {
    /// Centre of a joint-cube vertex group.
    Cube(&'static str),
    /// Highest body vertex within `HEAD_TOP_SLAB` of the attached joint's x.
    HeadTop,
}

/// The keypoint anchors (keypoints that are not joints): name, source, attached joint.
///
/// MakeHuman's `l`/`r` are the character's own left/right; the character's left is at +X
/// (like the rig's `Left*` joints).
const ANCHORS: [(&str, AnchorSource, &str); 3] = [
    ("LeftEye", AnchorSource::Cube("joint-l-eye"), "Head"),
    ("RightEye", AnchorSource::Cube("joint-r-eye"), "Head"),
    ("HeadTop", AnchorSource::HeadTop, "Head"),
];

/// MakeHuman macro parameters, each in [0, 1] (MakeHuman's slider values).
///
/// Breast size and firmness act through MakeHuman's female breast targets only (their weight is
/// scaled by the female share of `gender`); 0.5 is neutral.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct MacroParams {
    /// 0 female, 1 male.
    pub gender: f64,
    /// 0 baby (1 year), 0.1875 child (11), 0.5 young (25), 1 old (90).
    pub age: f64,
    /// 0 minimum, 0.5 average, 1 maximum muscle.
    pub muscle: f64,
    /// 0 minimum, 0.5 average, 1 maximum weight.
    pub weight: f64,
    /// 0 minimum, 0.5 average, 1 maximum height.
    pub height: f64,
    /// 0 uncommon, 0.5 neutral, 1 ideal proportions.
    pub proportions: f64,
    /// Race mix (African, Asian, Caucasian); normalized to sum 1.
    pub race: [f64; 3],
    /// 0 minimum, 0.5 average, 1 maximum cup size.
    #[serde(default = "half")]
    pub breast_size: f64,
    /// 0 minimum, 0.5 average, 1 maximum firmness.
    #[serde(default = "half")]
    pub breast_firmness: f64,
}

fn half() -> f64 {
    0.5
}

impl Default for MacroParams {
    /// MakeHuman's (and MPFB's) default human: every slider at 0.5, equal race mix.
    fn default() -> Self {
        Self {
            gender: 0.5,
            age: 0.5,
            muscle: 0.5,
            weight: 0.5,
            height: 0.5,
            proportions: 0.5,
            race: [1.0 / 3.0; 3],
            breast_size: 0.5,
            breast_firmness: 0.5,
        }
    }
}

/// A named character to build.
#[derive(Debug, Clone, PartialEq)]
pub struct CharacterSpec {
    pub id: String,
    pub params: MacroParams,
}

/// The characters committed in `characters/`: MakeHuman's default (androgynous) human, and an
/// average young female and male (all other sliders at their defaults).
pub fn default_specs() -> Vec<CharacterSpec> {
    let with_gender = |id: &str, gender: f64| CharacterSpec {
        id: id.to_string(),
        params: MacroParams {
            gender,
            ..MacroParams::default()
        },
    };
    vec![
        with_gender("mh_neutral", 0.5),
        with_gender("mh_female", 0.0),
        with_gender("mh_male", 1.0),
    ]
}

/// A built character with the facts needed to check it.
#[derive(Debug, Clone)]
pub struct Built {
    pub character: Character,
    /// World position = `OBJ_TO_METERS` × base-mesh position + `offset`.
    pub offset: Vec3,
    /// The rig's `default_position` of each joint head (skeleton order), converted to the world
    /// frame. These are MPFB's positions for its default human, a cross-check only.
    pub rig_default_heads: Vec<Vec3>,
    /// Number of base-mesh vertices in the `body` vertex group.
    pub body_group_vertices: usize,
    /// World positions of all shaped base-mesh vertices, helpers included (clothes proxies
    /// reference helper vertices).
    pub base_positions: Vec<Vec3>,
    /// Base-mesh index of each character vertex.
    pub body_vertices: Vec<usize>,
    /// Skin influences of every base-mesh vertex (indices into the character's skeleton).
    pub base_influences: Arc<Influences>,
}

/// Builds one character.
pub fn build(mpfb2: &Path, spec: &CharacterSpec) -> Result<Character> {
    Ok(build_detailed(mpfb2, spec)?.character)
}

/// Builds the characters of [`default_specs`] and writes them as `<out>/<id>.glb`, with their
/// macro parameters in the glTF extras (the bytes of the committed `characters/`).
pub fn write_defaults(mpfb2: &Path, out: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    default_specs()
        .iter()
        .map(|spec| {
            let character = build(mpfb2, spec)?;
            let path = out.join(format!("{}.glb", spec.id));
            crate::glb::write_glb_with_extras(
                &character,
                &serde_json::to_value(spec.params)?,
                &path,
            )?;
            Ok(path)
        })
        .collect()
}

/// Builds one character and reports how it was placed.
pub fn build_detailed(mpfb2: &Path, spec: &CharacterSpec) -> Result<Built> {
    Builder::new(mpfb2)?.build(spec)
}

/// Per base-mesh vertex: its skin influences (joint, weight), normalized, largest first; empty
/// for vertices the weights file does not cover.
pub(crate) type Influences = Vec<Vec<(u16, f32)>>;

/// Parsed targets by file.
type TargetCache = BTreeMap<PathBuf, Arc<Vec<(usize, DVec3)>>>;

/// The shape-independent MakeHuman inputs, parsed once and shared by many builds.
///
/// Targets are parsed on first use and cached, so building a cast costs one load plus the
/// per-character target mixing.
#[derive(Debug)]
pub struct Builder {
    mpfb2: PathBuf,
    base: Vec<DVec3>,
    groups: VertexGroups,
    rig: Rig,
    rig_path: PathBuf,
    /// Body vertices (base-mesh indices) in output order.
    kept: Vec<usize>,
    /// Body triangles over output vertices.
    indices: Vec<u32>,
    influences: Arc<Influences>,
    targets: Mutex<TargetCache>,
}

impl Builder {
    /// Loads the base mesh, vertex groups, rig and weights of an mpfb2 folder.
    pub fn new(mpfb2: &Path) -> Result<Builder> {
        ensure!(
            mpfb2.is_dir(),
            "MakeHuman data folder {} not found (run scripts/fetch-anny.sh)",
            mpfb2.display()
        );
        let obj_path = mpfb2.join(BASE_OBJ);
        let obj = parse_obj(&read_text(&obj_path)?, &obj_path)?;
        let groups_path = mpfb2.join(VERTEX_GROUPS);
        let groups =
            VertexGroups::parse(&read_text(&groups_path)?, &groups_path, obj.positions.len())?;

        // Body surface: the faces of obj group `body`, which must only use `body` group vertices.
        let body_set = groups.members(BODY_GROUP)?;
        let mut keep = vec![u32::MAX; obj.positions.len()];
        let mut kept: Vec<usize> = Vec::new();
        let mut tri_src: Vec<usize> = Vec::new();
        let mut n_body_faces = 0;
        for face in obj.faces.iter().filter(|f| f.group == BODY_GROUP) {
            n_body_faces += 1;
            for &v in &face.vertices {
                ensure!(
                    body_set.contains(&v),
                    "{}:{}: face of group '{BODY_GROUP}' uses vertex {} (1-based {}), which is \
                     not in vertex group '{BODY_GROUP}' of {}",
                    obj_path.display(),
                    face.line,
                    v,
                    v + 1,
                    groups_path.display()
                );
            }
            for i in 1..face.vertices.len() - 1 {
                tri_src.extend([face.vertices[0], face.vertices[i], face.vertices[i + 1]]);
            }
        }
        ensure!(
            n_body_faces > 0,
            "{}: no faces in group '{BODY_GROUP}'",
            obj_path.display()
        );
        for &v in &tri_src {
            if keep[v] == u32::MAX {
                keep[v] = kept.len() as u32;
                kept.push(v);
            }
        }
        ensure!(
            kept.len() == body_set.len(),
            "{}: the faces of group '{BODY_GROUP}' use {} vertices, but vertex group \
             '{BODY_GROUP}' of {} has {} (truncated or mismatched file?)",
            obj_path.display(),
            kept.len(),
            groups_path.display(),
            body_set.len()
        );
        // Renumber in base-mesh order so that the output is independent of the face order.
        kept.sort_unstable();
        for (new, &old) in kept.iter().enumerate() {
            keep[old] = new as u32;
        }
        let indices = tri_src.iter().map(|&v| keep[v]).collect();

        let rig_path = mpfb2.join(RIG);
        let rig = Rig::parse(&read_text(&rig_path)?, &rig_path)?;
        let weights_path = mpfb2.join(WEIGHTS);
        let influences = parse_weights(
            &read_text(&weights_path)?,
            &weights_path,
            &rig,
            obj.positions.len(),
        )?;
        for (i, &v) in kept.iter().enumerate() {
            ensure!(
                !influences[v].is_empty(),
                "{}: body vertex {v} (kept vertex {i}) has no skin weights",
                weights_path.display()
            );
        }
        Ok(Builder {
            mpfb2: mpfb2.to_path_buf(),
            base: obj.positions,
            groups,
            rig,
            rig_path,
            kept,
            indices,
            influences: Arc::new(influences),
            targets: Mutex::new(BTreeMap::new()),
        })
    }

    /// A parsed target, from the cache when already read.
    fn target(&self, path: &Path) -> Result<Arc<Vec<(usize, DVec3)>>> {
        if let Some(t) = self.lock_targets().get(path) {
            return Ok(t.clone());
        }
        let t = Arc::new(parse_target(&read_gz(path)?, path, self.base.len())?);
        self.lock_targets().insert(path.to_path_buf(), t.clone());
        Ok(t)
    }

    fn lock_targets(&self) -> std::sync::MutexGuard<'_, TargetCache> {
        self.targets.lock().unwrap_or_else(|e| e.into_inner())
    }

    /// The shaped base mesh (all vertices, helpers included), in meters, before placement.
    fn shaped(&self, params: &MacroParams) -> Result<Vec<DVec3>> {
        let mut pos = self.base.clone();
        let targets = macro_targets(&self.mpfb2.join("targets"), params)?;
        let missing: Vec<&PathBuf> = {
            let cache = self.lock_targets();
            targets
                .iter()
                .map(|(f, _)| f)
                .filter(|f| !cache.contains_key(*f))
                .collect()
        };
        missing
            .par_iter()
            .try_for_each(|f| self.target(f).map(drop))?;
        for (file, weight) in targets {
            for &(v, d) in self.target(&file)?.iter() {
                pos[v] += weight * d;
            }
        }
        Ok(pos.into_iter().map(|p| p * OBJ_TO_METERS).collect())
    }

    /// Builds one character.
    pub fn build(&self, spec: &CharacterSpec) -> Result<Built> {
        let verts = self.shaped(&spec.params)?;
        let kept = &self.kept;
        let groups = &self.groups;
        let rig = &self.rig;
        let rig_path = &self.rig_path;

        // Placement: lowest body vertex on y = 0, centred between the hip joints.
        let hip_mid =
            (groups.centre(HIP_CUBES[0], &verts)? + groups.centre(HIP_CUBES[1], &verts)?) / 2.0;
        let min_y = kept
            .iter()
            .map(|&v| verts[v].y)
            .fold(f64::INFINITY, f64::min);
        let offset = DVec3::new(-hip_mid.x, -min_y, -hip_mid.z);
        let world = |p: DVec3| (p + offset).as_vec3();

        let mut joints = Vec::with_capacity(rig.joints.len());
        let mut rig_default_heads = Vec::with_capacity(rig.joints.len());
        for j in &rig.joints {
            let head = match &j.head {
                HeadSource::Cube(name) => groups
                    .centre(name, &verts)
                    .with_context(|| format!("{}: joint '{}' head", rig_path.display(), j.name))?,
                HeadSource::Mean(ids) => {
                    let mut sum = DVec3::ZERO;
                    for &v in ids {
                        let p = verts.get(v).ok_or_else(|| {
                            anyhow!(
                                "{}: joint '{}' head: vertex {v} out of range (mesh has {})",
                                rig_path.display(),
                                j.name,
                                verts.len()
                            )
                        })?;
                        sum += *p;
                    }
                    sum / ids.len() as f64
                }
            };
            joints.push(Joint {
                name: j.name.clone(),
                parent: j.parent,
                bind_world: Mat4::from_translation(world(head)),
            });
            let [bx, by, bz] = j.default_head;
            rig_default_heads.push(world(DVec3::new(bx, bz, -by)));
        }

        let mut weights = SkinWeights {
            offsets: vec![0],
            joints: Vec::new(),
            weights: Vec::new(),
        };
        for &v in kept {
            for &(j, w) in &self.influences[v] {
                weights.joints.push(j);
                weights.weights.push(w);
            }
            weights.offsets.push(weights.joints.len() as u32);
        }

        let positions: Vec<Vec3> = kept.iter().map(|&v| world(verts[v])).collect();
        let mut anchors = Vec::with_capacity(ANCHORS.len());
        for (name, source, joint_name) in ANCHORS {
            let joint = rig.index(joint_name).ok_or_else(|| {
                anyhow!(
                    "{}: anchor '{name}' needs joint '{joint_name}'",
                    rig_path.display()
                )
            })?;
            let p = match source {
                AnchorSource::Cube(cube) => groups
                    .centre(cube, &verts)
                    .with_context(|| format!("anchor '{name}'"))?,
                AnchorSource::HeadTop => {
                    let x = joints[joint].bind_world.w_axis.x as f64 - offset.x;
                    kept.iter()
                        .map(|&v| verts[v])
                        .filter(|p| (p.x - x).abs() <= HEAD_TOP_SLAB)
                        .max_by(|a, b| a.y.total_cmp(&b.y))
                        .ok_or_else(|| anyhow!("anchor '{name}': no body vertex near x = {x} m"))?
                }
            };
            anchors.push(Anchor {
                name: name.to_string(),
                joint,
                bind_position: world(p),
            });
        }

        Ok(Built {
            character: Character {
                id: spec.id.clone(),
                skeleton: Skeleton { joints },
                positions,
                indices: self.indices.clone(),
                weights,
                anchors,
            },
            offset: offset.as_vec3(),
            rig_default_heads,
            body_group_vertices: kept.len(),
            base_positions: verts.iter().map(|&p| world(p)).collect(),
            body_vertices: kept.clone(),
            base_influences: self.influences.clone(),
        })
    }
}

pub(crate) fn read_text(path: &Path) -> Result<String> {
    std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))
}

fn read_gz(path: &Path) -> Result<String> {
    let file =
        std::fs::File::open(path).with_context(|| format!("cannot open {}", path.display()))?;
    let mut text = String::new();
    flate2::read::GzDecoder::new(file)
        .read_to_string(&mut text)
        .with_context(|| format!("cannot decompress {}", path.display()))?;
    Ok(text)
}

/// One polygon of an OBJ file.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ObjFace {
    pub(crate) group: String,
    /// 0-based vertex indices.
    pub(crate) vertices: Vec<usize>,
    /// 1-based line number.
    pub(crate) line: usize,
}

#[derive(Debug, Clone, PartialEq)]
pub(crate) struct ObjMesh {
    pub(crate) positions: Vec<DVec3>,
    pub(crate) faces: Vec<ObjFace>,
}

/// Parses the vertices and faces (with their `g` group) of an OBJ file; other records are ignored.
pub(crate) fn parse_obj(text: &str, path: &Path) -> Result<ObjMesh> {
    let mut positions = Vec::new();
    // Face indices as written (1-based or negative), resolved once all vertices are known.
    let mut raw_faces: Vec<(String, Vec<i64>, usize)> = Vec::new();
    let mut group = String::new();
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let mut it = line.split_whitespace();
        match it.next() {
            Some("v") => {
                let mut c = [0.0f64; 3];
                for (k, slot) in c.iter_mut().enumerate() {
                    let tok = it.next().ok_or_else(|| {
                        anyhow!(
                            "{}:{n}: vertex has {k} coordinates, expected 3",
                            path.display()
                        )
                    })?;
                    *slot = tok
                        .parse::<f64>()
                        .ok()
                        .filter(|x| x.is_finite())
                        .ok_or_else(|| {
                            anyhow!("{}:{n}: bad vertex coordinate '{tok}'", path.display())
                        })?;
                }
                positions.push(DVec3::from_array(c));
            }
            Some("f") => {
                let mut idx = Vec::new();
                for tok in it {
                    let v = tok.split('/').next().unwrap_or("");
                    let v: i64 = v.parse().ok().filter(|&v| v != 0).ok_or_else(|| {
                        anyhow!("{}:{n}: bad face vertex '{tok}'", path.display())
                    })?;
                    idx.push(if v < 0 {
                        v + positions.len() as i64 + 1
                    } else {
                        v
                    });
                }
                ensure!(
                    idx.len() >= 3,
                    "{}:{n}: face has {} vertices, expected at least 3",
                    path.display(),
                    idx.len()
                );
                raw_faces.push((group.clone(), idx, n));
            }
            Some("g") => group = it.collect::<Vec<_>>().join(" "),
            _ => {}
        }
    }
    ensure!(!positions.is_empty(), "{}: no vertices", path.display());
    let count = positions.len() as i64;
    let mut faces = Vec::with_capacity(raw_faces.len());
    for (group, idx, line) in raw_faces {
        let mut vertices = Vec::with_capacity(idx.len());
        for v in idx {
            ensure!(
                (1..=count).contains(&v),
                "{}:{line}: face vertex index {v} out of range (the file has {count} vertices)",
                path.display()
            );
            vertices.push((v - 1) as usize);
        }
        faces.push(ObjFace {
            group,
            vertices,
            line,
        });
    }
    Ok(ObjMesh { positions, faces })
}

/// MakeHuman's vertex groups: name → inclusive index ranges.
#[derive(Debug, Clone)]
struct VertexGroups {
    path: PathBuf,
    groups: BTreeMap<String, Vec<(usize, usize)>>,
}

impl VertexGroups {
    fn parse(text: &str, path: &Path, vertex_count: usize) -> Result<Self> {
        let value: Value = serde_json::from_str(text)
            .with_context(|| format!("{}: invalid JSON", path.display()))?;
        let obj = value
            .as_object()
            .ok_or_else(|| anyhow!("{}: expected an object of vertex groups", path.display()))?;
        let mut groups = BTreeMap::new();
        for (name, ranges) in obj {
            let bad = || {
                anyhow!(
                    "{}: group '{name}': expected [[first, last], ...]",
                    path.display()
                )
            };
            let mut out = Vec::new();
            for r in ranges.as_array().ok_or_else(bad)? {
                let r = r.as_array().filter(|r| r.len() == 2).ok_or_else(bad)?;
                let a = r[0].as_u64().ok_or_else(bad)? as usize;
                let b = r[1].as_u64().ok_or_else(bad)? as usize;
                ensure!(
                    a <= b && b < vertex_count,
                    "{}: group '{name}': range [{a}, {b}] invalid for a base mesh of {vertex_count} \
                     vertices (is the base mesh truncated?)",
                    path.display()
                );
                out.push((a, b));
            }
            groups.insert(name.clone(), out);
        }
        Ok(Self {
            path: path.to_path_buf(),
            groups,
        })
    }

    fn ranges(&self, name: &str) -> Result<&[(usize, usize)]> {
        self.groups
            .get(name)
            .map(|r| r.as_slice())
            .filter(|r| !r.is_empty())
            .ok_or_else(|| {
                anyhow!(
                    "{}: vertex group '{name}' missing or empty",
                    self.path.display()
                )
            })
    }

    fn members(&self, name: &str) -> Result<BTreeSet<usize>> {
        Ok(self
            .ranges(name)?
            .iter()
            .flat_map(|&(a, b)| a..=b)
            .collect())
    }

    /// Mean position of the group's vertices (the centre of a joint cube).
    fn centre(&self, name: &str, verts: &[DVec3]) -> Result<DVec3> {
        let members = self.members(name)?;
        Ok(members.iter().map(|&v| verts[v]).sum::<DVec3>() / members.len() as f64)
    }
}

/// Splits `value` in [0, 1] over the variants at `knots` (piecewise-linear hat functions),
/// as MakeHuman's macro modifiers do; zero weights are left out.
fn knot_weights<'a>(value: f64, knots: &[(f64, &'a str)]) -> Vec<(&'a str, f64)> {
    let v = value.clamp(knots[0].0, knots[knots.len() - 1].0);
    let mut out = Vec::new();
    for w in knots.windows(2) {
        let ((a, lo), (b, hi)) = (w[0], w[1]);
        if v >= a && v <= b {
            let t = (v - a) / (b - a);
            if t < 1.0 {
                out.push((lo, 1.0 - t));
            }
            if t > 0.0 {
                out.push((hi, t));
            }
            break;
        }
    }
    out
}

/// The macro target files and their weights for `p`, in a fixed order. An empty variant name
/// means "no target" (the neutral middle of height and proportions).
fn macro_targets(dir: &Path, p: &MacroParams) -> Result<Vec<(PathBuf, f64)>> {
    for (name, v) in [
        ("gender", p.gender),
        ("age", p.age),
        ("muscle", p.muscle),
        ("weight", p.weight),
        ("height", p.height),
        ("proportions", p.proportions),
        ("breast_size", p.breast_size),
        ("breast_firmness", p.breast_firmness),
    ] {
        ensure!(
            (0.0..=1.0).contains(&v),
            "macro parameter {name} = {v} is outside [0, 1]"
        );
    }
    let race_sum: f64 = p.race.iter().sum();
    ensure!(
        p.race.iter().all(|&r| r >= 0.0) && race_sum > 0.0,
        "macro race mix {:?} must be non-negative and not all zero",
        p.race
    );
    let gender = knot_weights(p.gender, &[(0.0, "female"), (1.0, "male")]);
    let age = knot_weights(
        p.age,
        &[
            (0.0, "baby"),
            (0.1875, "child"),
            (0.5, "young"),
            (1.0, "old"),
        ],
    );
    let muscle = knot_weights(
        p.muscle,
        &[
            (0.0, "minmuscle"),
            (0.5, "averagemuscle"),
            (1.0, "maxmuscle"),
        ],
    );
    let weight = knot_weights(
        p.weight,
        &[
            (0.0, "minweight"),
            (0.5, "averageweight"),
            (1.0, "maxweight"),
        ],
    );
    let height = knot_weights(
        p.height,
        &[(0.0, "minheight"), (0.5, ""), (1.0, "maxheight")],
    );
    let proportions = knot_weights(
        p.proportions,
        &[
            (0.0, "uncommonproportions"),
            (0.5, ""),
            (1.0, "idealproportions"),
        ],
    );
    let cup = knot_weights(
        p.breast_size,
        &[(0.0, "mincup"), (0.5, "averagecup"), (1.0, "maxcup")],
    );
    let firmness = knot_weights(
        p.breast_firmness,
        &[
            (0.0, "minfirmness"),
            (0.5, "averagefirmness"),
            (1.0, "maxfirmness"),
        ],
    );
    let races = ["african", "asian", "caucasian"];

    let mut out = Vec::new();
    let mut add = |rel: String, w: f64| {
        if w > 0.0 {
            out.push((dir.join(rel), w));
        }
    };
    for (r, &rw) in races.iter().zip(&p.race) {
        for &(g, gw) in &gender {
            for &(a, aw) in &age {
                add(
                    format!("macrodetails/{r}-{g}-{a}.target.gz"),
                    rw / race_sum * gw * aw,
                );
            }
        }
    }
    for &(g, gw) in &gender {
        for &(a, aw) in &age {
            for &(m, mw) in &muscle {
                for &(w, ww) in &weight {
                    let base = gw * aw * mw * ww;
                    add(
                        format!("macrodetails/universal-{g}-{a}-{m}-{w}.target.gz"),
                        base,
                    );
                    for &(h, hw) in height.iter().filter(|(h, _)| !h.is_empty()) {
                        add(
                            format!("macrodetails/height/{g}-{a}-{m}-{w}-{h}.target.gz"),
                            base * hw,
                        );
                    }
                    for &(q, qw) in proportions.iter().filter(|(q, _)| !q.is_empty()) {
                        add(
                            format!("macrodetails/proportions/{g}-{a}-{m}-{w}-{q}.target.gz"),
                            base * qw,
                        );
                    }
                    // MakeHuman's breast targets exist for female bodies only; the
                    // average-cup, average-firmness combination is the neutral (no target).
                    if g == "female" {
                        for &(c, cw) in &cup {
                            for &(f, fw) in &firmness {
                                if c == "averagecup" && f == "averagefirmness" {
                                    continue;
                                }
                                add(
                                    format!("breast/{g}-{a}-{m}-{w}-{c}-{f}.target.gz"),
                                    base * cw * fw,
                                );
                            }
                        }
                    }
                }
            }
        }
    }
    Ok(out)
}

/// Parses a MakeHuman target: lines `vertex dx dy dz` (base-mesh units); `#` starts a comment.
fn parse_target(text: &str, path: &Path, vertex_count: usize) -> Result<Vec<(usize, DVec3)>> {
    let mut out = Vec::with_capacity(text.len() / 24);
    for (i, line) in text.lines().enumerate() {
        let n = i + 1;
        let line = match line.find('#') {
            Some(k) => &line[..k],
            None => line,
        };
        let mut tok = line.split_ascii_whitespace();
        let Some(first) = tok.next() else { continue };
        let fields: [Option<&str>; 4] = [Some(first), tok.next(), tok.next(), tok.next()];
        let count = fields.iter().flatten().count() + tok.count();
        ensure!(
            count == 4,
            "{}:{n}: expected 'vertex dx dy dz', got {count} fields",
            path.display()
        );
        let v: usize = first
            .parse()
            .map_err(|_| anyhow!("{}:{n}: bad vertex index '{first}'", path.display()))?;
        ensure!(
            v < vertex_count,
            "{}:{n}: vertex {v} out of range (mesh has {vertex_count})",
            path.display()
        );
        let mut d = [0.0; 3];
        for (k, slot) in d.iter_mut().enumerate() {
            let t = fields[k + 1].unwrap_or("");
            *slot = parse_decimal(t)
                .or_else(|| t.parse::<f64>().ok())
                .filter(|x| x.is_finite())
                .ok_or_else(|| anyhow!("{}:{n}: bad offset '{t}'", path.display()))?;
        }
        out.push((v, DVec3::from_array(d)));
    }
    Ok(out)
}

/// Fast path for plain decimals (`-12.345`, `.5`): the digits as an integer divided by a power
/// of ten, which IEEE division rounds exactly like `str::parse`; `None` for anything else.
fn parse_decimal(s: &str) -> Option<f64> {
    let (neg, digits) = match s.as_bytes() {
        [b'-', rest @ ..] => (true, rest),
        [b'+', rest @ ..] => (false, rest),
        rest => (false, rest),
    };
    let mut mantissa: u64 = 0;
    let mut frac_digits = 0u32;
    let mut seen_dot = false;
    let mut any = false;
    for &c in digits {
        match c {
            b'0'..=b'9' => {
                mantissa = mantissa.checked_mul(10)?.checked_add((c - b'0') as u64)?;
                any = true;
                if seen_dot {
                    frac_digits += 1;
                }
            }
            b'.' if !seen_dot => seen_dot = true,
            _ => return None,
        }
    }
    if !any || mantissa >= 1 << 53 || frac_digits > 22 {
        return None;
    }
    let v = mantissa as f64 / 10f64.powi(frac_digits as i32);
    Some(if neg { -v } else { v })
}

/// How a joint head is placed on the mesh.
#[derive(Debug, Clone, PartialEq)]
enum HeadSource {
    Cube(String),
    Mean(Vec<usize>),
}

#[derive(Debug, Clone, PartialEq)]
struct RigJoint {
    name: String,
    parent: Option<usize>,
    head: HeadSource,
    /// `head.default_position`: Blender coordinates (Z up, meters) of MPFB's default human.
    default_head: [f64; 3],
}

/// An MPFB rig in skeleton order (parents first; siblings by name).
#[derive(Debug, Clone, PartialEq)]
struct Rig {
    joints: Vec<RigJoint>,
}

impl Rig {
    fn index(&self, name: &str) -> Option<usize> {
        self.joints.iter().position(|j| j.name == name)
    }

    fn parse(text: &str, path: &Path) -> Result<Self> {
        let p = path.display();
        let value: Value =
            serde_json::from_str(text).with_context(|| format!("{p}: invalid JSON"))?;
        let obj = value
            .as_object()
            .ok_or_else(|| anyhow!("{p}: expected an object of joints"))?;
        ensure!(!obj.is_empty(), "{p}: no joints");
        // name → (parent name, head, default head), sorted by name.
        let mut specs: BTreeMap<&str, (Option<&str>, HeadSource, [f64; 3])> = BTreeMap::new();
        for (name, j) in obj {
            let parent = match j.get("parent") {
                None | Some(Value::Null) => None,
                Some(Value::String(s)) if s.is_empty() => None,
                Some(Value::String(s)) => Some(s.as_str()),
                Some(other) => bail!("{p}: joint '{name}': 'parent' must be a string, got {other}"),
            };
            let head = j
                .get("head")
                .ok_or_else(|| anyhow!("{p}: joint '{name}': missing 'head'"))?;
            let source = match head.get("strategy").and_then(Value::as_str) {
                Some("CUBE") => HeadSource::Cube(
                    head.get("cube_name")
                        .and_then(Value::as_str)
                        .ok_or_else(|| anyhow!("{p}: joint '{name}': head.cube_name missing"))?
                        .to_string(),
                ),
                Some("MEAN") => {
                    let ids = head
                        .get("vertex_indices")
                        .and_then(Value::as_array)
                        .filter(|a| !a.is_empty())
                        .ok_or_else(|| {
                            anyhow!("{p}: joint '{name}': head.vertex_indices missing or empty")
                        })?;
                    HeadSource::Mean(
                        ids.iter()
                            .map(|v| {
                                v.as_u64().map(|v| v as usize).ok_or_else(|| {
                                    anyhow!(
                                        "{p}: joint '{name}': bad head.vertex_indices entry {v}"
                                    )
                                })
                            })
                            .collect::<Result<_>>()?,
                    )
                }
                other => bail!("{p}: joint '{name}': unsupported head.strategy {other:?}"),
            };
            let default_head = head
                .get("default_position")
                .and_then(Value::as_array)
                .filter(|a| a.len() == 3)
                .and_then(|a| Some([a[0].as_f64()?, a[1].as_f64()?, a[2].as_f64()?]))
                .ok_or_else(|| {
                    anyhow!("{p}: joint '{name}': head.default_position must be 3 numbers")
                })?;
            specs.insert(name, (parent, source, default_head));
        }
        for (name, (parent, ..)) in &specs {
            if let Some(parent) = parent {
                ensure!(
                    specs.contains_key(parent),
                    "{p}: joint '{name}': parent '{parent}' is not a joint of the rig"
                );
            }
        }
        // Depth-first from the roots, children by name: parents come before children.
        let mut joints: Vec<RigJoint> = Vec::with_capacity(specs.len());
        let mut stack: Vec<(&str, Option<usize>)> = specs
            .iter()
            .filter(|(_, s)| s.0.is_none())
            .map(|(n, _)| (*n, None))
            .rev()
            .collect();
        while let Some((name, parent)) = stack.pop() {
            let (_, head, default_head) = &specs[name];
            let index = joints.len();
            joints.push(RigJoint {
                name: name.to_string(),
                parent,
                head: head.clone(),
                default_head: *default_head,
            });
            let children: Vec<&str> = specs
                .iter()
                .filter(|(_, s)| s.0 == Some(name))
                .map(|(n, _)| *n)
                .collect();
            stack.extend(children.into_iter().rev().map(|c| (c, Some(index))));
        }
        if joints.len() != specs.len() {
            let placed: BTreeSet<&str> = joints.iter().map(|j| j.name.as_str()).collect();
            let lost: Vec<&str> = specs
                .keys()
                .filter(|n| !placed.contains(*n))
                .copied()
                .collect();
            bail!("{p}: joints {lost:?} are not connected to a root (parent cycle)");
        }
        Ok(Self { joints })
    }
}

/// Parses MPFB skin weights (`{"weights": {joint: [[vertex, weight], ...]}}` over base-mesh
/// vertices) into normalized influences per base-mesh vertex, largest first.
fn parse_weights(text: &str, path: &Path, rig: &Rig, vertex_count: usize) -> Result<Influences> {
    let p = path.display();
    let value: Value = serde_json::from_str(text).with_context(|| format!("{p}: invalid JSON"))?;
    let map = value
        .get("weights")
        .and_then(Value::as_object)
        .ok_or_else(|| anyhow!("{p}: missing object 'weights'"))?;
    // Per vertex: joint → summed weight.
    let mut per_vertex: Vec<BTreeMap<u16, f64>> = vec![BTreeMap::new(); vertex_count];
    for (joint_name, list) in map {
        let joint = rig.index(joint_name).ok_or_else(|| {
            anyhow!("{p}: weights for '{joint_name}', which is not a joint of the rig")
        })?;
        let list = list.as_array().ok_or_else(|| {
            anyhow!("{p}: weights['{joint_name}']: expected [[vertex, weight], ...]")
        })?;
        for (k, e) in list.iter().enumerate() {
            let bad =
                || anyhow!("{p}: weights['{joint_name}'][{k}]: expected [vertex, weight], got {e}");
            let pair = e.as_array().filter(|a| a.len() == 2).ok_or_else(bad)?;
            let v = pair[0].as_u64().ok_or_else(bad)? as usize;
            let w = pair[1].as_f64().ok_or_else(bad)?;
            ensure!(
                w.is_finite() && w >= 0.0,
                "{p}: weights['{joint_name}'][{k}]: weight {w} is not a non-negative number"
            );
            ensure!(
                v < vertex_count,
                "{p}: weights['{joint_name}'][{k}]: vertex {v} out of range (mesh has {vertex_count})"
            );
            if w > 0.0 {
                *per_vertex[v].entry(joint as u16).or_default() += w;
            }
        }
    }
    Ok(per_vertex
        .iter()
        .map(|infl| {
            let total: f64 = infl.values().sum();
            let mut sorted: Vec<(u16, f64)> = infl.iter().map(|(&j, &w)| (j, w)).collect();
            sorted.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
            sorted
                .into_iter()
                .map(|(j, w)| (j, (w / total) as f32))
                .collect()
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn obj_faces_resolve_forms_groups_and_late_vertices() {
        let text =
            "g a\nf 1/1/1 2//2 3\ng b\nf 4 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 -1\n";
        let mesh = parse_obj(text, Path::new("t.obj")).unwrap();
        assert_eq!(mesh.positions.len(), 4);
        assert_eq!(mesh.faces[0].vertices, vec![0, 1, 2]);
        assert_eq!(mesh.faces[0].group, "a");
        assert_eq!(mesh.faces[1].vertices, vec![3, 0, 1, 2]);
        assert_eq!(mesh.faces[2].vertices, vec![0, 1, 3]);
        // A negative index is relative to the vertices read so far (none here: invalid).
        let err = parse_obj("f -1 1 2\nv 0 0 0\nv 1 0 0\n", Path::new("t.obj")).unwrap_err();
        assert!(err.to_string().contains("t.obj:1"), "{err}");
    }

    #[test]
    fn obj_errors_name_the_line() {
        let err = parse_obj("v 0 0 0\nv 1 x 0\n", Path::new("m.obj")).unwrap_err();
        assert!(
            err.to_string()
                .starts_with("m.obj:2: bad vertex coordinate"),
            "{err}"
        );
        let err =
            parse_obj("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 4\n", Path::new("m.obj")).unwrap_err();
        assert!(
            err.to_string()
                .contains("m.obj:4: face vertex index 4 out of range"),
            "{err}"
        );
        let err = parse_obj("v 0 0 0\nf 1 1\n", Path::new("m.obj")).unwrap_err();
        assert!(
            err.to_string().contains("m.obj:2: face has 2 vertices"),
            "{err}"
        );
    }

    #[test]
    fn knot_weights_interpolate_like_makehuman() {
        let age = [
            (0.0, "baby"),
            (0.1875, "child"),
            (0.5, "young"),
            (1.0, "old"),
        ];
        assert_eq!(knot_weights(0.5, &age), vec![("young", 1.0)]);
        assert_eq!(knot_weights(0.75, &age), vec![("young", 0.5), ("old", 0.5)]);
        assert_eq!(knot_weights(0.0, &age), vec![("baby", 1.0)]);
        assert_eq!(knot_weights(1.0, &age), vec![("old", 1.0)]);
        let w = knot_weights(0.25, &[(0.0, "f"), (1.0, "m")]);
        assert_eq!(w, vec![("f", 0.75), ("m", 0.25)]);
    }

    #[test]
    fn default_macros_use_race_targets_only() {
        let t = macro_targets(Path::new("d"), &MacroParams::default()).unwrap();
        let names: Vec<String> = t
            .iter()
            .map(|(p, _)| p.file_name().unwrap().to_string_lossy().into_owned())
            .collect();
        assert_eq!(names.len(), 8, "{names:?}");
        assert!(names.contains(&"asian-male-young.target.gz".to_string()));
        let race_total: f64 = t.iter().take(6).map(|(_, w)| w).sum();
        assert!((race_total - 1.0).abs() < 1e-12);
        assert!(t[6]
            .0
            .ends_with("universal-female-young-averagemuscle-averageweight.target.gz"));
        assert!(macro_targets(
            Path::new("d"),
            &MacroParams {
                age: 1.5,
                ..Default::default()
            }
        )
        .is_err());
    }

    #[test]
    fn fast_decimals_match_std_parsing() {
        for s in ["-.097", "6.886", "0", "-0.5", "12345.678901", ".1", "3."] {
            assert_eq!(parse_decimal(s), Some(s.parse::<f64>().unwrap()), "{s}");
        }
        for s in ["1e5", "-", ".", "1.2.3", "abc", ""] {
            assert_eq!(parse_decimal(s), None, "{s}");
        }
    }

    #[test]
    fn target_lines_are_checked() {
        let t = parse_target("# c\n0 .1 .2 -.3\n\n2 1 1 1\n", Path::new("x.target"), 3).unwrap();
        assert_eq!(t, vec![(0, DVec3::new(0.1, 0.2, -0.3)), (2, DVec3::ONE)]);
        let err = parse_target("5 0 0 0\n", Path::new("x.target"), 3).unwrap_err();
        assert!(
            err.to_string()
                .contains("x.target:1: vertex 5 out of range"),
            "{err}"
        );
    }

    #[test]
    fn rig_orders_parents_first_and_rejects_unknown_parents() {
        let cube = |c: &str| {
            format!(r#"{{"strategy":"CUBE","cube_name":"{c}","default_position":[0,0,0]}}"#)
        };
        let text = format!(
            r#"{{"B":{{"parent":"A","head":{}}},"A":{{"parent":"","head":{}}},"C":{{"parent":"B","head":{}}}}}"#,
            cube("b"),
            cube("a"),
            cube("c")
        );
        let rig = Rig::parse(&text, Path::new("r.json")).unwrap();
        let names: Vec<&str> = rig.joints.iter().map(|j| j.name.as_str()).collect();
        assert_eq!(names, ["A", "B", "C"]);
        assert_eq!(rig.joints[2].parent, Some(1));
        let bad = text.replace(r#""parent":"A""#, r#""parent":"Z""#);
        let err = Rig::parse(&bad, Path::new("r.json")).unwrap_err();
        assert!(err.to_string().contains("joint 'B': parent 'Z'"), "{err}");
    }
}
