//! The committed default cast (`characters/`): 24 shaped MakeHuman characters of both sexes,
//! 1.50–1.95 m tall, thin to heavy, decimated and compactly encoded to keep the repository and
//! the binary light, plus `cast.json` and the `README.md` listing every character.
//!
//! Everything is a pure function of the constants below and the mpfb2 data, so
//! `dihgen character build --default-cast` regenerates the folder byte for byte.
//!
//! The plan ([`default_cast_plan`]) stratifies instead of sampling freely, so even 24
//! characters cover the ranges: 12 women with target heights evenly from 1.50 to 1.80 m and 12
//! men from 1.62 to 1.95 m, alternating; weight, muscle, age (20–70 years) and proportions take
//! 12 evenly spaced levels per sex in independent shuffled orders; race weights and the female
//! breast sliders are uniform; outfits are drawn by [`sample_outfit`]. The height slider is then solved per body (secant steps on the
//! built mesh) so the body reaches its target height within 2 mm.

use std::fmt::Write as _;
use std::path::Path;

use anyhow::{ensure, Context, Result};

use dihgen_format::atomic::write_atomic;
use dihgen_synth::character::Character;
use dihgen_types::rng::Rng;

use crate::cast::{age_slider, age_years, height_of, CastEntry, CastFile, Sex, ShapeDistribution};
use crate::decimate::{decimate, DecimateOptions};
use crate::garment::{dress, sample_outfit, Outfit, OUTFIT_SEED};
use crate::glb::GlbOptions;
use crate::makehuman::{Builder, Built, CharacterSpec, MacroParams};

/// Seed of every random choice of the default cast.
pub(crate) const DEFAULT_CAST_SEED: u64 = 20_260_313;
/// Characters per sex.
pub(crate) const PER_SEX: usize = 12;
/// Target body heights (meters) of the shortest and tallest woman and man.
pub(crate) const FEMALE_HEIGHTS: [f64; 2] = [1.50, 1.80];
/// See [`FEMALE_HEIGHTS`].
pub(crate) const MALE_HEIGHTS: [f64; 2] = [1.62, 1.95];
/// Triangles each decimated character keeps.
pub(crate) const TARGET_TRIANGLES: usize = 12000;
/// Tolerance of the height fit, meters.
const HEIGHT_TOLERANCE: f64 = 0.002;

/// One planned character of the default cast.
#[derive(Debug, Clone, PartialEq)]
pub struct Planned {
    pub spec: CharacterSpec,
    pub sex: Sex,
    /// Body height (meters, without hair or shoes) the height slider is solved for.
    pub target_height_m: f64,
    /// What the character wears.
    pub outfit: Outfit,
}

/// `n` evenly spaced levels in `[lo, hi]` (cell centres), in an order shuffled by `rng`.
fn levels(n: usize, lo: f64, hi: f64, rng: &mut Rng) -> Vec<f64> {
    let mut v: Vec<f64> = (0..n)
        .map(|i| lo + (hi - lo) * (i as f64 + 0.5) / n as f64)
        .collect();
    for i in (1..n).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        v.swap(i, j);
    }
    v
}

/// MakeHuman's height slider for a young average body of `sex` and `height` meters (piecewise
/// linear: women 1.22 / 1.59 / 2.31 m, men 1.36 / 1.73 / 2.45 m at sliders 0 / 0.5 / 1).
fn height_guess(sex: Sex, height: f64) -> f64 {
    let (h0, h5, h1) = match sex {
        Sex::Female => (1.22, 1.59, 2.31),
        Sex::Male => (1.36, 1.73, 2.45),
    };
    let s = if height < h5 {
        0.5 * (height - h0) / (h5 - h0)
    } else {
        0.5 + 0.5 * (height - h5) / (h1 - h5)
    };
    s.clamp(0.0, 1.0)
}

