//! Evaluation over scene files (`mode = "eval"` with `controller.eval_scenes`): each scene is
//! loaded and cleared `eval_runs` times by the configured policy, greedily (ε = 0); a run ends
//! when the workspace looks clear in the heightmap or after more than
//! `eval_max_consecutive_failures` consecutive failures. Ground truth is read before and after
//! each run only to score it; no decision of the robot depends on it.
//!
//! Scoring (sim-only ground truth, named as such): completion counts the objects that were
//! in the workspace when the run began; a place counts when one more object rests in the bin
//! afterwards (`places_in_bin_sim_truth`), not when the gripper merely opened over it; every
//! grasp action is a grasp attempt, an unexecutable one included; pushes are counted apart
//! (`pushes`), and every action, pushes included, is in `transitions` (action efficiency's
//! denominator).
//!
//! Results file: JSON lines, one [`RunResult`] per run ([`ipc_types::records::eval_result`]),
//! appended and synced as each run ends. Runs already in the file (same scene path and run
//! index) are skipped, so a restarted controller continues an evaluation instead of
//! repeating it.

use std::path::Path;
use std::time::Instant;

use ipc_types::records::eval_result::{RunResult, RESULTS_WHAT};
use ipc_types::records::{read_json_lines_or_empty, BadLine, RecordError};

use crate::episode::{Environment, Episode, GroundTruth};
use crate::primitives::Arm;
use crate::servo::{RobotLink, ServoError};

/// The `name` of a scene file, or its file stem when it has none or cannot be read.
pub fn scene_name(path: &str) -> String {
    let stem = Path::new(path)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| path.to_string());
    std::fs::read_to_string(path)
        .ok()
        .and_then(|t| t.parse::<toml::Table>().ok())
        .and_then(|t| t.get("name").and_then(|n| n.as_str()).map(str::to_string))
        .unwrap_or(stem)
}

/// The path to send to the simulator: absolute when the file is visible here, so that the
/// simulator's working directory does not matter.
pub fn resolve_scene(path: &str) -> String {
    std::fs::canonicalize(path)
        .map(|p| p.display().to_string())
        .unwrap_or_else(|_| path.to_string())
}

/// Results already in a results file: none when there is no file yet; an unreadable line
/// (a write torn by a kill) is skipped with a warning.
pub fn read_results(path: &Path) -> Result<Vec<RunResult>, RecordError> {
    read_json_lines_or_empty(path, RESULTS_WHAT, BadLine::Skip)
}

/// Appends one result as a JSON line and syncs it.
pub fn append_result(path: &Path, r: &RunResult) -> anyhow::Result<()> {
    crate::transition_log::append_json_line(path, r, RESULTS_WHAT)
}

fn sim_time_s<L: RobotLink>(arm: &mut Arm<L>) -> Result<f64, ServoError> {
    Ok(arm.servo.sync()?.sim_time_ns as f64 * 1e-9)
}

