//! The arm (planner, servo loop, gripper) and its grasp primitive; the place is
//! [`crate::place`], the push [`crate::push`].
//!
//! Outcomes are judged only from what a real robot reports: finger width, the gripper's
//! object-detected flag and protective stops; never from simulator ground truth.

use ipc_types::config::{Config, CycleKind};
use ipc_types::messages::RobotState;

use crate::finger_clearance::{clear_tip_z, plain_tip_z};
use crate::kinematics::{GraspPose, IkError, Joints, Kinematics};
use crate::phase_clock::PhaseClock;
use crate::servo::{GripperCommand, MotionEnd, RobotLink, Servo, ServoError};
use crate::trajectory::{
    check_limits_after, CartesianLimits, JointLimits, JointSample, PlanError, Planner, Segment,
};

/// Knobs of the primitives, from the config.
#[derive(Debug, Clone, PartialEq)]
pub struct PrimitiveConfig {
    pub home: Joints,
    pub approach_height_m: f64,
    pub grasp_depth_below_surface_m: f64,
    pub lift_height_m: f64,
    pub empty_width_m: f64,
    pub open_width_m: f64,
    pub force_n: f64,
    pub table_height_m: f64,
    pub table_clearance_m: f64,
    pub gripper_timeout_ticks: usize,
    pub workspace: ipc_types::WorkspaceBounds,
    pub bin_center_m: [f64; 2],
    pub bin_inner_size_m: [f64; 2],
    pub bin_wall_height_m: f64,
    pub cycle: CycleKind,
    pub lift_blend_height_m: f64,
    pub approach_blend_speed_m_s: f64,
    pub push_length_m: f64,
    pub push_edge_margin_m: f64,
    pub bin_drop_margin_m: f64,
    pub bin_drop_clearance_m: f64,
    pub finger_clearance_m: f64,
    pub guard_force_n: f64,
    pub guarded_speed_m_s: f64,
    pub guard_margin_m: f64,
}

impl PrimitiveConfig {
    pub fn from_config(c: &Config) -> Self {
        Self {
            home: c.robot.home_joint_positions_rad,
            approach_height_m: c.controller.approach_height_m,
            grasp_depth_below_surface_m: c.controller.grasp_depth_below_surface_m,
            lift_height_m: c.controller.lift_height_m,
            empty_width_m: c.controller.empty_width_m,
            open_width_m: c.robot.gripper_max_width_m,
            force_n: c.robot.gripper_force_n,
            table_height_m: c.controller.table_height_m,
            table_clearance_m: c.controller.table_clearance_m,
            gripper_timeout_ticks: (c.controller.gripper_timeout_s * c.clock.servo_rate_hz).ceil()
                as usize,
            workspace: c.workspace.bounds,
            bin_center_m: c.workspace.bin_center_m,
            bin_inner_size_m: c.workspace.bin_inner_size_m,
            bin_wall_height_m: c.workspace.bin_wall_height_m,
            cycle: c.controller.cycle,
            lift_blend_height_m: c.controller.lift_blend_height_m,
            approach_blend_speed_m_s: c.controller.approach_blend_speed_m_s,
            push_length_m: c.controller.push_length_m,
            push_edge_margin_m: c.controller.push_edge_margin_m,
            bin_drop_margin_m: c.controller.bin_drop_margin_m,
            bin_drop_clearance_m: c.controller.bin_drop_clearance_m,
            finger_clearance_m: c.controller.finger_clearance_m,
            guard_force_n: c.controller.guard_force_n,
            guarded_speed_m_s: c.controller.guarded_speed_m_s,
            guard_margin_m: c.controller.guard_margin_m,
        }
    }
}

/// Why an action was refused before anything moved.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum InvalidAction {
    #[error("target ({0:.3}, {1:.3}) is outside the workspace")]
    OutsideWorkspace(f64, f64),
    #[error("target is not finite")]
    NotFinite,
    #[error("the action is not on the heightmap (pixel or rotation out of range, or a world target off the workspace)")]
    OffHeightmap,
    #[error("{what} pose unreachable: {source}")]
    Unreachable { what: &'static str, source: IkError },
    #[error("{what} motion cannot be planned: {source}")]
    Plan {
        what: &'static str,
        source: PlanError,
    },
}

/// How high over the table the joint-space approach keeps the tool and the joint origins (m).
pub const APPROACH_CLEARANCE_M: f64 = 0.05;

/// A retreat from low over the workspace first lifts the tool straight up to this height over
/// the table (m), clear of the objects.
pub const RETREAT_HEIGHT_M: f64 = 0.12;

/// What a grasp attempt did.
#[derive(Debug, Clone, PartialEq)]
pub enum GraspOutcome {
    /// Refused without moving.
    Invalid(InvalidAction),
    /// The grasp ran (possibly cut short by a protective stop).
    Done {
        /// The gripper reported an object at some moment during the close or the lift.
        contact: bool,
        /// Judged held after the lift (width above empty and object detected).
        held: bool,
        width_m: f64,
        protective_stop: bool,
        /// A guarded descent felt a contact and the fingers closed where it stopped, above
        /// the planned depth (`controller.guard_force_n`).
        force_stopped: bool,
        /// Tool pose of the grasp (fingertip centre at the bottom of the descent).
        pose: GraspPose,
    },
}

