//! Random casts of MakeHuman characters: a documented distribution over the macro sliders
//! ([`sample_specs`]) and the writer of a cast folder ([`build_cast`]).
//!
//! The distribution ([`ShapeDistribution::default`]) covers adult women and men of varied height
//! and build; each slider is drawn independently:
//! - sex: alternating female / male (the first one by the seed), so any cast is balanced;
//! - `gender`: U[0, 0.1] for women, U[0.9, 1] for men (MakeHuman's fully female / male ends,
//!   with a little androgyny);
//! - `age`: age in years U[20, 70], mapped with MakeHuman's scale (slider 0.1875 = 11 years,
//!   0.5 = 25 years, 1 = 90 years, linear in between);
//! - `muscle`: U[0.1, 0.9]; `weight`: U[0.05, 0.95] (thin to heavy);
//! - `height`: U[0.34, 0.65] for women, U[0.35, 0.69] for men. MakeHuman's height is
//!   piecewise linear in the slider (average young woman: 1.22 m at 0, 1.59 m at 0.5, 2.31 m
//!   at 1; man: 1.36, 1.73, 2.45 m), so these ranges give about 1.47–1.80 m for women and
//!   1.62–1.97 m for men, give or take a few cm from the other sliders (the realized height of
//!   every character is recorded in `cast.json`);
//! - `proportions`: U[0.3, 1];
//! - `race`: three U[0, 1] weights, normalized;
//! - `breast_size` U[0.1, 0.9] and `breast_firmness` U[0.2, 0.8] for women; 0.5 (neutral, and
//!   without effect for the male share anyway) for men.

use std::path::{Path, PathBuf};

use anyhow::{ensure, Context, Result};
use serde::{Deserialize, Serialize};

use dihgen_types::rng::Rng;

use crate::makehuman::{Builder, Built, CharacterSpec, MacroParams};

/// Name of the parameter file [`build_cast`] writes next to the characters.
pub const CAST_JSON: &str = "cast.json";

/// Ranges of the shape distribution (see the module documentation).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct ShapeDistribution {
    pub female_gender: [f64; 2],
    pub male_gender: [f64; 2],
    pub age_years: [f64; 2],
    pub muscle: [f64; 2],
    pub weight: [f64; 2],
    pub female_height: [f64; 2],
    pub male_height: [f64; 2],
    pub proportions: [f64; 2],
    pub breast_size: [f64; 2],
    pub breast_firmness: [f64; 2],
}

impl Default for ShapeDistribution {
    fn default() -> Self {
        Self {
            female_gender: [0.0, 0.1],
            male_gender: [0.9, 1.0],
            age_years: [20.0, 70.0],
            muscle: [0.1, 0.9],
            weight: [0.05, 0.95],
            female_height: [0.34, 0.65],
            male_height: [0.35, 0.69],
            proportions: [0.3, 1.0],
            breast_size: [0.1, 0.9],
            breast_firmness: [0.2, 0.8],
        }
    }
}

/// Biological sex of a sampled body (which end of the gender slider it was drawn from).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Sex {
    Female,
    Male,
}

/// MakeHuman's age slider for an age in years (0.1875 = 11, 0.5 = 25, 1 = 90 years).
pub fn age_slider(years: f64) -> f64 {
    if years < 25.0 {
        0.1875 + (years - 11.0) / (25.0 - 11.0) * (0.5 - 0.1875)
    } else {
        0.5 + (years - 25.0) / (90.0 - 25.0) * 0.5
    }
    .clamp(0.0, 1.0)
}

/// Age in years of MakeHuman's age slider value (inverse of [`age_slider`] above 1 year).
pub(crate) fn age_years(slider: f64) -> f64 {
    if slider < 0.1875 {
        1.0 + slider / 0.1875 * 10.0
    } else if slider < 0.5 {
        11.0 + (slider - 0.1875) / (0.5 - 0.1875) * 14.0
    } else {
        25.0 + (slider - 0.5) / 0.5 * 65.0
    }
}

