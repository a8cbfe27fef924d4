//! `qpick eval`: the paper's protocol. Each scene file is loaded and cleared `--runs` times by
//! the greedy policy (no exploration, no learning) through the real processes; a run ends
//! when the workspace looks clear or after more than 5 consecutive failures. Ground truth is
//! read only to score the run (scoring: `eval_summary`).

use std::path::PathBuf;

use crate::supervisor::{self, SupervisorOptions};
use anyhow::{bail, Context, Result};
use ipc_types::config::{Config, ControllerMode};
use ipc_types::messages::ProcessKind;
use ipc_types::records::checkpoint::{checkpoint_paths, read_meta};
use ipc_types::records::eval_result::{read_results, RESULTS_FILE};
use ipc_types::records::transition::TRANSITIONS_FILE;
use ipc_types::records::BadLine;

pub use crate::eval_summary::{format_table, summarise_all, EvalSummary};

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
    /// `--viewer` / `--record` (and the demo's GIF): what the viewer logs, if anything.
    pub viewer: crate::viewer::ViewerOptions,
}

pub fn eval(opts: &EvalOptions) -> Result<EvalSummary> {
    Ok(eval_viewed(opts)?.0)
}

/// [`eval`], with what the viewer logged when one was asked for.
pub fn eval_viewed(
    opts: &EvalOptions,
) -> Result<(EvalSummary, Option<crate::viewer::ViewerSummary>)> {
    if !["model", "random", "heuristic", "oracle"].contains(&opts.policy.as_str()) {
        bail!(
            "--policy {:?}: expected model, random, heuristic or oracle (sim-only ceiling)",
            opts.policy
        );
    }
    if opts.runs == 0 {
        bail!("--runs 0: expected at least one run per scene");
    }
    let scenes = resolve_suite(&opts.suite)?;
    let mut config = Config::load(&opts.config)?;
    if opts.policy == "model" {
        let model = opts.model.as_ref().context(
            "--policy model needs --model <checkpoint.safetensors> (e.g. models/qpick.safetensors)",
        )?;
        let (weights, sidecar) = checkpoint_paths(model);
        if !weights.exists() || !sidecar.exists() {
            bail!(
                "--model {}: no checkpoint there (expected {} and its sidecar {})",
                model.display(),
                weights.display(),
                sidecar.display()
            );
        }
        let meta = read_meta(model)?;
        config.model.backbone = meta.backbone;
        config.model.num_rotations = meta.num_rotations as u32;
        config.model.rotation_span_deg = meta.rotation_span_deg;
        config.model.use_depth = meta.use_depth;
        config.model.pad_rotations = meta.pad_rotations;
        config.model.push = meta.push;
        config.model.checkpoint = weights.canonicalize()?.display().to_string();
    }
    std::fs::create_dir_all(&opts.out_dir)
        .with_context(|| format!("cannot create {}", opts.out_dir.display()))?;
    let out_dir = opts.out_dir.canonicalize()?;
    let results_path = out_dir.join(RESULTS_FILE);
    let _ = std::fs::remove_file(&results_path);
    config.deployment.prefix = format!("ev{}", std::process::id());
    config.learning.enabled = false;
    config.learning.session_dir.clear();
    config.controller.mode = ControllerMode::Eval;
    config.controller.autorun = true;
    config.controller.transitions_log = out_dir.join(TRANSITIONS_FILE).display().to_string();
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
    let sup = SupervisorOptions {
        config_path,
        config: config.clone(),
        external: vec![],
        only: vec![],
        bin_dir: supervisor::default_bin_dir()?,
        log_dir: out_dir.join("logs"),
        primary: Some(ProcessKind::Controller),
    };
    let viewer = crate::viewer::supervise(&sup, &opts.viewer)?;
    let results = read_results(&results_path, BadLine::Fail).with_context(|| {
        format!(
            "the controller wrote no readable results at {}",
            results_path.display()
        )
    })?;
    let summary = summarise_all(
        &opts.policy,
        opts.model.as_ref().map(|m| m.display().to_string()),
        &results,
    );
    Ok((summary, viewer))
}
