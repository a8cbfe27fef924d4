//! The servo loop: read the robot state of tick t, answer with the set-point of tick t + 1.
//!
//! The same code runs in lockstep (the simulator steps once per command) and in real time
//! (the robot steps on its own clock; a late command is counted by the robot). The set-point
//! for tick T is the motion's sample for T, indexed by the robot's tick rather than by how
//! many states arrived, so a skipped tick in real time does not slow the motion down.

use std::time::Duration;

use ipc_types::messages::{ProtectiveStopReason, RobotState, ServoCommand, StageStamps};
use ipc_types::time::monotonic_ns;

use crate::kinematics::Joints;
use crate::trajectory::{JointSample, Segment};

/// Why the servo loop stopped talking to the robot.
#[derive(Debug, thiserror::Error)]
pub enum ServoError {
    #[error("no robot state for {0:?}: is the robot (sim-server) running?")]
    RobotSilent(Duration),
    #[error("termination requested")]
    Terminated,
    #[error("robot link: {0}")]
    Link(String),
}

/// The robot side of the servo loop: the robot-state and servo-command services.
pub trait RobotLink {
    /// Blocks until a state with `tick > after` arrives (any state when `after` is `None`),
    /// or `timeout` passes (`Ok(None)`). A state with `tick < after` (the robot restarted)
    /// is returned too, so that the servo loop can resynchronise.
    fn next_state(
        &mut self,
        after: Option<u64>,
        timeout: Duration,
    ) -> Result<Option<RobotState>, ServoError>;
    /// The newest state waiting now, if any (never blocks).
    fn poll_latest(&mut self) -> Result<Option<RobotState>, ServoError>;
    fn send(&mut self, command: &ServoCommand) -> Result<(), ServoError>;
}

/// Gripper part of every set-point.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GripperCommand {
    pub target_width_m: f64,
    pub force_n: f64,
}

/// Where the frame → motion latency chain of the current motion stands.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct MotionTag {
    pub source_frame_id: u64,
    pub stamps: StageStamps,
}

/// Servo statistics since start.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct ServoStats {
    pub commands: u64,
    /// Cycles whose state → command time exceeded the servo period, or whose state skipped ticks.
    pub overruns: u64,
    pub max_cycle_ns: u64,
    /// The robot's own count of ticks without a fresh command.
    pub late_commands: u32,
    pub protective_stops: u64,
    /// Times the robot was found restarted or moved behind the controller's back (tick went
    /// back, or the joints jumped between two states): the motion was dropped and the next
    /// one planned from the measured state.
    pub resyncs: u64,
}

/// Overruns logged with their place in the motion (the rest are only counted).
const OVERRUNS_LOGGED: u64 = 20;

/// Joint change (rad) between two consecutive states that no motion within the limits can
/// make: the robot was restarted or reset.
pub const JOINT_JUMP_RAD: f64 = 0.1;

/// How a motion ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum MotionEnd {
    /// Every set-point was applied.
    Completed,
    /// `until` returned true (e.g. the fingers stopped).
    Condition,
    /// The robot entered protective stop: the primitive must end.
    ProtectiveStop(u32),
    /// The robot restarted (or was reset) under the motion: the primitive must end and the
    /// next motion starts from the measured state.
    RobotRestarted,
}

impl MotionEnd {
    /// The primitive must end (protective stop or robot restart).
    pub fn stopped(&self) -> bool {
        matches!(
            self,
            MotionEnd::ProtectiveStop(_) | MotionEnd::RobotRestarted
        )
    }
}

/// The servo loop over a [`RobotLink`].
pub struct Servo<L: RobotLink> {
    link: L,
    state: Option<RobotState>,
    stats: ServoStats,
    gripper: GripperCommand,
    /// Set by the episode when a proposal arrived; consumed by the next motion's first set-point.
    pending_tag: Option<MotionTag>,
    current_tag: MotionTag,
    /// The last set-point sent (the trajectory continues from here).
    commanded: Option<JointSample>,
    /// The joint positions of the last set-points sent, oldest first, and how many of them
    /// belong to the current unbroken stream (a stop or resync breaks it).
    recent_sent: [Joints; 3],
    recent_len: usize,
    period_ns: u64,
    state_timeout: Duration,
}

