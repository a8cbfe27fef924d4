//! A second implementation of the robot/camera seam, to prove it: camera frames replayed from
//! a recording (`qpick record-frames`) and a kinematic arm emulator that behaves like a real
//! driver — it runs on the wall clock, answers with configurable latency and jitter, drops
//! frames, enforces the joint limits with a protective stop — and offers no sim-only service.

use ipc_types::Receive;
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use iceoryx2::prelude::CallbackProgression;
use ipc_types::config::Config;
use ipc_types::messages::{
    CameraTrigger, FixedText, FrameHeader, FrameLayout, ProcessKind, ProtectiveStopReason,
    RobotRequest, RobotRequestKind, RobotResponse, RobotState, ServoCommand, COLOR_ENCODING_RGB8,
    DEPTH_ENCODING_F32_M,
};
use ipc_types::records::png::{read_color_depth, write_color_depth, ColorDepth};
use ipc_types::services;
use ipc_types::time::monotonic_ns;
use ipc_types::transport::{f32_as_bytes, Bus};
use rand::rngs::StdRng;
use rand::{Rng, SeedableRng};
use serde::{Deserialize, Serialize};

/// Camera intrinsics and pose of a recording (`camera.json`).
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(deny_unknown_fields)]
pub struct RecordedCamera {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    pub camera_to_world: [f64; 16],
    /// Depth PNG scale: metres per unit of the 16-bit value.
    pub depth_scale_m: f64,
}

/// One recorded frame: RGB8 and depth (m).
#[derive(Debug)]
pub struct RecordedFrame {
    pub color: Vec<u8>,
    pub depth_m: Vec<f32>,
}

/// Writes a frame into a recording directory as `frame_NNNN_color.png` and a 16-bit
/// `frame_NNNN_depth.png` (units of `depth_scale_m`).
pub fn write_frame(
    dir: &Path,
    index: usize,
    cam: &RecordedCamera,
    color: &[u8],
    depth_m: &[f32],
) -> Result<()> {
    let depth = depth_m
        .iter()
        .map(|d| {
            if d.is_finite() && *d > 0.0 {
                (*d as f64 / cam.depth_scale_m).round().clamp(0.0, 65535.0) as u16
            } else {
                0
            }
        })
        .collect();
    let pair = ColorDepth {
        width: cam.width,
        height: cam.height,
        color: color.to_vec(),
        depth,
    };
    let (color_path, depth_path) = frame_paths(dir, index);
    write_color_depth(&color_path, &depth_path, &pair)
        .with_context(|| format!("cannot write frame {index} of the recording"))
}

/// The colour and depth PNG paths of a recorded frame.
fn frame_paths(dir: &Path, index: usize) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("frame_{index:04}_color.png")),
        dir.join(format!("frame_{index:04}_depth.png")),
    )
}

/// Loads a recording directory, naming the file and what is wrong with it.
pub fn load_recording(dir: &Path) -> Result<(RecordedCamera, Vec<RecordedFrame>)> {
    let cam_path = dir.join("camera.json");
    let text = std::fs::read_to_string(&cam_path)
        .with_context(|| format!("cannot read {}", cam_path.display()))?;
    let cam: RecordedCamera = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a camera description", cam_path.display()))?;
    if cam.width == 0 || cam.height == 0 || cam.depth_scale_m.is_nan() || cam.depth_scale_m <= 0.0 {
        bail!(
            "{}: width, height and depth_scale_m must be > 0",
            cam_path.display()
        );
    }
    let mut frames = Vec::new();
    for index in 0.. {
        let (color_path, depth_path) = frame_paths(dir, index);
        if !color_path.exists() {
            break;
        }
        let pair = read_color_depth(&color_path, &depth_path)?;
        if (pair.width, pair.height) != (cam.width, cam.height) {
            bail!(
                "{}: frame {index} is {}×{}, camera.json says {}×{}",
                dir.display(),
                pair.width,
                pair.height,
                cam.width,
                cam.height
            );
        }
        frames.push(RecordedFrame {
            color: pair.color,
            depth_m: pair
                .depth
                .into_iter()
                .map(|v| (v as f64 * cam.depth_scale_m) as f32)
                .collect(),
        });
    }
    if frames.is_empty() {
        bail!(
            "{}: no frame_0000_color.png: not a recording (make one with `qpick record-frames`)",
            dir.display()
        );
    }
    Ok((cam, frames))
}

