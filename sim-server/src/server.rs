//! The sim-server process: robot, camera and sim-only scene services over iceoryx2.
//!
//! Message flow (pinned in the team brief):
//! * lockstep: state `t` is published at start and after every step, and re-published every
//!   ~50 ms while no command arrives; a `ServoCommand{tick: t+1}` is applied, one servo tick is
//!   stepped, and state `t+1` carries `applied_command_tick`/`applied_command_stamp_ns`.
//!   Commands for any other tick are ignored (logged). During protective stop a command still
//!   advances the tick (the arm holds; `applied_command_tick` stays at the last applied one).
//! * realtime: a wall-clock interval steps the servo with the newest command; a tick without a
//!   fresh command holds the last set-point and counts in `late_commands`.
//! * `CameraTrigger` → a rendered frame echoing `trigger_id`.
//! * `SimControlRequest` (reset, load scene, ground truth) → `SimControlResponse`;
//!   `RobotRequest{ClearProtectiveStop}` → `RobotResponse`.

use std::path::Path;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use iceoryx2::prelude::*;
use ipc_types::config::ClockMode;
use ipc_types::services;
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{write_bytes, Bus, SliceOutbox, TransportError};
use ipc_types::{
    CameraTrigger, Config, FixedText, FrameHeader, ProcessKind, RobotRequest, RobotRequestKind,
    RobotResponse, RobotState, ServoCommand, SimControlRequest, SimControlResponse, SimRequestKind,
    MAX_TRUTH_OBJECTS,
};

use crate::camera::Camera;
use crate::scene::Scene;
use crate::servo::Robot;
use crate::world::SimWorld;

/// How often the latest state is re-published while no command arrives (lockstep).
pub const STATE_REPUBLISH: Duration = Duration::from_millis(50);

/// Counters of one `serve` run.
#[derive(Debug, Clone, Copy, Default)]
pub struct ServeStats {
    pub ticks: u64,
    pub frames: u64,
    pub requests: u64,
    pub ignored_commands: u64,
}

/// Builds the world and loads the configured start scene (a scene file or a random drop).
pub fn build_robot(config: &Config) -> anyhow::Result<Robot> {
    let mut world = SimWorld::new(config).context("cannot build the simulated cell")?;
    if config.sim.scene.is_empty() {
        world.reset_random(config.sim.seed, config.sim.default_object_count as usize);
    } else {
        let scene = Scene::load(Path::new(&config.sim.scene))?;
        world.load_scene(&scene);
    }
    Ok(Robot::new(world))
}

/// Opens this process's bus and serves until SIGINT/SIGTERM.
pub fn run(config: &Config) -> anyhow::Result<()> {
    let bus = Bus::open(&config.deployment.prefix, ProcessKind::SimServer.name())?;
    bus.cleanup_dead_nodes();
    let stop = AtomicBool::new(false);
    let stats = serve(&bus, config, &stop)?;
    tracing::info!(?stats, "sim-server stopped");
    Ok(())
}

