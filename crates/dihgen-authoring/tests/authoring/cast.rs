//! Shape sampling, cast building and MakeHuman clothes fitting on the real mpfb2 data
//! (`scripts/fetch-anny.sh`) and the shared CC0 garments.

use std::path::PathBuf;
use std::time::Instant;

use glam::{Mat4, Vec3};

use dihgen_authoring::cast::{self, CastFile};
use dihgen_authoring::clothes::{self, Garment, SurfaceQuery};
use dihgen_authoring::makehuman::{self, Builder, Built, CharacterSpec, MacroParams};
use dihgen_synth::bvh::Bvh;
use dihgen_synth::character::Character;
use dihgen_synth::retarget::Retarget;

/// Möller–Trumbore: whether the ray `o + t·d`, t > 0, crosses triangle (a, b, c).
fn ray_hits(o: Vec3, d: Vec3, a: Vec3, b: Vec3, c: Vec3) -> bool {
    let (e1, e2) = (b - a, c - a);
    let h = d.cross(e2);
    let det = e1.dot(h);
    if det.abs() < 1e-12 {
        return false;
    }
    let s = o - a;
    let u = s.dot(h) / det;
    if !(0.0..=1.0).contains(&u) {
        return false;
    }
    let q = s.cross(e1);
    let v = d.dot(q) / det;
    if v < 0.0 || u + v > 1.0 {
        return false;
    }
    e2.dot(q) / det > 0.0
}

/// Ray-parity inside test, by majority over seven directions (robust to the eye and mouth
/// openings of the body surface).
fn inside_by_rays(p: Vec3, c: &Character) -> bool {
    let dirs = [
        Vec3::new(0.13, 0.97, 0.21),
        Vec3::new(-0.21, -0.95, 0.17),
        Vec3::new(0.96, 0.11, -0.23),
        Vec3::new(-0.93, 0.19, 0.31),
        Vec3::new(0.17, -0.23, 0.95),
        Vec3::new(-0.19, 0.27, -0.94),
        Vec3::new(0.57, 0.58, 0.58),
    ];
    let votes = dirs
        .iter()
        .filter(|d| {
            let d = d.normalize();
            let hits = c
                .indices
                .chunks_exact(3)
                .filter(|t| {
                    let v = |k: usize| c.positions[t[k] as usize];
                    ray_hits(p, d, v(0), v(1), v(2))
                })
                .count();
            hits % 2 == 1
        })
        .count();
    votes * 2 > dirs.len()
}

fn assert_sound(id: &str, b: &Built) {
    let c = &b.character;
    assert!(c.positions.iter().all(|p| p.is_finite()), "{id}");
    assert!(c.indices.iter().all(|&i| (i as usize) < c.positions.len()));
    let min = c.positions.iter().fold(Vec3::INFINITY, |a, p| a.min(*p));
    let max = c
        .positions
        .iter()
        .fold(Vec3::NEG_INFINITY, |a, p| a.max(*p));
    assert!(min.y.abs() < 1e-6, "{id}: feet at {}", min.y);
    assert!(
        (0.4..2.6).contains(&max.y),
        "{id}: implausible height {}",
        max.y
    );
    for j in &c.skeleton.joints {
        let p = j.bind_world.w_axis.truncate();
        assert!(
            p.cmpge(min).all() && p.cmple(max).all(),
            "{id}: {} at {p} outside the bounding box",
            j.name
        );
        assert!(
            inside_by_rays(p, c),
            "{id}: joint {} at {p} is outside the body",
            j.name
        );
    }
    for a in &c.anchors {
        assert!(a.bind_position.cmple(max + 1e-4).all(), "{id}: {}", a.name);
    }
}

