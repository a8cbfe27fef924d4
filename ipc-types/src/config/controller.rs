//! `[controller]`: the episode loop, its policy and exploration, and the motions it plans.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    /// Fraction of the robot's limits the planner uses.
    pub planning_fraction: f64,
    pub epsilon_start: f64,
    pub epsilon_end: f64,
    /// Iterations over which ε decays linearly from start to end.
    pub epsilon_decay_iterations: u64,
    /// Height of the pre-grasp pose above the surface (m).
    pub approach_height_m: f64,
    /// How far below the surface point the fingertips descend (m).
    pub grasp_depth_below_surface_m: f64,
    /// Height of the lift after closing (m).
    pub lift_height_m: f64,
    /// The open fingers' tips stop at least this far above the highest heightmap cell under
    /// either finger (m): a grasp beside a neighbour descends no lower than its top, as a
    /// real cell's collision check against the depth image keeps the fingers off it. The arm
    /// is position-controlled and drives the fingers into whatever they land on. Negative:
    /// no check, the default: the policies trained so far rely on fingers pressed into
    /// their neighbours (README, "Fingers kept off the neighbours").
    pub finger_clearance_m: f64,
    /// With `finger_clearance_m` ≥ 0: the model's greedy choice passes over grasps whose
    /// raised fingers would stop less than 1 cm below the target's surface (they cannot hold),
    /// as a collision check against the depth image does before a real cell commits to a
    /// grasp. Exploration is unchanged.
    pub reachable_grasps_only: bool,
    /// Plan before committing: a grasp whose approach, descent or lift the arm cannot plan
    /// from where it stands is passed over before anything moves, and the policy chooses
    /// again with it (and its neighbourhood) excluded for the run, as a real cell checks its
    /// motion plan before it commits to a pick. Off: the refused grasp is the action, a failed
    /// attempt. Greedy and exploring choices alike; every policy but the scripted one.
    pub plan_before_commit: bool,
    /// A guarded grasp's descent also slows down before the palm could meet the highest
    /// heightmap cell under it (between the fingers included: a tall or tilted target), not
    /// only before the open fingers could meet what stands under them. The palm comes down
    /// on what a tall target raises there; at full descent speed that pressed it over
    /// `robot.collision_force_limit_n` before the guard could stop (README, "What the misses
    /// are"). Off: the fingers' floor alone, as before.
    pub guard_watches_palm: bool,
    /// Training: the grasp that places the last object of a scene bootstraps on the scene the
    /// reset brings (the robot's work goes on: `next_max_q` and `frame_id_s_next` are the
    /// refilled workspace's) instead of on the empty workspace. With pushes earning 0.5 and
    /// γ = 0.5, a push that only moves the last object is worth 0.5 / (1 − γ) = 1, as much as
    /// grasping it (1 + γ · 0): the push agent pushed the last object until its runs ran out
    /// of tries (README, issue 17). Without a reset service (an operator refills), unchanged.
    pub bootstrap_across_clearing: bool,
    /// The model's greedy choice judges each pixel by the mean of its Q-map over ± this
    /// distance (m, a square window), so the chosen grasp is one whose neighbours are good
    /// too: robust to a few millimetres of position error at an object's edge. The learner
    /// and the recorded Q are unchanged; exploration is unchanged. 0: each pixel's own Q.
    pub greedy_q_smoothing_m: f64,
    /// Guarded moves: a grasp's or a push's descent, and the push stroke, stop (jerk-limited)
    /// as soon as the robot's TCP force reading exceeds this (N), and the primitive carries
    /// on from there: a grasp closes where the fingers stopped, a push rises. Well under
    /// `robot.collision_force_limit_n`, the protective stop behind it. 0: no guard (the arm
    /// before 2026-12-20).
    pub guard_force_n: f64,
    /// The last part of a guarded descent, from `guard_margin_m` above the highest of the
    /// fingertips' target and the heightmap under the fingers, runs no faster than this
    /// (m/s), so that the stop after a contact ends before the force reaches the robot's
    /// limit (blocks are rigid: the force rises by about 3 kN per m/s of pressing speed).
    pub guarded_speed_m_s: f64,
    /// Where a guarded descent slows down: this far above the first contact the heightmap
    /// predicts (m).
    pub guard_margin_m: f64,
    /// How far a push moves the closed fingers along its direction (m), VPG's 10 cm;
    /// shortened where it would leave the workspace.
    pub push_length_m: f64,
    /// How far inside the workspace's edge a push must stop (m): the object ahead of the
    /// fingers is still inside when they stop. The workspace has no walls, and a push agent
    /// trained without this margin learned to push objects off the edge (a scene change
    /// earns the push reward).
    pub push_edge_margin_m: f64,
    /// How far inside the bin's inner walls the drop grid keeps its outermost drop points
    /// (m): an object released near a wall onto the pile can knock a neighbour over it.
    pub bin_drop_margin_m: f64,
    /// How high over the bin's walls the fingertips carry and release (m): a bin holding a
    /// dense scene's 20 objects piles ~10 cm over its walls, and at 12 cm the departing
    /// fingers dragged objects off the pile and out of the bin (`scenes/flat`, 2026-12-18).
    pub bin_drop_clearance_m: f64,
    /// A push after which fewer cells of the heightmap stand above `change_height_m` than
    /// before, by more than this many, lost objects (out of view or onto each other): it earns
    /// no reward. Half the smallest object's footprint at 2 mm cells. Judged from the
    /// heightmaps alone, as a real robot would.
    pub push_loss_cells: u32,
    /// How a grasp-and-place cycle moves: `fast` waits over the bin (out of the camera's view)
    /// and blends the lift into the carry; `classic` stops at every via point and returns to
    /// the home pose after each attempt. The robot's limits are the same in both.
    pub cycle: CycleKind,
    /// `fast` cycle: the lift hands over to the carry once the tool is this far above the
    /// grasp (m), without stopping; the held judgement is made there.
    pub lift_blend_height_m: f64,
    /// `fast` cycle: the approach passes the pre-grasp moving straight down at this tool
    /// speed (m/s) and the descent carries on from it, instead of stopping there; 0 stops.
    /// At most `cartesian_speed_m_s`.
    pub approach_blend_speed_m_s: f64,
    /// Width below which closed fingers are judged empty (m).
    pub empty_width_m: f64,
    /// Reset after this many consecutive failures.
    pub max_consecutive_failures: u32,
    /// The workspace counts as empty when fewer cells than this stand above 2 cm. VPG's 300
    /// (12 cm² at 2 mm) is more than a lone half-disc lying arc up shows (≈ 290 cells): runs
    /// ended with it left, so 100, a third of the smallest lone object's footprint.
    pub empty_workspace_cells: u32,
    /// Seconds to wait for a frame or proposal before re-triggering.
    pub frame_timeout_s: f64,
    /// Run the episode loop at start (false: only serve and wait, e.g. for `qpick run`).
    pub autorun: bool,
    /// Seed of the exploration RNG.
    pub seed: u64,
    /// What the episode loop does: learn, evaluate (greedy, no resets: stops when the
    /// workspace is clear or after `max_consecutive_failures`), or nothing.
    pub mode: ControllerMode,
    /// Stop after this many transitions (0: run until terminated). With a `transitions_log`
    /// this is the log's total (a restarted controller stops at the same iteration).
    pub iterations: u64,
    /// Iteration number of the first transition (resume); a transitions log that already
    /// holds later iterations wins.
    pub start_iteration: u64,
    /// Append-only JSON-lines log of every transition, flushed before publishing (empty: none).
    pub transitions_log: String,
    /// Straight-line tool motion limits (planned; the joint limits are checked on top).
    pub cartesian_speed_m_s: f64,
    pub cartesian_acceleration_m_s2: f64,
    pub cartesian_jerk_m_s3: f64,
    /// Tool yaw rate limit during straight-line moves (rad/s).
    pub cartesian_yaw_speed_rad_s: f64,
    /// World z of the table surface (m); heightmap depth is measured from it.
    pub table_height_m: f64,
    /// Lowest the finger tips go above the table (m).
    pub table_clearance_m: f64,
    /// Objects the sim drops on a reset.
    pub reset_object_count: u32,
    /// Resend unacknowledged transitions after this long (s).
    pub ack_timeout_s: f64,
    /// Scene change between s and s′: more than `change_cells` cells changed by more than
    /// `change_height_m`.
    pub change_cells: u32,
    pub change_height_m: f64,
    /// Longest wait for the fingers to stop while closing or opening (s).
    pub gripper_timeout_s: f64,
    /// Who picks the grasp: the inference proposal (ε-greedy in training), a uniformly random
    /// cell and rotation, a fixed heuristic, or `scripted_actions` in order.
    pub policy: ControllerPolicy,
    /// Grasp targets `[x, y, yaw]` (m, m, rad; world frame) for `policy = "scripted"`, executed
    /// in order (surface height from the heightmap); the episode ends after the last one.
    pub scripted_actions: Vec<[f64; 3]>,
    /// The primitive of each scripted action ([`crate::messages::primitive`]: 0 grasp, 1 push
    /// along the yaw, 2 push back); actions past the end of this list are grasps.
    pub scripted_primitives: Vec<u32>,
    /// Scene files evaluated in `mode = "eval"` (empty: one greedy episode on the current scene).
    pub eval_scenes: Vec<String>,
    /// Runs per scene file.
    pub eval_runs: u32,
    /// JSON-lines file the evaluation appends one result per run to (empty: none).
    pub eval_results: String,
    /// An evaluation run ends after more than this many consecutive failures.
    pub eval_max_consecutive_failures: u32,
    /// Upper bound on actions per evaluation run (0: none), so a run always ends.
    pub eval_max_actions: u32,
    /// Robot without the sim-only reset service: seconds to wait for the operator to refill
    /// the workspace after asking, before carrying on.
    pub operator_wait_s: f64,
    /// After the episode or evaluation ends, keep serving (idle) until SIGTERM instead of
    /// exiting, so that a deployment without a primary process (`qpick run`) stays up.
    pub idle_when_done: bool,
}

