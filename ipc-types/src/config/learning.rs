//! `[learning]`: the online learner's optimiser, replay and checkpoints.

use serde::{Deserialize, Serialize};

use super::{Section, Validator};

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
    /// Each grasp update trains, with probability ½, on the scene mirrored across the
    /// workspace's centre line along x (y → −y) with the mirrored grasp and the same label
    /// (`inference::mirror`): the physics is symmetric there, the network's views are not.
    pub mirror_augmentation: bool,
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
            mirror_augmentation: false,
            checkpoint_every: 100,
            session_dir: String::new(),
        }
    }
}

impl Section for LearningConfig {
    fn validate(&self, v: &mut Validator) {
        v.fraction("learning.gamma", self.gamma);
        v.positive("learning.learning_rate", self.learning_rate);
        v.fraction("learning.momentum", self.momentum);
        v.require(
            self.weight_decay >= 0.0,
            "learning.weight_decay",
            self.weight_decay,
            "≥ 0",
        );
        v.at_least_one("learning.checkpoint_every", self.checkpoint_every);
    }
}
