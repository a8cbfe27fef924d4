//! Batch norm as one candle custom op, forward and backward, with the ReLU that follows it
//! fused in: in training mode ([`batch_norm_train`]) and in inference mode ([`batch_norm_relu`],
//! for a batch norm that no convolution before it can absorb: DenseNet's pre-activation
//! `norm → relu → conv`).
//!
//! candle-nn's `BatchNorm::forward_train` is about a dozen tensor ops (a transposed copy, two
//! means, broadcasts, a square root, the affine) and as many again backward, each allocating;
//! a training step runs it on seven small maps, where those ops cost more than the
//! convolutions around them. Here the statistics, the normalisation, the affine and the ReLU are
//! one pass over the map, and the backward is one more. The running statistics are updated
//! as candle-nn updates them (momentum, unbiased variance), in place.

use candle_core::{
    CpuStorage, CustomOp1, CustomOp2, CustomOp3, DType, InplaceOp1, Layout, Result, Shape, Tensor,
};
use candle_nn::BatchNorm;

/// Per-channel mean and biased variance of a contiguous `(B, C, H·W)` map, accumulated in f64.
fn channel_stats(x: &[f32], batch: usize, channels: usize, hw: usize) -> (Vec<f64>, Vec<f64>) {
    let n = (batch * hw) as f64;
    let plane = |b: usize, c: usize| &x[(b * channels + c) * hw..][..hw];
    let mean: Vec<f64> = (0..channels)
        .map(|c| {
            let s: f64 = (0..batch)
                .map(|b| plane(b, c).iter().map(|&v| v as f64).sum::<f64>())
                .sum();
            s / n
        })
        .collect();
    let var = (0..channels)
        .map(|c| {
            let m = mean[c];
            let s: f64 = (0..batch)
                .map(|b| {
                    plane(b, c)
                        .iter()
                        .map(|&v| (v as f64 - m) * (v as f64 - m))
                        .sum::<f64>()
                })
                .sum();
            s / n
        })
        .collect();
    (mean, var)
}

fn f32_slice<'a>(s: &'a CpuStorage, l: &Layout, what: &str) -> Result<&'a [f32]> {
    crate::ops::contiguous_f32(s, l, "batch norm", what)
}

/// `(B, C, H, W)` of a map with `C` channels, or an error naming what does not fit.
fn map_dims(x: &[usize], gamma: &[usize], beta: &[usize]) -> Result<(usize, usize, usize)> {
    let (&[b, c, h, w], &[cg], &[cb]) = (x, gamma, beta) else {
        candle_core::bail!(
            "batch norm: expected (B,C,H,W), (C), (C); got {x:?}, {gamma:?}, {beta:?}"
        );
    };
    if cg != c || cb != c || b * h * w == 0 {
        candle_core::bail!("batch norm: input {x:?} has {c} channels, γ {gamma:?} and β {beta:?}");
    }
    Ok((b, c, h * w))
}

/// Forward: `relu?(γ·(x − μ)/√(σ² + ε) + β)` with the batch's own μ and σ² per channel,
/// computed once by [`ChannelStatsOp`] and kept for the backward.
struct BatchNormTrainOp {
    eps: f64,
    relu: bool,
    stats: BatchStats,
}

/// A batch's per-channel mean and biased variance.
#[derive(Clone)]
struct BatchStats {
    mean: Vec<f64>,
    var: Vec<f64>,
}

