//! The controller's transitions log: `transitions.jsonl`, one [`TransitionRecord`] per line,
//! appended and synced by the controller before the transition is published; read back by a
//! restarted controller (to continue its iteration count) and by `qpick train`, `ship`,
//! `plot` and `bench`.

use std::path::Path;

use serde::{Deserialize, Serialize};

use super::{f32_or_nan, read_json_lines_or_empty, BadLine, RecordError};
use crate::messages::{outcome, Action, Transition};

/// The log's file name in a session or evaluation directory.
pub const TRANSITIONS_FILE: &str = "transitions.jsonl";

/// What the file is called in errors.
pub const TRANSITIONS_WHAT: &str = "transitions log";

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
    /// Sim-only, evaluation scoring only: objects that left the workspace and the bin during
    /// this action (the simulator's ground truth). Absent in training and on a real robot;
    /// never part of the published transition, so no learner or policy can read it.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub knocked_out_sim_truth: Option<u32>,
    /// The action's primitive ([`crate::messages::primitive`]); absent means a grasp, so a
    /// grasp-only log reads and writes as it always has.
    #[serde(default, skip_serializing_if = "super::is_grasp")]
    pub primitive: u32,
    /// Robot time per phase of the action, in order (s): a grasp's approach, descent,
    /// guarded, close, lift and carry, a place's release. Only primitives that ran to their
    /// end; absent in logs written before 2026-12-21.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    pub phases_s: Vec<(String, f64)>,
}

/// Names of the outcome bits, in bit order.
pub const OUTCOME_NAMES: [(u32, &str); 12] = [
    (outcome::CONTACT, "contact"),
    (outcome::HELD, "held"),
    (outcome::PLACED, "placed"),
    (outcome::SLIPPED, "slipped"),
    (outcome::INVALID, "invalid"),
    (outcome::EXPLORED, "explored"),
    (outcome::SCENE_CHANGED, "scene_changed"),
    (outcome::PROTECTIVE_STOP, "protective_stop"),
    (outcome::RESET_AFTER, "reset_after"),
    (outcome::AREA_LOST, "area_lost"),
    (outcome::FINGERS_RAISED, "fingers_raised"),
    (outcome::FORCE_STOPPED, "force_stopped"),
];

impl TransitionRecord {
    /// The action this record executed.
    pub fn action(&self) -> Action {
        Action {
            rotation_index: self.rotation_index,
            row: self.row,
            col: self.col,
            primitive: self.primitive,
        }
    }

    pub fn is_push(&self) -> bool {
        crate::messages::primitive::is_push(self.primitive)
    }

    /// The message the controller publishes for this record.
    pub fn to_message(&self) -> Transition {
        Transition {
            iteration: self.iteration,
            frame_id_s: self.frame_id_s,
            frame_id_s_next: self.frame_id_s_next,
            action: Action {
                rotation_index: self.rotation_index,
                row: self.row,
                col: self.col,
                primitive: self.primitive,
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

    /// Sets `flags` to the names of the set outcome bits.
    pub fn set_flags(&mut self) {
        self.flags = OUTCOME_NAMES
            .iter()
            .filter(|(bit, _)| self.outcome & bit != 0)
            .map(|(_, n)| n.to_string())
            .collect();
    }
}

/// Every record of a log; no file yet is no record. An unreadable line (a write torn by a
/// kill, which the restarted controller appends after) is skipped with a warning naming the
/// file and line.
pub fn read_transitions(path: &Path) -> Result<Vec<TransitionRecord>, RecordError> {
    read_json_lines_or_empty(path, TRANSITIONS_WHAT, BadLine::Skip)
}

#[cfg(test)]
pub(crate) fn sample_record() -> TransitionRecord {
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
        knocked_out_sim_truth: None,
        phases_s: Vec::new(),
        primitive: 0,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::records::test_dir::TestDir;
    use crate::records::to_json_line;

    #[test]
    fn a_line_is_byte_identical_to_the_format_the_controller_has_always_written() {
        let mut rec = sample_record();
        rec.set_flags();
        assert_eq!(rec.flags, vec!["contact", "explored"]);
        assert_eq!(
            to_json_line(&rec).unwrap(),
            "{\"iteration\":3,\"frame_id_s\":1,\"frame_id_s_next\":2,\"rotation_index\":1,\
             \"row\":2,\"col\":3,\"reward\":0.5,\"predicted_q\":0.1,\"next_max_q\":0.2,\
             \"epsilon\":0.5,\"outcome\":33,\"flags\":[\"contact\",\"explored\"],\
             \"target\":[0.5,0.0,0.02,0.0],\"motion_time_s\":3.0,\"stamp_ns\":9}\n"
        );
        assert_eq!(rec.to_message().action.col, 3);
    }

    #[test]
    fn a_torn_line_is_skipped_and_an_unseen_q_reads_back_as_nan() {
        let dir = TestDir::new("transitions");
        let path = dir.0.join(TRANSITIONS_FILE);
        assert!(read_transitions(&path).unwrap().is_empty(), "no log yet");
        let rec = sample_record();
        let mut unseen = rec.clone();
        unseen.iteration = 4;
        unseen.predicted_q = f32::NEG_INFINITY;
        unseen.next_max_q = f32::NAN;
        let text = to_json_line(&rec).unwrap()
            + "{\"iteration\": 5, \"fra"
            + &to_json_line(&unseen).unwrap();
        std::fs::write(&path, text).unwrap();
        let back = read_transitions(&path).unwrap();
        assert_eq!(back.len(), 1, "the torn line takes the next one with it");
        assert_eq!(back[0], rec);
        std::fs::write(&path, to_json_line(&unseen).unwrap()).unwrap();
        let back = read_transitions(&path).unwrap();
        assert_eq!(
            back.len(),
            1,
            "a record with an unseen Q must not be dropped"
        );
        assert!(back[0].predicted_q.is_nan() && back[0].next_max_q.is_nan());
    }
}
