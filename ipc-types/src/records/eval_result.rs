//! The evaluation results file: `results.jsonl`, one [`RunResult`] per run, appended and
//! synced by the controller as each run ends (runs already there are skipped on a restart);
//! scored by `qpick eval` and `qpick report` (shipped under `docs/results/`).

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{read_json_lines, BadLine, RecordError};

/// The file's name in an evaluation directory.
pub const RESULTS_FILE: &str = "results.jsonl";

/// What the file is called in errors.
pub const RESULTS_WHAT: &str = "results file";

/// One line of the results file.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct RunResult {
    /// Scene file as configured.
    pub scene: String,
    /// The file's `name`, else its file stem.
    pub scene_name: String,
    /// Run index within the scene, from 0.
    pub run: u32,
    pub policy: String,
    /// Ground truth after loading (evaluation only): every object of the scene ...
    pub objects_total: u32,
    /// ... and those inside the workspace when the run began (completion's denominator).
    #[serde(default)]
    pub objects_at_start_in_workspace: u32,
    /// Ground truth at the end of the run.
    pub objects_in_bin: u32,
    pub objects_in_workspace: u32,
    pub objects_elsewhere: u32,
    /// Grasp attempts: every grasp action, an unexecutable (invalid) one counted as a
    /// failure. Pushes are not grasp attempts (see `pushes`); before pushes, every action.
    pub attempts: u64,
    /// Attempts judged held after the lift.
    pub grasps_held: u64,
    /// Held objects released above the bin while still held (the robot's own judgement).
    pub places_ok: u64,
    /// Sim-only: places after which ground truth shows one more object resting in the bin.
    #[serde(default)]
    pub places_in_bin_sim_truth: u64,
    /// Every action of the run: grasp attempts and pushes.
    pub transitions: u64,
    /// Push actions (an unexecutable one included); absent when none, so a grasp-only
    /// results file reads and writes as it always has.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub pushes: u64,
    pub invalid: u64,
    pub protective_stops: u64,
    /// Choices passed over before anything moved because they did not plan
    /// (`controller.plan_before_commit`): not attempts. Absent when none, as `pushes`.
    #[serde(default, skip_serializing_if = "is_zero")]
    pub plan_refusals: u64,
    /// Robot (simulated) time of the run, s.
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// Why the run could not be done (scene refused, no answer); the counts are then zero.
    pub error: Option<String>,
}

impl RunResult {
    /// A run of `scene` not done yet: every count zero.
    pub fn empty(scene: &str, scene_name: &str, run: u32, policy: &str) -> RunResult {
        RunResult {
            scene: scene.to_string(),
            scene_name: scene_name.to_string(),
            run,
            policy: policy.to_string(),
            objects_total: 0,
            objects_at_start_in_workspace: 0,
            objects_in_bin: 0,
            objects_in_workspace: 0,
            objects_elsewhere: 0,
            attempts: 0,
            grasps_held: 0,
            places_ok: 0,
            places_in_bin_sim_truth: 0,
            transitions: 0,
            pushes: 0,
            invalid: 0,
            protective_stops: 0,
            plan_refusals: 0,
            sim_time_s: 0.0,
            wall_time_s: 0.0,
            error: None,
        }
    }
}

fn is_zero(n: &u64) -> bool {
    *n == 0
}

/// Every result of a results file. `BadLine::Fail` for a finished file (scoring);
/// `BadLine::Skip` for the controller continuing a file a kill may have torn.
pub fn read_results(path: &Path, bad: BadLine) -> Result<Vec<RunResult>, RecordError> {
    read_json_lines(path, RESULTS_WHAT, bad)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::{assert_same_document, to_json_line, workspace_root};

    /// Every results file shipped under `docs/results/` parses strictly, and writing its
    /// records again gives the same lines (same fields, same order, same values).
    #[test]
    fn the_shipped_results_parse_and_are_written_back_the_same() {
        let mut files = Vec::new();
        let mut stack = vec![workspace_root().join("docs/results")];
        while let Some(dir) = stack.pop() {
            for e in std::fs::read_dir(&dir).into_iter().flatten().flatten() {
                let p = e.path();
                if p.is_dir() {
                    stack.push(p);
                } else if p.file_name().is_some_and(|n| n == RESULTS_FILE) {
                    files.push(p);
                }
            }
        }
        assert!(files.len() >= 10, "found {}", files.len());
        for path in files {
            let results = read_results(&path, BadLine::Fail).unwrap();
            assert!(!results.is_empty(), "{}", path.display());
            let text = std::fs::read_to_string(&path).unwrap();
            assert_eq!(text.lines().count(), results.len(), "{}", path.display());
            for (line, r) in text.lines().zip(&results) {
                assert_same_document(&to_json_line(r).unwrap(), line, &path);
            }
        }
    }

    #[test]
    fn a_result_written_before_the_newer_fields_still_reads() {
        let mut old = serde_json::to_value(RunResult::empty("a.toml", "a", 0, "model")).unwrap();
        let m = old.as_object_mut().unwrap();
        m.remove("objects_at_start_in_workspace");
        m.remove("places_in_bin_sim_truth");
        assert!(
            !m.contains_key("pushes"),
            "no push: the field is not written"
        );
        let r: RunResult = serde_json::from_value(old).unwrap();
        assert_eq!(r, RunResult::empty("a.toml", "a", 0, "model"));
    }

    #[test]
    fn pushes_are_written_when_there_are_some_and_read_back() {
        let mut r = RunResult::empty("a.toml", "a", 0, "model");
        (r.attempts, r.pushes, r.transitions) = (5, 3, 8);
        let line = serde_json::to_string(&r).unwrap();
        assert!(line.contains("\"pushes\":3"), "{line}");
        assert_eq!(serde_json::from_str::<RunResult>(&line).unwrap(), r);
    }
}
