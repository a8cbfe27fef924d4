//! `qpick train`: the self-supervised loop through the real processes, in one session
//! directory that holds everything and can be resumed exactly.
//!
//! Session layout (`runs/NAME/`):
//! * `config.toml` — the session's config (written once; `--resume` reuses it);
//! * `transitions.jsonl` — the controller's append-only log, flushed before each publish;
//! * `learner/`, `heightmaps/`, `checkpoints/` — the learner's (see
//!   `ipc_types::records::session`);
//! * `metrics.csv` — one row per transition with rolling success rates and the loss;
//! * `training.csv` — the training log that ships beside a model
//!   (`iteration,epsilon,explored,attempted,held,placed,reward`), written at the end of a run;
//! * `logs/` — each process's log.

use std::io::{BufRead, BufReader, Seek, SeekFrom, Write};
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use anyhow::{bail, Context, Result};
use ipc_types::config::{Backbone, Config, ControllerMode};
use ipc_types::messages::{outcome, ProcessKind};
use ipc_types::records::checkpoint::checkpoint_paths;
use ipc_types::records::session::LATEST_CHECKPOINT;
use ipc_types::records::training_log::{training_csv, TrainingRow, TRAINING_CSV_FILE};
use ipc_types::records::transition::{read_transitions, TransitionRecord, TRANSITIONS_FILE};

use crate::supervisor::{self, SupervisorOptions};
use crate::training_log::Rolling;

#[derive(Debug, Clone)]
pub struct TrainOptions {
    pub session: PathBuf,
    pub base_config: PathBuf,
    pub iterations: u64,
    pub resume: bool,
    pub no_depth: bool,
    pub no_replay: bool,
    /// `--no-pretrain`: the densenet121 backbone from fresh weights.
    pub no_pretrain: bool,
    /// Use the densenet121 backbone with ImageNet weights (blocked unless present).
    pub pretrained: bool,
    /// `--push` / `--no-push`: the push head on or off (`None`: as the base config says).
    pub push: Option<bool>,
    pub progress: bool,
    /// `--viewer` / `--record`: what the viewer logs, if anything.
    pub viewer: crate::viewer::ViewerOptions,
}

/// Where the session's files live.
pub struct SessionPaths {
    pub dir: PathBuf,
    pub config: PathBuf,
    pub run_config: PathBuf,
    pub transitions: PathBuf,
    pub metrics: PathBuf,
    pub training_csv: PathBuf,
    pub logs: PathBuf,
}

impl SessionPaths {
    pub fn new(dir: &Path) -> Result<SessionPaths> {
        std::fs::create_dir_all(dir)
            .with_context(|| format!("cannot create session directory {}", dir.display()))?;
        let dir = dir
            .canonicalize()
            .with_context(|| format!("cannot resolve {}", dir.display()))?;
        Ok(SessionPaths {
            config: dir.join("config.toml"),
            run_config: dir.join(".run-config.toml"),
            transitions: dir.join(TRANSITIONS_FILE),
            metrics: dir.join("metrics.csv"),
            training_csv: dir.join(TRAINING_CSV_FILE),
            logs: dir.join("logs"),
            dir,
        })
    }
}

/// A deployment prefix for a session: its directory name and a hash of its full path, so that
/// two sessions never share services (even `a/run` and `b/run`).
pub fn session_prefix(dir: &Path) -> String {
    use std::hash::{Hash, Hasher};
    let name: String = dir
        .file_name()
        .map(|n| n.to_string_lossy().to_string())
        .unwrap_or_default()
        .chars()
        .filter(|c| c.is_ascii_alphanumeric() || *c == '-' || *c == '_')
        .take(16)
        .collect();
    let mut h = std::collections::hash_map::DefaultHasher::new();
    dir.hash(&mut h);
    format!(
        "tr-{}-{:08x}",
        if name.is_empty() { "session" } else { &name },
        h.finish() as u32
    )
}