impl<L: RobotLink> Servo<L> {
    pub fn new(link: L, period_s: f64, gripper: GripperCommand) -> Self {
        Self {
            link,
            state: None,
            stats: ServoStats::default(),
            gripper,
            pending_tag: None,
            current_tag: MotionTag::default(),
            commanded: None,
            recent_sent: [[0.0; 6]; 3],
            recent_len: 0,
            period_ns: (period_s * 1e9) as u64,
            state_timeout: Duration::from_secs(3),
        }
    }

    /// The robot link (the simulator's, a real arm's, or a test's).
    pub fn link(&self) -> &L {
        &self.link
    }

    pub fn link_mut(&mut self) -> &mut L {
        &mut self.link
    }

    /// The newest robot state received.
    pub fn last_state(&self) -> Option<&RobotState> {
        self.state.as_ref()
    }

    pub fn stats(&self) -> ServoStats {
        self.stats
    }

    /// Tags the next motion's set-points with the frame its decision came from (`None`: the
    /// next motion is not a decision's, e.g. a refused action's).
    pub fn tag_next_motion(&mut self, tag: Option<MotionTag>) {
        self.pending_tag = tag;
    }

    /// Forgets the last commanded set-point: the next motion starts from the measured state
    /// (after the robot restarted or a run was interrupted).
    pub fn forget_commanded(&mut self) {
        self.forget_sent();
    }

    fn forget_sent(&mut self) {
        self.commanded = None;
        self.recent_len = 0;
    }

    /// The last three set-points sent, oldest first, when the robot applied them as one
    /// unbroken stream: what a motion that must carry on from the current one (a guarded
    /// stop) continues from, as the robot differences it.
    pub fn last_three_sent(&self) -> Option<[Joints; 3]> {
        (self.recent_len >= 3 && self.commanded.is_some()).then_some(self.recent_sent)
    }

    /// The robot confirmed that its protective stop is cleared (the dashboard's answer). The
    /// newest state is from before the clear and still says stopped: taken as it is, the
    /// next motion would end at once and the arm could not leave (the state after the first
    /// set-point tells the truth again). The motion starts from the measured position.
    pub fn protective_stop_cleared(&mut self) {
        self.forget_sent();
        if let Some(s) = self.state.as_mut() {
            s.protective_stop = 0;
            s.protective_stop_reason = ProtectiveStopReason::None as u32;
        }
    }

    /// How long a wait for a robot state may last before the robot counts as silent.
    pub fn set_state_timeout(&mut self, timeout: Duration) {
        self.state_timeout = timeout;
    }

    /// The gripper width the next set-points command (m).
    pub fn set_gripper_target(&mut self, width_m: f64) {
        self.gripper.target_width_m = width_m;
    }

    /// Waits (up to `state_timeout`) for a fresh robot state after the link went silent, and
    /// continues from it: the next motion is planned from the measured position.
    pub fn resync(&mut self) -> Result<RobotState, ServoError> {
        let s = self
            .link
            .next_state(None, self.state_timeout)?
            .ok_or(ServoError::RobotSilent(self.state_timeout))?;
        self.forget_sent();
        self.stats.resyncs += 1;
        self.state = Some(s);
        self.sync()
    }

    /// The newest robot state (waits for the first one).
    pub fn sync(&mut self) -> Result<RobotState, ServoError> {
        if let Some(s) = self.link.poll_latest()? {
            self.observe(&s);
        }
        if self.state.is_none() {
            let s = self
                .link
                .next_state(None, self.state_timeout)?
                .ok_or(ServoError::RobotSilent(self.state_timeout))?;
            self.observe(&s);
        }
        self.state
            .ok_or(ServoError::RobotSilent(self.state_timeout))
    }