impl ShapeDistribution {
    /// Draws the sliders of one body of the given sex.
    pub fn sample(&self, sex: Sex, rng: &mut Rng) -> MacroParams {
        let mut u = |r: [f64; 2]| rng.uniform(r[0], r[1]);
        let gender = match sex {
            Sex::Female => u(self.female_gender),
            Sex::Male => u(self.male_gender),
        };
        let age = age_slider(u(self.age_years));
        let muscle = u(self.muscle);
        let weight = u(self.weight);
        let height = match sex {
            Sex::Female => u(self.female_height),
            Sex::Male => u(self.male_height),
        };
        let proportions = u(self.proportions);
        let mut race = [u([0.0, 1.0]), u([0.0, 1.0]), u([0.0, 1.0])];
        let sum: f64 = race.iter().sum::<f64>().max(1e-9);
        race.iter_mut().for_each(|r| *r /= sum);
        let (breast_size, breast_firmness) = match sex {
            Sex::Female => (u(self.breast_size), u(self.breast_firmness)),
            Sex::Male => (0.5, 0.5),
        };
        MacroParams {
            gender,
            age,
            muscle,
            weight,
            height,
            proportions,
            race,
            breast_size,
            breast_firmness,
        }
    }
}

/// `count` characters drawn from [`ShapeDistribution::default`], deterministic in `seed`, with
/// ids `cast<seed>_<index>_<f|m>`.
pub fn sample_specs(count: usize, seed: u64) -> Vec<CharacterSpec> {
    sample_specs_from(&ShapeDistribution::default(), count, seed)
        .into_iter()
        .map(|(spec, _)| spec)
        .collect()
}

/// Like [`sample_specs`] for any distribution, with each body's sex.
pub fn sample_specs_from(
    dist: &ShapeDistribution,
    count: usize,
    seed: u64,
) -> Vec<(CharacterSpec, Sex)> {
    let first_male = Rng::new(seed).below(2) == 1;
    (0..count)
        .map(|i| {
            let sex = if (i % 2 == 1) ^ first_male {
                Sex::Male
            } else {
                Sex::Female
            };
            let mut rng = Rng::for_item(seed, i as u64);
            let params = dist.sample(sex, &mut rng);
            let tag = match sex {
                Sex::Female => "f",
                Sex::Male => "m",
            };
            (
                CharacterSpec {
                    id: format!("cast{seed}_{i:03}_{tag}"),
                    params,
                },
                sex,
            )
        })
        .collect()
}

/// One written character of a cast, as recorded in `cast.json`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CastEntry {
    pub id: String,
    /// File name of the `.glb`, relative to the cast folder.
    pub file: String,
    pub sex: Sex,
    /// Age in years (from the age slider).
    pub age_years: f64,
    /// Standing height: top of the body mesh above the floor, meters.
    pub height_m: f64,
    pub params: MacroParams,
    /// Garments the character wears (file stems, or procedural garment names), in fitting
    /// order.
    #[serde(default)]
    pub outfit: Vec<String>,
    /// The procedural outfit with its parameters, when dressed by [`crate::garment`].
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub garments: Option<crate::garment::Outfit>,
}

/// The `cast.json` file: how the cast was drawn and what it holds.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CastFile {
    pub seed: u64,
    pub distribution: ShapeDistribution,
    pub characters: Vec<CastEntry>,
}

/// Options of [`build_cast_with`].
#[derive(Debug, Clone, Default)]
pub struct CastOptions {
    pub count: usize,
    pub seed: u64,
    /// A MakeHuman assets folder (holding `clothes/<name>/<name>.mhclo`, or `.mhclo` files
    /// anywhere below it) to dress each character from; `None` leaves them undressed.
    pub clothes: Option<PathBuf>,
    /// Dress each character in a procedural outfit drawn by [`crate::garment::sample_outfit`]
    /// (ignored when `clothes` is given).
    pub outfits: bool,
}

/// Standing height of a built character (top of the mesh; the feet are on y = 0).
pub fn height_of(built: &Built) -> f64 {
    built
        .character
        .positions
        .iter()
        .map(|p| p.y as f64)
        .fold(f64::NEG_INFINITY, f64::max)
}

/// Builds `count` characters of [`sample_specs`]`(count, seed)` into `out_dir` as
/// `<id>.glb` (macro parameters in the glTF extras) plus [`CAST_JSON`].
pub fn build_cast(mpfb2: &Path, count: usize, seed: u64, out_dir: &Path) -> Result<CastFile> {
    build_cast_with(
        mpfb2,
        &CastOptions {
            count,
            seed,
            clothes: None,
            outfits: false,
        },
        out_dir,
    )
}

