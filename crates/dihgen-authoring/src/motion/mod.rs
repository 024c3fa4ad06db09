//! The procedural motion library, authored in the CMU cgspeed BVH skeleton.
//!
//! The repository cannot carry CMU motion data, so dihgen authors its own: action classes
//! (standing gestures, locomotion, bending, kneeling, sitting, gestures layered over walking
//! and sitting, and exercise moves with a free upper body), each with many clips that vary speed, amplitude, handedness, timing,
//! direction, lean and the body's proportions. The clips use the joint names, hierarchy,
//! channel layout, Y-up axes, T-pose zero pose and length unit of the cgspeed "CMU-friendly"
//! BVH conversion, so that real CMU files can join or replace them unchanged.
//!
//! Motions are built from anatomical joint angles and analytic two-bone inverse kinematics
//! ([`rig`]): the feet are placed on the floor first (rolling over heel and forefoot, never
//! sliding, [`steps`]), the legs are solved to reach them, and the pelvis height follows from
//! what the stance legs reach; standing postures keep the centre of mass over the feet. Upper
//! body gestures ([`upper`], [`classes::gesture`]) are keyframed goals blended along
//! minimum-jerk profiles. [`plausibility`] checks every clip's forward kinematics against
//! anatomical ranges of motion, self-intersection, floor contact, foot sliding and balance.
//!
//! Each clip `<class>_<NNN>.bvh` has a sidecar `<class>_<NNN>.json`
//! ([`dihgen_format::clip::ClipMeta`]) with its class, family, seed, parameters, the supports
//! it needs (seat, kneeling floor) and its frames that are distinct within the whole library
//! on the reference character.

// Left/right loops index several per-side arrays (joints, signs, goals) with the same side.
#![allow(clippy::needless_range_loop)]

mod bvh;
mod classes;
mod curves;
mod library;
pub mod plausibility;
mod rig;
mod skeleton;
mod steps;
mod upper;

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use rayon::prelude::*;

use dihgen_format::atomic::write_atomic;
use dihgen_format::clip::{ClipMeta, DistinctFrames, Support, CLIP_SCHEMA};

pub use skeleton::CMU_UNIT_M;

/// Seed of the committed default library.
pub const DEFAULT_SEED: u64 = 20260401;

/// Character of the embedded default cast on whose skeleton distinct poses are counted.
pub const REFERENCE_CHARACTER: &str = "m05";

/// Distinct-pose threshold: mean per-joint distance, metres.
pub const DISTINCT_THRESHOLD_M: f32 = 0.03;

/// An authored clip in the CMU cgspeed skeleton.
#[derive(Debug, Clone)]
pub struct Clip {
    /// `<class>_<NNN>`; the files are `<name>.bvh` and `<name>.json`.
    pub name: String,
    pub class: String,
    pub family: String,
    /// Seed the clip was authored from.
    pub seed: u64,
    /// Variation parameters (body proportions included).
    pub params: BTreeMap<String, serde_json::Value>,
    /// What the body rests on besides the floor.
    pub supports: Vec<Support>,
    /// Seconds per frame.
    pub frame_time: f64,
    /// Channel values per frame in hierarchy order, as written in the BVH file: root position
    /// (CMU units) and Z, Y, X rotations (degrees) for the root, then Z, Y, X for each joint.
    pub frames: Vec<Vec<f64>>,
    pub(crate) body: skeleton::Body,
    /// Contact bits per frame (see `rig::contact`, `library::STATIC`).
    pub(crate) contacts: Vec<u8>,
}

/// An action class of the library.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct ClassInfo {
    pub name: &'static str,
    pub family: &'static str,
    /// Number of clips.
    pub count: usize,
}

/// The classes of the library in authoring order.
pub fn classes() -> Vec<ClassInfo> {
    library::classes()
        .into_iter()
        .map(|c| ClassInfo {
            name: c.name,
            family: c.family,
            count: c.count,
        })
        .collect()
}

