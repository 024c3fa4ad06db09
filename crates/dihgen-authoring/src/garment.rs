//! Procedural garments generated from the body of a shaped MakeHuman character, so that the
//! default cast can be dressed without third-party assets.
//!
//! Two constructions, both driven by the body's skin weights and refitted joints (never by
//! vertex indices of one mesh, so they work for every shape):
//! - offset shells (pullovers, trousers, shoes, the bodice of dresses and coats): the body
//!   triangles of a region (vertices classified by their dominant joints, cut by heights and
//!   limb parameters measured on the joints), moved out along the normals by an ease, draped
//!   (below the chest, the knee, ... the cross-section never narrows going down, so loose
//!   clothes hang instead of following the waist) and smoothed so they bridge concavities;
//! - swept surfaces (skirts, the lower part of dresses and coats, long hair): rings around a
//!   vertical axis from a waist (or nape) ring down to a hem, each ring enclosing the support
//!   function of the body (and of the garments worn under it) in its height slab, never
//!   narrower than the ring above, widened by an ease and a flare;
//! - hair caps: a spherical grid around the skull, over the directions a hair style covers.
//!
//! Every garment vertex is kept at least [`CLEARANCE`] outside the rest-pose body. Shell
//! vertices take the skin weights of their body vertex; skirt and coat hems blend the pelvis
//! and both thighs, so the hem stretches instead of tearing when the legs move.

use std::ops::Range;

use anyhow::{anyhow, ensure, Result};
use glam::{Vec2, Vec3};
use serde::{Deserialize, Serialize};

use dihgen_synth::character::{Character, SkinWeights};
use dihgen_types::rng::Rng;

use crate::cast::Sex;
use crate::makehuman::Built;

/// Mixed into a cast's seed for its outfit draws (independent of the shape draws).
pub(crate) const OUTFIT_SEED: u64 = 0x6761_726d_656e_7473;
/// Minimum distance (meters) of a garment vertex outside the rest-pose body.
pub(crate) const CLEARANCE: f32 = 0.002;
/// Most skin influences kept per garment vertex.
const MAX_INFLUENCES: usize = 8;
/// Vertical spacing (meters) of the rings of swept surfaces.
const RING_SPACING: f32 = 0.02;
/// Angular bins of the support functions of swept surfaces and drapes.
const SUPPORT_BINS: usize = 128;

/// Hair styles of [`Piece::Hair`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum HairStyle {
    /// Close to the skull, down to the ears and the nape.
    Short,
    /// Down to the chin all around (except the face).
    Bob,
    /// A bob plus a mass hanging down the back by `length`.
    Long,
}

/// One garment of an [`Outfit`], with its parameters.
///
/// Lengths along the legs are fractions of the leg, from the hip joint (0) to the ankle
/// joint (1; negative values are above the hip joint). Sleeves are fractions of the arm from
/// the shoulder joint (0, sleeveless) to the wrist (1). Eases, flares, soles, volumes are in
/// meters.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case")]
pub enum Piece {
    /// A skirt from the waist down to the hem at `length`, `flare` wider at the hem.
    Skirt { length: f32, ease: f32, flare: f32 },
    /// A bodice with sleeves down to `sleeve` and a skirt from the waist to `length`.
    Dress {
        length: f32,
        ease: f32,
        flare: f32,
        sleeve: f32,
    },
    /// A loose upper part with sleeves and a long, open skirt part from the waist down to
    /// `length`, flaring by `flare`; `open` is the angle (radians) of the front opening at the
    /// hem.
    Coat {
        length: f32,
        ease: f32,
        flare: f32,
        sleeve: f32,
        open: f32,
    },
    /// A top down to `length` with sleeves down to `sleeve`; `hang` in [0, 1] is how much it
    /// falls straight from the chest instead of following the waist.
    Pullover {
        length: f32,
        ease: f32,
        sleeve: f32,
        hang: f32,
    },
    /// Trousers from the waist down to `length`; `hang` in [0, 1] is how straight the legs
    /// fall from the knee.
    Trousers { length: f32, ease: f32, hang: f32 },
    /// Shoes with a flat `sole` and a shaft `shaft` meters above the ankle (boots).
    Shoes { sole: f32, shaft: f32, ease: f32 },
    /// Hair of a style, `volume` thick; `length` (meters below the neck joint) for long hair.
    Hair {
        style: HairStyle,
        volume: f32,
        length: f32,
    },
}

impl Piece {
    /// Short name of the garment kind (`skirt`, `coat`, `hair_long`, ...).
    pub fn name(&self) -> &'static str {
        match self {
            Piece::Skirt { .. } => "skirt",
            Piece::Dress { .. } => "dress",
            Piece::Coat { .. } => "coat",
            Piece::Pullover { .. } => "pullover",
            Piece::Trousers { .. } => "trousers",
            Piece::Shoes { .. } => "shoes",
            Piece::Hair { style, .. } => match style {
                HairStyle::Short => "hair_short",
                HairStyle::Bob => "hair_bob",
                HairStyle::Long => "hair_long",
            },
        }
    }

    /// Checks the parameters against their documented ranges.
    pub fn validate(&self) -> Result<()> {
        let name = self.name();
        let check = |field: &str, v: f32, lo: f32, hi: f32| -> Result<()> {
            ensure!(
                v.is_finite() && (lo..=hi).contains(&v),
                "garment '{name}': {field} = {v} is outside [{lo}, {hi}]"
            );
            Ok(())
        };
        match *self {
            Piece::Skirt {
                length,
                ease,
                flare,
            } => {
                check("length", length, 0.1, 1.0)?;
                check("ease", ease, 0.0, 0.1)?;
                check("flare", flare, 0.0, 0.4)
            }
            Piece::Dress {
                length,
                ease,
                flare,
                sleeve,
            } => {
                check("length", length, 0.1, 1.0)?;
                check("ease", ease, 0.0, 0.1)?;
                check("flare", flare, 0.0, 0.4)?;
                check("sleeve", sleeve, 0.0, 1.0)
            }
            Piece::Coat {
                length,
                ease,
                flare,
                sleeve,
                open,
            } => {
                check("length", length, 0.1, 1.0)?;
                check("ease", ease, 0.005, 0.12)?;
                check("flare", flare, 0.0, 0.4)?;
                check("sleeve", sleeve, 0.0, 1.0)?;
                check("open", open, 0.0, 2.0)
            }
            Piece::Pullover {
                length,
                ease,
                sleeve,
                hang,
            } => {
                check("length", length, -0.2, 0.1)?;
                check("ease", ease, 0.0, 0.1)?;
                check("sleeve", sleeve, 0.0, 1.0)?;
                check("hang", hang, 0.0, 1.0)
            }
            Piece::Trousers { length, ease, hang } => {
                check("length", length, 0.2, 1.0)?;
                check("ease", ease, 0.0, 0.08)?;
                check("hang", hang, 0.0, 1.0)
            }
            Piece::Shoes { sole, shaft, ease } => {
                check("sole", sole, 0.0, 0.06)?;
                check("shaft", shaft, 0.0, 0.4)?;
                check("ease", ease, 0.002, 0.03)
            }
            Piece::Hair { volume, length, .. } => {
                check("volume", volume, 0.003, 0.08)?;
                check("length", length, 0.0, 0.5)
            }
        }
    }

    /// Dressing order: shoes, trousers, skirts, tops, dresses, coats, hair (outer last).
    fn layer(&self) -> u8 {
        match self {
            Piece::Shoes { .. } => 0,
            Piece::Trousers { .. } => 1,
            Piece::Skirt { .. } => 2,
            Piece::Pullover { .. } => 3,
            Piece::Dress { .. } => 4,
            Piece::Coat { .. } => 5,
            Piece::Hair { .. } => 6,
        }
    }
}

/// What a character wears: its garments (dressed inner to outer, see [`dress`]).
#[derive(Debug, Clone, PartialEq, Default, Serialize, Deserialize)]
pub struct Outfit {
    pub pieces: Vec<Piece>,
    /// Hide the body triangles fully covered by shell garments (pullover, trousers, shoes):
    /// fewer triangles and no skin showing through where the garment is close.
    #[serde(default = "yes")]
    pub hide_covered: bool,
}

fn yes() -> bool {
    true
}

impl Outfit {
    /// The pieces' names, in dressing order.
    pub fn names(&self) -> Vec<String> {
        self.ordered()
            .iter()
            .map(|p| p.name().to_string())
            .collect()
    }

    fn ordered(&self) -> Vec<Piece> {
        let mut v = self.pieces.clone();
        v.sort_by_key(|p| p.layer());
        v
    }
}

