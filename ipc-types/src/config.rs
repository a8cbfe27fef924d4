//! The one TOML config of a deployment (`configs/sim.toml`). Every process reads the same file;
//! unknown keys are rejected at load time and out-of-range values name their key and line.

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::messages::WorkspaceBounds;

/// Why a config was refused: always names the file, and the key and line where known.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error("{path}: cannot read: {source}")]
    Read {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: {message}")]
    Parse { path: String, message: String },
    #[error("{path}:{line}: `{key}` = {found}: expected {expected}")]
    Range {
        path: String,
        key: String,
        line: usize,
        found: String,
        expected: String,
    },
}

impl ConfigError {
    /// The offending key (dotted path), where one is known.
    pub fn key(&self) -> Option<&str> {
        match self {
            ConfigError::Range { key, .. } => Some(key),
            _ => None,
        }
    }
}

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
    pub supervisor: SupervisorConfig,
    pub testing: TestingConfig,
}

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

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum RobotModel {
    Ur5,
    Ur5e,
}

/// Limits the robot itself enforces (protective stop beyond them); the controller plans to
/// `controller.planning_fraction` of them.
#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct RobotConfig {
    pub model: RobotModel,
    pub joint_position_min_rad: [f64; 6],
    pub joint_position_max_rad: [f64; 6],
    pub joint_velocity_limit_rad_s: f64,
    pub joint_acceleration_limit_rad_s2: f64,
    pub joint_jerk_limit_rad_s3: f64,
    /// Home pose, out of the camera's view.
    pub home_joint_positions_rad: [f64; 6],
    /// Contact force (N) of an arm link or finger on the table or bin that triggers protective stop.
    pub collision_force_limit_n: f64,
    /// Also protective-stop when a finger or link presses a *block* above
    /// `collision_force_limit_n`, as a real UR would. Off by default: the grasp descent has
    /// no force guard yet, so in clutter it stops often (README, "Motion safety").
    pub stop_on_object_force: bool,
    /// Finger stroke: fully open distance between the pads (m).
    pub gripper_max_width_m: f64,
    /// Default squeeze force per finger (N).
    pub gripper_force_n: f64,
    /// Flange → tool point distance along the flange z axis (m). The tool point is the centre
    /// between the fingertips; the tool frame is the flange frame (DH frame 6) moved by this
    /// along its z, and the fingers close along its x (sim-server's `fk` module documents it).
    pub tool_length_m: f64,
}

