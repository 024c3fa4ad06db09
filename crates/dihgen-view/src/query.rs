//! Query strings, the sample filters, sort orders and the dashboard statistics.

use std::collections::BTreeMap;

use serde::Serialize;

use dihgen_types::label::KEYPOINTS;

use super::index::Index;

/// A request the client got wrong (answered with 400).
#[derive(Debug, thiserror::Error)]
#[error("{0}")]
pub struct BadRequest(pub String);

fn bad(msg: impl Into<String>) -> BadRequest {
    BadRequest(msg.into())
}

/// Decodes `%XX` escapes (and `+` as a space when `plus` is set); malformed escapes and
/// non-UTF-8 results are errors.
pub fn percent_decode(s: &str, plus: bool) -> Result<String, BadRequest> {
    let b = s.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        match b[i] {
            b'%' => {
                let hex = b
                    .get(i + 1..i + 3)
                    .and_then(|h| std::str::from_utf8(h).ok())
                    .and_then(|h| u8::from_str_radix(h, 16).ok())
                    .ok_or_else(|| bad(format!("malformed percent escape in {s:?}")))?;
                out.push(hex);
                i += 3;
            }
            b'+' if plus => {
                out.push(b' ');
                i += 1;
            }
            c => {
                out.push(c);
                i += 1;
            }
        }
    }
    String::from_utf8(out).map_err(|_| bad(format!("{s:?} does not decode to UTF-8")))
}

/// Parsed query parameters; each name at most once.
#[derive(Debug, Default)]
pub struct Query(BTreeMap<String, String>);

impl Query {
    /// Parses `a=1&b=x`; a repeated name or a part without `=` is an error.
    pub fn parse(q: &str) -> Result<Query, BadRequest> {
        let mut map = BTreeMap::new();
        for part in q.split('&').filter(|p| !p.is_empty()) {
            let (k, v) = part
                .split_once('=')
                .ok_or_else(|| bad(format!("query part {part:?} has no '='")))?;
            let (k, v) = (percent_decode(k, true)?, percent_decode(v, true)?);
            if map.insert(k.clone(), v).is_some() {
                return Err(bad(format!("query parameter {k:?} given twice")));
            }
        }
        Ok(Query(map))
    }

    /// Rejects parameters not in `allowed`.
    pub fn only(&self, allowed: &[&str]) -> Result<(), BadRequest> {
        match self.0.keys().find(|k| !allowed.contains(&k.as_str())) {
            Some(k) => Err(bad(format!(
                "unknown query parameter {k:?} (allowed: {})",
                allowed.join(", ")
            ))),
            None => Ok(()),
        }
    }

    /// Whether parameter `name` was given at all (even empty).
    pub fn has(&self, name: &str) -> bool {
        self.0.contains_key(name)
    }

    /// The raw value of `name`; empty values count as absent.
    pub fn str(&self, name: &str) -> Option<&str> {
        self.0
            .get(name)
            .map(String::as_str)
            .filter(|v| !v.is_empty())
    }

    /// A finite number, or an error naming the parameter.
    pub fn num(&self, name: &str) -> Result<Option<f32>, BadRequest> {
        match self.str(name) {
            None => Ok(None),
            Some(v) => match v.parse::<f32>() {
                Ok(x) if x.is_finite() => Ok(Some(x)),
                _ => Err(bad(format!("{name}={v:?} is not a finite number"))),
            },
        }
    }

    /// An unsigned integer in `lo..=hi`, or `default` when absent.
    pub(crate) fn int(
        &self,
        name: &str,
        default: u64,
        lo: u64,
        hi: u64,
    ) -> Result<u64, BadRequest> {
        match self.str(name) {
            None => Ok(default),
            Some(v) => match v.parse::<u64>() {
                Ok(x) if (lo..=hi).contains(&x) => Ok(x),
                _ => Err(bad(format!(
                    "{name}={v:?} is not an integer in {lo}..={hi}"
                ))),
            },
        }
    }
}

/// An inclusive numeric range; open ends are `None`.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Range {
    pub min: Option<f32>,
    pub max: Option<f32>,
}

