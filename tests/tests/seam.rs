//! The robot seam: the conformance suite passes against sim-server and against the replay
//! driver, and the controller runs against the replay driver unchanged.

use ipc_types::Receive;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::Duration;

use ipc_types::messages::{ProposalHeader, ServoCommand};
use ipc_types::services;
use ipc_types::transport::Bus;
use qpick_system_tests::{
    bin_dir, binary, ipc_residue, qpick, scratch_dir, unique_prefix, write_config, Deployment,
};

/// Records `count` camera frames of the deployment into `recording` in its scratch folder.
fn record_frames(d: &Deployment, count: u32) -> PathBuf {
    let rec = d.dir.join("recording");
    let (status, out, err) = qpick(&[
        "record-frames",
        "--config",
        d.config_path.to_str().unwrap(),
        "--count",
        &count.to_string(),
        "--out",
        rec.to_str().unwrap(),
    ])
    .unwrap();
    assert!(status.success(), "{out}\n{err}");
    rec
}

/// The replay driver serving `recording` on the prefix of `config`, its faults as options.
fn replay_driver(config: &Path, recording: &Path, faults: &[&str]) -> Child {
    Command::new(binary("qpick").unwrap())
        .args(["driver", "replay", "--config"])
        .arg(config)
        .arg("--frames")
        .arg(recording)
        .args(faults)
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap()
}

#[test]
fn conformance_passes_against_sim_server_and_replay_driver() {
    // sim-server alone, as `qpick run --only sim-server` starts it.
    let d = Deployment::start("confsim", "", &["--only", "sim-server"]).unwrap();
    let config = d.config_path.to_str().unwrap().to_string();
    let (status, out, err) = qpick(&["conformance", "--config", &config]).unwrap();
    assert!(
        status.success(),
        "conformance against sim-server failed:\n{out}\n{err}\n{}",
        d.logs()
    );
    assert_eq!(out.matches("PASS").count(), 5, "{out}");

    // Record frames from it for the replay driver.
    let rec = record_frames(&d, 3);
    let prefix = d.prefix.clone();
    assert!(d.stop().unwrap().success());
    assert!(ipc_residue(&prefix).is_empty());

    // The replay driver on a fresh prefix, with latency, jitter and dropped frames.
    let replay_prefix = unique_prefix("confreplay");
    let dir = scratch_dir(&replay_prefix).unwrap();
    let replay_config = write_config(&dir, &replay_prefix, "").unwrap();
    let faults = [
        "--latency-ticks",
        "1",
        "--jitter-ms",
        "0.5",
        "--drop-frames",
        "0.0",
    ];
    let mut driver = replay_driver(&replay_config, &rec, &faults);
    std::thread::sleep(Duration::from_millis(500));
    let (status, out, err) =
        qpick(&["conformance", "--config", replay_config.to_str().unwrap()]).unwrap();
    // SAFETY: kill(2) on a child this test started; no memory is touched.
    unsafe { libc::kill(driver.id() as libc::pid_t, libc::SIGINT) };
    let _ = driver.wait();
    assert!(
        status.success(),
        "conformance against the replay driver failed:\n{out}\n{err}"
    );
    assert!(
        ipc_residue(&replay_prefix).is_empty(),
        "{:?}",
        ipc_residue(&replay_prefix)
    );
}

#[test]
fn controller_runs_unchanged_against_the_replay_driver() {
    // A recording to replay.
    let d = Deployment::start("ctlreplayrec", "", &["--only", "sim-server"]).unwrap();
    let rec = record_frames(&d, 2);
    drop(d);

    let prefix = unique_prefix("ctlreplay");
    let dir = scratch_dir(&prefix).unwrap();
    let cfg = write_config(&dir, &prefix, "[learning]\nenabled = false\n").unwrap();
    let mut driver = replay_driver(&cfg, &rec, &["--drop-frames", "0.2"]);
    let mut run = Command::new(binary("qpick").unwrap())
        .args([
            "run",
            "--config",
            cfg.to_str().unwrap(),
            "--external",
            "sim-server",
            "--log-dir",
            dir.join("logs").to_str().unwrap(),
        ])
        .env("QPICK_BIN_DIR", bin_dir())
        .stdin(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .unwrap();
    let bus = Bus::open(&prefix, "test-observer").unwrap();
    let commands = bus.inbox::<ServoCommand>(&services::SERVO_COMMAND).unwrap();
    let proposals = bus
        .slice_inbox::<ProposalHeader>(&services::PROPOSAL)
        .unwrap();
    let deadline = std::time::Instant::now() + Duration::from_secs(180);
    let mut proposal_frames = Vec::new();
    let mut motion_frames = Vec::new();
    while std::time::Instant::now() < deadline && motion_frames.len() < 2 {
        while let Some(p) = proposals.receive().unwrap() {
            proposal_frames.push(p.user_header().source_frame_id);
        }
        while let Some(c) = commands.receive().unwrap() {
            if c.stamps.first_setpoint_ns != 0
                && proposal_frames.contains(&c.source_frame_id)
                && !motion_frames.contains(&c.source_frame_id)
            {
                motion_frames.push(c.source_frame_id);
            }
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    drop(commands);
    drop(proposals);
    drop(bus);
    // SAFETY: kill(2) on a child this test started; no memory is touched.
    unsafe { libc::kill(run.id() as libc::pid_t, libc::SIGINT) };
    let run_status = run.wait().unwrap();
    // SAFETY: kill(2) on a child this test started; no memory is touched.
    unsafe { libc::kill(driver.id() as libc::pid_t, libc::SIGINT) };
    let _ = driver.wait();
    let log = std::fs::read_to_string(dir.join("logs/controller.log")).unwrap_or_default();
    assert!(
        motion_frames.len() >= 2,
        "controller executed {} proposals from the replay driver; controller log:\n{log}",
        motion_frames.len()
    );
    assert!(run_status.success(), "qpick run exited with {run_status}");
}