/// A planned grasp: the approach and guarded descent, the lift from the bottom, and where
/// the lift goes (the lift is planned again from wherever a guarded descent stopped).
#[derive(Debug, Clone, PartialEq)]
pub struct GraspPlan {
    pub descent: crate::guarded::Descent,
    pub lift: Segment,
    pub lift_to: GraspPose,
}

/// The arm with its planner and servo loop.
pub struct Arm<L: RobotLink> {
    pub servo: Servo<L>,
    pub planner: Planner,
    pub cfg: PrimitiveConfig,
    /// Simulated (robot) time spent in motions, s.
    pub motion_time_s: f64,
    /// Robot time per phase of the primitives run since [`Arm::take_phases`] (s).
    pub(crate) phases: Vec<(&'static str, f64)>,
    /// Where the next held object goes in the bin's drop grid ([`Arm::drop_point`]); the fast
    /// cycle plans the carry before the grasp judgement, so it needs it up front.
    pub drop_index: u64,
    /// The arm waits over the bin, out of the camera's view (the fast cycle's observe pose),
    /// after a carry that has not been released yet or after a release.
    pub over_bin: bool,
}

/// Where a grasp's fingertips may first touch something: the scanned contact floor when it is
/// above the fingertip target `z` (the guarded descent slows above it), else `z`.
fn first_contact_z(z: f64, contact_floor_z: Option<f64>) -> f64 {
    contact_floor_z.map_or(z, |f| f.max(z))
}

fn planning_limits(c: &Config) -> (JointLimits, CartesianLimits) {
    let f = c.controller.planning_fraction;
    (
        JointLimits {
            velocity: c.robot.joint_velocity_limit_rad_s,
            acceleration: c.robot.joint_acceleration_limit_rad_s2,
            jerk: c.robot.joint_jerk_limit_rad_s3,
        }
        .scaled(f),
        CartesianLimits {
            speed_m_s: c.controller.cartesian_speed_m_s,
            acceleration_m_s2: c.controller.cartesian_acceleration_m_s2,
            jerk_m_s3: c.controller.cartesian_jerk_m_s3,
            yaw_speed_rad_s: c.controller.cartesian_yaw_speed_rad_s,
        },
    )
}

/// A planner configured from the config (planning fraction of the robot's limits).
pub fn planner_from_config(c: &Config) -> Planner {
    let (joint, cart) = planning_limits(c);
    Planner::new(
        Kinematics::from_config(&c.robot),
        c.clock.servo_period_s(),
        joint,
        cart,
    )
}

impl<L: RobotLink> Arm<L> {
    pub fn new(link: L, config: &Config) -> Self {
        let cfg = PrimitiveConfig::from_config(config);
        let servo = Servo::new(
            link,
            config.clock.servo_period_s(),
            GripperCommand {
                target_width_m: cfg.open_width_m,
                force_n: cfg.force_n,
            },
        );
        Self {
            servo,
            planner: planner_from_config(config),
            cfg,
            motion_time_s: 0.0,
            phases: Vec::new(),
            drop_index: 0,
            over_bin: false,
        }
    }

    pub(crate) fn play(
        &mut self,
        seg: &Segment,
        watch: impl FnMut(&RobotState),
    ) -> Result<MotionEnd, ServoError> {
        let t0 = self.servo.last_state().map(|s| s.tick).unwrap_or(0);
        let end = self.servo.execute(seg, |_| false, watch)?;
        self.account(t0);
        Ok(end)
    }

    /// The phases of the primitives run since the last call, with their robot time (s).
    pub fn take_phases(&mut self) -> Vec<(String, f64)> {
        self.phases
            .drain(..)
            .map(|(name, s)| (name.to_string(), s))
            .collect()
    }

    /// Forgets the phases recorded so far (an action's clock starts from here).
    pub fn clear_phases(&mut self) {
        self.phases.clear();
    }

    pub(crate) fn account(&mut self, t0: u64) {
        if let Some(s) = self.servo.last_state().copied() {
            self.motion_time_s += s.tick.saturating_sub(t0) as f64 * self.planner.dt_s;
        }
    }

    /// Moves the gripper towards `width` until `done` holds (or the fingers stop).
    pub fn gripper_to_until(
        &mut self,
        width: f64,
        done: impl FnMut(&RobotState) -> bool,
    ) -> Result<MotionEnd, ServoError> {
        self.gripper_move(width, done, |_| {})
    }

    /// Moves the gripper to `width` and waits for the fingers to stop.
    pub fn gripper_to(
        &mut self,
        width: f64,
        watch: impl FnMut(&RobotState),
    ) -> Result<MotionEnd, ServoError> {
        self.gripper_move(width, |_| false, watch)
    }

    fn gripper_move(
        &mut self,
        width: f64,
        mut done: impl FnMut(&RobotState) -> bool,
        watch: impl FnMut(&RobotState),
    ) -> Result<MotionEnd, ServoError> {
        self.servo.set_gripper_target(width);
        let mut ticks = 0usize;
        // At least a few ticks so the command is applied before "not moving" counts.
        self.hold(
            self.cfg.gripper_timeout_ticks.max(4),
            |s| {
                ticks += 1;
                ticks >= 3 && (done(s) || s.gripper_moving == 0)
            },
            watch,
        )
    }

    /// Holds the arm where it is for at most `ticks` ticks (until `until`), counted as robot
    /// time like every motion.
    pub(crate) fn hold(
        &mut self,
        ticks: usize,
        until: impl FnMut(&RobotState) -> bool,
        watch: impl FnMut(&RobotState),
    ) -> Result<MotionEnd, ServoError> {
        let t0 = self.servo.last_state().map(|s| s.tick).unwrap_or(0);
        let end = self.servo.hold(ticks, until, watch)?;
        self.account(t0);
        Ok(end)
    }