/// Who chooses the grasp ([`ControllerConfig::policy`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ControllerPolicy {
    /// The inference proposal (ε-greedy while training).
    Model,
    /// A uniformly random cell and rotation (baseline).
    Random,
    /// The highest point of the largest blob, closing across its minor axis (baseline).
    Heuristic,
    /// `scripted_actions`, in order (tests, demos).
    Scripted,
    /// Sim-only ceiling, NOT deployable: plans from the simulator's ground-truth object poses.
    Oracle,
}

impl ControllerPolicy {
    pub fn name(self) -> &'static str {
        match self {
            ControllerPolicy::Model => "model",
            ControllerPolicy::Random => "random",
            ControllerPolicy::Heuristic => "heuristic",
            ControllerPolicy::Scripted => "scripted",
            ControllerPolicy::Oracle => "oracle",
        }
    }
}

impl std::str::FromStr for ControllerPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [
            ControllerPolicy::Model,
            ControllerPolicy::Random,
            ControllerPolicy::Heuristic,
            ControllerPolicy::Scripted,
            ControllerPolicy::Oracle,
        ]
        .into_iter()
        .find(|p| p.name() == s)
        .ok_or_else(|| {
            format!("unknown policy {s:?}: expected model, random, heuristic, scripted or oracle")
        })
    }
}

