//! The robot controller box: servo ticks, independent limit checks and protective stop.

use ipc_types::time::monotonic_ns;
use ipc_types::{ProtectiveStopReason, RobotState, ServoCommand};

use crate::world::SimWorld;

/// Margins over the configured limits before a protective stop: finite differences of a
/// limit-respecting trajectory sampled at the servo rate may read slightly above it.
pub const VELOCITY_MARGIN: f64 = 1.02;
pub const ACCELERATION_MARGIN: f64 = 1.10;
/// The third difference of a jerk-limited trajectory sampled exactly is an average of its
/// jerk, so within the limit; the margin covers rounding and the set-point quantisation.
pub const JERK_MARGIN: f64 = 1.10;

/// How long a cleared collision stop leaves the arm in recovery (s): like a UR's recovery
/// mode, the contact that stopped it may go on while the arm moves out of it. Long enough
/// to open the gripper (0.85 s at the finger speed) and lift clear.
pub const RECOVERY_WINDOW_S: f64 = 2.0;
/// Recovery ends once the arm has been out of contact this long (s): the measured contact
/// force flickers under the limit now and then while parts are still pressed together.
pub const RECOVERY_CLEAR_S: f64 = 0.1;
/// In recovery the tool may not go down by more than this per tick (m): away from a press
/// on the table or an object, never further into it.
pub const RECOVERY_DESCENT_TOL_M: f64 = 1e-5;

/// A limit violation found in a command.
#[derive(Debug, Clone, PartialEq)]
pub struct Violation {
    pub reason: ProtectiveStopReason,
    pub detail: String,
}

/// The simulated UR5 with its gripper, ticking at the servo rate.
pub struct Robot {
    pub world: SimWorld,
    tick: u64,
    applied_command_tick: u64,
    applied_command_stamp_ns: u64,
    /// When the last tick started (monotonic ns).
    tick_started_ns: u64,
    stop: Option<Violation>,
    late_commands: u32,
    /// Commanded joint velocity of the last applied tick (for the acceleration check).
    last_velocity: [f64; 6],
    /// Commanded joint acceleration of the last applied tick (for the jerk check).
    last_acceleration: [f64; 6],
    /// Ticks of recovery left after a cleared collision stop (0: not recovering).
    recovery_ticks_left: u64,
    /// Consecutive ticks without contact in recovery.
    recovery_clear_ticks: u64,
}

impl Robot {
    pub fn new(world: SimWorld) -> Robot {
        Robot {
            world,
            tick: 0,
            applied_command_tick: 0,
            applied_command_stamp_ns: 0,
            tick_started_ns: 0,
            stop: None,
            late_commands: 0,
            last_velocity: [0.0; 6],
            last_acceleration: [0.0; 6],
            recovery_ticks_left: 0,
            recovery_clear_ticks: 0,
        }
    }

    pub fn tick(&self) -> u64 {
        self.tick
    }

    pub fn protective_stop(&self) -> Option<&Violation> {
        self.stop.as_ref()
    }

