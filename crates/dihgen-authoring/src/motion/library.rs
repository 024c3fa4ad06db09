//! The library plan: action classes with their clip counts, seeds per clip, sampling a class
//! generator into a clip, and the supports a clip's contacts call for.

use std::collections::BTreeMap;

use glam::DVec3;
use serde_json::Value;

use dihgen_format::clip::Support;
use dihgen_types::rng::{Fnv, Rng};

use super::classes::{bending, exercise, kneeling, layered, locomotion, sitting, standing};
use super::rig::{contact, Rig};
use super::skeleton::{channels, fk_channels, Body, Pose, FRAME_TIME};
use super::Clip;

/// One sampled frame of a class generator: the pose and its contact bits.
pub(crate) struct Frame {
    pub pose: Pose,
    pub contacts: u8,
}

/// Contact bit of frames that hold a static standing posture, where the centre of mass must
/// project into the support polygon.
pub(crate) const STATIC: u8 = 128;

pub(crate) type FrameFn = Box<dyn Fn(&Rig, f64) -> Frame + Send + Sync>;

/// What a class generator returns: the clip length, its frames, and the seat it sits on.
pub(crate) struct Motion {
    pub duration: f64,
    pub frame: FrameFn,
    /// Seat height and the centre of its surface (clip world frame, metres), if any.
    pub seat: Option<(f64, DVec3)>,
}

/// Variation parameters of a clip, recorded in its sidecar.
#[derive(Debug, Clone, Default)]
pub(crate) struct Params(pub BTreeMap<String, Value>);

impl Params {
    /// Records a number rounded to `step` and returns the rounded value.
    pub fn num(&mut self, key: &str, x: f64, step: f64) -> f64 {
        let r = (x / step).round() * step;
        let decimals = (-step.log10()).ceil().max(0.0) as i32;
        let k = 10f64.powi(decimals);
        let r = (r * k).round() / k;
        let value = if r.fract() == 0.0 && r.abs() < 1e15 {
            Value::from(r as i64)
        } else {
            Value::from(r)
        };
        self.0.insert(key.to_string(), value);
        r
    }

    pub fn text(&mut self, key: &str, s: &str) {
        self.0.insert(key.to_string(), Value::from(s));
    }

    pub fn int(&mut self, key: &str, n: i64) {
        self.0.insert(key.to_string(), Value::from(n));
    }
}

/// An action class: name, family, number of clips and generator.
pub(crate) struct ClassDef {
    pub name: &'static str,
    pub family: &'static str,
    pub count: usize,
    pub make: fn(&Rig, &mut Rng, &mut Params) -> Motion,
}

/// All classes of the library, in the order they are authored.
pub(crate) fn classes() -> Vec<ClassDef> {
    let mut out = Vec::new();
    out.extend(standing::classes());
    out.extend(locomotion::classes());
    out.extend(bending::classes());
    out.extend(kneeling::classes());
    out.extend(sitting::classes());
    out.extend(layered::classes());
    out.extend(exercise::classes());
    out
}

/// Seed of clip `index` of `class` in a library seeded with `seed`.
pub(crate) fn clip_seed(seed: u64, class: &str, index: usize) -> u64 {
    let mut h = Fnv::new();
    h.add(&seed.to_le_bytes());
    h.add(class.as_bytes());
    h.add(&(index as u64).to_le_bytes());
    h.0
}

/// Authors one clip of a class.
pub(crate) fn author(def: &ClassDef, seed: u64, index: usize) -> Clip {
    let clip_seed = clip_seed(seed, def.name, index);
    let mut rng = Rng::new(clip_seed);
    let (body, k) = Body::sample(&mut rng);
    let mut params = Params::default();
    params.num("height_m", k[0], 0.005);
    params.num("leg_scale", k[1], 0.005);
    params.num("arm_scale", k[2], 0.005);
    params.num("shoulder_scale", k[3], 0.005);
    params.num("hip_scale", k[4], 0.005);
    let rig = Rig::new(body);
    let motion = (def.make)(&rig, &mut rng, &mut params);
    let n = ((motion.duration / FRAME_TIME).round() as usize).max(2);
    let mut frames: Vec<Vec<f64>> = Vec::with_capacity(n);
    let mut contacts = Vec::with_capacity(n);
    for i in 0..n {
        let f = (motion.frame)(&rig, i as f64 * FRAME_TIME);
        let ch = channels(&rig.sk, &f.pose, frames.last().map(|p| p.as_slice()));
        frames.push(ch);
        contacts.push(f.contacts);
    }
    let supports = supports(&rig, &frames, &contacts, motion.seat);
    Clip {
        name: format!("{}_{index:03}", def.name),
        class: def.name.to_string(),
        family: def.family.to_string(),
        seed: clip_seed,
        params: params.0,
        supports,
        frame_time: FRAME_TIME,
        frames,
        body,
        contacts,
    }
}

/// Maximal runs of frames whose contact bits include any of `mask`, as [first, last].
pub(crate) fn runs(contacts: &[u8], mask: u8) -> Vec<[u32; 2]> {
    let mut out = Vec::new();
    let mut start: Option<usize> = None;
    for (i, c) in contacts.iter().enumerate() {
        match (c & mask != 0, start) {
            (true, None) => start = Some(i),
            (false, Some(s)) => {
                out.push([s as u32, i as u32 - 1]);
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        out.push([s as u32, contacts.len() as u32 - 1]);
    }
    out
}

fn round3(x: f64) -> f32 {
    ((x * 1000.0).round() / 1000.0) as f32
}

/// The supports of a clip: the seat for each run of seated frames, and the floor under the
/// knees (its centre between the kneeling knees' contact points) for each run of kneeling.
fn supports(
    rig: &Rig,
    frames: &[Vec<f64>],
    contacts: &[u8],
    seat: Option<(f64, DVec3)>,
) -> Vec<Support> {
    let mut out = Vec::new();
    if let Some((h, centre)) = seat {
        for r in runs(contacts, contact::SEAT) {
            out.push(Support {
                kind: "seat".into(),
                height_m: round3(h),
                position: [round3(centre.x), round3(h), round3(centre.z)],
                frames: r,
            });
        }
    }
    for r in runs(contacts, contact::KNEE[0] | contact::KNEE[1]) {
        let f = r[0] as usize;
        let w = fk_channels(&rig.sk, &frames[f]);
        let mut sum = DVec3::ZERO;
        let mut n = 0.0f64;
        for s in 0..2 {
            if contacts[f] & contact::KNEE[s] != 0 {
                sum += super::plausibility::knee_point(&rig.b, &w, s);
                n += 1.0;
            }
        }
        let c = sum / n.max(1.0);
        out.push(Support {
            kind: "kneel".into(),
            height_m: 0.0,
            position: [round3(c.x), 0.0, round3(c.z)],
            frames: r,
        });
    }
    out
}