    /// Takes a new state; returns false when it shows the robot restarted or reset (the
    /// tick went back, or the joints jumped), after forgetting the commanded set-point.
    fn observe(&mut self, s: &RobotState) -> bool {
        let mut fresh = true;
        if let Some(prev) = self.state {
            if s.tick > prev.tick + 1 && self.commanded.is_some() && prev.tick > 0 {
                self.stats.overruns += 1;
            }
            let jump = s
                .joint_positions_rad
                .iter()
                .zip(&prev.joint_positions_rad)
                .any(|(a, b)| (a - b).abs() > JOINT_JUMP_RAD);
            if s.tick < prev.tick || jump {
                tracing::warn!(
                    tick = s.tick,
                    previous_tick = prev.tick,
                    jump,
                    "robot restarted or reset: resynchronising from its state"
                );
                self.stats.resyncs += 1;
                self.forget_sent();
                fresh = false;
            }
        }
        self.stats.late_commands = s.late_commands;
        self.state = Some(*s);
        fresh
    }

    /// The start of the next motion: the last set-point (with its velocity) when the robot
    /// is where it was commanded and applied a set-point in its latest tick (continuity),
    /// else the measured position at rest: in real time a robot left without set-points
    /// holds still, whatever velocity the last one had.
    pub fn start_sample(&mut self) -> Result<JointSample, ServoError> {
        let state = self.sync()?;
        let measured = state.joint_positions_rad;
        let streaming = state.applied_command_tick == state.tick;
        match self.commanded {
            Some(c)
                if streaming && c.q.iter().zip(&measured).all(|(a, b)| (a - b).abs() < 1e-3) =>
            {
                Ok(c)
            }
            _ => Ok(JointSample::at_rest(measured)),
        }
    }

    /// Plays `segment` (one sample per tick) with the current gripper command; stops early
    /// when `until(state)` is true or on protective stop. `watch` sees every new state.
    pub fn execute(
        &mut self,
        segment: &Segment,
        mut until: impl FnMut(&RobotState) -> bool,
        mut watch: impl FnMut(&RobotState),
    ) -> Result<MotionEnd, ServoError> {
        let resyncs = self.stats.resyncs;
        let mut state = self.sync()?;
        if self.stats.resyncs != resyncs {
            // Restarted since this motion was planned: it starts from a stale state.
            return Ok(MotionEnd::RobotRestarted);
        }
        if state.protective_stop != 0 {
            return Ok(MotionEnd::ProtectiveStop(state.protective_stop_reason));
        }
        if segment.samples.is_empty() {
            return Ok(MotionEnd::Completed);
        }
        if let Some(tag) = self.pending_tag.take() {
            self.current_tag = tag;
        }
        let start_tick = state.tick;
        let last = segment.samples.len() as u64;

        let mut received_ns = monotonic_ns();
        loop {
            let target_tick = state.tick + 1;
            let index = target_tick.saturating_sub(start_tick).clamp(1, last) as usize - 1;
            let sample = segment.samples[index];
            let now = monotonic_ns();
            let mut stamps = self.current_tag.stamps;
            if stamps.proposal_received_ns != 0 && stamps.first_setpoint_ns == 0 {
                stamps.first_setpoint_ns = now;
                self.current_tag.stamps.first_setpoint_ns = now;
            }
            let cmd = ServoCommand {
                tick: target_tick,
                stamp_ns: now,
                joint_positions_rad: sample.q,
                gripper_target_width_m: self.gripper.target_width_m,
                gripper_force_n: self.gripper.force_n,
                source_frame_id: self.current_tag.source_frame_id,
                stamps,
            };
            self.link.send(&cmd)?;
            self.commanded = Some(sample);
            self.recent_sent = [self.recent_sent[1], self.recent_sent[2], sample.q];
            self.recent_len = (self.recent_len + 1).min(3);
            self.stats.commands += 1;
            let cycle = now.saturating_sub(received_ns);
            self.stats.max_cycle_ns = self.stats.max_cycle_ns.max(cycle);
            if cycle > self.period_ns {
                self.stats.overruns += 1;
                if self.stats.overruns <= OVERRUNS_LOGGED {
                    tracing::warn!(
                        cycle_us = cycle / 1000,
                        sample = index,
                        samples = last,
                        "servo cycle overran its period"
                    );
                }
            }
            let next = self
                .link
                .next_state(Some(state.tick), self.state_timeout)?
                .ok_or(ServoError::RobotSilent(self.state_timeout))?;
            received_ns = monotonic_ns();
            if next.applied_command_tick != target_tick && next.protective_stop == 0 {
                tracing::warn!(
                    target_tick,
                    state_tick = next.tick,
                    applied = next.applied_command_tick,
                    sample = index,
                    samples = last,
                    sent_after_state_us = cycle / 1000,
                    "set-point missed its tick"
                );
            }
            let fresh = self.observe(&next);
            state = next;
            if !fresh {
                return Ok(MotionEnd::RobotRestarted);
            }
            watch(&state);
            if state.protective_stop != 0 {
                tracing::warn!(
                    sample = index,
                    samples = last,
                    first_velocity = ?segment.samples[0].v,
                    "protective stop during the motion"
                );
                self.stats.protective_stops += 1;
                self.forget_sent();
                return Ok(MotionEnd::ProtectiveStop(state.protective_stop_reason));
            }
            if until(&state) {
                return Ok(MotionEnd::Condition);
            }
            if state.tick >= start_tick + last {
                return Ok(MotionEnd::Completed);
            }
        }
    }

