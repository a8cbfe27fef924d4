//! Choosing the next action: the policy's choice, with the exclusions of this scene and this
//! run, and with `controller.plan_before_commit` the plan checked before the arm commits to it
//! (a choice that does not plan is passed over and the policy asked again).

use super::{grasp_target, surface_z, Environment, Episode, Observation, WorldTarget};
use crate::policy;
use crate::primitives::Arm;
use crate::servo::{RobotLink, ServoError};
use ipc_types::world_to_pixel;

/// With `controller.plan_before_commit`: choices in a row that may be passed over for not
/// planning before the next one is executed whatever it is (and, if it does not plan either,
/// recorded as the failed attempt it is without the check).
pub const MAX_PLAN_REFUSALS: u32 = 16;

impl Episode {
    /// The policy's choice for `obs` at exploration `eps` and its grasp target.
    pub(super) fn choose<L: RobotLink, E: Environment>(
        &mut self,
        arm: &mut Arm<L>,
        env: &mut E,
        obs: &Observation,
        eps: f64,
        rotations: u32,
        span: f64,
    ) -> Result<(policy::Decision, Option<WorldTarget>), ServoError> {
        let truth = if self.policy.needs_ground_truth() {
            match env.object_truth()? {
                Ok(t) => Some(t),
                Err(e) => {
                    tracing::warn!("oracle without ground truth: {e}");
                    None
                }
            }
        } else {
            None
        };
        let hm = &obs.heightmap;
        let table_z = self.config.controller.table_height_m;
        let target_of = |choice: &policy::Decision| match choice.world_target {
            None => grasp_target(hm, &choice.action, rotations, span, table_z),
            Some([x, y, yaw]) => world_to_pixel(&hm.workspace, hm.cell_m, x, y)
                .filter(|_| yaw.is_finite())
                .map(|(r, col)| (x, y, surface_z(hm, r, col, table_z), yaw)),
        };
        let plan_first =
            self.config.controller.plan_before_commit && self.policy.honours_exclusions();
        let mut refusals = 0;
        loop {
            let excluded: Vec<policy::Exclusion> = self
                .failed_here
                .iter()
                .chain(&self.unplannable)
                .copied()
                .collect();
            let ctx = policy::Context {
                obs,
                epsilon: eps,
                num_rotations: rotations,
                span_deg: span,
                excluded: &excluded,
                truth: truth.as_deref(),
            };
            let choice = self.policy.choose(&ctx, &mut self.rng);
            let target = target_of(&choice);
            if !plan_first || choice.action.is_push() || refusals >= MAX_PLAN_REFUSALS {
                return Ok((choice, target));
            }
            match self.grasp_plans(arm, obs, target)? {
                Ok(()) => return Ok((choice, target)),
                Err(why) => {
                    // Passed over before anything moved: not an attempt, and ruled out (with
                    // its neighbourhood) for the run, as an executed refusal is.
                    tracing::info!(action = ?choice.action, "does not plan ({why}): choosing again");
                    refusals += 1;
                    self.stats.plan_refusals += 1;
                    self.unplannable
                        .push(policy::Exclusion::unplannable(choice.action));
                }
            }
        }
    }
}
