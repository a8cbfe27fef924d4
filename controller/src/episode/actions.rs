//! One action of the episode, executed: a grasp (with its place) or a push. The episode loop
//! (`episode.rs`) chooses, times and scores it; this executes it and sets the outcome flags.

use ipc_types::messages::{outcome, Action};

use super::{
    push_target, Environment, Episode, Observation, Pending, TransitionRecord, WorldTarget,
};
use crate::finger_clearance::{OpenFingers, Palm};
use crate::primitives::{Arm, GraspOutcome, InvalidAction};
use crate::push::PushOutcome;
use crate::servo::{MotionTag, RobotLink, ServoError};

/// A grasp's fingertip target (see [`Episode::fingertips`]).
pub(super) struct Fingertips {
    pub(super) tip_z: f64,
    /// Whether the open fingers' floor raised it above the plain grasp height.
    pub(super) raised: bool,
    /// Where the guarded descent may first meet something (world z of the tips): the highest
    /// cell under the open fingers, or where the palm meets the highest under it
    /// (`controller.guard_watches_palm`), whichever is higher; `None` where not scanned.
    pub(super) floor_z: Option<f64>,
}

impl Episode {
    /// Executes a grasp (and, when it holds, the place) at `target`; returns whether a
    /// protective stop ended it. Contact and placing go into `pending` for the reward.
    pub(super) fn execute_grasp<L: RobotLink, E: Environment>(
        &mut self,
        arm: &mut Arm<L>,
        env: &mut E,
        obs: &Observation,
        target: Option<WorldTarget>,
        rec: &mut TransitionRecord,
        pending: &mut Pending,
    ) -> Result<bool, ServoError> {
        let mut stop = false;
        let g = match target {
            None => GraspOutcome::Invalid(InvalidAction::OffHeightmap),
            Some((x, y, z, yaw)) => {
                rec.target = Some([x, y, z, yaw]);
                arm.servo.tag_next_motion(Some(MotionTag {
                    source_frame_id: obs.frame_id,
                    stamps: obs.stamps,
                }));
                arm.drop_index = self.place_index;
                let h = self.fingertips(arm, obs, x, y, z, yaw);
                if h.raised {
                    rec.outcome |= outcome::FINGERS_RAISED;
                }
                arm.grasp_at(x, y, h.tip_z, yaw, h.floor_z)?
            }
        };
        match g {
            GraspOutcome::Invalid(why) => stop |= self.invalid_action(arm, rec, &why)?,
            GraspOutcome::Done {
                contact,
                held,
                protective_stop,
                force_stopped,
                ..
            } => {
                if force_stopped {
                    rec.outcome |= outcome::FORCE_STOPPED;
                }
                pending.contact = contact;
                if contact {
                    rec.outcome |= outcome::CONTACT;
                }
                stop |= protective_stop;
                if held && !protective_stop {
                    rec.outcome |= outcome::HELD;
                    self.stats.grasps_held += 1;
                    let in_bin_before = self.in_bin_sim_truth(env)?;
                    let p = arm.place(self.place_index)?;
                    self.place_index += 1;
                    stop |= p.protective_stop;
                    if p.slipped {
                        rec.outcome |= outcome::SLIPPED;
                    }
                    if p.placed {
                        rec.outcome |= outcome::PLACED;
                        pending.placed = true;
                        self.stats.places += 1;
                    } else if !p.protective_stop && !arm.retreat()? {
                        stop = true;
                    }
                    if let (Some(before), Some(after)) =
                        (in_bin_before, self.in_bin_sim_truth(env)?)
                    {
                        if after > before {
                            self.stats.places_in_bin_sim_truth += 1;
                        }
                    }
                } else if !protective_stop && !arm.retreat()? {
                    stop = true;
                }
            }
        }
        Ok(stop)
    }

