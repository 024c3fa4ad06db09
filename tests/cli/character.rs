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