/// The characters of the default cast, in file order (`f01`, `m01`, `f02`, ...).
pub fn default_cast_plan() -> Vec<Planned> {
    let dist = ShapeDistribution::default();
    let mut out = Vec::with_capacity(2 * PER_SEX);
    let mut per_sex = Vec::new();
    for (k, sex) in [Sex::Female, Sex::Male].into_iter().enumerate() {
        let mut rng = Rng::for_item(DEFAULT_CAST_SEED, k as u64);
        let heights = match sex {
            Sex::Female => FEMALE_HEIGHTS,
            Sex::Male => MALE_HEIGHTS,
        };
        let weight = levels(PER_SEX, dist.weight[0], dist.weight[1], &mut rng);
        let muscle = levels(PER_SEX, dist.muscle[0], dist.muscle[1], &mut rng);
        let age = levels(PER_SEX, dist.age_years[0], dist.age_years[1], &mut rng);
        let proportions = levels(PER_SEX, dist.proportions[0], dist.proportions[1], &mut rng);
        let planned: Vec<Planned> = (0..PER_SEX)
            .map(|i| {
                let mut rng = Rng::for_item(DEFAULT_CAST_SEED ^ 0x5eed, (k * PER_SEX + i) as u64);
                let mut race = [rng.f64(), rng.f64(), rng.f64()];
                let sum: f64 = race.iter().sum::<f64>().max(1e-9);
                race.iter_mut().for_each(|r| *r /= sum);
                let (gender, breast_size, breast_firmness) = match sex {
                    Sex::Female => (
                        rng.uniform(dist.female_gender[0], dist.female_gender[1]),
                        rng.uniform(dist.breast_size[0], dist.breast_size[1]),
                        rng.uniform(dist.breast_firmness[0], dist.breast_firmness[1]),
                    ),
                    Sex::Male => (
                        rng.uniform(dist.male_gender[0], dist.male_gender[1]),
                        0.5,
                        0.5,
                    ),
                };
                let t = i as f64 / (PER_SEX - 1) as f64;
                let tag = match sex {
                    Sex::Female => 'f',
                    Sex::Male => 'm',
                };
                Planned {
                    spec: CharacterSpec {
                        id: format!("{tag}{:02}", i + 1),
                        params: MacroParams {
                            gender,
                            age: age_slider(age[i]),
                            muscle: muscle[i],
                            weight: weight[i],
                            height: height_guess(sex, heights[0] + t * (heights[1] - heights[0])),
                            proportions: proportions[i],
                            race,
                            breast_size,
                            breast_firmness,
                        },
                    },
                    sex,
                    target_height_m: heights[0] + t * (heights[1] - heights[0]),
                    outfit: Outfit::default(),
                }
            })
            .collect();
        per_sex.push(planned);
    }
    let (women, men) = (per_sex.remove(0), per_sex.remove(0));
    for (w, m) in women.into_iter().zip(men) {
        out.push(w);
        out.push(m);
    }
    for (i, p) in out.iter_mut().enumerate() {
        let mut rng = Rng::for_item(DEFAULT_CAST_SEED ^ OUTFIT_SEED, i as u64);
        p.outfit = sample_outfit(p.sex, &mut rng);
    }
    out
}

/// Builds `spec` with its height slider solved so the body is `target` meters tall (secant
/// steps from MakeHuman's roughly linear slider-to-height relation); returns the build and the
/// sliders it used.
pub(crate) fn fit_height(
    builder: &Builder,
    spec: &CharacterSpec,
    target: f64,
) -> Result<(Built, MacroParams)> {
    let mut spec = spec.clone();
    let mut prev: Option<(f64, f64)> = None;
    let mut last = None;
    for _ in 0..6 {
        let used = spec.params;
        let built = builder.build(&spec)?;
        let h = height_of(&built);
        let s = spec.params.height;
        if (h - target).abs() <= HEIGHT_TOLERANCE {
            return Ok((built, spec.params));
        }
        // MakeHuman's height grows about 0.74 m per slider unit below 0.5, 1.44 m above.
        let slope = match prev {
            Some((s0, h0)) if (s - s0).abs() > 1e-9 && (h - h0).abs() > 1e-6 => (h - h0) / (s - s0),
            _ if s < 0.5 => 0.74,
            _ => 1.44,
        };
        prev = Some((s, h));
        spec.params.height = (s + (target - h) / slope).clamp(0.0, 1.0);
        last = Some((built, used));
    }
    let (built, used) = last.expect("at least one build");
    let h = height_of(&built);
    ensure!(
        (h - target).abs() <= 5.0 * HEIGHT_TOLERANCE,
        "character '{}': height {h:.4} m after 6 steps, target {target:.4} m",
        spec.id
    );
    Ok((built, used))
}

