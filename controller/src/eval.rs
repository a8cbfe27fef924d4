//! Evaluation over scene files (`mode = "eval"` with `controller.eval_scenes`): each scene is
//! loaded and cleared `eval_runs` times by the configured policy, greedily (ε = 0); a run ends
//! when the workspace looks clear in the heightmap or after more than
//! `eval_max_consecutive_failures` consecutive failures. Ground truth is read before and after
//! each run only to score it; no decision of the robot depends on it.
//!
//! Results file: JSON lines, one [`RunResult`] per run, appended and flushed as each run ends.
//! Runs already in the file (same scene path and run index) are skipped, so a restarted
//! controller continues an evaluation instead of repeating it.

use std::io::Write;
use std::path::Path;
use std::time::Instant;

use serde::{Deserialize, Serialize};

use crate::episode::{Environment, Episode, GroundTruth};
use crate::primitives::Arm;
use crate::servo::{RobotLink, ServoError};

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
    /// Ground truth after loading (evaluation only).
    pub objects_total: u32,
    /// Ground truth at the end of the run.
    pub objects_in_bin: u32,
    pub objects_in_workspace: u32,
    pub objects_elsewhere: u32,
    /// Grasp attempts: transitions whose action was not refused as invalid.
    pub attempts: u64,
    /// Attempts judged held after the lift.
    pub grasps_held: u64,
    /// Held objects released above the bin while still held.
    pub places_ok: u64,
    pub transitions: u64,
    pub invalid: u64,
    pub protective_stops: u64,
    /// Robot (simulated) time of the run, s.
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    /// Why the run could not be done (scene refused, no answer); the counts are then zero.
    pub error: Option<String>,
}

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

/// Results already in a results file (a torn last line is ignored).
pub fn read_results(path: &Path) -> Vec<RunResult> {
    std::fs::read_to_string(path)
        .map(|t| {
            t.lines()
                .filter_map(|l| serde_json::from_str(l).ok())
                .collect()
        })
        .unwrap_or_default()
}

/// Appends one result as a JSON line and flushes it.
pub fn append_result(path: &Path, r: &RunResult) -> anyhow::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| anyhow::anyhow!("{}: cannot open results file: {e}", path.display()))?;
    let mut line = serde_json::to_string(r)?;
    line.push('\n');
    f.write_all(line.as_bytes())?;
    f.sync_data()?;
    Ok(())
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
    let results_path = (!c.eval_results.is_empty()).then(|| std::path::PathBuf::from(&c.eval_results));
    let done = results_path
        .as_deref()
        .map(read_results)
        .unwrap_or_default();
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
            let mut result = RunResult {
                scene: scene.clone(),
                scene_name: name.clone(),
                run,
                policy: c.policy.name().to_string(),
                objects_total: 0,
                objects_in_bin: 0,
                objects_in_workspace: 0,
                objects_elsewhere: 0,
                attempts: 0,
                grasps_held: 0,
                places_ok: 0,
                transitions: 0,
                invalid: 0,
                protective_stops: 0,
                sim_time_s: 0.0,
                wall_time_s: 0.0,
                error: None,
            };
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
                    // Forget the motion and failure history of the previous run.
                    arm.servo.commanded = None;
                    episode.consecutive_failures = 0;
                    episode.stats = Default::default();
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
                    result.transitions = stats.transitions;
                    result.invalid = stats.invalid;
                    result.protective_stops = stats.protective_stops;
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
