//! Procedural garments on real shaped MakeHuman bodies (`scripts/fetch-anny.sh`): every kind
//! builds on the extreme shapes as a valid skinned mesh, stays outside the body at rest and
//! mostly outside when posed with CMU frames, changes the silhouette, and is deterministic.
//!
//! `DIHGEN_GARMENT_PNG=<dir>` also writes front and side depth views of the dressed bodies.

use std::path::PathBuf;
use std::time::Instant;

use glam::{Mat4, Vec3};

use dihgen_authoring::clothes::SurfaceQuery;
use dihgen_authoring::garment::{self, HairStyle, Outfit, Piece};
use dihgen_authoring::makehuman::{Builder, Built, CharacterSpec, MacroParams};
use dihgen_synth::bvh::Bvh;
use dihgen_synth::character::Character;
use dihgen_synth::retarget::Retarget;

fn spec(id: &str, params: MacroParams) -> CharacterSpec {
    CharacterSpec {
        id: id.to_string(),
        params,
    }
}

/// The average woman and man and the extremes of each macro (adult ages).
fn shapes() -> Vec<CharacterSpec> {
    let base = |gender: f64| MacroParams {
        gender,
        ..MacroParams::default()
    };
    let mut out = vec![spec("female", base(0.0)), spec("male", base(1.0))];
    type Set = fn(&mut MacroParams, f64);
    let macros: [(&str, Set, [f64; 2]); 6] = [
        ("weight", |p, v| p.weight = v, [0.0, 1.0]),
        ("muscle", |p, v| p.muscle = v, [0.0, 1.0]),
        ("height", |p, v| p.height = v, [0.0, 1.0]),
        ("proportions", |p, v| p.proportions = v, [0.0, 1.0]),
        ("age", |p, v| p.age = v, [0.42, 1.0]),
        ("breast", |p, v| p.breast_size = v, [0.0, 1.0]),
    ];
    for (k, (name, set, values)) in macros.iter().enumerate() {
        for (i, v) in values.iter().enumerate() {
            let mut p = base(if (k + i) % 2 == 0 { 0.0 } else { 1.0 });
            set(&mut p, *v);
            out.push(spec(&format!("{name}_{v}"), p));
        }
    }
    out
}

fn outfits() -> Vec<Outfit> {
    let o = |pieces: Vec<Piece>| Outfit {
        pieces,
        hide_covered: true,
    };
    vec![
        o(vec![
            Piece::Trousers {
                length: 1.0,
                ease: 0.02,
                hang: 0.8,
            },
            Piece::Pullover {
                length: 0.0,
                ease: 0.03,
                sleeve: 1.0,
                hang: 0.8,
            },
            Piece::Shoes {
                sole: 0.02,
                shaft: 0.0,
                ease: 0.008,
            },
            Piece::Hair {
                style: HairStyle::Short,
                volume: 0.012,
                length: 0.0,
            },
        ]),
        o(vec![
            Piece::Skirt {
                length: 0.35,
                ease: 0.02,
                flare: 0.15,
            },
            Piece::Pullover {
                length: -0.1,
                ease: 0.015,
                sleeve: 0.3,
                hang: 0.3,
            },
            Piece::Shoes {
                sole: 0.015,
                shaft: 0.25,
                ease: 0.006,
            },
            Piece::Hair {
                style: HairStyle::Long,
                volume: 0.025,
                length: 0.3,
            },
        ]),
        o(vec![
            Piece::Dress {
                length: 0.85,
                ease: 0.015,
                flare: 0.2,
                sleeve: 0.0,
            },
            Piece::Hair {
                style: HairStyle::Bob,
                volume: 0.03,
                length: 0.0,
            },
        ]),
        o(vec![
            Piece::Trousers {
                length: 0.95,
                ease: 0.01,
                hang: 0.0,
            },
            Piece::Pullover {
                length: 0.05,
                ease: 0.02,
                sleeve: 0.9,
                hang: 0.5,
            },
            Piece::Coat {
                length: 0.75,
                ease: 0.055,
                flare: 0.1,
                sleeve: 0.95,
                open: 0.6,
            },
            Piece::Shoes {
                sole: 0.025,
                shaft: 0.0,
                ease: 0.01,
            },
        ]),
    ]
}