/// Authors clip `index` of `class` of the library seeded with `seed`.
pub fn author_clip(seed: u64, class: &str, index: usize) -> Result<Clip> {
    let defs = library::classes();
    let Some(def) = defs.iter().find(|d| d.name == class) else {
        bail!(
            "unknown motion class '{class}' (classes: {})",
            defs.iter().map(|d| d.name).collect::<Vec<_>>().join(", ")
        );
    };
    if index >= def.count {
        bail!(
            "motion class '{class}' has {} clips, no clip {index}",
            def.count
        );
    }
    Ok(library::author(def, seed, index))
}

/// Authors the whole library, clips in name order.
pub fn library(seed: u64) -> Vec<Clip> {
    let defs = library::classes();
    let jobs: Vec<(usize, usize)> = defs
        .iter()
        .enumerate()
        .flat_map(|(c, d)| (0..d.count).map(move |i| (c, i)))
        .collect();
    let mut clips: Vec<Clip> = jobs
        .par_iter()
        .map(|&(c, i)| library::author(&defs[c], seed, i))
        .collect();
    clips.sort_by(|a, b| a.name.cmp(&b.name));
    clips
}

/// BVH text of a clip.
pub fn bvh_text(clip: &Clip) -> String {
    bvh::write(
        &skeleton::skeleton(&clip.body),
        clip.frame_time,
        &clip.frames,
    )
}

/// The sidecar of a clip with its distinct frames.
pub fn sidecar(clip: &Clip, distinct: Option<Vec<u32>>) -> ClipMeta {
    ClipMeta {
        schema: CLIP_SCHEMA,
        class: clip.class.clone(),
        family: clip.family.clone(),
        seed: Some(clip.seed),
        params: clip.params.clone(),
        supports: clip.supports.clone(),
        distinct: distinct.map(|frames| DistinctFrames {
            reference: REFERENCE_CHARACTER.into(),
            threshold_m: DISTINCT_THRESHOLD_M,
            frames,
        }),
    }
}

/// Sidecar JSON text (pretty-printed, newline-terminated).
pub fn sidecar_text(meta: &ClipMeta) -> String {
    let mut s = serde_json::to_string_pretty(meta).expect("a clip sidecar serialises");
    s.push('\n');
    s
}

/// Distinct frames of every clip of a library (given in name order): one greedy pass of
/// [`dihgen_synth::pose_select::select_library`] over all frames, each clip retargeted onto
/// the reference character of the embedded default cast, at [`DISTINCT_THRESHOLD_M`].
pub fn distinct_frames(texts: &[(String, String)]) -> Result<Vec<Vec<u32>>> {
    let characters = dihgen_synth::assets::characters(&[])?;
    let Some(reference) = characters.iter().find(|c| c.id == REFERENCE_CHARACTER) else {
        bail!(
            "the embedded default cast has no character '{REFERENCE_CHARACTER}' to count \
             distinct poses on"
        );
    };
    let retargets: Vec<dihgen_synth::retarget::Retarget> = texts
        .par_iter()
        .map(|(name, text)| {
            let bvh = dihgen_synth::bvh::Bvh::parse(text, &format!("{name}.bvh"))?;
            dihgen_synth::retarget::Retarget::new_shared(
                std::sync::Arc::new(bvh),
                &reference.skeleton,
            )
            .with_context(|| format!("retargeting {name}.bvh onto {REFERENCE_CHARACTER}"))
        })
        .collect::<Result<_>>()?;
    let refs: Vec<&dihgen_synth::retarget::Retarget> = retargets.iter().collect();
    dihgen_synth::pose_select::select_library(&refs, &reference.skeleton, DISTINCT_THRESHOLD_M, 1)
}

/// Per-class figures of an authored library.
#[derive(Debug, Clone)]
pub struct ClassStats {
    pub name: String,
    pub family: String,
    pub clips: usize,
    pub frames: usize,
    pub distinct: usize,
    /// Frames with each kind of violation, over all frames of the class.
    pub violations: plausibility::Counts,
}

