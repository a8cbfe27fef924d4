//! Jerk-limited motions with ruckig, sampled at the servo period.
//!
//! Every motion is planned completely before the robot moves and stored as one joint
//! set-point per servo tick, so that a motion that would leave the limits (or an unreachable
//! pose on the way) is refused without moving:
//! * joint-space moves: one 6-DoF ruckig profile from the current position, velocity and
//!   acceleration to rest at the target;
//! * straight-line Cartesian moves (position + yaw): a 1-D ruckig profile over the path
//!   parameter u ∈ [0, 1], mapped through IK at every servo tick (nearest solution to the
//!   previous tick's). The sampled joint motion is checked against the planning limits and
//!   the profile is slowed down (time-scaled) until it passes.
//!
//! Segments chain: each starts from the last sample (position, velocity, acceleration) of the
//! previous one, so set-points are continuous in position, velocity and acceleration.
//! Intermediate waypoints of ruckig are never used (offline they abort the process).

use ruckig::{ControlInterface, InputParameter, Ruckig, Trajectory};

use crate::kinematics::{GraspPose, IkError, Joints, Kinematics};

/// Per-joint limits (rad/s, rad/s², rad/s³), the same for all joints.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct JointLimits {
    pub velocity: f64,
    pub acceleration: f64,
    pub jerk: f64,
}

impl JointLimits {
    pub fn scaled(&self, f: f64) -> JointLimits {
        JointLimits {
            velocity: self.velocity * f,
            acceleration: self.acceleration * f,
            jerk: self.jerk * f,
        }
    }
}

/// Tool limits of straight-line moves.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianLimits {
    pub speed_m_s: f64,
    pub acceleration_m_s2: f64,
    pub jerk_m_s3: f64,
    pub yaw_speed_rad_s: f64,
}

/// One joint set-point with its velocity and acceleration.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct JointSample {
    pub q: Joints,
    pub v: Joints,
    pub a: Joints,
}

impl JointSample {
    /// The state at the last of three consecutive set-points `dt` apart (oldest first),
    /// from the quadratic through them: the velocity and acceleration a motion continuing
    /// from it must start with. (Backward differences lag by half a tick and one tick: a
    /// motion started from them jerks at the handover.)
    pub fn continuing(q: [&Joints; 3], dt: f64) -> JointSample {
        let mut s = JointSample::at_rest(*q[2]);
        for i in 0..6 {
            s.v[i] = (3.0 * q[2][i] - 4.0 * q[1][i] + q[0][i]) / (2.0 * dt);
            s.a[i] = (q[2][i] - 2.0 * q[1][i] + q[0][i]) / (dt * dt);
        }
        s
    }

    pub fn at_rest(q: Joints) -> Self {
        Self {
            q,
            ..Default::default()
        }
    }

    pub fn is_at_rest(&self, tol: f64) -> bool {
        self.v.iter().chain(&self.a).all(|x| x.abs() <= tol)
    }
}

/// A planned motion: `samples[k]` is the set-point `k + 1` servo ticks after its start.
#[derive(Debug, Clone, PartialEq)]
pub struct Segment {
    pub samples: Vec<JointSample>,
    pub dt_s: f64,
}

impl Segment {
    pub fn duration_s(&self) -> f64 {
        self.samples.len() as f64 * self.dt_s
    }

    /// The set-points `k − 2`, `k − 1` and `k`, oldest first: what the robot was sent up to
    /// `k`, for a motion that continues from there. `None` before the third.
    pub fn sent_through(&self, k: usize) -> Option<[Joints; 3]> {
        let s = self.samples.get(k.checked_sub(2)?..=k)?;
        Some([s[0].q, s[1].q, s[2].q])
    }

    /// The last set-point, or `None` for an empty segment.
    pub fn end(&self) -> Option<JointSample> {
        self.samples.last().copied()
    }

    /// Holds `at` for `ticks` ticks (gripper actions, settling).
    pub fn hold(at: Joints, ticks: usize, dt_s: f64) -> Segment {
        Segment {
            samples: vec![JointSample::at_rest(at); ticks],
            dt_s,
        }
    }
}

/// Why a motion could not be planned.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PlanError {
    #[error("ruckig refused the motion: {0}")]
    Ruckig(String),
    #[error("inverse kinematics failed at u = {u:.3} of the straight line: {source}")]
    Ik { u: f64, source: IkError },
    #[error("the straight-line move needs joint {joint} {kind} {value:.3} > {limit:.3} even slowed down")]
    Limits {
        joint: usize,
        kind: &'static str,
        value: f64,
        limit: f64,
    },
    #[error("a straight-line move must start at rest")]
    NotAtRest,
    #[error(
        "a blended straight-line move starts too fast to stop at its target (u reaches {u:.3})"
    )]
    Overshoot { u: f64 },
    #[error("a blended straight-line move must start moving along its line: the set-points before it are {off_line_m:.4} m off it")]
    OffLine { off_line_m: f64 },
    #[error("the move sweeps the {part} down to z = {z_m:.3} m, below the clearance {min_z_m:.3} m over the table, {at_s:.2} s in")]
    Clearance {
        part: &'static str,
        z_m: f64,
        min_z_m: f64,
        at_s: f64,
    },
    #[error("target is not finite")]
    NotFinite,
}

