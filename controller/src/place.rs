//! The place: the carry to the bin (unless the fast cycle's grasp already made it), the
//! check that the object is still held, the release, and where in the bin it goes.
//!
//! Like the grasp, judged only from what a real robot reports (finger width, the gripper's
//! object-detected flag, protective stops).

use ipc_types::config::CycleKind;

use crate::kinematics::{GraspPose, Joints};
use crate::phase_clock::PhaseClock;
use crate::primitives::Arm;
use crate::servo::{RobotLink, ServoError};
use crate::trajectory::JointSample;

/// What a place did.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PlaceOutcome {
    /// Released above the bin while still held.
    pub placed: bool,
    /// Lost between the lift and the bin.
    pub slipped: bool,
    pub protective_stop: bool,
}

/// After a fast release: the time a released object takes to fall clear of the fingertips
/// (free fall of 5 cm ≈ 0.1 s, with a margin).
const RELEASE_FALL_S: f64 = 0.15;

impl<L: RobotLink> Arm<L> {
    /// The joint configuration over the bin's `index`-th drop point, near `from`: at least
    /// `bin_drop_clearance_m` over the bin's walls, the wrist turned with the base (so it
    /// does not spin).
    pub fn bin_joints(&self, index: u64, from: &JointSample) -> Option<Joints> {
        let here = self.planner.kin.fk(&from.q);
        let (dx, dy) = self.drop_point(index);
        let p = here.translation.vector;
        let carry_z = p.z.max(
            self.cfg.table_height_m + self.cfg.bin_wall_height_m + self.cfg.bin_drop_clearance_m,
        );
        // Keep the wrist still relative to the base: the yaw turns with the base angle.
        let yaw = GraspPose::yaw_of(&here) + dy.atan2(dx) - p.y.atan2(p.x);
        let pose = GraspPose::new(dx, dy, carry_z, yaw);
        self.planner.kin.ik_nearest(&pose.isometry(), &from.q).ok()
    }

    /// The drop point for the `index`-th place: a 3 × 3 grid inside the bin, shifted by a
    /// quarter cell each round, so that a table's worth of objects spreads over the floor.
    pub fn drop_point(&self, index: u64) -> (f64, f64) {
        let [cx, cy] = self.cfg.bin_center_m;
        let [sx, sy] = self.cfg.bin_inner_size_m;
        let margin = self.cfg.bin_drop_margin_m;
        let (ux, uy) = ((sx - 2.0 * margin).max(0.0), (sy - 2.0 * margin).max(0.0));
        let cell = (index % 9) as f64;
        let round = ((index / 9) % 4) as f64;
        let (i, j) = ((cell % 3.0), (cell / 3.0).floor());
        let shift = (round - 1.5) * 0.25 / 3.0;
        (
            cx - ux / 2.0 + ux * ((i + 0.5) / 3.0 + shift),
            cy - uy / 2.0 + uy * ((j + 0.5) / 3.0 + shift),
        )
    }