    /// Joint move to home (after opening or from wherever the arm is).
    pub fn go_home(&mut self) -> Result<MotionEnd, ServoError> {
        let start = self.servo.start_sample()?;
        let home = self.cfg.home;
        match self.planner.joint_move(&start, &home) {
            Ok(seg) => self.play(&seg, |_| {}),
            Err(e) => Err(ServoError::Link(format!("cannot plan the way home: {e}"))),
        }
    }

    /// The fingertip height for a surface point: `depth` below it, never below the table.
    pub fn grasp_height(&self, surface_z: f64) -> f64 {
        plain_tip_z(
            surface_z,
            self.cfg.grasp_depth_below_surface_m,
            self.cfg.table_height_m,
            self.cfg.table_clearance_m,
        )
    }

    /// The fingertips' height for a grasp at `surface_z` whose open fingers would land on
    /// `fingers_floor_z` (world z of the highest cell under them; `None`: not scanned): never
    /// below that floor plus `finger_clearance_m` (no check when negative). Also whether the
    /// floor raised it.
    pub fn grasp_height_clear_of(
        &self,
        surface_z: f64,
        fingers_floor_z: Option<f64>,
    ) -> (f64, bool) {
        let plain = self.grasp_height(surface_z);
        let z = fingers_floor_z.map_or(plain, |floor| {
            clear_tip_z(plain, floor, self.cfg.finger_clearance_m)
        });
        (z, z > plain)
    }

    /// Plans the approach, descent and lift for a grasp at (x, y, yaw) (the yaw or its
    /// parallel-jaw twin, whichever turns the wrist less) with the fingertips' height `z`
    /// given, and the height where the heightmap predicts their first contact (the guarded
    /// descent slows above it).
    fn plan_grasp_at(
        &mut self,
        start: &JointSample,
        x: f64,
        y: f64,
        z: f64,
        yaw: f64,
        first_contact_z: f64,
    ) -> Result<(GraspPose, GraspPlan), InvalidAction> {
        if ![x, y, z, yaw].iter().all(|v| v.is_finite()) {
            return Err(InvalidAction::NotFinite);
        }
        if !self.cfg.workspace.contains_xy(x, y) {
            return Err(InvalidAction::OutsideWorkspace(x, y));
        }
        self.plan_either_twin(
            start,
            yaw,
            |arm, yaw| arm.plan_grasp_yaw(start, x, y, z, yaw, first_contact_z),
            |(_, plan)| &plan.descent.to_above,
        )
    }

    /// Plans with the tool at `yaw` and at its parallel-jaw twin (yaw + π, the same fingers
    /// turned over) and keeps the plan whose `approach` turns the wrist less (the first on a
    /// tie); the last refusal when neither plans.
    pub(crate) fn plan_either_twin<T>(
        &mut self,
        start: &JointSample,
        yaw: f64,
        mut plan: impl FnMut(&mut Self, f64) -> Result<T, InvalidAction>,
        approach: impl Fn(&T) -> &Segment,
    ) -> Result<T, InvalidAction> {
        let mut best: Option<(f64, T)> = None;
        let mut last_err = None;
        for yaw in [yaw, yaw + std::f64::consts::PI] {
            match plan(self, yaw) {
                Ok(p) => {
                    let turn = approach(&p)
                        .end()
                        .map(|e| (e.q[5] - start.q[5]).abs())
                        .unwrap_or(0.0);
                    if best.as_ref().is_none_or(|(t, _)| turn < *t) {
                        best = Some((turn, p));
                    }
                }
                Err(e) => last_err = Some(e),
            }
        }
        match best {
            Some((_, p)) => Ok(p),
            None => Err(last_err.unwrap_or(InvalidAction::NotFinite)),
        }
    }

