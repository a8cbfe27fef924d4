//! `qpick check`: the shipped config passes; unknown keys and out-of-range values are named.

use qpick_system_tests::{qpick, scratch_dir, unique_prefix};

#[test]
fn shipped_config_is_accepted() {
    let (status, out, err) = qpick(&["check", "--config", "configs/sim.toml"]).unwrap();
    assert!(status.success(), "stdout: {out}\nstderr: {err}");
}

#[test]
fn unknown_key_is_rejected_with_its_name_and_line() {
    let dir = scratch_dir(&unique_prefix("chkunknown")).unwrap();
    let path = dir.join("bad.toml");
    std::fs::write(
        &path,
        "[clock]\nservo_rate_hz = 125.0\nservo_rte_hz = 500.0\n",
    )
    .unwrap();
    let (status, _, err) = qpick(&["check", "--config", path.to_str().unwrap()]).unwrap();
    assert!(!status.success());
    assert!(err.contains("servo_rte_hz"), "{err}");
    assert!(err.contains("line 3"), "{err}");
    assert!(err.contains("bad.toml"), "{err}");
}

#[test]
fn out_of_range_value_is_rejected_with_its_key() {
    let dir = scratch_dir(&unique_prefix("chkrange")).unwrap();
    let path = dir.join("range.toml");
    std::fs::write(&path, "[clock]\nservo_rate_hz = -125.0\n").unwrap();
    let (status, _, err) = qpick(&["check", "--config", path.to_str().unwrap()]).unwrap();
    assert!(!status.success());
    assert!(err.contains("clock.servo_rate_hz"), "{err}");
    assert!(err.contains(":2:"), "{err}");

    std::fs::write(&path, "[workspace.bounds]\nx_min_m = 0.3\nx_max_m = 0.3\ny_min_m = -0.2\ny_max_m = 0.2\nz_min_m = 0.0\nz_max_m = 0.3\n").unwrap();
    let (status, _, err) = qpick(&["check", "--config", path.to_str().unwrap()]).unwrap();
    assert!(!status.success());
    assert!(err.contains("workspace.bounds"), "{err}");
}

#[test]
fn missing_file_is_named() {
    let (status, _, err) = qpick(&["check", "--config", "configs/does-not-exist.toml"]).unwrap();
    assert!(!status.success());
    assert!(err.contains("does-not-exist.toml"), "{err}");
}
