//! UR5 forward kinematics (standard DH) and the gripper's tool frame.
//!
//! # Frames
//! * World = robot base frame (DH frame 0), z up; the base stands on the table top (z = 0).
//! * Flange = DH frame 6. The gripper is mounted on it without rotation: the **tool frame** is
//!   the flange frame translated by `robot.tool_length_m` (config) along the flange z axis.
//!   The DH table is [`ipc_types::robot_model`]'s, the one the controller plans with.
//!   The tool point is the centre between the two fingertips.
//! * The fingers close along the **tool x axis** (= flange x axis); tool z is the approach
//!   direction (from the flange toward the fingertips).
//!
//! # Gripper yaw and joint 6
//! For a gripper pointing straight down (tool z = world −z) the gripper yaw is the angle of
//! the closing axis (tool x) in the world x–y plane: `yaw = atan2(x_tool.y, x_tool.x)`, the
//! convention of `ipc_types::closing_axis` (yaw 0 → fingers close along world x). A parallel
//! jaw is symmetric, so yaw and yaw + π are the same grasp.
//!
//! On the pointing-down family of the UR5 (q5 = −π/2 and q2 + q3 + q4 = −π/2, i.e. the
//! wrist-3 axis vertical), tool x works out to (−sin(q1 − q6), cos(q1 − q6), 0), hence
//!
//! ```text
//! yaw = q1 − q6 + π/2        q6 = q1 + π/2 − yaw        (mod π for the symmetric jaw)
//! ```
//!
//! At the home pose (q1 = 0, q6 = 0) the fingers close along world y (yaw π/2); yaw 0 needs
//! q6 = q1 + π/2. Verified by `yaw_is_q1_minus_q6_plus_half_pi`.

use nalgebra::{Isometry3, Matrix4, Point3, Rotation3, Translation3, UnitQuaternion, Vector3};

pub use ipc_types::robot_model::DhTable as DhParams;

/// Forward kinematics over a DH table.
pub trait DhFrames {
    /// One DH transform `Rz(θ) Tz(d) Tx(a) Rx(α)`.
    fn link_transform(&self, i: usize, theta: f64) -> Isometry3<f64>;
    /// World poses of DH frames 1..=6 (index 5 is the flange).
    fn frames(&self, q: &[f64; 6]) -> [Isometry3<f64>; 6];
    /// The origin of frame i−1 expressed in frame i (constant: independent of θi).
    fn parent_origin_in_frame(&self, i: usize) -> Point3<f64>;
    /// World pose of the flange.
    fn flange(&self, q: &[f64; 6]) -> Isometry3<f64> {
        self.frames(q)[5]
    }
}

impl DhFrames for DhParams {
    fn link_transform(&self, i: usize, theta: f64) -> Isometry3<f64> {
        let rz = UnitQuaternion::from_axis_angle(&Vector3::z_axis(), theta);
        let rx = UnitQuaternion::from_axis_angle(&Vector3::x_axis(), self.alpha[i]);
        Isometry3::from_parts(Translation3::identity(), rz)
            * Isometry3::translation(self.a[i], 0.0, self.d[i])
            * Isometry3::from_parts(Translation3::identity(), rx)
    }

    fn frames(&self, q: &[f64; 6]) -> [Isometry3<f64>; 6] {
        let mut out = [Isometry3::identity(); 6];
        let mut t = Isometry3::identity();
        for i in 0..6 {
            t *= self.link_transform(i, q[i]);
            out[i] = t;
        }
        out
    }

    fn parent_origin_in_frame(&self, i: usize) -> Point3<f64> {
        let rx = Rotation3::from_axis_angle(&Vector3::x_axis(), -self.alpha[i]);
        rx * Point3::new(-self.a[i], 0.0, -self.d[i])
    }
}

/// World pose of the tool frame for a flange pose and tool length.
pub fn tool_from_flange(flange: &Isometry3<f64>, tool_length_m: f64) -> Isometry3<f64> {
    flange * Isometry3::translation(0.0, 0.0, tool_length_m)
}

/// Gripper yaw (rad, in (−π, π]) of a tool pose: the angle of its closing axis (tool x)
/// projected on the world x–y plane.
pub fn gripper_yaw(tool: &Isometry3<f64>) -> f64 {
    let x = tool.rotation * Vector3::x();
    x.y.atan2(x.x)
}

/// A pose as a row-major 4 × 4 matrix.
pub fn to_row_major(pose: &Isometry3<f64>) -> [f64; 16] {
    let m: Matrix4<f64> = pose.to_homogeneous();
    let mut out = [0.0; 16];
    for r in 0..4 {
        for c in 0..4 {
            out[r * 4 + c] = m[(r, c)];
        }
    }
    out
}

/// Tool pose pointing straight down (tool z = world −z) at `(x, y, z)` with the fingers
/// closing along yaw `yaw` (rad), per `ipc_types::closing_axis`.
pub fn tool_pose_down(x: f64, y: f64, z: f64, yaw: f64) -> Isometry3<f64> {
    let (s, c) = yaw.sin_cos();
    let m = nalgebra::Matrix3::new(c, s, 0.0, s, -c, 0.0, 0.0, 0.0, -1.0);
    let rot = UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(m));
    Isometry3::from_parts(Translation3::new(x, y, z), rot)
}

