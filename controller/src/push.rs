//! The push primitive, as VPG defines it: the closed gripper goes down beside (or onto the
//! edge of) a cell and pushes `push_length_m` along a world direction, then rises.
//!
//! It reuses the grasp's planning: the joint-space approach with its table clearance check
//! (blended into the descent in the fast cycle), straight lines through IK at every tick,
//! the yaw-or-twin choice, and the same servo path with its protective stops.

use ipc_types::messages::RobotState;

use crate::guarded::Descent;
use crate::kinematics::GraspPose;
use crate::primitives::{Arm, InvalidAction};
use crate::servo::{MotionEnd, RobotLink, ServoError};
use crate::trajectory::{JointSample, Segment};

/// How high over the surface at the start cell the closed fingertips travel (m): below the
/// thinnest object (the 2.3 cm slab), so a push from the table beside one catches its side,
/// and above the table clearance (8 mm) with room for the heightmap's noise.
pub const PUSH_CLEARANCE_M: f64 = 0.01;

/// The shortest push worth making (m): where the workspace leaves less than this along the
/// direction, the push is refused (a 1 cm nudge moves nothing the heightmap would see).
pub const MIN_PUSH_LENGTH_M: f64 = 0.02;

/// What a push did.
#[derive(Debug, Clone, PartialEq)]
pub enum PushOutcome {
    /// Refused without moving.
    Invalid(InvalidAction),
    /// The push ran (possibly cut short by a protective stop).
    Done {
        /// The gripper reported something between the closed fingers (object-detected flag,
        /// or a width above `empty_width_m`) during the descent, the push or the rise. Closed
        /// fingers that push an object with their sides sense nothing (no force sensing),
        /// so this is almost always false: whether the push did anything is judged from the
        /// scene change, as VPG does.
        contact: bool,
        protective_stop: bool,
        /// A guarded motion (the descent or the stroke) felt a contact: the arm stopped
        /// there and rose (`controller.guard_force_n`).
        force_stopped: bool,
    },
}

/// A planned push: the tool poses at its ends and the four motions.
#[derive(Debug, Clone, PartialEq)]
pub struct PushPlan {
    /// Tool pose at the bottom of the descent, over the start point.
    pub from: GraspPose,
    /// Tool pose at the end of the push line, at the same height.
    pub to: GraspPose,
    /// Approach (joint space) and guarded descent.
    pub descent: Descent,
    /// The push line and the rise at its end.
    pub along: Segment,
    pub rise: Segment,
}

impl<L: RobotLink> Arm<L> {
    /// The fingertip height of a push over a surface point: [`PUSH_CLEARANCE_M`] over it (or
    /// over the table where the heightmap reads below it), never under the table clearance.
    pub fn push_height(&self, surface_z: f64) -> f64 {
        let table = self.cfg.table_height_m;
        (surface_z.max(table) + PUSH_CLEARANCE_M).max(table + self.cfg.table_clearance_m)
    }

    /// How far a push from (x, y) along `direction_rad` may go: `push_length_m`, shortened so
    /// that its end stays `push_edge_margin_m` inside the workspace bounds (0 from a point
    /// beyond that line, towards it).
    pub fn push_reach(&self, x: f64, y: f64, direction_rad: f64) -> f64 {
        let ws = self.cfg.workspace;
        let m = self.cfg.push_edge_margin_m;
        let (s, c) = direction_rad.sin_cos();
        let mut reach = self.cfg.push_length_m;
        for (p, d, lo, hi) in [
            (x, c, ws.x_min_m + m, ws.x_max_m - m),
            (y, s, ws.y_min_m + m, ws.y_max_m - m),
        ] {
            if d > 1e-12 {
                reach = reach.min((hi - p) / d);
            } else if d < -1e-12 {
                reach = reach.min((lo - p) / d);
            }
        }
        reach.max(0.0)
    }