/// The first limit a sampled joint motion breaks: (joint, kind, value, limit), with finite
/// differences over the servo period. `start` is the set-point before `samples[0]`.
pub fn check_limits(
    start: &JointSample,
    samples: &[JointSample],
    dt: f64,
    limits: &JointLimits,
) -> Result<(), PlanError> {
    // Back-fill the history before the start from its velocity and acceleration, so the
    // first differences see the true derivatives across a segment boundary.
    let mut prev = [[0.0; 6]; 3];
    for i in 0..6 {
        let (q, v, a) = (start.q[i], start.v[i], start.a[i]);
        prev[2][i] = q;
        prev[1][i] = q - v * dt + 0.5 * a * dt * dt;
        prev[0][i] = q - 2.0 * v * dt + 2.0 * a * dt * dt;
    }
    check_limits_after(prev, samples, dt, limits)
}

/// [`check_limits`] after the three set-points actually sent before `samples` (oldest
/// first): the finite differences the robot takes across a handover between two motions.
pub fn check_limits_after(
    prev: [Joints; 3],
    samples: &[JointSample],
    dt: f64,
    limits: &JointLimits,
) -> Result<(), PlanError> {
    let tol = 1e-6;
    for d in finite_differences(prev, samples, dt) {
        for (i, [v, a, j]) in d.into_iter().enumerate() {
            for (kind, value, limit) in [
                ("velocity", v, limits.velocity),
                ("acceleration", a, limits.acceleration),
                ("jerk", j, limits.jerk),
            ] {
                if !value.is_finite() || value.abs() > limit * (1.0 + tol) + tol {
                    return Err(PlanError::Limits {
                        joint: i,
                        kind,
                        value: value.abs(),
                        limit,
                    });
                }
            }
        }
    }
    Ok(())
}

/// The largest |velocity|, |acceleration| and |jerk| of a sampled joint motion after the
/// set-points `prev`, each over its limit.
fn worst_ratios(
    prev: [Joints; 3],
    samples: &[JointSample],
    dt: f64,
    limits: &JointLimits,
) -> [f64; 3] {
    let lim = [limits.velocity, limits.acceleration, limits.jerk];
    finite_differences(prev, samples, dt)
        .flatten()
        .fold([0.0f64; 3], |w, d| {
            std::array::from_fn(|k| w[k].max(d[k].abs() / lim[k]))
        })
}

/// Per sample, each joint's (velocity, acceleration, jerk) by finite differences over the
/// servo period, from the three set-points `prev` (oldest first) on.
fn finite_differences(
    prev: [Joints; 3],
    samples: &[JointSample],
    dt: f64,
) -> impl Iterator<Item = [[f64; 3]; 6]> + '_ {
    samples.iter().scan(prev, move |prev, s| {
        let d = std::array::from_fn(|i| {
            let (q0, q1, q2, q3) = (prev[0][i], prev[1][i], prev[2][i], s.q[i]);
            [
                (q3 - q2) / dt,
                (q3 - 2.0 * q2 + q1) / (dt * dt),
                (q3 - 3.0 * q2 + 3.0 * q1 - q0) / (dt * dt * dt),
            ]
        });
        *prev = [prev[1], prev[2], s.q];
        Some(d)
    })
}

/// Plans joint and straight-line motions at a fixed servo period.
pub struct Planner {
    pub kin: Kinematics,
    pub dt_s: f64,
    /// Planning limits (already reduced to the planning fraction of the robot's limits).
    pub joint: JointLimits,
    pub cartesian: CartesianLimits,
    ruckig: Ruckig,
    /// ruckig objects are sized by their DoF count: one per dimension (mixing them corrupts memory).
    ruckig1: Ruckig,
    traj: Trajectory,
    traj1: Trajectory,
    input6: InputParameter,
    input1: InputParameter,
}

impl Planner {
    pub fn new(kin: Kinematics, dt_s: f64, joint: JointLimits, cartesian: CartesianLimits) -> Self {
        let mut input6 = InputParameter::new(6);
        input6.max_velocity = vec![joint.velocity; 6];
        input6.max_acceleration = vec![joint.acceleration; 6];
        input6.max_jerk = vec![joint.jerk; 6];
        Self {
            kin,
            dt_s,
            joint,
            cartesian,
            ruckig: Ruckig::new_direct_and_offline(6),
            ruckig1: Ruckig::new_direct_and_offline(1),
            traj: Trajectory::new_direct(6),
            traj1: Trajectory::new_direct(1),
            input6,
            input1: InputParameter::new(1),
        }
    }

    /// Plans the 6-DoF ruckig profile only (no sampling); returns its duration (s). Used by
    /// [`Planner::joint_move`] and the benches.
    pub fn plan_joint(&mut self, start: &JointSample, target: &Joints) -> Result<f64, PlanError> {
        self.plan_joint_through(start, target, &[0.0; 6], &[0.0; 6])
    }