    /// Holds the current set-point while `until` is false, for at most `ticks` ticks.
    pub fn hold(
        &mut self,
        ticks: usize,
        until: impl FnMut(&RobotState) -> bool,
        watch: impl FnMut(&RobotState),
    ) -> Result<MotionEnd, ServoError> {
        let at = self.start_sample()?;
        let dt = self.period_ns as f64 * 1e-9;
        self.execute(&Segment::hold(at.q, ticks, dt), until, watch)
    }

    /// Forgets the motion tag (after the motion derived from a proposal ended).
    pub fn clear_tag(&mut self) {
        self.current_tag = MotionTag::default();
    }

    pub fn measured(&self) -> Option<Joints> {
        self.state.map(|s| s.joint_positions_rad)
    }
}

/// An in-process robot for tests: follows set-points exactly, enforces the robot's velocity
/// and acceleration limits with a protective stop, and models a force-limited gripper that
/// stops on an object of a given width.
pub mod fake {
    use super::*;
    use std::collections::VecDeque;

    #[derive(Debug, Clone)]
    pub struct FakeRobot {
        pub state: RobotState,
        pub dt_s: f64,
        pub max_velocity: f64,
        pub max_acceleration: f64,
        /// Width of the object between the fingers while closing (None: nothing).
        pub object_width_m: Option<f64>,
        /// Lose the object at this tick (a slip).
        pub slip_at_tick: Option<u64>,
        pub finger_speed_m_s: f64,
        /// A surface the tool presses on: the TCP force rises like a spring under it.
        pub contact: Option<FakeContact>,
        pub commands: Vec<ServoCommand>,
        restart_at: Option<(u64, Joints)>,
        prev_v: Joints,
        outbox: VecDeque<RobotState>,
    }

    /// A horizontal surface under the fake robot's tool (no block moves: a spring).
    #[derive(Debug, Clone)]
    pub struct FakeContact {
        pub kin: crate::kinematics::Kinematics,
        /// Height where the tool point first touches it (m).
        pub surface_z_m: f64,
        pub stiffness_n_per_m: f64,
    }

    impl FakeRobot {
        /// A fake robot at the config's home pose, with its servo period and joint limits.
        pub fn for_config(config: &ipc_types::config::Config) -> Self {
            Self::new(
                config.robot.home_joint_positions_rad,
                config.clock.servo_period_s(),
                config.robot.joint_velocity_limit_rad_s,
                config.robot.joint_acceleration_limit_rad_s2,
            )
        }