/// How a grasp-and-place cycle moves ([`ControllerConfig::cycle`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum CycleKind {
    Fast,
    Classic,
}

/// What the controller's episode loop does ([`ControllerConfig::mode`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ControllerMode {
    Train,
    Eval,
    Idle,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            planning_fraction: 0.8,
            epsilon_start: 0.5,
            epsilon_end: 0.1,
            epsilon_decay_iterations: 2000,
            approach_height_m: 0.15,
            grasp_depth_below_surface_m: 0.03,
            lift_height_m: 0.2,
            finger_clearance_m: -1.0,
            reachable_grasps_only: false,
            plan_before_commit: false,
            guard_watches_palm: false,
            bootstrap_across_clearing: false,
            greedy_q_smoothing_m: 0.0,
            guard_force_n: 30.0,
            guarded_speed_m_s: 0.025,
            guard_margin_m: 0.008,
            push_length_m: 0.1,
            push_edge_margin_m: 0.06,
            bin_drop_margin_m: 0.05,
            bin_drop_clearance_m: 0.17,
            push_loss_cells: 200,
            cycle: CycleKind::Fast,
            lift_blend_height_m: 0.1,
            approach_blend_speed_m_s: 0.3,
            empty_width_m: 0.005,
            max_consecutive_failures: 10,
            empty_workspace_cells: 100,
            frame_timeout_s: 5.0,
            autorun: true,
            seed: 11,
            mode: ControllerMode::Train,
            iterations: 0,
            start_iteration: 0,
            transitions_log: String::new(),
            cartesian_speed_m_s: 0.5,
            cartesian_acceleration_m_s2: 2.5,
            cartesian_jerk_m_s3: 25.0,
            cartesian_yaw_speed_rad_s: 2.0,
            table_height_m: 0.0,
            table_clearance_m: 0.008,
            reset_object_count: 10,
            ack_timeout_s: 2.0,
            change_cells: 300,
            change_height_m: 0.01,
            gripper_timeout_s: 1.5,
            policy: ControllerPolicy::Model,
            scripted_actions: Vec::new(),
            scripted_primitives: Vec::new(),
            eval_scenes: Vec::new(),
            eval_runs: 5,
            eval_results: String::new(),
            eval_max_consecutive_failures: 5,
            eval_max_actions: 200,
            operator_wait_s: 30.0,
            idle_when_done: false,
        }
    }
}

