//! Policies: what the robot does next, given an observation. The learned model (ε-greedy over
//! its Q-maps), the baselines (uniformly random, the geometric heuristic), a scripted list of
//! world poses (tests and demos), and a sim-only oracle that reads ground truth (a ceiling,
//! never deployable).
//!
//! Every greedy policy honours `excluded`: the actions that just failed on a scene that has not
//! changed since, and the actions the arm could not plan during this run. Repeating them
//! would only repeat the failure, so the next best action is taken instead.

pub mod heuristic;
pub mod model;
pub mod oracle;
pub mod random;
pub mod reachable;
pub mod robust;
pub mod scripted;

use ipc_types::config::{Config, ControllerPolicy};
use ipc_types::messages::{Action, ObjectTruth};
use rand::rngs::StdRng;

use crate::observation::Observation;

pub use heuristic::{blobs, heuristic_action, minor_axis_yaw, Blob, HeuristicGrasp};
pub use random::random_action;

/// A failed action also rules out its neighbours: this many cells (Chebyshev) ...
pub const EXCLUSION_RADIUS_CELLS: u32 = 4;
/// ... and rotations this many steps away (cyclic).
pub const EXCLUSION_ROTATION_STEPS: u32 = 1;
/// An action the arm could not plan (no straight descent or lift from the nearest IK branch)
/// rules out a wider neighbourhood, for the rest of the run: whether a pose can be planned
/// depends on the arm, not on the scene, and it changes slowly with position (on the flat
/// suite the model stepped along one block through five unplannable cells 1–2 cm apart).
pub const UNPLANNABLE_RADIUS_CELLS: u32 = 12;

/// An action a greedy policy must not take, with the neighbourhood it rules out.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Exclusion {
    pub action: Action,
    pub radius_cells: u32,
}

impl Exclusion {
    /// An action that just failed on the scene as it is.
    pub fn failed(action: Action) -> Exclusion {
        Exclusion {
            action,
            radius_cells: EXCLUSION_RADIUS_CELLS,
        }
    }

    /// An action the arm could not plan.
    pub fn unplannable(action: Action) -> Exclusion {
        Exclusion {
            action,
            radius_cells: UNPLANNABLE_RADIUS_CELLS,
        }
    }

    /// What a failed action rules out, from its outcome flags: unplannable, or stopped by a
    /// protective stop on the way (like planning, a matter of the arm's path to that pose,
    /// not of the scene), its wide neighbourhood for the run; otherwise, on a scene it left
    /// unchanged, its near neighbourhood until the scene changes; nothing when it changed
    /// the scene.
    pub fn after_failure(action: Action, outcome_flags: u32, scene_changed: bool) -> AfterFailure {
        use ipc_types::messages::outcome;
        if outcome_flags & (outcome::INVALID | outcome::PROTECTIVE_STOP) != 0 {
            AfterFailure::ForTheRun(Exclusion::unplannable(action))
        } else if !scene_changed {
            AfterFailure::UntilSceneChanges(Exclusion::failed(action))
        } else {
            AfterFailure::Nothing
        }
    }
}

/// See [`Exclusion::after_failure`].
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum AfterFailure {
    ForTheRun(Exclusion),
    UntilSceneChanges(Exclusion),
    Nothing,
}

/// What a policy sees.
pub struct Context<'a> {
    pub obs: &'a Observation,
    /// Exploration probability (0 outside training and for every policy but the model's).
    pub epsilon: f64,
    pub num_rotations: u32,
    pub span_deg: f64,
    /// Actions that failed on this unchanged scene, and unplannable ones of this run.
    pub excluded: &'a [Exclusion],
    /// Sim-only ground truth, present only for a policy that asks for it (the oracle).
    pub truth: Option<&'a [ObjectTruth]>,
}

/// A policy's choice.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Decision {
    pub action: Action,
    /// Q of the model's maps at the action (NaN where there are none).
    pub predicted_q: f32,
    pub explored: bool,
    /// An exact world target (x, y, yaw) to execute instead of the action's pixel centre.
    pub world_target: Option<[f64; 3]>,
}

impl Decision {
    /// A non-exploring choice, scored by the model's maps where there are any.
    pub fn baseline(obs: &Observation, action: Action) -> Self {
        Self {
            action,
            predicted_q: obs.q_of(&action),
            explored: false,
            world_target: None,
        }
    }
}

