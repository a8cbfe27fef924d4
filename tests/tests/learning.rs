//! Training through the real processes: a short session is written, killed (the whole process
//! group, SIGKILL) mid-run, resumed, and ends with every iteration exactly once in the
//! controller's log and in the learner's replay memory.

use std::os::unix::process::CommandExt;
use std::path::Path;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use qpick_system_tests::{
    assert_each_iteration_once, iterations_in, qpick_command, scratch_dir, unique_prefix,
};

fn train(session: &Path, resume: bool) -> Command {
    let mut cmd = qpick_command().unwrap();
    cmd.args(["train", "--quiet", "--iterations", "20", "--session"])
        .arg(session)
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::piped());
    if resume {
        cmd.arg("--resume");
    }
    cmd
}

#[test]
fn a_killed_training_session_resumes_with_nothing_lost_or_repeated() {
    let dir = scratch_dir(&unique_prefix("trainresume")).unwrap();
    let session = dir.join("session");
    let log = session.join("transitions.jsonl");

    // First run, in its own process group so that the whole system can be SIGKILLed at once.
    let mut child = train(&session, false).process_group(0).spawn().unwrap();
    let deadline = Instant::now() + Duration::from_secs(240);
    while iterations_in(&log).len() < 8 {
        assert!(
            Instant::now() < deadline,
            "training wrote {} transitions in 240 s",
            iterations_in(&log).len()
        );
        if let Some(status) = child.try_wait().unwrap() {
            panic!("qpick train exited early: {status}");
        }
        std::thread::sleep(Duration::from_millis(100));
    }
    // SAFETY: kill(2) on the process group we created.
    unsafe { libc::kill(-(child.id() as libc::pid_t), libc::SIGKILL) };
    let _ = child.wait();
    let before = iterations_in(&log);
    assert!(before.len() >= 8 && before.len() < 20, "{before:?}");
    assert!(session.join("config.toml").exists());
    assert!(session
        .join("heightmaps")
        .read_dir()
        .unwrap()
        .next()
        .is_some());

    // A second `train` without --resume refuses to overwrite the session.
    let out = train(&session, false).output().unwrap();
    assert!(!out.status.success());
    assert!(String::from_utf8_lossy(&out.stderr).contains("--resume"));

    // Resume to completion.
    let out = train(&session, true).output().unwrap();
    assert!(
        out.status.success(),
        "resume failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );

    assert_each_iteration_once(&iterations_in(&log), 20, "the controller log");
    assert_each_iteration_once(
        &iterations_in(&session.join("learner/transitions.jsonl")),
        20,
        "the replay memory",
    );
    let meta: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(session.join("checkpoints/latest.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(meta["iteration"].as_u64(), Some(20), "{meta}");
    let metrics = std::fs::read_to_string(session.join("metrics.csv")).unwrap();
    let rows: Vec<&str> = metrics.lines().skip(1).collect();
    assert_eq!(rows.len(), 20, "metrics rows:\n{metrics}");
}
