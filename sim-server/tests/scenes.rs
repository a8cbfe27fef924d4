//! The malformed-scene corpus (`tests/corpus/scenes/bad/` at the workspace root): every file gets its error, naming the
//! file, the object index and the field its first line expects. The shipped examples load.

use std::path::{Path, PathBuf};

use sim_server::scene::Scene;

fn corpus() -> Vec<PathBuf> {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../tests/corpus/scenes/bad");
    let mut files: Vec<PathBuf> = std::fs::read_dir(&dir)
        .unwrap()
        .map(|e| e.unwrap().path())
        .filter(|p| p.extension().is_some_and(|e| e == "toml"))
        .collect();
    files.sort();
    files
}

#[test]
fn every_bad_scene_gets_its_error() {
    let files = corpus();
    assert!(files.len() >= 10, "corpus has {} files", files.len());
    for path in files {
        let text = std::fs::read_to_string(&path).unwrap();
        let expect = text
            .lines()
            .next()
            .unwrap()
            .trim_start_matches("# expect:")
            .trim();
        let mut index = None;
        let mut field = "";
        for part in expect.split_whitespace() {
            match part.split_once('=') {
                Some(("index", "none")) => index = None,
                Some(("index", i)) => index = Some(i.parse::<usize>().unwrap()),
                Some(("field", f)) => field = f,
                _ => panic!("{}: bad expect line", path.display()),
            }
        }
        let err = Scene::load(&path).expect_err(&path.display().to_string());
        let msg = err.to_string();
        assert_eq!(err.index, index, "{msg}");
        assert_eq!(err.field, field, "{msg}");
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        assert!(msg.contains(&format!("`{field}`")), "{msg}");
        if let Some(i) = index {
            assert!(msg.contains(&format!("object {i}")), "{msg}");
        }
    }
}

#[test]
fn example_scenes_load_and_settle_on_the_table() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/examples");
    let mut n = 0;
    for entry in std::fs::read_dir(&dir).unwrap() {
        let path = entry.unwrap().path();
        let scene = Scene::load(&path).unwrap();
        let mut world = sim_server::world::SimWorld::new(&ipc_types::Config::default()).unwrap();
        world.load_scene(&scene);
        let gt = world.ground_truth();
        assert_eq!(gt.total as usize, scene.objects.len());
        assert_eq!(gt.in_workspace, gt.total, "{}: {gt:?}", path.display());
        n += 1;
    }
    assert!(n >= 3);
}
