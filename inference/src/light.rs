//! The `light` backbone: a small residual FCN sized for a 2-core CPU.
//!
//! ```text
//! (B,4,H,W) ─ pad to a multiple of 8
//!   stem   conv4×4 /4 (4→C1) BN ReLU                 H/4
//!   down   conv3×3 /2 (C1→C2) BN ReLU                 H/8
//!   block ×2 [conv3×3 BN ReLU conv3×3 BN] + skip, ReLU H/8  receptive field 76 cells (15 cm)
//!   head   conv1×1 (C2→C3) BN ReLU conv1×1 (C3→1)     H/8
//!   bilinear ×8 (two matmuls, differentiable) and crop → (B,1,H,W)
//! ```
//! Everything runs at 1/4 or 1/8 resolution; only the 1-channel Q-map is upsampled. Every
//! convolution goes through [`crate::conv`] (im2col + GEMM, batch norm folded in inference):
//! candle's own im2col made the stem alone cost more than the rest of the network, and a
//! space-to-depth permute in its place still took a third of a padded forward pass.

use candle_core::{Result, Tensor};

use crate::batch_norm::batch_norm_train;
use candle_nn::{batch_norm, conv2d, BatchNorm, BatchNormConfig, Conv2d, Conv2dConfig, VarBuilder};

use crate::backbone::QNetwork;
use crate::conv::conv_bn_relu_inference;
use crate::ops::{crop_to, pad_to_multiple, upsample_bilinear};
use crate::push_head::PushHead;

/// Channel widths of the light network.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct LightSize {
    pub c1: usize,
    pub c2: usize,
    pub c3: usize,
}

impl Default for LightSize {
    fn default() -> Self {
        Self {
            c1: 16,
            c2: 32,
            c3: 32,
        }
    }
}

/// Output stride of the trunk (the Q-map is upsampled by this factor).
pub const LIGHT_STRIDE: usize = 8;

pub(crate) fn bn(c: usize, vb: VarBuilder) -> Result<BatchNorm> {
    batch_norm(
        c,
        BatchNormConfig {
            eps: 1e-5,
            remove_mean: true,
            affine: true,
            momentum: 0.1,
        },
        vb,
    )
}

pub(crate) fn conv(
    cin: usize,
    cout: usize,
    k: usize,
    stride: usize,
    pad: usize,
    vb: VarBuilder,
) -> Result<Conv2d> {
    let cfg = Conv2dConfig {
        padding: pad,
        stride,
        ..Default::default()
    };
    conv2d(cin, cout, k, cfg, vb)
}

pub(crate) struct ConvBn {
    pub(crate) conv: Conv2d,
    pub(crate) bn: BatchNorm,
}

impl ConvBn {
    pub(crate) fn new(
        cin: usize,
        cout: usize,
        k: usize,
        stride: usize,
        pad: usize,
        vb: VarBuilder,
    ) -> Result<Self> {
        Ok(Self {
            conv: conv(cin, cout, k, stride, pad, vb.pp("conv"))?,
            bn: bn(cout, vb.pp("bn"))?,
        })
    }

    /// `bn(conv(x))`; in inference the batch norm is folded into the convolution.
    pub(crate) fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        match train {
            true => batch_norm_train(&crate::conv::conv2d(x, &self.conv)?, &self.bn, false),
            false => conv_bn_relu_inference(x, &self.conv, &self.bn, false),
        }
    }

    /// `relu(bn(conv(x)))`, fused into the convolution's output pass in inference.
    pub(crate) fn forward_relu(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        match train {
            true => batch_norm_train(&crate::conv::conv2d(x, &self.conv)?, &self.bn, true),
            false => conv_bn_relu_inference(x, &self.conv, &self.bn, true),
        }
    }
}

pub(crate) struct Residual {
    a: ConvBn,
    b: ConvBn,
}

impl Residual {
    pub(crate) fn new(c: usize, vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            a: ConvBn::new(c, c, 3, 1, 1, vb.pp("a"))?,
            b: ConvBn::new(c, c, 3, 1, 1, vb.pp("b"))?,
        })
    }

    pub(crate) fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let y = self.a.forward_relu(x, train)?;
        let y = self.b.forward(&y, train)?;
        crate::ops::add_relu(&y, x)
    }
}

/// The light Q-network (see the module docs).
pub struct LightQNet {
    stem: ConvBn,
    down: ConvBn,
    block2: Residual,
    block3: Residual,
    head1: ConvBn,
    head2: Conv2d,
    /// The push head (`model.push`): two more output channels.
    push: Option<PushHead>,
}

impl LightQNet {
    /// Builds the grasp-only network in `vb` (variables `stem.*`, `down.*`, `block2.*`,
    /// `block3.*`, `head*`).
    pub fn new(vb: VarBuilder, size: LightSize) -> Result<Self> {
        Self::with_push(vb, size, false)
    }