/// Creates (or, with `--resume`, reopens) the session and returns its config.
pub fn prepare_session(opts: &TrainOptions, paths: &SessionPaths) -> Result<Config> {
    let exists = paths.config.exists();
    if exists && !opts.resume {
        bail!(
            "session {} already exists: pass --resume to continue it, or choose another --session",
            paths.dir.display()
        );
    }
    if !exists && opts.resume {
        bail!(
            "--resume: {} holds no session (no config.toml)",
            paths.dir.display()
        );
    }
    let config = if exists {
        Config::load(&paths.config)?
    } else {
        let mut c = Config::load(&opts.base_config)?;
        c.deployment.prefix = session_prefix(&paths.dir);
        c.controller.mode = ControllerMode::Train;
        c.controller.autorun = true;
        c.controller.transitions_log = paths.transitions.display().to_string();
        c.controller.iterations = opts.iterations;
        c.learning.enabled = true;
        c.learning.session_dir = paths.dir.display().to_string();
        c.model.use_depth = !opts.no_depth;
        if opts.no_replay {
            c.learning.replay_updates_per_iteration = 0;
        }
        if let Some(push) = opts.push {
            c.model.push = push;
        }
        if opts.no_pretrain || opts.pretrained {
            c.model.backbone = Backbone::Densenet121;
        }
        if opts.no_pretrain {
            c.model.pretrained_weights.clear();
        }
        if opts.pretrained {
            let weights = &c.model.pretrained_weights;
            if weights.is_empty() || !Path::new(weights).exists() {
                bail!(
                    "blocked: the pretrained densenet121 arm needs ImageNet weights converted to safetensors \
                     (torchvision names) at model.pretrained_weights ({:?}); none can be downloaded on this machine. \
                     Use --no-pretrain for the same backbone from fresh weights.",
                    weights
                );
            }
        }
        std::fs::write(&paths.config, toml::to_string(&c)?)
            .with_context(|| format!("cannot write {}", paths.config.display()))?;
        c
    };
    Ok(config)
}

/// Runs (or resumes) training until the session holds `controller.iterations` transitions.
pub fn train(opts: &TrainOptions) -> Result<()> {
    let paths = SessionPaths::new(&opts.session)?;
    let mut config = prepare_session(opts, &paths)?;
    if opts.resume && opts.iterations > 0 {
        // `--iterations` on resume raises (or keeps) the session's target.
        config.controller.iterations = opts.iterations;
        std::fs::write(&paths.config, toml::to_string(&config)?)?;
    }
    let target = config.controller.iterations;
    let done = read_transitions(&paths.transitions)?.len() as u64;
    if target > 0 && done >= target {
        println!(
            "session {} already holds {done} of {target} iterations",
            paths.dir.display()
        );
        return Ok(());
    }
    // The controller counts `iterations` against its log's total, across restarts.
    let run_config = config.clone();
    std::fs::write(&paths.run_config, toml::to_string(&run_config)?)?;

    let stop = Arc::new(AtomicBool::new(false));
    let monitor = {
        let stop = Arc::clone(&stop);
        let paths_transitions = paths.transitions.clone();
        let metrics = paths.metrics.clone();
        let checkpoint = checkpoint_paths(&paths.dir.join(LATEST_CHECKPOINT)).1;
        let show = opts.progress;
        std::thread::spawn(move || {
            monitor(
                &paths_transitions,
                &metrics,
                &checkpoint,
                target,
                show,
                &stop,
            )
        })
    };
    let sup = SupervisorOptions {
        config_path: paths.run_config.clone(),
        config: run_config,
        external: vec![],
        only: vec![],
        bin_dir: supervisor::default_bin_dir()?,
        log_dir: paths.logs.clone(),
        primary: Some(ProcessKind::Controller),
    };
    let result = crate::viewer::supervise(&sup, &opts.viewer);
    stop.store(true, Ordering::Relaxed);
    let summary = monitor
        .join()
        .map_err(|_| anyhow::anyhow!("progress monitor panicked"))??;
    // The training log that ships beside a model (one row per iteration), rewritten whole
    // from the transitions log so that a resumed session's file is complete.
    let records = read_transitions(&paths.transitions)?;
    std::fs::write(&paths.training_csv, training_csv(&records))
        .with_context(|| format!("cannot write {}", paths.training_csv.display()))?;
    result?;
    println!("{summary}");
    println!("training log: {}", paths.training_csv.display());
    Ok(())
}

fn last_loss(checkpoint_json: &Path) -> Option<f64> {
    let text = std::fs::read_to_string(checkpoint_json).ok()?;
    let v: serde_json::Value = serde_json::from_str(&text).ok()?;
    v.get("metrics")?.get("last_loss")?.as_f64()
}