/// What [`author_defaults`] did.
#[derive(Debug, Clone)]
pub struct Report {
    /// Files written (BVH, sidecars, README), in writing order.
    pub written: Vec<PathBuf>,
    /// Stale library files removed from the folder.
    pub removed: Vec<PathBuf>,
    pub classes: Vec<ClassStats>,
    pub frames: usize,
    pub distinct: usize,
    /// Bytes of all files written.
    pub bytes: u64,
    /// Seconds spent authoring, counting distinct poses, checking and writing.
    pub seconds: [f64; 4],
}

/// Whether `file` is a library file (`<class>_<NNN>.bvh` or `.json` of a known class).
fn is_library_file(file: &str, classes: &[ClassInfo]) -> bool {
    let Some(stem) = file
        .strip_suffix(".bvh")
        .or_else(|| file.strip_suffix(".json"))
    else {
        return false;
    };
    let Some((class, num)) = stem.rsplit_once('_') else {
        return false;
    };
    num.len() == 3
        && num.bytes().all(|b| b.is_ascii_digit())
        && classes.iter().any(|c| c.name == class)
}

/// Authors the library seeded with `seed` into `out_dir`: `<clip>.bvh` and `<clip>.json` for
/// every clip and `README.md`, each written via a temporary file renamed into place; library
/// files of earlier runs that are no longer part of it are removed.
pub fn author_defaults(out_dir: &Path, seed: u64) -> Result<Report> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("creating mocap folder {}", out_dir.display()))?;
    let t0 = Instant::now();
    let clips = library(seed);
    let texts: Vec<(String, String)> = clips
        .par_iter()
        .map(|c| (c.name.clone(), bvh_text(c)))
        .collect();
    let t1 = Instant::now();
    let distinct = distinct_frames(&texts)?;
    let t2 = Instant::now();
    let checks: Vec<plausibility::Counts> = clips.par_iter().map(plausibility::check).collect();
    let t3 = Instant::now();

    let infos = classes();
    let mut written = Vec::new();
    let mut bytes = 0u64;
    for ((clip, (_, text)), frames) in clips.iter().zip(&texts).zip(&distinct) {
        let bvh = out_dir.join(format!("{}.bvh", clip.name));
        write_atomic(&bvh, text.as_bytes())?;
        let json = out_dir.join(format!("{}.json", clip.name));
        let meta = sidecar_text(&sidecar(clip, Some(frames.clone())));
        write_atomic(&json, meta.as_bytes())?;
        bytes += (text.len() + meta.len()) as u64;
        written.push(bvh);
        written.push(json);
    }
    let keep: std::collections::HashSet<PathBuf> = written.iter().cloned().collect();
    let mut removed = Vec::new();
    let listing = std::fs::read_dir(out_dir)
        .with_context(|| format!("listing mocap folder {}", out_dir.display()))?;
    for entry in listing {
        let path = entry
            .with_context(|| format!("listing mocap folder {}", out_dir.display()))?
            .path();
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_default();
        if is_library_file(&name, &infos) && !keep.contains(&path) {
            std::fs::remove_file(&path)
                .with_context(|| format!("removing stale clip file {}", path.display()))?;
            removed.push(path);
        }
    }
    removed.sort();

    let mut stats: Vec<ClassStats> = infos
        .iter()
        .map(|c| ClassStats {
            name: c.name.to_string(),
            family: c.family.to_string(),
            clips: 0,
            frames: 0,
            distinct: 0,
            violations: plausibility::Counts::default(),
        })
        .collect();
    for ((clip, frames), counts) in clips.iter().zip(&distinct).zip(&checks) {
        let s = stats
            .iter_mut()
            .find(|s| s.name == clip.class)
            .expect("clip of a known class");
        s.clips += 1;
        s.frames += clip.frames.len();
        s.distinct += frames.len();
        s.violations.add(counts);
    }
    let total_frames = clips.iter().map(|c| c.frames.len()).sum();
    let total_distinct = distinct.iter().map(Vec::len).sum();
    let readme = readme(&stats, total_frames, total_distinct, bytes, seed);
    let path = out_dir.join("README.md");
    write_atomic(&path, readme.as_bytes())?;
    bytes += readme.len() as u64;
    written.push(path);
    let t4 = Instant::now();
    Ok(Report {
        written,
        removed,
        classes: stats,
        frames: total_frames,
        distinct: total_distinct,
        bytes,
        seconds: [
            (t1 - t0).as_secs_f64(),
            (t2 - t1).as_secs_f64(),
            (t3 - t2).as_secs_f64(),
            (t4 - t3).as_secs_f64(),
        ],
    })
}