#[test]
fn shape_extremes_give_sound_meshes_with_joints_inside() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let builder = Builder::new(&dir).unwrap();
    type Set = fn(&mut MacroParams, f64);
    let sliders: [(&str, Set); 8] = [
        ("gender", |p, v| p.gender = v),
        ("age", |p, v| p.age = v),
        ("muscle", |p, v| p.muscle = v),
        ("weight", |p, v| p.weight = v),
        ("height", |p, v| p.height = v),
        ("proportions", |p, v| p.proportions = v),
        ("breast_size", |p, v| {
            p.gender = 0.0;
            p.breast_size = v
        }),
        ("breast_firmness", |p, v| {
            p.gender = 0.0;
            p.breast_firmness = v
        }),
    ];
    let neutral = builder
        .build(&makehuman::default_specs()[1])
        .unwrap()
        .character;
    for (name, set) in sliders {
        for v in [0.0, 1.0] {
            let mut params = MacroParams::default();
            set(&mut params, v);
            let id = format!("{name}={v}");
            let b = builder
                .build(&CharacterSpec {
                    id: id.clone(),
                    params,
                })
                .unwrap();
            assert_sound(&id, &b);
            if name.starts_with("breast") {
                // The breast targets act: the female body differs from the neutral female.
                let moved = b
                    .character
                    .positions
                    .iter()
                    .zip(&neutral.positions)
                    .filter(|(a, b)| a.distance(**b) > 1e-3)
                    .count();
                assert!(moved > 100, "{id}: only {moved} vertices moved");
            }
        }
    }
    // Corners of the adult cast distribution: small thin woman, tall heavy muscular man.
    let d = cast::ShapeDistribution::default();
    for (id, gender, w, m, h) in [
        ("small", 0.0, d.weight[0], d.muscle[0], d.female_height[0]),
        ("big", 1.0, d.weight[1], d.muscle[1], d.male_height[1]),
    ] {
        let params = MacroParams {
            gender,
            weight: w,
            muscle: m,
            height: h,
            age: cast::age_slider(if id == "small" { 20.0 } else { 70.0 }),
            ..MacroParams::default()
        };
        let b = builder
            .build(&CharacterSpec {
                id: id.into(),
                params,
            })
            .unwrap();
        assert_sound(id, &b);
        eprintln!("{id}: height {:.3} m", cast::height_of(&b));
    }
}

#[test]
fn building_a_character_is_fast() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let t = Instant::now();
    let builder = Builder::new(&dir).unwrap();
    let load = t.elapsed().as_secs_f64();
    let specs = cast::sample_specs(6, 3);
    let mut times = Vec::new();
    for s in &specs {
        let t = Instant::now();
        builder.build(s).unwrap();
        times.push(t.elapsed().as_secs_f64());
    }
    let t = Instant::now();
    makehuman::build(&dir, &specs[0]).unwrap();
    let cold = t.elapsed().as_secs_f64();
    let mean = times.iter().sum::<f64>() / times.len() as f64;
    eprintln!(
        "load {load:.3} s; builds {times:.3?} s (new targets parsed on first use); cold single \
         build (load + parse + build) {cold:.3} s"
    );
    assert!(
        mean < 1.0,
        "a character of a cast took {mean:.3} s on average"
    );
    // Unoptimized test profile on a shared machine: the cold build gets some headroom.
    assert!(cold < 2.0, "one cold build took {cold:.3} s");
}

#[test]
fn cast_files_hold_the_sampled_characters() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let cast = cast::build_cast(&dir, 4, 11, out.path()).unwrap();
    let text = std::fs::read_to_string(out.path().join(cast::CAST_JSON)).unwrap();
    let parsed: CastFile = serde_json::from_str(&text).unwrap();
    assert_eq!(parsed.characters.len(), cast.characters.len());
    for (a, b) in parsed.characters.iter().zip(&cast.characters) {
        assert_eq!((&a.id, &a.file, a.sex), (&b.id, &b.file, b.sex));
        assert!((a.params.weight - b.params.weight).abs() < 1e-12);
        assert!((a.height_m - b.height_m).abs() < 1e-12);
    }
    let specs = cast::sample_specs(4, 11);
    for (e, s) in cast.characters.iter().zip(&specs) {
        assert_eq!(e.id, s.id);
        assert_eq!(e.params, s.params);
        let c = Character::load(&out.path().join(&e.file)).unwrap();
        let top = c.positions.iter().map(|p| p.y).fold(0.0, f32::max) as f64;
        assert!((top - e.height_m).abs() < 1e-4, "{}", e.id);
        assert!(
            (1.35..2.05).contains(&e.height_m),
            "{}: {}",
            e.id,
            e.height_m
        );
    }
    // Same seed, same bytes.
    let again = tempfile::tempdir().unwrap();
    cast::build_cast(&dir, 4, 11, again.path()).unwrap();
    for e in &cast.characters {
        assert_eq!(
            std::fs::read(out.path().join(&e.file)).unwrap(),
            std::fs::read(again.path().join(&e.file)).unwrap()
        );
    }
}