    fn plan_grasp_yaw(
        &mut self,
        start: &JointSample,
        x: f64,
        y: f64,
        z: f64,
        yaw: f64,
        first_contact_z: f64,
    ) -> Result<(GraspPose, GraspPlan), InvalidAction> {
        let yaw =
            (yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        let above = GraspPose::new(x, y, z + self.cfg.approach_height_m, yaw);
        let grasp = GraspPose::new(x, y, z, yaw);
        let lift = GraspPose::new(x, y, z + self.cfg.lift_height_m, yaw);
        let q_above = self
            .planner
            .kin
            .ik_nearest(&above.isometry(), &start.q)
            .map_err(|source| InvalidAction::Unreachable {
                what: "pre-grasp",
                source,
            })?;
        // Only the nearest configuration: another IK branch can plan a straight descent the
        // nearest cannot, but it swings the links through a pile (measured on the flat suite,
        // 2026-12-15: more objects knocked out and the heuristic's dense-pile grasps down
        // from 54.5 to 45.4 %). An unplannable action is refused and excluded instead.
        Ok((
            grasp,
            self.plan_from_pre_grasp(start, q_above, &grasp, &lift, first_contact_z)?,
        ))
    }

    /// Descent and lift from one pre-grasp configuration, then the approach to it: in the
    /// fast cycle blended into the descent where that plans, else stopping over the grasp.
    fn plan_from_pre_grasp(
        &mut self,
        start: &JointSample,
        q_above: Joints,
        grasp: &GraspPose,
        lift: &GraspPose,
        first_contact_z: f64,
    ) -> Result<GraspPlan, InvalidAction> {
        let descent = self.plan_descent(start, q_above, grasp, first_contact_z)?;
        let b = descent.end().unwrap_or(JointSample::at_rest(q_above));
        let up = self
            .planner
            .cartesian_move(&b, lift)
            .map_err(|source| InvalidAction::Plan {
                what: "lift",
                source,
            })?;
        Ok(GraspPlan {
            descent,
            lift: up,
            lift_to: *lift,
        })
    }

    /// The joint-space approach from `start` to the configuration `q_above` (clear of the
    /// table) and the straight descent from there to rest at `target`: in the fast cycle
    /// blended into the descent where that plans, else stopping at `q_above`.
    pub(crate) fn plan_approach_and_descent(
        &mut self,
        start: &JointSample,
        q_above: Joints,
        target: &GraspPose,
    ) -> Result<(Segment, Segment), InvalidAction> {
        let plan = |what| move |source| InvalidAction::Plan { what, source };
        let blended = match self.cfg.cycle {
            CycleKind::Fast => self.plan_blended_approach(start, &q_above, target),
            CycleKind::Classic => None,
        };
        match blended {
            Some(pair) => Ok(pair),
            None => {
                let a = JointSample::at_rest(q_above);
                let descend = self
                    .planner
                    .cartesian_move(&a, target)
                    .map_err(plan("descent"))?;
                let to_above = self
                    .planner
                    .joint_move(start, &q_above)
                    .map_err(plan("approach"))?;
                self.planner
                    .check_clearance(&to_above, self.cfg.table_height_m + APPROACH_CLEARANCE_M)
                    .map_err(plan("approach"))?;
                Ok((to_above, descend))
            }
        }
    }

    /// The fast cycle's approach: it passes the pre-grasp `q_above` moving straight down at
    /// `approach_blend_speed_m_s` and the descent to `grasp` carries on from its last three
    /// set-points, checked across the handover with the robot's finite differences. `None`
    /// (stop over the grasp) where any part does not plan or the approach sweeps too low.
    fn plan_blended_approach(
        &mut self,
        start: &JointSample,
        q_above: &Joints,
        grasp: &GraspPose,
    ) -> Option<(Segment, Segment)> {
        let speed = self.cfg.approach_blend_speed_m_s;
        if speed <= 0.0 {
            return None;
        }
        // The joint velocity and acceleration that move the tool straight down at `speed`:
        // IK a millimetre below and above.
        let above = self.planner.kin.fk(q_above);
        let p = above.translation.vector;
        let yaw = GraspPose::yaw_of(&above);
        let step_m = 1e-3;
        let ik_at = |dz: f64| {
            let pose = GraspPose::new(p.x, p.y, p.z + dz, yaw);
            self.planner.kin.ik_nearest(&pose.isometry(), q_above).ok()
        };
        let (q_lower, q_upper) = (ik_at(-step_m)?, ik_at(step_m)?);
        let (mut through_v, mut through_a) = ([0.0; 6], [0.0; 6]);
        for i in 0..6 {
            through_v[i] = (q_lower[i] - q_above[i]) / step_m * speed;
            through_a[i] =
                (q_lower[i] - 2.0 * q_above[i] + q_upper[i]) / (step_m * step_m) * speed * speed;
        }
        let to_above = self
            .planner
            .joint_move_through(start, q_above, &through_v, &through_a)
            .ok()?;
        let clear = self.cfg.table_height_m + APPROACH_CLEARANCE_M;
        self.planner.check_clearance(&to_above, clear).ok()?;
        let sent = to_above.sent_through(to_above.samples.len().checked_sub(1)?)?;
        let descend = self.planner.cartesian_move_after(sent, grasp).ok()?;
        Some((to_above, descend))
    }

    /// The plan [`Arm::grasp_at`] with these arguments would execute from where the arm is now,
    /// nothing moved (also `controller.plan_before_commit`'s check).
    pub fn plan_grasp_from_here(
        &mut self,
        x: f64,
        y: f64,
        z: f64,
        yaw: f64,
        contact_floor_z: Option<f64>,
    ) -> Result<Result<(GraspPose, GraspPlan), InvalidAction>, ServoError> {
        let start = self.servo.start_sample()?;
        let first_contact_z = first_contact_z(z, contact_floor_z);
        Ok(self.plan_grasp_at(&start, x, y, z, yaw, first_contact_z))
    }

    /// Grasp at a surface point: open, approach above, descend, close with force, lift,
    /// judge. A refused target moves nothing. A failed grasp returns home.
    pub fn grasp(
        &mut self,
        x: f64,
        y: f64,
        surface_z: f64,
        yaw: f64,
    ) -> Result<GraspOutcome, ServoError> {
        if !surface_z.is_finite() {
            return Ok(GraspOutcome::Invalid(InvalidAction::NotFinite));
        }
        self.grasp_at(x, y, self.grasp_height(surface_z), yaw, None)
    }

    /// [`Arm::grasp`] with the fingertips' height `z` given ([`Arm::grasp_height_clear_of`])
    /// and, where scanned, the fingertips' height where the gripper may first meet something
    /// (world z; the highest heightmap point under the open fingers, or where the palm meets
    /// the highest under it): a guarded descent slows down above it.
    pub fn grasp_at(
        &mut self,
        x: f64,
        y: f64,
        z: f64,
        yaw: f64,
        contact_floor_z: Option<f64>,
    ) -> Result<GraspOutcome, ServoError> {
        let (pose, plan) = match self.plan_grasp_from_here(x, y, z, yaw, contact_floor_z)? {
            Ok(p) => p,
            Err(e) => return Ok(GraspOutcome::Invalid(e)),
        };
        let GraspPlan {
            descent,
            lift,
            lift_to,
        } = plan;
        self.over_bin = false;
        let stopped = |e: MotionEnd| e.stopped();
        let mut contact = false;
        let mut force_stopped = false;
        let done = |contact, held, width_m, protective_stop, force_stopped| GraspOutcome::Done {
            contact,
            held,
            width_m,
            protective_stop,
            force_stopped,
            pose,
        };
        self.servo.set_gripper_target(self.cfg.open_width_m);
        let mut phases = PhaseClock::start(self.motion_time_s);
        if stopped(self.play(&descent.to_above, |_| {})?) {
            return Ok(done(false, false, 0.0, true, false));
        }
        phases.lap("approach", self.motion_time_s);
        for (part, name) in [(&descent.fast, "descent"), (&descent.slow, "guarded")] {
            let end = self.play_guarded(part, |_| {})?;
            phases.lap(name, self.motion_time_s);
            if end.stopped() {
                return Ok(done(false, false, 0.0, true, force_stopped));
            }
            if end.felt() {
                force_stopped = true;
                break;
            }
        }
        // Stopped short of the planned depth: the fingers close where they are and the lift
        // starts from there.
        let lift = match force_stopped {
            true => self.straight_up_to(lift_to.position_m[2], "lift")?,
            false => lift,
        };
        let watch = |s: &RobotState, c: &mut bool| *c |= s.gripper_object_detected != 0;
        if stopped(self.gripper_to(0.0, |s| watch(s, &mut contact))?) {
            return Ok(done(contact, false, 0.0, true, force_stopped));
        }
        phases.lap("close", self.motion_time_s);
        self.servo.clear_tag();
        let blended = match self.cfg.cycle {
            CycleKind::Fast => {
                let blend = self.plan_lift_into_carry(&lift, pose.position_m[2]);
                tracing::debug!(blended = blend.is_some(), "lift into carry");
                blend
            }
            CycleKind::Classic => None,
        };
        let lift = blended.as_ref().map_or(&lift, |(part, _)| part);
        if stopped(self.play(lift, |s| watch(s, &mut contact))?) {
            return Ok(done(contact, false, 0.0, true, force_stopped));
        }
        phases.lap("lift", self.motion_time_s);
        let state = self.servo.sync()?;
        let width = state.gripper_width_m;
        let held = state.gripper_object_detected != 0 && width > self.cfg.empty_width_m;
        if let Some((_, carry)) = blended {
            // Held or not, the arm goes on to the bin without stopping: that is where it
            // waits for the next frame. Empty fingers open on the way.
            if !held {
                self.servo.set_gripper_target(self.cfg.open_width_m);
            }
            // Where a held object is lost: the joints of the first state without it (the
            // pose is computed once, after the motion, not in the servo loop).
            let (mut ticks, mut lost_at) = (0usize, None);
            let ended = self.play(&carry, |s| {
                ticks += 1;
                if held && lost_at.is_none() && s.gripper_object_detected == 0 {
                    lost_at = Some((ticks, s.joint_positions_rad));
                }
            })?;
            if let Some((tick, q)) = lost_at {
                let p = self.planner.kin.fk(&q).translation.vector;
                tracing::info!(
                    tick,
                    of = carry.samples.len(),
                    x = p.x,
                    y = p.y,
                    z = p.z,
                    "held object lost in the carry"
                );
            }
            if stopped(ended) {
                return Ok(done(contact, held, width, true, force_stopped));
            }
            phases.lap("carry", self.motion_time_s);
            self.over_bin = true;
        }
        phases.finish("grasp", &mut self.phases);
        Ok(done(contact, held, width, false, force_stopped))
    }

    /// The fast cycle's lift: cut where the tool is `lift_blend_height_m` above the grasp at
    /// `grasp_z`, and the carry to the bin planned from that moving sample, so the arm never
    /// stops between them. `None` (play the whole lift, carry from rest) when the carry cannot
    /// be planned or would sink back towards the workspace or the table.
    fn plan_lift_into_carry(&mut self, lift: &Segment, grasp_z: f64) -> Option<(Segment, Segment)> {
        let blend_z = grasp_z + self.cfg.lift_blend_height_m;
        let k = lift
            .samples
            .iter()
            .position(|s| self.planner.kin.fk(&s.q).translation.vector.z >= blend_z)?;
        if k + 1 >= lift.samples.len() {
            return None;
        }
        let sent = lift.sent_through(k)?;
        let dt = lift.dt_s;
        let from = JointSample::continuing([&sent[0], &sent[1], &sent[2]], dt);
        let target = self.bin_joints(self.drop_index, &from)?;
        let carry = self.planner.joint_move(&from, &target).ok()?;
        // The robot judges the handover by finite differences over the set-points it gets:
        // so does this check, with the planning limits (tighter than the robot's).
        check_limits_after(sent, &carry.samples, dt, &self.planner.joint).ok()?;
        let clear = self.cfg.table_height_m + APPROACH_CLEARANCE_M;
        self.planner.check_clearance(&carry, clear).ok()?;
        // Over the workspace the tool keeps rising (within 5 mm): it carries an object over
        // a pile.
        let ws = self.cfg.workspace;
        let sinks = carry.samples.iter().any(|s| {
            let p = self.planner.kin.fk(&s.q).translation.vector;
            ws.contains_xy(p.x, p.y) && p.z < blend_z - 0.005
        });
        if sinks {
            return None;
        }
        let part = Segment {
            samples: lift.samples[..=k].to_vec(),
            dt_s: lift.dt_s,
        };
        Some((part, carry))
    }

    /// Whether the tool is over the workspace below the height a retreat lifts it to: where
    /// a grasp's approach is refused for passing too near the table.
    pub fn low_over_workspace(&mut self) -> Result<bool, ServoError> {
        Ok(self.straight_up_from_low()?.is_some())
    }

    /// When [`Self::low_over_workspace`]: the start of the next motion and the pose straight
    /// above the tool at the retreat height.
    fn straight_up_from_low(&mut self) -> Result<Option<(JointSample, GraspPose)>, ServoError> {
        let start = self.servo.start_sample()?;
        let here = self.planner.kin.fk(&start.q);
        let p = here.translation.vector;
        let clear_z = self.cfg.table_height_m + RETREAT_HEIGHT_M;
        if p.z >= clear_z || !self.cfg.workspace.contains_xy(p.x, p.y) {
            return Ok(None);
        }
        let up = GraspPose::new(p.x, p.y, clear_z, GraspPose::yaw_of(&here));
        Ok(Some((start, up)))
    }

    /// Opens and goes where the arm waits for the next frame (after a failed grasp or a
    /// cleared protective stop): over the bin in the fast cycle, home in the classic one.
    pub fn retreat(&mut self) -> Result<bool, ServoError> {
        if self.over_bin {
            // The fast cycle's carry already brought the empty fingers here, opening.
            self.servo.set_gripper_target(self.cfg.open_width_m);
            return Ok(true);
        }
        let a = self.gripper_to(self.cfg.open_width_m, |_| {})?;
        if a.stopped() {
            return Ok(false);
        }
        // Straight up first when low over the table, so the fingers clear the objects.
        if let Some((start, up)) = self.straight_up_from_low()? {
            if let Ok(seg) = self.planner.cartesian_move(&start, &up) {
                if self.play(&seg, |_| {})?.stopped() {
                    return Ok(false);
                }
            }
        }
        if self.cfg.cycle == CycleKind::Fast {
            let start = self.servo.start_sample()?;
            let over_bin = self
                .bin_joints(self.drop_index, &start)
                .and_then(|q| self.planner.joint_move(&start, &q).ok())
                .filter(|seg| {
                    let clear = self.cfg.table_height_m + APPROACH_CLEARANCE_M;
                    self.planner.check_clearance(seg, clear).is_ok()
                });
            if let Some(seg) = over_bin {
                let ok = !self.play(&seg, |_| {})?.stopped();
                self.over_bin = ok;
                return Ok(ok);
            }
        }
        Ok(!self.go_home()?.stopped())
    }
}

#[cfg(test)]
pub(crate) mod tests {
    use super::*;
    use crate::servo::fake::FakeRobot;

