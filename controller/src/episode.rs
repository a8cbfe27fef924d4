//! The episode loop: observe → choose → grasp (and place) → reward once s′ is seen → log and
//! publish the transition → reset when the workspace looks empty or after repeated failures.
//! The loop is generic over its environment so that it runs in-process in tests; what it is
//! built from lives beside it (observation types, policies, reward, the transitions log);
//! choosing an action (with the plan check) is `episode/choice.rs`, executing one grasp or push
//! `episode/actions.rs`.

mod actions;
mod choice;

pub use choice::MAX_PLAN_REFUSALS;

use rand::SeedableRng;
use serde::{Deserialize, Serialize};

use ipc_types::config::{Config, ControllerMode, ControllerPolicy};
use ipc_types::messages::{outcome, Action, ObjectTruth};
use ipc_types::{pixel_to_world, rotation_to_yaw};

use crate::policy::{self, Policy};
use crate::primitives::Arm;
use crate::servo::{RobotLink, ServoError};

pub use crate::observation::{Heightmap, Observation};
pub use crate::reward::{
    area_lost, heightmap_changed, occupied_cells, push_reward, reward, workspace_empty,
};
use crate::transition_log::append_record;
use ipc_types::records::transition::read_transitions;
/// The record the episode logs and publishes (the [`Environment`] speaks it).
pub use ipc_types::records::transition::TransitionRecord;

/// ε of an iteration: linear from start to end over the decay iterations, then constant.
/// Zero outside training and for every policy but the model's.
pub fn epsilon(iteration: u64, c: &ipc_types::config::ControllerConfig) -> f64 {
    if c.mode != ControllerMode::Train || c.policy != ControllerPolicy::Model {
        return 0.0;
    }
    if c.epsilon_decay_iterations == 0 {
        return c.epsilon_end;
    }
    let f = (iteration as f64 / c.epsilon_decay_iterations as f64).min(1.0);
    c.epsilon_start + (c.epsilon_end - c.epsilon_start) * f
}

/// A primitive's world target: x, y (m), surface z (m, world) and yaw (rad).
pub type WorldTarget = (f64, f64, f64, f64);

/// World grasp target of a heightmap action.
pub fn grasp_target(
    hm: &Heightmap,
    action: &Action,
    num_rotations: u32,
    span_deg: f64,
    table_z: f64,
) -> Option<WorldTarget> {
    let (r, c) = (action.row as usize, action.col as usize);
    if r >= hm.rows || c >= hm.cols || num_rotations == 0 || action.rotation_index >= num_rotations
    {
        return None;
    }
    let (x, y) = pixel_to_world(&hm.workspace, hm.cell_m, r, c);
    let yaw = rotation_to_yaw(
        action.rotation_index as usize,
        num_rotations as usize,
        span_deg,
    );
    Some((x, y, surface_z(hm, r, c, table_z), yaw))
}

/// Half the closed fingers' footprint (m) over which a push takes its height, as VPG's
/// "safe z" (the highest cell within half a 2 cm finger width of the start).
pub const PUSH_FOOTPRINT_HALF_M: f64 = 0.01;

/// World push start (x, y, surface z under the closed fingers, push direction yaw) of a push
/// action: the highest heightmap cell within [`PUSH_FOOTPRINT_HALF_M`] of the start, so the
/// fingers descend beside an object, never into it.
pub fn push_target(
    hm: &Heightmap,
    action: &Action,
    num_rotations: u32,
    span_deg: f64,
    table_z: f64,
) -> Option<WorldTarget> {
    let (x, y, _, yaw) = grasp_target(hm, action, num_rotations, span_deg, table_z)?;
    let k = (PUSH_FOOTPRINT_HALF_M / hm.cell_m).round() as usize;
    let (r, c) = (action.row as usize, action.col as usize);
    let mut z = table_z;
    for rr in r.saturating_sub(k)..=(r + k).min(hm.rows - 1) {
        for cc in c.saturating_sub(k)..=(c + k).min(hm.cols - 1) {
            z = z.max(surface_z(hm, rr, cc, table_z));
        }
    }
    Some((
        x,
        y,
        z,
        ipc_types::messages::primitive::push_direction_rad(action.primitive, yaw),
    ))
}

/// The table height plus the heightmap's (finite, non-negative) height at a cell.
fn surface_z(hm: &Heightmap, row: usize, col: usize, table_z: f64) -> f64 {
    let d = hm.at(row, col);
    table_z
        + if d.is_finite() {
            d.max(0.0) as f64
        } else {
            0.0
        }
}

/// What the episode needs from the rest of the system besides the arm.
pub trait Environment {
    /// Triggers a frame and returns the heightmap and proposal answering it.
    fn observe(&mut self) -> Result<Observation, ServoError>;
    /// Publishes a transition (already logged).
    fn publish(&mut self, rec: &TransitionRecord) -> Result<(), ServoError>;
    /// Resets the scene; false when no one can (a real robot: ask the operator).
    fn reset(&mut self, seed: u64) -> Result<bool, ServoError>;
    /// Clears a protective stop.
    fn clear_protective_stop(&mut self) -> Result<bool, ServoError>;
    /// No reset service (a real robot): ask the operator to refill the workspace and give
    /// them a bounded time to do it.
    fn ask_operator(&mut self, message: &str) -> Result<(), ServoError> {
        tracing::warn!("operator: {message}");
        Ok(())
    }
    /// Sim-only: clears the cell and loads a scene file; `Ok(Err(why))` when refused or when
    /// no one answers (a real robot has no such service).
    fn load_scene(&mut self, path: &str) -> Result<Result<GroundTruth, String>, ServoError> {
        let _ = path;
        Ok(Err("no scene service".into()))
    }
    /// Sim-only, evaluation scoring only: where the objects are. Never used for a decision.
    fn ground_truth(&mut self) -> Result<Result<GroundTruth, String>, ServoError> {
        Ok(Err("no ground-truth service".into()))
    }
    /// Sim-only: every object's pose and size, for the oracle ceiling (not deployable).
    fn object_truth(&mut self) -> Result<Result<Vec<ObjectTruth>, String>, ServoError> {
        Ok(Err("no ground-truth service".into()))
    }
}

/// Where the simulator says the objects are (evaluation scoring only).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct GroundTruth {
    pub total: u32,
    pub in_workspace: u32,
    pub in_bin: u32,
    pub elsewhere: u32,
}

/// The executed action awaiting s′.
#[derive(Debug, Clone)]
struct Pending {
    rec: TransitionRecord,
    contact: bool,
    placed: bool,
    heightmap: Vec<f32>,
    /// The robot restarted under the action: its outcome means nothing; not published.
    discard: bool,
}

