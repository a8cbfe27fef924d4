//! Faults during training: each process in turn is SIGKILLed mid-run; the supervisor restarts
//! it, training continues to the end, and no transition is lost or duplicated (the controller
//! logs before publishing and resends what the learner has not acknowledged; the learner
//! ignores duplicates by iteration). A second deployment on a prefix in use is refused.

use std::collections::BTreeMap;
use std::io::{BufRead, BufReader};
use std::path::Path;
use std::process::{Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use qpick_system_tests::{
    bin_dir, binary, pid_alive, scratch_dir, unique_prefix, workspace_root, Deployment,
};

const ITERATIONS: u64 = 24;

fn iterations_in(path: &Path) -> BTreeMap<u64, usize> {
    let mut counts = BTreeMap::new();
    for line in std::fs::read_to_string(path).unwrap_or_default().lines() {
        if let Ok(v) = serde_json::from_str::<serde_json::Value>(line) {
            *counts.entry(v["iteration"].as_u64().unwrap()).or_insert(0) += 1;
        }
    }
    counts
}

fn kill_during_training(process: &str) {
    let dir = scratch_dir(&unique_prefix(&format!("kill{process}"))).unwrap();
    let session = dir.join("session");
    let mut child = Command::new(binary("qpick").unwrap())
        .args([
            "train",
            "--quiet",
            "--iterations",
            &ITERATIONS.to_string(),
            "--session",
        ])
        .arg(&session)
        .current_dir(workspace_root())
        .env("QPICK_BIN_DIR", bin_dir())
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let lines = Arc::new(Mutex::new(Vec::<String>::new()));
    let sink = Arc::clone(&lines);
    let pipe = child.stderr.take().unwrap();
    std::thread::spawn(move || {
        for l in BufReader::new(pipe).lines().map_while(Result::ok) {
            sink.lock().unwrap().push(l);
        }
    });
    let log = session.join("transitions.jsonl");
    let deadline = Instant::now() + Duration::from_secs(240);
    while iterations_in(&log).len() < 6 {
        assert!(
            Instant::now() < deadline,
            "no progress: {:?}",
            lines.lock().unwrap()
        );
        assert!(
            child.try_wait().unwrap().is_none(),
            "train exited early: {:?}",
            lines.lock().unwrap()
        );
        std::thread::sleep(Duration::from_millis(50));
    }
    let ready = lines
        .lock()
        .unwrap()
        .iter()
        .find(|l| l.contains("ready:"))
        .cloned()
        .unwrap();
    let at = ready.find(&format!("{process} (pid ")).unwrap() + process.len() + 6;
    let pid: u32 = ready[at..]
        .split(')')
        .next()
        .unwrap()
        .trim()
        .parse()
        .unwrap();
    // SAFETY: kill(2) on a pid the supervisor reported as its child.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < deadline + Duration::from_secs(120),
            "training did not finish after the kill"
        );
        std::thread::sleep(Duration::from_millis(100));
    };
    let out = lines.lock().unwrap().join("\n");
    assert!(
        status.success(),
        "training failed after killing {process}:\n{out}"
    );
    assert!(
        out.contains(&format!("{process} died")),
        "the supervisor did not see {process} die:\n{out}"
    );
    assert!(!pid_alive(pid));
    let expected: Vec<u64> = (0..ITERATIONS).collect();
    let controller = iterations_in(&log);
    assert_eq!(
        controller.keys().copied().collect::<Vec<_>>(),
        expected,
        "controller log after killing {process}"
    );
    assert!(
        controller.values().all(|&n| n == 1),
        "duplicated: {controller:?}"
    );
    let learner = iterations_in(&session.join("learner/transitions.jsonl"));
    assert_eq!(
        learner.keys().copied().collect::<Vec<_>>(),
        expected,
        "learner log after killing {process}"
    );
    assert!(
        learner.values().all(|&n| n == 1),
        "duplicated in the learner: {learner:?}"
    );
}

#[test]
fn sigkill_of_sim_server_during_training_loses_nothing() {
    kill_during_training("sim-server");
}

#[test]
fn sigkill_of_perception_during_training_loses_nothing() {
    kill_during_training("perception");
}

#[test]
fn sigkill_of_inference_during_training_loses_nothing() {
    kill_during_training("inference");
}

#[test]
fn sigkill_of_controller_during_training_loses_nothing() {
    kill_during_training("controller");
}

#[test]
fn a_second_deployment_on_a_prefix_in_use_is_refused() {
    let d = Deployment::start(
        "prefixinuse",
        "[learning]\nenabled = false\n",
        &["--only", "sim-server"],
    )
    .unwrap();
    let out = Command::new(binary("qpick").unwrap())
        .args([
            "run",
            "--config",
            d.config_path.to_str().unwrap(),
            "--only",
            "sim-server",
        ])
        .env("QPICK_BIN_DIR", bin_dir())
        .output()
        .unwrap();
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("already in use"), "{err}");
    assert!(d.stop().unwrap().success());
}

/// `process`'s main loop hangs 2 s after start (test-only knob): it stays alive but its
/// heartbeat stops, so the supervisor must kill it and start a new one.
fn hung_process_is_killed_and_restarted(process: &str) {
    let mut d = Deployment::start(
        &format!("hang{process}"),
        &format!("[learning]\nenabled = false\n[supervisor]\nheartbeat_timeout_s = 2.0\n[testing]\nhang_stage = \"{process}\"\nhang_after_s = 2.0\n"),
        &[],
    )
    .unwrap();
    let hung = d.pid_of(process).unwrap();
    d.wait_for_line("heartbeat silent", Duration::from_secs(30))
        .unwrap();
    d.wait_for_line(&format!("{process} died"), Duration::from_secs(10))
        .unwrap();
    let deadline = Instant::now() + Duration::from_secs(10);
    while pid_alive(hung) && Instant::now() < deadline {
        std::thread::sleep(Duration::from_millis(50));
    }
    assert!(
        !pid_alive(hung),
        "the hung {process} process was not killed"
    );
    d.wait_for_line("restarting", Duration::from_secs(10))
        .unwrap();
    let (status, out) = d.stop_with_output().unwrap();
    assert!(status.success(), "{status}: {out:?}");
}

#[test]
fn a_hung_perception_is_killed_and_restarted() {
    hung_process_is_killed_and_restarted("perception");
}

#[test]
fn a_hung_controller_is_killed_and_restarted() {
    hung_process_is_killed_and_restarted("controller");
}
