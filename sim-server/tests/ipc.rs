//! The served message flow over iceoryx2, in-process: lockstep ticks, camera trigger,
//! sim control and protective stop clearing.

mod support;

use std::time::Duration;

use ipc_types::services;
use ipc_types::transport::{Bus, Inbox, Outbox};
use ipc_types::*;
use support::{next, state_of_tick, ServerThread};

#[test]
fn lockstep_camera_and_control_flow() {
    let prefix = format!("simipc{}", std::process::id());
    let mut config = Config::default();
    config.deployment.prefix = prefix.clone();
    config.sim.default_object_count = 3;
    let server = ServerThread::start(&config, "sim-server-test");
    let bus = Bus::open(&prefix, "client").unwrap();
    let states: Inbox<RobotState> = bus.inbox(&services::ROBOT_STATE).unwrap();
    let commands: Outbox<ServoCommand> = bus.outbox(&services::SERVO_COMMAND).unwrap();
    let triggers: Outbox<CameraTrigger> = bus.outbox(&services::CAMERA_TRIGGER).unwrap();
    let frames = bus
        .slice_inbox::<FrameHeader>(&services::CAMERA_FRAME)
        .unwrap();
    let sim_req: Outbox<SimControlRequest> = bus.outbox(&services::SIM_REQUEST).unwrap();
    let sim_resp: Inbox<SimControlResponse> = bus.inbox(&services::SIM_RESPONSE).unwrap();
    let robot_req: Outbox<RobotRequest> = bus.outbox(&services::ROBOT_REQUEST).unwrap();
    let robot_resp: Inbox<RobotResponse> = bus.inbox(&services::ROBOT_RESPONSE).unwrap();

    // A late joiner gets the re-published state.
    let s = next(&states, 20);
    let mut tick = s.tick;
    let q = s.joint_positions_rad;
    for k in 0..50 {
        commands
            .send(ServoCommand {
                tick: tick + 1,
                stamp_ns: 1000 + k,
                joint_positions_rad: q,
                gripper_target_width_m: 0.085,
                gripper_force_n: 20.0,
                ..Default::default()
            })
            .unwrap();
        let s = state_of_tick(&states, tick + 1);
        assert_eq!(s.applied_command_tick, tick + 1);
        assert_eq!(s.applied_command_stamp_ns, 1000 + k);
        tick = s.tick;
    }

    triggers
        .send(CameraTrigger {
            trigger_id: 42,
            stamp_ns: 5,
        })
        .unwrap();
    let frame = frames
        .receive_timeout(Duration::from_secs(5))
        .unwrap()
        .expect("frame");
    let h = *frame.user_header();
    h.validate(frame.payload().len()).unwrap();
    assert_eq!(h.trigger_id, 42);
    assert!(h.stamps.capture_ns > 0 && h.stamps.frame_published_ns >= h.stamps.capture_ns);
    drop(frame);

    let mut req = SimControlRequest {
        request_id: 9,
        kind: SimRequestKind::GroundTruth as u32,
        ..Default::default()
    };
    sim_req.send(req).unwrap();
    let r = next(&sim_resp, 5);
    assert_eq!((r.request_id, r.ok, r.objects_total), (9, 1, 3));
    req.request_id = 10;
    req.kind = SimRequestKind::LoadScene as u32;
    req.path = FixedText::new("/nonexistent/scene.toml");
    sim_req.send(req).unwrap();
    let r = next(&sim_resp, 5);
    assert_eq!((r.request_id, r.ok), (10, 0));
    assert!(r.error.as_str().contains("nonexistent"), "{:?}", r.error);
    req.request_id = 11;
    req.kind = SimRequestKind::Reset as u32;
    req.object_count = 5;
    req.seed = 4;
    sim_req.send(req).unwrap();
    let r = next(&sim_resp, 10);
    assert_eq!((r.request_id, r.ok, r.objects_total), (11, 1, 5));

    // Over-velocity → protective stop, cleared by the dashboard request.
    let s = next(&states, 5);
    let mut q = s.joint_positions_rad;
    q[0] += 0.5;
    commands
        .send(ServoCommand {
            tick: s.tick + 1,
            joint_positions_rad: q,
            gripper_target_width_m: 0.085,
            ..Default::default()
        })
        .unwrap();
    let s = state_of_tick(&states, s.tick + 1);
    assert_eq!(s.protective_stop, 1);
    assert_eq!(
        s.protective_stop_reason,
        ProtectiveStopReason::JointVelocityLimit as u32
    );
    robot_req
        .send(RobotRequest {
            request_id: 3,
            kind: RobotRequestKind::ClearProtectiveStop as u32,
            _pad: 0,
        })
        .unwrap();
    let r = next(&robot_resp, 5);
    assert_eq!((r.request_id, r.ok), (3, 1));
    assert_eq!(r.error.as_str(), "");

    let stats = server.stop();
    assert!(stats.ticks >= 51 && stats.frames == 1, "{stats:?}");
}
