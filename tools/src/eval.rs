//! `qpick eval`: the paper's protocol. Each scene file is loaded and cleared `--runs` times by
//! the greedy policy (no exploration, no learning) through the real processes; a run ends
//! when the workspace looks clear or after more than 5 consecutive failures. Ground truth is
//! read only to score the run.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use ipc_types::config::{Config, ControllerMode};
use ipc_types::messages::ProcessKind;
use serde::Serialize;

use crate::supervisor::{self, SupervisorOptions};

pub use controller::eval::RunResult;

/// A rate with its 95 % interval over runs.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Rate {
    pub value: f64,
    /// Half-width of the 95 % t-interval of the per-run rates (0 with one run).
    pub ci95: f64,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct SceneSummary {
    pub scene: String,
    pub runs: usize,
    pub grasp_success_rate: f64,
    pub place_success_rate: f64,
    pub completion_rate: f64,
    pub grasp_success_ci95: f64,
    pub place_success_ci95: f64,
    pub completion_ci95: f64,
    pub attempts: u64,
    pub errors: Vec<String>,
}

#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct EvalSummary {
    pub policy: String,
    pub model: Option<String>,
    pub scenes: Vec<SceneSummary>,
    pub overall: SceneSummary,
}

fn ratio(num: f64, den: f64) -> f64 {
    if den > 0.0 {
        num / den
    } else {
        0.0
    }
}

/// Two-sided 95 % Student-t quantile for `dof` degrees of freedom.
fn t95(dof: usize) -> f64 {
    const TABLE: [f64; 30] = [
        12.706, 4.303, 3.182, 2.776, 2.571, 2.447, 2.365, 2.306, 2.262, 2.228, 2.201, 2.179, 2.160,
        2.145, 2.131, 2.120, 2.110, 2.101, 2.093, 2.086, 2.080, 2.074, 2.069, 2.064, 2.060, 2.056,
        2.052, 2.048, 2.045, 2.042,
    ];
    match dof {
        0 => 0.0,
        d if d <= 30 => TABLE[d - 1],
        _ => 1.96,
    }
}

/// Half-width of the 95 % interval of the mean of `xs`.
pub fn ci95(xs: &[f64]) -> f64 {
    let n = xs.len();
    if n < 2 {
        return 0.0;
    }
    let mean = xs.iter().sum::<f64>() / n as f64;
    let var = xs.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    t95(n - 1) * (var / n as f64).sqrt()
}

/// Pools runs: rates are ratios of sums (as the paper counts), intervals over per-run rates.
pub fn summarise(name: &str, runs: &[&RunResult]) -> SceneSummary {
    let ok: Vec<&&RunResult> = runs.iter().filter(|r| r.error.is_none()).collect();
    let sum = |f: fn(&RunResult) -> f64| ok.iter().map(|r| f(r)).sum::<f64>();
    let attempts = sum(|r| r.attempts as f64);
    let held = sum(|r| r.grasps_held as f64);
    let placed = sum(|r| r.places_ok as f64);
    let total = sum(|r| r.objects_total as f64);
    let in_bin = sum(|r| r.objects_in_bin as f64);
    let per_run = |f: fn(&RunResult) -> f64| ok.iter().map(|r| f(r)).collect::<Vec<_>>();
    SceneSummary {
        scene: name.to_string(),
        runs: ok.len(),
        grasp_success_rate: ratio(held, attempts),
        place_success_rate: ratio(placed, held),
        completion_rate: ratio(in_bin, total),
        grasp_success_ci95: ci95(&per_run(|r| ratio(r.grasps_held as f64, r.attempts as f64))),
        place_success_ci95: ci95(&per_run(|r| {
            ratio(r.places_ok as f64, r.grasps_held as f64)
        })),
        completion_ci95: ci95(&per_run(|r| {
            ratio(r.objects_in_bin as f64, r.objects_total as f64)
        })),
        attempts: attempts as u64,
        errors: runs.iter().filter_map(|r| r.error.clone()).collect(),
    }
}

pub fn summarise_all(policy: &str, model: Option<String>, results: &[RunResult]) -> EvalSummary {
    let mut names: Vec<String> = results.iter().map(|r| r.scene.clone()).collect();
    names.dedup();
    let mut seen = std::collections::HashSet::new();
    names.retain(|n| seen.insert(n.clone()));
    let scenes = names
        .iter()
        .map(|n| {
            let runs: Vec<&RunResult> = results.iter().filter(|r| &r.scene == n).collect();
            let label = runs
                .first()
                .map(|r| {
                    if r.scene_name.is_empty() {
                        scene_label(n)
                    } else {
                        r.scene_name.clone()
                    }
                })
                .unwrap_or_default();
            summarise(&label, &runs)
        })
        .collect();
    let all: Vec<&RunResult> = results.iter().collect();
    EvalSummary {
        policy: policy.to_string(),
        model,
        scenes,
        overall: summarise("overall", &all),
    }
}