/// Vertices of `points` more than `tol` inside the surface, and the deepest signed distance.
fn inside(body: &[Vec3], indices: &[u32], points: &[Vec3], tol: f32) -> (usize, f32) {
    let q = SurfaceQuery::new(body, indices, 0.03).unwrap();
    let mut worst = f32::INFINITY;
    let mut n = 0;
    for p in points {
        // Two stages, for speed: the nearest vertex within 3 cm, else within 10 cm.
        if let Some(d) = q
            .signed_distance(*p, 0.03)
            .or_else(|| q.signed_distance(*p, 0.1))
        {
            worst = worst.min(d);
            if d < -tol {
                n += 1;
            }
        }
    }
    (n, worst)
}

fn assert_valid(c: &Character, what: &str) {
    assert!(c.positions.iter().all(|p| p.is_finite()), "{what}");
    assert!(
        !c.indices.is_empty() && c.indices.len().is_multiple_of(3),
        "{what}"
    );
    assert!(c.indices.iter().all(|&i| (i as usize) < c.positions.len()));
    assert_eq!(c.weights.len(), c.positions.len(), "{what}");
    for v in 0..c.positions.len() {
        let (j, w) = c.weights.influences(v);
        assert!(!j.is_empty(), "{what}: vertex {v} unweighted");
        let sum: f32 = w.iter().sum();
        assert!((sum - 1.0).abs() < 1e-4, "{what}: vertex {v} sum {sum}");
        assert!(j.iter().all(|&j| (j as usize) < c.skeleton.joints.len()));
    }
    // Every vertex has a normal (no vertex only on degenerate triangles).
    dihgen_authoring::glb::vertex_normals(&c.positions, &c.indices).unwrap();
}

/// Front and side orthographic depth views (garment vertices brighter) as one PNG.
fn snapshot(name: &str, c: &Character, garment_from: usize) {
    let Some(dir) = std::env::var_os("DIHGEN_GARMENT_PNG") else {
        return;
    };
    let (w, h, px) = (240usize, 440usize, 0.0045f32);
    let mut img = image::RgbImage::new(2 * w as u32, h as u32);
    for view in 0..2 {
        let mut zbuf = vec![f32::NEG_INFINITY; w * h];
        let mut col = vec![[0u8; 3]; w * h];
        let proj = |p: Vec3| {
            let (x, depth) = if view == 0 { (p.x, p.z) } else { (p.z, -p.x) };
            (x / px + w as f32 / 2.0, (2.0 - p.y) / px - 20.0, depth)
        };
        for tri in c.indices.chunks_exact(3) {
            let a = proj(c.positions[tri[0] as usize]);
            let b = proj(c.positions[tri[1] as usize]);
            let d = proj(c.positions[tri[2] as usize]);
            let garment = tri[0] as usize >= garment_from;
            let (x0, x1) = (
                a.0.min(b.0).min(d.0).floor() as i32,
                a.0.max(b.0).max(d.0).ceil() as i32,
            );
            let (y0, y1) = (
                a.1.min(b.1).min(d.1).floor() as i32,
                a.1.max(b.1).max(d.1).ceil() as i32,
            );
            let area = (b.0 - a.0) * (d.1 - a.1) - (d.0 - a.0) * (b.1 - a.1);
            if area.abs() < 1e-9 {
                continue;
            }
            for y in y0.max(0)..=y1.min(h as i32 - 1) {
                for x in x0.max(0)..=x1.min(w as i32 - 1) {
                    let (fx, fy) = (x as f32 + 0.5, y as f32 + 0.5);
                    let w0 = ((b.0 - fx) * (d.1 - fy) - (d.0 - fx) * (b.1 - fy)) / area;
                    let w1 = ((d.0 - fx) * (a.1 - fy) - (a.0 - fx) * (d.1 - fy)) / area;
                    let w2 = 1.0 - w0 - w1;
                    if w0 < 0.0 || w1 < 0.0 || w2 < 0.0 {
                        continue;
                    }
                    let z = w0 * a.2 + w1 * b.2 + w2 * d.2;
                    let i = y as usize * w + x as usize;
                    if z > zbuf[i] {
                        zbuf[i] = z;
                        let shade = (128.0 + 300.0 * z).clamp(30.0, 255.0) as u8;
                        col[i] = if garment {
                            [shade, shade / 2, 40]
                        } else {
                            [shade; 3]
                        };
                    }
                }
            }
        }
        for y in 0..h {
            for x in 0..w {
                img.put_pixel((view * w + x) as u32, y as u32, image::Rgb(col[y * w + x]));
            }
        }
    }
    let dir = PathBuf::from(dir);
    std::fs::create_dir_all(&dir).unwrap();
    img.save(dir.join(format!("{name}.png"))).unwrap();
}

