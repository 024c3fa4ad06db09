//! Seeded mutation testing of every input path: real BVH clips, glTF/GLB characters, PNG depth
//! backgrounds, TOML render configs and predictions files (from `../shared/assets` and dihgen's
//! own outputs) are truncated, have bytes flipped, lines or byte runs deleted and duplicated,
//! and extreme numbers written into them. Every case must end without a panic, within a time
//! bound, either in an error that names the file or in an accepted input whose output is
//! sound: accepted clips, characters and configs render through `render --validate`, accepted
//! backgrounds decode to finite depth within the size limit, accepted predictions score to
//! finite precision and recall.
//!
//! `DIHGEN_MUTATION_CASES` sets the cases per input kind (default 3,000: 18,000 cases, about a
//! minute); `DIHGEN_MUTATION_RENDERS` how many accepted cases per kind are rendered end to end
//! (default 3). The test prints, per kind: cases, clear errors, accepted and valid, failures.

use std::fmt::Write as _;
use std::fs;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use dihgen_types::rng::Rng;

/// Extreme values written over numbers of text inputs.
const EXTREME_TEXT: [&str; 10] = [
    "1e30",
    "-1e30",
    "3e38",
    "1e-30",
    "0",
    "-0",
    "NaN",
    "inf",
    "1e308",
    "99999999999",
];
/// Extreme values written over 4-byte words of binary inputs.
const EXTREME_F32: [f32; 6] = [3e38, -3e38, 1e-38, f32::NAN, f32::INFINITY, 1e30];
/// Longest a file may take to be read or refused.
const READ_BOUND: Duration = Duration::from_secs(10);
/// Longest an end-to-end render of an accepted input may take.
const RENDER_BOUND: Duration = Duration::from_secs(120);

