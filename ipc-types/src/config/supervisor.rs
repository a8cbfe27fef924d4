//! `[supervisor]`: restarts, readiness and heartbeats of the supervised processes.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "kebab-case")]
pub enum RestartPolicy {
    Never,
    OnFailure,
    Always,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SupervisorConfig {
    pub restart: RestartPolicy,
    /// Restarts allowed per process before the supervisor gives up.
    pub max_restarts: u32,
    pub backoff_initial_ms: u64,
    pub backoff_max_ms: u64,
    /// How long a process may take to report ready (s).
    pub ready_timeout_s: f64,
    pub heartbeat_period_ms: u64,
    /// Silence after which a process counts as hung and is killed (s); also how long a main
    /// loop may go without progress. Above the longest legitimate step: a densenet121 training
    /// iteration (update + replay) takes ≈ 10 s on a 2-core CPU; the heartbeat thread keeps
    /// beating during it.
    pub heartbeat_timeout_s: f64,
    /// Grace period between SIGTERM and SIGKILL on stop (s).
    pub stop_timeout_s: f64,
}

impl Default for SupervisorConfig {
    fn default() -> Self {
        Self {
            restart: RestartPolicy::OnFailure,
            max_restarts: 5,
            backoff_initial_ms: 200,
            backoff_max_ms: 5000,
            ready_timeout_s: 60.0,
            heartbeat_period_ms: 200,
            heartbeat_timeout_s: 30.0,
            stop_timeout_s: 5.0,
        }
    }
}

impl Section for SupervisorConfig {
    fn validate(&self, v: &mut Validator) {
        v.positive("supervisor.ready_timeout_s", self.ready_timeout_s);
        v.positive("supervisor.heartbeat_timeout_s", self.heartbeat_timeout_s);
        v.positive("supervisor.stop_timeout_s", self.stop_timeout_s);
        if self.heartbeat_period_ms == 0
            || self.heartbeat_period_ms as f64 >= self.heartbeat_timeout_s * 1000.0
        {
            v.problem(
                "supervisor.heartbeat_period_ms",
                self.heartbeat_period_ms,
                "> 0 and below supervisor.heartbeat_timeout_s",
            );
        }
        v.require(
            self.backoff_initial_ms <= self.backoff_max_ms,
            "supervisor.backoff_initial_ms",
            self.backoff_initial_ms,
            "at most supervisor.backoff_max_ms",
        );
    }
}