impl CustomOp3 for BatchNormTrainOp {
    fn name(&self) -> &'static str {
        "qpick-batch-norm-train"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        s_gamma: &CpuStorage,
        l_gamma: &Layout,
        s_beta: &CpuStorage,
        l_beta: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let (batch, channels, hw) = map_dims(lx.dims(), l_gamma.dims(), l_beta.dims())?;
        let x = f32_slice(sx, lx, "input")?;
        let (gamma, beta) = (
            f32_slice(s_gamma, l_gamma, "γ")?,
            f32_slice(s_beta, l_beta, "β")?,
        );
        let BatchStats { mean, var } = &self.stats;
        if mean.len() != channels {
            candle_core::bail!(
                "batch norm: {} statistics for {channels} channels",
                mean.len()
            );
        }
        let mut y = vec![0f32; x.len()];
        for c in 0..channels {
            let scale = gamma[c] as f64 / (var[c] + self.eps).sqrt();
            let (scale, shift) = (scale as f32, (beta[c] as f64 - mean[c] * scale) as f32);
            for b in 0..batch {
                let at = (b * channels + c) * hw;
                let (src, dst) = (&x[at..][..hw], &mut y[at..][..hw]);
                match self.relu {
                    true => dst
                        .iter_mut()
                        .zip(src)
                        .for_each(|(d, &v)| *d = (v * scale + shift).max(0.0)),
                    false => dst
                        .iter_mut()
                        .zip(src)
                        .for_each(|(d, &v)| *d = v * scale + shift),
                }
            }
        }
        Ok((CpuStorage::F32(y), lx.shape().clone()))
    }

    fn bwd(
        &self,
        x: &Tensor,
        gamma: &Tensor,
        _beta: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let grad = crate::ops::through_relu(grad, res, self.relu)?;
        let packed = x.contiguous()?.apply_op2_no_bwd(
            &grad,
            &BatchNormTrainGradOp {
                eps: self.eps,
                gamma: gamma.to_vec1::<f32>()?,
                stats: self.stats.clone(),
            },
        )?;
        let (n, c) = (x.elem_count(), gamma.elem_count());
        let dx = packed.narrow(0, 0, n)?.reshape(x.dims())?;
        let dgamma = packed.narrow(0, n, c)?;
        let dbeta = packed.narrow(0, n + c, c)?;
        Ok((Some(dx), Some(dgamma), Some(dbeta)))
    }
}

/// Backward of [`BatchNormTrainOp`] before its ReLU: `x`, `dy` → `[dx | dγ | dβ]` flat.
/// Per channel, with x̂ = (x − μ)/√(σ² + ε) over its N values: dβ = Σ dy, dγ = Σ dy·x̂,
/// dx = γ/√(σ² + ε) · (dy − dβ/N − x̂·dγ/N).
struct BatchNormTrainGradOp {
    eps: f64,
    /// γ, one per channel.
    gamma: Vec<f32>,
    /// The forward's batch statistics.
    stats: BatchStats,
}

impl CustomOp2 for BatchNormTrainGradOp {
    fn name(&self) -> &'static str {
        "qpick-batch-norm-train-grad"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        sd: &CpuStorage,
        ld: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        let c = [self.gamma.len()];
        let (batch, channels, hw) = map_dims(lx.dims(), &c, &c)?;
        if ld.dims() != lx.dims() {
            candle_core::bail!(
                "batch norm backward: gradient {:?} for input {:?}",
                ld.dims(),
                lx.dims()
            );
        }
        let gamma = &self.gamma;
        let (x, dy) = (f32_slice(sx, lx, "input")?, f32_slice(sd, ld, "gradient")?);
        let BatchStats { mean, var } = &self.stats;
        let n = (batch * hw) as f64;
        let len = x.len();
        let mut out = vec![0f32; len + 2 * channels];
        for c in 0..channels {
            let inv_std = 1.0 / (var[c] + self.eps).sqrt();
            let (mut dbeta, mut dgamma) = (0f64, 0f64);
            for b in 0..batch {
                let at = (b * channels + c) * hw;
                for (&v, &g) in x[at..][..hw].iter().zip(&dy[at..][..hw]) {
                    dbeta += g as f64;
                    dgamma += g as f64 * (v as f64 - mean[c]) * inv_std;
                }
            }
            let k = gamma[c] as f64 * inv_std;
            for b in 0..batch {
                let at = (b * channels + c) * hw;
                let (xs, gs) = (&x[at..][..hw], &dy[at..][..hw]);
                for ((d, &v), &g) in out[at..][..hw].iter_mut().zip(xs).zip(gs) {
                    let xhat = (v as f64 - mean[c]) * inv_std;
                    *d = (k * (g as f64 - dbeta / n - xhat * dgamma / n)) as f32;
                }
            }
            out[len + c] = dgamma as f32;
            out[len + channels + c] = dbeta as f32;
        }
        Ok((CpuStorage::F32(out), Shape::from(len + 2 * channels)))
    }
}

