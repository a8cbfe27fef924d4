//! The one TOML config of a deployment (`configs/sim.toml`). Every process reads the same file;
//! unknown keys are rejected at load time, and every out-of-range value is reported at once,
//! each with its key and line.
//!
//! Each section lives in its own module with its defaults and its checks beside its fields;
//! a check that compares two sections belongs to [`Config::validate`].

use std::fmt::Write as _;
use std::path::Path;

use serde::{Deserialize, Serialize};

mod camera;
mod controller;
mod deployment;
mod learning;
mod model;
mod realtime;
mod robot;
mod sim;
mod supervisor;
mod testing;
mod workspace;

pub use camera::CameraConfig;
pub use controller::{ControllerConfig, ControllerMode, ControllerPolicy, CycleKind};
pub use deployment::{ClockConfig, ClockMode, DeploymentConfig};
pub use learning::LearningConfig;
pub use model::{Backbone, ModelConfig};
pub use realtime::{RealtimeConfig, ThreadSchedule, MAX_CPUS};
pub use robot::{RobotConfig, RobotModel};
pub use sim::SimConfig;
pub use supervisor::{RestartPolicy, SupervisorConfig};
pub use testing::TestingConfig;
pub use workspace::{PerceptionConfig, WorkspaceConfig};

/// The whole file, one field per `[section]`.
#[derive(Debug, Clone, Default, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub deployment: DeploymentConfig,
    pub clock: ClockConfig,
    pub robot: RobotConfig,
    pub camera: CameraConfig,
    pub workspace: WorkspaceConfig,
    pub sim: SimConfig,
    pub perception: PerceptionConfig,
    pub model: ModelConfig,
    pub learning: LearningConfig,
    pub controller: ControllerConfig,
    pub realtime: RealtimeConfig,
    pub supervisor: SupervisorConfig,
    pub testing: TestingConfig,
}

/// Why a config was refused: always names the file, and the key and line where known.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    /// Not TOML, or not this schema (unknown key, wrong type): the first such fault.
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    /// Well-formed but out of range: every problem of the file, in section order.
    #[error("{}", list_problems(.path, .problems))]
    Invalid {
        path: String,
        problems: Vec<Problem>,
    },
}

impl ConfigError {
    /// The offending key (dotted path) of the first problem, where one is known.
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Invalid { problems, .. } => problems.first().map(|p| p.key.as_str()),
            _ => None,
        }
    }

    /// Every out-of-range value found (empty for a read or parse error).
    pub fn problems(&self) -> &[Problem] {
        match self {
            ConfigError::Invalid { problems, .. } => problems,
            _ => &[],
        }
    }
}

/// One out-of-range value: `key` (dotted path) at `line` holds `found`, not `expected`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Problem {
    pub key: String,
    /// 1-based line of the key (or of its section header) in the file; 0 when the value came
    /// from the defaults.
    pub line: usize,
    pub found: String,
    pub expected: String,
}

/// One line per problem: `path:line: `key` = found: expected …`.
fn list_problems(path: &str, problems: &[Problem]) -> String {
    let mut out = String::new();
    for (i, p) in problems.iter().enumerate() {
        let sep = if i == 0 { "" } else { "\n" };
        let _ = write!(
            out,
            "{sep}{path}:{}: `{}` = {}: expected {}",
            p.line, p.key, p.found, p.expected
        );
    }
    out
}

/// One `[section]` of the file: checks its own fields.
trait Section {
    fn validate(&self, v: &mut Validator);
}

/// Collects the problems of a config as the sections' `validate` find them, each with the
/// line of its key in the config text.
pub(crate) struct Validator<'a> {
    text: &'a str,
    problems: Vec<Problem>,
}