/// Follows the transitions log: progress bar and metrics CSV. Returns a summary line.
fn monitor(
    transitions: &Path,
    metrics_path: &Path,
    checkpoint: &Path,
    target: u64,
    show: bool,
    stop: &AtomicBool,
) -> Result<String> {
    let mut rolling = Rolling::new(200);
    let mut offset = 0u64;
    let mut partial = String::new();
    let mut count = 0u64;
    let new_metrics = !metrics_path.exists();
    let mut metrics = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(metrics_path)
        .with_context(|| format!("cannot open {}", metrics_path.display()))?;
    if new_metrics {
        writeln!(metrics, "iteration,reward,held,placed,explored,epsilon,rolling_success_200,rolling_greedy_success_200,loss,motion_time_s,stamp_ns")?;
    }
    // Rows already in the CSV (resume): do not write them again.
    let rows_written = std::fs::read_to_string(metrics_path)
        .map(|t| t.lines().count().saturating_sub(1) as u64)
        .unwrap_or(0);
    let bar = if show {
        let b = indicatif::ProgressBar::new(target.max(1));
        b.set_style(
            indicatif::ProgressStyle::with_template(
                "{bar:30} {pos}/{len} it | {msg} | {per_sec} | eta {eta}",
            )
            .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
        );
        Some(b)
    } else {
        None
    };
    let started = Instant::now();
    let mut first_count = None;
    let mut last_epsilon = 0.0;
    loop {
        let finished = stop.load(Ordering::Relaxed);
        if let Ok(mut f) = std::fs::File::open(transitions) {
            f.seek(SeekFrom::Start(offset))?;
            let mut reader = BufReader::new(f);
            let mut line = String::new();
            while reader.read_line(&mut line)? > 0 {
                offset += line.len() as u64;
                if !line.ends_with('\n') {
                    partial.push_str(&line);
                    line.clear();
                    continue;
                }
                let full = std::mem::take(&mut partial) + &line;
                line.clear();
                let Ok(rec) = serde_json::from_str::<TransitionRecord>(full.trim()) else {
                    continue;
                };
                rolling.push(&TrainingRow::from_record(&rec));
                count += 1;
                last_epsilon = rec.epsilon;
                if count > rows_written {
                    let loss = last_loss(checkpoint).map_or(String::new(), |l| format!("{l:.6}"));
                    writeln!(
                        metrics,
                        "{},{},{},{},{},{:.4},{:.4},{:.4},{},{:.3},{}",
                        rec.iteration,
                        rec.reward,
                        (rec.outcome & outcome::HELD != 0) as u8,
                        (rec.outcome & outcome::PLACED != 0) as u8,
                        (rec.outcome & outcome::EXPLORED != 0) as u8,
                        rec.epsilon,
                        rolling.success(),
                        rolling.greedy_success(),
                        loss,
                        rec.motion_time_s,
                        rec.stamp_ns
                    )?;
                }
            }
            metrics.flush()?;
        }
        first_count.get_or_insert(count);
        if let Some(b) = &bar {
            b.set_position(count.min(target.max(1)));
            let loss = last_loss(checkpoint).map_or("-".into(), |l| format!("{l:.4}"));
            b.set_message(format!(
                "grasp {:.1}% (greedy {}) | ε {:.2} | loss {loss}",
                100.0 * rolling.success(),
                rolling
                    .greedy_rate()
                    .map_or("-".into(), |r| format!("{:.1}%", 100.0 * r)),
                last_epsilon
            ));
        }
        if finished {
            break;
        }
        std::thread::sleep(Duration::from_millis(500));
    }
    if let Some(b) = bar {
        b.finish();
    }
    let new = count - first_count.unwrap_or(0);
    Ok(format!(
        "{count} iterations in the session ({new} this run, {:.2} it/s); rolling grasp success over the last 200 attempts {:.1}%, greedy {}",
        new as f64 / started.elapsed().as_secs_f64().max(1e-9),
        100.0 * rolling.success(),
        rolling.greedy_rate().map_or("-".into(), |r| format!("{:.1}%", 100.0 * r)),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn session_prefix_is_a_valid_prefix() {
        let p = session_prefix(Path::new("runs/my session!/"));
        assert!(ipc_types::services::validate_prefix(&p).is_ok(), "{p}");
        assert!(session_prefix(Path::new("runs/a")).starts_with("tr-a-"));
        assert_ne!(
            session_prefix(Path::new("x/run")),
            session_prefix(Path::new("y/run"))
        );
    }
}
