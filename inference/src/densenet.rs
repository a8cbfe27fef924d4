//! The `densenet121` backbone: the paper's Q-network with one DenseNet-121 trunk on 4 channels.
//!
//! # Architecture (as the paper's text and its authors' code describe it)
//! ```text
//! colour (B,3,H,W) ─ residual block 3→3 ─┐
//!                                         ├─ concat (B,4,H,W) ─ DenseNet-121 features (4-ch stem)
//! depth  (B,1,H,W) ─ residual block 1→1 ─┘     → (B,1024,H/32,W/32)
//!   ─ head: conv3×3(1024→256) ReLU BN  conv3×3(256→64) ReLU BN  conv1×1(64→1)
//!   ─ bilinear ×32 (align_corners = false) → (B,1,H,W)
//! ```
//! * The residual blocks are ResNet basic blocks at constant width:
//!   `relu(bn2(conv2(relu(bn1(conv1(x))))) + x)`, conv3×3 without bias.
//! * The trunk is torchvision's `densenet121().features` exactly (growth 32, bottleneck 4×,
//!   blocks 6/12/24/16, transitions halving channels with a 2×2 average pool, `norm5` last and no
//!   ReLU after it, as `features` returns it). Its parameter names are torchvision's
//!   `state_dict` names (`features.conv0.weight`, `features.denseblock1.denselayer1.norm1.weight`,
//!   …), so ImageNet weights converted to safetensors load with [`load_pretrained`].
//! * The head's convolutions carry a bias (each is followed by a ReLU or is the output).
//!
//! # Resolution
//! The issue text says "bilinear ×16" for the paper's 2×-upscaled input; the trunk's stride is 32,
//! so this backbone upsamples **×32** and its output is at the *input's* resolution (the
//! [`QNetwork`] contract). An input whose side is not a multiple of 32 is zero-padded at the
//! bottom/right up to the next multiple (so every 2×2 average pool sees an even size and its
//! gradient is exact) and the output is cropped back to `H × W`.
//!
//! # Ops candle 0.11 lacks (differentiable, tested against finite differences)
//! * [`max_pool2d`] and [`avg_pool2x2`]: in [`crate::pool`], re-exported here.
//! * [`upsample_bilinear2d`]: bilinear resize (align_corners = false, PyTorch's convention) as
//!   two matmuls with interpolation matrices; candle's own has no backward.

use std::collections::HashSet;
use std::path::Path;

use crate::batch_norm::batch_norm_relu;
use crate::conv::{conv2d, conv_bn_relu_inference};
use crate::ops::add_relu;
pub use crate::pool::{avg_pool2x2, max_pool2d, pad_with_value};
use anyhow::Context;
use candle_core::safetensors::Load;
use candle_core::{Device, Result, Tensor};
use candle_nn::{batch_norm, BatchNorm, BatchNormConfig, Conv2d, Conv2dConfig, VarBuilder, VarMap};
use rayon::prelude::*;

use crate::backbone::QNetwork;

/// DenseNet-121 dense-block sizes (layers per block).
pub const BLOCK_CONFIG: [usize; 4] = [6, 12, 24, 16];
/// DenseNet-121 growth rate (channels each dense layer adds).
pub const GROWTH_RATE: usize = 32;
/// Bottleneck width factor (1×1 conv to `BN_SIZE * GROWTH_RATE` channels).
pub const BN_SIZE: usize = 4;
/// Channels out of the stem convolution.
pub const NUM_INIT_FEATURES: usize = 64;
/// Channels out of the trunk.
pub const TRUNK_CHANNELS: usize = 1024;
/// Total stride of the trunk.
pub const TRUNK_STRIDE: usize = 32;
/// Name of the stem convolution whose input channels differ from torchvision's (4 vs 3).
pub const STEM_CONV: &str = "features.conv0.weight";

/// BatchNorm as torchvision's (eps 1e-5, momentum 0.1, affine).
fn bn_config() -> BatchNormConfig {
    BatchNormConfig {
        eps: 1e-5,
        remove_mean: true,
        affine: true,
        momentum: 0.1,
    }
}

fn conv(
    vb: VarBuilder,
    c_in: usize,
    c_out: usize,
    k: usize,
    stride: usize,
    padding: usize,
    bias: bool,
) -> Result<Conv2d> {
    let cfg = Conv2dConfig {
        padding,
        stride,
        ..Default::default()
    };
    if bias {
        candle_nn::conv2d(c_in, c_out, k, cfg, vb)
    } else {
        candle_nn::conv2d_no_bias(c_in, c_out, k, cfg, vb)
    }
}