/// Counters of an episode run.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EpisodeStats {
    pub transitions: u64,
    /// Grasp attempts: every grasp transition, an unexecutable (invalid) action included,
    /// which counts as a failed attempt. Pushes are not grasp attempts.
    pub attempts: u64,
    /// Push actions (every push transition, an unexecutable one included).
    pub pushes: u64,
    pub grasps_held: u64,
    /// Places the robot judged done (the object still held above the bin when released).
    pub places: u64,
    /// Sim-only, evaluation only: places after which the simulator's ground truth shows one
    /// more object resting in the bin.
    pub places_in_bin_sim_truth: u64,
    pub resets: u64,
    pub invalid: u64,
    pub protective_stops: u64,
    /// Choices passed over because they did not plan (`controller.plan_before_commit`): not
    /// attempts, nothing moved.
    pub plan_refusals: u64,
    /// Actions whose transition was dropped: the robot restarted or was reset under them.
    pub dropped: u64,
}

/// The episode loop state.
pub struct Episode {
    pub config: Config,
    pub iteration: u64,
    pub consecutive_failures: u32,
    pub place_index: u64,
    pub stats: EpisodeStats,
    pub log_path: Option<std::path::PathBuf>,
    policy: Box<dyn Policy>,
    /// Actions that failed on the scene as it is now (cleared when the scene changes) and
    /// actions the arm could not plan in this run (kept until a reset or a new run): greedy
    /// policies do not repeat them (see [`policy::Exclusion`]).
    failed_here: Vec<policy::Exclusion>,
    unplannable: Vec<policy::Exclusion>,
    rng: rand::rngs::StdRng,
    /// The simulator's scene reset put the arm home since the last action: the next action
    /// reads the robot's state first.
    arm_reset: bool,
}

impl Episode {
    pub fn new(config: &Config) -> anyhow::Result<(Episode, Vec<TransitionRecord>)> {
        let c = &config.controller;
        let log_path =
            (!c.transitions_log.is_empty()).then(|| std::path::PathBuf::from(&c.transitions_log));
        let mut iteration = c.start_iteration;
        let mut tail = Vec::new();
        if let Some(p) = &log_path {
            let recs = read_transitions(p)?;
            if let Some(last) = recs.last() {
                iteration = iteration.max(last.iteration + 1);
            }
            let keep = recs.len().saturating_sub(64);
            tail = recs[keep..].to_vec();
        }
        Ok((
            Episode {
                config: config.clone(),
                iteration,
                consecutive_failures: 0,
                place_index: 0,
                stats: EpisodeStats::default(),
                log_path,
                policy: policy::for_config(config),
                failed_here: Vec::new(),
                unplannable: Vec::new(),
                rng: rand::rngs::StdRng::seed_from_u64(c.seed ^ iteration.wrapping_mul(0x9e37)),
                arm_reset: false,
            },
            tail,
        ))
    }

    /// Forgets the previous run's failure history (a new evaluation run on a fresh scene).
    pub fn start_run(&mut self) {
        self.consecutive_failures = 0;
        self.stats = EpisodeStats::default();
        self.failed_here.clear();
        self.unplannable.clear();
    }

    /// Runs until `iterations` transitions were published (0: forever), or in eval mode until
    /// the workspace looks clear or failures run out. Returns the stats.
    pub fn run<L: RobotLink, E: Environment>(
        &mut self,
        arm: &mut Arm<L>,
        env: &mut E,
    ) -> Result<EpisodeStats, ServoError> {
        let limit = self.config.controller.iterations;
        // With a transitions log the target is the log's total, so a controller restarted
        // mid-session (its iteration taken from the log) stops at the same place.
        let limit = match (&self.log_path, limit) {
            (Some(_), n) if n > 0 => {
                let remaining = n.saturating_sub(self.iteration);
                if remaining == 0 {
                    return Ok(self.stats.clone());
                }
                remaining
            }
            (_, n) => n,
        };
        self.run_until(arm, env, limit)
    }

    /// Whether the scripted policy has no action left.
    pub fn script_done(&self) -> bool {
        self.policy.finished()
    }

    /// The stop rule on consecutive failures: training resets after
    /// `max_consecutive_failures`; an evaluation run ends after more than
    /// `eval_max_consecutive_failures`.
    pub fn failures_out(&self) -> bool {
        let c = &self.config.controller;
        if c.mode == ControllerMode::Eval {
            self.consecutive_failures > c.eval_max_consecutive_failures
        } else {
            self.consecutive_failures >= c.max_consecutive_failures
        }
    }