fn readme(stats: &[ClassStats], frames: usize, distinct: usize, bytes: u64, seed: u64) -> String {
    use std::fmt::Write as _;
    let mut o = String::new();
    let clips: usize = stats.iter().map(|c| c.clips).sum();
    let pct = |x: f64| format!("{:.2}", 100.0 * x);
    let _ = writeln!(o, "# mocap/ — dihgen's motion library\n");
    o.push_str(
        "dihgen poses its characters with motion capture in BVH format. This folder is the \
         default motion library, embedded in the `dihgen` binary. **These clips are not CMU \
         data**: they are authored procedurally by dihgen itself \
         (`crates/dihgen-authoring/src/motion/`) in the skeleton of the CMU database's cgspeed \
         BVH conversion, so real CMU files can join or replace them without changes. They are \
         part of dihgen and under its licence.\n\n",
    );
    let _ = writeln!(
        o,
        "{clips} clips in {} action classes, {frames} frames at 30 fps ({:.1} min), \
         **{distinct} distinct poses** (counted by `dihgen_synth::pose_select::select_library` \
         over all clips in name order, each retargeted onto the default character \
         `{REFERENCE_CHARACTER}`, at {DISTINCT_THRESHOLD_M} m mean per-joint distance, stride 1); \
         {:.1} MB of files (library seed {seed}).\n",
        stats.len(),
        frames as f64 / 30.0 / 60.0,
        bytes as f64 / 1e6
    );
    o.push_str("## Classes\n\n");
    o.push_str(
        "Each clip `<class>_<NNN>.bvh` is one variation of its class: speed, amplitude, \
         handedness, timing, direction, lean, stance and the body it is authored on (height \
         1.50–1.95 m, legs and arms ±4 %, shoulder spacing ±6 %, hip spacing −8 to +12 %). \
         Violation rates are the fractions of frames (contacts for sliding, static frames for \
         balance) that fail each plausibility check, see below.\n\n",
    );
    o.push_str(
        "| class | family | clips | frames | distinct | joint range % | self-intersection % \
         | floor % | sliding % | balance % |\n|---|---|---|---|---|---|---|---|---|---|\n",
    );
    for c in stats {
        let r = c.violations.rates();
        let _ = writeln!(
            o,
            "| `{}` | {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            c.name,
            c.family,
            c.clips,
            c.frames,
            c.distinct,
            pct(r.angle),
            pct(r.intersection),
            pct(r.floor),
            pct(r.slide),
            pct(r.balance)
        );
    }
    o.push_str(CLASS_NOTES);
    o.push_str("\n## Plausibility\n\n");
    o.push_str(PLAUSIBILITY_NOTES);
    let l = plausibility::LIMITS;
    let _ = writeln!(
        o,
        "\nLimits per class: joint range {} %, self-intersection {} %, floor {} %, sliding {} %, \
         balance {} %. Classes held to other limits until they are brought down to these:\n",
        pct(l.angle),
        pct(l.intersection),
        pct(l.floor),
        pct(l.slide),
        pct(l.balance)
    );
    for (c, l) in plausibility::OVERRIDES {
        let _ = writeln!(
            o,
            "- `{c}`: joint range {} %, self-intersection {} %, floor {} %",
            pct(l.angle),
            pct(l.intersection),
            pct(l.floor)
        );
    }
    o.push_str(AUTHORING_NOTES);
    o
}