    /// Checks a command against the robot's own limits (position, velocity, acceleration,
    /// jerk), from finite differences over the applied set-points.
    pub fn check_command(&self, cmd: &ServoCommand) -> Result<(), Violation> {
        let r = &self.world.config().robot;
        let dt = self.world.config().clock.servo_period_s();
        let q0 = self.world.joint_positions();
        let names = ["base", "shoulder", "elbow", "wrist 1", "wrist 2", "wrist 3"];
        let values = cmd
            .joint_positions_rad
            .iter()
            .chain([&cmd.gripper_target_width_m, &cmd.gripper_force_n]);
        if values.into_iter().any(|v| !v.is_finite()) {
            return Err(Violation {
                reason: ProtectiveStopReason::InvalidCommand,
                detail: format!("non-finite value in servo command tick {}", cmd.tick),
            });
        }
        for (i, name) in names.iter().enumerate() {
            let q = cmd.joint_positions_rad[i];
            if q < r.joint_position_min_rad[i] || q > r.joint_position_max_rad[i] {
                return Err(Violation {
                    reason: ProtectiveStopReason::JointPositionLimit,
                    detail: format!(
                        "{name} joint set-point {q:.4} rad outside [{:.4}, {:.4}]",
                        r.joint_position_min_rad[i], r.joint_position_max_rad[i]
                    ),
                });
            }
        }
        // Velocity, acceleration and jerk by finite differences over the applied set-points;
        // every joint's velocity is checked before any acceleration, and so on.
        let v: [f64; 6] = std::array::from_fn(|i| (cmd.joint_positions_rad[i] - q0[i]) / dt);
        let a: [f64; 6] = std::array::from_fn(|i| (v[i] - self.last_velocity[i]) / dt);
        let j: [f64; 6] = std::array::from_fn(|i| (a[i] - self.last_acceleration[i]) / dt);
        let checks = [
            (
                ProtectiveStopReason::JointVelocityLimit,
                "velocity",
                "rad/s",
                v,
                r.joint_velocity_limit_rad_s,
                VELOCITY_MARGIN,
            ),
            (
                ProtectiveStopReason::JointAccelerationLimit,
                "acceleration",
                "rad/s²",
                a,
                r.joint_acceleration_limit_rad_s2,
                ACCELERATION_MARGIN,
            ),
            (
                ProtectiveStopReason::JointJerkLimit,
                "jerk",
                "rad/s³",
                j,
                r.joint_jerk_limit_rad_s3,
                JERK_MARGIN,
            ),
        ];
        for (reason, what, unit, values, limit, margin) in checks {
            for (name, x) in names.iter().zip(values) {
                if x.abs() > limit * margin {
                    return Err(Violation {
                        reason,
                        detail: format!(
                            "{name} joint {what} {x:.3} {unit} over the limit {limit:.3}"
                        ),
                    });
                }
            }
        }
        Ok(())
    }

    fn enter_stop(&mut self, v: Violation) {
        tracing::warn!(reason = ?v.reason, tick = self.tick, last_applied = self.applied_command_tick, "protective stop: {}", v.detail);
        self.stop = Some(v);
        self.forget_motion();
    }

    /// The arm is at rest: no velocity or acceleration to difference against.
    fn forget_motion(&mut self) {
        self.last_velocity = [0.0; 6];
        self.last_acceleration = [0.0; 6];
    }

    /// Steps one servo tick. `cmd` is applied unless in protective stop or it violates a limit
    /// (which starts a protective stop); `None` holds the last set-point (a late command when
    /// `late` is set).
    pub fn servo(&mut self, cmd: Option<&ServoCommand>, late: bool) -> RobotState {
        self.tick_started_ns = monotonic_ns();
        let mut target = self.world.joint_positions();
        let mut moved = false;
        match cmd {
            Some(c) if self.stop.is_none() => match self.check_command(c) {
                Ok(()) => {
                    target = c.joint_positions_rad;
                    self.world
                        .set_gripper(c.gripper_target_width_m, c.gripper_force_n);
                    self.applied_command_tick = c.tick;
                    self.applied_command_stamp_ns = c.stamp_ns;
                    moved = true;
                }
                Err(v) => self.enter_stop(v),
            },
            Some(_) => {}
            None => {
                if late {
                    self.late_commands = self.late_commands.saturating_add(1);
                }
            }
        }
        let q0 = self.world.joint_positions();
        let collision = match self.recovering() {
            // The tool's rise only matters in recovery: no forward kinematics on other ticks.
            true => {
                let tool_z0_m = self.world.tool_pose().translation.vector.z;
                let collision = self.world.step_tick(target);
                let tool_z1_m = self.world.tool_pose().translation.vector.z;
                self.outside_recovery(collision, tool_z1_m - tool_z0_m)
            }
            false => self.world.step_tick(target),
        };
        let dt = self.world.config().clock.servo_period_s();
        if moved && self.stop.is_none() {
            let v: [f64; 6] = std::array::from_fn(|i| (target[i] - q0[i]) / dt);
            self.last_acceleration = std::array::from_fn(|i| (v[i] - self.last_velocity[i]) / dt);
            self.last_velocity = v;
        } else {
            self.forget_motion();
        }
        if let Some(c) = collision {
            if self.stop.is_none() {
                self.enter_stop(Violation {
                    reason: ProtectiveStopReason::Collision,
                    detail: c.detail,
                });
            }
        }
        self.tick += 1;
        self.state()
    }

