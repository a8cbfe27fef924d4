//! The controller stage: its one handler is the robot program, a long procedure that waits on
//! its own (every wait slice asks the bus whether to stop, which is its progress).

use std::sync::atomic::AtomicBool;
use std::time::{Duration, Instant};

use ipc_types::config::{Config, ControllerMode};
use ipc_types::messages::ProcessKind;
use ipc_types::stage::{open_process_bus, Inputs, StageRunner};

use crate::drive::drive;
use crate::episode::Episode;
use crate::ipc_env::IpcEnv;
use crate::ipc_robot::IpcRobot;
use crate::primitives::Arm;
use crate::servo::ServoError;

/// The controller process: opens its ports, reports ready and runs the episode loop (or, in
/// idle mode, waits) until the configured iterations are done or SIGTERM/SIGINT arrives.
pub fn run(config: &Config) -> anyhow::Result<()> {
    let bus = open_process_bus(config, ProcessKind::Controller)?;
    let stage = StageRunner::start(&bus, config, ProcessKind::Controller)?;
    // The servo loop runs on this thread (the episode feeds it between motions).
    ipc_types::realtime::apply(&config.realtime.controller, "controller servo");
    let robot = IpcRobot::open(&bus)?;
    let mut env = IpcEnv::open(&stage, config)?;
    let idle = !config.controller.autorun || config.controller.mode == ControllerMode::Idle;
    if idle {
        return idle_until_stopped(&stage);
    }
    let result = stage.run_task(|_| {
        let (mut episode, tail) = Episode::new(config)?;
        env.learner.unacked = tail.into_iter().map(|r| (r, None)).collect();
        tracing::info!(iteration = episode.iteration, resend = env.learner.unacked.len(), mode = ?config.controller.mode, "controller running");
        let mut arm = Arm::new(robot, config);
        let result = drive(config, &mut episode, &mut arm, &mut env);
        let s = arm.servo.stats();
        tracing::info!(
            commands = s.commands,
            overruns = s.overruns,
            max_cycle_us = s.max_cycle_ns / 1000,
            late_commands = s.late_commands,
            protective_stops = s.protective_stops,
            "servo statistics"
        );
        Ok(result)
    })?;
    match result {
        Ok(stats) => {
            tracing::info!(?stats, "episode finished");
            // Give the learner a moment to acknowledge the last transitions.
            let deadline =
                Instant::now() + Duration::from_secs_f64(config.controller.ack_timeout_s);
            while !env.learner.unacked.is_empty() && Instant::now() < deadline {
                if env.service_acks().is_err() || bus.termination_requested() {
                    break;
                }
                std::thread::sleep(Duration::from_millis(20));
            }
            if config.controller.idle_when_done && !bus.termination_requested() {
                return idle_until_stopped(&stage);
            }
            Ok(())
        }
        Err(ServoError::Terminated) => {
            tracing::info!("termination requested");
            Ok(())
        }
        Err(e) => Err(anyhow::anyhow!("controller: {e}")),
    }
}

/// Idle mode (or done with `idle_when_done`): alive and ready until SIGTERM/SIGINT.
fn idle_until_stopped(stage: &StageRunner) -> anyhow::Result<()> {
    tracing::info!("controller idle: waiting for termination");
    stage.serve(&mut (), Inputs::new(), &AtomicBool::new(false))
}
