//! Guarded moves: motions that stop on the robot's TCP force reading, as a real cell descends
//! "until contact". The arm is position-controlled and blocks are rigid, so a motion that
//! meets one presses with whatever force its set-points demand until the robot's protective
//! stop (`robot.collision_force_limit_n`) ends the primitive. A guarded motion stops itself
//! first, at `controller.guard_force_n`, and the primitive carries on from where it stopped.
//!
//! The last part of a descent, from just above where the heightmap says the fingers first
//! touch something, runs at `controller.guarded_speed_m_s`: the force rises with the pressing
//! speed, and the jerk-limited stop must end before it reaches the robot's limit.

use ipc_types::messages::RobotState;

use crate::kinematics::{GraspPose, Joints};
use crate::primitives::{Arm, InvalidAction};
use crate::servo::{MotionEnd, RobotLink, ServoError};
use crate::trajectory::{JointSample, PlanError, Segment};

/// How a guarded motion ended.
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum GuardedEnd {
    /// As an unguarded motion would have (completed, or a protective stop or restart).
    Motion(MotionEnd),
    /// The TCP force exceeded the guard: the arm stopped (at rest) after feeling `force_n`.
    Felt { force_n: f64 },
}

impl GuardedEnd {
    /// The primitive must end (protective stop or robot restart).
    pub fn stopped(&self) -> bool {
        matches!(self, GuardedEnd::Motion(e) if e.stopped())
    }

    pub fn felt(&self) -> bool {
        matches!(self, GuardedEnd::Felt { .. })
    }
}

/// A descent split for the guard: the joint-space approach to the pre-pose, the straight line
/// down at full speed, and its slow last part (empty without a guard).
#[derive(Debug, Clone, PartialEq)]
pub struct Descent {
    pub to_above: Segment,
    pub fast: Segment,
    pub slow: Segment,
}

impl Descent {
    /// The last set-point of the descent (at rest at its target).
    pub fn end(&self) -> Option<JointSample> {
        self.slow.end().or_else(|| self.fast.end())
    }
}

/// The slow part never starts closer than this under the pre-pose (m): the fast line always
/// has some length to hand over from the approach.
const MIN_FAST_DESCENT_M: f64 = 0.01;

impl<L: RobotLink> Arm<L> {
    /// Whether motions into the scene are guarded (`controller.guard_force_n` > 0).
    pub fn guarded(&self) -> bool {
        self.cfg.guard_force_n > 0.0
    }

    /// The approach to `q_above` and the descent from it to rest at `target`; with the
    /// guard, the descent slows to `guarded_speed_m_s` from `guard_margin_m` above
    /// `first_contact_z` (world z where the heightmap predicts the first touch; the target's
    /// own height where nothing stands higher under the tool).
    pub(crate) fn plan_descent(
        &mut self,
        start: &JointSample,
        q_above: Joints,
        target: &GraspPose,
        first_contact_z: f64,
    ) -> Result<Descent, InvalidAction> {
        let empty = Segment {
            samples: Vec::new(),
            dt_s: self.planner.dt_s,
        };
        if !self.guarded() {
            let (to_above, fast) = self.plan_approach_and_descent(start, q_above, target)?;
            return Ok(Descent {
                to_above,
                fast,
                slow: empty,
            });
        }
        let above_z = self.planner.kin.fk(&q_above).translation.vector.z;
        let z = target.position_m[2];
        let slow_from_z = (first_contact_z.max(z) + self.cfg.guard_margin_m)
            .min(above_z - MIN_FAST_DESCENT_M)
            .max(z);
        let mut mid = *target;
        mid.position_m[2] = slow_from_z;
        let (to_above, fast) = self.plan_approach_and_descent(start, q_above, &mid)?;
        let at_mid = fast.end().unwrap_or(JointSample::at_rest(q_above));
        let slow = if slow_from_z - z > 1e-4 {
            self.planner
                .cartesian_move_at_speed(&at_mid, target, self.cfg.guarded_speed_m_s)
                .map_err(|source| InvalidAction::Plan {
                    what: "guarded descent",
                    source,
                })?
        } else {
            empty
        };
        Ok(Descent {
            to_above,
            fast,
            slow,
        })
    }

