//! The arm's kinematic parameters: the one table both the simulator (which moves the arm's
//! links) and the controller (which plans and solves IK) read, so the two cannot disagree.
//! The tool length lives in the config (`robot.tool_length_m`) for the same reason.

use crate::config::RobotModel;

/// Standard DH parameters `(d, a, α)` per joint (m, m, rad), joint 1 first.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhTable {
    pub d: [f64; 6],
    pub a: [f64; 6],
    pub alpha: [f64; 6],
}

const HALF_PI: f64 = std::f64::consts::FRAC_PI_2;

/// UR5 (CB3), Universal Robots' published DH parameters.
pub const UR5: DhTable = DhTable {
    d: [0.089159, 0.0, 0.0, 0.10915, 0.09465, 0.0823],
    a: [0.0, -0.425, -0.39225, 0.0, 0.0, 0.0],
    alpha: [HALF_PI, 0.0, 0.0, HALF_PI, -HALF_PI, 0.0],
};

/// UR5e.
pub const UR5E: DhTable = DhTable {
    d: [0.1625, 0.0, 0.0, 0.1333, 0.0997, 0.0996],
    a: [0.0, -0.425, -0.3922, 0.0, 0.0, 0.0],
    alpha: [HALF_PI, 0.0, 0.0, HALF_PI, -HALF_PI, 0.0],
};

/// The table of a configured robot model.
pub const fn dh_table(model: RobotModel) -> DhTable {
    match model {
        RobotModel::Ur5 => UR5,
        RobotModel::Ur5e => UR5E,
    }
}
