//! `qpick conformance`: checks any implementation of the robot and camera services (the seam a
//! real UR5 driver and camera implement) against the contract in `docs/robot-interface.md`.
//! It commands the robot, so nothing else may drive it meanwhile (start the driver alone, e.g.
//! `qpick run --only sim-server`).

use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::config::Config;
use ipc_types::messages::{
    CameraTrigger, FrameHeader, ProtectiveStopReason, RobotRequest, RobotRequestKind,
    RobotResponse, RobotState, ServoCommand,
};
use ipc_types::services;
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{Bus, Client, Inbox, Outbox, Receive, SliceInbox};
use serde::Serialize;

#[derive(Debug, Clone, Serialize)]
pub struct CheckResult {
    pub check: String,
    pub passed: bool,
    pub detail: String,
}

struct Robot {
    states: Inbox<RobotState>,
    commands: Outbox<ServoCommand>,
    dashboard: Client<RobotRequest, RobotResponse>,
    triggers: Outbox<CameraTrigger>,
    frames: SliceInbox<FrameHeader>,
    gripper_force_n: f64,
    max_width_m: f64,
    timeout: Duration,
}

impl Robot {
    fn next_state(&self) -> Result<RobotState> {
        self.states.receive_timeout(self.timeout)?.with_context(|| {
            format!(
                "no robot state on {} within {:?}",
                self.states.service(),
                self.timeout
            )
        })
    }

    /// Waits for a state newer than `tick`.
    fn state_after(&self, tick: u64) -> Result<RobotState> {
        let deadline = Instant::now() + self.timeout;
        loop {
            let s = self.next_state()?;
            if s.tick > tick {
                return Ok(s);
            }
            if Instant::now() > deadline {
                bail!("robot state stuck at tick {tick}");
            }
        }
    }

    /// Answers the latest state with a set-point and returns the state that follows it.
    fn step(&self, last: &RobotState, q: [f64; 6], width_m: f64) -> Result<RobotState> {
        self.commands.send(ServoCommand {
            tick: last.tick + 1,
            stamp_ns: monotonic_ns(),
            joint_positions_rad: q,
            gripper_target_width_m: width_m,
            gripper_force_n: self.gripper_force_n,
            ..Default::default()
        })?;
        self.state_after(last.tick)
    }
}

/// Runs every check against the deployment `config.deployment.prefix`.
pub fn run(config: &Config) -> Result<Vec<CheckResult>> {
    let bus = Bus::open(&config.deployment.prefix, "conformance")?;
    let robot = Robot {
        states: bus.inbox(&services::ROBOT_STATE)?,
        commands: bus.outbox(&services::SERVO_COMMAND)?,
        dashboard: Client::open(&bus, &services::ROBOT_REQUEST, &services::ROBOT_RESPONSE)?,
        triggers: bus.outbox(&services::CAMERA_TRIGGER)?,
        frames: bus.slice_inbox(&services::CAMERA_FRAME)?,
        gripper_force_n: config.robot.gripper_force_n,
        max_width_m: config.robot.gripper_max_width_m,
        timeout: Duration::from_secs(5),
    };
    type Check = fn(&Robot, &Config) -> Result<String>;
    let checks: [(&str, Check); 5] = [
        ("state_stream", check_state_stream),
        ("follows_commands", check_follows_commands),
        ("gripper", check_gripper),
        ("protective_stop", check_protective_stop),
        ("camera", check_camera),
    ];
    let mut results = Vec::new();
    for (name, check) in checks {
        let outcome = check(&robot, config);
        results.push(CheckResult {
            check: name.into(),
            passed: outcome.is_ok(),
            detail: match outcome {
                Ok(d) => d,
                Err(e) => format!("{e:#}"),
            },
        });
    }
    Ok(results)
}