    /// Plays `seg`; with the guard, stops as soon as the TCP force exceeds it and brings the
    /// arm to rest (jerk-limited, within the limits). Counted as robot time like every motion.
    pub(crate) fn play_guarded(
        &mut self,
        seg: &Segment,
        mut watch: impl FnMut(&RobotState),
    ) -> Result<GuardedEnd, ServoError> {
        if !self.guarded() {
            return self.play(seg, watch).map(GuardedEnd::Motion);
        }
        let limit_n = self.cfg.guard_force_n;
        let mut felt_n = 0.0;
        let t0 = self.servo.last_state().map(|s| s.tick).unwrap_or(0);
        let end = self.servo.execute(
            seg,
            |s| {
                let f = s.tcp_force_magnitude_n();
                if f > limit_n {
                    felt_n = f;
                }
                f > limit_n
            },
            &mut watch,
        )?;
        self.account(t0);
        if end != MotionEnd::Condition {
            return Ok(GuardedEnd::Motion(end));
        }
        tracing::debug!(force_n = felt_n, "guarded move felt a contact: stopping");
        // Along the line the motion was on (every guarded motion is one), else in joint space.
        let line_end = seg.samples.last().map(|s| {
            let t = self.planner.kin.fk(&s.q);
            let p = t.translation.vector;
            GraspPose::new(p.x, p.y, p.z, GraspPose::yaw_of(&t))
        });
        let stop = match (self.servo.last_three_sent(), line_end) {
            (Some(sent), Some(end)) => self
                .planner
                .stop_on_line(sent, &end)
                .or_else(|e| {
                    tracing::debug!("no stop on the line ({e}): stopping in joint space");
                    self.planner.stop_after(sent)
                })
                .map_err(Some),
            _ => Err(None),
        };
        let stop = match stop {
            Ok(stop) => stop,
            Err(why) => {
                // No stop within the limits: finish the motion as planned (the robot's
                // protective stop is still behind it).
                tracing::warn!(
                    ?why,
                    "no guarded stop within the limits: the motion goes on"
                );
                let rest = self.rest_of(seg);
                return self.play(&rest, watch).map(GuardedEnd::Motion);
            }
        };
        match self.play(&stop, watch)? {
            MotionEnd::Completed | MotionEnd::Condition => Ok(GuardedEnd::Felt { force_n: felt_n }),
            e => Ok(GuardedEnd::Motion(e)),
        }
    }

    /// The samples of `seg` after the last set-point sent.
    fn rest_of(&self, seg: &Segment) -> Segment {
        let last = self.servo.last_three_sent().map(|s| s[2]);
        let k = last
            .and_then(|q| seg.samples.iter().position(|s| s.q == q))
            .map_or(0, |k| k + 1);
        Segment {
            samples: seg.samples[k..].to_vec(),
            dt_s: seg.dt_s,
        }
    }

