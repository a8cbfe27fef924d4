//! `qpick eval --json` on a two-object scene file: the paper's rates per scene, per class
//! and overall, fractions in [0, 1] (or null where nothing was there to rate), through the
//! real processes.

use qpick_system_tests::{
    assert_fails_naming, qpick, scratch_file, workspace_root, TWO_OBJECTS_SCENE,
};

fn check_rates(v: &serde_json::Value) {
    for key in ["grasp_success", "completion", "cleared"] {
        let x = v[key]["value"]
            .as_f64()
            .unwrap_or_else(|| panic!("no {key} in {v}"));
        assert!((0.0..=1.0).contains(&x), "{key} = {x}");
    }
    // No held grasp: no place rate (null) rather than 0 %.
    match v["place_success"]["value"].as_f64() {
        Some(x) => assert!((0.0..=1.0).contains(&x), "place_success = {x}"),
        None => assert!(v["place_success"].is_null(), "{v}"),
    }
}

fn eval_json(args: &[&str]) -> serde_json::Value {
    let scene = scratch_file(
        &format!("eval{}", args.join("")),
        "two.toml",
        TWO_OBJECTS_SCENE,
    )
    .unwrap();
    let dir = scene.parent().unwrap();
    let out = dir.join("out");
    let mut all = vec![
        "eval",
        "--suite",
        scene.to_str().unwrap(),
        "--runs",
        "1",
        "--json",
        "--out",
        out.to_str().unwrap(),
    ];
    all.extend_from_slice(args);
    let (status, stdout, stderr) = qpick(&all).unwrap();
    assert!(status.success(), "{stderr}");
    serde_json::from_str(&stdout).unwrap_or_else(|e| panic!("{e}: {stdout}"))
}

#[test]
fn eval_json_reports_the_three_rates_per_scene_and_overall() {
    let v = eval_json(&["--policy", "heuristic"]);
    let scenes = v["scenes"].as_array().unwrap();
    assert_eq!(scenes.len(), 1);
    assert_eq!(scenes[0]["name"], "two-objects");
    check_rates(&scenes[0]);
    check_rates(&v["overall"]);
    assert_eq!(v["classes"][0]["name"], "two");
    assert!(scenes[0]["attempts"].as_u64().unwrap() > 0);
    assert_eq!(scenes[0]["objects_at_start"].as_u64(), Some(2));
}

#[test]
fn the_oracle_reads_ground_truth_and_clears_two_separate_blocks() {
    let v = eval_json(&["--policy", "oracle"]);
    assert_eq!(v["policy"], "oracle");
    let s = &v["scenes"][0];
    check_rates(s);
    // A cube and a brick lying apart: the ground-truth planner picks both into the bin.
    assert_eq!(s["objects_in_bin"].as_u64(), Some(2), "{s}");
    assert_eq!(s["placed_in_bin"].as_u64(), Some(2), "{s}");
}

#[test]
fn eval_with_the_shipped_model_loads_it_and_reports() {
    let model = workspace_root().join("models/qpick.safetensors");
    assert!(
        model.exists(),
        "the shipped model is missing: {}",
        model.display()
    );
    let v = eval_json(&["--model", model.to_str().unwrap()]);
    check_rates(&v["scenes"][0]);
    check_rates(&v["overall"]);
}

#[test]
fn eval_refuses_a_bad_scene_file_naming_it() {
    let text = "[[object]]\nshape = \"dodecahedron\"\nposition = [0.5, 0.0, 0.05]\n";
    let scene = scratch_file("evalbad", "bad.toml", text).unwrap();
    let (status, _, stderr) = qpick(&[
        "eval",
        "--policy",
        "random",
        "--suite",
        scene.to_str().unwrap(),
    ])
    .unwrap();
    assert_fails_naming(status, &stderr, &["bad.toml", "shape"]);
}