/// Runs the whole evaluation; returns every result of this call (skipped runs excluded).
pub fn run_eval<L: RobotLink, E: Environment>(
    episode: &mut Episode,
    arm: &mut Arm<L>,
    env: &mut E,
) -> Result<Vec<RunResult>, ServoError> {
    let c = episode.config.controller.clone();
    let results_path =
        (!c.eval_results.is_empty()).then(|| std::path::PathBuf::from(&c.eval_results));
    let done = match results_path.as_deref() {
        Some(p) => read_results(p).map_err(|e| ServoError::Link(e.to_string()))?,
        None => Vec::new(),
    };
    let mut out = Vec::new();
    for scene in &c.eval_scenes {
        let name = scene_name(scene);
        let sim_path = resolve_scene(scene);
        for run in 0..c.eval_runs {
            if done.iter().any(|r| r.scene == *scene && r.run == run) {
                tracing::info!(scene, run, "already in the results file: skipped");
                continue;
            }
            let wall = Instant::now();
            let mut result = RunResult::empty(scene, &name, run, c.policy.name());
            let before = match env.load_scene(&sim_path)? {
                Err(e) => Err(format!("load scene: {e}")),
                Ok(_) => env
                    .ground_truth()?
                    .map_err(|e| format!("ground truth: {e}")),
            };
            match before {
                Err(e) => {
                    tracing::warn!(scene, run, "evaluation run not done: {e}");
                    result.error = Some(e);
                }
                Ok(gt) => {
                    result.objects_total = gt.total;
                    result.objects_at_start_in_workspace = gt.in_workspace;
                    // Forget the motion and failure history of the previous run.
                    arm.servo.forget_commanded();
                    episode.start_run();
                    let t0 = sim_time_s(arm)?;
                    let stats = episode.run_until(arm, env, 0)?;
                    let t1 = sim_time_s(arm)?;
                    let after: GroundTruth = match env.ground_truth()? {
                        Ok(gt) => gt,
                        Err(e) => {
                            result.error = Some(format!("ground truth after the run: {e}"));
                            GroundTruth::default()
                        }
                    };
                    result.objects_in_bin = after.in_bin;
                    result.objects_in_workspace = after.in_workspace;
                    result.objects_elsewhere = after.elsewhere;
                    result.attempts = stats.attempts;
                    result.grasps_held = stats.grasps_held;
                    result.places_ok = stats.places;
                    result.places_in_bin_sim_truth = stats.places_in_bin_sim_truth;
                    result.transitions = stats.transitions;
                    result.pushes = stats.pushes;
                    result.invalid = stats.invalid;
                    result.protective_stops = stats.protective_stops;
                    result.plan_refusals = stats.plan_refusals;
                    result.sim_time_s = (t1 - t0).max(0.0);
                }
            }
            result.wall_time_s = wall.elapsed().as_secs_f64();
            tracing::info!(
                scene = result.scene_name,
                run,
                objects = result.objects_total,
                in_bin = result.objects_in_bin,
                attempts = result.attempts,
                pushes = result.pushes,
                held = result.grasps_held,
                placed = result.places_ok,
                "evaluation run done"
            );
            if let Some(p) = &results_path {
                append_result(p, &result).map_err(|e| ServoError::Link(e.to_string()))?;
            }
            out.push(result);
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::episode::{Heightmap, Observation, TransitionRecord};
    use crate::servo::fake::{FakeRobot, SharedRobot};
    use ipc_types::config::{Config, ControllerMode, ControllerPolicy};
    use ipc_types::messages::outcome;
    use std::cell::RefCell;
    use std::rc::Rc;

    /// A table of 5 cm blocks; a block leaves the table when the robot closed on something and
    /// opened again (the fake robot holds whatever it closes on while blocks remain).
    struct Table {
        robot: Rc<RefCell<FakeRobot>>,
        blocks: Vec<(usize, usize)>,
        total: u32,
        in_bin: u32,
        seen_commands: usize,
        /// The fingers closed and have not reopened since.
        closed: bool,
        frame: u64,
        /// Propose an empty corner instead of a block (a policy that always misses).
        miss: bool,
        /// The gripper closes on an object wherever it grasps (else on nothing).
        holds: bool,
        /// A released block never reaches the bin (it falls off on the way, unseen by the robot).
        lose_in_transit: bool,
        published: Vec<TransitionRecord>,
        loads: Vec<String>,
    }

    impl Table {
        fn heightmap(&self) -> Heightmap {
            Heightmap::with_blocks(&self.blocks, 12, 0.05)
        }

        /// A block the robot closed on and released leaves the table (into the bin unless
        /// `lose_in_transit`).
        fn settle(&mut self) {
            {
                let robot = self.robot.borrow();
                let new = &robot.commands[self.seen_commands.min(robot.commands.len())..];
                // Closing and reopening may fall into different windows (a ground-truth query
                // between the grasp's carry and the release): remember the close.
                for c in new {
                    if c.gripper_target_width_m == 0.0 {
                        self.closed = true;
                    } else if c.gripper_target_width_m > 0.08 && self.closed {
                        self.closed = false;
                        if robot.object_width_m.is_some() && !self.blocks.is_empty() {
                            self.blocks.remove(0);
                            if !self.lose_in_transit {
                                self.in_bin += 1;
                            }
                        }
                    }
                }
                self.seen_commands = robot.commands.len();
            }
            if self.blocks.is_empty() {
                self.robot.borrow_mut().object_width_m = None;
            }
        }
    }

    impl Environment for Table {
        fn observe(&mut self) -> Result<Observation, ServoError> {
            self.settle();
            self.frame += 1;
            let (row, col) = match (self.miss, self.blocks.first()) {
                (false, Some(b)) => *b,
                _ => (5, 5),
            };
            Ok(Observation::fake(
                self.frame,
                self.heightmap(),
                row,
                col,
                0.6,
            ))
        }
        fn publish(&mut self, rec: &TransitionRecord) -> Result<(), ServoError> {
            self.published.push(rec.clone());
            Ok(())
        }
        fn reset(&mut self, _seed: u64) -> Result<bool, ServoError> {
            panic!("evaluation never resets the scene");
        }
        fn clear_protective_stop(&mut self) -> Result<bool, ServoError> {
            Ok(true)
        }
        fn load_scene(&mut self, path: &str) -> Result<Result<GroundTruth, String>, ServoError> {
            self.loads.push(path.to_string());
            if path.contains("broken") {
                return Ok(Err(format!("{path}: object 0: unknown shape \"cub\"")));
            }
            self.blocks = vec![(60, 60), (150, 120)];
            self.total = 2;
            self.in_bin = 0;
            self.robot.borrow_mut().object_width_m = self.holds.then_some(0.05);
            self.ground_truth()
        }
        fn ground_truth(&mut self) -> Result<Result<GroundTruth, String>, ServoError> {
            self.settle();
            Ok(Ok(GroundTruth {
                total: self.total,
                in_workspace: self.blocks.len() as u32,
                in_bin: self.in_bin,
                elsewhere: 0,
            }))
        }
    }

    fn setup(config: &Config, miss: bool, holds: bool) -> (Arm<SharedRobot>, Table) {
        let robot = Rc::new(RefCell::new(FakeRobot::for_config(config)));
        let arm = Arm::new(SharedRobot(robot.clone()), config);
        let table = Table {
            robot,
            blocks: vec![],
            total: 0,
            in_bin: 0,
            seen_commands: 0,
            closed: false,
            frame: 0,
            miss,
            holds,
            lose_in_transit: false,
            published: vec![],
            loads: vec![],
        };
        (arm, table)
    }

    fn eval_config(tag: &str) -> (Config, std::path::PathBuf) {
        let dir = crate::test_dir(&format!("ctl-eval-{tag}"));
        let scene = dir.join("two.toml");
        std::fs::write(
            &scene,
            "name = \"two-blocks\"\n[[object]]\nshape = \"cube\"\nposition = [0.4, -0.1, 0.03]\n",
        )
        .unwrap();
        let mut config = Config::default();
        config.controller.mode = ControllerMode::Eval;
        config.controller.eval_scenes = vec![
            scene.display().to_string(),
            dir.join("broken.toml").display().to_string(),
        ];
        config.controller.eval_runs = 2;
        config.controller.eval_results = dir.join("results.jsonl").display().to_string();
        (config, dir)
    }

    #[test]
    fn every_run_of_every_scene_is_scored_by_ground_truth_and_errors_are_recorded() {
        let (config, dir) = eval_config("clear");
        let (mut arm, mut table) = setup(&config, false, true);
        let (mut episode, _) = Episode::new(&config).unwrap();
        let results = run_eval(&mut episode, &mut arm, &mut table).unwrap();
        assert_eq!(results.len(), 4);
        assert_eq!(table.loads.len(), 4);
        for r in &results[..2] {
            assert_eq!(r.scene_name, "two-blocks");
            assert_eq!(r.policy, "model");
            assert_eq!((r.objects_total, r.objects_in_bin), (2, 2), "{r:?}");
            assert_eq!((r.attempts, r.grasps_held, r.places_ok), (2, 2, 2), "{r:?}");
            assert_eq!(
                (r.transitions, r.pushes),
                (2, 0),
                "a grasp-only agent: {r:?}"
            );
            assert_eq!(r.places_in_bin_sim_truth, 2, "{r:?}");
            assert_eq!(r.objects_at_start_in_workspace, 2);
            assert!(r.error.is_none());
            assert!(r.sim_time_s > 4.0, "two cycles of robot time: {r:?}");
        }
        assert_eq!(results[0].run, 0);
        assert_eq!(results[1].run, 1);
        for r in &results[2..] {
            assert_eq!(r.scene_name, "broken", "file stem without a readable name");
            assert!(
                r.error.as_deref().unwrap().contains("unknown shape"),
                "{r:?}"
            );
            assert_eq!(r.attempts, 0);
        }
        // No exploration, and every transition was published with its action.
        assert!(table.published.iter().all(|t| t.epsilon == 0.0));
        assert!(table
            .published
            .iter()
            .all(|t| t.outcome & outcome::EXPLORED == 0));
        assert_eq!(table.published.len(), 4);
        // The results file holds the same lines; a second call skips runs already there.
        let file = read_results(Path::new(&config.controller.eval_results)).unwrap();
        assert_eq!(file, results);
        let again = run_eval(&mut episode, &mut arm, &mut table).unwrap();
        assert!(again.is_empty());
        assert_eq!(arm.servo.stats().protective_stops, 0);
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// One run of the two-block scene; `adjust` changes the config and the table first.
    fn single_run(
        tag: &str,
        miss: bool,
        holds: bool,
        adjust: impl FnOnce(&mut Config, &mut Table),
    ) -> (RunResult, Table) {
        let (mut config, dir) = eval_config(tag);
        config.controller.eval_scenes.truncate(1);
        config.controller.eval_runs = 1;
        let (mut arm, mut table) = setup(&config, miss, holds);
        adjust(&mut config, &mut table);
        let (mut episode, _) = Episode::new(&config).unwrap();
        let r = run_eval(&mut episode, &mut arm, &mut table)
            .unwrap()
            .remove(0);
        let _ = std::fs::remove_dir_all(&dir);
        (r, table)
    }

    #[test]
    fn a_place_counts_only_when_ground_truth_finds_the_object_in_the_bin() {
        let (r, _) = single_run("transit", false, true, |_, table| {
            table.lose_in_transit = true;
        });
        // The robot judged both places done (still held over the bin), but nothing is there.
        assert_eq!(r.places_ok, 2, "{r:?}");
        assert_eq!(r.places_in_bin_sim_truth, 0, "{r:?}");
        assert_eq!(r.objects_in_bin, 0);
    }

    #[test]
    fn a_run_ends_after_more_than_five_consecutive_failures() {
        let (r, _) = single_run("fail", true, false, |_, _| {});
        assert_eq!(r.attempts, 6, "more than 5: the 6th failure ends it: {r:?}");
        assert_eq!((r.grasps_held, r.places_ok, r.objects_in_bin), (0, 0, 0));
        assert_eq!(r.objects_total, 2);
    }

    #[test]
    fn heuristic_and_random_policies_drive_the_same_pipeline() {
        for policy in [ControllerPolicy::Heuristic, ControllerPolicy::Random] {
            let (r, table) = single_run(policy.name(), true, true, |config, _| {
                config.controller.policy = policy;
            });
            assert_eq!(r.policy, policy.name());
            assert!(r.transitions >= 1);
            let first = &table.published[0];
            if policy == ControllerPolicy::Heuristic {
                // The first (largest, scan-order first) block's top centre, not the proposal.
                assert_eq!((first.row, first.col), (60, 60), "{first:?}");
                assert_eq!(r.places_ok, 2, "{r:?}");
            } else {
                assert_ne!((first.row, first.col), (5, 5));
            }
        }
    }
}
