//! `qpick ship --session runs/NAME --name NAME`: copies a session's latest checkpoint into
//! `models/` with the training log it was learned from (`NAME.training.csv`, one row per
//! iteration) and a model card (`NAME.model.json`) whose training figures are computed from
//! that log here, never typed in. With `--average-last K` (K > 1) the model shipped is the
//! uniform mean of the session's last K kept checkpoints
//! ([`inference::checkpoint_average`]), and the card names their iterations.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde::Serialize;

use ipc_types::records::checkpoint::{checkpoint_paths, read_meta};
use ipc_types::records::session::LATEST_CHECKPOINT;
use ipc_types::records::training_log::{read_training_csv, training_csv};
use ipc_types::records::transition::{read_transitions, TRANSITIONS_FILE};

use inference::checkpoint_average::{average_checkpoints, last_kept};

use crate::training_log::{figures, TrainingFigures};

/// The model card written beside a shipped model.
#[derive(Debug, Clone, Serialize)]
pub struct ModelCard {
    pub model: String,
    pub training_log: String,
    pub session: String,
    pub backbone: String,
    pub num_rotations: usize,
    pub rotation_span_deg: f64,
    pub use_depth: bool,
    pub pad_rotations: bool,
    /// The kept checkpoints whose mean was shipped (absent: the latest checkpoint as it was).
    #[serde(skip_serializing_if = "Vec::is_empty")]
    pub averaged_checkpoint_iterations: Vec<u64>,
    /// The session's config, as trained (every knob).
    pub config: serde_json::Value,
    /// Computed from `training_log` (`qpick plot --training-log` prints the same).
    pub training: TrainingFigures,
    /// Median wall time between consecutive transitions of the session (s).
    pub median_iteration_wall_s: Option<f64>,
    pub commit: Option<String>,
    pub shipped_utc: String,
    pub command: String,
}

fn git_head() -> Option<String> {
    let out = std::process::Command::new("git")
        .args(["rev-parse", "HEAD"])
        .output()
        .ok()?;
    out.status
        .success()
        .then(|| String::from_utf8_lossy(&out.stdout).trim().to_string())
}

fn utc_now() -> String {
    std::process::Command::new("date")
        .args(["-u", "+%Y-%m-%dT%H:%M:%SZ"])
        .output()
        .ok()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim().to_string())
        .unwrap_or_default()
}

/// Median of the gaps between consecutive stamps (ns → s).
pub fn median_gap_s(stamps_ns: &[u64]) -> Option<f64> {
    let mut gaps: Vec<f64> = stamps_ns
        .windows(2)
        .filter(|w| w[1] > w[0])
        .map(|w| (w[1] - w[0]) as f64 * 1e-9)
        .collect();
    if gaps.is_empty() {
        return None;
    }
    gaps.sort_by(f64::total_cmp);
    Some(gaps[gaps.len() / 2])
}