    /// [`Planner::plan_joint`] to a target passed with velocity `through_v` and acceleration
    /// `through_a`.
    fn plan_joint_through(
        &mut self,
        start: &JointSample,
        target: &Joints,
        through_v: &Joints,
        through_a: &Joints,
    ) -> Result<f64, PlanError> {
        if target
            .iter()
            .chain(through_v)
            .chain(through_a)
            .any(|v| !v.is_finite())
        {
            return Err(PlanError::NotFinite);
        }
        let inp = &mut self.input6;
        inp.current_position.copy_from_slice(&start.q);
        inp.current_velocity.copy_from_slice(&start.v);
        inp.current_acceleration.copy_from_slice(&start.a);
        inp.target_position.copy_from_slice(target);
        inp.target_velocity.copy_from_slice(through_v);
        inp.target_acceleration.copy_from_slice(through_a);
        let r = self.ruckig.calculate(inp, &mut self.traj);
        planned_duration(r, &self.traj)
    }

    /// A jerk-limited joint-space move from `start` to rest at `target`.
    pub fn joint_move(
        &mut self,
        start: &JointSample,
        target: &Joints,
    ) -> Result<Segment, PlanError> {
        let duration = self.plan_joint(start, target)?;
        let n = ((duration / self.dt_s) - 1e-9).ceil().max(1.0) as usize;
        let mut samples = Vec::with_capacity(n);
        for k in 1..=n {
            let t = (k as f64 * self.dt_s).min(duration);
            samples.push(self.joint_sample_at(t));
        }
        if let Some(last) = samples.last_mut() {
            *last = JointSample::at_rest(*target);
        }
        Ok(Segment {
            samples,
            dt_s: self.dt_s,
        })
    }

    /// A joint-space move from `start` that passes `target` with velocity `through_v` and
    /// acceleration `through_a` instead of stopping there: the first part of a blended
    /// motion. The profile rarely ends on a tick, so the last set-point carries on past
    /// `target` with that state to the next tick (a short last step would read as an
    /// acceleration spike).
    pub fn joint_move_through(
        &mut self,
        start: &JointSample,
        target: &Joints,
        through_v: &Joints,
        through_a: &Joints,
    ) -> Result<Segment, PlanError> {
        let duration = self.plan_joint_through(start, target, through_v, through_a)?;
        let n = ((duration / self.dt_s) - 1e-9).ceil().max(1.0) as usize;
        let mut samples = Vec::with_capacity(n);
        for k in 1..=n {
            let t = k as f64 * self.dt_s;
            if t <= duration {
                samples.push(self.joint_sample_at(t));
            } else {
                let (tau, mut s) = (t - duration, JointSample::at_rest(*target));
                for i in 0..6 {
                    s.q[i] += through_v[i] * tau + 0.5 * through_a[i] * tau * tau;
                    s.v[i] = through_v[i] + through_a[i] * tau;
                    s.a[i] = through_a[i];
                }
                samples.push(s);
            }
        }
        Ok(Segment {
            samples,
            dt_s: self.dt_s,
        })
    }

    /// The quickest stop of a straight-line tool motion towards `target` whose last three
    /// set-points sent are `sent` (oldest first): the path speed brought to zero with the
    /// Cartesian limits (ruckig's velocity interface on the path parameter), the tool kept on
    /// the line and top-down through IK at every tick, so that the next straight line starts
    /// from a pose it can continue. Never past `target`. Checked across the handover with
    /// the robot's own finite differences.
    pub fn stop_on_line(
        &mut self,
        sent: [Joints; 3],
        target: &GraspPose,
    ) -> Result<Segment, PlanError> {
        let p0 = self.kin.fk(&sent[2]).translation.vector;
        let p1 = nalgebra::Vector3::from(target.position_m);
        let length = (p1 - p0).norm();
        if !p1.iter().all(|v| v.is_finite()) || !target.yaw_rad.is_finite() {
            return Err(PlanError::NotFinite);
        }
        if length < 1e-6 {
            return Ok(Segment {
                samples: vec![JointSample::at_rest(sent[2])],
                dt_s: self.dt_s,
            });
        }
        let dir = (p1 - p0) / length;
        let mut along = [0.0; 3];
        for (k, q) in sent.iter().enumerate() {
            along[k] = (self.kin.fk(q).translation.vector - p0).dot(&dir);
        }
        let dt = self.dt_s;
        let u_v = (3.0 * along[2] - 4.0 * along[1] + along[0]) / (2.0 * dt) / length;
        let u_a = (along[2] - 2.0 * along[1] + along[0]) / (dt * dt) / length;
        // The Cartesian limits do not bound the joints' jerk near the end of a fast line: lower
        // the deceleration and jerk until the robot's finite differences are within limits.
        let mut last_err = PlanError::NotAtRest;
        for scale in [1.0, 0.7, 0.5, 0.35, 0.25] {
            match self.stop_on_line_scaled(sent, p0, p1, target.yaw_rad, length, (u_v, u_a), scale)
            {
                Ok(seg) => return Ok(seg),
                Err(e) => last_err = e,
            }
        }
        Err(last_err)
    }