    /// With `push`, also the push head (`push_head*`): the output has 1 + 2 channels.
    pub fn with_push(vb: VarBuilder, size: LightSize, push: bool) -> Result<Self> {
        Ok(Self {
            push: if push {
                Some(PushHead::new(vb.clone(), size)?)
            } else {
                None
            },
            stem: ConvBn::new(4, size.c1, 4, 4, 0, vb.pp("stem"))?,
            down: ConvBn::new(size.c1, size.c2, 3, 2, 1, vb.pp("down"))?,
            block2: Residual::new(size.c2, vb.pp("block2"))?,
            block3: Residual::new(size.c2, vb.pp("block3"))?,
            head1: ConvBn::new(size.c2, size.c3, 1, 1, 0, vb.pp("head1"))?,
            head2: conv(size.c3, 1, 1, 1, 0, vb.pp("head2"))?,
        })
    }
}

/// What the light network computes on the way, for a decoder built on it.
pub(crate) struct LightTrunk {
    /// Stem output, H/4.
    pub stem: Tensor,
    /// Residual-block output, H/8.
    pub features: Tensor,
    /// Q-map at the padded input's resolution (bilinear ×8 of the H/8 head).
    pub q: Tensor,
    /// The push head's two maps at the same resolution, when the network has one.
    pub push: Option<Tensor>,
}

impl LightQNet {
    /// The whole network on an input already padded to a multiple of [`LIGHT_STRIDE`].
    pub(crate) fn trunk(&self, x: &Tensor, train: bool) -> Result<LightTrunk> {
        let (_, _, ph, pw) = x.dims4()?;
        let stem = self.stem.forward_relu(x, train)?;
        let x = self.down.forward_relu(&stem, train)?;
        let x = self.block2.forward(&x, train)?;
        let features = self.block3.forward(&x, train)?;
        let x = self.head1.forward_relu(&features, train)?;
        let q = upsample_bilinear(&crate::conv::conv2d(&x, &self.head2)?, ph, pw)?;
        let push = match &self.push {
            Some(head) => Some(head.forward(&features, ph, pw, train)?),
            None => None,
        };
        Ok(LightTrunk {
            stem,
            features,
            q,
            push,
        })
    }
}

impl LightTrunk {
    /// The grasp map `grasp` (this trunk's, or a refined one) with the push maps behind it:
    /// `(B, 1 + 2, H, W)` with a push head, `grasp` alone without.
    pub(crate) fn with_push_channels(&self, grasp: Tensor) -> Result<Tensor> {
        match &self.push {
            Some(p) => Tensor::cat(&[&grasp, p], 1),
            None => Ok(grasp),
        }
    }
}

impl QNetwork for LightQNet {
    fn forward(&self, input: &Tensor, train: bool) -> Result<Tensor> {
        let (_, _, h, w) = input.dims4()?;
        let x = pad_to_multiple(input, LIGHT_STRIDE)?;
        let trunk = self.trunk(&x, train)?;
        crop_to(&trunk.with_push_channels(trunk.q.clone())?, h, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::cpu_vars;
    use candle_core::{DType, Device};

    #[test]
    fn output_has_input_resolution_even_when_not_a_multiple_of_the_stride() {
        let (_vm, vb) = cpu_vars();
        let net = LightQNet::new(vb, LightSize::default()).unwrap();
        for (h, w) in [(224, 224), (50, 37)] {
            let x = Tensor::zeros((3, 4, h, w), DType::F32, &Device::Cpu).unwrap();
            assert_eq!(net.forward(&x, false).unwrap().dims(), &[3, 1, h, w]);
        }
    }

    #[test]
    fn a_push_head_adds_two_channels_and_leaves_the_grasp_map_as_it_is() {
        let (vm, vb) = cpu_vars();
        let push = LightQNet::with_push(vb, LightSize::default(), true).unwrap();
        let x = Tensor::randn(0f32, 1.0, (2, 4, 50, 37), &Device::Cpu).unwrap();
        let q = push.forward(&x, false).unwrap();
        assert_eq!(q.dims(), &[2, 3, 50, 37]);
        // The same variables without the push head give the same grasp channel.
        let grasp_only = LightQNet::new(
            VarBuilder::from_varmap(&vm, DType::F32, &Device::Cpu),
            LightSize::default(),
        )
        .unwrap();
        let g = grasp_only.forward(&x, false).unwrap();
        let diff = crate::ops::max_abs_diff(&q.narrow(1, 0, 1).unwrap(), &g);
        assert!(diff < 1e-6, "grasp channel changed by {diff}");
        let q = push.forward(&x, true).unwrap();
        use candle_core::IndexOp;
        let grads = q.i((0, 1, 20, 30)).unwrap().backward().unwrap();
        let data = vm.data().lock().unwrap();
        for (name, reaches) in [
            ("push_head2.weight", true),
            ("stem.conv.weight", true),
            ("head2.weight", false),
        ] {
            let norm = grads
                .get(data[name].as_tensor())
                .map(|g| {
                    g.sqr()
                        .unwrap()
                        .sum_all()
                        .unwrap()
                        .to_scalar::<f32>()
                        .unwrap()
                })
                .unwrap_or(0.0);
            assert_eq!(norm > 0.0, reaches, "{name}: gradient norm {norm}");
        }
    }
}
