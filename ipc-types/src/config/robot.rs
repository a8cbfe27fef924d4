//! `[robot]`: the arm and gripper, and the limits the robot itself enforces.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum RobotModel {
    Ur5,
    Ur5e,
}

/// Limits the robot itself enforces (protective stop beyond them); the controller plans to
/// `controller.planning_fraction` of them.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    pub model: RobotModel,
    pub joint_position_min_rad: [f64; 6],
    pub joint_position_max_rad: [f64; 6],
    pub joint_velocity_limit_rad_s: f64,
    pub joint_acceleration_limit_rad_s2: f64,
    pub joint_jerk_limit_rad_s3: f64,
    /// Home pose, out of the camera's view.
    pub home_joint_positions_rad: [f64; 6],
    /// Contact force (N) of an arm link or finger on the table or bin that triggers protective stop.
    pub collision_force_limit_n: f64,
    /// Also protective-stop when a finger or link presses a *block* above
    /// `collision_force_limit_n`, as a real UR would (on by default since 2026-12-20, with
    /// the controller's guarded moves, `controller.guard_force_n`, stopping well before it;
    /// off: the arm presses blocks with unbounded force, as the figures before then were
    /// measured: README, "Motion safety").
    pub stop_on_object_force: bool,
    /// Finger stroke: fully open distance between the pads (m).
    pub gripper_max_width_m: f64,
    /// Default squeeze force per finger (N).
    pub gripper_force_n: f64,
    /// Each finger's thickness along the closing axis, outward from its pad (m).
    pub gripper_finger_thickness_m: f64,
    /// Each finger's width across the closing axis (m).
    pub gripper_finger_width_m: f64,
    /// Flange → tool point distance along the flange z axis (m). The tool point is the centre
    /// between the fingertips; the tool frame is the flange frame (DH frame 6) moved by this
    /// along its z, and the fingers close along its x (sim-server's `fk` module documents it).
    pub tool_length_m: f64,
    /// Flange → bottom of the gripper's palm along the flange z axis (m): the fingers are the
    /// `tool_length_m − gripper_palm_height_m` below it. The simulator builds the palm from
    /// this; the controller's guarded descent watches for it.
    pub gripper_palm_height_m: f64,
    /// The palm seen from above (m): its length along the closing axis and its width across.
    pub gripper_palm_size_m: [f64; 2],
}

impl Default for RobotConfig {
    fn default() -> Self {
        use std::f64::consts::PI;
        Self {
            model: RobotModel::Ur5,
            joint_position_min_rad: [-2.0 * PI; 6],
            joint_position_max_rad: [2.0 * PI; 6],
            joint_velocity_limit_rad_s: PI,
            joint_acceleration_limit_rad_s2: 5.0,
            joint_jerk_limit_rad_s3: 50.0,
            home_joint_positions_rad: [0.0, -PI / 2.0, PI / 2.0, -PI / 2.0, -PI / 2.0, 0.0],
            collision_force_limit_n: 150.0,
            stop_on_object_force: true,
            gripper_max_width_m: 0.085,
            gripper_force_n: 20.0,
            gripper_finger_thickness_m: 0.012,
            gripper_finger_width_m: 0.022,
            tool_length_m: 0.145,
            gripper_palm_height_m: 0.09,
            gripper_palm_size_m: [0.12, 0.06],
        }
    }
}

impl Section for RobotConfig {
    fn validate(&self, v: &mut Validator) {
        v.positive(
            "robot.joint_velocity_limit_rad_s",
            self.joint_velocity_limit_rad_s,
        );
        v.positive(
            "robot.joint_acceleration_limit_rad_s2",
            self.joint_acceleration_limit_rad_s2,
        );
        v.positive(
            "robot.joint_jerk_limit_rad_s3",
            self.joint_jerk_limit_rad_s3,
        );
        v.positive(
            "robot.collision_force_limit_n",
            self.collision_force_limit_n,
        );
        v.positive("robot.gripper_force_n", self.gripper_force_n);
        // The simulator's finger has a 3 mm pad inside its thickness.
        v.require(
            self.gripper_finger_thickness_m > 0.004 && self.gripper_finger_thickness_m <= 0.05,
            "robot.gripper_finger_thickness_m",
            self.gripper_finger_thickness_m,
            "a thickness in (0.004, 0.05] m",
        );
        v.require(
            self.gripper_finger_width_m > 0.0 && self.gripper_finger_width_m <= 0.1,
            "robot.gripper_finger_width_m",
            self.gripper_finger_width_m,
            "a width in (0, 0.1] m",
        );
        v.require(
            self.gripper_max_width_m > 0.0 && self.gripper_max_width_m <= 0.2,
            "robot.gripper_max_width_m",
            self.gripper_max_width_m,
            "a width in (0, 0.2] m",
        );
        v.require(
            self.joint_position_min_rad
                .iter()
                .zip(&self.joint_position_max_rad)
                .all(|(min, max)| min < max),
            "robot.joint_position_min_rad",
            format!("{:?}", self.joint_position_min_rad),
            "each below its joint_position_max_rad",
        );
        v.positive("robot.tool_length_m", self.tool_length_m);
        v.require(
            self.gripper_palm_height_m > 0.0
                && self.gripper_palm_height_m + 0.02 <= self.tool_length_m,
            "robot.gripper_palm_height_m",
            self.gripper_palm_height_m,
            "a height above 0 and at least 2 cm below robot.tool_length_m (the fingers)",
        );
        v.require(
            self.gripper_palm_size_m
                .iter()
                .all(|s| s.is_finite() && *s > 0.0 && *s <= 0.5),
            "robot.gripper_palm_size_m",
            format!("{:?}", self.gripper_palm_size_m),
            "a length and a width in (0, 0.5] m",
        );
    }
}
