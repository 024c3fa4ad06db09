//! `dihgen character build --count`: the CLI dresses sampled characters by default and writes
//! the same characters and cast.json records as the library's cast builder.

use dihgen_authoring::cast::{self, CastFile, CastOptions};

#[test]
fn cast_build_through_the_cli_matches_the_library() {
    let Some(dir) = dihgen_testkit::mpfb2() else {
        return;
    };
    let lib = tempfile::tempdir().unwrap();
    let options = CastOptions {
        count: 2,
        seed: 9,
        clothes: None,
        outfits: true,
    };
    let built = cast::build_cast_with(&dir, &options, lib.path()).unwrap();
    let cli = tempfile::tempdir().unwrap();
    crate::run_ok(
        crate::dihgen()
            .args(["character", "build", "--count", "2", "--seed", "9"])
            .arg("--mpfb2")
            .arg(&dir)
            .arg("--out")
            .arg(cli.path()),
    );
    let text = std::fs::read_to_string(cli.path().join(cast::CAST_JSON)).unwrap();
    let cli_cast: CastFile = serde_json::from_str(&text).unwrap();
    assert_eq!(cli_cast.characters.len(), 2);
    for (a, e) in cli_cast.characters.iter().zip(&built.characters) {
        assert!(e.garments.is_some(), "{}: not dressed", e.id);
        assert_eq!(
            (&a.id, &a.outfit, &a.garments),
            (&e.id, &e.outfit, &e.garments)
        );
        assert_eq!(
            std::fs::read(cli.path().join(&e.file)).unwrap(),
            std::fs::read(lib.path().join(&e.file)).unwrap()
        );
    }
}

/// The JSON and BIN chunks of a `.glb`.
fn glb_chunks(bytes: &[u8]) -> (serde_json::Value, usize) {
    let u32_at = |i: usize| u32::from_le_bytes(bytes[i..i + 4].try_into().unwrap()) as usize;
    let json_len = u32_at(12);
    let json = serde_json::from_slice(&bytes[20..20 + json_len]).unwrap();
    // The BIN chunk's data start after its 8-byte header.
    (json, 20 + json_len + 8)
}

/// The `.glb` `bytes` (BIN chunk data at `bin`) with its JSON chunk replaced by `json`.
fn glb_with_json(bytes: &[u8], bin: usize, json: &str) -> Vec<u8> {
    let mut chunk = json.as_bytes().to_vec();
    while !chunk.len().is_multiple_of(4) {
        chunk.push(b' ');
    }
    let rest = &bytes[bin - 8..];
    let mut out = bytes[..8].to_vec();
    out.extend(((12 + 8 + chunk.len() + rest.len()) as u32).to_le_bytes());
    out.extend((chunk.len() as u32).to_le_bytes());
    out.extend(&bytes[16..20]);
    out.extend(chunk);
    out.extend(rest);
    out
}

/// Refuses `file` as a character of `dihgen render`: its stderr.
fn refused_character(file: &std::path::Path) -> String {
    let out = tempfile::tempdir().unwrap();
    crate::run_err(
        crate::dihgen()
            .args(["render", "--no-progress", "--count", "1", "--characters"])
            .arg(file)
            .arg("--out")
            .arg(out.path()),
    )
}

#[test]
fn characters_that_are_no_plausible_body_are_refused_naming_the_file_and_the_place() {
    let repo = dihgen_testkit::repo();
    let bytes = std::fs::read(repo.join("characters/f01.glb")).unwrap();
    let tmp = tempfile::tempdir().unwrap();

    // One vertex of the first primitive at x = 3e38 (refused by the reader, naming the
    // accessor), or 5 m aside (a valid file, but no body).
    let (json, bin) = glb_chunks(&bytes);
    let position = json["meshes"][0]["primitives"][0]["attributes"]["POSITION"]
        .as_u64()
        .unwrap();
    let accessor = &json["accessors"][position as usize];
    let view = &json["bufferViews"][accessor["bufferView"].as_u64().unwrap() as usize];
    let stride = view["byteStride"].as_u64().unwrap_or(12) as usize;
    let start = bin
        + view["byteOffset"].as_u64().unwrap_or(0) as usize
        + accessor["byteOffset"].as_u64().unwrap_or(0) as usize;
    let at = start + 100 * stride;
    let accessor_name = format!("POSITION accessor {position}");
    for (x, name, expected) in [
        (
            3e38f32,
            "spiked.glb",
            [accessor_name.as_str(), "vertex 100 at", "1e4 m"],
        ),
        (
            5.0,
            "wide.glb",
            [
                "is not a plausible body",
                "vertex 100 at",
                "expected a body 0.5–2.5 m tall",
            ],
        ),
    ] {
        let mut moved = bytes.clone();
        moved[at..at + 4].copy_from_slice(&x.to_le_bytes());
        let file = tmp.path().join(name);
        std::fs::write(&file, &moved).unwrap();
        let err = refused_character(&file);
        dihgen_testkit::assert_mentions(&err, &[&[name][..], &expected[..]].concat());
    }

    // Left and right arms swapped in the node names.
    let text = std::str::from_utf8(&bytes[20..bin - 8]).unwrap();
    let swapped = text
        .replace("\"LeftArm\"", "\"@\"")
        .replace("\"RightArm\"", "\"LeftArm\"")
        .replace("\"@\"", "\"RightArm\"");
    assert_ne!(swapped, text);
    let mirrored = glb_with_json(&bytes, bin, swapped.trim_end());
    let file = tmp.path().join("mirrored.glb");
    std::fs::write(&file, &mirrored).unwrap();
    let err = refused_character(&file);
    dihgen_testkit::assert_mentions(
        &err,
        &[
            "mirrored.glb is not a plausible body",
            "keypoint LeftShoulder (joint LeftArm)",
            "to the body's right of RightShoulder",
        ],
    );
}