/// Serves the robot, camera and sim-control services on `bus` until SIGINT/SIGTERM or until
/// `stop` is set (checked at least every 50 ms).
pub fn serve(bus: &Bus, config: &Config, stop: &AtomicBool) -> anyhow::Result<ServeStats> {
    let mut robot = build_robot(config)?;
    let mut camera = Camera::new(&config.camera);
    let layout = camera.layout();
    let states = bus.outbox::<RobotState>(&services::ROBOT_STATE)?;
    let commands = bus.inbox::<ServoCommand>(&services::SERVO_COMMAND)?;
    let robot_requests = bus.inbox::<RobotRequest>(&services::ROBOT_REQUEST)?;
    let robot_responses = bus.outbox::<RobotResponse>(&services::ROBOT_RESPONSE)?;
    let triggers = bus.inbox::<CameraTrigger>(&services::CAMERA_TRIGGER)?;
    let frames = bus.slice_outbox::<FrameHeader>(&services::CAMERA_FRAME, layout.total_len)?;
    let sim_requests = bus.inbox::<SimControlRequest>(&services::SIM_REQUEST)?;
    let sim_responses = bus.outbox::<SimControlResponse>(&services::SIM_RESPONSE)?;
    let heartbeat = bus.start_heartbeat(
        ProcessKind::SimServer,
        Duration::from_millis(config.supervisor.heartbeat_period_ms),
    )?;
    let delay = config.injected_delay(ProcessKind::SimServer.name());
    let realtime = config.clock.mode == ClockMode::Realtime;
    let period = Duration::from_secs_f64(config.clock.servo_period_s());

    let waitset = bus.waitset()?;
    let cmd_guard = waitset.attach_notification(commands.listener())?;
    let trig_guard = waitset.attach_notification(triggers.listener())?;
    let rreq_guard = waitset.attach_notification(robot_requests.listener())?;
    let sreq_guard = waitset.attach_notification(sim_requests.listener())?;
    let tick_guard = waitset.attach_interval(if realtime { period } else { STATE_REPUBLISH })?;

    let mut stats = ServeStats::default();
    let mut fatal: Option<anyhow::Error> = None;
    let mut pending: Option<ServoCommand> = None;
    let mut last_publish = Instant::now();
    states.send(robot.state())?;
    heartbeat.set_ready();
    heartbeat.watch_main_loop(
        config.main_loop_stall_limit(),
        config.injected_hang(ProcessKind::SimServer.name()),
    );
    tracing::info!(
        prefix = bus.prefix(),
        mode = ?config.clock.mode,
        rate_hz = config.clock.servo_rate_hz,
        objects = robot.world.objects().len(),
        "sim-server ready"
    );

    let result = waitset.wait_and_process(|id| {
        heartbeat.progress();
        if stop.load(Ordering::Relaxed) {
            return CallbackProgression::Stop;
        }
        let step = (|| -> anyhow::Result<()> {
            if id.has_event_from(&cmd_guard) {
                commands.drain_events();
                while let Some(cmd) = commands.receive()? {
                    if realtime {
                        pending = Some(cmd);
                    } else if cmd.tick == robot.tick() + 1 {
                        let s = robot.servo(Some(&cmd), false);
                        states.send(s)?;
                        last_publish = Instant::now();
                        stats.ticks += 1;
                        heartbeat.count_handled();
                    } else {
                        stats.ignored_commands += 1;
                        tracing::debug!(
                            got = cmd.tick,
                            expected = robot.tick() + 1,
                            "servo command for another tick ignored"
                        );
                    }
                }
            }
            if id.has_event_from(&tick_guard) {
                if realtime {
                    let cmd = pending.take();
                    let s = robot.servo(cmd.as_ref(), cmd.is_none());
                    states.send(s)?;
                    stats.ticks += 1;
                    heartbeat.count_handled();
                } else if last_publish.elapsed() >= STATE_REPUBLISH {
                    states.send(robot.state())?;
                    last_publish = Instant::now();
                }
            }
            if id.has_event_from(&trig_guard) {
                triggers.drain_events();
                while let Some(trigger) = triggers.receive()? {
                    publish_frame(&frames, &mut camera, &robot, trigger.trigger_id)?;
                    stats.frames += 1;
                    heartbeat.count_handled();
                    if !delay.is_zero() {
                        std::thread::sleep(delay);
                    }
                }
            }
            if id.has_event_from(&rreq_guard) {
                robot_requests.drain_events();
                while let Some(req) = robot_requests.receive()? {
                    stats.requests += 1;
                    robot_responses.send(handle_robot_request(&mut robot, &req))?;
                }
            }
            if id.has_event_from(&sreq_guard) {
                sim_requests.drain_events();
                while let Some(req) = sim_requests.receive()? {
                    stats.requests += 1;
                    let resp = handle_sim_request(&mut robot, &req);
                    sim_responses.send(resp)?;
                    states.send(robot.state())?;
                    last_publish = Instant::now();
                }
            }
            Ok(())
        })();
        match step {
            Ok(()) => CallbackProgression::Continue,
            Err(e) => {
                fatal = Some(e);
                CallbackProgression::Stop
            }
        }
    });
    if let Some(e) = fatal {
        return Err(e);
    }
    let result = result.map_err(|e| anyhow::anyhow!("sim-server waitset failed: {e:?}"))?;
    tracing::info!(?result, ?stats, "sim-server stopping");
    Ok(stats)
}