/// A built member of the default cast: the decimated character and its record.
pub struct Member {
    /// The decimated character, as committed.
    pub character: Character,
    /// The same character before decimation.
    pub full: Character,
    pub entry: CastEntry,
    /// The scene extras written to its glTF file.
    pub extras: serde_json::Value,
}

/// Shapes, dresses and decimates one planned character.
pub fn build_member(builder: &Builder, planned: &Planned) -> Result<Member> {
    let (built, params) = fit_height(builder, &planned.spec, planned.target_height_m)?;
    let height_m = height_of(&built);
    let full = if planned.outfit.pieces.is_empty() {
        built.character
    } else {
        dress(&built, &planned.outfit)
            .with_context(|| format!("cannot dress character '{}'", planned.spec.id))?
            .character
    };
    let (character, _) = decimate(
        &full,
        &DecimateOptions {
            target_triangles: TARGET_TRIANGLES,
            ..Default::default()
        },
    )
    .with_context(|| format!("cannot decimate character '{}'", planned.spec.id))?;
    let outfit = planned.outfit.names();
    let entry = CastEntry {
        id: planned.spec.id.clone(),
        file: format!("{}.glb", planned.spec.id),
        sex: planned.sex,
        age_years: age_years(params.age),
        height_m,
        params,
        outfit: outfit.clone(),
        garments: Some(planned.outfit.clone()),
    };
    let extras = serde_json::json!({
        "params": params,
        "outfit": outfit,
        "garments": planned.outfit,
        "sex": planned.sex,
        "height_m": height_m,
    });
    Ok(Member {
        character,
        full,
        entry,
        extras,
    })
}

/// Builds the whole default cast into `out_dir`: `<id>.glb`, `cast.json` and `README.md`.
pub fn build_default_cast(mpfb2: &Path, out_dir: &Path) -> Result<CastFile> {
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let builder = Builder::new(mpfb2)?;
    let mut characters = Vec::new();
    let mut sizes = Vec::new();
    for planned in default_cast_plan() {
        let m = build_member(&builder, &planned)?;
        let path = out_dir.join(&m.entry.file);
        let bytes = crate::glb::to_glb_with(&m.character, &m.extras, &GlbOptions::compact())?;
        write_if_changed(&path, &bytes)?;
        sizes.push(bytes.len());
        characters.push(m.entry);
    }
    let cast = CastFile {
        seed: DEFAULT_CAST_SEED,
        distribution: ShapeDistribution::default(),
        characters,
    };
    let text = serde_json::to_string_pretty(&cast)? + "\n";
    write_if_changed(&out_dir.join(crate::cast::CAST_JSON), text.as_bytes())?;
    // The README is made from cast.json as read back, exactly like its test does.
    let cast: CastFile = serde_json::from_str(&text)?;
    write_if_changed(
        &out_dir.join("README.md"),
        readme_text(&cast, &sizes).as_bytes(),
    )?;
    Ok(cast)
}

/// Writes `bytes` to `path` unless it already holds them (keeps the timestamps of unchanged
/// files, so the embedding build script does not rerun).
fn write_if_changed(path: &Path, bytes: &[u8]) -> Result<()> {
    if std::fs::read(path).is_ok_and(|old| old == bytes) {
        return Ok(());
    }
    write_atomic(path, bytes)
}