/// Samples an outfit for a body of `sex` (the distribution of the default cast):
/// - women: a dress (30 %), a skirt (short or long, 30 %) or trousers (40 %) with a pullover
///   unless wearing a dress; men: trousers (88 %), a skirt (8 %) or a dress (4 %), with a
///   pullover likewise;
/// - a coat over it for 30 % of both sexes;
/// - shoes for 92 % (low shoes, or boots with a shaft for a third of them);
/// - hair: women long 45 %, bob 35 %, short 20 %; men short 70 %, bob 10 %, long 8 %, none
///   12 %;
/// - every ease, length, flare, sleeve and volume uniform in the ranges written below.
pub fn sample_outfit(sex: Sex, rng: &mut Rng) -> Outfit {
    let mut u = |lo: f64, hi: f64| rng.uniform(lo, hi) as f32;
    let mut pieces = Vec::new();
    let female = sex == Sex::Female;
    let lower = u(0.0, 1.0);
    let (dress_p, skirt_p) = if female { (0.3, 0.6) } else { (0.04, 0.12) };
    let wears_dress = lower < dress_p;
    if wears_dress {
        pieces.push(Piece::Dress {
            length: u(0.3, 0.9),
            ease: u(0.008, 0.025),
            flare: u(0.02, 0.2),
            sleeve: if u(0.0, 1.0) < 0.4 { 0.0 } else { u(0.2, 1.0) },
        });
    } else if lower < skirt_p {
        let short = u(0.0, 1.0) < 0.5;
        pieces.push(Piece::Skirt {
            length: if short { u(0.25, 0.45) } else { u(0.6, 0.95) },
            ease: u(0.008, 0.03),
            flare: u(0.02, 0.25),
        });
    } else {
        pieces.push(Piece::Trousers {
            length: u(0.8, 1.0),
            ease: u(0.006, 0.03),
            hang: u(0.0, 1.0),
        });
    }
    if !wears_dress {
        pieces.push(Piece::Pullover {
            length: u(-0.12, 0.05),
            ease: u(0.008, 0.035),
            sleeve: if u(0.0, 1.0) < 0.25 {
                u(0.15, 0.4)
            } else {
                u(0.8, 1.0)
            },
            hang: u(0.2, 1.0),
        });
    }
    if u(0.0, 1.0) < 0.3 {
        pieces.push(Piece::Coat {
            length: u(0.4, 0.9),
            ease: u(0.045, 0.07),
            flare: u(0.02, 0.15),
            sleeve: u(0.85, 1.0),
            open: u(0.0, 0.8),
        });
    }
    if u(0.0, 1.0) < 0.92 {
        let boots = u(0.0, 1.0) < 0.33;
        pieces.push(Piece::Shoes {
            sole: u(0.01, 0.03),
            shaft: if boots { u(0.08, 0.3) } else { u(0.0, 0.02) },
            ease: u(0.004, 0.012),
        });
    }
    let h = u(0.0, 1.0);
    let style = if female {
        Some(if h < 0.45 {
            HairStyle::Long
        } else if h < 0.8 {
            HairStyle::Bob
        } else {
            HairStyle::Short
        })
    } else if h < 0.7 {
        Some(HairStyle::Short)
    } else if h < 0.8 {
        Some(HairStyle::Bob)
    } else if h < 0.88 {
        Some(HairStyle::Long)
    } else {
        None
    };
    if let Some(style) = style {
        let volume = match style {
            HairStyle::Short => u(0.005, 0.02),
            _ => u(0.01, 0.04),
        };
        pieces.push(Piece::Hair {
            style,
            volume,
            length: if style == HairStyle::Long {
                u(0.1, 0.35)
            } else {
                0.0
            },
        });
    }
    Outfit {
        pieces,
        hide_covered: true,
    }
}

/// One generated garment: a triangle mesh in the body's rest-pose world frame, skinned to the
/// body's skeleton.
#[derive(Debug, Clone, PartialEq)]
pub(crate) struct GarmentMesh {
    /// The piece's name ([`Piece::name`]).
    pub name: String,
    pub positions: Vec<Vec3>,
    pub indices: Vec<u32>,
    /// Skin influences (joint, weight) of every vertex, normalized, largest first.
    pub influences: Vec<Vec<(u16, f32)>>,
    /// Body vertices (indices into the body character) fully covered by the garment.
    pub hides: Vec<u32>,
}

impl GarmentMesh {
    fn empty(name: &str) -> GarmentMesh {
        GarmentMesh {
            name: name.to_string(),
            positions: Vec::new(),
            indices: Vec::new(),
            influences: Vec::new(),
            hides: Vec::new(),
        }
    }

    fn append(&mut self, other: GarmentMesh) {
        let base = self.positions.len() as u32;
        self.positions.extend(other.positions);
        self.indices.extend(other.indices.iter().map(|i| i + base));
        self.influences.extend(other.influences);
        self.hides.extend(other.hides);
        self.hides.sort_unstable();
        self.hides.dedup();
    }

    /// Drops degenerate triangles and unused vertices (each remaining vertex then has a
    /// well-defined normal).
    fn compact(&mut self) {
        let mut keep_tris = Vec::with_capacity(self.indices.len());
        for t in self.indices.chunks_exact(3) {
            let p = |k: usize| self.positions[t[k] as usize];
            let area2 = (p(1) - p(0)).cross(p(2) - p(0)).length();
            if area2 > 1e-10 {
                keep_tris.extend_from_slice(t);
            }
        }
        let mut map = vec![u32::MAX; self.positions.len()];
        for &i in &keep_tris {
            map[i as usize] = 0;
        }
        let mut positions = Vec::new();
        let mut influences = Vec::new();
        for (i, m) in map.iter_mut().enumerate() {
            if *m == 0 {
                *m = positions.len() as u32;
                positions.push(self.positions[i]);
                influences.push(std::mem::take(&mut self.influences[i]));
            }
        }
        self.indices = keep_tris.iter().map(|&i| map[i as usize]).collect();
        self.positions = positions;
        self.influences = influences;
    }
}

fn to_skin_weights(influences: &[Vec<(u16, f32)>]) -> SkinWeights {
    let mut w = SkinWeights {
        offsets: vec![0],
        joints: Vec::new(),
        weights: Vec::new(),
    };
    for infl in influences {
        for &(j, x) in infl {
            w.joints.push(j);
            w.weights.push(x);
        }
        w.offsets.push(w.joints.len() as u32);
    }
    w
}

/// Normalized influences from (joint, weight) pairs: merged, largest first, at most
/// `MAX_INFLUENCES`.
fn normalize(pairs: &[(u16, f32)]) -> Vec<(u16, f32)> {
    let mut v: Vec<(u16, f32)> = Vec::with_capacity(pairs.len());
    for &(j, w) in pairs {
        if w <= 0.0 {
            continue;
        }
        match v.iter_mut().find(|e| e.0 == j) {
            Some(e) => e.1 += w,
            None => v.push((j, w)),
        }
    }
    v.sort_by(|a, b| b.1.total_cmp(&a.1).then(a.0.cmp(&b.0)));
    v.truncate(MAX_INFLUENCES);
    let total: f32 = v.iter().map(|e| e.1).sum();
    v.iter().map(|&(j, w)| (j, w / total)).collect()
}

/// A dressed character and where its garments are.
#[derive(Debug, Clone)]
pub struct Dressed {
    pub character: Character,
    /// Name and vertex range (in `character`) of each garment, in dressing order.
    pub garments: Vec<(String, Range<usize>)>,
    /// Height (meters) the whole character was lifted so that shoe soles stand on y = 0.
    pub lift: f32,
}