fn scene_label(path: &str) -> String {
    Path::new(path)
        .file_stem()
        .map(|s| s.to_string_lossy().to_string())
        .unwrap_or_else(|| path.to_string())
}

/// Table I of the paper: per scene, grasp success, place success and completion (%, ± 95 %).
pub fn format_table(s: &EvalSummary) -> String {
    let mut out = format!(
        "policy {}{}\n| {:<16} | {:>4} | {:>18} | {:>18} | {:>18} |\n|{}|\n",
        s.policy,
        s.model
            .as_ref()
            .map_or(String::new(), |m| format!(", model {m}")),
        "scene",
        "runs",
        "grasp success %",
        "place success %",
        "completion %",
        "-".repeat(88)
    );
    for r in s.scenes.iter().chain(std::iter::once(&s.overall)) {
        out.push_str(&format!(
            "| {:<16} | {:>4} | {:>9.1} ± {:>5.1} | {:>9.1} ± {:>5.1} | {:>9.1} ± {:>5.1} |\n",
            r.scene,
            r.runs,
            100.0 * r.grasp_success_rate,
            100.0 * r.grasp_success_ci95,
            100.0 * r.place_success_rate,
            100.0 * r.place_success_ci95,
            100.0 * r.completion_rate,
            100.0 * r.completion_ci95
        ));
        for e in &r.errors {
            out.push_str(&format!("|   error: {e}\n"));
        }
    }
    out
}

/// The scene files of a suite: `paper` (scenes/paper), a directory of `.toml`, or one file.
pub fn resolve_suite(suite: &str) -> Result<Vec<PathBuf>> {
    let path = if suite == "paper" {
        PathBuf::from("scenes/paper")
    } else {
        PathBuf::from(suite)
    };
    let files = if path.is_dir() {
        let mut v: Vec<PathBuf> = std::fs::read_dir(&path)
            .with_context(|| format!("cannot list {}", path.display()))?
            .flatten()
            .map(|e| e.path())
            .filter(|p| p.extension().is_some_and(|e| e == "toml"))
            .collect();
        v.sort();
        v
    } else if path.is_file() {
        vec![path.clone()]
    } else {
        bail!("--suite {suite:?}: expected `paper`, a directory of scene files or a scene file; {} does not exist", path.display());
    };
    if files.is_empty() {
        bail!(
            "--suite {suite:?}: {} holds no .toml scene files",
            path.display()
        );
    }
    // Refuse a bad file before anything starts, with the scene parser's own error.
    for f in &files {
        sim_server::scene::Scene::load(f).map_err(|e| anyhow::anyhow!("{e}"))?;
    }
    files
        .into_iter()
        .map(|f| {
            f.canonicalize()
                .with_context(|| format!("cannot resolve {}", f.display()))
        })
        .collect()
}

#[derive(Debug, Clone)]
pub struct EvalOptions {
    pub config: PathBuf,
    pub model: Option<PathBuf>,
    pub suite: String,
    pub runs: u32,
    pub policy: String,
    /// Where the config, results and logs go.
    pub out_dir: PathBuf,
}

