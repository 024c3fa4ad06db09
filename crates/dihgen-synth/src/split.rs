//! Identity-disjoint train/val/test folds: characters and motion clips are each split over the
//! folds (at least one of each per fold), and an image belongs to the fold whose character and
//! clip it uses, so no character and no clip is shared between folds.
//!
//! The paper split its images 85/5/10; here each image first draws its fold with the target
//! fractions ([`Splits::draw_fold`]) and then a character and a clip of that fold, so the image
//! fractions follow the targets whatever the identity counts (the manifest reports them).

use anyhow::{ensure, Result};
use serde::{Deserialize, Serialize};

use dihgen_types::fold::Fold;
use std::collections::BTreeMap;

use dihgen_types::rng::{Fnv, Rng};

/// The paper's image fractions.
pub(crate) const DEFAULT_FRACTIONS: [f64; 3] = [0.85, 0.05, 0.10];

/// One fold's identities (sorted).
#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct FoldIdentities {
    pub name: Fold,
    pub characters: Vec<String>,
    pub clips: Vec<String>,
}

/// The folds and their target image fractions (what the manifest records).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Splits {
    pub fractions: [f64; 3],
    pub folds: Vec<FoldIdentities>,
}

/// Sizes of the three parts of `n` items: proportional to `fractions` (largest remainder),
/// each at least 1.
fn part_sizes(n: usize, fractions: [f64; 3]) -> [usize; 3] {
    let total: f64 = fractions.iter().sum();
    let exact: Vec<f64> = fractions.iter().map(|f| f / total * n as f64).collect();
    let mut sizes: [usize; 3] = [0; 3];
    for k in 0..3 {
        sizes[k] = (exact[k].floor() as usize).max(1);
    }
    // Give or take the remainder, largest fractional parts first, never below 1.
    let mut order: Vec<usize> = (0..3).collect();
    order.sort_by(|&a, &b| {
        (exact[b] - exact[b].floor())
            .total_cmp(&(exact[a] - exact[a].floor()))
            .then(a.cmp(&b))
    });
    while sizes.iter().sum::<usize>() < n {
        let k = order[0];
        sizes[k] += 1;
        order.rotate_left(1);
    }
    while sizes.iter().sum::<usize>() > n {
        let k = (0..3)
            .filter(|&k| sizes[k] > 1)
            .max_by(|&a, &b| (sizes[a] as f64 - exact[a]).total_cmp(&(sizes[b] as f64 - exact[b])))
            .expect("n >= 3");
        sizes[k] -= 1;
    }
    sizes
}

/// A Fisher–Yates shuffle of `items`, deterministic in `seed`.
fn shuffle<T>(items: &mut [T], seed: u64) {
    let mut rng = Rng::new(seed);
    for i in (1..items.len()).rev() {
        let j = rng.below(i as u64 + 1) as usize;
        items.swap(i, j);
    }
}

/// Splits the items of one stratum (sorted by the key that should be spread over the folds,
/// e.g. height) into the folds: a stratum of `n ≥ 3` items gives each fold
/// [`part_sizes`]`(n)` of them, the val and test items taken at evenly spaced ranks from a
/// seeded offset, so that each fold spans the stratum; smaller strata go to train, then test.
fn split_stratum(items: &[String], fractions: [f64; 3], seed: u64) -> [Vec<String>; 3] {
    let n = items.len();
    let mut out: [Vec<String>; 3] = Default::default();
    if n < 3 {
        for (i, item) in items.iter().enumerate() {
            out[[0, 2][i]].push(item.clone());
        }
        return out;
    }
    let sizes = part_sizes(n, fractions);
    let mut fold = vec![0usize; n];
    let mut rng = Rng::new(seed);
    let mut free: Vec<usize> = (0..n).collect();
    for k in [2, 1] {
        // Evenly spaced ranks among the items still in train, from a seeded offset.
        let m = sizes[k];
        let offset = rng.f64();
        let picks: Vec<usize> = (0..m)
            .map(|i| free[(((i as f64 + offset) / m as f64) * free.len() as f64) as usize])
            .collect();
        for &i in &picks {
            fold[i] = k;
        }
        free.retain(|i| !picks.contains(i));
    }
    for (i, item) in items.iter().enumerate() {
        out[fold[i]].push(item.clone());
    }
    for f in &mut out {
        f.sort();
    }
    out
}

