//! The controller's durable transitions log (`transitions.jsonl`, one JSON line per
//! transition, appended and synced before the transition is published) and the training log
//! derived from it (`training.csv`, one row per iteration), which ships beside a model so that
//! every training figure can be recomputed.

use std::io::Write;
use std::path::Path;

use serde::{Deserialize, Serialize};

use ipc_types::messages::{outcome, Action, Transition};

/// One line of the transitions log (JSON lines, append-only, flushed per transition).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct TransitionRecord {
    pub iteration: u64,
    pub frame_id_s: u64,
    pub frame_id_s_next: u64,
    pub rotation_index: u32,
    pub row: u32,
    pub col: u32,
    pub reward: f32,
    /// Q at the action; NaN (JSON `null`) where the network cannot see that pixel.
    #[serde(deserialize_with = "f32_or_nan")]
    pub predicted_q: f32,
    #[serde(deserialize_with = "f32_or_nan")]
    pub next_max_q: f32,
    pub epsilon: f32,
    pub outcome: u32,
    /// Outcome flags by name, for people and scripts.
    pub flags: Vec<String>,
    /// Grasp target (x, y, surface z, yaw), m and rad; absent for an invalid action.
    pub target: Option<[f64; 4]>,
    /// Simulated/robot time of the grasp and place (s).
    pub motion_time_s: f64,
    pub stamp_ns: u64,
}

/// JSON has no NaN or ∞: serde_json writes them as `null`, which reads back as NaN.
fn f32_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

/// Names of the outcome bits, in bit order.
pub const OUTCOME_NAMES: [(u32, &str); 9] = [
    (outcome::CONTACT, "contact"),
    (outcome::HELD, "held"),
    (outcome::PLACED, "placed"),
    (outcome::SLIPPED, "slipped"),
    (outcome::INVALID, "invalid"),
    (outcome::EXPLORED, "explored"),
    (outcome::SCENE_CHANGED, "scene_changed"),
    (outcome::PROTECTIVE_STOP, "protective_stop"),
    (outcome::RESET_AFTER, "reset_after"),
];

impl TransitionRecord {
    pub fn to_message(&self) -> Transition {
        Transition {
            iteration: self.iteration,
            frame_id_s: self.frame_id_s,
            frame_id_s_next: self.frame_id_s_next,
            action: Action {
                rotation_index: self.rotation_index,
                row: self.row,
                col: self.col,
                _pad: 0,
            },
            reward: self.reward,
            predicted_q: self.predicted_q,
            next_max_q: self.next_max_q,
            epsilon: self.epsilon,
            outcome: self.outcome,
            _pad: 0,
            stamp_ns: self.stamp_ns,
        }
    }

    pub fn set_flags(&mut self) {
        self.flags = OUTCOME_NAMES
            .iter()
            .filter(|(bit, _)| self.outcome & bit != 0)
            .map(|(_, n)| n.to_string())
            .collect();
    }
}

/// Appends `value` as one JSON line and syncs it to disk; `what` names the file in errors.
pub fn append_json_line<T: Serialize>(path: &Path, value: &T, what: &str) -> anyhow::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| anyhow::anyhow!("{}: cannot open {what}: {e}", path.display()))?;
    let mut line = serde_json::to_string(value)?;
    line.push('\n');
    f.write_all(line.as_bytes())?;
    f.sync_data()?;
    Ok(())
}

/// Appends a record as one JSON line and flushes it to disk.
pub fn append_record(path: &Path, rec: &TransitionRecord) -> anyhow::Result<()> {
    append_json_line(path, rec, "transitions log")
}

/// Every record of a log; a torn last line (killed mid-write) is skipped.
pub fn read_records(path: &Path) -> anyhow::Result<Vec<TransitionRecord>> {
    let text = match std::fs::read_to_string(path) {
        Ok(t) => t,
        Err(e) if e.kind() == std::io::ErrorKind::NotFound => return Ok(Vec::new()),
        Err(e) => anyhow::bail!("{}: {e}", path.display()),
    };
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str(line) {
            Ok(r) => out.push(r),
            Err(e) => tracing::warn!("{}:{}: skipped unreadable line: {e}", path.display(), i + 1),
        }
    }
    Ok(out)
}

/// The columns of `training.csv`, exactly.
pub const TRAINING_CSV_HEADER: &str = "iteration,epsilon,explored,attempted,held,placed,reward";

/// One row of `training.csv`: 0/1 flags. Every transition is an attempt, an unexecutable
/// action included (`attempted = 1, held = 0`): it scores as a failure.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TrainingRow {
    pub iteration: u64,
    pub epsilon: f32,
    pub explored: bool,
    pub attempted: bool,
    pub held: bool,
    pub placed: bool,
    pub reward: f32,
}

impl TrainingRow {
    pub fn from_record(r: &TransitionRecord) -> Self {
        Self {
            iteration: r.iteration,
            epsilon: r.epsilon,
            explored: r.outcome & outcome::EXPLORED != 0,
            attempted: true,
            held: r.outcome & outcome::HELD != 0,
            placed: r.outcome & outcome::PLACED != 0,
            reward: r.reward,
        }
    }

    pub fn to_csv_line(&self) -> String {
        let b = |f: bool| u8::from(f);
        format!(
            "{},{},{},{},{},{},{}",
            self.iteration,
            self.epsilon,
            b(self.explored),
            b(self.attempted),
            b(self.held),
            b(self.placed),
            self.reward
        )
    }
}