/// Numerical inverse kinematics near `seed` (damped Gauss–Newton on the tool pose): for tests,
/// benches and scene tooling. The controller has its own closed-form solver.
pub fn ik_near(
    dh: &DhParams,
    tool_length_m: f64,
    target: &Isometry3<f64>,
    seed: [f64; 6],
) -> Option<[f64; 6]> {
    let error = |q: &[f64; 6]| -> nalgebra::Vector6<f64> {
        let t = tool_from_flange(&dh.flange(q), tool_length_m);
        let dp = target.translation.vector - t.translation.vector;
        let dr = (target.rotation * t.rotation.inverse()).scaled_axis();
        nalgebra::Vector6::new(dp.x, dp.y, dp.z, dr.x, dr.y, dr.z)
    };
    let mut q = seed;
    let mut lambda = 1e-3;
    let mut e = error(&q);
    for _ in 0..500 {
        if e.norm() < 1e-10 {
            return Some(q);
        }
        let mut jac = nalgebra::Matrix6::<f64>::zeros();
        for j in 0..6 {
            let mut qp = q;
            qp[j] += 1e-7;
            let col = (e - error(&qp)) / 1e-7;
            jac.set_column(j, &col);
        }
        let jt = jac.transpose();
        let dq = (jt * jac + nalgebra::Matrix6::identity() * lambda)
            .lu()
            .solve(&(jt * e))?;
        let mut trial = q;
        for j in 0..6 {
            trial[j] += dq[j].clamp(-0.3, 0.3);
        }
        let e_trial = error(&trial);
        if e_trial.norm() < e.norm() {
            q = trial;
            e = e_trial;
            lambda = (lambda * 0.3).max(1e-9);
        } else {
            lambda *= 10.0;
        }
    }
    (error(&q).norm() < 1e-8).then_some(q)
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    #[test]
    fn zero_pose_is_stretched_along_minus_x() {
        // At q = 0 the UR5 lies stretched along −x: x = a2 + a3, y = −(d4 + d6), z = d1 − d5.
        let f = ipc_types::robot_model::UR5.flange(&[0.0; 6]);
        let p = f.translation.vector;
        assert!((p.x - (-0.425 - 0.39225)).abs() < 1e-9, "{p}");
        assert!((p.y - (-(0.10915 + 0.0823))).abs() < 1e-9, "{p}");
        assert!((p.z - (0.089159 - 0.09465)).abs() < 1e-9, "{p}");
    }

    #[test]
    fn parent_origin_matches_frames() {
        let q = [0.3, -1.1, 1.4, -0.7, -1.2, 0.5];
        let frames = ipc_types::robot_model::UR5.frames(&q);
        for i in 1..6 {
            let expected = frames[i - 1].translation.vector;
            let got = frames[i] * ipc_types::robot_model::UR5.parent_origin_in_frame(i);
            assert!((got.coords - expected).norm() < 1e-9, "link {i}");
        }
        let got = frames[0] * ipc_types::robot_model::UR5.parent_origin_in_frame(0);
        assert!(got.coords.norm() < 1e-9);
    }

    #[test]
    fn yaw_is_q1_minus_q6_plus_half_pi() {
        for (q1, q6) in [(0.0, 0.0), (0.4, 0.0), (0.0, 0.7), (-0.3, 1.2), (1.0, -0.5)] {
            for (q2, q3) in [(-PI / 2.0, PI / 2.0), (-1.2, 1.8), (-0.8, 1.1)] {
                let q4 = -PI / 2.0 - q2 - q3;
                let q = [q1, q2, q3, q4, -PI / 2.0, q6];
                let tool = tool_from_flange(
                    &ipc_types::robot_model::UR5.flange(&q),
                    ipc_types::config::RobotConfig::default().tool_length_m,
                );
                let z = tool.rotation * Vector3::z();
                assert!(
                    (z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9,
                    "points down"
                );
                let yaw = gripper_yaw(&tool);
                let d = (yaw - (q1 - q6 + PI / 2.0)).rem_euclid(2.0 * PI);
                assert!(
                    d < 1e-9 || (2.0 * PI - d) < 1e-9,
                    "yaw {yaw} q1 {q1} q6 {q6}"
                );
            }
        }
    }

    #[test]
    fn home_points_down_with_yaw_half_pi() {
        let home = ipc_types::config::RobotConfig::default().home_joint_positions_rad;
        let tool = tool_from_flange(
            &ipc_types::robot_model::UR5.flange(&home),
            ipc_types::config::RobotConfig::default().tool_length_m,
        );
        let z = tool.rotation * Vector3::z();
        assert!(z.z < -0.999, "{z}");
        assert!((gripper_yaw(&tool) - PI / 2.0).abs() < 1e-9);
        // yaw 0: fingers close along world x.
        let mut q = home;
        q[5] = q[0] + PI / 2.0;
        let tool = tool_from_flange(
            &ipc_types::robot_model::UR5.flange(&q),
            ipc_types::config::RobotConfig::default().tool_length_m,
        );
        let x = tool.rotation * Vector3::x();
        assert!((x - Vector3::x()).norm() < 1e-9, "{x}");
    }

    #[test]
    fn numeric_ik_round_trips() {
        let home = ipc_types::config::RobotConfig::default().home_joint_positions_rad;
        let target = tool_pose_down(0.5, 0.1, 0.05, 0.4);
        let q = ik_near(
            &ipc_types::robot_model::UR5,
            ipc_types::config::RobotConfig::default().tool_length_m,
            &target,
            home,
        )
        .unwrap();
        let t = tool_from_flange(
            &ipc_types::robot_model::UR5.flange(&q),
            ipc_types::config::RobotConfig::default().tool_length_m,
        );
        assert!((t.translation.vector - target.translation.vector).norm() < 1e-8);
        assert!((gripper_yaw(&t) - 0.4).abs() < 1e-8);
    }
}
