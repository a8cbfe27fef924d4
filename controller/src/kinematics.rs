//! UR5 / UR5e forward and closed-form inverse kinematics (standard DH, Hawkins 2013).
//!
//! Frames and conventions (matched with sim-server's arm model):
//! * The robot base frame is the world frame (z up).
//! * The flange frame is DH frame 6. The **tool frame** sits `tool_length_m` further along the
//!   flange z axis, at the centre between the finger tips; its axes are the flange's.
//! * Tool z = flange z points out of the flange (straight down in a top-down grasp); the
//!   fingers close along tool x = flange x.
//! * A top-down [`GraspPose`] with yaw ψ has tool x = (cos ψ, sin ψ, 0) (the closing axis of
//!   `ipc_types::closing_axis`), tool z = (0, 0, −1), tool y = z × x = (sin ψ, −cos ψ, 0).

use nalgebra::{Isometry3, Matrix3, Matrix4, Rotation3, Translation3, UnitQuaternion, Vector3};

use ipc_types::config::{RobotConfig, RobotModel};
use ipc_types::robot_model::DhTable;

/// Joint configuration (rad).
pub type Joints = [f64; 6];

/// Standard DH parameters of a six-joint UR arm.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct DhParams {
    pub d1: f64,
    pub a2: f64,
    pub a3: f64,
    pub d4: f64,
    pub d5: f64,
    pub d6: f64,
}

impl DhParams {
    /// The closed-form solver's view of the shared table ([`ipc_types::robot_model`], the one
    /// the simulator moves the links with).
    pub const fn from_table(t: &DhTable) -> DhParams {
        DhParams {
            d1: t.d[0],
            a2: t.a[1],
            a3: t.a[2],
            d4: t.d[3],
            d5: t.d[4],
            d6: t.d[5],
        }
    }

    /// UR5 CB3.
    pub const UR5: DhParams = DhParams::from_table(&ipc_types::robot_model::UR5);
    /// UR5e.
    pub const UR5E: DhParams = DhParams::from_table(&ipc_types::robot_model::UR5E);

    pub fn for_model(model: RobotModel) -> DhParams {
        DhParams::from_table(&ipc_types::robot_model::dh_table(model))
    }

    /// (d, a, α) of joint i (0-based).
    fn row(&self, i: usize) -> (f64, f64, f64) {
        use std::f64::consts::FRAC_PI_2;
        match i {
            0 => (self.d1, 0.0, FRAC_PI_2),
            1 => (0.0, self.a2, 0.0),
            2 => (0.0, self.a3, 0.0),
            3 => (self.d4, 0.0, FRAC_PI_2),
            4 => (self.d5, 0.0, -FRAC_PI_2),
            _ => (self.d6, 0.0, 0.0),
        }
    }
}

/// The DH link transform `Rz(θ) Tz(d) Tx(a) Rx(α)`.
fn dh(theta: f64, d: f64, a: f64, alpha: f64) -> Matrix4<f64> {
    let (st, ct) = theta.sin_cos();
    let (sa, ca) = alpha.sin_cos();
    Matrix4::new(
        ct,
        -st * ca,
        st * sa,
        a * ct,
        st,
        ct * ca,
        -ct * sa,
        a * st,
        0.0,
        sa,
        ca,
        d,
        0.0,
        0.0,
        0.0,
        1.0,
    )
}

/// Inverse of a rigid 4 × 4 transform.
fn rigid_inv(m: &Matrix4<f64>) -> Matrix4<f64> {
    let r: Matrix3<f64> = m.fixed_view::<3, 3>(0, 0).transpose();
    let t = -(r * m.fixed_view::<3, 1>(0, 3));
    let mut out = Matrix4::identity();
    out.fixed_view_mut::<3, 3>(0, 0).copy_from(&r);
    out.fixed_view_mut::<3, 1>(0, 3).copy_from(&t);
    out
}