// ---------------------------------------------------------------------------------------------
// Differentiable ops candle lacks.
// ---------------------------------------------------------------------------------------------

/// Bilinear interpolation matrix `(out_len, in_len)`, align_corners = false, PyTorch's convention
/// (`src = (dst + 0.5) * in/out − 0.5`, clamped at 0; the upper neighbour clamped to `in − 1`).
pub fn bilinear_matrix(in_len: usize, out_len: usize) -> Vec<f64> {
    let mut m = vec![0.0; out_len * in_len];
    if in_len == 0 {
        return m;
    }
    let scale = in_len as f64 / out_len as f64;
    for o in 0..out_len {
        let src = ((o as f64 + 0.5) * scale - 0.5).max(0.0);
        let i0 = (src.floor() as usize).min(in_len - 1);
        let i1 = (i0 + 1).min(in_len - 1);
        let l1 = src - i0 as f64;
        m[o * in_len + i0] += 1.0 - l1;
        m[o * in_len + i1] += l1;
    }
    m
}

/// Differentiable bilinear resize of `(B, C, h, w)` to `(B, C, out_h, out_w)`, align_corners =
/// false (PyTorch's `interpolate(size=…, mode="bilinear")`): `Mh · X · Mwᵀ` with interpolation
/// matrices, so candle's matmul backward gives the gradient (candle's `upsample_bilinear2d` has
/// none).
pub fn upsample_bilinear2d(x: &Tensor, out_h: usize, out_w: usize) -> Result<Tensor> {
    let (b, c, h, w) = x.dims4()?;
    let dev = x.device();
    let mh = Tensor::from_vec(bilinear_matrix(h, out_h), (out_h, h), dev)?.to_dtype(x.dtype())?;
    let mwt = Tensor::from_vec(bilinear_matrix(w, out_w), (out_w, w), dev)?
        .to_dtype(x.dtype())?
        .t()?
        .contiguous()?;
    let x = x.reshape((b * c, h, w))?;
    // (N, h, w) · (w, out_w) → (N, h, out_w)
    let y = x.broadcast_matmul(&mwt)?;
    // (out_h, h) · (N, h, out_w) → (N, out_h, out_w)
    let y = mh
        .broadcast_left(b * c)?
        .contiguous()?
        .matmul(&y.contiguous()?)?;
    y.reshape((b, c, out_h, out_w))
}

// ---------------------------------------------------------------------------------------------
// Building blocks.
// ---------------------------------------------------------------------------------------------

/// `relu?(bn(conv(x)))`: in inference the batch norm folded into the convolution, in training
/// the one-pass training-mode batch norm after it.
fn conv_bn(x: &Tensor, conv: &Conv2d, bn: &BatchNorm, train: bool, relu: bool) -> Result<Tensor> {
    match train {
        true => batch_norm_relu(&conv2d(x, conv)?, bn, true, relu),
        false => conv_bn_relu_inference(x, conv, bn, relu),
    }
}

/// ResNet basic block at constant width `c`: `relu(bn2(conv2(relu(bn1(conv1 x)))) + x)`.
#[derive(Debug, Clone)]
struct ResidualBlock {
    conv1: Conv2d,
    bn1: BatchNorm,
    conv2: Conv2d,
    bn2: BatchNorm,
}

impl ResidualBlock {
    fn new(vb: VarBuilder, c: usize) -> Result<Self> {
        Ok(Self {
            conv1: conv(vb.pp("conv1"), c, c, 3, 1, 1, false)?,
            bn1: batch_norm(c, bn_config(), vb.pp("bn1"))?,
            conv2: conv(vb.pp("conv2"), c, c, 3, 1, 1, false)?,
            bn2: batch_norm(c, bn_config(), vb.pp("bn2"))?,
        })
    }

    fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let y = conv_bn(x, &self.conv1, &self.bn1, train, true)?;
        let y = conv_bn(&y, &self.conv2, &self.bn2, train, false)?;
        add_relu(&y, x)
    }
}

/// torchvision `_DenseLayer`: norm1-relu-conv1(1×1, →128)-norm2-relu-conv2(3×3, →32).
#[derive(Debug, Clone)]
struct DenseLayer {
    norm1: BatchNorm,
    conv1: Conv2d,
    norm2: BatchNorm,
    conv2: Conv2d,
}

impl DenseLayer {
    fn new(vb: VarBuilder, c_in: usize) -> Result<Self> {
        let mid = BN_SIZE * GROWTH_RATE;
        Ok(Self {
            norm1: batch_norm(c_in, bn_config(), vb.pp("norm1"))?,
            conv1: conv(vb.pp("conv1"), c_in, mid, 1, 1, 0, false)?,
            norm2: batch_norm(mid, bn_config(), vb.pp("norm2"))?,
            conv2: conv(vb.pp("conv2"), mid, GROWTH_RATE, 3, 1, 1, false)?,
        })
    }

    fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let y = conv2d(&batch_norm_relu(x, &self.norm1, train, true)?, &self.conv1)?;
        conv2d(&batch_norm_relu(&y, &self.norm2, train, true)?, &self.conv2)
    }
}

/// torchvision `_Transition`: norm-relu-conv(1×1, halve)-avgpool 2×2/2.
#[derive(Debug, Clone)]
struct Transition {
    norm: BatchNorm,
    conv: Conv2d,
}

impl Transition {
    fn new(vb: VarBuilder, c_in: usize, c_out: usize) -> Result<Self> {
        Ok(Self {
            norm: batch_norm(c_in, bn_config(), vb.pp("norm"))?,
            conv: conv(vb.pp("conv"), c_in, c_out, 1, 1, 0, false)?,
        })
    }

    fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        avg_pool2x2(&conv2d(
            &batch_norm_relu(x, &self.norm, train, true)?,
            &self.conv,
        )?)
    }
}

/// torchvision `densenet121().features`, stem with `in_channels` inputs.
#[derive(Debug, Clone)]
struct Trunk {
    conv0: Conv2d,
    norm0: BatchNorm,
    blocks: Vec<Vec<DenseLayer>>,
    transitions: Vec<Transition>,
    norm5: BatchNorm,
}

impl Trunk {
    fn new(vb: VarBuilder, in_channels: usize) -> Result<Self> {
        let conv0 = conv(
            vb.pp("conv0"),
            in_channels,
            NUM_INIT_FEATURES,
            7,
            2,
            3,
            false,
        )?;
        let norm0 = batch_norm(NUM_INIT_FEATURES, bn_config(), vb.pp("norm0"))?;
        let mut c = NUM_INIT_FEATURES;
        let mut blocks = Vec::new();
        let mut transitions = Vec::new();
        for (i, &n) in BLOCK_CONFIG.iter().enumerate() {
            let bvb = vb.pp(format!("denseblock{}", i + 1));
            let mut layers = Vec::with_capacity(n);
            for l in 0..n {
                layers.push(DenseLayer::new(bvb.pp(format!("denselayer{}", l + 1)), c)?);
                c += GROWTH_RATE;
            }
            blocks.push(layers);
            if i + 1 < BLOCK_CONFIG.len() {
                transitions.push(Transition::new(
                    vb.pp(format!("transition{}", i + 1)),
                    c,
                    c / 2,
                )?);
                c /= 2;
            }
        }
        debug_assert_eq!(c, TRUNK_CHANNELS);
        let norm5 = batch_norm(c, bn_config(), vb.pp("norm5"))?;
        Ok(Self {
            conv0,
            norm0,
            blocks,
            transitions,
            norm5,
        })
    }

    fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let x = conv_bn(x, &self.conv0, &self.norm0, train, true)?;
        let mut x = max_pool2d(&x, 3, 2, 1)?;
        for (i, layers) in self.blocks.iter().enumerate() {
            for layer in layers {
                let new = layer.forward(&x, train)?;
                x = Tensor::cat(&[&x, &new], 1)?;
            }
            if let Some(t) = self.transitions.get(i) {
                x = t.forward(&x, train)?;
            }
        }
        batch_norm_relu(&x, &self.norm5, train, false)
    }
}

/// Head: conv3×3(1024→256)-ReLU-BN-conv3×3(256→64)-ReLU-BN-conv1×1(64→1).
#[derive(Debug, Clone)]
struct Head {
    conv0: Conv2d,
    norm0: BatchNorm,
    conv1: Conv2d,
    norm1: BatchNorm,
    conv2: Conv2d,
}

impl Head {
    fn new(vb: VarBuilder) -> Result<Self> {
        Ok(Self {
            conv0: conv(vb.pp("conv0"), TRUNK_CHANNELS, 256, 3, 1, 1, true)?,
            norm0: batch_norm(256, bn_config(), vb.pp("norm0"))?,
            conv1: conv(vb.pp("conv1"), 256, 64, 3, 1, 1, true)?,
            norm1: batch_norm(64, bn_config(), vb.pp("norm1"))?,
            conv2: conv(vb.pp("conv2"), 64, 1, 1, 1, 0, true)?,
        })
    }