    /// Plans a push from (x, y) along world yaw `direction_rad` with the tool at that yaw (or
    /// its twin, yaw + π, whichever turns the wrist less: the closed fingers are the same).
    pub fn plan_push(
        &mut self,
        start: &JointSample,
        x: f64,
        y: f64,
        surface_z: f64,
        direction_rad: f64,
    ) -> Result<PushPlan, InvalidAction> {
        if ![x, y, surface_z, direction_rad]
            .iter()
            .all(|v| v.is_finite())
        {
            return Err(InvalidAction::NotFinite);
        }
        if !self.cfg.workspace.contains_xy(x, y) {
            return Err(InvalidAction::OutsideWorkspace(x, y));
        }
        let (s, c) = direction_rad.sin_cos();
        let length = self.push_reach(x, y, direction_rad);
        if length < MIN_PUSH_LENGTH_M {
            // The full push's end: the point that leaves the workspace.
            let full = self.cfg.push_length_m;
            return Err(InvalidAction::OutsideWorkspace(x + full * c, y + full * s));
        }
        let z = self.push_height(surface_z);
        let (x1, y1) = (x + length * c, y + length * s);
        self.plan_either_twin(
            start,
            direction_rad,
            |arm, yaw| arm.plan_push_yaw(start, [x, y], [x1, y1], z, yaw),
            |p| &p.descent.to_above,
        )
    }

    fn plan_push_yaw(
        &mut self,
        start: &JointSample,
        [x0, y0]: [f64; 2],
        [x1, y1]: [f64; 2],
        z: f64,
        yaw: f64,
    ) -> Result<PushPlan, InvalidAction> {
        let yaw =
            (yaw + std::f64::consts::PI).rem_euclid(std::f64::consts::TAU) - std::f64::consts::PI;
        let up = self.cfg.approach_height_m;
        let above = GraspPose::new(x0, y0, z + up, yaw);
        let from = GraspPose::new(x0, y0, z, yaw);
        let to = GraspPose::new(x1, y1, z, yaw);
        let rise_to = GraspPose::new(x1, y1, z + up, yaw);
        // The nearest configuration only, as the grasp (another branch swings the links
        // through a pile).
        let q_above = self
            .planner
            .kin
            .ik_nearest(&above.isometry(), &start.q)
            .map_err(|source| InvalidAction::Unreachable {
                what: "pre-push",
                source,
            })?;
        // The closed fingers stand under the tool: the first contact is at the start cell.
        let first_contact_z = z - PUSH_CLEARANCE_M;
        let descent = self.plan_descent(start, q_above, &from, first_contact_z)?;
        let plan = |what| move |source| InvalidAction::Plan { what, source };
        let bottom = descent.end().unwrap_or(JointSample::at_rest(q_above));
        let along = self
            .planner
            .cartesian_move(&bottom, &to)
            .map_err(plan("push"))?;
        let end = along.end().unwrap_or(bottom);
        let rise = self
            .planner
            .cartesian_move(&end, &rise_to)
            .map_err(plan("rise after the push"))?;
        Ok(PushPlan {
            from,
            to,
            descent,
            along,
            rise,
        })
    }