fn knob(name: &str, default: usize) -> usize {
    std::env::var(name)
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// What happened to the cases of one input kind.
#[derive(Default)]
struct Tally {
    cases: usize,
    errors: usize,
    accepted: usize,
    rendered: usize,
    failures: Vec<String>,
}

/// One mutation of `seed` (text inputs mutate by lines and number tokens, binary ones by byte
/// runs and 4-byte words) and what it did.
fn mutate(seed: &[u8], text: bool, rng: &mut Rng) -> (Vec<u8>, String) {
    let mut b = seed.to_vec();
    let at = |rng: &mut Rng, n: usize| rng.below(n.max(1) as u64) as usize;
    match rng.below(5) {
        0 => {
            let cut = at(rng, b.len());
            b.truncate(cut);
            (b, format!("truncated at byte {cut}"))
        }
        1 => {
            let n = 1 + at(rng, 8);
            for _ in 0..n {
                let i = at(rng, b.len());
                b[i] ^= 1 << rng.below(8);
            }
            (b, format!("{n} bits flipped"))
        }
        k @ (2 | 3) if text => {
            let lines: Vec<&[u8]> = seed.split_inclusive(|&c| c == b'\n').collect();
            let i = at(rng, lines.len());
            let mut out: Vec<u8> = Vec::with_capacity(seed.len() + 64);
            for (j, l) in lines.iter().enumerate() {
                if j != i || k == 3 {
                    out.extend_from_slice(l);
                }
                if j == i && k == 3 {
                    out.extend_from_slice(l);
                }
            }
            let what = if k == 2 { "deleted" } else { "duplicated" };
            (out, format!("line {} {what}", i + 1))
        }
        k @ (2 | 3) => {
            let start = at(rng, b.len());
            let len = (1 + at(rng, 64)).min(b.len() - start);
            let run: Vec<u8> = b[start..start + len].to_vec();
            if k == 2 {
                b.drain(start..start + len);
            } else {
                b.splice(start..start, run);
            }
            let what = if k == 2 { "deleted" } else { "duplicated" };
            (b, format!("bytes {start}..{} {what}", start + len))
        }
        _ if text => {
            // The n-th number token, replaced by an extreme value.
            let is_num = |c: u8| c.is_ascii_digit() || c == b'.' || c == b'-' || c == b'e';
            let mut starts = Vec::new();
            for i in 0..b.len() {
                if b[i].is_ascii_digit() && (i == 0 || !is_num(b[i - 1])) {
                    starts.push(i);
                }
            }
            if starts.is_empty() {
                return (b, "no number to replace".into());
            }
            let s = starts[at(rng, starts.len())];
            let s = if s > 0 && b[s - 1] == b'-' { s - 1 } else { s };
            let e = s + 1 + b[s + 1..].iter().take_while(|&&c| is_num(c)).count();
            let value = EXTREME_TEXT[at(rng, EXTREME_TEXT.len())];
            b.splice(s..e, value.bytes());
            (b, format!("number at byte {s} replaced by {value}"))
        }
        _ => {
            let words = b.len() / 4;
            let w = 4 * at(rng, words);
            let value = EXTREME_F32[at(rng, EXTREME_F32.len())];
            if w + 4 <= b.len() {
                b[w..w + 4].copy_from_slice(&value.to_le_bytes());
            }
            (b, format!("word at byte {w} set to {value}"))
        }
    }
}

/// Recomputes the CRC of every whole chunk of a PNG file (length, type, data, CRC-32 of type
/// and data), leaving a cut-off last chunk as it is.
fn fix_png_crcs(png: &mut [u8]) {
    let mut at = 8;
    while at + 12 <= png.len() {
        let len = u32::from_be_bytes(png[at..at + 4].try_into().unwrap()) as usize;
        let Some(end) = (at + 8).checked_add(len).filter(|&e| e + 4 <= png.len()) else {
            return;
        };
        let mut crc = flate2::Crc::new();
        crc.update(&png[at + 4..end]);
        png[end..end + 4].copy_from_slice(&crc.sum().to_be_bytes());
        at = end + 4;
    }
}

/// Reads a mutant: an error, or `Ok` when it is accepted and sound.
type Read<'a> = &'a dyn Fn(&Path) -> anyhow::Result<()>;
/// Renders an accepted mutant (the file) into a folder.
type Render<'a> = &'a dyn Fn(&Path, &Path) -> std::process::Output;

/// An input kind: its seed files, whether it is text, and how a mutant is read and rendered end
/// to end.
struct Kind<'a> {
    name: &'a str,
    seeds: Vec<PathBuf>,
    text: bool,
    extension: &'a str,
    read: Read<'a>,
    render: Option<Render<'a>>,
}