    /// The classic cycle (rest at every via point, home between attempts): what most tests
    /// below pin down.
    pub(crate) fn arm() -> Arm<FakeRobot> {
        arm_with(CycleKind::Classic)
    }

    pub(crate) fn arm_with(cycle: CycleKind) -> Arm<FakeRobot> {
        let config = arm_config(cycle);
        Arm::new(FakeRobot::for_config(&config), &config)
    }

    pub(crate) fn arm_config(cycle: CycleKind) -> Config {
        let mut config = Config::default();
        config.controller.cycle = cycle;
        config
    }

    /// The tool-point z of every set-point the arm was commanded to (m), in order.
    pub(crate) fn commanded_z(arm: &Arm<FakeRobot>) -> Vec<f64> {
        let fk = |c: &ipc_types::messages::ServoCommand| {
            arm.planner
                .kin
                .fk(&c.joint_positions_rad)
                .translation
                .vector
                .z
        };
        arm.servo.link().commands.iter().map(fk).collect()
    }

    /// The lowest tool-point z the arm was commanded to (m).
    pub(crate) fn lowest_commanded_z(arm: &Arm<FakeRobot>) -> f64 {
        commanded_z(arm).into_iter().fold(f64::INFINITY, f64::min)
    }

    fn tool_xy_z(arm: &Arm<FakeRobot>, q: &Joints) -> (f64, f64, f64) {
        let p = arm.planner.kin.fk(q).translation.vector;
        (p.x, p.y, p.z)
    }

