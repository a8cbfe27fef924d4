//! The `refine` backbone: the light network unchanged, plus a fine correction decided on a
//! 4 mm grid and added to its Q-map.
//!
//! ```text
//! light network ─────────────────────────────── Q_light (bilinear ×8 of the 16 mm head)
//!   stem H/4 ─┐ features H/8 ─┐                                            │
//! enc2 patch 2×2 /2 (4→C0) BN ReLU  H/2 ─┐ │                               │
//!   up4   unpatch(features) + 1×1(stem)   H/4  ◄──────┘                    │
//!   up2   unpatch(up4) + 1×1(enc2)        H/2                              │
//!   fine  unpatch(1×1 C0→4), zero at start → ΔQ at H ──────────────── + ──► Q
//! ```
//! The `unet` backbone (a decoder alone) learned far more slowly than the light network: a
//! map trained one pixel at a time generalises only as far as its grid. Here training starts
//! as the light network (the correction's last layer is zero) and the decoder only has to learn
//! where the light map is off by less than its 16 mm grid. Variable names of the light part are
//! the light network's.

use candle_core::{Result, Tensor};
use candle_nn::{Conv2d, Conv2dConfig, Init, VarBuilder};

use crate::backbone::QNetwork;
use crate::light::{ConvBn, LightQNet, LightSize, LIGHT_STRIDE};
use crate::ops::{crop_to, pad_to_multiple};
use crate::unet::{depth_to_space2, pointwise, Up};

/// The `refine-bounded` backbone's largest correction (Q units; Q lies in [0, 2] for γ = 0.5).
pub const BOUNDED_CORRECTION: f64 = 0.1;

/// Channels of the fine branch at 4 mm.
const FINE_CHANNELS: usize = 8;

/// The refine Q-network (see the module docs).
pub struct RefineQNet {
    light: LightQNet,
    enc2: ConvBn,
    up4: Up,
    up2: Up,
    /// Zero-initialised 1×1 to the 2×2 corrections of each 4 mm cell.
    fine: Conv2d,
    /// `Some(b)`: the correction is `b·tanh(raw)`, so it can reorder near-equal light values
    /// but not lift an untrained pixel above a trained one (a test of the arg-max bias).
    bound: Option<f64>,
}

impl RefineQNet {
    pub fn new(vb: VarBuilder, size: LightSize, bound: Option<f64>) -> Result<Self> {
        Self::with_push(vb, size, bound, false)
    }

    /// With `push`, the light trunk's push head too (its maps are not refined).
    pub fn with_push(
        vb: VarBuilder,
        size: LightSize,
        bound: Option<f64>,
        push: bool,
    ) -> Result<Self> {
        let c0 = FINE_CHANNELS;
        let fine_vb = vb.pp("fine");
        let zero = Init::Const(0.0);
        Ok(Self {
            light: LightQNet::with_push(vb.clone(), size, push)?,
            enc2: ConvBn::new(4, c0, 2, 2, 0, vb.pp("enc2"))?,
            up4: Up::new(size.c2, size.c1, size.c1, vb.pp("up4"))?,
            up2: Up::new(size.c1, c0, c0, vb.pp("up2"))?,
            fine: Conv2d::new(
                fine_vb.get_with_hints((4, c0, 1, 1), "weight", zero)?,
                Some(fine_vb.get_with_hints(4, "bias", zero)?),
                Conv2dConfig::default(),
            ),
            bound,
        })
    }
}

impl QNetwork for RefineQNet {
    fn forward(&self, input: &Tensor, train: bool) -> Result<Tensor> {
        let (_, _, h, w) = input.dims4()?;
        let x = pad_to_multiple(input, LIGHT_STRIDE)?;
        let trunk = self.light.trunk(&x, train)?;
        let e2 = self.enc2.forward_relu(&x, train)?;
        let d4 = self.up4.forward(&trunk.features, &trunk.stem, train)?;
        let d2 = self.up2.forward(&d4, &e2, train)?;
        let correction = depth_to_space2(&pointwise(&d2, &self.fine)?)?;
        let grasp = match self.bound {
            Some(b) => crate::ops::add_bounded(&trunk.q, &correction, b)?,
            None => (&trunk.q + correction)?,
        };
        crop_to(&trunk.with_push_channels(grasp)?, h, w)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::{cpu_vars, max_abs_diff};
    use candle_core::Device;

    #[test]
    fn starts_as_the_light_network_and_the_correction_learns() {
        let (vm, vb) = cpu_vars();
        let net = RefineQNet::new(vb, LightSize::default(), None).unwrap();
        let x = Tensor::randn(0f32, 1.0, (2, 4, 50, 37), &Device::Cpu).unwrap();
        let q = net.forward(&x, false).unwrap();
        assert_eq!(q.dims(), &[2, 1, 50, 37]);
        let light = net.light.forward(&x, false).unwrap();
        assert!(max_abs_diff(&q, &light) < 1e-6, "zero correction at start");
        let q = net.forward(&x, true).unwrap();
        let bounded = RefineQNet::new(cpu_vars().1, LightSize::default(), Some(0.1)).unwrap();
        let qb = bounded.forward(&x, false).unwrap();
        let lb = bounded.light.forward(&x, false).unwrap();
        assert!(
            max_abs_diff(&qb, &lb) < 1e-6,
            "bounded: zero correction at start too"
        );
        crate::ops::assert_gradients_reach(
            &q,
            &vm,
            &["fine.weight", "stem.conv.weight", "head2.weight"],
        );
    }
}