/// Triangles of the dressed character that are body triangles.
fn body_triangles(d: &garment::Dressed) -> usize {
    let from = d.garments.first().map_or(usize::MAX, |g| g.1.start) as u32;
    d.character
        .indices
        .chunks_exact(3)
        .filter(|t| t[0] < from)
        .count()
}

fn garment_positions(d: &garment::Dressed) -> Vec<Vec3> {
    let from = d
        .garments
        .first()
        .map_or(d.character.positions.len(), |g| g.1.start);
    d.character.positions[from..]
        .iter()
        .map(|p| *p - Vec3::new(0.0, d.lift, 0.0))
        .collect()
}

#[test]
fn every_kind_builds_on_extreme_shapes_outside_the_body() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let builder = Builder::new(&dir).unwrap();
    let mut report = Vec::new();
    for s in shapes() {
        let built = builder.build(&s).unwrap();
        let body = &built.character;
        for (k, outfit) in outfits().iter().enumerate() {
            let what = format!("{} outfit {k} {:?}", s.id, outfit.names());
            let d = garment::dress(&built, outfit).unwrap();
            assert_valid(&d.character, &what);
            assert_eq!(d.garments.len(), outfit.pieces.len(), "{what}");
            let names: Vec<&str> = d.garments.iter().map(|g| g.0.as_str()).collect();
            assert_eq!(names, outfit.names(), "{what}");
            let min_y = d
                .character
                .positions
                .iter()
                .map(|p| p.y)
                .fold(f32::INFINITY, f32::min);
            assert!(min_y.abs() < 1e-5, "{what}: lowest vertex at {min_y}");
            let garments = garment_positions(&d);
            let (n, worst) = inside(&body.positions, &body.indices, &garments, 0.005);
            report.push(format!(
                "{what}: {} garment vertices, {} body triangles kept (change), {n} > 5 mm inside \
                 (deepest {:.1} mm)",
                garments.len(),
                body_triangles(&d) as i64 - (body.indices.len() / 3) as i64,
                -1000.0 * worst.min(0.0)
            ));
            assert_eq!(n, 0, "{}", report.last().unwrap());
            snapshot(
                &format!("{}_{k}", s.id),
                &d.character,
                d.garments[0].1.start,
            );
        }
    }
    eprintln!("{}", report.join("\n"));
}

/// The built body lifted like a dressed character (same skeleton, all body triangles).
fn lifted_body(built: &Built, lift: f32) -> Character {
    let up = Vec3::new(0.0, lift, 0.0);
    let mut c = built.character.clone();
    c.positions.iter_mut().for_each(|p| *p += up);
    for j in &mut c.skeleton.joints {
        j.bind_world.w_axis += up.extend(0.0);
    }
    c
}

fn female_and_male(builder: &Builder) -> [Built; 2] {
    let s = shapes();
    [builder.build(&s[0]).unwrap(), builder.build(&s[1]).unwrap()]
}