    /// [`Planner::stop_on_line`] with the Cartesian acceleration and jerk scaled by `scale`.
    #[allow(clippy::too_many_arguments)]
    fn stop_on_line_scaled(
        &mut self,
        sent: [Joints; 3],
        p0: nalgebra::Vector3<f64>,
        p1: nalgebra::Vector3<f64>,
        yaw_rad: f64,
        length: f64,
        (u_v, u_a): (f64, f64),
        scale: f64,
    ) -> Result<Segment, PlanError> {
        let dt = self.dt_s;
        let c = self.cartesian;
        let inp = &mut self.input1;
        inp.control_interface = ControlInterface::Velocity;
        inp.current_position[0] = 0.0;
        inp.current_velocity[0] = u_v;
        inp.current_acceleration[0] = u_a;
        inp.target_velocity[0] = 0.0;
        inp.target_acceleration[0] = 0.0;
        inp.max_velocity[0] = (c.speed_m_s / length).max(u_v.abs());
        inp.max_acceleration[0] = c.acceleration_m_s2 * scale / length;
        inp.max_jerk[0] = c.jerk_m_s3 * scale / length;
        let r = self.ruckig1.calculate(inp, &mut self.traj1);
        self.input1.control_interface = ControlInterface::Position;
        let duration = planned_duration(r, &self.traj1)?;
        let n = ((duration / dt) - 1e-9).ceil().max(1.0) as usize;
        let mut samples = Vec::with_capacity(n);
        let mut prev = JointSample::at_rest(sent[2]);
        for k in 1..=n {
            let u = self.traj1.at_time((k as f64 * dt).min(duration)).0[0].clamp(0.0, 1.0);
            let p = p0 + (p1 - p0) * u;
            let pose = GraspPose::new(p.x, p.y, p.z, yaw_rad).isometry();
            let q = self
                .kin
                .ik_nearest(&pose, &prev.q)
                .map_err(|source| PlanError::Ik { u, source })?;
            let mut s = JointSample::at_rest(q);
            for i in 0..6 {
                s.v[i] = (q[i] - prev.q[i]) / dt;
            }
            samples.push(s);
            prev = s;
        }
        if let Some(last) = samples.last_mut() {
            *last = JointSample::at_rest(last.q);
        }
        check_limits_after(sent, &samples, dt, &self.joint)?;
        Ok(Segment { samples, dt_s: dt })
    }

    /// The quickest jerk-limited stop of a motion whose last three set-points sent are `sent`
    /// (oldest first): every joint brought to rest together (ruckig's velocity interface,
    /// time-synchronised, so a straight-line motion stops close to its line), checked across
    /// the handover with the robot's own finite differences. A guarded move that felt a
    /// contact ends with it.
    pub fn stop_after(&mut self, sent: [Joints; 3]) -> Result<Segment, PlanError> {
        let from = JointSample::continuing([&sent[0], &sent[1], &sent[2]], self.dt_s);
        let inp = &mut self.input6;
        inp.control_interface = ControlInterface::Velocity;
        inp.current_position.copy_from_slice(&from.q);
        inp.current_velocity.copy_from_slice(&from.v);
        inp.current_acceleration.copy_from_slice(&from.a);
        inp.target_velocity.copy_from_slice(&[0.0; 6]);
        inp.target_acceleration.copy_from_slice(&[0.0; 6]);
        let r = self.ruckig.calculate(inp, &mut self.traj);
        // Every other motion plans positions: the interface goes back before anything else.
        self.input6.control_interface = ControlInterface::Position;
        let duration = planned_duration(r, &self.traj)?;
        let n = ((duration / self.dt_s) - 1e-9).ceil().max(1.0) as usize;
        let mut samples: Vec<JointSample> = (1..=n)
            .map(|k| self.joint_sample_at((k as f64 * self.dt_s).min(duration)))
            .collect();
        if let Some(last) = samples.last_mut() {
            *last = JointSample::at_rest(last.q);
        }
        check_limits_after(sent, &samples, self.dt_s, &self.joint)?;
        Ok(Segment {
            samples,
            dt_s: self.dt_s,
        })
    }

    fn joint_sample_at(&self, t: f64) -> JointSample {
        let (p, v, a) = self.traj.at_time(t);
        let mut s = JointSample::default();
        s.q.copy_from_slice(&p);
        s.v.copy_from_slice(&v);
        s.a.copy_from_slice(&a);
        s
    }

    /// Checks the path a segment sweeps against the table plane (known geometry, not the
    /// scene): the tool point and every joint origin above the base stay at or above
    /// `min_z_m`, sampled every 40 ms. A joint-space move to the nearest IK solution can swing
    /// the gripper down behind the base (measured on `flat-sparse-03`, 2026-12-15).
    pub fn check_clearance(&self, seg: &Segment, min_z_m: f64) -> Result<(), PlanError> {
        let stride = ((0.04 / seg.dt_s).round() as usize).max(1);
        let last = seg.samples.len().saturating_sub(1);
        for (k, s) in seg.samples.iter().enumerate() {
            if k % stride != 0 && k != last {
                continue;
            }
            let tool_z = self.kin.fk(&s.q).translation.vector.z;
            let origins = self.kin.frame_origins_m(&s.q);
            let (part, z_m) = std::iter::once(("tool", tool_z))
                .chain(origins[2..].iter().map(|o| ("wrist or forearm", o[2])))
                .fold(
                    ("tool", f64::INFINITY),
                    |lo, c| if c.1 < lo.1 { c } else { lo },
                );
            if z_m < min_z_m {
                return Err(PlanError::Clearance {
                    part,
                    z_m,
                    min_z_m,
                    at_s: (k + 1) as f64 * seg.dt_s,
                });
            }
        }
        Ok(())
    }

