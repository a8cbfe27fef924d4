//! Faults during training: each process in turn is SIGKILLed mid-run; the supervisor restarts
//! it, training continues to the end, and no transition is lost or duplicated (the controller
//! logs before publishing and resends what the learner has not acknowledged; the learner
//! ignores duplicates by iteration). A second deployment on a prefix in use is refused.

use std::process::Command;
use std::time::{Duration, Instant};

use qpick_system_tests::{
    assert_each_iteration_once, bin_dir, binary, iterations_in, pid_alive, qpick_command,
    ready_pid, scratch_dir, spawn_collecting_stderr, unique_prefix, Deployment,
};

const ITERATIONS: u64 = 24;

fn kill_during_training(process: &str) {
    let dir = scratch_dir(&unique_prefix(&format!("kill{process}"))).unwrap();
    let session = dir.join("session");
    let mut train = qpick_command().unwrap();
    train
        .args([
            "train",
            "--quiet",
            "--iterations",
            &ITERATIONS.to_string(),
            "--session",
        ])
        .arg(&session);
    let (mut child, lines) = spawn_collecting_stderr(train).unwrap();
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
    let pid = ready_pid(&lines.lock().unwrap(), process).unwrap();
    // SAFETY: kill(2) on a pid the supervisor reported as its child.
    unsafe { libc::kill(pid as libc::pid_t, libc::SIGKILL) };
    // A hang guard, not a timing claim: counted from the kill, and generous, because the seven
    // fault tests run side by side and may share two cores with other work.
    let finish_deadline = Instant::now() + Duration::from_secs(480);
    let status = loop {
        if let Some(s) = child.try_wait().unwrap() {
            break s;
        }
        assert!(
            Instant::now() < finish_deadline,
            "training did not finish within 480 s of the kill"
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
    assert_each_iteration_once(
        &iterations_in(&log),
        ITERATIONS,
        &format!("the controller log after killing {process}"),
    );
    assert_each_iteration_once(
        &iterations_in(&session.join("learner/transitions.jsonl")),
        ITERATIONS,
        &format!("the learner log after killing {process}"),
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