impl Section for ControllerConfig {
    fn validate(&self, v: &mut Validator) {
        v.require(
            self.planning_fraction > 0.0 && self.planning_fraction <= 1.0,
            "controller.planning_fraction",
            self.planning_fraction,
            "a fraction in (0, 1]",
        );
        v.fraction("controller.epsilon_start", self.epsilon_start);
        v.fraction("controller.epsilon_end", self.epsilon_end);
        v.positive("controller.approach_height_m", self.approach_height_m);
        v.positive("controller.lift_height_m", self.lift_height_m);
        v.positive("controller.push_length_m", self.push_length_m);
        v.require(
            self.finger_clearance_m.is_finite() && self.finger_clearance_m <= 0.05,
            "controller.finger_clearance_m",
            self.finger_clearance_m,
            "a finite number ≤ 0.05 m (negative: no check)",
        );
        v.require(
            self.greedy_q_smoothing_m.is_finite()
                && (0.0..=0.05).contains(&self.greedy_q_smoothing_m),
            "controller.greedy_q_smoothing_m",
            self.greedy_q_smoothing_m,
            "a distance in [0, 0.05] m (0: no smoothing)",
        );
        v.require(
            self.guard_force_n.is_finite() && self.guard_force_n >= 0.0,
            "controller.guard_force_n",
            self.guard_force_n,
            "a finite force ≥ 0 N (0: no guard)",
        );
        v.positive("controller.guarded_speed_m_s", self.guarded_speed_m_s);
        v.require(
            self.guard_margin_m.is_finite() && self.guard_margin_m >= 0.0,
            "controller.guard_margin_m",
            self.guard_margin_m,
            "a finite distance ≥ 0 m",
        );
        v.require(
            self.push_edge_margin_m.is_finite() && self.push_edge_margin_m >= 0.0,
            "controller.push_edge_margin_m",
            self.push_edge_margin_m,
            "a finite number ≥ 0",
        );
        v.require(
            self.bin_drop_margin_m.is_finite() && (0.0..=0.1).contains(&self.bin_drop_margin_m),
            "controller.bin_drop_margin_m",
            self.bin_drop_margin_m,
            "a distance in [0, 0.1] m",
        );
        v.require(
            self.bin_drop_clearance_m.is_finite()
                && (0.0..=0.5).contains(&self.bin_drop_clearance_m),
            "controller.bin_drop_clearance_m",
            self.bin_drop_clearance_m,
            "a height in [0, 0.5] m over the bin's walls",
        );
        v.at_least_one("controller.push_loss_cells", self.push_loss_cells);
        v.require(
            self.lift_blend_height_m > 0.0 && self.lift_blend_height_m <= self.lift_height_m,
            "controller.lift_blend_height_m",
            self.lift_blend_height_m,
            "a height in (0, controller.lift_height_m] m",
        );
        v.require(
            self.approach_blend_speed_m_s >= 0.0
                && self.approach_blend_speed_m_s <= self.cartesian_speed_m_s,
            "controller.approach_blend_speed_m_s",
            self.approach_blend_speed_m_s,
            "a speed in [0, controller.cartesian_speed_m_s] m/s",
        );
        v.positive("controller.frame_timeout_s", self.frame_timeout_s);
        v.at_least_one("controller.eval_runs", self.eval_runs);
        v.require(
            self.operator_wait_s >= 0.0 && self.operator_wait_s.is_finite(),
            "controller.operator_wait_s",
            self.operator_wait_s,
            "a finite number ≥ 0",
        );
        if let Some(a) = self
            .scripted_actions
            .iter()
            .find(|a| a.iter().any(|x| !x.is_finite()))
        {
            v.problem(
                "controller.scripted_actions",
                format!("{a:?}"),
                "finite [x, y, yaw] triples",
            );
        }
        if let Some(p) = self
            .scripted_primitives
            .iter()
            .find(|p| **p >= crate::messages::primitive::WITH_PUSH)
        {
            v.problem(
                "controller.scripted_primitives",
                p,
                "0 (grasp), 1 (push) or 2 (push back)",
            );
        }
    }
}