fn to_isometry(m: &Matrix4<f64>) -> Isometry3<f64> {
    let r = Rotation3::from_matrix_unchecked(m.fixed_view::<3, 3>(0, 0).into_owned());
    Isometry3::from_parts(
        Translation3::new(m[(0, 3)], m[(1, 3)], m[(2, 3)]),
        UnitQuaternion::from_rotation_matrix(&r),
    )
}

fn wrap_pi(a: f64) -> f64 {
    let w = (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
    if w.is_finite() {
        w
    } else {
        0.0
    }
}

/// Why no joint configuration was found for a pose.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum IkError {
    #[error("pose is out of reach (no inverse-kinematics solution)")]
    Unreachable,
    #[error("every solution violates the joint limits")]
    JointLimits,
    #[error("every solution within limits needs a wrist flip or passes a wrist singularity")]
    WristFlip,
    #[error(
        "every solution puts the elbow or wrist below the minimum link height above the table"
    )]
    LinksTooLow,
}

/// Lowest the elbow and wrist joint origins may be above the table (m): the elbow-down
/// solutions of a low, far grasp drive the upper arm into the table (its radius is ≈ 5 cm).
pub const MIN_LINK_ORIGIN_HEIGHT_M: f64 = 0.12;

/// A top-down tool pose: tool-frame origin (centre between the finger tips) and yaw.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GraspPose {
    pub position_m: [f64; 3],
    pub yaw_rad: f64,
}

impl GraspPose {
    pub fn new(x: f64, y: f64, z: f64, yaw_rad: f64) -> Self {
        Self {
            position_m: [x, y, z],
            yaw_rad,
        }
    }

    /// The tool pose in the world frame.
    pub fn isometry(&self) -> Isometry3<f64> {
        let (s, c) = self.yaw_rad.sin_cos();
        let r = Matrix3::new(c, s, 0.0, s, -c, 0.0, 0.0, 0.0, -1.0);
        let [x, y, z] = self.position_m;
        Isometry3::from_parts(
            Translation3::new(x, y, z),
            UnitQuaternion::from_rotation_matrix(&Rotation3::from_matrix_unchecked(r)),
        )
    }

    /// The yaw of a tool pose whose z axis points down (atan2 of its x axis).
    pub fn yaw_of(tool: &Isometry3<f64>) -> f64 {
        let x = tool.rotation * Vector3::x();
        x.y.atan2(x.x)
    }
}

/// UR arm kinematics with a tool offset and joint limits.
#[derive(Debug, Clone, PartialEq)]
pub struct Kinematics {
    pub dh: DhParams,
    /// Flange → tool-centre distance along flange z (m).
    pub tool_length_m: f64,
    pub joint_min_rad: Joints,
    pub joint_max_rad: Joints,
}

/// |sin θ5| below this is a wrist singularity the per-tick IK refuses to pass.
const WRIST_SINGULAR_SIN: f64 = 0.05;

impl Kinematics {
    pub fn new(dh: DhParams, tool_length_m: f64) -> Self {
        use std::f64::consts::TAU;
        Self {
            dh,
            tool_length_m,
            joint_min_rad: [-TAU; 6],
            joint_max_rad: [TAU; 6],
        }
    }

    pub fn from_config(robot: &RobotConfig) -> Self {
        Self {
            dh: DhParams::for_model(robot.model),
            tool_length_m: robot.tool_length_m,
            joint_min_rad: robot.joint_position_min_rad,
            joint_max_rad: robot.joint_position_max_rad,
        }
    }

    /// DH frames 1–6 in the base frame, one after the other (each the previous times one DH
    /// transform), lazily: callers that need only the first few stop early.
    fn frames<'a>(&'a self, q: &'a Joints) -> impl Iterator<Item = Matrix4<f64>> + 'a {
        q.iter()
            .enumerate()
            .scan(Matrix4::identity(), |t, (i, qi)| {
                let (d, a, alpha) = self.dh.row(i);
                *t *= dh(*qi, d, a, alpha);
                Some(*t)
            })
    }