        pub fn new(q: Joints, dt_s: f64, max_velocity: f64, max_acceleration: f64) -> Self {
            let state = RobotState {
                tick: 1,
                joint_positions_rad: q,
                gripper_width_m: 0.085,
                servo_period_ns: (dt_s * 1e9) as u64,
                ..Default::default()
            };
            Self {
                state,
                dt_s,
                max_velocity,
                max_acceleration,
                object_width_m: None,
                slip_at_tick: None,
                finger_speed_m_s: 0.15,
                contact: None,
                commands: Vec::new(),
                restart_at: None,
                prev_v: [0.0; 6],
                outbox: VecDeque::from([state]),
            }
        }

        fn step(&mut self, cmd: &ServoCommand) {
            let s = &mut self.state;
            s.tick += 1;
            s.sim_time_ns += (self.dt_s * 1e9).round() as u64;
            s.applied_command_tick = cmd.tick;
            s.applied_command_stamp_ns = cmd.stamp_ns;
            if s.protective_stop == 0 {
                let mut v = [0.0; 6];
                for i in 0..6 {
                    v[i] = (cmd.joint_positions_rad[i] - s.joint_positions_rad[i]) / self.dt_s;
                    let a = (v[i] - self.prev_v[i]) / self.dt_s;
                    if v[i].abs() > self.max_velocity {
                        s.protective_stop = 1;
                        s.protective_stop_reason = ProtectiveStopReason::JointVelocityLimit as u32;
                    } else if a.abs() > self.max_acceleration {
                        s.protective_stop = 1;
                        s.protective_stop_reason =
                            ProtectiveStopReason::JointAccelerationLimit as u32;
                    }
                }
                if s.protective_stop == 0 {
                    s.joint_positions_rad = cmd.joint_positions_rad;
                    s.joint_velocities_rad_s = v;
                    self.prev_v = v;
                }
            }
            if let Some(c) = &self.contact {
                let tool_z_m = c.kin.fk(&s.joint_positions_rad).translation.vector.z;
                let depth_m = (c.surface_z_m - tool_z_m).max(0.0);
                s.tcp_force_n = [0.0, 0.0, c.stiffness_n_per_m * depth_m];
            }
            if self.slip_at_tick.is_some_and(|t| s.tick >= t) {
                self.object_width_m = None;
            }
            let target = cmd.gripper_target_width_m;
            let stop_at = match self.object_width_m {
                Some(w) if target < w => w,
                _ => target,
            };
            let step = self.finger_speed_m_s * self.dt_s;
            let w = s.gripper_width_m;
            let next = if (stop_at - w).abs() <= step {
                stop_at
            } else {
                w + step * (stop_at - w).signum()
            };
            s.gripper_width_m = next;
            s.gripper_moving = u8::from((next - stop_at).abs() > 1e-12);
            s.gripper_object_detected = u8::from(
                self.object_width_m
                    .is_some_and(|o| target < o && (next - o).abs() < 1e-9),
            );
        }
    }

    impl FakeRobot {
        /// The robot restarts (a new sim-server): tick from 0, arm at `q`, at rest, gripper
        /// open, every queued state lost.
        /// Restarts at the next command that reaches `tick` (see [`FakeRobot::restart`]).
        pub fn restart_at(&mut self, tick: u64, q: Joints) {
            self.restart_at = Some((tick, q));
        }

        /// The arm put at `q` at rest at the same tick, as the simulator's scene reset does
        /// (a jump, not a restart); the state is queued.
        pub fn reset_arm(&mut self, q: Joints) {
            self.state.joint_positions_rad = q;
            self.state.joint_velocities_rad_s = [0.0; 6];
            self.prev_v = [0.0; 6];
            self.outbox.push_back(self.state);
        }

