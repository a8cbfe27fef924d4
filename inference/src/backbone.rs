//! The pinned interface every Q-network backbone implements (`light`, `densenet121`).
//!
//! # Input
//! A tensor of shape `(B, 4, H, W)`, f32, on the CPU, **already rotated** into the gripper's
//! orientation by [`crate::rotation`]:
//! * channels 0..3: colour, `(c / 255 − mean) / std` with the ImageNet [`IMAGENET_MEAN`] /
//!   [`IMAGENET_STD`] per channel (R, G, B);
//! * channel 3: depth, `(d − DEPTH_MEAN_M) / DEPTH_STD_M` with `d` the heightmap depth in
//!   metres above the table (see [`normalise_depth`]).
//!
//! `B` is the number of rotations evaluated at once (all of them in one batch at inference).
//! Pixels outside the unrotated image after rotation are zero *before* normalisation is undone,
//! i.e. they carry the normalised value of colour 0 / depth 0.
//!
//! # Output
//! `(B, C, H, W)`, f32: the Q-value of grasping at each pixel of the rotated input, at the
//! input's resolution (the backbone upsamples internally, differentiably). C = 1 for a
//! grasp-only network; with a push head (`model.push`) C = 3: grasp, push along the
//! rotation's yaw, push along yaw + π (the channel is the action's
//! [`ipc_types::messages::primitive`]).
//!
//! # Training flag
//! `train = true` puts BatchNorm in training mode (batch statistics, running stats updated);
//! `false` uses the running statistics. Gradients flow through `forward` in both modes.

use candle_core::{Result, Tensor};

/// ImageNet per-channel mean (R, G, B) of colour in [0, 1].
pub const IMAGENET_MEAN: [f32; 3] = [0.485, 0.456, 0.406];
/// ImageNet per-channel standard deviation (R, G, B).
pub const IMAGENET_STD: [f32; 3] = [0.229, 0.224, 0.225];
/// Depth normalisation offset (m), as VPG.
pub const DEPTH_MEAN_M: f32 = 0.01;
/// Depth normalisation scale (m), as VPG.
pub const DEPTH_STD_M: f32 = 0.03;

/// Normalised colour channel value of an 8-bit level.
pub fn normalise_color(level: u8, channel: usize) -> f32 {
    (level as f32 / 255.0 - IMAGENET_MEAN[channel]) / IMAGENET_STD[channel]
}

/// Normalised depth value of a height above the table (m).
pub fn normalise_depth(depth_m: f32) -> f32 {
    (depth_m - DEPTH_MEAN_M) / DEPTH_STD_M
}

/// A fully convolutional Q-network: `(B, 4, H, W)` normalised, rotated heightmaps in,
/// `(B, C, H, W)` Q-maps out, C = 1 or 3 (see the module docs for the exact contract).
pub trait QNetwork {
    fn forward(&self, input: &Tensor, train: bool) -> Result<Tensor>;
}