    fn over_the_bin(arm: &Arm<FakeRobot>, q: &Joints) -> bool {
        let (x, y, _) = tool_xy_z(arm, q);
        let ([cx, cy], [sx, sy]) = (arm.cfg.bin_center_m, arm.cfg.bin_inner_size_m);
        (x - cx).abs() < sx / 2.0 && (y - cy).abs() < sy / 2.0
    }

    /// Every set-point sent within the robot's own limits, judged as the simulator judges
    /// them: finite differences over consecutive set-points (one per tick).
    pub(crate) fn assert_within_robot_limits(commands: &[ipc_types::messages::ServoCommand]) {
        let r = Config::default().robot;
        let limits = JointLimits {
            velocity: r.joint_velocity_limit_rad_s,
            acceleration: r.joint_acceleration_limit_rad_s2,
            jerk: r.joint_jerk_limit_rad_s3,
        };
        let q0 = commands[0].joint_positions_rad;
        let samples: Vec<JointSample> = commands[1..]
            .iter()
            .map(|c| JointSample::at_rest(c.joint_positions_rad))
            .collect();
        let dt = 1.0 / Config::default().clock.servo_rate_hz;
        if let Err(e) = check_limits_after([q0, q0, q0], &samples, dt, &limits) {
            panic!("a set-point beyond the robot's limits: {e}");
        }
    }