impl Range {
    fn parse(q: &Query, name: &str) -> Result<Range, BadRequest> {
        let r = Range {
            min: q.num(&format!("{name}_min"))?,
            max: q.num(&format!("{name}_max"))?,
        };
        if let (Some(a), Some(b)) = (r.min, r.max) {
            if a > b {
                return Err(bad(format!("{name}_min {a} is above {name}_max {b}")));
            }
        }
        Ok(r)
    }

    fn contains(&self, v: f32) -> bool {
        self.min.is_none_or(|m| v >= m) && self.max.is_none_or(|m| v <= m)
    }

    fn is_open(&self) -> bool {
        self.min.is_none() && self.max.is_none()
    }
}

/// Sample filters of the gallery and dashboard.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Filter {
    /// Fold name; `"-"` selects samples without a fold.
    pub fold: Option<String>,
    pub character: Option<String>,
    pub clip: Option<String>,
    pub people: Range,
    /// Fraction of visible keypoints of the sample, 0..1.
    pub visible: Range,
    /// Some person's mask height in pixels lies in the range.
    pub height: Range,
    /// Some person's distance in meters lies in the range.
    pub distance: Range,
}

/// Query parameter names of [`Filter`].
pub(crate) const FILTER_PARAMS: [&str; 11] = [
    "fold",
    "character",
    "clip",
    "people_min",
    "people_max",
    "visible_min",
    "visible_max",
    "height_min",
    "height_max",
    "distance_min",
    "distance_max",
];

impl Filter {
    /// Reads the filter parameters of a query (names not known to the index are errors).
    pub fn parse(q: &Query, index: &Index) -> Result<Filter, BadRequest> {
        let known = |name: &str, table: &[String]| -> Result<Option<String>, BadRequest> {
            match q.str(name) {
                None => Ok(None),
                Some(v) if table.iter().any(|t| t == v) || (name == "fold" && v == "-") => {
                    Ok(Some(v.to_string()))
                }
                Some(v) => Err(bad(format!("{name}={v:?} is not in the dataset"))),
            }
        };
        Ok(Filter {
            fold: known("fold", &index.folds)?,
            character: known("character", &index.characters)?,
            clip: known("clip", &index.clips)?,
            people: Range::parse(q, "people")?,
            visible: Range::parse(q, "visible")?,
            height: Range::parse(q, "height")?,
            distance: Range::parse(q, "distance")?,
        })
    }

    /// Ids of the matching samples, in index order.
    pub fn select(&self, index: &Index) -> Vec<u32> {
        let id_of = |name: &Option<String>, table: &[String]| {
            name.as_ref()
                .map(|n| table.iter().position(|t| t == n).map(|i| i as u32))
        };
        let fold = self.fold.as_ref().map(|f| {
            if f == "-" {
                None
            } else {
                index.folds.iter().position(|t| t == f).map(|i| i as u32)
            }
        });
        let character = id_of(&self.character, &index.characters);
        let clip = id_of(&self.clip, &index.clips);
        index
            .entries
            .iter()
            .enumerate()
            .filter(|(_, e)| {
                fold.is_none_or(|f| e.fold == f)
                    && character.is_none_or(|c| e.people.iter().any(|p| Some(p.character) == c))
                    && clip.is_none_or(|c| e.people.iter().any(|p| Some(p.clip) == c))
                    && self.people.contains(e.people.len() as f32)
                    && (self.visible.is_open() || self.visible.contains(e.visible_fraction()))
                    && (self.height.is_open()
                        || e.people.iter().any(|p| self.height.contains(p.height_px)))
                    && (self.distance.is_open()
                        || e.people.iter().any(|p| self.distance.contains(p.distance)))
            })
            .map(|(i, _)| i as u32)
            .collect()
    }
}

/// A histogram with equal-width bins over `[lo, hi]` (values outside are clamped in).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Histogram {
    pub label: String,
    pub unit: String,
    pub lo: f32,
    pub hi: f32,
    pub counts: Vec<u64>,
}

impl Histogram {
    fn new(label: &str, unit: &str, lo: f32, hi: f32, bins: usize) -> Self {
        Histogram {
            label: label.into(),
            unit: unit.into(),
            lo,
            hi,
            counts: vec![0; bins],
        }
    }

