//! The controller's grasp and place through the real processes: grasps commanded directly
//! (`controller.policy = "scripted"`, no learning) on scene files that the simulator loads at
//! start (`sim.scene`); outcomes read from the controller's transitions log, checked against
//! the simulator's ground truth.

use ipc_types::Receive;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use ipc_types::messages::{SimControlRequest, SimControlResponse, SimRequestKind};
use ipc_types::services;
use ipc_types::transport::{Bus, Inbox, Outbox};
use qpick_system_tests::{unique_prefix, workspace_root, Deployment};

fn scene(name: &str) -> PathBuf {
    workspace_root().join("tests/corpus/scenes").join(name)
}

/// Transitions logged so far (JSON lines; a torn last line is skipped).
fn records(path: &Path) -> Vec<serde_json::Value> {
    std::fs::read_to_string(path)
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str(l).ok())
        .collect()
}

fn ground_truth(prefix: &str) -> SimControlResponse {
    let bus = Bus::open(prefix, "test-ground-truth").unwrap();
    let requests: Outbox<SimControlRequest> = bus.outbox(&services::SIM_REQUEST).unwrap();
    let responses: Inbox<SimControlResponse> = bus.inbox(&services::SIM_RESPONSE).unwrap();
    let deadline = Instant::now() + Duration::from_secs(20);
    let mut id = 1000;
    while Instant::now() < deadline {
        id += 1;
        requests
            .send(SimControlRequest {
                request_id: id,
                kind: SimRequestKind::GroundTruth as u32,
                ..Default::default()
            })
            .unwrap();
        let until = Instant::now() + Duration::from_secs(1);
        while Instant::now() < until {
            if let Some(r) = responses
                .receive_timeout(Duration::from_millis(100))
                .unwrap()
            {
                if r.request_id == id {
                    assert_eq!(r.ok, 1, "ground truth refused: {}", r.error.as_str());
                    return r;
                }
            }
        }
    }
    panic!("no ground-truth answer from sim-server");
}

struct Outcome {
    records: Vec<serde_json::Value>,
    truth: SimControlResponse,
    sim_log: String,
}

/// Starts a deployment on `scene_file` whose controller executes `actions` ([x, y, yaw]),
/// waits for their transitions, and reads the ground truth.
fn run_grasps(test: &str, scene_file: &str, actions: &[[f64; 3]]) -> Outcome {
    run_grasps_with(test, scene_file, actions, "")
}

