//! The controller's durable transitions log: each transition is appended as one JSON line and
//! synced to disk before it is published. The record, its file name and its reader are shared
//! with the tools that read the log ([`ipc_types::records::transition`]); what is the
//! controller's own is the durable append, here.

use std::io::Write;
use std::path::Path;

use serde::Serialize;

use ipc_types::records::transition::{TransitionRecord, TRANSITIONS_WHAT};

/// Appends `value` as one JSON line (a single write) and syncs it to disk; `what` names the
/// file in errors.
pub fn append_json_line<T: Serialize>(path: &Path, value: &T, what: &str) -> anyhow::Result<()> {
    let mut f = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(path)
        .map_err(|e| anyhow::anyhow!("{}: cannot open {what}: {e}", path.display()))?;
    let line = ipc_types::records::to_json_line(value)?;
    f.write_all(line.as_bytes())?;
    f.sync_data()?;
    Ok(())
}

/// Appends a record to the transitions log and flushes it to disk.
pub fn append_record(path: &Path, rec: &TransitionRecord) -> anyhow::Result<()> {
    append_json_line(path, rec, TRANSITIONS_WHAT)
}

#[cfg(test)]
mod tests {
    use super::*;
    use ipc_types::records::transition::read_transitions;

    #[test]
    fn appended_records_read_back_whole_after_a_torn_line() {
        let dir = crate::test_dir("ctl-log");
        let path = dir.join("t.jsonl");
        let mut rec: TransitionRecord = serde_json::from_str(
            r#"{"iteration":3,"frame_id_s":1,"frame_id_s_next":2,"rotation_index":1,"row":2,
                "col":3,"reward":0.5,"predicted_q":0.1,"next_max_q":0.2,"epsilon":0.5,
                "outcome":1,"flags":[],"target":null,"motion_time_s":3.0,"stamp_ns":9}"#,
        )
        .unwrap();
        rec.predicted_q = f32::NEG_INFINITY;
        rec.set_flags();
        append_record(&path, &rec).unwrap();
        std::fs::OpenOptions::new()
            .append(true)
            .open(&path)
            .unwrap()
            .write_all(b"{\"iteration\": 4, \"fra")
            .unwrap();
        let back = read_transitions(&path).unwrap();
        assert_eq!(back.len(), 1);
        assert_eq!(back[0].flags, vec!["contact"]);
        assert!(back[0].predicted_q.is_nan(), "−∞ is written as null");
        let _ = std::fs::remove_dir_all(&dir);
    }
}