    fn add(&mut self, v: f32) {
        if !v.is_finite() {
            return;
        }
        let n = self.counts.len();
        let t = ((v - self.lo) / (self.hi - self.lo) * n as f32).floor();
        self.counts[(t.max(0.0) as usize).min(n - 1)] += 1;
    }
}

/// Count of one name (character or clip).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct NameCount {
    pub name: String,
    pub samples: u64,
}

/// Pose diversity row of the dashboard.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClipRow {
    pub clip: String,
    pub people: u64,
    pub distinct_frames: u64,
    pub spread_m: f64,
}

/// Everything the dashboard shows, over a selection of samples.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Stats {
    pub samples: u64,
    pub people: u64,
    /// Per keypoint: fraction visible, occluded and outside, over the people selected.
    pub visibility: Vec<[f64; 3]>,
    pub keypoints: Vec<String>,
    pub histograms: Vec<Histogram>,
    pub characters: Vec<NameCount>,
    pub clips: Vec<NameCount>,
    /// Over the whole dataset.
    pub diversity: Vec<ClipRow>,
}

/// Dashboard statistics of the samples `ids`.
pub fn stats(index: &Index, ids: &[u32]) -> Stats {
    let mut vis = vec![[0u64; 3]; KEYPOINTS.len()];
    let mut h = [
        Histogram::new("camera distance", "m", 0.0, 10.0, 20),
        Histogram::new("camera height", "m", 0.0, 3.0, 15),
        Histogram::new("azimuth relative to the body", "°", -180.0, 180.0, 24),
        Histogram::new("person height", "px", 0.0, 480.0, 24),
        Histogram::new("median person depth", "m", 0.0, 10.0, 20),
    ];
    let mut per_char = vec![0u64; index.characters.len()];
    let mut per_clip = vec![0u64; index.clips.len()];
    let mut people = 0u64;
    for &id in ids {
        let e = &index.entries[id as usize];
        h[1].add(e.camera_height);
        if let Some(d) = e.depth_m {
            h[4].add(d[1]);
        }
        let mut seen_c = Vec::new();
        let mut seen_k = Vec::new();
        for p in &e.people {
            people += 1;
            for (k, b) in p.vis.bytes().enumerate().take(KEYPOINTS.len()) {
                let slot = match b {
                    b'2' => 0,
                    b'1' => 1,
                    _ => 2,
                };
                vis[k][slot] += 1;
            }
            h[0].add(p.distance);
            h[2].add(p.azimuth);
            h[3].add(p.height_px);
            if !seen_c.contains(&p.character) {
                seen_c.push(p.character);
                per_char[p.character as usize] += 1;
            }
            if !seen_k.contains(&p.clip) {
                seen_k.push(p.clip);
                per_clip[p.clip as usize] += 1;
            }
        }
    }
    let frac = |c: [u64; 3]| {
        let n = (c[0] + c[1] + c[2]).max(1) as f64;
        [c[0] as f64 / n, c[1] as f64 / n, c[2] as f64 / n]
    };
    let counts = |names: &[String], n: &[u64]| {
        names
            .iter()
            .zip(n)
            .map(|(name, &samples)| NameCount {
                name: name.clone(),
                samples,
            })
            .collect()
    };
    Stats {
        samples: ids.len() as u64,
        people,
        visibility: vis.into_iter().map(frac).collect(),
        keypoints: KEYPOINTS.iter().map(|s| s.to_string()).collect(),
        histograms: h.to_vec(),
        characters: counts(&index.characters, &per_char),
        clips: counts(&index.clips, &per_clip),
        diversity: index
            .clips
            .iter()
            .zip(&index.clip_stats)
            .map(|(c, s)| ClipRow {
                clip: c.clone(),
                people: s.people,
                distinct_frames: s.distinct_frames,
                spread_m: s.spread_m,
            })
            .collect(),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use dihgen_format::manifest::Dataset;

    fn index() -> (tempfile::TempDir, Index) {
        let dir = tempfile::tempdir().unwrap();
        super::super::index::tests::tiny_dataset(dir.path());
        let index = Index::build(&Dataset::open(dir.path()).unwrap()).unwrap();
        (dir, index)
    }

    fn select(index: &Index, q: &str) -> Result<Vec<u32>, BadRequest> {
        Ok(Filter::parse(&Query::parse(q)?, index)?.select(index))
    }

    #[test]
    fn queries_decode_and_reject_malformed_input() {
        let q = Query::parse("a=x%20y&b=1+2&c=").unwrap();
        assert_eq!(q.str("a"), Some("x y"));
        assert_eq!(q.str("b"), Some("1 2"));
        assert_eq!(q.str("c"), None);
        assert!(q.has("c"));
        for bad in ["a=%zz", "a=%4", "a", "a=1&a=2", "a=%ff"] {
            assert!(Query::parse(bad).is_err(), "{bad}");
        }
        assert!(q.only(&["a", "b"]).is_err());
        assert!(q.only(&["a", "b", "c"]).is_ok());
        let n = Query::parse("x=1.5&y=abc&z=inf&i=7&j=-1").unwrap();
        assert_eq!(n.num("x").unwrap(), Some(1.5));
        assert!(n.num("y").is_err() && n.num("z").is_err());
        assert_eq!(n.int("i", 0, 0, 10).unwrap(), 7);
        assert!(n.int("i", 0, 0, 5).is_err() && n.int("j", 0, 0, 5).is_err());
        assert_eq!(n.int("missing", 3, 0, 5).unwrap(), 3);
    }

    #[test]
    fn filters_select_samples() {
        let (_dir, ix) = index();
        assert_eq!(select(&ix, "").unwrap(), [0, 1, 2]);
        assert_eq!(select(&ix, "fold=train").unwrap(), [0]);
        assert_eq!(select(&ix, "fold=-").unwrap(), [2]);
        assert_eq!(select(&ix, "character=bob").unwrap(), [0, 1]);
        assert_eq!(select(&ix, "character=amy&clip=walk").unwrap(), [1]);
        assert_eq!(select(&ix, "clip=turn").unwrap(), [1]);
        assert_eq!(select(&ix, "people_min=1&people_max=1").unwrap(), [0]);
        assert_eq!(select(&ix, "people_max=0").unwrap(), [2]);
        assert_eq!(select(&ix, "visible_min=0.9").unwrap(), [0]);
        assert_eq!(select(&ix, "visible_max=0.8").unwrap(), [1, 2]);
        assert_eq!(select(&ix, "height_min=90").unwrap(), [0]);
        assert_eq!(select(&ix, "height_min=60&height_max=85").unwrap(), [1]);
        assert_eq!(
            select(&ix, "distance_min=2.5&distance_max=3.5").unwrap(),
            [0, 1]
        );
        assert_eq!(select(&ix, "distance_min=4").unwrap(), Vec::<u32>::new());
        for bad in [
            "fold=nope",
            "character=..%2f",
            "people_min=x",
            "visible_min=0.9&visible_max=0.1",
        ] {
            assert!(select(&ix, bad).is_err(), "{bad}");
        }
    }

    #[test]
    fn stats_count_visibility_and_names() {
        let (_dir, ix) = index();
        let s = stats(&ix, &[0, 1, 2]);
        assert_eq!((s.samples, s.people), (3, 3));
        // LeftEye (15): visible for all 3 people; RightEye (16): outside for one.
        assert_eq!(s.visibility[15], [1.0, 0.0, 0.0]);
        assert!((s.visibility[16][2] - 1.0 / 3.0).abs() < 1e-9);
        assert!((s.visibility[0][1] - 1.0 / 3.0).abs() < 1e-9);
        let by_name: Vec<(&str, u64)> = s
            .characters
            .iter()
            .map(|c| (c.name.as_str(), c.samples))
            .collect();
        assert_eq!(by_name, [("amy", 1), ("bob", 2)]);
        assert_eq!(s.histograms[0].counts.iter().sum::<u64>(), 3);
        assert_eq!(s.histograms[1].counts.iter().sum::<u64>(), 3);
        assert_eq!(s.histograms[4].counts.iter().sum::<u64>(), 2);
        assert_eq!(stats(&ix, &[2]).people, 0);
    }
}