    /// [`Episode::run`] with an explicit transition limit (0: none). In eval mode it returns
    /// when the workspace looks clear in the heightmap, after more than
    /// `eval_max_consecutive_failures` consecutive failures, or after `eval_max_actions`
    /// actions; with the scripted policy, after the last scripted action's transition.
    pub fn run_until<L: RobotLink, E: Environment>(
        &mut self,
        arm: &mut Arm<L>,
        env: &mut E,
        limit: u64,
    ) -> Result<EpisodeStats, ServoError> {
        let c = self.config.controller.clone();
        let eval = c.mode == ControllerMode::Eval;
        arm.retreat()?;
        let mut pending: Option<Pending> = None;
        let mut published = 0u64;
        // The refilled scene's first observation, taken early for the transition that
        // cleared the last one (`controller.bootstrap_across_clearing`).
        let mut refilled: Option<Observation> = None;
        loop {
            if pending.is_none() && self.script_done() {
                return Ok(self.stats.clone());
            }
            let obs = match refilled.take() {
                Some(obs) => obs,
                None => env.observe()?,
            };
            let empty = workspace_empty(&obs.heightmap.depth, c.empty_workspace_cells);
            if let Some(p) = pending.take().filter(|p| {
                if p.discard {
                    self.stats.dropped += 1;
                    tracing::warn!(
                        iteration = p.rec.iteration,
                        "the robot restarted during the action: transition dropped"
                    );
                }
                !p.discard
            }) {
                let changed = heightmap_changed(
                    &p.heightmap,
                    &obs.heightmap.depth,
                    c.change_height_m,
                    c.change_cells,
                );
                let mut rec = p.rec;
                rec.frame_id_s_next = obs.frame_id;
                rec.next_max_q = obs.proposal.max_q;
                if changed {
                    rec.outcome |= outcome::SCENE_CHANGED;
                    self.failed_here.clear();
                }
                rec.reward = if rec.is_push() {
                    let lost = area_lost(
                        &p.heightmap,
                        &obs.heightmap.depth,
                        c.change_height_m,
                        c.push_loss_cells,
                    );
                    if lost {
                        rec.outcome |= outcome::AREA_LOST;
                    }
                    push_reward(changed, lost)
                } else {
                    reward(p.contact, p.placed)
                };
                if p.placed {
                    self.consecutive_failures = 0;
                } else {
                    self.consecutive_failures += 1;
                    let action = rec.action();
                    match policy::Exclusion::after_failure(action, rec.outcome, changed) {
                        policy::AfterFailure::ForTheRun(e) => self.unplannable.push(e),
                        policy::AfterFailure::UntilSceneChanges(e) => self.failed_here.push(e),
                        policy::AfterFailure::Nothing => {}
                    }
                }
                let failures_out = self.failures_out();
                let reset = !eval && (empty || failures_out);
                if reset {
                    rec.outcome |= outcome::RESET_AFTER;
                }
                // The place that cleared the scene bootstraps on the refilled one: reset now
                // (seeded as the reset below would be, after this transition's iteration).
                let reset_early = reset && empty && p.placed && c.bootstrap_across_clearing;
                if reset_early && self.reset_scene(env, self.iteration + 1)? {
                    let fresh = env.observe()?;
                    rec.frame_id_s_next = fresh.frame_id;
                    rec.next_max_q = fresh.proposal.max_q;
                    refilled = Some(fresh);
                }
                rec.stamp_ns = ipc_types::time::monotonic_ns();
                rec.set_flags();
                if let Some(path) = &self.log_path {
                    append_record(path, &rec).map_err(|e| ServoError::Link(e.to_string()))?;
                }
                env.publish(&rec)?;
                tracing::info!(
                    iteration = rec.iteration,
                    reward = rec.reward,
                    flags = ?rec.flags,
                    "transition"
                );
                self.stats.transitions += 1;
                if rec.is_push() {
                    self.stats.pushes += 1;
                } else {
                    self.stats.attempts += 1;
                }
                published += 1;
                self.iteration += 1;
                if limit > 0 && published >= limit {
                    return Ok(self.stats.clone());
                }
                if eval && (empty || failures_out) {
                    log_run_end(&obs.heightmap.depth, empty, &c);
                    return Ok(self.stats.clone());
                }
                if eval && c.eval_max_actions > 0 && published >= c.eval_max_actions as u64 {
                    tracing::warn!(
                        actions = published,
                        "evaluation run stopped at eval_max_actions"
                    );
                    return Ok(self.stats.clone());
                }
                if self.script_done() {
                    return Ok(self.stats.clone());
                }
                if reset {
                    if !reset_early {
                        self.reset_scene(env, self.iteration)?;
                    }
                    continue;
                }
            } else if eval && empty {
                log_run_end(&obs.heightmap.depth, empty, &c);
                return Ok(self.stats.clone());
            }
            pending = Some(self.act(arm, env, &obs)?);
        }
    }

    /// A training reset: the simulator's reset service seeded from `seed_iteration`, else the
    /// operator is asked to refill the workspace. Whether the service reset it.
    fn reset_scene<E: Environment>(
        &mut self,
        env: &mut E,
        seed_iteration: u64,
    ) -> Result<bool, ServoError> {
        self.stats.resets += 1;
        self.consecutive_failures = 0;
        self.failed_here.clear();
        self.unplannable.clear();
        let seed = self.config.controller.seed.wrapping_add(seed_iteration);
        if env.reset(seed)? {
            self.arm_reset = true;
            return Ok(true);
        }
        env.ask_operator("no scene reset service: refill the workspace (the robot carries on)")?;
        Ok(false)
    }

    /// Sim-only, evaluation only: where the objects are now (scoring, never a decision).
    fn truth_for_scoring<E: Environment>(
        &self,
        env: &mut E,
    ) -> Result<Option<GroundTruth>, ServoError> {
        if self.config.controller.mode != ControllerMode::Eval {
            return Ok(None);
        }
        Ok(env.ground_truth()?.ok())
    }

    /// Sim-only, evaluation only: objects resting in the bin now (scoring, never a decision).
    fn in_bin_sim_truth<E: Environment>(&self, env: &mut E) -> Result<Option<u32>, ServoError> {
        Ok(self.truth_for_scoring(env)?.map(|gt| gt.in_bin))
    }

    fn act<L: RobotLink, E: Environment>(
        &mut self,
        arm: &mut Arm<L>,
        env: &mut E,
        obs: &Observation,
    ) -> Result<Pending, ServoError> {
        if std::mem::take(&mut self.arm_reset) {
            // The reset moved the arm home: take that state now, so that the choice plans
            // from where the arm is and the jump is not read as a restart under this action
            // (which would drop it).
            arm.servo.sync()?;
        }
        let c = &self.config;
        let eps = epsilon(self.iteration, &c.controller);
        let (rotations, span) = if obs.proposal.num_rotations > 0 {
            (obs.proposal.num_rotations, obs.proposal.rotation_span_deg)
        } else {
            (c.model.num_rotations, c.model.rotation_span_deg)
        };
        let (choice, target) = self.choose(arm, env, obs, eps, rotations, span)?;
        let mut rec = TransitionRecord {
            iteration: self.iteration,
            frame_id_s: obs.frame_id,
            frame_id_s_next: 0,
            rotation_index: choice.action.rotation_index,
            row: choice.action.row,
            col: choice.action.col,
            reward: 0.0,
            predicted_q: choice.predicted_q,
            next_max_q: 0.0,
            epsilon: eps as f32,
            outcome: if choice.explored {
                outcome::EXPLORED
            } else {
                0
            },
            flags: Vec::new(),
            target: None,
            motion_time_s: 0.0,
            stamp_ns: 0,
            knocked_out_sim_truth: None,
            primitive: choice.action.primitive,
            phases_s: Vec::new(),
        };
        let mut pending = Pending {
            rec: rec.clone(),
            contact: false,
            placed: false,
            heightmap: obs.heightmap.depth.clone(),
            discard: false,
        };
        let truth_before = self.truth_for_scoring(env)?;
        let t0 = arm.motion_time_s;
        arm.clear_phases();
        let resyncs = arm.servo.stats().resyncs;
        let stop = if choice.action.is_push() {
            self.execute_push(arm, obs, &choice.action, rotations, span, &mut rec)?
        } else {
            self.execute_grasp(arm, env, obs, target, &mut rec, &mut pending)?
        };
        arm.servo.clear_tag();
        if arm.servo.stats().resyncs != resyncs {
            // The robot restarted (sim-server restart) or was reset under the action: start
            // again from its measured state, at home, and forget this transition.
            pending.discard = true;
            match arm.retreat() {
                Err(ServoError::Terminated) => return Err(ServoError::Terminated),
                Err(e) => tracing::warn!("could not return home after the robot restarted: {e}"),
                Ok(_) => {}
            }
            rec.motion_time_s = arm.motion_time_s - t0;
            pending.rec = rec;
            return Ok(pending);
        }
        if stop {
            rec.outcome |= outcome::PROTECTIVE_STOP;
            self.stats.protective_stops += 1;
            tracing::warn!("protective stop: clearing it and returning home");
            if env.clear_protective_stop()? {
                arm.servo.protective_stop_cleared();
                match arm.retreat() {
                    Err(ServoError::Terminated) => return Err(ServoError::Terminated),
                    Ok(true) => {}
                    Ok(false) => {
                        tracing::warn!("stopped again on the way back after a protective stop")
                    }
                    Err(e) => tracing::warn!("could not return after a protective stop: {e}"),
                }
            }
        }
        if let (Some(before), Some(after)) = (truth_before, self.truth_for_scoring(env)?) {
            let out = after.elsewhere.saturating_sub(before.elsewhere);
            rec.knocked_out_sim_truth = Some(out);
            if out > 0 {
                tracing::info!(
                    objects = out,
                    outcome = rec.outcome,
                    before = ?before,
                    after = ?after,
                    "objects left the workspace during this action (sim truth, scoring only)"
                );
            }
        }
        rec.motion_time_s = arm.motion_time_s - t0;
        rec.phases_s = arm.take_phases();
        pending.rec = rec;
        Ok(pending)
    }
}

