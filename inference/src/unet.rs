//! The `unet` backbone: the light trunk with a skip decoder that scores grasps on a 4 mm grid.
//!
//! ```text
//! (B,4,H,W) ─ pad to a multiple of 8
//!   enc2   patch 2×2 /2 (4→C0)  BN ReLU                        H/2  4 mm   ─┐ skip
//!   enc4   patch 2×2 /2 (C0→C1) BN ReLU                        H/4  8 mm  ─┐│ skip
//!   down   conv3×3 /2 (C1→C2) BN ReLU                          H/8        ││
//!   block ×2 [conv3×3 BN ReLU conv3×3 BN] + skip, ReLU          H/8        ││
//!   up4    unpatch(1×1 C2→4·C1) + 1×1(enc4 C1→C1), BN ReLU      H/4   ◄────┘│
//!   up2    unpatch(1×1 C1→4·C0) + 1×1(enc2 C0→C0), BN ReLU      H/2   ◄─────┘
//!   head   unpatch(1×1 C0→4) and crop → (B,1,H,W)
//! ```
//! The light network's Q-map lives on a 16 mm grid and is upsampled: the arg-max of a bilinear
//! map lies on that grid, so its grasps are placed to within 8 mm at best. Here the map is
//! decided on a 4 mm grid. "unpatch" is the 2×2 stride-2 transposed convolution written as a 1×1
//! convolution and a depth-to-space reshape (the inverse of the encoder's 2×2 patches), so
//! nothing is upsampled by interpolation (a dense interpolation matmul at 160 × 160 would cost
//! more than the trunk); a 1×1 convolution of a concatenation is written as the sum of the two
//! 1×1 convolutions.

use candle_core::{Result, Tensor};
use candle_nn::{BatchNorm, Conv2d, VarBuilder};

use crate::backbone::QNetwork;
pub use crate::depth_to_space::depth_to_space2;
use crate::light::{bn, conv, ConvBn, Residual};
use crate::ops::{crop_to, pad_to_multiple};

/// Channel widths of the U-Net: `c0` at 4 mm, `c1` at 8 mm, `c2` in the 16 mm trunk.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnetSize {
    pub c0: usize,
    pub c1: usize,
    pub c2: usize,
}

impl Default for UnetSize {
    fn default() -> Self {
        Self {
            c0: 8,
            c1: 16,
            c2: 32,
        }
    }
}

/// Input sides are padded to a multiple of this (three halvings).
pub const UNET_STRIDE: usize = 8;

/// A 1×1 convolution as one batched matmul, `(Cout, C) · (B, C, h·w)`: the same values as
/// candle's `conv2d`, with a matmul's backward instead of its transposed-convolution loop
/// (measured 3× slower per training step at 160 × 160).
pub fn pointwise(x: &Tensor, conv: &Conv2d) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    let weight = conv.weight();
    let (cout, cin, kh, kw) = weight.dims4()?;
    if cin != c || (kh, kw) != (1, 1) {
        candle_core::bail!(
            "pointwise: input {:?} vs kernel {:?}",
            x.dims(),
            weight.dims()
        );
    }
    let mut y = weight
        .reshape((1, cout, c))?
        .broadcast_matmul(&x.reshape((b, c, h * w))?)?;
    if let Some(bias) = conv.bias() {
        y = y.broadcast_add(&bias.reshape((1, cout, 1))?)?;
    }
    y.reshape((b, cout, h, w))
}

/// One decoder level: coarse features unpatched to this level plus the encoder's skip.
pub(crate) struct Up {
    unpatch: Conv2d,
    skip: Conv2d,
    bn: BatchNorm,
}

impl Up {
    pub(crate) fn new(
        c_coarse: usize,
        c_skip: usize,
        c_out: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            unpatch: conv(c_coarse, 4 * c_out, 1, 1, 0, vb.pp("unpatch"))?,
            skip: conv(c_skip, c_out, 1, 1, 0, vb.pp("skip"))?,
            bn: bn(c_out, vb.pp("bn"))?,
        })
    }

    pub(crate) fn forward(&self, coarse: &Tensor, skip: &Tensor, train: bool) -> Result<Tensor> {
        let up = depth_to_space2(&pointwise(coarse, &self.unpatch)?)?;
        let y = (up + pointwise(skip, &self.skip)?)?;
        crate::batch_norm::batch_norm_relu(&y, &self.bn, train, true)
    }
}