/// Dresses a built character in an outfit: generates the garments inner to outer (each outer
/// one enclosing those under it), hides covered body triangles when asked, appends the
/// skinned garments and lifts the character so that its lowest vertex is on y = 0.
pub fn dress(built: &Built, outfit: &Outfit) -> Result<Dressed> {
    let tailor = Tailor::new(built)?;
    let mut made: Vec<GarmentMesh> = Vec::new();
    for piece in outfit.ordered() {
        let g = tailor.make(&piece, &made)?;
        made.push(g);
    }
    let body = &built.character;
    let mut hidden = vec![false; body.positions.len()];
    if outfit.hide_covered {
        for g in &made {
            for &v in &g.hides {
                hidden[v as usize] = true;
            }
        }
    }
    let mut indices: Vec<u32> = body
        .indices
        .chunks_exact(3)
        .filter(|t| !t.iter().any(|&i| hidden[i as usize]))
        .flatten()
        .copied()
        .collect();
    let mut map = vec![u32::MAX; body.positions.len()];
    for &i in &indices {
        map[i as usize] = 0;
    }
    let mut positions = Vec::with_capacity(body.positions.len());
    let mut influences: Vec<Vec<(u16, f32)>> = Vec::with_capacity(body.positions.len());
    for (i, m) in map.iter_mut().enumerate() {
        if *m == 0 {
            *m = positions.len() as u32;
            positions.push(body.positions[i]);
            let (j, w) = body.weights.influences(i);
            influences.push(j.iter().copied().zip(w.iter().copied()).collect());
        }
    }
    indices.iter_mut().for_each(|i| *i = map[*i as usize]);
    let mut garments = Vec::with_capacity(made.len());
    for g in made {
        let base = positions.len() as u32;
        garments.push((
            g.name.clone(),
            positions.len()..positions.len() + g.positions.len(),
        ));
        positions.extend(&g.positions);
        influences.extend(g.influences);
        indices.extend(g.indices.iter().map(|i| i + base));
    }
    let (lift, skeleton, anchors) = crate::clothes::stand_on_floor(&mut positions, body);
    Ok(Dressed {
        character: Character {
            id: body.id.clone(),
            skeleton,
            positions,
            indices,
            weights: to_skin_weights(&influences),
            anchors,
        },
        garments,
        lift,
    })
}

/// Body regions, from the dominant joints of a vertex's skin weights.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Part {
    Torso,
    Neck,
    Head,
    Arm,
    Hand,
    Leg,
    Foot,
}

const PARTS: usize = 7;

/// The body part a joint of the CMU-named MakeHuman rig drives.
fn joint_part(name: &str) -> Option<Part> {
    Some(match name {
        "Hips" | "LHipJoint" | "RHipJoint" | "LowerBack" | "Spine" | "Spine1" | "LeftShoulder"
        | "RightShoulder" => Part::Torso,
        "Neck" | "Neck1" => Part::Neck,
        "Head" => Part::Head,
        "LeftArm" | "LeftForeArm" | "RightArm" | "RightForeArm" => Part::Arm,
        "LeftHand" | "LeftFingerBase" | "LeftHandFinger1" | "LThumb" | "RightHand"
        | "RightFingerBase" | "RightHandFinger1" | "RThumb" => Part::Hand,
        "LeftUpLeg" | "LeftLeg" | "RightUpLeg" | "RightLeg" => Part::Leg,
        "LeftFoot" | "LeftToeBase" | "RightFoot" | "RightToeBase" => Part::Foot,
        _ => return None,
    })
}

/// A joint the garments are measured on: index and rest-pose position.
#[derive(Debug, Clone, Copy)]
struct J {
    index: u16,
    pos: Vec3,
}

/// The joints garments are measured on, for one side or the centre.
#[derive(Debug, Clone, Copy)]
struct Joints {
    hips: J,
    lower_back: J,
    spine: J,
    spine1: J,
    neck: J,
    head: J,
    /// Left, right.
    arm: [J; 2],
    hand: [J; 2],
    up_leg: [J; 2],
    leg: [J; 2],
    foot: [J; 2],
}

/// Measures a built body once and generates garments for it.
pub(crate) struct Tailor<'a> {
    body: &'a Character,
    normals: Vec<Vec3>,
    part: Vec<Part>,
    /// Part of each skeleton joint.
    joint_parts: Vec<Part>,
    grid: DenseGrid,
    /// Body vertices sorted by height.
    by_y: Vec<u32>,
    /// Triangles incident to each body vertex.
    vertex_tris: Vec<Vec<u32>>,
    j: Joints,
    eye_y: f32,
    top_y: f32,
    /// Centre of the skull (centroid of the head vertices above the head joint).
    skull: Vec3,
}