    /// Robot-side "clear protective stop" (the UR dashboard's `unlock protective stop`).
    /// After a collision stop the parts are still pressed together, so the next tick would
    /// stop the arm again and it could never leave: the arm enters recovery (see
    /// [`RECOVERY_WINDOW_S`]).
    pub fn clear_protective_stop(&mut self) -> Result<(), String> {
        let Some(stop) = self.stop.take() else {
            return Err("not in protective stop".into());
        };
        if stop.reason == ProtectiveStopReason::Collision {
            let dt = self.world.config().clock.servo_period_s();
            self.recovery_ticks_left = (RECOVERY_WINDOW_S / dt).ceil() as u64;
            self.recovery_clear_ticks = 0;
        }
        self.forget_motion();
        Ok(())
    }

    /// The collision a recovery tick counts, given how far the tool rose in it (m): none
    /// while the tool does not go down. Recovery ends when its window runs out, when the
    /// tool goes down into a contact, or after [`RECOVERY_CLEAR_S`] without contact.
    fn outside_recovery(
        &mut self,
        collision: Option<crate::world::Collision>,
        tool_rise_m: f64,
    ) -> Option<crate::world::Collision> {
        self.recovery_ticks_left = self.recovery_ticks_left.saturating_sub(1);
        let Some(c) = collision else {
            self.recovery_clear_ticks += 1;
            let dt = self.world.config().clock.servo_period_s();
            if self.recovery_clear_ticks as f64 * dt >= RECOVERY_CLEAR_S {
                self.recovery_ticks_left = 0;
            }
            return None;
        };
        self.recovery_clear_ticks = 0;
        if tool_rise_m < -RECOVERY_DESCENT_TOL_M {
            self.recovery_ticks_left = 0;
            return Some(c);
        }
        None
    }

    /// Whether the arm is in recovery after a cleared collision stop.
    pub fn recovering(&self) -> bool {
        self.recovery_ticks_left > 0
    }

    /// After a scene reset (the arm is home, at rest): forget the motion history.
    pub fn after_reset(&mut self) {
        self.forget_motion();
        self.recovery_ticks_left = 0;
    }

    /// The current state, stamped now.
    pub fn state(&self) -> RobotState {
        let g = self.world.gripper_status();
        let (stop, reason) = match &self.stop {
            Some(v) => (1, v.reason as u32),
            None => (0, ProtectiveStopReason::None as u32),
        };
        RobotState {
            tick: self.tick,
            stamp_ns: monotonic_ns(),
            tick_started_ns: self.tick_started_ns,
            sim_time_ns: self.world.sim_time_ns(),
            applied_command_tick: self.applied_command_tick,
            applied_command_stamp_ns: self.applied_command_stamp_ns,
            joint_positions_rad: self.world.joint_positions(),
            joint_velocities_rad_s: self.world.joint_velocities(),
            gripper_width_m: g.width_m,
            gripper_object_detected: g.object_detected as u8,
            gripper_moving: g.moving as u8,
            protective_stop: stop,
            _pad: [0; 5],
            protective_stop_reason: reason,
            late_commands: self.late_commands,
            servo_period_ns: (self.world.config().clock.servo_period_s() * 1e9).round() as u64,
            tcp_force_n: self.world.tool_contact_force_n(),
        }
    }
}