    #[test]
    fn fast_cycle_carries_without_stopping_and_waits_over_the_bin() {
        let mut fast = arm_with(CycleKind::Fast);
        fast.servo.link_mut().object_width_m = Some(0.04);
        let out = fast.grasp(0.5, 0.05, 0.04, 0.3).unwrap();
        assert!(
            matches!(
                out,
                GraspOutcome::Done {
                    held: true,
                    protective_stop: false,
                    ..
                }
            ),
            "{out:?}"
        );
        // The grasp already carried the object over the bin: the lift never came to rest.
        assert!(fast.over_bin);
        let commands = &fast.servo.link().commands;
        let last = commands.last().unwrap().joint_positions_rad;
        assert!(over_the_bin(&fast, &last));
        let top = commands
            .iter()
            .map(|c| tool_xy_z(&fast, &c.joint_positions_rad).2)
            .fold(f64::NEG_INFINITY, f64::max);
        let still = commands.windows(2).filter(|w| {
            let (a, b) = (&w[0].joint_positions_rad, &w[1].joint_positions_rad);
            let z = tool_xy_z(&fast, b).2;
            // At rest somewhere between the blend height and the top of the carry: a stop.
            z > 0.01 + 0.1 + 0.01
                && z < top - 0.01
                && a.iter().zip(b).all(|(p, q)| (p - q).abs() < 1e-12)
        });
        assert_eq!(still.count(), 0, "the arm stopped between lift and carry");
        let placed = fast.place(0).unwrap();
        assert!(placed.placed && !placed.slipped && !placed.protective_stop);
        // The lift hands over to the carry with no jerk spike (measured before the handover
        // started from the lift's continuing state: 67-92 rad/s³ against 50, a protective
        // stop in 25 of 30 training iterations).
        assert_within_robot_limits(&fast.servo.link().commands);
        // It waits there (out of the camera's view) with the fingers opening, not at home.
        let s = *fast.servo.last_state().unwrap();
        assert_eq!(s.protective_stop, 0);
        assert!(over_the_bin(&fast, &s.joint_positions_rad));
        assert!(s.gripper_width_m >= 0.04 + 0.01 - 1e-9);

        // Its phases, in order, add up to the robot time it took (`qpick cycle-time`).
        let phases = fast.take_phases();
        let names: Vec<&str> = phases.iter().map(|(n, _)| n.as_str()).collect();
        assert_eq!(
            names,
            ["approach", "descent", "guarded", "close", "lift", "carry", "release"]
        );
        let total: f64 = phases.iter().map(|(_, s)| s).sum();
        assert!((total - fast.motion_time_s).abs() < 1e-9, "{phases:?}");
        assert!(phases.iter().all(|(_, s)| *s >= 0.0));
        assert!(fast.take_phases().is_empty());

        // The same grasp in the classic cycle takes longer; the limits are the same.
        let mut classic = arm();
        classic.servo.link_mut().object_width_m = Some(0.04);
        classic.grasp(0.5, 0.05, 0.04, 0.3).unwrap();
        assert!(classic.place(0).unwrap().placed);
        let names: Vec<String> = classic.take_phases().into_iter().map(|(n, _)| n).collect();
        assert_eq!(
            names,
            ["approach", "descent", "guarded", "close", "lift", "carry", "release"]
        );
        assert!(
            fast.motion_time_s < 0.8 * classic.motion_time_s,
            "fast {:.2} s vs classic {:.2} s",
            fast.motion_time_s,
            classic.motion_time_s
        );
    }

    #[test]
    fn fast_approach_passes_the_pre_grasp_moving_down_into_the_descent() {
        let mut fast = arm_with(CycleKind::Fast);
        fast.servo.link_mut().object_width_m = Some(0.04);
        fast.grasp(0.5, 0.05, 0.04, 0.3).unwrap();
        assert!(fast.place(0).unwrap().placed);
        // The next grasp starts over the bin, where the arm waited.
        let first = fast.servo.link().commands.len();
        fast.servo.link_mut().object_width_m = Some(0.04);
        fast.grasp(0.45, -0.1, 0.04, 1.0).unwrap();
        let commands = &fast.servo.link().commands;
        let z: Vec<f64> = commands[first..]
            .iter()
            .map(|c| tool_xy_z(&fast, &c.joint_positions_rad).2)
            .collect();
        let bottom = (0..z.len()).fold(0, |m, k| if z[k] < z[m] { k } else { m });
        let (grasp_z, pre_grasp_z) = (0.04 - 0.03, 0.04 - 0.03 + 0.15);
        assert!(
            (z[bottom] - grasp_z).abs() < 1e-6,
            "bottom at {}",
            z[bottom]
        );
        // From over the bin down to the grasp the tool never stops, and it passes the
        // pre-grasp height moving down at about the blend speed (0.3 m/s).
        let dt = 1.0 / Config::default().clock.servo_rate_hz;
        let still = z[..bottom]
            .windows(2)
            .zip(&commands[first..first + bottom])
            .filter(|(w, _)| w[0] > grasp_z + 0.01 && (w[1] - w[0]).abs() < 1e-9)
            .count();
        assert_eq!(still, 0, "the approach stopped before the descent");
        let k = (1..bottom).find(|&k| z[k] < pre_grasp_z).unwrap();
        let speed = (z[k - 1] - z[k]) / dt;
        assert!((0.2..0.4).contains(&speed), "{speed} m/s at the pre-grasp");
        // Every set-point of both cycles within the robot's limits, handovers included.
        assert_within_robot_limits(commands);
    }