/// Byte size of a number with thin groups (`1 131 556`).
fn grouped(n: usize) -> String {
    let s = n.to_string();
    let mut out = String::new();
    for (i, c) in s.chars().enumerate() {
        if i > 0 && (s.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

/// The `characters/README.md` of a cast whose files have the given sizes (bytes).
pub fn readme_text(cast: &CastFile, sizes: &[usize]) -> String {
    let mut s = String::new();
    let total: usize = sizes.iter().sum();
    s.push_str(include_str!("default_cast_readme_head.md"));
    writeln!(
        s,
        "\n## The characters\n\n{} characters, {} bytes in all (seed {}).\n",
        cast.characters.len(),
        grouped(total),
        cast.seed
    )
    .unwrap();
    s.push_str(
        "| file | sex | height | age | gender | weight | muscle | proportions | race (Af/As/Ca) | breast size/firmness | outfit | bytes |\n",
    );
    s.push_str("|---|---|---|---|---|---|---|---|---|---|---|---|\n");
    for (c, size) in cast.characters.iter().zip(sizes) {
        let p = &c.params;
        let outfit = if c.outfit.is_empty() {
            "none".to_string()
        } else {
            c.outfit.join(", ")
        };
        let sex = match c.sex {
            Sex::Female => "F",
            Sex::Male => "M",
        };
        writeln!(
            s,
            "| `{}` | {sex} | {:.3} m | {:.0} | {:.4} | {:.4} | {:.4} | {:.4} | {:.2}/{:.2}/{:.2} | {:.2}/{:.2} | {outfit} | {} |",
            c.file,
            c.height_m,
            c.age_years,
            p.gender,
            p.weight,
            p.muscle,
            p.proportions,
            p.race[0],
            p.race[1],
            p.race[2],
            p.breast_size,
            p.breast_firmness,
            grouped(*size)
        )
        .unwrap();
    }
    s
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plan_is_balanced_stratified_and_deterministic() {
        let plan = default_cast_plan();
        assert_eq!(plan, default_cast_plan());
        assert_eq!(plan.len(), 2 * PER_SEX);
        for (i, p) in plan.iter().enumerate() {
            let want = if i % 2 == 0 { Sex::Female } else { Sex::Male };
            assert_eq!(p.sex, want, "{}", p.spec.id);
            let years = age_years(p.spec.params.age);
            assert!((20.0..=70.0).contains(&years), "{}: {years}", p.spec.id);
        }
        for sex in [Sex::Female, Sex::Male] {
            let mut w: Vec<f64> = plan
                .iter()
                .filter(|p| p.sex == sex)
                .map(|p| p.spec.params.weight)
                .collect();
            w.sort_by(f64::total_cmp);
            assert!(w[0] < 0.1 && w[PER_SEX - 1] > 0.9, "{w:?}");
            w.dedup();
            assert_eq!(w.len(), PER_SEX);
        }
        let (lo, hi) = plan.iter().fold((9.0f64, 0.0f64), |(lo, hi), p| {
            (lo.min(p.target_height_m), hi.max(p.target_height_m))
        });
        assert_eq!((lo, hi), (1.50, 1.95));
        // Varied outfits: every kind of garment is worn by someone.
        let names: Vec<String> = plan.iter().flat_map(|p| p.outfit.names()).collect();
        for kind in [
            "skirt", "dress", "coat", "pullover", "trousers", "shoes", "hair",
        ] {
            assert!(
                names.iter().any(|n| n.starts_with(kind)),
                "nobody wears a {kind}: {names:?}"
            );
        }
    }

    #[test]
    fn sizes_are_grouped_by_thousands() {
        assert_eq!(grouped(1_131_556), "1 131 556");
        assert_eq!(grouped(999), "999");
        assert_eq!(grouped(1000), "1 000");
    }
}