/// Builds a cast, optionally dressed from a MakeHuman assets folder (see [`CastOptions`]).
///
/// With clothes, each character wears one suit (garments with a body-covering delete group)
/// matching its sex where the names say so (`female_*` / `male_*`), plus one pair of shoes,
/// both chosen deterministically from the seed.
pub fn build_cast_with(mpfb2: &Path, opts: &CastOptions, out_dir: &Path) -> Result<CastFile> {
    ensure!(opts.count > 0, "cast size must be at least 1");
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let builder = Builder::new(mpfb2)?;
    let wardrobe = match &opts.clothes {
        Some(dir) => Some(crate::clothes::Wardrobe::load(dir)?),
        None => None,
    };
    let dist = ShapeDistribution::default();
    let mut characters = Vec::with_capacity(opts.count);
    for (i, (spec, sex)) in sample_specs_from(&dist, opts.count, opts.seed)
        .into_iter()
        .enumerate()
    {
        let built = builder.build(&spec)?;
        let height_m = height_of(&built);
        let mut garments = None;
        let (character, outfit) = match &wardrobe {
            Some(w) => {
                let garments = w.outfit_for(sex, opts.seed, i as u64);
                let names = garments.iter().map(|g| g.name.clone()).collect();
                (crate::clothes::dress(&built, &garments)?, names)
            }
            None if opts.outfits => {
                let mut rng = Rng::for_item(opts.seed ^ crate::garment::OUTFIT_SEED, i as u64);
                let o = crate::garment::sample_outfit(sex, &mut rng);
                let dressed = crate::garment::dress(&built, &o)
                    .with_context(|| format!("dressing character {}", spec.id))?;
                let names = o.names();
                garments = Some(o);
                (dressed.character, names)
            }
            None => (built.character, Vec::new()),
        };
        let file = format!("{}.glb", spec.id);
        let mut extras = serde_json::json!({ "params": spec.params, "outfit": outfit });
        if let Some(o) = &garments {
            extras["garments"] = serde_json::to_value(o)?;
        }
        crate::glb::write_glb_with_extras(&character, &extras, &out_dir.join(&file))?;
        characters.push(CastEntry {
            id: spec.id,
            file,
            sex,
            age_years: age_years(spec.params.age),
            height_m,
            params: spec.params,
            outfit,
            garments,
        });
    }
    let cast = CastFile {
        seed: opts.seed,
        distribution: dist,
        characters,
    };
    let json_path = out_dir.join(CAST_JSON);
    std::fs::write(&json_path, serde_json::to_string_pretty(&cast)? + "\n")
        .with_context(|| format!("cannot write {}", json_path.display()))?;
    Ok(cast)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn age_scale_matches_makehuman_and_inverts() {
        assert!((age_slider(25.0) - 0.5).abs() < 1e-12);
        assert!((age_slider(11.0) - 0.1875).abs() < 1e-12);
        assert!((age_slider(90.0) - 1.0).abs() < 1e-12);
        for y in [12.0, 18.0, 20.0, 40.0, 70.0] {
            assert!((age_years(age_slider(y)) - y).abs() < 1e-9, "{y}");
        }
    }

    #[test]
    fn samples_are_adult_balanced_in_range_and_deterministic() {
        let a = sample_specs_from(&ShapeDistribution::default(), 40, 7);
        let b = sample_specs_from(&ShapeDistribution::default(), 40, 7);
        assert_eq!(a, b);
        assert_ne!(a, sample_specs_from(&ShapeDistribution::default(), 40, 8));
        let women = a.iter().filter(|(_, s)| *s == Sex::Female).count();
        assert_eq!(women, 20);
        for (spec, sex) in &a {
            let p = &spec.params;
            let years = age_years(p.age);
            assert!((20.0..=70.0).contains(&years), "{}: {years}", spec.id);
            match sex {
                Sex::Female => assert!(p.gender <= 0.1 && spec.id.ends_with("_f")),
                Sex::Male => {
                    assert!(p.gender >= 0.9 && spec.id.ends_with("_m"));
                    assert_eq!((p.breast_size, p.breast_firmness), (0.5, 0.5));
                }
            }
            assert!((p.race.iter().sum::<f64>() - 1.0).abs() < 1e-9);
        }
        // The ranges are actually used: height sliders span most of their range.
        let (lo, hi) = a.iter().fold((1.0f64, 0.0f64), |(lo, hi), (s, _)| {
            (lo.min(s.params.height), hi.max(s.params.height))
        });
        assert!(lo < 0.4 && hi > 0.62, "{lo} {hi}");
    }
}