    fn forward(&self, x: &Tensor, train: bool) -> Result<Tensor> {
        let x = batch_norm_relu(&conv2d(x, &self.conv0)?.relu()?, &self.norm0, train, false)?;
        let x = batch_norm_relu(&conv2d(&x, &self.conv1)?.relu()?, &self.norm1, train, false)?;
        conv2d(&x, &self.conv2)
    }
}

/// The `densenet121` Q-network (see the module docs). Parameter names:
/// `color_block.*`, `depth_block.*` (residual blocks), `features.*` (torchvision's trunk names),
/// `head.*`.
#[derive(Debug, Clone)]
pub struct DenseNet121QNet {
    color_block: ResidualBlock,
    depth_block: Option<ResidualBlock>,
    trunk: Trunk,
    head: Head,
}

impl DenseNet121QNet {
    /// Builds the network, creating (or reusing) its variables in `vb`'s VarMap.
    ///
    /// `use_depth = true` is the paper's network (colour + depth, 4-channel stem).
    /// `use_depth = false` drops the depth branch: the trunk's stem takes the 3 colour channels
    /// (so torchvision's `features.conv0.weight` loads unchanged) and input channel 3 is ignored.
    pub fn new(vb: VarBuilder, use_depth: bool) -> Result<Self> {
        let color_block = ResidualBlock::new(vb.pp("color_block"), 3)?;
        let depth_block = if use_depth {
            Some(ResidualBlock::new(vb.pp("depth_block"), 1)?)
        } else {
            None
        };
        let trunk = Trunk::new(vb.pp("features"), if use_depth { 4 } else { 3 })?;
        let head = Head::new(vb.pp("head"))?;
        Ok(Self {
            color_block,
            depth_block,
            trunk,
            head,
        })
    }

    /// Whether the depth channel is used.
    pub fn uses_depth(&self) -> bool {
        self.depth_block.is_some()
    }
}

/// Views per pass in inference: the 16 rotations go through the network in groups of this many
/// (batch norm in inference mode treats each view alone, so the Q-maps are the same). A group's
/// largest map (64 channels at 112², 4 views) is 13 MB, under the 32 MiB the heap serves itself
/// (`ipc_types::heap`): all 16 at once made 51 MB maps that came fresh from the kernel on every
/// call, and clearing their pages was a tenth of the forward pass (`perf record`, 2026-12-21).
/// The groups run side by side on rayon's pool: one group alone kept 1.7 of the 2 cores busy
/// (the serial copies between convolutions and the small maps of the last blocks), two at once
/// keep both.
pub const INFERENCE_VIEWS_PER_PASS: usize = 4;

impl QNetwork for DenseNet121QNet {
    fn forward(&self, input: &Tensor, train: bool) -> Result<Tensor> {
        let b = input.dim(0)?;
        if !train && b > INFERENCE_VIEWS_PER_PASS {
            let firsts: Vec<usize> = (0..b).step_by(INFERENCE_VIEWS_PER_PASS).collect();
            let parts = firsts
                .par_iter()
                .with_max_len(1)
                .map(|&first| {
                    let n = INFERENCE_VIEWS_PER_PASS.min(b - first);
                    self.forward_views(&input.narrow(0, first, n)?, false)
                })
                .collect::<Result<Vec<_>>>()?;
            return Tensor::cat(&parts, 0);
        }
        self.forward_views(input, train)
    }
}