        pub fn restart(&mut self, q: Joints) {
            self.state = RobotState {
                tick: 0,
                joint_positions_rad: q,
                gripper_width_m: 0.085,
                servo_period_ns: self.state.servo_period_ns,
                ..Default::default()
            };
            self.prev_v = [0.0; 6];
            self.object_width_m = None;
            self.outbox.clear();
            self.outbox.push_back(self.state);
        }
    }

    impl RobotLink for FakeRobot {
        fn next_state(
            &mut self,
            after: Option<u64>,
            _timeout: Duration,
        ) -> Result<Option<RobotState>, ServoError> {
            while let Some(s) = self.outbox.pop_front() {
                if after.is_none_or(|t| s.tick != t) {
                    return Ok(Some(s));
                }
            }
            Ok(None)
        }

        fn poll_latest(&mut self) -> Result<Option<RobotState>, ServoError> {
            let latest = self.outbox.back().copied();
            self.outbox.clear();
            Ok(latest)
        }

        fn send(&mut self, command: &ServoCommand) -> Result<(), ServoError> {
            if command.tick != self.state.tick + 1 {
                return Err(ServoError::Link(format!(
                    "command for tick {} answers state {}",
                    command.tick, self.state.tick
                )));
            }
            self.commands.push(*command);
            self.step(command);
            self.outbox.push_back(self.state);
            if let Some((tick, q)) = self.restart_at {
                if self.state.tick >= tick {
                    self.restart_at = None;
                    self.restart(q);
                }
            }
            Ok(())
        }
    }

    /// A [`FakeRobot`] that a test's fake environment can look at while the arm drives it.
    #[derive(Debug, Clone)]
    pub struct SharedRobot(pub std::rc::Rc<std::cell::RefCell<FakeRobot>>);

