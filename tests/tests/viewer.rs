//! The viewer through the real processes: `qpick demo --record F.mcap` with the shipped model
//! on a two-object scene, the recording read back with the MCAP format's own reader (the
//! `mcap` crate): every stream present, camera frames, heightmaps, Q-map overlays and
//! proposals one per frame, actions and transitions one per line of the run's transition log;
//! the demo's GIF written with a picture per frame and every grasp marked.

use std::collections::HashMap;

use qpick_system_tests::{
    assert_fails_naming, qpick, scratch_dir, scratch_file, unique_prefix, workspace_root,
    TWO_OBJECTS_SCENE,
};

/// Messages per topic and each topic's schema name.
fn read_recording(path: &std::path::Path) -> (HashMap<String, usize>, HashMap<String, String>) {
    let bytes = std::fs::read(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut counts = HashMap::new();
    let mut schemas = HashMap::new();
    for message in mcap::MessageStream::new(&bytes).expect("an MCAP file") {
        let message = message.expect("a readable message");
        let topic = message.channel.topic.clone();
        *counts.entry(topic.clone()).or_insert(0) += 1;
        if let Some(s) = &message.channel.schema {
            schemas.insert(topic, s.name.clone());
        }
    }
    (counts, schemas)
}

#[test]
fn a_demo_recording_reads_back_with_every_stream_and_the_expected_counts() {
    let scene = scratch_file("viewerdemo", "two.toml", TWO_OBJECTS_SCENE).unwrap();
    let dir = scene.parent().unwrap();
    let out = dir.join("out");
    let recording = dir.join("run.mcap");
    let model = workspace_root().join("models/qpick.safetensors");
    let (status, stdout, stderr) = qpick(&[
        "demo",
        "--model",
        model.to_str().unwrap(),
        "--scene",
        scene.to_str().unwrap(),
        "--out",
        out.to_str().unwrap(),
        "--record",
        recording.to_str().unwrap(),
    ])
    .unwrap();
    assert!(status.success(), "{stderr}");

    let (counts, schemas) = read_recording(&recording);
    let n = |topic: &str| counts.get(topic).copied().unwrap_or(0);
    let transitions_logged = std::fs::read_to_string(out.join("transitions.jsonl"))
        .unwrap()
        .lines()
        .filter(|l| !l.trim().is_empty())
        .count();
    assert!(
        transitions_logged >= 2,
        "two objects need two grasps at least"
    );
    let frames = n("/camera/color");
    // One frame per decision, and the last look at the cleared workspace.
    assert!(frames > transitions_logged, "{counts:?}");
    for topic in [
        "/camera/depth",
        "/camera/points",
        "/heightmap/color",
        "/heightmap/depth",
        "/inference/proposal",
        "/qmap/overlay",
        "/qmap/annotations",
    ] {
        assert_eq!(n(topic), frames, "{topic}: {counts:?}");
    }
    assert_eq!(n("/learning/action"), transitions_logged, "{counts:?}");
    assert_eq!(n("/learning/transition"), transitions_logged, "{counts:?}");
    assert_eq!(n("/scene/static"), 1);
    assert!(n("/profile/stage_latency") >= 1, "{counts:?}");
    // The arm moved for seconds of robot time, logged at up to 25 Hz.
    for topic in ["/robot/joint_states", "/robot/gripper", "/scene/robot"] {
        assert!(n(topic) > 25, "{topic}: {counts:?}");
    }
    assert!(n("/scene/sim_truth") >= 1, "{counts:?}");
    assert_eq!(schemas["/camera/color"], "foxglove.RawImage");
    assert_eq!(schemas["/camera/points"], "foxglove.PointCloud");
    assert_eq!(schemas["/robot/joint_states"], "foxglove.JointStates");
    assert_eq!(schemas["/scene/robot"], "foxglove.SceneUpdate");

    let gif = out.join("episode.gif");
    let bytes = std::fs::read(&gif).unwrap();
    assert_eq!(&bytes[..6], b"GIF89a", "{}", gif.display());
    let expected = format!("({frames} camera frames, {transitions_logged} grasps marked");
    assert!(stdout.contains(&expected), "{expected} not in: {stdout}");
}

#[test]
fn a_recording_never_overwrites_a_file_and_view_needs_a_sink() {
    let dir = scratch_dir(&unique_prefix("viewerbad")).unwrap();
    let existing = dir.join("old.mcap");
    std::fs::write(&existing, b"an earlier recording").unwrap();
    let (status, _, stderr) = qpick(&[
        "eval",
        "--policy",
        "random",
        "--suite",
        "scenes/paper/sparse-01.toml",
        "--runs",
        "1",
        "--out",
        dir.join("out").to_str().unwrap(),
        "--record",
        existing.to_str().unwrap(),
    ])
    .unwrap();
    assert_fails_naming(status, &stderr, &["--record", "old.mcap"]);
    assert_eq!(std::fs::read(&existing).unwrap(), b"an earlier recording");

    let (status, _, stderr) = qpick(&["view", "--prefix", "nobody-here"]).unwrap();
    assert_fails_naming(status, &stderr, &["--viewer", "--record"]);

    let missing_dir = dir.join("no/such/dir/run.mcap");
    let (status, _, stderr) = qpick(&["demo", "--record", missing_dir.to_str().unwrap()]).unwrap();
    assert_fails_naming(status, &stderr, &["does not exist"]);
}

#[test]
fn the_live_viewer_speaks_the_foxglove_websocket_protocol() {
    use std::io::{Read, Write};
    let port = std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port();
    let prefix = unique_prefix("viewerlive");
    let mut child = std::process::Command::new(qpick_system_tests::binary("qpick").unwrap())
        .current_dir(workspace_root())
        .args(["view", "--prefix", &prefix, "--viewer", "--duration", "20s"])
        .args(["--viewer-port", &port.to_string()])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    let deadline = std::time::Instant::now() + std::time::Duration::from_secs(15);
    let mut stream = loop {
        match std::net::TcpStream::connect(("127.0.0.1", port)) {
            Ok(s) => break s,
            Err(e) if std::time::Instant::now() > deadline => panic!("no server on {port}: {e}"),
            Err(_) => std::thread::sleep(std::time::Duration::from_millis(100)),
        }
    };
    stream
        .set_read_timeout(Some(std::time::Duration::from_secs(10)))
        .unwrap();
    write!(
        stream,
        "GET / HTTP/1.1\r\nHost: 127.0.0.1:{port}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
         Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n\r\n"
    )
    .unwrap();
    // The handshake answer, then the server's first message (its serverInfo, JSON).
    let mut got = Vec::new();
    let mut buf = [0u8; 4096];
    while !String::from_utf8_lossy(&got).contains("\"serverInfo\"") {
        let n = stream.read(&mut buf).expect("the server answers");
        assert!(n > 0, "closed: {}", String::from_utf8_lossy(&got));
        got.extend_from_slice(&buf[..n]);
    }
    let text = String::from_utf8_lossy(&got);
    assert!(text.starts_with("HTTP/1.1 101"), "{text}");
    assert!(text.contains("foxglove.sdk.v1"), "{text}");
    assert!(text.contains("\"qpick\""), "{text}");
    // The viewer's channels are advertised to the client.
    while !String::from_utf8_lossy(&got).contains("/camera/color") {
        let n = stream
            .read(&mut buf)
            .expect("the server advertises its channels");
        assert!(n > 0);
        got.extend_from_slice(&buf[..n]);
    }
    // SIGTERM: the viewer's bus notices, the thread ends and the process exits cleanly.
    // SAFETY: kill(2) on our own child's pid.
    unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
    let status = child.wait().unwrap();
    assert!(status.success(), "{status}");
    assert!(qpick_system_tests::ipc_residue(&prefix).is_empty());
}