fn check_state_stream(robot: &Robot, config: &Config) -> Result<String> {
    let mut s = robot.next_state()?;
    let first = s;
    let mut last_stamp = s.stamp_ns;
    let n = 100;
    for _ in 0..n {
        let next = robot.step(&s, s.joint_positions_rad, robot.max_width_m)?;
        if next.stamp_ns < last_stamp {
            bail!("stamp went back: {} after {}", next.stamp_ns, last_stamp);
        }
        if next.sim_time_ns != 0 && next.sim_time_ns < s.sim_time_ns {
            bail!("sim time went back at tick {}", next.tick);
        }
        last_stamp = next.stamp_ns;
        s = next;
    }
    let expected_period = (1e9 / config.clock.servo_rate_hz).round() as u64;
    if s.servo_period_ns.abs_diff(expected_period) > expected_period / 50 {
        bail!(
            "servo_period_ns {} does not match the configured {} Hz ({expected_period} ns)",
            s.servo_period_ns,
            config.clock.servo_rate_hz
        );
    }
    if s.tick < first.tick + n {
        bail!("tick advanced {} over {n} commands", s.tick - first.tick);
    }
    let wall_s = (s.stamp_ns - first.stamp_ns) as f64 / 1e9;
    Ok(format!(
        "{} ticks, stamps monotonic, period {} ns, {:.0} ticks/s wall",
        s.tick - first.tick,
        s.servo_period_ns,
        (s.tick - first.tick) as f64 / wall_s.max(1e-9)
    ))
}

/// A smooth 0.1 rad move of the base joint and back; the state must track each set-point.
fn check_follows_commands(robot: &Robot, config: &Config) -> Result<String> {
    let mut s = robot.next_state()?;
    let start = s.joint_positions_rad;
    let rate = config.clock.servo_rate_hz;
    let ticks = (rate * 1.0).round() as usize;
    let amplitude = 0.1;
    let mut worst = 0.0f64;
    let mut prev_target = start;
    for i in 0..=2 * ticks {
        let phase = i as f64 / (2 * ticks) as f64 * std::f64::consts::TAU;
        let mut q = start;
        q[0] += amplitude * 0.5 * (1.0 - phase.cos());
        s = robot.step(&s, q, robot.max_width_m)?;
        if s.protective_stop != 0 {
            bail!(
                "protective stop ({:?}) during a move within limits",
                ProtectiveStopReason::from_code(s.protective_stop_reason)
            );
        }
        // The state reports the set-point it applied, or trails it by one tick on hardware.
        let err = (s.joint_positions_rad[0] - q[0])
            .abs()
            .min((s.joint_positions_rad[0] - prev_target[0]).abs());
        worst = worst.max(err);
        prev_target = q;
    }
    for _ in 0..(rate * 0.2) as usize {
        s = robot.step(&s, start, robot.max_width_m)?;
    }
    let final_err = (s.joint_positions_rad[0] - start[0]).abs();
    if worst > 0.01 || final_err > 1e-3 {
        bail!("tracking error {worst:.4} rad (tolerance 0.01), final error {final_err:.5} rad (tolerance 0.001)");
    }
    Ok(format!(
        "0.1 rad base move: worst tracking error {worst:.5} rad, final {final_err:.6} rad"
    ))
}

fn settle_gripper(
    robot: &Robot,
    mut s: RobotState,
    width: f64,
    max_s: f64,
    rate: f64,
) -> Result<RobotState> {
    let hold = s.joint_positions_rad;
    let mut moving_ticks = 0;
    for _ in 0..(max_s * rate) as usize {
        s = robot.step(&s, hold, width)?;
        if s.gripper_moving == 0 {
            moving_ticks += 1;
            if moving_ticks > 5 {
                break;
            }
        } else {
            moving_ticks = 0;
        }
    }
    Ok(s)
}

fn check_gripper(robot: &Robot, config: &Config) -> Result<String> {
    let rate = config.clock.servo_rate_hz;
    let s = robot.next_state()?;
    let open = settle_gripper(robot, s, robot.max_width_m, 3.0, rate)?;
    if (open.gripper_width_m - robot.max_width_m).abs() > 0.003 {
        bail!(
            "opened to {:.4} m, expected {:.4} m ± 3 mm",
            open.gripper_width_m,
            robot.max_width_m
        );
    }
    let closed = settle_gripper(robot, open, 0.0, 3.0, rate)?;
    if closed.gripper_width_m > 0.005 || closed.gripper_object_detected != 0 {
        bail!(
            "empty close: width {:.4} m (expected < 5 mm), object_detected {}",
            closed.gripper_width_m,
            closed.gripper_object_detected
        );
    }
    settle_gripper(robot, closed, robot.max_width_m, 3.0, rate)?;
    Ok(format!(
        "open {:.4} m, empty close {:.4} m without object detected",
        open.gripper_width_m, closed.gripper_width_m
    ))
}