    impl RobotLink for SharedRobot {
        fn next_state(
            &mut self,
            after: Option<u64>,
            timeout: Duration,
        ) -> Result<Option<RobotState>, ServoError> {
            self.0.borrow_mut().next_state(after, timeout)
        }
        fn poll_latest(&mut self) -> Result<Option<RobotState>, ServoError> {
            self.0.borrow_mut().poll_latest()
        }
        fn send(&mut self, command: &ServoCommand) -> Result<(), ServoError> {
            self.0.borrow_mut().send(command)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::fake::FakeRobot;
    use super::*;
    use crate::kinematics::Kinematics;
    use crate::trajectory::{CartesianLimits, JointLimits, Planner};
    use ipc_types::config::RobotConfig;

    fn setup() -> (Servo<FakeRobot>, Planner, RobotConfig) {
        let cfg = RobotConfig::default();
        let dt = 1.0 / 125.0;
        let robot = FakeRobot::new(cfg.home_joint_positions_rad, dt, std::f64::consts::PI, 5.0);
        let servo = Servo::new(
            robot,
            dt,
            GripperCommand {
                target_width_m: 0.085,
                force_n: 20.0,
            },
        );
        let limits = JointLimits {
            velocity: std::f64::consts::PI,
            acceleration: 5.0,
            jerk: 50.0,
        };
        let planner = Planner::new(
            Kinematics::from_config(&cfg),
            dt,
            limits.scaled(0.8),
            CartesianLimits {
                speed_m_s: 0.5,
                acceleration_m_s2: 2.5,
                jerk_m_s3: 25.0,
                yaw_speed_rad_s: 2.0,
            },
        );
        (servo, planner, cfg)
    }

    #[test]
    fn answers_each_state_with_the_next_tick_and_tags_the_first_setpoint() {
        let (mut servo, mut planner, cfg) = setup();
        let start = servo.start_sample().unwrap();
        let mut target = cfg.home_joint_positions_rad;
        target[0] += 0.5;
        let seg = planner.joint_move(&start, &target).unwrap();
        servo.pending_tag = Some(MotionTag {
            source_frame_id: 42,
            stamps: StageStamps {
                capture_ns: 1,
                proposal_received_ns: 5,
                ..Default::default()
            },
        });
        let end = servo.execute(&seg, |_| false, |_| {}).unwrap();
        assert_eq!(end, MotionEnd::Completed);
        let cmds = &servo.link.commands;
        assert_eq!(cmds.len(), seg.samples.len());
        for (k, c) in cmds.iter().enumerate() {
            assert_eq!(c.tick, 2 + k as u64);
            assert_eq!(c.source_frame_id, 42);
            assert_eq!(c.stamps.proposal_received_ns, 5);
            assert_eq!(c.stamps.first_setpoint_ns, cmds[0].stamps.first_setpoint_ns);
        }
        assert!(cmds[0].stamps.first_setpoint_ns >= cmds[0].stamp_ns);
        assert_eq!(servo.state.unwrap().joint_positions_rad, target);
        assert_eq!(servo.stats.protective_stops, 0);
    }

    #[test]
    fn protective_stop_ends_the_motion() {
        let (mut servo, _planner, cfg) = setup();
        // A set-point jump the robot refuses.
        let mut q = cfg.home_joint_positions_rad;
        q[1] += 0.2;
        let seg = Segment::hold(q, 50, 1.0 / 125.0);
        let end = servo.execute(&seg, |_| false, |_| {}).unwrap();
        assert!(end.stopped(), "{end:?}");
        assert_eq!(servo.link.commands.len(), 1);
        assert_eq!(servo.stats.protective_stops, 1);
    }

    #[test]
    fn a_robot_restart_mid_motion_ends_it_and_the_next_starts_from_the_fresh_state() {
        let (mut servo, mut planner, cfg) = setup();
        let home = cfg.home_joint_positions_rad;
        let mut target = home;
        target[0] += 1.0;
        target[1] += 0.3;
        let start = servo.start_sample().unwrap();
        let seg = planner.joint_move(&start, &target).unwrap();
        assert!(seg.samples.len() > 60);
        // The robot comes back at tick 0, at a pose the motion never passed through.
        let mut elsewhere = home;
        elsewhere[0] -= 0.4;
        servo.link.restart_at(40, elsewhere);
        let end = servo.execute(&seg, |_| false, |_| {}).unwrap();
        assert_eq!(end, MotionEnd::RobotRestarted);
        assert_eq!(servo.stats.resyncs, 1);
        assert!(servo.commanded.is_none());
        let sent = servo.link.commands.len();
        // A motion planned before the restart is refused before it commands anything.
        let stale = planner
            .joint_move(&JointSample::at_rest(target), &home)
            .unwrap();
        servo.stats.resyncs = 0;
        servo.state.as_mut().unwrap().tick = 500; // as if the restart is seen only now
        servo.link.restart(elsewhere);
        assert_eq!(
            servo.execute(&stale, |_| false, |_| {}).unwrap(),
            MotionEnd::RobotRestarted
        );
        assert_eq!(servo.link.commands.len(), sent);
        // Replanned from the measured state: continuous, tick 1 answers state 0, no stop.
        let start = servo.start_sample().unwrap();
        assert_eq!(start.q, elsewhere);
        let seg = planner.joint_move(&start, &home).unwrap();
        assert_eq!(
            servo.execute(&seg, |_| false, |_| {}).unwrap(),
            MotionEnd::Completed
        );
        assert_eq!(servo.link.commands[sent].tick, 1);
        assert_eq!(servo.state.unwrap().protective_stop, 0);
        assert_eq!(servo.state.unwrap().joint_positions_rad, home);
    }

    #[test]
    fn hold_until_gripper_stops() {
        let (mut servo, _planner, _cfg) = setup();
        servo.link.object_width_m = Some(0.04);
        servo.gripper.target_width_m = 0.0;
        let mut seen_detect = false;
        let end = servo
            .hold(
                400,
                |s| s.gripper_moving == 0,
                |s| seen_detect |= s.gripper_object_detected != 0,
            )
            .unwrap();
        assert_eq!(end, MotionEnd::Condition);
        assert!(seen_detect);
        assert!((servo.state.unwrap().gripper_width_m - 0.04).abs() < 1e-9);
    }
}