    /// Plans the 1-D path-parameter profile with limits (v, a, j) on u, from rest at 0 to
    /// rest at 1; returns its duration.
    pub fn plan_path(&mut self, v: f64, a: f64, j: f64) -> Result<f64, PlanError> {
        self.plan_path_from((0.0, 0.0), v, a, j)
    }

    /// [`Planner::plan_path`] from the path velocity and acceleration `(u̇, ü)` at u = 0.
    fn plan_path_from(&mut self, u0: (f64, f64), v: f64, a: f64, j: f64) -> Result<f64, PlanError> {
        let inp = &mut self.input1;
        inp.current_position[0] = 0.0;
        inp.current_velocity[0] = u0.0;
        inp.current_acceleration[0] = u0.1;
        inp.target_position[0] = 1.0;
        inp.target_velocity[0] = 0.0;
        inp.target_acceleration[0] = 0.0;
        inp.max_velocity[0] = v;
        inp.max_acceleration[0] = a;
        inp.max_jerk[0] = j;
        let r = self.ruckig1.calculate(inp, &mut self.traj1);
        planned_duration(r, &self.traj1)
    }

    /// A straight-line tool move from `start` (at rest) to `target`, through IK every tick.
    pub fn cartesian_move(
        &mut self,
        start: &JointSample,
        target: &GraspPose,
    ) -> Result<Segment, PlanError> {
        if !start.is_at_rest(1e-9) {
            return Err(PlanError::NotAtRest);
        }
        self.straight_line([start.q; 3], (0.0, 0.0), target)
    }

    /// [`Planner::cartesian_move`] no faster than `speed_m_s` along the line (a guarded
    /// move's slow part); the acceleration and jerk limits stay.
    pub fn cartesian_move_at_speed(
        &mut self,
        start: &JointSample,
        target: &GraspPose,
        speed_m_s: f64,
    ) -> Result<Segment, PlanError> {
        if !(speed_m_s.is_finite() && speed_m_s > 0.0) {
            return Err(PlanError::NotFinite);
        }
        let limits = self.cartesian;
        self.cartesian.speed_m_s = speed_m_s.min(limits.speed_m_s);
        let seg = self.cartesian_move(start, target);
        self.cartesian = limits;
        seg
    }

    /// A straight-line tool move to rest at `target` that continues a motion already moving
    /// along that line (a blended approach): `sent` are the last three set-points sent, oldest
    /// first, and the line starts at the last. The tool's speed and acceleration along the
    /// line are those of the quadratic through them (as [`JointSample::continuing`]), and the
    /// limits are checked across the handover with the robot's own finite differences.
    pub fn cartesian_move_after(
        &mut self,
        sent: [Joints; 3],
        target: &GraspPose,
    ) -> Result<Segment, PlanError> {
        let p0 = self.kin.fk(&sent[2]).translation.vector;
        let p1 = nalgebra::Vector3::from(target.position_m);
        let length = (p1 - p0).norm();
        if !p1.iter().all(|v| v.is_finite()) || length < 1e-6 {
            return Err(PlanError::NotFinite);
        }
        let dir = (p1 - p0) / length;
        let mut along = [0.0; 3];
        for (k, q) in sent.iter().enumerate() {
            let d = self.kin.fk(q).translation.vector - p0;
            along[k] = d.dot(&dir);
            let off_line_m = (d - dir * along[k]).norm();
            if off_line_m > 1e-3 {
                return Err(PlanError::OffLine { off_line_m });
            }
        }
        let dt = self.dt_s;
        let u_v = (3.0 * along[2] - 4.0 * along[1] + along[0]) / (2.0 * dt) / length;
        let u_a = (along[2] - 2.0 * along[1] + along[0]) / (dt * dt) / length;
        self.straight_line(sent, (u_v, u_a), target)
    }