impl<'a> Tailor<'a> {
    /// Classifies the body's vertices by their dominant joints and measures the joints.
    pub fn new(built: &'a Built) -> Result<Tailor<'a>> {
        let body = &built.character;
        let skel = &body.skeleton;
        let mut joint_parts = Vec::with_capacity(skel.joints.len());
        for j in &skel.joints {
            joint_parts.push(joint_part(&j.name).ok_or_else(|| {
                anyhow!(
                    "character '{}': joint '{}' is not a joint of the CMU-named MakeHuman rig, \
                     so no garment region is known for it",
                    body.id,
                    j.name
                )
            })?);
        }
        let get = |name: &str| -> Result<J> {
            let index = skel.joint_index(name).ok_or_else(|| {
                anyhow!(
                    "character '{}': garments need joint '{name}', which the skeleton lacks",
                    body.id
                )
            })?;
            Ok(J {
                index: index as u16,
                pos: skel.joints[index].bind_world.w_axis.truncate(),
            })
        };
        let j = Joints {
            hips: get("Hips")?,
            lower_back: get("LowerBack")?,
            spine: get("Spine")?,
            spine1: get("Spine1")?,
            neck: get("Neck")?,
            head: get("Head")?,
            arm: [get("LeftArm")?, get("RightArm")?],
            hand: [get("LeftHand")?, get("RightHand")?],
            up_leg: [get("LeftUpLeg")?, get("RightUpLeg")?],
            leg: [get("LeftLeg")?, get("RightLeg")?],
            foot: [get("LeftFoot")?, get("RightFoot")?],
        };
        let n = body.positions.len();
        ensure!(
            body.weights.len() == n,
            "character '{}': {} skin weight entries for {n} vertices",
            body.id,
            body.weights.len()
        );
        let mut part = Vec::with_capacity(n);
        for v in 0..n {
            let (js, ws) = body.weights.influences(v);
            let mut acc = [0.0f32; PARTS];
            for (&jj, &w) in js.iter().zip(ws) {
                let p = *joint_parts.get(jj as usize).ok_or_else(|| {
                    anyhow!(
                        "character '{}': vertex {v} is weighted to joint {jj}, out of range",
                        body.id
                    )
                })?;
                acc[p as usize] += w;
            }
            let best = (0..PARTS)
                .max_by(|&a, &b| acc[a].total_cmp(&acc[b]).then(b.cmp(&a)))
                .unwrap_or(0);
            part.push(
                [
                    Part::Torso,
                    Part::Neck,
                    Part::Head,
                    Part::Arm,
                    Part::Hand,
                    Part::Leg,
                    Part::Foot,
                ][best],
            );
        }
        let normals = crate::glb::vertex_normals(&body.positions, &body.indices)?;
        let grid = DenseGrid::new(&body.positions, 0.03);
        let mut by_y: Vec<u32> = (0..n as u32).collect();
        by_y.sort_by(|&a, &b| {
            body.positions[a as usize]
                .y
                .total_cmp(&body.positions[b as usize].y)
                .then(a.cmp(&b))
        });
        let mut vertex_tris = vec![Vec::new(); n];
        for (t, tri) in body.indices.chunks_exact(3).enumerate() {
            for &v in tri {
                vertex_tris[v as usize].push(t as u32);
            }
        }
        let anchor = |name: &str| -> Result<Vec3> {
            body.anchor(name).map(|a| a.bind_position).ok_or_else(|| {
                anyhow!(
                    "character '{}': garments need anchor '{name}', which it lacks",
                    body.id
                )
            })
        };
        let eye_y = (anchor("LeftEye")?.y + anchor("RightEye")?.y) / 2.0;
        let top_y = anchor("HeadTop")?.y;
        let (mut sum, mut count) = (Vec3::ZERO, 0);
        for (v, p) in body.positions.iter().enumerate() {
            if part[v] == Part::Head && p.y > j.head.pos.y {
                sum += *p;
                count += 1;
            }
        }
        ensure!(
            count > 0,
            "character '{}': no head vertices above the head joint",
            body.id
        );
        Ok(Tailor {
            body,
            normals,
            part,
            joint_parts,
            grid,
            by_y,
            vertex_tris,
            j,
            eye_y,
            top_y,
            skull: sum / count as f32,
        })
    }

    /// Generates one piece; `under` are the garments already worn (outer pieces enclose them).
    pub fn make(&self, piece: &Piece, under: &[GarmentMesh]) -> Result<GarmentMesh> {
        piece.validate()?;
        let name = piece.name();
        // Garments worn under this one, without their sleeves (a skirt or coat encloses the
        // torso and legs, not the arms).
        let under_points: Vec<Vec3> = under
            .iter()
            .flat_map(|g| g.positions.iter().zip(&g.influences))
            .filter(|(_, infl)| {
                infl.first().is_some_and(|&(j, _)| {
                    !matches!(
                        self.joint_parts.get(j as usize),
                        Some(Part::Arm | Part::Hand) | None
                    )
                })
            })
            .map(|(p, _)| *p)
            .collect();
        let mut g = match *piece {
            Piece::Skirt {
                length,
                ease,
                flare,
            } => self.skirt(
                name,
                self.waist_y(),
                length,
                ease,
                flare,
                0.0,
                &under_points,
            )?,
            Piece::Dress {
                length,
                ease,
                flare,
                sleeve,
            } => {
                let waist = self.waist_y();
                let mut g = self.top(name, waist - 0.04, ease, sleeve, 0.0, &under_points)?;
                g.append(self.skirt(name, waist, length, ease, flare, 0.0, &under_points)?);
                g
            }
            Piece::Coat {
                length,
                ease,
                flare,
                sleeve,
                open,
            } => {
                let waist = self.waist_y();
                let hem_top = self.j.up_leg[0].pos.y - 0.02;
                let mut g = self.top(name, hem_top, ease, sleeve, 0.85, &under_points)?;
                let bodice: Vec<Vec3> = g
                    .positions
                    .iter()
                    .zip(&g.influences)
                    .filter(|(_, infl)| {
                        infl.first().is_some_and(|&(j, _)| {
                            !matches!(self.joint_parts[j as usize], Part::Arm | Part::Hand)
                        })
                    })
                    .map(|(p, _)| *p)
                    .collect();
                let skirt = self.skirt(
                    name,
                    waist,
                    length,
                    ease * 0.6,
                    flare,
                    open,
                    &[under_points.as_slice(), bodice.as_slice()].concat(),
                )?;
                g.append(skirt);
                g
            }
            Piece::Pullover {
                length,
                ease,
                sleeve,
                hang,
            } => {
                let hem = self.leg_y(length);
                self.top(name, hem, ease, sleeve, hang, &under_points)?
            }
            Piece::Trousers { length, ease, hang } => {
                self.trousers(name, length, ease, hang, &under_points)?
            }
            Piece::Shoes { sole, shaft, ease } => self.shoes(name, sole, shaft, ease)?,
            Piece::Hair {
                style,
                volume,
                length,
            } => self.hair(name, style, volume, length)?,
        };
        g.compact();
        ensure!(
            !g.indices.is_empty(),
            "character '{}': garment '{name}' came out empty",
            self.body.id
        );
        Ok(g)
    }

    /// Height of the hip joints.
    fn hip_y(&self) -> f32 {
        (self.j.up_leg[0].pos.y + self.j.up_leg[1].pos.y) / 2.0
    }

    /// Hip joint to ankle joint height.
    fn leg_length(&self) -> f32 {
        self.hip_y() - (self.j.foot[0].pos.y + self.j.foot[1].pos.y) / 2.0
    }

    /// Height of a leg fraction (0 hip joint, 1 ankle joint).
    fn leg_y(&self, fraction: f32) -> f32 {
        self.hip_y() - fraction * self.leg_length()
    }

    /// Where skirts and trousers sit: a little above the lower-back joint.
    fn waist_y(&self) -> f32 {
        let lb = self.j.lower_back.pos.y;
        lb + 0.35 * (self.j.spine.pos.y - lb)
    }

    /// Signed distance of `p` outside the body (nearest vertex plane), with the vertex.
    fn depth(&self, p: Vec3) -> Option<(u32, f32)> {
        let pos = &self.body.positions;
        self.grid
            .nearest(pos, p, 0.03)
            .or_else(|| self.grid.nearest(pos, p, 0.1))
            .map(|i| (i, (p - pos[i as usize]).dot(self.normals[i as usize])))
    }

    /// Moves `p` out of the body along the body normals; if that fails (a crevice), towards
    /// `home` (a point known to be outside). Returns whether `p` ends outside.
    fn clear(&self, p: &mut Vec3, home: Option<Vec3>) -> bool {
        let start = *p;
        for _ in 0..6 {
            match self.depth(*p) {
                Some((i, d)) if d < CLEARANCE => {
                    *p += self.normals[i as usize] * (CLEARANCE - d + 1e-4);
                }
                _ => return true,
            }
        }
        if let Some(home) = home {
            // Largest step from `home` towards the original point that stays outside.
            let outside = |q: Vec3| self.depth(q).is_none_or(|(_, d)| d >= CLEARANCE);
            let (mut lo, mut hi) = (0.0f32, 1.0f32);
            for _ in 0..10 {
                let mid = (lo + hi) / 2.0;
                if outside(home + (start - home) * mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            *p = home + (start - home) * lo;
            return true;
        }
        false
    }

    /// Arm parameter of a point: 0 at the shoulder joint, 1 at the wrist.
    fn arm_t(&self, p: Vec3) -> f32 {
        let side = usize::from(p.x < 0.0);
        let (a, b) = (self.j.arm[side].pos, self.j.hand[side].pos);
        (p - a).dot(b - a) / (b - a).length_squared()
    }

    /// A top (pullover, bodice of a dress or coat): torso down to `hem_y`, sleeves to
    /// `sleeve`, neckline below the neck.
    fn top(
        &self,
        name: &str,
        hem_y: f32,
        ease: f32,
        sleeve: f32,
        hang: f32,
        under: &[Vec3],
    ) -> Result<GarmentMesh> {
        let pos = &self.body.positions;
        let neck_y = self.j.neck.pos.y;
        let lift = under_lift(self, under, ease);
        let mut include = vec![false; pos.len()];
        let mut offset = vec![0.0f32; pos.len()];
        let mut drape_sel = vec![false; pos.len()];
        for (v, p) in pos.iter().enumerate() {
            let (inc, e) = match self.part[v] {
                Part::Torso | Part::Leg => (p.y >= hem_y && p.y <= neck_y, ease),
                Part::Arm => {
                    let t = self.arm_t(*p);
                    (
                        t <= sleeve && sleeve > 0.02,
                        ease * (1.0 - 0.4 * t.clamp(0.0, 1.0)),
                    )
                }
                _ => (false, 0.0),
            };
            if inc {
                include[v] = true;
                // Closer at the neckline.
                let collar = ((neck_y - p.y) / 0.08).clamp(0.0, 1.0);
                offset[v] = e * (0.35 + 0.65 * collar) + lift;
                drape_sel[v] = self.part[v] != Part::Arm;
            }
        }
        let top_axis = Vec3::new(self.j.spine1.pos.x, self.j.spine1.pos.y - 0.04, 0.0);
        let drape = Drape {
            top: top_axis,
            bottom: Vec3::new(top_axis.x, hem_y - 0.1, 0.0),
            amount: hang,
            select: drape_sel,
        };
        self.shell(ShellSpec {
            name,
            include,
            offset,
            drapes: if hang > 0.0 { vec![drape] } else { vec![] },
            smooth: 8,
            keep: 0.5,
            sole: None,
            avoid: under,
        })
    }

    fn trousers(
        &self,
        name: &str,
        length: f32,
        ease: f32,
        hang: f32,
        under: &[Vec3],
    ) -> Result<GarmentMesh> {
        let pos = &self.body.positions;
        let waist = self.waist_y();
        let hip = self.hip_y();
        let hem = self.leg_y(length);
        let lift = under_lift(self, under, ease);
        let mut include = vec![false; pos.len()];
        let mut offset = vec![0.0f32; pos.len()];
        let mut select = [vec![false; pos.len()], vec![false; pos.len()]];
        for (v, p) in pos.iter().enumerate() {
            let inc = match self.part[v] {
                Part::Torso => p.y <= waist,
                Part::Leg | Part::Foot => p.y >= hem && p.y <= waist,
                _ => false,
            };
            if inc {
                include[v] = true;
                let band = ((waist - p.y) / (waist - hip).max(0.02)).clamp(0.0, 1.0);
                offset[v] = ease * (0.3 + 0.7 * band) + lift;
                if self.part[v] != Part::Torso {
                    select[usize::from(p.x < 0.0)][v] = true;
                }
            }
        }
        let mut drapes = Vec::new();
        if hang > 0.0 {
            for (side, sel) in select.into_iter().enumerate() {
                drapes.push(Drape {
                    top: self.j.leg[side].pos,
                    bottom: self.j.foot[side].pos,
                    amount: hang,
                    select: sel,
                });
            }
        }
        self.shell(ShellSpec {
            name,
            include,
            offset,
            drapes,
            smooth: 6,
            keep: 0.5,
            sole: None,
            avoid: under,
        })
    }

    fn shoes(&self, name: &str, sole: f32, shaft: f32, ease: f32) -> Result<GarmentMesh> {
        let pos = &self.body.positions;
        let ankle = (self.j.foot[0].pos.y + self.j.foot[1].pos.y) / 2.0;
        let mut include = vec![false; pos.len()];
        let mut offset = vec![0.0f32; pos.len()];
        for (v, p) in pos.iter().enumerate() {
            let inc = match self.part[v] {
                Part::Foot => p.y <= ankle + 0.02 + shaft,
                Part::Leg => p.y <= ankle + shaft,
                _ => false,
            };
            if inc {
                include[v] = true;
                // Roomier at the toes.
                let toe = self.normals[v].z.max(0.0);
                offset[v] = ease * (1.0 + toe);
            }
        }
        self.shell(ShellSpec {
            name,
            include,
            offset,
            drapes: Vec::new(),
            smooth: 3,
            keep: 0.8,
            sole: Some((0.03, -sole)),
            avoid: &[],
        })
    }

    /// A swept skirt from `top_y` down to the leg fraction `length`.
    #[allow(clippy::too_many_arguments)]
    fn skirt(
        &self,
        name: &str,
        top_y: f32,
        length: f32,
        ease: f32,
        flare: f32,
        open: f32,
        under: &[Vec3],
    ) -> Result<GarmentMesh> {
        let hip = self.hip_y();
        let hem = self.leg_y(length).min(top_y - 0.05);
        let rings = (((top_y - hem) / RING_SPACING).ceil() as usize).max(2) + 1;
        let levels: Vec<f32> = (0..rings)
            .map(|k| top_y - (top_y - hem) * k as f32 / (rings - 1) as f32)
            .collect();
        let hips_c = Vec2::new(self.j.hips.pos.x, self.j.hips.pos.z);
        let centres: Vec<Vec2> = levels
            .iter()
            .map(|&y| {
                if y >= hip {
                    hips_c
                } else {
                    let l = self.leg_axis(0, y);
                    let r = self.leg_axis(1, y);
                    let mid = Vec2::new((l.x + r.x) / 2.0, (l.z + r.z) / 2.0);
                    let s = ((hip - y) / 0.1).clamp(0.0, 1.0);
                    hips_c.lerp(mid, s)
                }
            })
            .collect();
        let extra: Vec<f32> = levels
            .iter()
            .map(|&y| {
                let to_hip = ((top_y - y) / (top_y - hip).max(0.02)).clamp(0.0, 1.0);
                let below = ((hip - y) / (hip - hem).max(0.02)).clamp(0.0, 1.0);
                0.004 + (ease - 0.004).max(0.0) * to_hip + flare * below.powf(1.2)
            })
            .collect();
        let gaps: Vec<f32> = levels
            .iter()
            .map(|&y| open * ((hip - y) / (hip - hem).max(0.02)).clamp(0.0, 1.0))
            .collect();
        let mut parts = [false; PARTS];
        parts[Part::Torso as usize] = true;
        parts[Part::Leg as usize] = true;
        let half_hips = (self.j.up_leg[0].pos.x - self.j.up_leg[1].pos.x).abs() / 2.0;
        let j = self.j;
        let lb = j.lower_back.pos.y;
        let weights = |p: Vec3| -> Vec<(u16, f32)> {
            if p.y >= hip {
                let a = 0.7 * smoothstep(((p.y - hip) / (lb - hip + 0.05).max(0.02)).min(1.0));
                normalize(&[(j.hips.index, 1.0 - a), (j.lower_back.index, a)])
            } else {
                let tau = 0.9 * smoothstep(((hip - p.y) / (0.35 * self.leg_length())).min(1.0));
                let s = smoothstep((0.5 + p.x / (1.2 * half_hips)).clamp(0.0, 1.0));
                normalize(&[
                    (j.hips.index, 1.0 - tau),
                    (j.up_leg[0].index, tau * s),
                    (j.up_leg[1].index, tau * (1.0 - s)),
                ])
            }
        };
        self.sweep(SweepSpec {
            name,
            levels,
            centres,
            extra,
            gaps,
            gap_at: 0.0,
            samples: 72,
            parts,
            under,
            weights: &weights,
        })
    }

    /// Point of the leg axis (hip → knee → ankle joints) of `side` at height `y`.
    fn leg_axis(&self, side: usize, y: f32) -> Vec3 {
        let (a, b, c) = (
            self.j.up_leg[side].pos,
            self.j.leg[side].pos,
            self.j.foot[side].pos,
        );
        if y >= b.y {
            a.lerp(b, ((a.y - y) / (a.y - b.y)).clamp(0.0, 1.0))
        } else {
            b.lerp(c, ((b.y - y) / (b.y - c.y)).clamp(0.0, 1.0))
        }
    }

    #[allow(clippy::needless_range_loop)]
    fn hair(&self, name: &str, style: HairStyle, volume: f32, length: f32) -> Result<GarmentMesh> {
        let c = self.skull;
        let pos = &self.body.positions;
        // Skull and neck vertices, relative to the centre.
        let pts: Vec<(Vec3, f32)> = pos
            .iter()
            .enumerate()
            .filter(|(v, p)| {
                matches!(self.part[*v], Part::Head | Part::Neck) && p.y > self.j.neck.pos.y
            })
            .map(|(_, p)| {
                let d = *p - c;
                (d.normalize_or_zero(), d.length())
            })
            .collect();
        let eye = self.eye_y;
        let front_line = eye + 0.5 * (self.top_y - eye);
        let chin = eye - 0.085;
        let (side_line, back_line) = match style {
            HairStyle::Short => (eye + 0.005, self.j.head.pos.y - 0.01),
            HairStyle::Bob | HairStyle::Long => (chin, chin),
        };
        // Hairline height by azimuth (0 = front).
        let hairline = |theta: f32| -> f32 {
            let a = theta.abs();
            let f = std::f32::consts::FRAC_PI_6;
            let s = std::f32::consts::FRAC_PI_2;
            if a <= f {
                front_line
            } else if a <= s {
                let t = smoothstep((a - f) / (s - f));
                front_line + (side_line - front_line) * t
            } else {
                let t = smoothstep((a - s) / (std::f32::consts::PI - s));
                side_line + (back_line - side_line) * t
            }
        };
        let n_az = 48usize;
        let n_el = 22usize;
        let el_min = -1.05f32;
        let cone = 0.16f32.cos();
        let radius = |u: Vec3| -> Option<f32> {
            pts.iter()
                .filter(|(d, _)| d.dot(u) >= cone)
                .map(|(_, r)| *r)
                .max_by(f32::total_cmp)
        };
        let head_w = vec![(self.j.head.index, 1.0f32)];
        let mut g = GarmentMesh::empty(name);
        // Pole, then rings of elevation from the top down.
        let up = Vec3::Y;
        let r_top = radius(up).unwrap_or(self.top_y - c.y);
        g.positions.push(c + up * (r_top + volume));
        g.influences.push(head_w.clone());
        let mut grid: Vec<Vec<Option<u32>>> = Vec::with_capacity(n_el);
        for e in 0..n_el {
            let el = std::f32::consts::FRAC_PI_2
                - (std::f32::consts::FRAC_PI_2 - el_min) * (e + 1) as f32 / n_el as f32;
            let mut row = Vec::with_capacity(n_az);
            for a in 0..n_az {
                let theta = std::f32::consts::TAU * a as f32 / n_az as f32;
                let theta_s = if theta > std::f32::consts::PI {
                    theta - std::f32::consts::TAU
                } else {
                    theta
                };
                let u = Vec3::new(el.cos() * theta.sin(), el.sin(), el.cos() * theta.cos());
                let Some(r) = radius(u) else {
                    row.push(None);
                    continue;
                };
                let q = c + u * r;
                let line = hairline(theta_s);
                if q.y < line {
                    row.push(None);
                    continue;
                }
                // Thin at the hairline.
                let thick = volume * (0.3 + 0.7 * ((q.y - line) / 0.04).clamp(0.0, 1.0));
                let mut p = c + u * (r + thick);
                self.clear(&mut p, None);
                row.push(Some(g.positions.len() as u32));
                g.positions.push(p);
                g.influences.push(head_w.clone());
            }
            grid.push(row);
        }
        for a in 0..n_az {
            let b = (a + 1) % n_az;
            if let (Some(x), Some(y)) = (grid[0][a], grid[0][b]) {
                g.indices.extend([0, y, x]);
            }
        }
        for e in 0..n_el - 1 {
            for a in 0..n_az {
                let b = (a + 1) % n_az;
                quad(
                    &mut g.indices,
                    [grid[e][a], grid[e][b], grid[e + 1][b], grid[e + 1][a]],
                );
            }
        }
        orient_outward(&mut g, c);
        if style == HairStyle::Long && length > 0.0 {
            let top_y = chin + 0.03;
            let bottom = self.j.neck.pos.y - length;
            let rings = (((top_y - bottom) / RING_SPACING).ceil() as usize).max(2) + 1;
            let levels: Vec<f32> = (0..rings)
                .map(|k| top_y - (top_y - bottom) * k as f32 / (rings - 1) as f32)
                .collect();
            let centre = Vec2::new(c.x, c.z);
            let mut parts = [false; PARTS];
            parts[Part::Torso as usize] = true;
            parts[Part::Neck as usize] = true;
            parts[Part::Head as usize] = true;
            let j = self.j;
            let weights = |p: Vec3| -> Vec<(u16, f32)> {
                let h = smoothstep(
                    ((p.y - j.neck.pos.y) / (j.head.pos.y - j.neck.pos.y)).clamp(0.0, 1.0),
                );
                let s = smoothstep(((j.neck.pos.y - p.y) / 0.12).clamp(0.0, 1.0));
                normalize(&[
                    (j.head.index, h),
                    (j.neck.index, (1.0 - h) * (1.0 - s)),
                    (j.spine1.index, (1.0 - h) * s),
                ])
            };
            let curtain = self.sweep(SweepSpec {
                name,
                levels: levels.clone(),
                centres: vec![centre; levels.len()],
                extra: levels
                    .iter()
                    .map(|&y| {
                        volume * (1.0 - 0.5 * ((top_y - y) / (top_y - bottom)).clamp(0.0, 1.0))
                    })
                    .collect(),
                // Only the back: a gap of 200 degrees around the front.
                gaps: vec![3.5; levels.len()],
                gap_at: 0.0,
                samples: 36,
                parts,
                under: &[],
                weights: &weights,
            })?;
            g.append(curtain);
        }
        Ok(g)
    }

    /// An offset shell over a body region.
    #[allow(clippy::needless_range_loop)]
    fn shell(&self, spec: ShellSpec) -> Result<GarmentMesh> {
        let body = self.body;
        let pos = &body.positions;
        let inc = &spec.include;
        let mut local = vec![u32::MAX; pos.len()];
        let mut verts: Vec<u32> = Vec::new();
        let mut tris: Vec<u32> = Vec::new();
        let mut tri_in = vec![false; body.indices.len() / 3];
        for (t, tri) in body.indices.chunks_exact(3).enumerate() {
            if tri.iter().all(|&v| inc[v as usize]) {
                tri_in[t] = true;
                tris.extend_from_slice(tri);
            }
        }
        ensure!(
            !tris.is_empty(),
            "character '{}': garment '{}' covers no body triangle",
            body.id,
            spec.name
        );
        for &v in &tris {
            local[v as usize] = 0;
        }
        for (v, l) in local.iter_mut().enumerate() {
            if *l == 0 {
                *l = verts.len() as u32;
                verts.push(v as u32);
            }
        }
        let n = verts.len();
        let indices: Vec<u32> = tris.iter().map(|&v| local[v as usize]).collect();
        // Neighbours and boundary (edges of one triangle).
        let mut edges: Vec<(u32, u32)> = Vec::with_capacity(indices.len());
        for t in indices.chunks_exact(3) {
            for k in 0..3 {
                let (a, b) = (t[k], t[(k + 1) % 3]);
                edges.push((a.min(b), a.max(b)));
            }
        }
        edges.sort_unstable();
        let mut boundary = vec![false; n];
        let mut neigh: Vec<Vec<u32>> = vec![Vec::new(); n];
        let mut i = 0;
        while i < edges.len() {
            let mut k = i;
            while k < edges.len() && edges[k] == edges[i] {
                k += 1;
            }
            let (a, b) = edges[i];
            if k - i == 1 {
                boundary[a as usize] = true;
                boundary[b as usize] = true;
            }
            neigh[a as usize].push(b);
            neigh[b as usize].push(a);
            i = k;
        }
        let home: Vec<Vec3> = verts.iter().map(|&v| pos[v as usize]).collect();
        let normal: Vec<Vec3> = verts.iter().map(|&v| self.normals[v as usize]).collect();
        let off: Vec<f32> = verts.iter().map(|&v| spec.offset[v as usize]).collect();
        let mut p: Vec<Vec3> = (0..n).map(|i| home[i] + normal[i] * off[i]).collect();
        for d in &spec.drapes {
            let sel: Vec<bool> = verts.iter().map(|&v| d.select[v as usize]).collect();
            drape(&mut p, &sel, d);
        }
        for _ in 0..spec.smooth {
            let prev = p.clone();
            for i in 0..n {
                if boundary[i] || neigh[i].is_empty() {
                    continue;
                }
                let avg = neigh[i].iter().map(|&k| prev[k as usize]).sum::<Vec3>()
                    / neigh[i].len() as f32;
                let mut q = prev[i] + (avg - prev[i]) * 0.6;
                let out = (q - home[i]).dot(normal[i]);
                let min = off[i] * spec.keep;
                if out < min {
                    q += normal[i] * (min - out);
                }
                p[i] = q;
            }
        }
        if let Some((below, y)) = spec.sole {
            let floor = home.iter().map(|h| h.y).fold(f32::INFINITY, f32::min);
            for i in 0..n {
                if home[i].y < floor + below && normal[i].y < -0.35 {
                    p[i].y = y.min(p[i].y);
                }
            }
        }
        for i in 0..n {
            let mut q = p[i];
            self.clear(&mut q, Some(home[i] + normal[i] * CLEARANCE));
            p[i] = q;
        }
        if !spec.avoid.is_empty() {
            // Stay outside the garments worn under this one.
            let under = PointGrid::new(spec.avoid, 0.03);
            for i in 0..n {
                if let Some(q) = under.nearest(p[i], 0.03) {
                    let gap = (p[i] - home[i]).dot(normal[i]) - (q - home[i]).dot(normal[i]);
                    if gap < 0.004 && (q - p[i]).length() < 0.03 {
                        p[i] += normal[i] * (0.004 - gap);
                    }
                }
            }
        }
        // Covered body vertices: away from the shell boundary, all triangles in the shell.
        let mut near_edge = boundary.clone();
        for (i, b) in boundary.iter().enumerate() {
            if *b {
                for &k in &neigh[i] {
                    near_edge[k as usize] = true;
                }
            }
        }
        let hides = (0..n)
            .filter(|&i| {
                !near_edge[i]
                    && self.vertex_tris[verts[i] as usize]
                        .iter()
                        .all(|&t| tri_in[t as usize])
            })
            .map(|i| verts[i])
            .collect();
        let influences = verts
            .iter()
            .map(|&v| {
                let (j, w) = body.weights.influences(v as usize);
                j.iter().copied().zip(w.iter().copied()).collect()
            })
            .collect();
        Ok(GarmentMesh {
            name: spec.name.to_string(),
            positions: p,
            indices,
            influences,
            hides,
        })
    }

    /// A swept surface of rings around vertical axes.
    #[allow(clippy::needless_range_loop)]
    fn sweep(&self, spec: SweepSpec) -> Result<GarmentMesh> {
        let pos = &self.body.positions;
        let nl = spec.levels.len();
        ensure!(nl >= 2, "garment '{}': fewer than two rings", spec.name);
        let bins = SUPPORT_BINS;
        let dirs: Vec<Vec2> = (0..bins)
            .map(|b| {
                let t = std::f32::consts::TAU * b as f32 / bins as f32;
                Vec2::new(t.sin(), t.cos())
            })
            .collect();
        let mut under_sorted: Vec<Vec3> = spec.under.to_vec();
        under_sorted.sort_by(|a, b| a.y.total_cmp(&b.y).then(a.x.total_cmp(&b.x)));
        let mut support = vec![vec![0.0f32; bins]; nl];
        for k in 0..nl {
            let y = spec.levels[k];
            let spacing = if k + 1 < nl {
                spec.levels[k] - spec.levels[k + 1]
            } else {
                spec.levels[k - 1] - spec.levels[k]
            };
            let (lo, hi) = (y - 0.75 * spacing, y + 0.75 * spacing);
            let c = spec.centres[k];
            let h = &mut support[k];
            let mut add = |q: Vec3| {
                let d = Vec2::new(q.x, q.z) - c;
                for (b, u) in dirs.iter().enumerate() {
                    h[b] = h[b].max(d.dot(*u));
                }
            };
            let start = self.by_y.partition_point(|&v| pos[v as usize].y < lo);
            for &v in &self.by_y[start..] {
                let q = pos[v as usize];
                if q.y > hi {
                    break;
                }
                if spec.parts[self.part[v as usize] as usize] {
                    add(q);
                }
            }
            let start = under_sorted.partition_point(|q| q.y < lo);
            for q in &under_sorted[start..] {
                if q.y > hi {
                    break;
                }
                add(*q);
            }
            if k > 0 {
                for b in 0..bins {
                    support[k][b] = support[k][b].max(support[k - 1][b]);
                }
            }
        }
        let sample = |k: usize, theta: f32| -> f32 {
            let x = theta.rem_euclid(std::f32::consts::TAU) / std::f32::consts::TAU * bins as f32;
            let b0 = x.floor() as usize % bins;
            let b1 = (b0 + 1) % bins;
            let f = x - x.floor();
            support[k][b0] * (1.0 - f) + support[k][b1] * f
        };
        let ns = spec.samples;
        let closed = spec.gaps.iter().all(|&g| g <= 1e-4);
        let mut g = GarmentMesh::empty(spec.name);
        for k in 0..nl {
            let y = spec.levels[k];
            let c = spec.centres[k];
            let gap = spec.gaps[k];
            for s in 0..ns {
                let theta = if closed {
                    std::f32::consts::TAU * s as f32 / ns as f32
                } else {
                    spec.gap_at
                        + gap / 2.0
                        + (std::f32::consts::TAU - gap) * s as f32 / (ns - 1) as f32
                };
                let r = sample(k, theta).max(0.02) + spec.extra[k];
                let u = Vec2::new(theta.sin(), theta.cos());
                let mut p = Vec3::new(c.x + u.x * r, y, c.y + u.y * r);
                self.clear(&mut p, None);
                g.influences.push((spec.weights)(p));
                g.positions.push(p);
            }
        }
        let cols = if closed { ns } else { ns - 1 };
        for k in 0..nl - 1 {
            for s in 0..cols {
                let s1 = (s + 1) % ns;
                let at = |k: usize, s: usize| Some((k * ns + s) as u32);
                quad(
                    &mut g.indices,
                    [at(k, s), at(k, s1), at(k + 1, s1), at(k + 1, s)],
                );
            }
        }
        let mid = spec.centres[nl / 2];
        orient_outward_axis(&mut g, mid);
        Ok(g)
    }
}

/// Extra offset so that a garment goes over the garments under it (their largest offset from
/// the body, estimated from a sample of their vertices).
fn under_lift(t: &Tailor, under: &[Vec3], ease: f32) -> f32 {
    let step = (under.len() / 400).max(1);
    let thick = under
        .iter()
        .step_by(step)
        .filter_map(|p| t.depth(*p).map(|(_, d)| d))
        .filter(|d| *d < 0.1)
        .fold(0.0f32, f32::max);
    (thick + 0.006 - ease).max(0.0) * 0.5
}

/// Makes a swept mesh face away from the vertical axis through `axis` (x, z).
fn orient_outward_axis(g: &mut GarmentMesh, axis: Vec2) {
    let mut score = 0.0f32;
    for t in g.indices.chunks_exact(3) {
        let p = |k: usize| g.positions[t[k] as usize];
        let n = (p(1) - p(0)).cross(p(2) - p(0));
        let c = (p(0) + p(1) + p(2)) / 3.0;
        score += n.dot(Vec3::new(c.x - axis.x, 0.0, c.z - axis.y));
    }
    if score < 0.0 {
        g.indices.chunks_exact_mut(3).for_each(|t| t.swap(1, 2));
    }
}

/// Makes a closed-ish mesh face away from `centre`.
fn orient_outward(g: &mut GarmentMesh, centre: Vec3) {
    let mut score = 0.0f32;
    for t in g.indices.chunks_exact(3) {
        let p = |k: usize| g.positions[t[k] as usize];
        let n = (p(1) - p(0)).cross(p(2) - p(0));
        score += n.dot((p(0) + p(1) + p(2)) / 3.0 - centre);
    }
    if score < 0.0 {
        g.indices.chunks_exact_mut(3).for_each(|t| t.swap(1, 2));
    }
}

/// Two triangles of a quad whose corners all exist (one when a corner is missing).
fn quad(out: &mut Vec<u32>, c: [Option<u32>; 4]) {
    match c {
        [Some(a), Some(b), Some(x), Some(d)] => out.extend([a, b, x, a, x, d]),
        [Some(a), Some(b), Some(x), None] => out.extend([a, b, x]),
        [Some(a), None, Some(x), Some(d)] => out.extend([a, x, d]),
        [Some(a), Some(b), None, Some(d)] => out.extend([a, b, d]),
        [None, Some(b), Some(x), Some(d)] => out.extend([b, x, d]),
        _ => {}
    }
}

fn smoothstep(x: f32) -> f32 {
    let x = x.clamp(0.0, 1.0);
    x * x * (3.0 - 2.0 * x)
}

/// Inputs of [`Tailor::shell`].
struct ShellSpec<'s> {
    name: &'s str,
    /// Per body vertex: part of the garment.
    include: Vec<bool>,
    /// Per body vertex: offset along the normal (meters).
    offset: Vec<f32>,
    drapes: Vec<Drape>,
    /// Smoothing iterations.
    smooth: usize,
    /// Fraction of the offset kept at least while smoothing.
    keep: f32,
    /// Flat sole: vertices within `.0` of the lowest and facing down go to y = `.1`.
    sole: Option<(f32, f32)>,
    /// Vertices of garments worn under this one.
    avoid: &'s [Vec3],
}

/// Hanging cloth: along an axis from `top` to `bottom`, the selected vertices below `top` are
/// moved out so that the cross-section never narrows going down (by `amount` of the widest
/// radius above, per angular bin).
struct Drape {
    top: Vec3,
    bottom: Vec3,
    amount: f32,
    /// Per body vertex.
    select: Vec<bool>,
}

fn drape(p: &mut [Vec3], select: &[bool], d: &Drape) {
    let axis = d.bottom - d.top;
    let len = axis.length();
    if len < 1e-4 {
        return;
    }
    let dir = axis / len;
    let e1 = (Vec3::Z - dir * dir.z).normalize();
    let e2 = dir.cross(e1);
    let mut items: Vec<(f32, usize)> = (0..p.len())
        .filter(|&i| select[i])
        .map(|i| ((p[i] - d.top).dot(dir), i))
        .filter(|(t, _)| *t >= 0.0)
        .collect();
    items.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
    let bins = SUPPORT_BINS / 2;
    let mut run = vec![0.0f32; bins];
    for (t, i) in items {
        let rel = p[i] - d.top - dir * t;
        let (x, y) = (rel.dot(e1), rel.dot(e2));
        let r = (x * x + y * y).sqrt();
        if r < 1e-6 {
            continue;
        }
        let a = y.atan2(x).rem_euclid(std::f32::consts::TAU);
        let b = ((a / std::f32::consts::TAU * bins as f32) as usize).min(bins - 1);
        let want = run[b] * d.amount;
        let r_new = r.max(want);
        if r_new > r {
            p[i] = d.top + dir * t + rel * (r_new / r);
        }
        run[b] = run[b].max(r_new);
    }
}

/// Inputs of [`Tailor::sweep`].
struct SweepSpec<'s> {
    name: &'s str,
    /// Ring heights, top first.
    levels: Vec<f32>,
    /// Axis (x, z) of each ring.
    centres: Vec<Vec2>,
    /// Radius added to the support of each ring (ease, flare).
    extra: Vec<f32>,
    /// Angular opening (radians) of each ring around `gap_at`; all zero for closed rings.
    gaps: Vec<f32>,
    /// Azimuth of the opening (0 = front, +Z).
    gap_at: f32,
    samples: usize,
    /// Body parts the rings enclose.
    parts: [bool; PARTS],
    /// Points of garments the rings also enclose.
    under: &'s [Vec3],
    weights: &'s dyn Fn(Vec3) -> Vec<(u16, f32)>,
}

/// Nearest-vertex queries over the body (a dense uniform grid over its bounding box).
struct DenseGrid {
    origin: Vec3,
    cell: f32,
    dims: [i32; 3],
    /// Per cell (x fastest), the range of `items` holding its vertices.
    starts: Vec<u32>,
    items: Vec<u32>,
}

impl DenseGrid {
    fn new(points: &[Vec3], cell: f32) -> DenseGrid {
        let lo = points.iter().fold(Vec3::INFINITY, |a, p| a.min(*p));
        let hi = points.iter().fold(Vec3::NEG_INFINITY, |a, p| a.max(*p));
        let (lo, hi) = if points.is_empty() {
            (Vec3::ZERO, Vec3::ZERO)
        } else {
            (lo, hi)
        };
        let size = ((hi - lo) / cell).floor();
        let dims = [size.x as i32 + 1, size.y as i32 + 1, size.z as i32 + 1];
        let mut g = DenseGrid {
            origin: lo,
            cell,
            dims,
            starts: Vec::new(),
            items: Vec::new(),
        };
        let cells = (dims[0] * dims[1] * dims[2]) as usize;
        let mut count = vec![0u32; cells + 1];
        let keys: Vec<usize> = points.iter().map(|p| g.index(g.key(*p))).collect();
        for &k in &keys {
            count[k + 1] += 1;
        }
        for i in 0..cells {
            count[i + 1] += count[i];
        }
        let mut fill = count.clone();
        let mut items = vec![0u32; points.len()];
        for (v, &k) in keys.iter().enumerate() {
            items[fill[k] as usize] = v as u32;
            fill[k] += 1;
        }
        g.starts = count;
        g.items = items;
        g
    }