    #[test]
    fn fast_cycle_empty_grasp_waits_over_the_bin_and_a_slip_on_the_way_is_seen() {
        let mut arm = arm_with(CycleKind::Fast);
        let out = arm.grasp(0.45, -0.1, 0.0, 1.0).unwrap();
        assert!(
            matches!(out, GraspOutcome::Done { held: false, .. }),
            "{out:?}"
        );
        assert!(arm.over_bin);
        let sent = arm.servo.link().commands.len();
        assert!(arm.retreat().unwrap());
        assert_eq!(
            arm.servo.link().commands.len(),
            sent,
            "nothing left to move"
        );

        // Held at the lift, lost during the carry: the place says so.
        let mut probe = arm_with(CycleKind::Fast);
        probe.servo.link_mut().object_width_m = Some(0.03);
        probe.grasp(0.55, 0.0, 0.03, 0.0).unwrap();
        let arrival = probe.servo.last_state().unwrap().tick;
        let mut arm = arm_with(CycleKind::Fast);
        arm.servo.link_mut().object_width_m = Some(0.03);
        arm.servo.link_mut().slip_at_tick = Some(arrival - 20);
        let out = arm.grasp(0.55, 0.0, 0.03, 0.0).unwrap();
        assert!(
            matches!(out, GraspOutcome::Done { held: true, .. }),
            "{out:?}"
        );
        let placed = arm.place(1).unwrap();
        assert!(placed.slipped && !placed.placed, "{placed:?}");
    }

    #[test]
    fn grasp_and_place_an_object_without_protective_stop() {
        let mut arm = arm();
        arm.servo.link_mut().object_width_m = Some(0.04);
        let out = arm.grasp(0.5, 0.05, 0.04, 0.3).unwrap();
        let GraspOutcome::Done {
            contact,
            held,
            protective_stop,
            pose,
            ..
        } = out
        else {
            panic!("{out:?}")
        };
        assert!(contact && held && !protective_stop);
        assert!((pose.position_m[2] - 0.01).abs() < 1e-9, "3 cm below 4 cm");
        let placed = arm.place(0).unwrap();
        assert!(placed.placed && !placed.slipped && !placed.protective_stop);
        let s = *arm.servo.last_state().unwrap();
        assert_eq!(s.protective_stop, 0);
        for (a, b) in s.joint_positions_rad.iter().zip(&arm.cfg.home) {
            assert!((a - b).abs() < 1e-9);
        }
        // The gripper's lowest point over the whole grasp: never below the table.
        let kin = &arm.planner.kin;
        let lowest = arm
            .servo
            .link()
            .commands
            .iter()
            .map(|c| kin.fk(&c.joint_positions_rad).translation.z)
            .fold(f64::INFINITY, f64::min);
        assert!(lowest >= arm.cfg.table_height_m + arm.cfg.table_clearance_m - 1e-9);
        assert!(arm.motion_time_s > 2.0 && arm.motion_time_s < 10.0);
    }

    #[test]
    fn empty_grasp_is_not_held_and_has_no_contact() {
        let mut arm = arm();
        let out = arm.grasp(0.45, -0.1, 0.0, 1.0).unwrap();
        let GraspOutcome::Done {
            contact,
            held,
            pose,
            ..
        } = out
        else {
            panic!("{out:?}")
        };
        assert!(!contact && !held);
        assert!(pose.position_m[2] >= arm.cfg.table_clearance_m - 1e-12);
        assert!(arm.retreat().unwrap());
    }

    #[test]
    fn out_of_workspace_target_is_invalid_without_moving() {
        let mut arm = arm();
        let out = arm.grasp(0.1, 0.0, 0.02, 0.0).unwrap();
        assert!(matches!(
            out,
            GraspOutcome::Invalid(InvalidAction::OutsideWorkspace(..))
        ));
        let out = arm.grasp(f64::NAN, 0.0, 0.02, 0.0).unwrap();
        assert!(matches!(out, GraspOutcome::Invalid(_)));
        // A NaN surface is refused, not clamped to the table clearance.
        let out = arm.grasp(0.5, 0.0, f64::NAN, 0.0).unwrap();
        assert!(matches!(
            out,
            GraspOutcome::Invalid(InvalidAction::NotFinite)
        ));
        // A workspace that reaches beyond the arm: unreachable, refused.
        arm.cfg.workspace.x_max_m = 3.0;
        let out = arm.grasp(1.5, 0.0, 0.02, 0.0).unwrap();
        assert!(
            matches!(
                out,
                GraspOutcome::Invalid(InvalidAction::Unreachable { .. })
            ),
            "{out:?}"
        );
        assert!(arm.servo.link_mut().commands.is_empty());
    }
}
