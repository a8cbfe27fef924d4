//! Bad input gets a clear error, never a panic: a corpus of malformed files, each with the
//! error it must produce, and property tests of the parsers seeded with that corpus.

use std::path::{Path, PathBuf};

use ipc_types::config::Config;
use ipc_types::messages::{FrameHeader, FrameLayout, HeightmapHeader, HeightmapLayout};
use proptest::prelude::*;
use qpick_system_tests::{qpick, workspace_root};

/// Corpus files start with `# expect: <text the error must contain>` (a file that does not
/// fails the test).
fn corpus(dir: &str) -> Vec<(PathBuf, String)> {
    let dir = workspace_root().join("tests/corpus").join(dir);
    let mut out: Vec<_> = std::fs::read_dir(&dir)
        .unwrap_or_else(|e| panic!("{}: {e}", dir.display()))
        .flatten()
        .map(|e| e.path())
        .map(|p| {
            let text = std::fs::read_to_string(&p).unwrap();
            let expect = text
                .lines()
                .next()
                .and_then(|l| l.strip_prefix("# expect: "))
                .unwrap_or_else(|| panic!("{} has no `# expect: ` line", p.display()))
                .trim()
                .to_string();
            (p, expect)
        })
        .collect();
    out.sort();
    assert!(out.len() >= 5, "corpus {} is too small", dir.display());
    out
}

#[test]
fn every_malformed_config_is_rejected_naming_its_fault() {
    for (path, expect) in corpus("configs") {
        let err = Config::load(&path).expect_err(&format!("{} was accepted", path.display()));
        let msg = err.to_string();
        let file = path.file_name().unwrap().to_string_lossy().to_string();
        assert!(
            msg.contains(&expect),
            "{}: error {msg:?} does not mention {expect:?}",
            path.display()
        );
        assert!(
            msg.contains(&file),
            "{}: error {msg:?} does not name the file",
            path.display()
        );
    }
}

#[test]
fn qpick_check_exits_non_zero_on_the_corpus() {
    for (path, expect) in corpus("configs") {
        let (status, _, err) = qpick(&["check", "--config", path.to_str().unwrap()]).unwrap();
        assert!(!status.success(), "{} passed qpick check", path.display());
        assert!(err.contains(&expect), "{}: {err}", path.display());
        assert!(!err.contains("panicked"), "{}: {err}", path.display());
    }
}

fn corpus_texts() -> Vec<String> {
    corpus("configs")
        .into_iter()
        .map(|(p, _)| std::fs::read_to_string(Path::new(&p)).unwrap())
        .chain([std::fs::read_to_string(workspace_root().join("configs/sim.toml")).unwrap()])
        .collect()
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    /// Any mutation of a corpus file (a cut, an inserted byte run) parses or errors, never panics.
    #[test]
    fn config_parser_never_panics(seed in 0usize..64, cut in 0usize..4096, insert in proptest::collection::vec(any::<u8>(), 0..16)) {
        let texts = corpus_texts();
        let text = &texts[seed % texts.len()];
        let mut bytes = text.as_bytes().to_vec();
        let at = cut.min(bytes.len());
        bytes.splice(at..at, insert);
        let mutated = String::from_utf8_lossy(&bytes);
        let _ = Config::parse(&mutated, "mutated.toml");
    }

    /// Frame headers with arbitrary sizes, intrinsics and poses are validated, never trusted.
    #[test]
    fn frame_header_validation_never_panics(width in any::<u32>(), height in any::<u32>(), fx in any::<f64>(), pose_value in any::<f64>(), len in 0usize..4_000_000) {
        let header = FrameHeader {
            width,
            height,
            fx,
            fy: 450.0,
            cx: 320.0,
            cy: 240.0,
            camera_to_world: [pose_value, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0, 0.0, 0.0, 0.0, 0.0, 1.0],
            color_encoding: 1,
            depth_encoding: 1,
            ..Default::default()
        };
        if let Ok(layout) = header.validate(len) {
            prop_assert_eq!(layout, FrameLayout::new(width as usize, height as usize));
            prop_assert_eq!(layout.total_len, len);
            prop_assert!(fx.is_finite() && fx > 0.0 && pose_value.is_finite());
        }
    }

    #[test]
    fn heightmap_header_validation_never_panics(rows in any::<u32>(), cols in any::<u32>(), cell in any::<f64>(), len in 0usize..1_000_000) {
        let header = HeightmapHeader { rows, cols, cell_m: cell, ..Default::default() };
        if let Ok(layout) = header.validate(len) {
            prop_assert_eq!(layout, HeightmapLayout::new(rows as usize, cols as usize));
            prop_assert_eq!(layout.total_len, len);
        }
    }
}

#[test]
fn a_truncated_checkpoint_is_refused_with_a_clear_error() {
    let dir =
        qpick_system_tests::scratch_dir(&qpick_system_tests::unique_prefix("truncck")).unwrap();
    let shipped = workspace_root().join("models/qpick");
    let bytes = std::fs::read(shipped.with_extension("safetensors")).unwrap();
    std::fs::write(dir.join("cut.safetensors"), &bytes[..bytes.len() / 2]).unwrap();
    std::fs::copy(shipped.with_extension("json"), dir.join("cut.json")).unwrap();
    let model = dir.join("cut.safetensors");
    let (status, _, err) = qpick(&[
        "eval",
        "--model",
        model.to_str().unwrap(),
        "--suite",
        "scenes/examples/sparse-01.toml",
        "--runs",
        "1",
        "--out",
        dir.join("out").to_str().unwrap(),
    ])
    .unwrap();
    assert!(!status.success(), "a truncated checkpoint was accepted");
    assert!(err.contains("inference") && err.contains("cut"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn a_corrupted_session_is_refused_naming_the_file() {
    let dir =
        qpick_system_tests::scratch_dir(&qpick_system_tests::unique_prefix("badsession")).unwrap();
    std::fs::write(dir.join("config.toml"), "[learning\ngamma = \n").unwrap();
    let (status, _, err) =
        qpick(&["train", "--resume", "--session", dir.to_str().unwrap()]).unwrap();
    assert!(!status.success());
    assert!(err.contains("config.toml"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
}

#[test]
fn every_malformed_scene_file_is_refused_by_qpick_naming_file_index_and_field() {
    let mut n = 0;
    for (path, expect) in corpus("scenes/bad") {
        let out = qpick_system_tests::scratch_dir(&qpick_system_tests::unique_prefix("badscene"))
            .unwrap();
        let (status, _, err) = qpick(&[
            "sim",
            "snapshot",
            "--scene",
            path.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .unwrap();
        assert!(!status.success(), "{} was accepted", path.display());
        let file = path.file_name().unwrap().to_string_lossy().to_string();
        assert!(err.contains(&file), "{file}: {err}");
        for part in expect.split_whitespace() {
            let value = part.split_once('=').map_or(part, |(_, v)| v);
            if value != "none" {
                assert!(
                    err.contains(value),
                    "{file}: error {err:?} does not mention {value:?}"
                );
            }
        }
        assert!(!err.contains("panicked"), "{err}");
        n += 1;
    }
    assert!(n >= 10, "scene corpus too small: {n}");
}