/// Renders the scene and publishes one frame answering `trigger_id`.
pub fn publish_frame(
    frames: &SliceOutbox<FrameHeader>,
    camera: &mut Camera,
    robot: &Robot,
    trigger_id: u64,
) -> Result<(), TransportError> {
    let capture_ns = monotonic_ns();
    let header = camera.next_header(trigger_id, capture_ns, robot.world.sim_time_ns());
    let layout = camera.layout();
    let (rgb, depth) = camera.render(&robot.world);
    frames.send_with::<TransportError>(header, layout.total_len, |h, out| {
        let (color, rest) = out.split_at_mut(layout.depth_offset);
        write_bytes(&mut color[..rgb.len()], rgb);
        write_bytes(
            &mut color[rgb.len()..],
            &[0u8; 4][..layout.depth_offset - rgb.len()],
        );
        write_bytes(rest, ipc_types::transport::f32_as_bytes(depth));
        h.stamps.frame_published_ns = monotonic_ns();
        Ok(())
    })
}

/// Answers a robot dashboard request.
pub fn handle_robot_request(robot: &mut Robot, req: &RobotRequest) -> RobotResponse {
    let mut resp = RobotResponse {
        request_id: req.request_id,
        ..Default::default()
    };
    if req.kind == RobotRequestKind::ClearProtectiveStop as u32 {
        resp.ok = 1;
        if let Err(e) = robot.clear_protective_stop() {
            resp.error = FixedText::new(&e);
        } else {
            tracing::info!("protective stop cleared");
        }
    } else {
        resp.error = FixedText::new(&format!("unknown robot request kind {}", req.kind));
    }
    resp
}

/// Answers a sim-only control request.
pub fn handle_sim_request(robot: &mut Robot, req: &SimControlRequest) -> SimControlResponse {
    let mut resp = SimControlResponse {
        request_id: req.request_id,
        ..Default::default()
    };
    let outcome: Result<(), String> = if req.kind == SimRequestKind::Reset as u32 {
        let n = if req.object_count == 0 {
            robot.world.config().sim.default_object_count
        } else {
            req.object_count
        };
        if n > 200 {
            Err(format!("object_count {n} is above 200"))
        } else {
            let t = Instant::now();
            robot.world.reset_random(req.seed, n as usize);
            robot.after_reset();
            tracing::info!(seed = req.seed, objects = n, took = ?t.elapsed(), "scene reset");
            Ok(())
        }
    } else if req.kind == SimRequestKind::LoadScene as u32 {
        match Scene::load(Path::new(req.path.as_str())) {
            Ok(scene) => {
                robot.world.load_scene(&scene);
                robot.after_reset();
                tracing::info!(path = req.path.as_str(), "scene loaded");
                Ok(())
            }
            Err(e) => Err(e.to_string()),
        }
    } else if req.kind == SimRequestKind::GroundTruth as u32 {
        Ok(())
    } else {
        Err(format!("unknown sim request kind {}", req.kind))
    };
    let gt = robot.world.ground_truth();
    resp.objects_total = gt.total;
    resp.objects_in_workspace = gt.in_workspace;
    resp.objects_in_bin = gt.in_bin;
    resp.objects_elsewhere = gt.elsewhere;
    // Sim-only truth for evaluation and the oracle ceiling, never for a deployable policy.
    let truth = robot.world.object_truth();
    if truth.len() > MAX_TRUTH_OBJECTS {
        tracing::warn!(
            objects = truth.len(),
            "only the first {MAX_TRUTH_OBJECTS} objects' ground truth fits in the answer"
        );
    }
    for (slot, t) in resp.objects.iter_mut().zip(&truth) {
        *slot = *t;
    }
    resp.object_count = truth.len().min(MAX_TRUTH_OBJECTS) as u32;
    match outcome {
        Ok(()) => resp.ok = 1,
        Err(e) => {
            tracing::warn!("sim request {} refused: {e}", req.request_id);
            resp.error = FixedText::new(&e);
        }
    }
    resp
}