fn run_kind(kind: &Kind, cases: usize, renders: usize, work: &Path, tally: &mut Tally) {
    let seeds: Vec<(PathBuf, Vec<u8>)> = kind
        .seeds
        .iter()
        .map(|p| (p.clone(), fs::read(p).unwrap()))
        .collect();
    let mut rng = Rng::for_item(
        0x6d75_7461,
        dihgen_types::rng::Fnv::of(kind.name.as_bytes()),
    );
    for case in 0..cases {
        let (seed_path, seed) = &seeds[case % seeds.len()];
        let (mut bytes, mut what) = mutate(seed, kind.text, &mut rng);
        if kind.extension == "png" && rng.below(2) == 0 {
            // Past the chunk checksums, so that the mutation reaches the decoder.
            fix_png_crcs(&mut bytes);
            what.push_str(", chunk CRCs recomputed");
        }
        let stem = format!("mutant-{}-{case:05}", kind.name);
        let path = work.join(format!("{stem}.{}", kind.extension));
        fs::write(&path, &bytes).unwrap();
        let label = format!(
            "{} case {case} ({}: {what})",
            kind.name,
            seed_path.display()
        );
        tally.cases += 1;
        let start = Instant::now();
        let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| (kind.read)(&path)));
        let took = start.elapsed();
        if took > READ_BOUND {
            tally.failures.push(format!("{label}: took {took:?}"));
            continue;
        }
        match outcome {
            Err(_) => tally.failures.push(format!("{label}: panicked")),
            Ok(Err(e)) => {
                let message = format!("{e:#}");
                if message.contains(&stem) {
                    tally.errors += 1;
                } else {
                    tally.failures.push(format!(
                        "{label}: the error does not name the file: {message}"
                    ));
                }
            }
            Ok(Ok(())) => {
                tally.accepted += 1;
                let Some(render) = kind.render.filter(|_| tally.rendered < renders) else {
                    continue;
                };
                tally.rendered += 1;
                let out = work.join(format!("{stem}-render"));
                let start = Instant::now();
                let result = render(&path, &out);
                let stderr = String::from_utf8_lossy(&result.stderr);
                if start.elapsed() > RENDER_BOUND {
                    tally
                        .failures
                        .push(format!("{label}: render took {:?}", start.elapsed()));
                } else if stderr.contains("panicked") {
                    tally
                        .failures
                        .push(format!("{label}: render panicked: {stderr}"));
                } else if !result.status.success() && !stderr.starts_with("error: ") {
                    tally
                        .failures
                        .push(format!("{label}: render failed unclearly: {stderr}"));
                }
                let _ = fs::remove_dir_all(&out);
            }
        }
        let _ = fs::remove_file(&path);
    }
}

/// `dihgen render --validate` of 2 samples without folds, with `args`.
fn render_with(out: &Path, args: &[&std::ffi::OsStr]) -> std::process::Output {
    crate::dihgen()
        .args(["render", "--no-progress", "--validate", "--no-folds"])
        .args(["--count", "2", "--shard-size", "2"])
        .args(args)
        .arg("--out")
        .arg(out)
        .output()
        .unwrap()
}

