//! `[model]`: the Q-network's backbone, rotations and weights.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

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
    /// A push Q-map head on the same trunk (two channels: push along the rotation's yaw and
    /// back): the agent then chooses over grasps and pushes. False: the grasp-only agent.
    pub push: bool,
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
            push: false,
        }
    }
}

impl Section for ModelConfig {
    fn validate(&self, v: &mut Validator) {
        v.require(
            (1..=64).contains(&self.num_rotations),
            "model.num_rotations",
            self.num_rotations,
            "1..=64",
        );
        v.require(
            self.rotation_span_deg == 180.0 || self.rotation_span_deg == 360.0,
            "model.rotation_span_deg",
            self.rotation_span_deg,
            "180 or 360",
        );
        v.require(
            !self.push
                || matches!(
                    self.backbone,
                    Backbone::Light | Backbone::Refine | Backbone::RefineBounded
                ),
            "model.push",
            format!("{} with backbone {:?}", self.push, self.backbone),
            "false, or a light, refine or refine-bounded backbone (the push head is built on the light trunk)",
        );
    }
}
