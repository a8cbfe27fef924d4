//! The scene-file parser never panics: property test over mutations of the good examples and
//! of the malformed corpus (each must parse or return a `SceneError`, never crash).

use std::path::PathBuf;

use proptest::prelude::*;
use sim_server::scene::Scene;

fn seeds() -> Vec<String> {
    let root = PathBuf::from(env!("CARGO_MANIFEST_DIR"));
    let mut texts = Vec::new();
    for dir in [
        root.join("../scenes/examples"),
        root.join("../scenes/paper"),
        root.join("../tests/corpus/scenes/bad"),
    ] {
        for e in std::fs::read_dir(&dir)
            .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
            .flatten()
        {
            texts.push(std::fs::read_to_string(e.path()).unwrap());
        }
    }
    assert!(texts.len() >= 10);
    texts
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn scene_parser_never_panics(pick in 0usize..64, cut in 0usize..4096, insert in proptest::collection::vec(any::<u8>(), 0..24)) {
        let texts = seeds();
        let mut bytes = texts[pick % texts.len()].as_bytes().to_vec();
        let at = cut.min(bytes.len());
        bytes.splice(at..at, insert);
        let text = String::from_utf8_lossy(&bytes);
        if let Err(e) = Scene::parse(&text, "mutated.toml") {
            prop_assert!(e.to_string().contains("mutated.toml"), "error does not name the file: {e}");
        }
    }
}
