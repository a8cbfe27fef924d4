//! The newcomer's example runs: one frame followed through the four processes to a motion.

use std::process::Command;

use qpick_system_tests::bin_dir;

#[test]
fn follow_one_frame_example_traces_every_hop() {
    // `cargo test` builds the examples beside the binaries.
    let exe = bin_dir().join("examples/follow_one_frame");
    assert!(exe.exists(), "{} not built", exe.display());
    let out = Command::new(&exe).output().expect("example runs");
    let stdout = String::from_utf8_lossy(&out.stdout);
    assert!(
        out.status.success(),
        "{stdout}\n{}",
        String::from_utf8_lossy(&out.stderr)
    );
    for hop in [
        "camera/trigger",
        "camera/frame",
        "perception/heightmap",
        "inference/proposal",
        "robot/command",
        "learner/transition",
    ] {
        assert!(stdout.contains(hop), "no {hop} line:\n{stdout}");
    }
    // Every process it started stopped cleanly on SIGTERM.
    assert_eq!(stdout.matches("exit status: 0").count(), 4, "{stdout}");
}