/// Why an evaluation run ended, with the occupied area the empty test saw: a run that ends
/// "empty" with an object left shows here as a count just under the threshold.
fn log_run_end(depth: &[f32], empty: bool, c: &ipc_types::config::ControllerConfig) {
    let cells = occupied_cells(depth, crate::reward::EMPTY_HEIGHT_M);
    if empty {
        tracing::info!(
            occupied_cells = cells,
            threshold = c.empty_workspace_cells,
            "evaluation run ends: the workspace looks empty"
        );
    } else {
        tracing::info!(
            occupied_cells = cells,
            failures = c.eval_max_consecutive_failures,
            "evaluation run ends: consecutive failures"
        );
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::servo::fake::FakeRobot;

    fn hm_with_block(row: usize, col: usize, half: usize, h: f32) -> Heightmap {
        Heightmap::with_blocks(&[(row, col)], half, h)
    }

    #[test]
    fn epsilon_decays_linearly_then_holds_and_is_zero_in_eval() {
        let mut c = Config::default().controller;
        assert_eq!(epsilon(0, &c), 0.5);
        assert!((epsilon(1000, &c) - 0.3).abs() < 1e-12);
        assert!((epsilon(5000, &c) - 0.1).abs() < 1e-12);
        c.mode = ControllerMode::Eval;
        assert_eq!(epsilon(0, &c), 0.0);
    }

    #[test]
    fn a_push_starts_at_its_cell_at_the_highest_surface_under_the_fingers_along_its_direction() {
        // A 4 cm block whose edge is 3 cells (6 mm) from the start cell: inside the fingers'
        // 1 cm half-footprint, so the push goes over it; 8 cells away it goes down to the table.
        let hm = hm_with_block(100, 120, 8, 0.04);
        let near = Action {
            rotation_index: 4,
            row: 100,
            col: 131,
            primitive: ipc_types::messages::primitive::PUSH,
        };
        let (x, y, z, d) = push_target(&hm, &near, 16, 180.0, 0.0).unwrap();
        assert!((x - (0.276 + 131.5 * 0.002)).abs() < 1e-12);
        assert!((y - (-0.224 + 100.5 * 0.002)).abs() < 1e-12);
        assert!((z - 0.04).abs() < 1e-6, "{z}");
        assert!((d - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let far = Action {
            col: 136,
            primitive: ipc_types::messages::primitive::PUSH_BACK,
            ..near
        };
        let (_, _, z, d) = push_target(&hm, &far, 16, 180.0, 0.0).unwrap();
        assert_eq!(z, 0.0, "beside the block: the table");
        assert!(
            (d - 5.0 * std::f64::consts::FRAC_PI_4).abs() < 1e-12,
            "push back: yaw + π"
        );
        assert!(push_target(&hm, &Action { row: 224, ..near }, 16, 180.0, 0.0).is_none());
    }

    #[test]
    fn pixel_and_rotation_map_to_a_grasp_target() {
        let hm = hm_with_block(100, 120, 8, 0.04);
        let a = Action {
            rotation_index: 4,
            row: 100,
            col: 120,
            primitive: 0,
        };
        let (x, y, z, yaw) = grasp_target(&hm, &a, 16, 180.0, 0.0).unwrap();
        assert!((x - (0.276 + 120.5 * 0.002)).abs() < 1e-12);
        assert!((y - (-0.224 + 100.5 * 0.002)).abs() < 1e-12);
        assert!((z - 0.04).abs() < 1e-6);
        assert!((yaw - std::f64::consts::FRAC_PI_4).abs() < 1e-12);
        let bad = Action { row: 224, ..a };
        assert!(grasp_target(&hm, &bad, 16, 180.0, 0.0).is_none());
    }

    /// A scene of one block that a grasp at its centre removes.
    struct FakeEnv {
        block: Option<(usize, usize)>,
        frame: u64,
        published: Vec<TransitionRecord>,
        resets: u32,
        reset_seeds: Vec<u64>,
        grasp_holds: bool,
        /// The proposal's max Q once the scene was reset (0.7 before).
        max_q_after_reset: f32,
    }

    impl FakeEnv {
        fn new(grasp_holds: bool) -> FakeEnv {
            FakeEnv {
                block: Some((112, 112)),
                frame: 0,
                published: vec![],
                resets: 0,
                reset_seeds: vec![],
                grasp_holds,
                max_q_after_reset: 0.7,
            }
        }
    }

    /// No exploration, `iterations` transitions.
    pub(super) fn greedy_config(iterations: u64) -> Config {
        let mut config = Config::default();
        config.controller.epsilon_start = 0.0;
        config.controller.epsilon_end = 0.0;
        config.controller.iterations = iterations;
        config
    }

    impl Environment for FakeEnv {
        fn observe(&mut self) -> Result<Observation, ServoError> {
            self.frame += 1;
            let hm = match self.block {
                Some((r, c)) => hm_with_block(r, c, 12, 0.04),
                None => hm_with_block(10, 10, 1, 0.0),
            };
            let (r, c) = self.block.unwrap_or((112, 112));
            let max_q = if self.resets > 0 {
                self.max_q_after_reset
            } else {
                0.7
            };
            let mut o = Observation::fake(self.frame, hm, r, c, max_q);
            o.stamps.proposal_received_ns = 1;
            Ok(o)
        }
        fn publish(&mut self, rec: &TransitionRecord) -> Result<(), ServoError> {
            self.published.push(rec.clone());
            Ok(())
        }
        fn reset(&mut self, seed: u64) -> Result<bool, ServoError> {
            self.resets += 1;
            self.reset_seeds.push(seed);
            self.block = Some((112, 112));
            Ok(true)
        }
        fn clear_protective_stop(&mut self) -> Result<bool, ServoError> {
            Ok(true)
        }
    }

    #[test]
    fn with_a_log_the_iteration_target_is_the_logs_total_across_restarts() {
        let dir = crate::test_dir("ctl-target");
        let log = dir.join("t.jsonl");
        let mut config = greedy_config(5);
        config.controller.transitions_log = log.display().to_string();
        let fresh_arm = |config: &Config| Arm::new(FakeRobot::for_config(config), config);
        let mut env = FakeEnv::new(false);
        // A first controller logs 3 transitions, then "dies".
        let (mut ep, _) = Episode::new(&config).unwrap();
        ep.run_until(&mut fresh_arm(&config), &mut env, 3).unwrap();
        assert_eq!(read_transitions(&log).unwrap().len(), 3);
        // Its restart continues from the log and stops at the same total.
        let (mut ep, _) = Episode::new(&config).unwrap();
        assert_eq!(ep.iteration, 3);
        let stats = ep.run(&mut fresh_arm(&config), &mut env).unwrap();
        assert_eq!(stats.transitions, 2);
        let its: Vec<u64> = read_transitions(&log)
            .unwrap()
            .iter()
            .map(|r| r.iteration)
            .collect();
        assert_eq!(its, vec![0, 1, 2, 3, 4]);
        // A controller started on a complete log does nothing.
        let (mut ep, _) = Episode::new(&config).unwrap();
        assert_eq!(
            ep.run(&mut fresh_arm(&config), &mut env)
                .unwrap()
                .transitions,
            0
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// [`FakeEnv`] whose block is gone once a place is published (with `grasp_holds`): the
    /// fake robot holds whatever it closes on, and the scene loses the block it closed on.
    struct Clearing<'a>(&'a mut FakeEnv);
    impl Environment for Clearing<'_> {
        fn observe(&mut self) -> Result<Observation, ServoError> {
            self.0.observe()
        }
        fn publish(&mut self, r: &TransitionRecord) -> Result<(), ServoError> {
            if r.outcome & outcome::PLACED != 0 && self.0.grasp_holds {
                self.0.block = None;
            }
            self.0.publish(r)
        }
        fn reset(&mut self, s: u64) -> Result<bool, ServoError> {
            self.0.reset(s)
        }
        fn clear_protective_stop(&mut self) -> Result<bool, ServoError> {
            Ok(true)
        }
    }

    #[test]
    fn the_place_that_clears_the_scene_bootstraps_on_the_refilled_one_when_asked() {
        let run = |across: bool| {
            let mut config = greedy_config(3);
            config.controller.bootstrap_across_clearing = across;
            let mut arm = Arm::new(FakeRobot::for_config(&config), &config);
            arm.servo.link_mut().object_width_m = Some(0.04);
            let mut env = FakeEnv::new(true);
            env.max_q_after_reset = 0.9;
            let (mut ep, _) = Episode::new(&config).unwrap();
            ep.run(&mut arm, &mut Clearing(&mut env)).unwrap();
            env
        };
        let off = run(false);
        let on = run(true);
        // The second place is the first that leaves the workspace empty (the first place is
        // published while the next frame still shows its block): it asks for a reset, and so
        // does the third, on the refilled one-block scene.
        for env in [&off, &on] {
            let p = &env.published;
            assert_eq!(p.len(), 3);
            assert!(
                p[1].flags.contains(&"placed".to_string()),
                "{:?}",
                p[1].flags
            );
            assert!(p[0].outcome & outcome::RESET_AFTER == 0);
            assert!(p[1].outcome & outcome::RESET_AFTER != 0);
        }
        // Off, the run stops at its limit before the third's reset; on, that reset came before
        // the third was published. The first is seeded the same either way.
        assert_eq!(off.reset_seeds.len(), 1);
        assert_eq!(on.reset_seeds.len(), 2);
        assert_eq!(off.reset_seeds[0], on.reset_seeds[0]);
        // Off: s′ is the empty workspace, the refilled scene comes after it; on: s′ is the
        // refilled scene, which the next transition starts from.
        assert!(off.published[2].frame_id_s > off.published[1].frame_id_s_next);
        assert_eq!(off.published[1].next_max_q, 0.7);
        assert_eq!(on.published[1].frame_id_s_next, on.published[2].frame_id_s);
        assert_eq!(on.published[1].next_max_q, 0.9);
    }

    /// [`Clearing`] whose reset also puts the arm home at the same tick, as the simulator's
    /// reset does.
    struct ResettingArm<'a>(
        Clearing<'a>,
        std::rc::Rc<std::cell::RefCell<FakeRobot>>,
        crate::kinematics::Joints,
    );
    impl Environment for ResettingArm<'_> {
        fn observe(&mut self) -> Result<Observation, ServoError> {
            self.0.observe()
        }
        fn publish(&mut self, r: &TransitionRecord) -> Result<(), ServoError> {
            self.0.publish(r)
        }
        fn reset(&mut self, s: u64) -> Result<bool, ServoError> {
            let reset = self.0.reset(s)?;
            self.1.borrow_mut().reset_arm(self.2);
            Ok(reset)
        }
        fn clear_protective_stop(&mut self) -> Result<bool, ServoError> {
            Ok(true)
        }
    }

    #[test]
    fn the_action_after_a_scene_reset_that_moved_the_arm_home_is_kept() {
        let config = greedy_config(3);
        let robot = std::rc::Rc::new(std::cell::RefCell::new(FakeRobot::for_config(&config)));
        robot.borrow_mut().object_width_m = Some(0.04);
        let mut arm = Arm::new(crate::servo::fake::SharedRobot(robot.clone()), &config);
        let mut env = FakeEnv::new(true);
        let (mut ep, _) = Episode::new(&config).unwrap();
        let home = config.robot.home_joint_positions_rad;
        let stats = ep
            .run(
                &mut arm,
                &mut ResettingArm(Clearing(&mut env), robot.clone(), home),
            )
            .unwrap();
        // The second place clears the scene and resets it (see the test above); the arm,
        // over the bin, jumps home. The third action starts from there and is published.
        assert_eq!(env.resets, 1);
        assert!(arm.servo.stats().resyncs >= 1, "the jump was seen");
        assert_eq!(stats.dropped, 0);
        assert_eq!(env.published.len(), 3);
        assert_eq!(stats.transitions, 3);
    }

    #[test]
    fn greedy_episode_places_then_resets_when_the_table_is_clear() {
        let config = greedy_config(3);
        let mut arm = Arm::new(FakeRobot::for_config(&config), &config);
        let mut env = FakeEnv::new(true);
        let (mut ep, tail) = Episode::new(&config).unwrap();
        assert!(tail.is_empty());
        // The fake robot holds whatever it closes on; the fake scene loses its block when the
        // gripper closed on it, emulated here by holding 4 cm and clearing the block.
        arm.servo.link_mut().object_width_m = Some(0.04);
        let stats = ep.run(&mut arm, &mut Clearing(&mut env)).unwrap();
        assert_eq!(stats.transitions, 3);
        let p = &env.published;
        assert_eq!(p.len(), 3);
        assert_eq!(
            p.iter().map(|r| r.iteration).collect::<Vec<_>>(),
            vec![0, 1, 2]
        );
        // Each transition's s′ is the next transition's s, except across a reset (the next
        // s is the freshly reset scene).
        for w in p.windows(2) {
            if w[0].outcome & outcome::RESET_AFTER == 0 {
                assert_eq!(w[0].frame_id_s_next, w[1].frame_id_s);
            } else {
                assert!(w[1].frame_id_s > w[0].frame_id_s_next);
            }
        }
        assert_eq!(p[0].reward, 1.0);
        assert!(p[0].flags.contains(&"placed".to_string()));
        assert_eq!(p[0].next_max_q, 0.7);
        // The first place was published before the scene emptied; the next observation's
        // workspace is empty, so the second transition asks for a reset.
        assert!(env.resets >= 1);
        assert!(p.iter().any(|r| r.outcome & outcome::RESET_AFTER != 0));
        assert_eq!(arm.servo.stats().protective_stops, 0);
        // Every command of the first motion carries the frame it derives from.
        let first = arm
            .servo
            .link()
            .commands
            .iter()
            .find(|c| c.source_frame_id != 0)
            .unwrap();
        assert_eq!(first.source_frame_id, 1);
        assert!(first.stamps.first_setpoint_ns != 0);
    }
}

#[cfg(test)]
mod policy_tests {
    use super::*;
    use crate::primitives::tests::lowest_commanded_z;
    use crate::primitives::GraspOutcome;
    use crate::servo::fake::FakeRobot;
    use ipc_types::{yaw_to_rotation, WorkspaceBounds};

    /// One 5 cm block at cells (100..=124, 100..=124), 4 cm high; it never moves.
    #[derive(Default)]
    struct OneBlock {
        frame: u64,
        published: Vec<TransitionRecord>,
        /// The proposal is an empty corner, with Q-maps that rank the block's centre second.
        mapped: bool,
        /// With `mapped`: the block shifts after every action (a change without contact).
        shift_each_frame: bool,
        /// A robot without the sim-only reset service: what the operator was asked.
        no_reset: bool,
        asked: Vec<String>,
    }

    impl Environment for OneBlock {
        fn observe(&mut self) -> Result<Observation, ServoError> {
            self.frame += 1;
            let hm = Heightmap::with_blocks(&[(112, 112)], 12, 0.04);
            let mut o = Observation::fake(self.frame, hm, 3, 3, 0.0);
            if !self.mapped {
                return Ok(o);
            }
            if self.shift_each_frame {
                let k = (o.frame_id as usize % 2) * 40;
                o.heightmap.depth.iter_mut().for_each(|d| *d = 0.0);
                for r in (40 + k)..(70 + k) {
                    for c in 20..50 {
                        o.heightmap.depth[r * 224 + c] = 0.04;
                    }
                }
            }
            let n = 224 * 224;
            let mut q = vec![0.0f32; 16 * n];
            q[3 * 224 + 3] = 0.9; // rotation 0, (3, 3): the proposal, empty table
            q[112 * 224 + 112] = 0.8; // rotation 0, the block's centre
            o.qmaps = q;
            o.proposal.q = 0.9;
            Ok(o)
        }
        fn publish(&mut self, rec: &TransitionRecord) -> Result<(), ServoError> {
            self.published.push(rec.clone());
            Ok(())
        }
        fn reset(&mut self, _seed: u64) -> Result<bool, ServoError> {
            Ok(!self.no_reset)
        }
        fn clear_protective_stop(&mut self) -> Result<bool, ServoError> {
            Ok(true)
        }
        fn ask_operator(&mut self, message: &str) -> Result<(), ServoError> {
            self.asked.push(message.to_string());
            Ok(())
        }
    }

    /// Runs an episode of `config` on `env` with a fresh fake arm.
    fn run_on(config: &Config, env: &mut OneBlock) -> EpisodeStats {
        let (mut ep, _) = Episode::new(config).unwrap();
        ep.run(&mut arm(config), env).unwrap()
    }

    fn arm(config: &Config) -> Arm<FakeRobot> {
        Arm::new(FakeRobot::for_config(config), config)
    }

    #[test]
    fn scripted_actions_run_in_order_exactly_and_end_the_episode() {
        let mut config = Config::default();
        config.controller.policy = ControllerPolicy::Scripted;
        let (bx, by) = pixel_to_world(&WorkspaceBounds::DEFAULT, 0.002, 112, 112);
        config.controller.scripted_actions = vec![[bx, by, 0.3], [0.8, 0.0, 0.0], [0.4, 0.15, 1.0]];
        let mut arm = arm(&config);
        arm.servo.link_mut().object_width_m = Some(0.05);
        let mut env = OneBlock::default();
        let (mut ep, _) = Episode::new(&config).unwrap();
        let stats = ep.run(&mut arm, &mut env).unwrap();
        assert_eq!(
            stats.transitions, 3,
            "iterations = 0, but the script ends it"
        );
        let p = &env.published;
        let t0 = p[0].target.unwrap();
        assert_eq!(
            [t0[0], t0[1], t0[3]],
            [bx, by, 0.3],
            "the scripted pose, exactly"
        );
        assert!(
            (t0[2] - 0.04).abs() < 1e-6,
            "surface height from the heightmap"
        );
        assert_eq!((p[0].row, p[0].col), (112, 112));
        assert_eq!(p[0].rotation_index, yaw_to_rotation(0.3, 16, 180.0) as u32);
        assert_eq!(
            p[0].epsilon, 0.0,
            "no exploration for a scripted policy in training"
        );
        assert_eq!(p[0].reward, 1.0);
        assert!(
            p[1].outcome & outcome::INVALID != 0,
            "outside the workspace"
        );
        assert!(p[1].target.is_none());
        assert_eq!(
            stats.attempts, 3,
            "the unexecutable action counts as a failed attempt"
        );
        assert_eq!(stats.invalid, 1);
        assert_eq!(p[2].target.unwrap()[2], 0.0, "empty table");
        assert_eq!(arm.servo.stats().protective_stops, 0);
    }

    #[test]
    fn a_grasp_whose_open_finger_would_land_on_a_block_descends_no_lower_than_its_top() {
        // The tool point 5 cm beside the 4 cm block, closing along x: one open finger
        // (4.25–5.45 cm out) stands over the block; the tool point over bare table.
        let (bx, by) = pixel_to_world(&WorkspaceBounds::DEFAULT, 0.002, 112, 112);
        let run = |clearance_m: f64, yaw: f64| {
            let mut config = Config::default();
            config.controller.policy = ControllerPolicy::Scripted;
            config.controller.finger_clearance_m = clearance_m;
            config.controller.scripted_actions = vec![[bx - 0.05, by, yaw]];
            let mut arm = arm(&config);
            let mut env = OneBlock::default();
            let (mut ep, _) = Episode::new(&config).unwrap();
            ep.run(&mut arm, &mut env).unwrap();
            (lowest_commanded_z(&arm), env.published[0].clone())
        };
        let (z, rec) = run(0.005, 0.0);
        assert!(
            (z - 0.045).abs() < 1e-3,
            "fingertips stop 5 mm over the block: {z}"
        );
        assert!(rec.outcome & outcome::FINGERS_RAISED != 0);
        assert!(rec.flags.contains(&"fingers_raised".to_string()));
        assert_eq!(
            rec.target.unwrap()[2],
            0.0,
            "the target is still the table's surface"
        );
        // Turned a quarter, the fingers close along y and stand beside the block: no change.
        let (z, rec) = run(0.005, std::f64::consts::FRAC_PI_2);
        assert!(z < 0.01, "down to the table clearance: {z}");
        assert!(rec.outcome & outcome::FINGERS_RAISED == 0);
        // The check off: the finger is driven down onto the block as before.
        let (z, rec) = run(-1.0, 0.0);
        assert!(z < 0.01, "{z}");
        assert!(rec.outcome & outcome::FINGERS_RAISED == 0);
    }

    #[test]
    fn a_guarded_grasp_onto_the_block_stops_on_its_top_and_is_flagged() {
        // As above, one open finger over the 4 cm block; the robot feels the block's top.
        let (bx, by) = pixel_to_world(&WorkspaceBounds::DEFAULT, 0.002, 112, 112);
        let run = |guard_force_n: f64| {
            let mut config = Config::default();
            config.controller.policy = ControllerPolicy::Scripted;
            config.controller.guard_force_n = guard_force_n;
            config.controller.scripted_actions = vec![[bx - 0.05, by, 0.0]];
            let mut arm = arm(&config);
            arm.servo.link_mut().contact = Some(crate::servo::fake::FakeContact {
                kin: crate::kinematics::Kinematics::from_config(&config.robot),
                surface_z_m: 0.04,
                stiffness_n_per_m: 20_000.0,
            });
            let mut env = OneBlock::default();
            let (mut ep, _) = Episode::new(&config).unwrap();
            ep.run(&mut arm, &mut env).unwrap();
            (lowest_commanded_z(&arm), env.published[0].clone())
        };
        let (z, rec) = run(30.0);
        assert!(z > 0.034 && z < 0.04, "stopped on the block's top: {z}");
        assert!(rec.outcome & outcome::FORCE_STOPPED != 0);
        assert!(rec.flags.contains(&"force_stopped".to_string()));
        // Unguarded, the (fake) robot lets the finger be driven on down.
        let (z, rec) = run(0.0);
        assert!(z < 0.01, "{z}");
        assert!(rec.outcome & outcome::FORCE_STOPPED == 0);
    }

    #[test]
    fn a_guard_watching_the_palm_slows_down_before_the_palm_meets_a_tall_neighbour() {
        // The 4 cm block under the tool point, between the open fingers, and a 12 cm pillar
        // 3.6–4 cm out along the closing axis: inside the pads (4.25 cm), under the palm (6 cm).
        let mut hm = Heightmap::with_blocks(&[(112, 112)], 12, 0.04);
        for r in 110..=113 {
            for c in 130..=132 {
                hm.depth[r * hm.cols + c] = 0.12;
            }
        }
        let (x, y) = pixel_to_world(&WorkspaceBounds::DEFAULT, 0.002, 112, 112);
        let obs = Observation::fake(1, hm, 112, 112, 0.7);
        let floor = |watch: bool| {
            let mut config = Config::default();
            config.controller.guard_watches_palm = watch;
            let (ep, _) = Episode::new(&config).unwrap();
            let h = ep.fingertips(&arm(&config), &obs, x, y, 0.04, 0.0);
            (h.floor_z, h.tip_z)
        };
        let (fingers_only, tip_z) = floor(false);
        assert_eq!(fingers_only, Some(0.0), "nothing under the fingers");
        let (with_palm, tip_z_too) = floor(true);
        let palm_meets = 0.12 - (0.145 - 0.09); // the pillar's top less the fingers' length
        assert!(
            (with_palm.unwrap() - palm_meets).abs() < 1e-6,
            "{with_palm:?}"
        );
        assert_eq!(tip_z, tip_z_too, "the grasp's depth is unchanged");
        assert!(
            tip_z < palm_meets,
            "the palm meets the pillar before the tips reach {tip_z}"
        );
    }

    #[test]
    fn without_a_reset_service_the_operator_is_asked_and_the_episode_carries_on() {
        let mut config = Config::default();
        config.controller.max_consecutive_failures = 2;
        config.controller.iterations = 5;
        let mut env = OneBlock {
            no_reset: true,
            ..Default::default()
        };
        let stats = run_on(&config, &mut env);
        assert_eq!(stats.transitions, 5);
        assert_eq!(
            env.asked.len(),
            2,
            "after failures 2 and 4: {:?}",
            env.asked
        );
        assert!(env.asked[0].contains("refill"));
    }

    #[test]
    fn a_robot_restart_during_an_action_drops_its_transition_and_carries_on() {
        let mut config = Config::default();
        config.controller.iterations = 2;
        let mut arm = arm(&config);
        let home = config.robot.home_joint_positions_rad;
        // Well inside the first grasp (the retreat at start takes a few ticks).
        arm.servo.link_mut().restart_at(200, home);
        let mut env = OneBlock::default();
        let (mut ep, _) = Episode::new(&config).unwrap();
        let stats = ep.run(&mut arm, &mut env).unwrap();
        assert_eq!(arm.servo.stats().resyncs, 1);
        assert_eq!(stats.transitions, 2);
        let p = &env.published;
        assert_eq!(
            p.iter().map(|r| r.iteration).collect::<Vec<_>>(),
            vec![0, 1]
        );
        // The first published action was observed after the restart.
        assert!(p[0].frame_id_s >= 2, "{:?}", p[0]);
        assert!(p.iter().all(|r| r.outcome & outcome::PROTECTIVE_STOP == 0));
        assert_eq!(arm.servo.link_mut().state.protective_stop, 0);
    }

    #[test]
    fn a_greedy_action_that_failed_on_an_unchanged_scene_is_not_repeated() {
        let config = super::tests::greedy_config(3);
        let mut env = OneBlock {
            mapped: true,
            shift_each_frame: false,
            ..Default::default()
        };
        run_on(&config, &mut env);
        let p = &env.published;
        assert_eq!((p[0].row, p[0].col), (3, 3), "the proposal first");
        assert_eq!(p[0].reward, 0.0);
        assert!(p[0].outcome & outcome::SCENE_CHANGED == 0);
        // Before the fix the same argmax came back until the failure limit ended the run.
        assert_eq!(
            (p[1].row, p[1].col),
            (112, 112),
            "then the next best elsewhere"
        );
        assert!((p[1].predicted_q - 0.8).abs() < 1e-6);
    }

    #[test]
    fn with_plan_before_commit_a_grasp_that_does_not_plan_is_passed_over_before_anything_moves() {
        let mut config = super::tests::greedy_config(1);
        // The arm may not go where the proposal is (the empty corner, cell (3, 3), x 0.283 m):
        // its workspace starts 2 cm further out than the heightmap's.
        let mut arm_config = config.clone();
        arm_config.workspace.bounds.x_min_m += 0.02;
        for plan_first in [false, true] {
            config.controller.plan_before_commit = plan_first;
            let mut env = OneBlock {
                mapped: true,
                ..Default::default()
            };
            let (mut ep, _) = Episode::new(&config).unwrap();
            let stats = ep.run(&mut arm(&arm_config), &mut env).unwrap();
            let p = &env.published;
            assert_eq!((stats.transitions, stats.attempts), (1, 1));
            if plan_first {
                assert_eq!((p[0].row, p[0].col), (112, 112), "the next best that plans");
                assert!(p[0].outcome & outcome::INVALID == 0, "{:?}", p[0].flags);
                assert_eq!((stats.plan_refusals, stats.invalid), (1, 0));
            } else {
                assert_eq!((p[0].row, p[0].col), (3, 3), "the proposal, refused");
                assert!(p[0].outcome & outcome::INVALID != 0);
                assert_eq!((stats.plan_refusals, stats.invalid), (0, 1));
            }
        }
    }

    #[test]
    fn with_plan_before_commit_a_scene_where_nothing_plans_still_records_its_failed_attempt() {
        let mut config = super::tests::greedy_config(1);
        config.controller.plan_before_commit = true;
        let mut arm_config = config.clone();
        arm_config.workspace.bounds.x_min_m = 0.9; // nothing on the heightmap is in it
        let mut env = OneBlock {
            mapped: true,
            ..Default::default()
        };
        let (mut ep, _) = Episode::new(&config).unwrap();
        let stats = ep.run(&mut arm(&arm_config), &mut env).unwrap();
        assert_eq!(stats.plan_refusals, MAX_PLAN_REFUSALS as u64);
        assert_eq!((stats.attempts, stats.invalid), (1, 1));
        assert!(env.published[0].outcome & outcome::INVALID != 0);
    }

    #[test]
    fn a_scene_change_without_contact_earns_no_reward_but_is_flagged() {
        let mut config = Config::default();
        config.controller.iterations = 2;
        let mut env = OneBlock {
            mapped: true,
            shift_each_frame: true,
            ..Default::default()
        };
        run_on(&config, &mut env);
        let p = &env.published;
        assert!(p[0].outcome & outcome::SCENE_CHANGED != 0, "{:?}", p[0]);
        assert!(p[0].outcome & outcome::CONTACT == 0);
        // The paper: 0.5 only for a failed grasp that touched an object (was 0.5 here).
        assert_eq!(p[0].reward, 0.0);
    }

    #[test]
    fn an_invalid_action_with_the_arm_low_over_the_table_lifts_it_out_first() {
        let mut config = Config::default();
        config.controller.policy = ControllerPolicy::Scripted;
        config.controller.scripted_actions = vec![[0.8, 0.0, 0.0]];
        // Left 2 cm over the table by a stop: from here every approach is refused.
        let kin = crate::kinematics::Kinematics::from_config(&config.robot);
        let low = crate::kinematics::GraspPose::new(0.5, 0.05, 0.02, 0.3).isometry();
        let q = kin
            .ik_nearest(&low, &config.robot.home_joint_positions_rad)
            .unwrap();
        let robot = FakeRobot::new(
            q,
            config.clock.servo_period_s(),
            config.robot.joint_velocity_limit_rad_s,
            config.robot.joint_acceleration_limit_rad_s2,
        );
        let mut arm = Arm::new(robot, &config);
        assert!(arm.low_over_workspace().unwrap());
        let approach = arm.grasp(0.45, -0.05, 0.03, 0.0).unwrap();
        assert!(matches!(approach, GraspOutcome::Invalid(_)), "{approach:?}");
        let mut env = OneBlock::default();
        let (mut ep, _) = Episode::new(&config).unwrap();
        let obs = env.observe().unwrap();
        let p = ep.act(&mut arm, &mut env, &obs).unwrap();
        assert!(
            p.rec.outcome & outcome::INVALID != 0,
            "outside the workspace"
        );
        assert!(p.rec.outcome & outcome::PROTECTIVE_STOP == 0);
        assert!(!arm.low_over_workspace().unwrap(), "lifted out");
        let next = arm.grasp(0.45, -0.05, 0.03, 0.0).unwrap();
        assert!(matches!(next, GraspOutcome::Done { .. }), "{next:?}");
    }
}