fn check_protective_stop(robot: &Robot, config: &Config) -> Result<String> {
    let mut s = robot.next_state()?;
    let hold = s.joint_positions_rad;
    // A jump of 3× the velocity limit within one tick.
    let mut jump = hold;
    jump[0] += 3.0 * config.robot.joint_velocity_limit_rad_s / config.clock.servo_rate_hz;
    s = robot.step(&s, jump, robot.max_width_m)?;
    for _ in 0..5 {
        if s.protective_stop != 0 {
            break;
        }
        s = robot.step(&s, jump, robot.max_width_m)?;
    }
    if s.protective_stop == 0 {
        bail!("a command at 3× the joint velocity limit did not trigger protective stop");
    }
    let reason = ProtectiveStopReason::from_code(s.protective_stop_reason);
    if !matches!(
        reason,
        Some(
            ProtectiveStopReason::JointVelocityLimit | ProtectiveStopReason::JointAccelerationLimit
        )
    ) {
        bail!("protective stop reason {reason:?}, expected a velocity or acceleration limit");
    }
    let stopped_at = s.joint_positions_rad;
    // Commands are ignored while stopped.
    let mut away = stopped_at;
    away[0] += 0.002;
    for _ in 0..5 {
        s = robot.step(&s, away, robot.max_width_m)?;
    }
    if (s.joint_positions_rad[0] - stopped_at[0]).abs() > 1e-6 {
        bail!("the arm moved while in protective stop");
    }
    let request = RobotRequest {
        kind: RobotRequestKind::ClearProtectiveStop as u32,
        ..Default::default()
    };
    let response = robot
        .dashboard
        .call(request, robot.timeout, || anyhow::Ok(()))?
        .with_context(|| {
            format!(
                "no response to ClearProtectiveStop within {:?}",
                robot.timeout
            )
        })?;
    if response.ok == 0 {
        bail!("ClearProtectiveStop refused: {}", response.error.as_str());
    }
    // Resume from where the arm stands.
    s = robot.next_state()?;
    let here = s.joint_positions_rad;
    for _ in 0..5 {
        s = robot.step(&s, here, robot.max_width_m)?;
    }
    if s.protective_stop != 0 {
        bail!("still in protective stop after it was cleared");
    }
    Ok(format!(
        "stopped with {reason:?}, commands ignored while stopped, cleared on request"
    ))
}

fn check_camera(robot: &Robot, _config: &Config) -> Result<String> {
    while robot.frames.receive()?.is_some() {}
    let mut last_id = None;
    let mut detail = String::new();
    for k in 0..3u64 {
        let trigger_id = monotonic_ns() + k;
        let sent = monotonic_ns();
        robot.triggers.send(CameraTrigger {
            trigger_id,
            stamp_ns: sent,
        })?;
        let deadline = Instant::now() + robot.timeout;
        let frame = loop {
            if let Some(f) = robot.frames.receive_timeout(Duration::from_millis(100))? {
                if f.user_header().trigger_id == trigger_id {
                    break f;
                }
            }
            if Instant::now() > deadline {
                bail!(
                    "no frame answered trigger {trigger_id} within {:?}",
                    robot.timeout
                );
            }
        };
        let h = *frame.user_header();
        let layout = h
            .validate(frame.payload().len())
            .context("frame header inconsistent with its payload")?;
        if h.stamps.capture_ns == 0 || h.stamps.frame_published_ns < h.stamps.capture_ns {
            bail!(
                "frame stamps out of order: capture {} published {}",
                h.stamps.capture_ns,
                h.stamps.frame_published_ns
            );
        }
        if let Some(prev) = last_id {
            if h.frame_id <= prev {
                bail!("frame_id {} not increasing after {prev}", h.frame_id);
            }
        }
        last_id = Some(h.frame_id);
        detail = format!(
            "3 triggers answered; {}×{} frame, fx {:.1}, latency trigger→published {:.1} ms",
            layout.width,
            layout.height,
            h.fx,
            (h.stamps.frame_published_ns.saturating_sub(sent)) as f64 / 1e6
        );
    }
    Ok(detail)
}

pub fn format_results(results: &[CheckResult]) -> String {
    let mut out = String::new();
    for r in results {
        out.push_str(&format!(
            "{} {:<18} {}\n",
            if r.passed { "PASS" } else { "FAIL" },
            r.check,
            r.detail
        ));
    }
    out
}