/// Splits `(id, stratum, order)` items over the folds, stratum by stratum (each sorted by
/// `order`, then id), and checks that every fold got some.
fn split_strata(
    what: &str,
    items: &[(String, String, f64)],
    fractions: [f64; 3],
    seed: u64,
) -> Result<[Vec<String>; 3]> {
    let mut strata: BTreeMap<&str, Vec<(f64, &str)>> = BTreeMap::new();
    for (id, stratum, order) in items {
        strata.entry(stratum).or_default().push((*order, id));
    }
    let mut out: [Vec<String>; 3] = Default::default();
    for (s, (name, mut members)) in strata.into_iter().enumerate() {
        members.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(b.1)));
        members.dedup_by(|a, b| a.1 == b.1);
        let mut ids: Vec<String> = members.iter().map(|m| m.1.to_string()).collect();
        if members.iter().all(|m| m.0 == members[0].0) {
            // No order to spread: shuffle so folds do not take the first names.
            shuffle(&mut ids, seed ^ Fnv::of(name.as_bytes()));
        }
        let parts = split_stratum(&ids, fractions, seed.wrapping_add(s as u64));
        for (o, p) in out.iter_mut().zip(parts) {
            o.extend(p);
        }
    }
    for (k, o) in out.iter_mut().enumerate() {
        o.sort();
        ensure!(
            !o.is_empty(),
            "identity-disjoint folds need at least 3 distinct {what} (one per fold, or 3 of one \
             kind); the {} fold got none",
            Fold::ALL[k]
        );
    }
    Ok(out)
}

impl Splits {
    /// Splits characters and clips into train/val/test in proportion to `fractions`
    /// (deterministic in `seed`), stratified: characters by group (sex), spread over their
    /// heights, so that each fold holds short and tall people of each sex; clips by action
    /// class, so that each fold holds every class that has at least three clips.
    /// `characters` are `(id, group, height)`, `clips` `(id, class)`.
    pub fn new(
        characters: &[(String, String, f64)],
        clips: &[(String, String)],
        fractions: [f64; 3],
        seed: u64,
    ) -> Result<Splits> {
        ensure!(
            fractions.iter().all(|f| *f > 0.0 && f.is_finite()),
            "fold fractions {fractions:?} must all be positive"
        );
        let c = split_strata("characters", characters, fractions, seed)?;
        let clips: Vec<(String, String, f64)> = clips
            .iter()
            .map(|(id, class)| (id.clone(), class.clone(), 0.0))
            .collect();
        let m = split_strata("clips", &clips, fractions, seed ^ 0x9e37_79b9_7f4a_7c15)?;
        let folds = (0..3)
            .map(|k| FoldIdentities {
                name: Fold::ALL[k],
                characters: c[k].clone(),
                clips: m[k].clone(),
            })
            .collect();
        let total: f64 = fractions.iter().sum();
        Ok(Splits {
            fractions: fractions.map(|f| f / total),
            folds,
        })
    }

    /// Draws the fold of an image with the target fractions.
    pub(crate) fn draw_fold(&self, rng: &mut Rng) -> usize {
        let u = rng.f64();
        let mut acc = 0.0;
        for (k, f) in self.fractions.iter().enumerate() {
            acc += f;
            if u < acc {
                return k;
            }
        }
        self.fractions.len() - 1
    }

    /// The fold an image of `character` posed by `clip` belongs to; `None` when they are in
    /// different folds (such an image must not be made).
    pub fn fold_of(&self, character: &str, clip: &str) -> Option<usize> {
        self.folds.iter().position(|f| {
            f.characters.iter().any(|c| c == character) && f.clips.iter().any(|c| c == clip)
        })
    }

    /// Whether no character and no clip is in two folds.
    #[cfg(test)]
    fn is_disjoint(&self) -> bool {
        for (a, fa) in self.folds.iter().enumerate() {
            for fb in &self.folds[a + 1..] {
                if fa.characters.iter().any(|c| fb.characters.contains(c))
                    || fa.clips.iter().any(|c| fb.clips.contains(c))
                {
                    return false;
                }
            }
        }
        true
    }
}