/// The batch's per-channel `[mean | biased variance]` (2·C, f64): the forward, its backward and
/// the running statistics all use these.
struct ChannelStatsOp;

impl CustomOp1 for ChannelStatsOp {
    fn name(&self) -> &'static str {
        "qpick-batch-norm-stats"
    }

    fn cpu_fwd(&self, s: &CpuStorage, l: &Layout) -> Result<(CpuStorage, Shape)> {
        let &[batch, channels, h, w] = l.dims() else {
            candle_core::bail!("batch norm: expected (B,C,H,W), got {:?}", l.dims());
        };
        let (mean, var) = channel_stats(f32_slice(s, l, "input")?, batch, channels, h * w);
        Ok((
            CpuStorage::F64([mean, var].concat()),
            Shape::from(2 * channels),
        ))
    }
}

/// `running ← (1 − momentum)·running + momentum·batch`, in place (a running statistic).
struct MovingAverage {
    batch: Vec<f32>,
    momentum: f32,
}

impl InplaceOp1 for MovingAverage {
    fn name(&self) -> &'static str {
        "qpick-batch-norm-moving-average"
    }

    fn cpu_fwd(&self, s: &mut CpuStorage, l: &Layout) -> Result<()> {
        let CpuStorage::F32(data) = s else {
            candle_core::bail!("batch norm: running statistics must be f32");
        };
        let Some((a, b)) = l.contiguous_offsets() else {
            candle_core::bail!("batch norm: running statistics must be contiguous");
        };
        if b - a != self.batch.len() {
            candle_core::bail!(
                "batch norm: {} running values for {} channels",
                b - a,
                self.batch.len()
            );
        }
        for (r, &v) in data[a..b].iter_mut().zip(&self.batch) {
            *r = (1.0 - self.momentum) * *r + self.momentum * v;
        }
        Ok(())
    }
}

/// `bn.forward_t(x, true)` (then the ReLU when `relu`) through the ops above: the same
/// values, gradients and running statistics as candle-nn's (tested against it). A batch norm
/// without γ and β, or a map that is not f32, goes through candle-nn.
pub(crate) fn batch_norm_train(x: &Tensor, bn: &BatchNorm, relu: bool) -> Result<Tensor> {
    let Some((gamma, beta)) = bn.weight_and_bias().filter(|_| x.dtype() == DType::F32) else {
        let y = candle_core::ModuleT::forward_t(bn, x, true)?;
        return if relu { y.relu() } else { Ok(y) };
    };
    let x = x.contiguous()?;
    let (b, c, h, w) = x.dims4()?;
    // Checked before the running statistics change: a refused map leaves them as they were.
    map_dims(x.dims(), gamma.dims(), beta.dims())?;
    let mut stats = x.apply_op1_no_bwd(&ChannelStatsOp)?.to_vec1::<f64>()?;
    let var = stats.split_off(c);
    let stats = BatchStats { mean: stats, var };
    let n = (b * h * w) as f64;
    // candle-nn: the running variance takes the unbiased estimate.
    let unbiased = n / (n - 1.0).max(1.0);
    let momentum = bn.momentum() as f32;
    bn.running_mean().inplace_op1(&MovingAverage {
        batch: stats.mean.iter().map(|&v| v as f32).collect(),
        momentum,
    })?;
    bn.running_var().inplace_op1(&MovingAverage {
        batch: stats.var.iter().map(|&v| (v * unbiased) as f32).collect(),
        momentum,
    })?;
    x.apply_op3(
        &gamma.contiguous()?,
        &beta.contiguous()?,
        BatchNormTrainOp {
            eps: bn.eps(),
            relu,
            stats,
        },
    )
}