    /// A straight line from where the arm rests up to world height `z_m`, keeping the tool's
    /// yaw (after a guarded stop: the lift or rise, planned from where it stopped).
    pub(crate) fn straight_up_to(
        &mut self,
        z_m: f64,
        what: &'static str,
    ) -> Result<Segment, ServoError> {
        let start = self.servo.start_sample()?;
        let here = self.planner.kin.fk(&start.q);
        let p = here.translation.vector;
        let target = GraspPose::new(p.x, p.y, z_m, GraspPose::yaw_of(&here));
        // A stop in joint space (where none on the line was within the limits) can leave the
        // tool a fraction of a milliradian off top-down, which a straight line cannot start
        // from: go there in joint space instead.
        let line = self.planner.cartesian_move(&start, &target);
        line.or_else(|e| {
            tracing::debug!("no straight {what} after the guarded stop ({e}): in joint space");
            let q = self
                .planner
                .kin
                .ik_nearest(&target.isometry(), &start.q)
                .map_err(|source| PlanError::Ik { u: 1.0, source })?;
            self.planner.joint_move(&start, &q)
        })
        .map_err(|e| ServoError::Link(format!("cannot plan the {what} after a guarded stop: {e}")))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::primitives::tests::{
        arm_config, assert_within_robot_limits, commanded_z, lowest_commanded_z,
    };
    use crate::primitives::GraspOutcome;
    use crate::push::PushOutcome;
    use crate::servo::fake::{FakeContact, FakeRobot};
    use ipc_types::config::CycleKind;

    /// An arm with the guard on over a fake surface at `surface_z_m` (a stiff spring).
    fn guarded_arm(cycle: CycleKind, surface_z_m: Option<f64>) -> Arm<FakeRobot> {
        let mut config = arm_config(cycle);
        config.controller.guard_force_n = 30.0;
        let mut robot = FakeRobot::for_config(&config);
        robot.contact = surface_z_m.map(|surface_z_m| FakeContact {
            kin: crate::kinematics::Kinematics::from_config(&config.robot),
            surface_z_m,
            stiffness_n_per_m: 20_000.0,
        });
        Arm::new(robot, &config)
    }

    #[test]
    fn a_grasp_that_meets_a_surface_stops_on_it_closes_and_lifts_within_the_limits() {
        for cycle in [CycleKind::Classic, CycleKind::Fast] {
            // The fingertips aim 3 cm under a surface at 5 cm that the heightmap saw under
            // the fingers.
            let mut arm = guarded_arm(cycle, Some(0.05));
            let g = arm.grasp_at(0.5, 0.05, 0.02, 0.3, Some(0.05)).unwrap();
            let GraspOutcome::Done {
                protective_stop,
                force_stopped,
                ..
            } = g
            else {
                panic!("{g:?}");
            };
            assert!(force_stopped && !protective_stop, "{cycle:?}: {g:?}");
            // Stopped within a few millimetres of the surface (30 N at 20 N/mm is 1.5 mm),
            // far above the planned bottom; every set-point within the robot's limits.
            let low = lowest_commanded_z(&arm);
            assert!(low > 0.05 - 0.006 && low < 0.05, "{cycle:?}: lowest {low}");
            assert_within_robot_limits(&arm.servo.link().commands);
            let top = arm.servo.last_state().unwrap();
            let z = arm
                .planner
                .kin
                .fk(&top.joint_positions_rad)
                .translation
                .vector
                .z;
            assert!(z > 0.1, "{cycle:?}: the lift left the tool at {z}");
        }
    }

    #[test]
    fn a_guarded_grasp_in_free_space_reaches_its_target_slowly_at_the_end() {
        let mut arm = guarded_arm(CycleKind::Classic, None);
        let g = arm.grasp_at(0.5, 0.05, 0.02, 0.3, Some(0.04)).unwrap();
        assert!(
            matches!(
                g,
                GraspOutcome::Done {
                    force_stopped: false,
                    protective_stop: false,
                    ..
                }
            ),
            "{g:?}"
        );
        assert!((lowest_commanded_z(&arm) - 0.02).abs() < 1e-6);
        // Below the predicted first contact (4 cm) plus the margin, the tool never moves
        // faster than the guarded speed.
        let dt = arm.planner.dt_s;
        let zs = commanded_z(&arm);
        let slow_from = 0.04 + arm.cfg.guard_margin_m;
        let fastest_low = zs
            .windows(2)
            .filter(|w| w[0] < slow_from - 1e-4 && w[1] < w[0])
            .map(|w| (w[1] - w[0]).abs() / dt)
            .fold(0.0, f64::max);
        assert!(
            fastest_low <= arm.cfg.guarded_speed_m_s * 1.01,
            "{fastest_low} m/s under the slow-down height"
        );
        assert_within_robot_limits(&arm.servo.link().commands);
    }

    #[test]
    fn a_push_that_meets_a_surface_stops_and_rises() {
        // A push 1 cm over a surface the heightmap put 2 cm too low.
        let mut arm = guarded_arm(CycleKind::Fast, Some(0.04));
        let out = arm.push(0.5, 0.05, 0.02, 0.7).unwrap();
        assert!(
            matches!(
                out,
                PushOutcome::Done {
                    protective_stop: false,
                    force_stopped: true,
                    ..
                }
            ),
            "{out:?}"
        );
        let low = lowest_commanded_z(&arm);
        assert!(low > 0.04 - 0.006, "lowest {low}");
        assert_within_robot_limits(&arm.servo.link().commands);
    }
}