    /// Where the fingertips go for a grasp at (x, y, surface z, yaw): the open fingers never
    /// land on what stands under them in the heightmap (the check), and a guarded descent
    /// slows down above it (and above where the palm would meet what is under it): scanned
    /// only for those.
    pub(super) fn fingertips<L: RobotLink>(
        &self,
        arm: &Arm<L>,
        obs: &Observation,
        x: f64,
        y: f64,
        z: f64,
        yaw: f64,
    ) -> Fingertips {
        let controller = &self.config.controller;
        let (robot, hm, table_z) = (
            &self.config.robot,
            &obs.heightmap,
            controller.table_height_m,
        );
        let scan = controller.finger_clearance_m >= 0.0 || arm.guarded();
        let fingers_floor_z =
            scan.then(|| table_z + OpenFingers::from_config(robot).floor_height_m(hm, x, y, yaw));
        let checked_floor = fingers_floor_z.filter(|_| controller.finger_clearance_m >= 0.0);
        let (tip_z, raised) = arm.grasp_height_clear_of(z, checked_floor);
        // Where the tips are when the palm meets the highest cell under it.
        let palm_contact_z = (controller.guard_watches_palm && arm.guarded()).then(|| {
            let palm = Palm::from_config(robot);
            table_z + palm.floor_height_m(hm, x, y, yaw) - palm.above_tips_m
        });
        let floor_z = match (fingers_floor_z, palm_contact_z) {
            (Some(f), Some(p)) => Some(f.max(p)),
            (f, p) => f.or(p),
        };
        Fingertips {
            tip_z,
            raised,
            floor_z,
        }
    }

    /// Whether a grasp at `target` (as [`Episode::execute_grasp`] takes it) plans from where
    /// the arm is now; the refusal when it does not. Nothing moves.
    pub(super) fn grasp_plans<L: RobotLink>(
        &self,
        arm: &mut Arm<L>,
        obs: &Observation,
        target: Option<WorldTarget>,
    ) -> Result<Result<(), InvalidAction>, ServoError> {
        let Some((x, y, z, yaw)) = target else {
            return Ok(Err(InvalidAction::OffHeightmap));
        };
        let h = self.fingertips(arm, obs, x, y, z, yaw);
        Ok(arm
            .plan_grasp_from_here(x, y, h.tip_z, yaw, h.floor_z)?
            .map(|_| ()))
    }

    /// Executes a push action (the controller then retreats as after a failed grasp); returns
    /// whether a protective stop ended it. Its reward waits for s′ (did the scene change?).
    pub(super) fn execute_push<L: RobotLink>(
        &mut self,
        arm: &mut Arm<L>,
        obs: &Observation,
        action: &Action,
        rotations: u32,
        span: f64,
        rec: &mut TransitionRecord,
    ) -> Result<bool, ServoError> {
        let table_z = self.config.controller.table_height_m;
        let Some((x, y, z, direction)) =
            push_target(&obs.heightmap, action, rotations, span, table_z)
        else {
            return self.invalid_action(arm, rec, &InvalidAction::OffHeightmap);
        };
        rec.target = Some([x, y, z, direction]);
        arm.servo.tag_next_motion(Some(MotionTag {
            source_frame_id: obs.frame_id,
            stamps: obs.stamps,
        }));
        match arm.push(x, y, z, direction)? {
            PushOutcome::Invalid(why) => self.invalid_action(arm, rec, &why),
            PushOutcome::Done {
                contact,
                protective_stop,
                force_stopped,
            } => {
                if force_stopped {
                    rec.outcome |= outcome::FORCE_STOPPED;
                }
                if contact {
                    rec.outcome |= outcome::CONTACT;
                }
                Ok(protective_stop || !arm.retreat()?)
            }
        }
    }

    /// An action refused before it moved (a grasp's or a push's): flagged and counted; returns
    /// whether getting the arm out stopped it. An invalid action moves nothing, but an arm left
    /// low over the table (by a stop it did not get out of) has every approach refused from
    /// there until the failure limit resets the scene: lift it out first.
    fn invalid_action<L: RobotLink>(
        &mut self,
        arm: &mut Arm<L>,
        rec: &mut TransitionRecord,
        why: &InvalidAction,
    ) -> Result<bool, ServoError> {
        tracing::info!(primitive = rec.primitive, "action invalid: {why}");
        rec.outcome |= outcome::INVALID;
        self.stats.invalid += 1;
        arm.servo.tag_next_motion(None);
        if arm.low_over_workspace()? {
            tracing::warn!("the arm is low over the workspace: retreating");
            return Ok(!arm.retreat()?);
        }
        Ok(false)
    }
}