const CLASS_NOTES: &str = "
Families: **standing** (idle sway; waving with one or both hands, high and low; pointing in \
any direction; reaching forward, up (sometimes on the toes), sideways and down; arms crossed; \
hands on hips; phone at the ear; hand to the face; hands in the pockets or behind the back; \
carrying in front; stretching; looking around; talking with the hands), **locomotion** \
(walking at 0.5–1.8 m/s straight and on curves; starting and stopping; back steps; side \
steps; single steps into a new stance; turning on the spot; jumping forward or in place, with \
turns in the air and series of small hops; hopping on one leg; jumps and hops with free arm \
carriages, jumps landing in stances up to 0.64 m wide), **bending** (picking up from \
the floor, stooping or with bent knees, and from table height; crouching; squatting), \
**kneeling** (on one knee and on both, sitting back toward the heels), **sitting** (on a seat \
0.35–0.55 m high: upright, leaning forward or back, legs crossed, talking with the hands, \
sitting down, standing up), **layered** (gestures over walking and over sitting) and \
**exercise** (standing in narrow, wide up to 1 m and staggered stances with deep weight shifts \
and knee bends; split and side lunges; knee lifts, leg raises to the front, side and back, \
kicks and marching on the spot, balanced on the standing foot; jogging on the spot), each \
exercise clip and the free-arm jumps and hops with arm carriages drawn from the whole \
reachable range (hanging, relaxed behind the body, bent in front, forward, sideways, \
overhead, raised and bent, behind, across the chest, on the hips), independently of the legs. \
Standing clips also wander with the trunk and head, shift the weight, and vary the stance \
(narrow, wide up to 0.9 m, staggered).
";

const PLAUSIBILITY_NOTES: &str = "\
`dihgen mocap author` checks every clip on the forward kinematics of the channel values as \
written (`crates/dihgen-authoring/src/motion/plausibility.rs`) and prints the rates above; \
`crates/dihgen-authoring/tests/authoring/motion.rs` fails when a class exceeds its limits.

