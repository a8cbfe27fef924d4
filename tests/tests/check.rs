//! `qpick check`: the shipped config passes; unknown keys and out-of-range values are named.

use qpick_system_tests::{assert_fails_naming, qpick, scratch_file};

#[test]
fn shipped_config_is_accepted() {
    let (status, out, err) = qpick(&["check", "--config", "configs/sim.toml"]).unwrap();
    assert!(status.success(), "stdout: {out}\nstderr: {err}");
}

#[test]
fn unknown_key_is_rejected_with_its_name_and_line() {
    let text = "[clock]\nservo_rate_hz = 125.0\nservo_rte_hz = 500.0\n";
    let path = scratch_file("chkunknown", "bad.toml", text).unwrap();
    let (status, _, err) = qpick(&["check", "--config", path.to_str().unwrap()]).unwrap();
    assert_fails_naming(status, &err, &["servo_rte_hz", "line 3", "bad.toml"]);
}

#[test]
fn out_of_range_value_is_rejected_with_its_key() {
    let path = scratch_file(
        "chkrange",
        "range.toml",
        "[clock]\nservo_rate_hz = -125.0\n",
    )
    .unwrap();
    let (status, _, err) = qpick(&["check", "--config", path.to_str().unwrap()]).unwrap();
    assert_fails_naming(status, &err, &["clock.servo_rate_hz", ":2:"]);

    std::fs::write(&path, "[workspace.bounds]\nx_min_m = 0.3\nx_max_m = 0.3\ny_min_m = -0.2\ny_max_m = 0.2\nz_min_m = 0.0\nz_max_m = 0.3\n").unwrap();
    let (status, _, err) = qpick(&["check", "--config", path.to_str().unwrap()]).unwrap();
    assert_fails_naming(status, &err, &["workspace.bounds"]);
}

#[test]
fn missing_file_is_named() {
    let (status, _, err) = qpick(&["check", "--config", "configs/does-not-exist.toml"]).unwrap();
    assert_fails_naming(status, &err, &["does-not-exist.toml"]);
}