/// `relu?(bn.forward_t(x, train))` in one pass over the map: [`batch_norm_train`] in training
/// mode; in inference mode a per-channel `x·s + t` with `s = γ/√(var + ε)` and
/// `t = β − mean·s` from the running statistics (candle-nn's is five broadcast passes and as
/// many buffers). `s` and `t` are candle ops of γ and β, so gradients reach them either way.
/// Under [`crate::conv::with_candle_reference`] it is candle-nn's, the reference it is tested
/// against.
pub(crate) fn batch_norm_relu(
    x: &Tensor,
    bn: &BatchNorm,
    train: bool,
    relu: bool,
) -> Result<Tensor> {
    if crate::conv::is_candle_reference() {
        let y = candle_core::ModuleT::forward_t(bn, x, train)?;
        return if relu { y.relu() } else { Ok(y) };
    }
    if train {
        return batch_norm_train(x, bn, relu);
    }
    let Some((gamma, beta)) = bn.weight_and_bias().filter(|_| x.dtype() == DType::F32) else {
        let y = candle_core::ModuleT::forward_t(bn, x, false)?;
        return if relu { y.relu() } else { Ok(y) };
    };
    let scale = (gamma / (bn.running_var() + bn.eps())?.sqrt()?)?;
    let shift = (beta - (bn.running_mean() * &scale)?)?;
    x.contiguous()?.apply_op3(
        &scale.contiguous()?,
        &shift.contiguous()?,
        ChannelAffineOp { relu },
    )
}

/// `relu?(x·s[c] + t[c])` per channel of a contiguous `(B, C, H, W)` map, split over the
/// machine's cores by planes.
struct ChannelAffineOp {
    relu: bool,
}

