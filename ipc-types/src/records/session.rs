//! The learner's part of a training session directory (`learning.session_dir`, which
//! `qpick train` makes the same directory as the controller's transitions log):
//!
//! * `heightmaps/<frame_id:010>.color.png` (RGB8) and `.depth.png` (16-bit, 10 µm units, as
//!   VPG): the heightmaps the transitions refer to;
//! * `learner/transitions.jsonl`: one [`ReplayEntry`] per line, appended and synced before the
//!   acknowledgement that covers it;
//! * `checkpoints/latest.{safetensors,json}` after every trained iteration and
//!   `checkpoints/iter_<n:06>.*` every `learning.checkpoint_every` iterations; the sidecar's
//!   `learner` field is a [`LearnerState`].
//!
//! Written by the inference process; read back by it on a restart and by `qpick plot`
//! (checkpoint and newest heightmap) and the offline examples.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};

use super::{f32_or_nan, read_json_lines_or_empty, BadLine, RecordError};

/// The learner's replay log, relative to the session directory.
pub const REPLAY_LOG: &str = "learner/transitions.jsonl";

/// What the replay log is called in errors.
pub const REPLAY_LOG_WHAT: &str = "replay log";

/// The heightmap directory, relative to the session directory.
pub const HEIGHTMAPS_DIR: &str = "heightmaps";

/// The checkpoint directory, relative to the session directory.
pub const CHECKPOINTS_DIR: &str = "checkpoints";

/// The stem of the checkpoint written after every trained iteration, relative to the session.
pub const LATEST_CHECKPOINT: &str = "checkpoints/latest";

/// The stem of the checkpoint kept after `iteration` trained iterations, relative to the session.
pub fn iteration_checkpoint(iteration: u64) -> String {
    format!("{CHECKPOINTS_DIR}/iter_{iteration:06}")
}

/// Depth heightmap PNG unit (m per level), as VPG (`depth × 100000` in 16 bits).
pub const DEPTH_PNG_UNIT_M: f32 = 1e-5;

const COLOR_SUFFIX: &str = ".color.png";
const DEPTH_SUFFIX: &str = ".depth.png";

/// The colour and depth PNG paths of a frame's heightmap in a heightmap directory.
pub fn heightmap_paths(dir: &Path, frame_id: u64) -> (PathBuf, PathBuf) {
    (
        dir.join(format!("{frame_id:010}{COLOR_SUFFIX}")),
        dir.join(format!("{frame_id:010}{DEPTH_SUFFIX}")),
    )
}

/// The frame id of a colour heightmap's file name (`0000000042.color.png` → 42).
pub fn heightmap_frame_id(file_name: &str) -> Option<u64> {
    file_name.strip_suffix(COLOR_SUFFIX)?.parse().ok()
}

/// One remembered transition (a line of `learner/transitions.jsonl`).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct ReplayEntry {
    pub iteration: u64,
    pub frame_id_s: u64,
    pub frame_id_s_next: u64,
    pub rotation: u32,
    pub row: u32,
    pub col: u32,
    pub reward: f32,
    /// NaN (JSON `null`) where the network could not see the pixel.
    #[serde(deserialize_with = "f32_or_nan")]
    pub next_max_q: f32,
    #[serde(deserialize_with = "f32_or_nan")]
    pub predicted_q: f32,
    pub label: f32,
    pub outcome: u32,
    pub epsilon: f32,
    /// |Q predicted at the last update − label|; the replay's priority.
    #[serde(default, deserialize_with = "f32_or_nan")]
    pub surprise: f32,
    /// The action's primitive (absent: a grasp, as every log before pushes).
    #[serde(default, skip_serializing_if = "super::is_grasp")]
    pub primitive: u32,
}

/// Every entry of a replay log; no file yet is no entry. An unreadable line (a write torn
/// by a crash: that transition was never acknowledged) is skipped with a warning naming the
/// file and line.
pub fn read_replay_log(path: &Path) -> Result<Vec<ReplayEntry>, RecordError> {
    read_json_lines_or_empty(path, REPLAY_LOG_WHAT, BadLine::Skip)
}

/// Learner state kept in the checkpoint sidecar's `learner` field.
#[derive(Debug, Clone, Default, PartialEq, Serialize, Deserialize)]
pub struct LearnerState {
    pub rng: u64,
    /// The highest trained iteration + 1 (informational).
    pub trained_through: u64,
    /// Persisted but not yet trained when the checkpoint was written.
    #[serde(default)]
    pub untrained: Vec<u64>,
    pub trained_updates: u64,
    pub last_loss: f32,
    /// (iteration, surprise) of the replay memory.
    #[serde(deserialize_with = "surprises_or_zero")]
    pub surprise: Vec<(u64, f32)>,
}

/// Replay priorities as saved; a `null` (NaN written by an older version) becomes 0.
fn surprises_or_zero<'de, D: serde::Deserializer<'de>>(d: D) -> Result<Vec<(u64, f32)>, D::Error> {
    let raw = Vec::<(u64, Option<f32>)>::deserialize(d)?;
    Ok(raw
        .into_iter()
        .map(|(i, s)| (i, s.unwrap_or(0.0)))
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::test_dir::TestDir;
    use crate::records::to_json_line;

    #[test]
    fn heightmap_names_round_trip_and_checkpoints_are_numbered() {
        let (c, d) = heightmap_paths(Path::new("s/heightmaps"), 42);
        assert_eq!(c, Path::new("s/heightmaps/0000000042.color.png"));
        assert_eq!(d, Path::new("s/heightmaps/0000000042.depth.png"));
        let name = c.file_name().unwrap().to_string_lossy();
        assert_eq!(heightmap_frame_id(&name), Some(42));
        assert_eq!(heightmap_frame_id("0000000042.depth.png"), None);
        assert_eq!(iteration_checkpoint(300), "checkpoints/iter_000300");
    }

    #[test]
    fn replay_entries_keep_an_unseen_q_and_old_null_surprises_read_as_zero() {
        let e = ReplayEntry {
            iteration: 7,
            frame_id_s: 1,
            frame_id_s_next: 2,
            rotation: 3,
            row: 4,
            col: 5,
            reward: 0.5,
            next_max_q: f32::NAN,
            predicted_q: 0.25,
            label: 0.5,
            outcome: 1,
            epsilon: 0.1,
            surprise: 0.25,
            primitive: 0,
        };
        let line = to_json_line(&e).unwrap();
        assert_eq!(
            line,
            "{\"iteration\":7,\"frame_id_s\":1,\"frame_id_s_next\":2,\"rotation\":3,\"row\":4,\
             \"col\":5,\"reward\":0.5,\"next_max_q\":null,\"predicted_q\":0.25,\"label\":0.5,\
             \"outcome\":1,\"epsilon\":0.1,\"surprise\":0.25}\n"
        );
        let dir = TestDir::new("replay");
        let path = dir.0.join("transitions.jsonl");
        assert!(read_replay_log(&path).unwrap().is_empty());
        std::fs::write(&path, line + "{\"iteration\":8,").unwrap();
        let back = read_replay_log(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert!(back[0].next_max_q.is_nan());
        let s: LearnerState = serde_json::from_str(
            r#"{"rng":1,"trained_through":2,"trained_updates":3,"last_loss":0.5,"surprise":[[0,null],[1,0.5]]}"#,
        )
        .unwrap();
        assert_eq!(s.surprise, vec![(0, 0.0), (1, 0.5)]);
        assert!(s.untrained.is_empty());
    }
}