impl Validator<'_> {
    /// Records that `key` holds `found` where `expected` was wanted.
    pub(crate) fn problem(&mut self, key: &str, found: impl ToString, expected: impl ToString) {
        self.problems.push(Problem {
            key: key.to_string(),
            line: key_line(self.text, key),
            found: found.to_string(),
            expected: expected.to_string(),
        });
    }

    /// Records a problem unless `ok`. Written as what must hold, so that NaN (for which every
    /// comparison is false) fails it.
    pub(crate) fn require(&mut self, ok: bool, key: &str, found: impl ToString, expected: &str) {
        if !ok {
            self.problem(key, found, expected);
        }
    }

    pub(crate) fn positive(&mut self, key: &str, v: f64) {
        self.require(v.is_finite() && v > 0.0, key, v, "a finite number > 0");
    }

    /// A count that must not be zero.
    pub(crate) fn at_least_one(&mut self, key: &str, n: u32) {
        self.require(n >= 1, key, n, "≥ 1");
    }

    pub(crate) fn fraction(&mut self, key: &str, v: f64) {
        self.require((0.0..=1.0).contains(&v), key, v, "a number in [0, 1]");
    }
}

impl Config {
    /// Reads, parses and validates a config file.
    pub fn load(path: &Path) -> Result<Config, ConfigError> {
        let text = std::fs::read_to_string(path).map_err(|source| ConfigError::Read {
            path: path.display().to_string(),
            source,
        })?;
        Self::parse(&text, &path.display().to_string())
    }

    /// Parses and validates config text; `origin` names it in errors.
    pub fn parse(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let config: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            path: origin.to_string(),
            message: e.to_string().trim_end().replace('\n', "\n  "),
        })?;
        let mut v = Validator {
            text,
            problems: Vec::new(),
        };
        config.validate(&mut v);
        if !v.problems.is_empty() {
            return Err(ConfigError::Invalid {
                path: origin.to_string(),
                problems: v.problems,
            });
        }
        Ok(config)
    }

    /// Pushes every problem of every section, in file order (no check compares two sections
    /// yet).
    fn validate(&self, v: &mut Validator) {
        #[rustfmt::skip]
        let sections: [&dyn Section; 12] = [
            &self.deployment, &self.clock, &self.robot, &self.camera, &self.workspace,
            &self.sim, &self.model, &self.learning, &self.controller, &self.realtime,
            &self.supervisor, &self.testing,
        ];
        for section in sections {
            section.validate(v);
        }
    }

    /// The test-only hang of `stage`, if configured.
    pub fn injected_hang(&self, stage: &str) -> Option<std::time::Duration> {
        (self.testing.hang_stage == stage)
            .then(|| std::time::Duration::from_secs_f64(self.testing.hang_after_s.max(0.0)))
    }

    /// How long a main loop may go without progress before its heartbeat stops.
    pub fn main_loop_stall_limit(&self) -> std::time::Duration {
        std::time::Duration::from_secs_f64(self.supervisor.heartbeat_timeout_s)
    }

    /// Extra delay (ms) the test knob injects into `stage`'s processing.
    pub fn injected_delay(&self, stage: &str) -> std::time::Duration {
        if self.testing.delay_stage == stage {
            std::time::Duration::from_millis(self.testing.delay_ms)
        } else {
            std::time::Duration::ZERO
        }
    }
}