impl Robot {
    /// Builds the world and loads the configured start scene (a scene file or a random drop).
    pub fn from_config(config: &ipc_types::Config) -> anyhow::Result<Robot> {
        use anyhow::Context;
        let mut world = SimWorld::new(config).context("cannot build the simulated cell")?;
        if config.sim.scene.is_empty() {
            world.reset_random(config.sim.seed, config.sim.default_object_count as usize);
        } else {
            let scene = crate::scene::Scene::load(std::path::Path::new(&config.sim.scene))?;
            world.load_scene(&scene);
        }
        Ok(Robot::new(world))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::Config;

    fn robot() -> Robot {
        Robot::new(SimWorld::new(&Config::default()).unwrap())
    }

    fn command(r: &Robot, dq: [f64; 6]) -> ServoCommand {
        let q = r.world.joint_positions();
        ServoCommand {
            tick: r.tick() + 1,
            joint_positions_rad: std::array::from_fn(|i| q[i] + dq[i]),
            gripper_target_width_m: 0.085,
            gripper_force_n: 20.0,
            ..Default::default()
        }
    }

    #[test]
    fn over_velocity_command_stops_and_is_ignored_until_cleared() {
        let mut r = robot();
        let dt = r.world.config().clock.servo_period_s();
        // Accelerate gently within the limits (jerk 30 rad/s³).
        let (mut a, mut v) = (0.0, 0.0);
        for _ in 0..20 {
            a += 30.0 * dt;
            v += a * dt;
            let c = command(&r, [v * dt, 0.0, 0.0, 0.0, 0.0, 0.0]);
            let s = r.servo(Some(&c), false);
            assert_eq!(s.protective_stop, 0, "{:?}", r.protective_stop());
        }
        // One jump of 2 × the velocity limit for one tick.
        let jump = 2.0 * r.world.config().robot.joint_velocity_limit_rad_s * dt;
        let c = command(&r, [0.0, jump, 0.0, 0.0, 0.0, 0.0]);
        let before = r.world.joint_positions();
        let s = r.servo(Some(&c), false);
        assert_eq!(s.protective_stop, 1);
        assert_eq!(
            s.protective_stop_reason,
            ProtectiveStopReason::JointVelocityLimit as u32
        );
        assert_eq!(
            r.world.joint_positions(),
            before,
            "the violating command was not applied"
        );
        // Ignored while stopped, even if valid.
        let c = command(&r, [0.001, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let s = r.servo(Some(&c), false);
        assert_eq!(s.protective_stop, 1);
        assert_eq!(r.world.joint_positions(), before);
        r.clear_protective_stop().unwrap();
        // A creep from rest within every limit, jerk included.
        let c = command(&r, [1e-6, 0.0, 0.0, 0.0, 0.0, 0.0]);
        let s = r.servo(Some(&c), false);
        assert_eq!(s.protective_stop, 0);
        assert_ne!(r.world.joint_positions(), before);
        assert!(r.clear_protective_stop().is_err());
    }

    #[test]
    fn position_and_acceleration_limits_are_checked() {
        let mut r = robot();
        let mut c = command(&r, [0.0; 6]);
        c.joint_positions_rad[2] = 7.0;
        assert_eq!(
            r.check_command(&c).unwrap_err().reason,
            ProtectiveStopReason::JointPositionLimit
        );
        // From rest, a step that is within the velocity limit but needs 10× the acceleration.
        let dt = r.world.config().clock.servo_period_s();
        let a = 10.0 * r.world.config().robot.joint_acceleration_limit_rad_s2;
        let c = command(&r, [a * dt * dt, 0.0, 0.0, 0.0, 0.0, 0.0]);
        assert_eq!(
            r.check_command(&c).unwrap_err().reason,
            ProtectiveStopReason::JointAccelerationLimit
        );
        let mut c = command(&r, [0.0; 6]);
        c.gripper_force_n = f64::NAN;
        let s = r.servo(Some(&c), false);
        assert_eq!(
            s.protective_stop_reason,
            ProtectiveStopReason::InvalidCommand as u32
        );
    }

    #[test]
    fn a_jump_in_acceleration_within_its_limit_is_a_jerk_violation() {
        let mut r = robot();
        let dt = r.world.config().clock.servo_period_s();
        let limits = r.world.config().robot.clone();
        // From rest, 60 % of the acceleration limit in one tick: jerk 0.6·a_max/dt.
        let a = 0.6 * limits.joint_acceleration_limit_rad_s2;
        assert!(a / dt > limits.joint_jerk_limit_rad_s3 * JERK_MARGIN);
        let c = command(&r, [0.0, 0.0, a * dt * dt, 0.0, 0.0, 0.0]);
        let v = r.check_command(&c).unwrap_err();
        assert_eq!(v.reason, ProtectiveStopReason::JointJerkLimit);
        assert!(v.detail.contains("elbow joint jerk"), "{}", v.detail);
        // The same acceleration reached by a ramp at half the jerk limit is fine.
        let j = 0.5 * limits.joint_jerk_limit_rad_s3;
        let (mut acc, mut vel) = (0.0, 0.0);
        while acc < a {
            acc += j * dt;
            vel += acc * dt;
            let c = command(&r, [0.0, 0.0, vel * dt, 0.0, 0.0, 0.0]);
            assert_eq!(
                r.servo(Some(&c), false).protective_stop,
                0,
                "{:?}",
                r.protective_stop()
            );
        }
    }

    #[test]
    fn a_state_reports_when_its_tick_started_before_the_physics_ran() {
        let mut r = robot();
        assert_eq!(r.state().tick_started_ns, 0, "no tick yet");
        let before = monotonic_ns();
        let s = r.servo(Some(&command(&r, [0.0; 6])), false);
        assert!(s.tick_started_ns >= before, "{s:?}");
        assert!(s.tick_started_ns <= s.stamp_ns, "{s:?}");
        // A re-publication at rest keeps the tick's own time.
        let again = r.state();
        assert_eq!(again.tick_started_ns, s.tick_started_ns);
        assert!(again.stamp_ns >= s.stamp_ns);
    }

    #[test]
    fn holding_counts_late_commands_in_realtime() {
        let mut r = robot();
        let s = r.servo(None, true);
        assert_eq!(s.late_commands, 1);
        assert_eq!(s.tick, 1);
        let s = r.servo(None, false);
        assert_eq!(s.late_commands, 1);
    }

    /// A joint-space move from where the arm is to `to`, as servo commands on a quintic in
    /// time over `duration_s` (starts and ends at rest: within every limit for small moves).
    fn quintic_commands(r: &Robot, to: [f64; 6], duration_s: f64) -> Vec<ServoCommand> {
        let from = r.world.joint_positions();
        let dt = r.world.config().clock.servo_period_s();
        let n = (duration_s / dt).ceil() as u64;
        (1..=n)
            .map(|k| {
                let t = k as f64 / n as f64;
                let f = t * t * t * (10.0 - 15.0 * t + 6.0 * t * t);
                ServoCommand {
                    tick: r.tick() + k,
                    joint_positions_rad: std::array::from_fn(|i| from[i] + (to[i] - from[i]) * f),
                    gripper_target_width_m: 0.0,
                    gripper_force_n: 20.0,
                    ..Default::default()
                }
            })
            .collect()
    }

    fn joints_for_tool_at(
        r: &Robot,
        kin: &controller::kinematics::Kinematics,
        z_m: f64,
    ) -> [f64; 6] {
        let pose = controller::kinematics::GraspPose::new(0.5, 0.0, z_m, 0.0).isometry();
        kin.ik_nearest(&pose, &r.world.joint_positions())
            .expect("reachable")
    }

    /// Moves to `to` in `duration_s` (see `quintic_commands`); the first protective stop's
    /// detail, if any.
    fn move_to(r: &mut Robot, to: [f64; 6], duration_s: f64) -> Option<String> {
        for c in &quintic_commands(r, to, duration_s) {
            if r.servo(Some(c), false).protective_stop != 0 {
                return r.protective_stop().map(|v| v.detail.clone());
            }
        }
        None
    }

    #[test]
    fn after_a_cleared_collision_stop_the_arm_can_lift_out_of_the_contact_but_not_press_on() {
        let config = Config::default();
        let kin = controller::kinematics::Kinematics::from_config(&config.robot);
        let mut r = robot();
        r.world.set_gripper(0.0, 20.0);
        let above = joints_for_tool_at(&r, &kin, 0.05);
        assert_eq!(move_to(&mut r, above, 3.0), None);
        // Fingertips 5 mm into the table.
        let into = joints_for_tool_at(&r, &kin, -0.005);
        let stop = move_to(&mut r, into, 1.0).expect("a protective stop");
        assert!(stop.contains("finger pressed on the table"), "{stop}");
        let pressed = r.world.joint_positions();
        r.clear_protective_stop().unwrap();
        assert!(r.recovering());
        // Holding still in the contact (opening the gripper, say) does not stop it again:
        // before recovery the very next tick did, so the arm could never leave.
        assert_eq!(move_to(&mut r, pressed, 0.3), None);
        // Going further down does.
        let deeper = joints_for_tool_at(&r, &kin, -0.012);
        let again = move_to(&mut r, deeper, 0.5);
        assert!(again.is_some_and(|d| d.contains("pressed")));
        r.clear_protective_stop().unwrap();
        // Straight up, out of the contact: no stop, and recovery ends once clear.
        let up = joints_for_tool_at(&r, &kin, 0.05);
        assert_eq!(move_to(&mut r, up, 1.0), None);
        assert_eq!(move_to(&mut r, up, 0.2), None);
        assert!(!r.recovering());
        // A new press stops the arm as before.
        let into = joints_for_tool_at(&r, &kin, -0.005);
        assert!(move_to(&mut r, into, 1.0).is_some());
    }
}