    fn key(&self, p: Vec3) -> [i32; 3] {
        let k = ((p - self.origin) / self.cell).floor();
        [k.x as i32, k.y as i32, k.z as i32]
    }

    fn index(&self, k: [i32; 3]) -> usize {
        let c = |i: usize| k[i].clamp(0, self.dims[i] - 1) as usize;
        c(0) + self.dims[0] as usize * (c(1) + self.dims[1] as usize * c(2))
    }

    /// The nearest point within `radius` of `p` (ties: the lower index).
    fn nearest(&self, points: &[Vec3], p: Vec3, radius: f32) -> Option<u32> {
        let r = (radius / self.cell).ceil() as i32;
        let k = self.key(p);
        let mut best: Option<(f32, u32)> = None;
        for z in (k[2] - r).max(0)..=(k[2] + r).min(self.dims[2] - 1) {
            for y in (k[1] - r).max(0)..=(k[1] + r).min(self.dims[1] - 1) {
                for x in (k[0] - r).max(0)..=(k[0] + r).min(self.dims[0] - 1) {
                    let c = self.index([x, y, z]);
                    for &i in &self.items[self.starts[c] as usize..self.starts[c + 1] as usize] {
                        let d = points[i as usize].distance_squared(p);
                        if d <= radius * radius
                            && best.is_none_or(|b| d < b.0 || (d == b.0 && i < b.1))
                        {
                            best = Some((d, i));
                        }
                    }
                }
            }
        }
        best.map(|b| b.1)
    }
}

/// Nearest-point queries over a point set (uniform grid).
struct PointGrid {
    cell: f32,
    keys: Vec<((i32, i32, i32), u32)>,
    points: Vec<Vec3>,
}

impl PointGrid {
    fn new(points: &[Vec3], cell: f32) -> PointGrid {
        let mut keys: Vec<((i32, i32, i32), u32)> = points
            .iter()
            .enumerate()
            .map(|(i, p)| (Self::key(*p, cell), i as u32))
            .collect();
        keys.sort_unstable();
        PointGrid {
            cell,
            keys,
            points: points.to_vec(),
        }
    }