    /// Flange (DH frame 6) pose in the base frame, as a 4 × 4 matrix.
    pub fn flange_matrix(&self, q: &Joints) -> Matrix4<f64> {
        self.frames(q).last().unwrap_or_else(Matrix4::identity)
    }

    /// The origins of the base and of DH frames 1–6 in the base frame (m): the arm's stick
    /// figure, for drawing it and for checking a swept path.
    pub fn frame_origins_m(&self, q: &Joints) -> [[f64; 3]; 7] {
        let mut out = [[0.0; 3]; 7];
        for (o, t) in out[1..].iter_mut().zip(self.frames(q)) {
            *o = [t[(0, 3)], t[(1, 3)], t[(2, 3)]];
        }
        out
    }

    /// Height (world z, m) of the lowest of the elbow, wrist 1 and wrist 2 joint origins
    /// (DH frames 2–4).
    pub fn lowest_link_origin_z(&self, q: &Joints) -> f64 {
        // Only the chain's z row is needed, and row 2 of T·A is (row 2 of T)·A: a quarter of
        // the full products (this runs for every IK candidate).
        let mut z_row = nalgebra::RowVector4::new(0.0, 0.0, 1.0, 0.0);
        let mut lowest = f64::INFINITY;
        for (i, qi) in q.iter().enumerate().take(4) {
            let (d, a, alpha) = self.dh.row(i);
            z_row *= dh(*qi, d, a, alpha);
            if i >= 1 {
                lowest = lowest.min(z_row[3]);
            }
        }
        lowest
    }

    /// Flange pose in the base frame.
    pub fn fk_flange(&self, q: &Joints) -> Isometry3<f64> {
        to_isometry(&self.flange_matrix(q))
    }

    /// Tool-centre pose (between the finger tips) in the base frame.
    pub fn fk(&self, q: &Joints) -> Isometry3<f64> {
        self.fk_flange(q) * Translation3::new(0.0, 0.0, self.tool_length_m)
    }

    /// Every closed-form solution (≤ 8, each joint wrapped to (−π, π]) for a tool pose.
    pub fn ik_all(&self, tool: &Isometry3<f64>) -> Vec<Joints> {
        let flange = tool * Translation3::new(0.0, 0.0, -self.tool_length_m);
        self.ik_flange(&flange.to_homogeneous())
    }