/// Loads `scene_path`, renders one frame and writes `color.png` and `depth.png` (16-bit mm)
/// into `out_dir`. Returns the two paths.
pub fn snapshot(
    config: &Config,
    scene_path: &Path,
    out_dir: &Path,
) -> anyhow::Result<(std::path::PathBuf, std::path::PathBuf)> {
    let scene = Scene::load(scene_path)?;
    let mut world = SimWorld::new(config)?;
    world.load_scene(&scene);
    let mut camera = Camera::new(&config.camera);
    let layout = camera.layout();
    let (rgb, depth) = camera.render(&world);
    crate::camera::write_pngs(out_dir, layout.width, layout.height, rgb, depth)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::messages::object_shape;
    use nalgebra::{Quaternion, UnitQuaternion};

    fn robot() -> Robot {
        Robot::new(SimWorld::new(&Config::default()).expect("default cell"))
    }

    fn request(kind: SimRequestKind, path: &str) -> SimControlRequest {
        SimControlRequest {
            request_id: 7,
            kind: kind as u32,
            path: FixedText::new(path),
            ..Default::default()
        }
    }

    #[test]
    fn loaded_scene_objects_come_back_with_poses_and_sizes() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../scenes/examples/all-shapes-03.toml");
        let path = path.to_str().expect("utf-8 path");
        let scene = Scene::load(Path::new(path)).expect("example scene");
        let mut robot = robot();
        let resp = handle_sim_request(&mut robot, &request(SimRequestKind::LoadScene, path));
        assert_eq!(resp.ok, 1, "{:?}", resp.error);
        assert_eq!(resp.object_count as usize, scene.objects.len());
        assert_eq!(resp.object_count, resp.objects_total);
        for (i, (t, o)) in resp.truth().iter().zip(&scene.objects).enumerate() {
            assert_eq!(object_shape::name(t.shape), o.shape.name(), "object {i}");
            let size = o.shape.size_m();
            for (got, full) in t.half_extents_m.iter().zip(size) {
                let want = (full * o.scale / 2.0) as f32;
                assert!((got - want).abs() < 1e-6, "object {i}: {t:?}");
            }
            // Settled where the file put it (a few mm of drop and slide at most).
            let [x, y, z] = t.position_m.map(f64::from);
            let (dx, dy) = (x - o.position_m[0], y - o.position_m[1]);
            assert!((dx * dx + dy * dy).sqrt() < 0.01, "object {i} at {x} {y}");
            assert!(z > 0.0 && z < o.position_m[2] + 0.01, "object {i} at z {z}");
            // Resting on its base: the object's z stays up, the centre at half its height.
            let [qx, qy, qz, qw] = t.orientation_xyzw.map(f64::from);
            let q = UnitQuaternion::from_quaternion(Quaternion::new(qw, qx, qy, qz));
            let up = q * nalgebra::Vector3::z();
            assert!(up.z > 0.99, "object {i} tipped: {up:?}");
            assert!(
                (z - size[2] * o.scale / 2.0).abs() < 0.005,
                "object {i} at z {z}"
            );
            let yaw = q.euler_angles().2;
            assert!(
                (yaw - o.orientation_rpy[2]).abs() < 0.05,
                "object {i} yaw {yaw}"
            );
        }
        assert!(resp.objects[resp.truth().len()..]
            .iter()
            .all(|o| *o == Default::default()));

        // A plain ground-truth query reports the same objects.
        let again = handle_sim_request(&mut robot, &request(SimRequestKind::GroundTruth, ""));
        assert_eq!(again.ok, 1);
        assert_eq!(again.truth(), resp.truth());
    }

    #[test]
    fn refused_request_still_reports_the_scene() {
        let mut robot = robot();
        let resp = handle_sim_request(
            &mut robot,
            &request(SimRequestKind::LoadScene, "/nonexistent/scene.toml"),
        );
        assert_eq!(resp.ok, 0);
        assert_eq!((resp.object_count, resp.objects_total), (0, 0));
        let mut reset = request(SimRequestKind::Reset, "");
        reset.object_count = 3;
        reset.seed = 5;
        let resp = handle_sim_request(&mut robot, &reset);
        assert_eq!((resp.ok, resp.object_count, resp.objects_total), (1, 3, 3));
        let resp = handle_sim_request(
            &mut robot,
            &SimControlRequest {
                kind: 99,
                ..Default::default()
            },
        );
        assert_eq!((resp.ok, resp.object_count), (0, 3));
        assert!(resp
            .truth()
            .iter()
            .all(|t| t.shape != object_shape::UNKNOWN));
    }
}