pub trait Policy {
    fn choose(&mut self, ctx: &Context, rng: &mut StdRng) -> Decision;
    /// No action left (the scripted policy).
    fn finished(&self) -> bool {
        false
    }
    /// Reads the simulator's ground truth (sim-only, not deployable).
    fn needs_ground_truth(&self) -> bool {
        false
    }
    /// Chooses again, differently, when its choice is excluded (every policy but the
    /// scripted one, whose list is the plan).
    fn honours_exclusions(&self) -> bool {
        true
    }
}

/// The policy a controller config names.
pub fn for_config(config: &Config) -> Box<dyn Policy> {
    let c = &config.controller;
    let gripper_max_width_m = config.robot.gripper_max_width_m;
    match c.policy {
        ControllerPolicy::Model => Box::new(model::ModelPolicy {
            reach: reachable::GraspReach::for_config(config),
            smoothing_cells: (c.greedy_q_smoothing_m / config.workspace.cell_m).round() as usize,
        }),
        ControllerPolicy::Random => Box::new(random::RandomPolicy),
        ControllerPolicy::Heuristic => Box::new(heuristic::HeuristicPolicy::for_config(config)),
        ControllerPolicy::Scripted => Box::new(scripted::ScriptedPolicy::new(
            c.scripted_actions.clone(),
            c.scripted_primitives.clone(),
        )),
        ControllerPolicy::Oracle => Box::new(oracle::OraclePolicy {
            gripper_max_width_m,
        }),
    }
}

/// Whether `a` is one of `excluded` or within its neighbourhood (±`radius_cells`,
/// ±[`EXCLUSION_ROTATION_STEPS`] rotations, cyclic) of the same primitive: a grasp that
/// failed says nothing about a push from there.
pub fn is_excluded(a: &Action, excluded: &[Exclusion], num_rotations: u32) -> bool {
    let r = num_rotations.max(1);
    excluded.iter().any(|x| {
        let e = &x.action;
        if e.primitive != a.primitive {
            return false;
        }
        let d = (a.rotation_index + r - e.rotation_index % r) % r;
        let rot_steps = d.min(r - d);
        rot_steps <= EXCLUSION_ROTATION_STEPS
            && a.row.abs_diff(e.row) <= x.radius_cells
            && a.col.abs_diff(e.col) <= x.radius_cells
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_protective_stop_rules_out_the_neighbourhood_for_the_run_as_unplannable_does() {
        use ipc_types::messages::outcome;
        let a = Action {
            rotation_index: 3,
            row: 50,
            col: 60,
            primitive: 0,
        };
        for flags in [outcome::INVALID, outcome::PROTECTIVE_STOP] {
            for changed in [false, true] {
                assert_eq!(
                    Exclusion::after_failure(a, flags, changed),
                    AfterFailure::ForTheRun(Exclusion::unplannable(a))
                );
            }
        }
        assert_eq!(
            Exclusion::after_failure(a, outcome::CONTACT, false),
            AfterFailure::UntilSceneChanges(Exclusion::failed(a))
        );
        assert_eq!(
            Exclusion::after_failure(a, outcome::CONTACT, true),
            AfterFailure::Nothing
        );
    }

    fn a(rotation_index: u32, row: u32, col: u32) -> Action {
        Action {
            rotation_index,
            row,
            col,
            primitive: 0,
        }
    }

    #[test]
    fn exclusion_covers_neighbouring_cells_and_rotations_cyclically() {
        let ex = [Exclusion::failed(a(0, 100, 100))];
        assert!(is_excluded(&a(0, 100, 100), &ex, 16));
        assert!(is_excluded(&a(1, 104, 96), &ex, 16));
        assert!(is_excluded(&a(15, 100, 100), &ex, 16), "cyclic");
        assert!(!is_excluded(&a(2, 100, 100), &ex, 16));
        assert!(!is_excluded(&a(0, 105, 100), &ex, 16));
        assert!(!is_excluded(&a(0, 100, 100), &[], 16));
        let push = Action {
            primitive: ipc_types::messages::primitive::PUSH,
            ..a(0, 100, 100)
        };
        assert!(
            !is_excluded(&push, &ex, 16),
            "a failed grasp rules out no push"
        );
        // An unplannable action rules out a wider neighbourhood.
        let far = a(
            0,
            100 + UNPLANNABLE_RADIUS_CELLS,
            100 - UNPLANNABLE_RADIUS_CELLS,
        );
        assert!(!is_excluded(&far, &ex, 16));
        assert!(is_excluded(
            &far,
            &[Exclusion::unplannable(a(0, 100, 100))],
            16
        ));
        assert!(!is_excluded(
            &a(2, 100, 100),
            &[Exclusion::unplannable(a(0, 100, 100))],
            16
        ));
    }
}