    /// Hawkins' closed form for a flange pose `t06`.
    pub fn ik_flange(&self, t06: &Matrix4<f64>) -> Vec<Joints> {
        let DhParams {
            d1: _,
            a2,
            a3,
            d4,
            d5: _,
            d6,
        } = self.dh;
        let mut out = Vec::with_capacity(8);
        if t06.iter().any(|v| !v.is_finite()) {
            return out;
        }
        let p06 = Vector3::new(t06[(0, 3)], t06[(1, 3)], t06[(2, 3)]);
        let z6 = Vector3::new(t06[(0, 2)], t06[(1, 2)], t06[(2, 2)]);
        let p05 = p06 - d6 * z6;
        let r05 = p05.x.hypot(p05.y);
        if r05 < d4.abs() {
            return out;
        }
        let psi = p05.y.atan2(p05.x);
        let phi = (d4 / r05).clamp(-1.0, 1.0).acos();
        for t1 in [psi + phi, psi - phi] {
            let t1 = t1 + std::f64::consts::FRAC_PI_2;
            let (s1, c1) = t1.sin_cos();
            let c5 = (p06.x * s1 - p06.y * c1 - d4) / d6;
            if c5.abs() > 1.0 + 1e-12 {
                continue;
            }
            let a5 = c5.clamp(-1.0, 1.0).acos();
            for t5 in [a5, -a5] {
                let s5 = t5.sin();
                // x and y axes of the base frame seen from frame 6 (rows of R06).
                let (x60x, x60y) = (t06[(0, 0)], t06[(0, 1)]);
                let (y60x, y60y) = (t06[(1, 0)], t06[(1, 1)]);
                let t6 = if s5.abs() < 1e-10 {
                    0.0
                } else {
                    ((-x60y * s1 + y60y * c1) / s5).atan2((x60x * s1 - y60x * c1) / s5)
                };
                let (d_1, a_1, al_1) = self.dh.row(0);
                let (d_5, a_5, al_5) = self.dh.row(4);
                let (d_6, a_6, al_6) = self.dh.row(5);
                let t01 = dh(t1, d_1, a_1, al_1);
                let t45 = dh(t5, d_5, a_5, al_5);
                let t56 = dh(t6, d_6, a_6, al_6);
                let t14 = rigid_inv(&t01) * t06 * rigid_inv(&(t45 * t56));
                // Joints 2–4 turn about z1: the planar arm lies in the x1–y1 plane.
                let (px, py) = (t14[(0, 3)], t14[(1, 3)]);
                let p13 = px.hypot(py);
                let c3 = (p13 * p13 - a2 * a2 - a3 * a3) / (2.0 * a2 * a3);
                if c3.abs() > 1.0 + 1e-12 {
                    continue;
                }
                let a3ang = c3.clamp(-1.0, 1.0).acos();
                for t3 in [a3ang, -a3ang] {
                    let t2 = py.atan2(px) - (a3 * t3.sin()).atan2(a2 + a3 * t3.cos());
                    let (d_2, a_2, al_2) = self.dh.row(1);
                    let (d_3, a_3, al_3) = self.dh.row(2);
                    let t13 = dh(t2, d_2, a_2, al_2) * dh(t3, d_3, a_3, al_3);
                    let t34 = rigid_inv(&t13) * t14;
                    let t4 = t34[(1, 0)].atan2(t34[(0, 0)]);
                    out.push([
                        wrap_pi(t1),
                        wrap_pi(t2),
                        wrap_pi(t3),
                        wrap_pi(t4),
                        wrap_pi(t5),
                        wrap_pi(t6),
                    ]);
                }
            }
        }
        out
    }

    /// The solution nearest `current` (each joint shifted by multiples of 2π to the value
    /// nearest the current one), within the joint limits, with θ5 on the same side of zero as
    /// the current configuration (no wrist flip) and away from the wrist singularity.
    pub fn ik_nearest(&self, tool: &Isometry3<f64>, current: &Joints) -> Result<Joints, IkError> {
        let solutions = self.ik_all(tool);
        if solutions.is_empty() {
            return Err(IkError::Unreachable);
        }
        let mut best: Option<(f64, Joints)> = None;
        let mut any_in_limits = false;
        let mut any_high_enough = false;
        let cur_s5 = current[4].sin();
        for sol in solutions {
            let Some(q) = self.nearest_equivalent(&sol, current) else {
                continue;
            };
            any_in_limits = true;
            if self.lowest_link_origin_z(&q) < MIN_LINK_ORIGIN_HEIGHT_M {
                continue;
            }
            any_high_enough = true;
            let s5 = q[4].sin();
            if s5.abs() < WRIST_SINGULAR_SIN {
                continue;
            }
            if cur_s5.abs() >= WRIST_SINGULAR_SIN && s5.signum() != cur_s5.signum() {
                continue;
            }
            let dist: f64 = q.iter().zip(current).map(|(a, b)| (a - b) * (a - b)).sum();
            if best.is_none_or(|(d, _)| dist < d) {
                best = Some((dist, q));
            }
        }
        match best {
            Some((_, q)) => Ok(q),
            None if any_high_enough => Err(IkError::WristFlip),
            None if any_in_limits => Err(IkError::LinksTooLow),
            None => Err(IkError::JointLimits),
        }
    }

    /// `sol` with each joint moved by multiples of 2π to be nearest `current`, inside limits.
    fn nearest_equivalent(&self, sol: &Joints, current: &Joints) -> Option<Joints> {
        use std::f64::consts::TAU;
        let mut q = [0.0; 6];
        for i in 0..6 {
            let base = sol[i] + ((current[i] - sol[i]) / TAU).round() * TAU;
            let mut chosen = None;
            for cand in [base, base - TAU, base + TAU] {
                if cand >= self.joint_min_rad[i] - 1e-9 && cand <= self.joint_max_rad[i] + 1e-9 {
                    let better = chosen
                        .is_none_or(|c: f64| (cand - current[i]).abs() < (c - current[i]).abs());
                    if better {
                        chosen = Some(cand);
                    }
                }
            }
            q[i] = chosen?;
        }
        Some(q)
    }