    fn key(p: Vec3, cell: f32) -> (i32, i32, i32) {
        let k = (p / cell).floor();
        (k.x as i32, k.y as i32, k.z as i32)
    }

    fn nearest(&self, p: Vec3, radius: f32) -> Option<Vec3> {
        let (kx, ky, kz) = Self::key(p, self.cell);
        let r = (radius / self.cell).ceil() as i32;
        let mut best: Option<(f32, Vec3)> = None;
        for x in kx - r..=kx + r {
            for y in ky - r..=ky + r {
                for z in kz - r..=kz + r {
                    let start = self.keys.partition_point(|e| e.0 < (x, y, z));
                    for e in self.keys[start..].iter().take_while(|e| e.0 == (x, y, z)) {
                        let q = self.points[e.1 as usize];
                        let d = q.distance_squared(p);
                        if d <= radius * radius && best.is_none_or(|b| d < b.0) {
                            best = Some((d, q));
                        }
                    }
                }
            }
        }
        best.map(|b| b.1)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn outfits_serialize_round_trip_and_validate() {
        let mut rng = Rng::new(3);
        for i in 0..50 {
            let sex = if i % 2 == 0 { Sex::Female } else { Sex::Male };
            let o = sample_outfit(sex, &mut rng);
            for p in &o.pieces {
                p.validate().unwrap();
            }
            let text = serde_json::to_string(&o).unwrap();
            let back: Outfit = serde_json::from_str(&text).unwrap();
            assert_eq!(back, o);
        }
        let text = r#"{"pieces":[{"kind":"skirt","length":0.4,"ease":0.02,"flare":0.1}]}"#;
        let o: Outfit = serde_json::from_str(text).unwrap();
        assert!(o.hide_covered);
        assert_eq!(o.names(), ["skirt"]);
        let bad = Piece::Trousers {
            length: 1.5,
            ease: 0.01,
            hang: 0.0,
        };
        let err = bad.validate().unwrap_err().to_string();
        assert!(
            err.contains("trousers") && err.contains("length = 1.5"),
            "{err}"
        );
    }

    #[test]
    fn outfit_distribution_dresses_both_sexes() {
        let mut rng = Rng::new(11);
        let (mut f_skirts, mut m_skirts, mut m_trousers) = (0, 0, 0);
        for _ in 0..400 {
            let f = sample_outfit(Sex::Female, &mut rng).names();
            let m = sample_outfit(Sex::Male, &mut rng).names();
            let skirtish = |n: &[String]| n.iter().any(|x| x == "skirt" || x == "dress");
            f_skirts += usize::from(skirtish(&f));
            m_skirts += usize::from(skirtish(&m));
            m_trousers += usize::from(m.iter().any(|x| x == "trousers"));
        }
        assert!((200..280).contains(&f_skirts), "{f_skirts}");
        assert!((20..80).contains(&m_skirts), "{m_skirts}");
        assert!(m_trousers > 320, "{m_trousers}");
    }

    #[test]
    fn drape_never_narrows_going_down() {
        // A cone narrowing downwards becomes a cylinder with amount 1.
        let mut p = Vec::new();
        for k in 0..10 {
            for a in 0..16 {
                // Off the angular bin boundaries.
                let t = std::f32::consts::TAU * (a as f32 + 0.37) / 16.0;
                let r = 1.0 - 0.05 * k as f32;
                p.push(Vec3::new(r * t.sin(), -(k as f32), r * t.cos()));
            }
        }
        let d = Drape {
            top: Vec3::ZERO,
            bottom: Vec3::new(0.0, -10.0, 0.0),
            amount: 1.0,
            select: vec![true; p.len()],
        };
        let sel = vec![true; p.len()];
        drape(&mut p, &sel, &d);
        for q in &p {
            let r = (q.x * q.x + q.z * q.z).sqrt();
            assert!((r - 1.0).abs() < 1e-4, "{q}");
        }
    }

    #[test]
    fn dense_grid_finds_the_nearest_point() {
        let mut rng = Rng::new(5);
        let pts: Vec<Vec3> = (0..500)
            .map(|_| {
                Vec3::new(
                    rng.uniform(-0.3, 0.3) as f32,
                    rng.uniform(0.0, 1.0) as f32,
                    rng.uniform(-0.2, 0.2) as f32,
                )
            })
            .collect();
        let g = DenseGrid::new(&pts, 0.03);
        for _ in 0..200 {
            let p = Vec3::new(
                rng.uniform(-0.4, 0.4) as f32,
                rng.uniform(-0.1, 1.1) as f32,
                rng.uniform(-0.3, 0.3) as f32,
            );
            let brute = (0..pts.len())
                .filter(|&i| pts[i].distance(p) <= 0.05)
                .min_by(|&a, &b| pts[a].distance(p).total_cmp(&pts[b].distance(p)));
            assert_eq!(g.nearest(&pts, p, 0.05).map(|i| i as usize), brute, "{p}");
        }
    }

    #[test]
    fn normalize_merges_and_sorts() {
        let w = normalize(&[(3, 0.2), (1, 0.2), (3, 0.4), (2, 0.0)]);
        assert_eq!(w.len(), 2);
        assert_eq!(w[0].0, 3);
        assert!((w[0].1 - 0.75).abs() < 1e-6 && (w[1].1 - 0.25).abs() < 1e-6);
    }
}