#[test]
fn mutated_inputs_are_refused_naming_the_file_or_give_valid_output() {
    let Some(assets) = dihgen_testkit::assets() else {
        return;
    };
    let cases = knob("DIHGEN_MUTATION_CASES", 3000);
    let renders = knob("DIHGEN_MUTATION_RENDERS", 3);
    let work = tempfile::tempdir().unwrap();
    let repo = dihgen_testkit::repo();
    let cmu = assets.join("mocap/cmu");
    let one_clip = cmu.join("01_01.bvh");

    // Dihgen's own outputs as seeds: a render config, and the ground truth of a small dataset as
    // predictions.
    let config = work.path().join("seed.toml");
    let default = dihgen_synth::config::RenderConfig::default();
    fs::write(&config, toml::to_string(&default).unwrap()).unwrap();
    let data = crate::render_dataset(3, 5);
    let mut predictions = dihgen_eval::predictions::Predictions::default();
    for sample in dihgen_format::manifest::Dataset::open(data.path())
        .unwrap()
        .samples()
    {
        let meta = sample.unwrap().meta;
        let people = meta
            .people
            .iter()
            .map(|p| dihgen_eval::predictions::PredictedPerson {
                keypoints: std::array::from_fn(|j| {
                    let k = &p.keypoints[j];
                    (k.visibility > 0).then(|| {
                        dihgen_eval::predictions::PredictedKeypoint::new(
                            k.pixel[0], k.pixel[1], 1.0,
                        )
                    })
                }),
                score: 1.0,
            })
            .collect();
        predictions.images.insert(meta.key, people);
    }
    let predicted = work.path().join("seed-predictions.json");
    predictions.write(&predicted).unwrap();
    let eval_out = work.path().join("eval");

    let read_bvh = |p: &Path| -> anyhow::Result<()> {
        let clip = dihgen_synth::bvh::Bvh::load(p)?;
        dihgen_synth::retarget::check_root_motion(&clip, None)
            .map_err(|e| e.context(p.display().to_string()))
    };
    let read_character = |p: &Path| -> anyhow::Result<()> {
        let c = dihgen_synth::character::Character::load(p)?;
        // The shared samples are skinned but no human; the cast is checked as bodies.
        if c.joint_index("LeftUpLeg").is_some() {
            dihgen_synth::plausible::check_body(&c)?;
        }
        Ok(())
    };
    let read_background = |p: &Path| -> anyhow::Result<()> {
        let frame = dihgen_data::background::load_frame(p, &[0, 65535])?;
        anyhow::ensure!(
            frame.width <= 8192
                && frame.height <= 8192
                && frame.depth.iter().all(|d| d.is_finite()),
            "{}: decoded to {}×{} with non-finite depth",
            p.display(),
            frame.width,
            frame.height
        );
        Ok(())
    };
    let read_config = |p: &Path| -> anyhow::Result<()> {
        dihgen_synth::config::RenderConfig::load(p).map(|_| ())
    };
    let read_predictions = |p: &Path| -> anyhow::Result<()> {
        let report = dihgen_eval::metrics::eval_predictions(data.path(), p, &eval_out)?;
        let text = report.to_markdown();
        anyhow::ensure!(!text.contains("NaN"), "{}: scored NaN: {text}", p.display());
        Ok(())
    };
    let render_bvh = |p: &Path, out: &Path| render_with(out, &["--mocap".as_ref(), p.as_os_str()]);
    let render_character = |p: &Path, out: &Path| {
        let c = p.as_os_str();
        render_with(
            out,
            &[
                "--characters".as_ref(),
                c,
                "--mocap".as_ref(),
                one_clip.as_os_str(),
            ],
        )
    };
    let render_config = |p: &Path, out: &Path| {
        render_with(
            out,
            &[
                "--config".as_ref(),
                p.as_os_str(),
                "--resolution".as_ref(),
                "256".as_ref(),
                "212".as_ref(),
            ],
        )
    };

    let kinds = [
        Kind {
            name: "bvh",
            seeds: ["01_01.bvh", "131_01.bvh", "131_02.bvh"]
                .map(|f| cmu.join(f))
                .to_vec(),
            text: true,
            extension: "bvh",
            read: &read_bvh,
            render: Some(&render_bvh),
        },
        Kind {
            name: "glb",
            seeds: vec![
                repo.join("characters/f01.glb"),
                assets.join("gltf/quad_skin.glb"),
            ],
            text: false,
            extension: "glb",
            read: &read_character,
            render: Some(&render_character),
        },
        Kind {
            name: "gltf",
            seeds: vec![assets.join("gltf/simple_skin.gltf")],
            text: true,
            extension: "gltf",
            read: &read_character,
            render: None,
        },
        Kind {
            name: "png",
            seeds: vec![assets.join("depth-backgrounds/7scenes/frame-000000.depth.png")],
            text: false,
            extension: "png",
            read: &read_background,
            render: None,
        },
        Kind {
            name: "toml",
            seeds: vec![config],
            text: true,
            extension: "toml",
            read: &read_config,
            render: Some(&render_config),
        },
        Kind {
            name: "predictions",
            seeds: vec![predicted],
            text: true,
            extension: "json",
            read: &read_predictions,
            render: None,
        },
    ];
    let mut table =
        String::from("kind         cases  clear errors  accepted (rendered)  failures\n");
    let mut failures = Vec::new();
    for kind in &kinds {
        let mut tally = Tally::default();
        run_kind(kind, cases, renders, work.path(), &mut tally);
        writeln!(
            table,
            "{:<12} {:>5}  {:>12}  {:>8} ({:>3})        {:>8}",
            kind.name,
            tally.cases,
            tally.errors,
            tally.accepted,
            tally.rendered,
            tally.failures.len()
        )
        .unwrap();
        failures.extend(tally.failures);
    }
    println!("{table}");
    assert!(failures.is_empty(), "{table}\n{}", failures.join("\n"));
}