/// [`run_grasps`] with more `[controller]` settings (TOML lines).
fn run_grasps_with(
    test: &str,
    scene_file: &str,
    actions: &[[f64; 3]],
    controller_settings: &str,
) -> Outcome {
    // `Deployment::start` uses this directory for the test (recreated there).
    let dir = std::env::temp_dir()
        .join("qpick-tests")
        .join(unique_prefix(test));
    let log = dir.join("transitions.jsonl");
    let list: Vec<String> = actions
        .iter()
        .map(|a| format!("[{:?}, {:?}, {:?}]", a[0], a[1], a[2]))
        .collect();
    let overrides = format!(
        r#"
[sim]
scene = "{scene}"
[learning]
enabled = false
[controller]
mode = "eval"
policy = "scripted"
scripted_actions = [{actions}]
transitions_log = "{log}"
idle_when_done = true
{controller_settings}
"#,
        scene = scene(scene_file).display(),
        actions = list.join(", "),
        log = log.display(),
    );
    let d = Deployment::start(test, &overrides, &[]).unwrap();
    let deadline = Instant::now() + Duration::from_secs(180);
    let recs = loop {
        let recs = records(&log);
        if recs.len() >= actions.len() {
            break recs;
        }
        assert!(
            Instant::now() < deadline,
            "{} of {} transitions within 180 s:\n{}",
            recs.len(),
            actions.len(),
            d.logs()
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let truth = ground_truth(&d.prefix);
    let sim_log = std::fs::read_to_string(d.dir.join("logs/sim-server.log")).unwrap_or_default();
    let prefix = d.prefix.clone();
    let status = d.stop().unwrap();
    assert!(
        status.success(),
        "qpick run ({prefix}) stopped with {status}"
    );
    Outcome {
        records: recs,
        truth,
        sim_log,
    }
}

/// A single grasp at `action`, whose logged reward must be `reward`.
fn one_grasp(test: &str, scene_file: &str, action: [f64; 3], reward: f64) -> Outcome {
    let o = run_grasps(test, scene_file, &[action]);
    let r = &o.records[0];
    assert_eq!(r["reward"].as_f64(), Some(reward), "{r}");
    o
}

fn flags(r: &serde_json::Value) -> Vec<String> {
    r["flags"]
        .as_array()
        .map(|a| {
            a.iter()
                .filter_map(|f| f.as_str().map(str::to_string))
                .collect()
        })
        .unwrap_or_default()
}

/// Asserts where the simulator's ground truth has the objects after the grasps, and that no
/// grasp hit a protective stop.
fn assert_ends_with(o: &Outcome, in_bin: u32, in_workspace: u32) {
    assert_eq!(o.truth.objects_in_bin, in_bin, "{:?}", o.truth);
    assert_eq!(o.truth.objects_in_workspace, in_workspace, "{:?}", o.truth);
    assert_no_protective_stop(o);
}

fn assert_no_protective_stop(o: &Outcome) {
    for r in &o.records {
        assert!(!flags(r).contains(&"protective_stop".to_string()), "{r}");
        assert!(!flags(r).contains(&"invalid".to_string()), "{r}");
    }
    assert!(
        !o.sim_log.contains("protective stop:"),
        "the simulator entered protective stop:\n{}",
        o.sim_log
    );
}

#[test]
fn a_push_beside_the_cube_moves_it_along_the_push_and_earns_one_half() {
    // Start 8 cm before the cube's centre, push along +x (rotation 0, yaw 0) by 10 cm: the
    // closed fingers meet the cube's −x face after 5.5 cm and carry it ~4.5 cm further.
    let o = run_grasps_with(
        "ctlpush",
        "one-cube.toml",
        &[[0.42, -0.05, 0.0]],
        "scripted_primitives = [1]",
    );
    let r = &o.records[0];
    assert_eq!(r["primitive"].as_u64(), Some(1), "{r}");
    assert_eq!(r["reward"].as_f64(), Some(0.5), "{r}");
    assert!(flags(r).contains(&"scene_changed".to_string()), "{r}");
    // The push ran at table height beside the cube, not on top of it.
    let z = r["target"][2].as_f64().unwrap();
    assert!(z < 0.01, "push height from the table beside the cube: {r}");
    let cube = o.truth.truth()[0];
    let (dx, dy) = (
        cube.position_m[0] as f64 - 0.5,
        cube.position_m[1] as f64 + 0.05,
    );
    assert!(dx > 0.03 && dx < 0.07, "moved {dx:.3} m along the push");
    assert!(dy.abs() < 0.015, "moved {dy:.3} m across the push");
    assert!(
        cube.position_m[2] < 0.03,
        "still lying on the table: {cube:?}"
    );
    assert_ends_with(&o, 0, 1);
}

#[test]
fn a_cube_grasped_at_its_centre_ends_in_the_bin_with_reward_one() {
    let o = one_grasp("ctlcube", "one-cube.toml", [0.5, -0.05, 0.0], 1.0);
    let r = &o.records[0];
    for f in ["contact", "held", "placed"] {
        assert!(flags(r).contains(&f.to_string()), "{f}: {r}");
    }
    // The surface height came from the heightmap: the cube's top, 5 cm.
    let z = r["target"][2].as_f64().unwrap();
    assert!((z - 0.05).abs() < 0.005, "{r}");
    assert_eq!(o.truth.objects_total, 1);
    assert_ends_with(&o, 1, 0);
}

#[test]
fn a_grasp_at_an_empty_spot_gives_reward_zero() {
    let o = one_grasp("ctlempty", "one-cube.toml", [0.4, 0.15, 0.7], 0.0);
    let r = &o.records[0];
    assert!(flags(r).is_empty(), "{r}");
    assert_eq!(r["target"][2].as_f64(), Some(0.0), "bare table: {r}");
    assert_ends_with(&o, 0, 1);
}

#[test]
fn a_grasp_on_the_edge_of_a_prism_touches_but_cannot_hold_and_gives_one_half() {
    // At the prism's apex ridge, closing across its sloping faces.
    let o = one_grasp("ctlprism", "one-prism.toml", [0.5, 0.05, 0.0], 0.5);
    let r = &o.records[0];
    let f = flags(r);
    assert!(
        f.contains(&"contact".to_string()),
        "the fingers touched it: {r}"
    );
    assert!(
        !f.contains(&"held".to_string()) && !f.contains(&"placed".to_string()),
        "{r}"
    );
    assert_ends_with(&o, 0, 1);
}

#[test]
fn after_a_protective_stop_in_the_table_the_arm_lifts_out_and_the_next_grasp_places() {
    // A controller that believes the table 15 mm lower than it is (a miscalibrated cell)
    // drives the fingers into it at an empty spot: the robot stops. It must get out of
    // that contact; before the simulator's recovery mode the stop came back on every tick,
    // the arm stayed on the table and every later approach was refused.
    let o = run_grasps_with(
        "ctlstop",
        "one-cube.toml",
        &[[0.4, 0.15, 0.7], [0.5, -0.05, 0.0]],
        "table_height_m = -0.015",
    );
    let first = flags(&o.records[0]);
    assert!(
        first.contains(&"protective_stop".to_string()),
        "{}",
        o.records[0]
    );
    assert!(
        o.sim_log.contains("finger pressed on the table"),
        "{}",
        o.sim_log
    );
    let second = flags(&o.records[1]);
    assert!(second.contains(&"placed".to_string()), "{}", o.records[1]);
    assert_eq!(o.truth.objects_in_bin, 1, "{:?}", o.truth);
}