/// 1-based line of `section.key` (or its section header) in TOML text; 0 when absent
/// (the value came from the defaults).
fn key_line(text: &str, dotted: &str) -> usize {
    let (section, key) = match dotted.split_once('.') {
        Some((s, k)) => (s, k.split('.').next().unwrap_or(k)),
        None => ("", dotted),
    };
    let mut current = String::new();
    let mut section_line = 0;
    for (i, raw) in text.lines().enumerate() {
        let line = raw.trim();
        if let Some(name) = line.strip_prefix('[').and_then(|l| l.strip_suffix(']')) {
            current = name.trim().to_string();
            if current == section {
                section_line = i + 1;
            }
            continue;
        }
        let in_section = current == section || current.starts_with(&format!("{section}.{key}"));
        if let Some((k, _)) = line.split_once('=') {
            if in_section && k.trim() == key {
                return i + 1;
            }
        }
    }
    section_line
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The error `text` (read from `origin`) is refused with.
    fn refusal(text: &str, origin: &str) -> ConfigError {
        Config::parse(text, origin).expect_err("config accepted")
    }

    #[test]
    fn defaults_are_valid() {
        assert!(Config::parse("", "empty.toml").is_ok());
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let err = refusal("[clock]\nservo_rate_hz = 125\nservo_rat = 3\n", "c.toml").to_string();
        for part in ["c.toml", "servo_rat", "line 3", "unknown field"] {
            assert!(err.contains(part), "{part:?} not in {err}");
        }
        let err = refusal("[robott]\nmodel = \"ur5\"\n", "s.toml").to_string();
        assert!(err.starts_with("s.toml") && err.contains("robott"), "{err}");
    }

    #[test]
    fn syntax_error_names_file_and_line() {
        let err = refusal(
            "[clock]\nservo_rate_hz = 125\n[learning\ngamma = 0.5\n",
            "b.toml",
        );
        assert!(matches!(err, ConfigError::Parse { .. }), "{err:?}");
        let err = err.to_string();
        for part in ["b.toml", "TOML", "line 3"] {
            assert!(err.contains(part), "{part:?} not in {err}");
        }
    }

    #[test]
    fn out_of_range_names_key_and_line() {
        let err = refusal(
            "[deployment]\nprefix = \"a\"\n[clock]\nservo_rate_hz = -5\n",
            "c.toml",
        );
        assert_eq!(err.key(), Some("clock.servo_rate_hz"));
        assert_eq!(
            err.to_string(),
            "c.toml:4: `clock.servo_rate_hz` = -5: expected a finite number > 0"
        );
        let err = refusal("[workspace.bounds]\nx_min_m = 0.5\nx_max_m = 0.5\ny_min_m = 0\ny_max_m = 1\nz_min_m = 0\nz_max_m = 1\n", "w.toml");
        assert_eq!(err.key(), Some("workspace.bounds"));
        assert!(err.to_string().contains("non-zero size"), "{err}");
    }

    #[test]
    fn every_problem_is_reported_with_its_key_and_line() {
        let text = "[clock]\nservo_rate_hz = -5\n\n[learning]\nmomentum = 0.9\ngamma = 1.5\n\n[supervisor]\nheartbeat_period_ms = 0\n";
        let err = refusal(text, "three.toml");
        let found: Vec<_> = err
            .problems()
            .iter()
            .map(|p| (p.key.as_str(), p.line, p.found.as_str()))
            .collect();
        assert_eq!(
            found,
            [
                ("clock.servo_rate_hz", 2, "-5"),
                ("learning.gamma", 6, "1.5"),
                ("supervisor.heartbeat_period_ms", 9, "0"),
            ]
        );
        assert_eq!(err.key(), Some("clock.servo_rate_hz"));
        let message = err.to_string();
        let lines: Vec<_> = message.lines().collect();
        assert_eq!(lines.len(), 3, "{message}");
        assert!(
            lines[1]
                .starts_with("three.toml:6: `learning.gamma` = 1.5: expected a number in [0, 1]"),
            "{message}"
        );
        assert!(
            lines[2].starts_with("three.toml:9: `supervisor.heartbeat_period_ms` = 0: expected"),
            "{message}"
        );
    }

    #[test]
    fn a_default_value_points_at_its_section() {
        // near_m = 5 leaves the default far_m (3 m) in front of it; far_m has no line of its
        // own, so the problem points at the `[camera]` header.
        let err = refusal("[camera]\nnear_m = 5.0\n", "n.toml");
        assert_eq!(err.key(), Some("camera.far_m"));
        assert!(
            err.to_string().starts_with("n.toml:1: `camera.far_m` = 3"),
            "{err}"
        );
    }

    #[test]
    fn wrong_type_is_a_parse_error() {
        let err = refusal("[clock]\nmode = 3\n", "t.toml").to_string();
        assert!(err.contains("mode"), "{err}");
    }
}