pub fn eval(opts: &EvalOptions) -> Result<EvalSummary> {
    if !["model", "random", "heuristic"].contains(&opts.policy.as_str()) {
        bail!(
            "--policy {:?}: expected model, random or heuristic",
            opts.policy
        );
    }
    if opts.runs == 0 {
        bail!("--runs 0: expected at least one run per scene");
    }
    let scenes = resolve_suite(&opts.suite)?;
    let mut config = Config::load(&opts.config)?;
    if opts.policy == "model" {
        let model = opts
            .model
            .as_ref()
            .context("--policy model needs --model <checkpoint.safetensors> (e.g. models/qpick-light.safetensors)")?;
        let (weights, sidecar) = inference::checkpoint::paths(model);
        if !weights.exists() || !sidecar.exists() {
            bail!(
                "--model {}: no checkpoint there (expected {} and its sidecar {})",
                model.display(),
                weights.display(),
                sidecar.display()
            );
        }
        let meta = inference::checkpoint::read_meta(model)?;
        config.model.backbone = meta.backbone;
        config.model.num_rotations = meta.num_rotations as u32;
        config.model.rotation_span_deg = meta.rotation_span_deg;
        config.model.use_depth = meta.use_depth;
        config.model.checkpoint = weights.canonicalize()?.display().to_string();
    }
    std::fs::create_dir_all(&opts.out_dir)
        .with_context(|| format!("cannot create {}", opts.out_dir.display()))?;
    let out_dir = opts.out_dir.canonicalize()?;
    let results_path = out_dir.join("results.jsonl");
    let _ = std::fs::remove_file(&results_path);
    config.deployment.prefix = format!("ev{}", std::process::id());
    config.learning.enabled = false;
    config.learning.session_dir.clear();
    config.controller.mode = ControllerMode::Eval;
    config.controller.autorun = true;
    config.controller.transitions_log = out_dir.join("transitions.jsonl").display().to_string();
    let _ = std::fs::remove_file(&config.controller.transitions_log);
    config.controller.eval_scenes = scenes.iter().map(|p| p.display().to_string()).collect();
    config.controller.eval_runs = opts.runs;
    config.controller.eval_results = results_path.display().to_string();
    config.controller.policy = opts
        .policy
        .parse()
        .map_err(|e: String| anyhow::anyhow!(e))?;
    let config_path = out_dir.join("config.toml");
    std::fs::write(&config_path, toml::to_string(&config)?)?;
    supervisor::run(&SupervisorOptions {
        config_path,
        config: config.clone(),
        external: vec![],
        only: vec![],
        bin_dir: supervisor::default_bin_dir()?,
        log_dir: out_dir.join("logs"),
        primary: Some(ProcessKind::Controller),
    })?;
    let text = std::fs::read_to_string(&results_path).with_context(|| {
        format!(
            "the controller wrote no results at {}",
            results_path.display()
        )
    })?;
    let results: Vec<RunResult> = text
        .lines()
        .filter(|l| !l.trim().is_empty())
        .enumerate()
        .map(|(i, l)| {
            serde_json::from_str(l)
                .with_context(|| format!("{}:{}: unreadable result", results_path.display(), i + 1))
        })
        .collect::<Result<_>>()?;
    Ok(summarise_all(
        &opts.policy,
        opts.model.as_ref().map(|m| m.display().to_string()),
        &results,
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn run(
        scene: &str,
        attempts: u64,
        held: u64,
        placed: u64,
        total: u32,
        in_bin: u32,
    ) -> RunResult {
        RunResult {
            scene: scene.into(),
            scene_name: String::new(),
            run: 0,
            policy: "model".into(),
            objects_total: total,
            objects_in_bin: in_bin,
            objects_in_workspace: total - in_bin,
            objects_elsewhere: 0,
            attempts,
            grasps_held: held,
            places_ok: placed,
            transitions: attempts,
            invalid: 0,
            protective_stops: 0,
            sim_time_s: 0.0,
            wall_time_s: 0.0,
            error: None,
        }
    }

    #[test]
    fn rates_are_ratios_of_sums_per_scene_and_overall() {
        let results = vec![
            run("a.toml", 10, 8, 8, 8, 8),
            run("a.toml", 10, 6, 5, 8, 5),
            run("b.toml", 4, 2, 2, 6, 2),
        ];
        let s = summarise_all("model", None, &results);
        assert_eq!(s.scenes.len(), 2);
        assert_eq!(s.scenes[0].scene, "a");
        assert!((s.scenes[0].grasp_success_rate - 0.7).abs() < 1e-12);
        assert!((s.scenes[0].place_success_rate - 13.0 / 14.0).abs() < 1e-12);
        assert!((s.scenes[0].completion_rate - 13.0 / 16.0).abs() < 1e-12);
        assert!((s.overall.grasp_success_rate - 16.0 / 24.0).abs() < 1e-12);
        assert!(s.scenes[0].grasp_success_ci95 > 0.0);
        assert_eq!(
            s.scenes[1].grasp_success_ci95, 0.0,
            "one run has no interval"
        );
    }

    #[test]
    fn ci95_matches_a_hand_computation() {
        // mean 0.5, sd 0.1 over 5 runs: 2.776 · 0.1 / √5.
        let xs = [0.4, 0.5, 0.6, 0.5, 0.5];
        let sd = (0.02f64 / 4.0).sqrt();
        assert!((ci95(&xs) - 2.776 * sd / 5f64.sqrt()).abs() < 1e-9);
    }

    #[test]
    fn errors_are_kept_out_of_the_rates() {
        let mut bad = run("a.toml", 0, 0, 0, 0, 0);
        bad.error = Some("scene failed to load".into());
        let s = summarise_all("random", None, &[run("a.toml", 2, 1, 1, 2, 1), bad]);
        assert_eq!(s.scenes[0].runs, 1);
        assert_eq!(s.scenes[0].errors.len(), 1);
        assert!(format_table(&s).contains("scene failed to load"));
    }
}
