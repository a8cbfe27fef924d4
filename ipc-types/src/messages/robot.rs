//! The robot edge: state at the servo rate, servo set-points and dashboard requests.

use iceoryx2::prelude::ZeroCopySend;

use super::{FixedText, StageStamps};
use crate::conventions::NUM_JOINTS;
/// Why the robot entered protective stop ([`RobotState::protective_stop_reason`]).
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ProtectiveStopReason {
    None = 0,
    JointPositionLimit = 1,
    JointVelocityLimit = 2,
    JointAccelerationLimit = 3,
    Collision = 4,
    InvalidCommand = 5,
    JointJerkLimit = 6,
}

impl ProtectiveStopReason {
    pub fn from_code(code: u32) -> Option<Self> {
        use ProtectiveStopReason::*;
        [
            None,
            JointPositionLimit,
            JointVelocityLimit,
            JointAccelerationLimit,
            Collision,
            InvalidCommand,
            JointJerkLimit,
        ]
        .into_iter()
        .find(|r| *r as u32 == code)
    }
}

/// Robot state at the servo rate (robot → controller).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct RobotState {
    /// Servo tick this state closes (increments by one per tick).
    pub tick: u64,
    /// When the state was published (monotonic ns).
    pub stamp_ns: u64,
    /// When the robot's clock started this tick and latched its set-point (monotonic ns):
    /// the tick's own time, before the tick's work (on the simulator, physics) delays the
    /// publication. 0 where the robot does not report it.
    pub tick_started_ns: u64,
    /// Simulated time (ns since start); 0 on real hardware.
    pub sim_time_ns: u64,
    /// Tick of the last servo command applied (0: none yet).
    pub applied_command_tick: u64,
    /// Stamp of that command as sent, for command-to-state latency.
    pub applied_command_stamp_ns: u64,
    pub joint_positions_rad: [f64; NUM_JOINTS],
    pub joint_velocities_rad_s: [f64; NUM_JOINTS],
    /// Distance between the finger pads (m), 0..=0.085.
    pub gripper_width_m: f64,
    /// 1 when the fingers stopped before reaching their target while closing (an object is held).
    pub gripper_object_detected: u8,
    /// 1 while the fingers are still moving toward their target.
    pub gripper_moving: u8,
    /// 1 while in protective stop: commands are ignored until cleared.
    pub protective_stop: u8,
    pub _pad: [u8; 5],
    /// A [`ProtectiveStopReason`] code.
    pub protective_stop_reason: u32,
    /// Servo ticks in which no fresh command arrived in time (realtime clock only).
    pub late_commands: u32,
    /// Servo period (ns) the robot runs at.
    pub servo_period_ns: u64,
    /// The external force on the tool (N, in the base frame's axes), as a UR reports it
    /// (RTDE `actual_TCP_force`, the force part): what guarded moves stop on. Zero where the
    /// robot does not report it.
    pub tcp_force_n: [f64; 3],
}

impl RobotState {
    /// The magnitude of [`RobotState::tcp_force_n`] (N).
    pub fn tcp_force_magnitude_n(&self) -> f64 {
        let [x, y, z] = self.tcp_force_n;
        (x * x + y * y + z * z).sqrt()
    }
}

/// One servo set-point (controller → robot).
#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct ServoCommand {
    /// The robot tick this set-point is for (the state's `tick` + 1).
    pub tick: u64,
    pub stamp_ns: u64,
    pub joint_positions_rad: [f64; NUM_JOINTS],
    /// Target finger-pad distance (m), 0..=0.085.
    pub gripper_target_width_m: f64,
    /// Maximum squeeze force of each finger (N).
    pub gripper_force_n: f64,
    /// Frame the current motion derives from (0: none), with its stage stamps.
    pub source_frame_id: u64,
    pub stamps: StageStamps,
}

/// Robot-side requests that a real UR also offers (robot dashboard), not sim-only.
#[repr(u32)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum RobotRequestKind {
    ClearProtectiveStop = 1,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct RobotRequest {
    pub request_id: u64,
    /// A [`RobotRequestKind`] code.
    pub kind: u32,
    pub _pad: u32,
}

#[repr(C)]
#[derive(Debug, Clone, Copy, Default, ZeroCopySend)]
pub struct RobotResponse {
    pub request_id: u64,
    pub ok: u8,
    pub _pad: [u8; 7],
    pub error: FixedText,
}

impl crate::transport::Request for RobotRequest {
    fn set_request_id(&mut self, id: u64) {
        self.request_id = id;
    }
}

impl crate::transport::Answer for RobotResponse {
    fn request_id(&self) -> u64 {
        self.request_id
    }
}
