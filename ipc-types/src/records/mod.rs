//! The files that cross tools: a process writes them, another process or `qpick` reads them
//! back. Each family's record types, file names and parsers live here, once, so that the
//! writer and every reader agree on the format by construction.
//!
//! * [`transition`]: the controller's durable transitions log (`transitions.jsonl`);
//! * [`training_log`]: the training log derived from it (`training.csv`), shipped beside a model;
//! * [`eval_result`]: the evaluation results file (`results.jsonl`, one line per run);
//! * [`session`]: the learner's session directory (replay log, learner state, heightmap names);
//! * [`checkpoint`]: a checkpoint's paths and its JSON sidecar;
//! * `png` (feature `png`): colour + 16-bit depth PNG pairs (session heightmaps, camera
//!   recordings).
//!
//! What stays with a process is its own logic: the durable append and sync of a log, training,
//! reading weights. Errors name the file and, for line formats, the line.

pub mod checkpoint;
pub mod eval_result;
#[cfg(feature = "png")]
pub mod png;
pub mod session;
pub mod training_log;
pub mod transition;

use std::path::{Path, PathBuf};

use serde::de::DeserializeOwned;
use serde::{Deserialize, Serialize};

/// Why a record file could not be read (or written); every case names the file.
#[derive(Debug, thiserror::Error)]
pub enum RecordError {
    /// The file could not be opened, read or written.
    #[error("{}: cannot {action} {what}: {source}", path.display())]
    Io {
        path: PathBuf,
        /// What the file is ("transitions log", "results file", ...).
        what: &'static str,
        /// "read" or "write".
        action: &'static str,
        source: std::io::Error,
    },
    /// A line of a JSON-lines file is not a record of its kind.
    #[error("{}:{line}: not a {what} line: {source}", path.display())]
    Line {
        path: PathBuf,
        /// 1-based.
        line: usize,
        what: &'static str,
        source: serde_json::Error,
    },
    /// A whole-file JSON document (a sidecar) does not parse.
    #[error("{}: not a {what}: {source}", path.display())]
    Json {
        path: PathBuf,
        what: &'static str,
        source: serde_json::Error,
    },
    /// A line of a text table is malformed; the message says which column and what was found.
    #[error("{}:{line}: {message}", path.display())]
    Field {
        path: PathBuf,
        line: usize,
        message: String,
    },
    /// An image file is unreadable or does not match its pair.
    #[error("{}: {message}", path.display())]
    Image { path: PathBuf, message: String },
}

impl RecordError {
    /// Whether the file is simply not there (a log not started yet).
    pub fn is_not_found(&self) -> bool {
        matches!(self, RecordError::Io { source, .. } if source.kind() == std::io::ErrorKind::NotFound)
    }

    pub(crate) fn read(path: &Path, what: &'static str, source: std::io::Error) -> Self {
        RecordError::Io {
            path: path.to_path_buf(),
            what,
            action: "read",
            source,
        }
    }
}

/// What a JSON-lines reader does with a line that is not a record.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BadLine {
    /// Skip it with a warning naming the file and line: the log of a process that may be
    /// killed mid-write (a torn line, which its restarted writer appends after).
    Skip,
    /// Fail, naming the file and line: a file that its writer finished.
    Fail,
}

/// Every record of a JSON-lines file (blank lines ignored); `what` names the file in errors.
pub fn read_json_lines<T: DeserializeOwned>(
    path: &Path,
    what: &'static str,
    bad: BadLine,
) -> Result<Vec<T>, RecordError> {
    let text = std::fs::read_to_string(path).map_err(|e| RecordError::read(path, what, e))?;
    parse_json_lines(&text, path, what, bad)
}

/// [`read_json_lines`] of a file that may not exist yet: no file, no records.
pub fn read_json_lines_or_empty<T: DeserializeOwned>(
    path: &Path,
    what: &'static str,
    bad: BadLine,
) -> Result<Vec<T>, RecordError> {
    match read_json_lines(path, what, bad) {
        Err(e) if e.is_not_found() => Ok(Vec::new()),
        other => other,
    }
}

/// The records of JSON-lines text read from `path` (named in errors and warnings).
pub fn parse_json_lines<T: DeserializeOwned>(
    text: &str,
    path: &Path,
    what: &'static str,
    bad: BadLine,
) -> Result<Vec<T>, RecordError> {
    let mut out = Vec::new();
    for (i, line) in text.lines().enumerate() {
        if line.trim().is_empty() {
            continue;
        }
        match serde_json::from_str(line) {
            Ok(r) => out.push(r),
            Err(source) if bad == BadLine::Fail => {
                return Err(RecordError::Line {
                    path: path.to_path_buf(),
                    line: i + 1,
                    what,
                    source,
                })
            }
            Err(e) => tracing::warn!("{}:{}: skipped unreadable line: {e}", path.display(), i + 1),
        }
    }
    Ok(out)
}

