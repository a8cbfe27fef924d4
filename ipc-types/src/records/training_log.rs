//! The training log: `training.csv`, one row per iteration, derived from the transitions log
//! by `qpick train` and `qpick ship` and shipped beside a model (`models/NAME.training.csv`) so
//! that every training figure can be recomputed; read by `qpick plot` and `qpick ship`.

use std::path::Path;

use super::transition::TransitionRecord;
use super::RecordError;
use crate::messages::outcome;

/// The log's file name in a session directory.
pub const TRAINING_CSV_FILE: &str = "training.csv";

/// The columns of `training.csv`, exactly.
pub const TRAINING_CSV_HEADER: &str = "iteration,epsilon,explored,attempted,held,placed,reward";

/// One row of `training.csv`: 0/1 flags. Every grasp transition is an attempt, an
/// unexecutable action included (`attempted = 1, held = 0`): it scores as a failure. A push
/// is not a grasp attempt: its row has `attempted = 0` (and its reward, 0.5 when it changed
/// the scene), so grasp success is over grasps alone and the file keeps its columns.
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
            attempted: !r.is_push(),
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

/// The rows of a transitions log, one per iteration, in iteration order (a resent duplicate
/// keeps its first record).
pub fn training_rows(records: &[TransitionRecord]) -> Vec<TrainingRow> {
    let mut rows: Vec<TrainingRow> = records.iter().map(TrainingRow::from_record).collect();
    rows.sort_by_key(|r| r.iteration);
    rows.dedup_by_key(|r| r.iteration);
    rows
}

/// `training.csv` text of a transitions log (the rows of [`training_rows`]).
pub fn training_csv(records: &[TransitionRecord]) -> String {
    let mut out = String::from(TRAINING_CSV_HEADER);
    out.push('\n');
    for r in training_rows(records) {
        out.push_str(&r.to_csv_line());
        out.push('\n');
    }
    out
}

/// Reads `training.csv`; errors name the file, line and column.
pub fn read_training_csv(path: &Path) -> Result<Vec<TrainingRow>, RecordError> {
    let text =
        std::fs::read_to_string(path).map_err(|e| RecordError::read(path, "training log", e))?;
    parse_training_csv(&text, path)
}

/// The rows of `training.csv` text read from `path` (named in errors).
pub fn parse_training_csv(text: &str, path: &Path) -> Result<Vec<TrainingRow>, RecordError> {
    let field = |line: usize, message: String| RecordError::Field {
        path: path.to_path_buf(),
        line,
        message,
    };
    let mut lines = text.lines().enumerate();
    match lines.next() {
        Some((_, h)) if h.trim() == TRAINING_CSV_HEADER => {}
        other => {
            return Err(field(
                1,
                format!(
                    "expected the header `{TRAINING_CSV_HEADER}`, found {:?}",
                    other.map(|(_, h)| h).unwrap_or("")
                ),
            ))
        }
    }
    let names: Vec<&str> = TRAINING_CSV_HEADER.split(',').collect();
    let mut out = Vec::new();
    for (i, line) in lines {
        if line.trim().is_empty() {
            continue;
        }
        let f: Vec<&str> = line.split(',').map(str::trim).collect();
        if f.len() != names.len() {
            return Err(field(
                i + 1,
                format!(
                    "expected {} comma-separated fields ({TRAINING_CSV_HEADER}), found {}",
                    names.len(),
                    f.len()
                ),
            ));
        }
        let bad = |k: usize, what: &str| {
            field(
                i + 1,
                format!("column `{}`: expected {what}, found {:?}", names[k], f[k]),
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
    use crate::records::test_dir::TestDir;
    use crate::records::transition::sample_record;
    use crate::records::workspace_root;

    #[test]
    fn training_csv_has_the_exact_columns_and_counts_an_invalid_action_as_an_attempt() {
        let mut a = sample_record();
        let mut invalid = sample_record();
        invalid.iteration = 4;
        invalid.outcome = outcome::INVALID;
        invalid.reward = 0.0;
        invalid.epsilon = 0.25;
        let mut placed = sample_record();
        placed.iteration = 5;
        placed.outcome = outcome::HELD | outcome::PLACED | outcome::SCENE_CHANGED;
        placed.reward = 1.0;
        a.set_flags();
        let dup = a.clone();
        let mut push = sample_record();
        push.iteration = 6;
        push.primitive = crate::messages::primitive::PUSH;
        push.outcome = outcome::SCENE_CHANGED;
        push.reward = 0.5;
        let text = training_csv(&[a, invalid, dup, placed, push]);
        assert_eq!(
            text,
            "iteration,epsilon,explored,attempted,held,placed,reward\n\
             3,0.5,1,1,0,0,0.5\n4,0.25,0,1,0,0,0\n5,0.5,0,1,1,1,1\n6,0.5,0,0,0,0,0.5\n",
            "a push is not a grasp attempt"
        );
        let dir = TestDir::new("training-csv");
        let path = dir.0.join(TRAINING_CSV_FILE);
        std::fs::write(&path, &text).unwrap();
        let rows = read_training_csv(&path).unwrap();
        assert_eq!(rows.len(), 4);
        assert!(rows[1].attempted && !rows[1].held);
        std::fs::write(&path, format!("{TRAINING_CSV_HEADER}\n1,0.1,2,1,0,0,0\n")).unwrap();
        let e = read_training_csv(&path).unwrap_err().to_string();
        assert!(
            e.contains("training.csv:2") && e.contains("`explored`"),
            "{e}"
        );
        std::fs::write(&path, "a,b\n").unwrap();
        let e = read_training_csv(&path).unwrap_err().to_string();
        assert!(e.contains("training.csv:1") && e.contains("header"), "{e}");
    }

    /// Every training log shipped under `models/` parses, and writing its rows again gives
    /// the same bytes.
    #[test]
    fn the_shipped_training_logs_parse_and_round_trip_byte_for_byte() {
        let mut seen = 0;
        for dir in ["models", "models/experiments"] {
            let Ok(entries) = std::fs::read_dir(workspace_root().join(dir)) else {
                continue;
            };
            for e in entries.flatten() {
                let path = e.path();
                if !path.to_string_lossy().ends_with(".training.csv") {
                    continue;
                }
                let text = std::fs::read_to_string(&path).unwrap();
                let rows = parse_training_csv(&text, &path).unwrap();
                assert!(!rows.is_empty(), "{}", path.display());
                let mut again = String::from(TRAINING_CSV_HEADER) + "\n";
                for r in &rows {
                    again.push_str(&r.to_csv_line());
                    again.push('\n');
                }
                assert!(again == text, "{}: not byte-identical", path.display());
                seen += 1;
            }
        }
        assert!(
            seen >= 2,
            "the shipped training logs are where this test looks"
        );
    }
}