/// Fraction of images per fold from per-image fold indices.
#[cfg(test)]
fn image_fractions(folds_of_images: &[usize]) -> [f64; 3] {
    let mut n = [0usize; 3];
    for &f in folds_of_images {
        if f < 3 {
            n[f] += 1;
        }
    }
    let total = folds_of_images.len().max(1) as f64;
    n.map(|k| k as f64 / total)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn part_sizes_are_proportional_and_never_empty() {
        assert_eq!(part_sizes(3, DEFAULT_FRACTIONS), [1, 1, 1]);
        assert_eq!(part_sizes(20, DEFAULT_FRACTIONS), [17, 1, 2]);
        assert_eq!(part_sizes(100, DEFAULT_FRACTIONS), [85, 5, 10]);
        for n in 3..60 {
            let s = part_sizes(n, DEFAULT_FRACTIONS);
            assert_eq!(s.iter().sum::<usize>(), n);
            assert!(s.iter().all(|&k| k >= 1), "{n}: {s:?}");
        }
    }

    fn names(prefix: &str, n: usize) -> Vec<String> {
        (0..n).map(|i| format!("{prefix}{i:02}")).collect()
    }

    /// `n` characters of one group with increasing heights.
    fn people(prefix: &str, n: usize) -> Vec<(String, String, f64)> {
        names(prefix, n)
            .into_iter()
            .enumerate()
            .map(|(i, id)| (id, "all".to_string(), 1.5 + 0.01 * i as f64))
            .collect()
    }

    /// `n` clips of one class.
    fn clips(prefix: &str, n: usize) -> Vec<(String, String)> {
        names(prefix, n)
            .into_iter()
            .map(|id| (id, "user".to_string()))
            .collect()
    }

    #[test]
    fn folds_are_identity_disjoint_and_images_follow_the_targets() {
        let s = Splits::new(&people("c", 24), &clips("clip", 7), DEFAULT_FRACTIONS, 3).unwrap();
        assert!(s.is_disjoint());
        assert_eq!(
            s,
            Splits::new(&people("c", 24), &clips("clip", 7), DEFAULT_FRACTIONS, 3).unwrap()
        );
        let all_c: usize = s.folds.iter().map(|f| f.characters.len()).sum();
        let all_m: usize = s.folds.iter().map(|f| f.clips.len()).sum();
        assert_eq!((all_c, all_m), (24, 7));
        for f in &s.folds {
            assert!(
                !f.characters.is_empty() && !f.clips.is_empty(),
                "{}",
                f.name
            );
        }
        // Images drawn as the render run would: fold first, then identities of that fold.
        let mut rng = Rng::new(9);
        let mut folds = Vec::new();
        for _ in 0..20_000 {
            let k = s.draw_fold(&mut rng);
            let f = &s.folds[k];
            let c = &f.characters[rng.below(f.characters.len() as u64) as usize];
            let m = &f.clips[rng.below(f.clips.len() as u64) as usize];
            assert_eq!(s.fold_of(c, m), Some(k));
            folds.push(k);
        }
        let frac = image_fractions(&folds);
        for k in 0..3 {
            assert!((frac[k] - DEFAULT_FRACTIONS[k]).abs() < 0.01, "{frac:?}");
        }
        // Cross-fold pairs have no fold.
        let (c0, m1) = (&s.folds[0].characters[0], &s.folds[1].clips[0]);
        assert_eq!(s.fold_of(c0, m1), None);
        let err = Splits::new(&people("c", 2), &clips("m", 5), DEFAULT_FRACTIONS, 1).unwrap_err();
        assert!(
            err.to_string().contains("at least 3 distinct characters"),
            "{err}"
        );
    }

    #[test]
    fn every_fold_holds_every_class_and_both_sexes_across_heights() {
        let mut cast = Vec::new();
        for (sex, h0) in [("female", 1.50), ("male", 1.62)] {
            for i in 0..12 {
                cast.push((
                    format!("{sex}{i:02}"),
                    sex.to_string(),
                    h0 + 0.027 * i as f64,
                ));
            }
        }
        let mut lib = Vec::new();
        for (class, n) in [("wave", 10), ("walk", 25), ("sit", 3), ("jump", 2)] {
            for i in 0..n {
                lib.push((format!("{class}_{i:03}"), class.to_string()));
            }
        }
        let s = Splits::new(&cast, &lib, DEFAULT_FRACTIONS, 5).unwrap();
        assert!(s.is_disjoint());
        for f in &s.folds {
            for class in ["wave", "walk", "sit"] {
                assert!(
                    f.clips.iter().any(|c| c.starts_with(class)),
                    "{}: no {class}",
                    f.name
                );
            }
            for sex in ["female", "male"] {
                assert!(
                    f.characters.iter().any(|c| c.starts_with(sex)),
                    "{}: no {sex}",
                    f.name
                );
            }
        }
        // Two jump clips: train and test, none in val.
        let jumps = |k: usize| {
            s.folds[k]
                .clips
                .iter()
                .filter(|c| c.starts_with("jump"))
                .count()
        };
        assert_eq!([jumps(0), jumps(1), jumps(2)], [1, 0, 1]);
        // Held-out people are not all of one height: over seeds, tall and short ones are taken.
        let heights: Vec<f64> = (0..20)
            .flat_map(|seed| {
                let s = Splits::new(&cast, &lib, DEFAULT_FRACTIONS, seed).unwrap();
                s.folds[2]
                    .characters
                    .iter()
                    .map(|id| cast.iter().find(|c| &c.0 == id).unwrap().2)
                    .collect::<Vec<_>>()
            })
            .collect();
        let (lo, hi) = heights
            .iter()
            .fold((f64::MAX, f64::MIN), |(a, b), &h| (a.min(h), b.max(h)));
        assert!(lo < 1.6 && hi > 1.85, "{lo} {hi}");
    }
}
