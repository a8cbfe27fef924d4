//! `[deployment]` and `[clock]`: what a deployment is called and how its time runs.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct DeploymentConfig {
    /// Every service name and shared-memory file of the deployment derives from this.
    pub prefix: String,
}

impl Default for DeploymentConfig {
    fn default() -> Self {
        Self {
            prefix: "qpick".into(),
        }
    }
}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ClockMode {
    /// The simulator advances one servo tick per command, as fast as the processes allow.
    Lockstep,
    /// The simulator paces itself to the wall clock.
    Realtime,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ClockConfig {
    pub mode: ClockMode,
    /// 125 Hz for a UR5 CB3, 500 Hz for a UR5e.
    pub servo_rate_hz: f64,
}

impl Default for ClockConfig {
    fn default() -> Self {
        Self {
            mode: ClockMode::Lockstep,
            servo_rate_hz: 125.0,
        }
    }
}

impl ClockConfig {
    pub fn servo_period_s(&self) -> f64 {
        1.0 / self.servo_rate_hz
    }
}

impl Section for DeploymentConfig {
    fn validate(&self, v: &mut Validator) {
        if let Err(e) = crate::services::validate_prefix(&self.prefix) {
            v.problem("deployment.prefix", format!("{:?}", self.prefix), e);
        }
    }
}

impl Section for ClockConfig {
    fn validate(&self, v: &mut Validator) {
        v.positive("clock.servo_rate_hz", self.servo_rate_hz);
        if self.servo_rate_hz > 2000.0 {
            v.problem("clock.servo_rate_hz", self.servo_rate_hz, "at most 2000 Hz");
        }
    }
}