#[test]
fn posed_garments_stay_mostly_outside_the_body() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let builder = Builder::new(&dir).unwrap();
    let bodies = female_and_male(&builder);
    let clips: Vec<(&str, Bvh)> = ["01_01.bvh", "131_01.bvh"]
        .iter()
        .map(|f| (*f, Bvh::load(assets.join("mocap/cmu").join(f)).unwrap()))
        .collect();
    let mut report = Vec::new();
    let mut worst_frac = 0.0f64;
    let mut all = Vec::new();
    for (b, built) in bodies.iter().enumerate() {
        for (k, outfit) in outfits().iter().enumerate() {
            let d = garment::dress(built, outfit).unwrap();
            let body = lifted_body(built, d.lift);
            assert_eq!(body.skeleton, d.character.skeleton);
            for (file, clip) in &clips {
                let rt = Retarget::new(clip, &d.character.skeleton).unwrap();
                for f in [0.2, 0.5, 0.8] {
                    let frame = ((rt.num_frames() - 1) as f64 * f) as usize;
                    let pose = rt.pose(frame);
                    let m = dihgen_synth::skin::skinning_matrices(&body.skeleton, &pose);
                    let mut posed_body = Vec::new();
                    dihgen_synth::skin::skin(&body, &m, Mat4::IDENTITY, &mut posed_body);
                    let mut posed = Vec::new();
                    dihgen_synth::skin::skin(&d.character, &m, Mat4::IDENTITY, &mut posed);
                    for (name, range) in &d.garments {
                        let (n, worst) =
                            inside(&posed_body, &body.indices, &posed[range.clone()], 0.005);
                        let frac = n as f64 / range.len() as f64;
                        worst_frac = worst_frac.max(frac);
                        report.push(format!(
                            "{} outfit {k} {file} frame {frame} {name}: {:.2} % of {} vertices \
                             > 5 mm inside (deepest {:.0} mm)",
                            ["female", "male"][b],
                            100.0 * frac,
                            range.len(),
                            -1000.0 * worst.min(0.0)
                        ));
                        all.push(frac);
                    }
                }
            }
        }
    }
    let mean = all.iter().sum::<f64>() / all.len() as f64;
    eprintln!(
        "{}\nposed garment vertices > 5 mm inside the body: mean {:.2} %, worst {:.2} % over {} \
         garment poses",
        report.join("\n"),
        100.0 * mean,
        100.0 * worst_frac,
        all.len()
    );
    assert!(mean < 0.02 && worst_frac < 0.15);
}

/// Largest |x| and z extent of points within `dy` of height `y`.
fn extent(points: &[Vec3], y: f32, dy: f32) -> (f32, f32, f32) {
    let sel = points.iter().filter(|p| (p.y - y).abs() <= dy);
    sel.fold(
        (0.0f32, f32::INFINITY, f32::NEG_INFINITY),
        |(x, z0, z1), p| (x.max(p.x.abs()), z0.min(p.z), z1.max(p.z)),
    )
}

#[test]
fn garments_change_the_silhouette() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let builder = Builder::new(&dir).unwrap();
    let [female, male] = female_and_male(&builder);
    let body_f = &female.character.positions;
    let o = outfits();

    // Skirt: the hem ring is much wider than the legs at its height.
    let d = garment::dress(&female, &o[1]).unwrap();
    let lifted = |r: &std::ops::Range<usize>| -> Vec<Vec3> {
        d.character.positions[r.clone()]
            .iter()
            .map(|p| *p - Vec3::new(0.0, d.lift, 0.0))
            .collect()
    };
    let part = |name: &str| d.garments.iter().find(|g| g.0 == name).unwrap().1.clone();
    let skirt = lifted(&part("skirt"));
    let hem_y = skirt.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    let (skirt_x, skirt_z0, skirt_z1) = extent(&skirt, hem_y, 0.005);
    let (legs_x, legs_z0, legs_z1) = extent(body_f, hem_y, 0.01);
    eprintln!("skirt hem at {hem_y:.3} m: half width {skirt_x:.3} vs legs {legs_x:.3}; depth {:.3} vs {:.3}", skirt_z1 - skirt_z0, legs_z1 - legs_z0);
    assert!(skirt_x > legs_x + 0.08, "{skirt_x} vs {legs_x}");
    assert!(skirt_z1 - skirt_z0 > legs_z1 - legs_z0 + 0.15);
    // Long hair hangs below the neck, behind the back.
    let hair = lifted(&part("hair_long"));
    let neck = female.character.skeleton.joints[female.character.joint_index("Neck").unwrap()]
        .bind_world
        .w_axis;
    let hair_low = hair.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    assert!(
        hair_low < neck.y - 0.2,
        "hair ends at {hair_low}, neck at {}",
        neck.y
    );
    // Boots: soles lift the character by the sole thickness.
    assert!((d.lift - 0.015).abs() < 0.006, "lift {}", d.lift);

    // Coat: the hem is wider than the legs, and longer than the pullover.
    let d = garment::dress(&male, &o[3]).unwrap();
    let coat: Vec<Vec3> = d.character.positions
        [d.garments.iter().find(|g| g.0 == "coat").unwrap().1.clone()]
    .iter()
    .map(|p| *p - Vec3::new(0.0, d.lift, 0.0))
    .collect();
    let hem_y = coat.iter().map(|p| p.y).fold(f32::INFINITY, f32::min);
    let (coat_x, _, _) = extent(&coat, hem_y, 0.005);
    let (legs_x, _, _) = extent(&male.character.positions, hem_y, 0.01);
    eprintln!("coat hem at {hem_y:.3} m: half width {coat_x:.3} vs legs {legs_x:.3}");
    assert!(coat_x > legs_x + 0.05);
    assert!(hem_y < 0.5, "coat hem at {hem_y}");
    // Loose pullover: wider than the waist, which it hangs over.
    let d = garment::dress(&female, &o[0]).unwrap();
    let top: Vec<Vec3> = d.character.positions[d
        .garments
        .iter()
        .find(|g| g.0 == "pullover")
        .unwrap()
        .1
        .clone()]
    .iter()
    .map(|p| *p - Vec3::new(0.0, d.lift, 0.0))
    .collect();
    let spine = female.character.skeleton.joints[female.character.joint_index("Spine").unwrap()]
        .bind_world
        .w_axis;
    let (_, tz0, tz1) = extent(&top, spine.y, 0.01);
    let (_, bz0, bz1) = extent(body_f, spine.y, 0.01);
    eprintln!(
        "pullover depth at the waist {:.3} vs body {:.3}",
        tz1 - tz0,
        bz1 - bz0
    );
    assert!(tz1 - tz0 > bz1 - bz0 + 0.05);
}