/// The U-Net Q-network (see the module docs).
pub struct UnetQNet {
    enc2: ConvBn,
    enc4: ConvBn,
    down: ConvBn,
    block2: Residual,
    block3: Residual,
    up4: Up,
    up2: Up,
    /// 1×1 to the 2×2 Q-values of each 4 mm cell (a learned ×2 upsampling of the map).
    head: Conv2d,
}

impl UnetQNet {
    /// Builds the network in `vb` (variables `enc2.*`, `enc4.*`, `down.*`, `block*`, `up*`,
    /// `head.*`).
    pub fn new(vb: VarBuilder, size: UnetSize) -> Result<Self> {
        Ok(Self {
            enc2: ConvBn::new(4, size.c0, 2, 2, 0, vb.pp("enc2"))?,
            enc4: ConvBn::new(size.c0, size.c1, 2, 2, 0, vb.pp("enc4"))?,
            down: ConvBn::new(size.c1, size.c2, 3, 2, 1, vb.pp("down"))?,
            block2: Residual::new(size.c2, vb.pp("block2"))?,
            block3: Residual::new(size.c2, vb.pp("block3"))?,
            up4: Up::new(size.c2, size.c1, size.c1, vb.pp("up4"))?,
            up2: Up::new(size.c1, size.c0, size.c0, vb.pp("up2"))?,
            head: conv(size.c0, 4, 1, 1, 0, vb.pp("head"))?,
        })
    }
}

impl QNetwork for UnetQNet {
    fn forward(&self, input: &Tensor, train: bool) -> Result<Tensor> {
        let (_, _, h, w) = input.dims4()?;
        let x = pad_to_multiple(input, UNET_STRIDE)?;
        let e2 = self.enc2.forward_relu(&x, train)?;
        let e4 = self.enc4.forward_relu(&e2, train)?;
        let x8 = self.down.forward_relu(&e4, train)?;
        let x8 = self.block2.forward(&x8, train)?;
        let x8 = self.block3.forward(&x8, train)?;
        let d4 = self.up4.forward(&x8, &e4, train)?;
        let d2 = self.up2.forward(&d4, &e2, train)?;
        crop_to(&depth_to_space2(&pointwise(&d2, &self.head)?)?, h, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::{cpu_vars, max_abs_diff};
    use candle_core::{DType, Device};

    #[test]
    fn pointwise_equals_candles_convolution() {
        let (_vm, vb) = cpu_vars();
        let c = conv(5, 7, 1, 1, 0, vb).unwrap();
        let bias = Tensor::randn(0f32, 1.0, 7, &Device::Cpu).unwrap();
        let c = Conv2d::new(c.weight().clone(), Some(bias), *c.config());
        let x = Tensor::randn(0f32, 1.0, (3, 5, 6, 9), &Device::Cpu).unwrap();
        let a = pointwise(&x, &c).unwrap();
        assert!(max_abs_diff(&a, &x.apply(&c).unwrap()) < 1e-5);
    }

    #[test]
    fn depth_to_space_inverts_a_2x2_stride_2_identity_convolution() {
        // A 2×2 stride-2 convolution with an identity kernel is space-to-depth; depth-to-space
        // must undo it.
        let (_vm, vb) = cpu_vars();
        let c = conv(3, 12, 2, 2, 0, vb).unwrap();
        let eye = Tensor::eye(12, DType::F32, &Device::Cpu)
            .unwrap()
            .reshape((12, 3, 2, 2))
            .unwrap();
        let identity = Conv2d::new(eye, None, *c.config());
        let x = Tensor::randn(0f32, 1.0, (2, 3, 6, 8), &Device::Cpu).unwrap();
        let packed = crate::conv::conv2d(&x, &identity).unwrap();
        assert_eq!(packed.dims(), &[2, 12, 3, 4]);
        let back = depth_to_space2(&packed).unwrap();
        assert!(max_abs_diff(&back, &x) < 1e-6);
    }

    #[test]
    fn output_has_input_resolution_and_gradients_reach_every_level() {
        let (vm, vb) = cpu_vars();
        let net = UnetQNet::new(vb, UnetSize::default()).unwrap();
        for (h, w) in [(64, 64), (50, 37)] {
            let x = Tensor::randn(0f32, 1.0, (2, 4, h, w), &Device::Cpu).unwrap();
            assert_eq!(net.forward(&x, false).unwrap().dims(), &[2, 1, h, w]);
        }
        let x = Tensor::randn(0f32, 1.0, (1, 4, 64, 64), &Device::Cpu).unwrap();
        let q = net.forward(&x, true).unwrap();
        crate::ops::assert_gradients_reach(
            &q,
            &vm,
            &["enc2.conv.weight", "up2.skip.weight", "up4.unpatch.weight"],
        );
    }
}
