//! Whole-system tests of the foundation: the real processes started by the real supervisor on
//! a private prefix, one frame followed end to end, and a SIGKILLed process restarted.

use ipc_types::Receive;
use std::time::{Duration, Instant};

use ipc_types::messages::{ProposalHeader, ServoCommand};
use ipc_types::services;
use ipc_types::transport::Bus;
use qpick_system_tests::{ipc_residue, pid_alive, Deployment};

/// Waits for a servo command that starts the motion of a proposal, and returns it with the
/// proposal header seen for the same frame.
fn follow_one_frame(bus: &Bus, timeout: Duration) -> (ServoCommand, ProposalHeader) {
    let commands = bus.inbox::<ServoCommand>(&services::SERVO_COMMAND).unwrap();
    let proposals = bus
        .slice_inbox::<ProposalHeader>(&services::PROPOSAL)
        .unwrap();
    let mut seen = Vec::new();
    let deadline = Instant::now() + timeout;
    while Instant::now() < deadline {
        while let Some(p) = proposals.receive().unwrap() {
            seen.push(*p.user_header());
        }
        while let Some(cmd) = commands.receive().unwrap() {
            if cmd.source_frame_id != 0 && cmd.stamps.first_setpoint_ns != 0 {
                if let Some(p) = seen
                    .iter()
                    .find(|p| p.source_frame_id == cmd.source_frame_id)
                {
                    return (cmd, *p);
                }
            }
        }
        std::thread::sleep(Duration::from_millis(2));
    }
    panic!(
        "no servo command following a proposal within {timeout:?} (proposals seen: {})",
        seen.len()
    );
}

fn assert_stamps_in_order(cmd: &ServoCommand, proposal: &ProposalHeader) {
    let stages = cmd.stamps.ordered();
    for (name, stamp) in stages {
        assert!(stamp > 0, "stage {name} has no stamp: {:?}", cmd.stamps);
    }
    for pair in stages.windows(2) {
        assert!(
            pair[0].1 <= pair[1].1,
            "{} after {}: {:?}",
            pair[0].0,
            pair[1].0,
            cmd.stamps
        );
    }
    // The proposal carries the same upstream stamps as the command derived from it.
    assert_eq!(proposal.stamps.capture_ns, cmd.stamps.capture_ns);
    assert_eq!(
        proposal.stamps.heightmap_published_ns,
        cmd.stamps.heightmap_published_ns
    );
    assert_eq!(
        proposal.stamps.qmaps_published_ns,
        cmd.stamps.qmaps_published_ns
    );
}

#[test]
fn one_frame_travels_through_every_process_and_nothing_is_left() {
    let d = Deployment::start("oneframe", "[learning]\nenabled = false\n", &[]).unwrap();
    let prefix = d.prefix.clone();
    let pids = d.pids();
    assert_eq!(pids.len(), 4, "{:?}", d.supervisor_output());
    {
        let bus = Bus::open(&prefix, "test-observer").unwrap();
        let (cmd, proposal) = follow_one_frame(&bus, Duration::from_secs(120));
        assert_stamps_in_order(&cmd, &proposal);
    }
    let status = d.stop().unwrap();
    assert!(status.success(), "qpick run exited with {status}");
    for pid in pids {
        assert!(!pid_alive(pid), "process {pid} outlived the supervisor");
    }
    let residue = ipc_residue(&prefix);
    assert!(residue.is_empty(), "shared-memory files left: {residue:?}");
}

#[test]
fn sigkilled_process_is_restarted_and_frames_flow_again() {
    let mut d = Deployment::start("sigkill", "[learning]\nenabled = false\n", &[]).unwrap();
    let prefix = d.prefix.clone();
    let victim = d.pid_of("perception").expect("perception pid");
    {
        let bus = Bus::open(&prefix, "test-observer").unwrap();
        follow_one_frame(&bus, Duration::from_secs(120));
    }
    // SAFETY: kill(2) on a pid the supervisor reported as its child.
    unsafe { libc::kill(victim as libc::pid_t, libc::SIGKILL) };
    d.wait_for_line("perception died", Duration::from_secs(20))
        .unwrap();
    d.wait_for_line("restarting", Duration::from_secs(20)).ok();
    // Frames flow again through the new perception process.
    let deadline = Instant::now() + Duration::from_secs(60);
    let bus = Bus::open(&prefix, "test-observer-2").unwrap();
    let (cmd, proposal) =
        follow_one_frame(&bus, deadline.saturating_duration_since(Instant::now()));
    assert_stamps_in_order(&cmd, &proposal);
    drop(bus);
    assert!(!pid_alive(victim));
    let status = d.stop().unwrap();
    assert!(status.success(), "qpick run exited with {status}");
    assert!(ipc_residue(&prefix).is_empty());
}