/// Triggers `count` frames from a running camera and records them.
pub fn record_frames(config: &Config, count: usize, out: &Path) -> Result<()> {
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    let bus = Bus::open(&config.deployment.prefix, "frame-recorder")?;
    let triggers = bus.outbox::<CameraTrigger>(&services::CAMERA_TRIGGER)?;
    let frames = bus.slice_inbox::<FrameHeader>(&services::CAMERA_FRAME)?;
    std::thread::sleep(Duration::from_millis(200));
    for index in 0..count {
        let trigger_id = monotonic_ns();
        triggers.send(CameraTrigger {
            trigger_id,
            stamp_ns: trigger_id,
        })?;
        let deadline = Instant::now() + Duration::from_secs(10);
        let sample = loop {
            if let Some(s) = frames.receive_timeout(Duration::from_millis(200))? {
                if s.user_header().trigger_id == trigger_id {
                    break s;
                }
            }
            if Instant::now() > deadline {
                bail!(
                    "no frame answered trigger {index} within 10 s on prefix {:?}",
                    config.deployment.prefix
                );
            }
        };
        let h = *sample.user_header();
        let layout = h.validate(sample.payload().len())?;
        let bytes = sample.payload();
        let depth: Vec<f32> = bytes[layout.depth_offset..]
            .chunks_exact(4)
            .map(|c| f32::from_ne_bytes([c[0], c[1], c[2], c[3]]))
            .collect();
        let cam = RecordedCamera {
            width: h.width,
            height: h.height,
            fx: h.fx,
            fy: h.fy,
            cx: h.cx,
            cy: h.cy,
            camera_to_world: h.camera_to_world,
            depth_scale_m: 0.0001,
        };
        if index == 0 {
            std::fs::write(out.join("camera.json"), serde_json::to_string_pretty(&cam)?)?;
        }
        write_frame(out, index, &cam, &bytes[..layout.color_len()], &depth)?;
    }
    Ok(())
}

/// How the emulated driver misbehaves like real hardware.
#[derive(Debug, Clone)]
pub struct ReplayOptions {
    pub frames_dir: PathBuf,
    /// Set-points take effect this many servo ticks after they arrive.
    pub latency_ticks: usize,
    /// Uniform jitter (± ms) of each tick's publication.
    pub jitter_ms: f64,
    /// Probability that a trigger is dropped (no frame), as a real camera sometimes does.
    pub frame_drop_rate: f64,
    pub seed: u64,
}

