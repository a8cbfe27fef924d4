//! The sim-server stage's handlers: robot, camera and sim-only services (the message flow is
//! in the crate docs).

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use ipc_types::config::ClockMode;
use ipc_types::services;
use ipc_types::stage::{open_process_bus, Inputs, StageRunner};
use ipc_types::transport::{Outbox, Receive};
use ipc_types::{Config, ProcessKind, RobotState, ServoCommand};

use crate::camera::Camera;
use crate::requests::{handle_robot_request, handle_sim_request};
use crate::servo::Robot;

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

struct SimStage {
    robot: Robot,
    camera: Camera,
    /// Realtime: the newest command, applied at the next servo tick.
    pending: Option<ServoCommand>,
    last_publish: Instant,
    stats: ServeStats,
}

impl SimStage {
    fn publish_state(
        &mut self,
        states: &Outbox<RobotState>,
        state: RobotState,
    ) -> anyhow::Result<()> {
        states.send(state)?;
        self.last_publish = Instant::now();
        Ok(())
    }
}

/// Opens this process's bus and serves until SIGINT/SIGTERM.
pub fn run(config: &Config) -> anyhow::Result<()> {
    let bus = open_process_bus(config, ProcessKind::SimServer)?;
    // The servo ticks run on this thread: it stands in for the robot's own clock.
    ipc_types::realtime::apply(&config.realtime.sim, "sim-server servo");
    let stats = serve(&bus, config, &AtomicBool::new(false))?;
    tracing::info!(?stats, "sim-server stopped");
    Ok(())
}

/// Serves the robot, camera and sim-control services on `bus` until SIGINT/SIGTERM or until
/// `stop` is set.
pub fn serve(
    bus: &ipc_types::transport::Bus,
    config: &Config,
    stop: &AtomicBool,
) -> anyhow::Result<ServeStats> {
    let runner = StageRunner::start(bus, config, ProcessKind::SimServer)?;
    let camera = Camera::new(&config.camera);
    let states = bus.outbox(&services::ROBOT_STATE)?;
    let commands = bus.inbox(&services::SERVO_COMMAND)?;
    let robot_requests = bus.inbox(&services::ROBOT_REQUEST)?;
    let robot_responses = bus.outbox(&services::ROBOT_RESPONSE)?;
    let triggers = bus.inbox(&services::CAMERA_TRIGGER)?;
    let frames = bus.slice_outbox(&services::CAMERA_FRAME, camera.layout().total_len)?;
    let sim_requests = bus.inbox(&services::SIM_REQUEST)?;
    let sim_responses = bus.outbox(&services::SIM_RESPONSE)?;
    let realtime = config.clock.mode == ClockMode::Realtime;
    let period = Duration::from_secs_f64(config.clock.servo_period_s());
    let mut sim = SimStage {
        robot: Robot::from_config(config)?,
        camera,
        pending: None,
        last_publish: Instant::now(),
        stats: ServeStats::default(),
    };
    sim.publish_state(&states, sim.robot.state())?;
    let inputs = Inputs::new()
        .on(&commands, |s: &mut SimStage, cx| {
            while let Some(cmd) = commands.receive()? {
                if realtime {
                    s.pending = Some(cmd);
                } else if cmd.tick == s.robot.tick() + 1 {
                    let state = s.robot.servo(Some(&cmd), false);
                    s.publish_state(&states, state)?;
                    s.stats.ticks += 1;
                    cx.count_handled();
                } else {
                    s.stats.ignored_commands += 1;
                    let expected = s.robot.tick() + 1;
                    tracing::debug!(got = cmd.tick, expected, "command for another tick ignored");
                }
            }
            Ok(())
        })
        .on(&triggers, |s, cx| {
            while let Some(trigger) = triggers.receive()? {
                s.camera
                    .publish(&frames, &s.robot.world, trigger.trigger_id)?;
                s.stats.frames += 1;
                cx.count_handled();
                cx.apply_injected_delay();
            }
            Ok(())
        })
        .on(&robot_requests, |s, _| {
            while let Some(req) = robot_requests.receive()? {
                s.stats.requests += 1;
                robot_responses.send(handle_robot_request(&mut s.robot, &req))?;
            }
            Ok(())
        })
        .on(&sim_requests, |s, _| {
            while let Some(req) = sim_requests.receive()? {
                s.stats.requests += 1;
                sim_responses.send(handle_sim_request(&mut s.robot, &req))?;
                s.publish_state(&states, s.robot.state())?;
            }
            Ok(())
        })
        .every(if realtime { period } else { STATE_REPUBLISH }, |s, cx| {
            if realtime {
                // The newest command at the tick, also one that came in during a render.
                while let Some(cmd) = commands.receive()? {
                    s.pending = Some(cmd);
                }
                let cmd = s.pending.take();
                states.send(s.robot.servo(cmd.as_ref(), cmd.is_none()))?;
                s.stats.ticks += 1;
                cx.count_handled();
            } else if s.last_publish.elapsed() >= STATE_REPUBLISH {
                s.publish_state(&states, s.robot.state())?;
            }
            Ok(())
        });
    tracing::info!(mode = ?config.clock.mode, rate_hz = config.clock.servo_rate_hz, objects = sim.robot.world.objects().len(), "sim-server serving");
    runner.serve(&mut sim, inputs, stop)?;
    Ok(sim.stats)
}