    /// Whether a configuration lies within the joint limits.
    pub fn within_limits(&self, q: &Joints) -> bool {
        (0..6).all(|i| q[i] >= self.joint_min_rad[i] - 1e-9 && q[i] <= self.joint_max_rad[i] + 1e-9)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// `n` configurations, each joint uniform in [−π, π), the same ones for the same seed.
    fn random_configs(seed: u64, n: usize) -> impl Iterator<Item = Joints> {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        (0..n).map(move |_| {
            let mut q = [0.0; 6];
            for v in &mut q {
                *v = rng.random_range(-std::f64::consts::PI..std::f64::consts::PI);
            }
            q
        })
    }

    fn pose_err(a: &Isometry3<f64>, b: &Isometry3<f64>) -> (f64, f64) {
        (
            (a.translation.vector - b.translation.vector).norm(),
            a.rotation.angle_to(&b.rotation),
        )
    }

    #[test]
    fn round_trip_over_random_configurations() {
        for dh in [DhParams::UR5, DhParams::UR5E] {
            let kin = Kinematics::new(dh, 0.16);
            let mut checked = 0;
            for q in random_configs(3, 5000) {
                if q[4].sin().abs() < 1e-3 {
                    continue;
                }
                let pose = kin.fk(&q);
                let sols = kin.ik_all(&pose);
                assert!(!sols.is_empty() && sols.len() <= 8, "{q:?}: {}", sols.len());
                // Every solution reproduces the pose, and one of them is the original.
                let mut found = false;
                for s in &sols {
                    let (dp, dr) = pose_err(&kin.fk(s), &pose);
                    assert!(dp < 1e-9 && dr < 1e-7, "{q:?} -> {s:?}: {dp} m {dr} rad");
                    let same = s.iter().zip(&q).all(|(a, b)| wrap_pi(a - b).abs() < 1e-6);
                    found |= same;
                }
                assert!(found, "original configuration {q:?} not among {sols:?}");
                checked += 1;
            }
            assert!(checked > 4900);
        }
    }

    #[test]
    fn frame_origins_end_at_the_flange_and_agree_with_the_lowest_link() {
        let kin = Kinematics::new(DhParams::UR5, 0.16);
        for q in random_configs(9, 200) {
            let o = kin.frame_origins_m(&q);
            assert_eq!(o[0], [0.0; 3]);
            let flange = kin.fk_flange(&q).translation.vector;
            for i in 0..3 {
                assert!((o[6][i] - flange[i]).abs() < 1e-12);
            }
            let lowest = o[2][2].min(o[3][2]).min(o[4][2]);
            assert!((lowest - kin.lowest_link_origin_z(&q)).abs() < 1e-12);
        }
    }

    #[test]
    fn nearest_solution_is_the_current_one_when_it_matches() {
        let kin = Kinematics::new(DhParams::UR5, 0.16);
        for q in random_configs(5, 500) {
            if q[4].sin().abs() < 0.1 || kin.lowest_link_origin_z(&q) < MIN_LINK_ORIGIN_HEIGHT_M {
                continue;
            }
            let got = kin.ik_nearest(&kin.fk(&q), &q).unwrap();
            for i in 0..6 {
                assert!((got[i] - q[i]).abs() < 1e-6, "{q:?} -> {got:?}");
            }
        }
    }

    #[test]
    fn far_low_grasps_keep_the_elbow_up_and_off_the_table() {
        let kin = Kinematics::new(DhParams::UR5, 0.145);
        use std::f64::consts::FRAC_PI_2;
        let home = [0.0, -FRAC_PI_2, FRAC_PI_2, -FRAC_PI_2, -FRAC_PI_2, 0.0];
        for (x, y) in [(0.72, 0.0), (0.72, 0.22), (0.28, -0.22), (0.5, 0.0)] {
            let pose = GraspPose::new(x, y, 0.01, 0.3).isometry();
            let q = kin.ik_nearest(&pose, &home).unwrap();
            assert!(
                kin.lowest_link_origin_z(&q) >= MIN_LINK_ORIGIN_HEIGHT_M,
                "({x}, {y}): {q:?}"
            );
            let (e, _) = pose_err(&kin.fk(&q), &pose);
            assert!(e < 1e-9);
        }
    }

    #[test]
    fn unreachable_pose_has_no_solution() {
        let kin = Kinematics::new(DhParams::UR5, 0.16);
        for p in [[1.5, 0.0, 0.2], [0.0, 0.0, 1.5], [0.7, 0.7, 0.3]] {
            let pose = GraspPose::new(p[0], p[1], p[2], 0.3).isometry();
            assert!(kin.ik_all(&pose).is_empty(), "{p:?}");
            assert_eq!(kin.ik_nearest(&pose, &[0.0; 6]), Err(IkError::Unreachable));
        }
        let nan = GraspPose::new(f64::NAN, 0.0, 0.2, 0.0).isometry();
        assert!(kin.ik_all(&nan).is_empty());
    }

    #[test]
    fn home_points_the_tool_down_and_grasp_poses_are_top_down() {
        let cfg = RobotConfig::default();
        let kin = Kinematics::from_config(&cfg);
        let home = kin.fk(&cfg.home_joint_positions_rad);
        let z = home.rotation * Vector3::z();
        assert!((z - Vector3::new(0.0, 0.0, -1.0)).norm() < 1e-9, "{z:?}");
        // A top-down grasp over the workspace, solved from home without a wrist flip.
        for yaw in [0.0, 0.7, 1.5, 2.9, -1.2] {
            let g = GraspPose::new(0.5, 0.1, 0.05, yaw);
            let q = kin
                .ik_nearest(&g.isometry(), &cfg.home_joint_positions_rad)
                .unwrap();
            let got = kin.fk(&q);
            assert!((got.translation.vector - Vector3::new(0.5, 0.1, 0.05)).norm() < 1e-9);
            let x = got.rotation * Vector3::x();
            assert!((x - Vector3::new(yaw.cos(), yaw.sin(), 0.0)).norm() < 1e-9);
            assert!((GraspPose::yaw_of(&got) - yaw).abs() < 1e-9);
            assert!(q[4].sin() < 0.0, "same wrist side as home");
        }
    }

    #[test]
    fn yaw_matches_sim_server_convention() {
        // sim-server/src/fk.rs: on the pointing-down family yaw = q1 − q6 + π/2.
        let cfg = RobotConfig::default();
        let kin = Kinematics::from_config(&cfg);
        for (q1, q6) in [(0.0, 0.0), (0.3, -0.4), (-0.7, 1.1)] {
            let mut q = cfg.home_joint_positions_rad;
            q[0] = q1;
            q[5] = q6;
            let yaw = GraspPose::yaw_of(&kin.fk(&q));
            let want = q1 - q6 + std::f64::consts::FRAC_PI_2;
            assert!(wrap_pi(yaw - want).abs() < 1e-9, "{yaw} vs {want}");
        }
    }

    #[test]
    fn joint_limits_are_respected() {
        let mut kin = Kinematics::new(DhParams::UR5, 0.16);
        let home = RobotConfig::default().home_joint_positions_rad;
        // Forbid the base angles every solution here needs (near 0 and near π).
        kin.joint_min_rad[0] = 0.5;
        kin.joint_max_rad[0] = 1.5;
        let pose = GraspPose::new(0.5, 0.0, 0.1, 0.0).isometry();
        assert!(kin.ik_nearest(&pose, &home).is_err());
        let free = Kinematics::new(DhParams::UR5, 0.16);
        assert!(free.ik_nearest(&pose, &home).is_ok());
    }
}