/// `training.csv` text of a transitions log: one row per iteration, in iteration order (a
/// resent duplicate keeps its first line).
pub fn training_csv(records: &[TransitionRecord]) -> String {
    let mut rows: Vec<TrainingRow> = records.iter().map(TrainingRow::from_record).collect();
    rows.sort_by_key(|r| r.iteration);
    rows.dedup_by_key(|r| r.iteration);
    let mut out = String::from(TRAINING_CSV_HEADER);
    out.push('\n');
    for r in rows {
        out.push_str(&r.to_csv_line());
        out.push('\n');
    }
    out
}

/// Reads `training.csv`; errors name the file, line and column.
pub fn read_training_csv(path: &Path) -> anyhow::Result<Vec<TrainingRow>> {
    let text = std::fs::read_to_string(path)
        .map_err(|e| anyhow::anyhow!("{}: cannot read training log: {e}", path.display()))?;
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == TRAINING_CSV_HEADER => {}
        other => anyhow::bail!(
            "{}:1: expected the header `{TRAINING_CSV_HEADER}`, found {:?}",
            path.display(),
            other.map(|(_, h)| h).unwrap_or("")
        ),
    }
    let names: Vec<&str> = TRAINING_CSV_HEADER.split(',').collect();
    let mut out = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        anyhow::ensure!(
            f.len() == names.len(),
            "{}:{}: expected {} comma-separated fields ({TRAINING_CSV_HEADER}), found {}",
            path.display(),
            i + 1,
            names.len(),
            f.len()
        );
        let bad = |k: usize, what: &str| {
            anyhow::anyhow!(
                "{}:{}: column `{}`: expected {what}, found {:?}",
                path.display(),
                i + 1,
                names[k],
                f[k]
            )
        };
        let flag = |k: usize| match f[k] {
            "0" => Ok(false),
            "1" => Ok(true),
            _ => Err(bad(k, "0 or 1")),
        };
        out.push(TrainingRow {
            iteration: f[0].parse().map_err(|_| bad(0, "an iteration number"))?,
            epsilon: f[1].parse().map_err(|_| bad(1, "a number"))?,
            explored: flag(2)?,
            attempted: flag(3)?,
            held: flag(4)?,
            placed: flag(5)?,
            reward: f[6].parse().map_err(|_| bad(6, "a number"))?,
        });
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn record() -> TransitionRecord {
        TransitionRecord {
            iteration: 3,
            frame_id_s: 1,
            frame_id_s_next: 2,
            rotation_index: 1,
            row: 2,
            col: 3,
            reward: 0.5,
            predicted_q: 0.1,
            next_max_q: 0.2,
            epsilon: 0.5,
            outcome: outcome::CONTACT | outcome::EXPLORED,
            flags: vec![],
            target: Some([0.5, 0.0, 0.02, 0.0]),
            motion_time_s: 3.0,
            stamp_ns: 9,
        }
    }

    #[test]
    fn training_csv_has_the_exact_columns_and_counts_an_invalid_action_as_an_attempt() {
        let mut a = record();
        let mut invalid = record();
        invalid.iteration = 4;
        invalid.outcome = outcome::INVALID;
        invalid.reward = 0.0;
        invalid.epsilon = 0.25;
        let mut placed = record();
        placed.iteration = 5;
        placed.outcome = outcome::HELD | outcome::PLACED | outcome::SCENE_CHANGED;
        placed.reward = 1.0;
        a.set_flags();
        let dup = a.clone();
        let text = training_csv(&[a, invalid, dup, placed]);
        assert_eq!(
            text,
            "iteration,epsilon,explored,attempted,held,placed,reward\n\
             3,0.5,1,1,0,0,0.5\n4,0.25,0,1,0,0,0\n5,0.5,0,1,1,1,1\n"
        );
        let dir = std::env::temp_dir().join(format!("ctl-csv-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("training.csv");
        std::fs::write(&path, &text).unwrap();
        let rows = read_training_csv(&path).unwrap();
        assert_eq!(rows.len(), 3);
        assert!(rows[1].attempted && !rows[1].held);
        std::fs::write(
            &path,
            "iteration,epsilon,explored,attempted,held,placed,reward\n1,0.1,2,1,0,0,0\n",
        )
        .unwrap();
        let e = read_training_csv(&path).unwrap_err().to_string();
        assert!(
            e.contains("training.csv:2") && e.contains("`explored`"),
            "{e}"
        );
        std::fs::write(&path, "a,b\n").unwrap();
        assert!(read_training_csv(&path)
            .unwrap_err()
            .to_string()
            .contains("header"));
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn records_round_trip_and_a_torn_line_is_skipped() {
        let dir = std::env::temp_dir().join(format!("ctl-log-{}", std::process::id()));
        let _ = std::fs::create_dir_all(&dir);
        let path = dir.join("t.jsonl");
        let _ = std::fs::remove_file(&path);
        let mut rec = record();
        rec.set_flags();
        assert_eq!(rec.flags, vec!["contact", "explored"]);
        append_record(&path, &rec).unwrap();
        std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(b"{\"iteration\": 4, \"fra")
            .unwrap();
        let back = read_records(&path).unwrap();
        assert_eq!(back, vec![rec.clone()]);
        assert_eq!(back[0].to_message().action.col, 3);
        // A Q the network could not see (NaN / −∞) is written as null and read back as NaN.
        let _ = std::fs::remove_file(&path);
        let mut unseen = rec.clone();
        unseen.predicted_q = f32::NEG_INFINITY;
        unseen.next_max_q = f32::NAN;
        append_record(&path, &unseen).unwrap();
        let back = read_records(&path).unwrap();
        assert_eq!(
            back.len(),
            1,
            "a record with an unseen Q must not be dropped"
        );
        assert!(back[0].predicted_q.is_nan() && back[0].next_max_q.is_nan());
        let _ = std::fs::remove_dir_all(&dir);
    }
}