/// One record as a JSON line, newline included: what an appender writes in one write.
pub fn to_json_line<T: Serialize>(value: &T) -> Result<String, serde_json::Error> {
    let mut line = serde_json::to_string(value)?;
    line.push('\n');
    Ok(line)
}

/// JSON has no NaN or ∞: serde_json writes them as `null`, which reads back as NaN (not as a
/// lost line: a log must survive a restart whole).
pub(crate) fn f32_or_nan<'de, D: serde::Deserializer<'de>>(d: D) -> Result<f32, D::Error> {
    Ok(Option::<f32>::deserialize(d)?.unwrap_or(f32::NAN))
}

/// The workspace root, for tests that read the files shipped in the repository.
#[cfg(test)]
pub(crate) fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .parent()
        .map(Path::to_path_buf)
        .unwrap_or_default()
}

/// Asserts that `written` (a record as this code writes it) is the same JSON document as
/// `shipped` (as found in a shipped file): the same top-level fields in the same order and
/// the same values. Numbers are compared after parsing both texts: serde_json's default
/// float parser may be 1 ulp off, so a reparsed `182.04000000000002` prints as `182.04`.
#[cfg(test)]
pub(crate) fn assert_same_document(written: &str, shipped: &str, file: &Path) {
    use serde::de::{Deserializer, IgnoredAny, MapAccess, Visitor};

    struct Keys(Vec<String>);
    impl<'de> Deserialize<'de> for Keys {
        fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Keys, D::Error> {
            struct V;
            impl<'de> Visitor<'de> for V {
                type Value = Keys;
                fn expecting(&self, f: &mut std::fmt::Formatter) -> std::fmt::Result {
                    f.write_str("a JSON object")
                }
                fn visit_map<A: MapAccess<'de>>(self, mut m: A) -> Result<Keys, A::Error> {
                    let mut keys = Vec::new();
                    while let Some((k, IgnoredAny)) = m.next_entry::<String, IgnoredAny>()? {
                        keys.push(k);
                    }
                    Ok(Keys(keys))
                }
            }
            d.deserialize_map(V)
        }
    }
    let keys = |t: &str| serde_json::from_str::<Keys>(t).unwrap().0;
    assert_eq!(keys(written), keys(shipped), "{}: fields", file.display());
    let value = |t: &str| serde_json::from_str::<serde_json::Value>(t).unwrap();
    assert_eq!(value(written), value(shipped), "{}: values", file.display());
}

#[cfg(test)]
pub(crate) mod test_dir {
    use std::path::PathBuf;

    /// A fresh scratch directory for one test, removed when dropped.
    pub struct TestDir(pub PathBuf);

    impl TestDir {
        pub fn new(tag: &str) -> TestDir {
            let dir = std::env::temp_dir().join(format!("records-{tag}-{}", std::process::id()));
            let _ = std::fs::remove_dir_all(&dir);
            std::fs::create_dir_all(&dir).unwrap();
            TestDir(dir)
        }
    }

    impl Drop for TestDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_bad_line_fails_naming_file_and_line_or_is_skipped() {
        let path = Path::new("x/results.jsonl");
        let text = "1\n\n2\n{\n3\n";
        let e = parse_json_lines::<u32>(text, path, "results file", BadLine::Fail)
            .unwrap_err()
            .to_string();
        assert!(
            e.starts_with("x/results.jsonl:4: not a results file line"),
            "{e}"
        );
        let ok: Vec<u32> = parse_json_lines(text, path, "results file", BadLine::Skip).unwrap();
        assert_eq!(ok, vec![1, 2, 3]);
    }

    #[test]
    fn a_missing_file_is_empty_only_where_asked() {
        let path = Path::new("/nonexistent/qpick/t.jsonl");
        let e = read_json_lines::<u32>(path, "transitions log", BadLine::Skip).unwrap_err();
        assert!(e.is_not_found());
        assert!(e.to_string().contains("cannot read transitions log"), "{e}");
        let none: Vec<u32> =
            read_json_lines_or_empty(path, "transitions log", BadLine::Skip).unwrap();
        assert!(none.is_empty());
    }
}

/// `skip_serializing_if` for a primitive field: a grasp (0) is not written, so grasp-only
/// logs stay byte-identical to what was always written.
pub(crate) fn is_grasp(p: &u32) -> bool {
    *p == crate::messages::primitive::GRASP
}