impl Default for RobotConfig {
    fn default() -> Self {
        use std::f64::consts::PI;
        Self {
            model: RobotModel::Ur5,
            joint_position_min_rad: [-2.0 * PI; 6],
            joint_position_max_rad: [2.0 * PI; 6],
            joint_velocity_limit_rad_s: PI,
            joint_acceleration_limit_rad_s2: 5.0,
            joint_jerk_limit_rad_s3: 50.0,
            home_joint_positions_rad: [0.0, -PI / 2.0, PI / 2.0, -PI / 2.0, -PI / 2.0, 0.0],
            collision_force_limit_n: 150.0,
            stop_on_object_force: false,
            gripper_max_width_m: 0.085,
            gripper_force_n: 20.0,
            tool_length_m: 0.145,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct CameraConfig {
    pub width: u32,
    pub height: u32,
    pub fx: f64,
    pub fy: f64,
    pub cx: f64,
    pub cy: f64,
    /// Camera position in the world (m).
    pub position_m: [f64; 3],
    /// Point the optical axis passes through (m).
    pub look_at_m: [f64; 3],
    /// World direction the top of the image faces.
    pub up: [f64; 3],
    /// Gaussian depth noise σ (m); 0 disables.
    pub depth_noise_std_m: f64,
    /// Gaussian colour noise σ (0–255 levels); 0 disables.
    pub color_noise_std: f64,
    pub near_m: f64,
    pub far_m: f64,
}

impl Default for CameraConfig {
    fn default() -> Self {
        Self {
            width: 640,
            height: 480,
            fx: 450.0,
            fy: 450.0,
            cx: 320.0,
            cy: 240.0,
            position_m: [0.5, 0.0, 0.7],
            look_at_m: [0.5, 0.0, 0.0],
            up: [1.0, 0.0, 0.0],
            depth_noise_std_m: 0.0,
            color_noise_std: 0.0,
            near_m: 0.05,
            far_m: 3.0,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct WorkspaceConfig {
    pub bounds: WorkspaceBounds,
    /// Heightmap cell edge (m).
    pub cell_m: f64,
    /// Place workspace (the bin's inner floor), world frame (m).
    pub bin_center_m: [f64; 2],
    pub bin_inner_size_m: [f64; 2],
    pub bin_wall_height_m: f64,
}

impl Default for WorkspaceConfig {
    fn default() -> Self {
        Self {
            bounds: WorkspaceBounds::DEFAULT,
            cell_m: 0.002,
            bin_center_m: [0.0, -0.5],
            bin_inner_size_m: [0.3, 0.3],
            bin_wall_height_m: 0.08,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Solver substeps of each physics step (rapier's `num_solver_iterations`).
    pub substeps: u32,
    /// Longest physics step (s): a servo tick is split into ⌈period / this⌉ physics steps.
    pub physics_dt_max_s: f64,
    /// Contact stiffness natural frequency (Hz); rapier's default of 30 lets fingers sink.
    pub contact_natural_frequency_hz: f64,
    /// Pad–block friction coefficient.
    pub finger_friction: f64,
    /// Block–table and block–block friction coefficient.
    pub object_friction: f64,
    /// Density of the blocks (kg/m³), wooden toy blocks ≈ 600–700.
    pub object_density_kg_m3: f64,
    /// Objects dropped by a reset when the request does not say.
    pub default_object_count: u32,
    /// Seed of the first automatic scene.
    pub seed: u64,
    /// Scene file to load at start instead of a random drop (empty: random).
    pub scene: String,
}

impl Default for SimConfig {
    fn default() -> Self {
        Self {
            substeps: 4,
            physics_dt_max_s: 1.0 / 240.0,
            contact_natural_frequency_hz: 240.0,
            finger_friction: 0.7,
            object_friction: 0.6,
            object_density_kg_m3: 650.0,
            default_object_count: 10,
            seed: 1,
            scene: String::new(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PerceptionConfig {}

#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum Backbone {
    /// Residual FCN scoring on a 16 mm grid (the Q-map upsampled ×8).
    Light,
    /// The light trunk with a skip decoder: Q-values decided on a 4 mm grid.
    Unet,
    /// The light network plus a fine correction on a 4 mm grid (zero at the start).
    Refine,
    /// `refine` with the correction bounded to ±0.1 (tanh).
    #[serde(rename = "refine-bounded")]
    RefineBounded,
    Densenet121,
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    pub backbone: Backbone,
    pub num_rotations: u32,
    /// 180 (parallel-jaw symmetry, default) or 360 (VPG parity).
    pub rotation_span_deg: f64,
    /// Checkpoint to load at start (safetensors); empty: fresh weights.
    pub checkpoint: String,
    /// Use the depth channel (false: the `--no-depth` ablation).
    pub use_depth: bool,
    /// ImageNet weights for densenet121 (safetensors); empty: none.
    pub pretrained_weights: String,
    /// Seed of the weight initialisation.
    pub seed: u64,
    /// Pad each rotated view to the heightmap's diagonal so every rotation sees every pixel
    /// (false: the unpadded layout of models trained before padding; corners unseen).
    pub pad_rotations: bool,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            backbone: Backbone::Light,
            num_rotations: 16,
            rotation_span_deg: 180.0,
            checkpoint: String::new(),
            use_depth: true,
            pretrained_weights: String::new(),
            seed: 7,
            pad_rotations: true,
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct LearningConfig {
    /// Learn from transitions (false: inference only, e.g. evaluation).
    pub enabled: bool,
    pub gamma: f64,
    /// SGD learning rate. 1e-3 for the light backbone trained from scratch: VPG's 1e-4 assumes an
    /// ImageNet-pretrained trunk and barely moved the light network in 3,000 iterations (README).
    pub learning_rate: f64,
    pub momentum: f64,
    pub weight_decay: f64,
    /// Replayed updates per iteration (0: the `--no-replay` ablation).
    pub replay_updates_per_iteration: u32,
    /// Power-law exponent of the surprise-biased replay sampling.
    pub replay_bias_exponent: f64,
    /// Recompute a replayed transition's target with the current network (one 16-rotation
    /// forward pass on s′ per replay of a scene-changing transition) instead of the label
    /// frozen at arrival. Off by default: it took a training iteration from 0.39 s to 1.25 s
    /// on the 2-core machine (README).
    pub refresh_replay_targets: bool,
    /// Write a numbered checkpoint every this many iterations (the latest is written every iteration).
    pub checkpoint_every: u32,
    /// Session directory the learner persists into (empty: none).
    pub session_dir: String,
}

impl Default for LearningConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            gamma: 0.5,
            learning_rate: 1e-3,
            momentum: 0.9,
            weight_decay: 2e-5,
            replay_updates_per_iteration: 1,
            replay_bias_exponent: 2.0,
            refresh_replay_targets: false,
            checkpoint_every: 100,
            session_dir: String::new(),
        }
    }
}

#[derive(Debug, Clone, Serialize, Deserialize, PartialEq)]
#[serde(default, deny_unknown_fields)]
pub struct ControllerConfig {
    /// Fraction of the robot's limits the planner uses.
    pub planning_fraction: f64,
    pub epsilon_start: f64,
    pub epsilon_end: f64,
    /// Iterations over which ε decays linearly from start to end.
    pub epsilon_decay_iterations: u64,
    /// Height of the pre-grasp pose above the surface (m).
    pub approach_height_m: f64,
    /// How far below the surface point the fingertips descend (m).
    pub grasp_depth_below_surface_m: f64,
    /// Height of the lift after closing (m).
    pub lift_height_m: f64,
    /// Width below which closed fingers are judged empty (m).
    pub empty_width_m: f64,
    /// Reset after this many consecutive failures.
    pub max_consecutive_failures: u32,
    /// The workspace counts as empty when fewer cells than this stand above 2 cm.
    pub empty_workspace_cells: u32,
    /// Seconds to wait for a frame or proposal before re-triggering.
    pub frame_timeout_s: f64,
    /// Run the episode loop at start (false: only serve and wait, e.g. for `qpick run`).
    pub autorun: bool,
    /// Seed of the exploration RNG.
    pub seed: u64,
    /// What the episode loop does: learn, evaluate (greedy, no resets: stops when the
    /// workspace is clear or after `max_consecutive_failures`), or nothing.
    pub mode: ControllerMode,
    /// Stop after this many transitions (0: run until terminated). With a `transitions_log`
    /// this is the log's total (a restarted controller stops at the same iteration).
    pub iterations: u64,
    /// Iteration number of the first transition (resume); a transitions log that already
    /// holds later iterations wins.
    pub start_iteration: u64,
    /// Append-only JSON-lines log of every transition, flushed before publishing (empty: none).
    pub transitions_log: String,
    /// Straight-line tool motion limits (planned; the joint limits are checked on top).
    pub cartesian_speed_m_s: f64,
    pub cartesian_acceleration_m_s2: f64,
    pub cartesian_jerk_m_s3: f64,
    /// Tool yaw rate limit during straight-line moves (rad/s).
    pub cartesian_yaw_speed_rad_s: f64,
    /// World z of the table surface (m); heightmap depth is measured from it.
    pub table_height_m: f64,
    /// Lowest the finger tips go above the table (m).
    pub table_clearance_m: f64,
    /// Objects the sim drops on a reset.
    pub reset_object_count: u32,
    /// Resend unacknowledged transitions after this long (s).
    pub ack_timeout_s: f64,
    /// Scene change between s and s′: more than `change_cells` cells changed by more than
    /// `change_height_m`.
    pub change_cells: u32,
    pub change_height_m: f64,
    /// Longest wait for the fingers to stop while closing or opening (s).
    pub gripper_timeout_s: f64,
    /// Who picks the grasp: the inference proposal (ε-greedy in training), a uniformly random
    /// cell and rotation, a fixed heuristic, or `scripted_actions` in order.
    pub policy: ControllerPolicy,
    /// Grasp targets `[x, y, yaw]` (m, m, rad; world frame) for `policy = "scripted"`, executed
    /// in order (surface height from the heightmap); the episode ends after the last one.
    pub scripted_actions: Vec<[f64; 3]>,
    /// Scene files evaluated in `mode = "eval"` (empty: one greedy episode on the current scene).
    pub eval_scenes: Vec<String>,
    /// Runs per scene file.
    pub eval_runs: u32,
    /// JSON-lines file the evaluation appends one result per run to (empty: none).
    pub eval_results: String,
    /// An evaluation run ends after more than this many consecutive failures.
    pub eval_max_consecutive_failures: u32,
    /// Upper bound on actions per evaluation run (0: none), so a run always ends.
    pub eval_max_actions: u32,
    /// Robot without the sim-only reset service: seconds to wait for the operator to refill
    /// the workspace after asking, before carrying on.
    pub operator_wait_s: f64,
    /// After the episode or evaluation ends, keep serving (idle) until SIGTERM instead of
    /// exiting, so that a deployment without a primary process (`qpick run`) stays up.
    pub idle_when_done: bool,
}

/// Who chooses the grasp ([`ControllerConfig::policy`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ControllerPolicy {
    /// The inference proposal (ε-greedy while training).
    Model,
    /// A uniformly random cell and rotation (baseline).
    Random,
    /// The highest point of the largest blob, closing across its minor axis (baseline).
    Heuristic,
    /// `scripted_actions`, in order (tests, demos).
    Scripted,
    /// Sim-only ceiling, NOT deployable: plans from the simulator's ground-truth object poses.
    Oracle,
}

impl ControllerPolicy {
    pub fn name(self) -> &'static str {
        match self {
            ControllerPolicy::Model => "model",
            ControllerPolicy::Random => "random",
            ControllerPolicy::Heuristic => "heuristic",
            ControllerPolicy::Scripted => "scripted",
            ControllerPolicy::Oracle => "oracle",
        }
    }
}

impl std::str::FromStr for ControllerPolicy {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        [
            ControllerPolicy::Model,
            ControllerPolicy::Random,
            ControllerPolicy::Heuristic,
            ControllerPolicy::Scripted,
            ControllerPolicy::Oracle,
        ]
        .into_iter()
        .find(|p| p.name() == s)
        .ok_or_else(|| {
            format!("unknown policy {s:?}: expected model, random, heuristic, scripted or oracle")
        })
    }
}

/// What the controller's episode loop does ([`ControllerConfig::mode`]).
#[derive(Debug, Clone, Copy, Serialize, Deserialize, PartialEq, Eq)]
#[serde(rename_all = "lowercase")]
pub enum ControllerMode {
    Train,
    Eval,
    Idle,
}

impl Default for ControllerConfig {
    fn default() -> Self {
        Self {
            planning_fraction: 0.8,
            epsilon_start: 0.5,
            epsilon_end: 0.1,
            epsilon_decay_iterations: 2000,
            approach_height_m: 0.15,
            grasp_depth_below_surface_m: 0.03,
            lift_height_m: 0.2,
            empty_width_m: 0.005,
            max_consecutive_failures: 10,
            empty_workspace_cells: 300,
            frame_timeout_s: 5.0,
            autorun: true,
            seed: 11,
            mode: ControllerMode::Train,
            iterations: 0,
            start_iteration: 0,
            transitions_log: String::new(),
            cartesian_speed_m_s: 0.5,
            cartesian_acceleration_m_s2: 2.5,
            cartesian_jerk_m_s3: 25.0,
            cartesian_yaw_speed_rad_s: 2.0,
            table_height_m: 0.0,
            table_clearance_m: 0.008,
            reset_object_count: 10,
            ack_timeout_s: 2.0,
            change_cells: 300,
            change_height_m: 0.01,
            gripper_timeout_s: 1.5,
            policy: ControllerPolicy::Model,
            scripted_actions: Vec::new(),
            eval_scenes: Vec::new(),
            eval_runs: 5,
            eval_results: String::new(),
            eval_max_consecutive_failures: 5,
            eval_max_actions: 200,
            operator_wait_s: 30.0,
            idle_when_done: false,
        }
    }
}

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
        config.validate(text, origin)?;
        Ok(config)
    }

    // Negated comparisons are deliberate: they reject NaN as well as out-of-range values.
    #[allow(clippy::neg_cmp_op_on_partial_ord)]
    fn validate(&self, text: &str, origin: &str) -> Result<(), ConfigError> {
        let range = |key: &str, found: String, expected: &str| ConfigError::Range {
            path: origin.to_string(),
            key: key.to_string(),
            line: key_line(text, key),
            found,
            expected: expected.to_string(),
        };
        let positive = |key: &str, v: f64| {
            if v.is_finite() && v > 0.0 {
                Ok(())
            } else {
                Err(range(key, v.to_string(), "a finite number > 0"))
            }
        };
        let fraction = |key: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(range(key, v.to_string(), "a number in [0, 1]"))
            }
        };
        crate::services::validate_prefix(&self.deployment.prefix).map_err(|e| {
            range(
                "deployment.prefix",
                format!("{:?}", self.deployment.prefix),
                &e.to_string(),
            )
        })?;
        positive("clock.servo_rate_hz", self.clock.servo_rate_hz)?;
        if self.clock.servo_rate_hz > 2000.0 {
            return Err(range(
                "clock.servo_rate_hz",
                self.clock.servo_rate_hz.to_string(),
                "at most 2000 Hz",
            ));
        }
        positive(
            "robot.joint_velocity_limit_rad_s",
            self.robot.joint_velocity_limit_rad_s,
        )?;
        positive(
            "robot.joint_acceleration_limit_rad_s2",
            self.robot.joint_acceleration_limit_rad_s2,
        )?;
        positive(
            "robot.joint_jerk_limit_rad_s3",
            self.robot.joint_jerk_limit_rad_s3,
        )?;
        positive(
            "robot.collision_force_limit_n",
            self.robot.collision_force_limit_n,
        )?;
        positive("robot.gripper_force_n", self.robot.gripper_force_n)?;
        if !(self.robot.gripper_max_width_m > 0.0 && self.robot.gripper_max_width_m <= 0.2) {
            return Err(range(
                "robot.gripper_max_width_m",
                self.robot.gripper_max_width_m.to_string(),
                "a width in (0, 0.2] m",
            ));
        }
        for i in 0..6 {
            if !(self.robot.joint_position_min_rad[i] < self.robot.joint_position_max_rad[i]) {
                return Err(range(
                    "robot.joint_position_min_rad",
                    format!("{:?}", self.robot.joint_position_min_rad),
                    "each below its joint_position_max_rad",
                ));
            }
        }
        if self.camera.width == 0
            || self.camera.height == 0
            || self.camera.width > 8192
            || self.camera.height > 8192
        {
            return Err(range(
                "camera.width",
                format!("{}x{}", self.camera.width, self.camera.height),
                "1..=8192 pixels each way",
            ));
        }
        positive("camera.fx", self.camera.fx)?;
        positive("camera.fy", self.camera.fy)?;
        positive("camera.near_m", self.camera.near_m)?;
        if !(self.camera.far_m > self.camera.near_m) {
            return Err(range(
                "camera.far_m",
                self.camera.far_m.to_string(),
                "greater than camera.near_m",
            ));
        }
        if !(self.camera.depth_noise_std_m >= 0.0 && self.camera.color_noise_std >= 0.0) {
            return Err(range(
                "camera.depth_noise_std_m",
                self.camera.depth_noise_std_m.to_string(),
                "noise σ ≥ 0",
            ));
        }
        let b = &self.workspace.bounds;
        if !(b.x_max_m > b.x_min_m && b.y_max_m > b.y_min_m && b.z_max_m > b.z_min_m) {
            return Err(range(
                "workspace.bounds",
                format!("{b:?}"),
                "a workspace of non-zero size (max > min on every axis)",
            ));
        }
        positive("workspace.cell_m", self.workspace.cell_m)?;
        positive(
            "workspace.bin_wall_height_m",
            self.workspace.bin_wall_height_m,
        )?;
        if self.sim.substeps == 0 || self.sim.substeps > 64 {
            return Err(range(
                "sim.substeps",
                self.sim.substeps.to_string(),
                "1..=64",
            ));
        }
        positive(
            "sim.contact_natural_frequency_hz",
            self.sim.contact_natural_frequency_hz,
        )?;
        positive("sim.physics_dt_max_s", self.sim.physics_dt_max_s)?;
        positive("robot.tool_length_m", self.robot.tool_length_m)?;
        positive("sim.finger_friction", self.sim.finger_friction)?;
        positive("sim.object_friction", self.sim.object_friction)?;
        positive("sim.object_density_kg_m3", self.sim.object_density_kg_m3)?;
        if self.model.num_rotations == 0 || self.model.num_rotations > 64 {
            return Err(range(
                "model.num_rotations",
                self.model.num_rotations.to_string(),
                "1..=64",
            ));
        }
        if self.model.rotation_span_deg != 180.0 && self.model.rotation_span_deg != 360.0 {
            return Err(range(
                "model.rotation_span_deg",
                self.model.rotation_span_deg.to_string(),
                "180 or 360",
            ));
        }
        fraction("learning.gamma", self.learning.gamma)?;
        positive("learning.learning_rate", self.learning.learning_rate)?;
        fraction("learning.momentum", self.learning.momentum)?;
        if !(self.learning.weight_decay >= 0.0) {
            return Err(range(
                "learning.weight_decay",
                self.learning.weight_decay.to_string(),
                "≥ 0",
            ));
        }
        if self.learning.checkpoint_every == 0 {
            return Err(range("learning.checkpoint_every", "0".into(), "≥ 1"));
        }
        if !(self.controller.planning_fraction > 0.0 && self.controller.planning_fraction <= 1.0) {
            return Err(range(
                "controller.planning_fraction",
                self.controller.planning_fraction.to_string(),
                "a fraction in (0, 1]",
            ));
        }
        fraction("controller.epsilon_start", self.controller.epsilon_start)?;
        fraction("controller.epsilon_end", self.controller.epsilon_end)?;
        positive(
            "controller.approach_height_m",
            self.controller.approach_height_m,
        )?;
        positive("controller.lift_height_m", self.controller.lift_height_m)?;
        positive(
            "controller.frame_timeout_s",
            self.controller.frame_timeout_s,
        )?;
        if self.controller.eval_runs == 0 {
            return Err(range("controller.eval_runs", "0".into(), "≥ 1"));
        }
        if !(self.controller.operator_wait_s >= 0.0 && self.controller.operator_wait_s.is_finite())
        {
            return Err(range(
                "controller.operator_wait_s",
                self.controller.operator_wait_s.to_string(),
                "a finite number ≥ 0",
            ));
        }
        if let Some(a) = self
            .controller
            .scripted_actions
            .iter()
            .find(|a| a.iter().any(|v| !v.is_finite()))
        {
            return Err(range(
                "controller.scripted_actions",
                format!("{a:?}"),
                "finite [x, y, yaw] triples",
            ));
        }
        positive(
            "supervisor.ready_timeout_s",
            self.supervisor.ready_timeout_s,
        )?;
        positive(
            "supervisor.heartbeat_timeout_s",
            self.supervisor.heartbeat_timeout_s,
        )?;
        positive("supervisor.stop_timeout_s", self.supervisor.stop_timeout_s)?;
        if self.supervisor.heartbeat_period_ms == 0
            || self.supervisor.heartbeat_period_ms as f64
                >= self.supervisor.heartbeat_timeout_s * 1000.0
        {
            return Err(range(
                "supervisor.heartbeat_period_ms",
                self.supervisor.heartbeat_period_ms.to_string(),
                "> 0 and below supervisor.heartbeat_timeout_s",
            ));
        }
        if self.supervisor.backoff_initial_ms > self.supervisor.backoff_max_ms {
            return Err(range(
                "supervisor.backoff_initial_ms",
                self.supervisor.backoff_initial_ms.to_string(),
                "at most supervisor.backoff_max_ms",
            ));
        }
        let stages = ["", "sim-server", "perception", "inference", "controller"];
        if !stages.contains(&self.testing.hang_stage.as_str()) {
            return Err(range(
                "testing.hang_stage",
                format!("{:?}", self.testing.hang_stage),
                "one of \"\", sim-server, perception, inference, controller",
            ));
        }
        if !stages.contains(&self.testing.delay_stage.as_str()) {
            return Err(range(
                "testing.delay_stage",
                format!("{:?}", self.testing.delay_stage),
                "one of \"\", sim-server, perception, inference, controller",
            ));
        }
        Ok(())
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

    #[test]
    fn defaults_are_valid() {
        assert!(Config::parse("", "empty.toml").is_ok());
    }

    #[test]
    fn unknown_key_is_named_with_its_line() {
        let err = Config::parse("[clock]\nservo_rate_hz = 125\nservo_rat = 3\n", "c.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("servo_rat"), "{err}");
        assert!(err.contains("line 3"), "{err}");
        assert!(err.starts_with("c.toml"), "{err}");
    }

    #[test]
    fn out_of_range_names_key_and_line() {
        let err = Config::parse(
            "[deployment]\nprefix = \"a\"\n[clock]\nservo_rate_hz = -5\n",
            "c.toml",
        )
        .unwrap_err();
        assert_eq!(err.key(), Some("clock.servo_rate_hz"));
        assert!(err.to_string().starts_with("c.toml:4:"), "{err}");
        let err = Config::parse("[workspace.bounds]\nx_min_m = 0.5\nx_max_m = 0.5\ny_min_m = 0\ny_max_m = 1\nz_min_m = 0\nz_max_m = 1\n", "w.toml").unwrap_err();
        assert_eq!(err.key(), Some("workspace.bounds"));
        assert!(err.to_string().contains("non-zero size"), "{err}");
    }

    #[test]
    fn wrong_type_is_a_parse_error() {
        let err = Config::parse("[clock]\nmode = 3\n", "t.toml")
            .unwrap_err()
            .to_string();
        assert!(err.contains("mode"), "{err}");
    }
}
