//! The push Q-map head (issue 17): a second head on the light trunk's H/8 features, as VPG's
//! push network beside its grasp network but sharing the trunk.
//!
//! ```text
//! features H/8 ─ conv1×1 (C2→C3) BN ReLU ─ conv1×1 (C3→2) ─ bilinear ×8 → (B,2,H,W)
//! ```
//! Channel 0 scores a push along the rotation's yaw, channel 1 along yaw + π
//! ([`ipc_types::messages::primitive::PUSH`], [`ipc_types::messages::primitive::PUSH_BACK`]):
//! with a 180° rotation span the two cover every push direction. A push moves objects over
//! 10 cm, so a 16 mm grid is fine enough; it needs no fine correction.

use candle_core::{Result, Tensor};
use candle_nn::{Conv2d, VarBuilder};

use crate::light::{conv, ConvBn, LightSize};
use crate::ops::upsample_bilinear;

/// Push directions per rotation.
pub const PUSH_CHANNELS: usize = 2;

pub(crate) struct PushHead {
    head1: ConvBn,
    head2: Conv2d,
}

impl PushHead {
    /// Variables `push_head1.*`, `push_head2.*` in `vb`.
    pub(crate) fn new(vb: VarBuilder, size: LightSize) -> Result<Self> {
        Ok(Self {
            head1: ConvBn::new(size.c2, size.c3, 1, 1, 0, vb.pp("push_head1"))?,
            head2: conv(size.c3, PUSH_CHANNELS, 1, 1, 0, vb.pp("push_head2"))?,
        })
    }

    /// Push Q-maps `(B, 2, out_h, out_w)` from the trunk's H/8 features.
    pub(crate) fn forward(
        &self,
        features: &Tensor,
        out_h: usize,
        out_w: usize,
        train: bool,
    ) -> Result<Tensor> {
        let x = self.head1.forward_relu(features, train)?;
        upsample_bilinear(&crate::conv::conv2d(&x, &self.head2)?, out_h, out_w)
    }
}