#[test]
fn dressing_is_deterministic_and_fast() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let spec = &shapes()[0];
    let outfit = &outfits()[1];
    let t = Instant::now();
    let builder = Builder::new(&dir).unwrap();
    let load = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let built = builder.build(spec).unwrap();
    let shape = t.elapsed().as_secs_f64();
    let t = Instant::now();
    let a = garment::dress(&built, outfit).unwrap();
    let dressing = t.elapsed().as_secs_f64();
    eprintln!(
        "load {load:.2} s, shape {shape:.3} s, dress {dressing:.3} s ({} vertices, {} triangles)",
        a.character.positions.len(),
        a.character.indices.len() / 3
    );
    let other = Builder::new(&dir).unwrap().build(spec).unwrap();
    let b = garment::dress(&other, outfit).unwrap();
    let extras = serde_json::to_value(outfit).unwrap();
    let bytes = |c: &Character| dihgen_authoring::glb::to_glb(c, &extras).unwrap();
    assert!(bytes(&a.character) == bytes(&b.character));
    assert_eq!(a.garments, b.garments);
    // A different outfit gives a different character.
    let c = garment::dress(&built, &outfits()[0]).unwrap();
    assert!(bytes(&a.character) != bytes(&c.character));
    assert!(dressing < 10.0, "dressing took {dressing} s");
}

#[test]
fn cast_build_samples_and_records_outfits() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let out = tempfile::tempdir().unwrap();
    let t = Instant::now();
    let opts = dihgen_authoring::cast::CastOptions {
        count: 4,
        seed: 9,
        clothes: None,
        outfits: true,
    };
    let cast = dihgen_authoring::cast::build_cast_with(&dir, &opts, out.path()).unwrap();
    eprintln!("4 dressed characters in {:.2} s", t.elapsed().as_secs_f64());
    let json: dihgen_authoring::cast::CastFile = serde_json::from_str(
        &std::fs::read_to_string(out.path().join(dihgen_authoring::cast::CAST_JSON)).unwrap(),
    )
    .unwrap();
    for (a, b) in json.characters.iter().zip(&cast.characters) {
        assert_eq!((&a.outfit, &a.garments), (&b.outfit, &b.garments));
    }
    for e in &cast.characters {
        let o = e
            .garments
            .as_ref()
            .unwrap_or_else(|| panic!("{}: no outfit", e.id));
        assert_eq!(e.outfit, o.names());
        assert!(!o.pieces.is_empty());
        let c = Character::load(&out.path().join(&e.file)).unwrap();
        assert_valid(&c, &e.id);
    }
}