#[test]
fn sampled_heights_span_short_women_to_tall_men() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let builder = Builder::new(&dir).unwrap();
    let mut heights = Vec::new();
    for (spec, sex) in cast::sample_specs_from(&Default::default(), 24, 1) {
        heights.push((sex, cast::height_of(&builder.build(&spec).unwrap())));
    }
    let (lo, hi) = heights
        .iter()
        .fold((9.0f64, 0.0f64), |(l, h), (_, x)| (l.min(*x), h.max(*x)));
    eprintln!("24 sampled heights: {lo:.3}–{hi:.3} m: {heights:.3?}");
    assert!(lo < 1.58 && hi > 1.85, "{lo} {hi}");
}

fn shared_clothes() -> Option<PathBuf> {
    let dir = dihgen_testkit::assets()?.join("makehuman/clothes");
    assert!(dir.is_dir(), "{} missing", dir.display());
    Some(dir)
}

/// Garment vertices (after the body part of `dressed`) that are more than `tol` m inside the
/// body surface `body` (positions and triangles).
fn inside_count(body: &[Vec3], indices: &[u32], garment: &[Vec3], tol: f32) -> (usize, f32) {
    let q = SurfaceQuery::new(body, indices, 0.03).unwrap();
    let mut worst = f32::INFINITY;
    let mut n = 0;
    for p in garment {
        if let Some(d) = q.signed_distance(*p, 0.1) {
            worst = worst.min(d);
            if d < -tol {
                n += 1;
            }
        }
    }
    (n, worst)
}