    /// The straight line from the last of `sent` to `target`, starting with path velocity
    /// and acceleration `u0`. Slowed down until every finite difference the robot takes
    /// (from the set-points `sent` on) is within the planning limits: only the derivative
    /// that breaks a limit is reduced (a jerk-bound descent keeps its speed).
    fn straight_line(
        &mut self,
        sent: [Joints; 3],
        u0: (f64, f64),
        target: &GraspPose,
    ) -> Result<Segment, PlanError> {
        if target.position_m.iter().any(|v| !v.is_finite()) || !target.yaw_rad.is_finite() {
            return Err(PlanError::NotFinite);
        }
        let start_q = sent[2];
        let from = self.kin.fk(&start_q);
        let p0 = from.translation.vector;
        let yaw0 = GraspPose::yaw_of(&from);
        let p1 = nalgebra::Vector3::from(target.position_m);
        let dyaw = wrap_pi(target.yaw_rad - yaw0);
        let length = (p1 - p0).norm();
        let c = self.cartesian;
        // Limits on u: the tighter of the linear and the angular ones.
        let mut ratio = f64::INFINITY;
        if length > 1e-9 {
            ratio = ratio.min(c.speed_m_s / length);
        }
        if dyaw.abs() > 1e-9 {
            ratio = ratio.min(c.yaw_speed_rad_s / dyaw.abs());
        }
        if !ratio.is_finite() {
            return Ok(Segment {
                samples: vec![JointSample::at_rest(start_q)],
                dt_s: self.dt_s,
            });
        }
        let (mut v, mut a, mut j) = (
            ratio,
            ratio * c.acceleration_m_s2 / c.speed_m_s,
            ratio * c.jerk_m_s3 / c.speed_m_s,
        );
        // Each check measures the sampled motion's worst velocity, acceleration and jerk
        // against their limits and lowers only the path limits that bind, by the measured
        // ratio (a fixed step of 0.7 on all three before: a descent bound by its acceleration
        // and jerk lost 30 % of its speed too). Where that does not bring a ratio down (a
        // velocity-borne acceleration), the whole profile is time-scaled: v·s, a·s², j·s³
        // slows the same path, and s is taken from the worst ratio.
        let mut previous_worst: Option<[f64; 3]> = None;
        let moving = u0.0 != 0.0 || u0.1 != 0.0;
        let mut last_err = None;
        for _ in 0..MAX_PROFILES_CHECKED {
            let duration = self.plan_path_from(u0, v, a, j)?;
            let n = ((duration / self.dt_s) - 1e-9).ceil().max(1.0) as usize;
            // From rest, stretch the profile to a whole number of ticks, so the last tick is
            // no shorter than the others (a short last step reads as an acceleration spike).
            // A moving start keeps its speed: a stretch would slow its first tick.
            let stretch = if moving {
                1.0
            } else {
                duration / (n as f64 * self.dt_s)
            };
            let us: Vec<f64> = (1..=n)
                .map(|k| {
                    let t = (k as f64 * self.dt_s * stretch).min(duration);
                    if k == n {
                        1.0
                    } else {
                        self.traj1.at_time(t).0[0]
                    }
                })
                .collect();
            // A fast start that cannot stop in time overshoots the target and comes back;
            // slower limits only make it worse.
            if let Some(&u) = us.iter().find(|u| !(-1e-9..=1.0 + 1e-9).contains(*u)) {
                return Err(PlanError::Overshoot { u });
            }
            let mut samples = Vec::with_capacity(n);
            let mut prev = JointSample::at_rest(start_q);
            for &u in &us {
                let p = p0 + (p1 - p0) * u;
                let pose = GraspPose::new(p.x, p.y, p.z, yaw0 + dyaw * u).isometry();
                let q = self
                    .kin
                    .ik_nearest(&pose, &prev.q)
                    .map_err(|source| PlanError::Ik { u, source })?;
                let mut s = JointSample::at_rest(q);
                for i in 0..6 {
                    s.v[i] = (q[i] - prev.q[i]) / self.dt_s;
                    s.a[i] = (s.v[i] - prev.v[i]) / self.dt_s;
                }
                samples.push(s);
                prev = s;
            }
            if let Some(last) = samples.last_mut() {
                last.v = [0.0; 6];
                last.a = [0.0; 6];
            }
            match check_limits_after(sent, &samples, self.dt_s, &self.joint) {
                Ok(()) => {
                    return Ok(Segment {
                        samples,
                        dt_s: self.dt_s,
                    })
                }
                Err(e) => last_err = Some(e),
            }
            let worst = worst_ratios(sent, &samples, self.dt_s, &self.joint);
            if !worst.iter().all(|r| r.is_finite()) {
                break;
            }
            let stuck = previous_worst
                .is_some_and(|p| (0..3).any(|k| worst[k] > 1.0 && worst[k] > 0.95 * p[k]));
            if stuck && previous_worst.is_some_and(|p| (0..3).all(|k| worst[k] >= 0.99 * p[k])) {
                // Nothing the profile does changes it (a handover that does not match): refuse.
                break;
            }
            if stuck {
                let s = (1.0 / worst[0])
                    .min((1.0 / worst[1]).sqrt())
                    .min((1.0 / worst[2]).cbrt())
                    .clamp(0.3, 1.0)
                    * TIME_SCALE_MARGIN;
                (v, a, j) = (v * s, a * s * s, j * s * s * s);
            } else {
                let lower = |r: f64| {
                    if r > 1.0 {
                        TIME_SCALE_MARGIN / r.min(3.0)
                    } else {
                        1.0
                    }
                };
                (v, a, j) = (
                    v * lower(worst[0]),
                    a * lower(worst[1]),
                    j * lower(worst[2]),
                );
            }
            previous_worst = Some(worst);
        }
        Err(last_err.unwrap_or(PlanError::NotAtRest))
    }
}

/// Each slow-down of a straight line aims this far inside the limits (the motion is sampled
/// at ticks, so a slowed one is not exactly the same samples stretched).
const TIME_SCALE_MARGIN: f64 = 0.97;
/// How many slow-downs of a straight line are sampled and checked before it is refused (each
/// is one IK solution per tick).
const MAX_PROFILES_CHECKED: usize = 8;