/// Runs the replay driver on `config.deployment.prefix` until SIGINT/SIGTERM.
pub fn run(config: &Config, opts: &ReplayOptions) -> Result<()> {
    let (cam, recorded) = load_recording(&opts.frames_dir)?;
    let layout = FrameLayout::new(cam.width as usize, cam.height as usize);
    let bus = Bus::open(&config.deployment.prefix, "replay-driver")?;
    let states = bus.outbox::<RobotState>(&services::ROBOT_STATE)?;
    let commands = bus.inbox::<ServoCommand>(&services::SERVO_COMMAND)?;
    let requests = bus.inbox::<RobotRequest>(&services::ROBOT_REQUEST)?;
    let responses = bus.outbox::<RobotResponse>(&services::ROBOT_RESPONSE)?;
    let triggers = bus.inbox::<CameraTrigger>(&services::CAMERA_TRIGGER)?;
    let frames = bus.slice_outbox::<FrameHeader>(&services::CAMERA_FRAME, layout.total_len)?;
    let heartbeat = bus.start_heartbeat(
        ProcessKind::SimServer,
        Duration::from_millis(config.supervisor.heartbeat_period_ms),
    )?;
    heartbeat.set_ready();

    let period = Duration::from_secs_f64(config.clock.servo_period_s());
    let dt = period.as_secs_f64();
    let robot = &config.robot;
    let mut rng = StdRng::seed_from_u64(opts.seed);
    let mut q = robot.home_joint_positions_rad;
    let mut qd = [0.0; 6];
    let mut width = robot.gripper_max_width_m;
    let mut width_target = width;
    let mut pending: std::collections::VecDeque<ServoCommand> = Default::default();
    let mut last_cmd: Option<ServoCommand> = None;
    let mut tick = 0u64;
    let mut late = 0u32;
    let mut stop_reason = ProtectiveStopReason::None;
    let mut frame_id = 0u64;
    let start = Instant::now();
    let mut next_tick = start + period;

    let waitset = bus.waitset()?;
    let _t = waitset.attach_notification(triggers.listener())?;
    let _r = waitset.attach_notification(requests.listener())?;
    let _c = waitset.attach_notification(commands.listener())?;
    let mut failure: Option<anyhow::Error> = None;
    loop {
        let wait = next_tick.saturating_duration_since(Instant::now());
        let run =
            waitset.wait_and_process_once_with_timeout(|_| CallbackProgression::Continue, wait)?;
        use iceoryx2::waitset::WaitSetRunResult;
        if matches!(
            run,
            WaitSetRunResult::TerminationRequest | WaitSetRunResult::Interrupt
        ) {
            break;
        }
        let mut handle = || -> Result<()> {
            commands.drain_events();
            while let Some(c) = commands.receive()? {
                pending.push_back(c);
            }
            requests.drain_events();
            while let Some(r) = requests.receive()? {
                let ok = r.kind == RobotRequestKind::ClearProtectiveStop as u32;
                if ok {
                    stop_reason = ProtectiveStopReason::None;
                    // Resume from where the arm stands: stale set-points are discarded.
                    pending.clear();
                    last_cmd = None;
                    qd = [0.0; 6];
                }
                responses.send(RobotResponse {
                    request_id: r.request_id,
                    ok: ok as u8,
                    error: FixedText::new(if ok { "" } else { "unknown request kind" }),
                    ..Default::default()
                })?;
            }
            triggers.drain_events();
            while let Some(t) = triggers.receive()? {
                if rng.random::<f64>() < opts.frame_drop_rate {
                    tracing::info!(
                        trigger_id = t.trigger_id,
                        "dropping a frame, as a real camera may"
                    );
                    continue;
                }
                frame_id += 1;
                let f = &recorded[(frame_id as usize - 1) % recorded.len()];
                let capture_ns = monotonic_ns();
                let header = FrameHeader {
                    frame_id,
                    trigger_id: t.trigger_id,
                    fx: cam.fx,
                    fy: cam.fy,
                    cx: cam.cx,
                    cy: cam.cy,
                    camera_to_world: cam.camera_to_world,
                    width: cam.width,
                    height: cam.height,
                    color_encoding: COLOR_ENCODING_RGB8,
                    depth_encoding: DEPTH_ENCODING_F32_M,
                    stamps: ipc_types::StageStamps {
                        capture_ns,
                        frame_published_ns: monotonic_ns(),
                        ..Default::default()
                    },
                    ..Default::default()
                };
                frames.send_parts(header, &[&f.color, f32_as_bytes(&f.depth_m)])?;
            }
            if Instant::now() < next_tick {
                return Ok(());
            }
            // One servo tick.
            let jitter = Duration::from_secs_f64(
                (rng.random::<f64>() * opts.jitter_ms.max(0.0) / 1e3).max(0.0),
            );
            next_tick += period;
            std::thread::sleep(jitter);
            tick += 1;
            let cmd = if pending.len() > opts.latency_ticks {
                pending.pop_front()
            } else {
                None
            };
            match cmd {
                Some(c) => last_cmd = Some(c),
                None => late += 1,
            }
            if stop_reason == ProtectiveStopReason::None {
                if let Some(c) = last_cmd {
                    let target = c.joint_positions_rad;
                    let mut next_qd = [0.0; 6];
                    for j in 0..6 {
                        next_qd[j] = (target[j] - q[j]) / dt;
                        if !target[j].is_finite() {
                            stop_reason = ProtectiveStopReason::InvalidCommand;
                        } else if target[j] < robot.joint_position_min_rad[j]
                            || target[j] > robot.joint_position_max_rad[j]
                        {
                            stop_reason = ProtectiveStopReason::JointPositionLimit;
                        } else if next_qd[j].abs() > robot.joint_velocity_limit_rad_s * 1.05 {
                            stop_reason = ProtectiveStopReason::JointVelocityLimit;
                        } else if ((next_qd[j] - qd[j]) / dt).abs()
                            > robot.joint_acceleration_limit_rad_s2 * 4.0
                        {
                            // Generous: a real controller filters set-points; only gross jumps stop it.
                            stop_reason = ProtectiveStopReason::JointAccelerationLimit;
                        }
                    }
                    if stop_reason == ProtectiveStopReason::None {
                        q = target;
                        qd = next_qd;
                        width_target = c
                            .gripper_target_width_m
                            .clamp(0.0, robot.gripper_max_width_m);
                    } else {
                        qd = [0.0; 6];
                        tracing::warn!(?stop_reason, tick, "protective stop");
                    }
                }
            }
            let step = 0.1 * dt; // 100 mm/s finger speed
            let moving = (width_target - width).abs() > 1e-6;
            width += (width_target - width).clamp(-step, step);
            states.send(RobotState {
                tick,
                stamp_ns: monotonic_ns(),
                sim_time_ns: 0,
                applied_command_tick: last_cmd.map_or(0, |c| c.tick),
                applied_command_stamp_ns: last_cmd.map_or(0, |c| c.stamp_ns),
                joint_positions_rad: q,
                joint_velocities_rad_s: qd,
                gripper_width_m: width,
                gripper_object_detected: 0,
                gripper_moving: moving as u8,
                protective_stop: (stop_reason != ProtectiveStopReason::None) as u8,
                protective_stop_reason: stop_reason as u32,
                late_commands: late,
                servo_period_ns: period.as_nanos() as u64,
                ..Default::default()
            })?;
            heartbeat.count_handled();
            if next_tick + period < Instant::now() {
                // Fell far behind (e.g. suspended): resynchronise instead of bursting.
                next_tick = Instant::now() + period;
            }
            Ok(())
        };
        if let Err(e) = handle() {
            failure = Some(e);
            break;
        }
    }
    match failure {
        Some(e) => Err(e),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn recording_round_trips_and_bad_dirs_are_named() {
        let dir = std::env::temp_dir().join(format!("qpick-rec-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let err = load_recording(&dir).unwrap_err().to_string();
        assert!(err.contains("camera.json"), "{err}");
        let cam = RecordedCamera {
            width: 4,
            height: 2,
            fx: 1.0,
            fy: 1.0,
            cx: 2.0,
            cy: 1.0,
            camera_to_world: ipc_types::look_at([0.0, 0.0, 1.0], [0.0, 0.0, 0.0], [1.0, 0.0, 0.0]),
            depth_scale_m: 0.0001,
        };
        std::fs::write(
            dir.join("camera.json"),
            serde_json::to_string(&cam).unwrap(),
        )
        .unwrap();
        let err = load_recording(&dir).unwrap_err().to_string();
        assert!(err.contains("no frame_0000"), "{err}");
        let color: Vec<u8> = (0..24).collect();
        let depth = vec![0.7f32, 0.0, f32::NAN, 1.2345, 0.5, 0.5, 0.5, 0.5];
        write_frame(&dir, 0, &cam, &color, &depth).unwrap();
        let (c, frames) = load_recording(&dir).unwrap();
        assert_eq!(c, cam);
        assert_eq!(frames[0].color, color);
        assert!((frames[0].depth_m[0] - 0.7).abs() < 1e-4);
        assert_eq!(frames[0].depth_m[1], 0.0);
        assert_eq!(
            frames[0].depth_m[2], 0.0,
            "NaN depth is recorded as no return"
        );
        assert!((frames[0].depth_m[3] - 1.2345).abs() < 1e-4);
    }
}