#[test]
fn mhclo_garments_fit_outside_the_body() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let Some(clothes_dir) = shared_clothes() else {
        return;
    };
    let wardrobe = clothes::Wardrobe::load(&clothes_dir).unwrap();
    assert_eq!(wardrobe.suits.len() + wardrobe.shoes.len(), 8);
    assert_eq!(wardrobe.shoes.len(), 2);
    let builder = Builder::new(&dir).unwrap();
    let specs = makehuman::default_specs();
    let clip = Bvh::load(
        dihgen_testkit::assets()
            .unwrap()
            .join("mocap/cmu/01_01.bvh"),
    )
    .unwrap();
    let mut report = Vec::new();
    for g in wardrobe.suits.iter().chain(&wardrobe.shoes) {
        let spec = if g.name.starts_with("female") {
            &specs[1]
        } else {
            &specs[2]
        };
        let built = builder.build(spec).unwrap();
        let body = &built.character;
        let raw = g.fit(&built.base_positions).unwrap();
        let (raw_n, raw_worst) = inside_count(&body.positions, &body.indices, &raw, 0.005);
        let garment_only = garment_character(&built, g);
        let fitted = &garment_only.positions;
        let (n, worst) = inside_count(&body.positions, &body.indices, fitted, 0.005);
        assert_eq!(
            n,
            0,
            "{}: {n} of {} vertices more than 5 mm inside the body (worst {worst} m)",
            g.name,
            fitted.len()
        );
        // Pushing out only moves vertices that were inside, and not far.
        let moved = raw.iter().zip(fitted).filter(|(a, b)| a != b).count();
        let max_move = raw
            .iter()
            .zip(fitted)
            .map(|(a, b)| a.distance(*b))
            .fold(0.0, f32::max);
        assert!(max_move < 0.03, "{}: moved by {max_move} m", g.name);
        report.push(format!(
            "{}: rest raw fit {raw_n} of {} vertices > 5 mm inside (worst {:.1} mm); {moved} \
             pushed out (max {:.1} mm)",
            g.name,
            raw.len(),
            -1000.0 * raw_worst,
            1000.0 * max_move
        ));

        // Dressed and posed: body and garment skinned with the same pose.
        let dressed = clothes::dress(&built, &[g]).unwrap();
        assert!(dressed.positions.len() > body.positions.len() - g.delete_verts.len());
        let min_y = dressed
            .positions
            .iter()
            .map(|p| p.y)
            .fold(f32::INFINITY, f32::min);
        assert!(min_y.abs() < 1e-6);
        let rt = Retarget::new(&clip, &body.skeleton).unwrap();
        let pose = rt.pose(rt.num_frames() / 2);
        let m = dihgen_synth::skin::skinning_matrices(&body.skeleton, &pose);
        let mut posed_body = Vec::new();
        dihgen_synth::skin::skin(body, &m, Mat4::IDENTITY, &mut posed_body);
        let mut posed_garment = Vec::new();
        dihgen_synth::skin::skin(&garment_only, &m, Mat4::IDENTITY, &mut posed_garment);
        let (n, worst) = inside_count(&posed_body, &body.indices, &posed_garment, 0.005);
        let frac = n as f64 / posed_garment.len() as f64;
        report.push(format!(
            "{}: posed {:.2}% of {} vertices > 5 mm inside (worst {:.1} mm)",
            g.name,
            100.0 * frac,
            posed_garment.len(),
            -1000.0 * worst
        ));
        assert!(frac < 0.1, "{}", report.last().unwrap());
    }
    eprintln!("{}", report.join("\n"));
}

/// The garment alone as a character (fitted, pushed out of the body, skinned; unlifted).
fn garment_character(built: &Built, g: &Garment) -> Character {
    let mut weights = dihgen_synth::character::SkinWeights {
        offsets: vec![0],
        joints: Vec::new(),
        weights: Vec::new(),
    };
    for infl in g.influences(built).unwrap() {
        for (j, w) in infl {
            weights.joints.push(j);
            weights.weights.push(w);
        }
        weights.offsets.push(weights.joints.len() as u32);
    }
    let body = &built.character;
    let surface = SurfaceQuery::new(&body.positions, &body.indices, 0.03).unwrap();
    let mut positions = g.fit(&built.base_positions).unwrap();
    clothes::push_out(&surface, &mut positions);
    Character {
        id: g.name.clone(),
        skeleton: built.character.skeleton.clone(),
        positions,
        indices: g.triangles.iter().flatten().copied().collect(),
        weights,
        anchors: Vec::new(),
    }
}

#[test]
fn dressed_cast_round_trips_through_glb() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let Some(clothes_dir) = shared_clothes() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let t = Instant::now();
    let cast = cast::build_cast_with(
        &dir,
        &cast::CastOptions {
            count: 2,
            seed: 5,
            clothes: Some(clothes_dir),
            outfits: false,
        },
        out.path(),
    )
    .unwrap();
    eprintln!("2 dressed characters in {:.2} s", t.elapsed().as_secs_f64());
    for e in &cast.characters {
        assert_eq!(e.outfit.len(), 2, "{}: {:?}", e.id, e.outfit);
        let sex_ok = match e.sex {
            cast::Sex::Female => !e.outfit[..1].iter().any(|n| n.starts_with("male")),
            cast::Sex::Male => !e.outfit[..1].iter().any(|n| n.starts_with("female")),
        };
        assert!(sex_ok, "{}: {:?}", e.id, e.outfit);
        let c = Character::load(&out.path().join(&e.file)).unwrap();
        assert!(c.positions.len() > 10_000);
        assert!(c.joint_index("Head").is_some());
    }
}