/// The duration of the profile that ruckig computed into `traj`, or why it refused.
fn planned_duration(result: ruckig::Result, traj: &Trajectory) -> Result<f64, PlanError> {
    match result {
        ruckig::Result::Working | ruckig::Result::Finished => Ok(traj.get_duration()),
        other => Err(PlanError::Ruckig(format!("{other:?}"))),
    }
}

fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::config::RobotConfig;
    use nalgebra::Vector3;

    fn planner() -> (Planner, RobotConfig) {
        let cfg = RobotConfig::default();
        let kin = Kinematics::from_config(&cfg);
        let robot = JointLimits {
            velocity: cfg.joint_velocity_limit_rad_s,
            acceleration: cfg.joint_acceleration_limit_rad_s2,
            jerk: cfg.joint_jerk_limit_rad_s3,
        };
        let cart = CartesianLimits {
            speed_m_s: 0.5,
            acceleration_m_s2: 2.5,
            jerk_m_s3: 25.0,
            yaw_speed_rad_s: 2.0,
        };
        (Planner::new(kin, 1.0 / 125.0, robot.scaled(0.8), cart), cfg)
    }

    #[test]
    fn a_joint_move_that_swings_the_gripper_into_the_table_fails_the_clearance_check() {
        let (mut p, cfg) = planner();
        let home = JointSample::at_rest(cfg.home_joint_positions_rad);
        // The pose the shipped model's approach on flat-sparse-03 stopped in (recorded): the
        // elbow folded behind the base, the fingers at the table.
        let into_table = [0.23, -1.63, 2.47, -2.45, -std::f64::consts::FRAC_PI_2, 0.09];
        let seg = p.joint_move(&home, &into_table).unwrap();
        let err = p.check_clearance(&seg, 0.05).unwrap_err();
        assert!(matches!(err, PlanError::Clearance { .. }), "{err}");
        assert!(err.to_string().contains("below the clearance"), "{err}");
        // The approach from home to a pre-grasp over the workspace on the usual branch clears it.
        let above = p
            .kin
            .ik_nearest(
                &crate::kinematics::GraspPose::new(0.5, 0.0, 0.2, 0.0).isometry(),
                &cfg.home_joint_positions_rad,
            )
            .unwrap();
        let seg = p.joint_move(&home, &above).unwrap();
        p.check_clearance(&seg, 0.05).unwrap();
    }

    #[test]
    fn multi_segment_trajectory_stays_within_limits_and_is_continuous() {
        let (mut p, cfg) = planner();
        let home = JointSample::at_rest(cfg.home_joint_positions_rad);
        let above = GraspPose::new(0.55, 0.1, 0.2, 0.8);
        let q_above = p.kin.ik_nearest(&above.isometry(), &home.q).unwrap();
        let mut segments = vec![p.joint_move(&home, &q_above).unwrap()];
        let s = segments[0].end().unwrap();
        segments.push(
            p.cartesian_move(&s, &GraspPose::new(0.55, 0.1, 0.02, 0.8))
                .unwrap(),
        );
        let s = segments[1].end().unwrap();
        segments.push(Segment::hold(s.q, 20, p.dt_s));
        segments.push(
            p.cartesian_move(&s, &GraspPose::new(0.55, 0.1, 0.22, 0.8))
                .unwrap(),
        );
        let s = segments[3].end().unwrap();
        let bin = GraspPose::new(0.0, -0.5, 0.25, -0.5);
        let q_bin = p.kin.ik_nearest(&bin.isometry(), &s.q).unwrap();
        segments.push(p.joint_move(&s, &q_bin).unwrap());
        // A second joint move that starts while the first is still moving (mid-motion replan).
        let mid = segments[4].samples[segments[4].samples.len() / 2];
        segments.push(p.joint_move(&mid, &home.q).unwrap());

        let all: Vec<JointSample> = segments[..5]
            .iter()
            .flat_map(|s| s.samples.iter().copied())
            .collect();
        // The robot's limits and the planning limits (80 %) both hold over every tick,
        // including across the segment boundaries.
        check_limits(&home, &all, p.dt_s, &p.joint).unwrap();
        let half = &segments[4].samples[..segments[4].samples.len() / 2 + 1];
        let mut replanned: Vec<JointSample> = all[..all.len() - segments[4].samples.len()].to_vec();
        replanned.extend_from_slice(half);
        replanned.extend_from_slice(&segments[5].samples);
        check_limits(&home, &replanned, p.dt_s, &p.joint).unwrap();
        // Position continuity: no step larger than v_max · dt anywhere.
        let mut prev = home.q;
        for s in &all {
            for i in 0..6 {
                assert!((s.q[i] - prev[i]).abs() <= p.joint.velocity * p.dt_s + 1e-9);
            }
            prev = s.q;
        }
        // Ends where it was sent.
        assert_eq!(segments[4].end().unwrap().q, q_bin);
        assert!(segments[4].end().unwrap().is_at_rest(0.0));
    }

    #[test]
    fn the_set_points_sent_through_a_sample_are_the_three_up_to_it() {
        let q = |x: f64| [x, 0.0, 0.0, 0.0, 0.0, 0.0];
        let seg = Segment {
            samples: (0..4).map(|k| JointSample::at_rest(q(k as f64))).collect(),
            dt_s: 0.008,
        };
        assert_eq!(seg.sent_through(3), Some([q(1.0), q(2.0), q(3.0)]));
        assert_eq!(seg.sent_through(2), Some([q(0.0), q(1.0), q(2.0)]));
        assert_eq!(seg.sent_through(1), None, "fewer than three before it");
        assert_eq!(seg.sent_through(4), None, "past the end");
    }

    #[test]
    fn limit_check_catches_a_jump() {
        let (p, cfg) = planner();
        let home = JointSample::at_rest(cfg.home_joint_positions_rad);
        let mut jump = home;
        jump.q[0] += 0.05; // 6.25 rad/s at 125 Hz
        assert!(matches!(
            check_limits(&home, &[jump], p.dt_s, &p.joint),
            Err(PlanError::Limits { joint: 0, .. })
        ));
    }

    #[test]
    fn cartesian_descent_stays_on_the_straight_line() {
        let (mut p, cfg) = planner();
        let home = JointSample::at_rest(cfg.home_joint_positions_rad);
        let above = GraspPose::new(0.42, -0.12, 0.18, 1.9);
        let q = p.kin.ik_nearest(&above.isometry(), &home.q).unwrap();
        let start = JointSample::at_rest(q);
        let target = GraspPose::new(0.42, -0.12, 0.015, 2.3);
        let seg = p.cartesian_move(&start, &target).unwrap();
        let a = Vector3::from(above.position_m);
        let b = Vector3::from(target.position_m);
        let dir = (b - a).normalize();
        let mut max_dev: f64 = 0.0;
        for s in &seg.samples {
            let x = p.kin.fk(&s.q).translation.vector;
            let along = (x - a).dot(&dir);
            assert!((-1e-9..=(b - a).norm() + 1e-9).contains(&along));
            max_dev = max_dev.max(((x - a) - dir * along).norm());
            let z = p.kin.fk(&s.q).rotation * Vector3::z();
            assert!(z.z < -0.999999, "tool stays pointing down");
        }
        assert!(max_dev < 1e-3, "deviation {max_dev} m");
        let end = p.kin.fk(&seg.end().unwrap().q);
        assert!((end.translation.vector - b).norm() < 1e-9);
        assert!((GraspPose::yaw_of(&end) - 2.3).abs() < 1e-9);
        check_limits(&start, &seg.samples, p.dt_s, &p.joint).unwrap();
    }

    #[test]
    fn a_jerk_bound_descent_keeps_its_speed_and_a_blended_one_starts_moving() {
        let (mut p, cfg) = planner();
        let home = JointSample::at_rest(cfg.home_joint_positions_rad);
        let above = GraspPose::new(0.5, 0.0, 0.16, 0.3);
        let q = p.kin.ik_nearest(&above.isometry(), &home.q).unwrap();
        let target = GraspPose::new(0.5, 0.0, 0.01, 0.3);
        let rest = JointSample::at_rest(q);
        let seg = p.cartesian_move(&rest, &target).unwrap();
        check_limits(&rest, &seg.samples, p.dt_s, &p.joint).unwrap();
        // The line's joint jerk binds first here; slowing v, a and j together (v·s, a·s²,
        // j·s³ with s = 0.7) took 0.864 s.
        assert!(seg.duration_s() < 0.85, "{} s", seg.duration_s());
        // Continuing set-points moving down the line at 0.3 m/s: the descent starts at that
        // speed, within the limits across the handover, and is shorter.
        let kin = p.kin.clone();
        let ik_z = |z: f64| {
            kin.ik_nearest(&GraspPose::new(0.5, 0.0, z, 0.3).isometry(), &q)
                .unwrap()
        };
        let dz = 0.3 * p.dt_s;
        let sent = [ik_z(0.16 + 2.0 * dz), ik_z(0.16 + dz), q];
        let blended = p.cartesian_move_after(sent, &target).unwrap();
        check_limits_after(sent, &blended.samples, p.dt_s, &p.joint).unwrap();
        let first_z = p.kin.fk(&blended.samples[0].q).translation.vector.z;
        assert!(
            (0.16 - first_z - dz).abs() < 0.1 * dz,
            "first step {}",
            0.16 - first_z
        );
        assert!(blended.duration_s() < seg.duration_s() - 0.1);
        // Set-points that were not moving along the line are refused.
        let mut off = sent;
        off[0][0] += 0.01;
        assert!(matches!(
            p.cartesian_move_after(off, &target),
            Err(PlanError::OffLine { .. })
        ));
    }

    #[test]
    fn cartesian_move_through_unreachable_space_is_refused() {
        let (mut p, cfg) = planner();
        let home = JointSample::at_rest(cfg.home_joint_positions_rad);
        let q = p
            .kin
            .ik_nearest(&GraspPose::new(0.5, 0.0, 0.2, 0.0).isometry(), &home.q)
            .unwrap();
        let far = GraspPose::new(1.4, 0.0, 0.2, 0.0);
        assert!(matches!(
            p.cartesian_move(&JointSample::at_rest(q), &far),
            Err(PlanError::Ik { .. })
        ));
    }
}