impl CustomOp3 for ChannelAffineOp {
    fn name(&self) -> &'static str {
        "qpick-channel-affine"
    }

    fn cpu_fwd(
        &self,
        sx: &CpuStorage,
        lx: &Layout,
        s_scale: &CpuStorage,
        l_scale: &Layout,
        s_shift: &CpuStorage,
        l_shift: &Layout,
    ) -> Result<(CpuStorage, Shape)> {
        use rayon::prelude::*;
        let (_, channels, hw) = map_dims(lx.dims(), l_scale.dims(), l_shift.dims())?;
        let x = f32_slice(sx, lx, "input")?;
        let scale = f32_slice(s_scale, l_scale, "scale")?;
        let shift = f32_slice(s_shift, l_shift, "shift")?;
        let relu = self.relu;
        let mut y = vec![0f32; x.len()];
        y.par_chunks_mut(hw)
            .zip(x.par_chunks(hw))
            .enumerate()
            .for_each(|(plane, (dst, src))| {
                let (s, t) = (scale[plane % channels], shift[plane % channels]);
                match relu {
                    true => dst
                        .iter_mut()
                        .zip(src)
                        .for_each(|(d, &v)| *d = (v * s + t).max(0.0)),
                    false => dst.iter_mut().zip(src).for_each(|(d, &v)| *d = v * s + t),
                }
            });
        Ok((CpuStorage::F32(y), lx.shape().clone()))
    }

    /// Through the ReLU, then `dx = g·s`, `ds = Σ g·x`, `dt = Σ g` per channel (candle ops:
    /// inference-mode batch norm is trained through only in tests and experiments).
    fn bwd(
        &self,
        x: &Tensor,
        scale: &Tensor,
        _shift: &Tensor,
        res: &Tensor,
        grad: &Tensor,
    ) -> Result<(Option<Tensor>, Option<Tensor>, Option<Tensor>)> {
        let g = crate::ops::through_relu(grad, res, self.relu)?;
        let c = scale.elem_count();
        let per_channel = |t: &Tensor| t.transpose(0, 1)?.flatten_from(1)?.sum(1);
        let dx = g.broadcast_mul(&scale.reshape((1, c, 1, 1))?)?;
        let dscale = per_channel(&(&g * x)?)?;
        let dshift = per_channel(&g)?;
        Ok((Some(dx), Some(dscale), Some(dshift)))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ops::{max_abs_diff as max_abs, random_batch_norm};
    use candle_core::{Device, Var};

    /// Two layers with the same parameters and running statistics (separate storage).
    fn twin(bn: &BatchNorm, gamma: &Var, beta: &Var) -> BatchNorm {
        BatchNorm::new_with_momentum(
            gamma.as_tensor().elem_count(),
            bn.running_mean().copy().unwrap(),
            bn.running_var().copy().unwrap(),
            gamma.as_tensor().clone(),
            beta.as_tensor().clone(),
            bn.eps(),
            bn.momentum(),
        )
        .unwrap()
    }

    /// Ours ([`batch_norm_relu`]) and candle-nn's on twin layers for one `(B, C, H, W)` map:
    /// values within `tol`, the input's, γ's and β's gradients within 1e-4 of the largest.
    /// Returns (ours, candle-nn's) for their running statistics.
    fn check_against_candle_nn(
        (b, c, h, w): (usize, usize, usize, usize),
        train: bool,
        relu: bool,
        tol: f32,
    ) -> (BatchNorm, BatchNorm) {
        let dev = Device::Cpu;
        // random_batch_norm's running statistics are away from (0, 1), so inference uses them.
        let (ours_bn, gamma, beta) = random_batch_norm(c, &dev);
        let theirs_bn = twin(&ours_bn, &gamma, &beta);
        let x = Var::from_tensor(&Tensor::randn(0.5f32, 2.0, (b, c, h, w), &dev).unwrap()).unwrap();
        let probe = Tensor::randn(0f32, 1.0, (b, c, h, w), &dev).unwrap();
        let ours = batch_norm_relu(x.as_tensor(), &ours_bn, train, relu).unwrap();
        let theirs = candle_core::ModuleT::forward_t(&theirs_bn, x.as_tensor(), train).unwrap();
        let theirs = if relu { theirs.relu().unwrap() } else { theirs };
        assert!(
            max_abs(&ours, &theirs) <= tol,
            "values {:?}",
            (b, c, h, w, train)
        );
        let grads = |y: &Tensor| (y * &probe).unwrap().sum_all().unwrap().backward().unwrap();
        let (g_ours, g_theirs) = (grads(&ours), grads(&theirs));
        for (v, what) in [(&x, "input"), (&gamma, "γ"), (&beta, "β")] {
            let (a, t) = (g_ours.get(v.as_tensor()), g_theirs.get(v.as_tensor()));
            let (a, t) = (a.expect(what), t.expect(what));
            let scale = max_abs(t, &t.zeros_like().unwrap());
            assert!(
                max_abs(a, t) <= 1e-4 * scale.max(1.0),
                "{what} gradient {:?}",
                (b, c, h, w, train)
            );
        }
        (ours_bn, theirs_bn)
    }

    #[test]
    fn values_gradients_and_running_statistics_match_candle_nn() {
        for (shape, relu) in [
            ((1, 3, 5, 7), false),
            ((1, 32, 28, 28), true),
            ((3, 4, 6, 2), true),
            ((2, 16, 9, 11), false),
        ] {
            let (ours, theirs) = check_against_candle_nn(shape, true, relu, 1e-4);
            assert!(max_abs(ours.running_mean(), theirs.running_mean()) <= 1e-6);
            assert!(max_abs(ours.running_var(), theirs.running_var()) <= 1e-5);
        }
    }

    #[test]
    fn inference_mode_values_and_gradients_match_candle_nn() {
        for (shape, relu) in [
            ((1, 3, 5, 7), false),
            ((2, 16, 9, 11), true),
            ((3, 64, 4, 4), true),
        ] {
            check_against_candle_nn(shape, false, relu, 1e-5);
        }
    }

    #[test]
    fn a_map_that_does_not_fit_its_channels_is_an_error() {
        let dev = Device::Cpu;
        let (bn, _, _) = random_batch_norm(3, &dev);
        let before = bn.running_mean().to_vec1::<f32>().unwrap();
        let x = Tensor::ones((1, 4, 2, 2), DType::F32, &dev).unwrap();
        let err = batch_norm_train(&x, &bn, false).unwrap_err().to_string();
        assert!(err.contains("has 4 channels, γ [3]"), "{err}");
        assert_eq!(bn.running_mean().to_vec1::<f32>().unwrap(), before);
    }
}