/// Ships `session` as `out_dir/name.*`: its latest checkpoint when `average_last` is 1, the
/// mean of its last `average_last` kept checkpoints otherwise.
pub fn ship(
    session: &Path,
    name: &str,
    out_dir: &Path,
    average_last: usize,
) -> Result<Vec<PathBuf>> {
    if name.is_empty() || name.contains(['/', '\\']) {
        bail!("--name {name:?}: expected a plain file name such as qpick-light");
    }
    // The checkpoints to average, checked against the latest before anything is written.
    let to_average = match average_last {
        1 => Vec::new(),
        k => last_kept(session, k)?,
    };
    let stem = session.join(LATEST_CHECKPOINT);
    let (weights, sidecar) = checkpoint_paths(&stem);
    if !weights.exists() || !sidecar.exists() {
        bail!(
            "{}: no checkpoint (expected {} and {})",
            session.display(),
            weights.display(),
            sidecar.display()
        );
    }
    if let Some(&(newest, _)) = to_average.last() {
        let latest = read_meta(&stem)?.iteration;
        if newest != latest {
            bail!(
                "{}: the latest checkpoint is at iteration {latest} but the newest kept one at {newest}: average a finished run (learning.checkpoint_every divides its iterations)",
                session.display()
            );
        }
    }
    let transitions = session.join(TRANSITIONS_FILE);
    let records = read_transitions(&transitions)?;
    if records.is_empty() {
        bail!(
            "{}: no transitions to ship a training log from",
            transitions.display()
        );
    }
    let csv = training_csv(&records);
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let model = out_dir.join(format!("{name}.safetensors"));
    let model_json = out_dir.join(format!("{name}.json"));
    let log = out_dir.join(format!("{name}.training.csv"));
    let card_path = out_dir.join(format!("{name}.model.json"));
    std::fs::write(&log, &csv).with_context(|| format!("cannot write {}", log.display()))?;
    let rows = read_training_csv(&log)?;
    let (meta, averaged) = if to_average.is_empty() {
        std::fs::copy(&weights, &model)
            .with_context(|| format!("cannot copy {} to {}", weights.display(), model.display()))?;
        std::fs::copy(&sidecar, &model_json).with_context(|| {
            format!(
                "cannot copy {} to {}",
                sidecar.display(),
                model_json.display()
            )
        })?;
        (read_meta(&stem)?, Vec::new())
    } else {
        let (iterations, stems): (Vec<u64>, Vec<PathBuf>) = to_average.into_iter().unzip();
        (
            average_checkpoints(&stems, &out_dir.join(name))?,
            iterations,
        )
    };
    let config_text = std::fs::read_to_string(session.join("config.toml")).unwrap_or_default();
    let config = toml::from_str::<toml::Value>(&config_text)
        .ok()
        .and_then(|v| serde_json::to_value(v).ok())
        .unwrap_or(serde_json::Value::Null);
    let mut stamps: Vec<u64> = records.iter().map(|r| r.stamp_ns).collect();
    stamps.sort_unstable();
    let card = ModelCard {
        model: model.display().to_string(),
        training_log: log.display().to_string(),
        session: session.display().to_string(),
        backbone: format!("{:?}", meta.backbone).to_lowercase(),
        num_rotations: meta.num_rotations,
        rotation_span_deg: meta.rotation_span_deg,
        use_depth: meta.use_depth,
        pad_rotations: meta.pad_rotations,
        averaged_checkpoint_iterations: averaged,
        config,
        training: figures(&rows),
        median_iteration_wall_s: median_gap_s(&stamps),
        commit: git_head(),
        shipped_utc: utc_now(),
        command: format!(
            "qpick ship --session {} --name {name} --out {}{}",
            session.display(),
            out_dir.display(),
            match average_last {
                1 => String::new(),
                k => format!(" --average-last {k}"),
            }
        ),
    };
    std::fs::write(&card_path, serde_json::to_string_pretty(&card)? + "\n")
        .with_context(|| format!("cannot write {}", card_path.display()))?;
    Ok(vec![model, model_json, log, card_path])
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn median_gap_ignores_out_of_order_stamps() {
        assert_eq!(median_gap_s(&[0, 1_000_000_000]), Some(1.0));
        assert_eq!(median_gap_s(&[5]), None);
        let m = median_gap_s(&[0, 100, 300, 600]).unwrap();
        assert!((m - 200e-9).abs() < 1e-15);
    }

    #[test]
    fn a_session_without_a_checkpoint_is_refused_naming_it() {
        let dir = std::env::temp_dir().join(format!("ship-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let e = ship(&dir, "m", &dir.join("out"), 1)
            .unwrap_err()
            .to_string();
        assert!(e.contains("no checkpoint"), "{e}");
        assert!(ship(&dir, "a/b", &dir, 1).is_err());
        let e = ship(&dir, "m", &dir, 0).unwrap_err().to_string();
        assert!(e.contains("--average-last 0"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