- **Joint ranges**: the normal ranges of motion of the American Academy of Orthopaedic \
  Surgeons (\"Joint Motion: Method of Measuring and Recording\", 1965; Greene & Heckman, \
  \"The Clinical Measurement of Joint Motion\", 1994): hip flexion 120°, extension 30°, \
  abduction 45°, adduction 30°, rotation 45°; knee 135°; ankle dorsiflexion 20°, plantar \
  flexion 50°, inversion 35°, eversion 15°; toe extension 70°, flexion 45°; shoulder extension \
  60°, horizontal flexion 45° across the midline, external rotation 90°; elbow 150°; forearm \
  rotation 80°; wrist flexion 80°, extension 70°, radial deviation 20°, ulnar 30°; fingers \
  90°; thoracolumbar flexion 80°, extension 25°, lateral bending 35°, rotation 45°; neck \
  flexion and extension 45°, lateral bending 45°, rotation 60°. Shoulder internal rotation \
  with the arm at the side: 95° (Kapandji, \"The Physiology of the Joints\", vol. 1). Deep \
  squatting, lunging and kneeling classes: knee 155°, ankle dorsiflexion 40°, hip flexion 130° \
  (Hemmerich et al., J. Orthop. Res. 24, 2006). Tolerance 2°.
- **Self-intersection**: capsules for the head, neck, chest, belly, pelvis, upper arms, \
  forearms, hands, thighs and shanks (tapered) and feet, with radii for a 1.75 m body scaled \
  to the body; non-adjacent capsules may not overlap by more than 1 cm (hands on the hips, \
  face or thighs and crossed arms touch; they do not pass into the body).
- **Floor contact and sliding**: planted heels, balls of the feet, knees and the seat are \
  within ±1 cm of the floor (or seat) and each contact slides less than 1 cm; nothing goes \
  more than 1 cm below the floor; outside jumping and hopping every frame has a support.
- **Balance**: in static standing frames the centre of mass (segment masses and centres of \
  Dempster as given by Winter, \"Biomechanics and Motor Control of Human Movement\", 2009, \
  table 4.1) projects inside the support polygon of the planted feet.
";

const AUTHORING_NOTES: &str = "
## How it is made

```
dihgen mocap author --out mocap      # --seed N for another library
```

This writes every clip, its sidecar and this README again, byte for byte: the same seed \
gives the same files. `crates/dihgen-authoring/tests/authoring/motion.rs` checks that the \
committed files equal what the generator writes (`DIHGEN_UPDATE_MOCAP=1 cargo test -p \
dihgen-authoring --test authoring motion` rewrites them).

Motions are built from anatomical joint angles and analytic two-bone inverse kinematics. The \
feet are placed on the floor first, rolling over the heel and the ball of the foot and never \
sliding; the legs are solved to reach them and the hips are lowered to what the stance legs \
reach; standing postures keep the centre of mass over the feet. Walking follows planned \
footsteps (step length 0.415 H √(v / 1.3), stance 57–70 % of the cycle) with the hips \
carried over the support, pelvis rotation and list, and counter-swinging arms; jumps and hops \
follow ballistic flight between take-off and landing. Upper-body gestures are keyframed goals \
(joint angles, or wrist targets relative to the chest, head, pelvis or the world) blended \
along minimum-jerk profiles, with breathing and small irregular movements.

## Sidecars

`<clip>.json` (`dihgen_format::clip::ClipMeta`) names the clip's class and family, its seed \
and variation parameters (the body's height and proportions included), the supports it needs \
(a `seat`: its height and the centre of its surface, 8 cm in front of the point under the \
ischial tuberosities; a `kneel`: the floor between the kneeling knees' contact points; each \
with its frame range) and its distinct frames within the whole library (`reference`, \
`threshold_m`, `frames`).

## Skeleton and units

- Joint names, hierarchy and channels are those of the cgspeed conversion (e.g. CMU \
  `01_01.bvh`): `Hips` (root, `Xposition Yposition Zposition Zrotation Yrotation \
  Xrotation`) with `LHipJoint`, `LeftUpLeg`, `LeftLeg`, `LeftFoot`, `LeftToeBase`, the right \
  leg, `LowerBack`, `Spine`, `Spine1`, `Neck`, `Neck1`, `Head`, `LeftShoulder`, `LeftArm`, \
  `LeftForeArm`, `LeftHand`, `LeftFingerBase`, `LFingers`, `LThumb` and the right arm. Every \
  joint has `Zrotation Yrotation Xrotation`, and the End Sites are where CMU's are.
- Axes: +Y up, the character faces +Z, its left side is +X. The floor is y = 0.
- Zero pose as in CMU's files: a T-pose with arms sideways (palms down, thumbs forward), feet \
  forward, and legs splayed 20° outwards in the frontal plane (standing has the UpLeg joints \
  at Z = ∓20°).
- Length unit: CMU's, 1 unit = 0.056444 m ((1/0.45) inch); root positions with 3 decimals, \
  angles in degrees with 1.
- Bone lengths are not CMU's: Drillis & Contini's segment fractions of the body height as \
  given by Winter (thigh 0.245 H, shank 0.246 H, upper arm 0.186 H, forearm 0.146 H, hand \
  0.108 H, shoulder height 0.818 H, hip height 0.530 H, ankle height 0.039 H), varied per clip.

## Using the real CMU motion capture database

For real motion, get the CMU Graphics Lab Motion Capture Database (<http://mocap.cs.cmu.edu>) \
in one of its community BVH conversions (the cgspeed \"CMU-friendly\" one uses the joint \
names above; the 3dsMax-friendly naming is recognised too) and point dihgen at the files: \
`dihgen render --mocap /path/to/cmu-bvh/ ...` or `mocap = [\"/path/to/cmu-bvh/\"]` in the \
configuration. Without them, dihgen uses this folder.

When you publish results obtained with the CMU data, CMU asks for this acknowledgement: \"The \
data used in this project was obtained from mocap.cs.cmu.edu. The database was created with \
funding from NSF EIA-0196217.\" (This applies to CMU's data. The clips in this folder are not \
CMU data.)
";
