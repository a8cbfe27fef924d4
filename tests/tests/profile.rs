//! `qpick profile` against a running deployment: every stage is reported, and a delay injected
//! into one stage (test-only config knob) is attributed to that stage alone.

use qpick_system_tests::{qpick, Deployment};

fn stage<'a>(report: &'a serde_json::Value, name: &str) -> &'a serde_json::Value {
    report["stages"]
        .as_array()
        .unwrap()
        .iter()
        .find(|s| s["stage"] == name)
        .unwrap_or_else(|| panic!("no stage {name} in {report}"))
}

#[test]
fn profile_attributes_an_injected_delay_to_its_stage() {
    // Far above any stage's own latency on a loaded 2-core machine (inference is the slowest).
    const DELAY_MS: f64 = 1500.0;
    let d = Deployment::start(
        "profdelay",
        &format!(
            "[learning]\nenabled = false\n[testing]\ndelay_stage = \"perception\"\ndelay_ms = {}\n",
            DELAY_MS as u64
        ),
        &[],
    )
    .unwrap();
    let config = d.config_path.to_str().unwrap().to_string();
    let (status, out, err) = qpick(&[
        "profile",
        "--config",
        &config,
        "--duration",
        "20s",
        "--json",
    ])
    .unwrap();
    assert!(status.success(), "{err}\n{}", d.logs());
    let report: serde_json::Value =
        serde_json::from_str(&out).unwrap_or_else(|e| panic!("{e}: {out}"));
    for s in report["stages"]
        .as_array()
        .unwrap()
        .iter()
        .chain(report["servo"].as_array().unwrap())
    {
        if s["stage"] == "servo_tick_jitter" {
            continue;
        }
        assert!(
            s["count"].as_u64().unwrap() > 0,
            "stage {} has no samples: {report}",
            s["stage"]
        );
    }
    let delayed = stage(&report, "frame_to_heightmap")["p50_ms"]
        .as_f64()
        .unwrap();
    assert!(
        delayed >= DELAY_MS,
        "perception p50 {delayed} ms < injected {DELAY_MS} ms: {report}"
    );
    for other in [
        "capture_to_frame_published",
        "heightmap_to_qmaps",
        "qmaps_to_proposal_received",
        "proposal_to_first_setpoint",
    ] {
        let p50 = stage(&report, other)["p50_ms"].as_f64().unwrap();
        assert!(
            p50 < DELAY_MS / 2.0,
            "{other} p50 {p50} ms is not well below the injected delay: {report}"
        );
    }
    assert!(d.stop().unwrap().success());
}

#[test]
fn profile_of_a_running_deployment_reports_every_stage() {
    let d = Deployment::start("profall", "[learning]\nenabled = false\n", &[]).unwrap();
    let config = d.config_path.to_str().unwrap().to_string();
    let trace = d.dir.join("trace.json");
    let (status, out, err) = qpick(&[
        "profile",
        "--config",
        &config,
        "--duration",
        "8s",
        "--json",
        "--trace",
        trace.to_str().unwrap(),
    ])
    .unwrap();
    assert!(status.success(), "{err}");
    let report: serde_json::Value = serde_json::from_str(&out).unwrap();
    for s in report["stages"].as_array().unwrap() {
        assert!(s["count"].as_u64().unwrap() > 0, "{report}");
    }
    let t: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&trace).unwrap()).unwrap();
    assert!(!t["traceEvents"].as_array().unwrap().is_empty());
    assert!(d.stop().unwrap().success());
}