impl DenseNet121QNet {
    /// The network on one batch of views.
    fn forward_views(&self, input: &Tensor, train: bool) -> Result<Tensor> {
        let (_b, c, h, w) = input.dims4()?;
        if c != 4 {
            candle_core::bail!(
                "DenseNet121QNet expects (B, 4, H, W) input, got {:?}",
                input.dims()
            );
        }
        if h == 0 || w == 0 {
            candle_core::bail!("DenseNet121QNet: empty input {:?}", input.dims());
        }
        // Pad to a multiple of the trunk stride (bottom/right, zeros).
        let hp = h.div_ceil(TRUNK_STRIDE) * TRUNK_STRIDE;
        let wp = w.div_ceil(TRUNK_STRIDE) * TRUNK_STRIDE;
        let x = input
            .pad_with_zeros(2, 0, hp - h)?
            .pad_with_zeros(3, 0, wp - w)?;
        let color = self.color_block.forward(&x.narrow(1, 0, 3)?, train)?;
        let x = match &self.depth_block {
            Some(depth_block) => {
                let depth = depth_block.forward(&x.narrow(1, 3, 1)?, train)?;
                Tensor::cat(&[&color, &depth], 1)?
            }
            None => color,
        };
        let f = self.trunk.forward(&x, train)?;
        let q = self.head.forward(&f, train)?;
        let q = upsample_bilinear2d(&q, hp, wp)?;
        if hp != h || wp != w {
            q.narrow(2, 0, h)?.narrow(3, 0, w)
        } else {
            Ok(q)
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Loading torchvision weights.
// ---------------------------------------------------------------------------------------------

/// What [`load_pretrained`] did.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct LoadReport {
    /// VarMap variables set from the file (sorted).
    pub loaded: Vec<String>,
    /// File tensors not loaded: `num_batches_tracked` counters, `classifier.*`, and any other
    /// name the network does not have (sorted).
    pub skipped: Vec<String>,
    /// Trunk variables (`features.*`) the file did not provide; they keep their current values
    /// (sorted).
    pub missing: Vec<String>,
    /// Set when the stem was adapted from a 3-channel (RGB) `features.conv0.weight` to the
    /// 4-channel stem: RGB weights copied, depth channel = their mean over RGB.
    pub stem_adapted: bool,
}

/// Loads a safetensors file with torchvision DenseNet-121 names (e.g. ImageNet weights converted
/// from `torchvision.models.densenet121(weights=...).state_dict()`) into the `features.*`
/// variables of `varmap` (built by [`DenseNet121QNet::new`]).
///
/// * `num_batches_tracked` entries are skipped, so are `classifier.*` and names the map lacks.
/// * Tensors are converted to the variable's dtype; a shape that differs is an error naming the
///   tensor and both shapes, and nothing is written in that case (everything is checked first).
/// * The 4-channel stem gets torchvision's RGB `features.conv0.weight` (64×3×7×7) in channels 0..3
///   and their mean in channel 3 (depth); a 64×4×7×7 stem in the file loads as is.
/// * Non-trunk variables (`color_block`, `depth_block`, `head`) are never touched.
pub fn load_pretrained(varmap: &VarMap, path: &Path) -> anyhow::Result<LoadReport> {
    let bytes = std::fs::read(path).with_context(|| format!("reading {}", path.display()))?;
    let st = candle_core::safetensors::BufferedSafetensors::new(bytes)
        .with_context(|| format!("parsing safetensors {}", path.display()))?;
    let vars = varmap
        .data()
        .lock()
        .map_err(|_| anyhow::anyhow!("VarMap lock poisoned"))?;

    let mut report = LoadReport::default();
    let mut to_set: Vec<(String, Tensor)> = Vec::new();
    let mut seen = HashSet::new();
    for (name, view) in st.tensors() {
        if name.ends_with("num_batches_tracked") || name.starts_with("classifier.") {
            report.skipped.push(name);
            continue;
        }
        let Some(var) = vars.get(&name).filter(|_| name.starts_with("features.")) else {
            report.skipped.push(name);
            continue;
        };
        let expected = var.dims().to_vec();
        let found = view.shape().to_vec();
        let tensor = view
            .load(&Device::Cpu)
            .with_context(|| format!("loading tensor {name} from {}", path.display()))?
            .to_dtype(var.dtype())
            .with_context(|| format!("converting tensor {name} to {:?}", var.dtype()))?;
        let tensor = if found == expected {
            tensor
        } else if name == STEM_CONV
            && found.len() == 4
            && expected.len() == 4
            && found[1] == 3
            && expected[1] == 4
            && (found[0], found[2], found[3]) == (expected[0], expected[2], expected[3])
        {
            report.stem_adapted = true;
            let depth = tensor.mean_keepdim(1)?;
            Tensor::cat(&[&tensor, &depth], 1)?
        } else {
            anyhow::bail!(
                "tensor {name} in {}: expected shape {expected:?}, found {found:?}",
                path.display()
            );
        };
        seen.insert(name.clone());
        to_set.push((name, tensor));
    }
    for (name, tensor) in &to_set {
        // Present in `vars` by construction.
        if let Some(var) = vars.get(name) {
            var.set(tensor).with_context(|| format!("setting {name}"))?;
        }
    }
    report.loaded = to_set.into_iter().map(|(n, _)| n).collect();
    report.missing = vars
        .keys()
        .filter(|n| n.starts_with("features.") && !seen.contains(*n))
        .cloned()
        .collect();
    report.loaded.sort();
    report.skipped.sort();
    report.missing.sort();
    Ok(report)
}

/// Number of elements of a VarMap's variables whose name starts with `prefix`.
pub fn param_count(varmap: &VarMap, prefix: &str) -> usize {
    varmap
        .data()
        .lock()
        .map(|vars| {
            vars.iter()
                .filter(|(n, _)| n.starts_with(prefix))
                .map(|(_, v)| v.elem_count())
                .sum()
        })
        .unwrap_or(0)
}