    /// Push from (x, y) along world direction `direction_rad` (yaw of the motion, rad):
    /// close the fingers, approach above the start at the approach height, descend to
    /// [`PUSH_CLEARANCE_M`] over `surface_z` (table + heightmap height at the start cell),
    /// push `push_length_m` (shortened to stay in the workspace) and rise straight up to the
    /// approach height, where the arm stays with the fingers closed: the caller retreats
    /// ([`Arm::retreat`]), as after a failed grasp. A refused target moves nothing.
    pub fn push(
        &mut self,
        x: f64,
        y: f64,
        surface_z: f64,
        direction_rad: f64,
    ) -> Result<PushOutcome, ServoError> {
        let start = self.servo.start_sample()?;
        let mut plan = match self.plan_push(&start, x, y, surface_z, direction_rad) {
            Ok(p) => p,
            Err(e) => return Ok(PushOutcome::Invalid(e)),
        };
        self.over_bin = false;
        let stopped = |e: MotionEnd| e.stopped();
        let done = |contact, protective_stop, force_stopped| PushOutcome::Done {
            contact,
            protective_stop,
            force_stopped,
        };
        // The closed gripper pushes: closed before the approach, as fingers still closing
        // over the start cell could take hold of an object there.
        if stopped(self.gripper_to(0.0, |_| {})?) {
            return Ok(done(false, true, false));
        }
        // The close held the arm where the plan starts; should the robot report otherwise
        // (it was still moving), plan again from where it is.
        let now = self.servo.start_sample()?;
        if now != start {
            plan = match self.plan_push(&now, x, y, surface_z, direction_rad) {
                Ok(p) => p,
                Err(e) => return Ok(PushOutcome::Invalid(e)),
            };
        }
        if stopped(self.play(&plan.descent.to_above, |_| {})?) {
            return Ok(done(false, true, false));
        }
        let empty = self.cfg.empty_width_m;
        let mut contact = false;
        let mut watch = |s: &RobotState| {
            contact |= s.gripper_object_detected != 0 || s.gripper_width_m > empty;
        };
        let mut force_stopped = false;
        for seg in [&plan.descent.fast, &plan.descent.slow, &plan.along] {
            let end = self.play_guarded(seg, &mut watch)?;
            if end.stopped() {
                return Ok(done(contact, true, false));
            }
            if end.felt() {
                force_stopped = true;
                break;
            }
        }
        self.servo.clear_tag();
        // Stopped on a contact: straight up from there to the approach height.
        let rise = match force_stopped {
            true => {
                self.straight_up_to(plan.to.position_m[2] + self.cfg.approach_height_m, "rise")?
            }
            false => plan.rise,
        };
        if stopped(self.play(&rise, &mut watch)?) {
            return Ok(done(contact, true, force_stopped));
        }
        Ok(done(contact, false, force_stopped))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::kinematics::Joints;
    use crate::primitives::tests::{arm_with, assert_within_robot_limits};
    use crate::primitives::GraspOutcome;
    use crate::servo::fake::FakeRobot;
    use ipc_types::config::CycleKind;

    fn tool(arm: &Arm<FakeRobot>, q: &Joints) -> ([f64; 3], f64) {
        let t = arm.planner.kin.fk(q);
        let p = t.translation.vector;
        ([p.x, p.y, p.z], GraspPose::yaw_of(&t))
    }

    fn tool_path(arm: &Arm<FakeRobot>, from: usize) -> Vec<([f64; 3], f64)> {
        arm.servo.link().commands[from..]
            .iter()
            .map(|c| tool(arm, &c.joint_positions_rad))
            .collect()
    }

    fn done(out: &PushOutcome) -> (bool, bool) {
        match out {
            PushOutcome::Done {
                contact,
                protective_stop,
                ..
            } => (*contact, *protective_stop),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn a_push_stays_within_the_robot_limits_in_both_cycles() {
        for cycle in [CycleKind::Classic, CycleKind::Fast] {
            let mut arm = arm_with(cycle);
            let out = arm.push(0.5, 0.05, 0.02, 0.7).unwrap();
            assert_eq!(done(&out), (false, false), "{cycle:?}");
            // Then back to where the arm waits, a grasp and place, and a push from there
            // (over the bin in the fast cycle): every set-point within the robot's limits.
            assert!(arm.retreat().unwrap());
            arm.servo.link_mut().object_width_m = Some(0.04);
            let g = arm.grasp(0.5, 0.05, 0.04, 0.3).unwrap();
            assert!(matches!(g, GraspOutcome::Done { held: true, .. }), "{g:?}");
            assert!(arm.place(0).unwrap().placed);
            arm.servo.link_mut().object_width_m = None;
            let out = arm.push(0.4, -0.15, 0.0, -2.5).unwrap();
            assert_eq!(done(&out), (false, false), "{cycle:?}");
            assert!(arm.retreat().unwrap());
            let s = *arm.servo.last_state().unwrap();
            assert_eq!(s.protective_stop, 0, "{cycle:?}");
            assert_within_robot_limits(&arm.servo.link().commands);
        }
    }

    #[test]
    fn the_tool_goes_down_over_the_start_pushes_along_the_direction_and_rises() {
        for cycle in [CycleKind::Classic, CycleKind::Fast] {
            let mut arm = arm_with(cycle);
            let (x0, y0, surface, d) = (0.48, 0.02, 0.02, 2.2);
            let out = arm.push(x0, y0, surface, d).unwrap();
            assert_eq!(done(&out), (false, false), "{cycle:?}");
            let (push_z, above_z) = (surface + 0.01, surface + 0.01 + 0.15);
            let length = 0.10;
            let (s, c) = d.sin_cos();
            let path = tool_path(&arm, 0);
            let low: Vec<usize> = (0..path.len())
                .filter(|&k| path[k].0[2] < push_z + 1e-6)
                .collect();
            let (first, last) = (low[0], *low.last().unwrap());
            // Never below the push height; at it, only on the push line, from its start to
            // its end, with the tool at the push's yaw (or its twin).
            for k in &low {
                let ([x, y, z], yaw) = path[*k];
                assert!((z - push_z).abs() < 1e-6, "{cycle:?}: z {z} at {k}");
                let (dx, dy) = (x - x0, y - y0);
                let along = dx * c + dy * s;
                let across = -dx * s + dy * c;
                assert!(across.abs() < 1e-4, "{cycle:?}: {across} m off the line");
                assert!((-1e-6..=length + 1e-6).contains(&along), "{along}");
                let twist = (yaw - d).rem_euclid(std::f64::consts::PI);
                assert!(twist.min(std::f64::consts::PI - twist) < 1e-6, "yaw {yaw}");
            }
            let start_xy = |k: usize| (path[k].0[0] - x0).hypot(path[k].0[1] - y0);
            let end_xy =
                |k: usize| (path[k].0[0] - x0 - length * c).hypot(path[k].0[1] - y0 - length * s);
            assert!(start_xy(first) < 1e-6 && end_xy(last) < 1e-6, "{cycle:?}");
            assert!(
                (first..=last).all(|k| path[k].0[2] < push_z + 1e-6),
                "{cycle:?}: left the push height mid-push"
            );
            // The descent: straight down over the start from the approach height.
            let top = (0..first)
                .rev()
                .find(|&k| path[k].0[2] >= above_z - 1e-6)
                .expect("the approach height over the start");
            assert!(start_xy(top) < 1e-3, "{cycle:?}: {}", start_xy(top));
            assert!((top..first).all(|k| start_xy(k) < 1e-4), "{cycle:?}");
            // The rise: straight up over the end, to the approach height, where it stays.
            assert!((last..path.len()).all(|k| end_xy(k) < 1e-4), "{cycle:?}");
            let end = path.last().unwrap().0;
            assert!(
                (end[2] - above_z).abs() < 1e-6,
                "{cycle:?}: ends at {}",
                end[2]
            );
            // The fingers were closed before the approach began and stayed closed.
            let commands = &arm.servo.link().commands;
            let moving = commands
                .windows(2)
                .position(|w| w[0].joint_positions_rad != w[1].joint_positions_rad)
                .unwrap();
            assert!(commands.iter().all(|c| c.gripper_target_width_m == 0.0));
            assert!(
                commands[..=moving].len() > 10,
                "no close before the approach"
            );
            assert!(!arm.over_bin);
        }
    }

    #[test]
    fn the_workspace_bounds_refuse_or_shorten_a_push() {
        let mut arm = arm_with(CycleKind::Classic);
        // The bounds themselves first (the edge margin is tested below).
        arm.cfg.push_edge_margin_m = 0.0;
        let ws = arm.cfg.workspace;
        for (x, y) in [(0.1, 0.0), (0.5, 0.3), (f64::NAN, 0.0)] {
            let out = arm.push(x, y, 0.02, 0.0).unwrap();
            assert!(matches!(out, PushOutcome::Invalid(_)), "{out:?}");
        }
        // 1 cm from the +x edge, pushing towards it: too short, refused.
        let out = arm.push(ws.x_max_m - 0.01, 0.0, 0.0, 0.0).unwrap();
        assert!(
            matches!(
                out,
                PushOutcome::Invalid(InvalidAction::OutsideWorkspace(..))
            ),
            "{out:?}"
        );
        assert!(arm.servo.link().commands.is_empty(), "a refusal moved");
        // The reach: full inside, cut by whichever edge binds, 0 outside.
        assert!((arm.push_reach(0.5, 0.0, 0.3) - 0.10).abs() < 1e-12);
        assert!((arm.push_reach(ws.x_max_m - 0.05, 0.0, 0.0) - 0.05).abs() < 1e-12);
        let diag = std::f64::consts::FRAC_PI_4;
        let r = arm.push_reach(ws.x_max_m - 0.06, ws.y_max_m - 0.03, diag);
        assert!((r - 0.03 * std::f64::consts::SQRT_2).abs() < 1e-12, "{r}");
        assert!(
            (arm.push_reach(ws.x_min_m + 0.01, 0.0, std::f64::consts::PI) - 0.01).abs() < 1e-12
        );
        // 5 cm from the edge: the push runs, shortened to end on the edge.
        let x0 = ws.x_max_m - 0.05;
        let out = arm.push(x0, 0.1, 0.0, 0.0).unwrap();
        assert_eq!(done(&out), (false, false));
        let push_z = 0.01;
        let low: Vec<[f64; 3]> = tool_path(&arm, 0)
            .into_iter()
            .map(|(p, _)| p)
            .filter(|p| p[2] < push_z + 1e-6)
            .collect();
        let end = low.last().unwrap();
        assert!((end[0] - ws.x_max_m).abs() < 1e-6, "ends at x = {}", end[0]);
        assert!((low[0][0] - x0).abs() < 1e-6 && (end[1] - 0.1).abs() < 1e-6);
    }

    #[test]
    fn a_push_stops_the_edge_margin_inside_the_workspace() {
        let mut arm = arm_with(CycleKind::Classic);
        arm.cfg.push_edge_margin_m = 0.06;
        let ws = arm.cfg.workspace;
        // 10 cm from the −x edge pushing towards it: 4 cm left before the margin.
        let r = arm.push_reach(ws.x_min_m + 0.10, 0.0, std::f64::consts::PI);
        assert!((r - 0.04).abs() < 1e-12, "{r}");
        // Inside the margin, towards the edge: nothing left, refused without moving.
        assert_eq!(
            arm.push_reach(ws.x_min_m + 0.05, 0.0, std::f64::consts::PI),
            0.0
        );
        let out = arm
            .push(ws.x_min_m + 0.05, 0.0, 0.0, std::f64::consts::PI)
            .unwrap();
        assert!(matches!(out, PushOutcome::Invalid(_)), "{out:?}");
        assert!(arm.servo.link().commands.is_empty(), "a refusal moved");
        // Away from that edge, the full length.
        let r = arm.push_reach(ws.x_min_m + 0.05, 0.0, 0.0);
        assert!((r - 0.10).abs() < 1e-12, "{r}");
    }

    #[test]
    fn a_protective_stop_ends_the_push() {
        let mut arm = arm_with(CycleKind::Classic);
        // A robot whose acceleration limit the planned approach exceeds.
        arm.servo.link_mut().max_acceleration = 0.5;
        let out = arm.push(0.5, 0.05, 0.02, 0.7).unwrap();
        assert_eq!(done(&out), (false, true));
        let s = *arm.servo.last_state().unwrap();
        assert_ne!(s.protective_stop, 0);
        // The last set-point sent is the one the stop answered: nothing moved after it.
        assert_eq!(arm.servo.link().commands.last().unwrap().tick, s.tick);
    }
}
