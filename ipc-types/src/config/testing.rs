//! `[testing]`: fault and delay injection for the system tests.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

/// Knobs that exist only for tests (fault and delay injection). Zero in production.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct TestingConfig {
    /// Stage to delay: "" | "sim-server" | "perception" | "inference" | "controller".
    pub delay_stage: String,
    /// Extra processing delay of that stage per message (ms).
    pub delay_ms: u64,
    /// Process whose main loop hangs (heartbeat silent, process alive): "" or a process name.
    pub hang_stage: String,
    /// Seconds after start-up at which it hangs.
    pub hang_after_s: f64,
}

/// The stages a test knob may name ("" for none).
const STAGES: [&str; 5] = ["", "sim-server", "perception", "inference", "controller"];

impl Section for TestingConfig {
    fn validate(&self, v: &mut Validator) {
        for (key, stage) in [
            ("testing.hang_stage", &self.hang_stage),
            ("testing.delay_stage", &self.delay_stage),
        ] {
            v.require(
                STAGES.contains(&stage.as_str()),
                key,
                format!("{stage:?}"),
                "one of \"\", sim-server, perception, inference, controller",
            );
        }
    }
}
