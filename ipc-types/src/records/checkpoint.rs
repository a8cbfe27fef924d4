//! A checkpoint's files: `<stem>.safetensors` (every variable of the model and the optimiser's
//! momentum buffers, written and read by the inference process) and `<stem>.json`, the
//! sidecar described here: backbone, rotations, iteration, optimiser hyper-parameters and step
//! count, free-form config and metrics, and the learner's own state
//! ([`super::session::LearnerState`]). A shipped model is the same pair under `models/`;
//! `qpick eval`, `ship` and `plot` read its sidecar.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::RecordError;
use crate::config::Backbone;

/// The JSON sidecar of a checkpoint.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CheckpointMeta {
    pub backbone: Backbone,
    pub num_rotations: usize,
    pub rotation_span_deg: f64,
    pub use_depth: bool,
    pub rows: usize,
    pub cols: usize,
    /// Rotated views padded to the diagonal (absent in sidecars written before padding).
    #[serde(default)]
    pub pad_rotations: bool,
    /// The network has the push head (absent in sidecars of grasp-only models, and not
    /// written for them, so their sidecars stay as they were).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub push: bool,
    /// Training iterations the weights have learned from.
    pub iteration: u64,
    pub optimizer_steps: u64,
    pub learning_rate: f64,
    pub momentum: f64,
    pub weight_decay: f64,
    /// Anything the caller wants to keep (config, command, metrics, learner state).
    #[serde(default)]
    pub config: serde_json::Value,
    #[serde(default)]
    pub metrics: serde_json::Value,
    #[serde(default)]
    pub learner: serde_json::Value,
}

/// The two file paths of a checkpoint stem (`dir/name` or `dir/name.safetensors` →
/// `dir/name.safetensors`, `dir/name.json`).
pub fn checkpoint_paths(stem: &Path) -> (PathBuf, PathBuf) {
    let s = stem.as_os_str().to_string_lossy();
    let s = s.strip_suffix(".safetensors").unwrap_or(&s).to_string();
    (
        PathBuf::from(format!("{s}.safetensors")),
        PathBuf::from(format!("{s}.json")),
    )
}

/// The sidecar's text as written (pretty JSON).
pub fn meta_to_json(meta: &CheckpointMeta) -> Result<Vec<u8>, serde_json::Error> {
    serde_json::to_vec_pretty(meta)
}

/// Reads the sidecar of a checkpoint stem.
pub fn read_meta(stem: &Path) -> Result<CheckpointMeta, RecordError> {
    let (_, js) = checkpoint_paths(stem);
    let text = std::fs::read(&js).map_err(|e| RecordError::read(&js, "checkpoint sidecar", e))?;
    serde_json::from_slice(&text).map_err(|source| RecordError::Json {
        path: js,
        what: "checkpoint sidecar",
        source,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::session::LearnerState;
    use crate::records::{assert_same_document, workspace_root};

    #[test]
    fn a_stem_with_or_without_the_extension_names_the_same_pair() {
        let (st, js) = checkpoint_paths(Path::new("models/qpick.safetensors"));
        assert_eq!(st, Path::new("models/qpick.safetensors"));
        assert_eq!(js, Path::new("models/qpick.json"));
        assert_eq!(checkpoint_paths(Path::new("models/qpick")).1, js);
    }

    /// Every sidecar shipped under `models/` parses (its learner state too), and writing it
    /// again gives the same document (same fields, same order, same values).
    #[test]
    fn the_shipped_sidecars_parse_and_are_written_back_the_same() {
        let mut seen = 0;
        for dir in ["models", "models/experiments"] {
            for e in std::fs::read_dir(workspace_root().join(dir))
                .into_iter()
                .flatten()
                .flatten()
            {
                let weights = e.path();
                if weights.extension().is_none_or(|x| x != "safetensors") {
                    continue;
                }
                let meta = read_meta(&weights).unwrap();
                let (_, js) = checkpoint_paths(&weights);
                let text = std::fs::read_to_string(&js).unwrap();
                let written = String::from_utf8(meta_to_json(&meta).unwrap()).unwrap();
                assert_same_document(&written, &text, &js);
                if !meta.learner.is_null() {
                    let _: LearnerState = serde_json::from_value(meta.learner.clone())
                        .unwrap_or_else(|e| panic!("{}: learner state: {e}", js.display()));
                }
                seen += 1;
            }
        }
        assert!(seen >= 3, "the shipped models are where this test looks");
        let e = read_meta(Path::new("/nonexistent/m"))
            .unwrap_err()
            .to_string();
        assert!(e.contains("/nonexistent/m.json"), "{e}");
    }
}