    /// Carries the held object to the bin (unless the fast cycle's grasp already did), checks
    /// it is still held, opens, and waits for the next frame: over the bin in the fast cycle,
    /// at home in the classic one.
    pub fn place(&mut self, index: u64) -> Result<PlaceOutcome, ServoError> {
        let mut out = PlaceOutcome {
            placed: false,
            slipped: false,
            protective_stop: false,
        };
        let mut phases = PhaseClock::start(self.motion_time_s);
        let carried_already = self.over_bin;
        let reached_bin = self.over_bin
            || {
                let start = self.servo.start_sample()?;
                let seg = self
                    .bin_joints(index, &start)
                    .and_then(|q| self.planner.joint_move(&start, &q).ok());
                match seg {
                    Some(seg) => {
                        if self.play(&seg, |_| {})?.stopped() {
                            out.protective_stop = true;
                            return Ok(out);
                        }
                        true
                    }
                    None => {
                        let (dx, dy) = self.drop_point(index);
                        tracing::warn!(
                        "bin drop pose at ({dx:.3}, {dy:.3}) unreachable; releasing here: a failed place"
                    );
                        false
                    }
                }
            };
        if !carried_already {
            // The classic cycle's carry (the fast one's is the grasp's).
            phases.lap("carry", self.motion_time_s);
        }
        let state = self.servo.sync()?;
        let held =
            state.gripper_object_detected != 0 && state.gripper_width_m > self.cfg.empty_width_m;
        out.slipped = !held;
        if out.slipped {
            tracing::info!(
                width = state.gripper_width_m,
                "object slipped before the bin"
            );
        }
        // Released over the bin while still held; anywhere else is not a place.
        out.placed = held && reached_bin;
        let fast = self.cfg.cycle == CycleKind::Fast && reached_bin;
        let released = if fast {
            // Open until the fingers are a centimetre wider than the object and the gripper
            // no longer feels it, then give it the time to fall clear of the fingertips
            // (the fingers open on): the next approach starts from there. Without the wait
            // the arm left at once (in lockstep no time passes while the next frame is
            // judged) and dragged objects out of the bin: 34 lost on scenes/flat.
            let clear = state.gripper_width_m + 0.01;
            let end = self.gripper_to_until(self.cfg.open_width_m, |s| {
                s.gripper_width_m >= clear && s.gripper_object_detected == 0
            })?;
            if end.stopped() {
                end
            } else {
                let ticks = (RELEASE_FALL_S / self.planner.dt_s).ceil() as usize;
                self.hold(ticks, |_| false, |_| {})?
            }
        } else {
            self.gripper_to(self.cfg.open_width_m, |_| {})?
        };
        if released.stopped() {
            out.protective_stop = true;
            return Ok(out);
        }
        phases.lap("release", self.motion_time_s);
        phases.finish("place", &mut self.phases);
        if fast {
            self.over_bin = true;
        } else if self.go_home()?.stopped() {
            out.protective_stop = true;
        }
        Ok(out)
    }
}

#[cfg(test)]
mod tests {
    use crate::primitives::tests::arm;
    use crate::primitives::GraspOutcome;

    #[test]
    fn a_bin_out_of_reach_is_a_failed_place() {
        let mut arm = arm();
        // 3 m away: beyond the UR5's 0.85 m reach, so no drop pose can be planned.
        arm.cfg.bin_center_m = [3.0, 0.0];
        arm.servo.link_mut().object_width_m = Some(0.04);
        let out = arm.grasp(0.5, 0.05, 0.04, 0.3).unwrap();
        assert!(
            matches!(out, GraspOutcome::Done { held: true, .. }),
            "{out:?}"
        );
        let p = arm.place(0).unwrap();
        // Before the fix an object released over the workspace counted as placed.
        assert!(!p.placed, "{p:?}");
        assert!(!p.protective_stop);
    }

    #[test]
    fn slip_before_the_bin_is_reported() {
        let mut arm = arm();
        arm.servo.link_mut().object_width_m = Some(0.03);
        let out = arm.grasp(0.55, 0.0, 0.03, 0.0).unwrap();
        assert!(matches!(out, GraspOutcome::Done { held: true, .. }));
        let now = arm.servo.last_state().unwrap().tick;
        arm.servo.link_mut().slip_at_tick = Some(now + 5);
        let placed = arm.place(1).unwrap();
        assert!(placed.slipped && !placed.placed);
    }

    #[test]
    fn drop_points_keep_the_configured_margin_from_the_walls() {
        let mut arm = arm();
        arm.cfg.bin_drop_margin_m = 0.08;
        let [cx, cy] = arm.cfg.bin_center_m;
        let [sx, sy] = arm.cfg.bin_inner_size_m;
        for i in 0..36 {
            let (x, y) = arm.drop_point(i);
            assert!(sx / 2.0 - (x - cx).abs() >= 0.08, "{i}: x {x}");
            assert!(sy / 2.0 - (y - cy).abs() >= 0.08, "{i}: y {y}");
        }
    }

    #[test]
    fn drop_points_spread_inside_the_bin() {
        let arm = arm();
        let mut pts = Vec::new();
        for i in 0..36 {
            let (x, y) = arm.drop_point(i);
            let [cx, cy] = arm.cfg.bin_center_m;
            let [sx, sy] = arm.cfg.bin_inner_size_m;
            assert!((x - cx).abs() < sx / 2.0 - 0.03 && (y - cy).abs() < sy / 2.0 - 0.03);
            pts.push((x, y));
        }
        for i in 0..36 {
            for j in 0..i {
                let d = (pts[i].0 - pts[j].0).hypot(pts[i].1 - pts[j].1);
                assert!(d > 1e-3, "{i} and {j} coincide");
            }
        }
    }
}
