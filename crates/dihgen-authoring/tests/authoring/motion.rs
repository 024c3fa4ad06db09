//! The motion library: determinism, the committed `mocap/` folder equal to the generator, the
//! skeleton of CMU's cgspeed conversion, plausibility limits per class, the distinct-pose
//! count, the folder size, and sidecars that parse and name their supports.

use std::collections::{BTreeMap, BTreeSet};
use std::path::PathBuf;

use dihgen_authoring::motion::{self, plausibility, Clip, CMU_UNIT_M, DEFAULT_SEED};
use dihgen_format::clip::ClipMeta;
use dihgen_synth::bvh::Bvh;

fn mocap_dir() -> PathBuf {
    dihgen_testkit::repo().join("mocap")
}

fn read(path: &std::path::Path) -> Vec<u8> {
    std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// Clip names of the library, in name order (the order distinct poses are counted in).
fn names() -> Vec<String> {
    let mut names: Vec<String> = motion::classes()
        .iter()
        .flat_map(|c| (0..c.count).map(move |i| format!("{}_{i:03}", c.name)))
        .collect();
    names.sort();
    names
}

#[test]
fn every_class_is_authored_deterministically() {
    for c in motion::classes() {
        let a = motion::author_clip(DEFAULT_SEED, c.name, 0).unwrap();
        let b = motion::author_clip(DEFAULT_SEED, c.name, 0).unwrap();
        assert_eq!(motion::bvh_text(&a), motion::bvh_text(&b), "{}", c.name);
        let (ma, mb) = (motion::sidecar(&a, None), motion::sidecar(&b, None));
        assert_eq!(motion::sidecar_text(&ma), motion::sidecar_text(&mb));
        assert_eq!(a.name, format!("{}_000", c.name));
        assert!((a.frame_time - 1.0 / 30.0).abs() < 1e-12);
        // Another seed gives another clip.
        let other = motion::author_clip(DEFAULT_SEED + 1, c.name, 0).unwrap();
        assert_ne!(motion::bvh_text(&a), motion::bvh_text(&other), "{}", c.name);
    }
    assert!(motion::author_clip(DEFAULT_SEED, "no_such_class", 0).is_err());
}

/// Every `stride`-th clip of each class plus its last one: a stratified subset.
fn stratified(stride: usize) -> Vec<(&'static str, usize)> {
    let mut out = Vec::new();
    for c in motion::classes() {
        let mut idx: BTreeSet<usize> = (0..c.count).step_by(stride).collect();
        idx.insert(c.count - 1);
        out.extend(idx.into_iter().map(|i| (c.name, i)));
    }
    out
}

#[test]
fn committed_mocap_equals_the_generator() {
    let dir = mocap_dir();
    if std::env::var("DIHGEN_UPDATE_MOCAP").as_deref() == Ok("1") {
        motion::author_defaults(&dir, DEFAULT_SEED).unwrap();
    }
    let mut expect: BTreeSet<String> = names()
        .iter()
        .flat_map(|n| [format!("{n}.bvh"), format!("{n}.json")])
        .collect();
    expect.insert("README.md".into());
    let present: BTreeSet<String> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
        .collect();
    let hint = "run `dihgen mocap author --out mocap` (or DIHGEN_UPDATE_MOCAP=1 cargo test -p \
                dihgen-authoring --test authoring motion) and commit";
    assert_eq!(present, expect, "mocap/ holds exactly the library: {hint}");
    // A stratified subset, byte for byte: the BVH, and the sidecar with the distinct frames
    // the committed one lists (those depend on the whole library; checked below).
    let subset = stratified(6);
    let clips: Vec<Clip> = {
        use rayon::prelude::*;
        subset
            .par_iter()
            .map(|(c, i)| motion::author_clip(DEFAULT_SEED, c, *i).unwrap())
            .collect()
    };
    for clip in &clips {
        let bvh = read(&dir.join(format!("{}.bvh", clip.name)));
        assert!(
            bvh == motion::bvh_text(clip).as_bytes(),
            "mocap/{}.bvh differs from the generator: {hint}",
            clip.name
        );
        let path = dir.join(format!("{}.json", clip.name));
        let json = read(&path);
        let committed = ClipMeta::parse(&json, &path.display().to_string()).unwrap();
        let frames = committed.distinct.map(|d| d.frames);
        let fresh = motion::sidecar_text(&motion::sidecar(clip, frames));
        assert!(
            json == fresh.as_bytes(),
            "mocap/{}.json differs from the generator: {hint}",
            clip.name
        );
    }
    eprintln!(
        "{} of {} clips compared byte for byte",
        clips.len(),
        names().len()
    );
}

#[test]
fn mocap_folder_is_under_30_mb() {
    let total: u64 = std::fs::read_dir(mocap_dir())
        .unwrap()
        .map(|e| e.unwrap().metadata().unwrap().len())
        .sum();
    eprintln!("mocap/ holds {total} bytes");
    assert!(total < 30_000_000, "mocap/ is {total} bytes");
}

#[test]
fn exercise_and_free_arm_classes_vary_legs_and_arms_independently() {
    let classes: BTreeMap<&str, &str> = motion::classes()
        .iter()
        .map(|c| (c.name, c.family))
        .collect();
    for (class, family) in [
        ("free_stance", "exercise"),
        ("lunge", "exercise"),
        ("leg_lift", "exercise"),
        ("jog_in_place", "exercise"),
        ("jump_free", "locomotion"),
        ("hop_free", "locomotion"),
    ] {
        assert_eq!(classes.get(class), Some(&family), "{class}");
        // The arm carriages are drawn on their own: the sidecar lists them, and two clips of a
        // class do not share them.
        let arms: Vec<String> = (0..2)
            .map(|i| {
                let clip = motion::author_clip(DEFAULT_SEED, class, i).unwrap();
                let arms = clip.params.get("arms").and_then(|a| a.as_str());
                arms.unwrap_or_else(|| panic!("{class}_{i:03}: no arms"))
                    .to_string()
            })
            .collect();
        assert!(
            !arms[0].is_empty() && arms[0] != arms[1],
            "{class}: {arms:?}"
        );
    }
    // Leg lifts name what the raised leg does, lunges their kind.
    let kinds: BTreeSet<String> = (0..12)
        .map(|i| motion::author_clip(DEFAULT_SEED, "leg_lift", i).unwrap())
        .filter_map(|c| {
            c.params
                .get("kind")
                .and_then(|k| k.as_str())
                .map(String::from)
        })
        .collect();
    assert!(kinds.len() >= 3, "{kinds:?}");
    let lunge = motion::author_clip(DEFAULT_SEED, "lunge", 0).unwrap();
    let kind = lunge.params.get("kind").and_then(|k| k.as_str());
    assert!(matches!(kind, Some("split" | "side")), "{kind:?}");
}

#[test]
fn sidecars_parse_and_sitting_and_kneeling_clips_name_their_support() {
    let families = [
        "standing",
        "locomotion",
        "bending",
        "kneeling",
        "sitting",
        "layered",
        "exercise",
    ];
    let classes: BTreeMap<&str, &str> = motion::classes()
        .iter()
        .map(|c| (c.name, c.family))
        .collect();
    let mut per_family: BTreeMap<String, usize> = BTreeMap::new();
    for name in names() {
        let path = mocap_dir().join(format!("{name}.json"));
        let meta = ClipMeta::parse(&read(&path), &path.display().to_string()).unwrap();
        let class = name.rsplit_once('_').unwrap().0;
        assert_eq!(meta.class, class, "{name}");
        assert_eq!(meta.family, classes[class], "{name}");
        assert!(
            families.contains(&meta.family.as_str()),
            "{name}: {}",
            meta.family
        );
        assert!(meta.seed.is_some() && !meta.params.is_empty(), "{name}");
        let d = meta.distinct.as_ref().unwrap();
        assert_eq!(
            (d.reference.as_str(), d.threshold_m),
            ("m05", 0.03),
            "{name}"
        );
        *per_family.entry(meta.family.clone()).or_default() += 1;
        let needs = match meta.family.as_str() {
            "sitting" => Some("seat"),
            "kneeling" => Some("kneel"),
            "layered" if class.starts_with("seated") => Some("seat"),
            _ => None,
        };
        if let Some(kind) = needs {
            assert!(
                meta.supports.iter().any(|s| s.kind == kind),
                "{name}: no {kind} support in {:?}",
                meta.supports
            );
        }
        for s in &meta.supports {
            if s.kind == "seat" {
                assert!(
                    (0.35..=0.55).contains(&s.height_m),
                    "{name}: seat {}",
                    s.height_m
                );
                assert!((s.position[1] - s.height_m).abs() < 1e-6, "{name}");
            }
        }
    }
    for f in families {
        assert!(per_family.get(f).copied().unwrap_or(0) > 0, "no {f} clips");
    }
}

#[test]
fn distinct_poses_are_at_least_7000_and_match_the_library() {
    let names = names();
    let mut listed = Vec::new();
    let mut texts = Vec::new();
    for name in &names {
        let path = mocap_dir().join(format!("{name}.json"));
        let meta = ClipMeta::parse(&read(&path), &path.display().to_string()).unwrap();
        listed.push(meta.distinct.unwrap().frames);
        let bvh = mocap_dir().join(format!("{name}.bvh"));
        texts.push((name.clone(), String::from_utf8(read(&bvh)).unwrap()));
    }
    let total: usize = listed.iter().map(Vec::len).sum();
    eprintln!("{total} distinct poses in {} clips", names.len());
    assert!(
        total >= 7000,
        "the library has {total} distinct poses, fewer than 7000"
    );
    let fresh = motion::distinct_frames(&texts).unwrap();
    for ((name, a), b) in names.iter().zip(&listed).zip(&fresh) {
        assert_eq!(a, b, "{name}: distinct frames differ from select_library's");
    }
}

#[test]
fn plausibility_limits_hold_for_every_class() {
    use rayon::prelude::*;
    let classes = motion::classes();
    let jobs: Vec<(&'static str, usize)> = classes
        .iter()
        .flat_map(|c| (0..c.count).map(move |i| (c.name, i)))
        .collect();
    let counts: Vec<(&str, plausibility::Counts)> = jobs
        .par_iter()
        .map(|&(c, i)| {
            let clip = motion::author_clip(DEFAULT_SEED, c, i).unwrap();
            (c, plausibility::check(&clip))
        })
        .collect();
    let mut failures = Vec::new();
    for c in &classes {
        let mut sum = plausibility::Counts::default();
        for (_, k) in counts.iter().filter(|(n, _)| *n == c.name) {
            sum.add(k);
        }
        let r = sum.rates();
        eprintln!(
            "{:<16} {:>6} frames: angle {:.3} %, intersection {:.3} %, floor {:.3} %, slide {:.3} \
             % of {} contacts, balance {:.3} % of {} static frames",
            c.name,
            sum.frames,
            100.0 * r.angle,
            100.0 * r.intersection,
            100.0 * r.floor,
            100.0 * r.slide,
            sum.contacts,
            100.0 * r.balance,
            sum.static_frames
        );
        let over = sum.over(&plausibility::limits(c.name));
        if !over.is_empty() {
            failures.push(format!(
                "{}: {} ({:?})",
                c.name,
                over.join(", "),
                sum.examples
            ));
        }
        assert!(sum.contacts > 0, "{}: no planted contacts", c.name);
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
}

/// A joint of a BVH hierarchy read here, independently of dihgen's reader.
struct J {
    name: String,
    parent: Option<usize>,
    offset: [f64; 3],
    channels: Vec<String>,
    end: bool,
}

fn hierarchy(text: &str) -> Vec<J> {
    let mut joints: Vec<J> = Vec::new();
    let mut stack: Vec<Option<usize>> = Vec::new();
    let mut tok = text.split_whitespace();
    let num = |t: Option<&str>| -> f64 { t.unwrap().parse().unwrap() };
    while let Some(t) = tok.next() {
        match t {
            "ROOT" | "JOINT" => {
                let name = tok.next().unwrap().to_string();
                let parent = stack.iter().rev().find_map(|s| *s);
                joints.push(J {
                    name,
                    parent,
                    offset: [0.0; 3],
                    channels: vec![],
                    end: false,
                });
            }
            "End" => {
                let owner = stack.iter().rev().find_map(|s| *s).unwrap();
                joints[owner].end = true;
                tok.next();
                stack.push(None);
                for _ in 0..5 {
                    tok.next();
                }
            }
            "{" => stack.push(Some(joints.len() - 1)),
            "}" => {
                stack.pop();
            }
            "OFFSET" => {
                let o = [num(tok.next()), num(tok.next()), num(tok.next())];
                joints.last_mut().unwrap().offset = o;
            }
            "CHANNELS" => {
                let n = num(tok.next()) as usize;
                let ch = (0..n).map(|_| tok.next().unwrap().to_string()).collect();
                joints.last_mut().unwrap().channels = ch;
            }
            "MOTION" => break,
            _ => {}
        }
    }
    joints
}

#[test]
fn hierarchy_matches_cmu_cgspeed() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let cmu = hierarchy(&String::from_utf8(read(&assets.join("mocap/cmu/01_01.bvh"))).unwrap());
    for (class, i) in stratified(25) {
        let name = format!("{class}_{i:03}");
        let ours =
            hierarchy(&String::from_utf8(read(&mocap_dir().join(format!("{name}.bvh")))).unwrap());
        assert_eq!(ours.len(), cmu.len(), "{name}");
        for (a, b) in ours.iter().zip(&cmu) {
            assert_eq!(a.name, b.name, "{name}");
            let pa = a.parent.map(|p| ours[p].name.as_str());
            let pb = b.parent.map(|p| cmu[p].name.as_str());
            assert_eq!(pa, pb, "{name}: parent of {}", a.name);
            assert_eq!(a.channels, b.channels, "{name}: channels of {}", a.name);
            assert_eq!(a.end, b.end, "{name}: end site of {}", a.name);
            let (la, lb) = (
                a.offset.iter().map(|x| x * x).sum::<f64>().sqrt(),
                b.offset.iter().map(|x| x * x).sum::<f64>().sqrt(),
            );
            if la > 1.5 && lb > 1.5 {
                let dot: f64 = a.offset.iter().zip(&b.offset).map(|(x, y)| x * y).sum();
                let ang = (dot / (la * lb)).clamp(-1.0, 1.0).acos().to_degrees();
                assert!(
                    ang < 15.0,
                    "{name}: offset of {} differs by {ang:.1}°",
                    a.name
                );
                // Same length unit (CMU's): segments longer than 1.5 units (8.5 cm) within a
                // factor 2 of 01_01's (another unit would be 2.5 × or more off).
                let ratio = la / lb;
                assert!(
                    (0.5..2.0).contains(&ratio),
                    "{name}: {} is {ratio:.2} × CMU's",
                    a.name
                );
            }
        }
    }
    let _ = CMU_UNIT_M;
}

#[test]
fn clips_parse_with_dihgen_and_retarget_onto_default_characters() {
    let characters = dihgen_synth::assets::characters(&[]).unwrap();
    for (k, (class, i)) in stratified(30).into_iter().enumerate() {
        let name = format!("{class}_{i:03}");
        let path = mocap_dir().join(format!("{name}.bvh"));
        let bvh = Bvh::load(&path).unwrap();
        assert_eq!(bvh.joints.len(), 31, "{name}");
        assert!(bvh.warnings.is_empty(), "{name}: {:?}", bvh.warnings);
        let character = &characters[k % characters.len()];
        let rt = dihgen_synth::retarget::Retarget::new(&bvh, &character.skeleton).unwrap();
        assert_eq!(rt.matched().len(), 31, "{name} onto {}", character.id);
        assert_eq!(rt.num_frames(), bvh.num_frames);
    }
}

#[test]
fn author_defaults_reports_bad_folder() {
    let dir = tempfile::tempdir().unwrap();
    let file = dir.path().join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let err = motion::author_defaults(&file.join("mocap"), DEFAULT_SEED).unwrap_err();
    assert!(format!("{err:#}").contains("not-a-dir"), "{err:#}");
}
